"""The true satellite of a simulation, and the directions a station sees it in.

A rehearsal needs a sky that is *not* the prediction: ``tracker camera-sim`` shows a tracking camera the
satellite where it "really" is, and the loop has to find it. The truth is a target (an element set or
an OEM: a :class:`~tracker.sky.orbit.Target` or :class:`~tracker.sky.ephemeris.EphemerisTarget`)
with two orbit errors of the kinds ground stations correct in real time (ILRS time-bias functions, a
cross-track offset):

- a **time bias** ``b`` (s): the true position at ``t`` is the predicted one at ``t + b`` (a satellite
  ahead of its prediction along the orbit has ``b > 0``);
- a **cross-track offset** ``c`` (m): the true position is displaced by ``c`` along the orbit normal
  ``unit(r x v)`` (GCRS, of the shifted state).

:class:`BiasedTarget` is such a target: it has the interface the sky side's line of sight uses
(:meth:`~tracker.sky.orbit.Target.gcrs_state_m`), so its received and transmitted directions come from
the plan's own route, :func:`~tracker.sky.orbit.sample_line_of_sight` (light time solved on the true
orbit, the station's aberration), and :func:`~tracker.sky.pointing.pointing` (the commanded direction,
refraction). :class:`TrueSky` evaluates that route at Skyfield knots every ``step_s`` over a window
that follows the instants asked for, and interpolates between them (cubic Hermite, as the plan does:
``tests/test_camera.py`` checks it against the exact route at every instant).
"""

from dataclasses import dataclass
import math

import numpy as np

from tracker.sky.orbit import Observation, interpolate_line_of_sight, sample_line_of_sight
from tracker.sky.pointing import pointing, refract_direction

NS_PER_S = 1_000_000_000
# the span of Skyfield knots evaluated at once: a whole LEO pass, evaluated when a run's timeline arrives (600 knots:
# 0.18 s here, benchmarks/bench_camera.py), so that no window is evaluated in front of a frame's report
WINDOW_S = 600.0
MARGIN_KNOTS = 3  # knots kept beyond the instants asked for: the interpolation's derivatives use two either side


class BiasedTarget:
    """A target with a time bias (s) and a cross-track offset (m): the true satellite of a simulation.

    ``gcrs_state_m(t, shift_s)`` is the wrapped target's state at ``t + shift_s + time_bias_s``, its
    position moved by ``cross_track_m`` along the orbit normal ``unit(r x v)``; the velocity is the
    wrapped one's (the normal of a near-circular orbit turns by ~1e-6 rad/s under J2, which moves a
    300 m offset by 0.3 mm/s). It has no ``teme_km``: every route of the sky side uses its GCRS state.
    """

    def __init__(self, target, time_bias_s=0.0, cross_track_m=0.0):
        for name, value in (("time_bias_s", time_bias_s), ("cross_track_m", cross_track_m)):
            if not math.isfinite(value):
                raise ValueError(f"{name}: must be finite, got {value!r}")
        self.target = target
        self.time_bias_s = float(time_bias_s)
        self.cross_track_m = float(cross_track_m)

    @property
    def name(self):
        return self.target.name

    @property
    def element_set(self):
        return self.target.element_set

    def gcrs_state_m(self, t, shift_s=0.0):
        """Return the true GCRS position and velocity ``(N, 3)`` (m, m/s) at ``t + shift_s``."""
        r, v = self.target.gcrs_state_m(t, np.asarray(shift_s, dtype=float) + self.time_bias_s)
        if self.cross_track_m:
            normal = np.cross(r, v)
            r = r + self.cross_track_m * normal / np.linalg.norm(normal, axis=-1, keepdims=True)
        return r, v


@dataclass(frozen=True)
class SkyDirections:
    """Where the true satellite is seen at some instants: unit ENU vectors ``(N, 3)`` and its position."""

    receive_enu: np.ndarray  # the received light's direction (light time, aberration; refracted if the settings say)
    target_enu: np.ndarray  # the direction the boresight should point: the settings' commanded direction
    position_enu_m: np.ndarray  # geometric satellite - station, ENU (no light time)


class TrueSky:
    """The true satellite seen from a station at instants of UTC (ns): :meth:`directions`.

    ``observation``'s target is the truth (a :class:`BiasedTarget`, or any target); ``pointing_settings``
    (:class:`~tracker.sky.pointing.PointingSettings`) say which direction the boresight should follow
    (``transmit``: the point-ahead direction, ``receive``) and whether the atmosphere bends the light.
    With ``refraction`` on, the received direction is refracted too: the simulated atmosphere is the
    model's (the station's weather or a standard atmosphere), so the only errors a simulation shows are
    the orbit's. Skyfield is evaluated every ``step_s`` over windows of ``window_s`` that follow the
    instants asked for (they usually advance with the run); each window's knots are whole seconds of
    UTC from its origin, so the same instant gives the same direction whichever window serves it.
    """

    def __init__(self, observation: Observation, pointing_settings, step_s=1.0, window_s=WINDOW_S):
        if not (step_s > 0 and window_s >= 10 * step_s):
            raise ValueError(f"step_s, window_s: expected step_s > 0 and window_s >= 10 step_s, got {step_s}, "
                             f"{window_s}")
        self.observation = observation
        self.settings = pointing_settings
        self.step_s = float(step_s)
        self.window_s = float(window_s)
        self._origin_s = None  # integer UTC seconds since the Unix epoch of the window's knot 0
        self._coarse = None
        self.windows = 0  # how many windows were evaluated (for the summary)

    def _covers(self, first_ns, last_ns):
        if self._coarse is None:
            return False
        knots = self._coarse.offset_s
        low = self._origin_s + knots[MARGIN_KNOTS - 1]
        high = self._origin_s + knots[-MARGIN_KNOTS]
        return low * NS_PER_S <= first_ns and last_ns <= high * NS_PER_S

    def _evaluate(self, first_ns, last_ns):
        """Evaluate Skyfield on the knots of a window covering ``[first_ns, last_ns]`` and the next ``window_s``."""
        origin_s = first_ns // NS_PER_S - MARGIN_KNOTS * math.ceil(self.step_s)
        span_s = max((last_ns - first_ns) / NS_PER_S, 0.0) + self.window_s
        count = int(math.ceil(span_s / self.step_s)) + 2 * MARGIN_KNOTS + 1
        knots = np.arange(count) * self.step_s
        self._coarse = sample_line_of_sight(self.observation, int(origin_s), knots)
        self._origin_s = int(origin_s)
        self.windows += 1

    def directions(self, sky_ns):
        """Return the :class:`SkyDirections` at ``sky_ns`` (``(N,)`` integer UTC ns, any order)."""
        sky_ns = np.atleast_1d(np.asarray(sky_ns, dtype=np.int64))
        first, last = int(sky_ns.min()), int(sky_ns.max())
        if not self._covers(first, last):
            self._evaluate(first, last)
        offset_s = (sky_ns - self._origin_s * NS_PER_S) / NS_PER_S
        g = interpolate_line_of_sight(self._coarse, offset_s)
        p = pointing(g, self.observation.station, self.settings)
        receive = g.receive_enu
        if self.settings.refraction:
            receive = refract_direction(receive, self.observation.station.refraction_weather())
        return SkyDirections(receive_enu=receive, target_enu=p.commanded_enu, position_enu_m=g.position_enu_m)
