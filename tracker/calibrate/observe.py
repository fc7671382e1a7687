"""Choosing what to measure: poses or sightings that make the parameters observable, ordered for short slews.

From candidates that are reachable within every static limit (stroke, joint cones, leg collisions, base
clearance, conditioning), a greedy D-optimal choice: each step takes the candidate whose rows add the most
to ``log det`` of the information matrix, starting from the prior's (the identity in scaled parameters),
by the matrix determinant lemma ``log det(I + A M^-1 A^T)`` for every candidate at once. Nahvi &
Hollerbach's noise-amplification index is reported beside it (:func:`noise_amplification`). The chosen
set is then ordered by nearest neighbour in leg lengths with 2-opt improvements: the platform's slew
between consecutive poses is short.
"""

import math

import numpy as np

from tracker.exceptions import ConfigError
from tracker.hexapod.attitude import rotation_matrix
from tracker.hexapod.joints import joint_state
from tracker.hexapod.kinematics import condition_number, jacobian, leg_lengths_m
from tracker.hexapod.limits import joint_flags
from tracker.timeutil import iso_ns


def reachable(hexapod, position_m, rotation, margin_m=0.0):
    """Return ``(N,)`` bool: poses within every static limit of the hexapod (the stroke less ``margin_m``)."""
    limits = hexapod.limits
    geometry = hexapod.geometry
    lengths = leg_lengths_m(position_m, rotation, geometry)
    ok = np.all((lengths >= limits.stroke_min_m + margin_m) & (lengths <= limits.stroke_max_m - margin_m), axis=1)
    state = joint_state(position_m, rotation, geometry.base_joints_m(), geometry.platform_joints_m(),
                        geometry.home_position_m, limits.base_joint_axis, limits.platform_joint_axis)
    ok &= ~np.any(joint_flags(state, limits), axis=1)
    ok &= condition_number(jacobian(position_m, rotation, geometry)) <= limits.condition_max
    return ok


def candidate_poses(hexapod, rng, count, translation_m, yaw_rad):
    """Return ``(position (C, 3), rotation (C, 3, 3))``: random reachable poses about the home pose.

    Tilts uniform over the cone's solid angle to ``beta_max``, any tilt azimuth, a yaw within
    ``+-yaw_rad`` and the centre within ``+-translation_m`` of home on each axis; the unreachable dropped.
    """
    limits = hexapod.limits
    n = 4 * count
    alpha = rng.uniform(0.0, 2.0 * math.pi, n)
    beta = np.arccos(rng.uniform(math.cos(limits.beta_max_rad), 1.0, n))
    q = rotation_matrix(alpha, beta, "tilt") @ rotation_matrix(rng.uniform(-yaw_rad, yaw_rad, n), 0.0, "paper")
    r = np.asarray(hexapod.geometry.home_position_m) + rng.uniform(-translation_m, translation_m, (n, 3))
    ok = reachable(hexapod, r, q, margin_m=0.005)
    return r[ok][:count], q[ok][:count]


def greedy_d_optimal(blocks, count, first=()):
    """Return the indices of ``count`` candidates chosen greedily for the largest ``log det`` of the information.

    ``blocks`` ``(C, d, K)``: each candidate's scaled, whitened rows; the information starts at the identity
    (the prior) plus the rows of the indices ``first`` (kept, not counted). A candidate is chosen once.
    """
    blocks = np.asarray(blocks, dtype=float)
    k = blocks.shape[2]
    information = np.eye(k)
    for i in first:
        information += blocks[i].T @ blocks[i]
    chosen = []
    available = np.ones(len(blocks), dtype=bool)
    for _ in range(min(count, len(blocks))):
        inverse = np.linalg.inv(information)
        gain = np.linalg.slogdet(np.eye(blocks.shape[1]) + blocks @ inverse @ np.swapaxes(blocks, 1, 2))[1]
        gain = np.where(available, gain, -np.inf)
        best = int(np.argmax(gain))
        chosen.append(best)
        available[best] = False
        information += blocks[best].T @ blocks[best]
    return np.array(chosen, dtype=int)


