"""Earth orientation: the Bulletin A of astropy-iers-data by default, the finals reader and its errors, the
coverage guard on tables cut where each case needs it, the pointing effect of a UT1 error against a rotated
Earth, and ``tracker eop``.

Nothing here depends on the date the tests run: every date is computed from the file itself (its last
measured row, the end of its predictions), so a newer astropy-iers-data moves the dates, not the results.
"""

import dataclasses
import datetime as dt
import json
import math
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from test_orbit import _independent_enu

from tracker.cli.config import load_config
from tracker.exceptions import EarthOrientationError
from tracker.linalg import angle_between_rad
from tracker.sky.earth import (
    EarthOrientation,
    EarthOrientationSettings,
    Status,
    earth_orientation,
    finals_earth_orientation,
    load_ephemeris,
    mjd_of,
    package_finals_path,
    read_finals,
    timescale_of,
    utc_of_mjd,
)
from tracker.sky.orbit import EARTH_ANGULAR_VELOCITY_RAD_S, Observation, Target, sample_line_of_sight
from tracker.sky.station import azimuth_elevation_deg, itrs_from_geodetic_m
from tracker.sky.uncertainty import earth_orientation_uncertainty, rotation_line_of_sight_rad

from helpers import element_set, run, tle_text

ARCSEC = math.pi / 180 / 3600
PACKAGE_FILE, PACKAGE = package_finals_path()
LINES = PACKAGE_FILE.read_text().splitlines()


def _rows():
    """The package file's rows as (line number, mjd, UT1 flag, dut1, dut1 error): parsed here, independently."""
    out = []
    for number, line in enumerate(LINES, start=1):
        if len(line) > 78 and line[58:68].strip():
            out.append((number, float(line[7:15]), line[57], float(line[58:68]), float(line[68:78])))
    return out


ROWS = _rows()
LAST_MEASURED = max(r for r in ROWS if r[2] == "I")
LAST_PREDICTED = ROWS[-1]


def excerpt(tmp_path, first_mjd, last_mjd, name="finals.all", edit=None):
    """Write the package file's rows for [first_mjd, last_mjd] to tmp_path; ``edit(lines)`` may change them."""
    lines = [LINES[n - 1] for n, m, *_ in ROWS if first_mjd <= m <= last_mjd]
    if edit:
        lines = edit(lines)
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def config_with(tmp_path, finals, extra=""):
    from tracker.cli.config import shipped_config_text

    text = shipped_config_text().replace('finals_file = ""', f'finals_file = "{finals}"') + extra
    path = tmp_path / "site.toml"
    path.write_text(text)
    return path


def at(mjd):
    return utc_of_mjd(mjd)


# --- the reader and the default --------------------------------------------------------------------------

def test_the_default_is_the_bulletin_a_of_astropy_iers_data():
    earth = earth_orientation(EarthOrientationSettings())
    assert earth.package.startswith("astropy-iers-data ") and Path(earth.path) == PACKAGE_FILE
    table = earth.table
    assert table.last_measured_mjd == LAST_MEASURED[1] and table.last_mjd == LAST_PREDICTED[1]
    assert len(table.mjd) == len(ROWS) and np.all(np.diff(table.mjd) == 1.0)
    k = 1000
    assert table.dut1_s[k] == ROWS[k][3] and table.dut1_error_s[k] == ROWS[k][4]
    # the timescale carries the file's UT1-UTC at its rows (daily values at 0h UTC)
    t = earth.timescale.utc(1858, 11, 17.0 + table.mjd[[k, -30]])
    np.testing.assert_allclose(t.dut1, table.dut1_s[[k, -30]], atol=1e-7)
    assert f"measured to {at(LAST_MEASURED[1]):%Y-%m-%d}" in earth.source


def test_status_and_uncertainty_follow_the_file():
    table = read_finals(PACKAGE_FILE)
    m = np.array([LAST_MEASURED[1] - 10, LAST_MEASURED[1] + 10, LAST_PREDICTED[1] + 10, ROWS[0][1] - 1])
    assert list(table.status(m)) == [Status.MEASURED, Status.PREDICTED, Status.EXTRAPOLATED, Status.EXTRAPOLATED]
    sigma = table.ut1_sigma_s(m[:3])
    by_mjd = {r[1]: r[4] for r in ROWS}
    assert sigma[0] == by_mjd[m[0]] and sigma[1] == by_mjd[m[1]]
    assert sigma[2] == pytest.approx(LAST_PREDICTED[4] + 10 * 1.5e-3)  # the stated extrapolation: +1.5 ms per day


