"""The sky along a planned pass that the pose work does not need: the pass from rise to set at the geometry rate
(``/pass/geometry``, the map) and the Sun's angle from the platform's boresight at every sample.

Split from :mod:`tracker.plan.trajectory`, whose :func:`~tracker.plan.trajectory.plan_pass` computes these on the
main thread while the pose work runs on its pool.
"""

from dataclasses import dataclass

import numpy as np

from tracker.hexapod.attitude import direction_from_angles
from tracker.linalg import angle_between_rad, hermite, knot_derivatives
from tracker.sky.orbit import interpolate_line_of_sight, sample_line_of_sight
from tracker.sky.pointing import pointing


@dataclass(frozen=True)
class PassTrack:
    """The pass from rise to set at the geometry rate, for ``/pass/geometry`` and the map."""

    time_ns: np.ndarray
    offset_s: np.ndarray
    pointing: object  # tracker.sky.pointing.Pointing
    tracked: np.ndarray  # bool: inside the commanded window
    satellite_latitude_deg: np.ndarray
    satellite_longitude_deg: np.ndarray
    satellite_height_m: np.ndarray


def boresight_sun_separation(observation, origin, coarse, offsets, alpha, beta, station, interpolate):
    """Return the angle (rad, ``(N,)``) between the platform's boresight and the Sun at every sample (the Sun
    interpolated from the coarse run, and held at its ends for the moments outside it)."""
    if interpolate:  # the Sun alone, as interpolate_line_of_sight interpolates it (the same doubles)
        knots = coarse.offset_s
        sun = hermite(knots, coarse.sun_enu, knot_derivatives(knots[1] - knots[0], coarse.sun_enu),
                      np.clip(offsets, knots[2], knots[-3]))
        sun_enu = sun / np.linalg.norm(sun, axis=1)[:, None]
    else:
        sun_enu = sample_line_of_sight(observation, origin, offsets).sun_enu
    boresight_enu = direction_from_angles(alpha, beta) @ station.base_from_enu()
    return angle_between_rad(boresight_enu, sun_enu)


def pass_track(observation, origin, coarse, offsets, time_ns, pointing_settings, trajectory_ns):
    """Return the :class:`PassTrack` of the pass from rise to set (``offsets``), interpolated from ``coarse``
    (None: Skyfield at each)."""
    from tracker.sky.station import geodetic_from_itrs

    g = (interpolate_line_of_sight(coarse, offsets) if coarse is not None
         else sample_line_of_sight(observation, origin, offsets))
    p = pointing(g, observation.station, pointing_settings)
    lat, lon, height = geodetic_from_itrs(g.satellite_itrs_m)
    tracked = (time_ns >= trajectory_ns[0]) & (time_ns <= trajectory_ns[-1])
    return PassTrack(time_ns=time_ns, offset_s=offsets, pointing=p, tracked=tracked, satellite_latitude_deg=lat,
                     satellite_longitude_deg=lon, satellite_height_m=height)
