"""The chassis's orientation estimate: a standing chassis's mocap noise kept out of the commands, a moved one followed."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spm_mechanism.control import tracking, trajectory
from spm_mechanism.kinematics.rotations import matrix_from_rotvec, quat_from_matrix, quat_to_matrix

from ..clocks import Clock
from .test_closed_loop import RB, Frame, Rig, _ideal_model

NOISE = math.radians(0.05)  # per axis, as the simulated mocap's


def _angle(p: tuple[float, ...] | np.ndarray, q: tuple[float, ...] | np.ndarray) -> float:
    return float(np.linalg.norm(quat_to_matrix(np.asarray(p)).T @ quat_to_matrix(np.asarray(q)) - np.eye(3)) / math.sqrt(2))


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**31 - 1), st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3))
def test_chassis_estimate_of_a_standing_chassis_is_far_nearer_than_one_frame(seed: int, rv: list[float]) -> None:
    rng = np.random.default_rng(seed)
    R = matrix_from_rotvec(np.array(rv))
    frames = [quat_from_matrix(matrix_from_rotvec(rng.normal(0.0, NOISE, 3)) @ R) for _ in range(301)]
    est = tracking.ChassisEstimate(frames[0], tau=0.2)
    for k, q in enumerate(frames[1:], 1):
        est.update(-q if k % 2 else q, k / 300.0)  # either sign of the quaternion is the same rotation
    one = math.sqrt(3) * NOISE  # one frame's error, rms
    assert _angle(est.q, quat_from_matrix(R)) < 0.4 * one
    assert abs(math.fsum(v * v for v in est.q) - 1.0) < 1e-12


def test_chassis_estimate_follows_a_moved_chassis_and_tau_0_is_each_frame() -> None:
    a, b = quat_from_matrix(np.eye(3)), quat_from_matrix(matrix_from_rotvec(np.array([0.0, math.radians(2.0), 0.0])))
    est = tracking.ChassisEstimate(a, tau=0.2)
    for k in range(1, 300):  # a second at 300 Hz: five time constants after the chassis moved by 2 deg
        est.update(b, k / 300.0)
    assert _angle(est.q, b) < math.radians(2.0) * math.exp(-4.0)
    raw = tracking.ChassisEstimate(a, tau=0.0)
    raw.update(b, 0.01)
    assert _angle(raw.q, b) < 1e-12
    with pytest.raises(ValueError, match="chassis time constant"):
        tracking.ChassisEstimate(a, tau=-1.0)
    with pytest.raises(ValueError, match="not a rotation"):
        tracking.ChassisEstimate((0.0, 0.0, 0.0, 0.0))


class NoisyChassisRig(Rig):
    """:class:`Rig` whose standing chassis the mocap sees with noise (the same noise for one frame at every look)."""

    noise: float = NOISE

    def latest(self) -> Frame:
        f = super().latest()
        rng = np.random.default_rng([7, f.frame_number])
        q = quat_from_matrix(matrix_from_rotvec(rng.normal(0.0, self.noise, 3)))
        # the plate seen in the world: the chassis's true (identity) orientation times its pose
        return Frame(f.frame_number, f.timestamp, {1: RB(q), 2: f.rigid_bodies[2]}, f.received)


def _goals(noise: float, chassis_tau: float) -> np.ndarray:
    clock = Clock()
    rig = NoisyChassisRig(clock)
    rig.noise = noise
    traj = trajectory.builtin_trajectory("euler-sweep", 1.0, 20.0)
    res = tracking.run(rig, rig, _ideal_model(), traj, tracking.OpenLoop(), rate=300.0, settle=0.5, clock=clock,
                       sleep=clock.sleep, chassis_tau=chassis_tau)  # fmt: skip
    return res.goal


def test_standing_chassis_noise_stays_out_of_the_open_loop_goals() -> None:
    # regression: every goal was made relative to the latest frame's chassis, and the path anchored to the first
    # frame's, so the chassis's noise moved the plate each cycle and its first frame's biased the whole run
    exact = _goals(0.0, tracking.CHASSIS_TAU)
    per_frame = _goals(NOISE, 0.0) - exact
    estimated = _goals(NOISE, tracking.CHASSIS_TAU) - exact
    assert np.abs(per_frame).mean() > 0.3 * NOISE  # the setting this guards: the noise reaches the goals
    assert np.abs(estimated).mean() < 0.3 * np.abs(per_frame).mean()
    assert np.abs(estimated.mean(axis=0)).max() < 0.3 * NOISE  # and no bias for the run
