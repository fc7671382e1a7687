"""``tracker track``: run a pass at wall-clock time, streaming its setpoints to a controller, and record the run.

The session logic is :mod:`tracker.live.session` (timeline, what was sent and received, tracking
error, the live view) and :mod:`tracker.live.stream` (the protocol client); this module wires them
to the options, the terminal and the recording.

Exit status: 0 the controller executed every setpoint; 1 it faulted, refused, stopped, broke the
protocol or was lost (its last state on stderr); 130 / 143 on SIGINT / SIGTERM (after STOP and BYE);
2 a user error: a bad option, a plan that violates a limit (without ``--force``), a replay file that
is not a recording, or an address where no controller answers HELLO (it does not resolve, refuses
the connection, does not reply, or replies garbage). The recording (``--out``) is written whenever a
controller answered, whatever the ending (SIGINT, SIGTERM and SIGHUP included); with none, nothing is
written and a file already there is left as it was.
"""

import math

from tracker.cli.common import Progress, warn
from tracker.cli.plan import add_plan_options, choose, make_plan
from tracker.cli.track_loop import DEFAULT_CORRECTIONS
from tracker.cli.track_records import metadata_record, report, track_end, track_start
from tracker.exceptions import ConfigError
from tracker.live.protocol.tokens import TOKEN_ENV

REHEARSE_S = 3.0  # --rehearse without a value: the trajectory starts this long from now
PREPARE_S = 5.0  # a real pass: connect this long (plus the lead) before its first setpoint
PLAN_OPTIONS = ("tle", "satellite", "station", "start", "pass_number", "rate", "orientation", "config")


def add_parser(verbs):
    track = verbs.add_parser(
        "track", help="run a pass live: stream its setpoints to a controller (TCP) and record the run",
        description="Plan a pass (the options of tracker plan) or take a recorded one (--replay), and stream its "
        "leg setpoints to a controller speaking the tracker setpoint protocol v1 at wall-clock time, recording "
        "what was sent and what the controller reported (MCAP).")
    add_plan_options(track)
    track.add_argument("--controller", metavar="HOST[:PORT]", required=True,
                       help="the controller's address (port default 5151)")
    track.add_argument("--replay", metavar="X.mcap", help="stream the trajectory of this recording (tracker plan's "
                       "or tracker track's) instead of planning one")
    track.add_argument("--rehearse", metavar="S", nargs="?", type=float, const=REHEARSE_S,
                       help=f"a dry run: shift the trajectory to start S seconds from now (default {REHEARSE_S:g})")
    track.add_argument("--speed", metavar="K", type=float, default=1.0,
                       help="compress time K-fold (velocities times K), for tests and rehearsals (default 1)")
    track.add_argument("--out", metavar="FILE", default="track.mcap", help="MCAP file to write (default track.mcap); "
                       "a recording of another pass or of a live run there is refused unless --overwrite")
    track.add_argument("--overwrite", action="store_true",
                       help="replace --out even if it holds another pass's recording or a live run")
    track.add_argument("--force", action="store_true", help="stream a trajectory that violates a limit")
    track.add_argument("--lead-s", metavar="S", type=float, default=2.0,
                       help="setpoints kept buffered ahead of execution (default 2; at most the capacity)")
    track.add_argument("--poll-hz", metavar="HZ", type=float, default=4.0,
                       help="STATUS polls per second, 2 to 30 (default 4)")
    track.add_argument("--reply-timeout-s", metavar="S", type=float, default=2.0,
                       help="how long to wait for a reply or a connection (default 2)")
    track.add_argument("--reconnect-s", metavar="S", type=float, default=10.0,
                       help="how long to try to reconnect after a lost connection (default 10)")
    track.add_argument("--end-timeout-s", metavar="S", type=float, default=5.0,
                       help="STOP and exit 1 if the controller is still ARMED this long after the first setpoint's "
                       "time, or not DONE this long after the last one's (default 5)")
    track.add_argument("--token-file", metavar="FILE",
                       help=f"the controller's token (one line), sent with HELLO; default: the environment variable "
                       f"{TOKEN_ENV}, else none")
    track.add_argument("--corrections", metavar="[HOST:]PORT", nargs="?", const=DEFAULT_CORRECTIONS,
                       help=f"close the loop: listen for a tracking camera's offsets (the corrections protocol; "
                       f"default {DEFAULT_CORRECTIONS}), lock on the first, regenerate the setpoints from the "
                       "corrected direction; plans get the acquire phase (a scan) unless --no-acquire")
    track.add_argument("--foxglove", metavar="[HOST:]PORT", nargs="?", const="127.0.0.1:8765",
                       help="also publish the run live over the Foxglove WebSocket protocol (default "
                       "127.0.0.1:8765): connect Foxglove or Lichtblick to ws://HOST:PORT")
    track.add_argument("--foxglove-origin", metavar="ORIGIN", action="append",
                       help="also let web pages of ORIGIN open the live view (repeatable; port * for any), e.g. "
                       "https://app.foxglove.dev; allowed without it: the desktop apps (no Origin, or file://) and "
                       "pages of localhost, 127.0.0.1 and [::1]")
    track.set_defaults(run=run)


