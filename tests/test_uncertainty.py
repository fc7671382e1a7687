"""Orbit-prediction uncertainty: the model, the RTN frame, the line-of-sight projection, the history fit.

The projection is checked against independent routes (a Monte Carlo of exact angles, a finite-
difference Jacobian); the history fit against a synthetic history whose error growth is known.
"""

import dataclasses
import json
import math

import numpy as np
import pytest
from sgp4.api import WGS72, Satrec

from tracker.exceptions import ConfigError, SettingError, TrackerError
from tracker.sky.tle_history import DEFAULT_BIN_EDGES_DAYS, consistency_samples, fit_history, fit_samples
from tracker.sky.uncertainty import (
    DEFAULT_MODEL,
    LOW_LEO_SOLAR_MAX_MODEL,
    OrbitUncertaintyError,
    OrbitUncertaintyModel,
    inertial_to_rtn,
    line_of_sight_jacobian,
    line_of_sight_uncertainty,
    line_of_sight_uncertainty_for_age,
    rtn_basis,
    rtn_covariance_to_inertial,
    sigma_rtn_m,
)

MU_M3_S2 = 3.986004418e14
EARTH_RADIUS_M = 6_378_137.0


def circular_state(altitude_m=500e3, inclination_deg=51.6, raan_deg=30.0, arg_lat_deg=40.0):
    """Return inertial ``(r, v)`` of a circular orbit, m and m/s."""
    a = EARTH_RADIUS_M + altitude_m
    i, raan, u = map(math.radians, (inclination_deg, raan_deg, arg_lat_deg))
    node = np.array([math.cos(raan), math.sin(raan), 0.0])
    normal = np.array([math.sin(raan) * math.sin(i), -math.cos(raan) * math.sin(i), math.cos(i)])
    in_plane = np.cross(normal, node)
    r = a * (math.cos(u) * node + math.sin(u) * in_plane)
    v = math.sqrt(MU_M3_S2 / a) * (-math.sin(u) * node + math.cos(u) * in_plane)
    return r, v


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


# --- the model ----------------------------------------------------------------------------------------

def test_default_coefficients_are_the_documented_ones():
    m = OrbitUncertaintyModel()
    assert (m.radial_m, m.along_track_m, m.cross_track_m) == (100.0, 470.0, 130.0)
    assert m.along_track_m_per_day == 2000.0 and m.along_track_m_per_day2 == 0.0
    assert DEFAULT_MODEL == m
    # the Riesing 2015 preset reproduces its anchors: 20 km at 1 day, 45 km at 2 days (1-sigma along-track)
    t = sigma_rtn_m(LOW_LEO_SOLAR_MAX_MODEL, [1.0, 2.0])[:, 1]
    np.testing.assert_allclose(t, [20e3, 45e3], rtol=0.01)
    # and the default its Kahr et al. 2013 anchor: 10 km at 5 days
    assert sigma_rtn_m(m, 5.0)[0, 1] == pytest.approx(10e3, rel=0.002)  # 1997 m/day rounded to 2000


def test_sigma_formula_shape_and_sign():
    m = OrbitUncertaintyModel(radial_m=3.0, radial_m_per_day=4.0, radial_m_per_day2=0.0, along_track_m=1.0,
                              along_track_m_per_day=2.0, along_track_m_per_day2=0.5, cross_track_m=7.0,
                              cross_track_m_per_day=0.0, cross_track_m_per_day2=0.0)
    ages = np.array([0.0, 1.0, -1.0, 2.0])
    s = sigma_rtn_m(m, ages)
    assert s.shape == (4, 3)
    np.testing.assert_allclose(s[:, 0], np.sqrt(9 + 16 * ages ** 2))
    np.testing.assert_allclose(s[:, 1], np.sqrt(1 + (2 * ages) ** 2 + (0.5 * ages ** 2) ** 2))
    np.testing.assert_allclose(s[:, 2], 7.0)
    np.testing.assert_array_equal(s[1], s[2])  # propagating backwards grows the same
    assert sigma_rtn_m(m, 1.5).shape == (1, 3)
    with pytest.raises(OrbitUncertaintyError, match="age_days"):
        sigma_rtn_m(m, [np.nan])


