"""tracker.sky.oem: CCSDS OEM reading, interpolation, frames and covariance, checked by independent routes.

Truth is Skyfield's ``EarthSatellite.at(t)`` (SGP4 -> TEME -> GCRS) of a synthetic LEO element set.
The OEMs are written here, in the frame they declare, by routes that share no code with the reader:

- EME2000: the GCRS truth turned by a frame bias built here from the IERS 2003 angles as an exact
  product of rotations (the reader uses Skyfield's second-order matrix);
- ITRF: SGP4's own TEME output (python-sgp4, not Skyfield) turned by GMST 1982 and polar motion
  written here (Vallado's TEME -> PEF -> ITRF; the reader uses Skyfield's ``itrs`` frame);
- epochs in TAI, TT and GPS written with the offsets typed in here (TAI - UTC = 37 s in 2025).

The interpolation error is measured against SGP4 and, to separate it from SGP4's own
velocity/position inconsistency (its velocity is not the derivative of its position, to ~2 cm/s,
which Hermite interpolation inherits), against an exact two-body orbit. ``pytest -s`` prints the
table.
"""

import datetime as dt
import json
import math
import pathlib
import re

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from sgp4.api import WGS72, Satrec, jday
from sgp4.exporter import export_tle
from skyfield.api import EarthSatellite, load
from skyfield.data import iers

from tracker.exceptions import TrackerError
from tracker.sky.oem import PSD_TOLERANCE, EphemerisError, read_oem
from tracker.sky.oem import frames as oem_frames
from tracker.sky.oem import interp as oem_interp
from tracker.sky.oem.parse import COVARIANCE_KEYS, parse_epoch, parse_number

DATA = pathlib.Path(__file__).parent / "data"
FINALS = DATA / "finals2000A-2025-05-06.all"  # UT1-UTC and polar motion, May-June 2025
MINIMAL_KVN = DATA / "oem" / "minimal.oem"
MINIMAL_XML = DATA / "oem" / "minimal.xml"
EPOCH = dt.datetime(2025, 5, 20)  # UTC, inside the finals excerpt
STEP_S = 60.0
SPAN_S = 3 * 3600.0
TAI_MINUS_UTC_S = {"UTC": 0.0, "TAI": 37.0, "TT": 37.0 + 32.184, "GPS": 37.0 - 19.0}  # scale - UTC in 2025
ARCSEC = math.pi / 648000.0
MU_M3_S2 = 3.986004418e14
RANGES_M = (350e3, 2000e3)


# ------------------------------------------------------------------------------ independent pieces

