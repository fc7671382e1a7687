"""The pose work of many poses at once: leg lengths, envelopes, conditioning, boresight errors and joints.

What a plan, a validation and a design need at every pose, in one pass over the poses and with no Python
per pose: the legs once (:func:`legs_of`), then every quantity from their components, each an array over
the poses (``(6 legs, n)``: the kernels of :mod:`tracker.hexapod.batched`), turned back to ``(n, 6)`` at
the end. The numbers are those of the per-function routes (:func:`~tracker.hexapod.envelopes.sensitivities`,
:func:`~tracker.hexapod.kinematics.condition_number`, :func:`~tracker.hexapod.boresight.boresight_rows`,
:func:`~tracker.hexapod.boresight.max_norm_over_box`, :func:`~tracker.hexapod.joints.joint_state`), to
rounding; the leg lengths are theirs bit for bit (the same operations: the plan's velocities and
accelerations are differences of them). Two shortcuts, both exact:

- parallel generators of a zonotope add into one: the boresight's turn per leg-length error ``a_i`` (row i
  of :func:`~tracker.hexapod.boresight.boresight_rows`) carries the actuator's error and the joint angles
  theta_i, eta_i of leg i alike (they move leg i only), so the 6 + 14 generators of the budget are 8:
  ``a_i (tol + |dc_i/dtheta_i| dtheta_i + |dc_i/deta_i| deta_i)``, and R_B's and R_p's;
- the leg-leg distances keep, per leg, the smallest squared distance of its five pairs, and take one root.

``benchmarks/bench_pose.py`` measures this against the per-function route.
"""

from dataclasses import dataclass

import numpy as np

from tracker.hexapod.batched import omega_rows, symmetric_extremes, zonotope_max_norm_soa
from tracker.hexapod.geometry import polar_joints
from tracker.hexapod.joints import PAIRS, JointAxis, JointState

_FIRST = np.array([i for i, _ in PAIRS])
_SECOND = np.array([j for _, j in PAIRS])
#: the pairs of each leg (five of the fifteen), for its nearest neighbour
_LEG_PAIRS = tuple(tuple(k for k, pair in enumerate(PAIRS) if leg in pair) for leg in range(6))


def legs_of(position_m, rotation, base_joints_m, platform_joints_m):
    """Return ``(qp, legs, distance)``: ``Q p'_i`` and ``r + Q p'_i - b_i`` ``(n, 6, 3)``, ``|legs|`` ``(n, 6)``.

    The expressions of :func:`~tracker.hexapod.envelopes.sensitivities`, operation for operation, so that
    the lengths are the same doubles. Joints ``(6, 3)``; ``position_m`` ``(n, 3)``.
    """
    q = np.asarray(rotation, dtype=float)
    qp = np.swapaxes(q @ np.asarray(platform_joints_m, dtype=float).T, 1, 2)
    legs = np.asarray(position_m, dtype=float)[:, None, :] + qp - base_joints_m
    return qp, legs, np.sqrt(np.einsum("nij,nij->ni", legs, legs))


def _t(values):
    """``(n, 6)`` -> ``(6, n)``, contiguous."""
    return np.ascontiguousarray(values.T)


def _turned(q, vectors):
    """``Q v_i`` for per-leg vectors ``v`` ``(6, 3)`` and rotations ``q`` ``(n, 3, 3)``: three ``(6, n)``."""
    v = np.asarray(vectors, dtype=float)
    return tuple(q[:, k, 0] * v[:, 0, None] + q[:, k, 1] * v[:, 1, None] + q[:, k, 2] * v[:, 2, None]
                 for k in range(3))


