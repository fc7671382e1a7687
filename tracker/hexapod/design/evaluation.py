"""The search's own route: every pose of every candidate of a population in one batch of numpy, the
zonotope's farthest vertex by its own exact route (:func:`zonotope_max_norm`), the margins to every limit
and the objective the search minimises (see :mod:`tracker.hexapod.design`)."""

from dataclasses import dataclass
import math

import numpy as np

from tracker.hexapod import posework
from tracker.hexapod.attitude import rotation_matrix
from tracker.hexapod.design.problem import Mount
from tracker.hexapod.design.settings import CHUNK_POSES, GOAL, HARD, MOUNT_VARIABLES
from tracker.hexapod.design.workspace import pass_stretches
from tracker.hexapod.joints import JointAxis, joint_spacing_m


def _layout_angles(offset):
    """Joint angles ``(n, 6)`` of offsets ``(n,)``, eq. (3)/(5) with ERRATA 1."""
    p = np.asarray(offset, dtype=float)
    third = 2.0 * math.pi / 3.0
    return np.stack([p, third - p, third + p, 2 * third - p, 2 * third + p, -p], -1)


def _circle(radius, angles):
    return np.stack([radius[:, None] * np.cos(angles), radius[:, None] * np.sin(angles), np.zeros_like(angles)], -1)


def zonotope_max_norm(generators):
    """Return ``max |sum_j s_j g_j|`` over ``s in [-1, 1]^k`` for planar generators ``(n, 2, k)``, exactly.

    A second exact route to :func:`tracker.hexapod.boresight.max_norm_over_box` (the search's, so that
    the proof's numbers do not come from the same code): turn every generator into the upper half-plane
    (``-g`` spans the same zonotope), sort them by angle; the vertices of half the boundary are then
    ``-sum g + 2 (g_(1) + ... + g_(m))``, ``m = 0..k``, and the other half their negatives. O(k log k).
    """
    g = np.asarray(generators, dtype=float)
    x, y = g[:, 0, :], g[:, 1, :]
    flip = (y < 0.0) | ((y == 0.0) & (x < 0.0))
    x, y = np.where(flip, -x, x), np.where(flip, -y, y)
    order = np.argsort(np.arctan2(y, x), axis=1, kind="stable")
    xs, ys = np.take_along_axis(x, order, 1), np.take_along_axis(y, order, 1)
    zero = np.zeros((len(g), 1))
    vx = 2.0 * np.concatenate([zero, np.cumsum(xs, axis=1)], axis=1) - x.sum(axis=1, keepdims=True)
    vy = 2.0 * np.concatenate([zero, np.cumsum(ys, axis=1)], axis=1) - y.sum(axis=1, keepdims=True)
    return np.max(np.hypot(vx, vy), axis=1)


