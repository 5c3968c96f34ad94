"""What the loops see of a rig: a servo pair and a mocap client, how a mocap frame is read, and the chassis's
orientation estimated from the frames (:class:`ChassisEstimate`).

The same code drives the real XM430 pair and OptiTrack system or their simulators:

- a servo pair (:class:`spm_mechanism.hardware.servo.ServoPair`): ``configure``, ``enable``,
  ``write_positions``, ``write_velocities``, ``read_state``;
- a mocap client (:class:`spm_mechanism.hardware.mocap.NatNetClient`): ``latest`` and
  ``wait_frame`` returning frames with ``rigid_bodies[id]`` (chassis id 1, plate id 2),
  quaternions ``(w, x, y, z)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
Quat = tuple[float, float, float, float]

CHASSIS_ID = 1
PLATE_ID = 2


class ControlError(RuntimeError):
    """A loop that cannot go on (mocap lost, servo fault); the message says which and for how long."""


class ServoLike(Protocol):
    """The servo-pair surface the loops use."""

    def configure(self, mode: str = ..., profile_velocity: float | None = ..., profile_acceleration: float | None = ...) -> None: ...  # noqa: E501
    def enable(self) -> None: ...
    def write_positions(self, t1: float, t2: float) -> None: ...
    # (and, for a policy that plans speeds, write_profile_positions(t1, t2, w1, w2): goals and the speeds to them)
    def write_velocities(self, w1: float, w2: float) -> None: ...
    def read_state(self) -> tuple[Array, Array]: ...


class MocapLike(Protocol):
    """The mocap-client surface the loops use."""

    def latest(self) -> Any: ...
    def wait_frame(self, timeout: float) -> Any: ...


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


#: Time constant (s) of the chassis's orientation estimate (:class:`ChassisEstimate`).  The loops make every
#: command relative to the chassis as the mocap sees it, so with each frame's own chassis its noise went into the
#: goals, and the first frame's, through the trajectory's anchor ``Q0_start``, stayed in them for the whole run (a
#: bias the adaptive term cannot see: 0.015 deg of the 8 s sweep's 0.14 at capture on the simulators, 0.03 retimed).
#: Averaged over this long a standing chassis's noise falls about tenfold at 300 Hz, and a chassis that is moved or
#: bumped is followed within a second (five time constants).
CHASSIS_TAU = 0.2


class ChassisEstimate:
    """The chassis marker's orientation in the world from its noisy frames: their running mean at first (the
    anchor the trajectory is fixed to), then a low-pass with time constant ``tau`` s (0: the latest frame's).

    ``q`` is the estimate (a unit quaternion, plain floats).  The rigid body's frames are averaged as quaternions
    (sign-aligned, renormalised): for rotations a fraction of a degree apart that is their mean rotation.
    """

    def __init__(self, q: Sequence[float], tau: float = CHASSIS_TAU) -> None:
        if not (tau >= 0.0 and math.isfinite(tau)):
            raise ValueError(f"chassis time constant {tau} s must be >= 0")
        self.tau = tau
        self.q: Quat = _unit(q)
        self.n = 1
        self._t: float | None = None

    def update(self, q: Sequence[float], t: float) -> None:
        """Take one frame's chassis quaternion ``q``, captured (or arrived) at ``t`` s."""
        self.n += 1
        if self.tau == 0.0:
            a = 1.0
        else:
            dt = 0.0 if self._t is None else max(t - self._t, 0.0)
            a = max(1.0 / self.n, 1.0 - math.exp(-dt / self.tau))
        self._t = t
        p = self.q
        sgn = 1.0 if p[0] * q[0] + p[1] * q[1] + p[2] * q[2] + p[3] * q[3] >= 0.0 else -1.0
        self.q = _unit([(1.0 - a) * p[k] + a * sgn * float(q[k]) for k in range(4)])


def _unit(q: Sequence[float]) -> Quat:
    n = math.sqrt(sum(float(v) * float(v) for v in q))
    if not (n > 0.0 and math.isfinite(n)):
        raise ValueError(f"chassis quaternion {list(q)} is not a rotation")
    return (float(q[0]) / n, float(q[1]) / n, float(q[2]) / n, float(q[3]) / n)
