"""Measurement files: CSV with a header, ``#`` comment lines allowed, every malformed row one ``FILE:LINE`` error.

Two kinds, told apart by their columns (issue 15 item 3):

- **laser-tracker poses**: ``l1_mm`` ... ``l6_mm`` (the legs' lengths the actuators held), the measured
  platform pose ``x_mm, y_mm, z_mm`` (its centre in the base frame) and ``u_deg, v_deg, w_deg`` with
  ``R = Rz(w) Ry(v) Rx(u)`` as ``tracker export --poses`` writes it (``rx_deg, ry_deg, rz_deg`` are the
  same angles under another name), and the tracker's 1 sigma ``sigma_mm`` (each coordinate of the centre)
  and ``sigma_deg`` (each component of the rotation error, base-frame axes);
- **sightings**: ``utc`` (ISO 8601), ``l1_mm`` ... ``l6_mm``, the target's offset from the boresight in the
  camera frame ``dx_arcsec, dy_arcsec`` (``dx = atan2(s.x, s.z)``, ``dy = atan2(s.y, s.z)``), optional
  ``sigma_arcsec`` (1 sigma of each), optional ``pressure_hpa, temperature_c`` (refraction; pressure 0:
  none; without them the station's weather or standard atmosphere), and the target: a star by ``star``
  (a name or number of the shipped catalogue) or by ``ra_deg, dec_deg`` (ICRS, J2000, optional
  ``pm_ra_mas_yr, pm_dec_mas_yr, parallax_mas, radial_velocity_km_s``); with neither, a satellite, whose
  direction comes from the element set or OEM given to the command.

Columns ``t_s``, ``phase`` and ``name`` may be present and are not used. A sightings file (a schedule of
``tracker calibrate plan``, the measurements of ``tracker calibrate simulate``) says where it was made in a
comment, ``# station: NAME; latitude_deg LAT; longitude_deg LON; height_m H`` (:func:`station_line`,
:func:`recorded_station`): sightings are directions in that station's frame. Parsing is pure (text in,
arrays out); the commands read and write the files.
"""

import csv
from dataclasses import dataclass
import difflib
import io
import math

import numpy as np

from tracker.exceptions import MeasurementError
from tracker.timeutil import parse_time, utc_ns

LEG_COLUMNS = tuple(f"l{i}_mm" for i in range(1, 7))
POSE_ANGLES = (("u_deg", "v_deg", "w_deg"), ("rx_deg", "ry_deg", "rz_deg"))
POSE_COLUMNS = ("utc",) + LEG_COLUMNS + ("x_mm", "y_mm", "z_mm", "u_deg", "v_deg", "w_deg", "sigma_mm", "sigma_deg")
STAR_COLUMNS = ("ra_deg", "dec_deg", "pm_ra_mas_yr", "pm_dec_mas_yr", "parallax_mas", "radial_velocity_km_s")
SIGHTING_COLUMNS = (("utc",) + LEG_COLUMNS + ("star",) + STAR_COLUMNS
                    + ("dx_arcsec", "dy_arcsec", "sigma_arcsec", "pressure_hpa", "temperature_c"))
IGNORED = ("t_s", "phase", "name")
ARCSEC = math.pi / 180.0 / 3600.0
DEG = math.pi / 180.0


@dataclass(frozen=True)
class PoseRows:
    """Laser-tracker poses, SI, ``(N, ...)``."""

    source: str
    line: np.ndarray  # (N,) the file's line of each row
    time_ns: np.ndarray | None  # (N,) when a utc column was given
    lengths_m: np.ndarray  # (N, 6)
    position_m: np.ndarray  # (N, 3)
    rotation: np.ndarray  # (N, 3, 3) platform -> base
    sigma_m: np.ndarray  # (N,)
    sigma_rad: np.ndarray  # (N,)
    kind: str = "laser-tracker poses"

    def __len__(self):
        return len(self.line)

    def where(self, k):
        return f"{self.source}:{int(self.line[k])}"


