"""The camera link of ``tracker track --corrections``: a TCP server for one tracking camera's offsets.

The corrections line protocol, version 1 (the README's section of the same name; the camera's end is
:mod:`tracker.live.camera_link`)::

    HELLO camera 1                 -> OK tracker 1 sky_ns=S t0_ns=T0 speed=K
                                    a time t on the controller's clock shows the sky at S + (t - T0) K
                                    (a live run: S = T0, K = 1; a rehearsal shifts and compresses)
    OFFSET t_ns dx_urad dy_urad sigma_urad
                                    the target relative to the boresight at exposure mid-time t_ns (the
                                    controller's clock, UTC ns), in the camera frame: dx = atan2(s.x, s.z),
                                    dy = atan2(s.y, s.z), s the received light's direction, x, y, z the
                                    camera axes (zero roll: the platform's)                  -> OK
    NOSIGNAL t_ns                   searched, nothing in the field of view                   -> OK
    BYE                             -> OK, closes
    errors: ERR SYNTAX|ORDER|STATE text

**Lines** are printable ASCII (0x20-0x7E) ending in ``\\n`` (one ``\\r`` before it is ignored), at most
:data:`MAX_LINE_BYTES` (256) bytes with the terminator; a longer one is read to its end, discarded and
answered ``ERR SYNTAX``. Fields are separated by exactly one space; words are case-sensitive. ``t_ns``
is 1 to 19 digits (at most 2**63 - 1); an angle an optional ``-``, 1 to 10 digits, optionally ``.`` and
1 to 10 digits (no ``+``, exponent, ``inf`` or ``nan``); ``sigma_urad > 0``. Every line gets exactly one
reply, in order.

**Rules** (the error code of each refusal):

- ``SYNTAX``: an unknown command, a missing, extra or malformed field, ``sigma_urad`` not above 0, a
  ``HELLO`` other than ``HELLO camera 1``;
- ``STATE``: ``OFFSET`` or ``NOSIGNAL`` before ``HELLO`` on the connection; a second camera connection
  while one is open (its first line is answered ``ERR STATE`` and it is closed);
- ``ORDER``: an ``OFFSET`` or ``NOSIGNAL`` whose ``t_ns`` is not later than the previous one's (over
  the run, across reconnections: a camera's time never goes back).

An ``OFFSET`` answered ``OK`` may still not be used: *stale* (older than ``max_offset_age_s`` on the
controller's clock when it arrives), *future* (more than :data:`FUTURE_TOLERANCE_S` ahead of it: a
future one does not move the ORDER reference, so that one wild time cannot lock out the good ones).
They are counted and reported (:attr:`CorrectionsServer.counts`), never used.

**Bounds** (a camera that misbehaves is dropped; the run goes on): one camera connection and at most
:data:`MAX_PENDING` more waiting for their refusal (further ones are closed at once with ``ERR STATE``);
``HELLO`` within :data:`HELLO_TIMEOUT_S`; :data:`MAX_UNSENT_BYTES` of replies not read; :data:`MAX_ERRORS`
errors in a row; :data:`MAX_QUEUED` reports not yet taken by the loop (the oldest are dropped, counted).
"""

from collections import deque
from dataclasses import dataclass
import re
import selectors
import socket
import threading
import time

from tracker.exceptions import ConfigError
from tracker.live.lines import NO_LINE, LineBuffer

MAX_LINE_BYTES = 256  # including the terminator
MAX_TIME_NS = 2**63 - 1
FUTURE_TOLERANCE_S = 0.1  # an exposure this far ahead of the controller's clock (as estimated) is not used
MAX_PENDING = 3  # connections besides the camera's, each waiting for the line its refusal answers
REFUSE_WAIT_S = 2.0  # a refused connection that sends nothing is closed after this long
HELLO_TIMEOUT_S = 10.0
MAX_UNSENT_BYTES = 64 * 1024
MAX_ERRORS = 50  # error replies in a row: the camera is dropped
MAX_QUEUED = 1000  # reports the loop has not taken yet
TICK_S = 0.05
_TIME = r"[0-9]{1,19}"
_ANGLE = r"-?[0-9]{1,10}(?:\.[0-9]{1,10})?"
_OFFSET = re.compile(f"OFFSET ({_TIME}) ({_ANGLE}) ({_ANGLE}) ({_ANGLE})")
_NOSIGNAL = re.compile(f"NOSIGNAL ({_TIME})")
_PRINTABLE = re.compile(rb"[\x20-\x7e]*")
USES = ("used", "stale", "future")  # what became of a report answered OK (the loop may refine "used")


