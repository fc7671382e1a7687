"""One pass -> the commanded leg trajectory with its error envelopes, limit flags and events.

Wires the stages (orbit -> pointing -> orientation -> kinematics -> envelopes -> limits) for one
pass into arrays. No file I/O and no printing: :mod:`tracker.recording` writes the result, and
:mod:`tracker.cli` prints its summary.

Time: every sample time is an integer number of nanoseconds of UTC since the Unix epoch (the
MCAP ``log_time``), on a grid ``k / rate`` seconds from a whole UTC second (``origin_utc``), so the
same inputs give the same samples. The commanded trajectory covers the trackable window (the
boresight within the tilt limit); the pass from rise to set is sampled at ``geometry_rate_hz`` for
``/pass/geometry``, flagged ``tracked`` inside the window.
"""

from dataclasses import dataclass, field
import datetime as dt
import math

import numpy as np

from .envelopes import envelope_rss_m, envelope_worst_m, sensitivities
from .errors import PassError
from .kinematics import jacobian_from_legs
from .limits import LEG_FLAGS, POSE_FLAGS, Violation, leg_flags, pose_flags, windows
from .orbit import INTERPOLATION_METHOD, coarse_knots, interpolate_geometry, sample_geometry
from .orientation import Orientation, rotation_matrix, yaw_rad
from .pointing import pointing
from .pointing_error import max_norm_over_box
from .functions import perpendicular_basis

UNIX_EPOCH = dt.datetime(1970, 1, 1, tzinfo=dt.timezone.utc)
CHUNK_SAMPLES = 20_000  # bounds the (N, 6, 9) and (N, 6, 6) temporaries: ~40 MB per chunk


def utc_ns(when):
    """Return an aware datetime as integer nanoseconds since the Unix epoch (UTC, no leap seconds)."""
    delta = when - UNIX_EPOCH
    return (delta.days * 86400 + delta.seconds) * 1_000_000_000 + delta.microseconds * 1000


def sample_grid(origin_utc, start_utc, end_utc, rate_hz):
    """Return ``(offset_s, time_ns)`` of the samples ``k / rate`` from ``origin_utc`` within [start, end].

    ``origin_utc`` is a whole second; ``time_ns`` are exact integers, ``offset_s`` their offsets.
    """
    first = math.ceil((start_utc - origin_utc).total_seconds() * rate_hz - 1e-9)
    last = math.floor((end_utc - origin_utc).total_seconds() * rate_hz + 1e-9)
    if last < first:
        return np.zeros(0), np.zeros(0, dtype=np.int64)
    k = np.arange(first, last + 1, dtype=np.int64)
    offset_ns = np.rint(k * (1e9 / rate_hz)).astype(np.int64)
    return offset_ns / 1e9, utc_ns(origin_utc) + offset_ns


@dataclass(frozen=True)
class Trajectory:
    """The commanded samples over the trackable window. Arrays have time on axis 0; SI units."""

    time_ns: np.ndarray  # (N,) int64 UTC ns
    offset_s: np.ndarray  # (N,) from the plan's origin
    alpha_rad: np.ndarray
    beta_rad: np.ndarray
    yaw_rad: np.ndarray
    position_m: np.ndarray  # (3,) the platform centre (fixed during a pass)
    length_m: np.ndarray  # (N, 6)
    velocity_m_s: np.ndarray
    acceleration_m_s2: np.ndarray
    worst_m: np.ndarray  # (N, 6) first-order worst-case envelope
    rss_m: np.ndarray  # (N, 6)
    condition: np.ndarray  # (N,) Jacobian condition number
    pointing_error_rad: np.ndarray  # (N,) boresight error of the actuator tolerance, worst case
    leg_flags: np.ndarray  # (N, 6) int: Violation bits per leg
    pose_flags: np.ndarray  # (N,) int: Violation bits of the pose
    sun_separation_rad: np.ndarray  # (N,)

    @property
    def within_limits(self):
        """(N, 6) bool: no limit of the leg, and none of the pose, violated (Sun is only a warning)."""
        pose_ok = (self.pose_flags & int(POSE_FLAGS)) == 0
        return ((self.leg_flags & int(LEG_FLAGS)) == 0) & pose_ok[:, None]

    def __len__(self):
        return len(self.time_ns)


