"""The plain route of :func:`tracker.record.read.read_trajectory` (``fast=False``): the ``mcap`` package's own
reader (chunk CRCs checked) and one ``json.loads`` per channel (the protobuf library per message for a protobuf
channel), an independent second route for the tests
and benchmarks. It trusts chunk sizes as mcap does: files from elsewhere take the verified fast route.
"""

import numpy as np

from tracker.exceptions import RecordingError
from tracker.record.read import ANGLE_MEMBERS, ANGLES_TOPIC, LEG_MEMBERS, LEGS_TOPIC, _Columns, channel_codec


def read_plain_file(path):
    """The plain route of a whole file: ``(channels by topic, metadata, columns)`` through mcap's reader."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    try:
        stream = open(path, "rb")
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read: {exc.strerror or exc}") from None
    with stream:
        try:
            reader = make_reader(stream, validate_crcs=True)
            summary = reader.get_summary()
            channels = {c.topic: c for c in summary.channels.values()} if summary else {}
            if LEGS_TOPIC not in channels or ANGLES_TOPIC not in channels:
                raise RecordingError(f"{path}: no {LEGS_TOPIC} and {ANGLES_TOPIC} channels "
                                     "(not a recording of tracker plan)")
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            wanted = {channels[LEGS_TOPIC].id: LEG_MEMBERS, channels[ANGLES_TOPIC].id: ANGLE_MEMBERS}
            return channels, metadata, read_plain(reader, wanted, path, summary.schemas)
        except McapError as exc:
            raise RecordingError(f"{path}: not a readable MCAP file ({type(exc).__name__}: {exc})") from None


def read_plain(reader, wanted, path, schemas=None):
    """The plain route: mcap's reader, then one ``json.loads`` of each channel's messages (a protobuf channel:
    the protobuf library, message by message)."""
    topics = {channel_id: None for channel_id in wanted}
    found = {channel_id: [] for channel_id in wanted}
    codecs = {}
    # unordered iteration (chunk by chunk) and one sort: several times faster than log_time_order
    for _, channel, message in reader.iter_messages(log_time_order=False):
        if channel.id in found:
            found[channel.id].append((message.log_time, message.data))
            if topics[channel.id] is None:
                codecs[channel.id] = channel_codec(channel, schemas or {}, path)
            topics[channel.id] = channel.topic
    columns = {}
    for channel_id, members in wanted.items():
        messages = found[channel_id]
        messages.sort(key=lambda item: item[0])
        topic = topics[channel_id] or (LEGS_TOPIC if "t_s" in members else ANGLES_TOPIC)
        out = _Columns(members, len(messages), topic, path, codecs.get(channel_id))
        # JSON: one parse of all messages as an array, the parser's C loop instead of a call per message
        decoded = out.objects([d for _, d in messages]) if messages else []
        out.put_decoded(decoded, *out.reserve(np.array([t for t, _ in messages], dtype=np.int64)))
        columns[channel_id] = out.done()
    return columns
