"""OptiTrack NatNet client for rigid bodies (NatNet 3.x and 4.x, unicast).

A small decoder of the packets the control stack needs, written from the layout
of OptiTrack's NatNet SDK sample ``NatNetClient.py`` / ``PacketClient.cpp``:

message header
    ``uint16 message id``, ``uint16 payload size`` (little endian)
NAT_FRAMEOFDATA (7) payload
    ``int32 frame number``; marker sets (``int32 count``, [4.1+: ``int32 bytes``],
    per set a NUL-terminated name, ``int32 n``, ``n * 3 float32``); legacy other
    markers (count, [bytes], ``n * 3 float32``); rigid bodies (count, [bytes], per
    body ``int32 id``, ``3 float32`` position (m), ``4 float32`` quaternion
    **x, y, z, w**, ``float32`` mean marker error, ``int16`` params, bit 0 =
    tracking valid); skeletons (count, [bytes], per skeleton ``int32 id``,
    ``int32 n`` rigid bodies as above); [4.1+: assets (count, bytes, skipped)];
    labeled markers (count, [bytes], per marker ``int32 id``, ``3 float32``,
    ``float32`` size, ``int16`` params, ``float32`` residual); force plates and
    devices (count, [bytes], per item ``int32 id``, ``int32 channels``, per channel
    ``int32 n``, ``n float32``); suffix: ``uint32 timecode``, ``uint32 subframe``,
    ``float64 timestamp`` (s), ``uint64`` mid-exposure, data-received and transmit
    stamps, [4.1+: ``uint32`` precision seconds and fraction], ``int16`` params,
    ``int32`` end-of-data tag.
NAT_SERVERINFO (1) payload
    ``char[256]`` application name, ``uint8[4]`` application version, ``uint8[4]``
    NatNet version, ``uint64`` high-resolution clock frequency, ``uint16`` data
    port, ``uint8`` multicast flag, ``uint8[4]`` multicast address.
NAT_CONNECT (0) request payload
    ``"Ping"`` padded to 265 bytes, ``uint8[4]`` requested NatNet version, NUL.

In unicast mode the server streams frames to the address the client connected
from, and the client sends NAT_KEEPALIVE (10) every second.

Conversions at the decoder: quaternions become scalar-first ``(w, x, y, z)``;
positions become millimetres (NatNet streams metres).

Interface (kept stable for identification and control)::

    NatNetClient(address="127.0.0.1:1510", lost_after=0.1, version=(4, 1),
                 connect_timeout=2.0)      context manager (connects, streams)
      .latest() -> Frame | None            newest frame received (any validity)
      .wait_frame(timeout=0.1) -> Frame    next new frame; MocapLost on timeout
      .valid_frame(ids=(1, 2)) -> Frame    newest frame with all ``ids`` tracked;
                                           MocapLost if that is older than lost_after
      .stats -> ClientStats
    Frame(frame_number, timestamp, rigid_bodies: dict[int, RigidBody], received)
    RigidBody(id, position (3,) mm, quaternion (4,) (w, x, y, z), valid, error mm)
    CHASSIS_ID = 1, PLATE_ID = 2
    MocapLost: no valid frame for longer than ``lost_after`` (stop the motion).
"""

from __future__ import annotations

import socket
import struct
import threading
import time
from dataclasses import dataclass, field

import numpy as np

NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_REQUEST = 2
NAT_RESPONSE = 3
NAT_REQUEST_MODELDEF = 4
NAT_MODELDEF = 5
NAT_REQUEST_FRAMEOFDATA = 6
NAT_FRAMEOFDATA = 7
NAT_MESSAGESTRING = 8
NAT_DISCONNECT = 9
NAT_KEEPALIVE = 10
NAT_UNRECOGNIZED_REQUEST = 100

CHASSIS_ID = 1
PLATE_ID = 2
DEFAULT_COMMAND_PORT = 1510

