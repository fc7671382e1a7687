"""Section 3.1 of the paper as an analysis: leg tolerances over the orientation domain.

Two analyses over ``alpha in [0, 2 pi)``, ``beta in [0, beta_max]`` at a fixed platform position:

- the paper's (always with the ``paper`` convention, as in the paper): for each leg the global
  minimum of the paper's number :func:`~tracker.envelopes.paper_leg_error_m`, by a dense grid and
  scipy refinement from the grid's local minima (which covers minima on the boundary and on the
  kinks of the absolute values, ERRATA 4: they are not critical points);
- the engineer's (in the selected convention): the maximum of the ``worst`` and ``rss`` envelopes
  per leg (the tolerance an actuator must really hold) and the forward question: for given actuator
  tolerances, the boresight error over the domain against the eq. (23) budget, and where the
  Jacobian is near-singular.

:func:`search` does the paper's general case: the extrema over ``(alpha, beta, x, y, z)``.
"""

from dataclasses import dataclass, replace
import math

import numpy as np

from tracker.hexapod.attitude import Convention
from tracker.hexapod.envelopes import envelopes_m, paper_leg_error_m
from tracker.hexapod.kinematics import condition_number
from tracker.hexapod.platform import Hexapod


@dataclass(frozen=True)
class Domain:
    """The orientation domain and its sampling grid (alpha excludes 2 pi, beta includes beta_max)."""

    beta_max_rad: float = 2.0 * math.pi / 9.0
    alpha_steps: int = 360
    beta_steps: int = 81

    def grid(self):
        """Return ``(alpha, beta)`` each of shape ``(beta_steps, alpha_steps)``."""
        alpha = np.linspace(0.0, 2.0 * math.pi, self.alpha_steps, endpoint=False)
        beta = np.linspace(0.0, self.beta_max_rad, self.beta_steps)
        return np.meshgrid(alpha, beta)


@dataclass(frozen=True)
class LegExtrema:
    """One extremum per leg: values ``(6,)`` in metres and where they are."""

    value_m: np.ndarray
    alpha_rad: np.ndarray
    beta_rad: np.ndarray
    position_m: np.ndarray  # (6, 3)


def _local_minima(values, limit):
    """Return flat indices of up to ``limit`` grid local minima of ``values`` ``(B, A)`` (alpha periodic)."""
    padded = np.pad(values, ((1, 1), (0, 0)), constant_values=np.inf)
    is_min = np.ones(values.shape, dtype=bool)
    for db in (-1, 0, 1):
        for da in (-1, 0, 1):
            if db == 0 and da == 0:
                continue
            neighbour = np.roll(padded, da, axis=1)[1 + db: 1 + db + values.shape[0]]
            is_min &= values <= neighbour
    flat = np.flatnonzero(is_min)
    order = np.argsort(values.ravel()[flat])
    picked = flat[order][:limit]
    if len(picked) == 0:
        picked = np.array([np.argmin(values)])
    return picked


def _best_refined(evaluate, points, values, starts, step, lower_box, upper_box, sign):
    """Return ``(value (6,), point (6, d))``: per leg the best of Nelder-Mead runs from its grid points.

    ``evaluate`` maps points ``(M, d)`` to ``(M, 6)``; ``values`` is ``sign * evaluate(points)``;
    ``starts[leg]`` the flat indices of that leg's starts. Each run stays within two grid steps of its
    start, clipped to the domain box, so it refines that point's neighbourhood (its boundary and kinks
    included: Nelder-Mead needs no derivative) and never loses the grid value. Every run of every leg
    goes in lockstep (:func:`tracker.hexapod.simplex.minimise`, scipy's algorithm step for step), one
    batched call of ``evaluate`` per stage.
    """
    from tracker.hexapod.simplex import minimise

    legs = np.concatenate([np.full(len(flat), leg) for leg, flat in enumerate(starts)])
    flats = np.concatenate([np.asarray(flat, dtype=np.intp) for flat in starts])
    x0 = points[flats]
    lower = np.maximum(x0 - 2 * step, lower_box)
    upper = np.minimum(x0 + 2 * step, upper_box)

    def objective(x, runs):
        return sign * evaluate(x)[np.arange(len(runs)), legs[runs]]

    x, value = minimise(objective, x0, lower, upper, xatol=1e-9, fatol=1e-15, maxiter=4000)
    grid = values[flats, legs]
    keep = grid <= value
    x[keep], value[keep] = x0[keep], grid[keep]
    best_value, best_x = np.full(6, np.inf), np.full((6, points.shape[1]), np.nan)
    for run in range(len(legs)):  # in start order, the first of equal values, as one run after another would
        if value[run] < best_value[legs[run]]:
            best_value[legs[run]], best_x[legs[run]] = value[run], x[run]
    return best_value, best_x


