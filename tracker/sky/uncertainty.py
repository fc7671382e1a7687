"""Orbit-prediction uncertainty of an SGP4/TLE position, and what it does to the pointing direction.

Three pieces, each plain vectorised numpy in SI units:

1. :class:`OrbitUncertaintyModel` and :func:`sigma_rtn_m`: the 1-sigma position error of an SGP4
   prediction in the satellite's radial / along-track / cross-track frame as a function of the age
   of the element set, ``sigma_i(dt) = sqrt(a_i^2 + (b_i |dt|)^2 + (c_i dt^2)^2)``.
2. :func:`rtn_basis`, :func:`inertial_to_rtn`, :func:`rtn_covariance_to_inertial`: the frame.
3. :func:`line_of_sight_uncertainty`: the position covariance projected on the plane across the
   line of sight and divided by the range, i.e. the 1-sigma ellipse of the direction to the
   satellite, in radians.

The fit of the model to a satellite's own element-set history is :mod:`tracker.sky.tle_history`.

Frame convention (Vallado's RSW, also called RIC or RTN): ``R = r/|r|``; ``N = (r x v)/|r x v|``,
the orbit normal; ``T = N x R``, in the orbit plane, ahead of the satellite (equal to the velocity
direction for a circular orbit). A position error ``dr`` has components ``(dR, dT, dN) = M dr``
where the rows of ``M`` are ``R, T, N``; positive ``dT`` means "ahead of where the orbit puts it".
``r`` and ``v`` must be inertial (TEME, GCRS, ...): an Earth-fixed velocity tilts ``N`` by ~3 deg.
"""

from dataclasses import asdict, dataclass, fields
import enum

import numpy as np

from tracker.exceptions import TrackerError
from tracker.settings import check, setting


class OrbitUncertaintyError(TrackerError):
    """An orbit-uncertainty model, its inputs, or an element-set history cannot be used."""