@pytest.mark.parametrize("name", [f.name for f in dataclasses.fields(OrbitUncertaintyModel)])
@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf, "10", True, None])
def test_validation_names_the_field(name, bad):
    with pytest.raises(SettingError) as info:
        OrbitUncertaintyModel(**{name: bad})
    message = str(info.value)
    assert message.startswith(f"{name}:") and info.value.key == name and "\n" not in message
    assert isinstance(info.value, TrackerError) and isinstance(info.value, ValueError)


STATION = "[station]\nlatitude_deg = 31.0\nlongitude_deg = -115.0\nheight_m = 2800.0\n"


def test_model_is_frozen_and_read_from_the_orbit_uncertainty_table():
    from tracker.cli.config import parse_config

    config = parse_config(STATION + "[orbit_uncertainty]\nalong_track_m_per_day = 5000\ncross_track_m = 50.0\n"
                          "source = \"history\"\n", "cfg.toml", ".")
    m = config.orbit_uncertainty
    assert m.along_track_m_per_day == 5000.0 and isinstance(m.along_track_m_per_day, float)
    assert m.radial_m == DEFAULT_MODEL.radial_m and m.cross_track_m == 50.0
    assert config.orbit_uncertainty_source.source.value == "history"
    assert OrbitUncertaintyModel(**m.as_dict()) == m
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.radial_m = 1.0
    again = parse_config(config.to_toml(), "again", ".")
    assert again.orbit_uncertainty == m and again.orbit_uncertainty_source == config.orbit_uncertainty_source
    with pytest.raises(ConfigError, match="cfg.toml:6: orbit_uncertainty.along_m: unknown key"):
        parse_config(STATION + "[orbit_uncertainty]\nalong_m = 1.0\n", "cfg.toml", ".")
    with pytest.raises(ConfigError, match="cfg.toml:6: orbit_uncertainty.radial_m: must be >= 0, got -3"):
        parse_config(STATION + "[orbit_uncertainty]\nradial_m = -3\n", "cfg.toml", ".")


# --- the RTN frame ------------------------------------------------------------------------------------

