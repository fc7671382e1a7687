"""`tracker plan` end to end: the MCAP file read back with the mcap reader, checked message by message."""

import datetime as dt
import json
import math

import jsonschema
from mcap.reader import make_reader
import numpy as np
import pytest

import tracker
from tracker.cli.main import main

from helpers import run, tle_text

START = ["--start", "2026-12-14T00:00:00Z"]
TOPICS = {
    "/pass/geometry": "tracker.PassGeometry", "/platform/angles": "tracker.PlatformAngles",
    "/hexapod/legs": "tracker.HexapodLegs", "/pointing/budget": "tracker.PointingBudget",
    "/tf": "foxglove.FrameTransforms", "/hexapod/scene": "foxglove.SceneUpdate",
    "/satellite/location": "foxglove.LocationFix", "/station/location": "foxglove.LocationFix",
    "/events": "foxglove.Log",
}




def _no_constants(name):
    raise ValueError(f"JSON constant {name} in a message")


def read_all(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = [(channel.topic, schema, message) for schema, channel, message in
                    reader.iter_messages(log_time_order=False)]
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = {a.name: a.data for a in reader.iter_attachments()}
    return summary, messages, metadata, attachments


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plan")
    path = folder / "pass.mcap"
    with pytest.raises(SystemExit) as info:
        main(["plan", "--config", "paper", *START, "--rate", "10", "--out", str(path), "--json"])
    assert info.value.code == 0
    return path


@pytest.fixture(scope="module")
def decoded(recording):
    summary, messages, metadata, attachments = read_all(recording)
    by_topic = {}
    for topic, schema, message in messages:
        by_topic.setdefault(topic, []).append((message.log_time, message.publish_time,
                                                json.loads(message.data, parse_constant=_no_constants), schema))
    return summary, by_topic, metadata, attachments


def test_channels_schemas_and_encodings(decoded):
    summary, by_topic, _, _ = decoded
    channels = {c.topic: c for c in summary.channels.values()}
    assert set(channels) == set(TOPICS)
    for topic, channel in channels.items():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == "json"
        assert schema.encoding == "jsonschema"
        assert schema.name == TOPICS[topic]
        assert summary.statistics.channel_message_counts[channel.id] == len(by_topic[topic])
    assert summary.statistics.chunk_count >= 1
    assert all(i.compression == "zstd" for i in summary.chunk_indexes)


def test_every_message_validates_against_its_schema(decoded):
    summary, by_topic, _, _ = decoded
    for messages in by_topic.values():
        schema = json.loads(messages[0][3].data)
        validator = jsonschema.validators.validator_for(schema)(schema)
        stride = 1 if len(messages) < 500 else 7  # every 7th message of the big channels keeps this quick
        for _, _, message, _ in messages[::stride]:
            validator.validate(message)


def test_foxglove_schemas_are_the_published_ones(decoded):
    from tracker.record.foxglove import foxglove_schema

    summary, _, _, _ = decoded
    for schema in summary.schemas.values():
        if schema.name.startswith("foxglove."):
            published = json.loads(foxglove_schema(schema.name))
            assert json.loads(schema.data) == published
            assert published["title"] == schema.name


def test_counts_and_rates(decoded):
    _, by_topic, metadata, _ = decoded
    summary = json.loads(metadata["pass"]["summary"])
    samples = summary["recorded"]["samples"]
    assert len(by_topic["/hexapod/legs"]) == len(by_topic["/platform/angles"]) == samples
    assert len(by_topic["/pointing/budget"]) == summary["tracked"]["samples"] < samples  # the tracked window's
    # the platform is defined from rise to set: park, approach, track, return, park
    first, last = by_topic["/hexapod/legs"][0][0], by_topic["/hexapod/legs"][-1][0]
    to_ns = lambda text: round(dt.datetime.fromisoformat(text.replace("Z", "+00:00")).timestamp() * 1e3) * 1_000_000
    assert to_ns(summary["pass"]["rise_utc"]) <= first < to_ns(summary["pass"]["rise_utc"]) + 100_000_000
    assert last >= to_ns(summary["pass"]["set_utc"]) - 100_000_000
    assert by_topic["/tf"][0][0] == first and by_topic["/hexapod/scene"][0][0] == first
    legs_t = np.array([t for t, _, _, _ in by_topic["/hexapod/legs"]])
    assert np.all(np.diff(legs_t) == 100_000_000)  # 10 Hz, exact ns
    scene_t = np.array([t for t, _, _, _ in by_topic["/hexapod/scene"]])
    assert np.all(np.diff(scene_t) == 100_000_000)  # 10 Hz
    assert len(by_topic["/tf"]) == len(scene_t)
    geometry_t = np.array([t for t, _, _, _ in by_topic["/pass/geometry"]])
    assert np.all(np.diff(geometry_t) == 100_000_000)
    rise = dt.datetime.fromisoformat(summary["pass"]["rise_utc"].replace("Z", "+00:00"))
    duration = summary["pass"]["duration_s"]
    assert abs(len(geometry_t) - duration * 10) <= 1
    assert len(by_topic["/station/location"]) == 1
    assert len(by_topic["/satellite/location"]) == len(geometry_t)
    assert geometry_t[0] >= (rise - dt.datetime(1970, 1, 1, tzinfo=dt.timezone.utc)).total_seconds() * 1e9


def test_times_are_monotonic_and_log_equals_publish(decoded):
    _, by_topic, _, _ = decoded
    for topic, messages in by_topic.items():
        t = np.array([m[0] for m in messages])
        assert np.all(np.diff(t) >= 0), topic
        assert all(log == publish for log, publish, _, _ in messages)
    for topic in ("/tf", "/hexapod/scene", "/satellite/location", "/events"):
        for log, _, message, _ in by_topic[topic][:50]:
            stamp = message["transforms"][0]["timestamp"] if topic == "/tf" else (
                message["entities"][0]["timestamp"] if topic == "/hexapod/scene" else message["timestamp"])
            assert stamp["sec"] * 1_000_000_000 + stamp["nsec"] == log


def _paper_joints(radius, separation):
    angles = np.array([separation, 2 * np.pi / 3 - separation, 2 * np.pi / 3 + separation, 4 * np.pi / 3 - separation,
                       4 * np.pi / 3 + separation, -separation])
    return np.stack([radius * np.cos(angles), radius * np.sin(angles), np.zeros(6)], -1)


def test_leg_lengths_are_the_inverse_kinematics_of_the_recorded_angles(decoded):
    _, by_topic, _, _ = decoded
    base = _paper_joints(1.5, np.pi / 6)
    platform = _paper_joints(1.0, np.pi / 12)
    for (t1, _, angles, _), (t2, _, legs, _) in zip(by_topic["/platform/angles"][::5], by_topic["/hexapod/legs"][::5]):
        assert t1 == t2 and angles["convention"] == "tilt"
        a, b = angles["alpha_rad"], angles["beta_rad"]
        ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
        rz = np.array([[ca, -sa, 0], [sa, ca, 0], [0, 0, 1]])
        rx = np.array([[1, 0, 0], [0, cb, -sb], [0, sb, cb]])
        q = rz @ rx @ rz.T
        r = np.array(angles["position_m"])
        lengths = np.linalg.norm(r + platform @ q.T - base, axis=1) * 1e3
        # angles are recorded to 1e-10 rad and lengths to 1e-4 mm
        assert np.max(np.abs(lengths - legs["length_mm"])) < 2e-4
        lower, upper = np.array(legs["lower_mm"]), np.array(legs["upper_mm"])
        assert np.all(lower <= np.array(legs["length_mm"])) and np.all(np.array(legs["length_mm"]) <= upper)
        assert np.allclose(upper - lower, 2 * np.array(legs["envelope_worst_mm"]), atol=2e-4)
        assert np.all(np.array(legs["envelope_rss_mm"]) <= np.array(legs["envelope_worst_mm"]) + 1e-4)


def test_velocities_are_the_derivatives_of_the_lengths(decoded):
    _, by_topic, _, _ = decoded
    t = np.array([m[0] for m in by_topic["/hexapod/legs"]]) / 1e9
    c = np.array([m[2]["length_mm"] for m in by_topic["/hexapod/legs"]])
    v = np.array([m[2]["velocity_mm_s"] for m in by_topic["/hexapod/legs"]])
    a = np.array([m[2]["acceleration_mm_s2"] for m in by_topic["/hexapod/legs"]])
    # integrating the recorded velocity (cubic Hermite rule, which uses the recorded acceleration
    # at both ends of each step) gives back the recorded lengths, rise to set
    h = np.diff(t)[:, None]
    steps = h * (v[1:] + v[:-1]) / 2 + h**2 * (a[:-1] - a[1:]) / 12
    integrated = c[0] + np.concatenate([[np.zeros(6)], np.cumsum(steps, axis=0)])
    # the plan's rates are second-order finite differences: at this fixture's 10 Hz they integrate to
    # 0.057 mm over the whole pass (the fast approach move dominates); a 1 % error in them would be ~mm
    assert np.max(np.abs(integrated - c)) < 0.1  # mm
    integrated_v = v[0] + np.concatenate([[np.zeros(6)], np.cumsum((a[1:] + a[:-1]) / 2 * np.diff(t)[:, None], axis=0)])
    assert np.max(np.abs(integrated_v - v)) < 0.05  # mm/s


def test_geometry_channel_keeps_transmit_and_receive_directions(decoded):
    _, by_topic, _, _ = decoded

    def unit(az, el):
        az, el = np.radians(az), np.radians(el)
        return np.array([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)])

    tracked = [m for _, _, m, _ in by_topic["/pass/geometry"] if m["tracked"]]
    assert tracked and not all(m["tracked"] for _, _, m, _ in by_topic["/pass/geometry"])
    for m in tracked[::20]:
        tx = unit(m["transmit_azimuth_deg"], m["transmit_elevation_deg"])
        rx = unit(m["receive_azimuth_deg"], m["receive_elevation_deg"])
        angle = math.atan2(np.linalg.norm(np.cross(tx, rx)), tx @ rx) * 1e6
        assert angle == pytest.approx(m["point_ahead_exact_urad"], abs=0.2)
        assert m["point_ahead_urad"] == pytest.approx(m["point_ahead_exact_urad"], rel=0.01)


