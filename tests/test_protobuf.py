"""Protobuf recordings (``tracker plan --encoding protobuf``) against independent readers: the protobuf library,
mcap's own reader and its protobuf decoder, protoc for ``tracker.proto``; and against the JSON twin of the same
plan, field by field, array by array, digest by digest. Property tests of the vectorised encoder and decoder
against the library's parser on random rows."""

import json
import math

from google.protobuf import descriptor_pb2
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
import numpy as np
import pytest

from tracker.exceptions import RecordingError
from tracker.record.bulkwriter import BulkWriter
from tracker.record.jsonlayout import Field
from tracker.record.messages import MESSAGES
from tracker.record.protobuf import descriptors
from tracker.record.protobuf.descriptors import Message, message_classes, schema_bytes
from tracker.record.protobuf.templates import PatchedMessages, varint_length
from tracker.record.protobuf.wire import RowLayout, decode_messages, encode_rows
from tracker.record.read import read_trajectory

from helpers import run

START = ["--start", "2026-12-14T00:00:00Z"]


@pytest.fixture(scope="module")
def twins(tmp_path_factory):
    """The same plan (5 Hz: 14,315 messages, six chunks) as JSON and as protobuf, and the protobuf one by the plain
    (reference) writer."""
    from tracker.cli.main import main

    folder = tmp_path_factory.mktemp("twins")
    paths = {}
    for name, extra in (("json", []), ("protobuf", ["--encoding", "protobuf"]),
                        ("plain", ["--encoding", "protobuf", "--plain-writer"])):
        paths[name] = folder / f"{name}.mcap"
        with pytest.raises(SystemExit) as info:
            main(["plan", *START, "--rate", "5", "--out", str(paths[name]), *extra])
        assert info.value.code == 0
    return paths


def messages(path):
    """``{topic: [(log_time, schema, channel, data)]}`` through mcap's reader, every CRC checked."""
    out = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f, validate_crcs=True).iter_messages():
            out.setdefault(channel.topic, []).append((message.log_time, schema, channel, message.data))
    return out


def plain(message, names_of_enums):
    """A protobuf message as the JSON encoding writes it: every declared field (defaults too), stamps and
    durations as ``{"sec", "nsec"}``, an enum as its number (Foxglove's JSON) or, for ``names_of_enums``, its name."""
    name = message.DESCRIPTOR.full_name
    if name in ("google.protobuf.Timestamp", "google.protobuf.Duration"):
        return {"sec": message.seconds, "nsec": message.nanos}
    out = {}
    for field in message.DESCRIPTOR.fields:
        value = getattr(message, field.name)
        repeated = field.is_repeated if hasattr(field, "is_repeated") else field.label == field.LABEL_REPEATED

        out[field.name] = [_one(field, v, names_of_enums) for v in value] if repeated else \
            _one(field, value, names_of_enums)
    return out


def _one(field, value, names_of_enums):
    if field.message_type is not None:
        return plain(value, names_of_enums)
    if field.enum_type is not None and names_of_enums:
        return field.enum_type.values_by_number[value].name
    return value


def assert_same(json_value, proto_value, where, rel=0.0, absolute=0.0):
    """Every member of the JSON message is in the protobuf one with the same value (floats within the
    tolerances the JSON's printed digits allow: 0 for tracker's own messages)."""
    if isinstance(json_value, dict):
        for key, value in json_value.items():
            assert key in proto_value, f"{where}: {key} missing"
            assert_same(value, proto_value[key], f"{where}.{key}", rel, absolute)
    elif isinstance(json_value, list):
        assert len(json_value) == len(proto_value), where
        for k, (a, b) in enumerate(zip(json_value, proto_value)):
            assert_same(a, b, f"{where}[{k}]", rel, absolute)
    elif isinstance(json_value, float) and not isinstance(proto_value, bool):
        # pytest.approx's own rule (equal, or within max(rel * |expected|, abs)) written out: approx built per
        # float was 3/4 of this file's time over the twins' million floats
        assert proto_value == json_value or abs(proto_value - json_value) <= max(rel * abs(json_value), absolute), \
            f"{where}: {proto_value!r} != {json_value!r} (rel {rel}, abs {absolute})"
        if not rel and not absolute:
            assert math.copysign(1, proto_value) == math.copysign(1, json_value) or json_value == 0, where
    else:
        assert json_value == proto_value, where


