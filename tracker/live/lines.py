"""Lines out of a connection's input buffer, with a bound on their length: the one splitter of the line
protocols' servers (the controller simulator, :mod:`tracker.live.sim`; the corrections link,
:mod:`tracker.live.corrections`).

A line longer than the bound is never kept whole: once the buffer holds ``limit`` bytes without a newline it
is emptied and the connection is *discarding* up to the next newline, and that line is given as ``None``
(the server answers it with one error), so a peer that sends megabytes without a newline costs ``limit``
bytes of memory.
"""


NO_LINE = False  # no complete line in the buffer yet


class LineBuffer:
    """A connection's unread bytes (``inbox``) and whether it is inside an overlong line (``discarding``)."""

    def __init__(self):
        self.inbox = bytearray()
        self.discarding = False

    def next_line(self, limit):
        """Take the next complete line out of the buffer: bytes with its ``\\n``, ``None`` for one longer than
        ``limit`` bytes, or :data:`NO_LINE` when no complete line is left (the rest stays for the next read).

        >>> buffer = LineBuffer()
        >>> buffer.inbox += b"PING\\n" + b"x" * 20 + b"\\nSTA"
        >>> [buffer.next_line(8) for _ in range(3)], bytes(buffer.inbox)
        ([b'PING\\n', None, False], b'STA')
        """
        newline = self.inbox.find(b"\n")
        if newline < 0:
            if len(self.inbox) >= limit:  # read on to its end, then one answer for it
                self.discarding = True
                self.inbox.clear()
            return NO_LINE
        raw = bytes(self.inbox[:newline + 1])
        del self.inbox[:newline + 1]
        if self.discarding:
            self.discarding = False
            return None
        return None if len(raw) > limit else raw
