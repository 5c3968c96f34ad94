"""The simulated XM430 against the XM430-W350's datasheet: where it saturates, and the defaults it starts from."""

from __future__ import annotations

import math

import pytest

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from spm_mechanism.hardware.datasheet import XM430_W350
from spm_mechanism.hardware.protocol import (
    ADDR_GOAL_POSITION,
    ADDR_GOAL_VELOCITY,
    ADDR_OPERATING_MODE,
    ADDR_TORQUE_ENABLE,
    ADDR_VELOCITY_LIMIT,
    CENTER_TICK,
    ERR_DATA_LIMIT,
    OPERATING_MODE_VELOCITY,
    RAD_PER_TICK,
    u32,
)
from spm_mechanism.sim.servo_dynamics import AMPS_PER_CURRENT_UNIT, XM430_MOTOR, linear_response
from spm_mechanism.sim.servo_model import ADDR_POSITION_TRAJECTORY, ADDR_PRESENT_CURRENT, ADDR_PRESENT_PWM, XM430, _BY_ADDRESS


def _speed_of_a_long_move(s: XM430, ticks: int = 1500, load: float = 0.0) -> float:
    """rad/s over 0.15-0.35 s of a move of ``ticks`` from the centre (1 ms steps) against ``load`` (N m, opposing):
    the shaft has settled to its speed by then (the rotor's time constant is 15 ms)."""
    s.write(ADDR_GOAL_POSITION, u32(CENTER_TICK + ticks))
    for _ in range(150):
        s.advance(0.001, -load)
    a0 = s.angle()
    for _ in range(200):
        s.advance(0.001, -load)
    return (s.angle() - a0) / 0.2


def _on(mode: int | None = None, **items: int) -> XM430:
    s = XM430(1)
    if mode is not None:
        s.write(ADDR_OPERATING_MODE, bytes([mode]))
    for name, value in items.items():
        it = next(i for i in _BY_ADDRESS.values() if i.name == name.replace("_", " "))
        assert s.write(it.address, value.to_bytes(it.size, "little", signed=True)) == 0
    s.write(ADDR_TORQUE_ENABLE, bytes([1]))
    return s


def _present(s: XM430, address: int, size: int = 2) -> int:
    """A read-only item as a READ returns it (signed)."""
    return int.from_bytes(s.read(address, size)[1], "little", signed=True)


def test_simulated_servo_saturates_at_the_datasheet_no_load_speed() -> None:
    s = _on()
    v = _speed_of_a_long_move(s)
    # no profile (Profile Velocity 0): the PWM saturates and the motor runs at its no-load speed, 46 rpm at 12 V
    assert v == pytest.approx(XM430_W350.no_load_speed, rel=1e-3)
    assert abs(s.present_velocity_units() - XM430_W350.velocity_limit_units) <= 1  # 45.8 rpm: half a percent under
    assert _present(s, ADDR_PRESENT_PWM) == XM430_W350.pwm_limit_units
    # a Profile Velocity above the Velocity Limit runs at the Velocity Limit; one below is followed at its speed
    fast = _on(Profile_Velocity=400)
    assert _speed_of_a_long_move(fast) == pytest.approx(XM430_W350.velocity_limit, rel=2e-3)
    slow = _on(Profile_Velocity=100)
    assert _speed_of_a_long_move(slow) == pytest.approx(0.5 * XM430_W350.velocity_limit, rel=2e-3)


@settings(max_examples=8, deadline=None)
@given(st.floats(0.0, 0.95))
def test_speed_under_load_follows_the_datasheet_speed_torque_line(share: float) -> None:
    load = share * XM430_W350.stall_torque
    v = _speed_of_a_long_move(_on(), load=load)
    assert v == pytest.approx(XM430_W350.speed_at(load), rel=1e-3, abs=1e-3)


def test_at_the_stall_torque_the_shaft_stands_and_draws_the_stall_current() -> None:
    s = _on()
    s.write(ADDR_GOAL_POSITION, u32(CENTER_TICK + 500))
    for _ in range(300):
        s.advance(0.001, -XM430_W350.stall_torque)
    assert s.present_position_ticks() == CENTER_TICK
    amps = _present(s, ADDR_PRESENT_CURRENT) * AMPS_PER_CURRENT_UNIT
    assert amps == pytest.approx(XM430_W350.stall_current, abs=AMPS_PER_CURRENT_UNIT)
    # a touch less and it moves; a touch more and the load turns it back
    s.advance(0.1, -0.97 * XM430_W350.stall_torque)
    assert s.present_position_ticks() > CENTER_TICK
    back = _on()
    back.write(ADDR_GOAL_POSITION, u32(CENTER_TICK + 500))
    back.advance(0.3, -1.03 * XM430_W350.stall_torque)
    assert back.present_position_ticks() < CENTER_TICK


