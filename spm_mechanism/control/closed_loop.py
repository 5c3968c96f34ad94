"""Closed-loop tracking under load: mocap feedback on top of the model's feedforward.

A policy (:class:`ClosedLoop`) for the one control loop :func:`spm_mechanism.control.tracking.run`
(1 kHz is fine).  Each cycle commands::

    theta_cmd = theta_ff(t + lead) + b(theta_ff(t + lead), P_d(t + lead))

``theta_ff`` is the model's inverse of the desired plate orientation (the open loop's
command, :func:`spm_mechanism.control.tracking.track`).  ``b`` is the adaptive term: for every new
valid mocap frame, the model's error where the plate was when the frame was captured,

    d = theta_servo(t_capture) - model^-1(Q01_measured)    (~ -J^+ log(P_m F(theta)^T)),

an error on SO(3) (the model's inverse sees the whole measured rotation, not Euler
angles) and free of the servos' lag (both sides describe the same instant; the servo
angles are interpolated between the loop's reads to the frame's capture time, which the
frame's own timestamp gives, so latency and a loaded machine's late arrivals drop out).
With ``adaptive="sag"`` (the default) ``b`` is a recursive least-squares fit of ``d``
on the compliance model's gravity regressors (:mod:`spm_mechanism.control.adaptive`: payload,
disturbance torque and offsets, 14 numbers, forgetting with time constant ``tau``),
evaluated at the pose about to be commanded: on a fast trajectory the correction is the
one for where the plate is going, not a low-passed copy of where it was.
``adaptive="offset"`` low-passes ``d`` into one offset instead,
``b += (1 - exp(-dt / tau)) (d - b)``.  Neither acts on the servos' dynamics, so a step
does not overshoot.

``lead`` starts at the run's ``lookahead`` and, with ``adapt_lead``, is learnt: the part
of the pointing error at capture time ``J^+ log(P_d P_m^T)`` along the reference's
servo-space velocity is a lag (the servos' response, the bus, the loop's hold between
cycles), and the lead moves by a fraction of it per frame.  A proportional term ``kp``
on the same error (off by default) can be added where the servos lag more.

Servo limits clip the command; a velocity cap limits its change per cycle.  A lost mocap
frame (a body untracked, or a frame number skipped) is counted and holds the learnt
correction (or, with ``hold_command``, the whole last command) until tracking is back;
no valid frame for more than ``max_gap`` s stops the motion with a
:class:`~spm_mechanism.control.rig_io.ControlError` (the driver then turns the torque off).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from spm_mechanism.control.adaptive import SagEstimator, regressors, rotation, servo_error
from spm_mechanism.control.rig_io import ControlError, MocapLike, ServoLike, _arrival, _frame_quats
from spm_mechanism.control.tracking import FrameWatch, Setup, TrackResult, _qmul, _stats_dict, run
from spm_mechanism.control.trajectory import Trajectory, project_trajectory
from spm_mechanism.kinematics.rotations import quat_to_matrix

# (the names after track_closed were importable from here before the split; they stay)
__all__ = ["ClosedLoop", "Feedback", "gravity_in_chassis", "track_closed", "ControlError", "MocapLike", "ServoLike",
           "TrackResult", "Trajectory", "project_trajectory", "_arrival", "_frame_quats", "_qmul", "_stats_dict"]


@dataclass(frozen=True, slots=True)
class Feedback:
    """Closed-loop settings.

    Attributes
    ----------
    tau : float
        Time constant (s) of the adaptive term's memory.
    adaptive : str
        ``"sag"`` (default): the model's error learnt per pose by recursive least squares
        on the compliance model's gravity regressors (:mod:`spm_mechanism.control.adaptive`) and
        evaluated at the pose being commanded; ``"offset"``: one low-passed servo offset
        (the error where the plate is now).
    up : str
        The mocap world's up axis (``"y"``, Motive's default; ``"z"``, ``"-x"``, ...): gravity's
        direction for ``"sag"``.
    adapt_lead : bool
        Learn the command's lead (starting from the run's ``lookahead``): from every frame,
        the part of the plate's error along the reference's velocity is a lag, and the lead
        moves by ``lead_gain`` of it (while the reference moves faster than
        ``lead_min_speed`` rad/s and slower than half ``max_velocity``, so a step teaches
        nothing), within ``[0, max_lead]`` s.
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

    tau: float = 2.0
    kp: float = 0.0
    kp_limit_deg: float = 1.0
    max_velocity: float = math.radians(240.0)
    max_gap: float = 0.25
    latency: float = 0.002
    hold_command: bool = False
    adaptive: str = "sag"
    up: str = "y"
    adapt_lead: bool = True
    lead_gain: float = 0.02
    lead_min_speed: float = 0.1
    max_lead: float = 0.1

    def __post_init__(self) -> None:
        for name in ("tau", "max_velocity", "max_gap", "lead_min_speed", "max_lead"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"closed-loop {name} = {v} must be positive")
        if self.adaptive not in ("sag", "offset"):
            raise ValueError(f"closed-loop adaptive {self.adaptive!r}: expected sag or offset")
        if self.up.lstrip("+-") not in ("x", "y", "z") or len(self.up) > 2:
            raise ValueError(f"closed-loop up axis {self.up!r}: expected x, y or z, optionally signed")
        if not (self.lead_gain >= 0 and math.isfinite(self.lead_gain)):
            raise ValueError(f"closed-loop lead_gain {self.lead_gain} must be >= 0")
        if not (self.kp >= 0 and self.latency >= 0 and self.kp_limit_deg >= 0):
            raise ValueError(f"closed-loop kp {self.kp}, kp_limit_deg {self.kp_limit_deg}, latency {self.latency} must be >= 0")


