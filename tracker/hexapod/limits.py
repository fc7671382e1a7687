"""Limit checks on a commanded trajectory: per-sample problems are flags, not exceptions.

Per leg and sample (``(N, 6)``): stroke, speed, acceleration; the base joint's and the platform
joint's cone angle; a collision of the leg with another leg (axes closer than the leg diameter); the
leg's platform joint below the base clearance (:mod:`tracker.hexapod.joints`). The joint and
collision checks are per leg, not per pose, so that ``flags[i]`` says which legs and joints are at
fault (a collision flags both legs of the pair); the pose-level "any" is the OR over the six.
Per sample (``(N,)``): tilt beyond beta_max, a near-singular pose (Jacobian condition above the
threshold), a boresight error over the eq. (23) budget, and the boresight within the Sun-exclusion
angle (a warning: it does not make ``within_limits`` false, since it is the optics, not the hexapod,
that it endangers).

Defaults of the joint and collision limits (``[limits]``), for a hexapod of the paper's size (legs
550-1400 mm): the cone angles of the NIST/UMD workspace studies' constraint set, valued from the
joints such a hexapod would use: a single universal joint is rated to 45 deg of deflection (DIN 808,
e.g. GN 808), the base joints' default; the platform joints must follow a 40 deg tilt on top of the
legs' own inclination, which takes a wide-angle joint (a double universal joint is rated to 90 deg,
DIN 808): 60 deg by default. Legs of 80 mm diameter (the body of an electric actuator with ~850 mm
of stroke), and the platform joints at least 100 mm above the base plane (the base joints' housings).
"""

from dataclasses import dataclass
import enum
import math

import numpy as np

from tracker.constants import PAPER_BETA_MAX_RAD
from tracker.exceptions import SettingError
from tracker.hexapod.joints import JointAxis
from tracker.settings import check, setting


class Violation(enum.IntFlag):
    """What a sample violates. Leg flags and pose flags share one space so they can be OR-ed."""

    NONE = 0
    STROKE = 1
    SPEED = 2
    ACCELERATION = 4
    TILT = 8
    SINGULAR = 16
    POINTING = 32
    SUN = 64
    BASE_JOINT = 128  # per leg: the leg beyond its base joint's cone
    PLATFORM_JOINT = 256  # per leg: the leg beyond its platform joint's cone
    COLLISION = 512  # per leg: the leg within a leg diameter of another leg
    BASE_CLEARANCE = 1024  # per leg: its platform joint below the clearance above the base plane
    KINEMATICS = 2048  # per pose: no pose of the platform's assembly mode has these leg lengths (the re-check's)


JOINT_FLAGS = Violation.BASE_JOINT | Violation.PLATFORM_JOINT | Violation.COLLISION | Violation.BASE_CLEARANCE
LEG_FLAGS = Violation.STROKE | Violation.SPEED | Violation.ACCELERATION | JOINT_FLAGS
POSE_FLAGS = Violation.TILT | Violation.SINGULAR | Violation.POINTING


MM = 1e-3


@dataclass(frozen=True)
class Limits:
    """Actuator and workspace limits, SI units: the ``[limits]`` table."""

    stroke_min_m: float = setting(0.550, key="stroke_min_mm", scale=MM, low=0.0, open_low=True)
    stroke_max_m: float = setting(1.400, key="stroke_max_mm", scale=MM, low=0.0, open_low=True)
    speed_max_m_s: float = setting(0.100, key="speed_max_mm_s", scale=MM, low=0.0, open_low=True)
    acceleration_max_m_s2: float = setting(0.500, key="acceleration_max_mm_s2", scale=MM, low=0.0, open_low=True)
    beta_max_rad: float = setting(PAPER_BETA_MAX_RAD, key="beta_max_deg", scale=math.pi / 180.0, low=0.0,
                                  open_low=True, high=89.0, doc="tilt limit of the boresight from the base normal")
    condition_max: float = setting(100.0, low=1.0, open_low=True,
                                   doc="Jacobian condition number above which a pose counts as near-singular")
    base_joint_max_rad: float = setting(math.radians(45.0), key="base_joint_max_deg", scale=math.pi / 180.0,
                                        low=0.0, open_low=True, high=180.0,
                                        doc="cone limit of the base joints: leg to base_joint_axis")
    platform_joint_max_rad: float = setting(math.radians(60.0), key="platform_joint_max_deg", scale=math.pi / 180.0,
                                            low=0.0, open_low=True, high=180.0,
                                            doc="cone limit of the platform joints: leg to platform_joint_axis")
    base_joint_axis: JointAxis = setting(JointAxis.NORMAL,
                                         doc="normal: the base normal; home: each leg's direction at the home pose")
    platform_joint_axis: JointAxis = setting(JointAxis.NORMAL,
                                             doc="normal: the platform normal; home: each leg's direction at home")
    leg_diameter_m: float = setting(0.080, key="leg_diameter_mm", scale=MM, low=0.0, high=10_000.0,
                                    doc="legs collide when their axes come closer than this")
    base_clearance_m: float = setting(0.100, key="base_clearance_mm", scale=MM, low=-10_000.0, high=10_000.0,
                                      doc="platform joints at least this far above the base plane")

    def __post_init__(self):
        check(self)
        if self.stroke_max_m <= self.stroke_min_m:
            raise SettingError("stroke_max_mm", f"must be > stroke_min_mm ({self.stroke_min_m * 1e3:g}), "
                                                f"got {self.stroke_max_m * 1e3:g}")


