"""A recording written while a live run goes on (``tracker track``): crash-safe, in log-time order.

A run knows its plan's channels before it starts and learns the controller's as it goes.
:class:`LiveRecording` writes both into one MCAP file as they become final, with the chunk encoding
of :class:`~tracker.record.bulkwriter.BulkWriter`:

- at the start: the header, every schema and channel, the metadata known then and the attachments;
- every ``flush_s`` (:data:`FLUSH_S`, 1 s) of this computer's clock, on a thread of its own: every
  message of every channel whose log time is before the *horizon* (the earliest log time a message
  not yet received can still have; the run says, see
  :meth:`tracker.live.session.Recorder.horizon_ns`), as chunks of at most ``block_ns`` of log time,
  then the file is flushed to disk (``fsync``). So the data section is in log-time order across
  channels, chunk after chunk, as the bulk writer's always is;
- a message that arrives after a later one was written (a controller whose clock jumps back) is
  written at the latest log time already written, and counted (:attr:`LiveRecording.late`);
- at :meth:`LiveRecording.close`: the rest (the plan's messages after the run, for one cut short),
  the final metadata records, the data-section CRC, the summary and the footer; then the file is
  renamed onto its target.

Why every second: a chunk a second is about the smallest that still compresses well (a 50 Hz plan
at real time is ~100 kB of JSON a second), and with the run's hold of a second the file is at most
~2 s behind the run: what a SIGKILL, an OOM kill or a power cut can cost.

Until :meth:`LiveRecording.close` the file is ``<target>.partial`` beside the target (the target,
if it exists, is left as it is until the rename). Cut short, that file is an MCAP file without its
summary and footer: ``mcap.stream_reader`` reads it record by record up to the last whole chunk,
and ``mcap recover <target>.partial -o <target>`` (the mcap CLI) rewrites it whole. A
``.partial`` left by an earlier run is never overwritten: starting then is an
:class:`~tracker.exceptions.OutputError` that says so. A device or a FIFO is written through.
"""

import os
from pathlib import Path
import stat
import threading
import time

import numpy as np

from tracker import __version__
from tracker.exceptions import OutputError
from tracker.files import check_output
from tracker.record.bulkwriter import BulkWriter
from tracker.record.writer import safe_metadata

FLUSH_S = 1.0
PARTIAL_SUFFIX = ".partial"


class ChannelCursor:
    """The messages of a :class:`~tracker.record.channels.Channel` (known in advance), taken in time order.

    They are encoded ``block_ns`` of log time at a time, as :func:`~tracker.record.writer.write_plan`
    encodes them, and handed out from that block as the flushes ask: a plan channel's encoding has a
    cost per call (the line of sight of a block: ~57 ms), so one call per flush, at a flush a second,
    made a 10 Hz recording 40 % dearer (``benchmarks/bench_track.py``).
    """

    def __init__(self, channel, channel_id, block_ns):
        self.channel, self.channel_id, self.block_ns, self.next = channel, channel_id, int(block_ns), 0
        self._block, self._block_lo, self._block_hi = None, 0, 0  # encoded messages [lo, hi)

    def next_time(self):
        """The log time of the next message not taken, or None."""
        return int(self.channel.times[self.next]) if self.next < len(self.channel.times) else None

    def _encode(self):
        times = self.channel.times
        self._block_lo = self.next
        self._block_hi = max(self.next + 1, int(np.searchsorted(times, int(times[self.next]) + self.block_ns)))
        self._block = self.channel.encode(self._block_lo, self._block_hi, False)

    def take(self, until_ns):
        """Return ``[(channel_id, times, payloads)]`` of the messages before ``until_ns`` not yet taken."""
        times = self.channel.times
        hi = int(np.searchsorted(times, until_ns))
        out = []
        while self.next < hi:
            if self.next >= self._block_hi:  # encode the next block
                self._encode()
            stop = min(hi, self._block_hi)
            out.append((self.channel_id, times[self.next:stop],
                        self._block[self.next - self._block_lo:stop - self._block_lo]))
            self.next = stop
        if self.next >= self._block_hi:
            self._block = None  # all handed out
        return out


def _rows(payloads):
    """Payloads as a list of bytes (an ``(n, length)`` array's rows, or the list itself)."""
    if isinstance(payloads, np.ndarray):
        return payloads.view(f"V{payloads.shape[1]}").ravel().tolist() if len(payloads) else []
    return list(payloads)


def _cut(times, payloads, at):
    """Split a group at index ``at``: ``(head, tail)``, each ``(times, payloads)``."""
    return (times[:at], payloads[:at]), (times[at:], payloads[at:])


