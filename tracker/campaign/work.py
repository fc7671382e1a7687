"""The tasks a campaign's engine runs, and what a worker keeps between them.

Two kinds of task, each a plain function of ``(context, task)`` so that any engine can run it
(:mod:`tracker.campaign.engine`): :func:`run_chunk` — the passes of one satellite over one station in
one day of the campaign, each judged (:mod:`tracker.campaign.judge`); :func:`run_plan` — the full plan
of one scheduled pass, written as ``tracker plan`` writes it. The :class:`Context` travels once to each
worker; the Earth orientation, the ephemeris and the observations built from it are kept there,
between tasks, in :data:`_STATE`.

A chunk keeps the passes that rise in its day (the first day also those under way at the start), so
the chunks of a satellite and a station hold each pass of ``tracker passes`` over the campaign's
window once, with the same numbers (a pass's events do not depend on the window searched:
:mod:`tracker.sky.passes`).
"""

from dataclasses import dataclass
import datetime as dt
import math

from tracker.timeutil import UNIX_EPOCH, datetime_from_ns, utc_ns

DAY_NS = 86_400_000_000_000


@dataclass(frozen=True)
class Context:
    """What every task of a campaign reads, built once by the command line (picklable)."""

    digest: str  # of every input (tracker.campaign.store): what the worker caches are keyed by
    start_ns: int
    end_ns: int
    satellites: tuple  # tracker.campaign.catalogue.Satellite
    stations: tuple  # tracker.campaign.stations.StationSetup
    constraints: object  # tracker.campaign.judge.Constraints
    closures: tuple  # tracker.campaign.closures.Closure
    orbit_models: dict  # (station, satellite) -> (model, source phrase with an {age} field); an OEM: computed here


@dataclass(frozen=True, order=True)
class Chunk:
    """One task: satellite ``satellite`` over station ``station`` on day ``day`` (0-based) of the campaign."""

    station: int
    day: int
    satellite: int

    @property
    def key(self):
        return f"{self.station}/{self.day}/{self.satellite}"


def days(context):
    """The number of days (chunks per satellite and station) of the campaign; the last may be partial."""
    return math.ceil((context.end_ns - context.start_ns) / DAY_NS)


def chunks(context):
    """Yield every :class:`Chunk` of the campaign, in the order of the outputs (station, day, satellite)."""
    for s in range(len(context.stations)):
        for d in range(days(context)):
            for k in range(len(context.satellites)):
                yield Chunk(s, d, k)


_STATE = {"digest": None, "earth": {}, "ephemeris": None, "observations": {}, "models": {}}


def _observation(context, station, satellite):
    """The :class:`~tracker.sky.orbit.Observation` of a satellite from a station, built once per worker."""
    from tracker.sky.earth import earth_orientation, load_ephemeris
    from tracker.sky.ephemeris import EphemerisTarget
    from tracker.sky.orbit import Observation, Target

    if _STATE["digest"] != context.digest:
        _STATE.update(digest=context.digest, earth={}, observations={}, models={})
    key = (station, satellite)
    if key not in _STATE["observations"]:
        setup, source = context.stations[station], context.satellites[satellite].source
        if setup.earth not in _STATE["earth"]:
            _STATE["earth"][setup.earth] = earth_orientation(setup.earth)
        if _STATE["ephemeris"] is None:
            _STATE["ephemeris"] = load_ephemeris()
        earth = _STATE["earth"][setup.earth]
        target = (EphemerisTarget if source.kind == "OEM" else Target)(source, earth.timescale)
        _STATE["observations"][key] = Observation(target, setup.station, earth, _STATE["ephemeris"])
    return _STATE["observations"][key]


