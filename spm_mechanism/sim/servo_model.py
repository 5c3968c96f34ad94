"""An emulated XM430-W350: control table memory, its validation rules, and the servo behind it.

The model is a clock-free state machine: :meth:`XM430.advance` moves it by ``dt``
seconds, so tests can drive it deterministically; the virtual bus
(:mod:`spm_mechanism.sim.bus`) advances it on the wall clock, with the torque the
mechanism puts on the shaft.  What moves the shaft is the firmware's loops and a DC motor
fitted to the datasheet (:mod:`spm_mechanism.sim.servo_dynamics`: the profile, the position
PID and velocity PI, the PWM and current limits, the motor and its friction): the shaft lags
its desired trajectory, accelerates no faster than its torque allows and slows under load.

Not modelled: the time-based profile (Drive Mode bit 2), the bus watchdog, Homing Offset,
the direction bit, temperature and voltage (constant 30 C, 12.0 V), backlash.  A hardware
error whose bit is set in Shutdown (63) turns the torque off and latches the alert bit until
a reboot, as on the real servo.

>>> s = XM430(1)
>>> _ = s.write(ADDR_TORQUE_ENABLE, bytes([1]))
>>> s.write(ADDR_GOAL_POSITION, u32(2048 + 1024))
0
>>> for _ in range(2000):
...     s.advance(0.001)
>>> abs(s.present_position_ticks() - 3072) <= 2   # within the friction's deadband of the goal
True
"""

from __future__ import annotations

from dataclasses import dataclass

from spm_mechanism.hardware.protocol import (
    ADDR_GOAL_POSITION,
    ADDR_GOAL_VELOCITY,
    ADDR_HARDWARE_ERROR_STATUS,
    ADDR_MAX_POSITION_LIMIT,
    ADDR_MIN_POSITION_LIMIT,
    ADDR_MOVING,
    ADDR_OPERATING_MODE,
    ADDR_PRESENT_POSITION,
    ADDR_PRESENT_VELOCITY,
    ADDR_PROFILE_ACCELERATION,
    ADDR_PROFILE_VELOCITY,
    ADDR_TORQUE_ENABLE,
    ADDR_VELOCITY_LIMIT,
    CENTER_TICK,
    EEPROM_END,
    ERR_ACCESS,
    ERR_DATA_LIMIT,
    ERR_DATA_RANGE,
    OPERATING_MODE_POSITION,
    OPERATING_MODE_VELOCITY,
    RAD_PER_TICK,
    XM430_MODEL_NUMBER,
    signed32,
    u32,  # used by the module doctest
)
from spm_mechanism.sim.servo_dynamics import (
    AMPS_PER_CURRENT_UNIT,
    FIRMWARE_PERIOD,
    MODE_CURRENT,
    MODE_CURRENT_POSITION,
    TICKS_S2_PER_ACC_UNIT,
    TICKS_S_PER_VEL_UNIT,
    UNLIMITED_ACCEL,
    Command,
    Drive,
)

TABLE_SIZE = 256
ADDR_PWM_LIMIT, ADDR_CURRENT_LIMIT = 36, 38
ADDR_VELOCITY_I_GAIN, ADDR_VELOCITY_P_GAIN = 76, 78
ADDR_POSITION_D_GAIN, ADDR_POSITION_I_GAIN, ADDR_POSITION_P_GAIN = 80, 82, 84
ADDR_FEEDFORWARD_2ND_GAIN, ADDR_FEEDFORWARD_1ST_GAIN = 88, 90
ADDR_GOAL_PWM, ADDR_GOAL_CURRENT = 100, 102
ADDR_MOVING_STATUS, ADDR_PRESENT_PWM, ADDR_PRESENT_CURRENT = 123, 124, 126
ADDR_VELOCITY_TRAJECTORY, ADDR_POSITION_TRAJECTORY = 136, 140


@dataclass(frozen=True, slots=True)
class Item:
    """One control table item."""

    name: str
    address: int
    size: int
    writable: bool
    default: int
    low: int | None = None
    high: int | None = None


