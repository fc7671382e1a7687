"""CCSDS OEM input through the commands: an OEM of the same orbit as a TLE gives the same passes and plan to the
interpolation error, which is measured here; the orbit term, the recording, and bad input.

The OEMs are written here, not by tracker: the shipped sample's SGP4 state by the route a TLE plan uses
(Skyfield's TEME -> GCRS, :meth:`tracker.sky.orbit.Target.gcrs_state_m`) every 60 s over a day, turned into
the frame the file declares (EME2000: the frame bias; ITRF2014: Skyfield's ``itrs`` rotation, velocity
with the Earth's spin about the CIP), KVN in km to 1 um. ``pytest -s`` prints the measured errors.
"""

import datetime as dt
import json
import math
from pathlib import Path

from mcap.reader import make_reader
import numpy as np
import pytest

from tracker.cli.config import load_config
from tracker.sky.earth import earth_orientation, load_ephemeris
from tracker.sky.elements import shipped_sample
from tracker.sky.ephemeris import EDGE_MARGIN_S, EphemerisTarget, read_ephemeris
from tracker.sky.orbit import Observation, Target, times, topocentric_enu_m
from tracker.sky.passes import find_passes, search_elevation_deg
from tracker.sky.station import azimuth_elevation_deg

from helpers import SAMPLE_EPOCH, run

START = ["--start", "2026-12-14T00:00:00Z"]
STEP_S = 60.0
DAY_S = 86400.0
SAMPLE_FILE = str(Path(__file__).resolve().parents[1] / "data" / "cubesat-350km.tle")
TOPICS = ("/pass/geometry", "/platform/angles", "/hexapod/legs", "/pointing/budget")


# ------------------------------------------------------------------------------------------- writing OEMs

@pytest.fixture(scope="module")
def world():
    """The CLI's configuration and Earth orientation, and the shipped sample as a TLE target on it."""
    config = load_config()
    earth = earth_orientation(config.earth)
    return config, earth, Target(shipped_sample()[0], earth.timescale)


def _epoch(offset_s):
    return (SAMPLE_EPOCH + dt.timedelta(seconds=float(offset_s))).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3]


def oem_text(world, degree=9, method="LAGRANGE", frame="EME2000", first_s=0.0, last_s=DAY_S, useable=None,
             covariances=(), segments=None):
    """A KVN OEM of the shipped sample's SGP4 orbit, states every 60 s from ``first_s`` to ``last_s`` (seconds
    from the sample's epoch); ``covariances``: ``[(offset_s, 6x6 RTN covariance in m**2)]``; ``segments``:
    ``[(first_s, last_s)]`` for several segments (without covariances)."""
    header = ["CCSDS_OEM_VERS = 2.0", "COMMENT written by tests/test_oem_cli.py from data/cubesat-350km.tle",
              "CREATION_DATE = 2026-12-14T00:00:00", "ORIGINATOR = TRACKER TESTS", ""]
    if segments:
        return "\n".join(header) + "\n" + "".join(
            _segment(world, degree, method, frame, a, b, None, ()) for a, b in segments)
    return "\n".join(header) + "\n" + _segment(world, degree, method, frame, first_s, last_s, useable, covariances)


