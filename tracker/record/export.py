"""Exports of a recorded plan for real controllers: setpoint CSV, PVT tables, platform poses.

Every export is a CSV file that starts with ``#`` comment lines saying what it holds (the time origin of
``t_s``, the units, which leg is which joint, the frames and the rotation order), then one header row and
one row per point. ``--rate`` resamples any of them (see :func:`resample_trajectory`).

- **Setpoints** (``--csv``): ``utc``, ``t_s``, ``phase``, ``length_mm_1..6``, ``velocity_mm_s_1..6``,
  ``acceleration_mm_s2_1..6``, ``flags_1..6``, ``pose_flags``, ``within_limits`` (1 when every leg and the
  pose are within the limits).
- **PVT** (``--pvt``): position-velocity-time points per leg, the format motion controllers execute with a
  cubic between consecutive points (Newport XPS PVT, PI's trajectory tables): ``t_s``, ``dt_s`` (from the
  previous point), ``position_mm_1``, ``velocity_mm_s_1``, ... ``position_mm_6``, ``velocity_mm_s_6``.
  :func:`pvt_error_mm` says how far the cubic through the exported points is from the recorded lengths.
- **Poses** (``--poses``): the platform pose per sample for controllers that do their own inverse
  kinematics (commercial hexapod controllers take poses, not leg lengths): ``x_mm``, ``y_mm``, ``z_mm``
  (the platform centre in the base frame) and ``u_deg``, ``v_deg``, ``w_deg`` with the platform-to-base
  rotation ``R = Rz(w) Ry(v) Rx(u)``: rotations about the base frame's fixed X, then Y, then Z axes (PI's
  U, V, W convention), the same as intrinsic Z, Y', X''.
"""

import csv
import json

import numpy as np

from tracker.files import output_file
from tracker.hexapod.attitude import rotation_matrix
from tracker.linalg import hermite, knot_derivatives, rot_z
from tracker.record.csvtext import fixed_column, string_column, utc_column, write_rows
from tracker.timeutil import iso_ns

LEGS = range(1, 7)


def resample_trajectory(trajectory, rate_hz=None):
    """Return the columns of a recorded trajectory, resampled on a ``1 / rate`` grid from the first sample.

    Lengths are cubic Hermite with the recorded velocities as derivatives, velocities with the recorded
    accelerations, accelerations and angles with finite-difference derivatives; flags, phase and
    ``within_limits`` are those of the last recorded sample at or before each time (zero-order hold).
    ``rate_hz=None`` returns the recorded samples. Returns a dict of arrays, time on axis 0.
    """
    t = trajectory
    columns = {"time_ns": t.time_ns, "length_mm": t.length_mm, "velocity_mm_s": t.velocity_mm_s,
               "acceleration_mm_s2": t.acceleration_mm_s2, "flags": t.flags, "pose_flags": t.pose_flags,
               "within_limits": t.within_limits, "alpha_rad": t.alpha_rad, "beta_rad": t.beta_rad,
               "yaw_rad": t.yaw_rad, "phase": _phase(t)}
    if rate_hz is None:
        return columns
    seconds = (t.time_ns - t.time_ns[0]) / 1e9
    count = int(np.floor(seconds[-1] * rate_hz + 1e-9)) + 1
    offset_ns = np.rint(np.arange(count) * (1e9 / rate_hz)).astype(np.int64)
    new = offset_ns / 1e9
    hold = np.clip(np.searchsorted(t.time_ns, t.time_ns[0] + offset_ns, side="right") - 1, 0, len(seconds) - 1)

    def smooth(values):
        return hermite(seconds, values, _derivative(seconds, values), new)

    out = {"time_ns": t.time_ns[0] + offset_ns,
           "length_mm": hermite(seconds, t.length_mm, t.velocity_mm_s, new),
           "velocity_mm_s": hermite(seconds, t.velocity_mm_s, t.acceleration_mm_s2, new),
           "acceleration_mm_s2": smooth(t.acceleration_mm_s2)}
    for name in ("alpha_rad", "beta_rad", "yaw_rad"):
        out[name] = smooth(columns[name])
    for name in ("flags", "pose_flags", "within_limits", "phase"):
        out[name] = np.asarray(columns[name])[hold]
    return out


def _derivative(seconds, values):
    step = np.diff(seconds)
    if len(seconds) >= 3 and np.allclose(step, step[0], rtol=1e-6):
        return knot_derivatives(step[0], values)
    return np.gradient(values, seconds, axis=0, edge_order=1)


def _phase(trajectory):
    phase = getattr(trajectory, "phase", None)
    return np.asarray(phase) if phase is not None else np.full(len(trajectory.time_ns), "track")


