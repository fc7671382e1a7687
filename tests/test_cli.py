"""The shell as a user meets it: stderr for warnings, --json everywhere, stale inputs, what the text says."""

import datetime as dt
import io
import json

from mcap.reader import make_reader
import pytest

from helpers import SAMPLE_EPOCH, run, tle_text

START = ["--start", "2026-12-14T00:00:00Z"]


def _now(monkeypatch, when):
    from tracker.cli import common

    monkeypatch.setattr(common, "now_utc", lambda: when)


@pytest.fixture(scope="module")
def strict_run(tmp_path_factory):
    """``tracker plan --strict`` of the shipped pass on the paper's platform (it crosses near-singular poses there),
    stdout and stderr apart."""
    import contextlib
    import sys

    from tracker.cli.main import main

    folder = tmp_path_factory.mktemp("strict")
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), pytest.raises(SystemExit) as info:
        main(["plan", "--config", "paper", *START, "--strict", "--rate", "10", "--out", str(folder / "p.mcap")])
    assert sys.stdout is not out
    return info.value.code, out.getvalue(), err.getvalue(), folder / "p.mcap"


def test_warnings_go_to_stderr_and_strict_says_why_there(strict_run):
    code, out, err, _ = strict_run
    assert code == 1
    assert "warning" not in out.lower()
    assert "tracker: warning: the trajectory passes near singular poses" in err
    assert "tracker: error: --strict: " in err and "SINGULAR pose from" in err


def test_a_violation_line_gives_start_end_and_the_worst_value_at_its_own_time(strict_run, capsys):
    _, _, _, path = strict_run
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = json.loads({m.name: dict(m.metadata) for m in reader.iter_metadata()}["pass"]["summary"])
        legs = {m.log_time: json.loads(m.data) for _, c, m in reader.iter_messages(topics=["/hexapod/legs"])}
    assert summary["violations"]
    for v in summary["violations"]:
        assert v["start_utc"] <= v["worst_utc"] <= v["end_utc"]
        assert f"from {v['start_utc'][11:]} to {v['end_utc'][11:]}" in v["description"]
        assert f"at {v['worst_utc'][11:]}" in v["description"]
        if v["kind"] == "SINGULAR":
            when = dt.datetime.fromisoformat(v["worst_utc"].replace("Z", "+00:00"))
            ns = round(when.timestamp() * 1e3) * 1_000_000
            assert legs[ns]["jacobian_condition"] == pytest.approx(v["worst"], abs=6e-4)  # 3 decimals recorded


def test_every_command_takes_json(capsys, strict_run, tmp_path):
    _, _, _, recording = strict_run
    commands = [
        ["plan", *START, "--rate", "2", "--out", str(tmp_path / "a.mcap"), "--json"],
        ["passes", *START, "--days", "0.3", "--json"],
        ["tolerances", "--grid", "12,4", "--json"],
        ["export", str(recording), "--csv", str(tmp_path / "a.csv"), "--json"],
        ["tle", "synth", "--altitude-km", "350", "--inclination-deg", "51.6", "--epoch", "2026-12-14T00:00:00Z",
         "--json"],
    ]
    documents = []
    for args in commands:
        code, out, _ = run(capsys, *args)
        assert code == 0, args
        documents.append(json.loads(out))
        assert isinstance(documents[-1], dict), args
    assert documents[3]["csv"]["rows"] > 0  # the export's (it was run a second time for this)


def test_sun_separations_have_distinct_names(capsys, tmp_path):
    code, out, _ = run(capsys, "plan", *START, "--rate", "2", "--out", str(tmp_path / "p.mcap"), "--json")
    doc = json.loads(out)
    assert "min_sun_separation_deg" not in doc and "min_sun_separation_deg" not in doc["pass"]
    assert doc["pass"]["min_sun_separation_rise_to_set_deg"] <= doc["tracked_min_sun_separation_deg"]


def test_small_things_seen(capsys, tmp_path, strict_run):
    code, out, _ = run(capsys, "passes", *START, "--days", "0.3")
    assert "31.0444 N, 115.4637 W" in out and "-115.4637 E" not in out
    code, out, _ = run(capsys, "passes", *START, "--days", "0.3", "--station", "28.3,-16.5,2390", "--json")
    assert json.loads(out)["station"]["name"] == "28.3000 N 16.5000 W 2390 m"
    with pytest.raises(SystemExit):
        from tracker.cli.main import main

        main(["--help"])
    top = capsys.readouterr().out
    assert "`" not in top
    with pytest.raises(SystemExit):
        main(["tle", "synth", "--help"])
    assert "Write a valid TLE" in capsys.readouterr().out
    _, _, _, path = strict_run
    with open(path, "rb") as f:
        events = [json.loads(m.data)["message"] for _, _, m in make_reader(f).iter_messages(topics=["/events"])]
    assert not any(" ," in e for e in events)
    assert any(e.startswith("SINGULAR pose worst: ") for e in events)


def test_ctrl_c_during_imports_is_a_clean_exit(monkeypatch, capsys):
    import importlib

    from tracker.cli.main import main

    def interrupted(name, *args):
        raise KeyboardInterrupt

    monkeypatch.setattr(importlib, "import_module", interrupted)
    with pytest.raises(SystemExit) as info:
        main(["plan"])
    assert info.value.code == 130
    assert capsys.readouterr().err == "tracker: interrupted\n"


