"""The simulated camera over loopback: the real controller simulator (an observer's STATUS) and a corrections
server of the test's own (tests/camera_server.py) that checks the grammar of every line the camera sends.

The expected offsets are computed here independently of the camera's route: from the pose the legs were
set to (not the forward kinematics of the lengths the controller reports), the mount's rows, and the true
satellite by the exact line of sight (Skyfield at every instant, not the camera's interpolated windows)."""

import datetime as dt
import socket
import threading
import time

import numpy as np
import pytest

from tests.camera_server import CorrectionsServer
from tests.helpers import observation, sample_element_set
from tracker.hexapod.attitude import Convention, angles_from_direction, rotation_matrix
from tracker.hexapod.kinematics import leg_lengths_m
from tracker.live.camera import CameraLinks, StartError, run_camera
from tracker.live.sim import ControllerSim
from tracker.plan.camera import Camera
from tracker.sky.orbit import Observation, sample_line_of_sight
from tracker.sky.pointing import refract_direction
from tracker.sky.truth import BiasedTarget, TrueSky
from tracker.timeutil import utc_ns

UTC = dt.timezone.utc
CULMINATION_NS = utc_ns(dt.datetime(2026, 12, 14, 1, 42, 1, tzinfo=UTC))  # the shipped sample's first pass
BIAS_S, CROSS_M = 0.5, 300.0


@pytest.fixture(scope="module")
def config():
    from tracker.cli.config import load_config

    return load_config(None)


@pytest.fixture(scope="module")
def truth(config):
    predicted = observation(sample_element_set(), config.station)
    return Observation(BiasedTarget(predicted.target, BIAS_S, CROSS_M), predicted.station, predicted.earth,
                       predicted.ephemeris)


def _exact_receive(truth, sky_ns):
    """The true received direction at instants ``sky_ns``: Skyfield at each, refracted (the shipped config)."""
    origin = int(sky_ns[0]) // 10**9
    exact = sample_line_of_sight(truth, origin, (np.asarray(sky_ns) - origin * 10**9) / 1e9)
    return refract_direction(exact.receive_enu, truth.station.refraction_weather())


def _pose_towards(config, direction_enu, offset_rad):
    """``(Q, lengths_mm)`` of the tilt pose that sees ``direction_enu`` at ``offset_rad`` (2,) in its own frame:
    the boresight moved against the error in the pose's frame until the error is below 1e-12 rad."""
    base = config.station.base_from_enu()
    boresight = direction_enu @ base.T
    for _ in range(20):
        alpha, beta = angles_from_direction(boresight[None])
        q = rotation_matrix(alpha, beta, Convention.TILT)[0]
        error = np.asarray(offset_rad) - _expected_offsets(config, q, direction_enu[None])[0]
        if np.max(np.abs(error)) < 1e-12:
            break
        boresight = boresight - np.tan(error[0]) * q[:, 0] - np.tan(error[1]) * q[:, 1]
        boresight /= np.linalg.norm(boresight)
    geometry = config.geometry
    lengths = leg_lengths_m(np.asarray(geometry.home_position_m)[None], q[None], geometry)[0] * 1e3
    return q, lengths


def _expected_offsets(config, q, directions):
    """``(N, 2)``: atan2(s.x, s.z), atan2(s.y, s.z) with x, y, z the columns of Q taken to ENU by the mount's rows."""
    axes = config.station.base_from_enu().T @ q  # columns: the platform axes in ENU
    x, y, z = (directions @ axes[:, k] for k in range(3))
    return np.stack([np.arctan2(x, z), np.arctan2(y, z)], 1)


class _Rig:
    """A controller simulator holding a pose, owned by a connection of the test, and a corrections server."""

    def __init__(self, lengths_mm, timeline, **server):
        self.sim = ControllerSim("127.0.0.1", port=0, initial_length_mm=[round(v, 4) for v in lengths_mm],
                                 watchdog_ms=60_000)
        self.sim.start()
        self.owner = socket.create_connection(self.sim.address)
        self.owner.sendall(b"HELLO tracker 1 6\n")
        assert self.owner.recv(100).startswith(b"OK tracker-sim")
        self.server = CorrectionsServer(timeline, **server)

    def links(self, **options):
        values = dict(reply_timeout_s=2.0, connect_s=5.0, reconnect_s=0.5, duration_s=1.0)
        values.update(options)
        return CameraLinks(self.sim.address, ("127.0.0.1", self.server.port), **values)

    def close(self):
        self.server.close()
        self.owner.close()
        self.sim.close()


def _run(rig, truth, config, camera, **options):
    sky = TrueSky(truth, config.pointing)
    events = []
    result = run_camera(sky, camera, config.geometry, config.station.base_from_enu(), rig.links(**options),
                        on_event=lambda level, text: events.append((level, text)))
    return result, events


