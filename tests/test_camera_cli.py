"""``tracker camera-sim`` as a command: real subprocesses sent real signals, its recording read back by mcap's own
reader (and its schema checked by jsonschema), its --json, and the one-line refusals of bad input (exit 2)."""

import datetime as dt
import json
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.camera_server import CorrectionsServer
from tests.helpers import run
from tracker.live.sim import ControllerSim
from tracker.timeutil import utc_ns

CULMINATION_NS = utc_ns(dt.datetime(2026, 12, 14, 1, 42, 1, tzinfo=dt.timezone.utc))


@pytest.fixture
def rig():
    """A controller simulator owned by a connection of the test, and a corrections server (the sky at culmination
    at a thousandth of real time)."""
    sim = ControllerSim("127.0.0.1", port=0, watchdog_ms=60_000)
    sim.start()
    owner = socket.create_connection(sim.address)
    owner.sendall(b"HELLO tracker 1 6\n")
    assert owner.recv(100).startswith(b"OK")
    server = CorrectionsServer((CULMINATION_NS, time.time_ns(), 0.001))
    yield sim, server
    server.close()
    owner.close()
    sim.close()


def _camera_process(sim, server, out, *extra):
    return subprocess.Popen([sys.executable, "-m", "tracker", "camera-sim", "--controller",
                             f"127.0.0.1:{sim.address[1]}", "--corrections", server.address, "--out", str(out),
                             "--fov-mrad", "1000", "--noise-urad", "10", "--seed", "3", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _until_reports(server, child, count, guard_s=60.0):
    deadline = time.monotonic() + guard_s  # a guard against hanging, not a timing assert
    while len(server.reports()) < count:
        assert child.poll() is None, child.communicate()
        assert time.monotonic() < deadline, "camera-sim sent no reports"
        time.sleep(0.05)


def _read(path):
    from mcap.reader import make_reader

    with open(path, "rb") as stream:
        reader = make_reader(stream)
        messages = {}
        for schema, channel, message in reader.iter_messages():
            messages.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data), schema))
        return messages, reader.get_summary(), {m.name: m.metadata for m in reader.iter_metadata()}


