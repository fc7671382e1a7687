"""Check a raw OEM (:mod:`tracker.sky.oem.parse`) against 502.0-B-3 and what this reader supports, and
turn it into :class:`OemSegment` s: SI units, TT seconds, every refusal ``FILE:LINE: ...``.

The rules are listed in :mod:`tracker.sky.oem`.
"""

from dataclasses import dataclass
import math

import numpy as np

from tracker.sky.oem import frames
from tracker.sky.oem.interp import MAX_DEGREE, METHODS, window_size
from tracker.sky.oem.parse import COVARIANCE_KEYS, EphemerisError, parse_epoch, parse_integer

TIME_SYSTEMS = ("UTC", "TAI", "TT", "GPS")
VERSIONS = ("1.0", "2.0", "3.0")
DEFAULT_INTERPOLATION = ("LAGRANGE", 7)
PSD_TOLERANCE = 1e-6
TIME_TOLERANCE_S = 1e-6  # slack on span comparisons, far below any state spacing
GPS_MINUS_TAI_S = -19.0


@dataclass(frozen=True, eq=False)
class OemSegment:
    """One metadata block and its ephemeris (and covariance) data, in SI units and TT seconds."""

    line: int  # META_START (KVN) or <segment> (XML)
    metadata: dict  # the META keywords as written, plus "COMMENT": [...] when there are comments
    ref_frame: str  # REF_FRAME as written
    time_system: str  # TIME_SYSTEM as written
    frame: str  # "EME2000", "GCRS" or "ITRS"
    interpolation: str  # "LAGRANGE" or "HERMITE"
    degree: int
    interpolation_source: str  # "file", or "default" when the file names no method
    epochs: object  # Skyfield Time (n,) of the states
    nodes_s: np.ndarray  # (n,) TT seconds from the ephemeris's reference epoch
    position_m: np.ndarray  # (n, 3), in ``ref_frame``
    velocity_m_s: np.ndarray  # (n, 3)
    acceleration_m_s2: object  # (n, 3) or None
    useable_s: tuple  # (start, stop) TT seconds, cut to the data
    useable_lines: tuple  # lines of the keywords that set them
    useable_keywords: tuple
    covariance_s: np.ndarray  # (k,) TT seconds
    covariance_frames: tuple  # k names as written (COV_REF_FRAME or REF_FRAME)
    covariance: np.ndarray  # (k, 6, 6) m**2, m**2/s, m**2/s**2 in those frames
    covariance_lines: tuple

    @property
    def has_covariance(self):
        return len(self.covariance_s) > 0


def build(raw, ts):
    """Return (version, header dict, [OemSegment], reference (whole, fraction) TT JD) of a RawOem."""
    return _Builder(raw, ts).ephemeris()


