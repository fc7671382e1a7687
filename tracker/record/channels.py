"""The recording's channels: message layouts, their JSON schemas, and the messages of a plan.

The contract of the MCAP file (see README.md): every channel is JSON with a ``jsonschema`` schema (the
default), or protobuf with a ``protobuf`` schema (``[plan] encoding = "protobuf"``: tracker's messages of
:data:`tracker.record.messages.MESSAGES`, Foxglove's own for ``foxglove.*``), with the same topics, field
names and units; log_time = publish_time = the sample's UTC time in ns.

======================  ==========================  ===================================================
topic                   schema                      messages
======================  ==========================  ===================================================
/hexapod/legs           tracker.HexapodLegs         one per trajectory sample (the plan's rate)
/pointing/budget        tracker.PointingBudget      one per tracked sample: every term of the pointing error
/platform/angles        tracker.PlatformAngles      one per trajectory sample
/pass/geometry          tracker.PassGeometry        geometry_rate_hz, rise to set (``tracked`` flags the window)
/tf                     foxglove.FrameTransforms    scene_rate_hz over the trajectory
/hexapod/scene          foxglove.SceneUpdate        scene_rate_hz over the trajectory
/satellite/location     foxglove.LocationFix        geometry_rate_hz, rise to set
/station/location       foxglove.LocationFix        one, at rise
/events                 foxglove.Log                one per event
/acquisition/scan       tracker.AcquisitionScan     one per sample of the acquire phase (a plan with a scan)
======================  ==========================  ===================================================

A new channel of tracker's own messages is one :class:`~tracker.record.protobuf.descriptors.Message` in
:data:`tracker.record.messages.MESSAGES` (fields, constants, docs) and one ``own(name, constants, times,
columns, description)`` line in :func:`plan_channels`: its JSON Schema, protobuf descriptor, ``tracker.proto``
entry and both encoders follow.
A name :data:`MESSAGES` does not declare is a ValueError that names it, in either encoding; so is a channel
built by hand (a JSON :class:`Channel`) in a protobuf plan, and a Foxglove schema the protobuf package lacks.
What ``tracker track`` adds (the ``/controller/...`` channels, :mod:`tracker.live.session`) is JSON in every
recording: MCAP names each channel's encoding, and every reader here reads both.
"""

from dataclasses import dataclass
import json
import math

import numpy as np

from tracker.hexapod.attitude import direction_from_angles, quaternion_xyzw, rotation_matrix
from tracker.hexapod.limits import within_limits
from tracker.linalg import quaternion_from_matrix
from tracker.record import foxglove
from tracker.record.jsonlayout import Layout
from tracker.record.messages import (  # the declarations (tracker.record.messages: both encodings come from them)
    BUDGET_CAP_URAD,
    CONDITION_CAP,
    ENCODINGS,
    MESSAGES,
    POINTING_CAP_MRAD,
    SCAN,
    declared,
)
from tracker.sky.station import azimuth_elevation_deg


def layout_schema(title, layout, docs):
    """Return a JSON Schema (draft 2020-12) for the objects a :class:`Layout` writes."""
    kinds = {"float": "number", "int": "integer", "bool": "boolean"}
    properties = {}
    for name, value in layout.constants.items():
        properties[name] = {"type": "number" if isinstance(value, (int, float)) else "string", "const": value}
    for f in layout.fields:
        item = {"type": "string", "enum": list(f.choices)} if f.kind == "enum" else {"type": kinds[f.kind]}
        properties[f.name] = dict({"type": "array", "items": item, "minItems": f.size, "maxItems": f.size}
                                  if f.size else item)
    for name, text in docs.items():
        if name in properties and text:
            properties[name]["description"] = text
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, "type": "object",
            "properties": properties, "required": list(properties), "additionalProperties": False}


@dataclass
class Channel:
    topic: str
    schema_name: str
    schema: bytes
    times: np.ndarray  # int64 ns
    encode: object  # (lo, hi, plain) -> list of bytes, or an (n, length) uint8 array of the rows
    description: str
    message_encoding: str = "json"  # MCAP's: "json" or "protobuf"
    schema_encoding: str = "jsonschema"  # "jsonschema" or "protobuf"


