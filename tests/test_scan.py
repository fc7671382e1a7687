"""The acquisition scan (tracker.plan.scan): coverage and P(detect) against a Monte Carlo, the limits, the
blends at both ends, the pattern's orientation."""

from dataclasses import replace
import math

import numpy as np
import pytest

from tracker.plan.acquisition import AcquisitionSettings, ScanPattern
from tracker.plan.scan import (
    MAX_SCAN_S,
    Ellipse,
    ScanLimits,
    coverage_of,
    design_scan,
    scan_offsets,
    shortest_scan_s,
)

SETTINGS = AcquisitionSettings()
LIMITS = ScanLimits(speed_rad_s=0.1, acceleration_rad_s2=0.5, turn_rate_rad_s=2 * math.pi * 50 / 20)
# long along-track (a TLE a few days old), round (the platform geometry dominates), thin (one line suffices)
REGIONS = {"long": Ellipse(20e-3, 3e-3, math.radians(-3.0), 3.0), "round": Ellipse(5e-3, 4.5e-3, 0.4, 3.0),
           "thin": Ellipse(9e-3, 0.8e-3, 0.0, 3.0)}


def _first_seen(points, frames, radius):
    """For each point ``(P, 2)`` the index of the first frame ``(K, 2)`` within ``radius`` (K when none), by brute
    force over every pair: the independent route to the grid's stencils."""
    first = np.full(len(points), len(frames))
    for lo in range(0, len(frames), 50):
        d2 = np.sum((points[:, None, :] - frames[None, lo:lo + 50, :]) ** 2, axis=2)
        hit = d2 <= radius ** 2
        any_hit = hit.any(axis=1) & (first == len(frames))
        first[any_hit] = lo + np.argmax(hit[any_hit], axis=1)
    return first


@pytest.mark.parametrize("pattern", list(ScanPattern))
@pytest.mark.parametrize("name", list(REGIONS))
def test_coverage_and_p_detect_against_a_monte_carlo(rng, pattern, name):
    ellipse = REGIONS[name]
    settings = replace(SETTINGS, pattern=pattern)
    scan = design_scan(ellipse, settings, LIMITS)
    t = scan.frame_times()
    frames = scan.offsets(t)
    coverage = scan.coverage()
    assert coverage.coverage[-1] == 1.0 and coverage.p_detect[-1] > 1 - math.exp(-4.5)  # the whole 3-sigma ellipse
    rotation = ellipse.rotation
    # P(detect): the target drawn from the Gaussian whose 3-sigma ellipse is the region
    count = 20_000
    sigma = np.array([ellipse.semi_major_rad, ellipse.semi_minor_rad]) / ellipse.k_sigma
    targets = (rng.normal(size=(count, 2)) * sigma) @ rotation.T
    seen = _first_seen(targets, frames, settings.fov_rad / 2)
    # coverage: points uniform over the ellipse
    radius, angle = np.sqrt(rng.uniform(size=count)), rng.uniform(0, 2 * np.pi, count)
    inside = (np.stack([radius * np.cos(angle), radius * np.sin(angle)], 1)
              * [ellipse.semi_major_rad, ellipse.semi_minor_rad]) @ rotation.T
    covered = _first_seen(inside, frames, settings.fov_rad / 2)
    for k in np.unique(np.linspace(0, len(t) - 1, 12).astype(int)):
        p_mc, c_mc = np.mean(seen <= k), np.mean(covered <= k)
        # 4 sigma of the Monte Carlo, plus the grid's cells at the footprints' edges
        assert abs(coverage.p_detect[k] - p_mc) < 4 * math.sqrt(p_mc * (1 - p_mc) / count) + 0.01, (k, p_mc)
        assert abs(coverage.coverage[k] - c_mc) < 4 * math.sqrt(c_mc * (1 - c_mc) / count) + 0.01, (k, c_mc)
    assert coverage.cell_rad <= settings.fov_rad / 2 / 5


def test_the_spiral_searches_the_likely_places_first_and_the_raster_sweeps():
    region = Ellipse(12e-3, 8e-3, 0.2, 3.0)
    spiral = design_scan(region, SETTINGS, LIMITS).coverage()
    raster = design_scan(region, replace(SETTINGS, pattern=ScanPattern.RASTER), LIMITS).coverage()
    assert spiral.time_to(0.5) < 0.5 * raster.time_to(0.5)
    assert spiral.time_to(0.99) is not None and raster.time_to(0.99) is not None