@dataclass(frozen=True)
class PassTrack:
    """The pass from rise to set at the geometry rate, for ``/pass/geometry`` and the map."""

    time_ns: np.ndarray
    offset_s: np.ndarray
    pointing: object  # tracker.pointing.Pointing
    tracked: np.ndarray  # bool: inside the commanded window
    satellite_latitude_deg: np.ndarray
    satellite_longitude_deg: np.ndarray
    satellite_height_m: np.ndarray


@dataclass(frozen=True)
class Event:
    """Something that happens at one time: a pass event, a limit violation, a warning."""

    time_ns: int
    level: str  # "INFO", "WARNING", "ERROR"
    message: str


@dataclass(frozen=True)
class LimitViolation:
    """A stretch of consecutive samples violating one limit (one leg, or the pose)."""

    kind: str
    leg: int  # 1..6, or 0 for the pose
    start_ns: int
    end_ns: int
    samples: int
    worst: float  # the worst value in the stretch, in the unit of ``unit``
    unit: str


@dataclass(frozen=True)
class Plan:
    """Everything a pass plan produced."""

    pass_: object  # tracker.passes.Pass
    origin_utc: dt.datetime
    rate_hz: float
    convention: Orientation
    trajectory: Trajectory
    track: PassTrack
    events: list
    violations: list
    orientation_budget_rad: float
    interpolation: str
    warnings: list = field(default_factory=list)


def _derivatives(values, rate_hz):
    """Return first and second time derivatives of ``values`` ``(N, ...)`` sampled at ``rate_hz``.

    Central differences, second order everywhere (one-sided at the ends).
    """
    if len(values) < 3:
        zero = np.zeros_like(values)
        return zero, zero
    h = 1.0 / rate_hz
    first = np.gradient(values, h, axis=0, edge_order=2)
    second = np.empty_like(values)
    second[1:-1] = (values[2:] - 2.0 * values[1:-1] + values[:-2]) / h**2
    second[0], second[-1] = second[1], second[-2]
    if len(values) >= 4:
        second[0] = (2 * values[0] - 5 * values[1] + 4 * values[2] - values[3]) / h**2
        second[-1] = (2 * values[-1] - 5 * values[-2] + 4 * values[-3] - values[-4]) / h**2
    return first, second


def _pose_chunk(alpha, beta, position, convention, geometry, budget, actuator_tolerance_m):
    """IK, envelopes, conditioning and the actuator pointing error for one chunk of poses."""
    sens, length = sensitivities(position, alpha, beta, convention, geometry)
    q = rotation_matrix(alpha, beta, convention)
    jac = jacobian_from_legs(sens[..., 0:3], np.swapaxes(q @ geometry.platform_joints_m().T, 1, 2))  # dc/dr = u
    # condition from the eigenvalues of J^T J (6x6 symmetric): as accurate as the SVD here, faster
    eig = np.linalg.eigvalsh(np.swapaxes(jac, 1, 2) @ jac)
    with np.errstate(divide="ignore", invalid="ignore"):
        condition = np.sqrt(eig[:, -1] / eig[:, 0])
    condition = np.where(np.isfinite(condition) & (eig[:, 0] > 0), condition, np.inf)
    e1, e2 = perpendicular_basis(q[:, :, 2])
    with np.errstate(all="ignore"):
        inverse = np.linalg.inv(jac)
    across = np.einsum("nak,nkl->nal", np.stack([e1, e2], axis=1), inverse[:, 3:6, :]) * actuator_tolerance_m
    error = max_norm_over_box(across)
    error = np.where(np.isfinite(error), error, np.inf)
    return length, envelope_worst_m(sens, budget), envelope_rss_m(sens, budget), condition, error


