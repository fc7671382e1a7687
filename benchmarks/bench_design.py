"""Benchmark `tracker design`: the full search from the paper's platform, and the costs behind its design.

    python benchmarks/bench_design.py            # the cone (the default) and --workspace both, whole runs
    python benchmarks/bench_design.py --parts    # also: the cost of one generation, and of the two zonotope routes
    python benchmarks/bench_design.py --quick    # a small search (seconds), to check the script
    python benchmarks/bench_design.py --aim      # issue 17's aim: the example's command <= 30 s, the same design

Each whole run is a fresh process (imports, pass prediction and the proof included), timed from outside,
and starts from the paper's platform (``--config paper``: the search is seeded with the configured geometry);
it prints the design found, its pointing over the cone, and its margins. The figures go in the README.
The last run is the command that made ``config/designed-example.toml``, run in a scratch folder, and its
output is compared with the shipped file: byte for byte, or every table of the shipped file the same (the
example is shipped because it reproduces; a file written by a newer tracker may add tables).
"""

import argparse
import json
import os
from pathlib import Path
import sys
import tempfile
import time

from aims import Measured, report
from timing import run_child
import tomllib

ROOT = Path(__file__).resolve().parents[1]
START = ["--start", "2026-12-14T00:00:00Z"]  # the shipped sample's epoch: its 14-day validity is the window
PAPER = ["--config", "paper"]  # the search starts from the configured geometry: the paper's, as in the README
QUICK = ["--population", "4", "--iterations", "8", "--verify-grid", "72,17", "--monte-carlo", "20"]


def run(args, folder):
    """Run ``python -m tracker design ...``; return (seconds, peak RSS in MB, the JSON report, exit status)."""
    out = Path(folder) / "design.toml"
    child = run_child([sys.executable, "-m", "tracker", "design", *PAPER, *args, "--out", str(out), "--json"], ROOT)
    return child.seconds, child.peak_mb, json.loads(child.stdout), child.code


EXAMPLE = [*PAPER, "--workspace", "both", *START, "--out", "config/designed-example.toml"]


def reproduce(folder):
    """Run the example's command in ``folder`` (the worktree's tracker first); return (the finished
    :class:`timing.Child`, its JSON report, how it compares with the shipped file: :func:`compare`)."""
    (Path(folder) / "config").mkdir(exist_ok=True)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    child = run_child([sys.executable, "-m", "tracker", "design", *EXAMPLE, "--json"], folder, ok=(0,), env=env)
    made = (Path(folder) / "config" / "designed-example.toml").read_bytes()
    return child, json.loads(child.stdout), compare(made, (ROOT / "config" / "designed-example.toml").read_bytes())


def compare(made, shipped):
    """``"byte for byte"``, ``"the same design (...)"`` when every table of the shipped file is the same and
    the written file only adds tables (settings the shipped file predates), or ``""`` (a different design)."""
    if made == shipped:
        return "byte for byte"
    a, b = tomllib.loads(made.decode()), tomllib.loads(shipped.decode())
    if all(a.get(table) == value for table, value in b.items()):
        added = ", ".join(sorted(set(a) - set(b)))
        if not added:  # the same tables and values: the files differ in comments or layout only
            return "the same design (every table and value of the shipped file; other comments)"
        return f"the same design (every table of the shipped file; the written one adds {added})"
    return ""


def aim_row():
    """Issue 17's design row: the example's command (``--workspace both``) within 30 s, writing the shipped
    design byte for byte (a different design is reported as such: whether it is no worse is the reader's
    call, from the worst errors printed beside it)."""
    with tempfile.TemporaryDirectory() as folder:
        child, doc, same = reproduce(folder)
    d = doc["designed"]
    worst = "; ".join(f"{part} worst {d[part]['worst_pointing_with_geometry_mrad']:.3f} mrad"
                      for part in ("cone", "passes") if d.get(part))
    figure = (f"{child.seconds:.1f} s wall ({child.cpu_s:.1f} s CPU), {child.peak_mb:.0f} MB; "
              f"{doc['search']['evaluations']} designs evaluated; {worst}; "
              f"{'the shipped design, ' + same if same else 'a DIFFERENT design from the shipped one'}")
    report(Measured("design", figure, child.seconds <= 30.0 and bool(same), child.seconds, child.cpu_s,
                    child.peak_mb, {"same_design": bool(same), "evaluations": doc["search"]["evaluations"]}))


