"""A live run (``tracker track``): a trajectory on the run's timeline, streamed, and what came back.

Timeline
--------
A run executes the trajectory on a timeline of its own (:class:`Timeline`)::

    run_ns = run_start_ns + round((plan_ns - plan_start_ns) / speed)

``plan_start_ns`` is the trajectory's first setpoint, ``speed`` the ``--speed`` K (> 0), and
``run_start_ns`` the plan's own start (a real pass: then the map is the identity at K = 1) or a few
seconds from now (``--rehearse``: a dry run with no satellite). The setpoints sent are the
trajectory's samples at their run times, lengths unchanged and velocities times K (the derivative
on the compressed timeline). The plan channels are recorded on the same timeline (their log times
and Foxglove stamps; see :mod:`tracker.record.replay`), so that in Foxglove they line up with the
controller's channels; their payloads (``t_s``, velocities, accelerations) stay the plan's own, and
the metadata record ``track`` keeps the original times.

Controller channels
-------------------
All JSON with a ``jsonschema`` schema, whatever the plan's encoding. ``t_s`` is seconds on the run's timeline
since the first setpoint (negative before it).

==========================  ==========================  ===============================================
topic                       schema                      messages (log time)
==========================  ==========================  ===============================================
/controller/setpoints       tracker.ControllerSetpoint  one per setpoint accepted by the controller, in
                                                        order (when its batch was sent, this computer's
                                                        UTC clock): index, batch, t_s, lead_s, the
                                                        lengths and velocities sent, the revision (0:
                                                        the plan's; a closed loop's regenerations)
/controller/status          tracker.ControllerStatus    one per STATUS reply (the controller's t_ns):
                                                        state, level, actual lengths, fault
/controller/tracking_error  tracker.TrackingError       one per STATUS reply in RUNNING or DONE (its
                                                        t_ns): commanded (the cubic Hermite curve
                                                        through the setpoints sent, at t_ns), actual,
                                                        commanded - actual
/controller/events          foxglove.Log                what the streaming client reported (this
                                                        computer's clock)
==========================  ==========================  ===============================================
"""

from dataclasses import dataclass
import json
import threading
import time

import numpy as np

from tracker.exceptions import ConfigError, RecordingError
from tracker.hexapod.limits import Violation, within_limits
from tracker.live.actuators import hermite_length_mm
from tracker.live.protocol import LEGS, STATES, Setpoints, SetpointsError
from tracker.record import foxglove
from tracker.record.channels import Channel, layout_schema
from tracker.record.jsonlayout import Field, Layout
from tracker.timeutil import iso_ns

NS_PER_S = 1_000_000_000
SETPOINT_TOPIC = "/controller/setpoints"
STATUS_TOPIC = "/controller/status"
TRACKING_TOPIC = "/controller/tracking_error"
EVENTS_TOPIC = "/controller/events"
CONTROLLER_TOPICS = (SETPOINT_TOPIC, STATUS_TOPIC, TRACKING_TOPIC, EVENTS_TOPIC)
TRACKED_STATES = ("RUNNING", "DONE")  # where the controller follows the setpoints: tracking error is defined
RATES = {SETPOINT_TOPIC: "per setpoint sent", STATUS_TOPIC: "per STATUS reply",
         TRACKING_TOPIC: "per STATUS in RUNNING or DONE", EVENTS_TOPIC: "per client event"}  # the channels' "rate"
# A live recording writes a controller message once its log time is before Recorder.horizon_ns():
# this computer's clock less HOLD_S (a STATUS reply stamped just before it was sent, an event stamped
# before it is stored), less how far the controller's STATUS stamps were seen behind their arrival,
# and never after the send time of a batch whose reply is outstanding; but never more than
# MAX_HOLD_S behind the clock (a message later than that is written at the latest time written).
HOLD_S = 1.0
MAX_HOLD_S = 5.0

