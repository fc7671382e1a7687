"""The mount's tilt and yaw: the base frame, and passes that a tilted cone brings into the workspace."""

from dataclasses import replace
import datetime as dt
import math

import numpy as np
import pytest

from tracker.cli.config import load_config
from tracker.linalg import mount_rotation
from tracker.sky.station import Station

from helpers import observation, sample_element_set

UTC = dt.timezone.utc


def upright(yaw_deg):
    psi = math.radians(yaw_deg)
    return np.array([[math.sin(psi), math.cos(psi), 0.0], [-math.cos(psi), math.sin(psi), 0.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("yaw", [0.0, 17.5, -200.0])
def test_an_upright_mount_is_exactly_the_yawed_frame(yaw):
    station = Station(name="s", latitude_deg=31.0, longitude_deg=-115.0, height_m=2800.0, mount_yaw_deg=yaw)
    assert np.array_equal(station.base_from_enu(), upright(yaw))
    assert np.allclose(mount_rotation(math.radians(yaw), 0.0, 0.0), upright(yaw), atol=1e-16)


def test_a_tilted_mount_leans_its_normal_towards_the_azimuth():
    for tilt, azimuth in ((30.0, 90.0), (12.0, 0.0), (45.0, 233.0)):
        station = Station(name="s", latitude_deg=31.0, longitude_deg=-115.0, height_m=2800.0, mount_yaw_deg=40.0,
                          mount_tilt_deg=tilt, mount_tilt_azimuth_deg=azimuth)
        m = station.base_from_enu()
        assert m @ m.T == pytest.approx(np.eye(3), abs=1e-15) and np.linalg.det(m) == pytest.approx(1.0, abs=1e-15)
        t, a = math.radians(tilt), math.radians(azimuth)
        assert station.mount_normal_enu() == pytest.approx([math.sin(t) * math.sin(a), math.sin(t) * math.cos(a),
                                                            math.cos(t)], abs=1e-15)
        # the yaw is measured in the tilted base: the turn that tilts Up takes the upright axes along
        h = np.array([-math.cos(a), math.sin(a), 0.0])
        from scipy.spatial.transform import Rotation

        turn = Rotation.from_rotvec(t * h).as_matrix()
        assert m == pytest.approx(upright(40.0) @ turn.T, abs=1e-14)


def test_a_tilted_cone_brings_a_low_pass_into_the_workspace():
    from tracker.plan.trajectory import PlanSettings, plan_pass
    from tracker.sky.orbit import sample_line_of_sight
    from tracker.sky.passes import find_passes
    from tracker.sky.pointing import pointing
    from tracker.sky.station import azimuth_elevation_deg

    config = load_config()
    start = dt.datetime(2026, 12, 15, 0, 0, tzinfo=UTC)
    end = start + dt.timedelta(hours=3)
    seen = observation(sample_element_set(), config.station)
    low = [p for p in find_passes(seen, start, end, config.pointing, config.limits.beta_max_rad) if not p.trackable][0]
    assert 15.0 < low.max_elevation_deg < 45.0
    g = sample_line_of_sight(seen, low.culmination_utc, np.zeros(1))
    az, el = azimuth_elevation_deg(pointing(g, config.station, config.pointing).commanded_enu[0])
    # tilted so that the culmination is 35 deg from the normal, inside the 40 deg cone
    tilted = replace(config.station, mount_tilt_deg=round(90.0 - float(el) - 35.0, 1), mount_tilt_azimuth_deg=float(az))
    again = observation(sample_element_set(), tilted)
    found = [p for p in find_passes(again, start, end, config.pointing, config.limits.beta_max_rad)
             if abs((p.rise_utc - low.rise_utc).total_seconds()) < 1.0]
    assert found and found[0].trackable
    plan = plan_pass(again, found[0], config.hexapod, config.pointing, PlanSettings(rate_hz=1.0))
    t = plan.trajectory.tracked()  # the moves from and to park tilt a little beyond, with the beam off
    assert np.all(np.abs(t.beta_rad) <= config.limits.beta_max_rad + 1e-9)
    # beta is the angle of the commanded direction from the tilted base's normal, whatever route computed it
    track = plan.track
    inside = track.tracked
    normal = tilted.mount_normal_enu()
    off = np.arccos(np.clip(track.pointing.commanded_enu[inside] @ normal, -1.0, 1.0))
    assert off.min() == pytest.approx(math.radians(35.0), abs=math.radians(0.2))  # at culmination, as tilted
    assert off.max() <= config.limits.beta_max_rad + 1e-6
    assert np.abs(t.beta_rad).min() == pytest.approx(off.min(), abs=1e-4)
