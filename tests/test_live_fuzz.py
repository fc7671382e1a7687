"""Property and fuzz tests of the controller simulator (issue 14): random and mutated lines from the grammar, byte
noise, overlong lines, batches cut at random points and connections interleaved, against the real server over
loopback and against its core on a fake clock. No traceback, no crash, exactly one reply per command (counted by
an independent model of the framing), and what the simulator holds stays bounded."""

import re
import socket
import string
import time

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
import pytest

from tracker.live.controller import ControllerCore, Session
from tracker.live.protocol import format_setpoint
from tracker.live.sim import MAX_UNSENT_BYTES, ControllerSim

TOKEN = "fuzz-token-0123456789"
MS = 1_000_000
LINE_BYTES = 1024
TOKEN_CHARS = "[A-Za-z0-9._~+/=-]{16,128}"
REPLY = re.compile(r"OK( .*)?|ERR (SYNTAX|ORDER|FULL|LATE|LIMIT|STATE)( .*)?|STATUS [A-Z]+ .*|PONG [0-9]+")


# -- an independent model of the framing: how many replies a connection's bytes get ---------------------

def expected_replies(stream, token):
    """Return ``(replies, end)`` for the bytes one connection sends: the number of reply lines, and the offset
    just after the line at which the controller closes the connection (BYE, the third wrong token), or None.

    Written from the protocol's text, not from its code: a line ends at ``\\n``; one longer than 1024 bytes is one
    bad line; ``APPEND n`` (1 <= n <= 1 000 000) is one command whose next n lines are its batch, where a line that
    is exactly ``STOP`` ends the batch and is a command; every command has one reply.
    """
    replies, batch, failures, offset = 0, 0, 0, 0
    for line in stream.split(b"\n")[:-1]:
        offset += len(line) + 1
        overlong = len(line) + 1 > LINE_BYTES
        text = line[:-1] if line.endswith(b"\r") else line
        stop = not overlong and text == b"STOP"
        if batch:
            batch = 0 if stop else batch - 1
            replies += stop
            continue
        replies += 1
        if overlong or not all(0x20 <= byte <= 0x7E for byte in text):
            continue
        text = text.decode()
        append = re.fullmatch(r"APPEND ([0-9]{1,19})", text)
        if append and 1 <= int(append.group(1)) <= 1_000_000:
            batch = int(append.group(1))
            continue
        if text == "BYE":
            return replies, offset
        if token is not None and _wrong_token(text, token):
            failures += 1
            if failures == 3:
                return replies, offset
    return replies, None


def _wrong_token(text, token):
    auth = re.fullmatch(f"AUTH ({TOKEN_CHARS})", text)
    if auth:
        return auth.group(1) != token
    hello = re.fullmatch(f"HELLO ([A-Za-z0-9._-]{{1,64}}) ([0-9]{{1,19}}) ([0-9]{{1,19}}) token=({TOKEN_CHARS})", text)
    return bool(hello and hello.group(1) == "tracker" and int(hello.group(2)) == 1 and int(hello.group(3)) == 6
                and hello.group(4) != token)


def test_the_model_counts_as_the_protocol_says():
    stream = b"".join(line + b"\n" for line in [
        b"HELLO tracker 1 6", b"APPEND 2", b"x", b"STOP", b"y", b"APPEND 1", b"STOP\r", b"x" * 2000, b"\xff",
        b"APPEND 0", b"BYE", b"PING"])
    assert expected_replies(stream, None) == (10, len(stream) - 5)
    wrong = b"".join(f"AUTH {'w' * 16}\n".encode() for _ in range(4))
    assert expected_replies(wrong, TOKEN) == (3, 3 * 22) and expected_replies(wrong, None) == (4, None)


# -- lines: the grammar, mutated, and noise ----------------------------------------------------------------

def _setpoint(offset_ms, length_mm=1000.0):
    return format_setpoint(time.time_ns() + offset_ms * MS, [length_mm] * 6, [0.0] * 6)


commands = st.sampled_from(["HELLO tracker 1 6", f"HELLO tracker 1 6 token={TOKEN}", f"AUTH {TOKEN}",
                            "AUTH not-the-token-at-all", "HELLO tracker 1 6 token=not-the-token-at-all",
                            "HELLO tracker 2 6", "CLEAR", "STATUS", "STOP", "PING", "BYE", "APPEND 1000000",
                            "APPEND 0", "START 1"])
starts = st.integers(-100, 5000).map(lambda ms: f"START {time.time_ns() + ms * MS}")
setpoints = st.tuples(st.integers(-100, 60_000), st.sampled_from([1000.0, 549.0, 1400.0, 2000.0])).map(
    lambda args: _setpoint(*args))
batches = st.lists(setpoints, min_size=1, max_size=6).map(lambda lines: [f"APPEND {len(lines)}", *lines])
# a batch whose count is not its number of lines: the framing must still follow the count
odd_batches = st.tuples(st.integers(1, 8), st.lists(st.one_of(setpoints, commands), max_size=8)).map(
    lambda args: [f"APPEND {args[0]}", *args[1]])


@st.composite
def mutated(draw):
    line = draw(st.one_of(commands, starts, setpoints))
    position = draw(st.integers(0, len(line)))
    kind = draw(st.sampled_from(["insert", "delete", "replace", "space", "cr", "case"]))
    char = draw(st.sampled_from(string.printable))
    if kind == "insert":
        return line[:position] + char + line[position:]
    if kind == "delete":
        return line[:position] + line[position + 1:]
    if kind == "replace":
        return line[:position] + char + line[position + 1:]
    if kind == "space":
        return line.replace(" ", "  ", 1)
    if kind == "cr":
        return line + "\r"
    return line.swapcase()


