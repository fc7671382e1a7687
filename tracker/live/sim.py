"""A controller simulator on a real TCP socket: :class:`ControllerSim` and ``tracker controller-sim``.

The protocol and the actuators are :class:`tracker.live.controller.ControllerCore`'s; this module
adds the transport (one thread, ``selectors``, up to ``max_connections`` connections sharing one
controller), the injected faults (:mod:`tracker.live.faults`), and the blocking entry point
:func:`tracker.live.sim_run.run_controller_sim`.

What one peer can take from it is bounded, so that no client, however it behaves, can knock it over:

* at most ``max_connections`` connections (default 16); one more is answered ``ERR STATE too many
  connections`` and closed, unless the oldest connection that has not said HELLO for
  ``EVICT_AFTER_S`` is closed (with that line) to make room for it, so that idle connections cannot
  lock out a client; a connection without a successful HELLO after ``HELLO_TIMEOUT_S`` is closed;
* STOP always works, even with every place taken (by observers that said HELLO): up to
  ``MAX_OVERFLOW`` connections beyond the cap are kept for ``OVERFLOW_S`` to read one line: ``STOP``
  is carried out (``OK``), anything else answered ``ERR STATE too many connections``, and then they are
  closed; with those full too, the oldest that has sent nothing for ``OVERFLOW_EVICT_S`` makes room (a
  client sending STOP sends it at once: a flood of silent connections cannot hold its place);
* running out of file descriptors on accept (EMFILE, ENFILE) is survived: a descriptor kept in
  reserve is freed to accept the connection and close it with ``ERR STATE too many connections``;
  the listener stays open, and one line on stderr says so at most once a second;
* unsent replies: ``MAX_UNSENT_BYTES`` (64 KiB) per connection; a client that does not read is
  dropped. A line in progress: ``MAX_LINE_BYTES``; a batch: the free capacity (the core);
* logs: at most 50 event lines a second (state transitions always, the rest counted in one line:
  :class:`~tracker.live.eventlog.BoundedLog`); the core's histories keep their last entries.

Binding anything but loopback needs ``allow_remote`` and a ``token`` (ConfigError otherwise); the
token never appears in what it logs or reports.
"""

import errno
import os
import selectors
import socket
import threading
import time

from tracker.exceptions import ConfigError
from tracker.live.controller import ControllerCore, Session
from tracker.live.eventlog import BoundedLog
from tracker.live.faults import FAULT_KINDS, Fault, parse_fault
from tracker.live.lines import NO_LINE, LineBuffer
from tracker.live.protocol import (
    DEFAULT_PORT,
    MAX_AUTH_FAILURES,
    MAX_LINE_BYTES,
    TOKEN_ENV,
    format_address,
    format_error,
    is_loopback,
)

__all__ = ["FAULT_KINDS", "Fault", "parse_fault", "ControllerSim"]

# the transport wakes at least this often to advance the actuators and the watchdog; the motion
# does not depend on it (it is computed on the 1 ms grid, and brought up to date on every line)
TICK_S = 0.02
MAX_CONNECTIONS = 16
MAX_UNSENT_BYTES = 64 * 1024
HELLO_TIMEOUT_S = 10.0
EVICT_AFTER_S = 1.0
MAX_OVERFLOW = 16  # connections beyond max_connections, kept only to read a STOP
OVERFLOW_S = 1.0  # how long such a connection may take to send its line
OVERFLOW_EVICT_S = 0.1  # an overflow connection silent this long may make room for another
ACCEPT_PAUSE_S = 0.1  # no descriptor even in reserve: accepting waits this long (the listener stays open)
_OUT_OF_DESCRIPTORS = (errno.EMFILE, errno.ENFILE, errno.ENOBUFS, errno.ENOMEM)


class _Connection(LineBuffer):
    def __init__(self, sock, peer):
        super().__init__()
        self.sock = sock
        self.peer = peer
        self.session = Session()
        self.opened_s = time.monotonic()
        self.outbox = bytearray()
        self.overflow = False  # beyond the cap: one line read (STOP carried out), then closed


