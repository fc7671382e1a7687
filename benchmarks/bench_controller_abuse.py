"""Try to knock ``tracker controller-sim`` over (issue 14), measuring it from outside: RSS, time to refusal, survival.

Each case starts a fresh ``python -m tracker controller-sim`` (this checkout's, or the one ``--root``
names, e.g. an export of an older commit) on an ephemeral loopback port and attacks it as the issue
did; its memory is read from ``/proc/<pid>/status`` (VmRSS now, VmHWM the peak) before and after.

- ``idle``: ``--connections`` idle connections (no HELLO) with the simulator's open files limited to
  ``--nofile`` (``resource.setrlimit`` in the child); then a fresh client says HELLO;
- ``append``: ``HELLO``, ``APPEND 1000000`` and then ``--lines`` setpoint lines (capacity 5000);
- ``unread``: a client that sends ``--statuses`` STATUS and never reads a reply;
- ``history``: ``--pings`` PINGs whose replies are read (what the per-command logs keep);
- ``owner``: a second connection's STOP, APPEND, CLEAR and START while the first runs, and a third that
  never says HELLO sending ``x`` every 100 ms against a 300 ms watchdog.

    python benchmarks/bench_controller_abuse.py                      # every case, this checkout
    python benchmarks/bench_controller_abuse.py --root /tmp/before   # the same against another tree
    python benchmarks/bench_controller_abuse.py --cases append unread
"""

import argparse
import os
from pathlib import Path
import re
import resource
import socket
import subprocess
import sys
import threading
import time

ROOT = Path(__file__).resolve().parents[1]
MS = 1_000_000
SETPOINT = " 1000.0000" * 6 + " 0.0000" * 6


class Simulator:
    """A controller-sim child process on an ephemeral loopback port, with its memory readable from outside."""

    def __init__(self, root, *options, nofile=None):
        def limit():
            if nofile is not None:
                resource.setrlimit(resource.RLIMIT_NOFILE, (nofile, nofile))

        env = dict(os.environ, PYTHONPATH=str(root))
        self.errors = open(os.devnull, "wb")  # noqa: SIM115 - closed in stop()
        self.process = subprocess.Popen([sys.executable, "-m", "tracker", "controller-sim", "--listen",
                                         "127.0.0.1:0", *options], cwd=root, env=env, stderr=subprocess.PIPE,
                                        preexec_fn=limit)
        first = self.process.stderr.readline().decode()
        self.port = int(re.search(r"listening on 127\.0\.0\.1:(\d+)", first).group(1))
        self.stderr_lines = 1
        threading.Thread(target=self._drain, daemon=True).start()

    def _drain(self):
        for _ in self.process.stderr:
            self.stderr_lines += 1

    def memory_mb(self):
        """Return ``(rss_mb, peak_mb)`` of the child, or ``(None, None)`` once it is gone."""
        try:
            text = Path(f"/proc/{self.process.pid}/status").read_text()
        except OSError:
            return None, None
        found = [re.search(rf"{key}:\s+(\d+) kB", text) for key in ("VmRSS", "VmHWM")]
        if None in found:  # a zombie: it has exited, nobody reaped it yet
            return None, None
        return tuple(int(match.group(1)) / 1024 for match in found)

    def alive(self):
        return self.process.poll() is None

    def connect(self, timeout_s=5.0):
        return socket.create_connection(("127.0.0.1", self.port), timeout=timeout_s)

    def stop(self):
        if self.alive():
            self.process.terminate()
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self.errors.close()
        return self.process.returncode


def read_line(sock):
    data = b""
    while not data.endswith(b"\n"):
        try:
            chunk = sock.recv(1)
        except OSError:
            chunk = b""
        if not chunk:
            return data.decode(errors="replace") + "<closed>"
        data += chunk
    return data.decode().rstrip("\r\n")


def hello_works(sim):
    try:
        with sim.connect(2.0) as sock:
            sock.sendall(b"HELLO tracker 1 6\n")
            return read_line(sock)
    except OSError as exc:
        return f"<{exc.__class__.__name__}: {exc}>"


def report(name, **figures):
    print(f"{name}: " + ", ".join(f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}" for k, v in
                                  figures.items()), flush=True)


def case_idle(root, args):
    sim = Simulator(root, nofile=args.nofile)
    before, _ = sim.memory_mb()
    sockets, refused, failed = [], 0, 0
    start = time.perf_counter()
    for _ in range(args.connections):
        try:
            sockets.append(sim.connect(2.0))
        except OSError:
            failed += 1
    time.sleep(0.5)
    for sock in sockets:  # which of them the simulator answered (a cap's refusal) or closed
        sock.settimeout(0.01)
        try:
            if sock.recv(200):
                refused += 1
        except OSError:
            pass
    time.sleep(1.0)  # the idle ones are now older than a fresh client: one of them makes room for it
    after, peak = sim.memory_mb()
    alive = sim.alive()
    reply = hello_works(sim) if alive else "<gone>"
    for sock in sockets:
        sock.close()
    report("idle", connections=args.connections, nofile=args.nofile, connect_failed=failed, answered=refused,
           alive=alive, exit=sim.process.returncode, fresh_hello=repr(reply), rss_before_mb=before or 0.0,
           rss_after_mb=after or 0.0, peak_mb=peak or 0.0, seconds=time.perf_counter() - start)
    sim.stop()