_HEADER = struct.Struct("<HH")
_I32 = struct.Struct("<i")
_RB = struct.Struct("<i3f4ffh")  # id, x y z, qx qy qz qw, mean error, params
_LM_3 = struct.Struct("<i3ffhf")  # labeled marker, NatNet 3+
_SUFFIX_3 = struct.Struct("<IIdQQQ")
_SUFFIX_41 = struct.Struct("<IIdQQQII")


class MocapError(RuntimeError):
    """Motion capture unavailable (no server, bad address)."""


class MocapLost(MocapError):
    """No valid frame for longer than the allowed time: stop moving."""


class NatNetDecodeError(ValueError):
    """A NatNet packet that does not parse (truncated or inconsistent)."""


@dataclass(frozen=True, slots=True, eq=False)
class RigidBody:
    """One rigid body of a frame: position (mm), quaternion ``(w, x, y, z)``, tracking flag."""

    id: int
    position: np.ndarray
    quaternion: np.ndarray
    valid: bool
    error: float = 0.0


@dataclass(frozen=True, slots=True, eq=False)
class Frame:
    """A frame of data: Motive's frame number and timestamp (s), the rigid bodies by id.

    ``received`` is the local ``time.monotonic()`` at arrival (0 when decoded offline).
    """

    frame_number: int
    timestamp: float
    rigid_bodies: dict[int, RigidBody]
    received: float = 0.0
    params: int = 0

    def valid(self, ids: tuple[int, ...] = (CHASSIS_ID, PLATE_ID)) -> bool:
        """True if every body in ``ids`` is present and tracked."""
        return all(i in self.rigid_bodies and self.rigid_bodies[i].valid for i in ids)


@dataclass(frozen=True, slots=True)
class ServerInfo:
    """NAT_SERVERINFO contents."""

    application: str
    application_version: tuple[int, int, int, int]
    natnet_version: tuple[int, int, int, int]
    clock_frequency: int = 0
    data_port: int = 0
    multicast: bool = False
    multicast_address: str = "0.0.0.0"


class _Reader:
    __slots__ = ("data", "pos")

    def __init__(self, data: bytes | memoryview) -> None:
        self.data = memoryview(data)
        self.pos = 0

    def take(self, n: int) -> memoryview:
        if n < 0 or self.pos + n > len(self.data):
            raise NatNetDecodeError(f"NatNet packet truncated: need {n} bytes at offset {self.pos}, have {len(self.data) - self.pos}")
        out = self.data[self.pos : self.pos + n]
        self.pos += n
        return out

    def unpack(self, st: struct.Struct) -> tuple:
        return st.unpack(self.take(st.size))

    def i32(self) -> int:
        return _I32.unpack(self.take(4))[0]

    def count(self, what: str) -> int:
        n = self.i32()
        if n < 0 or n > 100_000:
            raise NatNetDecodeError(f"NatNet {what} count {n} is implausible at offset {self.pos - 4}")
        return n

    def cstring(self) -> str:
        rest = bytes(self.data[self.pos :])
        end = rest.find(b"\0")
        if end < 0:
            raise NatNetDecodeError(f"NatNet string not terminated at offset {self.pos}")
        self.pos += end + 1
        return rest[:end].decode("utf-8", "replace")


def _has_sizes(version: tuple[int, int]) -> bool:
    return version[0] > 4 or (version[0] == 4 and version[1] >= 1)


def _rigid_body(r: _Reader) -> RigidBody:
    rid, x, y, z, qx, qy, qz, qw, err, params = r.unpack(_RB)
    valid = bool(params & 0x01)
    q = np.array([qw, qx, qy, qz])
    if valid:
        n = float(np.linalg.norm(q))
        if n > 0:
            q = q / n  # float32 on the wire: restore unit length
    return RigidBody(rid, np.array([x, y, z]) * 1000.0, q, valid, err * 1000.0)


