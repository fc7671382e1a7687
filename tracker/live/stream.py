"""Stream :class:`~tracker.live.protocol.Setpoints` to a controller: :func:`stream` -> :class:`StreamResult`.

What the client does (the controller's side is the contract of :mod:`tracker.live.protocol`):

1. connect, ``HELLO`` (``HELLO tracker 1 6 token=...`` with a token; the reply gives the capacity
   and the watchdog), five ``PING`` (the clock offset is that of the exchange with the shortest
   round trip), ``STATUS``: a controller in FAULT is not cleared (result ``fault``: acknowledge it
   at the controller), one ARMED or RUNNING is busy (``error``, and it is not stopped: it may be
   another client's run); a first setpoint that is not in the future of the controller's clock is
   an ``error``. Then ``CLEAR``. A HELLO reply that says ``observer`` (another connection owns the
   controller) and a watchdog below :data:`WATCHDOG_FLOOR_MS` end it there (``error``, BYE only).
2. every tick (``max(1 / MAX_POLL_HZ, min(1 / poll_hz, watchdog / 3))``, so the watchdog never
   starves and STATUS never comes more often than 30 times a second): ``STATUS``, then ``APPEND``
   of the setpoints due up to ``lead_s`` ahead of the execution point (the controller's clock, or
   the first setpoint before it is reached), never more than ``capacity - level``; after the first
   batch, ``START`` at the first setpoint's time. The lines of a batch are taken from the
   :class:`~tracker.live.feed.SetpointFeed` as it goes out: a closed loop may have revised every setpoint
   not sent before (``tracker track --corrections``), never one that was. Setpoint times are sent
   unchanged (they are the controller's clock, UTC); the offset only paces the batches.
3. ``DONE`` with every setpoint sent: ``BYE``, result ``done``.

Deadlines (each an ``error``, after STOP, STATUS, BYE), on this computer's clock plus the offset:
the next setpoint not yet sent is due within one tick (the controller keeps its buffer full, so it
would arrive late); the controller is still ARMED ``end_timeout_s`` after the first setpoint's
time; it has not reached DONE ``end_timeout_s`` after the last setpoint's time.

Endings (``StreamResult.reason`` and exit status): ``done`` 0; ``fault`` 1 (the controller
reported FAULT); ``error`` 1 (an ``ERR`` other than a first FULL, a reply timeout, a garbage reply,
STOPPED or IDLE while streaming, an underrun: DONE before every setpoint was sent, or a deadline);
``lost`` 1 (the connection broke and could not be resumed); ``interrupted`` 130 (``stop_event``;
with :func:`tracker.live.interrupt.stop_on_signals`, ``Interrupt.exit_status`` gives 130 for SIGINT
and 143 for SIGTERM).
After FAULT, an ``ERR``, an unexpected state or a deadline the client sends STOP, STATUS and BYE;
after a timeout or garbage it only closes (the controller's watchdog stops it). Interrupted while
the connection is down, it cannot send STOP: the watchdog stops the controller.

``ERR FULL`` is resolved once per batch: STATUS, then the batch cut to the free space is retried.

A lost connection (closed or reset; not a timeout) is retried at once, then with back-off from
50 ms doubling to 1 s, for up to ``reconnect_s``; then HELLO and STATUS. If the controller is ARMED
or RUNNING, it holds or has executed ``count(time <= status t_ns) + level`` setpoints: that must be
between those acknowledged and those sent, and streaming resumes right after them (a batch whose
``OK`` was lost is not sent again, one the controller dropped is). IDLE before START resumes from
its level. Anything else (STOPPED by the watchdog, IDLE after START, DONE with setpoints not
acknowledged) cannot be resumed: result ``lost`` with the controller's last state. A HELLO answered
``observer`` while reconnecting is retried like a refused connection (the controller has not yet
seen the old connection close, which still owns it); the token is sent again.
"""

from dataclasses import dataclass
import threading
import time

import numpy as np

from tracker.exceptions import ConfigError
from tracker.live.feed import SetpointFeed
from tracker.live.link import Link, NotOwner
from tracker.live.protocol import (
    DEFAULT_PORT,
    ConnectionLost,
    ControllerError,
    ProtocolError,
    RejectedError,
    ReplyTimeout,
    Setpoints,
    Status,
)

