"""The acquisition scan: a pattern of offsets from the predicted track that searches the uncertainty region.

Everything here is in the **sky frame** of the predicted track (:mod:`tracker.plan.acquisition`): an
offset is ``(along, cross)`` in radians. The region is the k-sigma ellipse of the prediction's error
(:class:`Ellipse`, long along-track); the pattern is built in the ellipse's principal frame (``x`` along
its major axis) and turned into the sky frame.

- **Spiral** (a racetrack spiral): from the predicted direction out along the major axis to
  ``-L`` (``L = A - B``, semi-axes ``A >= B``), back through the centre to ``+L``, then loops of two
  straight passes and two half-circles that move out by one line spacing per half-turn: passes at
  ``y = 0, +D, -D, +2D, -2D, ...`` (``D`` the line spacing), half-circles about ``(L, D/2)`` (radii
  ``D/2, 3D/2, ...``) and ``(-L, 0)`` (radii ``D, 2D, ...``), tangent-continuous. Its passes, ``D``
  apart, cover the stadium of half-width ``B`` about ``[-L, L]``, which contains the ellipse. The most
  probable places are searched first.
- **Raster**: lines along the major axis ``D`` apart, each as long as the ellipse's chord over its band,
  joined by half-circles of radius ``D / 2``; reached from the centre by a straight lead-in.

Both end where the footprints have covered the region (found on a grid, below); then the pattern
returns to the centre along a straight quintic from rest to rest.

**Timing** (time-optimal along the path, e.g. Bobrow, Dubowsky & Gibson, IJRR 4(3) 1985, here on a grid of
arc length): the speed is at most the dwell speed (one frame spacing per frame:
:attr:`~tracker.plan.acquisition.AcquisitionSettings.frame_spacing_rad` x the camera rate), at most the
legs' share (:class:`ScanLimits`), ``sqrt(a_n / kappa)`` on a curve and ``w / kappa`` (``w`` the
heading's rate, so that every turn is followed by enough setpoints); zero at the ends and where the
path reverses or turns a corner. Tangential acceleration ``a/2``, normal ``a sqrt(3)/2`` (their
total ``a``); ``v^2`` is linear in arc length between grid nodes (constant acceleration), the
forward and backward passes a running minimum. The path's time law is then **blended** at both ends
by a quintic time warp (``dtau/dt`` from 0 to 1 and back, its first two derivatives 0), so that the
offsets, their rates and their accelerations start and end at zero: superimposed on the track they
make the leg lengths C2 at the scan's entry and exit, like the approach.

**Coverage and P(detect)**: a frame sees the circle of diameter ``fov`` about its offset. On a grid
of cells over everything the frames can see, each cell's first frame is found (a stencil per frame,
scattered with a running minimum); the coverage after frame ``k`` is the fraction of the k-sigma
ellipse's cells seen, and P(detect) the mass of the Gaussian whose k-sigma ellipse is the region over
the cells seen (``tests/test_scan.py`` checks both against a Monte Carlo).
"""

from dataclasses import dataclass
import functools
import math

import numpy as np

from tracker.plan.acquisition import ScanPattern

BLEND_MIN_S, BLEND_MAX_S = 0.1, 2.0  # the time warp at each end of the scan
SAMPLES_PER_TURN = 20  # setpoints per full turn of the path's heading, at least
GRID_CELLS = 80_000  # the coverage grid's size, about
FINE_SAMPLES = 40_000  # at most, along the path, to find where its band has covered the region
MAX_SCAN_S = 900.0  # no scan is designed that would take longer (a LEO pass lasts minutes)
MAX_REGION_RAD = 0.1  # nor for a region wider (its tangent plane would no longer be the sky)
_WARP_ACCELERATION = 1.2  # the warp raises the acceleration by up to ~15 %: the time law keeps this much in hand
_RETURN_VELOCITY, _RETURN_ACCELERATION = 1.875, 10.0 / math.sqrt(3.0)  # a rest-to-rest quintic's peaks, x h/T, h/T^2


