"""The pass search of an OEM target, and the numbers behind its search route (tracker.sky.ephemeris).

    python benchmarks/bench_oem_search.py

Writes a day of the shipped sample's orbit as an EME2000 OEM (60 s, Lagrange 9) into a temporary folder, then:

- the Earth-fixed position for the search, 30 and 3000 times a call: the exact route (the OEM's GCRS state
  turned by Skyfield's itrs.rotation_at, nutation series and all) against EphemerisTarget.search_itrs_m
  (C = Rz(ERA - GAST) N P B interpolated between exact nodes, ERA and the pole per time), and the TLE's
  own search route (SGP4 TEME by GMST 1982) for scale;
- the search route's error against the exact one for node spacings of 2 h to 10 min, and the one-time cost
  of the nodes over a day;
- find_passes over a day for the OEM and for the TLE.
"""

import datetime as dt
from pathlib import Path
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from timing import best  # noqa: E402


def write_oem(path, target, timescale, epoch):
    from skyfield.framelib import ICRS_to_J2000

    from tracker.sky.orbit import times

    offsets = np.arange(0.0, 86400.5, 60.0)
    r, v = target.gcrs_state_m(times(timescale, epoch, offsets))
    r, v = r @ ICRS_to_J2000.T / 1e3, v @ ICRS_to_J2000.T / 1e3
    stamp = [(epoch + dt.timedelta(seconds=float(s))).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] for s in offsets]
    lines = ["CCSDS_OEM_VERS = 2.0", f"CREATION_DATE = {stamp[0]}", "ORIGINATOR = BENCHMARK", "META_START",
             "OBJECT_NAME = SAMPLE", "OBJECT_ID = 2026-999A", "CENTER_NAME = EARTH", "REF_FRAME = EME2000",
             "TIME_SYSTEM = UTC", f"START_TIME = {stamp[0]}", f"STOP_TIME = {stamp[-1]}", "INTERPOLATION = LAGRANGE",
             "INTERPOLATION_DEGREE = 9", "META_STOP"]
    lines += [f"{e} {a[0]:.9f} {a[1]:.9f} {a[2]:.9f} {b[0]:.12f} {b[1]:.12f} {b[2]:.12f}"
              for e, a, b in zip(stamp, r, v)]
    path.write_text("\n".join(lines) + "\n")
    return path


def main():
    from skyfield.framelib import itrs

    from tracker.cli.config import load_config
    from tracker.sky import ephemeris as eph
    from tracker.sky.earth import earth_orientation, load_ephemeris
    from tracker.sky.elements import shipped_sample
    from tracker.sky.orbit import Observation, Target, times
    from tracker.sky.passes import find_passes, search_elevation_deg

    config = load_config()
    earth = earth_orientation(config.earth)
    ts = earth.timescale
    element_set = shipped_sample()[0]
    epoch = element_set.epoch_utc
    tle = Observation(Target(element_set, ts), config.station, earth, load_ephemeris())
    with tempfile.TemporaryDirectory() as folder:
        source = eph.read_ephemeris(write_oem(Path(folder) / "day.oem", tle.target, ts, epoch))

    def observation():
        return Observation(eph.EphemerisTarget(source, ts), config.station, earth, tle.ephemeris)

    oem = observation()
    print("Earth-fixed position of the OEM for the search, per call (best of 5):")
    for n in (30, 3000):
        offsets = np.linspace(3600.0, 7200.0, n)

        def exact(offsets=offsets):  # a fresh Time each call: Skyfield caches its matrices on the Time
            t = times(ts, epoch, offsets)
            r, _ = oem.target.gcrs_state_m(t)
            return np.einsum("ijn,nj->ni", itrs.rotation_at(t), r)

        oem.target.search_itrs_m(times(ts, epoch, offsets))  # the nodes of this hour, once
        exact_s, _ = best(exact, repeat=5)
        cheap_s, _ = best(lambda offsets=offsets: oem.target.search_itrs_m(times(ts, epoch, offsets)), repeat=5)
        tle_s, _ = best(lambda n=n: search_elevation_deg(tle, epoch, np.linspace(3600.0, 7200.0, n)), repeat=5)
        print(f"  {n:5d} times: exact {exact_s * 1e3:7.2f} ms, search route {cheap_s * 1e3:6.2f} ms "
              f"({exact_s / cheap_s:4.1f}x); the TLE's whole search elevation {tle_s * 1e3:6.2f} ms")

    t = times(ts, epoch, np.linspace(0.0, 86400.0, 4001))
    r, _ = oem.target.gcrs_state_m(t)
    exact = np.einsum("ijn,nj->ni", itrs.rotation_at(t), r)
    print("Search route against the exact one over the day (4001 times), by node spacing:")
    for spacing in (7200.0, 3600.0, 1800.0, 600.0):
        kept, eph.ROTATION_NODE_S = eph.ROTATION_NODE_S, spacing
        try:
            target = eph.EphemerisTarget(source, ts)
            start = time.perf_counter()
            error = np.linalg.norm(target.search_itrs_m(t) - exact, axis=1).max()
            first_s = time.perf_counter() - start
        finally:
            eph.ROTATION_NODE_S = kept
        print(f"  {spacing:6.0f} s: {error:.2e} m ({error / 6.7e6:.1e} rad at 6700 km); first call, "
              f"{len(target._pages) * eph.PAGE_NODES} nodes included: {first_s * 1e3:.0f} ms")

    day = epoch + dt.timedelta(days=1)
    oem_s, found = best(lambda: find_passes(observation(), epoch, day, config.pointing, config.limits.beta_max_rad),
                        repeat=3)
    tle_s, found_tle = best(lambda: find_passes(tle, epoch, day, config.pointing, config.limits.beta_max_rad),
                            repeat=3)
    print(f"find_passes over a day: OEM {oem_s:.2f} s ({len(found)} passes, a fresh target: nodes included), "
          f"TLE {tle_s:.2f} s ({len(found_tle)} passes)")


if __name__ == "__main__":
    main()
