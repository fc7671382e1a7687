"""``tracker eop``: where Earth orientation comes from, how far it is measured and predicted, and its values at a
date."""


def add_parser(verbs):
    from tracker.cli.common import add_common

    eop = verbs.add_parser("eop", help="Earth orientation: source, measured and predicted span, UT1-UTC and the pole",
                           description="Show the Earth-orientation table in use (earth_orientation.finals_file, or "
                           "the IERS Bulletin A of the astropy-iers-data package): its last measured date, the end "
                           "of its predictions, and UT1-UTC and polar motion at --date with how they are known and "
                           "their 1-sigma uncertainty. Offline.")
    add_common(eop, orientation=False)
    eop.add_argument("--date", metavar="ISO8601|now", help="the date to show (default: now)")
    eop.set_defaults(run=run)


def document(earth, when):
    """Return the ``--json`` document of ``tracker eop`` for an :class:`~tracker.sky.earth.EarthOrientation`."""
    from tracker.sky.earth import REFRESH, coverage, mjd_of, ut1_pointing_bound_rad
    from tracker.timeutil import iso_utc

    table = earth.table
    m = mjd_of(when)
    t = earth.timescale.from_datetime(when)  # the values the line of sight uses (Skyfield's, extrapolated beyond)
    dut1 = [float(t.dut1)]
    _, x_arcsec, y_arcsec = t.polar_motion_angles()
    x, y = [float(x_arcsec)], [float(y_arcsec)]
    result = coverage(earth, when, when)
    ut1_sigma = float(table.ut1_sigma_s(m)[0])
    pole_sigma = table.polar_motion_sigma_arcsec(m)[0]
    out = earth.describe()
    out.update({
        "date_utc": iso_utc(when),
        "status": result.status.value,
        "days_beyond_measured": result.days_beyond_measured,
        "days_beyond_predictions": result.days_beyond_predictions,
        "ut1_utc_s": float(dut1[0]),
        "ut1_sigma_s": ut1_sigma,
        "x_arcsec": float(x[0]),
        "y_arcsec": float(y[0]),
        "x_sigma_arcsec": float(pole_sigma[0]),
        "y_sigma_arcsec": float(pole_sigma[1]),
        "earth_rotation_sigma_urad": 7.2921150e-5 * ut1_sigma * 1e6,
        "pointing_at_350_km_urad": ut1_pointing_bound_rad(ut1_sigma, 350e3) * 1e6,
        "pointing_at_1000_km_urad": ut1_pointing_bound_rad(ut1_sigma, 1000e3) * 1e6,
        "refresh": out["refresh"],
    })
    out["package_refresh"] = REFRESH
    return out


def text(doc):
    """Return the readable report of ``tracker eop``."""
    measured = doc["last_measured_utc"] or "(none)"
    state = doc["status"]
    if state == "predicted" and doc["days_beyond_measured"] is not None:
        state += f", {doc['days_beyond_measured']:.1f} days beyond the last measured value"
    elif state == "extrapolated":
        state += (f", {doc['days_beyond_predictions']:.1f} days beyond the end of the predictions: UT1 may be off by "
                  "tenths of a second")
    return "\n".join([
        f"Earth orientation: {doc['source']}",
        f"  file: {doc['file']}",
        f"  values from {doc['first_utc']}; measured (IERS 'I') to {measured}; predicted ('P') to "
        f"{doc['predictions_end_utc']}",
        f"At {doc['date_utc']}: {state}",
        f"  UT1-UTC {doc['ut1_utc_s']:+.7f} s, 1-sigma {doc['ut1_sigma_s'] * 1e3:.4f} ms "
        f"(Earth rotation {doc['earth_rotation_sigma_urad']:.3f} urad)",
        f"  pole x {doc['x_arcsec']:+.6f}\", y {doc['y_arcsec']:+.6f}\", 1-sigma {doc['x_sigma_arcsec']:.6f}\", "
        f"{doc['y_sigma_arcsec']:.6f}\"",
        f"  pointing: the UT1 1-sigma turns the line of sight by up to {doc['pointing_at_350_km_urad']:.2f} urad at "
        f"350 km range, {doc['pointing_at_1000_km_urad']:.2f} urad at 1000 km",
        f"Refresh: {doc['refresh']}",
    ])


def run(args, out):
    from tracker.cli import common
    from tracker.cli.common import load
    from tracker.cli.render import dumps
    from tracker.sky.earth import earth_orientation
    from tracker.timeutil import parse_time

    config = load(args)
    earth = earth_orientation(config.earth)
    when = common.now_utc() if args.date is None or args.date.strip() == "now" else parse_time(args.date, "--date")
    doc = document(earth, when)
    print(dumps(doc) if args.json else text(doc), file=out)
    return 0