def _segment(world, degree, method, frame, first_s, last_s, useable, covariances):
    from skyfield.constants import ANGVEL
    from skyfield.framelib import ICRS_to_J2000, itrs

    _, earth, target = world
    offsets = np.arange(first_s, last_s + 0.5, STEP_S)
    t = times(earth.timescale, SAMPLE_EPOCH, offsets)
    r, v = target.gcrs_state_m(t)
    if frame == "EME2000":
        r, v = r @ ICRS_to_J2000.T, v @ ICRS_to_J2000.T
    else:
        turn = np.moveaxis(itrs.rotation_at(t), 2, 0)
        spin = ANGVEL * np.moveaxis(t.polar_motion_matrix(), 2, 0)[:, :, 2]
        r = np.einsum("nij,nj->ni", turn, r)
        v = np.einsum("nij,nj->ni", turn, v) - np.cross(spin, r)
    meta = [("OBJECT_NAME", "CUBESAT-350 (SYNTHETIC)"), ("OBJECT_ID", "2026-999A"), ("CENTER_NAME", "EARTH"),
            ("REF_FRAME", frame), ("TIME_SYSTEM", "UTC"), ("START_TIME", _epoch(offsets[0]))]
    if useable:
        meta += [("USEABLE_START_TIME", _epoch(useable[0])), ("USEABLE_STOP_TIME", _epoch(useable[1]))]
    meta += [("STOP_TIME", _epoch(offsets[-1])), ("INTERPOLATION", method), ("INTERPOLATION_DEGREE", str(degree))]
    lines = ["META_START"] + [f"{k} = {value}" for k, value in meta] + ["META_STOP", ""]
    for when, a, b in zip(offsets, r / 1e3, v / 1e3):
        lines.append(f"{_epoch(when)} {a[0]:.9f} {a[1]:.9f} {a[2]:.9f} {b[0]:.12f} {b[1]:.12f} {b[2]:.12f}")
    if covariances:
        lines += ["", "COVARIANCE_START"]
        for when, c in covariances:
            lines += [f"EPOCH = {_epoch(when)}", "COV_REF_FRAME = RTN"]
            lines += [" ".join(f"{c[i, j] / 1e6:.16e}" for j in range(i + 1)) for i in range(6)]
        lines.append("COVARIANCE_STOP")
    return "\n".join(lines) + "\n\n"


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def oems(world, tmp_path_factory):
    """The day's OEMs: {(frame, degree): path}."""
    folder = tmp_path_factory.mktemp("oem")
    return {(frame, degree): write(folder, f"{frame}-{degree}.oem", oem_text(world, degree, frame=frame))
            for frame, degree in (("EME2000", 9), ("EME2000", 3), ("ITRF2014", 9))}


def line_of(text, fragment, occurrence=1):
    return [n for n, line in enumerate(text.splitlines(), 1) if fragment in line][occurrence - 1]


# ------------------------------------------------------------------------------- the interpolation error

@pytest.fixture(scope="module")
def interpolation_error_m(world, tmp_path_factory):
    """Largest position error (m) of the OEM against the TLE's SGP4, per (method, degree), at 6440 off-grid
    times over the day (every midpoint and 5000 random times, the ends included)."""
    _, earth, target = world
    folder = tmp_path_factory.mktemp("interp")
    rng = np.random.default_rng(20261214)
    offsets = np.sort(np.concatenate([np.arange(STEP_S / 2, DAY_S, STEP_S), rng.uniform(0.0, DAY_S, 5000)]))
    t = times(earth.timescale, SAMPLE_EPOCH, offsets)
    truth, _ = target.gcrs_state_m(t)
    out = {}
    for method, degree in (("LAGRANGE", 9), ("LAGRANGE", 7), ("LAGRANGE", 5), ("LAGRANGE", 3), ("HERMITE", 3)):
        path = write(folder, f"{method}{degree}.oem", oem_text(world, degree, method))
        r, _ = EphemerisTarget(read_ephemeris(path), earth.timescale).gcrs_state_m(t)
        out[(method, degree)] = float(np.linalg.norm(r - truth, axis=1).max())
    return out


def test_interpolation_error_of_the_day(interpolation_error_m):
    """60 s states, 350 km orbit: Lagrange 9 interpolates SGP4 to ~6 um (1.7e-11 rad at 350 km), 3 to ~6 m."""
    for (method, degree), error in interpolation_error_m.items():
        print(f"\n{method} {degree}: {error:.2e} m, {error / 350e3:.2e} rad at 350 km, {error / 2000e3:.2e} rad at "
              "2000 km")
    e = {degree: value for (method, degree), value in interpolation_error_m.items() if method == "LAGRANGE"}
    assert e[9] < 2e-5 and e[7] < 5e-4 and e[5] < 0.05 and 1.0 < e[3] < 20.0
    assert e[9] < e[7] < e[5] < e[3]
    assert interpolation_error_m[("HERMITE", 3)] < 1.0


# ------------------------------------------------------------------------------------- the search route

@pytest.fixture(scope="module")
def oem_observation(world, oems):
    config, earth, _ = world
    target = EphemerisTarget(read_ephemeris(oems[("EME2000", 9)]), earth.timescale)
    return Observation(target, config.station, earth, load_ephemeris())


