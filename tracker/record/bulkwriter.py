"""An MCAP writer that takes messages in bulk: the only MCAP writer of tracker's fast path.

mcap's ``Writer.add_message`` costs ~10 us per message (a ``Message`` object, a ``struct.pack`` per
field, a ``BytesIO`` write); a 1 kHz plan has over a million messages. This writer builds the
message records of a whole block with numpy: for equal-length payloads (the fixed-layout JSON of
:mod:`tracker.record.jsonlayout`) headers and payloads are one ``(n, 31 + length)`` byte array, and
the block's messages of all channels are put in log_time order (ties in channel id order) by one
stable sort and a gather that copies whole runs of rows, not single messages (:func:`_merge`).
So the data section streams in time order: a reader going through the file in order (a
controller on a stream, ``mcap cat`` without the index, a recovered file) never sees time go back,
and each chunk covers a time range that ends before the next one starts.

The file carries every CRC the format has: each chunk's (of its uncompressed records), the data
section's in DataEnd (of every byte from the leading magic up to the DataEnd record) and the
summary's in the Footer. A schema registered twice (same name, encoding and data) is written once.
The summary-section records are serialised by the ``mcap`` package's own record classes. The file
is chunked, zstd-compressed (level 2 by default; a plan's JSON rows at level 1, smaller and faster still:
:data:`tracker.record.writer.COMPRESSION_LEVELS`),
fully indexed, and reads back with ``mcap.reader``; ``tests/test_recording.py`` checks it against
mcap's own ``Writer`` and reader. MCAP format: https://mcap.dev/spec.
``benchmarks/bench_plan.py`` measures it against ``Writer``.
"""

from collections import defaultdict, deque
import struct

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
import numpy as np

from tracker.record.mcaprecords import crc32  # ISA-L's where it is installed: 3.4x zlib's here

