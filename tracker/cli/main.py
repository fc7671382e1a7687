"""The command line: tracker plan | passes | tolerances | design | export | tle | eop | track | controller-sim |
camera-sim | layout.

The only package that prints. A :class:`~tracker.exceptions.TrackerError` becomes one line on stderr
(``tracker: error: ...``) and exit status 2; limit violations with ``--strict`` give exit status 1;
Ctrl-C gives 130. Warnings and notes go to stderr, results to stdout (``--json``: one JSON document).
Each verb is a module of this package with ``add_parser(verbs)`` (``controller-sim``: ``controller_sim``);
the heavy imports happen inside the verbs, so that ``tracker --help`` is instant.
"""

import argparse
import re
import sys

from tracker import __version__

VERBS = ("plan", "passes", "tolerances", "design", "export", "tle", "eop", "track", "controller-sim", "camera-sim",
         "layout")
DESCRIPTION = ("Turn a LEO satellite pass into Gough-Stewart hexapod leg commands with error envelopes, "
               "recorded to MCAP for Foxglove / Lichtblick and for actuator controllers.")


class Parser(argparse.ArgumentParser):
    """ArgumentParser that takes ``-33.9,18.4,10`` (a negative first number) as a value, not an option."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-\d+$|^-\d*\.\d+$|^-\d*\.?\d*(e-?\d+)?(,-?\d*\.?\d*(e-?\d+)?)+$")


def build_parser():
    """Return the parser of every verb."""
    import importlib

    parser = Parser(prog="tracker", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"tracker {__version__}")
    verbs = parser.add_subparsers(dest="verb", required=True, metavar="COMMAND", parser_class=Parser)
    for name in VERBS:
        importlib.import_module(f"tracker.cli.{name.replace('-', '_')}").add_parser(verbs)
    return parser


def main(argv=None):
    """Run the command line; exit with its status.

    Everything it prints goes through :func:`tracker.text.terminal_streams` (control characters of
    inputs escaped, the arguments registered as values); SIGTERM ends it like Ctrl-C, removing any
    temporary output (:func:`tracker.files.ending_on_signals`), with status 143.
    """
    from tracker.files import Terminated, ending_on_signals
    from tracker.text import terminal_streams

    argv = list(sys.argv[1:] if argv is None else argv)
    with terminal_streams(argv):
        try:
            with ending_on_signals():  # the handlers are back to the defaults before the except clauses
                parser = build_parser()
                args = parser.parse_args(argv)
                args.argv = argv  # the command as typed (tracker design records it)
                status = run(args)
        except KeyboardInterrupt:
            print("tracker: interrupted", file=sys.stderr)
            status = 130
        except Terminated:
            print("tracker: terminated", file=sys.stderr)
            status = Terminated.exit_status
    sys.exit(status)


def run(args):
    """Run a parsed command; return its exit status (user errors: 2, printed on stderr).

    The files the command reads are collected as it runs (:func:`tracker.files.collecting`): no output
    may replace one of them.
    """
    from tracker.exceptions import TrackerError
    from tracker.files import collecting
    from tracker.text import escape_values

    try:
        with collecting():
            return args.run(args, sys.stdout)
    except TrackerError as exc:
        for line in escape_values(str(exc)).split("\n") if str(exc) else [type(exc).__name__]:
            print(f"tracker: error: {line}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader of stdout went away (tracker passes | head): not an error of ours
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
