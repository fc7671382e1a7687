"""Small dense problems of many poses at once, entry by entry: the numerical kernels of the pose work.

Every pose brings a 6x6 Jacobian, a planar zonotope of 6 to 20 generators, a symmetric 6x6 matrix whose
extreme eigenvalues give the condition number. LAPACK solves one small matrix per call (~2-5 us each,
mostly overhead), and ``argsort`` over 14 angles per pose is slower still; here each problem is written
out entry by entry, every entry an array over the poses (the poses on the last axis, "structure of
arrays"), so that every step is one numpy operation on thousands of poses and no Python runs per pose.

- :func:`zonotope_max_norm_soa`: the farthest point of a planar zonotope, exactly: the generators turned
  into one half-plane and ordered by angle by a sorting network (Batcher's odd-even merge sort,
  :func:`comparators`), then the running sums (the zonotope's vertices).
- :func:`symmetric_extremes`: the smallest and largest eigenvalue of symmetric matrices, by a Householder
  reduction to tridiagonal form and Laguerre's iteration from outside the spectrum to each end (a 6x6 has
  no closed form; both steps are backward stable, as LAPACK's ``syevd``: the eigenvalues to ``eps * |A|``).
- :func:`omega_rows`: the rows of ``J^-1`` that give the angular velocity, from ``J = [U M]`` by
  orthogonal projections (Gram-Schmidt, each step done twice: backward stable without pivoting).

``benchmarks/bench_pose.py`` measures each against the LAPACK and ``argsort`` routes it replaces.
"""

import functools

import numpy as np

TINY = 1e-300  # keeps 0/0 out of the pseudo-angle of a zero generator


@functools.cache
def comparators(k):
    """Return the comparators ``((i, j), ...)``, ``i < j``, of a network that sorts ``k`` keys.

    Batcher's odd-even merge sort on the next power of two, keeping the comparators within ``0..k-1``
    (the missing keys count as +inf at the end, which no kept comparator would move).

    >>> len(comparators(8)), len(comparators(6))
    (19, 12)
    """
    size = 1
    while size < k:
        size *= 2
    out = []
    p = 1
    while p < size:
        step = p
        while step >= 1:
            for j in range(step % p, size - step, 2 * step):
                for i in range(min(step, size - j - step)):
                    a, b = i + j, i + j + step
                    if a // (2 * p) == b // (2 * p) and b < k:
                        out.append((a, b))
            step //= 2
        p *= 2
    return tuple(out)


def zonotope_max_norm_soa(gx, gy):
    """Return ``max |sum_j s_j g_j|`` over ``s in [-1, 1]^k`` for planar generators ``g_j = (gx[j], gy[j])``.

    ``gx``, ``gy`` ``(k, n)``: generator j of pose i is ``(gx[j, i], gy[j, i])``; returns ``(n,)``. The same
    exact vertex route as :func:`tracker.hexapod.design.evaluation.zonotope_max_norm`: each generator turned
    into the upper half-plane (``-g`` spans the same zonotope), ordered by angle (here by the pseudo-angle
    ``-x / (|x| + y)``, monotone in the angle there, and a sorting network), the vertices of half the
    boundary ``2 (g_(1) + ... + g_(m)) - sum g``. Non-finite generators give a non-finite result.
    """
    gx, gy = np.array(gx, dtype=float), np.array(gy, dtype=float)
    k = len(gx)
    flip = (gy < 0.0) | ((gy == 0.0) & (gx < 0.0))
    np.negative(gx, out=gx, where=flip)
    np.negative(gy, out=gy, where=flip)
    with np.errstate(invalid="ignore", divide="ignore"):
        key = -gx / (np.abs(gx) + gy + TINY)
    rows = [np.stack([key[j], gx[j], gy[j]]) for j in range(k)]  # (3, n): one where moves all three
    for i, j in comparators(k):
        swap = rows[j][0] < rows[i][0]
        rows[i], rows[j] = np.where(swap, rows[j], rows[i]), np.where(swap, rows[i], rows[j])
    total_x, total_y = gx.sum(axis=0), gy.sum(axis=0)
    best = total_x * total_x + total_y * total_y  # m = 0 (and m = k)
    px, py = -total_x, -total_y  # 2 (g_(1) + ... + g_(m)) - sum g, m = 0
    for m in range(k - 1):
        px = px + 2.0 * rows[m][1]
        py = py + 2.0 * rows[m][2]
        best = np.maximum(best, px * px + py * py)
    with np.errstate(invalid="ignore"):
        return np.sqrt(best)