@dataclass(frozen=True)
class OrbitUncertaintyModel:
    """The coefficients of ``sigma_i(dt) = sqrt(a_i^2 + (b_i |dt|)^2 + (c_i dt^2)^2)``, per RTN axis.

    ``dt`` is the element set's age in days (prediction time minus epoch, either sign: propagating
    backwards grows too). ``*_m`` is the 1-sigma error at epoch (``a_i``), ``*_m_per_day`` the
    linear growth (``b_i``; a mean-motion error ``dn`` makes along-track error ``a dn dt``) and
    ``*_m_per_day2`` the quadratic growth (``c_i``; a mismodelled drag deceleration makes
    along-track error grow as ``dt^2``). The three terms are independent and added in quadrature;
    the axes are taken as uncorrelated (a diagonal RTN covariance).

    **Defaults** (1-sigma, a LEO element set from the US catalogue, low-to-moderate drag):

    * At epoch, ``R, T, N = 100, 470, 130 m``: the LEO class of Flohrer, Krag & Klinkrad,
      "Assessment and Categorization of TLE Orbit Errors for the US SSN Catalogue", AMOS Conference
      2008 (ESA/ESOC; 2008 catalogue snapshot, TLE states compared with orbit determinations from
      TLE pseudo-observations), table 1 as transcribed in a secondary source; the primary PDF
      (amostech.com/TechnicalPapers/2008/Orbital_Debris/Flohrer.pdf) could not be read where this
      module was written, so the second digit is unchecked. Consistent with Vallado, Crawford,
      Hujsak & Kelso, "Revisiting Spacetrack Report #3", AIAA 2006-6753: "TLE data is accurate to
      about a kilometer or so at epoch and it quickly degrades".
    * Along-track growth ``2000 m/day``, linear: Kahr, Montenbruck & O'Keefe, "Estimation and
      Analysis of Two-Line Elements for Small Satellites", J. Spacecraft and Rockets 50(2), 2013
      (doi 10.2514/1.A32352; title and abstract checked, volume and DOI not): NORAD element sets of a
      10 x 10 x 35 cm nanosatellite (CanX-2) and two microsatellites, assessed against GPS precise
      orbits, show a "spread of five-day along-track propagation errors" of 10 km. That spread is taken
      as the 1-sigma at 5 days (conservative if it is a full range):
      ``sqrt(10000^2 - 470^2) / 5 = 2000 m/day``. One anchor cannot separate linear from quadratic
      growth; it is put in the linear term, which is what a mean-motion error of the element set gives
      and what dominates when drag is low.
    * Radial, cross-track: no growth. A mean-motion error that drifts 2 km/day along-track is a
      semi-major-axis error of ``(2/3) * 2000 / n = 15 m`` (``n`` ~ 92 rad/day), negligible
      against 100 m; orbit-plane errors stay bounded (they oscillate once per revolution).

    **Validity**: the Kahr et al. satellites fly ~630-780 km sun-synchronous orbits (CanX-2 since
    2008, the microsatellites from 2010; mission data, not from the paper's abstract), so 2008-2012:
    low solar activity, the cycle 23/24 minimum and the slow rise of cycle 24. Ages up to ~5 days;
    beyond, the linear term is an extrapolation and drag makes the true growth faster.

    **A 350 km CubeSat near solar maximum** should expect an order of magnitude more. Riesing,
    "Orbit Determination from Two Line Element Sets of ISS-Deployed CubeSats", 29th AIAA/USU
    Conference on Small Satellites 2015, SSC15-VIII-5: ten Flock-1B CubeSats at ~400 km in
    September 2014 (near the cycle-24 maximum), truth from two-way ranging: "the 1-sigma in-track
    propagation error after one day ranges from 10-30 km", "20-70 km" after two days. Density at
    350 km is ~2-2.5 times that at 400 km, so the drag term is larger still. See
    :data:`LOW_LEO_SOLAR_MAX_MODEL`; better, fit the satellite's own history
    (:func:`tracker.sky.tle_history.fit_history`). At 350 km range 1 km across the line of sight
    is 2.9 mrad, so even the default model alone uses up a 3.5 mrad pointing budget (1225 m across
    the line of sight at 350 km) for element sets older than about 13 hours.
    """

    radial_m: float = setting(100.0, low=0.0, doc="1-sigma radial error at epoch (Flohrer et al. 2008, LEO)")
    radial_m_per_day: float = setting(0.0, low=0.0, doc="its linear growth with the element set's age")
    radial_m_per_day2: float = setting(0.0, low=0.0, doc="its quadratic growth")
    along_track_m: float = setting(470.0, low=0.0, doc="1-sigma along-track error at epoch (Flohrer et al. 2008)")
    along_track_m_per_day: float = setting(2000.0, low=0.0, doc="linear growth (Kahr et al. 2013: 10 km at 5 days)")
    along_track_m_per_day2: float = setting(0.0, low=0.0, doc="quadratic growth (drag mismodelling)")
    cross_track_m: float = setting(130.0, low=0.0, doc="1-sigma cross-track error at epoch (Flohrer et al. 2008)")
    cross_track_m_per_day: float = setting(0.0, low=0.0, doc="its linear growth")
    cross_track_m_per_day2: float = setting(0.0, low=0.0, doc="its quadratic growth")

    def __post_init__(self):
        check(self)  # SettingError("along_track_m: must be >= 0, got -1"): the config reader adds file and line
        for f in fields(self):
            object.__setattr__(self, f.name, float(getattr(self, f.name)))

    def as_dict(self):
        """Return the coefficients as a plain ``{field: float}`` dict (TOML / JSON ready)."""
        return asdict(self)

    def coefficients(self):
        """Return ``(a, b, c)`` as three ``(3,)`` arrays over (R, T, N): m, m/day, m/day^2."""
        a = np.array([self.radial_m, self.along_track_m, self.cross_track_m])
        b = np.array([self.radial_m_per_day, self.along_track_m_per_day, self.cross_track_m_per_day])
        c = np.array([self.radial_m_per_day2, self.along_track_m_per_day2, self.cross_track_m_per_day2])
        return a, b, c


