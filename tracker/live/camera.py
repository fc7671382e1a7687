"""``tracker camera-sim``'s run: a simulated tracking camera between a controller and a corrections server.

Two connections, both as a client:

- **the corrections server** (``tracker track --corrections``), the line protocol of
  :mod:`tracker.live.camera_link`: ``HELLO camera 1`` gives the run's timeline (a time ``t`` on the
  controller's clock shows the sky at ``S + (t - T0) K``); every frame is then reported, ``latency``
  after its exposure's mid-time: ``OFFSET t_ns dx dy sigma`` when the target is in the field of view,
  ``NOSIGNAL t_ns`` otherwise;
- **the controller** (the setpoint protocol, :mod:`tracker.live.protocol`) as an *observer*: ``HELLO``
  must be answered ``... observer`` (the streaming client owns the controller; a reply that would make
  the camera the owner is left at once with ``BYE``, and retried, so that the camera never holds the
  controller), five ``PING`` for the clock offset, then ``STATUS`` at every exposure (and before a
  report whose exposure no STATUS follows yet): the legs' actual lengths at the controller's times.

Per frame (:mod:`tracker.plan.camera`): the lengths at the exposure's mid-time (linear between the
STATUS replies around it), the pose by forward kinematics, the camera frame through the mount, the true
satellite's directions at the instant of the pass the frame shows (:class:`tracker.sky.truth.TrueSky`,
evaluated for a block of upcoming exposures at once), the offsets, the noise (seeded), the report.
What each frame saw is kept (:class:`FrameLog`) for ``/pointing/residual``.

Robustness: either link lost is reconnected with back-off (50 ms doubling to 1 s) for ``reconnect_s``;
frames without a pose (no STATUS within :data:`STALE_STATUS_NS` of the exposure, forward kinematics
that fails) or without a link are counted, not sent. A ``stop_event`` (SIGINT/SIGTERM) ends the run
with ``BYE`` on both links. Endings (:attr:`CameraResult.reason`): ``duration`` (``duration_s``
elapsed) and ``closed`` (the corrections server went away and did not come back within
``reconnect_s``: the end of its run) exit 0; ``interrupted`` 130/143; ``lost`` (the controller did not
come back) and ``error`` (a server that breaks the protocol) 1. Nothing answering at the start within
``connect_s`` is a :class:`~tracker.exceptions.TrackerError` (exit 2).
"""

from collections import deque
from dataclasses import dataclass, field
import threading
import time

import numpy as np

from tracker.exceptions import TrackerError
from tracker.live.camera_link import (
    CorrectionsError,
    CorrectionsGarbage,
    CorrectionsLink,
    CorrectionsLost,
    CorrectionsRefused,
)
from tracker.live.link import Link
from tracker.live.protocol import (
    ControllerError,
    ProtocolError,
    RejectedError,
    format_hello,
    parse_hello_reply_role,
    parse_ok,
)
from tracker.live.stream import estimate_offset_ns
from tracker.plan.camera import (
    camera_axes_enu,
    camera_offsets_rad,
    in_field,
    lengths_at,
    measured_offsets_rad,
    off_axis_rad,
    pointed_poses,
    sky_instants_ns,
)

NS_PER_S = 1_000_000_000
PINGS = 5
BACKOFF_FIRST_S = 0.05
BACKOFF_MAX_S = 1.0
STALE_STATUS_NS = 250_000_000  # an exposure this far past the last STATUS has no pose (the controller is away)
BEHIND_NS = 500_000_000  # exposures this late (the process was paused) are skipped, not caught up
HISTORY = 512  # STATUS replies kept for the interpolation
# the true directions are computed for this much of upcoming exposures at once: a block of 20 costs what one
# exposure alone does, 3 ms (benchmarks/bench_camera.py)
TRUTH_BLOCK_S = 1.0
EXIT_STATUS = {"duration": 0, "closed": 0, "interrupted": 130, "lost": 1, "error": 1}
SENT = ("offset", "nosignal", "unsent", "refused")  # what became of a frame's report (FrameLog.sent codes)


@dataclass(frozen=True)
class CameraLinks:
    """Where the camera connects, and how patiently."""

    controller: tuple  # (host, port)
    corrections: tuple  # (host, port)
    token: str | None = None  # the controller's token (HELLO ... token=), never shown
    reply_timeout_s: float = 2.0
    connect_s: float = 30.0  # the first connection to each, at most this long after the start
    reconnect_s: float = 10.0  # a lost link is retried this long
    duration_s: float | None = None  # end after this long (None: until the server closes, or a signal)


