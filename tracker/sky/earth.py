"""Earth orientation (a Skyfield timescale with UT1-UTC and polar motion, and how well they are known)
and the ephemeris of the Sun.

Offline, always. By default UT1-UTC and polar motion come from the IERS ``finals2000A.all`` (Bulletin A:
daily measured values since 1973, then about a year of predictions with their error columns) shipped
in the ``astropy-iers-data`` package, which is data only and refreshed weekly (``pip install -U
astropy-iers-data``). ``[earth_orientation] finals_file`` names another copy of that file (or any
contiguous excerpt of it). The Sun comes from JPL's DE421 in the ``skyfield-data`` package. Nothing
is downloaded.

How well the Earth's orientation is known at a time (:meth:`FinalsTable.ut1_sigma_s`,
:meth:`FinalsTable.polar_motion_sigma_arcsec`, :meth:`FinalsTable.status`):

- **measured** (the file's flag ``I``, IERS final or preliminary values): the file's error column,
  ~10-20 microseconds of UT1;
- **predicted** (flag ``P``): the file's error column, growing from ~30 us the day after the last
  measured value to ~25 ms a year later;
- **extrapolated** (beyond the last row with values): Skyfield continues UT1 with a spline from the
  table's last year toward its long-term model, and holds the pole at its last value. The stated 1
  sigma is the last row's error plus :data:`EXTRAPOLATED_UT1_S_PER_DAY` per day (UT1) and
  :data:`EXTRAPOLATED_POLE_ARCSEC_PER_DAY` per day up to :data:`EXTRAPOLATED_POLE_MAX_ARCSEC`
  (pole), measured on the Bulletin A record itself by ``benchmarks/eop_extrapolation.py``: the stated
  figure bounds every case measured there.

What a UT1 error means for pointing is :func:`tracker.sky.uncertainty.earth_orientation_uncertainty`.
"""

from dataclasses import dataclass
import datetime as dt
import enum
import math
from pathlib import Path
import warnings

import numpy as np

from tracker.exceptions import EarthOrientationError
from tracker.settings import check, setting

UTC = dt.timezone.utc
MJD_ZERO = dt.datetime(1858, 11, 17, tzinfo=UTC)
REFRESH = "pip install -U astropy-iers-data"
PACKAGE = "astropy-iers-data"

# Extrapolation beyond the last tabulated value (benchmarks/eop_extrapolation.py, on the Bulletin A record
# of astropy-iers-data 0.2026.12.14: the table cut at 33 measured dates from 2020-05 to 2026-11, Skyfield's
# extrapolation compared with the measured values that followed). Largest UT1 errors, 400-day excerpts:
# 0.008 s after 7 days, 0.026 s after 30, 0.086 s after 90, 0.12 s after 180, 0.17 s after 365; 60-day
# excerpts (Skyfield takes a flatter slope from a short table): 0.009, 0.035, 0.083, 0.099, 0.135 s. At most
# 1.23 ms/day, so 1.5 ms/day bounds all of them (the excess length of day, ~1-2 ms, is what the
# extrapolation must guess; issue 8 saw 0.19 s four months after skyfield-data's predictions ended). The
# pole held at its last value: at most 0.0048"/day over 1 day, 0.0038"/day over 30, and never more than
# 0.44" apart (2000-2026; Chandler and annual wobbles).
EXTRAPOLATED_UT1_S_PER_DAY = 1.5e-3
EXTRAPOLATED_POLE_ARCSEC_PER_DAY = 0.005
EXTRAPOLATED_POLE_MAX_ARCSEC = 0.45
# Skyfield's built-in tables have no flags or error columns. Against Bulletin A they were off by 0.19 s of
# UT1 in December 2026 (issue 8) and apply no polar motion (the pole is up to ~0.5" from the reference pole).
BUILTIN_UT1_SIGMA_S = 0.2
BUILTIN_POLE_SIGMA_ARCSEC = 0.5


