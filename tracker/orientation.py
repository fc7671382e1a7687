"""Platform orientation: the rotation Q(alpha, beta), its derivatives, and direction <-> (alpha, beta).

Two conventions point the platform's z axis (the boresight) along the same direction
``n = (sin a sin b, -cos a sin b, cos b)`` (ERRATA 5):

- ``paper``: ``Q = Rz(alpha) Rx(beta)``, eq. (19). It also turns the platform by ``alpha`` about
  the base normal, so tracking a pass with it needs large platform yaw.
- ``tilt``: ``Q = Rz(alpha) Rx(beta) Rz(-alpha)``, the zero-torsion form: the same boresight with
  no yaw about the base normal, and no jump at the zenith.

Both are ``Q = Q_tilt(alpha, beta) @ Rz(yaw)`` with ``yaw = alpha`` (paper) or ``0`` (tilt).

Angles are radians. ``beta`` may be negative: ``(alpha, -beta)`` is the continuation of a pass
through the zenith without the half-turn of ``alpha`` (see :func:`angles_from_direction`).
"""

import enum

import numpy as np

from .functions import rot_x, rot_z


class Orientation(enum.Enum):
    """The parametrisation of Q by (alpha, beta)."""

    PAPER = "paper"
    TILT = "tilt"


def _d_rot_x(angle_rad):
    """Return dRx/d(angle), shape ``angle.shape + (3, 3)``."""
    a = np.asarray(angle_rad, dtype=float)
    c, s = np.cos(a), np.sin(a)
    zero = np.zeros_like(a)
    return np.stack(
        [
            np.stack([zero, zero, zero], -1),
            np.stack([zero, -s, -c], -1),
            np.stack([zero, c, -s], -1),
        ],
        -2,
    )


def _d_rot_z(angle_rad):
    """Return dRz/d(angle), shape ``angle.shape + (3, 3)``."""
    a = np.asarray(angle_rad, dtype=float)
    c, s = np.cos(a), np.sin(a)
    zero = np.zeros_like(a)
    return np.stack(
        [
            np.stack([-s, -c, zero], -1),
            np.stack([c, -s, zero], -1),
            np.stack([zero, zero, zero], -1),
        ],
        -2,
    )


def rotation_matrix(alpha_rad, beta_rad, convention):
    """Return Q, shape ``(N, 3, 3)`` for ``(N,)`` angles. Paper eq. (19), or its zero-torsion form.

    >>> q = rotation_matrix(0.3, 0.2, Orientation.PAPER)
    >>> bool(np.allclose(q @ [0, 0, 1], direction_from_angles(0.3, 0.2)))
    True
    """
    convention = Orientation(convention)
    alpha = np.asarray(alpha_rad, dtype=float)
    beta = np.asarray(beta_rad, dtype=float)
    q = rot_z(alpha) @ rot_x(beta)
    if convention is Orientation.TILT:
        q = q @ rot_z(-alpha)
    return q


def rotation_derivatives(alpha_rad, beta_rad, convention):
    """Return the analytic ``(dQ/dalpha, dQ/dbeta)``, each of the shape of :func:`rotation_matrix`.

    ``paper``: ``dQ/da = Rz'(a) Rx(b)``, ``dQ/db = Rz(a) Rx'(b)`` from eq. (19).
    ``tilt``: ``dQ/da = Rz'(a) Rx(b) Rz(-a) - Rz(a) Rx(b) Rz'(-a)``, ``dQ/db = Rz(a) Rx'(b) Rz(-a)``.
    """
    convention = Orientation(convention)
    alpha = np.asarray(alpha_rad, dtype=float)
    beta = np.asarray(beta_rad, dtype=float)
    rz, drz = rot_z(alpha), _d_rot_z(alpha)
    rx, drx = rot_x(beta), _d_rot_x(beta)
    if convention is Orientation.PAPER:
        return drz @ rx, rz @ drx
    rz_back, drz_back = rot_z(-alpha), _d_rot_z(-alpha)
    d_alpha = drz @ rx @ rz_back - rz @ rx @ drz_back
    d_beta = rz @ drx @ rz_back
    return d_alpha, d_beta


