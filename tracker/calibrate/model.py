"""The model a calibration identifies: the platform's 48 parameters, their prior and their scaling.

Parameters (SI), in the order of :data:`~tracker.hexapod.identification.PARAMETERS`: the 42 geometric ones
(base joints, platform joints, leg offsets), the mount's rotation vector ``w`` in the station's ENU frame
(the true base axes are ``exp([w]x)`` turned from the configured ones: ``enu_from_base = exp([w]x)
enu_from_base_nominal``), the boresight's angles ``(b_x, b_y)`` in the platform frame, the camera's roll.

The fit works in scaled parameters ``x``: ``theta = theta_0 + L x`` with ``theta_0`` the drawing and
``L L^T`` the prior covariance (:func:`~tracker.hexapod.calibration.prior_covariance`), so the prior is
``x ~ N(0, I)`` and every column of a scaled Jacobian is in the units of its prior's spread.
"""

from dataclasses import dataclass
import math

import numpy as np

from tracker.hexapod.calibration import prior_covariance
from tracker.hexapod.identification import (
    BORESIGHT_SLICE,
    MOUNT_SLICE,
    N_GEOMETRIC,
    PARAMETERS,
    ROLL_INDEX,
    geometry_from_vector,
    geometry_vector,
)
from tracker.linalg import mount_rotation, rotation_from_vector


@dataclass(frozen=True)
class State:
    """One value of the 48 parameters, unpacked: what a platform with these parameters is."""

    geometry: object  # tracker.hexapod.geometry.PlatformGeometry, explicit, with the boresight
    enu_from_base: np.ndarray  # (3, 3): the base axes (columns) in ENU
    boresight_rad: tuple  # (b_x, b_y)
    roll_rad: float


@dataclass(frozen=True)
class PlatformModel:
    """The nominal platform (the drawing), its prior, and the map between scaled and physical parameters."""

    nominal_vector: np.ndarray  # (48,) SI
    prior: np.ndarray  # (48, 48) SI covariance
    scale: np.ndarray  # (48, 48) L, lower triangular: prior = L L^T
    like: object  # the configured PlatformGeometry (home position)
    enu_from_base_nominal: np.ndarray  # (3, 3)

    @classmethod
    def of(cls, hexapod, station):
        """The model of a configured :class:`~tracker.hexapod.platform.Hexapod` at a station (its mount): the
        drawing is its geometry, boresight, mount and ``[calibration]`` ``camera_roll_angle_deg``."""
        g = hexapod.geometry
        vector = np.zeros(len(PARAMETERS))
        vector[:N_GEOMETRIC] = geometry_vector(g)
        vector[BORESIGHT_SLICE] = g.boresight_rad or (0.0, 0.0)
        vector[ROLL_INDEX] = hexapod.calibration.camera_roll_angle_rad  # a calibrated configuration's roll
        prior = prior_covariance(g, hexapod.budget, hexapod.calibration)
        return cls(nominal_vector=vector, prior=prior, scale=np.linalg.cholesky(prior), like=g,
                   enu_from_base_nominal=station.base_from_enu().T)

    def physical(self, x):
        """Return ``theta = theta_0 + L x`` ``(..., 48)`` of scaled parameters ``x`` ``(..., 48)``."""
        return self.nominal_vector + np.asarray(x, dtype=float) @ self.scale.T

    def scaled(self, theta):
        """Return ``x = L^-1 (theta - theta_0)`` of physical parameters ``(..., 48)``."""
        from scipy.linalg import solve_triangular

        d = np.asarray(theta, dtype=float) - self.nominal_vector
        return solve_triangular(self.scale, d.T, lower=True).T

    def state(self, theta):
        """Return the :class:`State` of physical parameters ``theta`` ``(48,)``."""
        t = np.asarray(theta, dtype=float)
        boresight = tuple(float(v) for v in t[BORESIGHT_SLICE])
        geometry = geometry_from_vector(t[:N_GEOMETRIC], self.like, boresight)
        return State(geometry=geometry, enu_from_base=rotation_from_vector(t[MOUNT_SLICE]) @ self.enu_from_base_nominal,
                     boresight_rad=boresight, roll_rad=float(t[ROLL_INDEX]))


def mount_angles_deg(enu_from_base):
    """Return ``(mount_yaw_deg, mount_tilt_deg, mount_tilt_azimuth_deg)`` of a base orientation ``(3, 3)``.

    The inverse of :func:`~tracker.linalg.mount_rotation` (``base_from_enu``): the tilt and its azimuth from
    the base normal in ENU, then the yaw from the x axis turned back upright. The tilt is in ``[0, 180)``;
    an upright mount (tilt 0) has azimuth 0.
    """
    base_from_enu = np.asarray(enu_from_base, dtype=float).T
    normal = base_from_enu[2]
    tilt = math.atan2(math.hypot(normal[0], normal[1]), normal[2])
    azimuth = math.atan2(normal[0], normal[1]) if tilt > 0.0 else 0.0
    turn = mount_rotation(0.0, tilt, azimuth)  # = upright(0) @ turn^T, upright(0) = [[0,1,0],[-1,0,0],[0,0,1]]
    upright_zero = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    turn_t = upright_zero.T @ turn
    upright = base_from_enu @ turn_t.T
    yaw = math.atan2(upright[0, 0], upright[0, 1])
    return math.degrees(yaw), math.degrees(tilt), math.degrees(azimuth) % 360.0
