"""The servo-and-mechanism dynamics: a known response recovered from an excitation record, and the load terms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spm_mechanism.control import collect
from spm_mechanism.hardware.datasheet import XM430_W350
from spm_mechanism.identification import dynamics
from spm_mechanism.identification.fitting import IdentifyError

from ..clocks import Clock

LIMITS = [(-0.8, 0.8), (-0.8, 0.8)]


def _record(delay: float, wn: float, zeta: float, vmax: float, seed: int = 0) -> tuple[np.ndarray, ...]:
    """An excitation record of a servo with a known response (dead time, natural frequency, damping, a profile at
    ``vmax``): reads every 5 ms (jittered), in 0.088 deg ticks."""
    rng = np.random.default_rng(seed)
    plan = collect.excitation_goals(4.0, LIMITS)
    gt = np.arange(0.0, 4.0, 0.005)
    idx = np.searchsorted([p[0] for p in plan], gt, side="right") - 1
    goal = np.array([[plan[i][1], plan[i][2]] for i in idx])
    t = gt + 0.0004 + rng.uniform(0.0, 0.0006, len(gt))
    theta = np.stack([dynamics.simulate_servo(t, gt, goal[:, k], 0.0, delay, wn, zeta, profile_velocity=vmax,
                                              step=2e-4)[0, 0, 0] for k in range(2)], axis=-1)  # fmt: skip
    tick = 2 * math.pi / 4096
    return t, gt, goal, np.round(theta / tick) * tick


# a fixed few, not hypothesis: each fit takes a second, and the grid search is not uniformly accurate over the
# whole range (a critically damped 80 rad/s loop read as 122 rad/s: the 2 deg steps at 5 ms reads hardly show it)
@pytest.mark.parametrize(("delay", "wn", "zeta", "vmax"), [
    (0.005, 39.0, 0.87, 4.0),  # the simulated XM430 at its default gains, near its speed
    (0.0, 30.0, 1.2, 2.0),  # slower and overdamped, a slow profile
    (0.012, 80.0, 0.6, 5.0),  # quick and underdamped behind a long dead time
])  # fmt: skip
def test_a_known_servo_response_is_recovered(delay: float, wn: float, zeta: float, vmax: float) -> None:
    t, gt, goal, theta = _record(delay, wn, zeta, vmax)
    r = dynamics.fit_servo_response(t, gt, goal, theta, profile_velocity=vmax)
    for k in range(2):
        # the large steps' speed is the shaft's over their middle: under the profile's where the lag is long (it
        # has not caught up), over it where the response is quick and underdamped (it catches up)
        assert r.velocity_limit[k] == pytest.approx(vmax, rel=0.1)
        # dead time and lag trade against each other a little: their sum is what the feedforward leads by
        lag = 2 * zeta / wn
        assert r.delay[k] + r.time_constant[k] == pytest.approx(delay + lag, abs=0.004)
        assert r.natural_frequency[k] == pytest.approx(wn, rel=0.2)
        assert r.rms[k] < math.radians(0.1)
    back = dynamics.ServoResponse.from_json(r.to_json())
    assert back.delay == pytest.approx(r.delay) and back.velocity_limit == pytest.approx(r.velocity_limit)
    assert back.natural_frequency == pytest.approx(r.natural_frequency) and back.damping == pytest.approx(r.damping)


class _Servos:
    """Two XM430 models on a fake clock, each transfer costing 0.3 ms (what ``collect.excite`` drives)."""

    def __init__(self, clock: Clock) -> None:
        from spm_mechanism.hardware.protocol import ADDR_TORQUE_ENABLE
        from spm_mechanism.sim.servo_model import XM430

        self.clock, self.t_last = clock, clock.t
        self.servos = [XM430(1), XM430(2)]
        for s in self.servos:
            s.write(ADDR_TORQUE_ENABLE, bytes([1]))

    def _transfer(self) -> None:
        self.clock.t += 3e-4
        for s in self.servos:
            s.advance(self.clock.t - self.t_last)
        self.t_last = self.clock.t

    def configure(self, **_kw: object) -> None: ...
    def enable(self) -> None: ...

    def write_positions(self, t1: float, t2: float) -> None:
        from spm_mechanism.hardware.protocol import ADDR_GOAL_POSITION, rad_to_ticks, u32

        self._transfer()
        for s, v in zip(self.servos, (t1, t2)):
            s.write(ADDR_GOAL_POSITION, u32(rad_to_ticks(v)))

    def read_state(self) -> tuple[np.ndarray, np.ndarray]:
        self._transfer()
        return np.array([s.angle() for s in self.servos]), np.zeros(2)


def test_excitation_of_the_simulated_servo_finds_its_speed_and_its_position_loops_response() -> None:
    from spm_mechanism.sim.servo_dynamics import linear_response

    clock = Clock()
    rec = collect.excite(_Servos(clock), 4.0, LIMITS, clock=clock, sleep=clock.sleep)
    assert len(rec["t"]) == len(rec["goal_deg"]) >= 790  # 200 Hz for 4 s
    r = dynamics.fit_servo_response(rec["t"], rec["goal_t"], np.radians(rec["goal_deg"]), np.radians(rec["theta_deg"]))
    model = linear_response(XM430_W350.position_p_gain)  # what the simulated servo's P loop and motor make
    for k in range(2):
        # no profile: the large steps run at the motor's no-load speed (46 rpm)
        assert r.velocity_limit[k] == pytest.approx(XM430_W350.no_load_speed, rel=0.05)
        # the small steps show the position loop: 6.2 Hz, damping 0.87, a ramp lag of 44 ms
        assert r.natural_frequency[k] == pytest.approx(model.natural_frequency, rel=0.2)
        assert r.delay[k] + r.time_constant[k] == pytest.approx(model.ramp_lag, rel=0.2)
        assert r.bandwidth_hz(k) == pytest.approx(model.bandwidth_hz, rel=0.2)


def test_load_terms_find_a_spring_the_model_does_not_know() -> None:
    from spm_mechanism.dataset import Dataset
    from spm_mechanism.kinematics import five_bar
    from spm_mechanism.kinematics.rotations import quat_from_matrix

    from ..control.test_closed_loop import _ideal_model

    rng = np.random.default_rng(1)
    n = 600
    t = np.arange(n) * 0.01
    theta = np.stack([0.5 * np.sin(0.7 * t), 0.4 * np.sin(1.1 * t + 1.0)], axis=-1)
    spring = 0.01 * theta[:, ::-1]  # each servo's error grows with the other's angle
    q1 = quat_from_matrix(five_bar.forward(theta[:, 0] - spring[:, 0], theta[:, 1] - spring[:, 1]))
    q0 = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    data = Dataset(np.zeros(n, dtype=np.int64), t, q0, q1, theta + rng.normal(0, 1e-5, (n, 2)), {})
    fit = dynamics.fit_load(data, _ideal_model())
    names = dynamics.LOAD_TERMS
    c = dict(zip(names, fit.coef))
    assert c["spring 1<-2"] == pytest.approx(0.01, rel=0.05) and c["spring 2<-1"] == pytest.approx(0.01, rel=0.05)
    assert fit.rms_after < 0.1 * fit.rms_before
    assert dynamics.LoadResponse.from_json(fit.to_json()).coef == pytest.approx(fit.coef)


def test_dynamics_need_an_excitation_record() -> None:
    from spm_mechanism.dataset import Dataset

    empty = Dataset(np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 4)), np.zeros((0, 4)), np.zeros((0, 2)), {})
    with pytest.raises(IdentifyError, match="--excite"):
        dynamics.identify(empty, None)
    with pytest.raises(IdentifyError, match="malformed"):
        dynamics.Dynamics.from_json({"servo": {"delay_ms": [1]}})


def test_dynamics_record_the_position_p_gain_their_excitation_ran_at() -> None:
    t, gt, goal, theta = _record(0.005, 39.0, 0.87, 4.0)
    servo = dynamics.fit_servo_response(t, gt, goal, theta, profile_velocity=4.0)
    for gain in (None, 1600):
        rec = dynamics.Dynamics(servo, None, 0.1, gain).to_json()
        assert rec["position_p_gain"] == gain and dynamics.Dynamics.from_json(rec).position_p_gain == gain
    old = dynamics.Dynamics(servo, None, 0.1).to_json()
    del old["position_p_gain"]  # a model file from before the gain was recorded: the servos' own
    assert dynamics.Dynamics.from_json(old).position_p_gain is None
    # identify takes it from the data set's sidecar (spm collect --position-p-gain)
    from spm_mechanism.dataset import Dataset

    from ..control.test_closed_loop import _ideal_model

    n = 200
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    exc = {"t": t.tolist(), "goal_t": gt.tolist(), "goal_deg": np.degrees(goal).tolist(),
           "theta_deg": np.degrees(theta).tolist(), "profile_velocity_deg_s": math.degrees(4.0)}  # fmt: skip
    for gain in (None, 1600):
        data = Dataset(np.zeros(n, dtype=np.int64), np.arange(n) * 0.01, q, q, np.zeros((n, 2)),
                       {"excitation": exc, "position_p_gain": gain})  # fmt: skip
        assert dynamics.identify(data, _ideal_model()).position_p_gain == gain