def _merged(block):
    """``block`` (groups, several per channel possibly) as one group per channel, each in log-time order."""
    by_channel = {}
    for channel_id, times, payloads in block:
        by_channel.setdefault(channel_id, []).append((np.asarray(times, dtype=np.int64), payloads))
    out = []
    for channel_id, groups in by_channel.items():
        if len(groups) == 1:
            times, payloads = groups[0]
        else:
            times = np.concatenate([t for t, _ in groups])
            arrays = [p for _, p in groups]
            if all(isinstance(p, np.ndarray) for p in arrays) and len({p.shape[1] for p in arrays}) == 1:
                payloads = np.concatenate(arrays)
            else:
                payloads = [row for p in arrays for row in _rows(p)]
        if len(times) > 1 and (np.diff(times) < 0).any():
            order = np.argsort(times, kind="stable")
            times = times[order]
            payloads = payloads[order] if isinstance(payloads, np.ndarray) else [payloads[i] for i in order.tolist()]
        out.append((channel_id, times, payloads))
    return out


def _open(target, inputs):
    """Return ``(file, partial path or None)``: ``<target>.partial`` created anew, or a device or FIFO as it is."""
    check_output(target, inputs)
    real = Path(os.path.realpath(target))
    try:
        mode = os.stat(real).st_mode
    except OSError:
        mode = 0
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) or stat.S_ISFIFO(mode) or stat.S_ISSOCK(mode):
        try:
            return open(real, "wb"), None
        except OSError as exc:
            raise OutputError(f"{target}: cannot write: {exc.strerror or exc}") from None
    partial = real.with_name(real.name + PARTIAL_SUFFIX)
    try:
        handle = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except FileExistsError:
        raise OutputError(f"{target}: {partial} exists, the recording of a run that was cut short? Recover it "
                          f"(mcap recover {partial} -o FILE) or move it away, then start again") from None
    except OSError as exc:
        raise OutputError(f"{target}: cannot write {partial}: {exc.strerror or exc}") from None
    return os.fdopen(handle, "wb"), partial


def _sync_folder(folder):
    try:
        handle = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(handle)
    except OSError:
        pass  # a folder some file systems cannot sync: the rename is done all the same
    finally:
        os.close(handle)