def _closing(session):
    return "BYE" if session.auth_failures < MAX_AUTH_FAILURES else f"{MAX_AUTH_FAILURES} wrong tokens"


def _remote_refusal(address, allow_remote, token):
    """Return why listening on the non-loopback ``address`` is refused, or None when it is allowed."""
    if allow_remote and token is not None:
        return None
    if not allow_remote:
        return (f"--listen {address}: not a loopback address; a controller reachable from other machines needs "
                f"--allow-remote and a token (--token-file FILE or {TOKEN_ENV})")
    return f"--listen {address}: --allow-remote needs a token (--token-file FILE or {TOKEN_ENV})"


class ControllerSim:
    """A simulated hexapod controller listening on ``host:port`` (port 0: an ephemeral one, see :attr:`address`).

    ``with ControllerSim("127.0.0.1", port=0) as sim:`` serves in a background thread;
    :meth:`serve_forever` serves in the calling thread. Keyword arguments are those of
    :class:`~tracker.live.controller.ControllerCore` (``token`` among them), plus ``faults``
    (:class:`Fault` or their spellings), ``max_connections`` and ``allow_remote`` (needed, with a
    token, for an address that is not loopback: ConfigError otherwise). The inspection methods
    (:meth:`status`, :meth:`accepted`, ...) are thread-safe.
    """

    def __init__(self, host="127.0.0.1", port=DEFAULT_PORT, *, faults=(), on_event=None,
                 max_connections=MAX_CONNECTIONS, allow_remote=False, **core_options):
        if not (isinstance(max_connections, int) and max_connections >= 1):
            raise ConfigError(f"max_connections: must be an integer >= 1, got {max_connections!r}")
        self.max_connections = max_connections
        self.faults = [parse_fault(f) if isinstance(f, str) else f for f in faults]
        self._on_event = BoundedLog(on_event or (lambda text: None), core_options.get("token"))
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
            bound = self._listener.getsockname()[:2]
            # judged on the address actually bound (a name resolves to one), before anything can connect
            where = format_address(host, port) + (f" ({bound[0]})" if bound[0] != host else "")
            refusal = None if is_loopback(bound[0]) else _remote_refusal(where, allow_remote, self.core.token)
            if refusal is not None:
                raise ConfigError(refusal)
            self._listener.listen(64)
        except (OSError, ConfigError):
            self._listener.close()
            raise
        self._listener.setblocking(False)
        self.address = bound
        self._selector = selectors.DefaultSelector()
        self._selector.register(self._listener, selectors.EVENT_READ, None)
        self._reserve = os.open(os.devnull, os.O_RDONLY)  # freed to accept-and-refuse when out of descriptors
        self._connections = []
        self._fired = set()  # transport faults already triggered (each fires once)
        self._accept_after = 0.0  # time.monotonic() before which nothing is accepted
        self._descriptors_logged_s = -1.0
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
        if self._reserve is not None:
            os.close(self._reserve)
            self._reserve = None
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
                self._expire()
                self._on_event.tick()

    # -- inspection ------------------------------------------------------------------------------

    def status(self):
        """Return the controller's :class:`~tracker.live.protocol.Status` now."""
        with self._lock:
            return self.core.status()

    def accepted(self):
        """Return ``[(arrival_ns, time_ns)]`` of the setpoints the controller kept (the last ``history``), in order."""
        with self._lock:
            return list(self.core.accepted)

    def commands(self):
        """Return the verbs of the commands received (the last ``history``), in order."""
        with self._lock:
            return [verb for _, verb in self.core.commands]

    @property
    def setpoint_lines(self):
        """Setpoint lines received, kept or not."""
        with self._lock:
            return self.core.setpoint_lines

    def resources(self):
        """Return what the simulator holds now, each bounded: a dict of ``connections``, ``unsent_bytes`` and
        ``inbox_bytes`` (the largest of any connection), ``batch_lines`` (held, all connections), ``commands``
        and ``accepted`` (history entries), and ``owner`` (the owner's peer address, or None)."""
        with self._lock:
            owner = [c.peer for c in self._connections if c.session is self.core.owner]
            return {"connections": len(self._connections),
                    "unsent_bytes": max((len(c.outbox) for c in self._connections), default=0),
                    "inbox_bytes": max((len(c.inbox) for c in self._connections), default=0),
                    "batch_lines": sum(len(c.session.batch) for c in self._connections),
                    "commands": len(self.core.commands), "accepted": len(self.core.accepted),
                    "owner": owner[0] if owner else None}

    # -- connections -----------------------------------------------------------------------------

    def _listening(self):
        return self._listener is not None and any(k.fileobj is self._listener
                                                  for k in self._selector.get_map().values())

    def _pause_accepting(self, seconds):
        if self._listener is None:
            return
        if self._listening():
            self._selector.unregister(self._listener)
        self._accept_after = max(self._accept_after, time.monotonic() + seconds)

    def _listen_again(self):
        if (self._accept_after and time.monotonic() >= self._accept_after and not self._stalled
                and self._listener is not None):
            self._accept_after = 0.0
            self._selector.register(self._listener, selectors.EVENT_READ, None)

    def _accept(self):
        for _ in range(64):  # drain the backlog, a bounded number per wake
            if not self._listening():  # a fault injected while catching up closed it, or accepting paused
                return
            try:
                sock, peer = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                if exc.errno in _OUT_OF_DESCRIPTORS:
                    self._out_of_descriptors(exc)
                    return
                continue  # the peer gave up before we accepted (ECONNABORTED, ...)
            self._admit(sock, peer)

    def _out_of_descriptors(self, exc):
        """Survive EMFILE/ENFILE: refuse one waiting connection with the reserve descriptor, or pause."""
        now = time.monotonic()
        if now - self._descriptors_logged_s >= 1.0:
            self._descriptors_logged_s = now
            self._on_event(f"controller-sim: cannot accept a connection ({exc.strerror}; {len(self._connections)} "
                           "open): refusing connections until descriptors are free")
        refused = False
        if self._reserve is not None:
            os.close(self._reserve)
            self._reserve = None
            try:
                sock, _ = self._listener.accept()
            except OSError:
                sock = None
            if sock is not None:
                self._refuse_socket(sock, "too many connections")
                refused = True
            try:
                self._reserve = os.open(os.devnull, os.O_RDONLY)
            except OSError:
                pass
        if not refused:  # not even the reserve: wait a little rather than spin on a listener that stays readable
            self._pause_accepting(ACCEPT_PAUSE_S)

    def _refuse_socket(self, sock, text):
        try:
            sock.setblocking(False)
            sock.send(format_error("STATE", text).encode("ascii") + b"\n")
        except OSError:
            pass
        sock.close()

    def _admit(self, sock, peer):
        peer = format_address(*peer[:2])
        if len(self._connections) >= self.max_connections:
            self._catch_up()
        overflow = False
        if len(self._connections) - self._overflowing() >= self.max_connections:
            now = time.monotonic()
            idle = [c for c in self._connections
                    if not c.overflow and not c.session.hello and now - c.opened_s >= EVICT_AFTER_S]
            if idle:
                self._refuse(idle[0], "too many connections")
            else:
                waiting = [c for c in self._connections if c.overflow]
                if len(waiting) >= MAX_OVERFLOW:
                    if now - waiting[0].opened_s < OVERFLOW_EVICT_S or waiting[0].inbox:
                        self._refuse_socket(sock, "too many connections")
                        self._on_event(f"connection from {peer} refused ({self.max_connections} open)")
                        return
                    self._refuse(waiting[0], "too many connections")
                overflow = True
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # replies are small and awaited
        # replies are small and awaited: a kernel buffer of the same bound finds a client that does not read
        # after a few thousand replies rather than after megabytes of autotuned buffer
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, MAX_UNSENT_BYTES)
        conn = _Connection(sock, peer)
        conn.overflow = overflow
        self._connections.append(conn)
        self._selector.register(sock, selectors.EVENT_READ, conn)
        if overflow:
            self._on_event(f"connection from {conn.peer} beyond {self.max_connections}: its STOP only")
        else:
            self._on_event(f"connection from {conn.peer}")

    def _overflowing(self):
        return sum(1 for c in self._connections if c.overflow)

    def _overflow_line(self, conn, raw):
        """A connection beyond the cap sent ``raw``: carry out a STOP, refuse anything else; then close it."""
        if raw is not None and raw.strip() == b"STOP":
            for reply in self.core.replies(conn.session, raw):
                conn.outbox += reply.encode("ascii") + b"\n"
            try:
                conn.sock.send(conn.outbox)
            except OSError:
                pass
            self._close(conn, "STOP carried out beyond the connection cap")
        else:
            self._refuse(conn, "too many connections")

    def _catch_up(self):
        """Read every connection now (a burst of short connections may have closed unread, holding places)."""
        for conn in list(self._connections):
            for _ in range(16):
                if conn not in self._connections or self._stalled or not self._read(conn):
                    break

    def _refuse(self, conn, text):
        """Close a connection after one last line ``ERR STATE <text>`` (best effort: nothing waits for it)."""
        conn.outbox += format_error("STATE", text).encode("ascii") + b"\n"
        try:
            conn.sock.send(conn.outbox)
        except OSError:
            pass
        self._close(conn, text)

    def _expire(self):
        if self._stalled:
            return
        now = time.monotonic()
        for conn in [c for c in self._connections if c.overflow and now - c.opened_s > OVERFLOW_S]:
            self._refuse(conn, "too many connections")
        for conn in [c for c in self._connections if not c.session.hello and now - c.opened_s > HELLO_TIMEOUT_S]:
            self._refuse(conn, f"no HELLO within {HELLO_TIMEOUT_S:g} s")

    # -- transport -------------------------------------------------------------------------------

    def _read(self, conn):
        """Read what ``conn`` sent and answer every complete line; return True if anything was read."""
        try:
            data = conn.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return False
        except OSError:
            data = b""
        if not data:
            self._close(conn, "closed by the peer")
            return False
        conn.inbox += data
        while conn in self._connections and not self._stalled and not conn.session.closing:
            raw = conn.next_line(MAX_LINE_BYTES)  # None: a line too long (answered SYNTAX)
            if raw is NO_LINE:
                break
            if conn.overflow:
                self._overflow_line(conn, raw)
                return True
            if raw is not None and raw.startswith(b"HELLO") and self.core.owner not in (None, conn.session):
                self._reap_owner()
                if conn not in self._connections or self._stalled:
                    return True
            owner = self.core.owner
            replies = self.core.replies(conn.session, raw)
            if self._inject(conn):
                return True
            if self.core.owner is conn.session and owner is not conn.session:
                self._on_event(f"connection from {conn.peer} owns the controller")
            for reply in replies:
                conn.outbox += reply.encode("ascii") + b"\n"
            self._flush(conn)
            if conn in self._connections and len(conn.outbox) > MAX_UNSENT_BYTES:
                self._close(conn, f"dropped: {len(conn.outbox)} bytes of replies unread")
        if conn.session.closing and conn in self._connections and not conn.outbox:
            self._close(conn, _closing(conn.session))
        return True

    def _reap_owner(self):
        """Before a HELLO decides who owns the controller: read the owner's connection, which may have closed
        (a client that reconnects closes its old connection first; its end of file may not have been read)."""
        for conn in [c for c in self._connections if c.session is self.core.owner]:
            for _ in range(16):
                if conn not in self._connections or self._stalled or not self._read(conn):
                    break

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
                if fault.pause_ms:
                    self._pause_accepting(fault.pause_ms / 1000)
            elif fault.kind == "stall-after":
                self._stalled = True
                for key in list(self._selector.get_map().values()):
                    self._selector.unregister(key.fileobj)
            else:
                for other in list(self._connections):
                    self._close(other, "injected vanish")
                if self._listener is not None:
                    if self._listening():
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
                self._close(conn, _closing(conn.session))

    def _close(self, conn, why):
        if conn not in self._connections:
            return
        self._connections.remove(conn)
        try:
            self._selector.unregister(conn.sock)
        except (KeyError, ValueError):
            pass
        self.core.disconnect(conn.session)
        conn.sock.close()
        if why:
            self._on_event(f"connection from {conn.peer} closed ({why})")
