"""The camera's end of the corrections line protocol: the lines it sends, the replies it reads, its connection.

The protocol (README, "The corrections protocol"; ``tracker track --corrections`` is the server)::

    HELLO camera 1                 -> OK tracker 1 sky_ns=S t0_ns=T0 speed=K
    OFFSET t_ns dx_urad dy_urad sigma_urad   -> OK
    NOSIGNAL t_ns                  -> OK
    BYE                            -> OK, closes
    errors: ERR SYNTAX|ORDER|STATE text

Lines are printable ASCII ending in ``\\n``, at most :data:`MAX_LINE_BYTES` (256) bytes, fields
separated by one space. ``t_ns`` is 1 to 19 digits (UTC ns on the controller's clock), each angle an
optional ``-``, 1 to 10 digits, optionally ``.`` and 1 to 10 digits (this client writes 3 decimals),
``sigma_urad > 0``. The HELLO reply's timeline: a time ``t`` on the controller's clock shows the sky at
``S + (t - T0) K``; ``S`` and ``T0`` are 1 to 19 digits, ``K`` a positive number (digits, an optional
fraction and an optional exponent: ``20``, ``0.5``, ``1e-05``).
"""

from dataclasses import dataclass
import math
import re
import socket
import time

from tracker.exceptions import TrackerError

MAX_LINE_BYTES = 256  # including the terminator
MAX_TIME_NS = 2**63 - 1
ANGLE_DECIMALS = 3  # 1e-3 urad: far below any camera's resolution, and 10 digits hold 1e7 urad (10 rad)
ERROR_CODES = ("SYNTAX", "ORDER", "STATE")
TIME = r"[0-9]{1,19}"
ANGLE = r"-?[0-9]{1,10}(?:\.[0-9]{1,10})?"
SPEED = r"[0-9]{1,19}(?:\.[0-9]{1,19})?(?:[eE][-+]?[0-9]{1,3})?"
_HELLO_REPLY = re.compile(f"OK tracker 1 sky_ns=({TIME}) t0_ns=({TIME}) speed=({SPEED})")
_ERROR = re.compile(f"ERR ({'|'.join(ERROR_CODES)})(?: ([\\x20-\\x7e]*))?")
_PRINTABLE = re.compile(r"[\x20-\x7e]*")


class CorrectionsError(TrackerError):
    """Something went wrong on the link to the corrections server (the message is one line)."""


class CorrectionsLost(CorrectionsError):
    """The connection closed, broke, or could not be made; or the server did not reply in time."""


class CorrectionsGarbage(CorrectionsError):
    """A reply that is not the protocol's."""


class CorrectionsRefused(CorrectionsError):
    """The server answered ``ERR <code> <text>``."""

    def __init__(self, code, text, message):
        super().__init__(message)
        self.code, self.text = code, text


@dataclass(frozen=True)
class RunTimeline:
    """The run's timeline (the HELLO reply): controller time ``t`` shows the sky at ``sky_ns + (t - t0_ns) speed``."""

    sky_ns: int
    t0_ns: int
    speed: float

    def describe(self):
        return f"sky_ns={self.sky_ns} t0_ns={self.t0_ns} speed={self.speed:g}"


def _angle(value_rad):
    """An angle in urad with :data:`ANGLE_DECIMALS` decimals (never ``-0.000``)."""
    text = f"{value_rad * 1e6:.{ANGLE_DECIMALS}f}"
    return text[1:] if re.fullmatch(r"-0\.0*", text) else text


def format_offset(time_ns, dx_rad, dy_rad, sigma_rad):
    """Return the line ``OFFSET t_ns dx_urad dy_urad sigma_urad`` (no terminator).

    >>> format_offset(1797445123038286377, 1.2345e-4, -5e-7, 1e-5)
    'OFFSET 1797445123038286377 123.450 -0.500 10.000'
    """
    for name, value in (("dx", dx_rad), ("dy", dy_rad), ("sigma", sigma_rad)):
        if not (math.isfinite(value) and abs(value) * 1e6 < 1e10):
            raise ValueError(f"{name}: {value!r} rad cannot be sent (at most 10 integer digits of urad)")
    if not sigma_rad * 1e6 >= 10 ** -ANGLE_DECIMALS:
        raise ValueError(f"sigma: must be at least {10 ** -ANGLE_DECIMALS} urad, got {sigma_rad!r} rad")
    return f"OFFSET {_time(time_ns)} {_angle(dx_rad)} {_angle(dy_rad)} {_angle(sigma_rad)}"


def format_nosignal(time_ns):
    """Return the line ``NOSIGNAL t_ns``."""
    return f"NOSIGNAL {_time(time_ns)}"


def _time(time_ns):
    value = int(time_ns)
    if not 0 <= value <= MAX_TIME_NS:
        raise ValueError(f"t_ns: must be 0..2**63-1, got {value}")
    return str(value)


def parse_hello_reply(line):
    """Return the :class:`RunTimeline` of the reply to ``HELLO camera 1``; :class:`CorrectionsRefused` for an
    ``ERR``, :class:`CorrectionsGarbage` for anything else.

    >>> parse_hello_reply("OK tracker 1 sky_ns=1797400000000000000 t0_ns=1797445123000000000 speed=20")
    RunTimeline(sky_ns=1797400000000000000, t0_ns=1797445123000000000, speed=20.0)
    """
    match = _HELLO_REPLY.fullmatch(line)
    if match is None:
        _refused_or_garbage(line, "HELLO camera 1")
    sky_ns, t0_ns, speed = int(match.group(1)), int(match.group(2)), float(match.group(3))
    if sky_ns > MAX_TIME_NS or t0_ns > MAX_TIME_NS or not (math.isfinite(speed) and speed > 0):
        raise CorrectionsGarbage(f"the reply to HELLO camera 1 holds an impossible timeline: {_shown(line)}")
    return RunTimeline(sky_ns, t0_ns, speed)


