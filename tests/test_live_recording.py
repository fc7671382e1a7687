"""The live recording (tracker.record.livewriter) read back by mcap's own readers: order, flushes, what a cut
file holds, the .partial file, and the run's horizon (tracker.live.session.Recorder)."""

import json
import os
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.records import Message, Metadata
from mcap.stream_reader import StreamReader
import numpy as np
import pytest

from tracker.exceptions import OutputError
from tracker.live.protocol import Setpoints, Status
from tracker.live.session import HOLD_S, MAX_HOLD_S, Recorder
from tracker.record.channels import Channel
from tracker.record.livewriter import PARTIAL_SUFFIX, ChannelCursor, LiveRecording

S = 1_000_000_000
T0 = 1_900_000_000 * S


def planned_channel(n=50, step_ns=S // 10, topic="/plan"):
    """A channel known in advance: n messages ``{"i": k}`` every step_ns from T0 (fixed-length rows)."""
    times = T0 + np.arange(n, dtype=np.int64) * step_ns

    def encode(lo, hi, plain):
        rows = [json.dumps({"i": k}).encode().ljust(16) for k in range(lo, hi)]
        return rows if plain else np.frombuffer(b"".join(rows), np.uint8).reshape(hi - lo, 16)

    return Channel(topic, "test.Plan", b"{}", times, encode, "per sample")


class Incoming:
    """What a run hands the recording: messages as they arrive, and its horizon."""

    def __init__(self):
        self.pending, self.horizon_ns = [], T0

    def add(self, times_ns, topic="/live"):
        self.pending.append((topic, np.asarray(times_ns, dtype=np.int64),
                             [json.dumps({"t": int(t)}).encode() for t in times_ns]))

    def take(self):
        groups, self.pending = self.pending, []
        return groups, self.horizon_ns


def open_recording(path, planned=None, **options):
    recording = LiveRecording(path, **options)
    ids = {}
    for topic in ("/plan", "/live"):
        ids[topic] = recording.register_channel(topic, "json", recording.register_schema(f"test{topic}", "jsonschema",
                                                                                          b"{}"))
    recording.add_metadata("run", {"k": "v"})
    if planned is not None:
        recording.add_cursor(ChannelCursor(planned, ids["/plan"], 2 * S))
    incoming = Incoming()
    recording.follow(incoming.take)
    return recording, incoming


def stream_records(path):
    """Every record mcap's stream reader gives in file order (CRCs checked), and how it ended."""
    records = []
    try:
        for record in StreamReader(open(path, "rb"), skip_magic=False, validate_crcs=True).records:
            records.append(record)
    except EndOfFile:
        return records, "cut"
    return records, "whole"


def messages_in_order(records):
    return [(r.channel_id, r.log_time, r.data) for r in records if isinstance(r, Message)]


def test_messages_of_both_kinds_are_written_in_log_time_order_as_the_horizon_moves(tmp_path):
    path = tmp_path / "run.mcap"
    planned = planned_channel()  # T0 .. T0 + 4.9 s
    recording, incoming = open_recording(path, planned, block_ns=2 * S)  # flushed by hand here (no thread)
    incoming.add([T0 + S // 2, T0 + 3 * S])  # one due at the first flush, one held for later
    incoming.horizon_ns = T0 + S
    recording.flush()
    records, ending = stream_records(Path(str(path) + PARTIAL_SUFFIX))
    assert ending == "cut" and not path.exists()  # no summary yet; the target does not exist until the end
    assert [t for _, t, _ in messages_in_order(records)] == sorted(
        [T0 + k * S // 10 for k in range(10)] + [T0 + S // 2])
    assert [r.name for r in records if isinstance(r, Metadata)] == ["run"]

    incoming.add([T0 + S // 4])  # after T0 + 0.9 s was written: late, written at the latest time written
    incoming.horizon_ns = T0 + 4 * S
    recording.flush()
    counts = recording.close({"end": {"late": str(recording.late)}})
    assert counts == {"/plan": 50, "/live": 3}
    assert recording.late == 1 and not Path(str(path) + PARTIAL_SUFFIX).exists()
    records, ending = stream_records(path)
    assert ending == "whole"
    written = messages_in_order(records)
    times = [t for _, t, _ in written]
    assert times == sorted(times) and len(written) == 53  # the whole data section in log-time order
    live = [(t, json.loads(d)["t"]) for c, t, d in written if c == 2]
    assert live == [(T0 + S // 2, T0 + S // 2), (T0 + 9 * S // 10, T0 + S // 4), (T0 + 3 * S, T0 + 3 * S)]
    plan = [(t, json.loads(d)["i"]) for c, t, d in written if c == 1]
    assert plan == [(int(t), k) for k, t in enumerate(planned.times)]
    with open(path, "rb") as f:  # and the indexed reader agrees, summary and all
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 53
        chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        assert all(a.message_end_time <= b.message_start_time for a, b in zip(chunks, chunks[1:]))
        assert all(c.message_end_time - c.message_start_time < 2 * S for c in chunks)  # block_ns
        assert {m.name: dict(m.metadata) for m in reader.iter_metadata()} == {"run": {"k": "v"},
                                                                              "end": {"late": "1"}}


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.lists(st.integers(0, 60), max_size=6), st.integers(0, 30)), min_size=1, max_size=8))
def test_any_arrival_order_gives_every_message_once_in_order(tmp_path_factory, arrivals):
    """Messages arrive in any order against a moving horizon: each is written once, the file in log-time order,
    and a message is late exactly when a later one was already written."""
    path = tmp_path_factory.mktemp("property") / "run.mcap"
    planned = planned_channel(30, S // 2)
    recording, incoming = open_recording(path, planned, block_ns=3 * S)
    horizon_ns, late, floor, arrived = T0, 0, None, []
    for offsets, advance in arrivals:
        times = [T0 + offset * S // 4 for offset in offsets]
        late += sum(floor is not None and t < floor for t in times)
        arrived += times
        incoming.add(times)
        horizon_ns += advance * S // 4
        incoming.horizon_ns = horizon_ns
        recording.flush()
        due = [t for t in planned.times.tolist() + arrived if t < horizon_ns]  # the latest time written
        floor = max([floor or 0] + due) if due else floor
    recording.close()
    records, ending = stream_records(path)
    written = messages_in_order(records)
    times = [t for _, t, _ in written]
    assert ending == "whole" and times == sorted(times)
    assert len(written) == 30 + sum(len(o) for o, _ in arrivals)
    assert recording.late == late


def test_the_flushing_thread_writes_the_file_as_the_run_goes(tmp_path):
    path = tmp_path / "run.mcap"
    recording, incoming = open_recording(path, block_ns=S, flush_s=0.02)
    recording.start()
    try:
        incoming.add([T0 + 1, T0 + 2])
        incoming.horizon_ns = T0 + S
        partial = Path(str(path) + PARTIAL_SUFFIX)
        for _ in range(500):  # a guard only: the thread flushes every 20 ms
            if len(messages_in_order(stream_records(partial)[0])) == 2:
                break
            import time

            time.sleep(0.01)
        assert [t for _, t, _ in messages_in_order(stream_records(partial)[0])] == [T0 + 1, T0 + 2]
    finally:
        recording.close()
    assert path.exists() and stream_records(path)[1] == "whole"


def test_an_existing_target_stays_until_the_end_and_a_partial_is_never_overwritten(tmp_path):
    path = tmp_path / "run.mcap"
    path.write_bytes(b"the previous run")
    recording, incoming = open_recording(path)
    incoming.add([T0])
    incoming.horizon_ns = T0 + S
    recording.flush()
    assert path.read_bytes() == b"the previous run"
    partial = Path(str(path) + PARTIAL_SUFFIX)
    before = partial.read_bytes()
    with pytest.raises(OutputError, match=r"run.mcap.partial exists, the recording of a run that was cut short\? "
                                          r"Recover it \(mcap recover .*run.mcap.partial -o FILE\)"):
        LiveRecording(path)
    assert partial.read_bytes() == before
    recording.close()
    assert stream_records(path)[1] == "whole" and not partial.exists()


def test_discard_removes_the_partial_and_leaves_the_target(tmp_path):
    path = tmp_path / "run.mcap"
    path.write_bytes(b"kept")
    recording, _ = open_recording(path)
    recording.discard()
    assert path.read_bytes() == b"kept" and os.listdir(tmp_path) == ["run.mcap"]


def test_a_full_device_is_one_clear_error(tmp_path):
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    with pytest.raises(OutputError, match="/dev/full: cannot write: No space left on device"):
        LiveRecording("/dev/full")


def test_a_fifo_is_written_through_and_readable_as_it_goes(tmp_path):
    """A named pipe: no .partial, the stream reader on the other end gets each flush."""
    import threading

    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)
    got = []

    def read():
        with open(fifo, "rb") as f:
            got.extend(r for r in StreamReader(f, skip_magic=False, validate_crcs=True).records)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    recording, incoming = open_recording(fifo)
    assert recording.partial is None
    incoming.add([T0, T0 + S])
    incoming.horizon_ns = T0 + 2 * S
    recording.flush()
    recording.close()
    reader.join(10)
    assert [t for _, t, _ in messages_in_order(got)] == [T0, T0 + S]
    assert os.listdir(tmp_path) == ["pipe.mcap"]


# -- the run's horizon -----------------------------------------------------------------------------

def test_the_horizon_holds_back_for_late_stamps_an_outstanding_batch_and_never_too_far():
    now = [T0]
    sp = Setpoints(T0 + np.arange(4, dtype=np.int64) * S, np.full((4, 6), 1000.0), np.zeros((4, 6)))
    recorder = Recorder(sp, clock_ns=lambda: now[0])
    hold = int(HOLD_S * S)
    assert recorder.horizon_ns() == T0 - hold
    recorder.on_status(T0, Status("IDLE", T0 - S // 2, 0, [1000.0] * 6))  # the controller's stamp 0.5 s behind
    assert recorder.horizon_ns() == T0 - hold - S // 2
    recorder.on_sending(T0 - 2 * S)  # a batch sent 2 s ago, its reply outstanding: its messages will be then
    assert recorder.horizon_ns() == T0 - 2 * S
    now[0] = T0 + 10 * S
    assert recorder.horizon_ns() == T0 + 10 * S - int(MAX_HOLD_S * S)  # but never more than MAX_HOLD_S behind
    recorder.on_sent(T0 - 2 * S, 0, 2)
    recorder.on_sending(None)
    groups, horizon_ns = recorder.take()
    assert horizon_ns == T0 + 10 * S - hold - S // 2
    assert {topic: len(times) for topic, times, _ in groups} == {"/controller/setpoints": 2,
                                                                 "/controller/status": 1}
    assert recorder.take()[0] == []  # each message is given once