class Status(enum.Enum):
    """How the Earth orientation at a time is known."""

    MEASURED = "measured"  # the finals file's IERS (I) values
    PREDICTED = "predicted"  # its Bulletin A predictions (P)
    EXTRAPOLATED = "extrapolated"  # beyond its last values: Skyfield's extrapolation
    UNKNOWN = "unknown"  # Skyfield's built-in tables (no flags)


_ORDER = {Status.MEASURED: 0, Status.PREDICTED: 1, Status.UNKNOWN: 2, Status.EXTRAPOLATED: 3}


@dataclass(frozen=True)
class EarthOrientationSettings:
    """Where UT1-UTC and polar motion come from, and how stale they may be: ``[earth_orientation]``."""

    finals_file: Path | None = setting(None, kind=Path, optional=True,
                                          doc="an IERS finals2000A.all; empty: the one in astropy-iers-data")
    max_ut1_uncertainty_s: float = setting(
        0.05, key="max_ut1_uncertainty_ms", scale=1e-3, low=0.0, open_low=True, high=10_000.0,
        doc="refuse a pass whose UT1 1-sigma is larger, unless --allow-stale")

    def __post_init__(self):
        check(self)


def mjd_of(when_utc):
    """Return the UTC modified Julian date of an aware datetime (days since 1858-11-17, no leap seconds)."""
    return (when_utc - MJD_ZERO).total_seconds() / 86400.0


def utc_of_mjd(mjd):
    """Return the aware UTC datetime of a modified Julian date."""
    return MJD_ZERO + dt.timedelta(days=float(mjd))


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
    if len(numbers) < 2:
        raise EarthOrientationError(f"{path}: {len(numbers)} row(s) with UT1-UTC values; an IERS finals2000A.all "
                                    "has one per day (not a finals file?)")
    values = np.array(rows, dtype=float)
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
                       y_error_arcsec=array["y_error"], measured=np.array(flags, dtype=bool),
                       lines=np.array(numbers, dtype=np.int64))


class BuiltinTables:
    """Skyfield's built-in UT1 table: no flags, no errors, no polar motion (see the constants above)."""

    def __init__(self, timescale):
        tt = timescale.delta_t_table[0]
        self.first_mjd = float(tt[0] - 2400000.5)
        self.last_mjd = float(tt[-1] - 2400000.5)
        self.last_measured_mjd = None

    def status(self, mjd):
        m = np.atleast_1d(np.asarray(mjd, dtype=float))
        out = np.full(m.shape, Status.UNKNOWN, dtype=object)
        out[(m > self.last_mjd) | (m < self.first_mjd)] = Status.EXTRAPOLATED
        return out

    def ut1_sigma_s(self, mjd):
        m = np.atleast_1d(np.asarray(mjd, dtype=float))
        return BUILTIN_UT1_SIGMA_S + EXTRAPOLATED_UT1_S_PER_DAY * np.clip(m - self.last_mjd, 0.0, None)

    def polar_motion_sigma_arcsec(self, mjd):
        m = np.atleast_1d(np.asarray(mjd, dtype=float))
        return np.full(m.shape + (2,), BUILTIN_POLE_SIGMA_ARCSEC)


@dataclass(frozen=True)
class EarthOrientation:
    """A Skyfield timescale, where its UT1 / polar motion came from, and how well they are known.

    ``table`` is the :class:`FinalsTable` (or :class:`BuiltinTables`) that states the status and the
    uncertainty at any time; ``source`` a one-line description, ``package`` ``"astropy-iers-data
    VERSION"`` when the file is that package's, and ``path`` the file.
    """

    timescale: object
    source: str
    table: object = None
    package: str | None = None
    path: str | None = None

    def describe(self):
        """Return the source, its dates and how to refresh it as a JSON-able dict."""
        t = self.table
        measured = t.last_measured_mjd
        return {
            "source": self.source,
            "package": self.package,
            "file": self.path,
            "first_utc": f"{utc_of_mjd(t.first_mjd):%Y-%m-%d}",
            "last_measured_utc": f"{utc_of_mjd(measured):%Y-%m-%d}" if measured is not None else None,
            "predictions_end_utc": f"{utc_of_mjd(t.last_mjd):%Y-%m-%d}",
            "refresh": REFRESH if self.package else f"replace {self.path} with a newer finals2000A.all, or empty "
                                                      f"earth_orientation.finals_file to use {PACKAGE} ({REFRESH})",
        }


