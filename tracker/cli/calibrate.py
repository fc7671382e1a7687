"""``tracker calibrate``: identify the real platform from star sightings or laser-tracker poses.

``plan`` proposes what to measure, ``simulate`` rehearses it on a true platform drawn from the tolerances
(or given as a configuration), ``fit`` identifies the platform and writes a calibrated configuration (the
explicit geometry, the mount and boresight alignment, the posterior covariance, provenance), ``check``
gives the residuals of a configuration against measurements without fitting. The reports are
:mod:`tracker.cli.calibrate_report`.
"""

import math

from tracker.cli.common import add_common, load
from tracker.exceptions import ConfigError

POSE_SIGMA_MM = 0.02
POSE_SIGMA_DEG = math.degrees(20e-6)  # 20 urad
SIGHTING_SIGMA_ARCSEC = 2.0
CHECK_RMS_SIGMA = 1.5  # noise alone: RMS 1 +- 1 / sqrt(2 x rows x dimension); 1.5 is > 5 of those for 10 sightings
CHECK_ROW_SIGMA = 3.0
ARCSEC = math.pi / 180.0 / 3600.0


def add_parser(verbs):
    from tracker.cli.calibrate_report import run_check, run_fit

    calibrate = verbs.add_parser(
        "calibrate", help="identify the real platform from star sightings or laser-tracker poses",
        description="Identify the platform as built (its 42 geometric parameters: base and platform joints, leg "
        "offsets; the mount's alignment in ENU; the boresight's direction; the star camera's roll) from star "
        "sightings, satellite sightings or laser-tracker poses, so that its geometric errors leave the pointing "
        "budget.")
    actions = calibrate.add_subparsers(dest="calibrate_verb", required=True, metavar="ACTION")
    _add_plan(actions)
    _add_simulate(actions)
    fit = actions.add_parser(
        "fit", help="identify the platform from measurements; write a calibrated configuration",
        description="Nonlinear least squares (scipy least_squares) of the platform's parameters to the "
        "measurements, with the drawing (the configured platform) and the [calibration] / [error_budget] "
        "tolerances as the prior: what the data cannot see stays at the drawing. Reports the residuals before "
        "and after, the identifiable combinations (singular values of the scaled Jacobian, its condition), what "
        "the measurements cannot see, and the predicted boresight error over the cone; writes the explicit "
        "geometry, the mount and boresight alignment, the posterior covariance and provenance as a configuration.")
    add_common(fit, orientation=False)
    fit.add_argument("measurements", metavar="FILE", help="laser-tracker poses or sightings (CSV)")
    fit.add_argument("--out", metavar="FILE", required=True, help="the calibrated configuration to write (TOML)")
    fit.add_argument("--robust", action="store_true",
                     help="find outliers with a soft-L1 loss first, name them and leave them out")
    fit.add_argument("--outlier-sigma", type=float, default=3.0, help="the outliers' threshold in sigma (default 3)")
    fit.add_argument("--plot", metavar="FILE.png", help="residual vectors on a sky map and the singular values")
    _add_sighting_options(fit)
    fit.set_defaults(run=run_fit)
    check = actions.add_parser(
        "check", help="residuals of a configuration against measurements, without fitting; exit 1 if they fail",
        description="The residuals of a configuration (e.g. last week's calibration) against measurements "
        "(e.g. tonight's): RMS, max and per row, in sigma and in physical units. Exit status: 0 when the "
        "configuration reproduces the measurements (RMS within --max-rms-sigma and no row beyond "
        "--row-max-sigma), 1 when it does not (recalibrate), 2 for an error.")
    add_common(check, orientation=False)
    given = check.add_mutually_exclusive_group(required=True)
    given.add_argument("--sightings", metavar="FILE", help="star or satellite sightings (CSV)")
    given.add_argument("--poses", metavar="FILE", help="laser-tracker poses (CSV)")
    check.add_argument("--max-rms-sigma", metavar="S", type=float, default=CHECK_RMS_SIGMA,
                       help=f"exit 1 when the residuals' RMS is above S sigma (default {CHECK_RMS_SIGMA:g}: a "
                       "calibration that holds has about 1)")
    check.add_argument("--row-max-sigma", metavar="S", type=float, default=CHECK_ROW_SIGMA,
                       help=f"exit 1 when a row's residual is beyond S sigma (default {CHECK_ROW_SIGMA:g})")
    _add_sighting_options(check)
    check.set_defaults(run=run_check)
    return calibrate


