"""A NatNet server simulator (what Motive sends), on loopback UDP, unicast.

The encoder writes NatNet 4.1 (or 3.x / 4.0) packets byte for byte per the layout
in :mod:`spm_mechanism.hardware.mocap`; the server answers NAT_CONNECT with
NAT_SERVERINFO, NAT_REQUEST_MODELDEF with the rigid-body descriptions, keeps
clients alive on NAT_KEEPALIVE, forgets them on NAT_DISCONNECT, and streams
NAT_FRAMEOFDATA to every connected client at ``rate`` Hz.

Imperfections, seeded: orientation noise (a small rotation vector with N(0, sigma)
components per body and frame), position noise, dropped datagrams, and tracking-lost bursts
(the body is sent with the valid flag clear and a zero pose).  :meth:`NatNetServer.pause`
stops the stream for a while (a mocap outage).
"""

from __future__ import annotations

import math
import select
import socket
import struct
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from spm_mechanism.hardware.mocap import (
    NAT_CONNECT,
    NAT_DISCONNECT,
    NAT_FRAMEOFDATA,
    NAT_KEEPALIVE,
    NAT_MODELDEF,
    NAT_REQUEST,
    NAT_REQUEST_FRAMEOFDATA,
    NAT_REQUEST_MODELDEF,
    NAT_RESPONSE,
    NAT_SERVERINFO,
    NAT_UNRECOGNIZED_REQUEST,
)


@dataclass(frozen=True, slots=True, eq=False)
class BodyPose:
    """A rigid body to encode: id, position (mm), quaternion (w, x, y, z), tracked flag, mean marker error (mm)."""

    id: int
    position: np.ndarray
    quaternion: np.ndarray
    valid: bool = True
    error: float = 0.1


def _sizes(version: tuple[int, int]) -> bool:
    return version[0] > 4 or (version[0] == 4 and version[1] >= 1)


def _section(count: int, body: bytes, sizes: bool) -> bytes:
    return struct.pack("<i", count) + (struct.pack("<i", len(body)) if sizes else b"") + body


def encode_rigid_body(b: BodyPose) -> bytes:
    """38 bytes: id, position (m), quaternion x, y, z, w, mean error (m), params (bit 0 tracked)."""
    w, x, y, z = (float(v) for v in b.quaternion)
    px, py, pz = (float(v) / 1000.0 for v in b.position)
    return struct.pack("<i3f4ffh", b.id, px, py, pz, x, y, z, w, b.error / 1000.0, 1 if b.valid else 0)


def encode_frame(
    frame_number: int,
    bodies: Sequence[BodyPose],
    timestamp: float,
    stamps: tuple[int, int, int] = (0, 0, 0),
    version: tuple[int, int] = (4, 1),
    params: int = 0,
) -> bytes:
    """A whole NAT_FRAMEOFDATA datagram (header included) carrying ``bodies`` and nothing else."""
    sizes = _sizes(version)
    rb = b"".join(encode_rigid_body(b) for b in bodies)
    payload = struct.pack("<i", frame_number)
    payload += _section(0, b"", sizes)  # marker sets
    payload += _section(0, b"", sizes)  # legacy other markers
    payload += _section(len(bodies), rb, sizes)
    payload += _section(0, b"", sizes)  # skeletons
    if sizes:
        payload += _section(0, b"", True)  # assets (4.1+)
    payload += _section(0, b"", sizes)  # labeled markers
    payload += _section(0, b"", sizes)  # force plates
    payload += _section(0, b"", sizes)  # devices
    timecode, subframe = 0, 0
    payload += struct.pack("<IId", timecode, subframe, timestamp)
    payload += struct.pack("<QQQ", *stamps)
    if sizes:
        secs = int(timestamp)
        payload += struct.pack("<II", secs, int((timestamp - secs) * 2**32) & 0xFFFFFFFF)
    payload += struct.pack("<h", params)
    payload += struct.pack("<i", 0)  # end-of-data tag
    return struct.pack("<HH", NAT_FRAMEOFDATA, len(payload)) + payload


def encode_server_info(
    application: str = "Motive",
    application_version: tuple[int, int, int, int] = (3, 1, 0, 0),
    natnet_version: tuple[int, int, int, int] = (4, 1, 0, 0),
    clock_frequency: int = 1_000_000_000,
    data_port: int = 0,
) -> bytes:
    """A NAT_SERVERINFO datagram (unicast connection info)."""
    name = application.encode("utf-8")[:255].ljust(256, b"\0")
    payload = name + bytes(application_version) + bytes(natnet_version)
    payload += struct.pack("<QHB4B", clock_frequency, data_port, 0, 0, 0, 0, 0)
    return struct.pack("<HH", NAT_SERVERINFO, len(payload)) + payload


