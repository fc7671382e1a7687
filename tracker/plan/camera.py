"""What a tracking camera on the platform sees: the pointed frame from the legs, offsets, the field of view.

Pure functions over arrays (time on axis 0), used by ``tracker camera-sim`` (:mod:`tracker.live.camera`)
frame by frame and by the tests on whole batches.

**The camera frame.** The camera looks along the platform's boresight with zero roll: its axes
``x, y, z`` are the platform's (the columns of ``Q``, platform to base), turned into the station's ENU
frame by the mount (:meth:`~tracker.sky.station.Station.base_from_enu`): ``C = B^T Q``, whose columns
are the axes in ENU. A direction ``s`` (unit, ENU) is seen at the offsets (README, the corrections
protocol)::

    dx = atan2(s . x, s . z)        dy = atan2(s . y, s . z)

and is in the field of view when its angle from the boresight, ``atan2(|s x z|, s . z)``, is at most half
the field (``acquisition.fov_mrad`` is the full field: the circle inscribed in a square sensor, whatever
its roll; :class:`~tracker.plan.acquisition.AcquisitionSettings`).

**The pointed pose.** The controller reports the legs' actual lengths at its own times (``STATUS``).
The lengths at an exposure's mid-time are interpolated linearly between the two replies around it (or
extrapolated from the last two when none is later yet), and the pose is the forward kinematics of those
lengths (:func:`~tracker.hexapod.kinematics.solve_forward`, Newton, seeded from the previous frame's
pose: the branch the platform is on).

**The timeline.** A run compresses and shifts the sky: a time ``t`` on the controller's clock shows the
sky at ``S + (t - T0) K`` (the ``HELLO`` reply of the corrections link: ``sky_ns``, ``t0_ns``, ``speed``).

>>> import numpy as np
>>> axes = np.eye(3)[None]                       # camera axes = ENU axes: boresight up
>>> s = np.array([[np.tan(1e-3), np.tan(-2e-3), 1.0]])
>>> np.round(camera_offsets_rad(s / np.linalg.norm(s), axes) * 1e3, 12).tolist()
[[1.0, -2.0]]
>>> sky_instants_ns(np.array([1_000_000_000]), sky_ns=5_000_000_000, t0_ns=0, speed=20.0).tolist()
[25000000000]
"""

from dataclasses import dataclass
import math

import numpy as np

from tracker.exceptions import SettingError
from tracker.hexapod.kinematics import leg_offsets_m, solve_forward

NS_PER_S = 1_000_000_000
SIGMA_FLOOR_RAD = 0.1e-6  # the sigma sent with noise off: the pointed frame's own resolution (0.1 um lengths)


@dataclass(frozen=True)
class Camera:
    """A simulated tracking camera: full field of view (rad), frame rate (Hz), latency (s) and noise (rad).

    ``latency_s`` is from an exposure's mid-time to its report leaving the camera; ``noise_rad`` the 1
    sigma of each measured offset, per axis (Gaussian, independent between frames and axes).
    """

    fov_rad: float
    rate_hz: float
    latency_s: float
    noise_rad: float

    def __post_init__(self):
        # (field, value in the unit shown, rule, its text): the messages speak the options' units
        rules = (("fov_rad", self.fov_rad * 1e3, 0.0 < self.fov_rad <= math.pi / 2, "within (0, 1570.8] mrad", "mrad"),
                 ("rate_hz", self.rate_hz, 0.0 < self.rate_hz <= 1000.0, "within (0, 1000] Hz", "Hz"),
                 ("latency_s", self.latency_s, 0.0 <= self.latency_s <= 60.0, "within [0, 60] s", "s"),
                 ("noise_rad", self.noise_rad * 1e6, 0.0 <= self.noise_rad <= 0.1, "within [0, 100000] urad", "urad"))
        for name, shown, ok, rule, unit in rules:
            if not (math.isfinite(shown) and ok):
                raise SettingError(name, f"must be {rule}, got {shown:g} {unit}")

    @property
    def period_ns(self):
        """The time between exposures, ns (rounded to the ns)."""
        return int(round(NS_PER_S / self.rate_hz))

    @property
    def latency_ns(self):
        return int(round(self.latency_s * NS_PER_S))

    @property
    def sigma_rad(self):
        """The sigma a report states: the noise, never below :data:`SIGMA_FLOOR_RAD` (the protocol wants > 0)."""
        return max(self.noise_rad, SIGMA_FLOOR_RAD)


def sky_instants_ns(time_ns, sky_ns, t0_ns, speed):
    """Return the instants of the pass ``(N,)`` (int64 UTC ns) that controller times ``time_ns`` show:
    ``S + round((t - T0) K)`` (the corrections link's timeline)."""
    elapsed_ns = np.asarray(time_ns, dtype=np.int64) - np.int64(t0_ns)
    return np.int64(sky_ns) + np.rint(elapsed_ns * float(speed)).astype(np.int64)


