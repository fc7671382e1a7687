"""The closed loop of ``tracker track --corrections`` on a clock of the test's own: lock, loss, re-acquisition,
garbage that never moves the platform, an estimate the re-check refuses, and the blend's continuity (C2 in leg
length) of what it regenerates.

The loop is the one ``tracker track`` builds (:class:`tracker.cli.track_loop.Corrections`: the real camera link
server on loopback, the real feed); the controller is a perfect one (its STATUS says the legs are where the
setpoints sent say, at the test's clock) and the camera is the test's: it looks at the truth (Skyfield's
:class:`~tracker.sky.truth.BiasedTarget`, 0.5 s and 300 m) from the pose of those legs (forward kinematics) and
sends OFFSET or NOSIGNAL (a 4 mrad field) over the socket.
"""

from pathlib import Path
import socket

import numpy as np
import pytest

from tests.loop_rig import planned
from tracker.live.protocol import Status

NS = 1_000_000_000
CONFIG = Path(__file__).parent / "data" / "loop-short-pass.toml"
BIAS_S, CROSS_M = 0.5, 300.0
FRAME_S = 0.1


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    from tracker.sky.orbit import Observation
    from tracker.sky.truth import BiasedTarget, TrueSky

    chosen, plan, inputs = planned(tmp_path_factory.mktemp("loop"), CONFIG, rate_hz=10)
    o = chosen.observation
    truth = TrueSky(Observation(BiasedTarget(o.target, BIAS_S, CROSS_M), o.station, o.earth, o.ephemeris),
                    chosen.config.pointing)
    return chosen, plan, inputs, truth


class Run:
    """A loop on the test's clock (the identity timeline: run time = plan time = the sky's), a perfect controller,
    and a camera on a socket."""

    def __init__(self, rig, lead_s=1.0):
        from tracker.cli.track_loop import Corrections
        from tracker.live.feed import SetpointFeed
        from tracker.live.session import Source, Timeline, run_setpoints

        chosen, plan, inputs, self.truth = rig
        self.plan, self.config = plan, chosen.config
        source = Source.from_plan(plan)
        start = int(source.setpoints.time_ns[0])
        self.timeline = Timeline(start, start, 1.0)
        self.feed = SetpointFeed(run_setpoints(source.setpoints, self.timeline))
        self.events = []
        self.lead_s = lead_s
        self.c = Corrections(("127.0.0.1", 0), chosen, plan, inputs, self.timeline, self.feed, lead_s=lead_s,
                             forced=False, echo=lambda level, text: self.events.append(text))
        self.now = start
        self.c.loop._clock_ns = lambda: self.now
        self.c.server.start()
        self.sock = socket.create_connection(self.c.server.address[:2], timeout=5)
        self.replies = self.sock.makefile("r")
        self.seed = None

    def close(self):
        self.sock.close()
        self.c.server.close()

    def send(self, line):
        self.sock.sendall(line.encode() + b"\n")
        return self.replies.readline().strip()

    def lengths_mm(self, time_ns):
        from tracker.live.actuators import hermite_length_mm

        f = self.feed
        return hermite_length_mm(np.array([time_ns]), f.time_ns, f.length_mm, f.velocity_mm_s)[0]

    def frame(self, time_ns):
        """What the camera sees at ``time_ns``: ``(dx, dy)`` rad, in the field or not."""
        from tracker.plan.camera import camera_axes_enu, camera_offsets_rad, in_field, pointed_poses

        geometry = self.config.geometry
        seed = self.seed or (np.asarray(geometry.home_position_m, dtype=float), np.eye(3))
        position, rotation, _ = pointed_poses(self.lengths_mm(time_ns)[None] * 1e-3, geometry, *seed)
        self.seed = (position[0], rotation[0])
        axes = camera_axes_enu(rotation, self.config.station.base_from_enu())
        receive = self.truth.directions(np.array([time_ns])).receive_enu
        return camera_offsets_rad(receive, axes)[0], bool(in_field(receive, axes, 4e-3)[0])

    def advance(self, seconds, camera=True, latency_s=0.05):
        """Run ``seconds``: the client sends ``lead_s`` ahead, STATUS at every frame, the camera reports each frame
        ``latency_s`` late, the loop steps."""
        for _ in range(int(round(seconds / FRAME_S))):
            self.now += int(FRAME_S * NS)
            f = self.feed
            f.lines(f.frozen, max(f.frozen, int(np.searchsorted(f.time_ns, self.now + self.lead_s * NS))))
            self.c.on_status(self.now, Status("RUNNING", self.now, 100, tuple(self.lengths_mm(self.now))))
            if camera:
                exposure = self.now - int(latency_s * NS)
                (dx, dy), seen = self.frame(exposure)
                line = f"OFFSET {exposure} {dx * 1e6:.3f} {dy * 1e6:.3f} 10" if seen else f"NOSIGNAL {exposure}"
                assert self.send(line) == "OK"
                self.c.loop.server.wait(0.2)  # the server thread has queued what it answered
            self.c.loop.step()

    def at_track_start(self):
        t = self.plan.trajectory
        self.now = int(self.feed.time_ns[t.track.start]) - int(0.5 * NS)