@dataclass(frozen=True)
class Ellipse:
    """The k-sigma uncertainty region on the sky: semi-axes (rad), the major axis's angle from along-track
    towards cross-track (rad, in ``(-pi/2, pi/2]``), and ``k``. P(detect) uses the Gaussian whose k-sigma
    ellipse this is (1 sigma ``semi / k`` along each axis)."""

    semi_major_rad: float
    semi_minor_rad: float
    orientation_rad: float
    k_sigma: float

    @classmethod
    def from_covariance(cls, covariance_rad2, k_sigma, widen_rad=0.0):
        """The k-sigma ellipse of a 2 x 2 sky covariance (along, cross), both semi-axes widened by ``widen_rad``
        (a worst-case term that is not a statistic: the platform geometry)."""
        c = np.asarray(covariance_rad2, dtype=float)
        p, q, s = c[0, 0], 0.5 * (c[0, 1] + c[1, 0]), c[1, 1]
        half_trace, half_gap = 0.5 * (p + s), math.hypot(0.5 * (p - s), q)
        major, minor = math.sqrt(max(half_trace + half_gap, 0.0)), math.sqrt(max(half_trace - half_gap, 0.0))
        angle = 0.5 * math.atan2(2.0 * q, p - s)
        return cls(k_sigma * major + widen_rad, k_sigma * minor + widen_rad, angle, k_sigma)

    @property
    def rotation(self):
        """``(2, 2)``: principal (x along the major axis) -> sky (along, cross)."""
        c, s = math.cos(self.orientation_rad), math.sin(self.orientation_rad)
        return np.array([[c, -s], [s, c]])

    def record(self):
        """JSON-able, in mrad and degrees."""
        return {"semi_major_mrad": self.semi_major_rad * 1e3, "semi_minor_mrad": self.semi_minor_rad * 1e3,
                "region_mrad": [2e3 * self.semi_major_rad, 2e3 * self.semi_minor_rad],
                "orientation_deg": math.degrees(self.orientation_rad), "k_sigma": self.k_sigma}


@dataclass(frozen=True)
class ScanLimits:
    """How fast the offsets may move: speed (rad/s), acceleration (rad/s^2) and the path heading's rate (rad/s)."""

    speed_rad_s: float
    acceleration_rad_s2: float
    turn_rate_rad_s: float

    def slower(self, factor):
        """These limits times ``factor`` (speed), ``factor^2`` (acceleration): the same path, slowed down."""
        return ScanLimits(self.speed_rad_s * factor, self.acceleration_rad_s2 * factor ** 2,
                          self.turn_rate_rad_s * factor)


