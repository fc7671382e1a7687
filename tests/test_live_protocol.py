"""The setpoint protocol's lines: format -> parse round trips, and garbage refused as SYNTAX."""

from pathlib import Path
import re
import string

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from tracker.exceptions import ConfigError, TrackerError
import tracker.live.protocol as protocol
from tracker.live.protocol import (
    COMMANDS,
    ERROR_CODES,
    LEGS,
    MAX_LINE_BYTES,
    MAX_TIME_NS,
    STATES,
    Command,
    ControllerError,
    HelloReply,
    ProtocolError,
    RejectedError,
    Setpoints,
    SetpointsError,
    Status,
    decode_line,
    format_address,
    format_auth,
    format_command,
    format_error,
    format_hello,
    format_hello_reply,
    format_level_reply,
    format_pong,
    format_setpoint,
    format_setpoint_lines,
    format_status,
    is_loopback,
    is_stop,
    is_token,
    parse_address,
    parse_command,
    parse_error,
    parse_hello_reply,
    parse_hello_reply_role,
    parse_level_reply,
    parse_ok,
    parse_pong,
    parse_setpoint,
    parse_setpoint_lines,
    parse_status,
    tokens_equal,
)

FAST = settings(max_examples=60, deadline=None)
FEW = settings(max_examples=25, deadline=None)
times = st.integers(0, MAX_TIME_NS)
values = st.floats(-1e9, 1e9, allow_nan=False, allow_infinity=False, exclude_min=True, exclude_max=True)
six = st.lists(values, min_size=LEGS, max_size=LEGS)
printable = st.text(alphabet=string.printable[:95], max_size=80)  # 0x20-0x7E and nothing else
fault_words = st.one_of(st.none(), st.from_regex(r"[A-Z][A-Z0-9_]{0,31}", fullmatch=True))
names = st.from_regex(r"[A-Za-z0-9._-]{1,64}", fullmatch=True)
counts = st.integers(0, MAX_TIME_NS)


def rounded(xs, decimals=4):
    return [float(f"{x:.{decimals}f}") for x in xs]


def test_error_tree():
    assert issubclass(ControllerError, TrackerError) and issubclass(ControllerError, ValueError)
    assert issubclass(ProtocolError, ControllerError) and issubclass(RejectedError, ControllerError)
    assert ProtocolError("x").code == "SYNTAX"
    assert RejectedError("FULL", "no room").code == "FULL"


# -- round trips -----------------------------------------------------------------------------------

@FAST
@given(times, six, six)
def test_setpoint_line_round_trip(time_ns, length_mm, velocity_mm_s):
    line = format_setpoint(time_ns, length_mm, velocity_mm_s)
    t, length, v = parse_setpoint(line)
    assert t == time_ns
    assert length.tolist() == rounded(length_mm) and v.tolist() == rounded(velocity_mm_s)
    assert format_setpoint(t, length, v) == line  # a fixed point after one rounding


@FEW
@given(st.lists(st.tuples(six, six), min_size=1, max_size=8), st.integers(0, 10**18), st.integers(1, 10**9))
def test_batch_formatting_is_the_line_formatting_vectorised(rows, t0, step):
    n = len(rows)
    sp = Setpoints(t0 + step * np.arange(n, dtype=np.int64), [r[0] for r in rows], [r[1] for r in rows])
    text = format_setpoint_lines(sp)
    assert text == "".join(format_setpoint(sp.time_ns[i], sp.length_mm[i], sp.velocity_mm_s[i]) + "\n"
                           for i in range(n))
    back = parse_setpoint_lines(text.splitlines())
    assert back.time_ns.tolist() == sp.time_ns.tolist()
    # the reference rounding is the correctly rounded decimal one (np.round is not, for large values)
    assert back.length_mm.tolist() == [rounded(r) for r in sp.length_mm]
    assert format_setpoint_lines(sp, 1, 3) == "".join(text.splitlines(keepends=True)[1:3])