@dataclass
class FrameLog:
    """What every frame with a pose saw (lists, one entry per frame; :meth:`arrays` stacks them)."""

    time_ns: list = field(default_factory=list)  # exposure mid-time, the controller's clock
    sky_ns: list = field(default_factory=list)  # the instant of the pass it shows
    sent_ns: list = field(default_factory=list)  # when its report was sent (the controller's clock; 0: not sent)
    sent: list = field(default_factory=list)  # index into SENT
    residual_rad: list = field(default_factory=list)  # (dx, dy): the true commanded direction in the camera frame
    residual_magnitude_rad: list = field(default_factory=list)  # its angle from the boresight
    receive_rad: list = field(default_factory=list)  # (dx, dy) of the received light: what a perfect camera sees
    measured_rad: list = field(default_factory=list)  # (dx, dy) as measured (noise added)
    in_field: list = field(default_factory=list)
    bracketed: list = field(default_factory=list)  # the exposure lay between two STATUS replies
    receive_enu: list = field(default_factory=list)  # the true received direction (ENU)

    def __len__(self):
        return len(self.time_ns)

    def arrays(self):
        """Return ``{name: array}`` with time on axis 0 (``(0, ...)`` shapes when there is no frame)."""
        shapes = {"residual_rad": (0, 2), "receive_rad": (0, 2), "measured_rad": (0, 2), "receive_enu": (0, 3)}
        out = {}
        for name, values in vars(self).items():
            dtype = np.int64 if name in ("time_ns", "sky_ns", "sent_ns", "sent") else (
                bool if name in ("in_field", "bracketed") else float)
            out[name] = np.array(values, dtype=dtype) if values else np.zeros(shapes.get(name, (0,)), dtype=dtype)
        return out


@dataclass
class CameraResult:
    """How a run ended, and what it did."""

    reason: str  # duration, closed, interrupted, lost, error
    message: str
    frames: FrameLog
    counts: dict  # exposures, offsets, nosignals, unsent, refused, no_pose, skipped
    errors: dict  # ERR code -> count, from the corrections server
    timelines: list  # RunTimeline of each corrections connection
    connections: dict  # controller, corrections: successful connections; owner_refusals
    offset_ns: int | None = None  # the controller's clock minus ours (PING)
    round_trip_ns: int | None = None
    controller: str | None = None  # the controller's name
    events: list = field(default_factory=list)  # (ns on the controller's clock, level, text)
    signum: int | None = None

    @property
    def exit_status(self):
        if self.reason == "interrupted" and self.signum is not None:
            return 128 + self.signum
        return EXIT_STATUS[self.reason]


class _End(Exception):
    def __init__(self, reason, message):
        super().__init__(message)
        self.reason, self.message = reason, message


def run_camera(sky, camera, geometry, base_from_enu, links, *, seed=0, stop_event=None, on_event=None,
               clock_ns=time.time_ns):
    """Run the simulated camera; return its :class:`CameraResult` (never raises for a link's trouble after the
    start; :class:`~tracker.exceptions.TrackerError` when nothing answers at the start within ``connect_s``).

    ``sky`` a :class:`~tracker.sky.truth.TrueSky`, ``camera`` a :class:`~tracker.plan.camera.Camera`,
    ``geometry`` the platform's :class:`~tracker.hexapod.geometry.PlatformGeometry`, ``base_from_enu`` the
    mount's rotation ``(3, 3)``, ``links`` a :class:`CameraLinks`; ``seed`` the noise's;
    ``on_event(level, text)`` (info, warning, error) hears what happens.
    """
    return _Run(sky, camera, geometry, base_from_enu, links, seed, stop_event, on_event, clock_ns).run()


