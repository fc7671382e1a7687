"""Vectorised JSON encoding of many messages with one fixed layout (the high-rate MCAP channels).

``json.dumps`` costs ~20 us per message and Python's float formatting ~0.3 us per number: at 1 kHz
a 10-minute pass has 600,000 leg messages of ~60 numbers each. Here every number of a batch is
written with numpy digit arithmetic into a ``(N, row_length)`` byte array: fixed decimals, right
aligned in a field padded with spaces. Spaces between tokens are insignificant in JSON (RFC 8259
section 2), so each row is a valid JSON object that any parser reads back to the rounded values.
``benchmarks/bench_plan.py`` measures it against ``json.dumps``.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Field:
    """One member of the object: a number, an integer or a boolean; scalar (size 0) or an array."""

    name: str
    kind: str = "float"  # "float", "int", "bool"
    size: int = 0  # 0: a scalar; n: an array of n
    decimals: int = 6


def _digits(values):
    """Number of decimal digits of non-negative int64 values (at least 1)."""
    out = np.ones(values.shape, dtype=np.int64)
    threshold = 10
    v = values
    while True:
        more = v >= threshold
        if not more.any():
            return out
        out += more
        threshold *= 10
        if threshold > 10**18:
            return out


def _write_numbers(out, column, scaled, decimals, width):
    """Write ``scaled`` int64 values ``(N, k)`` as fixed-point numbers into ``out[:, column + j*(width+1)]``.

    Each field is ``width`` bytes, right aligned, with ``decimals`` digits after the point (none for
    integers) and a ``-`` just before the first digit of negative values.
    """
    n, k = scaled.shape
    negative = scaled < 0
    magnitude = np.abs(scaled)
    scale = 10**decimals
    integer, fraction = np.divmod(magnitude, scale)
    digits = _digits(integer)
    fields = np.full((n, k, width), ord(" "), dtype=np.uint8)
    position = width - 1
    f = fraction
    for _ in range(decimals):
        fields[:, :, position] = ord("0") + (f % 10)
        f //= 10
        position -= 1
    if decimals:
        fields[:, :, position] = ord(".")
        position -= 1
    q = integer
    for d in range(position + 1):
        place = position - d
        significant = d < digits
        fields[:, :, place] = np.where(significant, ord("0") + (q % 10), fields[:, :, place])
        sign_here = negative & (d == digits)
        fields[:, :, place] = np.where(sign_here, ord("-"), fields[:, :, place])
        q = q // 10
    for j in range(k):
        start = column + j * (width + 1)
        out[:, start:start + width] = fields[:, j, :]


class Layout:
    """Encodes batches of rows into JSON objects with a fixed member order, vectorised."""

    def __init__(self, fields, constants=None):
        self.fields = list(fields)
        self.constants = dict(constants or {})  # name -> a JSON-encodable constant written verbatim

    def encode(self, columns):
        """Return one ``bytes`` JSON object per row. ``columns``: name -> ``(N,)`` or ``(N, size)`` arrays.

        Raises ValueError on a non-finite number (JSON has no NaN or Infinity).
        """
        import json

        prepared = []
        n = None
        for f in self.fields:
            value = np.asarray(columns[f.name])
            value = value.reshape(len(value), -1) if f.size else value.reshape(-1, 1)
            n = len(value) if n is None else n
            if len(value) != n:
                raise ValueError(f"{f.name}: {len(value)} rows, expected {n}")
            if f.kind == "bool":
                prepared.append((f, value.astype(bool), 5))
                continue
            if not np.all(np.isfinite(value)):
                raise ValueError(f"{f.name}: not finite, JSON cannot hold it")
            decimals = f.decimals if f.kind == "float" else 0
            scaled = np.rint(value * 10.0**decimals).astype(np.int64) if f.kind == "float" else value.astype(np.int64)
            top = int(np.abs(scaled).max()) if scaled.size else 0
            integer_digits = max(len(str(top // 10**decimals)), 1)
            width = 1 + integer_digits + (decimals + 1 if decimals else 0)  # sign, digits, point, decimals
            prepared.append((f, scaled, width))
        pieces, slots = [], []
        text = "{"
        for name, constant in self.constants.items():
            text += json.dumps(name) + ":" + json.dumps(constant, allow_nan=False) + ","
        for i, (f, data, width) in enumerate(prepared):
            text += json.dumps(f.name) + ":" + ("[" if f.size else "")
            count = data.shape[1]
            slots.append((len(text.encode()), f, data, width))
            text += (" " * width + ",") * count
            text = text[:-1] + ("]" if f.size else "") + ("," if i < len(prepared) - 1 else "")
        text += "}"
        template = np.frombuffer(text.encode(), dtype=np.uint8)
        out = np.broadcast_to(template, (n, len(template))).copy()
        for column, f, data, width in slots:
            if f.kind == "bool":
                words = np.where(data[..., None], np.frombuffer(b"true ", np.uint8), np.frombuffer(b"false", np.uint8))
                for j in range(data.shape[1]):
                    out[:, column + j * 6:column + j * 6 + 5] = words[:, j, :]
            else:
                _write_numbers(out, column, data, f.decimals if f.kind == "float" else 0, width)
        buffer = out.tobytes()
        length = out.shape[1]
        return [buffer[i * length:(i + 1) * length] for i in range(n)]
