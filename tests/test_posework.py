"""The batched pose work (tracker.hexapod.posework, tracker.hexapod.batched) against the per-function routes it
replaced in the plan: sensitivities and envelopes, LAPACK's eigenvalues and inverse, the exact zonotope over
every box vertex, joint_state; and the kernels alone against numpy on random inputs."""

from dataclasses import replace
import itertools

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from tracker.cli.config import load_config
from tracker.hexapod import batched
from tracker.hexapod.attitude import rotation_matrix
from tracker.hexapod.batched import comparators, omega_rows, symmetric_extremes, zonotope_max_norm_soa
from tracker.hexapod.boresight import boresight_rows, max_norm_over_box
from tracker.hexapod.envelopes import envelope_rss_m, envelope_worst_m, sensitivities
from tracker.hexapod.joints import JointAxis, joint_state
from tracker.hexapod.kinematics import condition_number, jacobian_from_legs
from tracker.hexapod.platform import Hexapod
from tracker.hexapod.posework import pose_work
from tracker.plan.budget import hexapod_geometry_error_rad


def platforms():
    paper = load_config("paper").hexapod
    designed = load_config("config/designed-example.toml").hexapod
    home = replace(designed, limits=replace(designed.limits, base_joint_axis=JointAxis.HOME,
                                            platform_joint_axis=JointAxis.HOME))
    return {"paper": paper, "designed": designed, "designed, home axes": home, "shipped": Hexapod()}


@pytest.fixture(scope="module")
def hexapods():
    return platforms()


def per_function(hexapod, alpha, beta, position):
    """The plan's pose chunk as it was before the batching (one LAPACK call a pose, argsort zonotopes)."""
    geometry, limits = hexapod.geometry, hexapod.limits
    sens, length = sensitivities(position, alpha, beta, hexapod.convention, geometry)
    q = rotation_matrix(alpha, beta, hexapod.convention)
    jac = jacobian_from_legs(sens[..., 0:3], np.swapaxes(q @ geometry.platform_joints_m().T, 1, 2))
    across = boresight_rows(jac, q[:, :, 2])
    error = max_norm_over_box(across * hexapod.actuator_tolerance_m)
    state = joint_state(position, q, geometry.base_joints_m(), geometry.platform_joints_m(), geometry.home_position_m,
                        limits.base_joint_axis, limits.platform_joint_axis)
    return (length, envelope_worst_m(sens, hexapod.budget), envelope_rss_m(sens, hexapod.budget),
            condition_number(jac), np.where(np.isfinite(error), error, np.inf),
            hexapod_geometry_error_rad(sens, across, hexapod.budget), state)


@pytest.mark.parametrize("name", list(platforms()))
def test_pose_work_is_the_per_function_route(hexapods, name):
    hexapod = hexapods[name]
    rng = np.random.default_rng(7)
    n = 3000
    alpha = rng.uniform(0.0, 2.0 * np.pi, n)
    beta = rng.uniform(0.0, hexapod.limits.beta_max_rad, n)
    position = np.asarray(hexapod.geometry.home_position_m, dtype=float)
    work = pose_work(alpha, beta, position, hexapod)
    length, worst, rss, condition, error, geometry_error, state = per_function(hexapod, alpha, beta,
                                                                                np.broadcast_to(position, (n, 3)))
    assert np.array_equal(work.length_m, length)  # bit for bit: the plan differentiates them
    np.testing.assert_allclose(work.worst_m, worst, rtol=1e-13, atol=0)
    np.testing.assert_allclose(work.rss_m, rss, rtol=1e-13, atol=0)
    # eigenvalues to eps |A|: the condition number to eps kappa^2 relative
    np.testing.assert_allclose(work.condition, condition, rtol=max(1e-12, 1e-15 * condition.max() ** 2))
    np.testing.assert_allclose(work.pointing_error_rad, error, rtol=1e-11 * max(1.0, condition.max()))
    np.testing.assert_allclose(work.geometry_error_rad, geometry_error, rtol=1e-11 * max(1.0, condition.max()))
    for field in ("base_angle_rad", "platform_angle_rad", "pair_distance_m", "nearest_leg_m",
                  "platform_joint_height_m"):
        np.testing.assert_allclose(getattr(work.joints, field), getattr(state, field), rtol=1e-12, atol=1e-15,
                                   err_msg=field)


