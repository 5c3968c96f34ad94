"""Orientation tracking: one control loop, open or closed by the policy plugged into it.

:func:`run` is the loop.  It waits for a first mocap frame, puts the servos at the
trajectory's start and lets them settle, then every cycle takes the latest mocap frame
(:class:`FrameWatch`: new frames, lost ones counted, a gap longer than allowed stops the
motion), asks the policy for the servo goals, writes them (one sync write), reads the
state (one sync read) and waits for the next release of a fixed grid
(:class:`spm_mechanism.control.looptimer.LoopTimer`: a cycle more than half a period late is
an overrun, and a loop a period or more behind misses the slots it passed rather than
bursting; both count as overruns).
A policy turns the desired orientation into goals:

- :class:`OpenLoop` (:func:`track`), the paper's: the desired plate orientation in the
  world is fixed when tracking starts, ``Q1D = Q0_start A^T P_d B``, and every cycle it is
  made relative to the present chassis orientation, ``Q01D = conj(Q0) Q1D``, and put
  through the model to servo goals (``A``, ``B`` are the model's marker frames,
  :class:`spm_mechanism.identification.models.Frames`);
- :class:`spm_mechanism.control.closed_loop.ClosedLoop` (:func:`spm_mechanism.control.closed_loop.track_closed`)
  adds mocap feedback on top of that feedforward.

The pointing error is the angle between the desired and the actual plate normal (plate z
axis); the virtual end-effector is the point :data:`VIRTUAL_POINT_MM` along that axis.  The
record (:class:`TrackResult`) and its figures are :mod:`spm_mechanism.control.track_record`'s,
re-exported here (:func:`track_stats`, :func:`pointing_synced_deg`, :func:`pointing_age_deg`,
:func:`estimate_lag`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from spm_mechanism.control import looptimer
from spm_mechanism.control.rig_io import (CHASSIS_TAU, ChassisEstimate, ControlError, MocapLike, ServoLike, _arrival,
                                          _frame_quats)
from spm_mechanism.control.track_record import TrackResult as TrackResult
from spm_mechanism.control.track_record import estimate_lag as estimate_lag
from spm_mechanism.control.track_record import pointing_age_deg as pointing_age_deg
from spm_mechanism.control.track_record import pointing_synced_deg as pointing_synced_deg
from spm_mechanism.control.track_record import track_stats as track_stats
from spm_mechanism.control.trajectory import Trajectory, project_trajectory
from spm_mechanism.kinematics.rotations import quat_from_matrix, quat_to_matrix

Array = NDArray[np.float64]
Quat = tuple[float, float, float, float]

VIRTUAL_POINT_MM = 100.0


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



def _conj(q: Sequence[float]) -> Quat:
    return (q[0], -q[1], -q[2], -q[3])


class Setup:
    """What a policy needs to turn a desired orientation into servo goals (fixed for one run).

    ``desired(tc)`` is the projected trajectory's quaternion at ``tc`` s (plain floats);
    ``goal(qd, q0)`` the model's servo goals for the desired plate ``qd`` (chassis frame)
    seen from the chassis marker at ``q0`` (world), clipped to ``limits``, and whether it
    was clipped.
    """

    def __init__(self, model: Any, proj: Trajectory, limits: Sequence[tuple[float, float]] | None, lookahead: float,
                 period: float) -> None:  # fmt: skip
        self.model = model
        self.predict_one = model.predict_one
        self.A, self.B = model.frames.chassis, model.frames.plate
        self.qA: Quat = tuple(float(v) for v in quat_from_matrix(self.A))  # type: ignore[assignment]
        self.qB: Quat = tuple(float(v) for v in quat_from_matrix(self.B))  # type: ignore[assignment]
        self.lims = None if limits is None else [(float(lo), float(hi)) for lo, hi in limits]
        self.lookahead = lookahead
        self.period = period
        self.duration = proj.duration
        self.path = proj  # the projected trajectory (what a policy plans on before the run)
        self.q_world: Quat = (1.0, 0.0, 0.0, 0.0)
        self._path = proj._q.tolist()  # sign-aligned desired quaternions
        self._index_at = proj.index_at

    def start(self, q0_start: Sequence[float]) -> None:
        """Fix the chassis frame in the world when tracking starts: ``Q0_start A^T``."""
        self.q_world = _qmul(q0_start, _conj(self.qA))

    def desired(self, tc: float) -> Quat:
        """The desired plate quaternion (chassis frame) at ``tc`` s, interpolated."""
        i, a = self._index_at(tc)
        p, q = self._path[i], self._path[i + 1]
        b = 1.0 - a
        w, x, y, z = b * p[0] + a * q[0], b * p[1] + a * q[1], b * p[2] + a * q[2], b * p[3] + a * q[3]
        n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
        return w * n, x * n, y * n, z * n

    def q01(self, qd: Sequence[float], q0: Sequence[float]) -> Quat:
        """``Q01D = conj(Q0) Q1D`` with ``Q1D = (Q0_start A^T) P_d B``: the marker pair's desired relative pose."""
        return _qmul(_conj(q0), _qmul(_qmul(self.q_world, qd), self.qB))

    def plate(self, q01: Sequence[float]) -> Quat:
        """The plate in the chassis frame, ``P = A Q01 B^T``, from a marker pair's relative pose."""
        return _qmul(_qmul(self.qA, q01), _conj(self.qB))

    def clip(self, g: Sequence[float]) -> tuple[tuple[float, float], bool]:
        """``g`` inside the servo limits, and whether it had to be moved there."""
        if self.lims is None:
            return (g[0], g[1]), False
        (l0, h0), (l1, h1) = self.lims
        c = (min(max(g[0], l0), h0), min(max(g[1], l1), h1))
        return c, c[0] != g[0] or c[1] != g[1]

    def goal(self, qd: Sequence[float], q0: Sequence[float]) -> tuple[tuple[float, float], bool]:
        """The model's servo goals for ``qd`` from the chassis at ``q0``, clipped; and whether clipped."""
        return self.clip(self.predict_one(*self.q01(qd, q0)))


