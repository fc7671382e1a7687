"""The passive joints and the legs as bodies: joint angles, leg-leg clearance, the platform joints' height.

The limits a real hexapod has beside stroke (the constraint set of the NIST/UMD hexapod workspace
studies: strut lengths, base and platform joint angles, strut-strut collisions):

- **joint angles**: the angle between each leg and the axis of its base joint, and of its platform
  joint. A universal or ball joint bends within a cone about its axis. The axes are configurable
  (:class:`JointAxis`): the base normal and the platform normal (``normal``), or each joint's leg
  direction at the home pose (``home``: joints mounted inclined, so the cone is centred on the
  leg's neutral direction, as vendors mount them).
- **leg-leg clearance**: each leg is a cylinder of diameter ``d`` about the segment from its base
  joint to its platform joint; two legs collide when their axes come closer than ``d``. The distance
  between two segments is exact and closed-form (:func:`segment_distance_m`); the fifteen pairs are
  evaluated at once.
- **platform joints above the base plane**: a platform joint below the base (z = 0 of the base frame)
  or within a clearance above it is a collision with the base structure.

Pure numpy over stacks of poses: leg vectors and joint positions are ``(N, 6, 3)`` (any leading
axes), nothing loops over samples. Angles in radians, lengths in metres.
"""

from dataclasses import dataclass
import enum
import itertools

import numpy as np

from tracker.linalg import norm

#: The fifteen leg pairs ``(i, j)``, ``i < j``, legs 0..5, in the order of the pair axis of :func:`leg_distances_m`.
PAIRS = tuple(itertools.combinations(range(6), 2))
_FIRST = np.array([i for i, _ in PAIRS])
_SECOND = np.array([j for _, j in PAIRS])


class JointAxis(enum.Enum):
    """The axis a joint's cone limit is measured from."""

    NORMAL = "normal"  # the base normal (base joints) or the platform normal (platform joints)
    HOME = "home"  # the joint's leg direction at the home pose


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def _closest_parameters(a, b, c, e, f):
    """The parameters ``(s, t)`` in [0, 1] of the closest points of segments ``p0 + s d1``, ``q0 + t d2``.

    From the products ``a = d1.d1, b = d1.d2, c = d1.r, e = d2.d2, f = d2.r``, ``r = p0 - q0`` (Ericson,
    *Real-Time Collision Detection*, 5.1.9): the unconstrained closest parameters on the two lines,
    clamped to ``[0, 1]``, then each re-solved against the other's clamp. Parallel segments
    (``a e - b^2`` zero to rounding) take ``s = 0`` first, which the clamping turns into the exact
    distance. Zero-length segments are points.
    """
    tiny = 1e-300
    denominator = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.divide(b * f - c * e, denominator, out=np.zeros_like(denominator),
                      where=denominator > 1e-12 * a * e)
        np.clip(s, 0.0, 1.0, out=s)
        t = np.divide(b * s + f, e, out=np.zeros_like(denominator), where=e > tiny)
        below, above = t < 0.0, t > 1.0
        np.clip(t, 0.0, 1.0, out=t)
        positive = a > tiny
        for mask in (below, above):
            if mask.any():
                where = mask & positive
                value = -c[where] if mask is below else b[where] - c[where]
                s[where] = np.clip(value / a[where], 0.0, 1.0)
        s[~positive] = 0.0
    return s, t


def segment_distance_m(p0, p1, q0, q1):
    """Return the smallest distance between segments ``[p0, p1]`` and ``[q0, q1]``, each ``(..., 3)`` -> ``(...)``.

    Closed form (:func:`_closest_parameters`), the gap taken from the closest points themselves (not from
    the products), so that crossing segments give 0 to rounding.

    >>> float(segment_distance_m(np.array([0., 0, 0]), np.array([1., 0, 0]),
    ...                          np.array([0.5, -1, 1]), np.array([0.5, 1, 1])))
    1.0
    """
    p0, p1, q0, q1 = (np.asarray(v, dtype=float) for v in (p0, p1, q0, q1))
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    s, t = _closest_parameters(_dot(d1, d1), _dot(d1, d2), _dot(d1, r), _dot(d2, d2), _dot(d2, r))
    gap = (p0 + s[..., None] * d1) - (q0 + t[..., None] * d2)
    return norm(gap)