def test_pose_work_at_a_singular_pose_is_infinite_not_nan():
    paper = load_config("paper").hexapod  # R_B 1.5 m, R_p 1 m: at z = 0 every leg lies in the base plane
    work = pose_work(np.zeros(2), np.zeros(2), (0.0, 0.0, 0.0), paper)
    _, _, _, condition, error, geometry_error, _ = per_function(paper, np.zeros(2), np.zeros(2), np.zeros((2, 3)))
    assert np.all(work.condition > 1e12) and np.all(condition > 1e12)
    assert np.all(np.isinf(work.pointing_error_rad)) and np.all(np.isinf(work.geometry_error_rad))
    assert np.all(np.isinf(error)) and np.all(np.isinf(geometry_error))


def test_the_sorting_network_sorts_every_zero_one_input():
    # the 0-1 principle: a comparator network that sorts every 0/1 sequence sorts every sequence
    for k in (2, 3, 6, 8, 9, 14):
        network = comparators(k)
        for bits in itertools.product((0, 1), repeat=k):
            v = list(bits)
            for i, j in network:
                if v[j] < v[i]:
                    v[i], v[j] = v[j], v[i]
            assert v == sorted(bits), (k, bits)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 20), st.integers(0, 2**32 - 1))
def test_zonotope_kernel_is_the_farthest_box_vertex(k, seed):
    rng = np.random.default_rng(seed)
    g = rng.normal(size=(50, 2, k)) * rng.uniform(0.0, 3.0, size=(50, 1, k))
    g[:5, :, 0] = 0.0  # a zero generator and parallel ones
    if k > 1:
        g[5:10, :, 1] = -2.0 * g[5:10, :, 0]
    fast = zonotope_max_norm_soa(g[:, 0, :].T, g[:, 1, :].T)
    np.testing.assert_allclose(fast, max_norm_over_box(g), rtol=1e-13)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 12.0))
def test_extremes_are_lapacks(seed, log_spread):
    rng = np.random.default_rng(seed)
    basis = np.linalg.qr(rng.normal(size=(20, 6, 6)))[0]
    values = np.exp(rng.uniform(0.0, log_spread, size=(20, 6)))  # condition up to e^12
    a = np.einsum("nij,nj,nkj->nik", basis, values, basis)
    low, high = symmetric_extremes({(i, j): a[:, i, j] for i in range(6) for j in range(i, 6)})
    exact = np.linalg.eigvalsh(a)
    scale = np.abs(exact).max(axis=1)
    assert np.all(np.abs(low - exact[:, 0]) <= 1e-13 * scale)
    assert np.all(np.abs(high - exact[:, -1]) <= 1e-13 * scale)


def _upper(a):
    return {(i, j): a[:, i, j].copy() for i in range(a.shape[1]) for j in range(i, a.shape[1])}


def _with_spectrum(rng, values):
    basis = np.linalg.qr(rng.normal(size=values.shape + (values.shape[1],)))[0]
    return np.einsum("nij,nj,nkj->nik", basis, values, basis)


@pytest.mark.parametrize("size", [2, 3, 6])
def test_the_tridiagonal_form_keeps_the_spectrum_and_the_sturm_counts_count(size):
    rng = np.random.default_rng(size)
    a = rng.normal(size=(200, size, size))
    a = a + np.swapaxes(a, 1, 2)
    d, e2 = batched.tridiagonal(_upper(a), size)
    t = np.zeros_like(a)
    idx = np.arange(size)
    t[:, idx, idx] = d.T
    t[:, idx[:-1], idx[1:]] = t[:, idx[1:], idx[:-1]] = np.sqrt(e2).T
    exact = np.linalg.eigvalsh(a)
    np.testing.assert_allclose(np.linalg.eigvalsh(t), exact, atol=1e-13 * np.abs(exact).max())
    # between consecutive eigenvalues the count is the eigenvalues' index
    for k in range(size + 1):
        shift = exact[:, 0] - 1.0 if k == 0 else (exact[:, -1] + 1.0 if k == size else
                                                  0.5 * (exact[:, k - 1] + exact[:, k]))
        assert np.all(batched.eigenvalues_below(d, e2, shift) == k)


@pytest.mark.parametrize("spectrum", ["sixfold within 1e-7", "sixfold exactly", "double ends", "triple ends",
                                      "one zero", "singular by 1e-14", "spread 1e8"])