@FAST
@given(st.sampled_from(STATES), times, counts, six, fault_words)
def test_status_round_trip(state, time_ns, level, length_mm, fault):
    status = Status(state, time_ns, level, length_mm, fault)
    back = parse_status(format_status(status))
    assert back == Status(state, time_ns, level, rounded(length_mm), fault)


@FAST
@given(names, st.integers(1, MAX_TIME_NS), st.integers(1, MAX_TIME_NS), counts, times)
def test_reply_round_trips(name, capacity, watchdog_ms, level, time_ns):
    assert parse_hello_reply(format_hello_reply(name, capacity, watchdog_ms)) == (name, capacity, watchdog_ms)
    assert parse_level_reply(format_level_reply(level)) == level
    assert parse_pong(format_pong(time_ns)) == time_ns
    parse_ok("OK")


@FAST
@given(st.sampled_from(ERROR_CODES), printable)
def test_error_reply_round_trip(code, text):
    line = format_error(code, text)
    assert parse_error(line) == (code, text)
    with pytest.raises(RejectedError) as info:
        parse_status(line)
    assert info.value.code == code and info.value.text == text


def test_error_text_cannot_break_the_line():
    assert format_error("LATE", "a\nb\té") == "ERR LATE a?b??"
    assert format_error("FULL") == "ERR FULL"
    with pytest.raises(ValueError):
        format_error("OOPS", "x")


@FAST
@given(st.sampled_from(COMMANDS), times, st.integers(1, 10**6))
def test_command_round_trip(verb, time_ns, n):
    args = {"HELLO": ("tracker", 1, 6), "APPEND": (n,), "START": (time_ns,)}.get(verb, ())
    assert parse_command(format_command(verb, *args)) == Command(verb, args)


def test_hello_line():
    assert format_hello() == "HELLO tracker 1 6"
    assert parse_command(format_hello()) == Command("HELLO", ("tracker", 1, 6))


# -- garbage ---------------------------------------------------------------------------------------

GOOD_SETPOINT = format_setpoint(1_700_000_000_000_000_000, [1000.5] * 6, [-1.25] * 6)
BAD_SETPOINTS = [
    "", " ", GOOD_SETPOINT + " ", " " + GOOD_SETPOINT, GOOD_SETPOINT.replace(" ", "  ", 1),
    GOOD_SETPOINT.rsplit(" ", 1)[0],  # 12 fields
    GOOD_SETPOINT + " 1.0",  # 14 fields
    GOOD_SETPOINT.replace("1000.5000", "1000,5000", 1), GOOD_SETPOINT.replace("1000.5000", "+1000.5", 1),
    GOOD_SETPOINT.replace("1000.5000", "1e3", 1), GOOD_SETPOINT.replace("1000.5000", "nan", 1),
    GOOD_SETPOINT.replace("1000.5000", "inf", 1), GOOD_SETPOINT.replace("1000.5000", "1000.", 1),
    GOOD_SETPOINT.replace("1000.5000", ".5", 1), GOOD_SETPOINT.replace("1000.5000", "12345678901.0", 1),
    "-1" + GOOD_SETPOINT[GOOD_SETPOINT.index(" "):],  # negative time
    "9223372036854775808" + GOOD_SETPOINT[GOOD_SETPOINT.index(" "):],  # 2**63
    "STATUS",
]


@pytest.mark.parametrize("line", BAD_SETPOINTS)
def test_malformed_setpoint_lines_are_syntax_errors(line):
    with pytest.raises(ProtocolError) as info:
        parse_setpoint(line)
    assert info.value.code == "SYNTAX"


BAD_COMMANDS = ["", "hello tracker 1 6", "HELLO tracker 1", "HELLO tracker 1 6 7", "HELLO  tracker 1 6",
                "HELLO tracker one 6", "CLEAR ", "CLEAR now", "APPEND", "APPEND 0", "APPEND -1", "APPEND 1000001",
                "APPEND 2.5", "START", "START -5", "START 1 2", "STATUS?", "PING PONG", "GO", "BYE\t"]