def _rows(layout, columns, lo, hi, plain, encoding="json", message=None):
    """Encode messages ``lo..hi``; ``columns(lo, hi)`` returns their column arrays (made per block: memory)."""
    part = columns(lo, hi)
    if encoding == "protobuf":
        from tracker.record.protobuf.wire import encode_rows, library_rows

        if plain:
            return library_rows(message_classes(message.name), layout, part, hi - lo)
        return encode_rows(message, part, layout.constants)
    if not plain:
        return layout.encode_matrix(part)
    out = []
    for i in range(hi - lo):
        message = dict(layout.constants)
        for f in layout.fields:
            v = part[f.name][i]
            if f.kind == "bool":
                message[f.name] = np.asarray(v).astype(bool).tolist()
            elif f.kind == "enum":
                message[f.name] = f.choices[int(v)] if np.asarray(v).dtype.kind in "iu" else str(v)
            elif f.kind == "int":
                message[f.name] = np.asarray(v).astype(int).tolist()
            else:
                message[f.name] = np.round(np.asarray(v, dtype=float), f.decimals).tolist()
        out.append(json.dumps(message, allow_nan=False).encode())
    return out


def message_classes(name):
    """The protobuf library's class of tracker's message ``name``, built from :data:`MESSAGES`' descriptors."""
    from tracker.record.protobuf.descriptors import message_classes as classes
    from tracker.record.protobuf.descriptors import schema_bytes

    cached = _CLASSES.get(name)
    if cached is None:
        _CLASSES.update(classes(schema_bytes(MESSAGES.values())))
        cached = _CLASSES[name]
    return cached


_CLASSES = {}


def _encoded(encoding, name, schema, times, encode, description):
    """A :class:`Channel` of tracker's message or Foxglove's ``name`` in ``encoding``."""
    if encoding == "protobuf":
        from tracker.record.protobuf.descriptors import foxglove_schema_bytes, schema_bytes

        data = schema_bytes(MESSAGES.values()) if name in MESSAGES else foxglove_schema_bytes(name)
        return dict(schema_name=name, schema=data, times=times, encode=encode, description=description,
                    message_encoding="protobuf", schema_encoding="protobuf")
    return dict(schema_name=name, schema=schema, times=times, encode=encode, description=description)


