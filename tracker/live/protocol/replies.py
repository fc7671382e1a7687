"""The controller's reply lines, both ways: formatting (the controller) and parsing (the client)."""

from dataclasses import dataclass
import re
from typing import NamedTuple

from tracker.live.protocol.errors import ProtocolError, RejectedError
from tracker.live.protocol.grammar import (
    COUNT,
    ERROR_CODES,
    FAULT,
    LEGS,
    LENGTH_DECIMALS,
    MAX_LINE_BYTES,
    NAME,
    NO_FAULT,
    NUMBER,
    OBSERVER,
    STATES,
    TIME,
    count,
    shown,
)

_STATUS = re.compile(f"STATUS ({'|'.join(STATES)}) ({TIME}) ({COUNT})" + f" ({NUMBER})" * LEGS + f" ({FAULT})")
_HELLO_REPLY = re.compile(f"OK ({NAME}) ({COUNT}) ({COUNT})( {OBSERVER})?")
_LEVEL_REPLY = re.compile(f"OK ({COUNT})")
_PONG = re.compile(f"PONG ({TIME})")
_OK = re.compile("OK")
_ERROR = re.compile(f"ERR ({'|'.join(ERROR_CODES)})(?: (.*))?")
OWNED_TEXT = "another connection owns the controller"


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


class HelloReply(NamedTuple):
    """A reply to HELLO: the controller's name, buffer capacity, watchdog (ms), and whether this
    connection is only an observer (another connection owns the controller)."""

    name: str
    capacity: int
    watchdog_ms: int
    observer: bool = False


def format_ok(*fields):
    """Return ``OK`` followed by the fields."""
    return " ".join(["OK", *(str(f) for f in fields)])


def format_hello_reply(name, capacity, watchdog_ms, observer=False):
    """Return the controller's reply to HELLO: ``OK <name> <capacity> <watchdog_ms>`` (`` observer`` appended
    for a connection that does not own the controller)."""
    if not re.fullmatch(NAME, name):
        raise ValueError(f"name: 1 to 64 of A-Z a-z 0-9 . _ -, got {name!r}")
    return format_ok(name, int(capacity), int(watchdog_ms), *([OBSERVER] if observer else []))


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
    raise ProtocolError(f"unexpected reply to {what}: {shown(line)}")


def parse_ok(line, what="the command"):
    """Check a bare ``OK`` reply; RejectedError for ``ERR``, ProtocolError otherwise."""
    _reply(line, _OK, what)


def parse_hello_reply_role(line):
    """Return the :class:`HelloReply` of a reply to HELLO, an owner's or an observer's."""
    match = _reply(line, _HELLO_REPLY, "HELLO")
    return HelloReply(match.group(1), count(match.group(2), "capacity", 1), count(match.group(3), "watchdog_ms", 1),
                      match.group(4) is not None)


def parse_hello_reply(line):
    """Return ``(name, capacity, watchdog_ms)`` of the reply that makes this connection the owner.

    An observer's reply (another connection owns the controller) is a RejectedError with code
    ``STATE``, as the refusal of every command that would move the legs would be.

    >>> parse_hello_reply("OK tracker-sim 5000 500")
    ('tracker-sim', 5000, 500)
    """
    reply = parse_hello_reply_role(line)
    if reply.observer:
        raise RejectedError("STATE", OWNED_TEXT, f"HELLO: {OWNED_TEXT} (this connection is an observer)")
    return reply.name, reply.capacity, reply.watchdog_ms


def parse_level_reply(line):
    """Return the level of a reply to a batch (``OK <level>``)."""
    return count(_reply(line, _LEVEL_REPLY, "APPEND").group(1), "level")


def parse_pong(line):
    """Return the controller clock ``t_ns`` of a ``PONG`` reply."""
    return count(_reply(line, _PONG, "PING").group(1), "PONG time")


def parse_status(line):
    """Return the :class:`Status` of a ``STATUS`` reply."""
    match = _reply(line, _STATUS, "STATUS")
    groups = match.groups()
    return Status(groups[0], count(groups[1], "STATUS time"), count(groups[2], "STATUS level"),
                  tuple(float(v) for v in groups[3:3 + LEGS]), None if groups[-1] == NO_FAULT else groups[-1])