@pytest.fixture
def culmination(truth):
    return _exact_receive(truth, np.array([CULMINATION_NS]))[0]


def test_a_target_at_a_known_offset_from_a_static_pose_gives_that_offset(truth, config, culmination):
    designed = np.array([1.0e-3, -0.5e-3])
    q, lengths = _pose_towards(config, culmination, designed)
    rig = _Rig(lengths, (CULMINATION_NS, time.time_ns(), 0.001))  # the sky barely moves: 21 urad/s
    try:
        camera = Camera(fov_rad=4e-3, rate_hz=20.0, latency_s=0.05, noise_rad=0.0)
        result, _ = _run(rig, truth, config, camera)
        reports = rig.server.reports()
    finally:
        rig.close()
    assert result.reason == "duration" and result.exit_status == 0
    assert rig.server.violations == []
    lines = [text for _, _, text in rig.server.lines]
    assert lines[0] == "HELLO camera 1" and lines[-1] == "BYE"
    assert len(reports) >= 12 and all(text.startswith("OFFSET ") for text in lines[1:-1])
    t = np.array([r[2] for r in reports])
    sky = CULMINATION_NS + np.rint((t - rig.server.t0_ns) * 0.001).astype(np.int64)
    expected = _expected_offsets(config, q, _exact_receive(truth, sky))
    got = np.array([r[3][:2] for r in reports]) * 1e-6
    assert np.max(np.abs(got - expected)) < 1e-6  # 1 urad: 0.1 um lengths over a metre-sized platform
    assert np.max(np.abs(expected[0] - designed)) < 20e-6  # the target is where the pose was aimed from
    assert all(r[3][2] == 0.1 for r in reports)  # noise off: the floor sigma
    # latency: never before it (the same clock on both ends; its offset is estimated by PING)
    assert min(arrival - t_ns for arrival, _, t_ns, _ in reports) >= 0.05e9 - 0.5e6
    # the frames recorded: the same offsets, and the residual of the transmit direction
    frames = result.frames.arrays()
    assert len(frames["time_ns"]) == len(reports) and np.array_equal(frames["time_ns"], t)
    assert np.max(np.abs(frames["receive_rad"] - expected)) < 1e-6
    assert frames["in_field"].all() and result.counts["offsets"] == len(reports)
    point_ahead = np.linalg.norm(frames["residual_rad"] - frames["receive_rad"], axis=1)
    assert np.all((point_ahead > 20e-6) & (point_ahead < 80e-6))  # transmit - receive near culmination


def test_nosignal_when_the_target_is_outside_the_field(truth, config, culmination):
    q, lengths = _pose_towards(config, culmination, np.array([2.5e-3, 0.0]))  # just beyond half of 4 mrad
    rig = _Rig(lengths, (CULMINATION_NS, time.time_ns(), 0.001))
    try:
        result, _ = _run(rig, truth, config, Camera(4e-3, 20.0, 0.0, 10e-6))
        reports = rig.server.reports()
    finally:
        rig.close()
    assert rig.server.violations == []
    assert len(reports) >= 12 and all(fields == [] for _, _, _, fields in reports)  # NOSIGNAL t_ns: no angles
    assert result.counts["nosignals"] == len(reports) and result.counts["offsets"] == 0
    t = np.array([r[2] for r in reports])
    sky = CULMINATION_NS + np.rint((t - rig.server.t0_ns) * 0.001).astype(np.int64)
    off_axis = np.hypot(*_expected_offsets(config, q, _exact_receive(truth, sky)).T)
    assert np.all((off_axis > 2.0e-3) & (off_axis < 2.6e-3))  # outside the field, by the independent geometry


def test_the_timeline_at_speed_20_and_the_latency_with_interpolated_lengths(truth, config, culmination):
    q, lengths = _pose_towards(config, culmination, np.array([0.0, 0.0]))
    t0 = time.time_ns() - 3 * 10**9  # the run's T0 three seconds ago: the sky at S + (t - T0) 20
    rig = _Rig(lengths, (CULMINATION_NS - 60 * 10**9, t0, 20.0))
    try:
        camera = Camera(fov_rad=1.0, rate_hz=20.0, latency_s=0.2, noise_rad=0.0)  # a wide field: always in it
        result, _ = _run(rig, truth, config, camera, duration_s=1.5)
        reports = rig.server.reports("OFFSET")  # a setup held up on a loaded machine starts later in the pass,
        # whose frames near the end may leave even this field (NOSIGNAL, no offsets to compare)
    finally:
        rig.close()
    assert rig.server.violations == [] and len(reports) >= 10
    t = np.array([r[2] for r in reports])
    got = np.array([r[3][:2] for r in reports]) * 1e-6
    sky = CULMINATION_NS - 60 * 10**9 + np.rint((t - t0) * 20.0).astype(np.int64)
    expected = _expected_offsets(config, q, _exact_receive(truth, sky))
    assert np.max(np.abs(got - expected)) < 1e-6
    unscaled = CULMINATION_NS - 60 * 10**9 + (t - t0)  # the same times read at speed 1: far off
    assert np.min(np.abs(got - _expected_offsets(config, q, _exact_receive(truth, unscaled))).max(axis=1)) > 0.1
    assert min(arrival - t_ns for arrival, _, t_ns, _ in reports) >= 0.2e9 - 0.5e6
    frames = result.frames.arrays()
    assert frames["bracketed"].all()  # 0.2 s of latency: a STATUS after every exposure came before its report


