"""Trajectories, Euler convention, collection profiles; collection and tracking through the simulators."""

from __future__ import annotations

import json
import os
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spm_mechanism.control import collect, tracking, trajectory
from spm_mechanism.control.trajectory import TrajectoryError
from spm_mechanism.kinematics import five_bar

angle = st.floats(-3.0, 3.0)


@given(st.floats(-3.0, 3.0), st.floats(-1.5, 1.5), st.floats(-3.0, 3.0))
def test_euler_round_trip(roll: float, pitch: float, yaw: float) -> None:
    R = trajectory.from_euler(roll, pitch, yaw)
    assert np.allclose(trajectory.from_euler(*trajectory.euler(R)), R, atol=1e-9)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)


@given(st.floats(-1.4, 1.4), st.floats(-1.4, 1.4))
def test_reachable_set_is_yaw_zero(t1: float, t2: float) -> None:
    # the module's documented convention: the mechanism reaches exactly yaw = 0
    assert abs(trajectory.euler(five_bar.forward(t1, t2))[2]) < 1e-9


@pytest.mark.parametrize("name", trajectory.BUILTIN_TRAJECTORIES)
def test_builtin_trajectories_are_reachable_and_start_home(name: str) -> None:
    traj = trajectory.builtin_trajectory(name, duration=6.0, amplitude_deg=25.0)
    assert np.allclose(traj.R[0], np.eye(3), atol=1e-12)
    assert np.max(five_bar.reachable_residual(traj.R)) < 1e-12
    proj, flags, dist = trajectory.project_trajectory(traj)
    assert not flags.any() and np.max(dist) < 1e-6
    tilt = np.degrees(np.arccos(np.clip(traj.R[:, 2, 2], -1, 1)))
    assert 20.0 < tilt.max() < 25.0 * math.sqrt(2) + 1e-6


def test_trajectory_interpolates_between_samples() -> None:
    traj = trajectory.builtin_trajectory("euler-sweep", duration=3.0, amplitude_deg=20.0, dt=0.01)
    for k in (0, 17, 150, len(traj.t) - 1):
        assert np.allclose(traj.at(float(traj.t[k])), traj.R[k], atol=1e-12)
    mid = traj.at(0.5 * float(traj.t[17] + traj.t[18]))
    ang = lambda A, B: math.acos(min(1.0, (np.trace(A.T @ B) - 1) / 2))  # noqa: E731
    assert ang(mid, traj.R[17]) <= ang(traj.R[17], traj.R[18]) + 1e-9
    assert np.allclose(traj.at(-1.0), traj.R[0]) and np.allclose(traj.at(99.0), traj.R[-1])


def test_csv_trajectory_with_yaw_is_projected_and_counted(tmp_path) -> None:
    p = tmp_path / "yaw.csv"
    t = np.linspace(0, 2, 21)
    lines = ["t,roll,pitch,yaw"] + [f"{ti},{10 * math.sin(ti)},{5.0},{20 * ti}" for ti in t]
    p.write_text("\n".join(lines) + "\n")
    traj = trajectory.load_trajectory(str(p))
    proj, flags, dist = trajectory.project_trajectory(traj)
    assert flags.sum() == 20 and not flags[0]  # every sample but yaw = 0 at t = 0
    assert np.max(five_bar.reachable_residual(proj.R)) < 1e-9
    # the geodesic projection is never farther than the yaw-free orientation with the same roll and pitch
    e = trajectory.euler(traj.R)
    alt = trajectory.from_euler(e[:, 0], e[:, 1], 0 * e[:, 2])
    alt_dist = np.arccos(np.clip((np.einsum("nij,nij->n", traj.R, alt) - 1) / 2, -1, 1))
    assert np.all(dist <= alt_dist + 1e-9)


def test_csv_quaternion_trajectory(tmp_path) -> None:
    p = tmp_path / "q.csv"
    p.write_text("t,qw,qx,qy,qz\n0,1,0,0,0\n1,-0.9961946980917455,-0.08715574274765817,0,0\n")
    traj = trajectory.load_trajectory(str(p))
    assert np.allclose(trajectory.euler(traj.at(1.0)), [math.radians(10), 0, 0], atol=1e-12)
    assert np.allclose(trajectory.euler(traj.at(0.5)), [math.radians(5), 0, 0], atol=1e-3)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("t,a,b\n0,1,2\n", "line 1: header"),
        ("t,roll,pitch,yaw\n0,0,0,0\n0,1,1,1\n", "time not increasing at sample 1"),
        ("t,roll,pitch,yaw\n0,0,0,0\n1,x,1,1\n", "line 3: column roll"),
        ("t,qw,qx,qy,qz\n0,0,0,0,0\n1,1,0,0,0\n", "line 2: quaternion has norm"),
        ("t,roll,pitch,yaw\n0,0,0,0\n", "at least 2 samples"),
    ],
)
def test_bad_trajectory_files(tmp_path, text: str, match: str) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(TrajectoryError, match=match):
        trajectory.load_trajectory(str(p))


