"""The simulated controller without sockets: protocol lines in, reply lines out, six actuators moving.

:class:`ControllerCore` implements the state machine and the command rules of
:mod:`tracker.live.protocol` on its own clock (``clock_ns``, ``time.time_ns`` by default). The
actuators move in fixed steps of ``step_ns`` on the absolute time grid (multiples of step_ns since
the epoch); :meth:`ControllerCore.advance` brings them up to the clock, and every state transition
(ARMED->RUNNING, ->DONE, the watchdog, an injected limit) happens at the first grid time at or after
its threshold. So the motion and the transitions are a function of the clock readings alone.

The transport (:mod:`tracker.live.sim`) calls :meth:`ControllerCore.replies` for every line of a
connection with that connection's :class:`Session`, and :meth:`ControllerCore.disconnect` when the
connection closes; the core keeps which session owns the controller (``owner``), checks the token,
and never holds more of a batch than the free capacity. Its histories (``commands``, ``accepted``)
keep the last ``history`` entries. The core is not thread-safe (the transport serialises the calls).
"""

from collections import deque
from dataclasses import dataclass, field
import math
import re
import time

import numpy as np

from tracker.exceptions import ConfigError
from tracker.live.actuators import NS_PER_S, Actuators, hermite_length_mm
from tracker.live.protocol import (
    AUTH,
    FAULT_LIMIT,
    FAULT_WATCHDOG,
    LEGS,
    MAX_AUTH_FAILURES,
    OWNED_TEXT,
    PROTOCOL_NAME,
    VERSION,
    ProtocolError,
    Status,
    decode_line,
    format_error,
    format_hello_reply,
    format_level_reply,
    format_ok,
    format_pong,
    format_status,
    is_stop,
    parse_command,
    parse_setpoint,
    parse_token,
    tokens_equal,
)

HISTORY = 100_000  # entries kept of the per-command and per-setpoint histories (the last ones)
_NOT_SHOWN = "a line holding the token (not shown)"


@dataclass
class Session:
    """One connection's protocol state: the handshake, its token, and the batch being received or discarded."""

    hello: bool = False  # a successful HELLO (owner or observer)
    authenticated: bool = False  # a valid token was presented (or the controller has none: see ControllerCore)
    auth_failures: int = 0
    batch_size: int = 0  # n of the APPEND being received, 0 outside a batch
    batch: list = field(default_factory=list)  # (arrival_ns, parsed setpoint or ProtocolError)
    discard: int = 0  # lines still to consume unparsed of a batch refused at its APPEND line
    closing: bool = False  # BYE answered (or too many wrong tokens): the transport closes after the reply


def _check_options(capacity, watchdog_ms, lag_s, speed_max_mm_s, acceleration_max_mm_s2, stroke_mm, name, step_ns,
                   history):
    """Raise ConfigError for a simulator option that cannot work."""
    for option, value in (("capacity", capacity), ("watchdog_ms", watchdog_ms), ("step_ns", step_ns),
                          ("history", history)):
        if not (isinstance(value, (int, np.integer)) and value >= 1):
            raise ConfigError(f"{option}: must be an integer >= 1, got {value!r}")
    for option, value in (("speed_max_mm_s", speed_max_mm_s), ("acceleration_max_mm_s2", acceleration_max_mm_s2)):
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"{option}: must be > 0, got {value!r}")
    if not (math.isfinite(lag_s) and lag_s >= 0):
        raise ConfigError(f"lag_s: must be >= 0, got {lag_s!r}")
    low, high = stroke_mm
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise ConfigError(f"stroke_mm: expected (min, max) with min < max, got {stroke_mm!r}")
    if not re.fullmatch(r"[A-Za-z0-9._-]{1,64}", name):
        raise ConfigError(f"name: 1 to 64 of A-Z a-z 0-9 . _ -, got {name!r}")