def leg_distances_m(base_joints_m, platform_joints_m):
    """Return the distance between the axes of every pair of legs, ``(..., 15)`` in the order of :data:`PAIRS`.

    ``base_joints_m`` ``b_i`` and ``platform_joints_m`` ``r + Q p'_i``, both in the base frame, broadcast
    against each other: ``(6, 3)`` or ``(..., 6, 3)``. Leg i is the segment ``[b_i, r + Q p'_i]``. The
    same closed form as :func:`segment_distance_m`, on component arrays ``(..., 15)`` and with each leg's
    products computed once (the plan evaluates it at every sample: benchmarks/bench_plan.py).
    """
    b = np.asarray(base_joints_m, dtype=float)
    p = np.asarray(platform_joints_m, dtype=float)
    b, p = np.broadcast_arrays(b, p)
    d = p - b
    dx, dy, dz = d[..., 0], d[..., 1], d[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    length2 = dx * dx + dy * dy + dz * dz
    i, j = _FIRST, _SECOND
    d1 = (dx[..., i], dy[..., i], dz[..., i])
    d2 = (dx[..., j], dy[..., j], dz[..., j])
    r = (bx[..., i] - bx[..., j], by[..., i] - by[..., j], bz[..., i] - bz[..., j])
    products = [sum(u * v for u, v in zip(x, y)) for x, y in ((d1, d2), (d1, r), (d2, r))]
    s, t = _closest_parameters(length2[..., i], products[0], products[1], length2[..., j], products[2])
    gap = [rk + s * ak - t * bk for rk, ak, bk in zip(r, d1, d2)]
    return np.sqrt(gap[0] * gap[0] + gap[1] * gap[1] + gap[2] * gap[2])


def nearest_leg_distance_m(pair_distances_m):
    """Return, per leg, the distance to its nearest other leg, ``(..., 6)`` from the pair distances ``(..., 15)``."""
    d = np.asarray(pair_distances_m, dtype=float)
    out = np.full(d.shape[:-1] + (6,), np.inf)
    for k, (i, j) in enumerate(PAIRS):
        out[..., i] = np.minimum(out[..., i], d[..., k])
        out[..., j] = np.minimum(out[..., j], d[..., k])
    return out


def cone_angles_rad(legs_m, axes):
    """Return the angle between each leg and its joint's axis, ``(..., 6)``, radians in ``[0, pi]``.

    ``legs_m`` ``(..., 6, 3)`` point from the base joint to the platform joint; ``axes`` (unit or not,
    broadcasting: ``(3,)``, ``(6, 3)`` or ``(..., 6, 3)``) point away from the base into the
    workspace, so a leg along its axis has angle 0. ``atan2(|l x a|, l . a)``: exact at small angles.
    """
    legs = np.asarray(legs_m, dtype=float)
    axes = np.broadcast_to(np.asarray(axes, dtype=float), legs.shape)
    return np.arctan2(norm(np.cross(legs, axes)), _dot(legs, axes))


def joint_axes(base_joints_m, platform_joints_m, home_position_m, base_axis, platform_axis):
    """Return the joint axes ``(base (…, 6, 3) in the base frame, platform (…, 6, 3) in the platform frame)``.

    ``normal``: ``z`` of the base frame and of the platform frame. ``home``: the unit leg at the home
    pose (``r_home + p'_i - b_i``, the platform level at home), the same vector in both frames since Q is
    the identity there. Joints and ``home_position_m`` may carry leading batch axes (one per design).
    """
    b = np.asarray(base_joints_m, dtype=float)
    p = np.asarray(platform_joints_m, dtype=float)
    b, p = np.broadcast_arrays(b, p)
    z = np.broadcast_to(np.array([0.0, 0.0, 1.0]), b.shape)
    home = None
    if JointAxis(base_axis) is JointAxis.HOME or JointAxis(platform_axis) is JointAxis.HOME:
        legs = np.asarray(home_position_m, dtype=float)[..., None, :] + p - b
        home = legs / norm(legs)[..., None]
    base = home if JointAxis(base_axis) is JointAxis.HOME else z
    platform = home if JointAxis(platform_axis) is JointAxis.HOME else z
    return base, platform


@dataclass(frozen=True)
class JointState:
    """The joints and legs of stacks of poses (leading axes ``...``, e.g. ``(N,)``), SI units."""

    base_angle_rad: np.ndarray  # (..., 6) leg to base-joint axis
    platform_angle_rad: np.ndarray  # (..., 6) leg to platform-joint axis
    pair_distance_m: np.ndarray  # (..., 15) between leg axes, pairs in the order of PAIRS
    nearest_leg_m: np.ndarray  # (..., 6) distance from each leg's axis to the nearest other leg's
    platform_joint_height_m: np.ndarray  # (..., 6) z of r + Q p'_i in the base frame

    def leg_clearance_m(self, leg_diameter_m):
        """Return each leg's gap to its nearest neighbour, surface to surface, ``(..., 6)`` (negative: they overlap)."""
        return self.nearest_leg_m - leg_diameter_m


def joint_state(position_m, rotation, base_joints_m, platform_joints_m, home_position_m, base_axis=JointAxis.NORMAL,
                platform_axis=JointAxis.NORMAL):
    """Return the :class:`JointState` of poses ``r`` ``(..., 3)``, ``Q`` ``(..., 3, 3)``.

    ``base_joints_m`` ``b_i`` ``(6, 3)`` and ``platform_joints_m`` ``p'_i`` ``(6, 3)`` (platform frame), or
    with batch axes that broadcast against the poses'. The platform joint's axis turns with the platform:
    ``Q a'_i``.
    """
    r = np.asarray(position_m, dtype=float)
    q = np.asarray(rotation, dtype=float)
    b = np.asarray(base_joints_m, dtype=float)
    p_local = np.asarray(platform_joints_m, dtype=float)
    p = r[..., None, :] + np.swapaxes(q @ np.swapaxes(p_local, -1, -2), -1, -2)  # r + Q p'_i
    legs = p - b
    base_axes, platform_axes = joint_axes(b, p_local, home_position_m, base_axis, platform_axis)
    platform_axes = np.swapaxes(q @ np.swapaxes(platform_axes, -1, -2), -1, -2)
    pairs = leg_distances_m(b, p)
    return JointState(
        base_angle_rad=cone_angles_rad(legs, base_axes),
        platform_angle_rad=cone_angles_rad(legs, platform_axes),
        pair_distance_m=pairs,
        nearest_leg_m=nearest_leg_distance_m(pairs),
        platform_joint_height_m=p[..., 2],
    )


def joint_spacing_m(radius_m, offset_rad):
    """Return the smallest distance between two joints on a circle of the paper's layout, ``(...)``.

    Joints at ``+-phi`` about three axes 120 deg apart: neighbours are ``2 phi`` apart within a pair and
    ``2 pi/3 - 2 phi`` apart across pairs, so the chord is ``2 R sin(min(phi, pi/3 - phi))``.

    >>> round(float(joint_spacing_m(1.0, np.pi / 12)), 12)  # the paper's platform: 2 sin 15 deg
    0.517638090205
    """
    phi = np.asarray(offset_rad, dtype=float)
    return 2.0 * np.asarray(radius_m, dtype=float) * np.sin(np.minimum(phi, np.pi / 3.0 - phi))
