"""Acquisition: the settings of the scan and of the closed loop, and the sky frame of a predicted track.

The ``[acquisition]`` table (:class:`AcquisitionSettings`) is read by the plan (the scan, the two verdicts),
by ``tracker track --corrections`` (the loop: lost after, stale offsets) and by ``tracker camera-sim`` (the
field of view, the frame rate).

**The sky frame** of a predicted direction ``d`` (unit, ENU) moving at ``d'`` (rad/s) is the right-handed
triple ``(a, c, d)``: ``a`` the along-track unit vector, the part of ``d'`` across ``d`` normalised (where
the satellite goes on the sky), and ``c = d x a`` the cross-track one. An along-track orbit error (a time
bias) moves the satellite mostly along ``a``. An *offset* ``(o_a, o_c)`` (rad) from ``d`` is the direction
``s`` with ``o_a = atan2(s . a, s . d)`` and ``o_c = atan2(s . c, s . d)``: the convention of the camera's
``dx = atan2(s . x, s . z)`` (README, the corrections protocol), so that an offset the camera measures in a
frame aligned with ``(a, c, d)`` is the same number. :func:`offset_directions` and :func:`sky_offsets` are
each other's inverse.

>>> d = np.array([[0.0, 0.0, 1.0]]); rate = np.array([[0.02, 0.0, 0.0]])
>>> along, cross = sky_frame(d, rate)
>>> along.tolist(), cross.tolist()
([[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
>>> s = offset_directions(d, along, cross, np.array([[1e-3, -2e-3]]))
>>> np.round(sky_offsets(d, along, cross, s) * 1e3, 12).tolist()
[[1.0, -2.0]]
"""

from dataclasses import dataclass
import enum
import math

import numpy as np

from tracker.exceptions import SettingError
from tracker.settings import check, setting


class ScanPattern(enum.Enum):
    """How the scan covers the uncertainty region (``acquisition.pattern``)."""

    SPIRAL = "spiral"  # outward from the predicted direction: the most probable places first
    RASTER = "raster"  # lines along the region's long axis, from one side to the other


@dataclass(frozen=True)
class AcquisitionSettings:
    """The acquisition scan and the closed loop: ``[acquisition]``.

    ``fov_rad`` is the camera's full field of view; a frame sees the circle of that diameter about its
    boresight (the circle inscribed in a square sensor of that side, whatever the field's rotation). Scan
    lines are ``(1 - overlap) fov`` apart; along a line consecutive frames are at most
    ``sqrt(fov^2 - line spacing^2)`` apart, so that the footprints of one frame rate leave no gap.
    """

    k_sigma: float = setting(3.0, low=0.0, open_low=True, high=10.0,
                             doc="the uncertainty region is the k-sigma ellipse (3: 98.9 % of a 2-D Gaussian)")
    fov_rad: float = setting(4e-3, key="fov_mrad", scale=1e-3, low=0.0, open_low=True, high=1000.0,
                             doc="the camera's full field of view (the diameter of the circle a frame sees)")
    pattern: ScanPattern = setting(ScanPattern.SPIRAL, doc="spiral (outward from the prediction) or raster")
    overlap: float = setting(0.2, low=0.0, high=0.9, doc="fraction of the field of view shared by adjacent scan lines")
    camera_rate_hz: float = setting(20.0, low=0.0, open_low=True, high=10_000.0,
                                    doc="frames per second: the scan moves at most one frame spacing per frame")
    enabled: bool = setting(False, doc="plans get an acquire phase (a scan) at the start of tracking "
                                       "(tracker plan --acquire)")
    lost_after_s: float = setting(1.0, low=0.0, open_low=True, high=3600.0,
                                  doc="no offset for this long: the loop falls back to the prediction, then scans")
    max_offset_age_s: float = setting(0.5, low=0.0, open_low=True, high=3600.0,
                                      doc="an offset older than this when it arrives is answered OK but not used")
    camera_noise_rad: float = setting(10e-6, key="camera_noise_urad", scale=1e-6, low=0.0, high=1e6,
                                      doc="1 sigma per axis of one offset (centroid and seeing), for the tracking "
                                          "verdict")
    camera_latency_s: float = setting(0.05, low=0.0, high=60.0,
                                      doc="from an exposure's mid-time to its offset reaching the loop")
    estimator_window_s: float = setting(1.0, low=0.0, open_low=True, high=3600.0,
                                        doc="the span of offsets the estimator's straight-line fit averages, for "
                                            "the tracking verdict")

    def __post_init__(self):
        check(self)
        if self.estimator_window_s * self.camera_rate_hz < 2.0:
            raise SettingError("estimator_window_s", f"must hold at least two frames at camera_rate_hz = "
                                                     f"{self.camera_rate_hz:g}, got {self.estimator_window_s:g}")

    @property
    def line_spacing_rad(self):
        """The distance between adjacent scan lines, ``(1 - overlap) fov`` (rad)."""
        return (1.0 - self.overlap) * self.fov_rad

    @property
    def frame_spacing_rad(self):
        """The largest distance between consecutive frames along a line that leaves no gap (rad).

        Footprints of radius ``r = fov / 2`` on a grid of ``line spacing x frame spacing`` cover the plane
        when ``(frame / 2)^2 + (line / 2)^2 <= r^2``.
        """
        return math.sqrt(max(self.fov_rad ** 2 - self.line_spacing_rad ** 2, 0.0))


