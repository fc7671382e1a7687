"""The recording's MCAP layer: the data section in time order, every CRC, one record per schema, the bulk
writer against mcap's own Writer and reader, the fixed-layout JSON both ways, and the fast reader
against the plain one and against files of other tools."""

import dataclasses
import io
import json
import struct
import zlib

from mcap.reader import make_reader
from mcap.records import Channel, DataEnd, Message, Schema
from mcap.stream_reader import StreamReader
import numpy as np
import pytest

import tracker
from tracker.record import foxglove
from tracker.record.bulkwriter import BulkWriter
from tracker.record.jsonlayout import Field, Layout, RowTemplate
from tracker.record.read import LEG_MEMBERS, read_trajectory

from helpers import run

START = ["--start", "2026-12-14T00:00:00Z"]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("recording") / "pass.mcap"
    from tracker.cli.main import main

    with pytest.raises(SystemExit) as info:
        main(["plan", "--config", "paper", *START, "--rate", "10", "--out", str(path)])
    assert info.value.code == 0
    return path


def stream_records(path, validate_crcs=False):
    """Every record of the file in file order, read without the index (a stream, a recovered file)."""
    with open(path, "rb") as f:
        return list(StreamReader(f, validate_crcs=validate_crcs).records)


def data_section(records):
    return records[:next(i for i, r in enumerate(records) if isinstance(r, DataEnd)) + 1]


# ---------------------------------------------------------------- the data section


def test_messages_in_file_order_never_go_back_in_time(recording):
    records = data_section(stream_records(recording))
    messages = [r for r in records if isinstance(r, Message)]
    assert len(messages) > 1000
    keys = [(m.log_time, m.channel_id) for m in messages]
    assert keys == sorted(keys)  # time order, ties in channel order
    channels = {r.id for r in records if isinstance(r, Channel)}
    assert {m.channel_id for m in messages} == channels  # every channel interleaved in one stream


def test_data_section_crc_and_the_other_crcs(recording):
    data = recording.read_bytes()
    # walk the records from the leading magic to DataEnd, independently of the mcap package
    position = 8
    while data[position] != 0x0F:
        (length,) = struct.unpack_from("<Q", data, position + 1)
        position += 9 + length
    (crc,) = struct.unpack_from("<I", data, position + 9)
    assert crc != 0 and crc == zlib.crc32(data[:position])
    # the summary CRC: from the summary's start through the footer's summary_offset_start field
    footer = len(data) - 8 - 29
    opcode, _, summary_start, _, summary_crc = struct.unpack_from("<BQQQI", data, footer)
    assert opcode == 0x02 and summary_start == position + 13
    assert summary_crc == zlib.crc32(data[summary_start:footer + 25])
    # mcap's own stream reader checks the data section's and every chunk's CRC
    assert any(isinstance(r, Message) for r in stream_records(recording, validate_crcs=True))


def test_one_schema_record_per_schema(recording):
    records = data_section(stream_records(recording))
    names = [r.name for r in records if isinstance(r, Schema)]
    assert len(names) == len(set(names)) == 8
    channels = {r.topic: r for r in records if isinstance(r, Channel)}
    assert channels["/satellite/location"].schema_id == channels["/station/location"].schema_id


def test_chunks_do_not_overlap_in_time(recording):
    """Chunks do not overlap in time: each chunk's messages come after the previous chunk's."""
    with open(recording, "rb") as f:
        indexes = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(indexes) > 1
    for before, after in zip(indexes, indexes[1:]):
        assert before.message_end_time < after.message_start_time


# ---------------------------------------------------------------- the bulk writer against mcap's Writer


def _random_blocks(rng):
    """Blocks of (channel, times, payloads): two fixed-size channels at every sample, a variable-size one at
    a tenth of them (ties with the others), repeated times within one channel, and batches: 40 messages
    of one channel at one time (as a live run records the setpoints sent together), which makes frames
    too wide to code as one integer."""
    blocks, t = [], 0
    for size in (50, 1, 7, 120):
        times = t + np.arange(size, dtype=np.int64) * 1000
        t = int(times[-1]) + 1000
        fixed_a = rng.integers(32, 127, (size, 23), dtype=np.uint8)
        fixed_b = rng.integers(0, 256, (size, 61), dtype=np.uint8)
        some = times[::10]
        variable = [bytes(rng.integers(0, 256, int(rng.integers(0, 40)), dtype=np.uint8)) for _ in some]
        repeated = np.repeat(times[:3], 2)
        batches = np.repeat(times[:2], 40)
        batch_rows = rng.integers(32, 127, (len(batches), 17), dtype=np.uint8)
        blocks.append([(1, times, fixed_a), (2, times, fixed_b), (3, some, variable),
                       (4, repeated, [b"x%d" % i for i in range(len(repeated))]), (5, batches, batch_rows)])
    return blocks