DEFAULT_MODEL = OrbitUncertaintyModel()


class Source(enum.Enum):
    """Where the plan's orbit-prediction uncertainty comes from (``--orbit-uncertainty``)."""

    MODEL = "model"  # the [orbit_uncertainty] coefficients (default: OrbitUncertaintyModel's)
    HISTORY = "history"  # fitted from the element file's own history of the satellite (tle_history)


# The orbit term of a CCSDS OEM that carries no covariance (tracker.sky.ephemeris.orbit_term): a constant 1 sigma
# in each of radial, along-track and cross-track. 10 m is the single-frequency GPS navigation fix of a LEO
# satellite, the accuracy class of the GPS-based ephemerides CubeSat operators publish: the GPS SPS Performance
# Standard (5th ed., April 2020, section 3.8) gives <= 9 m horizontal and <= 15 m vertical, 95 %, global average,
# for a terrestrial user, i.e. ~4 and ~8 m 1 sigma per axis, and a receiver in LEO sees a comparable
# geometry with less atmosphere; a nanosatellite receiver's fixes are at the 10 m level in orbit (Narayana et
# al., "Hummingbird", Commun. ACM 65(11), 2022). The standard's figures are as recalled, its tables not re-read
# where this was written. An
# ephemeris fitted to many fixes (orbit determination) is better within its fit and worse in prediction
# beyond it, where drag makes the along-track error grow: a predicted OEM should carry its covariance, or
# this key be raised to the error expected at the pass.
EPHEMERIS_SIGMA_M = 10.0


@dataclass(frozen=True)
class OrbitUncertaintySettings:
    """Which orbit-uncertainty model the plan uses: ``[orbit_uncertainty] source``; and the orbit term of an
    ephemeris without a covariance, ``ephemeris_sigma_m`` (see :data:`EPHEMERIS_SIGMA_M`)."""

    source: Source = setting(Source.MODEL, doc="model: the coefficients below; history: fit the element file's "
                                               "history of the satellite (at least 3 epochs)")
    ephemeris_sigma_m: float = setting(EPHEMERIS_SIGMA_M, low=0.0, open_low=True,
                                       doc="1-sigma per axis (R, T, N) of an OEM without a covariance")

    def __post_init__(self):
        check(self)

# Riesing 2015 (SSC15-VIII-5; see the OrbitUncertaintyModel docstring): ISS-deployed CubeSats at ~400 km,
# September 2014, near solar maximum. The mid-points of the published 1-sigma in-track ranges, 20 km at
# 1 day and 45 km at 2 days, solved for b and c in sqrt(b^2 dt^2 + c^2 dt^4): b = 19.1 km/day,
# c = 5.95 km/day^2. Epoch terms as the default (Flohrer 2008). Radial through the same Kepler coupling
# at n = 97.4 rad/day (15.5 rev/day): the linear term is a semi-major-axis error (2/3) b / n = 131 m
# (added in quadrature to 100 m), the quadratic one a decay-rate error c / (0.75 n) = 81 m/day. Flock-1B
# satellites steer their drag on purpose (differential-drag phasing), which inflates these errors; a
# passive 350 km CubeSat sees higher density instead. Valid for ages up to ~2 days.
LOW_LEO_SOLAR_MAX_MODEL = OrbitUncertaintyModel(
    radial_m=165.0, radial_m_per_day=81.0, along_track_m=470.0, along_track_m_per_day=19_100.0,
    along_track_m_per_day2=5_950.0, cross_track_m=130.0)


