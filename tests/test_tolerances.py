import itertools

import numpy as np
import pytest

from tracker.hexapod.attitude import rotation_matrix
from tracker.hexapod.boresight import max_norm_over_box, pointing_generators, worst_pointing_error_rad
from tracker.hexapod.envelopes import envelopes_m, paper_leg_error_m
from tracker.hexapod.kinematics import forward_kinematics, leg_lengths_m
from tracker.hexapod.tolerances import (
    Domain,
    SearchRanges,
    analyse,
    envelope_maxima,
    paper_minima,
    search,
    security_factor,
)
from tracker.linalg import angle_between_rad


def test_zonotope_maximum_equals_brute_force_over_vertices(rng):
    g = rng.normal(size=(40, 2, 7))
    g[:5, :, 1] = 3.0 * g[:5, :, 0]  # parallel generators
    g[5:10, :, 2] = 0.0  # a zero generator
    vertices = np.array([g @ np.array(s, float) for s in itertools.product([-1, 1], repeat=7)])
    brute = np.hypot(vertices[..., 0], vertices[..., 1]).max(axis=0)
    assert np.allclose(max_norm_over_box(g), brute, rtol=1e-13)


@pytest.fixture(scope="module")
def coarse():
    return Domain(alpha_steps=120, beta_steps=29)


def test_paper_minima_are_global_over_a_finer_independent_grid(geometry, budget, coarse):
    found = paper_minima(geometry.home_position_m, geometry, budget, coarse)
    alpha, beta = np.meshgrid(np.linspace(0, 2 * np.pi, 1441), np.linspace(0, 2 * np.pi / 9, 201))
    a, b = alpha.ravel(), beta.ravel()
    dense = np.min([paper_leg_error_m(geometry.home_position_m, a[k:k + 20000], b[k:k + 20000], geometry, budget)
                    .min(axis=0) for k in range(0, len(a), 20000)], axis=0)  # in blocks: memory
    # refined from a coarse grid, never above the dense grid minimum; below it by at most what the
    # V-shaped kinks can hide between dense grid points (slope ~1e-2 m/rad, half-step 2.2e-3 rad)
    assert np.all(found.value_m <= dense + 1e-12)
    assert np.all(found.value_m > dense - 3e-5)
    # locally optimal: no random point in a small box around the minimum is lower
    rng = np.random.default_rng(5)
    for leg in range(6):
        da, db = rng.uniform(-1e-3, 1e-3, (2, 2000))
        a = found.alpha_rad[leg] + da
        b = np.clip(found.beta_rad[leg] + db, 0.0, 2 * np.pi / 9)
        near = paper_leg_error_m(geometry.home_position_m, a, b, geometry, budget)[:, leg]
        assert near.min() >= found.value_m[leg] - 1e-12
    # and it is the value at the reported location
    at = paper_leg_error_m(geometry.home_position_m, found.alpha_rad, found.beta_rad, geometry, budget)
    assert np.allclose(np.diag(at), found.value_m, rtol=1e-12)
    assert np.all((found.beta_rad >= 0) & (found.beta_rad <= 2 * np.pi / 9 + 1e-15))


def test_envelope_maxima_are_above_the_grid(geometry, budget, coarse):
    worst, rss = envelope_maxima(geometry.home_position_m, geometry, budget, coarse, "tilt")
    alpha, beta = coarse.grid()
    _, w, r = envelopes_m(geometry.home_position_m, alpha.ravel(), beta.ravel(), "tilt", geometry, budget)
    assert np.all(worst.value_m >= w.max(axis=0) - 1e-15)
    assert np.all(rss.value_m >= r.max(axis=0) - 1e-15)
    assert np.all(worst.value_m < 1.01 * w.max(axis=0))
    assert np.all(rss.value_m < 1.01 * r.max(axis=0))


def test_linear_pointing_error_agrees_with_newton_forward_kinematics(geometry):
    # the worst vertex of the leg errors, applied to the exact model through Newton FK
    alpha, beta = np.array([0.3, 2.0, 4.5]), np.array([0.1, 0.55, 0.68])
    tolerance = 1e-6  # small: first order must hold to ~1e-6 relative
    generators, _ = pointing_generators(geometry.home_position_m, alpha, beta, "tilt", geometry, tolerance)
    linear = max_norm_over_box(generators)
    q = rotation_matrix(alpha, beta, "tilt")
    r = np.tile(geometry.home_position_m, (3, 1))
    c = leg_lengths_m(r, q, geometry)
    worst = np.zeros(3)
    for signs in itertools.product([-1.0, 1.0], repeat=6):
        fk = forward_kinematics(c + tolerance * np.array(signs), geometry, r, q)
        worst = np.maximum(worst, angle_between_rad(fk.rotation[:, :, 2], q[:, :, 2]))
    assert np.allclose(worst, linear, rtol=1e-4)


