"""Rotation helpers: round trips and composition, over random rotations."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from spm_mechanism.kinematics import rotations as r

quats = arrays(np.float64, (4,), elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 0.1)


@given(quats, quats)
@settings(max_examples=200)
def test_product_matches_matrix_product(p, q):
    assert np.allclose(r.quat_to_matrix(r.quat_mul(p, q)), r.quat_to_matrix(p) @ r.quat_to_matrix(q))


@given(quats)
@settings(max_examples=200)
def test_matrix_round_trip_is_sign_canonical(q):
    back = r.quat_from_matrix(r.quat_to_matrix(q))
    assert back[0] >= -1e-12
    assert np.allclose(r.quat_to_matrix(back), r.quat_to_matrix(q))
    assert np.allclose(back, r.quat_from_matrix(r.quat_to_matrix(-q)))


def test_elementary_rotations_agree_with_rodrigues():
    a = np.random.default_rng(0).normal(size=100)
    assert np.allclose(r.rot_x(a), r.axis_angle_to_matrix([1, 0, 0], a))
    assert np.allclose(r.rot_y(a), r.axis_angle_to_matrix([0, 1, 0], a))
    assert np.allclose(r.rot_z(a), r.quat_to_matrix(r.quat_from_axis_angle([0, 0, 1], a)))


def test_angle_between_is_sign_independent():
    q = r.quat_from_axis_angle([0, 1, 0], 0.3)
    assert np.isclose(r.quat_angle(q, -r.quat_from_axis_angle([0, 1, 0], 0.5)), 0.2)
