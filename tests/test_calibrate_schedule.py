"""The calibration schedule's recording: the cubic the controller executes between its setpoints holds the
limits at any rate, the re-check runs before it is written, and it says which platform it was planned for."""

import datetime as dt
import json

import numpy as np
import pytest
from scipy.interpolate import CubicHermiteSpline

import tracker
from tracker.calibrate.observe import timed
from tracker.cli.config import load_config
from tracker.linalg import rotation_from_vector
from tracker.live.sim import ControllerSim
from tracker.record.audit import recorded_hexapod
from tracker.record.schedule import Schedule, schedule_motion, write_schedule
from tracker.timeutil import utc_ns

from helpers import run

# another platform than the shipped: the base joints closer in, legs that accelerate faster
PLATFORM = """\
[platform]
base_radius_m = 0.47

[limits]
acceleration_max_mm_s2 = 800.0
"""
START = "2026-12-14T04:00:00Z"
NIGHT = dt.datetime(2026, 12, 14, 4, 0, tzinfo=dt.timezone.utc)


def poses_schedule(hexapod, settle_s=3.0):
    """Five poses 5 mm and 10 mrad apart about home (slews of half a second at most, set by the acceleration
    limit), timed on the continuous slew bound with room to spare (``settle_s``)."""
    home = np.asarray(hexapod.geometry.home_position_m, dtype=float)
    r = home + 0.005 * np.array([[1, 0, 0], [0, 1, 0], [0, 0, -1], [-1, -1, 0], [1, 0, 1]], dtype=float)
    q = rotation_from_vector(0.01 * np.array([[0, 1, 0], [1, 0, 0], [0, 0, 1], [-1, 1, 0], [0, -1, 1]], dtype=float))
    time_ns, _ = timed(hexapod.geometry, hexapod.limits, (home, np.eye(3)), r, q, utc_ns(NIGHT), 2.0,
                       settle_s=settle_s)
    return Schedule(kind="laser-tracker poses", time_ns=time_ns, lengths_m=None, position_m=r, rotation=q, dwell_s=2.0)


@pytest.mark.parametrize("rate_hz", [4.0, 10.0, 30.0])
def test_the_cubic_between_the_setpoints_holds_the_limits_at_any_rate(rate_hz):
    hexapod = load_config(None).hexapod
    motion = schedule_motion(poses_schedule(hexapod), hexapod.geometry, hexapod.limits, rate_hz)
    t_s = (motion["time_ns"] - motion["time_ns"][0]) / 1e9
    # an independent route: scipy's cubic Hermite through the setpoints, its second derivative 20 times a step
    spline = CubicHermiteSpline(t_s, motion["length_m"], motion["velocity_m_s"])
    dense = np.linspace(0.0, t_s[-1], 20 * len(t_s))
    acceleration, speed = np.abs(spline(dense, 2)).max(), np.abs(spline(dense, 1)).max()
    # within 90 % of the limits, as the schedule says (500 mm/s^2 and 100 mm/s shipped; before: 1.14, 1.08 and
    # 0.91 of the acceleration limit at 4, 10 and 30 Hz)
    assert acceleration <= 0.9 * hexapod.limits.acceleration_max_m_s2 * (1 + 1e-9), acceleration
    assert speed <= 0.9 * hexapod.limits.speed_max_m_s * (1 + 1e-9), speed
    # the slews begin and end at rest on the grid: the holds are still
    held = motion["phase"] == 2
    assert np.all(motion["velocity_m_s"][held] == 0.0)


def test_a_slew_timed_for_another_rate_is_refused_in_one_line():
    hexapod = load_config(None).hexapod
    schedule = poses_schedule(hexapod, settle_s=0.0)  # the continuous bound, no room for the grid
    with pytest.raises(tracker.exceptions.ConfigError, match=r"the slew to pose \d+ of the schedule takes .* at 2 Hz"):
        schedule_motion(schedule, hexapod.geometry, hexapod.limits, 2.0)


def test_the_default_rate_schedule_is_replayed_and_exported_against_its_platform(tmp_path, capsys):
    csv, recording, exported, config = (tmp_path / n for n in ("night.csv", "night.mcap", "setpoints.csv",
                                                               "platform.toml"))
    config.write_text(PLATFORM)
    code, out, err = run(capsys, "calibrate", "plan", "--sightings", "8", "--dwell-s", "2", "--start", START,
                         "--config", str(config), "--csv", str(csv), "--out", str(recording), "--json")
    assert code == 0, err
    assert json.loads(out)["recording"]["samples_outside_limits"] == 0
    # tracker export re-checks against the platform the schedule was planned for, not the shipped one
    code, out, err = run(capsys, "export", str(recording), "--csv", str(exported), "--json")
    assert code == 0, err
    assert "does not say which platform" not in err
    audit = json.loads(out)["recheck"]
    assert audit["refused"] == 0, audit["first"]
    assert "shipped" not in audit["platform"], audit["platform"]
    trajectory = tracker.read_trajectory(recording)
    planned, ours = recorded_hexapod(trajectory), load_config(config).hexapod
    assert planned.geometry == ours.geometry != load_config(None).hexapod.geometry
    assert (planned.limits, planned.budget, planned.actuator_tolerance_m) == (
        ours.limits, ours.budget, ours.actuator_tolerance_m)
    code, out, err = run(capsys, "export", str(recording), "--csv", str(tmp_path / "again.csv"), "--config",
                         "default", "--json")
    assert code == 0 and json.loads(out)["recheck"]["refused"] > 0  # its slews are too fast for the shipped legs
    # and tracker track streams it to the controller simulator over loopback, 20x faster
    with ControllerSim("127.0.0.1", port=0, initial_length_mm=trajectory.length_mm[0], lag_s=0.02,
                       speed_max_mm_s=1e4, acceleration_max_mm_s2=1e6) as sim:
        host, port = sim.address
        code, out, err = run(capsys, "track", "--controller", f"{host}:{port}", "--replay", str(recording),
                             "--config", str(config), "--rehearse", "1", "--speed", "20",
                             "--out", str(tmp_path / "run.mcap"), "--json")
        assert code == 0, err
        assert sim.status().state == "DONE"
    assert json.loads(out)["result"]["sent"] == len(trajectory.time_ns)


def test_a_schedule_the_recheck_refuses_is_not_written(tmp_path):
    from dataclasses import replace

    config = load_config(None)
    hexapod = config.hexapod
    tight = replace(hexapod, limits=replace(hexapod.limits, beta_max_rad=np.radians(0.5)))  # the poses tilt 0.57 deg
    out = tmp_path / "schedule.mcap"
    with pytest.raises(tracker.exceptions.ConfigError) as refused:
        write_schedule(out, poses_schedule(hexapod), tight, config, 10.0)
    message = str(refused.value)
    assert message.startswith(f"{out}: not written: the re-check before motion refuses ") and "\n" not in message
    assert "TILT pose" in message, message
    assert not out.exists() and not list(tmp_path.iterdir())
