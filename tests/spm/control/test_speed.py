"""Fast motion (issue 25): the servos' limits, the path check, retiming, and the dynamics feedforward."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spm_mechanism.control import closed_loop, limits, retime, tracking, trajectory
from spm_mechanism.control.feedforward import DynamicClosedLoop
from spm_mechanism.hardware.datasheet import XM430_W350
from spm_mechanism.identification.dynamics import Dynamics, ServoResponse

from ..clocks import Clock
from .test_closed_loop import LoadedRig, _ideal_model

LIM = limits.MotionLimits(velocity=2.0, acceleration=40.0, jerk=800.0, source="test")


def _sine(amp: float, freq: float):
    """A path ``theta = amp sin(2 pi f t)`` on both servos, as ``check_path`` takes it (any duration, same shape)."""
    T = 1.0 / freq

    def path_at(d: float):
        t = np.linspace(0.0, d, 4001)
        th = amp * np.sin(2 * np.pi * t / d)
        return [(t, np.stack([th, 0.5 * th], axis=-1))]

    return path_at, T


@given(st.floats(0.05, 1.0), st.floats(0.2, 2.0))
@settings(max_examples=30, deadline=None)
def test_check_finds_the_peaks_and_the_shortest_duration_keeps_within(amp: float, freq: float) -> None:
    path_at, T = _sine(amp, freq)
    c = limits.check_path(path_at, T, LIM)
    w = 2 * np.pi / T
    # (differences over 10 ms read a 2 Hz sine's peaks a percent or two low)
    assert c.peak_velocity[0] == pytest.approx(amp * w, rel=0.01)
    assert c.peak_acceleration[0] == pytest.approx(amp * w * w, rel=0.03)
    assert c.peak_velocity[1] == pytest.approx(0.5 * c.peak_velocity[0])
    # the shortest duration is where the worse of the two ratios is 1 (speed ~ 1/D, acceleration ~ 1/D^2)
    want = T * max(amp * w / LIM.velocity, math.sqrt(amp * w * w / LIM.acceleration))
    assert c.shortest == pytest.approx(want, rel=0.03)
    assert c.ok == (c.shortest <= T)
    assert limits.check_path(path_at, c.shortest * 1.01, LIM).ok
    assert not limits.check_path(path_at, c.shortest * 0.97, LIM).ok


def test_warning_names_the_limit_the_servo_where_and_the_shortest_duration() -> None:
    path_at, T = _sine(0.5, 1.5)  # 4.7 rad/s and 44 rad/s^2 peaks on servo 1: over 2 and 40
    c = limits.check_path(path_at, T, LIM)
    w = c.warning("the path")
    assert c.exceeded == ["velocity", "acceleration"]
    assert "theta1 needs 270 deg/s at t = 0.00 s" in w and "velocity limit of 115 deg/s" in w
    assert "acceleration limit of 2292 deg/s^2" in w and f"{c.shortest:.2f} s" in w and "\n" not in w
    assert limits.check_path(*_sine(0.01, 1.0), LIM).warning() is None


def test_datasheet_limits_fall_along_the_speed_torque_line_and_stop_at_the_velocity_limit() -> None:
    r = XM430_W350
    free = limits.servo_limits()
    assert free.velocity == pytest.approx(r.velocity_limit)  # 45.8 rpm: under the motor's 46 rpm
    assert free.acceleration == pytest.approx(r.stall_torque / r.reflected_inertia)
    half = limits.servo_limits(load_torque=0.5 * r.stall_torque)
    assert half.velocity == pytest.approx(0.5 * r.no_load_speed) and half.acceleration == pytest.approx(0.5 * free.acceleration)
    assert limits.servo_limits(speed_cap=1.0).velocity == 1.0
    assert "speed capped at 57 deg/s" in limits.servo_limits(speed_cap=1.0).source


def test_builtin_euler_sweep_is_checked_where_the_issue_says() -> None:
    # 4 s asks 4.93 rad/s of servo 2 in the combined part; the servos give 4.80, and near that speed the motor has
    # next to no torque left to accelerate with (its speed-torque line ends at 4.82 rad/s)
    lim = limits.servo_limits()
    c4 = limits.trajectory_check(trajectory.builtin_trajectory("euler-sweep", 4.0, 30.0), _ideal_model(), lim)
    assert c4.exceeded == ["velocity", "acceleration"] and 3.2 < c4.velocity_at[1] < 3.4
    assert c4.acceleration_allowed[1] < 0.1 * lim.acceleration and "at its speed there" in (c4.warning() or "")
    assert 4.0 < c4.shortest < 4.2
    assert limits.trajectory_check(trajectory.builtin_trajectory("euler-sweep", 8.0, 30.0), _ideal_model(), lim).ok


@pytest.fixture(scope="module")
def retimed() -> tuple[trajectory.Trajectory, retime.Retimed]:
    traj = trajectory.builtin_trajectory("euler-sweep", 2.0, 30.0)
    return traj, retime.retime(traj, _ideal_model(), limits.servo_limits())


def test_retime_keeps_the_path_and_keeps_within_the_limits(retimed) -> None:
    traj, r = retimed
    model = _ideal_model()
    out = r.trajectory
    # the same orientations: every retimed sample lies on the original path (its dense resampling)
    dense = np.stack([traj.quaternion_at(t) for t in np.linspace(0.0, traj.duration, 40001)])
    q = np.stack([out.quaternion_at(t) for t in out.t[::7]])
    gap = 2 * np.degrees(np.arccos(np.clip(np.abs(q @ dense.T).max(axis=1), -1.0, 1.0)))
    assert gap.max() < 0.05
    # from rest to rest, within the margin of every limit (jerk included)
    t, th = limits.servo_path(out, model)
    _, v, a, j = limits.derivatives(t, th)
    lim = limits.servo_limits().scaled(retime.RETIME_MARGIN)
    assert np.abs(v).max() <= lim.velocity * 1.02 and np.abs(a).max() <= lim.acceleration * 1.02
    assert np.abs(j).max() <= lim.jerk * 1.05 and r.peak_jerk <= lim.jerk * 1.001
    assert np.abs(v[0]).max() < 0.05 and np.abs(v[-1]).max() < 0.05
    assert limits.trajectory_check(out, model, limits.servo_limits()).ok


def test_retime_is_faster_than_slowing_the_path_down_uniformly(retimed) -> None:
    traj, r = retimed
    shortest = limits.trajectory_check(traj, _ideal_model(), limits.servo_limits()).shortest
    assert r.duration < 0.9 * shortest  # the slow stretches speed up, the fast ones slow down
    assert r.to_json()["duration_s"] == r.duration


# --------------------------------------------------------------------------- the feedforward, on a simulated clock


class ProfileRig(LoadedRig):
    """:class:`LoadedRig` whose ``configure`` sets the servos' Profile Velocity as ServoPair does (0: ``max_velocity``)."""

    def __init__(self, clock: Clock, max_velocity: float = XM430_W350.velocity_limit, **kw: object) -> None:
        super().__init__(clock, **kw)
        self.max_velocity = max_velocity

    def configure(self, mode: str = "position", profile_velocity: float = 0.0, **_kw: object) -> None:
        from spm_mechanism.hardware.protocol import ADDR_PROFILE_VELOCITY, RAD_S_PER_VELOCITY_UNIT, u32

        pv = min(profile_velocity, self.max_velocity) if profile_velocity > 0 else self.max_velocity
        for s in self.servos:
            s.write(ADDR_PROFILE_VELOCITY, u32(max(1, int(round(pv / RAD_S_PER_VELOCITY_UNIT)))))


