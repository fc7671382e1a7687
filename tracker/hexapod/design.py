"""The search behind ``tracker design``: a platform geometry that holds the pointing budget over a workspace
and meets every limit, and the two routes that prove it.

The variables are the paper's layout (eqs. 2-5): the base and platform radii R_B, R_p, the joint
offsets phi_B, phi_p and the home height, and, when asked, the mount: a tilt of the base towards an
azimuth and a yaw about its normal (:func:`tracker.linalg.mount_rotation`). Each has bounds
(:class:`DesignSettings`, the ``[design]`` table); ``min = max`` fixes it.

The workspace (:class:`Workspace`) is the tilt cone (every direction with beta <= beta_max), the
directions of given passes (unit vectors in the station's level frame, time-ordered, as the plan
commands them: the sky side makes them), or both. The hexapod side knows nothing of satellites:
passes reach it as sequences of directions.

**Objective** (minimised): with ``m_c`` the relative margin of limit ``c`` (the margin over a scale of
the limit: the half stroke, the cone limit, the leg diameter, ``log condition_max``, the eq. (23)
budget, the joint spacing, the speed and acceleration limits), a design whose margin to a hard limit
(stroke, joint cones, leg collisions, base clearance, conditioning, the actuators' pointing budget,
the joint spacing, and along passes speed and acceleration) is below the search margin (2 % of the
scale by default: what the coarse grid may miss between its points) scores ``100 + the sum of its
shortfalls``; one that keeps them all scores ``-m_goal - 0.1 min(min_c m_c - margin, 0.25)``, where
``m_goal`` is the relative margin of the worst boresight error with the actuator tolerance **and**
the budget's geometric errors (as :func:`tracker.hexapod.boresight.worst_pointing_error_rad` with
``budget``): the smallest worst-case error first, then the largest margin to every limit (up to
25 %). With the mount free, ``-10 x`` the fraction of the passes' time inside the cone comes first.

**Search**: scipy's differential evolution, deterministic with a seed, the whole population evaluated
at once (``vectorized=True``: every pose of every candidate in one batch of numpy, the zonotope's
farthest vertex by its own exact route, :func:`zonotope_max_norm`), on a coarse grid of one symmetry
sector of the cone (the layout is invariant under turns of 120 deg and the mirror alpha -> pi - alpha
in the ``tilt`` convention: a sector of 60 deg; the ``paper`` convention, whose yaw follows alpha, has
no such symmetry and is searched over the whole circle at the same spacing), seeded with the
configured geometry; then Nelder-Mead on a grid twice as fine.

**Proof**, independent of the search's code: :func:`assess` (the library's pose validation and
forward analysis, :func:`tracker.hexapod.boresight.max_norm_over_box`: exact over the actuator box's
vertices) on a grid finer than the search's, over the whole circle, and over every sample of the
passes with their exact entry and exit; and :func:`monte_carlo` (random actuator errors, and
geometric errors, through the exact inverse kinematics and Newton forward kinematics).

Pure: no I/O, no printing; deterministic for a seed.
"""

from dataclasses import dataclass, field, replace
import math

import numpy as np

from tracker.exceptions import SettingError
from tracker.hexapod.attitude import Convention, angles_from_direction, rotation_matrix
from tracker.hexapod.boresight import boresight_rows, max_norm_over_box, pointing_generators, worst_vertex_signs
from tracker.hexapod.geometry import PlatformGeometry
from tracker.hexapod.joints import joint_spacing_m, joint_state
from tracker.hexapod.kinematics import condition_number, forward_kinematics, jacobian_from_legs, leg_lengths_m
from tracker.hexapod.limits import windows
from tracker.hexapod.validate import validate_poses
from tracker.linalg import mount_rotation
from tracker.settings import check, setting

DEG = math.pi / 180.0
MM = 1e-3
CHUNK_POSES = 2048  # bounds the (n, 20, 20) temporaries of the 20-generator zonotope

#: design variables: name -> (DesignSettings field, display unit, scale from SI to the unit)
VARIABLES = {
    "base_radius": ("base_radius_m", "m", 1.0),
    "platform_radius": ("platform_radius_m", "m", 1.0),
    "base_joint_offset": ("base_joint_offset_rad", "deg", 1.0 / DEG),
    "platform_joint_offset": ("platform_joint_offset_rad", "deg", 1.0 / DEG),
    "home_height": ("home_height_m", "m", 1.0),
    "mount_tilt": ("mount_tilt_rad", "deg", 1.0 / DEG),
    "mount_tilt_azimuth": ("mount_tilt_azimuth_rad", "deg", 1.0 / DEG),
    "mount_yaw": ("mount_yaw_rad", "deg", 1.0 / DEG),
}
GEOMETRY_VARIABLES = ("base_radius", "platform_radius", "base_joint_offset", "platform_joint_offset", "home_height")
MOUNT_VARIABLES = ("mount_tilt", "mount_tilt_azimuth", "mount_yaw")
#: the hard limits, in report order; "pointing_with_geometry" is the goal, not a hard limit
HARD = ("stroke", "base_joint", "platform_joint", "leg_clearance", "base_clearance", "condition", "pointing",
        "joint_spacing", "speed", "acceleration")
GOAL = "pointing_with_geometry"
#: margin -> (display unit, scale from SI)
MARGIN_UNITS = {
    "stroke": ("mm", 1e3), "base_joint": ("deg", 1.0 / DEG), "platform_joint": ("deg", 1.0 / DEG),
    "leg_clearance": ("mm", 1e3), "base_clearance": ("mm", 1e3), "condition": ("", 1.0), "pointing": ("mrad", 1e3),
    "joint_spacing": ("mm", 1e3), "speed": ("mm/s", 1e3), "acceleration": ("mm/s^2", 1e3), GOAL: ("mrad", 1e3),
}


