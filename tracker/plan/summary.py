"""The pass summary: what the operator reads before a night of tracking, as one JSON-able dict.

Pure: from a :class:`~tracker.plan.trajectory.Plan` and its inputs; :mod:`tracker.cli.render` prints
it and :mod:`tracker.record.writer` stores it in the MCAP metadata.
"""

import math

import numpy as np

from tracker.hexapod.attitude import rotation_matrix
from tracker.plan.violations import describe_violation
from tracker.timeutil import iso_ns


def _iso(ns):
    return iso_ns(ns, 3)


ROWS = 65536  # samples at a time of a value made from a trajectory's arrays: no (N, 6) temporary (37 MB at 1 kHz)


def _extreme(values, time_ns, unit_scale=1.0, smallest=False, of=None):
    """``{"value", "leg", "time_utc"}`` of the largest (or smallest) element of ``values`` (N,) or (N, 6).

    ``of``: a function of a block of ``values`` (``values[lo:hi]``) whose result is the value taken instead
    (``np.abs``, ``x - limit``: element by element), evaluated :data:`ROWS` samples at a time. The element
    chosen is ``np.argmax``'s (``np.argmin``'s) over the whole: the first of equals, the first NaN if any.
    """
    v = np.asarray(values, dtype=float)
    if of is None:
        flat = int(np.argmin(v) if smallest else np.argmax(v))
        value = v.reshape(-1)[flat]
    else:
        pick = np.argmin if smallest else np.argmax
        flat, value = None, None
        for start in range(0, len(v), ROWS):
            block = np.asarray(of(v[start:start + ROWS]), dtype=float)
            k = int(pick(block))
            candidate = block.reshape(-1)[k]
            if flat is None or np.isnan(candidate) or (candidate < value if smallest else candidate > value):
                flat, value = start * block[0].size + k, candidate
            if np.isnan(candidate):
                break
    row, leg = (divmod(flat, v.shape[1]) if v.ndim == 2 else (flat, None))
    out = {"value": float(value * unit_scale), "time_utc": _iso(time_ns[row])}
    if leg is not None:
        out["leg"] = int(leg) + 1
    if not math.isfinite(out["value"]):
        out["value"] = None
    return out


def earth_orientation_summary(earth, plan):
    """Return how the pass's Earth orientation is known: source, dates, status, UT1 1-sigma and its pointing effect.

    ``note`` is what the operator reads (None when the values are measured); ``level`` is ``"note"`` for
    predictions and ``"warning"`` beyond them.
    """
    from tracker.sky.earth import coverage, coverage_note
    from tracker.timeutil import datetime_from_ns

    tracked = plan.trajectory.time_ns[plan.trajectory.track]
    result = coverage(earth, datetime_from_ns(tracked[0]), datetime_from_ns(tracked[-1]))
    pointing_urad = float(np.max(plan.budget.earth_orientation_rad) * 1e6) if plan.budget is not None else None
    level, note = coverage_note(result, earth, pointing_urad)
    out = earth.describe()
    out.update(result.record())
    out.update({"max_pointing_urad": pointing_urad, "level": level, "note": note})
    return out


