"""What a platform with given parameters would measure, and the analytic identification Jacobians.

Two kinds of measurement, each a residual per row that is ``N(0, 1)`` per component for the true parameters:

- **sightings** (a star, or a satellite): the platform holds leg lengths ``l``; the pose they reach is the
  forward kinematics of the parameters' geometry (Newton, :func:`solve_poses`); the camera axes in ENU are
  ``C = enu_from_base Q Rx(-b_y) Ry(b_x) Rz(roll)``; the target's apparent direction ``s`` (ENU) shows at
  ``dx = atan2(s.x_c, s.z_c)``, ``dy = atan2(s.y_c, s.z_c)`` (issue 15). The platform's translation is
  ignored: millimetres at 350 km or more are nanoradians.
- **laser-tracker poses**: the measured pose ``(r_m, Q_m)`` in the base frame and the legs ``l``; the
  residual is the pose error that the legs' inverse-kinematic residual ``l - c(r_m, Q_m)`` implies,
  ``J_0^-1 (c(r_m, Q_m) - l)`` (Zhuang, Yan & Masory 1998: no forward kinematics), divided by the
  tracker's 1 sigma in position and rotation; ``J_0`` the kinematic Jacobian at the measured pose of the
  drawing, fixed (a constant linear map of the residuals, so the fit stays least squares).

Jacobians are with respect to the physical parameters (SI) in the order of
:data:`~tracker.hexapod.identification.PARAMETERS`; the tests check them against central differences.
"""

import numpy as np

from tracker.exceptions import KinematicsError
from tracker.hexapod.attitude import rotation_matrix
from tracker.hexapod.geometry import boresight_rotation
from tracker.hexapod.identification import (
    BORESIGHT_SLICE,
    MOUNT_SLICE,
    N_GEOMETRIC,
    PARAMETERS,
    ROLL_INDEX,
    boresight_angle_axes,
    leg_parameter_jacobian,
    pose_parameter_jacobian,
)
from tracker.hexapod.kinematics import forward_kinematics, jacobian, jacobian_from_legs, leg_lengths_m
from tracker.linalg import skew

K = len(PARAMETERS)


def left_jacobian(w):
    """Return the left Jacobian of SO(3) at ``w`` ``(3,)``: ``d exp([w]x) = [J_l(w) dw]x exp([w]x)``."""
    w = np.asarray(w, dtype=float)
    angle = float(np.linalg.norm(w))
    k = skew(w)
    if angle < 1e-6:
        return np.eye(3) + 0.5 * k + k @ k / 6.0
    return (np.eye(3) + (1.0 - np.cos(angle)) / angle**2 * k
            + (angle - np.sin(angle)) / angle**3 * (k @ k))


def _seed_table(geometry, position_m):
    """Poses on a grid of tilt, tilt azimuth and yaw at ``position_m``, and their leg lengths: Newton's seeds."""
    alpha, beta, yaw = np.meshgrid(np.radians(np.arange(0.0, 360.0, 15.0)), np.radians(np.arange(0.0, 65.0, 5.0)),
                                   np.radians(np.arange(0.0, 360.0, 20.0)), indexing="ij")
    q = rotation_matrix(alpha.ravel(), beta.ravel(), "tilt") @ rotation_matrix(yaw.ravel(), 0.0, "paper")
    r = np.broadcast_to(np.asarray(position_m, dtype=float), (len(q), 3))
    return r, q, leg_lengths_m(r, q, geometry)