@dataclass(frozen=True)
class SightingRows:
    """Sightings of stars or of a satellite, SI, ``(N, ...)``; the target's direction is found later."""

    source: str
    line: np.ndarray
    time_ns: np.ndarray  # (N,) int64 UTC
    lengths_m: np.ndarray  # (N, 6)
    offset_rad: np.ndarray  # (N, 2) dx, dy
    sigma_rad: np.ndarray  # (N,) nan where the file gives none (the command's default applies)
    pressure_hpa: np.ndarray  # (N,) nan where not given
    temperature_c: np.ndarray  # (N,) nan where not given
    star: tuple  # (N,) names or numbers as written ("" when given by coordinates), or () for a satellite
    ra_rad: np.ndarray  # (N,) nan where not given
    dec_rad: np.ndarray
    pm_ra_mas_yr: np.ndarray
    pm_dec_mas_yr: np.ndarray
    parallax_mas: np.ndarray
    radial_velocity_km_s: np.ndarray

    @property
    def kind(self):
        return "satellite sightings" if self.satellite else "star sightings"

    @property
    def satellite(self):
        return not self.star

    def __len__(self):
        return len(self.line)

    def where(self, k):
        return f"{self.source}:{int(self.line[k])}"


def rotation_from_uvw(u_rad, v_rad, w_rad):
    """Return ``R = Rz(w) Ry(v) Rx(u)`` ``(N, 3, 3)``: rotations about the fixed X, then Y, then Z axes."""
    u, v, w = (np.asarray(a, dtype=float) for a in (u_rad, v_rad, w_rad))
    cu, su, cv, sv, cw, sw = np.cos(u), np.sin(u), np.cos(v), np.sin(v), np.cos(w), np.sin(w)
    rows = [[cw * cv, cw * sv * su - sw * cu, cw * sv * cu + sw * su],
            [sw * cv, sw * sv * su + cw * cu, sw * sv * cu - cw * su],
            [-sv, cv * su, cv * cu]]
    return np.stack([np.stack(row, -1) for row in rows], -2)


