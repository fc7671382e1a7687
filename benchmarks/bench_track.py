"""Benchmark what ``tracker track`` adds to a run: recording the plan on the run's timeline, and the replay copy.

A live run's own cost is wall-clock time; what it adds on top is the recording at the end and, for
``--replay`` and ``--rehearse``/``--speed``, moving every message onto the run's timeline. This plans
the ten-minute benchmark pass (benchmarks/scenario.py) at the given rates and times, each in a fresh
process (peak memory is the child's max RSS):

- ``replay``: :func:`tracker.record.replay.write_replay` of the plan recording, shifted and
  compressed 20x (every log time, and the Foxglove stamps inside /tf, /hexapod/scene, the
  locations and /events), with a run's controller channels for every setpoint;
- ``plan``: :func:`tracker.record.writer.write_plan` of the same plan retimed the same way, with
  the same controller channels (what ``tracker track`` without ``--replay`` wrote at the end of a
  run before its recording was written as it goes), against the plan written as ``tracker plan`` does;
- ``live-plan`` and ``live-replay``: the same two recordings as ``tracker track`` writes them now,
  during the run (:mod:`tracker.record.livewriter`): the controller messages arrive on a simulated
  clock and the file is flushed once per second of it, as the flushing thread does; the figures are
  the sum of the flushes and the close, and the longest flush (what a run's own thread competes
  with, at the benchmark's 20x);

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
    if kind.startswith("live"):
        return live_child(kind, source, out, config, tle, rate, trajectory, timeline, sent, step)
    begin, cpu = time.perf_counter(), time.process_time()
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
        begin, cpu = time.perf_counter(), time.process_time()
        if kind == "plain-plan":
            counts = write_plan(plan, inputs, summary, out)
        else:
            counts = write_plan(plan, inputs, summary, out, extra_channels=channels,
                                extra_metadata={"track": {"speed": str(SPEED)}},
                                retime=lambda c: retimed_channel(c, timeline.map_ns))
    print(json.dumps({"seconds": time.perf_counter() - begin, "cpu_s": time.process_time() - cpu,
                      "messages": sum(counts.values())}))


def live_child(kind, source, out, config, tle, rate, trajectory, timeline, sent, step):
    """In the child: the live recording of a run, its controller messages fed on a simulated clock."""
    import numpy as np

    from tracker.live.protocol import Status
    from tracker.live.session import CONTROLLER_TOPICS, HOLD_S, RATES, SCHEMAS, Recorder
    from tracker.record.livewriter import block_ns_for, plan_recording, replay_recording

    now = [int(sent.time_ns[0]) - 2 * 10**9]
    recorder = Recorder(sent, SPEED, clock_ns=lambda: now[0])
    live_channels = [(topic, *SCHEMAS[topic], RATES[topic]) for topic in CONTROLLER_TOPICS]
    metadata = {"track.start": {"speed": str(SPEED)}}
    plan_s, cpu = 0.0, time.process_time()
    if kind == "live-replay":
        recording = replay_recording(out, source, timeline.map_ns, live_channels, metadata, ("track", "track.start"),
                                     block_ns=block_ns_for(sent.time_ns))
    else:
        from tracker.cli import plan as plan_cli
        from tracker.cli.main import build_parser

        args = build_parser().parse_args(["plan", "--config", config, "--tle", tle, *PASS, "--rate", f"{rate:g}",
                                          "--out", out])
        plan, summary, inputs = plan_cli.make_plan(plan_cli.choose(args, out), None)
        begin, cpu = time.perf_counter(), time.process_time()
        recording = plan_recording(out, plan, inputs, summary, timeline.map_ns, live_channels, metadata,
                                   block_ns=block_ns_for(sent.time_ns))
        plan_s = time.perf_counter() - begin
    recording.follow(recorder.take)
    flushes = [plan_s]
    second, first = 10**9, 0
    end_ns = int(sent.time_ns[-1]) + 2 * 10**9
    while now[0] < end_ns:  # one second of the run at a time: its batches and STATUS replies, then a flush
        now[0] += second
        while first < len(sent) and int(sent.time_ns[first]) - 2 * 10**9 < now[0]:
            recorder.on_sent(int(sent.time_ns[first]) - 2 * 10**9, first, min(first + step, len(sent)))
            recorder.on_status(int(sent.time_ns[first]), Status("RUNNING", int(sent.time_ns[first]), step,
                                                                np.asarray(sent.length_mm[first]) - 0.1))
            first += step
        now[0] += int(HOLD_S * 10**9)  # the hold: what is a second old is final
        begin = time.perf_counter()
        recording.flush()
        flushes.append(time.perf_counter() - begin)
        now[0] -= int(HOLD_S * 10**9)
    begin = time.perf_counter()
    counts = recording.close({"track": {"speed": str(SPEED)}})
    flushes.append(time.perf_counter() - begin)
    print(json.dumps({"seconds": sum(flushes), "cpu_s": time.process_time() - cpu, "messages": sum(counts.values()),
                      "longest": max(flushes[1:-1]), "close": flushes[-1], "chunks": recording.chunks}))


def run_child(*argv):
    """Run one child; return its JSON result with the child's peak memory (``peak_mb``) added."""
    child = timed_child([sys.executable, str(Path(__file__).resolve()), "--child", *map(str, argv)], ROOT, ok=(0,))
    return dict(json.loads(child.stdout.splitlines()[-1]), peak_mb=child.peak_mb)


KINDS = (("plain-plan", "tracker plan's writer"),
         ("plan", "tracker track, plan: at the end of the run (before)"),
         ("live-plan", "tracker track, plan: as the run goes (now)"),
         ("replay", "tracker track --replay: at the end (before)"),
         ("live-replay", "tracker track --replay: as the run goes (now)"))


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
        print("what writing the recording costs (wall and CPU seconds, all threads; the child's peak memory); "
              f"a run at {SPEED:g}x flushed once a second")
        for rate in args.rates:
            source = Path(folder) / f"plan-{rate:g}.mcap"
            subprocess.run([sys.executable, "-m", "tracker", "plan", "--config", str(config), "--tle", str(tle), *PASS,
                            "--rate", f"{rate:g}", "--out", str(source)], cwd=ROOT, check=False,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            counts = set()
            for kind, title in KINDS:
                result = run_child(kind, source, Path(folder) / f"{kind}.mcap", config, tle, rate)
                if kind != "plain-plan":  # the plan alone, without the controller channels
                    counts.add(result["messages"])
                line = (f"{rate:>6g} Hz  {title:<52} {result['seconds']:>6.2f} s  cpu {result['cpu_s']:>6.2f} s  "
                        f"{result['peak_mb']:>5.0f} MB")
                if "longest" in result:
                    line += (f"  longest flush {result['longest']:.3f} s, close {result['close']:.3f} s, "
                             f"{result['chunks']} chunks")
                print(line, flush=True)
            assert len(counts) == 1, counts  # every way of tracker track writes the same messages
            print(f"{rate:>6g} Hz  {counts.pop()} messages")
        stamps(source)


if __name__ == "__main__":
    main()
