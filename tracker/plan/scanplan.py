"""The acquire phase of a plan: the open-loop region at the start of tracking, and the scan superimposed on the
first tracked samples within the legs' limits.

:func:`plan_acquisition` is called by :func:`tracker.plan.trajectory.plan_pass` once the park, approach,
track and return are laid out (:mod:`tracker.plan.motion`). At the first tracked sample (the entry) it
finds the **open-loop region**: the k-sigma ellipse of the orbit's error on the sky with the Earth
orientation's (:func:`~tracker.plan.acquisition.sky_uncertainty`,
:func:`~tracker.plan.acquisition.region_semi_axes_rad`), widened by the platform geometry's worst case (the
pointing budget's terms). When it does not fit half the camera's field of view, a **scan** is designed
(:func:`~tracker.plan.scan.design_scan`) for the largest region over the samples the scan will take, within

- the **legs' share** of each limit: the scan's angular speed may use ``(0.9 v_max - v_track) / G`` and its
  acceleration ``(0.9 a_max - a_track) / G``, with ``v_track``, ``a_track`` the largest leg speed and
  acceleration of the tracked samples it overlays and ``G`` the largest rate of a leg's length per radian
  of offset (central differences of the inverse kinematics, every leg, both sky axes);
- a heading rate of ``2 pi rate / 20``: at least 20 setpoints per turn of the path, so that the cubic the
  controller executes follows it.

When ``acquisition.enabled``, the offsets at the samples of the scan turn each commanded direction
(:func:`~tracker.plan.acquisition.offset_directions`) and the platform angles are those of the turned
directions; those samples become the ``acquire`` phase. The leg lengths are then checked as the re-check
before motion will check them (:func:`tracker.plan.recheck.cubic_flags`: stroke, speed and acceleration of
the controller's cubic) and against 0.9 of the speed and acceleration limits on the plan's own
finite-difference rates: where a leg would break one, the scan is slowed down (speed x 0.85,
acceleration x 0.85^2) and laid again, never the limits raised.
"""

from dataclasses import dataclass
import math

import numpy as np

from tracker.hexapod.attitude import angles_from_direction, rotation_matrix
from tracker.hexapod.kinematics import leg_lengths_m
from tracker.plan.acquisition import (
    line_of_sight_rate,
    max_element_set_age_days,
    max_ephemeris_sigma_m,
    offset_directions,
    region_semi_axes_rad,
    sky_frame,
    sky_uncertainty,
)
from tracker.plan.motion import LIMIT_MARGIN, PHASES, Phase
from tracker.plan.scan import (
    MAX_REGION_RAD,
    SAMPLES_PER_TURN,
    Ellipse,
    ScanLimits,
    design_scan,
    shortest_scan_s,
)

SLOWER = 0.85  # each slow-down of a scan that breaks a limit
SLOWDOWNS = 16  # at most (0.85^16 = 7 % of the speed)
SPAN_STEP_S = 0.5  # the region and the legs' sensitivity are sampled this often over the scan's samples
OFFSET_STEP_RAD = 1e-4  # the central differences of the legs' sensitivity to an offset


@dataclass(frozen=True)
class ScanWindow:
    """What :func:`plan_acquisition` needs of a plan being made (arrays over the tracked window's samples).

    ``sky_at(index)`` returns ``(line_of_sight, pointing)`` of tracked samples ``index``; ``geometry_at(alpha,
    beta)`` the pointing budget's platform-geometry term ``(N,)`` (rad) at poses; ``earth_orientation_rad`` the
    budget's Earth-orientation term of the tracked samples from the entry on.
    """

    rate_hz: float
    hexapod: object
    station: object
    orbit_model: object
    epoch_offset_days: float
    alpha_rad: np.ndarray  # (M,) the tracked window's commanded angles
    beta_rad: np.ndarray
    time_ns: np.ndarray  # (M,)
    entry: int  # the first tracked sample the approach reaches (Timeline.track_skipped)
    timeline: object  # tracker.plan.motion.Timeline
    sky_at: object
    geometry_at: object
    earth_orientation_rad: np.ndarray  # (M - entry,)
    ages: bool = True  # the orbit source is an element set whose age the orbit model reads (an OEM's is not)


