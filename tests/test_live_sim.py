"""The controller simulator over loopback, driven by a raw socket client: error codes, watchdog, CLI entry."""

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

from tracker.exceptions import ConfigError
from tracker.live.protocol import MAX_LINE_BYTES, format_setpoint, parse_status
from tracker.live.sim import ControllerSim, Fault, parse_fault, run_controller_sim

MS = 1_000_000
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class Raw:
    """A client that writes exactly what it is told and reads reply lines."""

    def __init__(self, address, timeout_s=2.0):
        self.sock = socket.create_connection(address, timeout=timeout_s)
        self.file = self.sock.makefile("rb")

    def send(self, *lines, end="\n"):
        self.sock.sendall("".join(line + end for line in lines).encode())

    def reply(self):
        return self.file.readline().decode().rstrip("\r\n")

    def ask(self, *lines):
        self.send(*lines)
        return self.reply()

    def level(self):
        return parse_status(self.ask("STATUS")).level

    def close(self):
        self.file.close()
        self.sock.close()


def points(times_ns, length_mm=1000.0):
    return [format_setpoint(t, [length_mm] * 6, [0.0] * 6) for t in times_ns]


def later(ms):
    return time.time_ns() + ms * MS


@pytest.fixture
def sim():
    with ControllerSim("127.0.0.1", port=0, capacity=5, watchdog_ms=2000) as sim:
        yield sim


@pytest.fixture
def raw(sim):
    client = Raw(sim.address)
    assert client.ask("HELLO tracker 1 6") == "OK tracker-sim 5 2000"
    yield client
    client.close()


def test_syntax(raw):
    for line in ("FROB", "hello tracker 1 6", "STATUS ", "APPEND x", "APPEND 0", "START soon", ""):
        assert raw.ask(line).startswith("ERR SYNTAX"), line
    assert raw.ask("HELLO tracker 2 6") == "ERR SYNTAX this controller speaks tracker 1 6, not tracker 2 6"
    raw.send("PING", end="\r\n")
    assert raw.reply().startswith("PONG ")
    raw.send("X" * 5000)  # overlong: read to its end, one SYNTAX, and the stream is still in step
    assert raw.ask("PING").startswith("ERR SYNTAX line too long")
    assert raw.reply().startswith("PONG ")
    # a bad line in a batch: the n lines are still consumed, one reply after the n-th, nothing kept
    t = later(5000)
    raw.send("APPEND 3", *points([t])[:1], "STATUS", *points([t + MS]))
    assert raw.ask("PING").startswith("ERR SYNTAX line 2: not a setpoint line")
    assert raw.reply().startswith("PONG ")
    assert raw.level() == 0


def test_order(raw):
    t = later(5000)
    assert raw.ask("APPEND 2", *points([t + MS, t])).startswith("ERR ORDER line 2")
    assert raw.ask("APPEND 2", *points([t, t + MS])) == "OK 2"
    assert raw.ask("APPEND 2", *points([t + 2 * MS, t + MS])).startswith("ERR ORDER line 2")
    assert raw.ask("APPEND 1", *points([t + MS])).startswith("ERR ORDER line 1")  # across batches
    assert raw.ask(f"START {t + 1}").startswith("ERR ORDER")  # after the first setpoint
    assert raw.level() == 2


def test_full(raw):
    t = later(5000)
    assert raw.ask("APPEND 4", *points([t + i * MS for i in range(4)])) == "OK 4"
    assert raw.ask("APPEND 2", *points([t + 10 * MS, t + 11 * MS])) == "ERR FULL batch of 2 does not fit: level 4 of 5"
    assert raw.ask("APPEND 1", *points([t + 10 * MS])) == "OK 5"
    assert raw.level() == 5


