"""ServoPair (on the official dynamixel-sdk) against the virtual bus, faults on."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
import warnings
from typing import Any

import numpy as np
import pytest

from spm_mechanism.hardware import protocol as P
from spm_mechanism.hardware.servo import ServoLimits, ServoPair, scan
from spm_mechanism.hardware.servo_errors import LimitError, ServoCommError, ServoError, ServoHardwareError
from spm_mechanism.hardware.servo_link import PTY_ANSWER_BUDGET_MS
from spm_mechanism.sim import Faults, VirtualServoBus
from spm_mechanism.sim.servo_dynamics import linear_response
from spm_mechanism.sim.servo_model import XM430

LIMITS = ServoLimits(lower=(-1.2, -1.0), upper=(1.0, 1.2), max_velocity=2.5)
#: A servo at rest is within this of its goal (rad): the friction's deadband at the default Position P Gain, and a tick.
NEAR = linear_response(800).deadband + P.RAD_PER_TICK
# Short timeouts so an injected drop costs ~8 ms, not the SDK's 34 ms (and yet a
# loaded 2-core machine seldom misses a real reply).
FAST = dict(latency_timer_ms=0.0, timeout_margin_ms=8.0)


def _pair(bus: VirtualServoBus, **kw) -> ServoPair:
    """A pair on the emulator with a pty's answer budget, as ``spm sim up`` gives it.

    The emulator is a thread of this process; on a loaded machine it may not answer for
    ~100 ms (9 attempts of a 10,000-cycle fault campaign timed out in a row under
    ``make test-latest``).  A test that counts attempts passes ``answer_budget_ms=0``.
    """
    return ServoPair(bus.port, limits=LIMITS, **{**FAST, "answer_budget_ms": PTY_ANSWER_BUDGET_MS, **kw})


def _torques(bus: VirtualServoBus) -> list[int]:
    return [s.mem[P.ADDR_TORQUE_ENABLE] for s in bus.servos.values()]


def test_open_configure_move_and_read(bus: VirtualServoBus) -> None:
    with _pair(bus) as sp:
        sp.configure("position", profile_velocity=2.0, profile_acceleration=40.0)
        for s in bus.servos.values():
            assert s.mem[P.ADDR_RETURN_DELAY_TIME] == 0
            assert s.mem[P.ADDR_OPERATING_MODE] == P.OPERATING_MODE_POSITION
            assert s.value(P.ADDR_MIN_POSITION_LIMIT) >= P.rad_to_ticks(-1.2)
        sp.enable()
        assert _torques(bus) == [1, 1]
        sp.write_positions(0.3, -0.2)
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            pos, vel = sp.read_state()
            assert np.all(np.abs(vel) <= 2.0 + 0.05)  # profile velocity respected
            if np.allclose(pos, [0.3, -0.2], atol=NEAR):
                break
            time.sleep(0.01)
        assert np.allclose(pos, [0.3, -0.2], atol=NEAR)  # within the friction's deadband (sim.servo_dynamics)
        assert np.allclose(pos, bus.angles(), atol=P.RAD_PER_TICK)
    assert _torques(bus) == [0, 0]


def test_reconfigure_with_torque_on(bus: VirtualServoBus) -> None:
    with _pair(bus) as sp:
        sp.configure("position")
        sp.enable()
        sp.configure("velocity")  # EEPROM writes: torque must go off first
        assert [s.mem[P.ADDR_OPERATING_MODE] for s in bus.servos.values()] == [P.OPERATING_MODE_VELOCITY] * 2
        assert _torques(bus) == [0, 0]


def test_position_p_gain_is_written_for_the_run_and_the_servos_own_put_back(bus: VirtualServoBus) -> None:
    bus.servos[2]._set(P.ADDR_POSITION_P_GAIN, 1000)  # one servo tuned by hand beforehand: that value comes back
    own = [bus.servos[i].value(P.ADDR_POSITION_P_GAIN) for i in (1, 2)]
    assert own == [800, 1000]
    with _pair(bus, position_p_gain=1600) as sp:
        sp.configure("position")
        sp.enable()
        assert [bus.servos[i].value(P.ADDR_POSITION_P_GAIN) for i in (1, 2)] == [1600, 1600]
        sp.configure("position")  # configured again: the servos' own gains are still the ones remembered
        sp.write_positions(0.1, -0.1)
    assert [bus.servos[i].value(P.ADDR_POSITION_P_GAIN) for i in (1, 2)] == own
    with _pair(bus) as sp:  # without the option nothing is written
        sp.configure("position")
        assert [bus.servos[i].value(P.ADDR_POSITION_P_GAIN) for i in (1, 2)] == own
    for bad in (-1, 16384, 1.5):
        with pytest.raises(ValueError, match="position_p_gain"):
            ServoPair(bus.port, limits=LIMITS, position_p_gain=bad)  # type: ignore[arg-type]


def test_wrong_model_is_refused(bus: VirtualServoBus) -> None:
    bus.servos[2].mem[0:2] = (1060).to_bytes(2, "little")
    with pytest.raises(ServoError, match="id 2 .* model 1060"):
        _pair(bus).open()


def test_missing_servo_exhausts_the_retry_budget(bus: VirtualServoBus) -> None:
    with pytest.raises(ServoCommError, match="ping id 3"):
        ServoPair(bus.port, ids=(1, 3), limits=LIMITS, max_retries=2, **FAST).open()


def test_goals_outside_limits_never_reach_the_bus(bus: VirtualServoBus) -> None:
    with _pair(bus) as sp:
        sp.configure("position")
        sp.enable()
        before = bus.stats.instructions
        for goal in [(1.01, 0.0), (0.0, -1.01), (-1.3, 1.3), (math.nan, 0.0), (0.0, math.inf)]:
            with pytest.raises(LimitError):
                sp.write_positions(*goal)
        assert bus.stats.instructions == before
        assert sp.stats.refused == 5
        assert bus.stats.goal_position_range == {}


def test_velocity_is_capped_and_stopped_at_the_limits(bus: VirtualServoBus) -> None:
    with _pair(bus) as sp:
        sp.configure("velocity")
        sp.enable()
        sp.write_velocities(10.0, -10.0)
        sp.read_state()  # a round trip: the bus has handled the (unanswered) sync-write
        cap_units = LIMITS.max_velocity / P.RAD_S_PER_VELOCITY_UNIT
        assert max(bus.stats.max_abs_goal_velocity.values()) <= cap_units
        assert [bus.servos[i].value(P.ADDR_GOAL_VELOCITY) for i in (1, 2)] == [math.floor(cap_units), -math.floor(cap_units)]
        assert sp.stats.capped == 2
        # servo 1 beyond its upper limit: outward velocity is zeroed, inward is allowed
        sp.write_velocities(0.0, 0.0)
        bus.servos[1].position = P.rad_to_ticks(1.05)
        sp.read_state()
        sp.write_velocities(1.0, 1.0)
        sp.read_state()
        assert bus.servos[1].value(P.ADDR_GOAL_VELOCITY) == 0
        assert bus.servos[2].value(P.ADDR_GOAL_VELOCITY) > 0
        sp.write_velocities(-1.0, 0.0)
        sp.read_state()
        assert bus.servos[1].value(P.ADDR_GOAL_VELOCITY) < 0
        with pytest.raises(ServoError, match="position mode"):
            sp.write_positions(0.0, 0.0)


def test_torque_off_on_exception(bus: VirtualServoBus) -> None:
    with pytest.raises(RuntimeError, match="boom"):
        with _pair(bus) as sp:
            sp.configure("velocity")
            sp.enable()
            assert _torques(bus) == [1, 1]
            raise RuntimeError("boom")
    assert _torques(bus) == [0, 0]


def test_torque_off_on_sigint(bus: VirtualServoBus) -> None:
    with pytest.raises(KeyboardInterrupt):
        with _pair(bus) as sp:
            sp.configure("velocity")
            sp.enable()
            sp.write_velocities(0.5, 0.5)
            os.kill(os.getpid(), signal.SIGINT)
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline:  # Ctrl-C lands in the middle of the loop
                sp.read_state()
                sp.write_velocities(0.5, 0.5)
    assert _torques(bus) == [0, 0]


def test_alert_bit_reads_hardware_error_and_stops(bus: VirtualServoBus) -> None:
    with _pair(bus) as sp:
        sp.configure("velocity")
        sp.enable()
        bus.faults = Faults(overload_after=bus.stats.status_sent + 5)
        with pytest.raises(ServoHardwareError, match="overload") as info:
            for _ in range(20):
                sp.read_state()
                sp.write_velocities(0.2, 0.2)
        assert info.value.status == {1: P.HW_OVERLOAD}
        assert _torques(bus) == [0, 0]
        bus.faults = Faults()
        sp.reboot()
        sp.read_state()  # cleared


def test_retry_budget_exhausted_raises(bus: VirtualServoBus) -> None:
    with _pair(bus, max_retries=3, answer_budget_ms=0.0) as sp:
        bus.faults = Faults(drop=1.0)
        with pytest.raises(ServoCommError, match="after 4 attempts"):
            sp.read_state()
        assert sp.stats.timeouts == 4 and sp.stats.retries == 3
        bus.faults = Faults()


def test_scan_lists_ids_and_models(bus: VirtualServoBus) -> None:
    assert scan(bus.port, latency_timer_ms=0.0) == {1: (1020, 52), 2: (1020, 52)}


def test_ten_thousand_cycles_with_faults(bus: VirtualServoBus) -> None:
    """5 % dropped and 1 % corrupted status packets: every cycle completes, every fault is counted."""
    rng = np.random.default_rng(7)
    n_cycles = 10_000
    with _pair(bus, max_retries=8) as sp:
        sp.configure("position", profile_velocity=2.0)
        sp.enable()
        bus.faults = Faults(drop=0.05, corrupt=0.01, seed=11)
        before = sp.stats
        refused_expected = retried = 0
        for _ in range(n_cycles):
            goal = rng.uniform(-1.4, 1.4, size=2)
            if LIMITS.contains(*goal):
                sp.write_positions(*goal)
            else:
                refused_expected += 1
                with pytest.raises(LimitError):
                    sp.write_positions(*goal)
            r0 = sp.stats.retries
            pos, vel = sp.read_state()
            retried += sp.stats.retries > r0
            assert np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))
        after, faults = sp.stats, bus.stats
        bus.faults = Faults()
    failures = (after.timeouts - before.timeouts) + (after.crc_errors - before.crc_errors)
    assert after.reads - before.reads == n_cycles
    assert after.other_errors == 0
    assert faults.dropped > 0.04 * n_cycles and faults.corrupted > 0.005 * n_cycles
    # Each instruction with a dropped or corrupted status costs one failed attempt,
    # except the last attempt of a retried read, whose missing status an earlier
    # attempt's may stand in for; a loaded machine may add a few genuine timeouts.
    assert failures >= faults.faulted_instructions - retried
    assert failures - faults.faulted_instructions <= 0.01 * n_cycles
    assert after.retries - before.retries == failures
    assert after.crc_errors - before.crc_errors >= faults.corrupted - (faults.dropped + faults.corrupted - faults.faulted_instructions)
    assert after.refused == refused_expected
    lo = [P.rad_to_ticks(v) for v in LIMITS.lower]
    hi = [P.rad_to_ticks(v) for v in LIMITS.upper]
    for k, dxl_id in enumerate((1, 2)):
        gmin, gmax = faults.goal_position_range[dxl_id]
        assert lo[k] <= gmin and gmax <= hi[k]


def test_configure_rewrites_eeprom_only_when_it_changes(bus: VirtualServoBus) -> None:
    written: list[int] = []
    servo = bus.servos[1]
    original = servo.write

    def spy(address: int, data: bytes) -> int:
        written.append(address)
        return original(address, data)

    servo.write = spy  # type: ignore[method-assign]
    with _pair(bus) as sp:
        sp.configure("velocity")
        first = [a for a in written if a < P.EEPROM_END]
        written.clear()
        sp.configure("velocity")
        assert first and [a for a in written if a < P.EEPROM_END] == []
        written.clear()
        sp.configure("position")
        assert [a for a in written if a < P.EEPROM_END] == [P.ADDR_OPERATING_MODE]


def test_latency_timer_is_read_from_sysfs(tmp_path) -> None:
    from spm_mechanism.hardware.servo_link import read_latency_timer

    (tmp_path / "ttyUSB0").mkdir()
    (tmp_path / "ttyUSB0" / "latency_timer").write_text("16\n")
    assert read_latency_timer("/dev/ttyUSB0", sysfs=str(tmp_path)) == 16.0
    assert read_latency_timer("/dev/ttyUSB1", sysfs=str(tmp_path)) is None


class _CountingXM430(XM430):
    """An XM430 whose Present Position is the number of state reads it has answered."""

    reads = 0

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        if address == P.ADDR_PRESENT_VELOCITY:
            self.reads += 1
        return super().read(address, length)

    def present_position_ticks(self) -> int:
        return P.CENTER_TICK + self.reads


def _busy_processes(n: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def test_virtual_bus_under_cpu_load_never_fails_nor_takes_a_stale_answer() -> None:
    """Busy processes on every core and an emulator thread that stalls past the attempt timeout.

    Every read must succeed, and every answer must be to a request of its own read
    (a late status for an earlier read would carry a count from before it started).
    """
    bus = VirtualServoBus(ids=(1, 2))
    bus.servos = {i: _CountingXM430(i, 0.0) for i in (1, 2)}
    busy = _busy_processes((os.cpu_count() or 1) + 1)
    try:
        with bus, ServoPair(bus.port, limits=LIMITS) as sp:  # the defaults: a pty's answer budget
            assert sp.answer_budget_ms > 0
            # 60 ms stalls: longer than an attempt's timeout (2 x 16 ms + 2 ms), so they are retried
            bus.faults = Faults(late=0.1, late_delay=0.06, seed=5)
            for s in bus.servos.values():
                s.reads = 0
            base = sp.stats
            last = 0
            for _ in range(150):
                st = sp.stats
                sent_before = (st.reads - base.reads) + (st.retries - base.retries)
                pos, _vel = sp.read_state()
                count = round(pos[0] / P.RAD_PER_TICK)
                assert count > sent_before, (count, sent_before)  # answers a request sent by this read
                assert count > last
                last = count
            after = sp.stats
            bus.faults = Faults()
    finally:
        for p in busy:
            p.kill()
            p.wait()
    assert bus.stats.late > 0 and after.timeouts > 0
    assert after.late_answers > 0  # slow answers were waited for and taken, not lost
    assert after.reads - base.reads == 150


def _ideal_model() -> Any:
    from spm_mechanism.identification import calibrate, models

    g = np.radians(np.linspace(-60, 60, 5))
    return models.CalibratedModel(models.Frames.identity(), np.zeros(calibrate.N_ERRORS), calibrate.error_names(),
                                  g, g, np.zeros((5, 5, 2)))  # fmt: skip


@pytest.mark.parametrize("fault", ["stops answering", "disconnects"])
def test_a_real_bus_fault_stops_the_tracking_loop_with_a_message(fault: str) -> None:
    from spm_mechanism import sim
    from spm_mechanism.control import tracking, trajectory
    from spm_mechanism.hardware.mocap import NatNetClient

    traj = trajectory.builtin_trajectory("euler-sweep", duration=3.0, amplitude_deg=10.0)
    with sim.start(seed=0) as h:
        # what a rig with a real adapter gets: the attempts, no answer budget
        budget = {"answer_budget_ms": 0.0} if fault == "stops answering" else {}
        with pytest.raises(ServoCommError) as info, warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            with ServoPair(h.port, **budget) as servos, NatNetClient(h.mocap_address) as mc:

                def inject(tc: float) -> None:
                    if tc > 0.3 and h.bus.faults.drop == 0.0 and h.bus._thread is not None:
                        if fault == "stops answering":
                            h.bus.faults = Faults(drop=1.0)  # instructions still act, no status comes back
                        else:
                            h.bus.stop()

                lim = [(float(servos.limits.lower[i]), float(servos.limits.upper[i])) for i in range(2)]
                tracking.track(servos, mc, _ideal_model(), traj, rate=200.0, settle=0.1, limits=lim, on_progress=inject)
        msg = str(info.value)
        assert any("torque" in str(w.message) for w in caught)  # the way out says what it could not do
        if fault == "stops answering":
            assert "sync-read of present state" in msg and "failed after 6 attempts" in msg
            assert [s.mem[P.ADDR_TORQUE_ENABLE] for s in h.bus.servos.values()] == [0, 0]  # torque off on the way out
        else:
            assert "disconnected" in msg and h.port in msg