def _cut(lines, k, column=None, text=None, length=None):
    line = lines[k]
    if length is not None:
        line = line[:length]
    if column is not None:
        line = line[:column - 1] + text + line[column - 1 + len(text):]
    lines[k] = line
    return lines


@pytest.mark.parametrize("edit, message", [
    (lambda L: _cut(L, 5, 59, "  x.12345 "), ":6: UT1-UTC (columns 59-68) is not a number: '  x.12345 '"),
    (lambda L: _cut(L, len(L) - 1, length=40),
     ":{n}: the line ends at column 40, before UT1-UTC (columns 59-68): truncated?"),
    (lambda L: _cut(L, len(L) - 1, length=64), ":{n}: the line ends at column 64, before UT1-UTC"),
    (lambda L: L[:10] + L[11:], ":11: MJD {m11} follows {m9}: rows must be consecutive days"),
    (lambda L: _cut(L, 3, 58, "Q"), ":4: UT1-UTC flag (column 58) must be I (IERS) or P (prediction), got 'Q'"),
    (lambda L: _cut(L, 3, 17, "x"), ":4: polar-motion flag (column 17) must be I"),
    (lambda L: _cut(L, 7, 19, " 7.000000"), ":8: pole (7\", "),
    (lambda L: _cut(L, 7, 59, " 0.9500000"), ":8: UT1-UTC 0.95 s: |UT1-UTC| must be below 0.9 s"),
    (lambda L: _cut(L, 4, 69, "-0.0000100"), ":5: an error column is negative"),
    (lambda L: _cut(L, 2, 8, "41x85.00"), ":3: MJD (columns 8-15) is not a number"),
    (lambda L: L[:4] + [L[4][:16]] + L[5:], ":6: values after a row without values (line 5)"),
    (lambda L: L[:1], ": 1 row(s) with UT1-UTC values"),
    (lambda L: ["1 25544U 98067A   08264.51782528 -.00002182  00000-0 -11606-4 0  2927"],
     ":1: MJD (columns 8-15) is not a number"),
])
def test_a_corrupt_or_truncated_finals_file_is_one_line_with_file_and_line(tmp_path, capsys, edit, message):
    first = LAST_MEASURED[1] - 30
    path = excerpt(tmp_path, first, first + 20, edit=edit)
    lines = path.read_text().splitlines()
    expected = message.format(n=len(lines), m11=int(first + 11), m9=int(first + 9))
    with pytest.raises(EarthOrientationError) as info:
        read_finals(path)
    assert str(info.value).startswith(str(path)) and expected in str(info.value) and "\n" not in str(info.value)
    # through the command line: exit 2, one line, no recording
    config = config_with(tmp_path, path)
    out = tmp_path / "pass.mcap"
    code, _, err = run(capsys, "plan", "--config", str(config), "--out", str(out), "--start",
                       f"{at(first + 5):%Y-%m-%dT%H:%M:%SZ}", "--tle", str(_tle(tmp_path, at(first + 5))))
    assert code == 2 and expected in err and err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists()
    code, _, err = run(capsys, "eop", "--config", str(config))
    assert code == 2 and expected in err


def test_a_measured_value_after_predictions_is_refused(tmp_path):
    path = excerpt(tmp_path, LAST_MEASURED[1] - 3, LAST_MEASURED[1] + 3,
                   edit=lambda L: L[:3] + [L[4]] + [L[3][:57] + "I" + L[3][58:]] + L[5:])
    with pytest.raises(EarthOrientationError, match="MJD .* follows"):
        read_finals(path)
    path = excerpt(tmp_path, LAST_MEASURED[1] - 3, LAST_MEASURED[1] + 3,
                   edit=lambda L: L[:5] + [L[5][:57] + "I" + L[5][58:]] + L[6:])
    with pytest.raises(EarthOrientationError,
                       match=r":6: a measured \(I\) UT1-UTC after the predictions \(P\) began at line 5"):
        read_finals(path)