def _write_both(rng, tmp_path):
    from mcap.writer import CompressionType, Writer

    blocks = _random_blocks(rng)
    topics = {1: "/a", 2: "/b", 3: "/c", 4: "/d", 5: "/e"}
    bulk_path, plain_path = tmp_path / "bulk.mcap", tmp_path / "plain.mcap"
    with open(bulk_path, "wb") as stream:
        bulk = BulkWriter(stream)
        bulk.start("", "test")
        schema = bulk.register_schema("s", "jsonschema", b"{}")
        assert bulk.register_schema("s", "jsonschema", b"{}") == schema
        for channel, topic in topics.items():
            assert bulk.register_channel(topic, "json", schema, {"k": topic}) == channel
        bulk.add_metadata("meta", {"a": "1", "b": "two"})
        bulk.add_attachment("a.txt", "text/plain", b"attached", 5, 3)
        for block in blocks:
            bulk.add_block(block)
        bulk.finish()
    with open(plain_path, "wb") as stream:
        writer = Writer(stream, chunk_size=1 << 20, compression=CompressionType.ZSTD, enable_data_crcs=True)
        writer.start("", "test")
        schema = writer.register_schema("s", "jsonschema", b"{}")
        for topic in topics.values():
            writer.register_channel(topic, "json", schema, {"k": topic})
        writer.add_metadata("meta", {"a": "1", "b": "two"})
        writer.add_attachment(3, 5, "a.txt", "text/plain", b"attached")
        sequence = dict.fromkeys(topics, 0)
        for block in blocks:
            messages = []
            for channel, times, payloads in block:
                rows = [bytes(p) for p in payloads]
                for i, (ns, data) in enumerate(zip(times.tolist(), rows)):
                    messages.append((ns, channel, sequence[channel] + i, data))
                sequence[channel] += len(rows)
            for ns, channel, number, data in sorted(messages, key=lambda m: (m[0], m[1], m[2])):
                writer.add_message(channel, ns, data, ns, number)
        writer.finish()
    return bulk_path, plain_path


def _everything(path):
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        indexed = [(c.topic, m.log_time, m.publish_time, m.sequence, m.data)
                   for _, c, m in reader.iter_messages(log_time_order=False)]
        ordered = [(c.topic, m.log_time, m.sequence, m.data) for _, c, m in reader.iter_messages()]
        metadata = [(m.name, m.metadata) for m in reader.iter_metadata()]
        attachments = [(a.name, a.media_type, a.data, a.log_time, a.create_time) for a in reader.iter_attachments()]
    stream = [(r.channel_id, r.log_time, r.sequence, r.data) for r in stream_records(path, validate_crcs=True)
              if isinstance(r, Message)]
    statistics = summary.statistics
    return {"indexed": sorted(indexed), "ordered": ordered, "stream": stream, "metadata": metadata,
            "attachments": attachments, "counts": (statistics.message_count, statistics.channel_message_counts,
                                                   statistics.message_start_time, statistics.message_end_time,
                                                   statistics.schema_count, statistics.channel_count),
            "channels": sorted((c.id, c.topic, c.schema_id, c.metadata) for c in summary.channels.values())}


def test_bulk_writer_writes_what_mcaps_writer_writes(rng, tmp_path):
    bulk_path, plain_path = _write_both(rng, tmp_path)
    bulk, plain = _everything(bulk_path), _everything(plain_path)
    assert bulk["stream"] == plain["stream"]  # the same messages in the same file order
    for key in ("indexed", "ordered", "metadata", "attachments", "counts", "channels"):
        assert bulk[key] == plain[key], key


