"""Park, approach and return moves: boundary conditions, limits, continuity of the legs across phases."""

import math

import numpy as np
import pytest

from tracker.hexapod.attitude import Convention, rotation_matrix
from tracker.hexapod.kinematics import leg_lengths_m
from tracker.hexapod.platform import Hexapod
from tracker.plan.motion import (
    LIMIT_MARGIN,
    PHASES,
    AngleState,
    Phase,
    evaluate_quintic,
    move_duration_s,
    park_state,
    quintic_coefficients,
    timeline,
)

HEXAPOD = Hexapod()
RATE = 50.0


@pytest.mark.parametrize("duration", [0.5, 3.0, 17.0])
def test_quintic_meets_its_six_boundary_conditions(rng, duration):
    start, end = rng.normal(size=(3, 4)), rng.normal(size=(3, 4))
    c = quintic_coefficients(duration, start, end)
    for t, state in ((0.0, start), (duration, end)):
        p, v, a = evaluate_quintic(c, np.array([t]))
        assert np.allclose(p[0], state[0]) and np.allclose(v[0], state[1]) and np.allclose(a[0], state[2])
    # the returned derivatives are those of the returned positions (central differences)
    t = np.linspace(0.1 * duration, 0.9 * duration, 7)
    h = 1e-5 * duration
    p_plus, v_plus, _ = evaluate_quintic(c, t + h)
    p_minus, v_minus, _ = evaluate_quintic(c, t - h)
    _, v, a = evaluate_quintic(c, t)
    assert np.allclose((p_plus - p_minus) / (2 * h), v, rtol=1e-6, atol=1e-9)
    assert np.allclose((v_plus - v_minus) / (2 * h), a, rtol=1e-6, atol=1e-7)


def test_rest_to_rest_peak_rates_are_the_textbook_ones():
    c = quintic_coefficients(2.0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    t = np.linspace(0.0, 2.0, 20001)
    _, v, a = evaluate_quintic(c, t)
    assert v.max() == pytest.approx(1.875 / 2.0, rel=1e-6)  # 15/8 h/T
    assert np.abs(a).max() == pytest.approx(10.0 / math.sqrt(3.0) / 4.0, rel=1e-4)  # 10/sqrt(3) h/T^2


def _legs(alpha, beta, hexapod=HEXAPOD):
    position = np.broadcast_to(hexapod.geometry.home_position_m, (len(alpha), 3))
    return leg_lengths_m(position, rotation_matrix(alpha, beta, hexapod.convention), hexapod.geometry)


def test_the_shortest_move_is_within_the_limits_and_one_period_less_is_not():
    park = AngleState(1.0, 0.0)
    entry = AngleState(1.2, math.radians(40.0), alpha_rate=0.01, beta_rate=-0.004)
    duration = move_duration_s(park, entry, HEXAPOD, RATE)
    limits = HEXAPOD.limits

    def peaks(seconds):
        t = np.linspace(0.0, seconds, 4001)
        c = quintic_coefficients(seconds, park.triples(), entry.triples())
        angles, _, _ = evaluate_quintic(c, t)
        c_legs = _legs(angles[:, 0], angles[:, 1])
        dt = t[1] - t[0]
        v = np.gradient(c_legs, dt, axis=0)
        return np.abs(v).max() / limits.speed_max_m_s, np.abs(np.gradient(v, dt, axis=0)).max() / \
            limits.acceleration_max_m_s2

    speed, accel = peaks(duration)
    assert max(speed, accel) <= LIMIT_MARGIN * 1.01
    assert max(peaks(duration - 2.0 / RATE)) > LIMIT_MARGIN * 0.99  # not much shorter is possible
    assert duration * RATE == pytest.approx(round(duration * RATE), abs=1e-9)  # on the sample grid


def test_park_is_upright_and_the_paper_convention_parks_at_the_nearest_turn():
    assert park_state(5.0, 0.0, Convention.TILT) == AngleState(5.0, 0.0)
    assert park_state(7.0, 0.5, Convention.PAPER).alpha_rad == pytest.approx(0.5 + 2 * math.pi)


BETA_40 = math.radians(40.0)


def _track(n=400, alpha0=3.0, beta0=BETA_40):
    t = np.arange(n) / RATE
    return alpha0 + 0.002 * t, beta0 - 0.01 * t + 0.0001 * t**2


@pytest.mark.parametrize("convention", [Convention.TILT, Convention.PAPER])
def test_the_timeline_joins_the_phases_with_continuous_legs(convention):
    hexapod = Hexapod(convention=convention)
    alpha, beta = _track()
    index = np.arange(5000, 5000 + len(alpha))
    line = timeline(index, alpha, beta, rise_index=0, set_index=10000, rate_hz=RATE, hexapod=hexapod)
    names = [PHASES[code] for code in line.phase]
    assert names[0] is Phase.PARK and names[-1] is Phase.PARK
    order = [p for i, p in enumerate(names) if i == 0 or names[i - 1] is not p]
    assert order == [Phase.PARK, Phase.APPROACH, Phase.TRACK, Phase.RETURN, Phase.PARK]
    assert np.array_equal(line.index, np.arange(0, 10001)) and line.track_skipped == 0
    assert np.array_equal(line.alpha_rad[line.track], alpha) and np.array_equal(line.beta_rad[line.track], beta)
    assert np.all(line.beta_rad[line.phase == 0] == 0.0)
    legs = _legs(line.alpha_rad, line.beta_rad, hexapod)
    h = 1.0 / RATE
    velocity = np.diff(legs, axis=0) / h
    acceleration = np.diff(velocity, axis=0) / h
    limits = hexapod.limits
    assert np.abs(velocity).max() <= limits.speed_max_m_s and np.abs(acceleration).max() <= limits.acceleration_max_m_s2
    # C2 at the junctions: no jump of the acceleration beyond what one sample of the smooth motion gives
    jerk = np.abs(np.diff(acceleration, axis=0)).max()
    assert jerk < 0.05 * limits.acceleration_max_m_s2
    assert line.approach_s > 0 and line.return_s > 0


def test_a_pass_that_rises_too_late_starts_tracking_later():
    alpha, beta = _track(n=2000)
    index = np.arange(100, 100 + len(alpha))  # 2 s after rise: too little for the ~14 s approach
    line = timeline(index, alpha, beta, rise_index=0, set_index=3000, rate_hz=RATE, hexapod=HEXAPOD)
    assert line.track_skipped > 0 and line.index[0] == 0
    first_tracked = line.index[line.track][0]
    assert first_tracked == 100 + line.track_skipped
    assert np.array_equal(line.alpha_rad[line.track], alpha[line.track_skipped:])
    assert line.index[line.track][0] - round(line.approach_s * RATE) >= 0  # the approach starts at or after rise
    allowed = timeline(index, alpha, beta, rise_index=0, set_index=3000, rate_hz=RATE, hexapod=HEXAPOD,
                       approach_before_rise=True)
    assert allowed.track_skipped == 0 and allowed.index[0] < 0