def _pair(default, key, scale=1.0, low=None, high=None, open_low=False, open_high=False, doc=""):
    return setting(default, key=key, scale=scale, count=2, low=low, high=high, open_low=open_low, open_high=open_high,
                   doc=doc)


@dataclass(frozen=True)
class DesignSettings:
    """Bounds of the design variables and the search's effort: the ``[design]`` table. Bounds are ``[min, max]``."""

    base_radius_m: tuple = _pair((0.3, 1.5), "base_radius_m", low=0.0, open_low=True, high=50.0,
                                 doc="R_B (the site's footprint bounds the maximum)")
    platform_radius_m: tuple = _pair((0.3, 1.2), "platform_radius_m", low=0.0, open_low=True, high=50.0, doc="R_p")
    base_joint_offset_rad: tuple = _pair((1.0 * DEG, 59.0 * DEG), "base_joint_offset_deg", DEG, low=0.0, high=60.0,
                                         doc="phi_B")
    platform_joint_offset_rad: tuple = _pair((1.0 * DEG, 59.0 * DEG), "platform_joint_offset_deg", DEG, low=0.0,
                                             high=60.0, doc="phi_p")
    home_height_m: tuple = _pair((0.3, 1.4), "home_height_m", low=0.0, open_low=True, high=50.0,
                                 doc="z of the platform centre at home")
    mount_tilt_rad: tuple = _pair((0.0, 30.0 * DEG), "mount_tilt_deg", DEG, low=0.0, high=60.0,
                                  doc="tilt of the base normal (searched with --mount-tilt)")
    mount_tilt_azimuth_rad: tuple = _pair((0.0, 360.0 * DEG), "mount_tilt_azimuth_deg", DEG, low=-360.0, high=720.0,
                                          doc="azimuth of the tilt (searched with --mount-tilt)")
    mount_yaw_rad: tuple = _pair((0.0, 120.0 * DEG), "mount_yaw_deg", DEG, low=-360.0, high=720.0,
                                 doc="mount yaw (searched with --mount-yaw; the layout repeats every 120 deg)")
    min_joint_spacing_m: float = setting(0.100, key="min_joint_spacing_mm", scale=MM, low=0.0, high=10_000.0,
                                         doc="centre distance of neighbouring joints the hardware needs")
    search_pass_step_s: float = setting(10.0, low=0.0, open_low=True, high=600.0,
                                        doc="the search's step along passes (the proof takes every sample)")
    search_margin: float = setting(0.02, low=0.0, high=0.5,
                                   doc="fraction of each hard limit's scale the search keeps in reserve "
                                       "against what its coarse grid does not see")
    seed: int = setting(1, kind=int, low=0, high=2**32 - 1, doc="of the search: the same seed, the same design")
    population: int = setting(15, kind=int, low=2, high=1000, doc="candidates per variable (scipy's popsize)")
    iterations: int = setting(200, kind=int, low=1, high=100_000, doc="generations at most")
    search_grid: tuple = setting((7, 9), count=2, kind=int, low=2, high=10_000,
                                 doc="alpha steps over the symmetry sector, beta steps over [0, beta_max]")
    verify_grid: tuple = setting((360, 81), count=2, kind=int, low=3, high=10_000,
                                 doc="alpha steps over the whole circle, beta steps: the proof's grid")
    monte_carlo_poses: int = setting(200, kind=int, low=1, high=1_000_000, doc="random poses of the Monte Carlo")
    monte_carlo_draws: int = setting(16, kind=int, low=1, high=10_000, doc="random error draws per pose")

    def __post_init__(self):
        for name in ("seed", "population", "iterations", "monte_carlo_poses", "monte_carlo_draws"):
            value = getattr(self, name)
            if isinstance(value, float) and value == int(value):
                object.__setattr__(self, name, int(value))
        for name in ("search_grid", "verify_grid"):
            object.__setattr__(self, name, tuple(int(v) if float(v) == int(v) else v for v in getattr(self, name)))
        check(self)
        for name, unit, scale in VARIABLES.values():
            low, high = getattr(self, name)
            if not low <= high:
                key = _key(name)
                raise SettingError(key, f"bounds are inverted: min {low * scale:g} > max {high * scale:g} {unit}")

    def bounds(self, variable):
        """``(low, high)`` of a variable, SI."""
        return tuple(getattr(self, VARIABLES[variable][0]))


def _key(field_name):
    from tracker.settings import specs

    return specs(DesignSettings)[field_name].key


# --- the workspace --------------------------------------------------------------------------------


@dataclass(frozen=True)
class PassDirections:
    """One pass as the hexapod sees it: commanded directions, unit, in the station's level frame (E, N, U)."""

    label: str
    directions: np.ndarray  # (M, 3), time-ordered, every step_s
    step_s: float


@dataclass(frozen=True)
class Workspace:
    """What the design must hold: the tilt cone, the directions of passes, or both."""

    cone: bool
    beta_max_rad: float
    passes: tuple = ()  # of PassDirections

    def __post_init__(self):
        object.__setattr__(self, "passes", tuple(self.passes))
        if not self.cone and not self.passes:
            raise SettingError("workspace", "has no direction: neither the cone nor any pass")

    @property
    def kind(self):
        return "both" if self.cone and self.passes else ("cone" if self.cone else "passes")


