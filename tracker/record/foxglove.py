"""Messages on Foxglove's schemas, JSON-encoded: transforms, the hexapod scene, map fixes, log lines.

They must validate against the published JSON Schemas (vendored in ``tracker/record/schemas/`` from
``@foxglove/schemas``; the tests validate every message). Times are ``{"sec", "nsec"}`` of UTC.

Each message has a one-message function (``json.dumps`` of the document) and the recording's batch
form (``*_batch``): the document is serialised once with placeholders, and each message is one ``%``
of that template with its numbers as ``json.dumps`` writes them (``float.__repr__``, ``int.__str__``),
so the bytes are the same (``tests/test_recording.py``) at a tenth of the cost.
"""

from importlib import resources
import json
import math

import numpy as np

LOG_LEVELS = {"INFO": 2, "WARNING": 3, "ERROR": 4}  # foxglove.LogLevel
_IDENTITY = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
_STAMP_MARK = json.dumps({"sec": -1, "nsec": -1})  # placeholder in pre-serialised templates


def _template(document, slots):
    """Return ``json.dumps(document)`` as a ``%`` template: each string ``"@name"`` of ``slots`` -> ``%s``.

    ``slots`` maps a placeholder to the text that replaces it (``%s``, or a sub-template such as a
    time stamp's); the rest of the document is escaped for ``%``.
    """
    text = json.dumps(document, allow_nan=False).replace("%", "%%")
    for name, replacement in slots.items():
        text = text.replace(json.dumps(name), replacement)
    return text


_STAMP = '{"sec": %d, "nsec": %d}'


def _finite(*arrays):
    for a in arrays:
        if not np.all(np.isfinite(a)):
            raise ValueError("Out of range float values are not JSON compliant")


