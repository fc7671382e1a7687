"""Forward error analysis: how far the boresight turns for given leg-length and geometry errors.

The engineer's question (ERRATA 9). To first order a pose error ``dtwist = (dr, domega)`` satisfies
``J dtwist = dc - G dg`` (``J``: :func:`~tracker.kinematics.jacobian`; ``G = dc/dg`` for the geometry
``g = (R_B, R_p, theta_1..6, eta_1..6)``), and the boresight ``n`` turns by ``|domega x n|``: the part
of ``domega`` across ``n``. Over a box of errors (each error anywhere in +-its tolerance) the largest
turn is the farthest vertex of a planar zonotope, found exactly by :func:`max_norm_over_box`.
"""

import numpy as np

from tracker.hexapod.attitude import rotation_matrix
from tracker.hexapod.envelopes import sensitivities
from tracker.hexapod.kinematics import jacobian
from tracker.linalg import perpendicular_basis


def _signs(k):
    """The ``2^(k-1)`` sign vectors with ``s_0 = +1``, shape ``(k, 2^(k-1))`` (``-s`` gives the same norm)."""
    patterns = (np.arange(2 ** (k - 1))[:, None] >> np.arange(k - 1)[None, :]) & 1
    return np.concatenate([np.ones((1, 2 ** (k - 1))), 1.0 - 2.0 * patterns.T], axis=0)


def max_norm_over_box(generators):
    """Return ``max |sum_j s_j g_j|`` over ``s in [-1, 1]^k`` for planar generators ``(N, 2, k)``.

    The maximum of a convex function on a box is at a vertex. For ``k <= 8`` every vertex is
    evaluated (one matrix product, the fastest way for the six legs); beyond, the image of the box is
    a zonotope whose vertices are ``sum_j sign(g_j . u) g_j`` for directions ``u`` just either side
    of the normals of the generators, so ``2k`` candidates suffice instead of ``2^k``.
    """
    g = np.asarray(generators, dtype=float)
    if g.shape[2] <= 8:
        vertices = g @ _signs(g.shape[2])  # (N, 2, 2^(k-1))
        return np.max(np.hypot(vertices[:, 0], vertices[:, 1]), axis=1)
    normals = np.stack([-g[:, 1, :], g[:, 0, :]], axis=1)  # (N, 2, k): normal of generator j
    side = np.einsum("nal,naj->njl", g, normals)  # (N, j, l): g_l . normal_j
    along = np.einsum("nal,naj->njl", g, g)  # g_l . g_j, decides generators parallel to g_j
    signs = np.sign(side)
    signs = np.where(signs == 0.0, np.sign(along), signs)
    k = g.shape[2]
    best = np.zeros(len(g))
    for chosen in (1.0, -1.0):
        s = signs.copy()
        s[:, np.arange(k), np.arange(k)] = chosen
        # parallel generators follow the chosen sign of generator j
        s = np.where((np.sign(side) == 0.0) & ~np.eye(k, dtype=bool), chosen * np.sign(along), s)
        vertices = np.einsum("njl,nal->nja", s, g)
        best = np.maximum(best, np.max(np.hypot(vertices[..., 0], vertices[..., 1]), axis=1))
    return best


def worst_vertex_signs(generators):
    """Return the signs ``(N, k)`` of the box vertex whose image is farthest: ``|g @ s| = max_norm_over_box(g)``.

    The same candidate vertices as :func:`max_norm_over_box` (all of them for ``k <= 8``), keeping the
    argument of the maximum: the error pattern the first-order analysis calls the worst, which the
    Monte Carlo of the exact kinematics replays.
    """
    g = np.asarray(generators, dtype=float)
    n, _, k = g.shape
    if k <= 8:
        signs = _signs(k)  # (k, 2^(k-1))
        vertices = g @ signs
        best = np.argmax(np.hypot(vertices[:, 0], vertices[:, 1]), axis=1)
        return signs[:, best].T.copy()
    normals = np.stack([-g[:, 1, :], g[:, 0, :]], axis=1)
    side = np.einsum("nal,naj->njl", g, normals)
    along = np.einsum("nal,naj->njl", g, g)
    signs = np.sign(side)
    signs = np.where(signs == 0.0, np.sign(along), signs)
    best_norm, best_signs = np.full(n, -1.0), np.zeros((n, k))
    rows = np.arange(n)
    for chosen in (1.0, -1.0):
        s = signs.copy()
        s[:, np.arange(k), np.arange(k)] = chosen
        s = np.where((np.sign(side) == 0.0) & ~np.eye(k, dtype=bool), chosen * np.sign(along), s)
        vertices = np.einsum("njl,nal->nja", s, g)
        norms = np.hypot(vertices[..., 0], vertices[..., 1])
        j = np.argmax(norms, axis=1)
        better = norms[rows, j] > best_norm
        best_norm = np.where(better, norms[rows, j], best_norm)
        best_signs = np.where(better[:, None], s[rows, j], best_signs)
    return np.where(best_signs == 0.0, 1.0, best_signs)  # a zero generator: either sign, a vertex all the same


