import math

import numpy as np
import pytest

from tracker.hexapod.attitude import rotation_matrix
from tracker.hexapod.envelopes import (
    ELEMENTS,
    envelopes_m,
    orientation_accuracy_rad,
    paper_element_errors,
    paper_leg_error_m,
    sensitivities,
    transmission_matrices,
)
from tracker.hexapod.geometry import base_joints_m, platform_joints_m
from tracker.hexapod.kinematics import leg_vectors_m


def test_eq23_orientation_accuracy():
    assert abs(orientation_accuracy_rad(4e-3) * 1e3 - 3.5449124284) < 1e-9  # eq. (23)
    # ERRATA 3: eq. (21) literally grows as beta -> 0: 4.42 mrad at beta = 2 pi / 9
    assert orientation_accuracy_rad(4e-3, 2 * np.pi / 9) * 1e3 == pytest.approx(4.4215, abs=1e-4)


def test_table1_budget_in_si(budget):
    assert budget.position_m == pytest.approx((1e-3,) * 3)  # 0.1 cm
    assert budget.base_radius_m == pytest.approx(0.15e-3)
    assert budget.platform_radius_m == pytest.approx(0.1e-3)
    assert budget.theta_rad[1] == pytest.approx(1.747e-3)
    assert budget.eta_rad[2] == pytest.approx(1.743e-3)
    assert budget.orientation_rad == pytest.approx(3.5449124284e-3, abs=1e-13)


def _uvw(elements, geometry):
    """(U, V, W) of eqs. (12)-(14) for leg 1..6 from the thirteen elements taken as independent."""
    x, y, z, rb, rp, th, et, q11, q12, q21, q22, q31, q32 = elements
    u = x + q11 * rp * np.cos(et) + q12 * rp * np.sin(et) - rb * np.cos(th)
    v = y + q21 * rp * np.cos(et) + q22 * rp * np.sin(et) - rb * np.sin(th)
    w = z + q31 * rp * np.cos(et) + q32 * rp * np.sin(et)
    return np.array([u, v, w])


def test_transmission_matrix_entries_match_central_differences(geometry, rng):
    alpha, beta = rng.uniform(0, 6.2, 5), rng.uniform(0, 0.7, 5)
    q = rotation_matrix(alpha, beta, "paper")
    m = transmission_matrices(q, geometry)
    h = 1e-7
    for n in range(5):
        for leg in range(6):
            e0 = np.array([0.01, -0.02, 0.45, geometry.base_radius_m, geometry.platform_radius_m,
                           geometry.theta_rad[leg], geometry.eta_rad[leg], q[n, 0, 0], q[n, 0, 1], q[n, 1, 0],
                           q[n, 1, 1], q[n, 2, 0], q[n, 2, 1]])
            for k in range(13):
                step = np.zeros(13)
                step[k] = h
                fd = (_uvw(e0 + step, geometry) - _uvw(e0 - step, geometry)) / (2 * h)
                assert np.max(np.abs(fd - m[n, leg, :, k])) < 1e-8, (ELEMENTS[k], leg)


def test_errata2_sign_of_dv_dtheta(geometry):
    m = transmission_matrices(np.eye(3)[None], geometry)
    assert np.allclose(m[0, :, 1, 5], -geometry.base_radius_m * np.cos(geometry.theta_rad))


def test_sensitivities_match_central_differences_of_exact_model(geometry, rng):
    alpha, beta = rng.uniform(0, 6.2, 6), rng.uniform(0, 0.7, 6)
    r = np.array([0.01, 0.02, 0.46])
    for convention in ("paper", "tilt"):
        sens, c = sensitivities(r, alpha, beta, convention, geometry)
        h = 1e-7

        def lengths(dp, convention=convention):
            dx, dy, dz, drb, drp, dth, det, da, db = dp
            q = rotation_matrix(alpha + da, beta + db, convention)
            b = base_joints_m(geometry.base_radius_m + drb, geometry.theta_rad + dth)
            p = platform_joints_m(geometry.platform_radius_m + drp, geometry.eta_rad + det)
            legs = leg_vectors_m(np.broadcast_to(r + [dx, dy, dz], (6, 3)), q, b, p)
            return np.linalg.norm(legs, axis=-1)

        for j in range(9):
            step = np.zeros(9)
            step[j] = h
            fd = (lengths(step) - lengths(-step)) / (2 * h)
            # theta/eta steps move all six joints at once; each leg depends only on its own
            assert np.max(np.abs(fd - sens[..., j])) < 1e-8
        assert np.allclose(c, lengths(np.zeros(9)), atol=1e-15)