class FrameWatch:
    """The latest mocap frame, each cycle: which frames are new, which were lost, how long tracking has been gone.

    Attributes after :meth:`take`: ``new`` (the frame was not seen before), ``quats``
    (chassis and plate quaternions of the latest frame if valid, else None),
    ``fresh`` (``quats`` of a new valid frame, else None), ``captured`` (when that
    frame was captured, on the loop's clock: its own timestamp shifted by the smallest
    ``arrival - timestamp`` seen, since a loaded machine delays arrivals, not captures;
    ``arrival - latency`` for frames without one), ``untracked`` (the latest new frame
    lacked a body), ``lost`` (frames lost: untracked, or never received), ``chassis`` (the chassis's orientation
    in the world, :class:`ChassisEstimate`, updated from every new valid frame; the first frame's when none is given).

    A loop slower than the mocap sees only every other frame or so; the frames in
    between were received, not lost.  With the client's counters (``stats``, a
    :class:`~spm_mechanism.hardware.mocap.ClientStats`: frames it never received and invalid
    ones) those count; without, the skipped frame numbers and the untracked frames
    the loop saw do.
    """

    def __init__(self, max_gap: float, clock: Callable[[], float], latency: float = 0.002, stats: Any = None,
                 chassis: ChassisEstimate | None = None) -> None:  # fmt: skip
        self.max_gap = max_gap
        self._chassis = chassis
        self.latency = latency
        self._clock = clock
        self._seen_lost = 0
        self._stats = stats if stats is not None and hasattr(stats, "missed_frames") and hasattr(stats, "invalid_frames") else None
        self._base = (stats.missed_frames, stats.invalid_frames) if self._stats is not None else (0, 0)
        self.longest_gap = 0.0
        self.last_ok = clock()
        self.new = False
        self.untracked = False
        self.quats: tuple[Array, Array] | None = None
        self.fresh: tuple[Array, Array] | None = None
        self.captured = 0.0
        self._last_fn: Any = None
        self._offset = math.inf

    @property
    def chassis(self) -> Quat | None:
        """The chassis's orientation estimate (world; None before a valid frame)."""
        return None if self._chassis is None else self._chassis.q

    @property
    def lost(self) -> int:
        """Frames lost since the watch began (see the class docstring)."""
        st = self._stats
        if st is None:
            return self._seen_lost
        return int(st.missed_frames - self._base[0] + st.invalid_frames - self._base[1])

    def reset(self, t: float) -> None:
        """Count a gap from ``t`` (the loop's start), and lost frames from now."""
        self.last_ok = t
        self._seen_lost = 0
        if self._stats is not None:
            self._base = (self._stats.missed_frames, self._stats.invalid_frames)

    def take(self, frame: Any, now: float, tc: float) -> None:
        """Take the cycle's latest frame; raise :class:`ControlError` after ``max_gap`` s without a valid one."""
        fn = getattr(frame, "frame_number", None)
        self.fresh = None
        self.new = frame is not None and (fn is None or fn != self._last_fn)
        if self.new:
            if self._last_fn is not None and fn is not None and fn > self._last_fn + 1:
                self._seen_lost += fn - self._last_fn - 1  # never came, or came and were superseded
            self._last_fn = fn
            self.quats = quats = _frame_quats(frame)
            self.untracked = quats is None
            if quats is None:
                self._seen_lost += 1
            else:
                arrival = _arrival(frame, self._clock)
                stamp = float(getattr(frame, "timestamp", 0.0) or 0.0)
                if stamp > 0.0:
                    self._offset = min(self._offset, arrival - stamp)
                    self.captured = stamp + self._offset
                else:
                    self.captured = arrival - self.latency
                if self._chassis is None:
                    self._chassis = ChassisEstimate(quats[0].tolist())
                else:
                    self._chassis.update(quats[0].tolist(), self.captured)
                if arrival > self.last_ok:
                    self.longest_gap = max(self.longest_gap, arrival - self.last_ok)
                    self.last_ok = arrival
                self.fresh = quats
        elif frame is None:
            self.quats = None
        if now - self.last_ok > self.max_gap:  # no new valid frame: a stale one does not count
            raise ControlError(
                f"mocap lost for {now - self.last_ok:.3f} s (limit {self.max_gap:.3f} s) at t = {tc:.2f} s: motion stopped"
            )


