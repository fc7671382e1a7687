"""The acquire phase in a plan (tracker.plan.scanplan): the open-loop region against independent routes, the
inverted element-set age against the forward model, the scan through the re-check, the C2 joins, the
recording read back by tracker.read_trajectory and by mcap's reader, the exports, the command line."""

import dataclasses
import datetime as dt
import json
import math
from pathlib import Path

import jsonschema
from mcap.reader import make_reader
import numpy as np
import pytest

import tracker
from tracker.cli.config import load_config, parse_config
from tracker.plan.acquisition import offset_directions, sky_offsets
from tracker.plan.motion import PHASES, Phase
from tracker.plan.recheck import recheck_setpoints
from tracker.plan.trajectory import plan_pass
from tracker.sky.orbit import Observation, Target
from tracker.sky.passes import first_trackable_pass
from tracker.sky.station import azimuth_elevation_deg

from helpers import run, sample_element_set

START = dt.datetime(2026, 12, 14, tzinfo=dt.timezone.utc)
DESIGNED = Path(__file__).resolve().parents[1] / "config" / "designed-example.toml"
RATE = 20.0
# the designed platform with its geometric errors calibrated away: the orbit decides the region
CALIBRATED = {"error_budget": "base_radius_mm = 0.0\nplatform_radius_mm = 0.0\n"
                              "base_joint_angle_mrad = [0, 0, 0, 0, 0, 0]\n"
                              "platform_joint_angle_mrad = [0, 0, 0, 0, 0, 0]"}


def _with_tables(text, tables):
    """``text`` with each ``{table: body}`` replacing that whole table (added when the file has none)."""
    for table, body in tables.items():
        head = text.find(f"\n[{table}]\n")
        if head < 0:
            text += f"\n[{table}]\n{body}\n"
            continue
        tail = text.find("\n[", head + 1)
        text = text[:head] + f"\n[{table}]\n{body}\n" + (text[tail:] if tail >= 0 else "")
    return text


def _config(extra="", tables=None):
    """The designed platform with ``tables`` replaced and ``extra`` (whole tables, e.g. ``[acquisition]``) in place
    of the file's own tables of the same name."""
    import re

    tables = dict(tables or {})
    for match in re.finditer(r"^\[([a-z_]+)\]\n((?:(?!\[).*\n?)*)", extra.strip() + "\n", re.M):
        tables[match.group(1)] = match.group(2).strip()
    return parse_config(_with_tables(DESIGNED.read_text(), tables), "test.toml", DESIGNED.parent)


def _world(config, element_set=None):
    from tracker.sky.earth import builtin_earth_orientation, load_ephemeris

    earth = builtin_earth_orientation()
    observation = Observation(Target(element_set or sample_element_set(), earth.timescale), config.station, earth,
                              load_ephemeris())
    p = first_trackable_pass(observation, START, START + dt.timedelta(days=1), config.pointing,
                             config.limits.beta_max_rad)
    return observation, p


def _plan(config, observation, p, acquisition=True, rate=RATE):
    settings = config.acquisition if acquisition is True else acquisition
    return plan_pass(observation, p, config.hexapod, config.pointing, config.plan, rate_hz=rate,
                     orbit_model=config.orbit_uncertainty, acquisition=settings)


@pytest.fixture(scope="module")
def plans():
    config = _config()
    config = dataclasses.replace(config, acquisition=dataclasses.replace(config.acquisition, enabled=True))
    observation, p = _world(config)
    return config, _plan(config, observation, p, acquisition=None), _plan(config, observation, p)