@pytest.mark.parametrize("signum, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_ends_it_with_bye_and_its_recording(rig, tmp_path, signum, status):
    import jsonschema

    sim, server = rig
    out = tmp_path / "camera.mcap"
    child = _camera_process(sim, server, out, "--json")
    try:
        _until_reports(server, child, 8)
        child.send_signal(signum)
        stdout, stderr = child.communicate(timeout=60)
    finally:
        child.kill()
    assert child.returncode == status, stderr
    assert server.lines[-1][2] == "BYE" and server.violations == []
    document = json.loads(stdout)
    assert document["result"]["reason"] == "interrupted" and document["exit_status"] == status
    reports = server.reports()
    assert document["offsets_sent"] == len(reports) and document["frames"] == len(reports)
    messages, summary, metadata = _read(out)
    residual = messages["/pointing/residual"]
    assert len(residual) == len(reports) == document["output"]["messages"]["/pointing/residual"]
    schema = json.loads(residual[0][2].data)
    jsonschema.Draft202012Validator.check_schema(schema)
    for _, payload, _ in residual:
        jsonschema.validate(payload, schema)
    # every frame's record holds what its OFFSET said, at its exposure time
    for (log_time, payload, _), (_, _, t_ns, fields) in zip(residual, reports):
        assert log_time == t_ns == payload["start_ns"] + round(payload["t_s"] * 1e9)
        assert payload["report"] == "offset" and payload["in_field"]
        assert abs(payload["measured_dx_urad"] - fields[0]) <= 0.0015 and fields[2] == payload["sigma_urad"] == 10.0
    noise = np.array([[p["measured_dx_urad"] - p["receive_dx_urad"], p["measured_dy_urad"] - p["receive_dy_urad"]]
                      for _, p, _ in residual])
    drawn = np.random.default_rng(3).normal(0.0, 10.0, noise.shape)  # --seed 3: two draws a frame, in order
    assert np.max(np.abs(noise - drawn)) < 0.003
    assert [json.loads(metadata["camera"]["exit_status"]), json.loads(metadata["camera"]["truth"])["time_bias_s"]] \
        == [status, 0.0]
    assert "/camera/events" in messages and summary.statistics.message_count == sum(len(v) for v in messages.values())


def test_the_text_summary(rig, tmp_path, capsys):
    sim, server = rig
    out = tmp_path / "run.mcap"
    status, stdout, err = run(capsys, "camera-sim", "--controller", f"127.0.0.1:{sim.address[1]}", "--corrections",
                              server.address, "--out", str(out), "--fov-mrad", "1000", "--duration-s", "1",
                              "--time-bias-s", "0.5", "--cross-track-m", "300", "--noise-urad", "0")
    assert status == 0, err
    lines = stdout.splitlines()
    reports = server.reports()
    import re

    counts = re.fullmatch(r"Camera: (\d+) exposures, (\d+) frames with a pose: (\d+) OFFSET, 0 NOSIGNAL, 0 unsent, "
                          r"0 refused; 0 without a pose, 0 skipped\.", lines[0])
    assert counts is not None, lines[0]
    exposures, frames, offsets = (int(v) for v in counts.groups())
    assert frames == offsets == len(reports) >= 10 and exposures - frames in (0, 1, 2)  # the last ones pending
    assert "Truth: CUBESAT-350 (SYNTHETIC) (TLE) +0.5 s along its orbit and +300 m across it; the boresight should " \
           "follow the transmit direction (refracted)." in lines
    assert "Camera model: field of view 1000 mrad, 20 Hz, latency 0.05 s, noise 0 urad (seed 0)." in lines
    assert lines[-2] == "Ended: camera-sim ran its 1 s." and lines[-1].startswith(f"Wrote {out} (")
    assert any(line.startswith("Residual (true minus pointed): RMS ") for line in lines)
    assert "observing tracker-sim" in err and "tracker: note: camera-sim ran its 1 s" in err


@pytest.mark.parametrize("options, message", [
    (["--corrections", "127.0.0.1"], "--corrections: expected HOST:PORT"),
    (["--rate-hz", "0"], "--rate-hz: must be within (0, 1000] Hz, got 0 Hz"),
    (["--fov-mrad", "-1"], "--fov-mrad: must be within (0, 1570.8] mrad, got -1 mrad"),
    (["--latency-s", "nan"], "--latency-s: must be within [0, 60] s, got nan s"),
    (["--reconnect-s", "-1"], "--reconnect-s: must be >= 0, got -1"),
    (["--tle", "missing.tle"], "missing.tle"),
])
def test_bad_options_are_one_line_and_exit_2(capsys, tmp_path, options, message):
    args = {"--controller": "127.0.0.1:9", "--corrections": "127.0.0.1:9", "--out": str(tmp_path / "c.mcap")}
    for option, value in zip(options[::2], options[1::2]):
        args[option] = value
    status, out, err = run(capsys, "camera-sim", *[part for item in args.items() for part in item], "--connect-s",
                           "0")
    assert status == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert message in err and err.startswith("tracker: error: ")
    assert not (tmp_path / "c.mcap").exists()


def test_the_output_may_not_be_the_configuration(capsys, tmp_path):
    config = tmp_path / "site.toml"
    config.write_text("[station]\nlatitude_deg = 31.0\nlongitude_deg = -115.5\nheight_m = 2800.0\n")
    status, _, err = run(capsys, "camera-sim", "--controller", "127.0.0.1:9", "--corrections", "127.0.0.1:9",
                         "--config", str(config), "--out", str(config))
    assert status == 2 and "is the same file as the input" in err and "(--config)" in err
    assert len(err.strip().splitlines()) == 1
    assert config.read_text().startswith("[station]")


def test_nothing_listening_is_one_line_and_exit_2(capsys, tmp_path):
    with socket.socket() as free:
        free.bind(("127.0.0.1", 0))
        port = free.getsockname()[1]
    status, out, err = run(capsys, "camera-sim", "--controller", "127.0.0.1:9", "--corrections", f"127.0.0.1:{port}",
                           "--connect-s", "0.2", "--out", str(tmp_path / "c.mcap"))
    assert status == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert f"no corrections server answered at 127.0.0.1:{port} within 0.2 s" in err and "refused" in err
    assert not (tmp_path / "c.mcap").exists()
