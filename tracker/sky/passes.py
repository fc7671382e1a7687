"""Pass prediction: rise, culmination and set above the elevation mask, and the trackable window in
which the commanded boresight is within the hexapod's tilt limit.

Search as Skyfield's ``searchlib`` does it: sample on a grid, then refine brackets as arrays. Two
rules make a pass's numbers the same, to the bit, whatever window the search covered:

- **Fixed instants.** The grid is every ``SEARCH_STEP_S`` since the Unix epoch (UTC), not from the
  start of the search. Each local maximum of the samples takes its grid instant as the *anchor* of
  its pass, and every time of the pass (culmination, rise, set, trackable window, the statistics'
  samples) is an offset from that anchor: the Skyfield ``Time`` of anchor + offset
  (:func:`tracker.sky.orbit.times`) does not move with the start, nor does its rounding.
- **Fixed brackets.** Every bracket is made from grid instants, the refined maximum and the values
  there, and each is refined on its own to ``TIME_TOLERANCE_S`` (how many rounds it takes does not
  depend on the other brackets of the batch). Each round evaluates many times of all passes in one
  call (a call costs ~1 ms however few times it holds); a value does not depend on its batch.

Every maximum above the mask is one pass, and its rise and set are bracketed outwards from the
maximum itself: the rise between the last grid instant at or below the mask before the maximum and
the next grid instant, or the maximum when none lies between (a pass above the mask for less than
a step); the set likewise after it. So however briefly the satellite clears the mask, rise <=
culmination <= set. A pass under way at either edge of the window keeps its true rise or set: the
grid is extended beyond that edge until it is below the mask.

The elevation searched is :func:`tracker.sky.orbit.topocentric_enu_m`'s, computed by
:func:`search_elevation_deg` without the nutation series that cancels in it (5x cheaper at 30
times a call, 50x at hundreds); ``tests/test_pass_events.py`` checks the events against
brute-force sampling of the exact route.
"""

from dataclasses import dataclass
import datetime as dt
import math

import numpy as np

from tracker.exceptions import PassError
from tracker.sky.orbit import line_of_sight, sample_line_of_sight, times
from tracker.sky.pointing import pointing
from tracker.sky.station import itrs_from_geodetic_m
from tracker.timeutil import UNIX_EPOCH, iso_utc

SEARCH_STEP_S = 30  # whole seconds: grid instants are multiples of it since the Unix epoch
TIME_TOLERANCE_S = 1e-3
GRID_MARGIN_STEPS = 2  # grid instants beyond each edge of the window before extending
EXTENSION_STEPS = 50  # grid instants added at a time to an edge still above the mask
MAX_EXTENSION_S = 86400.0  # a satellite above the mask this long beyond an edge has no rise or set to find
STATISTICS_STEP_S = 1.0
STATISTICS_GEOMETRY_STEP_S = 5.0  # Skyfield step behind the 1 s statistics: ~1e-6 rad, ample for degrees


