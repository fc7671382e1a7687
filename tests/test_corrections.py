"""The camera link of ``tracker track --corrections`` over loopback: the grammar, the ORDER, STATE and stale rules,
the bounds; a camera that misbehaves is answered and dropped, and nothing it sends becomes a usable report."""

import socket
import time

from hypothesis import given, settings
from hypothesis import strategies as st
import pytest

from tracker.live.corrections import MAX_LINE_BYTES, CorrectionsServer, parse_line

NOW_NS = 1_797_000_000_000_000_000
TIMELINE = (1_797_212_468_000_000_000, NOW_NS, 4.0)


@pytest.fixture
def server():
    clock = {"now": NOW_NS}
    events = []
    s = CorrectionsServer("127.0.0.1", 0, TIMELINE, clock_ns=lambda: clock["now"], max_offset_age_s=0.5,
                          on_event=lambda level, text: events.append((level, text)))
    s.start()
    s.clock, s.events = clock, events
    yield s
    s.close()


class Camera:
    def __init__(self, server):
        self.sock = socket.create_connection(server.address[:2], timeout=5)
        self.buffer = b""

    def send(self, line):
        self.sock.sendall(line if isinstance(line, bytes) else line.encode() + b"\n")
        return self.reply()

    def reply(self):
        while b"\n" not in self.buffer:
            try:
                chunk = self.sock.recv(4096)
            except ConnectionResetError:  # closed with our lines unread
                return None
            if not chunk:
                return None  # closed
            self.buffer += chunk
        line, self.buffer = self.buffer.split(b"\n", 1)
        return line.decode()

    def close(self):
        self.sock.close()


def _taken(server, count, guard_s=5.0):
    deadline, got = time.monotonic() + guard_s, []
    while len(got) < count and time.monotonic() < deadline:
        server.wait(0.05)
        got += server.take()
    return got


def test_hello_gives_the_runs_timeline_and_offsets_become_reports(server):
    cam = Camera(server)
    assert cam.send("HELLO camera 1") == f"OK tracker 1 sky_ns={TIMELINE[0]} t0_ns={TIMELINE[1]} speed=4.0"
    assert cam.send(f"OFFSET {NOW_NS - 50_000_000} -123.5 0.25 10") == "OK"
    assert cam.send(f"NOSIGNAL {NOW_NS - 40_000_000}") == "OK"
    offset, nosignal = _taken(server, 2)
    assert (offset.time_ns, offset.use, offset.connection) == (NOW_NS - 50_000_000, "used", 1)
    assert (offset.dx_rad, offset.dy_rad, offset.sigma_rad) == pytest.approx((-123.5e-6, 0.25e-6, 10e-6), rel=1e-12)
    assert offset.received_ns == NOW_NS  # the controller's clock (as the loop estimates it) at arrival
    assert (nosignal.is_offset, nosignal.dx_rad, nosignal.use) == (False, None, "used")
    assert cam.send("BYE") == "OK" and cam.reply() is None  # closed after BYE


@pytest.mark.parametrize("line, reply", [
    ("OFFSET 1", "ERR SYNTAX malformed OFFSET"),
    ("OFFSET 12 1e3 0 10", "ERR SYNTAX malformed OFFSET"),
    ("OFFSET 12 +1 0 10", "ERR SYNTAX malformed OFFSET"),
    ("OFFSET 12 nan 0 10", "ERR SYNTAX malformed OFFSET"),
    ("OFFSET 12 1  0 10", "ERR SYNTAX malformed OFFSET"),
    ("OFFSET 12 1 0 0", "ERR SYNTAX sigma_urad must be > 0"),
    ("OFFSET 12 1 0 -1", "ERR SYNTAX sigma_urad must be > 0"),
    ("OFFSET 99999999999999999999 1 0 1", "ERR SYNTAX malformed OFFSET"),
    ("OFFSET 9223372036854775808 1 0 1", "ERR SYNTAX t_ns beyond 2**63 - 1"),
    ("offset 12 1 0 1", "ERR SYNTAX unknown command"),
    ("HELLO camera 2", "ERR SYNTAX this is tracker's corrections server"),
    ("NOSIGNAL", "ERR SYNTAX malformed NOSIGNAL"),
    ("OFFSET 12 1 0 1\x01", "ERR SYNTAX not printable ASCII"),
    ("X" * MAX_LINE_BYTES, "ERR SYNTAX line longer than 255 bytes"),
])
def test_garbage_is_answered_err_syntax_and_never_reported(server, line, reply):
    cam = Camera(server)
    assert cam.send("HELLO camera 1").startswith("OK tracker 1 ")
    assert cam.send(line).startswith(reply)
    assert cam.send(f"OFFSET {NOW_NS} 1 2 3") == "OK"  # the connection survives one bad line
    reports = _taken(server, 1)
    assert [(r.time_ns, r.dx_rad) for r in reports] == [(NOW_NS, 1e-6)]  # only the good line is a report
    assert server.counts["syntax"] == 1


