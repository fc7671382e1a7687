"""The closed loop of ``tracker track --corrections``: a camera's offsets -> the estimate -> regenerated setpoints.

:class:`CorrectionLoop` runs on a thread of its own beside the streaming client
(:func:`tracker.live.stream.stream`), between the camera link (:class:`~tracker.live.corrections.CorrectionsServer`)
and the setpoints the client sends (:class:`~tracker.live.feed.SetpointFeed`):

- **each OFFSET** used (not stale or future: the server's rules) is turned into an absolute measurement: the
  legs the controller reports having reached (its ``STATUS``: the tracking error ``commanded - actual``
  interpolated between replies, taken from the cubic Hermite of the setpoints sent at the exposure's
  mid-time), their pose by forward kinematics, the camera axes through the mount, the direction the offset
  turns the boresight to; its offset from the prediction in the sky frame goes to the filter
  (:class:`tracker.plan.correction.BiasFilter`). An offset beyond the camera's field, with no ``STATUS``
  near its exposure, or beyond the filter's gate is recorded and not used. :data:`RELOCK_AFTER` rejections
  in a row mean the lock was wrong: the filter starts again from its prior.
- **lock** on the first offset used: the scan ends; the rest of the setpoints is regenerated
  (:func:`tracker.plan.regeneration.regenerate`: the corrected direction ahead by the actuators' lag,
  blended in C2, every setpoint re-checked), from the first setpoint the client can still change (the
  controller's clock plus the lead, one poll and :data:`GUARD_S`); an estimate whose trajectory the re-check
  refuses is reported and the trajectory kept. Then again whenever the estimate moves the commanded
  direction by more than :data:`MOVE_RAD` anywhere ahead, at most every :data:`MIN_INTERVAL_S`.
- **loss**: no offset used for ``acquisition.lost_after_s`` while the platform follows the corrected track
  (the lock's blend done): the trajectory is already the prediction plus the last estimate (its rates
  extrapolated); after as long again, a **scan** about the estimate (:func:`tracker.plan.scan.design_scan` on
  the estimate's k-sigma region, at least the field of view across, within the legs' share), and again,
  1.5 times wider, whenever one ends without the target. Before the first lock, the plan's own scan is
  the first; if it ends without the target, the same. Every timer also waits the camera's latency (the
  largest age of the last :data:`AGES` reports): exposures reach the loop that late.

Every clock here is the controller's (this computer's plus the offset the client's PINGs found); the filter
works on the pass's time (the sky's).
"""

from collections import deque
import math
import threading
import time

import numpy as np

from tracker.live.actuators import hermite_length_mm
from tracker.live.correction_record import ESTIMATE_TOPIC, OFFSETS_TOPIC, REGENERATIONS_TOPIC
from tracker.plan.camera import camera_axes_enu, pointed_poses
from tracker.plan.correction import biased_directions, lag_from_tracking, measured_directions, sky_offset_of
from tracker.plan.regeneration import Aim, regenerate, scan_limits_at, scan_region

NS_PER_S = 1_000_000_000
STATUS_HISTORY = 2000  # STATUS replies kept (for the pose at an exposure and the lag)
STALE_STATUS_NS = 500_000_000  # an exposure this far from every STATUS has no pose
LAG_STATUSES = 80  # the lag is fitted over this many recent STATUS replies in RUNNING
MIN_INTERVAL_S = 0.5  # regenerations at most this often (run time), and at least 4 computations apart
GUARD_S = 0.1  # beyond the lead and a poll: the first setpoint a regeneration may change
MOVE_RAD = 5e-6  # an estimate that moves the commanded direction less than this anywhere ahead is not sent
PROBES = 9  # instants ahead at which that is judged
RELOCK_AFTER = 10  # offsets rejected in a row: the lock was wrong, the filter starts from its prior again
FIELD_MARGIN = 1.05  # an offset beyond this times half the field of view cannot be this camera's
SCAN_GROWTH = 1.5  # each scan after one that found nothing searches this much wider
AGES = 20  # reports whose latency the timers wait for (the largest of them)
SLOWER, SLOWDOWNS = 0.85, 4  # a scan the re-check refuses is slowed down, at most this many times


