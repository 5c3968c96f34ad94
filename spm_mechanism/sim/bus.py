"""A virtual Dynamixel bus: emulated XM430 servos behind a pseudo-terminal.

The bus owns a pty pair (``os.openpty``, raw mode); any serial client, the
official ``dynamixel_sdk`` ``PortHandler`` included, opens :attr:`VirtualServoBus.port`
and speaks Protocol 2.0 to it.  A background thread parses instruction packets
(:class:`spm_mechanism.hardware.protocol.StreamParser`) and answers PING, READ, WRITE,
REG_WRITE/ACTION, SYNC_READ, SYNC_WRITE, BULK_READ, BULK_WRITE, REBOOT and
FACTORY_RESET with status packets carrying the protocol's error numbers, honours
Status Return Level and Return Delay Time, refuses EEPROM writes while the torque
is on, and sets the alert bit while a hardware error is latched.

The servo motion models are advanced on the wall clock (``time.monotonic``) every
time the bus handles a packet or someone reads :meth:`VirtualServoBus.angles`, each
under the torque :attr:`VirtualServoBus.load` says the mechanism puts on its shaft
(``load(theta1, theta2) -> (N m, N m)`` for the first two servos, at the angles the step
starts from; ``None``: no load).

Usage::

    with VirtualServoBus(ids=(1, 2)) as bus:
        port = bus.port            # e.g. "/dev/pts/7", give it to PortHandler
        ...
        bus.angles()               # reported shaft angles (rad), what the plant sees
        bus.stats                  # BusStats snapshot: packets, injected faults
"""

from __future__ import annotations

import os
import random
import select
import threading
import time
import tty
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from spm_mechanism.hardware.protocol import (
    ADDR_BAUD_RATE,
    ADDR_GOAL_POSITION,
    ADDR_GOAL_VELOCITY,
    ADDR_MODEL_NUMBER,
    ADDR_RETURN_DELAY_TIME,
    ADDR_STATUS_RETURN_LEVEL,
    BAUD_RATE_CODES,
    BROADCAST_ID,
    ERR_ALERT,
    ERR_CRC,
    ERR_DATA_LENGTH,
    ERR_INSTRUCTION,
    HW_OVERLOAD,
    INST_ACTION,
    INST_BULK_READ,
    INST_BULK_WRITE,
    INST_FACTORY_RESET,
    INST_PING,
    INST_READ,
    INST_REBOOT,
    INST_REG_WRITE,
    INST_SYNC_READ,
    INST_SYNC_WRITE,
    INST_WRITE,
    CrcError,
    Packet,
    StreamParser,
    encode_status,
)
from spm_mechanism.sim.faults import Faults
from spm_mechanism.sim.servo_model import XM430

_READS = (INST_READ, INST_SYNC_READ, INST_BULK_READ)


@dataclass(frozen=True, slots=True)
class BusStats:
    """Counters of the virtual bus (a snapshot).

    ``faulted_instructions`` counts instruction packets for which at least one
    status packet was dropped or corrupted: each costs the client one failed
    transaction.  ``goal_position_range`` maps id -> (min, max) Goal Position
    ticks ever accepted, ``max_abs_goal_velocity`` id -> max |Goal Velocity| units.
    """

    instructions: int
    crc_errors_received: int
    status_sent: int
    dropped: int
    corrupted: int
    late: int
    faulted_instructions: int
    goal_position_range: dict[int, tuple[int, int]]
    max_abs_goal_velocity: dict[int, int]


@dataclass(slots=True)
class _Counters:
    instructions: int = 0
    crc_errors_received: int = 0
    status_sent: int = 0
    dropped: int = 0
    corrupted: int = 0
    late: int = 0
    faulted_instructions: int = 0
    first_servo_status: int = 0
    goal_position_range: dict[int, tuple[int, int]] = field(default_factory=dict)
    max_abs_goal_velocity: dict[int, int] = field(default_factory=dict)


