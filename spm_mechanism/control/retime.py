"""The same geometric path, as fast as the servos allow: time-optimal, then jerk-limited.

:func:`retime` takes the model's servo path along a trajectory (:func:`spm_mechanism.control.limits.servo_path`)
and finds the fastest timing of it under the servos' velocity and acceleration limits
with TOPP-RA (the ``toppra`` package: time-optimal path parameterization by reachability
analysis, which keeps the path and changes only the speed along it; imported here, in
the one function that needs it).  The path parameter is the trajectory's own time ``s``;
TOPP-RA's answer is ``s(t)`` with ``ds/dt`` continuous and ``d2s/dt2`` piecewise
constant, so the jerk it leaves is unbounded.  A moving average of ``s(t)`` over
:data:`SMOOTHING` bounds the jerk (``d3s/dt3 <= 2 max|d2s/dt2| / SMOOTHING``); the smoothed
timing is then checked on the servo path itself and, where it passes a limit (the
average can move speed from a slow stretch onto a fast one), slowed uniformly until
speed, acceleration and jerk all keep within :data:`RETIME_MARGIN` of the limits.

The acceleration limit falls with speed (the motor's torque runs down its speed-torque
line, :class:`spm_mechanism.control.limits.MotionLimits`): ``a(v) = a0 (1 - |v| / v0)`` is
not a convex constraint in TOPP-RA's terms (linear in ``ds/dt`` squared), so TOPP-RA plans
with the limit at rest, ``a0``, and the final check and slow-down take the limit at each
sample's own speed.  (Taking bounds per gridpoint from the previous solution's speeds and
solving again was tried: the passes alternate between slow and fast timings, 3.5 to 3.9 s
for the 2 s sweep; the time-optimal timing accelerates where it is slow, so the slow-down
it needs for the falling limit was 8 %, no more than the jerk's.)

Where the path turns a corner in servo space (the Euler sweep's joins between its roll,
pitch and combined parts), a finite acceleration has to stop there: the retimed path
comes to rest at each corner, as the geometry asks.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from spm_mechanism.control.limits import MotionLimits, derivatives, servo_path
from spm_mechanism.control.trajectory import Trajectory, TrajectoryError
from spm_mechanism.kinematics.rotations import quat_to_matrix

Array = NDArray[np.float64]

#: Share of each limit a retimed path may use: the closed loop needs the rest to correct.
RETIME_MARGIN = 0.9
#: Width of the moving average that bounds the jerk of the time-optimal timing, s.
SMOOTHING = 0.1
SAMPLE = 0.005  # s between the retimed trajectory's samples


@dataclass(frozen=True, slots=True)
class Retimed:
    """A retimed trajectory and what it asks of the servos (peaks over both, rad/s^k)."""

    trajectory: Trajectory
    original_duration: float
    limits: MotionLimits
    peak_velocity: float
    peak_acceleration: float
    peak_jerk: float
    slowed: float  # the uniform slow-down after smoothing (1: none)
    plan_seconds: float

    @property
    def duration(self) -> float:
        return self.trajectory.duration

    def to_json(self) -> dict[str, Any]:
        """Seconds and degrees."""
        return {"duration_s": self.duration, "original_duration_s": self.original_duration,
                "peak_velocity_deg_s": math.degrees(self.peak_velocity),
                "peak_acceleration_deg_s2": math.degrees(self.peak_acceleration),
                "peak_jerk_deg_s3": math.degrees(self.peak_jerk), "planned_to": self.limits.to_json(),
                "slowed_after_smoothing": self.slowed, "plan_seconds": self.plan_seconds,
                "method": "toppra (TOPP-RA), moving average for the jerk"}  # fmt: skip


def _time_optimal(t: Array, theta: Array, limits: MotionLimits) -> tuple[Array, Array, Array]:
    """TOPP-RA on the servo path ``theta(s)``, ``s = t``: gridpoints ``s``, the times ``t(s)`` reaching them, ``ds/dt``."""
    import toppra
    import toppra.algorithm
    import toppra.constraint

    toppra.setup_logging("WARNING")
    path = toppra.SplineInterpolator(t, theta)
    # gridpoints at the path's own samples (the constraints hold there: a corner between two
    # gridpoints would go unseen), at most 20000
    grid = t if len(t) <= 20000 else np.linspace(t[0], t[-1], 20000)
    v, a = limits.velocity, limits.acceleration
    n = theta.shape[1]
    constraints = [toppra.constraint.JointVelocityConstraint(np.array([[-v, v]] * n)),
                   toppra.constraint.JointAccelerationConstraint(np.array([[-a, a]] * n))]  # fmt: skip
    inst = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid,
                                   parametrizer="ParametrizeConstAccel")  # fmt: skip
    out = inst.compute_parameterization(0.0, 0.0)
    sd = None if out is None else out[1]
    if sd is None or not np.all(np.isfinite(sd)):
        raise TrajectoryError("retime: no timing of the path keeps within the servo limits (TOPP-RA found none)")
    s = np.asarray(inst.gridpoints, dtype=float)
    sd = np.maximum(np.asarray(sd, dtype=float), 0.0)
    # constant acceleration between gridpoints: each step takes 2 ds / (sd_i + sd_i+1)
    step = 2.0 * np.diff(s) / np.maximum(sd[1:] + sd[:-1], 1e-12)
    return s, np.concatenate([[0.0], np.cumsum(step)]), sd


def _slowdown(v: Array, a: Array, j: Array, lim: MotionLimits) -> float:
    """The least uniform slow-down ``k >= 1`` (times ``k``: speeds ``/ k``, accelerations ``/ k^2``) that keeps
    ``v``, ``a``, ``j`` within ``lim``, the acceleration's at each sample's own (slowed) speed."""
    pv, pj = float(np.abs(v).max()), float(np.abs(j).max())
    av, aa = np.abs(v).ravel(), np.abs(a).ravel()
    # a / k^2 <= a0 (1 - v / (k v0))  <=>  a0 k^2 - (a0 v / v0) k - a >= 0
    b = lim.acceleration * av / lim.no_load_speed
    ka = float(np.max((b + np.sqrt(b * b + 4.0 * lim.acceleration * aa)) / (2.0 * lim.acceleration)))
    return max(1.0, pv / lim.velocity, ka, (pj / lim.jerk) ** (1.0 / 3.0))


def _smooth(s_of_t: Array, stops: Array, width: int) -> Array:
    """Moving average of a timing ``s(t)`` sampled every :data:`SAMPLE`, piece by piece between its ``stops``.

    Each piece (from rest to rest: the ends and the corners where the time-optimal timing
    stops) is averaged with its ends held, so the smoothed timing still stops there; each
    piece grows by ``width`` samples.
    """
    kernel = np.full(width, 1.0 / width)
    pieces = []
    for a, b in zip(stops[:-1], stops[1:]):
        seg = s_of_t[a : b + 1]
        pad = np.concatenate([np.full(width, seg[0]), seg, np.full(width, seg[-1])])
        sm = np.convolve(pad, kernel, mode="valid")
        pieces.append(sm if not pieces else sm[1:])
    return np.concatenate(pieces)


def _stops(t_grid: Array, sd: Array, tu: Array) -> Array:
    """Indices into ``tu`` where the timing comes to rest: its ends and every local minimum of ``ds/dt`` near 0."""
    peak = float(sd.max())
    rest = [i for i in range(1, len(sd) - 1) if sd[i] <= sd[i - 1] and sd[i] <= sd[i + 1] and sd[i] < 1e-3 * peak]
    idx = np.unique(np.concatenate([[0], np.searchsorted(tu, t_grid[rest]), [len(tu) - 1]]).clip(0, len(tu) - 1))
    return idx


def retime(traj: Trajectory, model: Any, limits: MotionLimits, *, margin: float = RETIME_MARGIN) -> Retimed:
    """``traj``'s orientations, timed as fast as ``margin`` of ``limits`` allows (see the module docstring)."""
    if not 0.0 < margin <= 1.0:
        raise ValueError(f"retime margin {margin} must be in (0, 1]")
    started = time.perf_counter()
    lim = limits.scaled(margin)
    t, theta = servo_path(traj, model)
    s_grid, t_grid, sd = _time_optimal(t, theta, lim)
    tu = np.arange(0.0, t_grid[-1] + SAMPLE, SAMPLE)
    s_u = np.interp(tu, t_grid, s_grid)
    s_u = _smooth(s_u, _stops(t_grid, sd, tu), max(2, int(round(SMOOTHING / SAMPLE))))
    tu = np.arange(len(s_u)) * SAMPLE
    # the servo path under this timing, and the uniform slow-down that keeps it within every limit
    th = np.stack([np.interp(s_u, t, theta[:, k]) for k in range(theta.shape[1])], axis=-1)
    _, v, a, j = derivatives(tu, th)
    pv, pa, pj = (float(np.abs(d).max()) for d in (v, a, j))
    k = _slowdown(v, a, j, lim)
    tu = tu * k
    # the same orientations, at the new times
    q = traj._q
    qs = np.stack([np.interp(s_u, traj.t, q[:, i]) for i in range(4)], axis=-1)
    qs /= np.linalg.norm(qs, axis=1, keepdims=True)
    keep = np.concatenate([[True], np.diff(tu) > 0])
    out = Trajectory(traj.name, tu[keep], quat_to_matrix(qs[keep]))
    return Retimed(out, traj.duration, lim, pv / k, pa / k**2, pj / k**3, k, time.perf_counter() - started)