def gravity_in_chassis(q_world: Sequence[float], up: str = "y") -> list[float]:
    """Gravity's unit direction in the chassis frame, given the chassis frame in the world (quaternion) and its up axis."""
    axis = np.zeros(3)
    axis["xyz".index(up[-1])] = -1.0 if up.startswith("-") else 1.0
    return (quat_to_matrix(np.asarray(q_world, dtype=float)).T @ -axis).tolist()


class ClosedLoop:
    """The closed-loop policy for :func:`spm_mechanism.control.tracking.run` (see the module docstring)."""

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
        self.sag: SagEstimator | None = None
        self._g_hat = [0.0, 0.0, -1.0]
        self.lead = 0.0

    def begin(self, setup: Setup, q0_start: Sequence[float]) -> tuple[float, float]:
        self._s = setup
        self._q0 = list(q0_start)
        self.lead = setup.lookahead
        g, _ = setup.goal(setup.desired(setup.lookahead), q0_start)
        self.cmd = [g[0], g[1]]
        self._step_max = self.fb.max_velocity * setup.period
        self._kp_lim = math.radians(self.fb.kp_limit_deg)
        if self.fb.adaptive == "sag":
            self.sag = SagEstimator(self.fb.tau)
            self._g_hat = gravity_in_chassis(setup.q_world, self.fb.up)
        return g

    def command(self, tc: float, now: float, watch: FrameWatch) -> tuple[float, float]:
        s, fb, b, cmd = self._s, self.fb, self.b, self.cmd
        assert s is not None
        self._watch = watch
        if watch.chassis is not None:
            self._q0 = list(watch.chassis)
        quats = watch.fresh
        if quats is not None:
            self._learn(s, quats, watch.captured, now - tc)
        hold = watch.untracked
        if hold:
            self.held += 1
        if not (hold and fb.hold_command):
            qd = s.desired(tc + self.lead)
            g = s.predict_one(*s.q01(qd, self._q0))
            if self.sag is not None:
                self.b = b = list(self.sag.predict(regressors(g, rotation(qd), self._g_hat)))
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

    def _learn(self, s: Setup, quats: tuple[np.ndarray, np.ndarray], captured: float, t0: float) -> None:
        """One new mocap frame: the model's error where the plate was when it was captured."""
        fb = self.fb
        # the frame's own chassis for the plate it saw (the noise of the pair, not a smoothed chassis against a raw plate)
        c = quats[0].tolist()
        q01 = _qmul((c[0], -c[1], -c[2], -c[3]), quats[1].tolist())
        q0 = self._q0
        th_m = s.predict_one(*q01)
        th_s = _servo_at(self.history, captured)
        if th_s is not None:
            last = self._last_frame_t
            dt = s.period if last is None else max(captured - last, 1e-4)
            d = (th_s[0] - th_m[0], th_s[1] - th_m[1])
            if self.sag is not None:
                self.sag.update(regressors(th_s, rotation(s.plate(q01)), self._g_hat), d, dt)
            else:
                alpha = 1.0 - math.exp(-dt / fb.tau)
                for k in range(2):
                    self.b[k] += alpha * (d[k] - self.b[k])
            self.used += 1
        self._last_frame_t = captured
        if fb.kp > 0.0 or fb.adapt_lead:
            tf = captured - t0
            e = servo_error(th_m, s.desired(tf), s.plate(q01))  # what the plate missed by, in servo space
            if fb.kp > 0.0:
                lim = self._kp_lim
                self.p_term = [min(max(fb.kp * v, -lim), lim) for v in e]
            if fb.adapt_lead:
                # the plate lags by L where e = L dr/dt: move the lead by a fraction of L
                h = 0.01
                ra = s.predict_one(*s.q01(s.desired(tf + h), q0))
                rb = s.predict_one(*s.q01(s.desired(tf - h), q0))
                v = ((ra[0] - rb[0]) / (2 * h), (ra[1] - rb[1]) / (2 * h))
                vv = v[0] * v[0] + v[1] * v[1]
                # only while the reference is one the servos can follow (not a step)
                if fb.lead_min_speed**2 < vv < (0.5 * fb.max_velocity) ** 2:
                    lag = (e[0] * v[0] + e[1] * v[1]) / vv
                    if abs(lag) < fb.max_lead:
                        self.lead = min(max(self.lead + fb.lead_gain * lag, 0.0), fb.max_lead)

    def servo_state(self, t: float, pos: Sequence[float]) -> None:
        self.history.append((t, float(pos[0]), float(pos[1])))

    def report(self) -> dict[str, Any]:
        fb, w = self.fb, self._watch
        return {"closed_loop": {
            "frames_used": self.used, "frames_lost": w.lost if w else 0, "longest_gap_ms": w.longest_gap * 1e3 if w else 0.0,
            "held_cycles": self.held, "velocity_capped": self.capped, "adaptive_deg": [math.degrees(v) for v in self.b],
            "tau_s": fb.tau, "kp": fb.kp, "max_gap_s": fb.max_gap, "adaptive": fb.adaptive,
            "lead_ms": self.lead * 1e3,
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