MAGIC = b"\x89MCAP0\r\n"
_MESSAGE_HEADER = np.dtype([("opcode", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                            ("log_time", "<u8"), ("publish_time", "<u8")])  # packed: 31 bytes
_INDEX_ENTRY = np.dtype([("log_time", "<u8"), ("offset", "<u8")])
_CHUNK_HEADER = struct.Struct("<BQQQQI")  # opcode, length, start, end, uncompressed size, uncompressed crc


class BulkWriter:
    """Write an MCAP file to a binary stream; messages arrive in blocks (:meth:`add_block`), one chunk each.

    Compression, the chunk's records and its message indexes are written on a second thread
    (zstandard releases the GIL) while the caller encodes the next block; everything reaches the
    stream in order, so the file is the same as without the thread.
    """

    def __init__(self, stream, compression_level=2):
        from concurrent.futures import ThreadPoolExecutor

        import zstandard

        self._stream = stream
        self._compressor = zstandard.ZstdCompressor(level=compression_level)
        self._builder = RecordBuilder()
        self._position = 0  # bytes written so far (the stream need not be seekable)
        self._crc = 0  # CRC-32 of every byte written so far
        self._schemas, self._schema_ids, self._channels = {}, {}, {}
        self._sequence = defaultdict(int)
        self._counts = defaultdict(int)
        self._chunk_indexes, self._metadata_indexes, self._attachment_indexes = [], [], []
        self._start_time, self._end_time = None, None
        self._last_time = None  # the latest log_time of the blocks so far
        self._pool = ThreadPoolExecutor(max_workers=1)
        self._pending = None  # the chunk being compressed and written
        # Chunks are built in two buffers in turn (one is compressed while the next is built) and
        # their frames in a scratch buffer, all kept from block to block: a fresh multi-megabyte array
        # per block costs more in page faults than the copying itself.
        self._buffers, self._turn = [np.empty(0, dtype=np.uint8), np.empty(0, dtype=np.uint8)], 0
        self._scratch = np.empty(0, dtype=np.uint8)

    def _write(self, data):
        self._crc = crc32(data, self._crc)
        self._stream.write(data)
        self._position += len(data)

    def _flush(self):
        self._write(self._builder.end())

    def _drain(self):
        """Wait until the chunk on the worker thread is written (its errors are raised here)."""
        if self._pending is not None:
            pending, self._pending = self._pending, None
            pending.result()

    def wait(self):
        """Return once every block added so far is written to the stream (a live recording flushes after it)."""
        self._drain()

    def start(self, profile="", library=""):
        self._write(MAGIC)
        Header(profile, library).write(self._builder)
        self._flush()

    def register_schema(self, name, encoding, data):
        """Return the id of the schema, writing its record the first time (name, encoding, data) is seen."""
        key = (name, encoding, bytes(data))
        if key in self._schema_ids:
            return self._schema_ids[key]
        schema_id = len(self._schemas) + 1
        self._schema_ids[key] = schema_id
        self._schemas[schema_id] = Schema(id=schema_id, data=key[2], encoding=encoding, name=name)
        self._drain()
        self._schemas[schema_id].write(self._builder)
        self._flush()
        return schema_id

    def register_channel(self, topic, message_encoding, schema_id, metadata=None):
        channel_id = len(self._channels) + 1
        channel = Channel(id=channel_id, topic=topic, message_encoding=message_encoding, schema_id=schema_id,
                          metadata=dict(metadata or {}))
        self._channels[channel_id] = channel
        self._drain()
        channel.write(self._builder)
        self._flush()
        return channel_id

    def add_metadata(self, name, data):
        self._drain()
        offset = self._position
        Metadata(name=name, metadata=dict(data)).write(self._builder)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=self._builder.count, name=name))
        self._flush()

    def add_attachment(self, name, media_type, data, log_time, create_time=0):
        self._drain()
        offset = self._position
        Attachment(create_time=create_time, log_time=log_time, name=name, media_type=media_type,
                   data=data).write(self._builder)
        self._attachment_indexes.append(AttachmentIndex(offset=offset, length=self._builder.count,
                                                        create_time=create_time, log_time=log_time,
                                                        data_size=len(data), name=name, media_type=media_type))
        self._flush()

    def add_block(self, groups):
        """Add a block of messages as one chunk: ``groups`` is a list of ``(channel_id, log_times, payloads)``.

        ``payloads`` is a list of bytes, or an ``(n, length)`` uint8 array of equal-length messages,
        whose records are then built with no Python loop. In the chunk the messages are in log_time
        order, ties in channel id order (within one channel, in the order given). Blocks must not go
        back in time: a block's earliest message is not earlier than the latest of the blocks before
        (ValueError), so the whole data section is in log_time order.
        """
        parts = []
        for channel_id, log_times, payloads in groups:
            log_times = np.asarray(log_times, dtype=np.int64)
            if len(log_times) != len(payloads):
                raise ValueError(f"channel {channel_id}: {len(log_times)} log times for {len(payloads)} payloads")
            if len(log_times):
                parts.append(self._records(int(channel_id), log_times, payloads))
        if not parts:
            return
        low = min(int(p.times.min()) for p in parts)
        high = max(int(p.times.max()) for p in parts)
        if self._last_time is not None and low < self._last_time:
            raise ValueError(f"a block starting at log_time {low} after one ending at {self._last_time}: "
                             "blocks must not go back in time")
        self._last_time = high
        self._start_time = low if self._start_time is None else self._start_time
        self._end_time = high
        total = int(sum(int(p.sizes.sum()) for p in parts))
        self._turn = 1 - self._turn
        if len(self._buffers[self._turn]) < total:
            self._buffers[self._turn] = np.empty(total + total // 4, dtype=np.uint8)
        if len(self._scratch) < total:
            self._scratch = np.empty(total + total // 4, dtype=np.uint8)
        # the other buffer may still be compressing; this one was released by the _drain() before it
        data = self._buffers[self._turn][:total]
        channels, times, offsets = _merge(parts, data, self._scratch)
        index = {}
        for channel in _distinct(channels).tolist():
            mine = channels == channel
            entries = np.empty(int(mine.sum()), dtype=_INDEX_ENTRY)
            entries["log_time"] = times[mine]
            entries["offset"] = offsets[mine]
            index[int(channel)] = entries
        self._drain()
        self._pending = self._pool.submit(self._write_chunk, data, low, high, index)

    def _records(self, channel, log_times, payloads):
        """The message records of one channel's messages, with their sequence numbers."""
        n = len(log_times)
        header = np.zeros(n, dtype=_MESSAGE_HEADER)
        header["opcode"] = int(Opcode.MESSAGE)
        header["channel"] = channel
        header["sequence"] = (np.arange(n, dtype=np.int64) + self._sequence[channel]) & 0xFFFFFFFF
        header["log_time"] = log_times
        header["publish_time"] = log_times
        self._sequence[channel] += n
        self._counts[channel] += n
        if isinstance(payloads, np.ndarray):
            if payloads.ndim != 2 or payloads.dtype != np.uint8:
                raise ValueError(f"channel {channel}: payloads must be an (n, length) uint8 array")
            header["length"] = payloads.shape[1] + (2 + 4 + 8 + 8)
            return _Records(channel, log_times, header, np.ascontiguousarray(payloads))
        lengths = np.fromiter((len(p) for p in payloads), dtype=np.int64, count=n)
        header["length"] = lengths + (2 + 4 + 8 + 8)
        return _Records(channel, log_times, header, list(payloads), lengths)

    def _write_chunk(self, data, low, high, index):
        """On the worker thread: compress ``data`` and write the chunk record and its message indexes."""
        data = memoryview(data)
        compressed = self._compressor.compress(data)
        compression = b"zstd"
        length = 8 + 8 + 8 + 4 + 4 + len(compression) + 8 + len(compressed)
        chunk_start = self._position
        self._write(_CHUNK_HEADER.pack(int(Opcode.CHUNK), length, low, high, len(data), crc32(data))
                    + struct.pack("<I", len(compression)) + compression + struct.pack("<Q", len(compressed)))
        self._write(compressed)
        index_start = self._position
        offsets, blob = {}, []
        for channel in sorted(index):
            entries = index[channel]
            body = struct.pack("<HI", channel, entries.nbytes) + entries.tobytes()
            offsets[channel] = index_start + sum(len(b) for b in blob)
            blob.append(struct.pack("<BQ", int(Opcode.MESSAGE_INDEX), len(body)) + body)
        self._write(b"".join(blob))
        self._chunk_indexes.append(ChunkIndex(message_start_time=low, message_end_time=high,
                                              chunk_start_offset=chunk_start, chunk_length=index_start - chunk_start,
                                              message_index_offsets=offsets,
                                              message_index_length=self._position - index_start,
                                              compression="zstd", compressed_size=len(compressed),
                                              uncompressed_size=len(data)))

    def finish(self):
        """Write the last chunk, the data-section CRC, the summary section and the footer (the stream is left open)."""
        self._drain()
        self._pool.shutdown()
        DataEnd(self._crc).write(self._builder)  # the CRC of everything before this record
        self._flush()
        summary_start = self._position
        summary = RecordBuilder()
        offsets = []

        def group(opcode, records):
            begin = summary.count
            for record in records:
                record.write(summary)
            if records:
                offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                             group_length=summary.count - begin))

        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        group(Opcode.STATISTICS, [Statistics(
            attachment_count=len(self._attachment_indexes), channel_count=len(self._channels),
            channel_message_counts=dict(self._counts), chunk_count=len(self._chunk_indexes),
            message_count=sum(self._counts.values()), metadata_count=len(self._metadata_indexes),
            message_start_time=self._start_time or 0, message_end_time=self._end_time or 0,
            schema_count=len(self._schemas))])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        data = summary.end()
        # the summary CRC: from the summary's start through the footer's summary_offset_start field
        crc = crc32(data)
        crc = crc32(struct.pack("<BQQQ", int(Opcode.FOOTER), 20, summary_start, summary_offset_start), crc)
        self._write(data)
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc).write(
            self._builder)
        self._flush()
        self._write(MAGIC)


