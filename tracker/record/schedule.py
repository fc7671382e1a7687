"""A calibration schedule as a recording ``tracker track --replay`` executes.

The platform starts at home (the ``park`` phase), and for each scheduled pose slews to it along the straight
path between the poses (:func:`tracker.calibrate.observe.geodesic`: the centre on the segment, the rotation on
the shortest turn) with a rest-to-rest quintic (``approach``), waits and holds it for the dwell (``track``:
the measurement), and after the last returns home the same way (``return``), sampled at ``rate_hz`` on a grid
from the start. Each slew starts and ends on the grid and lasts so that the cubic Hermite through its samples,
what the controller executes (:mod:`tracker.plan.recheck`), keeps every leg within 90 % of its speed and
acceleration limits (:func:`slew_steps`): the quintic itself, between the samples, is not what moves the legs.
The setpoints are re-checked as ``tracker track --replay`` re-checks them before anything is written.

``/hexapod/legs`` and ``/platform/angles`` have the layouts of a plan's (:mod:`tracker.record.channels`): the
leg lengths are the inverse kinematics of the configured platform, their rates and accelerations by the chain
rule (``l(t) = L(s(t))``: ``L'(s) = J (dr, Q(s) phi)`` exactly, ``L''`` by central differences in ``s``), the
envelopes the ``[error_budget]``'s first-order worst case (:func:`tracker.hexapod.envelopes.envelope_worst_m`;
the orientation errors as errors of the boresight's tilt direction and tilt, at the pose's yaw), the flags
every mechanical limit (stroke, speed, acceleration, joint cones, collisions, clearance, conditioning). The
tilt limit and the pointing budget, which are the beam's, and the Sun (a star schedule is in the dark, a
laser-tracker one indoors) are not checked. The angles are those of the tilt convention with the yaw about the
platform's axis (``Q = Q_tilt(alpha, beta) Rz(yaw)``), as ``tracker export --poses`` reads them.
"""

from dataclasses import dataclass
import json
import math

import numpy as np

from tracker import __version__
from tracker.files import output_file


@dataclass(frozen=True)
class Schedule:
    """Poses to hold, each from its time for ``dwell_s``: ``(N,)`` times (UTC ns), legs, centres, rotations."""

    kind: str
    time_ns: np.ndarray
    lengths_m: np.ndarray
    position_m: np.ndarray
    rotation: np.ndarray
    dwell_s: float


def _rotation_vector(turn):
    """The rotation vector ``phi`` of a rotation matrix: ``exp([phi]x) = turn``."""
    angle = np.arccos(np.clip((np.trace(turn) - 1.0) / 2.0, -1.0, 1.0))
    axis = np.array([turn[2, 1] - turn[1, 2], turn[0, 2] - turn[2, 0], turn[1, 0] - turn[0, 1]])
    return axis * (0.5 if angle < 1e-9 else angle / (2.0 * np.sin(angle)))


def _path_rate(geometry, ends_r, ends_q, s):
    """``L'(s)`` ``(M, 6)``: the legs' derivative along the geodesic at ``s`` ``(M,)``, ``J (dr, Q(s) phi)``."""
    from tracker.calibrate.observe import geodesic
    from tracker.hexapod.kinematics import jacobian

    r, q = geodesic(ends_r, ends_q, s)
    phi = _rotation_vector(ends_q[0].T @ ends_q[1])
    twist = np.concatenate([np.broadcast_to(ends_r[1] - ends_r[0], (len(s), 3)), q @ phi], axis=1)
    return np.einsum("nij,nj->ni", jacobian(r, q, geometry), twist), r, q


SHARE = 0.9  # of the speed and acceleration limits a slew may use: the rest is the re-check's and the controller's


def _slew_samples(geometry, ends_r, ends_q, tau, duration_s):
    """Return ``(position (M, 3), rotation (M, 3, 3), velocity (M, 6), acceleration (M, 6))`` of the quintic slew
    of ``duration_s`` between two poses at ``tau`` ``(M,)`` in [0, 1]: ``l' s'`` and ``l'' s'^2 + l' s''``."""
    from tracker.calibrate.observe import quintic

    s, ds, dds = quintic(tau)
    first, position, rotation = _path_rate(geometry, ends_r, ends_q, s)
    h = 1e-4
    second = (_path_rate(geometry, ends_r, ends_q, s + h)[0] - _path_rate(geometry, ends_r, ends_q, s - h)[0]) / (
        2.0 * h)
    velocity = first * (ds / duration_s)[:, None]
    acceleration = second * (ds / duration_s)[:, None] ** 2 + first * (dds / duration_s**2)[:, None]
    return position, rotation, velocity, acceleration