def _extrema_over_grid(evaluate, domain, sign, candidates=6):
    """Return ``(values, alpha, beta)``, each ``(6,)``: ``sign * evaluate`` minimised over the domain per leg.

    ``evaluate(alpha, beta)`` takes ``(M,)`` arrays and returns ``(M, 6)`` metres. ``sign=+1`` finds
    minima, ``-1`` maxima. Refined from the grid's best local minima of each leg (alpha periodic).
    """
    alpha, beta = domain.grid()
    points = np.stack([alpha.ravel(), beta.ravel()], -1)

    def at(x):
        return evaluate(x[:, 0], x[:, 1])

    values = sign * at(points)
    step = np.array([2.0 * math.pi / domain.alpha_steps, domain.beta_max_rad / max(domain.beta_steps - 1, 1)])
    lower_box, upper_box = np.array([-np.inf, 0.0]), np.array([np.inf, domain.beta_max_rad])
    starts = [_local_minima(values[:, leg].reshape(alpha.shape), candidates) for leg in range(6)]
    value, x = _best_refined(at, points, values, starts, step, lower_box, upper_box, sign)
    return value * sign, x[:, 0] % (2.0 * math.pi), x[:, 1]


def paper_minima(position_m, geometry, budget, domain):
    """Return the global minimum of the paper's dc_i per leg over the domain (paper convention)."""

    def evaluate(alpha, beta):
        return paper_leg_error_m(position_m, alpha, beta, geometry, budget, Convention.PAPER)

    value, alpha, beta = _extrema_over_grid(evaluate, domain, +1.0)
    return LegExtrema(value, alpha, beta, np.tile(position_m, (6, 1)))


def envelope_maxima(position_m, geometry, budget, domain, convention):
    """Return the maxima of the ``worst`` and ``rss`` envelopes per leg over the domain."""

    def worst(alpha, beta):
        return envelopes_m(position_m, alpha, beta, convention, geometry, budget)[1]

    def rss(alpha, beta):
        return envelopes_m(position_m, alpha, beta, convention, geometry, budget)[2]

    out = []
    for evaluate in (worst, rss):
        value, alpha, beta = _extrema_over_grid(evaluate, domain, -1.0)
        out.append(LegExtrema(value, alpha, beta, np.tile(position_m, (6, 1))))
    return tuple(out)


@dataclass(frozen=True)
class PointingAnalysis:
    """The forward analysis for one actuator tolerance, over the domain grid."""

    actuator_tolerance_m: float
    budget_rad: float
    fraction_within_budget: float
    fraction_within_budget_with_geometry: float
    worst_pointing_rad: float
    worst_alpha_rad: float
    worst_beta_rad: float
    worst_pointing_with_geometry_rad: float
    worst_with_geometry_alpha_rad: float
    worst_with_geometry_beta_rad: float
    pointing_map_rad: np.ndarray  # (beta_steps, alpha_steps), actuators only
    pointing_map_with_geometry_rad: np.ndarray


