"""A :class:`~tracker.plan.trajectory.Plan` -> an MCAP file for Foxglove / Lichtblick and actuator controllers.

The only module that writes MCAP (the channels are :mod:`tracker.record.channels`). Two writers produce
the same messages: the fast one (vectorised JSON of :mod:`tracker.record.jsonlayout` or protobuf of
:mod:`tracker.record.protobuf`, bulk records of :mod:`tracker.record.bulkwriter`) and the plain one
(``json.dumps`` or the protobuf library, and mcap's ``Writer``), which the tests and the benchmark use as
the reference. The encoding is the plan settings' (``[plan] encoding``, ``tracker plan --encoding``).
"""

from dataclasses import dataclass
import json

import numpy as np

from tracker import __version__
from tracker.files import output_file
from tracker.record.channels import plan_channels
from tracker.text import escape, metadata_text

BLOCK_SAMPLES = 3000  # trajectory samples per block (one chunk each, ~3.5 MB before compression)
# The heap memory the blocks' temporaries leave free is given back every TRIM_BLOCKS blocks (tracker.plan.heap): at
# 1 kHz the peak is 554-567 MB against 569-574 without, for ~0.3 s of system CPU (two runs each); every block
# cost ~2 s of page faults (before the threads shared one arena).
TRIM_BLOCKS = 8
# zstd level of the fast path by encoding. On the fixed-layout JSON rows level 1 is both smaller and faster
# than 2 (the bench pass at 100 Hz: 18.5 vs 20.4 MB of chunks, 0.33 vs 0.55 s CPU; the shipped pass 2.43 vs
# 2.76 MB); on protobuf rows level 1 is 17 % larger (35.7 vs 30.4 MB), so protobuf keeps 2.
COMPRESSION_LEVELS = {"json": 1, "protobuf": 2}


@dataclass(frozen=True)
class RecordingInputs:
    """What a recording says about how it was made, besides the plan itself."""

    hexapod: object  # tracker.hexapod.platform.Hexapod
    station: object  # tracker.sky.station.Station
    plan_settings: object  # tracker.plan.trajectory.PlanSettings
    pointing_settings: object  # tracker.sky.pointing.PointingSettings
    element_set: object  # the orbit source: tracker.sky.elements.ElementSet or tracker.sky.ephemeris.EphemerisSource
    earth_source: str  # where Earth orientation came from
    config_toml: str  # the configuration actually used, as TOML (command-line overrides included)
    config_source: str  # the file it came from (with the overrides named)


def _block_ranges(channels, block_ns):
    """Yield ``(start, stop)`` of consecutive time blocks covering every channel's messages."""
    first = min(int(c.times[0]) for c in channels if len(c.times))
    last = max(int(c.times[-1]) for c in channels if len(c.times))
    for start in range(first, last + 1, block_ns):
        yield start, start + block_ns


def _write_messages(writer, channels, ids, block_ns, plain):
    """Encode and write all messages, block by block (one chunk per block on the fast path)."""
    from tracker.plan.heap import release_freed_memory

    for block, (start, stop) in enumerate(_block_ranges(channels, block_ns)):
        if block % TRIM_BLOCKS == TRIM_BLOCKS - 1:
            release_freed_memory()
        groups = []
        for k, channel in enumerate(channels):
            lo, hi = (int(v) for v in np.searchsorted(channel.times, [start, stop]))
            if hi > lo:
                groups.append((ids[k], channel.times[lo:hi], channel.encode(lo, hi, plain)))
        if not groups:
            continue
        if not plain:
            writer.add_block(groups)
            continue
        # the reference path: every message through mcap's Writer, in time order
        channel_ids = np.concatenate([np.full(len(t), c) for c, t, _ in groups])
        times = np.concatenate([t for _, t, _ in groups])
        payloads = [p for _, _, messages in groups for p in messages]
        order = np.argsort(times, kind="stable")
        writer.add_messages(channel_ids[order], times[order], [payloads[i] for i in order])


