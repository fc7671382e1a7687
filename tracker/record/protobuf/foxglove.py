"""The recording's Foxglove messages on Foxglove's own protobuf schemas (``foxglove-schemas-protobuf``).

The same messages as :mod:`tracker.record.foxglove` writes in JSON -- the same frames, entities, colours
and numbers (``tests/test_protobuf.py`` compares them field by field) -- with ``google.protobuf.Timestamp``
stamps of UTC. Each has a one-message function (the protobuf library: the plain writer's reference
route) and a batch form (:class:`~tracker.record.protobuf.templates.PatchedMessages`: numpy).
"""

import math

import numpy as np

from tracker.record.foxglove import LOG_LEVELS
from tracker.record.protobuf.descriptors import foxglove_class
from tracker.record.protobuf.templates import PatchedMessages

_FRAMES = (("station_enu", "hexapod_base"), ("hexapod_base", "platform"))


def _stamp(target, seconds, nanos):
    target.seconds, target.nanos = int(seconds), int(nanos)


def _xyzw(target, q):
    target.x, target.y, target.z, target.w = (float(v) for v in q)


def _split(ns):
    return int(ns) // 1_000_000_000, int(ns) % 1_000_000_000


class FrameTransforms:
    """``foxglove.FrameTransforms`` station_enu -> hexapod_base -> platform (as :func:`tracker.record.foxglove.
    frame_transforms`): the platform quaternion varies."""

    def __init__(self, base_in_enu_xyzw, platform_position_m):
        self.base_q = [float(v) for v in base_in_enu_xyzw]
        self.position = [float(v) for v in platform_position_m]
        self._batch = PatchedMessages(self._build, 4)

    def _build(self, platform_xyzw, seconds, nanos):
        message = foxglove_class("foxglove.FrameTransforms")()
        for (parent, child), translation, rotation in zip(_FRAMES, ([0.0, 0.0, 0.0], self.position),
                                                          (self.base_q, platform_xyzw)):
            transform = message.transforms.add(parent_frame_id=parent, child_frame_id=child)
            _stamp(transform.timestamp, seconds, nanos)
            transform.translation.x, transform.translation.y, transform.translation.z = translation
            _xyzw(transform.rotation, rotation)
        return message

    def message(self, ns, platform_xyzw):
        return self._build(platform_xyzw, *_split(ns)).SerializeToString()

    def messages(self, times_ns, platform_xyzw):
        q = np.asarray(platform_xyzw, dtype=float).reshape(-1, 4)
        _finite(q)
        return self._batch.encode(times_ns, q)


class LocationFixes:
    """``foxglove.LocationFix`` of one frame (as :func:`tracker.record.foxglove.location_fix`)."""

    def __init__(self, frame):
        self.frame = frame
        self._batch = PatchedMessages(self._build, 3)

    def _build(self, values, seconds, nanos):
        message = foxglove_class("foxglove.LocationFix")(frame_id=self.frame, position_covariance=[0.0] * 9)
        _stamp(message.timestamp, seconds, nanos)
        message.latitude, message.longitude, message.altitude = (float(v) for v in values)
        return message

    def message(self, ns, latitude_deg, longitude_deg, altitude_m):
        values = [latitude_deg, (float(longitude_deg) + 180.0) % 360.0 - 180.0, altitude_m]
        _finite(np.array(values, dtype=float))
        return self._build(values, *_split(ns)).SerializeToString()

    def messages(self, times_ns, latitude_deg, longitude_deg, altitude_m):
        latitude, longitude, altitude = (np.asarray(v, dtype=float).reshape(-1) for v in
                                         (latitude_deg, longitude_deg, altitude_m))
        values = np.stack([latitude, (longitude + 180.0) % 360.0 - 180.0, altitude], axis=1)
        _finite(values)
        return self._batch.encode(times_ns, values)


def log(ns, level, message):
    """Return a ``foxglove.Log`` line from tracker (as :func:`tracker.record.foxglove.log`)."""
    line = foxglove_class("foxglove.Log")(level=LOG_LEVELS[level], message=message, name="tracker", file="", line=0)
    _stamp(line.timestamp, *_split(ns))
    return line.SerializeToString()


