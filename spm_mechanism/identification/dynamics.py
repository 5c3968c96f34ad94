"""The servo-and-mechanism dynamics, identified from what ``spm collect`` records.

Two parts, each fitted by least squares and kept with its uncertainty:

* :class:`ServoResponse`, per servo, from a short position-mode excitation run
  (``spm collect --excite SECONDS``: goal steps small and large, the goals and the
  present positions at the loop's rate): a dead time ``delay`` (s, the bus and the
  servo's own cycle), a first-order lag ``time_constant`` (s, the position loop's
  bandwidth is ``1 / (2 pi time_constant)``), and the speed and acceleration the large
  steps reach (the limits that bind).  The model, per servo::

      x' = clip((goal(t - delay) - x) / time_constant, -v_max, v_max)

  A lag shorter than the record resolves (half its sample period) is reported as that
  bound: the loop cannot see a faster servo.

* :class:`LoadResponse`, from the data set's paths and the kinematic model fitted to them:
  what is left of the model's servo-space error ``d = theta - model^-1(Q01)`` explained by
  the mechanism's statics and dynamics: the gravity regressors of
  :mod:`spm_mechanism.control.adaptive` (the plate's and a payload's weight through the
  compliance; the payload itself is not in the data when it is unseen), hinge springs
  (``d`` linear in ``theta``) and inertia (``d`` linear in ``theta''``, the servos'
  acceleration along the path).  Terms within three standard errors of zero are
  reported and dropped from the feedforward.

(No control import: the regressors are recomputed here, vectorised, as
:mod:`spm_mechanism.control.adaptive` has them one pose at a time.)
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spm_mechanism.identification.fitting import IdentifyError

Array = NDArray[np.float64]
SIGNIFICANT = 3.0  # standard errors: a load term smaller than this is taken as zero
SPAN = 0.02  # s: the excitation's speeds and accelerations are differences over this


@dataclass(frozen=True, slots=True)
class ServoResponse:
    """Per-servo dead time and lag (s), and the largest speed (rad/s) and acceleration (rad/s^2) seen.

    ``resolution`` (s) is half the record's sample period: a lag or delay at that bound
    means "at most this".  ``rms`` (rad) is the fit's residual per servo.
    """

    delay: tuple[float, float]
    time_constant: tuple[float, float]
    velocity_limit: tuple[float, float]
    acceleration_limit: tuple[float, float]
    rms: tuple[float, float]
    resolution: float
    samples: int

    def to_json(self) -> dict[str, Any]:
        """Milliseconds, degrees and hertz for people; :meth:`from_json` reads it back."""
        return {
            "delay_ms": [v * 1e3 for v in self.delay], "time_constant_ms": [v * 1e3 for v in self.time_constant],
            "bandwidth_hz": [1.0 / (2 * math.pi * max(v, self.resolution)) for v in self.time_constant],
            "velocity_limit_deg_s": [math.degrees(v) for v in self.velocity_limit],
            "acceleration_limit_deg_s2": [math.degrees(v) for v in self.acceleration_limit],
            "rms_deg": [math.degrees(v) for v in self.rms], "resolution_ms": self.resolution * 1e3,
            "samples": self.samples,
        }  # fmt: skip

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ServoResponse:
        pair = lambda k, f: (float(d[k][0]) * f, float(d[k][1]) * f)  # noqa: E731
        r = math.radians(1.0)
        return cls(pair("delay_ms", 1e-3), pair("time_constant_ms", 1e-3), pair("velocity_limit_deg_s", r),
                   pair("acceleration_limit_deg_s2", r), pair("rms_deg", r), float(d["resolution_ms"]) * 1e-3,
                   int(d["samples"]))  # fmt: skip


def simulate_servo(t: Array, goal_t: Array, goal: Array, x0: float, delay: ArrayLike, tau: ArrayLike, vmax: float,
                   step: float = 1e-3) -> Array:  # fmt: skip
    """The model's positions at times ``t``, shape ``(delays, lags, len(t))``, for goals ``goal`` written at
    ``goal_t`` (held between writes), for every dead time in ``delay`` and lag in ``tau`` at once."""
    delays = np.atleast_1d(np.asarray(delay, dtype=float))
    taus = np.atleast_1d(np.asarray(tau, dtype=float))
    grid = np.arange(t[0], t[-1] + step, step)
    idx = np.searchsorted(goal_t, grid[None, :] - delays[:, None], side="right") - 1  # (delays, grid)
    g = np.where(idx >= 0, goal[np.clip(idx, 0, len(goal) - 1)], x0)
    gain = np.where(taus <= step, 1.0, 1.0 - np.exp(-step / np.maximum(taus, 1e-12)))  # exact first order per step
    lim = vmax * step
    x = np.full((len(delays), len(taus)), float(x0))
    out = np.empty((len(delays), len(taus), len(grid)))
    for i in range(len(grid)):
        x = x + np.clip((g[:, i : i + 1] - x) * gain, -lim, lim)
        out[:, :, i] = x
    # linear interpolation at t, for every (delay, lag) row at once
    j = np.clip(np.searchsorted(grid, t) - 1, 0, len(grid) - 2)
    w = np.clip((t - grid[j]) / step, 0.0, 1.0)
    return out[:, :, j] * (1.0 - w) + out[:, :, j + 1] * w


def _step_speed(t: Array, goal_t: Array, goal: Array, theta: Array, big: float = math.radians(10.0)) -> float:
    """The speed the large goal steps run at: the slope of a line through the reads between a tenth and half
    of each step (least squares: a read late or early moves it little; before half-way a lagging servo
    still runs at its limit); the median over steps."""
    change = np.flatnonzero(np.abs(np.diff(goal)) > big) + 1
    slopes = []
    for n, i in enumerate(change):
        t_end = goal_t[change[n + 1]] if n + 1 < len(change) else t[-1]
        start, target = float(np.interp(goal_t[i], t, theta)), float(goal[i])
        m = (t >= goal_t[i]) & (t < t_end)
        frac = (theta[m] - start) / (target - start)
        sel = (frac > 0.1) & (frac < 0.5)
        if sel.sum() >= 4:
            slopes.append(abs(float(np.polyfit(t[m][sel], theta[m][sel], 1)[0])))
    return float(np.median(slopes)) if slopes else math.nan


def fit_servo_response(t: ArrayLike, goal_t: ArrayLike, goal: ArrayLike, theta: ArrayLike) -> ServoResponse:
    """Fit :class:`ServoResponse` to an excitation record: goals ``goal`` (N, 2) written at ``goal_t``,
    present positions ``theta`` (M, 2) read at ``t`` (s, rad)."""
    t, goal_t = np.asarray(t, dtype=float), np.asarray(goal_t, dtype=float)
    goal, theta = np.asarray(goal, dtype=float), np.asarray(theta, dtype=float)
    if len(t) < 20 or len(goal_t) < 2 or theta.shape != (len(t), 2) or goal.shape != (len(goal_t), 2):
        raise IdentifyError(f"excitation record too short or malformed ({len(t)} reads, {len(goal_t)} goals)")
    dt = float(np.median(np.diff(t)))
    res = 0.5 * dt
    taus = np.concatenate([[0.0], np.geomspace(5e-4, 0.2, 40)])
    delays = np.arange(0.0, 0.0305, 0.001)
    fit: list[tuple[float, float, float, float, float]] = []
    # acceleration reached: differences over SPAN (reads come irregularly and in 0.088 deg ticks:
    # differences of neighbours would be mostly noise)
    grid = np.arange(t[0], t[-1], SPAN / 4)
    for k in range(2):
        x = np.interp(grid, t, theta[:, k])
        v = np.abs(x[4:] - x[:-4]) / SPAN
        amax = float(np.percentile(np.abs(v[4:] - v[:-4]) / SPAN, 99.0))
        vmax = _step_speed(t, goal_t, goal[:, k], theta[:, k])
        if not math.isfinite(vmax):
            vmax = float(np.percentile(v, 99.0))
        # dead time on a 1 ms grid, lag on a geometric one (16 % steps), all simulated at once; then once
        # more on a grid ten times finer around the best
        d_grid, t_grid = delays, taus
        for _ in range(2):
            sim = simulate_servo(t, goal_t, goal[:, k], float(theta[0, k]), d_grid, t_grid, vmax)
            sse = np.sum((sim - theta[:, k]) ** 2, axis=2)
            i, j = np.unravel_index(int(np.argmin(sse)), sse.shape)
            d0, t0, best = float(d_grid[i]), float(t_grid[j]), float(sse[i, j])
            d_grid = np.clip(d0 + np.linspace(-0.001, 0.001, 9), 0.0, None)
            t_grid = np.clip(t0 * np.linspace(0.85, 1.15, 13), 0.0, None) if t0 > 0 else np.linspace(0.0, 5e-4, 6)
        fit.append((d0, t0, vmax, amax, math.sqrt(best / len(t))))
    col = lambda j: (fit[0][j], fit[1][j])  # noqa: E731
    return ServoResponse(col(0), col(1), col(2), col(3), col(4), res, len(t))


# ------------------------------------------------------------------ load terms

LOAD_TERMS = ("gravity c m_x", "gravity c m_y", "gravity c m_z", "gravity k m_x", "gravity k m_y", "gravity k m_z",
              "spring 1<-1", "spring 1<-2", "spring 2<-1", "spring 2<-2",
              "inertia 1<-1", "inertia 1<-2", "inertia 2<-1", "inertia 2<-2")  # fmt: skip


def _jac_cols(t1: Array, t2: Array) -> tuple[Array, Array]:
    """The Jacobian's columns (N, 3) at right-angled links (as :mod:`spm_mechanism.control.adaptive` has them)."""
    s1, c1, s2, c2 = np.sin(t1), np.cos(t1), np.sin(t2), np.cos(t2)
    d2 = s1 * s1 + (c1 * c2) ** 2
    p1, p2 = c2 / d2, s1 * c1 * s2 / d2
    a = np.stack([p1 * c2, np.zeros_like(t1), -p1 * s2], axis=-1)
    b = np.stack([p2 * c2, np.ones_like(t1), -p2 * s2], axis=-1)
    return a, b


