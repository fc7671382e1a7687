"""Target and station -> the line of sight per sample: Skyfield at a coarse step, then Hermite.

With :mod:`tracker.sky.earth` the only module that calls Skyfield's frames. Everything it returns is
plain numpy in SI units on the station's ENU axes (see :mod:`tracker.sky.station`).

Why interpolate: Skyfield's ``.at(t)`` spends almost all its time in the nutation series (and ~20 kB
of temporaries per sample); at 1 kHz that dominates a plan. The line of sight is smooth on the scale
of a second, so it is evaluated at ``geometry_step_s`` (1 s) and cubic-Hermite interpolated:
positions with their exact velocities as derivatives, the other quantities with fourth-order
finite-difference derivatives. ``tests/test_orbit.py`` shows the direction error is far below
1 microradian (``benchmarks/bench_plan.py`` measures the speed-up).
"""

from dataclasses import dataclass, fields, replace
import datetime as dt
from typing import Protocol

import numpy as np

from tracker.constants import C_M_PER_S
from tracker.exceptions import ElementsError, PassError
from tracker.linalg import hermite_many, knot_derivatives
from tracker.sky.station import itrs_from_geodetic_m

EARTH_ANGULAR_VELOCITY_RAD_S = 7.2921150e-5  # IERS nominal mean angular velocity (Skyfield's ANGVEL)
EARTH_RADIUS_FOR_SHADOW_M = 6_378_136.6  # Skyfield's ERAD, the sphere its is_sunlit() uses
INTERPOLATION_METHOD = (
    "Skyfield every {step:g} s; cubic Hermite between: topocentric ENU position with its rotating-frame "
    "velocity, the other vectors with 4th-order finite-difference derivatives"
)


class OrbitSource(Protocol):
    """Where a target's orbit came from: a :class:`~tracker.sky.elements.ElementSet` (TLE, OMM) or an
    :class:`~tracker.sky.ephemeris.EphemerisSource` (CCSDS OEM). What the passes, the budget, the summary
    and the recording read of it."""

    name: str
    catalog_number: int | None  # None for an OEM whose OBJECT_ID is not a number
    epoch_utc: dt.datetime  # the element set's epoch; an OEM's CREATION_DATE
    source: str  # the file, for messages
    line: int  # its line, for messages
    text: str  # the record as read (a recording attaches it)
    kind: str  # "TLE", "OMM" or "OEM"
    sample: bool  # the shipped synthetic sample

    def age_days(self, when_utc) -> float:
        """``when - epoch_utc`` in days."""


class Target:
    """What is observed: an element set and its SGP4 propagator (Skyfield's ``EarthSatellite``).

    The interface the sky side uses, which any other kind of target provides to slot in (an ephemeris:
    :class:`tracker.sky.ephemeris.EphemerisTarget`): :meth:`gcrs_state_m` (the line of sight and the
    searches), ``name`` and ``element_set`` (an :class:`OrbitSource`). :meth:`teme_km` (raw SGP4) is
    optional: :func:`rough_elevation_deg` and the pass search use it when it is there; a target without
    it gives ``search_itrs_m(t)`` (Earth-fixed positions, cheaply, NaN where it has none) for the pass
    search and may give ``covers(start_utc, end_utc)`` (the passes it can serve).
    """

    def __init__(self, element_set, timescale):
        from skyfield.api import EarthSatellite

        self.element_set = element_set
        if element_set.tle is not None:
            self.satellite = EarthSatellite(*element_set.tle, element_set.name or None, timescale)
        else:
            try:
                self.satellite = EarthSatellite.from_omm(timescale, element_set.omm)
            except (KeyError, ValueError) as exc:
                raise ElementsError(f"{element_set.source}:{element_set.line}: cannot use this OMM record: {exc}") \
                    from None

    @property
    def name(self):
        return self.element_set.name or f"#{self.element_set.catalog_number}"

    def teme_km(self, t, shift_s=0.0):
        """Return raw SGP4 TEME position and velocity ``(N, 3)`` (km, km/s) at ``t + shift_s``; raise on failure."""
        model = self.satellite.model
        jd = np.atleast_1d(t.whole)
        fraction = np.atleast_1d(t.tai_fraction - t._leap_seconds() / 86400.0) + np.asarray(shift_s) / 86400.0
        errors, r, v = model.sgp4_array(np.broadcast_to(jd, fraction.shape).copy(), fraction)
        if np.any(errors):
            from sgp4.api import SGP4_ERRORS

            first = np.flatnonzero(errors)[0]
            code = int(errors[first])
            raise PassError(f"SGP4 cannot propagate satellite #{model.satnum} at {t[first].utc_iso()}: "
                            f"{SGP4_ERRORS.get(code, code)}")
        return r, v

    def gcrs_state_m(self, t, shift_s=0.0):
        """Return GCRS position and velocity ``(N, 3)`` (m, m/s) at ``t + shift_s``.

        The SGP4 TEME state at ``t + shift_s`` turned into the GCRS by the TEME frame at ``t``: for the
        millisecond light-time shifts the frame turns by < 1e-14 rad in between, and the frame's
        rotation (the costly part) is Skyfield's, cached on ``t``.
        """
        from skyfield.sgp4lib import TEME

        r, v = self.teme_km(t, shift_s)
        gcrs_from_teme = np.swapaxes(TEME.rotation_at(t), 0, 1)
        return _mxv(gcrs_from_teme, r * 1e3), _mxv(gcrs_from_teme, v * 1e3)


