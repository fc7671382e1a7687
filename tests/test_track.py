"""``tracker track`` end to end over loopback against the real ControllerSim: a planned pass rehearsed at 20x,
replays, every injected fault, SIGINT/SIGTERM, the live Foxglove view, and bad input."""

import json
import os
from pathlib import Path
import re
import signal
import socket
import subprocess
import sys
import threading
import time

from mcap.reader import make_reader
import numpy as np
import pytest

from tracker.live.sim import ControllerSim

from helpers import run
from misbehaving import MisbehavingController

ROOT = Path(__file__).resolve().parents[1]
SHORT_PASS = str(Path(__file__).parent / "data" / "track-short-pass.toml")  # a 40 deg mask: rise to set is 107 s
# the shipped sample's first pass: 538 setpoints from rise to set, 538 of them tracked (76 s)
PLAN = ["--config", SHORT_PASS, "--start", "2026-12-14T00:00:00Z", "--rate", "5"]
REPLAY_CONFIG = ["--config", SHORT_PASS]  # the platform a replay is re-checked against (the operator's)
LAG_S = 0.02
FAST = dict(speed_max_mm_s=1e4, acceleration_max_mm_s2=1e6)  # a sim whose limits never engage at 50x: the lag alone
CONTROLLER_TOPICS = ("/controller/setpoints", "/controller/status", "/controller/tracking_error", "/controller/events")
PLAN_TOPICS = ("/pass/geometry", "/platform/angles", "/hexapod/legs", "/tf", "/hexapod/scene", "/satellite/location",
               "/station/location", "/events")


# -- fixtures and helpers --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def pass_file(tmp_path_factory):
    """``tracker plan`` of the pass every test streams (it violates limits: singular poses, pointing)."""
    import contextlib
    import io

    from tracker.cli.main import main

    path = tmp_path_factory.mktemp("plan") / "pass.mcap"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        with pytest.raises(SystemExit) as info:
            main(["plan", *PLAN, "--out", str(path)])
    assert info.value.code == 0
    return path


@pytest.fixture(scope="module")
def planned(pass_file):
    import tracker

    return tracker.read_trajectory(pass_file)


def sim_for(trajectory, faults=(), **options):
    """A ControllerSim on an ephemeral port whose legs start at the trajectory's entry pose."""
    settings = dict(initial_length_mm=trajectory.length_mm[0], lag_s=LAG_S, **FAST)
    if not faults:  # a run whose subject is not the watchdog: a loaded machine may starve the client 0.7 s
        settings["watchdog_ms"] = 3000
    settings.update(options)
    return ControllerSim("127.0.0.1", port=0, faults=faults, **settings)


def address(sim):
    host, port = sim.address
    return f"{host}:{port}"


