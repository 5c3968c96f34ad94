"""A second, independent simulated SPM family: product of exponentials over hinge lines.

Written apart from :mod:`spm_mechanism.plants.plant` (whose error model the calibration grew up
with), so that identification can be tested on a mechanism it was not shaped around:

* **Hinge lines** as unit twists ``(w, q)`` in the zero pose: each direction is the nominal
  axis plus a random perturbation (any direction, not a rotation about chosen normals),
  each line passes through a random point near O (full 3D).
* **Loop closure by the product of exponentials.**  Chain A (servo 1, ``w1``, ``v``) and
  chain B (servo 2, ``w2``) each place the plate, ``T_A = e^[xi1 t1] e^[xi2 b1] e^[xi3 b2]``
  and ``T_B = e^[xi5 t2] e^[xi4 b3]``; with offset lines they cannot agree, and the
  flexures share the mismatch: the passive angles minimise
  ``|log(R_A^T R_B)|^2 + |o_A - o_B|^2 / L^2`` (``o``: where each chain puts the plate's
  centre, ``L = 25`` mm), and the plate is the rotational midpoint of the two.
* **Payload under gravity**: a mass at an offset in the plate frame, gravity along the
  world's vertical (Z-up or Y-up world, the chassis turned in it), the torque on the plate
  through the servos' stiffness (``dtheta = k_s J^T tau``) and the flexures' (``c_f tau``).
* **Servo backlash** of up to 0.2 deg: the output sits at one side of the play when the
  load torque on the servo is clear of zero, otherwise it stays where motion left it.
* Servo zero errors, marker frames, mocap noise, servo ticks.

:func:`record` samples velocity profiles in time order (backlash has memory) into a
:class:`spm_mechanism.dataset.Dataset`, as ``spm collect`` would write it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spm_mechanism.kinematics import five_bar

Array = NDArray[np.float64]

_NOMINAL = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0], [1.0, 0, 0], [0, 1.0, 0]])
_TICK = 2.0 * math.pi / 4096.0


def _hat(w: Array) -> Array:
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    o = np.zeros_like(x)
    return np.stack([np.stack([o, -z, y], -1), np.stack([z, o, -x], -1), np.stack([-y, x, o], -1)], -2)


def _exp_so3(rv: Array) -> Array:
    """Rotation matrices of rotation vectors (..., 3)."""
    th = np.linalg.norm(rv, axis=-1)[..., None, None]
    K = _hat(rv)
    small = th < 1e-8
    safe = np.where(small, 1.0, th)
    A = np.where(small, 1.0, np.sin(safe) / safe)
    B = np.where(small, 0.5, (1.0 - np.cos(safe)) / (safe * safe))
    return np.eye(3) + A * K + B * (K @ K)


def _log_so3(R: Array) -> Array:
    """Rotation vectors (..., 3) of rotations near the identity (angles well below pi)."""
    c = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    th = np.arccos(c)
    v = 0.5 * np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    s = np.sin(th)
    f = np.where(s > 1e-9, th / np.where(s > 1e-9, s, 1.0), 1.0)
    return v * f[..., None]


def _screw(w: Array, q: Array, angle: Array) -> tuple[Array, Array]:
    """``e^[xi angle]`` for the line through ``q`` along unit ``w``: (R, p), ``p = (I - R) q``."""
    R = _exp_so3(w * np.asarray(angle)[..., None])
    return R, q - np.einsum("...ij,j->...i", R, q)


def _compose(a: tuple[Array, Array], b: tuple[Array, Array]) -> tuple[Array, Array]:
    return a[0] @ b[0], np.einsum("...ij,...j->...i", a[0], b[1]) + a[1]


@dataclass(frozen=True)
class PoEPlant:
    """One mechanism of the family (units: rad, mm, kg, N mm).

    Attributes
    ----------
    w, q : (5, 3) arrays
        Hinge line directions (unit) and points in the zero pose, order u1, w1, v, w2, u2.
    zero : (2,) array
        Servo zero errors: output = reported + zero (+ backlash + compliance).
    chassis_marker, plate_marker : (3, 3) arrays
        Marker frames in the mechanism frames.
    world : (3, 3) array
        The chassis frame in the mocap world.
    up : (3,) array
        The mocap world's up direction (gravity is ``-up``).
    payload_kg, payload_offset_mm
        The payload and its centre of mass in the plate frame.
    servo_compliance, flexure_compliance
        rad per N mm.
    backlash : (2,) array
        Play per servo, rad.
    mocap_noise : float
        rad, std per axis of each marker body's orientation noise.
    """

    w: Array
    q: Array
    zero: Array
    chassis_marker: Array
    plate_marker: Array
    world: Array
    up: Array
    payload_kg: float = 0.05
    payload_offset_mm: Array = field(default_factory=lambda: np.array([20.0, 0.0, 10.0]))
    servo_compliance: float = 6e-4
    flexure_compliance: float = 2e-4
    backlash: Array = field(default_factory=lambda: np.radians([0.1, 0.1]))
    mocap_noise: float = math.radians(0.05)
    torque_threshold: float = 0.5
    link_length: float = 25.0

    @classmethod
    def family(cls, seed: int = 0, severity: str = "typical") -> PoEPlant:
        """A seeded mechanism: ``typical`` (0.3 deg tilts, 0.1 mm offsets, 50 g at 20 mm, Y-up
        world, 0.1 deg backlash) or ``hard`` (0.6 deg, 0.3 mm, 80 g, Z-up world, 0.2 deg)."""
        if severity not in ("typical", "hard"):
            raise ValueError(f"severity {severity!r}: expected 'typical' or 'hard'")
        hard = severity == "hard"
        rng = np.random.default_rng([seed, 1313])
        tilt = math.radians(0.6 if hard else 0.3)
        offset = 0.3 if hard else 0.1
        w = _NOMINAL + rng.normal(0.0, tilt / math.sqrt(2.0), (5, 3))
        w /= np.linalg.norm(w, axis=1, keepdims=True)
        q = rng.normal(0.0, offset / math.sqrt(2.0), (5, 3))
        zero = rng.normal(0.0, math.radians(0.3), 2)

        def turn(deg: float) -> Array:
            return _exp_so3(rng.normal(0.0, math.radians(deg), 3))

        up = np.array([0.0, 0.0, 1.0]) if hard else np.array([0.0, 1.0, 0.0])
        yaw = _exp_so3(up * rng.uniform(-math.pi, math.pi))
        # the mechanism's z axis along the world's up, then a seeded yaw and a small tilt
        base = np.eye(3) if hard else np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
        world = turn(2.0) @ yaw @ base
        return cls(
            w=w, q=q, zero=zero, chassis_marker=turn(5.0), plate_marker=turn(5.0), world=world, up=up,
            payload_kg=0.08 if hard else 0.05,
            payload_offset_mm=np.array([20.0, 0.0, 8.0]) if hard else np.array([0.0, 20.0, 8.0]),
            backlash=np.radians(rng.uniform(0.1, 0.2, 2) if hard else rng.uniform(0.05, 0.1, 2)),
        )  # fmt: skip

    @property
    def gravity_chassis(self) -> Array:
        """Gravity (m/s^2) in the chassis frame."""
        return self.world.T @ (-9.81 * self.up)

    # ------------------------------------------------------------------ kinematics

    def _chains(self, t: Array, beta: Array) -> tuple[tuple[Array, Array], tuple[Array, Array]]:
        w, q = self.w, self.q
        A = _compose(_compose(_screw(w[0], q[0], t[..., 0]), _screw(w[1], q[1], beta[..., 0])),
                     _screw(w[2], q[2], beta[..., 1]))  # fmt: skip
        B = _compose(_screw(w[4], q[4], t[..., 1]), _screw(w[3], q[3], beta[..., 2]))
        return A, B

    def _mismatch(self, t: Array, beta: Array) -> Array:
        (RA, pA), (RB, pB) = self._chains(t, beta)
        rot = _log_so3(np.swapaxes(RA, -1, -2) @ RB)
        return np.concatenate([rot, (pA - pB) / self.link_length], -1)

    def geometric_plate(self, theta_out: ArrayLike) -> Array:
        """Plate rotations (N, 3, 3) for servo output angles (N, 2), no load."""
        t = np.atleast_2d(np.asarray(theta_out, dtype=float))
        beta = five_bar.passive_angles(t[:, 0], t[:, 1])
        h = 1e-7
        for _ in range(8):
            r = self._mismatch(t, beta)
            J = np.stack([(self._mismatch(t, beta + h * np.eye(3)[k]) - r) / h for k in range(3)], -1)
            JT = np.swapaxes(J, -1, -2)
            dx = np.linalg.solve(JT @ J, (JT @ r[..., None]))[..., 0]
            beta = beta - dx
            if np.max(np.abs(dx)) < 1e-13:
                break
        (RA, _), (RB, _) = self._chains(t, beta)
        return RA @ _exp_so3(0.5 * _log_so3(np.swapaxes(RA, -1, -2) @ RB))

    def load_torque(self, P: Array) -> Array:
        """Gravity torque (N, 3) on the plate, N mm, chassis frame, for plate rotations ``P``."""
        r = P @ self.payload_offset_mm
        return np.cross(r, self.payload_kg * self.gravity_chassis)

    def servo_torque(self, theta_out: Array, P: Array) -> Array:
        """Load torque on each servo (N, 2), N mm: ``J^T tau``."""
        J = five_bar.jacobian(theta_out[:, 0], theta_out[:, 1])
        return np.einsum("nij,ni->nj", J, self.load_torque(P))

    def output_angles(self, reported: ArrayLike) -> Array:
        """Servo output angles (N, 2) along a time-ordered path of reported angles (backlash has memory)."""
        th = np.atleast_2d(np.asarray(reported, dtype=float)) + self.zero
        P0 = self.geometric_plate(th)
        tau_s = self.servo_torque(th, P0)
        half = 0.5 * self.backlash
        out = np.empty_like(th)
        o = np.zeros(2)
        prev = th[0].copy()
        for n in range(len(th)):
            for i in range(2):
                if abs(tau_s[n, i]) > self.torque_threshold:
                    o[i] = math.copysign(half[i], tau_s[n, i])
                else:  # the output stays until the motor drags it along
                    o[i] = min(max(o[i] - (th[n, i] - prev[i]), -half[i]), half[i])
            prev = th[n]
            out[n] = th[n] + o
        return out + self.servo_compliance * tau_s

    def plate_rotation(self, reported: ArrayLike) -> Array:
        """True plate rotations (N, 3, 3) along a time-ordered path of reported servo angles."""
        out = self.output_angles(reported)
        P = self.geometric_plate(out)
        return _exp_so3(self.flexure_compliance * self.load_torque(P)) @ P


def record(plant: PoEPlant, profiles: Any, duration: float, *, rate: float = 300.0, seed: int = 0) -> Any:
    """A data set from ``plant`` along each profile, sampled at ``rate`` for ``duration`` s.

    Servo angles are reported in XM430 ticks; the mocap sees both marker bodies in its
    world with noise and arbitrary quaternion signs.
    """
    from spm_mechanism.dataset import Dataset
    from spm_mechanism.kinematics.rotations import quat_from_matrix

    rng = np.random.default_rng([seed, 77])
    t = np.arange(0.0, duration, 1.0 / rate)
    cols: dict[str, list[Array]] = {"path": [], "t": [], "q0": [], "q1": [], "theta": []}
    for k, prof in enumerate(profiles):
        motor = np.array([prof.position(float(ti)) for ti in t])
        reported = np.round(motor / _TICK) * _TICK
        P = plant.plate_rotation(motor)
        Q0 = np.broadcast_to(plant.world @ plant.chassis_marker, P.shape)
        Q1 = plant.world @ P @ plant.plate_marker
        Q0 = Q0 @ _exp_so3(rng.normal(0.0, plant.mocap_noise, (len(t), 3)))
        Q1 = Q1 @ _exp_so3(rng.normal(0.0, plant.mocap_noise, (len(t), 3)))
        q0 = quat_from_matrix(Q0) * rng.choice([-1.0, 1.0], (len(t), 1))
        q1 = quat_from_matrix(Q1) * rng.choice([-1.0, 1.0], (len(t), 1))
        cols["path"].append(np.full(len(t), k, dtype=np.int64))
        cols["t"].append(t)
        cols["q0"].append(q0)
        cols["q1"].append(q1)
        cols["theta"].append(reported)
    cat = {k: np.concatenate(v) for k, v in cols.items()}
    meta = {"source": "plant_poe", "rate_hz": rate, "seed": seed, "paths": len(cols["t"])}
    return Dataset(cat["path"], cat["t"], cat["q0"], cat["q1"], cat["theta"], meta)



def oracle_inverse(plant: PoEPlant, q01: ArrayLike, theta0: ArrayLike, iterations: int = 6) -> Array:
    """Reported servo angles (N, 2) that the true mechanism maps to measured ``q01`` (N, 4).

    The floor any inverse model has on this plant's data: it knows every constant, sets
    the backlash to its loaded side or, where the load leaves the play free, to its
    middle, and keeps the angles continuous (no ticks).  Gauss-Newton from ``theta0``.
    """
    from spm_mechanism.kinematics.rotations import quat_to_matrix

    target = plant.chassis_marker @ quat_to_matrix(np.asarray(q01, dtype=float)) @ plant.plate_marker.T
    th = np.array(theta0, dtype=float)

    def static(t: Array) -> Array:
        out = t + plant.zero
        P0 = plant.geometric_plate(out)
        tau = plant.servo_torque(out, P0)
        out = out + np.where(np.abs(tau) > plant.torque_threshold, 0.5 * plant.backlash * np.sign(tau), 0.0)
        P = plant.geometric_plate(out + plant.servo_compliance * tau)
        return _exp_so3(plant.flexure_compliance * plant.load_torque(P)) @ P

    def resid(t: Array) -> Array:
        return _log_so3(np.swapaxes(static(t), -1, -2) @ target)

    h = 1e-6
    for _ in range(iterations):
        r = resid(th)
        J = np.stack([(resid(th + h * np.eye(2)[k]) - r) / h for k in range(2)], -1)
        JT = np.swapaxes(J, -1, -2)
        th = th - np.linalg.solve(JT @ J, JT @ r[..., None])[..., 0]
    return th