class LiveRecording:
    """An MCAP file at ``target`` written as a run goes on (see the module docstring).

    Before :meth:`start`: register schemas and channels, add metadata and attachments (the
    :class:`~tracker.record.bulkwriter.BulkWriter` calls), the channels known in advance
    (:meth:`add_cursor`: anything with ``next_time()`` and ``take(until_ns)``) and the source of the
    others (:meth:`follow`). Then :meth:`start`, and :meth:`close` (or :meth:`discard` if the run
    never began). Errors of the output are :class:`~tracker.exceptions.OutputError` naming the
    target; one on the flushing thread is raised by :meth:`close`.
    """

    def __init__(self, target, inputs=(), *, block_ns=60 * 10**9, flush_s=FLUSH_S, profile=""):
        if not (flush_s > 0 and block_ns > 0):
            raise ValueError(f"flush_s and block_ns must be > 0, got {flush_s}, {block_ns}")
        self.target, self.flush_s, self.block_ns = str(target), float(flush_s), int(block_ns)
        self._file, self.partial = _open(target, inputs)
        self._topics, self.counts = {}, {}  # channel id -> topic; topic -> messages written
        self.ids = {}  # topic -> channel id (the first channel of that topic)
        self._cursors, self._held, self._incoming, self._closers = [], [], None, []
        self._floor = None  # the latest log time written: nothing may come before it
        self.late = 0  # messages written at _floor, after their own log time
        self.chunks = 0
        self.error = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None
        self._writer = BulkWriter(self._file)
        self._guard(lambda: self._writer.start(profile, f"tracker {__version__}"))
        self._guard(self._file.flush)  # a full disk or a device that takes nothing: now, before any run

    def _guard(self, step):
        try:
            return step()
        except OSError as exc:
            self.discard()
            raise OutputError(f"{self.target}: cannot write: {exc.strerror or exc}") from None

    # -- before the run --------------------------------------------------------------------------

    def register_schema(self, name, encoding, data):
        return self._guard(lambda: self._writer.register_schema(name, encoding, data))

    def register_channel(self, topic, message_encoding, schema_id, metadata=None):
        channel_id = self._guard(lambda: self._writer.register_channel(topic, message_encoding, schema_id, metadata))
        self._topics[channel_id] = topic
        self.ids.setdefault(topic, channel_id)
        self.counts.setdefault(topic, 0)
        return channel_id

    def add_metadata(self, name, data):
        """Add a metadata record, escaped (:func:`~tracker.record.writer.safe_metadata`; escaping is idempotent)."""
        self._guard(lambda: self._writer.add_metadata(*safe_metadata(name, data)))

    def add_attachment(self, name, media_type, data, log_time, create_time=0):
        self._guard(lambda: self._writer.add_attachment(name, media_type, data, log_time, create_time))

    def add_cursor(self, cursor):
        """Messages known in advance: ``cursor.next_time()`` and ``cursor.take(until_ns)`` -> groups."""
        self._cursors.append(cursor)

    def follow(self, take):
        """Messages that arrive during the run: ``take()`` -> ``([(topic, times, payloads)], horizon_ns)``."""
        self._incoming = take

    def on_close(self, close):
        """Call ``close()`` when the recording is closed or discarded (e.g. a source file read lazily)."""
        self._closers.append(close)

    def start(self):
        """Sync what was written so far and start flushing every ``flush_s``. Nothing is encoded here: the run's
        timeline is already running (``--rehearse 1``: a second to the first setpoint), and encoding a
        first block before connecting ate that second on a loaded machine."""
        self._guard(self._sync)
        self._thread = threading.Thread(target=self._run, name="tracker-live-recording", daemon=True)
        self._thread.start()
        return self

    # -- during the run --------------------------------------------------------------------------

    def _run(self):
        due = time.monotonic()
        while True:
            # a fixed cadence (the time a flush takes is not added to the interval), but after one that
            # took longer than the interval, a pause of a tenth of it for the run's own thread
            due = max(due + self.flush_s, time.monotonic() + 0.1 * self.flush_s)
            if self._stop.wait(due - time.monotonic()):
                return
            try:
                self.flush()
            except BaseException as exc:  # kept for close(), which raises it on the main thread
                self.error = exc
                return

    def flush(self, horizon_ns=None, final=False):
        """Write every message before the horizon (``final``: every message), then sync the file to disk.

        The horizon is the smaller of ``horizon_ns`` and the one :meth:`follow`'s source gives."""
        with self._lock:
            if self._incoming is not None:
                groups, incoming_ns = self._incoming()
                for topic, times, payloads in groups:
                    self._hold(self.ids[topic], times, payloads)
                horizon_ns = incoming_ns if horizon_ns is None else min(horizon_ns, incoming_ns)
            self._write_until(None if final else horizon_ns)
            self._sync()

    def _hold(self, channel_id, times, payloads):
        times = np.asarray(times, dtype=np.int64)
        if len(times):
            order = np.argsort(times, kind="stable")
            if (np.diff(order) != 1).any():
                rows = _rows(payloads)
                times, payloads = times[order], [rows[i] for i in order.tolist()]
            self._held.append([channel_id, times, payloads])

    def _write_until(self, horizon_ns):
        """Write, in blocks of at most block_ns, every message before ``horizon_ns`` (None: all)."""
        if self._floor is not None:  # arrived after a later message was written: at the floor
            for group in self._held:
                late = group[1] < self._floor
                if late.any():
                    self.late += int(late.sum())
                    group[1] = np.maximum(group[1], self._floor)
        while True:
            starts = [t for t in (c.next_time() for c in self._cursors) if t is not None]
            starts += [int(g[1][0]) for g in self._held]
            if not starts:
                return
            low = min(starts)
            if horizon_ns is not None and low >= horizon_ns:
                return
            until = low + self.block_ns if horizon_ns is None else min(low + self.block_ns, horizon_ns)
            block = [group for cursor in self._cursors for group in cursor.take(until)]
            kept = []
            for channel_id, times, payloads in self._held:
                (head_t, head_p), tail = _cut(times, payloads, int(np.searchsorted(times, until)))
                if len(head_t):
                    block.append((channel_id, head_t, head_p))
                if len(tail[0]):
                    kept.append([channel_id, *tail])
            self._held = kept
            block = _merged(block)
            self._writer.add_block(block)
            self.chunks += 1
            for channel_id, times, _ in block:
                self.counts[self._topics[channel_id]] += len(times)
            self._floor = max(int(t[-1]) for _, t, _ in block)

    def _sync(self):
        self._writer.wait()
        self._file.flush()
        if self.partial is not None:
            os.fsync(self._file.fileno())

    # -- the end ---------------------------------------------------------------------------------

    def _halt(self):
        self._stop.set()
        if self._thread is not None and self._thread.is_alive():
            self._thread.join()

    def close(self, metadata=None):
        """Write the rest, ``metadata`` (``{name: {key: text}}``, or a function of this recording that returns
        it, called after the rest is written), the summary and the footer; rename onto the target.

        Returns ``{topic: messages written}``, in the order the channels were registered.
        """
        self._halt()
        if self.error is None:
            try:
                self.flush(final=True)
                records = metadata(self) if callable(metadata) else (metadata or {})
                for name, record in records.items():
                    self._writer.add_metadata(*safe_metadata(name, record))
                self._writer.finish()
                self._sync()
                self._file.close()
                if self.partial is not None:
                    os.replace(self.partial, os.path.realpath(self.target))
                    _sync_folder(self.partial.parent)  # the rename itself survives a power cut
            except OSError as exc:
                self.error = exc
        self._release()
        if self.error is not None:
            error, self.error = self.error, None
            self._quiet_close()
            if isinstance(error, OSError):
                kept = f"; what was written is in {self.partial}" if self.partial is not None else ""
                raise OutputError(f"{self.target}: cannot write: {error.strerror or error}{kept}") from None
            raise error
        return dict(self.counts)

    def discard(self):
        """Stop, close and remove the partial file (a run that never began: nothing in it is worth keeping)."""
        self._halt()
        self._quiet_close()
        self._release()
        if self.partial is not None:
            try:
                os.unlink(self.partial)
            except OSError:
                pass

    def _quiet_close(self):
        try:
            self._file.close()
        except OSError:
            pass

    def _release(self):
        closers, self._closers = self._closers, []
        for close in closers:
            close()


