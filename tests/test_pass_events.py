"""Pass events: right for every pass (grazing ones, windows that start or end mid-pass) against brute-force
sampling of the exact route, and the same to the bit from any start before the rise, recordings included."""

import datetime as dt
import json
from pathlib import Path

import numpy as np
import pytest

from tracker.cli.config import load_config
from tracker.exceptions import PassError
from tracker.sky.earth import finals_earth_orientation
from tracker.sky.orbit import times, topocentric_enu_m
from tracker.sky.passes import SEARCH_STEP_S, TIME_TOLERANCE_S, find_passes, pass_events, search_elevation_deg
from tracker.sky.station import azimuth_elevation_deg
from tracker.timeutil import UNIX_EPOCH

from helpers import (
    SAMPLE_EPOCH,
    UTC,
    brute_force_passes,
    element_set,
    exact_elevation_deg,
    observation,
    run,
    sample_element_set,
)

FINALS = Path(__file__).parent / "data" / "finals2000A-2025-05-06.all"
DAY = dt.timedelta(days=1)
FINE_S = 0.01  # brute-force sampling about each event
BRUTE_S = FINE_S / 2 + TIME_TOLERANCE_S / 2  # brute force within FINE_S / 2, ours within the tolerance / 2


@pytest.fixture(scope="module")
def world():
    """The shipped sample over the shipped station, and its passes of the first day above the station's mask."""
    config = load_config()
    obs = observation(sample_element_set(), config.station)
    day = find_passes(obs, SAMPLE_EPOCH, SAMPLE_EPOCH + DAY, config.pointing, config.limits.beta_max_rad)
    return config, obs, day


def _find(world, start, end, mask=None):
    config, obs, _ = world
    return find_passes(obs, start, end, config.pointing, config.limits.beta_max_rad, mask)


def _s(when):
    return (when - SAMPLE_EPOCH).total_seconds()


def _assert_crossings_bracketed(obs, p, mask):
    """The exact elevation is at or below the mask 1 ms before the rise and after the set, above it just inside."""
    ms = 1e-3
    el = exact_elevation_deg(obs, SAMPLE_EPOCH, [_s(p.rise_utc) - ms, _s(p.set_utc) + ms, _s(p.culmination_utc)])
    assert el[0] <= mask and el[1] <= mask and el[2] > mask
    assert p.rise_utc <= p.culmination_utc <= p.set_utc and p.duration_s >= 0.0
    if p.duration_s > 2 * ms:
        inside = exact_elevation_deg(obs, SAMPLE_EPOCH, [_s(p.rise_utc) + ms, _s(p.set_utc) - ms])
        assert np.all(inside > mask)


# --- the search elevation is the exact route's -------------------------------------------------------------

def test_search_elevation_is_the_exact_routes_with_and_without_polar_motion():
    config = load_config()
    for epoch, earth in ((SAMPLE_EPOCH, None), (dt.datetime(2025, 6, 1, tzinfo=UTC), finals_earth_orientation(FINALS))):
        obs = observation(element_set(epoch=epoch, raan_deg=40.0), config.station, earth)
        offsets = np.arange(0.0, 86400.0, 97.0)
        exact = azimuth_elevation_deg(topocentric_enu_m(obs, epoch, offsets))[1]
        assert np.max(np.abs(search_elevation_deg(obs, epoch, offsets) - exact)) < 1e-9  # degrees
    # polar motion matters at this level: without it the elevations differ by ~0.1 arcsecond
    from tracker.sky.orbit import rough_elevation_deg

    assert np.max(np.abs(rough_elevation_deg(obs, epoch, offsets) - exact)) > 1e-6


