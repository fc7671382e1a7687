"""Small dense problems of many poses at once, entry by entry: the numerical kernels of the pose work.

Every pose brings a 6x6 Jacobian, a planar zonotope of 6 to 20 generators, a symmetric 6x6 matrix whose
extreme eigenvalues give the condition number. LAPACK solves one small matrix per call (~2-5 us each,
mostly overhead), and ``argsort`` over 14 angles per pose is slower still; here each problem is written
out entry by entry, every entry an array over the poses (the poses on the last axis, "structure of
arrays"), so that every step is one numpy operation on thousands of poses and no Python runs per pose.

- :func:`zonotope_max_norm_soa`: the farthest point of a planar zonotope, exactly: the generators turned
  into one half-plane and ordered by angle by a sorting network (Batcher's odd-even merge sort,
  :func:`comparators`), then the running sums (the zonotope's vertices).
- :func:`symmetric_extremes`: the smallest and largest eigenvalue of symmetric matrices by cyclic Jacobi
  rotations, swept until every off-diagonal entry is below rounding (a 6x6 has no closed form; Jacobi is
  backward stable, as LAPACK's ``syevd``: both give the eigenvalues to ``eps * |A|``).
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


_PAIRS6 = tuple((p, q) for p in range(6) for q in range(p + 1, 6))
MAX_SWEEPS = 30  # cyclic Jacobi converges quadratically: 5-7 sweeps for a 6x6 to rounding


def symmetric_extremes(entries, size=6):
    """Return ``(lambda_min, lambda_max)`` ``(n,)`` of symmetric matrices given by their upper triangles.

    ``entries``: ``{(i, j): (n,) array}`` for ``0 <= i <= j < size``. Cyclic Jacobi rotations (the classical
    rotation of Rutishauser, ``t = sgn(theta) / (|theta| + sqrt(theta^2 + 1))``) sweep every pair until the
    off-diagonal part of every matrix is below ``1e-17`` of its diagonal (then each diagonal entry is an
    eigenvalue to ``eps * |A|``, Weyl's bound), at most :data:`MAX_SWEEPS` sweeps. Converged matrices leave
    the batch. NaN entries give NaN.
    """
    pairs = _PAIRS6 if size == 6 else tuple((p, q) for p in range(size) for q in range(p + 1, size))
    a = {key: np.array(value, dtype=float) for key, value in entries.items()}
    n = len(a[0, 0])
    lam_min, lam_max = np.full(n, np.nan), np.full(n, np.nan)
    index = np.arange(n)
    for sweep in range(MAX_SWEEPS):
        for p, q in pairs:
            apq = a[p, q]
            app, aqq = a[p, p], a[q, q]
            d = aqq - app
            twice = apq + apq
            with np.errstate(over="ignore", invalid="ignore"):
                t = twice / (np.abs(d) + np.sqrt(d * d + twice * twice) + TINY)  # tan of the rotation
            t = np.copysign(t, t * d)  # the sign of theta = d / (2 apq): of d times apq
            c = 1.0 / np.sqrt(t * t + 1.0)
            s = t * c
            shift = t * apq
            a[p, p] = app - shift
            a[q, q] = aqq + shift
            a[p, q] = np.zeros_like(apq)
            for r in range(size):
                if r == p or r == q:
                    continue
                kp, kq = (r, p) if r < p else (p, r), (r, q) if r < q else (q, r)
                x, y = a[kp], a[kq]
                a[kp] = c * x - s * y
                a[kq] = s * x + c * y
        if sweep < 3:
            continue
        off = sum(a[key] * a[key] for key in pairs)
        diag = sum(a[k, k] * a[k, k] for k in range(size))
        done = ~(off > 1e-34 * diag)  # NaN counts as done: it has nothing to converge to
        if done.any() or sweep == MAX_SWEEPS - 1:
            if sweep == MAX_SWEEPS - 1:
                done[:] = True
            diagonal = np.stack([a[k, k][done] for k in range(size)])
            lam_min[index[done]] = diagonal.min(axis=0)
            lam_max[index[done]] = diagonal.max(axis=0)
            if done.all():
                break
            keep = ~done
            index = index[keep]
            a = {key: value[keep] for key, value in a.items()}
    return lam_min, lam_max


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
