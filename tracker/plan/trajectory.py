"""One pass -> the commanded leg trajectory with its error envelopes, limit flags and events.

Where the sky side and the hexapod side meet: wires the stages (line of sight -> pointing -> the
platform angles of the commanded direction -> kinematics -> envelopes -> limits) for one pass into
arrays. No file I/O and no printing: :mod:`tracker.record` writes the result, and :mod:`tracker.cli`
prints its summary.

Time: every sample time is an integer number of nanoseconds of UTC since the Unix epoch (the
MCAP ``log_time``), on a grid ``k / rate`` seconds from a whole UTC second (``origin_utc``), so the
same inputs give the same samples. The commanded trajectory covers the trackable window (the
boresight within the tilt limit); the pass from rise to set is sampled at ``geometry_rate_hz`` for
``/pass/geometry``, flagged ``tracked`` inside the window.
"""

from dataclasses import dataclass, fields, replace
import datetime as dt
import enum
import math

import numpy as np

from tracker.exceptions import PassError
from tracker.hexapod.attitude import Convention, rotation_matrix
from tracker.hexapod.limits import Violation, joint_flags, leg_flags, pose_flags, within_limits
from tracker.hexapod.posework import pose_work
from tracker.plan.budget import (
    calibrated_covariance,
    calibrated_geometry_error_rad,
    concatenate,
)
from tracker.plan.heap import release_freed_memory
from tracker.plan.motion import PHASES, Phase, timeline
from tracker.plan.passtrack import PassTrack, boresight_sun_separation, pass_track
from tracker.plan.skywindow import (
    platform_angles,  # noqa: F401 (its home was here: campaign.judge imports it)
    tracked_sky,
)
from tracker.plan.violations import find_violations
from tracker.settings import check, setting
from tracker.sky.orbit import INTERPOLATION_METHOD, coarse_knots, interpolate_line_of_sight, sample_line_of_sight
from tracker.sky.pointing import pointing
from tracker.timeutil import iso_ns, utc_ns

CHUNK_SAMPLES = 20_000  # poses per job of the pool (the pose work runs on them block by block)
FLAG_ROWS = 65536  # samples at a time of the leg flags' limit checks
PENDING_CHUNKS = 3  # chunks whose results wait in the pool at most (their arrays are copied out as they finish)


class Encoding(enum.Enum):
    """How the recording's messages are encoded (``[plan] encoding``; see tracker.record.channels)."""

    JSON = "json"
    PROTOBUF = "protobuf"


@dataclass(frozen=True)
class PlanSettings:
    """Sampling of a planned pass: ``[plan]``."""

    rate_hz: float = setting(50.0, low=0.0, open_low=True, high=10_000.0, doc="trajectory samples per second")
    geometry_step_s: float = setting(1.0, low=0.0, open_low=True, high=10.0,
                                     doc="Skyfield step; finer samples are interpolated (see tracker.sky.orbit)")
    scene_rate_hz: float = setting(10.0, low=0.0, open_low=True, high=100.0,
                                   doc="rate of /tf and /hexapod/scene in the MCAP file")
    geometry_rate_hz: float = setting(10.0, low=0.0, open_low=True, high=1000.0,
                                      doc="rate of /pass/geometry and /satellite/location, rise to set")
    park_alpha_rad: float = setting(0.0, key="park_alpha_deg", scale=math.pi / 180.0, low=-360.0, high=360.0,
                                    doc="alpha of the park pose (beta = 0; it matters only in the paper convention)")
    approach_before_rise: bool = setting(False, doc="let the approach from park start before the satellite rises")
    encoding: Encoding = setting(Encoding.JSON, doc="message encoding of the MCAP file: json (jsonschema schemas) or "
                                                    "protobuf (Foxglove's and tracker's own protobuf schemas)")

    def __post_init__(self):
        check(self)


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
    """The commanded samples from rise to set: park, approach, the tracked window, return, park.

    Arrays have time on axis 0; SI units. ``phase`` holds the :data:`~tracker.plan.motion.PHASES` code of
    each sample and ``track`` the slice of the tracked window's samples.
    """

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
    base_joint_angle_rad: np.ndarray  # (N, 6) leg to its base joint's axis (tracker.hexapod.joints)
    platform_joint_angle_rad: np.ndarray  # (N, 6) leg to its platform joint's axis
    nearest_leg_m: np.ndarray  # (N, 6) from each leg's axis to the nearest other leg's
    platform_joint_height_m: np.ndarray  # (N, 6) platform joints above the base plane
    phase: np.ndarray  # (N,) int8: index into tracker.plan.motion.PHASES
    track: slice  # the samples of the tracked window

    @property
    def within_limits(self):
        """(N, 6) bool: no limit of the leg, and none of the pose, violated (Sun is only a warning)."""
        return within_limits(self.leg_flags, self.pose_flags)

    def tracked(self):
        """Return the trajectory of the tracked window's samples only (the pointing budget's samples)."""
        n = len(self.time_ns)
        arrays = {f.name: getattr(self, f.name)[self.track] for f in fields(self)
                  if isinstance(getattr(self, f.name), np.ndarray) and len(getattr(self, f.name)) == n
                  and f.name != "position_m"}
        return replace(self, track=slice(0, self.track.stop - self.track.start), **arrays)

    def __len__(self):
        return len(self.time_ns)