def sigma_rtn_m(model, age_days):
    """Return the 1-sigma (radial, along-track, cross-track) position error in m, shape ``(N, 3)``.

    ``sigma_i = sqrt(a_i^2 + (b_i |dt|)^2 + (c_i dt^2)^2)`` (see :class:`OrbitUncertaintyModel`)
    for ``age_days`` (scalar or ``(N,)``; prediction time minus epoch, in days, either sign).
    """
    dt = np.atleast_1d(np.asarray(age_days, dtype=float))
    if dt.ndim != 1:
        raise OrbitUncertaintyError(f"age_days: expected a scalar or a 1-D array, got shape {dt.shape}")
    if not np.all(np.isfinite(dt)):
        raise OrbitUncertaintyError("age_days: must be finite")
    a, b, c = model.coefficients()
    t = np.abs(dt)[:, None]
    return np.sqrt(a ** 2 + (b * t) ** 2 + (c * t ** 2) ** 2)


def _vectors(name, value, n=None):
    """Return ``value`` as a float ``(N, 3)`` array (a ``(3,)`` vector broadcast to ``n`` rows)."""
    array = np.asarray(value, dtype=float)
    if array.ndim == 1 and array.shape == (3,):
        array = array[None, :] if n is None else np.broadcast_to(array, (n, 3))
    if array.ndim != 2 or array.shape[1] != 3 or (n is not None and array.shape[0] != n):
        want = "(N, 3)" if n is None else f"({n}, 3)"
        raise OrbitUncertaintyError(f"{name}: expected shape {want}, got {np.shape(value)}")
    if not np.all(np.isfinite(array)):
        raise OrbitUncertaintyError(f"{name}: must be finite")
    return array


def _unit(v, name):
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(norm == 0.0):
        raise OrbitUncertaintyError(f"{name}: has a zero-length vector")
    return v / norm


def rtn_basis(position_m, velocity_m_per_s):
    """Return the rotation inertial -> RTN, ``(N, 3, 3)``, rows ``R, T, N`` (module docstring).

    ``position_m`` and ``velocity_m_per_s`` are ``(N, 3)`` in one inertial frame; the RTN
    components of an inertial vector ``x`` are ``M @ x`` and the inertial vector of RTN
    components ``y`` is ``M.T @ y``.
    """
    r = _vectors("position_m", position_m)
    v = _vectors("velocity_m_per_s", velocity_m_per_s, len(r))
    radial = _unit(r, "position_m")
    normal = _unit(np.cross(r, v), "position_m x velocity_m_per_s")
    along = np.cross(normal, radial)
    return np.stack([radial, along, normal], axis=1)


def inertial_to_rtn(vectors, position_m, velocity_m_per_s):
    """Return the (R, T, N) components ``(N, 3)`` of inertial vectors ``(N, 3)`` in the frame of ``r, v``."""
    basis = rtn_basis(position_m, velocity_m_per_s)
    x = _vectors("vectors", vectors, len(basis))
    return np.einsum("nij,nj->ni", basis, x)


def rtn_covariance_to_inertial(sigma_or_covariance_rtn, position_m, velocity_m_per_s):
    """Return the inertial position covariance ``(N, 3, 3)`` in m^2: ``M.T C_rtn M``.

    The first argument is either 1-sigma RTN errors ``(N, 3)`` or ``(3,)`` in m (a diagonal
    covariance) or full RTN covariances ``(N, 3, 3)`` in m^2.
    """
    basis = rtn_basis(position_m, velocity_m_per_s)
    n = len(basis)
    s = np.asarray(sigma_or_covariance_rtn, dtype=float)
    if s.ndim == 3:
        if s.shape != (n, 3, 3):
            raise OrbitUncertaintyError(f"covariance_rtn_m2: expected shape ({n}, 3, 3), got {s.shape}")
        cov = s
    else:
        sigma = _vectors("sigma_rtn_m", s, n)
        if np.any(sigma < 0.0):
            raise OrbitUncertaintyError("sigma_rtn_m: must be >= 0")
        cov = sigma[:, :, None] * np.eye(3)[None] * sigma[:, None, :]
    if not np.all(np.isfinite(cov)):
        raise OrbitUncertaintyError("covariance_rtn_m2: must be finite")
    return np.swapaxes(basis, 1, 2) @ cov @ basis  # M^T C M; matmul: 10x a three-operand einsum


