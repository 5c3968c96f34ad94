"""NatNet: byte-exact frames, encoder/decoder round trips, the streaming server and client, the rig."""

from __future__ import annotations

import socket
import struct
import time
from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spm_mechanism.hardware import mocap as M
from spm_mechanism.kinematics.rotations import (
    quat_angle,
    quat_from_axis_angle,
    quat_from_matrix,
    quat_mul,
    quat_to_matrix,
)
from spm_mechanism.sim import BodyPose, MocapImperfections, NatNetServer, natnet as N

QUIET = MocapImperfections(rotation_noise=0.0, position_noise=0.0, drop=0.0, loss_rate=0.0)


def _rb(rid: int, pos_m, quat_xyzw, err_m: float, valid: bool) -> bytes:
    return struct.pack("<i3f4ffh", rid, *pos_m, *quat_xyzw, err_m, 1 if valid else 0)


def _hand_frame_41() -> bytes:
    """A NatNet 4.1 frame of data, written out field by field from the protocol description."""
    sec = lambda n, body: struct.pack("<ii", n, len(body)) + body  # noqa: E731 (count, byte size, data)
    p = struct.pack("<i", 1234)
    p += sec(1, b"all\0" + struct.pack("<i6f", 2, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6))
    p += sec(1, struct.pack("<3f", 9.0, 8.0, 7.0))
    p += sec(2, _rb(1, (0.5, 1.0, -0.25), (0.0, 0.0, 0.0, 1.0), 0.0002, True) + _rb(2, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), 0.0, False))
    p += sec(1, struct.pack("<ii", 7, 1) + _rb(99, (1.0, 1.0, 1.0), (0.0, 1.0, 0.0, 0.0), 0.0, True))
    p += sec(1, b"\x01" * 10)  # an asset, skipped by its size
    p += sec(1, struct.pack("<i3ffhf", 0x00010002, 0.1, 0.2, 0.3, 0.014, 0, 0.0001))
    p += sec(1, struct.pack("<iii2f", 3, 1, 2, 1.5, 2.5))  # force plate 3: 1 channel of 2 frames
    p += sec(0, b"")  # devices
    p += struct.pack("<IIdQQQII", 0, 0, 12.5, 111, 222, 333, 12, 2**31) + struct.pack("<hi", 0, 0)
    return struct.pack("<HH", M.NAT_FRAMEOFDATA, len(p)) + p


def test_decode_hand_built_41_frame() -> None:
    mid, payload = M.split_message(_hand_frame_41())
    assert mid == M.NAT_FRAMEOFDATA
    f = M.decode_frame(payload, (4, 1))
    assert f.frame_number == 1234 and f.timestamp == 12.5
    assert sorted(f.rigid_bodies) == [1, 2]  # the skeleton's body is not a top-level rigid body
    c, p = f.rigid_bodies[1], f.rigid_bodies[2]
    assert np.allclose(c.position, [500.0, 1000.0, -250.0])  # mm
    assert np.array_equal(c.quaternion, [1.0, 0.0, 0.0, 0.0])  # (x, y, z, w) -> (w, x, y, z)
    assert c.valid and not p.valid and f.valid((1,)) and not f.valid()
    assert np.isclose(c.error, 0.2)


def _hand_frame_rigid_only(version: tuple[int, int], bodies: bytes, n: int, number: int, ts: float) -> bytes:
    sizes = version >= (4, 1)
    sec = lambda k, body: struct.pack("<i", k) + (struct.pack("<i", len(body)) if sizes else b"") + body  # noqa: E731
    p = struct.pack("<i", number) + sec(0, b"") + sec(0, b"") + sec(n, bodies) + sec(0, b"")
    if sizes:
        p += sec(0, b"")
    p += sec(0, b"") + sec(0, b"") + sec(0, b"")
    p += struct.pack("<IIdQQQ", 0, 0, ts, 5, 6, 7)
    if sizes:
        secs = int(ts)
        p += struct.pack("<II", secs, int((ts - secs) * 2**32))
    p += struct.pack("<hi", 0, 0)
    return struct.pack("<HH", M.NAT_FRAMEOFDATA, len(p)) + p