def test_singular_poses_of_the_paper_geometry_are_reported(decoded):
    _, by_topic, metadata, _ = decoded
    summary = json.loads(metadata["pass"]["summary"])
    kinds = {v["kind"] for v in summary["violations"]}
    assert "SINGULAR" in kinds  # the tilt form's singular ring near beta = 0.29 rad is crossed
    assert any("singular" in w for w in summary["warnings"])
    legs = [m[2] for m in by_topic["/hexapod/legs"]]
    flagged = [m for m in legs if m["pose_flags"] & 16]
    assert flagged and all(m["jacobian_condition"] > 100 for m in flagged)
    assert all(not any(m["within_limits"]) for m in flagged)
    events = [m[2]["message"] for m in by_topic["/events"]]
    assert any(e.startswith("SINGULAR pose begins") for e in events)
    assert any(e.startswith("SINGULAR pose worst: ") for e in events)
    for expected in ("rise above", "entering the workspace", "culmination", "leaving the workspace", "set below"):
        assert any(e.startswith(expected) for e in events), expected


def test_metadata_and_attachments(decoded):
    _, _, metadata, attachments = decoded
    tool = metadata["tracker"]
    assert tool["tool"] == f"tracker {tracker.__version__}"
    assert "astropy-iers-data" in tool["earth_orientation"] and "Hermite" in tool["interpolation"]
    assert tool["earth_orientation_source"].startswith("astropy-iers-data ")
    assert tool["earth_orientation_values"] in ("measured", "predicted", "extrapolated")
    assert tool["earth_orientation_date"].startswith("measured to ")
    inputs = metadata["inputs"]
    for key in ("element_set", "station", "platform", "error_budget", "limits"):
        assert inputs[key]
    assert "1 99350U" in inputs["element_set"]
    assert json.loads(inputs["platform"])["base_radius_m"] == 1.5
    from tracker.cli.config import load_config, parse_config

    used = parse_config(attachments["config.toml"].decode(), "attached", ".")
    assert used.hexapod == load_config("paper").hexapod and used.station == load_config().station
    assert attachments["config.toml"].decode().startswith("# tracker configuration as used: paper.toml (shipped)")
    assert b"1 99350U" in attachments["elements.tle"]


