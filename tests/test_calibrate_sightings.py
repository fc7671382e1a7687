"""Star and satellite sightings (issue 15 items 3-5): parse, plan a night, simulate, fit, check, the recording."""

import datetime as dt
import json
import math

import numpy as np
import pytest

import tracker
from tracker.calibrate.assess import exact_cone_error, predicted_cone_error
from tracker.calibrate.fit import SightingProblem, fit
from tracker.calibrate.measurements import SightingRows, format_sightings, parse_measurements
from tracker.calibrate.model import PlatformModel
from tracker.calibrate.observe import plan_sightings, star_filter
from tracker.calibrate.simulate import drawn_truth, simulated_offsets_rad
from tracker.calibrate.targets import star_directions
from tracker.cli.config import load_config
from tracker.exceptions import MeasurementError
from tracker.live.sim import ControllerSim
from tracker.shipped import shipped_file
from tracker.sky.earth import earth_orientation, load_ephemeris
from tracker.sky.stars import load_catalogue
from tracker.timeutil import utc_ns

from helpers import run

DESIGNED = str(shipped_file("config", "designed-example.toml"))
TWO_ARCSEC = 2.0 / 206264.80624709636
NIGHT = dt.datetime(2026, 12, 14, 4, 0, tzinfo=dt.timezone.utc)  # 21:00 local at San Pedro Martir


@pytest.fixture(scope="module")
def sky():
    config = load_config(DESIGNED)
    earth, ephemeris, catalogue = earth_orientation(config.earth), load_ephemeris(), load_catalogue()
    model = PlatformModel.of(config.hexapod, config.station)

    visible = star_filter(config.station, earth, catalogue, ephemeris, min_elevation_deg=10.0, sun_min_deg=30.0,
                          moon_min_deg=15.0, vmag_max=5.5, sun_max_elevation_deg=-12.0, double_within_arcsec=30.0)

    def schedule(start, count=30):
        stars, times, legs, r, q, _ = plan_sightings(model, config.hexapod, config.station, earth, utc_ns(start),
                                                     count, 10.0, TWO_ARCSEC, visible, catalogue, ephemeris)
        n = len(stars)
        nan = np.full(n, np.nan)
        rows = SightingRows("schedule", np.arange(n) + 1, times, legs, np.zeros((n, 2)), np.full(n, TWO_ARCSEC), nan,
                            nan, tuple(f"HR {catalogue.number[i]}" for i in stars), nan, nan, nan, nan, nan, nan)
        return rows, star_directions(rows, config.station, earth, catalogue), (r, q), visible

    return config, model, schedule


@pytest.fixture(scope="module")
def nights(sky):
    _, _, schedule = sky
    return schedule(NIGHT), schedule(NIGHT + dt.timedelta(hours=2))


def test_a_planned_night_is_reachable_dark_and_in_time_order(sky, nights):
    config, model, _ = sky
    (rows, direction, (r, q), visible), _ = nights
    assert len(rows) == 30 and len(set(rows.star)) == 30
    assert np.all(np.diff(rows.time_ns) > 10e9)  # each held 10 s, then a slew
    catalogue = load_catalogue()
    for k in range(30):
        assert catalogue.lookup(rows.star[k]) in visible(int(rows.time_ns[k]))
    boresight = np.einsum("ij,njk,k->ni", config.station.base_from_enu().T, q, config.geometry.boresight())
    assert np.max(np.degrees(np.arccos(np.clip(np.einsum("ni,ni->n", boresight, direction), -1, 1)))) < 1e-6
    tilt = np.degrees(np.arccos(q[:, 2, 2]))
    assert tilt.max() <= math.degrees(config.limits.beta_max_rad) and tilt.max() > 20  # the cone is used


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_30_sightings_bring_the_cone_within_100_urad_and_held_out_residuals_to_the_noise(sky, nights, seed):
    """Issue 15's acceptance: Table-1-sized truths on the designed platform, 30 planned sightings at 2"."""
    config, model, _ = sky
    (rows, direction, _, _), (held_rows, held_direction, _, _) = nights
    truth = drawn_truth(model, config.hexapod, np.random.default_rng(seed))
    rng = np.random.default_rng(100 + seed)
    sigma = np.full(len(rows), TWO_ARCSEC)
    measured = simulated_offsets_rad(model, truth, rows.lengths_m, direction, sigma, rng)
    held = simulated_offsets_rad(model, truth, held_rows.lengths_m, held_direction, sigma, rng)
    from dataclasses import replace

    result = fit(SightingProblem(model, replace(rows, offset_rad=measured), direction, sigma), model)
    before = exact_cone_error(model, model.nominal_vector, truth, config.hexapod)
    after = exact_cone_error(model, result.theta, truth, config.hexapod)
    assert 1.5e-3 < before.max() < 5e-3  # ~2.5 mrad: the drawing's errors
    assert after.max() <= 100e-6
    check = SightingProblem(model, replace(held_rows, offset_rad=held), held_direction, sigma)
    residual, _ = check.residuals(result.theta)
    assert np.sqrt((residual**2).mean()) <= 1.5
    drawing, _ = check.residuals(model.nominal_vector)
    assert np.sqrt((drawing**2).mean()) > 30
    predicted = predicted_cone_error(model.state(result.theta), result.covariance, config.hexapod, 3.0)
    assert after.max() < predicted.max() < 3 * after.max() + 100e-6  # the 3-sigma prediction covers the truth
    motions = dict(result.motions)
    assert motions["the six platform joints moved together along the platform's z (the boresight's direction: the "
                   "platform along its line of sight)"] < 0.01  # sightings are blind to it
    assert motions["the mount alone, turned about E"] > 0.05