# -- the two recordings of tracker track -----------------------------------------------------------

BLOCK_SAMPLES = 3000  # trajectory samples per chunk at most, as tracker.record.writer's


def block_ns_for(time_ns):
    """Return the log time of a chunk: at most BLOCK_SAMPLES trajectory samples (1 to 60 s), at the rate of
    ``time_ns`` (the trajectory's log times as written: a run's setpoint times)."""
    rate_hz = (len(time_ns) - 1) * 1e9 / float(time_ns[-1] - time_ns[0]) if len(time_ns) > 1 else 1.0
    return int(1e9 * min(60.0, max(1.0, BLOCK_SAMPLES / rate_hz)))


def _register_live(recording, live_channels):
    for topic, schema_name, schema, rate in live_channels:
        schema_id = recording.register_schema(schema_name, "jsonschema", schema)
        recording.register_channel(topic, "json", schema_id, {"rate": rate})


def plan_recording(path, plan, inputs, summary, map_ns, live_channels, metadata, *, block_ns, input_paths=(),
                   flush_s=FLUSH_S):
    """Return the :class:`LiveRecording` of a run of ``plan`` (not started): its channels on the timeline ``map_ns``
    (None: the plan's own), then ``live_channels`` (``(topic, schema_name, schema, rate)``, JSON), the plan's
    metadata records (the digest of its legs as written in ``tracker``) and ``metadata``, its attachments. The
    same channels, in the same order, with the same payloads as :func:`tracker.record.writer.write_plan` given
    the same arguments."""
    from tracker.record.channels import plan_channels
    from tracker.record.replay import retimed_channel
    from tracker.record.writer import plan_records, write_attachments

    channels = plan_channels(plan, inputs.hexapod, inputs.station, inputs.plan_settings)
    if map_ns is not None:
        channels = [retimed_channel(c, map_ns) for c in channels]
    recording = LiveRecording(path, input_paths, block_ns=block_ns, flush_s=flush_s)
    try:
        for channel in channels:
            schema_id = recording.register_schema(channel.schema_name, channel.schema_encoding, channel.schema)
            channel_id = recording.register_channel(channel.topic, channel.message_encoding, schema_id,
                                                    {"rate": channel.description})
            recording.add_cursor(ChannelCursor(channel, channel_id, block_ns))
        _register_live(recording, live_channels)
        for name, record in plan_records(plan, inputs, summary, channels, metadata):
            recording.add_metadata(name, record)
        write_attachments(recording, inputs, int(min(int(c.times[0]) for c in channels if len(c.times))))
    except BaseException:
        recording.discard()
        raise
    return recording


def replay_recording(path, source_path, map_ns, live_channels, metadata, own_names, *, block_ns, flush_s=FLUSH_S):
    """Return the :class:`LiveRecording` of a run replaying ``source_path`` (not started): its channels on the
    timeline ``map_ns`` but those ``live_channels`` replace, then ``live_channels``; its metadata (a record
    named in ``own_names`` kept as ``source.<name>``), then ``metadata``; its attachments. As
    :func:`tracker.record.replay.write_replay` writes it; the source is read as the run goes."""
    from tracker.record.replay import RecordedSource, RecordingCursor

    replaced = {topic for topic, _, _, _ in live_channels}
    source = RecordedSource(source_path)
    try:
        recording = LiveRecording(path, [source_path], block_ns=block_ns, flush_s=flush_s)
    except BaseException:
        source.close()
        raise
    recording.on_close(source.close)
    try:
        channel_ids = source.copy_channels(recording, replaced)
        _register_live(recording, live_channels)
        source.copy_metadata(recording, own_names)
        for name, record in metadata.items():
            recording.add_metadata(name, record)
        source.copy_attachments(recording, map_ns)
        recording.add_cursor(RecordingCursor(source, map_ns, channel_ids, replaced))
    except BaseException:
        recording.discard()
        raise
    return recording