EPS = np.finfo(float).eps
LAGUERRE_STEPS = 6  # the typical extreme needs 3-5 (cubic convergence); the rest go to LAPACK
SETTLED = 16  # eps |T|: how near the spectrum's end a converged extreme must be (Sturm counts)


def tridiagonal(entries, size=6):
    """Return ``(d, e2)``: the diagonal ``(size, n)`` and squared off-diagonal ``(size - 1, n)`` of a tridiagonal
    matrix similar to each symmetric matrix given by its upper triangle ``{(i, j): (n,)}``.

    Householder reflections ``H_k = I - tau_k v_k v_k^T``, one per column (Golub & Van Loan, *Matrix
    Computations*, 4th ed., algorithm 8.3.1): ``T = H A H`` with ``H`` orthogonal, backward stable (the
    eigenvalues of ``T`` are those of ``A + E``, ``|E| = O(eps |A|)``, as Jacobi's or LAPACK's ``syevd``).
    Only the squares of the off-diagonal are returned: the eigenvalues depend on nothing else.
    """
    a = {key: np.array(value, dtype=float) for key, value in entries.items()}
    n = len(a[0, 0])
    d, e2 = np.empty((size, n)), np.empty((size - 1, n))

    def at(i, j):
        return a[(i, j) if i <= j else (j, i)]

    for k in range(size - 2):
        rest = range(k + 1, size)
        x = [at(i, k) for i in rest]  # the column below the diagonal, reflected onto its first entry
        square = x[0] * x[0]
        for xi in x[1:]:
            square += xi * xi
        norm = np.sqrt(square)
        e2[k] = square
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = 1.0 / (norm * (norm + np.abs(x[0])))  # 2 / |v|^2, v = x + sgn(x_0) |x| e_1
        tau[~(square > 0.0)] = 0.0  # a column already reduced: H = I
        v = [x[0] + np.copysign(norm, x[0])] + x[1:]
        p = []  # tau S v, S the trailing block
        for i in rest:
            s = at(i, k + 1) * v[0]
            for jj in range(1, len(v)):
                s += at(i, k + 1 + jj) * v[jj]
            p.append(s * tau)
        vp = v[0] * p[0]
        for vi, pi in zip(v[1:], p[1:]):
            vp += vi * pi
        half = 0.5 * tau * vp
        w = [pi - half * vi for pi, vi in zip(p, v)]
        for ii, i in enumerate(rest):  # S - v w^T - w v^T, upper triangle
            for jj in range(ii, len(v)):
                a[i, k + 1 + jj] = a[i, k + 1 + jj] - v[ii] * w[jj] - w[ii] * v[jj]
        d[k] = a[k, k]
    d[size - 2], d[size - 1] = a[size - 2, size - 2], a[size - 1, size - 1]
    e2[size - 2] = a[size - 2, size - 1] * a[size - 2, size - 1]
    return d, e2


