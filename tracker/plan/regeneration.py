"""The closed loop's setpoints: the legs of the corrected direction, blended into a trajectory without a step.

Pure functions over the plan's arrays (time on axis 0, plan time, SI units); ``tracker track
--corrections`` (:mod:`tracker.live.loop`) calls :func:`regenerate` with the estimate of
:mod:`tracker.plan.correction` and sends what it returns.

**The target** (:func:`target_legs`) at a sample of the tracked window (``acquire`` and ``track``) is the
commanded direction of the estimated truth (:func:`tracker.plan.correction.biased_directions`: the
receive direction for what the camera sees, the transmit direction with its point-ahead for the laser,
as ``pointing.command`` says), optionally turned by a re-acquisition scan's offsets in its sky frame,
aimed (the platform angles of the boresight, :func:`tracker.hexapod.attitude.angles_for_boresight`) and
turned into legs (inverse kinematics at the home position); its rates by central differences on the
sample grid, as the plan's. It is evaluated ``advance_s`` ahead: the actuators' lag, which the
controller's tracking error measures (:func:`tracker.plan.correction.lag_from_tracking`), is commanded
away (a first-order lag fed ``L(t + tau)`` follows ``L(t)`` to ``tau^2 L''/2``). After the window, the
difference to the plan's return is carried on by its Taylor polynomial of second order and faded out
over :data:`FADE_S` (``(1 - w) (D + D' s + D'' s^2 / 2)``), so that the return's quintic is rejoined C2.

**The blend** (:func:`blend`): from the first sample not yet sent (``start``), the new trajectory is
``L + w(u) (T - L)`` with ``L`` the current one, ``T`` the target and ``w`` the quintic smoothstep
``10 u^3 - 15 u^4 + 6 u^5`` of ``u = (t - t_0) / T_b`` (``t_0`` the last unchanged sample): ``w``, ``w'``
and ``w''`` vanish at ``u = 0`` and ``w - 1``, ``w'``, ``w''`` at ``u = 1``, so the leg lengths, their
velocities and accelerations have no step where the blend starts and ends (C2, checked by
``tests/test_regeneration.py`` on the controller's own cubic). The rates are those of the blend itself,
``V + w' (T - L) / T_b + w (V_T - V)``.

**The re-check**: every regenerated setpoint, and the segment that joins it to the last one kept, through
:func:`tracker.plan.recheck.recheck_setpoints` (the cubic the controller executes, the pose by forward
kinematics, joints, collisions, conditioning; tilt and the pointing budget where the beam is on, which
for a regenerated sample is where its corrected direction is within the tilt limit). The shortest blend of
:data:`BLENDS_S` whose cubic keeps every leg within its stroke, speed and acceleration is taken; if the
re-check then refuses anything, the regeneration is refused and the current trajectory kept.
"""

from dataclasses import dataclass

import numpy as np

from tracker.hexapod.attitude import angles_for_boresight, angles_from_direction, rotation_matrix
from tracker.hexapod.kinematics import leg_lengths_m
from tracker.plan.acquisition import line_of_sight_rate, offset_directions, sky_frame
from tracker.plan.correction import biased_directions

BLENDS_S = (0.5, 1.0, 2.0, 4.0, 8.0)  # plan-time blend durations tried, shortest first
FADE_S = 2.0  # the difference to the plan's return is faded out over this long after the window
TILT_MARGIN_RAD = 1e-6  # a regenerated sample's beam is on within the tilt limit less this


def smoothstep(u):
    """Return ``(w, dw/du, d2w/du2)`` of the quintic smoothstep ``10 u^3 - 15 u^4 + 6 u^5``, ``u`` clipped to [0, 1].

    >>> [round(float(v), 12) + 0.0 for v in np.concatenate(smoothstep(np.array([0.0, 0.5, 1.0])))]
    [0.0, 0.5, 1.0, 0.0, 1.875, 0.0, 0.0, 0.0, 0.0]
    """
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return (u ** 3 * (10.0 - 15.0 * u + 6.0 * u ** 2), 30.0 * u ** 2 * (1.0 - u) ** 2,
            60.0 * u * (1.0 - u) * (1.0 - 2.0 * u))


