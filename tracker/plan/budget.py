"""The pointing budget per trajectory sample: every term of the open-loop pointing error beside eq. (23).

Six terms, each an angle of the commanded boresight away from where the beam should go (radians
inside, microradians in the recording and the summary):

==========================  =================================================================================
``hexapod_actuator``        worst boresight error with every leg anywhere within +-the actuator tolerance
                            (the plan's ``pointing_error_rad``;
                            :func:`~tracker.hexapod.boresight.actuator_pointing_error_rad`)
``hexapod_geometry``        worst boresight error with every geometric parameter of ``[error_budget]`` (R_B, R_p,
                            the six theta_i and the six eta_i) anywhere within its tolerance, actuators exact:
                            the geometry part of :func:`~tracker.hexapod.boresight.pointing_generators` (the
                            platform-centre tolerance ``position_mm`` moves the boresight, it does not turn it);
                            with a calibration (``[calibration.posterior]``), the k-sigma boresight error of its
                            posterior covariance instead (:func:`calibrated_geometry_error_rad`)
``orbit``                   1 sigma of the direction to the satellite from the orbit-prediction error, the major
                            semi-axis of its ellipse across the line of sight
                            (:func:`~tracker.sky.uncertainty.line_of_sight_uncertainty`), at the element set's age
``earth_orientation``       1 sigma from UT1 and the pole as the finals file knows them at the sample
                            (:func:`~tracker.sky.uncertainty.earth_orientation_uncertainty`)
``refraction``              1 sigma of the refraction model and of the weather it is given
                            (:func:`~tracker.sky.pointing.refraction_uncertainty_rad`)
``point_ahead_model``       ``|eq. (1) - exact|``: how far the paper's ``2 v_perp / c`` is from the light-time
                            point-ahead between the received and the transmitted directions (tracker commands the
                            exact one; this is the error of a controller that applies eq. (1))
==========================  =================================================================================

``total_worst`` is their sum (a bound when the statistical terms are read at 1 sigma),
``total_rss`` the root of the sum of squares; ``within_budget`` is ``total_worst <= budget`` with the
budget of eq. (23) (``sqrt(pi) tan(gamma / 2)``: the beam's half-width, in the paper's reading). The
hexapod terms are worst cases over their tolerance boxes, not statistics: adding them linearly to 1-sigma
terms is the conservative reading an operator wants for a go / no-go.
"""

from dataclasses import dataclass, fields
from functools import cached_property
import math

import numpy as np

from tracker.hexapod.boresight import geometry_generators
from tracker.hexapod.limits import windows
from tracker.timeutil import iso_ns

TABLE_1_SOURCE = "the [error_budget] tolerances (Table 1 by default): uncalibrated, a worst case over their box"
TERMS = ("hexapod_actuator", "hexapod_geometry", "orbit", "earth_orientation", "refraction", "point_ahead_model")
ARCSEC_RAD = math.pi / 180.0 / 3600.0


@dataclass(frozen=True)
class PointingBudget:
    """The budget terms per trajectory sample, radians, each ``(N,)``, and what they were made of."""

    hexapod_actuator_rad: np.ndarray
    hexapod_geometry_rad: np.ndarray
    orbit_rad: np.ndarray
    earth_orientation_rad: np.ndarray
    refraction_rad: np.ndarray
    point_ahead_model_rad: np.ndarray
    orbit_sigma_rtn_m: np.ndarray  # (N, 3) 1-sigma radial, along-track, cross-track
    element_set_age_days: np.ndarray  # (N,)
    ut1_sigma_s: np.ndarray  # (N,)
    earth_orientation_ut1_rad: np.ndarray  # (N,) the UT1 part of earth_orientation
    angular_rate_rad_s: np.ndarray  # (N,) how fast the line of sight moves on the sky (the tracking verdict's latency)
    budget_rad: float  # eq. (23)
    orbit_source: str  # where the orbit term's model came from
    earth_orientation_status: str  # measured / predicted / extrapolated / unknown: the worst over the samples
    hexapod_geometry_source: str = TABLE_1_SOURCE  # the [error_budget]'s tolerances, or a calibration's posterior

    def terms(self):
        """Return ``{term: (N,) rad}`` in the order of :data:`TERMS`."""
        return {name: getattr(self, f"{name}_rad") for name in TERMS}

    @cached_property
    def total_worst_rad(self):
        """(N,) rad: the terms' sum. Added term by term into one array, in the order of :data:`TERMS`: the doubles
        of ``np.sum(np.stack(terms), axis=0)`` (which adds the rows in that order), with no (6, N) stack
        (28 MB at 1 kHz). Computed once: the summary and the recording both read it."""
        terms = list(self.terms().values())
        total = terms[0] + terms[1]
        for values in terms[2:]:
            total += values
        return total

    @cached_property
    def total_rss_rad(self):
        """(N,) rad: the root of the terms' sum of squares, summed term by term as :attr:`total_worst_rad`; inf
        where it overflows or a term is NaN."""
        terms = list(self.terms().values())
        with np.errstate(over="ignore", invalid="ignore"):
            total = terms[0] ** 2
            for values in terms[1:]:
                total += values**2
            np.sqrt(total, out=total)
        total[np.isnan(total)] = np.inf
        return total

    @property
    def within_budget(self):
        return self.total_worst_rad <= self.budget_rad

    def __len__(self):
        return len(self.orbit_rad)


