"""The tracked window's sky side, chunk by chunk: line of sight, pointing, the budget's sky terms, platform angles.

The platform angles of a chunk continue the previous chunk's alpha (its last value is the next one's
reference), so the chunks are taken in order. Computing the chunks' sky ahead on two threads was measured and
not kept: at 1 kHz 1.03x the wall and 1.02x the CPU of one thread, at 100 Hz 1.01x and 0.97x (farm-bench,
alternately, 3 and 9 pairs): the chunks' many small numpy calls hold the GIL.
"""

import numpy as np

from tracker.hexapod.attitude import angles_for_boresight, angles_from_direction
from tracker.plan.budget import sky_terms
from tracker.sky.orbit import interpolate_line_of_sight, sample_line_of_sight
from tracker.sky.pointing import pointing


def platform_angles(pointing_, station, reference_alpha_rad=None, hexapod=None):
    """Return ``(alpha_rad, beta_rad)`` of the commanded boresight in the hexapod base frame (eq. 19, ERRATA 5).

    With a ``hexapod`` whose boresight is turned from the platform's z axis (``[platform] boresight_deg``, as a
    calibration finds it), the angles that put that boresight on the commanded direction
    (:func:`~tracker.hexapod.attitude.angles_for_boresight`).
    """
    base = pointing_.commanded_enu @ station.base_from_enu().T
    if hexapod is not None and hexapod.geometry.boresight_rad is not None:
        return angles_for_boresight(base, hexapod.geometry.boresight(), hexapod.convention, reference_alpha_rad)
    return angles_from_direction(base, reference_alpha_rad=reference_alpha_rad)


def tracked_sky(observation, origin, coarse, offsets, sample_mjd, hexapod, pointing_settings, orbit_model,
                epoch_offset_days, chunk_samples, progress=None):
    """Return ``(alpha_rad, beta_rad, sun_separation_rad, sky_parts)`` of the tracked window's samples: the
    platform angles of the commanded direction and its Sun separation, each ``(N,)``, and per chunk of
    ``chunk_samples`` the budget's sky terms (:func:`~tracker.plan.budget.sky_terms`, ``{field: array}``).

    ``offsets`` ``(N,)`` s from ``origin``; ``sample_mjd`` their UTC MJDs; ``coarse`` the coarse line of sight
    to interpolate (:func:`~tracker.sky.orbit.interpolate_line_of_sight`), or None for Skyfield at every
    sample (the reference route). ``progress(fraction)`` goes from 0 to 0.3.
    """
    station = observation.station
    n = len(offsets)
    alpha, beta, sun = np.empty(n), np.empty(n), np.empty(n)
    parts = [slice(start, min(start + chunk_samples, n)) for start in range(0, n, chunk_samples)]
    sky_parts = []
    reference = None

    def sky(part):
        g = (interpolate_line_of_sight(coarse, offsets[part]) if coarse is not None
             else sample_line_of_sight(observation, origin, offsets[part]))
        p = pointing(g, station, pointing_settings)
        return p, sky_terms(g, p, station, pointing_settings, orbit_model, epoch_offset_days, observation.earth,
                            sample_mjd[part])

    def take(part, p, terms):
        nonlocal reference
        alpha[part], beta[part] = platform_angles(p, station, reference, hexapod)
        sun[part] = p.sun_separation_rad
        sky_parts.append(terms)
        reference = alpha[part.stop - 1]
        if progress:
            progress(0.3 * part.stop / n)

    for part in parts:
        take(part, *sky(part))
    return alpha, beta, sun, sky_parts