def test_the_scan_passes_the_recheck_before_motion_and_joins_the_track_c2(plans):
    config, plain, scanned = plans
    a, t = scanned.acquisition, scanned.trajectory
    assert a.planned and a.samples > 10 and not a.fits_open_loop
    acquire = np.flatnonzero(t.phase == PHASES.index(Phase.ACQUIRE))
    assert acquire[0] == a.start == t.track.start and np.all(np.diff(acquire) == 1) and len(acquire) == a.samples
    assert t.phase[a.start - 1] == PHASES.index(Phase.APPROACH)
    assert t.phase[acquire[-1] + 1] == PHASES.index(Phase.TRACK)
    check = recheck_setpoints(t.time_ns, t.length_m, t.velocity_m_s, config.hexapod,
                              beam_on=t.phase == PHASES.index(Phase.TRACK))
    assert check.count == 0 and check.summary()["mechanical"] == 0, check.first
    assert not plain.violations and not scanned.violations
    # the scan moves the legs: it is not a no-op
    inside = slice(a.start, a.start + a.samples)
    assert np.max(np.abs(t.length_m[inside] - plain.trajectory.length_m[inside])) > 1e-3
    # outside the scan the two plans are the same samples, and so are their rates up to the join
    assert np.array_equal(t.length_m[:a.start], plain.trajectory.length_m[:a.start])
    assert np.allclose(t.length_m[inside.stop:], plain.trajectory.length_m[inside.stop:], rtol=0, atol=1e-12)
    for rates in ("velocity_m_s", "acceleration_m_s2"):
        assert np.array_equal(getattr(t, rates)[:a.start], getattr(plain.trajectory, rates)[:a.start])
    # C2 joins: the plan lays the scan's offsets, which leave 0 and come back to it with their rates and
    # accelerations (tests/test_scan.py: as t^3 or faster); at the start, o(2h) / o(h) >= 8 (a C1 start, with a
    # step in acceleration, would go as t^2: 4)
    assert np.array_equal(a.offsets_rad, a.scan.offsets(np.arange(a.samples) / RATE))
    o = np.linalg.norm(a.offsets_rad, axis=1)
    assert o[0] == 0.0 and o[1] > 0.0 and o[2] / o[1] >= 8.0
    assert a.scan.duration_s <= a.samples / RATE < a.scan.duration_s + 1 / RATE
    limits = config.limits
    assert np.max(np.abs(t.velocity_m_s[inside])) <= 0.9 * limits.speed_max_m_s
    assert np.max(np.abs(t.acceleration_m_s2[inside])) <= 0.9 * limits.acceleration_max_m_s2


def test_the_open_loop_region_against_the_budgets_orbit_term_and_a_time_bias_in_skyfields_frames():
    """An along-track-only orbit error, the geometry calibrated away: the region is long along the track, its
    major axis where a time bias of the satellite (Skyfield's GCRS positions) moves the direction."""
    config = _config(tables={**CALIBRATED, "orbit_uncertainty": "radial_m = 0.0\ncross_track_m = 0.0"})
    observation, p = _world(config)
    plan = _plan(config, observation, p, acquisition=config.acquisition, rate=5.0)
    a = plan.acquisition
    assert a.geometry_rad == 0.0 and a.orbit_sigma_rad[1] < 1e-3 * a.orbit_sigma_rad[0]
    # the orbit's 1 sigma on the sky is the budget's orbit term at the entry (two projections of one covariance)
    assert a.orbit_sigma_rad[0] == pytest.approx(plan.budget.orbit_rad[0], rel=2e-3)
    assert abs(math.degrees(a.region.orientation_rad)) < 5.0  # along the track
    # the time bias: the satellite where SGP4 puts it 10 ms later, seen from the station at the entry, in ENU
    from skyfield.api import wgs84

    station = config.station
    topos = wgs84.latlon(station.latitude_deg, station.longitude_deg, elevation_m=station.height_m)
    ts = observation.earth.timescale
    entry = dt.datetime.fromtimestamp(a.entry_ns / 1e9, dt.timezone.utc)
    t0, t1 = ts.from_datetime(entry), ts.from_datetime(entry + dt.timedelta(milliseconds=10))
    satellite = observation.target.satellite
    rotation = topos.rotation_at(t0)  # GCRS -> (north, east, up)
    here = rotation @ (satellite.at(t0).position.m - topos.at(t0).position.m)
    biased = rotation @ (satellite.at(t1).position.m - topos.at(t0).position.m)
    u0, u1 = (v[[1, 0, 2]] / np.linalg.norm(v) for v in (here, biased))  # -> ENU
    g_index = np.array([0])
    from tracker.plan.acquisition import line_of_sight_rate, sky_frame
    from tracker.sky.orbit import sample_line_of_sight

    g = sample_line_of_sight(observation, plan.origin_utc, plan.trajectory.offset_s[[plan.trajectory.track.start]])
    along, cross = sky_frame(g.position_enu_m / np.linalg.norm(g.position_enu_m), line_of_sight_rate(
        g.position_enu_m, g.velocity_enu_m_s))
    shift = u1 - u0
    angle = math.atan2(float(shift @ cross[g_index[0]]), float(shift @ along[g_index[0]]))
    assert math.degrees(angle - a.region.orientation_rad) == pytest.approx(0.0, abs=0.1)