def _add_sighting_options(parser):
    parser.add_argument("--sigma-arcsec", type=float, default=SIGHTING_SIGMA_ARCSEC,
                        help=f"1 sigma of dx and dy for sightings without sigma_arcsec (default "
                        f"{SIGHTING_SIGMA_ARCSEC:g})")
    satellite = parser.add_argument_group("satellite sightings (rows with no star): the target's orbit")
    satellite.add_argument("--tle", metavar="FILE", help="TLE or OMM file (default: orbit.tle_file, or the shipped "
                           "synthetic CubeSat)")
    satellite.add_argument("--oem", metavar="FILE", help="CCSDS OEM ephemeris instead of a TLE")
    satellite.add_argument("--satellite", metavar="NAME|NUMBER", help="satellite name or catalogue number")


def _add_plan(actions):
    plan = actions.add_parser(
        "plan", help="propose N star sightings for a night (or N laser-tracker poses) that make the platform "
        "observable",
        description="Propose N star sightings for a night at the station (--sightings: bright stars above the "
        "mask, away from the Sun and Moon, in a dark sky, reachable within every limit) or N laser-tracker poses "
        "(--poses: reachable poses about home), chosen for the largest information (greedy D-optimal on the "
        "scaled identification Jacobian; the noise-amplification index is reported) and ordered for short "
        "slews. Writes the schedule as CSV (the legs to hold, the target, the time) and, with --out, as a "
        "recording tracker track can execute (each pose held for --dwell-s, quintic slews between them timed "
        "for --rate: the cubic the controller executes between the samples within 90 % of the leg limits), "
        "re-checked as tracker track re-checks it before it is written.")
    add_common(plan, orientation=False)
    what = plan.add_mutually_exclusive_group(required=True)
    what.add_argument("--sightings", type=int, metavar="N", help="N star sightings")
    what.add_argument("--poses", type=int, metavar="N", help="N laser-tracker poses")
    plan.add_argument("--csv", metavar="FILE", required=True, help="the schedule to write (CSV)")
    plan.add_argument("--out", metavar="FILE.mcap", help="also write the schedule as a recording for tracker track")
    plan.add_argument("--dwell-s", type=float, default=10.0, help="time each pose is held (default 10)")
    plan.add_argument("--rate", metavar="HZ", type=float, default=10.0,
                      help="samples per second of the recording; the slews are timed for it (default 10)")
    stars = plan.add_argument_group("sightings")
    stars.add_argument("--start", metavar="ISO8601|now", help="when the sightings start (default: now)")
    stars.add_argument("--sigma-arcsec", type=float, default=SIGHTING_SIGMA_ARCSEC,
                       help=f"the camera's 1 sigma, for the choice (default {SIGHTING_SIGMA_ARCSEC:g})")
    stars.add_argument("--vmag-max", type=float, default=5.5,
                       help="faintest star (V; default 5.5, the whole shipped catalogue)")
    stars.add_argument("--moon-min-deg", type=float, default=15.0, help="closest to the Moon (default 15)")
    stars.add_argument("--sun-max-elevation-deg", type=float, default=-12.0,
                       help="the sky must be this dark: the Sun below this elevation (default -12, nautical)")
    poses = plan.add_argument_group("poses")
    poses.add_argument("--seed", type=int, default=1, help="seed of the candidate poses (default 1)")
    poses.add_argument("--candidates", type=int, default=2000, help="candidate poses to choose from (default 2000)")
    poses.add_argument("--translation-mm", type=float, default=50.0,
                       help="poses' centres within +-this of home on each axis (default 50)")
    poses.add_argument("--yaw-deg", type=float, default=10.0, help="poses' yaw within +-this (default 10)")
    poses.add_argument("--sigma-mm", type=float, default=POSE_SIGMA_MM,
                       help=f"the tracker's 1 sigma per coordinate, for the choice (default {POSE_SIGMA_MM:g})")
    poses.add_argument("--sigma-deg", type=float, default=POSE_SIGMA_DEG,
                       help=f"the tracker's 1 sigma per rotation component (default {POSE_SIGMA_DEG:.6g}: 20 urad)")
    plan.set_defaults(run=run_plan)


