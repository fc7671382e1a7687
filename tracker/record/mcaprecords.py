"""MCAP records parsed and checked (MCAP: https://mcap.dev/spec): :func:`parse` of one record's content into
the ``mcap`` package's record classes, :func:`decode_chunk` (bounded decompression, the CRC of the records)
and :func:`chunk_messages` (a chunk's messages by channel). :mod:`tracker.record.mcapfile` reads a file
with them; every bound is explained there.
"""

from collections import defaultdict
import struct

from mcap.records import Attachment, Channel, ChunkIndex, Header, Metadata, Schema, Statistics
import numpy as np

from tracker.exceptions import RecordingError

try:  # ISA-L's CRC-32, the same as zlib's (tests/test_reading.py): 6.6x faster than zlib 1.2.13's here
    from isal.isal_zlib import crc32
except ImportError:  # a platform without isal's wheels: zlib's (1.4 s more CPU at 1 kHz, bench_read.py)
    from zlib import crc32

MAGIC = b"\x89MCAP0\r\n"
(HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX, CHUNK_INDEX, ATTACHMENT, ATTACHMENT_INDEX,
 STATISTICS, METADATA, METADATA_INDEX, SUMMARY_OFFSET, DATA_END) = range(0x01, 0x10)
NAMES = {HEADER: "Header", FOOTER: "Footer", SCHEMA: "Schema", CHANNEL: "Channel", MESSAGE: "Message",
          CHUNK: "Chunk", MESSAGE_INDEX: "MessageIndex", CHUNK_INDEX: "ChunkIndex", ATTACHMENT: "Attachment",
          ATTACHMENT_INDEX: "AttachmentIndex", STATISTICS: "Statistics", METADATA: "Metadata",
          METADATA_INDEX: "MetadataIndex", SUMMARY_OFFSET: "SummaryOffset", DATA_END: "DataEnd"}
