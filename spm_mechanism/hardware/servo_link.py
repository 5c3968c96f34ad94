"""The serial link under :class:`spm_mechanism.hardware.servo.ServoPair`: port, timeouts, packet matching.

The official ``dynamixel_sdk`` ``PortHandler`` and ``Protocol2PacketHandler``, subclassed
where a fast loop on a loaded machine needs it: a packet timeout from this adapter's latency
timer (:func:`read_latency_timer`), a ``select()`` instead of the SDK's busy poll, a port
whose other end is gone failing at once, and status packets matched to their instruction by
length (:func:`_status_length`), since Protocol 2.0 gives them no sequence number.
"""

from __future__ import annotations

import os
import select
import stat as statmod
from collections.abc import Callable
from typing import Any

from spm_mechanism.hardware import protocol as P
from spm_mechanism.hardware.servo_errors import ServoCommError


def _sdk() -> Any:
    import dynamixel_sdk as sdk

    return sdk


def read_latency_timer(port: str, sysfs: str = "/sys/bus/usb-serial/devices") -> float | None:
    """The USB-serial latency timer (ms) of ``port`` from sysfs, or ``None`` if it has none.

    >>> read_latency_timer("/dev/no-such-port") is None
    True
    """
    name = os.path.basename(os.path.realpath(port))
    from spm_mechanism.files import read_text

    try:
        return float(read_text(os.path.join(sysfs, name, "latency_timer"), encoding="ascii").strip())
    except (OSError, ValueError):
        return None


def _latency(port: str, latency_timer_ms: float | None) -> float:
    if latency_timer_ms is not None:
        return latency_timer_ms
    found = read_latency_timer(port)
    return 16.0 if found is None else found


def _make_port(name: str, latency_timer_ms: float, timeout_margin_ms: float) -> Any:
    sdk = _sdk()

    class _Port(sdk.PortHandler):
        """PortHandler whose packet timeout uses this adapter's latency timer, not the SDK's global 16 ms.

        A port whose other end is gone raises
        :class:`~spm_mechanism.hardware.servo_errors.ServoCommError` (and stays failed).
        """

        disconnected = False
        flushed: Callable[[bytes], None] | None = None

        def setPacketTimeout(self, packet_length: int) -> None:  # noqa: N802 (SDK name)
            self.packet_start_time = self.getCurrentTime()
            self.packet_timeout = self.tx_time_per_byte * packet_length + 2.0 * latency_timer_ms + timeout_margin_ms

        def readPort(self, length: int) -> bytes:  # noqa: N802 (SDK name)
            # The SDK polls readPort in a tight loop; when nothing is there, block in
            # select() (up to the packet timeout) instead.  That saves a CPU core and,
            # in one process with a simulator thread, releases the GIL so the
            # simulator can answer at once instead of after the 5 ms switch interval.
            try:
                data = self.ser.read(length)
            except _port_errors() as exc:  # the peer closed: an unplugged adapter, a stopped emulator
                raise self._gone(exc) from exc
            if not data:
                remaining_ms = self.packet_timeout - self.getTimeSinceStart()
                if remaining_ms > 0:
                    try:
                        select.select([self.ser.fileno()], [], [], min(remaining_ms, 50.0) / 1000.0)
                    except (OSError, ValueError, AttributeError):
                        return data
                    try:
                        data = self.ser.read(length)
                    except _port_errors() as exc:
                        raise self._gone(exc) from exc
            return data

        def _gone(self, exc: BaseException) -> Exception:
            self.disconnected, self.is_using = True, False
            return ServoCommError(f"servo port {name} disconnected: {exc}")

        def writePort(self, packet: list[int]) -> int:  # noqa: N802 (SDK name)
            try:
                return super().writePort(packet)
            except _port_errors() as exc:
                raise self._gone(exc) from exc

        def clearPort(self) -> None:  # noqa: N802 (SDK name)
            if self.disconnected:  # every transaction starts here: fail at once, no retries
                raise ServoCommError(f"servo port {name} is disconnected")
            try:
                if self.flushed is not None and self.ser.in_waiting:
                    self.flushed(self.ser.read(self.ser.in_waiting))  # late answers: let the driver count them
                super().clearPort()
            except _port_errors() as exc:
                raise self._gone(exc) from exc

    return _Port(name)


def _port_errors() -> tuple[type[BaseException], ...]:
    """What a serial port raises when the other end is gone (pyserial, termios, the OS)."""
    import termios

    import serial

    return (OSError, serial.SerialException, termios.error)


def is_pseudo_terminal(port: str) -> bool:
    """Whether ``port`` is a pty slave (``/dev/pts/N``: a program on this machine, e.g. ``spm sim up``).

    >>> is_pseudo_terminal("/dev/null")
    False
    """
    try:
        st = os.stat(port)
    except OSError:
        return False
    return statmod.S_ISCHR(st.st_mode) and 136 <= os.major(st.st_rdev) <= 143  # Unix98 pty slaves


#: Least total time (ms) a transaction on a pseudo-terminal keeps retrying before it fails.
#: The peer of a pty is a program on this machine (``spm sim up``): its answers come late
#: when the machine is loaded (it may not be scheduled for tens of ms) but a pty never loses
#: a byte, so a missing answer there is CPU load before it is a fault.
PTY_ANSWER_BUDGET_MS = 1000.0
#: Extra bytes a retried sync-read may ask for (0..3), so each attempt's answer has its own length.
_TAGS = 4


def _status_length(txpacket: list[int]) -> int | None:
    """The LENGTH field of the status packet that answers ``txpacket`` (None: no status expected)."""
    inst = txpacket[7]
    if inst == P.INST_READ:
        return (txpacket[10] | txpacket[11] << 8) + 4
    if inst == P.INST_PING:
        return 7
    if inst in (P.INST_WRITE, P.INST_REG_WRITE, P.INST_REBOOT, P.INST_FACTORY_RESET, P.INST_ACTION):
        return 4
    return None


def _make_packet_handler(stale: Callable[[], None]) -> Any:
    sdk = _sdk()

    class _Handler(sdk.Protocol2PacketHandler):
        """Protocol 2.0 handler that matches a status packet to its instruction by length, not by id alone.

        Status packets carry no sequence number: a late answer to an earlier transaction
        with the same id (say a PING's, or a 1-byte READ's) would otherwise be taken as the
        answer to this one.  A status of the wrong length is counted (``stale``) and skipped.
        """

        def txRxPacket(self, port: Any, txpacket: list[int]) -> tuple[Any, int, int]:  # noqa: N802 (SDK name)
            want = _status_length(txpacket)
            if want is None or txpacket[4] == sdk.BROADCAST_ID:
                return super().txRxPacket(port, txpacket)
            result = self.txPacket(port, txpacket)
            if result != sdk.COMM_SUCCESS:
                return None, result, 0
            port.setPacketTimeout(want + 7)
            while True:
                rxpacket, result = self.rxPacket(port, False)
                if result != sdk.COMM_SUCCESS:
                    return rxpacket, result, 0
                n = rxpacket[5] | rxpacket[6] << 8
                # the expected length, or an error status (which carries no data)
                if rxpacket[4] == txpacket[4] and (n == want or (n == 4 and rxpacket[8] & ~P.ERR_ALERT)):
                    return rxpacket, result, rxpacket[8]
                stale()
                port.is_using = True  # rxPacket released the port; this transaction goes on

    return _Handler()
