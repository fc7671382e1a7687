"""The platform's build tolerances as a prior, and a calibration's posterior: ``[calibration]``.

The parameters are those of :mod:`tracker.hexapod.identification` (42 geometric, the mount's three small
rotations in the station's ENU frame, the boresight's two angles, the camera's roll). The prior is the
drawing (the configured platform) with the build tolerances as the half-widths of uniform errors, so a
prior standard deviation of ``tolerance / sqrt(3)``:

- each joint: ``joint_position_mm`` on every coordinate, Table 1's radius error (``[error_budget]``
  ``base_radius_mm`` / ``platform_radius_mm``) along the joint's radius and its angle error
  (``base_joint_angle_mrad`` / ``platform_joint_angle_mrad``, per leg) along its tangent;
- each leg offset ``leg_offset_mm``; each of the mount's rotations ``mount_deg``; each boresight angle
  ``boresight_deg``; the camera roll ``camera_roll_deg`` (about ``camera_roll_angle_deg``, the roll itself:
  0 for the drawing, the identified one in a calibrated configuration).

``tracker calibrate fit`` writes ``[calibration.posterior]``: the covariance of the identified parameters
(in the units of their names, mm and mrad) and where it came from. With it, the pointing budget's
``hexapod_geometry`` term is the k-sigma boresight error of that covariance (``budget_sigma``), not Table 1.
"""

from dataclasses import dataclass
import math

import numpy as np

from tracker.exceptions import SettingError
from tracker.hexapod.geometry import polar_joints
from tracker.hexapod.identification import BORESIGHT_SLICE, MOUNT_SLICE, PARAMETERS, ROLL_INDEX
from tracker.settings import check, setting

DEG = math.pi / 180.0
MM = 1e-3

#: the names of the parameters in a written covariance, with their units (mm, mrad)
UNIT_NAMES = tuple(f"{name}_mm" if name[0] in "bpo" and name[1].isdigit() else f"{name}_mrad" for name in PARAMETERS)
#: SI -> the units of :data:`UNIT_NAMES` (1000 for m -> mm and rad -> mrad alike)
UNIT_SCALE = 1000.0


@dataclass(frozen=True)
class Posterior:
    """What a fit identified: ``[calibration.posterior]``, written by ``tracker calibrate fit``."""

    measurements: str = setting("", doc="star sightings, satellite sightings or laser-tracker poses")
    source: str = setting("", doc="the measurements file")
    sha256: str = setting("", doc="its SHA-256")
    date_utc: str = setting("", doc="when the fit was made")
    rows: float = setting(0, kind=int, low=0, doc="measurement rows used")
    residual_rms: float = setting(0.0, low=0.0, doc="RMS of the rows' residuals after the fit, in sigma")
    residual_rms_text: str = setting("", doc="the same in physical units")
    parameters: tuple | None = setting(None, kind=str, shape=(None,), optional=True,
                                       doc="names of the covariance's rows, with their units")
    covariance: tuple | None = setting(None, shape=(None, None), optional=True,
                                       doc="posterior covariance of the parameters (units of their names, squared)")

    def __post_init__(self):
        check(self)
        object.__setattr__(self, "rows", int(self.rows))
        if (self.parameters is None) != (self.covariance is None):
            raise SettingError("covariance", "give both parameters and covariance, or neither")
        if self.parameters is None:
            return
        unknown = [p for p in self.parameters if p not in UNIT_NAMES]
        if unknown:
            raise SettingError("parameters", f"unknown parameter {unknown[0]!r} (known: b1_x_mm ... camera_roll_mrad)")
        if len(set(self.parameters)) != len(self.parameters):
            raise SettingError("parameters", "a parameter is named twice")
        c = np.array(self.covariance, dtype=float)
        k = len(self.parameters)
        if c.shape != (k, k):
            raise SettingError("covariance", f"must be {k} x {k} (one row and column per parameter), got "
                                             f"{c.shape[0]} x {c.shape[1] if c.ndim == 2 else 0}")
        if not np.allclose(c, c.T, rtol=1e-9, atol=1e-12 * max(1.0, float(np.abs(c).max()))):
            raise SettingError("covariance", "must be symmetric")
        if np.linalg.eigvalsh(c)[0] < -1e-9 * max(1e-300, float(np.abs(c).max())):
            raise SettingError("covariance", "must be positive semi-definite (a variance below zero)")

    @property
    def calibrated(self):
        return self.covariance is not None

    def covariance_si(self):
        """Return the covariance ``(48, 48)`` in SI (m, rad) in the order of :data:`PARAMETERS`; rows not written: 0."""
        out = np.zeros((len(PARAMETERS), len(PARAMETERS)))
        index = [UNIT_NAMES.index(p) for p in self.parameters]
        out[np.ix_(index, index)] = np.array(self.covariance, dtype=float) / UNIT_SCALE**2
        return out

    def describe(self):
        """One line: where the covariance came from."""
        return (f"the posterior covariance of the calibration from {self.rows} {self.measurements} in {self.source} "
                f"(sha256 {self.sha256[:12]}, {self.date_utc}, residual RMS {self.residual_rms_text}, "
                f"{self.residual_rms:.2f} sigma)")