def noise_amplification(scaled_jacobian):
    """Return Nahvi & Hollerbach's noise-amplification index ``sigma_min^2 / sigma_max`` of a scaled Jacobian."""
    s = np.linalg.svd(np.asarray(scaled_jacobian, dtype=float), compute_uv=False)
    return float(s[-1] ** 2 / s[0]) if len(s) and s[0] > 0 else 0.0


def order_short_slews(lengths_m, start_m):
    """Return the order ``(n,)`` that visits leg-length vectors ``(n, 6)`` from ``start_m`` ``(6,)`` with short slews.

    The slew between two poses is its longest leg change (the legs move together, the slowest sets the
    time). Nearest neighbour from the start, then 2-opt (reverse a stretch when that shortens the path)
    until no reversal helps.
    """
    points = np.vstack([np.asarray(start_m, dtype=float)[None], np.asarray(lengths_m, dtype=float)])
    distance = np.max(np.abs(points[:, None, :] - points[None, :, :]), axis=2)
    n = len(points)
    order, left = [0], set(range(1, n))
    while left:
        here = order[-1]
        nearest = min(left, key=lambda j: distance[here, j])
        order.append(nearest)
        left.remove(nearest)
    improved = True
    while improved:
        improved = False
        for i in range(1, n - 1):
            for j in range(i + 1, n):
                after = order[j + 1] if j + 1 < n else None
                old = distance[order[i - 1], order[i]] + (distance[order[j], after] if after is not None else 0.0)
                new = distance[order[i - 1], order[j]] + (distance[order[i], after] if after is not None else 0.0)
                if new < old - 1e-12:
                    order[i:j + 1] = order[i:j + 1][::-1]
                    improved = True
    return np.array(order[1:]) - 1


def geodesic(position_m, rotation, s):
    """Return ``(position (M, 3), rotation (M, 3, 3))`` along the straight path between two poses at ``s`` ``(M,)``.

    ``position_m`` ``(2, 3)``, ``rotation`` ``(2, 3, 3)``: the centre on the segment, the rotation on the
    shortest turn, ``Q(s) = Q_0 exp(s [phi]x)`` with ``exp([phi]x) = Q_0^T Q_1``; ``s`` from 0 to 1.
    """
    from tracker.linalg import rotation_from_vector

    r, q = np.asarray(position_m, dtype=float), np.asarray(rotation, dtype=float)
    turn = q[0].T @ q[1]
    angle = math.acos(min(1.0, max(-1.0, (np.trace(turn) - 1.0) / 2.0)))
    axis = np.array([turn[2, 1] - turn[1, 2], turn[0, 2] - turn[2, 0], turn[1, 0] - turn[0, 1]])
    phi = axis * (0.5 if angle < 1e-9 else angle / (2.0 * math.sin(angle)))
    s = np.asarray(s, dtype=float)
    return r[0] + s[:, None] * (r[1] - r[0]), q[0] @ rotation_from_vector(s[:, None] * phi)


QUINTIC_SPEED = 1.875  # peak of ds/dtau for the rest-to-rest quintic s = 10 t^3 - 15 t^4 + 6 t^5
QUINTIC_ACCELERATION = 5.773502691896258  # peak of d2s/dtau2 (10 / sqrt 3)


def quintic(tau):
    """Return ``(s, ds/dtau, d2s/dtau2)`` of the rest-to-rest quintic at ``tau`` in [0, 1]."""
    t = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    return (t**3 * (10.0 - 15.0 * t + 6.0 * t * t), 30.0 * t * t * (1.0 - t) ** 2,
            60.0 * t * (1.0 - t) * (1.0 - 2.0 * t))