def plan_channels(plan, hexapod, station, plan_settings, encoding=None):
    """Return the :class:`Channel` list of a plan, in the recording's channel order.

    ``encoding`` (``"json"`` or ``"protobuf"``) defaults to ``plan_settings.encoding``."""
    encoding = _encoding(plan_settings) if encoding is None else encoding
    if encoding not in ENCODINGS:
        raise ValueError(f"encoding {encoding!r} is not one of {', '.join(ENCODINGS)}")
    t = plan.trajectory
    track = plan.track
    p = track.pointing
    t0 = int(t.time_ns[0])

    leg_diameter_m = hexapod.limits.leg_diameter_m

    def legs_columns(lo, hi):
        length, worst = t.length_m[lo:hi], t.worst_m[lo:hi]
        pose = t.pose_flags[lo:hi]
        clearance = (t.nearest_leg_m[lo:hi] - leg_diameter_m) * 1e3  # per block: no (N, 6) array held
        return {
            "t_s": (t.time_ns[lo:hi] - t0) / 1e9,
            "length_mm": length * 1e3,
            "velocity_mm_s": t.velocity_m_s[lo:hi] * 1e3,
            "acceleration_mm_s2": t.acceleration_m_s2[lo:hi] * 1e3,
            "envelope_worst_mm": worst * 1e3,
            "envelope_rss_mm": t.rss_m[lo:hi] * 1e3,
            "lower_mm": (length - worst) * 1e3,
            "upper_mm": (length + worst) * 1e3,
            "within_limits": within_limits(t.leg_flags[lo:hi], pose),
            "flags": t.leg_flags[lo:hi],
            "pose_flags": pose,
            "jacobian_condition": np.minimum(t.condition[lo:hi], CONDITION_CAP),
            "pointing_error_mrad": np.minimum(t.pointing_error_rad[lo:hi] * 1e3, POINTING_CAP_MRAD),
            "base_joint_angle_deg": np.degrees(t.base_joint_angle_rad[lo:hi]),
            "platform_joint_angle_deg": np.degrees(t.platform_joint_angle_rad[lo:hi]),
            "leg_clearance_mm": clearance,
            "min_leg_clearance_mm": clearance.min(axis=1),
            "platform_joint_height_mm": t.platform_joint_height_m[lo:hi] * 1e3,
            "phase": t.phase[lo:hi],
        }

    legs_constants = {"pointing_budget_mrad": round(plan.orientation_budget_rad * 1e3, 10),
                      "actuator_tolerance_mm": round(hexapod.actuator_tolerance_m * 1e3, 6)}

    budget = plan.budget
    budget_constants = {
        "budget_urad": round(budget.budget_rad * 1e6, 6), "orbit_source": budget.orbit_source,
        "earth_orientation": budget.earth_orientation_status,
        "statistics": "hexapod terms: worst case; orbit, earth_orientation, refraction: 1 sigma; totals: sum, RSS"}
    budget_terms = budget.terms()
    total_worst, total_rss, inside = budget.total_worst_rad, budget.total_rss_rad, budget.within_budget
    budget_ns = t.time_ns[t.track]  # the budget is the tracked window's

    def budget_columns(lo, hi):
        def urad(values):
            return np.minimum(values[lo:hi] * 1e6, BUDGET_CAP_URAD)

        columns = {f"{name}_urad": urad(values) for name, values in budget_terms.items()}
        sigma = budget.orbit_sigma_rtn_m[lo:hi]
        columns.update({
            "t_s": (budget_ns[lo:hi] - t0) / 1e9, "total_worst_urad": urad(total_worst),
            "total_rss_urad": urad(total_rss), "within_budget": inside[lo:hi], "orbit_radial_m": sigma[:, 0],
            "orbit_along_track_m": sigma[:, 1], "orbit_cross_track_m": sigma[:, 2],
            "element_set_age_days": budget.element_set_age_days[lo:hi], "ut1_sigma_ms": budget.ut1_sigma_s[lo:hi] * 1e3,
        })
        return columns

    def angles_columns(lo, hi):
        alpha, beta = t.alpha_rad[lo:hi], t.beta_rad[lo:hi]
        return {
            "t_s": (t.time_ns[lo:hi] - t0) / 1e9, "alpha_rad": alpha, "beta_rad": beta, "yaw_rad": t.yaw_rad[lo:hi],
            "alpha_deg": np.degrees(alpha), "beta_deg": np.degrees(beta),
            "position_m": np.broadcast_to(t.position_m, (hi - lo, 3)),
            "orientation_xyzw": quaternion_xyzw(alpha, beta, plan.convention),
            "boresight_base": direction_from_angles(alpha, beta),
        }

    angles_constants = {"convention": plan.convention.value}

    transmit_az, transmit_el = azimuth_elevation_deg(p.transmit_enu)
    receive_az, receive_el = azimuth_elevation_deg(p.receive_enu)

    def geometry_columns(lo, hi):
        return {
            "transmit_azimuth_deg": transmit_az[lo:hi], "transmit_elevation_deg": transmit_el[lo:hi],
            "receive_azimuth_deg": receive_az[lo:hi], "receive_elevation_deg": receive_el[lo:hi],
            "t_s": (track.time_ns[lo:hi] - t0) / 1e9, "azimuth_deg": p.azimuth_deg[lo:hi],
            "elevation_deg": p.elevation_deg[lo:hi], "elevation_refracted_deg": p.elevation_refracted_deg[lo:hi],
            "range_km": p.range_m[lo:hi] / 1e3, "range_rate_km_s": p.range_rate_m_s[lo:hi] / 1e3,
            "v_perp_km_s": p.v_perp_m_s[lo:hi] / 1e3, "point_ahead_urad": p.point_ahead_rad[lo:hi] * 1e6,
            "point_ahead_exact_urad": p.point_ahead_exact_rad[lo:hi] * 1e6,
            "sun_separation_deg": np.degrees(p.sun_separation_rad[lo:hi]),
            "sun_elevation_deg": p.sun_elevation_deg[lo:hi],
            "sunlit": p.sunlit[lo:hi], "tracked": track.tracked[lo:hi],
            "satellite_latitude_deg": track.satellite_latitude_deg[lo:hi],
            "satellite_longitude_deg": track.satellite_longitude_deg[lo:hi],
            "satellite_height_km": track.satellite_height_m[lo:hi] / 1e3,
        }

    step = max(1, int(round(plan.rate_hz / plan_settings.scene_rate_hz)))
    scene_index = np.arange(0, len(t), step)
    geometry_cfg = hexapod.geometry
    base_q = quaternion_from_matrix(station.base_from_enu().T)
    scene_q = quaternion_xyzw(t.alpha_rad[scene_index], t.beta_rad[scene_index], plan.convention)
    scene_rotation = rotation_matrix(t.alpha_rad[scene_index], t.beta_rad[scene_index], plan.convention)
    hexapod = foxglove.HexapodScene(geometry_cfg.base_joints_m(), geometry_cfg.platform_joints_m(),
                                    hexapod.limits.stroke_min_m, hexapod.limits.stroke_max_m)
    station_times = track.time_ns[:1]
    event_times = np.array([e.time_ns for e in plan.events], dtype=np.int64)
    if encoding == "protobuf":
        from tracker.record.protobuf.foxglove import plan_encoders

        tf, scene, satellite_location, station_location, events = plan_encoders(
            t, track, station, plan.events, scene_index, base_q, scene_q, scene_rotation, hexapod)
    else:
        def tf(lo, hi, plain):
            if plain:
                return [foxglove.frame_transforms(int(t.time_ns[i]), base_q, t.position_m, scene_q[k])
                        for k, i in zip(range(lo, hi), scene_index[lo:hi])]
            return foxglove.frame_transforms_batch(t.time_ns[scene_index[lo:hi]], base_q, t.position_m,
                                                   scene_q[lo:hi])

        def scene(lo, hi, plain):
            if plain:
                return [hexapod.message(int(t.time_ns[i]), t.position_m, scene_rotation[k], t.length_m[i])
                        for k, i in zip(range(lo, hi), scene_index[lo:hi])]
            return hexapod.messages(t.time_ns[scene_index[lo:hi]], t.position_m, scene_rotation[lo:hi],
                                    t.length_m[scene_index[lo:hi]])

        def satellite_location(lo, hi, plain):
            if plain:
                return [foxglove.location_fix(int(track.time_ns[i]), "satellite", track.satellite_latitude_deg[i],
                                              track.satellite_longitude_deg[i], track.satellite_height_m[i])
                        for i in range(lo, hi)]
            return foxglove.location_fix_batch(track.time_ns[lo:hi], "satellite",
                                               track.satellite_latitude_deg[lo:hi],
                                               track.satellite_longitude_deg[lo:hi], track.satellite_height_m[lo:hi])

        def station_location(lo, hi, plain):
            return [foxglove.location_fix(int(station_times[0]), "station", station.latitude_deg,
                                          station.longitude_deg, station.height_m) for _ in range(lo, hi)]

        def events(lo, hi, plain):
            return [foxglove.log(e.time_ns, e.level, e.message) for e in plan.events[lo:hi]]

    def schema_bytes(title, layout, docs):
        return json.dumps(layout_schema(title, layout, docs), indent=1).encode()

    def own(name, constants, times, columns, description):
        message = declared(name, constants)
        layout = Layout(message.fields, constants)
        return _encoded(encoding, name, schema_bytes(name, layout, message.docs), times,
                        lambda lo, hi, plain: _rows(layout, columns, lo, hi, plain, encoding, message), description)

    def theirs(name, times, encode, description):
        return _encoded(encoding, name, foxglove.foxglove_schema(name), times, encode, description)

    rate = f"{plan.rate_hz:g} Hz"
    return _all_in(encoding, [
        Channel("/pass/geometry", **own("tracker.PassGeometry", {}, track.time_ns, geometry_columns,
                                        f"{plan_settings.geometry_rate_hz:g} Hz")),
        Channel("/platform/angles", **own("tracker.PlatformAngles", angles_constants, t.time_ns, angles_columns, rate)),
        Channel("/hexapod/legs", **own("tracker.HexapodLegs", legs_constants, t.time_ns, legs_columns, rate)),
        Channel("/pointing/budget", **own("tracker.PointingBudget", budget_constants, budget_ns, budget_columns,
                                          rate)),
        Channel("/tf", **theirs("foxglove.FrameTransforms", t.time_ns[scene_index], tf,
                                f"{plan.rate_hz / step:g} Hz")),
        Channel("/hexapod/scene", **theirs("foxglove.SceneUpdate", t.time_ns[scene_index], scene,
                                           f"{plan.rate_hz / step:g} Hz")),
        Channel("/satellite/location", **theirs("foxglove.LocationFix", track.time_ns, satellite_location,
                                                f"{plan_settings.geometry_rate_hz:g} Hz")),
        Channel("/station/location", **theirs("foxglove.LocationFix", station_times, station_location, "once")),
        Channel("/events", **theirs("foxglove.Log", event_times, events, "per event")),
    ] + _scan_channels(plan, own, t0))


