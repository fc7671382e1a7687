"""The cost of the pointing budget per sample, and the numbers behind its design choices.

    python benchmarks/bench_budget.py

- the geometry term's worst case over its 14-generator box: tracker.hexapod.boresight.max_norm_over_box
  (2k candidate vertices from the generators' normals) against tracker.plan.budget.max_norm_over_box_sorted
  (sort by angle, k + 1 prefix-sum vertices), on 20,000 poses; and recomputing the generators with
  pointing_generators against reusing the plan's sensitivities and Jacobian (geometry_generators);
- the sky terms (orbit, Earth orientation, refraction, point-ahead) per sample;
- the Earth-orientation table: reading the astropy-iers-data finals2000A.all and building the timescale.

The whole plan with and without the budget is benchmarks/bench_plan.py (run it on this branch and on main).
"""

import datetime as dt
from pathlib import Path
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from timing import best  # noqa: E402


def main():
    from tracker.cli.config import load_config
    from tracker.hexapod.attitude import rotation_matrix
    from tracker.hexapod.boresight import boresight_rows, geometry_generators, max_norm_over_box, pointing_generators
    from tracker.hexapod.envelopes import sensitivities
    from tracker.hexapod.kinematics import jacobian
    from tracker.plan.budget import max_norm_over_box_sorted, sky_terms
    from tracker.sky.earth import (
        EarthOrientationSettings,
        earth_orientation,
        load_ephemeris,
        mjd_of,
        package_finals_path,
        read_finals,
        timescale_of,
    )
    from tracker.sky.elements import shipped_sample
    from tracker.sky.orbit import Observation, Target, line_of_sight
    from tracker.sky.pointing import pointing

    config = load_config()
    h = config.hexapod
    n = 20_000
    rng = np.random.default_rng(1)
    alpha, beta = rng.uniform(0, 2 * np.pi, n), rng.uniform(0.05, 0.69, n)
    position = np.broadcast_to(h.geometry.home_position_m, (n, 3))
    t_gen, (generators, _) = best(lambda: pointing_generators(position, alpha, beta, h.convention, h.geometry, 0.0,
                                                              h.budget), 1)
    g = generators[:, :, 6:]
    t_old, old = best(lambda: max_norm_over_box(g), 1)
    t_new, new = best(lambda: max_norm_over_box_sorted(g))
    print(f"geometry term, {n} poses: max_norm_over_box {t_old / n * 1e6:.1f} us/pose, sorted {t_new / n * 1e6:.2f} "
          f"us/pose ({t_old / t_new:.0f}x), largest relative difference {np.max(np.abs(new / old - 1)):.1e}")
    sens, _ = sensitivities(position, alpha, beta, h.convention, h.geometry)
    q = rotation_matrix(alpha, beta, h.convention)
    across = boresight_rows(jacobian(position, q, h.geometry), q[:, :, 2])
    t_reuse, mine = best(lambda: geometry_generators(sens, across, h.budget))
    print(f"geometry generators: pointing_generators {t_gen / n * 1e6:.1f} us/pose, from the plan's sensitivities "
          f"and Jacobian {t_reuse / n * 1e6:.2f} us/pose ({t_gen / t_reuse:.0f}x); same numbers: "
          f"{np.allclose(mine, g, rtol=1e-12, atol=0)}")

    earth = earth_orientation(EarthOrientationSettings())
    observation = Observation(Target(shipped_sample()[0], earth.timescale), config.station, earth, load_ephemeris())
    origin = dt.datetime(2026, 12, 14, tzinfo=dt.timezone.utc)
    offsets = 5948.0 + np.arange(n) / 1000.0
    los = line_of_sight(observation, origin, offsets, 1.0)
    p = pointing(los, config.station, config.pointing)
    mjd = mjd_of(origin) + offsets / 86400.0
    t_sky, _ = best(lambda: sky_terms(los, p, config.station, config.pointing, config.orbit_uncertainty, 0.0,
                                      earth, mjd))
    print(f"sky terms (orbit, Earth orientation, refraction, point-ahead): {t_sky / n * 1e6:.2f} us/sample")
    path, package = package_finals_path()
    t_read, table = best(lambda: read_finals(path))
    t_ts, _ = best(lambda: timescale_of(table))
    print(f"{package}: read and check {len(table.mjd)} rows {t_read * 1e3:.0f} ms, timescale {t_ts * 1e3:.0f} ms")


if __name__ == "__main__":
    main()
