"""Pass prediction against a brute-force sampled search, and the `tracker passes` command."""

import datetime as dt
import json

import numpy as np
import pytest

from tracker.cli.config import load_config
from tracker.shipped import shipped_file
from tracker.sky.orbit import sample_line_of_sight
from tracker.sky.passes import find_passes
from tracker.sky.pointing import pointing

from helpers import SAMPLE_EPOCH, brute_force_passes, observation, run, sample_element_set, tle_text


@pytest.fixture(scope="module")
def day_of_passes():
    config = load_config()
    obs = observation(sample_element_set(), config.station)
    end = SAMPLE_EPOCH + dt.timedelta(days=1)
    found = find_passes(obs, SAMPLE_EPOCH, end, config.pointing, config.limits.beta_max_rad)
    return config, obs, found


def test_pass_times_match_a_brute_force_search(day_of_passes):
    """Every pass of the day against sampling: every second, then the exact route every 10 ms about each
    crossing and maximum (tests/test_pass_events.py does other masks, grazing passes and odd windows)."""
    config, obs, found = day_of_passes
    truth = [b for b in brute_force_passes(obs, SAMPLE_EPOCH, -1800.0, 86400.0 + 1800.0,
                                           config.station.elevation_mask_deg, 0.01) if b[2] > 0.0 and b[0] < 86400.0]
    assert len(found) == len(truth) >= 2
    for p, (rise, culm, set_, top) in zip(found, truth):
        # the brute-force times are within 5 ms (half a sample), ours within half the 1 ms tolerance
        assert (p.rise_utc - SAMPLE_EPOCH).total_seconds() == pytest.approx(rise, abs=0.0055)
        assert (p.set_utc - SAMPLE_EPOCH).total_seconds() == pytest.approx(set_, abs=0.0055)
        assert (p.culmination_utc - SAMPLE_EPOCH).total_seconds() == pytest.approx(culm, abs=0.0055)
        assert top - 1e-9 <= p.max_elevation_deg <= top + 1e-4


def test_pass_number_describes_that_pass_alone(day_of_passes, monkeypatch):
    """``list_passes(number=k)`` (``tracker plan --pass k``) gives pass k of the whole list, and the count,
    describing (line of sight, tilt, window) only that one; past the last: None."""
    import tracker.sky.passes as passes
    from tracker.sky.schedule import list_passes

    config, obs, found = day_of_passes
    described = []
    describe = passes._describe
    monkeypatch.setattr(passes, "_describe", lambda *a, **k: described.append(a[3]) or describe(*a, **k))
    args = (obs, SAMPLE_EPOCH, 1.0, config.orbit, config.pointing, config.limits.beta_max_rad, True)
    for k in range(1, len(found) + 1):
        described.clear()
        assert list_passes(*args, number=k) == (len(found), found[k - 1])
        assert len(described) == 1
    assert list_passes(*args, number=len(found) + 1) == (len(found), None)
    assert list_passes(*args)[0] == found


def test_trackable_window_matches_sampled_tilt(day_of_passes):
    """The exact commanded tilt every 10 ms over 2 s about each edge, every second in between."""
    config, obs, found = day_of_passes
    trackable = [p for p in found if p.trackable]
    assert trackable, "the sample TLE has high passes over the shipped station"
    for p in trackable:
        start = (p.trackable_start_utc - SAMPLE_EPOCH).total_seconds()
        end = (p.trackable_end_utc - SAMPLE_EPOCH).total_seconds()
        around = np.arange(-100, 100) * 0.01
        edges = np.concatenate([start + around, end + around])
        between = np.arange(start + 1.0, end - 1.0, 1.0)
        ptg = pointing(sample_line_of_sight(obs, SAMPLE_EPOCH, np.concatenate([edges, between])), config.station,
                       config.pointing)
        inside = ptg.tilt_rad <= config.limits.beta_max_rad
        assert np.all(inside[len(edges):])
        first, last = edges[:200][inside[:200]], edges[200:][inside[200:400]]
        assert first[0] == pytest.approx(start, abs=0.011) and np.all(np.diff(first) < 0.011)
        assert last[-1] == pytest.approx(end, abs=0.011) and np.all(np.diff(last) < 0.011)
        # with an upright mount the tilt limit of 40 deg is an elevation of ~50 deg
        assert 49.9 < ptg.elevation_deg[inside].min() < 50.1


def test_first_sample_pass_is_the_documented_one(day_of_passes):
    first = day_of_passes[-1][0]
    assert first.rise_utc.strftime("%Y-%m-%dT%H:%M") == "2026-12-14T01:39"
    assert 80.0 < first.max_elevation_deg < 81.0
    assert 0.0 < first.sunlit_fraction <= 1.0
    assert first.station_sun_elevation_deg < -6.0  # twilight or darker
    assert abs(first.tle_age_days) < 0.1