def load_regressors(theta: ArrayLike, P: ArrayLike, g_hat: ArrayLike, accel: ArrayLike) -> Array:
    """Regressors (N, 2, 14) of the servo-space error for :data:`LOAD_TERMS` at servo angles ``theta`` (N, 2), plate
    rotations ``P`` (N, 3, 3), gravity directions ``g_hat`` (N, 3 or 3,), servo accelerations ``accel`` (N, 2)."""
    th = np.atleast_2d(np.asarray(theta, dtype=float))
    P = np.asarray(P, dtype=float).reshape(-1, 3, 3)
    acc = np.atleast_2d(np.asarray(accel, dtype=float))
    g = np.broadcast_to(np.asarray(g_hat, dtype=float), (len(th), 3))
    a, b = _jac_cols(th[:, 0], th[:, 1])
    J = np.stack([a, b], axis=-1)  # (N, 3, 2)
    Jp = np.linalg.solve(np.einsum("nki,nkj->nij", J, J), np.transpose(J, (0, 2, 1)))  # (N, 2, 3)
    gx = np.zeros((len(th), 3, 3))
    gx[:, 0, 1], gx[:, 0, 2], gx[:, 1, 0] = -g[:, 2], g[:, 1], g[:, 2]
    gx[:, 1, 2], gx[:, 2, 0], gx[:, 2, 1] = -g[:, 0], -g[:, 1], g[:, 0]
    X = gx @ P  # the payload's torque is -X m
    out = np.zeros((len(th), 2, len(LOAD_TERMS)))
    out[:, :, 0:3] = Jp @ X
    out[:, :, 3:6] = np.transpose(J, (0, 2, 1)) @ X
    for row in range(2):
        out[:, row, 6 + 2 * row : 8 + 2 * row] = th
        out[:, row, 10 + 2 * row : 12 + 2 * row] = acc
    return out