@dataclass(frozen=True)
class AcquirePlan:
    """The acquisition at the start of tracking: the open-loop region, the scan (if one is needed), and where
    the scan is in the trajectory (if it was laid there)."""

    settings: object  # tracker.plan.acquisition.AcquisitionSettings
    entry_ns: int
    region: Ellipse  # the open-loop k-sigma region at the entry
    orbit_sigma_rad: tuple  # (major, minor) 1 sigma of the orbit's error on the sky at the entry
    earth_orientation_rad: float
    geometry_rad: float
    age_days: float
    range_m: float
    fits_open_loop: bool
    max_age_days: float  # None for an ephemeris
    max_ephemeris_sigma_m: float
    scan: object = None  # tracker.plan.scan.Scan: designed whenever the region exceeds the field of view
    coverage: object = None  # tracker.plan.scan.Coverage of the scan's frames
    slowdowns: int = 0
    reason: str = None  # why no scan is in the trajectory although acquisition.enabled asks for one
    start: int = None  # the trajectory's index of the first acquire sample (None: none)
    offsets_rad: np.ndarray = None  # (n, 2) along, cross at the acquire samples
    centre_enu: np.ndarray = None  # (n, 3) the predicted commanded direction
    along: np.ndarray = None  # (n, 3) its sky frame
    cross: np.ndarray = None

    @property
    def planned(self):
        return self.start is not None

    @property
    def samples(self):
        return 0 if self.offsets_rad is None else len(self.offsets_rad)


def _angles(direction_enu, station, reference_alpha_rad):
    return angles_from_direction(direction_enu @ station.base_from_enu().T, reference_alpha_rad=reference_alpha_rad)


def _legs(alpha, beta, hexapod):
    position = np.broadcast_to(np.asarray(hexapod.geometry.home_position_m, dtype=float), (len(alpha), 3))
    return leg_lengths_m(position, rotation_matrix(alpha, beta, hexapod.convention), hexapod.geometry)


def _region(w, index, k):
    """The open-loop region at tracked samples ``index``: ``(line_of_sight, SkyUncertainty, geometry, eop,
    major, minor, orientation)`` (rad; the k-sigma semi-axes widened by the geometry term)."""
    g, p = w.sky_at(index)
    unc = sky_uncertainty(g, p.commanded_enu, w.station, w.orbit_model, w.epoch_offset_days)
    geometry = w.geometry_at(w.alpha_rad[index], w.beta_rad[index])
    eop = w.earth_orientation_rad[index - w.entry]
    return (g, unc, geometry, eop) + tuple(region_semi_axes_rad(unc.orbit_covariance_rad2, eop, geometry, k))


def _span(w, samples):
    """Tracked indices every :data:`SPAN_STEP_S` over ``samples`` samples from the entry (and the last)."""
    last = min(w.entry + max(samples, 1), len(w.time_ns)) - 1
    step = max(1, int(round(SPAN_STEP_S * w.rate_hz)))
    index = np.arange(w.entry, last + 1, step)  # ascending, ending at or before last
    return index if index[-1] == last else np.append(index, last)  # np.unique's, without its import of numpy.ma


def legs_share(hexapod, station, commanded_enu, rate_enu, track_alpha_rad, track_beta_rad, rate_hz,
               offset_step_rad=OFFSET_STEP_RAD):
    """Return the :class:`~tracker.plan.scan.ScanLimits` the legs leave a scan about a track (module docstring),
    or None when the track itself uses up a limit.

    ``commanded_enu`` ``(M, 3)`` and ``rate_enu`` ``(M, 3)`` (rad/s): directions of the track where the legs'
    sensitivity to an offset is taken, and their rates (:func:`~tracker.plan.acquisition.sky_frame`);
    ``track_alpha_rad``, ``track_beta_rad`` ``(K,)``: the platform angles of the consecutive track samples the scan
    overlays at ``rate_hz`` (their own leg speeds and accelerations by finite differences; the first one's
    alpha chooses the branch of the offset directions' angles). A live loop scanning again about a new centre
    calls it with the directions and angles it is about to command.
    """
    limits = hexapod.limits
    legs = _legs(np.asarray(track_alpha_rad, dtype=float), np.asarray(track_beta_rad, dtype=float), hexapod)
    h = 1.0 / rate_hz
    velocity = np.gradient(legs, h, axis=0, edge_order=2) if len(legs) > 2 else np.zeros_like(legs)
    acceleration = np.gradient(velocity, h, axis=0, edge_order=2) if len(legs) > 2 else np.zeros_like(legs)
    along, cross = sky_frame(commanded_enu, rate_enu)
    rows = []
    for axis in (along, cross):
        plus = _angles(commanded_enu + math.tan(offset_step_rad) * axis, station, float(track_alpha_rad[0]))
        minus = _angles(commanded_enu - math.tan(offset_step_rad) * axis, station, float(track_alpha_rad[0]))
        rows.append((_legs(*plus, hexapod) - _legs(*minus, hexapod)) / (2.0 * offset_step_rad))
    sensitivity = float(np.max(np.hypot(rows[0], rows[1])))  # m/rad: the largest leg rate per rad of offset
    speed = (LIMIT_MARGIN * limits.speed_max_m_s - float(np.max(np.abs(velocity)))) / sensitivity
    accel = (LIMIT_MARGIN * limits.acceleration_max_m_s2 - float(np.max(np.abs(acceleration)))) / sensitivity
    if speed <= 0.0 or accel <= 0.0:
        return None
    return ScanLimits(speed, accel, 2.0 * math.pi * rate_hz / SAMPLES_PER_TURN)