def _add_simulate(actions):
    simulate = actions.add_parser(
        "simulate", help="write the measurements a true platform would give for a schedule, with noise",
        description="Rehearse a calibration: a true platform drawn from the [calibration] tolerances (seeded) or "
        "taken from --truth-config holds the schedule's legs; write what the laser tracker or the star camera "
        "would measure, with Gaussian noise.")
    add_common(simulate, orientation=False)
    simulate.add_argument("--schedule", metavar="FILE", required=True, help="a schedule of tracker calibrate plan")
    simulate.add_argument("--out", metavar="FILE", required=True, help="the measurements to write (CSV)")
    simulate.add_argument("--seed", type=int, default=1, help="seed of the truth and of the noise (default 1)")
    simulate.add_argument("--truth-config", metavar="FILE", help="the true platform (instead of drawing one)")
    simulate.add_argument("--truth-out", metavar="FILE", help="also write the true platform as a configuration")
    simulate.add_argument("--sigma-mm", type=float, default=POSE_SIGMA_MM,
                          help=f"laser tracker's 1 sigma per coordinate (default {POSE_SIGMA_MM:g})")
    simulate.add_argument("--sigma-deg", type=float, default=POSE_SIGMA_DEG,
                          help=f"laser tracker's 1 sigma per rotation component (default {POSE_SIGMA_DEG:.6g}: "
                          "20 urad)")
    _add_sighting_options(simulate)
    simulate.set_defaults(run=run_simulate)


# --- shared --------------------------------------------------------------------------------------------------


def read_rows(path, schedule=False, station=None):
    """The measurement (or schedule) rows of a CSV file; with ``station`` (the configuration's), sightings made
    at another station (their ``# station:`` comment) are refused, and a nearby one is warned of
    (:func:`~tracker.calibrate.measurements.station_mismatch`)."""
    from tracker.calibrate.measurements import (
        SightingRows,
        parse_measurements,
        parse_schedule,
        recorded_station,
        station_mismatch,
    )
    from tracker.cli.common import warn
    from tracker.exceptions import MeasurementError
    from tracker.files import read_text

    text = read_text(path, MeasurementError, "measurements")
    rows = (parse_schedule if schedule else parse_measurements)(text, str(path))
    if station is not None and isinstance(rows, SightingRows):
        recorded = recorded_station(text, str(path))
        if recorded is not None:
            line = station_mismatch(recorded, station, str(path))
            if line:
                warn([line])
    return rows


def positive(value, name):
    if not (math.isfinite(value) and value > 0.0):
        raise ConfigError(f"{name}: must be > 0, got {value:g}")


def platform_model(config):
    from tracker.calibrate.model import PlatformModel

    return PlatformModel.of(config.hexapod, config.station)


def targets(config, rows, args):
    """Return ``(directions (N, 3) ENU, sigma_rad (N,), what)`` of sighting rows: stars, or the satellite of the
    orbit options (its orbit term added to the camera's sigma in quadrature)."""
    import numpy as np

    from tracker.calibrate.targets import satellite_directions, star_directions
    from tracker.sky.earth import earth_orientation

    positive(args.sigma_arcsec, "--sigma-arcsec")
    sigma = np.where(np.isnan(rows.sigma_rad), args.sigma_arcsec * ARCSEC, rows.sigma_rad)
    if not rows.satellite:
        return star_directions(rows, config.station, earth_orientation(config.earth)), sigma, "stars"
    from tracker.cli.common import chosen_sets, element_sets, observations
    from tracker.cli.plan import orbit_uncertainty

    sets = element_sets(args, config)
    element_set = chosen_sets(args, config, sets)[0]
    observation = observations(config, [element_set])[0]
    args.orbit_uncertainty = None
    model, source = orbit_uncertainty(args, config, sets, element_set, observation.timescale)
    direction, orbit = satellite_directions(rows, observation, model)
    return direction, np.hypot(sigma, orbit), source.format(age="its age")


