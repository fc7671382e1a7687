"""The re-check before motion (tracker.plan.recheck) and the trajectory digest (tracker.record.digest): the cubic the
controller executes checked in closed form, poses from lengths alone, mechanical never waived, tampered recordings
refused by ``tracker track`` (against ``tracker controller-sim`` on loopback) and reported by ``tracker export``."""

import contextlib
import io
import json
from pathlib import Path
import re
import socket
import subprocess
import sys

from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import Writer
import numpy as np
import pytest

from tracker.cli.config import load_config
from tracker.hexapod.attitude import rotation_matrix
from tracker.hexapod.geometry import PlatformGeometry
from tracker.hexapod.joints import joint_state
from tracker.hexapod.kinematics import leg_lengths_m, poses_along
from tracker.hexapod.limits import Violation, leg_flags
from tracker.linalg import hermite
from tracker.live.sim import ControllerSim
from tracker.plan.recheck import recheck_setpoints, segment_extremes
from tracker.record.digest import DIGEST_KEY, LENGTH_DECIMALS, VELOCITY_DECIMALS

from helpers import run

ROOT = Path(__file__).resolve().parents[1]
SHORT_PASS = str(Path(__file__).parent / "data" / "track-short-pass.toml")  # the designed platform, a 40 deg mask
PLAN = ["--config", SHORT_PASS, "--start", "2026-12-14T00:00:00Z", "--rate", "10"]
HEXAPOD = load_config(SHORT_PASS).hexapod
FUTURE_NS = 1_900_000_000 * 10**9  # 2030: a synthetic recording's first sample
FAST_SIM = dict(speed_max_mm_s=1e4, acceleration_max_mm_s2=1e6, lag_s=0.02)


def quiet_main(*argv):
    """Run the command line in-process, its output discarded; return the exit status."""
    from tracker.cli.main import main

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        with pytest.raises(SystemExit) as info:
            main(list(argv))
    return info.value.code


def error_lines(err):
    return [line for line in err.splitlines() if line.startswith("tracker: error:")]


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    """``tracker plan`` of the short pass on the designed platform at 10 Hz: within every limit."""
    path = tmp_path_factory.mktemp("plan") / "pass.mcap"
    assert quiet_main("plan", *PLAN, "--out", str(path)) == 0
    return path


@pytest.fixture(scope="module")
def planned(plan_file):
    import tracker

    return tracker.read_trajectory(plan_file)


def rewrite(source, target, legs=None, metadata=None):
    """Copy an MCAP file record by record with mcap's reader and writer; ``legs(index, message) -> message`` edits
    the decoded /hexapod/legs messages (written back with json.dumps), ``metadata(name, record) -> record`` the
    metadata records. Everything else is copied as it was."""
    with open(source, "rb") as f, open(target, "wb") as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        writer = Writer(out)
        writer.start(reader.get_header().profile, "a tamperer")
        schemas = {sid: writer.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()}
        channels = {cid: writer.register_channel(c.topic, c.message_encoding, schemas.get(c.schema_id, 0),
                                                 dict(c.metadata)) for cid, c in summary.channels.items()}
        for record in reader.iter_metadata():
            writer.add_metadata(record.name, metadata(record.name, dict(record.metadata)) if metadata
                                else dict(record.metadata))
        for attachment in reader.iter_attachments():
            writer.add_attachment(attachment.create_time, attachment.log_time, attachment.name,
                                  attachment.media_type, attachment.data)
        index = 0
        for _, channel, message in reader.iter_messages(log_time_order=True):
            data = message.data
            if channel.topic == "/hexapod/legs":
                if legs is not None:
                    data = json.dumps(legs(index, json.loads(data))).encode()
                index += 1
            writer.add_message(channels[channel.id], message.log_time, data, message.publish_time)
        writer.finish()
    return target