# ---------------------------------------------------------------- the schemas


def test_shipped_proto_text_is_the_declarations():
    """``tracker.proto`` is what the declarations print (``python -m tracker.record.protobuf.descriptors``)."""
    assert descriptors.shipped_proto_text() == descriptors.proto_text(MESSAGES.values())


def test_protoc_compiles_tracker_proto_to_the_descriptors_built_in_code(tmp_path):
    """protoc (grpcio-tools), an independent compiler, makes of the shipped text the descriptor tracker builds."""
    from importlib import resources

    protoc = pytest.importorskip("grpc_tools.protoc")
    folder = resources.files("tracker.record.protobuf")
    out = tmp_path / "set.pb"
    assert protoc.main(["protoc", f"-I{folder}", f"--descriptor_set_out={out}", str(folder / "tracker.proto")]) == 0
    compiled = descriptor_pb2.FileDescriptorSet.FromString(out.read_bytes()).file[0]
    built = descriptors.file_proto(MESSAGES.values())
    assert compiled == built, "tracker.proto and the declarations disagree"


def test_field_numbers_are_the_layout_order_then_the_constants():
    legs = MESSAGES["tracker.HexapodLegs"].numbers()
    assert legs["t_s"] == 1 and legs["length_mm"] == 2 and legs["phase"] == 19
    assert legs["pointing_budget_mrad"] == 20 and legs["actuator_tolerance_mm"] == 21


def test_foxglove_schemas_are_complete_descriptor_sets():
    """Each ``foxglove.*`` schema holds its file and every file it imports (google/protobuf/timestamp.proto too)."""
    for name in ("foxglove.SceneUpdate", "foxglove.FrameTransforms", "foxglove.LocationFix", "foxglove.Log"):
        files = descriptor_pb2.FileDescriptorSet.FromString(descriptors.foxglove_schema_bytes(name)).file
        names = [f.name for f in files]
        for k, f in enumerate(files):
            assert set(f.dependency) <= set(names[:k]), f"{name}: {f.name} before its imports"
        assert name in message_classes(descriptors.foxglove_schema_bytes(name))


# ---------------------------------------------------------------- the recordings


def test_channels_schemas_and_counts_are_the_json_twins(twins):
    with open(twins["json"], "rb") as f:
        summary_json = make_reader(f).get_summary()
    with open(twins["protobuf"], "rb") as f:
        summary_pb = make_reader(f).get_summary()
    topics = {c.topic: c for c in summary_json.channels.values()}
    assert [c.topic for c in summary_pb.channels.values()] == list(topics)
    counts_json = {topics_id.topic: summary_json.statistics.channel_message_counts[topics_id.id]
                   for topics_id in summary_json.channels.values()}
    for channel in summary_pb.channels.values():
        schema = summary_pb.schemas[channel.schema_id]
        assert channel.message_encoding == "protobuf" and schema.encoding == "protobuf"
        assert schema.name == summary_json.schemas[topics[channel.topic].schema_id].name
        assert summary_pb.statistics.channel_message_counts[channel.id] == counts_json[channel.topic]
        assert schema.name in message_classes(schema.data)