def scan_limits(w, index):
    """:func:`legs_share` over tracked samples ``index`` of a :class:`ScanWindow` (and the samples between)."""
    first, last = int(index[0]), int(index[-1])
    lo, hi = max(first - 2, 0), min(last + 3, len(w.time_ns))
    g, p = w.sky_at(index)
    return legs_share(w.hexapod, w.station, p.commanded_enu, line_of_sight_rate(g.position_enu_m, g.velocity_enu_m_s),
                      w.alpha_rad[lo:hi], w.beta_rad[lo:hi], w.rate_hz)


def _lay(w, scan):
    """The angles of the acquire samples with the scan's offsets, and the offsets, centres and frames."""
    n = max(1, math.ceil(scan.duration_s * w.rate_hz - 1e-9))
    index = np.arange(w.entry, w.entry + n)
    g, p = w.sky_at(index)
    along, cross = sky_frame(p.commanded_enu, line_of_sight_rate(g.position_enu_m, g.velocity_enu_m_s))
    offsets = scan.offsets(np.arange(n) / w.rate_hz)
    alpha, beta = _angles(offset_directions(p.commanded_enu, along, cross, offsets), w.station,
                          w.alpha_rad[w.entry])
    return alpha, beta, offsets, p.commanded_enu, along, cross


def _breaks_limits(w, start, alpha, beta):
    """Whether the legs of the timeline with ``alpha``, ``beta`` laid from trajectory index ``start`` break a
    limit there: the controller's cubic (the re-check's stroke, speed and acceleration) or 0.9 of the speed
    and acceleration limits on the plan's finite-difference rates."""
    from tracker.plan.recheck import cubic_flags
    from tracker.plan.trajectory import _derivatives

    line, limits = w.timeline, w.hexapod.limits
    n = len(alpha)
    lo, hi = max(start - 4, 0), min(start + n + 4, len(line.index))
    a, b = line.alpha_rad[lo:hi].copy(), line.beta_rad[lo:hi].copy()
    a[start - lo:start - lo + n], b[start - lo:start - lo + n] = alpha, beta
    legs = _legs(a, b, w.hexapod)
    velocity, acceleration = _derivatives(legs, w.rate_hz)
    time_ns = np.rint(line.index[lo:hi] * (1e9 / w.rate_hz)).astype(np.int64)
    flags = cubic_flags(time_ns, legs, velocity, limits)
    rows = slice(max(start - lo - 1, 0), min(start - lo + n + 1, len(legs)))
    return bool(np.any(flags[rows]) or np.max(np.abs(velocity[rows])) > LIMIT_MARGIN * limits.speed_max_m_s
                or np.max(np.abs(acceleration[rows])) > LIMIT_MARGIN * limits.acceleration_max_m_s2)


