"""What the loops see of a rig: a servo pair and a mocap client, and how a mocap frame is read.

The same code drives the real XM430 pair and OptiTrack system or their simulators:

- a servo pair (:class:`spm_mechanism.hardware.servo.ServoPair`): ``configure``, ``enable``,
  ``write_positions``, ``write_velocities``, ``read_state``;
- a mocap client (:class:`spm_mechanism.hardware.mocap.NatNetClient`): ``latest`` and
  ``wait_frame`` returning frames with ``rigid_bodies[id]`` (chassis id 1, plate id 2),
  quaternions ``(w, x, y, z)``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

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