def laguerre_root(d, e2, start, scale, steps=LAGUERRE_STEPS):
    """Return ``(root, converged)`` ``(n,)``: the eigenvalue of each tridiagonal ``(d, e2)`` nearest ``start``,
    ``start`` outside every eigenvalue (above the largest or below the smallest).

    Laguerre's iteration on the characteristic polynomial ``p(x) = det(T - x I)`` (its three-term
    recurrence and the recurrences of ``p'`` and ``p''``): for a polynomial with real roots only it moves
    monotonically from outside them to the nearest, cubically near a simple root (Wilkinson, *The
    Algebraic Eigenvalue Problem*, 7.12; Press et al., *Numerical Recipes*, 9.5). Stops at a step below
    ``2 eps scale`` (``scale`` ``(n,)``: a bound on ``|T|``: the root is then as accurate as ``T`` is), at
    most ``steps`` steps; ``converged`` False where it did not stop (a multiple extreme eigenvalue, where
    the convergence is only linear). NaN entries give a converged NaN.
    """
    size = len(d)
    x = np.array(start, dtype=float)
    root, converged = x.copy(), np.zeros(len(x), dtype=bool)
    index = np.arange(len(x))
    for _ in range(steps):
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # non-finite matrices: NaN
            p0, p1 = np.ones_like(x), d[0] - x
            dp0, dp1 = np.zeros_like(x), -np.ones_like(x)
            ddp0, ddp1 = np.zeros_like(x), np.zeros_like(x)
            for k in range(1, size):
                t, b = d[k] - x, e2[k - 1]
                p0, p1 = p1, t * p1 - b * p0
                dp0, dp1 = dp1, t * dp1 - b * dp0 - p0
                ddp0, ddp1 = ddp1, t * ddp1 - b * ddp0 - 2.0 * dp0
            g = dp1 / p1  # p'/p
            h = g * g - ddp1 / p1  # -(p'/p)'
            step = size / (g + np.copysign(np.sqrt(np.maximum((size - 1) * (size * h - g * g), 0.0)), g))
        step[p1 == 0.0] = 0.0  # on a root
        x = x - step
        done = ~(np.abs(step) > 2.0 * EPS * scale)  # NaN counts as done: it has nothing to converge to
        if done.any():
            root[index[done]], converged[index[done]] = x[done], True
            keep = ~done
            if not keep.any():
                return root, converged
            index, x, scale, d, e2 = index[keep], x[keep], scale[keep], d[:, keep], e2[:, keep]
    root[index] = x
    return root, converged


def eigenvalues_below(d, e2, shift):
    """Return ``(n,)`` int: how many eigenvalues of each tridiagonal ``(d, e2)`` are below ``shift`` ``(n,)``.

    Sylvester's law of inertia: the negative pivots of ``T - shift I = L D L^T`` (Sturm's count; Golub & Van
    Loan 8.4.1), a zero pivot taken as the least negative number (LAPACK's ``dstebz`` does likewise).
    """
    count = np.zeros(len(shift), dtype=np.int64)
    pivot = None
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for k in range(len(d)):
            pivot = d[k] - shift if k == 0 else d[k] - shift - e2[k - 1] / pivot
            pivot[pivot == 0.0] = -TINY
            count += pivot < 0.0
    return count


def symmetric_extremes(entries, size=6):
    """Return ``(lambda_min, lambda_max)`` ``(n,)`` of symmetric matrices given by their upper triangles.

    ``entries``: ``{(i, j): (n,) array}`` for ``0 <= i <= j < size``. Each matrix is reduced to a tridiagonal
    ``T`` (:func:`tridiagonal`), and its two extreme eigenvalues found by :func:`laguerre_root`: the
    largest from Gershgorin's upper bound, the smallest from 0 where ``T`` is positive definite (every pivot
    of ``T = L D L^T`` positive: 0 is then below every eigenvalue and nearest the smallest) or Gershgorin's
    lower bound. Two Sturm counts each (:func:`eigenvalues_below`) confirm that it is the end of the spectrum
    to :data:`SETTLED` ``eps |T|``. The few where either did not converge within :data:`LAGUERRE_STEPS` (a
    multiple extreme eigenvalue: a symmetric platform at a symmetric pose) or is not confirmed (a cluster
    tighter than rounding lets Laguerre see) are given by LAPACK's ``eigvalsh``. Either way
    the eigenvalues are those of ``A + E``, ``|E| = O(eps |A|)``, as LAPACK's ``syevd`` gives them (the
    cyclic Jacobi sweeps this replaced did the same in 2.2x the time: 2.37 against 1.08 us a pose of random
    Gram matrices in ``benchmarks/bench_pose.py``, 1.9-2.6 against 0.9 on a plan's). NaN entries
    give NaN.
    """
    d, e2 = tridiagonal(entries, size)
    e = np.sqrt(e2)
    radius = np.zeros_like(d)
    radius[:-1] += e
    radius[1:] += e
    with np.errstate(invalid="ignore"):
        upper, lower = (d + radius).max(axis=0), (d - radius).min(axis=0)
    scale = np.maximum(np.abs(upper), np.abs(lower))
    pivot, definite = d[0], d[0] > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(1, size):
            pivot = d[k] - e2[k - 1] / pivot
            definite &= pivot > 0.0
    high, high_done = laguerre_root(d, e2, upper, scale)
    low, low_done = laguerre_root(d, e2, np.where(definite, 0.0, lower), scale)
    # Sturm counts: each end within SETTLED of the spectrum's (rounding can carry a step from outside a tight
    # cluster into it, where it then converges to an inner eigenvalue)
    margin = SETTLED * EPS * scale
    sure = ((eigenvalues_below(d, e2, low - margin) == 0) & (eigenvalues_below(d, e2, low + margin) > 0)
            & (eigenvalues_below(d, e2, high + margin) == size) & (eigenvalues_below(d, e2, high - margin) < size))
    slow = np.flatnonzero(~(high_done & low_done & sure) & np.isfinite(scale))
    if len(slow):
        a = np.empty((len(slow), size, size))
        for (i, j), value in entries.items():
            a[:, i, j] = a[:, j, i] = np.asarray(value, dtype=float)[slow]
        finite = np.isfinite(a).all(axis=(1, 2))
        values = np.full((len(slow), size), np.nan)
        values[finite] = np.linalg.eigvalsh(a[finite])
        low[slow], high[slow] = values[:, 0], values[:, -1]
    return low, high


