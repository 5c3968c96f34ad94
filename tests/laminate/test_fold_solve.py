"""The general fold solver (issue 11): trees, loops, mounts, degrees of freedom, bad drivers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import laminate
from laminate.fold.closure import CLOSURE_TOL
from laminate.fold.graph import fold_mechanism
from laminate.fold.solve import solve_fold
from laminate.fold.tree import fold_transforms, fold_tree
from laminate.layup import flexible_mid_plane

from .conftest import DESIGNS

SETTINGS = settings(max_examples=12, deadline=None, derandomize=True)


def _sq(x: float, y: float, w: float = 20.0) -> list[list[float]]:
    return [[x, y], [x + w, y], [x + w, y + w], [x, y + w]]


def vertex_design() -> laminate.Design:
    """Four square panels around one vertex: a degree-4 origami vertex, one loop."""
    return laminate.design_from_mapping({"name": "vertex", "layup": "paper", "bodies": [
        {"name": "q1", "outline": _sq(0, 0)}, {"name": "q2", "outline": _sq(-20, 0)},
        {"name": "q3", "outline": _sq(-20, -20)}, {"name": "q4", "outline": _sq(0, -20)}],
        "hinges": [{"bodies": ["q1", "q2"]}, {"bodies": ["q2", "q3"]}, {"bodies": ["q3", "q4"]},
                   {"bodies": ["q4", "q1"]}]})


def _moved(t: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ t[:3, :3].T + t[:3, 3]


def hinge_gaps(b: laminate.Build, poses) -> float:
    """Largest distance (mm) between where a hinge's two bodies put its line (pin model)."""
    mid = flexible_mid_plane(b.design.layup)
    worst = 0.0
    for h in b.hinges:
        pts = np.array([[x, y, mid] for x, y in h.line.coords])
        a, c = (_moved(poses[n], pts) for n in h.bodies)
        worst = max(worst, float(np.max(np.linalg.norm(a - c, axis=1))))
    return worst


@pytest.fixture(scope="module")
def spm() -> laminate.Build:
    return laminate.build(laminate.load_design(DESIGNS / "spm.py"))


@pytest.fixture(scope="module")
def spm_mech(spm):
    return fold_mechanism(spm)


def test_spm_servo_mounts_pose_the_links_as_spm_preview_over_the_workspace(spm, spm_mech):
    from spm_mechanism.cli.preview import link_motions

    mid = flexible_mid_plane(spm.design.layup)
    limit = spm.design.notes["workspace_deg"]
    for t1 in np.linspace(-limit, limit, 6):
        for t2 in np.linspace(-limit, limit, 6):
            a, c = math.radians(t1), math.radians(t2)
            s = solve_fold(spm_mech, {"servo1": a, "servo2": c}, model="pin")
            ref = link_motions(a, c, mid)
            for body in spm.design.bodies:
                pts = np.array([[x, y, z] for x, y in body.outline.exterior.coords for z in (0.0, 1.0)])
                gap = np.max(np.linalg.norm(_moved(s.poses[body.name], pts) - _moved(ref[body.name], pts), axis=1))
                assert gap < 0.01, (t1, t2, body.name, gap)
            assert s.residual < CLOSURE_TOL
            assert s.mounts == pytest.approx({"servo1": a, "servo2": c})


def test_spm_has_two_degrees_of_freedom_and_one_loop(spm_mech):
    assert spm_mech.dof == 2
    assert len(spm_mech.loops) == 1 and spm_mech.ground is None


def test_spm_under_and_over_driven_is_refused(spm_mech):
    with pytest.raises(laminate.DesignError, match="under-constrains.*2 degrees of freedom"):
        solve_fold(spm_mech, {"servo1": 0.2}, model="pin")
    with pytest.raises(laminate.DesignError, match="over-constrains"):
        solve_fold(spm_mech, {"servo1": 0.2, "servo2": 0.1, "plate-crank2": 0.3}, model="pin")


def test_spm_arc_flexures_cannot_close_the_spherical_loop(spm_mech):
    # An arc flexure's axis rises off the mid-plane as it bends, so the five axes no longer
    # meet in one point: the loop cannot close, and the message says by how much.
    with pytest.raises(laminate.DesignError, match=r"residual [0-9.e-]+ mm"):
        solve_fold(spm_mech, {"servo1": 0.2, "servo2": 0.1}, model="arc")


