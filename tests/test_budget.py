"""The pointing budget per sample: each term against an independent route, the channel, the verdict, the flags.

- orbit: a Monte Carlo of RTN position errors drawn in Skyfield's GCRS frame, through the plan's samples;
- hexapod geometry: the exact nonlinear model (Newton forward kinematics written here, perturbed joints) at
  every vertex of the tolerance box;
- refraction: its stated formula re-evaluated with the weather moved by its stated sigmas;
- point-ahead model: the angle between the transmit and receive directions against 2 v_perp / c;
- Earth orientation: the line of sight recomputed with UT1 shifted by the plan's own 1-sigma.
"""

import dataclasses
import datetime as dt
import itertools
import json
import math

import numpy as np
import pytest

from tracker.cli.config import load_config
from tracker.constants import C_M_PER_S
from tracker.hexapod.attitude import rotation_matrix
from tracker.hexapod.geometry import base_joints_m, platform_joints_m
from tracker.plan.budget import TERMS
from tracker.plan.trajectory import plan_pass
from tracker.sky.earth import (
    EarthOrientation,
    EarthOrientationSettings,
    earth_orientation,
    load_ephemeris,
    timescale_of,
)
from tracker.sky.orbit import Observation, Target, sample_line_of_sight, times
from tracker.sky.passes import first_trackable_pass
from tracker.sky.pointing import pointing
from tracker.sky.uncertainty import sigma_rtn_m

from helpers import consistent_history, run, sample_element_set, tle_text

START = dt.datetime(2026, 12, 14, tzinfo=dt.timezone.utc)


@pytest.fixture(scope="module")
def world():
    config = load_config()
    earth = earth_orientation(EarthOrientationSettings())
    observation = Observation(Target(sample_element_set(), earth.timescale), config.station, earth, load_ephemeris())
    p = first_trackable_pass(observation, START, START + dt.timedelta(days=1), config.pointing,
                             config.limits.beta_max_rad)
    plan = plan_pass(observation, p, config.hexapod, config.pointing, config.plan, rate_hz=5.0)
    return config, observation, plan


def _commanded_geometry(world, index):
    """The line of sight and pointing of the plan's samples ``index``, recomputed at every sample (no interpolation)."""
    config, observation, plan = world
    g = sample_line_of_sight(observation, plan.origin_utc, plan.trajectory.tracked().offset_s[index])
    return g, pointing(g, config.station, config.pointing)


def test_every_sample_has_every_term(world):
    _, _, plan = world
    b, t = plan.budget, plan.trajectory.tracked()
    assert len(b) == len(t) and b.budget_rad == plan.orientation_budget_rad
    for name, values in b.terms().items():
        assert values.shape == (len(t),) and np.all(values >= 0.0), name
    np.testing.assert_array_equal(b.hexapod_actuator_rad, t.pointing_error_rad)
    finite = np.isfinite(b.total_worst_rad)
    np.testing.assert_allclose(b.total_worst_rad[finite], sum(b.terms().values())[finite])
    assert np.all(b.total_rss_rad <= b.total_worst_rad)
    np.testing.assert_array_equal(b.within_budget, b.total_worst_rad <= b.budget_rad)
    age = (plan.origin_utc - sample_element_set().epoch_utc).total_seconds() / 86400 + t.offset_s / 86400
    np.testing.assert_allclose(b.element_set_age_days, age)
    np.testing.assert_allclose(b.orbit_sigma_rtn_m, sigma_rtn_m(load_config().orbit_uncertainty, age))


