"""``tracker camera-sim``: a simulated sky for rehearsals and tests — a tracking camera that sees the true satellite.

The true satellite is the element set (or OEM) of ``--tle``/``--oem`` (default: the configuration's, or the
shipped sample) with ``--time-bias-s`` and ``--cross-track-m`` (:mod:`tracker.sky.truth`). The camera
observes the controller's legs (as an observer: ``STATUS``), points by forward kinematics of the config's
platform through its mount, and reports to ``tracker track --corrections`` (:mod:`tracker.live.camera`).
It records ``/pointing/residual`` in its own MCAP (``--out``).

Exit status: 0 the run ended (``--duration-s`` elapsed, or the corrections server went away and did not
come back within ``--reconnect-s``); 1 the controller was lost, or a server broke the protocol; 130 / 143
on SIGINT / SIGTERM (after BYE on both links; the recording is written); 2 a user error (a bad option, or
nothing answering at an address within ``--connect-s``).
"""

import contextlib
import math
import signal

from tracker.cli.common import (
    add_common,
    check_outputs,
    chosen_sets,
    element_sets,
    load,
    observations,
    warn,
    with_station,
)
from tracker.exceptions import ConfigError


class Interrupt:
    """Set by SIGINT/SIGTERM under :func:`interrupt_on_signals`: ``event``, and the first ``signum``."""

    def __init__(self):
        import threading

        self.event = threading.Event()
        self.signum = None


@contextlib.contextmanager
def interrupt_on_signals(signals=(signal.SIGINT, signal.SIGTERM)):
    """Yield an :class:`Interrupt` that SIGINT and SIGTERM set (main thread; the handlers are restored after),
    so that the run can say BYE and the recording be written before the exit (130 / 143)."""
    interrupt = Interrupt()

    def handler(signum, frame):
        interrupt.signum = interrupt.signum or signum
        interrupt.event.set()

    previous = {signum: signal.signal(signum, handler) for signum in signals}
    try:
        yield interrupt
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)


def add_parser(verbs):
    sim = verbs.add_parser(
        "camera-sim", help="a simulated tracking camera: the true satellite, seen from the legs the controller "
        "reached, reported to tracker track --corrections",
        description="Simulate a tracking camera on the platform: the true satellite (an element set or OEM with a "
        "time bias and a cross-track offset), the pointed direction from the controller's actual leg lengths "
        "(read as an observer), offsets with noise at the frame rate after the latency, NOSIGNAL outside the "
        "field of view, sent to a corrections server; /pointing/residual recorded to MCAP.")
    add_common(sim, orientation=False)
    sim.add_argument("--controller", metavar="HOST[:PORT]", required=True,
                     help="the controller to observe (port default 5151)")
    sim.add_argument("--corrections", metavar="HOST:PORT", required=True,
                     help="the corrections server (tracker track --corrections) to report to")
    sim.add_argument("--time-bias-s", metavar="S", type=float, default=0.0,
                     help="the truth is ahead of the prediction by S seconds along its orbit (default 0)")
    sim.add_argument("--cross-track-m", metavar="M", type=float, default=0.0,
                     help="the truth is displaced by M metres along the orbit normal (default 0)")
    sim.add_argument("--tle", metavar="FILE", help="the true satellite's TLE or OMM (default: orbit.tle_file, or the "
                     "shipped synthetic CubeSat)")
    sim.add_argument("--oem", metavar="FILE", help="the true satellite's CCSDS OEM instead of a TLE")
    sim.add_argument("--satellite", metavar="NAME|NUMBER", help="satellite name or catalogue number")
    sim.add_argument("--station", metavar="LAT,LON,HEIGHT_M", help="station: degrees N, degrees E, metres (WGS84)")
    sim.add_argument("--fov-mrad", metavar="MRAD", type=float,
                     help="full field of view (default acquisition.fov_mrad)")
    sim.add_argument("--rate-hz", metavar="HZ", type=float,
                     help="frames per second (default acquisition.camera_rate_hz)")
    sim.add_argument("--latency-s", metavar="S", type=float,
                     help="from an exposure's mid-time to its report (default acquisition.camera_latency_s)")
    sim.add_argument("--noise-urad", metavar="URAD", type=float,
                     help="1 sigma per axis of the measured offsets (default acquisition.camera_noise_urad)")
    sim.add_argument("--seed", metavar="N", type=int, default=0, help="the noise's seed (default 0)")
    sim.add_argument("--out", metavar="FILE", default="camera.mcap", help="MCAP file to write (default camera.mcap)")
    sim.add_argument("--settle-s", metavar="S", type=float, default=5.0,
                     help="the summary's residual also from S seconds after the first OFFSET (default 5)")
    sim.add_argument("--duration-s", metavar="S", type=float, help="end after S seconds (default: when the "
                     "corrections server goes away)")
    sim.add_argument("--connect-s", metavar="S", type=float, default=30.0,
                     help="how long to wait for the first connection to each (default 30)")
    sim.add_argument("--reconnect-s", metavar="S", type=float, default=10.0,
                     help="how long to try to reconnect a lost link (default 10)")
    sim.add_argument("--reply-timeout-s", metavar="S", type=float, default=2.0,
                     help="how long to wait for a reply or a connection (default 2)")
    sim.add_argument("--token-file", metavar="FILE", help="the controller's token (default: the environment "
                     "variable TRACKER_CONTROLLER_TOKEN, if set)")
    sim.set_defaults(run=run)