def _servo_response(delay: float = 0.0, tau: float = 0.0) -> Dynamics:
    v = XM430_W350.velocity_limit
    return Dynamics(ServoResponse((delay, delay), (tau, tau), (v, v), (1e4, 1e4), (0.0, 0.0), 0.0025, 800), None, 0.0)


def _track(policy: tracking.Policy, traj: trajectory.Trajectory, **kw: float) -> tracking.TrackResult:
    clock = Clock()
    rig = ProfileRig(clock, **kw)
    return tracking.run(rig, rig, _ideal_model(), traj, policy, rate=200.0, settle=0.3, clock=clock, sleep=clock.sleep,
                        max_gap=1.0)  # fmt: skip


@pytest.fixture(scope="module")
def identified() -> Dynamics:
    """The rig's servo response as ``spm collect --excite`` and ``spm identify`` find it (on the simulated clock)."""
    from spm_mechanism.control import collect
    from spm_mechanism.identification.dynamics import fit_servo_response

    clock = Clock()
    rec = collect.excite(ProfileRig(clock), 2.0, [(-0.8, 0.8)] * 2, clock=clock, sleep=clock.sleep)
    fit = fit_servo_response(rec["t"], rec["goal_t"], np.radians(rec["goal_deg"]), np.radians(rec["theta_deg"]))
    return Dynamics(fit, None, 0.0)