def test_bulk_writer_refuses_blocks_that_go_back_in_time(tmp_path):
    with open(tmp_path / "x.mcap", "wb") as stream:
        writer = BulkWriter(stream)
        writer.start()
        channel = writer.register_channel("/x", "json", writer.register_schema("x", "jsonschema", b"{}"))
        writer.add_block([(channel, np.array([10, 20]), [b"{}", b"{}"])])
        writer.add_block([(channel, np.array([20]), [b"{}"])])  # equal to the last: still in order
        with pytest.raises(ValueError, match="back in time"):
            writer.add_block([(channel, np.array([19]), [b"{}"])])


# ---------------------------------------------------------------- the fixed JSON layout


def _random_columns(rng, fields, n, places=18):
    """Random values for a layout's fields, with at most ``places`` digits each."""
    columns = {}
    for f in fields:
        shape = (n, f.size) if f.size else (n,)
        if f.kind == "bool":
            columns[f.name] = rng.random(shape) > 0.5
        elif f.kind == "int":
            columns[f.name] = rng.integers(-10 ** 6, 10 ** min(9, places - 1), shape)
        else:
            scale = 10.0 ** rng.integers(-6, places - f.decimals - 2)
            values = rng.normal(0.0, scale, shape)
            values[rng.random(shape) < 0.1] = 0.0
            values[rng.random(shape) < 0.05] = -1e-30  # rounds to zero: written "0.000..."
            columns[f.name] = values
    return columns


FIELDS = [Field("t", decimals=6), Field("v", size=6, decimals=4), Field("big", decimals=0), Field("ok", "bool", size=3),
          Field("n", "int", size=2), Field("tiny", decimals=10)]


def test_layout_round_trips_through_json_loads(rng):
    layout = Layout(FIELDS, {"name": "tilt", "k": 1.5})
    for n in (1, 2, 37, 400):
        columns = _random_columns(rng, FIELDS, n)
        matrix = layout.encode_matrix(columns)
        assert matrix.shape[0] == n
        for i, row in enumerate(matrix):
            message = json.loads(row.tobytes())
            assert list(message) == ["name", "k"] + [f.name for f in FIELDS]
            assert message["name"] == "tilt" and message["k"] == 1.5
            for f in FIELDS:
                expected = columns[f.name][i]
                if f.kind == "float":
                    expected = np.round(expected, f.decimals)
                assert np.array_equal(np.array(message[f.name]), expected), f.name
                kind = {"bool": bool, "int": int, "float": float if f.decimals else int}[f.kind]
                assert all(type(v) is kind for v in np.atleast_1d(message[f.name]).tolist()), f.name


def _python_rows(layout, columns, n):
    """The rows of ``layout`` by Python's own formatting, one value at a time: each number its scaled
    integer's digits with the point, right aligned to the widest of its field (a space for the sign
    at least), booleans ``true ``/``false``, enums quoted and left aligned: the bytes
    :meth:`Layout.encode_matrix` must give (an independent route to them)."""
    texts = []
    for f in layout.fields:
        value = np.asarray(columns[f.name]).reshape(n, -1)
        if f.kind == "bool":
            texts.append([["true " if v else "false" for v in row] for row in value.tolist()])
            continue
        if f.kind == "enum":
            width = max(len(c) for c in f.choices) + 2
            texts.append([[json.dumps(f.choices[int(v)]).ljust(width) for v in row] for row in value.tolist()])
            continue
        decimals = f.decimals if f.kind == "float" else 0
        scaled = np.rint(value * 10.0**decimals).astype(np.int64) if f.kind == "float" else value.astype(np.int64)

        def text(v, decimals=decimals):
            digits = str(abs(v)).rjust(decimals + 1, "0")
            return ("-" if v < 0 else "") + (digits[:-decimals] + "." + digits[-decimals:] if decimals else digits)

        words = [[text(v) for v in row] for row in scaled.tolist()]
        width = 1 + max(len(w.lstrip("-")) for row in words for w in row)
        texts.append([[w.rjust(width) for w in row] for row in words])
    head = "{" + "".join(f"{json.dumps(k)}:{json.dumps(v)}," for k, v in layout.constants.items())
    rows = []
    for i in range(n):
        members = [json.dumps(f.name) + ":" + ("[" + ",".join(t[i]) + "]" if f.size else t[i][0])
                   for f, t in zip(layout.fields, texts)]
        rows.append((head + ",".join(members) + "}").encode())
    return rows