def line_of_sight_rate(position_enu_m, velocity_enu_m_s):
    """Return the rate ``(N, 3)`` (rad/s) of the unit direction to a target at ``position_enu_m`` ``(N, 3)``
    moving at ``velocity_enu_m_s`` ``(N, 3)`` (both in the station's ENU frame): ``(I - u u^T) v / rho``."""
    rho = np.linalg.norm(position_enu_m, axis=1, keepdims=True)
    u = position_enu_m / rho
    v = np.asarray(velocity_enu_m_s, dtype=float)
    return (v - np.sum(v * u, axis=1, keepdims=True) * u) / rho


def sky_frame(direction_enu, rate_enu):
    """Return ``(along, cross)``, each ``(N, 3)`` unit ENU: the sky frame of directions ``(N, 3)`` moving at
    ``rate_enu`` ``(N, 3)`` (module docstring): ``along`` the part of the rate across the direction,
    normalised; ``cross = direction x along``.

    Where the rate has no part across the direction (a target at rest on the sky), ``along`` is the local
    horizontal to the right of the vertical plane through the direction (``up x d``, or north at the zenith).
    """
    d = np.atleast_2d(np.asarray(direction_enu, dtype=float))
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    rate = np.broadcast_to(np.asarray(rate_enu, dtype=float), d.shape)
    across = rate - np.sum(rate * d, axis=1, keepdims=True) * d
    size = np.linalg.norm(across, axis=1, keepdims=True)
    still = size[:, 0] <= 1e-15
    if np.any(still):
        fallback = np.cross(np.array([0.0, 0.0, 1.0]), d[still])
        small = np.linalg.norm(fallback, axis=1) < 1e-12
        fallback[small] = np.array([0.0, 1.0, 0.0])
        across = across.copy()
        across[still] = fallback - np.sum(fallback * d[still], axis=1, keepdims=True) * d[still]
        size = np.linalg.norm(across, axis=1, keepdims=True)
    along = across / size
    return along, np.cross(d, along)


def offset_directions(direction_enu, along, cross, offsets_rad):
    """Return the unit directions ``(N, 3)`` at offsets ``(N, 2)`` (along, cross; rad) from ``direction_enu``
    ``(N, 3)`` in its sky frame ``along``, ``cross`` (:func:`sky_frame`): ``unit(d + tan(o_a) a + tan(o_c) c)``."""
    o = np.asarray(offsets_rad, dtype=float)
    s = direction_enu + np.tan(o[:, 0:1]) * along + np.tan(o[:, 1:2]) * cross
    return s / np.linalg.norm(s, axis=1, keepdims=True)


def sky_offsets(direction_enu, along, cross, s_enu):
    """Return the offsets ``(N, 2)`` (along, cross; rad) of directions ``s_enu`` ``(N, 3)`` from
    ``direction_enu`` in its sky frame: ``(atan2(s . a, s . d), atan2(s . c, s . d))``."""
    z = np.sum(s_enu * direction_enu, axis=1)
    return np.stack([np.arctan2(np.sum(s_enu * along, axis=1), z), np.arctan2(np.sum(s_enu * cross, axis=1), z)], 1)


# --- the open-loop uncertainty on the sky --------------------------------------------------------------------

@dataclass(frozen=True)
class SkyUncertainty:
    """The orbit's position error projected on the sky frame of the commanded direction, per sample.

    ``projection`` ``(N, 2, 3)`` (rad/m) turns a satellite position error in its RTN frame (radial,
    along-track, cross-track) into the offset (along, cross) it makes on the sky: ``[a; c] (I - u u^T) / rho
    M^T``, ``u`` the line of sight, ``rho`` the range, ``M`` the inertial-to-RTN rotation
    (:func:`tracker.sky.uncertainty.rtn_basis`); ``orbit_covariance_rad2`` ``(N, 2, 2)`` is the orbit's 1-sigma
    covariance there (``P C_rtn P^T``); ``along``, ``cross`` ``(N, 3)`` the sky frame (ENU); ``age_days``
    ``(N,)`` the element set's.
    """

    projection: np.ndarray
    orbit_covariance_rad2: np.ndarray
    along: np.ndarray
    cross: np.ndarray
    age_days: np.ndarray


