"""The simulated camera's pure parts: the true satellite (sky/truth.py) and what the camera sees (plan/camera.py)."""

import datetime as dt

import numpy as np
import pytest

from tests.helpers import observation, sample_element_set
from tracker.exceptions import SettingError
from tracker.hexapod.attitude import Convention, rotation_matrix
from tracker.hexapod.geometry import PlatformGeometry
from tracker.hexapod.kinematics import leg_lengths_m
from tracker.plan.camera import (
    Camera,
    camera_axes_enu,
    camera_offsets_rad,
    in_field,
    lengths_at,
    measured_offsets_rad,
    off_axis_rad,
    pointed_poses,
    residual_statistics,
    sky_instants_ns,
)
from tracker.sky.orbit import Observation, sample_line_of_sight, times
from tracker.sky.pointing import PointingSettings, refract_direction
from tracker.sky.station import Station
from tracker.sky.truth import BiasedTarget, TrueSky
from tracker.timeutil import utc_ns

UTC = dt.timezone.utc
CULMINATION = dt.datetime(2026, 12, 14, 1, 42, 1, tzinfo=UTC)  # the shipped sample's first pass, 80.6 deg


@pytest.fixture(scope="module")
def predicted():
    from tracker.cli.config import load_config

    return observation(sample_element_set(), load_config(None).station)


def _truth(predicted, bias_s, cross_m):
    return Observation(BiasedTarget(predicted.target, bias_s, cross_m), predicted.station, predicted.earth,
                       predicted.ephemeris)


def _random_rotations(rng, n):
    q, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    return q * np.sign(np.linalg.det(q))[:, None, None]


def test_offsets_of_a_direction_built_at_known_angles(rng):
    axes = _random_rotations(rng, 7)
    angles = rng.uniform(-0.3, 0.3, (7, 2))
    s = (np.tan(angles[:, :1]) * axes[:, :, 0] + np.tan(angles[:, 1:]) * axes[:, :, 1] + axes[:, :, 2])
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    got = camera_offsets_rad(s, axes)
    assert np.max(np.abs(got - angles)) < 1e-14
    for k in range(7):  # each row of the batch is the single-frame call
        assert np.array_equal(camera_offsets_rad(s[k:k + 1], axes[k:k + 1])[0], got[k])
    # off axis: the angle from the boresight, against the arccos of the dot product
    expected = np.arccos(np.clip(np.sum(s * axes[:, :, 2], axis=1), -1, 1))
    assert np.max(np.abs(off_axis_rad(s, axes) - expected)) < 1e-12


def test_the_field_of_view_is_a_circle_of_half_the_field():
    axes = np.repeat(np.eye(3)[None], 4, axis=0)
    half = 2e-3
    angle = np.array([half - 1e-9, half + 1e-9, half - 1e-9, 3.0])  # the last: behind the camera
    heading = np.array([0.0, 0.0, 2.2, 0.0])
    s = np.stack([np.sin(angle) * np.cos(heading), np.sin(angle) * np.sin(heading), np.cos(angle)], 1)
    assert in_field(s, axes, 2 * half).tolist() == [True, False, True, False]


@pytest.mark.parametrize("leg_offsets_m", [None, (4e-3, -2.5e-3, 1e-3, 0.0, -6e-3, 3e-3)])
def test_the_camera_frame_from_the_legs_is_the_platform_frame_through_the_mount(leg_offsets_m):
    # the legs are the actuators' lengths, as a controller reports them: with a calibration's leg offsets
    # (eq. 11's o_i) the pose is that of the joint-centre distances, the lengths less the offsets
    geometry = PlatformGeometry(leg_offsets_m=leg_offsets_m)
    alpha, beta = np.array([0.3, 2.0, 4.1]), np.array([0.05, 0.12, 0.2])  # the paper's ring is at 16-23 deg
    q = rotation_matrix(alpha, beta, Convention.TILT)
    position = np.broadcast_to(geometry.home_position_m, (3, 3))
    lengths = leg_lengths_m(position, q, geometry)
    found_r, found_q, converged = pointed_poses(lengths, geometry, np.asarray(geometry.home_position_m), np.eye(3))
    assert converged.all()
    assert np.max(np.abs(found_q - q)) < 1e-9 and np.max(np.abs(found_r - position)) < 1e-9
    station = Station(latitude_deg=49.9, longitude_deg=14.8, height_m=500.0, mount_yaw_deg=30.0,
                      mount_tilt_deg=10.0, mount_tilt_azimuth_deg=200.0)
    axes = camera_axes_enu(found_q, station.base_from_enu())
    base = station.base_from_enu()  # rows: the base axes in ENU
    for k in range(3):  # the boresight Q z in the base frame, its ENU components by the rows of the mount
        boresight_base = q[k] @ np.array([0.0, 0.0, 1.0])
        assert np.allclose(axes[k, :, 2], boresight_base @ base, atol=1e-9)
        assert np.allclose(axes[k].T @ axes[k], np.eye(3), atol=1e-12)


