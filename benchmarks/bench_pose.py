"""Benchmark the pose work: tracker.hexapod.posework.pose_work against the per-function route it replaced in the
plan (sensitivities, envelopes, LAPACK's eigvalsh and inv, the argsort zonotopes, joint_state), per pose, CPU
time of this process (``time.process_time``: a loaded machine disturbs it less than the wall clock), the best
of three, and each kernel of tracker.hexapod.batched beside what it replaces.

    python benchmarks/bench_pose.py              # 40,000 poses of the bench platform (the paper's)
    python benchmarks/bench_pose.py --poses 200000
"""

import argparse
from pathlib import Path
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout's tracker, not the installed one

import numpy as np  # noqa: E402


def cpu_best(function, repeat=3):
    """The least CPU seconds of ``repeat`` calls of ``function()``."""
    times = []
    for _ in range(repeat):
        t = time.process_time()
        function()
        times.append(time.process_time() - t)
    return min(times)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=40_000)
    args = parser.parse_args()
    from tracker.cli.config import load_config
    from tracker.hexapod.attitude import rotation_matrix
    from tracker.hexapod.batched import omega_rows, symmetric_extremes, zonotope_max_norm_soa
    from tracker.hexapod.boresight import boresight_rows, max_norm_over_box
    from tracker.hexapod.envelopes import envelope_rss_m, envelope_worst_m, sensitivities
    from tracker.hexapod.joints import joint_state
    from tracker.hexapod.kinematics import condition_number, jacobian_from_legs
    from tracker.hexapod.posework import pose_work
    from tracker.plan.budget import hexapod_geometry_error_rad

    hexapod = load_config("paper").hexapod
    geometry, limits = hexapod.geometry, hexapod.limits
    rng = np.random.default_rng(1)
    n = args.poses
    alpha, beta = rng.uniform(0, 2 * np.pi, n), rng.uniform(0, limits.beta_max_rad, n)
    position = np.broadcast_to(np.asarray(geometry.home_position_m, dtype=float), (n, 3))

    def old():
        for k in range(0, n, 4096):  # the plan's chunks
            a, b, r = alpha[k:k + 4096], beta[k:k + 4096], position[k:k + 4096]
            sens, _ = sensitivities(r, a, b, hexapod.convention, geometry)
            q = rotation_matrix(a, b, hexapod.convention)
            jac = jacobian_from_legs(sens[..., 0:3], np.swapaxes(q @ geometry.platform_joints_m().T, 1, 2))
            condition_number(jac)
            across = boresight_rows(jac, q[:, :, 2])
            max_norm_over_box(across * hexapod.actuator_tolerance_m)
            hexapod_geometry_error_rad(sens, across, hexapod.budget)
            envelope_worst_m(sens, hexapod.budget), envelope_rss_m(sens, hexapod.budget)
            joint_state(r, q, geometry.base_joints_m(), geometry.platform_joints_m(), geometry.home_position_m,
                        limits.base_joint_axis, limits.platform_joint_axis)

    new_s = cpu_best(lambda: pose_work(alpha, beta, geometry.home_position_m, hexapod))
    old_s = cpu_best(old)
    print(f"pose work, {n} poses: per-function route {old_s / n * 1e6:.1f} us per pose, pose_work "
          f"{new_s / n * 1e6:.1f} us ({old_s / new_s:.1f}x), CPU")
    m = 4096
    sym = rng.normal(size=(m, 6, 6))
    sym = sym @ np.swapaxes(sym, 1, 2)
    entries = {(i, j): sym[:, i, j].copy() for i in range(6) for j in range(i, 6)}
    g = rng.normal(size=(m, 2, 8))
    jac = rng.normal(size=(m, 6, 6))
    columns = tuple(np.ascontiguousarray(jac[:, :, k].T) for k in range(6))
    for name, fast, slow in (
            ("extreme eigenvalues of random Gram matrices (tridiagonal + Laguerre vs eigvalsh)",
             lambda: symmetric_extremes(entries), lambda: np.linalg.eigvalsh(sym)),
            ("zonotope, 8 generators (sorting network vs every box vertex)",
             lambda: zonotope_max_norm_soa(g[:, 0].T, g[:, 1].T), lambda: max_norm_over_box(g)),
            ("boresight rows (projections vs inv)", lambda: omega_rows(columns), lambda: np.linalg.inv(jac))):
        f, s = cpu_best(fast), cpu_best(slow)
        print(f"  {name}: {f / m * 1e6:.2f} vs {s / m * 1e6:.2f} us per pose")


if __name__ == "__main__":
    main()