ITEMS: tuple[Item, ...] = (
    Item("Model Number", 0, 2, False, XM430_MODEL_NUMBER),
    Item("Model Information", 2, 4, False, 0),
    Item("Firmware Version", 6, 1, False, 52),
    Item("ID", 7, 1, True, 1, 0, 252),
    Item("Baud Rate", 8, 1, True, 3, 0, 7),
    Item("Return Delay Time", 9, 1, True, 250, 0, 254),
    Item("Drive Mode", 10, 1, True, 0, 0, 13),
    Item("Operating Mode", 11, 1, True, OPERATING_MODE_POSITION),
    Item("Secondary ID", 12, 1, True, 255, 0, 255),
    Item("Protocol Type", 13, 1, True, 2, 1, 2),
    Item("Homing Offset", 20, 4, True, 0, -1_044_479, 1_044_479),
    Item("Moving Threshold", 24, 4, True, 10, 0, 1023),
    Item("Temperature Limit", 31, 1, True, 80, 0, 100),
    Item("Max Voltage Limit", 32, 2, True, 160, 60, 160),
    Item("Min Voltage Limit", 34, 2, True, 95, 60, 160),
    Item("PWM Limit", 36, 2, True, 885, 0, 885),
    Item("Current Limit", 38, 2, True, 1193, 0, 1193),
    Item("Velocity Limit", 44, 4, True, 200, 0, 1023),
    Item("Max Position Limit", 48, 4, True, 4095, 0, 4095),
    Item("Min Position Limit", 52, 4, True, 0, 0, 4095),
    Item("Shutdown", 63, 1, True, 52, 0, 255),
    Item("Torque Enable", 64, 1, True, 0, 0, 1),
    Item("LED", 65, 1, True, 0, 0, 1),
    Item("Status Return Level", 68, 1, True, 2, 0, 2),
    Item("Registered Instruction", 69, 1, False, 0),
    Item("Hardware Error Status", 70, 1, False, 0),
    Item("Velocity I Gain", 76, 2, True, 1920, 0, 16383),
    Item("Velocity P Gain", 78, 2, True, 100, 0, 16383),
    Item("Position D Gain", 80, 2, True, 0, 0, 16383),
    Item("Position I Gain", 82, 2, True, 0, 0, 16383),
    Item("Position P Gain", 84, 2, True, 800, 0, 16383),
    Item("Feedforward 2nd Gain", 88, 2, True, 0, 0, 16383),
    Item("Feedforward 1st Gain", 90, 2, True, 0, 0, 16383),
    Item("Bus Watchdog", 98, 1, True, 0, 0, 127),
    Item("Goal PWM", 100, 2, True, 885, -885, 885),
    Item("Goal Current", 102, 2, True, 1193, -1193, 1193),
    Item("Goal Velocity", 104, 4, True, 0),
    Item("Profile Acceleration", 108, 4, True, 0, 0, 32767),
    Item("Profile Velocity", 112, 4, True, 0, 0, 32767),
    Item("Goal Position", 116, 4, True, CENTER_TICK),
    Item("Realtime Tick", 120, 2, False, 0),
    Item("Moving", 122, 1, False, 0),
    Item("Moving Status", 123, 1, False, 0),
    Item("Present PWM", 124, 2, False, 0),
    Item("Present Current", 126, 2, False, 0),
    Item("Present Velocity", 128, 4, False, 0),
    Item("Present Position", 132, 4, False, CENTER_TICK),
    Item("Velocity Trajectory", 136, 4, False, 0),
    Item("Position Trajectory", 140, 4, False, CENTER_TICK),
    Item("Present Input Voltage", 144, 2, False, 120),
    Item("Present Temperature", 146, 1, False, 30),
)
_OPERATING_MODES = {MODE_CURRENT, 1, 3, 4, MODE_CURRENT_POSITION, 16}


def _get(mem: bytearray | bytes, item: Item) -> int:
    value = int.from_bytes(mem[item.address : item.address + item.size], "little")
    if item.size == 4:
        return signed32(value)
    if item.size == 2 and item.low is not None and item.low < 0 and value & 0x8000:
        return value - 0x10000
    return value


