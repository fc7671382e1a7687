"""The IERS ``finals2000A.all`` reader: :func:`read_finals` -> :class:`FinalsTable` (UT1-UTC, the pole, their
errors and flags, one row a day), and how well the table knows a time.

Columns per the IERS ``readme.finals2000A``; every malformed row is one line ``FILE:LINE: what``.
"""

from dataclasses import dataclass
import math

import numpy as np

from tracker.exceptions import EarthOrientationError
from tracker.sky.earth.status import (
    EXTRAPOLATED_POLE_ARCSEC_PER_DAY,
    EXTRAPOLATED_POLE_MAX_ARCSEC,
    EXTRAPOLATED_UT1_S_PER_DAY,
    Status,
)

# finals2000A.all columns (1-based, inclusive; IERS readme.finals2000A), those tracker reads
_COLUMNS = {
    "mjd": (8, 15, "MJD"), "x": (19, 27, "PM-x"), "x_error": (28, 36, "error in PM-x"),
    "y": (38, 46, "PM-y"), "y_error": (47, 55, "error in PM-y"), "dut1": (59, 68, "UT1-UTC"),
    "dut1_error": (69, 78, "error in UT1-UTC"),
}
_PM_FLAG, _UT1_FLAG = 17, 58


def _field(line, name, where):
    first, last, label = _COLUMNS[name]
    text = line[first - 1:last]
    if len(line) < last:
        raise EarthOrientationError(f"{where}: the line ends at column {len(line)}, before {label} (columns "
                                    f"{first}-{last}): truncated?")
    try:
        value = float(text)
    except ValueError:
        raise EarthOrientationError(f"{where}: {label} (columns {first}-{last}) is not a number: {text!r}") from None
    if not math.isfinite(value):
        raise EarthOrientationError(f"{where}: {label} (columns {first}-{last}) is not finite: {text!r}")
    return value


@dataclass(frozen=True)
class FinalsTable:
    """The rows of an IERS ``finals2000A.all`` that carry UT1-UTC, as arrays (one per day, in order).

    ``mjd`` (K,) UTC modified Julian dates (whole days); ``dut1_s`` UT1-UTC and ``dut1_error_s`` its
    error column, seconds; ``x_arcsec``, ``y_arcsec`` the pole and ``x_error_arcsec``,
    ``y_error_arcsec`` their errors; ``measured`` (K,) bool: the UT1 flag is ``I``. ``path`` and the
    1-based ``lines`` (K,) say where each row came from.
    """

    path: str
    mjd: np.ndarray
    dut1_s: np.ndarray
    dut1_error_s: np.ndarray
    x_arcsec: np.ndarray
    y_arcsec: np.ndarray
    x_error_arcsec: np.ndarray
    y_error_arcsec: np.ndarray
    measured: np.ndarray
    lines: np.ndarray

    @property
    def first_mjd(self):
        return float(self.mjd[0])

    @property
    def last_mjd(self):
        """The last row with values: the end of the predictions (or of the measured values, if none follow)."""
        return float(self.mjd[-1])

    @property
    def last_measured_mjd(self):
        """The last measured (``I``) row, or None when the table holds predictions only."""
        index = np.flatnonzero(self.measured)
        return float(self.mjd[index[-1]]) if index.size else None

    def status(self, mjd):
        """Return the :class:`Status` array ``(N,)`` of UTC MJDs (before the table: EXTRAPOLATED too)."""
        m = np.atleast_1d(np.asarray(mjd, dtype=float))
        measured_end = self.last_measured_mjd
        out = np.full(m.shape, Status.PREDICTED, dtype=object)
        if measured_end is not None:
            out[m <= measured_end] = Status.MEASURED
        out[(m > self.last_mjd) | (m < self.first_mjd)] = Status.EXTRAPOLATED
        return out

    def _beyond_days(self, m):
        return np.clip(m - self.last_mjd, 0.0, None) + np.clip(self.first_mjd - m, 0.0, None)

    def ut1_sigma_s(self, mjd):
        """Return the 1-sigma UT1 uncertainty ``(N,)`` in seconds at UTC MJDs (module docstring)."""
        m = np.atleast_1d(np.asarray(mjd, dtype=float))
        inside = np.interp(m, self.mjd, self.dut1_error_s)
        return inside + EXTRAPOLATED_UT1_S_PER_DAY * self._beyond_days(m)

    def polar_motion_sigma_arcsec(self, mjd):
        """Return the 1-sigma pole uncertainty ``(N, 2)`` (x, y) in arcseconds at UTC MJDs."""
        m = np.atleast_1d(np.asarray(mjd, dtype=float))
        drift = np.minimum(EXTRAPOLATED_POLE_ARCSEC_PER_DAY * self._beyond_days(m), EXTRAPOLATED_POLE_MAX_ARCSEC)
        return np.stack([np.interp(m, self.mjd, self.x_error_arcsec) + drift,
                         np.interp(m, self.mjd, self.y_error_arcsec) + drift], axis=-1)

    def values(self, mjd):
        """Return ``(dut1_s, x_arcsec, y_arcsec)`` interpolated linearly at UTC MJDs (held beyond the ends)."""
        m = np.atleast_1d(np.asarray(mjd, dtype=float))
        return (np.interp(m, self.mjd, self.dut1_s), np.interp(m, self.mjd, self.x_arcsec),
                np.interp(m, self.mjd, self.y_arcsec))


