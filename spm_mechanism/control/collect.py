"""Data collection: the servos along sinusoidal velocity profiles, one sample per mocap frame."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from spm_mechanism.control.rig_io import ControlError, MocapLike, ServoLike, _arrival, _frame_quats
from spm_mechanism.dataset import Dataset

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Profile:
    """One path: per servo ``theta(t) = c + sum_k a_k sin(2 pi f_k t + p_k)`` (rad, Hz).

    The servos follow its derivative in velocity mode (a sinusoidal velocity
    profile), with a small position feedback so they do not drift.
    """

    center: tuple[float, float]
    amplitude: tuple[tuple[float, float], tuple[float, float]]
    frequency: tuple[tuple[float, float], tuple[float, float]]
    phase: tuple[tuple[float, float], tuple[float, float]]

    def position(self, t: float) -> tuple[float, float]:
        """Reference angles (rad) at ``t``."""
        out = []
        for i in range(2):
            v = self.center[i]
            for a, f, p in zip(self.amplitude[i], self.frequency[i], self.phase[i]):
                v += a * math.sin(2 * math.pi * f * t + p)
            out.append(v)
        return out[0], out[1]

    def velocity(self, t: float) -> tuple[float, float]:
        """Reference angular velocities (rad/s) at ``t``."""
        out = []
        for i in range(2):
            v = 0.0
            for a, f, p in zip(self.amplitude[i], self.frequency[i], self.phase[i]):
                v += a * 2 * math.pi * f * math.cos(2 * math.pi * f * t + p)
            out.append(v)
        return out[0], out[1]

    def peak_velocity(self) -> tuple[float, float]:
        """Upper bound of ``|velocity|`` per servo (rad/s)."""
        return tuple(sum(abs(a) * 2 * math.pi * f for a, f in zip(self.amplitude[i], self.frequency[i])) for i in range(2))  # type: ignore[return-value]

    def to_json(self) -> dict[str, Any]:
        """JSON record, angles in degrees."""
        return {
            "center_deg": [math.degrees(c) for c in self.center],
            "amplitude_deg": [[math.degrees(a) for a in row] for row in self.amplitude],
            "frequency_hz": [list(row) for row in self.frequency],
            "phase_rad": [list(row) for row in self.phase],
        }


def make_profiles(
    n_paths: int,
    duration: float,
    limits: Sequence[tuple[float, float]],
    *,
    seed: int = 0,
    max_velocity: float = 1.5,
    margin: float = math.radians(3.0),
) -> list[Profile]:
    """``n_paths`` distinct seeded profiles that stay inside ``limits`` (rad, per servo).

    Frequencies scale with ``duration`` (1 to 3 and 3 to 7 periods per path), so a
    short path still covers the workspace; amplitudes are reduced where the
    peak velocity would pass ``max_velocity`` (rad/s).
    """
    if n_paths < 1:
        raise ValueError(f"need at least 1 path, got {n_paths}")
    if duration <= 0:
        raise ValueError(f"path duration {duration} s must be positive")
    rng = np.random.default_rng(seed)
    profiles = []
    for _ in range(n_paths):
        center, amp, freq, phase = [], [], [], []
        for lo, hi in limits:
            m = min(margin, 0.1 * (hi - lo))  # narrow limits keep a proportional margin
            lo, hi = lo + m, hi - m
            if hi <= lo:
                raise ValueError(f"servo limits ({math.degrees(lo - m):.1f}, {math.degrees(hi + m):.1f}) deg leave no room")
            half = 0.5 * (hi - lo)
            c = 0.5 * (hi + lo) + rng.uniform(-0.15, 0.15) * half
            room = min(hi - c, c - lo)
            share = rng.uniform(0.55, 0.85)
            a = (room * share, room * (1.0 - share))
            f = (rng.uniform(1.0, 3.0) / duration, rng.uniform(3.0, 7.0) / duration)
            peak = sum(ak * 2 * math.pi * fk for ak, fk in zip(a, f))
            if peak > max_velocity:
                a = tuple(ak * max_velocity / peak for ak in a)
            center.append(float(c))
            amp.append(tuple(float(x) for x in a))
            freq.append(tuple(float(x) for x in f))
            phase.append(tuple(float(x) for x in rng.uniform(0, 2 * math.pi, 2)))
        profiles.append(Profile(tuple(center), tuple(amp), tuple(freq), tuple(phase)))  # type: ignore[arg-type]
    return profiles


def _sample_times(received: Array, stamps: Array) -> Array:
    """When the frames were sampled, on the local clock, from the mocap's own stamps.

    Arrival times jitter with the network and the receiving thread; the mocap's
    timestamps do not.  With ``offset = min(received - stamp)`` (the frame that
    came fastest), ``stamp + offset`` is each frame's sampling time plus the
    smallest latency.  Falls back to the arrival times when there are no stamps.
    """
    if len(stamps) < 2 or not np.all(np.diff(stamps) > 0):
        return received
    return stamps + np.min(received - stamps)


def _move_to(servos: ServoLike, goal: tuple[float, float], *, gain: float, vmax: float, tol: float, timeout: float,
             clock: Callable[[], float], sleep: Callable[[float], None]) -> None:  # fmt: skip
    """Velocity-mode approach to ``goal`` (rad) under proportional feedback."""
    t0 = clock()
    while True:
        pos, _ = servos.read_state()
        e = (goal[0] - float(pos[0]), goal[1] - float(pos[1]))
        if max(abs(e[0]), abs(e[1])) < tol:
            break
        if clock() - t0 > timeout:
            raise ControlError(
                f"servos did not reach the path start ({math.degrees(goal[0]):.1f}, {math.degrees(goal[1]):.1f}) deg "
                f"within {timeout:.1f} s (at {math.degrees(float(pos[0])):.1f}, {math.degrees(float(pos[1])):.1f} deg)"
            )
        w = [max(-vmax, min(vmax, gain * ei)) for ei in e]
        servos.write_velocities(w[0], w[1])
        sleep(0.003)
    servos.write_velocities(0.0, 0.0)


def collect(
    servos: ServoLike,
    mocap: MocapLike,
    profiles: Sequence[Profile],
    duration: float,
    *,
    gain: float = 4.0,
    max_velocity: float = 1.5,
    mocap_timeout: float = 0.5,
    meta: dict[str, Any] | None = None,
    on_progress: Callable[[int, float], None] | None = None,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> Dataset:
    """Run each profile for ``duration`` s and record one sample per mocap frame.

    Per frame: the chassis and plate quaternions and the servos' present
    positions.  The servos are read right after each frame arrives; the
    positions are then interpolated to the frames' arrival times
    (``frame.received``, on ``clock``, which must be the mocap client's clock:
    ``time.monotonic``) from the mid-times of the reads, so a moving servo is not
    recorded a read late.
    ``on_progress(path_index, seconds_into_path)`` is called every frame.
    """
    servos.configure(mode="velocity")
    servos.enable()
    paths, ts, q0s, q1s, ths = [], [], [], [], []
    dropped = 0
    for k, prof in enumerate(profiles):
        _move_to(servos, prof.position(0.0), gain=gain, vmax=max_velocity, tol=math.radians(0.5),
                 timeout=10.0, clock=clock, sleep=sleep)  # fmt: skip
        frame_t, frame_s, frame_q, read_t, read_p = [], [], [], [], []
        t0 = clock()
        last_ok = t0
        while True:
            now = clock()
            tp = now - t0
            if tp >= duration:
                break
            frame = mocap.wait_frame(mocap_timeout)
            t_frame = _arrival(frame, clock)
            quats = _frame_quats(frame)
            if quats is None:
                dropped += 1
                if t_frame - last_ok > mocap_timeout:
                    servos.write_velocities(0.0, 0.0)
                    raise ControlError(f"mocap lost for {t_frame - last_ok:.2f} s (limit {mocap_timeout:.2f} s) on path {k}")
            else:
                last_ok = t_frame
                frame_t.append(t_frame - t0)
                frame_s.append(float(getattr(frame, "timestamp", 0.0) or 0.0))
                frame_q.append(np.concatenate(quats))
            r0 = clock()
            pos, _vel = servos.read_state()
            r1 = clock()
            read_t.append(0.5 * (r0 + r1) - t0)
            read_p.append((float(pos[0]), float(pos[1])))
            tr = r1 - t0
            ref_p, ref_v = prof.position(tr), prof.velocity(tr)
            w = [max(-max_velocity, min(max_velocity, ref_v[i] + gain * (ref_p[i] - read_p[-1][i]))) for i in range(2)]
            servos.write_velocities(w[0], w[1])
            if on_progress is not None:
                on_progress(k, tp)
        servos.write_velocities(0.0, 0.0)
        if len(frame_t) < 2 or len(read_t) < 2:
            raise ControlError(f"path {k}: only {len(frame_t)} mocap frames in {duration:.2f} s")
        ft = _sample_times(np.asarray(frame_t), np.asarray(frame_s))
        rt, rp = np.asarray(read_t), np.asarray(read_p)
        keep = (ft >= rt[0]) & (ft <= rt[-1])  # interpolate, never extrapolate
        ft = ft[keep]
        fq = np.asarray(frame_q)[keep]
        theta = np.stack([np.interp(ft, rt, rp[:, 0]), np.interp(ft, rt, rp[:, 1])], axis=-1)
        paths.append(np.full(len(ft), k, dtype=np.int64))
        ts.append(ft)
        q0s.append(fq[:, :4])
        q1s.append(fq[:, 4:])
        ths.append(theta)
    info = dict(meta or {})
    info.update({
        "paths": len(profiles), "path_duration_s": duration, "rows": int(sum(len(t) for t in ts)),
        "dropped_frames": dropped, "profiles": [p.to_json() for p in profiles],
        "feedback_gain_per_s": gain, "max_velocity_rad_s": max_velocity,
    })  # fmt: skip
    return Dataset(np.concatenate(paths), np.concatenate(ts), np.concatenate(q0s), np.concatenate(q1s),
                   np.concatenate(ths), info)  # fmt: skip




def excitation_goals(seconds: float, limits: Sequence[tuple[float, float]]) -> list[tuple[float, float, float]]:
    """The excitation's goal steps ``(start s, theta1, theta2)``: each servo in turn steps by 2 deg up, back, down and
    back (the response where nothing saturates; a tenth of ``seconds`` each), then across most of its range both ways
    (the speed and acceleration limits) and back (a fifth each); ``seconds`` in all."""
    steps: list[tuple[float, float, float]] = []  # (value, servo, hold as a share of seconds)
    for k in range(2):
        lo, hi = limits[k]
        c = 0.5 * (lo + hi)
        big = 0.4 * (hi - lo)
        small = min(math.radians(2.0), 0.1 * (hi - lo))
        steps += [(v, k, 0.05) for v in (c + small, c, c - small, c)] + [(v, k, 0.1) for v in (c + big, c - big, c)]
    mid = [0.5 * (lo + hi) for lo, hi in limits]
    out, t = [], 0.0
    for v, k, share in steps:
        a, b = (v, mid[1]) if k == 0 else (mid[0], v)
        out.append((t, a, b))
        t += share * seconds
    return out


def excite(
    servos: ServoLike,
    seconds: float,
    limits: Sequence[tuple[float, float]],
    *,
    rate: float = 200.0,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> dict[str, Any]:
    """A position-mode excitation run for :func:`spm_mechanism.identification.dynamics.fit_servo_response`.

    The goals of :func:`excitation_goals`, written every cycle at ``rate`` Hz; each cycle
    records the goal with its write time and the present positions with the read's
    mid-time.  Returns the record for the data set's sidecar (degrees, seconds).
    """
    if not (seconds > 0 and math.isfinite(seconds)):
        raise ValueError(f"excitation {seconds} s must be positive")
    plan = excitation_goals(seconds, limits)
    servos.configure(mode="position")
    servos.enable()
    servos.write_positions(*(0.5 * (lo + hi) for lo, hi in limits))  # the first step is the plan's first goal
    t_settle = clock()
    while clock() - t_settle < 0.5:  # start from rest at the first goal's neighbourhood
        servos.read_state()
        sleep(0.01)
    period = 1.0 / rate
    goal_t, goals, read_t, present = [], [], [], []
    t0 = clock()
    k, i = 0, 0
    while True:
        now = clock() - t0
        if now >= seconds:
            break
        while i + 1 < len(plan) and plan[i + 1][0] <= now:
            i += 1
        g = (plan[i][1], plan[i][2])
        servos.write_positions(*g)
        goal_t.append(clock() - t0)
        goals.append(g)
        r0 = clock()
        pos, _ = servos.read_state()
        r1 = clock()
        read_t.append(0.5 * (r0 + r1) - t0)
        present.append((float(pos[0]), float(pos[1])))
        k += 1
        wait = t0 + k * period - clock()
        if wait > 0:
            sleep(wait)
    # the Profile Velocity the goals ran at (ServoPair's configure sets its speed cap): the fit's profile
    cap = getattr(getattr(servos, "limits", None), "max_velocity", None)
    return {"rate_hz": rate, "seconds": seconds, "t": read_t, "goal_t": goal_t,
            "goal_deg": np.degrees(np.asarray(goals)).tolist(), "theta_deg": np.degrees(np.asarray(present)).tolist(),
            "profile_velocity_deg_s": None if cap is None else math.degrees(float(cap))}  # fmt: skip