def _check_options(args):
    checks = [("--time-bias-s", args.time_bias_s, abs(args.time_bias_s) <= 86400.0, "within [-86400, 86400]"),
              ("--cross-track-m", args.cross_track_m, abs(args.cross_track_m) <= 1e6, "within [-1e6, 1e6]"),
              ("--settle-s", args.settle_s, args.settle_s >= 0, ">= 0"),
              ("--connect-s", args.connect_s, args.connect_s >= 0, ">= 0"),
              ("--reconnect-s", args.reconnect_s, args.reconnect_s >= 0, ">= 0"),
              ("--reply-timeout-s", args.reply_timeout_s, args.reply_timeout_s > 0, "> 0")]
    if args.duration_s is not None:
        checks.append(("--duration-s", args.duration_s, args.duration_s > 0, "> 0"))
    for name, value, ok, rule in checks:
        if not (math.isfinite(value) and ok):
            raise ConfigError(f"{name}: must be {rule}, got {value:g}")


OPTIONS = {"fov_rad": ("--fov-mrad", "fov_mrad", 1e-3), "rate_hz": ("--rate-hz", "rate_hz", 1.0),
           "latency_s": ("--latency-s", "latency_s", 1.0), "noise_rad": ("--noise-urad", "noise_urad", 1e-6)}


def _camera(args, acquisition):
    """The :class:`~tracker.plan.camera.Camera` of the options, defaults from ``[acquisition]``."""
    from tracker.exceptions import SettingError
    from tracker.plan.camera import Camera

    defaults = {"fov_rad": (acquisition.fov_rad, "fov_mrad"), "rate_hz": (acquisition.camera_rate_hz, "camera_rate_hz"),
                "latency_s": (acquisition.camera_latency_s, "camera_latency_s"),
                "noise_rad": (acquisition.camera_noise_rad, "camera_noise_urad")}
    values = {}
    for name, (_, attribute, scale) in OPTIONS.items():
        given = getattr(args, attribute)
        values[name] = defaults[name][0] if given is None else given * scale
    try:
        return Camera(**values)
    except SettingError as exc:
        given = getattr(args, OPTIONS[exc.key][1]) is not None
        where = OPTIONS[exc.key][0] if given else f"acquisition.{defaults[exc.key][1]}"
        raise ConfigError(f"{where}: {exc.rule}") from None


def run(args, out):
    from tracker.live.camera import CameraLinks, run_camera
    from tracker.live.protocol import load_token, parse_address
    from tracker.sky.orbit import Observation
    from tracker.sky.truth import BiasedTarget, TrueSky

    _check_options(args)
    controller = parse_address(args.controller)
    corrections = _corrections_address(args.corrections)
    config = with_station(args, load(args))
    check_outputs(args, config, [("--out", args.out)])
    camera = _camera(args, config.acquisition)
    token = load_token(args.token_file)
    source = chosen_sets(args, config, element_sets(args, config))[0]
    predicted = observations(config, [source])[0]
    truth = Observation(BiasedTarget(predicted.target, args.time_bias_s, args.cross_track_m), predicted.station,
                        predicted.earth, predicted.ephemeris)
    sky = TrueSky(truth, config.pointing, step_s=config.plan.geometry_step_s)
    links = CameraLinks(controller, corrections, token, args.reply_timeout_s, args.connect_s, args.reconnect_s,
                        args.duration_s)
    with interrupt_on_signals() as interrupt:
        result = run_camera(sky, camera, config.geometry, config.station.base_from_enu(), links, seed=args.seed,
                            stop_event=interrupt.event, on_event=_terminal)
    result.signum = interrupt.signum
    document = summary(args, config, source, camera, result)
    counts = record(args, config, source, camera, result, document)
    report(args, out, document, counts)
    return result.exit_status


