"""The closed loop's estimator: a tracking camera's offsets -> a time bias and a cross-track offset of the orbit.

Pure functions and one small filter object; ``tracker track --corrections`` (:mod:`tracker.live.loop`) feeds
them and :mod:`tracker.plan.regeneration` turns their estimate into leg setpoints.

**The model of the truth** (the kinds of error ground stations correct in real time: ILRS time-bias
functions, a cross-track offset; :mod:`tracker.sky.truth` simulates the same): the true satellite at ``t``
is the predicted one at ``t + b`` (``b`` the *time bias*, s; ahead of the prediction: ``b > 0``), displaced
by ``c`` (the *cross-track offset*, m) along the orbit normal ``unit(r x v)``. On the station's ENU axes of
the instant ``t`` (:func:`biased_directions`)::

    R_true(t) = Rot(k, omega b) R(t + b) + c unit(R x V)          (geocentric, m)

``R``, ``V`` the prediction's geocentric position and inertial velocity on the ENU axes of ``t + b``
(:func:`tracker.plan.budget.inertial_state`), ``Rot(k, omega b)`` the Earth's turn about its axis ``k``
over ``b`` (the ENU axes of ``t`` are those of ``t + b`` turned back: 150 m of the station's motion at
350 km range and 0.5 s is 0.43 mrad, twenty times the 10 ms this estimate must reach). The received
direction is the truth's geometric direction plus the prediction's own light-time and aberration term at
``t + b`` (``receive - unit(position)``: 50 urad, which the 4 km of a 0.5 s bias changes by 1e-2 of it,
0.5 urad); the commanded direction (transmit with its point-ahead, or receive; refracted if the settings
say) likewise. ``tests/test_correction.py`` checks both against :class:`tracker.sky.truth.BiasedTarget`
evaluated by Skyfield.

**The measurement** is absolute: the pointed direction (the legs the controller reports having reached,
by forward kinematics, at the exposure's mid-time) turned by the camera's offset, ``s = C unit(tan dx,
tan dy, 1)`` (:func:`measured_directions`; ``C`` the camera axes, the platform's through the mount). The
actuators' own lag is in the pointed direction, so it does not leak into the orbit's estimate. ``s`` is
compared with the prediction's received direction ``d`` at the instant of the pass the exposure shows, as
an *offset* in ``d``'s sky frame (along-track, cross-track: :func:`tracker.plan.acquisition.sky_frame`,
the frame of the acquisition scan).

**The filter** (:class:`BiasFilter`): an extended Kalman filter over ``x = (b, b', c, c')`` (s, s/s, m,
m/s) on the pass's time (the sky's: a compressed rehearsal runs it faster, the filter does not care).
Constant rates with white accelerations (spectral densities :data:`Q_TIME_BIAS` and :data:`Q_CROSS_TRACK`:
a time bias whose rate wanders by 1e-4 s/s over 100 s, a cross-track rate by 0.1 m/s); the measurement
``h(x)`` is the offset of the model's received direction from ``d``, linearised by central differences
and iterated (Gauss-Newton, up to :data:`ITERATIONS` times) so that the first offset, several mrad from
the prior, lands where it should. An offset whose innovation is beyond :data:`GATE_CHI2` (chi-square, 2
degrees of freedom: 1e-6 of a Gaussian's) of its covariance is rejected and counted, never used.
"""

from dataclasses import dataclass
import math

import numpy as np

from tracker.plan.acquisition import line_of_sight_rate, sky_frame, sky_offsets
from tracker.sky.orbit import EARTH_ANGULAR_VELOCITY_RAD_S, coarse_knots, interpolate_line_of_sight

