"""The trajectory digest of a recording: SHA-256 over what a reader decodes of ``/hexapod/legs``.

Every recording carries it (the ``tracker`` metadata record, :data:`DIGEST_KEY`), so that a replay
can say whether the trajectory is the one the plan wrote. It is defined over the decoded numbers, not
the bytes of the messages, so that it survives a change of message encoding: per message in log-time
order, 13 little-endian int64 -- the log time in ns, then each leg's ``length_mm`` and
``velocity_mm_s`` times ``10**4`` rounded to the nearest integer (the fixed-decimal layout's scaled
integers, :data:`tracker.record.messages.LEGS`: 4 decimals each) -- after the line
:data:`PREFIX`. The writer hashes the same scaled integers it writes; a reader gets each value back as
the double nearest to ``k / 10**4``, whose product with ``10**4`` rounds back to ``k`` exactly (both
well below 2**52), so writer and reader agree bit for bit.

A digest detects corruption and naive edits, not a deliberate forger who rewrites the metadata too:
it is not a signature.

>>> trajectory_digest(np.array([0, 20_000_000]), np.full((2, 6), 1000.0), np.zeros((2, 6)))[:16]
'6f91b1060768e8f2'
"""

import hashlib

import numpy as np

DIGEST_KEY = "trajectory_sha256"
DEFINITION_KEY = "trajectory_digest"
PREFIX = b"tracker trajectory digest v1: log_time_ns, round(length_mm * 1e4) x 6, round(velocity_mm_s * 1e4) x 6\n"
DEFINITION = ("SHA-256 of the line '" + PREFIX.decode().strip() + "' and a newline, then per /hexapod/legs message in "
              "log-time order 13 little-endian int64: log_time_ns, round(length_mm_i * 1e4), round(velocity_mm_s_i "
              "* 1e4), legs 1..6")
LENGTH_DECIMALS = VELOCITY_DECIMALS = 4  # those of /hexapod/legs (tracker.record.messages.LEGS)
ROWS = 65536  # messages hashed at a time: the (n, 13) int64 block stays ~7 MB


def trajectory_digest(time_ns, length_mm, velocity_mm_s, unit_mm=None):
    """Return the hex SHA-256 of a trajectory: times ``(N,)`` int64 ns, lengths and velocities ``(N, 6)`` in mm and
    mm/s (the values as written, or as decoded; see the module docstring). ``unit_mm``: the lengths and
    velocities are in a unit of that many mm (1e3: m and m/s), converted a block at a time as the writer
    converts them (``length_m * 1e3``: the same doubles), with no converted copy of the whole trajectory."""
    time_ns = np.asarray(time_ns, dtype=np.int64)
    length_mm = np.asarray(length_mm, dtype=np.float64)
    velocity_mm_s = np.asarray(velocity_mm_s, dtype=np.float64)
    digest = hashlib.sha256(PREFIX)
    for start in range(0, len(time_ns), ROWS):
        part = slice(start, start + ROWS)
        length, velocity = length_mm[part], velocity_mm_s[part]
        if unit_mm is not None:
            length, velocity = length * unit_mm, velocity * unit_mm
        block = np.empty((len(time_ns[part]), 13), dtype="<i8")
        block[:, 0] = time_ns[part]
        block[:, 1:7] = np.rint(length * 10.0**LENGTH_DECIMALS)
        block[:, 7:13] = np.rint(velocity * 10.0**VELOCITY_DECIMALS)
        digest.update(block.tobytes())
    return digest.hexdigest()