def boresight_rows(jac, boresight):
    """Return ``(N, 2, 6)``: how leg-length errors turn the boresight, in the plane across it.

    The rows of ``J^-1`` that give ``domega``, projected on two unit vectors normal to the boresight
    (``|domega x n|`` is the length of that projection). Infinite at a singular pose.
    """
    e1, e2 = perpendicular_basis(boresight)
    with np.errstate(all="ignore"):
        return np.stack([e1, e2], axis=1) @ inverse_or_inf(jac)[:, 3:6, :]


def inverse_or_inf(jac):
    """Return the inverses of Jacobians ``(N, 6, 6)``; an exactly singular one (LAPACK's zero pivot) is all inf."""
    with np.errstate(all="ignore"):
        try:
            return np.linalg.inv(jac)
        except np.linalg.LinAlgError:  # rare: a pose exactly on a singularity, e.g. on a grid's symmetry line
            out = np.full(np.shape(jac), np.inf)
            for k, matrix in enumerate(jac):
                try:
                    out[k] = np.linalg.inv(matrix)
                except np.linalg.LinAlgError:
                    pass
            return out


def actuator_pointing_error_rad(jac, boresight, actuator_tolerance_m):
    """Return the worst boresight error ``(N,)`` when each leg is anywhere within +-the tolerance.

    Infinite (not NaN) where the pose is singular.
    """
    error = max_norm_over_box(boresight_rows(jac, boresight) * actuator_tolerance_m)
    return np.where(np.isfinite(error), error, np.inf)


def geometry_generators(sensitivity, across, budget):
    """Return the 14 planar generators ``(N, 2, 14)`` of the boresight error of the geometric errors, rad.

    ``sensitivity`` ``(N, 6, 9)`` (:func:`~tracker.hexapod.envelopes.sensitivities`), ``across`` ``(N, 2, 6)``
    (:func:`boresight_rows`): ``-across @ G`` with ``G = dc/dg`` ``(N, 6 legs, 14)`` scaled by the
    tolerances of ``(R_B, R_p, theta_1..6, eta_1..6)`` (each theta_i and eta_i moves its own leg only).
    """
    tol = budget.parameter_tolerances()
    g = np.zeros((len(sensitivity), 6, 14))
    g[:, :, 0] = sensitivity[..., 3] * tol[:, 3]
    g[:, :, 1] = sensitivity[..., 4] * tol[:, 4]
    legs = np.arange(6)
    g[:, legs, 2 + legs] = sensitivity[..., 5] * tol[:, 5]
    g[:, legs, 8 + legs] = sensitivity[..., 6] * tol[:, 6]
    return -np.einsum("nal,nlk->nak", across, g)


def pointing_generators(position_m, alpha_rad, beta_rad, convention, geometry, actuator_tolerance_m,
                        budget=None):
    """Return the planar generators ``(N, 2, k)`` of the boresight error, radians.

    ``k = 6`` (each leg's length error within +-``actuator_tolerance_m``) or, with ``budget``, ``6 + 14``
    (plus ``R_B, R_p``, the six ``theta_i`` and the six ``eta_i`` of the budget).
    Also returns the Jacobians ``(N, 6, 6)``.
    """
    alpha = np.atleast_1d(np.asarray(alpha_rad, dtype=float))
    beta = np.atleast_1d(np.asarray(beta_rad, dtype=float))
    position = np.broadcast_to(np.asarray(position_m, dtype=float), alpha.shape + (3,))
    q = rotation_matrix(alpha, beta, convention)
    jac = jacobian(position, q, geometry)
    across = boresight_rows(jac, q[..., :, 2])
    generators = across * actuator_tolerance_m
    if budget is not None:
        sens, _ = sensitivities(position, alpha, beta, convention, geometry)
        generators = np.concatenate([generators, geometry_generators(sens, across, budget)], axis=2)
    return generators, jac


def worst_pointing_error_rad(position_m, alpha_rad, beta_rad, convention, geometry, actuator_tolerance_m,
                             budget=None):
    """Return the first-order worst boresight error ``(N,)`` in radians, and the Jacobians.

    Every leg's length error anywhere within +-``actuator_tolerance_m`` (and, with ``budget``, the
    geometry errors of the budget too), the worst combination of those.
    """
    generators, jac = pointing_generators(position_m, alpha_rad, beta_rad, convention, geometry,
                                          actuator_tolerance_m, budget)
    return max_norm_over_box(generators), jac