NS_PER_S = 1_000_000_000
Q_TIME_BIAS = 1e-10  # s^2/s^3: the time bias's rate wanders by ~1e-4 s/s over 100 s
Q_CROSS_TRACK = 1e-4  # m^2/s^3: the cross-track rate by ~0.1 m/s over 100 s
PRIOR_RATE_S_S = 1e-3  # 1 sigma of the time bias's rate before any offset (an element set's along-track drift)
PRIOR_RATE_M_S = 1.0  # 1 sigma of the cross-track rate
GATE_CHI2 = 27.6  # chi-square, 2 dof, P = 1e-6: an innovation beyond it is not the target's
ITERATIONS = 4  # Gauss-Newton steps of an update, at most
ITERATE_ABOVE_S, ITERATE_ABOVE_M = 1e-4, 0.5  # a step larger than this is linearised again (a lock's first offset)
STEP_B_S, STEP_C_M = 1e-3, 1.0  # the central differences of h
SKY_MARGIN_S = 60.0  # the prediction is sampled this far beyond the window (time biases of up to a minute)
POSE_SIGMA_RAD = 1e-6  # added in quadrature to a camera's sigma: the pointed direction's own error


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _rotate(vectors, axis, angle_rad):
    """Rodrigues: ``vectors`` ``(N, 3)`` turned about the unit ``axis`` ``(3,)`` by ``angle_rad`` ``(N,)``."""
    c, s = np.cos(angle_rad)[:, None], np.sin(angle_rad)[:, None]
    return vectors * c + np.cross(axis, vectors) * s + axis * (vectors @ axis)[:, None] * (1.0 - c)


@dataclass(frozen=True)
class PredictedSky:
    """The prediction's line of sight over a pass: Skyfield at knots every ``step_s`` (the plan's route), cubic
    Hermite between (:func:`tracker.sky.orbit.interpolate_line_of_sight`), at any instant of the window.

    Times are offsets in seconds from ``origin_ns`` (UTC ns; :meth:`offset_s` converts exactly).
    """

    coarse: object  # tracker.sky.orbit.LineOfSight at the knots
    origin_ns: int
    station: object
    pointing_settings: object

    @classmethod
    def of(cls, observation, origin_utc, first_ns, last_ns, pointing_settings, step_s=1.0):
        """Sample the prediction of ``observation`` from ``first_ns`` to ``last_ns`` (and :data:`SKY_MARGIN_S` more
        either side) for offsets from ``origin_utc`` (a whole second of UTC, the plan's)."""
        from tracker.sky.orbit import sample_line_of_sight
        from tracker.timeutil import utc_ns

        origin_ns = utc_ns(origin_utc)
        ends = np.array([first_ns - origin_ns, last_ns - origin_ns], dtype=np.int64) / NS_PER_S
        knots = coarse_knots(ends + np.array([-SKY_MARGIN_S, SKY_MARGIN_S]), step_s)
        return cls(sample_line_of_sight(observation, origin_utc, knots), int(origin_ns), observation.station,
                   pointing_settings)

    def offset_s(self, time_ns):
        """Seconds from the origin of UTC ns ``time_ns`` (int64: no rounding of 1.8e18 through a float)."""
        return (np.asarray(time_ns, dtype=np.int64) - np.int64(self.origin_ns)) / NS_PER_S

    def line(self, offset_s):
        """Return the prediction's :class:`~tracker.sky.orbit.LineOfSight` at offsets ``(N,)`` (held within the
        knots' span)."""
        knots = self.coarse.offset_s
        t = np.clip(np.atleast_1d(np.asarray(offset_s, dtype=float)), knots[2], knots[-3])
        return interpolate_line_of_sight(self.coarse, t)

    def seen(self, direction_enu):
        """Return directions ``(N, 3)`` as the atmosphere shows them (refracted when the settings say)."""
        if not self.pointing_settings.refraction:
            return _unit(direction_enu)
        from tracker.sky.pointing import refract_direction

        return refract_direction(direction_enu, self.station.refraction_weather())

    def frame(self, offset_s):
        """Return ``(d, along, cross)`` ``(N, 3)`` each: the predicted received direction (as seen: refracted when
        the settings say) and its sky frame."""
        g = self.line(offset_s)
        d = self.seen(g.receive_enu)
        along, cross = sky_frame(d, line_of_sight_rate(g.position_enu_m, g.velocity_enu_m_s))
        return d, along, cross


