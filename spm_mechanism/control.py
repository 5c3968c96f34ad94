"""Data collection and open-loop orientation tracking, on hardware or the simulators.

Both loops see only two small interfaces, so the same code drives the real
XM430 pair and OptiTrack system or their simulators:

- a servo pair (:class:`spm_mechanism.servo.ServoPair`): ``configure``,
  ``enable``, ``write_positions``, ``write_velocities``, ``read_state``;
- a mocap client (:class:`spm_mechanism.mocap.NatNetClient`): ``latest`` and
  ``wait_frame`` returning frames with ``rigid_bodies[id]`` (chassis id 1,
  plate id 2), quaternions ``(w, x, y, z)``.

Orientation conventions.  Trajectories give the desired plate frame ``P_d`` in
the mechanism's chassis frame (the :mod:`spm_mechanism.kinematics` convention).
Euler angles are intrinsic z-y'-x'' (yaw, pitch, roll):
``P = Rz(yaw) Ry(pitch) Rx(roll)``, reported as ``(roll, pitch, yaw)``.  In this
convention the mechanism's reachable set is ``yaw = 0``, ``P = Ry(pitch) Rx(roll)``
(the plate x axis stays in the chassis x-z plane).  The pointing error is the
angle between the desired and the actual plate normal (plate z axis); the
virtual end-effector is the point :data:`VIRTUAL_POINT_MM` along that axis.

The open loop follows the paper: the desired plate orientation in the world is
fixed when tracking starts, ``Q1D = Q0_start A^T P_d B``, and every cycle it is
made relative to the present chassis orientation, ``Q01D = conj(Q0) Q1D``, and
put through the model to servo goals (``A``, ``B`` are the model's marker
frames, :class:`spm_mechanism.identify.Frames`).
"""

from __future__ import annotations

import bisect
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spm_mechanism import looptimer
from spm_mechanism.dataset import Dataset, csv_rows, numeric_rows, read_csv_text
from spm_mechanism.rotations import quat_from_matrix, quat_to_matrix, rot_x, rot_y, rot_z

Array = NDArray[np.float64]

CHASSIS_ID = 1
PLATE_ID = 2
VIRTUAL_POINT_MM = 100.0
BUILTIN_TRAJECTORIES = ("euler-sweep", "normal-circle")
PROJECTION_TOL = 1e-6  # rad; a desired orientation farther than this from the reachable set counts as projected
#: Largest magnitudes in a trajectory CSV: times within a day (s), angles within a turn each way
#: (deg), quaternion components under 1e6 (their norm cannot overflow).
TRAJECTORY_BOUNDS = {"t": 86400.0, "roll": 360.0, "pitch": 360.0, "yaw": 360.0,
                     "qw": 1e6, "qx": 1e6, "qy": 1e6, "qz": 1e6}  # fmt: skip


class ControlError(RuntimeError):
    """A loop that cannot go on (mocap lost, servo fault); the message says which and for how long."""


class TrajectoryError(ValueError):
    """A trajectory file or name that cannot be used."""


class ServoLike(Protocol):
    """The servo-pair surface the loops use."""

    def configure(self, mode: str = ..., profile_velocity: float | None = ..., profile_acceleration: float | None = ...) -> None: ...  # noqa: E501
    def enable(self) -> None: ...
    def write_positions(self, t1: float, t2: float) -> None: ...
    def write_velocities(self, w1: float, w2: float) -> None: ...
    def read_state(self) -> tuple[Array, Array]: ...


class MocapLike(Protocol):
    """The mocap-client surface the loops use."""

    def latest(self) -> Any: ...
    def wait_frame(self, timeout: float) -> Any: ...


# --------------------------------------------------------------------------- Euler angles


