"""``tracker tle``: element-set tools."""


def add_parser(verbs):
    tle = verbs.add_parser("tle", help="element-set tools", description="Element-set tools.")
    actions = tle.add_subparsers(dest="tle_verb", required=True, metavar="ACTION")
    synth = actions.add_parser(
        "synth", help="write a synthetic TLE for a planned circular orbit",
        description="Write a valid TLE (checksums included) for a planned near-circular orbit: the SGP4 mean "
        "motion is found so that the propagated orbit-averaged radius is 6378.137 km + the altitude.")
    synth.add_argument("--altitude-km", type=float, metavar="KM", required=True,
                       help="mean altitude, km: the orbit-averaged radius less 6378.137 km (100 to 5000)")
    inclination = synth.add_mutually_exclusive_group(required=True)
    inclination.add_argument("--inclination-deg", type=float, metavar="DEG", help="orbit inclination, deg (0 to 180)")
    inclination.add_argument("--sun-synchronous", action="store_true",
                             help="the inclination of a Sun-synchronous orbit at this altitude and eccentricity "
                             "(J2 nodal precession of 360 deg per 365.2422 days: 96.85 deg at 350 km)")
    synth.add_argument("--epoch", required=True, metavar="ISO8601", help="epoch, e.g. 2026-12-14T00:00:00Z")
    synth.add_argument("--raan-deg", type=float, metavar="DEG", default=0.0,
                       help="right ascension of the ascending node, deg (default 0)")
    synth.add_argument("--argument-of-latitude-deg", type=float, metavar="DEG", default=0.0,
                       help="position along the orbit at epoch, deg from the ascending node (default 0)")
    synth.add_argument("--eccentricity", type=float, metavar="E", default=0.0,
                       help="0 to 0.1 (default 0, circular; the argument of perigee is 0)")
    synth.add_argument("--bstar", type=float, metavar="B", default=0.0,
                       help="SGP4 drag term (1/earth radii; default 0, no drag)")
    synth.add_argument("--catalog-number", type=int, metavar="N", default=99999,
                       help="NORAD catalogue number, 1 to 99999 (default 99999)")
    synth.add_argument("--name", default="SYNTHETIC", help="name line (default SYNTHETIC)")
    synth.add_argument("--out", metavar="FILE", help="write to FILE instead of standard output")
    synth.add_argument("--json", action="store_true", help="print one JSON document instead of the TLE")
    synth.set_defaults(run=run_synth)
    accuracy = actions.add_parser(
        "accuracy", help="fit the error growth of a satellite's element sets from their own history",
        description="The consistency method: every element set of the satellite in FILE is propagated (SGP4) to the "
        "epochs of the newer ones up to 14 days later and compared with them there, in the newer set's radial / "
        "along-track / cross-track frame. Prints the RMS per age bin (m vs days of age, per component) and the fitted "
        "[orbit_uncertainty] coefficients that `tracker plan --orbit-uncertainty history` uses. A lower bound on the "
        "error against the truth: errors the sets share cancel.")
    accuracy.add_argument("file", metavar="FILE", help="TLE or OMM file holding several epochs of the satellite")
    accuracy.add_argument("--satellite", metavar="NAME|NUMBER", help="the satellite, when the file holds several")
    accuracy.add_argument("--json", action="store_true", help="print one JSON document")
    accuracy.set_defaults(run=run_accuracy)
    return tle


def run_accuracy(args, out):
    from tracker.cli.common import warn
    from tracker.cli.render import dumps
    from tracker.sky.elements import read_elements, select
    from tracker.sky.tle_history import fit_element_sets

    sets = read_elements(args.file)
    if args.satellite is None and len({e.catalog_number for e in sets}) > 1:
        chosen = select(sets, None, args.file)  # raises: "holds N satellites ...; choose one with --satellite"
    else:
        chosen = select(sets, args.satellite, args.file) if args.satellite else sets[0]
    _, report = fit_element_sets(sets, chosen.catalog_number, args.file, refuse_implausible=False)
    if args.json:
        document = report.as_dict()
        document.update({"file": str(args.file), "satellite": chosen.name})
        print(dumps(document), file=out)
    else:
        print("\n".join(report.lines()), file=out)
    if report.implausible:  # the report is printed for what it shows; the fit is not one to plan with
        warn([f"{args.file}: a fit no real satellite can have: {reason}" for reason in report.implausible])
        return 1
    return 0


def run_synth(args, out):
    from tracker.cli.common import check_outputs
    from tracker.cli.render import dumps
    from tracker.exceptions import ConfigError
    from tracker.files import write_output
    from tracker.sky.elements import parse_tle
    from tracker.sky.synthetic import sun_synchronous_inclination_deg, synthesize_tle
    from tracker.text import CONTROL_OR_LAYOUT, shown
    from tracker.timeutil import iso_utc, parse_time

    epoch = parse_time(args.epoch, "--epoch")
    if CONTROL_OR_LAYOUT.search(args.name):
        raise ConfigError(f"--name: {shown(args.name, quote=True)} holds a control character; a TLE's name line is "
                          "printable text")
    check_outputs(args, None, [("--out", args.out)])
    inclination_deg = (sun_synchronous_inclination_deg(args.altitude_km, args.eccentricity) if args.sun_synchronous
                       else args.inclination_deg)
    line1, line2 = synthesize_tle(args.altitude_km, inclination_deg, epoch, args.raan_deg,
                                  args.argument_of_latitude_deg, args.eccentricity, args.catalog_number, args.bstar)
    text = f"{args.name}\n{line1}\n{line2}\n"
    if args.out:
        write_output(args.out, text)
    if args.json:
        element_set = parse_tle(text, "synthesized")[0]
        print(dumps({"name": args.name, "line1": line1, "line2": line2, "epoch_utc": iso_utc(element_set.epoch_utc),
                     "catalog_number": element_set.catalog_number, "altitude_km": args.altitude_km,
                     "inclination_deg": inclination_deg, "sun_synchronous": args.sun_synchronous,
                     "out": args.out}), file=out)
    elif not args.out:
        out.write(text)
    else:
        print(f"Wrote {shown(args.out)} ({shown(args.name)}: {args.altitude_km:g} km, {inclination_deg:.3f} deg)",
              file=out)
    return 0