def slew_steps(geometry, limits, ends_r, ends_q, step_ns, first_step=0, share=SHARE):
    """Return how many steps of the sample grid (``round(j * step_ns)``, ns) the quintic slew between two poses
    spans when it starts at grid point ``first_step``, so that the cubic Hermite through its samples (what
    the controller executes and :mod:`tracker.plan.recheck` checks: the lengths and velocities written) keeps
    every leg within ``share`` of its speed and acceleration limits.

    From the continuous bound (:func:`tracker.calibrate.observe.slew_s`), lengthened while the cubic's
    extremes (:func:`tracker.plan.recheck.segment_extremes`) exceed it: a coarse grid cuts the quintic's
    corners, so the slower the rate the longer the slew (at 10 Hz a short slew of the shipped platform needs
    a few tenths of a second more than the continuous bound).
    """
    from tracker.calibrate.observe import slew_s
    from tracker.exceptions import ConfigError
    from tracker.hexapod.kinematics import leg_lengths_m
    from tracker.plan.recheck import segment_extremes

    ends_r, ends_q = np.asarray(ends_r, dtype=float), np.asarray(ends_q, dtype=float)
    v_max, a_max = share * limits.speed_max_m_s, share * limits.acceleration_max_m_s2
    steps = max(1, math.ceil(slew_s(geometry, limits, ends_r, ends_q, share) * 1e9 / step_ns - 1e-9))
    for _ in range(64):
        grid = np.rint((first_step + np.arange(steps + 1)) * step_ns).astype(np.int64)
        offset = grid - grid[0]
        r, q, v, _ = _slew_samples(geometry, ends_r, ends_q, offset / offset[-1], offset[-1] / 1e9)
        legs = leg_lengths_m(r, q, geometry)
        x = segment_extremes(legs[:-1], legs[1:], v[:-1], v[1:], (np.diff(offset) / 1e9)[:, None])
        over = max(float(x["speed"].max()) / v_max, math.sqrt(float(x["acceleration"].max()) / a_max))
        if over <= 1.0:
            return steps
        steps = max(steps + 1, math.ceil(steps * over))  # speed ~ 1/T, acceleration ~ 1/T^2
    raise ConfigError(f"a slew of the schedule does not come within the leg limits in {steps} steps of "
                      f"{step_ns / 1e9:g} s")


def grid_slew(rate_hz):
    """Return ``slew(geometry, limits, position_m (2, 3), rotation (2, 3, 3)) -> s``: the time to allow for a
    slew sampled at ``rate_hz`` (:func:`slew_steps`, plus one step for its start to fall on the grid), for
    :func:`tracker.calibrate.observe.timed` to time the holds with."""
    step_ns = 1e9 / rate_hz

    def slew(geometry, limits, position_m, rotation):
        return (slew_steps(geometry, limits, position_m, rotation, step_ns) + 1) * step_ns / 1e9

    return slew


def _first_step_at(begin_ns, time_ns, step_ns):
    """The first grid point ``j`` (``begin_ns + round(j * step_ns)``) at or after ``time_ns``."""
    j = max(0, math.ceil((time_ns - begin_ns) / step_ns - 1e-9))
    while j > 0 and round((j - 1) * step_ns) >= time_ns - begin_ns:
        j -= 1
    while round(j * step_ns) < time_ns - begin_ns:
        j += 1
    return j