def _corrections_address(text):
    """``(host, port)`` of ``--corrections HOST:PORT`` (the port is required: the server's is the run's choice)."""
    import re

    from tracker.live.protocol import parse_address

    try:
        host, port = parse_address(text, default_port=0)
    except ConfigError as exc:
        raise ConfigError(f"--corrections: {str(exc).split(': ', 1)[1]}") from None
    if not re.search(r":[0-9]{1,5}$", text):
        raise ConfigError(f"--corrections: expected HOST:PORT (the port of tracker track --corrections), got {text!r}")
    return host, port


def _terminal(level, text):
    warn([text], {"info": "note", "warning": "warning"}.get(level, "error"))


def summary(args, config, source, camera, result):
    """The run's summary: what ``--json`` prints, the text is made of, and the recording's ``camera`` record."""
    import numpy as np

    from tracker.live.camera import SENT
    from tracker.plan.camera import residual_statistics
    from tracker.timeutil import iso_ns

    f = result.frames.arrays()
    offsets = f["sent"] == SENT.index("offset")
    sent = f["sent_ns"] > 0
    latency_s = (f["sent_ns"][sent] - f["time_ns"][sent]) / 1e9
    residual = {"all": residual_statistics(f["residual_rad"], f["residual_magnitude_rad"]),
                "in_field": residual_statistics(f["residual_rad"][f["in_field"]],
                                                f["residual_magnitude_rad"][f["in_field"]]),
                "settled": None, "settled_from_utc": None, "settle_s": args.settle_s}
    first_offset_ns = int(f["time_ns"][offsets][0]) if offsets.any() else None
    if first_offset_ns is not None:
        settled = f["time_ns"] >= first_offset_ns + round(args.settle_s * 1e9)
        residual["settled"] = residual_statistics(f["residual_rad"][settled], f["residual_magnitude_rad"][settled])
        residual["settled_from_utc"] = iso_ns(first_offset_ns + round(args.settle_s * 1e9), 3)
    c = result.counts
    return {
        "camera": {"fov_mrad": round(camera.fov_rad * 1e3, 9), "rate_hz": camera.rate_hz,
                   "latency_s": camera.latency_s, "noise_urad": round(camera.noise_rad * 1e6, 9),
                   "sigma_urad": round(camera.sigma_rad * 1e6, 9), "seed": args.seed},
        "truth": {"satellite": source.name, "source": source.source, "kind": source.kind,
                  "time_bias_s": args.time_bias_s, "cross_track_m": args.cross_track_m,
                  "target_direction": config.pointing.command.value, "refraction": config.pointing.refraction},
        "controller": {"address": args.controller, "name": result.controller,
                       "connections": result.connections["controller"],
                       "owner_refusals": result.connections["owner_refusals"],
                       "clock_offset_ms": None if result.offset_ns is None else round(result.offset_ns / 1e6, 6),
                       "round_trip_ms": None if result.round_trip_ns is None else round(result.round_trip_ns / 1e6, 6)},
        "corrections": {"address": args.corrections, "connections": result.connections["corrections"],
                        "timelines": [{"sky_ns": t.sky_ns, "sky_utc": iso_ns(t.sky_ns, 3), "t0_ns": t.t0_ns,
                                       "speed": t.speed} for t in result.timelines]},
        "exposures": c["exposures"], "frames": len(result.frames), "offsets_sent": c["offsets"],
        "nosignals_sent": c["nosignals"], "unsent": c["unsent"], "refused": c["refused"],
        "without_pose": c["no_pose"], "skipped": c["skipped"], "errors": dict(result.errors),
        "first_offset_utc": None if first_offset_ns is None else iso_ns(first_offset_ns, 3),
        "latency_s": None if not len(latency_s) else {
            "min": round(float(latency_s.min()), 6), "median": round(float(np.median(latency_s)), 6),
            "max": round(float(latency_s.max()), 6)},
        "residual": residual,
        "result": {"reason": result.reason, "message": result.message},
        "exit_status": result.exit_status,
    }