@SETTINGS
@given(st.lists(st.floats(-3.1, 3.1), min_size=2, max_size=2), st.sampled_from(["pin", "arc"]))
def test_tree_solve_agrees_with_fold_transforms(phis, model):
    b = laminate.build(laminate.load_design(DESIGNS / "three-link.toml"))
    tree = fold_tree(b)
    angles = {ax.name: phi for ax, phi in zip(tree.axes, phis)}
    s = solve_fold(b, angles, model=model)
    old = fold_transforms(tree, angles, model)
    for name, t in old.items():
        assert np.allclose(s.poses[name], t, atol=1e-12)
    assert s.dof == 2 and s.residual == 0.0 and s.angles == pytest.approx(angles)


def test_undriven_tree_hinges_stay_flat():
    b = laminate.build(laminate.load_design(DESIGNS / "three-link.toml"))
    s = solve_fold(b, {"base-arm": 1.0})
    assert s.angles["arm-tip"] == 0.0
    assert np.allclose(s.poses["base"], np.eye(4))


@SETTINGS
@given(st.floats(-170.0, 170.0).filter(lambda x: abs(x) > 1.0))
def test_degree4_vertex_folds_one_line_and_closes(deg):
    b = laminate.build(vertex_design())
    mech = fold_mechanism(b)
    assert mech.dof == 1
    s = solve_fold(mech, {"q1-q2": math.radians(deg)}, model="pin")
    assert hinge_gaps(b, s.poses) < 1e-6
    # A square vertex folds along one straight line: the collinear crease turns as much, the other line stays.
    assert s.angles["q3-q4"] == pytest.approx(math.radians(deg), abs=1e-7)
    assert abs(s.angles["q2-q3"]) < 1e-7 and abs(s.angles["q4-q1"]) < 1e-7


def test_degree4_vertex_driver_sets_are_checked():
    b = laminate.build(vertex_design())
    with pytest.raises(laminate.DesignError, match="under-constrains"):
        solve_fold(b, {}, model="pin")
    with pytest.raises(laminate.DesignError, match="over-constrains.*q1-q2, q2-q3"):
        solve_fold(b, {"q1-q2": 0.5, "q2-q3": 0.3}, model="pin")


def test_driving_past_the_range_or_an_unknown_joint_is_refused(spm_mech):
    b = laminate.build(laminate.load_design(DESIGNS / "three-link.toml"))
    with pytest.raises(laminate.DesignError, match=r"base-arm=190.*range of \+-180"):
        solve_fold(b, {"base-arm": math.radians(190)})
    with pytest.raises(laminate.DesignError, match="no hinge or mount named .nope. .hinges: crank1-coupler, coupler-plate, plate-crank2; mounts: servo1, servo2"):
        solve_fold(spm_mech, {"nope": 0.1})


def test_mount_errors_name_the_mount():
    base = {"name": "m", "layup": "paper", "bodies": [{"name": "a", "outline": _sq(0, 0)}]}
    with pytest.raises(laminate.DesignError, match="mount a-mount: no body named 'zz'"):
        laminate.design_from_mapping({**base, "mounts": [{"body": "zz", "line": [[0, 0], [1, 0]],
                                                         "direction": [1, 0, 0], "driver": "a-mount"}]})
    with pytest.raises(laminate.DesignError, match="has no length"):
        laminate.design_from_mapping({**base, "mounts": [{"body": "a", "line": [[0, 0], [0, 0]],
                                                         "direction": [1, 0, 0]}]})
    with pytest.raises(laminate.DesignError, match="parallel"):
        laminate.design_from_mapping({**base, "mounts": [{"body": "a", "line": [[0, 0], [1, 0]],
                                                         "direction": [1, 0, 0], "up": [2, 0, 0]}]})


def test_a_single_mount_places_its_body_on_the_axis():
    d = laminate.design_from_mapping({"name": "m", "layup": "paper", "bodies": [{"name": "a", "outline": _sq(0, 0)}],
                                      "mounts": [{"body": "a", "line": [[0, 0], [0, 20]], "point": [5, 6, 7],
                                                  "direction": [0, 0, 1], "up": [1, 0, 0], "driver": "shaft"}]})
    b = laminate.build(d)
    mid = flexible_mid_plane(d.layup)
    for phi in (0.0, 0.7):
        t = solve_fold(b, {"shaft": phi}).poses["a"]
        on_axis = _moved(t, np.array([[0.0, 0.0, mid], [0.0, 10.0, mid]]))
        assert np.allclose(on_axis, [[5, 6, 7], [5, 6, 17]])
        top = t[:3, :3] @ [0.0, 0.0, 1.0]
        assert np.allclose(top, [math.cos(phi), math.sin(phi), 0.0])