def schedule_motion(schedule, geometry, limits, rate_hz):
    """Return ``{time_ns, position_m, rotation, length_m, velocity_m_s, acceleration_m_s2, phase}`` ``(M, ...)``.

    Every slew starts and ends on the sample grid and spans the steps :func:`slew_steps` gives, so that the
    cubic between the samples holds the limits at any rate. Raises :class:`~tracker.exceptions.ConfigError`
    when a slew does not fit between two holds (a schedule timed for another rate).
    """
    from tracker.exceptions import ConfigError
    from tracker.hexapod.kinematics import leg_lengths_m
    from tracker.plan.motion import PHASES, Phase

    home = (np.asarray(geometry.home_position_m, dtype=float), np.eye(3))
    poses = [home] + list(zip(schedule.position_m, schedule.rotation)) + [home]
    n = len(schedule.time_ns)
    dwell_ns = int(round(schedule.dwell_s * 1e9))
    step_ns = 1e9 / rate_hz

    def ends(k):
        return np.stack([poses[k][0], poses[k + 1][0]]), np.stack([poses[k][1], poses[k + 1][1]])

    parked = math.ceil(1e9 / step_ns - 1e-9)  # parked a second first, and after the return
    steps = slew_steps(geometry, limits, *ends(0), step_ns, parked)
    begin = int(schedule.time_ns[0]) - 1_000_000_000 - round((parked + steps) * step_ns)  # a second to settle
    slews = [(parked, steps, 0)]  # (first grid point, steps, index of the pose it leaves)
    for k in range(1, n + 1):
        leave_ns = int(schedule.time_ns[k - 1]) + dwell_ns
        first = _first_step_at(begin, leave_ns, step_ns)
        steps = slew_steps(geometry, limits, *ends(k), step_ns, first)
        arrive_ns = begin + round((first + steps) * step_ns)
        if k < n and arrive_ns > int(schedule.time_ns[k]):
            raise ConfigError(
                f"the slew to pose {k + 1} of the schedule takes {(arrive_ns - leave_ns) / 1e9:.2f} s "
                f"at {rate_hz:g} Hz, more than the {(int(schedule.time_ns[k]) - leave_ns) / 1e9:.2f} s between the "
                "holds: plan the schedule at the rate of its recording")
        slews.append((first, steps, k))
    count = slews[-1][0] + slews[-1][1] + parked + 1
    time_ns = begin + np.rint(np.arange(count) * step_ns).astype(np.int64)
    index = np.arange(count)
    position = np.broadcast_to(home[0], (count, 3)).copy()
    rotation = np.broadcast_to(home[1], (count, 3, 3)).copy()
    velocity, acceleration = np.zeros((count, 6)), np.zeros((count, 6))
    phase = np.full(count, PHASES.index(Phase.PARK), dtype=np.int8)
    for first, steps, k in slews:
        reached = index >= first + steps
        position[reached], rotation[reached] = poses[k + 1]  # where the slew ends, until the next one
        phase[reached] = PHASES.index(Phase.TRACK if k < n else Phase.PARK)
        inside = (index >= first) & ~reached
        start, span = int(time_ns[first]), int(time_ns[first + steps] - time_ns[first])
        position[inside], rotation[inside], velocity[inside], acceleration[inside] = _slew_samples(
            geometry, *ends(k), (time_ns[inside] - start) / span, span / 1e9)
        phase[inside] = PHASES.index(Phase.APPROACH if k < n else Phase.RETURN)
        velocity[reached], acceleration[reached] = 0.0, 0.0
    return {"time_ns": time_ns, "position_m": position, "rotation": rotation,
            "length_m": leg_lengths_m(position, rotation, geometry), "velocity_m_s": velocity,
            "acceleration_m_s2": acceleration, "phase": phase}


