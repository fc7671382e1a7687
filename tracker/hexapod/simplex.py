"""Many Nelder-Mead minimisations in lockstep, one batched objective call per step for all of them.

The algorithm, its constants and its stopping rule are scipy's ``minimize(method="Nelder-Mead")``
(``scipy/optimize/_optimize.py``, ``_minimize_neldermead``, ``adaptive=False``, bounds by clipping)
step for step, so each run takes the same path and stops at the same vertex as scipy's would from the
same start. The objective is called once per stage for every run still going (reflection; expansion or
contraction; the shrink's vertices) instead of once per point: the tolerance analysis refines up to 36
starts at a time, and its objective costs about the same for 1 point as for 100.
"""

import numpy as np

RHO, CHI, PSI, SIGMA = 1.0, 2.0, 0.5, 0.5  # reflection, expansion, contraction, shrink (scipy, not adaptive)
NONZERO_DELTA, ZERO_DELTA = 0.05, 0.00025  # scipy's initial simplex: x0 with one coordinate scaled by 1.05


def _initial_simplex(x0, lower, upper):
    """Return scipy's initial simplex ``(S, d + 1, d)`` of each start ``x0`` ``(S, d)`` within its box."""
    runs, dim = x0.shape
    sim = np.repeat(x0[:, None, :], dim + 1, axis=1)
    for k in range(dim):
        column = sim[:, k + 1, k]
        sim[:, k + 1, k] = np.where(column != 0, (1 + NONZERO_DELTA) * column, ZERO_DELTA)
    upper3, lower3 = upper[:, None, :], lower[:, None, :]
    # scipy reflects a vertex past the upper bound into the box before clipping (a start at the bound)
    sim = np.where(sim > upper3, 2 * upper3 - sim, sim)
    return np.clip(sim, lower3, upper3)


def minimise(objective, x0, lower, upper, xatol, fatol, maxiter):
    """Return ``(x, value)``, shapes ``(S, d)`` and ``(S,)``: each start of ``x0`` ``(S, d)`` minimised in its box.

    ``objective(x, runs)`` takes points ``(M, d)`` and the index ``(M,)`` of the run each belongs to, and
    returns their values ``(M,)``. ``lower``, ``upper`` ``(S, d)`` bound each run (``-inf``/``inf`` for
    none). A run stops, as scipy's does, once every vertex is within ``xatol`` of the best in each
    coordinate and every value within ``fatol`` of the best, or after ``maxiter`` iterations.
    """
    x0 = np.clip(np.asarray(x0, dtype=float), lower, upper)
    runs, dim = x0.shape
    sim = _initial_simplex(x0, lower, upper)
    fsim = objective(sim.reshape(-1, dim), np.repeat(np.arange(runs), dim + 1)).reshape(runs, dim + 1)
    order = np.argsort(fsim, axis=1)
    fsim = np.take_along_axis(fsim, order, 1)
    sim = np.take_along_axis(sim, order[:, :, None], 1)
    going = np.arange(runs)
    iterations = 1
    while iterations < maxiter and len(going):
        s, f = sim[going], fsim[going]
        done = ((np.abs(s[:, 1:] - s[:, :1]).reshape(len(going), -1).max(axis=1) <= xatol)
                & (np.abs(f[:, :1] - f[:, 1:]).max(axis=1) <= fatol))
        going = going[~done]
        if not len(going):
            break
        s, f, low, high = sim[going], fsim[going], lower[going], upper[going]
        worst = s[:, -1]
        xbar = np.add.reduce(s[:, :-1], 1) / dim
        xr = np.clip((1 + RHO) * xbar - RHO * worst, low, high)
        fxr = objective(xr, going)
        expand = fxr < f[:, 0]
        accept = ~expand & (fxr < f[:, -2])
        outside = ~expand & ~accept & (fxr < f[:, -1])
        inside = ~expand & ~accept & ~outside
        second = np.where(expand[:, None], (1 + RHO * CHI) * xbar - RHO * CHI * worst,
                          np.where(outside[:, None], (1 + PSI * RHO) * xbar - PSI * RHO * worst,
                                   (1 - PSI) * xbar + PSI * worst))
        second = np.clip(second, low, high)
        tried = ~accept
        fsecond = np.full(len(going), np.inf)
        fsecond[tried] = objective(second[tried], going[tried])
        take_second = (expand & (fsecond < fxr)) | (outside & (fsecond <= fxr)) | (inside & (fsecond < f[:, -1]))
        take_reflected = (expand & ~take_second) | accept
        shrink = (outside | inside) & ~take_second
        s[take_second, -1], f[take_second, -1] = second[take_second], fsecond[take_second]
        s[take_reflected, -1], f[take_reflected, -1] = xr[take_reflected], fxr[take_reflected]
        if shrink.any():
            best = s[shrink, :1]
            shrunk = np.clip(best + SIGMA * (s[shrink, 1:] - best), low[shrink, None], high[shrink, None])
            s[shrink, 1:] = shrunk
            f[shrink, 1:] = objective(shrunk.reshape(-1, dim), np.repeat(going[shrink], dim)).reshape(-1, dim)
        iterations += 1
        order = np.argsort(f, axis=1)
        sim[going] = np.take_along_axis(s, order[:, :, None], 1)
        fsim[going] = np.take_along_axis(f, order, 1)
    return sim[:, 0], fsim.min(axis=1)
