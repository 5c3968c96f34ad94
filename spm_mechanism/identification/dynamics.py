"""The servo-and-mechanism dynamics, identified from what ``spm collect`` records.

Two parts, each fitted by least squares and kept with its uncertainty:

* :class:`ServoResponse`, per servo, from a short position-mode excitation run
  (``spm collect --excite SECONDS``: goal steps small and large, the goals and the
  present positions at the loop's rate).  A position-controlled servo (the XM430's
  proportional position loop driving a DC motor) answers its desired trajectory as a
  second-order system behind a dead time, held back by friction and saturated by its
  motor::

      p  = goal(t - delay) through the profile (at most ``profile_velocity``)
      x'' = clip(w^2 dz(p - x) - 2 zeta w x', +-a_max),   |x'| <= v_max

  ``dz`` a deadzone of ``deadband`` (the Coulomb friction the loop's gain cannot pass: the
  servo stops that far short of a goal), ``w`` the natural frequency, ``zeta`` the damping.
  It follows a ramp ``2 zeta / w`` behind (``time_constant``, the lag a first-order model
  would give the same ramp), and its position bandwidth is the frequency where the
  response falls to -3 dB.  Dead time, frequency and damping are found by a grid search on
  the simulated record (all at once, vectorised), refined once on a finer grid; the
  deadband from where the holds settle, the speed and acceleration from the large steps.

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
    """Per servo: dead time (s), ramp lag ``time_constant`` (s), the largest speed (rad/s) and acceleration
    (rad/s^2) seen, the fit's rms (rad); the second-order figures ``natural_frequency`` (rad/s), ``damping`` and
    ``deadband`` (rad).

    ``resolution`` (s) is half the record's sample period: a dead time at that bound means
    "at most this".  A record from before the second-order model (a first-order lag
    ``time_constant``) reads back with ``natural_frequency`` infinite.
    """

    delay: tuple[float, float]
    time_constant: tuple[float, float]
    velocity_limit: tuple[float, float]
    acceleration_limit: tuple[float, float]
    rms: tuple[float, float]
    resolution: float
    samples: int
    natural_frequency: tuple[float, float] = (math.inf, math.inf)
    damping: tuple[float, float] = (1.0, 1.0)
    deadband: tuple[float, float] = (0.0, 0.0)

    def lead_terms(self, k: int) -> tuple[float, float]:
        """``(a1, a2)`` of servo ``k``'s inverse, ``u = r + a1 r' + a2 r''`` (s, s^2): what makes it follow ``r``."""
        w = self.natural_frequency[k]
        if not math.isfinite(w) or w <= 0.0:
            return max(self.time_constant[k], 0.0), 0.0
        return 2.0 * self.damping[k] / w, 1.0 / (w * w)

    def bandwidth_hz(self, k: int) -> float:
        """The position loop's -3 dB bandwidth of servo ``k`` (Hz)."""
        w, z = self.natural_frequency[k], self.damping[k]
        if not math.isfinite(w):
            return 1.0 / (2 * math.pi * max(self.time_constant[k], self.resolution))
        x = 1.0 - 2.0 * z * z
        return w * math.sqrt(x + math.sqrt(x * x + 1.0)) / (2 * math.pi)

    def to_json(self) -> dict[str, Any]:
        """Milliseconds, degrees and hertz for people; :meth:`from_json` reads it back."""
        w = [v if math.isfinite(v) else None for v in self.natural_frequency]
        return {
            "delay_ms": [v * 1e3 for v in self.delay], "time_constant_ms": [v * 1e3 for v in self.time_constant],
            "bandwidth_hz": [self.bandwidth_hz(k) for k in range(2)],
            "natural_frequency_hz": [None if v is None else v / (2 * math.pi) for v in w],
            "damping_ratio": list(self.damping), "deadband_deg": [math.degrees(v) for v in self.deadband],
            "velocity_limit_deg_s": [math.degrees(v) for v in self.velocity_limit],
            "acceleration_limit_deg_s2": [math.degrees(v) for v in self.acceleration_limit],
            "rms_deg": [math.degrees(v) for v in self.rms], "resolution_ms": self.resolution * 1e3,
            "samples": self.samples,
        }  # fmt: skip

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ServoResponse:
        pair = lambda k, f: (float(d[k][0]) * f, float(d[k][1]) * f)  # noqa: E731
        r = math.radians(1.0)
        wn = d.get("natural_frequency_hz")
        w = (math.inf, math.inf) if wn is None else tuple(math.inf if v is None else float(v) * 2 * math.pi for v in wn)
        return cls(pair("delay_ms", 1e-3), pair("time_constant_ms", 1e-3), pair("velocity_limit_deg_s", r),
                   pair("acceleration_limit_deg_s2", r), pair("rms_deg", r), float(d["resolution_ms"]) * 1e-3,
                   int(d["samples"]), (w[0], w[1]),
                   pair("damping_ratio", 1.0) if "damping_ratio" in d else (1.0, 1.0),
                   pair("deadband_deg", r) if "deadband_deg" in d else (0.0, 0.0))  # fmt: skip