def _line_of_sight(sat_position_m, station_position_m):
    """Return the unit vectors station -> satellite ``(N, 3)`` and the ranges ``(N,)`` in m."""
    sat = _vectors("sat_position_m", sat_position_m)
    station = _vectors("station_position_m", station_position_m, len(sat))
    los = sat - station
    rho = np.linalg.norm(los, axis=1)
    if np.any(rho == 0.0):
        raise OrbitUncertaintyError("station_position_m: coincides with the satellite (zero range)")
    return los / rho[:, None], rho


def line_of_sight_jacobian(sat_position_m, station_position_m):
    """Return ``d u / d r_sat = (I - u u^T) / rho``, ``(N, 3, 3)`` in rad/m, and ``rho`` ``(N,)`` in m.

    ``u = (r_sat - r_station) / rho`` is the unit vector from the station to the satellite and
    ``rho`` the range. A small satellite displacement ``dr`` turns the direction by ``J dr``; its
    length is the angle (rad) to first order in ``|dr| / rho``.
    """
    u, rho = _line_of_sight(sat_position_m, station_position_m)
    return (np.eye(3)[None] - u[:, :, None] * u[:, None, :]) / rho[:, None, None], rho


def perpendicular_unit_vectors(u):
    """Return ``(e1, e2)``, each ``(N, 3)``: a right-handed orthonormal pair across unit vectors ``u``.

    ``e1`` is the inertial axis least aligned with ``u``, made perpendicular to it; ``e2 = u x e1``.
    """
    helper = np.zeros_like(u)
    helper[np.arange(len(u)), np.argmin(np.abs(u), axis=1)] = 1.0
    e1 = helper - np.sum(helper * u, axis=1, keepdims=True) * u
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(u, e1)


@dataclass(frozen=True)
class LineOfSightUncertainty:
    """The 1-sigma ellipse of the station -> satellite direction, per sample (angles in rad).

    ``major_rad`` (N,) is the largest 1-sigma semi-axis of the projected ellipse: the conservative
    number to put in a pointing budget as the 1-sigma of the worst direction. ``minor_rad`` (N,)
    is the smallest. ``rss_rad = sqrt(major^2 + minor^2)`` (N,) is the RMS of the total angle
    between the true and the predicted directions (the root of the trace). ``major_axis`` (N, 3)
    is the inertial unit vector, perpendicular to the line of sight, along the major semi-axis
    (sign arbitrary). ``covariance_rad2`` (N, 3, 3) is the full direction covariance ``J C J^T``
    in the inertial frame (rank 2, nothing along the line of sight); rotate it into any
    topocentric or mount frame. ``range_m`` (N,) and ``line_of_sight`` (N, 3) (unit) are the
    nominal geometry.
    """

    major_rad: np.ndarray
    minor_rad: np.ndarray
    rss_rad: np.ndarray
    major_axis: np.ndarray
    covariance_rad2: np.ndarray
    range_m: np.ndarray
    line_of_sight: np.ndarray