@pytest.fixture
def run(rig):
    r = Run(rig)
    assert r.send("HELLO camera 1").startswith("OK tracker 1 sky_ns=")
    yield r
    r.close()


def test_lock_loss_and_reacquisition(run):
    loop = run.c.loop
    run.at_track_start()
    run.advance(12.0)  # the plan's scan sweeps the target into the field: lock
    assert loop.lock is not None and loop.state == "locked"
    lock_ns = loop.lock[0]
    e = loop.filter.estimate
    assert abs(e.time_bias_s - BIAS_S) < 2e-3 and abs(e.cross_track_m - CROSS_M) < 30.0
    assert loop.counts["regenerations"] >= 1 and run.feed.revisions >= 1
    # from the regenerated setpoints on, the camera sees the target near its centre
    (dx, dy), seen = run.frame(run.now)
    assert seen and np.hypot(dx, dy) < 200e-6, (dx, dy)
    assert any("lock at" in text for text in run.events)
    assert loop.lock[0] == lock_ns
    # the camera goes dark: lost after lost_after_s, the prediction plus the last estimate meanwhile
    revisions = run.feed.revisions
    run.advance(1.5, camera=False)
    assert loop.state == "lost" and loop.counts["losses"] == 1
    (dx, dy), seen = run.frame(run.now)
    assert seen and np.hypot(dx, dy) < 300e-6  # the last estimate still points at it
    run.advance(1.5, camera=False)  # as long again: a scan about the estimate
    assert loop.state == "scanning" and loop.counts["scans"] >= 1 and run.feed.revisions > revisions
    run.advance(4.0)  # the camera is back: re-acquired
    assert loop.state == "locked" and len(loop.locks) == 2
    assert any("re-acquired" in text for text in run.events)
    assert abs(loop.filter.estimate.time_bias_s - BIAS_S) < 2e-3


def test_garbage_out_of_order_and_stale_offsets_never_move_the_platform(run):
    loop = run.c.loop
    run.at_track_start()
    run.now += 3 * NS
    before = run.feed.length_mm.copy()
    t = run.now
    for line, reply in [("OFFSET 1 2", "ERR SYNTAX"), ("OFFSET x 1 2 3", "ERR SYNTAX"),
                        (f"OFFSET {t - 10**8} 1 2 0", "ERR SYNTAX"), (f"NOSIGNAL {t - 10**8}", "OK"),
                        (f"OFFSET {t - 2 * 10**8} 1 2 3", "ERR ORDER"),  # earlier than the previous report
                        (f"OFFSET {t - 10**8} 1 2 3", "ERR ORDER"),  # not later
                        (f"OFFSET {t + 10 * NS} 1 2 3", "OK"),  # 10 s in the future: not used
                        ]:
        assert run.send(line).startswith(reply), line
    run.now += NS
    assert run.send(f"OFFSET {run.now - NS // 2 - 10**8} 1 2 3") == "OK"  # 0.6 s old: stale
    run.c.loop.server.wait(0.2)
    loop.step()
    assert loop.counts["future"] == 1 and loop.counts["stale"] == 1 and loop.counts["used"] == 0
    assert loop.lock is None and loop.filter.estimate.updates == 0
    assert run.feed.revisions == 0 and np.array_equal(run.feed.length_mm, before)


def test_an_estimate_the_recheck_refuses_is_reported_and_the_trajectory_kept(run):
    from tracker.plan.correction import Estimate
    from tracker.plan.regeneration import Aim

    loop = run.c.loop
    run.at_track_start()
    run.now += 5 * NS
    start = loop._first_free()
    wild = Estimate(loop.filter.estimate.offset_s, np.array([-40.0, 0.0, 0.0, 0.0]), np.eye(4), 1)
    before = run.feed.length_mm.copy()
    assert not loop._commit(Aim(wild), start)
    assert loop.counts["refused"] == 1 and run.feed.revisions == 0
    assert np.array_equal(run.feed.length_mm, before)
    assert any("an estimate refused (time bias -40000.0 ms" in text and "the trajectory before it is kept" in text
               for text in run.events)


