"""Closed-loop tracking under load: mocap feedback on top of the model's feedforward.

Each cycle (at the loop rate, 1 kHz is fine) commands::

    theta_cmd = theta_ff(t + lookahead) + b

``theta_ff`` is the model's inverse of the desired plate orientation (the open-loop
command of :func:`spm_mechanism.control.track`).  ``b`` is the adaptive term, updated at
the mocap rate: for every new valid frame, the orientation error between where the
model puts the plate for the servos' present angles and where mocap sees it, taken into
servo space through the model's inverse,

    d = theta_servo(t_frame) - model^-1(Q01_measured)    (~ J^+ log(F(theta) P_m^T)),

an error on SO(3) (the model's inverse sees the whole measured rotation, not Euler
angles) and free of the servos' lag (both sides describe the same instant).  ``b``
integrates it, ``b += (1 - exp(-dt / tau)) (d - b)``: it learns the slowly varying error
(a payload's sag, the model's own error, a slow disturbance torque) and leaves the
servo's dynamics alone, so a step does not overshoot.  A proportional term on the
pointing error ``J^+ log(P_d P_m^T)`` (``kp``, off by default) can be added where the
servos lag.

Servo limits clip the command; a velocity cap limits its change per cycle.  A lost
mocap frame (a body untracked, or a frame number skipped) is counted and holds the last
correction (or, with ``hold_command``, the whole last command) until tracking is back; no valid frame for more than ``max_gap`` s stops the motion with a
:class:`~spm_mechanism.control.ControlError` (the driver then turns the torque off).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from spm_mechanism.rig_io import ControlError, MocapLike, ServoLike
from spm_mechanism.tracking import FrameWatch, Setup, TrackResult, _qmul, run
from spm_mechanism.trajectory import Trajectory

__all__ = ["ClosedLoop", "ControlError", "Feedback", "track_closed"]


@dataclass(frozen=True, slots=True)
class Feedback:
    """Closed-loop settings.

    Attributes
    ----------
    tau : float
        Time constant (s) of the adaptive term.
    kp : float
        Gain of the proportional SO(3) term (0: off).
    kp_limit_deg : float
        Bound on the proportional term per servo.
    max_velocity : float
        Velocity cap on the command, rad/s.
    max_gap : float
        Longest run without a valid mocap frame before motion stops, s.
    hold_command : bool
        While the plate is untracked, hold the whole last command (True), or only the
        feedback's part of it and let the feedforward go on (False, the default: a
        stalled command during a fast move costs more than a stale correction).
    latency : float
        Mocap latency (s) assumed for frames without a timestamp: the servo angles
        compared with a frame are those this long before its arrival.
    """

    tau: float = 0.15
    kp: float = 0.0
    kp_limit_deg: float = 1.0
    max_velocity: float = math.radians(240.0)
    max_gap: float = 0.25
    latency: float = 0.002
    hold_command: bool = False

    def __post_init__(self) -> None:
        for name in ("tau", "max_velocity", "max_gap"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"closed-loop {name} = {v} must be positive")
        if not (self.kp >= 0 and self.latency >= 0 and self.kp_limit_deg >= 0):
            raise ValueError(f"closed-loop kp {self.kp}, kp_limit_deg {self.kp_limit_deg}, latency {self.latency} must be >= 0")


def _pinv_jacobian(t1: float, t2: float) -> np.ndarray:
    from spm_mechanism import kinematics

    J = kinematics.jacobian(t1, t2)
    return np.linalg.solve(J.T @ J, J.T)


class ClosedLoop:
    """The closed-loop policy for :func:`spm_mechanism.tracking.run` (see the module docstring)."""

    suffix = "+closed-loop"

    def __init__(self, feedback: Feedback = Feedback()) -> None:
        self.fb = feedback
        self.clipped = self.capped = self.held = self.used = 0
        self.b = [0.0, 0.0]
        self.p_term = [0.0, 0.0]
        self.cmd = [0.0, 0.0]
        self.history: deque[tuple[float, float, float]] = deque(maxlen=256)
        self._s: Setup | None = None
        self._q0: list[float] = [1.0, 0.0, 0.0, 0.0]
        self._last_frame_t: float | None = None
        self._watch: FrameWatch | None = None

    def begin(self, setup: Setup, q0_start: Sequence[float]) -> tuple[float, float]:
        self._s = setup
        self._q0 = list(q0_start)
        g, _ = setup.goal(setup.desired(setup.lookahead), q0_start)
        self.cmd = [g[0], g[1]]
        self._step_max = self.fb.max_velocity * setup.period
        self._kp_lim = math.radians(self.fb.kp_limit_deg)
        return g

    def command(self, tc: float, now: float, watch: FrameWatch) -> tuple[float, float]:
        s, fb, b, cmd = self._s, self.fb, self.b, self.cmd
        assert s is not None
        self._watch = watch
        t0 = now - tc
        quats = watch.fresh
        if quats is not None:
            q0 = self._q0 = quats[0].tolist()
            q1 = quats[1].tolist()
            captured = watch.captured
            w, x, y, z = _qmul((q0[0], -q0[1], -q0[2], -q0[3]), q1)
            th_m = s.predict_one(w, x, y, z)
            th_s = _servo_at(self.history, captured)
            if th_s is not None:
                last = self._last_frame_t
                dt = s.period if last is None else max(captured - last, 1e-4)
                alpha = 1.0 - math.exp(-dt / fb.tau)
                for k in range(2):
                    b[k] += alpha * ((th_s[k] - th_m[k]) - b[k])
                self.used += 1
            self._last_frame_t = captured
            if fb.kp > 0.0:
                self.p_term = _proportional(s, s.desired(captured - t0), (w, x, y, z), cmd, fb.kp, self._kp_lim)
        hold = watch.untracked
        if hold:
            self.held += 1
        if not (hold and fb.hold_command):
            g = s.predict_one(*s.q01(s.desired(tc + s.lookahead), self._q0))
            want = [g[0] + b[0] + self.p_term[0], g[1] + b[1] + self.p_term[1]]
            c, was_clipped = s.clip(want)
            self.clipped += was_clipped
            want = [c[0], c[1]]
            for k in range(2):
                dlt = want[k] - cmd[k]
                if abs(dlt) > self._step_max:
                    want[k] = cmd[k] + math.copysign(self._step_max, dlt)
                    self.capped += 1
            self.cmd = cmd = want
        return cmd[0], cmd[1]

    def servo_state(self, t: float, pos: Sequence[float]) -> None:
        self.history.append((t, float(pos[0]), float(pos[1])))

    def report(self) -> dict[str, Any]:
        fb, w = self.fb, self._watch
        return {"closed_loop": {
            "frames_used": self.used, "frames_lost": w.lost if w else 0, "longest_gap_ms": w.longest_gap * 1e3 if w else 0.0,
            "held_cycles": self.held, "velocity_capped": self.capped, "adaptive_deg": [math.degrees(v) for v in self.b],
            "tau_s": fb.tau, "kp": fb.kp, "max_gap_s": fb.max_gap,
        }}  # fmt: skip


def track_closed(
    servos: ServoLike,
    mocap: MocapLike,
    model: Any,
    traj: Trajectory,
    *,
    rate: float = 200.0,
    settle: float = 1.0,
    limits: Sequence[tuple[float, float]] | None = None,
    lookahead: float = 0.0,
    feedback: Feedback = Feedback(),
    on_progress: Callable[[float], None] | None = None,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> TrackResult:
    """Closed-loop tracking of ``traj`` (see the module docstring); same record as ``control.track``.

    ``result.io["closed_loop"]`` holds the feedback counters: frames used, frames lost,
    longest gap, the final adaptive term (deg), commands held and velocity-capped.
    """
    return run(servos, mocap, model, traj, ClosedLoop(feedback), rate=rate, settle=settle, limits=limits,
               lookahead=lookahead, max_gap=feedback.max_gap, latency=feedback.latency, on_progress=on_progress,
               clock=clock, sleep=sleep)  # fmt: skip


def _servo_at(history: deque[tuple[float, float, float]], t: float) -> tuple[float, float] | None:
    """Servo angles at time ``t``, linearly between the readings around it (None if none yet)."""
    if not history:
        return None
    prev = None
    for rec in reversed(history):
        if rec[0] <= t:
            if prev is None:
                return rec[1], rec[2]
            a = (t - rec[0]) / max(prev[0] - rec[0], 1e-9)
            return rec[1] + a * (prev[1] - rec[1]), rec[2] + a * (prev[2] - rec[2])
        prev = rec
    return history[0][1], history[0][2]


def _proportional(s: Setup, qd: Sequence[float], q01: Sequence[float], cmd: Sequence[float], kp: float,
                  limit: float) -> list[float]:  # fmt: skip
    """``kp J^+ log(P_d P_m^T)`` per servo, bounded by ``limit`` (rad)."""
    pm = s.plate(q01)  # measured plate in the chassis frame
    w, x, y, z = _qmul(qd, (pm[0], -pm[1], -pm[2], -pm[3]))
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    ang = 2.0 * math.atan2(s, w)
    e = np.zeros(3) if s < 1e-12 else np.array([x, y, z]) * (ang / s)
    d = kp * (_pinv_jacobian(cmd[0], cmd[1]) @ e)
    return [min(max(float(v), -limit), limit) for v in d]