def _perturbed_lengths(geometry, budget, alpha, beta, r, convention, draws, rng):
    """Exact IK of the perturbed model, errors uniform within the budget: (draws, N, 6)."""
    tol = budget.parameter_tolerances()  # (6, 9)
    n = len(alpha)
    u = rng.uniform(-1, 1, (draws, 1, 6, 9)) * tol
    # position and radii and orientation are shared by the legs: use leg 1's draw for all
    for j in (0, 1, 2, 3, 4, 7, 8):
        u[..., j] = u[..., 0:1, j]
    q = rotation_matrix(alpha[None] + u[:, :, 0, 7], beta[None] + u[:, :, 0, 8], convention)  # (draws, N, 3, 3)
    b = base_joints_m(geometry.base_radius_m + u[:, :, 0, 3], geometry.theta_rad + u[:, :, :, 5])
    p = platform_joints_m(geometry.platform_radius_m + u[:, :, 0, 4], geometry.eta_rad + u[:, :, :, 6])
    pos = r + u[:, :, 0, 0:3]
    legs = pos[..., None, :] + np.einsum("dnjk,dnik->dnij", q, np.broadcast_to(p, (draws, n, 6, 3))) - b
    return np.linalg.norm(legs, axis=-1)


@pytest.mark.parametrize("convention", ["paper", "tilt"])
def test_monte_carlo_within_worst_and_consistent_with_rss(geometry, budget, rng, convention):
    alpha = np.array([0.0, 1.1, 2.5, 4.0, 5.5])
    beta = np.array([0.05, 0.3, 0.5, 0.65, 0.698])
    r = np.array(geometry.home_position_m)
    c, worst, rss = envelopes_m(r, alpha, beta, convention, geometry, budget)
    draws = 20000
    dc = _perturbed_lengths(geometry, budget, alpha, beta, r, convention, draws, rng) - c
    # second-order terms: (largest tolerance)^2 * (largest second derivative ~ 2 m) ~ 3.5e-3^2 * 2
    second_order_m = 2.0 * 2.0 * (3.6e-3) ** 2
    assert np.all(np.abs(dc).max(axis=0) <= worst + second_order_m)
    # the bound is nearly reached only at the vertices of the box: the sampled maximum is below it
    assert np.all(np.abs(dc).max(axis=0) > 0.5 * worst)
    # uniform errors on +-d have standard deviation d / sqrt(3): std of dc = rss / sqrt(3)
    std = dc.std(axis=0)
    assert np.allclose(std, rss / math.sqrt(3), rtol=0.05)


def test_paper_number_matches_a_scalar_transcription_of_the_text(geometry, budget):
    # eqs. (12)-(18) transcribed by hand, one leg and one pose at a time, no numpy broadcasting
    alpha, beta = 0.9, 0.4
    ca, sa, cb, sb = math.cos(alpha), math.sin(alpha), math.cos(beta), math.sin(beta)
    q = [[ca, -cb * sa, sa * sb], [sa, ca * cb, -ca * sb], [0.0, sb, cb]]
    dqa = [[-sa, -cb * ca, ca * sb], [ca, -sa * cb, sa * sb], [0.0, 0.0, 0.0]]
    dqb = [[0.0, sb * sa, sa * cb], [0.0, -ca * sb, -ca * cb], [0.0, cb, -sb]]
    d = budget.orientation_rad
    dq = [[(dqa[j][k] + dqb[j][k]) * d for k in range(3)] for j in range(3)]
    x, y, z = geometry.home_position_m
    rb, rp = geometry.base_radius_m, geometry.platform_radius_m
    expected = []
    for i in range(6):
        th, et = geometry.theta_rad[i], geometry.eta_rad[i]
        ce, se = math.cos(et), math.sin(et)
        u = x + q[0][0] * rp * ce + q[0][1] * rp * se - rb * math.cos(th)
        v = y + q[1][0] * rp * ce + q[1][1] * rp * se - rb * math.sin(th)
        w = z + q[2][0] * rp * ce + q[2][1] * rp * se
        c = math.sqrt(u * u + v * v + w * w)
        dx, dy, dz = budget.position_m
        drb, drp, dth, det = budget.base_radius_m, budget.platform_radius_m, budget.theta_rad[i], budget.eta_rad[i]
        du = (dx - math.cos(th) * drb + (q[0][0] * ce + q[0][1] * se) * drp + rb * math.sin(th) * dth
              + rp * (q[0][1] * ce - q[0][0] * se) * det + rp * ce * dq[0][0] + rp * se * dq[0][1])
        dv = (dy - math.sin(th) * drb + (q[1][0] * ce + q[1][1] * se) * drp - rb * math.cos(th) * dth
              + rp * (q[1][1] * ce - q[1][0] * se) * det + rp * ce * dq[1][0] + rp * se * dq[1][1])
        dw = (dz + (q[2][0] * ce + q[2][1] * se) * drp + rp * (q[2][1] * ce - q[2][0] * se) * det
              + rp * ce * dq[2][0] + rp * se * dq[2][1])
        expected.append((abs(u * du) + abs(v * dv) + abs(w * dw)) / c)
    got = paper_leg_error_m(geometry.home_position_m, alpha, beta, geometry, budget)
    assert np.allclose(got[0], expected, rtol=1e-13)


def test_paper_element_errors_layout(budget):
    e = paper_element_errors(np.array([0.3]), np.array([0.2]), budget)
    assert e.shape == (1, 6, 13)
    assert np.allclose(e[0, :, 5], budget.theta_rad)
    assert np.allclose(e[0, :, 6], budget.eta_rad)