def orbit_model(context, station, satellite):
    """Return ``(model, source phrase)`` of the pointing budget's orbit term, as ``tracker plan`` takes it
    (:func:`tracker.cli.plan.orbit_uncertainty`): given by the context, or an OEM's own
    (:func:`tracker.sky.ephemeris.orbit_term`)."""
    from tracker.sky.ephemeris import orbit_term

    key = (station, satellite)
    if key in context.orbit_models:
        return context.orbit_models[key]
    if key not in _STATE["models"]:
        observation = _observation(context, station, satellite)
        _STATE["models"][key] = orbit_term(observation.target.element_set,
                                           context.stations[station].ephemeris_sigma_m, observation.timescale)
    return _STATE["models"][key]


def _us(when):
    return None if when is None else utc_ns(when) // 1000


def _when(us):
    return None if us is None else UNIX_EPOCH + dt.timedelta(microseconds=us)


def pass_record(p):
    """Return a :class:`~tracker.sky.passes.Pass` as JSON-able values that give it back exactly (:func:`pass_of`)."""
    return [p.satellite, p.catalog_number, _us(p.rise_utc), _us(p.culmination_utc), _us(p.set_utc),
            p.max_elevation_deg, _us(p.trackable_start_utc), _us(p.trackable_end_utc), p.min_sun_separation_deg,
            p.sunlit_fraction, p.station_sun_elevation_deg, p.tle_age_days, p.min_range_km]


def pass_of(record):
    """Return the :class:`~tracker.sky.passes.Pass` of a :func:`pass_record` (floats survive JSON to the bit)."""
    from tracker.sky.passes import Pass

    (satellite, number, rise, culmination, set_, max_elevation, start, end, sun, sunlit, sun_elevation,
     age, *closest) = record  # a record of before min_range_km has none
    return Pass(satellite, number, _when(rise), _when(culmination), _when(set_), max_elevation, _when(start),
                _when(end), sun, sunlit, sun_elevation, age, *closest)


def _finite(value, digits):
    return round(value, digits) if value is not None and math.isfinite(value) else None


def row_of(verdict, satellite, setup):
    """Return the JSON-able record of a judged pass: ``{"row": the schedule's columns, "pass": pass_record,
    "window": [start_ns, end_ns] or None (cut by a constraint), "busy" and "track": [start_ns, end_ns] or None,
    "tracked_s": s, "ok": bool}``."""
    from tracker.campaign.judge import verdict_times

    p = verdict.pass_
    budget = verdict.budget or {}
    row = {"satellite": p.satellite, "catalog_number": p.catalog_number, "station": setup.name}
    row.update({k: v for k, v in verdict_times(verdict).items() if k in ("rise_utc", "culmination_utc", "set_utc")})
    row["max_elevation_deg"] = round(p.max_elevation_deg, 4)
    row.update({k: v for k, v in verdict_times(verdict).items() if k not in row})
    row.update({
        "approach_s": _finite(verdict.approach_s, 3), "return_s": _finite(verdict.return_s, 3),
        "tracked_s": round(verdict.tracked_s, 3) if verdict.ok else 0.0,
        "judged": verdict.kind, "reason": verdict.reason, "notes": list(verdict.notes),
        "tle_age_days": round(p.tle_age_days, 4), "min_sun_separation_deg": round(p.min_sun_separation_deg, 4),
        "sun_elevation_max_deg": _finite(verdict.sun_elevation_max_deg, 4),
        "moon_separation_min_deg": _finite(verdict.moon_separation_min_deg, 4),
        "budget_total_worst_urad": _finite(budget.get("total_worst_urad"), 1),
        "budget_urad": _finite(budget.get("budget_urad"), 1), "budget_fits": budget.get("fits"),
        "budget_deciding_term": budget.get("deciding_term"),
    })
    busy = [verdict.busy_start_ns, verdict.busy_end_ns] if verdict.busy_start_ns is not None else None
    track = [verdict.track_start_ns, verdict.track_end_ns] if verdict.track_start_ns is not None else None
    return {"row": row, "pass": pass_record(p), "window": list(verdict.window) if verdict.window else None,
            "busy": busy, "track": track, "tracked_s": verdict.tracked_s if verdict.ok else 0.0, "ok": verdict.ok}


