"""Pointing on hand-made geometry: closed-form cases, refraction, the base frame."""

from dataclasses import replace

import numpy as np
import pytest

from tracker.cli.config import load_config
from tracker.linalg import angle_between_rad, unit
from tracker.plan.trajectory import platform_angles
from tracker.sky.orbit import LineOfSight
from tracker.sky.pointing import Command, PointingSettings, point_ahead_eq1_rad, pointing, refracted_elevation_deg
from tracker.sky.station import Weather

C = 299_792_458.0


def _geometry(rho_enu, velocity_enu, n=1):
    """A geometry with the satellite at ``rho_enu`` moving at ``velocity_enu`` (inertial = rotating here)."""
    rho = np.tile(rho_enu, (n, 1)).astype(float)
    v = np.tile(velocity_enu, (n, 1)).astype(float)
    tau = np.linalg.norm(rho, axis=1) / C
    receive = unit(rho - v * tau[:, None])
    transmit = unit(rho + v * tau[:, None])
    return LineOfSight(offset_s=np.arange(n, dtype=float), position_enu_m=rho, velocity_enu_m_s=v,
                       relative_velocity_m_s=v, receive_enu=receive, transmit_enu=transmit,
                       sun_enu=np.tile([0.0, -1.0, 0.0], (n, 1)), shadow_margin_m=np.ones(n), satellite_itrs_m=rho)


def test_a_satellite_straight_overhead_is_beta_zero_and_point_ahead_is_2v_over_c():
    station = replace(load_config().station, mount_yaw_deg=0.0)
    g = _geometry([0.0, 0.0, 350e3], [7600.0, 0.0, 0.0])
    p = pointing(g, station, PointingSettings(Command.RECEIVE, False))
    assert p.elevation_deg[0] == pytest.approx(90.0)
    assert p.range_m[0] == pytest.approx(350e3)
    assert p.v_perp_m_s[0] == pytest.approx(7600.0)
    assert p.point_ahead_rad[0] == pytest.approx(2 * 7600.0 / C, rel=1e-12)
    assert p.point_ahead_exact_rad[0] == pytest.approx(2 * 7600.0 / C, rel=1e-6)
    straight_up = pointing(replace(g, receive_enu=np.array([[0.0, 0.0, 1.0]])), station,
                           PointingSettings(Command.RECEIVE, False))
    assert straight_up.tilt_rad[0] == 0.0
    assert platform_angles(straight_up, station)[1][0] == 0.0
    # along the line of sight the velocity turns nothing
    radial = pointing(_geometry([0.0, 0.0, 350e3], [0.0, 0.0, 7600.0]), station,
                      PointingSettings(Command.RECEIVE, False))
    assert radial.v_perp_m_s[0] == pytest.approx(0.0, abs=1e-9) and radial.range_rate_m_s[0] == pytest.approx(7600.0)


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, -30.0])
def test_commanded_direction_in_the_base_frame(yaw_deg):
    station = replace(load_config().station, mount_yaw_deg=yaw_deg)
    # a satellite due east at 60 deg elevation
    el = np.radians(60.0)
    g = _geometry([np.cos(el) * 1e6, 0.0, np.sin(el) * 1e6], [0.0, 0.0, 0.0])
    p = pointing(g, station, PointingSettings(Command.RECEIVE, False))
    assert np.degrees(p.tilt_rad[0]) == pytest.approx(30.0, abs=1e-3)  # tilt = zenith angle, upright mount
    alpha, beta = platform_angles(p, station)
    assert np.degrees(beta[0]) == pytest.approx(30.0, abs=1e-3)
    # the base x axis points at azimuth yaw: the boresight's azimuth in the base frame is 90 - yaw
    base = p.commanded_enu @ station.base_from_enu().T
    x, y = base[0, 0], base[0, 1]
    assert np.allclose(base[0], [np.sin(alpha[0]) * np.sin(beta[0]), -np.cos(alpha[0]) * np.sin(beta[0]),
                                 np.cos(beta[0])])
    azimuth_in_base = np.degrees(np.arctan2(-y, x))  # from base x towards base -y (clockwise seen from above)
    assert (azimuth_in_base - (90.0 - yaw_deg) + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1e-3)


def test_transmit_leads_receive_and_command_selects():
    station = load_config().station
    g = _geometry([3e5, 2e5, 4e5], [1000.0, -7000.0, 500.0])
    tx = pointing(g, station, PointingSettings(Command.TRANSMIT, False))
    rx = pointing(g, station, PointingSettings(Command.RECEIVE, False))
    assert angle_between_rad(tx.commanded_enu, g.transmit_enu).max() < 1e-15
    assert angle_between_rad(rx.commanded_enu, g.receive_enu).max() < 1e-15
    assert angle_between_rad(tx.commanded_enu, rx.commanded_enu)[0] == pytest.approx(tx.point_ahead_exact_rad[0])


def test_refraction_matches_skyfield_and_is_smooth():
    from skyfield.earthlib import refract

    weather = Weather(5.0, 730.0)
    el = np.linspace(10.0, 89.0, 200001)
    ours = refracted_elevation_deg(el, weather)
    assert np.max(np.abs(ours - refract(el, 5.0, 730.0))) < 3e-5  # Skyfield's own stopping tolerance
    # smooth: at a 0.0004 deg step the second differences are the curvature (< 2e-10 deg) and the third
    # at rounding level; Skyfield's refract stops iterating at a tolerance, so its steps jump (3e-8 deg)
    assert np.max(np.abs(np.diff(ours, 2))) < 2e-10 and np.max(np.abs(np.diff(ours, 3))) < 1e-12
    assert np.max(np.abs(np.diff(refract(el, 5.0, 730.0), 2))) > 1e-8
    assert np.all(ours > el)


def test_refraction_raises_the_commanded_direction_only():
    station = replace(load_config().station, weather=Weather(10.0, 1010.0))
    g = _geometry([8e5, 0.0, 4e5], [0.0, 7000.0, 0.0])
    bent = pointing(g, station, PointingSettings(Command.RECEIVE, True))
    straight = pointing(g, station, PointingSettings(Command.RECEIVE, False))
    assert bent.elevation_deg[0] == straight.elevation_deg[0]  # the geometric elevation is kept
    lift = np.degrees(np.arcsin(bent.commanded_enu[0, 2]) - np.arcsin(straight.commanded_enu[0, 2]))
    assert lift == pytest.approx(bent.elevation_refracted_deg[0] - bent.elevation_deg[0], rel=1e-3)
    assert 0.01 < lift < 0.1  # a few arcminutes at 26 deg


def test_eq1_value_for_a_350_km_pass():
    assert point_ahead_eq1_rad(7.5e3) * 1e6 == pytest.approx(50.035, abs=1e-3)
