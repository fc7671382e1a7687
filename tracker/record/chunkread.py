"""The chunks of a recording for :func:`tracker.record.read.read_trajectory`: found, read in file order,
decompressed on worker threads into a few reused buffers, and their messages gathered as rows.

Why reused buffers: on this kind of machine (a virtual one) the kernel hands out fresh memory at about
1.2 GB/s (a page fault per 4 KiB, the page zeroed), slower than zstd decompresses (1.7 GB/s of output).
A 1 kHz pass is 336 MB of records in protobuf (1.1 GB in JSON): decompressed each into fresh memory, the
faults cost as much as the decompression. A chunk's buffer goes back to the :class:`Buffers` once every
row of it is decoded. ``benchmarks/bench_read.py --aim`` measures the whole route.

Every check of :mod:`tracker.record.mcapfile` is kept: the walk of the data section in order, every byte
in DataEnd's CRC; each chunk's bounds and CRC (:func:`~tracker.record.mcaprecords.decode_chunk`).
"""

import struct
import threading

import numpy as np

from tracker.exceptions import RecordingError
from tracker.record.mcapfile import CHUNK
from tracker.record.mcaprecords import INDEX_ENTRY, decode_chunk


def message_indexes(mcap, chunk, mine, path):
    """The ``(log_time, offset)`` entries of the channels ``mine`` in a chunk's message index records."""
    start = chunk.chunk_start_offset + chunk.chunk_length
    if start > mcap.size or chunk.message_index_length > mcap.size - start:
        raise RecordingError(f"{path}: chunk at byte {chunk.chunk_start_offset}: its message indexes lie outside the "
                             "file")
    region = mcap.read(start, chunk.message_index_length)
    entries = {}
    for channel in mine:
        at = chunk.message_index_offsets[channel] - start
        if not 0 <= at <= len(region) - 15:
            raise RecordingError(f"{path}: a bad message index at offset {start + at}")
        opcode, _, channel_id, size = struct.unpack_from("<BQHI", region, at)
        if opcode != 0x07 or channel_id != channel or at + 15 + size > len(region) or size % 16:
            raise RecordingError(f"{path}: a bad message index at offset {start + at}")
        entries[channel] = np.frombuffer(region, dtype=INDEX_ENTRY, count=size // 16, offset=at + 15)
    return entries


def compressed_in_order(mcap, contents, chunks, verify):
    """Yield ``(offset, content)`` of each Chunk record of ``chunks`` (``ChunkIndex`` records, in file order),
    content as stored (compressed); the generator ends once the whole walk is checked.

    ``verify`` (a summary's chunks): the data section is walked from its start to DataEnd, every byte in
    the CRC, and the chunks are yielded as the walk meets them; the end comes after DataEnd's CRC is
    checked. Otherwise (a scan checked it already) each chunk is read where its index says.
    """
    if not verify:
        for chunk in chunks:
            yield chunk.chunk_start_offset, mcap.chunk_content(chunk)
        return
    order = [chunk.chunk_start_offset for chunk in chunks]
    wanted = {chunk.chunk_start_offset: chunk for chunk in chunks}
    seen = 0
    for offset, _, content in mcap.data_section({CHUNK}, end=contents.data_end):
        chunk = wanted.get(offset)
        if chunk is None:
            continue
        if 9 + len(content) != chunk.chunk_length or offset != order[seen]:
            raise RecordingError(f"{mcap.path}: chunk at byte {offset}: {9 + len(content)} bytes, the summary's chunk "
                                 f"index says {chunk.chunk_length} at byte {order[seen]}")
        seen += 1
        yield offset, content
    if seen != len(order):
        raise RecordingError(f"{mcap.path}: chunk at byte {order[seen]}: the summary's chunk index points "
                             "where no chunk starts")


class Buffers:
    """Byte buffers (uint8 arrays) to decompress chunks into, lent and given back; thread-safe. A buffer
    too small for a chunk is replaced by a larger one; none is ever waited for (the pool grows)."""

    def __init__(self):
        self._free, self._lock = [], threading.Lock()

    def take(self, size):
        with self._lock:
            buffer = self._free.pop() if self._free else None
        if buffer is None or len(buffer) < size:
            buffer = np.empty(size, dtype=np.uint8)
        return buffer

    def give(self, buffer):
        if buffer is not None:
            with self._lock:
                self._free.append(buffer)


def decompressed(path, offset, content, buffers):
    """A worker's job: ``(records, buffer)``, the chunk's records as a uint8 array and the buffer of
    ``buffers`` they lie in (None when the chunk did not take one); give it back once they are read."""
    taken = []

    def lend(size):
        taken.append(buffers.take(size))
        return taken[0]

    records = decode_chunk(path, offset, content, out=lend)[0]
    return np.frombuffer(records, dtype=np.uint8), (taken[0] if taken else None)


def items(records, starts, width):
    """``(n,)`` items of ``width`` bytes (numpy void): ``records[starts[i]:starts[i] + width]`` in item i, every
    one inside ``records``. One fancy index of a view of every ``width`` bytes window as one item: a memcpy
    per row (a ``(n, width)`` uint8 index copies byte by byte, four times slower at a row of 651 bytes)."""
    windows = np.ndarray((len(records) - width + 1,), dtype=np.dtype((np.void, width)), buffer=records,
                         strides=(1,))
    return windows[starts]


def gather(records, starts, length, width):
    """Return ``(n, width)`` uint8 with ``records[starts[i]:starts[i] + length]`` in row i (``width >= length``;
    the bytes after are whatever follows in ``records``, or zeros at its end)."""
    inside = starts <= len(records) - width
    if inside.all():
        return items(records, starts, width).view(np.uint8).reshape(len(starts), width)
    rows = np.empty((len(starts), width), dtype=np.uint8)
    within = np.flatnonzero(inside)
    if len(within):  # as void items: a memcpy a row, where a uint8 mask assignment copies byte by byte
        rows.view(np.dtype((np.void, width)))[within, 0] = items(records, starts[within], width)
    for i in np.flatnonzero(~inside).tolist():  # the last message or two of the chunk
        rows[i, :length] = records[starts[i]:starts[i] + length]
        rows[i, length:] = 0
    return rows
