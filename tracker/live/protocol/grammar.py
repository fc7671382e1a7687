"""The protocol's words and lines: its constants, a received line's decoding, and the client's commands.

The rules are those of :mod:`tracker.live.protocol` (its docstring is the contract).
"""

import re
from typing import NamedTuple

from tracker.live.protocol.errors import ProtocolError
from tracker.live.protocol.tokens import is_token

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
COMMANDS = ("HELLO", "CLEAR", "APPEND", "START", "STATUS", "STOP", "PING", "BYE")  # those of v1 as first written
AUTH = "AUTH"  # the command added by issue 14 (a token before HELLO)
NO_FAULT = "0"
FAULT_WATCHDOG = "WATCHDOG"
FAULT_LIMIT = "LIMIT"
OBSERVER = "observer"  # the extra word of the HELLO reply to a connection that does not own the controller
TOKEN_FIELD = "token="  # HELLO's optional fifth field: token=<token>

TIME = r"[0-9]{1,19}"
NUMBER = r"-?[0-9]{1,10}(?:\.[0-9]{1,10})?"
COUNT = r"[0-9]{1,19}"
NAME = r"[A-Za-z0-9._-]{1,64}"
FAULT = r"0|[A-Z][A-Z0-9_]{0,31}"
_PRINTABLE = re.compile(r"[\x20-\x7e]*")
# what would show a token in a message: a field token=... (or a mistyped token...=), what follows AUTH
_SECRET = re.compile(r"^(AUTH ).*|(token[^ =]*=)[^ ]*")


class Command(NamedTuple):
    """A parsed client command: ``verb`` and its typed arguments (HELLO: name, version, legs[, token])."""

    verb: str
    args: tuple = ()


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


def count(text, what, low=0, high=MAX_TIME_NS):
    """Return the integer of a count field; ProtocolError (SYNTAX) naming ``what`` if it is not one in low..high."""
    if not re.fullmatch(COUNT, text) or not low <= int(text) <= high:
        raise ProtocolError(f"{what}: expected an integer {low}..{high}, got {shown(text)}")
    return int(text)


def shown(text, limit=40):
    """Return ``text`` quoted for a message: cut to ``limit`` characters, and never a token.

    >>> shown("HELLO tracker 1 6 token=abcdefghijklmnopq")
    "'HELLO tracker 1 6 token=<not shown>'"
    """
    text = _SECRET.sub(lambda match: (match.group(1) or match.group(2)) + "<not shown>", text)
    return repr(text if len(text) <= limit else text[:limit] + "...")


def format_hello(token=None):
    """Return the client's handshake line: ``HELLO tracker 1 6``, with ``token=<token>`` when one is given.

    >>> format_hello()
    'HELLO tracker 1 6'
    """
    if token is not None and not is_token(token):
        raise ValueError("token: not a token (16 to 128 of A-Z a-z 0-9 . _ ~ + / = -)")
    return f"HELLO {PROTOCOL_NAME} {VERSION} {LEGS}" + (f" {TOKEN_FIELD}{token}" if token is not None else "")


def format_auth(token):
    """Return the line ``AUTH <token>``."""
    if not is_token(token):
        raise ValueError("token: not a token (16 to 128 of A-Z a-z 0-9 . _ ~ + / = -)")
    return f"{AUTH} {token}"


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

    No message shows a token (an AUTH argument, a HELLO ``token=`` field).

    >>> parse_command("HELLO tracker 1 6")
    Command(verb='HELLO', args=('tracker', 1, 6))
    """
    verb, _, rest = line.partition(" ")
    fields = rest.split(" ") if rest else []
    if verb == AUTH:
        if len(fields) != 1 or not is_token(fields[0]):
            raise ProtocolError("AUTH: expected one field, a token (16 to 128 of A-Z a-z 0-9 . _ ~ + / = -)")
        return Command(verb, (fields[0],))
    if verb not in COMMANDS:
        raise ProtocolError(f"unknown command {shown(verb)}")
    expected = {"HELLO": 3, "APPEND": 1, "START": 1}.get(verb, 0)
    if verb == "HELLO" and len(fields) == 4 and fields[3].startswith(TOKEN_FIELD):
        token = fields[3][len(TOKEN_FIELD):]
        if not is_token(token):
            raise ProtocolError("HELLO: the token field is token=<16 to 128 of A-Z a-z 0-9 . _ ~ + / = ->")
        return Command(verb, parse_command(" ".join([verb, *fields[:3]])).args + (token,))
    if verb == "HELLO" and len(fields) != expected:  # its fields are never shown: one may be a mistyped token
        raise ProtocolError(f"HELLO: expected 3 fields (4 with {TOKEN_FIELD}<token>), got {len(fields)}")
    if len(fields) != expected or (rest == "" and line != verb):
        raise ProtocolError(f"{verb}: expected {expected} field{'s' if expected != 1 else ''}, got {shown(rest)}")
    if verb == "HELLO":
        if not re.fullmatch(NAME, fields[0]):
            raise ProtocolError(f"HELLO: bad protocol name {shown(fields[0])}")
        return Command(verb, (fields[0], count(fields[1], "HELLO version"), count(fields[2], "HELLO legs")))
    if verb == "APPEND":
        return Command(verb, (count(fields[0], "APPEND count", 1, MAX_BATCH),))
    if verb == "START":
        return Command(verb, (count(fields[0], "START time"),))
    return Command(verb)


def is_stop(raw):
    """Return True if the received line ``raw`` (bytes, terminator optional) is exactly ``STOP``.

    >>> is_stop(b"STOP\\r\\n"), is_stop(b"STOP \\n"), is_stop(None)
    (True, False, False)
    """
    return raw is not None and raw.removesuffix(b"\n").removesuffix(b"\r") == b"STOP"
