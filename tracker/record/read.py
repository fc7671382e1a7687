"""Read a recording back: ``read_trajectory`` for controller code (exports: :mod:`tracker.record.export`).

A controller's view of a plan (``tests/test_plan.py`` runs the same on a real recording)::

    import tracker
    trj = tracker.read_trajectory("pass.mcap")
    trj.time_ns.shape, trj.length_mm.shape   # (N,), (N, 6): leg 1 in column 0
    trj.length_mm[0]                         # the park pose at rise; trj.phase says which phase

Two routes give the same arrays (``tests/test_recording.py``). The fast one reads the chunks
itself: it finds the leg and angle messages of each chunk through the chunk's message indexes,
and when a chunk's rows of a channel all have one length and the structure of the first row (the
writer's fixed layout, :mod:`tracker.record.jsonlayout`), it decodes them by columns with numpy
(:class:`~tracker.record.jsonlayout.RowTemplate`); other rows go through ``json.loads``, chunk by
chunk. The main thread walks the file, :data:`WORKERS` threads decompress chunks into reused buffers
and decode rows (numpy and zstd release the GIL), each into its own places of output arrays allocated
once from the message indexes' counts (:mod:`tracker.record.chunkread`). The plain route
(``fast=False``, :mod:`tracker.record.plainread`) is mcap's own reader and ``json.loads``: an
independent second route for the tests, which trusts chunk sizes as mcap does.
``benchmarks/bench_read.py`` measures both.

Everything the fast route reads is verified (:mod:`tracker.record.mcapfile`): the summary's CRC,
every chunk's bounds and CRC, and the data section's CRC in DataEnd (the reading thread walks the
data section in order, every byte in the CRC), so a damaged file is one line, ``RecordingError("FILE:
chunk at byte N: ...")``, never a traceback or a silently different trajectory. A file without a
summary (a live recording cut short), without chunk indexes, or with messages outside chunks is read
by a linear scan of its whole records; for a file cut short ``RecordedTrajectory.notes`` says it was
recovered and up to which time.
"""

from dataclasses import dataclass
import json
import struct
import sys

import numpy as np

from tracker.exceptions import RecordingError
from tracker.record.chunkread import items
from tracker.record.mcapfile import McapFile
from tracker.record.mcaprecords import MESSAGE_HEADER

LEG_FIELDS = ("length_mm", "velocity_mm_s", "acceleration_mm_s2", "envelope_worst_mm", "envelope_rss_mm",
              "lower_mm", "upper_mm", "within_limits", "flags")
LEGS_TOPIC, ANGLES_TOPIC = "/hexapod/legs", "/platform/angles"
# member -> (kind, size): what read_trajectory takes of each channel
LEG_MEMBERS = {"t_s": ("float", 0), **{name: ("float", 6) for name in LEG_FIELDS},
               "within_limits": ("bool", 6), "flags": ("int", 6), "pose_flags": ("int", 0),
               "jacobian_condition": ("float", 0), "pointing_error_mrad": ("float", 0), "phase": ("str", 0)}
ANGLE_MEMBERS = {"alpha_rad": ("float", 0), "beta_rad": ("float", 0), "yaw_rad": ("float", 0)}
_DTYPES = {"float": np.float64, "int": np.int64, "bool": bool, "str": "<U8"}
# members a recording may lack (written before they existed, or by another tool), and their value then
_OPTIONAL = {"phase": "track"}
WORKERS = 2  # threads that decompress chunks and decode rows (the main thread walks the file)
LOOKAHEAD = 1  # chunks decompressed ahead of the one whose rows are being taken
ROW_BLOCK_BYTES = 1 << 20  # rows gathered at a time (:func:`_decode_rows`)


