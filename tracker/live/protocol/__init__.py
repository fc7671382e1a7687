"""The tracker setpoint protocol, version 1: its constants, errors, and every line both ways.

This docstring is the public contract (it is copied into README.md). The package's modules:
:mod:`~tracker.live.protocol.grammar` (constants, received lines, the client's commands),
:mod:`~tracker.live.protocol.setpoints`, :mod:`~tracker.live.protocol.replies`,
:mod:`~tracker.live.protocol.tokens`, :mod:`~tracker.live.protocol.addresses` and
:mod:`~tracker.live.protocol.errors`; every name is importable from here.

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
  starting with a letter, or ``0`` for none;
* a token is 16 to 128 of ``A-Z a-z 0-9 . _ ~ + / = -``.

Legs are in order 1 to 6. Every command gets exactly one reply line, in the order of the commands;
an error reply is ``ERR <CODE> <text>``, CODE one of ``SYNTAX ORDER FULL LATE LIMIT STATE`` and
text free printable ASCII for people (possibly empty, then the line is ``ERR <CODE>``): clients
decide on the CODE alone.

============================================  ====================================================
client sends                                  controller replies
============================================  ====================================================
``HELLO tracker 1 6`` [``token=<token>``]     ``OK <name> <buffer_capacity> <watchdog_ms>`` (the
                                              owner), ``... observer`` (another connection owns it)
``AUTH <token>``                              ``OK``
``CLEAR``                                     ``OK``
``APPEND <n>`` + n setpoint lines             ``OK <level>`` after the n-th line
``START <t_ns>``                              ``OK``
``STATUS``                                    ``STATUS <state> <t_ns> <level> <l1> .. <l6> <fault>``
``STOP``                                      ``OK``
``PING``                                      ``PONG <t_ns>``
``BYE``                                       ``OK``, then the controller closes the connection
============================================  ====================================================

A setpoint line is ``<t_ns> <l1> .. <l6> <v1> .. <v6>``: the time, six lengths (mm), six length
rates (mm/s).

Handshake
---------
``HELLO`` must be the first command of a connection: any other well-formed command before a
successful HELLO is answered ``ERR STATE`` (``STOP``, ``AUTH`` and ``BYE`` excepted; a malformed one
is ``ERR SYNTAX``). A HELLO with another protocol name, version or leg count is ``ERR SYNTAX``; its
text names what the controller speaks. HELLO may be repeated.

Owner and observers
-------------------
The first connection whose HELLO succeeds while no other owner connection is open owns the
controller; when the owner's connection closes (``BYE``, end of file, reset, or dropped by the
controller), ownership is free and the next successful HELLO, on any connection, takes it (so a
client can reconnect and resume). The other connections that said HELLO are observers: their HELLO
reply is ``OK <name> <capacity> <watchdog_ms> observer`` (one more word: the owner's reply is the
plain v1 one); ``STATUS``, ``PING``, ``STOP`` and ``BYE`` work for them, and ``CLEAR``, ``APPEND``
and ``START`` are answered ``ERR STATE another connection owns the controller`` (an observer's
``APPEND`` consumes its n lines and keeps none).

``STOP`` works on any connection, always: with or without HELLO or a token, owner or not, and
inside an open batch (below).

Authentication
--------------
A controller that listens on anything but loopback has a token (the simulator refuses to start
otherwise: ``--allow-remote`` and ``--token-file FILE`` or ``TRACKER_CONTROLLER_TOKEN``). With a
token, a connection authenticates by a fifth field of its HELLO, ``HELLO tracker 1 6 token=<token>``,
or by a line ``AUTH <token>`` (reply ``OK``) before HELLO. A HELLO on a connection that did not
authenticate is ``ERR STATE authentication required``; a wrong token (in HELLO or AUTH) is ``ERR
STATE authentication failed``, and after ``MAX_AUTH_FAILURES`` = 3 of them the controller closes
the connection after the reply. A malformed token field is ``ERR SYNTAX``. ``STOP`` needs no token.
A controller without a token accepts either form and ignores the token. No reply, log line or
report shows a token (an ``AUTH`` argument or a ``token=`` field is shown as ``<not shown>``).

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
ARMED/RUNNING->    ``STOPPED`` (fault WATCHDOG): no line from the owner connection for
                   watchdog_ms (any line of the owner counts, setpoint lines and STATUS
                   included; lines of other connections do not, and with no owner nothing does)
any->STOPPED       ``STOP`` from any connection (STOPPED and FAULT stay as they are, fault word
                   included: ``STOP`` is then a no-op ``OK``)
any->FAULT         the controller's own decision
not ARMED/RUNNING  ``CLEAR`` -> IDLE: the buffer is emptied, the fault is cleared to ``0``, the
  ->IDLE           ORDER reference is forgotten (CLEAR is how STOPPED and FAULT are acknowledged)
=================  ====================================================================

A closed connection (with or without ``BYE``) changes no state: a RUNNING controller keeps running
until its buffer is executed or the watchdog stops it. A controller may serve several connections;
they share one state and one buffer, which one of them owns.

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
* ``CLEAR``, ``APPEND``, ``START`` from a connection that is not the owner: ``STATE``;
* ``CLEAR`` while ARMED or RUNNING: ``STATE``;
* ``START t``: ``STATE`` unless IDLE or DONE with a non-empty buffer; ``LATE`` if t is before the
  controller's clock; ``ORDER`` if t is later than the first buffered setpoint;
* ``APPEND n`` whose own line is malformed (or n outside 1..MAX_BATCH) is answered ``ERR SYNTAX`` at
  once and consumes no further line (what follows is then read as commands, each answered
  ``ERR SYNTAX``). Once ``APPEND n`` parses, the controller consumes the next n lines as the batch,
  whatever they contain (a command among them is a malformed setpoint line; only ``STOP`` is
  special, below). A refusal that the APPEND line decides is answered at once, on its own line,
  before any line of the batch is read, and the n lines are then consumed and discarded unparsed
  and unstored (so a client that pipelined its batch stays in step; memory for a batch is bounded
  by the capacity):

  1. ``STATE``: no HELLO on this connection, another connection owns the controller, or the
     controller is STOPPED or FAULT (CLEAR first);
  2. ``FULL``: level + n > buffer_capacity (the level when the APPEND line arrives).

  Otherwise the batch is answered once, after the n-th line: ``OK <level>`` with the level after the
  batch, or one error, and then nothing of the batch is kept. The error is the first that applies
  of:

  1. ``STATE``: the controller became STOPPED or FAULT during the batch (a STOP, the watchdog);
  2. the first offending line, by position; for one line in the order ``SYNTAX`` (malformed),
     ``ORDER`` (its time is not later than the previous setpoint of the batch, or for the first one
     than the last setpoint accepted since the buffer was last emptied by CLEAR, STOP, the watchdog
     or a FAULT; DONE keeps the reference), ``LATE`` (its time is before the controller's clock
     when the n-th line arrives), ``LIMIT`` (a length outside the controller's stroke; velocities
     are not checked, the actuators saturate at their own rates).

  A line that is exactly ``STOP`` among the n lines ends the batch there: nothing of it is kept; a
  batch being received is answered ``ERR STATE batch aborted by STOP`` (a discarded one was already
  answered), then the STOP is answered ``OK`` and executed (two commands, two replies, in order),
  and the lines after it are read as commands again. A connection that closes in the middle of a
  batch loses that batch (nothing of it is kept).
* ``STOP``: never refused; ``STATUS``, ``PING``, ``BYE``: never refused after HELLO.

Bounds
------
A controller may bound what a connection can take from it; the simulator's bounds, and its answers:
at most ``--max-connections`` (default 16) connections: one more is answered ``ERR STATE too many
connections`` and closed (unless the oldest connection that has not said HELLO for a second is
closed, with that line, to make room); a connection that has not said a successful HELLO within
10 s is closed (``ERR STATE no HELLO within 10 s``); a connection whose unsent replies pass 64 KiB
(a client that does not read them) is closed. Running out of file descriptors on accept is
survived: the listener stays open.

Errors raised here
------------------
:class:`ControllerError` (root, a :class:`~tracker.exceptions.TrackerError`) carries ``code``;
:class:`ProtocolError` is a line that breaks the grammar (``SYNTAX``) or a rule (the other codes);
:class:`RejectedError` is an ``ERR`` reply received (or an observer's reply to HELLO);
:class:`ConnectionLost` and :class:`ReplyTimeout` are transport failures (raised by the client,
defined here so that one module names every error of the link).
"""

