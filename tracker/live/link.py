"""One client connection to a controller: a request, then exactly one reply line, with a deadline.

Every failure is a one-line :class:`~tracker.live.protocol.ControllerError` naming the controller:
``ConnectionLost`` (closed, reset), ``ReplyTimeout`` (no connection, line or reply in time),
``ProtocolError`` (a reply that is not the protocol's), ``RejectedError`` (an ``ERR`` reply),
``NotOwner`` (the HELLO reply says ``observer``: another connection owns the controller), and the
plain ``ControllerError`` for a name that does not resolve or a refused connection.

The token
---------
With a token (:func:`check_token`: 16 to 128 of ``A-Z a-z 0-9 . _ ~ + / = -``) the handshake is
``HELLO tracker 1 6 token=<token>``; without one, the plain v1 ``HELLO tracker 1 6``. The token is
never part of a message this module makes: a controller that echoes it back in an error text gets
it replaced by ``<token>``.
"""

import socket
import time

from tracker.live.protocol import (
    MAX_LINE_BYTES,
    OBSERVER,
    ConnectionLost,
    ControllerError,
    ProtocolError,
    RejectedError,
    ReplyTimeout,
    decode_line,
    format_address,
    format_command,
    format_hello,
    parse_hello_reply_role,
    parse_level_reply,
    parse_ok,
    parse_pong,
    parse_status,
)


class NotOwner(ControllerError):
    """The controller answered HELLO as to an observer: another connection owns it (``name``: its name)."""

    def __init__(self, message, name):
        super().__init__(message, "STATE")
        self.name = name


class Link:
    """A connected controller; every method sends one command and returns its parsed reply."""

    def __init__(self, sock, where, reply_timeout_s, token=None):
        self._sock = sock
        self.where = where
        self.reply_timeout_s = reply_timeout_s
        self._token = token
        self._inbox = bytearray()

    @classmethod
    def open(cls, host, port, reply_timeout_s, token=None):
        """Return a Link to ``host:port`` (``token``: sent with HELLO); ControllerError (one line) if there is none."""
        where = format_address(host, port)
        try:
            sock = socket.create_connection((host, port), timeout=reply_timeout_s)
        except socket.gaierror as exc:
            raise ControllerError(f"controller address {host!r} does not resolve ({exc.strerror})") from None
        except ConnectionRefusedError:
            raise ControllerError(f"controller at {where} refused the connection (nothing listens there)") from None
        except TimeoutError:
            raise ReplyTimeout(f"controller at {where} did not accept a connection within {reply_timeout_s:g} s") \
                from None
        except OSError as exc:
            raise ControllerError(f"cannot connect to controller at {where}: {exc.strerror or exc}") from None
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # small lines, each awaited
        return cls(sock, where, reply_timeout_s, token)

    def close(self):
        """Close the socket (no BYE)."""
        try:
            self._sock.close()
        except OSError:
            pass

    # -- lines -----------------------------------------------------------------------------------

    def send(self, text, what):
        """Send ``text`` (complete lines); ConnectionLost or ReplyTimeout if the controller does not take it."""
        self._sock.settimeout(self.reply_timeout_s)
        try:
            self._sock.sendall(text.encode("ascii"))
        except TimeoutError:
            raise ReplyTimeout(f"controller at {self.where} did not take {what} within "
                               f"{self.reply_timeout_s:g} s") from None
        except OSError as exc:
            raise ConnectionLost(f"connection to controller at {self.where} lost sending {what} "
                                 f"({exc.strerror or exc})") from None

    def read_line(self, what):
        """Return the next reply line (text); ConnectionLost, ReplyTimeout or ProtocolError."""
        deadline = time.monotonic() + self.reply_timeout_s
        while True:
            newline = self._inbox.find(b"\n")
            if newline >= 0:
                raw = bytes(self._inbox[:newline + 1])
                del self._inbox[:newline + 1]
                try:
                    return decode_line(raw)
                except ProtocolError as exc:
                    raise ProtocolError(f"controller at {self.where} sent garbage in reply to {what} ({exc})") \
                        from None
            if len(self._inbox) > MAX_LINE_BYTES:
                raise ProtocolError(f"controller at {self.where} sent a reply to {what} longer than "
                                    f"{MAX_LINE_BYTES} bytes")
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise ReplyTimeout(f"controller at {self.where} did not reply to {what} within "
                                   f"{self.reply_timeout_s:g} s")
            self._sock.settimeout(remaining)
            try:
                data = self._sock.recv(65536)
            except TimeoutError:
                continue
            except OSError as exc:
                raise ConnectionLost(f"connection to controller at {self.where} lost waiting for the reply to "
                                     f"{what} ({exc.strerror or exc})") from None
            if not data:
                raise ConnectionLost(f"controller at {self.where} closed the connection before replying to {what}")
            self._inbox += data

    def request(self, line, parse, what=None, payload=""):
        """Send ``line`` (and ``payload`` lines) and return ``parse(reply)``, errors naming the controller."""
        what = what or line.split(" ")[0]
        self.send(line + "\n" + payload, what)
        reply = self._redact(self.read_line(what))
        try:
            return parse(reply)
        except RejectedError as exc:
            raise RejectedError(exc.code, exc.text, f"controller at {self.where} refused {what}: {reply}") from None
        except ProtocolError as exc:
            raise ProtocolError(f"controller at {self.where} sent garbage in reply to {what}: {exc}") from None

    def _redact(self, text):
        """``text`` with the token (should the controller echo it) replaced by ``<token>``, before it is parsed
        or shown (a shown reply is cut at 40 characters, which could leave part of the token)."""
        return text.replace(self._token, "<token>") if self._token else text

    # -- commands --------------------------------------------------------------------------------

    def hello(self):
        """Return ``(name, capacity, watchdog_ms)``; NotOwner if the reply says another connection owns the controller.

        The line is ``HELLO tracker 1 6``, with `` token=<token>`` when the link has one.
        """
        line = format_hello() + (f" token={self._token}" if self._token else "")

        def parse(reply):
            role = parse_hello_reply_role(reply)
            if role.observer:
                raise NotOwner(f"another connection owns controller {role.name} at {self.where} (its HELLO reply "
                               f"says {OBSERVER}): a second client must not stream to it", role.name)
            return role.name, role.capacity, role.watchdog_ms

        return self.request(line, parse, "HELLO")

    def ping(self):
        """Return ``(sent_ns, controller_ns, received_ns)``: our clock around the controller's."""
        sent_ns = time.time_ns()
        controller_ns = self.request("PING", parse_pong)
        return sent_ns, controller_ns, time.time_ns()

    def clear(self):
        """Empty the controller's buffer."""
        self.request("CLEAR", parse_ok)

    def append(self, lines, count):
        """Send a batch of ``count`` setpoint lines (text ending in newline); return the controller's level."""
        return self.request(format_command("APPEND", count), parse_level_reply, f"APPEND {count}", lines)

    def start(self, start_ns):
        """Start executing the buffer at ``start_ns`` on the controller's clock."""
        self.request(format_command("START", start_ns), parse_ok, "START")

    def status(self):
        """Return the controller's :class:`~tracker.live.protocol.Status`."""
        return self.request("STATUS", parse_status)

    def stop(self):
        """Make the controller decelerate, hold and empty its buffer."""
        self.request("STOP", parse_ok)

    def bye(self):
        """Say goodbye and close."""
        try:
            self.request("BYE", parse_ok)
        finally:
            self.close()