@pytest.mark.parametrize("version", [(3, 0), (4, 0), (4, 1)])
def test_encoder_is_byte_exact(version: tuple[int, int]) -> None:
    q = np.array([0.5, 0.5, -0.5, 0.5])  # (w, x, y, z)
    bodies = [BodyPose(1, np.array([100.0, 200.0, 300.0]), q, True, 0.125), BodyPose(2, np.zeros(3), np.zeros(4), False, 0.0)]
    raw = _rb(1, (0.1, 0.2, 0.3), (0.5, -0.5, 0.5, 0.5), 0.000125, True) + _rb(2, (0, 0, 0), (0, 0, 0, 0), 0.0, False)
    expected = _hand_frame_rigid_only(version, raw, 2, 42, 3.25)
    assert N.encode_frame(42, bodies, 3.25, (5, 6, 7), version) == expected
    f = M.decode_frame(M.split_message(expected)[1], version)
    assert f.frame_number == 42 and f.timestamp == 3.25
    assert np.allclose(f.rigid_bodies[1].quaternion, q) and f.rigid_bodies[1].valid


unit_quats = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1).map(
    lambda v: np.asarray(v) / np.linalg.norm(v)
)
bodies_st = st.lists(
    st.tuples(st.integers(1, 1000), st.lists(st.floats(-5000, 5000), min_size=3, max_size=3), unit_quats, st.booleans()),
    max_size=6,
    unique_by=lambda t: t[0],
)


@settings(max_examples=60)
@given(bodies_st, st.integers(0, 2**31 - 1), st.floats(0, 1e6), st.sampled_from([(3, 1), (4, 0), (4, 1), (4, 2)]))
def test_encode_decode_round_trip(bodies, number: int, ts: float, version) -> None:
    poses = [BodyPose(i, np.array(p), q, v) for i, p, q, v in bodies]
    f = M.decode_frame(M.split_message(N.encode_frame(number, poses, ts, version=version))[1], version)
    assert f.frame_number == number and f.timestamp == ts
    assert sorted(f.rigid_bodies) == sorted(b.id for b in poses)
    for b in poses:
        rb = f.rigid_bodies[b.id]
        assert rb.valid == b.valid
        assert np.allclose(rb.position, b.position, atol=1e-3 * (1 + np.abs(b.position)))  # float32 metres
        if b.valid:
            assert quat_angle(rb.quaternion, b.quaternion) < 1e-3


def test_truncated_frames_raise() -> None:
    raw = _hand_frame_41()
    payload = raw[4:]
    for cut in range(0, len(payload) - 6, 7):
        with pytest.raises(M.NatNetDecodeError):
            M.decode_frame(payload[:cut], (4, 1))
    with pytest.raises(M.NatNetDecodeError):
        M.split_message(raw[:-1])  # size field promises more


def test_server_info_and_connect_layout() -> None:
    raw = N.encode_server_info(natnet_version=(4, 1, 0, 0), clock_frequency=10_000_000)
    mid, payload = M.split_message(raw)
    assert mid == M.NAT_SERVERINFO and len(payload) == 256 + 4 + 4 + 8 + 2 + 1 + 4
    info = M.decode_server_info(payload)
    assert (info.application, info.natnet_version, info.clock_frequency) == ("Motive", (4, 1, 0, 0), 10_000_000)
    c = M.encode_connect((4, 1))
    assert struct.unpack_from("<HH", c) == (M.NAT_CONNECT, 271) and c[4:8] == b"Ping" and c[269:273] == bytes([4, 1, 0, 0])


# -- streaming ------------------------------------------------------------------

TRUE_Q = {1: np.array([1.0, 0.0, 0.0, 0.0]), 2: quat_from_axis_angle([0.0, 1.0, 0.0], 0.3)}


def _static_source() -> list[BodyPose]:
    return [BodyPose(1, np.array([10.0, 900.0, 5.0]), TRUE_Q[1]), BodyPose(2, np.array([10.0, 960.0, 5.0]), TRUE_Q[2])]


