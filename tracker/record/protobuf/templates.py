"""Many protobuf messages of one shape a block at a time: one serialised by the library, the rest patched by numpy.

Foxglove's messages (``foxglove.SceneUpdate``, ``FrameTransforms``, ``LocationFix``) are nested, and what
varies from one message of a channel to the next is a few doubles (a pose, colours, a fix) and the
time stamps (``google.protobuf.Timestamp``, varints). A double is 8 bytes wherever it is, and a stamp's
varints have one length for all stamps of a length class (seconds: 5 bytes from 1978 to 3058; nanos: 0
to 5 bytes). So for each class :class:`PatchedMessages` has the protobuf library serialise the message
once with *sentinel* values, finds the sentinels' bytes in it, and makes the block's messages of that
class as copies of those bytes with their own values written in place, by columns. The bytes are the
library's own (every length prefix, every default left out) but the patched doubles, which are always
present; ``tests/test_protobuf.py`` parses every message back with the library. A message outside the
classes (a time before 1978) is serialised by the library itself.
"""

import struct

import numpy as np

from tracker.record.protobuf.wire import varint

_SECONDS = 0x7_1234_5678  # a 5-byte varint: 2**28 <= s < 2**35
_NANOS = {0: 0, 1: 0x5A, 2: 0x2A5A, 3: 0x12_A5A5, 4: 0xA5_A5A5, 5: 0x2A5A_5A5A}  # nanos of each varint length
_FIVE_BYTES = (1 << 28, 1 << 35)


def varint_length(values):
    """The varint length of each non-negative int64 of ``values`` (0 for 0: a proto3 field left out)."""
    values = np.asarray(values, dtype=np.int64)
    length = np.zeros(values.shape, dtype=np.int64)
    for k in range(1, 10):
        length += values >= (1 << (7 * (k - 1)))
    return length


def write_varints(target, values, length):
    """Write ``values`` (``(m,)`` non-negative int64) as varints of ``length`` bytes into ``target`` ``(m, length)``."""
    values = np.asarray(values, dtype=np.int64)
    for k in range(length):
        byte = (values >> (7 * k)) & 0x7F
        target[:, k] = byte | (0x80 if k < length - 1 else 0)


class PatchedMessages:
    """Serialises messages ``build(values, seconds, nanos)`` (a library message; ``values`` a list of the
    ``count`` varying doubles, the stamp its time) for a block of times and values at once."""

    def __init__(self, build, count):
        self.build, self.count = build, count
        self._classes = {}  # nanos varint length -> (template row, double offsets, stamp offsets)

    def _class(self, nanos_length):
        layout = self._classes.get(nanos_length)
        if layout is not None:
            return layout
        sentinels = [1e300 * (1.0 + (j + 1) / 8192.0) for j in range(self.count)]
        nanos = _NANOS[nanos_length]
        data = self.build(sentinels, _SECONDS, nanos).SerializeToString()
        offsets = []
        for value in sentinels:
            pattern = struct.pack("<d", value)
            at = data.find(pattern)
            if at < 0 or data.find(pattern, at + 1) >= 0:
                raise RuntimeError(f"a sentinel double is not in the serialised message once ({value!r})")
            offsets.append(at)
        stamp = b"\x08" + varint(_SECONDS) + (b"\x10" + varint(nanos) if nanos else b"")
        stamps, at = [], data.find(stamp)
        while at >= 0:
            stamps.append(at + 1)
            at = data.find(stamp, at + 1)
        if not stamps:
            raise RuntimeError("the serialised message holds no time stamp")
        layout = self._classes[nanos_length] = (np.frombuffer(data, dtype=np.uint8), np.array(offsets), stamps)
        return layout

    def encode(self, times_ns, values):
        """Return the messages of ``times_ns`` ``(n,)`` and ``values`` ``(n, count)`` as a list of bytes."""
        times_ns = np.asarray(times_ns, dtype=np.int64)
        values = np.asarray(values, dtype=np.float64).reshape(len(times_ns), self.count)
        seconds, nanos = times_ns // 1_000_000_000, times_ns % 1_000_000_000
        classes = np.where((seconds >= _FIVE_BYTES[0]) & (seconds < _FIVE_BYTES[1]), varint_length(nanos), -1)
        out = np.empty(len(times_ns), dtype=object)
        for nanos_length in np.unique(classes).tolist():
            mine = np.flatnonzero(classes == nanos_length)
            if nanos_length < 0:  # outside the 5-byte seconds: the library, message by message
                out[mine] = [self.build(v, int(s), int(ns)).SerializeToString() for v, s, ns in
                             zip(values[mine].tolist(), seconds[mine].tolist(), nanos[mine].tolist())]
                continue
            template, offsets, stamps = self._class(nanos_length)
            rows = np.repeat(template[None, :], len(mine), axis=0)
            doubles = np.ascontiguousarray(values[mine], dtype="<f8").view(np.uint8).reshape(len(mine), -1, 8)
            for j, at in enumerate(offsets.tolist()):
                rows[:, at:at + 8] = doubles[:, j]
            for at in stamps:
                write_varints(rows[:, at:at + 5], seconds[mine], 5)
                if nanos_length:
                    write_varints(rows[:, at + 6:at + 6 + nanos_length], nanos[mine], nanos_length)
            out[mine] = rows.view(f"V{rows.shape[1]}").ravel().tolist()
        return out.tolist()