@dataclass(frozen=True)
class CalibrationSettings:
    """The build tolerances (the prior of a fit, the spread of ``calibrate simulate``'s truths): ``[calibration]``."""

    joint_position_m: float = setting(1.0e-3, key="joint_position_mm", scale=MM, low=0.0, open_low=True, high=100.0,
                                      doc="each coordinate of every joint (Table 1's dx, dy, dz)")
    leg_offset_m: float = setting(0.5e-3, key="leg_offset_mm", scale=MM, low=0.0, open_low=True, high=100.0,
                                  doc="each leg's offset")
    mount_rad: float = setting(0.05 * DEG, key="mount_deg", scale=DEG, low=0.0, open_low=True, high=10.0,
                               doc="each of the mount's three rotations in ENU")
    boresight_rad: float = setting(0.05 * DEG, key="boresight_deg", scale=DEG, low=0.0, open_low=True, high=10.0,
                                   doc="each of the boresight's two angles in the platform frame")
    camera_roll_rad: float = setting(1.0 * DEG, key="camera_roll_deg", scale=DEG, low=0.0, open_low=True, high=180.0,
                                     doc="the star camera's roll about the boresight")
    # not a tolerance: the roll itself, the prior's centre (the camera's x axis turned from the platform's
    # about the boresight); a fit identifies it (sightings), so the calibrated configuration must carry it
    camera_roll_angle_rad: float = setting(0.0, key="camera_roll_angle_deg", scale=DEG, low=-180.0, high=180.0,
                                           doc="the star camera's roll about the boresight itself (0: the drawing; "
                                               "tracker calibrate fit writes the one it identified)")
    budget_sigma: float = setting(3.0, low=0.0, open_low=True, high=10.0,
                                  doc="k: the budget's hexapod_geometry term is the k-sigma error of the posterior")
    posterior: Posterior = setting(None, kind=Posterior, optional=True, doc="written by tracker calibrate fit")

    def __post_init__(self):
        check(self)


def prior_covariance(geometry, budget, tolerances):
    """Return the prior covariance ``(48, 48)`` (SI, the order of :data:`~tracker.hexapod.identification.PARAMETERS`).

    Block-diagonal: a ``3 x 3`` block per joint (the joint-position tolerance on each axis, plus the radius
    error along its radius and the angle error along its tangent, about the frame's z axis), then the leg
    offsets, mount, boresight and roll on the diagonal. Every tolerance is the half-width of a uniform
    error: variance ``tolerance^2 / 3``.
    """
    out = np.zeros((len(PARAMETERS), len(PARAMETERS)))
    for side, joints, radius_tol, angle_tol in ((0, geometry.base_joints_m(), budget.base_radius_m, budget.theta_rad),
                                                (1, geometry.platform_joints_m(), budget.platform_radius_m,
                                                 budget.eta_rad)):
        radius, radial, tangent = polar_joints(joints)
        for leg in range(6):
            block = (tolerances.joint_position_m**2 * np.eye(3) + radius_tol**2 * np.outer(radial[leg], radial[leg])
                     + (radius[leg] * angle_tol[leg]) ** 2 * np.outer(tangent[leg], tangent[leg]))
            k = 18 * side + 3 * leg
            out[k:k + 3, k:k + 3] = block / 3.0
    diagonal = np.zeros(len(PARAMETERS))
    diagonal[36:42] = tolerances.leg_offset_m
    diagonal[MOUNT_SLICE] = tolerances.mount_rad
    diagonal[BORESIGHT_SLICE] = tolerances.boresight_rad
    diagonal[ROLL_INDEX] = tolerances.camera_roll_rad
    out[36:, 36:] = np.diag(diagonal[36:] ** 2 / 3.0)
    return out


def draw_errors(geometry, budget, tolerances, rng, count=None):
    """Return random parameter errors ``(48,)`` or ``(count, 48)`` (SI): uniform within every tolerance of the prior.

    Each joint moves by a uniform error on each axis, another along its radius and another along its
    tangent; every other parameter by a uniform error within its tolerance. Their covariance is
    :func:`prior_covariance`.
    """
    shape = () if count is None else (count,)
    out = np.zeros(shape + (len(PARAMETERS),))
    for side, joints, radius_tol, angle_tol in ((0, geometry.base_joints_m(), budget.base_radius_m, budget.theta_rad),
                                                (1, geometry.platform_joints_m(), budget.platform_radius_m,
                                                 budget.eta_rad)):
        radius, radial, tangent = polar_joints(joints)
        move = rng.uniform(-1.0, 1.0, shape + (6, 3)) * tolerances.joint_position_m
        move = move + rng.uniform(-1.0, 1.0, shape + (6, 1)) * radius_tol * radial
        move = move + rng.uniform(-1.0, 1.0, shape + (6, 1)) * (radius * np.asarray(angle_tol))[:, None] * tangent
        out[..., 18 * side:18 * side + 18] = move.reshape(shape + (18,))
    half = np.concatenate([np.full(6, tolerances.leg_offset_m), np.full(3, tolerances.mount_rad),
                           np.full(2, tolerances.boresight_rad), [tolerances.camera_roll_rad]])
    out[..., 36:] = rng.uniform(-1.0, 1.0, shape + (12,)) * half
    return out
