"""Benchmark what ``tracker track`` adds to a run: recording the plan on the run's timeline, and the replay copy.

A live run's own cost is wall-clock time; what it adds on top is the recording at the end and, for
``--replay`` and ``--rehearse``/``--speed``, moving every message onto the run's timeline. This plans
the ten-minute benchmark pass (benchmarks/scenario.py) at the given rates and times, each in a fresh
process (peak memory is the child's max RSS):

- ``replay``: :func:`tracker.record.replay.write_replay` of the plan recording, shifted and
  compressed 20x (every log time, and the Foxglove stamps inside /tf, /hexapod/scene, the
  locations and /events), with a run's controller channels for every setpoint;
- ``plan``: :func:`tracker.record.writer.write_plan` of the same plan retimed the same way, with
  the same controller channels (the ``tracker track`` path without ``--replay``), against the
  plan written as ``tracker plan`` does;

and, in this process, the per-message cost of the two ways of mapping a Foxglove stamp: a text
substitution (what :func:`~tracker.record.replay.retime_stamps` does for stamps as JSON writers
write them) against decoding, walking and encoding the message (its fallback).

    python benchmarks/bench_track.py                # 10 and 100 Hz
    python benchmarks/bench_track.py --rates 1000   # the 1 kHz pass (1.2 million messages)
"""

import argparse
import json
from pathlib import Path
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(Path(__file__).resolve().parent), str(ROOT)]  # this checkout's tracker, not an installed one
from timing import run_child as timed_child  # noqa: E402

from scenario import write_scenario  # noqa: E402

PASS = ["--start", "2026-12-14T00:00:00Z", "--pass", "5"]
SPEED = 20.0


def child(kind, source, out, config, tle, rate):
    """In a fresh process: write ``out`` the ``kind`` way; print seconds and the message count as JSON."""
    import numpy as np

    import tracker
    from tracker.live.protocol import Setpoints, Status
    from tracker.live.session import Recorder, Timeline, run_setpoints

    trajectory = tracker.read_trajectory(source)
    t0 = int(trajectory.time_ns[0])
    timeline = Timeline(t0, time.time_ns() + 10**9, SPEED)
    sent = run_setpoints(Setpoints(trajectory.time_ns, trajectory.length_mm, trajectory.velocity_mm_s), timeline)
    recorder = Recorder(sent, SPEED)  # a run's worth of controller messages: batches of 0.25 s, STATUS at 4 Hz
    step = max(1, int(round(0.25 * rate * SPEED)))  # setpoints per 0.25 s tick of the run
    for first in range(0, len(sent), step):
        recorder.on_sent(int(sent.time_ns[first]) - 2 * 10**9, first, min(first + step, len(sent)))
        recorder.on_status(int(sent.time_ns[first]), Status("RUNNING", int(sent.time_ns[first]), step,
                                                            np.asarray(sent.length_mm[first]) - 0.1))
    begin = time.perf_counter()
    channels = recorder.channels()
    if kind == "replay":
        from tracker.record.replay import write_replay

        counts = write_replay(source, out, timeline.map_ns, channels, {"track": {"speed": str(SPEED)}})
    else:
        from tracker.cli import plan as plan_cli
        from tracker.cli.main import build_parser
        from tracker.record.replay import retimed_channel
        from tracker.record.writer import write_plan

        args = build_parser().parse_args(["plan", "--config", config, "--tle", tle, *PASS, "--rate", f"{rate:g}",
                                          "--out", out])
        chosen = plan_cli.choose(args, out)
        plan, summary, inputs = plan_cli.make_plan(chosen, None)
        begin = time.perf_counter()
        if kind == "plain-plan":
            counts = write_plan(plan, inputs, summary, out)
        else:
            counts = write_plan(plan, inputs, summary, out, extra_channels=channels,
                                extra_metadata={"track": {"speed": str(SPEED)}},
                                retime=lambda c: retimed_channel(c, timeline.map_ns))
    print(json.dumps({"seconds": time.perf_counter() - begin, "messages": sum(counts.values())}))


def run_child(*argv):
    child = timed_child([sys.executable, str(Path(__file__).resolve()), "--child", *map(str, argv)], ROOT, ok=(0,))
    result = json.loads(child.stdout.splitlines()[-1])
    return result["seconds"], result["messages"], child.peak_mb


def stamps(source):
    """Per-message cost of mapping the Foxglove stamps of a recording: substitution vs JSON round trip."""
    from mcap.reader import make_reader

    from tracker.record import replay

    with open(source, "rb") as f:
        reader = make_reader(f)
        payloads = [m.data for s, _, m in reader.iter_messages(log_time_order=False)
                    if s is not None and s.name.startswith("foxglove.")]
    shift = lambda ns: ns + 123_456_789  # noqa: E731
    begin = time.perf_counter()
    fast = [replay.retime_stamps(p, shift) for p in payloads]
    fast_s = (time.perf_counter() - begin) / len(payloads)
    begin = time.perf_counter()
    slow = []
    for p in payloads:
        message = json.loads(p)
        replay._walk(message, shift)
        slow.append(json.dumps(message, allow_nan=False).encode())
    slow_s = (time.perf_counter() - begin) / len(payloads)
    assert [json.loads(a) for a in fast] == [json.loads(b) for b in slow]
    print(f"map the stamps of one Foxglove message ({len(payloads)} messages): JSON round trip "
          f"{slow_s * 1e6:.1f} us, text substitution {fast_s * 1e6:.1f} us ({slow_s / fast_s:.1f}x)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rates", type=float, nargs="+", default=[10.0, 100.0])
    parser.add_argument("--child", nargs=6, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        kind, source, out, config, tle, rate = args.child
        child(kind, source, out, config, tle, float(rate))
        return
    with tempfile.TemporaryDirectory() as folder:
        config, tle = write_scenario(folder)
        print(f"{'rate':>6}  {'messages':>9}  {'tracker plan':>13}  {'track (plan)':>13}  {'peak':>7}  "
              f"{'track --replay':>15}  {'peak':>7}")
        for rate in args.rates:
            source = Path(folder) / f"plan-{rate:g}.mcap"
            subprocess.run([sys.executable, "-m", "tracker", "plan", "--config", str(config), "--tle", str(tle), *PASS,
                            "--rate", f"{rate:g}", "--out", str(source)], cwd=ROOT, check=False,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            plain, _, _ = run_child("plain-plan", source, Path(folder) / "p.mcap", config, tle, rate)
            planned, messages, planned_rss = run_child("plan", source, Path(folder) / "t.mcap", config, tle, rate)
            replayed, _, replayed_rss = run_child("replay", source, Path(folder) / "r.mcap", config, tle, rate)
            print(f"{rate:>6g}  {messages:>9d}  {plain:>12.2f}s  {planned:>12.2f}s  {planned_rss:>5.0f}MB  "
                  f"{replayed:>14.2f}s  {replayed_rss:>5.0f}MB", flush=True)
        stamps(source)


if __name__ == "__main__":
    main()