def _columns(motion, hexapod):
    """The per-sample quantities of the recorded channels (SI), and the tilt angles."""
    from tracker.hexapod.attitude import angles_from_direction, rotation_derivatives, rotation_matrix
    from tracker.hexapod.boresight import actuator_pointing_error_rad
    from tracker.hexapod.envelopes import envelope_rss_m, envelope_worst_m
    from tracker.hexapod.geometry import polar_joints
    from tracker.hexapod.joints import joint_state
    from tracker.hexapod.kinematics import condition_number, jacobian
    from tracker.hexapod.limits import Violation, joint_flags, leg_flags
    from tracker.linalg import rot_z

    geometry, limits = hexapod.geometry, hexapod.limits
    r, q = motion["position_m"], motion["rotation"]
    alpha, beta = angles_from_direction(q[:, :, 2])
    tilt = rotation_matrix(alpha, beta, "tilt")
    rest = np.swapaxes(tilt, 1, 2) @ q  # Rz(yaw)
    yaw = np.unwrap(np.arctan2(rest[:, 1, 0], rest[:, 0, 0]))
    base, platform = geometry.base_joints_m(), geometry.platform_joints_m()
    qp = np.swapaxes(q @ platform.T, 1, 2)
    legs = r[:, None, :] + qp - base
    u = legs / np.linalg.norm(legs, axis=-1)[..., None]
    r_b, radial_b, tangent_b = polar_joints(base)
    r_p, radial_p, tangent_p = polar_joints(platform)
    d_alpha, d_beta = rotation_derivatives(alpha, beta, "tilt")
    yawed = platform @ np.swapaxes(rot_z(yaw), 1, 2)  # Rz(yaw) p'_i, (M, 6, 3)
    sensitivity = np.empty(u.shape[:2] + (9,))
    sensitivity[..., 0:3] = u
    sensitivity[..., 3] = -np.einsum("nij,ij->ni", u, radial_b)
    sensitivity[..., 4] = np.einsum("nij,nij->ni", u, radial_p @ np.swapaxes(q, 1, 2))
    sensitivity[..., 5] = -r_b * np.einsum("nij,ij->ni", u, tangent_b)
    sensitivity[..., 6] = r_p * np.einsum("nij,nij->ni", u, tangent_p @ np.swapaxes(q, 1, 2))
    sensitivity[..., 7] = np.einsum("nij,nij->ni", u, yawed @ np.swapaxes(d_alpha, 1, 2))
    sensitivity[..., 8] = np.einsum("nij,nij->ni", u, yawed @ np.swapaxes(d_beta, 1, 2))
    jac = jacobian(r, q, geometry)
    condition = condition_number(jac)
    error = actuator_pointing_error_rad(jac, q[:, :, 2], hexapod.actuator_tolerance_m)
    state = joint_state(r, q, base, platform, geometry.home_position_m, limits.base_joint_axis,
                        limits.platform_joint_axis)
    flags = leg_flags(motion["length_m"], motion["velocity_m_s"], motion["acceleration_m_s2"], limits)
    flags |= joint_flags(state, limits)
    pose = np.where(~(condition <= limits.condition_max), int(Violation.SINGULAR), 0).astype(np.int64)
    return {"alpha": alpha, "beta": beta, "yaw": yaw, "worst": envelope_worst_m(sensitivity, hexapod.budget),
            "rss": envelope_rss_m(sensitivity, hexapod.budget), "condition": condition, "error": error,
            "state": state, "flags": flags, "pose_flags": pose}