def encode_model_def(names: dict[int, str], version: tuple[int, int] = (4, 1)) -> bytes:
    """NAT_MODELDEF with one rigid-body description per id (NatNet 4.x layout, no markers)."""
    out = b""
    for rid, name in names.items():
        desc = name.encode("utf-8") + b"\0" + struct.pack("<ii3f", rid, -1, 0.0, 0.0, 0.0)
        if version[0] >= 3:
            desc += struct.pack("<i", 0)  # marker count
        if version[0] >= 4 and version[1] >= 2:
            desc += struct.pack("<4f", 0.0, 0.0, 0.0, 1.0)  # orientation offset (4.2+)
        out += struct.pack("<i", 1) + (struct.pack("<i", len(desc)) if _sizes(version) else b"") + desc
    payload = struct.pack("<i", len(names)) + out
    return struct.pack("<HH", NAT_MODELDEF, len(payload)) + payload


def _message(mid: int, payload: bytes) -> bytes:
    return struct.pack("<HH", mid, len(payload)) + payload


@dataclass(frozen=True, slots=True)
class MocapImperfections:
    """Seeded imperfections of the simulated motion capture.

    Parameters
    ----------
    rotation_noise : std of each component of the per-body orientation noise
        (a small rotation vector, rad), the plant's ``mocap_noise`` convention.
    position_noise : std of the per-axis position noise (mm).
    drop : probability that a frame datagram is not delivered.
    loss_rate : per body and frame, probability that a tracking-lost burst starts.
    loss_frames : (min, max) length of a tracking-lost burst, frames.
    latency : seconds between the pose a frame shows and its transmission
        (Motive's processing; 0 by default).
    """

    rotation_noise: float = 5e-4
    position_noise: float = 0.05
    drop: float = 0.002
    loss_rate: float = 0.001
    loss_frames: tuple[int, int] = (2, 20)
    latency: float = 0.0

    def __post_init__(self) -> None:
        if not 0 <= self.latency <= 1.0:
            raise ValueError(f"latency={self.latency} s is outside [0, 1]")
        if self.rotation_noise < 0 or self.position_noise < 0:
            raise ValueError(f"noise must be >= 0 (rotation {self.rotation_noise}, position {self.position_noise})")
        for name in ("drop", "loss_rate"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"{name}={getattr(self, name)} is outside [0, 1]")
        lo, hi = self.loss_frames
        if not 1 <= lo <= hi:
            raise ValueError(f"loss_frames={self.loss_frames} must satisfy 1 <= min <= max")


