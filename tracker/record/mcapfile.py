"""An MCAP file read record by record with every check the format allows (MCAP: https://mcap.dev/spec).

What :class:`McapFile` verifies, and refuses with one line ``RecordingError("FILE: chunk at byte N: ...")``:

- the summary section against the Footer's CRC (0: "not written", then not checked);
- each chunk: its compressed size, its declared ``uncompressed_size`` against :data:`MAX_CHUNK_BYTES`
  and :data:`MAX_CHUNK_RATIO` times the compressed size (refused *before* decompressing: a few
  kilobytes of zstd can declare gigabytes of zeros), the zstd frame's own content size against that
  declaration, a decompression that never produces more than the declared size (zstd, lz4 or none),
  and the CRC-32 of the uncompressed records (0: not written);
- the data section (every byte from the leading magic up to the DataEnd record) against DataEnd's CRC,
  read in blocks of :data:`BLOCK_BYTES` as the records are walked (:meth:`McapFile.data_section`);
- every record's length against the bytes that remain (a bogus length is a truncated record, never a
  read past the file or an allocation of what it claims).

A file that ends before its summary (a live recording cut by SIGKILL or a power cut) is read by
:meth:`McapFile.scan`: a linear walk of the data section that keeps every whole record and stops at the
first one cut short. The records come back as the ``mcap`` package's record classes (``Schema``,
``Channel``, ``ChunkIndex``, ``Metadata``, ...), parsed here. Reads go through ``os.pread``, so a
reader thread and the caller share the file without sharing an offset.
"""

from collections import defaultdict
from dataclasses import dataclass, field
import os

from mcap.records import ChunkIndex
import numpy as np

from tracker.exceptions import RecordingError
from tracker.record.mcaprecords import (
    ATTACHMENT,
    ATTACHMENT_INDEX,
    BLOCK_BYTES,
    CHANNEL,
    CHUNK,
    CHUNK_INDEX,
    DATA_END,
    FOOTER,
    FOOTER_BYTES,
    HEADER,
    INDEX_ENTRY,
    MAGIC,
    MAX_CHUNK_BYTES,
    MESSAGE,
    MESSAGE_FIELDS,
    MESSAGE_HEADER,
    MESSAGE_INDEX,
    METADATA,
    METADATA_INDEX,
    NAMES,
    RECORD,
    SCHEMA,
    STATISTICS,
    BadRecord,
    Fields,
    chunk_messages,
    crc32,
    decode_chunk,
    parse,
)


@dataclass
class Contents:
    """What an MCAP file holds, from its summary or from a scan of its data section.

    ``schemas`` and ``channels`` by id, ``chunks`` the ChunkIndex of each chunk in file order;
    ``entries`` (a scan only) chunk offset -> {channel id: (log_time, offset) index entries};
    ``counts`` messages per channel id (None when the summary has no Statistics); ``metadata`` the
    Metadata records (a scan) or ``metadata_at`` their ``(offset, length)`` (a summary), likewise
    ``attachments_at``; ``loose`` the messages outside chunks (a scan): channel id -> ``[(log_time,
    payload)]``. A scan of a file cut short says ``recovered``: ``(bytes ignored at the end, the last
    log time of a whole chunk or None)``.
    """

    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    chunks: list = field(default_factory=list)
    entries: dict = None
    counts: dict = None
    metadata: list = None
    metadata_at: list = field(default_factory=list)
    attachments_at: list = field(default_factory=list)
    loose: dict = field(default_factory=lambda: defaultdict(list))
    recovered: tuple = None
    data_end: int = None  # where the data section ends (a summary's start)