def test_extremes_of_clusters_multiples_and_near_singular_matrices_are_lapacks(spectrum):
    # what Laguerre's iteration finds hard: multiple extremes (linear convergence), clusters tighter than its
    # rounding (a step can land inside), eigenvalues at zero; LAPACK's eigvalsh is the plain route
    rng = np.random.default_rng(11)
    n = 400
    values = {"sixfold within 1e-7": 2.0 + 1e-7 * rng.uniform(size=(n, 6)),
              "sixfold exactly": np.full((n, 6), 3.0),
              "double ends": np.repeat(rng.uniform(0.5, 1.0, (n, 3)) * [1.0, 3.0, 9.0], 2, axis=1),
              "triple ends": np.repeat(rng.uniform(0.5, 1.0, (n, 2)) * [1.0, 5.0], 3, axis=1),
              "one zero": np.concatenate([np.zeros((n, 1)), rng.uniform(0.1, 4.0, (n, 5))], axis=1),
              "singular by 1e-14": np.concatenate([np.full((n, 1), 1e-14), rng.uniform(0.1, 4.0, (n, 5))], axis=1),
              "spread 1e8": np.exp(rng.uniform(0.0, np.log(1e8), (n, 6)))}[spectrum]
    a = _with_spectrum(rng, values)
    low, high = symmetric_extremes(_upper(a))
    exact = np.linalg.eigvalsh(a)
    scale = np.abs(exact).max(axis=1)
    assert np.all(np.abs(low - exact[:, 0]) <= 1e-13 * scale)
    assert np.all(np.abs(high - exact[:, -1]) <= 1e-13 * scale)


def test_extremes_of_the_gram_matrices_of_near_singular_poses_are_lapacks():
    # the paper's platform lowered towards z = 0, where every leg lies in the base plane: condition to ~1e5
    paper = load_config("paper").hexapod
    rng = np.random.default_rng(5)
    n = 2000
    alpha, beta = rng.uniform(0.0, 2.0 * np.pi, n), rng.uniform(0.0, 0.5, n)
    z = np.asarray(paper.geometry.home_position_m)[2] * np.exp(rng.uniform(np.log(1e-4), 0.0, n))
    position = np.stack([np.zeros(n), np.zeros(n), z], axis=1)
    sens, _ = sensitivities(position, alpha, beta, paper.convention, paper.geometry)
    q = rotation_matrix(alpha, beta, paper.convention)
    jac = jacobian_from_legs(sens[..., 0:3], np.swapaxes(q @ paper.geometry.platform_joints_m().T, 1, 2))
    gram = np.swapaxes(jac, 1, 2) @ jac
    low, high = symmetric_extremes(_upper(gram))
    exact = np.linalg.eigvalsh(gram)
    assert np.sqrt(exact[:, -1] / exact[:, 0]).max() > 1e4  # the sample reaches near-singular poses
    scale = np.abs(exact).max(axis=1)
    assert np.all(np.abs(low - exact[:, 0]) <= 1e-13 * scale)
    assert np.all(np.abs(high - exact[:, -1]) <= 1e-13 * scale)


def test_extremes_of_non_finite_matrices_are_nan():
    a = np.tile(np.eye(6), (3, 1, 1))
    a[1, 2, 4] = a[1, 4, 2] = np.nan
    a[2, 0, 0] = np.inf
    low, high = symmetric_extremes(_upper(a))
    assert low[0] == 1.0 and high[0] == 1.0
    assert np.isnan(low[1]) and np.isnan(high[1])
    assert not np.isfinite(high[2])


def test_omega_rows_are_the_inverse_rows():
    rng = np.random.default_rng(3)
    jac = rng.normal(size=(500, 6, 6))
    rows, gram = omega_rows(tuple(np.ascontiguousarray(jac[:, :, k].T) for k in range(6)))
    inverse = np.linalg.inv(jac)
    kappa = np.linalg.cond(jac)
    for k in range(3):
        err = np.abs(rows[k].T - inverse[:, 3 + k, :]).max(axis=1) / np.abs(inverse).max(axis=(1, 2))
        assert np.all(err <= 1e-14 * kappa)
    np.testing.assert_allclose(gram[0, 5], np.einsum("ni,ni->n", jac[:, :, 0], jac[:, :, 5]), rtol=1e-12,
                               atol=1e-14)
