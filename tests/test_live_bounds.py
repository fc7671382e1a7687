"""The simulator cannot be knocked over (issue 14): each attack of the issue against a real ``tracker controller-sim``
process on loopback, its memory read from outside (/proc), and the bounds in process: connection cap, eviction of
idle connections, the HELLO deadline, unsent output, the event log."""

from pathlib import Path
import re
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest
from test_live_sim import Raw, later, points

import tracker.live.sim as sim_module
from tracker.live.sim import MAX_OVERFLOW, ControllerSim

ROOT = Path(__file__).resolve().parents[1]
SETPOINT_TAIL = " 1000.0000" * 6 + " 0.0000" * 6
MS = 1_000_000


class Child:
    """``tracker controller-sim`` in a child process (its open files limited to ``nofile``), memory from /proc."""

    def __init__(self, *argv, nofile=None):
        limit = f"resource.setrlimit(resource.RLIMIT_NOFILE, ({nofile}, {nofile}))" if nofile else "pass"
        code = (f"import resource, runpy, sys; {limit}; sys.argv = ['tracker', 'controller-sim', '--listen', "
                f"'127.0.0.1:0', *{list(argv)!r}]; runpy.run_module('tracker', run_name='__main__')")
        self.process = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stderr=subprocess.PIPE, text=True)
        first = self.process.stderr.readline()
        self.port = int(re.search(r"listening on 127\.0\.0\.1:(\d+)", first).group(1))
        self.lines = [first]
        self._reader = threading.Thread(target=lambda: self.lines.extend(self.process.stderr), daemon=True)
        self._reader.start()

    @property
    def address(self):
        return ("127.0.0.1", self.port)

    def memory_mb(self, key="VmHWM"):
        """The child's peak (VmHWM) or current (VmRSS) resident memory in MB."""
        text = Path(f"/proc/{self.process.pid}/status").read_text()
        return int(re.search(rf"{key}:\s+(\d+) kB", text).group(1)) / 1024

    def stop(self):
        """SIGTERM; return (exit status, stderr)."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        try:
            code = self.process.wait(10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            code = self.process.wait()
        self._reader.join(5)
        return code, "".join(self.lines)


@pytest.fixture
def child_factory():
    children = []

    def make(*argv, nofile=None):
        children.append(Child(*argv, nofile=nofile))
        return children[-1]

    yield make
    for child in children:
        child.stop()


def hello(address):
    raw = Raw(address, timeout_s=5.0)
    reply = raw.ask("HELLO tracker 1 6")
    raw.close()
    return reply


def test_268_idle_connections_under_256_descriptors_do_not_kill_it(child_factory):
    child = child_factory(nofile=256)
    first_connect = time.monotonic()  # before any accept: no overflow connection is older than the time since
    idle = [socket.create_connection(child.address, timeout=5) for _ in range(268)]
    time.sleep(0.3)
    assert child.process.poll() is None  # before the fix: OSError [Errno 24], exit 1
    refused = 0
    for sock in idle:  # beyond the 16 served, each was told so and closed
        sock.settimeout(0.01)
        try:
            refused += sock.recv(100) == b"ERR STATE too many connections\n"
        except OSError:
            pass
    if time.monotonic() - first_connect < 0.95:  # 16 more are kept a second for a STOP, then told
        assert refused == 268 - 16 - MAX_OVERFLOW
    else:  # a loaded machine took a second over the above (a full suite at load 5 did): those may be told by now
        assert 268 - 16 - MAX_OVERFLOW <= refused <= 268 - 16
    time.sleep(1.2)  # the idle ones are now older than a second: a client that says HELLO gets a place
    assert hello(child.address) == "OK tracker-sim 5000 500"
    for sock in idle:
        sock.close()
    code, err = child.stop()
    assert code == 0 and "Traceback" not in err


def test_running_out_of_descriptors_on_accept_is_survived(child_factory):
    child = child_factory("--max-connections", "1000", nofile=40)
    held, told = [], 0
    for _ in range(60):
        sock = socket.create_connection(child.address, timeout=5)
        held.append(sock)
    time.sleep(0.5)
    for sock in held:
        sock.settimeout(0.01)
        try:
            told += sock.recv(100) == b"ERR STATE too many connections\n"
        except OSError:
            pass
    assert child.process.poll() is None and told >= 20  # refused with the reserve descriptor, not dead
    for sock in held:
        sock.close()
    time.sleep(0.3)
    assert hello(child.address) == "OK tracker-sim 5000 500"
    code, err = child.stop()
    assert code == 0 and "Traceback" not in err
    # one line on stderr at most once a second, however many accepts failed
    assert 1 <= err.count("cannot accept a connection (Too many open files") <= 3


def test_an_append_of_a_million_whose_lines_keep_coming_does_not_grow_it(child_factory):
    child = child_factory()
    raw = Raw(child.address, timeout_s=10.0)
    raw.ask("HELLO tracker 1 6")
    before_mb = child.memory_mb("VmRSS")
    raw.send("APPEND 1000000")
    assert raw.reply() == "ERR FULL batch of 1000000 does not fit: level 0 of 5000"  # before any line
    t0 = later(3_600_000)
    block = "".join(f"{t0 + i * MS}{SETPOINT_TAIL}\n" for i in range(10_000)).encode()
    for _ in range(4):  # 40 000 lines, 4 MB: before the fix, 0.7 kB more held per line (69 MB per 100 000)
        raw.sock.sendall(block)
    assert raw.ask("STOP") == "OK"
    growth_mb = child.memory_mb("VmHWM") - before_mb
    assert growth_mb < 10, growth_mb
    raw.close()


def test_a_client_that_never_reads_is_dropped_and_memory_stays_bounded(child_factory):
    child = child_factory()
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.settimeout(10)
    sock.connect(child.address)
    sock.sendall(b"HELLO tracker 1 6\n")
    before_mb = child.memory_mb("VmRSS")
    try:  # 100 000 STATUS (700 kB) asking for 10 MB of replies, none read: before the fix every one was held
        sock.sendall(b"STATUS\n" * 100_000)
    except OSError:  # reset: the simulator dropped it
        pass
    deadline = time.monotonic() + 20
    while "bytes of replies unread" not in "".join(child.lines) and time.monotonic() < deadline:
        time.sleep(0.05)
    growth_mb = child.memory_mb("VmHWM") - before_mb
    sock.close()
    code, err = child.stop()
    assert re.search(r"closed \(dropped: \d+ bytes of replies unread\)", err), err[-300:]
    assert growth_mb < 10, growth_mb


def test_the_event_log_is_bounded():
    events = []
    with ControllerSim("127.0.0.1", port=0, on_event=events.append) as sim:
        raw = Raw(sim.address, timeout_s=10.0)
        raw.send(*["FROB"] * 5000)  # one ERR SYNTAX each, and before the fix one stderr line each
        for _ in range(5000):
            assert raw.reply().startswith("ERR SYNTAX unknown command")
        time.sleep(1.1)  # the next window reports what the last one did not show
        assert raw.ask("PING").startswith("ERR STATE")
        raw.close()
    assert len(events) < 200, len(events)
    shown = sum("ERR SYNTAX" in line for line in events)
    hidden = sum(int(n) for n in re.findall(r"controller-sim: (\d+) more event lines", "\n".join(events)))
    assert 5000 <= shown + hidden <= 5002  # the ERR lines, and a connection's line or two among them


# -- in process: the cap, eviction, the HELLO deadline ----------------------------------------------

def test_the_connection_cap_spares_those_that_said_hello(monkeypatch):
    monkeypatch.setattr(sim_module, "EVICT_AFTER_S", 0.2)
    with ControllerSim("127.0.0.1", port=0, max_connections=2) as sim:
        owner, observer = Raw(sim.address), Raw(sim.address)
        owner.ask("HELLO tracker 1 6")
        observer.ask("HELLO tracker 1 6")
        time.sleep(0.3)
        third = Raw(sim.address)
        assert third.reply() == "ERR STATE too many connections" and third.reply() == ""
        observer.close()
        idle = Raw(sim.address)  # no HELLO
        time.sleep(0.3)
        fresh = Raw(sim.address)  # makes room: the idle one, older than EVICT_AFTER_S, is told and closed
        assert idle.reply() == "ERR STATE too many connections" and idle.reply() == ""
        assert fresh.ask("HELLO tracker 1 6").endswith(" observer")
        assert owner.ask("STATUS").startswith("STATUS IDLE")
        for raw in (owner, third, idle, fresh):
            raw.close()


def test_a_connection_without_hello_is_closed_after_the_deadline(monkeypatch):
    monkeypatch.setattr(sim_module, "HELLO_TIMEOUT_S", 0.2)
    with ControllerSim("127.0.0.1", port=0) as sim:
        silent, button, talker = Raw(sim.address), Raw(sim.address), Raw(sim.address)
        assert talker.ask("HELLO tracker 1 6").startswith("OK")
        assert button.ask("STOP") == "OK"  # a STOP is not a HELLO: the deadline still applies
        time.sleep(0.5)
        assert silent.reply() == "ERR STATE no HELLO within 0.2 s" and silent.reply() == ""
        assert button.reply() == "ERR STATE no HELLO within 0.2 s"
        assert talker.ask("PING").startswith("PONG")
        assert sim.resources()["connections"] == 1
        for raw in (silent, button, talker):
            raw.close()


def test_what_one_connection_holds_is_bounded():
    with ControllerSim("127.0.0.1", port=0, capacity=100, history=50) as sim:
        raw = Raw(sim.address)
        raw.ask("HELLO tracker 1 6")
        t = later(60_000)
        raw.send("APPEND 99", *points([t + i * MS for i in range(60)]))
        time.sleep(0.2)
        held = sim.resources()
        assert held["batch_lines"] == 60 and held["inbox_bytes"] < 1024 and held["owner"] is not None
        raw.send(*points([t + (60 + i) * MS for i in range(39)]))
        assert raw.reply() == "OK 99"
        raw.send(*["PING"] * 200)
        for _ in range(200):
            raw.reply()
        held = sim.resources()
        assert (held["batch_lines"], held["commands"], held["accepted"], held["unsent_bytes"]) == (0, 50, 50, 0)
        raw.close()