@pytest.mark.parametrize("pattern", list(ScanPattern))
@pytest.mark.parametrize("name", list(REGIONS))
def test_within_its_limits_and_blended_at_both_ends(pattern, name):
    settings = replace(SETTINGS, pattern=pattern)
    scan = design_scan(REGIONS[name], settings, LIMITS)
    h = 1e-4
    t = np.arange(0.0, scan.duration_s + h / 2, h)
    o = scan.offsets(t)
    v = np.diff(o, axis=0) / h
    a = np.diff(v, axis=0) / h
    speed, accel = np.linalg.norm(v, axis=1), np.linalg.norm(a, axis=1)
    dwell = settings.frame_spacing_rad * settings.camera_rate_hz
    assert speed.max() <= min(LIMITS.speed_rad_s, dwell) * 1.001
    # the acceleration within its limit (away from the knots, where a finite difference of a C1 law spikes)
    assert np.percentile(accel, 99.5) <= LIMITS.acceleration_rad_s2 * 1.01
    # consecutive frames at most one frame spacing apart: their footprints leave no gap along the path
    frames = scan.offsets(scan.frame_times())
    assert np.max(np.linalg.norm(np.diff(frames, axis=0), axis=1)) <= settings.frame_spacing_rad * 1.001
    # C2 with the track at both ends: offset, rate and acceleration start and end at 0 (offset ~ t^3)
    for edge in (0.0, scan.duration_s):
        for dt in (1e-3, 1e-2):
            near = scan.offsets(np.array([edge + dt if edge == 0 else edge - dt]))[0]
            bound = 10.0 * LIMITS.acceleration_rad_s2 / max(scan.blend_s, scan.duration_s - scan.pattern_s) * dt ** 3
            assert np.linalg.norm(near) <= bound, (edge, dt)
    assert np.all(scan.offsets(np.array([-1.0, 0.0, scan.duration_s, scan.duration_s + 1])) == 0.0)
    assert np.allclose(scan_offsets(t[::97], REGIONS[name], settings, LIMITS), o[::97], rtol=0, atol=1e-15)


def test_the_pattern_lies_along_the_ellipse_and_heading_rate_is_held():
    ellipse = REGIONS["long"]
    scan = design_scan(ellipse, SETTINGS, LIMITS)
    o = scan.offsets(np.linspace(0, scan.pattern_s, 4001))
    principal = o @ ellipse.rotation  # sky -> principal
    assert np.ptp(principal[:, 0]) > 3 * np.ptp(principal[:, 1])
    assert np.ptp(principal[:, 0]) <= 2 * (ellipse.semi_major_rad + 2 * SETTINGS.line_spacing_rad)
    # a slower heading rate slows the turns
    slow = design_scan(ellipse, SETTINGS, replace(LIMITS, turn_rate_rad_s=2 * math.pi * 5 / 20))
    assert slow.duration_s > 1.2 * scan.duration_s
    h = 1e-3
    t = np.arange(0.0, slow.pattern_s, h)
    v = np.gradient(slow.offsets(t), h, axis=0)
    heading = np.unwrap(np.arctan2(v[:, 1], v[:, 0]))
    moving = np.linalg.norm(v, axis=1)[1:] > 1e-3  # not at a stop (where the heading may turn at rest)
    assert np.percentile(np.abs(np.diff(heading) / h)[moving], 99) <= 2 * math.pi * 5 / 20 * 1.05


def test_slower_limits_make_the_same_path_longer():
    scan = design_scan(REGIONS["round"], SETTINGS, LIMITS)
    slower = design_scan(REGIONS["round"], SETTINGS, LIMITS.slower(0.5))
    assert slower.path_length_rad == pytest.approx(scan.path_length_rad)
    assert slower.duration_s > 1.5 * scan.duration_s


def test_an_ellipse_from_a_covariance_by_hand():
    # 1 sigma 2 mrad and 1 mrad, the major axis 30 deg from along-track; 3 sigma, widened by 0.5 mrad
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    rotation = np.array([[c, -s], [s, c]])
    covariance = rotation @ np.diag([4e-6, 1e-6]) @ rotation.T
    e = Ellipse.from_covariance(covariance, 3.0, 0.5e-3)
    assert e.semi_major_rad == pytest.approx(6.5e-3) and e.semi_minor_rad == pytest.approx(3.5e-3)
    assert math.degrees(e.orientation_rad) == pytest.approx(30.0)
    assert e.record()["region_mrad"] == pytest.approx([13.0, 7.0])


def test_a_region_no_scan_covers_in_time_gets_none():
    huge, slow = Ellipse(0.09, 0.05, 0.0, 3.0), LIMITS.slower(0.04)
    assert shortest_scan_s(huge, SETTINGS, slow) > MAX_SCAN_S
    assert design_scan(huge, SETTINGS, slow) is None
    assert design_scan(Ellipse(0.2, 1e-3, 0.0, 3.0), SETTINGS, LIMITS) is None  # wider than the tangent plane


def test_coverage_of_frames_that_never_move():
    e = Ellipse(4e-3, 1e-3, 0.0, 3.0)
    c = coverage_of(e, np.arange(5) / 20.0, np.zeros((5, 2)), 4e-3)
    # the ellipse's area within the 2 mrad circle, by a 1-D quadrature over x
    x = np.linspace(-2e-3, 2e-3, 40001)
    height = np.minimum(1e-3 * np.sqrt(np.clip(1 - (x / 4e-3) ** 2, 0, 1)), np.sqrt(np.clip(4e-6 - x ** 2, 0, None)))
    expected = np.trapezoid(2 * height, x) / (math.pi * 4e-3 * 1e-3)
    assert np.allclose(c.coverage, c.coverage[0]) and c.coverage[0] == pytest.approx(expected, abs=0.01)
    # P(detect) of the Gaussian (sigma 4/3 and 1/3 mrad) within the circle
    sx, sy = 4e-3 / 3, 1e-3 / 3
    from math import erf

    inner = np.array([erf(math.sqrt(max(4e-6 - v * v, 0.0)) / (sy * math.sqrt(2))) for v in x])
    p = np.trapezoid(np.exp(-0.5 * (x / sx) ** 2) / (sx * math.sqrt(2 * math.pi)) * inner, x)
    assert c.p_detect[0] == pytest.approx(p, abs=0.005)