def test_a_solved_hinge_past_its_range_is_refused_by_name():
    d = vertex_design()
    hinges = [{"bodies": list(h.bodies), "range_deg": 60.0 if h.name == "q3-q4" else 180.0} for h in d.hinges]
    d = laminate.design_from_mapping({"name": "vertex", "layup": "paper",
                                      "bodies": [{"name": b.name, "outline": [list(p) for p in b.outline.exterior.coords[:-1]]}
                                                 for b in d.bodies], "hinges": hinges})
    assert solve_fold(d, {"q1-q2": math.radians(50)}, model="pin").angles["q3-q4"] == pytest.approx(math.radians(50))
    with pytest.raises(laminate.DesignError, match=r"hinge q3-q4 folds 80 deg to close the loop, past its range of \+-60"):
        solve_fold(d, {"q1-q2": math.radians(80)}, model="pin")


def test_loop_closure_is_continuous_along_the_path():
    # Poses along a fold path move by small steps: the solver never jumps branches between frames.
    from laminate.fold.solve import fold_path

    b = laminate.build(laminate.load_design(DESIGNS / "spm.py"))
    path = fold_path(b, {"servo1": math.radians(70), "servo2": math.radians(-70)}, model="pin", frames=30)
    angles = np.array([[s.angles[k] for k in sorted(s.angles)] for s in path])
    assert np.max(np.abs(np.diff(angles, axis=0))) < math.radians(15)
    assert all(s.residual < 1e-6 for s in path)


def miura_design(n: int = 3, a: float = 20.0, b: float = 20.0, s: float = 8.0) -> laminate.Design:
    """An n x n Miura-ori sheet: straight creases along x (``h``), zigzag ones across (``v``)."""
    def vertex(i: int, j: int) -> list[float]:
        return [i * a + (s if j % 2 else 0.0), j * b]

    bodies, hinges = [], []
    for i in range(n):
        for j in range(n):
            bodies.append({"name": f"p{i}-{j}",
                           "outline": [vertex(i, j), vertex(i + 1, j), vertex(i + 1, j + 1), vertex(i, j + 1)]})
            if i:
                hinges.append({"bodies": [f"p{i - 1}-{j}", f"p{i}-{j}"], "name": f"v{i}-{j}"})
            if j:
                hinges.append({"bodies": [f"p{i}-{j - 1}", f"p{i}-{j}"], "name": f"h{i}-{j}"})
    return laminate.design_from_mapping({"name": "miura", "layup": "paper", "bodies": bodies, "hinges": hinges})


def test_a_guess_picks_the_miura_branch_of_a_flat_sheet():
    d = miura_design()
    mech = fold_mechanism(d)  # from the design: its interior panels need issue 12's bridges to build
    # Near flat the sheet folds along its two straight lines on their own: 2 degrees of freedom,
    # so one driver leaves the other line free.
    with pytest.raises(laminate.DesignError, match="under-constrains the mechanism .2 degrees of freedom"):
        solve_fold(mech, {"h0-1": math.radians(60)}, model="pin")
    # The Miura mountain-valley assignment (the zig-zag lines alternate from line to line, the
    # straight ones at every vertex along them) picks the Miura branch, which has one.
    def sign(name: str) -> int:
        i, j = (int(x) for x in name[1:].split("-"))
        return (-1) ** (i + j + 1) if name[0] == "h" else (-1) ** i

    guess = {h.name: 0.3 * sign(h.name) for h in d.hinges}
    s = solve_fold(mech, {"h0-1": math.radians(60)}, model="pin", guess=guess)
    assert s.dof == 1 and s.residual < 1e-6
    gaps = 0.0
    mid = flexible_mid_plane(d.layup)
    for h in d.hinges:
        line = laminate.hinge_line(d, h)
        pts = np.array([[x, y, mid] for x, y in line.coords])
        gaps = max(gaps, float(np.max(np.linalg.norm(_moved(s.poses[h.bodies[0]], pts)
                                                     - _moved(s.poses[h.bodies[1]], pts), axis=1))))
    assert gaps < 1e-6
    # Every crease folds in the Miura mode; the straight ones alternate along their line.
    assert all(abs(v) > math.radians(30) for v in s.angles.values())
    assert s.angles["h1-1"] == pytest.approx(-s.angles["h0-1"])


