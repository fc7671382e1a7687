"""The two verdicts of a plan: acquisition (open loop, or by the scan) and tracking (once the loop closes).

**Acquisition** holds open loop when the open-loop region at the start of tracking, the k-sigma ellipse of
the orbit's and the Earth orientation's errors widened by the platform geometry's worst case
(:mod:`tracker.plan.scanplan`), fits the camera's field of view (its semi-major axis within half the
field); else it holds by the scan when the scan is laid in the trajectory and covers the region. What would
make it hold otherwise is computed, not canned: the orbit-uncertainty model inverted for the largest
element-set age, and the largest ephemeris 1 sigma, at which the region fits
(:func:`~tracker.plan.acquisition.max_element_set_age_days`,
:func:`~tracker.plan.acquisition.max_ephemeris_sigma_m`), and the scan's size and duration.

**Tracking** is what remains once the camera's offsets correct the pointing (the orbit, the Earth orientation,
the refraction and the platform geometry are what the camera sees and the loop takes out), per tracked
sample, against eq. (23):

=========================  ======================================================================================
``hexapod_actuator``       the pointing budget's term: the legs within +- their tolerance, which the loop does
                           not see from one offset to the next (worst case)
``point_ahead_model``      the budget's term: the transmit direction is the receive direction the camera locks on
                           plus the point-ahead, which is not measured
``estimator``              the camera's noise through the estimator: a straight-line fit of ``N`` offsets (the
                           estimator window times the camera rate) of 1 sigma ``s`` each has, at its newest
                           offset, ``s sqrt((4N - 2) / (N (N + 1)))`` (1 sigma)
``latency``                the latency residual after the estimator's rate term: the fit extrapolated over the
                           latency ``tau`` has ``s sqrt(1/N + 12 (c + tau)^2 / (N (N^2 - 1) dt^2))``
                           (``c = (N - 1) dt / 2``, ``dt`` the frame period); this term is what the
                           extrapolation adds to the estimator's (in quadrature), about the rate's 1 sigma times
                           the latency
=========================  ======================================================================================

The target's angular rate ``w`` times the time bias's residual is the same latency term: an offset's noise
is ``s / w`` in time bias, and back on the sky it is times ``w`` again. The offset's own change over the
latency beyond its rate (``w'' d tau^2 / 2`` for a time bias ``d``) is below 0.01 urad at 50 ms and left
out. Where the angular rate does decide is the offsets' time stamps: an error ``e`` in the exposure time an
offset carries is ``w e`` along-track, and the verdict gives the largest ``e`` the budget leaves room for.

added as the budget adds its terms (the worst cases and the 1-sigma terms linearly). What would make it hold is
solved for: the largest camera noise and the largest latency (closed form) and the largest actuator
tolerance (the actuator term is linear in it) at which every sample is within the budget. The loop itself uses
no offset older than ``acquisition.max_offset_age_s`` when it arrives, whatever the latency the fit tolerates.
"""

import math

import numpy as np

from tracker.timeutil import iso_ns


def _fit_sigma_rad(noise_rad, frames, period_s, ahead_s):
    """1 sigma of a straight-line fit of ``frames`` offsets ``period_s`` apart (noise ``noise_rad`` each),
    evaluated ``ahead_s`` after its newest offset."""
    n = frames
    centre = (n - 1) * period_s / 2.0
    return noise_rad * math.sqrt(1.0 / n + 12.0 * (centre + ahead_s) ** 2 / (n * (n * n - 1.0) * period_s ** 2))


def tracking_terms(budget, settings):
    """Return ``{term: (N,) rad}`` of the tracking verdict (module docstring) for a
    :class:`~tracker.plan.budget.PointingBudget` and :class:`~tracker.plan.acquisition.AcquisitionSettings`."""
    n = max(2, int(round(settings.estimator_window_s * settings.camera_rate_hz)))
    period = 1.0 / settings.camera_rate_hz
    now = _fit_sigma_rad(settings.camera_noise_rad, n, period, 0.0)
    later = _fit_sigma_rad(settings.camera_noise_rad, n, period, settings.camera_latency_s)
    count = len(budget)
    return {"hexapod_actuator": budget.hexapod_actuator_rad, "point_ahead_model": budget.point_ahead_model_rad,
            "estimator": np.full(count, now), "latency": np.full(count, math.sqrt(max(later ** 2 - now ** 2, 0.0)))}


