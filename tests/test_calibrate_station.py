"""Sightings say at which station they were made: another station's are refused in one line naming the file,
a nearby one is warned of, and a fit that leaves the settings' ranges says it diverged."""

from dataclasses import replace
import math

from hypothesis import given
from hypothesis import strategies as st
import pytest

from tracker.calibrate.measurements import recorded_station, station_line, station_mismatch
from tracker.cli.config import load_config
from tracker.cli.main import main
from tracker.exceptions import MeasurementError

from helpers import run

CALAR_ALTO = """\
[station]
name = "Calar Alto"
latitude_deg = 37.2236
longitude_deg = -2.5463
height_m = 2168.0
"""


def _ok(*args):
    with pytest.raises(SystemExit) as info:
        main(list(args))
    assert info.value.code == 0, args


@pytest.fixture(scope="module")
def calar_alto(tmp_path_factory):
    """12 star sightings simulated at Calar Alto: ``(config, schedule, measured)`` paths."""
    folder = tmp_path_factory.mktemp("calar-alto")
    config, schedule, measured = folder / "calar-alto.toml", folder / "night.csv", folder / "measured.csv"
    config.write_text(CALAR_ALTO)
    _ok("calibrate", "plan", "--sightings", "12", "--start", "2026-12-14T04:00:00Z", "--config", str(config),
        "--csv", str(schedule))
    _ok("calibrate", "simulate", "--schedule", str(schedule), "--config", str(config), "--out", str(measured),
        "--seed", "2")
    return config, schedule, measured


def test_schedule_and_measurements_say_their_station(calar_alto):
    config, schedule, measured = calar_alto
    station = load_config(config).station
    for path in (schedule, measured):
        said = recorded_station(path.read_text(), str(path))
        assert said["name"] == "Calar Alto"
        assert (said["latitude_deg"], said["longitude_deg"], said["height_m"]) == (37.2236, -2.5463, 2168.0)
        assert station_mismatch(said, station, str(path)) is None


@pytest.mark.parametrize("verb", ["fit", "check", "simulate"])
def test_sightings_of_another_station_are_refused_naming_the_file(calar_alto, capsys, tmp_path, verb):
    _, schedule, measured = calar_alto
    given_file = schedule if verb == "simulate" else measured
    args = {"fit": ("fit", str(measured), "--out", str(tmp_path / "cal.toml")),
            "check": ("check", "--sightings", str(measured)),
            "simulate": ("simulate", "--schedule", str(schedule), "--out", str(tmp_path / "m.csv"))}[verb]
    code, out, err = run(capsys, "calibrate", *args)  # the shipped configuration: San Pedro Martir
    assert code == 2 and out == ""
    (line,) = err.splitlines()
    assert line.startswith(f"tracker: error: {given_file}:3: sighted at Calar Alto (37.2236, -2.5463 deg, 2168 m), "
                           "the configuration's station is San Pedro Martir OGS"), line
    assert "give the --config of the station the sightings were made at" in line
    assert not list(tmp_path.iterdir())  # nothing written


def test_a_fit_that_leaves_the_ranges_says_it_diverged_naming_the_file(calar_alto, capsys, tmp_path):
    _, _, measured = calar_alto
    anonymous = tmp_path / "anonymous.csv"  # the same sightings without the station comment (an older file)
    anonymous.write_text("".join(line for line in measured.read_text().splitlines(keepends=True)
                                 if not line.startswith("# station:")))
    code, out, err = run(capsys, "calibrate", "fit", str(anonymous), "--out", str(tmp_path / "cal.toml"))
    assert code == 2 and out == ""
    (line,) = err.splitlines()
    assert line.startswith(f"tracker: error: {anonymous}: the fit diverged: measurements of another station or "
                           "platform? (the fitted "), line
    assert not (tmp_path / "cal.toml").exists()