def plan_pass(sat, element_set, station, orientation, ephemeris, pass_, config, convention, rate_hz,
              geometry_rate_hz=10.0, interpolate=True, progress=None):
    """Return the :class:`Plan` of a pass: the trajectory over its trackable window, and the pass track.

    ``interpolate=False`` evaluates Skyfield at every sample (the reference route; slow).
    ``progress(fraction)`` is called as the work advances.
    """
    convention = Orientation(convention)
    if not pass_.trackable:
        raise PassError(f"the pass rising {pass_.rise_utc:%Y-%m-%dT%H:%M:%SZ} (max elevation "
                        f"{pass_.max_elevation_deg:.1f} deg) never enters the workspace (beta <= "
                        f"{math.degrees(config.beta_max_rad):g} deg)")
    origin = pass_.rise_utc.replace(microsecond=0)
    offsets, time_ns = sample_grid(origin, pass_.trackable_start_utc, pass_.trackable_end_utc, rate_hz)
    if len(offsets) < 2:
        raise PassError(f"the trackable window {pass_.trackable_start_utc:%H:%M:%S.%f}Z-"
                        f"{pass_.trackable_end_utc:%H:%M:%S.%f}Z holds fewer than two samples at {rate_hz:g} Hz")
    step = config.plan.geometry_step_s
    context = (sat, station, orientation, ephemeris, origin)
    coarse = sample_geometry(*context, coarse_knots(offsets, step)) if interpolate else None
    geometry_cfg = config.geometry
    position = np.asarray(geometry_cfg.home_position_m, dtype=float)
    n = len(offsets)
    alpha, beta = np.empty(n), np.empty(n)
    length, worst, rss = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
    condition, error, sun_sep = np.empty(n), np.empty(n), np.empty(n)
    reference = None
    # The pose work of a chunk (IK, envelopes, Jacobian, LAPACK) runs on a pool of two threads: numpy
    # releases the GIL in it, so the two cores share it (benchmarks/bench_plan.py).
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=2) as pool:
        jobs = []
        for start in range(0, n, CHUNK_SAMPLES):
            part = slice(start, min(start + CHUNK_SAMPLES, n))
            g = interpolate_geometry(coarse, offsets[part]) if interpolate else sample_geometry(*context, offsets[part])
            p = pointing(g, station, config.pointing.command, config.pointing.refraction, reference)
            alpha[part], beta[part], sun_sep[part] = p.alpha_rad, p.beta_rad, p.sun_separation_rad
            reference = p.alpha_rad[-1]
            jobs.append((part, pool.submit(_pose_chunk, p.alpha_rad, p.beta_rad, position, convention, geometry_cfg,
                                           config.budget, config.actuator_tolerance_m)))
            if progress:
                progress(0.45 * part.stop / n)
        for part, job in jobs:
            length[part], worst[part], rss[part], condition[part], error[part] = job.result()
            if progress:
                progress(0.45 + 0.45 * part.stop / n)
    velocity, acceleration = _derivatives(length, rate_hz)
    limits = config.limits
    legs = leg_flags(length, velocity, acceleration, limits)
    poses = pose_flags(beta, condition, error, config.budget.orientation_rad, sun_sep,
                       math.radians(station.sun_exclusion_deg), limits)
    trajectory = Trajectory(time_ns=time_ns, offset_s=offsets, alpha_rad=alpha, beta_rad=beta,
                            yaw_rad=yaw_rad(alpha, convention), position_m=position, length_m=length,
                            velocity_m_s=velocity, acceleration_m_s2=acceleration, worst_m=worst, rss_m=rss,
                            condition=condition, pointing_error_rad=error, leg_flags=legs, pose_flags=poses,
                            sun_separation_rad=sun_sep)
    track = _pass_track(context, coarse if interpolate else None, pass_, origin, station, config, geometry_rate_hz,
                        interpolate, time_ns)
    violations = find_violations(trajectory, config, station)
    events = _events(pass_, trajectory, violations, station)
    if progress:
        progress(1.0)
    method = INTERPOLATION_METHOD.format(step=step) if interpolate else "Skyfield at every sample"
    return Plan(pass_=pass_, origin_utc=origin, rate_hz=rate_hz, convention=convention, trajectory=trajectory,
                track=track, events=events, violations=violations,
                orientation_budget_rad=config.budget.orientation_rad, interpolation=method)