def from_euler(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> Array:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` (rad), shape ``(..., 3, 3)``.

    >>> R = from_euler(0.1, -0.2, 0.3)
    >>> np.allclose(euler(R), [0.1, -0.2, 0.3])
    True
    """
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def euler(R: ArrayLike) -> Array:
    """``(roll, pitch, yaw)`` (rad, ``(..., 3)``) of rotation matrices, z-y'-x'' convention."""
    R = np.asarray(R, dtype=float)
    pitch = np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0))
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def wrap(a: ArrayLike) -> Array:
    """Angles wrapped to ``(-pi, pi]``."""
    a = np.asarray(a, dtype=float)
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


# --------------------------------------------------------------------------- trajectories


@dataclass(frozen=True, slots=True)
class Trajectory:
    """Desired plate orientations ``R`` (N, 3, 3) in the chassis frame at times ``t`` (N,), s.

    Between samples the orientation is interpolated (normalised linear
    interpolation of sign-aligned quaternions).
    """

    name: str
    t: Array
    R: Array
    _q: Array = field(init=False, repr=False)
    _tl: list[float] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or len(t) < 2:
            raise TrajectoryError(f"trajectory {self.name}: needs at least 2 samples, has {t.size}")
        if np.any(np.diff(t) <= 0):
            i = int(np.argmax(np.diff(t) <= 0))
            raise TrajectoryError(f"trajectory {self.name}: time not increasing at sample {i + 1} ({t[i]} -> {t[i + 1]} s)")
        q = quat_from_matrix(self.R)
        # Align signs along the path so interpolation takes the short way.
        for i in range(1, len(q)):
            if np.dot(q[i], q[i - 1]) < 0:
                q[i] = -q[i]
        object.__setattr__(self, "_q", q)
        object.__setattr__(self, "_tl", t.tolist())

    @property
    def duration(self) -> float:
        """Time of the last sample, s."""
        return float(self.t[-1])

    def index_at(self, t: float) -> tuple[int, float]:
        """Sample index ``i`` and fraction ``a`` with ``t`` between samples ``i`` and ``i + 1``."""
        tl = self._tl
        if t <= tl[0]:
            return 0, 0.0
        if t >= tl[-1]:
            return len(tl) - 2, 1.0
        i = bisect.bisect_right(tl, t) - 1
        return i, (t - tl[i]) / (tl[i + 1] - tl[i])

    def quaternion_at(self, t: float) -> Array:
        """Desired plate quaternion (4,) at time ``t``."""
        i, a = self.index_at(t)
        q = (1.0 - a) * self._q[i] + a * self._q[i + 1]
        return q / math.sqrt(float(q @ q))

    def at(self, t: float) -> Array:
        """Desired plate rotation (3, 3) at time ``t``."""
        return quat_to_matrix(self.quaternion_at(t))


def builtin_trajectory(name: str, duration: float = 20.0, amplitude_deg: float = 30.0, dt: float = 0.005) -> Trajectory:
    """A built-in trajectory: ``"euler-sweep"`` or ``"normal-circle"``.

    ``euler-sweep`` (like the paper's figure): roll sweeps +-amplitude, then
    pitch, then both together (a Lissajous figure), yaw 0; it starts and ends at
    home.  ``normal-circle``: the plate normal goes once around a cone of
    half-angle ``amplitude`` about the chassis z axis (orientations with that
    normal, yaw 0), reached from home along a ramp in the first tenth.
    """
    if duration <= 0 or not math.isfinite(duration):
        raise TrajectoryError(f"trajectory {name}: duration {duration} s must be positive")
    n = max(2, int(round(duration / dt)) + 1)
    t = np.linspace(0.0, duration, n)
    a = math.radians(amplitude_deg)
    s = t / duration
    if name == "euler-sweep":
        roll = np.zeros(n)
        pitch = np.zeros(n)
        # three equal parts; each a full sine period (smooth at the joins).
        p1, p2, p3 = s < 1 / 3, (s >= 1 / 3) & (s < 2 / 3), s >= 2 / 3
        roll[p1] = a * np.sin(2 * np.pi * 3 * s[p1])
        pitch[p2] = a * np.sin(2 * np.pi * 3 * (s[p2] - 1 / 3))
        u = 3 * (s[p3] - 2 / 3)
        roll[p3] = a * np.sin(2 * np.pi * u) * np.sin(np.pi * u)
        pitch[p3] = a * np.sin(4 * np.pi * u) * np.sin(np.pi * u)
        R = from_euler(roll, pitch, np.zeros(n))
    elif name == "normal-circle":
        ramp = np.clip(s / 0.1, 0.0, 1.0)
        cone = a * (3 * ramp**2 - 2 * ramp**3)  # smoothstep from home
        phase = 2 * np.pi * np.clip((s - 0.1) / 0.9, 0.0, 1.0)
        N = np.stack([np.sin(cone) * np.cos(phase), np.sin(cone) * np.sin(phase), np.cos(cone)], axis=-1)
        R = orientation_with_normal(N)
    else:
        raise TrajectoryError(f"unknown trajectory {name!r}: expected one of {', '.join(BUILTIN_TRAJECTORIES)} or a CSV file")
    return Trajectory(name, t, R)


def orientation_with_normal(N: ArrayLike) -> Array:
    """The yaw-free orientation ``Ry(pitch) Rx(roll)`` whose z axis is the unit vector ``N``."""
    N = np.asarray(N, dtype=float)
    N = N / np.linalg.norm(N, axis=-1, keepdims=True)
    # Ry(p) Rx(r) e_z = (cos r sin p, -sin r, cos r cos p)
    roll = -np.arcsin(np.clip(N[..., 1], -1.0, 1.0))
    pitch = np.arctan2(N[..., 0], N[..., 2])
    return from_euler(roll, pitch, np.zeros_like(roll))


def trajectory_from_csv(path: str | Path) -> Trajectory:
    """Read a trajectory CSV: header ``t,roll,pitch,yaw`` (s, degrees, z-y'-x'') or ``t,qw,qx,qy,qz``."""
    p = Path(path)
    rows = csv_rows(p, read_csv_text(p, TrajectoryError, "a trajectory CSV"), TrajectoryError)
    if not rows:
        raise TrajectoryError(f"{p}: empty file")
    header = [h.strip() for h in rows[0]]
    kinds = {("t", "roll", "pitch", "yaw"): "euler", ("t", "qw", "qx", "qy", "qz"): "quat"}
    kind = kinds.get(tuple(header))
    if kind is None:
        raise TrajectoryError(f"{p}: line 1: header {','.join(header)!r}, expected 't,roll,pitch,yaw' or 't,qw,qx,qy,qz'")
    vals = numeric_rows(p, header, rows[1:], TrajectoryError, TRAJECTORY_BOUNDS)
    if kind == "euler":
        R = from_euler(*np.radians(vals[:, 1:4]).T)
    else:
        norm = np.linalg.norm(vals[:, 1:5], axis=1)
        if np.any(norm < 1e-6):
            i = int(np.argmax(norm < 1e-6))
            raise TrajectoryError(f"{p}: line {i + 2}: quaternion has norm {norm[i]:.3g}")
        R = quat_to_matrix(vals[:, 1:5])
    try:
        return Trajectory(p.stem, vals[:, 0] - vals[0, 0], R)
    except TrajectoryError as exc:  # name the file, not just its stem
        raise TrajectoryError(f"{p}: {exc}") from None


def load_trajectory(spec: str, duration: float = 20.0, amplitude_deg: float = 30.0) -> Trajectory:
    """A built-in name or a CSV path (``duration`` and ``amplitude`` apply to built-ins)."""
    if spec in BUILTIN_TRAJECTORIES:
        return builtin_trajectory(spec, duration, amplitude_deg)
    if spec.lower().endswith(".csv") or Path(spec).exists():
        return trajectory_from_csv(spec)
    raise TrajectoryError(f"unknown trajectory {spec!r}: expected one of {', '.join(BUILTIN_TRAJECTORIES)} or a CSV file")


def project_trajectory(traj: Trajectory) -> tuple[Trajectory, NDArray[np.bool_], Array]:
    """Project every sample onto the reachable set (nearest rotation angle).

    Returns the projected trajectory, which samples moved by more than
    :data:`PROJECTION_TOL`, and by how much (rad).
    """
    from spm_mechanism import kinematics

    Rp = np.asarray(kinematics.project(traj.R, method="geodesic"), dtype=float)
    if Rp.shape[-1] == 4:  # a quaternion came back
        Rp = quat_to_matrix(Rp)
    cos = np.clip((np.einsum("nij,nij->n", traj.R, Rp) - 1.0) / 2.0, -1.0, 1.0)
    dist = np.arccos(cos)
    return Trajectory(traj.name, traj.t, Rp), dist > PROJECTION_TOL, dist


# --------------------------------------------------------------------------- frames of data


def _body(frame: Any, body_id: int) -> Array | None:
    if frame is None:
        return None
    rb = frame.rigid_bodies.get(body_id)
    if rb is None or not getattr(rb, "valid", True):
        return None
    return np.asarray(rb.quaternion, dtype=float)


def _arrival(frame: Any, clock: Callable[[], float]) -> float:
    """When ``frame`` arrived (its ``received`` stamp), else now."""
    received = getattr(frame, "received", 0.0) if frame is not None else 0.0
    return float(received) if received else clock()


def _frame_quats(frame: Any) -> tuple[Array, Array] | None:
    q0, q1 = _body(frame, CHASSIS_ID), _body(frame, PLATE_ID)
    if q0 is None or q1 is None:
        return None
    return q0, q1


# --------------------------------------------------------------------------- collection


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


# --------------------------------------------------------------------------- tracking


@dataclass(frozen=True, slots=True)
class TrackResult:
    """What one tracking run recorded, one row per control cycle.

    ``desired`` is the (projected) desired plate frame in the chassis frame,
    ``actual`` the measured one through the model's frames (NaN where no valid
    mocap frame was at hand), ``goal`` the servo goals and ``servo`` the present
    positions (rad); ``start`` and ``work`` the cycle start times and the time
    each cycle's work took (s).
    """

    trajectory: str
    method: str
    rate: float
    t: Array
    desired: Array
    projected: NDArray[np.bool_]
    projection_rad: Array
    goal: Array
    servo: Array
    actual: Array
    work: Array
    clipped: int = 0
    missing_frames: int = 0
    io: dict[str, Any] = field(default_factory=dict)
    lookahead: float = 0.0

    def stats(self) -> dict[str, Any]:
        """Timing and accuracy figures (degrees, Hz, ms)."""
        return track_stats(self)


def _qmul(p: Sequence[float], q: Sequence[float]) -> tuple[float, float, float, float]:
    """Hamilton product of two quaternions as plain floats (the loop's fast path)."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    )


def track(
    servos: ServoLike,
    mocap: MocapLike,
    model: Any,
    traj: Trajectory,
    *,
    rate: float = 200.0,
    settle: float = 1.0,
    limits: Sequence[tuple[float, float]] | None = None,
    mocap_timeout: float = 0.5,
    lookahead: float = 0.0,
    on_progress: Callable[[float], None] | None = None,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> TrackResult:
    """Open-loop tracking of ``traj`` at ``rate`` Hz through ``model``.

    The servos first go to the trajectory's start and wait ``settle`` s; then each
    cycle takes the latest mocap frame, makes the desired orientation relative to
    the present chassis, predicts the servo goals, writes them (one sync write),
    reads the state (one sync read) and waits for the next release of a fixed
    grid (:class:`spm_mechanism.looptimer.LoopTimer`: a cycle more than half a
    period late is an overrun, and a loop a period or more behind misses the
    slots it passed rather than bursting; both count as overruns).  Goals
    outside ``limits`` (rad per servo) are clipped and counted.  The cycle itself is plain-float arithmetic (quaternions), so
    its cost is the I/O and the model's ``predict_one``.

    ``lookahead`` (s, default 0 as in the paper) commands the desired orientation
    that far ahead, to make up for the servos' and the mocap's lag (see
    :func:`estimate_lag`); the result still compares with the desired orientation
    at each cycle's own time.
    """
    if not (lookahead >= 0.0 and math.isfinite(lookahead)):
        raise ValueError(f"lookahead {lookahead} s must be >= 0")
    if rate <= 0 or not math.isfinite(rate):
        raise ValueError(f"loop rate {rate} Hz must be positive")
    period = 1.0 / rate
    proj, flags, dist = project_trajectory(traj)
    qd_path = proj._q.tolist()  # sign-aligned desired quaternions
    A, B = model.frames.chassis, model.frames.plate
    qA = tuple(float(v) for v in quat_from_matrix(A))
    qB = tuple(float(v) for v in quat_from_matrix(B))
    first = None
    t_wait = clock()
    while first is None:
        first = _frame_quats(mocap.wait_frame(mocap_timeout))
        if first is None and clock() - t_wait > mocap_timeout:
            raise ControlError(f"no valid chassis and plate frame from mocap in {mocap_timeout:.2f} s")
    q0_start = tuple(float(v) for v in first[0])
    # The chassis frame in the world when tracking starts: Q0_start A^T.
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

    def goal_for(qd: Sequence[float], q0: Sequence[float]) -> tuple[tuple[float, float], bool]:
        # Q01D = conj(Q0) Q1D with Q1D = (Q0_start A^T) P_d B: the plate marker's desired world pose.
        q1d = _qmul(_qmul(q_world, qd), qB)
        w, x, y, z = _qmul((q0[0], -q0[1], -q0[2], -q0[3]), q1d)
        g = predict_one(w, x, y, z)
        if lims is None:
            return g, False
        c = (min(max(g[0], lims[0][0]), lims[0][1]), min(max(g[1], lims[1][0]), lims[1][1]))
        return c, c != tuple(g)

    servos.configure(mode="position")
    servos.enable()
    g0, _ = goal_for(desired(lookahead), q0_start)
    servos.write_positions(*g0)
    t_settle = clock()
    while clock() - t_settle < settle:
        servos.read_state()
        sleep(0.01)

    n_max = int(math.ceil(traj.duration * rate)) + 2
    T = [0.0] * n_max
    W = [0.0] * n_max
    G: list[tuple[float, float]] = [(0.0, 0.0)] * n_max
    S: list[tuple[float, float]] = [(0.0, 0.0)] * n_max
    QD: list[tuple[float, float, float, float]] = [(1.0, 0.0, 0.0, 0.0)] * n_max
    Q0a: list[Any] = [None] * n_max
    Q1a: list[Any] = [None] * n_max
    J = [0] * n_max
    clipped = missing = 0
    q0 = q0_start
    timer = looptimer.for_loop(period, clock, sleep, n_max)  # (its one garbage collection may take a while)
    last_ok = clock()
    t0 = timer.start()
    n = 0
    duration = traj.duration
    while n < n_max:
        start = timer.wait()
        tc = start - t0
        if tc > duration:
            break
        frame = mocap.latest()
        quats = _frame_quats(frame)
        if quats is None:
            missing += 1
        else:
            last_ok = max(last_ok, _arrival(frame, clock))
            q0 = quats[0].tolist()
        if start - last_ok > mocap_timeout:  # no new valid frame: a stale one does not count
            raise ControlError(f"mocap lost for {start - last_ok:.2f} s (limit {mocap_timeout:.2f} s) at t = {tc:.2f} s")
        qd = desired(tc)
        g, was_clipped = goal_for(desired(tc + lookahead) if lookahead else qd, q0)
        clipped += was_clipped
        servos.write_positions(g[0], g[1])
        pos, _vel = servos.read_state()
        end = clock()
        T[n], W[n], G[n], QD[n] = tc, end - start, g, qd
        S[n] = (float(pos[0]), float(pos[1]))
        if quats is not None:
            Q0a[n], Q1a[n] = quats
        i, a = index_at(tc)
        J[n] = i + 1 if a >= 0.5 else i
        n += 1
        if on_progress is not None:
            on_progress(tc)
    io = _stats_dict(getattr(servos, "stats", None))
    io["loop"] = timer.timing(n).to_json()
    ok = np.array([q is not None for q in Q1a[:n]], dtype=bool)
    actual = np.full((n, 3, 3), np.nan)
    if ok.any():
        from spm_mechanism.dataset import relative_quaternion

        q0s = np.array([q for q in Q0a[:n] if q is not None])
        q1s = np.array([q for q in Q1a[:n] if q is not None])
        actual[ok] = A @ quat_to_matrix(relative_quaternion(q0s, q1s)) @ B.T
    desired_R = quat_to_matrix(np.array(QD[:n])) if n else np.zeros((0, 3, 3))
    idx = np.array(J[:n], dtype=np.int64)
    return TrackResult(
        traj.name, getattr(model, "method", "?"), rate, np.array(T[:n]), desired_R, flags[idx], dist[idx],
        np.array(G[:n]).reshape(n, 2), np.array(S[:n]).reshape(n, 2), actual, np.array(W[:n]), clipped, missing, io, lookahead,
    )  # fmt: skip


def estimate_lag(res: TrackResult, max_lag: float = 0.06, step: float = 0.001) -> float:
    """The delay (s) by which the actual plate normal best follows the desired one.

    Minimises the mean pointing error between ``desired(t - lag)`` and
    ``actual(t)`` over ``lag`` in ``[0, max_lag]``: the servos' response plus the
    mocap's latency, to be fed back as :func:`track`'s ``lookahead``.
    """
    ok = ~np.isnan(res.actual[:, 0, 0])
    t, nd, na = res.t, res.desired[:, :, 2], res.actual[ok][:, :, 2]
    if ok.sum() < 10:
        return 0.0
    best, best_lag = math.inf, 0.0
    for lag in np.arange(0.0, max_lag + 1e-12, step):
        shifted = np.stack([np.interp(t[ok] - lag, t, nd[:, k]) for k in range(3)], axis=-1)
        shifted /= np.linalg.norm(shifted, axis=1, keepdims=True)
        err = float(np.mean(np.arccos(np.clip(np.sum(shifted * na, axis=1), -1.0, 1.0))))
        if err < best:
            best, best_lag = err, float(lag)
    return best_lag


def _stats_dict(stats: Any) -> dict[str, Any]:
    """A driver's counters (a dataclass snapshot) as a JSON-ready dict; empty when it has none."""
    import dataclasses

    if stats is None or not dataclasses.is_dataclass(stats):
        return {}
    return {k: v for k, v in dataclasses.asdict(stats).items() if isinstance(v, (int, float, str, bool))}


def track_stats(res: TrackResult) -> dict[str, Any]:
    """Euler-angle and pointing MAE (deg), loop timing (Hz, ms), projection counts."""
    period = 1.0 / res.rate
    ok = ~np.isnan(res.actual[:, 0, 0])
    out: dict[str, Any] = {"trajectory": res.trajectory, "method": res.method, "cycles": int(len(res.t)),
                           "lookahead_ms": res.lookahead * 1e3}  # fmt: skip
    if ok.any():
        e = np.degrees(np.abs(wrap(euler(res.actual[ok]) - euler(res.desired[ok]))))
        nd, na = res.desired[ok][:, :, 2], res.actual[ok][:, :, 2]
        point = np.degrees(np.arccos(np.clip(np.sum(nd * na, axis=1), -1.0, 1.0)))
        out["euler_mae_deg"] = {"roll": float(e[:, 0].mean()), "pitch": float(e[:, 1].mean()), "yaw": float(e[:, 2].mean())}
        out["pointing_mae_deg"] = float(point.mean())
        out["pointing_max_deg"] = float(point.max())
    else:
        out["euler_mae_deg"] = None
        out["pointing_mae_deg"] = None
    dt = np.diff(res.t)
    loop = res.io.get("loop")
    out["timing"] = {
        "target_hz": res.rate,
        "rate_hz": float(1.0 / dt.mean()) if len(dt) else None,
        "period_mean_ms": float(dt.mean() * 1e3) if len(dt) else None,
        "period_p99_ms": float(np.percentile(dt, 99) * 1e3) if len(dt) else None,
        "work_mean_ms": float(res.work.mean() * 1e3) if len(res.work) else None,
        "work_p99_ms": float(np.percentile(res.work, 99) * 1e3) if len(res.work) else None,
        "overruns": int(np.sum(res.work > period)),
        "work_over_period": int(np.sum(res.work > period)),
    }
    if isinstance(loop, dict):  # the loop timer's honest figures (spm_mechanism.looptimer)
        out["timing"].update(loop)
    out["projected"] = int(res.projected.sum())
    out["projection_max_deg"] = float(np.degrees(res.projection_rad.max())) if len(res.projection_rad) else 0.0
    out["clipped_goals"] = res.clipped
    out["missing_frames"] = res.missing_frames
    out["servo_io"] = {k: v for k, v in res.io.items() if k != "loop"}
    return out