@pytest.fixture
def server(request) -> Iterator[NatNetServer]:
    imp = getattr(request, "param", QUIET)
    s = NatNetServer(_static_source, rate=300.0, imperfections=imp, seed=3)
    s.start()
    try:
        yield s
    finally:
        s.stop()


@pytest.fixture
def client(server: NatNetServer) -> Iterator[M.NatNetClient]:
    c = M.NatNetClient(server.address, lost_after=0.1, connect_timeout=2.0)
    c.open()
    try:
        yield c
    finally:
        c.close()


def test_client_receives_frames(server: NatNetServer, client: M.NatNetClient) -> None:
    assert client.server_info is not None and client.server_info.natnet_version[:2] == (4, 1)
    assert not server.address.endswith(":1510")
    first = client.wait_frame(timeout=1.0)
    frames = [client.wait_frame(timeout=1.0) for _ in range(30)]
    numbers = [f.frame_number for f in [first, *frames]]
    assert all(b > a for a, b in zip(numbers, numbers[1:]))
    f = client.wait_valid((1, 2), timeout=1.0)
    assert client.valid_frame().frame_number >= f.frame_number  # fresh: no MocapLost
    for i in (1, 2):
        assert quat_angle(f.rigid_bodies[i].quaternion, TRUE_Q[i]) < 1e-6
    # Motive's clock: timestamps advance at 1/rate per frame number
    dt = (frames[-1].timestamp - first.timestamp) / (frames[-1].frame_number - first.frame_number)
    assert abs(dt - 1 / 300) < 0.5 / 300
    assert len(server.clients) == 1
    client.close()
    time.sleep(0.05)
    assert server.clients == []


def test_mocap_outage_raises_mocap_lost(server: NatNetServer, client: M.NatNetClient) -> None:
    client.wait_valid((1, 2), timeout=1.0)
    server.pause(0.6)
    time.sleep(0.15)
    with pytest.raises(M.MocapLost, match="last tracked"):
        client.valid_frame()
    with pytest.raises(M.MocapLost):
        client.wait_frame(timeout=0.05)
    time.sleep(0.6)
    assert client.wait_frame(timeout=1.0).valid()
    assert client.wait_valid((1, 2), timeout=1.0).valid()


def test_tracking_lost_raises_only_for_the_lost_body(server: NatNetServer, client: M.NatNetClient) -> None:
    client.wait_valid((1, 2), timeout=1.0)
    server.lose_tracking(2, 10_000)
    time.sleep(0.2)
    f = client.wait_frame(timeout=1.0)
    assert f.rigid_bodies[1].valid and not f.rigid_bodies[2].valid
    with pytest.raises(M.MocapLost):
        client.valid_frame()
    assert client.wait_valid((1,), timeout=1.0).rigid_bodies[1].valid


@pytest.mark.parametrize("server", [MocapImperfections(rotation_noise=0.002, position_noise=0.1, drop=0.2, loss_rate=0.02)], indirect=True)
def test_noise_dropouts_and_tracking_loss(server: NatNetServer, client: M.NatNetClient) -> None:
    frames = []
    while len(frames) < 400:
        frames.append(client.wait_frame(timeout=1.0))
    angles = [quat_angle(f.rigid_bodies[1].quaternion, TRUE_Q[1]) for f in frames if f.rigid_bodies[1].valid]
    # rotation-vector components ~ N(0, s): the angle is Maxwell distributed, mean 2 s sqrt(2/pi)
    assert np.mean(angles) == pytest.approx(2 * 0.002 * np.sqrt(2 / np.pi), rel=0.15)
    span = frames[-1].frame_number - frames[0].frame_number + 1
    assert 0.1 < client.stats.missed_frames / span < 0.3
    invalid = [f for f in frames if not f.valid()]
    assert invalid, "tracking-lost frames expected"
    for f in invalid:
        for rb in f.rigid_bodies.values():
            if not rb.valid:
                assert not np.any(rb.quaternion) and not np.any(rb.position)


def test_no_server_is_a_clear_error() -> None:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    addr = "127.0.0.1:%d" % s.getsockname()[1]  # bound but silent
    try:
        t0 = time.monotonic()
        with pytest.raises(M.MocapError, match="no NatNet server answered"):
            M.NatNetClient(addr, connect_timeout=0.3).open()
        assert time.monotonic() - t0 < 2.0
    finally:
        s.close()