def test_read_trajectory(recording):
    trj = tracker.read_trajectory(recording)
    assert trj.length_mm.shape == (len(trj.time_ns), 6) and trj.convention == "tilt"
    assert np.all(np.diff(trj.time_ns) == 100_000_000)


def test_deterministic_bytes(tmp_path, capsys):
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    for path in (a, b):
        code, _, _ = run(capsys, "plan", *START, "--rate", "10", "--out", str(path))
        assert code == 0
    assert a.read_bytes() == b.read_bytes()


def test_fast_and_plain_writers_record_the_same_messages(tmp_path, capsys):
    fast, plain = tmp_path / "fast.mcap", tmp_path / "plain.mcap"
    run(capsys, "plan", *START, "--rate", "2", "--out", str(fast))  # 2 Hz: every channel, ~9,000 messages
    run(capsys, "plan", *START, "--rate", "2", "--out", str(plain), "--plain-writer")
    _, m1, meta1, att1 = read_all(fast)
    _, m2, meta2, att2 = read_all(plain)
    key = lambda m: (m[2].log_time, m[0])  # noqa: E731
    m1, m2 = sorted(m1, key=key), sorted(m2, key=key)
    assert [(t, m.log_time) for t, _, m in m1] == [(t, m.log_time) for t, _, m in m2]
    for (_, _, x), (_, _, y) in zip(m1, m2):
        assert json.loads(x.data) == json.loads(y.data)
    assert meta1 == meta2 and att1 == att2