def test_the_whole_file_at_once_is_the_line_by_line_route_to_the_bit():
    """read_finals' regular route (every line one length, all columns parsed at once) against the line route."""
    from tracker.sky.earth.finals import _regular_rows, _rows

    text = PACKAGE_FILE.read_text()
    fast, slow = _regular_rows(text), _rows(PACKAGE_FILE, text)
    assert fast is not None and fast[0].shape == (len(ROWS), 7)
    assert fast[0].tobytes() == slow[0].tobytes()
    assert fast[1].tolist() == slow[1] and fast[2].tolist() == slow[2] == [r[0] for r in ROWS]


_FINALS_BASES = (LINES[LAST_MEASURED[0] - 8:LAST_MEASURED[0] + 8], LINES[-24:])  # measured->predicted; ->blank days


@settings(max_examples=300, deadline=None)
@given(base=st.sampled_from(_FINALS_BASES), edits=st.lists(st.tuples(
    st.integers(0, 15), st.integers(0, 188), st.sampled_from(list("0123456789 .-+eIPx\r\n_")),
    st.sampled_from(["set", "insert", "delete", "drop_line", "double_line"])), min_size=1, max_size=3))
def test_the_regular_route_reads_what_the_line_route_reads_or_leaves_it_to_it(base, edits):
    """Whatever an edit breaks, the regular route either gives the line route's table exactly or declines (and the
    line route then says what is wrong): it never accepts a file the line route refuses or reads it otherwise."""
    from tracker.sky.earth.finals import _regular_rows, _rows

    lines = list(base)
    for k, column, char, how in edits:
        k %= len(lines)
        line = lines[k]
        if how == "set":
            lines[k] = line[:column] + char + line[column + 1:]
        elif how == "insert":
            lines[k] = line[:column] + char + line[column:]
        elif how == "delete":
            lines[k] = line[:column] + line[column + 1:]
        elif how == "drop_line" and len(lines) > 1:
            del lines[k]
        elif how == "double_line":
            lines.insert(k, line)
    text = "\n".join(lines) + "\n"
    fast = _regular_rows(text)
    if fast is None:
        return
    slow = _rows("f", text)  # must not raise: the regular route accepted it
    assert fast[0].tobytes() == slow[0].tobytes() and fast[1].tolist() == slow[1] and fast[2].tolist() == slow[2]


# --- the guard, on tables cut for each case ----------------------------------------------------------------

def _tle(tmp_path, epoch):
    path = tmp_path / "sat.tle"
    path.write_text(tle_text(epoch=epoch.replace(hour=0, minute=0, second=0, microsecond=0), raan_deg=40.0))
    return path


def _plan(capsys, tmp_path, config, start, *more):
    out = tmp_path / "p.mcap"
    code, stdout, err = run(capsys, "plan", "--config", str(config), "--tle", str(_tle(tmp_path, start)), "--start",
                            f"{start:%Y-%m-%dT%H:%M:%SZ}", "--rate", "2", "--out", str(out), "--json",
                            "--overwrite", *more)  # one output for the passes of several dates
    return code, (json.loads(stdout) if code == 0 else None), err, out


