"""The simulated plant: exactness without errors, loop closure with them, sizes, noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spm_mechanism.kinematics import five_bar as k, rotations as r
from spm_mechanism.plants import plant as pl

DEG = math.pi / 180


def grid(n: int = 25, lim_deg: float = 60.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.radians(np.linspace(-lim_deg, lim_deg, n))
    a, b = np.meshgrid(t, t, indexing="ij")
    return a.ravel(), b.ravel()


def angle_between(R1: np.ndarray, R2: np.ndarray) -> np.ndarray:
    return r.quat_angle(r.quat_from_matrix(R1), r.quat_from_matrix(R2))


def test_no_errors_is_the_ideal_kinematics_exactly():
    t1, t2 = grid()
    e = pl.PlantErrors.none()
    assert e.is_ideal
    assert np.array_equal(pl.plate_rotation_with(e, t1, t2), k.forward(t1, t2))
    assert np.array_equal(pl.plate_rotation_with(e, t1, t2, load=np.ones(3)), k.forward(t1, t2))
    p = pl.Plant(e)
    assert np.array_equal(p.plate_rotation(t1, t2), k.forward(t1, t2))
    assert np.array_equal(p.observe(t1, t2), k.forward(t1, t2))  # no noise either


def test_zero_offsets_shift_the_servo_angles():
    t1, t2 = grid()
    e = pl.PlantErrors(servo_zero_offsets=(0.01, -0.004))
    assert np.array_equal(pl.plate_rotation_with(e, t1, t2), k.forward(t1 + 0.01, t2 - 0.004))


def tilted(seed: int, scale: float = 1.0) -> pl.PlantErrors:
    e = pl.PlantErrors.typical(seed)
    return pl.PlantErrors(hinge_tilts=np.asarray(e.hinge_tilts) * scale)  # type: ignore[arg-type]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tilted_axes_close_the_spherical_loop_exactly(seed):
    e = tilted(seed, 3.0)
    t1, t2 = grid(31, 70.0)
    Rp = pl.plate_rotation_with(e, t1, t2)
    d, _ = e.hinge_lines()
    R1 = r.axis_angle_to_matrix(d[0], t1)
    R2 = r.axis_angle_to_matrix(d[4], t2)
    assert np.allclose(Rp @ np.swapaxes(Rp, -1, -2), np.eye(3), atol=1e-12)
    # the w2 hinge line carried by the plate is the one carried by crank 2
    assert np.allclose(Rp @ d[3], R2 @ d[3], atol=1e-12)
    # the coupler is rigid: the plate's v axis keeps its built angle to crank 1's w1 axis
    assert np.allclose(np.einsum("ni,ni->n", Rp @ d[2], R1 @ d[1]), d[1] @ d[2], atol=1e-12)
    # and the plate moved: tilts matter
    assert np.max(angle_between(Rp, k.forward(t1, t2))) > 0.1 * DEG


def test_offsets_are_taken_up_by_the_flexures_with_small_rotation():
    e0 = pl.PlantErrors.typical(4)
    e = pl.PlantErrors(hinge_offsets=e0.hinge_offsets)
    t1, t2 = grid()
    d = angle_between(pl.plate_rotation_with(e, t1, t2), k.forward(t1, t2))
    # a near-spherical loop is insensitive to small offsets to first order
    assert 0 < np.max(d) < 0.05 * DEG
    # and the solution is converged: more iterations change nothing
    assert np.allclose(pl.plate_rotation_with(e, t1, t2), pl.plate_rotation_with(e, t1, t2, iterations=40), atol=1e-11)


@pytest.mark.parametrize("seed", range(6))
def test_typical_errors_move_the_plate_a_fraction_of_a_degree_to_about_a_degree(seed):
    t1, t2 = grid()
    d = angle_between(pl.plate_rotation_with(pl.PlantErrors.typical(seed), t1, t2), k.forward(t1, t2)) / DEG
    assert 0.1 < np.median(d) < 1.5
    assert np.max(d) < 3.5


def test_compliance_turns_the_plate_about_the_load():
    e = pl.PlantErrors(link_compliance=2e-4)
    tau = np.array([3.0, -4.0, 0.0])  # 5 N mm
    R0 = pl.plate_rotation_with(e, 0.2, 0.3)
    R = pl.plate_rotation_with(e, 0.2, 0.3, load=tau)
    rel = R @ R0.T
    assert math.isclose(float(angle_between(R, R0)), 2e-4 * 5.0, rel_tol=1e-9)
    assert np.allclose(rel @ tau, tau)  # the axis is the torque's direction
    with pytest.raises(ValueError, match="load"):
        pl.plate_rotation_with(e, 0.2, 0.3, load=[1.0, 2.0])


def test_vectorised_shapes_and_broadcasting():
    e = pl.PlantErrors.typical(0)
    R = pl.plate_rotation_with(e, np.zeros((4, 5)), np.linspace(-0.5, 0.5, 5))
    assert R.shape == (4, 5, 3, 3)
    flat = pl.plate_rotation_with(e, np.zeros(20), np.tile(np.linspace(-0.5, 0.5, 5), 4))
    assert np.allclose(R.reshape(20, 3, 3), flat, atol=1e-13)
    assert pl.plate_rotation_with(e, 0.1, 0.2).shape == (3, 3)
    assert np.allclose(pl.plate_rotation_with(e, 0.1, 0.2), pl.plate_rotation_with(e, [0.1], [0.2])[0], atol=1e-13)


def test_vector_form_round_trips_and_keeps_the_rest():
    e = pl.PlantErrors.typical(5)
    v = e.to_vector()
    assert v.shape == (22,) and len(pl.PlantErrors.vector_names()) == 22
    assert pl.PlantErrors.from_vector(v, e) == e
    other = pl.PlantErrors.from_vector(np.zeros(22), e)
    assert other.is_ideal and other.mocap_noise == e.mocap_noise and other.link_compliance == e.link_compliance
    with pytest.raises(ValueError, match="22 numbers"):
        pl.PlantErrors.from_vector(np.zeros(21), e)


def test_typical_sizes():
    e = pl.PlantErrors.typical(0)
    tilts = np.linalg.norm(np.asarray([pl.PlantErrors.typical(s).hinge_tilts for s in range(40)]), axis=-1)
    offs = np.linalg.norm(np.asarray([pl.PlantErrors.typical(s).hinge_offsets for s in range(40)]), axis=-1)
    assert 0.2 < math.sqrt(np.mean(tilts**2)) / DEG < 0.4
    assert 0.07 < math.sqrt(np.mean(offs**2)) < 0.13
    assert 0.03 < e.mocap_noise / DEG < 0.08 and e.link_compliance > 0
    assert pl.PlantErrors.typical(1) != pl.PlantErrors.typical(2)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"servo_zero_offsets": (0.0,)}, "servo_zero_offsets"),
        ({"hinge_tilts": np.zeros((4, 2))}, "hinge_tilts needs shape"),
        ({"hinge_offsets": np.full((5, 2), np.nan)}, "hinge_offsets has non-finite"),
        ({"mocap_noise": -1.0}, "mocap_noise"),
        ({"link_radius": 0.0}, "link_radius"),
    ],
)
def test_bad_errors_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        pl.PlantErrors(**kwargs)


def test_observe_is_seeded_and_has_the_stated_noise():
    e = pl.PlantErrors.typical(0)
    t1, t2 = grid(101)
    a, b = pl.Plant(e, seed=3), pl.Plant(e, seed=3)
    Oa, Ob = a.observe(t1, t2), b.observe(t1, t2)
    assert np.array_equal(Oa, Ob)
    assert not np.array_equal(Oa, pl.Plant(e, seed=4).observe(t1, t2))
    d = angle_between(Oa, a.plate_rotation(t1, t2))
    # per-axis std s gives an rms rotation angle of sqrt(3) s
    assert math.isclose(math.sqrt(np.mean(d**2)), math.sqrt(3) * e.mocap_noise, rel_tol=0.05)
    # a default plant has the seeded typical errors
    assert pl.Plant(seed=2).errors == pl.PlantErrors.typical(2)


@given(st.integers(0, 10_000), st.floats(-1.2, 1.2), st.floats(-1.2, 1.2))
@settings(max_examples=60, deadline=None)
def test_any_seed_and_pose_gives_a_nearby_rotation(seed, t1, t2):
    e = pl.PlantErrors.typical(seed)
    R = pl.plate_rotation_with(e, t1, t2)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and math.isclose(np.linalg.det(R), 1.0, abs_tol=1e-12)
    assert float(angle_between(R, k.forward(t1, t2))) < 6 * DEG


@settings(max_examples=8, deadline=None)
@given(st.integers(0, 10_000), st.floats(-1.2, 1.2), st.floats(-1.2, 1.2))
def test_one_pose_fast_path_equals_the_vectorised_plant(seed: int, t1: float, t2: float) -> None:
    from spm_mechanism.plants.plant import Plant, PlantErrors, plate_rotation_with

    for errors in (PlantErrors.typical(seed), PlantErrors.none()):
        one = Plant(errors).plate_rotation(t1, t2)
        assert np.allclose(one, plate_rotation_with(errors, np.array([t1]), np.array([t2]))[0], rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- other link angles

GEOMETRIES = [k.Geometry(*np.radians(a)) for a in ([90, 80, 90, 90, 80], [100, 90, 85, 95, 90], [90, 75, 90, 90, 75])]


def test_nominal_lines_are_the_right_angled_constants_and_normal_to_their_lines():
    d, n = pl.nominal_lines(None)
    assert np.array_equal(d, pl._NOMINAL) and np.array_equal(n, pl._NORMALS)
    assert pl.nominal_lines(k.Geometry())[0] is pl._NOMINAL
    for g in GEOMETRIES:
        d, n = pl.nominal_lines(g)
        ax = k.axes(0.0, 0.0, g)
        assert np.allclose(d, [ax[h] for h in pl.HINGES], atol=1e-15)
        frame = np.concatenate([d[:, None], n], 1)  # (5, 3, 3): line, tilt axes a and b
        assert np.allclose(frame @ np.swapaxes(frame, -1, -2), np.eye(3), atol=1e-12)
        assert np.allclose(np.linalg.det(frame), 1.0)


@pytest.mark.parametrize("g", GEOMETRIES)
def test_other_link_angles_without_errors_are_their_kinematics_exactly(g):
    t1, t2 = grid(15, 50.0)
    e = pl.PlantErrors(geometry=g)
    assert np.array_equal(pl.plate_rotation_with(e, t1, t2), k.forward(t1, t2, g))
    # one pose (the simulators' path) agrees too
    assert np.allclose(pl.Plant(e).plate_rotation(0.3, -0.2), k.forward(0.3, -0.2, g), atol=1e-15)


@pytest.mark.parametrize("g", GEOMETRIES)
@pytest.mark.parametrize("seed", [0, 3])
def test_other_link_angles_with_tilts_close_their_loop(g, seed):
    e = pl.PlantErrors(hinge_tilts=np.asarray(tilted(seed, 3.0).hinge_tilts), geometry=g)  # type: ignore[arg-type]
    t1, t2 = grid(21, 50.0)
    Rp = pl.plate_rotation_with(e, t1, t2)
    motion = Rp @ k.forward(0.0, 0.0, g).T  # the plate's motion from the zero pose
    d, _ = e.hinge_lines()
    R1 = r.axis_angle_to_matrix(d[0], t1)
    R2 = r.axis_angle_to_matrix(d[4], t2)
    assert np.allclose(motion @ d[3], R2 @ d[3], atol=1e-12)
    assert np.allclose(np.einsum("ni,ni->n", motion @ d[2], R1 @ d[1]), d[1] @ d[2], atol=1e-12)
    moved = angle_between(Rp, k.forward(t1, t2, g))
    assert 0.1 * DEG < np.max(moved) < 5.0 * DEG


@pytest.mark.parametrize("g", GEOMETRIES)
def test_other_link_angles_with_offsets_converge_to_a_small_rotation(g):
    e = pl.PlantErrors(hinge_offsets=pl.PlantErrors.typical(4).hinge_offsets, geometry=g)
    t1, t2 = grid(15, 50.0)
    R = pl.plate_rotation_with(e, t1, t2)
    assert 0 < np.max(angle_between(R, k.forward(t1, t2, g))) < 0.05 * DEG
    assert np.allclose(R, pl.plate_rotation_with(e, t1, t2, iterations=40), atol=1e-11)


@pytest.mark.parametrize("g", GEOMETRIES)
def test_inverse_for_other_link_angles_round_trips_the_workspace(g):
    t1, t2 = grid(21, 55.0)
    a, b = k.inverse(k.forward(t1, t2, g)[:, :, 2], g)
    assert np.allclose(a, t1, atol=1e-12) and np.allclose(b, t2, atol=1e-12)
    with pytest.raises(k.KinematicsError, match="not reached"):
        k.inverse([[0.0, 0.0, -1.0]], g)