def _dot(a, b):
    """``sum_i a_i b_i`` over the six legs (axis 0) of ``(6, n)`` arrays."""
    return np.einsum("ij,ij->j", a, b)


def _orthogonalise(vectors, basis):
    """``vectors`` ``(6, n)`` less its components along the orthonormal ``basis`` (each ``(6, n)``), twice
    (classical Gram-Schmidt repeated: orthogonal to rounding, Giraud et al. 2005). Returns the residual and
    the components ``(len(basis),)`` of ``(n,)`` arrays."""
    w = vectors
    parts = [np.zeros(vectors.shape[1]) for _ in basis]
    for _ in range(2):
        for k, e in enumerate(basis):
            c = _dot(e, w)
            w = w - c * e
            parts[k] = parts[k] + c
    return w, parts


def omega_rows(columns):
    """Return ``(B, gram)``: the rows 3..5 of ``J^-1`` and ``J^T J``, for Jacobians given by their columns.

    ``columns``: the six columns of ``J`` ``(6 legs, n)`` each: ``u_x, u_y, u_z`` (the unit legs) and the
    moments ``m_x, m_y, m_z``. With ``J = [U M]``, an orthonormal basis ``E`` of ``U``'s columns and the part
    of ``M`` orthogonal to it ``M - E E^T M = F R22`` (``F`` orthonormal, ``R22`` upper triangular),
    ``J (v, omega) = c`` gives ``omega = R22^-1 F^T c``: ``B = R22^-1 F^T``, three ``(6, n)`` arrays (row k:
    how the six leg errors turn the platform about axis k). Infinite or NaN where ``J`` is singular.
    ``gram``: the upper triangle ``{(i, j): (n,)}`` of ``J^T J`` (:func:`symmetric_extremes`).
    """
    gram = {(i, j): _dot(columns[i], columns[j]) for i in range(6) for j in range(i, 6)}
    with np.errstate(divide="ignore", invalid="ignore"):
        basis = []
        for c in columns[:3]:
            w, _ = _orthogonalise(c, basis)
            basis.append(w / np.sqrt(_dot(w, w)))
        f, r = [], []
        for c in columns[3:]:
            w, _ = _orthogonalise(c, basis)
            w, parts = _orthogonalise(w, f)
            norm = np.sqrt(_dot(w, w))
            f.append(w / norm)
            r.append(parts + [norm])  # column k of R22: (r_0k, ..., r_kk)
        # back substitution R22 B = F^T, row 2 first
        b2 = f[2] / r[2][2]
        b1 = (f[1] - r[2][1] * b2) / r[1][1]
        b0 = (f[0] - r[1][0] * b1 - r[2][0] * b2) / r[0][0]
    return (b0, b1, b2), gram