def builtin_earth_orientation():
    """Return Skyfield's built-in timescale (its bundled UT1 table; no polar motion, no error columns)."""
    import skyfield
    from skyfield.api import load

    ts = load.timescale(builtin=True)
    return EarthOrientation(ts, f"Skyfield {skyfield.__version__} built-in UT1 tables, no polar motion",
                            BuiltinTables(ts))


def timescale_of(table, dut1_shift_s=0.0):
    """Return a Skyfield ``Timescale`` with the table's UT1-UTC (plus ``dut1_shift_s``) and polar motion.

    Leap seconds come from Skyfield's built-in table. A UT1-UTC jump of a second between two rows is a
    leap second: one Skyfield does not know raises :class:`EarthOrientationError` (update Skyfield).
    """
    from skyfield.api import load
    from skyfield.data import iers
    from skyfield.timelib import Timescale

    builtin = load.timescale(builtin=True)
    utc_mjd, dut1 = table.mjd, table.dut1_s + dut1_shift_s
    # leap_offsets are TAI-UTC after each date: take the step value (interpolating would blend them)
    index = np.searchsorted(builtin.leap_dates, utc_mjd + 2400000.5, side="right") - 1
    tai_minus_utc = np.where(index >= 0, builtin.leap_offsets[np.clip(index, 0, None)], 10.0)
    jumps = np.flatnonzero(np.abs(np.diff(dut1 - tai_minus_utc)) > 0.5)
    if jumps.size:
        k = jumps[0] + 1
        raise EarthOrientationError(f"{table.path}:{table.lines[k]}: UT1-UTC jumps by a second on "
                                    f"{utc_of_mjd(utc_mjd[k]):%Y-%m-%d}, a leap second that Skyfield's table does not "
                                    "have: update skyfield (pip install -U skyfield)")
    tt_minus_utc = tai_minus_utc + 32.184
    daily_tt = utc_mjd + 2400000.5 + tt_minus_utc / 86400.0
    ts = Timescale((daily_tt, tt_minus_utc - dut1), builtin.leap_dates, builtin.leap_offsets)
    iers.install_polar_motion_table(ts, {"utc_mjd": utc_mjd, "x_arcseconds": table.x_arcsec,
                                         "y_arcseconds": table.y_arcsec})
    return ts


def finals_earth_orientation(path, package=None):
    """Return the :class:`EarthOrientation` of an IERS ``finals2000A.all`` file (UT1-UTC and polar motion).

    Any contiguous excerpt of the file works: leap seconds come from Skyfield's built-in table, and
    only UT1-UTC, the pole and their flags and errors are read (:func:`read_finals`).
    """
    table = read_finals(path)
    measured = table.last_measured_mjd
    span = (f"measured to {utc_of_mjd(measured):%Y-%m-%d}, " if measured is not None else "no measured values, ") + \
        f"predicted to {utc_of_mjd(table.last_mjd):%Y-%m-%d}"
    name = f"{package} (IERS Bulletin A finals2000A.all)" if package else f"IERS finals file {path}"
    return EarthOrientation(timescale_of(table), f"{name}: UT1-UTC and polar motion, {span}", table, package,
                            str(path))