def _dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross3(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@dataclass
class Legs:
    """The legs of ``n`` poses as components over the poses: each a ``(6, n)`` array (leg on axis 0)."""

    q: np.ndarray  # (n, 3, 3)
    qp: tuple  # Q p'_i
    leg: tuple  # r + Q p'_i - b_i
    distance: np.ndarray  # |leg|
    unit: tuple  # leg / |leg|
    moment: tuple  # Q p'_i x unit: the Jacobian's rotational columns

    @classmethod
    def of(cls, q, qp, legs, distance):
        """From the arrays of :func:`legs_of`."""
        leg = tuple(_t(legs[..., k]) for k in range(3))
        d = _t(distance)
        unit = tuple(c / d for c in leg)
        qp_c = tuple(_t(qp[..., k]) for k in range(3))
        return cls(q, qp_c, leg, d, unit, _cross3(qp_c, unit))

    def rows(self):
        """``(B, gram)`` of :func:`~tracker.hexapod.batched.omega_rows`: ``omega = B c``; the upper ``J^T J``."""
        return omega_rows(self.unit + self.moment)


def condition_of(gram):
    """Return the 2-norm condition number ``(n,)`` of Jacobians from the upper triangle of ``J^T J``.

    ``sqrt(lambda_max / lambda_min)`` (:func:`~tracker.hexapod.batched.symmetric_extremes`); infinite (not NaN)
    where ``lambda_min <= 0``, as :func:`~tracker.hexapod.kinematics.condition_number`.
    """
    low, high = symmetric_extremes(gram)
    with np.errstate(divide="ignore", invalid="ignore"):
        condition = np.sqrt(high / low)
    return np.where((low > 0) & np.isfinite(condition), condition, np.inf)


def across_boresight(rows, boresight):
    """Return ``(x, y)`` ``(6, n)``: how each leg's length error turns the boresight ``(n, 3)`` (base frame),
    in the plane across it: :func:`~tracker.hexapod.boresight.boresight_rows` by its columns, the plane's
    axes those of :func:`~tracker.linalg.perpendicular_basis` (``n x x_hat`` normalised, ``n x e1``)."""
    n = boresight / np.sqrt(np.einsum("ni,ni->n", boresight, boresight))[:, None]
    nx, ny, nz = n[:, 0], n[:, 1], n[:, 2]
    scale = 1.0 / np.sqrt(nz * nz + ny * ny)
    e1 = (np.zeros_like(nx), nz * scale, -ny * scale)  # n x (1, 0, 0)
    e2 = (ny * e1[2] - nz * e1[1], nz * e1[0] - nx * e1[2], nx * e1[1] - ny * e1[0])
    return tuple(e[0] * rows[0] + e[1] * rows[1] + e[2] * rows[2] for e in (e1, e2))


def finite_or_inf(values):
    """``values`` with every non-finite entry (a singular pose's NaN or inf) infinite."""
    return np.where(np.isfinite(values), values, np.inf)


def actuator_error_rad(across, tolerance_m):
    """The worst boresight error ``(n,)`` with each leg anywhere within +-``tolerance_m`` (infinite if singular)."""
    with np.errstate(invalid="ignore", over="ignore"):
        return finite_or_inf(zonotope_max_norm_soa(across[0] * tolerance_m, across[1] * tolerance_m))


def joint_sensitivities(legs, base_joints_m, platform_joints_m):
    """Return ``(radial_b, radial_p, tangent_b, tangent_p)`` ``(6, n)`` each: ``u_i . e_B``, ``u_i . Q e_p``,
    ``R_B u_i . t_B``, ``R_p u_i . Q t_p`` (the radial and tangential unit vectors of each joint): columns 3..6 of
    :func:`~tracker.hexapod.envelopes.sensitivities` up to sign, shared by :func:`envelopes` and
    :func:`geometry_parts` (each ``(6, n)`` product once, not twice)."""
    u, q = legs.unit, legs.q
    r_b, radial_b, tangent_b = polar_joints(base_joints_m)
    r_p, radial_p, tangent_p = polar_joints(platform_joints_m)
    return (_dot3(u, tuple(radial_b[:, k, None] for k in range(3))), _dot3(u, _turned(q, radial_p)),
            r_b[:, None] * _dot3(u, tuple(tangent_b[:, k, None] for k in range(3))),
            r_p[:, None] * _dot3(u, _turned(q, tangent_p)))


def geometry_parts(legs, base_joints_m, platform_joints_m, tolerances, sensitivities=None):
    """Return ``(radius, joint)``: the leg-length errors of the geometric tolerances, ``(6, n)`` each.

    ``radius`` ``(2, 6, n)``: dc_i/dR_B dR_B and dc_i/dR_p dR_p (signed: R_B and R_p move all six legs
    together); ``joint`` ``(6, n)``: ``|dc_i/dtheta_i| dtheta_i + |dc_i/deta_i| deta_i`` (each moves leg i only).
    Columns 3..6 of :func:`~tracker.hexapod.envelopes.sensitivities`; ``tolerances`` its ``(6, 9)``;
    ``sensitivities``: :func:`joint_sensitivities` of these legs, if already computed.
    """
    if sensitivities is None:
        sensitivities = joint_sensitivities(legs, base_joints_m, platform_joints_m)
    e3, e4, e5, e6 = sensitivities
    t = np.asarray(tolerances, dtype=float)[:, :, None]
    # dc/dR_B = -u . e_B and dc/dtheta = -R_B u . t_B: negation is exact, so these are the doubles of the
    # sensitivities' own expressions
    return np.stack([-e3 * t[:, 3], e4 * t[:, 4]]), np.abs(e5) * t[:, 5] + np.abs(e6) * t[:, 6]


def geometry_error_rad(across, radius, joint, tolerance_m=0.0):
    """The worst boresight error ``(n,)`` of the geometric errors of :func:`geometry_parts` (and, with
    ``tolerance_m``, the actuators' too): the zonotope of R_B's and R_p's generators ``-across @ radius``
    and the six merged ``across_i (tolerance + joint_i)``. Infinite where the pose is singular."""
    with np.errstate(invalid="ignore", over="ignore"):
        dense_x = -np.einsum("kin,in->kn", radius, across[0])
        dense_y = -np.einsum("kin,in->kn", radius, across[1])
        weight = joint + tolerance_m
        gx = np.concatenate([dense_x, across[0] * weight])
        gy = np.concatenate([dense_y, across[1] * weight])
        return finite_or_inf(zonotope_max_norm_soa(gx, gy))


def envelopes(legs, base_joints_m, platform_joints_m, dq_alpha, dq_beta, tolerances, sensitivities=None):
    """Return ``(worst, rss)`` ``(6, n)``, metres: :func:`~tracker.hexapod.envelopes.envelope_worst_m` and
    :func:`~tracker.hexapod.envelopes.envelope_rss_m` of the nine sensitivities, from the legs' components
    (``sensitivities``: :func:`joint_sensitivities` of these legs, if already computed)."""
    u = legs.unit
    if sensitivities is None:
        sensitivities = joint_sensitivities(legs, base_joints_m, platform_joints_m)
    e3, e4, e5, e6 = sensitivities
    t = np.asarray(tolerances, dtype=float)[:, :, None]
    terms = [u[0] * t[:, 0], u[1] * t[:, 1], u[2] * t[:, 2], e3 * t[:, 3], e4 * t[:, 4], e5 * t[:, 5], e6 * t[:, 6],
             _dot3(u, _turned(dq_alpha, platform_joints_m)) * t[:, 7],
             _dot3(u, _turned(dq_beta, platform_joints_m)) * t[:, 8]]
    worst = np.abs(terms[0])
    square = terms[0] * terms[0]
    for term in terms[1:]:
        worst += np.abs(term)
        square += term * term
    return worst, np.sqrt(square)


def cone_angle(leg, axis):
    """The angle ``(6, n)`` between each leg and its axis (components broadcasting against the leg's)."""
    cross = _cross3(leg, axis)
    return np.arctan2(np.sqrt(_dot3(cross, cross)), _dot3(leg, axis))


def joints(legs, position_m, base_joints_m, platform_joints_m, home_position_m, base_axis=JointAxis.NORMAL,
           platform_axis=JointAxis.NORMAL):
    """Return the :class:`~tracker.hexapod.joints.JointState` of the poses, arrays ``(n, 6)`` and ``(n, 15)``.

    The quantities of :func:`~tracker.hexapod.joints.joint_state` from the legs' components: the cone angles
    ``atan2(|l x a|, l . a)``, the fifteen segment distances of Ericson's closed form (with
    :func:`~tracker.hexapod.joints.segment_distance_m`'s clamping, as array selections), the platform
    joints' height ``r_z + (Q p'_i)_z``.
    """
    leg, q = legs.leg, legs.q
    b = np.asarray(base_joints_m, dtype=float)
    p_local = np.asarray(platform_joints_m, dtype=float)
    home = None
    if JointAxis(base_axis) is JointAxis.HOME or JointAxis(platform_axis) is JointAxis.HOME:
        h = np.asarray(home_position_m, dtype=float) + p_local - b
        home = h / np.sqrt((h * h).sum(axis=1))[:, None]
    if JointAxis(base_axis) is JointAxis.HOME:
        base_angle = cone_angle(leg, tuple(home[:, k, None] for k in range(3)))
    else:  # the base normal: |l x z| = |(l_x, l_y)|
        base_angle = np.arctan2(np.sqrt(leg[0] * leg[0] + leg[1] * leg[1]), leg[2])
    if JointAxis(platform_axis) is JointAxis.HOME:
        platform_angle = cone_angle(leg, _turned(q, home))
    else:  # Q z
        platform_angle = cone_angle(leg, (q[:, 0, 2], q[:, 1, 2], q[:, 2, 2]))
    n = leg[0].shape[1]
    pairs = np.empty((len(PAIRS), n))
    for start in range(0, n, PAIR_POSES):  # its (15, n) temporaries are 2.5x the others': a smaller block
        part = slice(start, start + PAIR_POSES)
        pairs[:, part] = pair_distances(tuple(c[:, part] for c in leg), b[:, :, None])
    nearest = np.stack([np.min(pairs[list(ks)], axis=0) for ks in _LEG_PAIRS])
    height = np.asarray(position_m, dtype=float)[:, 2] + legs.qp[2]
    return JointState(base_angle_rad=base_angle.T, platform_angle_rad=platform_angle.T,
                      pair_distance_m=np.sqrt(pairs).T, nearest_leg_m=np.sqrt(nearest).T,
                      platform_joint_height_m=height.T)


def pair_distances(leg, base):
    """Squared distances ``(15, n)`` between the legs' segments ``[b_i, b_i + l_i]``, pairs in :data:`PAIRS`
    order: :func:`~tracker.hexapod.joints._closest_parameters` as array selections. ``base`` ``(6, 3, 1)``
    (one platform) or ``(6, 3, n)`` (a design a pose)."""
    d1 = tuple(c[_FIRST] for c in leg)
    d2 = tuple(c[_SECOND] for c in leg)
    r = tuple(base[_FIRST, k] - base[_SECOND, k] for k in range(3))
    length2 = _dot3(leg, leg)
    a, e = length2[_FIRST], length2[_SECOND]
    b_, c, f = _dot3(d1, d2), _dot3(d1, r), _dot3(d2, r)
    tiny = 1e-300
    with np.errstate(divide="ignore", invalid="ignore"):
        denominator = a * e - b_ * b_
        s = np.where(denominator > 1e-12 * a * e, (b_ * f - c * e) / denominator, 0.0)
        np.clip(s, 0.0, 1.0, out=s)
        t = np.where(e > tiny, (b_ * s + f) / e, 0.0)
        positive = a > tiny
        s = np.where(t < 0.0, np.clip(-c / a, 0.0, 1.0), np.where(t > 1.0, np.clip((b_ - c) / a, 0.0, 1.0), s))
        s = np.where(positive, s, 0.0)
        np.clip(t, 0.0, 1.0, out=t)
    gap = tuple(rk + s * ak - t * bk for rk, ak, bk in zip(r, d1, d2))
    return _dot3(gap, gap)


BLOCK_POSES = 4096  # poses per pass of the kernels: their (6, n) temporaries (~200 of them) stay in cache
#: poses per pass of pair_distances, whose ~60 (15, n) temporaries outgrow the cache at BLOCK_POSES: 0.68 against
#: 1.17 us a pose (medians of 40 alternate runs)
PAIR_POSES = 1024


@dataclass(frozen=True)
class PoseWork:
    """The pose work of ``n`` poses of one platform, SI units: what a plan records at every sample."""

    length_m: np.ndarray  # (n, 6) actuator lengths (the leg offsets added)
    worst_m: np.ndarray  # (n, 6) first-order worst-case envelope
    rss_m: np.ndarray  # (n, 6)
    condition: np.ndarray  # (n,) Jacobian condition number
    pointing_error_rad: np.ndarray  # (n,) the actuator tolerance's worst boresight error
    geometry_error_rad: np.ndarray  # (n,) the [error_budget] geometric errors' worst boresight error, or NaN
    joints: JointState  # (n, 6) / (n, 15)


def pose_work(alpha_rad, beta_rad, position_m, hexapod, geometry_error=True):
    """Return the :class:`PoseWork` of poses ``(alpha, beta)`` ``(n,)`` at the platform centre ``position_m`` (3,).

    Eqs. (6)-(18) and the joints, as :func:`~tracker.hexapod.envelopes.sensitivities` (lengths bit for bit),
    :func:`~tracker.hexapod.envelopes.envelope_worst_m` / ``rss``, :func:`~tracker.hexapod.kinematics.condition_number`,
    :func:`~tracker.hexapod.boresight.actuator_pointing_error_rad`, the budget's geometry term
    (:func:`tracker.plan.budget.hexapod_geometry_error_rad`; NaN without ``geometry_error``) and
    :func:`~tracker.hexapod.joints.joint_state` give them, by the kernels of :mod:`tracker.hexapod.batched`.
    """
    from tracker.hexapod.attitude import rotation_derivatives, rotation_matrix

    alpha = np.atleast_1d(np.asarray(alpha_rad, dtype=float))
    beta = np.atleast_1d(np.asarray(beta_rad, dtype=float))
    n = len(alpha)
    geometry, limits, convention = hexapod.geometry, hexapod.limits, hexapod.convention
    base, platform = geometry.base_joints_m(), geometry.platform_joints_m()
    tolerances = hexapod.budget.parameter_tolerances()
    boresight_local = None if geometry.boresight_rad is None else geometry.boresight()
    out = {name: np.empty((n, 6)) for name in ("length", "worst", "rss", "base", "platform", "nearest", "height")}
    out.update({name: np.empty(n) for name in ("condition", "error", "geometry")})
    pairs = np.empty((15, n))  # returned as its (n, 15) transpose: no strided copy per block
    for start in range(0, n, BLOCK_POSES):
        part = slice(start, min(start + BLOCK_POSES, n))
        a, b = alpha[part], beta[part]
        m = len(a)
        position = np.broadcast_to(np.asarray(position_m, dtype=float), (m, 3))
        q = rotation_matrix(a, b, convention)
        qp, legs_, distance = legs_of(position, q, base, platform)
        out["length"][part] = distance + geometry.leg_offsets()
        legs = Legs.of(q, qp, legs_, distance)
        dq_alpha, dq_beta = rotation_derivatives(a, b, convention)
        sensitivities = joint_sensitivities(legs, base, platform)
        worst, rss = envelopes(legs, base, platform, dq_alpha, dq_beta, tolerances, sensitivities)
        out["worst"][part], out["rss"][part] = worst.T, rss.T
        rows, gram = legs.rows()
        out["condition"][part] = condition_of(gram)
        boresight = q[:, :, 2] if boresight_local is None else q @ boresight_local
        across = across_boresight(rows, boresight)
        out["error"][part] = actuator_error_rad(across, hexapod.actuator_tolerance_m)
        if geometry_error:
            radius, joint = geometry_parts(legs, base, platform, tolerances, sensitivities)
            out["geometry"][part] = geometry_error_rad(across, radius, joint)
        else:
            out["geometry"][part] = np.nan
        state = joints(legs, position, base, platform, geometry.home_position_m, limits.base_joint_axis,
                       limits.platform_joint_axis)
        out["base"][part], out["platform"][part] = state.base_angle_rad, state.platform_angle_rad
        out["nearest"][part], out["height"][part] = state.nearest_leg_m, state.platform_joint_height_m
        pairs[:, part] = state.pair_distance_m.T
    state = JointState(base_angle_rad=out["base"], platform_angle_rad=out["platform"], pair_distance_m=pairs.T,
                       nearest_leg_m=out["nearest"], platform_joint_height_m=out["height"])
    return PoseWork(length_m=out["length"], worst_m=out["worst"], rss_m=out["rss"], condition=out["condition"],
                    pointing_error_rad=out["error"], geometry_error_rad=out["geometry"], joints=state)