def show(label, seconds, doc, status):
    d = doc["designed"]["design"]
    print(f"\n{label}: {seconds:.1f} s, exit {status}; {doc['search']['population']} candidates x "
          f"{doc['search']['generations']} generations, {doc['search']['evaluations']} designs evaluated")
    print(f"  design: R_B {d['base_radius']:.4f} m, R_p {d['platform_radius']:.4f} m, "
          f"phi_B {d['base_joint_offset']:.3f} deg, phi_p {d['platform_joint_offset']:.3f} deg, "
          f"home {d['home_height']:.4f} m")
    for part in ("cone", "passes"):
        a, b = doc["designed"].get(part), doc["configured"].get(part)
        if not a:
            continue
        print(f"  {part}: within budget {100 * b['fraction_within_budget']:.2f} % -> "
              f"{100 * a['fraction_within_budget']:.2f} % (actuators), "
              f"{100 * b['fraction_within_budget_with_geometry']:.2f} % -> "
              f"{100 * a['fraction_within_budget_with_geometry']:.2f} % (+ geometric errors); worst "
              f"{a['worst_pointing_mrad']:.3f} / {a['worst_pointing_with_geometry_mrad']:.3f} mrad; condition "
              f"{a['max_condition']:.2f}; legs {a['leg_length_range_mm'][0]:.1f}-{a['leg_length_range_mm'][1]:.1f} mm; "
              f"joints {a['max_base_joint_angle_deg']:.2f} / {a['max_platform_joint_angle_deg']:.2f} deg; gap "
              f"{a['min_leg_clearance_mm']:.1f} mm")
        if part == "passes":
            print(f"    fastest leg {a['max_speed_mm_s']:.2f} mm/s, "
                  f"largest acceleration {a['max_acceleration_mm_s2']:.3f} mm/s^2")
    for m in doc["proof"]["monte_carlo"]:
        print(f"  Monte Carlo ({'+ geometry' if m['with_geometry'] else 'actuators'}): max ratio {m['max_ratio']:.6f}, "
              f"vertex ratio {m['vertex_ratio_min']:.6f}-{m['vertex_ratio_max']:.6f}, "
              f"scaling {m['second_order_scaling']:.3f}")
    print(f"  violated: {doc['violated'] or 'none'}; binding: {', '.join(doc['binding'])}")


def parts():
    """The cost of one generation of the search, and of the two exact zonotope routes, in this process."""
    sys.path.insert(0, str(ROOT))
    import numpy as np

    from tracker.hexapod.boresight import max_norm_over_box
    from tracker.hexapod.design import (
        DesignSettings,
        Mount,
        Problem,
        Workspace,
        cone_grid,
        evaluate,
        symmetry_sector_rad,
        zonotope_max_norm,
    )
    from tracker.hexapod.platform import Hexapod

    rng = np.random.default_rng(1)
    g = rng.normal(size=(20_000, 2, 20))
    for name, f in (("max_norm_over_box (2k candidate vertices)", max_norm_over_box),
                    ("zonotope_max_norm (sorted generators)", zonotope_max_norm)):
        f(g[:100])
        start = time.perf_counter()
        f(g)
        print(f"  {name}: {(time.perf_counter() - start) / len(g) * 1e6:.2f} us per pose, 20 generators")
    hexapod = Hexapod()
    problem = Problem(hexapod, Mount(), Workspace(True, hexapod.limits.beta_max_rad), DesignSettings())
    grid = cone_grid(hexapod.limits.beta_max_rad, 7, 9, symmetry_sector_rad(hexapod.convention))
    x = np.column_stack([rng.uniform(0.4, 1.2, 75), rng.uniform(0.4, 1.0, 75), rng.uniform(0.1, 0.9, 75),
                         rng.uniform(0.1, 0.9, 75), rng.uniform(0.5, 1.0, 75)])
    params = problem.full_vectors(x)
    evaluate(problem, params[:2], grid)
    start = time.perf_counter()
    for _ in range(3):
        evaluate(problem, params, grid)
    seconds = (time.perf_counter() - start) / 3
    print(f"  one generation (75 designs x {len(grid[0])} poses, with the 20-generator zonotope): {seconds:.3f} s, "
          f"{seconds / (75 * len(grid[0])) * 1e6:.1f} us per pose")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", action="store_true")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--aim", action="store_true", help="only issue 17's aim (the example's command)")
    args = parser.parse_args()
    if args.aim:
        aim_row()
        return
    extra = QUICK if args.quick else []
    with tempfile.TemporaryDirectory() as folder:
        for label, options in (("cone (the default)", []), ("both (cone and the sample's passes, 14 days)",
                                                             ["--workspace", "both", *START])):
            seconds, rss, doc, status = run([*options, *extra], folder)
            show(label, seconds, doc, status)
            print(f"  peak memory {rss:.0f} MB")
        if not args.quick:
            child, _, same = reproduce(folder)
            seconds = child.seconds
            print(f"\nthe example's command (tracker design {' '.join(EXAMPLE)}): {seconds:.1f} s; reproduces "
                  f"config/designed-example.toml: {same or 'NO'}")
    if args.parts:
        print("\nParts:")
        parts()


if __name__ == "__main__":
    main()