def read(path):
    """Return ``({topic: [(log_time, message)]}, {metadata name: record})`` of a recording (JSON decoded)."""
    topics, metadata = {}, {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _, channel, message in reader.iter_messages(log_time_order=False):
            topics.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
        for record in reader.iter_metadata():
            metadata[record.name] = dict(record.metadata)
        summary = reader.get_summary()
    for topic in (c.topic for c in summary.channels.values()):
        topics.setdefault(topic, [])
        topics[topic].sort(key=lambda item: item[0])
    return topics, metadata


TEXT_KEYS = ("source", "timeline", "controller_address", "controller_name", "plan_start_utc", "run_start_utc",
             "plan_trajectory_sha256", "replayed_trajectory_digest", "token")


def track_record(metadata, name="track"):
    """The ``track`` metadata record decoded: text keys as they are, "" as None, the others JSON."""
    return {k: None if v == "" else v if k in TEXT_KEYS else json.loads(v) for k, v in metadata[name].items()}


def mapped(times_ns, record):
    """The run times of plan times, as the track record says (its own definition, recomputed here)."""
    offset = np.asarray(times_ns, dtype=np.int64) - record["plan_start_ns"]
    return record["run_start_ns"] + np.rint(offset / record["speed"]).astype(np.int64)


def note(capsys, text):
    """Print a figure a test measured when TRACKER_TEST_NOTES is set (the figures of the README and the notes)."""
    if os.environ.get("TRACKER_TEST_NOTES"):
        with capsys.disabled():
            print(f"\n{text}")


def error_lines(err):
    return [line for line in err.splitlines() if line.startswith("tracker: error:")]


def synthetic_recording(path, start_ns, n=100, rate_hz=50.0, repeat=None):
    """A small recording another tool could have written (plain JSON), within every limit of the short pass's
    platform: the leg lengths of a slow nod of its platform (the re-check before motion solves their poses).

    ``repeat``: the index of a sample written at the time of the one before (a broken recording).
    """
    from mcap.writer import Writer

    from tracker.cli.config import load_config
    from tracker.hexapod.attitude import rotation_matrix
    from tracker.hexapod.kinematics import leg_lengths_m

    geometry = load_config(SHORT_PASS).hexapod.geometry
    t_s = np.arange(n) / rate_hz

    def lengths_mm(t):
        alpha, beta = 0.3 + 0.2 * t, 0.15 + 0.05 * np.sin(2.0 * t)
        return leg_lengths_m(np.broadcast_to(geometry.home_position_m, (len(t), 3)),
                             rotation_matrix(alpha, beta, "tilt"), geometry) * 1e3

    step = 1e-4  # s: central differences of the exact lengths, far below the setpoints' resolution
    length = lengths_mm(t_s)
    velocity = (lengths_mm(t_s + step) - lengths_mm(t_s - step)) / (2 * step)
    acceleration = (lengths_mm(t_s + step) - 2 * length + lengths_mm(t_s - step)) / step**2
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        schema = writer.register_schema("tracker.HexapodLegs", "jsonschema", b"{}")
        legs = writer.register_channel("/hexapod/legs", "json", schema)
        schema = writer.register_schema("tracker.PlatformAngles", "jsonschema", b"{}")
        angles = writer.register_channel("/platform/angles", "json", schema)
        for i in range(n):
            ns = int(start_ns + round((i - (i == repeat)) * 1e9 / rate_hz))
            message = {"t_s": t_s[i], "length_mm": length[i].tolist(), "velocity_mm_s": velocity[i].tolist(),
                       "acceleration_mm_s2": acceleration[i].tolist(), "envelope_worst_mm": [0.1] * 6,
                       "envelope_rss_mm": [0.05] * 6, "lower_mm": (length[i] - 0.1).tolist(),
                       "upper_mm": (length[i] + 0.1).tolist(), "within_limits": [True] * 6, "flags": [0] * 6,
                       "pose_flags": 0, "jacobian_condition": 10.0, "pointing_error_mrad": 0.1}
            writer.add_message(legs, ns, json.dumps(message).encode(), ns)
            writer.add_message(angles, ns, json.dumps({"alpha_rad": 0.0, "beta_rad": 0.1, "yaw_rad": 0.0,
                                                       "convention": "tilt"}).encode(), ns)
        writer.finish()
    return path


def hermite_velocity(t_ns, times_ns, length, velocity):
    """The derivative of the cubic Hermite curve through (length, velocity) at t_ns (mm/s), from its basis."""
    k = np.clip(np.searchsorted(times_ns, t_ns, side="right") - 1, 0, len(times_ns) - 2)
    h = (times_ns[k + 1] - times_ns[k]) / 1e9
    u = np.clip((t_ns - times_ns[k]) / (times_ns[k + 1] - times_ns[k]), 0.0, 1.0)[:, None]
    h = h[:, None]
    return ((6 * u**2 - 6 * u) / h * length[k] + (3 * u**2 - 4 * u + 1) * velocity[k]
            + (6 * u - 6 * u**2) / h * length[k + 1] + (3 * u**2 - 2 * u) * velocity[k + 1])


# -- a planned pass rehearsed at 20x ---------------------------------------------------------------

@pytest.fixture(scope="module")
def rehearsal(pass_file, planned, tmp_path_factory):
    """``tracker track --rehearse --speed 20`` of the planned pass against a sim in a thread, in-process."""
    import contextlib
    import io

    from tracker.cli.main import main

    out = tmp_path_factory.mktemp("rehearsal") / "track.mcap"
    stdout, stderr = io.StringIO(), io.StringIO()
    port = free_port()  # and a Foxglove client watching the plan's channels live
    client = LiveClient(f"ws://127.0.0.1:{port}", "foxglove.sdk.v1", ("/hexapod/scene", "/controller/tracking_error"))
    client.start()
    with sim_for(planned) as sim:
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            with pytest.raises(SystemExit) as info:
                main(["track", *PLAN, "--controller", address(sim), "--rehearse", "1", "--speed", "20", "--force",
                      "--foxglove", str(port), "--out", str(out)])
        accepted = np.array(sim.accepted(), dtype=np.int64)
        commands = sim.commands()
        lines = sim.setpoint_lines
    client.join(20)
    topics, metadata = read(out)
    return dict(code=info.value.code, out=stdout.getvalue(), err=stderr.getvalue(), path=out, topics=topics,
                metadata=metadata, record=track_record(metadata), accepted=accepted, commands=commands, lines=lines,
                client=client)


def test_rehearsal_streams_every_setpoint_in_order_and_on_time(rehearsal, planned):
    assert rehearsal["code"] == 0, rehearsal["err"]
    record = rehearsal["record"]
    assert (record["speed"], record["rehearse"], record["source"]) == (20.0, True, "plan")
    assert record["plan_start_ns"] == planned.time_ns[0]
    expected = mapped(planned.time_ns, record)
    accepted = rehearsal["accepted"]
    assert accepted[:, 1].tolist() == expected.tolist()  # every setpoint, once, in order, at its run time
    assert rehearsal["lines"] == len(planned.time_ns)  # nothing sent twice
    assert (accepted[:, 0] < accepted[:, 1]).all()  # each arrived before it was due
    assert rehearsal["commands"][:8] == ["HELLO"] + ["PING"] * 5 + ["STATUS", "CLEAR"]
    assert rehearsal["commands"][-1] == "BYE"
    result = record["result"]
    assert (result["reason"], result["sent"], result["resent"], result["reconnects"]) == ("done", 538, 0, 0)
    assert record["exit_status"] == 0 and record["controller_name"] == "tracker-sim"
    assert "Streamed 538 of 538 setpoints to tracker-sim: done" in rehearsal["out"]
    assert record["recheck"]["refused"] == 0 and record["setpoints_violating_limits"] == 0  # the designed platform


def test_rehearsal_records_what_was_sent_and_every_reply(rehearsal, planned):
    topics, record = rehearsal["topics"], rehearsal["record"]
    sent = topics["/controller/setpoints"]
    assert [m["index"] for _, m in sent] == list(range(538))
    start_ns = sent[0][1]["start_ns"]
    times = np.array([start_ns + round(m["t_s"] * 1e9) for _, m in sent])
    assert times.tolist() == rehearsal["accepted"][:, 1].tolist()  # t_s carries the exact ns
    lengths = np.array([m["length_mm"] for _, m in sent])
    velocities = np.array([m["velocity_mm_s"] for _, m in sent])
    assert np.abs(lengths - planned.length_mm).max() <= 5e-5
    assert np.abs(velocities - 20 * planned.velocity_mm_s).max() <= 20 * 5e-5 + 5e-5  # velocities times K
    for log_time, m in sent:  # lead_s: the setpoint's time minus when its batch was sent (the log time)
        assert m["lead_s"] == pytest.approx((start_ns + round(m["t_s"] * 1e9) - log_time) / 1e9, abs=1e-6)
    batches = [m["batch"] for _, m in sent]
    assert batches == sorted(batches) and batches[0] == 1 and batches[-1] == record["result"]["batches"]

    statuses = topics["/controller/status"]
    assert len(statuses) == record["result"]["statuses"]
    assert all(log_time == m["time_ns"] for log_time, m in statuses)
    assert statuses[0][1]["state"] == "IDLE" and statuses[-1][1]["state"] == "DONE"
    assert {m["state"] for _, m in statuses} <= {"IDLE", "ARMED", "RUNNING", "DONE"}
    running = [(t, m) for t, m in statuses if m["state"] in ("RUNNING", "DONE")]
    errors = topics["/controller/tracking_error"]
    assert [t for t, _ in errors] == [t for t, _ in running]
    for (_, status), (_, row) in zip(running, errors):
        assert row["actual_mm"] == status["length_mm"]
        error = np.array(row["commanded_mm"]) - np.array(row["actual_mm"])
        assert np.abs(error - row["error_mm"]).max() <= 1e-4
    assert any(m["message"].startswith("connected to tracker-sim") for _, m in topics["/controller/events"])


def test_rehearsal_records_the_plan_channels_on_the_run_timeline(rehearsal, pass_file):
    topics, record = rehearsal["topics"], rehearsal["record"]
    original, metadata = read(pass_file)
    for topic in PLAN_TOPICS:  # every plan channel, every message, at its mapped time, payload as planned
        assert len(topics[topic]) == len(original[topic]), topic
        assert [t for t, _ in topics[topic]] == mapped([t for t, _ in original[topic]], record).tolist(), topic
    for (_, ours), (_, theirs) in zip(topics["/hexapod/legs"], original["/hexapod/legs"]):
        assert ours == theirs  # t_s, velocities: the plan's own
    for log_time, message in topics["/tf"]:  # the 3D panel's transforms are stamped on the run timeline
        stamps = {t["timestamp"]["sec"] * 10**9 + t["timestamp"]["nsec"] for t in message["transforms"]}
        assert stamps == {log_time}
    for log_time, message in topics["/hexapod/scene"]:
        assert {e["timestamp"]["sec"] * 10**9 + e["timestamp"]["nsec"] for e in message["entities"]} == {log_time}
        assert all(e["lifetime"] == {"sec": 0, "nsec": 0} for e in message["entities"])
    for name in ("tracker", "inputs", "pass"):
        ours, theirs = dict(rehearsal["metadata"][name]), dict(metadata[name])
        if name == "tracker":  # each file's digest is of its own /hexapod/legs; the run's says the plan it streamed
            assert record["plan_trajectory_sha256"] == theirs.pop("trajectory_sha256") != ours.pop("trajectory_sha256")
        assert ours == theirs
    import tracker

    recorded, computed = tracker.read_trajectory(rehearsal["path"]).digests()
    assert recorded == computed  # the run's digest is of its own /hexapod/legs, on the run's timeline
    assert record["run_start_ns"] - record["plan_start_ns"] == record["shift_ns"]
    assert "plan_ns" in record["timeline"]
    start = track_record(rehearsal["metadata"], "track.start")  # written first: what a cut recording still says
    assert {k: v for k, v in record.items() if k in start and k not in ("recording", "controller_name",
                                                                          "controller_capacity",
                                                                          "controller_watchdog_ms")} == \
        {k: v for k, v in start.items() if k not in ("recording", "controller_name", "controller_capacity",
                                                      "controller_watchdog_ms")}
    assert record["recording"]["chunks"] >= 3 and record["recording"]["late_messages"] == 0


def test_rehearsal_recording_streams_in_log_time_order(rehearsal):
    """What --strict-message-order checks: every message of the data section, in file order, no earlier than the last,
    and chunks that do not overlap (the live writer flushed one a second)."""
    from mcap.records import Chunk, Message

    records, whole = data_section(rehearsal["path"])
    assert whole
    times = [r.log_time for r in records if isinstance(r, Message)]
    assert len(times) == sum(len(v) for v in rehearsal["topics"].values()) and times == sorted(times)
    with open(rehearsal["path"], "rb") as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert all(a.message_end_time <= b.message_start_time for a, b in zip(chunks, chunks[1:]))
    assert not any(isinstance(r, Chunk) for r in records)  # the stream reader opened every chunk


def test_rehearsal_tracking_error_is_the_simulated_lag(rehearsal):
    """commanded - actual = e, with e' = r' - e / lag, e = 0 at the first setpoint (the legs start there).

    Independent route: e(t) = integral over s of r'(t - s) exp(-s / lag), by quadrature of the Hermite
    curve's derivative from its basis (the simulator integrates the lag step by step). For a slowly
    varying r' that is lag * r' - lag^2 * r'' + ...: the lag's steady state, about v * lag, with v
    the velocity sent (the plan's times K).
    """
    topics = rehearsal["topics"]
    sent = topics["/controller/setpoints"]
    start_ns = sent[0][1]["start_ns"]
    times = np.array([start_ns + round(m["t_s"] * 1e9) for _, m in sent], dtype=np.int64)
    length = np.array([m["length_mm"] for _, m in sent])
    velocity = np.array([m["velocity_mm_s"] for _, m in sent])
    rows = [(t, m) for t, m in topics["/controller/tracking_error"] if t >= times[0] + 10 * LAG_S * 1e9
            and t <= times[-1]]
    assert len(rows) >= 8
    s = np.linspace(0.0, 25 * LAG_S, 25001)  # exp(-25) of the kernel is left out
    kernel = np.exp(-s / LAG_S)
    worst_first_order = 0.0
    for t, row in rows:
        query = t - np.rint(s * 1e9).astype(np.int64)
        inside = query >= times[0]
        rate = np.where(inside[:, None], hermite_velocity(np.maximum(query, times[0]), times, length, velocity), 0.0)
        expected = np.trapezoid(rate * kernel[:, None], s, axis=0) if hasattr(np, "trapezoid") else \
            np.trapz(rate * kernel[:, None], s, axis=0)
        assert np.abs(np.array(row["error_mm"]) - expected).max() < 2e-3, (t, row["error_mm"], expected)
        # the first-order rule: within lag^2 * max |r''| of lag * v
        v_now = hermite_velocity(np.array([t]), times, length, velocity)[0]
        accel = np.diff(rate, axis=0) / np.diff(s)[:, None]
        bound = LAG_S**2 * np.abs(accel).max() + 2e-3
        assert np.abs(np.array(row["error_mm"]) - LAG_S * v_now).max() < bound
        worst_first_order = max(worst_first_order, np.abs(LAG_S * v_now).max())
    assert worst_first_order > 3.0  # the lag is seen: mm of error at 20x


def test_rehearsal_is_seen_live_on_the_run_timeline(rehearsal):
    client, topics = rehearsal["client"], rehearsal["topics"]
    assert client.error is None and client.negotiated == "foxglove.sdk.v1"
    scenes = [(t, m) for s, t, m in client.frames if s == 7]
    errors = [(t, m) for s, t, m in client.frames if s == 8]
    assert len(scenes) >= 100  # of 538: those due after the client subscribed
    recorded = dict(topics["/hexapod/scene"])
    for log_time, message in scenes:  # as recorded: the same times, the stamps on the run timeline
        assert message == recorded[log_time]
        assert {e["timestamp"]["sec"] * 10**9 + e["timestamp"]["nsec"] for e in message["entities"]} == {log_time}
    assert errors and all(message == dict(topics["/controller/tracking_error"])[t] for t, message in errors)


# -- replays and faults ----------------------------------------------------------------------------

def test_replay_of_a_live_run_streams_its_plan_again(rehearsal, planned, capsys, tmp_path):
    """A tracker track recording replayed: back to plan time (its track record), on a new timeline."""
    out = tmp_path / "again.mcap"
    with sim_for(planned) as sim:
        code, stdout, err = run(capsys, "track", "--replay", str(rehearsal["path"]), *REPLAY_CONFIG,
                                "--controller", address(sim),
                                "--rehearse", "0.5", "--speed", "50", "--force", "--lead-s", "0.5", "--out", str(out))
        accepted = np.array(sim.accepted(), dtype=np.int64)
    assert code == 0, err
    topics, metadata = read(out)
    record = track_record(metadata)
    assert record["plan_start_ns"] == planned.time_ns[0] and record["speed"] == 50.0
    assert record["source"] == f"replay {rehearsal['path']}"
    expected = mapped(planned.time_ns, record)
    assert np.abs(accepted[:, 1] - expected).max() <= 10  # ns: the first run's map, undone (speed 20 / 2 ns)
    assert [t for t, _ in topics["/hexapod/legs"]] == accepted[:, 1].tolist()
    assert len(topics["/controller/setpoints"]) == 538  # this run's controller channels, not the replayed run's
    assert len(topics["/controller/status"]) == record["result"]["statuses"]
    assert "source.track" in metadata and json.loads(metadata["source.track"]["speed"]) == 20.0
    for topic in PLAN_TOPICS:
        assert len(topics[topic]) == len(rehearsal["topics"][topic])


@pytest.mark.parametrize("fault, options, reason, words, last_state", [
    # a tick of 50 ms, not 250: the link resumes with ~0.25 s buffered, which one late 250 ms tick at load 5-6
    # let run dry (an underrun, "error": a full suite at load 5.7 failed so)
    ("drop-after=150", ("--poll-hz", "20"), "done", "resumed after setpoint", None),
    ("refuse-batch=3", (), "error", "refused APPEND", "STOPPED"),
    ("stall-after=200", ("--reply-timeout-s", "0.3"), "error", "did not reply", None),
    ("limit-after=200", (), "fault", "reported FAULT (LIMIT)", "FAULT"),
    ("vanish-after=200", ("--reconnect-s", "0.3"), "lost", "not re-established within 0.3 s", "RUNNING"),
], ids=lambda v: v if isinstance(v, str) and "=" in v else None)
def test_each_fault_is_handled_and_the_recording_finalised(pass_file, planned, capsys, tmp_path, fault, options,
                                                           reason, words, last_state):
    out = tmp_path / "fault.mcap"
    # the watchdog is the subject of the stalled and vanished links only; a dropped link that reconnects is held
    # to it only by chance (a full suite at load 4 once took over 200 ms to reconnect: WATCHDOG, not "done")
    with sim_for(planned, [fault], watchdog_ms=2000 if fault.startswith("drop") else 200) as sim:
        code, stdout, err = run(capsys, "track", "--replay", str(pass_file), *REPLAY_CONFIG,
                                "--controller", address(sim),
                                "--rehearse", "0.5", "--speed", "50", "--force", "--lead-s", "0.5", *options,
                                "--out", str(out))
        accepted = np.array(sim.accepted(), dtype=np.int64).reshape(-1, 2)
        deadline = time.monotonic() + 3.0  # a stalled or vanished link: the sim's own watchdog stops it
        while sim.status().state in ("ARMED", "RUNNING") and time.monotonic() < deadline:
            time.sleep(0.02)
        final = sim.status()
        commands = sim.commands()
    topics, metadata = read(out)  # finalised whatever the ending
    record = track_record(metadata)
    result = record["result"]
    assert result["reason"] == reason and words in err, err
    assert code == record["exit_status"] == (0 if reason == "done" else 1)
    assert len(topics["/controller/setpoints"]) == result["sent"]
    assert [m["index"] for _, m in topics["/controller/setpoints"]] == list(range(result["sent"]))
    assert len(topics["/controller/status"]) == result["statuses"]
    assert len(topics["/hexapod/legs"]) == 538
    if reason == "done":
        assert result["reconnects"] == 1
        assert accepted[:, 1].tolist() == mapped(planned.time_ns, record).tolist()
        return
    assert f"Streamed {result['sent']} of 538 setpoints to tracker-sim: {reason}" in stdout
    assert any(words in m["message"] for _, m in topics["/controller/events"])
    if last_state is not None:
        assert f"tracker: error: the controller's last state: {last_state}" in err
        assert result["last_status"]["state"] == last_state
    if fault.startswith("refuse"):
        assert commands[-3:] == ["STOP", "STATUS", "BYE"] and (final.state, final.fault) == ("STOPPED", None)
        assert result["error_code"] == "LIMIT" and topics["/controller/status"][-1][1]["state"] == "STOPPED"
    if fault.startswith("stall"):
        assert (final.state, final.fault) == ("STOPPED", "WATCHDOG")
    if fault.startswith("limit"):
        assert topics["/controller/status"][-1][1]["fault"] == "LIMIT" and commands[-1] == "BYE"


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=["SIGINT", "SIGTERM", "SIGHUP"])
def test_a_signal_stops_the_controller_and_finalises_the_recording(pass_file, planned, tmp_path, signum):
    out = tmp_path / "interrupted.mcap"
    with sim_for(planned) as sim:
        process = subprocess.Popen(
            [sys.executable, "-m", "tracker", "track", "--replay", str(pass_file), *REPLAY_CONFIG,
             "--controller", address(sim),
             "--rehearse", "0.5", "--speed", "5", "--force", "--lead-s", "0.5", "--out", str(out)],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            deadline = time.monotonic() + 20.0
            while sim.status().state != "RUNNING" and process.poll() is None and time.monotonic() < deadline:
                time.sleep(0.02)
            assert sim.status().state == "RUNNING"
            process.send_signal(signum)
            stdout, stderr = process.communicate(timeout=20)
        finally:
            if process.poll() is None:
                process.kill()
        assert process.returncode == 128 + signum, stderr
        assert sim.commands()[-3:] == ["STOP", "STATUS", "BYE"]
        assert sim.status().state == "STOPPED"
    topics, metadata = read(out)
    record = track_record(metadata)
    assert record["exit_status"] == 128 + signum
    assert record["result"]["reason"] == "interrupted" and "STOP and BYE sent" in record["result"]["message"]
    assert topics["/controller/status"][-1][1]["state"] == "STOPPED"
    assert 0 < len(topics["/controller/setpoints"]) == record["result"]["sent"] < 538
    assert "interrupted: STOP and BYE sent" in stderr and "Traceback" not in stderr
    assert os.listdir(tmp_path) == ["interrupted.mcap"]  # finalised and renamed: no .partial left


def data_section(path):
    """Every record of an MCAP file in file order by mcap's stream reader (CRCs checked), and whether it is whole."""
    from mcap.exceptions import EndOfFile
    from mcap.stream_reader import StreamReader

    records = []
    with open(path, "rb") as f:
        try:
            records.extend(StreamReader(f, skip_magic=False, validate_crcs=True).records)
        except EndOfFile:
            return records, False
    return records, True


def test_a_sigkill_leaves_the_recording_readable_up_to_its_last_flush(pass_file, planned, tmp_path, capsys):
    """A real tracker track against a real tracker controller-sim, killed by SIGKILL while running."""
    from mcap.records import Channel, Message, Metadata

    out = tmp_path / "killed.mcap"
    lengths = ",".join(f"{v:.4f}" for v in planned.length_mm[0])
    sim = subprocess.Popen([sys.executable, "-m", "tracker", "controller-sim", "--listen", "127.0.0.1:0",
                            "--speed-max-mm-s", "10000", "--acceleration-max-mm-s2", "1000000",
                            "--initial-length-mm", lengths], cwd=ROOT, stderr=subprocess.PIPE, text=True)
    track = None
    try:
        port = re.search(r"listening on 127\.0\.0\.1:(\d+)", sim.stderr.readline()).group(1)
        track = subprocess.Popen(
            [sys.executable, "-m", "tracker", "track", "--replay", str(pass_file), *REPLAY_CONFIG,
             "--controller", f"127.0.0.1:{port}",
             "--rehearse", "0.5", "--speed", "5", "--force", "--lead-s", "0.5", "--out", str(out)],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        lines = []
        threading.Thread(target=lambda: lines.extend(track.stderr), daemon=True).start()
        partial = tmp_path / "killed.mcap.partial"

        def running_in_file():
            if not partial.exists():
                return False
            records, _ = data_section(partial)
            return any(isinstance(r, Message) and b'"state": "RUNNING"' in r.data for r in records)

        deadline = time.monotonic() + 60.0  # a guard: the file has a RUNNING status after ~2 s
        while not running_in_file() and track.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(1.0)  # and a little more of the run
        assert track.poll() is None, "".join(lines)
        killed_ns = time.time_ns()
        track.kill()
        track.wait(10)
    finally:
        for process in (track, sim):
            if process is not None and process.poll() is None:
                process.send_signal(signal.SIGINT)
                try:
                    process.wait(10)
                except subprocess.TimeoutExpired:
                    process.kill()
    assert track.returncode == -signal.SIGKILL, "".join(lines)
    assert not out.exists() and partial.exists()
    records, whole = data_section(partial)
    assert not whole  # no summary, no footer: cut where it was killed (or at a record boundary)
    topics = {r.id: r.topic for r in records if isinstance(r, Channel)}
    messages = [(topics[r.channel_id], r.log_time, r.data) for r in records if isinstance(r, Message)]
    times = [t for _, t, _ in messages]
    assert times == sorted(times)  # in log-time order across channels, as far as it goes
    metadata = {r.name: dict(r.metadata) for r in records if isinstance(r, Metadata)}
    assert {"tracker", "inputs", "pass", "track.start"} <= set(metadata) and "track" not in metadata
    record = track_record(metadata, "track.start")
    legs = [t for topic, t, _ in messages if topic == "/hexapod/legs"]
    assert 0 < len(legs) < 538 and legs == mapped(planned.time_ns, record)[:len(legs)].tolist()  # a prefix
    sent = [json.loads(d)["index"] for topic, _, d in messages if topic == "/controller/setpoints"]
    assert sent == list(range(len(sent))) and len(sent) > len(legs)  # sent ahead of their time
    states = [json.loads(d)["state"] for topic, _, d in messages if topic == "/controller/status"]
    assert "RUNNING" in states
    lost_s = (killed_ns - max(times)) / 1e9
    note(capsys, f"SIGKILL {(killed_ns - record['run_start_ns']) / 1e9:.2f} s into the run: {len(messages)} messages "
                 f"survive, the last {lost_s:.2f} s before the kill")
    assert lost_s > 0  # what was not yet flushed; ~1 to 2 s (flush every 1 s, hold 1 s): not asserted, speed varies
    # the next run does not overwrite it: one line, nothing planned or streamed
    code, _, err = run(capsys, "track", "--replay", str(pass_file), *REPLAY_CONFIG, "--controller", f"127.0.0.1:{port}",
                       "--rehearse", "--force", "--out", str(out))
    assert code == 2 and "killed.mcap.partial exists" in err and "mcap recover" in err and len(error_lines(err)) == 1
    assert data_section(partial)[0] == records


# -- the live view ---------------------------------------------------------------------------------

def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LiveClient(threading.Thread):
    """A Foxglove WebSocket client (one subprotocol) that subscribes to /hexapod/legs and collects its frames."""

    def __init__(self, url, protocol, topics=("/hexapod/legs", "/controller/status")):
        super().__init__(daemon=True)
        self.url, self.protocol, self.topics = url, protocol, topics
        self.negotiated, self.frames, self.channels, self.error = None, [], {}, None

    def run(self):
        import struct

        from websockets.exceptions import ConnectionClosed
        from websockets.sync.client import connect

        deadline = time.monotonic() + 15.0
        while True:
            try:
                ws = connect(self.url, subprotocols=[self.protocol], open_timeout=2, close_timeout=1)
                break
            except OSError:
                if time.monotonic() > deadline:
                    self.error = "no server"
                    return
                time.sleep(0.02)
        with ws:
            self.negotiated = ws.subprotocol
            subscribed = False
            try:
                while True:
                    message = ws.recv(timeout=15)
                    if isinstance(message, bytes):
                        opcode, subscription, log_time = struct.unpack_from("<BIQ", message)
                        self.frames.append((subscription, log_time, json.loads(message[13:])))
                        continue
                    msg = json.loads(message)
                    if msg["op"] == "advertise":
                        self.channels.update({c["topic"]: c for c in msg["channels"]})
                    if not subscribed and set(self.topics) <= set(self.channels):
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": 7 + k, "channelId": self.channels[topic]["id"]}
                            for k, topic in enumerate(self.topics)]}))
                        subscribed = True
            except (ConnectionClosed, TimeoutError):
                pass