@SETTINGS
@given(st.lists(st.floats(-2.5, 2.5), min_size=5, max_size=5), st.sampled_from(["pin", "arc"]))
def test_closure_jacobian_matches_finite_differences(qs, model):
    from laminate.fold.closure import closure, closure_geometry

    for mech in (fold_mechanism(laminate.load_design(DESIGNS / "spm.py")), fold_mechanism(vertex_design())):
        g = closure_geometry(mech, model)
        q = np.asarray(qs[: len(mech.joints)], dtype=float)
        _, jac, _ = closure(mech, g, q)
        h = 1e-6
        for k in range(len(q)):
            dq = np.zeros(len(q))
            dq[k] = h
            numeric = (closure(mech, g, q + dq, jacobian=False)[0] - closure(mech, g, q - dq, jacobian=False)[0]) / (2 * h)
            assert jac[:, k] == pytest.approx(numeric, abs=1e-5, rel=1e-6), (model, mech.design, k)


def test_fold_path_from_a_flat_vertex_starts_flat_and_stays_on_one_branch():
    from laminate.fold.solve import fold_path

    mech = fold_mechanism(vertex_design())
    path = fold_path(mech, {"q2-q3": math.radians(-120)}, model="pin", frames=24)
    assert all(np.allclose(t, np.eye(4)) for t in path[0].poses.values())
    assert all(v == 0.0 for v in path[0].angles.values())
    for s in path[1:]:
        assert abs(s.angles["q4-q1"] - s.angles["q2-q3"]) < 1e-7  # the x line folds as one
        assert abs(s.angles["q1-q2"]) < 1e-7 and abs(s.angles["q3-q4"]) < 1e-7
    last = solve_fold(mech, {"q2-q3": math.radians(-120)}, model="pin")
    for name, t in last.poses.items():
        assert np.allclose(path[-1].poses[name], t, atol=1e-9)


@SETTINGS
@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0))
def test_driving_a_passive_hinge_instead_of_a_servo_finds_the_same_pose(spm_mech, t1, t2):
    s = solve_fold(spm_mech, {"servo1": t1, "servo2": t2}, model="pin")
    other = solve_fold(spm_mech, {"servo1": t1, "coupler-plate": s.angles["coupler-plate"]}, model="pin")
    assert other.mounts["servo2"] == pytest.approx(t2, abs=1e-7)
    for name, t in s.poses.items():
        assert np.allclose(other.poses[name], t, atol=1e-6)


def test_a_driver_set_singular_at_the_start_is_named_as_such(spm_mech):
    # At the zero pose plate and crank 2 are coplanar and plate-crank2 is stationary in servo 2.
    with pytest.raises(laminate.DesignError, match="do not determine hinges .* singular choice"):
        solve_fold(spm_mech, {"servo1": 0.3, "plate-crank2": 0.2}, model="pin")


def _vertex_of(rays_deg: list[float], r: float = 30.0) -> laminate.Design:
    """Four panels between four creases from the origin at ``rays_deg`` (sectors under 180 deg)."""
    bodies, hinges = [], []
    for i in range(4):
        a0, a1 = math.radians(rays_deg[i]), math.radians(rays_deg[(i + 1) % 4] + (360.0 if i == 3 else 0.0))
        mid = 0.5 * (a0 + a1)
        pts = [[0.0, 0.0]] + [[r * math.cos(a), r * math.sin(a)] for a in (a0, mid, a1)]
        bodies.append({"name": f"f{i}", "outline": pts})
        hinges.append({"bodies": [f"f{i}", f"f{(i + 1) % 4}"], "name": f"c{(i + 1) % 4}"})
    return laminate.design_from_mapping({"name": "v4", "layup": "paper", "bodies": bodies, "hinges": hinges})


@SETTINGS
@given(st.lists(st.floats(30.0, 150.0), min_size=4, max_size=4).filter(lambda s: abs(sum(s) - 360.0) < 300.0),
       st.floats(5.0, 60.0), st.sampled_from(["c0", "c1"]))