def parse_ok(line, what):
    """Check a bare ``OK``; :class:`CorrectionsRefused` for an ``ERR``, :class:`CorrectionsGarbage` otherwise."""
    if line != "OK":
        _refused_or_garbage(line, what)


def _refused_or_garbage(line, what):
    error = _ERROR.fullmatch(line)
    if error is not None:
        raise CorrectionsRefused(error.group(1), error.group(2) or "", f"{what}: {_shown(line)}")
    raise CorrectionsGarbage(f"unexpected reply to {what}: {_shown(line)}")


def _shown(text, limit=60):
    return repr(text if len(text) <= limit else text[:limit] + "...")


class CorrectionsLink:
    """A connection to a corrections server; each method sends one line and reads its one reply."""

    def __init__(self, sock, where, reply_timeout_s):
        self._sock = sock
        self.where = where
        self.reply_timeout_s = reply_timeout_s
        self._inbox = bytearray()

    @classmethod
    def open(cls, host, port, reply_timeout_s):
        """Return a link to ``host:port``; :class:`CorrectionsLost` (one line) when nothing answers there."""
        where = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
        try:
            sock = socket.create_connection((host, port), timeout=reply_timeout_s)
        except socket.gaierror as exc:
            raise CorrectionsLost(f"corrections server address {host!r} does not resolve ({exc.strerror})") from None
        except ConnectionRefusedError:
            raise CorrectionsLost(f"corrections server at {where} refused the connection (nothing listens there)") \
                from None
        except TimeoutError:
            raise CorrectionsLost(f"corrections server at {where} did not accept a connection within "
                                  f"{reply_timeout_s:g} s") from None
        except OSError as exc:
            raise CorrectionsLost(f"cannot connect to the corrections server at {where}: {exc.strerror or exc}") \
                from None
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return cls(sock, where, reply_timeout_s)

    def close(self):
        try:
            self._sock.close()
        except OSError:
            pass

    def request(self, line, parse, what=None):
        """Send ``line`` and return ``parse(reply)``; every error names the server."""
        what = what or line.split(" ")[0]
        self._sock.settimeout(self.reply_timeout_s)
        try:
            self._sock.sendall((line + "\n").encode("ascii"))
        except TimeoutError:
            raise CorrectionsLost(f"corrections server at {self.where} did not take {what} within "
                                  f"{self.reply_timeout_s:g} s") from None
        except OSError as exc:
            raise CorrectionsLost(f"connection to the corrections server at {self.where} lost sending {what} "
                                  f"({exc.strerror or exc})") from None
        reply = self._read_line(what)
        try:
            return parse(reply)
        except CorrectionsRefused as exc:
            raise CorrectionsRefused(exc.code, exc.text, f"corrections server at {self.where} refused {exc}") \
                from None
        except CorrectionsGarbage as exc:
            raise CorrectionsGarbage(f"corrections server at {self.where}: {exc}") from None

    def _read_line(self, what):
        deadline = time.monotonic() + self.reply_timeout_s
        while True:
            newline = self._inbox.find(b"\n")
            if newline >= 0:
                raw = bytes(self._inbox[:newline])
                del self._inbox[:newline + 1]
                raw = raw[:-1] if raw.endswith(b"\r") else raw
                text = raw.decode("ascii", errors="replace")
                if len(raw) >= MAX_LINE_BYTES or not _PRINTABLE.fullmatch(text):
                    raise CorrectionsGarbage(f"corrections server at {self.where} sent garbage in reply to {what} "
                                             f"({len(raw)} bytes, not a line of printable ASCII of at most "
                                             f"{MAX_LINE_BYTES - 1})")
                return text
            if len(self._inbox) >= MAX_LINE_BYTES:
                raise CorrectionsGarbage(f"corrections server at {self.where} sent a reply to {what} longer than "
                                         f"{MAX_LINE_BYTES} bytes")
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise CorrectionsLost(f"corrections server at {self.where} did not reply to {what} within "
                                      f"{self.reply_timeout_s:g} s")
            self._sock.settimeout(remaining)
            try:
                data = self._sock.recv(4096)
            except TimeoutError:
                continue
            except OSError as exc:
                raise CorrectionsLost(f"connection to the corrections server at {self.where} lost waiting for the "
                                      f"reply to {what} ({exc.strerror or exc})") from None
            if not data:
                raise CorrectionsLost(f"corrections server at {self.where} closed the connection before replying "
                                      f"to {what}")
            self._inbox += data

    def hello(self):
        """Say ``HELLO camera 1``; return the run's :class:`RunTimeline`."""
        return self.request("HELLO camera 1", parse_hello_reply, "HELLO camera 1")

    def offset(self, time_ns, dx_rad, dy_rad, sigma_rad):
        """Report the target at ``(dx, dy)`` (rad, camera frame) with ``sigma`` at exposure mid-time ``time_ns``."""
        self.request(format_offset(time_ns, dx_rad, dy_rad, sigma_rad), lambda r: parse_ok(r, "OFFSET"), "OFFSET")

    def nosignal(self, time_ns):
        """Report nothing in the field of view at exposure mid-time ``time_ns``."""
        self.request(format_nosignal(time_ns), lambda r: parse_ok(r, "NOSIGNAL"), "NOSIGNAL")

    def bye(self):
        """Say ``BYE`` (best effort) and close."""
        try:
            self.request("BYE", lambda r: parse_ok(r, "BYE"), "BYE")
        except CorrectionsError:
            pass
        finally:
            self.close()