def _check_options(args):
    """Raise ConfigError for an option that cannot work, before anything is done."""
    from tracker.live.stream import MAX_POLL_HZ

    checks = [("--speed", args.speed, args.speed > 0, "> 0"), ("--lead-s", args.lead_s, args.lead_s > 0, "> 0"),
              ("--poll-hz", args.poll_hz, 2 <= args.poll_hz <= MAX_POLL_HZ,
               f">= 2 (the STATUS poll also feeds the watchdog) and <= {MAX_POLL_HZ:g}"),
              ("--reply-timeout-s", args.reply_timeout_s, args.reply_timeout_s > 0, "> 0"),
              ("--reconnect-s", args.reconnect_s, args.reconnect_s >= 0, ">= 0"),
              ("--end-timeout-s", args.end_timeout_s, args.end_timeout_s > 0, "> 0")]
    if args.rehearse is not None:
        checks.append(("--rehearse", args.rehearse, args.rehearse > 0, "> 0 s"))
    for name, value, ok, rule in checks:
        if not (math.isfinite(value) and ok):
            raise ConfigError(f"{name}: must be {rule}, got {value:g}")
    if args.corrections is not None and args.replay is not None:
        raise ConfigError("--corrections: closes the loop on a plan's prediction; a --replay has none (plan the pass)")
    if args.replay is not None:  # --config and --orientation say the platform the replay is checked against
        given = [name for name in PLAN_OPTIONS if getattr(args, name, None) is not None
                 and name not in ("config", "orientation")]
        if given:
            raise ConfigError(f"--replay streams a recorded trajectory: the plan option(s) "
                              f"{', '.join('--' + n.replace('_number', '').replace('_', '-') for n in given)} "
                              "do not apply")


def _token(args):
    """Return the controller token (``--token-file``, else the environment variable), or None; ConfigError if bad.

    The token itself is never in a message (:func:`tracker.live.protocol.load_token`)."""
    import os
    import stat

    from tracker.files import note_input
    from tracker.live.protocol import load_token

    token = load_token(args.token_file)
    if args.token_file is not None:
        note_input(args.token_file, "--token-file")
        try:
            mode = os.stat(args.token_file).st_mode
        except OSError:
            mode = 0
        if mode & (stat.S_IRGRP | stat.S_IROTH):
            warn([f"{args.token_file}: readable by other users (chmod 600 it)"])
    return token


def _replay_checks(args, recording, hexapod):
    """Say whether a replayed recording's trajectory is what its plan wrote (its digest; a mismatch is refused
    without ``--force``) and whether it was planned for the platform of ``--config``. Returns the digest's
    verdict for the run's metadata: ``matches``, ``differs`` or ``none``."""
    from tracker.exceptions import RecordingError

    recorded, computed = recording.digests()
    if recorded is None:
        warn([f"{args.replay} carries no trajectory digest: whether it is what a plan wrote cannot be said"], "note")
        verdict = "none"
    elif recorded != computed:
        message = (f"{args.replay}: the trajectory is not what the plan wrote: its /hexapod/legs hash to "
                   f"{computed[:16]}..., the recording says {recorded[:16]}... (a damaged or edited file)")
        if not args.force:
            raise RecordingError(message + "; tracker track does not stream it (--force does, if it passes the "
                                           "re-check before motion)")
        warn([f"--force: {message}"])
        verdict = "differs"
    else:
        verdict = "matches"
    from tracker.record.audit import same_platform

    config = args.config or "the shipped configuration"
    known, differ = same_platform(recording, hexapod)
    if not known:
        warn([f"{args.replay} does not say which platform it was planned for: it is checked against {config}'s"],
             "note")
    elif differ:
        warn([f"{args.replay} was planned for another platform (its {' and '.join(differ)} differ from {config}'s): "
              f"the re-check before motion uses {config}'s"])
    return verdict