@dataclass(frozen=True)
class RecordedTrajectory:
    """The commanded trajectory of a recording, as numpy arrays (time on axis 0, leg 1 in column 0)."""

    time_ns: np.ndarray  # (N,) int64, UTC ns since the Unix epoch
    t_s: np.ndarray  # (N,) seconds since the first sample
    length_mm: np.ndarray  # (N, 6)
    velocity_mm_s: np.ndarray
    acceleration_mm_s2: np.ndarray
    envelope_worst_mm: np.ndarray
    envelope_rss_mm: np.ndarray
    lower_mm: np.ndarray
    upper_mm: np.ndarray
    within_limits: np.ndarray  # (N, 6) bool
    flags: np.ndarray  # (N, 6) int
    pose_flags: np.ndarray  # (N,) int
    jacobian_condition: np.ndarray  # (N,)
    pointing_error_mrad: np.ndarray  # (N,)
    alpha_rad: np.ndarray  # (N,) from /platform/angles
    beta_rad: np.ndarray
    yaw_rad: np.ndarray
    convention: str
    metadata: dict  # name -> {key: value} of the recording's metadata records
    phase: np.ndarray = None  # (N,) str: park, approach, track, return (all "track" for older recordings)
    notes: tuple = ()  # what the operator should be told (a file recovered without its summary)

    def digests(self):
        """Return ``(recorded, computed)``: the trajectory digest the recording's ``tracker`` record carries (None
        without one) and the one of its ``/hexapod/legs`` as read (:mod:`tracker.record.digest`)."""
        from tracker.record.digest import DIGEST_KEY, trajectory_digest

        recorded = (self.metadata or {}).get("tracker", {}).get(DIGEST_KEY) or None
        return recorded, trajectory_digest(self.time_ns, self.length_mm, self.velocity_mm_s)


def read_trajectory(path, fast=True):
    """Return the :class:`RecordedTrajectory` of an MCAP file written by ``tracker plan`` (or ``track``).

    ``fast=False`` takes the plain route (mcap's reader and ``json.loads``) whatever the file.
    Raises :class:`~tracker.exceptions.RecordingError` when the file is not such a recording, or damaged.
    """
    notes = ()
    try:
        if not fast:
            from tracker.record.plainread import read_plain_file

            channels, metadata, columns = read_plain_file(path)
        else:
            with McapFile(path) as mcap:
                contents = mcap.summary
                columns = None
                if contents is not None and contents.chunks and contents.counts is not None:
                    channels, wanted = _wanted(contents, path)
                    columns = _read_chunks(mcap, contents, wanted, path)
                if columns is None:  # no summary, or messages the chunk indexes do not reach: every record
                    contents = mcap.scan()
                    channels, wanted = _wanted(contents, path)
                    columns = _read_chunks(mcap, contents, wanted, path, numbered=True)
                    notes = _recovered_note(path, contents)
                metadata = {m.name: dict(m.metadata) for m in mcap.metadata(contents)}
    except RecordingError:
        raise
    except (ValueError, EOFError, OSError, struct.error, RecursionError) as exc:
        raise RecordingError(f"{path}: not a readable MCAP file ({type(exc).__name__}: {exc})") from None
    legs, angles = columns[channels[LEGS_TOPIC].id], columns[channels[ANGLES_TOPIC].id]
    _check_times(path, legs, angles, recovered=bool(notes))
    return RecordedTrajectory(
        time_ns=legs["log_time"], t_s=legs["t_s"],
        length_mm=legs["length_mm"], velocity_mm_s=legs["velocity_mm_s"],
        acceleration_mm_s2=legs["acceleration_mm_s2"], envelope_worst_mm=legs["envelope_worst_mm"],
        envelope_rss_mm=legs["envelope_rss_mm"], lower_mm=legs["lower_mm"], upper_mm=legs["upper_mm"],
        within_limits=legs["within_limits"], flags=legs["flags"], pose_flags=legs["pose_flags"],
        jacobian_condition=legs["jacobian_condition"], pointing_error_mrad=legs["pointing_error_mrad"],
        alpha_rad=angles["alpha_rad"], beta_rad=angles["beta_rad"], yaw_rad=angles["yaw_rad"],
        convention=angles["convention"], metadata=metadata, phase=legs["phase"], notes=notes,
    )


