"""Park, approach and return: the moves that put the platform on the tracked trajectory and take it home.

The tracked window starts tilted (at the tilt limit for a pass that enters the workspace there), with the
trajectory's velocity and acceleration. A controller cannot jump there: the plan therefore holds the
platform at the **park** pose from rise, moves it along an **approach** that ends at the first tracked
sample with that sample's angles, rates and accelerations, tracks, then **returns** to park from the last
tracked sample's state, and holds the park pose until set.

The moves are quintic polynomials in the platform angles (alpha, beta) — the only profile of degree five
that meets position, velocity and acceleration at both ends, so the leg lengths, velocities and
accelerations are continuous across every junction (C2) — with the legs from the inverse kinematics of
each sample. The duration is the shortest, on the plan's sample grid, for which every leg stays within a
margin of its speed and acceleration limits (a bisection: the peak rates of a quintic fall as 1/T and
1/T^2). At beta = 0 alpha is undefined for the ``tilt`` convention (Q = I), so parking there with any alpha
is the same pose.

The tracked window starts at the tilt limit with the boresight moving inwards, so the approach, coming
from beta = 0, tilts a little beyond beta_max just before it joins (a fraction of a degree): beta_max is
where the beam may point, and the beam is off until tracking starts; the plan checks the mechanical
limits (stroke, joints, collisions, conditioning, speed, acceleration) on every sample of every phase.

Pure numpy over angle arrays; :mod:`tracker.plan.trajectory` assembles the phases into one trajectory.
"""

from dataclasses import dataclass
import enum
import math

import numpy as np

from tracker.hexapod.attitude import Convention, rotation_matrix
from tracker.hexapod.kinematics import leg_lengths_m

#: fraction of the speed and acceleration limits a move may use (the rest is left to the controller)
LIMIT_MARGIN = 0.9
_LONGEST_MOVE_S = 600.0


class Phase(enum.Enum):
    """What the platform is doing at a sample (the ``phase`` field of ``/hexapod/legs``)."""

    PARK = "park"
    APPROACH = "approach"
    TRACK = "track"
    RETURN = "return"
    ACQUIRE = "acquire"  # the first samples of the tracked window, scanning for the target (tracker.plan.scan)


#: integer codes of the phases, in a fixed order (array storage; a new phase is added at the end)
PHASES = (Phase.PARK, Phase.APPROACH, Phase.TRACK, Phase.RETURN, Phase.ACQUIRE)


def quintic_coefficients(duration_s, start, end):
    """Return the coefficients ``(6, ...)`` (powers 0..5 of t) of the quintics meeting ``start`` and ``end``.

    ``start`` and ``end`` are ``(position, velocity, acceleration)`` triples of arrays of one shape; t runs
    from 0 to ``duration_s``. The standard solution of the six boundary conditions (e.g. Biagiotti &
    Melchiorri, *Trajectory Planning for Automatic Machines and Robots*, 2008, section 2.1.7).

    >>> c = quintic_coefficients(2.0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    >>> [round(float(v), 12) for v in evaluate_quintic(c, np.array([0.0, 1.0, 2.0]))[0]]
    [0.0, 0.5, 1.0]
    """
    p0, v0, a0 = (np.asarray(x, dtype=float) for x in start)
    p1, v1, a1 = (np.asarray(x, dtype=float) for x in end)
    t = float(duration_s)
    h = p1 - p0
    return np.stack([
        p0,
        v0,
        a0 / 2.0,
        (20.0 * h - (8.0 * v1 + 12.0 * v0) * t - (3.0 * a0 - a1) * t**2) / (2.0 * t**3),
        (-30.0 * h + (14.0 * v1 + 16.0 * v0) * t + (3.0 * a0 - 2.0 * a1) * t**2) / (2.0 * t**4),
        (12.0 * h - 6.0 * (v1 + v0) * t - (a0 - a1) * t**2) / (2.0 * t**5),
    ])


def evaluate_quintic(coefficients, t_s):
    """Return ``(position, velocity, acceleration)`` of quintics at times ``t_s`` ``(N,)``, each ``(N, ...)``."""
    c = np.asarray(coefficients, dtype=float)
    t = np.asarray(t_s, dtype=float).reshape((-1,) + (1,) * (c.ndim - 1))
    position = c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))))
    velocity = c[1] + t * (2.0 * c[2] + t * (3.0 * c[3] + t * (4.0 * c[4] + t * 5.0 * c[5])))
    acceleration = 2.0 * c[2] + t * (6.0 * c[3] + t * (12.0 * c[4] + t * 20.0 * c[5]))
    return position, velocity, acceleration


@dataclass(frozen=True)
class AngleState:
    """The platform angles and their first two time derivatives at one instant (rad, rad/s, rad/s^2)."""

    alpha_rad: float
    beta_rad: float
    alpha_rate: float = 0.0
    beta_rate: float = 0.0
    alpha_accel: float = 0.0
    beta_accel: float = 0.0

    def triples(self):
        """``(position, velocity, acceleration)`` of ``(alpha, beta)``, each ``(2,)``."""
        return (np.array([self.alpha_rad, self.beta_rad]), np.array([self.alpha_rate, self.beta_rate]),
                np.array([self.alpha_accel, self.beta_accel]))