def blend(time_ns, length_m, velocity_m_s, target_m, target_m_s, start_ns, duration_s):
    """Return ``(length (N, 6), velocity (N, 6))``: ``length_m`` blended into ``target_m`` from ``start_ns`` over
    ``duration_s`` (module docstring); samples at or before ``start_ns`` are unchanged."""
    u = (np.asarray(time_ns, dtype=np.int64) - np.int64(start_ns)) / (duration_s * 1e9)
    w, dw, _ = smoothstep(u)
    w, dw = w[:, None], dw[:, None] / duration_s
    gap = target_m - length_m
    return length_m + w * gap, velocity_m_s + dw * gap + w * (target_m_s - velocity_m_s)


def _rates(values, rate_hz):
    """First derivatives by central differences, second order (one-sided at the ends), as the plan's."""
    if len(values) < 3:
        return np.zeros_like(values)
    return np.gradient(values, 1.0 / rate_hz, axis=0, edge_order=2)


@dataclass(frozen=True)
class LoopPlan:
    """What the loop regenerates from: a plan's trajectory (plan time) and its sky.

    ``time_ns`` ``(N,)``, ``length_m``, ``velocity_m_s`` ``(N, 6)``, ``alpha_rad``, ``beta_rad`` ``(N,)`` (the
    plan's angles: the branch of the corrected ones, the legs' share of a scan), ``phase`` ``(N,)``
    (:data:`~tracker.plan.motion.PHASES` codes), ``track`` the tracked window's slice (its acquire samples
    too), ``sun`` ``(N,)`` the plan's Sun warnings.
    """

    time_ns: np.ndarray
    length_m: np.ndarray
    velocity_m_s: np.ndarray
    alpha_rad: np.ndarray
    beta_rad: np.ndarray
    phase: np.ndarray
    track: slice
    rate_hz: float
    hexapod: object
    station: object
    sky: object  # tracker.plan.correction.PredictedSky
    sun: np.ndarray

    @classmethod
    def of(cls, plan, hexapod, station, sky):
        """The loop's view of a :class:`~tracker.plan.trajectory.Plan` on ``hexapod`` at ``station``."""
        from tracker.hexapod.limits import Violation

        t = plan.trajectory
        return cls(time_ns=np.asarray(t.time_ns), length_m=np.asarray(t.length_m),
                   velocity_m_s=np.asarray(t.velocity_m_s), alpha_rad=np.asarray(t.alpha_rad),
                   beta_rad=np.asarray(t.beta_rad), phase=np.asarray(t.phase), track=t.track,
                   rate_hz=float(plan.rate_hz), hexapod=hexapod, station=station, sky=sky,
                   sun=(np.asarray(t.pose_flags) & int(Violation.SUN)) != 0)

    @property
    def fade_stop(self):
        """One past the last sample the fade after the window reaches (the rest is the plan's, always)."""
        end_ns = int(self.time_ns[self.track.stop - 1]) + int(FADE_S * 1e9)
        return min(int(np.searchsorted(self.time_ns, end_ns, side="right")), len(self.time_ns))

    def beam_phase(self):
        """``(N,)`` bool: the samples where the beam may be on once locked (the tracked window)."""
        on = np.zeros(len(self.time_ns), dtype=bool)
        on[self.track] = True
        return on


@dataclass(frozen=True)
class Aim:
    """What a target is made of: the :class:`~tracker.plan.correction.Estimate`, how far ahead it is commanded
    (``advance_s``, plan time: the actuators' lag times the speed), and a re-acquisition scan (a
    :class:`tracker.plan.scan.Scan` starting at plan time ``scan_start_ns``) or None."""

    estimate: object
    advance_s: float = 0.0
    scan: object = None
    scan_start_ns: int = 0


def target_legs(loop, index, aim):
    """Return ``(length_m (n, 6), tilt_rad (n,))`` of the corrected direction at the samples ``index`` (a contiguous
    ``(n,)`` range of the trajectory), ``aim.advance_s`` ahead."""
    sky, hexapod = loop.sky, loop.hexapod
    t = sky.offset_s(loop.time_ns[index]) + aim.advance_s
    b, c = aim.estimate.values_at(t)
    _, commanded = biased_directions(sky, t, b, c)
    if aim.scan is not None:
        g = sky.line(t + b)
        along, cross = sky_frame(commanded, line_of_sight_rate(g.position_enu_m, g.velocity_enu_m_s))
        elapsed = t - sky.offset_s(np.array([aim.scan_start_ns]))[0]
        commanded = offset_directions(commanded, along, cross, aim.scan.offsets(elapsed))
    base = commanded @ loop.station.base_from_enu().T
    geometry, convention = hexapod.geometry, hexapod.convention
    reference = float(loop.alpha_rad[index[0]])
    if geometry.boresight_rad is None:
        alpha, beta = angles_from_direction(base, reference_alpha_rad=reference)
    else:
        alpha, beta = angles_for_boresight(base, geometry.boresight(), convention, reference)
    rotation = rotation_matrix(alpha, beta, convention)
    position = np.broadcast_to(np.asarray(geometry.home_position_m, dtype=float), (len(alpha), 3))
    pointed = rotation @ geometry.boresight()
    return leg_lengths_m(position, rotation, geometry), np.arccos(np.clip(pointed[:, 2], -1.0, 1.0))


