"""The fit: nonlinear least squares in scaled parameters with the drawing as a prior, and what it tells.

Minimises ``|r(theta)|^2 + |x|^2`` over the scaled parameters ``x`` (``theta = theta_0 + L x``,
:class:`~tracker.calibrate.model.PlatformModel`): ``r`` the measurements' residuals, each component
divided by its 1 sigma, and ``x`` the prior's (the drawing with the build tolerances), so that what the
measurements cannot see stays at the drawing. :func:`scipy.optimize.least_squares` (trust region, the
analytic Jacobian of :mod:`tracker.calibrate.predict`). With ``robust``, a first solve with the
``soft_l1`` loss finds the rows whose residual is beyond ``outlier_sigma`` (their chi-square beyond the
two-sided Gaussian tail of that many sigma), which are named and left out of a second, plain solve.

The posterior covariance is the Gauss-Newton one at the solution, ``L (A^T A + I)^-1 L^T`` with ``A`` the
scaled Jacobian of the residuals. Identifiability: the singular values of ``A`` (1 = as much as the
drawing knows; 100 = the data know that combination 100 times better), its condition number among the
combinations the data see, and for named motions of the platform (:func:`motions`) the fraction of the
prior's variance the data remove: 0 is a motion the measurements cannot see.
"""

from dataclasses import dataclass
import math
import time

import numpy as np

from tracker.calibrate.predict import pose_model, pose_residual_terms, pose_whitening, sighting_model
from tracker.hexapod.identification import (
    BORESIGHT_SLICE,
    MOUNT_SLICE,
    N_GEOMETRIC,
    PARAMETERS,
    ROLL_INDEX,
    boresight_angle_axes,
)
from tracker.hexapod.kinematics import jacobian_from_legs

K = len(PARAMETERS)
ARCSEC = math.pi / 180.0 / 3600.0


class PoseProblem:
    """Laser-tracker poses as residuals: the implied pose error over the tracker's sigma, 6 per row
    (:func:`~tracker.calibrate.predict.pose_model`: linearised on the platform assessed, not on the drawing)."""

    dimension = 6

    def __init__(self, model, rows):
        self.model, self.rows = model, rows
        pose_whitening(model, rows.position_m, rows.rotation)  # a pose singular on the drawing: an error up front
        self.sigma = np.concatenate([np.repeat(rows.sigma_m[:, None], 3, 1), np.repeat(rows.sigma_rad[:, None], 3, 1)],
                                    axis=1)  # (N, 6)

    def residuals(self, theta, keep=None):
        rows = self.rows
        k = slice(None) if keep is None else keep
        error, jac = pose_model(self.model, theta, rows.lengths_m[k], rows.position_m[k], rows.rotation[k])
        return error / self.sigma[k], jac / self.sigma[k][..., None]

    def physical(self, normalized, keep=None):
        """Per row: ``{"position_mm": |dr|, "rotation_urad": |dw|}`` of normalized residuals ``(N, 6)``."""
        e = normalized * self.sigma[slice(None) if keep is None else keep]
        return {"position_mm": np.linalg.norm(e[:, :3], axis=1) * 1e3, "rotation_urad": np.linalg.norm(e[:, 3:], axis=1)
                * 1e6}


class SightingProblem:
    """Sightings as residuals: ``(measured - predicted) / sigma`` of dx and dy, 2 per row.

    ``target_enu`` ``(N, 3)`` the apparent directions; ``sigma_rad`` ``(N,)`` the 1 sigma of each offset
    (the camera's, with a satellite's orbit term added in quadrature by the caller).
    """

    dimension = 2

    def __init__(self, model, rows, target_enu, sigma_rad):
        self.model, self.rows = model, rows
        self.target = np.asarray(target_enu, dtype=float)
        self.sigma = np.asarray(sigma_rad, dtype=float)
        self.solution = None

    def residuals(self, theta, keep=None):
        k = slice(None) if keep is None else keep
        seed = None if self.solution is None or keep is not None else self.solution
        predicted, jac, solution = sighting_model(self.model, theta, self.rows.lengths_m[k], self.target[k], seed)
        if keep is None:
            self.solution = solution
        sigma = self.sigma[k][:, None]
        return (self.rows.offset_rad[k] - predicted) / sigma, -jac / sigma[..., None]

    def physical(self, normalized, keep=None):
        """Per row: ``{"offset_arcsec": |(ddx, ddy)|}``."""
        e = normalized * self.sigma[slice(None) if keep is None else keep][:, None]
        return {"offset_arcsec": np.linalg.norm(e, axis=1) / ARCSEC}


@dataclass(frozen=True)
class Fit:
    """What a fit found (SI), and how well the data determine it."""

    theta: np.ndarray  # (48,)
    covariance: np.ndarray  # (48, 48) posterior
    residual_before: np.ndarray  # (N, d) normalized, at the drawing
    residual_after: np.ndarray  # (N, d) normalized, at the solution (rejected rows too)
    used: np.ndarray  # (N,) bool: rows in the final solve
    singular_values: np.ndarray  # (48,) of the scaled Jacobian of the used rows, descending
    condition: float  # of the combinations seen (singular values >= 1)
    seen: int  # how many combinations the data know better than the drawing (singular value >= 1)
    motions: list  # (name, fraction of its prior variance removed)
    evaluations: int
    seconds: float

    @property
    def rejected(self):
        return np.flatnonzero(~self.used)


