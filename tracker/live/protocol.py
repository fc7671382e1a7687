"""The tracker setpoint protocol, version 1: its constants, errors, and every line both ways.

This docstring is the public contract (it is copied into README.md).

Transport and lines
-------------------
TCP; the controller listens (default port 5151). A line is printable ASCII (bytes 0x20-0x7E) ending
in ``\\n``; one ``\\r`` before the ``\\n`` is accepted and ignored. A line is at most
``MAX_LINE_BYTES`` = 1024 bytes including its terminator; a longer one is read to its end, discarded,
and counts as one line that is a ``SYNTAX`` error. Fields are separated by exactly one space (no
leading, trailing or doubled spaces); commands and words are case-sensitive.

* a time is an integer number of nanoseconds since the Unix epoch (UTC, as MCAP log times): 1 to 19
  digits, at most 2**63 - 1, never negative;
* a number (length in mm, velocity in mm/s) is an optional ``-``, 1 to 10 digits, and optionally
  ``.`` and 1 to 10 digits: no ``+``, exponent, ``inf`` or ``nan``. Clients send 4 decimals;
* a count (``APPEND n``, capacity, level, watchdog) is 1 to 19 digits; ``n`` in ``APPEND`` is 1 to
  ``MAX_BATCH`` = 1 000 000;
* the controller name is 1 to 64 of ``A-Z a-z 0-9 . _ -``; a fault word is 1 to 32 of ``A-Z 0-9 _``
  starting with a letter, or ``0`` for none.

Legs are in order 1 to 6. Every command gets exactly one reply line, in the order of the commands;
an error reply is ``ERR <CODE> <text>``, CODE one of ``SYNTAX ORDER FULL LATE LIMIT STATE`` and
text free printable ASCII for people (possibly empty, then the line is ``ERR <CODE>``): clients
decide on the CODE alone.

======================================  ====================================================
client sends                            controller replies
======================================  ====================================================
``HELLO tracker 1 6``                   ``OK <name> <buffer_capacity> <watchdog_ms>``
``CLEAR``                               ``OK``
``APPEND <n>`` + n setpoint lines       ``OK <level>`` after the n-th line
``START <t_ns>``                        ``OK``
``STATUS``                              ``STATUS <state> <t_ns> <level> <l1> .. <l6> <fault>``
``STOP``                                ``OK``
``PING``                                ``PONG <t_ns>``
``BYE``                                 ``OK``, then the controller closes the connection
======================================  ====================================================

A setpoint line is ``<t_ns> <l1> .. <l6> <v1> .. <v6>``: the time, six lengths (mm), six length
rates (mm/s).

Handshake
---------
``HELLO`` must be the first command of a connection: any other well-formed command before a
successful HELLO is answered ``ERR STATE`` (``BYE`` excepted; a malformed one is ``ERR SYNTAX``).
A HELLO with another protocol name, version or leg count is ``ERR SYNTAX``; its text names what the
controller speaks. HELLO may be repeated.

States
------
``IDLE``     nothing to execute (initially, and after ``CLEAR``); setpoints may be buffered;
``ARMED``    ``START t`` accepted; the controller waits for its clock to reach ``t``;
``RUNNING``  executing: the actuators follow the trajectory through the buffered setpoints, cubic
             Hermite between consecutive setpoints (their lengths and velocities); between ``t``
             and the first setpoint's time the target is the first setpoint (the legs move into
             position);
``DONE``     the clock passed the last buffered setpoint: the legs hold it, the buffer is empty
             (until the next APPEND; ``START`` then continues);
``STOPPED``  after ``STOP`` or the watchdog: the legs decelerate at their limit and hold, the buffer
             is emptied; fault ``0`` after STOP, ``WATCHDOG`` after the watchdog;
``FAULT``    the controller stopped itself (fault ``LIMIT``: a leg reached its stroke end, or any
             other code word of the controller); the legs decelerate and hold, the buffer is empty.

=================  ====================================================================
transition         when
=================  ====================================================================
IDLE/DONE->ARMED   ``START t``
ARMED->RUNNING     the controller's clock reaches t
RUNNING->DONE      the controller's clock reaches the last buffered setpoint's time (a
                   controller may act on a fixed time grid: the simulator's is 1 ms, and each
                   transition happens at the first grid time at or after its threshold)
ARMED/RUNNING->    ``STOPPED`` (fault WATCHDOG): no line at all (on any connection) for
                   watchdog_ms; any line counts, setpoint lines and STATUS included
any->STOPPED       ``STOP`` (STOPPED and FAULT stay as they are, fault word included: ``STOP``
                   is then a no-op ``OK``)
any->FAULT         the controller's own decision
not ARMED/RUNNING  ``CLEAR`` -> IDLE: the buffer is emptied, the fault is cleared to ``0``, the
  ->IDLE           ORDER reference is forgotten (CLEAR is how STOPPED and FAULT are acknowledged)
=================  ====================================================================

A closed connection (with or without ``BYE``) changes no state: a RUNNING controller keeps running
until its buffer is executed or the watchdog stops it. A controller may serve several connections;
they share one state and one buffer.

Buffer and level
----------------
The level is the number of buffered setpoints not yet reached: in RUNNING those whose time is later
than the STATUS ``t_ns``; otherwise every buffered setpoint (STOPPED and FAULT: 0). So a client that
sent setpoints ``0 .. k-1`` of a plan and started at setpoint 0 knows that the controller holds or
has executed ``count(time <= t_ns) + level`` of them.

``STATUS <t_ns>`` is the controller time at which the reported lengths were measured (a controller
may sample on a fixed grid, so it can be slightly earlier than its clock); ``<l1> .. <l6>`` are the
*actual* leg lengths, not the commanded ones. ``PONG <t_ns>`` is the controller's clock when it
answered, to estimate the clock offset.

Command rules (the error code of each refusal)
----------------------------------------------
* unknown command, a missing, extra or malformed field: ``SYNTAX``;
* ``CLEAR`` while ARMED or RUNNING: ``STATE``;
* ``START t``: ``STATE`` unless IDLE or DONE with a non-empty buffer; ``LATE`` if t is before the
  controller's clock; ``ORDER`` if t is later than the first buffered setpoint;
* ``APPEND n`` whose own line is malformed (or n outside 1..MAX_BATCH) is answered ``ERR SYNTAX`` at
  once and consumes no further line (what follows is then read as commands, each answered
  ``ERR SYNTAX``). Once ``APPEND n`` parses, the controller consumes exactly the next n lines as
  setpoint lines, whatever they contain (a command among them is a malformed setpoint line), and
  answers once, after the n-th: ``OK <level>`` with the level after the batch, or one error, and
  then nothing of the batch is kept. The error is the first that applies of:

  1. ``STATE``: no HELLO on this connection, or the controller is STOPPED or FAULT (CLEAR first);
  2. ``FULL``: level + n > buffer_capacity (checked when the n-th line arrives);
  3. the first offending line, by position; for one line in the order ``SYNTAX`` (malformed),
     ``ORDER`` (its time is not later than the previous setpoint of the batch, or for the first one
     than the last setpoint accepted since the buffer was last emptied by CLEAR, STOP, the watchdog
     or a FAULT; DONE keeps the reference), ``LATE`` (its time is before the controller's clock
     when the n-th line arrives), ``LIMIT`` (a length outside the controller's stroke; velocities
     are not checked, the actuators saturate at their own rates).

  A connection that closes in the middle of a batch loses that batch (nothing of it is kept).
* ``STOP``, ``STATUS``, ``PING``, ``BYE``: never refused after HELLO.

Errors raised here
------------------
:class:`ControllerError` (root, a :class:`~tracker.exceptions.TrackerError`) carries ``code``;
:class:`ProtocolError` is a line that breaks the grammar (``SYNTAX``) or a rule (the other codes);
:class:`RejectedError` is an ``ERR`` reply received; :class:`ConnectionLost` and
:class:`ReplyTimeout` are transport failures (raised by the client, defined here so that one
module names every error of the link).
"""

