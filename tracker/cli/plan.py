"""``tracker plan``: the main job. One pass -> the leg trajectory with its envelopes and limit checks -> MCAP."""

import argparse
from dataclasses import dataclass
import os

from tracker.cli import common
from tracker.cli.common import (
    Progress,
    add_common,
    add_sky_options,
    check_outputs,
    chosen_sets,
    element_sets,
    load,
    observations,
    requested_start,
    warn,
    with_station,
)
from tracker.exceptions import ConfigError, SettingError


def add_parser(verbs):
    plan = verbs.add_parser("plan", help="plan one pass: leg trajectory with error envelopes -> MCAP",
                            description="Plan a pass: the commanded leg trajectory from rise to set (park, "
                            "approach, track, return), with error envelopes and limit checks, written to an MCAP file.")
    add_plan_options(plan)
    plan.add_argument("--out", metavar="FILE", default="pass.mcap", help="MCAP file to write (default pass.mcap); "
                      "a recording of another pass or of a live run there is refused unless --overwrite")
    plan.add_argument("--overwrite", action="store_true",
                      help="replace --out whatever it holds (a plan of the same pass is replaced without it)")
    plan.add_argument("--strict", action="store_true", help="exit with status 1 when any limit is violated")
    plan.add_argument("--strict-budget", action="store_true",
                      help="as --strict, and exit with status 1 too when the pointing budget's worst-case total "
                      "leaves the eq. (23) budget")
    plan.add_argument("--plain-writer", action="store_true", help=argparse.SUPPRESS)  # reference path, benchmarks
    plan.add_argument("--no-interpolation", action="store_true", help=argparse.SUPPRESS)
    plan.set_defaults(run=run)


def add_plan_options(parser):
    """Add the options that say which pass to plan and how (shared with ``tracker track``)."""
    add_common(parser)
    add_sky_options(parser)
    parser.add_argument("--pass", dest="pass_number", metavar="N", type=int,
                        help="plan pass N of 'tracker passes' (same --start and --days) instead of the first "
                        "trackable one after --start")
    parser.add_argument("--days", metavar="N", type=float, default=1.0, help="window for --pass (default 1)")
    parser.add_argument("--rate", metavar="HZ", type=float, help="trajectory samples per second (default plan.rate_hz)")
    parser.add_argument("--encoding", choices=["json", "protobuf"],
                        help="message encoding of the recording: json (jsonschema) or protobuf (Foxglove's and "
                        "tracker's own protobuf schemas); default plan.encoding (json)")
    parser.add_argument("--acquire", action=argparse.BooleanOptionalAction, default=None,
                        help="start tracking with an acquire phase: a scan of the orbit's uncertainty region "
                        "(default: acquisition.enabled)")
    parser.add_argument("--orbit-uncertainty", choices=["model", "history"],
                        help="the orbit term of the pointing budget: the [orbit_uncertainty] model, or a fit of the "
                        "element file's own history of the satellite (at least 3 epochs); default: "
                        "orbit_uncertainty.source")


def configured(args):
    """Return the configuration with every command-line override of ``tracker plan`` applied."""
    from dataclasses import replace

    config = with_station(args, load(args))
    if args.rate is not None:
        try:
            settings = replace(config.plan, rate_hz=args.rate)
        except SettingError as exc:
            raise ConfigError(f"--rate: {exc.rule}") from None
        config = config.overridden(f"--rate {args.rate:g}", plan=settings)
    if getattr(args, "encoding", None) is not None:
        from tracker.plan.trajectory import Encoding

        config = config.overridden(f"--encoding {args.encoding}",
                                   plan=replace(config.plan, encoding=Encoding(args.encoding)))
    if getattr(args, "acquire", None) is not None and args.acquire != config.acquisition.enabled:
        config = config.overridden("--acquire" if args.acquire else "--no-acquire",
                                   acquisition=replace(config.acquisition, enabled=args.acquire))
    return config


@dataclass(frozen=True)
class Chosen:
    """The pass the plan options name, with everything needed to plan it."""

    config: object  # tracker.cli.config.Config, overrides applied
    element_set: object
    observation: object
    pass_: object
    notes: list  # how the search went: on stderr and in --json, not in the recording (they depend on now)
    pass_notes: list  # about the pass itself (the element set's age at it): in the summary and the recording
    orbit_model: object  # tracker.sky.uncertainty.OrbitUncertaintyModel
    orbit_source: str  # a phrase naming the orbit source and its model


def choose(args, output):
    """Return the :class:`Chosen` pass of the plan options; ``output`` is checked as writable first."""
    from tracker.sky.schedule import check_window, choose_pass, search_start

    config = configured(args)
    check_outputs(args, config, [("--out", output)])
    if args.pass_number is not None:
        check_window(args.days)
    sets = element_sets(args, config)
    element_set = chosen_sets(args, config, sets)[0]
    start, notes = search_start(element_set, requested_start(args), common.now_utc(), config.orbit, args.allow_stale)
    observation = observations(config, [element_set])[0]
    orbit_model, orbit_source = orbit_uncertainty(args, config, sets, element_set, observation.timescale)
    chosen, search_notes, pass_notes = choose_pass(observation, start, args.start is not None, args.pass_number,
                                                   args.days, config.orbit, config.pointing,
                                                   config.limits.beta_max_rad, args.allow_stale,
                                                   earth_settings=config.earth)
    notes = notes + search_notes
    warn(notes)
    age = element_set.age_days(chosen.culmination_utc)
    orbit_source = orbit_source.format(age=f"{abs(age):.2f} days {'old' if age >= 0 else 'ahead'}")
    return Chosen(config, element_set, observation, chosen, notes, pass_notes, orbit_model, orbit_source)