def cone_grid(beta_max_rad, alpha_steps, beta_steps, sector_rad=2.0 * math.pi):
    """Return ``(alpha, beta)`` ``(beta_steps * alpha_steps,)`` over ``alpha`` in the sector, ``beta`` in [0, beta_max].

    The whole circle excludes 2 pi; a symmetry sector ``[pi/2, pi/2 + sector]`` includes both ends.
    """
    if sector_rad >= 2.0 * math.pi:
        alpha = np.linspace(0.0, 2.0 * math.pi, alpha_steps, endpoint=False)
    else:
        alpha = np.linspace(math.pi / 2.0, math.pi / 2.0 + sector_rad, alpha_steps)
    beta = np.linspace(0.0, beta_max_rad, beta_steps)
    a, b = np.meshgrid(alpha, beta)
    return a.ravel(), b.ravel()


def symmetry_sector_rad(convention):
    """The sector of alpha that maps onto the whole circle under the layout's symmetries (see module docstring).

    ``tilt``: 60 deg. A turn R of the layout by 120 deg maps the pose Q to R Q R^T, which is Q(alpha + 120 deg,
    beta) in this convention, and the mirror y -> -y maps Q(alpha, beta) to Q(pi - alpha, beta): the legs'
    lengths are the same, permuted. ``paper``: the whole circle: Q(alpha + 120 deg, beta) = R Q, not R Q R^T,
    pairs each platform joint with another leg's base joint, so no turn of alpha is a symmetry.
    """
    return math.pi / 3.0 if Convention(convention) is Convention.TILT else 2.0 * math.pi


# --- candidates -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Mount:
    """How the base is set on the ground: yaw about its normal, tilt of the normal towards an azimuth (rad)."""

    yaw_rad: float = 0.0
    tilt_rad: float = 0.0
    tilt_azimuth_rad: float = 0.0

    def base_from_level(self):
        """Rotation ``(3, 3)`` from the level frame (E, N, U) to the base frame."""
        return mount_rotation(self.yaw_rad, self.tilt_rad, self.tilt_azimuth_rad)


@dataclass(frozen=True)
class Candidate:
    """One design: a platform geometry and a mount."""

    geometry: PlatformGeometry
    mount: Mount = field(default_factory=Mount)

    def vector(self):
        """The eight variables in the order of :data:`VARIABLES`, SI."""
        g, m = self.geometry, self.mount
        return np.array([g.base_radius_m, g.platform_radius_m, g.base_joint_offset_rad, g.platform_joint_offset_rad,
                         g.home_position_m[2], m.tilt_rad, m.tilt_azimuth_rad, m.yaw_rad])

    @classmethod
    def from_vector(cls, x, like):
        """The candidate of the eight variables ``x``; the home x, y of the geometry ``like``."""
        x = [float(v) for v in x]
        home = (like.home_position_m[0], like.home_position_m[1], x[4])
        geometry = replace(like, base_radius_m=x[0], platform_radius_m=x[1], base_joint_offset_rad=x[2],
                           platform_joint_offset_rad=x[3], home_position_m=home)
        return cls(geometry, Mount(yaw_rad=x[7], tilt_rad=x[5], tilt_azimuth_rad=x[6]))

    def describe(self):
        """``{variable: value in its display unit}``."""
        return {name: float(v) * VARIABLES[name][2] for name, v in zip(VARIABLES, self.vector())}

    def rounded(self, variables=tuple(VARIABLES)):
        """The candidate as it would be built and written: ``variables``' lengths to 0.1 mm, angles to 0.001 deg."""
        x = self.vector()
        for k, name in enumerate(VARIABLES):
            if name in variables:
                x[k] = round(x[k], 4) if VARIABLES[name][1] == "m" else math.radians(round(math.degrees(x[k]), 3))
        return Candidate.from_vector(x, self.geometry)


@dataclass(frozen=True)
class Problem:
    """What to design for: the configured hexapod (convention, budget, actuators, limits; its geometry the
    baseline), its mount, the workspace, the bounds, and which variables are free."""

    hexapod: object  # tracker.hexapod.platform.Hexapod
    mount: Mount
    workspace: Workspace
    settings: DesignSettings = field(default_factory=DesignSettings)
    free: tuple = GEOMETRY_VARIABLES

    def __post_init__(self):
        unknown = set(self.free) - set(VARIABLES)
        if unknown:
            raise SettingError("design", f"unknown variables {sorted(unknown)}")
        object.__setattr__(self, "free", tuple(v for v in VARIABLES if v in self.free))

    @property
    def configured(self):
        return Candidate(self.hexapod.geometry, self.mount)

    @property
    def searched(self):
        """The free variables whose bounds are an interval (``min = max`` fixes a variable)."""
        return tuple(v for v in self.free if self.settings.bounds(v)[0] < self.settings.bounds(v)[1])

    def full_vectors(self, x):
        """Return the eight variables ``(P, 8)`` of points ``x`` ``(P, len(searched))`` of the search space."""
        base = self.configured.vector()
        for name in self.free:  # fixed free variables take their bound
            low, high = self.settings.bounds(name)
            if low == high:
                base[list(VARIABLES).index(name)] = low
        out = np.tile(base, (len(x), 1))
        for k, name in enumerate(self.searched):
            out[:, list(VARIABLES).index(name)] = x[:, k]
        return out