def slew_s(geometry, limits, position_m, rotation, share=0.9, samples=65):
    """Return the shortest duration of a quintic move along :func:`geodesic` that keeps every leg within
    ``share`` of its speed and acceleration limits.

    With ``l(s)`` the legs along the path (sampled, derivatives by differences), ``v = l' s'`` and
    ``a = l'' s'^2 + l' s''``, bounded by the quintic's peaks ``s' <= 1.875 / T``, ``s'' <= 5.77 / T^2``.
    """
    s = np.linspace(0.0, 1.0, samples)
    r, q = geodesic(position_m, rotation, s)
    legs = leg_lengths_m(r, q, geometry)
    first = np.gradient(legs, s, axis=0, edge_order=2)
    second = np.gradient(first, s, axis=0, edge_order=2)
    d1, d2 = float(np.abs(first).max()), float(np.abs(second).max())
    v_max, a_max = share * limits.speed_max_m_s, share * limits.acceleration_max_m_s2
    by_speed = QUINTIC_SPEED * d1 / v_max
    # a <= d2 (1.875 / T)^2 + d1 5.77 / T^2 = (d2 1.875^2 + d1 5.77) / T^2
    by_acceleration = math.sqrt((d2 * QUINTIC_SPEED**2 + d1 * QUINTIC_ACCELERATION) / a_max)
    return max(by_speed, by_acceleration)


def timed(geometry, limits, start_pose, position_m, rotation, start_ns, dwell_s, settle_s=1.0, slew=slew_s):
    """Return ``(hold start times (N,) UTC ns, slew durations (N,) s)`` of holds of ``dwell_s`` at poses ``(N, ...)``.

    From ``start_pose`` ``(position (3,), rotation (3, 3))`` at ``start_ns``: each hold after the quintic
    slew from the previous one and ``settle_s``. ``slew(geometry, limits, position (2, 3), rotation (2, 3, 3))``
    gives its duration in s: :func:`slew_s` (continuous), or the time a recording sampled at a rate needs
    (:func:`tracker.record.schedule.grid_slew`).
    """
    n = len(position_m)
    times, slews = np.empty(n, dtype=np.int64), np.empty(n)
    now = int(start_ns)
    previous = (np.asarray(start_pose[0], dtype=float), np.asarray(start_pose[1], dtype=float))
    for k in range(n):
        slews[k] = slew(geometry, limits, np.stack([previous[0], position_m[k]]), np.stack([previous[1], rotation[k]]))
        now += int(round((slews[k] + settle_s) * 1e9))
        times[k] = now
        now += int(round(dwell_s * 1e9))
        previous = (position_m[k], rotation[k])
    return times, slews


def aim(hexapod, station, direction_enu):
    """Return ``(position (N, 3), rotation (N, 3, 3), reachable (N,))``: poses that point the boresight along ENU
    directions ``(N, 3)`` at the home position (the drawing's boresight and mount), and whether they are
    within every static limit and the tilt limit."""
    from tracker.hexapod.attitude import angles_for_boresight

    base = np.asarray(direction_enu, dtype=float) @ station.base_from_enu().T
    alpha, beta = angles_for_boresight(base, hexapod.geometry.boresight(), hexapod.convention)
    q = rotation_matrix(alpha, beta, hexapod.convention)
    r = np.broadcast_to(np.asarray(hexapod.geometry.home_position_m, dtype=float), (len(q), 3))
    ok = reachable(hexapod, r, q, margin_m=0.005) & (np.abs(beta) <= hexapod.limits.beta_max_rad)
    return r, q, ok


def star_filter(station, earth, catalogue, ephemeris=None, **limits):
    """Return ``visible(time_ns, among=None)``: the catalogue indices of the stars usable at a time.

    :func:`tracker.sky.stars.bright_visible` with ``limits`` (``min_elevation_deg``, ``sun_min_deg``, ...);
    ``among`` (indices) asks about those stars only, on a sub-catalogue: the check of a schedule's stars at
    their own times costs a few stars each, not the whole catalogue.
    """
    from dataclasses import fields, replace

    from tracker.sky.stars import bright_visible

    def visible(time_ns, among=None):
        if among is None:
            return bright_visible(np.int64(time_ns), station, earth, catalogue=catalogue, ephemeris=ephemeris, **limits)
        among = np.asarray(among, dtype=int)
        part = replace(catalogue, **{f.name: getattr(catalogue, f.name)[among] for f in fields(catalogue)
                                     if isinstance(getattr(catalogue, f.name), np.ndarray)})
        found = bright_visible(np.int64(time_ns), station, earth, catalogue=part, ephemeris=ephemeris, **limits)
        return among[found]

    return visible


