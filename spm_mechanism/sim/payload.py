"""A payload and disturbance torques on the simulated plate.

:class:`LoadedPlant` wraps a plant (anything with ``plate_rotation(theta1, theta2)``)
and turns its plate by the compliance of the loaded mechanism: a payload of ``mass``
kg at ``offset`` mm in the plate frame under gravity (fixed in the chassis frame: the
rig's world is Y-up), plus an optional disturbance torque (a step or a slow sinusoid,
N mm, chassis frame), through the servos' stiffness (``dtheta = k_s J^T tau``, turned
into a plate rotation by ``J``) and the links' and flexures' (``c tau``)::

    delta = (c I + k_s J J^T) tau,   P_loaded = exp([delta]) P

The torque is evaluated at the unloaded pose (the sag is a fraction of a degree, so one
step is within a few percent).  The simulator's clock runs from construction.

The same torque loads the servos: :meth:`LoadedPlant.shaft_torques` is ``J^T tau`` (the
virtual work of the plate's torque through the mechanism's Jacobian, at the ideal
mechanism's pose: its errors move the torque by well under a percent), which the virtual
bus puts on each emulated servo's shaft (:mod:`spm_mechanism.sim.servo_dynamics`): the
servo's own position loop then droops under it, and Present Current shows it.  The
compliance above stays the part the servo's encoder does not see.  The payload's inertia
(``m r^2``, 2e-5 kg m^2 for 50 g at 20 mm) is left out: under a fivehundredth of the rotor's
reflected through the gears.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


#: Bounds of a disturbance: torque per component (N mm; ten times a servo's stall torque)
#: and times (s; a day).
MAX_TORQUE = 40_000.0
MAX_SECONDS = 86_400.0


@dataclass(frozen=True, slots=True)
class Disturbance:
    """A torque on the plate (N mm, chassis frame): ``step`` from ``start`` s on, or ``slow``
    (``torque * sin(2 pi t / period)``)."""

    kind: str = "step"
    torque: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start: float = 0.0
    period: float = 10.0

    def __post_init__(self) -> None:
        if self.kind not in ("step", "slow"):
            raise ValueError(f"disturbance kind {self.kind!r}: expected step or slow")
        if len(self.torque) != 3 or not all(math.isfinite(v) for v in self.torque):
            raise ValueError(f"disturbance torque needs 3 finite numbers (N mm), got {self.torque!r}")
        if any(abs(v) > MAX_TORQUE for v in self.torque):
            raise ValueError(f"disturbance torque {self.torque!r} N mm: each component within +-{MAX_TORQUE:g} "
                             f"(the servos stall at about 4000)")
        if not (self.period > 0 and math.isfinite(self.period)) or not math.isfinite(self.start):
            raise ValueError(f"disturbance period {self.period} s must be > 0 and start {self.start} s finite")
        if not (1e-3 <= self.period <= MAX_SECONDS and 0.0 <= self.start <= MAX_SECONDS):
            raise ValueError(f"disturbance period {self.period:g} s must be in [0.001, {MAX_SECONDS:g}] and start "
                             f"{self.start:g} s in [0, {MAX_SECONDS:g}]")

    def at(self, t: float) -> Array:
        """The torque at ``t`` s since the simulator started."""
        if self.kind == "step":
            return np.asarray(self.torque, dtype=float) if t >= self.start else np.zeros(3)
        return np.asarray(self.torque, dtype=float) * math.sin(2.0 * math.pi * t / self.period)

    @staticmethod
    def parse(spec: str) -> Disturbance:
        """``step:START,TX,TY,TZ`` or ``slow:PERIOD,TX,TY,TZ`` (s, N mm)."""
        kind, _, rest = spec.partition(":")
        try:
            vals = [float(v) for v in rest.split(",")]
        except ValueError:
            vals = []
        if kind not in ("step", "slow") or len(vals) != 4:
            raise ValueError(f"disturbance {spec!r}: expected step:START,TX,TY,TZ or slow:PERIOD,TX,TY,TZ (s, N mm)")
        if kind == "step":
            return Disturbance("step", (vals[1], vals[2], vals[3]), start=vals[0])
        return Disturbance("slow", (vals[1], vals[2], vals[3]), period=vals[0])


class LoadedPlant:
    """``plant`` under a payload and a disturbance (see the module docstring)."""

    def __init__(
        self,
        plant: Any,
        mass: float = 0.0,
        offset: ArrayLike = (0.0, 0.0, 0.0),
        gravity: ArrayLike = (0.0, 0.0, -9.81),
        *,
        servo_compliance: float = 1e-3,
        link_compliance: float | None = None,
        disturbance: Disturbance | None = None,
        clock: Any = time.monotonic,
    ) -> None:
        off = np.asarray(offset, dtype=float)
        if not (mass >= 0.0 and math.isfinite(mass)):
            raise ValueError(f"payload {mass} kg must be finite and >= 0")
        if off.shape != (3,) or not np.all(np.isfinite(off)):
            raise ValueError(f"payload offset needs 3 finite numbers (mm), got {np.asarray(offset).tolist()}")
        self.plant = plant
        self.errors = getattr(plant, "errors", None)
        self.mass, self.offset = float(mass), off
        self.gravity = np.asarray(gravity, dtype=float)
        self.servo_compliance = float(servo_compliance)
        c = getattr(self.errors, "link_compliance", 0.0) if link_compliance is None else link_compliance
        self.link_compliance = float(c)
        self.disturbance = disturbance
        self._clock = clock
        self._t0 = clock()
        # the offset and the weight as plain floats (shaft_torques runs at every step of the servo bus)
        self._floats = (tuple(float(v) for v in off), tuple(self.mass * float(g) for g in self.gravity))

    def torque(self, P: Array) -> Array:
        """Gravity plus disturbance torque (N mm, chassis frame) on a plate at rotation ``P``."""
        tau = np.cross(P @ self.offset, self.mass * self.gravity)
        if self.disturbance is not None:
            tau = tau + self.disturbance.at(self._clock() - self._t0)
        return tau

    def shaft_torques(self, theta1: float, theta2: float) -> tuple[float, float]:
        """The torque the payload and the disturbance put on each servo's shaft (N m, positive turning it towards a
        larger angle) at servo angles ``theta1``, ``theta2`` (rad): ``J^T tau`` at the ideal mechanism's plate."""
        t1, t2 = float(theta1), float(theta2)
        s1, c1, s2, c2 = math.sin(t1), math.cos(t1), math.sin(t2), math.cos(t2)
        # five_bar.forward's closed form: P = Ry(theta2) Rx(phi), phi = atan2(sin theta1, cos theta1 cos theta2)
        phi = math.atan2(s1, c1 * c2)
        sp, cp = math.sin(phi), math.cos(phi)
        P = [[c2, s2 * sp, s2 * cp], [0.0, cp, -sp], [-s2, c2 * sp, c2 * cp]]
        o, f = self._floats
        r = [P[i][0] * o[0] + P[i][1] * o[1] + P[i][2] * o[2] for i in range(3)]
        tau = [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]]
        if self.disturbance is not None:
            tau = [a + float(b) for a, b in zip(tau, self.disturbance.at(self._clock() - self._t0))]
        # kinematics.jacobian's right-angled closed form, as in _one; N mm -> N m
        d2 = s1 * s1 + (c1 * c2) ** 2
        p1, p2 = c2 / d2, s1 * c1 * s2 / d2
        j1 = p1 * c2 * tau[0] - p1 * s2 * tau[2]
        j2 = p2 * c2 * tau[0] + tau[1] - p2 * s2 * tau[2]
        return j1 * 1e-3, j2 * 1e-3

    def plate_rotation(self, theta1: float, theta2: float, load: ArrayLike | None = None) -> Array:
        """The loaded plate's rotation for the servos' angles (rad)."""
        if load is None and np.ndim(theta1) == 0 and np.ndim(theta2) == 0:
            # one pose (the mocap simulator, every frame): plain floats, the same result
            return np.array(self._one(float(theta1), float(theta2)))
        return self._vectorised(theta1, theta2, load)

    def _one(self, t1: float, t2: float) -> list[list[float]]:
        """:meth:`plate_rotation` of one pose in plain floats (a few times cheaper than the numpy path).

        The mocap simulator runs this for every frame while the bus thread of the same
        process waits for the interpreter; the tests hold it to the numpy path.
        """
        from spm_mechanism.kinematics import five_bar

        P = [[float(v) for v in row] for row in np.asarray(self.plant.plate_rotation(t1, t2), dtype=float)]
        o = self.offset
        r = [P[i][0] * o[0] + P[i][1] * o[1] + P[i][2] * o[2] for i in range(3)]
        f = [self.mass * float(g) for g in self.gravity]
        tau = [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]]
        if self.disturbance is not None:
            tau = [a + float(b) for a, b in zip(tau, self.disturbance.at(self._clock() - self._t0))]
        if not any(tau):
            return P
        # kinematics.jacobian's right-angled closed form (the default geometry it is called with)
        s1, c1, s2, c2 = math.sin(t1), math.cos(t1), math.sin(t2), math.cos(t2)
        d2 = s1 * s1 + (c1 * c2) ** 2
        p1, p2 = c2 / d2, s1 * c1 * s2 / d2
        J = [[p1 * c2, p2 * c2], [0.0, 1.0], [-p1 * s2, -p2 * s2]]
        jt = [J[0][k] * tau[0] + J[1][k] * tau[1] + J[2][k] * tau[2] for k in range(2)]
        lc, sc = self.link_compliance, self.servo_compliance
        d = [lc * tau[i] + sc * (J[i][0] * jt[0] + J[i][1] * jt[1]) for i in range(3)]
        ang = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        if ang == 0.0:
            return P
        x, y, z = d[0] / ang, d[1] / ang, d[2] / ang
        c, sn = math.cos(ang), math.sin(ang)
        k = 1.0 - c
        R = [[c + k * x * x, k * x * y - sn * z, k * x * z + sn * y],
             [k * x * y + sn * z, c + k * y * y, k * y * z - sn * x],
             [k * x * z - sn * y, k * y * z + sn * x, c + k * z * z]]  # fmt: skip
        return [[R[i][0] * P[0][j] + R[i][1] * P[1][j] + R[i][2] * P[2][j] for j in range(3)] for i in range(3)]

    def _vectorised(self, theta1: float, theta2: float, load: ArrayLike | None = None) -> Array:
        from spm_mechanism.kinematics import five_bar
        from spm_mechanism.kinematics.rotations import matrix_from_rotvec

        P = np.asarray(self.plant.plate_rotation(theta1, theta2), dtype=float)
        tau = self.torque(P) if load is None else np.asarray(load, dtype=float)
        if not np.any(tau):
            return P
        J = five_bar.jacobian(theta1, theta2)
        delta = self.link_compliance * tau + self.servo_compliance * (J @ (J.T @ tau))
        return matrix_from_rotvec(delta) @ P