def test_the_recording_attaches_the_configuration_actually_used(tmp_path, capsys):
    from tracker.cli.config import parse_config

    path = tmp_path / "p.mcap"
    code, _, _ = run(capsys, "plan", *START, "--rate", "100", "--station", "31.0444,-115.4637,2800", "--orientation",
                     "paper", "--out", str(path))
    assert code == 0
    with open(path, "rb") as f:
        reader = make_reader(f)
        attached = {a.name: a.data.decode() for a in reader.iter_attachments()}["config.toml"]
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    used = parse_config(attached, "attached", tmp_path)
    assert used.plan.rate_hz == 100.0 and used.attitude.convention.value == "paper"
    assert "--rate 100" in attached.splitlines()[0] and "--orientation paper" in attached.splitlines()[0]
    assert "--rate 100" in metadata["inputs"]["config_source"]


# --- stale and past inputs ----------------------------------------------------------------------

def test_a_stale_user_element_set_is_refused_without_start(tmp_path, capsys, monkeypatch):
    tle = tmp_path / "old.tle"
    tle.write_text(tle_text())
    _now(monkeypatch, SAMPLE_EPOCH + dt.timedelta(days=106))
    code, _, err = run(capsys, "plan", "--tle", str(tle), "--out", str(tmp_path / "p.mcap"))
    assert code == 2 and err.count("\n") == 1
    assert f"{tle}:1: element set of TEST #99350 (epoch 2026-12-14T00:00:00Z) is 106.0 days old now" in err
    assert "--start" in err and "fresh element set" in err and "--allow-stale" in err
    assert not (tmp_path / "p.mcap").exists()
    code, out, err = run(capsys, "plan", "--tle", str(tle), "--allow-stale", "--rate", "2",
                         "--out", str(tmp_path / "p.mcap"), "--json")
    assert code == 0 and json.loads(out)["pass"]["rise_utc"].startswith("2026-12-14")
    assert "tracker: warning: start: the epoch of TEST" in err


def test_the_shipped_sample_falls_back_to_its_epoch_and_says_so(tmp_path, capsys, monkeypatch):
    _now(monkeypatch, SAMPLE_EPOCH + dt.timedelta(days=400))
    code, out, err = run(capsys, "plan", "--rate", "2", "--out", str(tmp_path / "p.mcap"))
    assert code == 0 and "tracker: warning: start: the epoch of the shipped sample" in err
    code, out, err = run(capsys, "passes", "--json")
    assert code == 0 and "tracker: note: start: the epoch of the shipped sample" in err


def test_default_recordings_do_not_depend_on_the_day_they_are_made(tmp_path, capsys, monkeypatch):
    files = []
    for days in (100, 400):
        _now(monkeypatch, SAMPLE_EPOCH + dt.timedelta(days=days))
        path = tmp_path / f"{days}.mcap"
        code, _, err = run(capsys, "plan", "--rate", "2", "--out", str(path))
        assert code == 0 and f"is {days:.1f} days from it" in err
        files.append(path.read_bytes())
    assert files[0] == files[1]


def test_passes_report_the_age_of_each_pass(capsys):
    code, out, err = run(capsys, "passes", "--start", "2026-12-16T18:00:00Z", "--days", "1.5", "--json")
    doc = json.loads(out)
    assert code == 0
    old = [p for p in doc["passes"] if abs(p["tle_age_days"]) > 3.0]
    assert old, "the window reaches beyond 3 days from the epoch"
    for p in old:
        assert any(f"is {abs(p['tle_age_days']):.1f} days from its pass culminating {p['culmination_utc'][:19]}Z"
                   in n for n in doc["notes"])
    fresh = [p for p in doc["passes"] if abs(p["tle_age_days"]) <= 3.0]
    ages = [n for n in doc["notes"] if n.startswith("element set of")]
    assert len(ages) == len(old) and fresh


def test_a_satellite_that_never_sets_is_skipped_with_a_note(tmp_path, capsys):
    import math

    from sgp4.api import WGS72, Satrec
    from sgp4.exporter import export_tle

    geo = Satrec()
    epoch = (SAMPLE_EPOCH - dt.datetime(1949, 12, 31, tzinfo=dt.timezone.utc)).total_seconds() / 86400.0
    # geostationary over 115 W at the epoch: always up from the shipped station (31 N, 115.5 W)
    gmst = 1.4716  # rad, Greenwich sidereal angle at 2026-12-14T00:00Z (to a few degrees; the sky is wide)
    mean_anomaly = (gmst - math.radians(115.0)) % (2 * math.pi)
    geo.sgp4init(WGS72, "i", 88888, epoch, 0.0, 0.0, 0.0, 0.0001, 0.0, 0.0, mean_anomaly,
                 2 * math.pi * 1.00273790935 / 1440.0, 0.0)
    line1, line2 = export_tle(geo)
    path = tmp_path / "two.tle"
    path.write_text(tle_text() + f"GEO\n{line1}\n{line2}\n")
    code, out, err = run(capsys, "passes", "--tle", str(path), *START, "--days", "0.5", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert {p["satellite"] for p in doc["passes"]} == {"TEST"}
    assert any(n.startswith("GEO: skipped: ") for n in doc["notes"])
    code, _, err = run(capsys, "passes", "--tle", str(path), "--satellite", "GEO", *START, "--days", "0.5")
    assert code == 2 and "no rise or set" in err
