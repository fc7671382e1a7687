"""Run every benchmark of issue 17's table and write its Markdown table (the README quotes it).

    python benchmarks/all.py                        # all rows; the table to benchmarks/results.md
    python benchmarks/all.py --skip suite design    # leave rows out (their benchmark is not run)
    python benchmarks/all.py --out table.md

Each benchmark is its own process (``bench_plan.py --aim``, ``bench_read.py --aim``, ``bench_design.py
--aim``, ``bench_suite.py``), each row measured in fresh child processes timed whole (imports included):
wall, CPU (user + system, the children's children included) and peak RSS. The read rows are measured for
every encoding ``tracker plan`` can write: the JSON column now, the protobuf column once ``--encoding
protobuf`` exists (bench_read.py asks ``tracker plan --help``; nothing here changes). The machine and its
load are printed above the table: on a shared machine compare CPU, and compare runs made in the same minutes.
"""

import argparse
import datetime as dt
import os
from pathlib import Path
import platform
import subprocess
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))
from aims import AIMS, parse  # noqa: E402

HERE = Path(__file__).resolve().parent
#: benchmark command -> the rows it measures
BENCHMARKS = (
    (["bench_plan.py", "--aim"], ("plan-100", "plan-1000")),
    (["bench_read.py", "--aim"], ("read-1000", "read-10000")),
    (["bench_design.py", "--aim"], ("design",)),
    (["bench_suite.py"], ("suite",)),
)
COLUMNS = ("json", "protobuf")  # the read rows' encodings; the other rows are in the first column


def table(rows, header):
    """The Markdown table of measured ``rows`` (:class:`aims.Measured`), the issue's figures beside them."""
    lines = [header, "", "| work | issue 17 (filed) | aim | measured: JSON | measured: protobuf | met |",
             "|---|---|---|---|---|---|"]
    for key, (work, aim, filed) in AIMS.items():
        mine = [r for r in rows if r.key == key]
        if not mine:
            continue
        cells = {c: "" for c in COLUMNS}
        for r in mine:
            cells[r.extra.get("encoding", "json")] = r.figure.replace(" [json]", "").replace(" [protobuf]", "")
        if key.startswith("read") and not cells["protobuf"]:
            cells["protobuf"] = "(no `--encoding protobuf` in this checkout)"
        met = ", ".join(f"{r.extra.get('encoding', '')} {'yes' if r.met else 'no'}".strip() for r in mine)
        lines.append(f"| {work} | {filed} | {aim.replace('<=', '≤').replace('>=', '≥')} | {cells['json']} | "
                     f"{cells['protobuf']} | {met} |")
    return "\n".join(lines) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip", nargs="+", default=[], choices=sorted(AIMS), metavar="ROW",
                        help=f"rows to leave out: {', '.join(AIMS)}")
    parser.add_argument("--out", type=Path, default=HERE / "results.md")
    args = parser.parse_args()
    start, rows = time.perf_counter(), []
    load = os.getloadavg()[0]
    for command, keys in BENCHMARKS:
        if set(keys) <= set(args.skip):
            continue
        print(f"== {' '.join(command)}", flush=True)
        begun = time.perf_counter()
        child = subprocess.run([sys.executable, str(HERE / command[0]), *command[1:]], capture_output=True,
                               text=True, cwd=HERE.parent)
        print("\n".join(line for line in child.stdout.splitlines() if line.startswith("AIM ")), flush=True)
        if child.returncode:
            raise SystemExit(f"{command[0]} failed ({child.returncode}):\n{child.stderr}")
        rows += [r for r in parse(child.stdout) if r.key not in args.skip]
        print(f"   ({time.perf_counter() - begun:.0f} s)", flush=True)
    total = time.perf_counter() - start
    header = (f"`python benchmarks/all.py`, {dt.datetime.now(dt.timezone.utc):%Y-%m-%d %H:%M} UTC, "
              f"{os.cpu_count()} cores ({platform.processor() or platform.machine()}), load average "
              f"{load:.1f} at the start and {os.getloadavg()[0]:.1f} at the end; {total:.0f} s in all "
              f"({sum(r.wall_s for r in rows):.0f} s of it in the measured processes, "
              f"{sum(r.cpu_s for r in rows):.0f} s of their CPU). Whole processes: wall (CPU = user + system), "
              "peak RSS.")
    text = table(rows, header)
    args.out.write_text(text)
    print(f"\n{text}\nwritten to {args.out}")


if __name__ == "__main__":
    main()
