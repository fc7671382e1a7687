import numpy as np
import pytest

from tracker.exceptions import KinematicsError
from tracker.hexapod.attitude import direction_from_angles, rotation_matrix
from tracker.hexapod.geometry import PlatformGeometry, joint_angles_rad
from tracker.hexapod.kinematics import condition_number, forward_kinematics, jacobian, leg_lengths_m
from tracker.linalg import rotation_from_vector


def test_joint_layout_uses_four_thirds_pi():
    phi = np.pi / 6
    theta = joint_angles_rad(phi)
    expected = [phi, 2 * np.pi / 3 - phi, 2 * np.pi / 3 + phi, 4 * np.pi / 3 - phi, 4 * np.pi / 3 + phi, -phi]
    assert np.allclose(theta, expected)
    # three pairs, each pair 2 phi wide, the pairs' centres 2 pi / 3 apart
    centres = [(theta[1] + theta[2]) / 2, (theta[3] + theta[4]) / 2, (theta[5] + theta[0]) / 2 + 2 * np.pi]
    assert np.allclose(np.diff(centres), 2 * np.pi / 3)
    assert np.allclose([theta[2] - theta[1], theta[4] - theta[3], theta[0] - theta[5]], 2 * phi)


def test_home_pose_legs_are_equal_and_match_closed_form(geometry):
    c = leg_lengths_m(np.array([geometry.home_position_m]), np.eye(3)[None], geometry)
    # leg 1: b = R_B (cos 30, sin 30, 0), p = (0,0,z) + R_p (cos 15, sin 15, 0)
    dx = np.cos(np.pi / 12) - 1.5 * np.cos(np.pi / 6)
    dy = np.sin(np.pi / 12) - 1.5 * np.sin(np.pi / 6)
    assert np.allclose(c, np.sqrt(dx**2 + dy**2 + 0.45**2), atol=1e-15)


def test_pure_z_translation_closed_form(geometry):
    z = np.linspace(0.2, 1.2, 11)
    r = np.stack([np.zeros_like(z), np.zeros_like(z), z], -1)
    c = leg_lengths_m(r, np.broadcast_to(np.eye(3), (11, 3, 3)), geometry)
    planar = np.hypot(*(geometry.platform_joints_m() - geometry.base_joints_m())[:, :2].T)
    assert np.allclose(c, np.sqrt(planar**2 + z[:, None] ** 2), atol=1e-15)


def test_symmetric_pairs_under_a_third_turn(geometry):
    # the layout has 3-fold symmetry: a pose turned by 2 pi / 3 permutes the legs by two places
    r = np.array([[0.02, -0.01, 0.47]])
    q = rotation_matrix(0.4, 0.3, "tilt")[None]
    turn = rotation_matrix(2 * np.pi / 3, 0.0, "paper")
    c = leg_lengths_m(r, q, geometry)
    c_turned = leg_lengths_m(r @ turn.T, turn @ q @ turn.T, geometry)  # joints map i -> i + 2
    assert np.allclose(np.roll(c, 2, axis=1), c_turned, atol=1e-14)


def test_batch_rows_equal_single_pose_calls(geometry, rng):
    r = rng.normal(0, 0.02, (7, 3)) + [0, 0, 0.45]
    q = rotation_matrix(rng.uniform(0, 6, 7), rng.uniform(0, 0.6, 7), "tilt")
    batch = leg_lengths_m(r, q, geometry)
    for i in range(7):
        assert np.array_equal(batch[i], leg_lengths_m(r[i:i + 1], q[i:i + 1], geometry)[0])


def test_jacobian_matches_central_differences(geometry, rng):
    n = 12
    r = rng.normal(0, 0.03, (n, 3)) + [0, 0, 0.45]
    q = rotation_matrix(rng.uniform(0, 6, n), rng.uniform(0, 0.6, n), "paper")
    jac = jacobian(r, q, geometry)
    h = 1e-6
    for k in range(6):
        twist = np.zeros(6)
        twist[k] = h
        plus = leg_lengths_m(r + twist[:3], rotation_from_vector(twist[3:]) @ q, geometry)
        minus = leg_lengths_m(r - twist[:3], rotation_from_vector(-twist[3:]) @ q, geometry)
        assert np.max(np.abs((plus - minus) / (2 * h) - jac[:, :, k])) < 1e-8


def test_condition_number_is_ratio_of_singular_values(geometry):
    q = rotation_matrix(np.array([0.0, 4.03]), np.array([0.0, 0.288]), "tilt")
    r = np.tile(geometry.home_position_m, (2, 1))
    jac = jacobian(r, q, geometry)
    s = np.linalg.svd(jac[0], compute_uv=False)
    cond = condition_number(jac)
    assert cond[0] == pytest.approx(s[0] / s[-1], rel=1e-12)
    assert cond[1] > 100 * cond[0]  # the tilt form's singular ring near beta = 0.29 rad


def test_inverse_then_forward_returns_the_pose(geometry, rng):
    n = 40
    r = rng.normal(0, 0.02, (n, 3)) + [0, 0, 0.45]
    q = rotation_matrix(rng.uniform(0, 6, n), rng.uniform(0, 0.2, n), "tilt")
    c = leg_lengths_m(r, q, geometry)
    seed_q = rotation_from_vector(rng.normal(0, 0.01, (n, 3))) @ q
    fk = forward_kinematics(c, geometry, r + rng.normal(0, 0.005, (n, 3)), seed_q)
    assert np.max(np.abs(fk.position_m - r)) < 1e-10
    assert np.max(np.abs(fk.rotation - q)) < 1e-10
    assert fk.iterations < 10


def test_forward_kinematics_fails_clearly_for_unreachable_lengths(geometry):
    r = np.array([geometry.home_position_m])
    with pytest.raises(KinematicsError, match="did not converge for 1 of 1 poses"):
        forward_kinematics(np.full((1, 6), 5.0) * [[1, 1, 1, 1, 1, 0.01]], geometry, r, np.eye(3)[None])


def test_joint_vectors_from_geometry(geometry):
    b = geometry.base_joints_m()
    assert np.allclose(np.hypot(b[:, 0], b[:, 1]), 1.5)
    assert np.allclose(b[:, 2], 0.0)
    p = geometry.platform_joints_m()
    assert np.allclose(np.hypot(p[:, 0], p[:, 1]), 1.0)
    assert np.allclose(direction_from_angles(0.0, 0.0), [0, 0, 1])


def test_geometry_rejects_nonpositive_radius():
    with pytest.raises(ValueError, match=r"base_radius_m: must be within \(0, 50\], got -1.5"):
        PlatformGeometry(base_radius_m=-1.5)