@pytest.mark.parametrize("line", BAD_COMMANDS)
def test_malformed_commands_are_syntax_errors(line):
    with pytest.raises(ProtocolError) as info:
        parse_command(line)
    assert info.value.code == "SYNTAX"


@FAST
@given(printable)
def test_garbage_is_syntax_everywhere(text):
    for parse in (parse_setpoint, parse_command, parse_status, parse_hello_reply, parse_level_reply, parse_pong,
                  parse_ok):
        try:
            parse(text)
        except RejectedError:
            assert text.startswith("ERR ")
        except ProtocolError as exc:
            assert exc.code == "SYNTAX"


@FEW
@given(st.sampled_from([format_status(Status("RUNNING", 5, 7, [1000.0] * 6)), "PONG 123", "OK name 1 2", "OK 3"]),
       st.integers(0, 40), st.sampled_from(["x", " ", "", "-", "."]))
def test_mutated_replies_are_refused(line, position, insert):
    position = min(position, len(line))
    mutated = line[:position] + insert + line[position + 1:]
    for parse in (parse_status, parse_pong, parse_hello_reply, parse_level_reply):
        try:  # a mutation may make another valid line (a digit dropped); anything else is SYNTAX
            parse(mutated)
        except ProtocolError as exc:
            assert exc.code == "SYNTAX"


def test_decode_line():
    assert decode_line(b"STATUS\r\n") == "STATUS"
    assert decode_line(b"STATUS\n") == "STATUS"
    assert decode_line(b"STATUS") == "STATUS"
    for raw in (b"ST\xc3\xa4TUS\n", b"STA\x00TUS\n", b"STATUS\r\r\n", b"A" * MAX_LINE_BYTES + b"\n"):
        with pytest.raises(ProtocolError) as info:
            decode_line(raw)
        assert info.value.code == "SYNTAX"


# -- setpoints and addresses -----------------------------------------------------------------------

def test_setpoints_are_checked_and_read_only():
    sp = Setpoints([1, 2, 3], np.full((3, 6), 1000.0), np.zeros((3, 6)))
    assert len(sp) == 3 and sp.time_ns.dtype == np.int64
    with pytest.raises(ValueError):
        sp.length_mm[0, 0] = 1.0
    assert sp.shifted(100).time_ns.tolist() == [100, 101, 102]
    bad = [([], np.zeros((0, 6)), np.zeros((0, 6))), ([1, 1], np.zeros((2, 6)), np.zeros((2, 6))),
           ([2, 1], np.zeros((2, 6)), np.zeros((2, 6))), ([1, 2], np.zeros((2, 5)), np.zeros((2, 6))),
           ([1], [[np.nan] * 6], np.zeros((1, 6))), ([1], np.zeros((1, 6)), [[1e10] * 6]),
           ([-1], np.zeros((1, 6)), np.zeros((1, 6)))]
    for args in bad:
        with pytest.raises(SetpointsError):
            Setpoints(*args)


def test_setpoint_lines_out_of_order():
    lines = [format_setpoint(t, [1000] * 6, [0] * 6) for t in (5, 9, 9)]
    with pytest.raises(ProtocolError) as info:
        parse_setpoint_lines(lines)
    assert info.value.code == "ORDER" and "line 3" in str(info.value)


def test_addresses():
    assert parse_address("127.0.0.1:5151") == ("127.0.0.1", 5151)
    assert parse_address("controller.local") == ("controller.local", 5151)
    assert parse_address("[::1]:9") == ("::1", 9)
    assert format_address("::1", 9) == "[::1]:9" and format_address("h", 1) == "h:1"
    for text in ("", "a:b", "a:99999", "a b:1", "[::1", "h:1:2"):
        with pytest.raises(ConfigError):
            parse_address(text)


