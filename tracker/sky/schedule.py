"""Which pass to plan, and from when: the policy behind the defaults of ``tracker plan`` and ``tracker passes``.

- With ``--start``, the search starts there.
- Otherwise it starts now, as long as now is within the element set's validity (``max_age_days``).
- When now is beyond it: for the **shipped synthetic sample** only, the search starts at the sample's
  epoch (so that the defaults work on any date) and a note says so; for any other element set it is an
  error that names the epoch and its age and suggests ``--start`` or a fresh element set, unless
  ``allow_stale``, which keeps the fall-back to the epoch.

An ephemeris (a CCSDS OEM, :mod:`tracker.sky.ephemeris`) has no age to check: its validity is its
useable span. Without ``--start`` the search starts now when now is within it, at its start when now is
before it, and is an error after it (unless ``allow_stale``: its start). Windows are cut to the span (a
window outside it is an error naming both), the first trackable pass is searched to its end, and a pass
it does not wholly cover is left out with a note.
"""

import datetime as dt

from tracker.exceptions import ConfigError, ElementsError, PassError
from tracker.sky.earth import check_coverage, coverage_note
from tracker.sky.elements import check_age, label
from tracker.sky.ephemeris import skipped_note, start_of_search, window_end
from tracker.sky.passes import describe_pass, event_times, first_trackable_pass, pass_events_between

MAX_WINDOW_DAYS = 31.0


def _iso(when):
    return f"{when:%Y-%m-%dT%H:%M:%SZ}"


def search_start(element_set, requested_utc, now_utc, settings, allow_stale):
    """Return ``(start_utc, notes)``: where the search begins (see the module docstring)."""
    if requested_utc is not None:
        return requested_utc, []
    if element_set.kind == "OEM":
        return start_of_search(element_set, now_utc, allow_stale)
    age = element_set.age_days(now_utc)
    if abs(age) <= settings.max_age_days:
        return now_utc, []
    note = (f"start: the epoch of {label(element_set)} ({_iso(element_set.epoch_utc)}), since now is "
            f"{abs(age):.1f} days from it, beyond its {settings.max_age_days:g}-day validity (give --start to choose)")
    if element_set.sample:
        return element_set.epoch_utc, [note.replace("start: the epoch of", "start: the epoch of the shipped sample")]
    if allow_stale:
        return element_set.epoch_utc, [note]
    raise ElementsError(
        f"{element_set.source}:{element_set.line}: element set of {label(element_set)} (epoch "
        f"{_iso(element_set.epoch_utc)}) is {abs(age):.1f} days {'old' if age > 0 else 'ahead'} now, beyond its "
        f"{settings.max_age_days:g}-day validity: get a fresh element set, give --start for a pass within its "
        "validity, or pass --allow-stale to plan from its epoch")


def check_window(days):
    """Raise :class:`ConfigError` unless ``days`` is a usable search window."""
    if not 0.0 < days <= MAX_WINDOW_DAYS:
        raise ConfigError(f"--days: must be within (0, {MAX_WINDOW_DAYS:g}], got {days:g}")


def list_passes(observation, start_utc, days, orbit_settings, pointing_settings, beta_max_rad, allow_stale,
                mask_deg=None, earth_settings=None, number=None):
    """Return ``(passes, notes)`` over ``[start, start + days)``, with the element set's age checked per pass.

    ``number``: return ``(count, pass)`` instead, the number of passes and pass ``number`` of them (1 for the
    first; None when there are fewer), after the same checks of every pass, describing that pass alone.

    The window's ends must be within the element set's validity (unless ``allow_stale``); each pass
    further than ``warn_age_days`` from the epoch gets a note with its own age. Earth orientation: the
    window must start within the table, each pass's UT1 1-sigma must be within
    ``earth_settings.max_ut1_uncertainty_s`` (unless ``allow_stale``), and one note tells how the last
    pass's Earth orientation is known when it is not measured.
    """
    check_window(days)
    end_utc = start_utc + dt.timedelta(days=days)
    element_set = observation.target.element_set
    ephemeris = element_set.kind == "OEM"
    notes = []
    if ephemeris:  # no age: the window is cut to the useable span
        start_utc, end_utc, notes = element_set.clip(start_utc, end_utc)
    else:
        for edge, what in ((start_utc, "the start of the window"), (end_utc, "the end of the window")):
            check_age(element_set, edge, orbit_settings, allow_stale, what)
    check_coverage(observation.earth, start_utc, start_utc, what="the start of the window")
    skipped = []
    events = pass_events_between(observation, start_utc, end_utc, mask_deg, skipped)
    notes += [skipped_note(element_set, *s) for s in dict.fromkeys(skipped)]
    times = [event_times(event) for event in events]  # (rise, culmination, set) of each pass
    for _, culmination_utc, _ in times:
        warning = None if ephemeris else check_age(element_set, culmination_utc, orbit_settings, True,
                                                   f"its pass culminating {_iso(culmination_utc)}")
        if warning:
            notes.append(warning)
    coverages = [check_coverage(observation.earth, rise_utc, set_utc, earth_settings, allow_stale,
                                f"its pass culminating {_iso(culmination_utc)}")
                 for rise_utc, culmination_utc, set_utc in times]
    if number is not None:  # pass `number` alone is described
        return len(events), (describe_pass(observation, pointing_settings, beta_max_rad, events[number - 1])
                             if number <= len(events) else None)
    passes = [describe_pass(observation, pointing_settings, beta_max_rad, event) for event in events]
    if coverages:
        _, note = coverage_note(coverages[-1], observation.earth, range_m=passes[-1].min_range_km * 1e3)
        if note:
            notes.append(note.replace("the pass is", f"the last pass ({_iso(times[-1][1])}) is", 1))
    return passes, notes


