"""The pieces of a live run without sockets: the timeline, what the recorder makes of a run, retimed recordings."""

import json
import threading

import numpy as np
import pytest

from tracker.exceptions import ConfigError
from tracker.live.protocol import Setpoints, Status
from tracker.live.publication import LivePublication
from tracker.live.session import SCHEMAS, Recorder, Source, Timeline, run_setpoints
from tracker.record.channels import Channel
from tracker.record.replay import channel_messages, recording_messages, retime_stamps, retimed_channel, write_replay

T0 = 1_800_000_000_000_000_000


def cubic(t_s):
    """Six cubics of t (s) and their derivatives: a Hermite curve through their samples is the cubic itself."""
    c = np.array([[900.0, 3.0, -0.8, 0.05], [950, -2.0, 0.3, 0.01], [1000, 1.0, 0.0, -0.02],
                  [800, 0.5, 0.2, 0.0], [1100, -1.5, -0.1, 0.03], [1200, 2.5, 0.4, -0.04]])
    t = np.asarray(t_s, dtype=float)[:, None]
    value = c[:, 0] + c[:, 1] * t + c[:, 2] * t**2 + c[:, 3] * t**3
    rate = c[:, 1] + 2 * c[:, 2] * t + 3 * c[:, 3] * t**2
    return value, rate


def cubic_setpoints(n=41, step_s=0.25):
    t_s = np.arange(n) * step_s
    length, velocity = cubic(t_s)
    return Setpoints(T0 + np.rint(t_s * 1e9).astype(np.int64), length, velocity)


# -- the timeline ----------------------------------------------------------------------------------

def test_timeline_maps_and_inverts():
    timeline = Timeline(T0, T0 + 123_456_789, 20.0)
    plan = T0 + np.array([0, 1, 19, 20, 1_000_000_000, 76_000_000_000], dtype=np.int64)
    run = timeline.map_ns(plan)
    assert run.tolist() == [T0 + 123_456_789 + round(int(p - T0) / 20) for p in plan]
    assert [timeline.map_ns(int(p)) for p in plan] == run.tolist()  # scalars as arrays
    assert np.abs(timeline.plan_ns(run) - plan).max() <= 10  # to speed / 2 ns
    assert timeline.shift_ns == 123_456_789 and not timeline.identity
    same = Timeline(T0, T0)
    assert same.identity and same.map_ns(plan).tolist() == plan.tolist() and same.plan_ns(T0 + 5) == T0 + 5
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ConfigError, match="--speed: must be > 0"):
            Timeline(T0, T0, bad)


def test_timeline_of_a_recording():
    record = {"track": {"plan_start_ns": str(T0), "run_start_ns": str(T0 + 5), "speed": "2.5"}}
    assert Timeline.of_recording(record) == Timeline(T0, T0 + 5, 2.5)
    assert Timeline.of_recording({"tracker": {}}) is None
    from tracker.exceptions import RecordingError

    with pytest.raises(RecordingError, match="damaged"):
        Timeline.of_recording({"track": {"plan_start_ns": "x", "run_start_ns": "1", "speed": "1"}})


def test_timeline_of_a_recording_cut_short_is_its_start_record():
    start = {"plan_start_ns": "100", "run_start_ns": "5000", "speed": "20.0", "source": "plan"}
    assert Timeline.of_recording({"track.start": start}) == Timeline(100, 5000, 20.0)
    assert Timeline.of_recording({"track.start": start, "track": dict(start, speed="2.0")}).speed == 2.0  # the final


def test_run_setpoints_compress_time_and_scale_velocities():
    sp = cubic_setpoints()
    timeline = Timeline(int(sp.time_ns[0]), int(sp.time_ns[0]) + 10**9, 4.0)
    sent = run_setpoints(sp, timeline)
    assert sent.time_ns.tolist() == timeline.map_ns(sp.time_ns).tolist()
    assert np.array_equal(sent.length_mm, sp.length_mm)
    assert np.allclose(sent.velocity_mm_s, 4.0 * sp.velocity_mm_s)
    # the compressed curve is the plan's curve at compressed times: its derivative is K times the plan's
    from tracker.live.actuators import hermite_length_mm

    q = sent.time_ns[0] + np.array([1, 333_333_333, 2_400_000_001])
    plan_q = timeline.plan_ns(q)
    assert np.allclose(hermite_length_mm(q, sent.time_ns, sent.length_mm, sent.velocity_mm_s),
                       cubic((plan_q - T0) / 1e9)[0], atol=1e-6)
    with pytest.raises(ConfigError, match="fall on the same nanosecond"):
        run_setpoints(sp, Timeline(int(sp.time_ns[0]), int(sp.time_ns[0]), 1e9))


