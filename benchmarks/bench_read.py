"""Benchmark reading a recording back: `tracker.read_trajectory` and `tracker export` on the ten-minute pass
of benchmarks/scenario.py, against the plan that wrote it. Each run is a fresh process, timed whole
(imports included); peak memory is the child's max RSS, CPU its user + system time.

    python benchmarks/bench_read.py                  # 1 kHz: plan, read_trajectory, export
    python benchmarks/bench_read.py --rates 100 1000 # several rates
    python benchmarks/bench_read.py --plain          # also the plain route (mcap reader + json.loads; minutes at 1 kHz)
    python benchmarks/bench_read.py --split          # also where the time of the export goes
    python benchmarks/bench_read.py --against ../main --repeat 4  # this checkout and another, alternately
    python benchmarks/bench_read.py --aim            # issue 17's aims: the shipped pass at 1 and 10 kHz

``--against`` times read_trajectory and export of the same recording in this checkout and in another
one (e.g. ``git archive main | tar -x -C /tmp/main``), one after the other, ``--repeat`` times, so that
both see the same minutes of a shared machine; it prints every run and the medians.

``--aim`` plans the shipped configuration's first pass from 2026-12-14 at 1 kHz and 10 kHz and reads each
back in a fresh process: samples per second of the whole process (imports included) and its peak RSS
against the bytes of the arrays returned (issue 17: >= 1 M samples/s and <= 1.5 x at 1 kHz, <= 3.5 s at
10 kHz). It does so for every encoding ``tracker plan --encoding`` offers (JSON alone until the protobuf
recordings land: ``ENCODINGS`` and the plan's ``--help`` decide, nothing else needs to change).

Target (issue 10 section 5): read_trajectory and export of 1 kHz within the time and memory of the plan
that wrote it; aim under 2 s and 600 MB.
"""

import argparse
import json
from pathlib import Path
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout's tracker, not the installed one
from aims import Measured, report  # noqa: E402
from bench_plan import PASS, ROOT, import_list  # noqa: E402
from timing import run_child  # noqa: E402

from scenario import write_scenario  # noqa: E402

ENCODINGS = ("json", "protobuf")  # those the plan's --help names are measured; JSON is the plan's default
SHIPPED = ["--start", "2026-12-14T00:00:00Z"]  # the shipped configuration's first pass of that day


def timed(command):
    """Run ``command`` in ROOT; return (wall seconds, CPU seconds, peak RSS in MB, stdout)."""
    child = run_child(command, ROOT)
    return child.seconds, child.cpu_s, child.peak_mb, child.stdout


def read(path, fast, root=ROOT):
    code = (f"import tracker.record.read as r; t = r.read_trajectory({str(path)!r}, fast={fast}); "
            "print(len(t.time_ns))")
    child = run_child([sys.executable, "-c", code], root)
    return child.seconds, child.cpu_s, child.peak_mb, child.stdout


def encodings():
    """The encodings of ENCODINGS this checkout's ``tracker plan`` can write (JSON when it has no --encoding)."""
    text = run_child([sys.executable, "-m", "tracker", "plan", "--help"], ROOT).stdout.decode()
    return [e for e in ENCODINGS if "--encoding" in text and e in text] or ["json"]


def aim_rows():
    """Issue 17's read rows: read_trajectory of the shipped pass at 1 kHz and 10 kHz, per encoding."""
    code = ("import sys, numpy as np, tracker.record.read as r; t = r.read_trajectory(sys.argv[1]); "
            "print(len(t.time_ns), sum(v.nbytes for v in vars(t).values() if isinstance(v, np.ndarray)))")
    with tempfile.TemporaryDirectory() as folder:
        for encoding in encodings():
            for rate in (1000, 10000):
                recording = Path(folder) / f"shipped-{rate}.mcap"
                extra = [] if encoding == "json" else ["--encoding", encoding]
                run_child([sys.executable, "-m", "tracker", "plan", *SHIPPED, "--rate", str(rate), *extra,
                           "--out", str(recording)], ROOT)
                child = run_child([sys.executable, "-c", code, str(recording)], ROOT, ok=(0,))
                samples, array_bytes = map(int, child.stdout.split())
                recording.unlink()
                rate_s = samples / child.seconds
                ratio = child.peak_mb * 2**20 / array_bytes
                if rate == 1000:
                    met = rate_s >= 1e6 and ratio <= 1.5
                    figure = (f"{child.seconds:.2f} s wall ({child.cpu_s:.2f} s CPU), {rate_s / 1e3:,.0f} k samples/s "
                              f"({samples / child.cpu_s / 1e3:,.0f} k per CPU second); peak {child.peak_mb:.0f} MB = "
                              f"{ratio:.2f} x the {array_bytes / 2**20:.0f} MB of arrays; {samples:,} samples")
                else:
                    met = child.seconds <= 3.5
                    figure = (f"{child.seconds:.2f} s wall ({child.cpu_s:.2f} s CPU), {child.peak_mb:.0f} MB; "
                              f"{samples:,} samples")
                report(Measured(f"read-{rate}", figure + f" [{encoding}]", met, child.seconds, child.cpu_s,
                                child.peak_mb, {"encoding": encoding, "samples": samples,
                                                "array_mb": array_bytes / 2**20}))