class _Records:
    """One channel's message records in a block: the packed headers and the payloads, either an
    ``(n, length)`` uint8 array (equal lengths: ``fixed``) or a list of bytes of ``lengths``."""

    __slots__ = ("channel", "times", "header", "payloads", "sizes", "fixed")

    def __init__(self, channel, times, header, payloads, lengths=None):
        self.channel, self.times, self.payloads = channel, times, payloads
        self.header = header.view(np.uint8).reshape(len(times), _MESSAGE_HEADER.itemsize)
        self.fixed = lengths is None
        self.sizes = (np.full(len(times), payloads.shape[1], dtype=np.int64) if self.fixed else lengths) + \
            _MESSAGE_HEADER.itemsize


def _rows_as_bytes(rows):
    """The rows of a 2-d uint8 array as a list of bytes (through a void view: no Python loop)."""
    rows = np.ascontiguousarray(rows)
    return rows.view(f"V{rows.shape[1]}").ravel().tolist()


def _copy(target, low, high, source, begin):
    """``target[low:high] = source[begin:begin + high - low]`` for each element of the arrays (by map())."""
    destinations = map(slice, low.tolist(), high.tolist())
    pieces = map(source.__getitem__, map(slice, begin.tolist(), (begin + high - low).tolist()))
    deque(map(target.__setitem__, destinations, pieces), maxlen=0)