def plan_sightings(model, hexapod, station, earth, start_ns, count, dwell_s, sigma_rad, visible, catalogue,
                   ephemeris=None, rounds=6, slew=slew_s):
    """Return ``(star (N,), time_ns (N,), lengths (N, 6), position, rotation, blocks)``: a night's sightings.

    ``visible(time_ns, among=None)`` -> catalogue indices usable then (:func:`star_filter`). From the
    stars usable and reachable halfway through the schedule, the greedy D-optimal ``count``
    (:func:`greedy_d_optimal` on the sightings' scaled Jacobian rows at the drawing), ordered for short slews
    (:func:`order_short_slews`); then timed: each held ``dwell_s`` after a quintic slew within the leg
    limits (:func:`timed` with ``slew``), every star aimed at its own time. A star that has left the usable sky or the
    reach of the platform by its time is replaced (``rounds`` times at most).
    """
    from tracker.calibrate.predict import sighting_model
    from tracker.sky.stars import apparent_enu

    home = leg_lengths_m(np.array([hexapod.geometry.home_position_m]), np.eye(3)[None], hexapod.geometry)[0]
    home_pose = (np.asarray(hexapod.geometry.home_position_m, dtype=float), np.eye(3))
    weather = station.refraction_weather()

    def directions(index, time_ns):
        return apparent_enu(np.asarray(time_ns, dtype=np.int64), catalogue.ra_rad[index], catalogue.dec_rad[index],
                            station, earth, pm_ra_mas_yr=catalogue.pm_ra_mas_yr[index],
                            pm_dec_mas_yr=catalogue.pm_dec_mas_yr[index], parallax_mas=catalogue.parallax_mas[index],
                            radial_velocity_km_s=catalogue.radial_velocity_km_s[index],
                            pressure_hpa=weather.pressure_mbar, temperature_c=weather.temperature_c,
                            ephemeris=ephemeris)

    middle = int(start_ns + 0.5 * count * (dwell_s + 20.0) * 1e9)
    pool = np.asarray(visible(middle), dtype=int)
    excluded = set()
    for _ in range(rounds):
        pool = np.array([i for i in pool if i not in excluded], dtype=int)
        s = directions(pool, np.full(len(pool), middle))
        r, q, ok = aim(hexapod, station, s)
        candidates = pool[ok]
        if len(candidates) < count:
            raise ConfigError(f"only {len(candidates)} usable stars within the platform's reach at "
                              f"{iso_ns(middle, 0)}, {count} asked: give fewer sightings, another --start (a dark "
                              "sky) or a fainter --vmag-max")
        legs = leg_lengths_m(r[ok], q[ok], hexapod.geometry)
        _, jac, _ = sighting_model(model, model.nominal_vector, legs, s[ok], (r[ok], q[ok]))
        blocks = (jac / sigma_rad) @ model.scale
        chosen = greedy_d_optimal(blocks, count)
        chosen = chosen[order_short_slews(legs[chosen], home)]
        stars = candidates[chosen]
        r_now, q_now = r[ok][chosen], q[ok][chosen]
        for _ in range(2):  # time the slews between the poses held, aim at those times, again with the new poses
            times, _ = timed(hexapod.geometry, hexapod.limits, home_pose, r_now, q_now, start_ns, dwell_s, slew=slew)
            s_now = directions(stars, times)
            r_now, q_now, ok_now = aim(hexapod, station, s_now)
        held = leg_lengths_m(r_now, q_now, hexapod.geometry)
        usable = np.array([len(visible(int(times[k]), [stars[k]])) == 1 for k in range(count)]) & ok_now
        if usable.all():
            _, jac, _ = sighting_model(model, model.nominal_vector, held, s_now, (r_now, q_now))
            return stars, times, held, r_now, q_now, (jac / sigma_rad) @ model.scale
        excluded.update(int(i) for i in stars[~usable])
    raise ConfigError(f"no schedule of {count} sightings keeps every star usable and reachable at its time: give "
                      "fewer sightings, another --start or a fainter --vmag-max")