def package_finals_path():
    """Return ``(path, "astropy-iers-data VERSION")`` of the Bulletin A file in the astropy-iers-data package."""
    try:
        import astropy_iers_data
    except ImportError:
        raise EarthOrientationError(f"no Earth-orientation data: the {PACKAGE} package is not installed "
                                    f"(pip install {PACKAGE}), and earth_orientation.finals_file is empty") from None
    from importlib.metadata import PackageNotFoundError, version

    try:
        release = version(PACKAGE)
    except PackageNotFoundError:
        release = getattr(astropy_iers_data, "__version__", "unknown version")
    return Path(astropy_iers_data.IERS_A_FILE), f"{PACKAGE} {release}"


def earth_orientation(settings):
    """Return the :class:`EarthOrientation` of :class:`EarthOrientationSettings` (default: astropy-iers-data)."""
    if settings.finals_file is None:
        path, package = package_finals_path()
        return finals_earth_orientation(path, package)
    return finals_earth_orientation(settings.finals_file)


@dataclass(frozen=True)
class Coverage:
    """How the Earth orientation over a span of time is known: the worst of its samples.

    ``status`` the worst :class:`Status`; ``days_beyond_measured`` how far the span's end lies beyond
    the last measured value (0 inside; None without measured values); ``days_beyond_predictions``
    beyond the end of the table; ``ut1_sigma_s`` and ``pole_sigma_arcsec`` the largest 1-sigma over the span.
    """

    status: Status
    start_utc: dt.datetime
    end_utc: dt.datetime
    days_beyond_measured: float | None
    days_beyond_predictions: float
    ut1_sigma_s: float
    pole_sigma_arcsec: float

    def record(self):
        return {"status": self.status.value, "start_utc": f"{self.start_utc:%Y-%m-%dT%H:%M:%SZ}",
                "end_utc": f"{self.end_utc:%Y-%m-%dT%H:%M:%SZ}", "days_beyond_measured": self.days_beyond_measured,
                "days_beyond_predictions": self.days_beyond_predictions, "ut1_sigma_ms": self.ut1_sigma_s * 1e3,
                "pole_sigma_arcsec": self.pole_sigma_arcsec}


def coverage(earth, start_utc, end_utc):
    """Return the :class:`Coverage` of ``[start, end]`` (aware datetimes)."""
    table = earth.table
    m = np.array([mjd_of(start_utc), mjd_of(end_utc)])
    statuses = table.status(m)
    worst = max(statuses, key=lambda s: _ORDER[s])
    measured = table.last_measured_mjd
    beyond_measured = None if measured is None else max(0.0, float(m[1] - measured))
    return Coverage(status=worst, start_utc=start_utc, end_utc=end_utc, days_beyond_measured=beyond_measured,
                    days_beyond_predictions=max(0.0, float(m[1] - table.last_mjd)),
                    ut1_sigma_s=float(np.max(table.ut1_sigma_s(m))),
                    pole_sigma_arcsec=float(np.max(table.polar_motion_sigma_arcsec(m))))


def check_coverage(earth, start_utc, end_utc, settings=None, allow_stale=False, what=None):
    """Return the :class:`Coverage` of ``[start, end]``; raise where the table cannot be trusted there.

    Raises :class:`EarthOrientationError` when the span starts before the table (nothing to
    extrapolate from), and when the UT1 1-sigma exceeds ``settings.max_ut1_uncertainty_s`` unless
    ``allow_stale``. :func:`coverage_note` turns the result into what the operator reads.
    """
    table = earth.table
    first = utc_of_mjd(table.first_mjd)
    if start_utc < first:
        raise EarthOrientationError(f"{earth.path or 'earth orientation'}: the table starts {first:%Y-%m-%d}, after "
                                    f"{what or 'the start'} ({start_utc:%Y-%m-%dT%H:%MZ}): "
                                    "use a finals file that covers it")
    result = coverage(earth, start_utc, end_utc)
    limit = settings.max_ut1_uncertainty_s if settings is not None else math.inf
    if result.ut1_sigma_s > limit and not allow_stale:
        raise EarthOrientationError(
            f"{earth.path or 'earth orientation'}: UT1 at {what or 'the pass'} ({end_utc:%Y-%m-%dT%H:%MZ}) is "
            f"{result.status.value}{_beyond(result, earth)}, 1-sigma {result.ut1_sigma_s * 1e3:.1f} ms, over "
            f"earth_orientation.max_ut1_uncertainty_ms = {limit * 1e3:g} (at 350 km range that turns the line of "
            f"sight by up to {ut1_pointing_bound_rad(result.ut1_sigma_s, 350e3) * 1e6:.0f} urad): refresh it "
            f"({REFRESH}), or pass --allow-stale")
    return result