def choose_pass(observation, start_utc, start_given, pass_number, days, orbit_settings, pointing_settings,
                beta_max_rad, allow_stale, earth_settings=None):
    """Return ``(pass, search_notes, pass_notes)``: pass ``pass_number`` of the window, or the first trackable
    pass from the start.

    The first trackable pass is searched to the end of the element set's validity. For the shipped
    sample with no start given, when no trackable pass is left in its validity, the search starts
    again from its epoch (the defaults work on any date). The chosen pass's Earth orientation is
    checked (:func:`~tracker.sky.earth.check_coverage`); the plan's summary says how it is known.
    ``search_notes`` say how the search went (they depend on when it ran); ``pass_notes`` are about the
    pass itself (the element set's age at it), the same whenever it is planned.
    """
    element_set = observation.target.element_set
    notes = []
    if pass_number is not None:
        if pass_number < 1:
            raise ConfigError(f"--pass: must be >= 1, got {pass_number}")
        count, chosen = list_passes(observation, start_utc, days, orbit_settings, pointing_settings, beta_max_rad,
                                    allow_stale, earth_settings=earth_settings, number=pass_number)
        if chosen is None:
            raise PassError(f"no pass {pass_number}: {count} pass(es) from {_iso(start_utc)} in {days:g} day(s) "
                            "(see tracker passes)")
    elif element_set.kind == "OEM":
        chosen = _first_ephemeris_pass(observation, start_utc, pointing_settings, beta_max_rad, notes)
    else:
        check_age(element_set, start_utc, orbit_settings, allow_stale, "the start of the search")
        validity_end = element_set.epoch_utc + dt.timedelta(days=orbit_settings.max_age_days)
        if allow_stale:
            validity_end = max(validity_end, start_utc + dt.timedelta(days=orbit_settings.max_age_days))
        check_coverage(observation.earth, start_utc, start_utc, what="the start of the search")
        chosen = first_trackable_pass(observation, start_utc, validity_end, pointing_settings, beta_max_rad)
        if chosen is None and not start_given and element_set.sample and start_utc != element_set.epoch_utc:
            notes.append(f"no trackable pass from now to the end of the shipped sample's validity "
                         f"({_iso(validity_end)}); planning from its epoch {_iso(element_set.epoch_utc)} "
                         "(give --start to choose)")
            start_utc = element_set.epoch_utc
            chosen = first_trackable_pass(observation, start_utc, validity_end, pointing_settings, beta_max_rad)
        if chosen is None:
            raise PassError(f"no pass of {label(element_set)} enters the workspace between {_iso(start_utc)} and the "
                            f"end of the element set's validity {_iso(validity_end)}")
    check_coverage(observation.earth, chosen.rise_utc, chosen.set_utc, earth_settings, allow_stale)
    warning = None if element_set.kind == "OEM" else check_age(element_set, chosen.culmination_utc, orbit_settings,
                                                                 True)
    return chosen, notes, [warning] if warning else []


def _first_ephemeris_pass(observation, start_utc, pointing_settings, beta_max_rad, notes):
    """The first trackable pass of an ephemeris from ``start_utc`` to the end of its useable span."""
    source = observation.target.element_set
    end_utc = window_end(source)
    if start_utc >= end_utc:
        raise source.window_error(start_utc, None, "the start of the search")
    start_utc, end_utc, cut = source.clip(start_utc, end_utc, "the search")
    notes += cut
    check_coverage(observation.earth, start_utc, start_utc, what="the start of the search")
    skipped = []
    chosen = first_trackable_pass(observation, start_utc, end_utc, pointing_settings, beta_max_rad, skipped)
    skipped = list(dict.fromkeys(skipped))  # a pass across two days of the search is met twice
    notes += [skipped_note(source, *s) for s in skipped if chosen is None or s[0] < chosen.rise_utc]
    if chosen is None:
        left_out = (f"; {len(skipped)} pass(es) in it left out, not wholly covered (the first rising "
                    f"{_iso(skipped[0][0])})" if skipped else "")
        raise PassError(f"no pass of {label(source)} enters the workspace between {_iso(start_utc)} and the end of "
                        f"the ephemeris's useable span {_iso(end_utc)}{left_out}")
    return chosen
