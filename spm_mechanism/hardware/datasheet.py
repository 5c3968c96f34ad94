"""The XM430-W350's datasheet figures, and the speed and acceleration they allow under a load.

Every figure below is the ROBOTIS e-Manual's page for the XM430-W350
(emanual.robotis.com, "XM430-W350", Specifications and Control Table), at the
recommended supply of 12.0 V, except :attr:`ServoRating.rotor_inertia`, which the
datasheet does not give (see there).  A DC motor's speed falls linearly with its
torque from the no-load speed to zero at the stall torque (the datasheet's performance
graph), so under a load torque ``T`` the servo turns at most at::

    speed(T) = no_load_speed * (1 - T / stall_torque)

and from rest it accelerates at most at ``(stall_torque - T) / J`` with ``J`` its own
rotor reflected through the gear train plus what it drives.  The servo's Velocity
Limit (a control-table item, 200 units of 0.229 rpm by default: 45.8 rpm) caps the
speed below the motor's 46 rpm as well.

>>> r = XM430_W350
>>> round(r.no_load_speed, 3), round(r.velocity_limit, 3)   # rad/s
(4.817, 4.796)
>>> round(r.speed_at(0.5 * r.stall_torque) / r.no_load_speed, 3)
0.5
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from spm_mechanism.hardware.protocol import RAD_S_PER_VELOCITY_UNIT

_RPM = 2.0 * math.pi / 60.0


@dataclass(frozen=True, slots=True)
class ServoRating:
    """A servo's datasheet figures at one supply voltage (SI units: rad/s, N m, A, kg m^2).

    Attributes
    ----------
    name, voltage : the model and the supply voltage the figures hold at (V).
    no_load_speed : output speed with no load, rad/s.
    stall_torque, stall_current : torque and current at zero speed (N m, A); "the maximum
        instantaneous and static torque" (ROBOTIS).
    gear_ratio : motor turns per output turn.
    rotor_inertia : the motor's rotor, motor side (kg m^2).  Not on the datasheet: the
        XM430's coreless motor is not named; 1 g cm^2 is the order of a 16 mm coreless
        rotor.  Reflected through the 353.5:1 gears it is 0.0125 kg m^2, hundreds of times
        the laminated plate and a 50 g payload (2e-5 kg m^2 at 20 mm), so it sets the acceleration limit.
        An excitation run (``spm collect --excite``) measures the real servo instead.
    velocity_limit_units, current_limit_units : control-table defaults (Velocity Limit,
        0.229 rpm units; Current Limit, 2.69 mA units).
    position_p_gain, position_i_gain, position_d_gain, velocity_p_gain, velocity_i_gain :
        control-table defaults of the servo's own loops (KPP = P / 128, KPI = I / 65536,
        KPD = D / 16 in the firmware's units; the feedforward gains default to 0).
    """

    name: str
    voltage: float
    no_load_speed: float
    stall_torque: float
    stall_current: float
    gear_ratio: float
    rotor_inertia: float
    velocity_limit_units: int = 200
    current_limit_units: int = 1193
    position_p_gain: int = 800
    position_i_gain: int = 0
    position_d_gain: int = 0
    velocity_p_gain: int = 100
    velocity_i_gain: int = 1920

    @property
    def velocity_limit(self) -> float:
        """The Velocity Limit item's default as a speed, rad/s."""
        return self.velocity_limit_units * RAD_S_PER_VELOCITY_UNIT

    @property
    def current_limit(self) -> float:
        """The Current Limit item's default, A (above the stall current at 12 V: it never binds there)."""
        return self.current_limit_units * 2.69e-3

    @property
    def reflected_inertia(self) -> float:
        """The rotor's inertia seen at the output shaft, kg m^2."""
        return self.rotor_inertia * self.gear_ratio**2

    def speed_at(self, torque: float) -> float:
        """Highest output speed (rad/s) under a load ``torque`` (N m), on the speed-torque line."""
        return self.no_load_speed * max(0.0, 1.0 - abs(torque) / self.stall_torque)

    def acceleration_at(self, torque: float = 0.0, load_inertia: float = 0.0) -> float:
        """Highest output acceleration from rest (rad/s^2) under a load ``torque`` (N m) driving ``load_inertia`` (kg m^2)."""
        return max(0.0, self.stall_torque - abs(torque)) / (self.reflected_inertia + load_inertia)


#: ROBOTIS e-Manual, XM430-W350 (12.0 V): stall torque 4.1 N m at 2.3 A, no-load speed 46 rpm,
#: gear ratio 353.5:1; Velocity Limit 200, Current Limit 1193, Position P/I/D 800/0/0, Velocity P/I 100/1920.
XM430_W350 = ServoRating(
    name="XM430-W350", voltage=12.0, no_load_speed=46.0 * _RPM, stall_torque=4.1, stall_current=2.3,
    gear_ratio=353.5, rotor_inertia=1.0e-7,
)  # fmt: skip