def _check_times(path, legs, angles, recovered):
    """A trajectory's samples: one leg and one angle message at each time, times increasing; a recovered
    file's leg messages also numbered without a gap (when the writer numbers them, as tracker's does), so
    that a chunk spliced in or lost from a file that has no DataEnd to check is not read as a trajectory."""
    times = legs["log_time"]
    if not len(times) or len(times) != len(angles["log_time"]):
        raise RecordingError(f"{path}: {len(times)} leg and {len(angles['log_time'])} angle messages; "
                             "expected equal, non-zero")
    back = np.flatnonzero(np.diff(times) <= 0)
    if len(back):  # the words of tracker.live.protocol's check of setpoints
        k = int(back[0]) + 1
        raise RecordingError(f"{path}: time_ns[{k}]: {times[k]} does not follow {times[k - 1]} (times must increase: "
                             f"one {LEGS_TOPIC} message a sample)")
    apart = np.flatnonzero(times != angles["log_time"])
    if len(apart):
        from tracker.timeutil import iso_ns

        raise RecordingError(f"{path}: {LEGS_TOPIC} and {ANGLES_TOPIC} messages apart at "
                             f"{iso_ns(int(times[apart[0]]), 3)}: expected one of each at every sample time")
    numbers = legs["sequence"]
    if recovered and np.any(numbers != numbers[0]) and np.any(np.diff(numbers) % (1 << 32) != 1):
        k = int(np.flatnonzero(np.diff(numbers) % (1 << 32) != 1)[0])
        raise RecordingError(f"{path}: {LEGS_TOPIC} message number {numbers[k + 1]} follows {numbers[k]}: messages "
                             "are missing from the middle of this recovered file, or repeated")


def _wanted(contents, path):
    """``(channels by topic, {channel id: members})`` of the two channels read; an error without them."""
    channels = {c.topic: c for c in contents.channels.values()}
    if LEGS_TOPIC not in channels or ANGLES_TOPIC not in channels:
        raise RecordingError(f"{path}: no {LEGS_TOPIC} and {ANGLES_TOPIC} channels (not a recording of tracker plan)")
    return channels, {channels[LEGS_TOPIC].id: LEG_MEMBERS, channels[ANGLES_TOPIC].id: ANGLE_MEMBERS}


def channel_codec(channel, schemas, path):
    """The decoder of a channel's messages: None for JSON, a ``ProtobufCodec`` for protobuf; an error otherwise."""
    encoding = channel.message_encoding
    if encoding == "json":
        return None
    if encoding != "protobuf":
        raise RecordingError(f"{path}: {channel.topic}: message encoding {encoding[:20]!r} is not json or protobuf")
    schema = schemas.get(channel.schema_id)
    if schema is None or schema.encoding != "protobuf":
        raise RecordingError(f"{path}: {channel.topic}: protobuf messages without a protobuf schema")
    from tracker.record.protobuf.codec import ProtobufCodec

    return ProtobufCodec(schema.name, schema.data, path, channel.topic)


def _recovered_note(path, contents):
    """The warning of a file read without its summary (none for a whole file that has no summary)."""
    if contents.recovered is None:
        return ()
    from tracker.timeutil import iso_ns

    ignored, last_ns = contents.recovered
    until = f"up to {iso_ns(last_ns, 3)}" if last_ns is not None else "no whole chunk"
    rest = f"the last {ignored} bytes (a record cut short) are ignored" if ignored else "it ends at a whole record"
    return (f"{path}: no summary (a recording cut short: killed, or a power cut?): recovered by a linear scan, "
            f"{len(contents.chunks)} whole chunk(s), {until}; {rest}",)


def _missing(path, topic, name):
    return RecordingError(f"{path}: {topic} messages without {name!r} (not a recording of tracker plan)")