def test_late(raw):
    past, future = later(-1), later(5000)
    assert raw.ask("APPEND 2", *points([future, future + MS])) == "OK 2"
    assert raw.ask("APPEND 2", *points([future + 2 * MS, past])).startswith("ERR ORDER")  # order first
    stale = points([past])
    assert raw.ask("APPEND 1", *stale).startswith("ERR ORDER")  # still before the last accepted
    assert raw.ask("CLEAR") == "OK"
    assert raw.ask("APPEND 1", *stale).startswith("ERR LATE line 1")
    assert raw.ask("APPEND 1", *points([future])) == "OK 1"
    assert raw.ask(f"START {later(-1)}").startswith("ERR LATE")
    assert raw.level() == 1


def test_limit(raw):
    t = later(5000)
    for length_mm in (1400.01, 549.99):
        reply = raw.ask("APPEND 2", *points([t]), *points([t + MS], length_mm))
        assert reply.startswith("ERR LIMIT line 2: leg 1 length"), reply
    assert raw.ask("APPEND 2", *points([t], 550.0), *points([t + MS], 1400.0)) == "OK 2"  # the ends are in


def test_state(sim, raw):
    fresh = Raw(sim.address)
    assert fresh.ask("STATUS") == "ERR STATE send HELLO first"
    t = later(5000)
    assert fresh.ask("APPEND 1", *points([t])) == "ERR STATE send HELLO first"  # the line was consumed
    assert fresh.ask("BYE") == "OK" and fresh.reply() == ""  # then the controller closes
    fresh.close()
    assert raw.ask(f"START {later(100)}") == "ERR STATE START with an empty buffer"
    assert raw.ask("APPEND 1", *points([t])) == "OK 1"
    assert raw.ask(f"START {t}") == "OK"
    assert raw.ask("CLEAR") == "ERR STATE CLEAR while ARMED (STOP first)"
    assert raw.ask(f"START {t}") == "ERR STATE START while ARMED"
    assert raw.ask("STOP") == "OK"
    assert raw.ask("APPEND 1", *points([t + MS])) == "ERR STATE APPEND while STOPPED (CLEAR first)"
    assert parse_status(raw.ask("STATUS")).state == "STOPPED"
    assert raw.ask("CLEAR") == "OK" and raw.ask("APPEND 1", *points([t + MS])) == "OK 1"


def test_connections_share_one_controller(sim, raw):
    assert raw.ask("APPEND 1", *points([later(5000)])) == "OK 1"
    other = Raw(sim.address)
    other.ask("HELLO tracker 1 6")
    assert other.level() == 1
    other.close()


def test_watchdog_stops_a_silent_client():
    with ControllerSim("127.0.0.1", port=0, watchdog_ms=150) as sim:
        raw = Raw(sim.address)
        t = later(2000)
        raw.ask("HELLO tracker 1 6")
        raw.ask("APPEND 2", *points([t, t + 100 * MS]))
        assert raw.ask(f"START {t}") == "OK"
        time.sleep(0.4)  # silence
        status = sim.status()
        assert (status.state, status.fault, status.level) == ("STOPPED", "WATCHDOG", 0)
        assert raw.ask("STATUS").startswith("STATUS STOPPED ")
        raw.close()


def test_injected_refusal():
    with ControllerSim("127.0.0.1", port=0, faults=["refuse-batch=2:FULL"]) as sim:
        raw = Raw(sim.address)
        raw.ask("HELLO tracker 1 6")
        t = later(5000)
        assert raw.ask("APPEND 1", *points([t])) == "OK 1"
        assert raw.ask("APPEND 1", *points([t + MS])) == "ERR FULL injected: batch 2 refused"
        assert raw.ask("APPEND 1", *points([t + MS])) == "OK 2"
        raw.close()


def test_parse_fault():
    assert parse_fault("drop-after=250") == Fault("drop-after", 250)
    assert parse_fault("drop-after=250:300") == Fault("drop-after", 250, pause_ms=300)
    assert parse_fault("refuse-batch=3") == Fault("refuse-batch", 3, "LIMIT")
    assert parse_fault("stall-after=7").kind == "stall-after"
    assert parse_fault("vanish-after=7").kind == "vanish-after"
    assert parse_fault("limit-after=9") == Fault("limit-after", 9)
    for text in ("drop-after", "drop-after=0", "drop-after=x", "explode=3", "refuse-batch=3:OOPS",
                 "limit-after=3:4", "drop-after=3:soon"):
        with pytest.raises(ConfigError):
            parse_fault(text)


