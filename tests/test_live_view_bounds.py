"""What the live view bounds (issue 14, item 6), against real ``websockets`` clients on loopback: the viewer cap,
a viewer that does not read, the ``Origin`` allow-list, client frames (size and nesting), idle connections."""

import contextlib
import json
import logging
import socket
import struct
import threading

from hypothesis import given, settings
from hypothesis import strategies as st
import pytest
from test_track import sim_for, synthetic_recording
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

from tracker.exceptions import TrackerError
from tracker.live.view import MAX_CLIENT_MESSAGE_BYTES, MAX_JSON_DEPTH, LiveView, OriginPolicy, json_depth, parse_origin
from tracker.live.view.connections import HANDSHAKE_SLOTS
from tracker.live.view.viewer import DROPPED, QUEUED, STALLED, QueueBound, Viewer

from helpers import run

TIMEOUT = 5.0
PROTOCOL = ["foxglove.sdk.v1"]


def open_client(view, origin=None, **options):
    return connect(view.url, subprotocols=PROTOCOL, origin=origin, open_timeout=TIMEOUT, close_timeout=1, **options)


def handshake(ws):
    info, advertise = json.loads(ws.recv(timeout=TIMEOUT)), json.loads(ws.recv(timeout=TIMEOUT))
    assert info["op"] == "serverInfo" and advertise["op"] == "advertise"
    return {c["topic"]: c["id"] for c in advertise["channels"]}


def subscribe(ws, channel_id, subscription_id=1):
    ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": subscription_id, "channelId": channel_id}]}))


def barrier(ws):
    """Wait until the server has handled what was sent before (it answers an unknown op with a status)."""
    ws.send(json.dumps({"op": "tracker.test.barrier"}))
    while "tracker.test.barrier" not in json.loads(ws.recv(timeout=TIMEOUT)).get("message", ""):
        pass


def frame(ws):
    """``(subscription id, log time)`` of the next Message Data frame (status messages skipped)."""
    message = ws.recv(timeout=TIMEOUT)
    while isinstance(message, str):
        message = ws.recv(timeout=TIMEOUT)
    return struct.unpack_from("<BIQ", message)[1:]


def closed(ws):
    """The close code and reason the server sent, reading everything before it."""
    with pytest.raises(ConnectionClosed) as ended:
        while True:
            ws.recv(timeout=TIMEOUT)
    return ended.value.rcvd.code, ended.value.rcvd.reason


def wait_for(predicate):
    done = threading.Event()
    for _ in range(int(TIMEOUT / 0.01)):
        if predicate():
            return True
        done.wait(0.01)
    return predicate()


@pytest.fixture
def notes():
    return []


@pytest.fixture
def view(notes):
    with LiveView(port=0, name="bounds", max_viewers=2, notify=notes.append) as v:
        v.legs = v.add_channel("/hexapod/legs", "tracker.HexapodLegs", "{}")
        yield v


# -- the viewer cap --------------------------------------------------------------------------------

def test_the_viewer_past_the_cap_gets_503_and_the_others_go_on(view, notes):
    with open_client(view) as a, open_client(view) as b:
        for ws in (a, b):
            subscribe(ws, handshake(ws)["/hexapod/legs"])
            barrier(ws)
        with pytest.raises(InvalidStatus) as refused:
            open_client(view)
        assert refused.value.response.status_code == 503
        assert b"at most 2" in refused.value.response.body
        assert view.refused == {"full": 1} and view.client_count == 2
        assert len(notes) == 1 and "refused a viewer from 127.0.0.1: 2 viewers connected" in notes[0]
        view.publish(view.legs, 7, b"{}")
        assert frame(a) == (1, 7) and frame(b) == (1, 7)
    assert wait_for(lambda: view.client_count == 0)
    with open_client(view) as c:  # a place freed is a place again
        handshake(c)