SETPOINTS = Layout([
    Field("index", "int"),
    Field("batch", "int"),
    Field("t_s", decimals=9),
    Field("lead_s", decimals=6),
    Field("length_mm", size=LEGS, decimals=4),
    Field("velocity_mm_s", size=LEGS, decimals=4),
    Field("revision", "int"),
])
SETPOINTS_DOC = {
    "index": "position of the setpoint in the trajectory (0: the first)",
    "batch": "the APPEND batch that carried it (1: the first accepted)",
    "t_s": "the setpoint's time, seconds since the first setpoint (time_ns = start_ns + t_s * 1e9, to the ns)",
    "lead_s": "how long before its time it was sent (the setpoint's time minus the send time)",
    "length_mm": "leg lengths sent, leg 1 first",
    "velocity_mm_s": "leg length rates sent (the plan's times the speed K)",
    "revision": "0: the plan's setpoint; n: of the n-th regeneration of tracker track --corrections",
    "start_ns": "time of the first setpoint, ns since the Unix epoch (UTC, the controller's clock)",
    "speed": "the time compression K of the run (1: real time)",
}
TRACKING = Layout([
    Field("t_s", decimals=6),
    Field("commanded_mm", size=LEGS, decimals=4),
    Field("actual_mm", size=LEGS, decimals=4),
    Field("error_mm", size=LEGS, decimals=4),
    Field("max_abs_error_mm", decimals=4),
])
TRACKING_DOC = {
    "t_s": "the STATUS time, seconds since the first setpoint",
    "commanded_mm": "the cubic Hermite curve through the setpoints sent (lengths, velocities) at the STATUS time",
    "actual_mm": "the leg lengths the controller reported",
    "error_mm": "commanded - actual, per leg",
    "max_abs_error_mm": "the largest |error| of the six legs",
}


def _status_schema():
    numbers = {"type": "array", "items": {"type": "number"}, "minItems": LEGS, "maxItems": LEGS}
    properties = {
        "state": {"type": "string", "enum": list(STATES), "description": "the controller's state"},
        "t_s": {"type": "number", "description": "the STATUS time, seconds since the first setpoint"},
        "time_ns": {"type": "integer", "description": "the STATUS time: the controller's clock when the "
                                                      "lengths were measured, ns since the Unix epoch (UTC)"},
        "level": {"type": "integer", "description": "buffered setpoints not yet reached"},
        "length_mm": dict(numbers, description="actual leg lengths, leg 1 first"),
        "fault": {"type": "string", "description": "0, or the controller's fault word (WATCHDOG, LIMIT, ...)"},
        "received_ns": {"type": "integer", "description": "when the reply arrived (this computer's UTC clock, ns)"},
    }
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": "tracker.ControllerStatus",
            "type": "object", "properties": properties, "required": list(properties), "additionalProperties": False}


def _schema_bytes(document):
    return json.dumps(document, indent=1).encode()


def _setpoint_schema():
    schema = layout_schema("tracker.ControllerSetpoint", Layout(SETPOINTS.fields, {"start_ns": 0, "speed": 1.0}),
                           SETPOINTS_DOC)
    # the two constants of a run, not of the schema
    schema["properties"]["start_ns"] = {"type": "integer", "description": SETPOINTS_DOC["start_ns"]}
    schema["properties"]["speed"] = {"type": "number", "description": SETPOINTS_DOC["speed"]}
    return schema


SCHEMAS = {
    SETPOINT_TOPIC: ("tracker.ControllerSetpoint", _schema_bytes(_setpoint_schema())),
    STATUS_TOPIC: ("tracker.ControllerStatus", _schema_bytes(_status_schema())),
    TRACKING_TOPIC: ("tracker.TrackingError", _schema_bytes(layout_schema("tracker.TrackingError", TRACKING,
                                                                          TRACKING_DOC))),
    EVENTS_TOPIC: ("foxglove.Log", foxglove.foxglove_schema("foxglove.Log")),
}