def problem_of(config, rows, args):
    """Return ``(model, problem, note)``: the measurements ``rows`` as residuals of the configuration's platform."""
    from tracker.calibrate.fit import PoseProblem, SightingProblem
    from tracker.calibrate.measurements import PoseRows

    model = platform_model(config)
    if isinstance(rows, PoseRows):
        return model, PoseProblem(model, rows), ""
    direction, sigma, what = targets(config, rows, args)
    note = "" if what == "stars" else f"the satellite from {what}, its orbit term added to each row's sigma"
    return model, SightingProblem(model, rows, direction, sigma), note


def with_parameters(config, model, theta, calibration=None, source="tracker calibrate"):
    """The configuration with the platform of parameters ``theta``: explicit geometry, mount, boresight, and the
    camera's roll (``[calibration]`` ``camera_roll_angle_deg``; ``calibration``: the ``[calibration]`` to
    write it in, default the configuration's)."""
    from dataclasses import replace

    from tracker.calibrate.model import mount_angles_deg

    state = model.state(theta)
    yaw, tilt, azimuth = mount_angles_deg(state.enu_from_base)
    station = replace(config.station, mount_yaw_deg=yaw, mount_tilt_deg=tilt, mount_tilt_azimuth_deg=azimuth)
    calibration = replace(calibration or config.calibration, camera_roll_angle_rad=state.roll_rad)
    return config.overridden(source, geometry=state.geometry, station=station, calibration=calibration)


def command_files(args, config, *more):
    """Every file the command reads (its options', its configuration's ``finals_file``, ``tle_file``,
    ``oem_file``, the shipped ones) and ``more``: what no output of it may replace."""
    from tracker.cli.common import command_inputs

    inputs = command_inputs(args, config)
    for path in more:
        inputs.add(path)
    return inputs


# --- plan ----------------------------------------------------------------------------------------------------


def run_plan(args, out):
    from tracker.files import check_output

    config = load(args)
    positive(args.dwell_s, "--dwell-s")
    positive(args.rate, "--rate")
    for path in (args.csv, args.out):
        if path:
            check_output(path, inputs=command_files(args, config))
    if args.csv and args.out and args.csv == args.out:
        raise ConfigError("--csv and --out: give two different files")
    document, schedule = (_plan_poses if args.poses is not None else _plan_sightings)(args, config)
    if args.out:
        from tracker.record.schedule import write_schedule

        document["recording"] = write_schedule(args.out, schedule, config.hexapod, config, args.rate,
                                               inputs=command_files(args, config))
    from tracker.cli.render import dumps

    text = document.pop("text")
    if args.json:
        print(dumps(document), file=out)
    else:
        print("\n".join(text + ([f"Wrote {args.out}: {document['recording']['messages']} messages, the schedule for "
                                 f"tracker track --replay {args.out}."] if args.out else [])), file=out)
    return 0


def _pose_schedule(hexapod, lengths, position, rotation, time_ns, dwell_s, kind):
    from tracker.record.schedule import Schedule

    return Schedule(kind=kind, time_ns=time_ns, lengths_m=lengths, position_m=position, rotation=rotation,
                    dwell_s=dwell_s)


