"""``tracker campaign`` on its two engines, and across a kill: the same inputs give the same bytes.

A real Dask cluster (``dask scheduler`` and two ``dask worker --no-nanny`` processes on loopback) runs the campaign
of tests/campaign_scenario.py over 0.4 days (6 chunks); a local pool of one worker runs it too, killed
by SIGKILL (its whole process group: the command and its worker) once the first chunk is on disk, then
run again to the end. Every output of the two must be byte for byte the same, and the second run must
say it kept the chunks of the first.
"""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from campaign_scenario import campaign_args, tracker, write_inputs

GUARD_S = 120.0  # against a hang only


def _wait(predicate, what, timeout=GUARD_S):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"gave up waiting for {what}")
        time.sleep(0.02)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A Dask scheduler and two single-threaded workers, as processes on loopback; yields the address."""
    folder = tmp_path_factory.mktemp("dask")
    file = folder / "scheduler.json"
    processes = [subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
                                   "--no-dashboard", "--scheduler-file", str(file)], cwd=folder,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        _wait(lambda: file.exists() and file.stat().st_size > 0, "the scheduler file")
        address = json.loads(file.read_text())["address"]
        for _ in range(2):
            # no nanny: the campaign uses nothing of it (no restarts), and each would be one more process to
            # start and to stop (up 4.9 -> 1.8-2.9 s, down 1.8 -> 0.3 s measured)
            processes.append(subprocess.Popen([sys.executable, "-m", "dask", "worker", address, "--nthreads", "1",
                                               "--nworkers", "1", "--no-nanny", "--no-dashboard", "--host",
                                               "127.0.0.1", "--local-directory", str(folder)], cwd=folder,
                                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from dask.distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=GUARD_S)
        yield address
    finally:  # the workers first, while their scheduler still answers their goodbye; then the scheduler
        for group in (processes[1:], processes[:1]):
            for p in group:
                p.terminate()
            for p in group:
                try:
                    p.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()


def _outputs(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_dask_and_a_killed_then_resumed_pool_give_the_same_bytes(tmp_path, cluster):
    dask_folder, pool_folder = tmp_path / "dask", tmp_path / "pool"
    for folder in (dask_folder, pool_folder):
        folder.mkdir()
        write_inputs(folder)
    done = tracker(dask_folder, *campaign_args("out", "0.4", "--plans", "plans", "--dask", cluster, "--json"))
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report["campaign"]["engine"].startswith(f"the Dask cluster at {cluster} (2 worker thread(s))")
    assert report["campaign"]["chunks"] == 6 and report["scheduled"] >= 3

    # the pool, one worker, killed with SIGKILL once a chunk is on disk
    log = pool_folder / ".out.campaign" / "chunks.jsonl"
    child = subprocess.Popen([sys.executable, "-m", "tracker",
                              *campaign_args("out", "0.4", "--plans", "plans", "--workers", "1", "--json")],
                             cwd=pool_folder, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True)
    try:
        _wait(lambda: log.exists() and log.read_bytes().count(b"\n") >= 1, "the first chunk")
        os.killpg(child.pid, signal.SIGKILL)
        child.wait(timeout=GUARD_S)
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
    assert child.returncode == -signal.SIGKILL
    kept = log.read_bytes().count(b"\n")
    assert 1 <= kept < 6
    assert not (pool_folder / "out").exists() and not (pool_folder / "plans").exists()  # no half-written folder
    done = tracker(pool_folder, *campaign_args("out", "0.4", "--plans", "plans", "--workers", "1", "--json"))
    assert done.returncode == 0, done.stderr
    resumed = json.loads(done.stdout)
    assert resumed["campaign"]["chunks_resumed"] == kept
    assert resumed["stations"] == report["stations"]

    dask_outputs, pool_outputs = _outputs(dask_folder / "out"), _outputs(pool_folder / "out")
    assert sorted(dask_outputs) == sorted(pool_outputs)
    for name in dask_outputs:
        assert dask_outputs[name] == pool_outputs[name], name
    assert _outputs(dask_folder / "plans") == _outputs(pool_folder / "plans")
    assert len(_outputs(pool_folder / "plans")) == report["scheduled"]
    assert not (pool_folder / ".out.campaign").exists()


def test_other_inputs_start_the_work_folder_afresh(tmp_path):
    """A work folder left by a killed campaign is only resumed by the same inputs."""
    from tracker.campaign.store import WorkFolder

    out = tmp_path / "out"
    first = WorkFolder(out, "a" * 64, {})
    first.open()
    first.append({"key": "0/0/0", "rows": []})
    first.close()
    again = WorkFolder(out, "a" * 64, {})
    assert again.open() == {"0/0/0"}
    again.close()
    with open(again.log_path, "ab") as f:  # a line cut by a kill
        f.write(b'{"key":"0/1/0","ro')
    cut = WorkFolder(out, "a" * 64, {})
    assert cut.open() == {"0/0/0"}
    cut.append({"key": "0/1/0", "rows": []})
    cut.close()
    assert [k for k, _, _ in WorkFolder(out, "a" * 64, {}).index()] == ["0/0/0", "0/1/0"]
    other = WorkFolder(out, "b" * 64, {})
    assert other.open() == set()
    other.close()
