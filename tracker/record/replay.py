"""A recording's channels on a new timeline: the plan channels of a live run (``tracker track``).

A live run records its plan on the run's own timeline (shifted by ``--rehearse``, compressed by
``--speed``) so that the plan and the controller's channels line up in Foxglove. The time map is a
function ``map_ns`` of integer nanoseconds (scalars and int64 arrays) given by the caller; here it
is applied to

- every message's log time (and publish time);
- inside messages on Foxglove's schemas (``foxglove.*``), every ``{"sec", "nsec"}`` stamp under a
  ``"timestamp"`` key of JSON, every ``timestamp`` (``google.protobuf.Timestamp``) of protobuf
  (transforms, scene entities, location fixes, log lines), so that the 3D panel finds its transforms
  at the log times. Durations (``lifetime``) are left alone;
- attachment log times.

tracker's own messages (JSON or protobuf) are copied byte for byte: their ``t_s``, velocities and accelerations
stay the plan's (the run's metadata says how the timelines relate).

:func:`retimed_channel` maps one :class:`~tracker.record.channels.Channel` of a plan (for
:func:`tracker.record.writer.write_plan` and the live recording); :func:`recording_messages`,
:func:`write_replay` and :class:`RecordingCursor` (the live recording's reader of a replayed file)
do the same for an MCAP file read back (``tracker track --replay``), one block of messages at a
time so that a long recording is never held whole in memory. Copying a recording, a source's
metadata record whose name the new recording also writes is kept as ``source.<name>``.
"""

from dataclasses import replace
import json
import re

import numpy as np

from tracker import __version__
from tracker.exceptions import RecordingError
from tracker.files import output_file
from tracker.record.writer import safe_metadata


def _retimes_payload(schema_name, message_encoding="json"):
    return message_encoding in ("json", "protobuf") and str(schema_name).startswith("foxglove.")


def _protobuf_retimer(schema_name, schema_data, map_ns):
    """``payload -> payload`` with the Foxglove stamps of a protobuf message mapped (its class from the schema)."""
    from tracker.record.protobuf.descriptors import message_classes
    from tracker.record.protobuf.foxglove import retime_stamps as retime

    cls = message_classes(schema_data)[schema_name]
    return lambda payload: retime(payload, cls, map_ns)


def _walk(node, map_ns):
    if isinstance(node, dict):
        for key, value in node.items():
            if (key == "timestamp" and isinstance(value, dict) and set(value) == {"sec", "nsec"}
                    and isinstance(value["sec"], int) and isinstance(value["nsec"], int)):
                ns = int(map_ns(value["sec"] * 1_000_000_000 + value["nsec"]))
                node[key] = {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}
            else:
                _walk(value, map_ns)
    elif isinstance(node, list):
        for value in node:
            _walk(value, map_ns)


_STAMP = re.compile(rb'"timestamp"\s*:\s*\{\s*"sec"\s*:\s*([0-9]+)\s*,\s*"nsec"\s*:\s*([0-9]+)\s*\}')