@dataclass(frozen=True)
class Observation:
    """A target seen from a station: what travels together through the sky side's functions."""

    target: Target
    station: object  # tracker.sky.station.Station
    earth: object  # tracker.sky.earth.EarthOrientation
    ephemeris: object  # Skyfield ephemeris with the Sun and the Earth

    @property
    def timescale(self):
        return self.earth.timescale


def times(timescale, origin_utc, offset_s):
    """Return the Skyfield ``Time`` array of ``origin_utc`` + ``offset_s`` (seconds).

    ``origin_utc`` is an aware datetime on a whole second, or integer seconds since the Unix epoch
    (UTC, 86400 a day), a scalar or an array broadcast against ``offset_s``: one origin per time, as
    the pass search anchors each pass to its own instant. Both forms do the same arithmetic, so the
    same origin and offset give the same ``Time`` to the bit whichever form names it; and an instant
    is only reproducible to the bit from the same origin (the offset's rounding depends on it).
    """
    offset_s = np.asarray(offset_s, dtype=float)
    if isinstance(origin_utc, dt.datetime):
        o = origin_utc
        return timescale.utc(o.year, o.month, o.day, o.hour, o.minute, o.second + offset_s)
    day, second = np.divmod(np.asarray(origin_utc, dtype=np.int64), 86400)
    return timescale.utc(1970, 1, 1 + day, second // 3600, second // 60 % 60, second % 60 + offset_s)


@dataclass(frozen=True)
class LineOfSight:
    """The line of sight at sample times, ENU axes, SI units. Every array has time on axis 0."""

    offset_s: np.ndarray  # (N,) seconds from the origin
    position_enu_m: np.ndarray  # (N, 3) satellite - station, geometric (no light time), as altaz() gives
    velocity_enu_m_s: np.ndarray  # (N, 3) its rate of change in the rotating ENU frame
    relative_velocity_m_s: np.ndarray  # (N, 3) inertial (GCRS) v_sat - v_station, on ENU axes
    receive_enu: np.ndarray  # (N, 3) unit: apparent direction of the received light (light time + aberration)
    transmit_enu: np.ndarray  # (N, 3) unit: direction to transmit so the light meets the satellite
    sun_enu: np.ndarray  # (N, 3) unit: direction of the Sun from the station (geometric)
    shadow_margin_m: np.ndarray  # (N,) > 0 when the satellite is sunlit (Skyfield's is_sunlit sphere)
    satellite_itrs_m: np.ndarray  # (N, 3) satellite position, Earth-fixed

    def take(self, index):
        """Return the samples at ``index`` (a slice, mask or index array)."""
        return replace(self, **{f.name: getattr(self, f.name)[index] for f in fields(self)})


def _mxv(matrix, vectors):
    """Apply ``(3, 3, N)`` Skyfield-layout matrices to ``(N, 3)`` vectors."""
    return np.einsum("ijn,nj->ni", matrix, vectors)


def topocentric_enu_m(observation, origin_utc, offset_s):
    """Return the geometric topocentric position ``(N, 3)`` on ENU axes, metres: the cheap route for
    searches (no light time, no Sun); the same numbers as :func:`sample_line_of_sight`'s ``position_enu_m``."""
    from skyfield.framelib import itrs

    station = observation.station
    offset_s = np.atleast_1d(np.asarray(offset_s, dtype=float))
    t = times(observation.timescale, origin_utc, offset_s)
    station_itrs = itrs_from_geodetic_m(station.latitude_deg, station.longitude_deg, station.height_m)
    target = observation.target
    if hasattr(target, "teme_km"):  # SGP4: TEME -> ITRS as one matrix (the numbers this route always gave)
        from skyfield.sgp4lib import TEME

        itrs_from_teme = np.einsum("ijn,kjn->ikn", itrs.rotation_at(t), TEME.rotation_at(t))  # R_itrs R_teme^T
        r, _ = target.teme_km(t)
        sat_itrs = _mxv(itrs_from_teme, r * 1e3)
    else:
        r, _ = target.gcrs_state_m(t)
        sat_itrs = _mxv(itrs.rotation_at(t), r)
    return (sat_itrs - station_itrs) @ station.enu_from_itrs().T


def rough_elevation_deg(observation, origin_utc, offset_s):
    """Return the geometric elevation ``(N,)`` in degrees, to about an arcsecond, cheaply.

    SGP4's TEME turned by GMST 1982 into the Earth-fixed frame (Vallado's TEME -> PEF; no nutation
    series, no polar motion): good for sampling a day to bracket passes, which
    :func:`topocentric_enu_m` then refines. ~20x cheaper than a Skyfield ``.at()`` per sample.
    """
    from skyfield.sgp4lib import theta_GMST1982

    if not hasattr(observation.target, "teme_km"):  # a target without SGP4: the exact route
        enu = topocentric_enu_m(observation, origin_utc, offset_s)
        return np.degrees(np.arctan2(enu[:, 2], np.hypot(enu[:, 0], enu[:, 1])))
    station = observation.station
    offset_s = np.atleast_1d(np.asarray(offset_s, dtype=float))
    t = times(observation.timescale, origin_utc, offset_s)
    r, _ = observation.target.teme_km(t)
    theta, _ = theta_GMST1982(t.whole, t.ut1_fraction)
    c, s = np.cos(theta), np.sin(theta)
    pef = np.stack([c * r[:, 0] + s * r[:, 1], -s * r[:, 0] + c * r[:, 1], r[:, 2]], -1) * 1e3
    station_itrs = itrs_from_geodetic_m(station.latitude_deg, station.longitude_deg, station.height_m)
    enu = (pef - station_itrs) @ station.enu_from_itrs().T
    return np.degrees(np.arctan2(enu[:, 2], np.hypot(enu[:, 0], enu[:, 1])))


def sample_line_of_sight(observation, origin_utc, offset_s):
    """Return :class:`LineOfSight` with Skyfield evaluated at every one of ``offset_s``.

    The reference route: exact, and slow at high rates. Light time is solved by iteration on the
    target's GCRS position at ``t -+ tau`` (:meth:`Target.gcrs_state_m`); aberration by the station's
    velocity is first order in v/c (the second order is 1e-12 rad).
    """
    from skyfield.framelib import itrs

    station, ephemeris = observation.station, observation.ephemeris
    offset_s = np.atleast_1d(np.asarray(offset_s, dtype=float))
    t = times(observation.timescale, origin_utc, offset_s)
    r_itrs = itrs.rotation_at(t)  # GCRS -> ITRS, (3, 3, N)
    enu_from_itrs = station.enu_from_itrs()
    enu_from_gcrs = np.einsum("ij,jkn->ikn", enu_from_itrs, r_itrs)

    omega = np.array([0.0, 0.0, EARTH_ANGULAR_VELOCITY_RAD_S])
    station_itrs = itrs_from_geodetic_m(station.latitude_deg, station.longitude_deg, station.height_m)
    itrs_to_gcrs = np.swapaxes(r_itrs, 0, 1)
    station_gcrs = _mxv(itrs_to_gcrs, np.broadcast_to(station_itrs, (len(offset_s), 3)))
    station_v_gcrs = _mxv(itrs_to_gcrs, np.broadcast_to(np.cross(omega, station_itrs), (len(offset_s), 3)))

    def sat_gcrs(shift_s):
        return observation.target.gcrs_state_m(t, shift_s)

    sat_r, sat_v = sat_gcrs(0.0)
    rho = sat_r - station_gcrs
    range_m = np.linalg.norm(rho, axis=1)

    def light_time_direction(sign):
        tau = range_m / C_M_PER_S
        for _ in range(3):
            r, _ = sat_gcrs(sign * tau)
            d = r - station_gcrs
            tau = np.linalg.norm(d, axis=1) / C_M_PER_S
        return d / np.linalg.norm(d, axis=1)[:, None]

    beta = station_v_gcrs / C_M_PER_S
    incoming = light_time_direction(-1.0)
    receive = incoming + beta - np.einsum("ni,ni->n", incoming, beta)[:, None] * incoming
    outgoing = light_time_direction(+1.0)
    transmit = outgoing - beta + np.einsum("ni,ni->n", outgoing, beta)[:, None] * outgoing

    sun_gcrs = (ephemeris["sun"] - ephemeris["earth"]).at(t).position.m.T
    toward_sun = sun_gcrs - sat_r
    toward_sun /= np.linalg.norm(toward_sun, axis=1)[:, None]
    along = -np.einsum("ni,ni->n", sat_r, toward_sun)
    closest = np.linalg.norm(sat_r + np.clip(along, 0.0, None)[:, None] * toward_sun, axis=1)
    shadow_margin = closest - EARTH_RADIUS_FOR_SHADOW_M

    sat_itrs = _mxv(r_itrs, sat_r)
    rho_itrs = _mxv(r_itrs, rho)
    rho_v_itrs = _mxv(r_itrs, sat_v - station_v_gcrs) - np.cross(omega, rho_itrs)

    def unit_enu(vectors_gcrs):
        v = _mxv(enu_from_gcrs, vectors_gcrs)
        return v / np.linalg.norm(v, axis=1)[:, None]

    return LineOfSight(
        offset_s=offset_s,
        position_enu_m=rho_itrs @ enu_from_itrs.T,
        velocity_enu_m_s=rho_v_itrs @ enu_from_itrs.T,
        relative_velocity_m_s=_mxv(enu_from_gcrs, sat_v - station_v_gcrs),
        receive_enu=unit_enu(receive),
        transmit_enu=unit_enu(transmit),
        sun_enu=unit_enu(sun_gcrs - station_gcrs),
        shadow_margin_m=shadow_margin,
        satellite_itrs_m=sat_itrs,
    )


def interpolate_line_of_sight(coarse, offset_s):
    """Return :class:`LineOfSight` at ``offset_s`` by cubic Hermite interpolation of ``coarse`` (uniform knots).

    Unit vectors are interpolated through their (small, smooth) offsets from the geometric line of
    sight and renormalised; the shadow margin linearly (it only decides sunlit or not).
    """
    knots = coarse.offset_s
    step = knots[1] - knots[0]
    t = np.asarray(offset_s, dtype=float)
    los = coarse.position_enu_m / np.linalg.norm(coarse.position_enu_m, axis=1)[:, None]
    smooth = [coarse.velocity_enu_m_s, coarse.receive_enu - los, coarse.transmit_enu - los, coarse.sun_enu,
              coarse.relative_velocity_m_s, coarse.satellite_itrs_m]  # by their knots' differences
    rho, rho_v, receive_off, transmit_off, sun, relative_v, satellite_itrs = hermite_many(
        knots, [(coarse.position_enu_m, coarse.velocity_enu_m_s)]
        + [(values, knot_derivatives(step, values)) for values in smooth], t)
    los_fine = rho / np.linalg.norm(rho, axis=1)[:, None]

    def direction(offset_from_los):
        v = los_fine + offset_from_los
        return v / np.linalg.norm(v, axis=1)[:, None]

    return LineOfSight(
        offset_s=t,
        position_enu_m=rho,
        velocity_enu_m_s=rho_v,
        relative_velocity_m_s=relative_v,
        receive_enu=direction(receive_off),
        transmit_enu=direction(transmit_off),
        sun_enu=sun / np.linalg.norm(sun, axis=1)[:, None],
        shadow_margin_m=np.interp(t, knots, coarse.shadow_margin_m),
        satellite_itrs_m=satellite_itrs,
    )


def coarse_knots(offset_s, step_s):
    """Return uniform knots covering ``offset_s`` with two knots of margin each side."""
    first = np.floor(np.min(offset_s) / step_s) - 2
    last = np.ceil(np.max(offset_s) / step_s) + 2
    return np.arange(first, last + 1) * step_s


def line_of_sight(observation, origin_utc, offset_s, step_s):
    """Return :class:`LineOfSight` at ``offset_s``: Skyfield every ``step_s``, Hermite between."""
    offset_s = np.asarray(offset_s, dtype=float)
    coarse = sample_line_of_sight(observation, origin_utc, coarse_knots(offset_s, step_s))
    return interpolate_line_of_sight(coarse, offset_s)