def _limits_to_hold(terms, budget_rad, settings, actuator_tolerance_m):
    """The largest camera noise (rad), latency (s) and actuator tolerance (m) at which every sample holds
    (each with the others as configured); None where none does."""
    fixed = terms["hexapod_actuator"] + terms["point_ahead_model"]
    room = float(np.min(budget_rad - fixed))  # what the actuators and the point-ahead leave the loop
    loop = float(terms["estimator"][0] + terms["latency"][0])
    noise = settings.camera_noise_rad
    max_noise = None if room <= 0.0 else (math.inf if loop == 0.0 else noise * room / loop)
    max_latency = None
    n = max(2, int(round(settings.estimator_window_s * settings.camera_rate_hz)))
    period = 1.0 / settings.camera_rate_hz
    now = _fit_sigma_rad(noise, n, period, 0.0)
    left = room - now
    if noise == 0.0 and room > 0.0:
        max_latency = math.inf
    elif left > 0.0:
        ratio = ((left ** 2 + now ** 2) / noise ** 2 - 1.0 / n) * n * (n * n - 1.0) * period ** 2 / 12.0
        max_latency = max(math.sqrt(max(ratio, 0.0)) - (n - 1) * period / 2.0, 0.0)
    others = budget_rad - terms["point_ahead_model"] - terms["estimator"] - terms["latency"]
    actuator = terms["hexapod_actuator"]
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(actuator > 0.0, others / actuator, np.inf)
    worst = float(np.min(scale))
    max_tolerance = None if worst <= 0.0 or not math.isfinite(float(np.min(others))) else actuator_tolerance_m * worst
    return max_noise, max_latency, max_tolerance


def _urad(value):
    return None if value is None or not math.isfinite(value) else value * 1e6


def tracking_verdict(budget, time_ns, settings, actuator_tolerance_m):
    """Return the tracking verdict (module docstring) as a JSON-able dict: the terms' largest values (urad), the
    worst total, whether it holds, what it tolerates or would need, and the verdict in words."""
    terms = tracking_terms(budget, settings)
    values = list(terms.values())
    total = values[0] + values[1]  # term by term: np.sum(np.stack(terms), axis=0)'s doubles, with no (4, N) stack
    for more in values[2:]:
        total += more
    b = budget.budget_rad
    worst = int(np.argmax(total))
    holds = bool(np.all(total <= b))
    max_noise, max_latency, max_tolerance = _limits_to_hold(terms, b, settings, actuator_tolerance_m)
    peaks = {name: float(np.max(values)) for name, values in terms.items()}
    rate = budget.angular_rate_rad_s
    with np.errstate(divide="ignore", invalid="ignore"):
        timing = float(np.min(np.where(rate > 0.0, (b - total) / rate, np.inf)))
    largest = max(peaks, key=peaks.get)
    parts = ", ".join(f"{name} {_fmt_urad(peak)}" for name, peak in peaks.items())
    tolerated = _tolerances(max_noise, max_latency, max_tolerance, settings, actuator_tolerance_m)
    if holds:
        verdict = (f"tracking holds once the loop closes: the remaining error ({parts} urad) stays within the "
                   f"eq. (23) budget of {b * 1e6:.0f} urad at every tracked sample, up to "
                   f"{total[worst] * 1e6:.0f} urad ({100 * total[worst] / b:.0f} %); it tolerates {tolerated} (the "
                   f"loop uses no offset older than {settings.max_offset_age_s:g} s), and time stamps off by up to "
                   f"{_g3(timing * 1e3)} ms (the target moves at up to {float(np.max(rate)) * 1e3:.1f} mrad/s)")
        to_hold = None
    else:
        outside = int(np.sum(~(total <= b)))
        verdict = (f"tracking does not hold even with the loop closed: the remaining error ({parts} urad) leaves the "
                   f"eq. (23) budget of {b * 1e6:.0f} urad at {outside} of {len(total)} tracked samples (up to "
                   f"{_fmt_urad(total[worst])} urad); {largest} decides it")
        to_hold = f"it would hold with {tolerated}" if tolerated else (
            "no camera noise, latency or actuator tolerance alone makes it hold")
        verdict = f"{verdict}; {to_hold}"
    return {"holds": holds, "terms": {f"{name}_urad": _urad(peak) for name, peak in peaks.items()},
            "largest_term": f"{largest}_urad", "max_total_urad": _urad(float(total[worst])),
            "max_total_utc": iso_ns(int(time_ns[worst]), 3), "budget_urad": b * 1e6,
            "margin_urad": _urad(float(b - total[worst])),
            "max_camera_noise_urad": _urad(max_noise) if max_noise is not None else None,
            "max_latency_s": None if max_latency is None or not math.isfinite(max_latency) else max_latency,
            "max_actuator_tolerance_mm": None if max_tolerance is None else max_tolerance * 1e3,
            "max_angular_rate_mrad_s": float(np.max(rate)) * 1e3,
            "max_timing_error_s": timing if holds and math.isfinite(timing) else None,
            "assumed": {"camera_noise_urad": settings.camera_noise_rad * 1e6,
                        "camera_latency_s": settings.camera_latency_s, "camera_rate_hz": settings.camera_rate_hz,
                        "estimator_window_s": settings.estimator_window_s,
                        "actuator_tolerance_mm": actuator_tolerance_m * 1e3},
            "verdict": verdict, "to_hold": to_hold}