def line_of_sight_uncertainty(sat_position_m, sat_velocity_m_per_s, station_position_m, sigma_rtn_m=None,
                              *, covariance_m2=None):
    """Return the :class:`LineOfSightUncertainty` (rad) of the direction to the satellite.

    Inputs, in one inertial frame: ``sat_position_m`` (N, 3), ``sat_velocity_m_per_s`` (N, 3)
    (used only to build the RTN frame; may be None with ``covariance_m2``), ``station_position_m``
    (N, 3) or (3,); and either ``sigma_rtn_m`` (N, 3) or (3,), 1-sigma RTN errors in m (e.g.
    :func:`sigma_rtn_m`), or ``covariance_m2`` (N, 3, 3), a full inertial position covariance.

    Method (first order in ``sigma / range``): the RTN covariance is rotated to the inertial frame
    (:func:`rtn_covariance_to_inertial`), then ``C_angle = J C J^T`` with ``J = (I - u u^T) / rho``
    (:func:`line_of_sight_jacobian`): the part of the position covariance across the line of sight,
    divided by the range squared. On an orthonormal pair ``e1, e2`` across ``u`` this is a 2 x 2
    matrix whose eigenvalues ``l1 >= l2`` give ``major = sqrt(l1)``, ``minor = sqrt(l2)``,
    ``rss = sqrt(l1 + l2)``. The station's own position error is not included.
    """
    if (sigma_rtn_m is None) == (covariance_m2 is None):
        raise OrbitUncertaintyError("give exactly one of sigma_rtn_m and covariance_m2")
    u, rho = _line_of_sight(sat_position_m, station_position_m)
    jac = (np.eye(3)[None] - u[:, :, None] * u[:, None, :]) / rho[:, None, None]
    n = len(rho)
    if covariance_m2 is None:
        if sat_velocity_m_per_s is None:
            raise OrbitUncertaintyError("sat_velocity_m_per_s: needed to place sigma_rtn_m in the RTN frame")
        cov = rtn_covariance_to_inertial(sigma_rtn_m, sat_position_m, sat_velocity_m_per_s)
    else:
        cov = np.asarray(covariance_m2, dtype=float)
        if cov.shape != (n, 3, 3):
            raise OrbitUncertaintyError(f"covariance_m2: expected shape ({n}, 3, 3), got {cov.shape}")
        if not np.all(np.isfinite(cov)):
            raise OrbitUncertaintyError("covariance_m2: must be finite")
    cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
    angular = jac @ cov @ np.swapaxes(jac, 1, 2)  # J C J^T
    e1, e2 = perpendicular_unit_vectors(u)
    # 2 x 2 on (e1, e2): since e_k . u = 0, e_k^T J = e_k^T / rho
    p = np.einsum("ni,nij,nj->n", e1, cov, e1) / rho ** 2
    q = np.einsum("ni,nij,nj->n", e1, cov, e2) / rho ** 2
    s = np.einsum("ni,nij,nj->n", e2, cov, e2) / rho ** 2
    half_trace, half_gap = 0.5 * (p + s), np.hypot(0.5 * (p - s), q)
    major2, minor2 = half_trace + half_gap, np.maximum(half_trace - half_gap, 0.0)
    phi = 0.5 * np.arctan2(2.0 * q, p - s)
    axis = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
    return LineOfSightUncertainty(major_rad=np.sqrt(major2), minor_rad=np.sqrt(minor2),
                                  rss_rad=np.sqrt(np.maximum(p + s, 0.0)), major_axis=axis,
                                  covariance_rad2=angular, range_m=rho, line_of_sight=u)


def line_of_sight_uncertainty_for_age(model, age_days, sat_position_m, sat_velocity_m_per_s, station_position_m):
    """Return the :class:`LineOfSightUncertainty` (rad) of a model at element-set ages ``(N,)`` in days.

    :func:`sigma_rtn_m` then :func:`line_of_sight_uncertainty`; a scalar age applies to every sample.
    """
    sat = _vectors("sat_position_m", sat_position_m)
    age = np.broadcast_to(np.asarray(age_days, dtype=float), (len(sat),))
    return line_of_sight_uncertainty(sat, sat_velocity_m_per_s, station_position_m, sigma_rtn_m(model, age))