def make_plan(chosen, progress, interpolate=True):
    """Return ``(plan, summary, inputs)``: the plan of a :class:`Chosen` pass, its summary and recording inputs."""
    from tracker.plan.heap import release_freed_memory
    from tracker.plan.summary import summarize
    from tracker.plan.trajectory import plan_pass
    from tracker.record.writer import RecordingInputs

    config, observation = chosen.config, chosen.observation
    hexapod = config.hexapod
    plan = plan_pass(observation, chosen.pass_, hexapod, config.pointing, config.plan, interpolate=interpolate,
                     progress=progress, orbit_model=chosen.orbit_model, orbit_source=chosen.orbit_source,
                     acquisition=config.acquisition)
    release_freed_memory()  # plan_pass's own arrays, freed as it returned
    summary = summarize(plan, hexapod, config.station, chosen.element_set, chosen.pass_notes, earth=observation.earth)
    inputs = RecordingInputs(hexapod=hexapod, station=config.station, plan_settings=config.plan,
                             pointing_settings=config.pointing, element_set=chosen.element_set,
                             earth_source=observation.earth.source, config_toml=config.to_toml(),
                             config_source=config.described_source())
    return plan, summary, inputs


def run(args, out):
    from tracker.plan.heap import one_arena

    with one_arena():  # the pose pool's and the writer's threads allocate where the plan's trims reach (plan/heap.py)
        return _run(args, out)


def _run(args, out):
    from tracker.cli.render import dumps, plan_text
    from tracker.cli.render_acquisition import with_acquisition
    from tracker.record.writer import write_plan

    chosen = choose(args, args.out)
    if not args.overwrite:
        keep_other_recordings(args.out, chosen.pass_)
    config = chosen.config
    progress = Progress("planning")
    try:
        plan, summary, inputs = make_plan(chosen, progress, interpolate=not args.no_interpolation)
        counts = write_plan(plan, inputs, summary, args.out, plain=args.plain_writer)
    finally:
        progress.done()
    warn(summary["warnings"])
    size = _size(args.out)
    if args.json:
        document = dict(summary)
        document["search_notes"] = chosen.notes
        document["output"] = {"path": str(args.out), "bytes": size, "messages": counts}
        print(dumps(document), file=out)
    else:
        print(with_acquisition(plan_text(summary, config.limits.beta_max_rad, config.station, args.out, size, counts),
                               summary), file=out)
    status = 0
    if (args.strict or args.strict_budget) and summary["violation_count"]:
        option = "--strict-budget" if args.strict_budget else "--strict"
        warn([f"{option}: {summary['violation_count']} limit violation(s):"]
             + [v["description"] for v in summary["violations"] if v["kind"] != "SUN"], "error")
        status = 1
    budget = summary["pointing_budget"]
    if args.strict_budget and not budget["fits"]:
        warn([f"--strict-budget: the pointing budget's worst-case total leaves the eq. (23) budget at "
              f"{budget['samples_outside_budget']} sample(s); {budget['deciding_term']} decides it"], "error")
        status = 1
    return status


def keep_other_recordings(out, pass_):
    """Refuse, before planning, an ``--out`` whose recording this plan would destroy (another pass's, a live run's)."""
    from tracker.exceptions import OutputError
    from tracker.record.identity import replacing_loses

    lost = replacing_loses(out, pass_.satellite, pass_.catalog_number, pass_.rise_utc, pass_.set_utc)
    if lost:
        raise OutputError(f"--out {out} {lost}: give another --out, or --overwrite to replace it")


def orbit_uncertainty(args, config, sets, element_set, timescale=None):
    """Return ``(model, source)``: the orbit-uncertainty model the plan uses and a phrase naming it, with an
    ``{age}`` field for the element set's age at the pass. An OEM: its covariance, or
    ``orbit_uncertainty.ephemeris_sigma_m`` (:func:`tracker.sky.ephemeris.orbit_term`; ``timescale`` is
    the observation's)."""
    from tracker.sky.elements import label
    from tracker.sky.ephemeris import orbit_term
    from tracker.sky.tle_history import fit_element_sets
    from tracker.sky.uncertainty import DEFAULT_MODEL, Source

    choice = Source(args.orbit_uncertainty) if args.orbit_uncertainty else config.orbit_uncertainty_source.source
    where = "--orbit-uncertainty history" if args.orbit_uncertainty else "orbit_uncertainty.source = \"history\""
    if element_set.kind == "OEM":
        if choice is Source.HISTORY:
            raise ConfigError(f"{where}: fits the history of an element file; {element_set.source} is an OEM, whose "
                              "orbit term is its own covariance or orbit_uncertainty.ephemeris_sigma_m")
        return orbit_term(element_set, config.orbit_uncertainty_source.ephemeris_sigma_m, timescale)
    what = f"the {element_set.kind} of {label(element_set)} ({{age}} at culmination)"
    if choice is Source.HISTORY:
        model, report = fit_element_sets(sets, element_set.catalog_number, element_set.source, where)
        return model, (f"{what} with the error growth fitted to its own history ({report.n_element_sets} element "
                       f"sets, {report.first_epoch_utc} to {report.last_epoch_utc})")
    model = config.orbit_uncertainty
    named = ("the default orbit-uncertainty model" if model == DEFAULT_MODEL
             else "the configured [orbit_uncertainty] model")
    return model, f"{what} with {named}"


def _size(path):
    """Bytes written (None for a device or a pipe, whose size says nothing)."""
    import stat

    info = os.stat(path)
    return info.st_size if stat.S_ISREG(info.st_mode) else None