def decode_frame(payload: bytes | memoryview, version: tuple[int, int] = (4, 1), received: float = 0.0) -> Frame:
    """Decode a NAT_FRAMEOFDATA payload (the bytes after the 4-byte message header).

    Supports NatNet 3.0 and later (rigid bodies with the tracking-valid flag).
    """
    if version[0] < 3:
        raise NatNetDecodeError(f"NatNet {version[0]}.{version[1]} is not supported (3.0 or later)")
    sizes = _has_sizes(version)
    r = _Reader(payload)
    frame_number = r.i32()

    def section(what: str) -> int:
        n = r.count(what)
        if sizes:
            r.i32()  # byte count of the section
        return n

    for _ in range(section("marker set")):
        r.cstring()
        r.take(12 * r.count("marker"))
    r.take(12 * section("legacy marker"))
    bodies: dict[int, RigidBody] = {}
    for _ in range(section("rigid body")):
        rb = _rigid_body(r)
        bodies[rb.id] = rb
    for _ in range(section("skeleton")):
        r.i32()
        for _ in range(r.count("skeleton rigid body")):
            _rigid_body(r)
    if sizes:
        r.count("asset")
        r.take(r.i32())  # assets are skipped by their byte count
    n_lm = section("labeled marker")
    r.take(n_lm * _LM_3.size)
    for what in ("force plate", "device"):
        for _ in range(section(what)):
            r.i32()
            for _ in range(r.count(f"{what} channel")):
                r.take(4 * r.count(f"{what} frame"))
    suffix = r.unpack(_SUFFIX_41 if sizes else _SUFFIX_3)
    (params,) = struct.unpack("<h", r.take(2))
    return Frame(frame_number, float(suffix[2]), bodies, received, params)


def decode_server_info(payload: bytes | memoryview) -> ServerInfo:
    """Decode a NAT_SERVERINFO payload."""
    r = _Reader(payload)
    name = bytes(r.take(256)).split(b"\0", 1)[0].decode("utf-8", "replace")
    app = tuple(r.take(4))
    nn = tuple(r.take(4))
    freq, port, mc = 0, 0, False
    addr = "0.0.0.0"
    if len(r.data) - r.pos >= 15:
        (freq,) = struct.unpack("<Q", r.take(8))
        (port,) = struct.unpack("<H", r.take(2))
        mc = bool(r.take(1)[0])
        addr = ".".join(str(b) for b in r.take(4))
    return ServerInfo(name, app, nn, freq, port, mc, addr)  # type: ignore[arg-type]


def split_message(data: bytes | memoryview) -> tuple[int, memoryview]:
    """``(message id, payload)`` of a NatNet datagram, checking the size field."""
    if len(data) < 4:
        raise NatNetDecodeError(f"NatNet datagram of {len(data)} bytes has no header")
    mid, size = _HEADER.unpack_from(data)
    if size > len(data) - 4:
        raise NatNetDecodeError(f"NatNet message {mid} says {size} payload bytes, datagram has {len(data) - 4}")
    return mid, memoryview(data)[4 : 4 + size]


def encode_request(message_id: int, payload: bytes = b"") -> bytes:
    """A client request: header plus payload (the SDK sample appends a NUL to every request)."""
    body = payload + b"\0"
    return _HEADER.pack(message_id, len(body)) + body


def encode_connect(version: tuple[int, int] = (4, 1)) -> bytes:
    """NAT_CONNECT asking for NatNet ``version`` (as the SDK sample sends it)."""
    body = bytearray(270)
    body[0:4] = b"Ping"
    body[265:269] = bytes((version[0], version[1], 0, 0))
    return _HEADER.pack(NAT_CONNECT, len(body) + 1) + bytes(body) + b"\0"