def test_source_rechecks_the_setpoints_whatever_their_flags():
    """Source.violations is the re-check before motion (tracker.plan.recheck): from the setpoints alone."""
    from tracker.hexapod.attitude import rotation_matrix
    from tracker.hexapod.geometry import PlatformGeometry
    from tracker.hexapod.kinematics import leg_lengths_m
    from tracker.hexapod.limits import Limits
    from tracker.hexapod.platform import Hexapod

    geometry = PlatformGeometry(0.4829, np.radians(43.32), 0.5883, np.radians(4.974), (0.0, 0.0, 0.9775))
    hexapod = Hexapod(geometry=geometry, limits=Limits(beta_max_rad=np.radians(75.0)))  # the designed platform
    t_s = np.arange(5) * 0.25
    pose = np.broadcast_to(geometry.home_position_m, (5, 3)), rotation_matrix(0.1 * t_s, 0.2 + 0.01 * t_s, "tilt")
    length = leg_lengths_m(*pose, geometry) * 1e3
    step = 1e-5
    velocity = (leg_lengths_m(pose[0], rotation_matrix(0.1 * (t_s + step), 0.2 + 0.01 * (t_s + step), "tilt"), geometry)
                - leg_lengths_m(pose[0], rotation_matrix(0.1 * (t_s - step), 0.2 + 0.01 * (t_s - step), "tilt"),
                                geometry)) * 1e3 / (2 * step)
    sp = Setpoints(T0 + np.rint(t_s * 1e9).astype(np.int64), length, velocity)
    said_bad = Source(sp, np.zeros((5, 6), dtype=bool), np.full(5, 1 | 2))  # flags that say everything is wrong
    assert said_bad.recorded_violations() == 5 and said_bad.violations(hexapod).count == 0
    length = length.copy()
    length[2, 4] += 300.0
    raised = Source(Setpoints(sp.time_ns, length, velocity), np.ones((5, 6), dtype=bool), np.zeros(5, dtype=np.int64))
    check = raised.violations(hexapod, forced=True)
    assert raised.recorded_violations() == 0 and check.count == 2 and check.mechanical.tolist() == [0, 1, 1, 0, 0]
    assert check.first.startswith("SPEED leg 5 at 2027-01-15T08:00:00.") and "(setpoint 1)" in check.first
    sunny = Source(sp, np.ones((5, 6), dtype=bool), np.zeros(5, dtype=np.int64), sun=np.array([0, 0, 1, 0, 0], bool))
    assert sunny.violations(hexapod).count == 1 and sunny.violations(hexapod, forced=True).count == 0


# -- the recorder ----------------------------------------------------------------------------------

def feed(recorder, sp):
    """A run as the streaming client reports it: two batches, statuses through IDLE, RUNNING, DONE, events."""
    recorder.on_event("info", "connected to fake")
    recorder.on_status(T0 - 10**9 + 5, Status("IDLE", T0 - 10**9, 0, [975.0] * 6))
    recorder.on_sent(T0 - 900_000_000, 0, 20)
    recorder.on_sent(T0 + 2_000_000_000, 20, len(sp))
    times = T0 + np.array([123_000_000, 4_321_000_000, 7_777_000_000])
    actual = cubic((times - T0) / 1e9)[0] - 0.25
    recorder.on_status(T0 - 10**8, Status("ARMED", T0 - 10**8, 20, [975.0] * 6))
    for t, a in zip(times, actual):
        recorder.on_status(int(t) + 7, Status("RUNNING", int(t), 3, a.tolist()))
    recorder.on_status(T0 + 10**10 + 7, Status("DONE", T0 + 10**10, 0, cubic([10.0])[0][0].tolist()))
    recorder.on_event("error", "something refused")
    return times