def median(values):
    """Return ``np.median`` of the values (flattened), without its import of ``numpy.ma`` (~40 ms of a plan): the
    middle value of the partitioned values, or the mean of the two middle ones, as np.median computes them;
    NaN when a value is NaN or there is none."""
    values = np.asarray(values, dtype=float).ravel()
    n = len(values)
    if n == 0 or np.isnan(values).any():
        return np.float64(np.nan)
    half = n // 2
    if n % 2:
        return np.partition(values, half)[half]
    return np.mean(np.partition(values, [half - 1, half])[half - 1:half + 1])


def concatenate(parts, budget_rad, orbit_source, earth_orientation_status, hexapod_geometry_source=None):
    """Return one :class:`PointingBudget` of per-chunk ``{field: array}`` dicts, in order (a single dict's
    arrays are taken as they are, not copied)."""
    names = [f.name for f in fields(PointingBudget) if f.name not in ("budget_rad", "orbit_source",
                                                                         "earth_orientation_status",
                                                                         "hexapod_geometry_source")]
    arrays = {name: (np.asarray(parts[0][name]) if len(parts) == 1 else np.concatenate([p[name] for p in parts]))
              for name in names}
    return PointingBudget(budget_rad=float(budget_rad), orbit_source=orbit_source,
                          earth_orientation_status=earth_orientation_status,
                          hexapod_geometry_source=hexapod_geometry_source or TABLE_1_SOURCE, **arrays)


def calibrated_covariance(calibration, station):
    """Return ``(covariance (47, 47) or None, source)``: a calibration's posterior for the geometry term.

    The first 47 parameters of :data:`~tracker.hexapod.identification.PARAMETERS` (SI), the mount's rotation
    turned from ENU into the base axes of the (calibrated) station; None and the Table-1 phrase without one.
    """
    posterior = calibration.posterior
    if posterior is None or not posterior.calibrated:
        return None, TABLE_1_SOURCE
    from tracker.hexapod.identification import MOUNT_SLICE

    t = np.eye(47)
    t[MOUNT_SLICE, MOUNT_SLICE] = station.base_from_enu()
    covariance = t @ posterior.covariance_si()[:47, :47] @ t.T
    return covariance, (f"{calibration.budget_sigma:g} sigma of {posterior.describe()}: the boresight error of the "
                        "identified joints, leg offsets, mount and boresight")


def calibrated_geometry_error_rad(position_m, rotation, geometry, covariance, sigma_factor):
    """Return the k-sigma boresight error ``(N,)`` of a calibration's posterior at poses ``(N, 3)``, ``(N, 3, 3)``, rad.

    :func:`~tracker.hexapod.identification.boresight_error_rows` (the boresight's turn per parameter, legs held
    at the commanded lengths) and :func:`~tracker.hexapod.identification.worst_error_of_covariance_rad`: the
    farthest the boresight goes over the parameter errors within k sigma. Infinite at a singular pose.
    """
    from tracker.hexapod.identification import boresight_error_rows, worst_error_of_covariance_rad

    with np.errstate(all="ignore"):
        error = worst_error_of_covariance_rad(boresight_error_rows(position_m, rotation, geometry), covariance,
                                              sigma_factor)
    return np.where(np.isfinite(error), error, np.inf)