def read_finals(path, text=None):
    """Return the :class:`FinalsTable` of an IERS ``finals2000A.all`` (or ``.data``/``.daily``, or an excerpt).

    Every row with a UT1-UTC value must have the flags (``I`` or ``P``), UT1-UTC, the pole and their
    error columns as numbers, follow the previous row by exactly one day, and keep measured rows
    before predicted ones; rows with a date but no values (the file's future days) may only follow
    them. Anything else raises :class:`EarthOrientationError` ``"FILE:LINE: what"``.
    """
    if text is None:
        try:
            with open(path, "rb") as f:
                data = f.read()
        except IsADirectoryError:
            raise EarthOrientationError(f"{path}: cannot read finals file: it is a directory") from None
        except OSError as exc:
            raise EarthOrientationError(f"{path}: cannot read finals file: {exc.strerror or exc}") from None
        try:
            text = data.decode("ascii")
        except UnicodeDecodeError as exc:
            line = data[:exc.start].count(b"\n") + 1
            raise EarthOrientationError(f"{path}:{line}: not an IERS finals file (a byte that is not ASCII)") from None
    regular = _regular_rows(text)
    if regular is not None:
        values, flags, numbers = regular
    else:
        values, flags, numbers = _rows(path, text)
    if len(numbers) < 2:
        raise EarthOrientationError(f"{path}: {len(numbers)} row(s) with UT1-UTC values; an IERS finals2000A.all "
                                    "has one per day (not a finals file?)")
    array = {name: values[:, k] for k, name in enumerate(_COLUMNS)}
    checks = [
        (~np.isfinite(values).all(axis=1), lambda k: "a value is not finite"),
        (np.abs(array["dut1"]) >= 0.9, lambda k: f"UT1-UTC {array['dut1'][k]:g} s: |UT1-UTC| must be below 0.9 s"),
        (np.maximum(np.abs(array["x"]), np.abs(array["y"])) >= 5.0,
         lambda k: f"pole ({array['x'][k]:g}\", {array['y'][k]:g}\"): it stays within an arcsecond of its reference"),
        (np.min(values[:, [2, 4, 6]], axis=1) < 0.0, lambda k: "an error column is negative"),
    ]
    for bad, message in checks:
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise EarthOrientationError(f"{path}:{numbers[k]}: {message(k)}")
    return FinalsTable(path=str(path), mjd=array["mjd"], dut1_s=array["dut1"], dut1_error_s=array["dut1_error"],
                       x_arcsec=array["x"], y_arcsec=array["y"], x_error_arcsec=array["x_error"],
                       y_error_arcsec=array["y_error"], measured=np.asarray(flags, dtype=bool),
                       lines=np.asarray(numbers, dtype=np.int64))