def _fmt_urad(value):
    value = value * 1e6
    return "inf" if not math.isfinite(value) else (f"{value:.0f}" if value >= 10 else f"{value:.2g}")


def _g3(value):
    """Three significant digits, without an exponent below 10^6."""
    return f"{value:.3g}" if abs(value) < 1000 or abs(value) >= 1e6 else f"{value:.0f}"


def _tolerances(max_noise, max_latency, max_tolerance, settings, actuator_tolerance_m):
    """``camera noise up to 41 urad (10 now), a latency up to 1.9 s (0.05 now) or actuators of +-0.31 mm``."""
    out = []
    if max_noise is not None:
        out.append("any camera noise" if not math.isfinite(max_noise) else
                   f"camera noise up to {_g3(max_noise * 1e6)} urad ({settings.camera_noise_rad * 1e6:g} now)")
    if max_latency is not None:
        out.append("any latency" if not math.isfinite(max_latency) else
                   f"a latency up to {_g3(max_latency)} s ({settings.camera_latency_s:g} now)")
    if max_tolerance is not None:
        out.append(f"actuators of +-{max_tolerance * 1e3:.3g} mm (+-{actuator_tolerance_m * 1e3:g} now)")
    return ", ".join(out[:-1]) + (" or " if len(out) > 1 else "") + (out[-1] if out else "")


def acquisition_verdict(acquire):
    """Return the acquisition verdict of an :class:`~tracker.plan.scanplan.AcquirePlan` (module docstring)."""
    s, r = acquire.settings, acquire.region
    fov = s.fov_rad * 1e3
    region = (f"the {r.k_sigma:g}-sigma region {2e3 * r.semi_major_rad:.2f} x {2e3 * r.semi_minor_rad:.2f} mrad "
              f"(orbit 1 sigma {acquire.orbit_sigma_rad[0] * 1e6:.0f} x {acquire.orbit_sigma_rad[1] * 1e6:.0f} urad "
              f"at {acquire.range_m / 1e3:.0f} km, element set {acquire.age_days:.2f} days old; platform geometry "
              f"{acquire.geometry_rad * 1e6:.0f} urad)")
    scan, coverage = acquire.scan, acquire.coverage
    scanned = scan is not None and coverage is not None
    by_scan = bool(acquire.planned and scanned and coverage.coverage[-1] >= 0.999)
    if acquire.fits_open_loop:
        return {"holds": True, "how": "open loop", "to_hold": None,
                "verdict": f"acquisition holds open loop: {region} fits the {fov:g} mrad field of view"}
    fixes = []
    if acquire.max_age_days:
        fixes.append(f"an element set at most {acquire.max_age_days:.2g} days old")
    if acquire.max_ephemeris_sigma_m:
        fixes.append(f"an ephemeris at {acquire.max_ephemeris_sigma_m:.3g} m 1 sigma")
    if fixes:
        open_loop = "it would fit open loop with " + " or ".join(fixes)
    elif acquire.geometry_rad >= s.fov_rad / 2.0:
        open_loop = (f"no orbit makes it fit open loop: the platform geometry's worst case alone "
                     f"({acquire.geometry_rad * 1e6:.0f} urad) is over half the field of view (calibrate it, "
                     "[error_budget])")
    else:
        open_loop = "no element set or ephemeris makes it fit open loop (the Earth orientation alone does not)"
    scan_words = None
    if scanned:
        ellipse = scan.ellipse
        scan_words = (f"a {scan.pattern.value} scan of {2e3 * ellipse.semi_major_rad:.2f} x "
                      f"{2e3 * ellipse.semi_minor_rad:.2f} mrad, ~{scan.duration_s:.1f} s, P(detect) "
                      f"{coverage.p_detect[-1]:.4f} at its end")
    if by_scan:
        return {"holds": True, "how": "scan", "to_hold": None,
                "verdict": f"acquisition holds by the scan: {region} exceeds the {fov:g} mrad field of view, and "
                           f"{scan_words} covers {100 * coverage.coverage[-1]:.1f} % of it; {open_loop}"}
    if scanned and not s.enabled:
        otherwise = f"; otherwise scan it: {scan_words} (tracker plan --acquire)"
    elif scanned and acquire.planned:
        otherwise = f"; the scan laid covers only {100 * coverage.coverage[-1]:.1f} % of it ({scan_words})"
    elif scanned:
        otherwise = f"; the scan is not laid: {acquire.reason}"
    else:
        otherwise = f"; {acquire.reason}" if acquire.reason else ""
    return {"holds": False, "how": None, "to_hold": open_loop + otherwise,
            "verdict": f"acquisition does not hold open loop: {region} exceeds the {fov:g} mrad field of view; "
                       f"{open_loop}{otherwise}"}


