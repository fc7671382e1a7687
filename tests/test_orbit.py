"""Geometry: interpolation against Skyfield at every sample, Skyfield's own altaz, and an independent
implementation (python-sgp4 + GMST 1982 + polar motion + WGS84, no Skyfield frames)."""

import datetime as dt
import math
from pathlib import Path

import numpy as np
import pytest

from tracker.cli.config import load_config
from tracker.linalg import angle_between_rad, hermite, knot_derivatives
from tracker.sky.earth import builtin_earth_orientation, finals_earth_orientation, load_ephemeris
from tracker.sky.orbit import Observation, Target, line_of_sight, sample_line_of_sight, times
from tracker.sky.pointing import pointing
from tracker.sky.station import azimuth_elevation_deg

from helpers import SAMPLE_EPOCH, UTC, element_set


def _obs(target, station, earth, ephemeris):
    return Observation(target, station, earth, ephemeris)


FINALS = Path(__file__).parent / "data" / "finals2000A-2025-05-06.all"
ARCSEC = math.pi / 180 / 3600
MICRORAD = 1e-6


@pytest.fixture(scope="module")
def world():
    config = load_config()
    orientation = builtin_earth_orientation()
    ephemeris = load_ephemeris()
    elements = element_set()
    return config, orientation, ephemeris, elements, Target(elements, orientation.timescale)


@pytest.fixture(scope="module")
def pass_window():
    """Offsets (s) from the sample epoch covering the first trackable pass, rise to set."""
    return 5948.0, 6296.0


def test_interpolated_geometry_is_within_a_microradian_of_skyfield_at_every_sample(world, pass_window):
    config, orientation, ephemeris, _, sat = world
    offsets = np.arange(*pass_window, 1.0 / config.plan.rate_hz)  # default rate 50 Hz, default step 1 s
    observation = _obs(sat, config.station, orientation, ephemeris)
    parts = [sample_line_of_sight(observation, SAMPLE_EPOCH, offsets[k:k + 2000]) for k in range(0, len(offsets), 2000)]
    reference = type(parts[0])(**{f: np.concatenate([getattr(p, f) for p in parts])
                                  for f in parts[0].__dataclass_fields__})
    fast = line_of_sight(_obs(sat, config.station, orientation, ephemeris), SAMPLE_EPOCH, offsets,
                         config.plan.geometry_step_s)
    for name in ("position_enu_m", "receive_enu", "transmit_enu", "sun_enu"):
        error = angle_between_rad(getattr(reference, name), getattr(fast, name)).max()
        # 1 urad is the requirement; what is left (2e-9 rad) comes from SGP4's velocity, used as the
        # derivative, not being exactly the derivative of SGP4's position (~1 cm/s)
        assert error < 0.01 * MICRORAD, name
    assert np.max(np.linalg.norm(reference.position_enu_m - fast.position_enu_m, axis=1)) < 5e-3
    assert np.max(np.abs(reference.velocity_enu_m_s - fast.velocity_enu_m_s)) < 1e-4
    # the commanded alpha/beta from both routes
    p_ref = pointing(reference, config.station, config.pointing)
    p_fast = pointing(fast, config.station, config.pointing)
    assert angle_between_rad(p_ref.commanded_enu, p_fast.commanded_enu).max() < 0.01 * MICRORAD


def test_hermite_is_exact_for_cubics_and_derivatives_fourth_order():
    knots = np.arange(0.0, 11.0)
    cubic = lambda t: 2 * t**3 - t**2 + 3 * t - 5  # noqa: E731
    t = np.linspace(0.0, 10.0, 97)
    derivative = 6 * knots**2 - 2 * knots + 3
    assert np.allclose(hermite(knots, cubic(knots), derivative, t), cubic(t), atol=1e-10)
    d = knot_derivatives(1.0, cubic(knots))
    assert np.allclose(d[2:-2], derivative[2:-2], atol=1e-10)  # 4th order is exact for cubics


