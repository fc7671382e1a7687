"""Protobuf recordings (``tracker plan --encoding protobuf``): the same channels, field names and units as JSON.

- :mod:`.descriptors`: tracker's own messages as ``descriptor_pb2`` descriptors, built in code from the
  channel declarations of :mod:`tracker.record.channels` (no protoc); the MCAP schemas (a
  ``FileDescriptorSet`` with every dependency); ``tracker.proto``, the same messages as text for readers.
- :mod:`.wire`: the vectorised encoder of tracker's rows (numpy writes the wire bytes of a block of rows at
  once) and its decoder (a whole chunk's rows at once, the field offsets read off the first row).
- :mod:`.templates`: Foxglove's own messages (``foxglove-schemas-protobuf``) a block at a time: one message
  serialised by the protobuf library per layout, its varying numbers patched in by numpy.
- :mod:`.foxglove`: the Foxglove messages of a recording (transforms, scene, map fixes, log lines).
"""
