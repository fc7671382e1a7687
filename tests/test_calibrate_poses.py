"""Laser-tracker poses end to end (issue 15 item 3): parse, plan, simulate, fit, check, the covariance itself."""

import json
import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from tracker.calibrate.fit import PoseProblem, fit, fit_poses_batch
from tracker.calibrate.measurements import PoseRows, format_poses, parse_measurements, rotation_from_uvw
from tracker.calibrate.model import PlatformModel
from tracker.calibrate.observe import candidate_poses, greedy_d_optimal, order_short_slews
from tracker.calibrate.simulate import drawn_truth, simulate_poses
from tracker.cli.config import load_config
from tracker.exceptions import MeasurementError
from tracker.hexapod.kinematics import leg_lengths_m
from tracker.record.export import uvw_from_rotation
from tracker.shipped import shipped_file

from helpers import run

DESIGNED = str(shipped_file("config", "designed-example.toml"))
SIGMA_M, SIGMA_RAD = 20e-6, 20e-6
CHI2_3_AT_3_SIGMA = 14.156  # chi-square of 3 degrees of freedom at the two-sided Gaussian 3-sigma tail (99.73 %)


@pytest.fixture(scope="module")
def config():
    return load_config(DESIGNED)


@pytest.fixture(scope="module")
def model(config):
    return PlatformModel.of(config.hexapod, config.station)


@pytest.fixture(scope="module")
def schedule(config, model):
    """40 D-optimal poses of 600 reachable candidates."""
    hexapod = config.hexapod
    r, q = candidate_poses(hexapod, np.random.default_rng(11), 600, 0.05, math.radians(10.0))
    legs = leg_lengths_m(r, q, hexapod.geometry)
    rows = PoseRows("candidates", np.arange(len(r)), None, legs, r, q, np.full(len(r), SIGMA_M),
                    np.full(len(r), SIGMA_RAD))
    _, jac = PoseProblem(model, rows).residuals(model.nominal_vector)
    chosen = greedy_d_optimal(jac @ model.scale, 40)
    return legs[chosen], r[chosen], q[chosen]


def test_uvw_angles_are_the_exports(rng):
    u, v, w = rng.uniform(-0.5, 0.5, (3, 9))
    back = uvw_from_rotation(rotation_from_uvw(u, v, w))
    assert np.allclose(np.stack(back), [u, v, w], atol=1e-14)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(500, 1500), st.floats(-80, 80), st.floats(-5, 5), st.floats(0.001, 1)),
                min_size=1, max_size=5))
def test_written_poses_read_back(values):
    n = len(values)
    legs = np.array([[v[0] + k for k in range(6)] for v in values]) / 1000.0
    position = np.array([[v[1], -v[1], 900.0 + v[1]] for v in values]) / 1000.0
    rotation = rotation_from_uvw(*np.radians([[v[2] for v in values], [-v[2] for v in values], [2 * v[2] for v in
                                                                                                  values]]))
    rows = PoseRows("x", np.arange(n) + 1, None, legs, position, rotation, np.array([v[3] for v in values]) / 1e3,
                    np.radians([v[3] for v in values]))
    again = parse_measurements(format_poses(rows, ["a comment"]), "x.csv")
    assert np.allclose(again.lengths_m, legs, atol=1e-9) and np.allclose(again.position_m, position, atol=1e-9)
    assert np.allclose(again.rotation, rotation, atol=1e-10) and np.allclose(again.sigma_m, rows.sigma_m, rtol=1e-8)
    assert again.line.tolist() == list(range(3, 3 + n))  # the comment, the header, then the rows


HEADER = "l1_mm,l2_mm,l3_mm,l4_mm,l5_mm,l6_mm,x_mm,y_mm,z_mm,u_deg,v_deg,w_deg,sigma_mm,sigma_deg"
ROW = "1000,1000,1000,1000,1000,1000,0,0,977.5,0,0,0,0.02,0.001"


