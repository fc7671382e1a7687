"""``tracker camera-sim``'s recording: ``/pointing/residual`` per frame and ``/camera/events``, as MCAP.

======================  ==========================  ===================================================
topic                   schema                      messages (log time: the exposure's mid-time, the
                                                    controller's clock)
======================  ==========================  ===================================================
/pointing/residual      tracker.PointingResidual    one per frame with a pose: the true direction minus
                                                    the pointed one (camera frame, urad), what the
                                                    camera measured and reported
/camera/events          foxglove.Log                what the camera reported (connections, losses, the
                                                    ending)
======================  ==========================  ===================================================

The residual is of the direction the boresight should point (``pointing.command``: the transmit
direction with its point-ahead by default, or the received one; refracted when ``pointing.refraction``)
from the boresight the legs actually reached (the controller's STATUS lengths, forward kinematics):
``dx = atan2(s . x, s . z)``, ``dy = atan2(s . y, s . z)`` in the camera frame (the platform's axes), and
``magnitude`` the angle between the two directions. Written as :mod:`tracker.record.writer` writes a plan:
chunked, zstd, indexed, through :class:`~tracker.record.bulkwriter.BulkWriter` and
:func:`~tracker.files.output_file` (a file appears whole or not at all).
"""

import json

import numpy as np

from tracker import __version__
from tracker.files import output_file
from tracker.record import foxglove
from tracker.record.channels import Channel, layout_schema
from tracker.record.jsonlayout import Field, Layout
from tracker.record.writer import safe_metadata
from tracker.sky.station import azimuth_elevation_deg

RESIDUAL_TOPIC = "/pointing/residual"
EVENTS_TOPIC = "/camera/events"
REPORTS = ("offset", "nosignal", "unsent", "refused")  # tracker.live.camera.SENT, in its order
BLOCK_NS = 60 * 1_000_000_000  # one chunk per minute of frames

RESIDUAL = Layout([
    Field("t_s", decimals=9),
    Field("sky_t_s", decimals=9),
    Field("dx_urad", decimals=3),
    Field("dy_urad", decimals=3),
    Field("magnitude_urad", decimals=3),
    Field("receive_dx_urad", decimals=3),
    Field("receive_dy_urad", decimals=3),
    Field("measured_dx_urad", decimals=3),
    Field("measured_dy_urad", decimals=3),
    Field("in_field", "bool"),
    Field("report", "enum", choices=REPORTS),
    Field("latency_s", decimals=6),
    Field("interpolated", "bool"),
    Field("azimuth_deg", decimals=6),
    Field("elevation_deg", decimals=6),
])
RESIDUAL_DOC = {
    "t_s": "the exposure's mid-time, seconds since the first frame's (time_ns = start_ns + t_s * 1e9)",
    "sky_t_s": "the instant of the pass the frame shows, seconds since the first frame's (sky_start_ns)",
    "dx_urad": "true minus pointed: atan2(s . x, s . z) of the true commanded direction s in the camera frame",
    "dy_urad": "true minus pointed: atan2(s . y, s . z)",
    "magnitude_urad": "the angle between the true commanded direction and the boresight the legs reached",
    "receive_dx_urad": "the received light's dx: what a camera without noise measures",
    "receive_dy_urad": "the received light's dy",
    "measured_dx_urad": "dx as measured (noise added): what an OFFSET reported, when in_field",
    "measured_dy_urad": "dy as measured",
    "in_field": "the target was within half the field of view of the boresight",
    "report": "offset (OFFSET sent), nosignal (NOSIGNAL sent), unsent (no corrections link), refused (ERR reply)",
    "latency_s": "when the report was sent minus the exposure's mid-time (0 when not sent)",
    "interpolated": "the exposure lay between two STATUS replies (otherwise the lengths are extrapolated)",
    "azimuth_deg": "the true received direction's azimuth (from north through east)",
    "elevation_deg": "its elevation",
    "start_ns": "the first frame's exposure mid-time, ns since the Unix epoch (UTC, the controller's clock)",
    "sky_start_ns": "the instant of the pass the first frame shows, ns since the Unix epoch (UTC)",
    "sigma_urad": "the sigma every OFFSET stated",
}


def residual_schema():
    """The JSON Schema of ``/pointing/residual`` (its run constants typed, not fixed)."""
    schema = layout_schema("tracker.PointingResidual", Layout(RESIDUAL.fields, {"start_ns": 0, "sky_start_ns": 0,
                                                                                 "sigma_urad": 0.0}), RESIDUAL_DOC)
    schema["properties"]["start_ns"] = {"type": "integer", "description": RESIDUAL_DOC["start_ns"]}
    schema["properties"]["sky_start_ns"] = {"type": "integer", "description": RESIDUAL_DOC["sky_start_ns"]}
    schema["properties"]["sigma_urad"] = {"type": "number", "description": RESIDUAL_DOC["sigma_urad"]}
    return json.dumps(schema, indent=1).encode()


