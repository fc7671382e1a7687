"""Benchmark `tracker campaign`: synthetic satellites of 350-600 km over five stations, on one worker, two
workers and a two-worker Dask cluster; memory against the campaign's length.

    python benchmarks/bench_campaign.py                               # the issue's: 200 satellites, 30 days
    python benchmarks/bench_campaign.py --satellites 20 --days 2      # a scaled-down run (what the README quotes)
    python benchmarks/bench_campaign.py --memory                      # peak RSS of a 7-day and a 30-day campaign
    python benchmarks/bench_campaign.py --no-dask                     # without the Dask cluster

Each run is a fresh ``python -m tracker campaign`` process timed from outside (imports, worker start-up
and the outputs included). Peak memory: the largest process of the tree (``wait4``'s ``ru_maxrss``: the
command or its largest worker) and the whole tree's (sampled every 0.2 s with psutil). The Dask cluster
is a ``dask scheduler`` and two single-threaded ``dask worker`` processes on loopback. The schedules of
every run are compared byte for byte. The cost per chunk (a satellite over a station for a day) per
worker gives the extrapolation to 1,000 satellites over 20 stations for a year.
"""

import argparse
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import threading
import time

ROOT = Path(__file__).resolve().parents[1]
START = "2026-12-14T00:00:00Z"
#: five optical ground stations (approximate public positions)
STATIONS = [("Tenerife OGS", 28.2999, -16.5101, 2393.0), ("Graz SLR", 47.0671, 15.4933, 493.0),
            ("Matera", 40.6486, 16.7046, 536.0), ("Wettzell", 49.1444, 12.8780, 665.0),
            ("Haleakala", 20.7070, -156.2570, 3055.0)]


def write_inputs(folder, satellites):
    """The catalogue (a spread of 350-600 km orbits, seeded), the stations file, the designed platform."""
    import numpy as np

    from tracker.shipped import shipped_file
    from tracker.sky.synthetic import synthesize_tle
    from tracker.timeutil import parse_time

    rng = np.random.default_rng(200)
    epoch = parse_time(START, "start")
    lines = []
    for k in range(satellites):
        altitude = 350.0 + 250.0 * k / max(satellites - 1, 1)
        inclination = float(rng.choice([51.6, 53.0, 70.0, 87.4, 97.5]))
        line1, line2 = synthesize_tle(altitude, inclination, epoch, float(rng.uniform(0, 360)),
                                      float(rng.uniform(0, 360)), catalog_number=90000 + k)
        lines += [f"SYN-{k:04d}", line1, line2]
    (folder / "catalogue.tle").write_text("\n".join(lines) + "\n")
    shutil.copy(shipped_file("config", "designed-example.toml"), folder / "site.toml")
    (folder / "stations.toml").write_text("".join(
        f'[[station]]\nname = "{n}"\nlatitude_deg = {la}\nlongitude_deg = {lo}\nheight_m = {h}\n\n'
        for n, la, lo, h in STATIONS))


def campaign(folder, out, days, *more):
    """Run the campaign; return (seconds, largest process MB, tree peak MB, report)."""
    import psutil

    command = [sys.executable, "-m", "tracker", "campaign", "--config", "site.toml", "--tle", "catalogue.tle",
               "--stations", "stations.toml", "--start", START, "--days", str(days), "--max-age-days", "40",
               "--out", out, "--no-gantt", "--json", *more]
    peak = [0.0]
    start = time.perf_counter()
    child = subprocess.Popen(command, cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    stop = threading.Event()

    def sample():
        process = psutil.Process(child.pid)
        while not stop.wait(0.2):
            try:
                tree = [process] + process.children(recursive=True)
                peak[0] = max(peak[0], sum(p.memory_info().rss for p in tree) / 1e6)
            except psutil.Error:
                pass

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    stdout = child.stdout.read()
    _, status, usage = os.wait4(child.pid, 0)
    seconds = time.perf_counter() - start
    stop.set()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(command)} failed")
    return seconds, usage.ru_maxrss / 1024.0, peak[0], json.loads(stdout)