def _pose_chunk(alpha, beta, params, hexapod, with_geometry):
    """The per-pose quantities of poses ``(n,)`` of the designs ``params`` ``(n, 8)`` (one design a pose).

    The legs as :func:`tracker.hexapod.envelopes.sensitivities` makes them, then every quantity from their
    components over the poses by the kernels of :mod:`tracker.hexapod.posework` (the plan's: the condition
    number by a tridiagonal form and Laguerre's iteration, the boresight rows by orthogonal projections, the
    zonotopes by a sorting network with each leg's parallel generators merged, Ericson's segment distances),
    each joint an array over the poses since every pose has its own design. The proof
    (:func:`tracker.hexapod.design.assess`) takes the library's other route (LAPACK,
    :func:`~tracker.hexapod.boresight.max_norm_over_box`, ``joint_state``).
    """
    limits = hexapod.limits
    n = len(alpha)
    theta, eta = _layout_angles(params[:, 2]), _layout_angles(params[:, 3])
    base = _circle(params[:, 0], theta)
    local = _circle(params[:, 1], eta)
    position = np.stack([np.zeros(n), np.zeros(n), params[:, 4]], -1)
    q = rotation_matrix(alpha, beta, hexapod.convention)
    qt = np.swapaxes(q, 1, 2)
    qp = local @ qt  # Q p'_i; matmul beats einsum here
    legs_ = position[:, None, :] + qp - base
    c = np.sqrt((legs_ * legs_).sum(-1))
    legs = posework.Legs.of(q, qp, legs_, c)
    rows, gram = legs.rows()
    condition = posework.condition_of(gram)
    across = posework.across_boresight(rows, q[:, :, 2])
    error = posework.actuator_error_rad(across, hexapod.actuator_tolerance_m)
    total = np.full(n, np.nan)
    if with_geometry:
        t = hexapod.budget.parameter_tolerances()[:, :, None]
        th, et = theta.T, eta.T  # (6, n)
        cos_t, sin_t, cos_e, sin_e = np.cos(th), np.sin(th), np.cos(et), np.sin(et)
        u = legs.unit
        qs = [[q[:, i, k] for k in range(2)] for i in range(3)]  # Q's first two columns: the joints lie in z = 0
        radial_p = [qs[i][0] * cos_e + qs[i][1] * sin_e for i in range(3)]
        tangent_p = [-qs[i][0] * sin_e + qs[i][1] * cos_e for i in range(3)]
        s3 = -(u[0] * cos_t + u[1] * sin_t)
        s4 = u[0] * radial_p[0] + u[1] * radial_p[1] + u[2] * radial_p[2]
        s5 = -params[:, 0] * (-u[0] * sin_t + u[1] * cos_t)
        s6 = params[:, 1] * (u[0] * tangent_p[0] + u[1] * tangent_p[1] + u[2] * tangent_p[2])
        radius = np.stack([s3 * t[:, 3], s4 * t[:, 4]])
        joint = np.abs(s5) * t[:, 5] + np.abs(s6) * t[:, 6]
        total = posework.geometry_error_rad(across, radius, joint, hexapod.actuator_tolerance_m)
    base_angle, platform_angle = _cone_angles(legs, q, position, base, local, limits)
    pairs = posework.pair_distances(legs.leg, np.transpose(base, (1, 2, 0)))
    nearest = np.min(pairs, axis=0)  # the nearest pair of the pose: the smallest of every leg's nearest
    return {
        "length": c, "condition": condition, "error": error, "total": total,
        "base_angle": base_angle.max(axis=0), "platform_angle": platform_angle.max(axis=0),
        "nearest": np.sqrt(nearest), "height": (position[:, 2] + legs.qp[2]).min(axis=0),
    }


def _cone_angles(legs, q, position, base, local, limits):
    """The legs' angles ``(6, n)`` to their base and platform joint axes (:func:`~tracker.hexapod.joints.joint_axes`:
    the normal, or the leg at the design's home pose, turned by Q on the platform), per-pose joints."""
    leg = legs.leg
    home = None
    if JointAxis.HOME in (JointAxis(limits.base_joint_axis), JointAxis(limits.platform_joint_axis)):
        h = position[:, None, :] + local - base  # the home pose: the design's own height, level
        h = h / np.sqrt((h * h).sum(-1))[..., None]
        home = tuple(np.ascontiguousarray(h[..., k].T) for k in range(3))
    if JointAxis(limits.base_joint_axis) is JointAxis.HOME:
        base_angle = posework.cone_angle(leg, home)
    else:  # the base normal: |l x z| = |(l_x, l_y)|
        base_angle = np.arctan2(np.sqrt(leg[0] * leg[0] + leg[1] * leg[1]), leg[2])
    if JointAxis(limits.platform_joint_axis) is JointAxis.HOME:
        axis = tuple(q[:, i, 0] * home[0] + q[:, i, 1] * home[1] + q[:, i, 2] * home[2] for i in range(3))
    else:  # Q z
        axis = (q[:, 0, 2], q[:, 1, 2], q[:, 2, 2])
    return base_angle, posework.cone_angle(leg, axis)