def test_lengths_between_status_replies_are_linear_and_extrapolated_beyond():
    status_ns = np.array([1_000, 2_000, 4_000])
    status_mm = np.array([[1.0] * 6, [2.0] * 6, [6.0] * 6]) + np.arange(6)
    got, bracketed = lengths_at(np.array([1_500, 3_000, 4_000, 5_000, 500]), status_ns, status_mm)
    assert np.allclose(got[:, 0], [1.5, 4.0, 6.0, 8.0, 0.5]) and np.allclose(got[:, 5] - got[:, 0], 5.0)
    assert bracketed.tolist() == [True, True, True, False, False]
    held, bracketed = lengths_at(np.array([7, 9]), np.array([9]), status_mm[:1])
    assert np.array_equal(held, status_mm[[0, 0]]) and bracketed.tolist() == [False, True]


def test_the_timeline_maps_controller_time_to_the_pass():
    sky = 1_797_212_521_000_000_000
    t0 = 1_797_577_357_272_748_206
    t = t0 + np.array([0, 1, 50_000_000, 600_000_000_000])
    assert sky_instants_ns(t, sky, t0, 1.0).tolist() == (sky + t - t0).tolist()
    assert sky_instants_ns(t, sky, t0, 20.0).tolist() == [sky, sky + 20, sky + 1_000_000_000,
                                                          sky + 12_000_000_000_000]
    assert sky_instants_ns(t, sky, t0, 0.5).tolist()[2] == sky + 25_000_000


def test_noise_is_seeded_and_has_its_sigma():
    true = np.zeros((20000, 2))
    a = measured_offsets_rad(true, 10e-6, np.random.default_rng(7))
    b = measured_offsets_rad(true, 10e-6, np.random.default_rng(7))
    assert np.array_equal(a, b)
    assert abs(a.std() / 10e-6 - 1) < 0.02 and abs(a.mean()) < 0.3e-6  # 40000 draws: 0.5 % and 0.07 urad (1 sigma)
    assert abs(np.corrcoef(a[:, 0], a[:, 1])[0, 1]) < 0.03
    assert np.array_equal(measured_offsets_rad(true + 1e-3, 0.0, None), true + 1e-3)


def test_camera_settings_are_checked_in_the_options_units():
    with pytest.raises(SettingError, match="fov_rad: must be within .* got 0 mrad"):
        Camera(fov_rad=0.0, rate_hz=20.0, latency_s=0.05, noise_rad=0.0)
    with pytest.raises(SettingError, match="noise_rad: .* got -1 urad"):
        Camera(fov_rad=4e-3, rate_hz=20.0, latency_s=0.05, noise_rad=-1e-6)
    camera = Camera(fov_rad=4e-3, rate_hz=30.0, latency_s=0.05, noise_rad=0.0)
    assert camera.period_ns == 33_333_333 and camera.latency_ns == 50_000_000 and camera.sigma_rad == 0.1e-6


def test_residual_statistics():
    residual = np.array([[3e-6, 4e-6], [0.0, 0.0], [-6e-6, 8e-6]])
    stats = residual_statistics(residual, np.hypot(residual[:, 0], residual[:, 1]))
    assert stats["frames"] == 3 and stats["max_urad"] == 10.0 and stats["median_urad"] == 5.0
    assert stats["rms_urad"] == round(np.sqrt((25 + 100) / 3), 3) and stats["mean_dx_urad"] == -1.0
    assert residual_statistics(np.zeros((0, 2)), np.zeros(0)) is None


# -- the true satellite ---------------------------------------------------------------------------

def test_the_truth_is_the_prediction_shifted_in_time_and_moved_along_the_orbit_normal(predicted):
    t = times(predicted.timescale, CULMINATION, np.array([0.0, 30.0, 61.5]))
    r0, v0 = predicted.target.gcrs_state_m(t, 0.5)
    r, v = BiasedTarget(predicted.target, 0.5, 0.0).gcrs_state_m(t)
    assert np.array_equal(r, r0) and np.array_equal(v, v0)
    r, v = BiasedTarget(predicted.target, 0.5, 300.0).gcrs_state_m(t, -0.001)
    r0, v0 = predicted.target.gcrs_state_m(t, 0.499)
    moved = r - r0
    assert np.allclose(np.linalg.norm(moved, axis=1), 300.0, rtol=1e-12)
    assert np.max(np.abs(np.sum(moved * r0, axis=1) / np.linalg.norm(r0, axis=1))) < 1e-6  # across the radius
    assert np.max(np.abs(np.sum(moved * v0, axis=1) / np.linalg.norm(v0, axis=1))) < 1e-6  # and the velocity
    assert np.all(np.sum(moved * np.cross(r0, v0), axis=1) > 0)  # along +r x v
    with pytest.raises(ValueError, match="time_bias_s"):
        BiasedTarget(predicted.target, float("nan"))