def alternate(recording, csv_path, other, repeat):
    """read_trajectory and export in this checkout and in ``other``, alternately; print runs and medians."""
    import statistics

    runs = {}
    for k in range(repeat):
        for name, root in (("this", ROOT), ("other", Path(other).resolve())):
            for what, command in (("read_trajectory", None),
                                  ("tracker export", [sys.executable, "-m", "tracker", "export", str(recording),
                                                      "--csv", str(csv_path)])):
                child = read(recording, True, root) if command is None else \
                    (lambda c: (c.seconds, c.cpu_s, c.peak_mb, c.stdout))(run_child(command, root))
                runs.setdefault((name, what), []).append(child[:3])
                print(f"{'':>6}  {what + ' (' + name + ')':<30} {child[0]:>7.2f}s {child[1]:>7.2f}s {child[2]:>6.0f}MB"
                      f"   run {k + 1}")
    print(f"\n  medians of {repeat} (this = {ROOT}, other = {Path(other).resolve()})")
    for (name, what), values in runs.items():
        wall, cpu, peak = (statistics.median(v[i] for v in values) for i in range(3))
        print(f"{'':>6}  {what + ' (' + name + ')':<30} {wall:>7.2f}s {cpu:>7.2f}s {peak:>6.0f}MB")


def split_export(recording, csv_path, folder):
    """Where the time of ``tracker export`` goes (benchmarks/split.py)."""
    command = ["export", str(recording), "--csv", str(csv_path)]
    _, modules = import_list(["-m", "tracker", *command], folder)
    start = time.perf_counter()
    child = subprocess.run([sys.executable, str(Path(__file__).resolve().parent / "split.py"), str(modules), *command],
                           capture_output=True, text=True, cwd=ROOT, check=False)
    wall = time.perf_counter() - start
    doc = json.loads(child.stderr.strip().splitlines()[-1])
    cpu = dict(doc["stages_cpu"], imports=doc["imports_cpu"])
    rows = [("interpreter start and exit", wall - doc["before"] - doc["imports"] - doc["run"]),
            ("imports", doc["imports"])] + sorted(doc["stages"].items(), key=lambda item: -item[1])
    print(f"\n  export split: {wall:.2f} s whole process, {doc['process_cpu']:.2f} s CPU (all threads)")
    for name, seconds in rows:
        mine = f"{cpu[name]:6.3f} s" if name in cpu else ""
        print(f"    {name:<40} {seconds:6.3f} s wall  {mine} main-thread CPU")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--aim", action="store_true", help="only issue 17's aims (the shipped pass, 1 and 10 kHz)")
    parser.add_argument("--rates", type=float, nargs="+", default=[1000.0])
    parser.add_argument("--plain", action="store_true", help="also time the plain route (slow)")
    parser.add_argument("--split", action="store_true", help="also show where the time of the export goes")
    parser.add_argument("--against", metavar="CHECKOUT", help="also time another checkout, alternately")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each with --against (default 3)")
    args = parser.parse_args()
    if args.aim:
        aim_rows()
        return
    with tempfile.TemporaryDirectory() as folder:
        config, tle = write_scenario(folder)
        common = ["--config", str(config), "--tle", str(tle), *PASS]
        print(f"{'rate':>6}  {'what':<22} {'wall':>8} {'CPU':>8} {'peak':>8}")
        for rate in args.rates:
            recording = Path(folder) / f"pass-{rate:g}.mcap"
            plan = timed([sys.executable, "-m", "tracker", "plan", *common, "--rate", f"{rate:g}",
                          "--out", str(recording), "--json"])
            samples = json.loads(plan[3])["tracked"]["samples"]
            size = recording.stat().st_size / 1e6
            print(f"{rate:>6g}  {'plan (writes it)':<22} {plan[0]:>7.2f}s {plan[1]:>7.2f}s {plan[2]:>6.0f}MB"
                  f"   {samples} samples, {size:.1f} MB file")
            fast = read(recording, True)
            print(f"{'':>6}  {'read_trajectory':<22} {fast[0]:>7.2f}s {fast[1]:>7.2f}s {fast[2]:>6.0f}MB")
            export = timed([sys.executable, "-m", "tracker", "export", str(recording), "--csv",
                            str(Path(folder) / "legs.csv")])
            print(f"{'':>6}  {'tracker export':<22} {export[0]:>7.2f}s {export[1]:>7.2f}s {export[2]:>6.0f}MB"
                  f"   {(Path(folder) / 'legs.csv').stat().st_size / 1e6:.1f} MB CSV")
            if args.plain:
                plain = read(recording, False)
                print(f"{'':>6}  {'read_trajectory plain':<22} {plain[0]:>7.2f}s {plain[1]:>7.2f}s "
                      f"{plain[2]:>6.0f}MB   {plain[0] / fast[0]:.1f}x the fast route's time")
            if args.split:
                split_export(recording, Path(folder) / "split.csv", folder)
            if args.against:
                alternate(recording, Path(folder) / "legs.csv", args.against, args.repeat)


if __name__ == "__main__":
    main()