def state_at(alpha_rad, beta_rad, index, rate_hz):
    """Return the :class:`AngleState` of sample ``index`` of angle arrays, derivatives by finite differences.

    Second order, one-sided at the ends (as the plan differentiates the leg lengths), so that a move joined
    there meets the trajectory's own rates.
    """
    h = 1.0 / rate_hz
    out = []
    for values in (np.asarray(alpha_rad, dtype=float), np.asarray(beta_rad, dtype=float)):
        first = np.gradient(values, h, edge_order=2)[index]
        i = index % len(values)
        if 0 < i < len(values) - 1 or len(values) < 4:
            j = min(max(i, 1), len(values) - 2)
            second = (values[j + 1] - 2.0 * values[j] + values[j - 1]) / h**2
        elif i == 0:
            second = (2 * values[0] - 5 * values[1] + 4 * values[2] - values[3]) / h**2
        else:
            second = (2 * values[-1] - 5 * values[-2] + 4 * values[-3] - values[-4]) / h**2
        out.append((values[index], first, second))
    (a, a1, a2), (b, b1, b2) = out
    return AngleState(a, b, a1, b1, a2, b2)


def park_state(near_alpha_rad, park_alpha_rad, convention):
    """The park pose (beta = 0), alpha chosen where it costs no motion.

    ``tilt``: alpha does not move the platform at beta = 0, so it is ``near_alpha_rad`` (no turn at all);
    ``paper``: alpha is a yaw, so it is ``park_alpha_rad`` plus the whole turns that bring it nearest.
    """
    if Convention(convention) is Convention.TILT:
        return AngleState(float(near_alpha_rad), 0.0)
    turns = np.rint((near_alpha_rad - park_alpha_rad) / (2.0 * math.pi))
    return AngleState(float(park_alpha_rad + 2.0 * math.pi * turns), 0.0)


def move_samples(start, end, duration_s, rate_hz):
    """Return ``(alpha, beta)`` ``(K,)`` of a quintic move sampled at ``k / rate`` for k = 0 .. K-1 (end excluded)."""
    count = int(round(duration_s * rate_hz))
    t = np.arange(count) / rate_hz
    c = quintic_coefficients(duration_s, start.triples(), end.triples())
    angles, _, _ = evaluate_quintic(c, t)
    return angles[:, 0], angles[:, 1]


def _leg_rates(alpha, beta, position_m, geometry, convention, rate_hz):
    lengths = leg_lengths_m(np.broadcast_to(position_m, (len(alpha), 3)), rotation_matrix(alpha, beta, convention),
                            geometry)
    h = 1.0 / rate_hz
    velocity = np.gradient(lengths, h, axis=0, edge_order=2)
    acceleration = np.gradient(velocity, h, axis=0, edge_order=2)
    return lengths, velocity, acceleration


def move_duration_s(start, end, hexapod, rate_hz, check_rate_hz=50.0):
    """Return the shortest duration (a whole number of sample periods) of a quintic move within the limits.

    Every leg's speed and acceleration along the move, from the inverse kinematics of the angles sampled at
    ``check_rate_hz`` (or finer), must stay within :data:`LIMIT_MARGIN` of the hexapod's limits.
    Infinite when no move within :data:`_LONGEST_MOVE_S` is (limits too tight for this move).
    """
    limits = hexapod.limits
    position = np.asarray(hexapod.geometry.home_position_m, dtype=float)
    check = max(check_rate_hz, 4.0)

    def fits(duration):
        t = np.linspace(0.0, duration, max(int(duration * check) + 1, 9))
        c = quintic_coefficients(duration, start.triples(), end.triples())
        angles, _, _ = evaluate_quintic(c, t)
        _, velocity, acceleration = _leg_rates(angles[:, 0], angles[:, 1], position, hexapod.geometry,
                                               hexapod.convention, (len(t) - 1) / duration)
        return (np.max(np.abs(velocity)) <= LIMIT_MARGIN * limits.speed_max_m_s
                and np.max(np.abs(acceleration)) <= LIMIT_MARGIN * limits.acceleration_max_m_s2)

    step = 1.0 / rate_hz
    low, high = step, step
    while not fits(high):
        low, high = high, high * 2.0
        if high > _LONGEST_MOVE_S:
            return math.inf
    while high - low > step:
        middle = 0.5 * (low + high)
        low, high = (low, middle) if fits(middle) else (middle, high)
    return math.ceil(high * rate_hz - 1e-9) / rate_hz