class ControllerCore:
    """The controller's state, buffer and actuators; every public method first advances to the clock.

    ``token`` (None: no authentication) is what connections must present (:mod:`tracker.live.protocol`);
    ``history`` bounds ``commands`` and ``accepted`` to their last entries; ``owner`` is the
    :class:`Session` that owns the controller, or None.
    """

    def __init__(self, *, capacity=5000, watchdog_ms=500, lag_s=0.02, speed_max_mm_s=100.0,
                 acceleration_max_mm_s2=500.0, stroke_mm=(550.0, 1400.0), initial_length_mm=None,
                 name="tracker-sim", step_ns=1_000_000, clock_ns=time.time_ns, limit_after=None,
                 refuse_batches=None, on_event=None, token=None, history=HISTORY):
        _check_options(capacity, watchdog_ms, lag_s, speed_max_mm_s, acceleration_max_mm_s2, stroke_mm, name, step_ns,
                       history)
        self.token = None if token is None else parse_token(token, "token")
        self.owner = None  # the Session that owns the controller
        self.capacity = int(capacity)
        self.watchdog_ns = int(watchdog_ms) * 1_000_000
        self.watchdog_ms = int(watchdog_ms)
        self.stroke_min_mm, self.stroke_max_mm = (float(v) for v in stroke_mm)
        self.name = name
        self.step_ns = int(step_ns)
        self.clock_ns = clock_ns
        self.limit_after = limit_after  # FAULT LIMIT once this many setpoints were executed
        self.refuse_batches = dict(refuse_batches or {})  # APPEND number (from 1) -> error code
        self.on_event = on_event or (lambda text: None)
        if initial_length_mm is None:
            initial_length_mm = (self.stroke_min_mm + self.stroke_max_mm) / 2
        initial = np.broadcast_to(np.asarray(initial_length_mm, dtype=np.float64), (LEGS,))
        if not ((initial >= self.stroke_min_mm) & (initial <= self.stroke_max_mm)).all():
            raise ConfigError(f"initial_length_mm: must be within the stroke {self.stroke_min_mm:g}.."
                              f"{self.stroke_max_mm:g} mm, got {initial_length_mm}")
        self.actuators = Actuators(initial_length_mm, lag_s=lag_s, speed_max_mm_s=speed_max_mm_s,
                                   acceleration_max_mm_s2=acceleration_max_mm_s2, stroke_min_mm=self.stroke_min_mm,
                                   stroke_max_mm=self.stroke_max_mm, step_s=self.step_ns / NS_PER_S)
        now = self.clock_ns()
        self.sim_ns = now - now % self.step_ns
        self.last_line_ns = now
        self.state = "IDLE"
        self.fault = None
        self.hold_mm = self.actuators.length_mm.copy()
        self.start_ns = None
        self.last_time_ns = None  # the ORDER reference
        self._clear_buffer()
        self.executed = 0  # setpoints executed over the controller's life (for limit_after)
        self.limit_fired = False
        # what the tests and the log look at
        self.setpoint_lines = 0  # setpoint lines received, good or bad, kept or not
        self.batches_seen = 0  # APPEND commands that parsed
        self.accepted = deque(maxlen=history)  # (arrival_ns, time_ns) of the last setpoints kept, in order
        self.commands = deque(maxlen=history)  # (received_ns, verb) of the last commands that parsed

    # -- time ------------------------------------------------------------------------------------

    def advance(self, now_ns=None):
        """Move the actuators and the state machine to the last grid time at or before ``now_ns`` (or the clock)."""
        now_ns = self.clock_ns() if now_ns is None else now_ns
        goal = now_ns - now_ns % self.step_ns
        self._transitions()
        while self.sim_ns < goal:
            end = goal
            event = self._next_event_ns()
            if event is not None:
                end = min(end, max(-(-event // self.step_ns) * self.step_ns, self.sim_ns + self.step_ns))
            grid = np.arange(self.sim_ns + self.step_ns, end + 1, self.step_ns, dtype=np.int64)
            made, hit = self.actuators.follow(self._targets(grid))
            self.sim_ns = int(grid[made - 1])
            if hit and self.state != "FAULT":
                self._brake("FAULT", FAULT_LIMIT, "a leg reached its stroke end")
            self._transitions()

    def _targets(self, grid):
        if self.state == "RUNNING":
            return hermite_length_mm(grid, self._time_ns, self._length_mm, self._velocity_mm_s)
        return np.repeat(self.hold_mm[None], len(grid), axis=0)

    def _next_event_ns(self):
        """Return the earliest threshold of a pending transition, or None."""
        events = []
        if self.state in ("ARMED", "RUNNING"):
            events.append(self.last_line_ns + self.watchdog_ns)
        if self.state == "ARMED":
            events.append(self.start_ns)
        if self.state == "RUNNING":
            events.append(int(self._time_ns[-1]))
            index = self._limit_index()
            if index is not None:
                events.append(int(self._time_ns[index]))
        return min(events) if events else None

    def _limit_index(self):
        """Return the buffer index of the setpoint whose execution trips the injected limit, or None."""
        if self.limit_after is None or self.limit_fired:
            return None
        index = self.limit_after - self.executed - 1
        return index if 0 <= index < len(self._time_ns) else None

    def _transitions(self):
        """Apply every transition due at ``sim_ns``."""
        g = self.sim_ns
        if self.state in ("ARMED", "RUNNING") and g >= self.last_line_ns + self.watchdog_ns:
            self._brake("STOPPED", FAULT_WATCHDOG, f"no line for {self.watchdog_ms} ms")
        if self.state == "ARMED" and g >= self.start_ns:
            self._set_state("RUNNING")
        if self.state == "RUNNING":
            index = self._limit_index()
            if index is not None and g >= self._time_ns[index]:
                self.limit_fired = True
                self._brake("FAULT", FAULT_LIMIT, f"injected: limit after {self.limit_after} setpoints executed")
            elif g >= self._time_ns[-1]:
                self.executed += len(self._time_ns)
                self.hold_mm = self._length_mm[-1].copy()
                self._clear_buffer()
                self._set_state("DONE")

    def _set_state(self, state, fault=None):
        if state != self.state or fault != self.fault:
            self.on_event(f"{self.state} -> {state}" + (f" (fault {fault})" if fault else ""))
        self.state, self.fault = state, fault

    def _brake(self, state, fault, why=""):
        """Stop executing: the legs decelerate to where they can stop and hold; the buffer is emptied."""
        if self.state == "RUNNING":
            self.executed += int(np.searchsorted(self._time_ns, self.sim_ns, side="right"))
        self.hold_mm = self.actuators.stopping_point_mm()
        self.actuators.retarget(self.hold_mm)
        self._clear_buffer()
        self.last_time_ns = None
        self.start_ns = None
        self._set_state(state, fault)
        if why:
            self.on_event(why)

    def _clear_buffer(self):
        self._time_ns = np.zeros(0, dtype=np.int64)
        self._length_mm = np.zeros((0, LEGS))
        self._velocity_mm_s = np.zeros((0, LEGS))

    def level(self):
        """Return the number of buffered setpoints not yet reached at ``sim_ns``."""
        if self.state == "RUNNING":
            return len(self._time_ns) - int(np.searchsorted(self._time_ns, self.sim_ns, side="right"))
        return len(self._time_ns)

    def status(self, now_ns=None):
        """Return the :class:`Status` after advancing to ``now_ns`` (default: the clock)."""
        self.advance(now_ns)
        return Status(self.state, self.sim_ns, self.level(), tuple(self.actuators.length_mm.tolist()), self.fault)

    # -- lines -----------------------------------------------------------------------------------

    def replies(self, session, raw):
        """Return the reply lines (a list, possibly empty) to one line received on ``session``.

        ``raw`` is the line's bytes with its terminator, or None for an overlong line. A line inside a
        batch has no reply until the batch's end; a STOP that ends a batch has two (the APPEND's, the
        STOP's). Only the owner's lines feed the watchdog.
        """
        now = self.clock_ns()
        self.advance(now)
        try:
            if session.closing:  # BYE answered, or too many wrong tokens: the transport closes it
                return []
            return self._line(session, raw, now)
        finally:
            if session is self.owner:
                self.last_line_ns = now

    def receive(self, session, raw):
        """Return the reply to one received line, or None when it has none (inside a batch).

        The lines of :meth:`replies` joined by ``\\n`` (two only for a STOP that ends a batch).
        """
        return "\n".join(self.replies(session, raw)) or None

    def disconnect(self, session):
        """Forget a closed connection: its batch is lost; if it owned the controller, ownership is free."""
        session.batch, session.batch_size, session.discard = [], 0, 0
        if session is self.owner:
            self.owner = None
            self.on_event("the owner's connection closed: the controller has no owner")

    def _line(self, session, raw, now):
        secret = self.token is not None and raw is not None and self.token.encode("ascii") in raw
        if is_stop(raw) and (session.batch_size or session.discard):
            aborted = [self._error("STATE", "batch aborted by STOP")] if session.batch_size else []
            session.batch, session.batch_size, session.discard = [], 0, 0
            self.commands.append((now, "STOP"))
            return aborted + [self._stop(now)]
        if session.discard:  # the lines of a batch refused at its APPEND line: consumed, never parsed
            session.discard -= 1
            self.setpoint_lines += 1
            return []
        if session.batch_size:
            return self._batch_line(session, raw, now, secret)
        try:
            if raw is None:
                raise ProtocolError("line too long")
            command = parse_command(decode_line(raw))
        except ProtocolError as exc:
            return [self._error(exc.code, _NOT_SHOWN if secret else str(exc))]
        self.commands.append((now, command.verb))
        verb, args = command.verb, command.args
        if verb == "BYE":
            session.closing = True
            return [format_ok()]
        if verb == "STOP":  # from anyone, always
            return [self._stop(now)]
        if verb == AUTH:
            return [self._auth(session, args[0])]
        if verb == "APPEND":
            return self._open_batch(session, args[0])
        if verb == "HELLO":
            return [self._hello(session, *args)]
        if not session.hello:
            return [self._error("STATE", "send HELLO first")]
        if verb in ("CLEAR", "START") and session is not self.owner:
            return [self._error("STATE", OWNED_TEXT)]
        return [getattr(self, "_" + verb.lower())(now, *args)]

    def _error(self, code, text):
        self.on_event(f"ERR {code} {text}")
        return format_error(code, text)

    def _hello(self, session, protocol, version, legs, token=None):
        if (protocol, version, legs) != (PROTOCOL_NAME, VERSION, LEGS):
            return self._error("SYNTAX", f"this controller speaks {PROTOCOL_NAME} {VERSION} {LEGS}, "
                                         f"not {protocol} {version} {legs}")
        if token is not None:
            refused = self._auth(session, token)
            if refused != format_ok():
                return refused
        if not session.authenticated and self.token is not None:
            return self._error("STATE", "authentication required")
        session.hello = True
        if self.owner is None:
            self.owner = session
        return format_hello_reply(self.name, self.capacity, self.watchdog_ms, observer=self.owner is not session)

    def _auth(self, session, token):
        """Return the reply to a token (AUTH, or HELLO's field): OK, or the failure that may close the connection."""
        if self.token is None or tokens_equal(token, self.token):
            session.authenticated = True
            return format_ok()
        session.auth_failures += 1
        if session.auth_failures >= MAX_AUTH_FAILURES:
            session.closing = True
        return self._error("STATE", "authentication failed")

    def _clear(self, now):
        if self.state in ("ARMED", "RUNNING"):
            return self._error("STATE", f"CLEAR while {self.state} (STOP first)")
        self._clear_buffer()
        self.last_time_ns = None
        self._set_state("IDLE")
        return format_ok()

    def _start(self, now, start_ns):
        if self.state not in ("IDLE", "DONE"):
            return self._error("STATE", f"START while {self.state}" + (" (CLEAR first)" if self.state in (
                "STOPPED", "FAULT") else ""))
        if not len(self._time_ns):
            return self._error("STATE", "START with an empty buffer")
        if start_ns < now:
            return self._error("LATE", f"start {start_ns} is {(now - start_ns) / 1e6:.3f} ms in the past")
        if start_ns > self._time_ns[0]:
            return self._error("ORDER", f"start {start_ns} is after the first buffered setpoint {self._time_ns[0]}")
        self.start_ns = start_ns
        self._set_state("ARMED")
        return format_ok()

    def _status(self, now):
        return format_status(self.status(now))

    def _stop(self, now):
        if self.state not in ("STOPPED", "FAULT"):  # a second STOP keeps the first one's fault word
            self._brake("STOPPED", None)
        return format_ok()

    def _ping(self, now):
        return format_pong(now)

    # -- batches ---------------------------------------------------------------------------------

    def _open_batch(self, session, n):
        """Return the reply list to ``APPEND n``: empty (the batch is open), or a refusal decided now."""
        self.batches_seen += 1
        refusal = None
        if not session.hello:
            refusal = ("STATE", "send HELLO first")
        elif session is not self.owner:
            refusal = ("STATE", OWNED_TEXT)
        elif self.state in ("STOPPED", "FAULT"):
            refusal = ("STATE", f"APPEND while {self.state} (CLEAR first)")
        elif self.level() + n > self.capacity:
            refusal = ("FULL", f"batch of {n} does not fit: level {self.level()} of {self.capacity}")
        if refusal is not None:  # its n lines are consumed unparsed: memory is bounded by the capacity
            session.discard = n
            return [self._error(*refusal)]
        session.batch_size = n
        session.batch = []
        return []

    def _batch_line(self, session, raw, now, secret=False):
        self.setpoint_lines += 1
        try:
            if raw is None:
                raise ProtocolError("line too long")
            parsed = parse_setpoint(decode_line(raw))
        except ProtocolError as exc:
            parsed = ProtocolError(_NOT_SHOWN) if secret else exc
        session.batch.append((now, parsed))
        if len(session.batch) < session.batch_size:
            return []
        batch, session.batch, session.batch_size = session.batch, [], 0
        return [self._append(batch, now)]

    def _append(self, batch, now):
        """Return the reply to a complete batch, keeping it only if it is wholly good."""
        if self.state in ("STOPPED", "FAULT"):
            return self._error("STATE", f"APPEND while {self.state} (CLEAR first)")
        if self.batches_seen in self.refuse_batches:
            return self._error(self.refuse_batches[self.batches_seen], f"injected: batch {self.batches_seen} refused")
        previous = self.last_time_ns
        for i, (_, parsed) in enumerate(batch):
            if isinstance(parsed, ProtocolError):
                return self._error(parsed.code, f"line {i + 1}: {parsed}")
            time_ns, length_mm, _ = parsed
            if previous is not None and time_ns <= previous:
                return self._error("ORDER", f"line {i + 1}: time {time_ns} is not after {previous}")
            if time_ns < now:
                return self._error("LATE", f"line {i + 1}: time {time_ns} is {(now - time_ns) / 1e6:.3f} ms "
                                           "in the past")
            outside = (length_mm < self.stroke_min_mm) | (length_mm > self.stroke_max_mm)
            if outside.any():
                leg = int(np.flatnonzero(outside)[0])
                return self._error("LIMIT", f"line {i + 1}: leg {leg + 1} length {length_mm[leg]:.4f} mm outside "
                                            f"the stroke {self.stroke_min_mm:g}..{self.stroke_max_mm:g} mm")
            previous = time_ns
        self._keep(batch)
        return format_level_reply(self.level())

    def _keep(self, batch):
        times = np.array([parsed[0] for _, parsed in batch], dtype=np.int64)
        if self.state == "RUNNING":  # drop what was executed, keeping the segment being executed
            drop = max(0, int(np.searchsorted(self._time_ns, self.sim_ns, side="right")) - 1)
            self.executed += drop
            self._time_ns, self._length_mm, self._velocity_mm_s = (
                self._time_ns[drop:], self._length_mm[drop:], self._velocity_mm_s[drop:])
        self._time_ns = np.concatenate([self._time_ns, times])
        self._length_mm = np.concatenate([self._length_mm, [parsed[1] for _, parsed in batch]])
        self._velocity_mm_s = np.concatenate([self._velocity_mm_s, [parsed[2] for _, parsed in batch]])
        self.last_time_ns = int(times[-1])
        self.accepted.extend((arrival, int(parsed[0])) for arrival, parsed in batch)