from dataclasses import dataclass
import re
from typing import NamedTuple

import numpy as np

from tracker.exceptions import ConfigError, TrackerError

PROTOCOL_NAME = "tracker"
VERSION = 1
LEGS = 6
DEFAULT_PORT = 5151
MAX_LINE_BYTES = 1024  # including the terminator
MAX_BATCH = 1_000_000
LENGTH_DECIMALS = 4
VELOCITY_DECIMALS = 4
MAX_ABS_VALUE = 1e9  # |length|, |velocity| up to this: formatted, at most the 10 integer digits of the grammar
MAX_TIME_NS = 2**63 - 1

ERROR_CODES = ("SYNTAX", "ORDER", "FULL", "LATE", "LIMIT", "STATE")
STATES = ("IDLE", "ARMED", "RUNNING", "DONE", "STOPPED", "FAULT")
COMMANDS = ("HELLO", "CLEAR", "APPEND", "START", "STATUS", "STOP", "PING", "BYE")
NO_FAULT = "0"
FAULT_WATCHDOG = "WATCHDOG"
FAULT_LIMIT = "LIMIT"

_TIME = r"[0-9]{1,19}"
_NUMBER = r"-?[0-9]{1,10}(?:\.[0-9]{1,10})?"
_COUNT = r"[0-9]{1,19}"
_NAME = r"[A-Za-z0-9._-]{1,64}"
_FAULT = r"0|[A-Z][A-Z0-9_]{0,31}"
_PRINTABLE = re.compile(r"[\x20-\x7e]*")
_SETPOINT = re.compile(f"({_TIME})" + f" ({_NUMBER})" * (2 * LEGS))
_STATUS = re.compile(f"STATUS ({'|'.join(STATES)}) ({_TIME}) ({_COUNT})" + f" ({_NUMBER})" * LEGS + f" ({_FAULT})")
_HELLO_REPLY = re.compile(f"OK ({_NAME}) ({_COUNT}) ({_COUNT})")
_LEVEL_REPLY = re.compile(f"OK ({_COUNT})")
_PONG = re.compile(f"PONG ({_TIME})")
_OK = re.compile("OK")
_ERROR = re.compile(f"ERR ({'|'.join(ERROR_CODES)})(?: (.*))?")