def parse_address(address: str, default_port: int = DEFAULT_COMMAND_PORT) -> tuple[str, int]:
    """``"host:port"`` (or ``"host"``) to a tuple; ``ValueError`` naming the bad part.

    >>> parse_address("127.0.0.1:54321")
    ('127.0.0.1', 54321)
    """
    host, sep, port_s = address.strip().rpartition(":")
    if not sep:
        host, port_s = address.strip(), str(default_port)
    try:
        port = int(port_s)
    except ValueError:
        raise ValueError(f"mocap address {address!r}: port {port_s!r} is not a number") from None
    if not host or not 0 < port < 65536:
        raise ValueError(f"mocap address {address!r} must be HOST:PORT with a port in 1..65535")
    return host, port


@dataclass(slots=True)
class ClientStats:
    """Counters of a :class:`NatNetClient` (live object; read, don't write)."""

    frames: int = 0
    invalid_frames: int = 0
    missed_frames: int = 0
    decode_errors: int = 0
    other_messages: int = 0
    message_ids: dict[int, int] = field(default_factory=dict)


class NatNetClient:
    """Unicast NatNet client (see the module docstring).

    Parameters
    ----------
    address : ``"host:port"`` of the server's command port.
    lost_after : seconds without a valid frame after which :meth:`valid_frame`
        raises :class:`MocapLost`.
    version : NatNet version requested and used to decode.
    connect_timeout : seconds to wait for NAT_SERVERINFO.
    local_ip : interface to bind.
    """

    def __init__(
        self,
        address: str = f"127.0.0.1:{DEFAULT_COMMAND_PORT}",
        lost_after: float = 0.1,
        version: tuple[int, int] = (4, 1),
        connect_timeout: float = 2.0,
        local_ip: str = "0.0.0.0",
    ) -> None:
        if not lost_after > 0:
            raise ValueError(f"lost_after={lost_after} s must be positive")
        self.server = parse_address(address)
        self.address = address
        self.lost_after = lost_after
        self.version = version
        self.connect_timeout = connect_timeout
        self.local_ip = local_ip
        self.server_info: ServerInfo | None = None
        self.stats = ClientStats()
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._cond = threading.Condition()
        self._latest: Frame | None = None
        # newest frame with all of these ids tracked, per id set asked for (chassis + plate from the start)
        self._latest_valid: dict[tuple[int, ...], Frame | None] = {(CHASSIS_ID, PLATE_ID): None}
        self._last_valid_time: float | None = None
        self._connected_at = 0.0

    # -- lifecycle ------------------------------------------------------
    def open(self) -> NatNetClient:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            sock.bind((self.local_ip, 0))
            sock.settimeout(0.05)
        except OSError as exc:
            sock.close()
            raise MocapError(f"cannot open a UDP socket on {self.local_ip}: {exc}") from exc
        self._sock = sock
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"natnet-client {self.address}", daemon=True)
        self._thread.start()
        deadline = time.monotonic() + self.connect_timeout
        with self._cond:
            while self.server_info is None:
                try:
                    sock.sendto(encode_connect(self.version), self.server)
                except OSError as exc:
                    self.close()
                    raise MocapError(f"cannot reach NatNet server at {self.address}: {exc}") from exc
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._cond.wait(min(0.25, left))
        if self.server_info is None:
            self.close()
            raise MocapError(f"no NatNet server answered at {self.address} within {self.connect_timeout} s")
        self._connected_at = time.monotonic()
        return self

    def close(self) -> None:
        """Send NAT_DISCONNECT, stop the receiver, close the socket (idempotent)."""
        if self._sock is None:
            return
        try:
            self._sock.sendto(encode_request(NAT_DISCONNECT), self.server)
        except OSError:
            pass
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._sock.close()
        self._sock = None
        self._thread = None

    def __enter__(self) -> NatNetClient:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- receiver ---------------------------------------------------------
    def _run(self) -> None:
        sock = self._sock
        assert sock is not None
        next_keepalive = time.monotonic() + 1.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_keepalive and self.server_info is not None:
                try:
                    sock.sendto(encode_request(NAT_KEEPALIVE), self.server)
                except OSError:
                    pass
                next_keepalive = now + 1.0
            try:
                data, _ = sock.recvfrom(65536)
            except TimeoutError:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                continue
            self._handle(data, time.monotonic())

    def _handle(self, data: bytes, now: float) -> None:
        st = self.stats
        try:
            mid, payload = split_message(data)
            st.message_ids[mid] = st.message_ids.get(mid, 0) + 1
            if mid == NAT_FRAMEOFDATA:
                frame = decode_frame(payload, self.version, now)
            elif mid == NAT_SERVERINFO:
                info = decode_server_info(payload)
                with self._cond:
                    self.server_info = info
                    self._cond.notify_all()
                return
            else:
                st.other_messages += 1
                return
        except NatNetDecodeError:
            st.decode_errors += 1
            return
        with self._cond:
            prev = self._latest
            if prev is not None and frame.frame_number <= prev.frame_number:
                return  # reordered or duplicate datagram
            if prev is not None:
                st.missed_frames += frame.frame_number - prev.frame_number - 1
            st.frames += 1
            if not frame.valid((CHASSIS_ID, PLATE_ID)):
                st.invalid_frames += 1
            self._latest = frame
            for ids in self._latest_valid:
                if frame.valid(ids):
                    self._latest_valid[ids] = frame
            self._cond.notify_all()

    # -- access -----------------------------------------------------------
    def latest(self) -> Frame | None:
        """The newest frame received, valid or not (``None`` before the first)."""
        with self._cond:
            return self._latest

    def wait_frame(self, timeout: float = 0.1) -> Frame:
        """Block until a frame newer than the current newest arrives; :class:`MocapLost` after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        with self._cond:
            start = self._latest.frame_number if self._latest is not None else -(1 << 62)
            while self._latest is None or self._latest.frame_number <= start:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise MocapLost(f"no NatNet frame from {self.address} for {timeout:.3f} s")
                self._cond.wait(left)
            return self._latest

    def valid_frame(self, ids: tuple[int, ...] = (CHASSIS_ID, PLATE_ID)) -> Frame:
        """Newest frame in which all ``ids`` are tracked.

        Raises :class:`MocapLost` when that frame arrived more than ``lost_after``
        seconds ago (or none has, ``lost_after`` after connecting).
        """
        ids = tuple(ids)
        now = time.monotonic()
        with self._cond:
            if ids not in self._latest_valid:
                # start following this id set, from the newest frame
                latest = self._latest
                self._latest_valid[ids] = latest if latest is not None and latest.valid(ids) else None
            frame = self._latest_valid[ids]
            if frame is None:
                age = now - self._connected_at
                if age > self.lost_after:
                    raise MocapLost(f"rigid bodies {list(ids)} not tracked by {self.address} in {age:.3f} s since connecting")
                return self.wait_valid(ids, self.lost_after - age)
            age = now - frame.received
            if age > self.lost_after:
                raise MocapLost(
                    f"rigid bodies {list(ids)} last tracked {age * 1000:.0f} ms ago (limit {self.lost_after * 1000:.0f} ms) "
                    f"on {self.address}: stopping"
                )
            return frame

    def wait_valid(self, ids: tuple[int, ...], timeout: float) -> Frame:
        """Block until a frame with all ``ids`` tracked arrives; :class:`MocapLost` after ``timeout`` s."""
        deadline = time.monotonic() + max(timeout, 0.0)
        with self._cond:
            while True:
                f = self._latest
                if f is not None and f.valid(ids) and time.monotonic() - f.received <= self.lost_after:
                    self._latest_valid[ids] = f
                    return f
                left = deadline - time.monotonic()
                if left <= 0:
                    raise MocapLost(f"rigid bodies {list(ids)} not tracked by {self.address} within {timeout:.3f} s")
                self._cond.wait(left)
