"""Limit violations of a planned trajectory as stretches of samples, and the line that describes each."""

from dataclasses import dataclass
import math

import numpy as np

from tracker.hexapod.limits import Violation, windows
from tracker.timeutil import iso_ns


@dataclass(frozen=True)
class LimitViolation:
    """A stretch of consecutive samples violating one limit (one leg, or the pose)."""

    kind: str
    leg: int  # 1..6, or 0 for the pose
    start_ns: int
    end_ns: int
    samples: int
    worst: float  # the worst value in the stretch, in the unit of ``unit``
    unit: str
    worst_ns: int  # when the worst value occurs

    @property
    def where(self):
        """``"leg 3"`` or ``"pose"``."""
        return f"leg {self.leg}" if self.leg else "pose"


# kind -> (flag, checked per leg, unit of the reported worst value)
_LIMITS = {
    "STROKE": (Violation.STROKE, True, "mm"),
    "SPEED": (Violation.SPEED, True, "mm/s"),
    "ACCELERATION": (Violation.ACCELERATION, True, "mm/s^2"),
    "TILT": (Violation.TILT, False, "deg"),
    "SINGULAR": (Violation.SINGULAR, False, ""),
    "POINTING": (Violation.POINTING, False, "mrad"),
    "SUN": (Violation.SUN, False, "deg"),
    "BASE_JOINT": (Violation.BASE_JOINT, True, "deg"),
    "PLATFORM_JOINT": (Violation.PLATFORM_JOINT, True, "deg"),
    "COLLISION": (Violation.COLLISION, True, "mm"),
    "BASE_CLEARANCE": (Violation.BASE_CLEARANCE, True, "mm"),
}


def _worst(kind, trajectory, leg, part, limits):
    """Return ``(value, index)``: the worst value of a limit over ``part`` (display units) and its sample."""
    t = trajectory
    if kind == "STROKE":
        c = t.length_m[part, leg]
        i = int(np.argmin(c)) if c.min() < limits.stroke_min_m else int(np.argmax(c))
        return c[i] * 1e3, i
    if kind == "SUN":  # the smallest separation
        i = int(np.argmin(t.sun_separation_rad[part]))
        return np.degrees(t.sun_separation_rad[part][i]), i
    if kind == "COLLISION":  # the smallest gap between the leg's surface and the nearest other leg's
        gap = (t.nearest_leg_m[part, leg] - limits.leg_diameter_m) * 1e3
        i = int(np.argmin(gap))
        return gap[i], i
    if kind == "BASE_CLEARANCE":  # the lowest height of the leg's platform joint above the base plane
        height = t.platform_joint_height_m[part, leg] * 1e3
        i = int(np.argmin(height))
        return height[i], i
    values = {
        "SPEED": lambda: np.abs(t.velocity_m_s[part, leg]) * 1e3,
        "ACCELERATION": lambda: np.abs(t.acceleration_m_s2[part, leg]) * 1e3,
        "TILT": lambda: np.degrees(np.abs(t.beta_rad[part])),
        "SINGULAR": lambda: t.condition[part],
        "POINTING": lambda: t.pointing_error_rad[part] * 1e3,
        "BASE_JOINT": lambda: np.degrees(t.base_joint_angle_rad[part, leg]),
        "PLATFORM_JOINT": lambda: np.degrees(t.platform_joint_angle_rad[part, leg]),
    }[kind]()
    i = int(np.argmax(values))
    return values[i], i


def find_violations(trajectory, limits):
    """Return the :class:`LimitViolation` stretches of the trajectory, in time order."""
    out = []
    for kind, (flag, per_leg, unit) in _LIMITS.items():
        for leg in range(6) if per_leg else [None]:
            bits = trajectory.leg_flags[:, leg] if per_leg else trajectory.pose_flags
            for a, b in windows((bits & int(flag)) != 0):
                worst, at = _worst(kind, trajectory, leg, slice(a, b), limits)
                out.append(LimitViolation(kind, 0 if leg is None else leg + 1, int(trajectory.time_ns[a]),
                                          int(trajectory.time_ns[b - 1]), int(b - a), float(worst), unit,
                                          int(trajectory.time_ns[a + at])))
    out.sort(key=lambda v: (v.start_ns, v.leg, v.kind))
    return out


