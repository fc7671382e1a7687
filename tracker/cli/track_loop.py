"""``tracker track --corrections``: the camera link and the closed loop, wired to a run.

:class:`Corrections` holds what a run with a camera adds (:mod:`tracker.live.corrections`, the server;
:mod:`tracker.live.loop`, the loop; :mod:`tracker.live.correction_record`, its channels): it is built once
the plan and the run's timeline are known (the camera's HELLO reply says how the run's clock shows the
sky), listens before the stream starts, and is closed after it.
"""

from tracker.cli.common import warn
from tracker.exceptions import ConfigError

DEFAULT_CORRECTIONS_PORT = 5152
DEFAULT_CORRECTIONS = f"127.0.0.1:{DEFAULT_CORRECTIONS_PORT}"


def parse_corrections(text):
    """Return ``(host, port)`` of ``--corrections``: ``PORT`` (loopback), ``HOST:PORT`` or ``[IPV6]:PORT``.

    >>> parse_corrections("5152"), parse_corrections("[::1]:0")
    (('127.0.0.1', 5152), ('::1', 0))
    """
    from tracker.live.protocol import parse_address

    if text.isdigit():
        text = f"127.0.0.1:{text}"
    try:
        return parse_address(text, DEFAULT_CORRECTIONS_PORT)
    except ConfigError as exc:
        raise ConfigError(f"--corrections: {exc}") from None


class Corrections:
    """The closed loop of one run (module docstring). ``chosen``, ``plan``, ``inputs``: the plan's; ``timeline``
    the run's; ``feed`` the :class:`~tracker.live.feed.SetpointFeed` it streams; ``echo(level, text)`` the
    terminal."""

    def __init__(self, address, chosen, plan, inputs, timeline, feed, *, lead_s, forced, echo):
        from tracker.live.correction_record import CorrectionRecorder
        from tracker.live.corrections import CorrectionsServer
        from tracker.live.loop import CorrectionLoop
        from tracker.plan.correction import BiasFilter, PredictedSky, prior_sigma_from_region
        from tracker.plan.regeneration import LoopPlan

        self.host, self.port = address
        settings = chosen.config.acquisition
        t = plan.trajectory
        first, last = int(t.time_ns[t.track.start]), int(t.time_ns[t.track.stop - 1])
        sky = PredictedSky.of(chosen.observation, plan.origin_utc, first, last, inputs.pointing_settings,
                              step_s=inputs.plan_settings.geometry_step_s)
        loop_plan = LoopPlan.of(plan, inputs.hexapod, inputs.station, sky)
        entry = float(sky.offset_s([first])[0])
        acquire = plan.acquisition
        prior = prior_sigma_from_region(sky, entry, acquire.region)
        scan_end_ns = None
        if acquire.planned:
            scan_end_ns = int(t.time_ns[min(acquire.start + acquire.samples, len(t.time_ns) - 1)])
        self.recorder = CorrectionRecorder(lambda: self.loop.now_ns(), echo)
        self.server = CorrectionsServer(self.host, self.port, (timeline.plan_start_ns, timeline.run_start_ns,
                                                               timeline.speed),
                                        clock_ns=lambda: self.loop.now_ns(),
                                        max_offset_age_s=settings.max_offset_age_s, on_event=self.recorder.event)
        self.loop = CorrectionLoop(loop_plan, feed, timeline, self.server, BiasFilter(sky, prior, entry), settings,
                                   self.recorder, lead_s=lead_s, forced=forced, scan_end_ns=scan_end_ns)
        self.prior_sigma = prior
        host, port = self.server.address[:2]
        self.where = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
        from tracker.live.protocol import is_loopback

        if not is_loopback(host):
            warn([f"--corrections {self.where}: not a loopback address: anything that reaches it can send offsets "
                  "(the estimator's gate and the re-check before motion still bound what they do)"])

    def start(self):
        self.server.start()
        self.loop.start()
        warn([f"corrections: listening for a camera on {self.where} (HELLO camera 1)"], "note")
        return self

    def close(self):
        self.loop.stop()
        self.server.close()

    def on_status(self, received_at_ns, status):
        self.loop.on_status(received_at_ns, status)

    def on_clock(self, offset_ns, round_trip_ns, tick_s):
        self.loop.on_clock(offset_ns, round_trip_ns, tick_s)

    def summary(self):
        """The ``corrections`` block of ``--json`` and of the ``track`` metadata record."""
        s = self.loop.summary()
        s["address"] = self.where
        s["prior_sigma"] = {"time_bias_s": self.prior_sigma[0], "cross_track_m": self.prior_sigma[1]}
        return s


def describe(summary):
    """The text lines of a run's corrections (its :meth:`Corrections.summary`)."""
    counts, camera, e = summary["counts"], summary["camera"], summary["estimate"]
    lock = summary["lock"]
    lines = []
    if lock is None:
        lines.append(f"Corrections ({summary['address']}): no lock ({camera['offsets']} OFFSET, "
                     f"{camera['nosignals']} NOSIGNAL received; {counts['scans']} scans laid).")
        return lines
    lines.append(f"Corrections ({summary['address']}): lock at t = {lock['t_s']:.3f} s of the run "
                 f"({lock['sky_t_s']:.3f} s of the pass); time bias {e['time_bias_s'] * 1e3:+.2f} ms "
                 f"(1 sigma {e['sigma_time_bias_s'] * 1e3:.2f}), cross-track {e['cross_track_m']:+.1f} m "
                 f"(1 sigma {e['sigma_cross_track_m']:.1f}); actuators' lag {summary['lag_s'] * 1e3:.1f} ms.")
    unused = {k: v for k, v in counts.items() if k in ("stale", "future", "outside_field", "rejected", "no_pose",
                                                       "not_running") and v}
    lines.append(f"Offsets: {counts['used']} used of {camera['offsets']} OFFSET ({camera['nosignals']} NOSIGNAL)"
                 + (": not used " + ", ".join(f"{k} {v}" for k, v in unused.items()) if unused else "")
                 + f"; camera errors {camera['errors']}; regenerations {counts['regenerations']} "
                   f"({counts['refused']} refused); losses {counts['losses']}; scans {counts['scans']}.")
    return lines