def biased_directions(sky, offset_s, time_bias_s, cross_track_m, commanded=True):
    """Return ``(receive_enu, commanded_enu)`` ``(N, 3)``: where the truth of the module docstring's model, with
    a time bias ``time_bias_s`` and a cross-track offset ``cross_track_m`` (scalars or ``(N,)``), is seen at
    pass instants ``offset_s`` ``(N,)`` (from ``sky.origin_ns``): its received direction and the commanded one
    (``sky.pointing_settings``: transmit with point-ahead, or receive), both refracted when the settings say
    (``commanded=False``: None for the second)."""
    from tracker.plan.budget import inertial_state
    from tracker.sky.pointing import Command

    t = np.atleast_1d(np.asarray(offset_s, dtype=float))
    b = np.broadcast_to(np.asarray(time_bias_s, dtype=float), t.shape)
    c = np.broadcast_to(np.asarray(cross_track_m, dtype=float), t.shape)
    g = sky.line(t + b)
    r, v, station_enu, _ = inertial_state(g, sky.station)
    axis = sky.station.enu_from_itrs()[:, 2]  # the Earth's rotation axis on ENU axes
    r = _rotate(r, axis, EARTH_ANGULAR_VELOCITY_RAD_S * b)
    v = _rotate(v, axis, EARTH_ANGULAR_VELOCITY_RAD_S * b)
    truth = _unit(r + c[:, None] * _unit(np.cross(r, v)) - station_enu)
    geometric = _unit(g.position_enu_m)
    receive = sky.seen(truth + g.receive_enu - geometric)
    if not commanded:
        return receive, None
    transmit = Command(sky.pointing_settings.command) is Command.TRANSMIT
    return receive, sky.seen(truth + (g.transmit_enu if transmit else g.receive_enu) - geometric)


def measured_directions(offsets_rad, axes_enu):
    """Return the unit ENU directions ``(N, 3)`` a camera with axes ``axes_enu`` ``(N, 3, 3)`` (columns x, y, z in
    ENU) sees at offsets ``(N, 2)`` ``(dx, dy)``: the inverse of :func:`tracker.plan.camera.camera_offsets_rad`.

    >>> s = measured_directions(np.array([[1e-3, -2e-3]]), np.eye(3)[None])
    >>> np.round(np.arctan2(s[:, :2], s[:, 2:]) * 1e3, 12).tolist()
    [[1.0, -2.0]]
    """
    o = np.asarray(offsets_rad, dtype=float)
    local = np.stack([np.tan(o[:, 0]), np.tan(o[:, 1]), np.ones(len(o))], axis=1)
    return _unit(np.einsum("nij,nj->ni", np.asarray(axes_enu, dtype=float), local))


def sky_offset_of(sky, offset_s, direction_enu):
    """Return the offsets ``(N, 2)`` (along, cross; rad) of directions ``(N, 3)`` from the prediction's received
    direction at ``offset_s`` ``(N,)``, in its sky frame: what :class:`BiasFilter` measures."""
    d, along, cross = sky.frame(offset_s)
    return sky_offsets(d, along, cross, np.atleast_2d(direction_enu))


def lag_from_tracking(error_mm, velocity_mm_s, min_speed_mm_s=1.0):
    """Return ``(lag_s, rows)``: the actuators' lag, the least-squares ``tau`` of ``error = tau velocity`` over
    the legs moving faster than ``min_speed_mm_s`` (a first-order lag trails a ramp by ``v tau``), from the
    controller's tracking errors (commanded - actual) ``(M, 6)`` and the commanded rates ``(M, 6)``; ``(0.0, 0)``
    when no leg moved. The loop commands that far ahead (:mod:`tracker.plan.regeneration`).

    >>> lag_from_tracking(np.full((3, 6), 0.4), np.full((3, 6), 20.0))
    (0.02, 18)
    """
    e = np.asarray(error_mm, dtype=float).reshape(-1)
    v = np.asarray(velocity_mm_s, dtype=float).reshape(-1)
    moving = np.abs(v) > min_speed_mm_s
    if not moving.any():
        return 0.0, 0
    return float(np.sum(e[moving] * v[moving]) / np.sum(v[moving] ** 2)), int(moving.sum())