def test_any_degree4_vertex_folds_by_one_crease_and_closes(sectors, deg, driver):
    total = sum(sectors)
    sectors = [s * 360.0 / total for s in sectors]  # four sectors round the vertex
    if max(sectors) >= 170.0:
        return
    rays = [sum(sectors[:i]) for i in range(4)]
    d = _vertex_of(rays)
    mech = fold_mechanism(d)
    assert mech.dof == 1
    s = solve_fold(mech, {driver: math.radians(deg)}, model="pin")
    assert s.residual < 1e-6 and s.dof == 1
    assert s.angles[driver] == pytest.approx(math.radians(deg))
    mid = flexible_mid_plane(d.layup)
    for h in d.hinges:  # every crease line where both of its panels put it
        pts = np.array([[x, y, mid] for x, y in laminate.hinge_line(d, h).coords])
        gap = np.linalg.norm(_moved(s.poses[h.bodies[0]], pts) - _moved(s.poses[h.bodies[1]], pts), axis=1)
        assert gap.max() < 1e-6


def test_a_flap_on_no_loop_stays_flat_or_follows_its_driver():
    base = vertex_design()
    d = laminate.design_from_mapping({
        "name": "vertex-flap", "layup": "paper",
        "bodies": [{"name": b.name, "outline": [list(p) for p in b.outline.exterior.coords[:-1]]} for b in base.bodies]
        + [{"name": "flap", "outline": _sq(20, 0)}],
        "hinges": [{"bodies": list(h.bodies)} for h in base.hinges] + [{"bodies": ["q1", "flap"]}]})
    mech = fold_mechanism(d)
    assert mech.dof == 2 and len(mech.bridges) == 1
    s = solve_fold(mech, {"q1-q2": 0.8}, model="pin")
    assert s.angles["q1-flap"] == 0.0 and s.residual < 1e-6
    assert np.allclose(s.poses["flap"], s.poses["q1"])  # flat on its body
    s = solve_fold(mech, {"q1-q2": 0.8, "q1-flap": -1.0}, model="pin")
    assert s.angles["q1-flap"] == -1.0 and s.angles["q3-q4"] == pytest.approx(0.8)


def test_arc_hinges_lock_a_generic_vertex_and_say_so():
    d = _vertex_of([0.0, 70.0, 160.0, 250.0])  # not flat-foldable: its arc axes do not meet
    assert solve_fold(d, {"c0": math.radians(50)}, model="pin").residual < 1e-6
    with pytest.raises(laminate.DesignError, match="over-constrains.*try --hinge-model pin"):
        solve_fold(d, {"c0": math.radians(50)}, model="arc")


def _dense_closure_jacobian(mech, g, q):
    """The closure Jacobian as it was first written: every joint's velocity at every
    loop's points, masked by the loops' paths (the reference for the sparse fill)."""
    from laminate.fold import closure as fc

    t, m, c, dc = fc.body_poses(mech, g, q)
    xa = np.swapaxes((t[g.loop_parent] @ m[g.loops])[:, :3, :] @ g.anchors_t, 1, 2)
    xb = np.swapaxes(t[g.loop_child][:, :3, :] @ g.anchors_t, 1, 2)
    omega, centre, extra = fc.joint_twists(g, t, m, c, dc)

    def velocity(x):
        r = x[:, :, None, :] - centre[None, None]
        return np.cross(omega, r) + extra

    jac = velocity(xa) * g.on_a[:, None, :, None] - velocity(xb) * g.on_b[:, None, :, None]
    return np.transpose(jac, (0, 1, 3, 2)).reshape(-1, len(q))


@pytest.mark.parametrize("name, params", [("miura.py", dict(rows=5, cols=4)), ("popup-box.py", {}),
                                          ("yoshimura.py", {}), ("spm.py", {})])
@given(seed=st.integers(0, 2**32 - 1), model=st.sampled_from(["pin", "arc"]))
@settings(max_examples=6, deadline=None)
def test_closure_jacobian_filled_at_the_loops_joints_is_the_dense_one(name, params, seed, model):
    """closure() fills its Jacobian only where a joint lies on a loop's paths (5% of the
    entries on a 20x20 Miura sheet, where the dense velocities took 5 of its 8 s)."""
    from laminate.fold import closure as fc

    mech = fold_mechanism(laminate.build(laminate.load_design(DESIGNS / name, **params)), None)
    g = fc.closure_geometry(mech, model)
    q = np.random.default_rng(seed).uniform(-1.2, 1.2, len(mech.joints))
    _, jac, _ = fc.closure(mech, g, q)
    np.testing.assert_allclose(jac, _dense_closure_jacobian(mech, g, q), rtol=0, atol=1e-12)