def test_recorder_channels_say_what_was_sent_and_received():
    import jsonschema

    sp = cubic_setpoints()
    recorder = Recorder(sp, speed=4.0)
    times = feed(recorder, sp)
    channels = {c.topic: c for c in recorder.channels()}
    assert list(channels) == ["/controller/setpoints", "/controller/status", "/controller/tracking_error",
                              "/controller/events"]
    decoded = {}
    for topic, channel in channels.items():
        schema = json.loads(channel.schema)
        fast = channel.encode(0, len(channel.times), False)
        fast = [row.tobytes() for row in fast] if isinstance(fast, np.ndarray) else fast
        plain = channel.encode(0, len(channel.times), True)
        messages = [json.loads(p) for p in plain]
        assert [json.loads(p) for p in fast] == messages  # the fixed layout reads back as the plain route
        for message in messages:
            jsonschema.validate(message, schema)
        decoded[topic] = list(zip(channel.times.tolist(), messages))
        assert channel.schema_name == SCHEMAS[topic][0]

    setpoints = decoded["/controller/setpoints"]
    assert [m["index"] for _, m in setpoints] == list(range(len(sp)))
    assert [m["batch"] for _, m in setpoints] == [1] * 20 + [2] * (len(sp) - 20)
    assert [m["start_ns"] + round(m["t_s"] * 1e9) for _, m in setpoints] == sp.time_ns.tolist()  # to the ns
    assert [t for t, _ in setpoints] == [T0 - 900_000_000] * 20 + [T0 + 2_000_000_000] * (len(sp) - 20)
    assert all(m["speed"] == 4.0 for _, m in setpoints)
    assert setpoints[25][1]["lead_s"] == pytest.approx((sp.time_ns[25] - (T0 + 2e9)) / 1e9, abs=1e-6)

    statuses = decoded["/controller/status"]
    assert [m["state"] for _, m in statuses] == ["IDLE", "ARMED", "RUNNING", "RUNNING", "RUNNING", "DONE"]
    assert [t for t, _ in statuses] == [m["time_ns"] for _, m in statuses]
    assert statuses[2][1]["received_ns"] == times[0] + 7 and statuses[0][1]["t_s"] == -1.0

    tracking = decoded["/controller/tracking_error"]
    assert [t for t, _ in tracking] == times.tolist() + [T0 + 10**10]  # RUNNING and DONE only
    for _, row in tracking[:3]:  # the Hermite curve through samples of a cubic is the cubic: error = 0.25
        assert row["commanded_mm"] == pytest.approx(cubic([row["t_s"]])[0][0].tolist(), abs=1e-4)
        assert row["error_mm"] == pytest.approx([0.25] * 6, abs=1.5e-4)
        assert row["max_abs_error_mm"] == pytest.approx(0.25, abs=1.5e-4)
    assert tracking[3][1]["error_mm"] == pytest.approx([0.0] * 6, abs=1e-4)  # DONE: holding the last setpoint

    events = decoded["/controller/events"]
    assert [(m["level"], m["message"]) for _, m in events] == [(2, "connected to fake"), (4, "something refused")]

    summary = recorder.tracking_summary()
    assert summary["statuses"] == 4 and summary["max_abs_error_mm"] == pytest.approx(0.25, abs=1e-9)
    assert summary["rms_error_per_leg_mm"] == pytest.approx([0.25 * np.sqrt(3 / 4)] * 6, abs=1e-4)


def test_recorder_without_replies():
    recorder = Recorder(cubic_setpoints(3))
    assert recorder.tracking_summary() is None
    assert [len(c.times) for c in recorder.channels()] == [0, 0, 0, 0]


class FakeView:
    def __init__(self):
        self.channels, self.published, self.subscribed = {}, [], True
        self.lock = threading.Lock()

    def add_channel(self, topic, schema_name, schema):
        self.channels[len(self.channels) + 1] = (topic, schema_name, schema)
        return len(self.channels)

    def has_subscribers(self, channel_id):
        return self.subscribed

    def publish(self, channel_id, log_time_ns, payload):
        with self.lock:
            self.published.append((self.channels[channel_id][0], log_time_ns, payload))