@pytest.mark.parametrize("writer", ["protobuf", "plain"])
def test_protobuf_messages_decoded_by_the_library_equal_the_json_ones(twins, writer):
    """Every message of every channel, decoded by the protobuf library from the recording's own schemas, holds
    the JSON twin's members and values: tracker's exactly, Foxglove's scene within its JSON digits (%.9g, %.4g)."""
    json_messages, proto_messages = messages(twins["json"]), messages(twins[writer])
    assert json_messages.keys() == proto_messages.keys()
    classes = {}
    for topic, rows in proto_messages.items():
        expected = json_messages[topic]
        assert [t for t, *_ in rows] == [t for t, *_ in expected], topic
        schema = rows[0][1]
        cls = classes.setdefault(schema.name, message_classes(schema.data)[schema.name])
        tolerance = dict(rel=2e-9, absolute=1e-4) if topic == "/hexapod/scene" else {}
        for (_, _, _, data), (_, _, _, text) in zip(rows, expected):
            decoded = plain(cls.FromString(data), names_of_enums=schema.name.startswith("tracker."))
            assert_same(json.loads(text), decoded, topic, **tolerance)


def test_mcap_protobuf_decoder_reads_every_message(twins):
    """mcap's own protobuf support (``mcap-protobuf-support``) decodes every message of the recording."""
    decoder = pytest.importorskip("mcap_protobuf.decoder")
    counts = {}
    with open(twins["protobuf"], "rb") as f:
        reader = make_reader(f, decoder_factories=[decoder.DecoderFactory()], validate_crcs=True)
        for _, channel, _, proto in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/hexapod/legs":
                assert len(proto.length_mm) == 6
    assert counts == {topic: len(rows) for topic, rows in messages(twins["json"]).items()}


def test_read_trajectory_of_both_encodings_is_the_same_bit_for_bit(twins):
    """Both routes of both encodings give the same arrays, to the bit, and the recorded digest is the JSON twin's."""
    import dataclasses

    reference = read_trajectory(twins["json"])
    for path, fast in ((twins["protobuf"], True), (twins["protobuf"], False), (twins["plain"], True)):
        got = read_trajectory(path, fast=fast)
        for f in dataclasses.fields(reference):
            a, b = getattr(reference, f.name), getattr(got, f.name)
            if isinstance(a, np.ndarray):
                assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), f.name
        assert got.convention == reference.convention
        recorded, computed = got.digests()
        assert recorded == computed == reference.digests()[0]


def test_export_of_both_encodings_is_byte_identical(twins, tmp_path, capsys):
    for name in ("json", "protobuf"):
        status, _, _ = run(capsys, "export", str(twins[name]), "--csv", str(tmp_path / f"{name}.csv"),
                           "--pvt", str(tmp_path / f"{name}.pvt"))
        assert status == 0
    assert (tmp_path / "json.csv").read_bytes() == (tmp_path / "protobuf.csv").read_bytes()
    assert (tmp_path / "json.pvt").read_bytes() == (tmp_path / "protobuf.pvt").read_bytes()


def test_the_fast_reader_decodes_the_rows_by_layout_not_by_library(twins, monkeypatch):
    """The plan's rows fit their layouts: read_trajectory never falls back to the protobuf library for them."""
    from tracker.record.protobuf import codec

    def refuse(*args, **kwargs):
        raise AssertionError("decoded message by message")

    monkeypatch.setattr(codec, "decode_messages", refuse)
    assert len(read_trajectory(twins["protobuf"]).time_ns) > 1500  # 1,741


# ---------------------------------------------------------------- damaged and foreign files


def _recording(path, legs_rows, angles_rows=None, legs_schema=None):
    """A small recording of ``/hexapod/legs`` and ``/platform/angles`` protobuf rows (lists of bytes)."""
    legs = MESSAGES["tracker.HexapodLegs"]
    angles_rows = angles_rows if angles_rows is not None else _rows(MESSAGES["tracker.PlatformAngles"],
                                                                     len(legs_rows))
    data = schema_bytes(MESSAGES.values())
    with open(path, "wb") as stream:
        writer = BulkWriter(stream)
        writer.start("", "test")
        ids = []
        for topic, name in (("/hexapod/legs", legs.name), ("/platform/angles", "tracker.PlatformAngles")):
            schema = writer.register_schema(name, "protobuf", legs_schema if legs_schema and "Legs" in name else data)
            ids.append(writer.register_channel(topic, "protobuf", schema))
        times = 1_800_000_000_000_000_000 + np.arange(len(legs_rows), dtype=np.int64) * 100_000_000
        writer.add_block([(ids[0], times, legs_rows), (ids[1], times, angles_rows)])
        writer.finish()
    return path


