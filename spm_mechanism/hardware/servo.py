"""The two XM430-W350 servos of the SPM, over Dynamixel Protocol 2.0.

Built on the official ``dynamixel_sdk`` (``PortHandler``, ``PacketHandler(2.0)``,
``GroupSyncWrite``, ``GroupSyncRead``).  The same code drives real servos on a
USB adapter (``/dev/ttyUSB0``) and the virtual bus of :mod:`spm_mechanism.sim`
(a pty path).

Interface (kept stable for the identification and control code)::

    ServoPair(port, ids=(1, 2), baudrate=1_000_000, limits=None,   # port: path or PortHandler
              latency_timer_ms=None, timeout_margin_ms=2.0, max_retries=5,
              answer_budget_ms=None,   # None: PTY_ANSWER_BUDGET_MS on a pty, else 0
              position_p_gain=None)    # None: the servos' own Position P Gain
        context manager: opens the port, pings every id (model number must be
        1020) and on exit (normal, exception, Ctrl-C/KeyboardInterrupt) disables
        the torque of both servos (and puts back a Position P Gain it changed).
      .configure(mode="position"|"velocity", profile_velocity=0.0 [rad/s],
                 profile_acceleration=0.0 [rad/s^2], return_delay_us=0)
        torque off, then Operating Mode, Return Delay Time and Min/Max Position
        Limit (EEPROM, from ``limits``), then Profile Velocity/Acceleration
        (velocity 0 = the limits' max_velocity; acceleration 0 = unlimited),
        and ``position_p_gain`` if given (RAM, Position P Gain, address 84).
      .enable() / .disable()               torque on / off for both
      .write_positions(theta1, theta2)     rad; ONE sync-write of Goal Position
      .write_profile_positions(theta1, theta2, w1, w2)
                                           rad, rad/s; ONE sync-write of Profile Velocity
                                           and Goal Position (adjacent items, 8 bytes)
      .write_velocities(w1, w2)            rad/s; ONE sync-write of Goal Velocity
      .read_state() -> (positions (2,) rad, velocities (2,) rad/s)
                                           ONE sync-read of Present Velocity+Position
      .stats -> ServoStats                 retries, crc_errors, timeouts, late_answers, stale, ...
    ServoLimits(lower=(lo1, lo2), upper=(hi1, hi2), max_velocity)   rad, rad/s
    scan(port, baudrate=1_000_000) -> {id: (model_number, firmware)}

Slow or lost answers
--------------------
A transaction is retried after each attempt's timeout (below) until ``max_retries + 1``
attempts *and* ``answer_budget_ms`` are spent; on a pty (``spm sim up``, whose answers
are late under CPU load but never lost) the budget is 1 s by default, on a real adapter
0 (the attempts alone: a real fault stops motion within them).  Protocol 2.0 status
packets carry no sequence number, so a late answer is matched to its request by its
length: a retried sync-read asks for 8 to 11 bytes (the state is the first 8), and a
late status of an earlier attempt of the same read is taken (slow, not lost:
``stats.late_answers``), one of an older read discarded (``stats.stale``); other
transactions skip statuses of the wrong length and, after a failed attempt, wait for
the line to fall quiet.  A port whose other end is gone (unplugged adapter, stopped
emulator) raises :class:`ServoCommError` at once.

Errors: :class:`LimitError` (a goal outside the software limits: raised before
anything reaches the bus), :class:`ServoCommError` (retry budget exhausted, port
problems), :class:`ServoHardwareError` (alert bit: Hardware Error Status was read,
torque disabled).  All derive from :class:`ServoError`.

Angles: 0 rad is position tick 2048 (the middle of the servo's turn), 4096
ticks per turn; velocity units of 0.229 rpm.

USB latency (FTDI)
------------------
USB-serial adapters based on FTDI chips (U2D2, USB2Dynamixel) buffer received
bytes for up to the *latency timer*, 16 ms by default, so every status packet is
late by up to 16 ms and a read/write cycle cannot beat ~16 ms.  Set it to 1 ms::

    cat /sys/bus/usb-serial/devices/ttyUSB0/latency_timer      # 16
    echo 1 | sudo tee /sys/bus/usb-serial/devices/ttyUSB0/latency_timer

(or a udev rule: ``ACTION=="add", SUBSYSTEM=="usb-serial", DRIVERS=="ftdi_sio",
ATTR{latency_timer}="1"``).  The packet timeout is the SDK's formula,
``bytes * 10 bit / baud + 2 * latency + margin``; with ``latency_timer_ms=None``
the driver reads the adapter's value from sysfs (:func:`read_latency_timer`) and
assumes the SDK's 16 ms where there is none (a pty, another OS).  The servos' Return Delay
Time (default 250 = 500 us) is set to 0 by :meth:`ServoPair.configure`.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType
from typing import Any

import numpy as np

from spm_mechanism.hardware import protocol as P
from spm_mechanism.hardware.servo_errors import LimitError, ServoCommError, ServoError, ServoHardwareError
from spm_mechanism.hardware.servo_link import (
    _TAGS,
    PTY_ANSWER_BUDGET_MS,
    _latency,
    _make_packet_handler,
    _make_port,
    _sdk,
    is_pseudo_terminal,
)

MODES = {"position": P.OPERATING_MODE_POSITION, "velocity": P.OPERATING_MODE_VELOCITY}


def describe_hardware_error(bits: int) -> str:
    """Human names of Hardware Error Status bits.

    >>> describe_hardware_error(0x20)
    'overload'
    """
    names = [name for bit, name in P.HW_ERROR_NAMES.items() if bits & bit]
    return ", ".join(names) if names else f"0x{bits:02X}"


@dataclass(frozen=True, slots=True)
class ServoLimits:
    """Software limits: per-servo angle range (rad) and a speed cap (rad/s).

    >>> lim = ServoLimits(lower=(-1.0, -1.0), upper=(1.0, 1.0), max_velocity=2.0)
    >>> lim.contains(0.5, -0.5), lim.contains(1.5, 0.0)
    (True, False)
    """

    lower: tuple[float, float]
    upper: tuple[float, float]
    max_velocity: float

    def __post_init__(self) -> None:
        if len(self.lower) != 2 or len(self.upper) != 2:
            raise ValueError(f"limits need two servos, got lower={self.lower} upper={self.upper}")
        for i in range(2):
            if not self.lower[i] < self.upper[i]:
                raise ValueError(f"servo {i + 1} limits: lower {self.lower[i]} is not below upper {self.upper[i]}")
            if not (P.rad_to_ticks(self.lower[i]) >= 0 and P.rad_to_ticks(self.upper[i]) <= P.TICKS_PER_TURN - 1):
                raise ValueError(
                    f"servo {i + 1} limits [{self.lower[i]}, {self.upper[i]}] rad leave the servo's one turn "
                    f"[{P.ticks_to_rad(0):.4f}, {P.ticks_to_rad(P.TICKS_PER_TURN - 1):.4f}] rad"
                )
        if not self.max_velocity > 0:
            raise ValueError(f"max_velocity {self.max_velocity} rad/s must be positive")

    @classmethod
    def from_workspace(cls, margin: float = math.radians(10.0), max_velocity: float = 3.0) -> ServoLimits:
        """``|theta| <= WORKSPACE_LIMIT - margin`` for both servos (:mod:`spm_mechanism.kinematics.five_bar`).

        The working branch is the open square ``|theta1|, |theta2| < pi/2``; its edge is
        singular, so the limits keep ``margin`` (rad) away from it.

        >>> lim = ServoLimits.from_workspace()
        >>> round(math.degrees(lim.upper[0]), 6), lim.max_velocity
        (80.0, 3.0)
        """
        from spm_mechanism.kinematics.five_bar import WORKSPACE_LIMIT

        edge = float(WORKSPACE_LIMIT) - margin
        if not edge > 0:
            raise ValueError(f"margin {margin} rad leaves no workspace (limit {WORKSPACE_LIMIT} rad)")
        return cls(lower=(-edge, -edge), upper=(edge, edge), max_velocity=max_velocity)

    def contains(self, theta1: float, theta2: float) -> bool:
        return bool(self.lower[0] <= theta1 <= self.upper[0] and self.lower[1] <= theta2 <= self.upper[1])


@dataclass(frozen=True, slots=True)
class ServoStats:
    """Counters of a :class:`ServoPair` (a snapshot).

    ``retries`` counts repeated transactions; every failed attempt is one of
    ``timeouts`` (no status packet) or ``crc_errors`` (corrupt: CRC mismatch or
    truncated) or ``other_errors``.  ``refused`` counts goals rejected by the
    software limits, ``capped`` velocity goals reduced to the speed cap.
    ``late_answers`` counts status packets that came after their attempt had timed
    out and were taken as the answer of the same transaction's retry (a slow answer,
    not a lost one); ``stale`` counts status packets that answered an older
    transaction and were discarded.
    """

    reads: int
    writes: int
    retries: int
    crc_errors: int
    timeouts: int
    other_errors: int
    refused: int
    capped: int
    late_answers: int = 0
    stale: int = 0


class ServoPair:
    """Servo 1 and servo 2 of the mechanism (see the module docstring for the interface)."""

    def __init__(
        self,
        port: str | Any,
        ids: tuple[int, int] = (1, 2),
        baudrate: int = 1_000_000,
        limits: ServoLimits | None = None,
        latency_timer_ms: float | None = None,
        timeout_margin_ms: float = 2.0,
        max_retries: int = 5,
        answer_budget_ms: float | None = None,
        position_p_gain: int | None = None,
    ) -> None:
        if len(ids) != 2 or ids[0] == ids[1]:
            raise ValueError(f"ServoPair needs two distinct ids, got {ids}")
        if max_retries < 0:
            raise ValueError(f"max_retries={max_retries} is negative")
        if (latency_timer_ms is not None and latency_timer_ms < 0) or timeout_margin_ms <= 0:
            raise ValueError(f"latency_timer_ms={latency_timer_ms}, timeout_margin_ms={timeout_margin_ms} must be >= 0 and > 0")
        # A path, or an already built dynamixel_sdk.PortHandler (e.g. a custom transport).
        self._given_port = None if isinstance(port, str) else port
        self.port_name = port if isinstance(port, str) else str(getattr(port, "port_name", port))
        self.ids = (int(ids[0]), int(ids[1]))
        self.baudrate = baudrate
        self.limits = limits if limits is not None else ServoLimits.from_workspace()
        self.max_retries = max_retries
        # A transaction fails after max_retries + 1 attempts AND answer_budget_ms.  By
        # default a virtual bus on a pty (spm sim up; its answers are late under CPU load,
        # never lost on the wire) gets PTY_ANSWER_BUDGET_MS; a real adapter (and explicit
        # latency settings) only the attempts, so a real fault stops motion at once.
        if answer_budget_ms is None:
            virtual = isinstance(port, str) and latency_timer_ms is None and is_pseudo_terminal(port)
            answer_budget_ms = PTY_ANSWER_BUDGET_MS if virtual else 0.0
        if not (answer_budget_ms >= 0 and math.isfinite(answer_budget_ms)):
            raise ValueError(f"answer_budget_ms={answer_budget_ms} must be finite and >= 0")
        self.answer_budget_ms = float(answer_budget_ms)
        self._attempts = max_retries + 1
        self._latency = _latency(self.port_name, latency_timer_ms)
        self._margin = timeout_margin_ms
        self._port: Any = None
        self._ph: Any = None
        self._mode: str | None = None
        self._enabled = False
        self._last_positions: np.ndarray | None = None
        self._stopping = False  # torque-off in progress: an alert bit must not recurse
        self._velocity_cap = 0.0
        self._n = dict(reads=0, writes=0, retries=0, crc_errors=0, timeouts=0, other_errors=0, refused=0, capped=0,
                       late_answers=0, stale=0)  # fmt: skip
        # sync-read tags whose answers may still come: tag -> (status packets owed, until when)
        self._owed: dict[int, tuple[int, float]] = {}
        # Position P Gain (e-Manual: RAM item 84, 0 ~ 16383, default 800): written by configure, the servos'
        # own values remembered there and put back on close (a RAM item also resets at power-up)
        if position_p_gain is not None and not (isinstance(position_p_gain, int) and 0 <= position_p_gain <= P.GAIN_MAX):
            raise ValueError(f"position_p_gain={position_p_gain} is outside 0..{P.GAIN_MAX}")
        self.position_p_gain = position_p_gain
        self._own_p_gain: dict[int, int] = {}

    # -- lifecycle ----------------------------------------------------------
    def open(self) -> ServoPair:
        sdk = _sdk()
        port = self._given_port if self._given_port is not None else _make_port(self.port_name, self._latency, self._margin)
        try:
            ok = port.openPort() and port.setBaudRate(self.baudrate)
        except Exception as exc:  # pyserial raises SerialException / OSError
            raise ServoCommError(f"cannot open serial port {self.port_name}: {exc}") from exc
        if not ok:
            raise ServoCommError(f"cannot open serial port {self.port_name} at {self.baudrate} baud")
        self._port, self._ph = port, _make_packet_handler(self._count_stale)
        if hasattr(port, "flushed"):
            port.flushed = self._discard_flushed
        try:
            for dxl_id in self.ids:
                model = self._retry(f"ping id {dxl_id}", lambda i=dxl_id: self._ph.ping(self._port, i))
                if model != P.XM430_MODEL_NUMBER:
                    raise ServoError(f"id {dxl_id} on {self.port_name} is model {model}, expected XM430-W350 ({P.XM430_MODEL_NUMBER})")
            self._sync_pos = sdk.GroupSyncWrite(self._port, self._ph, P.ADDR_GOAL_POSITION, 4)
            self._sync_vel = sdk.GroupSyncWrite(self._port, self._ph, P.ADDR_GOAL_VELOCITY, 4)
            # Profile Velocity (112) and Goal Position (116) are adjacent: one packet sets both.
            self._sync_profile_pos = sdk.GroupSyncWrite(self._port, self._ph, P.ADDR_PROFILE_VELOCITY, 8)
            for dxl_id in self.ids:
                self._sync_pos.addParam(dxl_id, [0, 0, 0, 0])
                self._sync_vel.addParam(dxl_id, [0, 0, 0, 0])
                self._sync_profile_pos.addParam(dxl_id, [0] * 8)
        except BaseException:
            port.closePort()
            self._port = None
            raise
        return self

    def close(self) -> None:
        """Disable torque (best effort, retried) and close the port; idempotent."""
        if self._port is None:
            return
        try:
            # A Ctrl-C in the middle of a transaction leaves the SDK's port marked busy.
            self._port.is_using = False
            if getattr(self._port, "disconnected", False):
                warnings.warn(f"could not turn the torque off: servo port {self.port_name} is disconnected", stacklevel=2)
            else:
                # the attempts only: a bus that stopped answering must not hold the exit for the answer budget
                self.answer_budget_ms = 0.0
                self._torque_all(0, raise_errors=False)
                self._restore_gains()
        finally:
            self._port.closePort()
            self._port = None
            self._enabled = False

    def __enter__(self) -> ServoPair:
        return self.open()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    # -- transactions -------------------------------------------------------
    def _require_open(self) -> None:
        if self._port is None:
            raise ServoCommError(f"servo port {self.port_name} is not open (use ServoPair as a context manager)")

    def _count_failure(self, result: int) -> None:
        sdk = _sdk()
        if result == sdk.COMM_RX_TIMEOUT:
            self._n["timeouts"] += 1
        elif result == sdk.COMM_RX_CORRUPT:
            self._n["crc_errors"] += 1
        else:
            self._n["other_errors"] += 1

    def _count_stale(self) -> None:
        self._n["stale"] += 1

    def _paid(self, tag: int) -> None:
        """One status owed for sync-read ``tag`` has come (and is discarded)."""
        self._n["stale"] += 1
        if tag in self._owed:
            n, until = self._owed[tag]
            if n <= 1:
                del self._owed[tag]
            else:
                self._owed[tag] = (n - 1, until)

    def _discard_flushed(self, data: bytes) -> None:
        """Status packets the port flushes before a transaction: count the sync-read answers among them."""
        i = data.find(b"\xff\xff\xfd\x00")
        while 0 <= i and i + 8 <= len(data):
            length = data[i + 5] | data[i + 6] << 8
            if data[i + 7] == 0x55 and data[i + 4] in self.ids:
                self._paid(length - 4 - 8)
            i = data.find(b"\xff\xff\xfd\x00", i + 7 + length)

    def _exhausted(self, attempts: int, t_start: float) -> bool:
        """The retry budget: ``max_retries + 1`` attempts and ``answer_budget_ms`` both spent."""
        return attempts >= self._attempts and (time.monotonic() - t_start) * 1e3 >= self.answer_budget_ms

    def _settle(self) -> None:
        """After a transaction with failed attempts: discard answers still arriving for them.

        Waits until the line has been quiet for one packet timeout (bounded by the answer
        budget), so the next transaction starts on a clean line.
        """
        port = self._port
        quiet_ms = 2.0 * self._latency + self._margin
        t_end = time.monotonic() + max(self.answer_budget_ms, quiet_ms) / 1e3
        while time.monotonic() < t_end:
            port.setPacketTimeoutMillis(quiet_ms)
            if not port.readPort(4096):
                return
            self._n["stale"] += 1

    def _retry(self, what: str, call: Callable[[], tuple]) -> Any:
        """Run an SDK call returning ``(..., result, error)`` until it succeeds or the budget runs out."""
        sdk = _sdk()
        result = sdk.COMM_TX_FAIL
        t_start = time.monotonic()
        attempt = 0
        try:
            while True:
                if attempt:
                    self._n["retries"] += 1
                out = call()  # SDK calls return (result, error) or (value, result, error)
                value, result, error = out if len(out) == 3 else (None, *out)
                if result == sdk.COMM_SUCCESS:
                    self._check_error(what, error)
                    return value
                self._count_failure(result)
                attempt += 1
                if self._exhausted(attempt, t_start):
                    break
        finally:
            if attempt and self._port is not None:
                self._settle()
        raise ServoCommError(
            f"{what} on {self.port_name} failed after {attempt} attempts in {(time.monotonic() - t_start) * 1e3:.0f} ms: "
            f"{self._ph.getTxRxResult(result)}"
        )

    def _check_error(self, what: str, error: int, dxl_id: int | None = None) -> None:
        if error & P.ERR_ALERT and not self._stopping:
            self._hardware_stop()
        number = error & ~P.ERR_ALERT
        if number:
            raise ServoError(f"{what}: servo answered '{P.ERROR_NAMES.get(number, number)}' (error {number})")

    def _hardware_stop(self) -> None:
        """Alert bit seen: read Hardware Error Status of both, disable torque, raise."""
        sdk = _sdk()
        status = {}
        self._stopping = True
        try:
            for dxl_id in self.ids:
                for _ in range(self.max_retries + 1):
                    value, result, _ = self._ph.read1ByteTxRx(self._port, dxl_id, P.ADDR_HARDWARE_ERROR_STATUS)
                    if result == sdk.COMM_SUCCESS:
                        if value:
                            status[dxl_id] = value
                        break
                    self._count_failure(result)
            self._torque_all(0, raise_errors=False)
        finally:
            self._stopping = False
        detail = "; ".join(f"servo id {i}: {describe_hardware_error(v)} (0x{v:02X})" for i, v in status.items()) or "status unreadable"
        raise ServoHardwareError(f"hardware error, torque disabled: {detail}; reboot the servo to clear it", status)

    def _write_item(self, dxl_id: int, address: int, size: int, value: int, name: str) -> None:
        fn = {1: self._ph.write1ByteTxRx, 2: self._ph.write2ByteTxRx, 4: self._ph.write4ByteTxRx}[size]
        self._retry(f"write {name}={value} to id {dxl_id}", lambda: fn(self._port, dxl_id, address, value & ((1 << 8 * size) - 1)))

    def _write_eeprom_item(self, dxl_id: int, address: int, size: int, value: int, name: str) -> None:
        """Write an EEPROM item only if it differs (EEPROM wears; reads are free)."""
        fn = {1: self._ph.read1ByteTxRx, 2: self._ph.read2ByteTxRx, 4: self._ph.read4ByteTxRx}[size]
        current = self._retry(f"read {name} of id {dxl_id}", lambda: fn(self._port, dxl_id, address))
        if current != value & ((1 << 8 * size) - 1):
            self._write_item(dxl_id, address, size, value, name)

    def _torque_all(self, on: int, raise_errors: bool = True) -> None:
        was, self._stopping = self._stopping, self._stopping or not on
        try:
            for dxl_id in self.ids:
                try:
                    self._write_item(dxl_id, P.ADDR_TORQUE_ENABLE, 1, on, "Torque Enable")
                except ServoError as exc:
                    if raise_errors:
                        raise
                    warnings.warn(f"could not set torque {on} on servo id {dxl_id}: {exc}", stacklevel=2)
        finally:
            self._stopping = was
        self._enabled = bool(on)

    # -- public API ---------------------------------------------------------
    def configure(
        self,
        mode: str,
        profile_velocity: float = 0.0,
        profile_acceleration: float = 0.0,
        return_delay_us: int = 0,
    ) -> None:
        """Set the operating mode and motion profile (torque goes off for the EEPROM part).

        ``profile_velocity`` (rad/s, position mode) is capped at the limits'
        ``max_velocity``, which 0 also selects; ``profile_acceleration`` (rad/s^2)
        of 0 means no acceleration limit.  Return Delay Time is set to
        ``return_delay_us`` (0 by default instead of the factory 500 us).
        """
        self._require_open()
        if mode not in MODES:
            raise ValueError(f"mode {mode!r} is not one of {sorted(MODES)}")
        if profile_velocity < 0 or profile_acceleration < 0:
            raise ValueError(f"profile_velocity={profile_velocity}, profile_acceleration={profile_acceleration} must be >= 0")
        if not 0 <= return_delay_us <= 508:
            raise ValueError(f"return_delay_us={return_delay_us} is outside 0..508")
        pv = min(profile_velocity, self.limits.max_velocity) if profile_velocity > 0 else self.limits.max_velocity
        pv_units = max(1, int(round(pv / P.RAD_S_PER_VELOCITY_UNIT)))
        pa_units = int(round(profile_acceleration / P.RAD_S2_PER_ACCEL_UNIT)) if profile_acceleration > 0 else 0
        if pa_units > 32767:
            raise ValueError(f"profile_acceleration={profile_acceleration} rad/s^2 exceeds the servo's 32767 units")
        self._torque_all(0)
        lo = [P.rad_to_ticks(v) for v in self.limits.lower]
        hi = [P.rad_to_ticks(v) for v in self.limits.upper]
        for k, dxl_id in enumerate(self.ids):
            self._write_eeprom_item(dxl_id, P.ADDR_OPERATING_MODE, 1, MODES[mode], "Operating Mode")
            self._write_eeprom_item(dxl_id, P.ADDR_RETURN_DELAY_TIME, 1, return_delay_us // 2, "Return Delay Time")
            # The servo's own position limits repeat the software ones (position mode enforces them).
            self._write_eeprom_item(dxl_id, P.ADDR_MIN_POSITION_LIMIT, 4, max(0, lo[k]), "Min Position Limit")
            self._write_eeprom_item(dxl_id, P.ADDR_MAX_POSITION_LIMIT, 4, min(4095, hi[k]), "Max Position Limit")
            self._write_item(dxl_id, P.ADDR_PROFILE_ACCELERATION, 4, pa_units, "Profile Acceleration")
            # In velocity mode Profile Velocity is unused by the servo; the cap is applied here.
            self._write_item(dxl_id, P.ADDR_PROFILE_VELOCITY, 4, pv_units if mode == "position" else 0, "Profile Velocity")
            if self.position_p_gain is not None:
                if dxl_id not in self._own_p_gain:
                    self._own_p_gain[dxl_id] = self._retry(f"read Position P Gain of id {dxl_id}",
                                                           lambda i=dxl_id: self._ph.read2ByteTxRx(self._port, i, P.ADDR_POSITION_P_GAIN))  # fmt: skip
                self._write_item(dxl_id, P.ADDR_POSITION_P_GAIN, 2, self.position_p_gain, "Position P Gain")
        self._velocity_cap = min(self.limits.max_velocity, self._read_velocity_limit())
        self._mode = mode

    def _restore_gains(self) -> None:
        """Put back the Position P Gain each servo had before :meth:`configure` changed it (best effort)."""
        for dxl_id, gain in list(self._own_p_gain.items()):
            try:
                self._write_item(dxl_id, P.ADDR_POSITION_P_GAIN, 2, gain, "Position P Gain")
                del self._own_p_gain[dxl_id]
            except ServoError as exc:
                warnings.warn(f"could not restore Position P Gain {gain} on servo id {dxl_id}: {exc}", stacklevel=2)

    def _read_velocity_limit(self) -> float:
        caps = []
        for dxl_id in self.ids:
            units = self._retry(
                f"read Velocity Limit of id {dxl_id}",
                lambda i=dxl_id: self._ph.read4ByteTxRx(self._port, i, P.ADDR_VELOCITY_LIMIT),
            )
            caps.append(units * P.RAD_S_PER_VELOCITY_UNIT)
        return min(caps)

    def enable(self) -> None:
        """Torque on for both servos (after :meth:`configure`)."""
        self._require_open()
        if self._mode is None:
            raise ServoError("configure() the servos before enable()")
        self._torque_all(1)

    def disable(self) -> None:
        """Torque off for both servos."""
        self._require_open()
        self._torque_all(0)

    def _sync_write(self, group: Any, values: tuple[int, int] | tuple[tuple[int, ...], ...], what: str) -> None:
        sdk = _sdk()
        for dxl_id, v in zip(self.ids, values):
            words = v if isinstance(v, tuple) else (v,)
            data = []
            for w in words:  # each a 4-byte item, little-endian
                w &= 0xFFFFFFFF
                data += [w & 0xFF, (w >> 8) & 0xFF, (w >> 16) & 0xFF, (w >> 24) & 0xFF]
            group.changeParam(dxl_id, data)
        result = group.txPacket()
        self._n["writes"] += 1
        if result != sdk.COMM_SUCCESS:
            self._count_failure(result)
            raise ServoCommError(f"sync-write of {what} on {self.port_name} failed: {self._ph.getTxRxResult(result)}")

    def write_positions(self, theta1: float, theta2: float) -> None:
        """Goal positions (rad), one sync-write; :class:`LimitError` if outside the limits."""
        self._require_open()
        if self._mode != "position":
            raise ServoError(f"write_positions needs position mode (configured: {self._mode})")
        t1, t2 = float(theta1), float(theta2)
        if not (math.isfinite(t1) and math.isfinite(t2)) or not self.limits.contains(t1, t2):
            self._n["refused"] += 1
            lim = self.limits
            raise LimitError(
                f"goal ({t1:.4f}, {t2:.4f}) rad is outside the limits "
                f"[{lim.lower[0]:.4f}, {lim.upper[0]:.4f}] x [{lim.lower[1]:.4f}, {lim.upper[1]:.4f}] rad"
            )
        self._sync_write(self._sync_pos, (P.rad_to_ticks(t1), P.rad_to_ticks(t2)), "Goal Position")

    def write_profile_positions(self, theta1: float, theta2: float, w1: float, w2: float) -> None:
        """Goal positions (rad) to be approached at speeds ``w1``, ``w2`` (rad/s): one sync-write.

        Profile Velocity and Goal Position are written together, so each servo moves
        towards its goal at its own speed and keeps moving between writes (a goal
        placed ahead along a path and the speed that reaches it in time make the
        servo follow the path smoothly instead of jumping to each goal and waiting).
        Speeds are capped at the limits' ``max_velocity`` and the servo's Velocity
        Limit, and floored at one unit (0.229 rpm: Profile Velocity 0 would mean
        "as fast as allowed").  :class:`LimitError` for a goal outside the limits.
        """
        self._require_open()
        if self._mode != "position":
            raise ServoError(f"write_profile_positions needs position mode (configured: {self._mode})")
        t1, t2, v1, v2 = float(theta1), float(theta2), float(w1), float(w2)
        if not all(math.isfinite(v) for v in (t1, t2, v1, v2)) or not self.limits.contains(t1, t2):
            self._n["refused"] += 1
            lim = self.limits
            raise LimitError(
                f"goal ({t1:.4f}, {t2:.4f}) rad at ({v1:.4f}, {v2:.4f}) rad/s is outside the limits "
                f"[{lim.lower[0]:.4f}, {lim.upper[0]:.4f}] x [{lim.lower[1]:.4f}, {lim.upper[1]:.4f}] rad"
            )
        cap = self._velocity_cap
        units = []
        for v in (abs(v1), abs(v2)):
            if v > cap:
                v = cap
                self._n["capped"] += 1
            units.append(max(1, int(round(v / P.RAD_S_PER_VELOCITY_UNIT))))
        self._sync_write(self._sync_profile_pos, ((units[0], P.rad_to_ticks(t1)), (units[1], P.rad_to_ticks(t2))),
                         "Profile Velocity and Goal Position")

    def write_velocities(self, w1: float, w2: float) -> None:
        """Goal velocities (rad/s), one sync-write.

        Each speed is capped at the limits' ``max_velocity`` (and the servo's
        Velocity Limit); a servo at or beyond an angle limit (as of the last
        :meth:`read_state`) gets 0 for a velocity that points further out.
        """
        self._require_open()
        if self._mode != "velocity":
            raise ServoError(f"write_velocities needs velocity mode (configured: {self._mode})")
        w = [float(w1), float(w2)]
        if not all(math.isfinite(v) for v in w):
            self._n["refused"] += 1
            raise LimitError(f"goal velocities ({w1}, {w2}) rad/s are not finite")
        cap = self._velocity_cap
        for k in range(2):
            if abs(w[k]) > cap:
                w[k] = math.copysign(cap, w[k])
                self._n["capped"] += 1
            if self._last_positions is not None:
                q = self._last_positions[k]
                if (q >= self.limits.upper[k] and w[k] > 0) or (q <= self.limits.lower[k] and w[k] < 0):
                    w[k] = 0.0
                    self._n["capped"] += 1
        units = tuple(int(math.trunc(v / P.RAD_S_PER_VELOCITY_UNIT)) for v in w)  # trunc: never above the cap
        self._sync_write(self._sync_vel, units, "Goal Velocity")  # type: ignore[arg-type]

    def _free_tag(self, now: float, mine: dict[int, int]) -> int:
        """A sync-read tag for the next attempt.

        One with no answers owed by older reads and unused by this one if there is any;
        else one this read used already (its answers are this read's, whichever attempt
        they answer); else the one owed longest.
        """
        owed = self._owed
        for tag in [t for t, (_, until) in owed.items() if until < now]:
            del owed[tag]  # so late it was lost, or flushed before it was read
        for tag in range(_TAGS):
            if tag not in owed and tag not in mine:
                return tag
        for tag in range(_TAGS):
            if tag not in owed:
                return tag
        # Every tag is owed answers: they come before any new one, so read them off first
        # (for at most one attempt's timeout: what has not come by then was lost).
        sdk = _sdk()
        port = self._port
        port.setPacketTimeoutMillis(2.0 * self._latency + self._margin)
        while len(owed) == _TAGS:
            rx, result = self._ph.rxPacket(port, False)
            if result != sdk.COMM_SUCCESS:
                owed.clear()
                break
            self._paid((rx[5] | rx[6] << 8) - 4 - 8)
        port.is_using = False
        return next(t for t in range(_TAGS) if t not in owed)

    def _sync_read_attempt(self, tag: int, pending: dict[int, int], got: dict[int, tuple[list[int], int]]) -> int:
        """Send one sync-read of ``8 + tag`` bytes and collect status packets until every id has one.

        ``pending`` counts, per tag this read has used, the status packets still to come.
        A status with one of those tags is an answer (a late one for an earlier attempt
        is as good: it was read after this read began); any other answers an older read
        and is discarded.
        """
        sdk = _sdk()
        ph, port = self._ph, self._port
        pending[tag] = pending.get(tag, 0) + len(self.ids)
        param = list(self.ids)
        result = ph.syncReadTx(port, P.ADDR_PRESENT_VELOCITY, 8 + tag, param, len(param), False)
        if result != sdk.COMM_SUCCESS:
            return result
        while len(got) < len(self.ids):
            rx, result = ph.rxPacket(port, False)
            if result != sdk.COMM_SUCCESS:
                return result
            port.is_using = True  # rxPacket releases the port after each packet
            dxl_id, t = rx[4], (rx[5] | rx[6] << 8) - 4 - 8
            if dxl_id in self.ids and t == -8 and rx[8] & ~P.ERR_ALERT and dxl_id not in got:
                got[dxl_id] = ([], rx[8])  # an error status, no data: read_state raises it
                pending[tag] = max(0, pending[tag] - 1)
                continue
            if dxl_id in self.ids and t in pending:
                pending[t] = max(0, pending[t] - 1)
                if dxl_id not in got:
                    got[dxl_id] = (rx[9 : 9 + 8], rx[8])
                    if t != tag:
                        self._n["late_answers"] += 1
                continue
            self._paid(t)
        port.is_using = False
        return result

    def read_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Present positions (rad) and velocities (rad/s) of both servos: one sync-read (retried).

        A retry asks for a different number of bytes (8 to 11; the first 8 are the state),
        so a late status for an earlier sync-read is told from this one's by its length,
        and one for an earlier attempt of this same read is taken (it is slow, not lost).
        """
        self._require_open()
        sdk = _sdk()
        result = sdk.COMM_TX_FAIL
        t_start = time.monotonic()
        pending: dict[int, int] = {}
        got: dict[int, tuple[list[int], int]] = {}
        attempt = 0
        try:
            while True:
                if attempt:
                    self._n["retries"] += 1
                result = self._sync_read_attempt(self._free_tag(time.monotonic(), pending), pending, got)
                if result == sdk.COMM_SUCCESS:
                    break
                self._port.is_using = False
                self._count_failure(result)
                attempt += 1
                if self._exhausted(attempt, t_start):
                    raise ServoCommError(
                        f"sync-read of present state on {self.port_name} failed after {attempt} attempts in "
                        f"{(time.monotonic() - t_start) * 1e3:.0f} ms: {self._ph.getTxRxResult(result)}"
                    )
        finally:
            # The answers still to come are owed: the next reads will not take them.
            until = time.monotonic() + max(self.answer_budget_ms, 1000.0) / 1e3
            for tag, n in pending.items():
                if n:
                    self._owed[tag] = (self._owed.get(tag, (0, 0.0))[0] + n, until)
        self._n["reads"] += 1
        for dxl_id in self.ids:
            self._check_error(f"sync-read from id {dxl_id}", got[dxl_id][1], dxl_id)
        pos = np.empty(2)
        vel = np.empty(2)
        for k, dxl_id in enumerate(self.ids):
            d = got[dxl_id][0]
            vel[k] = P.signed32(d[0] | d[1] << 8 | d[2] << 16 | d[3] << 24) * P.RAD_S_PER_VELOCITY_UNIT
            pos[k] = P.ticks_to_rad(P.signed32(d[4] | d[5] << 8 | d[6] << 16 | d[7] << 24))
        self._last_positions = pos
        return pos, vel

    def reboot(self) -> None:
        """Reboot both servos (clears a latched hardware error; torque comes back off)."""
        self._require_open()
        self._stopping = True  # the reboot's own status still carries the alert bit
        try:
            for dxl_id in self.ids:
                self._retry(f"reboot id {dxl_id}", lambda i=dxl_id: self._ph.reboot(self._port, i))
        finally:
            self._stopping = False
        self._enabled = False

    @property
    def stats(self) -> ServoStats:
        return ServoStats(**self._n)


def scan(port: str, baudrate: int = 1_000_000, latency_timer_ms: float | None = None) -> dict[int, tuple[int, int]]:
    """Broadcast-ping the bus: ``{id: (model_number, firmware_version)}``.

    Raises :class:`ServoCommError` if the port cannot be opened.
    """
    sdk = _sdk()
    ph = _make_port(port, _latency(port, latency_timer_ms), 2.0)
    try:
        ok = ph.openPort() and ph.setBaudRate(baudrate)
    except Exception as exc:
        raise ServoCommError(f"cannot open serial port {port}: {exc}") from exc
    if not ok:
        raise ServoCommError(f"cannot open serial port {port} at {baudrate} baud")
    try:
        found, result = sdk.PacketHandler(2.0).broadcastPing(ph)
        if result not in (sdk.COMM_SUCCESS, sdk.COMM_RX_TIMEOUT):
            raise ServoCommError(f"broadcast ping on {port} failed: {sdk.PacketHandler(2.0).getTxRxResult(result)}")
        return {int(i): (int(v[0]), int(v[1])) for i, v in sorted(found.items())}
    finally:
        ph.closePort()