@dataclass(frozen=True, slots=True)
class LoadResponse:
    """Coefficients of :data:`LOAD_TERMS` (rad per regressor unit), their standard errors, the fit's rms (rad)."""

    coef: tuple[float, ...]
    stderr: tuple[float, ...]
    rms_before: float
    rms_after: float
    rows: int

    def significant(self) -> Array:
        """The coefficients, with those within :data:`SIGNIFICANT` standard errors of zero set to zero."""
        c, s = np.asarray(self.coef), np.asarray(self.stderr)
        return np.where(np.abs(c) > SIGNIFICANT * s, c, 0.0)

    def to_json(self) -> dict[str, Any]:
        return {"terms": list(LOAD_TERMS), "coef": list(self.coef), "stderr": list(self.stderr),
                "significant": [bool(v) for v in self.significant() != 0.0],
                "rms_before_deg": math.degrees(self.rms_before), "rms_after_deg": math.degrees(self.rms_after),
                "rows": self.rows}  # fmt: skip

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> LoadResponse:
        return cls(tuple(float(v) for v in d["coef"]), tuple(float(v) for v in d["stderr"]),
                   math.radians(float(d["rms_before_deg"])), math.radians(float(d["rms_after_deg"])), int(d["rows"]))  # fmt: skip


def _gravity_dirs(q0: Array, qA: Array, up: str) -> Array:
    """Gravity's unit direction in the chassis frame for chassis-marker quaternions ``q0`` (N, 4), world ``up``."""
    from spm_mechanism.kinematics.rotations import quat_to_matrix

    axis = np.zeros(3)
    axis["xyz".index(up[-1])] = -1.0 if up.startswith("-") else 1.0
    R_world_chassis = quat_to_matrix(q0) @ quat_to_matrix(qA).T  # chassis marker -> chassis frame
    return np.einsum("nji,j->ni", R_world_chassis, -axis)