def test_search_route_is_the_exact_route(oem_observation):
    """Interpolated C = Rz(ERA - GAST) N P B at 10-minute nodes: within 10 um of Skyfield's itrs rotation."""
    from skyfield.framelib import itrs

    obs = oem_observation
    offsets = np.linspace(0.0, DAY_S, 4001)
    t = times(obs.timescale, SAMPLE_EPOCH, offsets)
    r, _ = obs.target.gcrs_state_m(t)
    exact = np.einsum("ijn,nj->ni", itrs.rotation_at(t), r)
    error = np.linalg.norm(obs.target.search_itrs_m(t) - exact, axis=1).max()
    print(f"\nsearch route vs itrs.rotation_at: {error:.2e} m")
    assert error < 1e-5
    elevation = azimuth_elevation_deg(topocentric_enu_m(obs, SAMPLE_EPOCH, offsets))[1]
    assert np.abs(search_elevation_deg(obs, SAMPLE_EPOCH, offsets) - elevation).max() < 1e-9
    outside = search_elevation_deg(obs, SAMPLE_EPOCH, np.array([-1.0, DAY_S + 1.0, 10 * DAY_S]))
    assert np.array_equal(outside, [-90.0, -90.0, -90.0])


def test_search_values_do_not_depend_on_the_batch(oem_observation):
    obs = oem_observation
    offsets = np.array([100.5, 5000.25, 43210.125])
    alone = [search_elevation_deg(obs, SAMPLE_EPOCH, offsets[i:i + 1])[0] for i in range(3)]
    batch = search_elevation_deg(obs, SAMPLE_EPOCH, np.concatenate([offsets, np.linspace(0, DAY_S, 97)]))[:3]
    assert np.array_equal(alone, batch)


def test_a_pass_does_not_depend_on_the_search_start(world, oems):
    """Each search on a fresh target (its node cache filled in a different order): the same pass to the bit."""
    config, earth, _ = world
    source = read_ephemeris(oems[("EME2000", 9)])
    passes = []
    for start in (0.0, 1234.5, 5400.0):
        obs = Observation(EphemerisTarget(source, earth.timescale), config.station, earth, load_ephemeris())
        if start:
            search_elevation_deg(obs, SAMPLE_EPOCH, np.array([DAY_S]))  # the next page first
        passes.append(find_passes(obs, SAMPLE_EPOCH + dt.timedelta(seconds=start), SAMPLE_EPOCH + dt.timedelta(hours=3),
                                  config.pointing, config.limits.beta_max_rad))
    assert len(passes[0]) == 1 and passes[0] == passes[1] == passes[2]


# ------------------------------------------------------------------------------- passes: OEM against TLE

@pytest.fixture(scope="module")
def tle_passes():
    import contextlib
    import io

    from tracker.cli.main import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()), pytest.raises(SystemExit):
        main(["passes", "--tle", SAMPLE_FILE, *START, "--json"])
    return json.loads(out.getvalue())["passes"]


def _utc(text):
    return dt.datetime.fromisoformat(text.replace("Z", "+00:00"))


@pytest.mark.parametrize("key", [("EME2000", 9), ("ITRF2014", 9), ("EME2000", 3)], ids=lambda k: f"{k[0]}-{k[1]}")
def test_passes_of_an_oem_are_those_of_the_tle(capsys, oems, tle_passes, key):
    code, out, err = run(capsys, "passes", "--oem", str(oems[key]), *START, "--json")
    assert code == 0, err
    passes = json.loads(out)["passes"]
    assert len(passes) == len(tle_passes) == 2
    worst = 0.0
    for a, b in zip(passes, tle_passes):
        for field in ("rise_utc", "culmination_utc", "set_utc", "trackable_start_utc", "trackable_end_utc"):
            worst = max(worst, abs((_utc(a[field]) - _utc(b[field])).total_seconds()))
        assert a["max_elevation_deg"] == pytest.approx(b["max_elevation_deg"], abs=1e-4)
        assert a["satellite"] == b["satellite"] and a["catalog_number"] is None
    print(f"\n{key}: rise, culmination, set, trackable window within {worst * 1e3:.1f} ms of the TLE's")
    assert worst < 0.1  # the criterion
    if key[1] == 9:
        assert worst <= 2e-3  # within the events' 1 ms tolerance (each is the middle of its own bracket)


# --------------------------------------------------------------------------------- plans: OEM against TLE

def _read(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        messages = {}
        for _, channel, message in reader.iter_messages(topics=list(TOPICS)):
            messages.setdefault(channel.topic, {})[message.log_time] = json.loads(message.data)
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = {a.name: a.data for a in reader.iter_attachments()}
    return messages, metadata, attachments


def _plan(capsys, path, *source):
    code, _, err = run(capsys, "plan", *source, *START, "--rate", "10", "--out", str(path))
    assert code == 0, err
    return _read(path)


@pytest.fixture(scope="module")
def tle_plan(tmp_path_factory):
    import contextlib
    import io

    from tracker.cli.main import main

    path = tmp_path_factory.mktemp("tle") / "tle.mcap"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()), \
            pytest.raises(SystemExit):
        main(["plan", "--tle", SAMPLE_FILE, *START, "--rate", "10", "--out", str(path)])
    return _read(path)