SIGHTING_HEADER = "utc,l1_mm,l2_mm,l3_mm,l4_mm,l5_mm,l6_mm,star,dx_arcsec,dy_arcsec"
LEGS = "1000,1000,1000,1000,1000,1000"


@pytest.mark.parametrize("text, message", [
    (SIGHTING_HEADER + f"\n2026-12-14T04:00:00Z,{LEGS},Vegaa,1,2\n", "s.csv:2: star: unknown star 'Vegaa'"),
    (SIGHTING_HEADER + f"\n2026-12-14T04:00:00Z,{LEGS},Vega,1,2\nyesterday,{LEGS},Vega,1,2\n",
     "s.csv:3: utc: not an ISO 8601 time"),
    (SIGHTING_HEADER.replace(",star", ",star,ra_deg") + f"\n2026-12-14T04:00:00Z,{LEGS},Vega,3,1,2\n",
     "s.csv:1: give the star as star or as ra_deg, dec_deg, not both"),
    (SIGHTING_HEADER.replace(",star", ",ra_deg") + f"\n2026-12-14T04:00:00Z,{LEGS},3,1,2\n",
     "s.csv:1: give ra_deg and dec_deg together"),
    (SIGHTING_HEADER.replace(",star", ",ra_deg,dec_deg") + f"\n2026-12-14T04:00:00Z,{LEGS},3,95,1,2\n",
     "s.csv:2: dec_deg: must be within [-90, 90], got 95"),
    (SIGHTING_HEADER + f",sigma_arcsec\n2026-12-14T04:00:00Z,{LEGS},Vega,1,2,-1\n",
     "s.csv:2: sigma_arcsec: must be > 0, got -1"),
    (SIGHTING_HEADER.replace(",dy_arcsec", "") + f"\n2026-12-14T04:00:00Z,{LEGS},Vega,1\n",
     "s.csv:1: missing column dy_arcsec"),
    (SIGHTING_HEADER + f",pressure_hpa\n2026-12-14T04:00:00Z,{LEGS},Vega,1,2,2000\n",
     "s.csv:2: pressure_hpa: must be within [0, 1100], got 2000"),
])
def test_a_malformed_sighting_is_one_error_naming_file_and_line(text, message):
    with pytest.raises(MeasurementError) as info:
        rows = parse_measurements(text, "s.csv")
        star_directions(rows, load_config(DESIGNED).station, earth_orientation(load_config(DESIGNED).earth))
    assert str(info.value).startswith(message), str(info.value)
    assert "\n" not in str(info.value)


def test_an_unknown_star_suggests_the_right_one():
    rows = parse_measurements(SIGHTING_HEADER + f"\n2026-12-14T04:00:00Z,{LEGS},Betelgeus,1,2\n", "s.csv")
    with pytest.raises(MeasurementError, match="did you mean Betelgeuse"):
        star_directions(rows, load_config(DESIGNED).station, earth_orientation(load_config(DESIGNED).earth))