def _gate(args, source, hexapod, replayed):
    """The re-check before motion (:mod:`tracker.plan.recheck`): refuse a trajectory with a mechanical violation,
    or a soft one without ``--force``. Returns the keys it adds to the run's ``track`` metadata."""
    from tracker.hexapod.limits import Violation
    from tracker.record.digest import trajectory_digest

    checked = source.violations(hexapod, forced=args.force)
    n = len(source.setpoints)
    recorded = source.recorded_violations()
    said = f"the {'recording' if replayed else 'plan'}'s own flags say {recorded}"
    if checked.count:
        mechanical = int(checked.mechanical.sum())
        raise ConfigError(f"the re-check before motion refuses {checked.count} of {n} setpoints ({mechanical} "
                          f"mechanical; the first: {checked.first}; {said}); tracker track does not stream them"
                          + ("" if mechanical else " (--force waives the soft limits: tilt, pointing, Sun)"))
    soft = int(checked.soft.sum())
    if soft:
        warn([f"--force: streaming {soft} of {n} setpoints that violate a soft limit ({checked.first_soft})"])
    found = int(((checked.flags & ~int(Violation.SUN)) != 0).sum())
    if recorded != found:
        warn([f"{said} of {n} setpoints violate a limit, the re-check finds {found}"], "note")
    sp = source.setpoints
    return {"setpoints_violating_limits": soft, "recheck": checked.summary(),
            "plan_trajectory_sha256": trajectory_digest(sp.time_ns, sp.length_mm, sp.velocity_mm_s),
            "replayed_trajectory_digest": replayed}


def _terminal(level, text):
    """The client's events on stderr: notes, warnings, errors."""
    warn([text], {"info": "note", "warning": "warning"}.get(level, "error"))