def _beyond(result, earth):
    table = earth.table
    if result.status is Status.EXTRAPOLATED:
        return (f" {result.days_beyond_predictions:.1f} days beyond the end of the predictions "
                f"({utc_of_mjd(table.last_mjd):%Y-%m-%d})")
    if result.status is Status.PREDICTED and table.last_measured_mjd is not None:
        return (f" {result.days_beyond_measured:.1f} days beyond the last measured value "
                f"({utc_of_mjd(table.last_measured_mjd):%Y-%m-%d})")
    return ""


def ut1_pointing_bound_rad(ut1_sigma_s, range_m):
    """Return the largest line-of-sight turn of a UT1 error at a range: ``omega dUT1 (a + rho) / rho``.

    A rough bound for messages, without the geometry of a pass (the Earth's rotation moves the satellite's
    Earth-fixed position by up to ``omega dUT1 |r_sat|``, ``|r_sat| <= a + rho``); the per-sample figure
    is :func:`tracker.sky.uncertainty.earth_orientation_uncertainty`.
    """
    from tracker.constants import WGS84_A_M
    from tracker.sky.orbit import EARTH_ANGULAR_VELOCITY_RAD_S

    return EARTH_ANGULAR_VELOCITY_RAD_S * ut1_sigma_s * (WGS84_A_M + range_m) / range_m


def coverage_note(result, earth, pointing_urad=None):
    """Return ``(level, text)`` for the operator: ``(None, None)`` measured, "note" predicted, "warning" beyond.

    ``pointing_urad``: the largest Earth-orientation term of the pass's pointing budget, when known.
    """
    if result.status is Status.MEASURED:
        return None, None
    effect = (f"{pointing_urad:.1f} urad of pointing at this pass's range and geometry" if pointing_urad is not None
              else f"up to {ut1_pointing_bound_rad(result.ut1_sigma_s, 350e3) * 1e6:.1f} urad of pointing "
                   "at 350 km range")
    if result.status is Status.PREDICTED:
        return "note", (f"Earth orientation: the pass is{_beyond(result, earth)}, on Bulletin A predictions: UT1 "
                        f"1-sigma {result.ut1_sigma_s * 1e3:.2f} ms (the file's error column), {effect}")
    if result.status is Status.UNKNOWN:
        return "note", (f"Earth orientation from Skyfield's built-in tables (no error columns): UT1 1-sigma taken as "
                        f"{result.ut1_sigma_s * 1e3:.0f} ms, {effect}")
    return "warning", (f"Earth orientation: the pass is{_beyond(result, earth)}: UT1 is extrapolated and may be off by "
                       f"tenths of a second (1-sigma taken as {result.ut1_sigma_s * 1e3:.0f} ms), {effect}; refresh it "
                       f"({REFRESH})")


def load_ephemeris():
    """Return JPL DE421 from the skyfield-data package (1900-2050)."""
    from skyfield.api import load_file

    with warnings.catch_warnings():
        # skyfield-data warns about its bundled finals2000A.all expiring; tracker does not use that file
        warnings.simplefilter("ignore", RuntimeWarning)
        from skyfield_data import get_skyfield_data_path

        folder = get_skyfield_data_path()
    return load_file(str(Path(folder) / "de421.bsp"))