def test_stars_by_name_and_by_coordinates_are_the_same_place():
    catalogue = load_catalogue()
    k = catalogue.lookup("Vega")
    by_name = parse_measurements(SIGHTING_HEADER + f"\n2026-12-14T04:00:00Z,{LEGS},Vega,1,2\n", "a.csv")
    by_place = parse_measurements(
        "utc,l1_mm,l2_mm,l3_mm,l4_mm,l5_mm,l6_mm,ra_deg,dec_deg,pm_ra_mas_yr,pm_dec_mas_yr,parallax_mas,"
        f"radial_velocity_km_s,dx_arcsec,dy_arcsec\n2026-12-14T04:00:00Z,{LEGS},{float(math.degrees(catalogue.ra_rad[k]))!r},"
        f"{float(math.degrees(catalogue.dec_rad[k]))!r},{float(catalogue.pm_ra_mas_yr[k])!r},"
        f"{float(catalogue.pm_dec_mas_yr[k])!r},{float(catalogue.parallax_mas[k])!r},"
        f"{float(catalogue.radial_velocity_km_s[k])!r},1,2\n", "b.csv")
    config = load_config(DESIGNED)
    earth = earth_orientation(config.earth)
    a, b = (star_directions(rows, config.station, earth) for rows in (by_name, by_place))
    assert np.degrees(np.arccos(min(1.0, float(a[0] @ b[0])))) * 3600 < 1e-6
    again = parse_measurements(format_sightings(by_place, ["a comment"]), "c.csv")
    assert np.allclose(again.ra_rad, by_place.ra_rad, atol=1e-10) and np.allclose(again.offset_rad, by_place.offset_rad)


def test_plan_simulate_fit_check_and_track_a_night(tmp_path, capsys):
    schedule, recording, measured, truth, calibrated, plot = (
        tmp_path / n for n in ("night.csv", "night.mcap", "m.csv", "truth.toml", "cal.toml", "fit.png"))
    code, out, err = run(capsys, "calibrate", "plan", "--sightings", "8", "--start", "2026-12-14T05:00:00Z",
                         "--config", DESIGNED, "--csv", str(schedule), "--out", str(recording), "--dwell-s", "3",
                         "--rate", "50", "--json")
    assert code == 0, err
    planned = json.loads(out)
    assert planned["sightings"] == 8 and planned["recording"]["samples_outside_limits"] == 0
    # the recording: holds at the scheduled legs, the rates the derivatives of the lengths, every limit kept
    trajectory = tracker.read_trajectory(recording)
    assert trajectory.within_limits.all()
    rows = parse_measurements_schedule(schedule)
    for k in range(8):
        at = np.searchsorted(trajectory.time_ns, rows.time_ns[k] + 1_500_000_000)
        assert trajectory.phase[at] == "track"
        assert np.allclose(trajectory.length_mm[at], rows.lengths_m[k] * 1e3, atol=1e-3)
    seconds = (trajectory.time_ns - trajectory.time_ns[0]) / 1e9
    rate = np.gradient(trajectory.length_mm, seconds, axis=0)
    assert np.max(np.abs(rate - trajectory.velocity_mm_s)) < 0.01 * np.abs(trajectory.velocity_mm_s).max()
    assert np.abs(trajectory.velocity_mm_s).max() <= 100.0 * 0.9 + 1e-6
    # simulate, fit, check
    code, _, err = run(capsys, "calibrate", "simulate", "--schedule", str(schedule), "--config", DESIGNED,
                       "--out", str(measured), "--truth-out", str(truth), "--seed", "5")
    assert code == 0, err
    code, out, err = run(capsys, "calibrate", "fit", str(measured), "--config", DESIGNED, "--out", str(calibrated),
                         "--plot", str(plot), "--json")
    assert code == 0, err
    result = json.loads(out)
    assert result["measurements"] == "star sightings" and result["residuals"]["before"]["rms_sigma"] > 30
    assert result["residuals"]["after"]["rms_sigma"] < 1.2 and "translation" in result["identifiability"]["blind"]
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert load_config(calibrated).calibration.posterior.measurements == "star sightings"
    for config, low, high, status in ((calibrated, 0.0, 1.0, 0), (truth, 0.4, 1.8, 0), (DESIGNED, 30, 1e9, 1)):
        code, out, err = run(capsys, "calibrate", "check", "--config", str(config), "--sightings", str(measured),
                             "--json")  # 16 residuals, ~15 seen; the drawing does not reproduce them: exit 1
        assert code == status, err
        assert low < json.loads(out)["residuals"]["rms_sigma"] < high, (config, out)
    # the schedule's recording streamed to the controller simulator over loopback, 20x faster
    with ControllerSim("127.0.0.1", port=0, initial_length_mm=trajectory.length_mm[0], lag_s=0.02, watchdog_ms=3000,
                       speed_max_mm_s=1e4, acceleration_max_mm_s2=1e6) as sim:
        host, port = sim.address
        code, out, err = run(capsys, "track", "--controller", f"{host}:{port}", "--replay", str(recording),
                             "--config", DESIGNED,
                             "--rehearse", "3", "--speed", "20", "--out", str(tmp_path / "run.mcap"), "--json")
        assert code == 0, err
        assert "no trajectory digest" not in err and "does not say which platform" not in err
        assert sim.status().state == "DONE"
    assert json.loads(out)["result"]["sent"] == len(trajectory.time_ns)


