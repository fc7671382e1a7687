"""Issue 16's acceptance, full size: the closed loop on the shipped default (designed) platform and pass.

    python benchmarks/bench_loop.py                     # the acceptance, in real time (the pass's length)
    python benchmarks/bench_loop.py --open-loop         # the same run with no camera, beside it
    python benchmarks/bench_loop.py --sweep             # camera latency x lead, on the short pass (real time)

Three real processes over loopback (``tests/loop_rig.py``): ``tracker controller-sim`` (its actuators' first-order
lag, 20 ms), ``tracker camera-sim --time-bias-s 0.5 --cross-track-m 300`` (noise 10 urad, 20 frames a second,
50 ms latency: the ``[acquisition]`` defaults) and ``tracker track --rehearse --corrections``. Printed: when the
camera's first OFFSET came and when the loop locked (seconds from the start of tracking, of the pass), the true
pointing residual (camera-sim's ``/pointing/residual``: true minus pointed from the legs the actuators reached;
and, independently, the track recording's STATUS lengths through forward kinematics against the truth) from
5 s after the lock to the end of the tracked window, its median, 95 % and max against 10 % of the eq. (23)
budget, and the time-bias and cross-track estimates' errors. ``--sweep`` runs the short pass in real time with
camera latencies and leads growing (:data:`SWEEP`) to find where the loop breaks.
"""

import argparse
import json
from pathlib import Path
import sys
import tempfile

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.loop_rig import read_mcap, residual_from_status, run_loop  # noqa: E402

NS_PER_S = 1_000_000_000
BIAS_S, CROSS_M = 0.5, 300.0
SETTLE_S = 5.0  # of the pass, after the lock
SHORT_PASS = str(Path(__file__).resolve().parents[1] / "tests" / "data" / "loop-short-pass.toml")


def figures(run, speed, config=None):
    """The acceptance's figures of a :func:`run_loop` result (a dict; residuals in urad, times in s of the pass)."""
    tracks, metadata = read_mcap(run["track_path"])
    summary = json.loads(metadata["pass"]["summary"])
    budget_urad = summary["pointing_budget"]["budget_urad"]
    track = {k: json.loads(v) for k, v in metadata["track"].items() if k in ("run_start_ns", "plan_start_ns")}
    corrections = (run["track"] or {}).get("corrections")
    legs = tracks["/hexapod/legs"]
    phases = [m.get("phase") for m in legs]
    tracked = [i for i, p in enumerate(phases) if p in ("track", "acquire")]
    track_first_ns = int(legs[tracked[0]]["log_ns"])  # the plan's channels are on the run's timeline
    track_last_ns = int(legs[tracked[-1]]["log_ns"])
    out = {"budget_urad": budget_urad, "limit_urad": 0.1 * budget_urad,
           "tracked_s": (track_last_ns - track_first_ns) * speed / NS_PER_S}
    if corrections is not None and corrections["lock"] is not None:
        lock_ns = int(corrections["lock"]["time_ns"])
        offsets = [o for o in tracks.get("/correction/offsets", []) if o["kind"] == "offset"]
        first_offset_ns = min(o["time_ns"] for o in offsets) if offsets else None
        out["first_offset_after_track_start_s"] = (None if first_offset_ns is None
                                                   else (first_offset_ns - track_first_ns) * speed / NS_PER_S)
        out["lock_after_track_start_s"] = (lock_ns - track_first_ns) * speed / NS_PER_S
        out["locks"], out["counts"] = len(corrections["locks"]), corrections["counts"]
        out["lag_ms"], out["advance_ms"] = corrections["lag_s"] * 1e3, corrections["advance_s"] * 1e3
        e = corrections["estimate"]
        out["time_bias_error_ms"] = (e["time_bias_s"] - BIAS_S) * 1e3
        out["sigma_time_bias_ms"] = e["sigma_time_bias_s"] * 1e3
        out["cross_track_error_m"] = e["cross_track_m"] - CROSS_M
        settled_ns = lock_ns + int(SETTLE_S / speed * NS_PER_S)
        est = [m for m in tracks.get("/correction/estimate", []) if settled_ns <= m["log_ns"] <= track_last_ns]
        if est:
            out["time_bias_error_max_ms"] = max(abs(m["time_bias_s"] - BIAS_S) for m in est) * 1e3
        camera, _ = read_mcap(run["camera_path"])
        frames = [r for r in camera["/pointing/residual"] if settled_ns <= r["log_ns"] <= track_last_ns]
        out["camera_residual"] = _stats(np.array([r["magnitude_urad"] for r in frames]))
        out["camera_residual"]["in_field"] = int(sum(bool(r["in_field"]) for r in frames))
    else:
        settled_ns = track_first_ns
        out["lock_after_track_start_s"] = None
    sky_t, residual_rad = residual_from_status(run["track_path"], config, BIAS_S, CROSS_M)
    status_ns = track["run_start_ns"] + (sky_t / speed * NS_PER_S).astype(np.int64)
    keep = (status_ns >= settled_ns) & (status_ns <= track_last_ns)
    out["status_residual"] = _stats(residual_rad[keep] * 1e6)
    return out


