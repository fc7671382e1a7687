"""The command line: ``tracker tolerances | passes | plan | export | tle synth``.

The only module that prints. A :class:`~tracker.errors.TrackerError` becomes one line on stderr
and exit status 2; limit violations with ``--strict`` give exit status 1.
"""

import argparse
import math
import sys

from . import __version__
from .errors import ConfigError, TrackerError


def _floats(text, count, name):
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ConfigError(f"{name}: expected {count} comma-separated numbers, got {text!r}") from None
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise ConfigError(f"{name}: expected {count} comma-separated numbers, got {text!r}")
    return values


def _add_common(parser):
    parser.add_argument("--config", metavar="FILE", help="TOML configuration (default: the shipped one)")
    parser.add_argument("--orientation", choices=["paper", "tilt"],
                        help="orientation convention, overrides platform.orientation")
    parser.add_argument("--json", action="store_true", help="print one JSON document instead of text")


def build_parser():
    parser = argparse.ArgumentParser(prog="tracker", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"tracker {__version__}")
    verbs = parser.add_subparsers(dest="verb", required=True, metavar="COMMAND")

    tol = verbs.add_parser("tolerances", help="the tolerance analysis of Section 3.1",
                           description="The paper's Table 2 analysis beside the engineer's: leg envelopes "
                           "and the boresight error for given actuator tolerances.")
    _add_common(tol)
    tol.add_argument("--position", metavar="X,Y,Z", help="platform position in metres (default: home)")
    tol.add_argument("--actuator-tolerance-mm", metavar="MM", type=float, nargs="+", default=[0.15, 0.10],
                     help="actuator tolerances for the forward analysis (default: 0.15 0.10)")
    tol.add_argument("--beta-max-deg", type=float, help="tilt limit of the domain (default: platform.beta_max_deg)")
    tol.add_argument("--grid", metavar="NA,NB", help="grid points along alpha and beta (default 360,81)")
    tol.add_argument("--search", action="store_true",
                     help="also search over (alpha, beta, x, y, z) within --x-range/--y-range/--z-range")
    for axis, default in (("x", "-0.05,0.05"), ("y", "-0.05,0.05"), ("z", "0.40,0.50")):
        tol.add_argument(f"--{axis}-range", metavar="MIN,MAX", default=default,
                         help=f"{axis} range in metres for --search (default {default}; write a negative MIN as "
                         f"--{axis}-range={default})")
    tol.add_argument("--plot", metavar="FILE.png", help="write Figure 7 and the pointing/conditioning maps")
    tol.set_defaults(run=run_tolerances)
    return parser


def _load(args):
    from .config import load_config

    return load_config(args.config)


def _orientation(args, config):
    from .orientation import Orientation

    return Orientation(args.orientation) if args.orientation else config.orientation


def run_tolerances(args, out):
    from .paperdata import table2
    from .render import dumps, tolerance_document, tolerance_text
    from .tolerances import Domain, SearchRanges, analyse

    config = _load(args)
    position = _floats(args.position, 3, "--position") if args.position else config.geometry.home_position_m
    if position[2] <= 0:
        raise ConfigError(f"--position: z must be > 0, got {position[2]}")
    beta_max = math.radians(args.beta_max_deg) if args.beta_max_deg is not None else config.beta_max_rad
    if not 0.0 < beta_max < math.pi / 2:
        raise ConfigError(f"--beta-max-deg: must be within (0, 90), got {math.degrees(beta_max)}")
    steps = (360, 81)
    if args.grid:
        steps = _floats(args.grid, 2, "--grid")
        if any(s < 3 or s != int(s) for s in steps):
            raise ConfigError(f"--grid: needs two whole numbers >= 3, got {args.grid!r}")
    tolerances = [t * 1e-3 for t in args.actuator_tolerance_mm]
    if any(not (t > 0 and math.isfinite(t)) for t in tolerances):
        raise ConfigError(f"--actuator-tolerance-mm: must be > 0, got {args.actuator_tolerance_mm}")
    ranges = None
    if args.search:
        bounds = [_floats(getattr(args, f"{a}_range"), 2, f"--{a}-range") for a in "xyz"]
        for axis, (low, high) in zip("xyz", bounds):
            if not low <= high:
                raise ConfigError(f"--{axis}-range: MIN must be <= MAX, got {low},{high}")
        if bounds[2][0] <= 0:
            raise ConfigError(f"--z-range: z must be > 0, got {bounds[2][0]}")
        ranges = SearchRanges(*[tuple(b) for b in bounds])
    domain = Domain(beta_max, int(steps[0]), int(steps[1]))
    report = analyse(config.geometry, config.budget, domain, _orientation(args, config), position,
                     tolerances, config.limits.condition_max, ranges)
    if args.plot:
        from .plots import tolerance_figure

        tolerance_figure(report, args.plot)
    if args.json:
        print(dumps(tolerance_document(report, table2())), file=out)
    else:
        print(tolerance_text(report, table2()), file=out)
        if args.plot:
            print(f"\nFigure written to {args.plot}", file=out)
    return 0


def main(argv=None):
    """Run the command line; return (and exit with) its status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status = args.run(args, sys.stdout)
    except TrackerError as exc:
        print(f"tracker: error: {exc}", file=sys.stderr)
        status = 2
    except KeyboardInterrupt:
        print("tracker: interrupted", file=sys.stderr)
        status = 130
    except BrokenPipeError:
        status = 0
    sys.exit(status)