def test_unknown_trajectory_name() -> None:
    with pytest.raises(TrajectoryError, match="unknown trajectory 'spiral'"):
        trajectory.load_trajectory("spiral")


@given(st.integers(1, 12), st.floats(0.5, 60.0), st.integers(0, 10_000), st.floats(0.2, 3.0))
@settings(max_examples=40)
def test_profiles_stay_inside_limits_and_speed(n: int, duration: float, seed: int, vmax: float) -> None:
    limits = [(-1.0, 0.9), (-0.8, 1.1)]
    profiles = collect.make_profiles(n, duration, limits, seed=seed, max_velocity=vmax)
    t = np.linspace(0, duration, 400)
    for prof in profiles:
        pos = np.array([prof.position(ti) for ti in t])
        vel = np.array([prof.velocity(ti) for ti in t])
        for i, (lo, hi) in enumerate(limits):
            assert lo < pos[:, i].min() and pos[:, i].max() < hi
        assert np.all(np.abs(vel) <= vmax + 1e-9)
        assert all(p <= vmax + 1e-9 for p in prof.peak_velocity())
        # the velocity is the derivative of the position
        h = 1e-6
        fd = (np.array(prof.position(1.0 + h)) - np.array(prof.position(1.0 - h))) / (2 * h)
        assert np.allclose(fd, prof.velocity(1.0), atol=1e-5)
    centers = {p.center for p in profiles}
    assert len(centers) == n  # distinct
    assert json.loads(json.dumps([p.to_json() for p in profiles]))


# --------------------------------------------------------------------------- through the simulators

from spm_mechanism import dataset  # noqa: E402
from spm_mechanism.identification import identify


@pytest.fixture(scope="module")
def sim_data():
    """Three 1.5 s paths collected through the virtual bus and the NatNet simulator."""
    from spm_mechanism import sim
    from spm_mechanism.hardware.mocap import NatNetClient
    from spm_mechanism.hardware.servo import ServoPair

    with sim.start(seed=0) as h, ServoPair(h.port) as servos, NatNetClient(h.mocap_address) as mc:
        lim = [(-0.6, 0.6), (-0.6, 0.6)]
        profiles = collect.make_profiles(3, 1.5, lim, seed=5, max_velocity=1.0)
        data = collect.collect(servos, mc, profiles, 1.5, max_velocity=1.0, meta={"source": "sim"})
        truth = h.truth
    return data, truth


def test_collect_through_the_simulators(sim_data, tmp_path) -> None:
    data, _ = sim_data
    assert list(data.paths) == [0, 1, 2]
    for k in data.paths:
        t = data.t[data.path == k]
        assert np.all(np.diff(t) > 0) and 1.3 < t[-1] < 1.6
    assert np.all(np.abs(data.theta) < 0.6)
    assert np.allclose(np.linalg.norm(data.q0, axis=1), 1.0) and np.allclose(np.linalg.norm(data.q1, axis=1), 1.0)
    assert data.meta["paths"] == 3 and len(data.meta["profiles"]) == 3
    p, _ = dataset.write(data, tmp_path / "sim.csv")
    back = dataset.read(p)
    assert len(back) == len(data) and back.meta["source"] == "sim"


def test_calibrated_model_from_sim_data_finds_the_hidden_marker_frames(sim_data) -> None:
    from spm_mechanism.kinematics.rotations import quat_to_matrix

    data, truth = sim_data
    model = identify.fit_calibrated(data)
    for got, key in ((model.frames.chassis, "q_chassis_marker"), (model.frames.plate, "q_plate_marker")):
        want = quat_to_matrix(truth["q_" + key[2:]])
        ang = math.degrees(math.acos(min(1.0, (np.trace(got.T @ want) - 1) / 2)))
        assert ang < 0.5  # gauge directions share a few tenths with the hinge tilts
    assert max(identify.mae_deg(model, data)) < 0.15


def test_track_through_the_simulators(sim_data, tmp_path) -> None:
    from spm_mechanism import report, sim
    from spm_mechanism.hardware.mocap import NatNetClient
    from spm_mechanism.hardware.servo import ServoPair

    data, _ = sim_data
    model = identify.fit_calibrated(data)
    traj = trajectory.builtin_trajectory("normal-circle", duration=2.0, amplitude_deg=15.0)
    with sim.start(seed=0) as h, ServoPair(h.port) as servos, NatNetClient(h.mocap_address) as mc:
        lim = list(zip(servos.limits.lower, servos.limits.upper))
        # the lookahead leads the servos' lag behind a moving goal (44 ms at the default Position P Gain)
        res = tracking.track(servos, mc, model, traj, rate=200.0, settle=0.3, limits=lim, lookahead=0.045)
    st = res.stats()
    assert st["lookahead_ms"] == pytest.approx(45.0)
    assert st["cycles"] == len(res.t) > 50
    assert np.all(np.diff(res.t) > 0)
    assert st["projected"] == 0 and st["clipped_goals"] == 0
    assert st["pointing_mae_deg"] < 1.0  # the servos lag the moving goal a little
    assert set(st["timing"]) >= {"rate_hz", "period_mean_ms", "period_p99_ms", "work_p99_ms", "overruns"}
    out = report.write_track(res, tmp_path / "track")
    assert sorted(p.name for p in out.iterdir()) == ["euler.png", "manifest.json", "track.csv", "track.json",
                                                    "virtual_point.png"]
    assert json.loads((out / "track.json").read_text())["cycles"] == st["cycles"]