def pointing_analyses(position_m, geometry, budget, domain, convention, actuator_tolerances_m):
    """Return one :class:`PointingAnalysis` per actuator tolerance (metres), a tuple.

    The generators of every pose are built once, for a unit actuator tolerance, and scaled per tolerance:
    the same numbers as :func:`~tracker.hexapod.boresight.worst_pointing_error_rad` at each tolerance (its
    actuator generators are the boresight rows times the tolerance, and times 1.0 is exact).
    """
    from tracker.hexapod.boresight import max_norm_over_box, pointing_generators

    alpha, beta = domain.grid()
    a, b = alpha.ravel(), beta.ravel()
    alone = np.empty((len(actuator_tolerances_m), len(a)))
    total = np.empty_like(alone)
    # with the 14 geometry errors the zonotope temporaries are (N, 20, 20): work in blocks
    for k in range(0, len(a), 4096):
        unit, _ = pointing_generators(position_m, a[k:k + 4096], b[k:k + 4096], convention, geometry, 1.0, budget)
        for i, tolerance in enumerate(actuator_tolerances_m):
            generators = unit.copy()
            generators[:, :, :6] *= tolerance
            alone[i, k:k + 4096] = max_norm_over_box(np.ascontiguousarray(generators[:, :, :6]))
            total[i, k:k + 4096] = max_norm_over_box(generators)
    out = []
    for tolerance, alone_rad, total_rad in zip(actuator_tolerances_m, alone, total):
        i, j = int(np.argmax(alone_rad)), int(np.argmax(total_rad))
        out.append(PointingAnalysis(
            actuator_tolerance_m=tolerance,
            budget_rad=budget.orientation_rad,
            fraction_within_budget=float(np.mean(alone_rad <= budget.orientation_rad)),
            fraction_within_budget_with_geometry=float(np.mean(total_rad <= budget.orientation_rad)),
            worst_pointing_rad=float(alone_rad[i]),
            worst_alpha_rad=float(a[i]),
            worst_beta_rad=float(b[i]),
            worst_pointing_with_geometry_rad=float(total_rad[j]),
            worst_with_geometry_alpha_rad=float(a[j]),
            worst_with_geometry_beta_rad=float(b[j]),
            pointing_map_rad=alone_rad.reshape(alpha.shape),
            pointing_map_with_geometry_rad=total_rad.reshape(alpha.shape),
        ))
    return tuple(out)


@dataclass(frozen=True)
class Conditioning:
    """The Jacobian's condition number over the domain grid."""

    threshold: float
    max_condition: float
    max_alpha_rad: float
    max_beta_rad: float
    fraction_above_threshold: float
    condition_map: np.ndarray  # (beta_steps, alpha_steps)


def conditioning(position_m, geometry, domain, convention, threshold):
    """Return the :class:`Conditioning` of the Jacobian over the domain grid."""
    from tracker.hexapod.attitude import rotation_matrix
    from tracker.hexapod.kinematics import jacobian

    alpha, beta = domain.grid()
    a, b = alpha.ravel(), beta.ravel()
    position = np.broadcast_to(np.asarray(position_m, dtype=float), (len(a), 3))
    cond = condition_number(jacobian(position, rotation_matrix(a, b, convention), geometry))
    i = int(np.argmax(cond))
    return Conditioning(threshold, float(cond[i]), float(a[i]), float(b[i]), float(np.mean(cond > threshold)),
                        cond.reshape(alpha.shape))


@dataclass(frozen=True)
class LimitsAnalysis:
    """The static limits over the domain grid (:func:`tracker.hexapod.validate.validate_poses`), SI units.

    Maps ``(beta_steps, alpha_steps)``; ``fractions`` of the domain where each limit is violated, by name
    (``stroke``, ``base_joint``, ``platform_joint``, ``leg_clearance``, ``base_clearance``, ``condition``,
    ``pointing``); ``worst`` the extreme of each with where it is: ``(value, alpha, beta)``.
    """

    length_min_m: float
    length_max_m: float
    fractions: dict
    worst: dict  # name -> (value SI, alpha_rad, beta_rad)
    base_joint_map_rad: np.ndarray
    platform_joint_map_rad: np.ndarray
    leg_clearance_map_m: np.ndarray
    flags_map: np.ndarray  # int: every Violation bit of the pose and its legs
    base_joint_max_rad: float = math.nan  # the cone limits, for the maps' contours
    platform_joint_max_rad: float = math.nan

    @property
    def violated(self):
        """The limits violated somewhere in the domain, in the order of ``fractions``."""
        return tuple(name for name, fraction in self.fractions.items() if fraction > 0.0)


