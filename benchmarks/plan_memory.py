"""Where the peak memory of a plan is: ``tracker plan ARGS`` in this process, its resident size sampled.

    python benchmarks/plan_memory.py --config bench.toml --tle bench.tle --start 2026-12-14T00:00:00Z --pass 5 \\
        --rate 1000 --out /tmp/x.mcap --json > /dev/null

A thread reads VmRSS from /proc/self/status every 5 ms; at each new peak it keeps the main thread's stack.
Printed on stderr: the peak (MB), the stack that was running at it, and every 0.25 s the resident size and
the innermost three frames. (benchmarks/scenario.py writes the bench pass's config and TLE.) Linux only.
This is how the 1 kHz plan's memory was taken apart for issue 17 (benchmarks/results.md).
"""

import resource
import sys
import threading
import time
import traceback


def _rss_kb():
    with open("/proc/self/status") as status:
        return next(int(line.split()[1]) for line in status if line.startswith("VmRSS:"))


def main(argv):
    peak = {"kb": 0, "stack": [], "at_s": 0.0}
    marks = []
    main_thread = threading.main_thread().ident
    start = time.perf_counter()

    def sample():
        last = -1.0
        while True:
            rss, now = _rss_kb(), time.perf_counter() - start
            frame = sys._current_frames().get(main_thread)
            if rss > peak["kb"]:
                peak.update(kb=rss, at_s=now, stack=traceback.format_stack(frame)[-8:] if frame else [])
            if now - last >= 0.25:
                top = traceback.extract_stack(frame)[-3:] if frame else []
                marks.append((now, rss, " < ".join(f"{f.name}:{f.lineno}" for f in reversed(top))))
                last = now
            time.sleep(0.005)

    threading.Thread(target=sample, daemon=True).start()
    from tracker.cli.main import main as tracker_main

    try:
        tracker_main(["plan", *argv])
    except SystemExit:
        pass
    time.sleep(0.02)
    maxrss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak VmRSS {peak['kb'] / 1024:.0f} MB at {peak['at_s']:.2f} s (ru_maxrss {maxrss_mb:.0f} MB), in:",
          file=sys.stderr)
    print("".join(peak["stack"]), file=sys.stderr)
    for at_s, rss, where in marks:
        print(f"{at_s:7.2f} s {rss / 1024:6.0f} MB  {where}", file=sys.stderr)


if __name__ == "__main__":
    main(sys.argv[1:])
