"""The campaign's small formats: closures and priorities files, the stations file's line numbers, iCalendar text."""

import datetime as dt

from hypothesis import given, settings
from hypothesis import strategies as st
import pytest

from tracker.campaign.catalogue import Satellite, parse_priorities, unique_sources
from tracker.campaign.closures import parse_closures
from tracker.campaign.outputs import _fold, _ics_text
from tracker.campaign.stations import key_line
from tracker.exceptions import ConfigError
from tracker.timeutil import utc_ns

from helpers import element_set

UTC = dt.timezone.utc
SATELLITES = [Satellite(0, element_set(name="ISS (ZARYA)", number=25544)),
              Satellite(1, element_set(name="SAT, WITH COMMA", number=99002))]


def test_closures_are_read_with_wildcards_quotes_and_comments():
    text = ("# target, station, start, stop\n\n25544, Graz, 2026-12-15T06:40:30Z, 2026-12-15T06:40:50Z\n"
            '"SAT, WITH COMMA", *, 2026-12-15T07:00:00, 2026-12-15T07:00:00.5Z  \n'
            "*, tenerife, 2026-12-15T08:00:00+01:00, 2026-12-15T08:00:01+01:00\n")
    found = parse_closures(text, "c.txt", SATELLITES, ["Tenerife", "Graz"])
    assert [(c.satellite, c.station, c.where) for c in found] == [(0, 1, "c.txt:3"), (1, None, "c.txt:4"),
                                                                    (None, 0, "c.txt:5")]
    assert found[1].stop_ns - found[1].start_ns == 500_000_000
    assert found[2].start_ns == utc_ns(dt.datetime(2026, 12, 15, 7, tzinfo=UTC))
    assert found[0].applies(0, 1) and not found[0].applies(1, 1) and found[2].applies(1, 0)


@pytest.mark.parametrize("line, message", [
    ("25544, Graz, 2026-12-15T06:40:30Z", "c.txt:2: expected 'target, station, start, stop', got 3 field(s)"),
    ("25544, Mars, 2026-12-15T06:40:30Z, 2026-12-15T06:41:30Z", "c.txt:2: station: no station 'Mars'"),
    ("NOPE, Graz, 2026-12-15T06:40:30Z, 2026-12-15T06:41:30Z", "c.txt:2: target: no satellite 'NOPE'"),
    ("25544, Graz, yesterday, 2026-12-15T06:41:30Z", "c.txt:2: start: not an ISO 8601 time"),
    ("25544, Graz, 2026-12-15T06:40:30Z, 2026-12-15T06:40:30Z", "c.txt:2: stop 2026-12-15T06:40:30.000Z does not"),
])
def test_a_bad_closure_line_names_its_line(line, message):
    with pytest.raises(ConfigError) as info:
        parse_closures(f"# closures\n{line}\n", "c.txt", SATELLITES, ["Tenerife", "Graz"])
    assert str(info.value).startswith(message)


def test_priorities_and_their_errors():
    assert parse_priorities("iss (zarya), 3\n99002, 0.5\n", "p.txt", SATELLITES) == {0: 3.0, 1: 0.5}
    for text, message in (("25544, 2\n25544, 3\n", "p.txt:2: '25544': given twice (first on line 1)"),
                          ("25544, nan\n", "p.txt:1: priority: must be a finite number > 0"),
                          ("25544, high\n", "p.txt:1: priority: not a number: 'high'"),
                          ("25544\n", "p.txt:1: expected 'satellite, priority', got 1 field(s)")):
        with pytest.raises(ConfigError) as info:
            parse_priorities(text, "p.txt", SATELLITES)
        assert str(info.value).startswith(message)


def test_a_satellite_with_a_history_keeps_its_newest_element_set():
    old = element_set(number=7, epoch=dt.datetime(2026, 12, 10, tzinfo=UTC))
    new = element_set(number=7, epoch=dt.datetime(2026, 12, 12, tzinfo=UTC))
    other = element_set(number=8)
    sources, notes = unique_sources([old, other, new])
    assert sources == [new, other] and len(notes) == 1 and "2 element sets" in notes[0]


def test_key_lines_are_found_in_their_own_station_table():
    text = ('[[station]]\nname = "A"\n\n[station.weather]\ntemperature_c = 5\n\n[[station]]\n# b\nname = "B"\n'
            'height_m = 3\n')
    assert key_line(text, 0, "name") == 2
    assert key_line(text, 0, "temperature_c", "weather") == 5
    assert key_line(text, 1, "name") == 9 and key_line(text, 1, "height_m") == 10
    assert key_line(text, 1, "latitude_deg") == 7  # not written: the table's header


@settings(max_examples=200, deadline=None)
@given(st.text(min_size=0, max_size=400))
def test_icalendar_text_folds_to_75_octets_and_reads_back(text):
    import icalendar

    line = _fold(f"DESCRIPTION:{_ics_text(text)}")
    assert line.endswith("\r\n")
    assert all(len(part) <= 75 for part in line.encode("utf-8").split(b"\r\n"))
    event = icalendar.Event.from_ical(b"BEGIN:VEVENT\r\n" + line.encode("utf-8") + b"END:VEVENT\r\n")
    assert str(event["DESCRIPTION"]) == text.replace("\r\n", "\n").replace("\r", "\n")


def test_a_station_keeps_what_its_config_says_and_its_table_does_not(tmp_path):
    """A calibrated station config's mount alignment and mask stay when the stations file names the station
    (the stations file replaced [station] wholesale before: mount 0, a campaign plan 0.19 mm off `tracker plan`)."""
    from tracker.cli.campaign_inputs import read_stations
    from tracker.cli.config import load_config

    site = tmp_path / "site.toml"
    site.write_text('[station]\nname = "Site"\nlatitude_deg = 37.2\nlongitude_deg = -2.5\nheight_m = 2168\n'
                    'mount_yaw_deg = -0.0096\nmount_tilt_deg = 0.0168\nmount_tilt_azimuth_deg = 212.6\n'
                    'elevation_mask_deg = 15\n')
    stations = tmp_path / "stations.toml"
    stations.write_text('[[station]]\nname = "Site"\nlatitude_deg = 37.2\nlongitude_deg = -2.5\nheight_m = 2168\n'
                        'config = "site.toml"\n\n[[station]]\nname = "Moved"\nlatitude_deg = 37.3\n'
                        'longitude_deg = -2.5\nheight_m = 2168\nelevation_mask_deg = 20\nconfig = "site.toml"\n')
    (same, same_config, _), (moved, moved_config, _) = read_stations(stations, load_config(str(site)))
    written = load_config(str(site))
    assert same == written.station and same_config is not None and same_config.station == written.station
    assert (moved.mount_yaw_deg, moved.mount_tilt_deg, moved.mount_tilt_azimuth_deg) == (-0.0096, 0.0168, 212.6)
    assert moved.elevation_mask_deg == 20 and moved.latitude_deg == 37.3 and moved_config.station == moved