def _table(text, source):
    """Return ``(header, [(line, fields)])`` of CSV text with ``#`` comments and blank lines skipped."""
    rows, header = [], None
    for number, line in enumerate(io.StringIO(text), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        fields = next(csv.reader([stripped]))
        fields = [f.strip() for f in fields]
        if header is None:
            header = (number, fields)
        else:
            rows.append((number, fields))
    if header is None:
        raise MeasurementError(f"{source}: no header row: expected a CSV of measurements (see tracker calibrate "
                               "fit --help)")
    if not rows:
        raise MeasurementError(f"{source}:{header[0]}: a header and no rows: no measurements")
    return header, rows


def _check_header(source, header, known, required):
    line, names = header
    for k, name in enumerate(names):
        if name in names[:k]:
            raise MeasurementError(f"{source}:{line}: column {name!r} given twice")
        if name not in known:
            close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
            raise MeasurementError(f"{source}:{line}: unknown column {name!r}"
                                   + (f" (did you mean {close[0]}?)" if close else ""))
    for name in required:
        if name not in names:
            raise MeasurementError(f"{source}:{line}: missing column {name}")


def _columns(source, header, rows, numeric, text=()):
    """Return ``{column: (N,) float}`` (and ``{column: (N,) str}`` for ``text``); one error per bad field."""
    names = header[1]
    index = {name: k for k, name in enumerate(names)}
    values = {name: np.full(len(rows), np.nan) for name in numeric if name in index}
    strings = {name: [] for name in text if name in index}
    for r, (line, fields) in enumerate(rows):
        if len(fields) != len(names):
            raise MeasurementError(f"{source}:{line}: {len(fields)} fields, the header has {len(names)}")
        for name, column in values.items():
            raw = fields[index[name]]
            try:
                value = float(raw)
            except ValueError:
                raise MeasurementError(f"{source}:{line}: {name}: not a number: {raw!r}") from None
            if not math.isfinite(value):
                raise MeasurementError(f"{source}:{line}: {name}: must be finite, got {raw!r}")
            column[r] = value
        for name, column in strings.items():
            column.append(fields[index[name]])
    return values, strings


def _positive(source, rows, values, name):
    if name in values:
        bad = np.flatnonzero(~(values[name] > 0.0))
        if len(bad):
            raise MeasurementError(f"{source}:{rows[bad[0]][0]}: {name}: must be > 0, got {values[name][bad[0]]:g}")


def _legs(source, rows, values):
    legs = np.stack([values[c] for c in LEG_COLUMNS], -1)
    bad = np.flatnonzero(~np.all(legs > 0.0, axis=1))
    if len(bad):
        raise MeasurementError(f"{source}:{rows[bad[0]][0]}: leg lengths must be > 0 mm")
    return legs / 1000.0


def _times(source, rows, strings):
    out = np.empty(len(rows), dtype=np.int64)
    for r, ((line, _), raw) in enumerate(zip(rows, strings["utc"])):
        try:
            out[r] = utc_ns(parse_time(raw, "utc"))
        except Exception:  # noqa: BLE001 - any unparsable time is the row's error
            raise MeasurementError(f"{source}:{line}: utc: not an ISO 8601 time (e.g. 2026-12-14T01:30:00Z): "
                                   f"{raw!r}") from None
    return out


#: sightings made at a station whose frame is turned this much from the configuration's are another station's
#: (~11 km on the ground): refused; nearer, the fit takes the turn into the mount's alignment, with a warning
STATION_TURN_MAX_DEG = 0.1
STATION_SAME_M = 1.0  # closer than this (the station comment keeps 1 cm): the same station, nothing said
STATION_PREFIX = "station:"
STATION_KEYS = ("latitude_deg", "longitude_deg", "height_m")


def station_line(station):
    """Return the comment (without ``#``) that says at which station sightings are made: its name, latitude and
    longitude (deg, 7 decimals: 1 cm) and height (m, 2 decimals), read back by :func:`recorded_station`."""
    name = " ".join(str(station.name).replace(";", " ").split())
    return (f"{STATION_PREFIX} {name}; latitude_deg {station.latitude_deg:.7f}; longitude_deg "
            f"{station.longitude_deg:.7f}; height_m {station.height_m:.2f}")


def recorded_station(text, source):
    """Return ``{"name", "latitude_deg", "longitude_deg", "height_m", "line"}`` of the first ``# station:`` comment
    of a measurements or schedule CSV ``text`` (:func:`station_line`), or None without one; a malformed one
    is a :class:`~tracker.exceptions.MeasurementError` naming ``source`` and the line."""
    for number, line in enumerate(io.StringIO(text), start=1):
        stripped = line.strip()
        if not stripped.startswith("#"):
            continue
        body = stripped[1:].strip()
        if not body.startswith(STATION_PREFIX):
            continue
        name, *fields = (part.strip() for part in body[len(STATION_PREFIX):].split(";"))
        found = {"name": name, "line": number}
        for field in fields:
            key, _, value = field.partition(" ")
            try:
                number_value = float(value)
            except ValueError:
                number_value = math.nan
            if key in STATION_KEYS and math.isfinite(number_value):
                found[key] = number_value
        if not (-90.0 <= found.get("latitude_deg", 0.0) <= 90.0 and -180.0 <= found.get("longitude_deg", 0.0) <= 360.0):
            raise MeasurementError(f"{source}:{number}: the station comment's latitude_deg must be within [-90, 90] "
                                   "and its longitude_deg within [-180, 360]")
        missing = [key for key in STATION_KEYS if key not in found]
        if missing:
            raise MeasurementError(f"{source}:{number}: the station comment lacks {', '.join(missing)} (or gives "
                                   f"no number): expected '# {STATION_PREFIX} NAME; latitude_deg LAT; "
                                   "longitude_deg LON; height_m H'")
        return found
    return None


def station_mismatch(recorded, station, source):
    """Return None when ``recorded`` (:func:`~tracker.calibrate.measurements.recorded_station`) is the
    configuration's ``station`` (within :data:`STATION_SAME_M`), a warning line when it is near; raise
    :class:`~tracker.exceptions.MeasurementError` when its frame is turned more than
    :data:`STATION_TURN_MAX_DEG` from the station's (another station)."""
    from tracker.sky.station import itrs_from_geodetic_m

    ours = (station.latitude_deg, station.longitude_deg, station.height_m)
    theirs = tuple(recorded[key] for key in ("latitude_deg", "longitude_deg", "height_m"))
    distance_m = float(np.linalg.norm(itrs_from_geodetic_m(*theirs) - itrs_from_geodetic_m(*ours)))
    if distance_m < STATION_SAME_M:
        return None
    turn = _enu_from_itrs(*theirs[:2]) @ _enu_from_itrs(*ours[:2]).T
    turn_deg = math.degrees(math.acos(min(1.0, max(-1.0, (np.trace(turn) - 1.0) / 2.0))))
    where = (f"{source}:{recorded['line']}: sighted at {recorded['name'] or 'a station'} ({theirs[0]:.4f}, "
             f"{theirs[1]:.4f} deg, {theirs[2]:.0f} m), the configuration's station is {station.name} ({ours[0]:.4f}, "
             f"{ours[1]:.4f} deg, {ours[2]:.0f} m), "
             + (f"{distance_m / 1e3:,.0f} km away" if distance_m >= 1e4 else f"{distance_m:,.0f} m away"))
    if turn_deg > STATION_TURN_MAX_DEG:
        raise MeasurementError(f"{where}: its sky is turned {turn_deg:.2f} deg from the station's: give the "
                               "--config of the station the sightings were made at")
    return (f"{where}: the fit takes the {turn_deg * 3600:.1f} arcsec turn of its sky into the mount's alignment, "
            "valid at the configuration's station only")


def _enu_from_itrs(latitude_deg, longitude_deg):
    """The rotation from ITRS to the ENU axes at a place (as :meth:`tracker.sky.station.Station.enu_from_itrs`)."""
    lat, lon = math.radians(latitude_deg), math.radians(longitude_deg)
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    return np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])