def test_before_hello_out_of_order_and_a_second_camera(server):
    cam = Camera(server)
    assert cam.send(f"OFFSET {NOW_NS} 1 2 3").startswith("ERR STATE HELLO camera 1 first")
    assert cam.send("HELLO camera 1").startswith("OK")
    assert cam.send(f"OFFSET {NOW_NS - 10} 1 2 3") == "OK"
    assert cam.send(f"OFFSET {NOW_NS - 10} 4 5 6").startswith("ERR ORDER")  # not later than the previous
    assert cam.send(f"NOSIGNAL {NOW_NS - 20}").startswith("ERR ORDER")
    other = Camera(server)
    assert other.send("HELLO camera 1").startswith("ERR STATE another camera is connected")
    assert other.reply() is None  # and closed
    assert cam.send(f"OFFSET {NOW_NS - 5} 7 8 9") == "OK"  # the first camera goes on
    assert [r.dx_rad * 1e6 for r in _taken(server, 2)] == pytest.approx([1.0, 7.0])
    cam.close()  # ORDER holds across reconnections: a camera's time never goes back
    again = Camera(server)
    assert again.send("HELLO camera 1").startswith("OK")
    assert again.send(f"OFFSET {NOW_NS - 5} 1 1 1").startswith("ERR ORDER")
    assert (server.counts["order"], server.counts["state"], server.counts["refused"]) == (3, 1, 1)


def test_stale_and_future_offsets_are_answered_ok_but_not_used(server):
    cam = Camera(server)
    cam.send("HELLO camera 1")
    assert cam.send(f"OFFSET {NOW_NS - 600_000_000} 1 0 1") == "OK"  # 0.6 s old: beyond max_offset_age_s 0.5
    assert cam.send(f"OFFSET {NOW_NS + 5 * 10**9} 2 0 1") == "OK"  # 5 s ahead of the controller's clock
    assert cam.send(f"OFFSET {NOW_NS - 100_000_000} 3 0 1") == "OK"  # a future one does not block the next
    uses = [(r.dx_rad * 1e6, r.use) for r in _taken(server, 3)]
    assert uses == [(1.0, "stale"), (2.0, "future"), (3.0, "used")]
    assert (server.counts["stale"], server.counts["future"]) == (1, 1)


def test_a_flood_of_errors_drops_the_camera_and_the_server_goes_on(server):
    cam = Camera(server)
    cam.send("HELLO camera 1")
    cam.sock.sendall(b"JUNK\n" * 200)
    replies = []
    while (line := cam.reply()) is not None:
        replies.append(line)
    assert len(replies) < 200 and all(r.startswith("ERR SYNTAX") for r in replies)  # dropped, not answered
    assert server.counts["camera_drops"] == 1 and server.take() == []
    fresh = Camera(server)  # the next camera is served
    assert fresh.send("HELLO camera 1").startswith("OK tracker 1")
    assert fresh.send(f"OFFSET {NOW_NS} 1 0 1") == "OK"
    assert any("dropped" in text or "errors" in text for _, text in server.events)


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet=st.characters(min_codepoint=0x20, max_codepoint=0x7E), max_size=60))
def test_parse_line_accepts_only_the_grammar(text):
    import re

    angle = r" -?[0-9]{1,10}(\.[0-9]{1,10})?"
    grammar = re.compile(rf"HELLO camera 1|BYE|NOSIGNAL [0-9]{{1,19}}|OFFSET [0-9]{{1,19}}({angle}){{3}}")
    try:
        verb, fields = parse_line(text)
    except ValueError:
        assert not grammar.fullmatch(text) or (text.startswith("OFFSET") and float(text.split()[-1]) <= 0) \
            or int(text.split()[1]) > 2**63 - 1
        return
    assert grammar.fullmatch(text)
    assert verb == text.split(" ")[0]