def parse_measurements_schedule(path):
    from tracker.calibrate.measurements import parse_schedule

    return parse_schedule(path.read_text(), str(path))


def test_a_night_without_stars_is_refused(tmp_path, capsys):
    code, _, err = run(capsys, "calibrate", "plan", "--sightings", "10", "--start", "2026-12-14T20:00:00Z",
                       "--config", DESIGNED, "--csv", str(tmp_path / "s.csv"))
    assert code == 2 and "no usable star" in err and not (tmp_path / "s.csv").exists()


def test_satellite_sightings_are_weighted_by_the_orbit_term(tmp_path, capsys):
    """Sightings of the shipped sample during its first pass: the target from the TLE, each row's sigma the
    camera's and the orbit term's in quadrature."""
    from tracker.calibrate.observe import aim
    from tracker.calibrate.targets import satellite_directions
    from tracker.sky.elements import shipped_sample
    from tracker.sky.uncertainty import DEFAULT_MODEL

    from helpers import observation

    config = load_config(DESIGNED)
    start = utc_ns(dt.datetime(2026, 12, 14, 1, 41, 30, tzinfo=dt.timezone.utc))
    times = start + np.arange(13) * 5_000_000_000
    n = len(times)
    nan = np.full(n, np.nan)
    rows = SightingRows("pass", np.arange(n) + 1, times, np.ones((n, 6)), np.zeros((n, 2)), nan, nan, nan, (), nan,
                        nan, nan, nan, nan, nan)
    obs = observation(shipped_sample()[0], config.station)
    direction, orbit = satellite_directions(rows, obs, DEFAULT_MODEL)
    assert np.all((orbit > 1e-4) & (orbit < 5e-3))  # a TLE hours old: hundreds of metres at ~400 km
    r, q, ok = aim(config.hexapod, config.station, direction)
    assert ok.all()
    from tracker.hexapod.kinematics import leg_lengths_m

    legs = leg_lengths_m(r, q, config.geometry) * 1e3
    schedule = tmp_path / "pass.csv"
    schedule.write_text("utc,l1_mm,l2_mm,l3_mm,l4_mm,l5_mm,l6_mm\n" + "".join(
        f"{tracker_iso(t)}," + ",".join(f"{v:.6f}" for v in leg) + "\n" for t, leg in zip(times, legs)))
    measured, calibrated = tmp_path / "m.csv", tmp_path / "cal.toml"
    code, out, err = run(capsys, "calibrate", "simulate", "--schedule", str(schedule), "--config", DESIGNED,
                         "--out", str(measured), "--seed", "3", "--json")
    assert code == 0, err
    assert json.loads(out)["kind"] == "satellite sightings"
    code, out, err = run(capsys, "calibrate", "check", "--config", DESIGNED, "--sightings", str(measured), "--json")
    assert code == 1, err  # the drawing against a drawn truth: not reproduced
    checked = json.loads(out)
    assert "orbit term added" in checked["note"]
    per_row = np.array([row["offset_arcsec"] for row in checked["per_row"]])
    sigma = np.hypot(2.0, orbit * 206264.806)  # what each row was weighted by
    assert np.allclose(per_row / sigma, [row["residual_sigma"] * math.sqrt(2) for row in checked["per_row"]],
                       rtol=2e-3)  # the test sees the orbit with the built-in Earth orientation
    code, out, err = run(capsys, "calibrate", "fit", str(measured), "--config", DESIGNED, "--out", str(calibrated),
                         "--json")
    assert code == 0, err
    result = json.loads(out)
    assert result["measurements"] == "satellite sightings" and result["residuals"]["after"]["rms_sigma"] < 1.3


def tracker_iso(ns):
    from tracker.timeutil import iso_ns

    return iso_ns(int(ns), 3)
