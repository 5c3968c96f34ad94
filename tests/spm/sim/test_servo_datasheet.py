"""The simulated XM430 against the XM430-W350's datasheet: where it saturates, and the defaults it starts from."""

from __future__ import annotations

import math

import pytest

from spm_mechanism.hardware.datasheet import XM430_W350
from spm_mechanism.hardware.protocol import (
    ADDR_GOAL_POSITION,
    ADDR_GOAL_VELOCITY,
    ADDR_OPERATING_MODE,
    ADDR_PROFILE_VELOCITY,
    ADDR_TORQUE_ENABLE,
    ADDR_VELOCITY_LIMIT,
    CENTER_TICK,
    ERR_DATA_LIMIT,
    OPERATING_MODE_VELOCITY,
    RAD_PER_TICK,
    u32,
)
from spm_mechanism.sim.servo_model import XM430, _BY_ADDRESS


def _speed_of_a_long_move(s: XM430, ticks: int = 1500) -> float:
    """rad/s over the middle of a move of ``ticks`` from the centre (1 ms steps)."""
    s.write(ADDR_GOAL_POSITION, u32(CENTER_TICK + ticks))
    for _ in range(20):
        s.advance(0.001)
    a0 = s.angle()
    for _ in range(100):
        s.advance(0.001)
    return (s.angle() - a0) / 0.1


def _on(mode: int | None = None) -> XM430:
    s = XM430(1)
    if mode is not None:
        s.write(ADDR_OPERATING_MODE, bytes([mode]))
    s.write(ADDR_TORQUE_ENABLE, bytes([1]))
    return s


def test_simulated_servo_saturates_at_its_velocity_limit_the_datasheet_no_load_speed() -> None:
    s = _on()
    v = _speed_of_a_long_move(s)
    # Velocity Limit 200 x 0.229 rpm = 45.8 rpm, the datasheet's 46 rpm at 12 V to half a percent
    assert v == pytest.approx(XM430_W350.velocity_limit, rel=1e-3)
    assert v == pytest.approx(XM430_W350.no_load_speed, rel=0.005)
    assert s.present_velocity_units() == XM430_W350.velocity_limit_units
    # a Profile Velocity above the Velocity Limit does not make it faster; one below does slow it
    fast = _on()
    fast.write(ADDR_PROFILE_VELOCITY, u32(400))
    assert _speed_of_a_long_move(fast) == pytest.approx(v, rel=1e-3)
    slow = _on()
    slow.write(ADDR_PROFILE_VELOCITY, u32(100))
    assert _speed_of_a_long_move(slow) == pytest.approx(0.5 * v, rel=1e-3)


def test_velocity_mode_refuses_a_goal_over_the_limit_and_runs_at_it() -> None:
    s = _on(OPERATING_MODE_VELOCITY)
    assert s.write(ADDR_GOAL_VELOCITY, u32(XM430_W350.velocity_limit_units + 1)) == ERR_DATA_LIMIT
    assert s.write(ADDR_GOAL_VELOCITY, u32(XM430_W350.velocity_limit_units)) == 0
    for _ in range(50):
        s.advance(0.001)
    a0 = s.angle()
    s.advance(0.1)
    assert (s.angle() - a0) / 0.1 == pytest.approx(XM430_W350.velocity_limit, rel=1e-3)


def test_a_goal_within_reach_of_one_step_is_reached_in_it() -> None:
    # no lag below the velocity limit: the model's position loop has no bandwidth limit (README: the servo model)
    s = _on()
    step = 20  # ticks: 1.76 deg, 6.4 ms at the velocity limit
    s.write(ADDR_GOAL_POSITION, u32(CENTER_TICK + step))
    t_needed = step * RAD_PER_TICK / XM430_W350.velocity_limit
    s.advance(t_needed * 1.01)
    assert s.present_position_ticks() == CENTER_TICK + step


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