@dataclass(frozen=True)
class Report:
    """One ``OFFSET`` (``dx_rad``, ``dy_rad``, ``sigma_rad``) or ``NOSIGNAL`` (None for the three) answered ``OK``.

    ``time_ns`` the exposure's mid-time and ``received_ns`` its arrival, both on the controller's clock
    (as estimated); ``use`` one of :data:`USES`; ``connection`` counts the camera's connections from 1.
    """

    time_ns: int
    dx_rad: float | None
    dy_rad: float | None
    sigma_rad: float | None
    received_ns: int
    use: str
    connection: int

    @property
    def is_offset(self):
        return self.dx_rad is not None


def hello_reply(sky_ns, t0_ns, speed):
    """Return the reply to ``HELLO camera 1`` for the run's timeline.

    >>> hello_reply(1797400000000000000, 1797445123000000000, 20.0)
    'OK tracker 1 sky_ns=1797400000000000000 t0_ns=1797445123000000000 speed=20.0'
    """
    return f"OK tracker 1 sky_ns={int(sky_ns)} t0_ns={int(t0_ns)} speed={float(speed)!r}"


def parse_line(text):
    """Return ``(verb, fields)`` of a received line's text, or raise ValueError with the SYNTAX reply's text.

    ``OFFSET`` gives ``(t_ns, dx_rad, dy_rad, sigma_rad)``, ``NOSIGNAL`` ``(t_ns,)``, ``HELLO`` and ``BYE`` ``()``.

    >>> parse_line("OFFSET 12 -3.5 0.25 2")
    ('OFFSET', (12, -3.5e-06, 2.5e-07, 2e-06))
    """
    if text == "HELLO camera 1":
        return "HELLO", ()
    if text == "BYE":
        return "BYE", ()
    match = _OFFSET.fullmatch(text)
    if match is not None:
        t_ns = _time(match.group(1))
        dx, dy, sigma = (float(v) * 1e-6 for v in match.groups()[1:])
        if not sigma > 0.0:
            raise ValueError(f"sigma_urad must be > 0, got {match.group(4)}")
        return "OFFSET", (t_ns, dx, dy, sigma)
    match = _NOSIGNAL.fullmatch(text)
    if match is not None:
        return "NOSIGNAL", (_time(match.group(1)),)
    verb = text.split(" ", 1)[0]
    if verb == "HELLO":
        raise ValueError("this is tracker's corrections server: say HELLO camera 1")
    if verb in ("OFFSET", "NOSIGNAL", "BYE"):
        grammar = {"OFFSET": "OFFSET t_ns dx_urad dy_urad sigma_urad", "NOSIGNAL": "NOSIGNAL t_ns",
                   "BYE": "BYE"}[verb]
        raise ValueError(f"malformed {verb}: expected {grammar}")
    raise ValueError("unknown command (HELLO, OFFSET, NOSIGNAL, BYE)")


def _time(text):
    value = int(text)
    if value > MAX_TIME_NS:
        raise ValueError("t_ns beyond 2**63 - 1")
    return value


class _Connection(LineBuffer):
    def __init__(self, sock, peer, number, camera):
        super().__init__()
        self.sock, self.peer, self.number = sock, peer, number
        self.camera = camera  # False: a second connection, refused at its first line
        self.opened_s = time.monotonic()
        self.hello = False
        self.outbox = bytearray()
        self.errors = 0  # error replies in a row
        self.closing = None  # why, once the last reply is out