def _regular_rows(text):
    """Return ``(values (K, 7), measured (K,), lines (K,))`` of a file whose every line has one length (the IERS
    files' 187 columns) and is well formed, all at once; None for anything else (:func:`_rows` then reads it
    line by line and says what is wrong). The numbers are those of ``float`` on the same columns: numpy
    parses a column of bytes with the same correctly rounded conversion."""
    try:
        data = text.encode("ascii")
    except UnicodeEncodeError:
        return None
    width = data.find(b"\n") + 1
    if width < 79 or len(data) % width or data[-1:] != b"\n":
        return None
    table = np.frombuffer(data, dtype=np.uint8).reshape(-1, width)
    if not np.all(table[:, -1] == ord("\n")) or np.any(table[:, :-1] == ord("\n")) or np.any(table == ord("\r")):
        return None
    blank = np.all(table[:, 15:78] == ord(" "), axis=1)  # days the file has no values for yet: only at its end
    count = int(np.argmax(blank)) if blank.any() else len(table)
    if blank[count:].size and not blank[count:].all():
        return None
    try:
        mjd_all = _numbers(table, 7, 15)
        values = np.stack([mjd_all[:count]] + [_numbers(table[:count], first - 1, last)
                                                for first, last, _ in list(_COLUMNS.values())[1:]], axis=1)
    except ValueError:
        return None
    steps = np.diff(mjd_all)
    pm_flag, ut1_flag = table[:count, _PM_FLAG - 1], table[:count, _UT1_FLAG - 1]
    flags_ok = np.isin(pm_flag, (ord("I"), ord("P"))).all() and np.isin(ut1_flag, (ord("I"), ord("P"))).all()
    measured = ut1_flag == ord("I")
    if (not flags_ok or np.any(mjd_all != np.round(mjd_all)) or np.any(steps != 1.0)
            or np.any(measured[1:] & ~measured[:-1])):
        return None
    return values, measured, np.arange(1, count + 1, dtype=np.int64)


def _numbers(table, start, stop):
    """The numbers in columns ``[start, stop)`` (0-based) of every row of ``table`` ``(n, width)`` uint8."""
    return np.ascontiguousarray(table[:, start:stop]).view(f"S{stop - start}")[:, 0].astype(np.float64)


def _rows(path, text):
    """Return ``(values (K, 7), measured, lines)`` of ``text`` read line by line, the first malformed line raising
    :class:`EarthOrientationError` ``"FILE:LINE: what"`` (:func:`read_finals`)."""
    rows, flags, numbers = [], [], []
    empty_since = None  # the first row with a date but no values
    first_predicted = None
    previous = None
    value_names = [name for name in _COLUMNS if name != "mjd"]
    slices = [slice(_COLUMNS[name][0] - 1, _COLUMNS[name][1]) for name in value_names]
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.rstrip("\r\n")
        if not line.strip():
            continue
        where = f"{path}:{number}"
        try:
            mjd = float(line[7:15])
        except ValueError:
            mjd = _field(line, "mjd", where)  # raises with the columns and the text
        if mjd != round(mjd):
            raise EarthOrientationError(f"{where}: MJD {mjd:g} is not a whole day (finals rows are daily at 0h UTC)")
        if previous is not None and mjd != previous + 1.0:
            raise EarthOrientationError(f"{where}: MJD {mjd:.0f} follows {previous:.0f}: rows must be consecutive days "
                                        "in order (missing or repeated rows?)")
        previous = mjd
        if not line[15:78].strip():  # a day the file has no values for yet
            empty_since = empty_since or number
            continue
        if empty_since is not None:
            raise EarthOrientationError(f"{where}: values after a row without values (line {empty_since}): rows "
                                        "missing their values in the middle of the table")
        ut1_flag = line[_UT1_FLAG - 1] if len(line) >= _UT1_FLAG else ""
        if ut1_flag not in ("I", "P"):
            if len(line) < _COLUMNS["dut1_error"][1]:
                raise EarthOrientationError(f"{where}: the line ends at column {len(line)}, before UT1-UTC "
                                            "(columns 59-68): truncated?")
            raise EarthOrientationError(f"{where}: UT1-UTC flag (column 58) must be I (IERS) or P (prediction), "
                                        f"got {ut1_flag!r}")
        if line[_PM_FLAG - 1] not in ("I", "P"):
            raise EarthOrientationError(f"{where}: polar-motion flag (column 17) must be I (IERS) or P (prediction), "
                                        f"got {line[_PM_FLAG - 1]!r}")
        if ut1_flag == "P":
            first_predicted = first_predicted or number
        elif first_predicted is not None:
            raise EarthOrientationError(f"{where}: a measured (I) UT1-UTC after the predictions (P) began at line "
                                        f"{first_predicted}")
        try:
            if len(line) < 78:
                raise ValueError
            rows.append([mjd] + [float(line[c]) for c in slices])
        except ValueError:
            for name in value_names:
                _field(line, name, where)  # the first bad field raises with its columns
            raise
        flags.append(ut1_flag == "I")
        numbers.append(number)
    return np.array(rows, dtype=float).reshape(-1, len(_COLUMNS)), flags, numbers