def limits_analysis(hexapod, position_m, domain):
    """Return the :class:`LimitsAnalysis` of a hexapod at a platform position over the domain grid."""
    from tracker.hexapod.validate import MARGINS, validate_poses

    alpha, beta = domain.grid()
    a, b = alpha.ravel(), beta.ravel()
    v = validate_poses(hexapod, a, b, position_m)
    flags = v.flags()
    fractions = {name: float(np.mean((flags & int(flag)) != 0)) for name, (_, _, flag) in MARGINS.items()
                 if name != "tilt"}
    per_pose = {
        "base_joint": (v.joints.base_angle_rad.max(axis=1), np.argmax),
        "platform_joint": (v.joints.platform_angle_rad.max(axis=1), np.argmax),
        "leg_clearance": (v.joints.leg_clearance_m(hexapod.limits.leg_diameter_m).min(axis=1), np.argmin),
        "base_clearance": (v.joints.platform_joint_height_m.min(axis=1), np.argmin),
        "length_min": (v.length_m.min(axis=1), np.argmin),
        "length_max": (v.length_m.max(axis=1), np.argmax),
    }
    worst = {}
    for name, (values, pick) in per_pose.items():
        i = int(pick(values))
        worst[name] = (float(values[i]), float(a[i]), float(b[i]))
    return LimitsAnalysis(
        length_min_m=worst["length_min"][0], length_max_m=worst["length_max"][0], fractions=fractions, worst=worst,
        base_joint_map_rad=per_pose["base_joint"][0].reshape(alpha.shape),
        platform_joint_map_rad=per_pose["platform_joint"][0].reshape(alpha.shape),
        leg_clearance_map_m=per_pose["leg_clearance"][0].reshape(alpha.shape), flags_map=flags.reshape(alpha.shape),
        base_joint_max_rad=hexapod.limits.base_joint_max_rad,
        platform_joint_max_rad=hexapod.limits.platform_joint_max_rad)


def security_factor(tolerance_m, required_m):
    """Return the paper's security factor ``(required - tolerance) / required`` (Section 3.1).

    With Table 2's dc_5 = 0.186 mm: 0.15 mm -> 19.35 %, 0.10 mm -> 46.24 %.

    >>> round(100 * security_factor(0.15e-3, 0.186e-3), 2), round(100 * security_factor(0.10e-3, 0.186e-3), 2)
    (19.35, 46.24)
    """
    return (required_m - tolerance_m) / required_m


@dataclass(frozen=True)
class SearchRanges:
    """Box of the general case (paper Section 4): alpha, beta over the domain and x, y, z ranges (m)."""

    x_m: tuple
    y_m: tuple
    z_m: tuple
    steps: tuple = (72, 9, 5, 5, 5)  # grid points along alpha, beta, x, y, z
    starts: int = 4  # Nelder-Mead runs per leg, from the best grid points