def test_rtn_sign_conventions_on_hand_made_vectors():
    r, v = circular_state()
    basis = rtn_basis(r, v)[0]
    np.testing.assert_allclose(basis @ basis.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(basis) == pytest.approx(1.0)
    radial, along, normal = r / np.linalg.norm(r), v / np.linalg.norm(v), np.cross(r, v)
    normal /= np.linalg.norm(normal)
    cases = {"radial": (radial, [1, 0, 0]), "along": (along, [0, 1, 0]), "normal": (normal, [0, 0, 1]),
             "behind and below": (-3 * along - 2 * radial, [-2, -3, 0])}
    for label, (vector, expected) in cases.items():
        np.testing.assert_allclose(inertial_to_rtn(100.0 * vector, r, v)[0], 100.0 * np.array(expected),
                                   atol=1e-9, err_msg=label)
    # the normal is the orbit's angular momentum: a prograde equatorial orbit has N = +z
    np.testing.assert_allclose(rtn_basis([7e6, 0, 0], [0, 7.5e3, 0])[0], np.eye(3), atol=1e-15)


def test_rtn_on_an_eccentric_orbit_keeps_t_perpendicular_to_r():
    r = np.array([7.0e6, 0.0, 0.0])
    v = np.array([300.0, 7.6e3, 1.0e3])  # climbing: velocity not perpendicular to r
    m = rtn_basis(r, v)[0]
    assert m[1] @ r == pytest.approx(0.0, abs=1e-6)
    assert m[1] @ v > 0.0 and m[2] @ v == pytest.approx(0.0, abs=1e-9)


def test_covariance_rotation_round_trip(rng):
    r, v = circular_state()
    sigma = np.array([[100.0, 2000.0, 300.0]])
    cov = rtn_covariance_to_inertial(sigma, r, v)
    m = rtn_basis(r, v)[0]
    np.testing.assert_allclose(m @ cov[0] @ m.T, np.diag(sigma[0] ** 2), atol=1e-6)
    full = rng.normal(size=(3, 3))
    full = full @ full.T
    np.testing.assert_allclose(m @ rtn_covariance_to_inertial(full[None], r, v)[0] @ m.T, full, atol=1e-9)


# --- projection across the line of sight ------------------------------------------------------------

def test_overhead_pass_sees_along_and_cross_track_not_radial():
    r, v = circular_state(altitude_m=350e3)
    station = r / np.linalg.norm(r) * EARTH_RADIUS_M  # directly below: the line of sight is radial
    sigma = np.array([1000.0, 2000.0, 300.0])
    out = line_of_sight_uncertainty(r, v, station, sigma)
    rho = 350e3
    assert out.range_m[0] == pytest.approx(rho)
    assert out.major_rad[0] == pytest.approx(2000.0 / rho, rel=1e-12)
    assert out.minor_rad[0] == pytest.approx(300.0 / rho, rel=1e-12)
    assert out.rss_rad[0] == pytest.approx(math.hypot(2000.0, 300.0) / rho, rel=1e-12)
    along = v / np.linalg.norm(v)
    assert abs(out.major_axis[0] @ along) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(out.covariance_rad2[0] @ out.line_of_sight[0], 0.0, atol=1e-20)


def test_jacobian_matches_finite_differences():
    r, _ = circular_state()
    station = np.array([4.5e6, 1.2e6, 4.3e6])
    jac, rho = line_of_sight_jacobian(r, station)

    def direction(p):
        d = p - station
        return d / np.linalg.norm(d)

    h = 10.0
    numeric = np.stack([(direction(r + h * e) - direction(r - h * e)) / (2 * h) for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(jac[0], numeric, rtol=1e-6, atol=1e-15)
    assert rho[0] == pytest.approx(np.linalg.norm(r - station))


GEOMETRIES = [  # (satellite argument of latitude, station offset from the sub-satellite point along (T, N), m)
    (40.0, (0.0, 0.0)),  # overhead
    (40.0, (900e3, 0.0)),  # satellite approaching, low in the sky: along-track tilted into the line of sight
    (70.0, (300e3, -700e3)),  # oblique: all three axes mix
    (10.0, (-500e3, 1100e3)),
]


@pytest.mark.parametrize("arg_lat_deg, offset", GEOMETRIES)
def test_projection_matches_a_monte_carlo_of_exact_angles(arg_lat_deg, offset, rng):
    r, v = circular_state(altitude_m=500e3, arg_lat_deg=arg_lat_deg)
    m = rtn_basis(r, v)[0]
    station = EARTH_RADIUS_M * m[0] - offset[0] * m[1] - offset[1] * m[2]  # near the ground, offset from nadir
    sigma = np.array([400.0, 3000.0, 900.0])
    out = line_of_sight_uncertainty(r, v, station, sigma)

    # independent route: sample RTN errors, rotate them with the hand-built basis, take exact angles
    n = 200_000
    d_rtn = rng.normal(size=(n, 3)) * sigma
    perturbed = r + d_rtn @ m  # rows of m are R, T, N
    u = (r - station) / np.linalg.norm(r - station)
    w = perturbed - station
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    cos, sin = w @ u, np.linalg.norm(np.cross(w, u), axis=1)
    angle = np.arctan2(sin, cos)  # exact angle between perturbed and nominal directions
    assert np.sqrt(np.mean(angle ** 2)) == pytest.approx(out.rss_rad[0], rel=0.01)
    # the 2-D distribution of the deviation: exact angle along the direction it turned to
    turn = w - cos[:, None] * u
    turn /= np.linalg.norm(turn, axis=1, keepdims=True)
    e1 = np.cross(u, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    planar = angle[:, None] * np.stack([turn @ e1, turn @ e2], axis=1)
    eig = np.linalg.eigvalsh(np.cov(planar.T))
    assert np.sqrt(eig[1]) == pytest.approx(out.major_rad[0], rel=0.02)
    assert np.sqrt(eig[0]) == pytest.approx(out.minor_rad[0], rel=0.02)
    # the sampled major axis is the reported one
    axis = np.linalg.eigh(np.cov(planar.T))[1][:, 1]
    axis3 = axis[0] * e1 + axis[1] * e2
    assert abs(axis3 @ out.major_axis[0]) == pytest.approx(1.0, abs=1e-3)


def test_covariance_input_and_frame_invariance(rng):
    r, v = circular_state(arg_lat_deg=70.0)
    station = np.array([3.0e6, 4.0e6, 3.5e6])
    sigma = np.array([200.0, 2500.0, 600.0])
    by_sigma = line_of_sight_uncertainty(r, v, station, sigma)
    cov = rtn_covariance_to_inertial(sigma, r, v)
    by_cov = line_of_sight_uncertainty(r, None, station, covariance_m2=cov)
    for name in ("major_rad", "minor_rad", "rss_rad", "range_m"):
        np.testing.assert_allclose(getattr(by_cov, name), getattr(by_sigma, name), rtol=1e-12)
    q = random_rotation(rng)  # any inertial frame: the same angles
    rotated = line_of_sight_uncertainty(r @ q.T, v @ q.T, station @ q.T, sigma)
    for name in ("major_rad", "minor_rad", "rss_rad"):
        np.testing.assert_allclose(getattr(rotated, name), getattr(by_sigma, name), rtol=1e-10)


def test_vectorised_over_samples_and_ages():
    states = [circular_state(arg_lat_deg=u) for u in (0.0, 30.0, 60.0)]
    r = np.array([s[0] for s in states])
    v = np.array([s[1] for s in states])
    station = [EARTH_RADIUS_M, 0.0, 0.0]
    ages = np.array([0.5, 1.0, 3.0])
    together = line_of_sight_uncertainty_for_age(DEFAULT_MODEL, ages, r, v, station)
    for k in range(3):
        alone = line_of_sight_uncertainty(r[k], v[k], station, sigma_rtn_m(DEFAULT_MODEL, ages[k]))
        assert together.major_rad[k] == pytest.approx(alone.major_rad[0], rel=1e-12)
    assert together.major_rad.shape == (3,) and together.covariance_rad2.shape == (3, 3, 3)


def test_projection_input_errors():
    r, v = circular_state()
    with pytest.raises(OrbitUncertaintyError, match="zero range"):
        line_of_sight_uncertainty(r, v, r, [1.0, 1.0, 1.0])
    with pytest.raises(OrbitUncertaintyError, match="exactly one"):
        line_of_sight_uncertainty(r, v, [0.0, 0.0, 0.0])
    with pytest.raises(OrbitUncertaintyError, match="sat_velocity_m_per_s"):
        line_of_sight_uncertainty(r, None, [0.0, 0.0, 0.0], [1.0, 1.0, 1.0])
    with pytest.raises(OrbitUncertaintyError, match=r"station_position_m: expected shape \(1, 3\)"):
        line_of_sight_uncertainty(r, v, np.zeros((2, 3)), [1.0, 1.0, 1.0])
    with pytest.raises(OrbitUncertaintyError, match="covariance_m2"):
        line_of_sight_uncertainty(r, v, [0.0, 0.0, 0.0], covariance_m2=np.eye(3))


# --- fit from an element-set history ------------------------------------------------------------------

EPOCH0 = 27_000.0  # days since 1949-12-31 (2023-12-03)
SATNUM = 99001


def truth_satrec():
    """The drag-free truth orbit: ~420 km, e = 0.001, i = 51.6 deg."""
    s = Satrec()
    s.sgp4init(WGS72, "i", SATNUM, EPOCH0, 0.0, 0.0, 0.0, 0.001, math.radians(30.0), math.radians(51.6), 0.0,
               15.5 * math.tau / 1440.0, math.radians(324.0))
    return s


def element_set(truth, t_days, dn=0.0, bstar=0.0, dm=0.0, di=0.0, satnum=SATNUM):
    """Return an element set with epoch ``t_days`` after the truth's whose mean elements are the truth's there.

    With BSTAR 0 the truth's mean elements move at constant rates (``mdot``, ``argpdot``, ``nodedot``),
    so re-initialising SGP4 with them at a later epoch reproduces the truth (checked below). Errors are
    then added on purpose: ``dn`` (rad/min) to the mean motion, a BSTAR, ``dm``, ``di`` (rad).
    """
    minutes = t_days * 1440.0
    s = Satrec()
    s.sgp4init(WGS72, "i", satnum, EPOCH0 + t_days, bstar, 0.0, 0.0, truth.ecco,
               (truth.argpo + truth.argpdot * minutes) % math.tau, truth.inclo + di,
               (truth.mo + truth.mdot * minutes + dm) % math.tau, truth.no_kozai + dn,
               (truth.nodeo + truth.nodedot * minutes) % math.tau)
    return s


def along_track_offsets(satrec, truth, ages_days):
    jd = np.full(len(ages_days), satrec.jdsatepoch)
    fr = satrec.jdsatepochF + np.asarray(ages_days)
    _, r1, _ = satrec.sgp4_array(jd, fr)
    _, r2, v2 = truth.sgp4_array(jd, fr)
    return inertial_to_rtn((r1 - r2) * 1e3, r2 * 1e3, v2 * 1e3)


def test_synthetic_element_sets_reproduce_the_truth():
    truth = truth_satrec()
    for t_days in (0.5, 7.0, 20.0):
        d = along_track_offsets(element_set(truth, t_days), truth, [0.0, 1.0, 14.0])
        assert np.max(np.abs(d)) < 1e-3  # m


@pytest.fixture(scope="module")
def synthetic_history():
    """121 element sets 8 hours apart whose along-track error grows as b dt and c dt^2, and the known b, c.

    Each set has a mean-motion error of +-dn (pattern + + - -: along-track ``+-b dt``) and a BSTAR of
    +-beta against the drag-free truth (pattern + -: ``+-c dt^2``, SGP4's drag term in the mean
    anomaly). The two patterns are orthogonal, so over the older sets of a bin the RMS is
    ``sqrt(b^2 dt^2 + c^2 dt^4)``, the model's form. ``b`` and ``c`` are found independently of the
    consistency machinery: ``b`` from the satrecs' own mean-anomaly rates, ``c`` from one set
    propagated against the truth, fitted by ``c dt^2``.
    """
    truth = truth_satrec()
    a_m = truth.a * truth.radiusearthkm * 1e3
    dn = 1000.0 / a_m / 1440.0  # rad/min for ~1 km/day
    beta = 6.1e-6  # 1/earth radii, ~150 m/day^2
    sets = [element_set(truth, k / 3.0, dn=(1, 1, -1, -1)[k % 4] * dn, bstar=(1, -1)[k % 2] * beta)
            for k in range(121)]
    probe = element_set(truth, 0.0, dn=dn)
    b_true = a_m * ((probe.mdot + probe.argpdot) - (truth.mdot + truth.argpdot)) * 1440.0
    ages = np.linspace(0.0, 14.0, 57)
    drag = along_track_offsets(element_set(truth, 0.0, bstar=beta), truth, ages)[:, 1]
    c_true = np.sum(drag * ages ** 2) / np.sum(ages ** 4)
    return sets, b_true, c_true


def test_fit_recovers_known_growth(synthetic_history):
    sets, b_true, c_true = synthetic_history
    assert b_true == pytest.approx(1000.0, rel=0.01) and c_true == pytest.approx(150.0, rel=0.02)
    model, report = fit_history(sets, max_age_days=14.0)
    # stated tolerance: 3 % on the along-track growth coefficients
    assert model.along_track_m_per_day == pytest.approx(b_true, rel=0.03)
    assert model.along_track_m_per_day2 == pytest.approx(c_true, rel=0.03)
    # the sets are exact at their epochs along-track; radial and cross-track stay small
    assert model.along_track_m < 50.0
    assert sigma_rtn_m(model, 14.0)[0, 0] < 0.01 * sigma_rtn_m(model, 14.0)[0, 1]
    assert sigma_rtn_m(model, 14.0)[0, 2] < 0.01 * sigma_rtn_m(model, 14.0)[0, 1]
    # the per-bin RMS follows the known curve
    for b in report.bins:
        expected = math.sqrt(b_true ** 2 * b.mean_age2_days2 + c_true ** 2 * b.mean_age4_days4)
        assert b.rms_m[1] == pytest.approx(expected, rel=0.03), b
    assert report.n_element_sets == 121 and report.catalog_number == SATNUM
    assert report.n_pairs == sum(b.n for b in report.bins)
    assert [b.low_days for b in report.bins] == sorted(b.low_days for b in report.bins)
    assert set(b.high_days for b in report.bins) <= set(DEFAULT_BIN_EDGES_DAYS)


def test_report_for_the_command_line(synthetic_history):
    sets, _, _ = synthetic_history
    model, report = fit_history(sets[:40], max_age_days=5.0)
    document = json.loads(json.dumps(report.as_dict()))
    assert document["orbit_uncertainty"] == model.as_dict()
    assert document["bins"][0]["rms_along_track_m"] > 0 and document["max_age_days"] == 5.0
    assert {"radial", "along_track", "cross_track"} <= {k[4:-2] for k in document["bins"][0] if k.startswith("rms_")}
    text = report.lines()
    assert text[0].startswith(f"satellite #{SATNUM}: 40 element sets")
    assert any("along_track_m_per_day" in line for line in text)
    assert max(b.high_days for b in report.bins) == 5.0


def test_a_manoeuvre_does_not_move_the_fit(synthetic_history):
    sets, b_true, c_true = synthetic_history
    truth = truth_satrec()
    jumped = list(sets)
    a_m = truth.a * truth.radiusearthkm * 1e3
    dn = 1000.0 / a_m / 1440.0
    # set 60 (epoch +20 days) 340 km ahead, as after an unannounced manoeuvre: every pair with it is an
    # outlier, at every age up to 14 days (5 x the largest RMS, 29 km, is 143 km)
    jumped[60] = element_set(truth, 20.0, dn=dn, bstar=6.1e-6, dm=0.05)
    model, report = fit_history(jumped)
    assert model.along_track_m_per_day == pytest.approx(b_true, rel=0.05)
    assert model.along_track_m_per_day2 == pytest.approx(c_true, rel=0.05)
    assert sum(b.n_rejected[1] for b in report.bins) > 0


def test_epoch_errors_are_not_counted_twice(rng):
    truth = truth_satrec()
    a_m = truth.a * truth.radiusearthkm * 1e3
    offsets = rng.normal(size=121)
    offsets = (offsets - offsets.mean()) / offsets.std() * 200.0  # along-track epoch errors, exactly 200 m RMS
    sets = [element_set(truth, k / 3.0, dm=offsets[k] / a_m) for k in range(121)]
    model, _ = fit_history(sets, max_age_days=5.0)
    assert model.along_track_m == pytest.approx(200.0, rel=0.1)
    raw, _ = fit_history(sets, max_age_days=5.0, epoch_errors_independent=False)
    assert raw.along_track_m == pytest.approx(200.0 * math.sqrt(2.0), rel=0.1)
    assert sigma_rtn_m(model, 5.0)[0, 1] < 300.0  # no spurious growth


def test_consistency_signs_on_hand_made_sets():
    truth = truth_satrec()
    a_m = truth.a * truth.radiusearthkm * 1e3
    later = 0.5
    # an older set 1e-4 rad ahead in mean anomaly: positive along-track, nothing else
    ahead = [element_set(truth, 0.0, dm=1e-4), element_set(truth, later), element_set(truth, 2 * later)]
    s = consistency_samples(ahead, max_age_days=later * 1.01)
    first = (s.older == 0) & (s.newer == 1)
    d = s.d_rtn_m[first][0]
    assert d[1] == pytest.approx(a_m * 1e-4, rel=0.01) and abs(d[0]) < 2.0 and abs(d[2]) < 2.0
    assert s.age_days[first][0] == pytest.approx(later)
    # an older set with 1e-4 rad more inclination, compared where the argument of latitude is 90 deg:
    # the orbit normal is +N there, so the older set sits +a*di out of plane
    minutes = later * 1440.0
    u_newer = truth.argpo + truth.argpdot * minutes + truth.mo + truth.mdot * minutes
    shift = math.pi / 2 - u_newer  # move the truth's phase so that u = 90 deg at the newer epoch

    def phased(t_days, di=0.0):
        return element_set(truth, t_days, dm=shift, di=di)

    tilted = [phased(0.0, di=1e-4), phased(later), phased(2 * later)]
    s = consistency_samples(tilted, max_age_days=later * 1.01)
    d = s.d_rtn_m[(s.older == 0) & (s.newer == 1)][0]
    assert d[2] == pytest.approx(a_m * 1e-4, rel=0.02) and abs(d[0]) < 0.02 * d[2]


def test_tle_lines_and_satrecs_give_the_same_samples(synthetic_history):
    from sgp4.exporter import export_tle

    sets, _, _ = synthetic_history
    lines = [export_tle(s) for s in sets[:12]]
    from_lines = consistency_samples(lines)
    from_satrecs = consistency_samples([Satrec.twoline2rv(*pair) for pair in reversed(lines)])  # order-free
    np.testing.assert_allclose(from_lines.d_rtn_m, from_satrecs.d_rtn_m)
    np.testing.assert_allclose(from_lines.age_days, from_satrecs.age_days)
    assert np.all(np.diff(from_lines.epochs_jd) > 0)


def test_history_errors_are_one_line():
    truth = truth_satrec()
    hyperbolic = Satrec()
    hyperbolic.sgp4init(WGS72, "i", SATNUM, EPOCH0, 0.0, 0.0, 0.0, 1.5, 0.0, 0.9, 0.0, 0.06, 0.0)
    cases = [
        ([element_set(truth, 0.0), element_set(truth, 1.0)],
         "2 element set\\(s\\); fitting error growth needs at least 3"),
        ([element_set(truth, 1.0)] * 4, "all 4 element sets have the same epoch"),
        ([element_set(truth, 0.0), element_set(truth, 0.0), element_set(truth, 1.0)], "only 2 distinct epochs"),
        ([element_set(truth, 0.0), element_set(truth, 1.0), element_set(truth, 2.0, satnum=99002)],
         "mixes 2 satellites \\(#99001, #99002\\)"),
        ([element_set(truth, 0.0), element_set(truth, 20.0), element_set(truth, 40.0)],
         "no two element sets are between"),
        ([("1 garbage", "2 garbage")] * 3, "element set 1: not a valid TLE"),
        ([42, 43, 44], "element set 1: expected a Satrec"),
        ([element_set(truth, 0.0), hyperbolic, element_set(truth, 2.0)], "element set 2 \\(#99001\\): SGP4 cannot"),
        ([], "no element sets"),
    ]
    for kwargs, message in (({"max_age_days": 0.0}, "max_age_days: must be > 0"),
                            ({"max_age_days": 1.0, "min_age_days": 2.0}, "min_age_days: must be within")):
        with pytest.raises(OrbitUncertaintyError, match=message):
            consistency_samples([element_set(truth, k) for k in range(3)], **kwargs)
    for sets, message in cases:
        with pytest.raises(OrbitUncertaintyError, match=message) as info:
            fit_history(sets)
        assert "\n" not in str(info.value)
    mixed = [element_set(truth, k, satnum=99001 + k % 2) for k in range(6)]
    with pytest.raises(OrbitUncertaintyError,
                       match="no element sets of satellite #12345 \\(the history holds #99001, #99002\\)"):
        consistency_samples(mixed, catalog_number=12345)
    picked = consistency_samples(mixed, catalog_number=99002)
    assert picked.catalog_number == 99002 and len(picked.epochs_jd) == 3


def test_fit_samples_checks_its_arguments(synthetic_history):
    sets, _, _ = synthetic_history
    samples = consistency_samples(sets[:10])
    with pytest.raises(OrbitUncertaintyError, match="bin_edges_days"):
        fit_samples(samples, bin_edges_days=[1.0, 0.5])
    with pytest.raises(OrbitUncertaintyError, match="no age bin has 1000 or more pairs"):
        fit_samples(samples, min_samples_per_bin=1000)
    model, report = fit_samples(samples, bin_edges_days=[0.0, 1.0, 2.0, 3.5])
    assert [b.high_days for b in report.bins] == [1.0, 2.0, 3.5]
    assert isinstance(model, OrbitUncertaintyModel)