def solve_poses(lengths_m, geometry, seed=None):
    """Return ``(position (N, 3), rotation (N, 3, 3))``: the poses leg lengths ``(N, 6)`` reach on ``geometry``.

    Newton (:func:`~tracker.hexapod.kinematics.forward_kinematics`) from ``seed`` (a previous solution,
    ``(position, rotation)``), or from the nearest pose, in leg lengths, of a grid over tilts to 60 deg
    and every yaw at the home position. Raises :class:`~tracker.exceptions.KinematicsError` when the legs
    reach no pose near the workspace.
    """
    lengths = np.atleast_2d(np.asarray(lengths_m, dtype=float))
    if seed is None:
        r, q, table = _seed_table(geometry, geometry.home_position_m)
        nearest = np.argmin(((lengths[:, None, :] - table[None]) ** 2).sum(-1), axis=1)
        seed = (r[nearest], q[nearest])
    solution = forward_kinematics(lengths, geometry, seed[0], seed[1], tolerance_m=1e-12, max_iterations=40)
    return solution.position_m, solution.rotation


def camera_axes(state, rotation):
    """Return the camera's axes in ENU, ``(N, 3, 3)`` (columns x, y, z = boresight), for platform rotations ``Q``."""
    local = boresight_rotation(state.boresight_rad[0], state.boresight_rad[1], state.roll_rad)
    return state.enu_from_base @ np.asarray(rotation, dtype=float) @ local


def offsets_rad(axes, target_enu):
    """Return ``(dx, dy)`` ``(N, 2)`` of target directions ``(N, 3)`` ENU in camera axes ``(N, 3, 3)``, and ``s_c``."""
    s = np.einsum("nki,nk->ni", axes, np.asarray(target_enu, dtype=float))  # C^T s
    return np.stack([np.arctan2(s[:, 0], s[:, 2]), np.arctan2(s[:, 1], s[:, 2])], -1), s


def sighting_model(model, theta, lengths_m, target_enu, seed=None):
    """Return ``(predicted (N, 2) rad, jacobian (N, 2, 48), (position, rotation))`` of sightings.

    ``theta`` ``(48,)`` physical parameters (:class:`~tracker.calibrate.model.PlatformModel`), the legs the
    platform held ``(N, 6)`` and the target's apparent directions ``(N, 3)`` (ENU). The Jacobian: each
    parameter turns the camera frame by a small rotation ``dphi`` (ENU): the geometric ones through the
    platform's rotation at fixed legs (:func:`~tracker.hexapod.identification.pose_parameter_jacobian`), the
    mount's directly (through the left Jacobian of SO(3)), the boresight's and the roll about their axes;
    then ``ds_c = -(C^T dphi) x s_c`` and the derivatives of the two ``atan2``.
    """
    state = model.state(theta)
    position, rotation = solve_poses(lengths_m, state.geometry, seed)
    axes = camera_axes(state, rotation)
    predicted, s = offsets_rad(axes, target_enu)
    n = len(s)
    dphi = np.zeros((n, 3, K))  # rotation of the camera frame, ENU
    dtwist, _ = pose_parameter_jacobian(position, rotation, state.geometry)
    dphi[:, :, :N_GEOMETRIC] = state.enu_from_base @ dtwist[:, 3:6, :]
    dphi[:, :, MOUNT_SLICE] = left_jacobian(theta[MOUNT_SLICE])
    local_axes = boresight_angle_axes(state.boresight_rad, state.roll_rad)  # rows: b_x, b_y, roll; platform frame
    turned = state.enu_from_base @ rotation @ local_axes.T  # (N, 3, 3): columns in ENU
    dphi[:, :, BORESIGHT_SLICE] = turned[:, :, 0:2]
    dphi[:, :, ROLL_INDEX] = turned[:, :, 2]
    dphi_c = np.einsum("nki,nkj->nij", axes, dphi)  # C^T dphi, (N, 3, K)
    ds = -np.cross(dphi_c, s[:, :, None], axisa=1, axisb=1, axisc=1)  # (N, 3, K)
    sx, sy, sz = s[:, 0, None], s[:, 1, None], s[:, 2, None]
    jac = np.stack([(sz * ds[:, 0] - sx * ds[:, 2]) / (sx**2 + sz**2),
                    (sz * ds[:, 1] - sy * ds[:, 2]) / (sy**2 + sz**2)], axis=1)
    return predicted, jac, (position, rotation)