def describe_violation(v, hexapod, sun_exclusion_deg):
    """Return one line saying what a :class:`LimitViolation` is: where, from when to when, the worst value and when.

    >>> from tracker.hexapod.platform import Hexapod
    >>> v = LimitViolation("STROKE", 1, 0, 2_500_000_000, 126, 1547.0, "mm", 1_000_000_000)
    >>> describe_violation(v, Hexapod(), 30.0)
    'STROKE leg 1 from 00:00:00.000Z to 00:00:02.500Z (2.500 s, 126 samples): worst length 1547.00 mm at 00:00:01.000Z, outside the stroke [550, 1400] mm'
    """  # noqa: E501 (the expected output of the doctest is one line)
    lim = hexapod.limits
    what = {
        "STROKE": f"length {v.worst:.2f} mm at {_clock(v.worst_ns)}, outside the stroke [{lim.stroke_min_m * 1e3:g}, "
                  f"{lim.stroke_max_m * 1e3:g}] mm",
        "SPEED": f"speed {v.worst:.2f} mm/s at {_clock(v.worst_ns)}, above {lim.speed_max_m_s * 1e3:g} mm/s",
        "ACCELERATION": f"acceleration {v.worst:.1f} mm/s^2 at {_clock(v.worst_ns)}, above "
                        f"{lim.acceleration_max_m_s2 * 1e3:g} mm/s^2",
        "TILT": f"tilt {v.worst:.3f} deg at {_clock(v.worst_ns)}, above beta_max "
                f"{math.degrees(lim.beta_max_rad):g} deg",
        "SINGULAR": f"Jacobian condition {v.worst:.4g} at {_clock(v.worst_ns)}, above {lim.condition_max:g} "
                    "(near-singular pose)",
        "POINTING": f"boresight error {v.worst:.3f} mrad at {_clock(v.worst_ns)}, over the eq. (23) budget "
                    f"{hexapod.budget.orientation_rad * 1e3:.4f} mrad "
                    f"(actuators +-{hexapod.actuator_tolerance_m * 1e3:g} mm)",
        "SUN": f"boresight {v.worst:.1f} deg from the Sun at {_clock(v.worst_ns)}, inside the "
               f"{sun_exclusion_deg:g} deg exclusion",
        "BASE_JOINT": f"base joint angle {v.worst:.2f} deg at {_clock(v.worst_ns)}, beyond its "
                      f"{math.degrees(lim.base_joint_max_rad):g} deg cone (from the {lim.base_joint_axis.value} axis)",
        "PLATFORM_JOINT": f"platform joint angle {v.worst:.2f} deg at {_clock(v.worst_ns)}, beyond its "
                          f"{math.degrees(lim.platform_joint_max_rad):g} deg cone (from the "
                          f"{lim.platform_joint_axis.value} axis)",
        "COLLISION": f"gap {v.worst:.1f} mm to the nearest leg at {_clock(v.worst_ns)}: legs of "
                     f"{lim.leg_diameter_m * 1e3:g} mm collide (negative: they overlap)",
        "BASE_CLEARANCE": f"platform joint {v.worst:.1f} mm above the base plane at {_clock(v.worst_ns)}, below the "
                          f"{lim.base_clearance_m * 1e3:g} mm clearance",
    }[v.kind]
    seconds = (v.end_ns - v.start_ns) / 1e9
    return (f"{v.kind} {v.where} from {_clock(v.start_ns)} to {_clock(v.end_ns)} "
            f"({seconds:.3f} s, {v.samples} samples): worst {what}")


def _clock(ns):
    """``HH:MM:SS.mmmZ`` of UTC nanoseconds (the date is in the summary's pass times)."""
    return iso_ns(ns, digits=3)[11:]