class _Builder:
    """Check a :class:`~tracker.sky.oem.parse.RawOem` and turn it into segments."""

    def __init__(self, raw, ts):
        self.raw, self.ts, self.path = raw, ts, raw.path

    def fail(self, line, message):
        raise EphemerisError(f"{self.path}:{line}: {message}")

    def ephemeris(self):
        raw = self.raw
        if raw.version.value not in VERSIONS:
            self.fail(raw.version.line, f"CCSDS_OEM_VERS {raw.version.value} is not an OEM version this reader"
                                        f" knows ({', '.join(VERSIONS)})")
        for key in ("CREATION_DATE", "ORIGINATOR"):
            if key not in raw.header:
                self.fail(raw.segments[0].line if raw.segments else raw.last_line, f"the header lacks {key}")
        self.epoch(raw.header["CREATION_DATE"])
        header = {"CCSDS_OEM_VERS": raw.version.value, **{k: f.value for k, f in raw.header.items()}}
        if raw.comments:
            header["COMMENT"] = list(raw.comments)

        first = raw.segments[0]
        self.time_system = first.meta["TIME_SYSTEM"].value
        self.reference = None
        segments = []
        for seg in raw.segments:
            for key in ("OBJECT_NAME", "OBJECT_ID", "TIME_SYSTEM"):
                if seg.meta[key].value != first.meta[key].value:
                    self.fail(seg.meta[key].line, f"{key} {seg.meta[key].value} differs from {first.meta[key].value}"
                                                  f" (line {first.meta[key].line}): an OEM holds one object and"
                                                  " one time system")
            segments.append(self.segment(seg))
        for previous, segment in zip(segments, segments[1:]):
            if segment.useable_s[0] < previous.useable_s[1] - TIME_TOLERANCE_S:
                self.fail(segment.useable_lines[0], f"the useable span overlaps that of the segment at line"
                                                    f" {previous.line} (502.0-B-3 5.2.4.4)")
        return raw.version.value, header, segments, self.reference

    def epoch(self, field):
        try:
            return parse_epoch(field.value)
        except ValueError as exc:
            self.fail(field.line, str(exc))

    def seconds(self, fields):
        """Return (TT seconds from the reference, Skyfield Time) of epoch Fields in the file's time system."""
        parts = np.array([self.epoch(f) for f in fields], dtype=float).reshape(-1, 6)
        year, month, day, hour, minute = (parts[:, i].astype(int) for i in range(5))
        second = parts[:, 5]
        leap = np.flatnonzero(second >= 60.0)
        if len(leap):
            from skyfield.timelib import julian_day

            f = fields[leap[0]]
            if self.time_system != "UTC":
                self.fail(f.line, f"{f.value}: second 60 exists only in UTC, not {self.time_system}")
            next_day = julian_day(year[leap], month[leap], day[leap] + 1) - 0.5
            known = np.isin(next_day, self.ts.leap_dates)
            if not known.all():
                f = fields[leap[np.flatnonzero(~known)[0]]]
                self.fail(f.line, f"{f.value}: no leap second at the end of that day (Skyfield's leap-second table)")
        if self.time_system == "UTC":
            t = self.ts.utc(year, month, day, hour, minute, second)
        elif self.time_system == "TT":
            t = self.ts.tt(year, month, day, hour, minute, second)
        else:
            offset = GPS_MINUS_TAI_S if self.time_system == "GPS" else 0.0
            t = self.ts.tai(year, month, day, hour, minute, second - offset)
        whole, fraction = np.atleast_1d(t.whole), np.atleast_1d(t.tt_fraction)
        if self.reference is None:
            self.reference = (float(whole[0]), float(fraction[0]))
        return ((whole - self.reference[0]) + (fraction - self.reference[1])) * 86400.0, t

    def segment(self, seg):
        meta = seg.meta
        if meta["CENTER_NAME"].value != "EARTH":
            self.fail(meta["CENTER_NAME"].line, f"CENTER_NAME {meta['CENTER_NAME'].value}: this reader takes"
                                                " Earth-centred ephemerides only (CENTER_NAME = EARTH)")
        ref_frame = meta["REF_FRAME"].value
        kind = frames.frame_kind(ref_frame)
        if kind is None:
            hint = " (values are case-sensitive)" if frames.frame_kind(ref_frame.upper()) else ""
            self.fail(meta["REF_FRAME"].line, f"REF_FRAME {ref_frame} is not supported{hint}: use one of"
                                              f" {', '.join(frames.ACCEPTED_STATE_FRAMES)}")
        if self.time_system not in TIME_SYSTEMS:
            self.fail(meta["TIME_SYSTEM"].line, f"TIME_SYSTEM {self.time_system} is not supported: use one of"
                                                f" {', '.join(TIME_SYSTEMS)}")
        method, degree, source = self.interpolation(meta)
        nodes, epochs = self.seconds(seg.epochs)
        if len(nodes) < window_size(method, degree):
            self.fail(seg.epochs[-1].line, f"the segment has {len(nodes)} states; {method} of degree {degree} needs"
                                           f" {window_size(method, degree)} (502.0-B-3 5.2.4.7)")
        step = np.diff(nodes)
        if (step <= 0).any():
            i = int(np.flatnonzero(step <= 0)[0]) + 1
            self.fail(seg.epochs[i].line, f"epoch {seg.epochs[i].value} is not after the previous state's"
                                          f" {seg.epochs[i - 1].value} (line {seg.epochs[i - 1].line})")
        span = {k: self.seconds([meta[k]])[0][0] for k in ("START_TIME", "STOP_TIME", "USEABLE_START_TIME",
                                                             "USEABLE_STOP_TIME") if k in meta}
        if span["STOP_TIME"] < span["START_TIME"]:
            self.fail(meta["STOP_TIME"].line, "STOP_TIME is before START_TIME")
        for key, bad in (("USEABLE_START_TIME", lambda v: v < span["START_TIME"] - TIME_TOLERANCE_S),
                         ("USEABLE_STOP_TIME", lambda v: v > span["STOP_TIME"] + TIME_TOLERANCE_S)):
            if key in span and bad(span[key]):
                self.fail(meta[key].line, f"{key} is outside START_TIME..STOP_TIME")
        outside = np.flatnonzero((nodes < span["START_TIME"] - TIME_TOLERANCE_S)
                                 | (nodes > span["STOP_TIME"] + TIME_TOLERANCE_S))
        if len(outside):
            f = seg.epochs[outside[0]]
            self.fail(f.line, f"epoch {f.value} is outside START_TIME..STOP_TIME {meta['START_TIME'].value}.."
                              f"{meta['STOP_TIME'].value}")
        start_key = "USEABLE_START_TIME" if "USEABLE_START_TIME" in span else "START_TIME"
        stop_key = "USEABLE_STOP_TIME" if "USEABLE_STOP_TIME" in span else "STOP_TIME"
        useable = (max(span[start_key], nodes[0]), min(span[stop_key], nodes[-1]))
        if useable[1] < useable[0]:
            self.fail(meta[stop_key].line, f"{stop_key} is before {start_key}")

        rows = np.array(seg.rows, dtype=float) * 1e3  # km, km/s, km/s**2 -> m, m/s, m/s**2
        cov_s, cov_frames, cov, cov_lines = self.covariances(seg, ref_frame, nodes)
        metadata = {k: f.value for k, f in meta.items()}
        if seg.comments:
            metadata["COMMENT"] = list(seg.comments)
        return OemSegment(
            seg.line, metadata, ref_frame, self.time_system, kind, method, degree, source, epochs, nodes,
            rows[:, :3], rows[:, 3:6],
            rows[:, 6:9] if rows.shape[1] == 9 else None, useable, (meta[start_key].line, meta[stop_key].line),
            (start_key, stop_key), cov_s, cov_frames, cov, cov_lines)

    def interpolation(self, meta):
        if "INTERPOLATION" not in meta:
            if "INTERPOLATION_DEGREE" not in meta:
                return DEFAULT_INTERPOLATION + ("default",)
            return "LAGRANGE", self.degree(meta["INTERPOLATION_DEGREE"]), "default"
        method = meta["INTERPOLATION"]
        if method.value not in METHODS:
            hint = " (values are case-sensitive)" if method.value.upper() in METHODS else ""
            self.fail(method.line, f"INTERPOLATION {method.value} is not supported{hint}: use LAGRANGE or HERMITE")
        if "INTERPOLATION_DEGREE" not in meta:
            self.fail(method.line, "INTERPOLATION without INTERPOLATION_DEGREE (502.0-B-3 table 5-3)")
        return method.value, self.degree(meta["INTERPOLATION_DEGREE"]), "file"

    def degree(self, field):
        try:
            degree = parse_integer(field.value)
        except ValueError as exc:
            self.fail(field.line, f"INTERPOLATION_DEGREE: {exc}")
        if not 1 <= degree <= MAX_DEGREE:
            self.fail(field.line, f"INTERPOLATION_DEGREE {degree} is outside 1..{MAX_DEGREE}")
        return degree

    def covariances(self, seg, ref_frame, nodes):
        if not seg.covariances:
            return np.empty(0), (), np.empty((0, 6, 6)), ()
        s, _ = self.seconds([c.epoch for c in seg.covariances])
        for i, c in enumerate(seg.covariances):
            if i and s[i] <= s[i - 1]:
                self.fail(c.epoch.line, f"covariance EPOCH {c.epoch.value} is not after the previous one"
                                        f" (line {seg.covariances[i - 1].epoch.line}; 502.0-B-3 5.2.5.7)")
            if not nodes[0] - TIME_TOLERANCE_S <= s[i] <= nodes[-1] + TIME_TOLERANCE_S:
                self.fail(c.epoch.line, f"covariance EPOCH {c.epoch.value} is outside the segment's states"
                                        f" {seg.epochs[0].value}..{seg.epochs[-1].value}")
        names, matrices = [], []
        for c in seg.covariances:
            name = c.frame.value if c.frame else ref_frame
            if frames.covariance_frame_kind(name) is None:
                self.fail(c.frame.line if c.frame else c.line,
                          f"COV_REF_FRAME {name} is not supported: use RTN, RSW, TNW or one of"
                          f" {', '.join(frames.ACCEPTED_STATE_FRAMES)}")
            lower = np.zeros((6, 6))
            lower[np.tril_indices(6)] = c.values
            matrix = lower + np.tril(lower, -1).T
            self.check_psd(matrix, c.line)
            names.append(name)
            matrices.append(matrix * 1e6)  # km**2(/s, /s**2) -> m**2(/s, /s**2)
        s = np.clip(s, nodes[0], nodes[-1])
        return s, tuple(names), np.array(matrices), tuple(c.line for c in seg.covariances)

    def check_psd(self, matrix, line):
        variance = np.diag(matrix)
        if (variance < 0).any():
            i = int(np.flatnonzero(variance < 0)[0])
            name = COVARIANCE_KEYS[(i + 1) * (i + 2) // 2 - 1]
            self.fail(line, f"the covariance has a negative variance {name} = {variance[i]:.6g}")
        scale = np.where(variance > 0, 1.0 / np.sqrt(np.where(variance > 0, variance, 1.0)), 1.0)
        smallest = float(np.linalg.eigvalsh(matrix * scale[:, None] * scale[None, :]).min())
        if smallest < -PSD_TOLERANCE or not math.isfinite(smallest):
            self.fail(line, f"the covariance is not positive semi-definite: its correlation matrix has eigenvalue"
                            f" {smallest:.3g} (tolerance -{PSD_TOLERANCE:g})")
