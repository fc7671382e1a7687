"""[acquisition] settings and the sky frame of a predicted track (tracker.plan.acquisition)."""

import datetime as dt

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from tracker.cli.config import load_config, parse_config
from tracker.exceptions import ConfigError
from tracker.plan.acquisition import (
    AcquisitionSettings,
    ScanPattern,
    line_of_sight_rate,
    offset_directions,
    sky_frame,
    sky_offsets,
)

from helpers import observation, sample_element_set

STATION = "[station]\nlatitude_deg = 31.0444\nlongitude_deg = -115.4637\nheight_m = 2800.0\n"


def test_defaults_and_the_spacings_they_give():
    a = load_config().acquisition
    assert a == AcquisitionSettings()
    assert (a.k_sigma, a.fov_rad, a.pattern, a.overlap, a.camera_rate_hz, a.enabled) == (
        3.0, 4e-3, ScanPattern.SPIRAL, 0.2, 20.0, False)
    assert a.line_spacing_rad == pytest.approx(3.2e-3, abs=1e-15)
    assert a.frame_spacing_rad == pytest.approx(2.4e-3, abs=1e-15)  # 4^2 = 3.2^2 + 2.4^2
    # footprints of radius fov/2 on the grid line x frame spacing leave no gap: the grid's farthest point is r away
    assert (a.line_spacing_rad / 2) ** 2 + (a.frame_spacing_rad / 2) ** 2 == pytest.approx((a.fov_rad / 2) ** 2)


@pytest.mark.parametrize("line, message", [
    ("overlap = 1.5", "site.toml:6: acquisition.overlap: must be within [0, 0.9], got 1.5"),
    ("pattern = \"zigzag\"", "site.toml:6: acquisition.pattern: must be one of spiral, raster, got 'zigzag'"),
    ("fov_mrad = 0", "site.toml:6: acquisition.fov_mrad: must be within (0, 1000], got 0"),
    ("estimator_window_s = 0.05", "site.toml:6: acquisition.estimator_window_s: must hold at least two frames at "
                                  "camera_rate_hz = 20, got 0.05"),
    ("fov_deg = 4", "site.toml:6: acquisition.fov_deg: unknown key (did you mean fov_mrad?)"),
])
def test_bad_values_are_one_line_naming_file_line_and_key(tmp_path, line, message):
    path = tmp_path / "site.toml"
    path.write_text(STATION + f"[acquisition]\n{line}\n")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(info.value) == f"{path.parent}/{message}"


def test_settings_round_trip_through_the_configuration_as_used(tmp_path):
    path = tmp_path / "site.toml"
    path.write_text(STATION + "[acquisition]\nfov_mrad = 2.5\npattern = \"raster\"\nenabled = true\n"
                              "camera_noise_urad = 3.0\n")
    config = load_config(path)
    again = parse_config(config.to_toml(), "again", tmp_path)
    assert again.acquisition == config.acquisition
    assert again.acquisition.fov_rad == 2.5e-3 and again.acquisition.camera_noise_rad == 3e-6
    assert again.acquisition.pattern is ScanPattern.RASTER and again.acquisition.enabled


@pytest.fixture(scope="module")
def line_of_sight():
    """The shipped sample's line of sight over the default station, 01:41:30Z-01:41:40Z at 10 Hz, and 1 ms apart."""
    from tracker.sky.orbit import sample_line_of_sight

    obs = observation(sample_element_set(), load_config().station)
    origin = dt.datetime(2026, 12, 14, 1, 41, 30, tzinfo=dt.timezone.utc)
    t = np.arange(0.0, 10.0, 0.1)
    return [sample_line_of_sight(obs, origin, t + shift) for shift in (-1e-3, 0.0, 1e-3)]


def test_the_rate_of_the_line_of_sight_against_central_differences(line_of_sight):
    before, now, after = line_of_sight

    def u(g):
        return g.position_enu_m / np.linalg.norm(g.position_enu_m, axis=1, keepdims=True)

    finite = (u(after) - u(before)) / 2e-3
    rate = line_of_sight_rate(now.position_enu_m, now.velocity_enu_m_s)
    # 3e-8 rad/s of ~15 mrad/s (the Skyfield velocity and the positions' differences differ at 2e-6)
    assert np.max(np.linalg.norm(rate - finite, axis=1)) < 3e-8
    assert 5e-3 < np.min(np.linalg.norm(rate, axis=1))
    along, cross = sky_frame(u(now), rate)
    d = u(now)
    # right-handed (along, cross, d), along the motion
    assert np.allclose(np.cross(along, cross), d, atol=1e-12)
    assert np.allclose(np.sum(along * d, axis=1), 0.0, atol=1e-12)
    assert np.all(np.sum(along * finite, axis=1) > 0.999999 * np.linalg.norm(finite, axis=1))


def test_a_still_direction_gets_the_horizontal_frame():
    d = np.array([[0.0, 0.6, 0.8], [0.0, 0.0, 1.0]])
    along, cross = sky_frame(d, np.zeros((2, 3)))
    assert np.allclose(along, [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    assert np.allclose(np.cross(along, cross), d)


unit_angles = st.floats(min_value=-0.2, max_value=0.2, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 2 * np.pi), st.floats(0.05, 1.5), st.floats(0.0, 2 * np.pi), unit_angles, unit_angles)
def test_offsets_and_directions_are_each_others_inverse(azimuth, elevation, heading, along_rad, cross_rad):
    d = np.array([[np.cos(elevation) * np.sin(azimuth), np.cos(elevation) * np.cos(azimuth), np.sin(elevation)]])
    rate = np.array([[np.cos(heading), np.sin(heading), 0.3]])
    along, cross = sky_frame(d, rate)
    s = offset_directions(d, along, cross, np.array([[along_rad, cross_rad]]))
    assert np.allclose(sky_offsets(d, along, cross, s), [[along_rad, cross_rad]], atol=1e-13)
    # the offset's angle from d: small offsets are angles on the sky
    assert np.arccos(np.clip(np.sum(s * d), -1, 1)) == pytest.approx(np.hypot(along_rad, cross_rad),
                                                                      rel=0.02, abs=1e-7)
