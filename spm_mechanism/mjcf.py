"""The laminated SPM as a MuJoCo model: its four links, two servos and the loop through the base.

The flat pattern of ``designs/spm.py`` (built by the laminate core) is exported by
:func:`laminate.io.mjcf.mjcf_model` with its two ``[[mounts]]`` (the servo shafts) as
world joints: ``servo1`` holds crank 1 on the chassis x axis, ``servo2`` crank 2 on
the y axis, both through O (the chassis origin, where every hinge line meets).  The
reference pose (``qpos0``) has both at 0, the zero pose of
:func:`spm_mechanism.kinematics.linkage.link_rotations`; the spanning tree grows from both cranks
and one hinge closes the loop (two ``connect`` equalities on its line).  Position actuators
``servo1`` and ``servo2`` act on the servo joints; the plate body is ``plate``, and its site
``plate_frame`` (at O) turns as :func:`spm_mechanism.kinematics.five_bar.forward` says.

XM430-W350-R at 12 V (ROBOTIS e-Manual): stall torque 4.1 N m, 353.5:1 gearbox,
default position P gain 800 (``KPP = 800 / 128``, PWM per encoder tick; full PWM 885 at
4096 ticks per turn), so the position loop's stiffness is
``4.1 N m / (885 / 6.25 ticks * 2 pi / 4096) = 18.9 N m/rad``; its D gain defaults
to 0, the motor's back-EMF and gear friction damp it instead (``kv`` below).

May import kinematics and the laminate core.
"""

from __future__ import annotations

import math

import numpy as np

from laminate.errors import DesignError
from laminate.io.mjcf import MjcfModel, PositionServo, mjcf_model, mounted_reference
from laminate.manufacture.values import Build
from spm_mechanism.kinematics.linkage import SERVO_EDGES, link_motions

#: XM430-W350 at 12 V: stall torque, N m.
XM430_STALL_TORQUE = 4.1
#: Its default position loop (P gain 800) as a stiffness, N m/rad (see the module docs).
XM430_KP = XM430_STALL_TORQUE / ((885.0 / (800.0 / 128.0)) * 2.0 * math.pi / 4096.0)
#: Damping of the servo's motor and gearbox, N m s/rad (critical for the rotor alone).
XM430_KV = 0.9
#: The rotor's inertia seen at the horn through the 353.5:1 gearbox, kg m^2.
XM430_ARMATURE = 0.011

SERVO_COMMENT = (
    "{name}: ROBOTIS XM430-W350-R at 12 V; kp {kp:.3g} N m/rad = stall torque 4.1 N m over the angle "
    "that saturates the PWM with the default position P gain 800 (KPP = 800/128); kv {kv:g} N m s/rad; "
    "torque limit +-4.1 N m (stall); armature {arm:g} kg m^2 (rotor through 353.5:1)"
)


def xm430_ki(position_i_gain: int) -> float:
    """The integral gain (N m / (rad s)) of an XM430 Position I Gain register value.

    ``KPI = value / 65536`` PWM per encoder tick of error summed each control cycle; taken
    as a 1 kHz cycle (an assumption: the e-Manual does not give it), with full PWM (885)
    giving the stall torque: ``ki = KPI * 1000 * (4096 / 2 pi) / 885 * 4.1``.

    >>> round(xm430_ki(1000), 2)
    46.08
    """
    if not 0 <= position_i_gain <= 16383:
        raise DesignError(f"position I gain {position_i_gain} is outside the XM430's 0..16383")
    return position_i_gain / 65536.0 * 1000.0 * (4096.0 / (2.0 * math.pi)) / 885.0 * XM430_STALL_TORQUE


def spm_model(build: Build, name: str = "spm", mesh_prefix: str | None = None,
              position_i_gain: int = 0) -> MjcfModel:
    """The MJCF model of the SPM flat pattern ``build`` (see the module docs).

    ``position_i_gain`` is the servos' Position I Gain register (factory setting 0: a
    ``<position>`` actuator, P only; otherwise a ``<pid>`` with :func:`xm430_ki`).

    Raises
    ------
    laminate.DesignError
        When the design does not mount its cranks as ``servo1`` and ``servo2``.
    """
    poses, joints = mounted_reference(build)
    drivers = {j.name: j.body for j in joints}
    want = {f"servo{k}": crank for k, (crank, _ray, _axis) in enumerate(SERVO_EDGES, start=1)}
    if drivers != want:
        raise DesignError(f"{build.design.name}: the SPM needs mounts servo1 on crank1 and servo2 on crank2 "
                          f"(mounts: {', '.join(f'{k} on {v}' for k, v in drivers.items()) or 'none'})")
    ki = xm430_ki(position_i_gain)
    comment = SERVO_COMMENT + ("; integral ki {ki:.4g} N m/(rad s) from Position I Gain {gain} "
                               "(1 kHz control cycle assumed)" if ki > 0 else "")
    servos = [PositionServo(j, kp=XM430_KP, kv=XM430_KV, torque=XM430_STALL_TORQUE, armature=XM430_ARMATURE,
                            ctrl_range=0.5 * math.pi, ki=ki,
                            comment=comment.format(name=j, kp=XM430_KP, kv=XM430_KV, arm=XM430_ARMATURE, ki=ki,
                                                   gain=position_i_gain))
              for j in want]
    comments = [
        "The laminated 2-DOF spherical parallel manipulator (designs/spm.py), exported by `spm export-mjcf`.",
        "Chassis frame: O at the origin, servo 1 about +x, servo 2 about +y, metres; qpos0 is theta1 = theta2 = 0.",
        "Body frames are flat-pattern frames; hinge joints turn about the hinge lines in the flexible mid-plane.",
    ]
    # A site on the plate whose frame is the kinematics' plate frame: its world rotation is `spm fk`'s.
    plate = np.eye(4)
    plate[:3, :3] = poses["plate"][:3, :3].T  # the plate's zero-pose rotation, undone in its own frame
    plate[:3, 3] = np.linalg.inv(poses["plate"])[:3, 3]  # at O
    comments.append("Site 'plate_frame' on the plate: its world rotation is `spm fk`'s plate rotation, "
                    "at O.")
    return mjcf_model(build, poses=poses, world_joints=joints, servos=servos, name=name,
                      mesh_prefix=mesh_prefix, comments=comments, sites={"plate_frame": ("plate", plate)})


__all__ = ["XM430_KP", "XM430_KV", "XM430_STALL_TORQUE", "link_motions", "spm_model", "xm430_ki"]
