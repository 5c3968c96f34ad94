"""Kinematics of the spherical five-bar: conventions, round trips, Jacobian, projection."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spm_mechanism.kinematics import five_bar as k, rotations as r

LIM = math.radians(85.0)
angle = st.floats(-LIM, LIM, allow_nan=False)
any_angle = st.floats(-math.pi, math.pi, allow_nan=False)


def grid(n: int = 41, lim: float = LIM) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(-lim, lim, n)
    a, b = np.meshgrid(t, t, indexing="ij")
    return a.ravel(), b.ravel()


def skew_to_vec(W: np.ndarray) -> np.ndarray:
    return 0.5 * np.stack([W[..., 2, 1] - W[..., 1, 2], W[..., 0, 2] - W[..., 2, 0], W[..., 1, 0] - W[..., 0, 1]], -1)


# --------------------------------------------------------------------------- conventions


@given(any_angle, any_angle)
@settings(max_examples=200, deadline=None)
def test_forward_follows_the_stated_axis_construction(t1, t2):
    w1 = r.rot_x(t1) @ [0.0, 0.0, 1.0]
    w2 = r.rot_y(t2) @ [1.0, 0.0, 0.0]
    n = np.cross(w1, w2)
    if np.linalg.norm(n) < 1e-6:  # parallel singularity: v undefined
        return
    v = n / np.linalg.norm(n)
    R = k.forward(t1, t2)
    assert np.allclose(R, np.stack([w2, v, np.cross(w2, v)], -1), atol=1e-12)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(R), 1.0)
    assert k.reachable_residual(R) < 1e-15


def test_zero_pose_axes_and_batch_shapes():
    ax = k.axes(0.0, 0.0)
    assert np.allclose(ax["w1"], [0, 0, 1]) and np.allclose(ax["w2"], [1, 0, 0]) and np.allclose(ax["v"], [0, 1, 0])
    t1, t2 = np.zeros((4, 5)), np.linspace(-1, 1, 5)
    assert k.forward(t1, t2).shape == (4, 5, 3, 3)
    assert k.passive_angles(t1, t2).shape == (4, 5, 3)
    assert k.jacobian(t1, t2).shape == (4, 5, 3, 2)
    # the scalar fast path and the array path agree
    assert np.allclose(k.forward(0.3, -0.4), k.forward(np.array([0.3]), np.array([-0.4]))[0], atol=1e-15, rtol=0)


def test_passive_angles_close_both_chains():
    t1, t2 = grid(21, math.radians(89.0))
    b = k.passive_angles(t1, t2)
    R = k.forward(t1, t2)
    chain_a = r.rot_x(t1) @ r.rot_z(b[:, 0]) @ r.rot_y(b[:, 1])
    chain_b = r.rot_y(t2) @ r.rot_x(b[:, 2])
    assert np.allclose(chain_a, R, atol=1e-12)
    assert np.allclose(chain_b, R, atol=1e-12)


# --------------------------------------------------------------------------- inverse


def test_round_trip_over_the_workspace():
    t1, t2 = grid(61)
    s1, s2 = k.inverse(k.forward(t1, t2)[:, :, 2])
    assert np.max(np.abs(s1 - t1)) < 1e-9 and np.max(np.abs(s2 - t2)) < 1e-9


@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(0.02, 1))
@settings(max_examples=300, deadline=None)
def test_inverse_then_forward_reproduces_the_normal(nx, ny, nz):
    n = np.array([nx, ny, nz]) / np.linalg.norm([nx, ny, nz])
    t1, t2 = k.inverse(n)
    assert abs(t1) < math.pi / 2 and abs(t2) < math.pi / 2
    assert np.allclose(k.forward(t1, t2)[:, 2], n, atol=1e-9)


@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(0.02, 1))
@settings(max_examples=200, deadline=None)
def test_paper_inverse_kinematics_with_its_theta1_sign_flipped(nx, ny, nz):
    n = np.array([nx, ny, nz]) / np.linalg.norm([nx, ny, nz])
    t1, t2 = k.inverse(n)
    paper_t1 = math.atan(n[1] * n[2] / (n[0] ** 2 + n[2] ** 2))
    paper_t2 = math.atan(n[0] / n[2])
    assert math.isclose(t1, -paper_t1, abs_tol=1e-12)
    assert math.isclose(t2, paper_t2, abs_tol=1e-12)


@given(any_angle, any_angle)
@settings(max_examples=200, deadline=None)
def test_inverse_all_lists_every_solution(t1, t2):
    N = k.forward(t1, t2)[:, 2]
    if abs(N[2]) < 1e-6:
        return
    a, b = k.inverse_all(N)
    Rs = k.forward(a, b)
    assert np.allclose(Rs[..., :, 2], N, atol=1e-8)
    # the two plates differ by a half turn about the normal
    assert np.allclose(Rs[0] @ r.axis_angle_to_matrix(N @ Rs[0], math.pi), Rs[1], atol=1e-8)
    # the pose we started from is one of them (angles mod 2 pi)
    d = np.abs(np.angle(np.exp(1j * (a - t1)))) + np.abs(np.angle(np.exp(1j * (b - t2))))
    assert np.min(d) < 1e-6


def test_inverse_rejects_the_lower_hemisphere_and_bad_shapes():
    with pytest.raises(k.KinematicsError, match="Nz <= 0"):
        k.inverse([[0, 0, 1], [0.5, 0, -0.5]])
    with pytest.raises(k.KinematicsError, match="3 components"):
        k.inverse([0, 1])
    with pytest.raises(k.KinematicsError, match="equator"):
        k.inverse_all([1, 0, 0])


# --------------------------------------------------------------------------- projection


def random_quats(n: int, seed: int) -> np.ndarray:
    return r.quat_normalize(np.random.default_rng(seed).normal(size=(n, 4)))


@pytest.mark.parametrize("method", ["normal", "geodesic"])
def test_projection_is_idempotent_and_reachable(method):
    q = random_quats(2000, 1)
    p = k.project(q, method)
    assert np.max(k.reachable_residual(p)) < 1e-12
    assert np.max(r.quat_angle(k.project(p, method), p)) < 1e-7
    # the projection is a real orientation of the mechanism: inverse_orientation reproduces it
    t1, t2 = k.inverse_orientation(p, method)
    assert np.max(r.quat_angle(r.quat_from_matrix(k.forward(t1, t2)), p)) < 1e-7
    # matrices in, matrices out
    Rm = k.project(r.quat_to_matrix(q[:5]), method)
    assert Rm.shape == (5, 3, 3) and np.allclose(Rm, r.quat_to_matrix(p[:5]), atol=1e-9)


def test_normal_projection_keeps_the_normal_and_geodesic_is_nearest():
    q = random_quats(2000, 2)
    pn, pg = k.project(q, "normal"), k.project(q, "geodesic")
    assert np.allclose(r.quat_to_matrix(pn)[:, :, 2], r.quat_to_matrix(q)[:, :, 2], atol=1e-9)
    dn, dg = r.quat_angle(q, pn), r.quat_angle(q, pg)
    assert np.all(dg <= dn + 1e-9)
    # no sampled reachable orientation beats the geodesic projection
    rng = np.random.default_rng(3)
    ab = rng.uniform(-math.pi, math.pi, size=(4000, 2))
    reach = r.quat_from_matrix(r.rot_y(ab[:, 0]) @ r.rot_x(ab[:, 1]))
    best = np.min(r.quat_angle(q[:200, None, :], reach[None, :, :]), axis=1)
    assert np.all(dg[:200] <= best + 1e-9)


@given(angle, angle)
@settings(max_examples=200, deadline=None)
def test_inverse_orientation_round_trip(t1, t2):
    q = r.quat_from_matrix(k.forward(t1, t2))
    for method in ("normal", "geodesic"):
        s1, s2 = k.inverse_orientation(q, method)
        assert abs(s1 - t1) < 1e-9 and abs(s2 - t2) < 1e-9


# --------------------------------------------------------------------------- velocities


def fd_jacobian(f, t1, t2, h=1e-6):
    R = f(t1, t2)
    cols = []
    for d1, d2 in ((h, 0.0), (0.0, h)):
        dR = (f(t1 + d1, t2 + d2) - f(t1 - d1, t2 - d2)) / (2 * h)
        cols.append(skew_to_vec(dR @ np.swapaxes(R, -1, -2)))
    return np.stack(cols, -1)


def test_jacobian_matches_finite_differences():
    t1, t2 = grid(25)
    J = k.jacobian(t1, t2)
    assert np.max(np.abs(J - fd_jacobian(k.forward, t1, t2))) < 1e-6


def test_inverse_jacobian_inverts_the_jacobian():
    t1, t2 = grid(25)
    M, J = k.inverse_jacobian(t1, t2), k.jacobian(t1, t2)
    expect = np.broadcast_to(np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]), J.shape)
    assert np.allclose(M @ J, expect, atol=1e-9)
    # the third row is the unit constraint direction (sin theta2, 0, cos theta2)
    assert np.allclose(M[:, 2], np.stack([np.sin(t2), 0 * t2, np.cos(t2)], -1))


def printed_inverse_jacobian(t3: float, t4: float, t5: float) -> np.ndarray:
    s3, c3, s4, s5, c5 = math.sin(t3), math.cos(t3), math.sin(t4), math.sin(t5), math.cos(t5)
    return np.array([[s3, 0, -c3], [c5 * s3 / s5, -s4 / s5, c5 * c3 / s5], [-c3, 0, s3]])


def test_paper_printed_jacobian_is_inconsistent():
    # Its theta1 row has no omega_y term; the true one does wherever sin t1 sin t2 != 0.
    M = k.inverse_jacobian(0.4, 0.3)
    assert abs(M[0, 1]) > 0.05
    # and no reading of its hinge angles (any passive angle, either sign, or a servo
    # angle, as theta3..theta5) turns it into an inverse of the true Jacobian
    import itertools

    t1, t2 = 0.4, 0.3
    J = k.jacobian(t1, t2)
    cand = [*k.passive_angles(t1, t2), t1, t2]
    cand += [-c for c in cand] + [c + math.pi / 2 for c in cand]
    want = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    best = min(
        np.max(np.abs(printed_inverse_jacobian(a, b, c) @ J - want))
        for a, b, c in itertools.product(cand, repeat=3)
        if abs(math.sin(c)) > 1e-6
    )
    assert best > 0.05


# --------------------------------------------------------------------------- singularities


def test_singularity_measures():
    t1, t2 = grid(41, math.radians(89.9))
    s = k.singularity(t1, t2)
    assert np.all(s.serial > 0) and np.all(s.parallel > 0)  # working branch is singularity free
    assert np.all(s.serial <= 1 + 1e-12) and np.all(s.parallel <= 1 + 1e-12)
    # serial measure is exactly where J loses rank: sqrt(det J^T J) = serial / parallel
    J = k.jacobian(t1, t2)
    assert np.allclose(np.sqrt(np.linalg.det(np.swapaxes(J, -1, -2) @ J)), s.serial / s.parallel)
    # known singular poses: theta2 = 90 deg (servo 1 moves only the coupler), and w1 || w2
    sing = k.singularity(np.array([0.7, 0.0]), np.array([math.pi / 2, math.pi / 2]))
    assert math.isclose(float(sing.serial[0]), 0.0, abs_tol=1e-12)
    assert math.isclose(float(sing.parallel[1]), 0.0, abs_tol=1e-12)
    # at theta2 = 90 deg servo 1 indeed leaves the plate alone
    assert np.allclose(k.forward(0.1, math.pi / 2), k.forward(0.9, math.pi / 2), atol=1e-12)


# --------------------------------------------------------------------------- general link angles


def test_numerical_loop_closure_agrees_with_the_closed_form():
    t1, t2 = grid(31, math.radians(80))
    num = k.loop_closure(t1, t2, k.Geometry())
    ref = k.axes(t1, t2)
    for name in ("u1", "w1", "v", "w2", "u2"):
        assert np.allclose(num[name], ref[name], atol=1e-12), name
    # a geometry a hair off right angles takes the numerical path and stays continuous
    g = k.Geometry(*(math.pi / 2 + 1e-9,) * 5)
    assert not g.right_angled
    assert np.allclose(k.forward(t1, t2, g), k.forward(t1, t2), atol=1e-7)
    assert np.allclose(k.passive_angles(t1, t2, g), k.passive_angles(t1, t2), atol=1e-7)


alphas = st.tuples(*(st.floats(math.radians(70), math.radians(110)),) * 5)


@given(alphas, st.floats(-0.6, 0.6), st.floats(-0.6, 0.6))
@settings(max_examples=100, deadline=None)
def test_general_link_angles_hold_the_link_angles(al, t1, t2):
    g = k.Geometry(*al)
    try:
        ax = k.loop_closure(t1, t2, g)
    except k.KinematicsError:
        return  # the cones do not meet for this geometry and pose
    ang = lambda a, b: math.acos(float(np.clip(np.dot(a, b), -1, 1)))  # noqa: E731
    # link angles between the sectors' rays: u1 and u2 rays point along -u1, -u2
    assert math.isclose(ang(-ax["u2"], -ax["u1"]), al[0], abs_tol=1e-9)
    assert math.isclose(ang(-ax["u1"], ax["w1"]), al[1], abs_tol=1e-9)
    assert math.isclose(ang(ax["w1"], ax["v"]), al[2], abs_tol=1e-9)
    assert math.isclose(ang(ax["v"], ax["w2"]), al[3], abs_tol=1e-9)
    assert math.isclose(ang(ax["w2"], -ax["u2"]), al[4], abs_tol=1e-9)
    # servo axes stay put, the cranks turn about them
    assert np.allclose(ax["u1"], [1, 0, 0]) and math.isclose(float(np.dot(ax["w1"], ax["u1"])), -math.cos(al[1]))


def test_general_jacobian_matches_finite_differences():
    g = k.Geometry(math.radians(95), math.radians(85), math.radians(92), math.radians(88), math.radians(80))
    t1, t2 = grid(7, 0.5)
    J = k.jacobian(t1, t2, g)
    f = lambda a, b: k.forward(a, b, g)  # noqa: E731
    assert np.max(np.abs(J - fd_jacobian(f, t1, t2))) < 1e-6
    # and the general velocity solution agrees with the closed form at right angles
    near_right = k.Geometry(*(math.pi / 2 + 1e-12,) * 5)
    assert np.allclose(k._jacobian_general(t1, t2, near_right), k.jacobian(t1, t2), atol=1e-8)


def test_bad_link_angle_is_named():
    with pytest.raises(k.KinematicsError, match="alpha3 = 190.000"):
        k.Geometry(alpha3=math.radians(190))


# --------------------------------------------------------------------------- CLI


def run(*args: str):
    from typer.testing import CliRunner

    from spm_mechanism.cli import app

    return CliRunner().invoke(app, list(args))


def test_cli_fk_and_ik_round_trip():
    res = run("fk", "20", "-35")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert set(out) == {"rotation", "quaternion", "normal", "passive"}
    R = np.array(out["rotation"])
    assert np.allclose(R, k.forward(math.radians(20), math.radians(-35)), atol=1e-9)
    assert np.allclose(r.quat_to_matrix(out["quaternion"]), R, atol=1e-9)
    res = run("ik", *(str(x) for x in out["normal"]))
    assert res.exit_code == 0, res.output
    back = json.loads(res.stdout)
    assert math.isclose(back["theta1"], 20, abs_tol=1e-6) and math.isclose(back["theta2"], -35, abs_tol=1e-6)


def test_cli_bad_input_is_one_line_and_exit_2():
    res = run("ik", "0", "0", "-1")
    assert res.exit_code == 2 and "Nz <= 0" in res.output and "Traceback" not in res.output
    res = run("fk", "nan", "0")
    assert res.exit_code == 2 and "theta1" in res.output


def test_cli_workspace_writes_a_png(tmp_path):
    out = tmp_path / "ws.png"
    res = run("workspace", "--out", str(out), "--step", "10")
    assert res.exit_code == 0, res.output
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads(res.stdout)["out"] == str(out)
    assert [p.name for p in tmp_path.iterdir()] == ["ws.png"]


@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(0.01, 1))
@settings(max_examples=100, deadline=None)
def test_single_normal_fast_path_matches_the_array_path(nx, ny, nz):
    one = k.inverse([nx, ny, nz])
    batch = k.inverse(np.array([[nx, ny, nz]]))
    assert abs(one[0] - batch[0][0]) < 1e-14 and abs(one[1] - batch[1][0]) < 1e-14


@given(alphas, st.floats(-0.6, 0.6), st.floats(-0.6, 0.6))
@settings(max_examples=60, deadline=None)
def test_general_passive_angles_rebuild_the_links(al, t1, t2):
    g = k.Geometry(*al)
    try:
        ax, home = k.loop_closure(t1, t2, g), k.loop_closure(0.0, 0.0, g)
    except k.KinematicsError:
        return
    b1, b2, b3 = k.passive_angles(t1, t2, g)
    Rc1 = r.axis_angle_to_matrix(home["u1"], t1)
    Rc2 = r.axis_angle_to_matrix(home["u2"], t2)
    Rco = Rc1 @ r.axis_angle_to_matrix(home["w1"], b1)
    Rp = Rco @ r.axis_angle_to_matrix(home["v"], b2)
    assert np.allclose(Rco @ home["v"], ax["v"], atol=1e-9)
    assert np.allclose(Rp @ home["w2"], ax["w2"], atol=1e-9)
    assert np.allclose(Rp, Rc2 @ r.axis_angle_to_matrix(home["w2"], b3), atol=1e-9)
    assert np.allclose(Rp @ k.forward(0.0, 0.0, g), k.forward(t1, t2, g), atol=1e-9)


def test_working_branch_is_singularity_free():
    t1, t2 = grid(61, math.radians(89.5))
    assert np.all(k.singularity(t1, t2).free())
    assert not np.any(k.singularity(np.array([0.3]), np.array([math.pi / 2])).free())