def max_norm_over_box_sorted(generators):
    """Return ``max |sum_j s_j g_j|`` over ``s in [-1, 1]^k`` for planar generators ``(N, 2, k)``, exactly.

    The box's image is a zonotope; with the generators turned into one half-plane and sorted by angle,
    its vertices are ``2 (g_1 + ... + g_m) - (g_1 + ... + g_k)``, ``m = 0..k`` (and their negatives), so
    ``k + 1`` candidates after an ``O(k log k)`` sort. The same number as
    :func:`~tracker.hexapod.boresight.max_norm_over_box` (tests/test_budget.py), ~12x faster for the 14
    geometry generators (``benchmarks/bench_budget.py``).
    """
    g = np.asarray(generators, dtype=float)
    flip = (g[:, 1, :] < 0.0) | ((g[:, 1, :] == 0.0) & (g[:, 0, :] < 0.0))
    g = np.where(flip[:, None, :], -g, g)
    order = np.argsort(np.arctan2(g[:, 1, :], g[:, 0, :]), axis=1)
    g = np.take_along_axis(g, order[:, None, :], axis=2)
    prefix = np.concatenate([np.zeros(g.shape[:2] + (1,)), np.cumsum(g, axis=2)], axis=2)
    vertices = 2.0 * prefix - prefix[:, :, -1:]
    return np.max(np.hypot(vertices[:, 0], vertices[:, 1]), axis=1)


def hexapod_geometry_error_rad(sensitivity, across, budget):
    """Return the worst boresight error ``(N,)`` of the ``[error_budget]`` geometric errors alone, rad.

    The farthest point of the box of the 14 geometry generators (:func:`~tracker.hexapod.boresight.geometry_generators`,
    :func:`max_norm_over_box_sorted`), actuators exact. Infinite at a singular pose.
    """
    with np.errstate(all="ignore"):
        error = max_norm_over_box_sorted(geometry_generators(sensitivity, across, budget))
    return np.where(np.isfinite(error), error, np.inf)


def sky_terms(line_of_sight, pointing_, station, pointing_settings, orbit_model, epoch_offset_days, earth,
              sample_mjd):
    """Return the sky side's terms of one chunk as ``{PointingBudget field: array}``.

    ``line_of_sight`` (:class:`~tracker.sky.orbit.LineOfSight`) and ``pointing_`` of the commanded
    samples; ``orbit_model`` an :class:`~tracker.sky.uncertainty.OrbitUncertaintyModel`, or an
    ephemeris's own covariance (:class:`~tracker.sky.ephemeris.EphemerisCovariance`: its RTN position
    covariance at each sample's age, projected the same way);
    ``epoch_offset_days`` the element set's age at offset 0; ``earth`` the
    :class:`~tracker.sky.earth.EarthOrientation`; ``sample_mjd`` (N,) UTC MJDs of the samples.

    Frames: the ENU axes of the station at each instant serve as the inertial axes of that instant
    (an orthonormal basis; the RTN frame and the projection do not depend on which one), with the
    satellite's inertial velocity ``v_rel + omega x r_station``.
    """
    from tracker.plan.acquisition import line_of_sight_rate
    from tracker.sky.pointing import refraction_uncertainty_rad
    from tracker.sky.uncertainty import (
        earth_orientation_uncertainty,
        line_of_sight_uncertainty,
        rtn_covariance_to_inertial,
        sigma_rtn_m,
    )

    g, p = line_of_sight, pointing_
    sat_enu, sat_velocity, station_enu, station_itrs = inertial_state(g, station)
    age = epoch_offset_days + g.offset_s / 86400.0
    if hasattr(orbit_model, "covariance_rtn_m2"):  # an ephemeris's covariance
        covariance = orbit_model.covariance_rtn_m2(age)
        sigma = np.sqrt(np.maximum(np.diagonal(covariance, axis1=1, axis2=2), 0.0))
        orbit = line_of_sight_uncertainty(sat_enu, None, station_enu, covariance_m2=rtn_covariance_to_inertial(
            covariance, sat_enu, sat_velocity))
    else:
        sigma = sigma_rtn_m(orbit_model, age)
        orbit = line_of_sight_uncertainty(sat_enu, sat_velocity, station_enu, sigma)
    ut1_sigma = earth.table.ut1_sigma_s(sample_mjd)
    pole_sigma = earth.table.polar_motion_sigma_arcsec(sample_mjd) * ARCSEC_RAD
    ut1_rad, _, eop_rad = earth_orientation_uncertainty(ut1_sigma, pole_sigma, g.satellite_itrs_m, station_itrs)
    refraction = refraction_uncertainty_rad(p.elevation_refracted_deg, station.refraction_weather(),
                                            station.weather is not None, pointing_settings.refraction)
    return {
        "orbit_rad": orbit.major_rad, "orbit_sigma_rtn_m": sigma, "element_set_age_days": age,
        "earth_orientation_rad": eop_rad, "earth_orientation_ut1_rad": ut1_rad, "ut1_sigma_s": ut1_sigma,
        "refraction_rad": refraction,
        "point_ahead_model_rad": np.abs(p.point_ahead_rad - p.point_ahead_exact_rad),
        "angular_rate_rad_s": np.linalg.norm(line_of_sight_rate(g.position_enu_m, g.velocity_enu_m_s), axis=1),
    }


