"""The first run works: on the shipped defaults `tracker plan`, `plan --strict` and `track --rehearse` (against
`tracker controller-sim` as the README runs it) run clean; the paper's platform is `--config paper` from any
folder; a configuration file is layered on the shipped default; a second plan never silently replaces the
recording of another pass."""

import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys

from mcap.reader import make_reader
from mcap.writer import Writer
import pytest

from tracker.cli.config import load_config
from tracker.hexapod.geometry import PlatformGeometry

from helpers import run

ROOT = Path(__file__).resolve().parents[1]
FIRST = ["--start", "2026-12-14T00:00:00Z"]  # the shipped sample's first trackable pass, rising 01:39:08.134Z
LATER = ["--start", "2026-12-18T00:00:00Z"]  # another pass of the sample, rising 2026-12-18T00:11:20.617Z
STATION = "[station]\nlatitude_deg = 28.3\nlongitude_deg = -16.51\nheight_m = 2390.0\n"


def _metadata(path):
    with open(path, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}


# --- the shipped defaults hold every limit --------------------------------------------------------

@pytest.mark.parametrize("start", [FIRST, LATER])
def test_plan_strict_on_the_shipped_defaults_violates_no_limit(tmp_path, capsys, monkeypatch, start):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "plan", *start, "--rate", "10", "--strict", "--json")
    doc = json.loads(out)
    assert code == 0, err
    assert doc["violation_count"] == 0 and not [v for v in doc["violations"] if v["kind"] != "SUN"]
    assert doc["max_jacobian_condition"]["value"] < 10.0  # no singular ring (the paper's: 1e4 on the first pass)
    assert "near singular" not in err and "cone violated" not in err
    assert (tmp_path / "pass.mcap").stat().st_size > 0  # CI's main job: tracker plan writes pass.mcap here
    assert json.loads(_metadata(tmp_path / "pass.mcap")["inputs"]["platform"])["base_radius_m"] == 0.4829


def test_track_rehearse_on_the_shipped_defaults_against_controller_sim_as_the_readme_runs_it(tmp_path):
    """The README's simulator settings (20x the speed and 400x the acceleration the pass needs); the run 100
    times faster at 10 Hz to keep the test short (the simulator's limits then lag behind, which is no fault)."""
    sim = subprocess.Popen([sys.executable, "-m", "tracker", "controller-sim", "--listen", "127.0.0.1:0",
                            "--speed-max-mm-s", "2000", "--acceleration-max-mm-s2", "20000",
                            "--initial-length-mm", "1043.6398"],
                           cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        port = int(re.search(r"listening on 127\.0\.0\.1:(\d+)", sim.stderr.readline()).group(1))
        track = subprocess.run([sys.executable, "-m", "tracker", "track", *FIRST, "--controller", f"127.0.0.1:{port}",
                                "--rehearse", "2", "--speed", "100", "--rate", "10", "--json"],
                               cwd=tmp_path, capture_output=True, text=True, timeout=120)
        sim.send_signal(signal.SIGINT)
        assert sim.wait(20) == 0
        rest = sim.stderr.read()
    finally:
        if sim.poll() is None:
            sim.kill()
            sim.wait()
    assert track.returncode == 0, track.stderr
    assert "tracker: error" not in track.stderr and "violat" not in track.stderr
    doc = json.loads(track.stdout)
    assert doc["exit_status"] == 0 and doc["result"]["reason"] == "done"
    assert doc["result"]["sent"] == doc["setpoints"] == 3481
    record = _metadata(tmp_path / "track.mcap")["track"]
    assert json.loads(record["setpoints_violating_limits"]) == 0 and json.loads(record["forced"]) is False
    assert "stopped (DONE, fault 0)" in rest
    assert (tmp_path / "track.mcap").stat().st_size > 0


# --- the paper's platform, one --config away ------------------------------------------------------

def test_the_papers_platform_is_config_paper_from_any_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "plan", "--config", "paper", *FIRST, "--rate", "10", "--strict", "--json")
    doc = json.loads(out)
    assert code == 1 and "tracker: error: --strict:" in err
    assert {"SINGULAR", "BASE_JOINT", "PLATFORM_JOINT"} <= {v["kind"] for v in doc["violations"]}
    inputs = _metadata(tmp_path / "pass.mcap")["inputs"]
    assert json.loads(inputs["platform"])["base_radius_m"] == 1.5
    assert inputs["config_source"] == "paper.toml (shipped) with --rate 10"
    assert load_config("paper").geometry == PlatformGeometry()  # the library's defaults: Section 3.1