def record(args, config, source, camera, result, document):
    """Write the recording (``--out``): ``/pointing/residual``, ``/camera/events``, the metadata, the inputs.
    Returns ``{topic: messages}``."""
    import dataclasses
    import json

    from tracker import __version__
    from tracker.record.residual import events_channel, residual_channel, write_recording

    def text(value):
        return value if isinstance(value, str) else json.dumps(value, sort_keys=True, default=str)

    channels = [residual_channel(result.frames.arrays(), camera.sigma_rad), events_channel(result.events)]
    inputs = {"station": text(dataclasses.asdict(config.station)),
              "platform": text(dataclasses.asdict(config.geometry)),
              "config_source": config.described_source(), "pointing_command": config.pointing.command.value,
              "refraction": text(config.pointing.refraction)}
    if source.kind == "OEM":
        inputs.update(oem=text(source.record()), oem_source=source.source)
        attachment = (*source.attachment(), source.text.encode())
    else:
        inputs.update(element_set=source.text, element_set_source=f"{source.source}:{source.line}")
        attachment = ("elements.tle" if source.kind == "TLE" else "elements.json", "text/plain",
                      (source.text + "\n").encode())
    metadata = {"tracker": {"tool": f"tracker {__version__}", "verb": "camera-sim"},
                "camera": {key: text(value) for key, value in document.items()}, "inputs": inputs}
    return write_recording(args.out, channels, metadata,
                           [("config.toml", "application/toml", config.to_toml().encode()), attachment])


def _stats(stats):
    return (f"RMS {stats['rms_urad']:.1f}, median {stats['median_urad']:.1f}, 95 % {stats['p95_urad']:.1f}, "
            f"max {stats['max_urad']:.1f} urad ({stats['frames']} frames)")


def report(args, out, document, counts):
    """Print the summary: text, or ``--json`` (the document with the output file)."""
    import os

    from tracker.cli.render import dumps

    size = os.path.getsize(args.out) if os.path.isfile(args.out) else None
    if args.json:
        print(dumps(dict(document, output={"path": str(args.out), "bytes": size, "messages": counts})), file=out)
        return
    d = document
    truth = d["truth"]
    lines = [f"Camera: {d['exposures']} exposures, {d['frames']} frames with a pose: {d['offsets_sent']} OFFSET, "
             f"{d['nosignals_sent']} NOSIGNAL, {d['unsent']} unsent, {d['refused']} refused"
             + (f" ({', '.join(f'ERR {k} {v}' for k, v in sorted(d['errors'].items()))})" if d["errors"] else "")
             + f"; {d['without_pose']} without a pose, {d['skipped']} skipped.",
             f"Truth: {truth['satellite']} ({truth['kind']}) {truth['time_bias_s']:+g} s along its orbit and "
             f"{truth['cross_track_m']:+g} m across it; the boresight should follow the {truth['target_direction']} "
             f"direction ({'refracted' if truth['refraction'] else 'no refraction'}).",
             f"Camera model: field of view {d['camera']['fov_mrad']:g} mrad, {d['camera']['rate_hz']:g} Hz, latency "
             f"{d['camera']['latency_s']:g} s, noise {d['camera']['noise_urad']:g} urad (seed {d['camera']['seed']})."]
    if d["latency_s"] is not None:
        lat = d["latency_s"]
        lines.append(f"Reports sent {lat['min'] * 1e3:.1f} to {lat['max'] * 1e3:.1f} ms after their exposures "
                     f"(median {lat['median'] * 1e3:.1f} ms).")
    residual = d["residual"]
    if residual["all"] is not None:
        lines.append(f"Residual (true minus pointed): {_stats(residual['all'])}.")
    if residual["in_field"] is not None:
        lines.append(f"  with the target in the field: {_stats(residual['in_field'])}.")
    if residual["settled"] is not None:
        lines.append(f"  from {args.settle_s:g} s after the first OFFSET ({d['first_offset_utc']}): "
                     f"{_stats(residual['settled'])}.")
    lines.append(f"Ended: {d['result']['message']}.")
    total = sum(counts.values())
    lines.append((f"Wrote {args.out} ({size / 1e6:.2f} MB, " if size is not None else f"Wrote {args.out} (")
                 + f"{total} messages: " + ", ".join(f"{t} {n}" for t, n in counts.items()) + ").")
    print("\n".join(lines), file=out)
