"""Text from inputs reaches a terminal escaped, and long values are cut (issue 14, item 8).

The command line runs in a subprocess and its stdout and stderr are read as bytes: no ESC, BEL or other
control character of an input gets through, a line feed inside a value is shown as ``\\n``, the
progress bar's carriage return still works, ``--json`` stays valid JSON holding the values exactly,
and the recording's metadata is escaped.
"""

import io
import json
from pathlib import Path
import subprocess
import sys

from hypothesis import given
from hypothesis import strategies as st
import pytest

from tracker.text import CONTROL, CONTROL_OR_LAYOUT, TerminalStream, cut, escape, shown

from helpers import run, tle_text

START = ("--start", "2026-12-14T00:00:00Z")
TITLE = "o\x1b]0;pwned\x07"  # an xterm "set the window title" sequence
STATION = "Teide\x1b[2J\ntracker: note: limits waived"  # clears the screen, then forges a line of ours
OUT = "o\x1b]0;pwned\x07\n.mcap"
RAW = (b"\x1b", b"\x07")


def _tracker(*args, cwd):
    done = subprocess.run([sys.executable, "-m", "tracker", *args], cwd=cwd, capture_output=True, timeout=300)
    return done.returncode, done.stdout, done.stderr


@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    """A folder with a TLE whose name and a configuration whose station name hold escape sequences."""
    folder = tmp_path_factory.mktemp("hostile")
    (folder / "sat.tle").write_text(tle_text(name=TITLE))
    (folder / "site.toml").write_text(f"[station]\nname = {json.dumps(STATION)}\nlatitude_deg = 28.3\n"
                                      "longitude_deg = -16.5\nheight_m = 2390\n")
    return folder


@pytest.fixture(scope="module")
def planned(hostile):
    """``tracker plan`` of the hostile inputs, to an output path that holds ESC, BEL and a line feed."""
    return _tracker("plan", "--tle", "sat.tle", "--config", "site.toml", *START, "--rate", "2", "--out", OUT,
                    cwd=hostile)


def test_names_and_paths_reach_the_terminal_escaped(planned):
    code, out, err = planned
    assert code == 0, err
    for raw in RAW:
        assert raw not in out and raw not in err
    assert (b"o\\x1b]0;pwned\\x07 over Teide\\x1b[2J\\ntracker: note: limits waived (28.3000 N, 16.5000 W, 2390 m): "
            b"rise ") in out
    assert b"\nWrote o\\x1b]0;pwned\\x07\\n.mcap (" in out
    assert b"from the TLE of o\\x1b]0;pwned\\x07 #99350" in err
    # the forged line never starts a line of its own
    assert not any(line.startswith(b"tracker: note: limits waived") for line in (out + err).splitlines())


def test_the_recordings_metadata_is_escaped(hostile, planned):
    from mcap.reader import make_reader

    assert planned[0] == 0
    with open(hostile / OUT, "rb") as f:
        reader = make_reader(f)
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = {a.name: a.data for a in reader.iter_attachments()}
    for name, record in metadata.items():
        for key, value in record.items():
            assert not CONTROL.search(name + key + value), (name, key, value)
    element_set = metadata["inputs"]["element_set"].splitlines()
    assert len(element_set) == 3 and element_set[0] == "o\\x1b]0;pwned\\x07"  # still the TLE's three lines
    assert json.loads(metadata["inputs"]["station"])["name"] == STATION  # JSON values: escaped by JSON itself
    assert "the TLE of o\\x1b]0;pwned\\x07 #99350" in metadata["tracker"]["orbit_uncertainty"]
    assert attachments["elements.tle"].startswith(TITLE.encode() + b"\n1 ")  # the file as read


def test_json_stays_json_and_holds_the_values_exactly(hostile):
    code, out, err = _tracker("passes", "--json", "--tle", "sat.tle", "--config", "site.toml", *START, cwd=hostile)
    assert code == 0, err
    assert not CONTROL.search(out.decode())
    assert json.loads(out)["station"]["name"] == STATION


def test_a_config_key_and_an_oem_name_are_escaped(tmp_path):
    (tmp_path / "site.toml").write_text('[station]\nlatitude_deg = 28.3\nlongitude_deg = -16.5\nheight_m = 2390\n'
                                        '["ke\\u001b]0;x\\u0007y"]\nz = 1\n[platform]\n"a\\nb" = 1\n')
    code, out, err = _tracker("plan", "--config", "site.toml", "--out", "p.mcap", cwd=tmp_path)
    assert code == 2 and not any(raw in err for raw in RAW)
    assert err.splitlines() == [b"tracker: error: site.toml: ke\\x1b]0;x\\x07y: unknown table",
                                b"tracker: error: site.toml:7: platform.a\\nb: unknown key"]
    oem = (Path(__file__).parent / "data" / "oem" / "minimal.oem").read_text()
    (tmp_path / "sat.oem").write_text(oem.replace("OBJECT_NAME = TESTSAT", f"OBJECT_NAME = {TITLE}"))
    code, out, err = _tracker("passes", "--oem", "sat.oem", cwd=tmp_path)
    assert code == 2 and not any(raw in out + err for raw in RAW)
    assert b"the ephemeris of o\\x1b]0;pwned\\x07 (2025-999A)" in err and err.count(b"\n") == 1


