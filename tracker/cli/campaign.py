"""``tracker campaign``: every pass of a catalogue over a network of stations, judged, scheduled per station,
on a local process pool or a Dask cluster; the outputs in ``--out DIR`` (:mod:`tracker.campaign`)."""

import argparse
import datetime as dt
import math
import os

from tracker.cli.common import Progress, add_common, load, now_utc, warn
from tracker.exceptions import ConfigError

MAX_DAYS = 366.0


def add_parser(verbs):
    p = verbs.add_parser("campaign", help="every pass of a catalogue over a network of stations, scheduled",
                         description="Find and judge every pass of every satellite over every station, schedule "
                         "one platform per station (maximising the priority-weighted tracked time), and write "
                         "schedule.json/.csv, an iCalendar file and a Gantt plot per station into --out.")
    add_common(p)
    p.add_argument("--tle", metavar="FILE", action="append",
                   help="catalogue: TLE or OMM (JSON/CSV) file of many satellites, or an OEM (repeatable; default: "
                   "orbit.tle_file, or the shipped sample)")
    p.add_argument("--oem", metavar="FILE", action="append", help="a CCSDS OEM ephemeris, one satellite (repeatable)")
    p.add_argument("--stations", metavar="STATIONS.toml", required=True,
                   help="[[station]] tables: the keys of [station], and optionally config = \"FILE\" (its platform)")
    p.add_argument("--start", metavar="ISO8601|now", help="start of the campaign (default: now)")
    p.add_argument("--days", metavar="N", type=float, default=1.0, help="length of the campaign (default 1)")
    p.add_argument("--night", metavar="DEG", type=float,
                   help="track only while the Sun is below DEG altitude at the station (e.g. -12)")
    p.add_argument("--moon-min-deg", metavar="DEG", type=float, help="keep the boresight DEG from the Moon")
    p.add_argument("--min-max-elevation-deg", metavar="DEG", type=float, default=0.0,
                   help="reject passes culminating below DEG")
    p.add_argument("--max-age-days", metavar="DAYS", type=float,
                   help="reject passes whose element set is older at culmination (default: orbit.max_age_days)")
    p.add_argument("--closures", metavar="FILE",
                   help="laser-clearinghouse closures: lines 'target, station, start, stop'")
    p.add_argument("--priorities", metavar="FILE", help="lines 'satellite, priority' (default priority 1)")
    p.add_argument("--min-track-s", metavar="S", type=float, default=10.0,
                   help="shortest tracked window worth a pass (default 10)")
    p.add_argument("--settle-s", metavar="S", type=float, default=30.0,
                   help="time after a return before the next approach (default 30)")
    p.add_argument("--allow-violations", action="store_true",
                   help="schedule passes whose window's extremes break a limit (their plans say where)")
    p.add_argument("--strict-budget", action="store_true",
                   help="reject passes whose pointing budget at culmination leaves eq. (23)")
    p.add_argument("--rate", metavar="HZ", type=float, help="plan samples per second (default plan.rate_hz)")
    p.add_argument("--out", metavar="DIR", default="campaign", help="output folder (default campaign)")
    p.add_argument("--plans", metavar="DIR", help="also write the full plan (MCAP) of every scheduled pass here")
    p.add_argument("--overwrite", action="store_true",
                   help="replace --out and --plans folders that hold another campaign's outputs")
    p.add_argument("--no-gantt", action="store_true", help="no Gantt plots (they need matplotlib)")
    p.add_argument("--workers", metavar="N", type=int, help="local worker processes (default: every core)")
    p.add_argument("--dask", metavar="ADDRESS", help="run on the Dask scheduler at ADDRESS (tcp://HOST:PORT)")
    p.add_argument("--exact-limit", metavar="N", type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument("--allow-stale", action="store_true",
                   help="Earth orientation beyond earth_orientation.max_ut1_uncertainty_ms is accepted")
    p.set_defaults(run=run)


def _check_options(args):
    if not 0.0 < args.days <= MAX_DAYS:
        raise ConfigError(f"--days: must be within (0, {MAX_DAYS:g}], got {args.days:g}")
    for option, value, low, high in (("--min-track-s", args.min_track_s, 0.0, 3600.0),
                                     ("--settle-s", args.settle_s, 0.0, 3600.0),
                                     ("--min-max-elevation-deg", args.min_max_elevation_deg, -5.0, 90.0),
                                     ("--night", args.night, -90.0, 90.0), ("--moon-min-deg", args.moon_min_deg,
                                                                            0.0, 180.0),
                                     ("--max-age-days", args.max_age_days, 0.0, 1e4)):
        if value is not None and not (math.isfinite(value) and low <= value <= high):
            raise ConfigError(f"{option}: must be within [{low:g}, {high:g}], got {value:g}")
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers: must be >= 1, got {args.workers}")
    if args.workers is not None and args.dask:
        raise ConfigError("--workers and --dask: the Dask cluster has its own workers; give one of them")
    if args.exact_limit is not None and args.exact_limit < 1:
        raise ConfigError(f"--exact-limit: must be >= 1, got {args.exact_limit}")


def _catalogue(args, config):
    """Return ``(sources, files, notes)``: the orbit sources of the catalogue, the files read, the notes."""
    from tracker.campaign.catalogue import unique_sources
    from tracker.exceptions import ElementsError
    from tracker.files import read_text
    from tracker.shipped import shipped_file
    from tracker.sky.elements import SAMPLE_NAME, parse_elements, read_elements, shipped_sample
    from tracker.sky.ephemeris import read_ephemeris
    from tracker.text import note_values

    sources, files = [], []
    for path in args.tle or []:
        text = read_text(path, ElementsError, "elements")
        head = text.lstrip("\ufeff").lstrip()[:400]
        if "CCSDS_OEM_VERS" in head or "<oem" in head:
            sources.append(read_ephemeris(path))
        else:
            sources += parse_elements(text, str(path))
        files.append(("catalogue", path))
    for path in args.oem or []:
        sources.append(read_ephemeris(path))
        files.append(("catalogue", path))
    if not files:
        if config.orbit.oem_file is not None:
            sources, files = [read_ephemeris(config.orbit.oem_file)], [("catalogue", config.orbit.oem_file)]
        elif config.orbit.tle_file is not None:
            sources, files = read_elements(config.orbit.tle_file), [("catalogue", config.orbit.tle_file)]
        else:
            sources, files = shipped_sample(), [("catalogue", shipped_file("data", SAMPLE_NAME))]
    for source in sources:
        note_values(source.name, getattr(source, "object_id", None))
    sources, notes = unique_sources(sources)
    return sources, files, notes


def _setups(stations, args):
    """Return the :class:`~tracker.campaign.stations.StationSetup` of each ``(station, config, where)``."""
    from dataclasses import replace

    from tracker.campaign.stations import StationSetup
    from tracker.exceptions import SettingError

    setups = []
    for index, (station, config, where) in enumerate(stations):
        if args.rate is not None:
            try:
                config = config.overridden(f"--rate {args.rate:g}", plan=replace(config.plan, rate_hz=args.rate))
            except SettingError as exc:
                raise ConfigError(f"--rate: {exc.rule}") from None
        if getattr(args, "orientation", None) and config.attitude.convention.value != args.orientation:
            from tracker.hexapod.attitude import Convention

            config = config.overridden(f"--orientation {args.orientation}", attitude=replace(
                config.attitude, convention=Convention(args.orientation)))
        setups.append((StationSetup(index=index, name=station.name, station=station, hexapod=config.hexapod,
                                    pointing=config.pointing, plan=config.plan, orbit=config.orbit,
                                    earth=config.earth,
                                    ephemeris_sigma_m=config.orbit_uncertainty_source.ephemeris_sigma_m,
                                    config_toml=config.to_toml(), config_source=config.described_source(),
                                    where=where, acquisition=config.acquisition), config))
    return setups


def _orbit_models(setups, satellites, sources_all):
    """``{(station, satellite): (model, phrase)}`` for element sets, as ``tracker plan`` makes them."""
    from tracker.cli.plan import orbit_uncertainty

    class _Args:
        orbit_uncertainty = None

    models = {}
    for setup, config in setups:
        for satellite in satellites:
            if satellite.source.kind != "OEM":
                models[(setup.index, satellite.index)] = orbit_uncertainty(_Args(), config, sources_all,
                                                                           satellite.source)
    return models


def run(args, out):
    from tracker.campaign.catalogue import Satellite, parse_priorities
    from tracker.campaign.closures import parse_closures
    from tracker.campaign.engine import DaskEngine, PoolEngine
    from tracker.campaign.judge import Constraints
    from tracker.campaign.store import WorkFolder, check_folder, check_replace, digest
    from tracker.campaign.work import Context
    from tracker.cli.campaign_inputs import read_stations
    from tracker.cli.common import command_inputs, requested_start
    from tracker.files import read_text
    from tracker.sky.earth import check_coverage, earth_orientation, package_finals_path
    from tracker.timeutil import utc_ns

    _check_options(args)
    config = load(args)
    stations = read_stations(args.stations, config)
    sources, files, notes = _catalogue(args, config)
    names = [s.name for s, _, _ in stations]
    satellites = [Satellite(i, s) for i, s in enumerate(sources)]
    if args.priorities:
        priorities = parse_priorities(read_text(args.priorities, ConfigError, "priorities"), args.priorities,
                                      satellites)
        satellites = [Satellite(s.index, s.source, priorities.get(s.index, s.priority)) for s in satellites]
    closures = (parse_closures(read_text(args.closures, ConfigError, "closures"), args.closures, satellites, names)
                if args.closures else [])
    # the outputs: checked before any work
    inputs = list(command_inputs(args, config)) + [(args.stations, "--stations"), (args.closures, "--closures"),
                                                   (args.priorities, "--priorities")]
    inputs += [(path, "--tle/--oem") for _, path in files] + [(c.source, f"config of {w}") for _, c, w in stations]
    check_folder("--out", args.out, inputs)
    if args.plans:
        check_folder("--plans", args.plans, inputs)
        if os.path.realpath(args.plans) == os.path.realpath(args.out):
            raise ConfigError(f"--plans {args.plans}: is the --out folder; give each its own folder")
    if not args.no_gantt:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise ConfigError("the Gantt plots need matplotlib: pip install 'hexapod-tracker[plot]' (or give "
                              "--no-gantt)") from None
    start = requested_start(args)
    if start is None:
        start = now_utc()
        if all(s.sample for s in sources) and abs(sources[0].age_days(start)) > config.orbit.max_age_days:
            start = sources[0].epoch_utc
            notes.append(f"start: the epoch of the shipped sample ({start:%Y-%m-%dT%H:%M:%SZ}), since now is beyond "
                         "its validity (give --start to choose)")
    end = start + dt.timedelta(days=args.days)
    setups = _setups(stations, args)
    finals = []
    for setup, _ in setups:
        if setup.earth not in [e for e, _ in finals]:
            earth = earth_orientation(setup.earth)
            check_coverage(earth, start, end, setup.earth, args.allow_stale, "the campaign")
            finals.append((setup.earth, setup.earth.finals_file or package_finals_path()[0]))
    warn(notes, "note")
    constraints = Constraints(night_sun_max_deg=args.night, moon_min_deg=args.moon_min_deg,
                              min_max_elevation_deg=args.min_max_elevation_deg, max_age_days=args.max_age_days,
                              min_track_s=args.min_track_s, settle_s=args.settle_s,
                              allow_violations=args.allow_violations, strict_budget=args.strict_budget)
    options = {"start_ns": utc_ns(start), "end_ns": utc_ns(end), "constraints": constraints,
               "stations": [(s.name, s.config_toml, s.config_source) for s, _ in setups],
               "priorities": [s.priority for s in satellites], "exact_limit": args.exact_limit}
    hashed = files + [("stations", args.stations)] + [("earth", path) for _, path in finals]
    hashed += [(role, path) for role, path in (("closures", args.closures), ("priorities", args.priorities)) if path]
    key = digest(hashed, options)
    check_replace(args.out, args.plans, key, args.overwrite)
    context = Context(digest=key, start_ns=utc_ns(start), end_ns=utc_ns(end), satellites=tuple(satellites),
                      stations=tuple(s for s, _ in setups), constraints=constraints, closures=tuple(closures),
                      orbit_models=_orbit_models(setups, satellites, sources))
    engine = DaskEngine(args.dask) if args.dask else PoolEngine(args.workers)
    from tracker.cli.campaign_run import execute

    report = execute(args, context, engine, WorkFolder(args.out, key, {"files": [str(p) for _, p in hashed],
                                                                         "options": options}),
                     Progress("campaign"))
    from tracker.cli.campaign_render import summary_text
    from tracker.cli.render import dumps

    print(dumps(report) if args.json else summary_text(report), file=out)
    return 0
