"""The streaming client end to end over loopback against the real ControllerSim: pacing, tracking, faults, signals."""

import math
import os
import signal
import socket
import threading
import time

import numpy as np
import pytest

from tracker.exceptions import ConfigError
from tracker.live.interrupt import stop_on_signals
from tracker.live.protocol import ReplyTimeout, Setpoints
from tracker.live.sim import ControllerSim
from tracker.live.stream import MAX_POLL_HZ, WATCHDOG_FLOOR_MS, estimate_offset_ns, stream

from misbehaving import MisbehavingController

MS = 1_000_000
RATE_HZ = 100
LAG_S = 0.02
RAMP_MM_S = np.array([50.0, -40.0, 30.0, -20.0])  # legs 1-4: constant-velocity ramps
SINE_MM, SINE_RAD_S, SINE_PHASE_RAD = 20.0, math.pi, np.array([0.0, math.pi / 2])  # legs 5-6
MID_MM = 975.0


def trajectory(n, clock_ns=time.time_ns, lead_in_s=0.5):
    """Return n setpoints at 100 Hz starting lead_in_s from now on ``clock_ns``: four ramps and two sines."""
    t_s = np.arange(n) / RATE_HZ
    length = np.empty((n, 6))
    velocity = np.empty((n, 6))
    length[:, :4] = MID_MM + RAMP_MM_S * t_s[:, None]
    velocity[:, :4] = RAMP_MM_S
    angle = SINE_RAD_S * t_s[:, None] + SINE_PHASE_RAD
    length[:, 4:] = MID_MM + SINE_MM * np.sin(angle)
    velocity[:, 4:] = SINE_MM * SINE_RAD_S * np.cos(angle)
    t0 = clock_ns() + int(lead_in_s * 1e9)
    return Setpoints(t0 + np.arange(n, dtype=np.int64) * (10**9 // RATE_HZ), length, velocity)


def expected_actual_mm(sp, time_ns):
    """The lag's steady state: ramps trail by v * lag, sines are attenuated and delayed by 1 / (1 + s lag)."""
    t_s = (time_ns - sp.time_ns[0]) / 1e9
    ramp = MID_MM + RAMP_MM_S * t_s - RAMP_MM_S * LAG_S
    w_tau = SINE_RAD_S * LAG_S
    sine = MID_MM + SINE_MM / math.hypot(1.0, w_tau) * np.sin(SINE_RAD_S * t_s + SINE_PHASE_RAD - math.atan(w_tau))
    return np.concatenate([ramp, sine])


class Run:
    """One stream against one simulator; what both sides saw."""

    def __init__(self, sp, faults=(), sim_options=None, **stream_options):
        self.sent, self.statuses, self.events = [], [], []
        options = dict(initial_length_mm=sp.length_mm[0], lag_s=LAG_S)
        options.update(sim_options or {})
        with ControllerSim("127.0.0.1", port=0, faults=faults, **options) as sim:
            begin = time.monotonic()
            self.result = stream(sp, *sim.address, on_sent=lambda *a: self.sent.append(a),
                                 on_status=lambda *a: self.statuses.append(a),
                                 on_event=lambda *a: self.events.append(a), **stream_options)
            self.elapsed_s = time.monotonic() - begin
            self.sim = sim
            self.accepted = np.array(sim.accepted(), dtype=np.int64).reshape(-1, 2)
            self.lines = sim.setpoint_lines
            self.commands = sim.commands()
            self.final = self._settled_status(sim)

    @staticmethod
    def _settled_status(sim, timeout_s=2.0):
        deadline = time.monotonic() + timeout_s  # a stalled or vanished link: wait for the watchdog
        while True:
            status = sim.status()
            if status.state in ("DONE", "STOPPED", "FAULT", "IDLE") or time.monotonic() > deadline:
                return status
            time.sleep(0.02)


def assert_every_setpoint_once(run, sp):
    assert run.accepted[:, 1].tolist() == sp.time_ns.tolist()  # in order, no gap, no duplicate


def test_stream_delivers_every_setpoint_on_time_and_the_legs_trail_by_the_lag():
    offset_ns = 1_234_000_000  # the controller's clock runs ahead of ours; setpoint times are its clock
    clock = lambda: time.time_ns() + offset_ns  # noqa: E731
    sp = trajectory(300, clock, lead_in_s=0.6)
    run = Run(sp, sim_options=dict(clock_ns=clock), lead_s=1.0)
    result = run.result

    assert (result.reason, result.exit_status, result.sent, result.resent, result.reconnects) == ("done", 0, 300, 0, 0)
    assert result.status.state == "DONE" and run.final.state == "DONE"
    assert abs(result.offset_ns - offset_ns) < 2 * MS
    assert_every_setpoint_once(run, sp)
    assert run.lines == 300  # nothing sent twice
    assert [first for _, first, _ in run.sent] == [0] + [stop for _, _, stop in run.sent[:-1]]
    assert run.sent[-1][2] == 300 and result.batches == len(run.sent)
    assert run.commands[:8] == ["HELLO"] + ["PING"] * 5 + ["STATUS", "CLEAR"]
    assert run.commands[8:11] == ["STATUS", "APPEND", "START"] and run.commands[-1] == "BYE"

    # on time: after the first batch (the lead-in) each setpoint arrives about lead_s ahead
    arrival_lead_s = (run.accepted[:, 1] - run.accepted[:, 0]) / 1e9
    first_batch = run.sent[0][2]
    assert first_batch == 101  # t0 .. t0 + lead_s
    assert arrival_lead_s.min() > 0.3
    assert 0.5 < arrival_lead_s[first_batch:].min() and arrival_lead_s[first_batch:].max() < 1.0 + 0.02
    # the STATUS polls came at >= 2 Hz (4 Hz asked)
    polls_ns = np.array([received for received, _ in run.statuses])
    assert np.diff(polls_ns).max() < 0.5e9

    # tracking: after the start transient, actual = the first-order lag's steady state
    steady = [s for _, s in run.statuses if s.state == "RUNNING" and s.time_ns >= sp.time_ns[0] + 0.6e9]
    assert len(steady) >= 6
    for status in steady:
        error = np.array(status.length_mm) - expected_actual_mm(sp, status.time_ns)
        assert np.abs(error).max() < 0.001, (status, error)  # 1 mm of ramp lag; STATUS carries 4 decimals


@pytest.mark.parametrize("count", [51, 100], ids=["reply-lost-before-start", "while-running"])
def test_dropped_connection_is_resumed_without_resending_or_a_gap(count):
    sp = trajectory(120)
    run = Run(sp, faults=[f"drop-after={count}"], lead_s=0.5)
    result = run.result
    assert (result.reason, result.exit_status, result.reconnects) == ("done", 0, 1), result.message
    assert_every_setpoint_once(run, sp)
    # only lines of the batch the controller dropped were sent again (it may not have read all of them)
    assert run.lines - len(sp) <= result.resent
    if count == 51:  # the first batch was kept, its OK lost: not sent again
        assert run.sent[0][1:] == (0, 51) and result.resent == 0
    assert any(level == "warning" and "reconnecting" in text for level, text in run.events)
    assert any("resumed after setpoint" in text for _, text in run.events)


def test_reconnection_too_late_for_the_watchdog_is_lost():
    sp = trajectory(150)
    run = Run(sp, faults=["drop-after=60:400"], sim_options=dict(watchdog_ms=150), lead_s=0.5)
    result = run.result
    assert (result.reason, result.exit_status) == ("lost", 1)
    assert (result.status.state, result.status.fault) == ("STOPPED", "WATCHDOG")
    assert "cannot resume" in result.message


def test_controller_that_does_not_come_back_is_lost_with_its_last_state():
    sp = trajectory(150)
    run = Run(sp, faults=["vanish-after=60"], lead_s=0.5, reconnect_s=0.5)
    result = run.result
    assert (result.reason, result.exit_status, result.reconnects) == ("lost", 1, 0)
    assert result.status.state == "RUNNING"  # the last state it reported
    assert "not re-established within 0.5 s" in result.message and "RUNNING" in result.message
    assert run.elapsed_s < 2.0


def test_refused_batch_is_an_error_and_the_controller_is_stopped():
    sp = trajectory(150)
    run = Run(sp, faults=["refuse-batch=3"], lead_s=0.5)
    result = run.result
    assert (result.reason, result.exit_status, result.error.code) == ("error", 1, "LIMIT")
    assert "refused APPEND" in result.message and "\n" not in result.message
    assert run.commands[-3:] == ["STOP", "STATUS", "BYE"]
    assert (run.final.state, run.final.fault) == ("STOPPED", None)
    assert result.status.state == "STOPPED"


def test_full_is_resolved_by_a_fresh_status():
    sp = trajectory(70)  # the first batch is the lead's 0.5 s (51 setpoints): there is always a second
    run = Run(sp, faults=["refuse-batch=2:FULL"], lead_s=0.5)
    assert run.result.reason == "done", run.result.message
    assert_every_setpoint_once(run, sp)
    assert run.result.resent > 0 and run.lines == len(sp) + run.result.resent


def test_stalled_controller_is_a_timeout_error():
    sp = trajectory(150)
    run = Run(sp, faults=["stall-after=60"], sim_options=dict(watchdog_ms=200), lead_s=0.5, reply_timeout_s=0.4)
    result = run.result
    assert (result.reason, result.exit_status) == ("error", 1)
    assert isinstance(result.error, ReplyTimeout) and "did not reply" in result.message
    assert (run.final.state, run.final.fault) == ("STOPPED", "WATCHDOG")  # the controller's own watchdog


def test_controller_fault_ends_the_stream_with_stop_status_and_bye():
    sp = trajectory(120)
    run = Run(sp, faults=["limit-after=60"], lead_s=0.5)
    result = run.result
    assert (result.reason, result.exit_status) == ("fault", 1)
    assert (result.status.state, result.status.fault) == ("FAULT", "LIMIT")
    assert "FAULT (LIMIT)" in result.message
    assert run.commands[-3:] == ["STOP", "STATUS", "BYE"]  # STOP holds a FAULT as it is (a no-op OK)
    assert (run.final.state, run.final.fault) == ("FAULT", "LIMIT")


def test_a_controller_already_in_fault_gets_stop_status_bye_and_is_not_cleared():
    sp = trajectory(120)
    with ControllerSim("127.0.0.1", port=0, faults=["limit-after=1"], initial_length_mm=sp.length_mm[0]) as sim:
        assert stream(trajectory(20, lead_in_s=0.3), *sim.address, lead_s=0.5).reason == "fault"
        before = len(sim.commands())
        result = stream(sp, *sim.address, lead_s=0.5)
        commands = sim.commands()[before:]
    assert (result.reason, result.exit_status) == ("fault", 1) and "acknowledge it" in result.message
    assert commands[-3:] == ["STOP", "STATUS", "BYE"] and "CLEAR" not in commands and "APPEND" not in commands


def test_stop_event_sends_stop_and_bye():
    sp = trajectory(300)
    stop = threading.Event()
    running = []

    def on_status(received_at_ns, status):
        running.append(status.state == "RUNNING")
        if sum(running) == 2:
            stop.set()

    with ControllerSim("127.0.0.1", port=0, initial_length_mm=sp.length_mm[0]) as sim:
        result = stream(sp, *sim.address, lead_s=0.5, stop_event=stop, on_status=on_status)
        assert (result.reason, result.exit_status) == ("interrupted", 130)
        assert sim.commands()[-3:] == ["STOP", "STATUS", "BYE"]
        assert (sim.status().state, sim.status().fault) == ("STOPPED", None)
        assert result.status.state == "STOPPED"


def test_sigterm_interrupts_with_exit_status_143():
    sp = trajectory(300)
    previous = signal.getsignal(signal.SIGTERM)
    with ControllerSim("127.0.0.1", port=0, initial_length_mm=sp.length_mm[0]) as sim:
        with stop_on_signals() as interrupt:
            def on_sent(sent_at_ns, first, stop):
                if first > 0:  # streaming: a real signal to this process
                    os.kill(os.getpid(), signal.SIGTERM)

            result = stream(sp, *sim.address, lead_s=0.5, stop_event=interrupt.event, on_sent=on_sent)
        assert (result.reason, result.exit_status, interrupt.exit_status(result)) == ("interrupted", 130, 143)
        assert sim.commands()[-3:] == ["STOP", "STATUS", "BYE"] and sim.status().state == "STOPPED"
    assert signal.getsignal(signal.SIGTERM) is previous


def test_capacity_caps_the_lead():
    sp = trajectory(80)
    run = Run(sp, sim_options=dict(capacity=60), lead_s=2.0)
    assert run.result.reason == "done", run.result.message
    assert max(s.level for _, s in run.statuses) <= 60
    assert run.sent[0][2] == 60
    assert any(level == "warning" and "capacity" in text for level, text in run.events)


# -- before streaming ------------------------------------------------------------------------------

def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_connection_problems_are_one_line_errors():
    sp = trajectory(10, lead_in_s=5)
    cases = [(("nohost.invalid", 5151), "does not resolve"),
             (("127.0.0.1", free_port()), "refused the connection")]
    with socket.socket() as silent:  # listens, never accepts: connect works, HELLO is never answered
        silent.bind(("127.0.0.1", 0))
        silent.listen(1)
        cases.append((silent.getsockname(), "did not reply to HELLO within 0.3 s"))
        with socket.socket() as garbage:
            garbage.bind(("127.0.0.1", 0))
            garbage.listen(1)

            def answer():
                conn, _ = garbage.accept()
                conn.recv(100)
                conn.sendall(b"HTTP/1.1 400 Bad Request\r\n")
                time.sleep(0.5)
                conn.close()

            threading.Thread(target=answer, daemon=True).start()
            cases.append((garbage.getsockname(), "sent garbage in reply to HELLO"))
            for (host, port), words in cases:
                result = stream(sp, host, port, reply_timeout_s=0.3)
                assert (result.reason, result.exit_status, result.status) == ("error", 1, None)
                assert words in result.message and "\n" not in result.message, result.message


def test_refuses_what_cannot_be_streamed():
    with ControllerSim("127.0.0.1", port=0) as sim:
        late = trajectory(10, lead_in_s=-1)
        result = stream(late, *sim.address)
        assert result.reason == "error" and "in the past on the controller's clock" in result.message
        shifted = stream(late, *sim.address, start_ns=time.time_ns() + 200 * MS, lead_s=0.5)
        assert shifted.reason == "done", shifted.message
        for bad in (dict(poll_hz=1.0), dict(lead_s=0.0), dict(reply_timeout_s=-1), dict(reconnect_s=-1)):
            with pytest.raises(ConfigError):
                stream(late, *sim.address, **bad)
        with pytest.raises(ConfigError):
            stream([1, 2, 3], *sim.address)


def test_offset_estimate_uses_the_shortest_round_trip():
    assert estimate_offset_ns([0, 1000, 2000], [5600, 6500, 7900], [1000, 1200, 2600]) == (5400, 200)


# -- deadlines, the watchdog floor, the token, the owner (a misbehaving controller on loopback) -----------

def timed_stream(sp, controller, **options):
    begin = time.monotonic()
    host, port = controller.address.split(":")
    result = stream(sp, host, int(port), **options)
    return result, time.monotonic() - begin


def test_a_controller_that_keeps_its_buffer_full_is_stopped_before_a_setpoint_would_be_late():
    sp = trajectory(200, lead_in_s=0.6)
    with MisbehavingController(full=True) as controller:
        result, elapsed_s = timed_stream(sp, controller, lead_s=0.5)
        verbs = controller.verbs()
    assert (result.reason, result.exit_status, result.sent) == ("error", 1, 0), result.message
    assert "setpoints would arrive late: setpoint 1 of 200" in result.message
    assert "level 5000 of capacity 5000" in result.message and "STOP, STATUS and BYE sent" in result.message
    assert verbs[-3:] == ["STOP", "STATUS", "BYE"] and "APPEND" not in verbs and "START" not in verbs
    # it waited until the first setpoint was due within a tick (0.25 s), not longer than it had to ...
    stop_ns = next(t for t, line in controller.commands if line == "STOP")
    assert stop_ns >= sp.time_ns[0] - 0.25e9 and elapsed_s > 0.6 - 0.25
    assert elapsed_s < 10.0  # ... and then ended (a guard against hanging: it used to poll forever)


def test_a_controller_that_refuses_every_batch_as_full_is_an_error_at_once():
    sp = trajectory(200, lead_in_s=0.6)
    with MisbehavingController(err_full=True) as controller:
        result, elapsed_s = timed_stream(sp, controller, lead_s=0.5)
        verbs = controller.verbs()
    assert (result.reason, result.exit_status, result.error.code) == ("error", 1, "FULL")
    assert verbs.count("APPEND") == 2 and verbs[-3:] == ["STOP", "STATUS", "BYE"]  # one FULL is retried, not two
    assert elapsed_s < 10.0  # a guard: it ends long before the first setpoint's time (0.6 s away)


def test_a_controller_that_stays_armed_is_stopped_after_the_bound():
    sp = trajectory(100, lead_in_s=0.4)
    with MisbehavingController(after_start="ARMED") as controller:
        result, elapsed_s = timed_stream(sp, controller, lead_s=0.5, end_timeout_s=0.5)
        stop_ns = next(t for t, line in controller.commands if line == "STOP")
        verbs = controller.verbs()
    assert (result.reason, result.exit_status) == ("error", 1), result.message
    assert "is still ARMED" in result.message and "the bound is 0.5 s" in result.message
    assert verbs[-3:] == ["STOP", "STATUS", "BYE"]
    assert (stop_ns - sp.time_ns[0]) / 1e9 > 0.5  # not before the bound
    assert elapsed_s < 10.0  # a guard against hanging (it used to poll forever)


def test_a_controller_that_never_reaches_done_is_stopped_after_the_bound():
    sp = trajectory(60, lead_in_s=0.3)
    with MisbehavingController(never_done=True) as controller:
        result, elapsed_s = timed_stream(sp, controller, lead_s=0.5, end_timeout_s=0.4)
        stop_ns = next(t for t, line in controller.commands if line == "STOP")
        verbs = controller.verbs()
    assert (result.reason, result.exit_status, result.sent) == ("error", 1, 60), result.message
    assert "has not reached DONE 0.4 s after the last setpoint's time (RUNNING" in result.message
    assert verbs[-3:] == ["STOP", "STATUS", "BYE"]
    assert (stop_ns - sp.time_ns[-1]) / 1e9 > 0.4 and elapsed_s < 10.0  # not before the bound; a guard


def test_a_watchdog_at_the_floor_is_accepted():
    sp = trajectory(30, lead_in_s=0.3)
    with MisbehavingController(watchdog_ms=WATCHDOG_FLOOR_MS) as controller:
        result, _ = timed_stream(sp, controller, lead_s=0.5)
    assert result.reason == "done", result.message


def test_a_watchdog_below_the_floor_is_refused_at_hello_and_never_polled():
    sp = trajectory(100, lead_in_s=0.5)
    with MisbehavingController(watchdog_ms=WATCHDOG_FLOOR_MS - 1) as controller:
        result, elapsed_s = timed_stream(sp, controller)
        verbs = controller.verbs()
    assert (result.reason, result.exit_status, result.statuses) == ("error", 1, 0)
    assert f"watchdog of 99 ms, below the {WATCHDOG_FLOOR_MS} ms" in result.message
    assert verbs == ["HELLO", "BYE"] and result.controller == "misbehaving"
    assert elapsed_s < 10.0  # a guard


def test_status_polling_is_capped_at_30_hz():
    """--poll-hz 30, the most it takes: STATUS about every 33 ms, never faster (a late tick restarts the cadence)."""
    sp = trajectory(80, lead_in_s=0.3)
    run = Run(sp, lead_s=0.5, poll_hz=MAX_POLL_HZ)
    assert run.result.reason == "done", run.result.message
    polls_ns = np.array([received for received, _ in run.statuses])
    gaps_s = np.diff(polls_ns) / 1e9
    assert np.median(gaps_s) > 0.9 / MAX_POLL_HZ
    assert len(polls_ns) < (polls_ns[-1] - polls_ns[0]) / 1e9 * MAX_POLL_HZ + 3
    with pytest.raises(ConfigError, match="poll_hz: must be within"):
        stream(sp, "127.0.0.1", 1, poll_hz=MAX_POLL_HZ + 1)
    with pytest.raises(ConfigError, match="end_timeout_s"):
        stream(sp, "127.0.0.1", 1, end_timeout_s=0)


TOKEN = "s3cret.Token_0123456789+/="


def test_the_token_is_sent_with_hello_and_again_on_reconnection():
    sp = trajectory(120, lead_in_s=0.4)
    with MisbehavingController(token=TOKEN, drop_after_appends=2) as controller:
        result, _ = timed_stream(sp, controller, lead_s=0.5, token=TOKEN)
        hellos = list(controller.hellos)
    assert (result.reason, result.reconnects, result.sent) == ("done", 1, 120), result.message
    assert hellos == [f"HELLO tracker 1 6 token={TOKEN}"] * 2


@pytest.mark.parametrize("token, words", [(None, "authentication required (the controller needs its token: none "
                                                  "was given)"),
                                          ("0123456789abcdefXYZ", "authentication failed for token <token> (the "
                                                                  "controller needs its token: this one is not it)")],
                         ids=["none", "wrong"])
def test_a_refused_token_is_one_line_that_never_shows_it(token, words):
    sp = trajectory(50, lead_in_s=0.4)
    with MisbehavingController(token=TOKEN, echo_token=True) as controller:
        result, _ = timed_stream(sp, controller, token=token)
        verbs = controller.verbs()
    assert (result.reason, result.controller, result.error.code) == ("error", None, "STATE")
    assert words in result.message and "\n" not in result.message, result.message
    assert "0123456789abcdefXYZ" not in result.message and TOKEN not in result.message
    assert verbs == ["HELLO", "BYE"]  # no STOP: it was never ours


def test_an_observer_reply_is_an_error_before_anything_changes_motion():
    sp = trajectory(50, lead_in_s=0.4)
    with MisbehavingController(observer=True) as controller:
        result, _ = timed_stream(sp, controller)
        verbs = controller.verbs()
    assert (result.reason, result.exit_status, result.controller) == ("error", 1, "misbehaving")
    assert "another connection owns controller misbehaving" in result.message
    assert verbs == ["HELLO", "BYE"]
