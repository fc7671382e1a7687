"""What one frame of ``tracker camera-sim`` costs, and the truth's window of Skyfield knots.

    python benchmarks/bench_camera.py

- a frame's work (tracker.plan.camera): the lengths at the exposure from 100 STATUS replies, the forward
  kinematics of one pose from the previous frame's, the camera frame, offsets, the field;
- the true directions of a block of a second of exposures (20) from an evaluated window, and one
  exposure at a time (why the camera takes a block: each call interpolates from the window's knots);
- a window of the truth (tracker.sky.truth): Skyfield every second over 600 s, against 120 s (why the
  window is a whole pass: it is evaluated once, when the run's timeline arrives).
"""

import datetime as dt
from pathlib import Path
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from timing import best  # noqa: E402


def main():
    from tracker.cli.common import observations
    from tracker.cli.config import load_config
    from tracker.hexapod.attitude import Convention, rotation_matrix
    from tracker.hexapod.kinematics import leg_lengths_m
    from tracker.plan.camera import camera_axes_enu, camera_offsets_rad, in_field, lengths_at, pointed_poses
    from tracker.sky.elements import shipped_sample
    from tracker.sky.orbit import Observation
    from tracker.sky.truth import BiasedTarget, TrueSky
    from tracker.timeutil import utc_ns

    config = load_config(None)
    geometry = config.geometry
    q = rotation_matrix(np.array([0.3]), np.array([0.1]), Convention.TILT)
    home = np.asarray(geometry.home_position_m)
    lengths_mm = leg_lengths_m(home[None], q, geometry) * 1e3
    status_ns = np.arange(100) * 50_000_000
    status_mm = lengths_mm + np.linspace(0.0, 0.01, 100)[:, None]
    base = config.station.base_from_enu()
    s = np.array([[0.0, 0.0, 1.0]])

    def frame():
        lengths, _ = lengths_at(np.array([4_925_000_000]), status_ns, status_mm)
        _, rotation, _ = pointed_poses(lengths * 1e-3, geometry, home, q[0])
        axes = camera_axes_enu(rotation, base)
        return camera_offsets_rad(s, axes), in_field(s, axes, 4e-3)

    def fk():
        return pointed_poses(status_mm[-1:] * 1e-3, geometry, home, q[0])

    n = 200
    seconds, _ = best(lambda: [frame() for _ in range(n)])
    fk_s, _ = best(lambda: [fk() for _ in range(n)])
    print(f"a frame's work: {seconds / n * 1e3:.2f} ms ({fk_s / n * 1e3:.2f} ms of it forward kinematics)")

    predicted = observations(config, shipped_sample())[0]
    truth = Observation(BiasedTarget(predicted.target, 0.5, 300.0), predicted.station, predicted.earth,
                        predicted.ephemeris)
    start = utc_ns(dt.datetime(2026, 12, 14, 1, 39, 8, tzinfo=dt.timezone.utc))
    for window_s in (120.0, 600.0):
        def window(window_s=window_s):
            sky = TrueSky(truth, config.pointing, window_s=window_s)
            sky.directions(np.array([start]))
            return sky
        seconds, sky = best(window)
        print(f"a {window_s:g} s window of the truth: {seconds:.3f} s")
    block = start + 50_000_000 * np.arange(20)
    seconds, _ = best(lambda: [sky.directions(block) for _ in range(20)])
    print(f"the true directions of a block of 20 exposures: {seconds / 20 * 1e3:.2f} ms")
    seconds, _ = best(lambda: [sky.directions(block[k:k + 1]) for k in range(20)])
    print(f"... of one exposure at a time: {seconds / 20 * 1e3:.2f} ms each")


if __name__ == "__main__":
    main()
