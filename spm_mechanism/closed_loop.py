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

from spm_mechanism import looptimer
from spm_mechanism.control import (
    ControlError,
    ServoLike,
    MocapLike,
    TrackResult,
    Trajectory,
    _arrival,
    _frame_quats,
    _qmul,
    _stats_dict,
    project_trajectory,
)
from spm_mechanism.rotations import quat_from_matrix, quat_to_matrix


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
    if rate <= 0 or not math.isfinite(rate):
        raise ValueError(f"loop rate {rate} Hz must be positive")
    if not (lookahead >= 0.0 and math.isfinite(lookahead)):
        raise ValueError(f"lookahead {lookahead} s must be >= 0")
    fb = feedback
    period = 1.0 / rate
    proj, flags, dist = project_trajectory(traj)
    qd_path = proj._q.tolist()
    A, B = model.frames.chassis, model.frames.plate
    qA = tuple(float(v) for v in quat_from_matrix(A))
    qB = tuple(float(v) for v in quat_from_matrix(B))
    qBc = (qB[0], -qB[1], -qB[2], -qB[3])
    first = None
    t_wait = clock()
    while first is None:
        frame = mocap.wait_frame(fb.max_gap)
        first = _frame_quats(frame)
        if first is None and clock() - t_wait > fb.max_gap:
            raise ControlError(f"no valid chassis and plate frame from mocap in {fb.max_gap:.2f} s")
    q0_start = tuple(float(v) for v in first[0])
    q_world = _qmul(q0_start, (qA[0], -qA[1], -qA[2], -qA[3]))
    lims = None if limits is None else [(float(lo), float(hi)) for lo, hi in limits]
    predict_one = model.predict_one
    index_at = proj.index_at

    def desired(tc: float) -> tuple[float, float, float, float]:
        i, a = index_at(tc)
        p, q = qd_path[i], qd_path[i + 1]
        b = 1.0 - a
        w, x, y, z = b * p[0] + a * q[0], b * p[1] + a * q[1], b * p[2] + a * q[2], b * p[3] + a * q[3]
        n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
        return w * n, x * n, y * n, z * n

    def ff(qd: Sequence[float], q0: Sequence[float]) -> tuple[float, float]:
        q1d = _qmul(_qmul(q_world, qd), qB)
        return predict_one(*_qmul((q0[0], -q0[1], -q0[2], -q0[3]), q1d))

    servos.configure(mode="position")
    servos.enable()
    cmd = list(ff(desired(lookahead), q0_start))
    if lims is not None:
        cmd = [min(max(cmd[k], lims[k][0]), lims[k][1]) for k in range(2)]
    servos.write_positions(*cmd)
    t_settle = clock()
    history: deque[tuple[float, float, float]] = deque(maxlen=256)
    while clock() - t_settle < settle:
        pos, _ = servos.read_state()
        history.append((clock(), float(pos[0]), float(pos[1])))
        sleep(0.01)

    n_max = int(math.ceil(traj.duration * rate)) + 2
    T, W = [0.0] * n_max, [0.0] * n_max
    G: list[tuple[float, float]] = [(0.0, 0.0)] * n_max
    S: list[tuple[float, float]] = [(0.0, 0.0)] * n_max
    QD: list[tuple[float, float, float, float]] = [(1.0, 0.0, 0.0, 0.0)] * n_max
    Q0a: list[Any] = [None] * n_max
    Q1a: list[Any] = [None] * n_max
    Jn = [0] * n_max
    b = [0.0, 0.0]
    p_term = [0.0, 0.0]
    clipped = capped = held = used = lost = 0
    longest_gap = 0.0
    last_fn: int | None = None
    last_frame_t: float | None = None
    q0 = list(q0_start)
    timer = looptimer.for_loop(period, clock, sleep, n_max)
    t0 = timer.start()
    last_ok = t0
    n = 0
    step_max = fb.max_velocity * period
    kp_lim = math.radians(fb.kp_limit_deg)
    hold = False
    offset = math.inf
    while n < n_max:
        start = timer.wait()
        tc = start - t0
        if tc > traj.duration:
            break
        frame = mocap.latest()
        fn = getattr(frame, "frame_number", None)
        quats = None
        if frame is not None and fn != last_fn:
            if last_fn is not None and fn is not None and fn > last_fn + 1:
                lost += fn - last_fn - 1  # datagrams that never came
            last_fn = fn
            quats = _frame_quats(frame)
            if quats is None:
                lost += 1
                hold = True
            else:
                hold = False
                arrival = _arrival(frame, clock)
                # capture time: the frame's own timestamp on our clock, the offset being the
                # smallest arrival - timestamp seen (a frame that came at once); a loaded
                # machine delays arrivals, not captures
                stamp = float(getattr(frame, "timestamp", 0.0) or 0.0)
                if stamp > 0.0:
                    offset = min(offset, arrival - stamp)
                    captured = stamp + offset
                else:
                    captured = arrival - fb.latency
                longest_gap = max(longest_gap, arrival - last_ok)
                last_ok = max(last_ok, arrival)
                q0 = quats[0].tolist()
                q1 = quats[1].tolist()
                w, x, y, z = _qmul((q0[0], -q0[1], -q0[2], -q0[3]), q1)
                th_m = predict_one(w, x, y, z)
                th_s = _servo_at(history, captured)
                if th_s is not None:
                    dt = period if last_frame_t is None else max(captured - last_frame_t, 1e-4)
                    alpha = 1.0 - math.exp(-dt / fb.tau)
                    for k in range(2):
                        b[k] += alpha * ((th_s[k] - th_m[k]) - b[k])
                    used += 1
                last_frame_t = captured
                if fb.kp > 0.0:
                    p_term = _proportional(desired(captured - t0), (w, x, y, z), qA, qBc, q_world, q0, cmd, fb.kp, kp_lim)
        if start - last_ok > fb.max_gap:
            raise ControlError(
                f"mocap lost for {start - last_ok:.3f} s (limit {fb.max_gap:.3f} s) at t = {tc:.2f} s: motion stopped"
            )
        qd = desired(tc)
        if hold:
            held += 1
        if not (hold and fb.hold_command):
            g = ff(desired(tc + lookahead) if lookahead else qd, q0)
            want = [g[0] + b[0] + p_term[0], g[1] + b[1] + p_term[1]]
            if lims is not None:
                c = [min(max(want[k], lims[k][0]), lims[k][1]) for k in range(2)]
                clipped += c != want
                want = c
            for k in range(2):
                dlt = want[k] - cmd[k]
                if abs(dlt) > step_max:
                    want[k] = cmd[k] + math.copysign(step_max, dlt)
                    capped += 1
            cmd = want
        servos.write_positions(cmd[0], cmd[1])
        pos, _vel = servos.read_state()
        end = clock()
        history.append((end, float(pos[0]), float(pos[1])))
        T[n], W[n], G[n], QD[n] = tc, end - start, (cmd[0], cmd[1]), qd
        S[n] = (float(pos[0]), float(pos[1]))
        if quats is not None:
            Q0a[n], Q1a[n] = quats
        i, a = index_at(tc)
        Jn[n] = i + 1 if a >= 0.5 else i
        n += 1
        if on_progress is not None:
            on_progress(tc)
    io = _stats_dict(getattr(servos, "stats", None))
    io["loop"] = timer.timing(n).to_json()
    io["closed_loop"] = {
        "frames_used": used, "frames_lost": lost, "longest_gap_ms": longest_gap * 1e3, "held_cycles": held,
        "velocity_capped": capped, "adaptive_deg": [math.degrees(v) for v in b], "tau_s": fb.tau, "kp": fb.kp,
        "max_gap_s": fb.max_gap,
    }  # fmt: skip
    ok = np.array([q is not None for q in Q1a[:n]], dtype=bool)
    actual = np.full((n, 3, 3), np.nan)
    if ok.any():
        from spm_mechanism.dataset import relative_quaternion

        q0s = np.array([q for q in Q0a[:n] if q is not None])
        q1s = np.array([q for q in Q1a[:n] if q is not None])
        actual[ok] = A @ quat_to_matrix(relative_quaternion(q0s, q1s)) @ B.T
    desired_R = quat_to_matrix(np.array(QD[:n])) if n else np.zeros((0, 3, 3))
    idx = np.array(Jn[:n], dtype=np.int64)
    return TrackResult(
        traj.name, getattr(model, "method", "?") + "+closed-loop", rate, np.array(T[:n]), desired_R, flags[idx],
        dist[idx], np.array(G[:n]).reshape(n, 2), np.array(S[:n]).reshape(n, 2), actual, np.array(W[:n]),
        clipped, lost, io, lookahead,
    )  # fmt: skip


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


def _proportional(qd: Sequence[float], q01: Sequence[float], qA: Sequence[float], qBc: Sequence[float],
                  q_world: Sequence[float], q0: Sequence[float], cmd: Sequence[float], kp: float,
                  limit: float) -> list[float]:  # fmt: skip
    """``kp J^+ log(P_d P_m^T)`` per servo, bounded by ``limit`` (rad)."""
    # measured plate in the chassis frame: P_m = A Q01 B^T
    pm = _qmul(_qmul(qA, q01), qBc)
    w, x, y, z = _qmul(qd, (pm[0], -pm[1], -pm[2], -pm[3]))
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    ang = 2.0 * math.atan2(s, w)
    e = np.zeros(3) if s < 1e-12 else np.array([x, y, z]) * (ang / s)
    d = kp * (_pinv_jacobian(cmd[0], cmd[1]) @ e)
    return [min(max(float(v), -limit), limit) for v in d]