from tracker.live.protocol.addresses import format_address, is_loopback, parse_address
from tracker.live.protocol.errors import (
    ConnectionLost,
    ControllerError,
    ProtocolError,
    RejectedError,
    ReplyTimeout,
    SetpointsError,
)
from tracker.live.protocol.grammar import (
    AUTH,
    COMMANDS,
    DEFAULT_PORT,
    ERROR_CODES,
    FAULT_LIMIT,
    FAULT_WATCHDOG,
    LEGS,
    LENGTH_DECIMALS,
    MAX_ABS_VALUE,
    MAX_BATCH,
    MAX_LINE_BYTES,
    MAX_TIME_NS,
    NO_FAULT,
    OBSERVER,
    PROTOCOL_NAME,
    STATES,
    TOKEN_FIELD,
    VELOCITY_DECIMALS,
    VERSION,
    Command,
    decode_line,
    format_auth,
    format_command,
    format_hello,
    is_stop,
    parse_command,
)
from tracker.live.protocol.replies import (
    OWNED_TEXT,
    HelloReply,
    Status,
    format_error,
    format_hello_reply,
    format_level_reply,
    format_ok,
    format_pong,
    format_status,
    parse_error,
    parse_hello_reply,
    parse_hello_reply_role,
    parse_level_reply,
    parse_ok,
    parse_pong,
    parse_status,
)
from tracker.live.protocol.setpoints import (
    Setpoints,
    format_setpoint,
    format_setpoint_lines,
    parse_setpoint,
    parse_setpoint_lines,
)
from tracker.live.protocol.tokens import (
    MAX_AUTH_FAILURES,
    TOKEN_ENV,
    is_token,
    load_token,
    parse_token,
    tokens_equal,
)