# -- the filter ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Estimate:
    """The filter's state at ``offset_s`` (pass seconds from the sky's origin): ``x = (b, b', c, c')``, ``P``."""

    offset_s: float
    x: np.ndarray  # (4,) s, s/s, m, m/s
    covariance: np.ndarray  # (4, 4)
    updates: int  # offsets used so far

    @property
    def time_bias_s(self):
        return float(self.x[0])

    @property
    def cross_track_m(self):
        return float(self.x[2])

    @property
    def sigma(self):
        """``(4,)``: 1 sigma of b, b', c, c'."""
        return np.sqrt(np.maximum(np.diag(self.covariance), 0.0))

    def values_at(self, offset_s):
        """Return ``(b, c)`` ``(N,)`` each at pass instants ``offset_s``, extrapolated with the rates."""
        dt = np.asarray(offset_s, dtype=float) - self.offset_s
        return self.x[0] + self.x[1] * dt, self.x[2] + self.x[3] * dt

    def record(self):
        """JSON-able: the state and its 1 sigma."""
        s = self.sigma
        return {"time_bias_s": self.time_bias_s, "time_bias_rate": float(self.x[1]),
                "cross_track_m": self.cross_track_m, "cross_track_rate_m_s": float(self.x[3]),
                "sigma_time_bias_s": float(s[0]), "sigma_time_bias_rate": float(s[1]),
                "sigma_cross_track_m": float(s[2]), "sigma_cross_track_rate_m_s": float(s[3]),
                "offsets_used": self.updates}


@dataclass(frozen=True)
class Update:
    """What one offset did: ``measured`` and ``predicted`` offsets (rad, along/cross), the ``innovation``, its
    ``chi2``, and whether it was ``used`` (within :data:`GATE_CHI2`)."""

    measured: np.ndarray
    predicted: np.ndarray
    chi2: float
    used: bool

    @property
    def innovation(self):
        return self.measured - self.predicted


def _transition(dt):
    f = np.eye(4)
    f[0, 1] = f[2, 3] = dt
    return f


def _process_noise(dt):
    dt = abs(dt)
    block = np.array([[dt ** 3 / 3.0, dt ** 2 / 2.0], [dt ** 2 / 2.0, dt]])
    q = np.zeros((4, 4))
    q[:2, :2] = Q_TIME_BIAS * block
    q[2:, 2:] = Q_CROSS_TRACK * block
    return q


