"""The ground station: where it is, how the hexapod base is turned, and its observing limits.

Frames: ENU is the local East-North-Up frame of the WGS84 geodetic position. The hexapod base frame
is ENU turned about Up so that its x axis points at azimuth ``mount_yaw_deg`` (from North through
East), then, when the mount is tilted, turned by ``mount_tilt_deg`` about the horizontal axis that
tips its z axis from Up towards azimuth ``mount_tilt_azimuth_deg``. With no tilt its z axis is Up.
"""

from dataclasses import dataclass
import math

import numpy as np

from tracker.constants import WGS84_A_M, WGS84_INV_F
from tracker.linalg import mount_rotation
from tracker.settings import REQUIRED, check, setting


@dataclass(frozen=True)
class Weather:
    """Conditions at the station for the refraction model (Skyfield's ``refraction``): ``[station.weather]``."""

    temperature_c: float = setting(10.0, low=-90.0, high=60.0)
    pressure_mbar: float = setting(1010.0, low=0.0, high=1100.0)

    def __post_init__(self):
        check(self)


@dataclass(frozen=True, kw_only=True)
class Station:
    """A ground station, ``[station]``. Angles in degrees, heights in metres (WGS84)."""

    name: str = setting("station")
    latitude_deg: float = setting(REQUIRED, low=-90.0, high=90.0, doc="WGS84, degrees north")
    longitude_deg: float = setting(REQUIRED, low=-180.0, high=360.0, doc="degrees east")
    height_m: float = setting(REQUIRED, low=-500.0, high=9000.0, doc="above the WGS84 ellipsoid")
    mount_yaw_deg: float = setting(0.0, low=-360.0, high=360.0,
                                   doc="azimuth of the hexapod base's x axis (0 = North, 90 = East)")
    mount_tilt_deg: float = setting(0.0, low=0.0, high=60.0,
                                    doc="tilt of the hexapod base's normal from the vertical")
    mount_tilt_azimuth_deg: float = setting(0.0, low=-360.0, high=360.0,
                                            doc="azimuth the base's normal is tilted towards (0 = North, 90 = East)")
    elevation_mask_deg: float = setting(10.0, low=-5.0, high=89.0, doc="rise and set are crossings of this elevation")
    sun_exclusion_deg: float = setting(30.0, low=0.0, high=180.0, doc="minimum boresight-Sun angle before a warning")
    weather: Weather | None = setting(None, kind=Weather, optional=True,
                                         doc="for refraction; without it, a standard atmosphere")

    def __post_init__(self):
        check(self)

    def refraction_weather(self):
        """Return the weather for refraction: the configured one, or a standard atmosphere.

        The standard atmosphere is Skyfield's: 10 deg C and 1010 mbar scaled by exp(-h / 9.1 km).
        """
        if self.weather is not None:
            return self.weather
        return Weather(10.0, 1010.0 * math.exp(-self.height_m / 9.1e3))

    def enu_from_itrs(self):
        """Return the rotation from ITRS (ECEF) axes to this station's ENU axes, ``(3, 3)``."""
        lat, lon = math.radians(self.latitude_deg), math.radians(self.longitude_deg)
        sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
        return np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])

    def mount_normal_enu(self):
        """Return the hexapod base's normal (its z axis) in ENU, ``(3,)``: the axis of the tilt cone."""
        return self.base_from_enu()[2]

    def base_from_enu(self):
        """Return the rotation from ENU to the hexapod base frame, ``(3, 3)``.

        Rows are the base axes in ENU. Upright: ``x = (sin psi, cos psi, 0)`` (azimuth psi),
        ``y = z x x``, ``z = Up``. Tilted by ``t`` towards azimuth ``A``, each axis is then turned about
        the horizontal axis ``h = (-cos A, sin A, 0)``, which takes Up to
        ``(sin t sin A, sin t cos A, cos t)`` (:func:`tracker.linalg.mount_rotation`): the normal leans
        towards ``A``, and the yaw is measured in the tilted base.
        """
        psi = math.radians(self.mount_yaw_deg)
        if self.mount_tilt_deg == 0.0:  # exactly the upright matrix of earlier versions
            return np.array([[math.sin(psi), math.cos(psi), 0.0], [-math.cos(psi), math.sin(psi), 0.0],
                             [0.0, 0.0, 1.0]])
        return mount_rotation(psi, math.radians(self.mount_tilt_deg), math.radians(self.mount_tilt_azimuth_deg))


def azimuth_elevation_deg(enu):
    """Return (azimuth, elevation) in degrees of ENU vectors ``(..., 3)``; azimuth in [0, 360).

    >>> [round(float(v), 9) for v in azimuth_elevation_deg(np.array([1.0, 0.0, 1.0]))]
    [90.0, 45.0]
    """
    enu = np.asarray(enu, dtype=float)
    az = np.degrees(np.arctan2(enu[..., 0], enu[..., 1])) % 360.0
    el = np.degrees(np.arctan2(enu[..., 2], np.hypot(enu[..., 0], enu[..., 1])))
    return az, el


_F = 1.0 / WGS84_INV_F
_E2 = _F * (2.0 - _F)  # first eccentricity squared


def itrs_from_geodetic_m(latitude_deg, longitude_deg, height_m):
    """Return the ITRS (ECEF) position in metres of WGS84 geodetic coordinates, shape ``(..., 3)``."""
    lat, lon = np.radians(latitude_deg), np.radians(longitude_deg)
    n = WGS84_A_M / np.sqrt(1.0 - _E2 * np.sin(lat) ** 2)
    return np.stack([(n + height_m) * np.cos(lat) * np.cos(lon), (n + height_m) * np.cos(lat) * np.sin(lon),
                     (n * (1.0 - _E2) + height_m) * np.sin(lat)], -1)


def geodetic_from_itrs(xyz_m):
    """Return WGS84 ``(latitude_deg, longitude_deg, height_m)`` of ITRS positions ``(..., 3)`` in metres.

    Fixed-point iteration on the latitude (converges to < 1e-12 rad in a few steps for any point
    above the Earth's centre region).

    >>> lat, lon, h = geodetic_from_itrs(itrs_from_geodetic_m(31.0, -115.5, 2800.0))
    >>> round(float(lat), 9), round(float(lon), 9), round(float(h), 6)
    (31.0, -115.5, 2800.0)
    """
    xyz = np.asarray(xyz_m, dtype=float)
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1.0 - _E2))
    for _ in range(6):
        n = WGS84_A_M / np.sqrt(1.0 - _E2 * np.sin(lat) ** 2)
        height = p / np.cos(lat) - n
        lat = np.arctan2(z, p * (1.0 - _E2 * n / (n + height)))
    n = WGS84_A_M / np.sqrt(1.0 - _E2 * np.sin(lat) ** 2)
    height = p / np.cos(lat) - n
    return np.degrees(lat), np.degrees(np.arctan2(y, x)), height