def nod(t_s, beta0_rad, amplitude_rad, alpha0_rad=0.3, alpha_rate_rad_s=0.2, geometry=HEXAPOD.geometry):
    """Lengths (mm), alpha and beta of a slow nod of the platform about its home position: alpha a ramp, beta on a
    sine of 0.5 rad/s."""
    alpha, beta = alpha0_rad + alpha_rate_rad_s * t_s, beta0_rad + amplitude_rad * np.sin(0.5 * t_s)
    return leg_lengths_m(np.broadcast_to(geometry.home_position_m, (len(t_s), 3)),
                         rotation_matrix(alpha, beta, "tilt"), geometry) * 1e3, alpha, beta


def nod_recording(path, beta0_rad, amplitude_rad, n=80, rate_hz=10.0, velocity_edit=None, **alpha):
    """A recording another tool could have written (plain JSON, no metadata): the lengths of a nod, every flag
    clean and the angles channel at (0, 0), so that only the lengths say the pose. ``velocity_edit(v)`` edits
    the (n, 6) velocity column (mm/s) before it is written."""
    t_s = np.arange(n) / rate_hz
    step = 1e-4
    length = nod(t_s, beta0_rad, amplitude_rad, **alpha)[0]
    ahead = nod(t_s + step, beta0_rad, amplitude_rad, **alpha)[0]
    behind = nod(t_s - step, beta0_rad, amplitude_rad, **alpha)[0]
    velocity = (ahead - behind) / (2 * step)
    if velocity_edit is not None:
        velocity = velocity_edit(velocity)
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        legs = writer.register_channel("/hexapod/legs", "json", writer.register_schema("tracker.HexapodLegs",
                                                                                      "jsonschema", b"{}"))
        angles = writer.register_channel("/platform/angles", "json", writer.register_schema("tracker.PlatformAngles",
                                                                                           "jsonschema", b"{}"))
        for i in range(n):
            ns = FUTURE_NS + round(i * 1e9 / rate_hz)
            message = {"t_s": t_s[i], "length_mm": np.round(length[i], 4).tolist(),
                       "velocity_mm_s": np.round(velocity[i], 4).tolist(), "acceleration_mm_s2": [0.0] * 6,
                       "envelope_worst_mm": [0.1] * 6, "envelope_rss_mm": [0.05] * 6, "lower_mm": [0.0] * 6,
                       "upper_mm": [0.0] * 6, "within_limits": [True] * 6, "flags": [0] * 6, "pose_flags": 0,
                       "jacobian_condition": 10.0, "pointing_error_mrad": 0.1}
            writer.add_message(legs, ns, json.dumps(message).encode(), ns)
            writer.add_message(angles, ns, json.dumps({"alpha_rad": 0.0, "beta_rad": 0.0, "yaw_rad": 0.0,
                                                       "convention": "tilt"}).encode(), ns)
        writer.finish()
    return path


def with_limits(tmp_path, name, **limits):
    """The short pass's configuration with some ``[limits]`` changed."""
    path = tmp_path / f"{name}.toml"
    path.write_text(Path(SHORT_PASS).read_text() + "\n[limits]\n" + "".join(f"{k} = {v}\n" for k, v in limits.items()))
    return path


# -- the cubic the controller executes -------------------------------------------------------------

finite = dict(allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None)
@given(st.floats(-1.0, 1.0, **finite), st.floats(-1.0, 1.0, **finite), st.floats(-20.0, 20.0, **finite),
       st.floats(-20.0, 20.0, **finite), st.floats(1e-3, 1.0, **finite))