def test_geometry_errors_enlarge_the_pointing_error(geometry, budget):
    alpha, beta = np.array([0.3, 2.0]), np.array([0.1, 0.55])
    alone, _ = worst_pointing_error_rad(geometry.home_position_m, alpha, beta, "tilt", geometry, 0.15e-3)
    total, _ = worst_pointing_error_rad(geometry.home_position_m, alpha, beta, "tilt", geometry, 0.15e-3, budget)
    assert np.all(total > alone)


def test_security_factors_of_the_paper():
    assert round(100 * security_factor(0.15e-3, 0.186e-3), 2) == 19.35
    assert round(100 * security_factor(0.10e-3, 0.186e-3), 2) == 46.24


def test_analysis_report(geometry, budget, coarse):
    report = analyse(geometry, budget, coarse, "tilt", geometry.home_position_m, [0.15e-3, 0.10e-3], 100.0)
    p15, p10 = report.pointing
    assert 0.0 < p15.fraction_within_budget < p10.fraction_within_budget <= 1.0
    assert p15.fraction_within_budget_with_geometry <= p15.fraction_within_budget
    assert p15.worst_pointing_rad == pytest.approx(1.5 * p10.worst_pointing_rad)  # linear in the tolerance
    assert report.paper_map_m.shape == (29, 120, 6)
    assert report.conditioning.max_condition > 100.0  # the tilt form's singular ring


def test_search_over_position_reaches_at_least_the_fixed_position_values(geometry, budget):
    domain = Domain(alpha_steps=36, beta_steps=9)
    ranges = SearchRanges((-0.02, 0.02), (-0.02, 0.02), (0.43, 0.47), steps=(36, 5, 3, 3, 3), starts=1)
    paper, worst = search(geometry, budget, domain, ranges, "tilt")
    fixed = paper_minima(geometry.home_position_m, geometry, budget, domain)
    assert np.all(paper.value_m <= fixed.value_m + 1e-9)
    assert np.all(np.abs(paper.position_m[:, :2]) <= 0.02 + 1e-12)
    at = paper_leg_error_m(paper.position_m, paper.alpha_rad, paper.beta_rad, geometry, budget)
    assert np.allclose(np.diag(at), paper.value_m, rtol=1e-10)


def test_lockstep_nelder_mead_is_scipys_run_for_run():
    # scipy's own minimize from each start is the independent route: same vertex, same value, to the bit;
    # the objective has kinks (an absolute value) and minima on the box boundary, like the paper's number
    from scipy.optimize import minimize

    from tracker.hexapod.simplex import minimise

    rng = np.random.default_rng(17)
    centre = rng.uniform(-1.0, 1.0, (9, 3))
    x0 = rng.uniform(-1.0, 1.0, (9, 3))
    x0[0] = 0.0  # zero coordinates: scipy's other initial step
    lower, upper = x0 - 0.6, x0 + 0.6
    upper[1, 2] = x0[1, 2]  # a start on its upper bound: the initial simplex is reflected into the box
    lower[2], upper[2] = -np.inf, np.inf

    def one(x, run):
        return np.abs(x[..., 0] - centre[run, 0]) + (x[..., 1] - centre[run, 1]) ** 2 + np.sin(3 * x[..., 2] + run)

    x, value = minimise(lambda x, runs: one(x, runs), x0, lower, upper, xatol=1e-9, fatol=1e-15, maxiter=4000)
    for run in range(len(x0)):
        expected = minimize(lambda v, run=run: float(one(v, run)), x0[run], method="Nelder-Mead",
                            bounds=list(zip(lower[run], upper[run])),
                            options={"xatol": 1e-9, "fatol": 1e-15, "maxiter": 4000})
        assert np.array_equal(x[run], expected.x) and value[run] == expected.fun, run
    assert np.any(x == upper) and np.any(x == lower)  # some minima on the boundary, as the test means


def test_lockstep_nelder_mead_on_the_papers_number_is_scipys(geometry, budget):
    # the real objective, whose kinks make runs contract and shrink: every run as scipy's, to the bit (each
    # point's value is computed elementwise, so the batch does not change it)
    from scipy.optimize import minimize

    from tracker.hexapod.simplex import minimise

    legs = np.repeat(np.arange(6), 2)
    x0 = np.stack([np.linspace(0.1, 6.0, 12), np.linspace(0.0, 2 * np.pi / 9, 12)], -1)
    lower, upper = np.maximum(x0 - 0.05, [-np.inf, 0.0]), np.minimum(x0 + 0.05, [np.inf, 2 * np.pi / 9])

    def paper(x, runs):
        return paper_leg_error_m(geometry.home_position_m, x[:, 0], x[:, 1], geometry, budget)[
            np.arange(len(runs)), legs[runs]]

    x, value = minimise(paper, x0, lower, upper, xatol=1e-9, fatol=1e-15, maxiter=4000)
    for run in range(len(x0)):
        expected = minimize(lambda v, run=run: float(paper(v[None], np.array([run]))[0]), x0[run],
                            method="Nelder-Mead", bounds=list(zip(lower[run], upper[run])),
                            options={"xatol": 1e-9, "fatol": 1e-15, "maxiter": 4000})
        assert np.array_equal(x[run], expected.x) and value[run] == expected.fun, run