EXIT_STATUS = {"done": 0, "fault": 1, "error": 1, "lost": 1, "interrupted": 130}
PINGS = 5
BACKOFF_FIRST_S = 0.05
BACKOFF_MAX_S = 1.0
# The lowest watchdog this client accepts. It polls three times per watchdog period; below ~100 ms
# that is a STATUS every < 33 ms, and a pause of this process of a few tens of ms (a garbage
# collection, the recording's flush, the scheduler of a busy 2-core machine, a slow reply) would
# let the watchdog stop a healthy run, while the STATUS traffic grows as 3 / watchdog (a 1 ms
# watchdog: 3000 a second). A controller that advertises less is refused at HELLO, not clamped:
# polling slower than it asks would be certain to starve its watchdog.
WATCHDOG_FLOOR_MS = 100
MAX_POLL_HZ = 30.0  # STATUS at most this often: 1 / 30 s = WATCHDOG_FLOOR_MS / 3
END_TIMEOUT_S = 5.0  # the default bound on ARMED past the first setpoint and on DONE past the last


@dataclass(frozen=True)
class StreamResult:
    """How a stream ended: ``reason`` (done fault error interrupted lost), a one-line ``message``, the last Status."""

    reason: str
    message: str
    status: Status | None  # the controller's last STATUS reply
    sent: int = 0  # setpoints the controller accepted (and holds or executed)
    batches: int = 0  # APPEND batches accepted
    resent: int = 0  # setpoint lines transmitted again after the controller dropped them
    reconnects: int = 0
    statuses: int = 0  # STATUS replies received
    offset_ns: int | None = None  # controller clock - ours
    round_trip_ns: int | None = None
    error: ControllerError | None = None
    controller: str | None = None  # the name the controller gave in its HELLO reply (None: no handshake)
    capacity: int | None = None
    watchdog_ms: int | None = None

    @property
    def exit_status(self):
        """0 done, 130 interrupted, 1 otherwise."""
        return EXIT_STATUS[self.reason]


def estimate_offset_ns(sent_ns, controller_ns, received_ns):
    """Return ``(offset_ns, round_trip_ns)`` from PING exchanges: controller - ours, at the shortest round trip.

    >>> estimate_offset_ns([0, 100], [1050, 1120], [100, 130])
    (1005, 30)
    """
    sent_ns, controller_ns, received_ns = (np.asarray(a, dtype=np.int64) for a in (sent_ns, controller_ns,
                                                                                  received_ns))
    round_trip_ns = received_ns - sent_ns
    best = int(np.argmin(round_trip_ns))
    midpoint_ns = sent_ns[best] + round_trip_ns[best] // 2
    return int(controller_ns[best] - midpoint_ns), int(round_trip_ns[best])


def describe(status):
    """Return a few words for a Status: ``RUNNING at 1797...000 level 200`` (``fault X`` if any)."""
    if status is None:
        return "nothing (no STATUS received)"
    return (f"{status.state} at {status.time_ns} level {status.level}"
            + (f" fault {status.fault}" if status.fault else ""))


class _End(Exception):
    def __init__(self, reason, message, error=None):
        super().__init__(message)
        self.reason, self.message, self.error = reason, message, error


