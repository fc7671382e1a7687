"""What the plan's words mean, checked against the recording read back with mcap's reader: which term "decides"
the pointing budget, and that near a singular pose first-order numbers are called meaningless, not printed."""

import json

from mcap.reader import make_reader
import numpy as np
import pytest

from helpers import run

FIRST = ["--start", "2026-12-14T00:00:00Z"]
HEXAPOD = ("hexapod_actuator_urad", "hexapod_geometry_urad")
TERMS = HEXAPOD + ("orbit_urad", "earth_orientation_urad", "refraction_urad", "point_ahead_model_urad")


def _plan(tmp_path_factory, *config):
    import contextlib
    import io

    from tracker.cli.main import main

    path = tmp_path_factory.mktemp("words") / "pass.mcap"
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), pytest.raises(SystemExit):
        main(["plan", *config, *FIRST, "--rate", "10", "--out", str(path)])
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = json.loads({m.name: dict(m.metadata) for m in reader.iter_metadata()}["pass"]["summary"])
        legs, budget = {}, {}
        for _, channel, message in reader.iter_messages(topics=["/hexapod/legs", "/pointing/budget"]):
            (legs if channel.topic == "/hexapod/legs" else budget)[message.log_time] = json.loads(message.data)
    times = sorted(budget)  # the tracked samples
    condition = np.array([legs[t]["jacobian_condition"] for t in times])
    terms = np.array([[budget[t][k] for k in TERMS] for t in times])  # (N, 6) urad
    outside = np.array([not budget[t]["within_budget"] for t in times])
    return summary, out.getvalue(), condition, terms, outside


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    return _plan(tmp_path_factory, "--config", "paper")


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    return _plan(tmp_path_factory)


def test_the_deciding_term_is_the_largest_at_most_samples_outside_the_budget(shipped):
    summary, text, _, terms, outside = shipped
    b = summary["pointing_budget"]
    winners = np.bincount(np.argmax(terms[outside], axis=1), minlength=6)
    assert TERMS[int(winners.argmax())] == b["deciding_term"] == "hexapod_geometry_urad"
    n = int(outside.sum())
    assert winners.max() == b["deciding_term_samples"] and n == b["samples_outside_budget"] > 700
    assert not np.any(terms[:, 1] > b["budget_urad"])  # never over the budget alone on the designed platform
    assert (f"hexapod_geometry_urad decides it: it is the largest term at {winners.max()} of those {n} samples, "
            f"though never over the budget alone (up to {terms[:, 1].max():.0f} urad)") in b["verdict"]
    assert b["verdict"] in text and b["near_singular_samples"] == 0 and "*" not in text


def test_near_singular_poses_get_words_not_first_order_numbers(paper):
    summary, text, condition, terms, _ = paper
    b = summary["pointing_budget"]
    singular = condition > 100.0
    assert singular.sum() == b["near_singular_samples"] == summary["near_singular_tracked_samples"] > 0
    geometry = b["terms"]["hexapod_geometry_urad"]
    assert geometry["at_near_singular_pose"] is True and geometry["max"] > 1e6  # radians: meaningless
    assert geometry["max_regular"] == pytest.approx(terms[~singular, 1].max(), rel=1e-6)
    shown = f"{geometry['max']:.0f}"
    assert shown not in text and shown not in b["verdict"]  # the "22414434 urad" of 50 Hz is not printed
    assert f"platform geometry {geometry['max_regular']:.0f}*" in text
    assert f"* away from the {singular.sum()} near-singular sample(s)" in text
    assert "the hexapod terms are first-order numbers and mean nothing" in b["verdict"]
    worst = summary["max_pointing_error_mrad"]["value"]
    assert f"{worst:.3f} mrad" not in text and f"away from the {singular.sum()} near-singular tracked samples" in text
    regular = summary["max_pointing_error_regular_mrad"]["value"]
    assert regular == pytest.approx(terms[~singular, 0].max() / 1e3, rel=1e-3)


def test_a_near_singular_pose_is_called_meaningless_by_tolerances_pose(capsys):
    code, out, _ = run(capsys, "tolerances", "--config", "paper", "--pose", "150,22.5")
    assert code == 1
    assert "Jacobian condition 761.96, above 100: a near-singular pose" in out
    assert "first-order boresight error means nothing" in out and "121.7004 mrad" not in out
    code, out, _ = run(capsys, "tolerances", "--config", "paper", "--pose", "150,22.5", "--json")
    assert json.loads(out)["pointing_error_mrad"] == pytest.approx(121.7004, abs=1e-4)  # the number stays in --json


def test_an_extreme_taken_a_block_at_a_time_is_the_whole_arrays(monkeypatch):
    """The summary's extremes of a function of an (N, 6) array, taken ROWS samples at a time, pick the element
    np.argmax / np.argmin of the whole would: the first of equals (across blocks too) and the first NaN."""
    from tracker.plan import summary

    rng = np.random.default_rng(5)
    time_ns = np.arange(50, dtype=np.int64) * 10**9
    values = rng.integers(-3, 4, (50, 6)).astype(float)
    for smallest in (False, True):
        for of in (np.abs, lambda v: 2.0 - v):
            whole = summary._extreme(of(values), time_ns, 1e3, smallest=smallest)
            for rows in (1, 7, 64):
                monkeypatch.setattr(summary, "ROWS", rows)
                assert summary._extreme(values, time_ns, 1e3, smallest=smallest, of=of) == whole
    values[20, 3] = values[33, 1] = np.nan
    whole = summary._extreme(np.abs(values), time_ns)
    monkeypatch.setattr(summary, "ROWS", 8)
    assert summary._extreme(values, time_ns, of=np.abs) == whole
    assert whole == {"value": None, "time_utc": whole["time_utc"], "leg": 4}