def _chi2_threshold(dimension, sigma):
    """The chi-square of ``dimension`` components beyond which a row is an outlier at ``sigma`` (two-sided)."""
    from scipy.stats import chi2, norm

    return float(chi2.isf(2.0 * norm.sf(sigma), dimension))


def _solve(problem, model, keep, loss, f_scale, x0):
    from scipy.optimize import least_squares

    cache = {}

    def evaluate(x):
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            r, j = problem.residuals(model.physical(x), keep)
            cache[key] = (np.concatenate([r.ravel(), x]), np.vstack([j.reshape(-1, K) @ model.scale, np.eye(K)]))
        return cache[key]

    # the robust pass only finds the outliers (the plain solve after it is the fit): looser tolerances
    tolerance = 1e-12 if loss == "linear" else 1e-6
    result = least_squares(lambda x: evaluate(x)[0], x0, jac=lambda x: evaluate(x)[1],
                           method="lm" if loss == "linear" else "trf", loss=loss, f_scale=f_scale, x_scale=1.0,
                           xtol=tolerance, ftol=tolerance, gtol=tolerance, max_nfev=200)
    return result.x, result.nfev


def fit(problem, model, robust=False, outlier_sigma=3.0):
    """Return the :class:`Fit` of a :class:`PoseProblem` or :class:`SightingProblem` (see the module docstring)."""
    start = time.perf_counter()
    n = len(problem.rows)
    before, _ = problem.residuals(model.nominal_vector)
    used = np.ones(n, dtype=bool)
    x = np.zeros(K)
    evaluations = 0
    if robust:
        x, evaluations = _solve(problem, model, None, "soft_l1", outlier_sigma, x)
        r, _ = problem.residuals(model.physical(x))
        used = (r**2).sum(axis=1) <= _chi2_threshold(problem.dimension, outlier_sigma)
        if used.sum() * problem.dimension < 1:
            used[:] = True
    x, more = _solve(problem, model, None if used.all() else np.flatnonzero(used), "linear", 1.0, x)
    evaluations += more
    theta = model.physical(x)
    after, jac = problem.residuals(theta)
    a = jac[used].reshape(-1, K) @ model.scale
    posterior_scaled = np.linalg.inv(a.T @ a + np.eye(K))
    covariance = model.scale @ posterior_scaled @ model.scale.T
    singular = np.linalg.svd(a, compute_uv=False) if len(a) else np.zeros(K)
    singular = np.concatenate([singular, np.zeros(K - len(singular))])
    seen = singular[singular >= 1.0]
    return Fit(theta=theta, covariance=0.5 * (covariance + covariance.T), residual_before=before, residual_after=after,
               used=used, singular_values=singular, condition=float(seen[0] / seen[-1]) if len(seen) else math.inf,
               seen=int(len(seen)), motions=motions_seen(model, theta, posterior_scaled),
               evaluations=int(evaluations), seconds=time.perf_counter() - start)


def motions(model, theta):
    """Return ``[(name, direction (48,))]``: motions of the parameters that some measurements cannot see.

    Small motions (SI) of the platform's description at ``theta`` that leave some measurement unchanged:
    the six base joints moved together (a translation; a rotation with the mount turned back, so the
    platform stays where it is in ENU); the six platform joints moved together (a translation in the
    platform frame; a rotation with the boresight and roll turned back); all leg offsets together; and the
    mount, the boresight and the camera roll alone.
    """
    state = model.state(theta)
    base, platform = state.geometry.base_joints_m(), state.geometry.platform_joints_m()
    out = []
    axes = "xyz"
    for k, axis in enumerate(np.eye(3)):
        d = np.zeros(K)
        d[0:18] = np.tile(axis, 6) * 1e-3
        out.append((f"the six base joints moved together along the base's {axes[k]}", d))
    for k, axis in enumerate(np.eye(3)):
        d = np.zeros(K)
        d[18:36] = np.tile(axis, 6) * 1e-3
        out.append((f"the six platform joints moved together along the platform's {axes[k]}"
                    + (" (the boresight's direction: the platform along its line of sight)" if k == 2 else ""), d))
    for k, axis in enumerate(np.eye(3)):
        d = np.zeros(K)
        d[0:18] = np.cross(axis * 1e-3, base).ravel()
        out.append((f"the six base joints turned together about the base's {axes[k]}", d))
    for k, axis in enumerate(np.eye(3)):
        d = np.zeros(K)
        d[18:36] = np.cross(axis * 1e-3, platform).ravel()
        out.append((f"the six platform joints turned together about the platform's {axes[k]}", d))
    local = boresight_angle_axes(state.boresight_rad, state.roll_rad)  # rows: b_x, b_y, roll axes
    for k, axis in enumerate(np.eye(3)):
        d = np.zeros(K)
        d[0:18] = np.cross(axis * 1e-3, base).ravel()
        d[MOUNT_SLICE] = -state.enu_from_base @ axis * 1e-3
        out.append((f"the six base joints turned together about the base's {axes[k]}, the mount the other way", d))
    for k, axis in enumerate(np.eye(3)):
        d = np.zeros(K)
        d[18:36] = np.cross(axis * 1e-3, platform).ravel()
        d[BORESIGHT_SLICE.start:ROLL_INDEX + 1] = np.linalg.solve(local.T, axis * 1e-3)
        out.append((f"the six platform joints turned together about the platform's {axes[k]}, the boresight and "
                    "roll the other way", d))
    d = np.zeros(K)
    d[36:42] = 1e-3
    out.append(("the six leg offsets together", d))
    for k in range(3):
        d = np.zeros(K)
        d[MOUNT_SLICE.start + k] = 1e-3
        out.append((f"the mount alone, turned about {'ENU'[k]}", d))
    for k, name in enumerate(("x", "y")):
        d = np.zeros(K)
        d[BORESIGHT_SLICE.start + k] = 1e-3
        out.append((f"the boresight alone, b_{name}", d))
    d = np.zeros(K)
    d[ROLL_INDEX] = 1e-3
    out.append(("the camera's roll alone", d))
    return out