def metadata_records(plan, inputs, summary):
    """Return the metadata records ``{name: {key: text}}`` written into the recording."""
    import dataclasses

    import mcap

    def text(value):
        return json.dumps(value, sort_keys=True, default=str)

    hexapod, station, element_set = inputs.hexapod, inputs.station, inputs.element_set
    eop = summary.get("earth_orientation") or {}
    budget = summary.get("pointing_budget") or {}
    return {
        "tracker": {
            "tool": f"tracker {__version__}",
            "mcap_library": f"mcap-python {getattr(mcap, '__version__', '')}".strip(),
            "orientation_convention": plan.convention.value,
            "rate_hz": f"{plan.rate_hz:g}",
            "geometry_rate_hz": f"{inputs.plan_settings.geometry_rate_hz:g}",
            "scene_rate_hz": f"{inputs.plan_settings.scene_rate_hz:g}",
            "interpolation": plan.interpolation,
            "earth_orientation": inputs.earth_source,
            "earth_orientation_source": eop.get("package") or eop.get("file") or inputs.earth_source,
            "earth_orientation_date": (f"measured to {eop.get('last_measured_utc')}, predicted to "
                                       f"{eop.get('predictions_end_utc')}") if eop else "",
            "earth_orientation_values": eop.get("status", ""),
            "orbit_uncertainty": budget.get("orbit_source", ""),
            "hexapod_geometry": budget.get("hexapod_geometry_source", ""),
            "ephemeris": "JPL DE421 from the skyfield-data package",
            "refraction": (f"{'applied' if inputs.pointing_settings.refraction else 'not applied'}; "
                           f"{'configured weather' if station.weather else 'standard atmosphere'} "
                           f"{dataclasses.asdict(station.refraction_weather())}"),
            "pointing_command": inputs.pointing_settings.command.value,
        },
        "inputs": {
            **({"oem": text(element_set.record()), "oem_source": element_set.source} if element_set.kind == "OEM" else
               {"element_set": element_set.text, "element_set_source": f"{element_set.source}:{element_set.line}"}),
            "station": text(dataclasses.asdict(station)),
            "platform": text(dataclasses.asdict(hexapod.geometry)),
            "error_budget": text(dataclasses.asdict(hexapod.budget)),
            "actuator_tolerance_mm": f"{hexapod.actuator_tolerance_m * 1e3:g}",
            "limits": text(dataclasses.asdict(hexapod.limits)),
            "config_source": inputs.config_source,
        },
        "pass": {"summary": text(summary)},
    }


def safe_metadata(name, record):
    """Return ``(name, record)`` of a metadata record as written: every control character of the name, the keys
    and the values escaped (``\\x1b``), line feeds and tabs of the values kept (:func:`tracker.text.metadata_text`),
    so that a TLE name or a path that holds ESC sequences cannot steer the terminal of whoever runs
    ``mcap info`` on the file, and Foxglove shows it as text. The attachments stay the files as read."""
    return escape(name), {escape(key): metadata_text(value) for key, value in record.items()}


def trajectory_metadata(trajectory, channels):
    """The digest keys of the ``tracker`` record (:mod:`tracker.record.digest`) of the ``/hexapod/legs`` channel
    as written: its log times (the run's, for a retimed plan) and the trajectory's lengths and velocities in
    the units of the messages, each scaled integer the one the fixed-decimal layout writes."""
    from tracker.record.digest import DEFINITION, DEFINITION_KEY, DIGEST_KEY, trajectory_digest

    legs = next(c for c in channels if c.topic == "/hexapod/legs")
    return {DIGEST_KEY: trajectory_digest(legs.times, trajectory.length_m, trajectory.velocity_m_s, unit_mm=1e3),
            DEFINITION_KEY: DEFINITION}


def write_plan(plan, inputs, summary, path, plain=False, extra_channels=(), extra_metadata=None, retime=None):
    """Write the plan to an MCAP file at ``path``, atomically. Returns ``{topic: message count}``.

    ``plain=True`` uses ``json.dumps`` and mcap's ``Writer`` (the reference path). For a live run
    (``tracker track``): ``retime`` maps each plan :class:`~tracker.record.channels.Channel` to the
    one to write (e.g. on the run's timeline), ``extra_channels`` are written after the plan's, and
    ``extra_metadata`` (``{name: {key: text}}``) is added to the metadata records.
    """
    from tracker.plan.heap import release_freed_memory

    release_freed_memory()
    channels = plan_channels(plan, inputs.hexapod, inputs.station, inputs.plan_settings)
    channels = [retime(c) for c in channels] if retime is not None else channels
    channels = channels + list(extra_channels)
    counts = {c.topic: int(len(c.times)) for c in channels}
    with output_file(path) as stream:
        writer = _writer(stream, plain, COMPRESSION_LEVELS[_encoding(channels)])
        writer.start("", f"tracker {__version__}")
        ids = []
        for channel in channels:
            schema_id = writer.register_schema(channel.schema_name, channel.schema_encoding, channel.schema)
            ids.append(writer.register_channel(channel.topic, channel.message_encoding, schema_id,
                                               {"rate": channel.description}))
        for name, record in plan_records(plan, inputs, summary, channels, extra_metadata):
            writer.add_metadata(name, record)
        write_attachments(writer, inputs, int(min(int(c.times[0]) for c in channels if len(c.times))))
        rate_hz = plan.rate_hz if retime is None else _written_rate_hz(channels, plan.rate_hz)
        block_ns = int(1e9 * min(60.0, max(1.0, BLOCK_SAMPLES / rate_hz)))
        _write_messages(writer, channels, ids, block_ns, plain)
        writer.finish()
    return counts