def test_the_inverted_element_set_age_against_the_forward_model():
    config = _config("\n[acquisition]\nfov_mrad = 10.0\n", CALIBRATED)
    observation, p = _world(config)
    a = _plan(config, observation, p, acquisition=config.acquisition, rate=5.0).acquisition
    assert 0.05 < a.max_age_days < a.age_days or a.fits_open_loop
    half = config.acquisition.fov_rad / 2
    sample = sample_element_set()
    for shift, fits in ((-1e-4, True), (1e-3, False)):  # the element set's age at the entry: just within, beyond
        age = a.max_age_days + shift
        moved = dataclasses.replace(sample, epoch_utc=sample.epoch_utc - dt.timedelta(days=age - a.age_days))
        again = _plan(config, *_world(config, moved), acquisition=config.acquisition, rate=5.0).acquisition
        assert again.age_days == pytest.approx(age, abs=1e-9)
        assert again.fits_open_loop is fits
        assert again.region.semi_major_rad == pytest.approx(half, rel=2e-3)
    # the ephemeris sigma: an isotropic RTN covariance at it puts the semi-major axis on half the field
    from tracker.plan.acquisition import region_semi_axes_rad, sky_uncertainty

    class Ephemeris:
        def covariance_rtn_m2(self, age):
            return np.broadcast_to(np.eye(3) * a.max_ephemeris_sigma_m ** 2, (len(np.atleast_1d(age)), 3, 3))

    from tracker.sky.orbit import sample_line_of_sight
    from tracker.sky.pointing import pointing

    offsets = np.array([(a.entry_ns - int(p.rise_utc.replace(microsecond=0).timestamp() * 1e9)) / 1e9])
    g = sample_line_of_sight(observation, p.rise_utc.replace(microsecond=0), offsets)
    unc = sky_uncertainty(g, pointing(g, config.station, config.pointing).commanded_enu, config.station, Ephemeris(),
                          0.0)
    major, _, _ = region_semi_axes_rad(unc.orbit_covariance_rad2, np.array([a.earth_orientation_rad]), np.zeros(1),
                                       config.acquisition.k_sigma)
    assert major[0] == pytest.approx(half, rel=1e-6)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    folder = tmp_path_factory.mktemp("acquire")
    path = folder / "acquire.mcap"
    from tracker.cli.main import main

    with pytest.raises(SystemExit) as info:
        main(["plan", "--config", str(DESIGNED), "--start", "2026-12-14T00:00:00Z", "--rate", str(RATE), "--acquire",
              "--out", str(path), "--json"])
    assert info.value.code == 0
    return path