def _all_in(encoding, channels):
    """``channels``, each of which must be in ``encoding``: a plan channel built by hand (a JSON
    :class:`Channel`, not from :data:`MESSAGES` or a Foxglove schema) in a protobuf plan is a ValueError that
    names it, not a JSON channel slipped into a protobuf recording."""
    for channel in channels:
        if channel.message_encoding != encoding:
            raise ValueError(f"{channel.topic}: a {channel.message_encoding} channel ({channel.schema_name}) in a "
                             f"{encoding} plan: declare its message in tracker.record.messages.MESSAGES (or give it "
                             "an encoder of Foxglove's protobuf schema)")
    return channels


def _encoding(plan_settings):
    """The message encoding a plan's settings ask for (``[plan] encoding``; JSON for settings without one)."""
    encoding = getattr(plan_settings, "encoding", "json")
    return getattr(encoding, "value", encoding)


def _scan_channels(plan, own, t0):
    """``[/acquisition/scan]`` when the plan has an acquire phase (:mod:`tracker.plan.scanplan`), else ``[]``."""
    from tracker.plan.acquisition import offset_directions

    acquire = plan.acquisition
    if acquire is None or not acquire.planned:
        return []
    t = plan.trajectory
    rows = slice(acquire.start, acquire.start + acquire.samples)
    times = t.time_ns[rows]
    scan_s = (times - times[0]) / 1e9
    coverage, p_detect = acquire.coverage.at(scan_s)
    offsets = acquire.offsets_rad
    centre_az, centre_el = azimuth_elevation_deg(acquire.centre_enu)
    pointed = offset_directions(acquire.centre_enu, acquire.along, acquire.cross, offsets)
    pointed_az, pointed_el = azimuth_elevation_deg(pointed)
    region = acquire.scan.ellipse
    layout = Layout(SCAN.fields, {"pattern": acquire.scan.pattern.value, "k_sigma": region.k_sigma,
                                  "fov_mrad": round(acquire.scan.fov_rad * 1e3, 9),
                                  "semi_major_mrad": round(region.semi_major_rad * 1e3, 6),
                                  "semi_minor_mrad": round(region.semi_minor_rad * 1e3, 6),
                                  "orientation_deg": round(math.degrees(region.orientation_rad), 6),
                                  "duration_s": round(acquire.scan.duration_s, 6)})

    def columns(lo, hi):
        return {"t_s": (times[lo:hi] - t0) / 1e9, "scan_t_s": scan_s[lo:hi],
                "offset_along_urad": offsets[lo:hi, 0] * 1e6, "offset_cross_urad": offsets[lo:hi, 1] * 1e6,
                "centre_azimuth_deg": centre_az[lo:hi], "centre_elevation_deg": centre_el[lo:hi],
                "boresight_azimuth_deg": pointed_az[lo:hi], "boresight_elevation_deg": pointed_el[lo:hi],
                "along_track_enu": acquire.along[lo:hi], "cross_track_enu": acquire.cross[lo:hi],
                "coverage": coverage[lo:hi], "p_detect": p_detect[lo:hi]}

    return [Channel("/acquisition/scan", **own("tracker.AcquisitionScan", layout.constants, times, columns,
                                               f"{plan.rate_hz:g} Hz"))]