@dataclass(frozen=True)
class Event:
    """Something that happens at one time: a pass event, a limit violation, a warning."""

    time_ns: int
    level: str  # "INFO", "WARNING", "ERROR"
    message: str


@dataclass(frozen=True)
class Plan:
    """Everything a pass plan produced."""

    pass_: object  # tracker.sky.passes.Pass
    origin_utc: dt.datetime
    rate_hz: float
    convention: Convention
    trajectory: Trajectory
    track: PassTrack
    events: list
    violations: list
    orientation_budget_rad: float
    interpolation: str
    budget: object = None  # tracker.plan.budget.PointingBudget, aligned with the trajectory's tracked samples
    motion: object = None  # tracker.plan.motion.Timeline: the approach and the return
    acquisition: object = None  # tracker.plan.scanplan.AcquirePlan: the open-loop region, the scan (the acquire phase)


def _derivatives(values, rate_hz):
    """Return first and second time derivatives of ``values`` ``(N, ...)`` sampled at ``rate_hz``.

    Central differences, second order everywhere (one-sided at the ends).
    """
    if len(values) < 3:
        zero = np.zeros_like(values)
        return zero, zero
    h = 1.0 / rate_hz
    # np.gradient's and the second difference's arithmetic, in place (no (N, 6) temporaries: 37 MB each at
    # 1 kHz): the same operations in the same order, so the same doubles
    first = np.empty_like(values)
    np.subtract(values[2:], values[:-2], out=first[1:-1])
    first[1:-1] /= 2.0 * h
    first[0] = np.gradient(values[:3], h, axis=0, edge_order=2)[0]
    first[-1] = np.gradient(values[-3:], h, axis=0, edge_order=2)[-1]
    second = np.empty_like(values)
    inner = second[1:-1]
    np.multiply(values[1:-1], 2.0, out=inner)
    np.subtract(values[2:], inner, out=inner)
    inner += values[:-2]
    inner /= h**2
    second[0], second[-1] = second[1], second[-2]
    if len(values) >= 4:
        second[0] = (2 * values[0] - 5 * values[1] + 4 * values[2] - values[3]) / h**2
        second[-1] = (2 * values[-1] - 5 * values[-2] + 4 * values[-3] - values[-4]) / h**2
    return first, second


def _pose_chunk(alpha, beta, position, hexapod, geometry_covariance=None):
    """IK, envelopes, conditioning, the actuator and the geometry pointing errors and the joints for one chunk.

    :func:`~tracker.hexapod.posework.pose_work` (the lengths bit for bit those of
    :func:`~tracker.hexapod.envelopes.sensitivities`). ``geometry_covariance`` ``(47, 47)``: a calibration's
    posterior (the mount's block in base axes), whose k-sigma boresight error replaces the ``[error_budget]``'s
    (:func:`~tracker.plan.budget.calibrated_geometry_error_rad`).
    """
    geometry = hexapod.geometry
    work = pose_work(alpha, beta, position, hexapod, geometry_error=geometry_covariance is None)
    geometry_error = work.geometry_error_rad
    if geometry_covariance is not None:
        q = rotation_matrix(alpha, beta, hexapod.convention)
        geometry_error = calibrated_geometry_error_rad(np.broadcast_to(position, (len(q), 3)), q, geometry,
                                                       geometry_covariance, hexapod.calibration.budget_sigma)
    state = work.joints
    joints = np.stack([state.base_angle_rad, state.platform_angle_rad, state.nearest_leg_m,
                       state.platform_joint_height_m])  # base angle, platform angle, nearest leg, joint height
    return (work.length_m, work.worst_m, work.rss_m, work.condition, work.pointing_error_rad, geometry_error, joints,
            joint_flags(state, hexapod.limits))