def test_orbit_term_against_a_monte_carlo_in_skyfields_gcrs(world, rng):
    """Draw RTN errors with the plan's sigmas, build RTN from Skyfield's GCRS state, turn the satellite, measure."""
    from skyfield.api import wgs84

    config, observation, plan = world
    index = np.linspace(0, len(plan.trajectory.tracked()) - 1, 6).astype(int)
    t = times(observation.timescale, plan.origin_utc, plan.trajectory.tracked().offset_s[index])
    sat = observation.target.satellite.at(t)
    st = config.station
    station = wgs84.latlon(st.latitude_deg, st.longitude_deg, elevation_m=st.height_m).at(t)
    r, v, s = sat.position.m.T, sat.velocity.m_per_s.T, station.position.m.T
    draws = 40_000
    for k, i in enumerate(index):
        radial = r[k] / np.linalg.norm(r[k])
        normal = np.cross(r[k], v[k])
        normal /= np.linalg.norm(normal)
        along = np.cross(normal, radial)
        e = rng.normal(size=(draws, 3)) * plan.budget.orbit_sigma_rtn_m[i]
        moved = r[k] + e[:, :1] * radial + e[:, 1:2] * along + e[:, 2:] * normal - s[k]
        u0 = (r[k] - s[k]) / np.linalg.norm(r[k] - s[k])
        u = moved / np.linalg.norm(moved, axis=1)[:, None]
        across = u - np.sum(u * u0, axis=1)[:, None] * u0  # the angle's components across the line of sight
        major = math.sqrt(np.linalg.eigvalsh(np.cov(across.T))[-1])
        assert plan.budget.orbit_rad[i] == pytest.approx(major, rel=0.02)


def test_hexapod_geometry_term_against_forward_kinematics_at_every_vertex(world):
    """The exact model: commanded legs held, the joints moved to a vertex of the (scaled) tolerance box, Newton."""
    config, _, plan = world
    hexapod, t = config.hexapod, plan.trajectory.tracked()
    g, tol = hexapod.geometry, hexapod.budget
    scale = 1e-3  # small: the first-order worst case must hold to ~1e-3 relative
    well_posed = np.flatnonzero(t.condition < 30)
    picks = well_posed[np.linspace(0, len(well_posed) - 1, 3).astype(int)]
    signs = np.array(list(itertools.product([-1.0, 1.0], repeat=13)))
    signs = np.concatenate([np.ones((len(signs), 1)), signs], axis=1)  # -s gives the same angle
    for i in picks:
        q0 = rotation_matrix(t.alpha_rad[i:i + 1], t.beta_rad[i:i + 1], hexapod.convention)[0]
        r0 = np.asarray(t.position_m)
        lengths = t.length_m[i]
        d = signs * scale
        base = base_joints_m(g.base_radius_m + d[:, 0] * tol.base_radius_m,
                             g.theta_rad + d[:, 2:8] * np.asarray(tol.theta_rad))
        plat = platform_joints_m(g.platform_radius_m + d[:, 1] * tol.platform_radius_m,
                                 g.eta_rad + d[:, 8:14] * np.asarray(tol.eta_rad))
        r = np.tile(r0, (len(d), 1))
        q = np.tile(q0, (len(d), 1, 1))
        for _ in range(8):  # Newton on r + Q p_i - b_i with |.| = commanded lengths
            qp = np.einsum("nij,nkj->nki", q, plat)
            legs = r[:, None, :] + qp - base
            c = np.linalg.norm(legs, axis=2)
            u = legs / c[..., None]
            jac = np.concatenate([u, np.cross(qp, u)], axis=2)
            step = np.linalg.solve(jac, (lengths - c)[..., None])[..., 0]
            r = r + step[:, :3]
            w = step[:, 3:]
            angle = np.linalg.norm(w, axis=1)
            k = w / np.where(angle > 0, angle, 1.0)[:, None]
            kx = np.zeros((len(d), 3, 3))
            kx[:, 0, 1], kx[:, 0, 2], kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
            kx -= np.swapaxes(kx, 1, 2)
            rot = np.eye(3) + np.sin(angle)[:, None, None] * kx + (1 - np.cos(angle))[:, None, None] * kx @ kx
            q = rot @ q
        assert np.max(np.abs(c - lengths)) < 1e-10
        n0 = q0[:, 2]
        boresight = q[:, :, 2]
        worst = np.max(np.arctan2(np.linalg.norm(np.cross(boresight, n0), axis=1), boresight @ n0))
        assert plan.budget.hexapod_geometry_rad[i] * scale == pytest.approx(worst, rel=2e-3)