def _columns(messages, topic, *names):
    times_ = sorted(messages[topic])
    return np.array(times_), [np.array([messages[topic][k][n] for k in times_]) for n in names]


@pytest.mark.parametrize("degree", [9, 3])
def test_plan_of_an_oem_is_that_of_the_tle(capsys, tmp_path, oems, tle_plan, interpolation_error_m, world, degree):
    """Look angles within the interpolation error seen from the station, plus the recording's rounding:
    az/el 1e-6 deg, alpha/beta 1e-10 rad, legs 1e-4 mm (a leg moves at most R_p times the platform's turn,
    which is at most ~2.2 times the boresight's in the tilt convention for beta <= 40 deg)."""
    oem, _, _ = _plan(capsys, tmp_path / "oem.mcap", "--oem", str(oems[("EME2000", degree)]))
    tle = tle_plan[0]
    error_m = interpolation_error_m[("LAGRANGE", degree)]
    t_oem, (az, el, range_km) = _columns(oem, "/pass/geometry", "azimuth_deg", "elevation_deg", "range_km")
    t_tle, (az0, el0) = _columns(tle, "/pass/geometry", "azimuth_deg", "elevation_deg")
    assert np.array_equal(t_oem, t_tle)
    angle_rad = error_m / (range_km * 1e3)  # the most the satellite's position error turns the line of sight
    d_el = np.abs(el - el0)
    d_az = np.abs((az - az0 + 180.0) % 360.0 - 180.0)
    assert np.all(d_el <= np.degrees(angle_rad) + 1.1e-6)
    assert np.all(d_az * np.cos(np.radians(el)) <= np.degrees(angle_rad) + 1.1e-6)

    t_oem, (alpha, beta) = _columns(oem, "/platform/angles", "alpha_rad", "beta_rad")
    t_tle, (alpha0, beta0) = _columns(tle, "/platform/angles", "alpha_rad", "beta_rad")
    assert np.array_equal(t_oem, t_tle)
    tracked_range = np.interp(t_oem, _columns(oem, "/pass/geometry", "range_km")[0], range_km) * 1e3
    boresight_rad = error_m / tracked_range
    assert np.all(np.abs(beta - beta0) <= boresight_rad + 2e-10)
    assert np.all(np.abs(alpha - alpha0) * np.abs(np.sin(beta)) <= boresight_rad + 2e-10)
    _, (legs,) = _columns(oem, "/hexapod/legs", "length_mm")
    _, (legs0,) = _columns(tle, "/hexapod/legs", "length_mm")
    platform_radius_mm = world[0].geometry.platform_radius_m * 1e3
    d_legs = np.abs(legs - legs0).max(axis=1)
    assert np.all(d_legs <= 2.2 * platform_radius_mm * boresight_rad + 1.1e-4)
    print(f"\nLagrange {degree}: |d el| <= {d_el.max():.2e} deg, |d az| cos el <= "
          f"{(d_az * np.cos(np.radians(el))).max():.2e} deg, |d beta| <= {np.abs(beta - beta0).max():.2e} rad, "
          f"|d alpha| sin beta <= {(np.abs(alpha - alpha0) * np.abs(np.sin(beta))).max():.2e} rad, "
          f"legs <= {d_legs.max():.2e} mm (bound {np.degrees(angle_rad).max():.2e} deg from "
          f"{error_m:.2e} m)")
    if degree == 3:  # metres of error are seen: the comparison is not blind
        assert d_el.max() > 1e-5 and d_legs.max() > 1e-3


