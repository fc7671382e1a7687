"""The aims of issue 17's table, and how a benchmark reports one: a line for people and a line for all.py.

Each benchmark run with ``--aim`` measures its rows of the table and calls :func:`report` once a row:

    AIM plan-100: 1.05 s wall (1.62 s CPU), 205 MB -- aim <= 1.2 s -- met
    AIM-JSON {"key": "plan-100", ...}

``benchmarks/all.py`` runs every such benchmark and gathers the ``AIM-JSON`` lines into a Markdown table.
"""

from dataclasses import asdict, dataclass, field
import json

#: the table's rows: key -> (what is measured, the aim as the issue words it, the issue's figure when filed)
AIMS = {
    "plan-100": ("`bench_plan.py --rates 100` (10 min tracked, 59,038 samples)", "<= 1.2 s",
                 "2.42 s wall, 3.51 s CPU, 208 MB"),
    "plan-1000": ("same pass at 1 kHz", "<= 8 s, <= 600 MB", "13.6 s, 850 MB"),
    "read-1000": ("`read_trajectory`, the shipped pass at 1 kHz (~345 k samples)",
                  ">= 1 M samples/s, memory <= 1.5 x the arrays returned", "1.78 s (194 k samples/s), 270 MB"),
    "read-10000": ("`read_trajectory`, the shipped pass at 10 kHz (~3.45 M samples)", "<= 3.5 s",
                   "24 s, 1.96 GB"),
    "design": ("`tracker design --workspace both` (the shipped example's command)", "<= 30 s, same design quality",
               "56-100 s"),
    "suite": ("test suite (two workers)", "<= 3 min", "2:37-3:52"),
}
PREFIX = "AIM-JSON "


@dataclass
class Measured:
    """One row's figure: what was timed (wall, CPU = user + system of the child, peak RSS) and whether the
    aim is met; ``figure`` is the row's figure in words; ``extra`` any further numbers (JSON-able)."""

    key: str
    figure: str
    met: bool
    wall_s: float
    cpu_s: float
    peak_mb: float
    extra: dict = field(default_factory=dict)


def report(measured):
    """Print ``measured`` for people (figure, aim, met) and as one ``AIM-JSON`` line for all.py."""
    _, aim, _ = AIMS[measured.key]
    print(f"AIM {measured.key}: {measured.figure} -- aim {aim} -- {'met' if measured.met else 'NOT met'}", flush=True)
    print(PREFIX + json.dumps(asdict(measured)), flush=True)


def parse(stdout):
    """The :class:`Measured` rows of a benchmark's output (its ``AIM-JSON`` lines)."""
    return [Measured(**json.loads(line[len(PREFIX):])) for line in stdout.splitlines() if line.startswith(PREFIX)]
