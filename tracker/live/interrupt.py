"""SIGINT and SIGTERM as a stop request to a live run: :func:`stop_on_signals` yields an :class:`Interrupt`.

The handler only sets the interrupt's event: :func:`tracker.live.stream.stream` then sends STOP and
BYE itself, and the caller finalises its recording before exiting with
``interrupt.exit_status(result)`` (130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP).
"""

from contextlib import contextmanager
import signal
import threading

from tracker.files import ENDING_SIGNALS


class Interrupt:
    """What :func:`stop_on_signals` yields: the ``event`` to pass as ``stop_event``, and the ``signum`` that set it."""

    def __init__(self):
        self.event = threading.Event()
        self.signum = None

    def exit_status(self, result):
        """Return the exit status for ``result``: 128 + the signal if interrupted (130 SIGINT, 143 SIGTERM)."""
        if result.reason == "interrupted" and self.signum is not None:
            return 128 + self.signum
        return result.exit_status


@contextmanager
def stop_on_signals(signals=ENDING_SIGNALS):
    """Yield an :class:`Interrupt` whose event SIGINT, SIGTERM or SIGHUP sets (from the main thread; handlers
    restored after): a terminal that goes away (an ssh session dropped) stops the run as Ctrl-C does.

    The handler only sets the event: the stream then sends STOP and BYE itself, and the caller
    finalises its recording before exiting with ``interrupt.exit_status(result)``.
    """
    interrupt = Interrupt()

    def handler(signum, frame):
        interrupt.signum = interrupt.signum or signum  # the first signal decides the exit status
        interrupt.event.set()

    previous = {signum: signal.signal(signum, handler) for signum in signals}
    try:
        yield interrupt
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)