@pytest.mark.parametrize("weather", [None, (5.0, 735.0)])
def test_refraction_term_is_its_stated_formula(world, weather):
    from skyfield.earthlib import refraction

    from tracker.sky.station import Weather

    config, observation, plan = world
    station = config.station if weather is None else dataclasses.replace(config.station, weather=Weather(*weather))
    obs = dataclasses.replace(observation, station=station)
    index = np.linspace(0, len(plan.trajectory.tracked()) - 1, 7).astype(int)
    g = sample_line_of_sight(obs, plan.origin_utc, plan.trajectory.tracked().offset_s[index])
    p = pointing(g, station, config.pointing)
    w = station.refraction_weather()
    h = p.elevation_refracted_deg
    if weather is None:
        w_high = (w.temperature_c - 10.0, w.pressure_mbar * 1.02)  # 2 % of the pressure, 10 K: the stated sigmas
        assert w.pressure_mbar == pytest.approx(1010.0 * math.exp(-2800.0 / 9100.0))
    else:
        w_high = (w.temperature_c - 1.0, w.pressure_mbar + 1.0)
    r = np.radians(refraction(h, w.temperature_c, w.pressure_mbar))
    dp = np.radians(refraction(h, w.temperature_c, w_high[1])) - r
    dt_ = np.radians(refraction(h, w_high[0], w.pressure_mbar)) - r
    formula = np.minimum(np.radians(0.07 / 60.0), r)  # Bennett's 0.07'
    expected = np.sqrt(formula ** 2 + dp ** 2 + dt_ ** 2)
    from tracker.plan.budget import sky_terms
    from tracker.sky.earth import mjd_of

    terms = sky_terms(g, p, station, config.pointing, config.orbit_uncertainty, 0.0, observation.earth,
                      mjd_of(plan.origin_utc) + plan.trajectory.tracked().offset_s[index] / 86400)
    np.testing.assert_allclose(terms["refraction_rad"], expected, rtol=5e-3)  # dT: first order in 10 K / 278 K
    if weather is None:
        np.testing.assert_allclose(plan.budget.refraction_rad[index], terms["refraction_rad"], rtol=1e-6)
    # with refraction not applied, the error is the whole refraction
    off = sky_terms(g, p, station, dataclasses.replace(config.pointing, refraction=False), config.orbit_uncertainty,
                    0.0, observation.earth, mjd_of(plan.origin_utc) + plan.trajectory.tracked().offset_s[index] / 86400)
    np.testing.assert_allclose(off["refraction_rad"], r)


def test_point_ahead_model_term_against_the_two_directions(world):
    config, _, plan = world
    index = np.arange(0, len(plan.trajectory.tracked()), 37)
    g, p = _commanded_geometry(world, index)
    tx, rx = g.transmit_enu, g.receive_enu
    exact = np.arctan2(np.linalg.norm(np.cross(tx, rx), axis=1), np.sum(tx * rx, axis=1))
    u = g.position_enu_m / np.linalg.norm(g.position_enu_m, axis=1)[:, None]
    v = g.relative_velocity_m_s
    v_perp = np.linalg.norm(v - np.sum(v * u, axis=1)[:, None] * u, axis=1)
    expected = np.abs(2 * v_perp / C_M_PER_S - exact)
    np.testing.assert_allclose(plan.budget.point_ahead_model_rad[index], expected, rtol=0.05, atol=1e-13)
    assert np.all(plan.budget.point_ahead_model_rad[index] < 0.01 * exact)  # eq. (1) is good to 1 %: ERRATA 7's v_perp


