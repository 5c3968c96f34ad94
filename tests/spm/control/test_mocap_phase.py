"""The loop phased to the mocap stream (``tracking.run(mocap_phase=...)``, ``spm track --mocap-phase``): on a simulated clock."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spm_mechanism.control import looptimer, tracking, trajectory
from spm_mechanism.kinematics import five_bar
from spm_mechanism.kinematics.rotations import quat_from_matrix

from ..clocks import Clock
from .test_closed_loop import RB, Frame, _ideal_model

MOCAP_RATE = 300.0
TRANSPORT = 1e-3  # s from a frame's capture to its arrival


@dataclass
class StreamRig:
    """Servos that are where they were told, and mocap frames captured on a 300 Hz grid started at ``offset`` s,
    each arriving :data:`TRANSPORT` later; one fake clock."""

    clock: Clock
    offset: float
    goal: tuple[float, float] = (0.0, 0.0)

    def configure(self, **_kw: object) -> None: ...
    def enable(self) -> None: ...

    def write_positions(self, t1: float, t2: float) -> None:
        self.goal = (t1, t2)

    def read_state(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.goal), np.zeros(2)

    def _frame(self, k: int) -> Frame:
        tk = self.offset + k / MOCAP_RATE
        bodies = {1: RB(np.array([1.0, 0, 0, 0])), 2: RB(quat_from_matrix(five_bar.forward(*self.goal)))}
        return Frame(k + 1, tk, bodies, tk + TRANSPORT)

    def _arrived(self) -> int:
        return math.floor((self.clock.t - TRANSPORT - self.offset) * MOCAP_RATE + 1e-9)

    def latest(self) -> Frame:
        return self._frame(self._arrived())

    def wait_frame(self, timeout: float) -> Frame:
        k = self._arrived() + 1
        self.clock.t = self.offset + k / MOCAP_RATE + TRANSPORT  # blocks until the next frame is in
        return self._frame(k)


def _ages(rate: float, phase: float | None, offset: float) -> np.ndarray:
    """Each cycle's latest-frame age (s) on a short sweep: since the frame's arrival (the loop dates a frame by its
    timestamp and the least transport it has seen, which it takes as none)."""
    clock = Clock()
    rig = StreamRig(clock, offset)
    traj = trajectory.builtin_trajectory("euler-sweep", duration=0.3, amplitude_deg=10.0)
    res = tracking.run(rig, rig, _ideal_model(), traj, tracking.OpenLoop(), rate=rate, settle=0.05, clock=clock,
                       sleep=clock.sleep, mocap_phase=phase)  # fmt: skip
    return res.t - res.frame_t


@settings(max_examples=8, deadline=None)
@given(phase=st.floats(0.0, 3.0e-3), offset=st.floats(0.0, 1.0 / MOCAP_RATE))
def test_loop_at_the_mocap_rate_phased_sees_every_frame_phase_old(phase: float, offset: float) -> None:
    ages = _ages(MOCAP_RATE, phase, offset)
    assert np.allclose(ages, phase, atol=1e-9), (ages.min(), ages.max())


@settings(max_examples=8, deadline=None)
@given(offset=st.floats(0.0, 1.0 / MOCAP_RATE))
def test_phased_loop_at_200_hz_sees_the_least_mean_age_the_rates_allow(offset: float) -> None:
    # 200 Hz against 300 Hz: every other cycle a fresh frame, the next one a third of a frame period older
    phase = tracking.MOCAP_PHASE
    ages = _ages(200.0, phase, offset)
    assert np.allclose(ages[::2], phase, atol=1e-9)
    assert np.allclose(ages[1::2], phase + 0.5 / MOCAP_RATE, atol=1e-9)
    # unphased, the mean age is by where the grid happened to start: phased, it is the least of those plus the phase
    starts = np.linspace(0.0, 1.0 / MOCAP_RATE, 50, endpoint=False)
    unphased = [float(np.mean(np.mod(s + np.arange(len(ages)) / 200.0 + 1e-12, 1.0 / MOCAP_RATE))) for s in starts]
    assert np.mean(ages) == pytest.approx(min(unphased) + phase, abs=1e-6)
    assert np.mean(ages) < np.mean(unphased)


def test_unphased_loop_starts_at_once_and_its_frames_age_by_where_it_started() -> None:
    ages = _ages(MOCAP_RATE, None, 0.0)
    assert np.ptp(ages) < 1e-9  # the same rate: one age, whichever
    assert -1e-9 <= ages[0] <= 1.0 / MOCAP_RATE


def test_mocap_phase_must_be_under_the_loop_period() -> None:
    clock = Clock()
    rig = StreamRig(clock, 0.0)
    traj = trajectory.builtin_trajectory("euler-sweep", duration=0.2, amplitude_deg=10.0)
    for bad in (-1e-4, 5e-3, math.inf, math.nan):
        with pytest.raises(ValueError, match="mocap phase"):
            tracking.run(rig, rig, _ideal_model(), traj, tracking.OpenLoop(), rate=200.0, clock=clock, sleep=clock.sleep,
                         mocap_phase=bad)  # fmt: skip


def test_loop_timer_started_at_a_later_instant_releases_its_first_slot_then() -> None:
    clock = Clock(1.0)
    timer = looptimer.for_loop(0.005, clock, clock.sleep, 4)
    assert timer.start(1.0021) == 1.0021
    assert [timer.wait() for _ in range(3)] == pytest.approx([1.0021, 1.0071, 1.0121])
    assert timer.timing(3).missed == 0
