"""The acquisition on the shipped pass: the open-loop region, the scan, P(detect), and what they cost the plan.

    python benchmarks/bench_acquire.py [--rate HZ] [--config FILE] [--repeat N]

The shipped sample's first trackable pass (2026-12-14T01:39Z) on the designed platform
(config/designed-example.toml) with its element set as shipped (0.07 days old at culmination) and with the
same element set's epoch moved 2.83 days earlier (2.9 days old: the orbit is the same, the orbit model's
error is that of a 2.9-day-old element set). For each: the open-loop region at the start of tracking, the
spiral and the raster, and the plan's time (wall and CPU, best of --repeat in this process) without
acquisition settings, with them (the region and the verdicts: the scan designed, not laid) and with the
acquire phase laid.
"""

import argparse
import dataclasses
import datetime as dt
import math
from pathlib import Path
import sys
import time

REPO = Path(__file__).resolve().parents[1]


def _timed(function, repeat):
    best_wall, best_cpu, out = float("inf"), float("inf"), None
    for _ in range(repeat):
        wall, cpu = time.perf_counter(), time.process_time()
        out = function()
        best_wall, best_cpu = min(best_wall, time.perf_counter() - wall), min(best_cpu, time.process_time() - cpu)
    return best_wall, best_cpu, out


def _report(config, observation, start, args, spent):
    """Print the region, both patterns and the plan's costs for one element set."""
    from tracker.plan.acquisition import ScanPattern
    from tracker.plan.trajectory import plan_pass
    from tracker.sky.passes import first_trackable_pass

    p = first_trackable_pass(observation, start, start + dt.timedelta(days=1), config.pointing,
                             config.limits.beta_max_rad)

    def plan(acquisition):
        return plan_pass(observation, p, config.hexapod, config.pointing, config.plan, rate_hz=args.rate,
                         orbit_model=config.orbit_uncertainty, acquisition=acquisition)

    off = dataclasses.replace(config.acquisition, enabled=False)
    on = dataclasses.replace(config.acquisition, enabled=True)
    t_none = _timed(lambda: plan(None), args.repeat)
    spent.clear()
    t_off = _timed(lambda: plan(off), args.repeat)
    own_off = min(spent)
    spent.clear()
    t_on = _timed(lambda: plan(on), args.repeat)
    own_on = min(spent)
    a = t_on[2].acquisition
    r = a.region
    entry = dt.datetime.fromtimestamp(a.entry_ns / 1e9, dt.timezone.utc).strftime("%H:%M:%S.%f")[:-3]
    print(f"element set {a.age_days:.2f} days old at the entry {entry}Z, {a.range_m / 1e3:.0f} km: orbit 1 sigma "
          f"{a.orbit_sigma_rad[0] * 1e6:.0f} x {a.orbit_sigma_rad[1] * 1e6:.0f} urad, geometry "
          f"{a.geometry_rad * 1e6:.0f} urad, Earth orientation {a.earth_orientation_rad * 1e6:.1f} urad -> "
          f"{r.k_sigma:g}-sigma region {2e3 * r.semi_major_rad:.2f} x {2e3 * r.semi_minor_rad:.2f} mrad at "
          f"{math.degrees(r.orientation_rad):+.2f} deg from along-track; open loop fits: {a.fits_open_loop}; element "
          f"set at most {a.max_age_days:.3g} d, ephemeris {a.max_ephemeris_sigma_m:.3g} m")
    for pattern in ScanPattern:
        result = plan(dataclasses.replace(on, pattern=pattern)).acquisition
        if result.scan is None:
            print(f"  {pattern.value}: no scan ({result.reason})")
            continue
        s, c = result.scan, result.coverage
        times = " / ".join("never" if c.time_to(q) is None else f"{c.time_to(q):.2f}" for q in (0.5, 0.9, 0.99))
        print(f"  {pattern.value}: scan of {2e3 * s.ellipse.semi_major_rad:.2f} x "
              f"{2e3 * s.ellipse.semi_minor_rad:.2f} mrad, {s.duration_s:.2f} s ({result.samples} samples, "
              f"{len(c.time_s)} frames, path {s.path_length_rad * 1e3:.0f} mrad, {result.slowdowns} slow-down(s)); "
              f"coverage {100 * c.coverage[-1]:.2f} %, P(detect) {c.p_detect[-1]:.5f} at its end, 0.5 / 0.9 / 0.99 "
              f"after {times} s" + ("" if result.planned else f"; not laid: {result.reason}"))
    print(f"  plan at {args.rate:g} Hz, best of {args.repeat}: without acquisition {t_none[0]:.2f} s "
          f"({t_none[1]:.2f} s CPU), with the verdicts {t_off[0]:.2f} s ({t_off[1]:.2f}), with the scan laid "
          f"{t_on[0]:.2f} s ({t_on[1]:.2f}); the acquisition's own step {own_off:.3f} s (verdicts) and "
          f"{own_on:.3f} s (the scan laid)")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=50.0)
    parser.add_argument("--config", default=str(REPO / "config" / "designed-example.toml"))
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)

    from tracker.cli.config import load_config
    import tracker.plan.scanplan as scanplan
    from tracker.sky.earth import earth_orientation, load_ephemeris
    from tracker.sky.elements import shipped_sample
    from tracker.sky.orbit import Observation, Target

    spent = []
    inner = scanplan.plan_acquisition

    def timed_acquisition(*a, **k):  # the acquisition's own share of a plan (what the whole plan's noise hides)
        t = time.perf_counter()
        out = inner(*a, **k)
        spent.append(time.perf_counter() - t)
        return out

    scanplan.plan_acquisition = timed_acquisition
    config = load_config(args.config)
    earth = earth_orientation(config.earth)
    start = dt.datetime(2026, 12, 14, tzinfo=dt.timezone.utc)
    shipped = shipped_sample()[0]
    for shift_days in (0.0, 2.83):
        element_set = dataclasses.replace(shipped, epoch_utc=shipped.epoch_utc - dt.timedelta(days=shift_days))
        observation = Observation(Target(element_set, earth.timescale), config.station, earth, load_ephemeris())
        _report(config, observation, start, args, spent)


if __name__ == "__main__":
    sys.exit(main())