class HexapodScene:
    """``foxglove.SceneUpdate`` of the hexapod (as :class:`tracker.record.foxglove.HexapodScene`, whose numbers it
    takes): base and platform outlines, the beam, and the legs coloured by stroke margin."""

    def __init__(self, scene):
        self.scene = scene  # tracker.record.foxglove.HexapodScene
        self._batch = PatchedMessages(self._build, 18 + 24)

    def _entity(self, update, frame, name, seconds, nanos):
        entity = update.entities.add(frame_id=frame, id=name, frame_locked=True)
        _stamp(entity.timestamp, seconds, nanos)
        entity.lifetime.SetInParent()
        return entity

    @staticmethod
    def _line(entity, kind, thickness, points, rgba):
        line = entity.lines.add(type=kind, thickness=thickness, scale_invariant=False)
        line.pose.position.SetInParent()
        _xyzw(line.pose.orientation, (0.0, 0.0, 0.0, 1.0))
        for p in points:
            line.points.add(x=float(p[0]), y=float(p[1]), z=float(p[2]))
        line.color.r, line.color.g, line.color.b, line.color.a = rgba
        return line

    def _build(self, values, seconds, nanos):
        """``values``: the 18 platform-joint coordinates (leg by leg, x y z) and the 24 colour numbers (r g)."""
        update = foxglove_class("foxglove.SceneUpdate")()
        base = self._entity(update, "hexapod_base", "base", seconds, nanos)
        self._line(base, 1, 0.02, self.scene.base, (0.6, 0.6, 0.6, 1.0))
        platform = self._entity(update, "platform", "platform", seconds, nanos)
        self._line(platform, 1, 0.02, self.scene.platform, (0.2, 0.5, 1.0, 1.0))
        beam = self._entity(update, "platform", "beam", seconds, nanos).arrows.add(
            shaft_length=2.0, shaft_diameter=0.02, head_length=0.15, head_diameter=0.06)
        beam.pose.position.SetInParent()
        _xyzw(beam.pose.orientation, (0.0, -math.sqrt(0.5), 0.0, math.sqrt(0.5)))
        beam.color.r, beam.color.g, beam.color.b, beam.color.a = 1.0, 0.1, 0.1, 0.9
        legs = self._entity(update, "hexapod_base", "legs", seconds, nanos)
        top, colours = list(values[:18]), list(values[18:])
        points = []
        for leg in range(6):
            points += [self.scene._base_points[leg], top[3 * leg:3 * leg + 3]]
        line = self._line(legs, 2, 0.03, points, (1.0, 1.0, 1.0, 1.0))
        for k in range(12):
            line.colors.add(r=float(colours[2 * k]), g=float(colours[2 * k + 1]), b=0.1, a=1.0)
        return update

    def _values(self, position_m, rotations, lengths_m):
        points, colours = self.scene.legs(position_m, rotations, lengths_m)
        top = points.reshape(len(points), 6, 6)[:, :, 3:].reshape(len(points), 18)
        return np.concatenate([top, colours], axis=1)

    def message(self, ns, position_m, rotation, lengths_m):
        values = self._values(position_m, np.asarray(rotation)[None], np.asarray(lengths_m)[None])[0]
        return self._build(values.tolist(), *_split(ns)).SerializeToString()

    def messages(self, times_ns, position_m, rotations, lengths_m):
        return self._batch.encode(times_ns, self._values(position_m, rotations, lengths_m))


def _finite(values):
    if not np.all(np.isfinite(values)):
        raise ValueError("Out of range float values are not JSON compliant")


def retime_stamps(payload, message_class, map_ns):
    """Return a protobuf message (bytes) of ``message_class`` with every ``timestamp`` (a
    ``google.protobuf.Timestamp``, at any depth: transforms, scene entities, fixes, log lines) mapped by
    ``map_ns``; durations (``lifetime``) are left alone. The protobuf library's route (the recordings'
    Foxglove channels are low-rate). Raises ``google.protobuf.message.DecodeError`` on bytes that are not one."""
    message = message_class.FromString(bytes(payload))
    if _retime(message, map_ns):
        return message.SerializeToString()
    return bytes(payload)


def _retime(message, map_ns):
    """Map the stamps of ``message`` in place; True when it holds one."""
    found = False
    for field, value in message.ListFields():
        if field.message_type is None:
            continue
        if field.name == "timestamp" and field.message_type.full_name == "google.protobuf.Timestamp":
            ns = int(map_ns(value.seconds * 1_000_000_000 + value.nanos))
            value.seconds, value.nanos = ns // 1_000_000_000, ns % 1_000_000_000
            found = True
        elif _is_repeated(field):
            for item in value:
                found |= _retime(item, map_ns)
        else:
            found |= _retime(value, map_ns)
    return found


def _is_repeated(field):
    repeated = getattr(field, "is_repeated", None)
    return bool(repeated) if repeated is not None else field.label == field.LABEL_REPEATED


def plan_encoders(t, track, station, plan_events, scene_index, base_q, scene_q, scene_rotation, hexapod):
    """The encoders ``(lo, hi, plain) -> messages`` of a plan's Foxglove channels on Foxglove's protobuf schemas:
    ``(tf, scene, satellite, station, events)`` (:func:`tracker.record.channels.plan_channels` gives the arguments)."""
    transforms, scene_messages = FrameTransforms(base_q, t.position_m), HexapodScene(hexapod)
    satellite, station_fix = LocationFixes("satellite"), LocationFixes("station")

    def tf(lo, hi, plain):
        times = t.time_ns[scene_index[lo:hi]]
        if plain:
            return [transforms.message(ns, q) for ns, q in zip(times.tolist(), scene_q[lo:hi])]
        return transforms.messages(times, scene_q[lo:hi])

    def scene(lo, hi, plain):
        index = scene_index[lo:hi]
        if plain:
            return [scene_messages.message(int(t.time_ns[i]), t.position_m, scene_rotation[k], t.length_m[i])
                    for k, i in zip(range(lo, hi), index)]
        return scene_messages.messages(t.time_ns[index], t.position_m, scene_rotation[lo:hi], t.length_m[index])

    def satellite_location(lo, hi, plain):
        if plain:
            return [satellite.message(int(track.time_ns[i]), track.satellite_latitude_deg[i],
                                      track.satellite_longitude_deg[i], track.satellite_height_m[i])
                    for i in range(lo, hi)]
        return satellite.messages(track.time_ns[lo:hi], track.satellite_latitude_deg[lo:hi],
                                  track.satellite_longitude_deg[lo:hi], track.satellite_height_m[lo:hi])

    def station_location(lo, hi, plain):
        return [station_fix.message(int(track.time_ns[0]), station.latitude_deg, station.longitude_deg,
                                    station.height_m) for _ in range(lo, hi)]

    def events(lo, hi, plain):
        return [log(e.time_ns, e.level, e.message) for e in plan_events[lo:hi]]

    return tf, scene, satellite_location, station_location, events