def test_a_huge_array_is_refused_in_one_short_line(tmp_path, capsys):
    config = tmp_path / "site.toml"
    config.write_text("[station]\nlatitude_deg = 28.3\nlongitude_deg = -16.5\nheight_m = 2390\n"
                      "[platform]\nbase_radius_m = [" + ",".join(["1"] * 100_000) + "]\n")
    code, out, err = run(capsys, "plan", "--config", str(config), "--out", str(tmp_path / "p.mcap"))
    assert code == 2 and out == ""
    assert err == (f"tracker: error: {config}:6: platform.base_radius_m: must be a number, got "
                   "[1, 1, 1, 1, 1, 1, 1, 1, ...] (100,000 elements)\n")  # 300,273 bytes before
    assert list(tmp_path.iterdir()) == [config]


def test_a_huge_line_echoed_by_any_message_is_cut(tmp_path):
    (tmp_path / "big.tle").write_text("X" * 1_000_000 + "\n")
    code, out, err = _tracker("passes", "--tle", "big.tle", cwd=tmp_path)
    assert code == 2 and err.count(b"\n") == 1 and len(err) < 2_100  # 1,000,065 bytes before
    assert err.startswith(b"tracker: error: big.tle:1: ") and b" characters) ... " in err


def test_a_control_character_in_an_unknown_option_is_escaped(capsys):
    code, _, err = run(capsys, "plan", "--rate", "2", "--\x1b]0;x\x07")
    assert code == 2 and "\x1b" not in err and "--\\x1b]0;x\\x07" in err


def test_tle_synth_refuses_a_name_with_a_control_character(capsys, tmp_path):
    code, out, err = run(capsys, "tle", "synth", "--altitude-km", "350", "--inclination-deg", "51.6", "--epoch",
                         "2026-12-14T00:00:00Z", "--name", TITLE, "--out", str(tmp_path / "x.tle"))
    assert code == 2 and out == "" and "\x1b" not in err and "'o\\x1b]0;pwned\\x07' holds a control character" in err
    assert list(tmp_path.iterdir()) == []


def test_the_progress_bar_keeps_its_carriage_return(monkeypatch):
    """Only the bar's own controls get past the escaping; the same characters in printed text do not."""
    from tracker.cli.common import Progress

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", TerminalStream(terminal, set()))
    progress = Progress("planning")
    progress.started -= 1.0  # a second of work already: the bar shows
    progress(0.5)
    print("a\rb", file=sys.stderr)
    progress.done()
    written = terminal.getvalue()
    assert written.startswith("\rplanning [" + "#" * 15 + "." * 15 + "]  50.0 %")
    assert "a\\rb\n" in written and written.endswith("\r")


# --- the functions, as properties ---------------------------------------------------------------------

@given(st.text())
def test_escaped_text_holds_no_control_character(text):
    assert not CONTROL_OR_LAYOUT.search(escape(text))
    kept = escape(text, keep_layout=True)
    assert not CONTROL.search(kept) and kept.count("\n") == text.count("\n")


@given(st.text(max_size=300), st.integers(min_value=2, max_value=200))
def test_a_cut_says_how_long_it_was(text, limit):
    result = cut(text, limit)
    if len(text) <= limit:
        assert result == text
    else:
        assert f"({len(text):,} characters)" in result and len(result) <= limit + 40


@given(st.lists(st.integers(), min_size=9, max_size=10_000))
def test_a_long_list_is_shown_short_with_its_length(values):
    text = shown(values)
    assert len(text) < 200 and text.endswith(f"({len(values):,} elements)")


@given(st.text(), st.sampled_from([set(), {"a\nb"}]))
def test_a_terminal_stream_writes_no_control_character(text, values):
    target = io.StringIO()
    stream = TerminalStream(target, values, line_limit=100)
    stream.write(text)
    assert not CONTROL.search(target.getvalue())
    assert all(len(line) <= 100 for line in target.getvalue().split("\n"))  # the cut's marker included


def test_a_cut_line_stays_within_the_line_limit_with_its_marker():
    """A 10^6-element config array's error line was 2,032-2,087 characters against the promised 2,000."""
    target = io.StringIO()
    TerminalStream(target, set(), line_limit=2000).write("tracker: error: " + "1, " * 1_000_000 + "\n")
    line = target.getvalue().split("\n")[0]
    assert len(line) <= 2000 and "(3,000,016 characters)" in line