def _derivatives(values, segment, step):
    """First and second differences ``(N, 6)`` of ``values`` within each segment (``segment >= 0``, time-ordered).

    Central where both neighbours are in the segment; at its ends the first difference second-order
    one-sided (as the plan's) and the second difference its neighbour's.
    """
    n = len(values)
    first, second = np.zeros_like(values), np.zeros_like(values)
    if n < 3:
        return first, second
    same_prev = np.zeros(n, dtype=bool)
    same_next = np.zeros(n, dtype=bool)
    same_prev[1:] = (segment[1:] == segment[:-1]) & (segment[1:] >= 0)
    same_next[:-1] = same_prev[1:]
    h = step[:, None]
    inner = same_prev & same_next
    prev_v = np.roll(values, 1, axis=0)
    next_v = np.roll(values, -1, axis=0)
    first = np.where(inner[:, None], (next_v - prev_v) / (2 * h), 0.0)
    second = np.where(inner[:, None], (next_v - 2 * values + prev_v) / h**2, 0.0)
    # segment starts and ends with two more samples of the segment behind/ahead
    next2 = np.roll(values, -2, axis=0)
    prev2 = np.roll(values, 2, axis=0)
    start = same_next & ~same_prev & np.concatenate([same_next[1:], [False]])
    end = same_prev & ~same_next & np.concatenate([[False], same_prev[:-1]])
    first = np.where(start[:, None], (-3 * values + 4 * next_v - next2) / (2 * h), first)
    first = np.where(end[:, None], (3 * values - 4 * prev_v + prev2) / (2 * h), first)
    # second differences at the ends: the neighbour's value (the plan's rule for short stretches)
    second_next = np.roll(second, -1, axis=0)
    second_prev = np.roll(second, 1, axis=0)
    second = np.where(start[:, None], second_next, second)
    second = np.where(end[:, None], second_prev, second)
    return first, second


@dataclass
class _Poses:
    """The poses of a population: flat arrays, grouped by candidate (contiguous)."""

    owner: np.ndarray  # (N,) candidate index
    alpha: np.ndarray
    beta: np.ndarray
    segment: np.ndarray  # (N,) pass-window index (global), -1 on the cone grid
    step: np.ndarray  # (N,) seconds between samples of the segment (1 on the cone grid)
    coverage: np.ndarray  # (P,) fraction of the passes' time inside the cone (1 without passes)
    counts: np.ndarray  # (P,) poses per candidate


_SHARED = {}  # (the passes, mount, beta_max, thin) -> one design's pose arrays: a fixed mount's are every design's


def _one_design_poses(workspace, cone, stretches):
    """``(alpha, beta, segment, step)`` of one design: the cone grid, then each stretch and its edges."""
    parts_a, parts_b, parts_s, parts_h = [], [], [], []
    if cone is not None:
        parts_a.append(cone[0])
        parts_b.append(cone[1])
        parts_s.append(np.full(len(cone[0]), -1))
        parts_h.append(np.ones(len(cone[0])))
    for k, st in enumerate(stretches if workspace.passes else ()):
        parts_a += [st.alpha_rad, st.edge_alpha_rad]
        parts_b += [st.beta_rad, st.edge_beta_rad]
        parts_s += [np.full(len(st.alpha_rad), k), np.full(len(st.edge_alpha_rad), -1)]
        parts_h += [np.full(len(st.alpha_rad), st.step_s), np.ones(len(st.edge_alpha_rad))]
    if not parts_a:
        return np.zeros(0), np.zeros(0), np.zeros(0, dtype=int), np.zeros(0)
    return (np.concatenate(parts_a), np.concatenate(parts_b), np.concatenate(parts_s).astype(int),
            np.concatenate(parts_h))


def _fixed_mount_stretches(workspace, mount, thin):
    """:func:`pass_stretches` of a fixed mount, computed once per (passes, mount, thin) (the search asks every
    generation; the answer cannot change)."""
    key = (id(workspace.passes), mount, workspace.beta_max_rad, thin)
    hit = _SHARED.get(key)
    if hit is None or hit[0] is not workspace.passes:
        if len(_SHARED) > 8:
            _SHARED.clear()
        hit = _SHARED[key] = (workspace.passes, pass_stretches(workspace.passes, mount.base_from_level(),
                                                               workspace.beta_max_rad, thin))
    return hit[1]


