"""Small numpy helpers: batched rotations, unit vectors, angles between vectors, cubic Hermite interpolation.

Shapes follow one rule: time (or sample) is axis 0. A rotation stack is ``(N, 3, 3)``, a vector
stack ``(N, 3)``.
"""

import numpy as np


def rot_x(angle_rad):
    """Return rotation matrices about x, shape ``angle.shape + (3, 3)``.

    >>> np.allclose(rot_x(np.pi / 2) @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])
    True
    """
    a = np.asarray(angle_rad, dtype=float)
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    return np.stack(
        [
            np.stack([one, zero, zero], -1),
            np.stack([zero, c, -s], -1),
            np.stack([zero, s, c], -1),
        ],
        -2,
    )


def rot_z(angle_rad):
    """Return rotation matrices about z, shape ``angle.shape + (3, 3)``.

    >>> np.allclose(rot_z(np.pi / 2) @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    True
    """
    a = np.asarray(angle_rad, dtype=float)
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    return np.stack(
        [
            np.stack([c, -s, zero], -1),
            np.stack([s, c, zero], -1),
            np.stack([zero, zero, one], -1),
        ],
        -2,
    )


def norm(v):
    """Return the Euclidean length along the last axis."""
    return np.sqrt(np.einsum("...i,...i->...", v, v))


def unit(v):
    """Return ``v`` scaled to unit length along the last axis."""
    v = np.asarray(v, dtype=float)
    return v / norm(v)[..., None]