def test_a_value_does_not_depend_on_the_batch_it_is_computed_in(world, rng):
    _, obs, _ = world
    anchors = np.array([1797206400, 1797212340, 1797212370], dtype=np.int64)  # 2026-12-14T00:00Z and later
    offsets = np.array([0.0, -12.3456789, 29.999])
    alone = [search_elevation_deg(obs, anchors[i:i + 1], offsets[i:i + 1])[0] for i in range(3)]
    others = rng.uniform(-3000.0, 3000.0, 40)
    batch = search_elevation_deg(obs, np.concatenate([anchors, np.full(40, anchors[0])]),
                                 np.concatenate([offsets, others]))[:3]
    assert np.array_equal(alone, batch)
    # and an instant named by a datetime or by POSIX seconds is the same Time, to the bit
    origin = UNIX_EPOCH + dt.timedelta(seconds=int(anchors[1]))
    a, b = times(obs.timescale, origin, offsets), times(obs.timescale, anchors[1], offsets)
    assert np.array_equal(a.whole, b.whole) and np.array_equal(a.tai_fraction, b.tai_fraction)
    assert np.array_equal(search_elevation_deg(obs, origin, offsets), search_elevation_deg(obs, anchors[1], offsets))


# --- every pass against brute force -----------------------------------------------------------------------

@pytest.mark.parametrize("mask", [-5.0, 45.0])
def test_passes_of_a_day_match_brute_force_at_other_masks(world, mask):
    _, obs, _ = world
    found = _find(world, SAMPLE_EPOCH, SAMPLE_EPOCH + DAY, mask)
    truth = [b for b in brute_force_passes(obs, SAMPLE_EPOCH, -1800.0, 86400.0 + 1800.0, mask, FINE_S)
             if b[2] > 0.0 and b[0] < 86400.0]
    assert len(found) == len(truth) >= 1
    for p, (rise, culm, set_, top) in zip(found, truth):
        assert _s(p.rise_utc) == pytest.approx(rise, abs=BRUTE_S)
        assert _s(p.set_utc) == pytest.approx(set_, abs=BRUTE_S)
        assert _s(p.culmination_utc) == pytest.approx(culm, abs=BRUTE_S)
        assert top - 1e-9 <= p.max_elevation_deg < top + 1e-4
        _assert_crossings_bracketed(obs, p, mask)


@pytest.fixture(scope="module")
def high_passes(world):
    """The two high passes of the day, with the exact elevation every 10 ms over 16 s about each culmination."""
    _, obs, day = world
    out = []
    for p in (p for p in day if p.max_elevation_deg > 80.0):
        fine = np.arange(_s(p.culmination_utc) - 8.0, _s(p.culmination_utc) + 8.0, FINE_S)
        out.append((p, fine, exact_elevation_deg(obs, SAMPLE_EPOCH, fine)))
    assert len(out) == 2  # 80.6 and 89.1 deg
    return out


@pytest.mark.parametrize("below_max_deg", [0.7, 0.3, 0.1, 0.01, 0.001])
def test_grazing_passes_match_brute_force(world, high_passes, below_max_deg):
    """A mask just under the maximum: the satellite is above it for 6 s down to 70 ms."""
    _, obs, _ = world
    for p, fine, el in high_passes:
        mask = p.max_elevation_deg - below_max_deg
        window = (p.culmination_utc - dt.timedelta(hours=1), p.culmination_utc + dt.timedelta(hours=1))
        found = _find(world, *window, mask)
        assert len(found) == 1
        g = found[0]
        up = np.flatnonzero(el > mask)
        assert len(up) >= 3 and np.all(np.diff(up) == 1)  # one stretch, resolved by the sampling
        rise, set_ = (fine[up[0] - 1] + fine[up[0]]) / 2, (fine[up[-1]] + fine[up[-1] + 1]) / 2
        assert _s(g.rise_utc) == pytest.approx(rise, abs=BRUTE_S)
        assert _s(g.set_utc) == pytest.approx(set_, abs=BRUTE_S)
        assert g.duration_s == pytest.approx(set_ - rise, abs=2 * BRUTE_S) and g.duration_s > 0.0
        assert g.culmination_utc == p.culmination_utc and g.max_elevation_deg == p.max_elevation_deg
        _assert_crossings_bracketed(obs, g, mask)
        # above ~50 deg the boresight is within the 40 deg tilt limit all along: trackable rise to set
        assert (g.trackable_start_utc, g.trackable_end_utc) == (g.rise_utc, g.set_utc)