def test_hermite_many_is_each_pairs_own_hermite_to_the_bit(rng):
    """Several pairs at once (the line of sight's seven) give each pair's interpolant bit for bit, whatever their
    shapes, at non-uniform knots, at the knots themselves and at both ends; a cubic in every column is exact."""
    from tracker.linalg import hermite_many

    knots = np.cumsum(rng.uniform(0.5, 1.5, 40))
    t = np.concatenate([rng.uniform(knots[0], knots[-1], 500), knots, [knots[0], knots[-1]]])
    pairs = [(rng.normal(size=(40,) + shape), rng.normal(size=(40,) + shape)) for shape in ((3,), (), (2, 3), (1,))]
    got = hermite_many(knots, pairs, t)
    for (values, derivatives), one in zip(pairs, got):
        alone = hermite(knots, values, derivatives, t)
        assert one.shape == alone.shape == (len(t),) + values.shape[1:] and one.tobytes() == alone.tobytes()
        s = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, 38)  # and against the formula written out
        u = ((t - knots[s]) / (knots[s + 1] - knots[s])).reshape((-1,) + (1,) * (values.ndim - 1))
        h = (knots[s + 1] - knots[s]).reshape(u.shape)
        expected = ((2 * u**3 - 3 * u**2 + 1) * values[s] + (u**3 - 2 * u**2 + u) * h * derivatives[s]
                    + (-2 * u**3 + 3 * u**2) * values[s + 1] + (u**3 - u**2) * h * derivatives[s + 1])
        assert np.allclose(one, expected, rtol=1e-12, atol=1e-12)
    cubic = np.stack([knots**3 - 2 * knots, 0.5 * knots**2 + knots, -knots**3], axis=1)
    slope = np.stack([3 * knots**2 - 2, knots + 1, -3 * knots**2], axis=1)
    exact = np.stack([t**3 - 2 * t, 0.5 * t**2 + t, -t**3], axis=1)
    assert np.allclose(hermite_many(knots, [(cubic, slope)], t)[0], exact, rtol=1e-12, atol=1e-9)


def test_geometric_direction_matches_skyfield_altaz(world, pass_window):
    from skyfield.api import wgs84

    config, orientation, ephemeris, _, sat = world
    st = config.station
    offsets = np.linspace(*pass_window, 50)
    ours = sample_line_of_sight(_obs(sat, st, orientation, ephemeris), SAMPLE_EPOCH, offsets)
    topos = wgs84.latlon(st.latitude_deg, st.longitude_deg, elevation_m=st.height_m)
    alt, az, distance = (sat.satellite - topos).at(times(orientation.timescale, SAMPLE_EPOCH, offsets)).altaz()
    skyfield_enu = np.stack([np.cos(alt.radians) * np.sin(az.radians), np.cos(alt.radians) * np.cos(az.radians),
                             np.sin(alt.radians)], -1)
    assert angle_between_rad(ours.position_enu_m, skyfield_enu).max() < 1e-3 * ARCSEC
    assert np.max(np.abs(np.linalg.norm(ours.position_enu_m, axis=1) - distance.m)) < 1e-3
    # sunlit agrees with Skyfield's is_sunlit
    lit = sat.satellite.at(times(orientation.timescale, SAMPLE_EPOCH, offsets)).is_sunlit(ephemeris)
    assert np.array_equal(lit, ours.shadow_margin_m > 0)


def test_the_search_route_gives_the_same_positions(world, pass_window):
    from tracker.sky.orbit import topocentric_enu_m

    config, orientation, ephemeris, _, sat = world
    offsets = np.linspace(*pass_window, 30)
    full = sample_line_of_sight(_obs(sat, config.station, orientation, ephemeris), SAMPLE_EPOCH, offsets).position_enu_m
    light = topocentric_enu_m(_obs(sat, config.station, orientation, ephemeris), SAMPLE_EPOCH, offsets)
    assert np.max(np.linalg.norm(full - light, axis=1)) < 1e-6


def test_rough_elevation_is_within_arcseconds(world, pass_window):
    from tracker.sky.orbit import rough_elevation_deg

    config, orientation, ephemeris, _, sat = world
    offsets = np.linspace(0.0, 86400.0, 500)
    exact = azimuth_elevation_deg(sample_line_of_sight(_obs(sat, config.station, orientation, ephemeris), SAMPLE_EPOCH,
                                                  offsets).position_enu_m)[1]
    rough = rough_elevation_deg(_obs(sat, config.station, orientation, ephemeris), SAMPLE_EPOCH, offsets)
    assert np.max(np.abs(rough - exact)) < 5.0 / 3600  # degrees


def test_velocity_is_the_derivative_of_position(world, pass_window):
    from skyfield.api import wgs84
    from skyfield.framelib import itrs

    config, orientation, ephemeris, _, sat = world
    st = config.station
    t = np.linspace(*pass_window, 20)
    h = 1e-3
    g = sample_line_of_sight(_obs(sat, st, orientation, ephemeris), SAMPLE_EPOCH, np.concatenate([t - h, t, t + h]))
    p = g.position_enu_m.reshape(3, -1, 3)
    fd = (p[2] - p[0]) / (2 * h)
    # SGP4's own velocity differs from the derivative of its position by ~1 cm/s
    assert np.max(np.abs(fd - g.velocity_enu_m_s.reshape(3, -1, 3)[1])) < 0.02  # m/s
    # the frame part (rotating ENU) is exactly Skyfield's frame_xyz_and_velocity(itrs)
    topos = wgs84.latlon(st.latitude_deg, st.longitude_deg, elevation_m=st.height_m)
    _, v = (sat.satellite - topos).at(times(orientation.timescale, SAMPLE_EPOCH, t)).frame_xyz_and_velocity(itrs)
    skyfield_enu = v.m_per_s.T @ st.enu_from_itrs().T
    assert np.max(np.abs(skyfield_enu - g.velocity_enu_m_s.reshape(3, -1, 3)[1])) < 1e-6


