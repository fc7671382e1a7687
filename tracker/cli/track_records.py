"""``tracker track``'s records: the ``track`` metadata record, the result, and what the run says at its end.

Split from :mod:`tracker.cli.track` (the run itself); ``corrections`` is the closed loop's summary
(:meth:`tracker.live.loop.CorrectionLoop.summary`) when the run had one.
"""

from tracker.cli.common import warn


def _iso(ns):
    from tracker.timeutil import iso_ns

    return iso_ns(int(ns), 3)


def result_record(result):
    from tracker.live.stream import describe

    if result is None:
        return {"reason": "aborted", "message": "the run ended on an internal error (see its traceback)"}
    status = result.status
    return {
        "reason": result.reason, "message": result.message, "sent": result.sent, "batches": result.batches,
        "resent": result.resent, "reconnects": result.reconnects, "statuses": result.statuses,
        "offset_ns": result.offset_ns, "round_trip_ns": result.round_trip_ns,
        "error_code": getattr(result.error, "code", None),
        "last_status": None if status is None else {
            "state": status.state, "time_ns": status.time_ns, "level": status.level,
            "length_mm": list(status.length_mm), "fault": status.fault or "0", "described": describe(status)},
    }


def metadata_record(record):
    """A metadata record: values are strings, text as is, None as "", anything else as JSON."""
    import json

    return {k: "" if v is None else v if isinstance(v, str) else json.dumps(v, sort_keys=True, default=str)
            for k, v in record.items()}


def track_start(args, timeline, address, setpoints, violations, token):
    """The ``track`` record's keys known before the run (written first as ``track.start``), in their order."""
    from tracker.record.livewriter import FLUSH_S

    return {
        "source": "plan" if args.replay is None else f"replay {args.replay}",
        "controller_address": address,
        "controller_name": None, "controller_capacity": None, "controller_watchdog_ms": None,
        "speed": timeline.speed,
        "rehearse": args.rehearse is not None,
        "rehearse_s": args.rehearse,
        "timeline": timeline.describe(),
        "plan_start_ns": timeline.plan_start_ns, "plan_start_utc": _iso(timeline.plan_start_ns),
        "run_start_ns": timeline.run_start_ns, "run_start_utc": _iso(timeline.run_start_ns),
        "shift_ns": timeline.shift_ns,
        "setpoints": setpoints,
        **{key: value for key, value in violations.items() if key != "tracker"},
        "forced": bool(args.force),
        "lead_s": args.lead_s, "poll_hz": args.poll_hz, "reply_timeout_s": args.reply_timeout_s,
        "reconnect_s": args.reconnect_s, "end_timeout_s": args.end_timeout_s,
        "token": "set" if token else "none",
        "recording": {"written": "as the run goes", "flush_s": FLUSH_S},
    }


def track_end(track, recorder, result, status, written):
    """The ``track`` record at the end: the start's keys, what the controller said, the result, the recording."""
    end = dict(track)
    if result is not None:
        end.update(controller_name=result.controller, controller_capacity=result.capacity,
                   controller_watchdog_ms=result.watchdog_ms)
    end.update(result=result_record(result), tracking_error=recorder.tracking_summary(), exit_status=status)
    end["recording"] = dict(track["recording"], chunks=written.chunks, late_messages=written.late)
    return end


def report(args, out, result, recorder, timeline, counts, status, token, corrections=None):
    import os

    from tracker.cli.render import dumps
    from tracker.live.stream import describe

    size = os.path.getsize(args.out) if counts is not None and os.path.isfile(args.out) else None
    tracking = recorder.tracking_summary()
    if result is not None and result.reason in ("fault", "error", "lost") and result.status is not None:
        warn([f"the controller's last state: {describe(result.status)}"], "error")
    if args.json:
        document = {
            "controller": {"address": args.controller, "name": result.controller, "capacity": result.capacity,
                           "watchdog_ms": result.watchdog_ms, "token": "set" if token else "none"},
            "result": result_record(result),
            "exit_status": status,
            "timeline": {"speed": timeline.speed, "rehearse_s": args.rehearse,
                         "plan_start_utc": _iso(timeline.plan_start_ns), "run_start_utc": _iso(timeline.run_start_ns),
                         "shift_ns": timeline.shift_ns},
            "setpoints": len(recorder.setpoints),
            "tracking_error": tracking,
            "output": {"path": str(args.out), "bytes": size, "messages": counts, "written": counts is not None},
        }
        if corrections is not None:
            document["corrections"] = corrections
        print(dumps(document), file=out)
        return
    name = result.controller or args.controller
    lines = [f"Streamed {result.sent} of {len(recorder.setpoints)} setpoints to {name}: {result.reason} "
             f"({result.batches} batches, {result.resent} lines resent, {result.reconnects} reconnections, "
             f"{result.statuses} STATUS replies"
             + (f"; clock offset {result.offset_ns / 1e6:+.3f} ms, round trip {result.round_trip_ns / 1e6:.3f} ms"
                if result.offset_ns is not None else "") + ")."]
    if timeline.identity:
        lines.append(f"Real time: the first setpoint at {_iso(timeline.run_start_ns)}.")
    else:
        lines.append(f"Run timeline: the plan's {_iso(timeline.plan_start_ns)} at {_iso(timeline.run_start_ns)}"
                     + (f", {timeline.speed:g}x faster (velocities sent x {timeline.speed:g})"
                        if timeline.speed != 1.0 else "") + ".")
    if tracking is not None:
        lines.append(f"Tracking error (commanded - actual, {tracking['statuses']} STATUS replies in RUNNING or DONE): "
                     f"max {tracking['max_abs_error_mm']:.4f} mm (leg {tracking['leg']} at t = "
                     f"{tracking['t_s']:.3f} s); "
                     f"RMS per leg {', '.join(f'{v:.4f}' for v in tracking['rms_error_per_leg_mm'])} mm.")
    if corrections is not None:
        from tracker.cli.track_loop import describe as describe_corrections

        lines += describe_corrections(corrections)
    if counts is None:
        lines.append(f"Nothing written to {args.out}: no controller answered.")
        print("\n".join(lines), file=out)
        return
    total = sum(counts.values())
    lines.append(f"Wrote {args.out} ({size / 1e6:.2f} MB, " if size is not None else f"Wrote {args.out} (")
    lines[-1] += f"{total} messages: " + ", ".join(f"{t} {n}" for t, n in counts.items()) + ")."
    print("\n".join(lines), file=out)
