import datetime as dt
import json

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from tracker.exceptions import ElementsError
from tracker.shipped import shipped_file
from tracker.sky.elements import (
    OrbitSettings,
    check_age,
    parse_elements,
    parse_tle,
    read_elements,
    select,
    tle_checksum,
    validate_tle_line,
)
from tracker.sky.synthetic import synthesize_tle

from helpers import SAMPLE_EPOCH, UTC, element_set, tle_text

ISS_2008 = ("1 25544U 98067A   08264.51782528 -.00002182  00000-0 -11606-4 0  2927",
            "2 25544  51.6416 247.4627 0006703 130.5360 325.0288 15.72125391563537")


def test_checksum_of_a_published_tle():
    # the ISS example of python-sgp4's documentation
    assert tle_checksum(ISS_2008[0]) == 7 and tle_checksum(ISS_2008[1]) == 7
    e = parse_tle("\n".join(ISS_2008), "iss.tle")[0]
    assert e.catalog_number == 25544 and e.name == ""
    assert e.epoch_utc == dt.datetime(2008, 9, 20, 12, 25, 40, 104192, tzinfo=UTC)


def test_shipped_files_parse():
    sample = parse_elements(shipped_file("data", "cubesat-350km.tle").read_text(), "sample")
    assert [(e.name, e.catalog_number) for e in sample] == [("CUBESAT-350 (SYNTHETIC)", 99350)]
    multi = parse_elements(shipped_file("data", "multi-satellite.tle").read_text(), "multi")
    assert [(e.name, e.catalog_number) for e in multi] == [("CUBESAT-350 (SYNTHETIC)", 99350), ("LEO-420", 99420),
                                                            ("", 99550)]


def test_select_by_name_or_number():
    multi = parse_elements(shipped_file("data", "multi-satellite.tle").read_text(), "multi.tle")
    assert select(multi, "leo-420", "multi.tle").catalog_number == 99420
    assert select(multi, "99550", "multi.tle").catalog_number == 99550
    with pytest.raises(ElementsError, match=r"multi.tle: no satellite 'HUBBLE' \(the file holds CUBESAT-350"):
        select(multi, "HUBBLE", "multi.tle")
    with pytest.raises(ElementsError, match="holds 3 satellites.*choose one with --satellite"):
        select(multi, None, "multi.tle")


def _corrupt(text, line_index, column, char):
    lines = text.splitlines()
    line = lines[line_index]
    lines[line_index] = line[:column] + char + line[column + 1:]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("mutate, message", [
    (lambda t: _corrupt(t, 1, 68, str((int(t.splitlines()[1][68]) + 1) % 10)), "test.tle:2: TLE line 1 checksum is"),
    (lambda t: t.replace(t.splitlines()[2], t.splitlines()[2][:60]),
     "test.tle:3: TLE line 2 has 60 characters, expected 69"),
    (lambda t: _corrupt(t, 2, 10, "x"), "test.tle:3: TLE line 2 columns 9-16 (inclination): not a valid number"),
    (lambda t: t.replace("2 99350", "2 99351"), "test.tle:3: TLE line 2 checksum"),
    (lambda t: "\n".join(t.splitlines()[:2]) + "\n", "test.tle:2: TLE line 1 is not followed by a line 2"),
    (lambda t: _corrupt(t, 2, 0, "3"), "test.tle:3: expected TLE line 2 after line 1 (line 2), got '3 99350"),
    (lambda t: _corrupt(t, 1, 0, "0"), "test.tle:2: expected TLE line 1, got '0 99350U"),
    (lambda t: t.splitlines()[0] + "\n" + t.splitlines()[2] + "\n", "test.tle:2: TLE line 2 without a line 1"),
    (lambda t: t.splitlines()[0] + "\n", "test.tle:1: name line 'TEST' is not followed by a TLE"),
])
def test_bad_records_name_file_line_and_problem(mutate, message):
    with pytest.raises(ElementsError) as info:
        parse_elements(mutate(tle_text()), "test.tle")
    assert message in str(info.value)


def test_mismatched_catalogue_numbers():
    e = element_set()
    line2 = e.tle[1].replace("2 99350", "2 99351")
    line2 = line2[:68] + str(tle_checksum(line2))
    with pytest.raises(ElementsError, match="test.tle:2: catalogue number 99351 does not match line 1's 99350"):
        parse_elements(f"{e.tle[0]}\n{line2}\n", "test.tle")


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 1), st.integers(0, 68), st.sampled_from("0123456789 -+.A"))
def test_a_single_changed_character_is_caught_or_harmless(line_index, column, char):
    text = "\n".join(element_set().tle) + "\n"
    original = parse_elements(text, "t.tle")[0]
    try:
        changed = parse_elements(_corrupt(text, line_index, column, char), "t.tle")[0]
    except ElementsError as exc:
        assert str(exc).startswith(f"t.tle:{line_index + 1}:")
        return
    from sgp4.api import Satrec

    a, b = Satrec.twoline2rv(*original.tle), Satrec.twoline2rv(*changed.tle)
    for name in ("no_kozai", "ecco", "inclo", "nodeo", "argpo", "mo", "bstar", "jdsatepoch", "jdsatepochF"):
        assert getattr(a, name) == getattr(b, name), name


