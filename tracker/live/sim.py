"""A controller simulator on a real TCP socket: :class:`ControllerSim` and ``tracker controller-sim``.

The protocol and the actuators are :class:`tracker.live.controller.ControllerCore`'s; this module
adds the transport (one thread, ``selectors``, any number of connections sharing one controller),
the injected faults, and the blocking entry point :func:`run_controller_sim`.

Faults (``--fault``, repeatable; N and K count from 1 over the simulator's life, setpoint lines
counted whether they are kept or not):

=====================  ==========================================================================
``drop-after=N[:MS]``  once N setpoint lines were received: the line is processed (a batch it
                       completes is kept, but its reply is not sent) and that connection is closed;
                       with ``:MS`` no new connection is accepted for MS ms (they queue in the
                       kernel's backlog, so a client's connect succeeds and its HELLO waits)
``refuse-batch=K[:C]``  the K-th APPEND is answered ``ERR C`` (default ``LIMIT``) and dropped, whatever
                       its lines (only a STATE refusal comes first)
``stall-after=N``      once N setpoint lines were received: nothing more is read or answered on any
                       connection and none is accepted; the sockets stay open (a hung controller;
                       its watchdog still fires)
``vanish-after=N``     once N setpoint lines were received: every connection and the listening
                       socket are closed (the controller is gone; new connections are refused)
``limit-after=N``      when the N-th setpoint is executed: FAULT, fault ``LIMIT`` (leg 1 trips its
                       limit switch)
=====================  ==========================================================================
"""

from dataclasses import dataclass
import errno
import selectors
import signal
import socket
import sys
import threading
import time

from tracker.exceptions import ConfigError
from tracker.live.controller import ControllerCore, Session
from tracker.live.protocol import DEFAULT_PORT, ERROR_CODES, MAX_LINE_BYTES, format_address, parse_address

FAULT_KINDS = ("drop-after", "refuse-batch", "stall-after", "vanish-after", "limit-after")
# the transport wakes at least this often to advance the actuators and the watchdog; the motion
# does not depend on it (it is computed on the 1 ms grid, and brought up to date on every line)
TICK_S = 0.02


@dataclass(frozen=True)
class Fault:
    """An injected fault: ``kind`` (one of FAULT_KINDS), its ``count`` (N or K), and the ``code`` or ``pause_ms``."""

    kind: str
    count: int
    code: str | None = None
    pause_ms: int = 0


def parse_fault(text):
    """Return the :class:`Fault` of a ``--fault`` value such as ``drop-after=250:300``; ConfigError if malformed.

    >>> parse_fault("refuse-batch=3:FULL")
    Fault(kind='refuse-batch', count=3, code='FULL', pause_ms=0)
    """
    kind, _, value = text.partition("=")
    count, _, extra = value.partition(":")
    if kind not in FAULT_KINDS:
        raise ConfigError(f"--fault: unknown fault {kind!r} (expected {', '.join(k + '=N' for k in FAULT_KINDS)})")
    if not count.isdigit() or int(count) < 1:
        raise ConfigError(f"--fault {text}: expected a count >= 1 after '='")
    code, pause_ms = None, 0
    if kind == "refuse-batch":
        code = extra or "LIMIT"
        if code not in ERROR_CODES:
            raise ConfigError(f"--fault {text}: the code must be one of {', '.join(ERROR_CODES)}")
    elif kind == "drop-after" and extra:
        if not extra.isdigit():
            raise ConfigError(f"--fault {text}: expected the pause in ms after ':'")
        pause_ms = int(extra)
    elif extra:
        raise ConfigError(f"--fault {text}: {kind} takes no ':' part")
    return Fault(kind, int(count), code, pause_ms)


class _Connection:
    def __init__(self, sock, peer):
        self.sock = sock
        self.peer = peer
        self.session = Session()
        self.inbox = bytearray()
        self.outbox = bytearray()
        self.discarding = False  # inside an overlong line: drop bytes up to its newline


