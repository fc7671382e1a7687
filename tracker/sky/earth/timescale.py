"""The timescale: a Skyfield ``Timescale`` with the table's UT1-UTC and polar motion (:func:`timescale_of`),
where it came from (:class:`EarthOrientation`), and the settings that choose it (``[earth_orientation]``).
"""

from dataclasses import dataclass
import os
from pathlib import Path

import numpy as np

from tracker.exceptions import EarthOrientationError
from tracker.settings import check, setting
from tracker.sky.earth.finals import read_finals
from tracker.sky.earth.status import (
    BUILTIN_POLE_SIGMA_ARCSEC,
    BUILTIN_UT1_SIGMA_S,
    EXTRAPOLATED_UT1_S_PER_DAY,
    PACKAGE,
    REFRESH,
    Status,
    utc_of_mjd,
)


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


#: the last few files read, by (path, package, digest of the bytes): a process that plans many passes (the test
#: suite: some 300 commands in-process) parses the 20,000 lines (0.2 s) once, not per command; a file written
#: again is read again (its digest, not its time stamp, which a file system may keep for milliseconds)
_READ = {}


def finals_earth_orientation(path, package=None):
    """Return the :class:`EarthOrientation` of an IERS ``finals2000A.all`` file (UT1-UTC and polar motion).

    Any contiguous excerpt of the file works: leap seconds come from Skyfield's built-in table, and
    only UT1-UTC, the pole and their flags and errors are read (:func:`read_finals`). The same bytes
    read again in one process give the same object (nothing changes it once built).
    """
    import hashlib

    try:
        with open(path, "rb") as f:
            key = (os.fspath(path), package, hashlib.sha1(f.read()).digest())
    except (OSError, TypeError, ValueError):
        key = None  # read_finals says what is wrong
    if key in _READ:
        return _READ[key]
    earth = _finals_earth_orientation(path, package)
    if key is not None:
        if len(_READ) >= 4:
            _READ.pop(next(iter(_READ)))
        _READ[key] = earth
    return earth


def _finals_earth_orientation(path, package):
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
    release = getattr(astropy_iers_data, "__version__", None)  # the distribution's (setuptools-scm), as metadata says
    if release is None:  # importlib.metadata only then: its import is ~25 ms of every command
        from importlib.metadata import PackageNotFoundError, version

        try:
            release = version(PACKAGE)
        except PackageNotFoundError:
            release = "unknown version"
    return Path(astropy_iers_data.IERS_A_FILE), f"{PACKAGE} {release}"


def earth_orientation(settings):
    """Return the :class:`EarthOrientation` of :class:`EarthOrientationSettings` (default: astropy-iers-data)."""
    if settings.finals_file is None:
        path, package = package_finals_path()
        return finals_earth_orientation(path, package)
    return finals_earth_orientation(settings.finals_file)