def _stats(values_urad):
    if not len(values_urad):
        return {"samples": 0}
    return {"samples": int(len(values_urad)), "median_urad": float(np.median(values_urad)),
            "p95_urad": float(np.percentile(values_urad, 95)), "max_urad": float(np.max(values_urad))}


def _print(title, f):
    print(f"== {title}")
    print(json.dumps(f, indent=1, default=float))
    for key in ("camera_residual", "status_residual"):
        s = f.get(key)
        if s and s.get("samples"):
            verdict = "within" if s["max_urad"] <= f["limit_urad"] else "OUTSIDE"
            print(f"{key}: median {s['median_urad']:.1f}, 95 % {s['p95_urad']:.1f}, max {s['max_urad']:.1f} urad "
                  f"({s['samples']} samples): {verdict} 10 % of the {f['budget_urad']:.0f} urad budget")


SWEEP = ((2.0, 0.05), (2.0, 0.5), (2.0, 1.0), (2.0, 2.0), (5.0, 2.0), (2.0, 4.0))  # (lead_s, camera latency_s)


def sweep(root):
    """The loop against the camera's latency and the lead, in real time on the short pass, with offsets kept up to
    10 s old (``acquisition.max_offset_age_s``: its 0.5 s default would refuse every offset of a later camera)."""
    config = root / "sweep.toml"
    config.write_text(Path(SHORT_PASS).read_text().replace("[acquisition]", "[acquisition]\nmax_offset_age_s = 10.0"))
    for lead_s, latency_s in SWEEP:
        where = root / f"lead{lead_s:g}-latency{latency_s:g}"
        where.mkdir(exist_ok=True)
        run = run_loop(where, config=str(config), speed=1.0, rate_hz=10, lead_s=lead_s, latency_s=latency_s)
        f = figures(run, 1.0, str(config))
        s, nan = f.get("camera_residual", {}), float("nan")
        print(f"lead {lead_s:g} s, camera latency {latency_s:g} s: exit {run['track_code']}, lock "
              f"{f['lock_after_track_start_s']} s after the scan's start; from lock + 5 s residual median "
              f"{s.get('median_urad', float('nan')):.1f}, 95 % {s.get('p95_urad', float('nan')):.1f}, max "
              f"{s.get('max_urad', float('nan')):.1f} urad ({s.get('samples', 0)} frames); time bias error "
              f"{f.get('time_bias_error_ms', nan):+.2f} ms (max {f.get('time_bias_error_max_ms', nan):.2f})",
              flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speed", type=float, default=1.0)
    parser.add_argument("--open-loop", action="store_true")
    parser.add_argument("--sweep", action="store_true")
    parser.add_argument("--keep", metavar="DIR", help="write the recordings here (default: a temporary directory)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        root = Path(args.keep or scratch)
        root.mkdir(parents=True, exist_ok=True)
        if args.sweep:
            sweep(root)
            return
        run = run_loop(root, speed=args.speed, corrections=not args.open_loop)
        if run["track_code"] != 0:
            print(run["track_err"][-2000:])
        _print("open loop (no camera)" if args.open_loop else "closed loop", figures(run, args.speed))


if __name__ == "__main__":
    main()