def case_append(root, args):
    sim = Simulator(root, "--capacity", "5000")
    before, _ = sim.memory_mb()
    sock = sim.connect(30.0)
    sock.sendall(b"HELLO tracker 1 6\n")
    read_line(sock)
    replies = []
    start = time.perf_counter()
    reader = threading.Thread(target=lambda: replies.append((read_line(sock), time.perf_counter() - start)),
                              daemon=True)
    reader.start()
    sock.sendall(b"APPEND 1000000\n")
    t0 = time.time_ns() + 3600 * 10**9
    block = 10_000
    sent = 0
    while sent < args.lines:
        sock.sendall("".join(f"{t0 + (sent + i) * MS}{SETPOINT}\n" for i in range(block)).encode())
        sent += block
    sock.sendall(b"PING\n")  # in the batch (still open) or, once refused and discarded, nothing
    time.sleep(1.0)
    after, peak = sim.memory_mb()
    reply, seconds = replies[0] if replies else ("<none>", float("nan"))
    report("append", lines=sent, reply=repr(reply[:60]), time_to_reply_s=seconds, rss_before_mb=before,
           rss_after_mb=after, peak_mb=peak, alive=sim.alive())
    sock.close()
    sim.stop()


def case_unread(root, args):
    sim = Simulator(root)
    before, _ = sim.memory_mb()
    sock = sim.connect(5.0)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.sendall(b"HELLO tracker 1 6\n")
    start = time.perf_counter()
    sent, dropped_s = 0, None
    block = b"STATUS\n" * 10_000
    try:
        while sent < args.statuses:
            sock.sendall(block)
            sent += 10_000
    except OSError:
        dropped_s = time.perf_counter() - start
    time.sleep(1.0)
    after, peak = sim.memory_mb()
    if dropped_s is None:  # did the simulator close it? a read sees the end after the unread replies
        sock.settimeout(0.2)
        try:
            while sock.recv(1 << 20):
                pass
            dropped_s = time.perf_counter() - start
        except OSError:
            pass
    report("unread", statuses_sent=sent, dropped_after_s=dropped_s if dropped_s is not None else "never",
           rss_before_mb=before, rss_after_mb=after, peak_mb=peak, alive=sim.alive())
    sock.close()
    sim.stop()


def case_history(root, args):
    sim = Simulator(root)
    sock = sim.connect(30.0)
    sock.sendall(b"HELLO tracker 1 6\n")
    read_line(sock)
    before, _ = sim.memory_mb()
    drained = []

    def drain():
        sock_file = sock.makefile("rb")
        count = 0
        for _ in sock_file:
            count += 1
            if count == args.pings:
                break
        drained.append(count)

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    block = b"PING\n" * 10_000
    for _ in range(args.pings // 10_000):
        sock.sendall(block)
    reader.join(120)
    after, peak = sim.memory_mb()
    report("history", pings=args.pings, replies=drained[0] if drained else 0, rss_before_mb=before,
           rss_after_mb=after, growth_mb=after - before, stderr_lines=sim.stderr_lines)
    sock.close()
    sim.stop()


def case_owner(root, args):
    sim = Simulator(root, "--watchdog-ms", "300")
    first, second, third = sim.connect(), sim.connect(), sim.connect()
    ask = lambda sock, *lines: (sock.sendall("".join(f"{x}\n" for x in lines).encode()), read_line(sock))[1]
    ask(first, "HELLO tracker 1 6")
    t0 = time.time_ns() + 500 * MS
    lines = [f"{t0 + i * 10 * MS}{SETPOINT}" for i in range(200)]
    ask(first, "APPEND 200", *lines)
    ask(first, f"START {t0}")
    results = {"second_hello": ask(second, "HELLO tracker 1 6"),
               "second_append": ask(second, "APPEND 1", f"{t0 + 3000 * MS}{SETPOINT}"),
               "second_clear": ask(second, "CLEAR")}
    # the first goes silent; the third (no HELLO) sends "x" every 100 ms: does it keep the watchdog fed?
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        third.sendall(b"x\n")
        read_line(third)
        time.sleep(0.1)
    results["status_after_1s_of_owner_silence"] = ask(second, "STATUS").split(" ")[1]
    results["stop_without_hello"] = ask(third, "STOP")
    report("owner", **{k: repr(v[:50]) for k, v in results.items()})
    for sock in (first, second, third):
        sock.close()
    sim.stop()


CASES = {"idle": case_idle, "append": case_append, "unread": case_unread, "history": case_history,
         "owner": case_owner}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", type=Path, default=ROOT, help="the tracker tree to run (default: this checkout)")
    parser.add_argument("--cases", nargs="+", choices=list(CASES), default=list(CASES))
    parser.add_argument("--connections", type=int, default=300)
    parser.add_argument("--nofile", type=int, default=256)
    parser.add_argument("--lines", type=int, default=100_000)
    parser.add_argument("--statuses", type=int, default=1_000_000)
    parser.add_argument("--pings", type=int, default=300_000)
    args = parser.parse_args()
    for name in args.cases:
        CASES[name](args.root.resolve(), args)


if __name__ == "__main__":
    main()
