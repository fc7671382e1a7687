"""Where the time of one ``tracker`` process goes: the instrumented child of ``bench_plan.py --split``
and ``bench_read.py --split``.

    python benchmarks/split.py MODULES_FILE plan --config ... --out x.mcap

The child first imports every module a real run imports (``MODULES_FILE``: their names, one a line, as
``python -X importtime`` listed them), timing that as "imports", then runs the command with timing
wrappers around the functions of each stage. A stage's time is exclusive (a wrapped call inside another
wrapped call counts for the inner stage), on the main thread, both in wall time and in the main thread's
CPU time (which a busy machine disturbs less); the worker threads (pose chunks, zstd) are timed separately,
and so is the main thread's wait for them. Prints one JSON document on stderr's last line.
"""

import os
import sys
import threading
import time

START = time.perf_counter()
sys.path.insert(0, os.getcwd())  # the checkout being measured, as ``python -m tracker`` would import it
_stack = []  # [label, started, time of wrapped callees, CPU started, CPU of wrapped callees]
_totals = {}
_cpu = {}
_threads = {}
_lock = threading.Lock()


def _add(label, seconds, cpu):
    _totals[label] = _totals.get(label, 0.0) + seconds
    _cpu[label] = _cpu.get(label, 0.0) + cpu


def wrap(owner, name, label):
    """Replace ``owner.name`` by a wrapper that adds its exclusive main-thread time to ``label``."""
    function = getattr(owner, name)

    def timed(*args, **kwargs):
        if threading.current_thread() is not threading.main_thread():
            return function(*args, **kwargs)
        frame = [label(_stack[-1][0] if _stack else None) if callable(label) else label, time.perf_counter(), 0.0,
                 time.thread_time(), 0.0]
        _stack.append(frame)
        try:
            return function(*args, **kwargs)
        finally:
            _stack.pop()
            spent, cpu = time.perf_counter() - frame[1], time.thread_time() - frame[3]
            _add(frame[0], spent - frame[2], cpu - frame[4])
            if _stack:
                _stack[-1][2] += spent
                _stack[-1][4] += cpu

    setattr(owner, name, timed)


def wrap_thread(owner, name, label):
    """Replace ``owner.name`` by a wrapper that adds its CPU time on worker threads to ``label``."""
    function = getattr(owner, name)

    def timed(*args, **kwargs):
        started = time.thread_time()
        try:
            return function(*args, **kwargs)
        finally:
            with _lock:
                _threads[label] = _threads.get(label, 0.0) + time.thread_time() - started

    setattr(owner, name, timed)


def instrument_plan():
    import concurrent.futures

    import tracker.cli.plan as plan
    import tracker.plan.summary as summary
    import tracker.plan.trajectory as trajectory
    import tracker.record.bulkwriter as bulkwriter
    import tracker.record.writer as writer
    import tracker.sky.schedule as schedule

    for name in ("configured", "element_sets", "chosen_sets", "observations"):
        wrap(plan, name, "config, elements, Earth orientation, ephemeris")
    wrap(schedule, "search_start", "config, elements, Earth orientation, ephemeris")
    wrap(schedule, "choose_pass", "pass search")
    for name in ("sample_line_of_sight", "interpolate_line_of_sight", "pointing", "platform_angles", "pass_track",
                 "boresight_sun_separation"):
        wrap(trajectory, name, "geometry (line of sight, pointing)")
    wrap(trajectory, "plan_pass", "pose work (IK, envelopes, flags; what the main thread waits for)")
    wrap_thread(trajectory, "_pose_chunk", "pose chunks")
    wrap(summary, "summarize", "summary")
    wrap(writer, "metadata_records", "writing (records, index, file)")

    plan_channels = writer.plan_channels

    def channels(*args, **kwargs):
        made = plan_channels(*args, **kwargs)
        for channel in made:
            wrap(channel, "encode", "encoding (JSON payloads)")
        return made

    writer.plan_channels = channels
    wrap(writer, "plan_channels", "encoding (JSON payloads)")
    for name in ("start", "register_schema", "register_channel", "add_metadata", "add_attachment", "add_block",
                 "finish"):
        wrap(bulkwriter.BulkWriter, name, "writing (records, index, file)")
    wrap(concurrent.futures.Future, "result",
         lambda parent: "compression (waiting for the zstd thread)" if parent and parent.startswith("writing")
         else parent or "other")
    init = bulkwriter.BulkWriter.__init__

    def compressor(self, *args, **kwargs):
        init(self, *args, **kwargs)
        self._compressor = _Timed(self._compressor)

    bulkwriter.BulkWriter.__init__ = compressor


class _Timed:
    def __init__(self, compressor):
        self._compressor = compressor

    def compress(self, data):
        started = time.thread_time()
        try:
            return self._compressor.compress(data)
        finally:
            with _lock:
                _threads["zstd compression"] = _threads.get("zstd compression", 0.0) + time.thread_time() - started


def instrument_read():
    import tracker.cli.export as export
    import tracker.record.export as exports
    import tracker.record.read as read

    wrap(read, "read_trajectory", "read_trajectory")
    wrap(exports, "write_setpoints", "write_setpoints")
    wrap(export, "run", "other")


def main():
    modules_file, *argv = sys.argv[1:]
    with open(modules_file) as f:
        names = [line.strip() for line in f if line.strip()]
    started, cpu = time.perf_counter(), time.thread_time()
    for name in names:
        try:
            __import__(name)
        except Exception:  # noqa: BLE001 - a module a real run imports conditionally, or only as a side effect
            pass
    imports, imports_cpu = time.perf_counter() - started, time.thread_time() - cpu
    (instrument_plan if argv[0] == "plan" else instrument_read)()
    from tracker.cli.main import main as tracker_main

    wrap(sys.modules["tracker.cli.main"], "run", "other")
    started = time.perf_counter()
    try:
        tracker_main(argv)
    except SystemExit as exc:
        status = exc.code
    run = time.perf_counter() - started
    import json

    doc = {"status": status, "before": started - START - imports, "imports": imports, "imports_cpu": imports_cpu,
           "run": run, "stages": _totals, "stages_cpu": _cpu, "threads": _threads,
           "process_cpu": time.process_time()}
    print(json.dumps(doc), file=sys.stderr)


if __name__ == "__main__":
    main()