def retime_stamps(payload, map_ns):
    """Return a JSON message (bytes) with every ``"timestamp": {"sec", "nsec"}`` mapped by ``map_ns``.

    The stamps as tracker and most tools write them are replaced in the text (every other byte is
    kept); a message where some ``"timestamp"`` is not in that form is decoded, walked and encoded
    again.

    >>> retime_stamps(b'{"timestamp": {"sec": 1, "nsec": 5}, "lifetime": {"sec": 1, "nsec": 0}}', lambda ns: 2 * ns)
    b'{"timestamp": {"sec": 2, "nsec": 10}, "lifetime": {"sec": 1, "nsec": 0}}'
    """
    payload = bytes(payload)
    keys = payload.count(b'"timestamp"')
    if not keys:
        return payload

    def mapped(match):
        ns = int(map_ns(int(match.group(1)) * 1_000_000_000 + int(match.group(2))))
        return b'"timestamp": {"sec": %d, "nsec": %d}' % (ns // 1_000_000_000, ns % 1_000_000_000)

    text, replaced = _STAMP.subn(mapped, payload)
    if replaced == keys:
        return text
    message = json.loads(payload)
    _walk(message, map_ns)
    return json.dumps(message, allow_nan=False).encode()


def retime_stamps_many(payloads, map_ns):
    """Return ``[retime_stamps(p, map_ns) for p in payloads]``, with one call of ``map_ns`` on an int64 array
    for all the stamps (a scalar call per stamp cost ~60 % of retiming a live run's Foxglove channels).

    >>> retime_stamps_many([b'{"timestamp": {"sec": 1, "nsec": 5}}', b'{}'], lambda ns: ns + 10**9)
    [b'{"timestamp": {"sec": 2, "nsec": 5}}', b'{}']
    """
    payloads = [bytes(p) for p in payloads]
    found = [_STAMP.findall(p) for p in payloads]
    flat = [int(sec) * 1_000_000_000 + int(nsec) for stamps in found for sec, nsec in stamps]
    if not flat:
        return [retime_stamps(p, map_ns) if b'"timestamp"' in p else p for p in payloads]
    mapped = np.asarray(map_ns(np.array(flat, dtype=np.int64)), dtype=np.int64).tolist()
    texts = iter([b'"timestamp": {"sec": %d, "nsec": %d}' % (ns // 1_000_000_000, ns % 1_000_000_000)
                  for ns in mapped])
    out = []
    for payload, stamps in zip(payloads, found):
        if payload.count(b'"timestamp"') != len(stamps):  # some stamp in another form: the message walked
            for _ in stamps:
                next(texts)
            out.append(retime_stamps(payload, map_ns))
        else:
            out.append(_STAMP.sub(lambda match: next(texts), payload) if stamps else payload)
    return out


def _rows(encoded):
    """A block of encoded messages as a list of bytes (the fast path gives an ``(n, length)`` array)."""
    if isinstance(encoded, np.ndarray):
        return [row.tobytes() for row in encoded]
    return list(encoded)


def retimed_channel(channel, map_ns):
    """Return ``channel`` with its log times, and the Foxglove stamps of its messages, mapped by ``map_ns``."""
    if not _retimes_payload(channel.schema_name):
        return replace(channel, times=np.asarray(map_ns(channel.times), dtype=np.int64))
    encode = channel.encode
    if channel.message_encoding == "protobuf":
        one = _protobuf_retimer(channel.schema_name, channel.schema, map_ns)
    else:
        def one(payload):
            return retime_stamps(payload, map_ns)

    def retimed(lo, hi, plain):
        if channel.message_encoding == "protobuf":
            return [one(p) for p in _rows(encode(lo, hi, plain))]
        return retime_stamps_many(_rows(encode(lo, hi, plain)), map_ns)

    return replace(channel, times=np.asarray(map_ns(channel.times), dtype=np.int64), encode=retimed)


def channel_messages(channels, block_ns=1_000_000_000):
    """Yield ``(log_time_ns, topic, payload)`` of every message of ``channels`` in log-time order, encoded per block."""
    populated = [c for c in channels if len(c.times)]
    if not populated:
        return
    first = min(int(c.times[0]) for c in populated)
    last = max(int(c.times[-1]) for c in populated)
    for start in range(first, last + 1, block_ns):
        stop = start + block_ns
        block = []
        for channel in populated:
            lo, hi = (int(v) for v in np.searchsorted(channel.times, [start, stop]))
            if hi > lo:
                block += zip(channel.times[lo:hi].tolist(), [channel.topic] * (hi - lo),
                             _rows(channel.encode(lo, hi, True)))
        block.sort(key=lambda item: item[0])
        yield from block


class RecordedSource:
    """An open MCAP file read back: its contents (summary, or a scan of a file cut short), and its messages
    with mapped times (close it after). Chunks are decoded verified (:mod:`tracker.record.mcapfile`: bounds,
    CRCs)."""

    def __init__(self, path):
        from tracker.record.mcapfile import McapFile

        self.path = path
        self._file = McapFile(path)
        try:
            self.header = self._file.header
            summary = self._file.summary
            # without chunk indexes (messages outside chunks, a file cut short) only a scan sees every message
            self.summary = summary if summary is not None and summary.chunks else self._file.scan()
        except BaseException:
            self._file.close()
            raise

    def close(self):
        self._file.close()

    def metadata(self):
        return self._file.metadata(self.summary)

    def attachments(self):
        return self._file.attachments(self.summary)

    def blocks(self, map_ns, skip_topics=()):
        """Yield lists of ``(channel, mapped log_time, payload)`` in log-time order, each list after the one before.

        Chunks are read in the order of their start times; those whose time ranges overlap are
        merged into one list, so that the lists' time ranges do not overlap (a tracker recording: one
        chunk a list). Messages outside chunks (a file of another writer) make it one list.
        """
        from mcap.records import Message

        summary = self.summary
        skip = {c.id for c in summary.channels.values() if c.topic in set(skip_topics)}
        loose = [Message(channel_id=c, sequence=0, log_time=t, publish_time=t, data=d)
                 for c, messages in summary.loose.items() for t, d in messages]
        if loose:
            everything = loose + [m for index in summary.chunks for m in self._chunk_messages(index)]
            yield self._sorted([m for m in everything if m.channel_id not in skip], map_ns)
            return
        group, group_end = [], None
        for index in sorted(summary.chunks, key=lambda c: (c.message_start_time, c.chunk_start_offset)):
            if group and index.message_start_time > group_end:
                yield self._sorted(group, map_ns)
                group = []
            group_end = index.message_end_time if not group else max(group_end, index.message_end_time)
            group += [m for m in self._chunk_messages(index) if m.channel_id not in skip]
        if group:
            yield self._sorted(group, map_ns)

    def _chunk_messages(self, index):
        from tracker.record.mcaprecords import message_records

        records, _, _ = self._file.chunk_at(index)
        return message_records(self.path, index.chunk_start_offset, records)

    def _sorted(self, messages, map_ns):
        channels = self.summary.channels
        unknown = {m.channel_id for m in messages} - channels.keys()
        if unknown:
            raise RecordingError(f"{self.path}: messages of channel {min(unknown)}, which the file does not define")
        messages.sort(key=lambda m: m.log_time)  # stable: a channel's messages keep their order
        times = np.asarray(map_ns(np.array([m.log_time for m in messages], dtype=np.int64)), dtype=np.int64)
        payloads = [m.data for m in messages]
        stamped = [k for k, m in enumerate(messages) if self._retimes(channels[m.channel_id])]
        protobuf = [k for k in stamped if channels[messages[k].channel_id].message_encoding == "protobuf"]
        stamped = [k for k in stamped if channels[messages[k].channel_id].message_encoding != "protobuf"]
        try:
            retimed = retime_stamps_many([payloads[k] for k in stamped], map_ns)
        except (ValueError, RecursionError) as exc:
            raise RecordingError(f"{self.path}: a message with stamps is not JSON ({type(exc).__name__})") from None
        for k, payload in zip(stamped, retimed):
            payloads[k] = payload
        for k in protobuf:
            channel = channels[messages[k].channel_id]
            payloads[k] = self._protobuf_payload(channel, self.summary.schemas[channel.schema_id], payloads[k], map_ns)
        return [(channels[m.channel_id], t, p) for m, t, p in zip(messages, times.tolist(), payloads)]

    def _retimes(self, channel):
        schema = self.summary.schemas.get(channel.schema_id)
        return schema is not None and _retimes_payload(schema.name, channel.message_encoding)

    def _protobuf_payload(self, channel, schema, data, map_ns):
        """A protobuf Foxglove message with its stamps mapped; one-line errors for a bad schema or message."""
        from google.protobuf.message import DecodeError

        from tracker.record.protobuf.descriptors import message_classes
        from tracker.record.protobuf.foxglove import retime_stamps as retime

        classes = self.__dict__.setdefault("_classes", {})
        if schema.id not in classes:
            try:
                classes[schema.id] = message_classes(schema.data)[schema.name]
            except (ValueError, KeyError) as exc:
                raise RecordingError(f"{self.path}: {channel.topic}: its protobuf schema {schema.name[:60]!r} does not "
                                     f"build ({exc})") from None
        try:
            return retime(data, classes[schema.id], map_ns)
        except (DecodeError, RecursionError) as exc:
            raise RecordingError(f"{self.path}: a {channel.topic} message is not a {schema.name[:60]} protobuf "
                                 f"({type(exc).__name__})") from None

    # -- copying into another recording (a BulkWriter, or anything with its register/add calls) ------

    def copy_channels(self, writer, skip_topics=()):
        """Register the schemas and channels (but those of ``skip_topics``) in ``writer``; return
        ``{source channel id: new channel id}``, in the source's channel order."""
        schema_ids, channel_ids = {}, {}
        for channel in sorted(self.summary.channels.values(), key=lambda c: c.id):
            if channel.topic in skip_topics:
                continue
            schema = self.summary.schemas.get(channel.schema_id)
            if schema is not None and schema.id not in schema_ids:
                schema_ids[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            channel_ids[channel.id] = writer.register_channel(
                channel.topic, channel.message_encoding, schema_ids.get(channel.schema_id, 0), dict(channel.metadata))
        return channel_ids

    def copy_metadata(self, writer, own_names=()):
        """Copy the metadata records (escaped: :func:`~tracker.record.writer.safe_metadata`); one whose name is in
        ``own_names`` is kept as ``source.<name>``."""
        for record in self.metadata():
            name = f"source.{record.name}" if record.name in own_names else record.name
            writer.add_metadata(*safe_metadata(name, dict(record.metadata)))

    def copy_attachments(self, writer, map_ns):
        """Copy the attachments, their log times mapped."""
        for attachment in self.attachments():
            writer.add_attachment(attachment.name, attachment.media_type, attachment.data,
                                  int(map_ns(attachment.log_time)), attachment.create_time)



class RecordingCursor:
    """The messages of a :class:`RecordedSource` on a new timeline, taken in log-time order, one block read at a time.

    ``channel_ids`` maps the source's channel ids to the new recording's (as
    :meth:`RecordedSource.copy_channels` returns); the channels of ``skip_topics`` are left out.
    """

    def __init__(self, source, map_ns, channel_ids, skip_topics=()):
        self._blocks = source.blocks(map_ns, skip_topics)
        self._ids = channel_ids
        self._times, self._channels, self._payloads, self._at = np.zeros(0, dtype=np.int64), np.zeros(0), [], 0

    def _fill(self):
        """Make the current block one with messages not yet taken; False when there are none."""
        while self._at >= len(self._times):
            block = next(self._blocks, None)
            if block is None:
                return False
            self._times = np.array([t for _, t, _ in block], dtype=np.int64)
            self._channels = np.array([self._ids[c.id] for c, _, _ in block], dtype=np.int64)
            self._payloads = [p for _, _, p in block]
            self._at = 0
        return True

    def next_time(self):
        """The log time of the next message not taken, or None."""
        return int(self._times[self._at]) if self._fill() else None

    def take(self, until_ns):
        """Return ``[(channel_id, times, payloads)]`` of the messages before ``until_ns`` not yet taken."""
        out = []
        while self._fill():
            at = self._at
            stop = at + int(np.searchsorted(self._times[at:], until_ns))
            if stop <= at:
                break
            channels = self._channels[at:stop]
            for channel_id in np.unique(channels).tolist():
                rows = np.flatnonzero(channels == channel_id) + at
                out.append((channel_id, self._times[rows], [self._payloads[i] for i in rows.tolist()]))
            self._at = stop
            if stop < len(self._times):
                break
        return out


def recording_messages(path, map_ns, skip_topics=()):
    """Yield ``(log_time_ns, topic, payload)`` of every message of an MCAP file, in log-time order, mapped."""
    source = RecordedSource(path)
    try:
        for block in source.blocks(map_ns, skip_topics):
            for channel, log_time, payload in block:
                yield log_time, channel.topic, payload
    finally:
        source.close()


def source_channels(path):
    """Return ``[(topic, schema_name, schema_encoding, schema_bytes, message_encoding)]`` of an MCAP file."""
    source = RecordedSource(path)
    try:
        out = []
        for channel in sorted(source.summary.channels.values(), key=lambda c: c.id):
            schema = source.summary.schemas.get(channel.schema_id)
            out.append((channel.topic, schema.name if schema else "", schema.encoding if schema else "",
                        schema.data if schema else b"", channel.message_encoding))
        return out
    finally:
        source.close()


def write_replay(source_path, path, map_ns, extra_channels=(), extra_metadata=None):
    """Write ``source_path``'s recording to ``path`` on the timeline ``map_ns``, plus ``extra_channels``.

    Schemas, channels (but those whose topic an extra channel has: a replayed live run's controller
    channels are replaced), metadata (a source record whose name ``extra_metadata`` also has is kept
    as ``source.<name>``) and attachments are copied. Atomic (:func:`tracker.files.output_file`).
    Returns ``{topic: message count}``.
    """
    from tracker.record.bulkwriter import BulkWriter

    extra_channels = list(extra_channels)
    extra_metadata = dict(extra_metadata or {})
    replaced = {c.topic for c in extra_channels}
    source = RecordedSource(source_path)
    try:
        with output_file(path, inputs=[source_path]) as stream:
            writer = BulkWriter(stream)
            writer.start(source.header.profile, f"tracker {__version__}")
            channel_ids = source.copy_channels(writer, replaced)
            counts = {source.summary.channels[k].topic: 0 for k in channel_ids}
            extra_ids = []
            for channel in extra_channels:
                schema_id = writer.register_schema(channel.schema_name, channel.schema_encoding, channel.schema)
                extra_ids.append(writer.register_channel(channel.topic, channel.message_encoding, schema_id,
                                                         {"rate": channel.description}))
                counts[channel.topic] = int(len(channel.times))
            source.copy_metadata(writer, extra_metadata)
            for name, record in extra_metadata.items():
                writer.add_metadata(*safe_metadata(name, record))
            source.copy_attachments(writer, map_ns)
            cursors = [0] * len(extra_channels)

            def flush(block, until_ns):
                """Write the block's messages and the extra messages before ``until_ns`` (None: all), one chunk."""
                groups = {}
                for channel, log_time, payload in block:
                    times, payloads = groups.setdefault(channel_ids[channel.id], ([], []))
                    times.append(log_time)
                    payloads.append(payload)
                    counts[channel.topic] += 1
                out = [(cid, np.array(t, dtype=np.int64), p) for cid, (t, p) in groups.items()]
                for k, channel in enumerate(extra_channels):
                    hi = len(channel.times) if until_ns is None else int(np.searchsorted(channel.times, until_ns))
                    if hi > cursors[k]:
                        out.append((extra_ids[k], channel.times[cursors[k]:hi], channel.encode(cursors[k], hi, False)))
                        cursors[k] = hi
                if out:
                    writer.add_block(out)

            pending = None
            for block in source.blocks(map_ns, replaced):
                if not block:
                    continue
                if pending is not None:
                    flush(pending, block[0][1])
                pending = block
            flush(pending or [], None)
            writer.finish()
    finally:
        source.close()
    return counts