def sky_uncertainty(line_of_sight, commanded_enu, station, orbit_model, epoch_offset_days):
    """Return the :class:`SkyUncertainty` of samples of a :class:`~tracker.sky.orbit.LineOfSight` whose commanded
    directions are ``commanded_enu`` ``(N, 3)``. ``orbit_model``: an
    :class:`~tracker.sky.uncertainty.OrbitUncertaintyModel` (diagonal RTN errors at the element set's age) or an
    ephemeris's covariance (``covariance_rtn_m2(age)``), as the pointing budget takes them
    (:func:`tracker.plan.budget.sky_terms`; the same frames)."""
    from tracker.plan.budget import inertial_state
    from tracker.sky.uncertainty import rtn_basis, sigma_rtn_m

    g = line_of_sight
    sat_enu, sat_velocity, station_enu, _ = inertial_state(g, station)
    los = sat_enu - station_enu
    rho = np.linalg.norm(los, axis=1)
    u = los / rho[:, None]
    rate = line_of_sight_rate(g.position_enu_m, g.velocity_enu_m_s)
    along, cross = sky_frame(commanded_enu, rate)
    frame = np.stack([along, cross], axis=1)  # (N, 2, 3)
    across = frame - np.einsum("nki,ni->nk", frame, u)[:, :, None] * u[:, None, :]  # [a; c] (I - u u^T)
    projection = across @ np.swapaxes(rtn_basis(sat_enu, sat_velocity), 1, 2) / rho[:, None, None]
    age = epoch_offset_days + g.offset_s / 86400.0
    if hasattr(orbit_model, "covariance_rtn_m2"):
        covariance_rtn = orbit_model.covariance_rtn_m2(age)
    else:
        sigma = sigma_rtn_m(orbit_model, age)
        covariance_rtn = sigma[:, :, None] * np.eye(3)[None] * sigma[:, None, :]
    covariance = projection @ covariance_rtn @ np.swapaxes(projection, 1, 2)
    return SkyUncertainty(projection=projection, orbit_covariance_rad2=covariance, along=along, cross=cross,
                          age_days=age)


def region_semi_axes_rad(orbit_covariance_rad2, earth_orientation_rad, geometry_rad, k_sigma):
    """Return ``(major, minor, orientation)`` ``(N,)`` each of the open-loop region: the k-sigma ellipse of the
    orbit's sky covariance ``(N, 2, 2)`` with the Earth-orientation 1 sigma ``(N,)`` added on both axes (in
    quadrature), both semi-axes widened by the platform-geometry worst case ``(N,)`` (a bound, not a
    statistic: added, as the budget adds it). Radians; the orientation of the major axis from along-track."""
    c = np.asarray(orbit_covariance_rad2, dtype=float)
    e2 = np.asarray(earth_orientation_rad, dtype=float) ** 2
    p, q, s = c[:, 0, 0] + e2, 0.5 * (c[:, 0, 1] + c[:, 1, 0]), c[:, 1, 1] + e2
    half_trace, half_gap = 0.5 * (p + s), np.hypot(0.5 * (p - s), q)
    major = np.sqrt(np.maximum(half_trace + half_gap, 0.0))
    minor = np.sqrt(np.maximum(half_trace - half_gap, 0.0))
    return (k_sigma * major + geometry_rad, k_sigma * minor + geometry_rad, 0.5 * np.arctan2(2.0 * q, p - s))


def max_element_set_age_days(model, projection, earth_orientation_rad, geometry_rad, settings, high_days=60.0):
    """Return the largest element-set age (days) at which the open-loop region's semi-major axis fits half the
    field of view at one sample (``projection`` ``(2, 3)``, the Earth-orientation 1 sigma and the geometry
    worst case there): the orbit model inverted by bisection (its errors grow with the age). 0 when not even a
    fresh element set fits; ``high_days`` when every age up to it does."""
    from tracker.sky.uncertainty import sigma_rtn_m

    half = settings.fov_rad / 2.0

    def semi_major(age):
        sigma = sigma_rtn_m(model, np.atleast_1d(age))
        cov = projection[None] @ (sigma[:, :, None] * np.eye(3)[None] * sigma[:, None, :]) @ projection.T[None]
        return region_semi_axes_rad(cov, np.full(len(cov), earth_orientation_rad), geometry_rad, settings.k_sigma)[0]

    if semi_major(0.0)[0] > half:
        return 0.0
    if semi_major(high_days)[0] <= half:
        return high_days
    low, high = 0.0, high_days
    for _ in range(60):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if semi_major(middle)[0] <= half else (low, middle)
    return low


def max_ephemeris_sigma_m(projection, earth_orientation_rad, geometry_rad, settings):
    """Return the largest 1 sigma per axis (m; radial, along-track and cross-track alike, as
    ``orbit_uncertainty.ephemeris_sigma_m``) of an ephemeris for which the open-loop region's semi-major axis
    fits half the field of view at one sample; 0 when none does. In closed form: with ``C = s^2 P P^T``,
    ``k sqrt(s^2 l + e^2) + g <= fov / 2``, ``l`` the largest eigenvalue of ``P P^T``."""
    room = (settings.fov_rad / 2.0 - geometry_rad) / settings.k_sigma
    if room <= earth_orientation_rad:
        return 0.0
    largest = float(np.linalg.eigvalsh(projection @ projection.T)[-1])
    return math.sqrt((room ** 2 - earth_orientation_rad ** 2) / largest)
