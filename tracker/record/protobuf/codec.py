"""Reading one protobuf channel of a recording: its schema, the row layouts of its chunks, the library's route.

:class:`ProtobufCodec` is what :func:`tracker.record.read.read_trajectory` holds for a ``protobuf``
channel: the message's descriptor from the channel's schema (a ``FileDescriptorSet``), the
:class:`~tracker.record.protobuf.wire.RowLayout` of each row length met (a whole chunk's rows decoded
at once), and, for rows that do not fit one, the protobuf library (the message class built from the
same schema, lazily). Every failure is a :class:`~tracker.exceptions.RecordingError` of one line.
"""

from tracker.exceptions import RecordingError
from tracker.record.protobuf.wire import RowLayout, decode_messages

_LAYOUTS_KEPT = 8  # row layouts remembered per channel (a recording has one or two per length)


def find_message(files, name):
    """Return the ``DescriptorProto`` of the message ``name`` (``tracker.HexapodLegs``) in ``files``, or None."""
    for file in files:
        prefix = f"{file.package}." if file.package else ""
        stack = [(prefix + m.name, m) for m in file.message_type]
        while stack:
            full, message = stack.pop()
            if full == name:
                return message
            stack += [(f"{full}.{m.name}", m) for m in message.nested_type]
    return None


class ProtobufCodec:
    """The decoders of one protobuf channel (``topic``) whose schema is ``schema_name`` with ``schema_data``."""

    def __init__(self, schema_name, schema_data, path, topic):
        from google.protobuf import descriptor_pb2 as pb
        from google.protobuf.message import DecodeError

        self.name, self.data, self.path, self.topic = schema_name, bytes(schema_data), path, topic
        try:
            files = pb.FileDescriptorSet.FromString(self.data).file
        except (DecodeError, RecursionError) as exc:
            raise RecordingError(f"{path}: {topic}: its protobuf schema {schema_name!r} is not a FileDescriptorSet "
                                 f"({type(exc).__name__})") from None
        self.message = find_message(files, schema_name)
        if self.message is None:
            raise RecordingError(f"{path}: {topic}: its protobuf schema does not define {schema_name!r}")
        self._layouts = {}  # row length -> [RowLayout]
        self._class = None

    def layout(self, first):
        """The :class:`RowLayout` of rows like ``first`` (bytes), or None when they cannot be read by position."""
        kept = self._layouts.setdefault(len(first), [])
        probe = None
        for layout in kept:
            if probe is None:
                import numpy as np

                probe = np.zeros((1, layout.width), dtype=np.uint8)
                probe[0, :len(first)] = np.frombuffer(first, dtype=np.uint8)
            if layout.fits(probe):
                return layout
        layout = RowLayout.of(first, self.message, self.name)
        if layout is not None and len(kept) < _LAYOUTS_KEPT:
            kept.append(layout)
        return layout

    def objects(self, payloads, members):
        """Decode ``payloads`` with the protobuf library: a list of ``{member: value}`` of the ``members`` and
        of every string field (``convention``)."""
        from google.protobuf.message import DecodeError

        if self._class is None:
            from tracker.record.protobuf.descriptors import message_classes

            try:
                self._class = message_classes(self.data)[self.name]
            except (ValueError, KeyError) as exc:
                raise RecordingError(f"{self.path}: {self.topic}: its protobuf schema does not build ({exc})") \
                    from None
        strings = [f.name for f in self.message.field if f.type == f.TYPE_STRING]
        try:
            return decode_messages(self._class, payloads, list(members) + strings)
        except (DecodeError, RecursionError) as exc:
            raise RecordingError(f"{self.path}: {self.topic}: a message is not a {self.name} protobuf "
                                 f"({type(exc).__name__}: {str(exc)[:80]})") from None
