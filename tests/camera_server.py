"""A small corrections server for the camera's tests: it speaks the protocol of README's corrections section and
checks the grammar of every line it receives against its own reading of that text (not the client's code)."""

import re
import socket
import threading
import time

TIME = r"([0-9]{1,19})"
ANGLE = r"(-?[0-9]{1,10}(?:\.[0-9]{1,10})?)"
LINES = {
    "HELLO": re.compile(r"HELLO camera 1"),
    "OFFSET": re.compile(f"OFFSET {TIME} {ANGLE} {ANGLE} {ANGLE}"),
    "NOSIGNAL": re.compile(f"NOSIGNAL {TIME}"),
    "BYE": re.compile("BYE"),
}


class CorrectionsServer:
    """Listens on loopback; each connection's lines are checked and answered in order.

    ``timeline`` is ``(sky_ns, t0_ns, speed)`` for the HELLO reply. ``close_after``: close the first
    connection after that many reports (OFFSET or NOSIGNAL). ``answer(line, count)`` may return another
    reply than ``OK`` for a report. Everything received is in ``lines``: ``(arrival ns, connection, text)``;
    ``violations`` lists the lines that break the grammar or the order.
    """

    def __init__(self, timeline, close_after=None, answer=None):
        self.sky_ns, self.t0_ns, self.speed = timeline
        self.close_after = close_after
        self.answer = answer or (lambda line, count: "OK")
        self.lines, self.violations = [], []
        self.connections = 0
        self._listener = socket.socket()
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.bind(("127.0.0.1", 0))
        self._listener.listen(4)
        self.port = self._listener.getsockname()[1]
        self.address = f"127.0.0.1:{self.port}"
        self._lock = threading.Lock()
        self._stop = False
        self._current = None
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self):
        while not self._stop:
            try:
                conn, _ = self._listener.accept()
            except OSError:
                return
            self.connections += 1
            self._current = conn
            try:
                self._session(conn, self.connections)
            except OSError:  # closed by close()
                pass

    def _session(self, conn, number):
        reports = 0
        last_t = None
        with conn, conn.makefile("rb") as stream:
            while True:
                raw = stream.readline(1000)
                if not raw:
                    return
                now = time.time_ns()
                text = raw[:-1].decode("ascii", errors="replace")
                with self._lock:
                    self.lines.append((now, number, text))
                if not raw.endswith(b"\n") or len(raw) > 256 or not re.fullmatch(rb"[\x20-\x7e]*\n", raw):
                    self.violations.append(("line", text))
                verb = text.split(" ")[0]
                pattern = LINES.get(verb)
                match = pattern.fullmatch(text) if pattern else None
                if match is None:
                    self.violations.append(("syntax", text))
                    conn.sendall(b"ERR SYNTAX not a line of the protocol\n")
                    continue
                if verb == "HELLO":
                    conn.sendall(f"OK tracker 1 sky_ns={self.sky_ns} t0_ns={self.t0_ns} speed={self.speed}\n".encode())
                    continue
                if verb == "BYE":
                    conn.sendall(b"OK\n")
                    return
                t = int(match.group(1))
                if verb == "OFFSET" and not float(match.group(4)) > 0:
                    self.violations.append(("sigma", text))
                if last_t is not None and t <= last_t:
                    self.violations.append(("order", text))
                last_t = t
                reports += 1
                conn.sendall((self.answer(text, reports) + "\n").encode())
                if self.close_after is not None and number == 1 and reports >= self.close_after:
                    return

    def reports(self, verb=None):
        """``[(arrival ns, connection, t_ns, fields)]`` of the OFFSET/NOSIGNAL lines (``verb``: one of them only)."""
        with self._lock:
            lines = list(self.lines)
        out = []
        for arrival, number, text in lines:
            fields = text.split(" ")
            if fields[0] in ("OFFSET", "NOSIGNAL") and (verb is None or fields[0] == verb):
                out.append((arrival, number, int(fields[1]), [float(v) for v in fields[2:]]))
        return out

    def close(self):
        """Stop listening and close the connection being served (the server is gone)."""
        self._stop = True
        for sock in (self._listener, self._current):
            try:
                sock.shutdown(socket.SHUT_RDWR)  # wakes the serving thread's accept() or read
            except (OSError, AttributeError):
                pass
        self._listener.close()
        self._thread.join(5.0)