items = st.one_of(
    commands.map(lambda line: [line]), starts.map(lambda line: [line]), batches, odd_batches,
    mutated().map(lambda line: [line]),
    st.binary(max_size=40).map(lambda noise: [noise]),
    st.integers(1000, 3000).map(lambda n: [b"x" * n]),
)


def _stream(parts):
    return b"".join((line if isinstance(line, bytes) else line.encode()) + b"\n" for part in parts for line in part)


connection_streams = st.lists(st.lists(items, max_size=8).map(_stream), min_size=1, max_size=3)


# -- the real server over loopback -------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sims():
    with ControllerSim("127.0.0.1", port=0, capacity=20, watchdog_ms=60_000) as open_sim, \
            ControllerSim("127.0.0.1", port=0, capacity=20, watchdog_ms=60_000, token=TOKEN) as locked_sim:
        yield {None: open_sim, TOKEN: locked_sim}


def _read_all(sock):
    data = b""
    while True:
        try:
            chunk = sock.recv(65536)
        except ConnectionResetError:
            break
        if not chunk:
            break
        data += chunk
    return data


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                 HealthCheck.too_slow])
@given(streams=connection_streams, token=st.sampled_from([None, TOKEN]), data=st.data())
def test_the_server_answers_every_command_once_whatever_it_is_sent(sims, streams, token, data):
    sim = sims[token]
    plans = []
    for stream in streams:
        count, end = expected_replies(stream, token)
        if end is None:  # still open at the end: a STOP (which ends any batch) and a BYE, two more replies
            stream, count = stream + b"STOP\nBYE\n", count + 2
        else:  # nothing after the line at which the controller closes it
            stream = stream[:end]
        cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=4), label="cuts"))
        pieces = [stream[a:b] for a, b in zip([0, *cuts], [*cuts, len(stream)]) if b > a]
        plans.append((socket.create_connection(sim.address, timeout=10), pieces, count))
    order = data.draw(st.permutations([i for i, (_, pieces, _) in enumerate(plans) for _ in pieces]), label="order")
    sent = [0] * len(plans)
    for i in order:  # the connections' pieces interleaved
        sock, pieces, _ = plans[i]
        sock.sendall(pieces[sent[i]])
        sent[i] += 1
    for sock, _, count in plans:
        lines = _read_all(sock).split(b"\n")
        sock.close()
        assert lines[-1] == b"" and len(lines) - 1 == count, (len(lines) - 1, count)
        assert all(REPLY.fullmatch(line.decode("ascii")) for line in lines[:-1])
    held = sim.resources()
    assert held["unsent_bytes"] <= MAX_UNSENT_BYTES and held["inbox_bytes"] <= 65536 + LINE_BYTES
    assert held["batch_lines"] <= 20 and held["connections"] <= 3
    assert sim._thread.is_alive()


def test_the_server_is_still_whole_after_the_fuzz(sims):
    for sim in sims.values():
        with socket.create_connection(sim.address, timeout=5) as sock:
            sock.sendall(f"HELLO tracker 1 6 token={TOKEN}\nSTOP\nCLEAR\nBYE\n".encode())
            replies = _read_all(sock).decode().splitlines()
        assert replies[0].startswith("OK tracker-sim 20 60000") and replies[1:] in (["OK", "OK", "OK"],
                                                                                  ["OK", OWNED_CLEAR, "OK"])
        assert sim._thread.is_alive()


OWNED_CLEAR = "ERR STATE another connection owns the controller"


# -- the core on a fake clock: many more examples, no sockets ------------------------------------------------

class Clock:
    def __init__(self):
        self.now_ns = time.time_ns()

    def __call__(self):
        return self.now_ns


@settings(max_examples=200, deadline=None)
@given(streams=st.lists(st.lists(items, max_size=10).map(_stream), min_size=1, max_size=3),
       token=st.sampled_from([None, TOKEN]), steps_ms=st.lists(st.integers(0, 300), min_size=1, max_size=50))
def test_the_core_answers_every_command_once_and_holds_no_more_than_the_capacity(streams, token, steps_ms):
    clock = Clock()
    core = ControllerCore(capacity=8, watchdog_ms=200, clock_ns=clock, token=token, history=64)
    sessions = [Session() for _ in streams]
    expected = []
    for i, stream in enumerate(streams):  # as over the wire: a STOP at the end answers an unfinished batch
        count, end = expected_replies(stream, token)
        streams[i], count = (stream + b"STOP\n", count + 1) if end is None else (stream[:end], count)
        expected.append((count, end is not None))
    lines = [[line + b"\n" for line in stream.split(b"\n")[:-1]] for stream in streams]
    counts = [0] * len(streams)
    turn = 0
    while any(lines):  # round robin, the clock moving between lines
        i = turn % len(lines)
        turn += 1
        if not lines[i]:
            continue
        raw = lines[i].pop(0)
        clock.now_ns += steps_ms[turn % len(steps_ms)] * MS
        counts[i] += len(core.replies(sessions[i], None if len(raw) > LINE_BYTES else raw))
        assert len(sessions[i].batch) <= core.capacity and len(core.commands) <= 64
        assert core.level() <= core.capacity
    assert [(count, session.closing) for count, session in zip(counts, sessions)] == expected
