"""Limit flags and violation stretches on hand-made samples."""

from dataclasses import dataclass
import math

import numpy as np
import pytest

from tracker.exceptions import SettingError
from tracker.hexapod.limits import (
    LEG_FLAGS,
    POSE_FLAGS,
    Limits,
    Violation,
    flag_names,
    leg_flags,
    pose_flags,
    windows,
    within_limits,
)
from tracker.hexapod.platform import Hexapod
from tracker.plan.violations import describe_violation, find_violations

LIMITS = Limits()  # stroke 550-1400 mm, 100 mm/s, 500 mm/s^2, beta_max 40 deg, condition 100


def test_leg_flags_at_and_beyond_each_limit():
    length = np.array([[0.550, 0.5499, 1.400, 1.4001, 1.0, 1.0]])
    velocity = np.array([[0.0, 0.0, 0.0, 0.0, 0.100, -0.1001]])
    acceleration = np.array([[0.5, -0.5001, 0.0, 0.0, 0.0, 0.0]])
    flags = leg_flags(length, velocity, acceleration, LIMITS)
    s, v, a = int(Violation.STROKE), int(Violation.SPEED), int(Violation.ACCELERATION)
    assert flags.tolist() == [[0, s | a, 0, s, 0, v]]


def test_leg_flags_of_nan_inf_and_signed_values_as_abs_comparisons(rng):
    """The flags set without |x| arrays are those of ``|x| > limit`` (NaN and infinities included)."""
    special = np.array([np.nan, np.inf, -np.inf, 0.0, -0.0, 0.1, -0.1, 0.5, -0.5])
    length = rng.choice(np.concatenate([special, rng.uniform(0.4, 1.5, 50)]), (200, 6))
    velocity = rng.choice(np.concatenate([special, rng.uniform(-0.2, 0.2, 50)]), (200, 6))
    acceleration = rng.choice(np.concatenate([special, rng.uniform(-1.0, 1.0, 50)]), (200, 6))
    expected = (np.where((length < LIMITS.stroke_min_m) | (length > LIMITS.stroke_max_m), int(Violation.STROKE), 0)
                | np.where(np.abs(velocity) > LIMITS.speed_max_m_s, int(Violation.SPEED), 0)
                | np.where(np.abs(acceleration) > LIMITS.acceleration_max_m_s2, int(Violation.ACCELERATION), 0))
    flags = leg_flags(length, velocity, acceleration, LIMITS)
    assert flags.dtype == np.int64 and np.array_equal(flags, expected)


def test_pose_flags_tilt_singular_pointing_and_sun():
    beta = np.array([0.0, -math.radians(40.01), 0.1, 0.1, 0.1, 0.1])
    condition = np.array([1.0, 1.0, 100.0, np.inf, 5.0, 5.0])
    error = np.array([0.0, 0.0, 0.0, np.inf, np.nan, 0.0])
    sun = np.array([1.0, 1.0, 1.0, 1.0, 1.0, math.radians(29.0)])
    flags = pose_flags(beta, condition, error, 3.5e-3, sun, math.radians(30.0), LIMITS)
    tilt, singular, pointing = int(Violation.TILT), int(Violation.SINGULAR), int(Violation.POINTING)
    assert flags.tolist() == [0, tilt, 0, singular | pointing, pointing, int(Violation.SUN)]
    # the Sun is a warning: it does not make the sample unusable
    ok = within_limits(np.zeros((6, 6), dtype=int), flags)
    assert ok.all(axis=1).tolist() == [True, False, True, False, False, True]
    assert int(LEG_FLAGS) & int(POSE_FLAGS) == 0


def test_within_limits_per_leg():
    legs = np.zeros((2, 6), dtype=int)
    legs[0, 2] = int(Violation.SPEED)
    ok = within_limits(legs, np.array([0, int(Violation.TILT)]))
    assert ok.tolist() == [[True, True, False, True, True, True], [False] * 6]


def test_windows_and_names():
    assert windows(np.array([0, 1, 1, 0, 1], dtype=bool)) == [(1, 3), (4, 5)]
    assert windows(np.zeros(3, dtype=bool)) == []
    assert windows(np.ones(2, dtype=bool)) == [(0, 2)]
    assert flag_names(int(Violation.STROKE | Violation.SUN)) == ["STROKE", "SUN"]


def test_limits_check_themselves():
    with pytest.raises(SettingError, match="stroke_max_mm: must be > stroke_min_mm"):
        Limits(stroke_min_m=1.0, stroke_max_m=0.9)
    with pytest.raises(SettingError, match=r"beta_max_deg: must be within \(0, 89\]"):
        Limits(beta_max_rad=math.radians(90.0))


@dataclass
class _Samples:
    time_ns: np.ndarray
    length_m: np.ndarray
    velocity_m_s: np.ndarray
    acceleration_m_s2: np.ndarray
    beta_rad: np.ndarray
    condition: np.ndarray
    pointing_error_rad: np.ndarray
    sun_separation_rad: np.ndarray
    leg_flags: np.ndarray
    pose_flags: np.ndarray


def test_violation_stretches_report_the_worst_value_at_its_own_time():
    n = 10
    time_ns = np.arange(n, dtype=np.int64) * 100_000_000  # 10 Hz from the Unix epoch
    length = np.full((n, 6), 1.0)
    length[2:6, 3] = [1.45, 1.60, 1.50, 1.41]  # leg 4 above the stroke, worst at sample 3
    length[8, 0] = 0.5  # leg 1 below the stroke for one sample
    beta = np.zeros(n)
    condition = np.full(n, 5.0)
    condition[5:8] = [150.0, 900.0, 120.0]
    zeros = np.zeros((n, 6))
    legs = leg_flags(length, zeros, zeros, LIMITS)
    poses = pose_flags(beta, condition, np.zeros(n), 1.0, np.ones(n), 0.0, LIMITS)
    samples = _Samples(time_ns, length, zeros, zeros, beta, condition, np.zeros(n), np.ones(n), legs, poses)
    found = find_violations(samples, LIMITS)
    assert [(v.kind, v.leg, v.samples) for v in found] == [("STROKE", 4, 4), ("SINGULAR", 0, 3), ("STROKE", 1, 1)]
    stroke, singular, low = found
    assert (stroke.start_ns, stroke.end_ns, stroke.worst_ns, stroke.worst) == (200_000_000, 500_000_000, 300_000_000,
                                                                             pytest.approx(1600.0))
    assert (singular.worst, singular.worst_ns) == (900.0, 600_000_000)
    assert low.worst == pytest.approx(500.0) and low.worst_ns == low.start_ns == low.end_ns == 800_000_000
    line = describe_violation(stroke, Hexapod(), 30.0)
    assert line == ("STROKE leg 4 from 00:00:00.200Z to 00:00:00.500Z (0.300 s, 4 samples): worst length 1600.00 mm "
                    "at 00:00:00.300Z, outside the stroke [550, 1400] mm")