def _comments(trajectory, what, columns):
    """The ``#`` lines every export starts with."""
    t0 = int(trajectory.time_ns[0])
    lines = [f"tracker export: {what}",
             f"t_s: seconds since {iso_ns(t0)} (UTC, the first sample); utc: ISO 8601 UTC, nanoseconds",
             f"columns: {', '.join(columns)}"]
    joints = _joints(trajectory)
    if joints is not None:
        base, platform = joints
        lines.append("legs (1..6): base joint b_i and platform joint p'_i in metres, base frame and platform frame "
                     "(paper eqs. 2 and 4):")
        for leg, (b, p) in enumerate(zip(base, platform), start=1):
            lines.append(f"  leg {leg}: b = ({b[0]:.6f}, {b[1]:.6f}, {b[2]:.6f}), p' = ({p[0]:.6f}, {p[1]:.6f}, "
                         f"{p[2]:.6f})")
    return [f"# {line}" for line in lines]


def recorded_geometry(trajectory):
    """The :class:`~tracker.hexapod.geometry.PlatformGeometry` a recording was planned for (its metadata), or None."""
    from tracker.hexapod.geometry import PlatformGeometry

    try:
        platform = json.loads(trajectory.metadata["inputs"]["platform"])
        return PlatformGeometry(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in platform.items()})
    except (KeyError, TypeError, ValueError, AttributeError, RecursionError):  # a file of another writer, or forged
        return None


def _joints(trajectory):
    """The base and platform joints ``(6, 3)`` from the recording's platform metadata, or None."""
    geometry = recorded_geometry(trajectory)
    if geometry is None:
        return None
    return geometry.base_joints_m(), geometry.platform_joints_m()


def _write(path, comments, header, count, make_columns, inputs):
    """Write the ``#`` comments, the header and ``count`` rows (:func:`tracker.record.csvtext.write_rows`)."""
    with output_file(path, text=True, inputs=inputs) as f:
        for line in comments:
            f.write(line + "\n")
        f.write(",".join(header) + "\n")
        write_rows(f, count, make_columns)


def _seconds(nanoseconds):
    """Seconds of integer nanoseconds to 9 decimals, exact (what ``f"{ns / 1e9:.9f}"`` writes below ~1e6 s)."""
    return fixed_column(np.asarray(nanoseconds, dtype=np.int64), 9, scaled=True)


SETPOINT_COLUMNS = (["utc", "t_s", "phase"] + [f"length_mm_{i}" for i in LEGS] + [f"velocity_mm_s_{i}" for i in LEGS]
                    + [f"acceleration_mm_s2_{i}" for i in LEGS] + [f"flags_{i}" for i in LEGS]
                    + ["pose_flags", "within_limits"])


def write_setpoints(trajectory, path, rate_hz=None, inputs=()):
    """Write the setpoint CSV (see the module docstring); return the number of rows."""
    c = resample_trajectory(trajectory, rate_hz)
    time_ns = c["time_ns"]
    within = np.asarray(c["within_limits"]).all(axis=1)

    def columns(rows):
        return [utc_column(time_ns[rows]), _seconds(time_ns[rows] - time_ns[0]),
                string_column(np.asarray(c["phase"][rows]).astype(str)), fixed_column(c["length_mm"][rows], 4),
                fixed_column(c["velocity_mm_s"][rows], 4), fixed_column(c["acceleration_mm_s2"][rows], 3),
                fixed_column(np.asarray(c["flags"][rows]).astype(np.int64), 0),
                fixed_column(np.asarray(c["pose_flags"][rows]).astype(np.int64), 0),
                fixed_column(within[rows].astype(np.int64), 0)]

    comments = _comments(trajectory, "setpoints, one row per sample", SETPOINT_COLUMNS) + [
        "# units: mm, mm/s, mm/s^2; flags (per leg): 1 stroke, 2 speed, 4 acceleration, 128 base joint cone, "
        "256 platform joint cone, 512 collision with another leg, 1024 platform joint below the base clearance; "
        "pose_flags: 8 tilt, 16 near-singular, 32 pointing budget, 64 Sun (warning)"]
    _write(path, comments, SETPOINT_COLUMNS, len(time_ns), columns, inputs)
    return len(time_ns)


PVT_COLUMNS = ["t_s", "dt_s"] + [f"{name}_{i}" for i in LEGS for name in ("position_mm", "velocity_mm_s")]


def write_pvt(trajectory, path, rate_hz=None, inputs=()):
    """Write the PVT table (see the module docstring); return ``(rows, max error in mm)`` of :func:`pvt_error_mm`."""
    c = resample_trajectory(trajectory, rate_hz)
    time_ns = np.asarray(c["time_ns"], dtype=np.int64)
    seconds = (time_ns - time_ns[0]) / 1e9
    position, velocity = np.round(c["length_mm"], 4), np.round(c["velocity_mm_s"], 4)
    step_ns = np.concatenate([[0], np.diff(time_ns)])

    def columns(rows):
        pairs = np.stack([position[rows], velocity[rows]], axis=-1).reshape(-1, 12)  # leg by leg
        return [_seconds(time_ns[rows] - time_ns[0]), _seconds(step_ns[rows]), fixed_column(pairs, 4)]

    error = pvt_error_mm(trajectory, seconds, position, velocity)
    comments = _comments(trajectory, "position-velocity-time points per leg; between consecutive points the "
                                     "controller runs the cubic that meets both positions and velocities",
                         PVT_COLUMNS) + [
        f"# units: s, mm, mm/s; the cubic through these points is within {error:.4f} mm of the recorded lengths "
        "at the recorded samples"]
    _write(path, comments, PVT_COLUMNS, len(time_ns), columns, inputs)
    return len(time_ns), error


