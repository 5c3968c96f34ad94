"""The virtual servo bus answers the official dynamixel-sdk as XM430 servos do.

The SDK's PortHandler busy-polls the port, which in one process with the bus
thread makes every reply wait for the interpreter's thread switch; the tests use
the driver's PortHandler subclass (same SDK, a select() while waiting) except for
one test that shows the unmodified PortHandler works too.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import dynamixel_sdk as sdk
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spm_mechanism.hardware import protocol as P
from spm_mechanism.hardware.servo_link import _make_port
from spm_mechanism.sim import Faults, VirtualServoBus
from spm_mechanism.sim.servo_dynamics import linear_response
from spm_mechanism.sim.servo_model import TICKS_S2_PER_ACC_UNIT, TICKS_S_PER_VEL_UNIT, XM430

#: How far from its goal the friction holds a servo at the default Position P Gain (ticks, about 2).
DEADBAND_TICKS = linear_response(800).deadband / P.RAD_PER_TICK


# Packet timeout 2 x 16 ms + 100 ms: a loaded 2-core machine can stall the bus
# thread for tens of ms, which must not read as a missing reply.
TIMEOUT_MS = 2 * 16.0 + 100.0


@pytest.fixture
def port(bus: VirtualServoBus) -> Iterator[sdk.PortHandler]:
    ph = _make_port(bus.port, latency_timer_ms=16.0, timeout_margin_ms=100.0)
    assert ph.openPort() and ph.setBaudRate(1_000_000)
    try:
        yield ph
    finally:
        ph.closePort()


PH = sdk.PacketHandler(2.0)


def test_unmodified_sdk_port_handler(bus: VirtualServoBus) -> None:
    ph = sdk.PortHandler(bus.port)
    assert ph.openPort() and ph.setBaudRate(1_000_000)
    try:
        assert PH.ping(ph, 1)[:2] == (P.XM430_MODEL_NUMBER, sdk.COMM_SUCCESS)
        assert PH.write1ByteTxRx(ph, 2, P.ADDR_LED, 1) == (sdk.COMM_SUCCESS, 0)
        assert PH.read1ByteTxRx(ph, 2, P.ADDR_LED) == (1, sdk.COMM_SUCCESS, 0)
    finally:
        ph.closePort()


def test_ping_reports_model_1020_and_unknown_ids_time_out(port: sdk.PortHandler) -> None:
    for dxl_id in (1, 2):
        model, result, error = PH.ping(port, dxl_id)
        assert (model, result, error) == (P.XM430_MODEL_NUMBER, sdk.COMM_SUCCESS, 0)
    _, result, _ = PH.ping(port, 3)
    assert result == sdk.COMM_RX_TIMEOUT


def test_broadcast_ping_finds_both(port: sdk.PortHandler) -> None:
    found, result = PH.broadcastPing(port)
    assert result == sdk.COMM_SUCCESS
    assert {i: v[0] for i, v in found.items()} == {1: 1020, 2: 1020}


def test_read_write_and_error_codes(port: sdk.PortHandler) -> None:
    assert PH.write1ByteTxRx(port, 1, P.ADDR_LED, 1) == (sdk.COMM_SUCCESS, 0)
    assert PH.read1ByteTxRx(port, 1, P.ADDR_LED) == (1, sdk.COMM_SUCCESS, 0)
    # read-only item
    assert PH.write4ByteTxRx(port, 1, P.ADDR_PRESENT_POSITION, 5) == (sdk.COMM_SUCCESS, P.ERR_ACCESS)
    # value outside the item's range
    assert PH.write1ByteTxRx(port, 1, P.ADDR_OPERATING_MODE, 2) == (sdk.COMM_SUCCESS, P.ERR_DATA_RANGE)
    # EEPROM: writable with torque off, refused with torque on
    assert PH.write1ByteTxRx(port, 1, P.ADDR_OPERATING_MODE, P.OPERATING_MODE_VELOCITY) == (sdk.COMM_SUCCESS, 0)
    assert PH.write1ByteTxRx(port, 1, P.ADDR_TORQUE_ENABLE, 1) == (sdk.COMM_SUCCESS, 0)
    assert PH.write1ByteTxRx(port, 1, P.ADDR_OPERATING_MODE, P.OPERATING_MODE_POSITION) == (sdk.COMM_SUCCESS, P.ERR_ACCESS)
    assert PH.read1ByteTxRx(port, 1, P.ADDR_OPERATING_MODE)[0] == P.OPERATING_MODE_VELOCITY
    # goal velocity beyond Velocity Limit
    vlim, _, _ = PH.read4ByteTxRx(port, 1, P.ADDR_VELOCITY_LIMIT)
    assert PH.write4ByteTxRx(port, 1, P.ADDR_GOAL_VELOCITY, vlim + 1) == (sdk.COMM_SUCCESS, P.ERR_DATA_LIMIT)
    # reading past the table
    _, result, error = PH.readTxRx(port, 1, 250, 10)
    assert (result, error) == (sdk.COMM_SUCCESS, P.ERR_DATA_RANGE)


def test_goal_position_outside_position_limits_is_refused(port: sdk.PortHandler) -> None:
    assert PH.write4ByteTxRx(port, 2, P.ADDR_MAX_POSITION_LIMIT, 3000) == (sdk.COMM_SUCCESS, 0)
    assert PH.write4ByteTxRx(port, 2, P.ADDR_GOAL_POSITION, 3001) == (sdk.COMM_SUCCESS, P.ERR_DATA_LIMIT)
    assert PH.write4ByteTxRx(port, 2, P.ADDR_GOAL_POSITION, 2999) == (sdk.COMM_SUCCESS, 0)


def test_sync_write_sync_read_and_bulk_read(bus: VirtualServoBus, port: sdk.PortHandler) -> None:
    for i in (1, 2):
        PH.write1ByteTxRx(port, i, P.ADDR_RETURN_DELAY_TIME, 0)
        PH.write1ByteTxRx(port, i, P.ADDR_TORQUE_ENABLE, 1)
    sw = sdk.GroupSyncWrite(port, PH, P.ADDR_GOAL_POSITION, 4)
    goals = {1: 2500, 2: 1700}
    for i, g in goals.items():
        assert sw.addParam(i, list(P.u32(g)))
    assert sw.txPacket() == sdk.COMM_SUCCESS
    sr = sdk.GroupSyncRead(port, PH, P.ADDR_GOAL_POSITION, 4)
    for i in goals:
        sr.addParam(i)
    assert sr.txRxPacket() == sdk.COMM_SUCCESS
    assert {i: sr.getData(i, P.ADDR_GOAL_POSITION, 4) for i in goals} == goals
    assert bus.stats.goal_position_range == {1: (2500, 2500), 2: (1700, 1700)}
    # the servos move there (no profile: as fast as the motor goes) and stop within the friction's deadband
    near = DEADBAND_TICKS + 0.5
    deadline = time.monotonic() + 5.0
    sp = sdk.GroupSyncRead(port, PH, P.ADDR_PRESENT_POSITION, 4)
    for i in goals:
        sp.addParam(i)
    while time.monotonic() < deadline:
        assert sp.txRxPacket() == sdk.COMM_SUCCESS
        if all(abs(P.signed32(sp.getData(i, P.ADDR_PRESENT_POSITION, 4)) - g) <= near for i, g in goals.items()):
            break
        time.sleep(0.02)
    assert all(abs(P.signed32(sp.getData(i, P.ADDR_PRESENT_POSITION, 4)) - g) <= near for i, g in goals.items())
    time.sleep(0.2)  # settled
    br = sdk.GroupBulkRead(port, PH)
    assert br.addParam(1, P.ADDR_PRESENT_POSITION, 4) and br.addParam(2, P.ADDR_MOVING, 1)
    assert br.txRxPacket() == sdk.COMM_SUCCESS
    assert abs(P.signed32(br.getData(1, P.ADDR_PRESENT_POSITION, 4)) - 2500) <= near
    assert br.getData(2, P.ADDR_MOVING, 1) == 0


def test_reboot_turns_torque_off_and_keeps_eeprom(port: sdk.PortHandler) -> None:
    PH.write1ByteTxRx(port, 1, P.ADDR_OPERATING_MODE, P.OPERATING_MODE_VELOCITY)
    PH.write1ByteTxRx(port, 1, P.ADDR_TORQUE_ENABLE, 1)
    assert PH.reboot(port, 1) == (sdk.COMM_SUCCESS, 0)
    assert PH.read1ByteTxRx(port, 1, P.ADDR_TORQUE_ENABLE)[0] == 0
    assert PH.read1ByteTxRx(port, 1, P.ADDR_OPERATING_MODE)[0] == P.OPERATING_MODE_VELOCITY


def test_status_return_level_1_answers_reads_only(port: sdk.PortHandler) -> None:
    assert PH.write1ByteTxOnly(port, 2, P.ADDR_STATUS_RETURN_LEVEL, 1) == sdk.COMM_SUCCESS
    assert PH.write1ByteTxRx(port, 2, P.ADDR_LED, 1)[0] == sdk.COMM_RX_TIMEOUT
    assert PH.read1ByteTxRx(port, 2, P.ADDR_LED) == (1, sdk.COMM_SUCCESS, 0)


def test_reg_write_takes_effect_on_action(port: sdk.PortHandler) -> None:
    assert PH.regWriteTxRx(port, 1, P.ADDR_LED, 1, [1]) == (sdk.COMM_SUCCESS, 0)
    assert PH.read1ByteTxRx(port, 1, P.ADDR_LED)[0] == 0
    PH.action(port, sdk.BROADCAST_ID)
    assert PH.read1ByteTxRx(port, 1, P.ADDR_LED)[0] == 1


def test_instruction_crc_error_gets_crc_error_status(bus: VirtualServoBus) -> None:
    bad = bytearray(P.encode_instruction(1, P.INST_PING))
    bad[-2] ^= 0x01
    (_, reply), = bus.handle(bytes(bad))
    pkt = P.decode_packet(reply)
    assert (pkt.id, pkt.error) == (1, P.ERR_CRC)
    assert bus.stats.crc_errors_received == 1


def test_faults_drop_and_corrupt_are_seen_by_the_sdk(bus: VirtualServoBus, port: sdk.PortHandler) -> None:
    bus.faults = Faults(drop=1.0)
    assert PH.read1ByteTxRx(port, 1, P.ADDR_LED)[1] == sdk.COMM_RX_TIMEOUT
    bus.faults = Faults(corrupt=1.0)
    assert PH.read1ByteTxRx(port, 1, P.ADDR_LED)[1] == sdk.COMM_RX_CORRUPT
    s = bus.stats
    assert (s.dropped, s.corrupted, s.faulted_instructions) == (1, 1, 2)


def test_late_replies(bus: VirtualServoBus, port: sdk.PortHandler) -> None:
    # a reply 20 ms late still makes it within the port's timeout, one 0.3 s late does not
    bus.faults = Faults(late=1.0, late_delay=0.02)
    t0 = time.perf_counter()
    assert PH.read1ByteTxRx(port, 1, P.ADDR_LED) == (0, sdk.COMM_SUCCESS, 0)
    assert time.perf_counter() - t0 >= 0.02
    bus.faults = Faults(late=1.0, late_delay=0.3)
    assert 0.3 > TIMEOUT_MS / 1000
    assert PH.read1ByteTxRx(port, 1, P.ADDR_LED)[1] == sdk.COMM_RX_TIMEOUT
    assert bus.stats.late == 2
    time.sleep(0.3)
    bus.faults = Faults()
    assert PH.read1ByteTxRx(port, 1, P.ADDR_LED) == (0, sdk.COMM_SUCCESS, 0)  # the stale reply was flushed


def test_fault_sequence_is_seeded() -> None:
    def run(seed: int) -> list[int]:
        b = VirtualServoBus(faults=Faults(drop=0.3, corrupt=0.2, seed=seed))
        return [len(b.handle(P.encode_instruction(1, P.INST_PING))) for _ in range(50)]

    assert run(4) == run(4)
    assert run(4) != run(5)


def test_overload_sets_alert_and_turns_torque_off(bus: VirtualServoBus, port: sdk.PortHandler) -> None:
    bus.faults = Faults(overload_after=3)
    assert PH.write1ByteTxRx(port, 1, P.ADDR_TORQUE_ENABLE, 1) == (sdk.COMM_SUCCESS, 0)  # status packet 1
    assert PH.read1ByteTxRx(port, 1, P.ADDR_LED)[2] == 0  # 2
    assert PH.read1ByteTxRx(port, 1, P.ADDR_LED)[2] == 0  # 3: the overload latches after it
    _, _, error = PH.read1ByteTxRx(port, 1, P.ADDR_LED)
    assert error & P.ERR_ALERT
    assert PH.read1ByteTxRx(port, 1, P.ADDR_HARDWARE_ERROR_STATUS)[0] == P.HW_OVERLOAD
    assert PH.read1ByteTxRx(port, 1, P.ADDR_TORQUE_ENABLE)[0] == 0
    assert PH.read1ByteTxRx(port, 2, P.ADDR_LED)[2] == 0  # the other servo is fine
    bus.faults = Faults()
    PH.reboot(port, 1)
    assert PH.read1ByteTxRx(port, 1, P.ADDR_HARDWARE_ERROR_STATUS) == (0, sdk.COMM_SUCCESS, 0)


# -- the motion model, clock-free --------------------------------------------


def _servo(mode: int, pv: int, pa: int, start: float = 0.0) -> XM430:
    s = XM430(1, start)
    assert s.write(P.ADDR_OPERATING_MODE, bytes([mode])) == 0
    assert s.write(P.ADDR_PROFILE_VELOCITY, P.u32(pv)) == 0
    assert s.write(P.ADDR_PROFILE_ACCELERATION, P.u32(pa)) == 0
    assert s.write(P.ADDR_TORQUE_ENABLE, bytes([1])) == 0
    return s


@settings(max_examples=30, deadline=None)
@given(st.integers(500, 3500), st.integers(5, 200), st.integers(5, 300), st.floats(-1.0, 1.0))
def test_position_profile_respects_limits_and_arrives(goal: int, pv: int, pa: int, start: float) -> None:
    # the profile (the desired trajectory, Position/Velocity Trajectory) keeps within Profile Velocity and
    # Acceleration; the shaft follows it behind its loop's lag and stops within the friction's deadband of the goal
    s = _servo(P.OPERATING_MODE_POSITION, pv, pa, start)
    assert s.write(P.ADDR_GOAL_POSITION, P.u32(goal)) == 0
    vmax, amax = pv * TICKS_S_PER_VEL_UNIT, pa * TICKS_S2_PER_ACC_UNIT
    dt = 0.002
    dist = abs(goal - s.position)
    t_bound = dist / vmax + 2 * vmax / amax + 2 * math.sqrt(dist / amax) + 0.5
    prev_v, t = 0.0, 0.0
    while t < t_bound:
        s.advance(dt)
        t += dt
        v = s.drive.traj_velocity
        assert abs(v) <= vmax * (1 + 1e-9)
        assert abs(v - prev_v) <= amax * dt * (1 + 1e-9) + 1e-9 or v == 0.0  # the last step of an arrival is tiny
        prev_v = v
    assert s.drive.traj_position == goal
    assert abs(s.position - goal) <= DEADBAND_TICKS + 0.5
    x = s.position
    for _ in range(50):
        s.advance(dt)  # it stays
    assert s.position == x and s.velocity == 0.0


@settings(max_examples=20, deadline=None)
@given(st.integers(-150, 150).filter(lambda v: abs(v) >= 10), st.integers(10, 300))
def test_velocity_mode_ramps_to_the_goal_velocity(goal_v: int, pa: int) -> None:
    # the desired velocity ramps at Profile Acceleration; the velocity PI brings the shaft to it (its integral winds
    # up the volts friction and back-EMF take: under 2 s with the defaults 100/1920)
    s = _servo(P.OPERATING_MODE_VELOCITY, 0, pa)
    assert s.write(P.ADDR_GOAL_VELOCITY, P.u32(goal_v)) == 0
    target, amax = goal_v * TICKS_S_PER_VEL_UNIT, pa * TICKS_S2_PER_ACC_UNIT
    ramp = abs(target) / amax
    s.advance(0.5 * ramp)
    assert s.drive.traj_velocity == pytest.approx(0.5 * target, rel=0.02, abs=amax * 2e-3)
    s.advance(0.5 * ramp + 2.0)
    assert s.drive.traj_velocity == target
    assert abs(s.present_velocity_units() - goal_v) <= 1
    x0 = s.position
    s.advance(0.5)
    assert math.isclose(s.position - x0, 0.5 * target, rel_tol=0.02)


def test_torque_off_lets_the_shaft_coast_to_a_stop_and_stay() -> None:
    s = _servo(P.OPERATING_MODE_VELOCITY, 0, 0)
    s.write(P.ADDR_GOAL_VELOCITY, P.u32(100))
    s.advance(0.5)
    v0 = s.velocity
    s.write(P.ADDR_TORQUE_ENABLE, bytes([0]))
    speeds = []
    for _ in range(100):
        s.advance(0.01)
        speeds.append(s.velocity)
    # no current flows (the bridge is off): friction alone slows it, and holds it once it stops
    assert 0 < speeds[0] < v0 and all(b <= a for a, b in zip(speeds, speeds[1:])) and speeds[-1] == 0.0
    x = s.position
    s.advance(1.0)
    assert s.position == x and s.present_velocity_units() == 0 and s.present_current_units() == 0


def test_bus_angles_follow_the_motion(bus: VirtualServoBus, port: sdk.PortHandler) -> None:
    PH.write1ByteTxRx(port, 2, P.ADDR_OPERATING_MODE, P.OPERATING_MODE_VELOCITY)
    PH.write1ByteTxRx(port, 2, P.ADDR_TORQUE_ENABLE, 1)
    a0 = bus.angles()[1]
    PH.write4ByteTxRx(port, 2, P.ADDR_GOAL_VELOCITY, 40)  # ~0.96 rad/s
    time.sleep(0.2)
    assert bus.angles()[1] > a0 + 0.05
    pos, result, _ = PH.read4ByteTxRx(port, 2, P.ADDR_PRESENT_POSITION)
    assert result == sdk.COMM_SUCCESS
    assert abs(P.ticks_to_rad(P.signed32(pos)) - bus.angles()[1]) < 0.1


# -- the command line ---------------------------------------------------------------


def test_cli_sim_up_then_servo_scan() -> None:
    import json
    import subprocess
    import sys

    up = subprocess.Popen(
        [sys.executable, "-c", "from spm_mechanism.cli import main; main()", "sim", "up", "--duration", "20"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        info = json.loads(up.stdout.readline())
        assert info["mocap"].startswith("127.0.0.1:")
        scan = subprocess.run(
            [sys.executable, "-c", "from spm_mechanism.cli import main; main()", "servo", "scan", "--port", info["port"], "--latency-ms", "1"],
            capture_output=True, text=True, timeout=30,
        )  # fmt: skip
        assert scan.returncode == 0, scan.stderr
        rows = [line.split() for line in scan.stdout.splitlines()[1:]]
        assert [(r[0], r[1], r[2]) for r in rows] == [("1", "1020", "XM430-W350"), ("2", "1020", "XM430-W350")]
    finally:
        up.terminate()
        up.wait(timeout=10)
    assert up.returncode == 0


def test_cli_errors_are_one_line_exit_2(tmp_path) -> None:
    from typer.testing import CliRunner

    from spm_mechanism.cli import app

    runner = CliRunner()
    r = runner.invoke(app, ["servo", "scan", "--port", str(tmp_path / "no-such-tty")])
    assert r.exit_code == 2 and "no-such-tty" in r.output and "Traceback" not in r.output
    r = runner.invoke(app, ["sim", "up", "--drop", "0.7", "--corrupt", "0.5"])
    assert r.exit_code == 2 and "sum to 1.2" in r.output and "Traceback" not in r.output


@pytest.mark.parametrize(
    "kw,match",
    [({"drop": 1.5}, "drop=1.5"), ({"drop": 0.6, "late": 0.6}, "sum to 1.2"), ({"overload_after": -1}, "overload_after=-1")],
)
def test_bad_faults_name_the_number(kw, match) -> None:
    with pytest.raises(ValueError, match=match):
        Faults(**kw)


def test_bad_bus_ids() -> None:
    with pytest.raises(ValueError, match=r"\(1, 1\)"):
        VirtualServoBus(ids=(1, 1))


def test_wire_timing_takes_the_bytes_time_at_the_baud_rate() -> None:
    with VirtualServoBus(wire_timing=True) as b:
        ph = _make_port(b.port, latency_timer_ms=16.0, timeout_margin_ms=100.0)
        assert ph.openPort() and ph.setBaudRate(1_000_000)
        try:
            for i in (1, 2):
                PH.write1ByteTxRx(ph, i, P.ADDR_RETURN_DELAY_TIME, 0)
            sr = sdk.GroupSyncRead(ph, PH, P.ADDR_PRESENT_VELOCITY, 8)
            sr.addParam(1)
            sr.addParam(2)
            t0 = time.perf_counter()
            for _ in range(20):
                assert sr.txRxPacket() == sdk.COMM_SUCCESS
            per = (time.perf_counter() - t0) / 20
        finally:
            ph.closePort()
    # 16-byte instruction and two 19-byte status packets, 10 bits a byte at 1 Mbit/s
    assert per >= (16 + 2 * 19) * 10e-6


@settings(max_examples=60, deadline=None)
@given(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(0.0, 0.2), st.sampled_from([None, "step:0,30,-20,10"]))
def test_loaded_plant_one_pose_path_equals_the_vectorised_one(t1: float, t2: float, mass: float, dist: str | None) -> None:
    from spm_mechanism.plants.plant import Plant, PlantErrors
    from spm_mechanism.sim.payload import Disturbance, LoadedPlant

    d = None if dist is None else Disturbance.parse(dist)
    lp = LoadedPlant(Plant(PlantErrors.typical(3), seed=3), mass, (20.0, -5.0, 15.0), (0.0, -9.81, 0.0),
                     disturbance=d, clock=lambda: 1.0)  # fmt: skip
    assert np.allclose(lp.plate_rotation(t1, t2), lp._vectorised(t1, t2), atol=1e-12)