def _columns(message, n, rng=None):
    rng = rng or np.random.default_rng(1)
    out = {}
    for f in message.fields:
        shape = (n, f.size) if f.size else (n,)
        out[f.name] = (rng.integers(0, len(f.choices), shape) if f.kind == "enum" else
                       rng.integers(-5, 2000, shape) if f.kind == "int" else
                       rng.random(shape) > 0.5 if f.kind == "bool" else rng.normal(0, 1000, shape))
    return out


def _rows(message, n, rng=None):
    constants = {name: {"str": "tilt", "int": 7, "float": 1.5}[kind] for name, kind in message.constants.items()}
    return list(map(bytes, encode_rows(message, _columns(message, n, rng), constants)))


def test_a_malformed_message_is_one_line_not_a_traceback(tmp_path, capsys):
    rows = _rows(MESSAGES["tracker.HexapodLegs"], 20)
    rows[7] = rows[7][:-3]  # cut short: another length, decoded by the library, which refuses it
    path = _recording(tmp_path / "cut.mcap", rows)
    with pytest.raises(RecordingError, match=r"/hexapod/legs: a message is not a tracker.HexapodLegs protobuf"):
        read_trajectory(path)
    status, out, err = run(capsys, "export", str(path), "--csv", str(tmp_path / "x.csv"))
    assert status == 2 and err.startswith("tracker: error: ") and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "x.csv").exists()


def test_an_enum_value_the_schema_does_not_name_is_an_error(tmp_path):
    rows = _rows(MESSAGES["tracker.HexapodLegs"], 10)
    layout = RowLayout.of(rows[0], descriptors.message_proto(MESSAGES["tracker.HexapodLegs"]), "tracker.HexapodLegs")
    at = layout.members["phase"][2]
    rows = [r[:at] + bytes([9]) + r[at + 1:] if k == 4 else r for k, r in enumerate(rows)]
    with pytest.raises(RecordingError, match=r"phase '9' is not one of park, approach, track, return"):
        read_trajectory(_recording(tmp_path / "enum.mcap", rows))


def test_rows_of_another_writer_read_through_the_library(tmp_path):
    """Rows as the protobuf library writes them (zeros left out, so of several lengths) read the same."""
    legs = MESSAGES["tracker.HexapodLegs"]
    cls = message_classes(schema_bytes(MESSAGES.values()))[legs.name]
    ours = _rows(legs, 30)
    theirs = [cls.FromString(r).SerializeToString() for r in ours]
    theirs[3] = cls.FromString(theirs[3])
    theirs[3].pose_flags = 0  # left out on the wire
    theirs[3] = theirs[3].SerializeToString()
    a = read_trajectory(_recording(tmp_path / "ours.mcap", ours))
    b = read_trajectory(_recording(tmp_path / "theirs.mcap", theirs))
    assert np.array_equal(a.length_mm, b.length_mm) and np.array_equal(a.phase, b.phase)
    assert b.pose_flags[3] == 0 and np.array_equal(np.delete(a.pose_flags, 3), np.delete(b.pose_flags, 3))


def test_a_schema_that_is_not_a_descriptor_set_is_an_error(tmp_path):
    rows = _rows(MESSAGES["tracker.HexapodLegs"], 5)
    with pytest.raises(RecordingError, match=r"/hexapod/legs: its protobuf schema 'tracker.HexapodLegs' is not a "
                                             r"FileDescriptorSet"):
        read_trajectory(_recording(tmp_path / "schema.mcap", rows, legs_schema=b"\xff\xff\xff"))


# ---------------------------------------------------------------- the codecs against the library, property tests

_KINDS = st.sampled_from(["float", "int", "bool", "enum"])