class ControllerError(TrackerError):
    """Something went wrong on the link to a controller; the message is one line.

    ``code`` is one of :data:`ERROR_CODES` when the protocol names the problem, else None.
    """

    def __init__(self, message, code=None):
        super().__init__(message)
        self.code = code


class ProtocolError(ControllerError):
    """A line breaks the grammar (code ``SYNTAX``) or one of the protocol's rules (the other codes)."""

    def __init__(self, message, code="SYNTAX"):
        super().__init__(message, code)


class RejectedError(ControllerError):
    """The controller answered ``ERR <code> <text>``."""

    def __init__(self, code, text, message=None):
        super().__init__(message or f"ERR {code} {text}".rstrip(), code)
        self.text = text


class ConnectionLost(ControllerError):
    """The connection to the controller closed or broke."""


class ReplyTimeout(ControllerError):
    """The controller did not accept a connection, take a line, or reply in time."""


class SetpointsError(TrackerError):
    """Arrays that cannot be a setpoint sequence (shape, order, non-finite values)."""


class Command(NamedTuple):
    """A parsed client command: ``verb`` and its typed arguments."""

    verb: str
    args: tuple = ()


@dataclass(frozen=True)
class Status:
    """One ``STATUS`` reply: state, controller time, level, actual leg lengths, fault (None for ``0``)."""

    state: str
    time_ns: int
    level: int
    length_mm: tuple
    fault: str | None = None

    def __post_init__(self):
        if self.state not in STATES:
            raise ValueError(f"state: expected one of {STATES}, got {self.state!r}")
        object.__setattr__(self, "length_mm", tuple(float(v) for v in self.length_mm))
        if len(self.length_mm) != LEGS:
            raise ValueError(f"length_mm: expected {LEGS} values, got {len(self.length_mm)}")


