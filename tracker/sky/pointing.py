"""Pointing per sample: topocentric angles, the point-ahead of eq. (1) and its exact counterpart, and
the commanded boresight direction in the station's ENU frame.

Pure numpy over a :class:`~tracker.sky.orbit.LineOfSight`; no Skyfield time or frame work happens here.
The hexapod's angles alpha/beta of that direction are the plan's business (:mod:`tracker.plan`).
"""

from dataclasses import dataclass
import enum

import numpy as np

from tracker.constants import C_M_PER_S
from tracker.linalg import angle_between_rad, unit
from tracker.settings import check, setting
from tracker.sky.station import Weather, azimuth_elevation_deg  # noqa: F401 (Weather: the doctest)


class Command(enum.Enum):
    """Which direction the boresight is commanded along."""

    TRANSMIT = "transmit"  # where the uplink must go to meet the satellite (point-ahead)
    RECEIVE = "receive"  # where the telescope sees the satellite


@dataclass(frozen=True)
class PointingSettings:
    """Which direction is commanded, and whether refraction bends it: ``[pointing]``."""

    command: Command = setting(Command.TRANSMIT, doc="transmit: the point-ahead direction; receive: as seen")
    refraction: bool = setting(True, doc="bend the commanded direction by atmospheric refraction")

    def __post_init__(self):
        check(self)


@dataclass(frozen=True)
class Pointing:
    """Per-sample pointing, each array with time on axis 0."""

    azimuth_deg: np.ndarray  # geometric, as Skyfield's altaz(): no light time, no refraction
    elevation_deg: np.ndarray
    elevation_refracted_deg: np.ndarray  # the geometric elevation as the atmosphere shows it
    range_m: np.ndarray
    range_rate_m_s: np.ndarray
    v_perp_m_s: np.ndarray  # inertial relative velocity across the line of sight
    point_ahead_rad: np.ndarray  # eq. (1): 2 v_perp / c
    point_ahead_exact_rad: np.ndarray  # angle between transmit and receive directions (light time)
    point_ahead_direction_enu: np.ndarray  # (N, 3) unit: from the received toward the transmit direction
    transmit_enu: np.ndarray  # (N, 3) unit, light time and aberration, no refraction
    receive_enu: np.ndarray  # (N, 3) unit, light time and aberration, no refraction
    commanded_enu: np.ndarray  # (N, 3) unit boresight commanded (transmit or receive, maybe refracted)
    tilt_rad: np.ndarray  # (N,) angle of the commanded boresight from the hexapod base's normal
    sun_separation_rad: np.ndarray  # boresight - Sun angle
    sun_elevation_deg: np.ndarray
    sunlit: np.ndarray  # bool


def point_ahead_eq1_rad(v_perp_m_s):
    """Return the point-ahead angle of eq. (1), ``theta = 2 v / c``, in radians.

    The paper writes the relative speed v_rel; only the component of the relative velocity
    perpendicular to the line of sight turns the beam (ERRATA 7), so this takes ``v_perp``: the
    inertial velocity of the satellite relative to the station, across the line of sight. The
    ``2 arctan`` of eq. (1) differs from ``2 v / c`` by ~1e-14 rad here.

    >>> round(float(point_ahead_eq1_rad(7.5e3)) * 1e6, 3)
    50.035
    """
    return 2.0 * np.asarray(v_perp_m_s, dtype=float) / C_M_PER_S


def _unit_or_zero(v):
    length = np.linalg.norm(v, axis=-1)[..., None]
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)


def refracted_elevation_deg(elevation_deg, weather, iterations=8):
    """Return the apparent elevation of a geometric one, in degrees (Skyfield's refraction model).

    Skyfield's ``refraction(apparent)`` (Bennett's formula, scaled by pressure and temperature)
    inverted by a fixed number of fixed-point steps. Skyfield's own ``refract`` stops at a 3e-5 deg
    tolerance, so its result jumps by up to 0.5 urad when the step count changes: at 1 kHz that is a
    visible spike in the leg accelerations. The map contracts by |dR/dh| < 0.01, so eight steps
    converge to rounding, and the result is a smooth function of the input.
    """
    from skyfield.earthlib import refraction

    geometric = np.asarray(elevation_deg, dtype=float)
    apparent = geometric
    for _ in range(iterations):
        apparent = geometric + refraction(apparent, weather.temperature_c, weather.pressure_mbar)
    return apparent