class McapFile:
    """An MCAP file open for verified reading: ``header``, ``summary`` (:class:`Contents`, or None when
    the file has none), :meth:`data_section`, :meth:`scan`, :meth:`record_at`, :meth:`chunk_at`."""

    def __init__(self, path):
        self.path = path
        try:
            self.fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)  # a FIFO must not block the open
        except OSError as exc:
            raise RecordingError(f"{path}: cannot read: {exc.strerror or exc}") from None
        try:
            import stat

            info = os.fstat(self.fd)
            if not stat.S_ISREG(info.st_mode):
                raise RecordingError(f"{path}: not a regular file")
            self.size = info.st_size
            if self.read(0, 8) != MAGIC:
                raise RecordingError(f"{path}: not a readable MCAP file (no MCAP magic at byte 0)")
            opcode, self.header = self.record_at(8)
            if opcode != HEADER:
                raise RecordingError(f"{path}: record at byte 8: a {self._name(opcode)} record, not the Header")
            self.summary = self._summary()
        except BaseException:
            os.close(self.fd)
            raise

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    @staticmethod
    def _name(opcode):
        return NAMES.get(opcode, f"opcode 0x{opcode:02x}")

    def read(self, offset, n):
        """``n`` bytes at ``offset`` (fewer at the end of the file)."""
        try:
            return os.pread(self.fd, n, offset)
        except OSError as exc:
            raise RecordingError(f"{self.path}: cannot read at byte {offset}: {exc.strerror or exc}") from None

    def record_at(self, offset, limit=None, parsed=True):
        """Return ``(opcode, record)`` of the record at ``offset`` (``parsed=False``: its content bytes),
        which must end by ``limit`` (default: the end of the file)."""
        limit = self.size if limit is None else limit
        head = self.read(offset, 9) if 0 <= offset <= limit - 9 else b""
        if len(head) < 9:
            raise RecordingError(f"{self.path}: record at byte {offset}: past the end of its section or file")
        opcode, length = RECORD.unpack(head)
        if length > limit - offset - 9:
            raise RecordingError(f"{self.path}: record at byte {offset}: a {self._name(opcode)} of {length} bytes runs "
                                 f"past the end of its section or file (byte {limit})")
        if opcode == CHUNK and length > 2 * MAX_CHUNK_BYTES:
            raise RecordingError(f"{self.path}: chunk at byte {offset}: {length} bytes compressed, over what tracker "
                                 "reads in one chunk")
        content = self.read(offset + 9, length)
        if not parsed:
            return opcode, content
        try:
            return opcode, parse(opcode, content)
        except BadRecord as exc:
            raise RecordingError(f"{self.path}: record at byte {offset}: {self._name(opcode)}: {exc}") from None

    def chunk_at(self, index):
        """``(records, start, end)`` of the chunk of ``ChunkIndex`` ``index`` (:func:`decode_chunk`)."""
        return decode_chunk(self.path, index.chunk_start_offset, self.chunk_content(index))

    def chunk_content(self, index):
        """The stored (compressed) content of the Chunk record ``ChunkIndex`` ``index`` points at, checked to be
        a chunk of the length the index says."""
        opcode, content = self.record_at(index.chunk_start_offset, parsed=False)
        if opcode != CHUNK or 9 + len(content) != index.chunk_length:
            raise RecordingError(f"{self.path}: chunk at byte {index.chunk_start_offset}: the chunk index points at a "
                                 f"{self._name(opcode)} record of {9 + len(content)} bytes, not a chunk of "
                                 f"{index.chunk_length}")
        return content

    def _summary(self):
        """The summary section, CRC-checked, as :class:`Contents`; None when the file has no Footer (cut
        short) or a Footer without a summary."""
        footer_at = self.size - 8 - FOOTER_BYTES
        if footer_at < 8 or self.read(self.size - 8, 8) != MAGIC:
            return None
        opcode, footer = self.record_at(footer_at, self.size - 8)
        if opcode != FOOTER:
            raise RecordingError(f"{self.path}: record at byte {footer_at}: a {self._name(opcode)} where the Footer "
                                 "should be (before the closing magic)")
        start, offsets_start, crc = footer
        if start == 0:
            return None
        if not 8 < start <= footer_at or not (offsets_start == 0 or start <= offsets_start <= footer_at):
            raise RecordingError(f"{self.path}: the Footer points at byte {start} / {offsets_start}, outside the file")
        section = self.read(start, footer_at - start)
        if crc:
            check = crc32(self.read(footer_at, 9 + 16), crc32(section))
            if check != crc:
                raise RecordingError(f"{self.path}: the summary's CRC is {check:08x}, the Footer says {crc:08x} "
                                     "(the file is damaged)")
        contents = Contents(metadata=None)
        end, at = (offsets_start or footer_at) - start, 0
        while at < end:
            if end - at < 9:
                raise RecordingError(f"{self.path}: record at byte {start + at}: cut short in the summary")
            opcode, length = RECORD.unpack_from(section, at)
            if length > end - at - 9:
                raise RecordingError(f"{self.path}: record at byte {start + at}: a {self._name(opcode)} of {length} "
                                     "bytes runs past the summary")
            if opcode in (SCHEMA, CHANNEL, CHUNK_INDEX, STATISTICS, METADATA_INDEX, ATTACHMENT_INDEX):
                try:
                    record = parse(opcode, memoryview(section)[at + 9:at + 9 + length])
                except BadRecord as exc:
                    raise RecordingError(f"{self.path}: record at byte {start + at}: {self._name(opcode)}: {exc}") \
                        from None
                if opcode == SCHEMA:
                    contents.schemas[record.id] = record
                elif opcode == CHANNEL:
                    contents.channels[record.id] = record
                elif opcode == CHUNK_INDEX:
                    contents.chunks.append(record)
                elif opcode == STATISTICS:
                    contents.counts = dict(record.channel_message_counts)
                else:
                    (contents.metadata_at if opcode == METADATA_INDEX else contents.attachments_at).append(record)
            at += 9 + length
        contents.chunks.sort(key=lambda c: c.chunk_start_offset)
        contents.data_end = start  # the data section (DataEnd included) ends where the summary starts
        return contents

    def data_section(self, keep, end=None, recover=False):
        """Walk the data section from the Header to DataEnd, checking DataEnd's CRC; yield ``(offset,
        opcode, content)`` of the records whose opcode is in ``keep`` (the others are read in blocks for
        the CRC and dropped). ``end``: where the section must end (the summary's start).

        ``recover``: a file cut short (a record that runs past the end, no DataEnd) ends the walk there
        and sets ``self.cut_at`` to the first byte not read; otherwise that is an error.
        """
        crc, at = crc32(self.read(0, 8)), 8
        limit = self.size if end is None else end
        self.cut_at = None
        while True:
            head = self.read(at, 9) if at <= limit - 9 else b""
            opcode, length = RECORD.unpack(head) if len(head) == 9 else (None, None)
            if opcode is None or length > limit - at - 9:
                if recover:
                    self.cut_at = at
                    return
                what = "the file ends" if opcode is None else f"a {self._name(opcode)} of {length} bytes runs past it"
                raise RecordingError(f"{self.path}: record at byte {at}: {what} before the data section's DataEnd")
            if opcode == DATA_END:
                _, expected = self.record_at(at, limit)
                if expected and crc != expected:
                    raise RecordingError(f"{self.path}: the data section's CRC is {crc:08x}, DataEnd says "
                                         f"{expected:08x} (the file is damaged)")
                self.data_end = at
                return
            if opcode == 0 or (opcode in (FOOTER, HEADER) and at != 8):
                raise RecordingError(f"{self.path}: record at byte {at}: a {self._name(opcode)} inside the data "
                                     "section")
            if opcode in keep:
                if opcode == CHUNK and length > 2 * MAX_CHUNK_BYTES:
                    raise RecordingError(f"{self.path}: chunk at byte {at}: {length} bytes compressed, over what "
                                         "tracker reads in one chunk")
                record = self.read(at, 9 + length)
                crc = crc32(record, crc)
                yield at, opcode, memoryview(record)[9:]
            else:
                for block in range(at, at + 9 + length, BLOCK_BYTES):
                    crc = crc32(self.read(block, min(BLOCK_BYTES, at + 9 + length - block)), crc)
            at += 9 + length

    def scan(self):
        """Return the :class:`Contents` of the data section read in order (no summary needed): each whole
        chunk decoded and checked once, its messages indexed by :func:`chunk_messages` (or by the message
        index records after it when they cover exactly its messages). A file cut short ends at its last
        whole record (``Contents.recovered``)."""
        contents = Contents(entries={}, counts=defaultdict(int), metadata=[])
        pending = None  # the last chunk: (offset, ChunkIndex, records), until its message indexes are read
        indexes = {}
        last_time = None
        walk = self.data_section({SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX, METADATA, ATTACHMENT},
                                 recover=True)
        for offset, opcode, content in walk:
            if opcode == MESSAGE_INDEX and pending is not None:
                f = Fields(content)
                try:
                    channel, entries = f.u16(), f.sub()
                except BadRecord as exc:
                    raise RecordingError(f"{self.path}: record at byte {offset}: MessageIndex: {exc}") from None
                count, remainder = divmod(entries.end - entries.at, 16)
                if not remainder:
                    indexes[channel] = np.frombuffer(content, INDEX_ENTRY, count, entries.at)
                continue
            if pending is not None:
                last_time = self._index_chunk(contents, *pending, indexes, last_time)
                pending, indexes = None, {}
            try:
                if opcode == CHUNK:
                    records, start, end = decode_chunk(self.path, offset, content)
                    pending = (offset, 9 + len(content), records, start, end)
                elif opcode == MESSAGE:
                    if len(content) < MESSAGE_FIELDS.size:
                        raise BadRecord("shorter than a message's header")
                    channel, _, log_time, _ = MESSAGE_FIELDS.unpack_from(content)
                    contents.loose[channel].append((log_time, bytes(content[MESSAGE_FIELDS.size:])))
                    contents.counts[channel] += 1
                elif opcode == SCHEMA or opcode == CHANNEL:
                    record = parse(opcode, content)
                    (contents.schemas if opcode == SCHEMA else contents.channels)[record.id] = record
                elif opcode == METADATA:
                    contents.metadata.append(parse(opcode, content))
                elif opcode == ATTACHMENT:
                    parse(opcode, content)  # its CRC
                    contents.attachments_at.append((offset, 9 + len(content)))
            except BadRecord as exc:
                raise RecordingError(f"{self.path}: record at byte {offset}: {self._name(opcode)}: {exc}") from None
        if pending is not None:
            last_time = self._index_chunk(contents, *pending, indexes, last_time)
        if self.cut_at is not None:
            contents.recovered = (self.size - self.cut_at, last_time)
            # without DataEnd's CRC only the order tells a record spliced in: chunks come in time order
            ends = [(c.message_start_time, c.message_end_time, c.chunk_start_offset) for c in contents.chunks]
            for (_, end, _), (start, _, offset) in zip(ends, ends[1:]):
                if start < end:
                    raise RecordingError(f"{self.path}: chunk at byte {offset}: starts before the chunk before it "
                                         "ends, in a file cut short (no DataEnd to check): cannot tell what is missing")
        return contents

    def _index_chunk(self, contents, offset, length, records, start, end, indexes, last_time):
        """Add a decoded chunk to ``contents``: its entries from its message indexes when they tile its
        records exactly (checked with numpy), else from a walk of the records. Returns the last log time."""
        entries = None
        if indexes:
            offsets = np.concatenate([e["offset"] for e in indexes.values()]).astype(np.int64)
            owner = np.concatenate([np.full(len(e), c) for c, e in indexes.items()])
            order = np.argsort(offsets, kind="stable")
            offsets, owner = offsets[order], owner[order]
            view = np.frombuffer(records, dtype=np.uint8)
            if (len(offsets) and offsets[0] == 0 and offsets[-1] <= len(view) - MESSAGE_HEADER.itemsize
                    and np.all(np.diff(offsets) > 0)):
                header = view[offsets[:, None] + np.arange(MESSAGE_HEADER.itemsize)].view(MESSAGE_HEADER)[:, 0]
                ends = offsets + 9 + header["length"].astype(np.int64)
                if (np.all(header["opcode"] == MESSAGE) and np.all(header["channel"] == owner)
                        and np.array_equal(ends[:-1], offsets[1:]) and ends[-1] == len(view)):
                    entries = indexes  # every record of the chunk is a message its indexes name
        if entries is None:
            schemas, channels, entries = chunk_messages(self.path, offset, records)
            contents.schemas.update((s.id, s) for s in schemas)
            contents.channels.update((c.id, c) for c in channels)
        contents.entries[offset] = entries
        for channel, index in entries.items():
            contents.counts[channel] += len(index)
        contents.chunks.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=offset, chunk_length=length,
            message_index_offsets={c: 0 for c in entries}, message_index_length=0, compression="",
            compressed_size=0, uncompressed_size=len(records)))
        return end if last_time is None else max(last_time, end)

    def metadata(self, contents):
        """The Metadata records of ``contents`` (read through the summary's indexes, or as scanned)."""
        if contents.metadata is not None:
            return contents.metadata
        out = []
        for offset, length in contents.metadata_at:
            opcode, record = self.record_at(offset, offset + length)
            if opcode != METADATA:
                raise RecordingError(f"{self.path}: record at byte {offset}: a metadata index points at a "
                                     f"{self._name(opcode)} record")
            out.append(record)
        return out

    def attachments(self, contents):
        """Yield the Attachment records of ``contents`` (each CRC-checked when it has one)."""
        for offset, length in contents.attachments_at:
            opcode, record = self.record_at(offset, offset + length)
            if opcode != ATTACHMENT:
                raise RecordingError(f"{self.path}: record at byte {offset}: an attachment index points at a "
                                     f"{self._name(opcode)} record")
            yield record
