"""The calibration model (issue 15 item 2): its analytic Jacobians against central differences, its prior."""

import math

import numpy as np
import pytest

from tracker.calibrate.model import PlatformModel, mount_angles_deg
from tracker.calibrate.predict import pose_model, sighting_model, solve_poses
from tracker.cli.config import load_config
from tracker.exceptions import SettingError
from tracker.hexapod.attitude import rotation_matrix
from tracker.hexapod.calibration import Posterior, draw_errors, prior_covariance
from tracker.hexapod.identification import PARAMETERS, boresight_error_rows
from tracker.hexapod.kinematics import leg_lengths_m
from tracker.linalg import mount_rotation
from tracker.shipped import shipped_file


@pytest.fixture(scope="module")
def config():
    return load_config(shipped_file("config", "designed-example.toml"))


@pytest.fixture(scope="module")
def model(config):
    return PlatformModel.of(config.hexapod, config.station)


def poses(geometry, rng, n=5):
    q = rotation_matrix(rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 0.65, n), "tilt")
    r = np.array(geometry.home_position_m) + rng.normal(0, 0.01, (n, 3))
    return r, q


def central_differences(function, theta, spread, h=1e-6):
    columns = []
    for k in range(len(theta)):
        step = np.zeros(len(theta))
        step[k] = h * spread[k]
        columns.append((function(theta + step) - function(theta - step)) / (2 * step[k]))
    return np.stack(columns, -1)


def test_sighting_jacobian_matches_central_differences(model, rng):
    theta = model.physical(rng.normal(size=len(PARAMETERS)))  # a platform away from the drawing, mount turned
    assert np.linalg.norm(theta[42:45]) > 1e-4
    state = model.state(theta)
    r, q = poses(state.geometry, rng)
    legs = leg_lengths_m(r, q, state.geometry)
    s = state.enu_from_base @ q @ np.array([0.004, -0.003, 1.0])
    s /= np.linalg.norm(s, axis=1)[:, None]
    predicted, jac, (r_solved, q_solved) = sighting_model(model, theta, legs, s)
    assert np.allclose(q_solved, q, atol=1e-11) and np.allclose(r_solved, r, atol=1e-11)
    spread = np.sqrt(np.diag(model.prior))
    fd = central_differences(lambda t: sighting_model(model, t, legs, s, (r, q))[0], theta, spread)
    scaled = np.abs(jac) * spread
    assert scaled.max() > 1e-4
    assert np.max(np.abs(fd - jac) * spread) < 1e-6 * scaled.max()
    # the roll only turns the image about the boresight: no effect on a star at its centre
    on_axis = state.enu_from_base @ q @ state.geometry.boresight()
    _, jac0, _ = sighting_model(model, theta, legs, on_axis)
    assert np.max(np.abs(jac0[:, :, 47])) < 1e-12


def test_pose_jacobian_matches_central_differences(model, rng):
    theta = model.physical(rng.normal(size=len(PARAMETERS)))
    r, q = poses(model.like, rng)
    legs = leg_lengths_m(r, q, model.state(theta).geometry) + rng.normal(0, 1e-5, (len(r), 6))
    error, jac = pose_model(model, theta, legs, r, q)  # the whitening on theta's geometry: its derivative included
    spread = np.sqrt(np.diag(model.prior))
    fd = central_differences(lambda t: pose_model(model, t, legs, r, q)[0], theta, spread)
    assert np.max(np.abs(fd - jac) * spread) < 1e-6 * np.max(np.abs(jac) * spread)
    assert np.all(jac[:, :, 42:] == 0.0)  # a laser tracker sees neither the mount nor the boresight


def test_boresight_error_rows_match_the_exact_forward_kinematics(model, rng):
    g = model.like
    r, q = poses(g, rng)
    legs = leg_lengths_m(r, q, g)
    rows = boresight_error_rows(r, q, g)  # (N, 2, 47), mount rotation in the base frame
    theta0 = model.nominal_vector
    dp = rng.normal(size=len(PARAMETERS)) @ model.scale.T * 1e-3  # small: first order
    state = model.state(theta0 + dp)
    r1, q1 = solve_poses(legs, state.geometry, (r, q))
    base = model.enu_from_base_nominal
    n_true = (base.T @ state.enu_from_base) @ q1 @ state.geometry.boresight()  # base frame
    n0 = q @ g.boresight()
    from tracker.linalg import perpendicular_basis

    e1, e2 = perpendicular_basis(n0)
    exact = np.stack([np.einsum("ni,ni->n", n_true - n0, e1), np.einsum("ni,ni->n", n_true - n0, e2)], -1)
    d = dp[:47].copy()
    d[42:45] = base.T @ dp[42:45]  # the mount's rotation from ENU to base axes
    linear = rows @ d
    assert np.max(np.abs(exact - linear)) < 1e-3 * np.max(np.abs(linear))


def test_prior_is_the_covariance_of_the_drawn_errors(config, rng):
    hexapod = config.hexapod
    prior = prior_covariance(hexapod.geometry, hexapod.budget, hexapod.calibration)
    draws = draw_errors(hexapod.geometry, hexapod.budget, hexapod.calibration, rng, 40_000)
    sample = np.cov(draws.T)
    spread = np.sqrt(np.diag(prior))
    assert np.all(np.abs(draws) <= 4 * spread)  # bounded, uniform
    correlation_error = (sample - prior) / np.outer(spread, spread)
    assert np.max(np.abs(correlation_error)) < 0.03  # 40,000 draws: ~0.005 of standard error
    assert np.isclose(spread[42], math.radians(0.05) / math.sqrt(3))


def test_scaled_parameters_map_back(model, rng):
    x = rng.normal(size=(4, len(PARAMETERS)))
    assert np.allclose(model.scaled(model.physical(x)), x, atol=1e-9)


@pytest.mark.parametrize("yaw, tilt, azimuth", [(0.0, 0.0, 0.0), (12.5, 0.0, 0.0), (-30.0, 0.03, 123.0),
                                                (200.0, 15.0, 300.0)])
def test_mount_angles_invert_the_mount_rotation(yaw, tilt, azimuth):
    base_from_enu = mount_rotation(math.radians(yaw), math.radians(tilt), math.radians(azimuth))
    y, t, a = mount_angles_deg(base_from_enu.T)
    again = mount_rotation(math.radians(y), math.radians(t), math.radians(a))
    assert np.allclose(again, base_from_enu, atol=1e-14)
    assert math.isclose(t, tilt, abs_tol=1e-12)


@pytest.mark.parametrize("kwargs, message", [
    ({"parameters": ("b1_x_mm",)}, "give both parameters and covariance"),
    ({"parameters": ("b1_x_mm", "zz_mm"), "covariance": ((1.0, 0.0), (0.0, 1.0))}, "unknown parameter 'zz_mm'"),
    ({"parameters": ("b1_x_mm", "b1_y_mm"), "covariance": ((1.0, 0.5), (0.0, 1.0))}, "must be symmetric"),
    ({"parameters": ("b1_x_mm", "b1_y_mm"), "covariance": ((1.0, 2.0), (2.0, 1.0))}, "positive semi-definite"),
    ({"parameters": ("b1_x_mm", "b1_y_mm"), "covariance": ((1.0,),)}, "must be 2 x 2"),
])
def test_a_bad_posterior_is_refused(kwargs, message):
    with pytest.raises(SettingError, match=message):
        Posterior(**kwargs)