def _rotation_levers(sat_position_m, station_position_m):
    """Return ``(N, 3)``: ``|(I - u u^T)(e_k x r_sat)| / rho`` for the three axes ``e_k`` (rad per rad)."""
    sat = _vectors("sat_position_m", sat_position_m)
    u, rho = _line_of_sight(sat, station_position_m)
    x, y, z = sat[:, 0], sat[:, 1], sat[:, 2]
    zeros = np.zeros_like(x)
    out = np.empty((len(sat), 3))
    for k, moved in enumerate((np.stack([zeros, -z, y], 1), np.stack([z, zeros, -x], 1), np.stack([-y, x, zeros], 1))):
        across = moved - np.sum(moved * u, axis=1, keepdims=True) * u  # e_k x r_sat, written out
        out[:, k] = np.linalg.norm(across, axis=1) / rho
    return out


def rotation_line_of_sight_rad(rotation_sigma_rad, sat_position_m, station_position_m):
    """Return the RMS angle ``(N,)`` (rad) by which small random rotations of the Earth turn the line of sight.

    Vectors are Earth-fixed (ITRS axes, or any axes fixed to the Earth, e.g. ENU): ``sat_position_m``
    (N, 3) geocentric, ``station_position_m`` (N, 3) or (3,). ``rotation_sigma_rad`` (N, 3) are the
    1-sigma rotations about the three axes, independent. A rotation ``phi`` of the Earth under the sky
    (an error of UT1, or of the pole) moves the satellite's Earth-fixed position by ``-phi x r_sat``
    while the station stays; the direction turns by the part of that across the line of sight over the
    range, ``|(I - u u^T)(phi x r_sat)| / rho`` (first order in ``phi``). That is ``|phi x r_station| /
    rho`` (the station carried by the rotation, seen from the inertial frame) plus the rotation of the
    direction itself, ``phi x u``, which is not small at long range (tests/test_earth.py). The RMS over
    independent axes is ``sqrt(sum_k sigma_k^2 |(I - u u^T)(e_k x r_sat)|^2) / rho``.
    """
    levers = _rotation_levers(sat_position_m, station_position_m)
    sigma = _vectors("rotation_sigma_rad", rotation_sigma_rad, len(levers))
    return np.sqrt(np.sum((sigma * levers) ** 2, axis=1))


def earth_orientation_uncertainty(ut1_sigma_s, pole_sigma_rad, sat_itrs_m, station_itrs_m):
    """Return ``(ut1_rad, pole_rad, total_rad)``, each ``(N,)``: how Earth-orientation errors turn the line of sight.

    ``ut1_sigma_s`` (N,): 1-sigma UT1 error, s; the Earth's rotation angle is then wrong by
    ``omega dUT1`` about the pole (``omega`` = 7.292115e-5 rad/s, IERS). ``pole_sigma_rad`` (N, 2):
    1-sigma of the pole coordinates ``(x_p, y_p)``, rad: rotations about the ITRS y and x axes.
    ``sat_itrs_m`` (N, 3), ``station_itrs_m`` (3,) or (N, 3): Earth-fixed positions.
    The three are independent; ``total = sqrt(ut1^2 + pole^2)`` (see :func:`rotation_line_of_sight_rad`).
    """
    from tracker.sky.orbit import EARTH_ANGULAR_VELOCITY_RAD_S

    levers = _rotation_levers(sat_itrs_m, station_itrs_m)
    n = len(levers)
    ut1 = np.broadcast_to(np.asarray(ut1_sigma_s, dtype=float), (n,))
    pole = np.broadcast_to(np.asarray(pole_sigma_rad, dtype=float), (n, 2))
    ut1_rad = EARTH_ANGULAR_VELOCITY_RAD_S * ut1 * levers[:, 2]
    pole_rad = np.hypot(pole[:, 1] * levers[:, 0], pole[:, 0] * levers[:, 1])
    return ut1_rad, pole_rad, np.hypot(ut1_rad, pole_rad)
