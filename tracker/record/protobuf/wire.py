"""tracker's own rows in the protobuf wire format, a block at a time: :func:`encode_rows` and :class:`RowLayout`.

Wire format: https://protobuf.dev/programming-guides/encoding/. Every field of a :class:`Message` has a
fixed width on the wire (``double`` 8 bytes, ``sfixed32`` 4, ``bool`` and a small enum one varint byte,
arrays packed with a one-byte length), and the constants are the same in every row of a recording: so
the rows of a block have one length and one layout, and numpy writes them as an ``(n, length)`` byte
array, a column block per field (the tags and lengths broadcast, the doubles as their little-endian
bytes). Numbers are rounded to the JSON layout's decimals first (``rint(v * 10**d) / 10**d``: the double
nearest to the decimal text the JSON encoding writes, which is what a JSON reader gets), so both
encodings of a plan hold the same values bit for bit (and carry the same digest).

The way back, :class:`RowLayout`: the field offsets of rows laid out like a first row (its fields each
once, of the declared wire types), then every row checked against the first row's *structure* (the
tags, lengths, constants, and the continuation bit of every varint byte) with one masked compare of
64-bit words, and each member read as a column block (``view('<f8')`` of the doubles). Rows that do
not fit (another writer's, which omits zeros, or a damaged one) are decoded by the protobuf library
instead (:func:`decode_messages`). ``tests/test_protobuf.py`` checks both against the library.
"""

import numpy as np

_VARINT, _I64, _LEN, _I32 = 0, 1, 2, 5
_WIRE = {"float": _I64, "int": _I32, "bool": _VARINT, "enum": _VARINT}  # scalar fields of each kind
_WIDTH = {"float": 8, "int": 4, "bool": 1, "enum": 1}
_DTYPE = {"float": "<f8", "int": "<i4"}
_INT32 = (-(1 << 31), (1 << 31) - 1)


def varint(value):
    """The bytes of a non-negative integer as a protobuf varint (least significant 7 bits first)."""
    out = bytearray()
    while True:
        low, value = value & 0x7F, value >> 7
        out.append(low | (0x80 if value else 0))
        if not value:
            return bytes(out)


def _tag(number, wire_type):
    return varint(number << 3 | wire_type)


def _rounded(name, value, decimals):
    """``value`` rounded to ``decimals`` as the JSON layout writes it; ValueError where JSON cannot hold it."""
    if not np.all(np.isfinite(value)):
        raise ValueError(f"{name}: not finite, JSON cannot hold it")
    if value.size and np.max(np.abs(value)) * 10.0**decimals >= 1e18:
        raise ValueError(f"{name}: {np.max(np.abs(value)):g} has too many digits for a fixed layout")
    scale = 10.0**decimals
    return np.rint(value * scale) / scale + 0.0  # + 0.0: -0.0 -> 0.0, as "0.000" reads back


def _codes(f, value):
    """The enum codes of a column of choice indexes or strings (as :meth:`jsonlayout.Layout.encode_matrix`)."""
    if value.dtype.kind in "UOS":
        unique, codes = np.unique(value.astype(str), return_inverse=True)
        if not set(unique.tolist()) <= set(f.choices):
            raise ValueError(f"{f.name}: a value is not one of {', '.join(f.choices)}")
        return np.array([f.choices.index(u) for u in unique.tolist()])[codes].reshape(value.shape)
    codes = value.astype(np.int64)
    if codes.size and (codes.min() < 0 or codes.max() >= len(f.choices)):
        raise ValueError(f"{f.name}: an index is not one of the {len(f.choices)} choices")
    return codes