def plan_acquisition(settings, w):
    """Return ``(AcquirePlan, angles)`` of a plan's :class:`ScanWindow` for
    :class:`~tracker.plan.acquisition.AcquisitionSettings` (module docstring): ``angles`` the ``(alpha, beta)``
    of the acquire samples when the scan is laid in the trajectory, else None."""
    k = settings.k_sigma
    g, unc, geometry, eop, major, minor, angle = _region(w, np.array([w.entry]), k)
    region = Ellipse(float(major[0]), float(minor[0]), float(angle[0]), k)
    orbit_major, orbit_minor, _ = region_semi_axes_rad(unc.orbit_covariance_rad2, np.zeros(1), np.zeros(1), 1.0)
    model = w.orbit_model
    age = None if not w.ages or hasattr(model, "covariance_rtn_m2") else max_element_set_age_days(
        model, unc.projection[0], float(eop[0]), float(geometry[0]), settings)
    base = dict(settings=settings, entry_ns=int(w.time_ns[w.entry]), region=region,
                orbit_sigma_rad=(float(orbit_major[0]), float(orbit_minor[0])), earth_orientation_rad=float(eop[0]),
                geometry_rad=float(geometry[0]), age_days=float(unc.age_days[0]),
                range_m=float(np.linalg.norm(g.position_enu_m[0])),
                fits_open_loop=bool(region.semi_major_rad <= settings.fov_rad / 2.0), max_age_days=age,
                max_ephemeris_sigma_m=max_ephemeris_sigma_m(unc.projection[0], float(eop[0]), float(geometry[0]),
                                                             settings))
    if base["fits_open_loop"]:
        return AcquirePlan(**base), None
    # the scan: for the largest region over the samples it takes, within the legs' share over them
    samples, scan = 1, None
    for _ in range(4):  # the region grows as the scan lengthens (the range shrinks towards culmination)
        index = _span(w, samples)
        limits = scan_limits(w, index)
        if limits is None:
            return AcquirePlan(**base, reason="the track itself uses up the legs' speed or acceleration limit "
                                              "where the scan would be"), None
        _, _, _, _, major, minor, angle = _region(w, index, k)
        widest = Ellipse(float(np.max(major)), float(np.max(minor)), float(angle[int(np.argmax(major))]), k)
        scan = design_scan(widest, settings, limits)
        if scan is None:
            return AcquirePlan(**base, reason=(
                f"no scan is designed for a region of {2e3 * widest.semi_major_rad:.0f} x "
                f"{2e3 * widest.semi_minor_rad:.0f} mrad: " + (
                    f"wider than {2e3 * MAX_REGION_RAD:.0f} mrad" if widest.semi_major_rad > MAX_REGION_RAD else
                    f"it would take at least {shortest_scan_s(widest, settings, limits):.0f} s"))), None
        needed = math.ceil(scan.duration_s * w.rate_hz) + 1
        if needed <= samples:
            break
        samples = needed
    room = len(w.time_ns) - w.entry - 3  # samples of the tracked window from the entry, a few left to track

    def fits(candidate):
        return math.ceil(candidate.duration_s * w.rate_hz - 1e-9) <= room

    if not settings.enabled or not fits(scan):
        reason = None if not settings.enabled else (
            f"the scan ({scan.duration_s:.1f} s) is longer than the tracked window from its entry "
            f"({room / w.rate_hz:.1f} s)")
        return AcquirePlan(**base, scan=scan, coverage=scan.coverage(), reason=reason), None
    start = w.timeline.track.start
    for slowdowns in range(SLOWDOWNS + 1):
        alpha, beta, offsets, centre, along, cross = _lay(w, scan)
        if not _breaks_limits(w, start, alpha, beta):
            return (AcquirePlan(**base, scan=scan, coverage=scan.coverage(), slowdowns=slowdowns, start=start,
                                offsets_rad=offsets, centre_enu=centre, along=along, cross=cross), (alpha, beta))
        slower = design_scan(scan.ellipse, settings, scan.limits.slower(SLOWER))
        if slower is None or not fits(slower):
            return AcquirePlan(**base, scan=scan, coverage=scan.coverage(), slowdowns=slowdowns,
                               reason="the scan slowed down to the legs' limits is longer than the tracked window "
                                      f"from its entry ({room / w.rate_hz:.1f} s)"), None
        scan = slower
    return AcquirePlan(**base, scan=scan, coverage=scan.coverage(), slowdowns=SLOWDOWNS,
                       reason=f"slowed down {SLOWDOWNS} times (to {SLOWER ** SLOWDOWNS:.0%} of its speed), the scan "
                              "still breaks a leg's limit"), None


def with_acquire_phase(timeline, acquire, angles):
    """Return the :class:`~tracker.plan.motion.Timeline` with the acquire samples' angles and phase."""
    from dataclasses import replace

    start, n = acquire.start, acquire.samples
    alpha, beta, phase = timeline.alpha_rad.copy(), timeline.beta_rad.copy(), timeline.phase.copy()
    alpha[start:start + n], beta[start:start + n] = angles
    phase[start:start + n] = PHASES.index(Phase.ACQUIRE)
    return replace(timeline, alpha_rad=alpha, beta_rad=beta, phase=phase)