@dataclass(frozen=True)
class Pass:
    """One pass of a satellite over a station. Times are aware UTC datetimes."""

    satellite: str
    catalog_number: int | None  # None for an OEM whose OBJECT_ID is not a number
    rise_utc: dt.datetime
    culmination_utc: dt.datetime
    set_utc: dt.datetime
    max_elevation_deg: float
    trackable_start_utc: dt.datetime | None
    trackable_end_utc: dt.datetime | None
    min_sun_separation_deg: float  # commanded direction to the Sun, rise to set
    sunlit_fraction: float
    station_sun_elevation_deg: float
    tle_age_days: float  # the element set's age at culmination (an OEM: the time since its CREATION_DATE)
    min_range_km: float | None = None  # the range at culmination, the pass's closest (None: not described here)

    @property
    def duration_s(self):
        return (self.set_utc - self.rise_utc).total_seconds()

    @property
    def trackable(self):
        return self.trackable_start_utc is not None

    def record(self):
        """Return the pass as a JSON-able dict (times ISO 8601 UTC with ``Z``), as ``tracker passes --json`` lists it.

        ``min_sun_separation_deg`` is over the whole pass, rise to set (also under that longer name).
        """
        return {
            "satellite": self.satellite,
            "catalog_number": self.catalog_number,
            "rise_utc": iso_utc(self.rise_utc),
            "culmination_utc": iso_utc(self.culmination_utc),
            "set_utc": iso_utc(self.set_utc),
            "duration_s": round(self.duration_s, 3),
            "max_elevation_deg": round(self.max_elevation_deg, 4),
            "trackable_start_utc": iso_utc(self.trackable_start_utc),
            "trackable_end_utc": iso_utc(self.trackable_end_utc),
            "trackable_duration_s": (round((self.trackable_end_utc - self.trackable_start_utc).total_seconds(), 3)
                                     if self.trackable else 0.0),
            "min_sun_separation_deg": round(self.min_sun_separation_deg, 4),
            "min_sun_separation_rise_to_set_deg": round(self.min_sun_separation_deg, 4),
            "sunlit_fraction": round(self.sunlit_fraction, 4),
            "station_sun_elevation_deg": round(self.station_sun_elevation_deg, 4),
            "tle_age_days": round(self.tle_age_days, 4),
            "min_range_km": None if self.min_range_km is None else round(self.min_range_km, 3),
        }


def search_elevation_deg(observation, origin_utc, offset_s):
    """Return the geometric elevation in degrees at ``origin_utc`` + ``offset_s`` (the shape of ``offset_s``).

    The elevation of :func:`tracker.sky.orbit.topocentric_enu_m` (to ~1e-11 deg), cheaply. That
    route turns SGP4's TEME into the ITRS with Skyfield's ``R_itrs R_teme^T``, where ``R_itrs = W
    Rz(-GAST) N P B`` and ``R_teme = Rz(GMST82 - GAST) N P B``: the precession-nutation cancels
    (TEME's equinox is the mean one of GMST 1982) and ``W Rz(-GMST82)`` is left, polar motion ``W``
    included when the timescale has it. Evaluating that directly skips the nutation series, most of
    the exact route's cost (31 times: 7.8 -> 1.4 ms; 3000: 710 -> 12 ms, on the shared 2-core
    machine). Plain elementwise arithmetic: each value is the same whatever else the call holds.
    ``origin_utc`` as :func:`tracker.sky.orbit.times` takes it (datetime or POSIX seconds, broadcast
    against the offsets).

    A target without SGP4 (an ephemeris, :class:`tracker.sky.ephemeris.EphemerisTarget`) gives its own
    cheap Earth-fixed route, ``search_itrs_m``; a time it cannot serve (outside its useable spans) is
    -90 deg, below any mask.
    """
    from skyfield.sgp4lib import theta_GMST1982

    station = observation.station
    offset_s = np.asarray(offset_s, dtype=float)
    origin = origin_utc if isinstance(origin_utc, dt.datetime) else np.broadcast_to(origin_utc, offset_s.shape).ravel()
    t = times(observation.timescale, origin, offset_s.ravel())
    if not hasattr(observation.target, "teme_km"):
        xyz = list(observation.target.search_itrs_m(t).T)
    else:
        r, _ = observation.target.teme_km(t)
        theta, _ = theta_GMST1982(t.whole, t.ut1_fraction)
        c, s = np.cos(theta), np.sin(theta)
        xyz = [(c * r[:, 0] + s * r[:, 1]) * 1e3, (c * r[:, 1] - s * r[:, 0]) * 1e3, r[:, 2] * 1e3]
        if observation.timescale.polar_motion_table is not None:
            w = t.polar_motion_matrix()  # (3, 3, N), as Skyfield's itrs frame applies it
            xyz = [w[i, 0] * xyz[0] + w[i, 1] * xyz[1] + w[i, 2] * xyz[2] for i in range(3)]
    site = itrs_from_geodetic_m(station.latitude_deg, station.longitude_deg, station.height_m)
    d = [xyz[i] - site[i] for i in range(3)]
    m = station.enu_from_itrs()
    east, north, up = (m[i, 0] * d[0] + m[i, 1] * d[1] + m[i, 2] * d[2] for i in range(3))
    elevation = np.degrees(np.arctan2(up, np.hypot(east, north)))
    return np.where(np.isnan(elevation), -90.0, elevation).reshape(offset_s.shape)