@dataclass(frozen=True, eq=False)
class Setpoints:
    """A setpoint sequence: ``time_ns`` (N,) int64 strictly increasing, ``length_mm`` and ``velocity_mm_s`` (N, 6).

    The arrays are copied and made read-only.
    """

    time_ns: np.ndarray
    length_mm: np.ndarray
    velocity_mm_s: np.ndarray

    def __post_init__(self):
        time_ns = np.array(self.time_ns, dtype=np.int64)
        length_mm = np.array(self.length_mm, dtype=np.float64)
        velocity_mm_s = np.array(self.velocity_mm_s, dtype=np.float64)
        n = len(time_ns) if time_ns.ndim == 1 else -1
        if n < 1:
            raise SetpointsError(f"time_ns: expected a non-empty (N,) array, got shape {time_ns.shape}")
        for name, array in (("length_mm", length_mm), ("velocity_mm_s", velocity_mm_s)):
            if array.shape != (n, LEGS):
                raise SetpointsError(f"{name}: expected shape ({n}, {LEGS}), got {array.shape}")
            bad = ~(np.abs(array) <= MAX_ABS_VALUE)  # also catches nan
            if bad.any():
                i = int(np.flatnonzero(bad.any(axis=1))[0])
                raise SetpointsError(f"{name}[{i}]: not a finite value within +-{MAX_ABS_VALUE:g}")
        if time_ns[0] < 0:
            raise SetpointsError(f"time_ns[0]: negative ({time_ns[0]})")
        steps = np.diff(time_ns)
        if (steps <= 0).any():
            i = int(np.flatnonzero(steps <= 0)[0]) + 1
            raise SetpointsError(f"time_ns[{i}]: {time_ns[i]} does not follow {time_ns[i - 1]} (times must increase)")
        for name, array in (("time_ns", time_ns), ("length_mm", length_mm), ("velocity_mm_s", velocity_mm_s)):
            array.setflags(write=False)
            object.__setattr__(self, name, array)

    def __len__(self):
        return len(self.time_ns)

    def shifted(self, start_ns):
        """Return the same trajectory with its first setpoint at ``start_ns``."""
        return Setpoints(self.time_ns - self.time_ns[0] + np.int64(start_ns), self.length_mm, self.velocity_mm_s)


# -- lines -----------------------------------------------------------------------------------------

def decode_line(raw):
    """Return the text of one received line (bytes, terminator optional); ProtocolError unless printable ASCII."""
    if raw.endswith(b"\n"):
        raw = raw[:-1]
    if raw.endswith(b"\r"):
        raw = raw[:-1]
    if len(raw) >= MAX_LINE_BYTES:
        raise ProtocolError(f"line longer than {MAX_LINE_BYTES - 1} bytes")
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError:
        raise ProtocolError("line is not ASCII") from None
    if not _PRINTABLE.fullmatch(text):
        raise ProtocolError("line has a control character")
    return text


def _count(text, what, low=0, high=MAX_TIME_NS):
    if not re.fullmatch(_COUNT, text) or not low <= int(text) <= high:
        raise ProtocolError(f"{what}: expected an integer {low}..{high}, got {_shown(text)}")
    return int(text)


def _shown(text, limit=40):
    return repr(text if len(text) <= limit else text[:limit] + "...")


# -- client commands -------------------------------------------------------------------------------

def format_hello():
    """Return the client's handshake line ``HELLO tracker 1 6``."""
    return f"HELLO {PROTOCOL_NAME} {VERSION} {LEGS}"


def format_command(verb, *args):
    """Return the line of a client command: ``format_command("START", 17)`` -> ``'START 17'``.

    >>> format_command("APPEND", 25)
    'APPEND 25'
    """
    if verb not in COMMANDS:
        raise ValueError(f"verb: expected one of {COMMANDS}, got {verb!r}")
    return " ".join([verb, *(str(a) for a in args)])


def parse_command(line):
    """Return the :class:`Command` of a client line; ProtocolError (SYNTAX) if it is not one.

    >>> parse_command("HELLO tracker 1 6")
    Command(verb='HELLO', args=('tracker', 1, 6))
    """
    verb, _, rest = line.partition(" ")
    fields = rest.split(" ") if rest else []
    if verb not in COMMANDS:
        raise ProtocolError(f"unknown command {_shown(verb)}")
    expected = {"HELLO": 3, "APPEND": 1, "START": 1}.get(verb, 0)
    if len(fields) != expected or (rest == "" and line != verb):
        raise ProtocolError(f"{verb}: expected {expected} field{'s' if expected != 1 else ''}, got {_shown(rest)}")
    if verb == "HELLO":
        if not re.fullmatch(_NAME, fields[0]):
            raise ProtocolError(f"HELLO: bad protocol name {_shown(fields[0])}")
        return Command(verb, (fields[0], _count(fields[1], "HELLO version"), _count(fields[2], "HELLO legs")))
    if verb == "APPEND":
        return Command(verb, (_count(fields[0], "APPEND count", 1, MAX_BATCH),))
    if verb == "START":
        return Command(verb, (_count(fields[0], "START time"),))
    return Command(verb)


