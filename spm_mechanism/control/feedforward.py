"""The identified dynamics as feedforward under the closed loop: goals ahead, with the speed to reach them.

A position-mode servo given a new goal every cycle jumps to it as fast as it can and
waits for the next: on a fast path the plate moves in steps, lags by a part of a cycle,
and a late cycle (a loaded machine) leaves the servo standing while the path runs on; at
the servos' top speed nothing makes that up.  :class:`DynamicClosedLoop` uses the servo
response identified from an excitation run
(:class:`spm_mechanism.identification.dynamics.ServoResponse`) instead:

* the reference ``r`` is the closed loop's command (the model's feedforward, the adaptive
  sag term, the learnt lead; :class:`spm_mechanism.control.closed_loop.ClosedLoop`) for
  ``reach = delay + time_constant`` ahead: the servo's dead time and lag are led (a lead
  filter per servo, from its own identified figures);
* each cycle commands a speed, the reference's over the next cycle plus what closes the
  servo's error in :data:`CORRECTION` cycles, ``w = (r(t + h) - r(t)) / h + (r(t) -
  theta_now) / (CORRECTION h)``, and a goal ``horizon`` ahead at that speed, written
  together (Profile Velocity and Goal Position in one packet,
  :meth:`spm_mechanism.hardware.servo.ServoPair.write_profile_positions`): the servo
  moves continuously along the path at the speed that meets it and keeps moving through
  a late cycle.  Speeds are capped at the identified speed limit and the loop's
  ``max_velocity``;
* the lead is not learnt (the closed loop's ``adapt_lead`` is off): the identified response
  and the run's lookahead set it;
* the load terms (:class:`spm_mechanism.identification.dynamics.LoadResponse`: gravity,
  springs, inertia) are added where their fit explained a fifth or more of the model's
  error in the data they came from (on the simulators none does: the simulated mechanism
  has no inertia or springs, and the kinematic model takes up its statics).

``theta_now`` is the last read position carried forward at the speed last commanded, up
to the goal it was heading for.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from spm_mechanism.control.adaptive import regressors, rotation
from spm_mechanism.control.closed_loop import ClosedLoop, Feedback
from spm_mechanism.control.tracking import FrameWatch, Setup

#: How long the servo keeps going on one command (s): its goal is this far ahead at the commanded
#: speed, so a cycle up to this late does not stop it (loops on this 2-core machine under load
#: were seen 33 ms late).  The price: a loop that dies lets the servo run on this long (11 deg at
#: top speed) before it stops at that goal.  Chosen, not tuned: the speed law does not depend on it.
HORIZON = 0.04
#: Cycles in which the commanded speed closes the servo's error (1 would be deadbeat, and pass on
#: every 0.088 deg tick of the reads as a speed change).
CORRECTION = 2.0
#: A load fit is used as feedforward when it takes at least this share off the model's rms error.
LOAD_USE = 0.2


class DynamicClosedLoop(ClosedLoop):
    """:class:`ClosedLoop` with the identified dynamics as feedforward (see the module docstring)."""

    suffix = "+closed-loop+dynamics"

    def __init__(self, dynamics: Any, feedback: Feedback = Feedback(), horizon: float = HORIZON) -> None:
        # the identified dead time and lag set the lead (plus the run's lookahead): learning it as well
        # made the retimed 2 s sweep's error vary from run to run between 0.23 and 0.54 deg, 0.24-0.25 without
        super().__init__(dataclasses.replace(feedback, adapt_lead=False))
        if not (horizon > 0 and math.isfinite(horizon)):
            raise ValueError(f"feedforward horizon {horizon} s must be positive")
        sr = dynamics.servo
        self.dyn = dynamics
        self.horizon = horizon
        self._lag = [max(sr.time_constant[k], 0.0) for k in range(2)]
        self.reach = max(sr.delay) + max(self._lag)
        self._vcap = [min(sr.velocity_limit[k], feedback.max_velocity) for k in range(2)]
        load = dynamics.load
        self._load_w = None
        if load is not None and load.rms_after <= (1.0 - LOAD_USE) * load.rms_before:
            self._load_w = np.asarray(load.coef, dtype=float)
        self.speeds: tuple[float, float] | None = None
        self._goal = (0.0, 0.0)
        self._read: tuple[float, float, float] | None = None
        self._speed_t = 0.0

    def begin(self, setup: Setup, q0_start: Sequence[float]) -> tuple[float, float]:
        g = super().begin(setup, q0_start)
        self.speeds = None  # the settle move goes at the configured profile
        self._goal = g
        return g

    def _now(self, now: float) -> tuple[float, float]:
        """Where the servos are at ``now``: the last read, carried on towards the goal at the last speed."""
        if self._read is None:
            return self._goal
        t, p0, p1 = self._read
        out = []
        for k, p in enumerate((p0, p1)):
            if self.speeds is None:
                out.append(p)
                continue
            step = self.speeds[k] * max(now - t, 0.0)
            gap = self._goal[k] - p
            out.append(p + math.copysign(min(step, abs(gap)), gap))
        return out[0], out[1]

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

    def _want(self, s: Setup, at: float) -> tuple[float, float]:
        """The closed loop's command for the desired orientation at ``at`` s: model, adaptive term, load terms."""
        qd = s.desired(at)
        g = s.predict_one(*s.q01(qd, self._q0))
        b = self.b
        if self.sag is not None:
            b = self.sag.predict(regressors(g, rotation(qd), self._g_hat))
        want = (g[0] + b[0] + self.p_term[0], g[1] + b[1] + self.p_term[1])
        if self._load_w is not None:
            lc = self._load(s, g, qd, at)
            want = (want[0] + lc[0], want[1] + lc[1])
        return want

    def command(self, tc: float, now: float, watch: FrameWatch) -> tuple[float, float]:
        s, fb = self._s, self.fb
        assert s is not None
        self._watch = watch
        if watch.fresh is not None:
            self._learn(s, watch.fresh, watch.captured, now - tc)
        if watch.untracked:
            self.held += 1
            if fb.hold_command:
                return self._goal
        h = s.period
        at = tc + self.lead + self.reach
        r0, r1 = self._want(s, at), self._want(s, at + h)
        if self.sag is not None:
            self.b = list(self.sag.predict(regressors(r0, rotation(s.desired(at)), self._g_hat)))
        pos = self._now(now)
        goal, speeds = [], []
        for k in range(2):
            # the reference's speed over the next cycle, and what closes the servo's error in CORRECTION cycles
            w = (r1[k] - r0[k]) / h + (r0[k] - pos[k]) / (CORRECTION * h)
            speed = abs(w)
            if speed > self._vcap[k]:
                speed = self._vcap[k]
                self.capped += 1
            goal.append(pos[k] + math.copysign(speed * self.horizon, w))
            speeds.append(speed)
        c, was_clipped = s.clip(goal)
        self.clipped += was_clipped
        self.speeds = (speeds[0], speeds[1])
        self._goal = self.cmd = (c[0], c[1])
        return c[0], c[1]

    def servo_state(self, t: float, pos: Sequence[float]) -> None:
        super().servo_state(t, pos)
        self._read = (t, float(pos[0]), float(pos[1]))

    def report(self) -> dict[str, Any]:
        out = super().report()
        out["closed_loop"].update({"dynamics": True, "reach_ms": self.reach * 1e3, "horizon_ms": self.horizon * 1e3,
                                   "load_feedforward": self._load_w is not None})  # fmt: skip
        return out