def test_closed_form_extremes_of_a_cubic_segment_match_dense_sampling(p0, p1, v0, v1, h):
    """Position, speed and acceleration extremes against dense samples of the cubic Hermite in its basis form
    (positions by tracker.linalg.hermite, rates by the basis functions' derivatives) at 20,001 points: never
    beyond them, and within the sampling's own quadratic error of them."""
    s = np.linspace(0.0, 1.0, 20_001)
    knots = np.array([0.0, h])
    p = hermite(knots, np.array([p0, p1]), np.array([v0, v1]), s * h)
    v = (6 * s**2 - 6 * s) * (p0 - p1) / h + (3 * s**2 - 4 * s + 1) * v0 + (3 * s**2 - 2 * s) * v1
    a = (12 * s - 6) * (p0 - p1) / h**2 + ((6 * s - 4) * v0 + (6 * s - 2) * v1) / h
    x = {k: float(np.asarray(value).ravel()[0]) for k, value in segment_extremes(p0, p1, v0, v1, h).items()}
    ds = s[1] - s[0]
    scale = abs(p0) + abs(p1) + h * (abs(v0) + abs(v1))
    slack = np.abs(np.diff(p, 2)).max() / 8 + 1e-12 * scale  # a sample misses an extremum by |p''| ds^2 / 8 at most
    assert x["low"] <= p.min() + 1e-12 * scale and p.min() - x["low"] <= slack
    assert x["high"] >= p.max() - 1e-12 * scale and x["high"] - p.max() <= slack
    v_slack = np.abs(np.diff(v, 2)).max() / 8 + 1e-12 * scale / h
    assert abs(v).max() <= x["speed"] + 1e-12 * scale / h and x["speed"] - abs(v).max() <= v_slack
    assert x["acceleration"] == pytest.approx(abs(a).max(), rel=1e-9, abs=1e-9 * scale / h**2)  # linear: at an end
    assert x["mean_acceleration"] == pytest.approx((v1 - v0) / h, rel=1e-12, abs=1e-12)
    assert ds == 5e-5
    # where they are reached gives them back
    at = hermite(knots, np.array([p0, p1]), np.array([v0, v1]), np.array([x["s_low"], x["s_high"]]) * h)
    assert at[0] == pytest.approx(x["low"], abs=1e-12) and at[1] == pytest.approx(x["high"], abs=1e-12)


def test_an_overshoot_between_samples_is_a_stroke_violation_the_samples_do_not_show():
    """Both samples at 1399.9 mm of a 1400 mm stroke, velocities +-60 mm/s: the cubic peaks near 1401.4 mm."""
    time_ns = np.array([0, 100_000_000, 200_000_000])
    length = np.array([[1399.9] * 6, [1399.9] * 6, [1399.0] * 6]) * 1e-3
    velocity = np.array([[60.0] * 6, [-60.0] * 6, [-5.0] * 6]) * 1e-3
    samples = leg_flags(length, velocity, np.zeros_like(length), HEXAPOD.limits)  # the plan's check: samples only
    assert not (samples & int(Violation.STROKE)).any()
    x = segment_extremes(length[0, 0], length[1, 0], velocity[0, 0], velocity[1, 0], 0.1)
    assert float(x["high"]) == pytest.approx(1.3999 + 0.1 * 0.06 / 4, abs=1e-12)  # the peak of this cubic: h v / 4
    check = recheck_setpoints(time_ns, length, velocity, HEXAPOD)
    assert (check.leg_flags[0] & int(Violation.STROKE)).all() and not (check.leg_flags[1] & int(Violation.STROKE)).any()
    assert "STROKE legs 1,2,3,4,5,6 at 1970-01-01T00:00:00.050Z (setpoint 0): length 1401.40 mm between setpoints 0 " \
           "and 1, outside the stroke [550, 1400] mm" in check.first


def test_the_wire_resolution_is_allowed_but_a_real_excess_is_not():
    """1 kHz setpoints of a constant acceleration just under the limit, lengths rounded to 0.1 um as the protocol
    sends them: the rounding's +-600 mm/s^2 in the cubic is not a violation; 5 % over the limit on average is."""
    t_s = np.arange(2001) / 1000.0
    limit = HEXAPOD.limits.acceleration_max_m_s2
    for factor, refused in ((0.98, False), (1.05, True)):
        a = factor * limit
        length = np.round((0.9 + 0.5 * a * t_s**2) * 1e7) / 1e7
        velocity = np.round(a * t_s * 1e7) / 1e7
        lengths, velocities = np.repeat(length[:, None], 6, 1), np.repeat(velocity[:, None], 6, 1)
        x = segment_extremes(lengths[:-1], lengths[1:], velocities[:-1], velocities[1:], 1e-3)
        assert x["acceleration"].max() > 1.5 * limit  # the cubic through rounded lengths
        flags = recheck_setpoints(np.rint(t_s * 1e9).astype(np.int64), lengths, velocities, HEXAPOD).leg_flags
        assert bool((flags & int(Violation.ACCELERATION)).any()) is refused, factor