def distinct_poses(alpha_rad, beta_rad):
    """Return ``(work, inverse)``: the samples whose pose differs from the previous sample's, and for every
    sample the row among them that holds its pose (``values[work][inverse] == values``).

    A park stretch holds one pose for minutes (half the samples of a long pass): its pose work is done
    once. The platform's position is the home position throughout, so the angles are the pose.

    >>> work, inverse = distinct_poses(np.array([0.0, 0.0, 0.0, 1.0, 2.0, 2.0]), np.zeros(6))
    >>> work.tolist(), inverse.tolist()
    ([0, 3, 4], [0, 0, 0, 1, 2, 2])
    """
    alpha, beta = np.asarray(alpha_rad), np.asarray(beta_rad)
    new = np.ones(len(alpha), dtype=bool)
    new[1:] = (alpha[1:] != alpha[:-1]) | (beta[1:] != beta[:-1])
    return np.flatnonzero(new), np.cumsum(new) - 1


def plan_pass(observation, pass_, hexapod, pointing_settings, plan_settings, rate_hz=None, interpolate=True,
              progress=None, orbit_model=None, orbit_source=None, acquisition=None):
    """Return the :class:`Plan` of a pass: the trajectory from rise to set (park, approach, the tracked window,
    return, park: :mod:`tracker.plan.motion`), the pass track, and the pointing budget of every tracked sample
    (:mod:`tracker.plan.budget`).

    ``rate_hz`` defaults to ``plan_settings.rate_hz``. ``interpolate=False`` evaluates Skyfield at every
    sample (the reference route; slow). ``progress(fraction)`` is called as the work advances.
    ``orbit_model`` (:class:`~tracker.sky.uncertainty.OrbitUncertaintyModel`, default
    :data:`~tracker.sky.uncertainty.DEFAULT_MODEL`) gives the orbit term; ``orbit_source`` names it.
    ``acquisition`` (:class:`~tracker.plan.acquisition.AcquisitionSettings`): the open-loop region at the start
    of tracking and the scan that searches it (:mod:`tracker.plan.scanplan`), laid as the ``acquire`` phase
    when its ``enabled``; None: neither.
    """
    from tracker.sky.earth import Status, mjd_of
    from tracker.sky.uncertainty import DEFAULT_MODEL

    rate_hz = plan_settings.rate_hz if rate_hz is None else rate_hz
    station = observation.station
    limits = hexapod.limits
    if not pass_.trackable:
        raise PassError(f"the pass rising {pass_.rise_utc:%Y-%m-%dT%H:%M:%SZ} (max elevation "
                        f"{pass_.max_elevation_deg:.1f} deg) never enters the workspace (beta <= "
                        f"{math.degrees(limits.beta_max_rad):g} deg)")
    origin = pass_.rise_utc.replace(microsecond=0)
    offsets, time_ns = sample_grid(origin, pass_.trackable_start_utc, pass_.trackable_end_utc, rate_hz)
    if len(offsets) < 3:
        raise PassError(f"the trackable window {pass_.trackable_start_utc:%H:%M:%S.%f}Z-"
                        f"{pass_.trackable_end_utc:%H:%M:%S.%f}Z holds fewer than three samples at {rate_hz:g} Hz")
    step = plan_settings.geometry_step_s
    track_offsets, track_ns = sample_grid(origin, pass_.rise_utc, pass_.set_utc, plan_settings.geometry_rate_hz)
    # one coarse Skyfield run covers the pass and its commanded window
    coarse = (sample_line_of_sight(observation, origin, coarse_knots(np.concatenate([offsets, track_offsets]), step))
              if interpolate else None)
    orbit_model = DEFAULT_MODEL if orbit_model is None else orbit_model
    element_set = observation.target.element_set
    epoch_offset_days = (origin - element_set.epoch_utc).total_seconds() / 86400.0
    sample_mjd = mjd_of(origin) + offsets / 86400.0
    # the tracked window: line of sight, pointing, the platform angles of the commanded direction
    alpha_t, beta_t, sun_t, sky_parts = tracked_sky(observation, origin, coarse, offsets, sample_mjd, hexapod,
                                                    pointing_settings, orbit_model, epoch_offset_days, CHUNK_SAMPLES,
                                                    progress)
    # park, the approach into the window, the return: the whole programme on the same sample grid
    track_index = np.rint(offsets * rate_hz).astype(np.int64)
    rise_index = math.ceil((pass_.rise_utc - origin).total_seconds() * rate_hz - 1e-9)
    set_index = math.floor((pass_.set_utc - origin).total_seconds() * rate_hz + 1e-9)
    line = timeline(track_index, alpha_t, beta_t, rise_index, set_index, rate_hz, hexapod,
                    plan_settings.park_alpha_rad, plan_settings.approach_before_rise)
    skipped = line.track_skipped
    position = np.asarray(hexapod.geometry.home_position_m, dtype=float)
    acquire = None
    if acquisition is not None:
        acquire, line = _acquire(acquisition, observation, origin, coarse, interpolate, offsets, time_ns, alpha_t,
                                 beta_t, line, sky_parts, hexapod, position, pointing_settings, orbit_model,
                                 epoch_offset_days, rate_hz)
    alpha, beta, phase = line.alpha_rad, line.beta_rad, line.phase
    offsets_all = line.index / rate_hz
    time_all = utc_ns(origin) + np.rint(line.index * (1e9 / rate_hz)).astype(np.int64)
    side = {}  # what the main thread computes while the pool does the pose work (none of it depends on it)

    def sun_separation():
        boresight_sun = boresight_sun_separation(observation, origin, coarse, offsets_all, alpha, beta, station,
                                                  interpolate)
        sun_sep = boresight_sun.copy()
        sun_sep[line.track] = sun_t[skipped:]  # the commanded direction itself while tracking
        if acquire is not None and acquire.planned:  # the scanned boresight while scanning
            scanned = slice(acquire.start, acquire.start + acquire.samples)
            sun_sep[scanned] = boresight_sun[scanned]
        side["sun_sep"] = sun_sep

    def track_of_pass():
        side["track"] = pass_track(observation, origin, coarse, track_offsets, track_ns, pointing_settings,
                                    time_all[line.track])

    side_work = [sun_separation, track_of_pass]
    position = np.asarray(hexapod.geometry.home_position_m, dtype=float)
    geometry_covariance, geometry_source = calibrated_covariance(hexapod.calibration, station)
    work, inverse = distinct_poses(alpha, beta)
    work_alpha, work_beta = alpha[work], beta[work]
    n, total = len(work), len(alpha)
    # every sample's arrays, written at the first sample of its distinct pose (contiguous runs: slices), the
    # repeats of a pose copied after: no second set of arrays of the distinct poses (at 1 kHz, 300 MB)
    length, worst, rss = np.empty((total, 6)), np.empty((total, 6)), np.empty((total, 6))
    condition, error, geometry_error = np.empty(total), np.empty(total), np.empty(total)
    base_angle, platform_angle, nearest, height = (np.empty((total, 6)) for _ in range(4))
    # the leg flags: the joints' bits, the length, speed and acceleration bits OR-ed in below (int16 holds every
    # Violation bit: 2**11 is the highest; the values written are the same integers)
    legs = np.empty((total, 6), dtype=np.int16)
    # The pose work of a chunk runs on a pool of two threads: numpy releases the GIL in it, so the two cores
    # share it (benchmarks/bench_plan.py).
    from concurrent.futures import ThreadPoolExecutor

    def collect(part, job):
        rows = work[part]
        if rows[-1] - rows[0] == len(rows) - 1:
            rows = slice(int(rows[0]), int(rows[-1]) + 1)
        (length[rows], worst[rows], rss[rows], condition[rows], error[rows], geometry_error[rows], joints,
         legs[rows]) = job.result()
        base_angle[rows], platform_angle[rows], nearest[rows], height[rows] = joints
        if progress:
            progress(0.3 + 0.6 * part.stop / n)

    with ThreadPoolExecutor(max_workers=2) as pool:
        jobs = []
        for start in range(0, n, CHUNK_SAMPLES):
            part = slice(start, min(start + CHUNK_SAMPLES, n))
            jobs.append((part, pool.submit(_pose_chunk, work_alpha[part], work_beta[part], position, hexapod,
                                           geometry_covariance)))
            while len(jobs) > PENDING_CHUNKS:
                if side_work:  # rather than wait for the chunk (numpy lets the threads run meanwhile)
                    side_work.pop(0)()
                collect(*jobs.pop(0))
        while side_work:
            side_work.pop(0)()
        for part, job in jobs:
            collect(part, job)
    release_freed_memory()
    sun_sep = side["sun_sep"]
    if n < total:  # every sample gets the pose work of its distinct pose
        source = work[inverse]
        repeat = np.flatnonzero(source != np.arange(total))
        source = source[repeat]
        for values in (length, worst, rss, condition, error, geometry_error, base_angle, platform_angle, nearest,
                       height, legs):
            values[repeat] = values[source]
        source = repeat = None
    # the pose work's indexes and the tracked window's angles are done with (at 1 kHz ~50 MB of the peak)
    work = inverse = work_alpha = work_beta = alpha_t = beta_t = sun_t = track_index = None
    sample_mjd = sample_mjd[[skipped, -1]]
    release_freed_memory()  # and the copies' temporaries: before the derivatives' 73 MB at 1 kHz
    velocity, acceleration = _derivatives(length, rate_hz)
    for start in range(0, total, FLAG_ROWS):  # a block at a time: leg_flags's (N, 6) int64 and masks are 37 MB each
        part = slice(start, start + FLAG_ROWS)
        legs[part] |= leg_flags(length[part], velocity[part], acceleration[part], limits).astype(np.int16)
    tilt = beta
    if hexapod.geometry.boresight_rad is not None:  # the tilt limit is the beam's: the boresight's tilt, not z's
        pointed = rotation_matrix(alpha, beta, hexapod.convention) @ hexapod.geometry.boresight()
        tilt = np.arccos(np.clip(pointed[:, 2], -1.0, 1.0))
    poses = pose_flags(tilt, condition, error, hexapod.budget.orientation_rad, sun_sep,
                       math.radians(station.sun_exclusion_deg), limits)
    # The pointing budget and the tilt limit (beta_max, the ITU limit on where an optical link may point) are
    # the tracked window's: the beam is off on the way there and back. The approach ends at the window's first
    # sample with its velocity, inwards, so it tilts a little beyond beta_max just before; the mechanical
    # limits (stroke, joints, collisions, conditioning) hold everywhere.
    poses = np.where(phase == PHASES.index(Phase.TRACK), poses,
                     poses & ~int(Violation.POINTING | Violation.TILT)).astype(np.int16)  # every bit fits, as legs'
    # yaw_rad's values with no copy: alpha itself (paper), or np.zeros, whose pages are mapped only when written
    yaw = alpha if Convention(hexapod.convention) is Convention.PAPER else np.zeros(total)
    trajectory = Trajectory(time_ns=time_all, offset_s=offsets_all, alpha_rad=alpha, beta_rad=beta,
                            yaw_rad=yaw, position_m=position, length_m=length,
                            velocity_m_s=velocity, acceleration_m_s2=acceleration, worst_m=worst, rss_m=rss,
                            condition=condition, pointing_error_rad=error, leg_flags=legs, pose_flags=poses,
                            sun_separation_rad=sun_sep, base_joint_angle_rad=base_angle,
                            platform_joint_angle_rad=platform_angle, nearest_leg_m=nearest,
                            platform_joint_height_m=height, phase=phase, track=line.track)
    sky = {}
    for name in list(sky_parts[0]):  # term by term, each term's chunks dropped once joined: one copy at a time
        sky[name] = np.concatenate([part.pop(name) for part in sky_parts])[skipped:]
        release_freed_memory()  # the chunks (~160 kB each) leave holes in the heap that the joined arrays don't fit
    del sky_parts  # the chunks' terms, now in sky (the budget keeps sky's arrays: one copy of the terms)
    # the geometry term is the tracked window's only: a copy of it, not a view that keeps every sample's
    sky.update(hexapod_actuator_rad=error[line.track], hexapod_geometry_rad=geometry_error[line.track].copy())
    geometry_error = None
    statuses = observation.earth.table.status(sample_mjd)  # at the tracked window's first and last samples
    status = max(statuses, key=lambda st: [Status.MEASURED, Status.PREDICTED, Status.UNKNOWN,
                                           Status.EXTRAPOLATED].index(st))
    source = orbit_source or f"the element set of {pass_.satellite} with the default orbit-uncertainty model"
    budget = concatenate([sky], hexapod.budget.orientation_rad, source, status.value, geometry_source)
    track = side["track"]
    violations = find_violations(trajectory, limits)
    events = _events(pass_, trajectory, violations, station, line, acquire)
    release_freed_memory()  # the limit checks' and the joins' temporaries, before the summary and the writing
    if progress:
        progress(1.0)
    method = INTERPOLATION_METHOD.format(step=step) if interpolate else "Skyfield at every sample"
    return Plan(pass_=pass_, origin_utc=origin, rate_hz=rate_hz, convention=hexapod.convention,
                trajectory=trajectory, track=track, events=events, violations=violations,
                orientation_budget_rad=hexapod.budget.orientation_rad, interpolation=method, budget=budget,
                motion=line, acquisition=acquire)