def test_layout_rows_are_the_bytes_of_python_formatting(rng):
    # integer parts of one to four places (the tables) and wider (digit by digit), negative zeros, more
    # rows than a slice of the writer, enums and booleans
    fields = FIELDS + [Field("phase", "enum", choices=("park", "track", "approach")), Field("w", size=3, decimals=3)]
    layout = Layout(fields, {"name": "tilt", "k": 1.5})
    for n, places in ((1, 18), (7, 16), (300, 14), (2500, 13)):
        columns = _random_columns(rng, FIELDS, n, places)
        columns["phase"] = rng.integers(0, 3, n)
        columns["w"] = rng.uniform(-10.0 ** rng.integers(0, 5), 10.0, (n, 3))
        matrix = layout.encode_matrix(columns)
        expected = _python_rows(layout, columns, n)
        assert len({len(row) for row in expected}) == 1
        assert [row.tobytes() for row in matrix] == expected


def test_layout_refuses_what_json_cannot_hold():
    layout = Layout([Field("x", decimals=3)])
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(ValueError, match="not finite"):
            layout.encode_matrix({"x": np.array([1.0, bad])})
    with pytest.raises(ValueError, match="too many digits"):
        layout.encode_matrix({"x": np.array([1e16])})


def test_row_template_decodes_as_json_loads(rng):
    layout = Layout(FIELDS, {"name": "tilt"})
    wanted = {"t": ("float", 0), "v": ("float", 6), "ok": ("bool", 3), "n": ("int", 2), "tiny": ("float", 0)}
    for n in (1, 5, 300):
        matrix = layout.encode_matrix(_random_columns(rng, FIELDS, n, places=15))
        template = RowTemplate.of(matrix[0].tobytes())
        rows = np.zeros((n, template.width), dtype=np.uint8)
        rows[:, :matrix.shape[1]] = matrix
        assert template.fits(rows) and template.constant("name") == "tilt"
        decoded = template.decode(rows, wanted)
        messages = [json.loads(row.tobytes()) for row in matrix]
        for name, (kind, _) in wanted.items():
            dtype = {"float": float, "int": np.int64, "bool": bool}[kind]
            expected = np.array([m[name] for m in messages], dtype=dtype)
            assert decoded[name].dtype == expected.dtype and np.array_equal(decoded[name], expected), name
            if kind == "float":
                assert np.array_equal(np.signbit(decoded[name]), np.signbit(expected)), name
    # more than 15 digits: not exact in a double's integers: refused, to be read by json.loads
    wide = layout.encode_matrix({**_random_columns(rng, FIELDS, 3, places=15), "t": np.array([1e10, 0.0, 1.0])})
    template = RowTemplate.of(wide[0].tobytes())
    rows = np.zeros((3, template.width), dtype=np.uint8)
    rows[:, :wide.shape[1]] = wide
    assert template.decode(rows, {"t": ("float", 0)}) is None and template.decode(rows, {"n": ("int", 2)}) is not None


def test_row_template_signs_zeros_and_refusals():
    rows_text = [b'{"a":[ -0.00, 12.50,-99.99],"b":  -3,"c":"x"}',
                 b'{"a":[  0.00,-12.50, 99.99],"b":   0,"c":"x"}',
                 b'{"a":[ -1.25,  0.01, -0.01],"b":-999,"c":"x"}']
    template = RowTemplate.of(rows_text[0])
    rows = np.zeros((3, template.width), dtype=np.uint8)
    for i, text in enumerate(rows_text):
        rows[i, :len(text)] = np.frombuffer(text, np.uint8)
    assert template.fits(rows)
    decoded = template.decode(rows, {"a": ("float", 3), "b": ("int", 0)})
    expected = np.array([json.loads(t)["a"] for t in rows_text])
    assert np.array_equal(decoded["a"], expected) and np.array_equal(np.signbit(decoded["a"]), np.signbit(expected))
    assert decoded["b"].tolist() == [-3, 0, -999]
    # a row of the same shape but another structure does not fit; a number not in fixed point is refused
    other = rows.copy()
    other[1, 2] = ord("A")
    assert not template.fits(other)
    exponent = rows.copy()
    exponent[2, 6:12] = np.frombuffer(b"1.2e-1", np.uint8)  # -1.25 -> 1.2e-1, same width, valid JSON
    assert template.fits(exponent) and template.decode(exponent, {"a": ("float", 3)}) is None
    assert RowTemplate.of(b'{"a":1,"a":2}') is None and RowTemplate.of(b'{"a":{"b":1}}') is None