class XM430:
    """One emulated servo: memory, validation rules and the servo's moving state.

    Parameters
    ----------
    dxl_id : bus id (also written to the ID item).
    position_rad : initial shaft angle (rad, 0 at tick 2048).
    """

    def __init__(self, dxl_id: int, position_rad: float = 0.0) -> None:
        self.mem = bytearray(TABLE_SIZE)
        self.drive = Drive(CENTER_TICK + position_rad / RAD_PER_TICK)
        self.tick_ms = 0.0
        self._pending = 0.0  # s not yet run (the firmware runs whole samples)
        self._command: Command | None = None
        self.reset_ram(eeprom=True)
        self.mem[7] = dxl_id
        self.registered: tuple[int, bytes] | None = None

    # -- the shaft ------------------------------------------------------
    @property
    def position(self) -> float:
        """The shaft's angle in ticks (continuous)."""
        return self.drive.position

    @position.setter
    def position(self, ticks: float) -> None:
        """Turn the shaft to ``ticks`` by hand: it stands there, and a servo with its torque on holds it."""
        self.drive.position, self.drive.velocity = float(ticks), 0.0
        self.drive.hold()

    @property
    def velocity(self) -> float:
        """The shaft's speed in ticks/s."""
        return self.drive.velocity

    # -- memory ---------------------------------------------------------
    @property
    def id(self) -> int:
        return self.mem[7]

    def reset_ram(self, eeprom: bool = False) -> None:
        """Load defaults into RAM (and EEPROM too when ``eeprom``), as a power cycle or reboot does."""
        for item in ITEMS:
            if eeprom or item.address >= EEPROM_END:
                self.mem[item.address : item.address + item.size] = (item.default & ((1 << (8 * item.size)) - 1)).to_bytes(
                    item.size, "little"
                )
        self.drive.hold()
        self._set(ADDR_GOAL_POSITION, int(round(self.drive.position)))
        self._command = None

    def value(self, address: int) -> int:
        """Current value of the item starting at ``address``."""
        return _get(self.mem, _BY_ADDRESS[address])

    def _set(self, address: int, value: int) -> None:
        item = _BY_ADDRESS[address]
        self.mem[address : address + item.size] = (value & ((1 << (8 * item.size)) - 1)).to_bytes(item.size, "little")

    @property
    def torque(self) -> bool:
        return bool(self.mem[ADDR_TORQUE_ENABLE])

    @property
    def hardware_error(self) -> int:
        return self.mem[ADDR_HARDWARE_ERROR_STATUS]

    def raise_hardware_error(self, bits: int) -> None:
        """Latch hardware error ``bits``; torque goes off if Shutdown selects any of them."""
        self.mem[ADDR_HARDWARE_ERROR_STATUS] |= bits
        if self.mem[63] & bits:
            self.mem[ADDR_TORQUE_ENABLE] = 0
            self._command = None

    def present_position_ticks(self) -> int:
        return int(round(self.drive.position))

    def present_velocity_units(self) -> int:
        return int(round(self.drive.velocity / TICKS_S_PER_VEL_UNIT))

    def present_current_units(self) -> int:
        """Present Current (2.69 mA units, signed)."""
        return int(round(self.drive.current / AMPS_PER_CURRENT_UNIT))

    def angle(self) -> float:
        """Shaft angle as the encoder reports it (rad, continuous)."""
        return (self.drive.position - CENTER_TICK) * RAD_PER_TICK

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        """(error number, data) for a READ of ``length`` bytes at ``address``."""
        if length <= 0 or address < 0 or address + length > TABLE_SIZE:
            return ERR_DATA_RANGE, b""
        self._refresh_present()
        return 0, bytes(self.mem[address : address + length])

    def _refresh_present(self) -> None:
        d = self.drive
        self._set(ADDR_PRESENT_POSITION, self.present_position_ticks())
        self._set(ADDR_PRESENT_VELOCITY, self.present_velocity_units())
        self._set(ADDR_PRESENT_PWM, int(round(d.pwm)))
        self._set(ADDR_PRESENT_CURRENT, self.present_current_units())
        self._set(ADDR_VELOCITY_TRAJECTORY, int(round(d.traj_velocity / TICKS_S_PER_VEL_UNIT)))
        self._set(ADDR_POSITION_TRAJECTORY, int(round(d.traj_position)))
        self._set(120, int(self.tick_ms) % 32768)
        moving = abs(self.present_velocity_units()) > self.value(24)
        profiling = self.torque and self.mem[ADDR_OPERATING_MODE] != OPERATING_MODE_VELOCITY and \
            d.traj_position != self.value(ADDR_GOAL_POSITION)  # fmt: skip
        self.mem[ADDR_MOVING] = int(moving or profiling)
        # Moving Status: bit 0 in position (within the Moving Threshold of the goal), bit 1 profile ongoing
        in_position = abs(self.value(ADDR_GOAL_POSITION) - d.position) <= self.value(24)
        self.mem[ADDR_MOVING_STATUS] = int(in_position and not profiling) | (int(profiling) << 1)

    def write(self, address: int, data: bytes) -> int:
        """Apply a WRITE; returns the error number (0 on success, nothing written otherwise)."""
        if not data or address < 0 or address + len(data) > TABLE_SIZE:
            return ERR_DATA_RANGE
        end = address + len(data)
        touched = [it for it in ITEMS if it.address < end and address < it.address + it.size]
        if any(not it.writable for it in touched):
            return ERR_ACCESS
        if address < EEPROM_END and self.torque:
            return ERR_ACCESS  # EEPROM is locked while torque is on
        trial = bytearray(self.mem)
        trial[address:end] = data
        for it in touched:
            v = _get(trial, it)
            if it.low is not None and not it.low <= v <= (it.high if it.high is not None else v):
                return ERR_DATA_RANGE
            if it.address == ADDR_OPERATING_MODE and v not in _OPERATING_MODES:
                return ERR_DATA_RANGE
            if it.address == ADDR_GOAL_POSITION and self.mem[ADDR_OPERATING_MODE] == OPERATING_MODE_POSITION:
                if not _get(trial, _BY_ADDRESS[ADDR_MIN_POSITION_LIMIT]) <= v <= _get(trial, _BY_ADDRESS[ADDR_MAX_POSITION_LIMIT]):
                    return ERR_DATA_LIMIT
            if it.address == ADDR_GOAL_VELOCITY and abs(v) > _get(trial, _BY_ADDRESS[ADDR_VELOCITY_LIMIT]):
                return ERR_DATA_LIMIT
            if it.address == ADDR_GOAL_PWM and abs(v) > _get(trial, _BY_ADDRESS[ADDR_PWM_LIMIT]):
                return ERR_DATA_LIMIT
            if it.address == ADDR_GOAL_CURRENT and abs(v) > _get(trial, _BY_ADDRESS[ADDR_CURRENT_LIMIT]):
                return ERR_DATA_LIMIT
        was_on = self.torque
        self.mem[address:end] = data
        self._command = None
        if not was_on and self.torque:
            # Torque on: hold where the shaft is (goal := present), as the servo does.
            self._set(ADDR_GOAL_POSITION, self.present_position_ticks())
            self.drive.hold()
        return 0

    # -- motion -----------------------------------------------------------
    def command(self) -> Command:
        """The control table as the loops read it (cached until the next write)."""
        if self._command is None:
            self._command = self._make_command()
        return self._command

    def _make_command(self) -> Command:
        v = self.value
        vlim = v(ADDR_VELOCITY_LIMIT) * TICKS_S_PER_VEL_UNIT
        pv = v(ADDR_PROFILE_VELOCITY) * TICKS_S_PER_VEL_UNIT
        pa = v(ADDR_PROFILE_ACCELERATION) * TICKS_S2_PER_ACC_UNIT
        mode = self.mem[ADDR_OPERATING_MODE]
        pwm_full = float(_BY_ADDRESS[ADDR_PWM_LIMIT].high)  # type: ignore[arg-type]
        pwm_limit = float(v(ADDR_PWM_LIMIT))
        if mode != 16:
            pwm_limit = min(pwm_limit, float(abs(v(ADDR_GOAL_PWM))))
        ilim = v(ADDR_CURRENT_LIMIT) * AMPS_PER_CURRENT_UNIT
        goal_current = v(ADDR_GOAL_CURRENT) * AMPS_PER_CURRENT_UNIT
        if mode == MODE_CURRENT_POSITION:
            ilim = min(ilim, abs(goal_current))
        return Command(
            torque=self.torque, mode=mode, goal_position=float(v(ADDR_GOAL_POSITION)),
            goal_velocity=v(ADDR_GOAL_VELOCITY) * TICKS_S_PER_VEL_UNIT, goal_pwm=float(v(ADDR_GOAL_PWM)),
            goal_current=goal_current if mode == MODE_CURRENT else 0.0,
            vmax=min(pv, vlim) if pv > 0 else 0.0, amax=pa if pa > 0 else UNLIMITED_ACCEL,
            kpp=v(ADDR_POSITION_P_GAIN) / 128.0, kpi=v(ADDR_POSITION_I_GAIN) / 65536.0, kpd=v(ADDR_POSITION_D_GAIN) / 16.0,
            kff1=v(ADDR_FEEDFORWARD_1ST_GAIN) / 4.0, kff2=v(ADDR_FEEDFORWARD_2ND_GAIN) / 4.0,
            kvp=v(ADDR_VELOCITY_P_GAIN) / 128.0, kvi=v(ADDR_VELOCITY_I_GAIN) / 65536.0,
            pwm_limit=pwm_limit, pwm_full=pwm_full, current_limit=ilim,
        )  # fmt: skip

    def advance(self, dt: float, load: float = 0.0) -> None:
        """Move the model forward by ``dt`` seconds under an external ``load`` torque on the shaft (N m, positive
        towards higher ticks), in whole firmware samples (the remainder waits for the next call)."""
        if dt <= 0:
            return
        self.tick_ms += dt * 1000.0
        self._pending += dt
        n = int(self._pending / FIRMWARE_PERIOD)
        if n <= 0:
            return
        self._pending -= n * FIRMWARE_PERIOD
        self.drive.run(self.command(), n, load)


_BY_ADDRESS = {it.address: it for it in ITEMS}
