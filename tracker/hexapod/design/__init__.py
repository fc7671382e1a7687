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
configured geometry; then Nelder-Mead on a grid twice as fine. Each trial is scored in stages (the
cone grid's outer ring, the rest of the grid, the passes) and stops once its score over the poses so far,
a lower bound of the whole score, exceeds the score of the design it would replace: the search takes
the same steps as scoring every trial whole (~85 % of the trials stop after the ring or the cone).

**Proof**, independent of the search's code: :func:`assess` (the library's pose validation and
forward analysis, :func:`tracker.hexapod.boresight.max_norm_over_box`: exact over the actuator box's
vertices) on a grid finer than the search's, over the whole circle, and over every sample of the
passes with their exact entry and exit; and :func:`monte_carlo` (random actuator errors, and
geometric errors, through the exact inverse kinematics and Newton forward kinematics).

Pure: no I/O, no printing; deterministic for a seed.

The package, along its seams: :mod:`~tracker.hexapod.design.settings` (variables, limits, the
``[design]`` table), :mod:`~tracker.hexapod.design.workspace` (the cone, passes, stretches),
:mod:`~tracker.hexapod.design.problem` (candidates and what to design for),
:mod:`~tracker.hexapod.design.evaluation` (the search's batched route, margins, objective),
:mod:`~tracker.hexapod.design.search`, :mod:`~tracker.hexapod.design.proof`,
:mod:`~tracker.hexapod.design.montecarlo` and :mod:`~tracker.hexapod.design.job` (search, then prove).
Every public name is importable from here.
"""

from tracker.hexapod.design.evaluation import evaluate, margins, objective, zonotope_max_norm
from tracker.hexapod.design.job import DesignResult, run
from tracker.hexapod.design.montecarlo import MonteCarlo, monte_carlo
from tracker.hexapod.design.problem import Candidate, Mount, Problem
from tracker.hexapod.design.proof import Assessment, assess, binding
from tracker.hexapod.design.search import SearchRecord, search
from tracker.hexapod.design.settings import (
    CHUNK_POSES,
    DEG,
    GEOMETRY_VARIABLES,
    GOAL,
    HARD,
    MARGIN_UNITS,
    MM,
    MOUNT_VARIABLES,
    VARIABLES,
    DesignSettings,
)
from tracker.hexapod.design.workspace import (
    PassDirections,
    Stretch,
    Workspace,
    cone_grid,
    pass_stretches,
    symmetry_sector_rad,
)

__all__ = [
    "CHUNK_POSES", "DEG", "GEOMETRY_VARIABLES", "GOAL", "HARD", "MARGIN_UNITS", "MM", "MOUNT_VARIABLES", "VARIABLES",
    "Assessment", "Candidate", "DesignResult", "DesignSettings", "MonteCarlo", "Mount", "PassDirections", "Problem",
    "SearchRecord", "Stretch", "Workspace", "assess", "binding", "cone_grid", "evaluate", "margins", "monte_carlo",
    "objective", "pass_stretches", "run", "search", "symmetry_sector_rad", "zonotope_max_norm",
]