class BiasFilter:
    """The extended Kalman filter of the module docstring over a :class:`PredictedSky`.

    ``prior_sigma`` ``(sigma_b_s, sigma_c_m)``: the 1 sigma before any offset (the rates' are
    :data:`PRIOR_RATE_S_S`, :data:`PRIOR_RATE_M_S`); :meth:`update` takes one offset at a time, in time order
    (an earlier one than the last used is not used: the caller's ORDER rule keeps them in order; the first may
    be at any instant, before ``offset_s`` too).
    """

    def __init__(self, sky, prior_sigma, offset_s=0.0):
        self.sky = sky
        sigma_b, sigma_c = (float(v) for v in prior_sigma)
        if not (sigma_b > 0 and sigma_c > 0 and math.isfinite(sigma_b) and math.isfinite(sigma_c)):
            raise ValueError(f"prior_sigma: expected two positive finite values, got {prior_sigma!r}")
        self.prior = np.diag([sigma_b ** 2, PRIOR_RATE_S_S ** 2, sigma_c ** 2, PRIOR_RATE_M_S ** 2])
        self.estimate = Estimate(float(offset_s), np.zeros(4), self.prior.copy(), 0)

    def reset(self, offset_s):
        """Forget every offset: back to the prior at ``offset_s``."""
        self.estimate = Estimate(float(offset_s), np.zeros(4), self.prior.copy(), 0)

    def predicted(self, offset_s):
        """The :class:`Estimate` propagated to ``offset_s`` (not kept)."""
        e = self.estimate
        dt = float(offset_s) - e.offset_s
        f = _transition(dt)
        return Estimate(float(offset_s), f @ e.x, f @ e.covariance @ f.T + _process_noise(dt), e.updates)

    def _h(self, offset_s, states, frame):
        """The measured offsets ``(K, 2)`` the model predicts at one instant for states ``(K, 4)``."""
        d, along, cross = frame
        k = len(states)
        receive, _ = biased_directions(self.sky, np.full(k, offset_s), states[:, 0], states[:, 2], commanded=False)
        return sky_offsets(np.repeat(d, k, 0), np.repeat(along, k, 0), np.repeat(cross, k, 0), receive)

    def linearised(self, offset_s, x, frame=None):
        """Return ``(h(x) (2,), H (2, 4))``: the predicted offset at ``x`` and its rate per state component (central
        differences, the five states in one evaluation)."""
        frame = self.sky.frame(np.array([offset_s])) if frame is None else frame
        states = np.repeat(np.asarray(x, dtype=float)[None], 5, axis=0)
        states[1, 0] += STEP_B_S
        states[2, 0] -= STEP_B_S
        states[3, 2] += STEP_C_M
        states[4, 2] -= STEP_C_M
        h = self._h(offset_s, states, frame)
        jacobian = np.zeros((2, 4))
        jacobian[:, 0] = (h[1] - h[2]) / (2.0 * STEP_B_S)
        jacobian[:, 2] = (h[3] - h[4]) / (2.0 * STEP_C_M)
        return h[0], jacobian

    def update(self, offset_s, measured_rad, sigma_rad, gate=True):
        """Fold in an offset ``(2,)`` (along, cross; rad) measured at pass instant ``offset_s`` with 1 sigma
        ``sigma_rad`` per axis; return its :class:`Update`. Beyond the gate it is not used (``gate=False``: used
        whatever its innovation)."""
        offset_s = float(offset_s)
        if self.estimate.updates == 0 and offset_s < self.estimate.offset_s:
            self.reset(offset_s)  # before any offset the prior holds at any instant (a sighting on the approach)
        if offset_s < self.estimate.offset_s:
            return Update(np.asarray(measured_rad, dtype=float), np.full(2, np.nan), math.inf, False)
        prior = self.predicted(offset_s)
        frame = self.sky.frame(np.array([offset_s]))
        z = np.asarray(measured_rad, dtype=float)
        r = np.eye(2) * (float(sigma_rad) ** 2 + POSE_SIGMA_RAD ** 2)
        x, p0 = prior.x.copy(), prior.covariance
        predicted, h = self.linearised(offset_s, x, frame)
        innovation = z - predicted
        chi2 = float(innovation @ np.linalg.solve(h @ p0 @ h.T + r, innovation))
        if gate and not chi2 <= GATE_CHI2:
            return Update(z, predicted, chi2, False)
        at_x = predicted
        for iteration in range(ITERATIONS):  # Gauss-Newton about the latest iterate (an iterated EKF)
            if iteration:
                at_x, h = self.linearised(offset_s, x, frame)
            gain = p0 @ h.T @ np.linalg.inv(h @ p0 @ h.T + r)
            new = prior.x + gain @ (z - at_x - h @ (prior.x - x))
            step = new - x
            x = new
            if abs(step[0]) < ITERATE_ABOVE_S and abs(step[2]) < ITERATE_ABOVE_M:  # linear enough here
                break
        covariance = (np.eye(4) - gain @ h) @ p0
        self.estimate = Estimate(offset_s, x, 0.5 * (covariance + covariance.T), prior.updates + 1)
        return Update(z, predicted, chi2, True)

    def sky_covariance(self, offset_s):
        """Return the ``(2, 2)`` covariance (rad^2, along/cross) of the estimate's direction at ``offset_s``."""
        e = self.predicted(offset_s)
        _, h = self.linearised(offset_s, e.x)
        return h @ e.covariance @ h.T


def prior_sigma_from_region(sky, offset_s, region):
    """Return ``(sigma_b_s, sigma_c_m)``: the 1 sigma of a time bias and a cross-track offset whose directions at
    ``offset_s`` fill the k-sigma ``region`` (:class:`tracker.plan.scan.Ellipse`, the plan's open-loop region:
    orbit, Earth orientation and the platform geometry's worst case) along and across the track."""
    _, h = BiasFilter(sky, (1.0, 1.0), offset_s).linearised(offset_s, np.zeros(4))
    c, s = math.cos(region.orientation_rad), math.sin(region.orientation_rad)
    half = np.array([abs(c) * region.semi_major_rad + abs(s) * region.semi_minor_rad,
                     abs(s) * region.semi_major_rad + abs(c) * region.semi_minor_rad]) / region.k_sigma
    along_rate = math.hypot(h[0, 0], h[1, 0])  # rad per s of time bias
    across_rate = math.hypot(h[0, 2], h[1, 2])  # rad per m of cross-track offset
    return float(half[0] / along_rate), float(half[1] / across_rate)