class _Run:
    def __init__(self, sky, camera, geometry, base_from_enu, links, seed, stop_event, on_event, clock_ns):
        self.sky, self.camera, self.geometry, self.links = sky, camera, geometry, links
        self.base_from_enu = np.asarray(base_from_enu, dtype=float)
        self.rng = np.random.default_rng(seed)
        self.stop_event = stop_event or threading.Event()
        self.on_event = on_event or (lambda level, text: None)
        self.clock_ns = clock_ns
        self.started_ns = clock_ns()
        self.frames = FrameLog()
        self.counts = dict.fromkeys(("exposures", "offsets", "nosignals", "unsent", "refused", "no_pose",
                                     "skipped"), 0)
        self.errors = {}
        self.events = []  # (the controller's clock, level, text)
        self.timelines = []
        self.connections = {"controller": 0, "corrections": 0, "owner_refusals": 0}
        self.controller = self.corrections = None
        self.controller_name = None
        self.offset_ns, self.round_trip_ns = 0, None
        self.status_ns, self.status_mm = deque(maxlen=HISTORY), deque(maxlen=HISTORY)
        self.seed_pose = (np.asarray(geometry.home_position_m, dtype=float), np.eye(3))
        self.truth = None  # (first exposure ns, directions of the block)
        self.lost = {"controller": None, "corrections": None}  # since when (our clock), and the next try
        self.retry = {"controller": (0, BACKOFF_FIRST_S), "corrections": (0, BACKOFF_FIRST_S)}
        self.owner_noted = False

    def now_ns(self):
        """The controller's clock, as estimated (ours plus the PING offset)."""
        return self.clock_ns() + self.offset_ns

    def event(self, level, text):
        self.events.append((self.now_ns(), level, text))
        self.on_event(level, text)

    # -- the run ---------------------------------------------------------------------------------

    def run(self):
        try:
            self._first("corrections", self._open_corrections)
            self._first("controller", self._open_controller)
            self._frames()
        except _End as end:
            reason, message = end.reason, end.message
        except StartError:
            raise
        except TrackerError as exc:  # the sky cannot be computed (an OEM's span ended, SGP4 failed): the end
            reason, message = "error", str(exc)
        finally:
            for link in (self.corrections, self.controller):
                if link is not None:
                    self._bye(link)
        level = "info" if reason in ("duration", "closed") else ("warning" if reason == "interrupted" else "error")
        self.event(level, message)
        return CameraResult(reason, message, self.frames, self.counts, self.errors, self.timelines,
                            self.connections, self.offset_ns if self.round_trip_ns is not None else None,
                            self.round_trip_ns, self.controller_name, self.events)

    @staticmethod
    def _bye(link):
        try:
            if isinstance(link, CorrectionsLink):
                link.bye()
            else:
                link.request("BYE", parse_ok)
        except (TrackerError, OSError):
            pass
        finally:
            link.close()

    def _check_end(self):
        if self.stop_event.is_set():
            connected = [name for name, link in (("the corrections server", self.corrections),
                                                 ("the controller", self.controller)) if link is not None]
            raise _End("interrupted", "camera-sim interrupted" + (f": BYE to {' and '.join(connected)}"
                                                                  if connected else " before it was connected"))
        if self.links.duration_s is not None and self.clock_ns() - self.started_ns >= self.links.duration_s * NS_PER_S:
            raise _End("duration", f"camera-sim ran its {self.links.duration_s:g} s")

    def _first(self, which, opener):
        """Connect ``which`` within ``connect_s`` of the start, retrying with back-off; TrackerError if never."""
        deadline_ns = self.started_ns + int(self.links.connect_s * NS_PER_S)
        delay = BACKOFF_FIRST_S
        while True:
            self._check_end()
            try:
                opener()
                return
            except (CorrectionsError, ControllerError, _NotObserver) as exc:
                if isinstance(exc, (CorrectionsGarbage, ProtocolError, RejectedError)) or (
                        isinstance(exc, CorrectionsRefused) and exc.code != "STATE"):  # ERR STATE: another camera
                    raise StartError(f"the {which} at {self._where(which)} does not speak the protocol: {exc}") \
                        from None
                last = exc
            if self.clock_ns() + delay * NS_PER_S > deadline_ns:
                raise StartError(f"no {'corrections server' if which == 'corrections' else 'controller'} answered "
                                   f"at {self._where(which)} within {self.links.connect_s:g} s (the last attempt: "
                                   f"{last})")
            self.stop_event.wait(delay)
            delay = min(2 * delay, BACKOFF_MAX_S)

    def _where(self, which):
        host, port = getattr(self.links, which)
        return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"

    # -- connections -----------------------------------------------------------------------------

    def _open_corrections(self):
        host, port = self.links.corrections
        link = CorrectionsLink.open(host, port, self.links.reply_timeout_s)
        try:
            timeline = link.hello()
        except BaseException:
            link.close()
            raise
        self.corrections = link
        self.timelines.append(timeline)
        self.connections["corrections"] += 1
        self.truth = None  # another run may show another sky
        # Skyfield's window of knots now (0.18 s), not in front of the first frame's report
        self.sky.directions(sky_instants_ns(np.array([self.now_ns()]), timeline.sky_ns, timeline.t0_ns,
                                            timeline.speed))
        self.event("info", f"connected to the corrections server at {link.where}: the sky at "
                           f"{timeline.describe()}")

    def _open_controller(self):
        host, port = self.links.controller
        link = Link.open(host, port, self.links.reply_timeout_s)
        try:
            reply = link.request(format_hello(self.links.token), parse_hello_reply_role, "HELLO")
            if not reply.observer:  # the controller had no owner: leave it free for the streaming client
                self._bye(link)
                self.connections["owner_refusals"] += 1
                if not self.owner_noted:
                    self.event("warning", f"the controller at {link.where} has no owner yet: camera-sim reads "
                                          "STATUS as an observer only, so it left at once and retries")
                    self.owner_noted = True
                raise _NotObserver(f"the controller at {link.where} has no owner (camera-sim reads STATUS as an "
                                   "observer only)")
            pings = [link.ping() for _ in range(PINGS)]
        except BaseException:
            link.close()
            raise
        self.offset_ns, self.round_trip_ns = estimate_offset_ns(*zip(*pings))
        self.controller, self.controller_name = link, reply.name
        self.connections["controller"] += 1
        self._poll()  # a STATUS before the first exposure: its lengths are then between two replies
        self.event("info", f"observing {reply.name} at {link.where} (clock offset {self.offset_ns / 1e6:+.3f} ms, "
                           f"round trip {self.round_trip_ns / 1e6:.3f} ms)")

    def _lose(self, which, exc):
        link = getattr(self, which)
        if link is not None:
            link.close()
            setattr(self, which, None)
        if self.lost[which] is None:
            self.lost[which] = self.clock_ns()
            self.retry[which] = (self.clock_ns(), BACKOFF_FIRST_S)
            self.event("warning", f"{exc}: reconnecting for up to {self.links.reconnect_s:g} s")

    def _reconnect(self, which):
        """Try to bring a lost link back (when its back-off allows); end the run once ``reconnect_s`` is over."""
        at_ns, delay = self.retry[which]
        now = self.clock_ns()
        if now < at_ns:
            return
        try:
            (self._open_corrections if which == "corrections" else self._open_controller)()
            self.lost[which] = None
            return
        except CorrectionsGarbage as exc:
            raise _End("error", f"the corrections server broke the protocol: {exc}") from None
        except (CorrectionsError, ControllerError, _NotObserver) as exc:
            last = exc
        if now - self.lost[which] >= self.links.reconnect_s * NS_PER_S:
            if which == "corrections":
                raise _End("closed", f"the corrections server at {self._where(which)} went away and did not come "
                                     f"back within {self.links.reconnect_s:g} s ({last})")
            raise _End("lost", f"the controller at {self._where(which)} was lost and did not come back within "
                               f"{self.links.reconnect_s:g} s ({last})")
        self.retry[which] = (now + int(delay * NS_PER_S), min(2 * delay, BACKOFF_MAX_S))

    # -- frames ----------------------------------------------------------------------------------

    def _frames(self):
        period, latency = self.camera.period_ns, self.camera.latency_ns
        next_exposure = (self.now_ns() // period + 1) * period
        pending = deque()  # exposures whose report is not yet due
        while True:
            self._check_end()
            for which in ("corrections", "controller"):
                if getattr(self, which) is None:
                    self._reconnect(which)
            now = self.now_ns()
            due = min(next_exposure, pending[0] + latency if pending else next_exposure)
            if due > now:
                self.stop_event.wait(min((due - now) / NS_PER_S, 0.05))
                continue
            if next_exposure <= now:
                if now - next_exposure > BEHIND_NS:  # paused: resume at the next exposure rather than catch up
                    skipped = (now - next_exposure) // period
                    self.counts["skipped"] += int(skipped)
                    next_exposure += skipped * period
                self._poll()
                pending.append(next_exposure)
                self.counts["exposures"] += 1
                next_exposure += period
            while pending and pending[0] + latency <= self.now_ns():
                exposure = pending.popleft()
                if not self.status_ns or self.status_ns[-1] < exposure:
                    self._poll()
                self._report(exposure)

    def _poll(self):
        """One STATUS (if the controller is connected): the legs' lengths at the controller's time."""
        if self.controller is None:
            return
        try:
            status = self.controller.status()
        except ControllerError as exc:
            self._lose("controller", exc)
            return
        if not self.status_ns or status.time_ns > self.status_ns[-1]:
            self.status_ns.append(status.time_ns)
            self.status_mm.append(status.length_mm)

    def _directions(self, exposure_ns):
        """The true directions at an exposure, from the block of upcoming exposures it belongs to."""
        period = self.camera.period_ns
        if self.truth is not None:
            first, block = self.truth
            k = (exposure_ns - first) // period
            if 0 <= k < len(block.receive_enu) and (exposure_ns - first) % period == 0:
                return block.receive_enu[k], block.target_enu[k]
        count = max(2, int(round(TRUTH_BLOCK_S * self.camera.rate_hz)))
        times = exposure_ns + period * np.arange(count, dtype=np.int64)
        timeline = self.timelines[-1]
        block = self.sky.directions(sky_instants_ns(times, timeline.sky_ns, timeline.t0_ns, timeline.speed))
        self.truth = (exposure_ns, block)
        return block.receive_enu[0], block.target_enu[0]

    def _report(self, exposure_ns):
        """Simulate the frame exposed at ``exposure_ns`` and report it to the corrections server."""
        if not self.status_ns or exposure_ns - self.status_ns[-1] > STALE_STATUS_NS:
            self.counts["no_pose"] += 1
            return
        lengths_mm, bracketed = lengths_at(np.array([exposure_ns]), np.array(self.status_ns),
                                           np.array(self.status_mm))
        position, rotation, converged = pointed_poses(lengths_mm * 1e-3, self.geometry, *self.seed_pose)
        if not converged[0]:
            self.counts["no_pose"] += 1
            return
        self.seed_pose = (position[0], rotation[0])
        axes = camera_axes_enu(rotation, self.base_from_enu)
        receive, target = (v[None] for v in self._directions(exposure_ns))
        seen = bool(in_field(receive, axes, self.camera.fov_rad)[0])
        receive_off = camera_offsets_rad(receive, axes)[0]
        measured = measured_offsets_rad(receive_off[None], self.camera.noise_rad, self.rng)[0]
        sent, sent_ns = self._send(exposure_ns, seen, measured)
        timeline = self.timelines[-1]
        f = self.frames
        f.time_ns.append(int(exposure_ns))
        f.sky_ns.append(int(sky_instants_ns(np.array([exposure_ns]), timeline.sky_ns, timeline.t0_ns,
                                            timeline.speed)[0]))
        f.sent_ns.append(sent_ns)
        f.sent.append(SENT.index(sent))
        f.residual_rad.append(camera_offsets_rad(target, axes)[0])
        f.residual_magnitude_rad.append(float(off_axis_rad(target, axes)[0]))
        f.receive_rad.append(receive_off)
        f.measured_rad.append(measured)
        f.in_field.append(seen)
        f.bracketed.append(bool(bracketed[0]))
        f.receive_enu.append(receive[0])

    def _send(self, exposure_ns, seen, measured):
        """Send the frame's report; return ``(what became of it, when it was sent)``."""
        if self.corrections is None:
            self.counts["unsent"] += 1
            return "unsent", 0
        sent_ns = self.now_ns()
        try:
            if seen:
                self.corrections.offset(exposure_ns, float(measured[0]), float(measured[1]), self.camera.sigma_rad)
            else:
                self.corrections.nosignal(exposure_ns)
        except CorrectionsRefused as exc:
            self.errors[exc.code] = self.errors.get(exc.code, 0) + 1
            self.counts["refused"] += 1
            if self.errors[exc.code] <= 3:
                self.event("warning", str(exc) + (" (further ones are counted)" if self.errors[exc.code] == 3 else ""))
            return "refused", sent_ns
        except CorrectionsGarbage as exc:
            raise _End("error", f"the corrections server broke the protocol: {exc}") from None
        except CorrectionsLost as exc:
            self._lose("corrections", exc)
            self.counts["unsent"] += 1
            return "unsent", 0
        self.counts["offsets" if seen else "nosignals"] += 1
        return ("offset" if seen else "nosignal"), sent_ns


class StartError(TrackerError):
    """Nothing that speaks the protocol answered at an address within ``connect_s`` of the start (exit 2)."""


class _NotObserver(Exception):
    """The controller's HELLO reply would have made the camera its owner."""