def _commanded_tilt(observation, origin, settings, offsets):
    g = sample_line_of_sight(observation, origin, np.ravel(offsets))
    return pointing(g, observation.station, settings).tilt_rad.reshape(np.shape(offsets))


def _sections(low, high, points):
    """Return ``(M, points)`` times spread evenly over each bracket ``[low, high]`` (ends included)."""
    fraction = np.linspace(0.0, 1.0, points)
    return low[:, None] + (high - low)[:, None] * fraction[None, :]


def _refine_maxima(f, low, high, points=33):
    """Return ``(time, value)`` of the maximum of ``f`` in each bracket ``[low, high]`` (arrays).

    ``f(rows, t)`` gives the values at times ``t`` ``(len(rows), k)`` of the brackets ``rows``. Each
    round evaluates the ``points - 2`` interior times of every bracket not yet within
    ``TIME_TOLERANCE_S`` in one call and keeps the two sections around the largest: 16-fold a round,
    so a 60 s bracket is done in four. A bracket's rounds depend only on its own ends and values.
    The largest value seen is returned with its time.
    """
    a, b = np.array(low, dtype=float), np.array(high, dtype=float)
    best_t, best_v = (a + b) / 2.0, np.full(len(a), -np.inf)
    active = np.flatnonzero(b - a > TIME_TOLERANCE_S)
    while len(active):
        t = _sections(a[active], b[active], points)
        values = f(active, t[:, 1:-1])
        rows = np.arange(len(active))
        i = np.argmax(values, axis=1)
        better = values[rows, i] > best_v[active]
        best_t[active[better]] = t[rows, i + 1][better]
        best_v[active[better]] = values[rows, i][better]
        a[active], b[active] = t[rows, i], t[rows, i + 2]
        active = active[b[active] - a[active] > TIME_TOLERANCE_S]
    return best_t, best_v


def _bisect(predicate, low, high, low_state, points=33):
    """Return ``(low, high)``: each bracket narrowed to ``TIME_TOLERANCE_S`` about a change of ``predicate``.

    ``predicate(rows, t)`` gives booleans at times ``t`` ``(len(rows), k)`` of the brackets ``rows``;
    it is ``low_state`` at each bracket's low end and not at its high end. Each round evaluates the
    ``points - 2`` interior times of every bracket still wider than the tolerance and keeps the first
    section whose end has left ``low_state`` (32-fold a round). The returned ends keep their states.
    """
    a, b = np.array(low, dtype=float), np.array(high, dtype=float)
    low_state = np.asarray(low_state, dtype=bool)
    active = np.flatnonzero(b - a > TIME_TOLERANCE_S)
    while len(active):
        t = _sections(a[active], b[active], points)
        changed = predicate(active, t[:, 1:-1]) != low_state[active, None]
        first = np.where(changed.any(axis=1), np.argmax(changed, axis=1) + 1, points - 1)
        rows = np.arange(len(active))
        a[active], b[active] = t[rows, first - 1], t[rows, first]
        active = active[b[active] - a[active] > TIME_TOLERANCE_S]
    return a, b