def _pass_track(context, coarse, pass_, origin, station, config, rate_hz, interpolate, trajectory_ns):
    from .station import geodetic_from_itrs

    offsets, time_ns = sample_grid(origin, pass_.rise_utc, pass_.set_utc, rate_hz)
    if interpolate:
        coarse = sample_geometry(*context, coarse_knots(offsets, config.plan.geometry_step_s))
        g = interpolate_geometry(coarse, offsets)
    else:
        g = sample_geometry(*context, offsets)
    p = pointing(g, station, config.pointing.command, config.pointing.refraction)
    lat, lon, height = geodetic_from_itrs(g.satellite_itrs_m)
    tracked = (time_ns >= trajectory_ns[0]) & (time_ns <= trajectory_ns[-1])
    return PassTrack(time_ns=time_ns, offset_s=offsets, pointing=p, tracked=tracked, satellite_latitude_deg=lat,
                     satellite_longitude_deg=lon, satellite_height_m=height)


# kind -> (flag, checked per leg, unit of the reported worst value)
_LIMITS = {
    "STROKE": (Violation.STROKE, True, "mm"),
    "SPEED": (Violation.SPEED, True, "mm/s"),
    "ACCELERATION": (Violation.ACCELERATION, True, "mm/s^2"),
    "TILT": (Violation.TILT, False, "deg"),
    "SINGULAR": (Violation.SINGULAR, False, ""),
    "POINTING": (Violation.POINTING, False, "mrad"),
    "SUN": (Violation.SUN, False, "deg"),
}


def _worst(kind, trajectory, leg, part, limits):
    """The worst value of a limit over the samples ``part`` (display units)."""
    t = trajectory
    if kind == "STROKE":
        c = t.length_m[part, leg]
        return (c.min() if c.min() < limits.stroke_min_m else c.max()) * 1e3
    if kind == "SPEED":
        return np.abs(t.velocity_m_s[part, leg]).max() * 1e3
    if kind == "ACCELERATION":
        return np.abs(t.acceleration_m_s2[part, leg]).max() * 1e3
    if kind == "TILT":
        return np.degrees(np.abs(t.beta_rad[part]).max())
    if kind == "SINGULAR":
        return t.condition[part].max()
    if kind == "POINTING":
        return t.pointing_error_rad[part].max() * 1e3
    return np.degrees(t.sun_separation_rad[part].min())  # SUN: the smallest separation


def find_violations(trajectory, config, station):
    """Return the :class:`LimitViolation` stretches of the trajectory, in time order."""
    out = []
    for kind, (flag, per_leg, unit) in _LIMITS.items():
        for leg in range(6) if per_leg else [None]:
            bits = trajectory.leg_flags[:, leg] if per_leg else trajectory.pose_flags
            for a, b in windows((bits & int(flag)) != 0):
                worst = _worst(kind, trajectory, leg, slice(a, b), config.limits)
                out.append(LimitViolation(kind, 0 if leg is None else leg + 1, int(trajectory.time_ns[a]),
                                          int(trajectory.time_ns[b - 1]), int(b - a), float(worst), unit))
    out.sort(key=lambda v: (v.start_ns, v.leg, v.kind))
    return out