def test_bad_address() -> None:
    with pytest.raises(ValueError, match="port 'x'"):
        M.NatNetClient("127.0.0.1:x")


# -- the rig: servo motion shows up in mocap ------------------------------------------


def test_rig_mocap_sees_the_servos_move() -> None:
    from spm_mechanism import sim
    from spm_mechanism.hardware.servo import ServoPair
    from spm_mechanism.plants.plant import Plant, PlantErrors

    plant = Plant(PlantErrors.typical(seed=2), seed=2)
    with sim.start(plant=plant, seed=2, imperfections=MocapImperfections(drop=0.0, loss_rate=0.0)) as rig:
        T = rig.truth
        R_cm, R_pm = quat_to_matrix(T["q_chassis_marker"]), quat_to_matrix(T["q_plate_marker"])
        with ServoPair(rig.port, latency_timer_ms=1.0) as sp, M.NatNetClient(rig.mocap_address) as mc:
            sp.configure("position", profile_velocity=2.0)
            sp.enable()
            for goal in [(0.0, 0.0), (0.35, -0.25)]:
                sp.write_positions(*goal)
                deadline = time.monotonic() + 3.0
                while time.monotonic() < deadline and not np.allclose(sp.read_state()[0], goal, atol=1e-3):
                    time.sleep(0.01)
                time.sleep(0.05)
                f = mc.wait_frame(timeout=1.0)
                assert f.valid()
                Rc = quat_to_matrix(f.rigid_bodies[1].quaternion)
                Rp = quat_to_matrix(f.rigid_bodies[2].quaternion)
                measured = R_cm @ Rc.T @ Rp @ R_pm.T  # the plate in the chassis frame
                truth = plant.plate_rotation(*rig.bus.angles())
                noise = plant.errors.mocap_noise
                assert quat_angle(quat_from_matrix(measured), quat_from_matrix(truth)) < 6 * noise + 1e-4
                # Motive's world is Y up: the chassis z axis points along world +Y
                R_wc = quat_to_matrix(T["q_world_chassis"])
                assert (R_wc @ [0, 0, 1])[1] > 0.99
            assert set(T) >= {"q_world_chassis", "chassis_origin_mm", "q_chassis_marker", "q_plate_marker", "servo_zero_offsets"}
            assert np.allclose(T["servo_zero_offsets"], plant.errors.servo_zero_offsets)


def test_rig_geometry_is_seeded() -> None:
    from spm_mechanism.plants.plant import Plant, PlantErrors
    from spm_mechanism.sim.harness import rig_geometry

    p = Plant(PlantErrors.none())
    a, b, c = rig_geometry(p, 1), rig_geometry(p, 1), rig_geometry(p, 2)
    assert np.array_equal(a["q_plate_marker"], b["q_plate_marker"])
    assert not np.allclose(a["q_world_chassis"], c["q_world_chassis"])
    # marker frames are near the world axes, as Motive makes them at creation
    R_wc = quat_to_matrix(a["q_world_chassis"])
    assert quat_angle(quat_from_matrix(R_wc @ quat_to_matrix(a["q_chassis_marker"])), [1, 0, 0, 0]) < np.radians(4.01)
    q_plate_home = quat_mul(quat_from_matrix(R_wc @ p.plate_rotation(0.0, 0.0)), a["q_plate_marker"])
    assert quat_angle(q_plate_home, [1, 0, 0, 0]) < np.radians(4.01)


def test_latency_delays_every_frame() -> None:
    with NatNetServer(_static_source, imperfections=MocapImperfections(drop=0.0, loss_rate=0.0, latency=0.2)) as s:
        with M.NatNetClient(s.address) as c:
            t0 = time.monotonic()
            first = c.wait_frame(timeout=2.0)
            assert first.received - t0 >= 0.19  # nothing arrives before the latency has passed
            time.sleep(0.1)
            # the newest frame shown is ~0.2 s old: Motive's clock is ahead of it by the latency
            assert s.frame_number - c.latest().frame_number >= 0.15 * s.rate