def test_a_nearby_station_is_a_warning_with_the_turn_of_its_sky():
    station = load_config(None).station
    moved = replace(station, latitude_deg=station.latitude_deg + 0.001)  # 111 m north
    said = recorded_station(f"# {station_line(moved)}\nutc,dx_arcsec\n", "m.csv")
    warning = station_mismatch(said, station, "m.csv")
    assert warning.startswith("m.csv:1: sighted at San Pedro Martir OGS (31.0454, ") and " 111 m away" in warning
    assert "the fit takes the 3.6 arcsec turn of its sky into the mount's alignment" in warning  # 0.001 deg
    far = replace(station, latitude_deg=station.latitude_deg + 0.2)
    with pytest.raises(MeasurementError, match=r"^m.csv:1: .* 22 km away: its sky is turned 0.20 deg"):
        station_mismatch(recorded_station(f"# {station_line(far)}\n", "m.csv"), station, "m.csv")


@given(latitude=st.floats(-90, 90), longitude=st.floats(-180, 360), height=st.floats(-500, 9000),
       name=st.text(st.characters(codec="ascii", categories=("L", "N", "P", "Zs")), max_size=30))
def test_the_station_comment_reads_back_to_a_centimetre(latitude, longitude, height, name):
    station = replace(load_config(None).station, name=name, latitude_deg=latitude, longitude_deg=longitude,
                      height_m=height)
    said = recorded_station(f"# a comment\n# {station_line(station)}\nutc\n", "s.csv")
    assert said["line"] == 2 and said["name"] == " ".join(name.replace(";", " ").split())
    assert abs(said["latitude_deg"] - latitude) <= 5e-8 and abs(said["longitude_deg"] - longitude) <= 5e-8
    assert math.isclose(said["height_m"], height, abs_tol=5e-3)
    assert station_mismatch(said, station, "s.csv") is None


@pytest.mark.parametrize("comment, message", [
    ("# station: X; latitude_deg 31; longitude_deg -115", r"^s.csv:1: the station comment lacks height_m"),
    ("# station: X; latitude_deg north; longitude_deg 1; height_m 0", r"^s.csv:1: the station comment lacks latitude"),
    ("# station: X; latitude_deg 91; longitude_deg 1; height_m 0", r"^s.csv:1: the station comment's latitude_deg"),
])
def test_a_malformed_station_comment_is_one_error_naming_file_and_line(comment, message):
    with pytest.raises(MeasurementError, match=message):
        recorded_station(comment + "\nutc\n", "s.csv")


def test_no_calibrate_output_replaces_a_file_its_config_names(tmp_path, capsys):
    """calibrate plan --csv, simulate --out, fit --out and --plot wrote over the config's finals_file or tle_file
    (exit 0): only --config itself was counted as an input."""
    from pathlib import Path

    from helpers import run

    root = Path(__file__).resolve().parents[1]
    tle = tmp_path / "s.tle"
    tle.write_text((root / "data" / "cubesat-350km.tle").read_text())
    config = tmp_path / "c.toml"
    config.write_text(f'[orbit]\ntle_file = "{tle}"\n')
    before = tle.read_bytes()
    plan = ["calibrate", "plan", "--config", str(config), "--sightings", "6", "--start", "2026-12-14T04:00:00Z"]
    status, _, err = run(capsys, *plan, "--csv", str(tle))
    assert status == 2 and "orbit.tle_file" in err and tle.read_bytes() == before, err
    schedule, measured = tmp_path / "plan.csv", tmp_path / "m.csv"
    assert run(capsys, *plan, "--csv", str(schedule))[0] == 0
    status, _, err = run(capsys, "calibrate", "simulate", "--config", str(config), "--schedule", str(schedule),
                         "--out", str(tle))
    assert status == 2 and "orbit.tle_file" in err and tle.read_bytes() == before, err
    assert run(capsys, "calibrate", "simulate", "--config", str(config), "--schedule", str(schedule),
               "--out", str(measured))[0] == 0
    for option in ("--out", "--plot"):
        target = ["--out", str(tle)] if option == "--out" else ["--out", str(tmp_path / "f.toml"), "--plot", str(tle)]
        status, _, err = run(capsys, "calibrate", "fit", "--config", str(config), str(measured), *target)
        assert status == 2 and "orbit.tle_file" in err and tle.read_bytes() == before, (option, err)
