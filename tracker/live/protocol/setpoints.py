"""Setpoint sequences and their lines ``<t_ns> <l1> .. <l6> <v1> .. <v6>`` (lengths in mm, rates in mm/s)."""

from dataclasses import dataclass
import re

import numpy as np

from tracker.live.protocol.errors import ProtocolError, SetpointsError
from tracker.live.protocol.grammar import (
    LEGS,
    LENGTH_DECIMALS,
    MAX_ABS_VALUE,
    MAX_TIME_NS,
    NUMBER,
    TIME,
    VELOCITY_DECIMALS,
    shown,
)

_SETPOINT = re.compile(f"({TIME})" + f" ({NUMBER})" * (2 * LEGS))
_SETPOINT_TEMPLATE = " ".join([f"%.{LENGTH_DECIMALS}f"] * LEGS + [f"%.{VELOCITY_DECIMALS}f"] * LEGS)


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
        raise ProtocolError(f"not a setpoint line ({2 * LEGS + 1} fields: t_ns l1..l6 v1..v6): {shown(line)}")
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