@st.composite
def declarations(draw):
    """A random message: 1-20 fields of every kind, scalars and arrays, and constants."""
    count = draw(st.integers(1, 20))
    fields = []
    for k in range(count):
        kind = draw(_KINDS)
        choices = (f"a{k}", f"bb{k}", f"ccc{k}")[:draw(st.integers(1, 3))] if kind == "enum" else ()
        fields.append(Field(f"f{k}", kind, size=draw(st.sampled_from([0, 0, 1, 3, 6])),
                            decimals=draw(st.integers(0, 9)), choices=choices))
    constants = {f"c{k}": draw(st.sampled_from(["float", "int", "str"])) for k in range(draw(st.integers(0, 3)))}
    return Message("test.Random", tuple(fields), constants)


@settings(max_examples=60, deadline=None)
@given(declarations(), st.integers(1, 40), st.integers(0, 2**32 - 1))
def test_encoded_rows_parse_in_the_library_and_decode_back(message, n, seed):
    """encode_rows -> the protobuf library's parser gives the rounded values; RowLayout.decode gives what the
    library's parser gives, for random declarations and random rows."""
    rng = np.random.default_rng(seed)
    columns = _columns(message, n, rng)
    for f in message.fields:
        if f.kind == "float":  # within what a fixed layout holds: |v| 10**d < 1e15
            columns[f.name] = columns[f.name] * 10.0 ** rng.integers(-6, 12 - f.decimals) * (rng.random() > 0.1)
    constants = {name: {"str": "é" * int(rng.integers(0, 200)), "int": int(rng.integers(-2**62, 2**62)),
                        "float": float(rng.normal())}[kind] for name, kind in message.constants.items()}
    rows = encode_rows(message, columns, constants)
    proto = descriptor_pb2.FileDescriptorProto(name="t.proto", package="test", syntax="proto3")
    proto.message_type.append(descriptors.message_proto(message))
    data = descriptor_pb2.FileDescriptorSet(file=[proto]).SerializeToString()
    cls = message_classes(data)["test.Random"]
    wanted = {f.name: ("str" if f.kind == "enum" else f.kind, f.size) for f in message.fields}
    parsed = decode_messages(cls, [bytes(r) for r in rows], wanted)
    layout = RowLayout.of(bytes(rows[0]), proto.message_type[0], "test.Random")
    assert layout is not None and layout.fits(np.pad(rows, ((0, 0), (0, layout.width - rows.shape[1]))))
    decoded = layout.decode(np.pad(rows, ((0, 0), (0, layout.width - rows.shape[1]))), wanted)
    for f in message.fields:
        expected = np.array([p[f.name] for p in parsed]).reshape(decoded[f.name].shape)
        if f.kind == "float":
            scale = 10.0 ** f.decimals
            assert np.array_equal(expected, np.rint(columns[f.name] * scale) / scale + 0.0), f.name
        assert np.array_equal(decoded[f.name], expected), f.name
    for name, value in constants.items():
        assert getattr(cls.FromString(bytes(rows[-1])), name) == value


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(-10**18, 4 * 10**18), min_size=1, max_size=30), st.integers(0, 2**32 - 1))
def test_patched_messages_are_the_librarys_messages(times, seed):
    """Foxglove messages patched by numpy parse to the messages the library builds one by one, whatever the
    varint length of the stamps' nanos (0 to 5 bytes) and for times outside the 5-byte seconds too."""
    from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix

    rng = np.random.default_rng(seed)
    times = np.array(times, dtype=np.int64)
    times[rng.random(len(times)) < 0.3] //= 10**9 * 10**9  # whole seconds: nanos 0, left out
    values = rng.normal(0, 100, (len(times), 3)) * (rng.random((len(times), 3)) > 0.2)

    def build(v, seconds, nanos):
        fix = LocationFix(frame_id="satellite", latitude=v[0], longitude=v[1], altitude=v[2])
        fix.timestamp.seconds, fix.timestamp.nanos = seconds, nanos
        return fix

    encoded = PatchedMessages(build, 3).encode(times, values)
    for data, ns, v in zip(encoded, times.tolist(), values.tolist()):
        assert LocationFix.FromString(data) == build(v, ns // 10**9, ns % 10**9)


def test_varint_lengths():
    values = np.array([0, 1, 127, 128, 16383, 16384, 2**28 - 1, 2**28, 999_999_999])
    assert varint_length(values).tolist() == [0, 1, 1, 2, 2, 3, 4, 5, 5]


# ---------------------------------------------------------------- a new channel: one declaration, or a clear error

def test_a_new_message_is_one_declaration(monkeypatch):
    """A channel of tracker's own (a made-up /example/scan, say) is one Message in MESSAGES: the JSON Schema,
    the protobuf descriptor in the recording's schema, tracker.proto and both encoders follow from it."""
    from tracker.record import channels

    scan = Message("tracker.ExampleScan", (Field("t_s", decimals=6), Field("offset_urad", size=2, decimals=3),
                                               Field("pattern", "enum", choices=("spiral", "raster"))),
                   {"fov_mrad": "float"}, {"offset_urad": "scan offset from the predicted track"}, "/example/scan")
    monkeypatch.setitem(channels.MESSAGES, scan.name, scan)
    assert channels.declared(scan.name, {"fov_mrad": 2.0}) is scan
    cls = message_classes(schema_bytes(channels.MESSAGES.values()))[scan.name]
    assert [f.name for f in cls.DESCRIPTOR.fields] == ["t_s", "offset_urad", "pattern", "fov_mrad"]
    assert "message ExampleScan {" in descriptors.proto_text(channels.MESSAGES.values())
    columns = {"t_s": np.array([0.5]), "offset_urad": np.array([[1.25, -3.5]]), "pattern": np.array([1])}
    parsed = cls.FromString(bytes(encode_rows(scan, columns, {"fov_mrad": 2.0})[0]))
    assert (parsed.t_s, list(parsed.offset_urad), parsed.pattern, parsed.fov_mrad) == (0.5, [1.25, -3.5], 1, 2.0)


def test_an_undeclared_message_or_a_json_channel_in_a_protobuf_plan_is_an_error_that_names_it(monkeypatch, tmp_path):
    from tracker.record import channels

    with pytest.raises(ValueError, match=r"tracker\.ExampleScan: not declared in tracker\.record\.messages"):
        channels.declared("tracker.ExampleScan")
    with pytest.raises(ValueError, match=r"tracker\.HexapodLegs: constants \['x'\] are not the declared"):
        channels.declared("tracker.HexapodLegs", {"x": 1})
    with pytest.raises(ValueError, match=r"foxglove\.Nope: not one of Foxglove's protobuf schemas"):
        descriptors.foxglove_schema_bytes("foxglove.Nope")
    json_channel = channels.Channel("/example/scan", "tracker.ExampleScan", b"{}", np.zeros(1, np.int64),
                                    lambda lo, hi, plain: [b"{}"], "1 Hz")
    with pytest.raises(ValueError, match=r"/example/scan: a json channel \(tracker\.ExampleScan\) in a "
                                         r"protobuf plan: declare its message"):
        channels._all_in("protobuf", [json_channel])
    assert channels._all_in("json", [json_channel]) == [json_channel]
    # the plan itself: a declaration missing is refused before anything is written
    monkeypatch.delitem(channels.MESSAGES, "tracker.HexapodLegs")
    from tracker.cli.main import main

    with pytest.raises(ValueError, match=r"tracker\.HexapodLegs: not declared"):
        main(["plan", *START, "--rate", "2", "--encoding", "protobuf", "--out", str(tmp_path / "never.mcap")])
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- a live run of a protobuf plan (the live recording)

def test_a_rehearsal_of_a_protobuf_plan_records_protobuf_plan_channels_on_the_run_timeline(tmp_path, capsys):
    """tracker track --encoding protobuf against the controller simulator: the live recording (written as it goes)
    names its plan channels protobuf (they are: the library parses them), their Foxglove stamps are the run's log
    times, the controller channels are JSON, and read_trajectory of it checks its own digest."""
    from pathlib import Path

    from tracker.live.sim import ControllerSim

    short_pass = str(Path(__file__).parent / "data" / "track-short-pass.toml")
    plan = ["--config", short_pass, "--start", "2026-12-14T00:00:00Z", "--rate", "5"]
    out = tmp_path / "track.mcap"
    planned = None
    with ControllerSim("127.0.0.1", port=0, initial_length_mm=1000.0, speed_max_mm_s=1e4, watchdog_ms=3000,
                       acceleration_max_mm_s2=1e6) as sim:
        host, port = sim.address
        code, _, err = run(capsys, "track", *plan, "--encoding", "protobuf", "--controller", f"{host}:{port}",
                           "--rehearse", "1", "--speed", "50", "--force", "--out", str(out))
    assert code == 0, err
    found = messages(out)
    encodings = {topic: rows[0][2].message_encoding for topic, rows in found.items()}
    assert {t: e for t, e in encodings.items() if t.startswith("/controller/")} == dict.fromkeys(
        ("/controller/setpoints", "/controller/status", "/controller/tracking_error", "/controller/events"), "json")
    assert {e for t, e in encodings.items() if not t.startswith("/controller/")} == {"protobuf"}
    classes = message_classes(found["/tf"][0][1].data)
    for log_time, schema, _, data in found["/tf"]:
        transforms = classes[schema.name].FromString(data).transforms
        assert {t.timestamp.seconds * 10**9 + t.timestamp.nanos for t in transforms} == {log_time}
    legs = message_classes(found["/hexapod/legs"][0][1].data)["tracker.HexapodLegs"]
    assert len(legs.FromString(found["/hexapod/legs"][0][3]).length_mm) == 6
    planned = read_trajectory(out)
    recorded, computed = planned.digests()
    assert recorded == computed and len(planned.time_ns) == len(found["/hexapod/legs"])
    # and that recording replayed (its protobuf messages copied a block at a time onto a new timeline)
    again = tmp_path / "again.mcap"
    with ControllerSim("127.0.0.1", port=0, initial_length_mm=1000.0, speed_max_mm_s=1e4, watchdog_ms=3000,
                       acceleration_max_mm_s2=1e6) as sim:
        host, port = sim.address
        code, _, err = run(capsys, "track", "--replay", str(out), "--config", short_pass, "--controller",
                           f"{host}:{port}", "--rehearse", "1", "--speed", "50", "--force", "--out", str(again))
    assert code == 0, err
    replayed = messages(again)
    assert [r[0] for r in replayed["/tf"]] != [r[0] for r in found["/tf"]]  # another timeline
    for log_time, schema, channel, data in replayed["/tf"] + replayed["/hexapod/scene"]:
        message = message_classes(schema.data)[schema.name].FromString(data)
        stamps = [t.timestamp for t in message.transforms] if channel.topic == "/tf" else \
            [e.timestamp for e in message.entities]
        assert {t.seconds * 10**9 + t.nanos for t in stamps} == {log_time}
    assert [r[3] for r in replayed["/hexapod/legs"]] == [r[3] for r in found["/hexapod/legs"]]


def test_json_chunks_are_zstd_level_1_and_protobuf_level_2(twins):
    """Each chunk of a JSON plan is its records compressed at zstd level 1 (smaller and faster than 2 on the
    fixed-layout rows: tracker.record.writer.COMPRESSION_LEVELS), of a protobuf plan at level 2."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader
    import zstandard

    for name, level in (("json", 1), ("protobuf", 2)):
        with open(twins[name], "rb") as f:
            chunks = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
        assert chunks
        for chunk in chunks:
            assert chunk.compression == "zstd"
            records = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
            assert zstandard.ZstdCompressor(level=level).compress(records) == chunk.data, name
