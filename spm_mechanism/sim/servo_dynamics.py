"""The emulated XM430-W350's firmware loops and motor: a desired trajectory, a PWM and a shaft that follows.

What the ROBOTIS e-Manual's XM430-W350 page says the firmware does (emanual.robotis.com,
"XM430-W350", Control Table: Position PID Gain(80, 82, 84) and Feedforward 1st/2nd Gains(88,
90), Velocity PI Gain(76, 78), Goal PWM(100), PWM Limit(36), Current Limit(38), Profile
Velocity(112), Profile Acceleration(108); the same texts in the ROBOTIS-GIT/emanual
repository, ``_includes/en/dxl/control_table_position_pid_gain.md`` and
``control_table_velocity_pi_gain.md``), one firmware sample at a time:

1. Goal Position is turned into a desired position and velocity trajectory by the profile
   (Drive Mode 0, velocity-based): Profile Velocity 0 means no profile (the desired position
   steps to the goal), Profile Acceleration 0 a rectangular one (the desired speed jumps to
   Profile Velocity), both set a trapezoid; a new goal while moving starts from the present
   desired velocity (the manual's "velocity override").  They are Velocity Trajectory(136)
   and Position Trajectory(140).
2. "Feedforward and PID controller calculate PWM output for the motor based on desired
   trajectories": ``PWM = KPP e + KPI sum(e) + KPD (e - e_prev) + KFF1st v_d + KFF2nd a_d``
   with ``KPP = P / 128``, ``KPI = I / 65536``, ``KPD = D / 16`` and ``KFF = FF(TBL) / 4``
   from the control table (defaults P/I/D 800/0/0, feedforward 0).  The manual gives these
   scalings and says their constants include the sampling time, not the terms' units; this
   model reads them in the control table's own units: ``e`` in encoder ticks (the
   present position as the 12-bit encoder reads it), ``v_d`` in 0.229 rpm, ``a_d`` in
   214.577 rev/min^2, ``PWM`` in the PWM Limit's units (885 = 100 %), sums and differences
   per :data:`FIRMWARE_PERIOD` (1 ms, the Realtime Tick's unit: the servo's real control
   period is not published).  The integral is clamped at the PWM limit (the manual's
   anti-windup gain ``Ka`` is not given).
3. In velocity mode (Operating Mode 1) a PI controller does the same on the velocity:
   ``PWM = KVP e_v + KVI sum(e_v)``, ``KVP = P / 128``, ``KVI = I / 65536`` (defaults 100 /
   1920), ``e_v`` in 0.229 rpm units; Profile Acceleration ramps the desired velocity.
   PWM mode (16) takes Goal PWM as it is; current mode (0) drives Goal Current (an ideal
   current loop within the supply); current-based position mode (5) is position mode with
   the current held to Goal Current.
4. "Goal PWM sets a limit on the calculated PWM output" (it cannot exceed PWM Limit, 885 by
   default); the PWM times the supply (12.0 V) drives the motor, whose current this model
   holds to the Current Limit (1193 x 2.69 mA = 3.21 A; the manual says the current modes
   use it, and at 12 V it binds only when the motor brakes from speed: at stall the winding
   takes 2.3 A).
5. The motor (:class:`spm_mechanism.hardware.datasheet.DCMotor`, fitted to the datasheet at
   12 V: no-load 46 rpm, stall torque 4.1 N m at 2.3 A, gear ratio 353.5:1, a rotor inertia
   estimated) turns the shaft against its friction and the load the mechanism puts on it;
   Present Position, Velocity, PWM and Current report the result (the XM430 has no Present
   Load item; that is the XL430's address 126).

The shaft is integrated exactly over each sample with the PWM held (a first-order speed
under a constant voltage, and a Coulomb friction that sticks the shaft at rest while the
torque on it stays within it); a sample in which nothing changed ends the run early (a
standing servo costs one sample per call).  With the default gains the position loop has a
natural frequency of about 6 Hz, damping 0.87, a bandwidth of 5 Hz, and it follows a ramp
about 44 ms behind (``damping / stiffness``: KPP's 6.25 PWM units a tick give 19 N m/rad,
the back-EMF 0.81 N m s/rad); README's fast-motion section has the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from spm_mechanism.hardware.datasheet import XM430_W350, DCMotor, fit_motor
from spm_mechanism.hardware.protocol import RAD_PER_TICK, TICKS_PER_TURN

#: The firmware's sample period (s): the controller runs once per sample.  Not published; the
#: Realtime Tick counts milliseconds.
FIRMWARE_PERIOD = 1e-3
#: One velocity unit (0.229 rpm) and one acceleration unit (214.577 rev/min^2) in ticks/s and ticks/s^2.
TICKS_S_PER_VEL_UNIT = 0.229 / 60.0 * TICKS_PER_TURN
TICKS_S2_PER_ACC_UNIT = 214.577 / 3600.0 * TICKS_PER_TURN
#: One Present/Goal Current unit (A).
AMPS_PER_CURRENT_UNIT = 2.69e-3
UNLIMITED_ACCEL = 1.0e7  # ticks/s^2 for "Profile Acceleration 0"

MODE_CURRENT, MODE_VELOCITY, MODE_POSITION, MODE_EXTENDED, MODE_CURRENT_POSITION, MODE_PWM = 0, 1, 3, 4, 5, 16

#: The XM430-W350's motor, fitted to its datasheet at 12 V.
XM430_MOTOR = fit_motor(XM430_W350)


@dataclass(frozen=True, slots=True)
class Command:
    """The control table items the loops read, in the firmware's units, taken once per change of the table.

    ``vmax`` (ticks/s; 0: no profile) and ``amax`` (ticks/s^2) are the profile's, gains as in the
    table (``kpp`` = Position P Gain / 128 ...), ``pwm_limit`` (PWM units) the lower of Goal PWM
    and PWM Limit, ``current_limit`` (A) the Current Limit (and Goal Current, in the current modes).
    """

    torque: bool
    mode: int
    goal_position: float
    goal_velocity: float  # ticks/s
    goal_pwm: float
    goal_current: float  # A
    vmax: float
    amax: float
    kpp: float
    kpi: float
    kpd: float
    kff1: float
    kff2: float
    kvp: float
    kvi: float
    pwm_limit: float
    pwm_full: float  # PWM units that put the whole supply on the motor (885)
    current_limit: float


class Drive:
    """The servo's moving state: shaft (ticks, ticks/s), desired trajectory, controller memory, outputs.

    ``position``/``velocity`` are the shaft's, ``traj_position``/``traj_velocity`` the profile's;
    ``pwm`` (PWM units) and ``current`` (A) what the last sample applied.
    """

    __slots__ = ("motor", "supply", "position", "velocity", "traj_position", "traj_velocity", "traj_accel",
                 "integral", "last_error", "pwm", "current", "_e", "_b")  # fmt: skip

    def __init__(self, position: float, motor: DCMotor = XM430_MOTOR, supply: float = 12.0) -> None:
        self.motor = motor
        self.supply = supply
        self.position = position
        self.velocity = 0.0
        self.hold()
        h, m = FIRMWARE_PERIOD, motor
        # exact first-order decay over one sample: with the winding in circuit, and without (current held)
        self._e = _decay(m.inertia, m.damping, h)
        self._b = _decay(m.inertia, m.viscous, h)

    def hold(self) -> None:
        """Desired trajectory := the shaft, controller memory cleared (torque on, reboot)."""
        self.traj_position = float(round(self.position))
        self.traj_velocity = 0.0
        self.traj_accel = 0.0
        self.integral = 0.0
        self.last_error = 0.0
        self.pwm = 0.0
        self.current = 0.0

    def run(self, c: Command, n: int, load: float = 0.0) -> None:
        """``n`` firmware samples under command ``c`` with an external ``load`` torque (N m, positive turns the
        shaft towards higher ticks); stops early once a sample changes nothing."""
        for _ in range(n):
            before = (self.position, self.velocity, self.traj_position, self.traj_velocity, self.integral, self.last_error)
            self._sample(c, load)
            if before == (self.position, self.velocity, self.traj_position, self.traj_velocity, self.integral,
                          self.last_error):  # fmt: skip
                return

    # -- one sample ---------------------------------------------------------
    def _profile(self, c: Command) -> None:
        h = FIRMWARE_PERIOD
        if c.mode in (MODE_VELOCITY,):
            dv = c.goal_velocity - self.traj_velocity
            step = c.amax * h
            dv = step if dv > step else -step if dv < -step else dv
            self.traj_velocity += dv
            self.traj_accel = dv / h
            return
        goal = c.goal_position
        if c.vmax <= 0.0:  # Profile Velocity 0: no profile, the desired position steps to the goal
            self.traj_position, self.traj_velocity, self.traj_accel = goal, 0.0, 0.0
            return
        err = goal - self.traj_position
        v0 = self.traj_velocity
        # fastest approach that can still stop at the goal
        v_des = math.copysign(min(c.vmax, math.sqrt(2.0 * c.amax * abs(err))), err)
        dv = v_des - v0
        step = c.amax * h
        dv = step if dv > step else -step if dv < -step else dv
        v = v0 + dv
        move = v * h
        if err == 0.0 or (err > 0 and move >= err) or (err < 0 and move <= err):
            self.traj_position, v = goal, 0.0  # arrived (the last step is tiny)
        else:
            self.traj_position += move
        self.traj_velocity = v
        self.traj_accel = (v - v0) / h

    def _controller(self, c: Command) -> float:
        """The PWM (units) the firmware computes this sample (before the limit)."""
        mode = c.mode
        if mode == MODE_PWM:
            return c.goal_pwm
        lim = c.pwm_limit
        if mode == MODE_VELOCITY:
            e = (self.traj_velocity - self.velocity) / TICKS_S_PER_VEL_UNIT
            if c.kvi > 0.0:
                self.integral = _clamp(self.integral + e, lim / c.kvi)
            return c.kvp * e + c.kvi * self.integral
        if mode == MODE_CURRENT:
            m = self.motor
            amps = _clamp(c.goal_current, c.current_limit)
            volts = m.resistance * amps + m.back_emf * self.velocity * RAD_PER_TICK
            return volts / self.supply * c.pwm_full
        e = self.traj_position - math.floor(self.position + 0.5)  # the encoder's whole ticks
        if c.kpi > 0.0:
            self.integral = _clamp(self.integral + e, lim / c.kpi)
        d = e - self.last_error
        self.last_error = e
        out = c.kpp * e + c.kpi * self.integral + c.kpd * d
        if c.kff1 or c.kff2:
            out += c.kff1 * self.traj_velocity / TICKS_S_PER_VEL_UNIT + c.kff2 * self.traj_accel / TICKS_S2_PER_ACC_UNIT
        return out

    def _sample(self, c: Command, load: float) -> None:
        m = self.motor
        if c.torque:
            self._profile(c)
            pwm = _clamp(self._controller(c), c.pwm_limit)
            volts = self.supply * pwm / c.pwm_full
            ilim = c.current_limit
        else:
            pwm, volts, ilim = 0.0, 0.0, 0.0  # the bridge is off: no current, no back-EMF braking
        w = self.velocity * RAD_PER_TICK
        i_free = (volts - m.back_emf * w) / m.resistance
        if c.torque and abs(i_free) <= ilim:
            drive, damping, decay = m.torque_constant * volts / m.resistance + load, m.damping, self._e
        else:
            held = math.copysign(ilim, i_free) if c.torque else 0.0
            drive, damping, decay = m.torque_constant * held + load, m.viscous, self._b
        w1, dx = _shaft(w, drive, m.coulomb, damping, m.inertia, decay)
        self.position += dx / RAD_PER_TICK
        self.velocity = w1 / RAD_PER_TICK
        self.pwm = pwm
        i = (volts - m.back_emf * w1) / m.resistance if c.torque else 0.0
        self.current = _clamp(i, ilim) if c.torque else 0.0


def _clamp(v: float, lim: float) -> float:
    return lim if v > lim else -lim if v < -lim else v


def _decay(inertia: float, damping: float, h: float) -> tuple[float, float]:
    """``(exp(-h / tau), tau (1 - exp(-h / tau)))`` with ``tau = inertia / damping`` (``(1, h)`` without damping)."""
    if damping <= 0.0:
        return 1.0, h
    tau = inertia / damping
    e = math.exp(-h / tau)
    return e, tau * (1.0 - e)


def _shaft(w: float, drive: float, coulomb: float, damping: float, inertia: float,
           decay: tuple[float, float]) -> tuple[float, float]:  # fmt: skip
    """Speed (rad/s) after one sample and the angle turned (rad): ``J w' = drive - coulomb sgn(w) - damping w``.

    At rest the shaft sticks while ``|drive| <= coulomb``; a speed that would change sign
    within the sample stops at zero there (the next sample decides whether it breaks away).
    """
    h = FIRMWARE_PERIOD
    if w == 0.0:
        if abs(drive) <= coulomb:
            return 0.0, 0.0
        s = 1.0 if drive > 0.0 else -1.0
    else:
        s = 1.0 if w > 0.0 else -1.0
    f = drive - coulomb * s
    e, span = decay
    if damping > 0.0:
        w_inf = f / damping
        w1 = w_inf + (w - w_inf) * e
        dx = w_inf * h + (w - w_inf) * span
    else:  # constant acceleration
        a = f / inertia
        w1, dx = w + a * h, (w + 0.5 * a * h) * h
    if w1 * s >= 0.0:
        return w1, dx
    # the speed reaches zero within the sample: stop there
    if damping > 0.0:
        tau = inertia / damping
        r = w_inf / (w_inf - w)  # exp(-t_stop / tau), in (0, 1)
        return 0.0, w_inf * (-tau * math.log(r)) + (w - w_inf) * tau * (1.0 - r)
    a = f / inertia
    return 0.0, -0.5 * w * w / a


@dataclass(frozen=True, slots=True)
class LinearResponse:
    """The position loop's small-signal response (nothing saturated): ``J x'' + c x' = K (x_d - x)``.

    ``stiffness`` K (N m/rad) is the Position P Gain through the PWM, the supply, the winding
    and the torque constant; ``damping`` c (N m s/rad) the back-EMF through the winding plus
    the viscous friction; ``inertia`` J the rotor's through the gears.  ``deadband`` (rad) is
    how far from its goal the Coulomb friction holds the shaft (``coulomb / K``).
    """

    stiffness: float
    damping: float
    inertia: float
    deadband: float

    @property
    def natural_frequency(self) -> float:
        """rad/s."""
        return math.sqrt(self.stiffness / self.inertia)

    @property
    def damping_ratio(self) -> float:
        return self.damping / (2.0 * math.sqrt(self.stiffness * self.inertia))

    @property
    def ramp_lag(self) -> float:
        """How far behind a ramp the shaft follows (s): ``c / K``."""
        return self.damping / self.stiffness

    @property
    def bandwidth_hz(self) -> float:
        """The -3 dB bandwidth of the second-order response (Hz)."""
        z = self.damping_ratio
        x = 1.0 - 2.0 * z * z
        return self.natural_frequency * math.sqrt(x + math.sqrt(x * x + 1.0)) / (2 * math.pi)


def linear_response(p_gain: int, motor: DCMotor = XM430_MOTOR, supply: float = 12.0,
                    pwm_full: float = 885.0) -> LinearResponse:  # fmt: skip
    """The position loop's response with Position P Gain ``p_gain`` (control-table units; no I, no D).

    >>> r = linear_response(800)   # the default gain
    >>> round(r.natural_frequency / (2 * math.pi), 2), round(r.damping_ratio, 2), round(r.bandwidth_hz, 2)
    (6.23, 0.87, 4.87)
    """
    volts_per_tick = p_gain / 128.0 * supply / pwm_full
    k = volts_per_tick / motor.resistance * motor.torque_constant / RAD_PER_TICK
    return LinearResponse(k, motor.damping, motor.inertia, motor.coulomb / k)