def test_a_pass_closest_range_is_skyfields_range_at_culmination(day_of_passes):
    """``min_range_km`` against Skyfield's own topocentric route (EarthSatellite - wgs84.latlon, altaz) at the
    culmination: the same SGP4 state, another frame chain."""
    from skyfield.api import EarthSatellite, wgs84

    config, obs, found = day_of_passes
    element_set, station = sample_element_set(), config.station
    satellite = EarthSatellite(*element_set.tle, ts=obs.timescale)
    topos = wgs84.latlon(station.latitude_deg, station.longitude_deg, elevation_m=station.height_m)
    for p in found:
        _, _, distance = (satellite - topos).at(obs.timescale.from_datetime(p.culmination_utc)).altaz()
        assert p.min_range_km == pytest.approx(distance.km, abs=1e-3)
        assert p.record()["min_range_km"] == round(p.min_range_km, 3)
    # a 350 km orbit: overhead is its altitude less the station's 2.8 km; lower passes are further
    high = max(found, key=lambda p: p.max_elevation_deg)
    assert 340.0 < high.min_range_km < 360.0 and all(p.min_range_km >= high.min_range_km for p in found)




def test_passes_json_contract(capsys):
    code, out, _ = run(capsys, "passes", "--start", "2026-12-14T00:00:00Z", "--days", "0.5", "--json")
    assert code == 0
    doc = json.loads(out)
    assert len(doc["passes"]) >= 1
    for p in doc["passes"]:
        for key in ("satellite", "rise_utc", "culmination_utc", "set_utc", "max_elevation_deg", "trackable_start_utc",
                    "trackable_end_utc", "min_sun_separation_deg", "sunlit_fraction", "station_sun_elevation_deg",
                    "tle_age_days"):
            assert key in p
        assert p["rise_utc"].endswith("Z") and p["rise_utc"] < p["culmination_utc"] < p["set_utc"]
        dt.datetime.fromisoformat(p["rise_utc"].replace("Z", "+00:00"))
        if p["max_elevation_deg"] < 49.0:
            assert p["trackable_start_utc"] is None and p["trackable_end_utc"] is None


def test_min_elevation_and_station_override(capsys):
    _, out, _ = run(capsys, "passes", "--start", "2026-12-14T00:00:00Z", "--json", "--min-elevation", "30")
    high = json.loads(out)["passes"]
    _, out, _ = run(capsys, "passes", "--start", "2026-12-14T00:00:00Z", "--json")
    low = json.loads(out)["passes"]
    assert all(p["max_elevation_deg"] > 30 for p in high) and len(high) <= len(low)
    # a station at the south pole never sees a 51.6 deg orbit
    code, out, _ = run(capsys, "passes", "--start", "2026-12-14T00:00:00Z", "--station", "-89.9,0,0")
    assert code == 0 and "No pass in this window." in out


def test_all_satellites_of_a_file_by_default(capsys):
    code, out, _ = run(capsys, "passes", "--tle", str(shipped_file("data", "multi-satellite.tle")), "--start",
                       "2026-12-14T00:00:00Z", "--json")
    names = {p["satellite"] for p in json.loads(out)["passes"]}
    assert code == 0 and len(names) >= 2


@pytest.mark.parametrize("setup, args, message", [
    (lambda d: (d / "bad.tle").write_text(tle_text().replace(tle_text().splitlines()[1],
                                                                tle_text().splitlines()[1][:-1] + "0")),
     ["--tle", "{d}/bad.tle"], "bad.tle:2: TLE line 1 checksum is 0"),
    (lambda d: (d / "short.tle").write_text("\n".join(line[:50] for line in tle_text().splitlines())),
     ["--tle", "{d}/short.tle"], "short.tle:2: TLE line 1 has 50 characters, expected 69"),
    (lambda d: None, ["--satellite", "HUBBLE"], "no satellite 'HUBBLE'"),
    (lambda d: (d / "site.toml").write_text("[station]\nlatitude_deg = 31.0\nheight_m = 1.0\n"),
     ["--config", "{d}/site.toml"], "site.toml:1: station.longitude_deg: missing (required)"),
    (lambda d: (d / "site.toml").write_text("[station]\nlatitude_deg = 91.0\nlongitude_deg = 0.0\nheight_m = 1.0\n"),
     ["--config", "{d}/site.toml"], "site.toml:2: station.latitude_deg: must be within [-90, 90], got 91"),
    (lambda d: None, ["--station", "95,0,0"], "--station: latitude_deg: must be within [-90, 90], got 95"),
    (lambda d: None, ["--start", "2027-02-01T00:00:00Z"],
     "beyond the 14-day limit; get a fresh one, or pass --allow-stale"),
    (lambda d: None, ["--start", "yesterday"], "--start: not an ISO 8601 time"),
    (lambda d: None, ["--start", "2026-12-20T00:00:00Z", "--days", "10"], "is 16.0 days from the end of the window "
                                                                          "(2026-12-30T00:00:00Z)"),
])
def test_bad_input_paths(capsys, tmp_path, setup, args, message):
    setup(tmp_path)
    args = [a.replace("{d}", str(tmp_path)) for a in args]
    if "--start" not in args:
        args += ["--start", "2026-12-14T00:00:00Z"]
    code, out, err = run(capsys, "passes", *args)
    assert code == 2
    assert message in err
    assert err.startswith("tracker: error: ") and err.count("\n") == 1


def test_stale_allowed_with_flag(capsys):
    code, out, err = run(capsys, "passes", "--start", "2027-02-01T00:00:00Z", "--allow-stale", "--json")
    assert code == 0
    assert any("days from its pass culminating" in n for n in json.loads(out)["notes"])