def test_masks_within_a_microdegree_of_the_maximum_and_above_it(world, high_passes):
    _, obs, _ = world
    for p, _, _ in high_passes:
        window = (p.culmination_utc - dt.timedelta(hours=1), p.culmination_utc + dt.timedelta(hours=1))
        (g,) = _find(world, *window, p.max_elevation_deg - 1e-6)
        assert 0.0 <= g.duration_s < 0.02  # ~7 ms above the mask
        assert g.culmination_utc == p.culmination_utc
        _assert_crossings_bracketed(obs, g, p.max_elevation_deg - 1e-6)
        assert _find(world, *window, p.max_elevation_deg + 1e-6) == []


def test_the_issue_example_reported_the_set_before_the_rise(capsys):
    """The 89.1 deg pass with an 89 deg mask was listed with a negative duration, rise at the culmination."""
    code, out, _ = run(capsys, "passes", "--start", "2026-12-14T09:00:00Z", "--days", "0.1", "--min-elevation", "89",
                       "--json")
    (p,) = json.loads(out)["passes"]
    assert code == 0 and p["rise_utc"] < p["culmination_utc"] < p["set_utc"]
    assert 0.5 < p["duration_s"] == p["trackable_duration_s"] < 2.0


# --- windows that start or end mid-pass, and any start before the rise -------------------------------------

def test_a_pass_under_way_at_either_edge_of_the_window_keeps_its_true_rise_and_set(world):
    _, _, day = world
    assert len(day) == 2
    for p in day:
        for start in (p.rise_utc + dt.timedelta(seconds=1), p.culmination_utc, p.set_utc - dt.timedelta(seconds=1)):
            assert _find(world, start, start + dt.timedelta(hours=2))[0] == p  # starts mid-pass
            assert _find(world, start - dt.timedelta(hours=2), start)[-1] == p  # ends mid-pass
        inside = (p.rise_utc + dt.timedelta(seconds=10), p.set_utc - dt.timedelta(seconds=10))
        assert _find(world, *inside) == [p]
        assert _find(world, p.set_utc, p.set_utc + dt.timedelta(minutes=30)) == []


def test_a_pass_is_the_same_to_the_bit_for_any_start_before_its_rise(world):
    _, _, day = world
    rng = np.random.default_rng(5)
    for p in day:
        for _ in range(6):
            start = p.rise_utc - dt.timedelta(seconds=float(rng.uniform(0.001, 5 * 3600.0)))
            end = p.set_utc + dt.timedelta(seconds=float(rng.uniform(0.0, 86400.0)))
            found = _find(world, start, end)
            same = [q for q in found if abs((q.culmination_utc - p.culmination_utc).total_seconds()) < 60]
            assert same == [p]  # every field equal: times to the microsecond, floats to the bit


def test_the_recording_of_a_pass_is_byte_identical_for_any_start_before_its_rise(capsys, tmp_path):
    """Two starts about an hour apart, on and off the 30 s grid, both before the 01:39 rise: the same bytes.

    The recording holds the configuration (no start time in it) and the summary; so does --json, but
    for the output path."""
    documents, recordings = [], []
    for i, start in enumerate(("2026-12-14T00:00:00Z", "2026-12-14T00:59:47.250Z")):
        out_path = tmp_path / f"pass{i}.mcap"
        code, out, _ = run(capsys, "plan", "--start", start, "--out", str(out_path), "--json")
        assert code == 0
        doc = json.loads(out)
        assert doc["output"].pop("path") == str(out_path)
        assert doc["pass"]["rise_utc"].startswith("2026-12-14T01:39:08")
        documents.append(doc)
        recordings.append(out_path.read_bytes())
    assert documents[0] == documents[1]
    assert recordings[0] == recordings[1]
    assert b"00:59:47" not in recordings[1]


# --- the search itself, on elevations of known form ---------------------------------------------------------

def _events(elevation, start_s, end_s, mask):
    anchors, rise, culm, set_, top = pass_events(lambda a, o: elevation(np.asarray(a) + np.asarray(o)), start_s,
                                                 end_s, mask)
    return [(a + r, a + c, a + s, e) for a, r, c, s, e in zip(anchors, rise, culm, set_, top)]


