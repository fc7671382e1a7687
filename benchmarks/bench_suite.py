"""Benchmark the test suite: ``python -m pytest`` as the project runs it (two workers, pyproject's addopts),
one fresh process timed whole; issue 17's aim is 3 minutes. The 1-minute load average before and after is printed
beside the figure: on a machine shared with other work the wall time says as much about that work as the suite's.

    python benchmarks/bench_suite.py          # prints the figure and the aim
"""

import os
from pathlib import Path
import re
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent))
from aims import Measured, report  # noqa: E402
from timing import run_child  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def main():
    load_before = os.getloadavg()[0]
    child = run_child([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-rfE"], ROOT, ok=(0, 1))
    load_after = os.getloadavg()[0]
    lines = child.stdout.decode(errors="replace").strip().splitlines()
    tail = lines[-1] if lines else ""
    failed = [line.split()[1] for line in lines if line.startswith(("FAILED ", "ERROR "))]
    for name in failed:
        print(f"  failed: {name}")
    counts = dict((word, int(n)) for n, word in re.findall(r"(\d+) (passed|failed|skipped|errors?)", tail))
    figure = (f"{int(child.seconds // 60)}:{child.seconds % 60:04.1f} wall ({child.cpu_s:.0f} s CPU, the workers "
              f"included; load {load_before:.1f} before, {load_after:.1f} after); {tail.strip('= ')}")
    report(Measured("suite", figure, child.code == 0 and child.seconds <= 180.0, child.seconds, child.cpu_s,
                    child.peak_mb, dict(counts, failed_tests=failed, load_before=load_before, load_after=load_after)))


if __name__ == "__main__":
    main()
