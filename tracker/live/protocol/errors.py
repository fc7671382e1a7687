"""Every error of the link to a controller: one root, typed by what went wrong (see :mod:`tracker.live.protocol`)."""

from tracker.exceptions import TrackerError


class ControllerError(TrackerError):
    """Something went wrong on the link to a controller; the message is one line.

    ``code`` is one of :data:`~tracker.live.protocol.ERROR_CODES` when the protocol names the problem,
    else None.
    """

    def __init__(self, message, code=None):
        super().__init__(message)
        self.code = code


class ProtocolError(ControllerError):
    """A line breaks the grammar (code ``SYNTAX``) or one of the protocol's rules (the other codes)."""

    def __init__(self, message, code="SYNTAX"):
        super().__init__(message, code)


class RejectedError(ControllerError):
    """The controller answered ``ERR <code> <text>`` (or, to HELLO, that another connection owns it)."""

    def __init__(self, code, text, message=None):
        super().__init__(message or f"ERR {code} {text}".rstrip(), code)
        self.text = text


class ConnectionLost(ControllerError):
    """The connection to the controller closed or broke."""


class ReplyTimeout(ControllerError):
    """The controller did not accept a connection, take a line, or reply in time."""


class SetpointsError(TrackerError):
    """Arrays that cannot be a setpoint sequence (shape, order, non-finite values)."""