def test_interpolated_plan_matches_skyfield_at_every_sample(tmp_path, capsys):
    fast, exact = tmp_path / "fast.mcap", tmp_path / "exact.mcap"
    # 2 Hz: every other sample is midway between the 1 s Skyfield knots, where the interpolation error is largest
    run(capsys, "plan", *START, "--rate", "2", "--out", str(fast))
    run(capsys, "plan", *START, "--rate", "2", "--out", str(exact), "--no-interpolation")
    a, b = tracker.read_trajectory(fast), tracker.read_trajectory(exact)
    assert np.array_equal(a.time_ns, b.time_ns)
    assert np.max(np.abs(a.alpha_rad - b.alpha_rad)) < 1e-6 and np.max(np.abs(a.beta_rad - b.beta_rad)) < 1e-6
    assert "Skyfield at every sample" in b.metadata["tracker"]["interpolation"]


def test_strict_exit_and_limits_from_config(tmp_path, capsys):
    from tracker.cli.config import shipped_config_text

    config = tmp_path / "tight.toml"
    config.write_text(shipped_config_text().replace("speed_max_mm_s = 100.0", "speed_max_mm_s = 5.0")
                      .replace("condition_max = 100.0", "condition_max = 1e9"))
    out_path = tmp_path / "t.mcap"
    code, out, _ = run(capsys, "plan", *START, "--config", str(config), "--rate", "10", "--out", str(out_path),
                       "--json", "--strict")
    doc = json.loads(out)
    assert code == 1
    speed = [v for v in doc["violations"] if v["kind"] == "SPEED"]
    assert speed and all(1 <= v["leg"] <= 6 and v["worst"] > 5.0 for v in speed)
    assert out_path.exists()  # the file is written; --strict only sets the exit status
    code, out, _ = run(capsys, "plan", *START, "--config", str(config), "--rate", "10", "--out", str(out_path))
    assert code == 0 and "LIMIT VIOLATIONS" in out and "SPEED leg" in out


def test_paper_convention_yaws_the_platform(tmp_path, capsys):
    path = tmp_path / "p.mcap"
    code, out, _ = run(capsys, "plan", *START, "--orientation", "paper", "--rate", "10", "--out", str(path), "--json")
    trj = tracker.read_trajectory(path)
    assert trj.convention == "paper" and np.allclose(trj.yaw_rad, trj.alpha_rad)
    assert json.loads(out)["orientation"] == "paper"