class ControllerSim:
    """A simulated hexapod controller listening on ``host:port`` (port 0: an ephemeral one, see :attr:`address`).

    ``with ControllerSim("127.0.0.1", port=0) as sim:`` serves in a background thread;
    :meth:`serve_forever` serves in the calling thread. Keyword arguments are those of
    :class:`~tracker.live.controller.ControllerCore`, plus ``faults`` (:class:`Fault` or their
    spellings). The inspection methods (:meth:`status`, :meth:`accepted`, ...) are thread-safe.
    """

    def __init__(self, host="127.0.0.1", port=DEFAULT_PORT, *, faults=(), on_event=None, **core_options):
        self.faults = [parse_fault(f) if isinstance(f, str) else f for f in faults]
        self._on_event = on_event or (lambda text: None)
        refuse = {f.count: f.code for f in self.faults if f.kind == "refuse-batch"}
        limit = [f.count for f in self.faults if f.kind == "limit-after"]
        self._lock = threading.RLock()
        self.core = ControllerCore(refuse_batches=refuse, limit_after=min(limit) if limit else None,
                                   on_event=self._on_event, **core_options)
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._listener = socket.socket(family, socket.SOCK_STREAM)
        try:
            self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._listener.bind((host, port))
            self._listener.listen(16)
        except OSError:
            self._listener.close()
            raise
        self._listener.setblocking(False)
        self.address = self._listener.getsockname()[:2]
        self._selector = selectors.DefaultSelector()
        self._selector.register(self._listener, selectors.EVENT_READ, None)
        self._connections = []
        self._fired = set()  # transport faults already triggered (each fires once)
        self._accept_after = 0.0  # time.monotonic() before which nothing is accepted
        self._stalled = False
        self._stop = threading.Event()
        self._thread = None

    # -- life ------------------------------------------------------------------------------------

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.close()

    def start(self):
        """Serve in a daemon thread."""
        self._thread = threading.Thread(target=self.serve_forever, name="controller-sim", daemon=True)
        self._thread.start()

    def close(self):
        """Stop serving and close every socket."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(5.0)
        for conn in list(self._connections):
            self._close(conn, None)
        if self._listener is not None:
            self._listener.close()
            self._listener = None
        self._selector.close()

    def serve_forever(self, stop_event=None):
        """Serve until :meth:`close` or ``stop_event`` is set."""
        while not self._stop.is_set() and not (stop_event is not None and stop_event.is_set()):
            self._listen_again()
            for key, mask in self._selector.select(TICK_S):  # an empty selector just waits
                with self._lock:
                    if key.data is None:
                        self._accept()
                    elif mask & selectors.EVENT_READ:
                        self._read(key.data)
                    if key.data is not None and mask & selectors.EVENT_WRITE:
                        self._flush(key.data)
            with self._lock:
                self.core.advance()

    # -- inspection ------------------------------------------------------------------------------

    def status(self):
        """Return the controller's :class:`~tracker.live.protocol.Status` now."""
        with self._lock:
            return self.core.status()

    def accepted(self):
        """Return ``[(arrival_ns, time_ns)]`` of every setpoint the controller kept, in order."""
        with self._lock:
            return list(self.core.accepted)

    def commands(self):
        """Return the verbs of the commands received, in order."""
        with self._lock:
            return [verb for _, verb in self.core.commands]

    @property
    def setpoint_lines(self):
        """Setpoint lines received, kept or not."""
        with self._lock:
            return self.core.setpoint_lines

    # -- transport -------------------------------------------------------------------------------

    def _listen_again(self):
        if (self._accept_after and time.monotonic() >= self._accept_after and not self._stalled
                and self._listener is not None):
            self._accept_after = 0.0
            self._selector.register(self._listener, selectors.EVENT_READ, None)

    def _accept(self):
        try:
            sock, peer = self._listener.accept()
        except BlockingIOError:
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # replies are small and awaited
        conn = _Connection(sock, format_address(*peer[:2]))
        self._connections.append(conn)
        self._selector.register(sock, selectors.EVENT_READ, conn)
        self._on_event(f"connection from {conn.peer}")

    def _read(self, conn):
        try:
            data = conn.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._close(conn, "closed by the peer")
            return
        conn.inbox += data
        while conn in self._connections and not self._stalled:
            newline = conn.inbox.find(b"\n")
            if newline < 0:
                if len(conn.inbox) >= MAX_LINE_BYTES:  # keep reading to its end, then answer SYNTAX
                    conn.discarding = True
                    conn.inbox.clear()
                break
            raw = bytes(conn.inbox[:newline + 1])
            del conn.inbox[:newline + 1]
            if conn.discarding:
                conn.discarding = False
                raw = None
            elif len(raw) > MAX_LINE_BYTES:
                raw = None
            reply = self.core.receive(conn.session, raw)
            if self._inject(conn):
                return
            if reply is not None:
                conn.outbox += reply.encode("ascii") + b"\n"
            self._flush(conn)
            if conn.session.closing and conn in self._connections and not conn.outbox:
                self._close(conn, "BYE")

    def _inject(self, conn):
        """Trigger the transport faults due after the last line; True when this connection is gone or mute."""
        lines = self.core.setpoint_lines
        for fault in self.faults:
            if fault in self._fired or fault.kind not in ("drop-after", "stall-after", "vanish-after"):
                continue
            if lines < fault.count:
                continue
            self._fired.add(fault)
            self._on_event(f"injected fault {fault.kind}={fault.count}")
            if fault.kind == "drop-after":
                self._close(conn, "injected drop")
                if fault.pause_ms and self._listener is not None:
                    self._selector.unregister(self._listener)
                    self._accept_after = time.monotonic() + fault.pause_ms / 1000
            elif fault.kind == "stall-after":
                self._stalled = True
                for key in list(self._selector.get_map().values()):
                    self._selector.unregister(key.fileobj)
            else:
                for other in list(self._connections):
                    self._close(other, "injected vanish")
                if self._listener is not None:
                    if self._listener in [k.fileobj for k in self._selector.get_map().values()]:
                        self._selector.unregister(self._listener)
                    self._listener.close()
                    self._listener = None
            return True
        return self._stalled

    def _flush(self, conn):
        if conn.outbox:
            try:
                sent = conn.sock.send(conn.outbox)
                del conn.outbox[:sent]
            except (BlockingIOError, InterruptedError):
                pass
            except OSError:
                self._close(conn, "send failed")
                return
        if conn in self._connections and not self._stalled:
            wanted = selectors.EVENT_READ | (selectors.EVENT_WRITE if conn.outbox else 0)
            if self._selector.get_key(conn.sock).events != wanted:
                self._selector.modify(conn.sock, wanted, conn)
            if conn.session.closing and not conn.outbox:
                self._close(conn, "BYE")

    def _close(self, conn, why):
        if conn not in self._connections:
            return
        self._connections.remove(conn)
        try:
            self._selector.unregister(conn.sock)
        except (KeyError, ValueError):
            pass
        conn.sock.close()
        if why:
            self._on_event(f"connection from {conn.peer} closed ({why})")


