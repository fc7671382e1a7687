"""The verbs around a live run: ``tracker controller-sim`` and ``tracker layout``."""

import json
from pathlib import Path
import re
import signal
import socket
import subprocess
import sys

import pytest

from helpers import run

ROOT = Path(__file__).resolve().parents[1]


def ask(sock, line):
    sock.sendall(line.encode() + b"\n")
    data = b""
    while not data.endswith(b"\n"):
        chunk = sock.recv(4096)
        assert chunk, "closed"
        data += chunk
    return data.decode().rstrip("\n")


def test_controller_sim_serves_the_protocol_with_its_options_until_a_signal():
    process = subprocess.Popen(
        [sys.executable, "-m", "tracker", "controller-sim", "--listen", "127.0.0.1:0", "--capacity", "700",
         "--watchdog-ms", "250", "--lag-s", "0.05", "--name", "bench-1", "--stroke-mm", "500,1500",
         "--initial-length-mm", "600,700,800,900,1000,1100", "--fault", "refuse-batch=1:FULL", "--json"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = process.stderr.readline()
        assert "controller-sim bench-1 listening on" in first
        assert "capacity 700, watchdog 250 ms, lag 0.05 s, fault refuse-batch=1" in first
        port = int(re.search(r"listening on 127\.0\.0\.1:(\d+)", first).group(1))
        with socket.create_connection(("127.0.0.1", port), timeout=5) as sock:
            assert ask(sock, "HELLO tracker 1 6") == "OK bench-1 700 250"
            status = ask(sock, "STATUS").split(" ")
            assert status[0:2] == ["STATUS", "IDLE"]
            assert [float(v) for v in status[4:10]] == [600, 700, 800, 900, 1000, 1100]
            line = " ".join(["9000000000000000000"] + ["1450.0"] * 6 + ["0"] * 6)  # inside 500..1500
            sock.sendall(b"APPEND 1\n")
            assert ask(sock, line).startswith("ERR FULL injected")  # the first batch refused as asked
            sock.sendall(b"APPEND 1\n")
            assert ask(sock, line) == "OK 1"
        process.send_signal(signal.SIGINT)
        assert process.wait(10) == 0
        rest = process.stderr.read()
        assert "stopped (IDLE, fault 0)" in rest and "Traceback" not in rest
        report = json.loads(process.stdout.read())  # --json: one document when it stops
        assert report["name"] == "bench-1" and report["listen"] == f"127.0.0.1:{port}"
        assert report["faults"] == ["refuse-batch=1"] and report["last_status"]["state"] == "IDLE"
        assert report["last_status"]["level"] == 1 and report["last_status"]["length_mm"][0] == 600.0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


@pytest.mark.parametrize("argv, words", [
    (["--fault", "explode=3"], "--fault: unknown fault 'explode'"),
    (["--initial-length-mm", "900,900,900"], "--initial-length-mm: expected one length or six"),
    (["--initial-length-mm", "2000"], "initial_length_mm: must be within the stroke"),
    (["--stroke-mm", "900"], "--stroke-mm: expected 2 comma-separated numbers"),
    (["--capacity", "0"], "capacity: must be an integer >= 1"),
    (["--lag-s", "-1"], "lag_s: must be >= 0"),
    (["--listen", "127.0.0.1:70000"], "port must be 0..65535"),
])
def test_controller_sim_bad_options_are_one_line(capsys, argv, words):
    code, out, err = run(capsys, "controller-sim", "--listen", "127.0.0.1:0", *argv)
    assert code == 2 and out == ""
    assert err.count("tracker: error:") == 1 and words in err, err


def test_controller_sim_on_a_busy_port_exits_1(capsys):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        code, _, err = run(capsys, "controller-sim", "--listen", f"127.0.0.1:{port}")
    assert code == 1 and f"cannot listen on 127.0.0.1:{port}: address already in use" in err


def test_layout_to_stdout_and_to_a_file(capsys, tmp_path):
    from tracker.record.layout import layout_document

    code, out, err = run(capsys, "layout")
    assert code == 0 and err == ""
    assert json.loads(out) == layout_document()
    path = tmp_path / "tracker-layout.json"
    code, out, _ = run(capsys, "layout", "--out", str(path))
    assert code == 0 and f"Wrote the layout to {path} (9 panels)" in out and "Import from file" in out
    assert json.loads(path.read_text()) == layout_document()
    code, out, _ = run(capsys, "layout", "--out", str(path), "--json", "--tile-url", "none")
    report = json.loads(out)
    assert report["path"] == str(path) and report["bytes"] == path.stat().st_size and report["tile_url"] is None
    assert "3D!hexapod" in report["panels"] and len(report["panels"]) == 9
    assert json.loads(path.read_text()) == layout_document(tile_url=None)
    custom = "https://tiles.example.org/{z}/{x}/{y}.png"
    code, out, _ = run(capsys, "layout", "--tile-url", custom)
    assert json.loads(out)["configById"]["map!ground-track"]["customTileUrl"] == custom


def test_layout_bad_input_is_one_line(capsys, tmp_path):
    for argv, words in ((["--tile-url", "https://x/{s}/{z}/{x}/{y}.png"], "only {x}, {y} and {z} placeholders"),
                        (["--json"], "--json: the report is of a file written; give --out FILE"),
                        (["--out", str(tmp_path)], "it is a directory"),
                        (["--out", str(tmp_path / "missing" / "l.json")], "no such folder")):
        code, out, err = run(capsys, "layout", *argv)
        assert code == 2 and out == "" and err.count("tracker: error:") == 1 and words in err, (argv, err)


def test_the_layout_plots_fields_the_controller_channels_have():
    from tracker.live.session import SCHEMAS
    from tracker.record.layout import CHANNELS

    for topic, fields in CHANNELS.items():
        if not topic.startswith("/controller/"):
            continue
        properties = json.loads(SCHEMAS[topic][1])["properties"]
        for field, size in fields.items():
            kind = properties[field]
            assert (kind.get("maxItems", 0) if kind["type"] == "array" else 0) == size, (topic, field)