def profile(grid: Array, goal_t: Array, goal: Array, x0: float, velocity: float) -> Array:
    """The desired trajectory on ``grid`` (uniform, s) for goals ``goal`` written at ``goal_t`` (held between writes):
    the servo's velocity-based profile at most ``velocity`` rad/s (rectangular: no acceleration limit; inf: none)."""
    idx = np.searchsorted(goal_t, grid, side="right") - 1
    g = np.where(idx >= 0, goal[np.clip(idx, 0, len(goal) - 1)], x0)
    if not math.isfinite(velocity):
        return g
    step = velocity * float(grid[1] - grid[0])
    out = np.empty_like(g)
    p = float(x0)
    for i, gi in enumerate(g.tolist()):
        p += min(max(gi - p, -step), step)
        out[i] = p
    return out


def simulate_servo(t: Array, goal_t: Array, goal: Array, x0: float, delay: ArrayLike, natural_frequency: ArrayLike,
                   damping: ArrayLike, *, deadband: float = 0.0, profile_velocity: float = math.inf,
                   vmax: float = math.inf, amax: float = math.inf, step: float = 1e-3,
                   theta: Array | None = None) -> Array:  # fmt: skip
    """The model's positions at times ``t`` (see the module docstring), shape ``(delays, frequencies, dampings,
    len(t))``, for every dead time in ``delay``, natural frequency (rad/s) and damping at once; given the record's
    ``theta`` (at ``t``), the sum of squared differences from it instead, shape ``(delays, frequencies, dampings)``
    (nothing of the size of the record is kept)."""
    delays = np.atleast_1d(np.asarray(delay, dtype=float))
    w = np.atleast_1d(np.asarray(natural_frequency, dtype=float))
    z = np.atleast_1d(np.asarray(damping, dtype=float))
    shift = np.round(delays / step).astype(int)
    grid = np.arange(t[0] - (int(shift.max()) + 1) * step, t[-1] + 2 * step, step)
    p_all = profile(grid, goal_t, goal, x0, profile_velocity)
    p_rows = np.stack([np.concatenate([np.full(s, p_all[0]), p_all[: len(p_all) - s]]) for s in shift])  # (D, grid)
    k2 = (w[:, None] ** 2 * np.ones_like(z)[None, :])[None, :, :]  # (1, W, Z)
    c1 = (2.0 * w[:, None] * z[None, :])[None, :, :]
    shape = (len(delays), len(w), len(z))
    x = np.full(shape, float(x0))
    v = np.zeros(shape)
    # each time of t falls between grid points j and j + 1
    j = np.clip(np.searchsorted(grid, t) - 1, 0, len(grid) - 2)
    frac = np.clip((t - grid[j]) / step, 0.0, 1.0)
    at: dict[int, list[int]] = {}
    for n, jn in enumerate(j.tolist()):
        at.setdefault(jn + 1, []).append(n)
    out = None if theta is not None else np.empty(shape + (len(t),))
    sse = np.zeros(shape) if theta is not None else None
    db = float(deadband)
    for i in range(1, len(grid)):
        e = p_rows[:, i - 1, None, None] - x
        if db > 0.0:
            e = np.sign(e) * np.maximum(np.abs(e) - db, 0.0)
        a = k2 * e - c1 * v
        if math.isfinite(amax):
            np.clip(a, -amax, amax, out=a)
        v = v + a * step
        if math.isfinite(vmax):
            np.clip(v, -vmax, vmax, out=v)
        x_prev, x = x, x + v * step
        for n in at.get(i, ()):
            val = x_prev + (x - x_prev) * frac[n]
            if sse is not None:
                sse += (val - theta[n]) ** 2  # type: ignore[index]
            else:
                out[..., n] = val  # type: ignore[index]
    return sse if sse is not None else out  # type: ignore[return-value]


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