# The refraction model's uncertainty (refraction_uncertainty_rad), 1 sigma:
# - the formula: Bennett (1982), J. Inst. Navigation 35, 255-259, the refraction of Skyfield's earthlib, is
#   "accurate to within 0.07' for the altitude range 0-90 deg" against Garfinkel's algorithm (Meeus,
#   Astronomical Algorithms, 1991, p. 102); taken as 0.07', but never more than the refraction itself;
# - the weather: refraction scales with P / T (the 0.28 P / (T + 273) factor), "1 % for every 0.9 kPa" and
#   "1 % for every 3 C" (ibid., p. 103). Configured weather: a station's sensors, +-1 mbar and +-1 K. No
#   weather (a standard atmosphere, 10 C and 1010 mbar exp(-h / 9.1 km)): +-2 % of the pressure (synoptic
#   variations of ~1 kPa at sea level and the exponential model's own error at altitude, 1.5 % at 2800 m
#   against the ISA) and +-10 K about 10 C (night and season at a mountain site).
REFRACTION_FORMULA_RAD = 0.07 / 60.0 * np.pi / 180.0
WEATHER_PRESSURE_SIGMA_MBAR = 1.0
WEATHER_TEMPERATURE_SIGMA_K = 1.0
STANDARD_PRESSURE_SIGMA_FRACTION = 0.02
STANDARD_TEMPERATURE_SIGMA_K = 10.0


def refraction_uncertainty_rad(apparent_elevation_deg, weather, weather_configured=True, applied=True):
    """Return the 1-sigma error ``(N,)`` in radians of the refraction the commanded direction carries.

    ``sqrt(formula^2 + weather^2)``: ``formula = min(0.07', R)`` (Bennett's stated accuracy),
    ``weather = R sqrt((sigma_P / P)^2 + (sigma_T / (T + 273))^2)``, with ``R`` the refraction
    (Skyfield's) at the apparent elevation and the sigmas of the constants above (configured weather
    or a standard atmosphere). When refraction is not applied (``[pointing] refraction = false``) the
    error is the refraction itself, ``R``.

    >>> round(float(refraction_uncertainty_rad(45.0, Weather(10.0, 1010.0))[0]) * 1e6, 2)
    20.39
    """
    from skyfield.earthlib import refraction

    h = np.atleast_1d(np.asarray(apparent_elevation_deg, dtype=float))
    r = np.radians(refraction(h, weather.temperature_c, weather.pressure_mbar))
    if not applied:
        return r
    if weather_configured:
        relative = np.hypot(WEATHER_PRESSURE_SIGMA_MBAR / weather.pressure_mbar,
                            WEATHER_TEMPERATURE_SIGMA_K / (weather.temperature_c + 273.0))
    else:
        relative = np.hypot(STANDARD_PRESSURE_SIGMA_FRACTION,
                            STANDARD_TEMPERATURE_SIGMA_K / (weather.temperature_c + 273.0))
    return np.hypot(np.minimum(REFRACTION_FORMULA_RAD, r), relative * r)


def refract_direction(direction_enu, weather):
    """Return unit ENU directions raised by atmospheric refraction, azimuth unchanged."""
    d = unit(direction_enu)
    az, el = azimuth_elevation_deg(d)
    el_apparent = np.radians(refracted_elevation_deg(el, weather))
    az = np.radians(az)
    return np.stack([np.cos(el_apparent) * np.sin(az), np.cos(el_apparent) * np.cos(az), np.sin(el_apparent)], -1)


def pointing(line_of_sight, station, settings):
    """Return the :class:`Pointing` of a :class:`~tracker.sky.orbit.LineOfSight` for a station.

    ``settings`` (:class:`PointingSettings`): the commanded direction is the transmit direction (the
    point-ahead the uplink needs) or the receive direction (where the telescope sees the satellite),
    raised by the refraction of the station's weather (or a standard atmosphere) when asked.
    """
    g = line_of_sight
    weather = station.refraction_weather()
    rho = g.position_enu_m
    range_m = np.linalg.norm(rho, axis=1)
    los = rho / range_m[:, None]
    az, el = azimuth_elevation_deg(rho)
    v = g.relative_velocity_m_s
    v_perp = np.linalg.norm(v - np.einsum("ni,ni->n", v, los)[:, None] * los, axis=1)
    chosen = g.transmit_enu if Command(settings.command) is Command.TRANSMIT else g.receive_enu
    commanded = refract_direction(chosen, weather) if settings.refraction else unit(chosen)
    _, sun_el = azimuth_elevation_deg(g.sun_enu)
    return Pointing(
        azimuth_deg=az,
        elevation_deg=el,
        elevation_refracted_deg=refracted_elevation_deg(el, weather),
        range_m=range_m,
        range_rate_m_s=np.einsum("ni,ni->n", rho, g.velocity_enu_m_s) / range_m,
        v_perp_m_s=v_perp,
        point_ahead_rad=point_ahead_eq1_rad(v_perp),
        point_ahead_exact_rad=angle_between_rad(g.transmit_enu, g.receive_enu),
        point_ahead_direction_enu=_unit_or_zero(g.transmit_enu - g.receive_enu),
        transmit_enu=g.transmit_enu,
        receive_enu=g.receive_enu,
        commanded_enu=commanded,
        tilt_rad=angle_between_rad(commanded, station.mount_normal_enu()),
        sun_separation_rad=angle_between_rad(commanded, g.sun_enu),
        sun_elevation_deg=sun_el,
        sunlit=g.shadow_margin_m > 0.0,
    )
