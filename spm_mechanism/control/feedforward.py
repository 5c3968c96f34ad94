"""The identified dynamics as feedforward under the closed loop: the servo's response inverted.

A position-controlled servo does not go where it is told when it is told: the XM430's
proportional position loop driving a DC motor answers its goal as a second-order system
(about 6 Hz, damped near critically with the default gains) behind a dead time, follows
a ramp some 40 ms behind, and stops a deadband short of where friction holds it.  The
closed loop alone (:class:`spm_mechanism.control.closed_loop.ClosedLoop`) learns one lead
for all of that; on a fast path the lead is right only where the path's speed is steady.
:class:`DynamicClosedLoop` inverts the response identified from an excitation run
(:class:`spm_mechanism.identification.dynamics.ServoResponse`) instead.  Per servo, with
``r`` the closed loop's reference (the model's feedforward, the adaptive sag term; the
load terms where they help):

    u(t) = r(t + d) + a1 r'(t + d) + a2 r''(t + d) + c tanh(r'(t + d) / v_c)

``a1 = 2 zeta / w`` and ``a2 = 1 / w^2`` the second-order response's inverse (what makes
the servo's shaft follow ``r`` rather than lag it), ``c`` its deadband (the friction the
loop's gain does not pass, pushed through in the direction of motion, smoothed over
:data:`FRICTION_SPEED`), ``d`` the dead time plus half a cycle (each goal holds for one
cycle).  Derivatives are central differences over :data:`SPAN` of the model's
feedforward (the adaptive term is not differentiated: it is a slow correction, its
frame-to-frame changes are noise), wider about a step in the path's speed
(:func:`step_spans`, found on the model's servo path before the run): the Euler sweep
turns at speed where its parts meet and starts at speed, which no servo follows; the
inverse of a step asks an impulse that saturates the motor and rings, while the wider
differences spread it over the acceleration the servo has, as much before the step as
after.  A path that starts at speed is run up to: the loop starts that half-width ahead
of the path (``preroll``; :func:`spm_mechanism.control.tracking.run` records those
cycles too, against the path's start).  The goal is written each cycle at the Profile
Velocity the run configured (its speed cap: a rectangular profile reaches each goal
within the cycle).

* the lead is not learnt (the closed loop's ``adapt_lead`` is off): the identified
  response and the run's lookahead set it;
* the load terms (:class:`spm_mechanism.identification.dynamics.LoadResponse`: gravity,
  springs, inertia) are added where their fit explained a fifth or more of the model's
  error in the data they came from (on the simulators none does: the simulated mechanism
  has no inertia or springs, and the kinematic model takes up its statics).
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spm_mechanism.control.adaptive import regressors, rotation
from spm_mechanism.control.closed_loop import ClosedLoop, Feedback
from spm_mechanism.control.tracking import FrameWatch, Setup

#: Half-width of the central differences that give the reference's speed and acceleration (s):
#: wide enough that a path's velocity steps (the Euler sweep turns at speed) ask the acceleration
#: the servo can give, not the impulse a sample step would.
SPAN = 0.01
#: The widest half-width (s) the differences take around a velocity step (:func:`step_spans`).
MAX_SPAN = 0.04
#: Grid (s) the path's servo angles are sampled on before the run to find its velocity steps.
SPAN_GRID = 0.001
#: Most samples of that grid (a longer path is sampled coarser: a 10-minute one every 3 ms).
SPAN_ROWS = 200_000
#: Speed (rad/s) over which the friction push changes sign: a reversal is not a jump of twice the deadband.
FRICTION_SPEED = 0.05
#: A load fit is used as feedforward when it takes at least this share off the model's rms error.
LOAD_USE = 0.2
#: Gain (1/s) of the integral on the shaft's own error (the reference where the servo was read, less the
#: read): what the inverse leaves (friction it misjudged, the load's droop, a lag off by a millisecond) is
#: taken up in a fifth of a second, well inside the servo's 5 Hz bandwidth.
SERVO_INTEGRAL = 5.0
#: Bound on that integral per servo (rad).
SERVO_INTEGRAL_LIMIT = math.radians(1.0)
#: Share of the shaft's lag behind the reference (its error along the reference's speed, over that speed) the
#: lead takes up per read (the loop's own delays, a dead time the excitation did not see); within
#: :data:`EXTRA_LEAD` s either way, and only while the reference moves faster than :data:`LEAD_MIN_SPEED`.
LEAD_GAIN = 0.03
EXTRA_LEAD = 0.01
LEAD_MIN_SPEED = 0.2


def step_spans(t: ArrayLike, theta: ArrayLike, span: float, accel: float, max_span: float = MAX_SPAN,
               least: float = 0.0) -> NDArray[np.float64]:  # fmt: skip
    """The central differences' half-width (s) at each time of ``t`` (uniform) along servo angles ``theta`` (N, 2).

    ``span`` where the path asks at most ``accel`` (rad/s^2) over ``span``; about a faster change
    of speed, a velocity step ``dv`` (a sweep turning at speed, a path starting at speed: no servo
    follows it), ``H = dv / accel`` (at least ``least``, at most ``max_span``) over the whole ``+-H`` around it, so
    the inverse spreads the step over what the servo can do, as much before it as after (the path
    ahead is known), instead of asking an impulse that saturates the motor and rings.  A path the
    servo can follow (retimed within its limits) keeps ``span`` everywhere.

    >>> t = np.arange(0.0, 1.0, 0.001)
    >>> ramp = np.stack([np.maximum(t - 0.5, 0.0) * 2.0, np.zeros_like(t)], axis=-1)  # 2 rad/s from t = 0.5 s
    >>> h = step_spans(t, ramp, 0.01, 100.0)
    >>> float(h[0]), round(float(h.max()), 3), bool(h[480] > 0.01), float(h[300])  # (it ends at speed: a step too)
    (0.01, 0.02, True, 0.01)
    """
    t = np.asarray(t, dtype=float)
    th = np.asarray(theta, dtype=float)
    out = np.full(len(t), float(span))
    if len(t) < 3 or not (accel > 0.0) or max_span <= span:
        return out
    f = lambda x: np.stack([np.interp(x, t, th[:, k]) for k in range(th.shape[1])], axis=-1)  # noqa: E731
    a = np.max(np.abs(f(t + span) - 2.0 * th + f(t - span)), axis=1) / (span * span)
    # the second difference over a velocity step dv peaks at dv / span where the step is
    need = np.where(a > accel, np.clip(np.maximum(a * span / accel, least), span, max_span), 0.0)
    if not need.any():
        return out
    # each step's half-width over the +-H around it: a running maximum over at most max_span either way (vectorised
    # over the path, so a noisy path with a step at every sample costs as little as a clean one)
    dt = float(t[1] - t[0])
    n = len(t)
    reach_n = min(int(math.ceil(max_span / dt)), n)  # (no further than the path: a max_span longer than it)
    for j in range(-reach_n, reach_n + 1):
        src = need[max(j, 0) : n + min(j, 0)]  # the step j samples away (later for j > 0)
        dst = out[max(-j, 0) : n + min(-j, 0)]
        reach = src >= j * dt if j >= 0 else src > -j * dt  # [step - H, step + H)
        np.maximum(dst, np.where(reach, src, 0.0), out=dst)
    return out


class DynamicClosedLoop(ClosedLoop):
    """:class:`ClosedLoop` with the identified servo response inverted as feedforward (see the module docstring)."""

    suffix = "+closed-loop+dynamics"

    def __init__(self, dynamics: Any, feedback: Feedback = Feedback(), span: float = SPAN,
                 max_span: float = MAX_SPAN) -> None:  # fmt: skip
        # the identified response sets the lead (plus the run's lookahead): learning it as well would
        # fight the inverse, which already removes the lag the lead learner sees
        super().__init__(dataclasses.replace(feedback, adapt_lead=False))
        if not (span > 0 and math.isfinite(span)):
            raise ValueError(f"feedforward span {span} s must be positive")
        if not (max_span > 0 and math.isfinite(max_span)):
            raise ValueError(f"feedforward max_span {max_span} s must be positive (at most span: never widened)")
        self.max_span = max_span
        sr = dynamics.servo
        self.dyn = dynamics
        self.span = span
        self._terms = [sr.lead_terms(k) for k in range(2)]
        self._deadband = [max(sr.deadband[k], 0.0) for k in range(2)]
        self.delay = max(max(sr.delay), 0.0)
        self.reach = 0.0  # set in begin: the dead time plus half a cycle
        self._span_t, self._span_h = [0.0], [span]  # set in begin: the differences' half-width along the path
        self.preroll = 0.0  # s the loop runs before the path starts (tracking.run): set in begin
        self.z = [0.0, 0.0]  # the integral on the shaft's error
        self.extra = 0.0  # lead learnt from the shaft's reads (s)
        self._read: tuple[float, float, float] | None = None
        load = dynamics.load
        self._load_w = None
        if load is not None and load.rms_after <= (1.0 - LOAD_USE) * load.rms_before:
            self._load_w = np.asarray(load.coef, dtype=float)

    def begin(self, setup: Setup, q0_start: Sequence[float]) -> tuple[float, float]:
        from spm_mechanism.control.limits import ramp_acceleration, ramp_lag, servo_path

        g = super().begin(setup, q0_start)
        self.reach = self.delay + 0.5 * setup.period
        # the path's velocity steps, found before the run on the model's servo path (the chassis standing still):
        # the acceleration the identified response leaves behind the speed cap (as limits.response_limits has it)
        sr = self.dyn.servo
        a1 = ramp_lag(sr)
        accel = ramp_acceleration(sr, min(self.fb.max_velocity, max(sr.velocity_limit)))
        # (a long path on a coarser grid: at most SPAN_ROWS samples)
        t, th = servo_path(setup.path, setup.model, dt=max(SPAN_GRID, setup.duration / SPAN_ROWS), project=False)
        # at least half the servo's ramp lag: a step narrower than that the servo's own response spreads anyway
        # (measured on the simulators: a half-width of dv / accel alone left the 8 s sweep's steps, 12 ms, ringing)
        if math.isfinite(accel):
            h = step_spans(t, th, self.span, accel, self.max_span, least=0.5 * a1)
        else:
            h = np.full(len(t), self.span)
        self._span_t, self._span_h = t.tolist(), h.tolist()
        # a path that starts at speed is a velocity step at its start: spread it as the others, from before the start
        self.preroll = self._span_h[0] + self.reach if self._span_h[0] > self.span else 0.0
        return g

    def widened(self) -> float:
        """How long (s) of the path the differences are wider than ``span`` (about its velocity steps)."""
        t = self._span_t
        return float(np.mean(np.asarray(self._span_h) > self.span)) * (t[-1] - t[0])

    def _span_at(self, at: float) -> float:
        i = bisect.bisect_right(self._span_t, at) - 1
        return self._span_h[min(max(i, 0), len(self._span_h) - 1)]

    def _feedforward(self, s: Setup, at: float) -> tuple[float, float]:
        """The model's servo angles for the desired orientation at ``at`` s (the load terms added where used)."""
        qd = s.desired(at)
        g = s.predict_one(*s.q01(qd, self._q0))
        if self._load_w is None:
            return g
        lc = self._load(s, g, qd, at)
        return g[0] + lc[0], g[1] + lc[1]

    def _load(self, s: Setup, g: Sequence[float], qd: Sequence[float], tc: float) -> tuple[float, float]:
        """The load terms' servo-space correction at the pose ``g`` about to be commanded."""
        from spm_mechanism.identification.dynamics import load_regressors

        h = 0.01
        ra = s.predict_one(*s.q01(s.desired(tc + h), self._q0))
        rb = s.predict_one(*s.q01(s.desired(tc - h), self._q0))
        acc = [(ra[k] - 2.0 * g[k] + rb[k]) / (h * h) for k in range(2)]
        X = load_regressors([g], [rotation(qd)], self._g_hat, [acc])[0]
        v = X @ self._load_w
        return float(v[0]), float(v[1])

    def command(self, tc: float, now: float, watch: FrameWatch) -> tuple[float, float]:
        s = self._s
        assert s is not None
        self._watch = watch
        if watch.chassis is not None:
            self._q0 = list(watch.chassis)
        if watch.fresh is not None:
            self._learn(s, watch.fresh, watch.captured, now - tc)
        if watch.untracked:
            self.held += 1
            if self.fb.hold_command:
                return self.cmd[0], self.cmd[1]
        b = self.b
        if self._read is not None:
            self._servo_feedback(s, tc, now)
        at = tc + self.lead + self.reach + self.extra
        h = self._span_at(at)
        g0, ga, gb = self._feedforward(s, at), self._feedforward(s, at + h), self._feedforward(s, at - h)
        if self.sag is not None:
            self.b = b = list(self.sag.predict(regressors(g0, rotation(s.desired(at)), self._g_hat)))
        want = []
        for k in range(2):
            a1, a2 = self._terms[k]
            v = (ga[k] - gb[k]) / (2.0 * h)
            a = (ga[k] - 2.0 * g0[k] + gb[k]) / (h * h)
            u = g0[k] + b[k] + self.p_term[k] + a1 * v + a2 * a + self._deadband[k] * math.tanh(v / FRICTION_SPEED)
            want.append(u + self.z[k])
        c, was_clipped = s.clip(want)
        self.clipped += was_clipped
        self.cmd = [c[0], c[1]]
        return c[0], c[1]

    def _servo_feedback(self, s: Setup, tc: float, now: float) -> None:
        """The shaft's own error where it was last read (against the reference then, on the path's time): its
        integral, and the lead it asks for along the reference's speed."""
        assert self._read is not None
        t_read, x0, x1 = self._read
        tr = t_read - (now - tc)
        g, ga, gb = self._feedforward(s, tr), self._feedforward(s, tr + 0.005), self._feedforward(s, tr - 0.005)
        lim, gain = SERVO_INTEGRAL_LIMIT, SERVO_INTEGRAL * s.period
        ev = vv = 0.0
        for k, x in enumerate((x0, x1)):
            e = g[k] + self.b[k] + self.p_term[k] - x
            self.z[k] = min(max(self.z[k] + gain * e, -lim), lim)
            v = (ga[k] - gb[k]) / 0.01
            ev += e * v
            vv += v * v
        if vv > LEAD_MIN_SPEED**2:
            self.extra = min(max(self.extra + LEAD_GAIN * ev / vv, -EXTRA_LEAD), EXTRA_LEAD)

    def servo_state(self, t: float, pos: Sequence[float]) -> None:
        super().servo_state(t, pos)
        self._read = (t, float(pos[0]), float(pos[1]))

    def report(self) -> dict[str, Any]:
        out = super().report()
        out["closed_loop"].update({
            "dynamics": True, "reach_ms": self.reach * 1e3, "span_ms": self.span * 1e3,
            "widened_span_s": self.widened(), "max_span_ms": max(self._span_h) * 1e3, "preroll_ms": self.preroll * 1e3,
            "lead_terms_ms": [[a1 * 1e3, math.sqrt(a2) * 1e3] for a1, a2 in self._terms],
            "deadband_deg": [math.degrees(v) for v in self._deadband], "servo_integral_deg": [math.degrees(v) for v in self.z],
            "extra_lead_ms": self.extra * 1e3,
            "load_feedforward": self._load_w is not None,
        })  # fmt: skip
        return out