@pytest.mark.parametrize("text, message", [
    ("", "poses.csv: no header row"),
    (HEADER + "\n", "poses.csv:1: a header and no rows"),
    (HEADER + "\n" + ROW + "\n" + ROW.replace("977.5", "abc") + "\n", "poses.csv:3: z_mm: not a number: 'abc'"),
    (HEADER + "\n" + ROW + ",7\n", "poses.csv:2: 15 fields, the header has 14"),
    (HEADER.replace("sigma_deg", "sigma_dg") + "\n" + ROW + "\n",
     "poses.csv:1: unknown column 'sigma_dg' (did you mean sigma_deg?)"),
    (HEADER.replace(",l4_mm", "") + "\n" + ROW[5:] + "\n", "poses.csv:1: missing column l4_mm"),
    (HEADER + "\n# a comment\n" + ROW.replace("0.02,", "0,") + "\n", "poses.csv:3: sigma_mm: must be > 0, got 0"),
    (HEADER + "\n" + ROW.replace("1000,", "-1,", 1) + "\n", "poses.csv:2: leg lengths must be > 0 mm"),
    (HEADER + "\n" + ROW.replace("977.5", "nan") + "\n", "poses.csv:2: z_mm: must be finite"),
])
def test_a_malformed_file_is_one_error_naming_file_and_line(text, message):
    with pytest.raises(MeasurementError) as info:
        parse_measurements(text, "poses.csv")
    assert str(info.value).startswith(message), str(info.value)
    assert "\n" not in str(info.value)


def test_rx_ry_rz_are_the_same_angles():
    a = parse_measurements(HEADER + "\n" + ROW.replace(",0,0,0,", ",1,2,3,") + "\n", "a.csv")
    b = parse_measurements(HEADER.replace("u_deg,v_deg,w_deg", "rx_deg,ry_deg,rz_deg") + "\n"
                           + ROW.replace(",0,0,0,", ",1,2,3,") + "\n", "b.csv")
    assert np.array_equal(a.rotation, b.rotation)


def test_slews_are_ordered_short(rng):
    import itertools

    def path(points, start, order):
        p = np.vstack([start[None], points[list(order)]])
        return np.max(np.abs(np.diff(p, axis=0)), axis=1).sum()

    for _ in range(5):  # against every order of 7 poses
        points = rng.uniform(0.6, 1.2, (7, 6))
        start = points.mean(axis=0)
        order = order_short_slews(points, start)
        assert sorted(order.tolist()) == list(range(7))
        best = min(path(points, start, o) for o in itertools.permutations(range(7)))
        assert path(points, start, order) <= 1.15 * best


def test_the_batch_fit_is_the_least_squares_fit(model, config, schedule):
    legs, r, q = schedule
    data = []
    for seed in range(3):
        truth = drawn_truth(model, config.hexapod, np.random.default_rng(seed))
        data.append(simulate_poses(model, truth, legs, (r, q), SIGMA_M, SIGMA_RAD, np.random.default_rng(50 + seed)))
    theta, covariance = fit_poses_batch(model, np.stack([d.lengths_m for d in data]),
                                        np.stack([d.position_m for d in data]), np.stack([d.rotation for d in data]),
                                        SIGMA_M, SIGMA_RAD)
    for k, d in enumerate(data):
        f = fit(PoseProblem(model, d), model)
        assert np.allclose(f.theta, theta[k], rtol=0, atol=1e-9)  # 1 nm, where the posterior sigma is >= 5 um
        spread = np.sqrt(np.diag(covariance[k]))
        assert np.max(np.abs(f.covariance - covariance[k]) / np.outer(spread, spread)) < 1e-9
        after = np.sqrt((f.residual_after**2).mean())
        assert 0.8 < after < 1.05  # noise left: sqrt(1 - 42 / 240) ~ 0.91
        assert np.sqrt((f.residual_before**2).mean()) > 20


def test_the_posterior_covariance_covers_100_seeded_truths(model, config, schedule):
    """Issue 15's calibration test of the covariance: 40 poses at 20 um / 20 urad, 100 truths."""
    legs, r, q = schedule
    truths, data = [], []
    for seed in range(100):
        truth = drawn_truth(model, config.hexapod, np.random.default_rng(1000 + seed))
        truths.append(truth)
        data.append(simulate_poses(model, truth, legs, (r, q), SIGMA_M, SIGMA_RAD, np.random.default_rng(2000 + seed)))
    theta, covariance = fit_poses_batch(model, np.stack([d.lengths_m for d in data]),
                                        np.stack([d.position_m for d in data]), np.stack([d.rotation for d in data]),
                                        SIGMA_M, SIGMA_RAD)
    error = theta - np.array(truths)
    d2 = np.empty((100, 12))  # each joint's Mahalanobis distance squared under its 3 x 3 posterior block
    for j in range(12):
        e = error[:, 3 * j:3 * j + 3]
        block = covariance[:, 3 * j:3 * j + 3, 3 * j:3 * j + 3]
        d2[:, j] = np.einsum("bi,bi->b", e, np.linalg.solve(block, e[..., None])[..., 0])
    all_within = np.all(d2 <= CHI2_3_AT_3_SIGMA, axis=1)
    assert all_within.mean() >= 0.95  # every joint of the truth within 3 sigma for >= 95 % of the truths
    assert 2.6 < d2.mean() < 3.4  # chi-square of 3: the covariance neither too tight nor too loose
    z = error[:, 36:42] / np.sqrt(np.diagonal(covariance, axis1=1, axis2=2)[:, 36:42])  # the leg offsets
    assert 0.85 < z.std() < 1.15
    sigma_um = np.sqrt(np.diagonal(covariance[0])[:36]) * 1e6
    assert sigma_um.max() < 300 and sigma_um.min() > 5  # tens of micrometres where the drawing said 600


