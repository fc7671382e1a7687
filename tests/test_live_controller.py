"""The simulated controller without sockets, on a fake clock: actuator law, state machine, determinism."""

import math

import numpy as np
import pytest

from tracker.live.actuators import Actuators, hermite_length_mm
from tracker.live.controller import ControllerCore, Session
from tracker.live.protocol import format_setpoint, parse_level_reply, parse_status

MS = 1_000_000
T0 = 1_800_000_000_000_000_000  # a grid time (multiple of 1 ms)


class FakeClock:
    def __init__(self, now_ns=T0):
        self.now_ns = now_ns

    def __call__(self):
        return self.now_ns


def actuators(length_mm=1000.0, **options):
    params = dict(lag_s=0.02, speed_max_mm_s=100.0, acceleration_max_mm_s2=500.0, stroke_min_mm=550.0,
                  stroke_max_mm=1400.0, step_s=0.001)
    params.update(options)
    return Actuators(length_mm, **params)


# -- actuators -------------------------------------------------------------------------------------

def test_hermite_reproduces_cubics_and_holds_the_ends():
    t = np.array([0, 1, 3]) * 10**9
    f = lambda s: 2 + s - 0.5 * s**2 + 0.25 * s**3  # noqa: E731 - a cubic, exact for cubic Hermite
    df = lambda s: 1 - s + 0.75 * s**2  # noqa: E731
    s = t / 1e9
    p = np.repeat(f(s)[:, None], 6, axis=1)
    v = np.repeat(df(s)[:, None], 6, axis=1)
    q = np.array([0.25, 0.5, 1.0, 2.2, 2.9]) * 1e9
    assert np.allclose(hermite_length_mm(q.astype(np.int64), t, p, v)[:, 0], f(q / 1e9))
    ends = hermite_length_mm([-10**9, 5 * 10**9], t, p, v)[:, 0]
    assert ends.tolist() == [p[0, 0], p[-1, 0]]
    assert hermite_length_mm([7, 8], t[:1], p[:1], v[:1]).shape == (2, 6)


def test_lag_alone_is_exact_first_order():
    a = actuators(1000.0, speed_max_mm_s=1e9, acceleration_max_mm_s2=1e12)
    a.retarget(np.full(6, 1001.0))  # a jump now
    made, hit = a.follow(np.full((50, 6), 1001.0))
    assert (made, hit) == (50, False)
    assert a.length_mm[0] == pytest.approx(1001.0 - math.exp(-50e-3 / 0.02), abs=1e-9)


def test_ramp_is_trailed_by_velocity_times_lag():
    a = actuators(1000.0)
    velocity = np.array([50.0, -40, 30, -20, 10, 0])
    t = np.arange(1, 1001) * 1e-3
    a.follow(1000.0 + velocity * t[:, None])  # from rest: the acceleration limit shapes the start
    error = 1000.0 + velocity * t[-1] - a.length_mm
    assert error == pytest.approx(velocity * 0.02, abs=1e-9)


def test_speed_and_acceleration_limits():
    a = actuators(1000.0)
    v = []
    for _ in range(1600):  # 100 mm at 100 mm/s, 0.2 s each to accelerate and brake
        a.follow(np.full((1, 6), 1100.0))
        v.append(a.velocity_mm_s[0])
    v = np.array(v)
    assert v.max() == pytest.approx(100.0)
    assert np.abs(np.diff(v)).max() <= 500.0 * 1e-3 + 1e-9
    assert a.length_mm[0] <= 1100.0 + 0.01  # braking distance respected: no overshoot worth the name
    assert v[-1] == pytest.approx(0.0, abs=0.5)


def test_braking_to_the_stopping_point():
    a = actuators(1000.0)
    a.follow(1000.0 + 80.0 * np.arange(1, 1001)[:, None] * 1e-3 * np.ones(6))
    hold = a.stopping_point_mm()
    assert hold[0] == pytest.approx(a.length_mm[0] + 80.0**2 / 1000.0, abs=0.5)
    a.retarget(hold)
    a.follow(np.repeat(hold[None], 400, axis=0))
    assert np.abs(a.length_mm - hold).max() < 0.05 and np.abs(a.velocity_mm_s).max() < 0.5


def test_stroke_end_stops_every_leg():
    a = actuators(1395.0)
    made, hit = a.follow(np.full((500, 6), 1500.0))
    assert hit and made < 500
    assert a.length_mm.max() == 1400.0 and not a.velocity_mm_s.any()


# -- the state machine -----------------------------------------------------------------------------