def test_guard_measured_predicted_extrapolated_and_refused(tmp_path, capsys):
    import tracker

    measured_end = LAST_MEASURED[1]
    # measured rows then 40 days of predictions, cut from the package file
    finals = excerpt(tmp_path, measured_end - 60, measured_end + 40)
    table = read_finals(finals)
    assert table.last_measured_mjd == measured_end and table.last_mjd == measured_end + 40
    config = config_with(tmp_path, finals)
    by_mjd = {r[1]: r[4] for r in ROWS}

    # 1. inside the measured span: nothing to say
    code, doc, err, out = _plan(capsys, tmp_path, config, at(measured_end - 40))
    assert code == 0, err
    e = doc["earth_orientation"]
    assert e["status"] == "measured" and e["note"] is None and "Earth orientation" not in err
    assert tracker.read_trajectory(out).metadata["tracker"]["earth_orientation_values"] == "measured"

    # 2. on predictions: how far beyond the measured values, the file's error, the pointing effect
    code, doc, err, out = _plan(capsys, tmp_path, config, at(measured_end + 5))
    assert code == 0, err
    e = doc["earth_orientation"]
    beyond = mjd_of(dt.datetime.fromisoformat(doc["tracked"]["end_utc"].replace("Z", "+00:00"))) - measured_end
    assert e["status"] == "predicted" and e["days_beyond_measured"] == pytest.approx(beyond, abs=1e-3)
    day = math.floor(measured_end + beyond)
    expected = np.interp(measured_end + beyond, [day, day + 1], [by_mjd[day], by_mjd[day + 1]])
    assert e["ut1_sigma_ms"] == pytest.approx(expected * 1e3, rel=1e-6)
    assert f"{beyond:.1f} days beyond the last measured value" in e["note"]
    assert e["max_pointing_urad"] == pytest.approx(doc["pointing_budget"]["terms"]["earth_orientation_urad"]["max"])
    assert tracker.read_trajectory(out).metadata["tracker"]["earth_orientation_values"] == "predicted"

    # 3. beyond the predictions, within the threshold: a warning with the pointing effect
    code, doc, err, out = _plan(capsys, tmp_path, config, at(measured_end + 41))
    assert code == 0, err
    e = doc["earth_orientation"]
    assert e["status"] == "extrapolated" and e["level"] == "warning"
    assert "tenths of a second" in err and "urad of pointing at this pass's range" in err
    assert tracker.read_trajectory(out).metadata["tracker"]["earth_orientation_values"] == "extrapolated"

    # 4. beyond the threshold: refused, unless --allow-stale
    out.unlink()
    code, _, err, out = _plan(capsys, tmp_path, config, at(measured_end + 40 + 60))
    assert code == 2 and "max_ut1_uncertainty_ms = 50" in err and "--allow-stale" in err and err.count("\n") == 1
    assert not out.exists()
    code, doc, err, out = _plan(capsys, tmp_path, config, at(measured_end + 40 + 60), "--allow-stale")
    assert code == 0 and doc["earth_orientation"]["ut1_sigma_ms"] > 50
    # the threshold is the config's
    loose = config_with(tmp_path, finals, "")
    loose.write_text(loose.read_text().replace("max_ut1_uncertainty_ms = 50.0", "max_ut1_uncertainty_ms = 500"))
    assert _plan(capsys, tmp_path, loose, at(measured_end + 40 + 60))[0] == 0

    # 5. before the table: nothing to extrapolate from
    code, _, err, _ = _plan(capsys, tmp_path, config, at(measured_end - 80))
    assert code == 2 and "the table starts" in err


def test_passes_note_how_the_last_pass_is_known(tmp_path, capsys):
    measured_end = LAST_MEASURED[1]
    finals = excerpt(tmp_path, measured_end - 10, measured_end + 30)
    config = config_with(tmp_path, finals)
    start = at(measured_end + 2)
    code, out, err = run(capsys, "passes", "--config", str(config), "--tle", str(_tle(tmp_path, start)), "--start",
                         f"{start:%Y-%m-%dT%H:%M:%SZ}", "--json")
    assert code == 0 and "on Bulletin A predictions" in err and json.loads(out)["passes"]
    # the bound is at the last pass's own closest range, omega dUT1 (a + rho) / rho
    last = json.loads(out)["passes"][-1]
    sigma_ms = float(err.split("UT1 1-sigma ")[1].split(" ms")[0])  # printed to 0.01 ms
    rho_m = last["min_range_km"] * 1e3
    bound_urad = 7.292115e-5 * sigma_ms * 1e-3 * (6378137.0 + rho_m) / rho_m * 1e6
    printed = err.split("urad of pointing at its closest range, ")
    assert printed[1].startswith(f"{last['min_range_km']:.0f} km")
    assert float(printed[0].rsplit("up to ", 1)[1]) == pytest.approx(bound_urad, rel=0.02, abs=0.06)
    assert last["min_range_km"] > 400.0  # not the overhead pass: 350 km would overstate it by ~10 %


# --- agreement with an independent pipeline on the same Bulletin A -----------------------------------------

def _day_of_geometry(earth, epoch, finals_for_truth):
    config = load_config()
    elements = element_set(epoch=epoch, raan_deg=40.0)
    target = Target(elements, earth.timescale)
    offsets = np.arange(0.0, 86400.0, 97.0)
    ours = sample_line_of_sight(Observation(target, config.station, earth, load_ephemeris()), epoch, offsets)
    when = [epoch + dt.timedelta(seconds=float(s)) for s in offsets]
    theirs = _independent_enu(*elements.tle, when, config.station, finals_for_truth)
    visible = azimuth_elevation_deg(theirs)[1] > 10.0
    assert visible.sum() > 5
    return ours, theirs, visible, offsets


