"""The closed loop end to end over loopback, as the README runs it: ``tracker controller-sim``, ``tracker track
--rehearse [--corrections]`` and ``tracker camera-sim``, three real processes; shared by
``tests/test_loop_e2e.py`` (compressed) and ``benchmarks/bench_loop.py`` (the full-size acceptance).

The pointing residual is taken two ways: the camera's own ``/pointing/residual`` (true minus pointed, from
the legs the controller reached), and, independently of the camera, from the track recording's
``/controller/status`` (the legs' actual lengths, forward kinematics, the mount) against the truth
(:class:`tracker.sky.truth.TrueSky` of the biased element set). An open-loop run has no camera; only the
second route applies.
"""

import json
import signal
import socket
import subprocess
import sys
import time

import numpy as np

NS_PER_S = 1_000_000_000


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _tracker(*args):
    return [sys.executable, "-m", "tracker", *map(str, args)]


def read_mcap(path):
    """``(topics, metadata)``: each topic's messages decoded from JSON (with ``log_ns``), by the mcap package's
    reader; the metadata records by name."""
    from mcap.reader import make_reader

    topics, metadata = {}, {}
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        for schema, channel, message in reader.iter_messages():
            if schema is None or schema.encoding != "jsonschema":
                topics.setdefault(channel.topic, []).append(None)
                continue
            record = json.loads(message.data)
            record["log_ns"] = message.log_time
            topics.setdefault(channel.topic, []).append(record)
        for record in reader.iter_metadata():
            metadata[record.name] = dict(record.metadata)
    return topics, metadata