# --- the batched evaluation (the search's own route) ---------------------------------------------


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
    """The per-pose quantities of poses ``(n,)`` of the designs ``params`` ``(n, 8)`` (one design a pose)."""
    limits = hexapod.limits
    theta, eta = _layout_angles(params[:, 2]), _layout_angles(params[:, 3])
    base = _circle(params[:, 0], theta)
    local = _circle(params[:, 1], eta)
    position = np.stack([np.zeros(len(alpha)), np.zeros(len(alpha)), params[:, 4]], -1)
    q = rotation_matrix(alpha, beta, hexapod.convention)
    qt = np.swapaxes(q, 1, 2)
    qp = local @ qt  # Q p'_i; matmul beats einsum here
    legs = position[:, None, :] + qp - base
    c = np.sqrt((legs * legs).sum(-1))
    u = legs / c[..., None]
    jac = jacobian_from_legs(u, qp)
    condition = condition_number(jac)
    across = boresight_rows(jac, q[:, :, 2])
    generators = across * hexapod.actuator_tolerance_m
    error = zonotope_max_norm(generators)
    total = np.full(len(alpha), np.nan)
    if with_geometry:
        tol = hexapod.budget.parameter_tolerances()
        radial_b = np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], -1)
        tangent_b = np.stack([-np.sin(theta), np.cos(theta), np.zeros_like(theta)], -1)
        radial_p = np.stack([np.cos(eta), np.sin(eta), np.zeros_like(eta)], -1) @ qt
        tangent_p = np.stack([-np.sin(eta), np.cos(eta), np.zeros_like(eta)], -1) @ qt
        g = np.zeros((len(alpha), 6, 14))
        legs_index = np.arange(6)
        g[:, :, 0] = -(u * radial_b).sum(-1) * tol[:, 3]
        g[:, :, 1] = (u * radial_p).sum(-1) * tol[:, 4]
        g[:, legs_index, 2 + legs_index] = -params[:, 0, None] * (u * tangent_b).sum(-1) * tol[:, 5]
        g[:, legs_index, 8 + legs_index] = params[:, 1, None] * (u * tangent_p).sum(-1) * tol[:, 6]
        total = zonotope_max_norm(np.concatenate([generators, -(across @ g)], axis=2))
    joints = joint_state(position, q, base, local, position, limits.base_joint_axis, limits.platform_joint_axis)
    error = np.where(np.isfinite(error), error, np.inf)
    total = np.where(np.isnan(total) | np.isfinite(total), total, np.inf)
    return {
        "length": c, "condition": condition, "error": error, "total": total,
        "base_angle": joints.base_angle_rad.max(axis=1), "platform_angle": joints.platform_angle_rad.max(axis=1),
        "nearest": joints.nearest_leg_m.min(axis=1), "height": joints.platform_joint_height_m.min(axis=1),
    }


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


@dataclass(frozen=True)
class Stretch:
    """A pass inside a design's cone: uniform samples (alpha, beta), and the exact entry and exit directions."""

    alpha_rad: np.ndarray  # (M,) every step_s
    beta_rad: np.ndarray
    step_s: float
    edge_alpha_rad: np.ndarray  # (0..2,) where the pass crosses beta_max (between samples), on the same branch
    edge_beta_rad: np.ndarray


def _tilt(base):
    return np.arctan2(np.hypot(base[..., 0], base[..., 1]), base[..., 2])


def _crossings(inside_dirs, outside_dirs, beta_max_rad, iterations=48):
    """The directions ``(E, 3)`` on the great circle between pairs where the tilt is ``beta_max`` (bisection)."""
    low, high = np.zeros(len(inside_dirs)), np.ones(len(inside_dirs))  # t = 0 inside, 1 outside
    for _ in range(iterations):
        t = (low + high) / 2.0
        d = inside_dirs + t[:, None] * (outside_dirs - inside_dirs)
        out = _tilt(d) > beta_max_rad
        high, low = np.where(out, t, high), np.where(out, low, t)
    d = inside_dirs + low[:, None] * (outside_dirs - inside_dirs)
    return d / np.linalg.norm(d, axis=1)[:, None]


def pass_stretches(passes, base_from_level, beta_max_rad, thin=1):
    """Return ``([Stretch], covered fraction)``: each pass's stretches inside the cone of a mount.

    ``thin`` keeps every thin-th sample (the search's coarser walk); the edges, where a pass enters and
    leaves the cone between two samples, are found exactly and kept whatever ``thin``: the plan's
    trackable window reaches ``beta_max`` there.
    """
    out, inside_s, total_s = [], 0.0, 0.0
    for p in passes:
        base = p.directions @ base_from_level.T
        inside = _tilt(base) <= beta_max_rad
        total_s += len(base) * p.step_s
        inside_s += float(inside.sum()) * p.step_s
        for a, b in windows(inside):
            pairs = ([(a, a - 1)] if a > 0 else []) + ([(b - 1, b)] if b < len(base) else [])
            edges = (_crossings(base[[i for i, _ in pairs]], base[[o for _, o in pairs]], beta_max_rad)
                     if pairs else np.zeros((0, 3)))
            first = edges[:1] if a > 0 else np.zeros((0, 3))
            last = edges[-1:] if b < len(base) else np.zeros((0, 3))
            kept = base[a:b:thin]
            alpha, beta = angles_from_direction(np.concatenate([first, kept, last]))
            m0, m1 = len(first), len(first) + len(kept)
            out.append(Stretch(alpha[m0:m1], beta[m0:m1], p.step_s * thin, np.concatenate([alpha[:m0], alpha[m1:]]),
                               np.concatenate([beta[:m0], beta[m1:]])))
    return out, (inside_s / total_s if total_s > 0 else 0.0)