@dataclass(frozen=True)
class Timeline:
    """The platform's whole programme on the plan's sample grid: park, approach, track, return, park.

    ``index`` are the grid indices ``k`` (sample time ``origin + k / rate``) of every sample, ``(M,)``;
    ``alpha_rad``/``beta_rad`` the angles, ``phase`` the :data:`PHASES` code of each sample;
    ``track`` the slice of these samples that are the tracked window's, ``track_skipped`` how many of the
    window's first samples the approach could not reach in time (0 unless the pass rises too late for it).
    """

    index: np.ndarray
    alpha_rad: np.ndarray
    beta_rad: np.ndarray
    phase: np.ndarray
    track: slice
    track_skipped: int
    approach_s: float
    return_s: float
    moves_within_limits: bool = True  # False: an approach or return within the limits did not fit


def timeline(track_index, track_alpha_rad, track_beta_rad, rise_index, set_index, rate_hz, hexapod, park_alpha_rad=0.0,
             approach_before_rise=False):
    """Return the :class:`Timeline` of a tracked window (grid indices ``track_index``, angles) within a pass.

    ``rise_index``/``set_index``: the first and last grid index of the pass. The approach ends at the first
    tracked sample it can reach: when the shortest approach from park would have to start before rise (and
    ``approach_before_rise`` is False), the tracked window starts later, at the first sample for which it
    fits after rise. When none fits (limits too tight for any approach), the approach takes the time
    between rise and the window and ``moves_within_limits`` is False: the plan's flags say where it
    breaks them (likewise a return that no duration makes fit takes 10 s).
    """
    track_index = np.asarray(track_index, dtype=np.int64)
    alpha = np.asarray(track_alpha_rad, dtype=float)
    beta = np.asarray(track_beta_rad, dtype=float)
    convention = hexapod.convention

    def approach(skip):
        entry = state_at(alpha, beta, skip, rate_hz)
        park = park_state(entry.alpha_rad, park_alpha_rad, convention)
        return entry, park, move_duration_s(park, entry, hexapod, rate_hz)

    def fits(skip):
        """The approach joining at tracked sample ``skip``, and whether it starts in time."""
        entry, park, seconds = approach(skip)
        if not math.isfinite(seconds):
            return None
        start = int(track_index[skip]) - int(round(seconds * rate_hz))
        return (entry, park, seconds, start) if approach_before_rise or start >= rise_index else None

    within_limits = True
    skipped, found = 0, fits(0)
    if found is None:
        # later entries leave more time: grow the skip until one fits, then bisect for the first that does
        last = len(track_index) - 3
        low, high = 0, max(1, int(round(rate_hz / 4.0)))
        while high <= last and fits(high) is None:
            low, high = high, high * 2
        if high > last and (last <= low or fits(last) is None):
            high = None
        elif high > last:
            high = last
        if high is not None:
            while high - low > 1:
                middle = (low + high) // 2
                low, high = (low, middle) if fits(middle) is not None else (middle, high)
            skipped, found = high, fits(high)
    if found is None:
        # no entry can be reached within the limits after rise: approach in the time there is, from rise,
        # and let the plan's flags show what it costs
        skipped, within_limits = 0, False
        entry, park, _ = approach(0)
        approach_s = max(int(track_index[0]) - rise_index, 1) / rate_hz
        start = int(track_index[0]) - int(round(approach_s * rate_hz))
    else:
        entry, park, approach_s, start = found
    exit_ = state_at(alpha, beta, len(alpha) - 1, rate_hz)
    home = park_state(exit_.alpha_rad, park_alpha_rad, convention)
    return_s = move_duration_s(exit_, home, hexapod, rate_hz)
    if not math.isfinite(return_s):
        return_s, within_limits = 10.0, False
    approach_alpha, approach_beta = move_samples(park, entry, approach_s, rate_hz)
    back_alpha, back_beta = move_samples(exit_, home, return_s, rate_hz)
    back_alpha, back_beta = np.append(back_alpha[1:], home.alpha_rad), np.append(back_beta[1:], 0.0)
    first = min(rise_index, start)
    track_alpha, track_beta = alpha[skipped:], beta[skipped:]
    end_of_return = int(track_index[-1]) + len(back_alpha)
    last = max(set_index, end_of_return)
    hold_before = start - first
    hold_after = last - end_of_return
    pieces = [
        (np.full(hold_before, park.alpha_rad), np.zeros(hold_before), Phase.PARK),
        (approach_alpha, approach_beta, Phase.APPROACH),
        (track_alpha, track_beta, Phase.TRACK),
        (back_alpha, back_beta, Phase.RETURN),
        (np.full(hold_after, home.alpha_rad), np.zeros(hold_after), Phase.PARK),
    ]
    codes = {p: i for i, p in enumerate(PHASES)}
    alpha_all = np.concatenate([p[0] for p in pieces])
    beta_all = np.concatenate([p[1] for p in pieces])
    phase = np.concatenate([np.full(len(p[0]), codes[p[2]], dtype=np.int8) for p in pieces])
    index = np.arange(first, first + len(alpha_all), dtype=np.int64)
    begin = hold_before + len(approach_alpha)
    return Timeline(index=index, alpha_rad=alpha_all, beta_rad=beta_all, phase=phase,
                    track=slice(begin, begin + len(track_alpha)), track_skipped=skipped, approach_s=approach_s,
                    return_s=return_s, moves_within_limits=within_limits)