def _population_poses(problem, params, cone, thin=1):
    """The :class:`_Poses` of designs ``params`` ``(P, 8)``; ``cone`` = the grid ``(alpha, beta)`` or None.

    Each design's poses in turn (the cone grid, then each pass stretch and its edges); segments are
    numbered over the whole population. A fixed mount gives every design the same poses: laid once, tiled.
    """
    workspace = problem.workspace
    mounts_free = any(v in problem.searched for v in MOUNT_VARIABLES)
    count = len(params)
    if workspace.passes and mounts_free:
        per = []
        for x in params:
            stretches, covered = pass_stretches(workspace.passes, Mount(x[7], x[5], x[6]).base_from_level(),
                                                workspace.beta_max_rad, thin)
            per.append((_one_design_poses(workspace, cone, stretches), covered, len(stretches)))
    else:
        stretches, covered = ((), 1.0)
        if workspace.passes:
            stretches, covered = _fixed_mount_stretches(workspace, Mount(params[0, 7], params[0, 5], params[0, 6]),
                                                        thin)
        per = [(_one_design_poses(workspace, cone, stretches), covered, len(stretches))] * count
    counts = np.array([len(arrays[0]) for arrays, _, _ in per], dtype=int)
    coverage = np.array([covered for _, covered, _ in per], dtype=float) if workspace.passes else np.ones(count)
    first_segment = np.concatenate([[0], np.cumsum([n for _, _, n in per])[:-1]]).astype(int)
    segment = np.concatenate([np.where(arrays[2] >= 0, arrays[2] + offset, -1)
                              for (arrays, _, _), offset in zip(per, first_segment)] or [np.zeros(0, dtype=int)])
    return _Poses(np.repeat(np.arange(count), counts), *(np.concatenate([arrays[i] for arrays, _, _ in per])
                                                          for i in (0, 1)),
                  segment, np.concatenate([arrays[3] for arrays, _, _ in per]), coverage, counts)


def _reduce(values, counts, how, empty):
    """Per-candidate max/min of per-pose values (grouped, contiguous); ``empty`` where a candidate has none."""
    out = np.full(len(counts), empty, dtype=float)
    has = counts > 0
    if not has.any():
        return out
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])[has]
    out[has] = (np.maximum if how == "max" else np.minimum).reduceat(values, starts)
    return out


def _fraction(mask_true, counts):
    out = np.zeros(len(counts))
    has = counts > 0
    if has.any():
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])[has]
        out[has] = np.add.reduceat(mask_true.astype(float), starts) / counts[has]
    return out


def evaluate(problem, params, cone, with_geometry=True, thin=1):
    """Return ``{quantity: (P,)}`` over the workspace poses of designs ``params`` ``(P, 8)`` (the search's route).

    ``cone``: the grid ``(alpha, beta)`` of the cone part, or None. Quantities in SI: worst boresight
    errors (``error``: actuators; ``total``: with the budget's geometric errors), their fractions within
    the budget, the largest condition number, the shortest and longest legs, the largest joint angles,
    the nearest legs, the lowest platform joint, and along passes the fastest and most accelerated leg.
    ``thin``: walk the passes every thin-th sample (their edges are kept).
    """
    hexapod = problem.hexapod
    params = np.atleast_2d(np.asarray(params, dtype=float))
    poses = _population_poses(problem, params, cone, thin)
    n = len(poses.owner)
    keys = ("length", "condition", "error", "total", "base_angle", "platform_angle", "nearest", "height")
    per_pose = {k: np.empty((n, 6) if k == "length" else n) for k in keys}
    for start in range(0, n, CHUNK_POSES):
        part = slice(start, min(start + CHUNK_POSES, n))
        chunk = _pose_chunk(poses.alpha[part], poses.beta[part], params[poses.owner[part]], hexapod, with_geometry)
        for k in keys:
            per_pose[k][part] = chunk[k]
    counts = poses.counts
    budget = hexapod.budget.orientation_rad
    out = {
        "poses": counts.astype(float),
        "coverage": poses.coverage,
        "error": _reduce(per_pose["error"], counts, "max", np.nan),
        "total": _reduce(per_pose["total"], counts, "max", np.nan),
        "fraction": _fraction(per_pose["error"] <= budget, counts),
        "fraction_with_geometry": _fraction(per_pose["total"] <= budget, counts),
        "condition": _reduce(per_pose["condition"], counts, "max", np.nan),
        "length_min": _reduce(per_pose["length"].min(axis=1), counts, "min", np.nan),
        "length_max": _reduce(per_pose["length"].max(axis=1), counts, "max", np.nan),
        "base_angle": _reduce(per_pose["base_angle"], counts, "max", np.nan),
        "platform_angle": _reduce(per_pose["platform_angle"], counts, "max", np.nan),
        "nearest": _reduce(per_pose["nearest"], counts, "min", np.nan),
        "height": _reduce(per_pose["height"], counts, "min", np.nan),
        "speed": np.full(len(params), np.nan),
        "acceleration": np.full(len(params), np.nan),
    }
    if problem.workspace.passes and n:
        on_pass = poses.segment >= 0
        speed, acceleration = _derivatives(per_pose["length"], poses.segment, poses.step)
        speed = np.where(on_pass, np.abs(speed).max(axis=1), 0.0)
        acceleration = np.where(on_pass, np.abs(acceleration).max(axis=1), 0.0)
        out["speed"] = _reduce(speed, counts, "max", np.nan)
        out["acceleration"] = _reduce(acceleration, counts, "max", np.nan)
    return out