def _population_poses(problem, params, cone, thin=1):
    """The :class:`_Poses` of designs ``params`` ``(P, 8)``; ``cone`` = the grid ``(alpha, beta)`` or None."""
    workspace = problem.workspace
    mounts_free = any(v in problem.searched for v in MOUNT_VARIABLES)
    shared = None
    if workspace.passes and not mounts_free:
        shared = pass_stretches(workspace.passes, Mount(params[0, 7], params[0, 5], params[0, 6]).base_from_level(),
                                workspace.beta_max_rad, thin)
    owner, alpha, beta, segment, step = [], [], [], [], []
    coverage, counts = np.ones(len(params)), np.zeros(len(params), dtype=int)
    next_segment = 0
    for k, x in enumerate(params):
        parts_a, parts_b, parts_s, parts_h = [], [], [], []
        if cone is not None:
            parts_a.append(cone[0])
            parts_b.append(cone[1])
            parts_s.append(np.full(len(cone[0]), -1))
            parts_h.append(np.ones(len(cone[0])))
        if workspace.passes:
            stretches, coverage[k] = shared if shared is not None else pass_stretches(
                workspace.passes, Mount(x[7], x[5], x[6]).base_from_level(), workspace.beta_max_rad, thin)
            for st in stretches:
                parts_a += [st.alpha_rad, st.edge_alpha_rad]
                parts_b += [st.beta_rad, st.edge_beta_rad]
                parts_s += [np.full(len(st.alpha_rad), next_segment), np.full(len(st.edge_alpha_rad), -1)]
                parts_h += [np.full(len(st.alpha_rad), st.step_s), np.ones(len(st.edge_alpha_rad))]
                next_segment += 1
        n = sum(len(a) for a in parts_a)
        counts[k] = n
        if n:
            owner.append(np.full(n, k))
            alpha += parts_a
            beta += parts_b
            segment += parts_s
            step += parts_h
    if not owner:
        empty = np.zeros(0)
        return _Poses(np.zeros(0, dtype=int), empty, empty, np.zeros(0, dtype=int), empty, coverage, counts)
    return _Poses(np.concatenate(owner), np.concatenate(alpha), np.concatenate(beta), np.concatenate(segment),
                  np.concatenate(step), coverage, counts)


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


# --- the search -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class SearchRecord:
    """How the search went."""

    seed: int
    variables: tuple  # the searched variables
    population: int  # candidates per generation
    generations: int
    evaluations: int  # designs evaluated (the search and the refinement)
    search_poses: int  # poses per design on the search grid (cone part)
    refine_poses: int
    score: float
    message: str


def search(problem, progress=None):
    """Return ``(Candidate, SearchRecord)``: the best design of the search (before the proof).

    Differential evolution over the searched variables on the coarse sector grid, seeded with the
    configured design (clipped to the bounds), then Nelder-Mead on a grid twice as fine.
    ``progress(fraction)`` is called as the generations pass.
    """
    from scipy.optimize import differential_evolution, minimize  # heavy: only the design needs it

    settings = problem.settings
    names = problem.searched
    step = min((p.step_s for p in problem.workspace.passes), default=1.0)
    thin = max(1, int(round(settings.search_pass_step_s / step)))  # the search walks the passes more coarsely
    sector = symmetry_sector_rad(problem.hexapod.convention)
    na, nb = settings.search_grid

    def grid(steps_per_sector, beta_steps):  # the same alpha spacing over the whole circle without the symmetry
        if not problem.workspace.cone:
            return None
        if sector >= 2.0 * math.pi:
            return cone_grid(problem.workspace.beta_max_rad, 6 * (steps_per_sector - 1), beta_steps)
        return cone_grid(problem.workspace.beta_max_rad, steps_per_sector, beta_steps, sector)

    coarse, fine = grid(na, nb), grid(2 * na - 1, 2 * nb - 1)
    evaluations = [0]

    def score(points, grid):
        params = problem.full_vectors(points)
        evaluations[0] += len(params)
        return objective(problem, params, evaluate(problem, params, grid, thin=thin))

    if not names:
        best = problem.full_vectors(np.zeros((1, 0)))[0]
        value = float(score(np.zeros((1, 0)), fine)[0])
        return (Candidate.from_vector(best, problem.hexapod.geometry),
                SearchRecord(settings.seed, (), 0, 0, evaluations[0], _count(coarse), _count(fine), value,
                             "every variable fixed: nothing to search"))
    bounds = [settings.bounds(v) for v in names]
    start = problem.configured.vector()[[list(VARIABLES).index(v) for v in names]]
    start = np.clip(start, [b[0] for b in bounds], [b[1] for b in bounds])
    generations = [0]

    def callback(intermediate_result):
        generations[0] += 1
        if progress:
            progress(min(generations[0] / settings.iterations, 1.0) * 0.8)

    result = differential_evolution(lambda x: score(np.asarray(x).T, coarse), bounds, seed=settings.seed,
                                    popsize=settings.population, maxiter=settings.iterations, vectorized=True,
                                    updating="deferred", polish=False, x0=start, callback=callback, tol=1e-3)
    lower, upper = np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])
    span = np.where(upper > lower, upper - lower, 1.0)

    def refined(u):  # Nelder-Mead in the unit box
        x = lower + np.clip(u, 0.0, 1.0) * span
        return float(score(x[None], fine)[0])

    u0 = (result.x - lower) / span
    polished = minimize(refined, u0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * len(names),
                        options={"maxfev": 40 * len(names), "xatol": 1e-4, "fatol": 1e-6,
                                 "initial_simplex": _simplex(u0)})
    best_u = polished.x if polished.fun <= refined(u0) else u0
    best = problem.full_vectors((lower + np.clip(best_u, 0.0, 1.0) * span)[None])[0]
    if progress:
        progress(0.85)
    record = SearchRecord(settings.seed, names, settings.population * len(names), int(result.nit),
                          evaluations[0], _count(coarse), _count(fine), float(min(polished.fun, refined(u0))),
                          str(result.message))
    return Candidate.from_vector(best, problem.hexapod.geometry), record


def _count(grid):
    return 0 if grid is None else len(grid[0])


def _simplex(u0, size=0.03):
    """A small simplex about ``u0`` in the unit box (a local polish, not a new search)."""
    points = [np.array(u0, dtype=float)]
    for k in range(len(u0)):
        v = np.array(u0, dtype=float)
        v[k] = v[k] + size if v[k] + size <= 1.0 else v[k] - size
        points.append(v)
    return np.array(points)


# --- the proof: the library's analysis on a fine grid, and the Monte Carlo ------------------------