def run_chunk(context, chunk):
    """Return ``{"key": chunk.key, "rows": [row_of(...), ...], "cpu_s": ...}``: the judged passes of one
    :class:`Chunk`, in rise order, and the CPU time the worker spent on it (the first chunk of a worker also
    builds its Earth orientation and ephemeris)."""
    import time

    from tracker.campaign.judge import judge_pass
    from tracker.sky.passes import find_passes

    started = time.process_time()
    setup = context.stations[chunk.station]
    observation = _observation(context, chunk.station, chunk.satellite)
    day_start = context.start_ns + chunk.day * DAY_NS
    day_end = min(day_start + DAY_NS, context.end_ns)
    found = find_passes(observation, datetime_from_ns(day_start), datetime_from_ns(day_end), setup.pointing,
                        setup.hexapod.limits.beta_max_rad)
    closures = [c for c in context.closures if c.applies(chunk.satellite, chunk.station)]
    model, _ = orbit_model(context, chunk.station, chunk.satellite)
    rows = []
    for p in found:
        rise = utc_ns(p.rise_utc)
        if rise >= day_end or (rise < day_start and chunk.day > 0):
            continue  # another chunk's pass
        verdict = judge_pass(observation, p, setup, context.constraints, closures, model)
        rows.append(row_of(verdict, context.satellites[chunk.satellite], setup))
    return {"key": chunk.key, "rows": rows, "cpu_s": round(time.process_time() - started, 4)}


@dataclass(frozen=True)
class PlanJob:
    """One full plan to write: the pass (:func:`pass_record`), its tracked window, where the file goes."""

    station: int
    satellite: int
    pass_record: tuple
    window: tuple | None  # (start_ns, end_ns) of the samples tracked when the constraints cut the window
    notes: tuple
    path: str

    @property
    def key(self):
        return self.path


def run_plan(context, job):
    """Write the plan of a scheduled pass as ``tracker plan`` writes it (:func:`tracker.cli.plan.make_plan`:
    the same plan, summary and recording inputs); return ``{"key", "path", "bytes", "violations"}``."""
    import os

    from tracker.campaign.judge import Verdict
    from tracker.plan.summary import summarize
    from tracker.plan.trajectory import plan_pass
    from tracker.record.writer import RecordingInputs, write_plan
    from tracker.sky.elements import check_age

    setup = context.stations[job.station]
    observation = _observation(context, job.station, job.satellite)
    source = observation.target.element_set
    found = pass_of(job.pass_record)
    planned = Verdict(pass_=found, ok=True, reason=None, window=job.window).planned_pass()
    model, phrase = orbit_model(context, job.station, job.satellite)
    age = source.age_days(found.culmination_utc)
    phrase = phrase.format(age=f"{abs(age):.2f} days {'old' if age >= 0 else 'ahead'}")
    warning = None if source.kind == "OEM" else check_age(source, found.culmination_utc, setup.orbit, True)
    notes = ([warning] if warning else []) + list(job.notes)
    plan = plan_pass(observation, planned, setup.hexapod, setup.pointing, setup.plan, orbit_model=model,
                     orbit_source=phrase, acquisition=setup.acquisition)
    summary = summarize(plan, setup.hexapod, setup.station, source, notes, earth=observation.earth)
    inputs = RecordingInputs(hexapod=setup.hexapod, station=setup.station, plan_settings=setup.plan,
                             pointing_settings=setup.pointing, element_set=source,
                             earth_source=observation.earth.source, config_toml=setup.config_toml,
                             config_source=setup.config_source)
    os.makedirs(os.path.dirname(job.path), exist_ok=True)
    write_plan(plan, inputs, summary, job.path)
    return {"key": job.key, "path": job.path, "bytes": os.path.getsize(job.path),
            "violations": summary["violation_count"]}
