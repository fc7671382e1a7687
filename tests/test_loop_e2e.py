"""Issue 16's acceptance, compressed: ``tracker controller-sim``, ``tracker camera-sim --time-bias-s 0.5
--cross-track-m 300`` and ``tracker track --rehearse --corrections``, three real processes over loopback, on the
designed platform (tests/data/loop-short-pass.toml: the shipped pass above 55 deg, the camera at 5 frames a second
of the pass) in real time (at twice real time, the regeneration's own cost on a loaded machine, up to 0.9 s, ate
into the 5 s after lock: a full suite failed once so); the lead is 2 s. The full-size run is
``benchmarks/bench_loop.py``.

The residual is the camera's ``/pointing/residual`` (true minus pointed from the legs the controller reached) and,
independently of the camera, the STATUS lengths of the track recording through forward kinematics against
Skyfield's biased truth."""

import json
from pathlib import Path
import sys

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from bench_loop import figures  # noqa: E402

from tests.loop_rig import run_loop  # noqa: E402

CONFIG = str(Path(__file__).parent / "data" / "loop-short-pass.toml")
SPEED = 1.0  # real time: at 2x the regeneration under a loaded CI machine (0.9 s) ate the 5 s after lock


@pytest.fixture(scope="module")
def rehearsal(tmp_path_factory):
    run = run_loop(tmp_path_factory.mktemp("loop-e2e"), config=CONFIG, speed=SPEED, rate_hz=10, lead_s=2.0,
                   rehearse_s=3.0, guard_s=300.0)
    return run, figures(run, SPEED, CONFIG)


def test_the_scan_finds_the_target_and_the_loop_holds_it_within_the_budget(rehearsal):
    run, f = rehearsal
    assert run["track_code"] == 0, run["track_err"][-3000:]
    assert run["camera_code"] == 0, run["camera_err"][-3000:]
    corrections = run["track"]["corrections"]
    assert corrections["lock"] is not None and f["lock_after_track_start_s"] < 40.0
    assert corrections["counts"]["regenerations"] >= 5 and corrections["counts"]["refused"] == 0
    limit = f["limit_urad"]  # 10 % of eq. (23)'s 3545 urad
    assert f["camera_residual"]["samples"] > 50 and f["camera_residual"]["max_urad"] <= limit, f
    assert f["camera_residual"]["in_field"] == f["camera_residual"]["samples"]
    assert f["status_residual"]["samples"] > 20 and f["status_residual"]["max_urad"] <= limit, f
    assert abs(f["time_bias_error_ms"]) < 10.0 and f["time_bias_error_max_ms"] < 10.0
    assert abs(f["cross_track_error_m"]) < 30.0
    assert f["lag_ms"] == pytest.approx(20.0 / SPEED, rel=0.2)  # the simulator's 20 ms, compressed


def test_the_recording_carries_the_loop(rehearsal):
    from tests.loop_rig import read_mcap

    run, _ = rehearsal
    topics, metadata = read_mcap(run["track_path"])
    assert {"/correction/offsets", "/correction/estimate", "/correction/regenerations",
            "/correction/events"} <= set(topics)
    messages = [e["message"] for e in topics["/correction/events"]]
    assert any(m.startswith("corrections: lock at") for m in messages)
    used = [o for o in topics["/correction/offsets"] if o["use"] == "used"]
    assert len(used) == run["track"]["corrections"]["counts"]["used"]
    revisions = {s["revision"] for s in topics["/controller/setpoints"]}
    accepted = [g for g in topics["/correction/regenerations"] if g["accepted"]]
    assert 0 in revisions and max(revisions) == max(g["revision"] for g in accepted)  # what was sent is theirs
    record = json.loads(metadata["track"]["corrections"])  # the track record's corrections block: the summary's
    assert record["lock"] == run["track"]["corrections"]["lock"] and record["address"].startswith("127.0.0.1:")