def test_the_readme_holds_the_contract_of_the_docstring():
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    start = readme.index("## The tracker setpoint protocol, version 1")
    section = readme[start:readme.index("### What the client does", start)]
    doc = protocol.__doc__
    titles = re.findall(r"^(\S[^\n]*)\n-{3,}$", doc, flags=re.M)
    assert titles[:-1] == re.findall(r"^### (.+)$", section, flags=re.M)  # "Errors raised here" is the code's
    literals = {" ".join(text.replace("\\\\", "\\").split())
                for text in re.findall(r"``([^`]+)``", doc[:doc.index("Errors raised")])}
    flat = " ".join(section.split())
    missing = sorted(text for text in literals if f"`{text}`" not in flat)
    assert not missing, missing


# -- issue 14: tokens, observers, STOP lines ---------------------------------------------------------

tokens = st.from_regex(r"[A-Za-z0-9._~+/=-]{16,128}", fullmatch=True)


@FAST
@given(tokens)
def test_token_commands_round_trip(token):
    assert parse_command(format_hello(token)) == Command("HELLO", ("tracker", 1, 6, token))
    assert parse_command(format_auth(token)) == Command("AUTH", (token,))
    assert is_token(token) and tokens_equal(token, token) and not tokens_equal(token, token[:-1] + "!")


@FAST
@given(tokens, st.sampled_from(["HELLO tracker 1 6 token={}", "HELLO tracker 1 6 token={} x", "AUTH {}",
                                "AUTH {} {}", "HELLO tracker x 6 token={}", "HELLO  tracker 1 6 token={}",
                                "AUTH {}!", "HELLO tracker 1 6 token={}!", "HELLO tracker 1 6 tokens={}"]))
def test_no_message_shows_a_token(token, template):  # a bare token: only the controller knows it (test_live_owner)
    line = template.format(token, token)
    for parse in (parse_command, parse_setpoint, parse_status, parse_hello_reply):
        try:
            parse(line)
        except ControllerError as exc:
            assert token not in str(exc) and token[:16] not in str(exc), (line, str(exc))


def test_malformed_tokens_are_syntax_errors_without_the_token():
    for line in ("AUTH", "AUTH short", "AUTH " + "x" * 129, "AUTH a-valid-looking-token extra",
                 "AUTH tok\u00e9n-token-token", "HELLO tracker 1 6 token=", "HELLO tracker 1 6 token=short",
                 "HELLO tracker 1 6 tokens=abcdefghijklmnop", "HELLO tracker 1 6 token=abcdefghijklmnop extra"):
        with pytest.raises(ProtocolError) as info:
            parse_command(line)
        assert info.value.code == "SYNTAX" and "abcdefghijklmnop" not in str(info.value)
    with pytest.raises(ValueError):
        format_hello("short")
    with pytest.raises(ValueError):
        format_auth("has a space in it!")


def test_hello_replies_of_owner_and_observer():
    assert format_hello_reply("ctl", 10, 500, observer=True) == "OK ctl 10 500 observer"
    assert parse_hello_reply_role("OK ctl 10 500") == HelloReply("ctl", 10, 500, False)
    assert parse_hello_reply_role("OK ctl 10 500 observer") == HelloReply("ctl", 10, 500, True)
    with pytest.raises(RejectedError) as info:  # an observer cannot drive it: refused, as its commands would be
        parse_hello_reply("OK ctl 10 500 observer")
    assert info.value.code == "STATE" and "another connection owns the controller" in str(info.value)
    for bad in ("OK ctl 10 500 observers", "OK ctl 10 500  observer", "OK ctl 10 500 owner"):
        with pytest.raises(ProtocolError):
            parse_hello_reply_role(bad)


def test_stop_lines_and_loopback_addresses():
    assert [is_stop(raw) for raw in (b"STOP\n", b"STOP\r\n", b"STOP", b"STOP \n", b"stop\n", b" STOP\n",
                                     b"STOP\r\r\n", None)] == [True, True, True, False, False, False, False, False]
    assert [is_loopback(ip) for ip in ("127.0.0.1", "127.255.0.9", "::1", "::ffff:127.0.0.1", "0.0.0.0", "::",
                                       "10.0.0.1", "fe80::1%eth0", "::ffff:10.0.0.1")] == [
        True, True, True, True, False, False, False, False, False]