def test_a_viewer_that_never_subscribes_gives_its_place_to_a_new_one(view, monkeypatch):
    """Viewers that connect and never subscribe held every place: a new viewer got 503 for as long as they
    stayed. Past IDLE_VIEWER_S such a viewer is closed (1013, try again) to make room; one that subscribed
    keeps its place."""
    import time

    from tracker.live.view import connections

    monkeypatch.setattr(connections, "IDLE_VIEWER_S", 0.2)
    with open_client(view) as watching, open_client(view) as idle:
        subscribe(watching, handshake(watching)["/hexapod/legs"])
        barrier(watching)
        handshake(idle)
        time.sleep(0.3)
        with open_client(view) as newcomer:
            handshake(newcomer)
            code, reason = closed(idle)
            assert code == 1013 and "subscribed to nothing" in reason
            assert view.client_count == 2 and view.refused == {}
            view.publish(view.legs, 7, b"{}")
            assert frame(watching) == (1, 7)


def test_idle_tcp_connections_past_the_handshake_slots_are_closed_at_once(view):
    host, port = view.address
    idle = [socket.create_connection((host, port), timeout=TIMEOUT) for _ in range(view.max_viewers + HANDSHAKE_SLOTS)]
    try:
        assert wait_for(lambda: len(view._connections) == len(idle))
        with socket.create_connection((host, port), timeout=TIMEOUT) as extra:
            assert extra.recv(1) == b""  # closed by the server, not left to its 10 s handshake timeout
        assert view.refused == {"handshakes": 1}
    finally:
        for sock in idle:
            sock.close()
    assert wait_for(lambda: len(view._connections) == 0)
    with open_client(view) as ws:
        handshake(ws)


# -- a viewer that does not read -------------------------------------------------------------------