def test_run_controller_sim_ends_on_stop_event_and_reports_a_busy_port():
    stop = threading.Event()
    log = []
    thread = threading.Thread(target=lambda: log.append(run_controller_sim("127.0.0.1:0", stop_event=stop,
                                                                           log=log.append)))
    thread.start()
    deadline = time.monotonic() + 5
    while not any("listening on" in line for line in log) and time.monotonic() < deadline:
        time.sleep(0.01)
    port = int(re.search(r"listening on 127\.0\.0\.1:(\d+)", log[0]).group(1))
    busy = []
    assert run_controller_sim(f"127.0.0.1:{port}", log=busy.append) == 1
    assert busy == [f"controller-sim: cannot listen on 127.0.0.1:{port}: address already in use"]
    stop.set()
    thread.join(5)
    assert log[-1] == 0 and "stopped (IDLE, fault 0)" in log[-2]
    with pytest.raises(ConfigError):
        run_controller_sim("127.0.0.1:99999")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_controller_sim_process_stops_cleanly_on_signals(signum):
    code = "import sys; from tracker.live.sim import run_controller_sim; sys.exit(run_controller_sim('127.0.0.1:0'))"
    process = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stderr=subprocess.PIPE, text=True)
    try:
        first = process.stderr.readline()
        port = int(re.search(r"listening on 127\.0\.0\.1:(\d+)", first).group(1))
        raw = Raw(("127.0.0.1", port))
        assert raw.ask("HELLO tracker 1 6").startswith("OK tracker-sim ")
        process.send_signal(signum)
        assert process.wait(5) == 0
        rest = process.stderr.read()
        assert "Traceback" not in rest and "stopped (IDLE, fault 0)" in rest
        raw.close()
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


# -- what holds and must keep holding (issue 14) --------------------------------------------------------------

MALFORMED = ["FROB", "hello tracker 1 6", "HELLO tracker 1", "HELLO tracker 1 6 7", "HELLO  tracker 1 6",
             "HELLO tracker one 6", "CLEAR ", "CLEAR now", "APPEND", "APPEND 0", "APPEND -1", "APPEND 1000001",
             "APPEND 2.5", "START", "START -5", "START 1 2", "STATUS?", "PING PONG", "BYE\t", " STOP", "STOP ",
             "AUTH short"]


def test_22_malformed_lines_get_one_syntax_error_each(raw):
    assert len(MALFORMED) == 22
    raw.send(*MALFORMED, "PING")
    replies = [raw.reply() for _ in range(23)]
    assert [r.split(" ")[:2] for r in replies[:22]] == [["ERR", "SYNTAX"]] * 22, replies
    assert replies[22].startswith("PONG ")


def test_a_10_mb_line_without_newline_is_one_syntax_error_and_nothing_is_held(sim, raw):
    chunk = b"x" * 1_000_000
    for _ in range(10):
        raw.sock.sendall(chunk)
    assert sim.resources()["inbox_bytes"] < MAX_LINE_BYTES
    raw.send("", "PING")  # the newline that ends it, then a command
    assert raw.reply() == "ERR SYNTAX line too long"
    assert raw.reply().startswith("PONG ")


def test_200_rapid_connects_leave_it_serving(sim):
    for i in range(200):
        sock = socket.create_connection(sim.address, timeout=5)
        if i % 2:
            sock.sendall(b"HELLO tracker 1 6\nBYE\n")
        sock.close()
    client = Raw(sim.address)
    assert client.ask("HELLO tracker 1 6") == "OK tracker-sim 5 2000"
    client.close()