# -- setpoint lines --------------------------------------------------------------------------------

_SETPOINT_TEMPLATE = " ".join([f"%.{LENGTH_DECIMALS}f"] * LEGS + [f"%.{VELOCITY_DECIMALS}f"] * LEGS)


def format_setpoint(time_ns, length_mm, velocity_mm_s):
    """Return one setpoint line (no terminator): the time and 12 numbers with fixed decimals.

    >>> format_setpoint(1, [1000] * 6, [0.5] * 6)
    '1 1000.0000 1000.0000 1000.0000 1000.0000 1000.0000 1000.0000 0.5000 0.5000 0.5000 0.5000 0.5000 0.5000'
    """
    values = [float(v) for v in length_mm] + [float(v) for v in velocity_mm_s]
    if len(values) != 2 * LEGS:
        raise SetpointsError(f"expected {LEGS} lengths and {LEGS} velocities, got {len(values)} values")
    if not 0 <= int(time_ns) <= MAX_TIME_NS or not all(abs(v) <= MAX_ABS_VALUE for v in values):
        raise SetpointsError(f"setpoint at {time_ns}: time or value out of the protocol's range")
    return f"{int(time_ns)} {_SETPOINT_TEMPLATE % tuple(values)}"


def format_setpoint_lines(setpoints, start=0, stop=None):
    """Return the setpoint lines ``start:stop`` of a :class:`Setpoints`, each ending in ``\\n``.

    Vectorised over the batch: one ``tolist`` per array, one ``%`` per line (a 5000-line batch in a
    few milliseconds). Setpoints already validated the ranges.
    """
    times = setpoints.time_ns[start:stop].tolist()
    values = np.hstack([setpoints.length_mm[start:stop], setpoints.velocity_mm_s[start:stop]]).tolist()
    template = _SETPOINT_TEMPLATE
    return "".join([f"{t} {template % tuple(row)}\n" for t, row in zip(times, values)])


def parse_setpoint(line):
    """Return ``(time_ns, length_mm (6,), velocity_mm_s (6,))`` of a setpoint line; ProtocolError if malformed."""
    match = _SETPOINT.fullmatch(line)
    if match is None:
        raise ProtocolError(f"not a setpoint line ({2 * LEGS + 1} fields: t_ns l1..l6 v1..v6): {_shown(line)}")
    time_ns = int(match.group(1))
    if time_ns > MAX_TIME_NS:
        raise ProtocolError(f"setpoint time {time_ns} beyond 2**63 - 1")
    values = np.array([float(v) for v in match.groups()[1:]])
    return time_ns, values[:LEGS], values[LEGS:]


def parse_setpoint_lines(lines):
    """Return the :class:`Setpoints` of setpoint lines; ProtocolError naming the first bad line."""
    times, lengths, velocities = [], [], []
    for i, line in enumerate(lines):
        try:
            t, length, v = parse_setpoint(line.rstrip("\r\n"))
        except ProtocolError as exc:
            raise ProtocolError(f"line {i + 1}: {exc}") from None
        times.append(t)
        lengths.append(length)
        velocities.append(v)
    steps = np.diff(np.array(times, dtype=np.int64))
    if (steps <= 0).any():
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise ProtocolError(f"line {i + 1}: time {times[i]} does not follow {times[i - 1]}", "ORDER")
    try:
        return Setpoints(np.array(times, dtype=np.int64), np.array(lengths).reshape(-1, LEGS),
                         np.array(velocities).reshape(-1, LEGS))
    except SetpointsError as exc:  # an empty list
        raise ProtocolError(str(exc)) from None


# -- replies ---------------------------------------------------------------------------------------

def format_ok(*fields):
    """Return ``OK`` followed by the fields."""
    return " ".join(["OK", *(str(f) for f in fields)])


def format_hello_reply(name, capacity, watchdog_ms):
    """Return the controller's reply to HELLO: ``OK <name> <capacity> <watchdog_ms>``."""
    if not re.fullmatch(_NAME, name):
        raise ValueError(f"name: 1 to 64 of A-Z a-z 0-9 . _ -, got {name!r}")
    return format_ok(name, int(capacity), int(watchdog_ms))