class CorrectionLoop:
    """The closed loop (module docstring). ``loop`` a :class:`~tracker.plan.regeneration.LoopPlan`, ``feed`` the
    :class:`~tracker.live.feed.SetpointFeed` the client streams (run timeline), ``timeline`` the run's
    :class:`~tracker.live.session.Timeline`, ``server`` the camera link, ``filter_`` the
    :class:`~tracker.plan.correction.BiasFilter`, ``settings`` the ``[acquisition]`` table, ``recorder`` a
    :class:`~tracker.live.correction_record.CorrectionRecorder`; ``lead_s`` the client's, ``forced`` its
    ``--force`` (soft limits waived), ``scan_end_ns`` the end of the plan's scan (plan time; None: none)."""

    def __init__(self, loop, feed, timeline, server, filter_, settings, recorder, *, lead_s, forced=False,
                 scan_end_ns=None, clock_ns=time.time_ns):
        self.loop, self.feed, self.timeline, self.server = loop, feed, timeline, server
        self.filter, self.settings, self.recorder = filter_, settings, recorder
        self.lead_s, self.forced = float(lead_s), bool(forced)
        self._clock_ns = clock_ns
        self.offset_ns, self.tick_s = 0, 0.25
        self.statuses = deque(maxlen=STATUS_HISTORY)  # (time_ns, length_mm (6,), state), the controller's clock
        self.current_m = np.array(loop.length_m, dtype=float)
        self.current_m_s = np.array(loop.velocity_m_s, dtype=float)
        self.beam_on = loop.beam_phase()
        self.state = "acquiring"
        self.aim = None  # what the trajectory ahead aims with (None: the plan's)
        self.refused_aim = None
        self.lock = None  # (exposure ns, sky offset s) of the first lock
        self.following_ns = None  # from when the platform follows the corrected track (run time)
        self.last_used_ns = None  # the exposure of the last offset used
        self.lost_ns = None
        self.scan_end_ns = None  # run time: the end of the scan under way
        plan_scan_end = scan_end_ns if scan_end_ns is not None else int(loop.time_ns[loop.track.start])
        self.search_until_ns = timeline.map_ns(int(plan_scan_end))  # run time: when acquiring gives up waiting
        self.scans, self.scale = 0, 1.0
        self.ages_ns = deque(maxlen=AGES)  # arrival minus exposure of the latest reports (the camera's latency)
        self.rejected_in_a_row = 0
        self.lag_s = 0.0
        self._statuses_seen, self._lag_statuses = 0, -1  # STATUS replies received; when the lag was measured
        self.compute_s = 0.0
        self.last_regeneration_ns = None
        self.counts = {"used": 0, "rejected": 0, "outside_field": 0, "no_pose": 0, "not_running": 0, "stale": 0,
                       "future": 0, "nosignal": 0, "regenerations": 0, "refused": 0, "losses": 0, "relocks": 0,
                       "scans": 0, "late_commits": 0}
        self.locks = []  # (exposure ns, sky offset s) of each lock and re-acquisition
        self.pose_seed = (np.asarray(loop.hexapod.geometry.home_position_m, dtype=float), np.eye(3))
        self._radius_m = float(np.mean(np.linalg.norm(loop.hexapod.geometry.platform_joints_m()[:, :2], axis=1)))
        self._stop = threading.Event()
        self._thread = None

    # -- the client's callbacks ------------------------------------------------------------------

    def on_clock(self, offset_ns, round_trip_ns, tick_s):
        self.offset_ns, self.tick_s = int(offset_ns), float(tick_s)

    def on_status(self, received_at_ns, status):
        self.statuses.append((int(status.time_ns), np.asarray(status.length_mm, dtype=float), status.state))
        self._statuses_seen += 1

    # -- life ------------------------------------------------------------------------------------

    def now_ns(self):
        return int(self._clock_ns()) + self.offset_ns

    def start(self):
        self._thread = threading.Thread(target=self._run, name="tracker-correction-loop", daemon=True)
        self._thread.start()
        return self

    def stop(self):
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(10.0)

    def _run(self):
        while not self._stop.is_set():
            self.step(wait_s=0.02)

    def step(self, wait_s=0.0):
        """One turn of the loop: the reports that arrived, the timers, a regeneration if one is due."""
        if wait_s:
            self.server.wait(wait_s)
        for report in self.server.take():
            self._report(report)
        self._supervise()
        if self.state in ("locked", "lost"):
            self._maybe_regenerate()

    # -- reports ---------------------------------------------------------------------------------

    def _sky_offset(self, run_ns):
        return float(self.loop.sky.offset_s(np.array([self.timeline.plan_ns(int(run_ns))]))[0])

    def _report(self, r):
        first_ns = int(self.feed.time_ns[0])
        sky_t = self._sky_offset(r.time_ns)
        record = {"t_s": (r.time_ns - first_ns) / NS_PER_S, "time_ns": r.time_ns,
                  "sky_t_s": sky_t - self.loop.sky.offset_s(np.array([self.loop.time_ns[0]]))[0],
                  "kind": "offset" if r.is_offset else "nosignal",
                  "dx_urad": None if r.dx_rad is None else r.dx_rad * 1e6,
                  "dy_urad": None if r.dy_rad is None else r.dy_rad * 1e6,
                  "sigma_urad": None if r.sigma_rad is None else r.sigma_rad * 1e6, "use": r.use,
                  "age_s": (r.received_ns - r.time_ns) / NS_PER_S, "along_urad": None, "cross_urad": None,
                  "innovation_along_urad": None, "innovation_cross_urad": None, "chi2": None,
                  "connection": r.connection}
        if r.use == "used":
            record["use"] = self._measure(r, sky_t, record)
        self.counts[record["use"]] += 1
        self.ages_ns.append(max(int(r.received_ns) - int(r.time_ns), 0))
        self.recorder.add(OFFSETS_TOPIC, r.received_ns, record)

    def _measure(self, r, sky_t, record):
        """Fold an OFFSET into the estimate; return what became of it (one of
        :data:`~tracker.live.correction_record.USES`)."""
        if not r.is_offset:
            return "nosignal"
        if sky_t > self.loop.sky.offset_s(np.array([self.loop.time_ns[self.loop.track.stop - 1]]))[0]:
            return "not_running"
        pose = self._camera_axes(r.time_ns)
        if pose is None:
            return "no_pose"
        axes, pose_sigma_rad = pose
        s = measured_directions(np.array([[r.dx_rad, r.dy_rad]]), axes)
        z = sky_offset_of(self.loop.sky, np.array([sky_t]), s)[0]
        record["along_urad"], record["cross_urad"] = z[0] * 1e6, z[1] * 1e6
        if math.hypot(r.dx_rad, r.dy_rad) > FIELD_MARGIN * self.settings.fov_rad / 2.0:
            return "outside_field"
        update = self.filter.update(sky_t, z, math.hypot(r.sigma_rad, pose_sigma_rad))
        innovation = update.innovation * 1e6
        record["innovation_along_urad"], record["innovation_cross_urad"] = innovation[0], innovation[1]
        record["chi2"] = update.chi2
        if not update.used:
            # a lock is judged wrong only on the platform following it: in a blend (or a scan still in the
            # controller's buffer) the pose between STATUS replies is the least certain
            following = self.following_ns is not None and r.time_ns >= self.following_ns
            self.rejected_in_a_row += 1 if following else 0
            if self.rejected_in_a_row >= RELOCK_AFTER and self.lock is not None:
                self.filter.reset(sky_t)
                self.counts["relocks"] += 1
                self.state = "acquiring" if self.state == "acquiring" else "lost"
                self.lost_ns = self.now_ns()
                self.recorder.event("warning", f"corrections: {RELOCK_AFTER} offsets in a row disagree with the "
                                               "estimate: it starts again from the prior (the next offset locks)")
            return "rejected"
        self.rejected_in_a_row = 0
        self.last_used_ns = r.time_ns
        if self.state != "locked":
            self._locked(r, sky_t)
        self._estimate(r.time_ns, r.received_ns)
        return "used"

    def _locked(self, r, sky_t):
        again = self.lock is not None
        self.locks.append((r.time_ns, sky_t))
        if not again:
            self.lock = (r.time_ns, sky_t)
        self.state = "locked"
        self.aim = None if self.aim is None or self.aim.scan is not None else self.aim  # a scan under way ends
        self.refused_aim = None
        self.following_ns = None
        e = self.filter.estimate
        self.recorder.event("info", ("corrections: re-acquired" if again else "corrections: lock")
                            + f" at {(r.time_ns - int(self.feed.time_ns[0])) / NS_PER_S:.3f} s of the run: time bias "
                            f"{e.time_bias_s * 1e3:+.1f} ms, cross-track {e.cross_track_m:+.1f} m")

    def _estimate(self, exposure_ns, log_ns):
        e = self.filter.estimate
        record = dict(e.record(), t_s=(exposure_ns - int(self.feed.time_ns[0])) / NS_PER_S,
                      sky_t_s=e.offset_s - self.loop.sky.offset_s(np.array([self.loop.time_ns[0]]))[0],
                      state=self.state, lag_s=self.lag_s, advance_s=self.lag_s * self.timeline.speed)
        self.recorder.add(ESTIMATE_TOPIC, log_ns, record)

    def _camera_axes(self, time_ns):
        """``(axes (1, 3, 3), sigma_rad)``: the camera's axes at ``time_ns`` from the legs the controller reached, and
        the uncertainty of that pose (the change of the interpolated tracking error between the two STATUS replies
        around it, as an angle over the platform's joint radius: large in a fast transient, where linear
        interpolation between replies is poor); None without a STATUS near it."""
        rows = list(self.statuses)
        if not rows:
            return None
        ts = np.array([t for t, _, _ in rows], dtype=np.int64)
        k = int(np.searchsorted(ts, time_ns))
        near = [i for i in (k - 1, k) if 0 <= i < len(ts)]
        if min(abs(int(ts[i]) - int(time_ns)) for i in near) > STALE_STATUS_NS:
            return None
        feed = self.feed
        # the actuators trail the commands by about their lag (a first-order lag follows a ramp lag later):
        # what is left of the tracking error then changes slowly enough to interpolate between replies
        at = np.array([ts[i] for i in near] + [time_ns], dtype=np.int64) - int(self._measure_lag() * NS_PER_S)
        commanded = hermite_length_mm(at, feed.time_ns, feed.length_mm, feed.velocity_mm_s)
        errors = commanded[:-1] - np.array([rows[i][1] for i in near])
        if len(near) == 2 and ts[near[1]] > ts[near[0]]:
            u = min(max((time_ns - ts[near[0]]) / (ts[near[1]] - ts[near[0]]), 0.0), 1.0)
            error = errors[0] + u * (errors[1] - errors[0])
            spread_mm = float(np.max(np.abs(errors[1] - errors[0])))
        else:
            error, spread_mm = errors[0], 0.0
        lengths_m = (commanded[-1] - error)[None] * 1e-3
        position, rotation, converged = pointed_poses(lengths_m, self.loop.hexapod.geometry, *self.pose_seed)
        if not converged[0]:
            return None
        self.pose_seed = (position[0], rotation[0])
        return camera_axes_enu(rotation, self.loop.station.base_from_enu()), spread_mm * 1e-3 / self._radius_m

    def _measure_lag(self):
        """The actuators' lag (run time) from the recent STATUS replies in RUNNING (0 before there are any)."""
        if self._statuses_seen == self._lag_statuses:
            return self.lag_s
        self._lag_statuses = self._statuses_seen
        rows = [row for row in list(self.statuses) if row[2] == "RUNNING"][-LAG_STATUSES:]
        if len(rows) < 4:
            return self.lag_s
        ts = np.array([t for t, _, _ in rows], dtype=np.int64)
        feed = self.feed
        commanded = hermite_length_mm(ts, feed.time_ns, feed.length_mm, feed.velocity_mm_s)
        velocity = np.stack([np.interp(ts, feed.time_ns, feed.velocity_mm_s[:, i]) for i in range(6)], axis=1)
        lag, used = lag_from_tracking(commanded - np.array([r[1] for r in rows]), velocity)
        if used:
            self.lag_s = min(max(lag, 0.0), 1.0)
        return self.lag_s

    # -- timers ----------------------------------------------------------------------------------

    def _supervise(self):
        # the timers run on exposure times, which reach here the camera's latency late: it is waited for too
        now = self.now_ns()
        lost_ns = int(self.settings.lost_after_s * NS_PER_S) + (max(self.ages_ns) if self.ages_ns else 0)
        if self.now_ns() > self.timeline.map_ns(int(self.loop.time_ns[self.loop.track.stop - 1])):
            return  # the window is over: nothing to search for
        if self.state == "acquiring" and self.scan_end_ns is None and now > self.search_until_ns + lost_ns:
            self._scan("the plan's scan ended without the target" if self.scans == 0 else "still no target")
        elif self.state == "scanning" and now > self.scan_end_ns + lost_ns:
            self._scan("the scan ended without the target")
        elif self.state == "locked" and self.following_ns is not None:
            since = max(self.last_used_ns, self.following_ns)
            if now - since > lost_ns:
                self.state, self.lost_ns = "lost", since
                self.counts["losses"] += 1
                self.recorder.event("warning", f"corrections: loss: no offset for {(now - since) / NS_PER_S:.2f} s; "
                                               "pointing on the prediction plus the last estimate")
                self._estimate(now, now)
        elif self.state == "lost" and now - self.lost_ns > 2 * lost_ns:
            self._scan("lost")

    def _scan(self, why):
        """Lay a scan about the estimate from the first setpoint that can still change (module docstring)."""
        self.counts["scans"] += 1
        start = self._first_free()
        loop = self.loop
        if start >= loop.track.stop - 2:
            return
        from tracker.plan.scan import design_scan

        t_start = float(loop.sky.offset_s(loop.time_ns[start:start + 1])[0])
        region = scan_region(self.filter, t_start, self.settings, self.scale)
        span = np.arange(start, min(start + int(30 * loop.rate_hz), loop.track.stop))
        limits = scan_limits_at(loop, span) if len(span) > 1 else None
        scan = None if limits is None else design_scan(region, self.settings, limits)
        self.scans += 1
        for _ in range(SLOWDOWNS):
            if scan is None:
                break
            aim = Aim(self.filter.predicted(t_start), self.lag_s * self.timeline.speed, scan, int(loop.time_ns[start]))
            if self._commit(aim, start, why=f"scan ({why})"):
                self.scale *= SCAN_GROWTH  # the next one, if this one ends without the target, searches wider
                self.state = "scanning"
                self.scan_end_ns = self.timeline.map_ns(int(loop.time_ns[start]) + int(scan.duration_s * NS_PER_S))
                self.recorder.event("info", f"corrections: scanning again ({why}): a {2e3 * region.semi_major_rad:.1f} "
                                            f"x {2e3 * region.semi_minor_rad:.1f} mrad region about the estimate, "
                                            f"{scan.duration_s:.2f} s")
                return
            scan = design_scan(region, self.settings, scan.limits.slower(SLOWER))
        self.scan_end_ns = self.now_ns()  # nothing laid: try again after lost_after_s
        self.state = "scanning"
        self.recorder.event("warning", f"corrections: no scan could be laid about the estimate ({why})")

    # -- regeneration ----------------------------------------------------------------------------

    def _first_free(self):
        """The first setpoint a regeneration decided now may change."""
        guard_s = max(GUARD_S, 2.0 * self.compute_s)
        horizon = self.now_ns() + int((self.lead_s + self.tick_s + guard_s) * NS_PER_S)
        return max(int(np.searchsorted(self.feed.time_ns, horizon)), self.feed.frozen, 1)

    def _moves(self, old, new, start):
        """The largest angle (rad) between the commanded directions of two aims ahead of sample ``start``."""
        loop = self.loop
        index = np.unique(np.linspace(start, loop.track.stop - 1, PROBES).astype(int))
        t = loop.sky.offset_s(loop.time_ns[index])
        directions = []
        for aim in (old, new):
            b, c = aim.estimate.values_at(t + aim.advance_s)
            directions.append(biased_directions(loop.sky, t + aim.advance_s, b, c)[1])
        return float(np.max(np.arccos(np.clip(np.sum(directions[0] * directions[1], axis=1), -1.0, 1.0))))

    def _maybe_regenerate(self):
        now = self.now_ns()
        if self.last_regeneration_ns is not None and now - self.last_regeneration_ns < max(
                MIN_INTERVAL_S, 4.0 * self.compute_s) * NS_PER_S:
            return
        start = self._first_free()
        if start >= self.loop.track.stop:
            return
        self._measure_lag()
        t_start = float(self.loop.sky.offset_s(self.loop.time_ns[start:start + 1])[0])
        aim = Aim(self.filter.predicted(t_start), self.lag_s * self.timeline.speed)
        for previous in (self.aim, self.refused_aim):
            if previous is not None and self._moves(previous, aim, start) < MOVE_RAD:
                return
        self._commit(aim, start)

    def _commit(self, aim, start, why=None):
        """Regenerate with ``aim`` from ``start``; send it if the re-check passes. Returns whether it was sent."""
        loop, speed = self.loop, self.timeline.speed
        began = time.monotonic()
        g = regenerate(loop, self.current_m, self.current_m_s, start, aim, forced=self.forced)
        self.compute_s = time.monotonic() - began
        self.last_regeneration_ns = self.now_ns()
        revision = None
        if g.accepted:
            revision = self.feed.revise(g.start, g.length_m * 1e3, g.velocity_m_s * 1e3 * speed)
            if revision is None:  # the client took those setpoints while this was computed
                self.counts["late_commits"] += 1
                self.last_regeneration_ns = None
                return False
            self.current_m[g.start:g.stop], self.current_m_s[g.start:g.stop] = g.length_m, g.velocity_m_s
            self.beam_on[g.start:g.stop] = g.beam_on
            self.aim, self.refused_aim = aim, None
            self.counts["regenerations"] += 1
            if self.following_ns is None and aim.scan is None:
                self.following_ns = self.timeline.map_ns(int(loop.time_ns[g.start]) + int(g.blend_s * NS_PER_S))
        else:
            self.refused_aim = aim
            self.counts["refused"] += 1
            e = aim.estimate
            self.recorder.event("warning", f"corrections: an estimate refused (time bias {e.time_bias_s * 1e3:+.1f} "
                                           f"ms, cross-track {e.cross_track_m:+.1f} m): {g.reason}; the "
                                           "trajectory before it is kept")
        first_ns = int(self.feed.time_ns[0])
        self.recorder.add(REGENERATIONS_TOPIC, self.now_ns(), {
            "t_s": (self.now_ns() - first_ns) / NS_PER_S, "revision": revision, "accepted": bool(g.accepted),
            "reason": g.reason if why is None or g.accepted else f"{why}: {g.reason}",
            "first_index": g.start, "stop_index": g.stop,
            "first_t_s": (int(self.feed.time_ns[min(g.start, len(self.feed) - 1)]) - first_ns) / NS_PER_S,
            "blend_s": g.blend_s, "beam_on": int(np.sum(g.beam_on)), "time_bias_s": aim.estimate.time_bias_s,
            "cross_track_m": aim.estimate.cross_track_m, "advance_s": aim.advance_s, "scan": aim.scan is not None,
            "refused_setpoints": None if g.recheck is None else g.recheck.count, "compute_s": self.compute_s})
        return bool(g.accepted)

    # -- the end ---------------------------------------------------------------------------------

    def summary(self):
        """A JSON-ready account of the loop: the lock, the estimate, what became of the offsets, the trajectory."""
        first_ns = int(self.feed.time_ns[0])
        plan0 = float(self.loop.sky.offset_s(np.array([self.loop.time_ns[0]]))[0])
        beam = np.flatnonzero(self.beam_on)
        lock = None
        if self.lock is not None:
            lock = {"t_s": (self.lock[0] - first_ns) / NS_PER_S, "sky_t_s": self.lock[1] - plan0,
                    "time_ns": int(self.lock[0])}
        return {"state": self.state, "lock": lock,
                "locks": [{"t_s": (t - first_ns) / NS_PER_S, "sky_t_s": s - plan0} for t, s in self.locks],
                "estimate": self.filter.estimate.record(), "lag_s": self.lag_s,
                "advance_s": self.lag_s * self.timeline.speed, "counts": dict(self.counts),
                "camera": dict(self.server.counts),
                "beam_on": None if not len(beam) else {
                    "first_t_s": (int(self.feed.time_ns[beam[0]]) - first_ns) / NS_PER_S,
                    "last_t_s": (int(self.feed.time_ns[beam[-1]]) - first_ns) / NS_PER_S}}