def test_plan_simulate_fit_check_end_to_end(tmp_path, capsys):
    schedule, measured, truth, calibrated = (tmp_path / n for n in ("poses.csv", "m.csv", "truth.toml", "cal.toml"))
    code, out, err = run(capsys, "calibrate", "plan", "--poses", "30", "--candidates", "400", "--config", DESIGNED,
                         "--csv", str(schedule), "--json")
    assert code == 0, err
    planned = json.loads(out)
    assert planned["poses"] == 30 and planned["condition_geometric"] < 5000
    code, out, err = run(capsys, "calibrate", "simulate", "--schedule", str(schedule), "--config", DESIGNED,
                         "--out", str(measured), "--truth-out", str(truth), "--seed", "4")
    assert code == 0, err
    code, out, err = run(capsys, "calibrate", "fit", str(measured), "--config", DESIGNED, "--out", str(calibrated),
                         "--json")
    assert code == 0, err
    result = json.loads(out)
    assert result["used"] == 30 and result["residuals"]["before"]["rms_sigma"] > 10
    assert 0.7 < result["residuals"]["after"]["rms_sigma"] < 1.1
    cannot = result["identifiability"]["cannot_see"]
    assert "the mount alone, turned about E" in cannot and "the boresight alone, b_x" in cannot
    assert not any("six base joints moved together" in c for c in cannot)  # a laser tracker sees the base frame
    cal = load_config(calibrated)
    assert cal.geometry.explicit and cal.calibration.posterior.calibrated
    assert cal.calibration.posterior.rows == 30 and len(cal.calibration.posterior.covariance) == 48
    fitted = np.array([p["fitted"] for p in result["parameters"]])
    real = load_config(truth)
    errors_mm = np.abs(fitted[:36] - np.concatenate([real.geometry.base_joints_m().ravel(),
                                                     real.geometry.platform_joints_m().ravel()]) * 1e3)
    sigma_mm = np.array([p["sigma"] for p in result["parameters"]])[:36]
    assert np.all(errors_mm < 5 * sigma_mm)
    for config, low, high, status in ((calibrated, 0.7, 1.1, 0), (truth, 0.75, 1.3, 0), (DESIGNED, 10, 1e9, 1)):
        code, out, err = run(capsys, "calibrate", "check", "--config", str(config), "--poses", str(measured), "--json")
        assert code == status, err  # the drawing does not reproduce them: exit 1
        assert low < json.loads(out)["residuals"]["rms_sigma"] < high


def test_robust_fit_names_the_outliers(tmp_path, capsys, model, config, schedule):
    legs, r, q = schedule
    truth = drawn_truth(model, config.hexapod, np.random.default_rng(8))
    rows = simulate_poses(model, truth, legs, (r, q), SIGMA_M, SIGMA_RAD, np.random.default_rng(9))
    position = rows.position_m.copy()
    position[[4, 17, 30], 0] += 0.5e-3  # three poses measured half a millimetre off
    from dataclasses import replace

    path = tmp_path / "m.csv"
    path.write_text(format_poses(replace(rows, position_m=position), ["two comment lines", "before the header"]))
    code, out, err = run(capsys, "calibrate", "fit", str(path), "--config", DESIGNED, "--out", str(tmp_path / "c.toml"),
                         "--robust", "--json")
    assert code == 0, err
    result = json.loads(out)
    assert [x["where"] for x in result["rejected"]] == [f"{path}:{3 + k + 1}" for k in (4, 17, 30)]
    assert "3 outlier row(s) left out" in err
    assert result["residuals"]["after"]["max_sigma"] < 3


def test_a_bad_measurements_file_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text(HEADER + "\n" + ROW.replace("977.5", "x") + "\n")
    out = tmp_path / "cal.toml"
    code, _, err = run(capsys, "calibrate", "fit", str(bad), "--config", DESIGNED, "--out", str(out))
    assert code == 2 and err.strip() == f"tracker: error: {bad}:2: z_mm: not a number: 'x'"
    assert not out.exists()