def run(args, out):
    import time

    from tracker.live.interrupt import stop_on_signals
    from tracker.live.protocol import format_address, parse_address
    from tracker.live.session import Recorder, Source, Timeline, run_setpoints

    _check_options(args)
    host, port = parse_address(args.controller)
    corrections_address = None
    if args.corrections is not None:
        from tracker.cli.track_loop import parse_corrections

        corrections_address = parse_corrections(args.corrections)
        if args.acquire is None:  # the camera must find the target: the plan starts tracking with its scan
            args.acquire = True
    token = _token(args)
    listen = None
    if args.foxglove is not None:
        from tracker.live.view import parse_listen

        listen = parse_listen(args.foxglove)
    if args.foxglove_origin:
        from tracker.live.view import parse_origin

        if listen is None:
            raise ConfigError("--foxglove-origin: applies to the live view; add --foxglove [HOST:]PORT")
        for origin in args.foxglove_origin:
            parse_origin(origin)

    # the trajectory
    plan = inputs = summary = recorded_on = None
    if args.replay is not None:
        from tracker.cli.common import check_outputs
        from tracker.record.read import read_trajectory

        check_outputs(args, None, [("--out", args.out)])
        from tracker.cli.common import load
        from tracker.exceptions import RecordingError
        from tracker.live.protocol import SetpointsError

        hexapod = load(args).hexapod  # the operator's platform (--config), not the recording's
        recording = read_trajectory(args.replay)
        warn(recording.notes)  # a recording recovered without its summary says so
        try:
            recorded_on = Timeline.of_recording(recording.metadata)  # a tracker track recording: back to plan time
            source = Source.from_recording(recording, recorded_on)
        except (SetpointsError, RecordingError) as exc:
            raise RecordingError(f"{args.replay}: {exc}") from None
        replayed = _replay_checks(args, recording, hexapod)
        if not args.overwrite:
            _keep_other_recordings_of_replay(args.out, args.replay)
    else:
        chosen = choose(args, args.out)
        if not args.overwrite:
            from tracker.cli.plan import keep_other_recordings

            keep_other_recordings(args.out, chosen.pass_)
        progress = Progress("planning")
        try:
            plan, summary, inputs = make_plan(chosen, progress)
        finally:
            progress.done()
        warn(summary["warnings"])
        source = Source.from_plan(plan)
        hexapod, replayed = inputs.hexapod, None
    checked = _gate(args, source, hexapod, replayed)

    # the run's timeline
    plan_start_ns = int(source.setpoints.time_ns[0])
    if args.rehearse is not None:
        timeline = Timeline(plan_start_ns, time.time_ns() + int(args.rehearse * 1e9), args.speed)
    else:
        timeline = Timeline(plan_start_ns, plan_start_ns, args.speed)
        ahead_s = (plan_start_ns - time.time_ns()) / 1e9
        if ahead_s < 1.0:
            raise ConfigError(f"the trajectory starts at {_iso(plan_start_ns)}, "
                              + (f"{-ahead_s:.1f} s ago" if ahead_s < 0 else f"in {ahead_s:.1f} s: too soon")
                              + "; --rehearse shifts it to start in a few seconds (a dry run)")
    from tracker.live.feed import SetpointFeed

    sent = SetpointFeed(run_setpoints(source.setpoints, timeline))  # a closed loop revises what is not yet sent
    copy_ns = timeline.map_ns  # the time map of the replayed recording's messages
    if args.replay is not None and recorded_on is not None:
        copy_ns = lambda ns: timeline.map_ns(recorded_on.plan_ns(ns))  # noqa: E731
    if args.replay is not None:  # the copy's /hexapod/legs are on the run's timeline: its digest is of those
        from tracker.record.digest import DEFINITION, DEFINITION_KEY, DIGEST_KEY, trajectory_digest

        checked["tracker"] = dict(recording.metadata.get("tracker", {}), **{
            DIGEST_KEY: trajectory_digest(copy_ns(recording.time_ns), recording.length_mm, recording.velocity_mm_s),
            DEFINITION_KEY: DEFINITION})

    recorder = Recorder(sent, timeline.speed, None, _terminal)
    loop = None
    if corrections_address is not None:
        from tracker.cli.track_loop import Corrections

        loop = Corrections(corrections_address, chosen, plan, inputs, timeline, sent, lead_s=args.lead_s,
                           forced=args.force, echo=_terminal)
    result = None
    track = track_start(args, timeline, format_address(host, port), len(sent), checked, token)
    if loop is not None:
        track["corrections"] = {"address": loop.where, "prior_sigma_time_bias_s": loop.prior_sigma[0],
                                "prior_sigma_cross_track_m": loop.prior_sigma[1]}
    with stop_on_signals() as interrupt:  # from here on a signal stops the run and the recording is finalised
        view = None
        try:
            if listen is not None:
                view, recorder.live = _live(listen, args, plan, inputs, timeline, copy_ns)
            recording = _recording(args, plan, inputs, summary, timeline, copy_ns, recorder, sent, track, checked,
                                   loop)
        except BaseException:
            if view is not None:
                recorder.live.close()
                view.close()
            if loop is not None:
                loop.server.close()
            raise
        try:
            if loop is not None:
                loop.start()
            result = _stream(args, host, port, sent, recorder, interrupt, token, loop)
        finally:
            if loop is not None:
                loop.close()
            if recorder.live is not None:
                recorder.live.close()
                view.close()
            status = _exit_status(result, interrupt)
            end = {} if loop is None else {"corrections": loop.summary()}
            if status == 2:  # no controller spoke the protocol: nothing ran, and --out keeps what it held
                recording.discard()
                counts = None
            else:
                counts = recording.close(lambda written: {"track": metadata_record(dict(
                    track_end(track, recorder, result, status, written), **end))})
    report(args, out, result, recorder, timeline, counts, status, token, end.get("corrections"))
    return status


def _keep_other_recordings_of_replay(out, replay):
    """Refuse, before any motion, an ``--out`` whose recording a run of the replayed pass would destroy: a live
    run, another pass's plan, a file that is not tracker's (the replayed file's own pass, when it says one)."""
    from tracker.exceptions import OutputError, RecordingError
    from tracker.record.identity import recorded_pass, replacing_loses

    try:
        held = recorded_pass(replay)
        lost = replacing_loses(out, held.satellite, held.catalog_number, held.rise_utc, held.set_utc)
    except RecordingError:  # a replayed file without tracker's pass summary: any recording there is another's
        import datetime as dt

        never = dt.datetime(1, 1, 1, tzinfo=dt.timezone.utc)
        lost = replacing_loses(out, "", -1, never, never)
    if lost:
        raise OutputError(f"--out {out} {lost}: give another --out, or --overwrite to replace it")


def _iso(ns):
    from tracker.timeutil import iso_ns

    return iso_ns(int(ns), 3)