@settings(max_examples=6, deadline=None)
@given(st.integers(300, 800))
def test_a_lower_current_limit_caps_the_current_and_the_torque(units: int) -> None:
    amps = units * AMPS_PER_CURRENT_UNIT
    motor = XM430_MOTOR
    held = motor.torque_constant * amps  # the torque the capped current makes
    for load, moves in ((held - 2 * motor.coulomb, 1), (held + 2 * motor.coulomb, -1)):
        s = _on(Current_Limit=units)
        s.write(ADDR_GOAL_POSITION, u32(CENTER_TICK + 500))
        peak = 0
        for _ in range(300):
            s.advance(0.001, -load)
            peak = max(peak, abs(_present(s, ADDR_PRESENT_CURRENT)))
        assert peak <= units
        assert (s.present_position_ticks() - CENTER_TICK) * moves > 0


def test_velocity_mode_refuses_a_goal_over_the_limit_and_runs_at_it() -> None:
    s = _on(OPERATING_MODE_VELOCITY)
    assert s.write(ADDR_GOAL_VELOCITY, u32(XM430_W350.velocity_limit_units + 1)) == ERR_DATA_LIMIT
    assert s.write(ADDR_GOAL_VELOCITY, u32(XM430_W350.velocity_limit_units)) == 0
    s.advance(1.5)  # the velocity PI (defaults 100/1920) winds up the last volts against the back-EMF slowly
    a0 = s.angle()
    s.advance(0.2)
    assert (s.angle() - a0) / 0.2 == pytest.approx(XM430_W350.velocity_limit, rel=2e-3)


def _gain(s: XM430, hz: float, amplitude: float = 70.0) -> float:
    """The shaft's amplitude over the goal's for a sine goal of ``amplitude`` ticks at ``hz`` (written every 1 ms, no
    profile), fitted over the last two thirds of six periods (at least a second)."""
    n = int(max(1.0, 6.0 / hz) / 0.001)
    t = np.arange(1, n + 1) * 0.001
    x = np.empty(n)
    for i in range(n):
        s.write(ADDR_GOAL_POSITION, u32(int(round(CENTER_TICK + amplitude * math.sin(2 * math.pi * hz * i * 0.001)))))
        s.advance(0.001)
        x[i] = s.position - CENTER_TICK
    m = t > t[-1] / 3
    X = np.stack([np.sin(2 * math.pi * hz * t[m]), np.cos(2 * math.pi * hz * t[m]), np.ones(m.sum())], axis=1)
    c = np.linalg.lstsq(X, x[m], rcond=None)[0]
    return math.hypot(c[0], c[1]) / amplitude


@pytest.mark.parametrize("p_gain", [XM430_W350.position_p_gain, 2 * XM430_W350.position_p_gain])
def test_position_loop_bandwidth_is_the_motors_with_the_gain_in_the_table(p_gain: int) -> None:
    bw = linear_response(p_gain).bandwidth_hz  # 4.9 Hz at the default 800: the winding, back-EMF and rotor
    assert _gain(_on(Position_P_Gain=p_gain), 0.85 * bw) > 1 / math.sqrt(2) > _gain(_on(Position_P_Gain=p_gain), 1.1 * bw)


def test_the_shaft_follows_a_ramp_the_loops_lag_behind() -> None:
    # a profile at half the Velocity Limit: the shaft runs behind its desired trajectory by c / K (44 ms at P 800)
    s = _on(Profile_Velocity=100)
    s.write(ADDR_GOAL_POSITION, u32(CENTER_TICK + 1500))
    s.advance(0.3)
    v = 0.5 * XM430_W350.velocity_limit / RAD_PER_TICK
    lag = (_present(s, ADDR_POSITION_TRAJECTORY, 4) - s.position) / v
    assert lag == pytest.approx(linear_response(XM430_W350.position_p_gain).ramp_lag, rel=0.05)
    # and it stops within the friction's deadband of the goal
    s.advance(1.0)
    assert abs(s.position - (CENTER_TICK + 1500)) <= linear_response(XM430_W350.position_p_gain).deadband / RAD_PER_TICK + 0.5


@pytest.mark.parametrize("name, field", [
    ("Velocity Limit", "velocity_limit_units"), ("Current Limit", "current_limit_units"),
    ("Position P Gain", "position_p_gain"), ("Position I Gain", "position_i_gain"),
    ("Position D Gain", "position_d_gain"), ("Velocity P Gain", "velocity_p_gain"),
    ("Velocity I Gain", "velocity_i_gain"),
])  # fmt: skip
def test_simulated_control_table_starts_from_the_datasheet_defaults(name: str, field: str) -> None:
    item = next(it for it in _BY_ADDRESS.values() if it.name == name)
    assert item.default == getattr(XM430_W350, field)
    assert XM430(1).value(item.address) == getattr(XM430_W350, field)


def test_datasheet_figures_hold_together() -> None:
    r = XM430_W350
    assert r.current_limit > r.stall_current  # at 12 V the stall current, not the Current Limit, bounds the torque
    assert math.isclose(r.speed_at(r.stall_torque), 0.0) and r.speed_at(0.0) == r.no_load_speed
    assert r.acceleration_at(r.stall_torque) == 0.0
    assert _BY_ADDRESS[ADDR_VELOCITY_LIMIT].default * 0.229 == pytest.approx(45.8)