# -- poses from lengths ----------------------------------------------------------------------------

def test_forward_kinematics_along_a_trajectory_returns_the_poses_that_made_the_lengths():
    t_s = np.linspace(0.0, 60.0, 3001)
    length_mm, alpha, beta = nod(t_s, 0.35, 0.3)  # tilts 3 to 37 deg
    solution, home_mode = poses_along(length_mm * 1e-3, HEXAPOD.geometry)
    q = rotation_matrix(alpha, beta, "tilt")
    assert solution.converged.all() and home_mode.all()
    # to the Newton tolerance on the lengths (1 nm) times the conditioning
    assert np.abs(solution.position_m - HEXAPOD.geometry.home_position_m).max() < 1e-8
    assert np.abs(solution.rotation - q).max() < 1e-8
    for rows in (slice(0, 1), slice(1000, 1007)):  # N = 1 and N = 7 alone: the same poses
        alone, _ = poses_along(length_mm[rows] * 1e-3, HEXAPOD.geometry)
        assert np.abs(alone.rotation - solution.rotation[rows]).max() < 1e-8


def test_the_paper_platform_through_its_singular_ring_is_refused_where_it_gets_there():
    """The paper's platform in the tilt convention is near-singular on a ring at beta ~ 16 deg: up to it the poses
    are recovered, and the first refused setpoint is on the way into it (near-singular), not before."""
    geometry = PlatformGeometry()
    t_s = np.linspace(0.0, 1.0, 2001)
    alpha, beta = 1.0 + 2.0 * t_s, 0.35 * t_s  # up to 20 deg
    q = rotation_matrix(alpha, beta, "tilt")
    length = leg_lengths_m(np.broadcast_to(geometry.home_position_m, (len(t_s), 3)), q, geometry)
    from tracker.hexapod.platform import Hexapod

    hexapod = Hexapod(geometry=geometry)
    check = recheck_setpoints(np.rint(t_s * 1e11).astype(np.int64), length, np.gradient(length, t_s * 100, axis=0),
                              hexapod)
    singular = (check.pose_flags & int(Violation.SINGULAR | Violation.KINEMATICS)) != 0
    first = int(np.flatnonzero(singular)[0])
    from tracker.hexapod.kinematics import condition_number, jacobian

    truth = condition_number(jacobian(np.broadcast_to(geometry.home_position_m, (first + 1, 3)), q[:first + 1],
                                      geometry))
    assert truth[first] > hexapod.limits.condition_max and (truth[:first - 5] < hexapod.limits.condition_max).all()
    before = check.pose_index[:first]
    assert np.abs(check.tilt_rad[before] - beta[:first]).max() < 1e-6  # 1 nm of length times a condition up to 100


def test_a_joint_cone_violation_is_found_from_the_lengths_alone(tmp_path, capsys):
    """A recording whose flags are clean and whose angles say (0, 0): its lengths tilt the platform to 40-44 deg,
    where the designed platform's joints leave their 60 deg cone. --force waives the tilt, not the joints."""
    steady = dict(alpha0_rad=0.0, alpha_rate_rad_s=0.003)  # azimuths where the 40-44 deg tilt keeps the stroke
    path = nod_recording(tmp_path / "cone.mcap", np.radians(42.0), np.radians(2.0), **steady)
    import tracker

    recording = tracker.read_trajectory(path)
    assert recording.within_limits.all() and not recording.beta_rad.any()
    check = recheck_setpoints(recording.time_ns, recording.length_mm * 1e-3, recording.velocity_mm_s * 1e-3, HEXAPOD,
                              forced=True)
    _, alpha, beta = nod(recording.t_s, np.radians(42.0), np.radians(2.0), **steady)
    truth = joint_state(np.broadcast_to(HEXAPOD.geometry.home_position_m, (len(beta), 3)),
                        rotation_matrix(alpha, beta, "tilt"), HEXAPOD.geometry.base_joints_m(),
                        HEXAPOD.geometry.platform_joints_m(), HEXAPOD.geometry.home_position_m)
    limit = HEXAPOD.limits.platform_joint_max_rad
    clear = np.abs(truth.platform_angle_rad - limit) > 1e-6  # away from the limit, where rounding cannot decide
    found = (check.leg_flags & int(Violation.PLATFORM_JOINT)) != 0
    assert ((truth.platform_angle_rad > limit) == found)[clear].all() and found.any() and not found.all()
    assert np.abs(check.joints.platform_angle_rad[check.pose_index] - truth.platform_angle_rad).max() < 1e-6
    assert check.count == int(found.any(axis=1).sum())  # forced: the tilt (beyond 40 deg) does not count
    code, _, err = run(capsys, "track", "--replay", str(path), "--config", SHORT_PASS, "--controller", "127.0.0.1:1",
                       "--rehearse", "--force", "--out", str(tmp_path / "never.mcap"))
    assert code == 2 and len(error_lines(err)) == 1, err
    assert re.search(r"refuses \d+ of 80 setpoints \(\d+ mechanical; the first: PLATFORM_JOINT leg", err), err
    assert "the recording's own flags say 0" in err and not (tmp_path / "never.mcap").exists()