def core(clock, **options):
    return ControllerCore(clock_ns=clock, initial_length_mm=1000.0, **options)


def say(c, session, *lines):
    replies = [c.receive(session, line.encode() + b"\n") for line in lines]
    return [r for r in replies if r is not None]


def batch(times_ns, length_mm=1000.0, velocity_mm_s=0.0):
    return [f"APPEND {len(times_ns)}"] + [format_setpoint(t, [length_mm] * 6, [velocity_mm_s] * 6) for t in times_ns]


def test_state_machine_on_the_grid():
    clock = FakeClock()
    c = core(clock, watchdog_ms=10_000)
    s = Session()
    assert say(c, s, "HELLO tracker 1 6") == ["OK tracker-sim 5000 10000"]
    times = [T0 + 100 * MS + i * 10 * MS for i in range(11)]
    (reply,) = say(c, s, *batch(times))
    assert parse_level_reply(reply) == 11
    assert say(c, s, f"START {T0 + 50 * MS}") == ["OK"]
    assert c.state == "ARMED"
    clock.now_ns = T0 + 50 * MS - 1
    assert c.status().state == "ARMED"
    clock.now_ns = T0 + 50 * MS + 400_000  # the grid is 1 ms: the controller's time is on it
    status = parse_status(say(c, s, "STATUS")[0])
    assert (status.state, status.time_ns, status.level) == ("RUNNING", T0 + 50 * MS, 11)
    clock.now_ns = times[3]
    assert c.status().level == 7  # setpoints 0..3 reached
    clock.now_ns = times[-1] - 1
    assert c.status().state == "RUNNING" and c.status().level == 1
    clock.now_ns = times[-1]
    assert c.status().state == "DONE" and c.status().level == 0
    # DONE keeps the ORDER reference; APPEND + START again continue
    assert say(c, s, *batch([times[-1]]))[0].startswith("ERR ORDER")
    clock.now_ns += 1
    assert say(c, s, *batch([times[-1] + 10 * MS]), f"START {clock.now_ns}") == ["OK 1", "OK"]
    assert say(c, s, "CLEAR")[0].startswith("ERR STATE")
    assert say(c, s, "STOP", "STATUS")[1].startswith("STATUS STOPPED")
    assert say(c, s, "START 1")[0].startswith("ERR STATE")  # STOPPED: CLEAR first
    assert say(c, s, "CLEAR", "STATUS")[1].startswith("STATUS IDLE")


def test_watchdog_fires_at_its_threshold():
    clock = FakeClock()
    c = core(clock, watchdog_ms=100)
    s = Session()
    say(c, s, "HELLO tracker 1 6", *batch([T0 + 500 * MS, T0 + 600 * MS]), f"START {T0 + 500 * MS}")
    clock.now_ns = T0 + 100 * MS - 1
    assert c.status().state == "ARMED"
    clock.now_ns = T0 + 100 * MS
    status = c.status()
    assert (status.state, status.fault, status.level) == ("STOPPED", "WATCHDOG", 0)
    assert say(c, s, *batch([T0 + 700 * MS]))[0].startswith("ERR STATE")
    assert say(c, s, "STOP") == ["OK"] and c.status().fault == "WATCHDOG"  # a second STOP keeps the reason
    assert say(c, s, "CLEAR", "STATUS")[1].endswith(" 0")  # acknowledged: fault 0


def test_injected_limit_after_n_executed_setpoints():
    clock = FakeClock()
    c = core(clock, watchdog_ms=10_000, limit_after=3)
    s = Session()
    times = [T0 + (10 + i) * MS for i in range(5)]
    say(c, s, "HELLO tracker 1 6", *batch(times), f"START {times[0]}")
    clock.now_ns = times[2] - 1
    assert c.status().state == "RUNNING"
    clock.now_ns = times[2]
    assert (c.status().state, c.status().fault) == ("FAULT", "LIMIT")
    assert say(c, s, "STOP", "START 1")[1].startswith("ERR STATE")
    assert c.status().state == "FAULT"


def test_leg_reaching_its_stroke_end_is_a_fault():
    clock = FakeClock()
    c = ControllerCore(clock_ns=clock, initial_length_mm=1398.0, watchdog_ms=10_000)
    s = Session()
    # both setpoints within the stroke, but the Hermite curve between them peaks at 1413 mm
    say(c, s, "HELLO tracker 1 6", "APPEND 2", format_setpoint(T0 + 10 * MS, [1398.0] * 6, [60.0] * 6),
        format_setpoint(T0 + 1010 * MS, [1398.0] * 6, [-60.0] * 6), f"START {T0 + 10 * MS}")
    clock.now_ns = T0 + 1000 * MS
    status = c.status()
    assert (status.state, status.fault) == ("FAULT", "LIMIT")
    assert max(status.length_mm) <= 1400.0