def yaw_rad(alpha_rad, convention):
    """Return the platform's turn about its own axis relative to the zero-torsion pose.

    ``Q = Q_tilt @ Rz(yaw)``: ``yaw = alpha`` for ``paper``, 0 for ``tilt``.
    """
    alpha = np.asarray(alpha_rad, dtype=float)
    if Orientation(convention) is Orientation.PAPER:
        return alpha.copy()
    return np.zeros_like(alpha)


def direction_from_angles(alpha_rad, beta_rad):
    """Return the boresight ``Q z_hat = (sin a sin b, -cos a sin b, cos b)``, shape ``(..., 3)``.

    The same for both conventions (ERRATA 5).
    """
    alpha = np.asarray(alpha_rad, dtype=float)
    beta = np.asarray(beta_rad, dtype=float)
    sb = np.sin(beta)
    return np.stack([np.sin(alpha) * sb, -np.cos(alpha) * sb, np.cos(beta)], -1)


def angles_from_direction(direction, zenith_tolerance_rad=1e-9, reference_alpha_rad=None):
    """Return ``(alpha_rad, beta_rad)``, each ``(N,)``, continuous along a sequence of directions.

    The inverse of :func:`direction_from_angles` for unit (or any non-zero) vectors ``(N, 3)`` in
    the base frame, taken in order as samples of one trajectory. ``alpha`` is continuous (no
    2 pi wraps). At the zenith alpha is undefined; a pass through it would need alpha to jump by pi.
    Instead the branch ``(alpha, -beta)``, which points the same way, is taken, so alpha and beta
    stay continuous: ``beta`` is then negative until the next time the branch is chosen back.
    Samples within ``zenith_tolerance_rad`` of the zenith take alpha interpolated from their
    neighbours. The first sample has ``beta >= 0`` and ``alpha`` in ``[0, 2 pi)``, unless
    ``reference_alpha_rad`` is given (the last alpha of the previous stretch of the same trajectory):
    then the branch is the one whose first alpha is nearest to it, so stretches join continuously.

    >>> a, b = angles_from_direction(direction_from_angles([0.1, 0.2], [0.3, 0.3]))
    >>> [round(float(x), 12) for x in (*a, *b)]
    [0.1, 0.2, 0.3, 0.3]
    """
    n = np.atleast_2d(np.asarray(direction, dtype=float))
    horizontal = np.hypot(n[:, 0], n[:, 1])
    beta_raw = np.arctan2(horizontal, n[:, 2])
    alpha_raw = np.arctan2(n[:, 0], -n[:, 1])
    defined = beta_raw > zenith_tolerance_rad
    if not defined.any():
        return np.zeros(len(n)), beta_raw
    index = np.arange(len(n))
    # Near the zenith, fill alpha from its neighbours: continuous in the pi-periodic sense.
    alpha_pi = np.unwrap(alpha_raw[defined], period=np.pi)
    alpha = np.interp(index, index[defined], alpha_pi)
    # Pick per sample the branch (alpha + k pi, (-1)^k beta) that matches the continuous alpha.
    k = np.rint((alpha - alpha_raw) / np.pi)
    k = np.where(defined, k, 0.0)
    beta = np.where(np.mod(k, 2.0) == 1.0, -beta_raw, beta_raw)
    if reference_alpha_rad is not None:
        turns = np.rint((reference_alpha_rad - alpha[0]) / np.pi)
        alpha = alpha + turns * np.pi
        return alpha, (-beta if turns % 2 else beta)
    if beta[defined][0] < 0.0:
        alpha = alpha + np.pi
        beta = -beta
    shift = np.floor(alpha[0] / (2.0 * np.pi)) * 2.0 * np.pi
    return alpha - shift, beta