def _deadband(t: Array, goal_t: Array, goal: Array, theta: Array, tick: float = 2 * math.pi / 4096) -> float:
    """How far short of its goal the servo stops: the median over holds (at least 0.1 s) of the settled error in
    their last 30 %, where the servo stood still (within a tick)."""
    change = np.concatenate([[0], np.flatnonzero(np.diff(goal) != 0) + 1, [len(goal)]])
    short = []
    for a, b in zip(change[:-1], change[1:]):
        t0 = goal_t[a]
        t1 = goal_t[b] if b < len(goal_t) else t[-1]
        if t1 - t0 < 0.1:
            continue
        m = (t >= t0 + 0.7 * (t1 - t0)) & (t < t1)
        if m.sum() >= 3 and np.ptp(theta[m]) <= 1.01 * tick:
            short.append(abs(float(goal[a]) - float(np.median(theta[m]))))
    return float(np.median(short)) if short else 0.0


def _small_steps(t: Array, goal_t: Array, goal: Array, small: float = math.radians(3.0)) -> Array:
    """The reads whose goal last changed by at most ``small`` (or never): where the servo's response is its
    position loop's, unsaturated (a large step runs the PWM into its limit and the motor down its speed-torque
    line, which the second-order model does not hold; its speed is measured on its own, :func:`_step_speed`)."""
    jump = np.concatenate([[0.0], np.abs(np.diff(goal))])
    changed = np.flatnonzero(jump > 0)
    idx = np.searchsorted(goal_t, t, side="right") - 1  # the goal in force at each read
    # the last change at or before that goal
    last = np.searchsorted(changed, idx, side="right") - 1
    size = np.where(last >= 0, jump[changed[np.clip(last, 0, None)]] if len(changed) else 0.0, 0.0)
    return size <= small


def _best(sse: Array) -> tuple[tuple[int, ...], float]:
    i = np.unravel_index(int(np.argmin(sse)), sse.shape)
    return tuple(int(v) for v in i), float(sse[i])