def test_plan_in_memory_agrees_to_the_interpolation_error(world, oems, interpolation_error_m):
    """Without the recording's rounding: the commanded direction, alpha, beta and the legs, full precision."""
    from tracker.plan.trajectory import plan_pass
    from tracker.sky.schedule import choose_pass

    config, earth, target = world
    ephemeris = load_ephemeris()
    plans = {}
    for name, tgt in (("tle", target),
                      ("oem9", EphemerisTarget(read_ephemeris(oems[("EME2000", 9)]), earth.timescale)),
                      ("oem3", EphemerisTarget(read_ephemeris(oems[("EME2000", 3)]), earth.timescale))):
        obs = Observation(tgt, config.station, earth, ephemeris)
        chosen, _, _ = choose_pass(obs, SAMPLE_EPOCH, True, None, 1.0, config.orbit, config.pointing,
                                   config.limits.beta_max_rad, False, config.earth)
        plans[name] = plan_pass(obs, chosen, config.hexapod, config.pointing, config.plan, rate_hz=10.0)
    reference = plans["tle"]
    for name, degree in (("oem9", 9), ("oem3", 3)):
        plan = plans[name]
        assert np.array_equal(plan.trajectory.time_ns, reference.trajectory.time_ns)
        a, b = plan.track.pointing.commanded_enu, reference.track.pointing.commanded_enu
        turn = np.linalg.norm(np.cross(a, b), axis=1)  # sin of the angle: exact to rounding for small angles
        bound = interpolation_error_m[("LAGRANGE", degree)] / 300e3  # ranges are >= 350 km
        d_beta = np.abs(plan.trajectory.beta_rad - reference.trajectory.beta_rad).max()
        d_legs = np.abs(plan.trajectory.length_m - reference.trajectory.length_m).max()
        print(f"\nLagrange {degree} in memory: commanded direction within {turn.max():.2e} rad, beta "
              f"{d_beta:.2e} rad, legs {d_legs * 1e6:.2e} um (interpolation bound {bound:.2e} rad)")
        assert turn.max() <= bound and d_beta <= bound
        assert d_legs <= 2.2 * config.geometry.platform_radius_m * bound


# ------------------------------------------------------------------------------------------ the recording

def test_the_recording_of_an_oem(capsys, tmp_path, oems):
    path = oems[("EME2000", 9)]
    messages, metadata, attachments = _plan(capsys, tmp_path / "oem.mcap", "--oem", str(path))
    inputs = metadata["inputs"]
    assert "element_set" not in inputs and inputs["oem_source"] == str(path)
    record = json.loads(inputs["oem"])
    assert record["header"]["CREATION_DATE"] == "2026-12-14T00:00:00"
    assert record["header"]["ORIGINATOR"] == "TRACKER TESTS"
    segment = record["segments"][0]
    assert segment["metadata"]["REF_FRAME"] == "EME2000" and segment["states"] == 1441
    assert (segment["interpolation"], segment["interpolation_degree"]) == ("LAGRANGE", 9)
    assert segment["useable_utc"] == ["2026-12-14T00:00:00.000Z", "2026-12-15T00:00:00.000Z"]
    assert attachments["ephemeris.oem"] == path.read_bytes()
    summary = json.loads(metadata["pass"]["summary"])
    assert summary["element_set_epoch_utc"] == "2026-12-14T00:00:00.000Z"  # CREATION_DATE
    assert summary["catalog_number"] is None
    assert "OEM of CUBESAT-350 (SYNTHETIC) (2026-999A)" in summary["pointing_budget"]["orbit_source"]
    assert "ephemeris_sigma_m = 10 m" in metadata["tracker"]["orbit_uncertainty"]

    # no covariance: 10 m in each axis, isotropic, so the ellipse across the line of sight is a circle 10 m / range
    t_budget, (orbit, radial, along, cross, age) = _columns(
        messages, "/pointing/budget", "orbit_urad", "orbit_radial_m", "orbit_along_track_m", "orbit_cross_track_m",
        "element_set_age_days")
    t_geometry, (range_km,) = _columns(messages, "/pass/geometry", "range_km")
    shared = np.isin(t_budget, t_geometry)
    assert shared.sum() > 500
    expected = 10.0 / (range_km[np.isin(t_geometry, t_budget)] * 1e3) * 1e6
    assert np.abs(orbit[shared] - expected).max() < 2e-3  # 3 decimals recorded, range to 1 mm
    assert np.all(radial == 10.0) and np.all(along == 10.0) and np.all(cross == 10.0)
    creation_ns = int(dt.datetime(2026, 12, 14, tzinfo=dt.timezone.utc).timestamp()) * 10 ** 9
    assert np.abs(age - (t_budget - creation_ns) / 86400e9).max() < 1e-7


def _covariance(offset_s):
    """An RTN covariance (m**2, ..., 6x6) growing over the day: sigma R 3-6 m, T 20-80 m, N 5 m, R-T correlated."""
    grow = offset_s / DAY_S
    sigma = np.array([3.0 + 3.0 * grow, 20.0 + 60.0 * grow, 5.0, 0.005, 0.02, 0.004])
    correlation = np.eye(6)
    correlation[0, 1] = correlation[1, 0] = -0.6
    correlation[3, 4] = correlation[4, 3] = 0.3
    return sigma[:, None] * correlation * sigma[None, :]


