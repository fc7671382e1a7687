"""Benchmark the two message encodings (issue 17 item 2): the ten-minute pass of benchmarks/scenario.py planned
as JSON and as protobuf, then `read_trajectory` of each, alternately, in fresh processes. Each run is timed
whole (imports included): wall, CPU (user + system, all threads), the child's peak RSS, and the bytes of the
arrays read_trajectory returns (what the peak is measured against); and the call alone (wall and the
process's CPU around read_trajectory), from which the samples/s.

    python benchmarks/bench_encoding.py                 # 1 kHz, 3 reads of each encoding, alternately
    python benchmarks/bench_encoding.py --rates 100 1000 --repeat 5

Aim (issue 17): read_trajectory >= 1 M samples/s, peak memory <= 1.5 x the arrays returned.
"""

import argparse
import json
from pathlib import Path
import statistics
import sys
import tempfile

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout's tracker, not the installed one
from bench_plan import PASS, ROOT  # noqa: E402
from timing import run_child  # noqa: E402

from scenario import write_scenario  # noqa: E402

ENCODINGS = ("json", "protobuf")
_READ = ("import time, numpy as np, tracker.record.read as r; w, c = time.perf_counter(), time.process_time(); "
         "t = r.read_trajectory({path!r}); w, c = time.perf_counter() - w, time.process_time() - c; "
         "print(len(t.time_ns), sum(v.nbytes for v in vars(t).values() if isinstance(v, np.ndarray)), w, c)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rates", type=float, nargs="+", default=[1000.0])
    parser.add_argument("--repeat", type=int, default=3, help="reads of each encoding (default 3)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        config, tle = write_scenario(folder)
        common = ["--config", str(config), "--tle", str(tle), *PASS]
        print(f"{'rate':>6}  {'what':<30} {'wall':>8} {'CPU':>8} {'peak':>8}")
        for rate in args.rates:
            paths = {}
            for encoding in ENCODINGS:  # plans alternately too: one of each, in turn
                paths[encoding] = Path(folder) / f"pass-{rate:g}-{encoding}.mcap"
                plan = run_child([sys.executable, "-m", "tracker", "plan", *common, "--rate", f"{rate:g}",
                                  "--encoding", encoding, "--out", str(paths[encoding]), "--json"], ROOT)
                samples = json.loads(plan.stdout)["tracked"]["samples"]
                print(f"{rate:>6g}  {'plan ' + encoding:<30} {plan.seconds:>7.2f}s {plan.cpu_s:>7.2f}s "
                      f"{plan.peak_mb:>6.0f}MB   {samples} tracked samples, "
                      f"{paths[encoding].stat().st_size / 1e6:.1f} MB file")
            runs = {encoding: [] for encoding in ENCODINGS}
            for k in range(args.repeat):
                for encoding in ENCODINGS:
                    child = run_child([sys.executable, "-c", _READ.format(path=str(paths[encoding]))], ROOT)
                    words = child.stdout.split()
                    count, array_bytes, call_s, call_cpu_s = int(words[0]), int(words[1]), *map(float, words[2:])
                    runs[encoding].append((child.seconds, child.cpu_s, child.peak_mb, call_s, call_cpu_s))
                    print(f"{'':>6}  {'read_trajectory ' + encoding:<30} {child.seconds:>7.2f}s {child.cpu_s:>7.2f}s "
                          f"{child.peak_mb:>6.0f}MB   run {k + 1}: the call {call_s:.2f}s wall {call_cpu_s:.2f}s CPU, "
                          f"{count / call_s / 1e6:.2f} M samples/s; arrays {array_bytes / 1e6:.0f} MB")
            print(f"{'':>6}  medians of {args.repeat} ({count} samples, arrays {array_bytes / 1e6:.0f} MB)")
            for encoding, values in runs.items():
                wall, cpu, peak, call_s, call_cpu_s = (statistics.median(v[i] for v in values) for i in range(5))
                print(f"{'':>6}  {'read_trajectory ' + encoding:<30} {wall:>7.2f}s {cpu:>7.2f}s {peak:>6.0f}MB   "
                      f"the call {call_s:.2f}s wall {call_cpu_s:.2f}s CPU: {count / call_s / 1e6:.2f} M samples/s "
                      f"({count / call_cpu_s / 1e6:.2f} per CPU second), "
                      f"peak {peak * 1e6 / array_bytes:.2f} x the arrays")


if __name__ == "__main__":
    main()