def _distinct(values):
    """The distinct values of a 1-d integer array, sorted (np.unique without its import of numpy.ma)."""
    values = np.sort(values)
    return values[np.concatenate([[True], values[1:] != values[:-1]])] if len(values) else values


def _patterns(part_of, starts, frame_of, slot, parts):
    """Return ``(pattern_of, members)``: the pattern number of each frame and, per pattern, its parts in
    order. ``part_of`` is the part of each message (sorted), ``starts`` each frame's first message.

    A frame of up to a dozen messages (every frame of a plan) is coded as one integer, its parts as
    the digits of a number, all at once; a wider one (a batch of setpoints sent at one time, hundreds of
    messages) by the bytes of its parts through a dict, one frame at a time: a dense table of the
    widest frame's size would be frames x hundreds, and sorting its rows takes tens of seconds.
    """
    base = parts + 1
    lengths = np.diff(np.concatenate([starts, [len(part_of)]]))
    narrow = lengths * np.log2(base) < 62
    pattern_of = np.empty(len(starts), dtype=np.int64)
    members = []
    if narrow.any():
        width = int(lengths[narrow].max())
        mine = narrow[frame_of]
        rank = np.cumsum(narrow) - 1  # each narrow frame's row
        table = np.full((int(narrow.sum()), width), -1, dtype=np.int64)
        table[rank[frame_of[mine]], slot[mine]] = part_of[mine]
        code = np.zeros(len(table), dtype=np.int64)
        for column in range(width):
            code = code * base + (table[:, column] + 1)
        _, first, inverse = np.unique(code, return_index=True, return_inverse=True)
        pattern_of[narrow] = inverse.reshape(-1)
        members = [[int(p) for p in table[row] if p >= 0] for row in first.tolist()]
    if not narrow.all():
        keys = {}
        text = part_of.astype(np.int32).tobytes()
        stops = starts + lengths
        for frame in np.flatnonzero(~narrow).tolist():
            key = text[4 * int(starts[frame]):4 * int(stops[frame])]
            pattern_of[frame] = keys.setdefault(key, len(members) + len(keys))
        members += [np.frombuffer(key, dtype=np.int32).tolist() for key in keys]
    return pattern_of, members