def stream(setpoints, host, port=DEFAULT_PORT, *, lead_s=2.0, poll_hz=4.0, reply_timeout_s=2.0, reconnect_s=10.0,
           end_timeout_s=END_TIMEOUT_S, token=None, start_ns=None, stop_event=None, on_sent=None, on_sending=None,
           on_status=None, on_event=None, on_clock=None):
    """Return the :class:`StreamResult` of streaming ``setpoints`` to the controller at ``host:port``.

    ``setpoints``: a :class:`~tracker.live.protocol.Setpoints`, or a :class:`~tracker.live.feed.SetpointFeed`
    whose setpoints not yet sent a closed loop may revise while the stream goes (each batch is taken from it
    as it is sent, with the same lead, deadlines and resumption). ``start_ns`` shifts a Setpoints so its
    first setpoint is at that controller time (default: the setpoints' own times). ``end_timeout_s`` bounds
    ARMED past the first setpoint and the wait for DONE past the last; ``token`` is sent with HELLO (see
    :mod:`tracker.live.link`). ``stop_event`` (a threading.Event, e.g. set by a signal handler) makes it send
    STOP and BYE and return ``interrupted``. Callbacks: ``on_sent(sent_at_ns, first_index, stop_index)`` per
    accepted batch, ``on_sending(sent_at_ns)`` when a batch goes out and ``on_sending(None)`` once
    its fate is known (accepted, refused, or settled after a reconnection: a recording holds its
    time open meanwhile), ``on_status(received_at_ns, Status)`` per STATUS reply (our clock, ns),
    ``on_event(level, text)`` with level ``info``, ``warning`` or ``error``, ``on_clock(offset_ns,
    round_trip_ns, tick_s)`` once the controller's clock offset is known (and the poll's period). Controller
    problems end the stream (never raise); bad arguments raise ConfigError.
    """
    if not isinstance(setpoints, (Setpoints, SetpointFeed)):
        raise ConfigError("setpoints: expected a tracker.live.protocol.Setpoints or a tracker.live.feed.SetpointFeed")
    if isinstance(setpoints, SetpointFeed) and start_ns is not None:
        raise ConfigError("start_ns: a SetpointFeed is streamed at its own times")
    for name, value, low in (("lead_s", lead_s, 0.0), ("reply_timeout_s", reply_timeout_s, 0.0),
                             ("end_timeout_s", end_timeout_s, 0.0)):
        if not value > low:
            raise ConfigError(f"{name}: must be > {low:g}, got {value}")
    if not 2.0 <= poll_hz <= MAX_POLL_HZ:
        raise ConfigError(f"poll_hz: must be within [2, {MAX_POLL_HZ:g}] (the STATUS poll also feeds the watchdog; "
                          f"more than {MAX_POLL_HZ:g} a second only loads the controller), got {poll_hz}")
    if not reconnect_s >= 0.0:
        raise ConfigError(f"reconnect_s: must be >= 0, got {reconnect_s}")
    if start_ns is not None:
        setpoints = setpoints.shifted(start_ns)
    if isinstance(setpoints, Setpoints):
        setpoints = SetpointFeed(setpoints)
    streamer = _Streamer(setpoints, host, port, lead_s, poll_hz, reply_timeout_s, reconnect_s, end_timeout_s, token,
                         stop_event, on_sent, on_sending, on_status, on_event, on_clock)
    return streamer.run()