def cluster(folder):
    """Start a Dask scheduler and two workers on loopback; return (address, processes)."""
    file = folder / "scheduler.json"
    processes = [subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
                                   "--no-dashboard", "--scheduler-file", str(file)], cwd=folder,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    while not (file.exists() and file.stat().st_size):
        time.sleep(0.05)
    address = json.loads(file.read_text())["address"]
    from tracker.cli import BLAS_THREADS

    env = dict(BLAS_THREADS, **os.environ)  # one BLAS thread a worker, as tracker's own processes have
    for _ in range(2):
        processes.append(subprocess.Popen([sys.executable, "-m", "dask", "worker", address, "--nthreads", "1",
                                           "--nworkers", "1", "--no-dashboard", "--host", "127.0.0.1",
                                           "--local-directory", str(folder)], cwd=folder, env=env,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    from dask.distributed import Client

    with Client(address, timeout="60s") as client:
        client.wait_for_workers(2, timeout=120)
    return address, processes


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--satellites", type=int, default=200)
    parser.add_argument("--days", type=float, default=30.0)
    parser.add_argument("--no-dask", action="store_true")
    parser.add_argument("--memory", action="store_true", help="peak RSS of a 7-day and a 30-day campaign")
    parser.add_argument("--memory-satellites", type=int, default=2)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        if args.memory:
            write_inputs(folder, args.memory_satellites)
            for days in (7, 30):
                seconds, largest, tree, report = campaign(folder, f"m{days}", days, "--workers", "2")
                print(f"{args.memory_satellites} satellites x 5 stations x {days} days: {report['passes']} passes, "
                      f"{report['campaign']['chunks']} chunks in {seconds:.1f} s; peak RSS {largest:.0f} MB "
                      f"(largest process), {tree:.0f} MB (the tree of 3)")
            return
        write_inputs(folder, args.satellites)
        chunks = args.satellites * len(STATIONS) * args.days
        runs = {}
        for workers in (1, 2):
            runs[f"{workers} worker(s)"] = campaign(folder, f"w{workers}", args.days, "--workers", str(workers))
        if not args.no_dask:
            address, processes = cluster(folder)
            try:
                runs["Dask, 2 workers"] = campaign(folder, "dask", args.days, "--dask", address)
            finally:
                for p in processes:
                    p.terminate()
                for p in processes:
                    p.wait(timeout=60)
        outputs = {name: (folder / out / "schedule.json").read_bytes()
                   for name, out in zip(runs, ("w1", "w2", "dask"))}
        same = len(set(outputs.values())) == 1
        one = runs["1 worker(s)"][0]
        report = runs["1 worker(s)"][3]
        print(f"{args.satellites} satellites x {len(STATIONS)} stations x {args.days:g} days: {chunks:.0f} chunks, "
              f"{report['passes']} passes, {report['scheduled']} scheduled; schedules identical: {same}")
        for name, (seconds, largest, tree, _) in runs.items():
            print(f"  {name:16s} {seconds:8.1f} s  speed-up {one / seconds:4.2f}x  peak RSS {largest:5.0f} MB "
                  f"(largest process), {tree:5.0f} MB (tree)")
        for name, (_, _, _, r) in runs.items():
            print(f"  {name:16s} CPU in the chunks {r['campaign']['chunks_cpu_s']:.1f} s: "
                  f"{1e3 * r['campaign']['chunks_cpu_s'] / chunks:.0f} ms per chunk")
        per_chunk = report["campaign"]["chunks_cpu_s"] / chunks
        year = 1000 * 20 * 365 * per_chunk
        print(f"  one worker: {1e3 * per_chunk:.0f} ms of CPU per chunk (satellite x station x day); 1,000 satellites "
              f"x 20 stations x 365 days = 7.3e6 chunks: {year / 3600:.0f} h of one worker ({year / 86400:.1f} days), "
              f"{year / 3600 / 100:.1f} h on 100 workers")


if __name__ == "__main__":
    main()
