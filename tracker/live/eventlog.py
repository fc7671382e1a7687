"""A bounded event log: a peer that makes a controller log on every line cannot fill a disk or a terminal."""

import re
import time

EVENTS_PER_S = 50
_TRANSITION = re.compile(r"[A-Z]+ -> [A-Z]+")


class BoundedLog:
    """A log of event lines to ``sink``, bounded: at most ``EVENTS_PER_S`` a second (state transitions
    always pass), the others counted and reported in one line; ``token`` is never written."""

    def __init__(self, sink, token=None, prefix="controller-sim: "):
        self.sink = sink
        self.prefix = prefix
        self.token = token
        self.window_start = time.monotonic()
        self.shown = 0
        self.suppressed = 0

    def __call__(self, text):
        if self.token is not None:
            text = text.replace(self.token, "<not shown>")
        self.tick()
        if self.shown < EVENTS_PER_S or _TRANSITION.match(text):
            self.shown += 1
            self.sink(text)
        else:
            self.suppressed += 1

    def tick(self):
        """Start a new one-second window when the current one is over, reporting what it did not show."""
        now = time.monotonic()
        if now - self.window_start < 1.0:
            return
        if self.suppressed:
            self.sink(f"{self.prefix}{self.suppressed} more event lines in {now - self.window_start:.1f} s "
                      f"not shown (at most {EVENTS_PER_S} a second)")
        self.window_start, self.shown, self.suppressed = now, 0, 0