class Policy(Protocol):
    """How the loop turns the desired orientation into servo goals (see :class:`OpenLoop`)."""

    suffix: str  # added to the model's method in the result
    clipped: int  # goals clipped to the servo limits

    def begin(self, setup: Setup, q0_start: Sequence[float]) -> tuple[float, float]:
        """The goals to settle at before the clock runs."""
        ...

    def command(self, tc: float, now: float, watch: FrameWatch) -> tuple[float, float]:
        """This cycle's goals at ``tc`` s into the trajectory (``now`` on the loop's clock)."""
        ...

    def servo_state(self, t: float, pos: Sequence[float]) -> None:
        """The servos' present angles (rad), read at ``t`` on the loop's clock (the read's mid-time)."""
        ...

    def report(self) -> dict[str, Any]:
        """Counters for ``result.io`` (empty for none)."""
        ...


class OpenLoop:
    """The paper's open loop: the model's goals for the desired orientation, ``lookahead`` s ahead."""

    suffix = ""

    def __init__(self) -> None:
        self.clipped = 0
        self._s: Setup | None = None
        self._q0: Sequence[float] = (1.0, 0.0, 0.0, 0.0)

    def begin(self, setup: Setup, q0_start: Sequence[float]) -> tuple[float, float]:
        self._s, self._q0 = setup, q0_start
        return setup.goal(setup.desired(setup.lookahead), q0_start)[0]

    def command(self, tc: float, now: float, watch: FrameWatch) -> tuple[float, float]:
        s = self._s
        assert s is not None
        if watch.chassis is not None:
            self._q0 = watch.chassis
        g, was_clipped = s.goal(s.desired(tc + s.lookahead), self._q0)
        self.clipped += was_clipped
        return g

    def servo_state(self, t: float, pos: Sequence[float]) -> None:
        pass

    def report(self) -> dict[str, Any]:
        return {}