def test_the_acquire_phase_read_back_by_read_trajectory_and_by_mcaps_reader(recording):
    trj = tracker.read_trajectory(recording)
    summary = json.loads(dict(trj.metadata["pass"])["summary"])
    scan = summary["acquisition"]["scan"]
    assert scan["planned"] and scan["samples"] > 10
    phase = np.asarray(trj.phase)
    runs = [phase[0]] + [phase[i] for i in range(1, len(phase)) if phase[i] != phase[i - 1]]
    assert runs == ["park", "approach", "acquire", "track", "return", "park"]
    assert int(np.sum(phase == "acquire")) == scan["samples"]
    assert trj.digests()[0] == trj.digests()[1]
    with open(recording, "rb") as f:
        reader = make_reader(f)
        summary_record = reader.get_summary()
        channel = next(c for c in summary_record.channels.values() if c.topic == "/acquisition/scan")
        schema = json.loads(summary_record.schemas[channel.schema_id].data)
        messages = [(m.log_time, json.loads(m.data)) for _, _, m in reader.iter_messages(topics=["/acquisition/scan"])]
        angles = {m.log_time: json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/platform/angles"])}
    assert len(messages) == scan["samples"]
    acquire_ns = trj.time_ns[phase == "acquire"]
    assert [t for t, _ in messages] == acquire_ns.tolist()
    config = load_config(DESIGNED)
    base_from_enu = config.station.base_from_enu()
    for log_time, m in messages[::7]:
        jsonschema.validate(m, schema)
        assert m["pattern"] == "spiral" and m["fov_mrad"] == 4.0 and 0.0 <= m["coverage"] <= 1.0
        # the recorded boresight is the scan's centre turned by the recorded offset
        boresight = np.array(angles[log_time]["boresight_base"]) @ base_from_enu  # base -> ENU
        az, el = math.radians(m["centre_azimuth_deg"]), math.radians(m["centre_elevation_deg"])
        centre = np.array([[math.cos(el) * math.sin(az), math.cos(el) * math.cos(az), math.sin(el)]])
        along, cross = np.array([m["along_track_enu"]]), np.array([m["cross_track_enu"]])
        got = sky_offsets(centre, along, cross, boresight[None]) * 1e6
        assert got[0] == pytest.approx([m["offset_along_urad"], m["offset_cross_urad"]], abs=0.01)
        pointed = offset_directions(centre, along, cross, np.array([[m["offset_along_urad"], m["offset_cross_urad"]]])
                                    * 1e-6)
        assert azimuth_elevation_deg(pointed)[1][0] == pytest.approx(m["boresight_elevation_deg"], abs=1e-6)
    p = [m["p_detect"] for _, m in messages]
    assert p == sorted(p) and p[-1] == pytest.approx(scan["p_detect"], abs=1e-6)
    assert messages[0][1]["offset_along_urad"] == 0.0 and messages[0][1]["scan_t_s"] == 0.0


def test_every_export_says_acquire_and_the_audit_rechecks_it(recording, tmp_path, capsys):
    from tracker.record.export import read_export

    csv, poses, pvt = tmp_path / "legs.csv", tmp_path / "poses.csv", tmp_path / "pvt.csv"
    code, out, err = run(capsys, "export", str(recording), "--csv", str(csv), "--poses", str(poses), "--pvt",
                         str(pvt), "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["recheck"]["refused"] == 0 and doc["digest"]["matches"]
    trj = tracker.read_trajectory(recording)
    for path in (csv, poses):
        _, header, rows = read_export(path)
        column = header.index("phase")
        assert sum(row[column] == "acquire" for row in rows) == int(np.sum(np.asarray(trj.phase) == "acquire"))


def test_the_command_line_without_and_with_the_scan(tmp_path, capsys):
    args = ["plan", "--config", str(DESIGNED), "--start", "2026-12-14T00:00:00Z", "--rate", "10",
            "--out", str(tmp_path / "p.mcap")]
    code, out, err = run(capsys, *args, "--json")
    assert code == 0, err
    a = json.loads(out)["acquisition"]
    assert not a["settings"]["enabled"]
    assert a["scan"]["planned"] is False and "start_utc" not in a["scan"]
    assert not a["acquisition"]["holds"] and "(tracker plan --acquire)" in a["acquisition"]["verdict"]
    assert a["tracking"]["holds"] and a["tracking"]["largest_term"] == "hexapod_actuator_urad"
    code, text, err = run(capsys, *args, "--acquire")
    assert code == 0, err
    assert "Acquire: spiral scan from 01:41:23.700Z" in text
    assert "Verdict (acquisition): acquisition holds by the scan" in text
    assert "Verdict (tracking): tracking holds" in text
    assert text.rstrip().splitlines()[-1].startswith("Wrote ") and "/acquisition/scan " in text
    # the configuration's switch is the same as the option, and --no-acquire overrides it
    site = tmp_path / "site.toml"
    site.write_text(_with_tables(DESIGNED.read_text(), {"acquisition": "enabled = true\npattern = \"raster\""}))
    code, out, err = run(capsys, "plan", "--config", str(site), *args[3:], "--json")
    scan = json.loads(out)["acquisition"]["scan"]
    assert code == 0 and scan["planned"] and scan["pattern"] == "raster"
    from tracker.cli.main import build_parser
    from tracker.cli.plan import configured

    overridden = configured(build_parser().parse_args(["plan", "--config", str(site), "--no-acquire"]))
    assert not overridden.acquisition.enabled and overridden.overrides == ("--no-acquire",)
    assert "enabled = false" in overridden.to_toml()


def test_an_ephemeris_fits_open_loop_on_a_calibrated_platform(tmp_path, capsys):
    """A GPS-class OEM (10 m 1 sigma per axis, no covariance; then with one) on the designed platform with its
    geometry calibrated away: the region is the orbit's alone, tens of urad, and fits the field; no element-set
    age is offered for an ephemeris."""
    from test_oem_cli import _covariance, oem_text

    from tracker.sky.earth import earth_orientation
    from tracker.sky.elements import shipped_sample

    config = _config(tables=CALIBRATED)
    earth = earth_orientation(config.earth)
    world = (config, earth, Target(shipped_sample()[0], earth.timescale))
    site = tmp_path / "calibrated.toml"
    site.write_text(config.text)
    plain = tmp_path / "plain.oem"
    plain.write_text(oem_text(world, last_s=3 * 3600.0))
    covariant = tmp_path / "cov.oem"
    covariant.write_text(oem_text(world, last_s=3 * 3600.0, covariances=[(s, _covariance(s)) for s in
                                                                          np.arange(0.0, 3 * 3600.0 + 1, 1800.0)]))
    for path in (plain, covariant):
        code, out, err = run(capsys, "plan", "--config", str(site), "--oem", str(path), "--start",
                             "2026-12-14T00:00:00Z", "--rate", "5", "--out", str(tmp_path / "p.mcap"), "--json")
        assert code == 0, err
        a = json.loads(out)["acquisition"]
        loop = a["open_loop"]
        assert loop["fits"] and a["scan"] is None and a["acquisition"]["holds"]
        assert a["acquisition"]["how"] == "open loop" and loop["max_element_set_age_days"] is None
        assert loop["max_ephemeris_sigma_m"] > 100.0 and loop["geometry_urad"] == 0.0
        assert loop["region"]["semi_major_mrad"] < 0.5
    assert loop["orbit_sigma_urad"][0] != pytest.approx(10.0 / loop["range_km"] * 1e3, rel=0.01)  # its own covariance