def inertial_state(line_of_sight, station):
    """Return ``(sat_enu, sat_velocity, station_enu, station_itrs)``: the satellite's geocentric position and
    inertial velocity and the station's geocentric position, on the station's ENU axes at each instant (taken
    as the inertial axes of that instant), ``(N, 3)``, ``(N, 3)``, ``(3,)`` m and m/s; and the station in ITRS.
    The satellite's inertial velocity is ``v_rel + omega x r_station``.
    """
    from tracker.sky.orbit import EARTH_ANGULAR_VELOCITY_RAD_S
    from tracker.sky.station import itrs_from_geodetic_m

    enu_from_itrs = station.enu_from_itrs()
    station_itrs = itrs_from_geodetic_m(station.latitude_deg, station.longitude_deg, station.height_m)
    station_velocity_enu = enu_from_itrs @ np.cross([0.0, 0.0, EARTH_ANGULAR_VELOCITY_RAD_S], station_itrs)
    return (line_of_sight.satellite_itrs_m @ enu_from_itrs.T, line_of_sight.relative_velocity_m_s
            + station_velocity_enu, enu_from_itrs @ station_itrs, station_itrs)


def _iso(ns):
    return iso_ns(ns, 3)


def _finite(value):
    value = float(value)
    return value if math.isfinite(value) else None


HEXAPOD_TERMS = ("hexapod_actuator", "hexapod_geometry")  # first-order: meaningless near a singular pose