def run(
    servos: ServoLike,
    mocap: MocapLike,
    model: Any,
    traj: Trajectory,
    policy: Policy,
    *,
    rate: float = 200.0,
    settle: float = 1.0,
    limits: Sequence[tuple[float, float]] | None = None,
    lookahead: float = 0.0,
    max_gap: float = 0.5,
    latency: float = 0.002,
    mocap_phase: float | None = None,
    chassis_tau: float = CHASSIS_TAU,
    on_progress: Callable[[float], None] | None = None,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> TrackResult:
    """Track ``traj`` at ``rate`` Hz with ``policy`` (see the module docstring).

    The cycle itself is plain-float arithmetic (quaternions), so its cost is the I/O,
    the model's ``predict_one`` and the policy.  ``max_gap`` s without a valid mocap
    frame (also while waiting for the first) stop the motion with a
    :class:`ControlError`; ``latency`` (s) dates frames that carry no timestamp.
    ``mocap_phase`` (s; None: start at once) phases the loop's grid to the mocap stream
    (:func:`mocap_phased_start`).  The chassis's orientation the commands are made relative to is
    :class:`ChassisEstimate`'s with ``chassis_tau`` (s; 0: each frame's own, as the paper's loop), and the
    trajectory is anchored to that estimate at the settle's end.
    """
    if not (lookahead >= 0.0 and math.isfinite(lookahead)):
        raise ValueError(f"lookahead {lookahead} s must be >= 0")
    if rate <= 0 or not math.isfinite(rate):
        raise ValueError(f"loop rate {rate} Hz must be positive")
    if mocap_phase is not None and not (0.0 <= mocap_phase < 1.0 / rate):
        raise ValueError(f"mocap phase {mocap_phase * 1e3:g} ms must be >= 0 and under the loop's period")
    period = 1.0 / rate
    proj, flags, dist = project_trajectory(traj)
    setup = Setup(model, proj, limits, lookahead, period)
    first = None
    t_wait = clock()
    first_frame = None
    while first is None:
        first_frame = mocap.wait_frame(max_gap)
        first = _frame_quats(first_frame)
        if first is None and clock() - t_wait > max_gap:
            raise ControlError(f"no valid chassis and plate frame from mocap in {max_gap:.2f} s")
    q0_start = tuple(float(v) for v in first[0])
    chassis = ChassisEstimate(q0_start, chassis_tau)
    setup.start(q0_start)

    servos.configure(mode="position")
    servos.enable()
    servos.write_positions(*policy.begin(setup, q0_start))
    t_settle = clock()
    seen = getattr(first_frame, "frame_number", None)
    while clock() - t_settle < settle:
        read = clock()
        pos, _ = servos.read_state()
        policy.servo_state(0.5 * (read + clock()), pos)
        f = mocap.latest()
        fn = getattr(f, "frame_number", None)
        fq = _frame_quats(f) if f is not None and (fn is None or fn != seen) else None
        if fq is not None:
            seen = fn
            chassis.update(fq[0].tolist(), clock())
        sleep(0.01)
    # the trajectory's anchor: the chassis estimated over the settle, not one noisy frame (the policies take the
    # chassis from the watch every cycle; their starting goals, from the first frame, differ by its noise only)
    setup.start(chassis.q)

    # a policy that starts moving before the path does (a path that starts at speed: control.feedforward) asks for
    # cycles ahead of its start; they are recorded like the rest, the desired orientation held at the path's start
    preroll = max(float(getattr(policy, "preroll", 0.0)), 0.0)
    n_max = int(math.ceil((traj.duration + preroll) * rate)) + 2
    T = [0.0] * n_max
    W = [0.0] * n_max
    C = [math.nan] * n_max
    G: list[tuple[float, float]] = [(0.0, 0.0)] * n_max
    S: list[tuple[float, float]] = [(0.0, 0.0)] * n_max
    QD: list[Quat] = [(1.0, 0.0, 0.0, 0.0)] * n_max
    Q0a: list[Any] = [None] * n_max
    Q1a: list[Any] = [None] * n_max
    J = [0] * n_max
    watch = FrameWatch(max_gap, clock, latency, getattr(mocap, "stats", None), chassis)
    timer = looptimer.for_loop(period, clock, sleep, n_max)
    first_cycle = timer.start(None if mocap_phase is None else mocap_phased_start(mocap, clock, mocap_phase, max_gap))
    watch.reset(first_cycle)
    t0 = first_cycle + preroll  # the path's time 0
    index_at = proj.index_at
    duration = traj.duration
    n = 0
    while n < n_max:
        start = timer.wait()
        tc = start - t0
        if tc > duration:
            break
        watch.take(mocap.latest(), start, tc)
        g = policy.command(tc, start, watch)
        speeds = getattr(policy, "speeds", None)
        if speeds is None:
            servos.write_positions(g[0], g[1])
        else:  # a policy that plans the servos' speed too (control.feedforward)
            servos.write_profile_positions(g[0], g[1], speeds[0], speeds[1])
        read = clock()
        pos, _vel = servos.read_state()
        end = clock()
        policy.servo_state(0.5 * (read + end), pos)  # the servos answered about mid-read
        T[n], W[n], G[n], QD[n] = tc, end - start, (g[0], g[1]), setup.desired(tc)
        S[n] = (float(pos[0]), float(pos[1]))
        if watch.quats is not None:
            Q0a[n], Q1a[n] = watch.quats
            C[n] = watch.captured - t0
        i, a = index_at(tc)
        J[n] = i + 1 if a >= 0.5 else i
        n += 1
        if on_progress is not None:
            on_progress(max(tc, 0.0))
    io = _stats_dict(getattr(servos, "stats", None))
    io["loop"] = timer.timing(n).to_json()
    extra = policy.report()
    if extra:
        io.update(extra)
    ok = np.array([q is not None for q in Q1a[:n]], dtype=bool)
    actual = np.full((n, 3, 3), np.nan)
    if ok.any():
        from spm_mechanism.dataset import relative_quaternion

        q0s = np.array([q for q in Q0a[:n] if q is not None])
        q1s = np.array([q for q in Q1a[:n] if q is not None])
        actual[ok] = setup.A @ quat_to_matrix(relative_quaternion(q0s, q1s)) @ setup.B.T
    desired_R = quat_to_matrix(np.array(QD[:n])) if n else np.zeros((0, 3, 3))
    idx = np.array(J[:n], dtype=np.int64)
    return TrackResult(
        traj.name, getattr(model, "method", "?") + policy.suffix, rate, np.array(T[:n]), desired_R, flags[idx], dist[idx],
        np.array(G[:n]).reshape(n, 2), np.array(S[:n]).reshape(n, 2), actual, np.array(W[:n]), policy.clipped,
        watch.lost, io, lookahead, np.array(C[:n]),
    )  # fmt: skip


#: A fair ``mocap_phase`` (s): how long after a frame's (undelayed) arrival the loop's cycles start.  Wide enough
#: for most of the arrivals' jitter on a loaded machine (a frame that comes after its cycle has started ages a
#: whole frame period: at 0.3 ms one cycle in five to eight did so on the simulators under load), small beside the
#: 3.3 ms between frames at 300 Hz.
MOCAP_PHASE = 0.6e-3
#: Frames :func:`mocap_phased_start` reads the stream's grid from (0.1 s at 300 Hz).
PHASE_FRAMES = 30


def mocap_phased_start(mocap: MocapLike, clock: Callable[[], float], phase: float, timeout: float,
                       frames: int = PHASE_FRAMES) -> float:  # fmt: skip
    """When to release a loop's first cycle so that its cycles start ``phase`` s after a mocap frame arrives.

    A loop takes the latest frame at the start of each cycle, so the frame is older than the
    cycle by the mocap's latency plus the time since it arrived; with the grid started at
    an arbitrary instant that second part is anywhere in a frame period, and on a moving
    path it puts ``speed x age`` between what the loop sees and where the plate is.  Started
    just after an arrival, a loop at the mocap's rate (or a divisor of it) always sees a frame
    ``phase`` s old, and one at another rate the least mean age the two rates allow (200 Hz
    against 300 Hz: frames ``phase`` and a third of a frame period old in turn, a mean of
    ``phase + 0.83`` ms instead of 0.83 to 2.5 ms by the phase it happened to start at).

    One arrival is a poor anchor (a frame delayed by a busy machine shifts the whole run), so
    the stream's grid is taken from ``frames`` frames: their capture timestamps give the frame
    period and the grid, the least ``arrival - timestamp`` the transport the frames take when
    nothing delays them; the release is the next arrival on that grid, plus ``phase``.
    Frames without timestamps fall back to the last one's arrival.  Both clocks run on: over a
    run of seconds a rig's mocap and host clocks drift by microseconds.
    """
    got = [mocap.wait_frame(timeout) for _ in range(max(frames, 1))]
    stamps = [(float(getattr(f, "timestamp", 0.0) or 0.0), getattr(f, "frame_number", None), _arrival(f, clock)) for f in got]
    if len(stamps) < 2 or any(st <= 0.0 or fn is None for st, fn, _ in stamps):
        return stamps[-1][2] + phase
    steps = [(b[0] - a[0]) / (b[1] - a[1]) for a, b in zip(stamps, stamps[1:]) if b[1] > a[1]]
    if not steps:
        return stamps[-1][2] + phase
    period = float(np.median(steps))
    transport = min(arr - st for st, _, arr in stamps)
    last = stamps[-1][0] + transport  # when the last frame would have arrived undelayed
    now = clock()
    k = max(0, math.ceil((now - last - phase) / period)) if period > 0 else 0
    return last + k * period + phase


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
    mocap_phase: float | None = None,
    on_progress: Callable[[float], None] | None = None,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> TrackResult:
    """Open-loop tracking of ``traj`` at ``rate`` Hz through ``model`` (:class:`OpenLoop` in :func:`run`).

    The servos first go to the trajectory's start and wait ``settle`` s.  Goals outside
    ``limits`` (rad per servo) are clipped and counted; ``mocap_timeout`` s without a
    valid frame stop the motion.  ``lookahead`` (s, default 0 as in the paper) commands
    the desired orientation that far ahead, to make up for the servos' and the mocap's
    lag (see :func:`estimate_lag`); the result still compares with the desired
    orientation at each cycle's own time.  ``mocap_phase`` as :func:`run`'s.
    """
    return run(servos, mocap, model, traj, OpenLoop(), rate=rate, settle=settle, limits=limits, lookahead=lookahead,
               max_gap=mocap_timeout, mocap_phase=mocap_phase, on_progress=on_progress, clock=clock, sleep=sleep)  # fmt: skip


def _stats_dict(stats: Any) -> dict[str, Any]:
    """A driver's counters (a dataclass snapshot) as a JSON-ready dict; empty when it has none."""
    import dataclasses

    if stats is None or not dataclasses.is_dataclass(stats):
        return {}
    return {k: v for k, v in dataclasses.asdict(stats).items() if isinstance(v, (int, float, str, bool))}