def _stated_eop_rad(earth, epoch, ours, offsets):
    config = load_config()
    st = config.station
    station = itrs_from_geodetic_m(st.latitude_deg, st.longitude_deg, st.height_m)
    m = mjd_of(epoch) + offsets / 86400.0
    _, _, total = earth_orientation_uncertainty(earth.table.ut1_sigma_s(m),
                                                earth.table.polar_motion_sigma_arcsec(m) * ARCSEC,
                                                ours.satellite_itrs_m, station)
    return total


def test_default_line_of_sight_agrees_with_an_independent_pipeline_on_the_same_bulletin_a():
    earth = earth_orientation(EarthOrientationSettings())
    # inside the measured span: 1 arcsecond (it is 0.1)
    epoch = at(math.floor(LAST_MEASURED[1]) - 20)
    ours, theirs, visible, _ = _day_of_geometry(earth, epoch, PACKAGE_FILE)
    assert angle_between_rad(ours.position_enu_m[visible], theirs[visible]).max() < 0.1 * ARCSEC
    # on its predictions: within 1 arcsecond and within the stated uncertainty's (the same values on both sides)
    epoch = at(math.floor(LAST_MEASURED[1]) + 100)
    ours, theirs, visible, offsets = _day_of_geometry(earth, epoch, PACKAGE_FILE)
    stated = _stated_eop_rad(earth, epoch, ours, offsets)
    difference = angle_between_rad(ours.position_enu_m, theirs)
    assert difference[visible].max() < 0.1 * ARCSEC
    assert np.all(difference[visible] < stated[visible] + 0.1 * ARCSEC)


def test_extrapolated_line_of_sight_is_within_the_stated_uncertainty_of_what_was_measured(tmp_path):
    # a table cut 90 days before the last measured value, extrapolated 20 days: the truth is the measured values
    end = math.floor(LAST_MEASURED[1]) - 90
    earth = finals_earth_orientation(excerpt(tmp_path, end - 400, end))
    epoch = at(end + 20)
    ours, theirs, visible, offsets = _day_of_geometry(earth, epoch, PACKAGE_FILE)
    stated = _stated_eop_rad(earth, epoch, ours, offsets)
    difference = angle_between_rad(ours.position_enu_m, theirs)
    assert np.all(difference[visible] < stated[visible])
    assert difference[visible].max() > 0.05 * stated[visible].max()  # the stated figure is not absurdly loose


# --- what a UT1 or pole error does to the line of sight: the Earth rotated ------------------------------------

@pytest.mark.parametrize("which", ["ut1", "x", "y"])
def test_the_earth_orientation_term_is_the_earth_rotated_by_the_error(which):
    config = load_config()
    st = config.station
    table = read_finals(PACKAGE_FILE)
    delta = {"ut1": 0.02, "x": 0.05, "y": 0.05}[which]  # s, arcsec
    shifted = dataclasses.replace(table, x_arcsec=table.x_arcsec + (delta if which == "x" else 0.0),
                                  y_arcsec=table.y_arcsec + (delta if which == "y" else 0.0))
    nominal = EarthOrientation(timescale_of(table), "nominal", table)
    moved = EarthOrientation(timescale_of(shifted, dut1_shift_s=delta if which == "ut1" else 0.0), "moved", shifted)
    epoch = at(math.floor(LAST_MEASURED[1]) - 20)
    elements = element_set(epoch=epoch, raan_deg=40.0)
    offsets = np.arange(0.0, 86400.0, 61.0)
    a = sample_line_of_sight(Observation(Target(elements, nominal.timescale), st, nominal, load_ephemeris()), epoch,
                             offsets)
    b = sample_line_of_sight(Observation(Target(elements, moved.timescale), st, moved, load_ephemeris()), epoch,
                             offsets)
    visible = azimuth_elevation_deg(a.position_enu_m)[1] > 10.0
    turned = angle_between_rad(a.position_enu_m, b.position_enu_m)[visible]
    station = itrs_from_geodetic_m(st.latitude_deg, st.longitude_deg, st.height_m)
    n = len(offsets)
    if which == "ut1":
        predicted, _, _ = earth_orientation_uncertainty(np.full(n, delta), np.zeros((n, 2)), a.satellite_itrs_m,
                                                        station)
        # |omega x r_station| delta / range alone (the station carried round) misses the turn of the direction
        # itself, omega delta |z x u|: up to half of the whole at long range, which the full formula has
        u = a.position_enu_m / np.linalg.norm(a.position_enu_m, axis=1)[:, None]
        moved_station = np.cross([0, 0, EARTH_ANGULAR_VELOCITY_RAD_S * delta], station) @ st.enu_from_itrs().T
        across = moved_station - np.sum(moved_station * u, axis=1)[:, None] * u
        station_only = np.linalg.norm(across, axis=1) / np.linalg.norm(a.position_enu_m, axis=1)
        assert np.max(np.abs(station_only[visible] / turned - 1.0)) > 0.1
    else:
        pole = np.zeros((n, 2))
        pole[:, 0 if which == "x" else 1] = delta * ARCSEC
        _, predicted, _ = earth_orientation_uncertainty(np.zeros(n), pole, a.satellite_itrs_m, station)
    np.testing.assert_allclose(predicted[visible], turned, rtol=2e-3)