@pytest.mark.parametrize("args, message", [
    (["--start", "2026-12-14T00:00:00Z", "--station", "-89.9,0,0"],
     "no pass of CUBESAT-350 (SYNTHETIC) #99350 enters the workspace"),
    (["--start", "2026-12-14T00:00:00Z", "--pass", "9"], "no pass 9: 2 pass(es)"),
    (["--start", "2026-12-14T00:00:00Z", "--satellite", "HUBBLE"], "no satellite 'HUBBLE'"),
    (["--start", "2027-03-01T00:00:00Z"], "beyond the 14-day limit"),
    (["--start", "2026-12-14T00:00:00Z", "--rate", "0"], "--rate: must be within (0, 10000], got 0"),
    (["--start", "2026-12-14T00:00:00Z", "--config", "{d}/bad.toml"], "bad.toml:2: limits.stroke_min_mm: must be > 0"),
    (["--start", "2026-12-14T00:00:00Z", "--out", "{d}/no/such/folder/p.mcap"], "cannot write: no such folder"),
    (["--start", "2026-12-14T00:00:00Z", "--out", "{d}"], "cannot write: it is a directory"),
    (["--start", "2026-12-14T00:00:00Z", "--tle", "{d}/one.tle", "--out", "{d}/one.tle"],
     "is the same file as the input"),
    (["--start", "2026-12-14T00:00:00Z", "--tle", "{d}/multi.tle"], "holds 2 satellites"),
])
def test_error_paths_leave_no_file(tmp_path, capsys, monkeypatch, args, message):
    (tmp_path / "bad.toml").write_text("[limits]\nstroke_min_mm = -3\n[station]\nlatitude_deg=1\nlongitude_deg=1\n"
                                       "height_m=1\n")
    (tmp_path / "multi.tle").write_text(tle_text() + tle_text(name="OTHER", number=99351))
    (tmp_path / "one.tle").write_text(tle_text())
    monkeypatch.chdir(tmp_path)
    args = [a.replace("{d}", str(tmp_path)) for a in args]
    code, out, err = run(capsys, "plan", *args)
    assert code == 2
    assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "pass.mcap").exists()
    assert not list(tmp_path.glob(".*.partial"))
    if (tmp_path / "one.tle").exists():
        assert (tmp_path / "one.tle").read_text() == tle_text()


def test_a_failure_while_writing_leaves_no_partial_file(tmp_path, monkeypatch):
    from tracker.record import writer

    target = tmp_path / "pass.mcap"
    target.write_bytes(b"previous")

    def explode(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(writer, "_write_messages", explode)
    with pytest.raises(SystemExit) as info:
        main(["plan", *START, "--rate", "5", "--out", str(target), "--overwrite"])
    assert info.value.code == 130
    assert target.read_bytes() == b"previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pass.mcap"]


def test_export_rejects_what_is_not_a_recording(tmp_path, capsys):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    code, _, err = run(capsys, "export", str(junk), "--csv", str(tmp_path / "x.csv"))
    assert code == 2 and "junk.mcap: not a readable MCAP file" in err
    assert not (tmp_path / "x.csv").exists()


def test_default_output_in_the_current_folder_and_no_progress_bar_off_a_terminal(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "plan", *START, "--rate", "5")
    assert code == 0 and (tmp_path / "pass.mcap").stat().st_size > 0
    assert all(line.startswith("tracker: warning: ") for line in err.splitlines())  # no progress bar
    assert "\r" not in err
    assert "Entry pose (the first tracked sample)" in out and "Wrote pass.mcap" in out
    assert "Recorded rise to set, " in out and ", approach " in out


@pytest.mark.parametrize("now, rise, note", [
    ("2026-12-13T12:00:00", "2026-12-14T01:39", None),  # fresh: the next pass from now
    ("2026-12-19T12:00:00", "2026-12-19T23:27", None),
    ("2026-12-21T12:00:00", "2026-12-14T01:39", "no trackable pass from now"),  # none left before 12-28
    ("2031-06-01T00:00:00", "2026-12-14T01:39",
     "start: the epoch of the shipped sample CUBESAT-350"),  # long after: from the epoch
])
def test_the_defaults_work_on_any_date(tmp_path, capsys, monkeypatch, now, rise, note):
    from tracker.cli import common

    when = dt.datetime.fromisoformat(now).replace(tzinfo=dt.timezone.utc)
    monkeypatch.setattr(common, "now_utc", lambda: when)
    code, out, _ = run(capsys, "plan", "--rate", "2", "--out", str(tmp_path / "p.mcap"), "--json")
    doc = json.loads(out)
    assert code == 0 and doc["pass"]["rise_utc"].startswith(rise)
    if note:
        assert any(w.startswith(note) for w in doc["search_notes"])
    else:
        assert not any("epoch" in w for w in doc["search_notes"] + doc["warnings"])


