"""The closed loop's estimator (tracker.plan.correction) against an independent route: the truth of a time bias and a
cross-track offset evaluated by Skyfield at every instant (tracker.sky.truth.BiasedTarget), never the model's own
interpolation; the filter fed offsets of that truth; the lag against a simulated first-order actuator."""

import datetime as dt

import numpy as np
import pytest

from tests.helpers import observation, sample_element_set
from tracker.plan.correction import BiasFilter, PredictedSky, biased_directions, lag_from_tracking, sky_offset_of
from tracker.sky.orbit import Observation, sample_line_of_sight
from tracker.sky.pointing import pointing, refract_direction
from tracker.sky.truth import BiasedTarget
from tracker.timeutil import utc_ns

UTC = dt.timezone.utc
ORIGIN = dt.datetime(2026, 12, 14, 1, 40, 0, tzinfo=UTC)
CULMINATION_S = 121.0  # the shipped sample's first pass culminates 01:42:01 UTC
BIAS_S, CROSS_M = 0.5, 300.0


@pytest.fixture(scope="module")
def config():
    from tracker.cli.config import load_config

    return load_config(None)


@pytest.fixture(scope="module")
def predicted(config):
    return observation(sample_element_set(), config.station)


@pytest.fixture(scope="module")
def sky(predicted, config):
    first = utc_ns(ORIGIN) + 60 * 10**9
    return PredictedSky.of(predicted, ORIGIN, first, first + 120 * 10**9, config.pointing, step_s=1.0)


def _exact(predicted, config, offset_s):
    """The truth at ``offset_s`` from ORIGIN by Skyfield at each instant: ``(receive, commanded)``, refracted."""
    truth = Observation(BiasedTarget(predicted.target, BIAS_S, CROSS_M), predicted.station, predicted.earth,
                        predicted.ephemeris)
    g = sample_line_of_sight(truth, ORIGIN, np.asarray(offset_s, dtype=float))
    weather = truth.station.refraction_weather()
    return refract_direction(g.receive_enu, weather), pointing(g, truth.station, config.pointing).commanded_enu


def _angle(a, b):
    return np.arccos(np.clip(np.sum(a * b, axis=1), -1.0, 1.0))


def test_the_model_of_the_truth_is_skyfields_biased_target(predicted, config, sky):
    t = CULMINATION_S + np.linspace(-50.0, 50.0, 11)
    receive, commanded = biased_directions(sky, t, BIAS_S, CROSS_M)
    exact_receive, exact_commanded = _exact(predicted, config, t)
    assert _angle(receive, exact_receive).max() < 0.2e-6  # of 9 mrad the bias moves it
    assert _angle(commanded, exact_commanded).max() < 0.2e-6
    unbiased, _ = biased_directions(sky, t, 0.0, 0.0)
    assert _angle(unbiased, exact_receive).min() > 5e-3  # the bias is a real one


def test_the_filter_finds_the_time_bias_and_the_cross_track_offset(predicted, config, sky):
    rng = np.random.default_rng(7)
    t = CULMINATION_S - 40.0 + np.arange(120) * 0.05  # 6 s of a 20 Hz camera
    exact_receive, _ = _exact(predicted, config, t)
    noise_rad = 10e-6
    z = sky_offset_of(sky, t, exact_receive) + rng.normal(0.0, noise_rad, (len(t), 2))
    f = BiasFilter(sky, (0.12, 500.0), t[0])
    first = f.update(t[0], z[0], noise_rad)
    assert first.used and abs(f.estimate.time_bias_s - BIAS_S) < 5e-3  # one offset, 9 mrad from the prior
    for ti, zi in zip(t[1:], z[1:]):
        assert f.update(ti, zi, noise_rad).used
    e = f.estimate
    sigma = e.sigma
    assert abs(e.time_bias_s - BIAS_S) < max(3 * sigma[0], 1e-4) and sigma[0] < 1e-3
    assert abs(e.cross_track_m - CROSS_M) < max(3 * sigma[2], 2.0) and sigma[2] < 10.0
    assert e.updates == len(t)


def test_an_offset_beyond_the_gate_is_rejected_and_changes_nothing(predicted, config, sky):
    t = CULMINATION_S + np.arange(20) * 0.05
    exact_receive, _ = _exact(predicted, config, t)
    z = sky_offset_of(sky, t, exact_receive)
    f = BiasFilter(sky, (0.12, 500.0), t[0])
    for ti, zi in zip(t[:-1], z[:-1]):
        f.update(ti, zi, 10e-6)
    before = f.estimate
    wild = f.update(t[-1], z[-1] + np.array([2e-3, 0.0]), 10e-6)  # 2 mrad off: not the target
    assert not wild.used and wild.chi2 > 1e3
    assert f.estimate is before
    earlier = f.update(t[0], z[0], 10e-6)  # out of order: never used
    assert not earlier.used and f.estimate is before


def test_the_first_offset_may_come_before_the_filters_origin(predicted, config, sky):
    """A camera may see the target on the approach, before the first tracked sample the filter starts at: before any
    offset the prior holds at any instant."""
    t = CULMINATION_S - 30.0
    exact_receive, _ = _exact(predicted, config, [t])
    f = BiasFilter(sky, (0.12, 500.0), t + 5.0)
    assert f.update(t, sky_offset_of(sky, [t], exact_receive)[0], 10e-6).used
    assert f.estimate.offset_s == t and abs(f.estimate.time_bias_s - BIAS_S) < 5e-3


def test_the_lag_of_a_first_order_actuator():
    tau_s, h = 0.02, 1e-4
    time_s = np.arange(0.0, 2.0, h)
    commanded = 5.0 * np.sin(2.0 * np.pi * 0.3 * time_s)[:, None] * np.linspace(1.0, 2.0, 6)[None]
    velocity = np.gradient(commanded, h, axis=0)
    actual = np.empty_like(commanded)
    actual[0] = commanded[0]
    for k in range(1, len(time_s)):  # the controller simulator's lag, integrated exactly over each step
        actual[k] = commanded[k] + (actual[k - 1] - commanded[k]) * np.exp(-h / tau_s)
    rows = slice(5000, None, 500)  # after the transient, STATUS-like samples
    lag, used = lag_from_tracking(commanded[rows] - actual[rows], velocity[rows])
    assert used > 0 and lag == pytest.approx(tau_s, rel=0.03)