@dataclass(frozen=True)
class Assessment:
    """A design over one part of the workspace (``cone`` or ``passes``), by the library's route. SI units."""

    part: str
    poses: int
    fraction_within_budget: float
    fraction_within_budget_with_geometry: float
    worst_pointing_rad: float
    p95_pointing_rad: float
    worst_pointing_with_geometry_rad: float
    p95_pointing_with_geometry_rad: float
    max_condition: float
    length_min_m: float
    length_max_m: float
    max_base_joint_rad: float
    max_platform_joint_rad: float
    min_leg_clearance_m: float  # surface to surface
    min_platform_joint_height_m: float
    max_speed_m_s: float | None
    max_acceleration_m_s2: float | None
    coverage: float  # fraction of the passes' time inside the cone (1 for the cone)
    margins: dict  # limit -> signed SI margin
    relative_margins: dict
    violated: tuple  # hard limits violated
    maps: dict | None = None  # name -> (beta_steps, alpha_steps) over the cone grid
    tracks: tuple = ()  # (alpha, beta) of each pass stretch inside the cone


def _percentile(values, q):
    finite = np.where(np.isfinite(values), values, np.inf)
    return float(np.percentile(finite, q)) if len(finite) else math.nan


def assess(problem, candidate, grid=None, keep_maps=False):
    """Return ``{part: Assessment}`` of a design: the library's validation of every pose of the workspace.

    The cone part on ``grid`` (``(alpha_steps, beta_steps)`` over the whole circle, default the
    settings' ``verify_grid``) with :func:`tracker.hexapod.validate.validate_poses` (inverse kinematics,
    Jacobian, joints; the worst case of the actuator box exact over its vertices, and with the budget's
    geometry errors the zonotope's); the passes part on their commanded directions inside the
    design's cone, with leg speeds and accelerations by the plan's differences.
    """
    hexapod = replace(problem.hexapod, geometry=candidate.geometry)
    workspace = problem.workspace
    out = {}
    if workspace.cone:
        na, nb = grid or problem.settings.verify_grid
        alpha, beta = cone_grid(workspace.beta_max_rad, na, nb)
        v = validate_poses(hexapod, alpha, beta, with_geometry=True)
        maps = None
        if keep_maps:
            shape = (nb, na)
            maps = {"alpha_rad": alpha.reshape(shape), "beta_rad": beta.reshape(shape),
                    "pointing_rad": v.pointing_error_rad.reshape(shape),
                    "pointing_with_geometry_rad": v.pointing_error_with_geometry_rad.reshape(shape),
                    "condition": v.condition.reshape(shape),
                    "base_joint_rad": v.joints.base_angle_rad.max(axis=1).reshape(shape),
                    "platform_joint_rad": v.joints.platform_angle_rad.max(axis=1).reshape(shape)}
        out["cone"] = _assessment("cone", problem, candidate, v, None, None, 1.0, maps, ())
    if workspace.passes:
        stretches, coverage = pass_stretches(workspace.passes, candidate.mount.base_from_level(),
                                             workspace.beta_max_rad)
        if stretches:
            alpha = np.concatenate([a for s in stretches for a in (s.alpha_rad, s.edge_alpha_rad)])
            beta = np.concatenate([b for s in stretches for b in (s.beta_rad, s.edge_beta_rad)])
            segment = np.concatenate([m for k, s in enumerate(stretches)
                                      for m in (np.full(len(s.alpha_rad), k), np.full(len(s.edge_alpha_rad), -1))])
            step = np.concatenate([m for s in stretches
                                   for m in (np.full(len(s.alpha_rad), s.step_s), np.ones(len(s.edge_alpha_rad)))])
            v = validate_poses(hexapod, alpha, beta, with_geometry=True)
            speed, acceleration = _derivatives(v.length_m, segment, step)
            out["passes"] = _assessment("passes", problem, candidate, v, float(np.abs(speed).max()),
                                        float(np.abs(acceleration).max()), coverage, None,
                                        tuple((s.alpha_rad, s.beta_rad) for s in stretches))
        else:
            out["passes"] = None
    return out


def _assessment(part, problem, candidate, v, speed, acceleration, coverage, maps, tracks):
    limits = problem.hexapod.limits
    budget = problem.hexapod.budget.orientation_rad
    metrics = {
        "error": np.array([np.max(v.pointing_error_rad)]),
        "total": np.array([np.max(v.pointing_error_with_geometry_rad)]),
        "condition": np.array([np.max(v.condition)]), "length_min": np.array([v.length_m.min()]),
        "length_max": np.array([v.length_m.max()]), "base_angle": np.array([v.joints.base_angle_rad.max()]),
        "platform_angle": np.array([v.joints.platform_angle_rad.max()]),
        "nearest": np.array([v.joints.nearest_leg_m.min()]),
        "height": np.array([v.joints.platform_joint_height_m.min()]),
        "speed": np.array([np.nan if speed is None else speed]),
        "acceleration": np.array([np.nan if acceleration is None else acceleration]),
    }
    absolute, relative = margins(problem, candidate.vector()[None], metrics)
    absolute = {k: float(a[0]) for k, a in absolute.items()}
    relative = {k: float(a[0]) for k, a in relative.items()}
    violated = tuple(c for c in HARD if math.isfinite(absolute[c]) and absolute[c] < 0.0
                     or (c not in ("speed", "acceleration") and not math.isfinite(absolute[c])))
    return Assessment(
        part=part, poses=len(v.alpha_rad),
        fraction_within_budget=float(np.mean(v.pointing_error_rad <= budget)),
        fraction_within_budget_with_geometry=float(np.mean(v.pointing_error_with_geometry_rad <= budget)),
        worst_pointing_rad=float(np.max(v.pointing_error_rad)), p95_pointing_rad=_percentile(v.pointing_error_rad, 95),
        worst_pointing_with_geometry_rad=float(np.max(v.pointing_error_with_geometry_rad)),
        p95_pointing_with_geometry_rad=_percentile(v.pointing_error_with_geometry_rad, 95),
        max_condition=float(np.max(v.condition)), length_min_m=float(v.length_m.min()),
        length_max_m=float(v.length_m.max()), max_base_joint_rad=float(v.joints.base_angle_rad.max()),
        max_platform_joint_rad=float(v.joints.platform_angle_rad.max()),
        min_leg_clearance_m=float(v.joints.nearest_leg_m.min() - limits.leg_diameter_m),
        min_platform_joint_height_m=float(v.joints.platform_joint_height_m.min()),
        max_speed_m_s=speed, max_acceleration_m_s2=acceleration, coverage=coverage,
        margins=absolute, relative_margins=relative, violated=violated, maps=maps, tracks=tracks)