def summarize_budget(budget, time_ns, condition=None, condition_max=math.inf):
    """Return the budget's summary: each term's largest value, where the total leaves the budget, the verdict.

    JSON-able; values in microradians (None for an infinite one: a singular pose). ``deciding_term``
    is the term that is largest at most of the samples outside the budget (when all are within: the
    largest term, the one that uses most of it); the verdict says so in words.

    ``condition`` ``(N,)``: the Jacobian condition number at each sample. Where it is above
    ``condition_max`` the pose is near-singular and the hexapod terms, first-order, mean nothing (they
    grow without bound: 22 rad on the paper's platform); each term's ``max_regular`` and the totals'
    ``value_regular`` are then the largest away from those samples (``near_singular_samples``), and the
    text quotes those.
    """
    terms = budget.terms()
    b = budget.budget_rad
    n = len(budget)
    singular = (np.zeros(n, dtype=bool) if condition is None
                else ~(np.asarray(condition, dtype=float) <= condition_max))
    regular = ~singular
    out_terms = {}
    for name, values in terms.items():
        k = int(np.argmax(values))
        out_terms[f"{name}_urad"] = {"max": _finite(values[k] * 1e6), "time_utc": _iso(time_ns[k]),
                                     "median": _finite(median(values) * 1e6),
                                     "alone_over_budget_samples": int(np.sum(~(values <= b))),
                                     "max_regular": _finite(np.max(values[regular]) * 1e6) if regular.any() else None,
                                     "at_near_singular_pose": bool(singular[k])}
    peaks = np.array([np.max(values) for values in terms.values()])
    largest = f"{TERMS[int(np.argmax(peaks))]}_urad"
    worst, rss = budget.total_worst_rad, budget.total_rss_rad
    outside = ~budget.within_budget
    stretches = [{"start_utc": _iso(time_ns[a]), "end_utc": _iso(time_ns[z - 1]), "samples": int(z - a),
                  "max_total_worst_urad": _finite(np.max(worst[a:z]) * 1e6)} for a, z in windows(outside)]
    if outside.any():
        winners = _largest_term_counts(list(terms.values()), outside)
        deciding_index = int(winners.argmax())
        deciding = f"{TERMS[deciding_index]}_urad"
        wins = int(winners[deciding_index])
    else:
        deciding, wins = largest, 0
    kw, kr = int(np.argmax(worst)), int(np.argmax(rss))
    fits = not outside.any()
    source = budget.orbit_source
    shown = _shown(out_terms[deciding], deciding)
    if fits:
        verdict = (f"open-loop pointing from {source} and this hexapod fits the beam: the worst-case total stays "
                   f"within the eq. (23) budget of {b * 1e6:.0f} urad at every sample; the largest term is {largest} "
                   f"({shown}, {100 * peaks.max() / b:.0f} % of the budget)")
    else:
        first = stretches[0]
        alone = out_terms[deciding]["alone_over_budget_samples"]
        verdict = (f"open-loop pointing from {source} and this hexapod does not fit the beam: the worst-case total "
                   f"leaves the eq. (23) budget of {b * 1e6:.0f} urad at {int(outside.sum())} of {n} samples "
                   f"({len(stretches)} stretch(es), the first {first['start_utc'][11:]}-{first['end_utc'][11:]}); "
                   f"{deciding} decides it: it is the largest term at {wins} of those {int(outside.sum())} samples"
                   + (f", and alone over the budget at {alone}" if alone else ", though never over the budget alone")
                   + f" ({shown})")
    if singular.any() and any(out_terms[f"{t}_urad"]["at_near_singular_pose"] for t in HEXAPOD_TERMS):
        verdict += (f"; at {int(singular.sum())} near-singular sample(s) (Jacobian condition above "
                    f"{condition_max:g}) the hexapod terms are first-order numbers and mean nothing")
    return {
        "budget_urad": b * 1e6,
        "terms": out_terms,
        "largest_term": largest,
        "max_total_worst_urad": {"value": _finite(worst[kw] * 1e6), "time_utc": _iso(time_ns[kw]),
                                 "value_regular": _finite(np.max(worst[regular]) * 1e6) if regular.any() else None},
        "max_total_rss_urad": {"value": _finite(rss[kr] * 1e6), "time_utc": _iso(time_ns[kr]),
                               "value_regular": _finite(np.max(rss[regular]) * 1e6) if regular.any() else None},
        "samples_outside_budget": int(outside.sum()),
        "samples_outside_budget_rss": int(np.sum(~(rss <= b))),
        "fraction_within_budget": float(1.0 - outside.mean()),
        "outside_budget": stretches,
        "deciding_term": deciding,
        "deciding_term_samples": wins,
        "near_singular_samples": int(singular.sum()),
        "fits": fits,
        "verdict": verdict,
        "orbit_source": source,
        "hexapod_geometry_source": budget.hexapod_geometry_source,
        "earth_orientation_status": budget.earth_orientation_status,
        "statistics": "hexapod terms: worst case over their tolerances; orbit, earth_orientation, refraction: "
                      "1 sigma; point_ahead_model: exact; total_worst: their sum; total_rss: root sum of squares",
    }


def _largest_term_counts(terms, mask, rows=65536):
    """Return, per term, at how many samples of ``mask`` it is the largest (the first of equals, as np.argmax),
    ``(len(terms),)`` int: ``np.bincount(np.argmax(np.stack(terms)[:, mask], axis=0))``, a block of samples at
    a time (no (6, N) stack)."""
    counts = np.zeros(len(terms), dtype=np.int64)
    for start in range(0, len(mask), rows):
        part = slice(start, start + rows)
        chosen = mask[part]
        if chosen.any():
            block = np.stack([values[part][chosen] for values in terms])
            counts += np.bincount(np.argmax(block, axis=0), minlength=len(terms))
    return counts


def _shown(term, name):
    """``up to 2480 urad``, or for a hexapod term whose peak is at a near-singular pose the largest elsewhere."""
    if term["at_near_singular_pose"] and name[:-5] in HEXAPOD_TERMS:
        if term["max_regular"] is None:
            return "every sample near-singular: no first-order value means anything"
        return f"up to {term['max_regular']:.0f} urad away from the near-singular poses"
    return "up to inf urad" if term["max"] is None else f"up to {term['max']:.0f} urad"