def test_a_covariance_gives_the_orbit_term(capsys, tmp_path, world):
    """The budget's orbit term against a route of its own: the reader's GCRS covariance at each sample,
    projected across the GCRS line of sight from Skyfield's station, major semi-axis; the recorded 1-sigma
    R, T, N against the file's variances interpolated linearly in time."""
    from skyfield.api import wgs84

    config, earth, _ = world
    epochs = np.arange(0.0, DAY_S + 1.0, 1800.0)
    path = write(tmp_path, "cov.oem", oem_text(world, covariances=[(s, _covariance(s)) for s in epochs]))
    messages, metadata, _ = _plan(capsys, tmp_path / "cov.mcap", "--oem", str(path))
    assert metadata["tracker"]["orbit_uncertainty"].endswith("with its own covariance")
    t_ns, (orbit, radial, along, cross) = _columns(messages, "/pointing/budget", "orbit_urad", "orbit_radial_m",
                                                   "orbit_along_track_m", "orbit_cross_track_m")
    seconds = (t_ns - int(SAMPLE_EPOCH.timestamp()) * 10 ** 9) / 1e9
    for got, k in ((radial, 0), (along, 1), (cross, 2)):
        variance = np.interp(seconds, epochs, [_covariance(s)[k, k] for s in epochs])
        assert np.abs(got - np.sqrt(variance)).max() < 6e-3  # 2 decimals recorded

    ephemeris = read_ephemeris(path).ephemeris
    t = times(earth.timescale, SAMPLE_EPOCH, seconds)
    covariance = ephemeris.position_covariance_gcrs(t)
    sat, _ = ephemeris.gcrs(t)
    s = config.station
    station = wgs84.latlon(s.latitude_deg, s.longitude_deg, elevation_m=s.height_m).at(t).position.m.T
    u = sat - station
    rho = np.linalg.norm(u, axis=1)
    u /= rho[:, None]
    across = np.eye(3)[None] - u[:, :, None] * u[:, None, :]
    projected = across @ covariance @ across / rho[:, None, None] ** 2
    major = np.sqrt(np.linalg.eigvalsh(projected)[:, -1]) * 1e6
    print(f"\ncovariance orbit term: {orbit.min():.1f}-{orbit.max():.1f} urad, largest difference to the GCRS route "
          f"{np.abs(orbit - major).max():.1e} urad")
    assert np.abs(orbit - major).max() < 1e-3 * major.max()
    assert orbit.max() > 1.5 * orbit.min()  # the along-track sigma turns across the line of sight as it passes


# ------------------------------------------------------------------------------------------------ policies

def test_spans_cut_the_window_and_leave_out_passes_they_cut(capsys, tmp_path, world, tle_passes):
    """USEABLE_STOP_TIME 09:46:00 cuts the day's second pass (set 09:47:06): the first is listed, the second
    left out with a note; both policies say so on stderr."""
    set_two = _utc(tle_passes[1]["set_utc"])
    stop = (set_two - SAMPLE_EPOCH).total_seconds() - 60.0
    path = write(tmp_path, "cut.oem", oem_text(world, useable=(0.0, stop)))
    code, out, err = run(capsys, "passes", "--oem", str(path), *START, "--json")
    assert code == 0, err
    document = json.loads(out)
    assert [p["rise_utc"] for p in document["passes"]] == [tle_passes[0]["rise_utc"]]
    assert any("is cut to the useable span(s)" in n for n in document["notes"])
    left_out = [n for n in document["notes"] if "is left out" in n]
    assert len(left_out) == 1 and f"{EDGE_MARGIN_S:g} s before its rise" in left_out[0]
    assert "tracker: note: a pass of CUBESAT-350 (SYNTHETIC) (2026-999A)" in err

    # a plan from after the first pass finds none in what is left of the span
    code, _, err = run(capsys, "plan", "--oem", str(path), "--start", "2026-12-14T03:00:00Z",
                       "--out", str(tmp_path / "none.mcap"))
    assert code == 2 and not (tmp_path / "none.mcap").exists()
    assert "no pass of CUBESAT-350 (SYNTHETIC) (2026-999A) enters the workspace between" in err
    assert "1 pass(es) in it left out, not wholly covered" in err