def test_the_true_sky_interpolates_the_exact_route(predicted):
    truth = _truth(predicted, 0.5, 300.0)
    settings = PointingSettings()  # transmit, refracted
    sky = TrueSky(truth, settings, window_s=60.0)
    start = utc_ns(CULMINATION)
    instants = start + np.array([-37_300_000_000, 0, 123_456_789, 20_000_000_000, 59_950_000_000, 150_000_000_000])
    got = sky.directions(instants[:5])
    assert sky.windows == 1
    later = sky.directions(instants[5:])  # beyond the window: a new one
    assert sky.windows == 2
    origin = start // 10**9
    exact = sample_line_of_sight(truth, origin, (instants - origin * 10**9) / 1e9)
    from tracker.sky.pointing import pointing

    weather = truth.station.refraction_weather()
    receive = refract_direction(exact.receive_enu, weather)
    target = pointing(exact, truth.station, settings).commanded_enu
    both = np.concatenate([got.receive_enu, later.receive_enu])
    assert np.max(np.linalg.norm(both - receive, axis=1)) < 1e-8  # rad
    assert np.max(np.linalg.norm(np.concatenate([got.target_enu, later.target_enu]) - target, axis=1)) < 1e-8
    # the same instant from another window: the same direction to interpolation accuracy
    again = TrueSky(truth, settings, window_s=60.0).directions(instants[1:2]).receive_enu
    assert np.linalg.norm(again[0] - got.receive_enu[1]) < 1e-9


def test_a_time_bias_and_a_cross_track_offset_move_the_satellite_as_closed_forms_say(predicted):
    """The truth minus the prediction, seen from the station, to first order: ``b (I - d d^T) v_sat / rho`` for a
    time bias (``v_sat`` inertial: the station's own motion is not shifted; second order: 1 % a second of bias),
    ``c (I - d d^T) n / rho`` for a cross-track offset ``c`` along the orbit normal ``n``."""
    origin = utc_ns(CULMINATION) // 10**9
    offsets = np.array([-60.0, 0.0, 45.0])
    pred = sample_line_of_sight(predicted, origin, offsets)
    d = pred.position_enu_m / np.linalg.norm(pred.position_enu_m, axis=1, keepdims=True)
    rho = np.linalg.norm(pred.position_enu_m, axis=1)
    # the station's inertial velocity on ENU axes: the Earth's rotation, eastwards
    from tracker.sky.orbit import EARTH_ANGULAR_VELOCITY_RAD_S
    from tracker.sky.station import itrs_from_geodetic_m

    st = predicted.station
    axis_distance = np.hypot(*itrs_from_geodetic_m(st.latitude_deg, st.longitude_deg, st.height_m)[:2])
    station_v = np.array([EARTH_ANGULAR_VELOCITY_RAD_S * axis_distance, 0.0, 0.0])
    v_sat = pred.relative_velocity_m_s + station_v
    for bias in (0.5, -0.3):
        true = sample_line_of_sight(_truth(predicted, bias, 0.0), origin, offsets)
        s = true.position_enu_m / np.linalg.norm(true.position_enu_m, axis=1, keepdims=True)
        expected = bias * (v_sat - np.sum(v_sat * d, axis=1, keepdims=True) * d) / rho[:, None]
        moved = s - d
        assert np.max(np.linalg.norm(moved - expected, axis=1) / np.linalg.norm(expected, axis=1)) < 0.01
    true = sample_line_of_sight(_truth(predicted, 0.0, 300.0), origin, offsets)
    s = true.position_enu_m / np.linalg.norm(true.position_enu_m, axis=1, keepdims=True)
    from skyfield.framelib import itrs

    t = times(predicted.timescale, origin, offsets)
    r, v = predicted.target.gcrs_state_m(t)
    normal = np.cross(r, v)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    normal_enu = np.einsum("ij,jkn,nk->ni", st.enu_from_itrs(), itrs.rotation_at(t), normal)
    expected = 300.0 * (normal_enu - np.sum(normal_enu * d, axis=1, keepdims=True) * d) / rho[:, None]
    assert np.max(np.linalg.norm(s - d - expected, axis=1) / np.linalg.norm(expected, axis=1)) < 1e-3
    assert np.max(np.abs(np.linalg.norm(expected, axis=1) * rho / 300.0 - 1)) < 0.05  # high: across the sight line