# -- soft and mechanical ---------------------------------------------------------------------------

def test_force_waives_the_tilt_but_not_the_stroke(tmp_path, capsys):
    """A nod to 41-43 deg on a platform whose joints bend 80 deg: only the tilt limit (40 deg) is broken, a soft
    one: refused without --force, streamed with it. The same nod with one leg 300 mm longer at one sample: refused
    with --force too."""
    loose = with_limits(tmp_path, "loose", platform_joint_max_deg=80.0)
    tilted = nod_recording(tmp_path / "tilted.mcap", np.radians(42.0), np.radians(1.0), n=40, alpha0_rad=0.0,
                           alpha_rate_rad_s=0.003)
    out = tmp_path / "run.mcap"
    code, _, err = run(capsys, "track", "--replay", str(tilted), "--config", str(loose), "--controller",
                       "127.0.0.1:1", "--rehearse", "--out", str(out))
    assert code == 2 and "refuses 40 of 40 setpoints (0 mechanical; the first: TILT pose at 2030-03-17T17:46:40.000Z "\
        "(setpoint 0): tilt" in err and "(--force waives the soft limits: tilt, pointing, Sun)" in err, err
    import tracker

    recording = tracker.read_trajectory(tilted)
    with ControllerSim("127.0.0.1", port=0, initial_length_mm=recording.length_mm[0], **FAST_SIM) as sim:
        host, port = sim.address
        code, _, err = run(capsys, "track", "--replay", str(tilted), "--config", str(loose), "--controller",
                           f"{host}:{port}", "--rehearse", "0.3", "--speed", "10", "--force", "--out", str(out))
        accepted = sim.accepted()
    assert code == 0 and len(accepted) == 40, err
    assert "--force: streaming 40 of 40 setpoints that violate a soft limit (TILT pose" in err
    written = tracker.read_trajectory(out)
    record = {k: v for k, v in written.metadata["track"].items()}
    assert json.loads(record["recheck"])["soft"] == 40 and json.loads(record["setpoints_violating_limits"]) == 40
    assert record["plan_trajectory_sha256"] == recording.digests()[1]  # what was streamed, in plan time
    recorded, computed = written.digests()
    assert recorded == computed  # the run's own /hexapod/legs, on its timeline

    stretched = rewrite(tilted, tmp_path / "stretched.mcap",
                        legs=lambda i, m: dict(m, length_mm=[v + 300.0 * (i == 20 and k == 2)
                                                             for k, v in enumerate(m["length_mm"])]))
    code, _, err = run(capsys, "track", "--replay", str(stretched), "--config", str(loose), "--controller",
                       "127.0.0.1:1", "--rehearse", "--force", "--out", str(tmp_path / "never.mcap"))
    assert code == 2 and len(error_lines(err)) == 1, err
    assert "refuses 2 of 40 setpoints (2 mechanical; the first: STROKE leg 3 at" in err
    unit = recheck_setpoints(recording.time_ns, recording.length_mm * 1e-3, recording.velocity_mm_s * 1e-3,
                             load_config(loose).hexapod, forced=True)
    assert unit.count == 0 and unit.soft.all()


