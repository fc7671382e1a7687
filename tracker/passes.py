"""Pass prediction: rise, culmination and set above the elevation mask, and the trackable window in
which the commanded boresight is within the hexapod's tilt limit.

Search as Skyfield's ``searchlib`` does it: sample on a grid, then refine brackets as arrays.
Elevation is sampled every ``SEARCH_STEP_S``; every local maximum of the samples is refined by
golden-section search (a pass shorter than the step is still found, because each pass is one
maximum of the elevation), then rise and set by bisection to ``TIME_TOLERANCE_S``.
"""

from dataclasses import dataclass
import datetime as dt
from typing import Optional

import numpy as np

from .orbit import geometry, sample_geometry
from .pointing import pointing
from .station import azimuth_elevation_deg

SEARCH_STEP_S = 20.0
TIME_TOLERANCE_S = 1e-3
STATISTICS_STEP_S = 1.0
_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


@dataclass(frozen=True)
class Pass:
    """One pass of a satellite over a station. Times are aware UTC datetimes."""

    satellite: str
    catalog_number: int
    rise_utc: dt.datetime
    culmination_utc: dt.datetime
    set_utc: dt.datetime
    max_elevation_deg: float
    trackable_start_utc: Optional[dt.datetime]
    trackable_end_utc: Optional[dt.datetime]
    min_sun_separation_deg: float
    sunlit_fraction: float
    station_sun_elevation_deg: float
    tle_age_days: float

    @property
    def duration_s(self):
        return (self.set_utc - self.rise_utc).total_seconds()

    @property
    def trackable(self):
        return self.trackable_start_utc is not None


def _elevation(context, offsets):
    g = sample_geometry(*context, np.atleast_1d(offsets))
    return azimuth_elevation_deg(g.position_enu_m)[1]


def _commanded_beta(context, station, settings, offsets):
    g = sample_geometry(*context, np.atleast_1d(offsets))
    return np.abs(pointing(g, station, settings.command, settings.refraction).beta_rad)


def _golden_maxima(f, low, high, iterations=40):
    """Vectorised golden-section search for the maxima of ``f`` in ``[low, high]`` (arrays)."""
    a, b = np.array(low, dtype=float), np.array(high, dtype=float)
    c = b - _GOLDEN * (b - a)
    d = a + _GOLDEN * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iterations):
        left = fc > fd
        b = np.where(left, d, b)
        a = np.where(left, a, c)
        c_new = b - _GOLDEN * (b - a)
        d_new = a + _GOLDEN * (b - a)
        # one of the two interior points is reused; evaluating both keeps it simple and vectorised
        c, d = c_new, d_new
        fc, fd = f(np.concatenate([c, d])).reshape(2, -1)
        if np.max(b - a) < TIME_TOLERANCE_S:
            break
    x = (a + b) / 2.0
    return x, f(x)


def _bisect(f, low, high, target, side="middle"):
    """Vectorised bisection: times where ``f`` crosses ``target`` between ``low`` and ``high``.

    ``f(low) - target`` and ``f(high) - target`` must have opposite signs, elementwise. Returns the
    middle of the final bracket, or its ``"low"`` or ``"high"`` end (the side that keeps the sign of
    ``f(low)`` or ``f(high)``): a window edge that is surely inside the window.
    """
    a, b = np.array(low, dtype=float), np.array(high, dtype=float)
    fa = f(a) - target
    while np.max(b - a) > TIME_TOLERANCE_S:
        m = (a + b) / 2.0
        fm = f(m) - target
        same = np.sign(fm) == np.sign(fa)
        a, fa = np.where(same, m, a), np.where(same, fm, fa)
        b = np.where(same, b, m)
    return {"middle": (a + b) / 2.0, "low": a, "high": b}[side]


