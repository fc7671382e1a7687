"""CSV rows made with numpy: a block of rows at a time, byte for byte what ``csv.writer`` writes of the
same strings (``lineterminator="\\n"``, fields that need no quoting).

Python's formatting costs ~0.3 us per number and ``csv.writer`` holds a list of strings per row: a
10-minute 1 kHz recording has 600,000 rows of ~30 fields. Here each column is a ``(N, width + 1)``
byte array: fixed-point numbers from :func:`tracker.record.fixedpoint.write_numbers` (the digits of
``rint(x * 10**decimals)``, as ``f"{round(x, decimals):.{decimals}f}"`` gives them, ``-0.0000``
included), strings padded with spaces, each field followed by a comma; the row's last comma becomes the
line end and the padding is removed. No field may contain a space, a comma, a quote or a line end
(times, numbers and the phase words never do).
"""

import numpy as np

from tracker.exceptions import RecordingError
from tracker.record.fixedpoint import write_numbers

BLOCK_ROWS = 20_000  # rows formatted at a time (~5 MB of text each)
_SPACE, _COMMA, _NEWLINE = (np.uint8(ord(c)) for c in " ,\n")


def fixed_column(values, decimals, scaled=False):
    """Return ``(N, k * (width + 1))`` bytes: ``values`` ``(N,)`` or ``(N, k)`` as fixed-point numbers, each
    followed by a comma (``decimals = 0``: integers). ``scaled``: the values are integers already
    multiplied by ``10**decimals`` (nanoseconds as seconds: exact). Raises
    :class:`~tracker.exceptions.RecordingError` on a value that is not finite (a CSV of numbers has none).

    >>> bytes(fixed_column(np.array([[1.23456, -0.00001]]), 4)).decode()
    ' 1.2346,-0.0000,'
    >>> bytes(fixed_column(np.array([1_500_000_000]), 9, scaled=True)).decode()
    ' 1.500000000,'
    """
    values = np.asarray(values)
    values = values.reshape(len(values), -1) if values.ndim != 2 else values
    if np.issubdtype(values.dtype, np.integer) or values.dtype == bool:
        scaled = values.astype(np.int64) * (1 if scaled else 10**decimals)
        negative = scaled < 0
    else:
        if not np.all(np.isfinite(values)):
            raise RecordingError("the trajectory holds a value that is not finite: it cannot be exported")
        scaled = np.rint(values.astype(float) * 10.0**decimals)
        negative = np.signbit(scaled)  # -0.0 after rounding is written "-0.000", as Python does
        scaled = scaled.astype(np.int64)
    largest = int(np.abs(scaled).max()) if scaled.size else 0
    digits = max(len(str(largest // 10**decimals)), 1)
    width = 1 + digits + (decimals + 1 if decimals else 0)  # the sign's slot, the digits, the point
    n, k = scaled.shape
    block = np.empty((n, k, width + 1), dtype=np.uint8)
    write_numbers(block, scaled, decimals, negative)
    return block.reshape(n, k * (width + 1))


def string_column(strings):
    """Return ``(N, width + 1)`` bytes: ASCII strings padded with spaces, each followed by a comma."""
    encoded = np.asarray(strings).astype("S")
    width = max(encoded.dtype.itemsize, 1)
    block = np.frombuffer(encoded.astype(f"S{width}").tobytes(), dtype=np.uint8).reshape(len(encoded), width)
    block = np.where(block == 0, _SPACE, block)
    return np.concatenate([block, np.full((len(encoded), 1), _COMMA, dtype=np.uint8)], axis=1)


def utc_column(time_ns):
    """Return ``(N, 31)`` bytes: UTC nanoseconds as ``YYYY-MM-DDTHH:MM:SS.fffffffffZ,`` (as ``iso_ns``)."""
    stamps = np.datetime_as_string(np.asarray(time_ns, dtype=np.int64).astype("datetime64[ns]"), unit="ns")
    return string_column(np.char.add(stamps.astype("S29"), b"Z"))


def rows_text(columns):
    """Return the CSV lines of column blocks (the functions above) as one string, each line ending ``\\n``."""
    text = np.concatenate(columns, axis=1)
    text[:, -1] = _NEWLINE
    return text[text != _SPACE].tobytes().decode("ascii")


def write_rows(f, count, make_columns):
    """Write ``count`` rows to the text file ``f``, :data:`BLOCK_ROWS` at a time: ``make_columns(rows)``
    returns the column blocks of the rows of slice ``rows``."""
    for low in range(0, count, BLOCK_ROWS):
        f.write(rows_text(make_columns(slice(low, min(low + BLOCK_ROWS, count)))))