def test_dynamics_feedforward_tracks_the_4_s_sweep_under_payload_better_than_the_closed_loop(identified) -> None:
    traj = trajectory.builtin_trajectory("euler-sweep", 4.0, 30.0)
    fb = closed_loop.Feedback(max_velocity=XM430_W350.velocity_limit)
    plain = tracking.pointing_synced_deg(_track(closed_loop.ClosedLoop(fb), traj))
    res = _track(DynamicClosedLoop(identified, fb), traj)
    dyn = tracking.pointing_synced_deg(res)
    assert res.method.endswith("+closed-loop+dynamics") and res.io["closed_loop"]["dynamics"]
    # the 4 s sweep asks more than the motor gives near its top speed (test above) and turns at speed where its parts
    # meet: 0.32 deg here against the closed loop's 0.73 (0.46 before the steps were spread: step_spans)
    assert dyn.mean() < 0.5 * plain.mean() and dyn.mean() < 0.36


def test_feedforward_speeds_are_capped_and_a_step_does_not_overshoot() -> None:
    t = np.arange(0.0, 2.0, 0.005)
    pitch = np.where(t >= 0.5, math.radians(20.0), 0.0)
    step = trajectory.Trajectory("step", t, trajectory.from_euler(np.zeros_like(t), pitch, np.zeros_like(t)))
    fb = closed_loop.Feedback(max_velocity=1.0)
    res = _track(DynamicClosedLoop(_servo_response(), fb), step, max_velocity=1.0)
    v = np.abs(res.servo[10:, 1] - res.servo[:-10, 1]) / (res.t[10:] - res.t[:-10])  # over 50 ms: ticks are 1.5 mrad
    assert 0.9 < v.max() < 1.05  # the Profile Velocity the run configured holds the servo's speed
    n = res.actual[:, :, 2]
    ok = ~np.isnan(n[:, 0])
    got = np.degrees(np.arctan2(n[ok, 0], n[ok, 2]))
    assert got.max() < 20.0 + 1.0


def test_feedforward_settings_are_checked() -> None:
    with pytest.raises(ValueError, match="span"):
        DynamicClosedLoop(_servo_response(), span=0.0)
    with pytest.raises(ValueError, match="max_span"):
        DynamicClosedLoop(_servo_response(), max_span=math.nan)
    with pytest.raises(ValueError, match="velocity limit"):
        limits.MotionLimits(0.0, 1.0, 1.0, "x")


def _rotating_record(rate: float, age: float, n: int = 400) -> tracking.TrackResult:
    """A 200 Hz record of a plate turning about x at ``rate`` rad/s, each cycle's frame captured ``age`` s earlier,
    the plate exactly on its path at every capture."""
    t = np.arange(n) * 0.005
    desired = trajectory.from_euler(rate * t, np.zeros(n), np.zeros(n))
    ft = t - age
    actual = trajectory.from_euler(rate * ft, np.zeros(n), np.zeros(n))
    early = ft < 0.0  # captured before the record began: no frame at hand yet
    actual[early], ft[early] = np.nan, np.nan
    z = np.zeros((n, 2))
    return tracking.TrackResult("spin", "test", 200.0, t, desired, np.zeros(n, dtype=bool), np.zeros(n), z, z, actual,
                                np.zeros(n), frame_t=ft)  # fmt: skip


@given(st.floats(0.1, 4.0), st.floats(0.0, 0.01))
@settings(max_examples=25, deadline=None)
def test_latest_frame_floor_is_the_paths_speed_times_the_frames_age(rate: float, age: float) -> None:
    res = _rotating_record(rate, age)
    floor = tracking.pointing_age_deg(res)
    assert floor is not None
    # the normal turns at ``rate``: between the capture and the cycle it moved rate x age (interpolation aside)
    assert floor == pytest.approx(math.degrees(rate * age), rel=1e-3, abs=1e-5)  # arccos near 1: ~1e-6 deg
    s = res.stats()
    # a plate exactly on its path: no error at capture, and the latest-frame figure is exactly its floor
    assert s["pointing_mae_synced_deg"] == pytest.approx(0.0, abs=1e-4)
    assert s["pointing_mae_deg"] == pytest.approx(s["pointing_mae_age_deg"], rel=1e-3, abs=1e-5)


