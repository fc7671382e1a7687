"""The command line: tracker plan | passes | tolerances | design | export | tle | eop | track | controller-sim
| camera-sim | layout | calibrate | campaign.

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
         "layout", "calibrate", "campaign")
DESCRIPTION = ("Turn a LEO satellite pass into Gough-Stewart hexapod leg commands with error envelopes, "
               "recorded to MCAP for Foxglove / Lichtblick and for actuator controllers.")


class Parser(argparse.ArgumentParser):
    """ArgumentParser that takes ``-33.9,18.4,10`` (a negative first number) as a value, not an option, takes
    no abbreviation of an option (``--rat`` is not ``--rate``: a prefix that matches today may name another
    option tomorrow, and this tool moves hardware), and answers an unknown option with the usage of the
    subcommand it was given to and the closest option it has (``did you mean --rate?``)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-\d+$|^-\d*\.\d+$|^-\d*\.?\d*(e-?\d+)?(,-?\d*\.?\d*(e-?\d+)?)+$")

    def parse_args(self, args=None, namespace=None):
        parsed, extras = self.parse_known_args(args, namespace)
        if extras:
            parser = self._chosen(parsed)
            parser.error(f"unrecognized arguments: {' '.join(extras)}{parser._suggestion(extras)}")
        return parsed

    def _chosen(self, parsed):
        """The innermost subcommand's parser that ``parsed`` went through (``tracker tle synth``: synth's)."""
        parser = self
        while True:
            actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
            name = getattr(parsed, actions[0].dest, None) if actions else None
            if name is None or name not in actions[0].choices:
                return parser
            parser = actions[0].choices[name]

    def _suggestion(self, extras):
        """`` (did you mean --rate?)`` for an unknown option close to one of this parser's; with several unknown
        options, each one's: `` (--rat: did you mean --rate?; --strcit: did you mean --strict?)``."""
        import difflib

        known = [s for a in self._actions for s in a.option_strings if s.startswith("--")]
        unknown = [w.split("=", 1)[0] for w in extras if w.startswith("-")]
        found = [(w, [k for k in known if k.startswith(w)] or difflib.get_close_matches(w, known, n=1, cutoff=0.7))
                 for w in unknown]
        found = [(w, " or ".join(close)) for w, close in found if close]  # a prefix may start several
        if not found:
            return ""
        if len(unknown) == 1:
            return f" (did you mean {found[0][1]}?)"
        return " (" + "; ".join(f"{w}: did you mean {close}?" for w, close in found) + ")"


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
        except Terminated as ended:
            print("tracker: terminated", file=sys.stderr)
            status = ended.exit_status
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