def fit_servo_response(t: ArrayLike, goal_t: ArrayLike, goal: ArrayLike, theta: ArrayLike, *,
                       profile_velocity: float | None = None) -> ServoResponse:  # fmt: skip
    """Fit :class:`ServoResponse` to an excitation record: goals ``goal`` (N, 2) written at ``goal_t``,
    present positions ``theta`` (M, 2) read at ``t`` (s, rad); ``profile_velocity`` (rad/s) the servos'
    Profile Velocity during the run (None: the large steps' speed)."""
    t, goal_t = np.asarray(t, dtype=float), np.asarray(goal_t, dtype=float)
    goal, theta = np.asarray(goal, dtype=float), np.asarray(theta, dtype=float)
    if len(t) < 20 or len(goal_t) < 2 or theta.shape != (len(t), 2) or goal.shape != (len(goal_t), 2):
        raise IdentifyError(f"excitation record too short or malformed ({len(t)} reads, {len(goal_t)} goals)")
    dt = float(np.median(np.diff(t)))
    res = 0.5 * dt
    fit: list[tuple[float, ...]] = []
    # acceleration reached: differences over SPAN (reads come irregularly and in 0.088 deg ticks:
    # differences of neighbours would be mostly noise)
    grid = np.arange(t[0], t[-1], SPAN / 4)
    for k in range(2):
        x = np.interp(grid, t, theta[:, k])
        v = np.abs(x[4:] - x[:-4]) / SPAN
        amax = float(np.percentile(np.abs(v[4:] - v[:-4]) / SPAN, 99.0))
        vmax = _step_speed(t, goal_t, goal[:, k], theta[:, k])
        vtop = float(np.max(v))
        if not math.isfinite(vmax):
            vmax = float(np.percentile(v, 99.0))
        vp = profile_velocity if profile_velocity is not None and profile_velocity > 0 else max(vmax, vtop)
        db = _deadband(t, goal_t, goal[:, k], theta[:, k])
        kw = {"deadband": db, "profile_velocity": vp, "vmax": max(vtop, vmax), "amax": max(amax, 1.0)}
        # dead time, natural frequency and damping on a coarse grid (2 ms steps), then once more finer around the best
        d_grid = np.arange(0.0, 0.0305, 0.002)
        w_grid = np.geomspace(6.0, 160.0, 24)
        z_grid = np.arange(0.3, 1.65, 0.1)
        x0 = float(theta[0, k])
        m = _small_steps(t, goal_t, goal[:, k])
        tk, th = (t[m], theta[m, k]) if m.sum() >= 20 else (t, theta[:, k])
        sse = simulate_servo(tk, goal_t, goal[:, k], x0, d_grid, w_grid, z_grid, step=2e-3, theta=th, **kw)
        (i, j, m), _ = _best(sse)
        d_grid = np.unique(np.clip(d_grid[i] + np.linspace(-0.002, 0.002, 5), 0.0, None))
        w_grid = w_grid[j] * np.geomspace(0.88, 1.14, 9)
        z_grid = np.clip(z_grid[m] + np.linspace(-0.1, 0.1, 9), 0.05, None)
        sse = simulate_servo(tk, goal_t, goal[:, k], x0, d_grid, w_grid, z_grid, step=1e-3, theta=th, **kw)
        (i, j, m), best = _best(sse)
        d0, w0, z0 = float(d_grid[i]), float(w_grid[j]), float(z_grid[m])
        fit.append((d0, 2.0 * z0 / w0, vmax, amax, math.sqrt(best / len(tk)), w0, z0, db))
    col = lambda j: (fit[0][j], fit[1][j])  # noqa: E731
    return ServoResponse(col(0), col(1), col(2), col(3), col(4), res, len(t), col(5), col(6), col(7))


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
    """What :func:`identify` found: the servos' response, the load terms, and how long it took (s).

    ``position_p_gain`` is the Position P Gain the excitation ran at (``spm collect --position-p-gain``;
    None: the servos' own): the response holds at that gain only.
    """

    servo: ServoResponse
    load: LoadResponse | None
    identify_seconds: float
    position_p_gain: int | None = None

    def to_json(self) -> dict[str, Any]:
        return {"servo": self.servo.to_json(), "load": None if self.load is None else self.load.to_json(),
                "identify_seconds": self.identify_seconds, "position_p_gain": self.position_p_gain}  # fmt: skip

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Dynamics:
        try:
            load = None if d.get("load") is None else LoadResponse.from_json(d["load"])
            gain = d.get("position_p_gain")
            return cls(ServoResponse.from_json(d["servo"]), load, float(d.get("identify_seconds", 0.0)),
                       None if gain is None else int(gain))  # fmt: skip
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
    vp = rec.get("profile_velocity_deg_s")
    servo = fit_servo_response(t, gt, goal, theta, profile_velocity=None if vp is None else math.radians(float(vp)))
    load = fit_load(data, model, up=up)
    gain = data.meta.get("position_p_gain")
    return Dynamics(servo, load, time.perf_counter() - started, None if gain is None else int(gain))