@given(st.floats(0.2, 0.8), st.floats(0.3, 4.0), st.floats(-1.0, 1.0), st.floats(40.0, 200.0))
@settings(max_examples=40, deadline=None)
def test_step_spans_widen_about_a_velocity_step_only(at: float, dv: float, v0: float, accel: float) -> None:
    from spm_mechanism.control.feedforward import MAX_SPAN, step_spans

    t = np.arange(0.0, 1.0, 0.001)
    th = v0 * t + dv * np.maximum(t - at, 0.0)  # the speed jumps by dv at ``at``
    h = step_spans(t, np.stack([th, -0.5 * th], axis=-1), 0.01, accel)
    want = min(max(dv / accel, 0.01), MAX_SPAN)
    near = np.abs(t - at) < 0.5 * want
    # (the path starts and ends at speed: steps too, widened there)
    far = (np.abs(t - at) > want + 0.011) & (t > MAX_SPAN + 0.011) & (t < 1.0 - MAX_SPAN - 0.011)
    assert np.all(h[far] == 0.01)  # a straight run asks no acceleration: the narrow differences stay
    # (within the grid: a step between two samples reads up to a sample over the span, 1 ms in 10, smaller)
    assert h[near].max() == pytest.approx(want, rel=0.11) and np.all(h[near] >= 0.01)
    if dv / accel > 0.011:  # widened: over the step the second difference asks no more than ``accel``
        i = int(np.argmin(np.abs(t - at)))
        H = h[i]
        a = (np.interp(t[i] + H, t, th) - 2 * th[i] + np.interp(t[i] - H, t, th)) / H**2
        assert abs(a) <= accel * 1.12 or H == MAX_SPAN


def test_step_spans_wider_than_the_path_widen_all_of_it() -> None:
    """Regression: a max_span longer than the path ran the dilation past the path's ends (mismatched slices)."""
    from spm_mechanism.control.feedforward import step_spans

    t = np.arange(0.0, 1.0, 0.001)
    th = np.stack([np.maximum(t - 0.5, 0.0) * 2.0, np.zeros_like(t)], axis=-1)
    h = step_spans(t, th, 0.01, 1.0, max_span=5.0)  # the step asks 2 s either way: all of the path
    assert np.all(h >= 1.0) and h.max() == pytest.approx(2.0, rel=0.11)


def test_a_path_the_servo_can_follow_keeps_the_narrow_differences() -> None:
    from spm_mechanism.control.feedforward import step_spans

    t = np.arange(0.0, 2.0, 0.001)
    c = 1.0 - np.cos(2 * np.pi * t)  # from rest to rest, at most 4 pi^2 rad/s^2 a unit
    th = np.stack([0.5 * c, -0.8 * c], axis=-1)
    assert np.all(step_spans(t, th, 0.01, 40.0) == 0.01)
    assert np.all(step_spans(t, th, 0.01, math.inf) == 0.01)


def test_a_path_that_starts_at_speed_is_tracked_from_a_run_up_that_is_recorded() -> None:
    """The 4 s sweep starts at 140 deg/s on one servo: the loop runs from before the path's start (its first cycles
    recorded with the start as their desired orientation), and the widened start takes the initial jerk off."""
    traj = trajectory.builtin_trajectory("euler-sweep", 4.0, 30.0)
    fb = closed_loop.Feedback(max_velocity=XM430_W350.velocity_limit)
    policy = DynamicClosedLoop(_servo_response(0.0, 0.045), fb)
    res = _track(policy, traj)
    rep = res.io["closed_loop"]
    assert policy.preroll > 0.01 and rep["preroll_ms"] == pytest.approx(policy.preroll * 1e3)
    assert res.t[0] == pytest.approx(-policy.preroll, abs=0.006)  # one 200 Hz cycle
    early = res.t < 0
    assert early.sum() >= 2 and np.allclose(res.desired[early], res.desired[0])
    assert np.allclose(res.desired[0], traj.R[0], atol=1e-9)
    assert res.t[-1] <= traj.duration and len(res.t) == pytest.approx((traj.duration + policy.preroll) * 200.0, abs=3)
    # the first goals climb: no step to the speed the path starts at
    jumps = np.abs(np.diff(res.goal[: early.sum() + 4, 0]))
    assert jumps.max() < math.radians(3.0)
    # the differences never widened (max_span at most span): no run-up, the first goal jumps as it did before
    p1 = DynamicClosedLoop(_servo_response(0.0, 0.045), fb, max_span=0.01)
    r1 = _track(p1, traj)
    assert p1.preroll == 0.0 and r1.t[0] >= 0.0 and r1.io["closed_loop"]["max_span_ms"] == pytest.approx(10.0)
    start = res.goal[0, 0]  # the run-up's first goal: the path's start, not yet left
    assert abs(r1.goal[0, 0] - start) > 2 * jumps.max()
    # a path from rest: no run-up
    rest = trajectory.builtin_trajectory("normal-circle", 4.0, 20.0)
    p2 = DynamicClosedLoop(_servo_response(0.0, 0.045), fb)
    r2 = _track(p2, rest)
    assert p2.preroll == 0.0 and r2.t[0] >= 0.0
