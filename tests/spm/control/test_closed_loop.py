"""Closed-loop tracking: on a simulated clock with a plant the model does not know, and on the simulators."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from spm_mechanism.control import adaptive, closed_loop, rig_io, tracking, trajectory
from spm_mechanism.identification import calibrate, models
from spm_mechanism.kinematics import five_bar
from spm_mechanism.kinematics.rotations import quat_from_matrix
from spm_mechanism.sim.payload import Disturbance, LoadedPlant

from ..clocks import Clock

BIAS = np.array([0.012, -0.009])  # rad: what the model does not know (a payload's sag, say)


@dataclass
class RB:
    quaternion: np.ndarray
    valid: bool = True


@dataclass
class Frame:
    frame_number: int
    timestamp: float
    rigid_bodies: dict
    received: float


@dataclass
class Rig:
    """First-order servos (20 ms) behind a fixed bias, mocap at 300 Hz, on one fake clock."""

    clock: Clock
    lose: tuple[float, float] = (-1.0, -1.0)  # untracked plate between these times
    pos: np.ndarray = field(default_factory=lambda: np.zeros(2))
    goal: np.ndarray = field(default_factory=lambda: np.zeros(2))
    t_last: float = 0.0
    writes: int = 0

    def _advance(self) -> None:
        dt = self.clock.t - self.t_last
        self.t_last = self.clock.t
        self.pos = self.goal + (self.pos - self.goal) * math.exp(-dt / 0.02)

    # servos
    def configure(self, **_kw: object) -> None: ...
    def enable(self) -> None: ...

    def write_positions(self, t1: float, t2: float) -> None:
        self._advance()
        self.goal = np.array([t1, t2])
        self.writes += 1

    def read_state(self) -> tuple[np.ndarray, np.ndarray]:
        self._advance()
        return self.pos.copy(), np.zeros(2)

    # mocap
    def latest(self) -> Frame:
        self._advance()
        k = int(self.clock.t * 300.0)
        tk = k / 300.0
        P = five_bar.forward(*(self.pos + BIAS))
        lost = self.lose[0] <= tk < self.lose[1]
        bodies = {1: RB(np.array([1.0, 0, 0, 0])), 2: RB(quat_from_matrix(P), not lost)}
        return Frame(k + 1, tk, bodies, tk + 0.001)

    def wait_frame(self, timeout: float) -> Frame:
        return self.latest()


class LoadedRig:
    """XM430 servo models behind a bus that costs ``io`` s per transfer, a 50 g payload 20 mm off
    the axis sagging an ideal plant, and 300 Hz mocap with 0.03 deg noise, all on one fake clock.

    The mocap world is Y up (as Motive's): the chassis z axis points along world +Y.
    """

    def __init__(self, clock: Clock, io: float = 3e-4, seed: int = 0, mass: float = 0.05) -> None:
        from spm_mechanism.hardware.protocol import ADDR_GOAL_POSITION, ADDR_TORQUE_ENABLE, u32
        from spm_mechanism.sim.servo_model import XM430

        self.clock, self.io, self.t_last = clock, io, clock.t
        self.servos = [XM430(1), XM430(2)]
        for s in self.servos:
            s.write(ADDR_TORQUE_ENABLE, bytes([1]))
        self._goal = lambda s, ticks: s.write(ADDR_GOAL_POSITION, u32(ticks))
        self.R_wc = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # chassis z -> world +Y
        g = self.R_wc.T @ np.array([0.0, -9.81, 0.0])
        ideal = type("Ideal", (), {"plate_rotation": staticmethod(five_bar.forward)})()
        self.plant = LoadedPlant(ideal, mass, (20.0, 0.0, 0.0), g, clock=clock)
        self.rng = np.random.default_rng(seed)
        self.k = 0  # frames captured
        self.frames: list[Frame] = []

    def _advance(self) -> None:
        # the servos move up to each mocap frame's capture, the frame shows them there, it arrives 1 ms later
        t = self.clock.t
        while (self.k + 1) / 300.0 <= t:
            self.k += 1
            tk = self.k / 300.0
            for s in self.servos:
                s.advance(tk - self.t_last)
            self.t_last = tk
            P = self.plant.plate_rotation(*(s.angle() for s in self.servos))
            bodies = {1: RB(self._noisy(self.R_wc)), 2: RB(self._noisy(self.R_wc @ P))}
            self.frames = [*self.frames[-3:], Frame(self.k, tk, bodies, tk + 0.001)]
        for s in self.servos:
            s.advance(t - self.t_last)
        self.t_last = t

    def _transfer(self) -> None:
        self.clock.t += self.io
        self._advance()

    def configure(self, **_kw: object) -> None: ...
    def enable(self) -> None: ...

    def write_positions(self, t1: float, t2: float) -> None:
        from spm_mechanism.hardware.protocol import rad_to_ticks

        self._transfer()
        for s, v in zip(self.servos, (t1, t2)):
            self._goal(s, rad_to_ticks(v))

    def read_state(self) -> tuple[np.ndarray, np.ndarray]:
        from spm_mechanism.hardware.protocol import CENTER_TICK, RAD_PER_TICK

        self._transfer()
        return np.array([(s.present_position_ticks() - CENTER_TICK) * RAD_PER_TICK for s in self.servos]), np.zeros(2)

    def _noisy(self, R: np.ndarray) -> np.ndarray:
        from spm_mechanism.kinematics.rotations import matrix_from_rotvec

        return quat_from_matrix(matrix_from_rotvec(self.rng.normal(0.0, math.radians(0.03), 3)) @ R)

    def latest(self) -> Frame | None:
        self._advance()
        arrived = [f for f in self.frames if f.received <= self.clock.t]
        return arrived[-1] if arrived else None

    def wait_frame(self, timeout: float) -> Frame | None:
        self.clock.t += 1.0 / 300.0
        return self.latest()


def _ideal_model() -> models.CalibratedModel:
    g = np.radians(np.linspace(-60, 60, 5))
    return models.CalibratedModel(models.Frames.identity(), np.zeros(calibrate.N_ERRORS), calibrate.error_names(),
                                  g, g, np.zeros((5, 5, 2)))  # fmt: skip


def _run(closed: bool, traj: trajectory.Trajectory, fb: closed_loop.Feedback = closed_loop.Feedback(),
         **kw: object) -> tuple[tracking.TrackResult, Rig]:  # fmt: skip
    clock = Clock()
    rig = Rig(clock, **kw)
    # the lookahead makes up for the servos' lag, so what is left is the model's error
    args = dict(rate=500.0, settle=0.2, clock=clock, sleep=clock.sleep, lookahead=0.02)
    if closed:
        return closed_loop.track_closed(rig, rig, _ideal_model(), traj, feedback=fb, **args), rig
    return tracking.track(rig, rig, _ideal_model(), traj, **args), rig


@pytest.mark.parametrize("fb", [closed_loop.Feedback(), closed_loop.Feedback(adaptive="offset", tau=0.15)])
def test_closed_loop_removes_the_error_the_model_does_not_know(fb: closed_loop.Feedback) -> None:
    traj = trajectory.builtin_trajectory("normal-circle", duration=3.0, amplitude_deg=15.0)
    open_, _ = _run(False, traj)
    closed, _ = _run(True, traj, fb)
    o, c = open_.stats()["pointing_mae_deg"], closed.stats()["pointing_mae_deg"]
    assert c < o / 3, (o, c)
    learnt = np.radians(closed.io["closed_loop"]["adaptive_deg"])
    assert np.allclose(learnt, -BIAS, atol=math.radians(0.1))


def test_closed_loop_step_of_20_deg_does_not_overshoot() -> None:
    t = np.arange(0.0, 2.5, 0.005)
    pitch = np.where(t >= 0.5, math.radians(20.0), 0.0)
    traj = trajectory.Trajectory("step", t, trajectory.from_euler(np.zeros_like(t), pitch, np.zeros_like(t)))
    res, _ = _run(True, traj)
    ok = ~np.isnan(res.actual[:, 0, 0])
    n = res.actual[ok][:, :, 2]
    reached = np.degrees(np.arctan2(n[:, 0], n[:, 2]))
    assert reached.max() < 21.0 and abs(reached[-50:].mean() - 20.0) < 0.1
    # the command respects the velocity cap
    step = np.abs(np.diff(res.goal, axis=0)).max()
    assert step <= closed_loop.Feedback().max_velocity / res.rate + 1e-12


def test_lost_frames_hold_the_command_and_a_long_gap_stops_motion() -> None:
    traj = trajectory.builtin_trajectory("normal-circle", duration=2.0, amplitude_deg=15.0)
    res, _ = _run(True, traj, closed_loop.Feedback(hold_command=True), lose=(1.0, 1.05))  # 15 frames untracked
    cl = res.io["closed_loop"]
    assert 14 <= cl["frames_lost"] <= 16 and cl["held_cycles"] >= 20
    same = np.all(np.diff(res.goal, axis=0) == 0.0, axis=1)  # the last command, held
    longest = max(len(r) for r in "".join("1" if v else "0" for v in same).split("0"))
    assert 20 <= longest <= cl["held_cycles"]
    # by default the feedforward goes on and only the correction is held
    res, _ = _run(True, traj, lose=(1.0, 1.05))
    same = np.all(np.diff(res.goal, axis=0) == 0.0, axis=1)
    runs = max(len(r) for r in "".join("1" if v else "0" for v in same).split("0"))
    assert res.io["closed_loop"]["held_cycles"] >= 20 and runs < 5
    with pytest.raises(rig_io.ControlError, match="mocap lost for .* motion stopped"):
        _run(True, traj, lose=(1.0, 1.5))


def test_payload_sags_the_simulated_plate_and_a_step_disturbance_adds_to_it() -> None:
    from spm_mechanism.plants.plant import Plant, PlantErrors

    base = Plant(PlantErrors.none())
    t = [0.0]
    g = np.array([0.0, 0.0, -9.81])
    light = LoadedPlant(base, 0.02, (20.0, 0.0, 0.0), g, clock=lambda: t[0])
    heavy = LoadedPlant(base, 0.05, (20.0, 0.0, 0.0), g, clock=lambda: t[0],
                        disturbance=Disturbance.parse("step:1.0,0,5,0"))  # fmt: skip

    def sag(p: LoadedPlant) -> float:
        R = p.plate_rotation(0.2, 0.1).T @ base.plate_rotation(0.2, 0.1)
        return math.degrees(math.acos(min(1.0, (np.trace(R) - 1) / 2)))

    before = sag(heavy)
    t[0] = 2.0
    assert 0.0 < sag(light) < before < sag(heavy)
    with pytest.raises(ValueError, match="disturbance"):
        Disturbance.parse("ramp:1,2,3")


# --------------------------------------------------------------------------- under a payload, on simulated time


def _run_loaded(closed: bool, traj: trajectory.Trajectory, fb: closed_loop.Feedback = closed_loop.Feedback(),
                **kw: object) -> tracking.TrackResult:  # fmt: skip
    clock = Clock()
    rig = LoadedRig(clock, **kw)
    args = dict(rate=200.0, settle=0.3, clock=clock, sleep=clock.sleep, lookahead=0.005)
    if closed:
        return closed_loop.track_closed(rig, rig, _ideal_model(), traj, feedback=fb, **args)
    return tracking.track(rig, rig, _ideal_model(), traj, **args)


@pytest.mark.parametrize(("name", "duration"), [("euler-sweep", 8.0), ("normal-circle", 4.0)])
def test_closed_loop_under_payload_beats_a_third_of_open_loop(name: str, duration: float) -> None:
    # 50 g at 20 mm sags the plate by about half a degree, which the (ideal) model knows nothing of
    traj = trajectory.builtin_trajectory(name, duration=duration, amplitude_deg=20.0)
    o = _run_loaded(False, traj).stats()
    c = _run_loaded(True, traj).stats()
    assert o["pointing_mae_deg"] > 0.3  # the payload is felt
    for key in ("pointing_mae_deg", "pointing_mae_synced_deg"):
        assert c[key] < o[key] / 3, (key, o[key], c[key])


def test_closed_loop_step_under_payload_settles_without_overshoot() -> None:
    t = np.arange(0.0, 3.0, 0.005)
    pitch = np.where(t >= 1.0, math.radians(20.0), 0.0)
    traj = trajectory.Trajectory("step", t, trajectory.from_euler(np.zeros_like(t), pitch, np.zeros_like(t)))

    def reached(res: tracking.TrackResult) -> tuple[np.ndarray, np.ndarray]:
        ok = ~np.isnan(res.actual[:, 0, 0])
        n = res.actual[ok][:, :, 2]
        return res.t[ok], np.degrees(np.arctan2(n[:, 0], n[:, 2]))

    to, po = reached(_run_loaded(False, traj))
    tc, pc = reached(_run_loaded(True, traj))
    assert pc[tc >= 1.0].max() < 21.0  # no overshoot beyond 1 deg
    final_open = abs(po[to >= 2.5].mean() - 20.0)
    final_closed = abs(pc[tc >= 2.5].mean() - 20.0)
    # the servo's friction holds it anywhere within its deadband (2 ticks, 0.18 deg at the default Position P
    # Gain, sim.servo_dynamics): a goal moved by less does not move it, which bounds what the loop takes off
    assert final_closed < final_open / 2, (final_open, final_closed)


@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1))
@settings(max_examples=30, deadline=None)
def test_sag_regressors_match_their_definition(t1: float, t2: float, gx: float, gy: float, gz: float) -> None:
    g = np.array([gx, gy, gz])
    assume(np.linalg.norm(g) > 0.1)
    g /= np.linalg.norm(g)
    P = five_bar.forward(t1, t2)
    got = adaptive.regressors((t1, t2), P.tolist(), g.tolist())
    assert np.allclose(got, adaptive.regressors_reference((t1, t2), P, g), atol=1e-12)
    assert np.allclose(np.array(adaptive.rotation(quat_from_matrix(P))), P, atol=1e-12)


def test_sag_regressors_span_the_simulated_payloads_error() -> None:
    # what the model's inverse reads of a loaded plate, over the workspace, is linear in the 14 unknowns
    rng = np.random.default_rng(3)
    R_wc = LoadedRig(Clock()).R_wc
    g = R_wc.T @ np.array([0.0, -9.81, 0.0])
    ideal = type("Ideal", (), {"plate_rotation": staticmethod(five_bar.forward)})()
    loaded = LoadedPlant(ideal, 0.08, (15.0, -5.0, 30.0), g, disturbance=Disturbance("step", (3.0, -2.0, 1.0)))
    g_hat = closed_loop.gravity_in_chassis(quat_from_matrix(R_wc), "y")
    assert np.allclose(g_hat, g / 9.81)
    rows, ds, scale = [], [], []
    for th in rng.uniform(-0.7, 0.7, (60, 2)):
        P = loaded.plate_rotation(*th)
        d = th - np.asarray(five_bar.inverse_orientation(P), dtype=float)
        rows.append(adaptive.regressors(th, P.tolist(), g_hat))
        ds.append(d)
        scale.append(np.abs(d).max())
    A, b = np.vstack(rows), np.concatenate(ds)
    w, *_ = np.linalg.lstsq(A, b, rcond=None)
    assert max(scale) > math.radians(0.3)  # a sizeable sag
    assert np.abs(A @ w - b).max() < 0.05 * max(scale)  # one step of the compliance model: within a few percent


def test_feedback_settings_are_checked() -> None:
    with pytest.raises(ValueError, match="adaptive"):
        closed_loop.Feedback(adaptive="pid")
    with pytest.raises(ValueError, match="up axis"):
        closed_loop.Feedback(up="w")
    assert np.allclose(closed_loop.gravity_in_chassis((1.0, 0.0, 0.0, 0.0), "-z"), [0.0, 0.0, 1.0])
