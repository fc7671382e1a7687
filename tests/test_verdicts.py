"""The two verdicts (tracker.plan.verdicts) on cases computed by hand, the estimator's terms against a Monte Carlo
of straight-line fits, and what would make each hold against the forward model."""

from dataclasses import dataclass, replace
import math

import numpy as np
import pytest

from tracker.plan.acquisition import (
    AcquisitionSettings,
    max_element_set_age_days,
    max_ephemeris_sigma_m,
    region_semi_axes_rad,
)
from tracker.plan.scan import Ellipse
from tracker.plan.scanplan import AcquirePlan
from tracker.plan.verdicts import acquisition_verdict, tracking_terms, tracking_verdict
from tracker.sky.uncertainty import OrbitUncertaintyModel

SETTINGS = AcquisitionSettings()  # 10 urad, 20 Hz, a 1 s window (N = 20), 50 ms
BUDGET_RAD = 3.5449124284e-3


@dataclass
class Budget:
    """The pointing budget's fields the tracking verdict reads."""

    hexapod_actuator_rad: np.ndarray
    point_ahead_model_rad: np.ndarray
    angular_rate_rad_s: np.ndarray
    budget_rad: float = BUDGET_RAD

    def __len__(self):
        return len(self.hexapod_actuator_rad)


def test_the_estimator_and_latency_terms_against_a_monte_carlo_of_straight_line_fits(rng):
    n, period, latency, noise = 20, 0.05, 0.05, 10e-6
    t = np.arange(n) * period
    trials = 40_000
    offsets = rng.normal(0.0, noise, size=(trials, n))  # the truth is 0: what the fit returns is its error
    slope, intercept = np.polyfit(t, offsets.T, 1)
    newest, ahead = intercept + slope * t[-1], intercept + slope * (t[-1] + latency)
    terms = tracking_terms(Budget(np.zeros(1), np.zeros(1), np.ones(1)), SETTINGS)
    tolerance = 4 / math.sqrt(2 * trials)  # of a standard deviation's estimate
    assert terms["estimator"][0] == pytest.approx(np.std(newest), rel=tolerance)
    assert math.hypot(terms["estimator"][0], terms["latency"][0]) == pytest.approx(np.std(ahead), rel=tolerance)
    # by hand: sqrt((4N - 2) / (N (N + 1))) = sqrt(78 / 420); the extrapolation by 50 ms: 12 (0.475 + 0.05)^2 / (20 x
    # 399 x 0.0025) = 0.16579, plus 1/20
    assert terms["estimator"][0] == pytest.approx(10e-6 * math.sqrt(78 / 420), rel=1e-12)
    assert terms["latency"][0] == pytest.approx(10e-6 * math.sqrt(0.05 + 12 * 0.525 ** 2 / 19.95 - 78 / 420), rel=1e-9)


def test_a_tracking_verdict_by_hand_and_what_it_tolerates():
    budget = Budget(np.array([500e-6, 3500e-6, 1000e-6]), np.array([1e-6, 1e-6, 1e-6]), np.array([0.01, 0.02, 0.005]))
    v = tracking_verdict(budget, np.array([0, 10**9, 2 * 10**9]), SETTINGS, 0.15e-3)
    est, lat = v["terms"]["estimator_urad"], v["terms"]["latency_urad"]
    assert v["holds"] and v["max_total_urad"] == pytest.approx(3500 + 1 + est + lat)
    assert v["max_total_utc"] == "1970-01-01T00:00:01.000Z" and v["largest_term"] == "hexapod_actuator_urad"
    room = BUDGET_RAD * 1e6 - 3501  # what the worst sample leaves the camera's terms
    assert v["max_camera_noise_urad"] == pytest.approx(10 * room / (est + lat))
    assert v["max_actuator_tolerance_mm"] == pytest.approx(0.15 * (BUDGET_RAD * 1e6 - 1 - est - lat) / 3500)
    # time stamps: the margin over the angular rate, smallest at the worst sample here (0.02 rad/s)
    margins = BUDGET_RAD - np.array([501e-6, 3501e-6, 1001e-6]) - (est + lat) * 1e-6
    assert v["max_timing_error_s"] == pytest.approx(np.min(margins / [0.01, 0.02, 0.005]))
    # each tolerance, put back into the forward model, takes the worst sample exactly to the budget
    for changed in (replace(SETTINGS, camera_noise_rad=v["max_camera_noise_urad"] * 1e-6),
                    replace(SETTINGS, camera_latency_s=v["max_latency_s"])):
        total = sum(values for values in tracking_terms(budget, changed).values())
        assert total.max() == pytest.approx(BUDGET_RAD, rel=1e-9)
    scaled = replace(budget, hexapod_actuator_rad=budget.hexapod_actuator_rad * v["max_actuator_tolerance_mm"] / 0.15)
    assert sum(tracking_terms(scaled, SETTINGS).values()).max() == pytest.approx(BUDGET_RAD, rel=1e-9)
    # over the budget: the verdict says what would make it hold
    over = replace(budget, hexapod_actuator_rad=np.array([500e-6, 3600e-6, 1000e-6]))
    v = tracking_verdict(over, np.arange(3) * 10**9, SETTINGS, 0.15e-3)
    assert not v["holds"] and v["max_camera_noise_urad"] is None and v["max_latency_s"] is None
    assert "hexapod_actuator decides it" in v["verdict"] and "actuators of +-0.147 mm" in v["to_hold"]