def write_schedule(path, schedule, hexapod, config, rate_hz, inputs=()):
    """Write the schedule's recording (see the module docstring) to ``path``; return what it holds.

    ``{"messages", "samples", "samples_outside_limits", "duration_s"}``. The setpoints are re-checked first as
    ``tracker track --replay`` re-checks them (:func:`tracker.plan.recheck.recheck_setpoints`, the tilt and
    pointing limits where held): raises :class:`~tracker.exceptions.ConfigError` and writes nothing when it
    would refuse any.
    """
    import dataclasses

    from mcap.writer import CompressionType, Writer

    from tracker.exceptions import ConfigError
    from tracker.hexapod.limits import within_limits
    from tracker.linalg import quaternion_from_matrix
    from tracker.plan.motion import PHASES, Phase
    from tracker.plan.recheck import recheck_setpoints
    from tracker.record.channels import layout_schema
    from tracker.record.digest import DEFINITION, DEFINITION_KEY, DIGEST_KEY, trajectory_digest
    from tracker.record.jsonlayout import Layout
    from tracker.record.messages import ANGLES, ANGLES_DOC, CONDITION_CAP, LEGS, LEGS_DOC, POINTING_CAP_MRAD

    motion = schedule_motion(schedule, hexapod.geometry, hexapod.limits, rate_hz)
    check = recheck_setpoints(motion["time_ns"], motion["length_m"], motion["velocity_m_s"], hexapod,
                              beam_on=motion["phase"] == PHASES.index(Phase.TRACK))
    if check.count:
        raise ConfigError(f"{path}: not written: the re-check before motion refuses {check.count} of "
                          f"{len(check.time_ns)} setpoints of the schedule (the first: {check.first})")
    c = _columns(motion, hexapod)
    t = motion["time_ns"]
    t0 = int(t[0])
    length = motion["length_m"]
    inside = within_limits(c["flags"], c["pose_flags"])
    clearance = (c["state"].nearest_leg_m - hexapod.limits.leg_diameter_m) * 1e3
    legs_layout = Layout(LEGS.fields, {"pointing_budget_mrad": round(hexapod.budget.orientation_rad * 1e3, 10),
                                       "actuator_tolerance_mm": round(hexapod.actuator_tolerance_m * 1e3, 6)})
    angles_layout = Layout(ANGLES.fields, {"convention": "tilt"})
    legs = legs_layout.encode({
        "t_s": (t - t0) / 1e9, "length_mm": length * 1e3, "velocity_mm_s": motion["velocity_m_s"] * 1e3,
        "acceleration_mm_s2": motion["acceleration_m_s2"] * 1e3, "envelope_worst_mm": c["worst"] * 1e3,
        "envelope_rss_mm": c["rss"] * 1e3, "lower_mm": (length - c["worst"]) * 1e3,
        "upper_mm": (length + c["worst"]) * 1e3, "within_limits": inside, "flags": c["flags"],
        "pose_flags": c["pose_flags"], "jacobian_condition": np.minimum(c["condition"], CONDITION_CAP),
        "pointing_error_mrad": np.minimum(c["error"] * 1e3, POINTING_CAP_MRAD),
        "base_joint_angle_deg": np.degrees(c["state"].base_angle_rad),
        "platform_joint_angle_deg": np.degrees(c["state"].platform_angle_rad), "leg_clearance_mm": clearance,
        "min_leg_clearance_mm": clearance.min(axis=1),
        "platform_joint_height_mm": c["state"].platform_joint_height_m * 1e3, "phase": motion["phase"]})
    angles = angles_layout.encode({
        "t_s": (t - t0) / 1e9, "alpha_rad": c["alpha"], "beta_rad": c["beta"], "yaw_rad": c["yaw"],
        "alpha_deg": np.degrees(c["alpha"]), "beta_deg": np.degrees(c["beta"]), "position_m": motion["position_m"],
        "orientation_xyzw": quaternion_from_matrix(motion["rotation"]),
        "boresight_base": motion["rotation"][:, :, 2]})
    metadata = {
        "tool": f"tracker {__version__}", "schedule": schedule.kind, "poses": str(len(schedule.time_ns)),
        "dwell_s": f"{schedule.dwell_s:g}", "rate_hz": f"{rate_hz:g}", "config_source": config.described_source(),
        "phases": "park: at home; approach: the slew to the next pose; track: at the pose (the measurement while "
                  "held, from each scheduled time for the dwell); return: the slew home",
        "checked": "stroke, speed, acceleration, joint cones, collisions, base clearance, conditioning; not the tilt "
                   "limit, the pointing budget or the Sun"}
    with output_file(path, inputs=inputs) as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start("", f"tracker {__version__}")
        ids = []
        for topic, name, layout, docs in (("/hexapod/legs", "tracker.HexapodLegs", legs_layout, LEGS_DOC),
                                          ("/platform/angles", "tracker.PlatformAngles", angles_layout, ANGLES_DOC)):
            schema = writer.register_schema(name, "jsonschema", json.dumps(layout_schema(name, layout, docs)).encode())
            ids.append(writer.register_channel(topic, "json", schema, {"rate": f"{rate_hz:g} Hz"}))
        writer.add_metadata("calibration_schedule", metadata)
        # what tracker track --replay checks: the trajectory's digest, and the platform it was made for
        writer.add_metadata("tracker", {"tool": f"tracker {__version__}", DIGEST_KEY: trajectory_digest(
            t, length * 1e3, motion["velocity_m_s"] * 1e3), DEFINITION_KEY: DEFINITION})
        # the record a plan carries (tracker.record.writer): what tracker export re-checks against
        writer.add_metadata("inputs", {name: json.dumps(dataclasses.asdict(value), sort_keys=True, default=str)
                                       for name, value in (("station", config.station), ("platform", hexapod.geometry),
                                                           ("error_budget", hexapod.budget),
                                                           ("limits", hexapod.limits))}
                            | {"actuator_tolerance_mm": f"{hexapod.actuator_tolerance_m * 1e3:g}",
                               "config_source": config.described_source()})
        writer.add_attachment(t0, t0, "config.toml", "application/toml", config.to_toml().encode())
        for k in range(len(t)):
            writer.add_message(ids[0], int(t[k]), legs[k], int(t[k]))
            writer.add_message(ids[1], int(t[k]), angles[k], int(t[k]))
        writer.finish()
    return {"messages": 2 * len(t), "samples": len(t), "samples_outside_limits": int((~inside.all(axis=1)).sum()),
            "duration_s": (int(t[-1]) - t0) / 1e9}
