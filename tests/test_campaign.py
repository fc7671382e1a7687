"""``tracker campaign`` end to end: one real campaign (a process pool of two workers) and what it wrote.

The scenario (tests/campaign_scenario.py): SAT-A and SAT-B in conflict over San Pedro Martir (SAT-A has
priority 3), a closure on SAT-C's pass over Graz. Each output is read back independently: JSON and
CSV by the standard library, the calendars by the ``icalendar`` package, the plans by mcap's reader,
the passes by ``tracker passes`` itself.
"""

import csv
import datetime as dt
import json

import pytest

from tracker.timeutil import parse_time, utc_ns

from campaign_scenario import CLOSURE_START, CLOSURE_STOP, START, campaign_args, tracker, write_inputs
from helpers import run


def _ns(text):
    return utc_ns(parse_time(text, "test"))


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    folder = tmp_path_factory.mktemp("campaign")
    write_inputs(folder)
    done = tracker(folder, *campaign_args("out", "0.4", "--plans", "plans", "--workers", "2", "--json"))
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    rows = json.loads((folder / "out" / "schedule.json").read_text())["passes"]
    return folder, report, rows


def test_every_output_is_there_and_nothing_else(campaign):
    folder, report, rows = campaign
    names = sorted(p.name for p in (folder / "out").iterdir())
    assert names == ["Graz-gantt.png", "Graz.ics", "San_Pedro_Martir_OGS-gantt.png", "San_Pedro_Martir_OGS.ics",
                     "schedule.csv", "schedule.json"]
    assert not (folder / ".out.campaign").exists()  # the work folder is gone once the outputs are in place
    assert (folder / "out" / "Graz-gantt.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert report["passes"] == len(rows) == 9
    assert report["scheduled"] == sum(r["scheduled"] for r in rows) == 3
    assert report["campaign"]["chunks"] == 6  # 3 satellites x 2 stations x 1 day
    assert [s["method"] for s in report["stations"]] == ["exact", "exact"]


def test_schedule_csv_holds_the_rows_of_schedule_json(campaign):
    folder, _, rows = campaign
    with open(folder / "out" / "schedule.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert len(table) == len(rows)
    for text, row in zip(table, rows):
        for key, value in row.items():
            expected = ("" if value is None else "true" if value is True else "false" if value is False
                        else " | ".join(value) if isinstance(value, list) else str(value))
            assert text[key] == expected, key
    for key in ("satellite", "station", "rise_utc", "culmination_utc", "set_utc", "max_elevation_deg",
                "track_start_utc", "track_end_utc", "busy_start_utc", "busy_end_utc", "scheduled", "reason"):
        assert key in rows[0]


def test_no_two_scheduled_passes_overlap_at_any_station(campaign):
    _, _, rows = campaign
    for station in {r["station"] for r in rows}:
        busy = sorted((_ns(r["busy_start_utc"]), _ns(r["busy_end_utc"])) for r in rows
                      if r["station"] == station and r["scheduled"])
        assert busy, station
        for (_, end), (start, _) in zip(busy, busy[1:]):
            assert end <= start
        for r in rows:  # the busy window holds approach, track, return and the settle time
            if r["station"] == station and r["scheduled"]:
                assert _ns(r["busy_start_utc"]) < _ns(r["track_start_utc"]) < _ns(r["track_end_utc"])
                assert (_ns(r["busy_end_utc"]) - _ns(r["track_end_utc"])) / 1e9 == pytest.approx(
                    r["return_s"] + 30.0, abs=1e-3)


def test_a_known_conflict_goes_to_the_higher_priority(campaign):
    _, _, rows = campaign
    spm = [r for r in rows if r["station"] == "San Pedro Martir OGS" and r["busy_start_utc"]]
    a = [r for r in spm if r["satellite"] == "SAT-A"]
    b = [r for r in spm if r["satellite"] == "SAT-B"]
    assert len(a) == len(b) == 2
    for ra, rb in zip(a, b):
        assert _ns(rb["busy_start_utc"]) < _ns(ra["busy_end_utc"])  # they do conflict
        # SAT-B alone tracks longer (62.5 s against 61.3 s): priority 3 is what gives SAT-A the pass
        assert rb["tracked_s"] > ra["tracked_s"]
        assert ra["scheduled"] and not rb["scheduled"]
        assert ra["weighted_s"] == pytest.approx(3 * ra["tracked_s"], abs=1e-3)
        assert rb["reason"].startswith(f"busy with SAT-A #99001 from {ra['busy_start_utc'][11:]}")


def test_a_closure_moves_the_transmit_window_and_the_plan_avoids_it(campaign):
    from tracker.record.read import read_trajectory

    folder, _, rows = campaign
    (c,) = [r for r in rows if r["satellite"] == "SAT-C" and r["station"] == "Graz"]
    closure = (_ns(CLOSURE_START), _ns(CLOSURE_STOP))
    assert _ns(c["trackable_start_utc"]) < closure[0] < closure[1] < _ns(c["trackable_end_utc"])
    assert c["scheduled"]
    assert _ns(c["track_start_utc"]) == closure[1]  # the longer stretch: after the closure, from its end
    assert c["track_end_utc"] == c["trackable_end_utc"][:-5] + c["track_end_utc"][-5:]
    assert "laser-clearinghouse closure" in c["notes"][0] and "closures.txt:2" in c["notes"][0]
    trajectory = read_trajectory(folder / "plans" / c["plan"])
    phases = trajectory.phase
    track_ns = trajectory.time_ns[phases == "track"]
    assert track_ns[0] == closure[1]
    assert not ((track_ns >= closure[0]) & (track_ns < closure[1])).any()
    assert not ((trajectory.time_ns >= closure[0]) & (trajectory.time_ns < closure[1])
                & (phases == "track")).any()


def test_the_passes_agree_with_tracker_passes_for_every_pair(campaign, capsys):
    folder, _, rows = campaign
    stations = {"San Pedro Martir OGS": "31.0444,-115.4637,2800", "Graz": "47.07,15.49,493"}
    import os

    here = os.getcwd()
    os.chdir(folder)
    try:
        for station, position in stations.items():
            for satellite in ("SAT-A", "SAT-B", "SAT-C"):
                status, out, err = run(capsys, "passes", "--config", "site.toml", "--tle", "cat.tle", "--satellite",
                                       satellite, "--station", position, "--start", START, "--days", "0.4", "--json")
                assert status == 0, err
                listed = json.loads(out)["passes"]
                mine = [r for r in rows if r["station"] == station and r["satellite"] == satellite]
                assert len(mine) == len(listed)
                for p, r in zip(listed, mine):
                    for key in ("rise_utc", "culmination_utc", "set_utc", "max_elevation_deg", "trackable_start_utc",
                                "trackable_end_utc"):
                        assert p[key] == r[key], (station, satellite, key)
    finally:
        os.chdir(here)


def test_a_scheduled_plan_is_the_recording_of_tracker_plan_byte_for_byte(campaign, capsys):
    import os

    folder, _, rows = campaign
    (first,) = [r for r in rows if r["scheduled"] and r["satellite"] == "SAT-A" and r["rise_utc"] < "2026-12-15T01"]
    here = os.getcwd()
    os.chdir(folder)
    try:
        # the plan of the first trackable SAT-A pass over the config's own station (San Pedro Martir)
        start = (parse_time(first["rise_utc"], "t") - dt.timedelta(minutes=5)).strftime("%Y-%m-%dT%H:%M:%SZ")
        status, _, err = run(capsys, "plan", "--config", "site.toml", "--tle", "cat.tle", "--satellite", "SAT-A",
                             "--start", start, "--rate", "10", "--out", "plain.mcap")
        assert status == 0, err
    finally:
        os.chdir(here)
    assert (folder / "plain.mcap").read_bytes() == (folder / "plans" / first["plan"]).read_bytes()
    assert sorted(p.name for p in (folder / "plans").iterdir()) == ["Graz", "San_Pedro_Martir_OGS"]


def test_the_calendars_hold_one_event_per_scheduled_pass(campaign):
    import icalendar

    folder, report, rows = campaign
    for station in report["stations"]:
        calendar = icalendar.Calendar.from_ical((folder / "out" / station["calendar"]).read_bytes())
        events = [e for e in calendar.walk("VEVENT")]
        scheduled = [r for r in rows if r["station"] == station["name"] and r["scheduled"]]
        assert len(events) == len(scheduled) == station["scheduled"]
        for event, row in zip(events, scheduled):
            start, end = event.decoded("DTSTART"), event.decoded("DTEND")
            assert start <= parse_time(row["busy_start_utc"], "t") < start + dt.timedelta(seconds=1)
            assert end - dt.timedelta(seconds=1) < parse_time(row["busy_end_utc"], "t") <= end
            assert str(event["SUMMARY"]).startswith(row["satellite"])
            assert row["track_start_utc"] in str(event["DESCRIPTION"])
        for line in (folder / "out" / station["calendar"]).read_bytes().split(b"\r\n"):
            assert len(line) <= 75  # RFC 5545 folding


@pytest.mark.parametrize("stations, message", [
    ('[[station]]\nname = "A"\nlatitude_deg = 1\nlongitude_deg = 2\nheight_m = 3\n\n[[station]]\nname = "B"\n'
     'latitude_deg = 1\n', "stations.toml:7: station[2]: no position: longitude_deg, height_m missing"),
    ('[[station]]\nname = "A"\nlatitude_deg = 1\nlongitude_deg = 2\nheight_m = 3\n\n[[station]]\nname = "a"\n'
     'latitude_deg = 1\nlongitude_deg = 2\nheight_m = 3\n',
     "stations.toml:8: station[2].name: 'a': a duplicate name (station 1 is called so, stations.toml:1)"),
    ('[[station]]\nname = "A"\nlatitude_deg = 91\nlongitude_deg = 2\nheight_m = 3\n',
     "stations.toml:3: station[1].latitude_deg: must be within [-90, 90], got 91"),
    ('[[station]]\nname = "x"\nlatitude_deg = ' + "[" * 50_000 + "]" * 50_000 + "\n",  # was a RecursionError
     "stations.toml:3: arrays or inline tables nested more than 64 levels deep"),
])
def test_a_bad_stations_file_is_one_line_naming_the_line(tmp_path, monkeypatch, capsys, stations, message):
    write_inputs(tmp_path)
    (tmp_path / "stations.toml").write_text(stations)
    monkeypatch.chdir(tmp_path)
    status, _, err = run(capsys, *campaign_args("out"))
    assert status == 2
    assert len(err.splitlines()) == 1
    assert err.startswith(f"tracker: error: {message}")
    assert not (tmp_path / "out").exists() and not (tmp_path / ".out.campaign").exists()


def test_a_closure_whose_stop_precedes_its_start_is_refused(tmp_path, monkeypatch, capsys):
    write_inputs(tmp_path)
    (tmp_path / "closures.txt").write_text("# a closure\n\nSAT-C, Graz, 2026-12-15T06:40:50Z, 2026-12-15T06:40:30Z\n")
    monkeypatch.chdir(tmp_path)
    status, _, err = run(capsys, *campaign_args("out"))
    assert status == 2
    assert err == ("tracker: error: closures.txt:3: stop 2026-12-15T06:40:30.000Z does not follow start "
                           "2026-12-15T06:40:50.000Z\n")
    assert not (tmp_path / "out").exists() and not (tmp_path / ".out.campaign").exists()


def test_an_unknown_closure_target_and_priority_are_refused(tmp_path, monkeypatch, capsys):
    write_inputs(tmp_path)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "closures.txt").write_text("SAT-Z, Graz, 2026-12-15T06:40:30Z, 2026-12-15T06:40:50Z\n")
    status, _, err = run(capsys, *campaign_args("out"))
    assert status == 2 and err.startswith("tracker: error: closures.txt:1: target: no satellite 'SAT-Z'")
    write_inputs(tmp_path)
    (tmp_path / "priorities.txt").write_text("SAT-A, 0\n")
    status, _, err = run(capsys, *campaign_args("out"))
    assert status == 2 and err.startswith("tracker: error: priorities.txt:1: priority: must be a finite number > 0")


def test_an_unreachable_dask_address_is_one_line_and_no_folder(tmp_path):
    import socket

    write_inputs(tmp_path)
    with socket.socket() as s:  # a port where nothing listens
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    done = tracker(tmp_path, *campaign_args("out"), "--dask", f"tcp://127.0.0.1:{port}", timeout=120)
    assert done.returncode == 2, done.stderr
    assert len(done.stderr.splitlines()) == 1
    assert done.stderr.startswith(f"tracker: error: --dask tcp://127.0.0.1:{port}: no Dask scheduler answers there")
    assert not (tmp_path / "out").exists() and not (tmp_path / ".out.campaign").exists()


def test_an_output_folder_that_is_not_a_campaigns_is_refused(tmp_path, monkeypatch, capsys):
    write_inputs(tmp_path)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "notes.txt").write_text("mine")
    monkeypatch.chdir(tmp_path)
    status, _, err = run(capsys, *campaign_args("out"))
    assert status == 2
    assert err == "tracker: error: out: --out: exists and is not a campaign's output folder (no schedule.json); " \
                  "choose another folder or empty it\n"
    assert (tmp_path / "out" / "notes.txt").read_text() == "mine"


def test_another_campaigns_folders_are_only_replaced_with_overwrite(campaign, monkeypatch, capsys):
    folder, _, _ = campaign
    before = (folder / "out" / "schedule.json").read_bytes()
    monkeypatch.chdir(folder)
    status, _, err = run(capsys, *campaign_args("out", "0.3"))  # other inputs: another campaign
    assert status == 2
    assert err == ("tracker: error: out: --out holds the outputs of another campaign (other inputs): give another "
                   "--out, or --overwrite to replace it\n")
    status, _, err = run(capsys, *campaign_args("elsewhere", "0.3", "--plans", "plans"))
    assert status == 2 and err.startswith("tracker: error: plans: --plans holds plans that are not this campaign's")
    assert (folder / "out" / "schedule.json").read_bytes() == before
    assert not (folder / "elsewhere").exists() and not (folder / ".elsewhere.campaign").exists()