def _plan(**changes):
    base = dict(settings=SETTINGS, entry_ns=0, region=Ellipse(6e-3, 3e-3, 0.0, 3.0), orbit_sigma_rad=(1.5e-3, 0.2e-3),
                earth_orientation_rad=1e-6, geometry_rad=1.2e-3, age_days=1.0, range_m=450e3, fits_open_loop=False,
                max_age_days=0.2, max_ephemeris_sigma_m=150.0)
    base.update(changes)
    return AcquirePlan(**base)


def test_the_inverted_age_and_ephemeris_sigma_by_hand():
    # along-track error on the sky axis "along", cross-track on "cross", 500 km away; nothing else
    projection = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]) / 500e3
    model = OrbitUncertaintyModel(along_track_m=470.0, along_track_m_per_day=2000.0, cross_track_m=130.0)
    settings = replace(SETTINGS, fov_rad=10e-3)
    # 3 sigma_T / 500 km <= 5 mrad: sigma_T <= 833.33 m = sqrt(470^2 + (2000 age)^2): age = 0.344072 days
    expected = math.sqrt((5e-3 * 500e3 / 3) ** 2 - 470.0 ** 2) / 2000.0
    assert expected == pytest.approx(0.344072, abs=1e-6)
    age = max_element_set_age_days(model, projection, 0.0, 0.0, settings)
    assert age == pytest.approx(expected, rel=1e-9)
    # the forward model at that age: the semi-major axis is half the field
    sigma = np.array([0.0, math.hypot(470.0, 2000.0 * age), 130.0])
    covariance = (projection * sigma ** 2) @ projection.T
    assert region_semi_axes_rad(covariance[None], np.zeros(1), np.zeros(1), 3.0)[0][0] == pytest.approx(5e-3)
    # an ephemeris: 3 s / 500 km <= 5 mrad
    assert max_ephemeris_sigma_m(projection, 0.0, 0.0, settings) == pytest.approx(833.333333, rel=1e-9)
    # the geometry takes its share first, the Earth orientation in quadrature
    assert max_ephemeris_sigma_m(projection, 1e-4, 2e-3, settings) == pytest.approx(
        math.sqrt((1e-3) ** 2 - 1e-8) * 500e3, rel=1e-9)
    assert max_element_set_age_days(model, projection, 0.0, 4.9e-3, settings) == 0.0  # the geometry uses it up
    assert max_element_set_age_days(model, projection / 1e6, 0.0, 0.0, settings, high_days=60.0) == 60.0


def test_acquisition_verdicts_in_words():
    held = acquisition_verdict(_plan(fits_open_loop=True, region=Ellipse(1.5e-3, 1e-3, 0.0, 3.0)))
    assert held["holds"] and held["how"] == "open loop" and "fits the 4 mrad field of view" in held["verdict"]
    missed = acquisition_verdict(_plan())
    assert not missed["holds"] and missed["to_hold"] == ("it would fit open loop with an element set at most 0.2 days "
                                                         "old or an ephemeris at 150 m 1 sigma")
    assert "the 3-sigma region 12.00 x 6.00 mrad (orbit 1 sigma 1500 x 200 urad at 450 km" in missed["verdict"]
    geometry = acquisition_verdict(_plan(max_age_days=0.0, max_ephemeris_sigma_m=0.0, geometry_rad=2.5e-3))
    assert "the platform geometry's worst case alone (2500 urad) is over half the field of view" in geometry["verdict"]
    reason = acquisition_verdict(_plan(reason="no scan is designed for a region of 300 x 8 mrad: wider than 200 mrad"))
    assert reason["verdict"].endswith("; no scan is designed for a region of 300 x 8 mrad: wider than 200 mrad")
