"""Dynamixel Protocol 2.0 packets and the XM430-W350 control table.

This module is the wire format only (no I/O): CRC-16 (polynomial 0x8005, the
CRC-16/BUYPASS variant: initial value 0, no reflection, no final xor), byte
stuffing, instruction and status packet encoding, a one-shot decoder and an
incremental stream parser.  The servo driver (:mod:`spm_mechanism.hardware.servo`) talks
through the official ``dynamixel_sdk``; the virtual bus (:mod:`spm_mechanism.sim`)
uses this module to answer it, so the two sides are independent implementations
of the same specification.

Packet layout (ROBOTIS e-Manual, "Protocol 2.0")::

    FF FF FD 00 | ID | LEN_L LEN_H | INST | [ERR] PARAMS... | CRC_L CRC_H

``LEN`` counts the bytes after itself (instruction, error, parameters, CRC),
after stuffing.  Stuffing: wherever ``FF FF FD`` occurs from the instruction byte
to the last parameter, an extra ``FD`` is inserted; the CRC covers the stuffed
packet from the first header byte.

>>> encode_instruction(1, INST_PING).hex(" ").upper()
'FF FF FD 00 01 03 00 01 19 4E'
>>> p = decode_packet(encode_status(1, 0, (1020).to_bytes(2, "little") + bytes([52])))
>>> p.id, p.is_status, int.from_bytes(p.params[:2], "little")
(1, True, 1020)

Angles: position tick 2048 is 0 rad, 4096 ticks per turn (0.088 deg per tick);
velocity unit 0.229 rpm; profile acceleration unit 214.577 rev/min^2.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
MAX_ID = 0xFC

# Instructions.
INST_PING = 0x01
INST_READ = 0x02
INST_WRITE = 0x03
INST_REG_WRITE = 0x04
INST_ACTION = 0x05
INST_FACTORY_RESET = 0x06
INST_REBOOT = 0x08
INST_CLEAR = 0x10
INST_STATUS = 0x55
INST_SYNC_READ = 0x82
INST_SYNC_WRITE = 0x83
INST_FAST_SYNC_READ = 0x8A
INST_BULK_READ = 0x92
INST_BULK_WRITE = 0x93

# Status packet error field: bit 7 is the alert bit, bits 0-6 an error number.
ERR_ALERT = 0x80
ERR_RESULT_FAIL = 1
ERR_INSTRUCTION = 2
ERR_CRC = 3
ERR_DATA_RANGE = 4
ERR_DATA_LENGTH = 5
ERR_DATA_LIMIT = 6
ERR_ACCESS = 7

ERROR_NAMES = {
    0: "none",
    ERR_RESULT_FAIL: "result fail",
    ERR_INSTRUCTION: "instruction error",
    ERR_CRC: "CRC error",
    ERR_DATA_RANGE: "data range error",
    ERR_DATA_LENGTH: "data length error",
    ERR_DATA_LIMIT: "data limit error",
    ERR_ACCESS: "access error",
}

# Hardware Error Status (address 70) bits.
HW_INPUT_VOLTAGE = 0x01
HW_OVERHEATING = 0x04
HW_MOTOR_ENCODER = 0x08
HW_ELECTRICAL_SHOCK = 0x10
HW_OVERLOAD = 0x20

HW_ERROR_NAMES = {
    HW_INPUT_VOLTAGE: "input voltage",
    HW_OVERHEATING: "overheating",
    HW_MOTOR_ENCODER: "motor encoder",
    HW_ELECTRICAL_SHOCK: "electrical shock",
    HW_OVERLOAD: "overload",
}

# XM430-W350 (model number 1020) control table, the items this project uses.
XM430_MODEL_NUMBER = 1020
ADDR_MODEL_NUMBER = 0
ADDR_FIRMWARE_VERSION = 6
ADDR_ID = 7
ADDR_BAUD_RATE = 8
ADDR_RETURN_DELAY_TIME = 9
ADDR_DRIVE_MODE = 10
ADDR_OPERATING_MODE = 11
ADDR_VELOCITY_LIMIT = 44
ADDR_MAX_POSITION_LIMIT = 48
ADDR_MIN_POSITION_LIMIT = 52
ADDR_TORQUE_ENABLE = 64
ADDR_LED = 65
ADDR_STATUS_RETURN_LEVEL = 68
ADDR_HARDWARE_ERROR_STATUS = 70
ADDR_POSITION_P_GAIN = 84
#: The position/velocity gains' range (e-Manual, Position PID Gain(80, 82, 84)).
GAIN_MAX = 16383
ADDR_GOAL_VELOCITY = 104
ADDR_PROFILE_ACCELERATION = 108
ADDR_PROFILE_VELOCITY = 112
ADDR_GOAL_POSITION = 116
ADDR_MOVING = 122
ADDR_PRESENT_VELOCITY = 128
ADDR_PRESENT_POSITION = 132
EEPROM_END = 64  # addresses below this are EEPROM: writable only with torque off

OPERATING_MODE_VELOCITY = 1
OPERATING_MODE_POSITION = 3

TICKS_PER_TURN = 4096
CENTER_TICK = 2048
RAD_PER_TICK = 2.0 * math.pi / TICKS_PER_TURN
RAD_S_PER_VELOCITY_UNIT = 0.229 * 2.0 * math.pi / 60.0
RAD_S2_PER_ACCEL_UNIT = 214.577 * 2.0 * math.pi / 3600.0
BAUD_RATE_CODES = {0: 9_600, 1: 57_600, 2: 115_200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000, 6: 4_000_000}


def ticks_to_rad(ticks: float) -> float:
    """Present/goal position ticks to radians (tick 2048 is 0 rad).

    >>> ticks_to_rad(2048 + 1024) == math.pi / 2
    True
    """
    return (ticks - CENTER_TICK) * RAD_PER_TICK


def rad_to_ticks(angle: float) -> int:
    """Radians to the nearest position tick (inverse of :func:`ticks_to_rad`)."""
    return int(round(angle / RAD_PER_TICK)) + CENTER_TICK


def signed32(value: int) -> int:
    """Interpret a 32-bit register value as signed (present values are two's complement).

    >>> signed32(0xFFFFFFFF)
    -1
    """
    value &= 0xFFFFFFFF
    return value - (1 << 32) if value & 0x80000000 else value


def _crc_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-16 with polynomial 0x8005, MSB first, initial value ``crc``.

    >>> hex(crc16(bytes.fromhex("FFFFFD0001030001")))
    '0x4e19'
    """
    table = _CRC_TABLE
    for b in data:
        crc = ((crc << 8) ^ table[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert ``FD`` after every ``FF FF FD`` in ``body`` (instruction through parameters).

    >>> stuff(bytes.fromhex("03 FF FF FD 01")).hex(" ")
    '03 ff ff fd fd 01'
    """
    if b"\xff\xff\xfd" not in body:
        return bytes(body)
    out = bytearray()
    i, n = 0, len(body)
    while i < n:
        out.append(body[i])
        if i >= 2 and body[i] == 0xFD and body[i - 1] == 0xFF and body[i - 2] == 0xFF:
            out.append(0xFD)
        i += 1
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Remove the ``FD`` that :func:`stuff` inserted; ``unstuff(stuff(b)) == b``.

    >>> unstuff(stuff(bytes.fromhex("FF FF FD FD"))) == bytes.fromhex("FF FF FD FD")
    True
    """
    if b"\xff\xff\xfd\xfd" not in body:
        return bytes(body)
    out = bytearray()
    i, n = 0, len(body)
    while i < n:
        out.append(body[i])
        if i >= 2 and body[i] == 0xFD and body[i - 1] == 0xFF and body[i - 2] == 0xFF and i + 1 < n and body[i + 1] == 0xFD:
            i += 1  # skip the stuffed byte
        i += 1
    return bytes(out)


def _frame(dxl_id: int, body: bytes) -> bytes:
    if not 0 <= dxl_id <= 0xFF:
        raise ValueError(f"packet id {dxl_id} is outside 0..255")
    body = stuff(body)
    length = len(body) + 2
    if length > 0xFFFF:
        raise ValueError(f"packet length {length} exceeds 65535")
    head = HEADER + bytes((dxl_id, length & 0xFF, length >> 8))
    packet = head + body
    crc = crc16(packet)
    return packet + bytes((crc & 0xFF, crc >> 8))


def encode_instruction(dxl_id: int, instruction: int, params: bytes = b"") -> bytes:
    """An instruction packet, stuffed and with its CRC."""
    return _frame(dxl_id, bytes((instruction,)) + bytes(params))


def encode_status(dxl_id: int, error: int, params: bytes = b"") -> bytes:
    """A status packet (instruction 0x55) with error byte ``error``."""
    return _frame(dxl_id, bytes((INST_STATUS, error & 0xFF)) + bytes(params))


@dataclass(frozen=True, slots=True)
class Packet:
    """A decoded (unstuffed, CRC-checked) packet.

    ``error`` is the status error byte for status packets and ``None`` for
    instructions; ``params`` excludes instruction, error and CRC.
    """

    id: int
    instruction: int
    params: bytes
    error: int | None = None
    size: int = 0  # bytes on the wire (stuffed, header and CRC included); 0 if unknown

    @property
    def is_status(self) -> bool:
        return self.instruction == INST_STATUS


class PacketError(ValueError):
    """A malformed packet: bad header, length or CRC."""


class CrcError(PacketError):
    """A packet whose CRC does not match; carries the id it claimed."""

    def __init__(self, dxl_id: int, instruction: int, expected: int, got: int) -> None:
        super().__init__(f"CRC mismatch on packet for id {dxl_id}: computed 0x{expected:04X}, received 0x{got:04X}")
        self.id = dxl_id
        self.instruction = instruction


def _parse_body(dxl_id: int, body: bytes, size: int) -> Packet:
    if not body:
        raise PacketError(f"packet for id {dxl_id} has no instruction byte")
    inst = body[0]
    if inst == INST_STATUS:
        if len(body) < 2:
            raise PacketError(f"status packet from id {dxl_id} has no error byte")
        return Packet(dxl_id, inst, bytes(body[2:]), body[1], size)
    return Packet(dxl_id, inst, bytes(body[1:]), None, size)


def decode_packet(data: bytes) -> Packet:
    """Decode exactly one packet (header at offset 0, nothing after it)."""
    data = bytes(data)
    if len(data) < 10 or data[:4] != HEADER:
        raise PacketError(f"not a Protocol 2.0 packet: {data[:8].hex(' ')}")
    length = data[5] | (data[6] << 8)
    if len(data) != 7 + length:
        raise PacketError(f"packet length field says {length} bytes, packet has {len(data) - 7}")
    expected, got = crc16(data[:-2]), data[-2] | (data[-1] << 8)
    if expected != got:
        raise CrcError(data[4], data[7], expected, got)
    return _parse_body(data[4], unstuff(data[7:-2]), len(data))


class StreamParser:
    """Incremental parser for a byte stream (the bus as a servo sees it).

    :meth:`feed` appends bytes and yields every complete packet as a
    :class:`Packet`, or a :class:`CrcError` instance (yielded, not raised) for a
    packet whose CRC fails; garbage before a header is skipped.

    >>> sp = StreamParser()
    >>> ping = encode_instruction(1, INST_PING)
    >>> [p.id for p in sp.feed(b"\\x00\\x13" + ping[:5])], [p.id for p in sp.feed(ping[5:])]
    ([], [1])
    """

    def __init__(self, max_length: int = 1024) -> None:
        self._buf = bytearray()
        self._max_length = max_length

    def feed(self, data: bytes) -> Iterator[Packet | CrcError]:
        buf = self._buf
        buf.extend(data)
        while True:
            start = buf.find(HEADER)
            if start < 0:
                # keep a possible partial header at the end
                keep = 3 if buf.endswith(b"\xff\xff\xfd") else 2 if buf.endswith(b"\xff\xff") else 1 if buf.endswith(b"\xff") else 0
                del buf[: len(buf) - keep]
                return
            if start:
                del buf[:start]
            if len(buf) < 7:
                return
            length = buf[5] | (buf[6] << 8)
            if length < 3 or length > self._max_length:
                del buf[:1]  # not a real header; resynchronise
                continue
            total = 7 + length
            if len(buf) < total:
                return
            raw = bytes(buf[:total])
            del buf[:total]
            expected, got = crc16(raw[:-2]), raw[-2] | (raw[-1] << 8)
            if expected != got:
                yield CrcError(raw[4], raw[7], expected, got)
                continue
            try:
                yield _parse_body(raw[4], unstuff(raw[7:-2]), total)
            except PacketError:
                continue


def u16(value: int) -> bytes:
    return struct.pack("<H", value & 0xFFFF)


def u32(value: int) -> bytes:
    return struct.pack("<I", value & 0xFFFFFFFF)