__all__ = [
    "AUTH", "COMMANDS", "DEFAULT_PORT", "ERROR_CODES", "FAULT_LIMIT", "FAULT_WATCHDOG", "LEGS", "LENGTH_DECIMALS",
    "MAX_ABS_VALUE", "MAX_AUTH_FAILURES", "MAX_BATCH", "MAX_LINE_BYTES", "MAX_TIME_NS", "NO_FAULT", "OBSERVER",
    "OWNED_TEXT", "PROTOCOL_NAME", "STATES", "TOKEN_ENV", "TOKEN_FIELD", "VELOCITY_DECIMALS", "VERSION",
    "Command", "ConnectionLost", "ControllerError", "HelloReply", "ProtocolError", "RejectedError", "ReplyTimeout",
    "Setpoints", "SetpointsError", "Status",
    "decode_line", "format_address", "format_auth", "format_command", "format_error", "format_hello",
    "format_hello_reply", "format_level_reply", "format_ok", "format_pong", "format_setpoint",
    "format_setpoint_lines", "format_status", "is_loopback", "is_stop", "is_token", "load_token",
    "parse_address", "parse_command", "parse_error", "parse_hello_reply", "parse_hello_reply_role",
    "parse_level_reply", "parse_ok", "parse_pong", "parse_setpoint", "parse_setpoint_lines", "parse_status",
    "parse_token", "tokens_equal",
]