def _plan_poses(args, config):
    import numpy as np

    from tracker.calibrate.fit import PoseProblem
    from tracker.calibrate.measurements import PoseRows, format_poses
    from tracker.calibrate.observe import (
        candidate_poses,
        greedy_d_optimal,
        noise_amplification,
        order_short_slews,
        timed,
    )
    from tracker.cli.common import now_utc, requested_start
    from tracker.files import write_output
    from tracker.hexapod.kinematics import leg_lengths_m
    from tracker.record.schedule import grid_slew
    from tracker.timeutil import utc_ns

    for value, name in ((args.sigma_mm, "--sigma-mm"), (args.sigma_deg, "--sigma-deg"),
                        (args.translation_mm, "--translation-mm")):
        positive(value, name)
    if args.poses < 1 or args.candidates < args.poses:
        raise ConfigError(f"--poses: must be within [1, --candidates {args.candidates}], got {args.poses}")
    hexapod, model = config.hexapod, platform_model(config)
    rng = np.random.default_rng(args.seed)
    r, q = candidate_poses(hexapod, rng, args.candidates, args.translation_mm * 1e-3, math.radians(args.yaw_deg))
    if len(r) < args.poses:
        raise ConfigError(f"--poses {args.poses}: only {len(r)} of the candidate poses are within the limits: give "
                          "a smaller --translation-mm or --yaw-deg, or more --candidates")
    legs = leg_lengths_m(r, q, hexapod.geometry)
    sigma = np.full(len(r), args.sigma_mm * 1e-3), np.full(len(r), math.radians(args.sigma_deg))
    candidates = PoseRows("candidates", np.arange(len(r)), None, legs, r, q, *sigma)
    _, jac = PoseProblem(model, candidates).residuals(model.nominal_vector)
    blocks = jac @ model.scale
    chosen = greedy_d_optimal(blocks, args.poses)
    home = leg_lengths_m(np.array([hexapod.geometry.home_position_m]), np.eye(3)[None], hexapod.geometry)[0]
    chosen = chosen[order_short_slews(legs[chosen], home)]
    start = requested_start(args) or now_utc()
    home_pose = (np.asarray(hexapod.geometry.home_position_m, dtype=float), np.eye(3))
    time_ns, _ = timed(hexapod.geometry, hexapod.limits, home_pose, r[chosen], q[chosen], utc_ns(start), args.dwell_s,
                       slew=grid_slew(args.rate))
    geometric = blocks[chosen].reshape(-1, blocks.shape[2])[:, :42]
    rows = PoseRows(args.csv, np.arange(len(chosen)) + 1, time_ns, legs[chosen], r[chosen], q[chosen],
                    sigma[0][chosen], sigma[1][chosen])
    comments = [f"tracker calibrate plan --poses {args.poses}: laser-tracker poses of {config.described_source()}",
                f"hold each pose {args.dwell_s:g} s from utc (t_s: from the first); legs in mm, the pose of the "
                "platform centre in the base frame, R = Rz(w) Ry(v) Rx(u)"]
    write_output(args.csv, format_poses(rows, comments, measured=False, t_s=(time_ns - time_ns[0]) / 1e9),
                 inputs=command_files(args, config))
    singular = np.linalg.svd(geometric, compute_uv=False)
    duration = (time_ns[-1] - time_ns[0]) / 1e9 + args.dwell_s
    document = {"kind": "laser-tracker poses", "poses": int(len(chosen)), "csv": args.csv,
                "candidates_within_limits": int(len(r)), "dwell_s": args.dwell_s, "duration_s": float(duration),
                "condition_geometric": float(singular[0] / singular[-1]),
                "noise_amplification_index": noise_amplification(geometric),
                "singular_values": [float(v) for v in singular]}
    document["text"] = [
        f"Wrote {args.csv}: {len(chosen)} laser-tracker poses of {len(r)} candidates within every limit, held "
        f"{args.dwell_s:g} s each ({duration / 60:.1f} min with the slews).",
        f"Scaled identification Jacobian of the 42 geometric parameters: condition "
        f"{document['condition_geometric']:.1f}, noise-amplification index "
        f"{document['noise_amplification_index']:.3g}."]
    return document, _pose_schedule(hexapod, legs[chosen], r[chosen], q[chosen], time_ns, args.dwell_s,
                                    "laser-tracker poses")