def describe_violation(v, config, station):
    """Return one line saying what a :class:`LimitViolation` is."""
    where = f"leg {v.leg}" if v.leg else "pose"
    seconds = (v.end_ns - v.start_ns) / 1e9
    lim = config.limits
    text = {
        "STROKE": f"length {v.worst:.2f} mm outside the stroke [{lim.stroke_min_m * 1e3:g}, {lim.stroke_max_m * 1e3:g}] mm",
        "SPEED": f"speed {v.worst:.2f} mm/s above {lim.speed_max_m_s * 1e3:g} mm/s",
        "ACCELERATION": f"acceleration {v.worst:.1f} mm/s^2 above {lim.acceleration_max_m_s2 * 1e3:g} mm/s^2",
        "TILT": f"tilt {v.worst:.3f} deg above beta_max {math.degrees(lim.beta_max_rad):g} deg",
        "SINGULAR": f"near-singular pose: Jacobian condition {v.worst:.4g} above {lim.condition_max:g}",
        "POINTING": f"boresight error {v.worst:.3f} mrad over the eq. (23) budget "
                    f"{config.budget.orientation_rad * 1e3:.4f} mrad (actuators +-{config.actuator_tolerance_m * 1e3:g} mm)",
        "SUN": f"boresight {v.worst:.1f} deg from the Sun, inside the {station.sun_exclusion_deg:g} deg exclusion",
    }[v.kind]
    return f"{v.kind} {where}: {text}, for {seconds:.3f} s ({v.samples} samples)"


def _events(pass_, trajectory, violations, station):
    events = [
        Event(utc_ns(pass_.rise_utc), "INFO", f"rise above {station.elevation_mask_deg:g} deg"),
        Event(int(trajectory.time_ns[0]), "INFO", "entering the workspace: tracking starts"),
        Event(utc_ns(pass_.culmination_utc), "INFO", f"culmination at {pass_.max_elevation_deg:.2f} deg elevation"),
        Event(int(trajectory.time_ns[-1]), "INFO", "leaving the workspace: tracking ends"),
        Event(utc_ns(pass_.set_utc), "INFO", f"set below {station.elevation_mask_deg:g} deg"),
    ]
    for v in violations:
        level = "WARNING" if v.kind == "SUN" else "ERROR"
        events.append(Event(v.start_ns, level, f"{v.kind} {'leg ' + str(v.leg) if v.leg else 'pose'} begins"
                                                 f" (worst {v.worst:.4g} {v.unit}, {v.samples} samples)"))
        events.append(Event(v.end_ns, level, f"{v.kind} {'leg ' + str(v.leg) if v.leg else 'pose'} ends"))
    events.sort(key=lambda e: e.time_ns)
    return events


def _iso(ns):
    seconds, nanos = divmod(int(ns), 1_000_000_000)
    when = UNIX_EPOCH + dt.timedelta(seconds=seconds)
    return when.strftime("%Y-%m-%dT%H:%M:%S.") + f"{nanos // 1_000_000:03d}Z"


def _extreme(values, time_ns, unit_scale=1.0, smallest=False):
    """``{"value", "leg", "time_utc"}`` of the largest (or smallest) element of ``values`` (N,) or (N, 6)."""
    v = np.asarray(values, dtype=float)
    flat = int(np.argmin(v) if smallest else np.argmax(v))
    row, leg = (divmod(flat, v.shape[1]) if v.ndim == 2 else (flat, None))
    out = {"value": float(v.reshape(-1)[flat] * unit_scale), "time_utc": _iso(time_ns[row])}
    if leg is not None:
        out["leg"] = int(leg) + 1
    if not math.isfinite(out["value"]):
        out["value"] = None
    return out