def acquisition_summary(plan, actuator_tolerance_m):
    """Return the ``acquisition`` block of the summary and ``--json`` (None for a plan made without
    acquisition settings): the settings, the open-loop region, the scan, both verdicts."""
    acquire = plan.acquisition
    if acquire is None:
        return None
    s, r = acquire.settings, acquire.region
    scan, coverage = acquire.scan, acquire.coverage
    scan_block = None
    if scan is not None:
        scan_block = scan.record()
        scan_block.update({"planned": acquire.planned, "reason": acquire.reason, "slowdowns": acquire.slowdowns,
                           "frames": len(coverage.time_s), "coverage": float(coverage.coverage[-1]),
                           "p_detect": float(coverage.p_detect[-1]),
                           **{f"time_to_p{round(100 * q)}_s": coverage.time_to(q) for q in (0.5, 0.9, 0.99)},
                           "curve": [[float(t), float(c), float(p)] for t, c, p in
                                     zip(*_curve(coverage))]})
        if acquire.planned:
            t = plan.trajectory.time_ns
            scan_block.update({"start_utc": iso_ns(int(t[acquire.start]), 3),
                               "end_utc": iso_ns(int(t[acquire.start + acquire.samples - 1]), 3),
                               "samples": acquire.samples})
    acquisition = acquisition_verdict(acquire)
    budget = plan.budget
    tracking = tracking_verdict(budget, plan.trajectory.time_ns[plan.trajectory.track], s, actuator_tolerance_m)
    words = f"{acquisition['verdict']}; {tracking['verdict']}"
    return {
        "settings": {"k_sigma": s.k_sigma, "fov_mrad": s.fov_rad * 1e3, "pattern": s.pattern.value,
                     "overlap": s.overlap, "camera_rate_hz": s.camera_rate_hz, "enabled": s.enabled},
        "at_utc": iso_ns(acquire.entry_ns, 3),
        "open_loop": {"region": r.record(), "fits": acquire.fits_open_loop,
                      "orbit_sigma_urad": [v * 1e6 for v in acquire.orbit_sigma_rad],
                      "earth_orientation_urad": acquire.earth_orientation_rad * 1e6,
                      "geometry_urad": acquire.geometry_rad * 1e6, "element_set_age_days": acquire.age_days,
                      "range_km": acquire.range_m / 1e3, "max_element_set_age_days": acquire.max_age_days,
                      "max_ephemeris_sigma_m": acquire.max_ephemeris_sigma_m},
        "scan": scan_block,
        "acquisition": acquisition,
        "tracking": tracking,
        "verdict": words,
    }


def _curve(coverage, points=11):
    """The coverage and P(detect) at ``points`` times evenly over the scan (frame times)."""
    t = np.linspace(0.0, float(coverage.time_s[-1]), points)
    c, p = coverage.at(t)
    return t, c, p