def summarize(plan, hexapod, station, element_set, notes=(), earth=None):
    """Return the pass summary: what the operator reads before the night, as one JSON-able dict.

    ``notes``: what the choice of the pass said (start time, element-set age), kept with the warnings.
    ``earth``: the :class:`~tracker.sky.earth.EarthOrientation` used, for ``earth_orientation``.
    """
    from tracker.plan.budget import summarize_budget
    from tracker.plan.heap import release_freed_memory
    from tracker.plan.verdicts import acquisition_summary

    t, p = plan.trajectory, plan.pass_
    limits = hexapod.limits
    track = t.track
    first = track.start
    tracked_ns = t.time_ns[track]
    regular = t.condition[track] <= limits.condition_max  # not near-singular
    q = rotation_matrix(t.alpha_rad[first:first + 1], t.beta_rad[first:first + 1], plan.convention)
    motion = plan.motion
    counts = {}
    for v in plan.violations:
        counts[v.kind] = counts.get(v.kind, 0) + 1
    warnings = list(notes)
    singular = [v for v in plan.violations if v.kind == "SINGULAR"]
    if singular:
        worst = max(v.worst for v in singular)
        warnings.append(
            f"the trajectory passes near singular poses of this hexapod ({len(singular)} stretch(es), Jacobian "
            f"condition up to {worst:.3g} > {limits.condition_max:g}): legs cannot hold the platform's attitude "
            "there (tracker tolerances maps where; a platform geometry without them is the cure)")
    if any(v.kind == "POINTING" for v in plan.violations):
        warnings.append(f"the actuator tolerance of +-{hexapod.actuator_tolerance_m * 1e3:g} mm gives a boresight "
                        f"error over the eq. (23) budget of {plan.orientation_budget_rad * 1e3:.4f} mrad in places")
    for kind in ("STROKE", "SPEED", "ACCELERATION", "TILT"):
        if counts.get(kind):
            warnings.append(f"{kind.lower()} limit violated ({counts[kind]} stretch(es))")
    for kind, what in (("BASE_JOINT", "base joint cone"), ("PLATFORM_JOINT", "platform joint cone"),
                       ("COLLISION", "leg-leg clearance"),
                       ("BASE_CLEARANCE", "platform joints' clearance above the base")):
        if counts.get(kind):
            warnings.append(f"{what} violated ({counts[kind]} stretch(es))")
    if any(v.kind == "SUN" for v in plan.violations):
        warnings.append(f"the boresight comes within the {station.sun_exclusion_deg:g} deg Sun exclusion")
    eop = earth_orientation_summary(earth, plan) if earth is not None else None
    if eop is not None and eop["level"] == "warning":
        warnings.append(eop["note"])
    budget = (summarize_budget(plan.budget, tracked_ns, t.condition[track], limits.condition_max)
              if plan.budget is not None else None)
    release_freed_memory()  # its temporaries (~25 MB at 1 kHz), before the next ones
    if budget is not None and not budget["fits"]:
        warnings.append(f"pointing budget: {budget['verdict']}")
    if motion is not None and not motion.moves_within_limits:
        warnings.append("no approach from park (or return to it) fits within the leg speed and acceleration "
                        "limits in the time there is: the moves are flagged where they break them")
    if motion is not None and motion.track_skipped:
        warnings.append(f"the approach from park could not start before rise: tracking starts "
                        f"{motion.track_skipped / plan.rate_hz:.2f} s after the window opens "
                        "(plan.approach_before_rise = true lets it start earlier)")
    acquisition = acquisition_summary(plan, hexapod.actuator_tolerance_m)
    release_freed_memory()
    if acquisition is not None and acquisition["settings"]["enabled"] and plan.acquisition.reason:
        warnings.append(f"acquisition.enabled asks for a scan, and none is laid: {plan.acquisition.reason}")
    sun_min = float(np.degrees(t.sun_separation_rad[track].min()))
    pass_record = p.record()
    del pass_record["min_sun_separation_deg"]  # rise to set: kept under its longer name, not to be confused
    return {
        "satellite": p.satellite,
        "catalog_number": p.catalog_number,
        "element_set_epoch_utc": element_set.epoch_utc.strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z",
        "station": station.name,
        "pass": pass_record,
        "orientation": plan.convention.value,
        "tracked": {"start_utc": _iso(tracked_ns[0]), "end_utc": _iso(tracked_ns[-1]),
                    "duration_s": (int(tracked_ns[-1]) - int(tracked_ns[0])) / 1e9, "samples": len(tracked_ns),
                    "rate_hz": plan.rate_hz},
        "recorded": {"start_utc": _iso(t.time_ns[0]), "end_utc": _iso(t.time_ns[-1]), "samples": len(t)},
        "entry_pose": {"time_utc": _iso(tracked_ns[0]), "alpha_rad": float(t.alpha_rad[first]),
                       "beta_rad": float(t.beta_rad[first]), "yaw_rad": float(t.yaw_rad[first]),
                       "position_m": [float(v) for v in t.position_m],
                       "boresight_base": [float(v) for v in q[0, :, 2]],
                       "length_mm": [float(v) for v in t.length_m[first] * 1e3]},
        "park_pose": {"alpha_rad": float(t.alpha_rad[0]), "beta_rad": float(t.beta_rad[0]),
                      "length_mm": [float(v) for v in t.length_m[0] * 1e3]},
        "approach": None if motion is None else {
            "start_utc": _iso(int(tracked_ns[0]) - round(motion.approach_s * 1e9)), "duration_s": motion.approach_s,
            "tracking_delayed_s": motion.track_skipped / plan.rate_hz},
        "return": None if motion is None else {
            "start_utc": _iso(tracked_ns[-1]), "duration_s": motion.return_s,
            "parked_utc": _iso(int(tracked_ns[-1]) + round(motion.return_s * 1e9))},
        "max_leg_speed_mm_s": _extreme(t.velocity_m_s, t.time_ns, 1e3, of=np.abs),
        "max_leg_acceleration_mm_s2": _extreme(t.acceleration_m_s2, t.time_ns, 1e3, of=np.abs),
        "max_envelope_worst_mm": _extreme(t.worst_m, t.time_ns, 1e3),
        "max_envelope_rss_mm": _extreme(t.rss_m, t.time_ns, 1e3),
        "min_stroke_margin_mm": _extreme(t.length_m, t.time_ns, 1e3, smallest=True, of=lambda length: np.minimum(
            length - limits.stroke_min_m, limits.stroke_max_m - length)),
        "tracked_min_sun_separation_deg": sun_min,
        "sun_margin_deg": sun_min - station.sun_exclusion_deg,
        "max_jacobian_condition": _extreme(t.condition, t.time_ns),
        "max_base_joint_angle_deg": _extreme(t.base_joint_angle_rad, t.time_ns, 180.0 / math.pi),
        "max_platform_joint_angle_deg": _extreme(t.platform_joint_angle_rad, t.time_ns, 180.0 / math.pi),
        "min_leg_clearance_mm": _extreme(t.nearest_leg_m, t.time_ns, 1e3, smallest=True,
                                          of=lambda nearest: nearest - limits.leg_diameter_m),
        "min_platform_joint_height_mm": _extreme(t.platform_joint_height_m, t.time_ns, 1e3, smallest=True),
        "max_pointing_error_mrad": _extreme(t.pointing_error_rad[track], tracked_ns, 1e3),
        # first order means nothing near a singular pose: the largest boresight error away from those samples
        "near_singular_tracked_samples": int(np.sum(~regular)),
        "max_pointing_error_regular_mrad": (_extreme(t.pointing_error_rad[track][regular], tracked_ns[regular], 1e3)
                                            if regular.any() else None),
        "orientation_budget_mrad": plan.orientation_budget_rad * 1e3,
        "actuator_tolerance_mm": hexapod.actuator_tolerance_m * 1e3,
        "violations": [{"kind": v.kind, "leg": v.leg or None, "start_utc": _iso(v.start_ns), "end_utc": _iso(v.end_ns),
                        "samples": v.samples, "worst": v.worst, "worst_utc": _iso(v.worst_ns), "unit": v.unit,
                        "description": describe_violation(v, hexapod, station.sun_exclusion_deg)}
                       for v in plan.violations],
        "violation_count": sum(1 for v in plan.violations if v.kind != "SUN"),
        "pointing_budget": budget,
        "acquisition": acquisition,
        "earth_orientation": eop,
        "warnings": warnings,
        "interpolation": plan.interpolation,
    }