def test_the_blend_is_c2_in_leg_length(rig):
    from tracker.plan.correction import Estimate
    from tracker.plan.regeneration import Aim, regenerate

    chosen, plan, inputs, _ = rig
    r = Run(rig)
    try:
        loop = r.c.loop.loop
        start = loop.track.start + 100
        estimate = Estimate(float(loop.sky.offset_s(loop.time_ns[start:start + 1])[0]),
                            np.array([BIAS_S, 0.0, CROSS_M, 0.0]), np.eye(4) * 1e-6, 10)
        g = regenerate(loop, loop.length_m, loop.velocity_m_s, start, Aim(estimate))
    finally:
        r.close()
    assert g.accepted, g.reason
    h = 1.0 / loop.rate_hz
    new = np.vstack([loop.length_m[:start], g.length_m])
    blend_n = int(round(g.blend_s / h))
    gap = np.max(np.abs(new[start + blend_n] - loop.length_m[start + blend_n]))
    assert gap > 1e-3  # the blend carries the legs a real distance (the 9 mrad of the bias: mm)
    assert np.array_equal(new[:start], loop.length_m[:start])  # nothing before the first free setpoint changes
    # what was sent is the blend of the current trajectory into the target (checked densely below)
    from tracker.plan.regeneration import blend, target_trajectory

    _, target, target_rate, _ = target_trajectory(loop, start, Aim(estimate))
    expected, _ = blend(loop.time_ns[start:g.stop], loop.length_m[start:g.stop], loop.velocity_m_s[start:g.stop],
                        target, target_rate, int(loop.time_ns[start - 1]), g.blend_s)
    assert np.allclose(g.length_m, expected, rtol=0, atol=1e-12)
    # the velocities sent are the lengths' rate (the controller's cubic is then the trajectory), to the O(h^2) of
    # central differences at 10 Hz on a 0.5 s quintic
    rate = np.gradient(new, h, axis=0)[start + 1:g.stop - 1]
    assert np.max(np.abs(rate - g.velocity_m_s[1:-1])) < 0.05 * np.max(np.abs(g.velocity_m_s))


def test_the_blend_has_no_step_in_position_velocity_or_acceleration():
    """The blend on a dense grid (1 kHz): across its start and its end the acceleration changes by O(h) only (a C1
    blend, the cubic smoothstep, would step by 6 gap / T^2 there)."""
    from tracker.plan.regeneration import blend

    h, duration_s = 1e-3, 0.5
    t_s = np.arange(-0.2, 0.8, h)
    time_ns = np.rint(t_s * 1e9).astype(np.int64)
    current = (0.9 + 0.02 * np.sin(1.3 * t_s))[:, None] * np.ones(6)
    current_rate = (0.026 * np.cos(1.3 * t_s))[:, None] * np.ones(6)
    target = current + (4e-3 + 1e-3 * t_s)[:, None]
    target_rate = current_rate + 1e-3
    length, velocity = blend(time_ns, current, current_rate, target, target_rate, 0, duration_s)
    acceleration = np.diff(length[:, 0], 2) / h ** 2
    gap = 4e-3
    for edge_s in (0.0, duration_s):
        k = int(np.argmin(np.abs(t_s - edge_s)))
        step = abs(acceleration[k + 1] - acceleration[k - 3])  # across the edge, 4 ms apart
        assert step < 0.05 * 6.0 * gap / duration_s ** 2, (edge_s, step)
    assert np.allclose(np.gradient(length[:, 0], h)[2:-2], velocity[2:-2, 0], atol=1e-6)  # the rate is the blend's
    assert np.array_equal(length[t_s <= 0], current[t_s <= 0])
    assert np.allclose(length[t_s >= duration_s], target[t_s >= duration_s], atol=1e-15)


@pytest.mark.parametrize("options, message", [
    (["--corrections", "nonsense::"], "tracker: error: --corrections: address: expected HOST, HOST:PORT"),
    (["--corrections", "5152", "--replay", "x.mcap"], "tracker: error: --corrections: closes the loop on a plan's "
                                                      "prediction; a --replay has none"),
])
def test_bad_corrections_options_are_one_line_and_exit_2(capsys, tmp_path, options, message):
    from tests.helpers import run as run_cli

    code, _, err = run_cli(capsys, "track", "--controller", "127.0.0.1:9", "--rehearse", *options, "--out",
                           str(tmp_path / "x.mcap"))
    assert code == 2 and err.strip().splitlines()[-1].startswith(message), err
    assert list(tmp_path.iterdir()) == []


def test_a_corrections_port_in_use_is_one_line_exit_2_and_no_file(capsys, tmp_path):
    from tests.helpers import run as run_cli

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        code, _, err = run_cli(capsys, "track", "--config", str(CONFIG), "--start", "2026-12-14T00:00:00Z", "--rate",
                               "5", "--controller", "127.0.0.1:9", "--corrections", str(port), "--rehearse", "--out",
                               str(tmp_path / "x.mcap"))
    assert code == 2 and err.strip().splitlines()[-1] == (f"tracker: error: --corrections 127.0.0.1:{port}: cannot "
                                                          "listen there (Address already in use)"), err
    assert list(tmp_path.iterdir()) == []