def _plan_sightings(args, config):
    import numpy as np

    from tracker.calibrate.measurements import station_line
    from tracker.calibrate.observe import noise_amplification, plan_sightings, star_filter
    from tracker.cli.common import now_utc, requested_start
    from tracker.files import write_output
    from tracker.hexapod.attitude import angles_from_direction
    from tracker.record.schedule import grid_slew
    from tracker.sky.earth import earth_orientation, load_ephemeris
    from tracker.sky.stars import load_catalogue
    from tracker.timeutil import iso_ns, utc_ns

    for value, name in ((args.sigma_arcsec, "--sigma-arcsec"),):
        positive(value, name)
    if args.sightings < 1:
        raise ConfigError(f"--sightings: must be >= 1, got {args.sightings}")
    hexapod, station, model = config.hexapod, config.station, platform_model(config)
    earth, ephemeris, catalogue = earth_orientation(config.earth), load_ephemeris(), load_catalogue()
    start = requested_start(args) or now_utc()

    visible = star_filter(station, earth, catalogue, ephemeris, min_elevation_deg=station.elevation_mask_deg,
                          sun_min_deg=station.sun_exclusion_deg, moon_min_deg=args.moon_min_deg,
                          vmag_max=args.vmag_max, sun_max_elevation_deg=args.sun_max_elevation_deg,
                          double_within_arcsec=30.0)

    first = int(utc_ns(start))
    if not len(visible(first)):
        raise ConfigError(f"--start {iso_ns(first, 0)}: no usable star at {station.name} then (the Sun above "
                          f"{args.sun_max_elevation_deg:g} deg, or none brighter than V {args.vmag_max:g} above the "
                          "mask): give a time in the night")
    stars, time_ns, legs, r, q, blocks = plan_sightings(model, hexapod, station, earth, first, args.sightings,
                                                        args.dwell_s, args.sigma_arcsec * ARCSEC, visible,
                                                        catalogue, ephemeris, slew=grid_slew(args.rate))
    alpha, beta = angles_from_direction(q[:, :, 2])
    lines = [f"# tracker calibrate plan --sightings {args.sightings}: star sightings of {config.described_source()} "
             f"at {station.name}",
             f"# hold each pose {args.dwell_s:g} s from utc, the star (HR number; name for reading) near the "
             "boresight; alpha, beta of the platform (base frame)",
             f"# {station_line(station)}",
             "utc,t_s,l1_mm,l2_mm,l3_mm,l4_mm,l5_mm,l6_mm,star,name,alpha_deg,beta_deg"]
    for k in range(len(stars)):
        name = catalogue.name[stars[k]].replace(",", " ")
        lines.append(",".join([iso_ns(time_ns[k], 3), f"{(time_ns[k] - time_ns[0]) / 1e9:.3f}",
                               *(f"{v:.6f}" for v in legs[k] * 1e3), f"HR {catalogue.number[stars[k]]}", name,
                               f"{math.degrees(alpha[k]):.6f}", f"{math.degrees(beta[k]):.6f}"]))
    write_output(args.csv, "\n".join(lines) + "\n", inputs=command_files(args, config))
    a = blocks.reshape(-1, blocks.shape[2])
    singular = np.linalg.svd(a, compute_uv=False)
    seen = singular[singular >= 1.0]
    duration = (time_ns[-1] - time_ns[0]) / 1e9 + args.dwell_s
    document = {"kind": "star sightings", "sightings": int(len(stars)), "csv": args.csv, "start_utc": iso_ns(first, 3),
                "first_utc": iso_ns(time_ns[0], 3), "end_utc": iso_ns(int(time_ns[-1] + args.dwell_s * 1e9), 3),
                "duration_s": float(duration), "dwell_s": args.dwell_s,
                "stars": [catalogue.label(i) for i in stars], "seen": int(len(seen)),
                "condition_seen": float(seen[0] / seen[-1]) if len(seen) else None,
                "noise_amplification_index": noise_amplification(a), "singular_values": [float(v) for v in singular]}
    document["text"] = [
        f"Wrote {args.csv}: {len(stars)} star sightings from {document['first_utc']} to {document['end_utc']} "
        f"({duration / 60:.1f} min), held {args.dwell_s:g} s each, ordered for short slews.",
        f"The scaled Jacobian sees {len(seen)} combinations better than the drawing (condition "
        f"{document['condition_seen'] or math.inf:.3g}); stars: {', '.join(catalogue.name[i] for i in stars[:8])}"
        + (" ..." if len(stars) > 8 else "")]
    return document, _pose_schedule(hexapod, legs, r, q, time_ns, args.dwell_s, "star sightings")


