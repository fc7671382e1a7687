"""SIGTERM while a command writes its output: no temporary file left, the existing output untouched, exit 143.

Real subprocesses and real signals: the child is frozen (SIGSTOP) at a chosen moment of its write phase
— when its temporary ``.NAME.*.partial`` appears, once it has grown, once it is past half the final
size — sent SIGTERM, and let go (SIGCONT), so that the signal lands where it is meant to whatever the
machine's speed.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

PLAN = ["plan", "--start", "2026-12-14T00:00:00Z", "--rate", "10"]


def _tracker(*args, cwd):
    return subprocess.run([sys.executable, "-m", "tracker", *args], cwd=cwd, capture_output=True, timeout=300)


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """The plan's recording, written once: the existing output each run starts from, and its final size."""
    folder = tmp_path_factory.mktemp("signals")
    done = _tracker(*PLAN, "--out", "pass.mcap", cwd=folder)
    assert done.returncode == 0, done.stderr.decode()
    return folder / "pass.mcap"


def _partial(folder, name):
    found = list(Path(folder).glob(f".{name}.*.partial"))
    try:
        return found[0], found[0].stat().st_size
    except (IndexError, FileNotFoundError):
        return None, None


def _terminate_during_write(command, folder, name, moment_bytes, signum=signal.SIGTERM):
    """Run ``tracker COMMAND`` in ``folder``; freeze it once its temporary output holds ``moment_bytes``, send
    SIGTERM, let it go. Return ``(size when frozen, exit status, stderr)``; size None: the write ended
    before the moment came (the caller runs it again)."""
    child = subprocess.Popen([sys.executable, "-m", "tracker", *command], cwd=folder, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE)
    frozen = None
    try:
        deadline = time.monotonic() + 120  # a guard against hanging, not a measurement
        while child.poll() is None and time.monotonic() < deadline:
            path, size = _partial(folder, name)
            if path is not None and size >= moment_bytes:
                child.send_signal(signal.SIGSTOP)
                _, frozen = _partial(folder, name)  # still there, frozen: the signal lands in the write phase
                if frozen is not None:
                    break
                child.send_signal(signal.SIGCONT)
            time.sleep(0.0005)
        if child.poll() is None:
            child.send_signal(signum)
            child.send_signal(signal.SIGCONT)
        _, err = child.communicate(timeout=120)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    return frozen, child.returncode, err.decode()


def _until_caught(command, folder, name, moment_bytes, before, signum=signal.SIGTERM):
    for _ in range(3):
        (folder / name).write_bytes(before)
        frozen, status, err = _terminate_during_write(command, folder, name, moment_bytes, signum)
        if frozen is not None:
            return frozen, status, err
        assert status == 0, err  # it finished first: a whole new output; try the moment again
    pytest.fail(f"the write phase of tracker {command[0]} never reached {moment_bytes} bytes while watched")


@pytest.mark.parametrize("moment", ["created", "growing", "past half"])
def test_sigterm_during_the_plans_write_phase(tmp_path, written, moment):
    before = written.read_bytes()
    final = len(before)
    moment_bytes = {"created": 0, "growing": 1, "past half": final // 2}[moment]
    frozen, status, err = _until_caught(PLAN + ["--out", "pass.mcap"], tmp_path, "pass.mcap", moment_bytes, before)
    assert frozen >= moment_bytes
    assert status == 128 + signal.SIGTERM, err
    assert err.endswith("tracker: terminated\n") and "Traceback" not in err, err
    assert sorted(os.listdir(tmp_path)) == ["pass.mcap"]  # no .pass.mcap.*.partial
    assert (tmp_path / "pass.mcap").read_bytes() == before


def test_sighup_during_the_plans_write_phase(tmp_path, written):
    """A terminal that goes away (an ssh session dropped): SIGHUP left .pass.mcap.*.partial and exit 129 by the
    default action; now it ends as SIGTERM does."""
    before = written.read_bytes()
    frozen, status, err = _until_caught(PLAN + ["--out", "pass.mcap"], tmp_path, "pass.mcap", 1, before,
                                        signal.SIGHUP)
    assert status == 128 + signal.SIGHUP and err.endswith("tracker: terminated\n"), err
    assert sorted(os.listdir(tmp_path)) == ["pass.mcap"]
    assert (tmp_path / "pass.mcap").read_bytes() == before


def test_sigterm_during_an_export(tmp_path, written):
    recording = tmp_path / "pass.mcap"
    recording.write_bytes(written.read_bytes())
    before = b"an earlier export\n"
    command = ["export", "pass.mcap", "--csv", "setpoints.csv", "--rate", "100"]
    frozen, status, err = _until_caught(command, tmp_path, "setpoints.csv", 1, before)
    assert status == 128 + signal.SIGTERM and "Traceback" not in err, err
    assert sorted(os.listdir(tmp_path)) == ["pass.mcap", "setpoints.csv"]
    assert (tmp_path / "setpoints.csv").read_bytes() == before