def test_foxglove_clients_of_both_subprotocols_see_the_run_live(pass_file, planned, capsys, tmp_path):
    pytest.importorskip("websockets")
    port = free_port()
    clients = [LiveClient(f"ws://127.0.0.1:{port}", p) for p in ("foxglove.websocket.v1", "foxglove.sdk.v1")]
    for client in clients:
        client.start()
    out = tmp_path / "live.mcap"
    with sim_for(planned) as sim:
        code, stdout, err = run(capsys, "track", "--replay", str(pass_file), *REPLAY_CONFIG,
                                "--controller", address(sim),
                                "--rehearse", "3", "--speed", "50", "--force", "--lead-s", "2",
                                "--foxglove", f"127.0.0.1:{port}", "--out", str(out))
    for client in clients:
        client.join(20)
    assert code == 0, err
    assert f"live view on ws://127.0.0.1:{port}" in err
    record = track_record(read(out)[1])
    run_times = set(mapped(planned.time_ns, record).tolist())
    for client in clients:
        assert client.error is None and client.negotiated == client.protocol
        assert set(CONTROLLER_TOPICS) | {"/hexapod/legs", "/tf", "/hexapod/scene"} <= set(client.channels)
        legs = [(t, m) for s, t, m in client.frames if s == 7]
        statuses = [m for s, _, m in client.frames if s == 8]
        assert len(legs) >= 50, client.protocol  # published as the run went (after the client subscribed)
        assert {t for t, _ in legs} <= run_times
        for _, message in legs:
            i = int(np.searchsorted(planned.time_ns, planned.time_ns[0] + round(message["t_s"] * 1e9)))
            assert message["length_mm"] == pytest.approx(planned.length_mm[i].tolist(), abs=1e-9)
        assert statuses and statuses[-1]["state"] == "DONE"