def plan_records(plan, inputs, summary, channels, extra_metadata=None):
    """Return the metadata records of a plan's recording as written: ``[(name, {key: text})]``, the plan's
    (:func:`metadata_records`, the digest of ``channels``' ``/hexapod/legs`` in ``tracker``) then
    ``extra_metadata``'s, each through :func:`safe_metadata`."""
    records = metadata_records(plan, inputs, summary)
    records["tracker"].update(trajectory_metadata(plan.trajectory, channels))
    return [safe_metadata(name, record) for name, record in {**records, **(extra_metadata or {})}.items()]


def write_attachments(writer, inputs, log_time_ns):
    """Attach the configuration actually used (TOML) and the element set (or the OEM file as read) at log_time_ns."""
    writer.add_attachment("config.toml", "application/toml", inputs.config_toml.encode(), log_time_ns)
    element_set = inputs.element_set
    if element_set.kind == "OEM":  # the file as read
        name, media_type = element_set.attachment()
        writer.add_attachment(name, media_type, element_set.text.encode(), log_time_ns)
    else:
        name = "elements.tle" if element_set.kind == "TLE" else "elements.json"
        writer.add_attachment(name, "text/plain", (element_set.text + "\n").encode(), log_time_ns)


def _written_rate_hz(channels, rate_hz):
    """Trajectory samples per second of log time as written (a retimed plan: the run's, e.g. K times the plan's)."""
    legs = next((c for c in channels if c.topic == "/hexapod/legs"), None)
    if legs is None or len(legs.times) < 2 or legs.times[-1] <= legs.times[0]:
        return rate_hz
    return (len(legs.times) - 1) * 1e9 / float(legs.times[-1] - legs.times[0])


class _PlainWriter:
    """mcap's own Writer behind the BulkWriter interface: the reference path."""

    def __init__(self, stream):
        from mcap.writer import CompressionType, Writer

        self._writer = Writer(stream, chunk_size=4 * 1024 * 1024, compression=CompressionType.ZSTD,
                              enable_data_crcs=True)
        self._schemas = {}

    def start(self, profile, library):
        self._writer.start(profile, library)

    def register_schema(self, name, encoding, data):
        key = (name, encoding, bytes(data))  # one record per schema, as the BulkWriter does
        if key not in self._schemas:
            self._schemas[key] = self._writer.register_schema(name, encoding, data)
        return self._schemas[key]

    def register_channel(self, topic, encoding, schema_id, metadata):
        return self._writer.register_channel(topic, encoding, schema_id, metadata)

    def add_metadata(self, name, data):
        self._writer.add_metadata(name, data)

    def add_attachment(self, name, media_type, data, log_time):
        self._writer.add_attachment(0, log_time, name, media_type, data)

    def add_messages(self, channel_ids, log_times, payloads):
        for channel, ns, data in zip(channel_ids.tolist(), log_times.tolist(), payloads):
            self._writer.add_message(channel, ns, data, ns)

    def finish(self):
        self._writer.finish()


def _encoding(channels):
    """The plan's message encoding: "protobuf" when any channel is (a live run's own channels are JSON)."""
    return "protobuf" if any(c.message_encoding == "protobuf" for c in channels) else "json"


def _writer(stream, plain, compression_level):
    if plain:
        return _PlainWriter(stream)
    from tracker.record.bulkwriter import BulkWriter

    return BulkWriter(stream, compression_level)
