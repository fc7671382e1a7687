"""What the benchmarks time with: the best of repeated calls in this process, and a whole child process."""

from dataclasses import dataclass
import os
import subprocess
import tempfile
import time


def best(function, repeat=3):
    """Return ``(seconds, result)``: the shortest of ``repeat`` calls of ``function()`` and its last result."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = function()
        times.append(time.perf_counter() - t)
    return min(times), out


@dataclass(frozen=True)
class Child:
    """A finished child process: wall and CPU (user + system) seconds, peak RSS, output, exit status."""

    seconds: float
    cpu_s: float
    peak_mb: float
    stdout: bytes
    stderr: bytes
    code: int


def run_child(command, cwd, ok=(0, 1), env=None):
    """Run ``command`` in ``cwd``, timed from outside (imports included); SystemExit unless its exit status
    is in ``ok``. Peak memory is the child's own max RSS (``os.wait4``, so the child is reaped here; its
    stderr goes to a file, so that neither pipe can fill while the other is read); ``env`` the child's
    environment (None: this one's)."""
    with tempfile.TemporaryFile() as errors:
        start = time.perf_counter()
        child = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=errors, cwd=cwd, env=env)
        stdout = child.stdout.read()
        child.stdout.close()
        _, status, usage = os.wait4(child.pid, 0)
        seconds = time.perf_counter() - start
        child.returncode = os.waitstatus_to_exitcode(status)  # reaped by wait4: Popen must not wait again
        errors.seek(0)
        stderr = errors.read()
    if child.returncode not in ok:
        raise SystemExit(f"{' '.join(map(str, command))} failed ({child.returncode}): {stderr.decode()}")
    return Child(seconds, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0, stdout, stderr,
                 child.returncode)