def test_a_velocity_column_tampered_so_the_cubic_overshoots_the_stroke_is_refused(tmp_path, capsys):
    """The nod on a stroke that ends 0.3 mm above its longest leg; one velocity raised by 40 mm/s (under the 100 mm/s
    limit): every sample is within the stroke and the speed, the cubic between two of them is not."""
    t_s = np.arange(80) / 10.0
    lengths = nod(t_s, 0.3, 0.1)[0]
    k, leg = np.unravel_index(int(np.argmax(lengths)), lengths.shape)
    # the velocity's step also makes the cubic accelerate: the limit is raised so that the stroke is what is seen
    edge = with_limits(tmp_path, "edge", stroke_max_mm=round(float(lengths.max()) + 0.3, 4),
                       acceleration_max_mm_s2=5000.0)

    def edit(velocity):
        velocity = velocity.copy()
        velocity[k, leg] += 40.0
        return velocity

    path = nod_recording(tmp_path / "overshoot.mcap", 0.3, 0.1, velocity_edit=edit)
    import tracker

    recording = tracker.read_trajectory(path)
    hexapod = load_config(edge).hexapod
    samples = leg_flags(recording.length_mm * 1e-3, recording.velocity_mm_s * 1e-3, np.zeros((80, 6)), hexapod.limits)
    assert not (samples & int(Violation.STROKE | Violation.SPEED)).any() and recording.within_limits.all()
    code, _, err = run(capsys, "track", "--replay", str(path), "--config", str(edge), "--controller", "127.0.0.1:1",
                       "--rehearse", "--out", str(tmp_path / "never.mcap"))
    assert code == 2 and len(error_lines(err)) == 1, err
    assert re.search(rf"the first: STROKE leg {leg + 1} at \S+ \(setpoint {k}\): length [\d.]+ mm between setpoints "
                     rf"{k} and {k + 1}, outside the stroke", err), err


# -- the digest ------------------------------------------------------------------------------------

def test_the_digest_decimals_are_those_of_the_legs_layout():
    from tracker.record.messages import LEGS

    decimals = {f.name: f.decimals for f in LEGS.fields}
    assert (decimals["length_mm"], decimals["velocity_mm_s"]) == (LENGTH_DECIMALS, VELOCITY_DECIMALS)


def test_the_same_plan_written_twice_has_the_same_digest_whatever_the_writer(plan_file, planned, tmp_path):
    again = tmp_path / "again.mcap"
    plain = tmp_path / "plain.mcap"
    assert quiet_main("plan", *PLAN, "--out", str(again)) == 0
    assert quiet_main("plan", *PLAN, "--plain-writer", "--out", str(plain)) == 0
    import tracker
    from tracker.record.read import read_trajectory

    recorded, computed = planned.digests()
    assert recorded == computed and len(recorded) == 64
    assert tracker.read_trajectory(again).digests() == (recorded, recorded)
    assert read_trajectory(plain, fast=False).digests() == (recorded, recorded)  # mcap's writer, json.dumps rows
    # an independent route: the scaled integers from mcap's own reader and json
    rows = []
    with open(plan_file, "rb") as f:
        for _, _, message in make_reader(f).iter_messages(topics=["/hexapod/legs"], log_time_order=True):
            m = json.loads(message.data)
            rows.append([message.log_time] + [round(v * 10**4) for v in m["length_mm"] + m["velocity_mm_s"]])
    import hashlib

    from tracker.record.digest import PREFIX

    assert hashlib.sha256(PREFIX + np.array(rows, dtype="<i8").tobytes()).hexdigest() == recorded
    # another encoding of the same numbers (json.dumps instead of the fixed layout): the same digest
    reencoded = rewrite(plan_file, tmp_path / "reencoded.mcap", legs=lambda i, m: m)
    assert reencoded.read_bytes() != plan_file.read_bytes()
    assert tracker.read_trajectory(reencoded).digests() == (recorded, recorded)