def format_level_reply(level):
    """Return the reply to a complete batch: ``OK <level>``."""
    return format_ok(int(level))


def format_pong(time_ns):
    """Return the reply to PING: ``PONG <t_ns>``."""
    return f"PONG {int(time_ns)}"


def format_status(status):
    """Return the STATUS reply line of a :class:`Status` (lengths with 4 decimals)."""
    lengths = " ".join(f"{v:.{LENGTH_DECIMALS}f}" for v in status.length_mm)
    return f"STATUS {status.state} {int(status.time_ns)} {int(status.level)} {lengths} {status.fault or NO_FAULT}"


def format_error(code, text=""):
    """Return the error reply ``ERR <CODE> <text>``; characters a line cannot carry become ``?``."""
    if code not in ERROR_CODES:
        raise ValueError(f"code: expected one of {ERROR_CODES}, got {code!r}")
    text = "".join(c if " " <= c <= "~" else "?" for c in str(text))[:MAX_LINE_BYTES - 20]
    return f"ERR {code} {text}" if text else f"ERR {code}"


def parse_error(line):
    """Return ``(code, text)`` of an ``ERR`` reply, or None if the line is not one."""
    match = _ERROR.fullmatch(line)
    return None if match is None else (match.group(1), match.group(2) or "")


def _reply(line, pattern, what):
    """Return the match of a reply; RejectedError for ``ERR``, ProtocolError (SYNTAX) for anything else."""
    match = pattern.fullmatch(line)
    if match is not None:
        return match
    error = parse_error(line)
    if error is not None:
        raise RejectedError(*error)
    raise ProtocolError(f"unexpected reply to {what}: {_shown(line)}")


def parse_ok(line, what="the command"):
    """Check a bare ``OK`` reply; RejectedError for ``ERR``, ProtocolError otherwise."""
    _reply(line, _OK, what)


def parse_hello_reply(line):
    """Return ``(name, capacity, watchdog_ms)`` of a reply to HELLO."""
    match = _reply(line, _HELLO_REPLY, "HELLO")
    return match.group(1), _count(match.group(2), "capacity", 1), _count(match.group(3), "watchdog_ms", 1)


def parse_level_reply(line):
    """Return the level of a reply to a batch (``OK <level>``)."""
    return _count(_reply(line, _LEVEL_REPLY, "APPEND").group(1), "level")


def parse_pong(line):
    """Return the controller clock ``t_ns`` of a ``PONG`` reply."""
    return _count(_reply(line, _PONG, "PING").group(1), "PONG time")


def parse_status(line):
    """Return the :class:`Status` of a ``STATUS`` reply."""
    match = _reply(line, _STATUS, "STATUS")
    groups = match.groups()
    return Status(groups[0], _count(groups[1], "STATUS time"), _count(groups[2], "STATUS level"),
                  tuple(float(v) for v in groups[3:3 + LEGS]), None if groups[-1] == NO_FAULT else groups[-1])


# -- addresses -------------------------------------------------------------------------------------

def parse_address(text, default_port=DEFAULT_PORT):
    """Return ``(host, port)`` of ``HOST``, ``HOST:PORT`` or ``[IPv6]:PORT``; ConfigError if malformed.

    >>> parse_address("127.0.0.1:5151"), parse_address("[::1]:0"), parse_address("ctl")
    (('127.0.0.1', 5151), ('::1', 0), ('ctl', 5151))
    """
    match = re.fullmatch(r"\[([0-9A-Fa-f:.]+)\](?::([0-9]{1,5}))?|([^\s:\[\]]+)(?::([0-9]{1,5}))?", text)
    if match is None:
        raise ConfigError(f"address: expected HOST, HOST:PORT or [IPV6]:PORT, got {text!r}")
    host = match.group(1) or match.group(3)
    port = match.group(2) or match.group(4)
    port = default_port if port is None else int(port)
    if not 0 <= port <= 65535:
        raise ConfigError(f"address: port must be 0..65535, got {port}")
    return host, port


def format_address(host, port):
    """Return ``HOST:PORT`` (``[HOST]:PORT`` for IPv6), the inverse of :func:`parse_address`."""
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