def margins(problem, params, metrics):
    """Return ``(absolute, relative)``: ``{limit: (P,)}`` signed margins (SI) and the same over each limit's scale.

    Negative: violated by that much. Limits with nothing to check (speed without passes) are NaN.
    """
    limits, hexapod = problem.hexapod.limits, problem.hexapod
    params = np.atleast_2d(params)
    budget = hexapod.budget.orientation_rad
    length_scale = max(limits.leg_diameter_m, 0.05)
    spacing = np.minimum(joint_spacing_m(params[:, 0], params[:, 2]), joint_spacing_m(params[:, 1], params[:, 3]))
    spacing_scale = max(problem.settings.min_joint_spacing_m, 0.05)
    with np.errstate(divide="ignore", invalid="ignore"):
        condition_rel = 1.0 - np.log(metrics["condition"]) / math.log(limits.condition_max)
    absolute = {
        "stroke": np.minimum(metrics["length_min"] - limits.stroke_min_m, limits.stroke_max_m - metrics["length_max"]),
        "base_joint": limits.base_joint_max_rad - metrics["base_angle"],
        "platform_joint": limits.platform_joint_max_rad - metrics["platform_angle"],
        "leg_clearance": metrics["nearest"] - limits.leg_diameter_m,
        "base_clearance": metrics["height"] - limits.base_clearance_m,
        "condition": limits.condition_max - metrics["condition"],
        "pointing": budget - metrics["error"],
        "joint_spacing": spacing - problem.settings.min_joint_spacing_m,
        "speed": limits.speed_max_m_s - metrics["speed"],
        "acceleration": limits.acceleration_max_m_s2 - metrics["acceleration"],
        GOAL: budget - metrics["total"],
    }
    scales = {
        "stroke": (limits.stroke_max_m - limits.stroke_min_m) / 2.0, "base_joint": limits.base_joint_max_rad,
        "platform_joint": limits.platform_joint_max_rad, "leg_clearance": length_scale,
        "base_clearance": length_scale, "pointing": budget, "joint_spacing": spacing_scale,
        "speed": limits.speed_max_m_s, "acceleration": limits.acceleration_max_m_s2, GOAL: budget,
    }
    relative = {name: absolute[name] / scales[name] for name in scales}
    relative["condition"] = condition_rel
    return absolute, relative


def objective(problem, params, metrics):
    """The score ``(P,)`` to minimise (see the module docstring)."""
    _, relative = margins(problem, params, metrics)
    hard = np.stack([np.nan_to_num(relative[c], nan=np.inf, neginf=-10.0) if c in ("speed", "acceleration")
                     else np.nan_to_num(relative[c], nan=-10.0, neginf=-10.0) for c in HARD], -1)
    hard = np.clip(hard, -10.0, np.inf) - problem.settings.search_margin
    worst_hard = hard.min(axis=1)
    goal = np.clip(np.nan_to_num(relative[GOAL], nan=-10.0, neginf=-10.0), -10.0, 1.0)
    score = -goal - 0.1 * np.minimum(worst_hard, 0.25)
    infeasible = worst_hard < 0.0
    score = np.where(infeasible, 100.0 + np.sum(np.maximum(-hard, 0.0), axis=1), score)
    if any(v in problem.searched for v in MOUNT_VARIABLES):
        score = score - 10.0 * metrics["coverage"]
    empty = metrics["poses"] == 0
    return np.where(empty, 1000.0, score)