def test_one_digit_changed_is_a_digest_mismatch_refused_without_force(plan_file, planned, tmp_path, capsys):
    k = len(planned.time_ns) // 2

    def one_digit(i, m):  # the last decimal of leg 4's velocity: 0.1 um/s
        if i == k:
            m["velocity_mm_s"][3] = round(m["velocity_mm_s"][3] + 1e-4, 4)
        return m

    edited = rewrite(plan_file, tmp_path / "edited.mcap", legs=one_digit)
    import tracker

    recorded, computed = tracker.read_trajectory(edited).digests()
    assert recorded == planned.digests()[0] and computed != recorded
    base = ["track", "--replay", str(edited), "--config", SHORT_PASS, "--controller", "127.0.0.1:1", "--rehearse",
            "--reply-timeout-s", "0.3", "--out", str(tmp_path / "out.mcap")]
    code, _, err = run(capsys, *base)
    assert code == 2 and len(error_lines(err)) == 1 and not (tmp_path / "out.mcap").exists(), err
    assert f"{edited}: the trajectory is not what the plan wrote: its /hexapod/legs hash to {computed[:16]}..., the " \
           f"recording says {recorded[:16]}... (a damaged or edited file); tracker track does not stream it " \
           "(--force does, if it passes the re-check before motion)" in err
    code, _, err = run(capsys, *base, "--force")  # past the digest (the re-check passes: 0.1 um/s), to no controller
    assert "--force: " in err and "not what the plan wrote" in err and "re-check" not in err
    assert code == 2 and "127.0.0.1:1" in error_lines(err)[0], err


# -- the case, end to end against tracker controller-sim -----------------------------------