def target_trajectory(loop, start, aim):
    """Return ``(stop, length_m, velocity_m_s, tilt_rad)``: the target of ``aim`` over samples ``start..stop-1``
    (module docstring: the corrected direction to the window's end, then the fade), ``(stop - start, ...)``;
    ``tilt_rad`` is NaN after the window."""
    track_stop, stop = loop.track.stop, loop.fade_stop
    inside = max(track_stop - start, 0)
    # two samples of margin each side give the rates central differences at both ends of the window
    lo, hi = max(start - 2, loop.track.start), min(track_stop + 2, len(loop.time_ns))
    index = np.arange(lo, hi)
    legs, tilt = target_legs(loop, index, aim)
    rates = _rates(legs, loop.rate_hz)
    keep = slice(start - lo, start - lo + inside)
    length, velocity = legs[keep], rates[keep]
    tilts = np.full(stop - start, np.nan)
    tilts[:inside] = tilt[keep]
    if stop > max(start, track_stop):  # the fade: the difference to the plan's return, carried on and faded
        last = track_stop - 1 - lo  # the window's last sample, in the target's rows
        plan_rows = slice(lo, hi)
        diff = legs - loop.length_m[plan_rows]
        d_rate = rates - loop.velocity_m_s[plan_rows]
        h = 1.0 / loop.rate_hz
        d2 = (2 * diff[last] - 5 * diff[last - 1] + 4 * diff[last - 2] - diff[last - 3]) / h ** 2
        after = np.arange(max(start, track_stop), stop)
        s = ((loop.time_ns[after] - loop.time_ns[track_stop - 1]) / 1e9)[:, None]
        span = max((int(loop.time_ns[stop - 1]) - int(loop.time_ns[track_stop - 1])) / 1e9, h)
        w, dw, _ = smoothstep(s[:, 0] / span)
        w, dw = w[:, None], dw[:, None] / span
        poly = diff[last] + d_rate[last] * s + 0.5 * d2 * s ** 2
        poly_rate = d_rate[last] + d2 * s
        length = np.concatenate([length, loop.length_m[after] + (1.0 - w) * poly])
        velocity = np.concatenate([velocity, loop.velocity_m_s[after] + (1.0 - w) * poly_rate - dw * poly])
    return stop, length, velocity, tilts


@dataclass(frozen=True)
class Regeneration:
    """A regenerated stretch: samples ``start..stop-1`` of ``length_m``/``velocity_m_s`` (plan time, m and m/s),
    its ``blend_s``, the :class:`~tracker.plan.recheck.Recheck` of it (with the segment into it), and
    ``accepted``; ``reason`` says why not. ``beam_on`` ``(stop - start,)``: where its beam is on."""

    aim: Aim
    start: int
    stop: int
    length_m: np.ndarray
    velocity_m_s: np.ndarray
    beam_on: np.ndarray
    blend_s: float
    recheck: object
    accepted: bool
    reason: str = None

    def record(self):
        """JSON-able: the stretch, the blend, the re-check's verdict."""
        return {"start": self.start, "stop": self.stop, "blend_s": self.blend_s, "accepted": self.accepted,
                "reason": self.reason, "beam_on": int(np.sum(self.beam_on)),
                "refused": None if self.recheck is None else self.recheck.count,
                "first": None if self.recheck is None else self.recheck.first}