def run_loop(tmp, *, config=None, speed=1.0, rate_hz=None, lead_s=2.0, rehearse_s=6.0, corrections=True, poll_hz=10.0,
             time_bias_s=0.5, cross_track_m=300.0, latency_s=0.05, camera_rate_hz=None, noise_urad=None, lag_s=0.02,
             seed=1, watchdog_ms=2000, guard_s=1800.0):
    """Run the three processes; return a dict: ``track`` (its ``--json``), ``camera`` (camera-sim's, or None),
    ``track_path``, ``camera_path``, the exit codes and stderr texts. ``guard_s`` only guards against a hang.

    Compressed ``speed``-fold, the whole sky is: the camera's rate times ``speed``, its latency and the
    actuators' lag divided by it (``latency_s``, ``camera_rate_hz``, ``lag_s`` are the physical ones), so that
    a compressed run is the real one in the pass's time. The controller's watchdog is ``watchdog_ms`` (2 s, not the
    simulator's 0.5 s: on the shared 2-core machine these runs were measured on, at a load average of 9, the
    streaming process was twice held off the processor for more than 0.5 s, which a real station's computer
    is not; the loop's figures do not depend on it)."""
    controller_port, corrections_port = free_port(), free_port()
    sim = subprocess.Popen(_tracker("controller-sim", "--listen", f"127.0.0.1:{controller_port}",
                                    "--watchdog-ms", watchdog_ms,
                                    "--speed-max-mm-s", 100.0 * speed, "--acceleration-max-mm-s2", 500.0 * speed**2,
                                    "--lag-s", lag_s / speed),
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    plan = [*(("--config", config) if config else ()), "--start", "2026-12-14T00:00:00Z",
            *(("--rate", rate_hz) if rate_hz else ())]
    track_path, camera_path = tmp / "track.mcap", tmp / "camera.mcap"
    camera = None
    try:
        _wait_port(controller_port, sim)
        track = subprocess.Popen(_tracker("track", *plan, "--controller", f"127.0.0.1:{controller_port}",
                                          "--rehearse", rehearse_s, "--speed", speed, "--lead-s", lead_s / speed,
                                          "--poll-hz", poll_hz,
                                          *(("--corrections", f"127.0.0.1:{corrections_port}") if corrections
                                            else ()), "--out", track_path, "--json"),
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        if corrections:
            camera = subprocess.Popen(_tracker(
                "camera-sim", *(("--config", config) if config else ()), "--controller",
                f"127.0.0.1:{controller_port}", "--corrections", f"127.0.0.1:{corrections_port}",
                "--time-bias-s", time_bias_s, "--cross-track-m", cross_track_m, "--seed", seed,
                "--latency-s", latency_s / speed, "--rate-hz", _camera_rate_hz(config, camera_rate_hz) * speed,
                *(("--noise-urad", noise_urad) if noise_urad is not None else ()),
                "--connect-s", 120, "--reconnect-s", 1, "--out", camera_path, "--json"),
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        track_out, track_err = track.communicate(timeout=guard_s)
        camera_out = camera_err = None
        if camera is not None:
            camera_out, camera_err = camera.communicate(timeout=60)
    finally:
        for child in (camera, sim):
            if child is not None and child.poll() is None:
                child.send_signal(signal.SIGINT)
        for child in (camera, sim):
            if child is not None:
                try:
                    child.communicate(timeout=20)
                except subprocess.TimeoutExpired:
                    child.kill()
                    child.communicate()
    return dict(track_code=track.returncode, track_err=track_err, track=_json(track_out),
                camera_code=None if camera is None else camera.returncode, camera_err=camera_err,
                camera=None if camera is None else _json(camera_out), track_path=track_path,
                camera_path=camera_path if camera is not None else None)


def _json(text):
    try:
        return json.loads(text)
    except (TypeError, ValueError):
        return None


def _wait_port(port, child, guard_s=30.0):
    deadline = time.monotonic() + guard_s
    while time.monotonic() < deadline:
        assert child.poll() is None, child.communicate()
        try:
            socket.create_connection(("127.0.0.1", port), 0.2).close()
            return
        except OSError:
            time.sleep(0.05)
    raise AssertionError(f"nothing listens on {port}")


def residual_from_status(track_path, config=None, time_bias_s=0.5, cross_track_m=300.0):
    """The true pointing residual from the track recording alone: ``(sky_t_s (N,), residual_rad (N,))`` per STATUS
    reply in RUNNING, the angle between the boresight of the legs the controller reported (forward kinematics,
    the mount) and the true commanded direction (``pointing.command``) at the instant of the pass it was at;
    ``sky_t_s`` seconds since the plan's first sample."""
    from tracker.cli.common import observations
    from tracker.cli.config import load_config
    from tracker.plan.camera import camera_axes_enu, off_axis_rad, pointed_poses
    from tracker.sky.elements import shipped_sample
    from tracker.sky.orbit import Observation
    from tracker.sky.truth import BiasedTarget, TrueSky

    topics, metadata = read_mcap(track_path)
    plan_start, run_start, speed = (json.loads(metadata["track"][key]) for key in ("plan_start_ns", "run_start_ns",
                                                                                   "speed"))
    rows = [s for s in topics["/controller/status"] if s["state"] == "RUNNING"]
    time_ns = np.array([s["time_ns"] for s in rows], dtype=np.int64)
    lengths_mm = np.array([s["length_mm"] for s in rows], dtype=float)
    cfg = load_config(config)
    geometry = cfg.geometry
    position, rotation, converged = pointed_poses(lengths_mm * 1e-3, geometry,
                                                  np.asarray(geometry.home_position_m, dtype=float), np.eye(3))
    sky_ns = plan_start + np.rint((time_ns - run_start) * speed).astype(np.int64)
    predicted = observations(cfg, shipped_sample())[0]
    truth = Observation(BiasedTarget(predicted.target, time_bias_s, cross_track_m), predicted.station,
                        predicted.earth, predicted.ephemeris)
    sky = TrueSky(truth, cfg.pointing, step_s=1.0, window_s=max(1200.0, (sky_ns[-1] - sky_ns[0]) / 1e9 + 60))
    target = sky.directions(sky_ns).target_enu
    residual = off_axis_rad(target, camera_axes_enu(rotation, cfg.station.base_from_enu()))
    keep = converged
    return (sky_ns[keep] - plan_start) / NS_PER_S, residual[keep]


def _camera_rate_hz(config, rate_hz):
    """The camera's frame rate of the pass: ``rate_hz``, else the configuration's ``acquisition.camera_rate_hz``."""
    if rate_hz is not None:
        return rate_hz
    from tracker.cli.config import load_config

    return load_config(config).acquisition.camera_rate_hz


def planned(tmp, config, rate_hz=10):
    """``(chosen, plan, inputs)`` of the shipped sample's first pass with ``config``, planned with its acquire phase
    as ``tracker track --corrections`` plans it (``tmp``: where its --out would go)."""
    from tracker.cli.main import build_parser
    from tracker.cli.plan import choose, make_plan

    args = build_parser().parse_args(["track", "--config", str(config), "--start", "2026-12-14T00:00:00Z", "--rate",
                                      str(rate_hz), "--acquire", "--controller", "127.0.0.1:1", "--out",
                                      str(tmp / "never.mcap")])
    chosen = choose(args, args.out)
    plan, _, inputs = make_plan(chosen, None)
    return chosen, plan, inputs
