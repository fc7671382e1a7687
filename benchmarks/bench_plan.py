"""Benchmark `tracker plan` on a ten-minute tracked pass at 10, 100 and 1000 Hz, against the naive way.

The naive way is the same job done plainly: Skyfield at every sample (no interpolation), json.dumps per
message, and mcap's Writer.add_message per message (`tracker plan --no-interpolation --plain-writer`).
Each run is a fresh process, timed whole (imports included); peak memory is the child's max RSS. The
children's bytecode is cached (as an installed package's is) unless ``--cold``: see child_env.

    python benchmarks/bench_plan.py                 # all rates, both ways (the naive 1 kHz run takes minutes)
    python benchmarks/bench_plan.py --rates 10 100  # a subset
    python benchmarks/bench_plan.py --parts         # also the per-message costs behind the design
    python benchmarks/bench_plan.py --split --no-naive --rates 100   # where the time of the process goes
    python benchmarks/bench_plan.py --aim           # issue 17's aims: 100 Hz <= 1.2 s; 1 kHz <= 8 s, <= 600 MB
    python benchmarks/bench_plan.py --aim --cold    # the same, every run compiling tracker (PYTHONDONTWRITEBYTECODE)

Targets (README): 100 Hz under 2 s, 1 kHz under 10 s and 600 MB, at least 5x faster than the naive way.
Where a plan's peak memory is: benchmarks/plan_memory.py; that two recordings hold the same messages:
benchmarks/same_recordings.py.
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout's tracker, not the installed one
from aims import Measured, report  # noqa: E402
from timing import run_child  # noqa: E402

from scenario import write_scenario  # noqa: E402

PASS = ["--start", "2026-12-14T00:00:00Z", "--pass", "5"]
ROOT = Path(__file__).resolve().parent.parent  # the checkout measured: its tracker, not the installed one
ENV = None  # the children's environment (child_env), None: this one's


def child_env(folder, cold):
    """Return the children's environment: tracker's bytecode cached under ``folder`` and warmed by one run, as
    an installed package has its ``.pyc`` (pip compiles them at install). Where ``PYTHONDONTWRITEBYTECODE``
    is set (this machine's shells set it) every run would otherwise compile tracker's ~140 modules from
    source: ~0.3 s of a 100 Hz plan. ``cold``: this environment as it is (None)."""
    if cold:
        return None
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPYCACHEPREFIX"] = str(Path(folder) / "pycache")
    run_child([sys.executable, "-m", "tracker", "plan", *PASS[:2], "--rate", "10", "--out",
               str(Path(folder) / "warm.mcap"), "--json"], ROOT, env=env)
    return env


def run(args, out):
    """Run ``python -m tracker plan ...``; return (seconds, peak RSS in MB, file size in MB, summary, CPU seconds)."""
    child = run_child([sys.executable, "-m", "tracker", "plan", *args, "--out", str(out), "--json"], ROOT, env=ENV)
    return child.seconds, child.peak_mb, out.stat().st_size / 1e6, json.loads(child.stdout), child.cpu_s


def import_list(command, folder):
    """Run ``command`` under ``python -X importtime``; return (seconds of imports, file of the module names)."""
    child = subprocess.run([sys.executable, "-X", "importtime", *command], capture_output=True, text=True, cwd=ROOT,
                           env=ENV)
    names, total = [], 0.0
    for line in child.stderr.splitlines():
        if not line.startswith("import time:") or "|" not in line or "self [us]" in line:
            continue
        _, cumulative, name = line[len("import time:"):].split("|")
        names.append(name.strip())
        if not name.startswith("  "):  # a top-level import: its cumulative time counts once
            total += int(cumulative) / 1e6
    path = Path(folder) / "modules.txt"
    path.write_text("\n".join(names) + "\n")
    return total, path


def split(command, folder, title):
    """Print where the time of one ``python -m tracker COMMAND`` process goes (see benchmarks/split.py)."""
    importtime_total, modules = import_list(["-m", "tracker", *command], folder)
    start = time.perf_counter()
    child = subprocess.run([sys.executable, str(Path(__file__).resolve().parent / "split.py"), str(modules),
                            *command], capture_output=True, text=True, cwd=ROOT, env=ENV)
    wall = time.perf_counter() - start
    doc = json.loads(child.stderr.strip().splitlines()[-1])
    cpu = dict(doc["stages_cpu"], imports=doc["imports_cpu"])
    rows = [("interpreter start and exit", wall - doc["before"] - doc["imports"] - doc["run"]),
            ("imports", doc["imports"])]
    rows += sorted(doc["stages"].items(), key=lambda item: -item[1])
    print(f"\n{title}: {wall:.2f} s whole process, {doc['process_cpu']:.2f} s CPU (instrumented; "
          f"-X importtime says imports {importtime_total:.2f} s)")
    print(f"  {'stage (main thread)':<62} {'wall':>8}  {'share':>6}  {'CPU':>7}")
    for name, seconds in rows:
        mine = f"{cpu[name]:6.3f} s" if name in cpu else ""
        print(f"  {name:<62} {seconds:6.3f} s  {100 * seconds / wall:5.1f} %  {mine}")
    for name, seconds in sorted(doc["threads"].items()):
        print(f"  [worker threads, CPU] {name:<40}                   {seconds:6.3f} s")


def parts():
    """Per-message costs: json.dumps vs tracker.record.jsonlayout, mcap Writer vs the bulk writer, Skyfield vs
    Hermite."""
    import io

    from mcap.writer import Writer
    import numpy as np

    from tracker.record.bulkwriter import BulkWriter
    from tracker.record.messages import LEGS

    n = 20000
    rng = np.random.default_rng(1)
    columns = {f.name: (rng.normal(800, 100, (n, 6)) if f.size else rng.normal(0, 100, n)) for f in LEGS.fields}
    columns["within_limits"] = rng.random((n, 6)) > 0.5
    columns["flags"] = rng.integers(0, 8, (n, 6))
    columns["pose_flags"] = rng.integers(0, 64, n)
    t = time.perf_counter()
    matrix = LEGS.encode_matrix(columns)
    fast = (time.perf_counter() - t) / n
    rows = [{k: (v[i].tolist()) for k, v in columns.items()} for i in range(n)]
    t = time.perf_counter()
    payloads = [json.dumps(r).encode() for r in rows]
    slow = (time.perf_counter() - t) / n
    print(f"encode one /hexapod/legs message: json.dumps {slow * 1e6:.1f} us, fastjson {fast * 1e6:.2f} us "
          f"({slow / fast:.0f}x)")
    times = np.arange(n, dtype=np.int64) * 1_000_000
    stream = io.BytesIO()
    writer = Writer(stream)
    writer.start()
    channel = writer.register_channel("/x", "json", writer.register_schema("x", "jsonschema", b"{}"))
    t = time.perf_counter()
    for ns, p in zip(times.tolist(), payloads):
        writer.add_message(channel, ns, p, ns)
    writer.finish()
    slow = (time.perf_counter() - t) / n
    stream = io.BytesIO()
    bulk = BulkWriter(stream)
    bulk.start()
    channel = bulk.register_channel("/x", "json", bulk.register_schema("x", "jsonschema", b"{}"))
    t = time.perf_counter()
    for k in range(0, n, 3000):
        bulk.add_block([(channel, times[k:k + 3000], matrix[k:k + 3000])])
    bulk.finish()
    fast = (time.perf_counter() - t) / n
    print(f"write one message: mcap Writer.add_message {slow * 1e6:.1f} us, BulkWriter {fast * 1e6:.2f} us "
          f"({slow / fast:.0f}x)")
    import datetime as dt

    from tracker.cli.config import load_config
    from tracker.sky.earth import builtin_earth_orientation, load_ephemeris
    from tracker.sky.elements import shipped_sample
    from tracker.sky.orbit import Observation, Target, line_of_sight, sample_line_of_sight

    config = load_config()
    earth = builtin_earth_orientation()
    observation = Observation(Target(shipped_sample()[0], earth.timescale), config.station, earth, load_ephemeris())
    epoch = dt.datetime(2026, 12, 14, tzinfo=dt.timezone.utc)
    offsets = np.arange(5948.0, 6008.0, 0.01)
    t = time.perf_counter()
    sample_line_of_sight(observation, epoch, offsets)
    slow = (time.perf_counter() - t) / len(offsets)
    t = time.perf_counter()
    line_of_sight(observation, epoch, offsets, 1.0)
    fast = (time.perf_counter() - t) / len(offsets)
    print(f"geometry of one sample: Skyfield {slow * 1e6:.1f} us, 1-s Skyfield + Hermite {fast * 1e6:.2f} us "
          f"({slow / fast:.0f}x)")


def aim_rows(cold=False):
    """Issue 17's plan rows: the scenario's pass at 100 Hz (aim 1.2 s) and 1 kHz (aim 8 s and 600 MB)."""
    global ENV
    with tempfile.TemporaryDirectory() as folder:
        ENV = child_env(folder, cold)
        config, tle = write_scenario(folder)
        common = ["--config", str(config), "--tle", str(tle), *PASS]
        for rate, seconds_aim, mb_aim in ((100, 1.2, None), (1000, 8.0, 600.0)):
            child = run_child([sys.executable, "-m", "tracker", "plan", *common, "--rate", str(rate), "--out",
                               str(Path(folder) / "aim.mcap"), "--json"], ROOT, env=ENV)
            samples = json.loads(child.stdout)["tracked"]["samples"]
            met = child.seconds <= seconds_aim and (mb_aim is None or child.peak_mb <= mb_aim)
            report(Measured(f"plan-{rate}", f"{child.seconds:.2f} s wall ({child.cpu_s:.2f} s CPU), "
                            f"{child.peak_mb:.0f} MB; {samples:,} tracked samples", met, child.seconds,
                            child.cpu_s, child.peak_mb, {"samples": samples}))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--aim", action="store_true", help="only issue 17's aims (100 Hz and 1 kHz)")
    parser.add_argument("--rates", type=float, nargs="+", default=[10.0, 100.0, 1000.0])
    parser.add_argument("--no-naive", action="store_true", help="skip the naive runs")
    parser.add_argument("--parts", action="store_true", help="also time the pieces")
    parser.add_argument("--split", action="store_true",
                        help="also show where the time of the process goes, per stage (shipped plan and each rate)")
    parser.add_argument("--cold", action="store_true",
                        help="the children in this environment as it is (with PYTHONDONTWRITEBYTECODE set, every run "
                        "compiles tracker from source) instead of with their bytecode cached")
    args = parser.parse_args()
    if args.aim:
        aim_rows(args.cold)
        return
    global ENV
    with tempfile.TemporaryDirectory() as folder:
        ENV = child_env(folder, args.cold)
        config, tle = write_scenario(folder)
        common = ["--config", str(config), "--tle", str(tle), *PASS]
        print(f"{'rate':>6}  {'tracked':>8}  {'samples':>8}  {'tracker':>9}  {'CPU':>7}  {'peak':>8}  {'file':>8}  "
              f"{'naive':>9}  {'peak':>8}  {'file':>8}  {'speed-up':>8}")
        for rate in args.rates:
            seconds, rss, size, summary, cpu = run([*common, "--rate", f"{rate:g}"], Path(folder) / "fast.mcap")
            line = (f"{rate:>6g}  {summary['tracked']['duration_s']:>7.1f}s  {summary['tracked']['samples']:>8d}  "
                    f"{seconds:>8.2f}s  {cpu:>6.2f}s  {rss:>6.0f}MB  {size:>6.1f}MB")
            if not args.no_naive:
                naive, naive_rss, naive_size, _, _ = run([*common, "--rate", f"{rate:g}", "--no-interpolation",
                                                          "--plain-writer"], Path(folder) / "naive.mcap")
                line += f"  {naive:>8.2f}s  {naive_rss:>6.0f}MB  {naive_size:>6.1f}MB  {naive / seconds:>7.1f}x"
            print(line, flush=True)
        if args.split:
            shipped = ["plan", *PASS[:2], "--out", str(Path(folder) / "shipped.mcap")]
            seconds, rss, size, summary, cpu = run(shipped[1:-2], Path(folder) / "shipped.mcap")
            print(f"\nshipped plan (tracker plan {' '.join(PASS[:2])}): {summary['tracked']['samples']} samples at "
                  f"{summary['tracked']['rate_hz']:g} Hz, {seconds:.2f} s ({cpu:.2f} s CPU), {rss:.0f} MB peak, "
                  f"{size:.2f} MB")
            split(shipped, folder, "shipped plan")
            for rate in args.rates:
                split(["plan", *common, "--rate", f"{rate:g}", "--out", str(Path(folder) / "split.mcap")], folder,
                      f"scenario at {rate:g} Hz")
    if args.parts:
        parts()


if __name__ == "__main__":
    main()