def encode_rows(message, columns, constants):
    """Return the messages of all rows as one ``(N, length)`` uint8 array: row i is message i, every field
    written (zeros too) in field-number order. ``columns``: name -> ``(N,)`` or ``(N, size)`` arrays, as
    :meth:`~tracker.record.jsonlayout.Layout.encode_matrix` takes; ``constants``: name -> value.

    Raises ValueError on what the JSON layout refuses (a number not finite or with too many digits, an
    enum value not one of its choices), and on an int outside sfixed32.
    """
    numbers = message.numbers()
    n, pieces = None, []  # (bytes before the values, value bytes (n, w) or None)
    for f in message.fields:
        value = np.asarray(columns[f.name])
        value = value.reshape(len(value), -1) if f.size else value.reshape(-1, 1)
        n = len(value) if n is None else n
        if len(value) != n:
            raise ValueError(f"{f.name}: {len(value)} rows, expected {n}")
        k = value.shape[1]
        if f.size and k != f.size:
            raise ValueError(f"{f.name}: {k} values a row, expected {f.size}")
        if f.kind == "float":
            data = _rounded(f.name, value.astype(np.float64), f.decimals).astype("<f8")
        elif f.kind == "int":
            if value.size and (value.min() < _INT32[0] or value.max() > _INT32[1]):
                raise ValueError(f"{f.name}: {value.max() if value.max() > _INT32[1] else value.min()} is outside "
                                 "sfixed32")
            data = value.astype("<i4")
        elif f.kind == "bool":
            data = value.astype(bool).astype(np.uint8)
        else:
            if len(f.choices) > 127:
                raise ValueError(f"{f.name}: more than 127 choices do not fit one varint byte")
            data = _codes(f, value).astype(np.uint8)
        data = np.ascontiguousarray(data).view(np.uint8).reshape(n, -1)
        if f.size:
            head = _tag(numbers[f.name], _LEN) + varint(data.shape[1])
        else:
            head = _tag(numbers[f.name], _WIRE[f.kind])
        pieces.append((head, data))
    if n is None:
        raise ValueError("a message needs at least one field")
    tail = b""
    for name, kind in message.constants.items():
        value = constants[name]
        if kind == "str":
            text = str(value).encode()
            tail += _tag(numbers[name], _LEN) + varint(len(text)) + text
        elif kind == "int":
            tail += _tag(numbers[name], _I64) + np.array([int(value)], dtype="<i8").tobytes()
        else:
            tail += _tag(numbers[name], _I64) + np.array([float(value)], dtype="<f8").tobytes()
    length = sum(len(head) + data.shape[1] for head, data in pieces) + len(tail)
    out = np.empty((n, length), dtype=np.uint8)
    position = 0
    for head, data in pieces:
        out[:, position:position + len(head)] = np.frombuffer(head, np.uint8)
        position += len(head)
        out[:, position:position + data.shape[1]] = data
        position += data.shape[1]
    out[:, position:] = np.frombuffer(tail, np.uint8)
    return out


def _read_varint(row, at):
    """``(value, next position)`` of the varint at ``row[at]``, or None (cut short, or over 10 bytes)."""
    value = shift = 0
    for position in range(at, min(at + 10, len(row))):
        byte = row[position]
        value |= (byte & 0x7F) << shift
        shift += 7
        if byte < 0x80:
            return value, position + 1
    return None


def fields_of(row):
    """Return ``{field number: (wire type, value start, value stop)}`` of one serialized message, or None
    when it is not a message whose fields each appear once (groups, a field repeated, bytes cut short)."""
    found, at = {}, 0
    while at < len(row):
        key = _read_varint(row, at)
        if key is None:
            return None
        (key, at), (number, wire_type) = key, (key[0] >> 3, key[0] & 7)
        if number == 0 or number in found:
            return None
        start = at
        if wire_type == _VARINT:
            value = _read_varint(row, at)
            if value is None:
                return None
            at = value[1]
        elif wire_type == _I64:
            at += 8
        elif wire_type == _I32:
            at += 4
        elif wire_type == _LEN:
            size = _read_varint(row, at)
            if size is None:
                return None
            start, at = size[1], size[1] + size[0]
        else:
            return None
        if at > len(row):
            return None
        found[number] = (wire_type, start, at)
    return found