def _live(listen, args, plan, inputs, timeline, copy_ns):
    """Open the live view and start publishing the plan's channels on the run's timeline."""
    from tracker.live.publication import LivePublication
    from tracker.live.session import CONTROLLER_TOPICS
    from tracker.live.view import LiveView

    view = LiveView(*listen, name="tracker track", origins=args.foxglove_origin or (),
                    notify=lambda text: warn([text])).start()
    try:
        if plan is not None:
            from tracker.record.channels import plan_channels
            from tracker.record.replay import channel_messages, retimed_channel

            channels = [retimed_channel(c, timeline.map_ns)
                        for c in plan_channels(plan, inputs.hexapod, inputs.station, inputs.plan_settings)]
            specs = [(c.topic, c.schema_name, c.schema) for c in channels]
            messages = channel_messages(channels)
        else:
            from tracker.record.replay import recording_messages, source_channels

            specs = [(topic, name, data) for topic, name, _, data, _ in source_channels(args.replay)
                     if topic not in CONTROLLER_TOPICS]
            messages = recording_messages(args.replay, copy_ns, skip_topics=CONTROLLER_TOPICS)
        publication = LivePublication(view, specs, messages).start()
    except BaseException:
        view.close()
        raise
    warn([f"live view on {view.url}: connect Foxglove or Lichtblick to it (Open connection -> "
          "Foxglove WebSocket)"], "note")
    return view, publication


def _stream(args, host, port, sent, recorder, interrupt, token, loop=None):
    """Wait until it is time, then stream; return the StreamResult."""
    import time

    from tracker.live.stream import StreamResult, stream

    wait_s = (int(sent.time_ns[0]) - time.time_ns()) / 1e9 - args.lead_s - PREPARE_S
    if wait_s > 0:
        recorder.on_event("info", f"waiting {_duration(wait_s)} to connect, {PREPARE_S + args.lead_s:g} s before "
                                  f"the first setpoint at {_iso(sent.time_ns[0])}")
        if interrupt.event.wait(wait_s):
            message = "interrupted before connecting to the controller"
            recorder.on_event("warning", message)
            return StreamResult("interrupted", message, None)
    on_status, on_clock = recorder.on_status, None
    if loop is not None:
        def on_status(received_at_ns, status):
            recorder.on_status(received_at_ns, status)
            loop.on_status(received_at_ns, status)

        on_clock = loop.on_clock
    return stream(sent, host, port, lead_s=args.lead_s, poll_hz=args.poll_hz, reply_timeout_s=args.reply_timeout_s,
                  reconnect_s=args.reconnect_s, end_timeout_s=args.end_timeout_s, token=token,
                  stop_event=interrupt.event, on_sent=recorder.on_sent, on_sending=recorder.on_sending,
                  on_status=on_status, on_event=recorder.on_event, on_clock=on_clock)


def _duration(seconds):
    hours, rest = divmod(int(round(seconds)), 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}h{minutes:02d}m{secs:02d}s" if hours else f"{minutes}m{secs:02d}s" if minutes else f"{secs} s"


def _exit_status(result, interrupt):
    """0 done; 130/143 interrupted; 2 nothing at the address spoke the protocol; 1 otherwise (and no result)."""
    if result is None:
        return 1
    if result.reason == "interrupted":
        return interrupt.exit_status(result) if interrupt is not None else 130
    if result.reason == "error" and result.controller is None:
        return 2
    return result.exit_status


def _recording(args, plan, inputs, summary, timeline, copy_ns, recorder, sent, track, checked, loop=None):
    """Open the live recording (the plan's channels on the run's timeline, the controller's) and start it.

    A replay's ``tracker`` record is ``checked["tracker"]`` (the digest of its legs as written); the
    replayed file's own is kept as ``source.tracker``."""
    from tracker.live.session import CONTROLLER_TOPICS, RATES, SCHEMAS
    from tracker.record.livewriter import block_ns_for, plan_recording, replay_recording

    live_channels = [(topic, *SCHEMAS[topic], RATES[topic]) for topic in CONTROLLER_TOPICS]
    take = recorder.take
    if loop is not None:
        from tracker.live.correction_record import live_channels as correction_channels

        live_channels += correction_channels()

        def take():
            groups, horizon_ns = recorder.take()
            more, loop_horizon_ns = loop.recorder.take()
            return groups + more, min(horizon_ns, loop_horizon_ns)
    start = {"track.start": metadata_record(track)}
    if plan is not None:
        recording = plan_recording(args.out, plan, inputs, summary, None if timeline.identity else timeline.map_ns,
                                   live_channels, start, block_ns=block_ns_for(sent.time_ns),
                                   input_paths=[args.config])
    else:
        recording = replay_recording(args.out, args.replay, copy_ns, live_channels,
                                     {**start, "tracker": checked["tracker"]}, ("track", "track.start", "tracker"),
                                     block_ns=block_ns_for(sent.time_ns))
    recording.follow(take)
    try:
        return recording.start()
    except BaseException:
        recording.discard()
        raise