def test_accelerations_do_not_depend_on_the_rate():
    """A non-smooth commanded direction shows as acceleration spikes at 1 kHz (Skyfield's iterative
    refraction did; tests/test_pointing.py checks that one directly): the same stretch low in the sky at
    50 Hz and at 1 kHz must give the same accelerations, and no jumps beyond the C1 Hermite knots'."""
    from dataclasses import replace

    from tracker.cli.config import load_config
    from tracker.plan.trajectory import plan_pass
    from tracker.sky.passes import first_trackable_pass

    from helpers import observation, sample_element_set

    config = load_config()
    obs = observation(sample_element_set(), config.station)
    start = dt.datetime(2026, 12, 14, tzinfo=dt.timezone.utc)
    p = first_trackable_pass(obs, start, start + dt.timedelta(days=1), config.pointing, config.limits.beta_max_rad)
    # 20 s low in the sky, 12 to 19 deg elevation, where refraction is a few arcminutes
    low = replace(p, trackable_start_utc=p.rise_utc + dt.timedelta(seconds=15),
                  trackable_end_utc=p.rise_utc + dt.timedelta(seconds=35),
                  set_utc=p.rise_utc + dt.timedelta(seconds=60))
    slow = plan_pass(obs, low, config.hexapod, config.pointing, config.plan, 50.0).trajectory.tracked()
    fast = plan_pass(obs, low, config.hexapod, config.pointing, config.plan, 1000.0).trajectory.tracked()
    common = np.isin(fast.time_ns, slow.time_ns)
    assert common.sum() == len(slow.time_ns)
    a_slow, a_fast = slow.acceleration_m_s2[1:-1], fast.acceleration_m_s2[common][1:-1]
    assert np.max(np.abs(a_fast - a_slow)) < 0.02 * np.max(np.abs(a_slow))
    jumps = np.max(np.abs(np.diff(fast.acceleration_m_s2[1:-1], axis=0)))  # the ends meet the moves (C2, but jerky)
    assert jumps < 0.01 * np.max(np.abs(a_slow))  # C1 Hermite knots: steps of ~0.2 %


def test_leg_derivatives_are_numpys_gradient_and_second_difference(rng):
    """The in-place derivatives give the doubles of np.gradient (second order, one-sided ends) and of
    ``(v[k+1] - 2 v[k] + v[k-1]) / h**2`` with the second-order one-sided ends, for every length."""
    from tracker.plan.trajectory import _derivatives

    for n in (3, 4, 7, 1000):
        values = rng.uniform(0.5, 1.5, (n, 6)).cumsum(axis=0)
        rate_hz = 1000.0
        h = 1.0 / rate_hz
        first, second = _derivatives(values, rate_hz)
        assert np.array_equal(first, np.gradient(values, h, axis=0, edge_order=2))
        expected = np.empty_like(values)
        expected[1:-1] = (values[2:] - 2.0 * values[1:-1] + values[:-2]) / h**2
        expected[0], expected[-1] = expected[1], expected[-2]
        if n >= 4:
            expected[0] = (2 * values[0] - 5 * values[1] + 4 * values[2] - values[3]) / h**2
            expected[-1] = (2 * values[-1] - 5 * values[-2] + 4 * values[-3] - values[-4]) / h**2
        assert np.array_equal(second, expected)


def test_a_plan_imports_nothing_it_does_not_use(tmp_path):
    """A whole ``tracker plan`` process (the shipped pass at 10 Hz) never imports numpy.ma (np.median and a plain
    np.unique would: ~40 ms), importlib.metadata (~25 ms) or the heavy libraries of other commands."""
    import subprocess
    import sys

    script = ("import sys\nfrom tracker.cli.main import main\ntry:\n"
              f"    main(['plan', '--start', '2026-12-14T00:00:00Z', '--rate', '10', '--out', "
              f"{str(tmp_path / 'p.mcap')!r}])\nfinally:\n"
              f"    open({str(tmp_path / 'modules.txt')!r}, 'w').write(' '.join(sorted(sys.modules)))\n")
    child = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert child.returncode == 0, child.stderr
    modules = set((tmp_path / "modules.txt").read_text().split())
    assert "tracker.plan.trajectory" in modules and "zstandard" in modules  # the plan ran
    for heavy in ("numpy.ma", "importlib.metadata", "scipy", "matplotlib", "google.protobuf", "websockets",
                  "jsonschema", "dask"):
        assert heavy not in modules, heavy