def test_a_maximum_exactly_on_a_grid_instant():
    assert 600 % SEARCH_STEP_S == 0

    def parabola(t):
        return 50.0 - ((t - 600.0) / 100.0) ** 2

    (event,) = _events(parabola, 0.0, 3600.0, 10.0)  # rises before the window, as it is found in it
    half = 100.0 * np.sqrt(40.0)
    assert np.allclose(event, (600.0 - half, 600.0, 600.0 + half, 50.0), rtol=0, atol=TIME_TOLERANCE_S / 2)
    # grazing: 1e-8 deg below the top, 10 ms either side of it
    (event,) = _events(parabola, 0.0, 3600.0, 50.0 - 1e-8)
    assert np.allclose(event[:3], (599.99, 600.0, 600.01), rtol=0, atol=TIME_TOLERANCE_S / 2)


def test_a_pass_longer_than_the_margin_is_found_whole_from_inside_it():
    def wide(t):
        return 50.0 - ((t - 20000.0) / 1000.0) ** 2

    half = 1000.0 * np.sqrt(40.0)
    for window in ((19000.0, 19100.0), (0.0, 14000.0), (26000.0, 30000.0)):
        (event,) = _events(wide, *window, 10.0)
        assert np.allclose(event, (20000.0 - half, 20000.0, 20000.0 + half, 50.0), rtol=0, atol=TIME_TOLERANCE_S)


def test_two_maxima_in_one_stretch_above_the_mask_are_one_pass():
    def twin(t):  # maxima at 600 (40 deg) and 660 (41 deg); 22 deg between them, on the grid instant 630
        return np.maximum(40.0 - 0.02 * (t - 600.0) ** 2, 41.0 - 0.02 * (t - 660.0) ** 2)

    (event,) = _events(twin, 0.0, 3600.0, 10.0)
    assert np.allclose(event, (600.0 - np.sqrt(1500.0), 660.0, 660.0 + np.sqrt(1550.0), 41.0), rtol=0,
                       atol=TIME_TOLERANCE_S)
    # below the mask between them: two passes
    first, second = _events(twin, 0.0, 3600.0, 30.0)
    assert np.allclose(first, (600.0 - np.sqrt(500.0), 600.0, 600.0 + np.sqrt(500.0), 40.0), rtol=0,
                       atol=TIME_TOLERANCE_S)
    assert np.allclose(second, (660.0 - np.sqrt(550.0), 660.0, 660.0 + np.sqrt(550.0), 41.0), rtol=0,
                       atol=TIME_TOLERANCE_S)


def test_a_satellite_that_never_sets_is_an_error_not_a_pass():
    with pytest.raises(PassError, match="above the 10 deg mask all of the 1 day"):
        _events(lambda t: 40.0 + np.sin(t / 5000.0), 0.0, 3600.0, 10.0)
    assert _events(lambda t: 5.0 + np.sin(t / 5000.0), 0.0, 3600.0, 10.0) == []


def test_a_real_culmination_on_a_grid_instant(world):
    """Shift a synthetic satellite's epoch until its culmination falls on a grid instant (to the TLE's 0.9 ms)."""
    config, _, _ = world
    shift = 0.0
    for _ in range(4):
        elements = element_set(epoch=SAMPLE_EPOCH + dt.timedelta(seconds=shift), raan_deg=330.0)
        obs = observation(elements, config.station)
        found = find_passes(obs, SAMPLE_EPOCH, SAMPLE_EPOCH + dt.timedelta(hours=6), config.pointing,
                            config.limits.beta_max_rad)
        p = max(found, key=lambda q: q.max_elevation_deg)
        culm = (p.culmination_utc - UNIX_EPOCH).total_seconds()
        miss = round(culm / SEARCH_STEP_S) * SEARCH_STEP_S - culm
        if abs(miss) < 1e-3:
            break
        shift += miss
    assert abs(miss) < 1e-3
    (rise, culm, set_, top), = [b for b in brute_force_passes(obs, SAMPLE_EPOCH, _s(p.rise_utc) - 60.0,
                                                              _s(p.set_utc) + 60.0, config.station.elevation_mask_deg)]
    assert _s(p.rise_utc) == pytest.approx(rise, abs=BRUTE_S) and _s(p.set_utc) == pytest.approx(set_, abs=BRUTE_S)
    assert _s(p.culmination_utc) == pytest.approx(culm, abs=BRUTE_S) and top - 1e-9 <= p.max_elevation_deg