def summarize(plan, config, station, element_set):
    """Return the pass summary: what the operator reads before the night, as one JSON-able dict."""
    from .render import pass_record

    t, p = plan.trajectory, plan.pass_
    limits = config.limits
    stroke_margin = np.minimum(t.length_m - limits.stroke_min_m, limits.stroke_max_m - t.length_m)
    q = rotation_matrix(t.alpha_rad[:1], t.beta_rad[:1], plan.convention)
    counts = {}
    for v in plan.violations:
        counts[v.kind] = counts.get(v.kind, 0) + 1
    warnings = list(plan.warnings)
    singular = [v for v in plan.violations if v.kind == "SINGULAR"]
    if singular:
        worst = max(v.worst for v in singular)
        warnings.append(
            f"the trajectory passes near singular poses of this hexapod ({len(singular)} stretch(es), Jacobian "
            f"condition up to {worst:.3g} > {limits.condition_max:g}): legs cannot hold the platform's attitude "
            "there; consider the other orientation convention, another home position, or a mount yaw")
    if any(v.kind == "POINTING" for v in plan.violations):
        warnings.append(f"the actuator tolerance of +-{config.actuator_tolerance_m * 1e3:g} mm gives a boresight error "
                        f"over the eq. (23) budget of {plan.orientation_budget_rad * 1e3:.4f} mrad in places")
    for kind in ("STROKE", "SPEED", "ACCELERATION", "TILT"):
        if counts.get(kind):
            warnings.append(f"{kind.lower()} limit violated ({counts[kind]} stretch(es))")
    if any(v.kind == "SUN" for v in plan.violations):
        warnings.append(f"the boresight comes within the {station.sun_exclusion_deg:g} deg Sun exclusion")
    sun_min = float(np.degrees(t.sun_separation_rad.min()))
    return {
        "satellite": p.satellite,
        "catalog_number": p.catalog_number,
        "element_set_epoch_utc": element_set.epoch_utc.strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z",
        "station": station.name,
        "pass": pass_record(None, p),
        "orientation": plan.convention.value,
        "tracked": {"start_utc": _iso(t.time_ns[0]), "end_utc": _iso(t.time_ns[-1]),
                    "duration_s": (int(t.time_ns[-1]) - int(t.time_ns[0])) / 1e9, "samples": len(t),
                    "rate_hz": plan.rate_hz},
        "entry_pose": {"time_utc": _iso(t.time_ns[0]), "alpha_rad": float(t.alpha_rad[0]),
                       "beta_rad": float(t.beta_rad[0]), "yaw_rad": float(t.yaw_rad[0]),
                       "position_m": [float(v) for v in t.position_m],
                       "boresight_base": [float(v) for v in q[0, :, 2]],
                       "length_mm": [float(v) for v in t.length_m[0] * 1e3]},
        "max_leg_speed_mm_s": _extreme(np.abs(t.velocity_m_s), t.time_ns, 1e3),
        "max_leg_acceleration_mm_s2": _extreme(np.abs(t.acceleration_m_s2), t.time_ns, 1e3),
        "max_envelope_worst_mm": _extreme(t.worst_m, t.time_ns, 1e3),
        "max_envelope_rss_mm": _extreme(t.rss_m, t.time_ns, 1e3),
        "min_stroke_margin_mm": _extreme(stroke_margin, t.time_ns, 1e3, smallest=True),
        "min_sun_separation_deg": sun_min,
        "sun_margin_deg": sun_min - station.sun_exclusion_deg,
        "max_jacobian_condition": _extreme(t.condition, t.time_ns),
        "max_pointing_error_mrad": _extreme(t.pointing_error_rad, t.time_ns, 1e3),
        "orientation_budget_mrad": plan.orientation_budget_rad * 1e3,
        "actuator_tolerance_mm": config.actuator_tolerance_m * 1e3,
        "violations": [{"kind": v.kind, "leg": v.leg or None, "start_utc": _iso(v.start_ns), "end_utc": _iso(v.end_ns),
                        "samples": v.samples, "worst": v.worst, "unit": v.unit,
                        "description": describe_violation(v, config, station)} for v in plan.violations],
        "violation_count": sum(1 for v in plan.violations if v.kind != "SUN"),
        "warnings": warnings,
        "interpolation": plan.interpolation,
    }