class RowLayout:
    """The byte positions of the fields of one of tracker's messages in rows laid out like ``row``.

    Build with :meth:`of` (None when ``row`` is not such a message); :meth:`fits` checks rows against it,
    :meth:`decode` reads their members. The same interface as :class:`~tracker.record.jsonlayout.RowTemplate`,
    but string members (an enum, a string constant) are read too.
    """

    decodes_strings = True

    def __init__(self, row, members, varying):
        self.row = row
        self.members = members  # name -> (kind, count, start): kind "float", "int", "bool", "enum", "str"
        self.width = -(-len(row) // 8) * 8
        mask = np.zeros(self.width, dtype=np.uint8)
        mask[:len(row)] = 0xFF
        for start, stop, varint_bytes in varying:
            mask[start:stop] = 0x80 if varint_bytes else 0  # a varint byte's continuation bit is structure
        expected = np.zeros(self.width, dtype=np.uint8)
        expected[:len(row)] = np.frombuffer(row, dtype=np.uint8)
        mask, expected = mask.view("<u8"), expected.view("<u8") & mask.view("<u8")
        # only the 64-bit words that hold structure are compared (a quarter of a leg row's): the doubles' words
        # are all value, whatever they hold
        self._words = np.flatnonzero(mask)
        self._mask, self._expected = mask[self._words], expected[self._words]

    @classmethod
    def of(cls, row, message, full_name):
        """Return the layout of ``row`` (bytes) for ``message`` (the ``DescriptorProto`` of ``full_name``, as the
        recording's schema declares it), or None when a field is not where and how tracker writes it."""
        from google.protobuf.descriptor_pb2 import FieldDescriptorProto as F

        found = fields_of(row)
        if found is None:
            return None
        enums = {e.name: [v.name for v in e.value] for e in message.enum_type}
        members, varying = {}, []
        by_number = {f.number: f for f in message.field}
        for number, (wire_type, start, stop) in found.items():
            f = by_number.get(number)
            if f is None:  # a field the schema does not declare: bytes of the structure
                continue
            repeated = f.label == F.LABEL_REPEATED
            kind = {F.TYPE_DOUBLE: "float", F.TYPE_SFIXED32: "int", F.TYPE_BOOL: "bool", F.TYPE_ENUM: "enum",
                    F.TYPE_STRING: "str"}.get(f.type)
            if f.type == F.TYPE_STRING and not repeated and wire_type == _LEN:
                members[f.name] = ("str", 0, row[start:stop])  # a constant: its bytes are structure
                continue
            if kind is None or kind == "str":
                continue
            width = _WIDTH[kind]
            if repeated:
                if wire_type != _LEN or (stop - start) % width:
                    return None
                count = (stop - start) // width
            elif wire_type != _WIRE[kind] or stop - start != width:
                return None
            else:
                count = 0
            if kind == "enum":
                choices = enums.get(f.type_name.rsplit(".", 1)[-1])
                if choices is None or f.type_name != f".{full_name}.{f.type_name.rsplit('.', 1)[-1]}":
                    return None  # an enum declared elsewhere: the library reads it
                members[f.name] = ("enum", count, start, tuple(choices))
            else:
                members[f.name] = (kind, count, start)
            varying.append((start, stop, kind in ("bool", "enum")))
        return cls(row, members, varying)

    def fits(self, rows):
        """True when every row of ``rows`` (``(n, width)`` uint8, ``width`` at least :attr:`width`) has this
        structure: the same bytes but the values', and every value's varint bytes one byte long."""
        words = np.ascontiguousarray(rows[:, :self.width]).view("<u8")[:, self._words]
        words &= self._mask
        return np.array_equal(words, np.broadcast_to(self._expected, words.shape))

    def constant(self, name):
        """The value of the string member ``name`` (a constant of the structure)."""
        return self.members[name][2].decode("utf-8", "replace")

    def decode(self, rows, wanted, out=None, words=None):
        """Return ``{name: array}`` of the ``wanted`` members (``{name: (kind, size)}``, kind "float", "int",
        "bool" or "str"; size 0 for a scalar) of every row of ``rows`` (which :meth:`fits`): ``(n,)`` or
        ``(n, size)`` arrays (an enum's as its choices' words), written into ``out`` when given. None when
        a member is missing or of another shape (then decode the rows with :func:`decode_messages`).
        ``words`` (a dict), when given, gets the set of words each string member holds."""
        n = len(rows)
        if out is None:
            out = {name: np.empty((n, size) if size else n, dtype={"float": np.float64, "int": np.int64,
                                                                    "bool": bool, "str": "<U8"}[kind])
                   for name, (kind, size) in wanted.items()}
        for name, (kind, size) in wanted.items():
            member = self.members.get(name)
            if member is None:
                return None
            have = member[0]
            if have == "str":
                if kind != "str" or size:
                    return None
                out[name][:] = self.constant(name)
                if words is not None:
                    words[name] = {self.constant(name)} if n else set()
                continue
            if member[1] != size or (kind == "str") != (have == "enum") or (kind != "str" and kind != have):
                return None
            count, start = max(member[1], 1), member[2]
            target = out[name]
            if have == "float" and target.dtype == np.float64 and target.flags.c_contiguous:
                # the doubles' bytes as they are, one copy of ``8 * count`` bytes a row (no unaligned loads)
                size = 8 * count
                target.reshape(n, count).view(f"V{size}")[:, 0] = _column(rows, start, f"V{size}", ())
                continue
            block = _column(rows, start, "u1" if have in ("bool", "enum") else _DTYPE[have],
                            (count,) if member[1] else ())
            if have == "bool":
                values = block != 0
            elif have == "enum":
                choices = member[3]
                if block.size and int(block.max()) >= len(choices):
                    return None  # a value the enum does not name: the library's route says which
                values = np.asarray(choices)[block]
                if words is not None:
                    words[name] = {choices[k] for k in np.flatnonzero(np.bincount(block.ravel(),
                                                                                  minlength=len(choices)))}
            else:
                values = block
            target[...] = values.reshape(target.shape)
        return out


def _column(rows, start, dtype, shape):
    """The values of type ``dtype`` (``shape`` of them, ``()`` for one) at byte ``start`` of every row of
    ``rows`` (``(n, width)`` uint8, C-contiguous): a strided view, no copy."""
    rows = np.ascontiguousarray(rows)
    item = np.dtype(dtype)
    return np.ndarray((len(rows),) + shape, dtype=item, buffer=rows, offset=start,
                      strides=(rows.strides[0],) + ((item.itemsize,) if shape else ()))


def decode_messages(message_class, payloads, members):
    """Decode ``payloads`` with the protobuf library: a list of ``{member: value}`` dicts of the ``members``
    (``{name: (kind, size)}``): numbers as lists, an enum as its value's name (the number's text when
    the schema does not name it), a field the message does not declare left out. Raises
    ``google.protobuf.message.DecodeError`` on bytes that are not such a message."""
    descriptor = message_class.DESCRIPTOR
    declared = {f.name: f for f in descriptor.fields}
    names = [name for name in members if name in declared]
    enums = {name: declared[name].enum_type for name in names if declared[name].enum_type is not None}
    out = []
    for payload in payloads:
        message = message_class.FromString(payload)
        row = {}
        for name in names:
            value = getattr(message, name)
            if _repeated(declared[name]):
                value = [_enum_word(enums[name], v) for v in value] if name in enums else list(value)
            elif name in enums:
                value = _enum_word(enums[name], value)
            row[name] = value
        out.append(row)
    return out


def _repeated(field):
    """Whether a ``FieldDescriptor`` is repeated (``is_repeated`` from protobuf 6; ``label`` before it)."""
    repeated = getattr(field, "is_repeated", None)
    return bool(repeated) if repeated is not None else field.label == field.LABEL_REPEATED


def _enum_word(enum, value):
    """The name of an enum's value (the number's text when the enum does not name it)."""
    known = enum.values_by_number.get(value)
    return known.name if known is not None else str(value)


def library_rows(cls, layout, part, n):
    """The reference route of protobuf rows: one message a row through the protobuf library (the same values as
    :func:`encode_rows`); ``cls`` the message class, ``layout`` a :class:`~tracker.record.jsonlayout.Layout` with
    its constants, ``part`` the columns of ``n`` rows. Returns a list of bytes."""
    out = []
    for i in range(n):
        values = dict(layout.constants)
        for f in layout.fields:
            v = np.asarray(part[f.name][i])
            if f.kind == "bool":
                values[f.name] = v.astype(bool).tolist()
            elif f.kind == "enum":
                values[f.name] = int(v) if v.dtype.kind in "iu" else f.choices.index(str(v))
            elif f.kind == "int":
                values[f.name] = v.astype(int).tolist()
            else:
                values[f.name] = (np.round(v.astype(float), f.decimals) + 0.0).tolist()
        out.append(cls(**values).SerializeToString())
    return out