def pvt_error_mm(trajectory, knot_s, position_mm, velocity_mm_s):
    """Return the largest distance (mm) between the cubic through PVT points and the recorded lengths.

    The cubic between two points is the Hermite cubic of their positions and velocities, as a controller
    executes it; it is evaluated at every recorded sample within the points' span.
    """
    recorded_s = (trajectory.time_ns - trajectory.time_ns[0]) / 1e9
    inside = recorded_s <= knot_s[-1] + 1e-9
    if len(knot_s) < 2:
        return 0.0
    replay = hermite(knot_s, position_mm, velocity_mm_s, recorded_s[inside])
    return float(np.max(np.abs(replay - trajectory.length_mm[inside])))


POSE_COLUMNS = ["utc", "t_s", "phase", "x_mm", "y_mm", "z_mm", "u_deg", "v_deg", "w_deg"]


def uvw_from_rotation(rotation):
    """Return ``(u, v, w)`` radians, each ``(N,)``, with ``R = Rz(w) Ry(v) Rx(u)`` (see the module docstring).

    ``v`` in [-pi/2, pi/2]; the platform of a hexapod never tilts 90 deg, so the gimbal lock at
    ``|v| = pi/2`` is never met.

    >>> from tracker.linalg import rot_x
    >>> [round(float(a), 12) + 0.0 for a in np.concatenate(uvw_from_rotation(rot_x(np.array([0.3]))))]
    [0.3, 0.0, 0.0]
    """
    r = np.asarray(rotation, dtype=float)
    v = np.arcsin(np.clip(-r[..., 2, 0], -1.0, 1.0))
    u = np.arctan2(r[..., 2, 1], r[..., 2, 2])
    w = np.arctan2(r[..., 1, 0], r[..., 0, 0])
    return u, v, w


def platform_rotation(alpha_rad, beta_rad, yaw_rad):
    """Return Q ``(N, 3, 3)`` of recorded angles: the zero-torsion tilt (alpha, beta) then the yaw about the
    platform's own axis (``Q = Q_tilt Rz(yaw)``, :mod:`tracker.hexapod.attitude`)."""
    return rotation_matrix(alpha_rad, beta_rad, "tilt") @ rot_z(np.asarray(yaw_rad, dtype=float))


def write_poses(trajectory, path, rate_hz=None, inputs=()):
    """Write the pose CSV (see the module docstring); return the number of rows."""
    c = resample_trajectory(trajectory, rate_hz)
    time_ns = c["time_ns"]
    geometry = recorded_geometry(trajectory)
    if geometry is None:
        from tracker.exceptions import RecordingError

        raise RecordingError("the recording does not say its platform geometry (metadata inputs.platform): no poses")
    position_mm = np.asarray(geometry.home_position_m, dtype=float) * 1e3
    u, v, w = uvw_from_rotation(platform_rotation(c["alpha_rad"], c["beta_rad"], c["yaw_rad"]))
    angles_deg = np.degrees(np.stack([u, v, w], -1))

    def columns(rows):
        count = len(time_ns[rows])
        return [utc_column(time_ns[rows]), _seconds(time_ns[rows] - time_ns[0]),
                string_column(np.asarray(c["phase"][rows]).astype(str)),
                fixed_column(np.broadcast_to(position_mm, (count, 3)), 6), fixed_column(angles_deg[rows], 9)]

    comments = _comments(trajectory, "platform poses, one row per sample", POSE_COLUMNS) + [
        "# x, y, z: the platform centre in the base frame (mm); u, v, w (deg): platform -> base rotation "
        "R = Rz(w) Ry(v) Rx(u), rotations about the base frame's fixed X, then Y, then Z axes",
        f"# base frame: origin at the base centre, z along the base normal; convention of the plan: "
        f"{trajectory.convention}"]
    _write(path, comments, POSE_COLUMNS, len(time_ns), columns, inputs)
    return len(time_ns)


def read_export(path):
    """Return ``(comments, header, rows)`` of an export: a reader for tests and for controller code."""
    comments, rows = [], []
    with open(path, newline="", encoding="utf-8") as f:
        for line in f:
            if line.startswith("#"):
                comments.append(line[1:].strip())
                continue
            rows = list(csv.reader([line] + f.readlines()))
            break
    return comments, rows[0], rows[1:]