def regenerate(loop, current_m, current_m_s, start, aim, forced=False, blends_s=BLENDS_S):
    """Return the :class:`Regeneration` of ``aim`` blended into the current trajectory (``current_m``,
    ``current_m_s`` ``(N, 6)``, plan time) from sample ``start`` (the first not yet sent; ``>= 1``).

    The shortest of ``blends_s`` whose cubic is within the stroke, speed and acceleration limits, then the
    whole re-check (module docstring). ``forced``: soft limits waived, as ``--force``.
    """
    from tracker.plan.recheck import cubic_flags, recheck_setpoints

    start = max(int(start), loop.track.start, 1)
    if start >= loop.track.stop:
        return Regeneration(aim, start, start, None, None, np.zeros(0, bool), 0.0, None, False,
                            "the tracked window is over")
    stop, target, target_rate, tilt = target_trajectory(loop, start, aim)
    beam_on = np.zeros(stop - start, dtype=bool)
    beam_on[:] = tilt <= loop.hexapod.limits.beta_max_rad - TILT_MARGIN_RAD  # NaN after the window: off
    if aim.scan is not None:  # the beam waits for the target while scanning again
        scanning = loop.time_ns[start:stop] < aim.scan_start_ns + int(aim.scan.duration_s * 1e9)
        beam_on &= ~scanning
    time_ns = loop.time_ns[start - 1:stop]
    limits = loop.hexapod.limits
    chosen = None
    for blend_s in blends_s:
        length, velocity = blend(loop.time_ns[start:stop], current_m[start:stop], current_m_s[start:stop], target,
                                 target_rate, int(loop.time_ns[start - 1]), blend_s)
        rows = np.vstack([current_m[start - 1:start], length])
        rates = np.vstack([current_m_s[start - 1:start], velocity])
        if not cubic_flags(time_ns, rows, rates, limits).any():
            chosen = (blend_s, length, velocity)
            break
    if chosen is None:
        blend_s = blends_s[-1]
        reason = f"no blend of up to {blend_s:g} s keeps the legs within their stroke, speed and acceleration"
    else:
        blend_s, length, velocity = chosen
        reason = None
    lo = max(start - 2, 0)
    on = np.concatenate([np.zeros(start - lo, dtype=bool), beam_on])
    checked = recheck_setpoints(loop.time_ns[lo:stop], np.vstack([current_m[lo:start], length]),
                                np.vstack([current_m_s[lo:start], velocity]), loop.hexapod, forced=forced,
                                beam_on=on, sun=loop.sun[lo:stop])
    accepted = chosen is not None and checked.count == 0
    if chosen is not None and not accepted:
        reason = f"the re-check refuses {checked.count} of {stop - lo} setpoints (the first: {checked.first})"
    return Regeneration(aim, start, stop, length, velocity, beam_on, blend_s, checked, accepted, reason)


def scan_region(filter_, offset_s, settings, scale=1.0):
    """Return the :class:`tracker.plan.scan.Ellipse` a re-acquisition scans about the estimate at ``offset_s``: the
    ``settings.k_sigma`` ellipse of the estimate's direction covariance, ``scale`` times, and at least the
    camera's field of view across (a scan needs something to search)."""
    from tracker.plan.scan import Ellipse

    region = Ellipse.from_covariance(filter_.sky_covariance(offset_s), settings.k_sigma)
    floor = settings.fov_rad
    return Ellipse(max(region.semi_major_rad * scale, floor), max(region.semi_minor_rad * scale, floor),
                   region.orientation_rad, region.k_sigma)


@dataclass(frozen=True)
class _Window:
    """What :func:`tracker.plan.scanplan.scan_limits` reads of a plan being made, from a :class:`LoopPlan`."""

    loop: LoopPlan

    @property
    def rate_hz(self):
        return self.loop.rate_hz

    @property
    def hexapod(self):
        return self.loop.hexapod

    @property
    def station(self):
        return self.loop.station

    @property
    def alpha_rad(self):
        return self.loop.alpha_rad

    @property
    def beta_rad(self):
        return self.loop.beta_rad

    @property
    def time_ns(self):
        return self.loop.time_ns

    def sky_at(self, index):
        from tracker.sky.pointing import pointing

        sky = self.loop.sky
        g = sky.line(sky.offset_s(self.loop.time_ns[index]))
        return g, pointing(g, self.loop.station, sky.pointing_settings)


def scan_limits_at(loop, index):
    """Return the :class:`tracker.plan.scan.ScanLimits` the legs leave a scan over samples ``index`` (at least two)
    of the trajectory, by the plan's own rule (:func:`tracker.plan.scanplan.scan_limits`), or None when the
    track uses up a limit there."""
    from tracker.plan.scanplan import scan_limits

    return scan_limits(_Window(loop), np.asarray(index))