class VirtualServoBus:
    """Emulated XM430-W350 servos on a pty.

    Parameters
    ----------
    ids : servo ids on the bus.
    faults : seeded fault injection (:class:`Faults`); ``None``: a perfect bus.
    initial_angles : shaft angles (rad) at power-on, one per id; default 0.
    clock : monotonic clock in seconds (the motion models run on it).
    wire_timing : if true, replies wait for the bytes' time on the wire at the
        servos' baud rate (10 bits a byte, half duplex: instruction, then each
        status in turn), as on a real bus; by default replies are immediate.
    load : the torque on the first two servos' shafts (N m) for their angles (rad), or None.
    """

    def __init__(
        self,
        ids: Iterable[int] = (1, 2),
        faults: Faults | None = None,
        initial_angles: Iterable[float] | None = None,
        clock: Callable[[], float] = time.monotonic,
        wire_timing: bool = False,
        load: Callable[[float, float], tuple[float, float]] | None = None,
    ) -> None:
        ids = tuple(int(i) for i in ids)
        if not ids or len(set(ids)) != len(ids) or not all(0 <= i <= 252 for i in ids):
            raise ValueError(f"servo ids {ids} must be distinct and within 0..252")
        angles = tuple(initial_angles) if initial_angles is not None else (0.0,) * len(ids)
        if len(angles) != len(ids):
            raise ValueError(f"{len(angles)} initial angles for {len(ids)} servos")
        self.servos = {i: XM430(i, a) for i, a in zip(ids, angles)}
        self._first = ids[0]
        self._lock = threading.Lock()
        self.faults = faults or Faults()
        self._clock = clock
        self._last = clock()
        self.wire_timing = wire_timing
        self.load = load
        self._wire_free = 0.0  # when the (half-duplex) wire is next free, on ``clock``
        self._parser = StreamParser()
        self._count = _Counters()
        self._master: int | None = None
        self._slave: int | None = None
        self._wake: tuple[int, int] | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.port: str | None = None

    @property
    def faults(self) -> Faults:
        """The fault injection in force; setting it (even while running) restarts its seeded sequence."""
        return self._faults

    @faults.setter
    def faults(self, faults: Faults) -> None:
        with self._lock:
            self._faults, self._rng = faults, random.Random(faults.seed)

    # -- lifecycle ------------------------------------------------------
    def start(self) -> str:
        """Open the pty and start answering; returns the device path."""
        if self._thread is not None:
            return self.port  # type: ignore[return-value]
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        self._wake = os.pipe()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"virtual-servo-bus {self.port}", daemon=True)
        self._thread.start()
        return self.port

    def stop(self) -> None:
        """Stop the thread and close the pty (idempotent)."""
        if self._thread is None:
            return
        self._stop.set()
        assert self._wake is not None
        os.write(self._wake[1], b"x")
        self._thread.join(timeout=2.0)
        self._thread = None
        for fd in (self._master, self._slave, *self._wake):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = self._wake = None

    def __enter__(self) -> VirtualServoBus:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- state ------------------------------------------------------------
    def _advance(self) -> None:
        now = self._clock()
        dt, self._last = now - self._last, now
        load = self.load
        if load is None or len(self.servos) < 2:
            for s in self.servos.values():
                s.advance(dt)
            return
        servos = list(self.servos.values())
        torques = load(servos[0].angle(), servos[1].angle())
        for k, s in enumerate(servos):
            s.advance(dt, torques[k] if k < 2 else 0.0)

    def angles(self) -> np.ndarray:
        """Reported shaft angles (rad, continuous) of the servos in id order, now."""
        with self._lock:
            self._advance()
            return np.array([s.angle() for s in self.servos.values()])

    @property
    def stats(self) -> BusStats:
        with self._lock:
            c = self._count
            return BusStats(
                c.instructions,
                c.crc_errors_received,
                c.status_sent,
                c.dropped,
                c.corrupted,
                c.late,
                c.faulted_instructions,
                dict(c.goal_position_range),
                dict(c.max_abs_goal_velocity),
            )

    # -- the wire ---------------------------------------------------------
    def _run(self) -> None:
        assert self._master is not None and self._wake is not None
        master, wake = self._master, self._wake[0]
        while not self._stop.is_set():
            ready, _, _ = select.select([master, wake], [], [], 0.5)
            if wake in ready or master not in ready:
                continue
            try:
                data = os.read(master, 4096)
            except OSError:
                time.sleep(0.01)  # no client on the slave side yet
                continue
            for delay, chunk in self.handle(data):
                if self._stop.is_set():
                    return
                if delay > 0:
                    time.sleep(delay)
                view = memoryview(chunk)
                while view:
                    n = os.write(master, view)
                    view = view[n:]

    def handle(self, data: bytes) -> list[tuple[float, bytes]]:
        """Process incoming bytes; returns the output as (delay before, bytes) pieces."""
        out: list[tuple[float, bytes]] = []
        with self._lock:
            for pkt in self._parser.feed(data):
                self._advance()
                if isinstance(pkt, CrcError):
                    self._count.crc_errors_received += 1
                    s = self.servos.get(pkt.id)
                    if s is not None and s.mem[ADDR_STATUS_RETURN_LEVEL] == 2:
                        replies = [(s, self._status(s, ERR_CRC))]
                    else:
                        replies = []
                else:
                    self._count.instructions += 1
                    replies = self._dispatch(pkt)
                self._emit(replies, out, pkt.size if isinstance(pkt, Packet) else 0)
        # merge consecutive immediate pieces into one write
        merged: list[tuple[float, bytes]] = []
        for delay, chunk in out:
            if merged and delay == 0:
                merged[-1] = (merged[-1][0], merged[-1][1] + chunk)
            else:
                merged.append((delay, chunk))
        return merged

    def _byte_time(self) -> float:
        s = self.servos[self._first]
        return 10.0 / BAUD_RATE_CODES.get(s.mem[ADDR_BAUD_RATE], 1_000_000)

    def _status(self, s: XM430, error: int, params: bytes = b"") -> bytes:
        if s.hardware_error:
            error |= ERR_ALERT
        return encode_status(s.id, error, params)

    def _emit(self, replies: list[tuple[XM430, bytes]], out: list[tuple[float, bytes]], instruction_size: int = 0) -> None:
        f = self.faults
        faulted = False
        wire = 0.0
        if self.wire_timing:
            # The instruction occupies the wire first; each status follows the previous one.
            now = self._clock()
            bt = self._byte_time()
            start = max(now, self._wire_free)
            self._wire_free = start + instruction_size * bt
            wire = self._wire_free - now
        for s, packet in replies:
            delay = 2e-6 * s.mem[ADDR_RETURN_DELAY_TIME]
            if self.wire_timing:
                delay += wire + len(packet) * bt
                self._wire_free += delay - wire
                wire = 0.0
            u = self._rng.random()
            if s.id == self._first:
                self._count.first_servo_status += 1
                if f.overload_after is not None and self._count.first_servo_status >= f.overload_after:
                    s.raise_hardware_error(HW_OVERLOAD)
            if u < f.drop:
                self._count.dropped += 1
                faulted = True
                continue
            if u < f.drop + f.corrupt:
                self._count.corrupted += 1
                faulted = True
                packet = packet[:-1] + bytes((packet[-1] ^ 0x5A,))
            elif u < f.drop + f.corrupt + f.late:
                self._count.late += 1
                delay += f.late_delay
            self._count.status_sent += 1
            out.append((delay, packet))
        if faulted:
            self._count.faulted_instructions += 1

    def _note_goals(self, s: XM430, address: int, length: int) -> None:
        c = self._count
        if address < ADDR_GOAL_POSITION + 4 and ADDR_GOAL_POSITION < address + length:
            g = s.value(ADDR_GOAL_POSITION)
            lo, hi = c.goal_position_range.get(s.id, (g, g))
            c.goal_position_range[s.id] = (min(lo, g), max(hi, g))
        if address < ADDR_GOAL_VELOCITY + 4 and ADDR_GOAL_VELOCITY < address + length:
            v = abs(s.value(ADDR_GOAL_VELOCITY))
            c.max_abs_goal_velocity[s.id] = max(c.max_abs_goal_velocity.get(s.id, 0), v)

    def _write(self, s: XM430, address: int, data: bytes) -> int:
        err = s.write(address, data)
        if err == 0:
            self._note_goals(s, address, len(data))
        return err

    def _dispatch(self, pkt: Packet) -> list[tuple[XM430, bytes]]:
        inst, p = pkt.instruction, pkt.params
        broadcast = pkt.id == BROADCAST_ID
        targets = list(self.servos.values()) if broadcast else [self.servos[pkt.id]] if pkt.id in self.servos else []
        if not targets:
            return []

        def reply(s: XM430, error: int, params: bytes = b"") -> list[tuple[XM430, bytes]]:
            level = s.mem[ADDR_STATUS_RETURN_LEVEL]
            if inst == INST_PING or level == 2 or (level == 1 and inst in _READS):
                return [(s, self._status(s, error, params))]
            return []

        if inst == INST_PING:
            out = []
            for s in sorted(targets, key=lambda s: s.id):
                out += reply(s, 0, bytes(s.mem[ADDR_MODEL_NUMBER : ADDR_MODEL_NUMBER + 2]) + bytes((s.mem[6],)))
            return out
        if inst == INST_SYNC_READ:
            if not broadcast or len(p) < 5:
                return []
            address, length = p[0] | p[1] << 8, p[2] | p[3] << 8
            out = []
            for i in p[4:]:
                if i in self.servos:
                    err, data = self.servos[i].read(address, length)
                    out += reply(self.servos[i], err, data)
            return out
        if inst == INST_BULK_READ:
            if not broadcast or len(p) % 5:
                return []
            out = []
            for k in range(0, len(p), 5):
                i, address, length = p[k], p[k + 1] | p[k + 2] << 8, p[k + 3] | p[k + 4] << 8
                if i in self.servos:
                    err, data = self.servos[i].read(address, length)
                    out += reply(self.servos[i], err, data)
            return out
        if inst == INST_SYNC_WRITE:
            if broadcast and len(p) >= 4:
                address, length = p[0] | p[1] << 8, p[2] | p[3] << 8
                block = 1 + length
                if length > 0 and (len(p) - 4) % block == 0:
                    for k in range(4, len(p), block):
                        if p[k] in self.servos:
                            self._write(self.servos[p[k]], address, p[k + 1 : k + block])
            return []
        if inst == INST_BULK_WRITE:
            k = 0
            while broadcast and k + 5 <= len(p):
                i, address, length = p[k], p[k + 1] | p[k + 2] << 8, p[k + 3] | p[k + 4] << 8
                if i in self.servos:
                    self._write(self.servos[i], address, p[k + 5 : k + 5 + length])
                k += 5 + length
            return []
        if inst == INST_ACTION:
            out = []
            for s in targets:
                if s.registered is not None:
                    address, data = s.registered
                    s.registered = None
                    self._write(s, address, data)
                    s.mem[69] = 0
                if not broadcast:
                    out += reply(s, 0)
            return out
        if broadcast:
            # Other instructions to the broadcast id act silently.
            for s in targets:
                self._unicast(s, inst, p)
            return []
        s = targets[0]
        err, params, after = self._unicast(s, inst, p)
        out = reply(s, err, params)
        if after is not None:
            after()
        return out

    def _unicast(self, s: XM430, inst: int, p: bytes) -> tuple[int, bytes, Callable[[], None] | None]:
        if inst == INST_READ:
            if len(p) != 4:
                return ERR_DATA_LENGTH, b"", None
            err, data = s.read(p[0] | p[1] << 8, p[2] | p[3] << 8)
            return err, data, None
        if inst in (INST_WRITE, INST_REG_WRITE):
            if len(p) < 3:
                return ERR_DATA_LENGTH, b"", None
            address = p[0] | p[1] << 8
            if inst == INST_WRITE:
                return self._write(s, address, p[2:]), b"", None
            s.registered = (address, bytes(p[2:]))
            s.mem[69] = 1
            return 0, b"", None
        if inst == INST_REBOOT:
            return 0, b"", lambda: s.reset_ram()  # status first, then the restart
        if inst == INST_FACTORY_RESET:
            option = p[0] if p else 0xFF
            keep_id, keep_baud = s.mem[7], s.mem[8]

            def reset() -> None:
                s.reset_ram(eeprom=True)
                if option in (0x01, 0x02):
                    s.mem[7] = keep_id
                if option == 0x02:
                    s.mem[8] = keep_baud

            return 0, b"", reset
        return ERR_INSTRUCTION, b"", None