def _independent_enu(line1, line2, when, station, finals_path):
    """sgp4 TEME -> PEF by GMST 1982 (UT1) -> ITRF by polar motion -> ENU: no Skyfield at all."""
    from sgp4.api import Satrec, jday
    from sgp4.propagation import gstime

    rows = [line for line in Path(finals_path).read_text().splitlines() if len(line) > 68 and line[58:68].strip()]
    mjd = np.array([float(r[7:15]) for r in rows])
    xp = np.array([float(r[18:27]) for r in rows]) * ARCSEC
    yp = np.array([float(r[37:46]) for r in rows]) * ARCSEC
    dut1 = np.array([float(r[58:68]) for r in rows])
    sat = Satrec.twoline2rv(line1, line2)
    out = []
    for t in when:
        jd, fr = jday(t.year, t.month, t.day, t.hour, t.minute, t.second + t.microsecond * 1e-6)
        error, r_teme, _ = sat.sgp4(jd, fr)
        assert error == 0
        m = jd + fr - 2400000.5
        ut1 = jd + fr + np.interp(m, mjd, dut1) / 86400.0
        theta = gstime(ut1)
        c, s = math.cos(theta), math.sin(theta)
        r_pef = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]]) @ (np.array(r_teme) * 1e3)
        x, y = np.interp(m, mjd, xp), np.interp(m, mjd, yp)
        r_itrf = np.array([[1, 0, x], [0, 1, -y], [-x, y, 1]]) @ r_pef
        a, f = 6378137.0, 1 / 298.257223563
        e2 = f * (2 - f)
        lat, lon = math.radians(station.latitude_deg), math.radians(station.longitude_deg)
        n = a / math.sqrt(1 - e2 * math.sin(lat) ** 2)
        h = station.height_m
        site = np.array([(n + h) * math.cos(lat) * math.cos(lon), (n + h) * math.cos(lat) * math.sin(lon),
                         (n * (1 - e2) + h) * math.sin(lat)])
        enu = np.array([[-math.sin(lon), math.cos(lon), 0],
                        [-math.sin(lat) * math.cos(lon), -math.sin(lat) * math.sin(lon), math.cos(lat)],
                        [math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)]])
        out.append(enu @ (r_itrf - site))
    return np.array(out)


def test_geometry_agrees_with_an_independent_implementation_given_the_same_iers_table():
    config = load_config()
    epoch = dt.datetime(2025, 6, 1, tzinfo=UTC)
    elements = element_set(epoch=epoch, raan_deg=40.0)
    orientation = finals_earth_orientation(FINALS)
    sat = Target(elements, orientation.timescale)
    offsets = np.arange(0.0, 86400.0, 97.0)
    ours = sample_line_of_sight(_obs(sat, config.station, orientation, load_ephemeris()), epoch, offsets).position_enu_m
    when = [epoch + dt.timedelta(seconds=float(s)) for s in offsets]
    theirs = _independent_enu(*elements.tle, when, config.station, FINALS)
    assert angle_between_rad(ours, theirs).max() < 0.1 * ARCSEC
    assert np.max(np.abs(np.linalg.norm(ours, axis=1) - np.linalg.norm(theirs, axis=1))) < 0.1
    # the built-in tables differ only by UT1 and polar motion: a few arcseconds at most for a LEO pass
    builtin = builtin_earth_orientation()
    sat_b = Target(elements, builtin.timescale)
    ours_b = sample_line_of_sight(_obs(sat_b, config.station, builtin, load_ephemeris()), epoch, offsets).position_enu_m
    _, el = azimuth_elevation_deg(theirs)
    visible = el > 10.0
    assert visible.sum() > 5
    difference = angle_between_rad(ours_b[visible], theirs[visible]).max()
    assert 0.1 * ARCSEC < difference < 20 * ARCSEC


def test_point_ahead_eq1_agrees_with_exact_light_time(world, pass_window):
    config, orientation, ephemeris, _, sat = world
    g = sample_line_of_sight(_obs(sat, config.station, orientation, ephemeris), SAMPLE_EPOCH,
                             np.arange(*pass_window, 2.0))
    p = pointing(g, config.station, config.pointing)
    assert np.max(np.abs(p.point_ahead_rad / p.point_ahead_exact_rad - 1.0)) < 0.01
    culmination = np.argmax(p.elevation_deg)
    assert 45e-6 < p.point_ahead_exact_rad[culmination] < 55e-6  # ~50 urad for 350 km near culmination
    # the transmit direction leads the received one along the apparent motion of the satellite
    motion = np.gradient(p.commanded_enu, axis=0)
    assert np.all(np.einsum("ni,ni->n", p.point_ahead_direction_enu, motion) > 0)