def test_a_bare_name_is_a_shipped_configuration_and_a_path_is_a_file(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = run(capsys, "passes", "--config", "pape", *FIRST)
    assert code == 2 and err.count("\n") == 1
    assert ("--config pape: no such file, and no shipped configuration of that name (shipped: default, "
            "designed-example, paper) (did you mean paper?)") in err
    code, _, err = run(capsys, "passes", "--config", "./paper", *FIRST)
    assert code == 2 and "./paper: cannot read config" in err
    (tmp_path / "paper").write_text(STATION)  # a file of that name: ./paper reads it, paper stays the shipped one
    assert load_config("./paper").station.latitude_deg == 28.3
    shipped = load_config("paper")
    assert shipped.geometry == PlatformGeometry() and shipped.station.name == "San Pedro Martir OGS"
    assert "--config paper: the shipped paper.toml; ./paper is a file too: write ./paper to use it" in shipped.warnings
    assert load_config("default") == load_config()
    assert load_config("designed-example").geometry == load_config().geometry


def test_tolerances_says_when_the_platform_is_not_table_2s(capsys):
    """(``--config paper``: ``table2_platform`` true, in tests/test_cli_tolerances.py's README run.)"""
    code, out, _ = run(capsys, "tolerances", "--grid", "12,5")
    assert code == 0 and "Table 2 is of the paper's platform, and this is another one" in out
    assert "tracker tolerances --config paper" in out and "does not reproduce Table 2" not in out


# --- a configuration file is layered on the shipped default ---------------------------------------

def test_a_site_file_takes_everything_it_does_not_give_from_the_shipped_default(tmp_path):
    path = tmp_path / "site.toml"
    path.write_text(STATION + "[plan]\nrate_hz = 20\n")
    config, shipped = load_config(path), load_config()
    assert config.geometry == shipped.geometry != PlatformGeometry()  # the shipped platform, not the paper's
    assert config.limits == shipped.limits and config.budget == shipped.budget
    assert config.plan.rate_hz == 20.0 and config.station.latitude_deg == 28.3
    assert config.path == path and shipped.path is None


def test_a_file_without_a_station_plans_at_the_shipped_one(tmp_path):
    path = tmp_path / "platform.toml"
    path.write_text("[platform]\nbase_radius_m = 0.6\n")
    config = load_config(path)
    assert config.station == load_config().station and config.geometry.base_radius_m == 0.6
    assert config.geometry.platform_radius_m == load_config().geometry.platform_radius_m


def test_old_names_in_a_layered_file_do_not_clash_with_the_defaults_new_ones(tmp_path):
    path = tmp_path / "old.toml"
    path.write_text("[platform]\nbase_joint_separation_deg = 20.0\nbeta_max_deg = 35.0\n"
                    "[errors]\nbase_radius_mm = 0.3\n")
    config = load_config(path)
    assert config.geometry.base_joint_offset_rad == pytest.approx(0.3490658503988659)
    assert config.limits.beta_max_rad == pytest.approx(0.6108652381980153)
    assert config.budget.base_radius_m == pytest.approx(0.3e-3)
    assert config.budget.divergence_rad == load_config().budget.divergence_rad
    assert len(config.warnings) == 3


def test_a_rule_broken_with_a_value_of_the_shipped_default_says_so(tmp_path):
    from tracker.exceptions import ConfigError

    path = tmp_path / "site.toml"
    path.write_text(STATION + "[limits]\nstroke_min_mm = 1500\n")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(info.value) == (f"{path}:5: limits.stroke_max_mm: must be > stroke_min_mm (1500), got 1400 "
                               "(the shipped default's value: this file does not set it)")


# --- a second plan never silently replaces another pass's recording -------------------------------

def test_a_plan_of_another_pass_is_refused_and_the_first_recording_kept(tmp_path, capsys):
    out = tmp_path / "pass.mcap"
    code, _, err = run(capsys, "plan", *FIRST, "--rate", "5", "--out", str(out))
    assert code == 0, err
    first = out.read_bytes()
    code, stdout, err = run(capsys, "plan", *LATER, "--rate", "5", "--out", str(out))
    assert code == 2 and stdout == "" and err.count("\n") == 1
    assert err == (f"tracker: error: --out {out} holds the plan of CUBESAT-350 (SYNTHETIC) #99350 rising "
                   "2026-12-14T01:39:08.134Z, another pass (this one rises 2026-12-18T00:11:20.617Z): give another "
                   "--out, or --overwrite to replace it\n")
    assert out.read_bytes() == first and sorted(p.name for p in tmp_path.iterdir()) == ["pass.mcap"]
    code, _, err = run(capsys, "plan", *FIRST, "--rate", "2", "--out", str(out))  # the same pass again: replaced
    assert code == 0, err
    assert json.loads(_metadata(out)["pass"]["summary"])["tracked"]["rate_hz"] == 2.0
    code, stdout, err = run(capsys, "plan", *LATER, "--rate", "5", "--out", str(out), "--overwrite", "--json")
    assert code == 0, err
    assert json.loads(_metadata(out)["pass"]["summary"])["pass"]["rise_utc"] == "2026-12-18T00:11:20.617Z"


def _track_recording(path, rise_utc, set_utc):
    """What tracker track leaves: a recording with the pass summary and the track record (written by mcap's writer)."""
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        summary = {"satellite": "CUBESAT-350 (SYNTHETIC)", "catalog_number": 99350,
                   "pass": {"rise_utc": rise_utc, "set_utc": set_utc}}
        writer.add_metadata("pass", {"summary": json.dumps(summary)})
        writer.add_metadata("track", {"source": "plan"})
        writer.finish()


@pytest.mark.parametrize("content, words", [
    ("track", "holds the live run (tracker track) of CUBESAT-350 (SYNTHETIC) #99350 rising 2026-12-14T01:39:08.134Z"),
    (b"my notes\n", "is not a recording of tracker (not a readable MCAP file)"),
    ("mcap", "is not a recording of tracker (an MCAP file without the pass summary of tracker)"),
])
def test_a_live_run_or_a_file_that_is_no_recording_is_never_replaced_by_a_plan(tmp_path, capsys, content, words):
    out = tmp_path / "existing.mcap"
    if content == "track":  # the same pass as the plan's: a live run holds what the controller did
        _track_recording(out, "2026-12-14T01:39:08.134Z", "2026-12-14T01:44:56.265Z")
    elif content == "mcap":
        with open(out, "wb") as f:
            writer = Writer(f)
            writer.start()
            writer.add_metadata("other-tool", {"k": "v"})
            writer.finish()
    else:
        out.write_bytes(content)
    before = out.read_bytes()
    code, _, err = run(capsys, "plan", *FIRST, "--rate", "5", "--out", str(out))
    assert code == 2 and words in err and "give another --out, or --overwrite to replace it" in err
    assert err.count("\n") == 1 and out.read_bytes() == before
    code, _, err = run(capsys, "plan", *FIRST, "--rate", "5", "--out", str(out), "--overwrite")
    assert code == 0, err and out.read_bytes() != before


def test_an_empty_file_and_a_device_are_written_as_before(tmp_path, capsys):
    out = tmp_path / "empty.mcap"
    out.write_bytes(b"")
    code, _, err = run(capsys, "plan", *FIRST, "--rate", "2", "--out", str(out))
    assert code == 0, err and out.stat().st_size > 0
    code, _, err = run(capsys, "plan", *LATER, "--rate", "2", "--out", os.devnull)
    assert code == 0, err