def search(geometry, budget, domain, ranges, convention):
    """Return ``(paper_min, worst_max)`` :class:`LegExtrema` over ``(alpha, beta, x, y, z)``.

    A grid over the five-dimensional box, then Nelder-Mead from the best grid points of each leg.
    The paper's number uses the paper convention; the ``worst`` envelope the selected one.
    """
    na, nb, nx, ny, nz = ranges.steps
    axes = [
        np.linspace(0.0, 2.0 * math.pi, na, endpoint=False),
        np.linspace(0.0, domain.beta_max_rad, nb),
        np.linspace(*ranges.x_m, nx),
        np.linspace(*ranges.y_m, ny),
        np.linspace(*ranges.z_m, nz),
    ]
    mesh = [m.ravel() for m in np.meshgrid(*axes, indexing="ij")]
    points = np.stack(mesh, -1)
    lower_box = np.array([-np.inf, 0.0, ranges.x_m[0], ranges.y_m[0], ranges.z_m[0]])
    upper_box = np.array([np.inf, domain.beta_max_rad, ranges.x_m[1], ranges.y_m[1], ranges.z_m[1]])
    step = np.array([(a[1] - a[0]) if len(a) > 1 else 0.0 for a in axes])

    def paper(x):
        return paper_leg_error_m(x[:, 2:5], x[:, 0], x[:, 1], geometry, budget, Convention.PAPER)

    def worst(x):
        return envelopes_m(x[:, 2:5], x[:, 0], x[:, 1], convention, geometry, budget)[1]

    results = []
    for evaluate, sign in ((paper, 1.0), (worst, -1.0)):
        values = sign * evaluate(points)
        starts = [np.argsort(values[:, leg])[:ranges.starts] for leg in range(6)]
        best, where = _best_refined(evaluate, points, values, starts, step, lower_box, upper_box, sign)
        value_out = best * sign
        where[:, 0] %= 2.0 * math.pi
        results.append(LegExtrema(value_out, where[:, 0], where[:, 1], where[:, 2:5]))
    return tuple(results)


@dataclass(frozen=True)
class ToleranceReport:
    """Everything ``tracker tolerances`` reports, SI units."""

    convention: Convention
    position_m: tuple
    domain: Domain
    orientation_budget_rad: float
    paper_min: LegExtrema
    worst_max: LegExtrema
    rss_max: LegExtrema
    pointing: tuple  # of PointingAnalysis, one per actuator tolerance
    conditioning: Conditioning
    paper_map_m: np.ndarray  # (beta_steps, alpha_steps, 6): Figure 7
    search: tuple | None = None  # (paper_min, worst_max) over the 5-D box, when asked
    limits: LimitsAnalysis | None = None  # the static limits over the domain, when the limits are given


def analyse(geometry, budget, domain, convention, position_m, actuator_tolerances_m, condition_max,
            ranges=None, limits=None, actuator_tolerance_m=None):
    """Return the :class:`ToleranceReport` of Section 3.1 for one platform position.

    With ``limits`` (:class:`~tracker.hexapod.limits.Limits`), also the static limits over the domain:
    stroke, joint cones, collisions, base clearance, conditioning and the pointing budget of the
    configured ``actuator_tolerance_m`` (default: the first of ``actuator_tolerances_m``).
    """
    convention = Convention(convention)
    position = tuple(float(v) for v in position_m)
    alpha, beta = domain.grid()
    paper_map = paper_leg_error_m(position, alpha.ravel(), beta.ravel(), geometry, budget,
                                  Convention.PAPER).reshape(alpha.shape + (6,))
    worst, rss = envelope_maxima(position, geometry, budget, domain, convention)
    return ToleranceReport(
        convention=convention,
        position_m=position,
        domain=domain,
        orientation_budget_rad=budget.orientation_rad,
        paper_min=paper_minima(position, geometry, budget, domain),
        worst_max=worst,
        rss_max=rss,
        pointing=pointing_analyses(position, geometry, budget, domain, convention, actuator_tolerances_m),
        conditioning=conditioning(position, geometry, domain, convention, condition_max),
        paper_map_m=paper_map,
        search=None if ranges is None else search(geometry, budget, domain, ranges, convention),
        limits=None if limits is None else limits_analysis(
            Hexapod(geometry, convention, budget, actuator_tolerance_m or actuator_tolerances_m[0],
                    replace(limits, condition_max=condition_max)), position, domain),
    )