def parse_measurements(text, source):
    """Return the :class:`PoseRows` or :class:`SightingRows` of a measurements CSV ``text``; ``source`` names it."""
    header, rows = _table(text, source)
    names = header[1]
    if "x_mm" in names or "u_deg" in names or "rx_deg" in names:
        return _poses(source, header, rows)
    if "dx_arcsec" in names or "dy_arcsec" in names:
        return _sightings(source, header, rows)
    raise MeasurementError(f"{source}:{header[0]}: neither laser-tracker poses (x_mm ... sigma_deg) nor sightings "
                           "(utc, dx_arcsec, dy_arcsec): see tracker calibrate fit --help")


def parse_schedule(text, source):
    """Return the rows of a schedule (``tracker calibrate plan``'s CSV): poses without the tracker's sigmas
    (:class:`PoseRows` with sigma 0), or sightings without offsets (:class:`SightingRows` with offsets 0)."""
    header, rows = _table(text, source)
    names = header[1]
    if "x_mm" in names or "u_deg" in names:
        return _poses(source, header, rows, measured=False)
    if "utc" in names:
        return _sightings(source, header, rows, measured=False)
    raise MeasurementError(f"{source}:{header[0]}: not a schedule of tracker calibrate plan: no pose columns "
                           "(x_mm ... w_deg) and no utc")