def residual_channel(frames, sigma_rad):
    """Return the ``/pointing/residual`` :class:`~tracker.record.channels.Channel` of a camera run's frames
    (:meth:`tracker.live.camera.FrameLog.arrays`)."""
    times = frames["time_ns"]
    start_ns = int(times[0]) if len(times) else 0
    sky_start_ns = int(frames["sky_ns"][0]) if len(times) else 0
    layout = Layout(RESIDUAL.fields, {"start_ns": start_ns, "sky_start_ns": sky_start_ns,
                                      "sigma_urad": round(sigma_rad * 1e6, 6)})
    az, el = azimuth_elevation_deg(frames["receive_enu"])
    sent = frames["sent_ns"]

    def columns(lo, hi):
        part = slice(lo, hi)
        return {"t_s": (times[part] - start_ns) / 1e9, "sky_t_s": (frames["sky_ns"][part] - sky_start_ns) / 1e9,
                "dx_urad": frames["residual_rad"][part, 0] * 1e6, "dy_urad": frames["residual_rad"][part, 1] * 1e6,
                "magnitude_urad": frames["residual_magnitude_rad"][part] * 1e6,
                "receive_dx_urad": frames["receive_rad"][part, 0] * 1e6,
                "receive_dy_urad": frames["receive_rad"][part, 1] * 1e6,
                "measured_dx_urad": frames["measured_rad"][part, 0] * 1e6,
                "measured_dy_urad": frames["measured_rad"][part, 1] * 1e6,
                "in_field": frames["in_field"][part], "report": frames["sent"][part],
                "latency_s": np.where(sent[part] > 0, (sent[part] - times[part]) / 1e9, 0.0),
                "interpolated": frames["bracketed"][part], "azimuth_deg": az[part], "elevation_deg": el[part]}

    def encode(lo, hi, plain):
        return layout.encode(columns(lo, hi)) if plain else layout.encode_matrix(columns(lo, hi))

    return Channel(RESIDUAL_TOPIC, "tracker.PointingResidual", residual_schema(), np.asarray(times, dtype=np.int64),
                   encode, "per frame with a pose")


def events_channel(events):
    """Return the ``/camera/events`` channel of ``[(ns, level, text)]`` (level info, warning or error)."""
    events = sorted(events, key=lambda e: e[0])
    levels = {"info": "INFO", "warning": "WARNING"}

    def encode(lo, hi, plain):
        return [foxglove.log(ns, levels.get(level, "ERROR"), text) for ns, level, text in events[lo:hi]]

    return Channel(EVENTS_TOPIC, "foxglove.Log", foxglove.foxglove_schema("foxglove.Log"),
                   np.array([e[0] for e in events], dtype=np.int64), encode, "per camera event")


def write_recording(path, channels, metadata, attachments=()):
    """Write ``channels`` (:class:`~tracker.record.channels.Channel`), the metadata records ``{name: {key: text}}``
    and ``attachments`` (``(name, media_type, bytes)``) to an MCAP file at ``path``, atomically.
    Returns ``{topic: message count}``."""
    from tracker.record.bulkwriter import BulkWriter

    counts = {c.topic: int(len(c.times)) for c in channels}
    with output_file(path) as stream:
        writer = BulkWriter(stream)
        writer.start("", f"tracker {__version__}")
        ids = []
        for channel in channels:
            schema_id = writer.register_schema(channel.schema_name, "jsonschema", channel.schema)
            ids.append(writer.register_channel(channel.topic, "json", schema_id, {"rate": channel.description}))
        for name, record in metadata.items():
            writer.add_metadata(*safe_metadata(name, record))
        nonempty = [c for c in channels if len(c.times)]
        first = min((int(c.times[0]) for c in nonempty), default=0)
        for name, media_type, data in attachments:
            writer.add_attachment(name, media_type, data, first)
        if nonempty:
            last = max(int(c.times[-1]) for c in nonempty)
            for start in range(first, last + 1, BLOCK_NS):
                groups = []
                for k, channel in enumerate(channels):
                    lo, hi = (int(v) for v in np.searchsorted(channel.times, [start, start + BLOCK_NS]))
                    if hi > lo:
                        groups.append((ids[k], channel.times[lo:hi], channel.encode(lo, hi, False)))
                writer.add_block(groups)
        writer.finish()
    return counts
