"""``tracker export``: a recorded plan -> files a controller reads (setpoints, PVT tables, poses)."""

import math

from tracker.cli.common import check_outputs, warn
from tracker.exceptions import ConfigError


def add_parser(verbs):
    export = verbs.add_parser(
        "export", help="export a recorded trajectory for a controller",
        description="Write the setpoints of a tracker plan recording as CSV (--csv), as a position-velocity-time "
        "table per leg (--pvt) or as platform poses (--poses), optionally resampled (--rate).")
    export.add_argument("recording", metavar="PASS.mcap")
    export.add_argument("--csv", metavar="FILE", help="setpoints: lengths, velocities, accelerations, flags, phase")
    export.add_argument("--pvt", metavar="FILE", help="position-velocity-time points per leg (cubic between points)")
    export.add_argument("--poses", metavar="FILE", help="platform poses: x, y, z (mm), u, v, w (deg)")
    export.add_argument("--rate", metavar="HZ", type=float, help="resample to this rate (default: as recorded)")
    export.add_argument("--config", metavar="FILE", help="re-check the setpoints against this configuration's platform "
                        "and limits (default: those the recording was planned for)")
    export.add_argument("--json", action="store_true", help="print one JSON document instead of text")
    export.set_defaults(run=run)


def run(args, out):
    from tracker.cli.config import load_config
    from tracker.cli.render import dumps
    from tracker.record.audit import audit
    from tracker.record.export import write_poses, write_pvt, write_setpoints
    from tracker.record.read import read_trajectory

    if args.rate is not None and not (0.0 < args.rate <= 100_000.0 and math.isfinite(args.rate)):
        raise ConfigError(f"--rate: must be within (0, 100000] Hz, got {args.rate:g}")
    targets = [(name, path) for name, path in (("csv", args.csv), ("pvt", args.pvt), ("poses", args.poses)) if path]
    if not targets:
        raise ConfigError("export: give at least one of --csv FILE, --pvt FILE, --poses FILE")
    paths = [path for _, path in targets]
    if len(set(paths)) != len(paths):
        raise ConfigError("export: --csv, --pvt and --poses must name different files")
    config = load_config(args.config) if args.config else None
    check_outputs(args, config, [(f"--{name}", path) for name, path in targets])  # the config's files are inputs too
    trajectory = read_trajectory(args.recording)
    warn(trajectory.notes)  # a recording recovered without its summary says so
    audited, found = audit(trajectory, *_platform(args, config, trajectory))  # before any file is written
    report = {"recording": str(args.recording), "rate_hz": args.rate, "samples": len(trajectory.time_ns)}
    lines = []
    for name, path in targets:
        if name == "csv":
            rows = write_setpoints(trajectory, path, args.rate, inputs=[args.recording])
            report["csv"] = {"path": str(path), "rows": rows}
            lines.append(f"{rows} setpoints written to {path}")
        elif name == "pvt":
            rows, error = write_pvt(trajectory, path, args.rate, inputs=[args.recording])
            report["pvt"] = {"path": str(path), "rows": rows, "max_error_mm": error}
            lines.append(f"{rows} PVT points written to {path} (the cubic through them is within {error:.4f} mm of "
                         "the recorded lengths)")
        else:
            rows = write_poses(trajectory, path, args.rate, inputs=[args.recording])
            report["poses"] = {"path": str(path), "rows": rows}
            lines.append(f"{rows} poses written to {path}")
    unusable = int((~trajectory.within_limits.all(axis=1)).sum())
    report["setpoints_violating_limits"] = unusable
    if unusable:
        warn([f"{unusable} of {len(trajectory.time_ns)} recorded setpoints violate a limit (within_limits false; "
              "see the flags columns)"])
    report.update(audited)
    warn(found)
    print(dumps(report) if args.json else "\n".join(lines), file=out)
    return 0


def _platform(args, config, trajectory):
    """``(hexapod, name)`` the setpoints are re-checked against: ``--config``'s, or the one the recording was
    planned for, or (a recording that does not say it) the shipped configuration's."""
    from tracker.cli.config import load_config
    from tracker.record.audit import recorded_hexapod, same_platform

    if config is not None:
        warn(config.warnings)
        known, differ = same_platform(trajectory, config.hexapod)
        if differ:
            verb = "differs" if len(differ) == 1 else "differ"
            warn([f"{args.recording} was planned for another platform (its {' and '.join(differ)} {verb} from "
                  f"{args.config}'s): the re-check uses {args.config}'s"], "note")
        return config.hexapod, f"the platform of {args.config}"
    hexapod = recorded_hexapod(trajectory)
    if hexapod is not None:
        return hexapod, "the platform it was planned for"
    warn([f"{args.recording} does not say which platform it was planned for: it is re-checked against the shipped "
          "configuration's"], "note")
    return load_config(None).hexapod, "the shipped configuration's platform"