def motions_seen(model, theta, posterior_scaled):
    """Return ``[(name, removed)]``: for each of :func:`motions`, the fraction of its prior variance the data remove.

    A motion ``d`` (physical) is ``u = L^-1 d / |L^-1 d|`` in scaled parameters, whose prior variance is 1;
    ``removed = 1 - u^T S u`` with ``S`` the scaled posterior covariance.
    """
    from scipy.linalg import solve_triangular

    out = []
    for name, d in motions(model, theta):
        u = solve_triangular(model.scale, d, lower=True)
        u = u / np.linalg.norm(u)
        out.append((name, float(np.clip(1.0 - u @ posterior_scaled @ u, 0.0, 1.0))))
    return out


def fit_poses_batch(model, lengths_m, position_m, rotation, sigma_m, sigma_rad, iterations=4):
    """Return ``(theta (B, 48), covariance (B, 48, 48))``: many pose datasets fitted at once, vectorised.

    The same estimator as :func:`fit` of a :class:`PoseProblem` (the same residuals, prior and Gauss-Newton
    covariance), for ``B`` datasets of ``N`` poses each: ``lengths_m`` ``(B, N, 6)``, measured poses
    ``(B, N, 3)``, ``(B, N, 3, 3)``, scalar sigmas; plain Gauss-Newton steps from the drawing instead of
    :func:`scipy.optimize.least_squares` (the problem is close to linear: millimetre errors on metre legs).
    For the calibration of the covariance over many seeded truths (tests, benchmarks).
    """
    lengths = np.asarray(lengths_m, dtype=float)
    r = np.asarray(position_m, dtype=float)
    q = np.asarray(rotation, dtype=float)
    b, n = lengths.shape[:2]
    pose_whitening(model, r.reshape(-1, 3), q.reshape(-1, 3, 3))  # a pose singular on the drawing: an error
    sigma = np.concatenate([np.full(3, sigma_m), np.full(3, sigma_rad)])
    x = np.zeros((b, K))
    for _ in range(iterations):
        theta = model.physical(x)
        base = theta[:, 0:18].reshape(b, 1, 6, 3)
        platform = theta[:, 18:36].reshape(b, 1, 6, 3)
        qp = platform @ np.swapaxes(q, -1, -2)  # Q p'_i, (B, N, 6, 3)
        legs = r[:, :, None, :] + qp - base
        distance = np.linalg.norm(legs, axis=-1)
        u = legs / distance[..., None]
        c = distance + theta[:, None, 36:42]
        whitening = np.linalg.inv(jacobian_from_legs(u, qp))  # on each dataset's current geometry, as pose_model
        dc = np.zeros((b, n, 6, K))
        leg, axis = np.arange(6)[:, None], np.arange(3)[None, :]
        dc[:, :, leg, 3 * leg + axis] = -u  # each leg's own joints' columns
        dc[:, :, leg, 18 + 3 * leg + axis] = u @ q  # Q^T u_i
        dc[:, :, np.arange(6), 36 + np.arange(6)] = 1.0
        error = (whitening @ (c - lengths)[..., None])[..., 0]
        residual = error / sigma
        dc[..., :N_GEOMETRIC] -= pose_residual_terms(u, distance, qp, q, error)
        a = (((whitening @ dc) / sigma[:, None]).reshape(b * n * 6, K) @ model.scale).reshape(b, n * 6, K)
        normal = np.swapaxes(a, 1, 2) @ a + np.eye(K)
        gradient = (np.swapaxes(a, 1, 2) @ residual.reshape(b, -1, 1))[..., 0] + x
        x = x - np.linalg.solve(normal, gradient[..., None])[..., 0]
    covariance = model.scale @ np.linalg.inv(normal) @ model.scale.T
    return model.physical(x), covariance