# A tracker chunk holds one block of messages: at 1 kHz at most 7.1 MB uncompressed, 5.7 to 76 times its
# compressed size (benchmarks/bench_read.py's pass); zstd can reach ~32,000 on zeros. The bounds are
# generous for any real recording and refuse a bomb before a byte of it is decompressed.
MAX_CHUNK_BYTES = 256 << 20
MAX_CHUNK_RATIO = 1024
BLOCK_BYTES = 8 << 20  # what the data-section CRC reads at a time of records it does not keep
RECORD = struct.Struct("<BQ")  # opcode, length
FOOTER_BYTES = 1 + 8 + 20  # the Footer record: opcode, length, summary_start, summary_offset_start, crc
MESSAGE_FIELDS = struct.Struct("<HIQQ")  # channel, sequence, log_time, publish_time
INDEX_ENTRY = np.dtype([("log_time", "<u8"), ("offset", "<u8")])
MESSAGE_HEADER = np.dtype([("opcode", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                            ("log_time", "<u8"), ("publish_time", "<u8")])


class BadRecord(Exception):
    """A record's content does not parse (the caller says which record, where)."""


class Fields:
    """The fields of one record's content, read in the order the spec lays them out (little endian)."""

    __slots__ = ("data", "at", "end")

    def __init__(self, data, at=0, end=None):
        self.data, self.at, self.end = data, at, len(data) if end is None else end

    def take(self, n):
        if n > self.end - self.at:
            raise BadRecord(f"a field of {n} bytes runs past the record's end ({self.end - self.at} left)")
        self.at += n
        return self.data[self.at - n:self.at]

    def unpack(self, fmt):
        return struct.unpack_from(fmt, self.take(struct.calcsize(fmt)))

    def u16(self):
        return self.unpack("<H")[0]

    def u32(self):
        return self.unpack("<I")[0]

    def u64(self):
        return self.unpack("<Q")[0]

    def string(self):
        raw = bytes(self.take(self.u32()))
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError:
            raise BadRecord(f"a string is not UTF-8 ({raw[:40]!r})") from None

    def blob(self, width="<I"):
        return bytes(self.take(self.unpack(width)[0]))

    def rest(self):
        return self.take(self.end - self.at)

    def sub(self):
        """The fields of a map or array (a u32 byte length, then its entries)."""
        n = self.u32()
        start = self.at
        self.take(n)
        return Fields(self.data, start, start + n)

    def string_map(self):
        entries, out = self.sub(), {}
        while entries.at < entries.end:
            key = entries.string()
            out[key] = entries.string()
        return out

    def u16_u64_map(self):
        entries, out = self.sub(), {}
        if (entries.end - entries.at) % 10:
            raise BadRecord("a map of u16 to u64 is not a whole number of entries")
        while entries.at < entries.end:
            key = entries.u16()
            out[key] = entries.u64()
        return out


def parse(opcode, content):
    """Return the record of ``opcode`` read from ``content`` (its bytes after opcode and length) as the
    ``mcap`` package's record class, or a tuple for the few tracker keeps as such; :class:`BadRecord` if it
    does not parse. Fields after those the spec names (a later version's) are ignored."""
    f = Fields(content)
    if opcode == HEADER:
        return Header(profile=f.string(), library=f.string())
    if opcode == SCHEMA:
        return Schema(id=f.u16(), name=f.string(), encoding=f.string(), data=f.blob())
    if opcode == CHANNEL:
        return Channel(id=f.u16(), schema_id=f.u16(), topic=f.string(), message_encoding=f.string(),
                       metadata=f.string_map())
    if opcode == CHUNK_INDEX:
        return ChunkIndex(message_start_time=f.u64(), message_end_time=f.u64(), chunk_start_offset=f.u64(),
                          chunk_length=f.u64(), message_index_offsets=f.u16_u64_map(),
                          message_index_length=f.u64(), compression=f.string(), compressed_size=f.u64(),
                          uncompressed_size=f.u64())
    if opcode == STATISTICS:
        return Statistics(message_count=f.u64(), schema_count=f.u16(), channel_count=f.u32(),
                          attachment_count=f.u32(), metadata_count=f.u32(), chunk_count=f.u32(),
                          message_start_time=f.u64(), message_end_time=f.u64(),
                          channel_message_counts=f.u16_u64_map())
    if opcode == METADATA:
        return Metadata(name=f.string(), metadata=f.string_map())
    if opcode in (METADATA_INDEX, ATTACHMENT_INDEX):
        return (f.u64(), f.u64())  # offset, length (of the record it points at)
    if opcode == ATTACHMENT:
        log_time, create_time, name, media_type, data = f.u64(), f.u64(), f.string(), f.string(), f.blob("<Q")
        expected = f.u32()
        if expected and crc32(content[:f.at - 4]) != expected:
            raise BadRecord(f"its CRC is {crc32(content[:f.at - 4]):08x}, the record says {expected:08x}")
        return Attachment(log_time=log_time, create_time=create_time, name=name, media_type=media_type, data=data)
    if opcode == DATA_END:
        return f.u32()
    if opcode == FOOTER:
        return (f.u64(), f.u64(), f.u32())
    raise BadRecord(f"no parser for opcode 0x{opcode:02x}")


def decode_chunk(path, offset, content, out=None):
    """Return ``(records, message_start_time, message_end_time)``: the uncompressed records (bytes) of the
    Chunk record at byte ``offset`` whose content is ``content``, every bound and CRC checked (module
    docstring). Raises :class:`RecordingError` ``"FILE: chunk at byte N: ..."``.

    ``out``: a function of the declared size (called once the size is known to be within the bounds)
    that returns a writable uint8 array of at least that size, to decompress a zstd frame that states its
    size into (then ``records`` is a memoryview of its first bytes): a reader of many chunks reuses a few
    such buffers instead of touching fresh memory for each chunk (a page fault per 4 KiB)."""
    where = f"{path}: chunk at byte {offset}"
    f = Fields(content)
    try:
        start, end, size, crc = f.u64(), f.u64(), f.u64(), f.u32()
        compression = f.string()
        body = f.take(f.u64())
    except BadRecord as exc:
        raise RecordingError(f"{where}: {exc}") from None
    if compression == "":
        if size != len(body):
            raise RecordingError(f"{where}: holds {len(body)} bytes uncompressed, its header says {size}")
        records = bytes(body)
    else:
        if size > MAX_CHUNK_RATIO * max(len(body), 1):
            raise RecordingError(f"{where}: declares {size} bytes uncompressed from {len(body)} compressed, over "
                                 f"{MAX_CHUNK_RATIO} times (a decompression bomb? refused before decompressing)")
        if size > MAX_CHUNK_BYTES:
            raise RecordingError(f"{where}: declares {size} bytes uncompressed, over the {MAX_CHUNK_BYTES} "
                                 "tracker reads in one chunk (refused before decompressing)")
        records = _decompress(where, compression, body, size, out)
    if len(records) != size:
        raise RecordingError(f"{where}: decompresses to {len(records)} bytes, its header says {size}")
    if crc and crc32(records) != crc:
        raise RecordingError(f"{where}: the CRC of its records is {crc32(records):08x}, the chunk says "
                             f"{crc:08x} (the file is damaged)")
    return records, start, end


def _decompress(where, compression, body, size, out=None):
    """At most ``size + 1`` bytes of ``body`` decompressed (one more tells "longer than declared"); into
    ``out`` (:func:`decode_chunk`) when it can."""
    try:
        if compression == "zstd":
            import zstandard

            try:
                content_size = zstandard.frame_content_size(body)
                if content_size >= 0:
                    if content_size != size:
                        raise RecordingError(f"{where}: its zstd frame holds {content_size} bytes, the chunk says "
                                             f"{size}")
                    if out is not None:
                        return _zstd_into(body, memoryview(out(size))[:size])
                    return zstandard.ZstdDecompressor().decompress(body)  # exactly content_size
                # no content size in the frame (a streaming writer): read at most size + 1 bytes of its output
                reader = zstandard.ZstdDecompressor().stream_reader(bytes(body), read_across_frames=True)
                parts, total = [], 0
                while total <= size:
                    part = reader.read(min(size + 1 - total, 1 << 22))
                    if not part:
                        break
                    parts.append(part)
                    total += len(part)
                return b"".join(parts)
            except zstandard.ZstdError as exc:
                raise RecordingError(f"{where}: zstd: {exc}") from None
        if compression == "lz4":
            import lz4.frame

            try:
                decompressor = lz4.frame.LZ4FrameDecompressor()
                records = decompressor.decompress(bytes(body), max_length=size + 1)
            except RuntimeError as exc:  # lz4's errors
                raise RecordingError(f"{where}: lz4: {exc}") from None
            if len(records) == size and not decompressor.eof:
                raise RecordingError(f"{where}: its lz4 frame holds more than the {size} bytes the chunk says")
            return records
    except MemoryError:
        raise RecordingError(f"{where}: not enough memory to decompress its {size} bytes") from None
    raise RecordingError(f"{where}: compression {compression!r} is not supported (zstd, lz4 or none)")


def _zstd_into(body, view):
    """Decompress the zstd frame ``body`` into ``view`` (as many bytes as it has); return the filled part."""
    import zstandard

    reader = zstandard.ZstdDecompressor().stream_reader(body)
    filled = 0
    while filled < len(view):
        n = reader.readinto(view[filled:])
        if not n:
            break
        filled += n
    return view[:filled]


def _walk(records, where):
    """Yield ``(at, opcode, length)`` of the records of a chunk, each checked to lie within ``records``.

    Only Schema, Channel and Message records belong in a chunk; another known opcode (or 0) is an
    error, an unknown one (a later version's, or a private record) is skipped, as the spec says."""
    at, n = 0, len(records)
    unpack = RECORD.unpack_from
    while at < n:
        if n - at < 9:
            raise RecordingError(f"{where}: a record is cut short at byte {at} of its records")
        opcode, length = unpack(records, at)
        if length > n - at - 9:
            raise RecordingError(f"{where}: a record of {length} bytes at byte {at} of its records runs past them")
        if opcode == MESSAGE and length < MESSAGE_FIELDS.size:
            raise RecordingError(f"{where}: a message record of {length} bytes at byte {at}: too short")
        if opcode == 0 or (opcode in NAMES and opcode not in (SCHEMA, CHANNEL, MESSAGE)):
            raise RecordingError(f"{where}: a record with opcode 0x{opcode:02x} at byte {at} of its records "
                                 f"({NAMES.get(opcode, 'none')}: not a record of a chunk)")
        yield at, opcode, length
        at += 9 + length


def _definition(where, opcode, records, at, length):
    try:
        return parse(opcode, records[at + 9:at + 9 + length])
    except BadRecord as exc:
        raise RecordingError(f"{where}: the {NAMES[opcode]} record at byte {at} of its records: {exc}") from None


def chunk_messages(path, offset, records):
    """Return ``(schemas, channels, entries)`` of a chunk's uncompressed ``records``: the Schema and
    Channel records it holds and, per channel id, its messages' ``(log_time, offset)`` (the message
    index's layout, ``INDEX_ENTRY``) in record order. A walk of the records, one step each."""
    where = f"{path}: chunk at byte {offset}"
    schemas, channels, found = [], [], defaultdict(list)
    unpack = MESSAGE_FIELDS.unpack_from
    for at, opcode, length in _walk(records, where):
        if opcode == MESSAGE:
            channel, _, log_time, _ = unpack(records, at + 9)
            found[channel].append((log_time, at))
        elif opcode in (SCHEMA, CHANNEL):
            (schemas if opcode == SCHEMA else channels).append(_definition(where, opcode, records, at, length))
    return schemas, channels, {c: np.array(e, dtype=INDEX_ENTRY) for c, e in found.items()}


def message_records(path, offset, records):
    """Return the Message records (``mcap.records.Message``) of a chunk's uncompressed ``records``, in order."""
    from mcap.records import Message

    where = f"{path}: chunk at byte {offset}"
    unpack, out = MESSAGE_FIELDS.unpack_from, []
    for at, opcode, length in _walk(records, where):
        if opcode == MESSAGE:
            channel, sequence, log_time, publish_time = unpack(records, at + 9)
            out.append(Message(channel_id=channel, sequence=sequence, log_time=log_time, publish_time=publish_time,
                               data=bytes(records[at + 9 + MESSAGE_FIELDS.size:at + 9 + length])))
    return out