class _Columns:
    """One channel's members, filled message range by message range; then ``done()`` orders them by log_time."""

    def __init__(self, members, count, topic, path, codec=None, numbered=False):
        self.members, self.topic, self.path = members, topic, path
        self.codec = codec  # a protobuf channel's ProtobufCodec; None for JSON
        self.arrays = {name: np.empty((count, size) if size else count, dtype=_DTYPES[kind])
                       for name, (kind, size) in members.items()}
        self.arrays["log_time"] = np.empty(count, dtype=np.int64)
        # as the writer numbered them (0: not); only a recovered file's are checked (:func:`_check_times`)
        self.arrays["sequence"] = np.zeros(count if numbered else 0, dtype=np.int64)
        self.filled = 0
        self.convention = None

    def reserve(self, times, sequences=None):
        """Take the next ``len(times)`` places (in the order the messages come); return ``(low, high)``."""
        low, high = self.filled, self.filled + len(times)
        self.arrays["log_time"][low:high] = times
        if sequences is not None and len(self.arrays["sequence"]):
            self.arrays["sequence"][low:high] = sequences
        self.filled = high
        return low, high

    def put_decoded(self, messages, low, high):
        """Put messages decoded by ``json.loads`` (a list of dicts) at places ``low:high``."""
        for name, (kind, size) in self.members.items():
            try:
                raw = [m.get(name, _OPTIONAL[name]) for m in messages] if name in _OPTIONAL else \
                    [m[name] for m in messages]
                if kind == "str":
                    self._check_words(name, set(map(str, raw)))
                values = np.array(raw, dtype=_DTYPES[kind])
            except KeyError:
                raise _missing(self.path, self.topic, name) from None
            except RecordingError:  # _check_words: says which word
                raise
            except (TypeError, ValueError, OverflowError, RecursionError):
                raise RecordingError(f"{self.path}: {self.topic}: {name!r} is not {size or 1} {kind} value(s)") \
                    from None
            if values.shape != ((high - low, size) if size else (high - low,)):
                raise RecordingError(f"{self.path}: {self.topic}: {name!r} is not {size or 1} {kind} value(s)")
            self.arrays[name][low:high] = values
        if self.convention is None and messages and self.topic == ANGLES_TOPIC:
            self.convention = messages[0].get("convention")

    def put_rows(self, rows, template, low, high):
        """Decode rows laid out as ``template`` by position into places ``low:high``; False (then decode
        them with json) when a value is not in fixed point. Safe on a worker thread: it writes only there.

        String members are constants of a JSON template (rows that differ in one have another template); a
        protobuf layout reads them too (an enum per row)."""
        if getattr(template, "decodes_strings", False):
            targets = {name: self.arrays[name][low:high] for name in self.members}
            words = {}
            if template.decode(rows, self.members, out=targets, words=words) is None:
                return False
            for name, (kind, _) in self.members.items():
                if kind == "str":
                    self._check_words(name, words[name])
            return True
        numeric = {name: m for name, m in self.members.items() if m[0] != "str"}
        targets = {name: self.arrays[name][low:high] for name in numeric}
        if template.decode(rows, numeric, out=targets) is None:
            return False
        for name in self.members.keys() - numeric.keys():
            if name not in template.members and name not in _OPTIONAL:
                return False
            value = template.constant(name) if name in template.members else _OPTIONAL[name]
            self._check_words(name, {str(value)})
            self.arrays[name][low:high] = value
        return True

    def objects(self, payloads):
        """Decode payloads one by one: ``json.loads``, or the protobuf library for a protobuf channel."""
        if self.codec is not None:
            return self.codec.objects(payloads, self.members)
        return _json_objects(payloads, self)

    def _check_words(self, name, words):
        """A string member holds one of its words (``phase``: the plan's phases), checked before numpy cuts it."""
        from tracker.plan.motion import PHASES

        known = [p.value for p in PHASES]
        unknown = sorted(words - set(known))
        if unknown:
            raise RecordingError(f"{self.path}: {self.topic}: {name} {unknown[0][:20]!r} is not one of "
                                 f"{', '.join(known)}")

    def done(self):
        arrays = self.arrays
        if self.filled != len(arrays["log_time"]):
            raise RecordingError(f"{self.path}: {self.topic}: the message indexes count "
                                 f"{len(arrays['log_time'])} messages, the chunks hold {self.filled}")
        times = arrays["log_time"]
        if len(times) > 1 and np.any(times[1:] < times[:-1]):
            order = np.argsort(times, kind="stable")
            arrays = {name: values[order] if len(values) == len(order) else values for name, values in arrays.items()}
        if self.topic == ANGLES_TOPIC:
            if self.convention is None and len(times):
                raise _missing(self.path, self.topic, "convention")
            if self.convention is not None and not isinstance(self.convention, str):
                raise RecordingError(f"{self.path}: {self.topic}: 'convention' is not a string")
            arrays["convention"] = self.convention
        return arrays