class _Path:
    """A path of straight lines and circular arcs in the principal frame, evaluated by arc length."""

    def __init__(self):
        self.pieces = []  # (kind, start (2,), direction (2,) or centre (2,), radius, theta0, turn, length, stop)

    def line(self, start, end, stop=False):
        start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
        length = float(np.hypot(*(end - start)))
        if length > 0.0:
            self.pieces.append(("line", start, (end - start) / length, 0.0, 0.0, 0.0, length, stop))

    def arc(self, centre, radius, theta0, theta1, stop=False):
        turn = 1.0 if theta1 > theta0 else -1.0
        start = np.asarray(centre, dtype=float) + radius * np.array([math.cos(theta0), math.sin(theta0)])
        self.pieces.append(("arc", start, np.asarray(centre, dtype=float), radius, theta0, turn,
                            radius * abs(theta1 - theta0), stop))

    def freeze(self):
        kinds = np.array([p[0] == "arc" for p in self.pieces])
        self.arc_ = kinds
        self.start = np.array([p[1] for p in self.pieces])
        self.vector = np.array([p[2] for p in self.pieces])
        self.radius = np.array([p[3] for p in self.pieces])
        self.theta0 = np.array([p[4] for p in self.pieces])
        self.turn = np.array([p[5] for p in self.pieces])
        self.length = np.array([p[6] for p in self.pieces])
        self.stop = np.array([p[7] for p in self.pieces])
        self.s0 = np.concatenate([[0.0], np.cumsum(self.length)[:-1]])
        self.total = float(np.sum(self.length))
        return self

    def _piece(self, s):
        return np.clip(np.searchsorted(self.s0, s, side="right") - 1, 0, len(self.length) - 1)

    def points(self, s):
        """``(N, 2)`` positions at arc lengths ``s`` ``(N,)``."""
        s = np.asarray(s, dtype=float)
        k = self._piece(s)
        u = s - self.s0[k]
        radius = np.where(self.arc_[k], self.radius[k], 1.0)
        theta = self.theta0[k] + self.turn[k] * u / radius
        on_arc = self.vector[k] + radius[:, None] * np.stack([np.cos(theta), np.sin(theta)], 1)
        on_line = self.start[k] + u[:, None] * self.vector[k]
        return np.where(self.arc_[k][:, None], on_arc, on_line)

    def nodes(self, step, end):
        """Arc-length nodes up to ``end``, every piece cut into equal parts of at most ``step``: ``(s, curvature,
        stop)``; a node on a boundary takes the larger curvature of its two sides; ``stop`` where the path
        reverses or turns a corner (and at both ends)."""
        s, curvature, stop = [], [], []
        for k in range(len(self.length)):
            a, b = self.s0[k], min(self.s0[k] + self.length[k], end)
            if b <= a:
                break
            count = max(2, math.ceil((b - a) / step))  # an inner node: a piece between two stops has a speed
            here = np.linspace(a, b, count + 1)[:-1]
            s.append(here)
            kappa = 1.0 / self.radius[k] if self.arc_[k] else 0.0
            curvature.append(np.full(count, kappa))
            flags = np.zeros(count, dtype=bool)
            flags[0] = bool(self.stop[k])
            stop.append(flags)
        s, curvature, stop = np.concatenate(s), np.concatenate(curvature), np.concatenate(stop)
        curvature[1:] = np.maximum(curvature[1:], curvature[:-1])  # a boundary node meets both sides
        s, curvature, stop = np.append(s, end), np.append(curvature, curvature[-1]), np.append(stop, True)
        stop[0] = True
        return s, curvature, stop


def _spiral(a, b, spacing):
    """The racetrack spiral (module docstring) out to passes ``B + spacing`` from the centre line."""
    length = max(a - b, 0.0)
    path = _Path()
    if length > 0.0:
        path.line((0.0, 0.0), (-length, 0.0))
        path.line((-length, 0.0), (length, 0.0), stop=True)  # reverses at -L
    j = 0
    while True:
        path.arc((length, spacing / 2.0), (2 * j + 1) * spacing / 2.0, -math.pi / 2.0, math.pi / 2.0)
        top = (j + 1) * spacing
        path.line((length, top), (-length, top))
        path.arc((-length, 0.0), top, math.pi / 2.0, 1.5 * math.pi)
        path.line((-length, -top), (length, -top))
        if top >= b + spacing:
            return path.freeze()
        j += 1


def _raster(a, b, spacing):
    """Lines along the major axis ``spacing`` apart over ``[-B, B]`` (module docstring), from a lead-in."""
    n = max(1, math.ceil(2.0 * b / spacing - 1e-9))
    y = (np.arange(n) - (n - 1) / 2.0) * spacing
    low, high = y - spacing / 2.0, y + spacing / 2.0
    nearest = np.where((low <= 0.0) & (high >= 0.0), 0.0, np.minimum(np.abs(low), np.abs(high)))
    chord = a * np.sqrt(np.clip(1.0 - (nearest / b) ** 2, 0.0, 1.0)) if b > 0 else np.full(n, a)
    turns = np.maximum(chord[:-1], chord[1:])  # the lines a half-circle joins end at the same x
    path = _Path()
    path.line((0.0, 0.0), (-chord[0], y[0]))
    for k in range(n):
        left = chord[0] if k == 0 else turns[k - 1]
        right = turns[k] if k < n - 1 else chord[k]
        if k % 2 == 0:
            path.line((-left, y[k]), (right, y[k]), stop=(k == 0))
            if k < n - 1:
                path.arc((right, y[k] + spacing / 2.0), spacing / 2.0, -math.pi / 2.0, math.pi / 2.0)
        else:
            path.line((left, y[k]), (-right, y[k]))
            if k < n - 1:
                path.arc((-right, y[k] + spacing / 2.0), spacing / 2.0, -math.pi / 2.0, -1.5 * math.pi)
    return path.freeze()