def _acquire(settings, observation, origin, coarse, interpolate, offsets, time_ns, alpha_t, beta_t, line, sky_parts,
             hexapod, position, pointing_settings, orbit_model, epoch_offset_days, rate_hz):
    """``(AcquirePlan, timeline)``: the acquisition at the start of tracking (:mod:`tracker.plan.scanplan`) and the
    timeline with its acquire phase (unchanged when no scan is laid)."""
    from tracker.plan.scanplan import ScanWindow, plan_acquisition, with_acquire_phase

    def sky_at(index):
        g = (interpolate_line_of_sight(coarse, offsets[index]) if interpolate
             else sample_line_of_sight(observation, origin, offsets[index]))
        return g, pointing(g, observation.station, pointing_settings)

    def geometry_at(alpha, beta):  # the pointing budget's platform-geometry term, as the pose work computes it
        return _pose_chunk(alpha, beta, position, hexapod)[5]

    eop = np.concatenate([part["earth_orientation_rad"] for part in sky_parts])[line.track_skipped:]
    window = ScanWindow(rate_hz=rate_hz, hexapod=hexapod, station=observation.station, orbit_model=orbit_model,
                        epoch_offset_days=epoch_offset_days, alpha_rad=alpha_t, beta_rad=beta_t, time_ns=time_ns,
                        entry=line.track_skipped, timeline=line, sky_at=sky_at, geometry_at=geometry_at,
                        earth_orientation_rad=eop, ages=observation.target.element_set.kind != "OEM")
    acquire, angles = plan_acquisition(settings, window)
    return acquire, (line if angles is None else with_acquire_phase(line, acquire, angles))