def _merge(parts, out, scratch):
    """Write the records of all ``parts`` into ``out`` in log_time order (ties in channel order, then as
    given); return each message's ``(channels, log_times, offsets)`` in that order.

    One stable sort orders the messages. The gather copies whole *frames*: the messages that share a
    log_time. All frames of one *pattern* (which parts, in which order) whose parts have equal-length
    records are assembled at once in ``scratch`` as a ``(frames, bytes)`` array, a column block per
    message (numpy gathers of rows); only frames holding a variable-length message (the low-rate
    channels) are joined message by message. Then each run of consecutive frames of one pattern is
    one copy into ``out``.
    """
    times = np.concatenate([p.times for p in parts])
    channels = np.concatenate([np.full(len(p.times), p.channel, dtype=np.int64) for p in parts])
    part_of = np.concatenate([np.full(len(p.times), k, dtype=np.int64) for k, p in enumerate(parts)])
    row_of = np.concatenate([np.arange(len(p.times), dtype=np.int64) for p in parts])
    sizes = np.concatenate([p.sizes for p in parts])
    order = np.lexsort((channels, times))  # stable: equal (time, channel) keep the given order
    times, channels, part_of, row_of, sizes = (a[order] for a in (times, channels, part_of, row_of, sizes))
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    n = len(times)
    # frames: runs of equal log_time; a frame's pattern: the parts of its messages, in order
    starts = np.flatnonzero(np.concatenate([[True], times[1:] != times[:-1]]))
    frame_of = np.repeat(np.arange(len(starts)), np.diff(np.concatenate([starts, [n]])))
    slot = np.arange(n) - starts[frame_of]
    pattern_of, members_of = _patterns(part_of, starts, frame_of, slot, len(parts))
    changes = np.flatnonzero(np.concatenate([[True], pattern_of[1:] != pattern_of[:-1], [True]]))
    first_frame, stop_frame = changes[:-1], changes[1:]
    run_pattern = pattern_of[first_frame]
    # frames of a pattern whose parts all have equal-length records: in long runs (a high-rate
    # stretch), each part's consecutive rows are copied straight into place, header and payload;
    # in short ones all frames of the pattern are assembled at once in scratch as a (frames, bytes)
    # array (one gather of rows per part) and each run is then one copy
    assembled, direct, row_in_pattern, used = {}, {}, np.zeros(len(starts), dtype=np.int64), 0
    for k in _distinct(pattern_of).tolist():
        frames = np.flatnonzero(pattern_of == k)
        members = members_of[k]
        if not all(parts[p].fixed for p in members):
            continue
        size = sum(int(parts[p].sizes[0]) for p in members)
        if len(frames) >= 16 * np.count_nonzero(run_pattern == k):
            columns, layout = 0, []
            for slot, p in enumerate(members):
                for piece in (parts[p].header, parts[p].payloads):
                    layout.append((slot, piece, columns, columns + piece.shape[1]))
                    columns += piece.shape[1]
            direct[k] = (size, layout)
            continue
        row_in_pattern[frames] = np.arange(len(frames))
        block = scratch[used:used + len(frames) * size].reshape(len(frames), size)
        column = 0
        for slot, p in enumerate(members):
            rows = row_of[starts[frames] + slot]
            for piece in (parts[p].header, parts[p].payloads):
                np.take(piece, rows, axis=0, out=block[:, column:column + piece.shape[1]])
                column += piece.shape[1]
        assembled[k] = (used, size)
        used += block.size
    # the frames of the other patterns (holding a variable-length message): their records joined in
    # order, message by message (lists made by numpy and map(), not by a Python loop)
    copied = np.zeros(int(pattern_of.max()) + 1, dtype=bool)
    copied[list(assembled) + list(direct)] = True
    loose = np.flatnonzero(~copied[pattern_of[frame_of]])
    joined = b""
    if len(loose):
        pool, index = [], np.empty(2 * len(loose), dtype=np.int64)
        for k, p in enumerate(parts):
            mine = np.flatnonzero(part_of[loose] == k)
            if not len(mine):
                continue
            rows = row_of[loose[mine]]
            if p.fixed:  # whole records, and an empty second piece
                index[2 * mine] = len(pool) + np.arange(len(rows))
                index[2 * mine + 1] = -1
                pool += _rows_as_bytes(np.concatenate([p.header[rows], p.payloads[rows]], axis=1))
            else:
                index[2 * mine] = len(pool) + np.arange(len(rows))
                index[2 * mine + 1] = len(pool) + len(rows) + np.arange(len(rows))
                pool += _rows_as_bytes(p.header[rows])
                pool += map(p.payloads.__getitem__, rows.tolist())
        pool.append(b"")  # index -1
        joined = b"".join(map(pool.__getitem__, index.tolist()))
    # copy each run of consecutive frames of one pattern into place: from the parts (long runs), the
    # assembled frames or the joined ones
    frame_start = np.concatenate([offsets[starts], [int(offsets[-1] + sizes[-1])]])
    low, high = frame_start[first_frame], frame_start[stop_frame]
    is_direct, is_assembled = np.zeros(len(copied), dtype=bool), np.zeros(len(copied), dtype=bool)
    is_direct[list(direct)] = True
    is_assembled[list(assembled)] = True
    is_direct, is_assembled = is_direct[run_pattern], is_assembled[run_pattern]
    is_loose = ~(is_direct | is_assembled)
    target = memoryview(out)
    if is_assembled.any():  # from scratch: where the pattern's block begins + the run's first row
        begin = np.zeros(len(run_pattern), dtype=np.int64)
        for k, (start, size) in assembled.items():
            mine = run_pattern == k
            begin[mine] = start + row_in_pattern[first_frame[mine]] * size
        _copy(target, low[is_assembled], high[is_assembled], memoryview(scratch), begin[is_assembled])
    if is_loose.any():  # from the joined frames, which hold the loose runs one after the other
        lengths = (high - low)[is_loose]
        _copy(target, low[is_loose], high[is_loose], memoryview(joined),
              np.concatenate([[0], np.cumsum(lengths)[:-1]]))
    for run in np.flatnonzero(is_direct).tolist():
        size, layout = direct[int(run_pattern[run])]
        frames = int(stop_frame[run] - first_frame[run])
        frame = out[int(low[run]):int(high[run])].reshape(frames, size)
        first = int(starts[first_frame[run]])
        for slot, piece, left, right in layout:
            row = int(row_of[first + slot])
            frame[:, left:right] = piece[row:row + frames]
    return channels, times, offsets