def lengths_at(time_ns, status_ns, status_mm):
    """Return ``(lengths_mm (N, 6), bracketed (N,) bool)``: the legs' actual lengths at ``time_ns``.

    ``status_ns`` ``(M,)`` (increasing) and ``status_mm`` ``(M, 6)`` are STATUS replies. Linear between
    the two replies around each time (``bracketed``); before the first or after the last, extrapolated
    linearly from the first or last two (from the one reply held, if there is only one). ``M >= 1``.
    """
    t = np.asarray(time_ns, dtype=np.int64)
    ts = np.asarray(status_ns, dtype=np.int64)
    ls = np.asarray(status_mm, dtype=float).reshape(-1, 6)
    if len(ts) == 1:
        return np.repeat(ls, len(t), axis=0), t == ts[0]
    k = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 2)
    span = (ts[k + 1] - ts[k]).astype(float)
    u = np.where(span > 0, (t - ts[k]) / np.where(span > 0, span, 1.0), 0.0)[:, None]
    bracketed = (t >= ts[0]) & (t <= ts[-1])
    return ls[k] + u * (ls[k + 1] - ls[k]), bracketed


def pointed_poses(lengths_m, geometry, seed_position_m, seed_rotation):
    """Return ``(position_m (N, 3), rotation (N, 3, 3), converged (N,))``: the poses whose legs are ``lengths_m``
    ``(N, 6)`` (the actuators' lengths, as a controller reports them: the joint-centre distances plus the
    geometry's leg offsets, eq. (11)), by Newton iteration from the seeds (the previous frame's pose, or the
    home pose)."""
    joint_distances_m = np.asarray(lengths_m, dtype=float) - leg_offsets_m(geometry)
    found = solve_forward(joint_distances_m, geometry.base_joints_m(), geometry.platform_joints_m(), seed_position_m,
                          seed_rotation)
    return found.position_m, found.rotation, found.converged & (found.position_m[:, 2] > 0.0)


def camera_axes_enu(rotation, base_from_enu):
    """Return the camera frames ``(N, 3, 3)``: columns x, y, z (the platform's axes, zero roll) in ENU,
    ``B^T Q`` for platform rotations ``(N, 3, 3)`` (platform to base) and the mount's ``B`` ``(3, 3)``."""
    return np.asarray(base_from_enu, dtype=float).T @ np.asarray(rotation, dtype=float)


def camera_offsets_rad(direction_enu, axes_enu):
    """Return ``(N, 2)``: ``(dx, dy) = (atan2(s . x, s . z), atan2(s . y, s . z))`` (rad) of directions ``(N, 3)``
    in camera frames ``(N, 3, 3)`` (columns x, y, z in ENU)."""
    s = np.einsum("nij,ni->nj", axes_enu, direction_enu)  # (s . x, s . y, s . z)
    return np.stack([np.arctan2(s[:, 0], s[:, 2]), np.arctan2(s[:, 1], s[:, 2])], axis=1)


def off_axis_rad(direction_enu, axes_enu):
    """Return ``(N,)``: the angle (rad) between directions ``(N, 3)`` and the boresights (z) of ``axes_enu``."""
    z = axes_enu[:, :, 2]
    return np.arctan2(np.linalg.norm(np.cross(direction_enu, z), axis=1), np.sum(direction_enu * z, axis=1))


def in_field(direction_enu, axes_enu, fov_rad):
    """Return ``(N,)`` bool: the direction is within half the full field ``fov_rad`` of the boresight."""
    return off_axis_rad(direction_enu, axes_enu) <= 0.5 * fov_rad


def measured_offsets_rad(true_offsets_rad, noise_rad, rng):
    """Return the offsets ``(N, 2)`` a camera with Gaussian noise ``noise_rad`` (1 sigma per axis) measures:
    the true ones plus independent draws of ``rng`` (a :class:`numpy.random.Generator`; none with noise 0)."""
    offsets = np.asarray(true_offsets_rad, dtype=float)
    if noise_rad == 0.0:
        return offsets.copy()
    return offsets + rng.normal(0.0, noise_rad, offsets.shape)


def residual_statistics(residual_rad, magnitude_rad):
    """Return a JSON-ready summary (urad) of residuals ``(N, 2)`` and their magnitudes ``(N,)``; None for N = 0.

    ``rms``, ``median``, ``p95`` and ``max`` of the magnitude; ``mean`` and ``rms`` of each axis.

    >>> residual_statistics(np.array([[3e-6, 4e-6]]), np.array([5e-6]))["rms_urad"]
    5.0
    """
    residual = np.asarray(residual_rad, dtype=float).reshape(-1, 2) * 1e6
    magnitude = np.asarray(magnitude_rad, dtype=float) * 1e6
    if not len(magnitude):
        return None

    def r(value):
        return round(float(value), 3)

    return {"frames": int(len(magnitude)), "rms_urad": r(np.sqrt(np.mean(magnitude ** 2))),
            "median_urad": r(np.median(magnitude)), "p95_urad": r(np.percentile(magnitude, 95)),
            "max_urad": r(magnitude.max()), "mean_dx_urad": r(residual[:, 0].mean()),
            "mean_dy_urad": r(residual[:, 1].mean()), "rms_dx_urad": r(np.sqrt(np.mean(residual[:, 0] ** 2))),
            "rms_dy_urad": r(np.sqrt(np.mean(residual[:, 1] ** 2)))}
