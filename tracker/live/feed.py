"""Setpoints a run streams while they may still change: what the controller has been sent is fixed, the rest not.

The streaming client (:mod:`tracker.live.stream`) takes lines from a :class:`SetpointFeed` batch after
batch; taking them *freezes* them (:attr:`SetpointFeed.frozen`). A closed loop
(:mod:`tracker.live.loop`) may :meth:`~SetpointFeed.revise` any setpoint beyond the frozen ones, and
nothing else: a revision that would reach a frozen setpoint is refused as a whole, so what a controller
holds is always what was sent. The times never change (the run's grid): only lengths and velocities.

Readers (the run's :class:`~tracker.live.session.Recorder`) read ``time_ns``, ``length_mm`` and
``velocity_mm_s`` like a :class:`~tracker.live.protocol.Setpoints`'; the values of a frozen setpoint are
final, so reading them needs no lock.
"""

import threading

import numpy as np

from tracker.live.protocol import MAX_ABS_VALUE, Setpoints, format_setpoint_lines


class SetpointFeed:
    """A :class:`~tracker.live.protocol.Setpoints` whose setpoints not yet sent may be revised (module docstring)."""

    def __init__(self, setpoints):
        if not isinstance(setpoints, Setpoints):
            setpoints = Setpoints(*setpoints)
        self.time_ns = setpoints.time_ns  # read-only, never revised
        self.length_mm = np.array(setpoints.length_mm)
        self.velocity_mm_s = np.array(setpoints.velocity_mm_s)
        self.frozen = 0  # setpoints [0, frozen) have been taken for sending
        self.revisions = 0
        self.revision = np.zeros(len(self.time_ns), dtype=np.int64)  # which revision made each setpoint (0: the plan)
        self._lock = threading.Lock()

    def __len__(self):
        return len(self.time_ns)

    def lines(self, start, stop):
        """Return the setpoint lines ``start:stop`` and freeze them (and everything before them)."""
        with self._lock:
            self.frozen = max(self.frozen, int(stop))
            return format_setpoint_lines(self, start, stop)

    def revise(self, start, length_mm, velocity_mm_s):
        """Replace setpoints ``start .. start + n - 1`` (``(n, 6)`` each); return the revision's number, or None
        (nothing changed) when ``start`` is frozen already. ValueError for values the protocol cannot carry."""
        length_mm = np.asarray(length_mm, dtype=np.float64)
        velocity_mm_s = np.asarray(velocity_mm_s, dtype=np.float64)
        stop = int(start) + len(length_mm)
        if length_mm.shape != velocity_mm_s.shape or length_mm.shape[1:] != (6,) or stop > len(self.time_ns):
            raise ValueError(f"revise: shapes {length_mm.shape} and {velocity_mm_s.shape} at {start} do not fit "
                             f"{len(self.time_ns)} setpoints")
        if not (np.all(np.abs(length_mm) <= MAX_ABS_VALUE) and np.all(np.abs(velocity_mm_s) <= MAX_ABS_VALUE)):
            raise ValueError("revise: a value the protocol cannot carry (not finite, or beyond its range)")
        with self._lock:
            if int(start) < self.frozen:
                return None
            self.length_mm[start:stop] = length_mm
            self.velocity_mm_s[start:stop] = velocity_mm_s
            self.revisions += 1
            self.revision[start:stop] = self.revisions
            return self.revisions
