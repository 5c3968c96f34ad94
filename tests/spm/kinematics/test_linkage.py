"""Flat pattern to 3D: every hinge line of designs/spm.py lands on its kinematic axis."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import laminate
from spm_mechanism.kinematics import five_bar as k, linkage as lk, rotations as r

DESIGN = Path(__file__).resolve().parents[3] / "designs" / "spm.py"
AXIS_OF_RAY = {"w1": "w1", "v": "v", "w2": "w2"}


def workspace(n: int = 31, lim_deg: float = 89.0) -> tuple[np.ndarray, np.ndarray]:
    return lk.workspace_grid(math.radians(lim_deg), n)


@pytest.fixture(scope="module")
def spm_design() -> laminate.Design:
    return laminate.load_design(DESIGN)


def lift(p) -> np.ndarray:
    return np.array([p[0], p[1], 0.0])


def test_both_links_of_every_hinge_put_the_hinge_line_in_the_same_place(spm_design):
    t1, t2 = workspace()
    R = lk.link_rotations(t1, t2)
    ax = k.axes(t1, t2)
    by_pair = {(a, b): ray for a, b, ray in lk.HINGES}
    assert len(spm_design.hinges) == 3
    for hinge in spm_design.hinges:
        a, b = hinge.bodies
        ends = [lift(p) for p in laminate.hinge_line(spm_design, hinge).coords]
        for p in ends:
            pa, pb = R[a] @ p, R[b] @ p
            assert np.max(np.abs(pa - pb)) < 1e-9, hinge.name
        # and that line is the hinge axis of the kinematics, through O
        d = R[a] @ (ends[1] - ends[0])
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        axis = ax[AXIS_OF_RAY[by_pair[(a, b)]]]
        assert np.allclose(np.abs(np.sum(d * axis, -1)), 1.0, atol=1e-12), hinge.name
        assert np.max(np.linalg.norm(np.cross(R[a] @ ends[0], axis), axis=-1)) < 1e-9


def test_cranks_turn_about_their_servo_axes():
    t1, t2 = workspace()
    R = lk.link_rotations(t1, t2)
    R0 = lk.link_rotations(0.0, 0.0)
    assert np.allclose(R["crank1"] @ R0["crank1"].T, r.rot_x(t1), atol=1e-12)
    assert np.allclose(R["crank2"] @ R0["crank2"].T, r.rot_y(t2), atol=1e-12)
    for crank, ray, axis in lk.SERVO_EDGES:
        # the crank's servo edge lies on its servo axis in every pose
        e = R[crank] @ lk.flat_ray(ray)
        assert np.allclose(np.abs(e @ np.array(axis)), 1.0, atol=1e-12)


def test_plate_is_the_forward_kinematics_and_all_are_rotations():
    t1, t2 = workspace()
    R = lk.link_rotations(t1, t2)
    assert np.allclose(R["plate"], k.forward(t1, t2), atol=1e-12)
    for body, M in R.items():
        assert np.allclose(M @ np.swapaxes(M, -1, -2), np.eye(3), atol=1e-12), body
        assert np.allclose(np.linalg.det(M), 1.0), body


def test_hinged_links_turn_about_their_shared_ray():
    t1, t2 = workspace(15)
    R = lk.link_rotations(t1, t2)
    for a, b, ray in lk.HINGES:
        rel = np.swapaxes(R[a], -1, -2) @ R[b]
        h = lk.flat_ray(ray)
        assert np.allclose(rel @ h, h, atol=1e-12)


def test_fold_angles_follow_the_passive_angles():
    t1, t2 = workspace(31, 85.0)
    folds = lk.fold_angles(t1, t2)
    home = lk.fold_angles(0.0, 0.0)
    beta = k.passive_angles(t1, t2)
    for (a, b, _), i in zip(lk.HINGES, range(3)):
        name = lk.hinge_name(a, b)
        change = folds[name] - home[name]
        sign = 1.0 if np.dot(change, beta[:, i]) >= 0 else -1.0
        assert np.allclose(change, sign * beta[:, i], atol=1e-9), name
    # the flat pattern's zero pose: plate and crank 2 coplanar, the others at right angles
    assert [round(abs(math.degrees(float(v)))) for v in home.values()] == [90, 90, 0]


def test_workspace_folds_grow_with_the_workspace():
    small, big = lk.workspace_folds(math.radians(30)), lk.workspace_folds(math.radians(80))
    for name in small:
        assert big[name][0] <= small[name][0] and big[name][1] >= small[name][1]
        assert -math.pi <= big[name][0] and big[name][1] <= math.pi


alphas = st.tuples(*(st.floats(math.radians(75), math.radians(90)),) * 5)


@given(alphas, st.floats(-0.5, 0.5), st.floats(-0.5, 0.5))
@settings(max_examples=60, deadline=None)
def test_general_link_angles_keep_hinges_on_their_axes(al, t1, t2):
    g = k.Geometry(*al)
    try:
        R = lk.link_rotations(t1, t2, g)
    except k.KinematicsError:
        return
    ax = lk.rays(t1, t2, g)
    for a, b, ray in lk.HINGES:
        h = lk.flat_ray(ray, g)
        assert np.allclose(R[a] @ h, R[b] @ h, atol=1e-9)
        assert np.allclose(R[a] @ h, ax[ray], atol=1e-9)
    for body, (ra, rb) in lk.BODY_RAYS.items():
        # a link's two flat rays are its link angle apart, as in 3D
        fa, fb = lk.flat_ray(ra, g), lk.flat_ray(rb, g)
        assert math.isclose(float(fa @ fb), float(ax[ra] @ ax[rb]), abs_tol=1e-9), body