def run_controller_sim(listen=f"127.0.0.1:{DEFAULT_PORT}", capacity=5000, watchdog_ms=500, faults=(), lag_s=0.02,
                       *, log=None, stop_event=None, on_stop=None, **core_options):
    """Return the exit status of serving a :class:`ControllerSim` until SIGINT or SIGTERM (0) or a bind failure (1).

    ``listen`` is ``HOST:PORT``; ``faults`` are :class:`Fault` or their spellings (ConfigError for a
    bad one). Every event is one line to ``log`` (default: stderr). Signal handlers are installed
    only when called from the main thread; ``stop_event`` also ends the serving. ``on_stop(report)``
    receives, after serving, a JSON-able dict: the controller's name, address, capacity, watchdog, lag,
    faults and its last status (state, time, level, actual lengths, fault).
    """
    log = log or (lambda text: print(text, file=sys.stderr, flush=True))
    host, port = parse_address(listen)
    faults = [parse_fault(f) if isinstance(f, str) else f for f in faults]
    try:
        sim = ControllerSim(host, port, capacity=capacity, watchdog_ms=watchdog_ms, faults=faults, lag_s=lag_s,
                            on_event=log, **core_options)
    except OSError as exc:
        reason = "address already in use" if exc.errno == errno.EADDRINUSE else (exc.strerror or str(exc))
        log(f"controller-sim: cannot listen on {listen}: {reason}")
        return 1
    stop = stop_event or threading.Event()
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, lambda signum, frame: stop.set())
    try:
        log(f"controller-sim {sim.core.name} listening on {format_address(*sim.address)} "
            f"(capacity {capacity}, watchdog {watchdog_ms} ms, lag {lag_s:g} s"
            + "".join(f", fault {f.kind}={f.count}" for f in faults) + ")")
        sim.serve_forever(stop)
        status = sim.status()
        log(f"controller-sim: stopped ({status.state}, fault {status.fault or 0})")
        if on_stop is not None:
            on_stop({"name": sim.core.name, "listen": format_address(*sim.address), "capacity": capacity,
                     "watchdog_ms": watchdog_ms, "lag_s": lag_s, "faults": [f"{f.kind}={f.count}" for f in faults],
                     "last_status": {"state": status.state, "time_ns": status.time_ns, "level": status.level,
                                     "length_mm": [float(v) for v in status.length_mm],
                                     "fault": status.fault or "0"}})
        return 0
    finally:
        sim.close()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