@contextlib.contextmanager
def stalled_client(view, channel_id):
    """A viewer that subscribes and then reads nothing: a 4 KiB receive buffer, one message queued at most."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect(view.address)
    with connect(view.url, sock=sock, subprotocols=PROTOCOL, max_queue=1, open_timeout=TIMEOUT,
                 close_timeout=1) as ws:
        handshake(ws)
        subscribe(ws, channel_id)
        yield ws


def test_a_viewer_that_does_not_read_is_dropped_with_memory_bounded_and_the_others_go_on(notes):
    bound = QueueBound(messages=16, bytes=256 * 1024, stall_s=0.0)
    payload = b"x" * 16384
    with LiveView(port=0, queue_size=bound.messages, queue_bytes=bound.bytes, stall_s=bound.stall_s, max_viewers=5,
                  notify=notes.append) as view:
        legs = view.add_channel("/hexapod/legs", "tracker.HexapodLegs", "{}")
        with contextlib.ExitStack() as stack, open_client(view) as reader:
            stalled = [stack.enter_context(stalled_client(view, legs)) for _ in range(4)]
            subscribe(reader, handshake(reader)["/hexapod/legs"], 9)
            barrier(reader)
            peak_bytes, published = 0, 0
            while view.client_count > 1:  # in step with the reader: it takes each frame before the next is sent
                assert published < 2000, "the viewers that do not read were never dropped"
                view.publish(legs, published, payload)
                assert frame(reader) == (9, published)
                peak_bytes = max(peak_bytes, view.queued_bytes)
                published += 1
            assert view.disconnected == {"stalled": 4} and view.client_count == 1
            assert peak_bytes <= 4 * (bound.bytes + len(payload) + 13)  # never more than the bound per viewer
            assert view.queued_bytes <= len(payload) + 13  # what is left: the reader's next frame at most
            view.publish(legs, published, payload)  # the reader goes on
            assert frame(reader) == (9, published)
            for ws in stalled:  # once it reads again: what was in flight, then the close and why
                code, reason = closed(ws)
                assert code == 1008 and reason.startswith("not reading:"), (code, reason)
    assert notes[0].startswith("live view: viewer 127.0.0.1:") and "disconnected: not reading" in notes[0]


def test_close_does_not_wait_for_a_viewer_that_does_not_read():
    with LiveView(port=0, stall_s=3600.0) as view:  # never dropped for stalling: close() must end it
        legs = view.add_channel("/hexapod/legs", "tracker.HexapodLegs", "{}")
        stack = contextlib.ExitStack()
        ws = stack.enter_context(stalled_client(view, legs))
        assert wait_for(lambda: view.has_subscribers(legs))
        (viewer,) = view._clients  # its kernel send buffer made small: the server's writes block at once
        viewer.ws.transport.get_extra_info("socket").setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
        for i in range(100):
            view.publish(legs, i, b"x" * 65536)
        assert wait_for(lambda: viewer.ws.transport.get_write_buffer_size() > 2 ** 15)  # over its high-water mark
        view.close()
        assert not view._thread.is_alive()  # before: the close frame waited forever behind the data
        ws.close_socket()
        stack.close()


# -- the Origin allow-list ------------------------------------------------------------------------

@pytest.mark.parametrize("origin", [None, "file://", "http://localhost:5173", "http://127.0.0.1:8080",
                                    "http://[::1]:8080", "https://localhost", "HTTP://LOCALHOST:3000"])
def test_desktop_apps_and_loopback_pages_are_allowed(view, origin):
    with open_client(view, origin=origin) as ws:
        assert "/hexapod/legs" in handshake(ws)
    assert view.refused == {}


@pytest.mark.parametrize("origin", ["https://evil.example", "null", "http://localhost.evil.example",
                                    "http://127.0.0.1.evil.example:80", "https://app.foxglove.dev",
                                    "http://user@localhost", "file://host", "http://localhost:8080/path"])
def test_other_pages_are_refused_with_403_and_a_line_on_stderr(view, notes, origin):
    with pytest.raises(InvalidStatus) as refused:
        open_client(view, origin=origin)
    assert refused.value.response.status_code == 403
    assert view.refused == {"origin": 1} and view.client_count == 0
    assert len(notes) == 1 and "refused a connection from 127.0.0.1: Origin" in notes[0]
    assert repr(origin) in notes[0] and "\x1b" not in notes[0] and "--foxglove-origin" in notes[0]


def raw_handshake(view, origin):
    """The HTTP status line of a handshake whose Origin header is ``origin`` (bytes, sent as they are)."""
    with socket.create_connection(view.address, timeout=TIMEOUT) as sock:
        sock.sendall(b"GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                     b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
                     b"Sec-WebSocket-Protocol: foxglove.sdk.v1\r\nOrigin: " + origin + b"\r\n\r\n")
        return sock.makefile("rb").readline()


def test_an_origin_with_control_characters_never_reaches_the_terminal(view, notes, caplog):
    with caplog.at_level(logging.INFO):
        refused = raw_handshake(view, b"http://lo\x1b]0;pwned\x07calhost")
    assert refused == b"" or refused.split()[1] in (b"400", b"403")  # websockets' parser refuses the header
    assert raw_handshake(view, b"http://localhost:1").split()[1] == b"101"
    texts = notes + [r.getMessage() for r in caplog.records]
    assert not any("\x1b" in t or "\x07" in t for t in texts) and view.client_count <= 1


def test_foxglove_origin_adds_one():
    with LiveView(port=0, origins=["https://app.foxglove.dev", "http://viewer.lab:*"]) as view:
        for origin in ("https://app.foxglove.dev", "https://app.foxglove.dev:443", "http://viewer.lab:9000"):
            with open_client(view, origin=origin) as ws:
                handshake(ws)
        with pytest.raises(InvalidStatus) as refused:
            open_client(view, origin="http://app.foxglove.dev")  # another scheme is another origin
        assert refused.value.response.status_code == 403


def test_refusals_are_told_once_then_at_the_10th_and_100th(view, notes):
    for _ in range(12):
        with pytest.raises(InvalidStatus):
            open_client(view, origin="https://evil.example")
    assert view.refused == {"origin": 12}
    assert len(notes) == 2 and notes[1].endswith("(10 times so far)")


@pytest.mark.parametrize("text, expected", [
    ("https://app.foxglove.dev", "https://app.foxglove.dev"), ("https://App.Foxglove.DEV/", "https://app.foxglove.dev"),
    ("https://app.foxglove.dev:443", "https://app.foxglove.dev"), ("http://host:8080", "http://host:8080"),
    ("http://host:*", "http://host:*"), ("http://[fe80::1]:80", "http://[fe80::1]"), ("null", "null"),
    ("file://", "file://"),
])
def test_parse_origin(text, expected):
    assert parse_origin(text) == expected


@pytest.mark.parametrize("text", ["app.foxglove.dev", "https://", "https://app.foxglove.dev/view", "https://a b",
                                  "https://host:99999", "https://host:8x", "*", "", "https://h\x1b[31m", 5])
def test_parse_origin_rejects_in_one_line(text):
    with pytest.raises(TrackerError) as error:
        parse_origin(text)
    message = str(error.value)
    assert message.startswith("--foxglove-origin") and "\n" not in message and "\x1b" not in message


def test_the_origin_policy_alone():
    policy = OriginPolicy()
    assert policy.allows(None) and policy.allows("file://") and policy.allows("http://127.0.0.1")
    assert not policy.allows("null") and not policy.allows("https://app.foxglove.dev")
    assert OriginPolicy(["null"]).allows("null")


# -- client frames: size and nesting ---------------------------------------------------------------

def test_a_frame_of_100000_brackets_is_closed_as_too_big_not_a_recursion_error(view, caplog):
    with caplog.at_level(logging.ERROR), open_client(view) as ws, open_client(view) as other:
        handshake(ws)
        handshake(other)
        ws.send("[" * 100_000)
        assert closed(ws)[0] == 1009  # message too big: the frame-size limit holds
        barrier(other)  # the other viewer is served
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR]  # before: "connection handler failed"


@pytest.mark.parametrize("depth", [MAX_JSON_DEPTH + 1, 3000, 30_000])
def test_deeply_nested_json_in_a_subscribe_closes_that_viewer_with_a_reason(view, caplog, depth):
    nested = "[" * (depth - 1) + "]" * (depth - 1)
    with caplog.at_level(logging.ERROR), open_client(view) as ws, open_client(view) as other:
        handshake(ws)
        subscribe(other, handshake(other)["/hexapod/legs"])
        barrier(other)
        ws.send('{"op": "subscribe", "subscriptions": ' + nested + "}")
        code, reason = closed(ws)
        assert code == 1008 and reason == f"JSON nested {depth} deep, more than {MAX_JSON_DEPTH}"
        assert wait_for(lambda: view.disconnected == {"violation": 1})
        view.publish(view.legs, 3, b"{}")
        assert frame(other) == (1, 3)
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR]


def test_nesting_up_to_the_bound_is_an_ordinary_invalid_message(view):
    nested = "[" * (MAX_JSON_DEPTH - 1) + "]" * (MAX_JSON_DEPTH - 1)
    with open_client(view) as ws:
        handshake(ws)
        ws.send('{"op": "subscribe", "subscriptions": ' + nested + "}")
        reply = json.loads(ws.recv(timeout=TIMEOUT))
        assert reply["op"] == "status" and reply["level"] == 2 and reply["message"].startswith("Invalid message")
        barrier(ws)


def test_a_message_over_the_size_limit_is_closed_1009(view):
    with open_client(view) as ws:
        handshake(ws)
        ws.send(json.dumps({"op": "subscribe", "pad": "x" * MAX_CLIENT_MESSAGE_BYTES}))
        assert closed(ws)[0] == 1009


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.text(alphabet='[]{}"\\ab\n,:'),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(alphabet='[]{}"\\a'), inner, max_size=4),
    max_leaves=40)


def reference_depth(value):
    if isinstance(value, list):
        return 1 + max(map(reference_depth, value), default=0)
    if isinstance(value, dict):
        return 1 + max(map(reference_depth, value.values()), default=0)
    return 0


@settings(max_examples=100, deadline=None)
@given(json_values, st.booleans())
def test_json_depth_is_the_nesting_of_the_value(value, indent):
    assert json_depth(json.dumps(value, indent=1 if indent else None)) == reference_depth(value)


@settings(max_examples=200, deadline=None)
@given(st.text(alphabet='[]{}"\\a', max_size=200))
def test_json_depth_bounds_what_the_parser_accepts(text):
    try:
        value = json.loads(text)
    except (ValueError, RecursionError):
        return
    assert json_depth(text) >= reference_depth(value)


# -- the queue of one viewer, alone ----------------------------------------------------------------

class _Socket:
    subprotocol, remote_address = "foxglove.sdk.v1", ("127.0.0.1", 5)


def test_the_queue_drops_its_oldest_past_the_bound_and_a_viewer_taking_nothing_stalls():
    viewer = Viewer(_Socket(), QueueBound(messages=4, bytes=10_000, stall_s=2.0), now=0.0)
    viewer.subscriptions[1] = 7
    outcomes = [viewer.push_frame(7, 1, i, b"p" * 100, now=0.5) for i in range(8)]
    assert outcomes == [QUEUED] * 4 + [DROPPED] * 4
    taken = iter(lambda: viewer.next_message(now=1.0), None)
    assert [struct.unpack_from("<BIQ", m)[2] for m in taken] == [4, 5, 6, 7]
    assert viewer.queued_bytes == 0 and viewer.dropped == 4
    for i in range(8):  # nothing taken from 1.0 on: 4 dropped, but not yet 2 s
        assert viewer.push_frame(7, 1, i, b"p", now=1.0 + 0.1 * i) in (QUEUED, DROPPED)
    assert viewer.push_frame(7, 1, 8, b"p", now=3.1) == STALLED


def test_the_byte_bound_counts_headers_and_one_big_message_always_fits():
    viewer = Viewer(_Socket(), QueueBound(messages=100, bytes=1000, stall_s=0.0), now=0.0)
    viewer.subscriptions[1] = 7
    assert viewer.push_control("x" * 5000)  # one bigger than the bound (an Advertise of many schemas)
    assert not viewer.push_control("y")
    assert viewer.next_message() == "x" * 5000
    for i in range(20):
        viewer.push_frame(7, 1, i, b"p" * 87, now=0.0)  # 100 bytes with the 13-byte header
    assert viewer.queued_bytes == 1000 and len(viewer.data) == 10


def test_a_frame_of_an_ended_subscription_is_skipped_and_is_not_progress():
    viewer = Viewer(_Socket(), QueueBound(messages=2, bytes=10_000, stall_s=0.0), now=0.0)
    viewer.subscriptions[1] = 7
    viewer.push_frame(7, 1, 0, b"a", now=0.0)
    del viewer.subscriptions[1]
    assert viewer.next_message(now=5.0) is None and viewer.last_taken == 0.0


def test_bound_arguments_are_checked():
    for bad in (dict(messages=0), dict(bytes=0), dict(stall_s=-1.0), dict(stall_s=float("nan"))):
        with pytest.raises(ValueError):
            QueueBound(**bad)
    with pytest.raises(ValueError):
        LiveView(port=0, max_viewers=0)


def test_listening_beyond_this_computer_is_said_once(notes):
    with LiveView("0.0.0.0", 0, notify=notes.append) as view:
        assert view.client_count == 0
    assert len(notes) == 1 and "accepts connections from other computers" in notes[0]


# -- tracker track --foxglove-origin, end to end ---------------------------------------------------

def test_track_foxglove_origin_allows_that_page_and_refuses_others_with_a_line(capsys, tmp_path):
    import tracker

    recording = synthetic_recording(tmp_path / "clean.mcap", 1_900_000_000 * 10**9, n=60)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    seen = {}

    def viewers():
        for _ in range(500):  # until the live view listens
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                threading.Event().wait(0.01)
        for origin in ("https://evil.example", "https://app.foxglove.dev", None):
            try:
                with connect(f"ws://127.0.0.1:{port}", subprotocols=PROTOCOL, origin=origin, open_timeout=TIMEOUT):
                    seen[origin] = 101
            except InvalidStatus as refused:
                seen[origin] = refused.response.status_code

    thread = threading.Thread(target=viewers, daemon=True)
    thread.start()
    with sim_for(tracker.read_trajectory(recording)) as sim:
        host, sim_port = sim.address
        code, _, err = run(capsys, "track", "--replay", str(recording), "--controller", f"{host}:{sim_port}",
                           "--rehearse", "2", "--foxglove", f"127.0.0.1:{port}",  # 0.5: the viewers' three
                           # handshakes in this process made the first setpoint late at a load of 3
                           "--foxglove-origin", "https://app.foxglove.dev", "--out", str(tmp_path / "run.mcap"))
    thread.join(TIMEOUT)
    assert code == 0, err
    assert seen == {"https://evil.example": 403, "https://app.foxglove.dev": 101, None: 101}
    refusals = [line for line in err.splitlines() if "refused" in line]
    assert refusals == ["tracker: warning: live view: refused a connection from 127.0.0.1: Origin "
                        "'https://evil.example' is not allowed (--foxglove-origin ORIGIN allows one)"]


@pytest.mark.parametrize("options, words", [
    (["--foxglove-origin", "https://app.foxglove.dev"], "--foxglove-origin: applies to the live view"),
    (["--foxglove", "0", "--foxglove-origin", "app.foxglove.dev"], "--foxglove-origin 'app.foxglove.dev'"),
    (["--foxglove", "0", "--foxglove-origin", "https://x/\x1b[2J"], "\\x1b[2J"),
])
def test_track_foxglove_origin_bad_values_are_one_line(capsys, tmp_path, options, words):
    out = tmp_path / "never.mcap"
    code, _, err = run(capsys, "track", "--controller", "127.0.0.1:1", "--rehearse", *options, "--out", str(out))
    assert code == 2 and len(err.splitlines()) == 1 and words in err and "\x1b" not in err
    assert not out.exists()


# -- random and mutated client frames --------------------------------------------------------------

class _Errors(logging.Handler):
    def __init__(self):
        super().__init__(logging.ERROR)
        self.records = []

    def emit(self, record):
        self.records.append(record)


@pytest.fixture(scope="module")
def fuzzed_view():
    with LiveView(port=0, name="fuzz", max_viewers=2) as v:
        v.legs = v.add_channel("/hexapod/legs", "tracker.HexapodLegs", "{}")
        yield v


def _mutations():
    ops = st.sampled_from(["subscribe", "unsubscribe", "advertise", "getParameters", "fetchAsset", "", "x" * 300])
    values = st.recursive(st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats() | st.text(max_size=20),
                          lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner,
                                                                                       max_size=5), max_leaves=30)
    message = st.fixed_dictionaries({"op": ops}, optional={"subscriptions": values, "subscriptionIds": values,
                                                           "channelIds": values})
    text = message.map(lambda m: json.dumps(m, allow_nan=True))
    cut = st.tuples(text, st.integers(0, 200)).map(lambda t: t[0][:t[1]])
    deep = st.integers(1, 5000).map(lambda n: '{"op": "subscribe", "subscriptions": ' + "[" * n + "]" * n + "}")
    return text | cut | deep | st.text(max_size=300) | st.binary(max_size=300)


@settings(max_examples=80, deadline=None)
@given(st.lists(_mutations(), min_size=1, max_size=4))
def test_random_and_mutated_client_frames_never_break_the_server(fuzzed_view, frames):
    errors = _Errors()
    logging.getLogger().addHandler(errors)
    try:
        with open_client(fuzzed_view) as ws:
            handshake(ws)
            try:
                for item in frames:
                    ws.send(item)
                barrier(ws)  # still open: every frame got its reply
            except ConnectionClosed as ended:
                assert ended.rcvd is not None and ended.rcvd.code in (1008, 1009), ended
        assert wait_for(lambda: fuzzed_view.client_count == 0)
    finally:
        logging.getLogger().removeHandler(errors)
    assert not errors.records, [r.getMessage() for r in errors.records]