def test_segments_a_gap_leaves_out_the_pass_in_it_touching_ones_serve_across(capsys, tmp_path, world, tle_passes):
    """The day's second pass culminates at 09:44:13: a gap 09:43-09:45 leaves it out; segments meeting at
    09:44 serve it across their common instant, as the TLE does."""
    gap = write(tmp_path, "gap.oem", oem_text(world, segments=[(0.0, 35_000.0), (35_100.0, DAY_S)]))
    code, out, err = run(capsys, "passes", "--oem", str(gap), *START, "--json")
    document = json.loads(out)
    assert code == 0 and [p["rise_utc"] for p in document["passes"]] == [tle_passes[0]["rise_utc"]], err
    left_out = [n for n in document["notes"] if "is left out" in n]
    assert len(left_out) == 2  # the pass's two pieces, either side of the gap
    assert "from 2026-12-14T09:41:1" in left_out[0] and "to 2026-12-14T09:47:0" in left_out[1]
    touching = write(tmp_path, "touching.oem", oem_text(world, segments=[(0.0, 35_040.0), (35_040.0, DAY_S)]))
    code, out, err = run(capsys, "passes", "--oem", str(touching), *START, "--json")
    passes = json.loads(out)["passes"]
    assert code == 0 and len(passes) == 2, err
    for a, b in zip(passes, tle_passes):
        for field in ("rise_utc", "culmination_utc", "set_utc"):
            assert abs((_utc(a[field]) - _utc(b[field])).total_seconds()) <= 2e-3


def test_without_start_the_span_decides(capsys, monkeypatch, tmp_path, oems):
    from tracker.cli import common

    path = str(oems[("EME2000", 9)])
    monkeypatch.setattr(common, "now_utc", lambda: dt.datetime(2026, 12, 10, tzinfo=dt.timezone.utc))
    code, out, err = run(capsys, "passes", "--oem", path, "--json")
    assert code == 0 and json.loads(out)["window"]["start_utc"] == "2026-12-14T00:00:00.000Z"
    assert "since now is before it" in err
    monkeypatch.setattr(common, "now_utc", lambda: dt.datetime(2026, 12, 20, tzinfo=dt.timezone.utc))
    code, _, err = run(capsys, "passes", "--oem", path, "--json")
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1
    stop = line_of(oems[("EME2000", 9)].read_text(), "STOP_TIME")
    assert lines[0].startswith(f"tracker: error: {path}:{stop}: the useable span(s) of the ephemeris of")
    assert "ended 5.0 days before now" in lines[0]
    code, out, err = run(capsys, "passes", "--oem", path, "--allow-stale", "--json")
    assert code == 0 and len(json.loads(out)["passes"]) == 2


def test_orbit_source_conflicts(capsys, tmp_path, oems):
    path = str(oems[("EME2000", 9)])
    code, _, err = run(capsys, "passes", "--oem", path, "--tle", SAMPLE_FILE, *START)
    assert code == 2 and err == "tracker: error: --tle and --oem: give one orbit source, not both\n"
    config = tmp_path / "both.toml"
    shipped = load_config().text
    config.write_text(shipped.replace("[orbit]\n", f'[orbit]\ntle_file = "{SAMPLE_FILE}"\noem_file = "{path}"\n'))
    code, _, err = run(capsys, "passes", "--config", str(config), *START)
    oem_line = line_of(config.read_text(), "oem_file = ")
    assert code == 2 and f"{config}:{oem_line}: orbit.oem_file: give tle_file or oem_file, not both" in err, err
    config.write_text(shipped.replace("[orbit]\n", f'[orbit]\noem_file = "{path}"\n'))
    code, out, err = run(capsys, "passes", "--config", str(config), *START, "--json")
    assert code == 0 and len(json.loads(out)["passes"]) == 2, err
    code, _, err = run(capsys, "plan", "--oem", path, *START, "--orbit-uncertainty", "history",
                       "--out", str(tmp_path / "h.mcap"))
    assert code == 2 and "--orbit-uncertainty history: fits the history of an element file" in err
    assert not (tmp_path / "h.mcap").exists()
    code, _, err = run(capsys, "passes", "--oem", path, *START, "--satellite", "ISS")
    assert code == 2 and "holds CUBESAT-350 (SYNTHETIC) (2026-999A) only" in err
    code, _, _ = run(capsys, "passes", "--oem", path, *START, "--satellite", "2026-999a")
    assert code == 0