def _read_chunks(mcap, contents, wanted, path, numbered=False):
    """The fast route: each chunk's messages of the ``wanted`` channels through its message indexes.

    The main thread walks the file (:func:`~tracker.record.chunkread.compressed_in_order`) and takes the
    message headers; :data:`WORKERS` threads decompress chunks (:data:`LOOKAHEAD` ahead) and decode rows
    (numpy and zstd let go of the GIL). Returns None when the indexes do not hold every message the
    statistics count (messages outside chunks): then only a scan of the whole file sees them all.
    """
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    from tracker.record.chunkread import Buffers, compressed_in_order, decompressed, message_indexes

    topics = {c.id: c.topic for c in contents.channels.values()}
    plan = []  # (chunk index, {channel: index entries})
    counts = {c: len(contents.loose.get(c, ())) for c in wanted}
    for chunk in contents.chunks:
        mine = [c for c in wanted if c in chunk.message_index_offsets]
        if not mine:
            continue
        if contents.entries is not None:
            entries = {c: contents.entries[chunk.chunk_start_offset][c] for c in mine}
        else:
            entries = message_indexes(mcap, chunk, mine, path)
        for channel, index in entries.items():
            counts[channel] += len(index)
        plan.append((chunk, entries))
    if any(counts[c] != contents.counts.get(c, 0) for c in wanted):
        return None
    columns = {c: _Columns(members, counts[c], topics[c], path,
                           channel_codec(contents.channels[c], contents.schemas, path), numbered)
               for c, members in wanted.items()}
    for channel, messages in contents.loose.items():
        if channel in columns and messages:
            out = columns[channel]
            out.put_decoded(out.objects([p for _, p in messages]),
                            *out.reserve(np.array([t for t, _ in messages], dtype=np.uint64).astype(np.int64)))
    templates, decoding, ahead, buffers = {}, deque(), deque(), Buffers()
    walk = compressed_in_order(mcap, contents, [chunk for chunk, _ in plan], verify=contents.entries is None)
    with ThreadPoolExecutor(max_workers=WORKERS) as workers:

        def read_next():  # the walk goes on to DataEnd (its CRC) when no chunk is left
            for offset, content in walk:
                ahead.append(workers.submit(decompressed, path, offset, content, buffers))
                return

        try:
            for _ in range(LOOKAHEAD):
                read_next()
            for _, entries in plan:
                records, buffer = ahead.popleft().result()
                read_next()
                for channel, index in entries.items():
                    task = _put_chunk(columns[channel], records, channel, index, templates, path)
                    if task is not None:
                        decoding.append((workers.submit(_decode_rows, columns[channel], *task), columns[channel],
                                         task))
                decoding.append((None, buffer, None))  # the chunk's buffer, free once its rows are decoded
                while len(decoding) > WORKERS + 1 or (decoding and (decoding[0][0] is None
                                                                        or decoding[0][0].done())):
                    _finish(*decoding.popleft(), buffers)
            read_next()
            while decoding:
                _finish(*decoding.popleft(), buffers)
        finally:
            for job in [entry[0] for entry in decoding] + list(ahead):
                if job is not None:
                    job.cancel()
    return {c: out.done() for c, out in columns.items()}