def pass_events(elevation, start_s, end_s, mask_deg):
    """Return the passes of an elevation function over the grid that covers ``[start_s, end_s]``.

    ``elevation(anchor_s, offset_s)`` gives degrees at the POSIX instants ``anchor_s`` (integers) +
    ``offset_s`` (seconds), elementwise, arrays of one shape; ``start_s``, ``end_s`` are POSIX
    seconds. Returns ``(anchor_s, rise_s, culmination_s, set_s, max_elevation_deg)``, arrays of one
    entry per pass found, the times offsets from ``anchor_s``, in time order; every pass whose time
    above the mask overlaps the window is among them (with some just outside it). Raises
    :class:`PassError` when the elevation stays above the mask ``MAX_EXTENSION_S`` beyond an edge.
    """
    step = SEARCH_STEP_S
    end_s = max(end_s, start_s)
    k = np.arange(math.floor(start_s / step) - GRID_MARGIN_STEPS, math.ceil(end_s / step) + GRID_MARGIN_STEPS + 1)
    el = elevation(k * step, np.zeros(len(k)))
    added = {"before": 0, "after": 0}  # grid instants added beyond each edge

    def extend(side):
        if added[side] * step >= MAX_EXTENSION_S:
            edge = start_s if side == "before" else end_s
            raise PassError(f"above the {mask_deg:g} deg mask all of the {MAX_EXTENSION_S / 86400:g} day(s) {side} "
                            f"{iso_utc(UNIX_EPOCH + dt.timedelta(seconds=edge))}: no rise or set to find (not a low "
                            "orbit?)")
        added[side] += EXTENSION_STEPS
        return (np.arange(k[0] - EXTENSION_STEPS, k[0]) if side == "before"
                else np.arange(k[-1] + 1, k[-1] + 1 + EXTENSION_STEPS))

    while el[0] > mask_deg or el[-1] > mask_deg:
        if el[0] > mask_deg:
            more = extend("before")
            k, el = np.concatenate([more, k]), np.concatenate([elevation(more * step, np.zeros(len(more))), el])
        if el[-1] > mask_deg:
            more = extend("after")
            k, el = np.concatenate([k, more]), np.concatenate([el, elevation(more * step, np.zeros(len(more)))])
    n = len(k)
    interior = np.arange(1, n - 1)
    peaks = interior[(el[interior] >= el[interior - 1]) & (el[interior] > el[interior + 1])]
    empty = np.zeros(0)
    if len(peaks) == 0:
        return np.zeros(0, dtype=np.int64), empty, empty, empty, empty
    peak_anchors = k[peaks] * step  # each maximum's times are offsets from its grid instant

    def at_peaks(rows, t):
        return elevation(np.broadcast_to(peak_anchors[rows][:, None], t.shape), t)

    culmination, el_max = _refine_maxima(at_peaks, np.full(len(peaks), -float(step)), np.full(len(peaks), float(step)))
    keep = el_max > mask_deg
    peaks, anchors, culmination, el_max = peaks[keep], peak_anchors[keep], culmination[keep], el_max[keep]
    # outwards from each maximum: the nearest grid instant at or below the mask on each side
    below = el <= mask_deg  # true at both ends of the grid
    index = np.arange(n)
    last_below = np.maximum.accumulate(np.where(below, index, 0))
    next_below = np.minimum.accumulate(np.where(below, index, n - 1)[::-1])[::-1]
    before = np.clip(peaks + np.ceil(culmination / step).astype(int) - 1, 0, n - 1)  # last instant before the max
    after = np.clip(peaks + np.floor(culmination / step).astype(int) + 1, 0, n - 1)  # first instant after it
    rise_j, set_j = last_below[before], next_below[after]
    rise_lo = (rise_j - peaks) * float(step)
    rise_hi = np.where(rise_j < before, (rise_j + 1 - peaks) * float(step), culmination)
    set_hi = (set_j - peaks) * float(step)
    set_lo = np.where(set_j > after, (set_j - 1 - peaks) * float(step), culmination)
    # maxima with the same crossings on the grid (a dip that stays above the mask) are one pass
    order = np.lexsort((-el_max, set_j, rise_j))
    first = np.ones(len(order), dtype=bool)
    first[1:] = (np.diff(rise_j[order]) != 0) | (np.diff(set_j[order]) != 0)
    one = np.sort(order[first])
    anchors, culmination, el_max = anchors[one], culmination[one], el_max[one]
    m = len(one)
    both = np.concatenate([anchors, anchors])

    def above(rows, t):
        return elevation(np.broadcast_to(both[rows][:, None], t.shape), t) > mask_deg

    lo, hi = _bisect(above, np.concatenate([rise_lo[one], set_lo[one]]), np.concatenate([rise_hi[one], set_hi[one]]),
                     np.arange(2 * m) >= m)
    middle = (lo + hi) / 2.0
    return anchors, middle[:m], culmination, middle[m:], el_max


