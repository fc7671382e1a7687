from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from tracker.hexapod.attitude import (
    Convention,
    angles_from_direction,
    direction_from_angles,
    rotation_derivatives,
    rotation_matrix,
    yaw_rad,
)
from tracker.linalg import rot_z

CONVENTIONS = list(Convention)


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_rotation_is_proper_and_points_along_direction(convention, rng):
    alpha = rng.uniform(0, 2 * np.pi, 50)
    beta = rng.uniform(0, np.pi / 2, 50)
    q = rotation_matrix(alpha, beta, convention)
    assert np.allclose(q @ np.swapaxes(q, -1, -2), np.eye(3), atol=1e-14)
    assert np.allclose(np.linalg.det(q), 1.0)
    assert np.allclose(q[..., :, 2], direction_from_angles(alpha, beta), atol=1e-15)


def test_paper_form_is_eq19_printed_matrix():
    a, b = 0.7, 0.3
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    printed = np.array([[ca, -cb * sa, sa * sb], [sa, ca * cb, -ca * sb], [0, sb, cb]])  # eq. (19)
    assert np.allclose(rotation_matrix(a, b, "paper"), printed, atol=1e-16)


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_expanded_form_equals_the_product_of_elementary_rotations(convention, rng):
    from tracker.linalg import rot_x

    alpha, beta = rng.uniform(-7, 7, 40), rng.uniform(-2, 2, 40)
    product = rot_z(alpha) @ rot_x(beta)
    if convention is Convention.TILT:
        product = product @ rot_z(-alpha)
    assert np.allclose(rotation_matrix(alpha, beta, convention), product, atol=1e-15)


def test_tilt_form_has_no_yaw_and_paper_form_yaws_by_alpha(rng):
    alpha = rng.uniform(0, 2 * np.pi, 20)
    beta = rng.uniform(0, 0.7, 20)
    tilt = rotation_matrix(alpha, beta, "tilt")
    # zero torsion: the rotation axis lies in the base plane, so q21 - q12 = 0
    assert np.allclose(tilt[:, 1, 0] - tilt[:, 0, 1], 0.0, atol=1e-15)
    paper = rotation_matrix(alpha, beta, "paper")
    assert np.allclose(paper, tilt @ rot_z(yaw_rad(alpha, "paper")), atol=1e-15)
    assert np.all(yaw_rad(alpha, "tilt") == 0.0)


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_rotation_derivatives_match_central_differences(convention, rng):
    alpha = rng.uniform(0, 2 * np.pi, 30)
    beta = rng.uniform(0, 0.7, 30)
    h = 1e-6
    d_alpha, d_beta = rotation_derivatives(alpha, beta, convention)
    fd_alpha = (rotation_matrix(alpha + h, beta, convention) - rotation_matrix(alpha - h, beta, convention)) / (2 * h)
    fd_beta = (rotation_matrix(alpha, beta + h, convention) - rotation_matrix(alpha, beta - h, convention)) / (2 * h)
    assert np.max(np.abs(d_alpha - fd_alpha)) < 1e-9
    assert np.max(np.abs(d_beta - fd_beta)) < 1e-9


@settings(max_examples=200, deadline=None)
@given(st.floats(0.0, 2 * np.pi, exclude_max=True), st.floats(1e-6, np.pi / 2))
def test_direction_round_trip_over_the_domain(alpha, beta):
    a, b = angles_from_direction(direction_from_angles(alpha, beta)[None])
    assert abs(b[0] - beta) < 1e-12
    assert abs(np.angle(np.exp(1j * (a[0] - alpha)))) < 1e-9


def test_straight_overhead_is_beta_zero():
    a, b = angles_from_direction(np.array([[0.0, 0.0, 1.0]]))
    assert b[0] == 0.0


def test_pass_through_zenith_has_no_jump():
    # a great circle through the zenith: the azimuth of the tilt turns by pi in one step
    t = np.linspace(-1, 1, 2001)
    tilt = 0.5 * t
    n = direction_from_angles(np.full_like(t, 1.0), tilt)  # signed tilt: passes the zenith at t = 0
    alpha, beta = angles_from_direction(n)
    assert np.max(np.abs(np.diff(alpha))) < 1e-12  # alpha constant along this pass
    assert np.max(np.abs(np.diff(beta))) < 1e-3 + 1e-12
    assert np.allclose(direction_from_angles(alpha, beta), n, atol=1e-15)
    for convention in CONVENTIONS:
        q = rotation_matrix(alpha, beta, convention)
        assert np.max(np.abs(np.diff(q, axis=0))) < 1e-3


def test_alpha_is_continuous_when_azimuth_wraps():
    alpha_true = np.linspace(0, 6 * np.pi, 500)
    n = direction_from_angles(alpha_true, np.full(500, 0.3))
    alpha, beta = angles_from_direction(n)
    assert np.allclose(alpha, alpha_true, atol=1e-12)
    assert np.allclose(beta, 0.3)