def test_rotation_projection_on_a_hand_made_case():
    # satellite straight above a station on the equator at longitude 0, 400 km up: a rotation about z moves
    # the satellite by phi (R + h) east, all of it across the line of sight
    station = np.array([6378137.0, 0.0, 0.0])
    sat = np.array([[6378137.0 + 400e3, 0.0, 0.0]])
    phi = 1e-6
    angle = rotation_line_of_sight_rad([[0.0, 0.0, phi]], sat, station)
    assert angle[0] == pytest.approx(phi * (6378137.0 + 400e3) / 400e3, rel=1e-12)
    assert rotation_line_of_sight_rad([[phi, 0.0, 0.0]], sat, station)[0] == pytest.approx(0.0, abs=1e-20)


# --- tracker eop ---------------------------------------------------------------------------------------------

def test_eop_command(tmp_path, capsys, monkeypatch):
    day = LAST_MEASURED[1] - 3
    code, out, _ = run(capsys, "eop", "--date", f"{at(day):%Y-%m-%d}", "--json")
    doc = json.loads(out)
    assert code == 0 and doc["status"] == "measured" and doc["package"] == PACKAGE
    row = next(r for r in ROWS if r[1] == day)
    assert doc["ut1_utc_s"] == pytest.approx(row[3], abs=1e-7) and doc["ut1_sigma_s"] == row[4]
    assert doc["last_measured_utc"] == f"{at(LAST_MEASURED[1]):%Y-%m-%d}"
    assert doc["predictions_end_utc"] == f"{at(LAST_PREDICTED[1]):%Y-%m-%d}"
    assert doc["refresh"] == "pip install -U astropy-iers-data"
    code, out, _ = run(capsys, "eop", "--date", f"{at(LAST_PREDICTED[1] + 30):%Y-%m-%d}")
    assert code == 0 and "extrapolated, 30.0 days beyond the end of the predictions" in out
    assert "Refresh: pip install -U astropy-iers-data" in out
    from tracker.cli import common

    monkeypatch.setattr(common, "now_utc", lambda: at(LAST_MEASURED[1] + 7.5))
    code, out, _ = run(capsys, "eop")
    assert code == 0 and "predicted, 7.5 days beyond the last measured value" in out
    # a configured file
    finals = excerpt(tmp_path, LAST_MEASURED[1] - 10, LAST_MEASURED[1] + 10)
    code, out, _ = run(capsys, "eop", "--config", str(config_with(tmp_path, finals)), "--json")
    doc = json.loads(out)
    assert code == 0 and doc["package"] is None and doc["file"] == str(finals) and str(finals) in doc["refresh"]
    code, _, err = run(capsys, "eop", "--date", "yesterday")
    assert code == 2 and "--date: not an ISO 8601 time" in err


def test_a_finals_file_read_again_is_the_same_table_until_it_is_written_again(tmp_path):
    """The process-wide cache of finals files (the suite's 300 in-process commands parse the package file once):
    the same bytes give the same object; the file rewritten, to the same size and within the file system's time
    stamp resolution, is read afresh."""
    end = math.floor(LAST_MEASURED[1]) - 90
    path = excerpt(tmp_path, end - 40, end)
    first = finals_earth_orientation(path)
    assert finals_earth_orientation(path) is first
    excerpt(tmp_path, end - 41, end - 1)  # the same number of rows, a day earlier: the same size
    again = finals_earth_orientation(path)
    assert again is not first and again.table.last_mjd == first.table.last_mjd - 1
    assert finals_earth_orientation(path, "astropy-iers-data 0") is not again  # another name, its own object