# --- simulate ------------------------------------------------------------------------------------------------


def run_simulate(args, out):
    import numpy as np

    from tracker.calibrate.measurements import PoseRows, format_poses, format_sightings, station_line
    from tracker.calibrate.simulate import (
        configured_truth,
        drawn_truth,
        sighting_rows,
        simulate_poses,
        simulated_offsets_rad,
    )
    from tracker.cli.config import load_config
    from tracker.cli.render import dumps
    from tracker.files import check_output, write_output

    config = load(args)
    positive(args.sigma_mm, "--sigma-mm")
    positive(args.sigma_deg, "--sigma-deg")
    inputs = command_files(args, config, args.schedule, args.truth_config)
    check_output(args.out, inputs=inputs)
    if args.truth_out:
        check_output(args.truth_out, inputs=command_files(args, config, args.schedule, args.truth_config, args.out))
    schedule = read_rows(args.schedule, schedule=True, station=config.station)
    model = platform_model(config)
    rng = np.random.default_rng(args.seed)
    if args.truth_config:
        truth_config = load_config(args.truth_config)
        truth = configured_truth(model, truth_config.geometry, truth_config.station.base_from_enu().T,
                                 truth_config.calibration.camera_roll_angle_rad)
        truth_source = str(args.truth_config)
    else:
        truth = drawn_truth(model, config.hexapod, rng)
        truth_source = f"drawn from the tolerances with --seed {args.seed}"
    noise = np.random.default_rng(args.seed + 1)
    if isinstance(schedule, PoseRows):
        measured = simulate_poses(model, truth, schedule.lengths_m, (schedule.position_m, schedule.rotation),
                                  args.sigma_mm * 1e-3, math.radians(args.sigma_deg), noise, schedule.time_ns, args.out)
        comments = [f"tracker calibrate simulate: laser-tracker poses of a true platform {truth_source}",
                    f"schedule {args.schedule}; noise 1 sigma {args.sigma_mm:g} mm per coordinate, {args.sigma_deg:g} "
                    "deg per rotation component"]
        text = format_poses(measured, comments)
    else:
        from dataclasses import replace

        from tracker.calibrate.targets import row_weather

        pressure, temperature = row_weather(schedule, config.station)  # what the sky had: written with the rows
        schedule = replace(schedule, pressure_hpa=pressure, temperature_c=temperature)
        direction, sigma, what = targets(config, schedule, args)
        offsets = simulated_offsets_rad(model, truth, schedule.lengths_m, direction, sigma, noise)
        measured = sighting_rows(schedule, offsets, np.full(len(schedule), args.sigma_arcsec * ARCSEC), args.out)
        comments = [f"tracker calibrate simulate: {measured.kind} of a true platform {truth_source}",
                    f"schedule {args.schedule}; camera noise 1 sigma {args.sigma_arcsec:g} arcsec"
                    + ("" if what == "stars" else f", and the orbit term of {what}"),
                    station_line(config.station)]
        text = format_sightings(measured, comments)
    write_output(args.out, text, inputs=inputs)
    if args.truth_out:
        truth_config = with_parameters(config, model, truth, source="tracker calibrate simulate")
        write_output(args.truth_out, f"# The true platform of a rehearsal: {truth_source}\n" + truth_config.to_toml(),
                     inputs=inputs)
    document = {"kind": measured.kind, "rows": len(measured), "out": args.out, "truth": truth_source,
                "truth_out": args.truth_out}
    if args.json:
        print(dumps(document), file=out)
    else:
        print(f"Wrote {args.out}: {len(measured)} {measured.kind} of a true platform {truth_source}"
              + (f"; the truth in {args.truth_out}" if args.truth_out else "") + ".", file=out)
    return 0