def angle_between_rad(a, b):
    """Return the angle between vectors along the last axis, accurate at small angles.

    Uses ``atan2(|a x b|, a . b)``, which keeps full precision for the microradian angles of the
    point-ahead, where ``arccos`` of a dot product loses half the digits.

    >>> round(float(angle_between_rad([1.0, 0.0, 0.0], [1.0, 1e-9, 0.0])), 18)
    1e-09
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return np.arctan2(norm(np.cross(a, b)), np.einsum("...i,...i->...", a, b))


def skew(v):
    """Return the cross-product matrices ``[v]x`` of vectors ``(..., 3)``, shape ``(..., 3, 3)``."""
    v = np.asarray(v, dtype=float)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    zero = np.zeros_like(x)
    return np.stack(
        [np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2
    )


def rotation_from_vector(phi_rad):
    """Return the rotation matrices ``exp([phi]x)`` of rotation vectors ``(..., 3)`` (Rodrigues)."""
    phi = np.asarray(phi_rad, dtype=float)
    angle = norm(phi)
    small = angle < 1e-8
    safe = np.where(small, 1.0, angle)
    # Series for small angles keeps the result exact to rounding.
    a = np.where(small, 1.0 - angle**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - angle**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    k = skew(phi)
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + a[..., None, None] * k + b[..., None, None] * (k @ k)


def perpendicular_basis(n):
    """Return two unit vectors ``(e1, e2)``, each ``(..., 3)``, spanning the plane normal to ``n``.

    ``e1`` is ``n x x_hat`` normalised and ``e2 = n x e1``: continuous in ``n`` everywhere except
    where ``n`` is parallel to x, which a boresight within 90 deg of the base normal never is.
    """
    n = unit(n)
    ref = np.broadcast_to(np.array([1.0, 0.0, 0.0]), n.shape)
    e1 = unit(np.cross(n, ref))
    e2 = np.cross(n, e1)
    return e1, e2


def quaternion_from_matrix(rotation):
    """Return unit quaternions ``(..., 4)`` as ``(x, y, z, w)`` of rotation matrices ``(..., 3, 3)``.

    Shepperd's method, branch per element on the largest of ``w, x, y, z`` for accuracy; ``w >= 0``.

    >>> np.round(quaternion_from_matrix(rot_z(np.pi / 2)), 12).tolist()
    [0.0, 0.0, 0.707106781187, 0.707106781187]
    """
    m = np.asarray(rotation, dtype=float)
    t = np.stack([m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2], m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], -1)
    case = np.argmax(t, axis=-1)
    trace = t[..., 0]
    out = np.empty(m.shape[:-2] + (4,))
    with np.errstate(invalid="ignore", divide="ignore"):
        # case 0: w largest
        s = np.sqrt(np.maximum(1.0 + trace, 0.0)) * 2.0
        w0 = np.stack([(m[..., 2, 1] - m[..., 1, 2]) / s, (m[..., 0, 2] - m[..., 2, 0]) / s,
                       (m[..., 1, 0] - m[..., 0, 1]) / s, 0.25 * s], -1)
        s = np.sqrt(np.maximum(1.0 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2], 0.0)) * 2.0
        x0 = np.stack([0.25 * s, (m[..., 0, 1] + m[..., 1, 0]) / s, (m[..., 0, 2] + m[..., 2, 0]) / s,
                       (m[..., 2, 1] - m[..., 1, 2]) / s], -1)
        s = np.sqrt(np.maximum(1.0 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], 0.0)) * 2.0
        y0 = np.stack([(m[..., 0, 1] + m[..., 1, 0]) / s, 0.25 * s, (m[..., 1, 2] + m[..., 2, 1]) / s,
                       (m[..., 0, 2] - m[..., 2, 0]) / s], -1)
        s = np.sqrt(np.maximum(1.0 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2], 0.0)) * 2.0
        z0 = np.stack([(m[..., 0, 2] + m[..., 2, 0]) / s, (m[..., 1, 2] + m[..., 2, 1]) / s, 0.25 * s,
                       (m[..., 1, 0] - m[..., 0, 1]) / s], -1)
    for k, q in enumerate((w0, x0, y0, z0)):
        out[case == k] = q[case == k]
    out *= np.where(out[..., 3:4] < 0.0, -1.0, 1.0)
    return out / norm(out)[..., None]


def knot_derivatives(step_s, values):
    """Return d(values)/dt at uniform knots ``(K, ...)``: 4th-order central differences, 2nd-order one-sided
    at the ends (the ends are padding: interpolated samples stay a knot away from them)."""
    v = np.asarray(values, dtype=float)
    d = np.empty_like(v)
    if len(v) >= 5:
        d[2:-2] = (v[:-4] - 8.0 * v[1:-3] + 8.0 * v[3:-1] - v[4:]) / (12.0 * step_s)
        d[1] = (v[2] - v[0]) / (2.0 * step_s)
        d[-2] = (v[-1] - v[-3]) / (2.0 * step_s)
    else:
        d[1:-1] = (v[2:] - v[:-2]) / (2.0 * step_s)
    d[0] = (-3.0 * v[0] + 4.0 * v[1] - v[2]) / (2.0 * step_s)
    d[-1] = (3.0 * v[-1] - 4.0 * v[-2] + v[-3]) / (2.0 * step_s)
    return d


def hermite(knots_s, values, derivatives, t_s):
    """Return the cubic Hermite interpolant of ``values``/``derivatives`` ``(K, ...)`` at ``t_s`` ``(N,)``.

    Uniform or not; ``t_s`` must lie within the knots.
    """
    return hermite_many(knots_s, [(values, derivatives)], t_s)[0]


def hermite_many(knots_s, pairs, t_s):
    """Return the cubic Hermite interpolants ``[(N, ...)]`` of several ``(values, derivatives)`` pairs (each
    ``(K, ...)``) at the same ``t_s`` ``(N,)``: the knots searched and the basis evaluated once, the pairs'
    columns gathered together. Each is the same bits as its own :func:`hermite` (the same operations, in the
    same order, on each element)."""
    knots_s = np.asarray(knots_s, dtype=float)
    t_s = np.asarray(t_s, dtype=float)
    i = np.clip(np.searchsorted(knots_s, t_s, side="right") - 1, 0, len(knots_s) - 2)
    h = knots_s[i + 1] - knots_s[i]
    s = ((t_s - knots_s[i]) / h)[:, None]
    h = h[:, None]
    s2, s3 = s * s, s * s * s
    shapes = [np.shape(values)[1:] for values, _ in pairs]
    columns = [int(np.prod(shape)) for shape in shapes]
    def joined(arrays):  # (K, columns): one pair's own array as it is (no copy), several side by side
        flat = [np.asarray(a, dtype=float).reshape(len(knots_s), -1) for a in arrays]
        return flat[0] if len(flat) == 1 else np.concatenate(flat, axis=1)

    values, derivatives = joined([v for v, _ in pairs]), joined([d for _, d in pairs])
    # a0 v_i + b0 d_i + a1 v_i+1 + b1 d_i+1, summed left to right in place on the gathered rows
    out = np.take(values, i, axis=0)
    out *= 2 * s3 - 3 * s2 + 1
    for weight, rows in (((s3 - 2 * s2 + s) * h, np.take(derivatives, i, axis=0)),
                         (-2 * s3 + 3 * s2, np.take(values, i + 1, axis=0)),
                         ((s3 - s2) * h, np.take(derivatives, i + 1, axis=0))):
        rows *= weight
        out += rows
    ends = np.cumsum(columns)[:-1]
    return [part.reshape((len(t_s),) + shape) for part, shape in zip(np.split(out, ends, axis=1), shapes)]


def mount_rotation(yaw_rad, tilt_rad, tilt_azimuth_rad):
    """Return the rotations ``(..., 3, 3)`` from a local level frame (East, North, Up) to a mount's frame.

    The mount's x axis at azimuth ``yaw`` (from North through East) with its z axis Up, then every axis
    turned about the horizontal axis ``h = (-cos A, sin A, 0)`` by ``tilt``, which tips Up to
    ``(sin t sin A, sin t cos A, cos t)``: the normal leans towards azimuth ``A``. Rows are the mount's
    axes in the level frame. The three angles broadcast; a batch of mounts gives a batch of rotations.

    >>> m = mount_rotation(0.0, np.radians(30.0), np.radians(90.0))
    >>> np.round(m[2], 12).tolist()  # the normal, tilted 30 deg towards East
    [0.5, 0.0, 0.866025403784]
    """
    yaw, tilt, azimuth = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (yaw_rad, tilt_rad,
                                                                                    tilt_azimuth_rad)))
    sy, cy = np.sin(yaw), np.cos(yaw)
    one, zero = np.ones_like(yaw), np.zeros_like(yaw)
    upright = np.stack([np.stack([sy, cy, zero], -1), np.stack([-cy, sy, zero], -1), np.stack([zero, zero, one], -1)],
                       -2)
    h = np.stack([-np.cos(azimuth), np.sin(azimuth), zero], -1)
    k = skew(h)
    turn = np.eye(3) + np.sin(tilt)[..., None, None] * k + (1.0 - np.cos(tilt))[..., None, None] * (k @ k)
    return upright @ np.swapaxes(turn, -1, -2)