def test_live_publication_plays_the_plan_on_the_clock_and_the_replies_as_they_come():
    view = FakeView()
    now = [T0]
    messages = [(T0 - 5, "/a", b"past"), (T0 + 100, "/a", b"soon"), (T0 + 200, "/b", b"later"),
                (T0 + 10**15, "/a", b"never")]
    live = LivePublication(view, [("/a", "A", "{}"), ("/b", "B", "{}")], iter(messages), clock_ns=lambda: now[0])
    assert [c[0] for c in view.channels.values()] == ["/a", "/b", "/controller/setpoints", "/controller/status",
                                                      "/controller/tracking_error", "/controller/events"]
    live.start()
    try:
        import time

        deadline = time.monotonic() + 5
        while len(view.published) < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.05)
        assert [p[2] for p in view.published] == [b"past"]  # the rest is not due yet
        now[0] = T0 + 250
        deadline = time.monotonic() + 5
        while len(view.published) < 3 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert [(t, ts, p) for t, ts, p in view.published] == [("/a", T0 - 5, b"past"), ("/a", T0 + 100, b"soon"),
                                                               ("/b", T0 + 200, b"later")]
        recorder = Recorder(cubic_setpoints(), live=live)
        recorder.on_status(T0 + 1, Status("RUNNING", T0 + 1, 0, cubic([0.0])[0][0].tolist()))
        recorder.on_sent(T0 + 2, 0, 2)
        topics = [t for t, _, _ in view.published[3:]]
        assert topics == ["/controller/status", "/controller/tracking_error", "/controller/setpoints",
                          "/controller/setpoints"]
        first = json.loads(view.published[5][2])
        assert (first["index"], first["batch"], first["start_ns"]) == (0, 1, T0)
    finally:
        live.close()
    assert not live._thread.is_alive()


# -- retiming recordings ---------------------------------------------------------------------------

def test_retime_stamps_maps_timestamps_only():
    double = lambda ns: 2 * ns  # noqa: E731
    assert retime_stamps(b'{"a": 1}', double) == b'{"a": 1}'
    nested = {"transforms": [{"timestamp": {"sec": 3, "nsec": 600_000_000}, "x": [1, 2]},
                             {"timestamp": {"sec": 4, "nsec": 0}}],
              "lifetime": {"sec": 1, "nsec": 0}, "entities": [{"timestamp": {"sec": 0, "nsec": 7}}]}
    out = json.loads(retime_stamps(json.dumps(nested).encode(), double))
    assert [t["timestamp"] for t in out["transforms"]] == [{"sec": 7, "nsec": 200_000_000}, {"sec": 8, "nsec": 0}]
    assert out["lifetime"] == {"sec": 1, "nsec": 0} and out["entities"][0]["timestamp"] == {"sec": 0, "nsec": 14}
    # compact separators, keys in another order, a "timestamp" that is not a stamp, one inside a string
    compact = json.dumps(nested, separators=(",", ":")).encode()
    assert json.loads(retime_stamps(compact, double)) == out
    reordered = b'{"timestamp": {"nsec": 5, "sec": 1}, "text": "\\"timestamp\\": {\\"sec\\": 1, \\"nsec\\": 2}"}'
    result = json.loads(retime_stamps(reordered, double))
    assert result["timestamp"] == {"sec": 2, "nsec": 10} and result["text"] == '"timestamp": {"sec": 1, "nsec": 2}'
    odd = json.loads(retime_stamps(b'{"timestamp": "noon", "t": {"timestamp": {"sec": 1, "nsec": 1}}}', double))
    assert odd == {"timestamp": "noon", "t": {"timestamp": {"sec": 2, "nsec": 2}}}