def _split_ns(times_ns):
    times_ns = np.asarray(times_ns, dtype=np.int64)
    return (times_ns // 1_000_000_000).tolist(), (times_ns % 1_000_000_000).tolist()


def foxglove_schema(name):
    """Return the vendored Foxglove JSON Schema ``name`` (e.g. ``"foxglove.Log"``) as bytes."""
    return resources.files("tracker.record").joinpath("schemas", f"{name}.json").read_bytes()


def stamp(ns):
    """Return ``{"sec", "nsec"}`` of integer nanoseconds."""
    return {"sec": int(ns // 1_000_000_000), "nsec": int(ns % 1_000_000_000)}


def _quaternion(q):
    return {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])}


def _color(r, g, b, a=1.0):
    return {"r": r, "g": g, "b": b, "a": a}


def frame_transforms(ns, base_in_enu_xyzw, platform_position_m, platform_xyzw):
    """Return a ``foxglove.FrameTransforms``: station_enu -> hexapod_base -> platform."""
    return json.dumps({"transforms": [
        {"timestamp": stamp(ns), "parent_frame_id": "station_enu", "child_frame_id": "hexapod_base",
         "translation": {"x": 0.0, "y": 0.0, "z": 0.0}, "rotation": _quaternion(base_in_enu_xyzw)},
        {"timestamp": stamp(ns), "parent_frame_id": "hexapod_base", "child_frame_id": "platform",
         "translation": dict(zip("xyz", map(float, platform_position_m))), "rotation": _quaternion(platform_xyzw)},
    ]}, allow_nan=False).encode()


def frame_transforms_batch(times_ns, base_in_enu_xyzw, platform_position_m, platform_xyzw):
    """Return :func:`frame_transforms` of each time and platform quaternion ``(N, 4)``, as a list of bytes."""
    rotation = {"x": "@x", "y": "@y", "z": "@z", "w": "@w"}
    template = _template({"transforms": [
        {"timestamp": "@stamp", "parent_frame_id": "station_enu", "child_frame_id": "hexapod_base",
         "translation": {"x": 0.0, "y": 0.0, "z": 0.0}, "rotation": _quaternion(base_in_enu_xyzw)},
        {"timestamp": "@stamp", "parent_frame_id": "hexapod_base", "child_frame_id": "platform",
         "translation": dict(zip("xyz", map(float, platform_position_m))), "rotation": rotation},
    ]}, {"@stamp": _STAMP, "@x": "%r", "@y": "%r", "@z": "%r", "@w": "%r"})
    q = np.asarray(platform_xyzw, dtype=float).reshape(-1, 4)
    _finite(q)
    seconds, nanos = _split_ns(times_ns)
    return [(template % (s, n, s, n, *row)).encode() for s, n, row in zip(seconds, nanos, q.tolist())]


def location_fix(ns, frame, latitude_deg, longitude_deg, altitude_m):
    """Return a ``foxglove.LocationFix`` (no covariance)."""
    return json.dumps({"timestamp": stamp(ns), "frame_id": frame, "latitude": float(latitude_deg),
                       "longitude": (float(longitude_deg) + 180.0) % 360.0 - 180.0, "altitude": float(altitude_m),
                       "position_covariance": [0.0] * 9, "position_covariance_type": 0}, allow_nan=False).encode()


def location_fix_batch(times_ns, frame, latitude_deg, longitude_deg, altitude_m):
    """Return :func:`location_fix` of each time (arrays ``(N,)``), as a list of bytes."""
    template = _template({"timestamp": "@stamp", "frame_id": frame, "latitude": "@lat", "longitude": "@lon",
                          "altitude": "@alt", "position_covariance": [0.0] * 9, "position_covariance_type": 0},
                         {"@stamp": _STAMP, "@lat": "%r", "@lon": "%r", "@alt": "%r"})
    latitude, longitude, altitude = (np.asarray(v, dtype=float).reshape(-1) for v in
                                     (latitude_deg, longitude_deg, altitude_m))
    _finite(latitude, longitude, altitude)
    seconds, nanos = _split_ns(times_ns)
    return [(template % (s, n, lat, (lon + 180.0) % 360.0 - 180.0, alt)).encode()
            for s, n, lat, lon, alt in zip(seconds, nanos, latitude.tolist(), longitude.tolist(), altitude.tolist())]


def log(ns, level, message):
    """Return a ``foxglove.Log`` line from tracker."""
    return json.dumps({"timestamp": stamp(ns), "level": LOG_LEVELS[level], "message": message, "name": "tracker",
                       "file": "", "line": 0}, allow_nan=False).encode()


def _entity(frame, name, lines=(), arrows=()):
    return {"timestamp": {"sec": -1, "nsec": -1}, "frame_id": frame, "id": name, "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": True, "metadata": [], "arrows": list(arrows), "cubes": [], "spheres": [],
            "cylinders": [], "lines": list(lines), "triangles": [], "texts": [], "models": []}


def _loop(points, rgba):
    return {"type": 1, "pose": _IDENTITY, "thickness": 0.02, "scale_invariant": False,
            "points": [dict(zip("xyz", map(float, p))) for p in points], "color": rgba, "colors": [], "indices": []}


class HexapodScene:
    """Builds ``foxglove.SceneUpdate`` messages of the hexapod: base and platform outlines, the six legs
    coloured by stroke margin (green with room to spare, red at a stroke limit), and the beam.

    The constant entities are serialised once and the legs entity is a format template: ``json.dumps``
    of the nested dictionaries cost ~100 us a message.
    """

    def __init__(self, base_joints_m, platform_joints_m, stroke_min_m, stroke_max_m):
        self.base = np.asarray(base_joints_m, dtype=float)
        self.platform = np.asarray(platform_joints_m, dtype=float)
        self.stroke = (stroke_min_m, stroke_max_m)
        # the beam along the platform's +z: an arrow points along its pose's +x, turned by -90 deg about y
        beam = {"pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                         "orientation": {"x": 0.0, "y": -math.sqrt(0.5), "z": 0.0, "w": math.sqrt(0.5)}},
                "shaft_length": 2.0, "shaft_diameter": 0.02, "head_length": 0.15, "head_diameter": 0.06,
                "color": _color(1.0, 0.1, 0.1, 0.9)}
        self._constant = ",".join(json.dumps(e, allow_nan=False) for e in (
            _entity("hexapod_base", "base", [_loop(self.base, _color(0.6, 0.6, 0.6))]),
            _entity("platform", "platform", [_loop(self.platform, _color(0.2, 0.5, 1.0))]),
            _entity("platform", "beam", arrows=[beam]),
        ))
        point = '{"x": %.9g, "y": %.9g, "z": %.9g}'  # %.9g: 1 nm, and 3x faster than %r
        rgba = '{"r": %.4g, "g": %.4g, "b": 0.1, "a": 1.0}'
        legs = json.dumps(_entity("hexapod_base", "legs", [{
            "type": 2, "pose": _IDENTITY, "thickness": 0.03, "scale_invariant": False, "points": ["@P"],
            "color": _color(1.0, 1.0, 1.0), "colors": ["@C"], "indices": []}]))
        self._legs = legs.replace('"@P"', ", ".join([point] * 12)).replace('"@C"', ", ".join([rgba] * 12))
        self._base_points = [tuple(map(float, b)) for b in self.base]

    def message(self, ns, position_m, rotation, lengths_m):
        """Return the scene at one pose: platform centre, rotation ``(3, 3)``, leg lengths ``(6,)``."""
        low, high = self.stroke
        top = (np.asarray(position_m) + self.platform @ np.asarray(rotation).T).tolist()
        margin = np.clip(np.minimum(lengths_m - low, high - lengths_m) / ((high - low) / 2.0), 0.0, 1.0).tolist()
        points, colours = [], []
        for leg in range(6):
            points += [*self._base_points[leg], *top[leg]]
            colours += [1.0 - margin[leg], margin[leg]] * 2
        now = json.dumps(stamp(ns))
        legs = (self._legs % (*points, *colours)).replace(_STAMP_MARK, now)
        return ('{"deletions": [], "entities": [' + self._constant.replace(_STAMP_MARK, now) + ", " + legs
                + "]}").encode()

    def legs(self, position_m, rotations, lengths_m):
        """Return the legs entity's numbers of each pose: ``points`` ``(N, 36)`` (per leg its base joint's x, y, z,
        then its platform joint's, in the base frame, m) and ``colours`` ``(N, 24)`` (r, g of the two ends of
        each leg: red at a stroke limit, green with half the stroke to spare)."""
        low, high = self.stroke
        rotations = np.asarray(rotations, dtype=float)
        lengths_m = np.asarray(lengths_m, dtype=float)
        top = np.asarray(position_m) + np.matmul(self.platform, np.swapaxes(rotations, 1, 2))  # (N, 6, 3)
        margin = np.clip(np.minimum(lengths_m - low, high - lengths_m) / ((high - low) / 2.0), 0.0, 1.0)
        base = np.broadcast_to(np.asarray(self._base_points), top.shape)
        points = np.concatenate([base, top], axis=2).reshape(len(top), 36)  # per leg: base xyz, top xyz
        colours = np.repeat(np.stack([1.0 - margin, margin], axis=2), 2, axis=1).reshape(len(top), 24)
        return points, colours

    def messages(self, times_ns, position_m, rotations, lengths_m):
        """Return :meth:`message` of each pose (rotations ``(N, 3, 3)``, lengths ``(N, 6)``), as a list of bytes.

        The same numbers as message by message: the stacked ``matmul`` gives the bits of the single one.
        """
        points, colours = self.legs(position_m, rotations, lengths_m)
        stamp_slot = self._constant.replace("%", "%%").replace(_STAMP_MARK, _STAMP)
        # the base joints' numbers are the same in every message: formatted once, into the template (%.9g of
        # the same doubles, the same text); 42 numbers a message are left to format instead of 60
        slots = ['{"x": %.9g, "y": %.9g, "z": %.9g}'] * 12
        slots[0::2] = [slot % point for slot, point in zip(slots[0::2], self._base_points)]
        legs = self._legs.replace(", ".join(['{"x": %.9g, "y": %.9g, "z": %.9g}'] * 12), ", ".join(slots), 1)
        template = '{"deletions": [], "entities": [' + stamp_slot + ", " + legs.replace(_STAMP_MARK, _STAMP) + "]}"
        seconds, nanos = _split_ns(times_ns)
        marks = self._constant.count(_STAMP_MARK)
        tops = points.reshape(-1, 6, 6)[:, :, 3:].reshape(-1, 18)  # per leg: its platform joint's x, y, z
        return [(template % ((s, n) * marks + (s, n) + tuple(p) + tuple(c))).encode()
                for s, n, p, c in zip(seconds, nanos, tops.tolist(), colours.tolist())]