@pytest.fixture
def controller_sim(planned):
    """``tracker controller-sim`` in a subprocess on an ephemeral loopback port: yields ``HOST:PORT``."""
    lengths = ",".join(f"{v:.4f}" for v in planned.length_mm[0])
    process = subprocess.Popen([sys.executable, "-m", "tracker", "controller-sim", "--listen", "127.0.0.1:0",
                                "--initial-length-mm", lengths, "--lag-s", "0.02"],
                               cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = process.stderr.readline()
        port = int(re.search(r"listening on 127\.0\.0\.1:(\d+)", first).group(1))
        yield f"127.0.0.1:{port}"
    finally:
        process.terminate()
        process.wait(10)


def controller_state(address):
    """The controller's STATUS words (state, level) asked over a connection of our own."""
    host, port = address.rsplit(":", 1)
    with socket.create_connection((host, int(port)), timeout=5) as sock:
        reader = sock.makefile("r")
        sock.sendall(b"HELLO tracker 1 6\n")
        reader.readline()
        sock.sendall(b"STATUS\n")
        words = reader.readline().split()
        sock.sendall(b"BYE\n")
    return words[1], int(words[3])


def test_a_recording_with_one_leg_raised_300_mm_and_its_flags_left_true_is_refused(plan_file, planned, tmp_path,
                                                                                   capsys, controller_sim):
    """The issue's case: one sample of leg 3 raised by 300 mm, within_limits left true. Without --force the digest
    refuses it; with --force (or when a forger rewrote the digest too) the re-check does, naming the first
    violation, its time and leg, and the count. Nothing reaches the controller; export reports it."""
    k = len(planned.time_ns) // 2

    def raised(i, m):
        if i == k:
            m["length_mm"][2] = round(m["length_mm"][2] + 300.0, 4)
        return m

    tampered = rewrite(plan_file, tmp_path / "tampered.mcap", legs=raised)
    import tracker

    recording = tracker.read_trajectory(tampered)
    assert recording.within_limits.all() and recording.length_mm[k, 2] - planned.length_mm[k, 2] == pytest.approx(300)
    forged_digest = recording.digests()[1]
    forged = rewrite(tampered, tmp_path / "forged.mcap",
                     metadata=lambda name, r: dict(r, **{DIGEST_KEY: forged_digest}) if name == "tracker" else r)
    out = tmp_path / "run.mcap"
    n = len(planned.time_ns)
    at = tracker.read_trajectory(plan_file).time_ns[k - 1]
    from tracker.timeutil import iso_ns

    refusal = f"the re-check before motion refuses 2 of {n} setpoints (2 mechanical; the first: SPEED leg 3 at "
    for path, options, words in ((tampered, [], "the trajectory is not what the plan wrote"),
                                 (tampered, ["--force"], refusal), (forged, [], refusal)):
        code, stdout, err = run(capsys, "track", "--replay", str(path), "--config", SHORT_PASS, "--controller",
                                controller_sim, "--rehearse", *options, "--out", str(out))
        assert code == 2 and len(error_lines(err)) == 1 and words in err, (path, options, err)
        assert stdout == "" and not out.exists() and "Traceback" not in err
        if words is refusal:
            assert f"(setpoint {k - 1}): speed " in err and "also ACCELERATION" in err
            assert iso_ns(at, 3)[:17] in err  # the segment into the raised sample: its time (to the minute here)
            assert "the recording's own flags say 0" in err
        assert controller_state(controller_sim) == ("IDLE", 0)  # nothing was sent
    code, stdout, err = run(capsys, "export", str(tampered), "--csv", str(tmp_path / "x.csv"), "--json")
    assert code == 0, err
    document = json.loads(stdout)
    assert document["setpoints_violating_limits"] == 0  # the recorded flags
    report = document["recheck"]
    assert (report["refused"], report["mechanical"], report["hidden_by_recorded_flags"]) == (2, 2, 2)
    assert report["platform"] == "the platform it was planned for" and report["first"].startswith("SPEED leg 3")
    assert document["digest"] == {"recorded": planned.digests()[0], "computed": forged_digest, "matches": False}
    assert f"the re-check (the platform it was planned for) finds 2 of {n} setpoints violating a limit (2 mechanical" \
           in err and "2 violations the flags do not show (a file edited after planning" in err
    assert "the trajectory is not what the plan wrote" in err
    code, stdout, err = run(capsys, "export", str(tampered), "--csv", str(tmp_path / "y.csv"))
    assert code == 0 and stdout == f"{n} setpoints written to {tmp_path / 'y.csv'}\n"  # warnings on stderr only
    assert len([line for line in err.splitlines() if line.startswith("tracker: warning:")]) == 3
    code, stdout, err = run(capsys, "export", str(plan_file), "--csv", str(tmp_path / "clean.csv"), "--json")
    clean = json.loads(stdout)
    assert code == 0 and clean["recheck"]["refused"] == 0 and clean["recheck"]["disagree"] == 0
    assert clean["digest"]["matches"] is True and "warning" not in err


@pytest.mark.parametrize("platform", ["[" * 100_000 + "]" * 100_000,
                                      '{"base_radius_m": 1e308, "platform_radius_m": -1}'])
def test_export_of_a_forged_platform_record_rechecks_against_the_shipped_one(plan_file, tmp_path, capsys, platform):
    """A forged ``inputs.platform`` made ``export --csv`` end in an AttributeError traceback after the CSV was
    written (recorded_hexapod built a Hexapod without geometry): now it is re-checked against the shipped
    configuration's platform, with a note, and the CSV is whole."""
    forged = rewrite(plan_file, tmp_path / "forged.mcap",
                     metadata=lambda name, record: dict(record, platform=platform) if name == "inputs" else record)
    out = tmp_path / "x.csv"
    status = quiet_main("export", str(forged), "--csv", str(out), "--json")
    assert status == 0 and out.exists() and len(out.read_text().splitlines()) > 100


def test_export_never_writes_over_a_file_its_config_names(plan_file, tmp_path, capsys):
    """``export --config C`` wrote its CSV/PVT/poses over C's finals_file or tle_file (exit 0): they are inputs."""
    tle = tmp_path / "s.tle"
    tle.write_text((ROOT / "data" / "cubesat-350km.tle").read_text())
    config = tmp_path / "c.toml"
    config.write_text(f'[orbit]\ntle_file = "{tle}"\n')
    before = tle.read_bytes()
    from tracker.cli.main import main

    for option in ("--csv", "--pvt", "--poses"):
        with pytest.raises(SystemExit) as info:
            main(["export", str(plan_file), "--config", str(config), option, str(tle)])
        err = capsys.readouterr().err
        assert info.value.code == 2 and len(error_lines(err)) == 1 and "orbit.tle_file" in err, err
        assert tle.read_bytes() == before