# -- the timeline ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Timeline:
    """``run_ns = run_start_ns + round((plan_ns - plan_start_ns) / speed)``; see the module docstring."""

    plan_start_ns: int
    run_start_ns: int
    speed: float = 1.0

    def __post_init__(self):
        if not (np.isfinite(self.speed) and self.speed > 0):
            raise ConfigError(f"--speed: must be > 0, got {self.speed:g}")

    @property
    def identity(self):
        return self.speed == 1.0 and self.run_start_ns == self.plan_start_ns

    @property
    def shift_ns(self):
        """Where the plan's first setpoint is on the run, minus where it was in the plan."""
        return int(self.run_start_ns) - int(self.plan_start_ns)

    def map_ns(self, ns):
        """Return the run time of plan time(s) ``ns`` (an int, or an int64 array)."""
        if np.ndim(ns) == 0:
            offset = int(ns) - int(self.plan_start_ns)
            return int(self.run_start_ns) + (offset if self.speed == 1.0 else int(round(offset / self.speed)))
        offset = np.asarray(ns, dtype=np.int64) - np.int64(self.plan_start_ns)
        if self.speed != 1.0:
            offset = np.rint(offset / self.speed).astype(np.int64)
        return offset + np.int64(self.run_start_ns)

    def plan_ns(self, ns):
        """Return the plan time(s) of run time(s) ``ns``: the inverse of :meth:`map_ns` (to speed / 2 ns)."""
        if np.ndim(ns) == 0:
            offset = int(ns) - int(self.run_start_ns)
            return int(self.plan_start_ns) + (offset if self.speed == 1.0 else int(round(offset * self.speed)))
        offset = np.asarray(ns, dtype=np.int64) - np.int64(self.run_start_ns)
        if self.speed != 1.0:
            offset = np.rint(offset * self.speed).astype(np.int64)
        return offset + np.int64(self.plan_start_ns)

    @classmethod
    def of_recording(cls, metadata):
        """Return the Timeline a ``tracker track`` recording was made on (its ``track`` record), or None."""
        # "track.start" is written when a run starts: a recording cut short has no "track"
        record = (metadata or {}).get("track") or (metadata or {}).get("track.start")
        if not record:
            return None
        try:
            return cls(int(record["plan_start_ns"]), int(record["run_start_ns"]), float(record["speed"]))
        except (KeyError, ValueError) as exc:
            raise RecordingError(f"the recording's track metadata is damaged ({type(exc).__name__}: {exc})") from None

    def describe(self):
        """The metadata text that says how recorded times relate to the plan's."""
        return ("run_ns = run_start_ns + round((plan_ns - plan_start_ns) / speed). The setpoints sent, the plan "
                "channels' log times and the Foxglove stamps inside their messages (/tf, /hexapod/scene, "
                "locations, /events) are run times; the plan channels' own fields (t_s, velocity_mm_s, "
                "acceleration_mm_s2, ...) are the plan's, in plan time; the velocities sent are the plan's "
                "times speed.")


def run_setpoints(setpoints, timeline):
    """Return the :class:`Setpoints` to send: times on the run's timeline, velocities times the speed."""
    times = timeline.map_ns(setpoints.time_ns)
    if len(times) > 1 and (np.diff(times) <= 0).any():
        i = int(np.flatnonzero(np.diff(times) <= 0)[0])
        raise ConfigError(f"--speed {timeline.speed:g}: setpoints {i} and {i + 1} fall on the same nanosecond; "
                          "choose a lower speed")
    try:
        return Setpoints(times, setpoints.length_mm, setpoints.velocity_mm_s * timeline.speed)
    except SetpointsError as exc:
        raise ConfigError(f"--speed {timeline.speed:g}: {exc}") from None


# -- where setpoints come from ---------------------------------------------------------------------

@dataclass(frozen=True)
class Source:
    """A trajectory to stream: its :class:`Setpoints` (plan time) and what came with them.

    ``within_limits`` and ``flags`` are what the plan (or the recording) says; the gate before motion is
    :meth:`violations`, which recomputes everything from the setpoints. ``beam_on`` (where the tilt and
    pointing limits apply: the tracked window) and ``sun`` (the Sun-exclusion warning) are taken from
    the plan or the recording: the lengths cannot say them, and they only matter to soft limits.
    """

    setpoints: Setpoints
    within_limits: np.ndarray  # (N, 6) bool, as recorded
    flags: np.ndarray  # (N,) int: the leg and pose Violation bits of each sample, OR-ed, as recorded
    beam_on: np.ndarray = None  # (N,) bool: the tracked window (None: everywhere)
    sun: np.ndarray = None  # (N,) bool: the boresight within the Sun exclusion

    @classmethod
    def from_plan(cls, plan):
        """The samples of a :class:`~tracker.plan.trajectory.Plan`'s trajectory, in order (every phase it has)."""
        from tracker.plan.motion import PHASES, Phase

        t = plan.trajectory
        setpoints = Setpoints(t.time_ns, np.asarray(t.length_m) * 1e3, np.asarray(t.velocity_m_s) * 1e3)
        flags = np.bitwise_or.reduce(np.asarray(t.leg_flags, dtype=np.int64), axis=1) | np.asarray(t.pose_flags)
        return cls(setpoints, within_limits(t.leg_flags, t.pose_flags), flags,
                   np.asarray(t.phase) == PHASES.index(Phase.TRACK), (flags & int(Violation.SUN)) != 0)

    @classmethod
    def from_recording(cls, trajectory, recorded_on=None):
        """The samples of a :class:`~tracker.record.read.RecordedTrajectory`, in plan time.

        ``recorded_on``: the :class:`Timeline` of a ``tracker track`` recording (its times are then
        mapped back to the plan's, consistent with its velocities).
        """
        time_ns = trajectory.time_ns if recorded_on is None else recorded_on.plan_ns(trajectory.time_ns)
        setpoints = Setpoints(time_ns, trajectory.length_mm, trajectory.velocity_mm_s)
        flags = np.bitwise_or.reduce(trajectory.flags, axis=1) | trajectory.pose_flags
        phase = trajectory.phase if trajectory.phase is not None else np.full(len(time_ns), "track")
        return cls(setpoints, np.asarray(trajectory.within_limits, dtype=bool), flags, np.asarray(phase) == "track",
                   (flags & int(Violation.SUN)) != 0)

    def violations(self, hexapod, forced=False):
        """Return the :class:`~tracker.plan.recheck.Recheck` of the setpoints against ``hexapod``'s limits and
        geometry: recomputed from their times, lengths and velocities, whatever the flags say."""
        from tracker.plan.recheck import recheck_setpoints

        sp = self.setpoints
        return recheck_setpoints(sp.time_ns, sp.length_mm * 1e-3, sp.velocity_mm_s * 1e-3, hexapod, forced=forced,
                                 beam_on=self.beam_on, sun=self.sun)

    def recorded_violations(self):
        """Return how many samples the plan's (or the recording's) own flags say violate a limit (Sun aside)."""
        return int((~self.within_limits.all(axis=1)).sum())