def test_channel_messages_are_in_time_order_and_retimed():
    def channel(topic, schema, times):
        times = np.array(times, dtype=np.int64)
        payloads = [json.dumps({"timestamp": {"sec": int(t // 10**9), "nsec": int(t % 10**9)}}).encode()
                    for t in times]
        return Channel(topic, schema, b"{}", times, lambda lo, hi, plain: payloads[lo:hi], "")

    channels = [channel("/a", "tracker.A", [0, 3 * 10**9, 5 * 10**9]),
                channel("/b", "foxglove.Log", [10**9, 2500 * 10**6])]
    shift = lambda ns: ns + 7  # noqa: E731
    retimed = [retimed_channel(c, shift) for c in channels]
    out = list(channel_messages(retimed))
    assert [(t, topic) for t, topic, _ in out] == [(7, "/a"), (10**9 + 7, "/b"), (2500 * 10**6 + 7, "/b"),
                                                  (3 * 10**9 + 7, "/a"), (5 * 10**9 + 7, "/a")]
    stamps = {topic: [json.loads(p)["timestamp"]["nsec"] for _, tp, p in out if tp == topic] for topic in ("/a", "/b")}
    assert stamps == {"/a": [0, 0, 0], "/b": [7, 500_000_007]}  # only Foxglove schemas' stamps are mapped


def overlapping_recording(path):
    """A recording whose chunks overlap in time (tiny chunks, channels written one after the other)."""
    from mcap.writer import Writer

    with open(path, "wb") as f:
        writer = Writer(f, chunk_size=200)
        writer.start()
        log = writer.register_channel("/events", "json", writer.register_schema("foxglove.Log", "jsonschema", b"{}"))
        raw = writer.register_channel("/raw", "json", writer.register_schema("other.Raw", "jsonschema", b"{}"))
        old = writer.register_channel("/controller/status", "json", writer.register_schema("x", "jsonschema", b"{}"))
        for i in range(40):
            ns = T0 + i * 10**8
            writer.add_message(log, ns, json.dumps({"timestamp": {"sec": ns // 10**9, "nsec": ns % 10**9},
                                                    "message": f"m{i}"}).encode(), ns)
        for i in range(40):
            ns = T0 + i * 10**8 + 5
            writer.add_message(raw, ns, json.dumps({"i": i, "timestamp": 1}).encode(), ns)
            writer.add_message(old, ns, b"{}", ns)
        writer.add_metadata("track", {"speed": "20"})
        writer.add_metadata("inputs", {"a": "b"})
        writer.add_attachment(T0, T0, "config.toml", "application/toml", b"x = 1\n")
        writer.finish()
    return path


def test_a_recording_with_overlapping_chunks_is_replayed_in_order(tmp_path):
    from mcap.reader import make_reader

    source = overlapping_recording(tmp_path / "src.mcap")
    timeline = Timeline(T0, T0 + 10**12, 2.0)
    messages = list(recording_messages(source, timeline.map_ns, skip_topics=("/controller/status",)))
    assert len(messages) == 80
    times = [t for t, _, _ in messages]
    assert times == sorted(times)
    events = [json.loads(p) for _, topic, p in messages if topic == "/events"]
    assert [e["message"] for e in events] == [f"m{i}" for i in range(40)]
    for (t, topic, payload) in messages:
        if topic == "/events":
            stamp = json.loads(payload)["timestamp"]
            assert stamp["sec"] * 10**9 + stamp["nsec"] == t
        else:
            assert json.loads(payload)["timestamp"] == 1  # not a Foxglove schema: the bytes as they were

    extra = Recorder(cubic_setpoints(3)).channels()
    out = tmp_path / "out.mcap"
    counts = write_replay(source, out, timeline.map_ns, extra, {"track": {"speed": "2.0"}})
    assert counts == {"/events": 40, "/raw": 40, "/controller/setpoints": 0, "/controller/status": 0,
                      "/controller/tracking_error": 0, "/controller/events": 0}
    with open(out, "rb") as f:
        reader = make_reader(f)
        got = [(c.topic, m.log_time) for _, c, m in reader.iter_messages(log_time_order=True)]
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = list(reader.iter_attachments())
        chunks = sorted((c.message_start_time, c.message_end_time) for c in reader.get_summary().chunk_indexes)
    assert got == [(topic, t) for t, topic, _ in messages]
    assert metadata == {"source.track": {"speed": "20"}, "inputs": {"a": "b"}, "track": {"speed": "2.0"}}
    assert [(a.name, a.log_time) for a in attachments] == [("config.toml", T0 + 10**12)]
    assert all(a[1] < b[0] for a, b in zip(chunks, chunks[1:]))  # the replayed chunks do not overlap


def test_retime_stamps_many_is_retime_stamps_of_each():
    from tracker.record.replay import retime_stamps_many

    shift = lambda ns: ns + 1_500_000_000  # noqa: E731
    payloads = [b'{"timestamp": {"sec": 1, "nsec": 5}, "a": [{"timestamp": {"sec": 2, "nsec": 999999999}}]}',
                b'{"x": 1}',
                b'{"timestamp": {"nsec": 5, "sec": 1}}',  # another order: decoded and walked
                b'{"timestamp":{"sec":3,"nsec":0},"lifetime":{"sec":1,"nsec":0}}',
                np.frombuffer(b'{"timestamp": {"sec": 7, "nsec": 7}}', np.uint8)]
    assert retime_stamps_many(payloads, shift) == [retime_stamps(bytes(p), shift) for p in payloads]
    assert json.loads(retime_stamps_many(payloads, shift)[0])["a"][0]["timestamp"] == {"sec": 4, "nsec": 499999999}
    assert retime_stamps_many([], shift) == []
