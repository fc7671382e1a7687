"""The coverage guard: how the Earth orientation over a span is known (:func:`coverage`), the refusal
where it cannot be trusted (:func:`check_coverage`) and the operator's note (:func:`coverage_note`).
"""

from dataclasses import dataclass
import datetime as dt
import math

import numpy as np

from tracker.exceptions import EarthOrientationError
from tracker.sky.earth.status import REFRESH, Status, mjd_of, utc_of_mjd

# the worse of two statuses (coverage reports the worst of a span)
_ORDER = {Status.MEASURED: 0, Status.PREDICTED: 1, Status.UNKNOWN: 2, Status.EXTRAPOLATED: 3}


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


def coverage_note(result, earth, pointing_urad=None, range_m=None):
    """Return ``(level, text)`` for the operator: ``(None, None)`` measured, "note" predicted, "warning" beyond.

    ``pointing_urad``: the largest Earth-orientation term of the pass's pointing budget, when known; else
    the bound of :func:`ut1_pointing_bound_rad` at ``range_m``, the pass's closest range (culmination), when
    known, and at 350 km (a 350 km satellite overhead) when not.
    """
    if result.status is Status.MEASURED:
        return None, None
    if pointing_urad is not None:
        effect = f"{pointing_urad:.1f} urad of pointing at this pass's range and geometry"
    else:
        where = "350 km range" if range_m is None else f"its closest range, {range_m / 1e3:.0f} km"
        bound_urad = ut1_pointing_bound_rad(result.ut1_sigma_s, 350e3 if range_m is None else range_m) * 1e6
        effect = f"up to {bound_urad:.1f} urad of pointing at {where}"
    if result.status is Status.PREDICTED:
        return "note", (f"Earth orientation: the pass is{_beyond(result, earth)}, on Bulletin A predictions: UT1 "
                        f"1-sigma {result.ut1_sigma_s * 1e3:.2f} ms (the file's error column), {effect}")
    if result.status is Status.UNKNOWN:
        return "note", (f"Earth orientation from Skyfield's built-in tables (no error columns): UT1 1-sigma taken as "
                        f"{result.ut1_sigma_s * 1e3:.0f} ms, {effect}")
    return "warning", (f"Earth orientation: the pass is{_beyond(result, earth)}: UT1 is extrapolated and may be off by "
                       f"tenths of a second (1-sigma taken as {result.ut1_sigma_s * 1e3:.0f} ms), {effect}; refresh it "
                       f"({REFRESH})")