class _Grid:
    """Cells over a rectangle of the principal frame, and the first of a sequence of discs that covers each."""

    def __init__(self, low, high, cell):
        self.cell = cell
        self.nx = max(1, math.ceil((high[0] - low[0]) / cell))
        self.ny = max(1, math.ceil((high[1] - low[1]) / cell))
        self.x = low[0] + (np.arange(self.nx) + 0.5) * cell
        self.y = low[1] + (np.arange(self.ny) + 0.5) * cell
        self.low = np.asarray(low, dtype=float)

    def first_cover(self, centres, radius):
        """``(ny, nx)`` int: the index of the first disc (centres ``(K, 2)``, one radius) containing each cell's
        centre; ``K`` for a cell none does."""
        reach = math.ceil(radius / self.cell)
        d = np.arange(-reach, reach + 1)
        dx, dy = np.meshgrid(d, d)
        dx, dy = dx.reshape(-1), dy.reshape(-1)
        first = np.full(self.nx * self.ny, len(centres), dtype=np.int64)
        chunk = max(1, 1_000_000 // len(dx))
        for lo in range(0, len(centres), chunk):
            c = centres[lo:lo + chunk]
            ix = np.floor((c[:, 0] - self.low[0]) / self.cell).astype(np.int64)[:, None] + dx
            iy = np.floor((c[:, 1] - self.low[1]) / self.cell).astype(np.int64)[:, None] + dy
            inside = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
            ixc, iyc = np.clip(ix, 0, self.nx - 1), np.clip(iy, 0, self.ny - 1)
            near = (self.x[ixc] - c[:, 0:1]) ** 2 + (self.y[iyc] - c[:, 1:2]) ** 2 <= radius ** 2
            keep = inside & near
            index = np.broadcast_to(np.arange(lo, lo + len(c))[:, None], keep.shape)[keep]
            # frame-major order: a cell's first occurrence is its first disc (np.unique: 10x np.minimum.at)
            cells, where = np.unique((iyc * self.nx + ixc)[keep], return_index=True)
            first[cells] = np.minimum(first[cells], index[where])
        return first.reshape(self.ny, self.nx)


def _grid_for(ellipse, extent_low, extent_high, radius):
    """A grid over the ellipse and everything within ``radius`` of the points between ``extent_low`` and
    ``extent_high``, with about :data:`GRID_CELLS` cells, none larger than a fifth of ``radius``... unless
    that would make it far larger (then at most a twentieth)."""
    a, b = ellipse.semi_major_rad, ellipse.semi_minor_rad
    low = np.minimum([-a, -b], extent_low - radius)
    high = np.maximum([a, b], extent_high + radius)
    area = float(np.prod(high - low))
    cell = max(min(radius / 5.0, max(b, a / 50.0) / 8.0), math.sqrt(area / GRID_CELLS), radius / 12.0)
    return _Grid(low, high, cell)


@dataclass(frozen=True)
class Coverage:
    """The coverage of the k-sigma region and P(detect) after each frame, ``(K,)`` each, and the frame times."""

    time_s: np.ndarray  # (K,) from the scan's start
    coverage: np.ndarray  # (K,) fraction of the k-sigma ellipse's area seen by frames 0..k
    p_detect: np.ndarray  # (K,) probability that a frame 0..k has seen the target (the Gaussian of the ellipse)
    cells: int  # of the grid inside the ellipse
    cell_rad: float

    def at(self, t_s):
        """Coverage and P(detect) ``(N,)`` each at times ``t_s`` from the scan's start (the last frame at or before)."""
        k = np.searchsorted(self.time_s, np.asarray(t_s, dtype=float) + 1e-9, side="right") - 1
        inside = k >= 0
        k = np.clip(k, 0, len(self.time_s) - 1)
        return np.where(inside, self.coverage[k], 0.0), np.where(inside, self.p_detect[k], 0.0)

    def time_to(self, p_detect):
        """The time of the first frame at which P(detect) reaches ``p_detect`` (None if it never does)."""
        k = np.flatnonzero(self.p_detect >= p_detect)
        return float(self.time_s[k[0]]) if len(k) else None


def coverage_of(ellipse, time_s, offsets_rad, fov_rad):
    """Return the :class:`Coverage` of frames at ``time_s`` ``(K,)`` and sky offsets ``(K, 2)`` (rad) over the
    k-sigma ``ellipse``, each frame seeing the circle of diameter ``fov_rad`` about its offset."""
    principal = np.asarray(offsets_rad, dtype=float) @ ellipse.rotation  # sky -> principal: R^T o, row-wise
    radius = fov_rad / 2.0
    grid = _grid_for(ellipse, principal.min(axis=0), principal.max(axis=0), radius)
    first = grid.first_cover(principal, radius)
    a, b = ellipse.semi_major_rad, ellipse.semi_minor_rad
    x, y = np.meshgrid(grid.x, grid.y)
    region = (x / a) ** 2 + (y / b) ** 2 <= 1.0 if b > 0 else np.zeros(x.shape, dtype=bool)
    sa, sb = a / ellipse.k_sigma, max(b / ellipse.k_sigma, 1e-300)
    density = np.exp(-0.5 * ((x / sa) ** 2 + (y / sb) ** 2)) / (2.0 * math.pi * sa * sb) * grid.cell ** 2
    k = len(time_s)
    seen_region = np.cumsum(np.bincount(first[region], minlength=k + 1)[:k])
    seen_mass = np.cumsum(np.bincount(first.reshape(-1), weights=density.reshape(-1), minlength=k + 1)[:k])
    cells = int(region.sum())
    return Coverage(time_s=np.asarray(time_s, dtype=float), coverage=seen_region / max(cells, 1),
                    p_detect=np.minimum(seen_mass, 1.0), cells=cells, cell_rad=grid.cell)


def _warp(t, total, blend):
    """``(tau, dtau/dt)`` of the time warp: ``tau`` runs ``0..total`` while ``t`` runs ``0..total + blend``, its
    rate rising from 0 to 1 over the first ``blend`` s by the quintic smoothstep and falling back over the last."""
    end = total + blend
    u0 = np.clip(t / blend, 0.0, 1.0)
    u1 = np.clip((end - t) / blend, 0.0, 1.0)

    def integral(u):
        return blend * u ** 4 * (2.5 - 3.0 * u + u ** 2)

    def rate(u):
        return u ** 3 * (10.0 - 15.0 * u + 6.0 * u ** 2)

    tau = np.where(t < blend, integral(u0), np.where(t > end - blend, total - integral(u1), t - blend / 2.0))
    return tau, np.where(t < blend, rate(u0), np.where(t > end - blend, rate(u1), 1.0))


@dataclass(frozen=True)
class Scan:
    """A scan designed for an :class:`Ellipse` (:func:`design_scan`): evaluate it with :meth:`offsets`.

    Times are seconds from the scan's start: the pattern (with its blends) until ``pattern_s``, then the
    return to the centre until ``duration_s``; offsets are 0 (with their rates and accelerations) at 0 and at
    ``duration_s``.
    """

    ellipse: Ellipse
    pattern: ScanPattern
    limits: ScanLimits
    line_spacing_rad: float
    frame_spacing_rad: float
    fov_rad: float
    camera_rate_hz: float
    path_length_rad: float
    _path: _Path
    _nodes: tuple  # (s, tau, v, a) of the time law at the arc-length nodes
    blend_s: float
    pattern_s: float
    duration_s: float
    end_rad: np.ndarray  # (2,) principal: where the pattern ends and the return begins

    def _principal(self, t_s):
        t = np.asarray(t_s, dtype=float)
        s_nodes, tau_nodes, v_nodes, a_nodes = self._nodes
        tau, _ = _warp(np.minimum(t, self.pattern_s), tau_nodes[-1], self.blend_s)
        i = np.clip(np.searchsorted(tau_nodes, tau, side="right") - 1, 0, len(a_nodes) - 1)
        dt = tau - tau_nodes[i]
        s = np.minimum(s_nodes[i] + v_nodes[i] * dt + 0.5 * a_nodes[i] * dt ** 2, s_nodes[-1])
        out = self._path.points(s)
        back = t > self.pattern_s
        if np.any(back):
            u = np.clip((t[back] - self.pattern_s) / (self.duration_s - self.pattern_s), 0.0, 1.0)
            out[back] = self.end_rad * (1.0 - u ** 3 * (10.0 - 15.0 * u + 6.0 * u ** 2))[:, None]
        out[(t <= 0.0) | (t >= self.duration_s)] = 0.0
        return out

    def offsets(self, t_s):
        """Return the sky offsets ``(N, 2)`` (along, cross; rad) at times ``t_s`` ``(N,)`` s from the scan's start."""
        return self._principal(t_s) @ self.ellipse.rotation.T

    def frame_times(self):
        """``(K,)``: the camera's frames from the scan's start to its end, at the camera rate."""
        return np.arange(0, math.floor(self.duration_s * self.camera_rate_hz + 1e-9) + 1) / self.camera_rate_hz

    def coverage(self):
        """The :class:`Coverage` of the scan's frames."""
        t = self.frame_times()
        return coverage_of(self.ellipse, t, self.offsets(t), self.fov_rad)

    def record(self):
        """JSON-able: the pattern, its spacings, limits and times (mrad, s)."""
        return {"pattern": self.pattern.value, "region": self.ellipse.record(),
                "line_spacing_mrad": self.line_spacing_rad * 1e3, "frame_spacing_mrad": self.frame_spacing_rad * 1e3,
                "fov_mrad": self.fov_rad * 1e3, "camera_rate_hz": self.camera_rate_hz,
                "speed_limit_mrad_s": self.limits.speed_rad_s * 1e3,
                "acceleration_limit_mrad_s2": self.limits.acceleration_rad_s2 * 1e3,
                "path_length_mrad": self.path_length_rad * 1e3, "pattern_s": self.pattern_s,
                "return_s": self.duration_s - self.pattern_s, "duration_s": self.duration_s}


def scan_speed_rad_s(settings, limits):
    """The speed a scan may keep on a straight line: the legs' share, and the dwell (a frame spacing per frame)."""
    return min(limits.speed_rad_s, settings.frame_spacing_rad * settings.camera_rate_hz)


def shortest_scan_s(ellipse, settings, limits):
    """A lower bound of any scan's duration: the region's area swept one line spacing wide at the scan's speed."""
    return math.pi * ellipse.semi_major_rad * ellipse.semi_minor_rad / (
        settings.line_spacing_rad * scan_speed_rad_s(settings, limits))


@functools.lru_cache(maxsize=32)
def _covering_path(ellipse, settings):
    """``(path, end)``: the pattern's path for an ellipse, and the arc length where its band (half a line spacing
    either side) has covered the ellipse: the last of the ellipse's cells to be reached. The same for any
    limits (a slowed-down scan reuses it)."""
    a, b = ellipse.semi_major_rad, ellipse.semi_minor_rad
    spacing = settings.line_spacing_rad
    build = _spiral if settings.pattern is ScanPattern.SPIRAL else _raster
    path = build(a, b, spacing)
    step = max(spacing / 20.0, path.total / FINE_SAMPLES)
    s_fine = np.linspace(0.0, path.total, max(2, math.ceil(path.total / step)) + 1)
    fine = path.points(s_fine)
    grid = _grid_for(ellipse, fine.min(axis=0), fine.max(axis=0), spacing / 2.0)
    first = grid.first_cover(fine, spacing / 2.0 + 1e-12)
    x, y = np.meshgrid(grid.x, grid.y)
    region = (x / a) ** 2 + (y / max(b, 1e-300)) ** 2 <= 1.0
    reached = first[region]
    end = path.total if not len(reached) or np.any(reached >= len(s_fine)) else float(s_fine[reached.max()])
    return path, max(end, min(step, path.total))


def design_scan(ellipse, settings, limits):
    """Return the :class:`Scan` of an :class:`Ellipse` for :class:`~tracker.plan.acquisition.AcquisitionSettings`
    (pattern, field of view, overlap, camera rate) within :class:`ScanLimits` (module docstring); None for a
    region wider than :data:`MAX_REGION_RAD` or one no scan covers within :data:`MAX_SCAN_S`
    (:func:`shortest_scan_s`).

    The speed is also held to the dwell: one frame spacing per frame. The pattern stops where its band
    (half a line spacing either side, what frames one frame spacing apart cover without a gap) has
    covered the k-sigma ellipse, then returns to the centre.
    """
    if ellipse.semi_major_rad > MAX_REGION_RAD or shortest_scan_s(ellipse, settings, limits) > MAX_SCAN_S:
        return None
    spacing = settings.line_spacing_rad
    path, end = _covering_path(ellipse, settings)
    step = max(spacing / 20.0, path.total / FINE_SAMPLES)
    # the time law: v^2 linear in arc length between nodes, within the limits
    speed = scan_speed_rad_s(settings, limits)
    accel = limits.acceleration_rad_s2 / _WARP_ACCELERATION
    tangential, normal = accel / 2.0, accel * math.sqrt(3.0) / 2.0
    s, kappa, stop = path.nodes(min(step, spacing / 8.0), end)
    with np.errstate(divide="ignore"):
        w_limit = np.minimum.reduce([np.full(len(s), speed ** 2), normal / kappa,
                                     (limits.turn_rate_rad_s / kappa) ** 2])
    w_limit[stop] = 0.0
    forward = 2.0 * tangential * s + np.minimum.accumulate(w_limit - 2.0 * tangential * s)
    backward = -2.0 * tangential * s + np.minimum.accumulate((w_limit + 2.0 * tangential * s)[::-1])[::-1]
    w = np.maximum(np.minimum(forward, backward), 0.0)
    v = np.sqrt(w)
    ds = np.diff(s)
    dtau = 2.0 * ds / np.maximum(v[:-1] + v[1:], 1e-300)
    tau = np.concatenate([[0.0], np.cumsum(dtau)])
    a_nodes = (w[1:] - w[:-1]) / (2.0 * ds)
    total = float(tau[-1])
    blend = min(max(speed / tangential, BLEND_MIN_S), BLEND_MAX_S, total)
    pattern_s = total + blend
    end_rad = path.points(np.array([end]))[0]
    h = float(np.hypot(*end_rad))
    back_s = max(_RETURN_VELOCITY * h / speed, math.sqrt(_RETURN_ACCELERATION * h / accel)) if h > 0 else 0.0
    return Scan(ellipse=ellipse, pattern=settings.pattern, limits=limits, line_spacing_rad=spacing,
                frame_spacing_rad=settings.frame_spacing_rad, fov_rad=settings.fov_rad,
                camera_rate_hz=settings.camera_rate_hz, path_length_rad=end, _path=path,
                _nodes=(s, tau, v, a_nodes), blend_s=blend,
                pattern_s=pattern_s, duration_s=pattern_s + back_s, end_rad=end_rad)


def scan_offsets(t_s, ellipse, settings, limits):
    """Return the sky offsets ``(N, 2)`` (along, cross; rad) of the scan of ``ellipse`` at times ``t_s`` from its
    start: :func:`design_scan` then :meth:`Scan.offsets` (for a live loop that scans again about a new centre)."""
    return design_scan(ellipse, settings, limits).offsets(t_s)
