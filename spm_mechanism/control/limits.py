"""What a path asks of the servos, against what they give: velocity and acceleration limits.

The servos' limits (:class:`MotionLimits`) come from the XM430-W350's datasheet under a
load (:mod:`spm_mechanism.hardware.datasheet`), capped by the speed the servos are
configured to, or from an identified servo response
(:mod:`spm_mechanism.identification.dynamics`).  A path is the model's servo angles along
the projected trajectory (:func:`servo_path`); :func:`check_path` finds its peak speed
and acceleration per servo, where on the path they fall, and the shortest duration of the
same path (uniformly slowed or sped up) that keeps within the limits.

Speeds and accelerations are differences over :data:`WINDOW` (10 ms, about the servos'
response): a path whose velocity steps (the built-in Euler sweep starts and turns at
speed) counts the acceleration that would take the step in that time, whatever its own
sampling.

The acceleration a DC motor gives falls with its speed: at full voltage the torque left
over the back-EMF runs down the speed-torque line to nothing at the no-load speed, so the
servo's limit is ``acceleration * (1 - |v| / no_load_speed)`` at speed ``v``
(:class:`MotionLimits`; a limit from an identified response, or one given by hand, may
leave it constant).  Near its top speed an XM430 has a tenth of the acceleration it has at
rest.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from spm_mechanism.control.trajectory import Trajectory, project_trajectory
from spm_mechanism.hardware.datasheet import XM430_W350, ServoRating
from spm_mechanism.kinematics.rotations import quat_from_matrix, quat_to_matrix

Array = NDArray[np.float64]

WINDOW = 0.01  # s: the differences' step
#: Time to reach the acceleration limit from rest (s): jerk limit = acceleration limit / JERK_TIME.
#: Not a servo figure but a smoothness target: ten cycles of a 200 Hz loop.
JERK_TIME = 0.05


@dataclass(frozen=True, slots=True)
class MotionLimits:
    """Per-servo limits on speed (rad/s), acceleration (rad/s^2) and jerk (rad/s^3), and where they come from.

    ``acceleration`` is the limit at rest; it falls linearly to 0 at ``no_load_speed``
    (rad/s; infinite: a constant limit), see :meth:`acceleration_at`.
    """

    velocity: float
    acceleration: float
    jerk: float
    source: str
    no_load_speed: float = math.inf

    def __post_init__(self) -> None:
        for name in ("velocity", "acceleration", "jerk"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{name} limit {v} must be positive and finite")
        if not self.no_load_speed >= self.velocity:
            raise ValueError(f"no-load speed {self.no_load_speed} rad/s must be at least the velocity limit {self.velocity}")

    def acceleration_at(self, speed: Any) -> Any:
        """The acceleration limit (rad/s^2) at ``speed`` (rad/s, a number or an array)."""
        return self.acceleration * (1.0 - np.abs(speed) / self.no_load_speed)

    def scaled(self, factor: float) -> MotionLimits:
        """The same limits times ``factor`` (a margin: 0.9 keeps a tenth in hand; the acceleration's fall with
        speed is the motor's and stays)."""
        return MotionLimits(self.velocity * factor, self.acceleration * factor, self.jerk * factor,
                            f"{self.source}, x{factor:g}", self.no_load_speed)  # fmt: skip

    def to_json(self) -> dict[str, Any]:
        """Degrees: deg/s, deg/s^2, deg/s^3."""
        return {"velocity_deg_s": math.degrees(self.velocity), "acceleration_deg_s2": math.degrees(self.acceleration),
                "jerk_deg_s3": math.degrees(self.jerk), "source": self.source,
                "no_load_speed_deg_s": math.degrees(self.no_load_speed) if math.isfinite(self.no_load_speed) else None}  # fmt: skip


def servo_limits(rating: ServoRating = XM430_W350, *, load_torque: float = 0.0, load_inertia: float = 0.0,
                 speed_cap: float | None = None) -> MotionLimits:  # fmt: skip
    """The servos' limits from the datasheet under a static ``load_torque`` (N m) driving ``load_inertia`` (kg m^2).

    The speed is the lowest of the speed-torque line at that load, the servo's Velocity
    Limit and ``speed_cap`` (the Profile Velocity the servos are configured to, rad/s);
    the acceleration falls from the stall torque's at rest to nothing where the
    speed-torque line meets the load (``no_load_speed``).
    """
    top = rating.speed_at(load_torque)
    v = min(top, rating.velocity_limit, math.inf if speed_cap is None else speed_cap)
    a = rating.acceleration_at(load_torque, load_inertia)
    src = f"{rating.name} datasheet at {rating.voltage:g} V, load {load_torque:.3g} N m"
    if speed_cap is not None and speed_cap < min(top, rating.velocity_limit):
        src += f", speed capped at {math.degrees(speed_cap):.0f} deg/s"
    return MotionLimits(v, a, a / JERK_TIME, src, top)


def ramp_lag(response: Any) -> float:
    """The larger of the two servos' ramp lags ``a1 = 2 zeta / w`` (s) in an identified ``response``."""
    return max(response.lead_terms(k)[0] for k in range(2))


def ramp_acceleration(response: Any, velocity: float) -> float:
    """The acceleration (rad/s^2) a servo's identified ``response`` leaves at rest behind a profile of ``velocity``
    rad/s: ``velocity / a1`` (see :func:`response_limits`; infinite for a response without a lag)."""
    a1 = ramp_lag(response)
    return velocity / a1 if a1 > 0.0 and math.isfinite(velocity) else math.inf


def response_limits(base: MotionLimits, response: Any) -> MotionLimits:
    """``base`` (the datasheet's, say) with the acceleration a position-controlled servo's identified ``response``
    (:class:`spm_mechanism.identification.dynamics.ServoResponse`) leaves.

    The servo's shaft follows its desired trajectory ``a1 = 2 zeta / w`` behind on a ramp, so
    to keep the shaft on a path ``r`` the trajectory must run ``a1 r'`` ahead, at ``r' + a1 r''``;
    its profile runs no faster than ``base.velocity`` (Profile Velocity, capped by Velocity
    Limit), so ``r'' <= (v_cap - |r'|) / a1``: a limit falling with speed as the motor's does,
    from ``v_cap / a1`` at rest (114 rad/s^2 for an XM430 at its default gains, a third of
    the motor's) to nothing at ``v_cap``.  The lower of the two holds.
    """
    a1 = ramp_lag(response)
    if not a1 > 0.0:
        return base
    cap = base.velocity
    a = min(base.acceleration, ramp_acceleration(response, cap))
    src = f"{base.source}; the identified response ({a1 * 1e3:.0f} ms ramp lag) behind a {math.degrees(cap):.0f} deg/s profile"
    return MotionLimits(base.velocity, a, a / JERK_TIME, src, min(base.no_load_speed, cap))


def servo_path(traj: Trajectory, model: Any, dt: float = 0.0025, *, project: bool = True) -> tuple[Array, Array]:
    """Times (s, step ``dt``, the last one the trajectory's end) and the model's servo angles (N, 2) along it.

    The trajectory is projected onto the reachable set first (as the loop does; ``project=False``:
    it is already); the chassis is taken to stand still, so the marker pair's desired pose is ``A^T P_d B``.
    """
    proj = project_trajectory(traj)[0] if project else traj
    t = np.append(np.arange(0.0, proj.duration, dt), proj.duration)
    q = np.stack([np.interp(t, proj.t, proj._q[:, k]) for k in range(4)], axis=-1)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    A, B = model.frames.chassis, model.frames.plate
    q01 = quat_from_matrix(A.T @ quat_to_matrix(q) @ B)
    return t, np.asarray(model.predict(q01), dtype=float)


def derivatives(t: Array, theta: Array, window: float = WINDOW) -> tuple[Array, Array, Array, Array]:
    """Resampled times and velocity, acceleration, jerk (rad/s^k, (M, 2)) over steps of ``window`` s."""
    # the whole span in steps of about ``window`` (never past its end: held values would read as a stop)
    n = max(5, int(round((t[-1] - t[0]) / window)) + 1)
    g = np.linspace(t[0], t[-1], n)
    h = float(g[1] - g[0])
    th = np.stack([np.interp(g, t, theta[:, k]) for k in range(theta.shape[1])], axis=-1)
    v = np.gradient(th, h, axis=0)
    a = np.gradient(v, h, axis=0)
    j = np.gradient(a, h, axis=0)
    return g, v, a, j


@dataclass(frozen=True, slots=True)
class PathCheck:
    """A path against :class:`MotionLimits`: peaks per servo (rad/s, rad/s^2) and when (s), and the shortest duration."""

    duration: float
    peak_velocity: tuple[float, float]
    velocity_at: tuple[float, float]
    peak_acceleration: tuple[float, float]
    acceleration_at: tuple[float, float]
    limits: MotionLimits
    shortest: float  # s; inf when no duration keeps within the limits
    #: the acceleration limit where each servo's acceleration is worst against it (rad/s^2; at its speed there)
    acceleration_allowed: tuple[float, float] = (math.nan, math.nan)

    def _allowed(self, k: int) -> float:
        a = self.acceleration_allowed[k]
        return self.limits.acceleration if math.isnan(a) else a

    @property
    def exceeded(self) -> list[str]:
        """``"velocity"`` and/or ``"acceleration"``: the limits the path passes."""
        out = []
        if max(self.peak_velocity) > self.limits.velocity:
            out.append("velocity")
        if any(self.peak_acceleration[k] > self._allowed(k) for k in range(2)):
            out.append("acceleration")
        return out

    @property
    def ok(self) -> bool:
        return not self.exceeded

    def warning(self, what: str = "the path", fix: str = "") -> str | None:
        """One line naming each limit passed, the servo and the time on the path, and the shortest duration (None: within)."""
        if self.ok:
            return None
        parts = []
        for name in self.exceeded:
            if name == "velocity":
                peak, at, k = self.peak_velocity, self.velocity_at, int(np.argmax(self.peak_velocity))
                lim, unit, there = self.limits.velocity, "deg/s", ""
            else:
                peak, at = self.peak_acceleration, self.acceleration_at
                k = int(np.argmax([peak[i] / self._allowed(i) for i in range(2)]))
                lim, unit = self._allowed(k), "deg/s^2"
                there = "" if math.isclose(lim, self.limits.acceleration) else " at its speed there"
            parts.append(f"theta{k + 1} needs {math.degrees(peak[k]):.0f} {unit} at t = {at[k]:.2f} s, over the servos' "
                         f"{name} limit of {math.degrees(lim):.0f} {unit}{there}")  # fmt: skip
        if math.isfinite(self.shortest):
            tail = f"the shortest duration within the limits is {self.shortest:.2f} s (this one: {self.duration:.2f} s)"
        else:
            tail = "no duration keeps within them"
        return f"{what} asks more than the servos give: {'; '.join(parts)} ({self.limits.source}); {tail}{fix}"

    def to_json(self) -> dict[str, Any]:
        """Degrees and seconds."""
        return {
            "ok": self.ok, "exceeded": self.exceeded, "duration_s": self.duration,
            "shortest_duration_s": self.shortest if math.isfinite(self.shortest) else None,
            "peak_velocity_deg_s": [math.degrees(v) for v in self.peak_velocity], "velocity_at_s": list(self.velocity_at),
            "peak_acceleration_deg_s2": [math.degrees(v) for v in self.peak_acceleration],
            "acceleration_at_s": list(self.acceleration_at),
            "acceleration_allowed_deg_s2": [math.degrees(self._allowed(k)) for k in range(2)],
            "limits": self.limits.to_json(),
        }  # fmt: skip


def _peaks(paths: Sequence[tuple[Array, Array]], limits: MotionLimits) -> tuple[Array, ...]:
    """Per servo over ``paths``: the peak |velocity| and its time; the |acceleration| where it is worst against the
    limit at its speed, its time and that limit; and the worst ratios (speed, acceleration) to the limits."""
    best = np.zeros((2, 2))
    when = np.zeros((2, 2))
    allowed = np.full(2, limits.acceleration)
    ratio = np.zeros((2, 2))
    for t, theta in paths:
        g, v, a, _ = derivatives(t, theta)
        av, aa = np.abs(v), np.abs(a)
        # at the speed the servo can reach at most: beyond it the velocity check speaks
        lim = np.maximum(limits.acceleration_at(np.minimum(av, limits.velocity)), 1e-9 * limits.acceleration)
        i_v, i_a = np.argmax(av, axis=0), np.argmax(aa / lim, axis=0)
        for k in range(2):
            if av[i_v[k], k] > best[0, k]:
                best[0, k], when[0, k] = av[i_v[k], k], g[i_v[k]]
                ratio[0, k] = best[0, k] / limits.velocity
            r = aa[i_a[k], k] / lim[i_a[k], k]
            if r > ratio[1, k]:
                ratio[1, k] = r
                best[1, k], when[1, k], allowed[k] = aa[i_a[k], k], g[i_a[k]], lim[i_a[k], k]
    return best[0], when[0], best[1], when[1], allowed, ratio


def _ratio(paths: Sequence[tuple[Array, Array]], limits: MotionLimits) -> float:
    return float(_peaks(paths, limits)[5].max())


def check_path(path_at: Callable[[float], Sequence[tuple[Array, Array]]], duration: float,
               limits: MotionLimits) -> PathCheck:  # fmt: skip
    """Check the path ``path_at(duration)`` (a list of ``(t, theta)`` pieces) against ``limits``.

    ``path_at(D)`` gives the same path at another duration ``D`` (the shortest duration is
    found by bisection on it: speeds fall as ``1 / D``, accelerations as ``1 / D^2``, or as
    ``1 / D`` for a velocity step); a path that passes a limit at any duration (a speed
    cap above the servos') has no shortest duration.
    """
    paths = path_at(duration)
    v, vt, a, at, allowed, ratios = _peaks(paths, limits)
    ratio = float(ratios.max())
    al = (float(allowed[0]), float(allowed[1]))
    lo, hi = duration, duration
    if ratio > 1.0:
        # the ratio is a first guess, no more: where a path nears the motor's no-load speed the acceleration limit
        # there falls to nothing and the ratio grows without bound (a path that long would not fit in memory)
        hi = duration * min(ratio, 4.0)
        for _ in range(8):  # grow until within (up to 256 times: beyond, a speed cap above the servos' is to blame)
            if _ratio(path_at(hi), limits) <= 1.0:
                break
            lo, hi = hi, hi * 2.0
        else:
            return PathCheck(duration, (v[0], v[1]), (vt[0], vt[1]), (a[0], a[1]), (at[0], at[1]), limits, math.inf, al)
    else:
        lo = duration * max(ratio, 1e-3)  # at least this long: the speed alone shows it
        if _ratio(path_at(lo), limits) <= 1.0:
            hi = lo
    for _ in range(40):
        if hi - lo <= 1e-3 * hi:
            break
        mid = 0.5 * (lo + hi)
        if _ratio(path_at(mid), limits) <= 1.0:
            hi = mid
        else:
            lo = mid
    return PathCheck(duration, (v[0], v[1]), (vt[0], vt[1]), (a[0], a[1]), (at[0], at[1]), limits, hi, al)


def trajectory_check(traj: Trajectory, model: Any, limits: MotionLimits) -> PathCheck:
    """:func:`check_path` of the model's servo path along ``traj``, other durations by stretching its time."""
    t, theta = servo_path(traj, model)
    T = traj.duration
    return check_path(lambda D: [(t * (D / T), theta)], T, limits)