class NatNetServer:
    """Streams the rigid bodies returned by ``source()`` to unicast clients.

    Parameters
    ----------
    source : called once per frame, returns the true poses (``BodyPose``; the
        server adds noise, drops and tracking loss).
    rate : frames per second.
    imperfections : :class:`MocapImperfections` (default: the defaults).
    seed : seed of the noise generator.
    host, port : where to listen (port 0: an ephemeral port, never Motive's 1510).
    version : NatNet version to stream.
    names : rigid-body names for NAT_MODELDEF.
    """

    def __init__(
        self,
        source: Callable[[], Sequence[BodyPose]],
        rate: float = 300.0,
        imperfections: MocapImperfections | None = None,
        seed: int = 0,
        host: str = "127.0.0.1",
        port: int = 0,
        version: tuple[int, int] = (4, 1),
        names: dict[int, str] | None = None,
    ) -> None:
        if not 0 < rate <= 2000:
            raise ValueError(f"mocap rate {rate} Hz is outside (0, 2000]")
        self.source = source
        self.rate = float(rate)
        self.imp = imperfections or MocapImperfections()
        self.version = version
        self.names = names or {1: "chassis", 2: "plate"}
        self._rng = np.random.default_rng(seed)
        self._host, self._port = host, port
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._clients: dict[tuple[str, int], float] = {}
        self._lost: dict[int, int] = {}
        self._paused_until = 0.0
        self._pending: deque[tuple[float, bytes, list[tuple[str, int]]]] = deque()
        self.frames_sent = 0
        self.frames_dropped = 0
        self.frame_number = 0
        self.address: str | None = None

    # -- lifecycle ------------------------------------------------------
    def start(self) -> str:
        """Bind and start streaming; returns ``"host:port"``."""
        if self._thread is not None:
            return self.address  # type: ignore[return-value]
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        sock.bind((self._host, self._port))
        sock.setblocking(False)
        self._sock = sock
        host, port = sock.getsockname()
        self.address = f"{host}:{port}"
        self._stop.clear()
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name=f"natnet-server {self.address}", daemon=True)
        self._thread.start()
        return self.address

    def stop(self) -> None:
        if self._thread is None:
            return
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._thread = None
        assert self._sock is not None
        self._sock.close()
        self._sock = None

    def __enter__(self) -> NatNetServer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def clients(self) -> list[tuple[str, int]]:
        with self._lock:
            return list(self._clients)

    def pause(self, seconds: float) -> None:
        """Send no frames for ``seconds`` (frame numbers keep counting)."""
        with self._lock:
            self._paused_until = time.monotonic() + seconds

    def lose_tracking(self, body_id: int, frames: int) -> None:
        """Mark ``body_id`` as not tracked for the next ``frames`` frames."""
        with self._lock:
            self._lost[body_id] = max(self._lost.get(body_id, 0), frames)

    # -- loop -------------------------------------------------------------
    def _run(self) -> None:
        sock = self._sock
        assert sock is not None
        period = 1.0 / self.rate
        next_t = time.monotonic()
        pending = self._pending
        while not self._stop.is_set():
            now = time.monotonic()
            while pending and pending[0][0] <= now:
                _, packet, clients = pending.popleft()
                self._transmit(sock, packet, clients)
            due = min(next_t, pending[0][0]) if pending else next_t
            wait = due - now
            if wait > 0:
                ready, _, _ = select.select([sock], [], [], min(wait, 0.1))
                if ready:
                    self._serve_requests(sock)
                continue
            if now < next_t:
                continue
            next_t += period
            if next_t < time.monotonic() - 10 * period:
                next_t = time.monotonic() + period  # fell far behind (suspended): don't burst
            self._send_frame(sock)

    def _serve_requests(self, sock: socket.socket) -> None:
        while True:
            try:
                data, addr = sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if len(data) < 4:
                continue
            mid = int.from_bytes(data[0:2], "little")
            now = time.monotonic()
            reply: bytes | None = None
            if mid == NAT_CONNECT:
                with self._lock:
                    self._clients[addr] = now
                v = self.version
                reply = encode_server_info(natnet_version=(v[0], v[1], 0, 0))
            elif mid == NAT_KEEPALIVE:
                with self._lock:
                    if addr in self._clients:
                        self._clients[addr] = now
            elif mid == NAT_DISCONNECT:
                with self._lock:
                    self._clients.pop(addr, None)
            elif mid == NAT_REQUEST_MODELDEF:
                reply = encode_model_def(self.names, self.version)
            elif mid == NAT_REQUEST_FRAMEOFDATA:
                reply = None  # frames are streamed anyway
            elif mid == NAT_REQUEST:
                text = data[4:].split(b"\0", 1)[0].decode("utf-8", "replace")
                if text.startswith("Bitstream"):
                    reply = _message(NAT_RESPONSE, f"Bitstream,{self.version[0]}.{self.version[1]}".encode() + b"\0")
                else:
                    reply = _message(NAT_RESPONSE, struct.pack("<i", 0))
            else:
                reply = _message(NAT_UNRECOGNIZED_REQUEST, b"")
            if reply is not None:
                try:
                    sock.sendto(reply, addr)
                except OSError:
                    pass

    def _noisy(self, b: BodyPose) -> BodyPose:
        imp, rng = self.imp, self._rng
        q = np.asarray(b.quaternion, dtype=float)
        if imp.rotation_noise > 0:
            rv = rng.normal(0.0, imp.rotation_noise, size=3)  # small rotation vector
            x, y, z = float(rv[0]), float(rv[1]), float(rv[2])
            angle = math.sqrt(x * x + y * y + z * z)
            if angle > 0:
                # (cos a/2, sin a/2 axis) * q in plain floats: this runs per body and frame
                s = math.sin(0.5 * angle) / angle
                pw, px, py, pz = math.cos(0.5 * angle), x * s, y * s, z * s
                qw, qx, qy, qz = (float(v) for v in q)
                r = (pw * qw - px * qx - py * qy - pz * qz, pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx, pw * qz + px * qy - py * qx + pz * qw)  # fmt: skip
                n = 1.0 / math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3])
                q = np.array([r[0] * n, r[1] * n, r[2] * n, r[3] * n])
        p = np.asarray(b.position, dtype=float)
        if imp.position_noise > 0:
            p = p + rng.normal(0.0, imp.position_noise, size=3)
        return BodyPose(b.id, p, q, True, abs(float(rng.normal(0.1, 0.02))))

    def _send_frame(self, sock: socket.socket) -> None:
        now = time.monotonic()
        self.frame_number += 1
        try:
            truth = self.source()
        except Exception:  # a broken source must not kill the stream; send nothing tracked
            truth = []
        imp, rng = self.imp, self._rng
        bodies = []
        with self._lock:
            for b in truth:
                left = self._lost.get(b.id, 0)
                if left == 0 and rng.random() < imp.loss_rate:
                    left = int(rng.integers(imp.loss_frames[0], imp.loss_frames[1] + 1))
                if left > 0 or not b.valid:
                    self._lost[b.id] = max(left - 1, 0)
                    bodies.append(BodyPose(b.id, np.zeros(3), np.zeros(4), False, 0.0))
                else:
                    bodies.append(self._noisy(b))
            clients = list(self._clients)
            paused = now < self._paused_until
        if paused or not clients:
            return
        if rng.random() < imp.drop:
            self.frames_dropped += 1
            return
        exposure = time.monotonic_ns()
        lat_ns = int(imp.latency * 1e9)
        stamps = (exposure, exposure + lat_ns // 2, exposure + lat_ns)  # mid-exposure, data received, transmit
        packet = encode_frame(self.frame_number, bodies, now - self._t0, stamps, self.version)
        if imp.latency > 0:
            self._pending.append((now + imp.latency, packet, clients))
        else:
            self._transmit(sock, packet, clients)

    def _transmit(self, sock: socket.socket, packet: bytes, clients: list[tuple[str, int]]) -> None:
        for addr in clients:
            try:
                sock.sendto(packet, addr)
            except OSError:
                pass
        self.frames_sent += 1