def binding(assessments, threshold=0.05):
    """Return the limits that bind a design: hard limits (and the goal) within ``threshold`` of their scale.

    When none is that close, the one with the smallest relative margin.
    """
    found = {}
    for a in assessments.values():
        if a is None:
            continue
        for name, value in a.relative_margins.items():
            if math.isnan(value):
                continue
            found[name] = min(found.get(name, math.inf), value)
    close = [name for name, value in sorted(found.items(), key=lambda item: item[1]) if value < threshold]
    return tuple(close) if close else tuple(sorted(found, key=found.get)[:1])


class _Layout:
    """Joints of perturbed geometries, one layout a pose, for the forward kinematics: ``(N, 6, 3)`` each."""

    def __init__(self, base, platform):
        self._base, self._platform = base, platform

    def base_joints_m(self):
        return self._base

    def platform_joints_m(self):
        return self._platform


@dataclass(frozen=True)
class MonteCarlo:
    """The exact kinematics against the first-order worst case, at random poses of the workspace."""

    with_geometry: bool
    poses: int
    draws: int  # per pose, the worst vertex of the linear analysis included
    max_error_rad: float  # the largest boresight error of the exact kinematics
    max_bound_rad: float  # the largest first-order worst case at those poses
    max_ratio: float  # max over draws of exact error / the pose's first-order worst case
    vertex_ratio_min: float  # exact / linear at the worst vertex of each pose: 1 up to second order
    vertex_ratio_max: float
    second_order_rad: float  # max |exact - linear| over the draws, the same errors
    second_order_scaling: float  # that difference at the worst vertices with errors x1 over x1/2: ~4 (second order)
    newton_iterations: int
    skipped_poses: int = 0  # near-singular poses (condition above the limit: no first-order bound) left out