def _events(observation, start_utc, end_utc, mask_deg, skipped=None):
    """Return ``(anchor_utc, rise_s, culmination_s, set_s, max_elevation_deg)`` of each pass overlapping the window.

    A target that serves only some times (an ephemeris: ``covers(rise, set)``) keeps only the passes it
    covers; the others go to ``skipped`` (a list, when given) as ``(rise_utc, set_utc, max_elevation_deg)``.
    """
    covers = getattr(observation.target, "covers", None)

    def elevation(anchor_s, offset_s):
        return search_elevation_deg(observation, anchor_s, offset_s)

    start_s, end_s = ((when - UNIX_EPOCH).total_seconds() for when in (start_utc, end_utc))
    try:
        found = pass_events(elevation, start_s, end_s, mask_deg)
    except PassError as exc:
        raise PassError(f"{observation.target.name}: {exc}") from None
    events = []
    for anchor_s, rise, culm, set_, el_max in zip(*found):
        anchor = UNIX_EPOCH + dt.timedelta(seconds=int(anchor_s))
        rise_utc, set_utc = anchor + dt.timedelta(seconds=float(rise)), anchor + dt.timedelta(seconds=float(set_))
        if set_utc > start_utc and rise_utc < end_utc:
            if covers is not None and not covers(rise_utc, set_utc):
                if skipped is not None:
                    skipped.append((rise_utc, set_utc, float(el_max)))
                continue
            events.append((rise_utc, (anchor, float(rise), float(culm), float(set_), float(el_max))))
    return [event for _, event in sorted(events, key=lambda e: e[0])]


def find_passes(observation, start_utc, end_utc, pointing_settings, beta_max_rad, mask_deg=None, skipped=None):
    """Return the passes whose time above the mask overlaps ``[start_utc, end_utc)``, in time order.

    ``mask_deg`` defaults to the station's elevation mask. A pass under way at ``start_utc`` is
    included with its true rise time (before the start), one under way at ``end_utc`` with its true
    set. A pass's numbers do not depend on the window (see the module docstring). ``skipped``: see
    :func:`_events` (passes an ephemeris does not cover).
    """
    return [describe_pass(observation, pointing_settings, beta_max_rad, event)
            for event in pass_events_between(observation, start_utc, end_utc, mask_deg, skipped)]


def pass_events_between(observation, start_utc, end_utc, mask_deg=None, skipped=None):
    """Return the events of the passes :func:`find_passes` finds, in its order, before their description:
    each ``(anchor_utc, rise_s, culmination_s, set_s, max_elevation_deg)`` (offsets from the anchor).
    :func:`describe_pass` makes one a :class:`Pass` (its line of sight, tilt and trackable window, 40 ms
    of a plan's pass search each: ``tracker plan --pass N`` describes pass N alone)."""
    mask = observation.station.elevation_mask_deg if mask_deg is None else float(mask_deg)
    return _events(observation, start_utc, end_utc, mask, skipped)


def event_times(event):
    """Return ``(rise_utc, culmination_utc, set_utc)`` of an event of :func:`pass_events_between`: those of its
    :class:`Pass`."""
    anchor, rise, culm, set_, _ = event
    return tuple(anchor + dt.timedelta(seconds=float(offset)) for offset in (rise, culm, set_))


def describe_pass(observation, pointing_settings, beta_max_rad, event):
    """Return the :class:`Pass` of an event of :func:`pass_events_between`."""
    return _describe(observation, pointing_settings, beta_max_rad, *event)