class CorrectionsServer:
    """The corrections server (module docstring) on ``host:port`` (0: an ephemeral port, see :attr:`address`).

    ``timeline`` ``(sky_ns, t0_ns, speed)`` is the HELLO reply's; ``clock_ns()`` the controller's clock as
    estimated (for the stale rule); ``max_offset_age_s`` the stale bound; ``on_event(level, text)`` hears
    connections, refusals and drops. Serves on a thread of its own from :meth:`start`; the accepted reports
    are taken with :meth:`take`. Thread-safe.
    """

    def __init__(self, host, port, timeline, *, clock_ns=time.time_ns, max_offset_age_s=0.5, on_event=None):
        if not max_offset_age_s > 0:
            raise ConfigError(f"max_offset_age_s: must be > 0, got {max_offset_age_s}")
        self.reply = hello_reply(*timeline)
        self.clock_ns = clock_ns
        self.max_age_ns = int(max_offset_age_s * 1e9)
        self.on_event = on_event or (lambda level, text: None)
        self.counts = dict.fromkeys(("lines", "offsets", "nosignals", "stale", "future", "dropped", "errors",
                                     "syntax", "order", "state", "connections", "refused", "camera_drops"), 0)
        self._lock = threading.Lock()
        self._queue = deque()
        self._wake = threading.Event()
        self._last_ns = -1  # the ORDER reference
        self._connections = []
        self._cameras = 0
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._listener = socket.socket(family, socket.SOCK_STREAM)
        try:
            self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._listener.bind((host, port))
            self._listener.listen(8)
        except OSError as exc:
            self._listener.close()
            where = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
            raise ConfigError(f"--corrections {where}: cannot listen there ({exc.strerror or exc})") from None
        self._listener.setblocking(False)
        self.address = self._listener.getsockname()[:2]
        self._selector = selectors.DefaultSelector()
        self._selector.register(self._listener, selectors.EVENT_READ, None)
        self._stop = threading.Event()
        self._thread = None

    # -- life ------------------------------------------------------------------------------------

    def start(self):
        self._thread = threading.Thread(target=self._serve, name="tracker-corrections", daemon=True)
        self._thread.start()
        return self

    def close(self):
        """Stop serving; close every connection and the listener."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(5.0)
        for conn in list(self._connections):
            self._close(conn, None)
        self._selector.close()
        self._listener.close()

    def take(self):
        """Return the :class:`Report` s answered OK since the last call, in order."""
        with self._lock:
            reports = list(self._queue)
            self._queue.clear()
            self._wake.clear()
        return reports

    def wait(self, timeout_s):
        """Wait until a report is there (or ``timeout_s``); return whether one is."""
        return self._wake.wait(timeout_s)

    # -- serving ---------------------------------------------------------------------------------

    def _serve(self):
        while not self._stop.is_set():
            for key, mask in self._selector.select(TICK_S):
                if key.data is None:
                    self._accept()
                    continue
                if mask & selectors.EVENT_READ:
                    self._read(key.data)
                if mask & selectors.EVENT_WRITE and key.data in self._connections:
                    self._flush(key.data)
            self._expire()

    def _accept(self):
        for _ in range(16):
            try:
                sock, peer = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            peer = f"{peer[0]}:{peer[1]}"
            camera = not any(c.camera for c in self._connections)
            if not camera and sum(not c.camera for c in self._connections) >= MAX_PENDING:
                try:
                    sock.setblocking(False)
                    sock.send(b"ERR STATE another camera is connected\n")
                except OSError:
                    pass
                sock.close()
                self._count("refused")
                continue
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, MAX_UNSENT_BYTES)
            if camera:
                self._cameras += 1
            conn = _Connection(sock, peer, self._cameras, camera)
            with self._lock:
                self._connections.append(conn)
            self._selector.register(sock, selectors.EVENT_READ, conn)
            self._count("connections")
            if camera:
                self.on_event("info", f"corrections: camera connection from {peer}")

    def _expire(self):
        now = time.monotonic()
        for conn in list(self._connections):
            if conn.closing is not None:
                continue
            if not conn.camera and now - conn.opened_s > REFUSE_WAIT_S:
                self._close(conn, "refused: another camera is connected")
            elif conn.camera and not conn.hello and now - conn.opened_s > HELLO_TIMEOUT_S:
                self._drop(conn, f"no HELLO within {HELLO_TIMEOUT_S:g} s")

    def _read(self, conn):
        try:
            data = conn.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._close(conn, "closed by the camera" if conn.camera else None)
            return
        conn.inbox += data
        while conn in self._connections and conn.closing is None:
            raw = conn.next_line(MAX_LINE_BYTES)  # None: a line too long (one SYNTAX)
            if raw is NO_LINE:
                break
            self._answer(conn, raw)
        if conn in self._connections:
            self._flush(conn)

    def _answer(self, conn, raw):
        """Reply to one line (``raw`` None: one that was too long)."""
        self._count("lines")
        if not conn.camera:
            self._reply(conn, "ERR STATE another camera is connected")
            conn.closing = "refused: another camera is connected"
            self._count("refused")
            return
        line = None if raw is None else raw[:-1].removesuffix(b"\r")
        if line is None or len(raw) > MAX_LINE_BYTES:
            return self._error(conn, "SYNTAX", f"line longer than {MAX_LINE_BYTES - 1} bytes")
        if not _PRINTABLE.fullmatch(line):
            return self._error(conn, "SYNTAX", "not printable ASCII")
        try:
            verb, fields = parse_line(line.decode("ascii"))
        except ValueError as exc:
            return self._error(conn, "SYNTAX", str(exc))
        if verb == "HELLO":
            conn.hello = True
            conn.errors = 0
            return self._reply(conn, self.reply)
        if verb == "BYE":
            self._reply(conn, "OK")
            conn.closing = "BYE"
            return None
        if not conn.hello:
            return self._error(conn, "STATE", "HELLO camera 1 first")
        t_ns = fields[0]
        if t_ns <= self._last_ns:
            return self._error(conn, "ORDER", f"t_ns {t_ns} is not later than the previous report's {self._last_ns}")
        now_ns = int(self.clock_ns())
        use = "used"
        if t_ns > now_ns + int(FUTURE_TOLERANCE_S * 1e9):
            use = "future"
        else:
            self._last_ns = t_ns
            if now_ns - t_ns > self.max_age_ns:
                use = "stale"
        conn.errors = 0
        report = Report(t_ns, *(fields[1:] if verb == "OFFSET" else (None, None, None)), now_ns, use, conn.number)
        with self._lock:
            self.counts["offsets" if verb == "OFFSET" else "nosignals"] += 1
            if use != "used":
                self.counts[use] += 1
            if len(self._queue) >= MAX_QUEUED:
                self._queue.popleft()
                self.counts["dropped"] += 1
            self._queue.append(report)
            self._wake.set()
        return self._reply(conn, "OK")

    def _error(self, conn, code, text):
        self._count("errors")
        self._count(code.lower())
        conn.errors += 1
        self._reply(conn, f"ERR {code} {text}")
        if conn.errors >= MAX_ERRORS:
            self._drop(conn, f"{MAX_ERRORS} errors in a row (the last: {code} {text})")

    def _reply(self, conn, text):
        conn.outbox += text.encode("ascii") + b"\n"
        if len(conn.outbox) > MAX_UNSENT_BYTES:
            self._drop(conn, f"{len(conn.outbox)} bytes of replies unread")

    def _drop(self, conn, why):
        self._count("camera_drops")
        self.on_event("warning", f"corrections: dropped the camera connection from {conn.peer}: {why}")
        self._close(conn, None)

    def _flush(self, conn):
        if conn.outbox:
            try:
                sent = conn.sock.send(conn.outbox)
                del conn.outbox[:sent]
            except (BlockingIOError, InterruptedError):
                pass
            except OSError:
                self._close(conn, "send failed" if conn.camera else None)
                return
        if conn.closing is not None and not conn.outbox:
            self._close(conn, conn.closing if conn.camera else None)
            return
        wanted = selectors.EVENT_READ | (selectors.EVENT_WRITE if conn.outbox else 0)
        if self._selector.get_key(conn.sock).events != wanted:
            self._selector.modify(conn.sock, wanted, conn)

    def _close(self, conn, why):
        if conn not in self._connections:
            return
        with self._lock:
            self._connections.remove(conn)
        try:
            self._selector.unregister(conn.sock)
        except (KeyError, ValueError):
            pass
        try:
            conn.sock.close()
        except OSError:
            pass
        if why:
            self.on_event("info", f"corrections: camera connection from {conn.peer} closed ({why})")

    def _count(self, name):
        with self._lock:
            self.counts[name] += 1