def _random_poses(problem, candidate, count, rng):
    """Random poses of the workspace: uniform over the cone's solid angle; random samples of the passes."""
    parts = []
    workspace = problem.workspace
    n_passes = count // 2 if workspace.cone and workspace.passes else (0 if workspace.cone else count)
    if workspace.cone:
        m = count - n_passes
        alpha = rng.uniform(0.0, 2.0 * math.pi, m)
        beta = np.arccos(rng.uniform(math.cos(workspace.beta_max_rad), 1.0, m))
        parts.append((alpha, beta))
    if n_passes:
        stretches, _ = pass_stretches(workspace.passes, candidate.mount.base_from_level(), workspace.beta_max_rad)
        if stretches:
            alpha = np.concatenate([s.alpha_rad for s in stretches])
            beta = np.concatenate([s.beta_rad for s in stretches])
            pick = rng.integers(0, len(alpha), n_passes)
            parts.append((alpha[pick], beta[pick]))
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def monte_carlo(problem, candidate, with_geometry=False, seed=None, poses=None, draws=None):
    """Return the :class:`MonteCarlo` of a design: random errors through the exact IK and Newton FK.

    At ``poses`` random poses of the workspace, ``draws`` error draws each: the worst vertex of the
    linear analysis (:func:`tracker.hexapod.boresight.worst_vertex_signs`) and random errors uniform
    in the box (each actuator within +-tolerance; ``with_geometry``: R_B, R_p, every theta_i and eta_i
    within the budget's tolerance too). The commanded leg lengths are the nominal geometry's
    (:func:`~tracker.hexapod.kinematics.leg_lengths_m`); the legs reach them plus the actuator errors on
    the true (perturbed) joints; the true pose is their forward kinematics
    (:func:`~tracker.hexapod.kinematics.forward_kinematics`, Newton, seeded at the commanded pose); the
    error is the angle between the true and the commanded boresight. The exact errors must stay
    within the first-order worst case up to second order: ``max_ratio`` a hair above 1 at most, the
    vertex ratios 1 to second order, and the exact-minus-linear differences four times smaller when
    the errors are halved.
    """
    settings = problem.settings
    rng = np.random.default_rng(settings.seed if seed is None else seed)
    hexapod = replace(problem.hexapod, geometry=candidate.geometry)
    geometry = candidate.geometry
    alpha, beta = _random_poses(problem, candidate, poses or settings.monte_carlo_poses, rng)
    n = len(alpha)
    draws = draws or settings.monte_carlo_draws
    position = np.broadcast_to(np.asarray(geometry.home_position_m, dtype=float), (n, 3))
    budget = hexapod.budget if with_geometry else None
    generators, jac = pointing_generators(position, alpha, beta, hexapod.convention, geometry,
                                          hexapod.actuator_tolerance_m, budget)
    keep = condition_number(jac) <= hexapod.limits.condition_max  # near a singularity the linear bound means nothing
    skipped = int(np.sum(~keep))
    if not keep.any():
        nan = math.nan
        return MonteCarlo(with_geometry, 0, draws, nan, nan, nan, nan, nan, nan, nan, 0, skipped)
    alpha, beta, generators, position = alpha[keep], beta[keep], generators[keep], position[keep]
    n = len(alpha)
    k = generators.shape[2]
    bound = max_norm_over_box(generators)
    worst = worst_vertex_signs(generators)  # (n, k)
    signs = np.concatenate([worst[:, None, :], rng.uniform(-1.0, 1.0, (n, draws - 1, k))], axis=1)  # (n, d, k)

    def exact(scale):
        s = signs * scale
        tol = hexapod.budget.parameter_tolerances()
        delta = s[..., :6] * hexapod.actuator_tolerance_m  # (n, d, 6)
        theta = np.broadcast_to(geometry.theta_rad, s.shape[:2] + (6,))
        eta = np.broadcast_to(geometry.eta_rad, s.shape[:2] + (6,))
        r_b = np.full(s.shape[:2], geometry.base_radius_m)
        r_p = np.full(s.shape[:2], geometry.platform_radius_m)
        if with_geometry:
            r_b = r_b + s[..., 6] * tol[0, 3]
            r_p = r_p + s[..., 7] * tol[0, 4]
            theta = theta + s[..., 8:14] * tol[:, 5]
            eta = eta + s[..., 14:20] * tol[:, 6]
        base = np.stack([r_b[..., None] * np.cos(theta), r_b[..., None] * np.sin(theta), np.zeros_like(theta)], -1)
        local = np.stack([r_p[..., None] * np.cos(eta), r_p[..., None] * np.sin(eta), np.zeros_like(eta)], -1)
        q0 = rotation_matrix(alpha, beta, hexapod.convention)
        commanded = leg_lengths_m(position, q0, geometry)  # (n, 6): the controller's model
        flat = n * s.shape[1]
        target = (commanded[:, None, :] + delta).reshape(flat, 6)
        seed_r = np.repeat(position, s.shape[1], axis=0)
        seed_q = np.repeat(q0, s.shape[1], axis=0)
        solution = forward_kinematics(target, _Layout(base.reshape(flat, 6, 3), local.reshape(flat, 6, 3)), seed_r,
                                      seed_q, tolerance_m=1e-13, max_iterations=50)
        n_true = solution.rotation[:, :, 2]
        n_cmd = seed_q[:, :, 2]
        angle = np.arctan2(np.linalg.norm(np.cross(n_true, n_cmd), axis=1), np.einsum("ij,ij->i", n_true, n_cmd))
        linear = np.einsum("nak,ndk->and", generators, s)
        return angle.reshape(n, -1), np.hypot(linear[0], linear[1]), solution.iterations

    error, linear, iterations = exact(1.0)
    half_error, half_linear, _ = exact(0.5)
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex_ratio = error[:, 0] / linear[:, 0]
        diff_full = np.abs(error[:, 0] - linear[:, 0])
        diff_half = np.abs(half_error[:, 0] - half_linear[:, 0])
        scaling = float(np.sum(diff_full) / np.sum(diff_half)) if np.sum(diff_half) > 0 else math.nan
    return MonteCarlo(
        with_geometry=with_geometry, poses=n, draws=int(signs.shape[1]), max_error_rad=float(error.max()),
        max_bound_rad=float(bound.max()), max_ratio=float(np.max(error / bound[:, None])),
        vertex_ratio_min=float(vertex_ratio.min()), vertex_ratio_max=float(vertex_ratio.max()),
        second_order_rad=float(np.max(np.abs(error - linear))), second_order_scaling=scaling,
        newton_iterations=int(iterations), skipped_poses=skipped)


# --- the whole job --------------------------------------------------------------------------------


@dataclass(frozen=True)
class DesignResult:
    """What ``tracker design`` reports: the configured design beside the one found, and the proof."""

    problem: Problem
    configured: Candidate
    designed: Candidate
    configured_assessment: dict  # part -> Assessment
    designed_assessment: dict
    search: SearchRecord
    monte_carlo: tuple  # MonteCarlo (actuators), MonteCarlo (actuators and geometry)
    violated: tuple  # hard limits the design violates (any part), by the proof
    blocked: tuple  # (limit, SI margin, relative margin) of each violated limit, worst first
    binding: tuple
    goal_met: bool  # 100 % within budget with the geometric errors, everywhere in the workspace

    @property
    def feasible(self):
        return not self.violated


def run(problem, progress=None, keep_maps=False):
    """Search, then prove: return the :class:`DesignResult` (pure; deterministic for the settings' seed)."""
    designed, record = search(problem, progress)
    designed = designed.rounded(problem.searched)
    before = assess(problem, problem.configured, keep_maps=keep_maps)
    after = assess(problem, designed, keep_maps=keep_maps)
    if progress:
        progress(0.92)
    carlo = (monte_carlo(problem, designed, False), monte_carlo(problem, designed, True))
    violated, worst = [], {}
    for a in after.values():
        if a is None:
            continue
        for c in a.violated:
            if c not in violated:
                violated.append(c)
            worst[c] = min(worst.get(c, (math.inf, math.inf)), (a.relative_margins[c], a.margins[c]))
    blocked = tuple(sorted(((c, worst[c][1], worst[c][0]) for c in violated), key=lambda item: item[2]))
    parts = [a for a in after.values() if a is not None]
    goal = bool(parts) and all(a.fraction_within_budget_with_geometry == 1.0 for a in parts)
    if progress:
        progress(1.0)
    return DesignResult(problem=problem, configured=problem.configured, designed=designed,
                        configured_assessment=before, designed_assessment=after, search=record, monte_carlo=carlo,
                        violated=tuple(violated), blocked=blocked, binding=binding(after), goal_met=goal)
