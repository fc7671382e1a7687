"""Vectorised JSON encoding of many messages with one fixed layout (the high-rate MCAP channels).

``json.dumps`` costs ~20 us per message and Python's float formatting ~0.3 us per number: at 1 kHz
a 10-minute pass has 600,000 leg messages of ~60 numbers each. Here every number of a batch is
written by numpy (:mod:`tracker.record.fixedpoint`) into a ``(N, row_length)`` byte array: fixed
decimals, right aligned in a field padded with spaces. Spaces between tokens are insignificant in JSON (RFC 8259
section 2), so each row is a valid JSON object that any parser reads back to the rounded values.
``benchmarks/bench_plan.py`` measures it against ``json.dumps``.

The way back, :class:`RowTemplate`: rows of one length whose structure (keys, punctuation, string
constants) is that of the first row are decoded by columns, every value of a member from the same
byte positions, read off the first row once. A number's digits become an integer by one product with
the powers of ten of their places and then a float by one division by ``10**decimals``, which gives
the double nearest to the decimal text, as ``float()`` and ``json.loads`` do (both operands exact
below 2**53, IEEE division correctly rounded). ``benchmarks/bench_read.py`` measures it against
``json.loads``; ``tests/test_recording.py`` checks the two agree.
"""

from dataclasses import dataclass
import re
import threading

import numpy as np

from tracker.record.fixedpoint import place as place_text
from tracker.record.fixedpoint import write_fixed


@dataclass(frozen=True)
class Field:
    """One member of the object: a number, an integer or a boolean; scalar (size 0) or an array."""

    name: str
    kind: str = "float"  # "float", "int", "bool", or "enum" (one of ``choices``, a JSON string)
    size: int = 0  # 0: a scalar; n: an array of n
    decimals: int = 6
    choices: tuple = ()  # the strings of an "enum" field; its column holds indexes into them (or the strings)


class Layout:
    """Encodes batches of rows into JSON objects with a fixed member order, vectorised."""

    def __init__(self, fields, constants=None):
        self.fields = list(fields)
        self.constants = dict(constants or {})  # name -> a JSON-encodable constant written verbatim

    def encode(self, columns):
        """Return one ``bytes`` JSON object per row. ``columns``: name -> ``(N,)`` or ``(N, size)`` arrays.

        Raises ValueError on a non-finite number (JSON has no NaN or Infinity).
        """
        out = self.encode_matrix(columns)
        buffer = out.tobytes()
        length = out.shape[1]
        return [buffer[i * length:(i + 1) * length] for i in range(len(out))]

    def encode_matrix(self, columns):
        """Return the JSON objects of all rows as one ``(N, length)`` uint8 array: row i is object i.

        Every number of a field has the width of the field's widest value in this batch (so the
        rows of one batch have one length): the fields are measured first, then written. The rows
        start as a copy of the batch's *template* (the keys, brackets, commas, decimal points and
        padding: the same in every row, made once per set of widths), and each value's text is then
        put in place as whole byte strings (:func:`tracker.record.fixedpoint.write_fixed`: its sign and
        integer digits from a table of every integer part of up to four places, its decimals from
        tables of zero-padded groups of digits; wider integer parts digit by digit, the same bytes).
        ``benchmarks/bench_plan.py --parts`` times it.
        """
        n, measured = None, []
        for f in self.fields:
            value = np.asarray(columns[f.name])
            value = value.reshape(len(value), -1) if f.size else value.reshape(-1, 1)
            n = len(value) if n is None else n
            if len(value) != n:
                raise ValueError(f"{f.name}: {len(value)} rows, expected {n}")
            measured.append(_measure(f, value))
        if n is None:
            raise ValueError("a layout needs at least one field")
        widths = tuple(width for _, _, width in measured)
        template = self._templates.get(widths)
        if template is None:
            template = self._templates[widths] = self._template(widths)
        row, starts = template
        length = len(row)
        out = np.empty((n, length), dtype=np.uint8)
        out[:] = row
        # a slice of rows at a time, so that each field's temporaries stay in cache
        for lo in range(0, n, SLICE_ROWS):
            hi = min(lo + SLICE_ROWS, n)
            part = out[lo:hi]
            for f, (values, decimals, width), start in zip(self.fields, measured, starts):
                if f.kind == "bool":
                    place_text(part, start, length, width + 1, _BOOLEANS[values[lo:hi].view(np.uint8)])
                elif f.kind == "enum":
                    place_text(part, start, length, width + 1, values[lo:hi])
                else:
                    write_fixed(part, start, length, width, values[lo:hi], decimals)
        return out

    @property
    def _templates(self):
        cache = self.__dict__.get("_template_cache")
        if cache is None:
            cache = self.__dict__["_template_cache"] = {}
        return cache

    def _template(self, widths):
        """``(row, starts)``: the bytes every row of these field widths shares (a value's bytes are spaces
        but for its decimal point) and where each field's first value starts."""
        import json

        text = "{" + "".join(json.dumps(name) + ":" + json.dumps(value, allow_nan=False) + ","
                             for name, value in self.constants.items())
        starts = []
        for i, (f, width) in enumerate(zip(self.fields, widths)):
            text += json.dumps(f.name) + ":" + ("[" if f.size else "")
            starts.append(len(text.encode()))
            decimals = f.decimals if f.kind == "float" else 0
            blank = (" " * (width - decimals - 1) + "." + " " * decimals) if decimals else " " * width
            text += ",".join([blank] * max(f.size, 1))
            text += ("]" if f.size else "") + ("," if i < len(self.fields) - 1 else "}")
        return np.frombuffer(text.encode(), dtype=np.uint8), starts