def test_foxglove_batches_are_the_messages_one_by_one(rng):
    times = np.array([0, 1_999_999_999, 1_797_212_695_800_000_001], dtype=np.int64)
    q = rng.normal(size=(3, 4))
    q[0] = [-0.0, 0.0, 1e-17, 1.0]
    position = np.array([0.0, 0.1, 1.2])
    base = np.array([0.0, 0.0, 0.7071067811865476, 0.7071067811865476])
    assert foxglove.frame_transforms_batch(times, base, position, q) == [
        foxglove.frame_transforms(int(t), base, position, qi) for t, qi in zip(times, q)]
    lat, lon, alt = rng.uniform(-90, 90, 3), np.array([-180.0, 179.9, 540.25]), rng.uniform(0, 1e6, 3)
    assert foxglove.location_fix_batch(times, "satellite", lat, lon, alt) == [
        foxglove.location_fix(int(t), "satellite", a, b, c) for t, a, b, c in zip(times, lat, lon, alt)]
    from tracker.cli.config import load_config
    from tracker.hexapod.attitude import rotation_matrix

    geometry = load_config().hexapod.geometry
    scene = foxglove.HexapodScene(geometry.base_joints_m(), geometry.platform_joints_m(), 0.9, 1.4)
    rotations = rotation_matrix(rng.uniform(-3, 3, 3), rng.uniform(-0.5, 0.5, 3), load_config().hexapod.convention)
    lengths = rng.uniform(0.8, 1.5, (3, 6))
    assert scene.messages(times, position, rotations, lengths) == [
        scene.message(int(t), position, r, c) for t, r, c in zip(times, rotations, lengths)]


# ---------------------------------------------------------------- reading back


def _same(a, b):
    for field in dataclasses.fields(a):
        x, y = getattr(a, field.name), getattr(b, field.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y), field.name
            if x.dtype.kind == "f":
                assert np.array_equal(np.signbit(x), np.signbit(y)), field.name
        else:
            assert x == y, field.name


def test_fast_and_plain_reading_give_the_same_arrays(recording):
    fast, plain = read_trajectory(recording), read_trajectory(recording, fast=False)
    _same(fast, plain)
    assert len(fast.time_ns) > 1000 and np.all(np.diff(fast.time_ns) == 100_000_000)  # 10 Hz