def test_a_live_view_port_in_use_is_refused_before_streaming(pass_file, capsys, tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        out = tmp_path / "never.mcap"
        code, _, err = run(capsys, "track", "--replay", str(pass_file), *REPLAY_CONFIG,
                           "--controller", "127.0.0.1:1", "--rehearse",
                           "--force", "--foxglove", str(port), "--out", str(out))
    assert code == 2 and "already in use" in err and not out.exists()


# -- bad input -------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def clean_recording(tmp_path_factory):
    """A short recording within every limit (no --force needed), written by 'another tool'."""
    return synthetic_recording(tmp_path_factory.mktemp("synthetic") / "clean.mcap", 1_900_000_000 * 10**9)


def test_a_clean_replay_streams_without_force(clean_recording, capsys, tmp_path):
    import tracker

    trajectory = tracker.read_trajectory(clean_recording)
    out = tmp_path / "clean-run.mcap"
    with sim_for(trajectory) as sim:
        code, stdout, err = run(capsys, "track", "--replay", str(clean_recording), *REPLAY_CONFIG,
                                "--controller", address(sim),
                                "--rehearse", "0.3", "--speed", "10", "--out", str(out), "--json")
        accepted = np.array(sim.accepted(), dtype=np.int64)
    assert code == 0, err
    document = json.loads(stdout)
    assert document["result"]["reason"] == "done" and document["exit_status"] == 0
    assert document["output"]["messages"]["/controller/setpoints"] == 100
    record = track_record(read(out)[1])
    assert accepted[:, 1].tolist() == mapped(trajectory.time_ns, record).tolist()
    assert "warning" not in err


def test_a_real_pass_waits_for_its_time_and_runs_on_the_plans_own_clock(capsys, tmp_path, monkeypatch):
    """No --rehearse: the trajectory's own times; the client connects PREPARE_S + lead before the first one."""
    import tracker
    from tracker.cli import track as track_cli

    monkeypatch.setattr(track_cli, "PREPARE_S", 0.3)
    soon = synthetic_recording(tmp_path / "soon.mcap", time.time_ns() + 2 * 10**9)
    trajectory = tracker.read_trajectory(soon)
    out = tmp_path / "real.mcap"
    with sim_for(trajectory) as sim:
        code, stdout, err = run(capsys, "track", "--replay", str(soon), *REPLAY_CONFIG, "--controller", address(sim),
                                "--lead-s", "0.5", "--out", str(out))
        accepted = np.array(sim.accepted(), dtype=np.int64)
        first_command_ns = sim.core.commands[0][0]
    assert code == 0, err
    assert "waiting 1 s to connect, 0.8 s before the first setpoint" in err
    assert accepted[:, 1].tolist() == trajectory.time_ns.tolist()  # the identity timeline
    assert trajectory.time_ns[0] - first_command_ns > 0.5e9  # connected ahead of time (and not long before)
    topics, metadata = read(out)
    record = track_record(metadata)
    assert (record["speed"], record["rehearse"], record["shift_ns"]) == (1.0, False, 0)
    assert [t for t, _ in topics["/hexapod/legs"]] == trajectory.time_ns.tolist()
    assert "Real time: the first setpoint at" in stdout


def test_a_signal_while_waiting_for_the_pass_ends_before_connecting(capsys, tmp_path):
    later = synthetic_recording(tmp_path / "later.mcap", time.time_ns() + 3600 * 10**9)
    out = tmp_path / "waited.mcap"
    timer = threading.Timer(3, lambda: os.kill(os.getpid(), signal.SIGTERM))
    timer.start()
    try:
        code, _, err = run(capsys, "track", "--replay", str(later), *REPLAY_CONFIG,
                           "--controller", "127.0.0.1:1", "--out", str(out))
    finally:
        timer.cancel()
    assert code == 143 and "interrupted before connecting" in err
    assert re.search(r"waiting 59m5\ds to connect, 7 s before the first setpoint", err), err
    record = track_record(read(out)[1])
    assert record["exit_status"] == 143 and record["result"]["reason"] == "interrupted"
    assert record["controller_name"] is None


def serve(behaviour):
    """A tiny TCP server in a thread: ``behaviour(conn)`` for its one connection. Returns (socket, port)."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)

    def accept():
        try:
            conn, _ = server.accept()
        except OSError:
            return
        with conn:
            behaviour(conn)

    threading.Thread(target=accept, daemon=True).start()
    return server, server.getsockname()[1]


def garbage(conn):
    conn.recv(100)
    conn.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n")
    time.sleep(0.5)


@pytest.mark.parametrize("where, words", [
    ("nohost.invalid:5151", "does not resolve"),
    ("refused", "refused the connection"),
    ("garbage", "sent garbage in reply to HELLO"),
    ("silent", "did not reply to HELLO within 0.3 s"),
])
def test_no_controller_at_the_address_is_one_line_and_exit_2(clean_recording, capsys, tmp_path, where, words):
    server = None
    if where == "refused":
        where = f"127.0.0.1:{free_port()}"
    elif where == "garbage":
        server, port = serve(garbage)
        where = f"127.0.0.1:{port}"
    elif where == "silent":  # listens, never accepts: connect works, HELLO is never answered
        server = socket.socket()
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        where = f"127.0.0.1:{server.getsockname()[1]}"
    out = tmp_path / "none.mcap"
    try:
        code, stdout, err = run(capsys, "track", "--replay", str(clean_recording), *REPLAY_CONFIG,
                                "--controller", where,
                                "--rehearse", "--reply-timeout-s", "0.3", "--out", str(out))
    finally:
        if server is not None:
            server.close()
    assert code == 2
    assert len(error_lines(err)) == 1 and words in error_lines(err)[0], err
    assert "Traceback" not in err
    # nothing ran: nothing is written (before: a recording of 0 setpoints replaced whatever --out held)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith("none.mcap")]  # no file, no .partial
    assert f"Nothing written to {out}" in stdout


def test_track_never_replaces_another_pass_or_a_live_run_without_overwrite(clean_recording, pass_file, capsys,
                                                                          tmp_path):
    """`track` to an address where nothing listened replaced --out (a rehearsal of another pass, 70,200 messages)
    with a 0-setpoint file; and --out holding another pass's recording was replaced without a word."""
    out = tmp_path / "held.mcap"
    other = tmp_path / "other.mcap"
    assert run(capsys, "plan", "--start", "2026-12-14T00:00:00Z", "--rate", "2", "--out", str(other))[0] == 0
    where = f"127.0.0.1:{free_port()}"
    cases = [(other, clean_recording, [], "another pass"), (clean_recording, clean_recording, [], "not a recording of"),
             (pass_file, pass_file, ["--force"], "refused the connection"),  # the same pass's plan: may be replaced
             (other, clean_recording, ["--overwrite"], "refused the connection")]
    for held, replayed, more, words in cases:
        out.write_bytes(held.read_bytes())
        code, _, err = run(capsys, "track", "--replay", str(replayed), *REPLAY_CONFIG, "--controller", where,
                           "--rehearse", "--out", str(out), *more)
        assert code == 2 and words in err and out.read_bytes() == held.read_bytes(), (held, more, err)
        assert "--overwrite" in err or words == "refused the connection"


def test_a_controller_that_closes_mid_batch_is_reconnected(clean_recording, capsys, tmp_path):
    """The connection drops inside the first APPEND: that batch is lost and sent again after reconnecting."""
    import tracker

    trajectory = tracker.read_trajectory(clean_recording)
    out = tmp_path / "mid-batch.mcap"
    with sim_for(trajectory, ["drop-after=10"]) as sim:
        code, _, err = run(capsys, "track", "--replay", str(clean_recording), *REPLAY_CONFIG,
                           "--controller", address(sim),
                           "--rehearse", "0.5", "--speed", "5", "--lead-s", "0.3", "--out", str(out))
        accepted = np.array(sim.accepted(), dtype=np.int64)
    assert code == 0, err
    record = track_record(read(out)[1])
    assert record["result"]["reconnects"] == 1 and record["result"]["resent"] > 0
    assert accepted[:, 1].tolist() == mapped(trajectory.time_ns, record).tolist()


def test_bad_input_is_one_line_and_no_recording(pass_file, clean_recording, capsys, tmp_path):
    text = tmp_path / "notes.mcap"
    text.write_text("not a recording\n")
    other = tmp_path / "other.mcap"
    from mcap.writer import Writer

    with open(other, "wb") as f:
        writer = Writer(f)
        writer.start()
        writer.register_channel("/camera", "json", writer.register_schema("x", "jsonschema", b"{}"))
        writer.finish()
    past = synthetic_recording(tmp_path / "past.mcap", 1_000_000_000 * 10**9)  # 2001
    repeated = synthetic_recording(tmp_path / "repeated.mcap", 1_900_000_000 * 10**9, repeat=7)
    tight = tmp_path / "tight.toml"  # the short pass's platform with base joints that bend 10 deg: never waived
    tight.write_text(Path(SHORT_PASS).read_text() + "\n[limits]\nbase_joint_max_deg = 10.0\n")
    out = tmp_path / "out.mcap"
    replay = ["--replay", str(clean_recording), *REPLAY_CONFIG, "--controller", "127.0.0.1:5151", "--rehearse"]
    cases = [
        (["--replay", str(text), *REPLAY_CONFIG,
          "--controller", "127.0.0.1:5151"], f"{text}: not a readable MCAP file"),
        (["--replay", str(other), *REPLAY_CONFIG,
          "--controller", "127.0.0.1:5151"], "no /hexapod/legs and /platform/angles"),
        ([*replay, "--speed", "0"], "--speed: must be > 0, got 0"),
        ([*replay, "--speed", "-2"], "--speed: must be > 0, got -2"),
        ([*replay, "--speed", "nan"], "--speed: must be > 0"),
        ([*replay, "--poll-hz", "1"], "--poll-hz: must be >= 2"),
        ([*replay, "--poll-hz", "31"], "--poll-hz: must be >= 2 (the STATUS poll also feeds the watchdog) and <= 30, "
                                       "got 31"),
        ([*replay, "--end-timeout-s", "0"], "--end-timeout-s: must be > 0, got 0"),
        ([*replay, "--start", "2026-12-14T00:00:00Z"], "the plan option(s) --start do not apply"),
        (["--replay", str(clean_recording), *REPLAY_CONFIG,
          "--controller", "127.0.0.1:99999"], "port must be 0..65535"),
        (["--replay", str(past), *REPLAY_CONFIG, "--controller", "127.0.0.1:5151"], "ago; --rehearse shifts it"),
        ([*replay[:1], str(repeated), *replay[2:]], f"{repeated}: time_ns[7]: 1900000000120000000 does not follow"),
        (["--replay", str(pass_file), "--config", str(tight), "--controller", "127.0.0.1:5151", "--rehearse",
          "--force"], "the re-check before motion refuses 538 of 538 setpoints (538 mechanical; the first: BASE_JOINT "
         "legs 1,2,3,4,5,6 at 2026-12-14T01:41:08.000Z (setpoint 0): base joint angle"),
    ]
    for argv, words in cases:
        code, stdout, err = run(capsys, "track", *argv, "--out", str(out))
        assert code == 2, (argv, err)
        assert len(error_lines(err)) == 1 and words in err, (argv, err)
        assert not out.exists() and stdout == ""
    before = clean_recording.read_bytes()
    code, _, err = run(capsys, "track", *replay, "--out", str(clean_recording))
    assert code == 2 and "is the same file as the input" in err and clean_recording.read_bytes() == before


def test_the_plan_options_are_those_of_tracker_plan(capsys):
    code, out, _ = run(capsys, "track", "--help")
    assert code == 0
    for option in ("--tle", "--satellite", "--station", "--start", "--pass", "--days", "--rate", "--config",
                   "--orientation", "--json", "--controller", "--replay", "--rehearse", "--speed", "--out", "--force",
                   "--lead-s", "--poll-hz", "--reply-timeout-s", "--reconnect-s", "--foxglove", "--end-timeout-s",
                   "--token-file"):
        assert option in out, option


def test_options_are_checked_before_anything_is_planned(capsys, monkeypatch, tmp_path):
    from tracker.cli import track as track_cli

    monkeypatch.setattr(track_cli, "choose", lambda *a: pytest.fail("planned before checking the options"))
    for option, words in (("--speed=0", "--speed: must be > 0"), ("--lead-s=0", "--lead-s: must be > 0"),
                          ("--rehearse=0", "--rehearse: must be > 0 s"), ("--reconnect-s=-1", "--reconnect-s"),
                          ("--foxglove=[::1", "--foxglove")):
        code, _, err = run(capsys, "track", *PLAN, "--controller", "127.0.0.1", option,
                           "--out", str(tmp_path / "x.mcap"))
        assert code == 2 and words in err and len(error_lines(err)) == 1, (option, err)


def test_subprocess_environment_runs_this_worktree():
    """The subprocess tests run ``python -m tracker`` from the repository root: this checkout, not another."""
    found = subprocess.run([sys.executable, "-c", "import tracker, os; print(os.path.dirname(tracker.__file__))"],
                           cwd=ROOT, capture_output=True, text=True, check=True, env=dict(os.environ))
    assert Path(found.stdout.strip()) == ROOT / "tracker"


# -- deadlines and the token against a misbehaving controller on loopback --------------------------

@pytest.mark.parametrize("behaviour, words", [
    (dict(full=True), "setpoints would arrive late: setpoint 1 of 100"),
    (dict(after_start="ARMED"), "is still ARMED"),
    (dict(watchdog_ms=1), "advertises a watchdog of 1 ms, below the 100 ms this client can feed"),
], ids=["always-full", "stays-armed", "1ms-watchdog"])
def test_a_controller_that_never_gets_there_ends_the_run_within_the_bound(clean_recording, capsys, tmp_path,
                                                                          behaviour, words):
    out = tmp_path / "deadline.mcap"
    with MisbehavingController(**behaviour) as controller:
        begin = time.monotonic()
        code, stdout, err = run(capsys, "track", "--replay", str(clean_recording), *REPLAY_CONFIG, "--controller",
                                controller.address, "--rehearse", "0.5", "--end-timeout-s", "1", "--out", str(out))
        elapsed_s = time.monotonic() - begin
        verbs = controller.verbs()
    note(capsys, f"{behaviour}: exit {code} after {elapsed_s:.2f} s, {verbs.count('STATUS')} STATUS")
    assert code == 1, err
    assert words in err and "Traceback" not in err
    record = track_record(read(out)[1])
    assert record["exit_status"] == 1 and record["result"]["reason"] == "error" and words in record["result"]["message"]
    if behaviour.get("watchdog_ms") == 1:
        assert verbs == ["HELLO", "BYE"]  # refused at HELLO: not one STATUS
    else:
        assert verbs[-3:] == ["STOP", "STATUS", "BYE"]
    assert elapsed_s < 30.0  # a guard against hanging: the figures (0.1 to 1.6 s) are in the README


TOKEN = "Tr4cker-token_0123456789.~+/="


def token_file(folder, text=TOKEN + "\n", mode=0o600):
    path = folder / "controller.token"
    path.write_text(text)
    path.chmod(mode)
    return path


def recorded_text(path):
    """Everything a recording holds as text: message payloads, metadata, attachments, schemas (decompressed)."""
    pieces = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        pieces += [message.data for _, _, message in reader.iter_messages()]
        pieces += [json.dumps(dict(m.metadata)).encode() for m in reader.iter_metadata()]
        pieces += [a.data for a in reader.iter_attachments()]
        pieces += [s.data for s in reader.get_summary().schemas.values()]
    return b"\n".join(pieces).decode("utf-8", "replace")


@pytest.mark.parametrize("where", ["file", "environment"])
def test_the_token_reaches_the_controller_and_nowhere_else(clean_recording, capsys, tmp_path, monkeypatch, where):
    options = ["--token-file", str(token_file(tmp_path))] if where == "file" else []
    if where == "environment":
        monkeypatch.setenv("TRACKER_CONTROLLER_TOKEN", TOKEN)
    out = tmp_path / "token.mcap"
    with MisbehavingController(token=TOKEN) as controller:
        code, stdout, err = run(capsys, "track", "--replay", str(clean_recording), *REPLAY_CONFIG, "--controller",
                                controller.address, "--rehearse", "0.3", "--speed", "10", *options, "--out", str(out),
                                "--json")
        hellos = list(controller.hellos)
    assert code == 0, err
    assert hellos == [f"HELLO tracker 1 6 token={TOKEN}"]
    document = json.loads(stdout)
    assert document["controller"]["token"] == "set" and document["result"]["reason"] == "done"
    assert TOKEN not in stdout and TOKEN not in err and "warning" not in err
    assert track_record(read(out)[1])["token"] == "set"
    assert TOKEN not in recorded_text(out) and TOKEN.encode() not in out.read_bytes()


def test_without_a_token_the_recording_says_none(clean_recording, capsys, tmp_path, monkeypatch):
    monkeypatch.delenv("TRACKER_CONTROLLER_TOKEN", raising=False)
    out = tmp_path / "plain.mcap"
    with MisbehavingController() as controller:
        code, _, err = run(capsys, "track", "--replay", str(clean_recording), *REPLAY_CONFIG, "--controller",
                           controller.address, "--rehearse", "0.3", "--speed", "10", "--out", str(out))
        hellos = list(controller.hellos)
    assert code == 0, err
    assert hellos == ["HELLO tracker 1 6"] and track_record(read(out)[1])["token"] == "none"


@pytest.mark.parametrize("given, words", [
    (None, "refused HELLO: ERR STATE authentication required (the controller needs its token: none was given)"),
    ("Wrong-token-0123456789", "refused HELLO: ERR STATE authentication failed for token <token> (the controller "
                               "needs its token: this one is not it)"),
], ids=["none", "wrong"])
def test_a_refused_token_is_exit_2_in_one_line(clean_recording, capsys, tmp_path, monkeypatch, given, words):
    monkeypatch.delenv("TRACKER_CONTROLLER_TOKEN", raising=False)
    options = [] if given is None else ["--token-file", str(token_file(tmp_path, given))]
    out = tmp_path / "refused.mcap"
    with MisbehavingController(token=TOKEN, echo_token=True) as controller:
        code, stdout, err = run(capsys, "track", "--replay", str(clean_recording), *REPLAY_CONFIG, "--controller",
                                controller.address, "--rehearse", "0.3", *options, "--out", str(out))
        verbs = controller.verbs()
    assert code == 2 and len(error_lines(err)) == 1 and words in error_lines(err)[0], err
    assert (given is None or given not in err + stdout) and TOKEN not in err + stdout
    assert verbs == ["HELLO", "BYE"]  # never ours: no STOP
    assert not out.exists()  # refused at HELLO: nothing ran, nothing is written


@pytest.mark.parametrize("text, words", [
    ("short\n", "a token is 16 to 128 characters of A-Z a-z 0-9 . _ ~ + / = -; this one has 5 characters"),
    ("0123456789abcdef ghij\n", "this one has a character outside that set at position 17"),
    ("0123456789abcdef\nsecond-line-0123456\n", "expected the token on one line, found 2 lines"),
], ids=["short", "space", "two-lines"])
def test_a_bad_token_file_is_one_line_before_anything_is_done(clean_recording, capsys, tmp_path, text, words):
    out = tmp_path / "never.mcap"
    path = token_file(tmp_path, text)
    code, stdout, err = run(capsys, "track", "--replay", str(clean_recording), *REPLAY_CONFIG, "--controller",
                            "127.0.0.1:1", "--rehearse", "--token-file", str(path), "--out", str(out))
    assert code == 2 and len(error_lines(err)) == 1 and words in err and str(path) in err, err
    assert "0123456789abcdef" not in err and "second-line" not in err and not out.exists()


def test_a_token_file_others_can_read_is_warned_about(clean_recording, capsys, tmp_path):
    path = token_file(tmp_path, mode=0o644)
    with MisbehavingController(token=TOKEN) as controller:
        code, _, err = run(capsys, "track", "--replay", str(clean_recording), *REPLAY_CONFIG, "--controller",
                           controller.address, "--rehearse", "0.3", "--speed", "10", "--token-file", str(path),
                           "--out", str(tmp_path / "w.mcap"))
    assert code == 0 and f"tracker: warning: {path}: readable by other users (chmod 600 it)" in err