_BOOLEANS = np.array([b"false", b"true "], dtype="V5")
SLICE_ROWS = 1024  # rows written at a time (benchmarks/bench_plan.py --parts)


def _measure(f, value):
    """``(values, decimals, width)`` of one field of a batch: what :meth:`Layout.encode_matrix` writes and how
    wide each value is (its widest value's). ``values`` are scaled integers (numbers), booleans, or the
    enum's quoted words. Raises ValueError on what JSON or the fixed layout cannot hold."""
    import json

    if f.kind == "bool":
        return value.astype(bool), 0, 5
    if f.kind == "enum":
        # one width for every choice: the quoted string, then spaces (between tokens: allowed)
        width = max(len(c) for c in f.choices) + 2
        words = np.array([json.dumps(c).ljust(width).encode() for c in f.choices])
        if value.dtype.kind in "UOS":
            unique, codes = np.unique(value.astype(str), return_inverse=True)
            if not set(unique.tolist()) <= set(f.choices):
                raise ValueError(f"{f.name}: a value is not one of {', '.join(f.choices)}")
            codes = np.array([f.choices.index(u) for u in unique.tolist()])[codes].reshape(value.shape)
        else:
            codes = value.astype(np.int64)
            if codes.size and (codes.min() < 0 or codes.max() >= len(f.choices)):
                raise ValueError(f"{f.name}: an index is not one of the {len(f.choices)} choices")
        return words.view(f"V{width}")[codes], 0, width
    decimals = f.decimals if f.kind == "float" else 0
    widest = np.max(np.abs(value)) if value.size else np.float64(0.0)  # NaN or inf when a value is not finite
    top = float(widest)
    if not np.isfinite(top):
        raise ValueError(f"{f.name}: not finite, JSON cannot hold it")
    if top * 10.0**decimals >= 1e18:
        raise ValueError(f"{f.name}: {top:g} has too many digits for a fixed layout")
    if f.kind == "float":
        scaled = np.multiply(value, 10.0**decimals)
        scaled = np.rint(scaled, out=scaled).astype(np.int64)
        # rint and the scaling are monotonic in |value|: the widest scaled value is the widest value's
        top = int(np.rint(widest * 10.0**decimals))
    else:
        scaled = value.astype(np.int64)
        top = int(np.abs(scaled).max()) if scaled.size else 0
    integer_digits = max(len(str(top // 10**decimals)), 1)
    if integer_digits + decimals > 18:
        raise ValueError(f"{f.name}: {top} has too many digits for a fixed layout")
    return scaled, decimals, 1 + integer_digits + (decimals + 1 if decimals else 0)  # sign, digits, point, decimals


_TOKEN = re.compile(rb'[ \t\r\n]*(?:"(?:[^"\\]|\\.)*"|-?[0-9]+(?:\.[0-9]+)?(?:[eE][-+]?[0-9]+)?'  # a JSON token
                    rb'|true|false|null|[{}\[\],:])')
_BYTES = np.uint64(0x0101010101010101)  # 1 in every byte of a word
SLICE_VALUES = 1 << 15  # values decoded at a time (the temporaries, 512 kB each, stay in cache)
_LOCAL = threading.local()  # each thread's scratch arrays
_TILED = {}  # span mask -> the mask repeated for SLICE_VALUES values (one per span width and point)
_TRUE, _FALSE = (int.from_bytes(word, "little") for word in (b"true ", b"false"))


class RowTemplate:
    """The byte positions of the members of a flat JSON object (numbers, booleans, strings, flat
    arrays of them) in rows laid out like ``row``: each value's *span* is the bytes between its
    delimiters, padding included. Every other byte is *structure*, the same in every row.

    Build with :meth:`of` (None when the row is not such an object); :meth:`fits` checks rows
    against it and :meth:`decode` reads their members.
    """

    def __init__(self, row, members):
        self.row = row
        self.members = members  # name -> (is array, [(start, stop, kind)]), kind "number", "bool", "string", "null"
        structure = np.ones(len(row), dtype=bool)
        for _, spans in members.values():
            for start, stop, kind in spans:
                if kind != "string":  # string values are constants: checked with the structure
                    structure[start:stop] = False
        # rows come padded to whole words, with 16 bytes of room to read a value at any span's start
        self.width = -(-(len(row) + 16) // 8) * 8
        mask = np.zeros(self.width, dtype=np.uint8)
        mask[:len(row)][structure] = 0xFF
        expected = np.zeros(self.width, dtype=np.uint8)
        expected[:len(row)] = np.frombuffer(row, dtype=np.uint8)
        self._mask = mask.view("<u8")
        self._expected = expected.view("<u8") & self._mask
        self._plans = {}

    @classmethod
    def of(cls, row):
        """Return the template of ``row`` (bytes), or None when it is not a flat object with distinct keys."""
        import json

        tokens, position = [], 0
        while position < len(row):
            match = _TOKEN.match(row, position)
            if match is None:
                return None
            text = match.group().lstrip(b" \t\r\n")
            tokens.append((match.end() - len(text), match.end(), text))
            position = match.end()
        if not tokens or tokens[0][2] != b"{" or tokens[-1][2] != b"}":
            return None

        def value(i):
            """The span of the value at token i (from the delimiter before it to the one after), its kind."""
            text = tokens[i][2]
            kind = ("string" if text[:1] == b'"' else "bool" if text in (b"true", b"false") else
                    "null" if text == b"null" else "number" if text[:1] in b"-0123456789" else None)
            following = tokens[i + 1] if i + 1 < len(tokens) else None
            if kind is None or following is None or following[2] not in (b",", b"]", b"}"):
                return None
            if kind == "string":
                try:
                    json.loads(text)  # a constant of the template: it must decode (constant() reads it)
                except ValueError:
                    return None
            return (tokens[i - 1][1], following[0], kind)

        members, i = {}, 1
        while i < len(tokens) - 1:
            if tokens[i][2][:1] != b'"' or tokens[i + 1][2] != b":":
                return None
            try:
                name = json.loads(tokens[i][2])
            except ValueError:  # a bad escape: json.loads of the rows says what is wrong
                return None
            if name in members:
                return None  # json.loads keeps the last of a repeated key: not a layout to read by position
            i += 2
            if tokens[i][2] == b"[":
                spans, i = [], i + 1
                while tokens[i][2] != b"]":
                    span = value(i)
                    if span is None:
                        return None
                    spans.append(span)
                    i += 1
                    if tokens[i][2] == b",":
                        i += 1
                    elif tokens[i][2] != b"]":
                        return None
                members[name] = (True, spans)
            else:
                span = value(i)
                if span is None:
                    return None
                members[name] = (False, [span])
            i += 1
            if tokens[i][2] == b",":
                i += 1
            elif tokens[i][2] != b"}":
                return None
        return cls(row, members)

    def fits(self, rows):
        """True when every row of ``rows`` (``(n, width)`` uint8) has this structure."""
        words = rows.view("<u8")
        scratch = self._buffer("fits", words.shape, np.uint64)
        np.bitwise_and(words, self._mask, out=scratch)
        scratch ^= self._expected
        return not scratch.any()

    def constant(self, name):
        """The value of member ``name`` in the template row (for string constants)."""
        import json

        is_array, spans = self.members[name]
        text = b",".join(self.row[a:b] for a, b, _ in spans)
        return json.loads(b"[" + text + b"]" if is_array else text)

    def decode(self, rows, wanted, out=None):
        """Return ``{name: array}`` of the ``wanted`` members (``{name: (kind, size)}``, kind "float",
        "int" or "bool", size 0 for a scalar) of every row: ``(n,)`` or ``(n, size)`` float64, int64 or
        bool arrays. None when they cannot be read by position here: a member missing or of another
        shape, a number not in fixed point (``[ -]digits[.digits]``, at most 15 places) or a value
        other than a number or boolean; then decode those rows another way. ``rows`` (``(n, width)``
        uint8) must :meth:`fits` this template. ``out`` (``{name: array}`` of those shapes) receives
        the values instead of new arrays (part of it may be written when None is returned).

        The values are read in *groups* of one kind, width and point place, whatever their member:
        each value's 16 bytes from its span's start, as two words (the bytes after the span are its
        neighbours', masked off). On the words: every span byte must be within 0x20..0x3f (space,
        ``-``, ``.``, digits: what a JSON number in fixed point leaves there), the point where the
        template has it; a minus is a zero byte of ``word ^ 0x2d..``; digits are the low nibbles of
        the bytes whose bit 4 is set. Then one matrix product of the digit bytes (as float32) with the
        powers of ten of their places, two groups of at most 6 places (exact), gives the magnitude,
        and a division by ``10**decimals`` the double nearest to the text. No Python loop over rows
        or values.
        """
        plan = self._plans.get(tuple(wanted.items()))
        if plan is None:
            plan = self._plans[tuple(wanted.items())] = self._plan(wanted)
        if plan is False:
            return None
        n = len(rows)
        rows = np.ascontiguousarray(rows)
        if out is None:
            out = {name: np.empty((n, size) if size else n, dtype={"float": np.float64, "int": np.int64,
                                                                    "bool": bool}[kind])
                   for name, (kind, size) in wanted.items()}
        # each value's 16 bytes: a fancy index of the rows' 16-byte windows as void items (a memcpy each)
        windows = np.ndarray((rows.size - 15,), dtype="V16", buffer=rows.reshape(-1), strides=(1,))
        first = np.arange(n, dtype=np.int64)[:, None] * rows.strides[0]
        for kind, width, point, weights, decimals, span_mask, runs in plan:
            starts = np.concatenate([start + step * np.arange(k) for start, k, step, _, _ in runs])
            words = windows[(first + starts).ravel()].view("<u8").reshape(n, len(starts), 2)
            values = (self._booleans(words) if kind == "bool" else
                      self._numbers(words, kind, width, point, weights, decimals, span_mask))
            if values is None:
                return None
            column = 0
            for _, k, _, name, element in runs:
                target = out[name]
                if target.ndim == 2:
                    target[:, element:element + k] = values[:, column:column + k]
                else:
                    target[:] = values[:, column]
                column += k
        return out

    @staticmethod
    def _booleans(words):
        first = words[:, :, 0] & np.uint64(0xFFFFFFFFFF)  # the span's 5 bytes
        true = first == np.uint64(_TRUE)
        if not np.all(true | (first == np.uint64(_FALSE))):
            return None
        return true

    def _numbers(self, words, kind, width, point, weights, decimals, span_mask):
        """The numbers of ``words`` ``(n, k, 2)`` (a span of ``width`` bytes at the start), or None.

        Slices of :data:`SLICE_VALUES` values at a time, so that the temporaries stay in cache."""
        n, k, _ = words.shape
        flat = words.reshape(n * k, 2)
        total = np.empty(n * k, dtype=np.int64 if kind == "int" else np.float64)
        for low in range(0, n * k, SLICE_VALUES):
            part = flat[low:low + SLICE_VALUES]
            values = self._slice(part, width, point, decimals, span_mask, total[low:low + len(part)])
            if values is None:
                return None
        return total.reshape(n, k)

    def _slice(self, words, width, point, decimals, span_mask, out):
        """:meth:`_numbers` of ``words`` ``(m, 2)`` into ``out`` (m,); None when a value is not fixed point."""
        m = len(words)
        scratch, digits = self._buffer("scratch", (m, 2), np.uint64), self._buffer("digits", (m, 2), np.uint64)
        key = (int(span_mask[0]), int(span_mask[1]))
        tiled = _TILED.get(key)
        if tiled is None or len(tiled) < m:  # the mask repeated (numpy is slow on a broadcast (2,) operand)
            tiled = _TILED[key] = np.tile(span_mask, (max(m, SLICE_VALUES), 1))
        span_mask = tiled[:m]
        # every span byte within 0x20..0x3f, the point a '.'
        np.bitwise_and(words, np.uint64(0xE0E0E0E0E0E0E0E0), out=scratch)
        scratch ^= np.uint64(0x2020202020202020)
        scratch &= span_mask
        if scratch.any():
            return None
        if point >= 0 and not np.all((words[:, point // 8] >> np.uint64(8 * (point % 8))) & np.uint64(0xFF)
                                     == ord(".")):
            return None
        # minus and digits on the bytes (numpy runs uint8 operations 32 bytes at a time)
        text, digits8 = words.view(np.uint8), digits.view(np.uint8)
        np.equal(text, ord("-"), out=digits8.view(bool))
        digits &= span_mask
        negative = (digits[:, 0] | digits[:, 1]) != 0
        np.subtract(text, np.uint8(48), out=digits8)  # digits 0..9, the others wrap above 9
        np.less(digits8, 10, out=scratch.view(np.uint8).view(bool))
        digits8 *= scratch.view(np.uint8)
        digits &= span_mask
        # the 16 bytes as a 16-digit number, byte 0 first (SWAR: pairs, quads, octets of each word)
        np.multiply(digits, np.uint64(10), out=scratch)
        digits >>= np.uint64(8)
        digits += scratch
        digits &= np.uint64(0x00FF00FF00FF00FF)
        np.multiply(digits, np.uint64(100), out=scratch)
        digits >>= np.uint64(16)
        digits += scratch
        digits &= np.uint64(0x0000FFFF0000FFFF)
        np.multiply(digits, np.uint64(10000), out=scratch)
        digits >>= np.uint64(32)
        digits += scratch
        digits &= np.uint64(0xFFFFFFFF)
        number = digits[:, 0] * np.uint64(100_000_000)
        number += digits[:, 1]
        # the span ends at byte width - 1: 16 - width zero places after it; the point is a zero place
        number //= np.uint64(10 ** (16 - width))
        if decimals:
            scale = np.uint64(10 ** (decimals + 1))
            integer = number // scale
            number -= integer * scale
            number += integer * np.uint64(10 ** decimals)
        np.copyto(out, number, casting="unsafe")  # exact: below 2**53
        if out.dtype == np.int64:
            out *= 1 - 2 * negative.view(np.int8).astype(np.int64)
            return out
        # the sign bit: -0.0 for "-0.0", as json.loads reads it
        out.view(np.uint64)[:] |= negative.view(np.uint8).astype(np.uint64) << np.uint64(63)
        if decimals:
            out /= 10.0 ** decimals
        return out

    def _plan(self, wanted):
        """Precompute :meth:`decode` of ``wanted``: its groups, or False if it cannot.

        A group: ``(kind, width, point, weights, decimals, span mask, runs)``; a run, values equally
        spaced of one member: ``(start, count, step, member, first element)``.
        """
        groups = {}
        for name, (kind, size) in wanted.items():
            if name not in self.members:
                return False
            is_array, spans = self.members[name]
            if is_array != bool(size) or (size and len(spans) != size) or not spans:
                return False
            for element, (start, stop, span_kind) in enumerate(spans):
                if span_kind != ("bool" if kind == "bool" else "number") or stop - start > 16:
                    return False
                width, point = stop - start, self.row[start:stop].find(b".")
                if kind == "bool" and width != 5:
                    return False
                if kind == "int" and point >= 0:
                    return False
                if kind != "bool" and width - (point >= 0) > 15:
                    return False
                key = ("bool" if kind == "bool" else "int" if kind == "int" else "float", width, point)
                runs = groups.setdefault(key, [])
                last = runs[-1] if runs else None
                if (last and last[3] == name and last[4] + last[1] == element
                        and (last[1] == 1 or start - (last[0] + (last[1] - 1) * last[2]) == last[2])):
                    step = start - last[0] if last[1] == 1 else last[2]
                    runs[-1] = (last[0], last[1] + 1, step, name, last[4])
                else:
                    runs.append((start, 1, 16, name, element))
        plan = []
        for (kind, width, point), runs in groups.items():
            mask = np.zeros(16, dtype=np.uint8)
            mask[:width] = 0xFF
            if point >= 0:
                mask[point] = 0
            weights = np.zeros((16, 2), dtype=np.float32)
            places = [c for c in range(width) if c != point]
            for place, c in enumerate(reversed(places)):
                weights[c, 1 - place // 6] = 10.0 ** (place % 6)
            decimals = width - 1 - point if point >= 0 else 0
            plan.append((kind, width, point, weights, decimals, mask.view("<u8"), runs))
        return plan

    @property
    def _buffers(self):
        """This thread's scratch arrays, shared by all templates (decode may run on several threads at once)."""
        if not hasattr(_LOCAL, "buffers"):
            _LOCAL.buffers = {}
        return _LOCAL.buffers

    def _buffer(self, name, shape, dtype):
        """A scratch array of ``shape``, kept for the next call on this thread."""
        size = int(np.prod(shape))
        held = self._buffers.get((name, dtype))
        if held is None or held.size < size:
            held = self._buffers[(name, dtype)] = np.empty(max(size, 1), dtype=dtype)
        return held[:size].reshape(shape)