def _omm_fields(e):
    from sgp4 import exporter
    from sgp4.api import Satrec

    sat = Satrec.twoline2rv(*e.tle)
    sat.intldesg = "26999A"  # synthetic sets have none; CelesTrak's OMM always has an OBJECT_ID
    return exporter.export_omm(sat, e.name)


def test_omm_json_and_csv_give_the_same_orbit_as_the_tle(tmp_path):
    from skyfield.api import load

    e = element_set()
    fields = _omm_fields(e)
    (tmp_path / "a.json").write_text(json.dumps([fields]))
    header = ",".join(fields)
    (tmp_path / "a.csv").write_text(header + "\n" + ",".join(str(v) for v in fields.values()) + "\n")
    ts = load.timescale(builtin=True)
    from tracker.sky.orbit import Target

    t = ts.utc(2026, 12, 14, 1, 40, np.arange(0, 300, 30.0))
    reference = Target(e, ts).satellite.at(t).position.m
    for name in ("a.json", "a.csv"):
        omm = read_elements(tmp_path / name)
        assert [(o.name, o.catalog_number) for o in omm] == [(e.name, 99350)]
        assert abs((omm[0].epoch_utc - e.epoch_utc).total_seconds()) < 1e-3
        assert np.max(np.abs(Target(omm[0], ts).satellite.at(t).position.m - reference)) < 1e-3


@pytest.mark.parametrize("change, message", [
    (lambda f: f.pop("MEAN_MOTION"), "record 1: missing OMM field MEAN_MOTION"),
    (lambda f: f.update(ECCENTRICITY="abc"), "record 1: ECCENTRICITY is not a number"),
    (lambda f: f.update(EPOCH="yesterday"), "record 1: EPOCH is not YYYY-MM-DDTHH:MM:SS"),
])
def test_bad_omm_records(tmp_path, change, message):
    fields = _omm_fields(element_set())
    change(fields)
    (tmp_path / "bad.json").write_text(json.dumps([fields], indent=1))
    with pytest.raises(ElementsError) as info:
        read_elements(tmp_path / "bad.json")
    assert str(info.value).startswith(f"{tmp_path / 'bad.json'}:")
    assert message in str(info.value)


def test_age_warns_beyond_three_days_and_refuses_beyond_fourteen():
    e = element_set()
    settings = OrbitSettings(warn_age_days=3, max_age_days=14)
    assert check_age(e, SAMPLE_EPOCH + dt.timedelta(days=2), settings, False) is None
    assert "4.0 days from the pass" in check_age(e, SAMPLE_EPOCH + dt.timedelta(days=4), settings, False)
    with pytest.raises(ElementsError, match="is 15.0 days from .* beyond the 14-day limit.*--allow-stale"):
        check_age(e, SAMPLE_EPOCH - dt.timedelta(days=15), settings, False)
    assert "15.0 days" in check_age(e, SAMPLE_EPOCH + dt.timedelta(days=15), settings, True)


@pytest.mark.parametrize("altitude_km, inclination_deg", [(350.0, 51.6), (550.0, 97.6), (800.0, 0.0)])
def test_synthesized_tle_is_valid_and_at_the_requested_mean_altitude(altitude_km, inclination_deg):
    from sgp4.api import Satrec

    line1, line2 = synthesize_tle(altitude_km, inclination_deg, SAMPLE_EPOCH, raan_deg=10.0)
    validate_tle_line(line1, 1, "x")
    validate_tle_line(line2, 2, "x")
    sat = Satrec.twoline2rv(line1, line2)
    minutes = np.linspace(0, 2 * np.pi / sat.no_kozai, 2000)
    _, r, _ = sat.sgp4_array(np.full(2000, sat.jdsatepoch), sat.jdsatepochF + minutes / 1440)
    assert np.mean(np.linalg.norm(r, axis=1)) - 6378.137 == pytest.approx(altitude_km, abs=0.05)
    assert float(line2[8:16]) == inclination_deg


def test_synth_rejects_bad_requests():
    with pytest.raises(ElementsError, match="--altitude-km: must be within"):
        synthesize_tle(50.0, 51.6, SAMPLE_EPOCH)