def first_trackable_pass(observation, start_utc, end_utc, pointing_settings, beta_max_rad, skipped=None):
    """Return the first pass whose trackable window ends after ``start_utc``, searching day by day up to
    ``end_utc`` (a pass under way at the start counts); None when there is none. ``skipped``: see
    :func:`_events`."""
    mask = observation.station.elevation_mask_deg
    window_start = start_utc
    while window_start < end_utc:
        window_end = min(window_start + dt.timedelta(days=1), end_utc)
        for event in _events(observation, window_start, window_end, mask, skipped):
            candidate = _describe(observation, pointing_settings, beta_max_rad, *event, only_trackable=True)
            if candidate is not None and candidate.trackable_end_utc > start_utc:
                return candidate
        window_start = window_end
    return None


def _describe(observation, settings, beta_max_rad, anchor, rise, culm, set_, el_max, only_trackable=False):
    """Return the :class:`Pass` of an event (offsets in seconds from ``anchor``); None when ``only_trackable``
    and it is not."""
    def at(offset):
        return anchor + dt.timedelta(seconds=float(offset))

    station, element_set = observation.station, observation.target.element_set
    ends = pointing(sample_line_of_sight(observation, anchor, np.array([culm, rise, set_])), station, settings)
    trackable = ends.tilt_rad[0] <= beta_max_rad
    if only_trackable and not trackable:
        return None
    offsets = np.linspace(rise, set_, max(int((set_ - rise) / STATISTICS_STEP_S) + 1, 3))
    p = pointing(line_of_sight(observation, anchor, offsets, STATISTICS_GEOMETRY_STEP_S), station, settings)
    track_start = track_end = None
    if trackable:
        track_start, track_end = _workspace_window(observation, settings, beta_max_rad, anchor, (culm, rise, set_),
                                                   ends.tilt_rad, offsets, p.tilt_rad)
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
        station_sun_elevation_deg=float(ends.sun_elevation_deg[0]),
        tle_age_days=element_set.age_days(at(culm)),
        min_range_km=float(ends.range_m[0]) / 1e3,
    )


def _workspace_window(observation, settings, beta_max_rad, anchor, events, tilt, offsets, sampled_tilt):
    """Return ``(start, end)``: offsets of the stretch about the culmination with the tilt <= ``beta_max_rad``.

    ``events`` = (culmination, rise, set) and ``tilt`` the exact tilt there (inside at the culmination).
    An edge is the rise or set when the satellite is inside there; otherwise it is bracketed by the
    interpolated ``sampled_tilt`` at ``offsets`` (the statistics' 1 s samples), the bracket checked
    with the exact tilt (else rise-culmination or culmination-set), and refined; it is the bracket end
    inside the window. Each depends only on the pass's events.
    """
    culm, rise, set_ = events
    inside = sampled_tilt <= beta_max_rad
    edges = {"start": rise, "end": set_}
    rows = []  # (name, guess low, guess high, fallback low, fallback high, low inside)
    if tilt[1] > beta_max_rad:
        outside = np.flatnonzero(~inside & (offsets < culm))
        k = outside[-1] if len(outside) else None
        guess = (rise, culm) if k is None else (offsets[k], min(offsets[k + 1], culm))
        rows.append(("start", *guess, rise, culm, False))
    if tilt[2] > beta_max_rad:
        outside = np.flatnonzero(~inside & (offsets > culm))
        k = outside[0] if len(outside) else None
        guess = (culm, set_) if k is None else (max(offsets[k - 1], culm), offsets[k])
        rows.append(("end", *guess, culm, set_, True))
    if not rows:
        return rise, set_
    low_state = np.array([r[5] for r in rows])
    guesses = np.array([[r[1], r[2]] for r in rows])
    checked = _commanded_tilt(observation, anchor, settings, guesses) <= beta_max_rad
    good = (checked[:, 0] == low_state) & (checked[:, 1] != low_state)
    low = np.where(good, guesses[:, 0], [r[3] for r in rows])
    high = np.where(good, guesses[:, 1], [r[4] for r in rows])

    def within(_, t):
        return _commanded_tilt(observation, anchor, settings, t) <= beta_max_rad

    lo, hi = _bisect(within, low, high, low_state)
    for i, r in enumerate(rows):
        edges[r[0]] = hi[i] if r[0] == "start" else lo[i]
    return edges["start"], edges["end"]