def _rewrite(recording, path, payload):
    """The recording's messages again, through mcap's own Writer, with ``payload(topic, data)`` as payloads."""
    from mcap.writer import CompressionType, Writer

    with open(recording, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = [(c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages()]
        metadata = [(m.name, m.metadata) for m in reader.iter_metadata()]
    with open(path, "wb") as stream:
        writer = Writer(stream, chunk_size=256 * 1024, compression=CompressionType.ZSTD)
        writer.start()
        ids = {}
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            ids[channel.topic] = writer.register_channel(channel.topic, "json", writer.register_schema(
                schema.name, schema.encoding, schema.data))
        for name, data in metadata:
            writer.add_metadata(name, data)
        for topic, ns, data in messages:
            writer.add_message(ids[topic], ns, payload(topic, data), ns)
        writer.finish()


def test_a_file_of_another_writer_reads_through_json(recording, tmp_path):
    """json.dumps payloads (rows of different lengths), written by mcap's Writer: the plain route per chunk."""
    other = tmp_path / "other.mcap"
    _rewrite(recording, other, lambda topic, data: json.dumps(json.loads(data)).encode())
    _same(read_trajectory(other), read_trajectory(recording))
    _same(read_trajectory(other, fast=False), read_trajectory(recording))


def test_rows_of_one_length_that_are_not_the_layout_read_through_json(recording, tmp_path):
    """Fixed-width rows whose numbers are not all in fixed point (an exponent) fall back chunk by chunk."""
    def rewrite(topic, data):
        if topic != "/hexapod/legs":
            return data
        head, tail = data.split(b'"jacobian_condition":')
        value, rest = tail.split(b",", 1)
        number = float(value)
        text = f"{number:.{max(len(value) - 7, 1)}e}".encode()  # e.g. 1.2346e+01, padded to the same width
        return head + b'"jacobian_condition":' + text.rjust(len(value)) + b"," + rest if len(text) <= len(value) \
            else data

    odd = tmp_path / "odd.mcap"
    _rewrite(recording, odd, rewrite)
    with open(odd, "rb") as f:
        rewritten = [m.data for _, c, m in make_reader(f).iter_messages(topics=["/hexapod/legs"])]
    assert (sum(b"e+0" in data for data in rewritten) > len(rewritten) // 4
            and len({len(data) for data in rewritten}) < 10)
    fast, plain = read_trajectory(odd), read_trajectory(odd, fast=False)
    _same(fast, plain)
    assert np.allclose(fast.jacobian_condition, read_trajectory(recording).jacobian_condition, rtol=1e-2)


def test_rows_decoded_a_block_at_a_time_read_as_the_plain_route(recording, tmp_path, monkeypatch):
    """Blocks of 64 rows (the smallest), some of them not in the layout: only those go through json.loads,
    the others by position, and every block lands in its own places."""
    import tracker.record.read as read

    odd = tmp_path / "odd.mcap"
    _rewrite(recording, odd, lambda topic, data: data.replace(b'"t_s":', b'"t_s": ') if topic == "/hexapod/legs"
             and json.loads(data)["t_s"] % 7 < 1 else data)
    parsed, positional = [], []
    monkeypatch.setattr(read, "ROW_BLOCK_BYTES", 1)
    monkeypatch.setattr(read._Columns, "put_decoded", lambda self, messages, low, high, original=read._Columns.
                        put_decoded: parsed.append(high - low) or original(self, messages, low, high))
    monkeypatch.setattr(read._Columns, "put_rows", lambda self, rows, template, low, high, original=read._Columns.
                        put_rows: positional.append(high - low) or original(self, rows, template, low, high))
    _same(read_trajectory(recording), read_trajectory(recording, fast=False))
    positional.clear(), parsed.clear()
    fast = read_trajectory(odd)
    assert max(positional) <= 64 and sum(positional) > sum(parsed) > 0  # most blocks fit: 1 sample in 7 does not
    _same(fast, read_trajectory(odd, fast=False))


def test_members_missing_are_an_error_not_a_traceback(recording, tmp_path):
    from tracker.exceptions import RecordingError

    broken = tmp_path / "broken.mcap"

    def drop(topic, data):
        if topic != "/hexapod/legs":
            return data
        message = json.loads(data)
        del message["flags"]
        return json.dumps(message).encode()

    _rewrite(recording, broken, drop)
    for fast in (True, False):
        with pytest.raises(RecordingError, match="'flags'"):
            read_trajectory(broken, fast=fast)


def test_export_reads_the_new_recording(recording, tmp_path, capsys):
    code, out, _ = run(capsys, "export", str(recording), "--csv", str(tmp_path / "legs.csv"))
    assert code == 0 and f"{len(tracker.read_trajectory(recording).time_ns)} setpoints" in out


def test_leg_members_are_the_recorded_fields():
    from tracker.record.messages import LEGS

    fields = {f.name: f for f in LEGS.fields}
    for name, (kind, size) in LEG_MEMBERS.items():
        assert fields[name].size == size and {"enum": "str"}.get(fields[name].kind, fields[name].kind) == kind, name


def test_stream_of_the_plain_writer_is_in_time_order_too(tmp_path, capsys):
    path = tmp_path / "plain.mcap"
    code, _, _ = run(capsys, "plan", *START, "--rate", "5", "--out", str(path), "--plain-writer")
    assert code == 0
    records = data_section(stream_records(path, validate_crcs=True))
    keys = [(m.log_time, m.channel_id) for m in records if isinstance(m, Message)]
    assert keys == sorted(keys)
    names = [r.name for r in records if isinstance(r, Schema)]
    assert len(names) == len(set(names))
    data = path.read_bytes()
    position = 8
    while data[position] != 0x0F:
        position += 9 + struct.unpack_from("<Q", data, position + 1)[0]
    assert struct.unpack_from("<I", data, position + 9)[0] == zlib.crc32(data[:position])


def test_stream_reader_in_memory(recording):
    """The same order through an in-memory stream (a controller reading a pipe)."""
    records = list(StreamReader(io.BytesIO(recording.read_bytes())).records)
    times = [r.log_time for r in records if isinstance(r, Message)]
    assert times == sorted(times)
