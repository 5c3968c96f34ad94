"""Folding from flat (issue 24): origami vertices of any degree, sheets of several vertices,
and the verdicts on folds that no branch makes or that a branch does not reach.

Every fold is checked against an independent computation: both bodies of each hinge put
its line in the same place, and the angle reported for each hinge is the bodies'
relative rotation measured from their poses; for a sample, MuJoCo's forward kinematics
of the exported model, posed by the solved angles, close the same loop the animation
shows.  A refusal is checked too: "no branch" by a search for closed poses near flat,
"not reachable" by its figures (a closed pose short of the goal).
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon, box

import laminate
from laminate.fold.closure import closure_geometry, newton
from laminate.fold.graph import fold_mechanism
from laminate.fold.solve import fold_path, solve_fold
from laminate.layup import flexible_mid_plane

from .conftest import DESIGNS

def examples(n: int) -> settings:
    """Hypothesis settings of these tests: ``n`` examples, the same ones every run."""
    return settings(max_examples=n, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


def vertex_mapping(sectors: list[float], hole: float = 0.0, half: float = 30.0, senses: dict | None = None,
                   name: str = "vertex") -> dict:
    """A square sheet of side ``2 half`` cut by creases from its centre into ``sectors``
    (degrees, summing to 360), round a hole of diameter ``hole``; crease ``c{k}`` runs
    between faces ``f{k-1}`` and ``f{k}`` at ``sum(sectors[:k])`` degrees."""
    rays = np.radians(np.concatenate([[0.0], np.cumsum(sectors)]))
    sq = box(-half, -half, half, half)
    far = 4.0 * half
    bodies, hinges = [], []
    n = len(sectors)
    for i in range(n):
        a = np.linspace(rays[i], rays[i + 1], max(2, int(sectors[i] // 10) + 2))
        wedge = Polygon([(0.0, 0.0)] + [(far * math.cos(t), far * math.sin(t)) for t in a]).intersection(sq)
        if hole:
            wedge = wedge.difference(Point(0.0, 0.0).buffer(0.5 * hole, 64))
        bodies.append({"name": f"f{i}", "outline": [[round(x, 9), round(y, 9)] for x, y in wedge.exterior.coords[:-1]]})
        h = {"bodies": [f"f{i}", f"f{(i + 1) % n}"], "name": f"c{(i + 1) % n}"}
        if senses and h["name"] in senses:
            h["sense"] = senses[h["name"]]
        hinges.append(h)
    return {"name": name, "layup": "paper", "bodies": bodies, "hinges": hinges}


def vertex(sectors: list[float], **kw) -> laminate.Design:
    return laminate.design_from_mapping(vertex_mapping(sectors, **kw))


def _moved(t: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ np.asarray(t)[:3, :3].T + np.asarray(t)[:3, 3]


def hinge_checks(d: laminate.Design, state) -> tuple[float, float]:
    """Largest gap (mm) between where a hinge's two bodies put its line, and largest
    difference (rad) between a reported angle and the bodies' relative rotation.

    The rotation is measured independently of the solver: the child's in-plane normal to
    the hinge line (pointing into it), carried by the relative motion, rises out of the
    plane by the fold angle (positive closes the top faces)."""
    mid = flexible_mid_plane(d.layup)
    gap = angle = 0.0
    for h in d.hinges:
        line = laminate.hinge_line(d, h)
        (x0, y0), (x1, y1) = line.coords[0], line.coords[-1]
        pts = np.array([[x0, y0, mid], [x1, y1, mid]])
        a, b = (state.poses[n] for n in h.bodies)
        gap = max(gap, float(np.max(np.linalg.norm(_moved(a, pts) - _moved(b, pts), axis=1))))
        u = np.array([x1 - x0, y1 - y0, 0.0]) / math.hypot(x1 - x0, y1 - y0)
        n = np.array([-u[1], u[0], 0.0])
        c = d.body(h.bodies[1]).outline.centroid
        if (c.x - x0) * n[0] + (c.y - y0) * n[1] < 0:
            n = -n
        rel = np.linalg.inv(np.asarray(a)) @ np.asarray(b)
        rn = rel[:3, :3] @ n
        measured = math.atan2(rn[2], rn @ n)
        angle = max(angle, abs(measured - state.angles[h.name]))
    return gap, angle


def _reached(message: str) -> tuple[str, float, float]:
    m = re.search(r"fold (\S+) only to (-?[0-9.]+) deg.*closed there to ([0-9.e+-]+) mm", message)
    assert m, message
    return m.group(1), float(m.group(2)), float(m.group(3))


def no_closed_pose_near_flat(d: laminate.Design, drivers: dict[str, float], scale: float = 0.05,
                             tries: int = 10) -> bool:
    """Whether Newton from random starts finds no closed pose with the drivers at ``scale``
    of their angles and every other crease within 20 times that of flat: no branch
    leaves flat in that direction."""
    mech = fold_mechanism(d)
    g = closure_geometry(mech, "pin")
    names = [j.name for j in mech.joints]
    fixed = {names.index(k): v * scale for k, v in drivers.items()}
    free = np.array([k for k in range(len(names)) if k not in fixed])
    reach = 20.0 * scale * max(abs(v) for v in drivers.values())
    rng = np.random.default_rng(0)
    for _ in range(tries):
        q = np.zeros(len(names))
        for k, v in fixed.items():
            q[k] = v
        q[free] = rng.uniform(-reach, reach, len(free))
        q, err, _, _ = newton(mech, g, q, free, 25)
        if err < 1e-7 and np.max(np.abs(q[free])) < reach:
            return False
    return True


sectors_of = st.integers(4, 8).flatmap(
    lambda n: st.lists(st.floats(25.0, 150.0), min_size=n, max_size=n))


@examples(40)
@given(raw=sectors_of, data=st.data())
def test_random_vertices_fold_from_flat_or_say_why_in_figures_that_agree(raw, data):
    total = sum(raw)
    sectors = [s * 360.0 / total for s in raw]
    assume(max(sectors) < 170.0)
    n = len(sectors)
    d = vertex(sectors)
    mech = fold_mechanism(d)
    assert mech.dof == n - 3  # a spherical linkage of n links
    names = data.draw(st.permutations([f"c{k}" for k in range(n)]))[: n - 3]
    degs = data.draw(st.lists(st.floats(5.0, 45.0), min_size=n - 3, max_size=n - 3))
    signs = data.draw(st.lists(st.sampled_from([-1.0, 1.0]), min_size=n - 3, max_size=n - 3))
    drivers = {k: math.radians(s * v) for k, s, v in zip(names, signs, degs)}
    try:
        state = solve_fold(mech, drivers, model="pin")
    except laminate.DesignError as exc:
        text = str(exc)
        assert "\n" not in text
        if "no branch" in text:
            event(f"degree {n}: no branch from flat")
            assert no_closed_pose_near_flat(d, drivers)
        elif "not reachable" in text:
            event(f"degree {n}: a fold limit")
            hinge, reached, closed = _reached(text)
            assert closed <= 1e-3 and abs(reached) < abs(math.degrees(drivers[hinge]))
            assert reached * drivers[hinge] > 0
            share = 0.98 * math.radians(reached) / drivers[hinge]  # just short of the limit: it folds
            solve_fold(mech, {k: v * share for k, v in drivers.items()}, model="pin")
        else:
            event(f"degree {n}: past a range")
            assert "past its range" in text
        return
    event(f"degree {n}: folded")
    gap, angle = hinge_checks(d, state)
    assert gap < 1e-6 and angle < 1e-7 and state.residual < 1e-6
    assert all(state.angles[k] == pytest.approx(v) for k, v in drivers.items())
    assert state.dof == n - 3 and 1 <= state.branch <= state.branches


@examples(15)
@given(raw=st.lists(st.floats(40.0, 130.0), min_size=4, max_size=4), deg=st.floats(10.0, 40.0),
       crease=st.integers(0, 3))
def test_a_degree4_vertex_folds_in_either_mode_and_its_senses_pick_one(raw, deg, crease):
    sectors = [s * 360.0 / sum(raw) for s in raw]
    assume(max(sectors) < 165.0)
    driver = {f"c{crease}": math.radians(deg)}
    d = vertex(sectors)
    one = solve_fold(d, driver, model="pin")
    rays = np.cumsum([0.0] + sectors[:-1])
    if one.branches == 1:  # the driver on a straight line (a flat-foldable vertex): it folds alone
        assert min(abs((rays[crease] - r) % 360.0 - 180.0) for r in rays) < 1e-6
        with pytest.raises(laminate.DesignError, match="--mode 2: 1 branch leaves the flat state"):
            solve_fold(d, driver, model="pin", mode=2)
        return
    two = solve_fold(d, driver, model="pin", mode=2)
    assert one.branches == two.branches == 2 and (one.branch, two.branch) == (1, 2)
    for s in (one, two):
        gap, angle = hinge_checks(d, s)
        assert gap < 1e-6 and angle < 1e-7
    a1, a2 = (np.array([s.angles[h.name] for h in d.hinges]) for s in (one, two))
    assert np.max(np.abs(a1 - a2)) > math.radians(1.0)  # two modes, not one
    # Without senses the first is the one in which the other creases move least.
    others = [k for k, h in enumerate(d.hinges) if h.name not in driver]
    assert np.linalg.norm(a1[others]) <= np.linalg.norm(a2[others]) + 1e-9
    # Senses drawn after mode 2 make it the fold taken without --mode.
    senses = {h.name: ("valley" if v > 0 else "mountain") for h, v in zip(d.hinges, a2) if abs(v) > 1e-3}
    drawn = solve_fold(vertex(sectors, senses=senses), driver, model="pin")
    assert np.allclose([drawn.angles[h.name] for h in d.hinges], a2, atol=1e-7)


@examples(8)
@given(raw=st.integers(4, 6).flatmap(lambda n: st.lists(st.floats(40.0, 110.0), min_size=n, max_size=n)),
       data=st.data())
def test_the_animation_and_the_mjcf_export_close_the_same_loop_in_mujoco(raw, data):
    mujoco = pytest.importorskip("mujoco")
    from laminate.io.animation import animated_glb, split_glb
    from laminate.io.mesh import flat_solids
    from laminate.io.mjcf import design_model

    sectors = [s * 360.0 / sum(raw) for s in raw]
    assume(max(sectors) < 160.0)
    n = len(sectors)
    b = laminate.build(vertex(sectors))
    degs = data.draw(st.lists(st.floats(10.0, 35.0), min_size=n - 3, max_size=n - 3))
    drivers = {f"c{k}": math.radians(v) for k, v in enumerate(degs)}
    try:
        path = fold_path(b, drivers, model="pin", frames=5)
    except laminate.DesignError:
        assume(False)  # refusals are the property above's
    model = design_model(b, pose=drivers)
    m = mujoco.MjModel.from_xml_string(model.xml.decode(), assets=dict(model.meshes))
    assert m.neq == 2 and len(model.closures) == 1  # one loop, closed by two connects
    doc, binary = split_glb(animated_glb(flat_solids(b), [s.poses for s in path], [0.0, 0.5, 1.0, 1.5, 2.0]))
    nodes = {nd.get("name"): i for i, nd in enumerate(doc["nodes"])}
    channels = {(c["target"]["node"], c["target"]["path"]): doc["animations"][0]["samplers"][c["sampler"]]["output"]
                for c in doc["animations"][0]["channels"]}

    def keyframe(body: str, what: str, k: int) -> np.ndarray:
        acc = doc["accessors"][channels[(nodes[body], what)]]
        view = doc["bufferViews"][acc["bufferView"]]
        width = 3 if what == "translation" else 4
        values = np.frombuffer(binary, dtype="<f4", count=acc["count"] * width, offset=view["byteOffset"])
        return values.reshape(-1, width)[k].astype(float)

    for k, state in enumerate(path):
        qpos = mujoco.MjData(m)
        for j in range(m.njnt):
            qpos.qpos[m.jnt_qposadr[j]] = state.angles.get(m.joint(j).name, 0.0)
        mujoco.mj_forward(m, qpos)
        for e in range(m.neq):  # the loop MuJoCo closes: its connect sites coincide
            a, c = m.eq_obj1id[e], m.eq_obj2id[e]
            assert np.linalg.norm(qpos.site_xpos[a] - qpos.site_xpos[c]) < 1e-9
        for body in state.poses:  # and its bodies are where the animation has them (metres)
            i = m.body(body).id
            assert np.allclose(qpos.xpos[i], keyframe(body, "translation", k), atol=2e-6)
            q = keyframe(body, "rotation", k)  # glTF (x, y, z, w); MuJoCo (w, x, y, z)
            assert abs(abs(float(np.dot(qpos.xquat[i], [q[3], q[0], q[1], q[2]]))) - 1.0) < 1e-5
    last = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, last, m.key("pose").id)
    mujoco.mj_forward(m, last)
    for body, t in path[-1].poses.items():
        assert np.allclose(last.xpos[m.body(body).id] * 1e3, np.asarray(t)[:3, 3], atol=1e-6)


def quad_strip(seed: int) -> laminate.Design:
    """Two rows of three quadrilateral panels on a jittered grid: two generic degree-4
    vertices sharing a crease (neither flat-foldable), one degree of freedom."""
    rng = np.random.default_rng(seed)
    pts = {(i, j): (20.0 * i + rng.uniform(-4, 4), 20.0 * j + rng.uniform(-4, 4)) for i in range(4) for j in range(3)}
    bodies, hinges = [], []
    for i in range(3):
        for j in range(2):
            quad = [pts[i, j], pts[i + 1, j], pts[i + 1, j + 1], pts[i, j + 1]]
            bodies.append({"name": f"p{i}{j}", "outline": [list(p) for p in quad]})
            if i:
                hinges.append({"bodies": [f"p{i - 1}{j}", f"p{i}{j}"], "name": f"v{i}{j}"})
        hinges.append({"bodies": [f"p{i}0", f"p{i}1"], "name": f"h{i}"})
    return laminate.design_from_mapping({"name": "strip", "layup": "paper", "bodies": bodies, "hinges": hinges})


@examples(10)
@given(seed=st.integers(0, 2**31 - 1), magnitude=st.floats(5.0, 70.0), sign=st.sampled_from([-1.0, 1.0]))
def test_a_quadrilateral_mesh_of_generic_vertices_folds_by_one_hinge(seed, magnitude, sign):
    deg = sign * magnitude
    d = quad_strip(seed)
    mech = fold_mechanism(d)
    assert mech.dof == 1 and len(mech.loops) == 2
    try:
        state = solve_fold(mech, {"h1": math.radians(deg)}, model="pin")
    except laminate.DesignError as exc:
        assert "not reachable" in str(exc) or "past its range" in str(exc), str(exc)
        return
    gap, angle = hinge_checks(d, state)
    assert gap < 1e-6 and angle < 1e-7 and state.dof == 1
    assert all(abs(v) > 1e-4 for v in state.angles.values())  # generic vertices: every crease folds


def _miura_relation(angle: float, rho_z: float) -> float:
    return 2.0 * math.atan(math.cos(angle) * math.tan(0.5 * rho_z))


@examples(6)
@given(widths=st.lists(st.floats(12.0, 30.0), min_size=4, max_size=4),
       heights=st.lists(st.floats(12.0, 30.0), min_size=3, max_size=3),
       angle_deg=st.floats(45.0, 75.0), rho_deg=st.floats(20.0, 140.0))
def test_a_miura_sheet_of_uneven_panels_folds_by_the_closed_form_on_its_drawn_assignment(widths, heights,
                                                                                        angle_deg, rho_deg):
    # Columns of their own widths, rows of their own heights, one sector angle: every vertex is
    # the Miura vertex, so the sheet folds by the closed form whatever the panel sizes.
    g = math.radians(angle_deg)
    xs = np.concatenate([[0.0], np.cumsum(widths)])
    ys = np.concatenate([[0.0], np.cumsum(heights)])
    cols, rows = len(widths), len(heights)
    # Vertex (i, j) at (x_i, y_j + off_i): each zig-zag side, w_i across, rises or falls by
    # w_i / tan(g), so it makes the sector angle g with the straight creases x = x_i, mirrored
    # column to column (as designs/miura.py, whose columns are all one width).
    offs = np.concatenate([[0.0], np.cumsum([w / math.tan(g) * (1 if i % 2 == 0 else -1)
                                              for i, w in enumerate(widths)])])

    def v(i: int, j: int) -> list[float]:
        return [float(xs[i]), float(ys[j] + offs[i])]

    bodies, hinges, mv = [], [], {}
    for j in range(rows):
        for i in range(cols):
            bodies.append({"name": f"p{j}{i}", "outline": [v(i, j), v(i + 1, j), v(i + 1, j + 1), v(i, j + 1)]})
            if i + 1 < cols:
                name = f"s{j}{i + 1}"
                mv[name] = 1 if (i + j) % 2 == 1 else -1
                hinges.append({"name": name, "bodies": [f"p{j}{i}", f"p{j}{i + 1}"],
                               "sense": "valley" if mv[name] > 0 else "mountain"})
            if j + 1 < rows:
                name = f"z{j + 1}{i}"
                mv[name] = 1 if j % 2 == 0 else -1
                hinges.append({"name": name, "bodies": [f"p{j}{i}", f"p{j + 1}{i}"],
                               "sense": "valley" if mv[name] > 0 else "mountain"})
    d = laminate.design_from_mapping({"name": "uneven", "layup": "paper", "bodies": bodies, "hinges": hinges})
    rho = math.radians(rho_deg)
    state = solve_fold(d, {"z11": rho * mv["z11"]}, model="pin")
    assert state.dof == 1 and state.residual < 1e-6
    # The sector angle at every vertex is the angle between a straight crease (along y) and a
    # zig-zag one, whose slope is 1 / tan(g) per unit of x: g itself.
    rho_s = _miura_relation(g, rho)
    for name, phi in state.angles.items():
        assert phi == pytest.approx(mv[name] * (rho_s if name[0] == "s" else rho), abs=1e-6), name


# --------------------------------------------------------------------------- the issue's cases


def test_a_generic_degree4_vertex_round_a_hole_folds_at_every_angle():
    # Issue 24: sectors 70/120/100/70 (Kawasaki's sums 170/190) failed at every angle with a
    # residual below the tolerance it named.
    d = vertex([70, 120, 100, 70], hole=3.0)
    for deg in (-150, -90, -50, -10, 10, 50, 90, 150):
        for mode in (1, 2):
            try:
                s = solve_fold(d, {"c0": math.radians(deg)}, model="pin", mode=mode)
            except laminate.DesignError as exc:
                # Only a genuine limit or a hinge's range, with a closed pose to show for it.
                assert "not reachable" in str(exc) or "past its range" in str(exc), str(exc)
                if "not reachable" in str(exc):
                    assert _reached(str(exc))[2] <= 1e-3
                continue
            gap, angle = hinge_checks(d, s)
            assert gap < 1e-6 and angle < 1e-7


def test_a_degree5_vertex_folds_by_two_hinges():
    d = vertex([80, 70, 70, 70, 70])
    s = solve_fold(d, {"c0": math.radians(30), "c1": math.radians(20)}, model="pin")
    gap, angle = hinge_checks(d, s)
    assert gap < 1e-6 and angle < 1e-7 and s.dof == 2


def test_a_degree6_vertex_round_a_3mm_hole_builds_and_folds_by_three_hinges():
    # Issue 24: the hinge gaps ring the hole, cutting its disk free in the rigid layers: scrap
    # that drops out as a hole's slug does, listed, not a refusal.
    b = laminate.build(vertex([60] * 6, hole=3.0))
    assert len(b.scrap) == 1 and b.scrap[0].area == pytest.approx(math.pi * 1.5**2, rel=1e-3)
    rigid = [lb.index for lb in b.layers if lb.layer.role != "flexible"]
    assert set(b.scrap[0].layers) == set(rigid)
    for lb in b.layers:  # the sheet each layer keeps is one piece; the rigid ones drop the disk
        assert lb.remaining.geom_type == "Polygon"
        assert lb.remaining.contains(Point(0.0, 0.0)) == (lb.index not in rigid)
    from laminate.io.manifest import manifest

    listed = manifest(b)["scrap_islands"]  # the manifest reports it, with its layers
    assert [(x["area_mm2"], x["layers"]) for x in listed] == [(pytest.approx(b.scrap[0].area, rel=1e-6), rigid)]
    assert np.hypot(*listed[0]["center"]) < 1.5  # inside the hole
    s = solve_fold(b, {"c0": math.radians(30), "c1": math.radians(20), "c2": math.radians(25)}, model="pin")
    gap, angle = hinge_checks(b.design, s)
    assert gap < 1e-6 and angle < 1e-7 and s.dof == 3 and s.branches == 2


def test_a_fold_past_a_limit_names_the_hinge_and_a_closed_pose_short_of_it():
    d = vertex([80, 70, 70, 70, 70])
    with pytest.raises(laminate.DesignError, match="not reachable") as info:
        solve_fold(d, {"c1": math.radians(120), "c4": math.radians(15)}, model="pin")
    hinge, reached, closed = _reached(str(info.value))
    assert hinge == "c1" and 100.0 < reached < 120.0 and closed <= 1e-6
    s = solve_fold(d, {"c1": math.radians(reached - 0.5), "c4": math.radians(15 * (reached - 0.5) / 120)},
                   model="pin")
    assert hinge_checks(d, s)[0] < 1e-6


def test_drivers_no_branch_takes_are_refused_in_one_line_and_none_closes():
    d = vertex([60] * 6)
    drivers = {"c0": math.radians(30), "c1": math.radians(-20), "c2": math.radians(25)}
    with pytest.raises(laminate.DesignError, match=r"--fold c0=30, c1=-20, c2=25: no branch .* leaves the flat state"):
        solve_fold(d, drivers, model="pin")
    assert no_closed_pose_near_flat(d, drivers)


def test_mode_beyond_the_branches_is_an_error_listing_them():
    d = vertex([70, 120, 100, 70])
    with pytest.raises(laminate.DesignError, match=r"--mode 3: 2 branches leave the flat state .*1: .*2: .*--mode 1 to 2"):
        solve_fold(d, {"c0": 0.5}, model="pin", mode=3)


def test_the_miura_sheet_takes_its_drawn_branch_from_flat():
    d = laminate.load_design(DESIGNS / "miura.py", rows=4, cols=5)
    mv = d.notes["mv"]
    for sign in (1, -1):  # against its sense the driver folds the mirror image of the assignment
        s = solve_fold(d, {"z001-001": sign * mv["z001-001"] * math.radians(70)}, model="pin")
        assert s.dof == 1 and all(v * mv[k] * sign > 0 for k, v in s.angles.items())


def test_the_loop_limit_admits_the_20x20_miura_sheet_issue_24_previews():
    # Issue 20's bound on closed loops (dense closure analysis) came in at 300; issue 24's
    # preview of a 20x20 Miura sheet (361 loops, about a second to fold) must stay allowed,
    # and a 30x30 sheet (841) stays refused before any work.
    from laminate.fold.graph import check_loops, loop_count
    from laminate.limits import LIMITS

    d = laminate.load_design(DESIGNS / "miura.py", rows=20, cols=20)
    assert loop_count(d) == 361 <= LIMITS.closed_loops
    check_loops(d)
    with pytest.raises(laminate.DesignError, match=r"841 is more than the limit"):
        check_loops(laminate.load_design(DESIGNS / "miura.py", rows=30, cols=30))


def test_the_solver_folds_the_same_without_scipy(monkeypatch):
    # Issue 21 keeps scipy out of the base install, where `laminate preview` and `view` still
    # fold loops: without it the Jacobian is dense and the solves numpy's, to the same pose.
    import sys

    from laminate.fold.explore import default_drivers

    d = vertex([70.0, 120.0, 100.0, 70.0])
    drivers = {"c0": math.radians(30.0)}
    ref, ref_drivers = solve_fold(fold_mechanism(d), drivers, model="pin"), default_drivers(fold_mechanism(d))
    for name in ("scipy", "scipy.sparse", "scipy.linalg"):
        monkeypatch.setitem(sys.modules, name, None)
    mech = fold_mechanism(d)
    got = solve_fold(mech, drivers, model="pin")
    assert (got.branch, got.branches) == (ref.branch, ref.branches) and got.residual < 1e-6
    assert all(got.angles[k] == pytest.approx(v, abs=1e-7) for k, v in ref.angles.items())
    assert default_drivers(mech) == ref_drivers