def r1(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def r2(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


def r3(a):
    """Passive rotation about z (a vector's coordinates in axes turned by ``a``)."""
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.moveaxis(np.array([[c, s, z], [-s, c, z], [z, z, o]]), -1, 0) if np.ndim(a) else \
        np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def frame_bias():
    """IERS Conventions (2003) ch. 5: r_J2000 = R1(-eta0) R2(xi0) R3(da0) r_ICRS, exact rotations."""
    xi0, eta0, da0 = -0.0166170 * ARCSEC, -0.0068192 * ARCSEC, -0.01460 * ARCSEC
    return r1(-eta0) @ r2(xi0) @ r3(da0)


def gmst1982(whole_ut1, fraction_ut1):
    """GMST 1982 (AIAA 2006-6753 eq. C-5) in radians and its rate in rad/s, from a split UT1 Julian date."""
    days = (whole_ut1 - 2451545.0) + fraction_ut1
    t = days / 36525.0
    seconds = (((whole_ut1 - 2451545.0) * 86400.0) % 86400.0 + fraction_ut1 * 86400.0
               + 67310.54841 + (8640184.812866 + (0.093104 - 6.2e-6 * t) * t) * t) % 86400.0
    rate = (1.0 + (8640184.812866 + (2 * 0.093104 - 3 * 6.2e-6 * t) * t) / (36525.0 * 86400.0)) * 2 * math.pi / 86400.0
    return seconds / 86400.0 * 2 * math.pi, rate


def polar_motion(t):
    """(N, 3, 3) ITRS <- TIRS: W^T with W = R3(-s') R2(xp) R1(yp) (IERS 2010 eq. 5.3), angles from ``t``'s table."""
    sprime, x, y = (np.atleast_1d(a) * ARCSEC for a in t.polar_motion_angles())
    return np.array([(r3(-s) @ r2(a) @ r1(b)).T for s, a, b in zip(sprime, x, y)])


def rtn_rows(position, velocity):
    """RTN axes (rows) of one inertial state, written out."""
    radial = position / np.linalg.norm(position)
    normal = np.cross(position, velocity)
    normal /= np.linalg.norm(normal)
    return np.array([radial, np.cross(normal, radial), normal])


def two_body(offset_s):
    """An exact circular two-body orbit (GCRF): position (m), velocity (m/s)."""
    a, inc, raan = 6_771_000.0, math.radians(51.6), math.radians(324.0)
    n = math.sqrt(MU_M3_S2 / a ** 3)
    u = n * np.asarray(offset_s)
    orbit_r = np.stack([a * np.cos(u), a * np.sin(u), 0 * u], 1)
    orbit_v = np.stack([-a * n * np.sin(u), a * n * np.cos(u), 0 * u], 1)
    turn = r3(raan).T @ r1(inc).T  # active: tilt by the inclination, then turn the node to the RAAN
    return orbit_r @ turn.T, orbit_v @ turn.T


def epoch_text(offset_s, time_system="UTC"):
    when = EPOCH + dt.timedelta(seconds=float(offset_s) + TAI_MINUS_UTC_S[time_system])
    return when.strftime("%Y-%m-%dT%H:%M:%S.%f")


def line_of(text, fragment, occurrence=1):
    """1-based line number of the ``occurrence``-th line holding ``fragment``."""
    hits = [n for n, line in enumerate(text.splitlines(), 1) if fragment in line]
    return hits[occurrence - 1]


# ------------------------------------------------------------------------------------------ writers

def segment_kvn(seg):
    epochs = seg.get("epochs") or [epoch_text(s, seg.get("time_system", "UTC")) for s in seg["offsets"]]
    meta = [("OBJECT_NAME", "OEMTEST"), ("OBJECT_ID", "2025-140A"), ("CENTER_NAME", "EARTH"),
            ("REF_FRAME", seg.get("frame", "EME2000")), ("TIME_SYSTEM", seg.get("time_system", "UTC")),
            ("START_TIME", epochs[0])]
    if seg.get("useable"):
        meta += [("USEABLE_START_TIME", seg["useable"][0]), ("USEABLE_STOP_TIME", seg["useable"][1])]
    meta.append(("STOP_TIME", epochs[-1]))
    if seg.get("interpolation"):
        meta += [("INTERPOLATION", seg["interpolation"][0]), ("INTERPOLATION_DEGREE", str(seg["interpolation"][1]))]
    lines = ["META_START"] + [f"{k} = {v}" for k, v in meta] + ["META_STOP", ""]
    accelerations = seg["acceleration"] / 1e3 if seg.get("acceleration") is not None else [None] * len(epochs)
    for e, r, v, a in zip(epochs, seg["position"] / 1e3, seg["velocity"] / 1e3, accelerations):
        lines.append(f"{e} {r[0]:.9f} {r[1]:.9f} {r[2]:.9f} {v[0]:.12f} {v[1]:.12f} {v[2]:.12f}"
                     + ("" if a is None else f" {a[0]:.15f} {a[1]:.15f} {a[2]:.15f}"))
    if seg.get("covariances"):
        lines += ["", "COVARIANCE_START"]
        for epoch, frame, c in seg["covariances"]:
            lines.append(f"EPOCH = {epoch}")
            if frame:
                lines.append(f"COV_REF_FRAME = {frame}")
            lines += [" ".join(f"{c[i, j] / 1e6:.16e}" for j in range(i + 1)) for i in range(6)]
        lines.append("COVARIANCE_STOP")
    return lines + [""]


def segment_xml(seg):
    epochs = seg.get("epochs") or [epoch_text(s, seg.get("time_system", "UTC")) for s in seg["offsets"]]
    meta = [("OBJECT_NAME", "OEMTEST"), ("OBJECT_ID", "2025-140A"), ("CENTER_NAME", "EARTH"),
            ("REF_FRAME", seg.get("frame", "EME2000")), ("TIME_SYSTEM", seg.get("time_system", "UTC")),
            ("START_TIME", epochs[0]), ("STOP_TIME", epochs[-1])]
    if seg.get("interpolation"):
        meta += [("INTERPOLATION", seg["interpolation"][0]), ("INTERPOLATION_DEGREE", str(seg["interpolation"][1]))]
    out = ["<ndm:segment>", "<ndm:metadata>"] + [f"  <ndm:{k}>{v}</ndm:{k}>" for k, v in meta] + ["</ndm:metadata>",
                                                                                            "<ndm:data>"]
    names = ("X", "Y", "Z", "X_DOT", "Y_DOT", "Z_DOT")
    for e, r, v in zip(epochs, seg["position"] / 1e3, seg["velocity"] / 1e3):
        values = [f"{x:.9f}" for x in r] + [f"{x:.12f}" for x in v]
        out.append("<ndm:stateVector><ndm:EPOCH>" + e + "</ndm:EPOCH>"
                   + "".join(f"<ndm:{k}>{x}</ndm:{k}>" for k, x in zip(names, values)) + "</ndm:stateVector>")
    for epoch, frame, c in seg.get("covariances", ()):
        out += ["<ndm:covarianceMatrix>", f"<ndm:EPOCH>{epoch}</ndm:EPOCH>"]
        if frame:
            out.append(f"<ndm:COV_REF_FRAME>{frame}</ndm:COV_REF_FRAME>")
        lower = c[np.tril_indices(6)] / 1e6
        out += [f"<ndm:{k} units='{'km**2' if 'DOT' not in k else 'km**2/s' if k.count('DOT') == 1 else 'km**2/s**2'}'>"
                f"{x:.16e}</ndm:{k}>" for k, x in zip(COVARIANCE_KEYS, lower)]
        out.append("</ndm:covarianceMatrix>")
    return out + ["</ndm:data>", "</ndm:segment>"]


def write(tmp_path, name, segments, fmt="KVN"):
    """Write an OEM of ``segments`` (dicts: offsets, position, velocity, frame, time_system, ...)."""
    if fmt == "KVN":
        lines = ["CCSDS_OEM_VERS = 2.0", "COMMENT written by tests/test_oem.py", "CREATION_DATE = 2025-05-19T00:00:00",
                 "ORIGINATOR = TRACKER TESTS", ""]
        for seg in segments:
            lines += segment_kvn(seg)
    else:  # the NDM combined instantiation, namespace-prefixed: exercises <ndm> and prefix stripping
        lines = ['<?xml version="1.0" encoding="UTF-8"?>',
                 '<ndm:ndm xmlns:ndm="urn:ccsds:schema:ndmxml:3.0" id="CCSDS_NDM_VERS" version="3.0">',
                 '<ndm:oem id="CCSDS_OEM_VERS" version="2.0">', "<ndm:header>",
                 "<ndm:COMMENT>written by tests/test_oem.py</ndm:COMMENT>",
                 "<ndm:CREATION_DATE>2025-05-19T00:00:00</ndm:CREATION_DATE>",
                 "<ndm:ORIGINATOR>TRACKER TESTS</ndm:ORIGINATOR>", "</ndm:header>", "<ndm:body>"]
        for seg in segments:
            lines += segment_xml(seg)
        lines += ["</ndm:body>", "</ndm:oem>", "</ndm:ndm>", ""]
    path = tmp_path / name
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


# ----------------------------------------------------------------------------------------- fixtures

@pytest.fixture(scope="module")
def ts():
    """Skyfield's built-in UT1, with the polar motion of the finals excerpt."""
    timescale = load.timescale(builtin=True)
    with open(FINALS, "rb") as f:
        iers.install_polar_motion_table(timescale, iers.parse_x_y_dut1_from_finals_all(f))
    return timescale


def synthetic_tle(epoch):
    sat = Satrec()
    jd, fr = jday(epoch.year, epoch.month, epoch.day, epoch.hour, epoch.minute, epoch.second)
    sat.sgp4init(WGS72, "i", 99350, jd + fr - 2433281.5, 0.0, 0.0, 0.0, 1.0e-4, 0.0, math.radians(51.6), 0.0,
                 15.59 * 2 * math.pi / 1440.0, math.radians(324.0))
    sat.classification, sat.intldesg = "U", "25140A"
    return export_tle(sat)


@pytest.fixture(scope="module")
def sat(ts):
    return EarthSatellite(*synthetic_tle(EPOCH), "OEMTEST", ts)


@pytest.fixture(scope="module")
def grid(ts, sat):
    """The states every 60 s over 3 h, in GCRS (truth) and in the other frames by independent routes."""
    offsets = np.arange(0.0, SPAN_S + 1.0, STEP_S)
    t = ts.utc(EPOCH.year, EPOCH.month, EPOCH.day, 0, 0, offsets)
    at = sat.at(t)
    gcrs_r, gcrs_v = at.position.m.T, at.velocity.m_per_s.T
    b = frame_bias()
    # ITRF: python-sgp4's TEME, GMST 1982 and polar motion, all written above (no Skyfield frames)
    jd, fr = jday(EPOCH.year, EPOCH.month, EPOCH.day, 0, 0, 0.0)
    _, teme_r, teme_v = sat.model.sgp4_array(np.full(len(offsets), jd), fr + offsets / 86400.0)
    theta, rate = gmst1982(t.whole, t.ut1_fraction)
    pef_r = np.einsum("nij,nj->ni", r3(theta), teme_r * 1e3)
    spin = np.array([0.0, 0.0, 1.0]) * rate[:, None]
    pef_v = np.einsum("nij,nj->ni", r3(theta), teme_v * 1e3) - np.cross(spin, pef_r)
    w = polar_motion(t)
    return {
        "offsets": offsets, "t": t,
        "GCRF": (gcrs_r, gcrs_v),
        "EME2000": (gcrs_r @ b.T, gcrs_v @ b.T),
        "ITRF2014": (np.einsum("nij,nj->ni", w, pef_r), np.einsum("nij,nj->ni", w, pef_v)),
    }


@pytest.fixture(scope="module")
def queries(ts, sat):
    """Off-grid times: every midpoint, and 300 random times, with the truth there."""
    rng = np.random.default_rng(20250520)
    offsets = np.sort(np.concatenate([np.arange(STEP_S / 2, SPAN_S, STEP_S), rng.uniform(0.0, SPAN_S, 300)]))
    t = ts.utc(EPOCH.year, EPOCH.month, EPOCH.day, 0, 0, offsets)
    at = sat.at(t)
    return {"offsets": offsets, "t": t, "r": at.position.m.T, "v": at.velocity.m_per_s.T}


def spec(grid, frame="EME2000", **kwargs):
    r, v = grid["ITRF2014" if frame.startswith("ITRF") else "GCRF" if frame in ("GCRF", "ICRF") else frame]
    return {"offsets": grid["offsets"], "position": r, "velocity": v, "frame": frame, **kwargs}


def errors(ephemeris, queries):
    r, v = ephemeris.gcrs(queries["t"])
    return np.linalg.norm(r - queries["r"], axis=1), np.linalg.norm(v - queries["v"], axis=1)


# ------------------------------------------------------------------------- independent routes agree

def test_frame_bias_written_here_matches_skyfield():
    assert np.abs(frame_bias() - oem_frames.bias()).max() < 1e-14  # Skyfield keeps second order on the diagonal only


def test_itrf_route_written_here_matches_skyfield(grid, sat):
    """Not used by the reader; only shows the ITRF test files agree with Skyfield's own ITRS (whose velocity
    turns about the ITRS z axis, not the rotation axis: ~1 mm/s off with this pole offset)."""
    from skyfield.framelib import itrs

    sky_r, sky_v = sat.at(grid["t"]).frame_xyz_and_velocity(itrs)
    assert np.abs(sky_r.m.T - grid["ITRF2014"][0]).max() < 2e-3
    assert np.abs(sky_v.m_per_s.T - grid["ITRF2014"][1]).max() < 2e-3


# --------------------------------------------------------------------------- frames, formats, times

@pytest.mark.parametrize("fmt", ["KVN", "XML"])
@pytest.mark.parametrize("frame", ["EME2000", "GCRF", "ICRF", "ITRF2014", "ITRF-97", "ITRF2000"])
def test_gcrs_states_match_skyfield(tmp_path, grid, queries, fmt, frame):
    path = write(tmp_path, f"sat-{frame}.{fmt.lower()}", [spec(grid, frame, interpolation=("LAGRANGE", 9))], fmt)
    ephemeris = read_oem(path)
    assert ephemeris.format == fmt and ephemeris.segments[0].ref_frame == frame
    assert ephemeris.needs_earth_orientation == frame.startswith("ITRF")
    position_error, velocity_error = errors(ephemeris, queries)
    # Lagrange 9 interpolates SGP4 to ~5 um, 6 nm/s; the ITRF route's velocity turns at the GMST 1982 rate
    # (Skyfield's TEME velocity and the reader take ANGVEL): 6e-5 m/s. A frame-bias sign error would be
    # 1.5 m, a polar-motion or UT1 slip metres, a wrong w x r 1 km/s.
    bound_r, bound_v = (5e-5, 1e-4) if frame.startswith("ITRF") else (5e-5, 1e-6)
    assert position_error.max() < bound_r
    assert velocity_error.max() < bound_v


def test_without_polar_motion_itrf_states_move_by_polar_motion(tmp_path, grid, queries):
    path = write(tmp_path, "itrf.oem", [spec(grid, "ITRF2020", interpolation=("LAGRANGE", 9))])
    builtin = load.timescale(builtin=True)  # no polar-motion table
    t = builtin.tt_jd(queries["t"].whole, queries["t"].tt_fraction)
    shift = np.linalg.norm(read_oem(path).gcrs(t)[0] - queries["r"], axis=1)
    assert 1.0 < shift.max() < 30.0  # 0.1-0.5 arcsec of pole offset at 6800 km


@pytest.mark.parametrize("time_system", ["TAI", "TT", "GPS"])
def test_time_systems(tmp_path, grid, queries, time_system):
    reference = read_oem(write(tmp_path, "utc.oem", [spec(grid, interpolation=("LAGRANGE", 9))]))
    other = read_oem(write(tmp_path, f"{time_system}.oem", [spec(grid, time_system=time_system,
                                                                    interpolation=("LAGRANGE", 9))]))
    assert other.segments[0].time_system == time_system
    assert np.abs(other.gcrs(queries["t"])[0] - reference.gcrs(queries["t"])[0]).max() < 1e-6


def test_utc_epochs_across_a_leap_second(tmp_path):
    """21 states a minute apart in SI seconds across 2016-12-31T23:59:60 UTC; interpolation runs on TT.

    A two-body orbit, smooth in TAI (SGP4 itself is not: it runs on UTC minutes, so it jumps 1 s there).
    """
    builtin = load.timescale(builtin=True)
    offsets = np.arange(0.0, 1201.0, 60.0)  # SI seconds from 2016-12-31T23:50:00 UTC = 23:50:36 TAI
    base = dt.datetime(2016, 12, 31, 23, 50)
    labels = [(base + dt.timedelta(seconds=s - (s > 600))).strftime("%Y-%m-%dT%H:%M:%S") if s != 600
              else "2016-12-31T23:59:60" for s in offsets]
    r, v = two_body(offsets)
    path = write(tmp_path, "leap.oem", [{"offsets": offsets, "epochs": labels, "position": r, "velocity": v,
                                         "frame": "GCRF", "interpolation": ("LAGRANGE", 7)}])
    ephemeris = read_oem(path)
    assert ephemeris.segments[0].epochs.utc_iso()[10] == "2016-12-31T23:59:60Z"
    middle = np.arange(30.0, 1200.0, 60.0)
    got, _ = ephemeris.gcrs(builtin.tai(2016, 12, 31, 23, 50, 36.0 + middle))
    assert np.linalg.norm(got - two_body(middle)[0], axis=1).max() < 1e-3  # 1 s off would be 7.6 km


def test_shift_evaluates_later(tmp_path, grid, queries):
    ephemeris = read_oem(write(tmp_path, "itrf.oem", [spec(grid, "ITRF2014", interpolation=("LAGRANGE", 9))]))
    t = queries["t"][10:20]
    shifted = ephemeris.gcrs(t, shift_s=0.25)[0]
    later = ephemeris.gcrs(t.ts.tt_jd(t.whole, t.tt_fraction + 0.25 / 86400.0))[0]
    assert np.abs(shifted - later).max() < 1e-6


# -------------------------------------------------------------------------- interpolation accuracy

MEASURED = {}


@pytest.mark.parametrize("method, degree, bound_sgp4_m, bound_two_body_m", [
    ("LAGRANGE", 5, 0.05, 0.05), ("LAGRANGE", 7, 5e-4, 5e-4), ("LAGRANGE", 9, 5e-5, 5e-6),
    ("HERMITE", 3, 1.0, 1.0), ("HERMITE", 5, 1.0, 1e-3), ("HERMITE", 7, 1.0, 1e-6),
])
def test_interpolation_error(tmp_path, grid, queries, method, degree, bound_sgp4_m, bound_two_body_m):
    """Measured at off-grid times over 3 h (ends included) of 60 s states, 350-400 km altitude."""
    path = write(tmp_path, "sgp4.oem", [spec(grid, interpolation=(method, degree))])
    ephemeris = read_oem(path)
    assert (ephemeris.segments[0].interpolation, ephemeris.segments[0].degree) == (method, degree)
    sgp4_r, sgp4_v = errors(ephemeris, queries)

    r, v = two_body(grid["offsets"])
    path = write(tmp_path, "kepler.oem", [{"offsets": grid["offsets"], "position": r, "velocity": v,
                                           "frame": "GCRF", "interpolation": (method, degree)}])
    truth_r, truth_v = two_body(queries["offsets"])
    got_r, got_v = read_oem(path).gcrs(queries["t"])
    kepler_r = np.linalg.norm(got_r - truth_r, axis=1)
    kepler_v = np.linalg.norm(got_v - truth_v, axis=1)

    MEASURED[(method, degree)] = (sgp4_r.max(), sgp4_v.max(), kepler_r.max(), kepler_v.max())
    def angles(error_m):
        return " / ".join(f"{error_m / distance * 1e6:.2g}" for distance in RANGES_M)

    print(f"\n{method:8s} {degree}: vs SGP4 {sgp4_r.max():.1e} m ({angles(sgp4_r.max())} urad at 350 / 2000 km),"
          f" {sgp4_v.max():.1e} m/s; vs two-body {kepler_r.max():.1e} m ({angles(kepler_r.max())} urad),"
          f" {kepler_v.max():.1e} m/s")
    assert sgp4_r.max() < bound_sgp4_m
    assert kepler_r.max() < bound_two_body_m


@pytest.mark.parametrize("method, degree", [("HERMITE", 5), ("LAGRANGE", 7)])
def test_accelerations(tmp_path, ts, method, degree):
    """Nine-column states: Hermite takes the velocity from (velocity, acceleration); Lagrange ignores them."""
    offsets = np.arange(0.0, 3601.0, 60.0)
    r, v = two_body(offsets)
    a = -MU_M3_S2 * r / np.linalg.norm(r, axis=1)[:, None] ** 3
    base = {"offsets": offsets, "position": r, "velocity": v, "frame": "GCRF", "interpolation": (method, degree)}
    plain = read_oem(write(tmp_path, "six.oem", [base]))
    nine = read_oem(write(tmp_path, "nine.oem", [dict(base, acceleration=a)]))
    assert nine.segments[0].acceleration_m_s2.shape == (61, 3) and plain.segments[0].acceleration_m_s2 is None
    middle = np.arange(30.0, 3600.0, 60.0)
    t = ts.utc(EPOCH.year, EPOCH.month, EPOCH.day, 0, 0, middle)
    truth_r, truth_v = two_body(middle)
    (r6, v6), (r9, v9) = plain.gcrs(t), nine.gcrs(t)
    assert np.array_equal(r6, r9)
    error6, error9 = (np.linalg.norm(x - truth_v, axis=1).max() for x in (v6, v9))
    if method == "HERMITE":
        assert error9 < error6 / 10
    else:
        assert error9 == error6


def test_line_endings_and_byte_order_mark(tmp_path):
    text = "\ufeff" + MINIMAL_KVN.read_text().replace("\n", "\r\n")
    path = tmp_path / "crlf.oem"
    path.write_text(text, encoding="utf-8", newline="")
    assert np.array_equal(read_oem(path).segments[0].position_m, read_oem(MINIMAL_KVN).segments[0].position_m)
    path.write_text(text.replace("ORIGINATOR = TRACKER TESTS", "ORIGINATOR"), encoding="utf-8", newline="")
    check_error(path, 4, "expected KEYWORD = VALUE in the header")


def test_default_interpolation_is_lagrange_7(tmp_path, grid, queries):
    ephemeris = read_oem(write(tmp_path, "plain.oem", [spec(grid)]))
    segment = ephemeris.segments[0]
    assert (segment.interpolation, segment.degree, segment.interpolation_source) == ("LAGRANGE", 7, "default")
    assert errors(ephemeris, queries)[0].max() < 5e-4


def test_many_times_vectorised(tmp_path, grid, ts):
    ephemeris = read_oem(write(tmp_path, "sat.oem", [spec(grid, interpolation=("LAGRANGE", 9))]))
    t = ts.utc(EPOCH.year, EPOCH.month, EPOCH.day, 0, 0, np.linspace(0.0, SPAN_S, 200_000))
    r, v = ephemeris.gcrs(t)
    assert r.shape == v.shape == (200_000, 3) and np.isfinite(r).all()
    # and at the nodes themselves the states come back as written (to the file's rounding)
    r, _ = ephemeris.state(grid["t"])
    assert np.abs(r - grid["EME2000"][0]).max() < 1e-5


# ---------------------------------------------------------------------------------- useable spans

def test_useable_span_refusal(tmp_path, grid, ts):
    useable = (epoch_text(600), epoch_text(9000))
    path = write(tmp_path, "useable.oem", [spec(grid, useable=useable, interpolation=("LAGRANGE", 9))])
    ephemeris = read_oem(path)
    text = path.read_text()
    inside = ts.utc(2025, 5, 20, 0, 0, [600.0, 4000.0, 9000.0])
    assert ephemeris.gcrs(inside)[0].shape == (3, 3)
    late = ts.utc(2025, 5, 20, 2, 40, [0.0, 600.0])
    with pytest.raises(EphemerisError) as info:
        ephemeris.gcrs(late)
    assert str(info.value) == (
        f"{path}:{line_of(text, 'USEABLE_STOP_TIME')}: requested 2025-05-20T02:40:00.000Z..2025-05-20T02:50:00.000Z"
        " UTC is outside the useable span 2025-05-20T00:10:00.000Z..2025-05-20T02:30:00.000Z UTC"
        " (USEABLE_START_TIME..USEABLE_STOP_TIME)")
    early = ts.utc(2025, 5, 20, 0, 5, [0.0, 600.0])  # 00:05 out, 00:15 in
    with pytest.raises(EphemerisError, match=rf"^{re.escape(str(path))}:{line_of(text, 'USEABLE_START_TIME')}:"
                                             r" requested .*\(1 of the 2 times, first 2025-05-20T00:05:00.000Z\)"):
        ephemeris.gcrs(early)
    spans = ephemeris.useable_spans()
    assert spans[0][0].utc_iso() == "2025-05-20T00:10:00Z" and spans[0][1].utc_iso() == "2025-05-20T02:30:00Z"


def test_without_useable_keywords_start_and_stop_bound(tmp_path, grid, ts):
    path = write(tmp_path, "plain.oem", [spec(grid)])
    with pytest.raises(EphemerisError, match=rf":{line_of(path.read_text(), 'STOP_TIME')}: .*"
                                             r"2025-05-20T00:00:00.000Z..2025-05-20T03:00:00.000Z UTC"
                                             r" \(START_TIME..STOP_TIME\)$"):
        read_oem(path).gcrs(ts.utc(2025, 5, 20, 3, 0, 1.0))


def test_segments_share_an_endpoint_and_refuse_a_gap(tmp_path, grid, queries, ts):
    """Two segments meeting at 01:30, the first in EME2000, the second in ITRF."""
    first, second = spec(grid), spec(grid, "ITRF2014")
    for seg, keep in ((first, grid["offsets"] <= 5400), (second, grid["offsets"] >= 5400)):
        seg.update(offsets=seg["offsets"][keep], position=seg["position"][keep], velocity=seg["velocity"][keep],
                   interpolation=("LAGRANGE", 9))
    ephemeris = read_oem(write(tmp_path, "two.oem", [first, second]))
    assert [s.frame for s in ephemeris.segments] == ["EME2000", "ITRS"]
    assert errors(ephemeris, queries)[0].max() < 1e-4  # each segment's ends: windows shifted inwards
    gap = dict(second, offsets=second["offsets"][5:], position=second["position"][5:],
               velocity=second["velocity"][5:])
    path = write(tmp_path, "gap.oem", [first, gap])
    with pytest.raises(EphemerisError, match="outside the useable spans 2025-05-20T00:00:00.000Z..2025-05-20T01:30"
                                             ":00.000Z, 2025-05-20T01:35:00.000Z..2025-05-20T03:00:00.000Z UTC"):
        read_oem(path).gcrs(ts.utc(2025, 5, 20, 1, 32))


# ----------------------------------------------------------------------------------- covariances

def random_covariance(rng, sigma_m=(30.0, 200.0, 10.0), sigma_m_s=(0.2, 0.03, 0.01)):
    a = rng.normal(size=(6, 6)) * 0.3 + np.eye(6)
    correlation = a @ a.T
    d = 1.0 / np.sqrt(np.diag(correlation))
    correlation = correlation * d[:, None] * d[None, :]
    sigma = np.array(sigma_m + sigma_m_s)
    return correlation * sigma[:, None] * sigma[None, :]


def rotated(q, c):
    big = np.zeros((6, 6))
    big[:3, :3] = big[3:, 3:] = q
    return big.T @ c @ big  # from the frame whose axes are the rows of q to the inertial axes


def test_rtn_covariance_round_trip(tmp_path, grid, ts, sat):
    rng = np.random.default_rng(1)
    c1, c2 = random_covariance(rng), random_covariance(rng, (50.0, 400.0, 20.0))
    path = write(tmp_path, "cov.oem", [spec(grid, interpolation=("LAGRANGE", 9), covariances=[
        (epoch_text(3600), "RTN", c1), (epoch_text(7200), "RSW", c2)])])
    ephemeris = read_oem(path)
    assert ephemeris.has_covariance
    t = ts.utc(2025, 5, 20, 0, 0, [3600.0, 5400.0, 1800.0, 9000.0])
    at = sat.at(t)
    q = [rtn_rows(r, v) for r, v in zip(at.position.m.T, at.velocity.m_per_s.T)]
    expected = [rotated(q[0], c1), rotated(q[1], 0.5 * (c1 + c2)), rotated(q[2], c1), rotated(q[3], c2)]
    got = ephemeris.covariance_gcrs(t)
    for g, e in zip(got, expected):
        assert np.abs(g - e).max() < 1e-9 * np.abs(e).max()
    assert np.allclose(ephemeris.position_covariance_gcrs(t), got[:, :3, :3], rtol=0, atol=0)
    assert np.isclose(np.trace(got[0][:3, :3]), np.trace(c1[:3, :3]))


@pytest.mark.parametrize("fmt", ["KVN", "XML"])
def test_eme2000_covariance(tmp_path, grid, ts, fmt):
    rng = np.random.default_rng(2)
    c = random_covariance(rng)
    path = write(tmp_path, "cov", [spec(grid, interpolation=("LAGRANGE", 9),
                                        covariances=[(epoch_text(3600), None, c)])], fmt)
    got = read_oem(path).covariance_gcrs(ts.utc(2025, 5, 20, 1))[0]
    assert np.abs(got - rotated(frame_bias(), c)).max() < 1e-9 * np.abs(c).max()
    assert np.abs(got - c).max() > 1e-8 * np.abs(c).max()  # the bias does show


def test_itrf_covariance_keeps_its_axis(tmp_path, grid, ts, sat):
    """sigma along the satellite's radius (ITRF) stays along its radius (GCRS)."""
    k = 60  # the state at 01:00
    radial = grid["ITRF2014"][0][k] / np.linalg.norm(grid["ITRF2014"][0][k])
    c = np.diag([1.0, 1.0, 1.0, 1e-4, 1e-4, 1e-4])
    c[:3, :3] += 400.0 * np.outer(radial, radial)
    path = write(tmp_path, "itrf-cov.oem", [spec(grid, "ITRF2014", interpolation=("LAGRANGE", 9),
                                                 covariances=[(epoch_text(3600), None, c)])])
    t = ts.utc(2025, 5, 20, 1)
    got = read_oem(path).position_covariance_gcrs(t)[0]
    values, vectors = np.linalg.eigh(got)
    truth = sat.at(t).position.m / np.linalg.norm(sat.at(t).position.m)
    assert np.allclose(values, [1.0, 1.0, 401.0], rtol=1e-9)
    assert abs(abs(vectors[:, 2] @ truth) - 1.0) < 1e-11


def test_tnw_covariance_is_along_the_velocity(tmp_path, grid, ts, sat):
    c = np.diag([900.0, 4.0, 1.0, 1e-4, 1e-4, 1e-4])
    path = write(tmp_path, "tnw.oem", [spec(grid, interpolation=("LAGRANGE", 9),
                                            covariances=[(epoch_text(3600), "TNW", c)])])
    t = ts.utc(2025, 5, 20, 1, 0, [0.0, 1.0])
    got = read_oem(path).position_covariance_gcrs(t)
    v = sat.at(t).velocity.m_per_s.T
    v /= np.linalg.norm(v, axis=1)[:, None]
    assert np.allclose(np.einsum("ni,nij,nj->n", v, got, v), 900.0, rtol=1e-9)


def test_itrs_jacobian_matches_finite_differences(ts):
    t = ts.utc(2025, 5, 20, 1)
    state = np.array([4.0e6, -3.0e6, 4.5e6, 3000.0, 5000.0, -4000.0])
    j = oem_frames.gcrs_jacobian("ITRS", ts.utc(2025, 5, 20, 1, 0, [0.0]))[0]
    numeric = np.empty((6, 6))
    for i in range(6):
        step = np.zeros(6)
        step[i] = 1.0 if i < 3 else 1e-3
        plus = np.hstack(oem_frames.to_gcrs("ITRS", state[None, :3] + step[:3], state[None, 3:] + step[3:], t))
        minus = np.hstack(oem_frames.to_gcrs("ITRS", state[None, :3] - step[:3], state[None, 3:] - step[3:], t))
        numeric[:, i] = (plus - minus)[0] / (2 * step[i])
    assert np.abs(j - numeric).max() < 1e-7


def test_covariance_absent(tmp_path, grid, ts):
    ephemeris = read_oem(write(tmp_path, "plain.oem", [spec(grid)]))
    assert not ephemeris.has_covariance
    with pytest.raises(EphemerisError, match=r":\d+: the segment has no covariance \(no COVARIANCE block\)"):
        ephemeris.position_covariance_gcrs(ts.utc(2025, 5, 20, 1))


# ------------------------------------------------------------------ the shipped minimal files; record

@pytest.mark.parametrize("path", [MINIMAL_KVN, MINIMAL_XML])
def test_minimal_files(path, ts):
    ephemeris = read_oem(path, ts)
    record = json.loads(json.dumps(ephemeris.record()))
    assert record["header"]["ORIGINATOR"] == "TRACKER TESTS" and record["header"]["COMMENT"]
    assert record["segments"][0]["metadata"]["OBJECT_ID"] == "2025-999A"
    assert record["segments"][0]["useable_utc"] == ["2025-05-20T00:01:00.000Z", "2025-05-20T00:04:00.000Z"]
    assert ephemeris.segments[0].epochs.utc_iso()[0] == "2025-05-20T00:00:00Z"
    assert (ephemeris.segments[0].interpolation, ephemeris.segments[0].degree) == ("HERMITE", 3)
    r, v = ephemeris.gcrs(ts.utc(2025, 5, 20, 0, 2, 30.0))
    assert 6.77e6 < np.linalg.norm(r) < 6.79e6 and 7.6e3 < np.linalg.norm(v) < 7.7e3
    c = ephemeris.position_covariance_gcrs(ts.utc(2025, 5, 20, 0, 2))[0]
    assert np.isclose(np.trace(c), 1.0 + 4.0 + 0.25)  # m**2, from km**2 in the file


def test_kvn_and_xml_minimal_files_agree():
    kvn, xml = read_oem(MINIMAL_KVN), read_oem(MINIMAL_XML)
    assert kvn.segments[0].metadata == xml.segments[0].metadata
    assert np.array_equal(kvn.segments[0].position_m, xml.segments[0].position_m)
    assert np.array_equal(kvn.segments[0].covariance, xml.segments[0].covariance)


def test_oem_library_reads_the_same_numbers(tmp_path, grid):
    rng = np.random.default_rng(3)
    """The ``oem`` package (if installed) as an independent reader of our KVN, and writer of the XML we read."""
    oem = pytest.importorskip("oem")
    c = random_covariance(rng)
    path = write(tmp_path, "cross.oem", [spec(grid, interpolation=("LAGRANGE", 9),
                                              covariances=[(epoch_text(3600), "RTN", c)])])
    ours = read_oem(path).segments[0]
    theirs = oem.OrbitEphemerisMessage.open(path)
    assert np.array_equal(np.array([s.position for s in theirs.states]) * 1e3, ours.position_m)
    assert np.allclose(next(iter(theirs.covariances)).matrix * 1e6, ours.covariance[0], rtol=1e-15, atol=0)
    theirs.save_as(tmp_path / "cross.xml", file_format="xml")
    again = read_oem(tmp_path / "cross.xml").segments[0]
    assert np.allclose(again.position_m, ours.position_m, rtol=1e-14, atol=0)
    assert again.covariance_frames == ("RTN",)
    assert np.allclose(again.covariance, ours.covariance, rtol=1e-14, atol=0)


# ------------------------------------------------------------------------------------- bad input

def minimal_kvn():
    return MINIMAL_KVN.read_text()


def second_segment(text, **changes):
    """The minimal file with its segment repeated, the copy's metadata changed."""
    lines = text.splitlines()
    segment = lines[lines.index("META_START"):]
    for key, value in changes.items():
        segment = [f"{key} = {value}" if line.startswith(f"{key} =") else line for line in segment]
    return "\n".join(lines + segment) + "\n"


KVN_CASES = [
    # (id, old, new, fragment locating the expected line in the new text, message pattern)
    ("frame", "REF_FRAME = EME2000", "REF_FRAME = TEME", "REF_FRAME",
     "REF_FRAME TEME is not supported: use one of EME2000, GCRF, ICRF, ITRF-93, ITRF-97, ITRF2000, ITRFyyyy"),
    ("frame case", "REF_FRAME = EME2000", "REF_FRAME = eme2000", "REF_FRAME", r"\(values are case-sensitive\)"),
    ("frame unknown itrf", "REF_FRAME = EME2000", "REF_FRAME = ITRF2030", "REF_FRAME", "REF_FRAME ITRF2030 is not"),
    ("time system", "TIME_SYSTEM = UTC", "TIME_SYSTEM = TDB", "TIME_SYSTEM",
     "TIME_SYSTEM TDB is not supported: use one of UTC, TAI, TT, GPS"),
    ("centre", "CENTER_NAME = EARTH", "CENTER_NAME = MOON", "CENTER_NAME", "CENTER_NAME MOON: this reader takes"),
    ("epoch order", "2025-05-20T00:03:00.000 ", "2025-05-20T00:02:00.000 ", "2025-05-20T00:02:00.000 5870",
     r"epoch 2025-05-20T00:02:00.000 is not after the previous state's 2025-05-20T00:02:00.000 \(line 22\)"),
    ("missing keyword", "OBJECT_ID = 2025-999A\n", "", "META_STOP", "the metadata block at line 6 lacks OBJECT_ID"),
    ("missing keywords", "OBJECT_ID = 2025-999A\nCENTER_NAME = EARTH\n", "", "META_STOP",
     "lacks OBJECT_ID, CENTER_NAME"),
    ("missing header", "ORIGINATOR = TRACKER TESTS\n", "", "META_START", "the header lacks ORIGINATOR"),
    ("number", "5638.857832", "5638.857.832", "5638.857.832", r"X: '5638.857.832' is not a number"),
    ("nan", "-3743.874928", "nan", " nan ", r"Y: 'nan' is not a number"),
    ("fortran exponent", "360.311066", "3.60311066D+02", "D+02", r"Z: '3.60311066D\+02' is not a number"),
    ("columns", " 5.995957711\n", "\n", "2025-05-20T00:01:00.000 ", "6 or 9 numbers, found 5"),
    ("mixed columns", " 5.995957711\n", " 5.995957711 0 0 0\n", "2025-05-20T00:01:00.000 ",
     r"9 numbers, but the segment's first data line \(line 20\) has 6"),
    ("epoch form", "2025-05-20T00:04:00.000 ", "2025-05-20 00:04:00.000 ", "2025-05-20 00:04",
     "an ephemeris data line is an epoch and 6 or 9 numbers, found 7"),
    ("epoch clock", "2025-05-20T00:04:00.000 ", "2025-05-20T00:64:00.000 ", "00:64:00",
     "00:64 is not a time of day"),
    ("epoch date", "2025-05-20T00:04:00.000 ", "2025-02-30T00:04:00.000 ", "2025-02-30", "2025-02 has no day 30"),
    ("epoch doy", "2025-05-20T00:04:00.000 ", "2025-366T00:04:00.000 ", "2025-366", "day of year 366 does not exist"),
    ("linear", "INTERPOLATION = HERMITE", "INTERPOLATION = LINEAR", "INTERPOLATION =",
     "INTERPOLATION LINEAR is not supported: use LAGRANGE or HERMITE"),
    ("method case", "INTERPOLATION = HERMITE", "INTERPOLATION = Hermite", "INTERPOLATION =", "case-sensitive"),
    ("no degree", "INTERPOLATION_DEGREE = 3\n", "", "INTERPOLATION =", "INTERPOLATION without INTERPOLATION_DEGREE"),
    ("degree word", "INTERPOLATION_DEGREE = 3", "INTERPOLATION_DEGREE = seven", "INTERPOLATION_DEGREE",
     "'seven' is not an integer"),
    ("degree zero", "INTERPOLATION_DEGREE = 3", "INTERPOLATION_DEGREE = 0", "INTERPOLATION_DEGREE", r"outside 1\.\.31"),
    ("too few states", "INTERPOLATION = HERMITE\nINTERPOLATION_DEGREE = 3", "INTERPOLATION = LAGRANGE\n"
     "INTERPOLATION_DEGREE = 7", "2025-05-20T00:05:00.000 ", "the segment has 6 states; LAGRANGE of degree 7 needs 8"),
    ("repeated", "OBJECT_NAME = TESTSAT", "OBJECT_NAME = TESTSAT\nOBJECT_NAME = OTHER", "OTHER",
     r"OBJECT_NAME is repeated \(first at line 7\)"),
    ("unknown keyword", "OBJECT_NAME = TESTSAT", "OBJECT_NAME = TESTSAT\nFOO = 1", "FOO", "FOO is not an OEM metadata"),
    ("lower-case keyword", "OBJECT_NAME = TESTSAT", "object_name = TESTSAT", "object_name",
     r"\(keywords are upper case\)"),
    ("empty value", "OBJECT_NAME = TESTSAT", "OBJECT_NAME =", "OBJECT_NAME", "OBJECT_NAME has no value"),
    ("keyword in data", "2025-05-20T00:01:00.000 5638", "REF_FRAME = GCRF\n2025-05-20T00:01:00.000 5638",
     "REF_FRAME = GCRF",
     "REF_FRAME = ... outside a META_START/META_STOP block"),
    ("no META_STOP", "META_STOP\n", "", "2025-05-20T00:00:00.000 ", r"opened at line 6.*\(is META_STOP missing\?\)"),
    ("not an OEM", "CCSDS_OEM_VERS = 2.0", "CCSDS_OPM_VERS = 2.0", "CCSDS_OPM_VERS", "an OEM starts with"),
    ("version", "CCSDS_OEM_VERS = 2.0", "CCSDS_OEM_VERS = 4.0", "CCSDS_OEM_VERS", "4.0 is not an OEM version"),
    ("creation date", "CREATION_DATE = 2025-05-19T12:00:00", "CREATION_DATE = yesterday", "CREATION_DATE",
     "'yesterday' is not a time"),
    ("useable start", "USEABLE_START_TIME = 2025-05-20T00:01:00.000", "USEABLE_START_TIME = 2025-05-19T23:59:00.000",
     "USEABLE_START_TIME", "USEABLE_START_TIME is outside START_TIME..STOP_TIME"),
    ("useable order", "USEABLE_STOP_TIME = 2025-05-20T00:04:00.000", "USEABLE_STOP_TIME = 2025-05-20T00:00:30.000",
     "USEABLE_STOP_TIME", "USEABLE_STOP_TIME is before USEABLE_START_TIME"),
    ("stop before start", "STOP_TIME = 2025-05-20T00:05:00.000", "STOP_TIME = 2025-05-19T00:05:00.000",
     "STOP_TIME = 2025-05-19", "STOP_TIME is before START_TIME"),
    ("state outside", "STOP_TIME = 2025-05-20T00:05:00.000", "STOP_TIME = 2025-05-20T00:04:30.000",
     "2025-05-20T00:05:00.000 ", "epoch 2025-05-20T00:05:00.000 is outside START_TIME..STOP_TIME"),
    ("leap second", "START_TIME = 2025-05-20T00:00:00.000", "START_TIME = 2025-05-19T23:59:60.000", "START_TIME",
     "no leap second at the end of that day"),
    ("leap second not utc", "START_TIME = 2025-05-20T00:00:00.000\n", "START_TIME = 2016-12-31T23:59:60.000\n",
     "START_TIME", None),  # with TIME_SYSTEM = TAI, below
    ("non-PSD", "5.0000000e-07 4.0000000e-06", "3.0000000e-06 4.0000000e-06", "EPOCH =",
     r"the covariance is not positive semi-definite: its correlation matrix has eigenvalue -0\.5 \(tolerance -1e-06\)"),
    ("negative variance", "\n1.0000000e-06\n", "\n-1.0000000e-06\n", "EPOCH =", "negative variance CX_X = -1e-06"),
    ("covariance row", "5.0000000e-07 4.0000000e-06", "5.0000000e-07 4.0000000e-06 0", "4.0000000e-06 0",
     "row 2 of the lower-triangular covariance has 2 numbers, found 3"),
    ("covariance number", "5.0000000e-07 4.0000000e-06", "5.0000000e-07 4.0e-06e", "4.0e-06e",
     r"covariance row 2: '4.0e-06e' is not a number"),
    ("covariance frame", "COV_REF_FRAME = RTN", "COV_REF_FRAME = UVW", "COV_REF_FRAME",
     "COV_REF_FRAME UVW is not supported: use RTN, RSW, TNW or one of"),
    ("covariance epoch", "EPOCH = 2025-05-20T00:02:00.000", "EPOCH = 2025-05-20T00:07:00.000", "EPOCH =",
     r"covariance EPOCH 2025-05-20T00:07:00.000 is outside the segment's states"),
    ("covariance short", "0.0000000e+00 0.0000000e+00 0.0000000e+00 0.0000000e+00 0.0000000e+00 1.0000000e-12\n",
     "", "COVARIANCE_STOP", "the covariance at line 28 stops after 5 of its 6 rows"),
    ("no COVARIANCE_STOP", "COVARIANCE_STOP\n", "", "0.0000000e+00 0.0000000e+00 0.0000000e+00 0.0000000e+00 0.0",
     "COVARIANCE_START at line 27 has no COVARIANCE_STOP"),
]


def check_error(path, line, pattern, action=read_oem):
    with pytest.raises(EphemerisError) as info:
        action(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}:{line}: "), message
    if pattern:
        assert re.search(pattern, message), message
    assert isinstance(info.value, TrackerError) and isinstance(info.value, ValueError)
    return message


@pytest.mark.parametrize("old, new, fragment, pattern", [c[1:] for c in KVN_CASES], ids=[c[0] for c in KVN_CASES])
def test_bad_kvn(tmp_path, old, new, fragment, pattern):
    text = minimal_kvn()
    assert old in text
    text = text.replace(old, new, 1)
    if pattern is None:  # the leap-second case in TAI
        text = text.replace("TIME_SYSTEM = UTC", "TIME_SYSTEM = TAI")
        pattern = "second 60 exists only in UTC, not TAI"
    path = tmp_path / "bad.oem"
    path.write_text(text)
    check_error(path, line_of(text, fragment), pattern)


@pytest.mark.parametrize("changes, key, pattern", [
    ({"TIME_SYSTEM": "TAI"}, "TIME_SYSTEM", r"TIME_SYSTEM TAI differs from UTC \(line 11\)"),
    ({"OBJECT_ID": "2025-998A"}, "OBJECT_ID", "an OEM holds one object"),
    ({}, "USEABLE_START_TIME", r"the useable span overlaps that of the segment at line 6"),
])
def test_bad_second_segment(tmp_path, changes, key, pattern):
    text = second_segment(minimal_kvn(), **changes)
    path = tmp_path / "two.oem"
    path.write_text(text)
    check_error(path, line_of(text, key, 2), pattern)


@pytest.mark.parametrize("text, line, pattern", [
    ("", 1, "empty file"),
    ("CCSDS_OEM_VERS = 2.0\nCREATION_DATE = 2025-05-19T12:00:00\nORIGINATOR = X\n", 3, "no META_START"),
    ("CCSDS_OEM_VERS = 2.0\nCREATION_DATE = 2025-05-19T12:00:00\nORIGINATOR = X\nMETA_START\nOBJECT_NAME = A\n", 5,
     "META_START at line 4 has no META_STOP"),
])
def test_truncated_kvn(tmp_path, text, line, pattern):
    path = tmp_path / "short.oem"
    path.write_text(text)
    check_error(path, line, pattern)


def test_unreadable_file(tmp_path):
    with pytest.raises(EphemerisError, match=r"missing\.oem: cannot read OEM"):
        read_oem(tmp_path / "missing.oem")


XML_CASES = [
    ("not well-formed", '<X units="km">5483.628023</X>', '<X units="km">5483.628023</Y>', "5483.628023</Y>",
     "not well-formed XML: mismatched tag"),
    ("doctype", '<?xml version="1.0" encoding="UTF-8"?>', '<?xml version="1.0" encoding="UTF-8"?>\n<!DOCTYPE oem'
     ' [<!ENTITY big "x">]>', "DOCTYPE", "a DOCTYPE is not allowed"),
    ("root", "     id=\"CCSDS_OEM_VERS\" version=\"2.0\">", "     id=\"CCSDS_OPM_VERS\" version=\"2.0\">", "<oem",
     "expected id=\"CCSDS_OEM_VERS\""),
    ("units", '<X units="km">5483.628023</X>', '<X units="m">5483628.023</X>', 'units="m"',
     r"<X units='m'>: an OEM gives it in km"),
    ("number", '<Y units="km">-3984.088967</Y>', '<Y units="km">abc</Y>', ">abc<", r"<Y>: 'abc' is not a number"),
    ("missing", '<Z units="km">0.000000</Z>\n', "", "<stateVector>", r"<stateVector> lacks <Z>"),
    ("element", "<OBJECT_NAME>TESTSAT</OBJECT_NAME>", "<OBJECT_NAME>TESTSAT</OBJECT_NAME><FOO>1</FOO>", "<FOO>",
     "<FOO> is not an OEM metadata element"),
    ("metadata missing", "<TIME_SYSTEM>UTC</TIME_SYSTEM>\n", "", "<metadata>", "<metadata> lacks <TIME_SYSTEM>"),
    ("frame", "<REF_FRAME>EME2000</REF_FRAME>", "<REF_FRAME>TOD</REF_FRAME>", "<REF_FRAME>",
     "REF_FRAME TOD is not supported"),
    ("epoch order", "<EPOCH>2025-05-20T00:01:00.000</EPOCH>", "<EPOCH>2025-05-20T00:00:00.000</EPOCH>",
     "<EPOCH>2025-05-20T00:00:00.000</EPOCH>", "is not after the previous state's", ),
    ("non-PSD", "<CY_X>5.0000000e-07</CY_X>", "<CY_X>3.0000000e-06</CY_X>", "<covarianceMatrix>",
     "not positive semi-definite"),
    ("covariance frame", "<COV_REF_FRAME>RTN</COV_REF_FRAME>", "<COV_REF_FRAME>LVLH</COV_REF_FRAME>",
     "<COV_REF_FRAME>", "COV_REF_FRAME LVLH is not supported"),
]


@pytest.mark.parametrize("old, new, fragment, pattern", [c[1:] for c in XML_CASES], ids=[c[0] for c in XML_CASES])
def test_bad_xml(tmp_path, old, new, fragment, pattern):
    text = MINIMAL_XML.read_text()
    assert old in text
    text = text.replace(old, new, 1)
    path = tmp_path / "bad.xml"
    path.write_text(text)
    occurrence = 2 if fragment.startswith("<EPOCH>2025-05-20T00:00:00.000") else 1
    check_error(path, line_of(text, fragment, occurrence), pattern)


# ---------------------------------------------------------------------- properties of the lexicon

FORMATS = ("{!r}", "{:.17e}", "{:+.17e}", "{:.6f}", "{:+.3f}", "{:.9E}", "{:g}")


@given(st.floats(allow_nan=False, allow_infinity=False), st.sampled_from(FORMATS))
def test_numbers_as_writers_write_them(value, fmt):
    text = fmt.format(value)
    if "inf" in text:  # {:.6f} of a huge float is fine; nothing formats to inf from a finite float
        return
    assert parse_number(text) == float(text)


@given(st.text(alphabet="0123456789+-.eE_xnaifD ", max_size=12))
def test_numbers_accepted_only_in_odm_form(text):
    try:
        value = parse_number(text)
    except ValueError as exc:
        assert repr(text) in str(exc)
        assert not re.fullmatch(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?", text)
    else:
        assert value == float(text)
        assert not set(text) & set("_xnaifD ")


@given(st.datetimes(min_value=dt.datetime(1950, 1, 1), max_value=dt.datetime(2099, 12, 31, 23, 59, 59)),
       st.booleans(), st.booleans())
@settings(max_examples=200)
def test_epochs_calendar_and_day_of_year(when, day_of_year, zulu):
    text = when.strftime("%Y-%jT%H:%M:%S.%f" if day_of_year else "%Y-%m-%dT%H:%M:%S.%f") + ("Z" if zulu else "")
    year, month, day, hour, minute, second = parse_epoch(text)
    assert dt.date(year, month, 1) + dt.timedelta(days=day - 1) == when.date()
    assert (hour, minute) == (when.hour, when.minute)
    assert abs(second - (when.second + when.microsecond * 1e-6)) < 1e-9


@given(st.integers(1950, 2099), st.integers(1, 12), st.integers(1, 31))
def test_epochs_refuse_days_that_do_not_exist(year, month, day):
    text = f"{year:04d}-{month:02d}-{day:02d}T00:00:00"
    try:
        dt.date(year, month, day)
    except ValueError:
        with pytest.raises(ValueError, match="has no day"):
            parse_epoch(text)
    else:
        assert parse_epoch(text)[:3] == (year, month, day)


@given(st.lists(st.floats(0.5, 120.0), min_size=12, max_size=40), st.integers(1, 9), st.booleans(),
       st.floats(0.0, 1.0), st.integers(0, 2 ** 32 - 1))
@settings(max_examples=150, deadline=None)
def test_windows_reproduce_polynomials(steps, degree, hermite, where, seed):
    """On uneven nodes, each window is as centred as the data allow, holds the time, and reproduces
    any polynomial of the method's degree exactly (Lagrange: d; Hermite with m nodes: 2m - 1)."""
    method = "HERMITE" if hermite else "LAGRANGE"
    nodes = np.concatenate([[0.0], np.cumsum(steps)])
    size = oem_interp.window_size(method, degree)
    if size > len(nodes):
        return
    t = np.array([where * nodes[-1]])
    start = int(oem_interp.window_starts(nodes, t, size)[0])
    assert nodes[start] <= t[0] <= nodes[start + size - 1]
    before = np.sum(nodes[start:start + size] < t[0])
    if 0 < start < len(nodes) - size:
        assert abs(int(before) - (size - int(before))) <= 1 or np.any(nodes[start:start + size] == t[0])
    exact = degree if method == "LAGRANGE" else 2 * size - 1
    coefficients = np.random.default_rng(seed).normal(size=(exact + 1, 3))
    scale = nodes[-1]
    poly = [np.polynomial.Polynomial(coefficients[:, i], domain=[0, scale], window=[-1, 1]) for i in range(3)]
    value = lambda x: np.stack([p(x) for p in poly], -1)  # noqa: E731
    slope = lambda x: np.stack([p.deriv()(x) for p in poly], -1)  # noqa: E731
    r, v = oem_interp.interpolate(method, degree, nodes, value(nodes), slope(nodes), None, t)
    # rounding is amplified by the Lebesgue function of the window at t (large when t sits in a gap
    # far from most nodes, e.g. ten 1 s steps then a 42 s one); squared for Hermite's doubled nodes
    window = nodes[start:start + size]
    lebesgue = sum(abs(np.prod([(t[0] - window[k]) / (window[j] - window[k]) for k in range(size) if k != j]))
                   for j in range(size))
    amplification = max(1.0, lebesgue ** (2 if hermite else 1) * 1e-5)
    assert np.allclose(r, value(t), rtol=0, atol=1e-8 * amplification)
    if method == "HERMITE" or degree > 0:
        assert np.allclose(v, slope(t), rtol=0, atol=1e-8 * (1 + 1e3 / scale) * amplification)


def test_psd_tolerance_is_stated():
    assert PSD_TOLERANCE == 1e-6