def _events(pass_, trajectory, violations, station, line, acquire=None):
    t = trajectory.time_ns
    first, last = line.track.start, line.track.stop - 1
    approach_ns = int(t[first]) - round(line.approach_s * 1e9)
    events = [
        Event(utc_ns(pass_.rise_utc), "INFO", f"rise above {station.elevation_mask_deg:g} deg"),
        Event(approach_ns, "INFO", f"approach from park starts ({line.approach_s:.2f} s to the entry pose)"),
        Event(int(t[first]), "INFO", "entering the workspace: tracking starts"
              + (f" ({line.track_skipped} samples after the window opens: the approach could not start before "
                 "rise)" if line.track_skipped else "")),
        Event(utc_ns(pass_.culmination_utc), "INFO", f"culmination at {pass_.max_elevation_deg:.2f} deg elevation"),
        Event(int(t[last]), "INFO", "leaving the workspace: tracking ends, return to park"),
        Event(int(t[last]) + round(line.return_s * 1e9), "INFO", f"parked ({line.return_s:.2f} s of return)"),
        Event(utc_ns(pass_.set_utc), "INFO", f"set below {station.elevation_mask_deg:g} deg"),
    ]
    if acquire is not None and acquire.planned:
        scan, region = acquire.scan, acquire.scan.ellipse
        coverage, p_detect = acquire.coverage.coverage[-1], acquire.coverage.p_detect[-1]
        events.append(Event(int(t[acquire.start]), "INFO", (
            f"acquire: {scan.pattern.value} scan of the {region.k_sigma:g}-sigma region "
            f"{2e3 * region.semi_major_rad:.2f} x {2e3 * region.semi_minor_rad:.2f} mrad starts "
            f"({scan.duration_s:.2f} s)")))
        events.append(Event(int(t[acquire.start + acquire.samples - 1]), "INFO", (
            f"acquire: scan ends, back on the prediction (covered {100 * coverage:.1f} % of the region, "
            f"P(detect) {p_detect:.4f})")))
    for v in violations:
        level = "WARNING" if v.kind == "SUN" else "ERROR"
        unit = f" {v.unit}" if v.unit else ""
        events.append(Event(v.start_ns, level, f"{v.kind} {v.where} begins ({v.samples} samples to "
                                                 f"{iso_ns(v.end_ns, 3)[11:]})"))
        events.append(Event(v.worst_ns, level, f"{v.kind} {v.where} worst: {v.worst:.4g}{unit}"))
        events.append(Event(v.end_ns, level, f"{v.kind} {v.where} ends"))
    events.sort(key=lambda e: e.time_ns)
    return events
