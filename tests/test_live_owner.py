"""One owner per controller, over loopback against the real simulator (issue 14, item 5): observers, STOP from
anyone and inside a batch, the owner-only watchdog, APPEND refused before its lines, tokens and remote binding."""

import json
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

import pytest
from test_live_sim import Raw, later, points

from tracker.exceptions import ConfigError
from tracker.live.protocol import format_hello, load_token, parse_hello_reply_role, parse_status
from tracker.live.sim import ControllerSim

from helpers import run

MS = 1_000_000
ROOT = Path(__file__).resolve().parents[1]
TOKEN = "tr4cker-s3cret_token~+/=-OK"
OWNED = "ERR STATE another connection owns the controller"


def wait_for(predicate, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


@pytest.fixture
def sim():
    with ControllerSim("127.0.0.1", port=0, capacity=50, watchdog_ms=5000) as sim:
        yield sim


def test_a_second_connection_is_an_observer_its_stop_stops_and_its_motion_commands_are_refused(sim):
    owner, other = Raw(sim.address), Raw(sim.address)
    assert owner.ask("HELLO tracker 1 6") == "OK tracker-sim 50 5000"
    assert other.ask("HELLO tracker 1 6") == "OK tracker-sim 50 5000 observer"
    t = later(3000)
    assert owner.ask("APPEND 20", *points([t + i * 50 * MS for i in range(20)])) == "OK 20"
    assert owner.ask(f"START {t}") == "OK"
    assert other.ask("APPEND 1", *points([t + 5000 * MS])) == OWNED  # before today's fix: OK 21, executed
    assert other.ask("PING").startswith("PONG ")  # its line was consumed: in step
    assert other.ask("CLEAR") == OWNED and other.ask(f"START {later(100)}") == OWNED
    assert other.level() == 20 and [t for _, t in sim.accepted()][-1] == t + 19 * 50 * MS
    assert other.ask("STOP") == "OK"  # anyone may stop
    status = parse_status(owner.ask("STATUS"))
    assert (status.state, status.level, status.fault) == ("STOPPED", 0, None)
    owner.close()
    other.close()


def test_ownership_is_free_again_when_the_owner_leaves(sim):
    owner, other = Raw(sim.address), Raw(sim.address)
    owner.ask("HELLO tracker 1 6")
    assert parse_hello_reply_role(other.ask("HELLO tracker 1 6")).observer
    owner.close()  # no BYE: the end of file frees it
    wait_for(lambda: sim.resources()["owner"] is None)
    assert other.ask("HELLO tracker 1 6") == "OK tracker-sim 50 5000"
    assert other.ask("CLEAR") == "OK"
    assert other.ask("BYE") == "OK"
    for _ in range(20):  # a client that reconnects at once owns it again, every time
        again = Raw(sim.address)
        assert again.ask("HELLO tracker 1 6") == "OK tracker-sim 50 5000"
        again.close()


def test_a_connection_that_never_said_hello_cannot_feed_the_watchdog():
    with ControllerSim("127.0.0.1", port=0, watchdog_ms=300) as sim:
        owner, stranger, observer = Raw(sim.address), Raw(sim.address), Raw(sim.address)
        owner.ask("HELLO tracker 1 6")
        observer.ask("HELLO tracker 1 6")
        t = later(500)
        owner.ask("APPEND 2", *points([t, t + 5000 * MS]))
        assert owner.ask(f"START {t}") == "OK"
        started = time.monotonic()
        while sim.status().state in ("ARMED", "RUNNING") and time.monotonic() - started < 3.0:
            assert stranger.ask("x").startswith("ERR SYNTAX")  # every 50 ms: before the fix, this kept it fed
            assert observer.ask("STATUS").startswith("STATUS ")
            time.sleep(0.05)
        status = sim.status()
        assert (status.state, status.fault) == ("STOPPED", "WATCHDOG")
        assert time.monotonic() - started < 2.0  # the watchdog's 0.3 s (and the tick), not the 3 s guard
        for raw in (owner, stranger, observer):
            raw.close()


def test_stop_inside_an_open_batch_stops_at_once():
    with ControllerSim("127.0.0.1", port=0, watchdog_ms=5000) as sim:
        raw = Raw(sim.address)
        raw.ask("HELLO tracker 1 6")
        t = later(200)
        assert raw.ask("APPEND 50", *points([t + i * 100 * MS for i in range(50)])) == "OK 50"
        assert raw.ask(f"START {t}") == "OK"
        wait_for(lambda: sim.status().state == "RUNNING")
        raw.send("APPEND 3", *points([t + 6000 * MS]), "STOP")
        assert raw.reply() == "ERR STATE batch aborted by STOP"  # before the fix: nothing, a swallowed STOP
        assert raw.reply() == "OK"
        assert sim.status().state == "STOPPED"  # at once, not when the run would have ended
        status = parse_status(raw.ask("STATUS"))
        assert (status.state, status.level) == ("STOPPED", 0)
        raw.close()


def test_stop_without_hello_stops():
    with ControllerSim("127.0.0.1", port=0, watchdog_ms=5000) as sim:
        owner, button = Raw(sim.address), Raw(sim.address)
        owner.ask("HELLO tracker 1 6")
        t = later(2000)
        owner.ask("APPEND 1", *points([t]))
        owner.ask(f"START {t}")
        assert button.ask("STOP") == "OK"  # before the fix: ERR STATE send HELLO first
        assert sim.status().state == "STOPPED"
        owner.close()
        button.close()


def test_append_beyond_the_free_capacity_is_refused_before_its_lines(sim):
    raw = Raw(sim.address, timeout_s=5.0)
    raw.ask("HELLO tracker 1 6")
    t = later(5000)
    assert raw.ask("APPEND 45", *points([t + i * MS for i in range(45)])) == "OK 45"
    started = time.monotonic()
    raw.send("APPEND 1000000")  # none of its lines sent yet: before the fix, no reply until the millionth
    assert raw.reply() == "ERR FULL batch of 1000000 does not fit: level 45 of 50"
    refusal_s = time.monotonic() - started
    raw.send(*points([t + (100 + i) * MS for i in range(5000)]), "STOP", "CLEAR")  # the STOP ends the discarding
    assert raw.reply() == "OK" and raw.reply() == "OK"
    assert raw.level() == 0 and sim.setpoint_lines == 45 + 5000
    assert refusal_s < 5.0
    raw.close()


# -- tokens and remote listening ------------------------------------------------------------------

def test_with_a_token_hello_needs_it_and_three_wrong_tokens_close_the_connection():
    events = []
    with ControllerSim("127.0.0.1", port=0, token=TOKEN, on_event=events.append) as sim:
        raw = Raw(sim.address)
        assert raw.ask("HELLO tracker 1 6") == "ERR STATE authentication required"
        assert raw.ask("STATUS") == "ERR STATE send HELLO first"
        assert raw.ask("HELLO tracker 1 6 token=" + "w" * 20) == "ERR STATE authentication failed"
        assert raw.ask("STOP") == "OK"  # no token needed
        assert raw.ask("AUTH " + "x" * 30) == "ERR STATE authentication failed"
        assert raw.ask("AUTH " + TOKEN[:-1] + "?") == "ERR SYNTAX AUTH: expected one field, a token (16 to 128 of " \
                                                     "A-Z a-z 0-9 . _ ~ + / = -)"
        assert raw.ask("AUTH " + TOKEN[::-1]) == "ERR STATE authentication failed"
        assert raw.reply() == ""  # closed after the third wrong token
        raw.close()
        good = Raw(sim.address)
        assert good.ask(format_hello(TOKEN)) == "OK tracker-sim 5000 500" and good.ask("CLEAR") == "OK"
        other = Raw(sim.address)
        assert other.ask(f"AUTH {TOKEN}") == "OK" and other.ask("HELLO tracker 1 6").endswith(" observer")
        # a confused client that sends its token where it does not belong: never echoed to the log
        t = later(5000)
        good.send("APPEND 3", *points([t]), f"AUTH {TOKEN}", TOKEN)
        assert good.reply().startswith("ERR SYNTAX line 2")
        good.send(f"HELLO tracker 1 6 token={TOKEN} extra", f"{TOKEN} {TOKEN}", f"HELLO tracker 2 6 token={TOKEN}")
        assert [good.reply().split(" ")[:2] for _ in range(3)] == [["ERR", "SYNTAX"]] * 3
        good.close()
        other.close()
    assert any("authentication failed" in line for line in events)
    assert not any(TOKEN in line or TOKEN[:12] in line for line in events)


def test_listening_beyond_loopback_needs_allow_remote_and_a_token():
    with pytest.raises(ConfigError, match="not a loopback address"):
        ControllerSim("0.0.0.0", port=0)
    with pytest.raises(ConfigError, match="not a loopback address"):
        ControllerSim("0.0.0.0", port=0, token=TOKEN)
    with pytest.raises(ConfigError, match="--allow-remote needs a token"):
        ControllerSim("0.0.0.0", port=0, allow_remote=True)
    with ControllerSim("0.0.0.0", port=0, allow_remote=True, token=TOKEN) as sim:
        raw = Raw(("127.0.0.1", sim.address[1]))
        assert raw.ask("HELLO tracker 1 6") == "ERR STATE authentication required"
        raw.close()


def test_controller_sim_refuses_to_listen_beyond_loopback_without_a_token(capsys, monkeypatch, tmp_path):
    monkeypatch.delenv("TRACKER_CONTROLLER_TOKEN", raising=False)
    for argv, words in ((["--listen", "0.0.0.0:0"], "not a loopback address"),
                        (["--listen", "[::]:0", "--allow-remote"], "--allow-remote needs a token")):
        started = time.monotonic()
        code, out, err = run(capsys, "controller-sim", *argv)
        assert code == 2 and out == "" and err.count("\n") == 1, err
        assert err.startswith("tracker: error: --listen ") and words in err
        assert time.monotonic() - started < 10  # a refusal, not a server that runs (well under a second)
    bad = tmp_path / "bad.token"
    bad.write_text("my secret has spaces in it\n")
    code, _, err = run(capsys, "controller-sim", "--token-file", str(bad))
    assert code == 2 and "a character outside that set" in err and "secret" not in err
    code, _, err = run(capsys, "controller-sim", "--token-file", str(tmp_path / "missing"))
    assert code == 2 and err.count("\n") == 1 and "cannot read the token file" in err
    monkeypatch.setenv("TRACKER_CONTROLLER_TOKEN", "too-short")
    code, _, err = run(capsys, "controller-sim")
    assert code == 2 and "TRACKER_CONTROLLER_TOKEN: a token is 16 to 128 characters" in err and "too-short" not in err


def test_controller_sim_with_a_token_never_shows_it(tmp_path):
    token_file = tmp_path / "controller.token"
    token_file.write_text(TOKEN + "\n")
    process = subprocess.Popen([sys.executable, "-m", "tracker", "controller-sim", "--listen", "127.0.0.1:0",
                                "--token-file", str(token_file), "--json"], cwd=ROOT, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    try:
        first = process.stderr.readline()
        assert "token required" in first
        port = int(re.search(r"listening on 127\.0\.0\.1:(\d+)", first).group(1))
        raw = Raw(("127.0.0.1", port))
        assert raw.ask("HELLO tracker 1 6 token=" + TOKEN[:-1] + "X") == "ERR STATE authentication failed"
        assert raw.ask("HELLO tracker 1 6 token=" + TOKEN) == "OK tracker-sim 5000 500"
        raw.send("APPEND 1", TOKEN, f"AUTH {TOKEN}")
        assert raw.reply().startswith("ERR SYNTAX line 1") and raw.reply() == "OK"
        raw.close()
        process.send_signal(signal.SIGTERM)
        assert process.wait(10) == 0
        out, err = process.stdout.read(), first + process.stderr.read()
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    report = json.loads(out)
    assert report["token"] == "set" and report["allow_remote"] is False and report["max_connections"] == 16
    assert "authentication failed" in err and "Traceback" not in err
    assert TOKEN not in out + err and TOKEN[:8] not in out + err


def test_where_the_token_comes_from(tmp_path):
    token_file = tmp_path / "t"
    token_file.write_text(f"  {TOKEN}\r\n")
    assert load_token(None, {}) is None and load_token(None, {"TRACKER_CONTROLLER_TOKEN": ""}) is None
    assert load_token(None, {"TRACKER_CONTROLLER_TOKEN": TOKEN}) == TOKEN
    assert load_token(token_file, {"TRACKER_CONTROLLER_TOKEN": "x" * 20}) == TOKEN  # the file wins
    token_file.write_bytes(TOKEN.encode() + b"\xe9")
    with pytest.raises(ConfigError, match="ASCII only"):
        load_token(token_file, {})
    with pytest.raises(ConfigError, match="129 characters"):
        load_token(None, {"TRACKER_CONTROLLER_TOKEN": "a" * 129})
