"""The whole simulated rig: servos on a virtual bus, the plant, motion capture.

``start()`` builds the virtual Dynamixel bus (a pty) and the NatNet server
(loopback UDP) in background threads.  Every mocap frame reads the servo models'
current shaft angles, asks the plant where the plate really is
(``plant.plate_rotation(theta1, theta2)``) and sends the chassis and plate rigid
bodies as Motive would: in its Y-up world, in the rigid bodies' own marker
frames, with noise, dropouts and tracking loss.

Frames and hidden constants (``SimHandle.truth``):

* ``R_wc`` (``q_world_chassis``): chassis mechanism frame -> Motive world (Y up;
  the mechanism's z axis points along world +Y, then a seeded yaw and a small tilt);
  ``chassis_origin_mm``: the mechanism origin O in the world.
* ``R_cm`` (``q_chassis_marker``): the chassis rigid body's frame in the chassis
  frame, so Motive reports ``R_world_chassisRB = R_wc @ R_cm`` at position
  ``O + R_wc @ chassis_marker_offset_mm``.
* ``R_pm`` (``q_plate_marker``): the plate rigid body's frame in the plate frame,
  so Motive reports ``R_world_plateRB = R_wc @ R_plate @ R_pm`` at position
  ``O + R_wc @ R_plate @ plate_marker_offset_mm``; hence
  ``R_chassisRB.T @ R_plateRB = R_cm.T @ R_plate @ R_pm``.
* Both marker frames are what Motive makes when a rigid body is created: aligned
  with the world at that moment (the plate at the home pose), then turned by a
  seeded few degrees.
* ``servo_zero_offsets``: the plant's servo zero offsets (rad), when it has them.

Interface::

    start(plant=None, seed=0, faults=None, mocap_rate=300.0, ids=(1, 2),
          mocap_port=0, imperfections=None) -> SimHandle
    SimHandle: context manager; .port, .mocap_address ("127.0.0.1:PORT"), .plant,
               .truth (dict), .bus (VirtualServoBus), .mocap (NatNetServer),
               .mocap_rate (Hz), .faults, .stop()
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from spm_mechanism.hardware.mocap import CHASSIS_ID, PLATE_ID
from spm_mechanism.kinematics.rotations import quat_from_axis_angle, quat_from_matrix, quat_to_matrix, rot_x, rot_y
from spm_mechanism.sim.bus import VirtualServoBus
from spm_mechanism.sim.faults import Faults
from spm_mechanism.sim.natnet import BodyPose, MocapImperfections, NatNetServer

_CHASSIS_MARKER_OFFSET_MM = np.array([35.0, -25.0, -40.0])
_PLATE_MARKER_OFFSET_MM = np.array([0.0, 0.0, 30.0])


@dataclass
class SimHandle:
    """A running simulated rig (see :func:`start`)."""

    port: str
    mocap_address: str
    plant: Any
    truth: dict[str, Any]
    bus: VirtualServoBus
    mocap: NatNetServer
    faults: Faults = field(default_factory=Faults)

    @property
    def mocap_rate(self) -> float:
        """Mocap frames per second."""
        return self.mocap.rate

    def stop(self) -> None:
        """Stop the mocap stream and the bus (idempotent)."""
        self.mocap.stop()
        self.bus.stop()

    def __enter__(self) -> SimHandle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _small_rotation(rng: np.random.Generator, max_deg: float) -> np.ndarray:
    axis = rng.normal(size=3)
    return quat_to_matrix(quat_from_axis_angle(axis, np.radians(rng.uniform(-max_deg, max_deg))))


def _default_plant(seed: int) -> Any:
    from spm_mechanism.plants.plant import Plant, PlantErrors

    return Plant(PlantErrors.typical(seed=seed), seed=seed)


def rig_geometry(plant: Any, seed: int) -> dict[str, Any]:
    """The hidden constants of a rig (deterministic in ``seed``); see the module docstring."""
    rng = np.random.default_rng([seed, 0x5EED])
    # chassis z -> world +Y, then yaw about world Y and a tilt of under a degree
    R_wc = rot_y(rng.uniform(-np.pi, np.pi)) @ _small_rotation(rng, 0.8) @ rot_x(-np.pi / 2)
    origin = np.array([rng.uniform(-500, 500), rng.uniform(700, 1000), rng.uniform(-500, 500)])
    R_cm = R_wc.T @ _small_rotation(rng, 4.0)
    R_plate0 = np.asarray(plant.plate_rotation(0.0, 0.0), dtype=float)
    R_pm = R_plate0.T @ R_wc.T @ _small_rotation(rng, 4.0)
    errors = getattr(plant, "errors", None)
    offsets = getattr(errors, "servo_zero_offsets", None)
    return {
        "q_world_chassis": quat_from_matrix(R_wc),
        "chassis_origin_mm": origin,
        "q_chassis_marker": quat_from_matrix(R_cm),
        "q_plate_marker": quat_from_matrix(R_pm),
        "chassis_marker_offset_mm": _CHASSIS_MARKER_OFFSET_MM.copy(),
        "plate_marker_offset_mm": _PLATE_MARKER_OFFSET_MM.copy(),
        "servo_zero_offsets": None if offsets is None else np.asarray(offsets, dtype=float),
        "rigid_body_ids": {"chassis": CHASSIS_ID, "plate": PLATE_ID},
    }


def _quat_of(R: Any) -> tuple[float, float, float, float]:
    """Unit quaternion (w >= 0) of one rotation matrix in plain floats (largest pivot)."""
    (a, b, c), (d, e, f), (g, h, i) = (tuple(float(v) for v in row) for row in R)
    tr = a + e + i
    if tr > max(a, e, i):
        q = (1.0 + tr, h - f, c - g, d - b)
    elif a >= e and a >= i:
        q = (h - f, 1.0 + a - e - i, b + d, c + g)
    elif e >= i:
        q = (c - g, b + d, 1.0 - a + e - i, f + h)
    else:
        q = (d - b, c + g, f + h, 1.0 - a - e + i)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    s = 1.0 / n if q[0] >= 0.0 else -1.0 / n
    return (q[0] * s, q[1] * s, q[2] * s, q[3] * s)


def rig_constants(truth: dict[str, Any]) -> dict[str, Any]:
    """Constants of a rig derived once from ``truth`` (the mocap asks for poses at every frame)."""
    R_wc = quat_to_matrix(truth["q_world_chassis"])
    origin = np.asarray(truth["chassis_origin_mm"], dtype=float)
    chassis = BodyPose(
        CHASSIS_ID,
        origin + R_wc @ truth["chassis_marker_offset_mm"],
        quat_from_matrix(R_wc @ quat_to_matrix(truth["q_chassis_marker"])),
    )
    return {"R_wc": R_wc, "origin": origin, "chassis": chassis, "R_pm": quat_to_matrix(truth["q_plate_marker"])}


def rigid_body_poses(
    plant: Any, truth: dict[str, Any], theta1: float, theta2: float, constants: dict[str, Any] | None = None
) -> list[BodyPose]:
    """True (noise-free) chassis and plate rigid-body poses in Motive's world for servo angles (rad).

    ``constants``: :func:`rig_constants` of ``truth``, when the caller keeps them.
    """
    c = rig_constants(truth) if constants is None else constants
    chassis = c["chassis"]
    try:
        R_plate = np.asarray(plant.plate_rotation(theta1, theta2), dtype=float)
    except (ValueError, ArithmeticError):
        # outside what the mechanism can reach: the plate is not seen
        return [chassis, BodyPose(PLATE_ID, np.zeros(3), np.zeros(4), False, 0.0)]
    R = c["R_wc"] @ R_plate
    plate = BodyPose(
        PLATE_ID,
        c["origin"] + R @ truth["plate_marker_offset_mm"],
        np.array(_quat_of(R @ c["R_pm"])),
    )
    return [chassis, plate]


def plant_imperfections(plant: Any, **overrides: Any) -> MocapImperfections:
    """Mocap imperfections whose orientation noise is the plant's ``errors.mocap_noise``.

    The noise is split between the two bodies (``/ sqrt 2`` each) so their relative
    rotation has the plant's spread; other fields default or come from ``overrides``.
    """
    noise = getattr(getattr(plant, "errors", None), "mocap_noise", None)
    if noise is not None and "rotation_noise" not in overrides:
        overrides["rotation_noise"] = float(noise) / np.sqrt(2.0)
    return MocapImperfections(**overrides)


def start(
    plant: Any = None,
    seed: int = 0,
    faults: Faults | None = None,
    mocap_rate: float = 300.0,
    ids: tuple[int, int] = (1, 2),
    mocap_port: int = 0,
    imperfections: MocapImperfections | None = None,
    payload: float = 0.0,
    payload_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
    disturbance: Any = None,
) -> SimHandle:
    """Start the simulated rig; stop it with ``.stop()`` or use it as a context manager.

    ``plant`` defaults to ``Plant(PlantErrors.typical(seed=seed), seed=seed)``;
    the mocap orientation noise defaults to the plant's ``errors.mocap_noise``
    split between the two bodies (so their relative rotation has that spread).
    ``payload`` (kg) at ``payload_offset`` (mm, plate frame) and ``disturbance`` (a
    :class:`~spm_mechanism.sim.payload.Disturbance`) load the plate
    (:class:`~spm_mechanism.sim.payload.LoadedPlant`); ``handle.plant`` is then the loaded one.
    """
    if plant is None:
        plant = _default_plant(seed)
    if imperfections is None:
        imperfections = plant_imperfections(plant)
    truth = rig_geometry(plant, seed)
    if payload > 0.0 or disturbance is not None:
        from spm_mechanism.sim.payload import LoadedPlant

        # gravity in the chassis frame: the rig's world is Y up
        g = quat_to_matrix(truth["q_world_chassis"]).T @ np.array([0.0, -9.81, 0.0])
        plant = LoadedPlant(plant, payload, payload_offset, g, disturbance=disturbance)
        truth["payload_kg"], truth["payload_offset_mm"] = float(payload), np.asarray(payload_offset, dtype=float)
    # the payload and the disturbance load the servos' shafts too (sim.servo_dynamics: they droop and draw current)
    bus = VirtualServoBus(ids=ids, faults=faults, load=getattr(plant, "shaft_torques", None))

    last: dict[str, Any] = {}
    constants = rig_constants(truth)

    def source() -> list[BodyPose]:
        angles = tuple(float(a) for a in bus.angles()[:2])
        # The plant's loop closure is costly; a standing mechanism need not be re-solved.
        if last.get("angles") != angles or disturbance is not None:
            last["angles"], last["poses"] = angles, rigid_body_poses(plant, truth, *angles, constants)
        return last["poses"]

    server = NatNetServer(source, rate=mocap_rate, imperfections=imperfections, seed=seed, port=mocap_port)
    port = bus.start()
    try:
        address = server.start()
    except BaseException:
        bus.stop()
        raise
    return SimHandle(port, address, plant, truth, bus, server, faults or Faults())
