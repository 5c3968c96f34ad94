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
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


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
        if not (self.period > 0 and math.isfinite(self.period)) or not math.isfinite(self.start):
            raise ValueError(f"disturbance period {self.period} s must be > 0 and start {self.start} s finite")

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

    def torque(self, P: Array) -> Array:
        """Gravity plus disturbance torque (N mm, chassis frame) on a plate at rotation ``P``."""
        tau = np.cross(P @ self.offset, self.mass * self.gravity)
        if self.disturbance is not None:
            tau = tau + self.disturbance.at(self._clock() - self._t0)
        return tau

    def plate_rotation(self, theta1: float, theta2: float, load: ArrayLike | None = None) -> Array:
        """The loaded plate's rotation for the servos' angles (rad)."""
        from spm_mechanism import kinematics
        from spm_mechanism.calibrate import _small_rotation

        P = np.asarray(self.plant.plate_rotation(theta1, theta2), dtype=float)
        tau = self.torque(P) if load is None else np.asarray(load, dtype=float)
        if not np.any(tau):
            return P
        J = kinematics.jacobian(theta1, theta2)
        delta = self.link_compliance * tau + self.servo_compliance * (J @ (J.T @ tau))
        return _small_rotation(delta) @ P