# -- what the run saw ------------------------------------------------------------------------------

class Recorder:
    """Collects what a run sent and received (the :func:`~tracker.live.stream.stream` callbacks).

    ``setpoints`` are those sent (run timeline). ``live`` (a
    :class:`~tracker.live.publication.LivePublication` or None) gets every controller message as it
    happens; ``echo(level, text)`` every event of the client.
    :meth:`take` gives the messages recorded since it was last called, with the horizon before which
    none can still come (a live recording's :meth:`~tracker.record.livewriter.LiveRecording.follow`);
    :meth:`channels` all of them at once. Thread-safe (the callbacks come from the streaming thread).
    """

    def __init__(self, setpoints, speed=1.0, live=None, echo=None, clock_ns=time.time_ns):
        self.setpoints = setpoints
        self.speed = float(speed)
        self.live = live
        self.echo = echo or (lambda level, text: None)
        self.clock_ns = clock_ns
        self._lock = threading.Lock()
        self.batches = []  # (sent_ns, first, stop)
        self.statuses = []  # (received_ns, Status)
        self.events = []  # (ns, level, text)
        self._in_flight_ns = None  # the send time of a batch whose reply is outstanding
        self._behind_ns = 0  # the most a STATUS stamp was seen behind its arrival (the controller's clock)
        self._taken = (0, 0, 0)  # batches, statuses, events given by take()

    @property
    def start_ns(self):
        return int(self.setpoints.time_ns[0])

    # -- callbacks -------------------------------------------------------------------------------

    def on_sent(self, sent_at_ns, first, stop):
        with self._lock:
            self.batches.append((int(sent_at_ns), int(first), int(stop)))
            number = len(self.batches)
        if self.live is not None and self.live.wants(SETPOINT_TOPIC):
            index = np.arange(first, stop)
            payloads = self._setpoint_layout().encode(self._setpoint_columns(
                index, np.full(len(index), number), np.full(len(index), sent_at_ns, dtype=np.int64)))
            for payload in payloads:
                self.live.publish(SETPOINT_TOPIC, sent_at_ns, payload)

    def on_sending(self, sent_at_ns):
        """A batch goes out at ``sent_at_ns`` (its messages will have that log time); None: settled."""
        with self._lock:
            self._in_flight_ns = None if sent_at_ns is None else int(sent_at_ns)

    def on_status(self, received_at_ns, status):
        with self._lock:
            self.statuses.append((int(received_at_ns), status))
            self._behind_ns = max(self._behind_ns, int(received_at_ns) - int(status.time_ns))
        if self.live is not None:
            if self.live.wants(STATUS_TOPIC):
                self.live.publish(STATUS_TOPIC, status.time_ns, self._status_payload(received_at_ns, status))
            if status.state in TRACKED_STATES and self.live.wants(TRACKING_TOPIC):
                columns = self._tracking_columns(np.array([status.time_ns]), np.array([status.length_mm]))
                self.live.publish(TRACKING_TOPIC, status.time_ns, TRACKING.encode(columns)[0])

    def on_event(self, level, text):
        now = self.clock_ns()
        with self._lock:
            self.events.append((now, level, text))
        self.echo(level, text)
        if self.live is not None and self.live.wants(EVENTS_TOPIC):
            self.live.publish(EVENTS_TOPIC, now, self._event_payload(now, level, text))

    # -- messages --------------------------------------------------------------------------------

    def horizon_ns(self):
        """Return the earliest log time a controller message not yet recorded can have (see HOLD_S)."""
        now_ns = self.clock_ns()
        with self._lock:
            horizon_ns = now_ns - int(HOLD_S * NS_PER_S) - self._behind_ns
            if self._in_flight_ns is not None:
                horizon_ns = min(horizon_ns, self._in_flight_ns)
        return max(horizon_ns, now_ns - int(MAX_HOLD_S * NS_PER_S))

    def take(self):
        """Return ``(groups, horizon_ns)``: the controller messages recorded since the last call, encoded, as
        ``[(topic, log_times, payloads)]``, and :meth:`horizon_ns` (taken first: what is recorded after
        this call is at or after it, but for a message more than MAX_HOLD_S late)."""
        horizon_ns = self.horizon_ns()
        with self._lock:
            b0, s0, e0 = self._taken
            batches, statuses, events = self.batches[b0:], self.statuses[s0:], self.events[e0:]
            self._taken = (len(self.batches), len(self.statuses), len(self.events))
        groups = []
        if batches:
            index = np.concatenate([np.arange(first, stop) for _, first, stop in batches])
            number = np.concatenate([np.full(stop - first, b0 + k + 1) for k, (_, first, stop) in enumerate(batches)])
            sent = np.concatenate([np.full(stop - first, ns, dtype=np.int64) for ns, first, stop in batches])
            payloads = self._setpoint_layout().encode_matrix(self._setpoint_columns(index, number, sent))
            groups.append((SETPOINT_TOPIC, sent, payloads))
        if statuses:
            groups.append((STATUS_TOPIC, np.array([s.time_ns for _, s in statuses], dtype=np.int64),
                           [self._status_payload(r, s) for r, s in statuses]))
            tracked = [s for _, s in statuses if s.state in TRACKED_STATES]
            if tracked:
                time_ns = np.array([s.time_ns for s in tracked], dtype=np.int64)
                actual = np.array([s.length_mm for s in tracked], dtype=np.float64).reshape(-1, LEGS)
                groups.append((TRACKING_TOPIC, time_ns, TRACKING.encode_matrix(self._tracking_columns(time_ns,
                                                                                                      actual))))
        if events:
            groups.append((EVENTS_TOPIC, np.array([ns for ns, _, _ in events], dtype=np.int64),
                           [self._event_payload(*e) for e in events]))
        return groups, horizon_ns

    def _setpoint_layout(self):
        return Layout(SETPOINTS.fields, {"start_ns": self.start_ns, "speed": self.speed})

    def _setpoint_columns(self, index, batch, sent_ns):
        sp = self.setpoints
        times = sp.time_ns[index]
        revision = getattr(sp, "revision", None)
        return {"index": index, "batch": batch, "t_s": (times - self.start_ns) / NS_PER_S,
                "lead_s": (times - sent_ns) / NS_PER_S, "length_mm": sp.length_mm[index],
                "velocity_mm_s": sp.velocity_mm_s[index],
                "revision": np.zeros(len(index), dtype=np.int64) if revision is None else revision[index]}

    def _status_payload(self, received_ns, status):
        return json.dumps({"state": status.state, "t_s": round((status.time_ns - self.start_ns) / NS_PER_S, 9),
                           "time_ns": int(status.time_ns), "level": int(status.level),
                           "length_mm": [round(v, 4) for v in status.length_mm], "fault": status.fault or "0",
                           "received_ns": int(received_ns)}, allow_nan=False).encode()

    def _tracking_columns(self, time_ns, actual_mm):
        commanded = self.commanded_mm(time_ns)
        error = commanded - actual_mm
        return {"t_s": (time_ns - self.start_ns) / NS_PER_S, "commanded_mm": commanded, "actual_mm": actual_mm,
                "error_mm": error, "max_abs_error_mm": np.abs(error).max(axis=1)}

    @staticmethod
    def _event_payload(ns, level, text):
        return foxglove.log(ns, {"info": "INFO", "warning": "WARNING"}.get(level, "ERROR"), text)

    def commanded_mm(self, time_ns):
        """Return the (M, 6) commanded lengths at ``time_ns``: the cubic Hermite curve through the setpoints sent."""
        sp = self.setpoints
        return hermite_length_mm(np.asarray(time_ns, dtype=np.int64), sp.time_ns, sp.length_mm, sp.velocity_mm_s)

    def tracking(self):
        """Return ``(time_ns (M,), actual_mm (M, 6), error_mm (M, 6))`` at the STATUS replies in RUNNING or DONE."""
        with self._lock:
            rows = [s for _, s in self.statuses if s.state in TRACKED_STATES]
        time_ns = np.array([s.time_ns for s in rows], dtype=np.int64)
        actual = np.array([s.length_mm for s in rows], dtype=np.float64).reshape(-1, LEGS)
        error = self.commanded_mm(time_ns) - actual if len(rows) else np.zeros((0, LEGS))
        return time_ns, actual, error

    def tracking_summary(self):
        """Return a JSON-ready summary of the tracking error (None without a STATUS in RUNNING or DONE)."""
        time_ns, _, error = self.tracking()
        if not len(time_ns):
            return None
        k, leg = np.unravel_index(int(np.argmax(np.abs(error))), error.shape)
        return {"statuses": int(len(time_ns)),
                "max_abs_error_mm": round(float(abs(error[k, leg])), 4), "leg": int(leg) + 1,
                "t_s": round((int(time_ns[k]) - self.start_ns) / NS_PER_S, 6),
                "time_utc": iso_ns(int(time_ns[k]), 3),
                "max_abs_error_per_leg_mm": [round(float(v), 4) for v in np.abs(error).max(axis=0)],
                "rms_error_per_leg_mm": [round(float(v), 4) for v in np.sqrt((error ** 2).mean(axis=0))]}

    def channels(self):
        """Return the controller channels as :class:`~tracker.record.channels.Channel` (log times sorted)."""
        with self._lock:
            batches, statuses, events = list(self.batches), list(self.statuses), list(self.events)
        channels = []

        # /controller/setpoints: one message per setpoint, in the order sent
        index = np.concatenate([np.arange(first, stop) for _, first, stop in batches] or [np.zeros(0, int)])
        number = np.concatenate([np.full(stop - first, k + 1) for k, (_, first, stop) in enumerate(batches)]
                                or [np.zeros(0, int)])
        sent = np.concatenate([np.full(stop - first, ns, dtype=np.int64) for ns, first, stop in batches]
                              or [np.zeros(0, np.int64)])
        order = np.argsort(sent, kind="stable")
        index, number, sent = index[order], number[order], sent[order]
        layout = self._setpoint_layout()

        def setpoint_messages(lo, hi, plain):
            columns = self._setpoint_columns(index[lo:hi], number[lo:hi], sent[lo:hi])
            return layout.encode(columns) if plain else layout.encode_matrix(columns)

        channels.append(self._channel(SETPOINT_TOPIC, sent, setpoint_messages))

        # /controller/status
        status_times = np.array([s.time_ns for _, s in statuses], dtype=np.int64)
        order = np.argsort(status_times, kind="stable")
        statuses = [statuses[i] for i in order]
        channels.append(self._channel(
            STATUS_TOPIC, status_times[order],
            lambda lo, hi, plain: [self._status_payload(r, s) for r, s in statuses[lo:hi]]))

        # /controller/tracking_error
        time_ns, actual, _ = self.tracking()
        order = np.argsort(time_ns, kind="stable")
        time_ns, actual = time_ns[order], actual[order]

        def tracking_messages(lo, hi, plain):
            columns = self._tracking_columns(time_ns[lo:hi], actual[lo:hi])
            return TRACKING.encode(columns) if plain else TRACKING.encode_matrix(columns)

        channels.append(self._channel(TRACKING_TOPIC, time_ns, tracking_messages))

        # /controller/events
        event_times = np.array([ns for ns, _, _ in events], dtype=np.int64)
        order = np.argsort(event_times, kind="stable")
        events = [events[i] for i in order]
        channels.append(self._channel(
            EVENTS_TOPIC, event_times[order],
            lambda lo, hi, plain: [self._event_payload(*e) for e in events[lo:hi]]))
        return channels

    @staticmethod
    def _channel(topic, times, encode):
        name, schema = SCHEMAS[topic]
        return Channel(topic, name, schema, np.asarray(times, dtype=np.int64), encode, RATES[topic])