def test_reconnects_keep_the_order_and_the_end_of_the_server_ends_the_run(truth, config, culmination):
    q, lengths = _pose_towards(config, culmination, np.array([0.0, 0.0]))
    rig = _Rig(lengths, (CULMINATION_NS, time.time_ns(), 0.01), close_after=5)
    try:
        camera = Camera(4e-3, 20.0, 0.05, 0.0)
        ended = threading.Timer(1.5, rig.server.close)  # then the server goes away for good
        ended.start()
        result, events = _run(rig, truth, config, camera, duration_s=None, reconnect_s=0.3)
        ended.join()
    finally:
        rig.close()
    assert result.reason == "closed" and result.exit_status == 0
    assert rig.server.violations == []
    reports = rig.server.reports()
    by_connection = [sum(1 for r in reports if r[1] == k) for k in (1, 2)]
    assert by_connection[0] == 5 and by_connection[1] >= 5 and result.connections["corrections"] == 2
    t = [r[2] for r in reports]
    assert all(b > a for a, b in zip(t, t[1:]))  # later across the reconnection too
    assert result.counts["unsent"] >= 1  # frames while the link was down are counted, not sent
    assert any("reconnecting" in text for _, text in events)
    assert "did not come back within 0.3 s" in result.message


def test_refusals_are_counted_and_a_server_that_breaks_the_protocol_ends_the_run(truth, config, culmination):
    q, lengths = _pose_towards(config, culmination, np.array([0.0, 0.0]))

    def answer(line, count):
        return "ERR ORDER not later than the previous" if count % 3 == 0 else ("WHAT?" if count == 10 else "OK")

    rig = _Rig(lengths, (CULMINATION_NS, time.time_ns(), 0.01), answer=answer)
    try:
        result, _ = _run(rig, truth, config, Camera(4e-3, 20.0, 0.0, 0.0), duration_s=5.0)
    finally:
        rig.close()
    assert result.reason == "error" and result.exit_status == 1
    assert "WHAT?" in result.message and "broke the protocol" in result.message
    assert result.errors == {"ORDER": 3} and result.counts["refused"] == 3 and result.counts["offsets"] == 6


def test_the_camera_never_owns_the_controller(truth, config):
    server = CorrectionsServer((CULMINATION_NS, time.time_ns(), 1.0))
    sim = ControllerSim("127.0.0.1", port=0)
    sim.start()
    try:
        links = CameraLinks(sim.address, ("127.0.0.1", server.port), connect_s=0.4, reconnect_s=0.3,
                            duration_s=3.0)  # a camera that stayed the owner would run, not hang the test
        with pytest.raises(StartError, match="no controller answered .* within 0.4 s .*has no owner"):
            run_camera(TrueSky(truth, config.pointing), Camera(4e-3, 20.0, 0.0, 0.0), config.geometry,
                       config.station.base_from_enu(), links)
        owner = sim.core.owner
        assert owner is None or owner.closing  # it left at once with BYE, each time (being closed, or closed)
        with socket.create_connection(sim.address) as client:  # so a streaming client becomes the owner
            client.sendall(b"HELLO tracker 1 6\n")
            assert client.recv(100) == b"OK tracker-sim 5000 500\n"
    finally:
        server.close()
        sim.close()


def test_a_lost_controller_ends_the_run_after_the_reconnection_time(truth, config, culmination):
    q, lengths = _pose_towards(config, culmination, np.array([0.0, 0.0]))
    rig = _Rig(lengths, (CULMINATION_NS, time.time_ns(), 0.01))
    try:
        gone = threading.Timer(0.6, rig.sim.close)
        gone.start()
        result, _ = _run(rig, truth, config, Camera(4e-3, 20.0, 0.0, 0.0), duration_s=10.0, reconnect_s=0.3)
        gone.join()
    finally:
        rig.close()
    assert result.reason == "lost" and result.exit_status == 1
    assert "the controller at" in result.message and "did not come back within 0.3 s" in result.message
    assert result.counts["offsets"] >= 5 and result.counts["no_pose"] >= 1