def find_passes(sat, element_set, station, orientation, ephemeris, start_utc, end_utc, pointing_settings,
                beta_max_rad, mask_deg=None):
    """Return the passes whose time above the mask overlaps ``[start_utc, end_utc)``, in time order.

    ``mask_deg`` defaults to the station's elevation mask. A pass under way at ``start_utc`` is
    included with its true rise time (before the start).
    """
    mask = station.elevation_mask_deg if mask_deg is None else float(mask_deg)
    origin = start_utc.replace(microsecond=0)
    context = (sat, station, orientation, ephemeris, origin)
    span = (end_utc - origin).total_seconds()
    margin = 1800.0  # a whole pass on either side, so passes under way at the edges are complete
    grid = np.arange(-margin, span + margin + SEARCH_STEP_S, SEARCH_STEP_S)
    el = _elevation(context, grid)
    interior = np.arange(1, len(grid) - 1)
    peaks = interior[(el[interior] >= el[interior - 1]) & (el[interior] > el[interior + 1]) & (el[interior] > -30.0)]
    if len(peaks) == 0:
        return []
    t_max, el_max = _golden_maxima(lambda t: _elevation(context, t), grid[peaks - 1], grid[peaks + 1])
    keep = el_max > mask
    peaks, t_max, el_max = peaks[keep], t_max[keep], el_max[keep]
    if len(peaks) == 0:
        return []
    # bracket rise and set on the grid: the last sample below the mask before, the first after
    below = el <= mask
    rise_lo = np.array([np.flatnonzero(below[:p])[-1] if below[:p].any() else 0 for p in peaks])
    set_hi = np.array([p + 1 + np.flatnonzero(below[p + 1:])[0] if below[p + 1:].any() else len(grid) - 1
                       for p in peaks])
    rise_hi = np.minimum(rise_lo + 1, peaks)
    set_lo = np.maximum(set_hi - 1, peaks)

    def elevation(t):
        return _elevation(context, t)

    rise = _bisect(elevation, grid[rise_lo], np.maximum(grid[rise_hi], np.minimum(t_max, grid[rise_hi])), mask)
    sets = _bisect(lambda t: -elevation(t), np.minimum(grid[set_lo], np.maximum(t_max, grid[set_lo])),
                   grid[set_hi], -mask)
    rise = np.where(el[rise_hi] > mask, rise, t_max)  # degenerate: peak right at a grid point
    overlap = (sets > 0.0) & (rise < span)
    passes = []
    for r, c, s, e in zip(rise[overlap], t_max[overlap], sets[overlap], el_max[overlap]):
        passes.append(_describe(context, element_set, station, pointing_settings, beta_max_rad, origin, r, c, s, e))
    return passes


def _describe(context, element_set, station, settings, beta_max_rad, origin, rise, culm, set_, el_max):
    def at(offset):
        return origin + dt.timedelta(seconds=float(offset))

    beta_culm = _commanded_beta(context, station, settings, culm)[0]
    track_start = track_end = None
    if beta_culm <= beta_max_rad:
        f = lambda t: _commanded_beta(context, station, settings, t)  # noqa: E731
        # the window edges are the bracket ends inside the window (beta <= beta_max)
        track_start = float(_bisect(lambda t: -f(t), np.array([rise]), np.array([culm]), -beta_max_rad, "high")[0])
        track_end = float(_bisect(f, np.array([culm]), np.array([set_]), beta_max_rad, "low")[0])
    offsets = np.linspace(rise, set_, max(int((set_ - rise) / STATISTICS_STEP_S) + 1, 3))
    g = geometry(*context, offsets, min(STATISTICS_STEP_S, 1.0))
    p = pointing(g, station, settings.command, settings.refraction)
    culm_p = pointing(sample_geometry(*context, np.array([culm])), station, settings.command, settings.refraction)
    return Pass(
        satellite=element_set.name or f"#{element_set.catalog_number}",
        catalog_number=element_set.catalog_number,
        rise_utc=at(rise),
        culmination_utc=at(culm),
        set_utc=at(set_),
        max_elevation_deg=float(el_max),
        trackable_start_utc=None if track_start is None else at(track_start),
        trackable_end_utc=None if track_end is None else at(track_end),
        min_sun_separation_deg=float(np.degrees(p.sun_separation_rad.min())),
        sunlit_fraction=float(np.mean(p.sunlit)),
        station_sun_elevation_deg=float(culm_p.sun_elevation_deg[0]),
        tle_age_days=element_set.age_days(at(culm)),
    )