def fit_load(data: Any, model: Any, *, up: str = "y") -> LoadResponse:
    """Fit :class:`LoadResponse` to a data set's residuals under ``model`` (see the module docstring)."""
    from spm_mechanism.kinematics.rotations import quat_from_matrix, quat_to_matrix

    if data.theta is None or len(data) < 50:
        raise IdentifyError(f"load fit needs at least 50 rows with servo angles, got {len(data)}")
    d = data.theta - np.asarray(model.predict(data.q01), dtype=float)
    A, B = model.frames.chassis, model.frames.plate
    P = A @ quat_to_matrix(data.q01) @ B.T
    g = _gravity_dirs(data.q0, quat_from_matrix(A), up)
    acc = np.zeros_like(data.theta)
    for p in np.unique(data.path):  # each path's acceleration along its own time
        m = data.path == p
        if m.sum() >= 5:
            t = data.t[m]
            acc[m] = np.stack([np.gradient(np.gradient(data.theta[m, k], t), t) for k in range(2)], axis=-1)
    X = load_regressors(data.theta, P, g, acc).reshape(-1, len(LOAD_TERMS))
    y = d.reshape(-1)
    scale = np.linalg.norm(X, axis=0)
    scale[scale == 0.0] = 1.0
    sol, *_ = np.linalg.lstsq(X / scale, y, rcond=None)
    coef = sol / scale
    r = y - X @ coef
    dof = max(len(y) - len(coef), 1)
    sigma2 = float(r @ r) / dof
    # a term the paths do not excite (gravity along one axis on a level rig) has no standard error to give
    cov = np.linalg.pinv((X / scale).T @ (X / scale), rcond=1e-10) * sigma2
    err = np.sqrt(np.clip(np.diag(cov), 0.0, None)) / scale
    err = np.where(np.isfinite(err) & (err > 0), err, np.inf)
    return LoadResponse(tuple(float(v) for v in coef), tuple(float(v) for v in err), float(np.sqrt(np.mean(y**2))),
                        float(np.sqrt(np.mean(r**2))), int(len(data)))  # fmt: skip


@dataclass(frozen=True, slots=True)
class Dynamics:
    """What :func:`identify` found: the servos' response, the load terms, and how long it took (s)."""

    servo: ServoResponse
    load: LoadResponse | None
    identify_seconds: float

    def to_json(self) -> dict[str, Any]:
        return {"servo": self.servo.to_json(), "load": None if self.load is None else self.load.to_json(),
                "identify_seconds": self.identify_seconds}  # fmt: skip

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Dynamics:
        try:
            load = None if d.get("load") is None else LoadResponse.from_json(d["load"])
            return cls(ServoResponse.from_json(d["servo"]), load, float(d.get("identify_seconds", 0.0)))
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise IdentifyError(f"dynamics record is malformed ({exc.__class__.__name__}: {exc})") from None


def identify(data: Any, model: Any, *, up: str = "y") -> Dynamics:
    """The dynamics of the rig behind ``data`` (its sidecar's ``excitation`` record, its paths under ``model``)."""
    started = time.perf_counter()
    rec = data.meta.get("excitation")
    if not isinstance(rec, dict):
        raise IdentifyError("the data set has no excitation record: collect it with spm collect --excite SECONDS")
    try:
        t, gt = np.asarray(rec["t"], dtype=float), np.asarray(rec["goal_t"], dtype=float)
        goal, theta = np.radians(np.asarray(rec["goal_deg"], dtype=float)), np.radians(np.asarray(rec["theta_deg"], dtype=float))
    except (KeyError, TypeError, ValueError) as exc:
        raise IdentifyError(f"excitation record is malformed ({exc.__class__.__name__}: {exc})") from None
    servo = fit_servo_response(t, gt, goal, theta)
    load = fit_load(data, model, up=up)
    return Dynamics(servo, load, time.perf_counter() - started)
