"""A recording audited: its trajectory digest, and the re-check of its setpoints beside its own flags.

``tracker export`` reports it (and ``tracker track --replay`` gates on the same re-check): the
digest says whether ``/hexapod/legs`` is what the plan wrote (:mod:`tracker.record.digest`); the
re-check (:mod:`tracker.plan.recheck`) recomputes every limit from the times, lengths and velocities
and is compared sample by sample with the recorded ``within_limits``: the recorded flags and the
re-check disagree where a file was edited after planning (or was planned for another platform than
the one it is checked against). By default the platform is the one the recording says it was planned
for (its ``inputs`` metadata record), so that a disagreement means the file, not the platform.
"""

import dataclasses
import json

import numpy as np

from tracker.hexapod.limits import Violation


def recorded_hexapod(trajectory):
    """Return the :class:`~tracker.hexapod.platform.Hexapod` a recording was planned for (its ``inputs`` metadata:
    platform, limits, error budget, actuator tolerance; the convention of ``/platform/angles``), or None when
    the recording does not say it (another tool's) or says it in a form that does not parse."""
    from tracker.exceptions import TrackerError
    from tracker.hexapod.envelopes import ErrorBudget
    from tracker.hexapod.joints import JointAxis
    from tracker.hexapod.limits import Limits
    from tracker.hexapod.platform import Hexapod
    from tracker.record.export import recorded_geometry

    geometry = recorded_geometry(trajectory)
    if geometry is None:  # no platform, or a forged one: not a platform to re-check against
        return None
    inputs = (trajectory.metadata or {}).get("inputs", {})
    try:
        limits = json.loads(inputs["limits"])
        for axis in ("base_joint_axis", "platform_joint_axis"):  # written as str(JointAxis.X)
            limits[axis] = JointAxis[str(limits[axis]).rpartition(".")[2]]
        budget = {k: tuple(v) if isinstance(v, list) else v for k, v in json.loads(inputs["error_budget"]).items()}
        return Hexapod(geometry=geometry, convention=trajectory.convention, budget=ErrorBudget(**budget),
                       actuator_tolerance_m=float(inputs["actuator_tolerance_mm"]) * 1e-3, limits=Limits(**limits))
    except (KeyError, TypeError, ValueError, TrackerError):
        return None


def same_platform(trajectory, hexapod):
    """Return ``(known, differ)``: whether the recording says its platform and limits, and which of the two
    (``["platform", "limits"]``) differ from ``hexapod``'s (compared as the writer writes them)."""
    planned = (trajectory.metadata or {}).get("inputs", {})
    ours = {key: json.dumps(dataclasses.asdict(value), sort_keys=True, default=str)
            for key, value in (("platform", hexapod.geometry), ("limits", hexapod.limits))}
    if not all(key in planned for key in ours):
        return False, []
    return True, [key for key in ours if planned[key] != ours[key]]


def plan_time_ns(trajectory):
    """Return the recording's sample times on the plan's timeline: a ``tracker track`` recording's are the run's
    (its ``track`` record: ``plan_ns = plan_start_ns + round((run_ns - run_start_ns) * speed)``, as
    :meth:`tracker.live.session.Timeline.plan_ns`), while its velocities stay the plan's."""
    record = (trajectory.metadata or {}).get("track")
    if not record:
        return trajectory.time_ns
    from tracker.exceptions import RecordingError

    try:
        plan_start, run_start, speed = int(record["plan_start_ns"]), int(record["run_start_ns"]), float(record["speed"])
    except (KeyError, ValueError) as exc:
        raise RecordingError(f"the recording's track metadata is damaged ({type(exc).__name__}: {exc})") from None
    offset = np.asarray(trajectory.time_ns, dtype=np.int64) - np.int64(run_start)
    if speed != 1.0:
        offset = np.rint(offset * speed).astype(np.int64)
    return offset + np.int64(plan_start)


def recheck_recording(trajectory, hexapod, forced=False):
    """Return the :class:`~tracker.plan.recheck.Recheck` of a recording's setpoints against ``hexapod``: the
    tilt and pointing limits where it was tracking (its ``phase``), its Sun warnings as recorded."""
    from tracker.plan.recheck import recheck_setpoints

    t = trajectory
    phase = np.asarray(t.phase) if t.phase is not None else np.full(len(t.time_ns), "track")
    return recheck_setpoints(plan_time_ns(t), t.length_mm * 1e-3, t.velocity_mm_s * 1e-3, hexapod, forced=forced,
                             beam_on=phase == "track", sun=(np.asarray(t.pose_flags) & int(Violation.SUN)) != 0)


def audit(trajectory, hexapod, platform):
    """Return ``(report, warnings)``: the JSON-ready audit of a recording against ``hexapod`` (named ``platform``
    in the report) and the lines to warn with.

    ``report``: ``recheck`` (:meth:`~tracker.plan.recheck.Recheck.summary` with ``platform``, the samples the
    recorded flags say violate a limit, those the re-check finds (Sun aside, as ``within_limits``), how
    many samples the two disagree at, how many the flags hide, and the first of those) and ``digest``
    (``recorded``, ``computed``, ``matches``: None without a recorded one).
    """
    check = recheck_recording(trajectory, hexapod)
    said = ~np.asarray(trajectory.within_limits, dtype=bool).all(axis=1)
    found = (check.flags & ~int(Violation.SUN)) != 0
    hidden = np.flatnonzero(found & ~said)
    n = len(trajectory.time_ns)
    report = dict(check.summary(), platform=platform, recorded_flags_violating=int(said.sum()),
                  recheck_violating=int(found.sum()), disagree=int((said != found).sum()),
                  hidden_by_recorded_flags=int(len(hidden)),
                  first_hidden=check.describe(int(hidden[0])) if len(hidden) else None)
    recorded, computed = trajectory.digests()
    digest = {"recorded": recorded, "computed": computed, "matches": None if recorded is None else recorded == computed}
    lines = []
    if check.count:
        lines.append(f"the re-check ({platform}) finds {check.count} of {n} setpoints violating a limit "
                     f"({int(check.mechanical.sum())} mechanical, which tracker track never streams; the first: "
                     f"{check.first})")
    if len(hidden):
        lines.append(f"the recorded flags say {int(said.sum())} of {n} setpoints violate a limit, the re-check finds "
                     f"{int(found.sum())}: {len(hidden)} violations the flags do not show (a file edited after "
                     f"planning{'' if platform == 'the platform it was planned for' else ', or another platform'}; "
                     f"the first: {report['first_hidden']})")
    if digest["matches"] is False:
        lines.append(f"the trajectory is not what the plan wrote: /hexapod/legs hash to {computed[:16]}..., the "
                     f"recording says {recorded[:16]}... (a damaged or edited file)")
    return {"recheck": report, "digest": digest}, lines
