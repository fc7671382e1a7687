"""Fixed-point text of many numbers at once, by numpy: the digits of the JSON layout
(:mod:`tracker.record.jsonlayout`) and of the CSV rows (:mod:`tracker.record.csvtext`).

:func:`write_numbers` writes each number digit place by digit place; :func:`write_fixed` puts the same
bytes in place from tables of every integer part of up to four places and of zero-padded groups of 1, 2
or 4 digits (a gather of table entries of 1, 2 or 4 bytes and one strided copy per group; the JSON
encoding of the 100 Hz bench pass 0.89 -> 0.42 s under cProfile, ``benchmarks/bench_plan.py``).

Both write decimals after a point (none for integers), the integer digits without leading zeros (at
least one), ``-`` just before the first digit, spaces before, the sign's slot first.
"""

import numpy as np

_TABLES = {}  # (kind, places) -> a table of byte strings (see _integer_table, _group_table)

_SPACE, _COMMA, _POINT = (np.uint8(ord(c)) for c in " ,.")


def write_numbers(target, scaled, decimals, negative=None):
    """Write ``scaled`` (int64 ``(N, k)``: the values times 10**decimals) into ``target`` ``(N, k, width + 1)``:
    fixed-point numbers of ``width`` bytes, right aligned, each followed by a comma.

    A number is ``decimals`` digits after the point (no point for integers) and its integer digits
    without leading zeros (at least one), with ``-`` just before the first digit when ``negative``
    (default: ``scaled < 0``); the rest of the field is spaces, the first byte being the sign's slot.
    One pass per digit place, in uint32 on the low and high nine digits: ``x // 10`` is a
    multiplication in numpy (libdivide) where ``x % 10`` is a division, so the digit is ``x - 10 (x // 10)``;
    a leading zero is a place whose remaining value is 0, turned into a space arithmetically.
    """
    width = target.shape[-1] - 1
    places = width - 1 - (decimals + 1 if decimals else 0)  # integer places
    magnitude = np.abs(scaled)
    negative = (scaled < 0 if negative is None else np.asarray(negative, dtype=bool)).view(np.uint8)
    high = no_high = None
    if places + decimals >= 9:
        high = magnitude // 10**9
        magnitude = magnitude - high * 10**9
        high = high.astype(np.uint32)
        no_high = high == 0
    rest = magnitude.astype(np.uint32)
    ten, zero, space_shift, minus_shift = np.uint32(10), np.uint8(48), np.uint8(16), np.uint8(13)
    target[..., width] = _COMMA
    position = width - 1
    previous = None  # leading zeros at the place before
    for place in range(decimals + places + 1):  # the last place is the sign's slot
        if place == 9:
            rest = high
        if decimals and place == decimals:
            target[..., position] = _POINT
            position -= 1
        quotient = rest // ten
        digit = (rest - quotient * ten).astype(np.uint8)
        if place <= decimals:  # the decimals and the units digit are always written
            target[..., position] = digit + zero
        else:
            lead = rest == 0
            if place < 9 and no_high is not None:
                lead &= no_high
            lead = lead.view(np.uint8)
            char = digit + zero - lead * space_shift  # '0' - 16 = ' '
            first = lead if previous is None else lead & ~previous  # the first place after the digits
            char += (first & negative) * minus_shift  # ' ' + 13 = '-'
            target[..., position] = char
            previous = lead
        rest = quotient
        position -= 1


def place(out, start, length, step, text):
    """Copy ``text`` (``(n, k)`` of byte strings, one dtype ``V*``) into the rows of ``out`` (``(n, length)``
    uint8): value j of row i at ``start + j * step``."""
    n, k = text.shape
    target = np.ndarray((n, k), dtype=text.dtype, buffer=out, offset=start, strides=(length, step))
    target[...] = text


def _pieces(text):
    """``[(offset, table)]``: a table of byte strings (``V*``, one entry per row) cut into columns of 4, 2 and 1
    bytes, each a ``uint32``/``uint16``/``uint8`` table (numpy gathers and copies those 2-3 times faster
    than items of 3 or 5 bytes)."""
    width = text.dtype.itemsize
    raw = text.view(np.uint8).reshape(len(text), width)
    pieces, offset = [], 0
    for size in (4, 2, 1):
        while width - offset >= size:
            pieces.append((offset, np.ascontiguousarray(raw[:, offset:offset + size]).view(f"<u{size}").ravel()))
            offset += size
    return pieces


def _integer_table(places):
    """The text of every integer part of ``places`` places as written before the point, sign slot first, as
    :func:`_pieces`: entry ``i`` (``i < 10**places``) is ``i`` right aligned with leading spaces, entry
    ``10**places + i`` the same with ``-`` just before its first digit. Made by :func:`write_numbers` itself."""
    table = _TABLES.get(("integer", places))
    if table is None:
        count = 10**places
        target = np.empty((2 * count, 1, places + 2), dtype=np.uint8)
        integers = np.tile(np.arange(count, dtype=np.int64), 2).reshape(-1, 1)
        write_numbers(target, integers, 0, np.repeat([False, True], count).reshape(-1, 1))
        table = _TABLES[("integer", places)] = _pieces(np.ascontiguousarray(target[:, 0, :places + 1]).view(
            f"V{places + 1}").ravel())
    return table


def _group_table(digits):
    """The ``digits``-digit text (1, 2 or 4 digits) of every integer below ``10**digits``, with its leading zeros,
    as one ``uint8``/``uint16``/``uint32`` table."""
    table = _TABLES.get(("group", digits))
    if table is None:
        values = np.arange(10**digits, dtype=np.int64)
        text = np.empty((len(values), digits), dtype=np.uint8)
        for place in range(digits):
            text[:, digits - 1 - place] = 48 + (values // 10**place) % 10
        table = _TABLES[("group", digits)] = text.view(f"<u{digits}").ravel()
    return table


def write_fixed(out, start, length, width, scaled, decimals):
    """Write the fixed-point text of ``scaled`` (int64 ``(n, k)``: values times ``10**decimals``) into the
    rows of ``out``, value j of row i at ``start + j * (width + 1)``, ``width`` bytes each (the template
    holds the point and the commas): the bytes of :func:`write_numbers`."""
    n, k = scaled.shape
    places = width - 1 - (decimals + 1 if decimals else 0)
    if places > 4:  # wider integer parts (not in tracker's messages): digit by digit
        block = np.empty((n, k, width + 1), dtype=np.uint8)
        write_numbers(block, scaled, decimals)
        place(out, start, length, width + 1, np.ascontiguousarray(block[..., :width]).view(f"V{width}")[..., 0])
        return
    flat = scaled.ravel()
    magnitude = np.abs(flat)
    if decimals:
        integer = magnitude // 10**decimals
        fraction = magnitude - integer * 10**decimals
    else:
        integer, fraction = magnitude, None
    index = integer + (flat < 0) * 10**places
    for offset, table in _integer_table(places):
        place(out, start + offset, length, width + 1, table[index].reshape(n, k))
    # the decimals in groups of 1, 2 and 4 digits from the point on (the binary digits of their count)
    position = start + places + 2
    remaining = decimals
    for digits in (1, 2, 4, 4, 4, 4):
        if remaining < digits or not remaining & digits and digits < 4:
            continue
        remaining -= digits
        group = fraction // 10**remaining if remaining else fraction
        if remaining:
            fraction = fraction - group * 10**remaining
        place(out, position, length, width + 1, _group_table(digits)[group].reshape(n, k))
        position += digits
