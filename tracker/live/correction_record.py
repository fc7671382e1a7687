"""What the closed loop of ``tracker track --corrections`` records: its channels, their schemas, their messages.

All JSON with a ``jsonschema`` schema, like the controller's channels (:mod:`tracker.live.session`), on the
run's timeline. Log times are the controller's clock (as estimated: this computer's plus the offset PING
found), ``t_s`` seconds since the first setpoint of the run, ``sky_t_s`` the pass's seconds since the plan's
first sample (what a frame showed: ``sky_ns + (t - t0_ns) speed`` of the corrections link's HELLO reply).

==========================  ==============================  ==========================================
topic                       schema                          messages (log time)
==========================  ==============================  ==========================================
/correction/offsets         tracker.CorrectionOffset        one per OFFSET or NOSIGNAL answered OK (its
                                                            arrival): the report, what became of it
                                                            (``use``), the offset from the prediction in
                                                            the sky frame, the innovation
/correction/estimate        tracker.CorrectionEstimate      one per offset used, lock, loss and scan (the
                                                            offset's arrival): time bias, cross-track,
                                                            their rates, 1 sigma, the actuators' lag
/correction/regenerations   tracker.CorrectionRegeneration  one per regeneration tried (when it was
                                                            decided): the setpoints it covers, the blend,
                                                            accepted or why refused (the re-check)
/correction/events          foxglove.Log                    lock, loss, re-acquisition, refusals, the
                                                            camera's connections
==========================  ==============================  ==========================================

The setpoints a regeneration made are those sent: ``/controller/setpoints`` (``revision``: 0 the plan's, n
the n-th regeneration's).
"""

import json
import math
import threading

import numpy as np

from tracker.record import foxglove

OFFSETS_TOPIC = "/correction/offsets"
ESTIMATE_TOPIC = "/correction/estimate"
REGENERATIONS_TOPIC = "/correction/regenerations"
EVENTS_TOPIC = "/correction/events"
CORRECTION_TOPICS = (OFFSETS_TOPIC, ESTIMATE_TOPIC, REGENERATIONS_TOPIC, EVENTS_TOPIC)
RATES = {OFFSETS_TOPIC: "per camera report", ESTIMATE_TOPIC: "per offset used, lock, loss and scan",
         REGENERATIONS_TOPIC: "per regeneration tried", EVENTS_TOPIC: "per loop event"}
HOLD_NS = 1_000_000_000  # a message is written once this computer's clock is this far past its log time
USES = ("used", "stale", "future", "outside_field", "rejected", "no_pose", "not_running", "nosignal")

_NUMBER, _INTEGER, _STRING, _BOOL = ({"type": ["number", "null"]}, {"type": ["integer", "null"]},
                                     {"type": "string"}, {"type": "boolean"})


def _schema(title, fields):
    properties = {name: dict(kind, description=doc) for name, (kind, doc) in fields.items()}
    return json.dumps({"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, "type": "object",
                       "properties": properties, "required": list(properties), "additionalProperties": False},
                      indent=1).encode()