def _poses(source, header, rows, measured=True):
    names = header[1]
    angles = POSE_ANGLES[1] if "rx_deg" in names else POSE_ANGLES[0]
    known = list(POSE_COLUMNS) + list(POSE_ANGLES[1]) + list(IGNORED)
    if "rx_deg" in names:
        known = [k for k in known if k not in POSE_ANGLES[0]]
    sigmas = ("sigma_mm", "sigma_deg") if measured else ()
    required = LEG_COLUMNS + ("x_mm", "y_mm", "z_mm") + angles + sigmas
    _check_header(source, header, known, required)
    values, strings = _columns(source, header, rows, LEG_COLUMNS + ("x_mm", "y_mm", "z_mm") + angles + sigmas,
                               ("utc",))
    for name in sigmas:
        _positive(source, rows, values, name)
    zero = np.zeros(len(rows))
    return PoseRows(source=source, line=np.array([line for line, _ in rows]),
                    time_ns=_times(source, rows, strings) if "utc" in strings else None,
                    lengths_m=_legs(source, rows, values),
                    position_m=np.stack([values[c] for c in ("x_mm", "y_mm", "z_mm")], -1) / 1000.0,
                    rotation=rotation_from_uvw(*(np.radians(values[c]) for c in angles)),
                    sigma_m=values["sigma_mm"] / 1000.0 if measured else zero,
                    sigma_rad=np.radians(values["sigma_deg"]) if measured else zero)


def _sightings(source, header, rows, measured=True):
    names = header[1]
    offsets = ("dx_arcsec", "dy_arcsec") if measured else ()
    _check_header(source, header, list(SIGHTING_COLUMNS) + list(IGNORED) + ["x_mm", "y_mm", "z_mm", "u_deg", "v_deg",
                                                                             "w_deg", "alpha_deg", "beta_deg"],
                  ("utc",) + LEG_COLUMNS + offsets)
    line = header[0]
    if "star" in names and "ra_deg" in names:
        raise MeasurementError(f"{source}:{line}: give the star as star or as ra_deg, dec_deg, not both")
    if ("ra_deg" in names) != ("dec_deg" in names):
        raise MeasurementError(f"{source}:{line}: give ra_deg and dec_deg together")
    if "ra_deg" not in names and any(c in names for c in STAR_COLUMNS[2:]):
        raise MeasurementError(f"{source}:{line}: proper motion and parallax need ra_deg, dec_deg")
    optional = ("sigma_arcsec", "pressure_hpa", "temperature_c") + STAR_COLUMNS
    values, strings = _columns(source, header, rows, LEG_COLUMNS + offsets + optional, ("utc", "star"))
    _positive(source, rows, values, "sigma_arcsec")
    n = len(rows)
    nan = np.full(n, np.nan)
    if "pressure_hpa" in values:
        bad = np.flatnonzero(~((values["pressure_hpa"] >= 0.0) & (values["pressure_hpa"] <= 1100.0)))
        if len(bad):
            raise MeasurementError(f"{source}:{rows[bad[0]][0]}: pressure_hpa: must be within [0, 1100], got "
                                   f"{values['pressure_hpa'][bad[0]]:g}")
    if "temperature_c" in values:
        bad = np.flatnonzero(~((values["temperature_c"] >= -90.0) & (values["temperature_c"] <= 60.0)))
        if len(bad):
            raise MeasurementError(f"{source}:{rows[bad[0]][0]}: temperature_c: must be within [-90, 60], got "
                                   f"{values['temperature_c'][bad[0]]:g}")
    if "dec_deg" in values:
        bad = np.flatnonzero(~(np.abs(values["dec_deg"]) <= 90.0))
        if len(bad):
            raise MeasurementError(f"{source}:{rows[bad[0]][0]}: dec_deg: must be within [-90, 90], got "
                                   f"{values['dec_deg'][bad[0]]:g}")
    star = ()
    if "star" in strings:
        star = tuple(strings["star"])
        empty = [k for k, s in enumerate(star) if not s]
        if empty:
            raise MeasurementError(f"{source}:{rows[empty[0]][0]}: star: empty (a name or a catalogue number)")
    elif "ra_deg" in values:
        star = ("",) * n
    return SightingRows(
        source=source, line=np.array([ln for ln, _ in rows]), time_ns=_times(source, rows, strings),
        lengths_m=_legs(source, rows, values),
        offset_rad=(np.stack([values["dx_arcsec"], values["dy_arcsec"]], -1) * ARCSEC if measured
                    else np.zeros((n, 2))),
        sigma_rad=values.get("sigma_arcsec", nan) * ARCSEC,
        pressure_hpa=values.get("pressure_hpa", nan), temperature_c=values.get("temperature_c", nan), star=star,
        ra_rad=np.radians(values.get("ra_deg", nan)), dec_rad=np.radians(values.get("dec_deg", nan)),
        **{name: np.nan_to_num(values.get(name, np.zeros(n))) for name in STAR_COLUMNS[2:]})