def test_earth_orientation_term_against_the_earth_rotated_by_the_plans_own_ut1_sigma(world):
    from tracker.linalg import angle_between_rad

    config, observation, plan = world
    earth = observation.earth
    b = plan.budget
    delta = float(np.mean(b.ut1_sigma_s))
    assert np.ptp(b.ut1_sigma_s) < 0.01 * delta  # one pass: the same sigma throughout
    moved = EarthOrientation(timescale_of(earth.table, dut1_shift_s=delta), "moved", earth.table)
    index = np.linspace(0, len(plan.trajectory.tracked()) - 1, 9).astype(int)
    offsets = plan.trajectory.tracked().offset_s[index]
    a = sample_line_of_sight(observation, plan.origin_utc, offsets)
    other = Observation(Target(sample_element_set(), moved.timescale), config.station, moved, observation.ephemeris)
    turned = angle_between_rad(a.position_enu_m, sample_line_of_sight(other, plan.origin_utc, offsets).position_enu_m)
    np.testing.assert_allclose(b.earth_orientation_ut1_rad[index], turned, rtol=5e-3)
    assert np.all(b.earth_orientation_rad >= b.earth_orientation_ut1_rad)  # the pole adds


# --- through the command line ----------------------------------------------------------------------------

def test_budget_channel_summary_and_strict_budget(tmp_path, capsys):
    from mcap.reader import make_reader

    out = tmp_path / "p.mcap"
    code, stdout, err = run(capsys, "plan", "--start", "2026-12-14T00:00:00Z", "--rate", "5", "--out", str(out),
                            "--json")
    assert code == 0
    doc = json.loads(stdout)
    b = doc["pointing_budget"]
    assert set(b["terms"]) == {f"{name}_urad" for name in TERMS}
    assert b["largest_term"] == max(b["terms"], key=lambda k: b["terms"][k]["max"] or math.inf)
    assert not b["fits"] and b["outside_budget"] and "does not fit the beam" in b["verdict"]
    assert b["deciding_term"] in b["verdict"] and "pointing budget:" in err
    with open(out, "rb") as f:
        reader = make_reader(f)
        messages = [json.loads(m.data) for _, c, m in reader.iter_messages(topics=["/pointing/budget"])]
    assert len(messages) == doc["tracked"]["samples"]
    m = messages[len(messages) // 2]
    assert m["budget_urad"] == pytest.approx(3544.912428, abs=1e-6)
    total = sum(m[f"{name}_urad"] for name in TERMS)
    assert m["total_worst_urad"] == pytest.approx(total, abs=0.01) and m["within_budget"] == (total <= m["budget_urad"])
    assert max(x["orbit_urad"] for x in messages) == pytest.approx(b["terms"]["orbit_urad"]["max"], abs=1e-3)
    assert m["orbit_along_track_m"] > m["orbit_cross_track_m"] > 0 and m["element_set_age_days"] > 0
    # --strict-budget fails where the budget is left; --strict alone keeps its meaning
    code, _, err = run(capsys, "plan", "--start", "2026-12-14T00:00:00Z", "--rate", "5", "--out", str(out),
                       "--strict-budget")
    assert code == 1 and "--strict-budget: the pointing budget's worst-case total leaves" in err


def test_a_budget_that_fits(tmp_path, capsys):
    """A designed platform (an earlier run of the command that makes config/designed-example.toml: no
    singular ring, joints within their cones), its geometry calibrated away, fine actuators: it fits. (The
    file says only what differs from the shipped default it is layered on.)"""
    text = ("[platform]\nbase_radius_m = 0.4836\nbase_joint_offset_deg = 43.04\nplatform_radius_m = 0.5921\n"
            "platform_joint_offset_deg = 4.942\nhome_position_m = [0.0, 0.0, 0.9753]\n"
            "[actuator]\ntolerance_mm = 0.01\n"
            "[error_budget]\nbase_radius_mm = 0.0\nplatform_radius_mm = 0.0\n"
            "base_joint_angle_mrad = [0, 0, 0, 0, 0, 0]\nplatform_joint_angle_mrad = [0, 0, 0, 0, 0, 0]\n")
    config = tmp_path / "calibrated.toml"
    config.write_text(text)
    code, stdout, err = run(capsys, "plan", "--config", str(config), "--start", "2026-12-14T00:00:00Z", "--rate", "5",
                            "--out", str(tmp_path / "p.mcap"), "--json", "--strict-budget")
    doc = json.loads(stdout)
    b = doc["pointing_budget"]
    assert code == 0, err
    assert b["fits"] and b["samples_outside_budget"] == 0 and "fits the beam" in b["verdict"]
    assert b["largest_term"] == b["deciding_term"] == "orbit_urad"
    assert b["terms"]["hexapod_geometry_urad"]["max"] == 0.0


def test_orbit_uncertainty_history_through_the_plan_and_tle_accuracy(tmp_path, capsys):
    from tracker.sky.elements import read_elements
    from tracker.sky.tle_history import fit_element_sets

    history = consistent_history(tmp_path / "history.tle")
    code, out, _ = run(capsys, "tle", "accuracy", str(history), "--json")
    doc = json.loads(out)
    model, report = fit_element_sets(read_elements(history), 99350, str(history))
    assert code == 0 and doc["n_element_sets"] == 6 and doc["orbit_uncertainty"] == model.as_dict()
    code, text, _ = run(capsys, "tle", "accuracy", str(history))
    assert code == 0 and "fitted [orbit_uncertainty]" in text and "RMS radial" in text
    code, stdout, err = run(capsys, "plan", "--tle", str(history), "--start", "2026-12-14T00:00:00Z", "--rate", "2",
                            "--orbit-uncertainty", "history", "--out", str(tmp_path / "p.mcap"), "--json")
    assert code == 0, err
    b = json.loads(stdout)["pointing_budget"]
    assert "fitted to its own history (6 element sets" in b["orbit_source"]
    from mcap.reader import make_reader

    import tracker

    with open(tmp_path / "p.mcap", "rb") as f:
        m = [json.loads(x.data) for _, _, x in make_reader(f).iter_messages(topics=["/pointing/budget"])][0]
    sigma = sigma_rtn_m(model, m["element_set_age_days"])[0]
    assert [m["orbit_radial_m"], m["orbit_along_track_m"], m["orbit_cross_track_m"]] == pytest.approx(sigma, abs=0.01)
    assert tracker.read_trajectory(tmp_path / "p.mcap").metadata["tracker"]["orbit_uncertainty"] == b["orbit_source"]


@pytest.mark.parametrize("args, message", [
    (["plan", "--orbit-uncertainty", "history"],
     "cubesat-350km.tle (shipped): --orbit-uncertainty history: satellite #99350: 1 element set(s); fitting error "
     "growth needs at least 3 epochs"),
    (["tle", "accuracy", "{d}/one.tle"], "one.tle: satellite #99350: 1 element set(s)"),
    (["tle", "accuracy", "{d}/two.tle"], "holds 2 satellites"),
    (["tle", "accuracy", "{d}/missing.tle"], "missing.tle: cannot read elements"),
])
def test_history_errors_are_one_line(tmp_path, capsys, monkeypatch, args, message):
    (tmp_path / "one.tle").write_text(tle_text())
    (tmp_path / "two.tle").write_text(tle_text() + tle_text(name="OTHER", number=99351))
    monkeypatch.chdir(tmp_path)
    args = [a.replace("{d}", str(tmp_path)) for a in args]
    if args[0] == "plan":
        args += ["--start", "2026-12-14T00:00:00Z"]
    code, _, err = run(capsys, *args)
    assert code == 2 and message in err and err.count("\n") == 1
    assert not (tmp_path / "pass.mcap").exists()


def test_sorted_zonotope_maximum_and_reused_generators_are_the_hexapods_own(rng):
    from tracker.hexapod.attitude import rotation_matrix
    from tracker.hexapod.boresight import boresight_rows, geometry_generators, max_norm_over_box, pointing_generators
    from tracker.hexapod.envelopes import sensitivities
    from tracker.hexapod.kinematics import jacobian
    from tracker.plan.budget import max_norm_over_box_sorted

    for k in (1, 3, 6, 14, 20):
        g = rng.normal(size=(200, 2, k))
        g[:5, :, -1] = g[:5, :, 0] * -2.5  # parallel and anti-parallel generators
        np.testing.assert_allclose(max_norm_over_box_sorted(g), max_norm_over_box(g), rtol=1e-12)
    h = load_config().hexapod
    alpha, beta = rng.uniform(0, 2 * np.pi, 50), rng.uniform(0.05, 0.69, 50)
    position = np.broadcast_to(h.geometry.home_position_m, (50, 3))
    reference, _ = pointing_generators(position, alpha, beta, h.convention, h.geometry, 0.0, h.budget)
    sens, _ = sensitivities(position, alpha, beta, h.convention, h.geometry)
    q = rotation_matrix(alpha, beta, h.convention)
    mine = geometry_generators(sens, boresight_rows(jacobian(position, q, h.geometry), q[:, :, 2]), h.budget)
    np.testing.assert_allclose(mine, reference[:, :, 6:], rtol=1e-12, atol=1e-18)


def test_median_is_numpys_without_numpy_ma(rng):
    """budget.median (no import of numpy.ma) gives np.median's double for odd and even counts, infinities,
    ties, a NaN anywhere and no values."""
    import warnings

    from tracker.plan.budget import median

    for n in (1, 2, 3, 10, 11, 1000, 1001):
        values = rng.normal(0.0, 1e-4, n)
        values[rng.random(n) < 0.1] = np.inf
        values[rng.random(n) < 0.1] = values[0]
        assert median(values) == np.median(values)
        values[n // 2] = np.nan
        assert np.isnan(median(values)) and np.isnan(np.median(values))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert np.isnan(median(np.zeros(0))) and np.isnan(np.median(np.zeros(0)))


def test_the_budget_totals_are_the_stacked_sums_bit_for_bit():
    """total_worst_rad and total_rss_rad, added term by term (no (6, N) stack), are the doubles of the stacked
    sums they replaced, inf and NaN terms included."""
    from tracker.plan.budget import TERMS, PointingBudget

    rng = np.random.default_rng(17)
    n = 1001
    terms = {f"{name}_rad": rng.lognormal(-8.0, 3.0, n) for name in TERMS}
    terms["hexapod_actuator_rad"][5] = np.inf
    terms["orbit_rad"][7] = np.nan
    terms["refraction_rad"][9] = 1e200  # its square overflows
    budget = PointingBudget(**terms, orbit_sigma_rtn_m=np.zeros((n, 3)), element_set_age_days=np.zeros(n),
                            ut1_sigma_s=np.zeros(n), earth_orientation_ut1_rad=np.zeros(n),
                            angular_rate_rad_s=np.zeros(n), budget_rad=3.5e-3, orbit_source="test",
                            earth_orientation_status="measured")
    stacked = np.stack([terms[f"{name}_rad"] for name in TERMS])
    worst = np.sum(stacked, axis=0)
    with np.errstate(over="ignore", invalid="ignore"):
        rss = np.sqrt(np.sum(stacked**2, axis=0))
    rss = np.where(np.isnan(rss), np.inf, rss)
    assert np.array_equal(budget.total_worst_rad, worst, equal_nan=True)
    assert np.array_equal(budget.total_rss_rad, rss)
    assert np.isinf(budget.total_rss_rad[[5, 7, 9]]).all()
    assert budget.total_worst_rad is budget.total_worst_rad  # computed once


def test_the_deciding_terms_counts_are_argmax_of_the_stack_a_block_at_a_time():
    from tracker.plan.budget import _largest_term_counts

    rng = np.random.default_rng(3)
    terms = [rng.integers(0, 4, 1000).astype(float) for _ in range(6)]  # many ties: the first of equals wins
    mask = rng.random(1000) < 0.7
    expected = np.bincount(np.argmax(np.stack(terms)[:, mask], axis=0), minlength=6)
    assert np.array_equal(_largest_term_counts(terms, mask, rows=64), expected)
    assert np.array_equal(_largest_term_counts(terms, np.zeros(1000, dtype=bool), rows=64), np.zeros(6))
