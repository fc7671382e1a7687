"""The faults the controller simulator can inject (``tracker controller-sim --fault``): their spellings.

Faults (``--fault``, repeatable; N and K count from 1 over the simulator's life, setpoint lines
counted whether they are kept or not):

=====================  ==========================================================================
``drop-after=N[:MS]``  once N setpoint lines were received: the line is processed (a batch it
                       completes is kept, but its reply is not sent) and that connection is closed;
                       with ``:MS`` no new connection is accepted for MS ms (they queue in the
                       kernel's backlog, so a client's connect succeeds and its HELLO waits)
``refuse-batch=K[:C]``  the K-th APPEND is answered ``ERR C`` (default ``LIMIT``) after its n-th line and
                       dropped, whatever its lines (only a refusal decided at the APPEND line, STATE or
                       FULL, or a STATE refusal at its end comes first)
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

from tracker.exceptions import ConfigError
from tracker.live.protocol import ERROR_CODES

FAULT_KINDS = ("drop-after", "refuse-batch", "stall-after", "vanish-after", "limit-after")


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
