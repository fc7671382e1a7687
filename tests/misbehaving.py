"""A controller that misbehaves on purpose, on a real loopback socket, for the client's deadline and token tests.

It speaks enough of protocol v1 for ``tracker track`` (HELLO, PING, STATUS, CLEAR, APPEND, START,
STOP, BYE) and breaks it in one chosen way:

- ``full``: STATUS always reports a full buffer (IDLE, level = capacity) and APPEND is ``ERR FULL``;
- ``err_full``: STATUS reports an empty buffer, but every APPEND is ``ERR FULL``;
- ``after_start="ARMED"``: START is accepted and the controller stays ARMED;
- ``never_done``: after START it runs, and stays RUNNING (level 0) past the last setpoint;
- ``watchdog_ms``: what HELLO advertises (a 1 ms watchdog);
- ``token``: HELLO must carry ``token=<token>`` (``ERR STATE authentication required`` / ``failed``);
- ``echo_token``: a wrong token is answered with the token it got, in the error text;
- ``observer``: HELLO is answered as to an observer (another connection owns it);
- ``drop_after_appends``: the connection is closed right after the reply to that many APPENDs
  (once; the controller's state and buffer survive, as a real one's would).

Connections are served one after the other; every command is logged with this computer's clock
(``commands``: ``(time_ns, line)``, setpoint lines not included).
"""

import socket
import threading
import time

LEGS = 6


class MisbehavingController:
    def __init__(self, *, name="misbehaving", capacity=5000, watchdog_ms=500, full=False, err_full=False,
                 after_start="RUNNING", never_done=False, token=None, echo_token=False, observer=False,
                 drop_after_appends=None):
        self.name, self.capacity, self.watchdog_ms = name, capacity, watchdog_ms
        self.full, self.err_full, self.after_start, self.never_done = full, err_full, after_start, never_done
        self.token, self.echo_token, self.observer = token, echo_token, observer
        self.drop_after_appends, self.appends = drop_after_appends, 0
        self.commands = []  # (time_ns, line): every command line received, setpoint lines excluded
        self.hellos = []  # the HELLO lines received, as sent
        self.buffer = []  # setpoint times accepted
        self.state, self.start_ns = "IDLE", None
        self._lock = threading.Lock()
        self._server = socket.socket()
        self._server.bind(("127.0.0.1", 0))
        self._server.listen(4)
        self._server.settimeout(0.05)  # accept() wakes to see whether the test is over
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)

    @property
    def address(self):
        return f"127.0.0.1:{self._server.getsockname()[1]}"

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._closed.set()
        self._thread.join(5)
        self._server.close()

    def verbs(self):
        with self._lock:
            return [line.split(" ")[0] for _, line in self.commands]

    # -- the server ------------------------------------------------------------------------------

    def _serve(self):
        while not self._closed.is_set():
            try:
                conn, _ = self._server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            with conn:
                conn.settimeout(0.05)
                try:
                    self._connection(conn)
                except OSError:
                    pass

    def _lines(self, conn):
        inbox = b""
        while not self._closed.is_set():
            while b"\n" in inbox:
                line, inbox = inbox.split(b"\n", 1)
                yield line.decode("ascii", "replace")
            try:
                data = conn.recv(65536)
            except TimeoutError:
                continue
            if not data:
                return
            inbox += data

    def _connection(self, conn):
        lines = self._lines(conn)
        for line in lines:
            now = time.time_ns()
            with self._lock:
                self.commands.append((now, line))
            words = line.split(" ")
            verb = words[0]
            if verb == "HELLO":
                self.hellos.append(line)
                reply = self._hello(words)
            elif verb == "PING":
                reply = f"PONG {time.time_ns()}"
            elif verb == "STATUS":
                reply = self._status()
            elif verb in ("CLEAR", "STOP"):
                with self._lock:
                    self.buffer = []
                    self.state = "IDLE" if verb == "CLEAR" else "STOPPED"
                reply = "OK"
            elif verb == "APPEND":
                n = int(words[1])
                times = [int(next(lines).split(" ")[0]) for _ in range(n)]
                if self.full or self.err_full:
                    reply = "ERR FULL buffer full"
                else:
                    with self._lock:
                        self.buffer += times
                        reply = f"OK {self._level(time.time_ns())}"
                self.appends += 1
                if self.appends == self.drop_after_appends:
                    conn.sendall(reply.encode() + b"\n")
                    return
            elif verb == "START":
                with self._lock:
                    self.start_ns, self.state = int(words[1]), "ARMED"
                reply = "OK"
            elif verb == "BYE":
                conn.sendall(b"OK\n")
                return
            else:
                reply = "ERR SYNTAX unknown command"
            conn.sendall(reply.encode() + b"\n")

    def _hello(self, words):
        if self.token is not None:
            given = words[4][len("token="):] if len(words) == 5 and words[4].startswith("token=") else None
            if given is None:
                return "ERR STATE authentication required"
            if given != self.token:
                return "ERR STATE authentication failed" + (f" for token {given}" if self.echo_token else "")
        return f"OK {self.name} {self.capacity} {self.watchdog_ms}" + (" observer" if self.observer else "")

    def _level(self, now_ns):
        if self.state in ("ARMED", "RUNNING", "DONE"):
            return sum(1 for t in self.buffer if t > now_ns)
        return len(self.buffer)

    def _status(self):
        now = time.time_ns()
        with self._lock:
            if self.full:
                state, level = "IDLE", self.capacity
            else:
                if self.state == "ARMED" and self.after_start == "RUNNING" and now >= self.start_ns:
                    self.state = "RUNNING"
                if (self.state == "RUNNING" and not self.never_done and self.buffer
                        and now >= self.buffer[-1]):
                    self.state, self.buffer = "DONE", []
                state, level = self.state, self._level(now)
        lengths = " ".join(["1000.0000"] * LEGS)
        return f"STATUS {state} {now} {level} {lengths} 0"