def _decode_rows(out, records, starts, length, template, low, high):
    """A decoding job (on a worker thread): gather a chunk's rows of one channel a block at a time, check
    them against ``template`` and decode them into ``out``'s places from ``low``. Returns the blocks that
    could not be read so, ``[(rows, low, high)]`` (rows ``(n, width)`` uint8), for :func:`_finish` to
    decode one by one.

    Blocks of about :data:`ROW_BLOCK_BYTES`: the rows of a whole chunk (2-7 MB) would be fresh memory for
    every chunk (a page fault per 4 KiB, as costly as the copy), a block's are reused from the heap and
    stay in the cache while they are checked and decoded."""
    from tracker.record.chunkread import gather

    step = max(64, ROW_BLOCK_BYTES // template.width)
    left = []
    for at in range(0, len(starts), step):
        rows = gather(records, starts[at:at + step], length, template.width)
        if not (template.fits(rows) and out.put_rows(rows, template, low + at, low + at + len(rows))):
            left.append((rows, low + at, low + at + len(rows)))
    return left


def _finish(job, out, task, buffers):
    """Wait for a decoding job; when its rows could not be read by position, decode them with json (or the
    protobuf library). A job of None gives a chunk's buffer (``out``) back to ``buffers``."""
    if job is None:
        buffers.give(out)
        return
    length = task[2]
    for rows, low, high in job.result():
        out.put_decoded(out.objects([row[:length].tobytes() for row in rows]), low, high)


def _put_chunk(out, records, channel, index, templates, path):
    """Put one channel's messages of one chunk into ``out``: decoded by json here, or (when its rows have
    one length and a layout like the first row's) returned as a task for :func:`_decode_rows`:
    ``(records, starts, length, template, low, high)``."""
    offsets = index["offset"].astype(np.int64)
    if len(offsets) == 0:
        return None
    if offsets.max() + MESSAGE_HEADER.itemsize > len(records) or offsets.min() < 0:
        raise RecordingError(f"{path}: a message index points outside its chunk")
    header = items(records, offsets, MESSAGE_HEADER.itemsize).view(MESSAGE_HEADER)
    lengths = header["length"].astype(np.int64) - (2 + 4 + 8 + 8)
    if (np.any(header["opcode"] != 0x05) or np.any(header["channel"] != channel) or np.any(lengths < 0)
            or np.any(offsets + MESSAGE_HEADER.itemsize + lengths > len(records))):
        raise RecordingError(f"{path}: a message index entry is not a message of channel {channel}")
    times, sequences = header["log_time"].astype(np.int64), header["sequence"]
    starts = offsets + MESSAGE_HEADER.itemsize
    if np.all(lengths == lengths[0]) and lengths[0] > 0:
        length = int(lengths[0])
        first = records[starts[0]:starts[0] + length].tobytes()
        if out.codec is not None:
            template = out.codec.layout(first)
        else:
            key = (length, first.translate(_DIGITS_AS_ZERO))
            if key not in templates:
                from tracker.record.jsonlayout import RowTemplate

                templates[key] = RowTemplate.of(first)
            template = templates[key]
        if template is not None and (out.topic != ANGLES_TOPIC or out.convention is not None
                                     or "convention" in template.members):
            if out.convention is None and out.topic == ANGLES_TOPIC:
                out.convention = template.constant("convention")
            low, high = out.reserve(times, sequences)
            return records, starts, length, template, low, high
    payloads = [records[a:a + n].tobytes() for a, n in zip(starts.tolist(), lengths.tolist())]
    low, high = out.reserve(times, sequences)
    out.put_decoded(out.objects(payloads), low, high)
    return None


def _json_objects(payloads, out):
    """``json.loads`` of each payload (one parse of them all as an array): a list of dicts."""
    try:
        decoded = json.loads(b"[" + b",".join(payloads) + b"]")
    except ValueError as exc:
        raise RecordingError(f"{out.path}: {out.topic}: a message is not JSON ({exc})") from None
    except RecursionError:  # json's C decoder counts its depth against the interpreter's recursion limit
        raise RecordingError(f"{out.path}: {out.topic}: a message is not JSON (nested deeper than "
                             f"{sys.getrecursionlimit()} levels)") from None
    if not all(isinstance(m, dict) for m in decoded):
        raise RecordingError(f"{out.path}: {out.topic}: a message is not a JSON object")
    return decoded


_DIGITS_AS_ZERO = bytes.maketrans(b"123456789-", b"000000000 ")  # a row's shape, whatever its numbers