def pose_whitening(model, position_m, rotation):
    """Return ``J_0^-1`` ``(N, 6, 6)`` at measured poses on the drawing: legs' residuals -> pose error (m, rad).

    Raises :class:`~tracker.exceptions.KinematicsError` when a pose is singular (its leg residuals say nothing of
    the pose)."""
    return _inverse(jacobian(position_m, rotation, model.like))


def _inverse(jac):
    try:
        return np.linalg.inv(jac)
    except np.linalg.LinAlgError:
        raise KinematicsError("a measured pose is singular on the drawing: its leg residuals say nothing of "
                              "the pose") from None


def pose_residual_terms(unit_legs, distance_m, turned_joints, rotation, error):
    """Return ``(N, 6, 42)``: ``(dJ/dg) e`` of the pose error ``e`` ``(N, 6)`` held fixed, at poses whose unit
    legs, leg distances and ``Q p'_i`` are given (``(N, 6, 3)``, ``(N, 6)``, ``(N, 6, 3)``; batches broadcast).

    Row ``i`` of ``J e`` is ``u_i . v_i`` with ``v_i = e_r + e_w x Q p'_i``, so its derivatives are
    ``-(I - u_i u_i^T) v_i / d_i`` for the base joint and ``Q^T ((I - u_i u_i^T) v_i / d_i + u_i x e_w)`` for the
    platform joint; the offsets do not enter ``J``.
    """
    u, qp = unit_legs, turned_joints
    e = np.asarray(error, dtype=float)[..., None, :]
    v = e[..., :3] + np.cross(e[..., 3:], qp)
    across = (v - u * np.einsum("...ij,...ij->...i", u, v)[..., None]) / distance_m[..., None]
    platform = np.einsum("...ka,...ik->...ia", rotation, across + np.cross(u, e[..., 3:]))  # Q^T (...)
    out = np.zeros(u.shape[:-2] + (6, N_GEOMETRIC))
    leg = np.arange(6)
    for axis in range(3):
        out[..., leg, 3 * leg + axis] = -across[..., axis]
        out[..., leg, 18 + 3 * leg + axis] = platform[..., axis]
    return out


def pose_model(model, theta, lengths_m, position_m, rotation):
    """Return ``(pose error (N, 6), jacobian (N, 6, 48))`` of laser-tracker poses, in m and rad (not divided by sigma).

    ``pose error = J^-1 (c(r_m, Q_m; theta) - l)``: the measured pose less the one the legs reach on the
    parameters' geometry, to first order about the measured pose on that geometry (``J`` its kinematic
    Jacobian there), so that the residuals of a platform are the same whichever configuration states it (a
    fit's, and ``calibrate check`` of the configuration it wrote). Only the 42 geometric parameters enter;
    the Jacobian is exact: ``J^-1 (dc/dg - (dJ/dg) e)`` (:func:`pose_residual_terms`).
    """
    state = model.state(theta)
    g = state.geometry
    q = np.asarray(rotation, dtype=float)
    qp = np.swapaxes(q @ g.platform_joints_m().T, -1, -2)
    legs = np.asarray(position_m, dtype=float)[:, None, :] + qp - g.base_joints_m()
    distance = np.linalg.norm(legs, axis=-1)
    u = legs / distance[..., None]
    whitening = _inverse(jacobian_from_legs(u, qp))
    c = distance + g.leg_offsets()
    error = np.einsum("nij,nj->ni", whitening, c - np.asarray(lengths_m, dtype=float))
    dc, _ = leg_parameter_jacobian(position_m, rotation, g)
    jac = np.zeros(error.shape + (K,))
    jac[:, :, :N_GEOMETRIC] = whitening @ (dc - pose_residual_terms(u, distance, qp, q, error))
    return error, jac
