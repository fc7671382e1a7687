"""The search: scipy's differential evolution over the searched variables on a coarse grid of the cone's
symmetry sector, each trial scored in stages as far as it can still win, then Nelder-Mead on a grid twice
as fine (see :mod:`tracker.hexapod.design`)."""

from dataclasses import dataclass, replace
import math

import numpy as np

from tracker.hexapod.design.evaluation import evaluate, objective
from tracker.hexapod.design.problem import Candidate
from tracker.hexapod.design.settings import MOUNT_VARIABLES, VARIABLES
from tracker.hexapod.design.workspace import cone_grid, symmetry_sector_rad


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

    targets = [None]  # the population's energies: what each trial must beat (scipy's deferred updating)
    bounded = _bounded_score(problem, coarse, thin, evaluations, targets)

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
        targets[0] = np.array(intermediate_result.population_energies, dtype=float)
        generations[0] += 1
        if progress:
            progress(min(generations[0] / settings.iterations, 1.0) * 0.8)

    result = differential_evolution(lambda x: bounded(np.asarray(x).T), bounds, seed=settings.seed,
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


def _bounded_score(problem, cone, thin, evaluations, targets):
    """The search's score of a population ``(P, k)``, each trial taken only as far as it can still win.

    The score cannot fall as poses are added (every margin is a minimum and every error a maximum over the
    poses, and the score grows as they worsen; a feasible design scores below 10.1, an infeasible one 100 or
    more): the score over some of the poses is a lower bound of the whole workspace's. With scipy's
    deferred updating a trial replaces its target only if its score is no higher (``trial <= target``),
    so a trial whose bound is already higher is rejected whatever its other poses hold. The poses come in
    stages, the likeliest to decide first: the cone grid's outer ring (beta_max: the longest and shortest
    legs, the largest joint angles and errors), the rest of the cone, the passes; after each, the trials
    whose bound exceeds their target stop there with the bound, the others go on, and the search takes the
    same steps as scoring every trial whole. ``targets[0]``: the population's energies, in trial order
    (after the first generation scipy's callback gives them; after the initial population, the same
    promotion of the best to the front). With a free mount (the coverage term) it is the whole score.
    """
    workspace = problem.workspace
    if any(v in problem.searched for v in MOUNT_VARIABLES):
        stages = [(problem, cone)]
    else:
        stages = []
        if cone is not None:
            ring = cone[1] == cone[1].max()
            cone_only = replace(problem, workspace=replace(workspace, passes=()))
            stages += [(cone_only, (cone[0][ring], cone[1][ring])), (cone_only, (cone[0][~ring], cone[1][~ring]))]
        if workspace.passes:
            stages.append((replace(problem, workspace=replace(workspace, cone=False)), None))
        stages = [(sub, grid) for sub, grid in stages if grid is None or len(grid[0])]

    def bounded(points):
        params = problem.full_vectors(points)
        evaluations[0] += len(params)
        first = targets[0] is None or len(targets[0]) != len(params)
        live = np.arange(len(params))
        metrics, score = None, np.empty(len(params))
        for k, (sub, grid) in enumerate(stages):
            part = evaluate(sub, params[live], grid, thin=thin)
            metrics = part if metrics is None else _merged(metrics, part, bool(sub.workspace.passes))
            score[live] = objective(problem, params[live], metrics)
            if k + 1 < len(stages) and not first:
                going = score[live] <= targets[0][live]
                live, metrics = live[going], {name: v[going] for name, v in metrics.items()}
                if not len(live):
                    break
        if targets[0] is None:  # scipy puts the initial population's best first before the first generation
            targets[0] = score.copy()
            best = int(np.argmin(targets[0]))
            targets[0][[0, best]] = targets[0][[best, 0]]
        return score

    return bounded


#: how the metrics of two sets of poses of the same designs combine (:func:`evaluate`'s keys)
_MAX = ("error", "total", "condition", "length_max", "base_angle", "platform_angle")
_MIN = ("length_min", "nearest", "height")


def _merged(before, part, along_passes):
    """The metrics of two sets of poses of the same designs together, as :func:`evaluate` of both gives them
    (the maxima and minima exactly, a NaN pose's NaN kept; the fractions weighted by the pose counts).
    ``along_passes``: ``part`` holds the passes (its coverage, speed and acceleration; the poses before it
    count as standing still, 0, when it has none)."""
    has = part["poses"] > 0
    out = {"poses": before["poses"] + part["poses"]}
    for k in _MAX:
        out[k] = np.where(has, np.maximum(before[k], part[k]), before[k])
    for k in _MIN:
        out[k] = np.where(has, np.minimum(before[k], part[k]), before[k])
    for k in ("fraction", "fraction_with_geometry"):
        with np.errstate(invalid="ignore"):
            out[k] = (before[k] * before["poses"] + np.where(has, part[k] * part["poses"], 0.0)) / out["poses"]
    out["coverage"] = part["coverage"] if along_passes else before["coverage"]
    for k in ("speed", "acceleration"):
        out[k] = np.where(has, np.maximum(part[k], 0.0), 0.0) if along_passes else before[k]
    return out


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