def test_motion_is_a_function_of_the_clock_readings():
    def run():
        clock = FakeClock()
        c = core(clock, watchdog_ms=10_000)
        s = Session()
        times = [T0 + 20 * MS + i * 10 * MS for i in range(40)]
        lengths = [1000.0 + 20 * math.sin(i / 6) for i in range(40)]
        say(c, s, "HELLO tracker 1 6", f"APPEND {len(times)}",
            *[format_setpoint(t, [x] * 6, [20 / 0.06 * math.cos(i / 6)] * 6) for i, (t, x) in
              enumerate(zip(times, lengths))], f"START {times[0]}")
        out = []
        for step in (3, 7, 50, 1, 120, 33, 200):  # irregular readings
            clock.now_ns += step * MS + 123
            out.append(c.status())
        return out

    assert run() == run()


def test_motion_does_not_depend_on_how_often_the_controller_is_advanced():
    def run(looks):
        clock = FakeClock()
        c = core(clock, watchdog_ms=10_000)
        s = Session()
        times = [T0 + 20 * MS + i * 10 * MS for i in range(40)]
        say(c, s, "HELLO tracker 1 6", f"APPEND {len(times)}",
            *[format_setpoint(t, [1000.0 + 0.5 * i] * 6, [50.0] * 6) for i, t in enumerate(times)],
            f"START {times[0]}")
        for at in looks:
            clock.now_ns = T0 + at
            c.advance()
        clock.now_ns = T0 + 450 * MS
        return c.status(), c.actuators.velocity_mm_s.tolist()

    assert run([]) == run([i * 7 * MS + 13 for i in range(60)]) == run([400 * MS])


def test_options_are_checked():
    from tracker.exceptions import ConfigError

    for bad in (dict(capacity=0), dict(watchdog_ms=0), dict(lag_s=-1), dict(speed_max_mm_s=0),
                dict(stroke_mm=(1400, 550)), dict(name="two words"), dict(initial_length_mm=2000.0)):
        with pytest.raises(ConfigError):
            ControllerCore(**bad)


# -- owner, observers, STOP anywhere, bounded batches (issue 14) --------------------------------------

def talk(c, session, *lines):
    """Every reply line to the lines, in order (a STOP that ends a batch has two)."""
    return [reply for line in lines for reply in c.replies(session, line.encode() + b"\n")]


def test_only_the_owner_feeds_the_watchdog():
    clock = FakeClock()
    c = core(clock, watchdog_ms=100)
    owner, observer, stranger = Session(), Session(), Session()
    assert talk(c, owner, "HELLO tracker 1 6") == ["OK tracker-sim 5000 100"]
    assert talk(c, observer, "HELLO tracker 1 6") == ["OK tracker-sim 5000 100 observer"]
    talk(c, owner, *batch([T0 + 500 * MS, T0 + 600 * MS]), f"START {T0 + 500 * MS}")
    for step in range(1, 10):  # the others talk every 10 ms; the owner is silent from T0
        clock.now_ns = T0 + step * 10 * MS
        talk(c, observer, "STATUS")
        talk(c, stranger, "x")
    clock.now_ns = T0 + 100 * MS - 1
    assert c.status().state == "ARMED"
    clock.now_ns = T0 + 100 * MS  # exactly the owner's last line + the watchdog
    assert (c.status().state, c.status().fault) == ("STOPPED", "WATCHDOG")


def test_observers_may_stop_and_look_but_not_move():
    clock = FakeClock()
    c = core(clock, watchdog_ms=10_000)
    owner, observer, stranger = Session(), Session(), Session()
    talk(c, owner, "HELLO tracker 1 6")
    assert talk(c, observer, "HELLO tracker 1 6")[0].endswith(" observer")
    assert talk(c, owner, *batch([T0 + 500 * MS])) == ["OK 1"]
    owned = "ERR STATE another connection owns the controller"
    assert talk(c, observer, *batch([T0 + 600 * MS])) == [owned]  # its line consumed: the next is a command
    assert talk(c, observer, "CLEAR", f"START {T0 + 400 * MS}", "PING") == [owned, owned, f"PONG {T0}"]
    assert c.level() == 1 and talk(c, observer, "STATUS")[0].startswith("STATUS IDLE ")
    assert talk(c, stranger, "STATUS") == ["ERR STATE send HELLO first"]
    assert talk(c, stranger, "STOP") == ["OK"] and c.state == "STOPPED" and c.level() == 0  # STOP: anyone
    c.disconnect(owner)  # the owner's connection closed: the next HELLO takes it
    assert talk(c, observer, "HELLO tracker 1 6", "CLEAR") == ["OK tracker-sim 5000 10000", "OK"]
    assert talk(c, stranger, "HELLO tracker 1 6") == ["OK tracker-sim 5000 10000 observer"]