def _number(values, decimals):
    return [f"{v:.{decimals}f}" for v in values]


def format_poses(rows, comments=(), measured=True, t_s=None):
    """Return the CSV text of laser-tracker poses (the columns :func:`parse_measurements` reads), ``#`` comments
    first; ``measured=False``: a schedule (no sigmas); ``t_s`` ``(N,)`` adds that column (a schedule's times)."""
    from tracker.timeutil import iso_ns

    angles = _uvw_deg(rows.rotation)
    out = io.StringIO()
    for line in comments:
        out.write(f"# {line}\n")
    writer = csv.writer(out, lineterminator="\n")
    with_time = rows.time_ns is not None
    columns = POSE_COLUMNS if measured else POSE_COLUMNS[:-2]
    writer.writerow((columns[:1] if with_time else ()) + (("t_s",) if t_s is not None else ()) + columns[1:])
    for k in range(len(rows.line)):
        sigmas = [f"{rows.sigma_m[k] * 1000.0:.9g}", f"{math.degrees(rows.sigma_rad[k]):.9g}"] if measured else []
        writer.writerow(([iso_ns(rows.time_ns[k], 3)] if with_time else [])
                        + ([f"{t_s[k]:.3f}"] if t_s is not None else [])
                        + _number(rows.lengths_m[k] * 1000.0, 6) + _number(rows.position_m[k] * 1000.0, 6)
                        + _number(angles[k], 9) + sigmas)
    return out.getvalue()


def format_sightings(rows, comments=()):
    """Return the CSV text of sightings (star by name, by coordinates, or a satellite)."""
    from tracker.timeutil import iso_ns

    out = io.StringIO()
    for line in comments:
        out.write(f"# {line}\n")
    writer = csv.writer(out, lineterminator="\n")
    by_name = bool(rows.star) and any(rows.star)
    target = ["star"] if by_name else (["ra_deg", "dec_deg", "pm_ra_mas_yr", "pm_dec_mas_yr"] if rows.star else [])
    optional = [(name, values, scale) for name, values, scale in (
        ("sigma_arcsec", rows.sigma_rad, ARCSEC), ("pressure_hpa", rows.pressure_hpa, 1.0),
        ("temperature_c", rows.temperature_c, 1.0)) if np.all(np.isfinite(values))]  # a column only when known
    writer.writerow(["utc", *LEG_COLUMNS, *target, "dx_arcsec", "dy_arcsec", *(name for name, _, _ in optional)])
    for k in range(len(rows.line)):
        if by_name:
            where = [rows.star[k]]
        elif rows.star:
            where = _number([math.degrees(rows.ra_rad[k]), math.degrees(rows.dec_rad[k])], 9) + _number(
                [rows.pm_ra_mas_yr[k], rows.pm_dec_mas_yr[k]], 3)
        else:
            where = []
        writer.writerow([iso_ns(rows.time_ns[k], 3), *_number(rows.lengths_m[k] * 1000.0, 6), *where,
                         *_number(rows.offset_rad[k] / ARCSEC, 4),
                         *(f"{values[k] / scale:.9g}" for _, values, scale in optional)])
    return out.getvalue()


def _uvw_deg(rotation):
    r = np.asarray(rotation, dtype=float)
    v = np.arcsin(np.clip(-r[..., 2, 0], -1.0, 1.0))
    u = np.arctan2(r[..., 2, 1], r[..., 2, 2])
    w = np.arctan2(r[..., 1, 0], r[..., 0, 0])
    return np.degrees(np.stack([u, v, w], -1))