class _Streamer:
    def __init__(self, setpoints, host, port, lead_s, poll_hz, reply_timeout_s, reconnect_s, end_timeout_s, token,
                 stop_event, on_sent, on_sending, on_status, on_event, on_clock):
        self.sp = setpoints  # a SetpointFeed: each batch's lines are taken (and frozen) as it is sent
        self.time_ns = setpoints.time_ns
        self.host, self.port = host, port
        self.lead_ns = int(lead_s * 1e9)
        self.poll_s = 1.0 / poll_hz
        self.reply_timeout_s = reply_timeout_s
        self.reconnect_s = reconnect_s
        self.end_timeout_ns = int(end_timeout_s * 1e9)
        self.token = token
        self.stop_event = stop_event or threading.Event()
        self.on_sent = on_sent or (lambda sent_at_ns, first, stop: None)
        self.on_sending = on_sending or (lambda sent_at_ns: None)
        self.on_status = on_status or (lambda received_at_ns, status: None)
        self.on_event = on_event or (lambda level, text: None)
        self.on_clock = on_clock or (lambda offset_ns, round_trip_ns, tick_s: None)
        self.link = None
        self.name, self.capacity, self.watchdog_ms = None, None, None
        self.offset_ns, self.round_trip_ns = None, None
        self.next = 0  # setpoints [0, next) the controller holds or has executed
        self.pending = None  # stop index of a batch sent whose reply is outstanding
        self.pending_sent_at_ns = None
        self.high = 0  # setpoint lines [0, high) were transmitted at least once
        self.started = False
        self.level = 0
        self.status = None
        self.batches = self.resent = self.reconnects = self.statuses = 0

    def run(self):
        try:
            self._open()
            self._loop()
        except _End as end:
            if self.link is not None:  # an end decided before streaming (FAULT, busy, late): still say BYE
                self._bye()
            return self._result(end.reason, end.message, end.error)
        except ControllerError as exc:
            if self.link is not None and not isinstance(exc, (ReplyTimeout, ProtocolError, ConnectionLost)):
                if self.name is None:  # refused at the first HELLO (a token): never ours to STOP
                    self._bye()
                else:
                    self._stop_and_bye()
            return self._result("error", str(exc), exc)
        finally:
            if self.link is not None:
                self.link.close()

    def _result(self, reason, message, error=None):
        self.on_sending(None)  # whatever was in flight is settled now: it is not coming back
        self.on_event({"done": "info", "interrupted": "warning"}.get(reason, "error"), message)
        return StreamResult(reason, message, self.status, self.next, self.batches, self.resent, self.reconnects,
                            self.statuses, self.offset_ns, self.round_trip_ns, error, self.name, self.capacity,
                            self.watchdog_ms)

    # -- phases ----------------------------------------------------------------------------------

    def _open(self):
        self.link = Link.open(self.host, self.port, self.reply_timeout_s, self.token)
        try:
            self.name, self.capacity, self.watchdog_ms = self.link.hello()
        except NotOwner as exc:
            self.name = exc.name
            raise _End("error", str(exc), exc) from None
        except RejectedError as exc:
            if exc.code == "STATE" and exc.text.startswith("authentication"):
                raise RejectedError(exc.code, exc.text, f"{exc} (the controller needs its token: "
                                    + ("this one is not it" if self.token else "none was given") + ")") from None
            raise
        self.on_event("info", f"connected to {self.name} at {self.link.where} (capacity {self.capacity}, "
                              f"watchdog {self.watchdog_ms} ms)")
        self._check_watchdog()
        pings = [self.link.ping() for _ in range(PINGS)]
        self.offset_ns, self.round_trip_ns = estimate_offset_ns(*zip(*pings))
        self.on_event("info", f"controller clock offset {self.offset_ns / 1e6:+.3f} ms "
                              f"(round trip {self.round_trip_ns / 1e6:.3f} ms)")
        self.on_clock(self.offset_ns, self.round_trip_ns, self.tick_s)
        if abs(self.offset_ns) > 1e9:
            self.on_event("warning", f"the controller's clock is {self.offset_ns / 1e9:+.3f} s from ours; setpoint "
                                     "times are the controller's and are sent unchanged")
        status = self._poll()
        if status.state == "FAULT":
            self._stop_and_bye()
            raise _End("fault", f"controller {self.name} is in FAULT ({status.fault}); acknowledge it at the "
                                "controller first")
        if status.state in ("ARMED", "RUNNING"):
            raise _End("error", f"controller {self.name} is busy ({status.state}); STOP it first")
        ahead_ns = int(self.time_ns[0]) - self._controller_now()
        if ahead_ns <= 0:
            raise _End("error", f"the first setpoint is {-ahead_ns / 1e9:.3f} s in the past on the controller's "
                                "clock (shift the trajectory with start_ns)")
        covered_s = (self.time_ns[min(self.capacity, len(self.sp)) - 1] - self.time_ns[0]) / 1e9
        if self.capacity < len(self.sp) and covered_s < self.lead_ns / 1e9:
            self.on_event("warning", f"the controller's capacity ({self.capacity}) holds only {covered_s:.3f} s: "
                                     "that is the lead")
        self.link.clear()

    def _check_watchdog(self, running=False):
        """Refuse a watchdog too short to feed (WATCHDOG_FLOOR_MS); set the tick from the one given.

        ``running``: on a reconnection, where the controller may be executing this run (STOP it)."""
        if self.watchdog_ms < WATCHDOG_FLOOR_MS:
            if running:
                self._stop_and_bye()
            raise _End("error", f"controller {self.name} advertises a watchdog of {self.watchdog_ms} ms, below the "
                                f"{WATCHDOG_FLOOR_MS} ms this client can feed (three STATUS per watchdog period, "
                                f"at most {MAX_POLL_HZ:g} a second); configure it to {WATCHDOG_FLOOR_MS} ms or more")
        self.tick_s = max(1.0 / MAX_POLL_HZ, min(self.poll_s, self.watchdog_ms / 3000))

    def _loop(self):
        next_tick = time.monotonic()
        while True:
            if self.stop_event.is_set():
                said = "STOP and BYE sent" if self._stop_and_bye() else "STOP could not be sent"
                raise _End("interrupted", f"interrupted: {said} to {self.name} (controller {describe(self.status)})")
            try:
                self._tick()
            except ConnectionLost as exc:
                self._reconnect(exc)
                next_tick = time.monotonic()
                continue
            next_tick += self.tick_s
            delay = next_tick - time.monotonic()
            if delay < 0:  # late (a slow reply): keep the cadence from now rather than bursting
                next_tick, delay = time.monotonic(), 0.0
            self.stop_event.wait(delay)

    def _tick(self):
        self._judge(self._poll())
        self._append_due()
        if not self.started and self.next > 0:
            self.link.start(int(self.time_ns[0]))
            self.started = True
            self.on_event("info", f"started at {int(self.time_ns[0])} (first batch of {self.next})")
        self._deadlines()

    def _deadlines(self):
        """Raise _End (after STOP, STATUS, BYE) when the controller is behind a bound of the module docstring."""
        now_ns, n, status = self._controller_now(), len(self.sp), self.status
        message = None
        if self.next < n and int(self.time_ns[self.next]) <= now_ns + int(self.tick_s * 1e9):
            due_s = (int(self.time_ns[self.next]) - now_ns) / 1e9
            message = (f"setpoints would arrive late: setpoint {self.next + 1} of {n} is due in {due_s:.3f} s and "
                       f"controller {self.name} has no room for it (level {status.level} of capacity "
                       f"{self.capacity}, {status.state})")
        elif status.state == "ARMED" and now_ns > int(self.time_ns[0]) + self.end_timeout_ns:
            message = (f"controller {self.name} is still ARMED {(now_ns - int(self.time_ns[0])) / 1e9:.3f} s after "
                       f"the first setpoint's time (the bound is {self.end_timeout_ns / 1e9:g} s)")
        elif now_ns > int(self.time_ns[-1]) + self.end_timeout_ns:
            message = (f"controller {self.name} has not reached DONE {self.end_timeout_ns / 1e9:g} s after the last "
                       f"setpoint's time ({describe(status)})")
        if message is not None:
            said = "STOP, STATUS and BYE sent" if self._stop_and_bye() else "STOP could not be sent"
            raise _End("error", f"{message}; {said}")

    def _judge(self, status):
        """Raise _End when the status ends the stream."""
        state, n = status.state, len(self.sp)
        if state == "FAULT":
            self._stop_and_bye()
            raise _End("fault", f"controller {self.name} reported FAULT ({status.fault}) after {self.next} of {n} "
                                "setpoints")
        if not self.started:
            if state != "IDLE":
                self._stop_and_bye()
                raise _End("error", f"controller {self.name} went {state} before START ({describe(status)})")
            return
        if state == "DONE":
            if self.next == n:
                self._bye()
                raise _End("done", f"controller {self.name} executed all {n} setpoints ({self.batches} batches, "
                                   f"{self.reconnects} reconnections)")
            self._stop_and_bye()
            raise _End("error", f"controller {self.name} ran out of setpoints (underrun) after {self.next} of {n}")
        if state in ("STOPPED", "IDLE"):
            self._stop_and_bye()
            raise _End("error", f"controller {self.name} is {state}" + (f" (fault {status.fault})" if status.fault
                                                                         else "") + f" after {self.next} of {n}")

    def _append_due(self):
        execution_ns = max(self._controller_now(), int(self.time_ns[0]))
        stop = int(np.searchsorted(self.time_ns, execution_ns + self.lead_ns, side="right"))
        stop = min(stop, self.next + self.capacity - self.level, len(self.sp))
        for attempt in (1, 2):
            if stop <= self.next:
                return
            first = self.next
            self.pending = stop
            self.resent += max(0, min(stop, self.high) - first)
            self.high = max(self.high, stop)
            sent_at_ns = self.pending_sent_at_ns = time.time_ns()
            self.on_sending(sent_at_ns)
            try:
                self.level = self.link.append(self.sp.lines(first, stop), stop - first)
            except RejectedError as exc:
                self.pending = None
                self.on_sending(None)
                if exc.code == "STATE":  # the controller changed state since the last STATUS (FAULT, watchdog)
                    self._judge(self._poll())
                if exc.code != "FULL" or attempt == 2:
                    raise
                self.on_event("warning", f"{exc}; retrying with the level of a fresh STATUS")
                self._judge(self._poll())
                stop = min(stop, self.next + self.capacity - self.level)
                continue
            self.pending = None
            self.batches += 1
            self.next = stop
            self.on_sent(sent_at_ns, first, stop)
            self.on_sending(None)
            return

    def _reconnect(self, lost):
        self.link.close()
        self.link = None
        self.on_event("warning", f"{lost}; reconnecting for up to {self.reconnect_s:g} s")
        deadline = time.monotonic() + self.reconnect_s
        delay, last = BACKOFF_FIRST_S, lost
        while True:
            if self.stop_event.is_set():
                raise _End("interrupted", f"interrupted while reconnecting (controller last reported "
                                          f"{describe(self.status)})")
            try:
                self.link = Link.open(self.host, self.port, self.reply_timeout_s, self.token)
                self.name, self.capacity, self.watchdog_ms = self.link.hello()
                self._check_watchdog(running=True)
                status = self._poll()
                break
            except (RejectedError, ProtocolError):
                raise
            except ControllerError as exc:  # NotOwner included: the old connection still owns it
                last = exc
                if self.link is not None:
                    self.link.close()
                    self.link = None
            if time.monotonic() + delay > deadline:
                raise _End("lost", f"connection lost and not re-established within {self.reconnect_s:g} s ({last}); "
                                   f"controller last reported {describe(self.status)}", last)
            self.stop_event.wait(delay)
            delay = min(2 * delay, BACKOFF_MAX_S)
        self.reconnects += 1
        self._resume(status)

    def _resume(self, status):
        state = status.state
        if state == "FAULT":
            self._stop_and_bye()
            raise _End("fault", f"reconnected, but controller {self.name} is in FAULT ({status.fault})")
        low = self.next
        high = self.pending if self.pending is not None else self.next
        if state in ("ARMED", "RUNNING") or (state == "DONE" and self.started and low == len(self.sp)):
            held = int(np.searchsorted(self.time_ns, status.time_ns, side="right")) + status.level
            held = min(held, len(self.sp)) if state == "DONE" else held
            started = True
        elif state == "IDLE" and not self.started:
            held, started = status.level, False
        else:
            self._stop_and_bye()
            raise _End("lost", f"reconnected, but controller {self.name} is {describe(status)}: cannot resume")
        if not low <= held <= high:
            self._stop_and_bye()
            raise _End("lost", f"reconnected, but controller {self.name} holds {held} setpoints where {low}..{high} "
                               "were expected: cannot resume")
        if held > low:  # the batch in flight was kept, only its OK was lost
            self.batches += 1
            self.on_sent(self.pending_sent_at_ns, low, held)
        self.on_sending(None)
        self.next, self.pending, self.started, self.level = held, None, started, status.level
        self.on_event("info", f"resumed after setpoint {held} of {len(self.sp)} (controller {describe(status)})")

    # -- small steps -----------------------------------------------------------------------------

    def _controller_now(self):
        return time.time_ns() + self.offset_ns

    def _poll(self):
        status = self.link.status()
        self.on_status(time.time_ns(), status)
        self.status, self.level = status, status.level
        self.statuses += 1
        return status

    def _bye(self):
        try:
            self.link.bye()
        except ControllerError:
            pass
        self.link = None

    def _stop_and_bye(self):
        """Best effort: STOP, a last STATUS, BYE; return whether the STOP was acknowledged."""
        if self.link is None:
            return False
        stopped = False
        try:
            self.link.stop()
            stopped = True
            self._poll()
        except ControllerError:
            pass
        self._bye()
        return stopped