def test_stop_inside_a_batch_aborts_it_and_stops_at_once():
    clock = FakeClock()
    c = core(clock, watchdog_ms=10_000)
    s = Session()
    times = [T0 + 10 * MS + i * 10 * MS for i in range(50)]
    talk(c, s, "HELLO tracker 1 6", *batch(times[:10]), f"START {times[0]}")
    clock.now_ns = times[3]
    assert c.status().state == "RUNNING"
    lines = batch(times[10:20])
    replies = talk(c, s, *lines[:4], "STOP", *lines[4:6], "PING")
    assert replies[:2] == ["ERR STATE batch aborted by STOP", "OK"]
    assert [r.split(" ")[:2] for r in replies[2:4]] == [["ERR", "SYNTAX"]] * 2  # the lines after it: commands
    assert replies[4] == f"PONG {times[3]}"
    status = c.status()
    assert (status.state, status.level) == ("STOPPED", 0)
    assert [verb for _, verb in c.commands].count("STOP") == 1


def test_append_beyond_the_free_capacity_is_refused_before_its_lines_and_they_are_not_kept():
    clock = FakeClock()
    c = core(clock, capacity=5, watchdog_ms=10_000)
    s = Session()
    talk(c, s, "HELLO tracker 1 6")
    assert c.receive(s, b"APPEND 1000000\n") == "ERR FULL batch of 1000000 does not fit: level 0 of 5"
    line = (format_setpoint(T0 + MS, [1000.0] * 6, [0.0] * 6) + "\n").encode()
    for _ in range(20_000):  # its lines keep coming: consumed, not parsed, not held
        assert c.receive(s, line) is None
    assert len(s.batch) == 0 and s.discard == 1_000_000 - 20_000 and c.setpoint_lines == 20_000
    assert c.receive(s, b"STOP\n") == "OK"  # a STOP among them still stops, and ends the discarding
    assert talk(c, s, "CLEAR", *batch([T0 + MS] * 1)) == ["OK", "OK 1"]


def test_a_wrong_token_three_times_closes_the_connection_and_stop_needs_none():
    clock = FakeClock()
    token = "correct-horse-battery-staple"
    events = []
    c = core(clock, token=token, on_event=events.append)
    s = Session()
    assert talk(c, s, "HELLO tracker 1 6") == ["ERR STATE authentication required"]
    assert talk(c, s, "AUTH wrong-token-wrong-token") == ["ERR STATE authentication failed"]
    assert talk(c, s, "HELLO tracker 1 6 token=another-wrong-one") == ["ERR STATE authentication failed"]
    assert not s.closing
    assert talk(c, s, "STOP") == ["OK"]
    assert talk(c, s, "AUTH yet-another-wrong-one") == ["ERR STATE authentication failed"] and s.closing
    assert talk(c, s, f"AUTH {token}") == []  # closing: nothing more is answered
    ok = Session()
    assert talk(c, ok, f"HELLO tracker 1 6 token={token}") == ["OK tracker-sim 5000 500"]
    by_auth = Session()
    assert talk(c, by_auth, f"AUTH {token}", "HELLO tracker 1 6") == ["OK", "OK tracker-sim 5000 500 observer"]
    talk(c, ok, f"APPEND 2 {token}", token, f"AUTH {token} x", f"HELLO tracker 1 6 token={token}x")
    assert events and not any(token in line for line in events)


def test_histories_keep_their_last_entries():
    clock = FakeClock()
    c = core(clock, history=100, watchdog_ms=10_000)
    s = Session()
    talk(c, s, "HELLO tracker 1 6", *["PING"] * 500)
    times = [T0 + (1 + i) * MS for i in range(150)]
    talk(c, s, *batch(times))
    assert len(c.commands) == 100 and [verb for _, verb in c.commands][-2:] == ["PING", "APPEND"]
    assert [t for _, t in c.accepted] == times[-100:]