def leg_flags(length_m, velocity_m_s, acceleration_m_s2, limits):
    """Return the per-leg flags ``(N, 6)`` (int) for lengths, velocities and accelerations ``(N, 6)``."""
    flags = np.zeros(np.shape(length_m), dtype=np.int64)
    # bits set where the masks hold (no (N, 6) int64 or abs temporaries; |x| > m is x > m or x < -m)
    _set(flags, (length_m < limits.stroke_min_m) | (length_m > limits.stroke_max_m), Violation.STROKE)
    _set(flags, _beyond(velocity_m_s, limits.speed_max_m_s), Violation.SPEED)
    _set(flags, _beyond(acceleration_m_s2, limits.acceleration_max_m_s2), Violation.ACCELERATION)
    return flags


def _set(flags, mask, bit):
    np.bitwise_or(flags, int(bit), out=flags, where=mask)


def _beyond(values, bound):
    """``|values| > bound``, without the array of ``|values|``."""
    values = np.asarray(values)
    return (values > bound) | (values < -bound)


def joint_flags(state, limits):
    """Return the per-leg joint and collision flags ``(..., 6)`` (int) of a :class:`~tracker.hexapod.joints.JointState`.

    A leg is flagged when its joint angle exceeds the cone limit (strictly: a joint exactly at its
    limit is within it), when its axis is closer than ``leg_diameter`` to another leg's, or when its
    platform joint is lower than ``base_clearance`` above the base plane.
    """
    flags = np.zeros(np.shape(state.base_angle_rad), dtype=np.int64)
    flags |= np.where(state.base_angle_rad > limits.base_joint_max_rad, int(Violation.BASE_JOINT), 0)
    flags |= np.where(state.platform_angle_rad > limits.platform_joint_max_rad, int(Violation.PLATFORM_JOINT), 0)
    flags |= np.where(state.nearest_leg_m < limits.leg_diameter_m, int(Violation.COLLISION), 0)
    flags |= np.where(state.platform_joint_height_m < limits.base_clearance_m, int(Violation.BASE_CLEARANCE), 0)
    return flags


def pose_flags(beta_rad, condition, pointing_error_rad, pointing_budget_rad, sun_separation_rad,
               sun_exclusion_rad, limits):
    """Return the per-sample flags ``(N,)`` (int): tilt, singular, pointing; Sun as a warning."""
    flags = np.zeros(np.shape(beta_rad), dtype=np.int64)
    flags |= np.where(np.abs(beta_rad) > limits.beta_max_rad, int(Violation.TILT), 0)
    flags |= np.where(~(condition <= limits.condition_max), int(Violation.SINGULAR), 0)
    flags |= np.where(~(pointing_error_rad <= pointing_budget_rad), int(Violation.POINTING), 0)
    flags |= np.where(sun_separation_rad < sun_exclusion_rad, int(Violation.SUN), 0)
    return flags


def within_limits(leg_flags_, pose_flags_):
    """Return ``(N, 6)`` bool: neither the leg nor the pose violates a limit (Sun is only a warning)."""
    pose_ok = (np.asarray(pose_flags_) & int(POSE_FLAGS)) == 0
    return ((np.asarray(leg_flags_) & int(LEG_FLAGS)) == 0) & pose_ok[..., None]


def flag_names(flags):
    """Return the names of the flags set in one integer, e.g. ``['STROKE', 'SPEED']``."""
    return [v.name for v in Violation if v is not Violation.NONE and int(flags) & int(v)]


def windows(mask):
    """Return ``(start, stop)`` index pairs of the runs of True in a boolean ``(N,)`` array."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(edges[0::2], edges[1::2]))