def test_cli_device_errors_exit_2(tmp_path) -> None:
    from typer.testing import CliRunner

    from spm_mechanism.cli import app

    runner = CliRunner()
    r = runner.invoke(app, ["collect", "--out", str(tmp_path / "d.csv"), "--sim", "--port", "/dev/null"])
    assert r.exit_code == 2 and "either --sim or --port" in r.stderr
    r = runner.invoke(app, ["collect", "--out", str(tmp_path / "d.csv")])
    assert r.exit_code == 2 and "--sim" in r.stderr
    r = runner.invoke(app, ["track", "euler-sweep", "--model", str(tmp_path / "none.npz"), "--sim"])
    assert r.exit_code == 2 and "none.npz" in r.stderr
    r = runner.invoke(app, ["track", "spiral", "--model", str(tmp_path / "none.npz"), "--sim"])
    assert r.exit_code == 2
    assert not (tmp_path / "d.csv").exists()


@given(st.floats(0.0, 0.05))
@settings(max_examples=15, deadline=None)
def test_estimate_lag_finds_a_known_delay(lag: float) -> None:
    traj = trajectory.builtin_trajectory("normal-circle", duration=4.0, amplitude_deg=20.0, dt=0.001)
    t = np.arange(0.5, 3.5, 0.005)
    desired = np.stack([traj.at(float(ti)) for ti in t])
    actual = np.stack([traj.at(float(ti - lag)) for ti in t])
    n = len(t)
    res = tracking.TrackResult("normal-circle", "test", 200.0, t, desired, np.zeros(n, bool), np.zeros(n),
                               np.zeros((n, 2)), np.zeros((n, 2)), actual, np.zeros(n))  # fmt: skip
    assert abs(tracking.estimate_lag(res) - lag) <= 0.0011


def test_machine_description_names_the_cpu_model_and_cores(tmp_path) -> None:
    from pathlib import Path

    from spm_mechanism import report

    text = report.machine_description()
    assert f"{os.cpu_count()} cores" in text
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        names = [ln.split(":", 1)[1].strip() for ln in cpuinfo.read_text().splitlines() if ln.lower().startswith("model name")]
        if names:
            assert text.startswith(names[0])
    # the CPU model comes from the machine, not a fixed phrase
    fake = tmp_path / "cpuinfo"
    fake.write_text("processor\t: 0\nmodel name\t: Example CPU 9000 @ 1.00GHz\n")
    assert report.machine_description(fake).startswith("Example CPU 9000 @ 1.00GHz, ")


def test_reproduce_writes_a_complete_report(tmp_path) -> None:
    # The whole experiment at toy size: collect, identify both ways, track three ways.
    from spm_mechanism import report

    md = report.reproduce(tmp_path / "rep", paths=2, duration=1.0, hidden=8, track_duration=1.0, track_amplitude=8.0,
                          speed_durations=(1.0,))  # fmt: skip
    text = md.read_text()
    assert "| theta1 MAE, held-out whole paths (deg) |" in text and "0.61" in text
    for name in ("prediction_mlp.png", "prediction_calibrated_paths.png", "track_calibrated-lookahead_euler-sweep_point.png"):
        assert f"]({name})" in text and (md.parent / name).stat().st_size > 0
    results = json.loads((md.parent / "results.json").read_text())
    assert results["rows"] == len(dataset.read(md.parent / "data.csv"))
    # the closed-loop row, and the machine the timings came from (not a fixed phrase)
    # (cycles only need to show the loop ran: how many fit in its 1 s depends on the machine's load)
    closed = results["track_calibrated-closed-loop_euler-sweep"]
    assert "closed loop (mocap feedback)" in text and closed["cycles"] > 10 and closed["pointing_mae_deg"] is not None
    assert "pointing_mae_synced_deg" in closed
    assert f"{os.cpu_count()} cores" in text and results["machine"] in text
    # the speed table: each loop at the duration asked, and the same path retimed (issue 25)
    assert "## Speed: open, closed, closed + dynamics" in text and "| 1 s, --retime (" in text
    loops = [(r["loop"], r["retime"]) for r in results["speed"]]
    assert loops == [("open", False), ("closed", False), ("dynamics", False), ("dynamics", True)]
    assert results["speed"][-1]["duration_s"] > 1.0 and results["dynamics"]["identify_seconds"] > 0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging folder left
