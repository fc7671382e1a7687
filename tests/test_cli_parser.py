"""What a new user's typing meets: a mistyped option gets its subcommand's usage and a "did you mean", never a
silent abbreviation; the station is printed once; every option has a help text; modules stay small."""

from pathlib import Path

import pytest

from helpers import run

PACKAGE = Path(__file__).resolve().parents[1] / "tracker"


@pytest.mark.parametrize("args, usage, message", [
    (["plan", "--rat", "10"], "usage: tracker plan ", "tracker plan: error: unrecognized arguments: --rat 10 "
                                                      "(did you mean --rate?)"),
    (["plan", "--strcit"], "usage: tracker plan ", "(did you mean --strict?)"),
    (["passes", "--satelite", "X"], "usage: tracker passes ", "(did you mean --satellite?)"),
    (["tle", "synth", "--altitude-km", "350", "--inclination-deg", "51.6", "--epoch", "2026-12-14", "--bstr", "0"],
     "usage: tracker tle synth ", "(did you mean --bstar?)"),
    (["plan", "--rat=3", "--strcit", "--bogus"], "usage: tracker plan ",
     "unrecognized arguments: --rat=3 --strcit --bogus "
     "(--rat: did you mean --rate?; --strcit: did you mean --strict?)"),
    (["plan", "--bogus"], "usage: tracker plan ", "tracker plan: error: unrecognized arguments: --bogus\n"),
])
def test_a_mistyped_option_gets_the_subcommands_usage_and_did_you_mean(tmp_path, capsys, monkeypatch, args, usage,
                                                                       message):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, *args)
    assert code == 2 and out == ""
    assert err.startswith(usage) and message in err
    assert not (tmp_path / "pass.mcap").exists()  # --rat 10 used to plan at 10 Hz, silently


def test_no_option_is_taken_by_a_prefix(capsys):
    from tracker.cli.main import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["plan", "--orbit", "model"])  # was --orbit-uncertainty
    assert "unrecognized arguments: --orbit model (did you mean --orbit-uncertainty?)" in capsys.readouterr().err


def _parsers():
    import argparse

    from tracker.cli.main import build_parser

    pending = [("tracker", build_parser())]
    while pending:
        name, parser = pending.pop()
        yield name, parser
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                pending += [(f"{name} {verb}", sub) for verb, sub in action.choices.items()]


def test_every_option_of_every_command_has_a_help_text():
    missing = [f"{name} {action.option_strings[0]}" for name, parser in _parsers() for action in parser._actions
               if action.help is None and action.option_strings]
    assert missing == []


@pytest.mark.parametrize("args", [["plan", "--rate", "2"], ["passes"]])
def test_a_station_given_by_coordinates_is_printed_once(tmp_path, capsys, args):
    code, out, err = run(capsys, *args, "--station", "28.3,-16.51,2390", "--start", "2026-12-14T00:00:00Z",
                         "--out" if args[0] == "plan" else "--days", str(tmp_path / "p.mcap") if args[0] == "plan"
                         else "1")
    assert code == 0, err
    head = out.splitlines()[0]
    assert head.count("28.3000 N") == 1 and head.count("16.5100 W") == 1 and head.count("2390 m") == 1, head


def test_a_named_station_is_printed_with_its_coordinates(capsys):
    code, out, err = run(capsys, "passes", "--start", "2026-12-14T00:00:00Z")
    assert code == 0, err
    assert out.startswith("Passes over San Pedro Martir OGS (31.0444 N, 115.4637 W, 2800 m) from ")


def test_modules_are_at_most_500_lines():
    over = {str(p.relative_to(PACKAGE)): n for p in PACKAGE.rglob("*.py")
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > 500}
    assert not over, over


def test_data_readme_names_every_shipped_data_file_and_only_those():
    import re

    folder = PACKAGE.parent / "data"
    text = (folder / "README.md").read_text(encoding="utf-8")
    named = set(re.findall(r"^\| `([^`]+)` \|", text, flags=re.M))
    assert named == {p.name for p in folder.iterdir() if not p.name.startswith(".") and p.name != "__pycache__"}
    for module in re.findall(r"`(tracker\.[a-z_.]+?)(?:\.[A-Z][A-Za-z]+)?`", text):
        if module not in ("tracker.shipped_data", "tracker.shipped_config"):
            import importlib

            parts = module.split(".")
            for n in range(len(parts), 1, -1):  # a module, or a function of one
                try:
                    importlib.import_module(".".join(parts[:n]))
                    break
                except ModuleNotFoundError:
                    continue
            else:
                raise AssertionError(f"data/README.md names {module}, which does not exist")
