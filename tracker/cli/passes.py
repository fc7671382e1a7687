"""``tracker passes``: the passes of one or more satellites over the station."""

from dataclasses import replace

from tracker.cli import common
from tracker.cli.common import (
    add_common,
    add_sky_options,
    chosen_sets,
    element_sets,
    load,
    observations,
    requested_start,
    warn,
    with_station,
)
from tracker.exceptions import ConfigError, PassError, SettingError


def add_parser(verbs):
    passes = verbs.add_parser("passes", help="list the passes of a satellite over the station",
                              description="Rise, culmination and set above the mask, and the trackable window "
                              "(boresight within the tilt limit).")
    add_common(passes, orientation=False)
    add_sky_options(passes)
    passes.add_argument("--min-elevation", metavar="DEG", type=float, help="elevation mask, overrides the config's")
    passes.add_argument("--days", metavar="N", type=float, default=1.0, help="length of the window (default 1)")
    passes.set_defaults(run=run)


def run(args, out):
    import datetime as dt

    from tracker.cli.render import dumps, passes_document, passes_text
    from tracker.sky.schedule import list_passes, search_start

    config = with_station(args, load(args))
    if args.min_elevation is not None:
        try:
            station = replace(config.station, elevation_mask_deg=args.min_elevation)
        except SettingError as exc:
            raise ConfigError(f"--min-elevation: {exc.rule}") from None
        config = config.overridden(f"--min-elevation {args.min_elevation:g}", station=station)
    chosen = chosen_sets(args, config, element_sets(args, config), every_if_unnamed=True)
    start, notes = search_start(chosen[0], requested_start(args), common.now_utc(), config.orbit, args.allow_stale)
    seen = observations(config, chosen)
    found = []
    for observation in seen:
        try:
            more, more_notes = list_passes(observation, start, args.days, config.orbit, config.pointing,
                                           config.limits.beta_max_rad, args.allow_stale, earth_settings=config.earth)
        except PassError as exc:
            if len(seen) == 1:
                raise
            # one satellite of a file that cannot be searched (e.g. one that never sets): say so, list the others
            notes.append(f"{observation.target.name}: skipped: {exc}")
            continue
        found += more
        notes += more_notes
    found.sort(key=lambda p: p.rise_utc)
    warn(notes, "note")
    end = start + dt.timedelta(days=args.days)
    if args.json:
        print(dumps(passes_document(found, config.station, start, end, seen[0].earth.source, notes)), file=out)
    else:
        print(passes_text(found, config.station, start, end, config.limits.beta_max_rad), file=out)
    return 0