OFFSET_FIELDS = {
    "t_s": (_NUMBER, "the exposure's mid-time, seconds since the run's first setpoint"),
    "time_ns": (_INTEGER, "the exposure's mid-time, ns since the Unix epoch (UTC, the controller's clock)"),
    "sky_t_s": (_NUMBER, "the instant of the pass it shows, seconds since the plan's first sample"),
    "kind": (dict(_STRING, enum=["offset", "nosignal"]), "OFFSET or NOSIGNAL"),
    "dx_urad": (_NUMBER, "the target relative to the boresight, camera x (null for NOSIGNAL)"),
    "dy_urad": (_NUMBER, "camera y (null for NOSIGNAL)"),
    "sigma_urad": (_NUMBER, "the 1 sigma the camera stated (null for NOSIGNAL)"),
    "use": (dict(_STRING, enum=list(USES)), "used; or why not: stale, future (the age rule), outside_field (beyond "
                                            "the camera's field), rejected (the estimator's gate), no_pose (no "
                                            "STATUS near the exposure), not_running (before the stream, after the "
                                            "window); nosignal"),
    "age_s": (_NUMBER, "arrival minus exposure (the camera's latency as seen here)"),
    "along_urad": (_NUMBER, "the measured direction's offset from the prediction, along-track"),
    "cross_urad": (_NUMBER, "cross-track"),
    "innovation_along_urad": (_NUMBER, "measured minus the estimate's prediction, along-track"),
    "innovation_cross_urad": (_NUMBER, "cross-track"),
    "chi2": (_NUMBER, "the innovation's chi-square (2 dof) against its covariance"),
    "connection": (_INTEGER, "the camera's connection, from 1"),
}
ESTIMATE_FIELDS = {
    "t_s": (_NUMBER, "seconds since the run's first setpoint (the exposure of the last offset used)"),
    "sky_t_s": (_NUMBER, "the pass's seconds since the plan's first sample, of the estimate"),
    "state": (dict(_STRING, enum=["acquiring", "locked", "lost", "scanning"]), "the loop's state"),
    "time_bias_s": (_NUMBER, "the truth is the prediction this much later along its orbit"),
    "time_bias_rate": (_NUMBER, "its rate (s/s)"),
    "cross_track_m": (_NUMBER, "the truth's displacement along the orbit normal r x v"),
    "cross_track_rate_m_s": (_NUMBER, "its rate"),
    "sigma_time_bias_s": (_NUMBER, "1 sigma"),
    "sigma_time_bias_rate": (_NUMBER, "1 sigma"),
    "sigma_cross_track_m": (_NUMBER, "1 sigma"),
    "sigma_cross_track_rate_m_s": (_NUMBER, "1 sigma"),
    "offsets_used": (_INTEGER, "offsets folded in since the last reset"),
    "lag_s": (_NUMBER, "the actuators' lag measured from the controller's tracking error (run time)"),
    "advance_s": (_NUMBER, "how far ahead the regenerated legs are commanded (plan time: the lag times the speed)"),
}
REGENERATION_FIELDS = {
    "t_s": (_NUMBER, "when it was decided, seconds since the run's first setpoint"),
    "revision": (_INTEGER, "the revision its setpoints carry on /controller/setpoints (null: not sent)"),
    "accepted": (_BOOL, "re-checked and sent; false: refused, the trajectory before it kept"),
    "reason": ({"type": ["string", "null"]}, "why it was refused (the re-check's first refusal)"),
    "first_index": (_INTEGER, "the first setpoint it replaces"),
    "stop_index": (_INTEGER, "one past the last"),
    "first_t_s": (_NUMBER, "the first setpoint's time, seconds since the run's first setpoint"),
    "blend_s": (_NUMBER, "the blend's duration (plan time)"),
    "beam_on": (_INTEGER, "its setpoints where the beam is on (the corrected direction within the tilt limit)"),
    "time_bias_s": (_NUMBER, "the estimate it aims with"),
    "cross_track_m": (_NUMBER, "the estimate it aims with"),
    "advance_s": (_NUMBER, "how far ahead it commands (plan time)"),
    "scan": (_BOOL, "a re-acquisition scan is laid on it"),
    "refused_setpoints": (_INTEGER, "how many setpoints the re-check refused"),
    "compute_s": (_NUMBER, "how long it took (this computer)"),
}
SCHEMAS = {
    OFFSETS_TOPIC: ("tracker.CorrectionOffset", _schema("tracker.CorrectionOffset", OFFSET_FIELDS)),
    ESTIMATE_TOPIC: ("tracker.CorrectionEstimate", _schema("tracker.CorrectionEstimate", ESTIMATE_FIELDS)),
    REGENERATIONS_TOPIC: ("tracker.CorrectionRegeneration",
                          _schema("tracker.CorrectionRegeneration", REGENERATION_FIELDS)),
    EVENTS_TOPIC: ("foxglove.Log", foxglove.foxglove_schema("foxglove.Log")),
}
_FIELDS = {OFFSETS_TOPIC: OFFSET_FIELDS, ESTIMATE_TOPIC: ESTIMATE_FIELDS, REGENERATIONS_TOPIC: REGENERATION_FIELDS}


def live_channels():
    """``(topic, schema_name, schema, rate)`` of each channel, for a live recording."""
    return [(topic, *SCHEMAS[topic], RATES[topic]) for topic in CORRECTION_TOPICS]


def _clean(value):
    """A JSON value: floats rounded to 9 significant digits, NaN and infinities as null."""
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return float(f"{value:.9g}") if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


class CorrectionRecorder:
    """Collects the loop's messages (:meth:`add`, :meth:`event`); :meth:`take` hands the new ones to a live
    recording with the horizon before which none can still come. Thread-safe."""

    def __init__(self, clock_ns, echo=None):
        self.clock_ns = clock_ns  # the log times' clock: the controller's, as estimated
        self.echo = echo or (lambda level, text: None)
        self._lock = threading.Lock()
        self._messages = []  # (topic, log_ns, payload)
        self.counts = dict.fromkeys(CORRECTION_TOPICS, 0)

    def add(self, topic, log_ns, record):
        """Record a message of ``topic`` (a dict with exactly that channel's fields) at ``log_ns``."""
        fields = _FIELDS[topic]
        if set(record) != set(fields):
            raise ValueError(f"{topic}: fields {sorted(set(record) ^ set(fields))} do not match its schema")
        payload = json.dumps({k: _clean(record[k]) for k in fields}, allow_nan=False).encode()
        with self._lock:
            self._messages.append((topic, int(log_ns), payload))
            self.counts[topic] += 1

    def event(self, level, text, log_ns=None):
        """Record a loop event on ``/correction/events`` (and echo it)."""
        ns = int(self.clock_ns() if log_ns is None else log_ns)
        with self._lock:
            self._messages.append((EVENTS_TOPIC, ns, foxglove.log(ns, {"info": "INFO", "warning": "WARNING"}.get(
                level, "ERROR"), text)))
            self.counts[EVENTS_TOPIC] += 1
        self.echo(level, text)

    def take(self):
        """Return ``(groups, horizon_ns)``: the messages since the last call as ``[(topic, times, payloads)]``, and
        the earliest log time a message not yet taken can have (the clock less :data:`HOLD_NS`)."""
        horizon_ns = int(self.clock_ns()) - HOLD_NS
        with self._lock:
            messages, self._messages = self._messages, []
        groups = []
        for topic in CORRECTION_TOPICS:
            mine = [(ns, payload) for t, ns, payload in messages if t == topic]
            if mine:
                groups.append((topic, np.array([ns for ns, _ in mine], dtype=np.int64), [p for _, p in mine]))
        return groups, horizon_ns