def test_an_xml_oem_is_attached_as_xml():
    source = read_ephemeris(Path(__file__).parent / "data" / "oem" / "minimal.xml")
    assert source.kind == "OEM" and source.attachment() == ("ephemeris.xml", "application/xml")
    assert source.label == f"{source.name} ({source.object_id})" and source.catalog_number is None


# ---------------------------------------------------------------------------------------------- bad input

def _bad_cases():
    return [
        ("unknown frame", "REF_FRAME = EME2000", "REF_FRAME = TOD", "REF_FRAME", "REF_FRAME TOD is not supported"),
        ("unknown time system", "TIME_SYSTEM = UTC", "TIME_SYSTEM = TDB", "TIME_SYSTEM",
         "TIME_SYSTEM TDB is not supported: use one of UTC, TAI, TT, GPS"),
        ("non-increasing epochs", "2026-12-14T00:03:00.000 ", "2026-12-14T00:02:00.000 ",
         ("2026-12-14T00:02:00.000 ", 2), "is not after the previous state's"),
        ("missing keyword", "OBJECT_ID = 2026-999A\n", "", "META_STOP", "lacks OBJECT_ID"),
        ("data outside the span", "STOP_TIME = 2026-12-14T03:00:00.000", "STOP_TIME = 2026-12-14T02:58:30.000",
         "2026-12-14T02:59:00.000 ", "is outside START_TIME..STOP_TIME"),
        ("not positive semi-definite", "COVARIANCE_START\n", None, "EPOCH =", "not positive semi-definite"),
    ]


@pytest.fixture(scope="module")
def good_text(world):
    """Three hours (the day's first pass) with one covariance: each case breaks one thing of it."""
    return oem_text(world, last_s=3 * 3600.0, covariances=[(0.0, _covariance(0.0))])


def test_the_file_the_bad_cases_break_is_good(capsys, tmp_path, good_text):
    code, out, err = run(capsys, "passes", "--oem", str(write(tmp_path, "good.oem", good_text)), *START, "--json")
    assert code == 0 and len(json.loads(out)["passes"]) == 1, err


@pytest.mark.parametrize("case", _bad_cases(), ids=lambda c: c[0])
@pytest.mark.parametrize("command", ["plan", "passes"])
def test_bad_oem_is_one_line_and_no_output(capsys, tmp_path, good_text, case, command):
    _, old, new, fragment, pattern = case
    if new is None:  # the covariance's R-T term beyond the product of the sigmas
        c = _covariance(0.0)
        bad = f"{c[1, 0] / 1e6:.16e} {c[1, 1] / 1e6:.16e}"
        old = bad
        new = f"{2.5 * math.sqrt(c[0, 0] * c[1, 1]) / 1e6:.16e} {c[1, 1] / 1e6:.16e}"
    assert old in good_text
    text = good_text.replace(old, new, 1)
    path = write(tmp_path, "bad.oem", text)
    out = tmp_path / "out.mcap"
    args = ["plan", "--out", str(out)] if command == "plan" else ["passes"]
    code, stdout, err = run(capsys, *args, "--oem", str(path), *START)
    lines = err.strip().splitlines()
    assert code == 2 and stdout == "" and len(lines) == 1, err
    where = line_of(text, *fragment) if isinstance(fragment, tuple) else line_of(text, fragment)
    assert lines[0].startswith(f"tracker: error: {path}:{where}: "), lines[0]
    assert pattern in lines[0]
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["bad.oem"]


@pytest.mark.parametrize("command", ["plan", "passes"])
def test_a_request_outside_the_span_names_both(capsys, tmp_path, oems, command):
    path = oems[("EME2000", 9)]
    out = tmp_path / "out.mcap"
    args = ["plan", "--out", str(out)] if command == "plan" else ["passes"]
    code, _, err = run(capsys, *args, "--oem", str(path), "--start", "2026-12-16T00:00:00Z")
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and not out.exists()
    what = "the start of the search 2026-12-16T00:00:00.000Z" if command == "plan" else \
        "the search window 2026-12-16T00:00:00.000Z..2026-12-17T00:00:00.000Z"
    assert lines[0] == (f"tracker: error: {path}:{line_of(path.read_text(), 'STOP_TIME')}: {what} is outside the "
                        "useable span of the ephemeris of CUBESAT-350 (SYNTHETIC) (2026-999A), "
                        "2026-12-14T00:00:00.000Z..2026-12-15T00:00:00.000Z (START_TIME..STOP_TIME): give --start "
                        "within it")
