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

:func:`fit_motor` turns the figures into the DC motor behind them (:class:`DCMotor`: winding
resistance, back-EMF and torque constants, friction, the rotor's inertia), the one the
simulated servo runs (:mod:`spm_mechanism.sim.servo_dynamics`); it meets the datasheet's
no-load speed, stall torque and stall current exactly, and its speed-torque line is the one
above.

>>> r = XM430_W350
>>> round(r.no_load_speed, 3), round(r.velocity_limit, 3)   # rad/s
(4.817, 4.796)
>>> round(r.speed_at(0.5 * r.stall_torque) / r.no_load_speed, 3)
0.5
>>> m = fit_motor(r)
>>> round(m.resistance, 3), round(m.back_emf, 3), round(m.torque_constant, 3)   # ohm, V s/rad, N m/A
(5.217, 2.35, 1.809)
>>> round(m.steady_speed(r.voltage, 0.0), 3), round(m.steady_speed(r.voltage, r.stall_torque), 6)
(4.817, 0.0)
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
    no_load_current : motor current at no load (A).  Not a datasheet figure: read off the
        e-Manual's performance graph, whose torque-current line crosses zero torque at about
        0.13 A (the points (0.84 N m, 0.60 A) and (2.45 N m, 1.50 A) read off it in the ROBOTIS
        forum thread "Calculation of torque value of XM430-W350-T").
    coulomb_friction : the part of the friction (N m, at the output) that does not vanish at
        rest.  Not given anywhere; 1.5 % of the stall torque, an estimate (the rest of the
        no-load friction is taken as viscous).  With the default Position P Gain it leaves the
        servo a deadband of about two ticks (0.18 deg) unloaded.
    pwm_limit_units : the PWM Limit item's default (885 = 100 % of the supply, 0.113 % a unit).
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
    no_load_current: float = 0.13
    coulomb_friction: float = 0.06
    pwm_limit_units: int = 885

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


@dataclass(frozen=True, slots=True)
class DCMotor:
    """A brushed DC motor and its gears, seen at the output shaft (SI units).

    Quasi-static electrics (the coreless winding's L/R is far below a millisecond):
    ``current = (volts - back_emf * speed) / resistance``; output torque
    ``torque_constant * current``, less ``coulomb`` (against the motion, or holding up to it
    at rest) and ``viscous * speed``; ``inertia`` is the rotor reflected through the gears.
    ``torque_constant / back_emf`` is the gears' efficiency.
    """

    voltage: float
    resistance: float
    back_emf: float
    torque_constant: float
    coulomb: float
    viscous: float
    inertia: float

    @property
    def efficiency(self) -> float:
        """The share of the motor's torque the gears pass on (torque constant over back-EMF constant)."""
        return self.torque_constant / self.back_emf

    @property
    def damping(self) -> float:
        """The shaft's damping at a constant voltage (N m s/rad): back-EMF through the winding plus viscous friction."""
        return self.torque_constant * self.back_emf / self.resistance + self.viscous

    def steady_speed(self, volts: float, torque: float) -> float:
        """The steady speed (rad/s, >= 0) at ``volts`` against a load ``torque`` (N m, >= 0): the speed-torque line."""
        stall = self.torque_constant * volts / self.resistance - self.coulomb
        return max(0.0, (stall - torque) / self.damping)


def fit_motor(rating: ServoRating) -> DCMotor:
    """The DC motor that meets ``rating`` exactly at its voltage (see :class:`DCMotor`).

    At stall the speed is 0, so the winding is the voltage over the stall current and the
    torque constant carries the stall torque plus the friction at rest; at no load the
    back-EMF takes the voltage the no-load current leaves, and the friction the torque that
    current makes (Coulomb, the rest viscous).
    """
    v, i0, i_s = rating.voltage, rating.no_load_current, rating.stall_current
    resistance = v / i_s
    back_emf = (v - resistance * i0) / rating.no_load_speed
    kt = (rating.stall_torque + rating.coulomb_friction) / i_s
    viscous = (kt * i0 - rating.coulomb_friction) / rating.no_load_speed
    if not (0.0 < kt <= back_emf and viscous >= 0.0):
        raise ValueError(f"{rating.name}: no DC motor meets these figures (torque constant {kt:.3g} N m/A, "
                         f"back-EMF {back_emf:.3g} V s/rad, viscous friction {viscous:.3g} N m s/rad)")  # fmt: skip
    return DCMotor(v, resistance, back_emf, kt, rating.coulomb_friction, viscous, rating.reflected_inertia)


#: ROBOTIS e-Manual, XM430-W350 (12.0 V): stall torque 4.1 N m at 2.3 A, no-load speed 46 rpm,
#: gear ratio 353.5:1; Velocity Limit 200, Current Limit 1193, Position P/I/D 800/0/0, Velocity P/I 100/1920.
XM430_W350 = ServoRating(
    name="XM430-W350", voltage=12.0, no_load_speed=46.0 * _RPM, stall_torque=4.1, stall_current=2.3,
    gear_ratio=353.5, rotor_inertia=1.0e-7,
)  # fmt: skip
