"""Per-layer geometry (issue 23): cuts in some layers only, bodies on some layers only,
slits, as properties of generated designs, and every bad use as one line.

The reference each layer is held to is computed here from the design alone: the
bodies on that layer, less every hole, rivet and clearance hole, the layer's own cuts
and (rigid and adhesive layers) the hinge strips; not by the build.
"""

from __future__ import annotations

import math
import re

import ezdxf
import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Polygon, box
from typer.testing import CliRunner

import laminate
from laminate.design.layers import body_layers, cut_layers
from laminate.geometry import Circle, drop_slivers, union
from laminate.io import dxf
from laminate.manufacture.strips import strip_with_ends

from .conftest import DESIGNS, cut_polygon
from .test_build import check_build_rules
from .test_supports import EPS, grid_mapping, outside

runner = CliRunner()
PAPER = [lay.name for lay in laminate.preset("paper").layers]


def toml_text(data: dict) -> str:
    """A design mapping as TOML: plain keys first, then an array of tables per list of
    tables (nested tables inline), which is all a design file needs."""
    import json

    def value(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(v)
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, dict):
            return "{" + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + "}"
        return "[" + ", ".join(value(x) for x in v) + "]"

    tables = {k: v for k, v in data.items() if isinstance(v, list) and v and all(isinstance(x, dict) for x in v)}
    lines = [f"{k} = {value(v)}" for k, v in data.items() if k not in tables]
    for k, rows in tables.items():
        for row in rows:
            lines.append(f"\n[[{k}]]")
            lines += [f"{key} = {value(v)}" for key, v in row.items()]
    return "\n".join(lines) + "\n"


def hairlines(paths, half: float = 1e-4):
    """Slits as hairline strips, to see what they cut apart."""
    return union(LineString(p.points).buffer(half, cap_style="flat") for p in paths)


def reference(b: laminate.Build, i: int):
    """What layer ``i`` keeps, from the design alone (no supports)."""
    d = b.design
    lay = d.layup.layers[i]
    present = [body for body in d.bodies if i in body_layers(d.layup, body)]
    keep = union(b.outlines[body.name] for body in present)
    gone = [h for body in d.bodies for h in body.holes]
    gone += [Circle(r.center, r.diameter).polygon() for r in b.rivets]
    gone += [ch.geometry for ch in b.clearance_holes]
    gone += [c.outline for body in d.bodies for c in body.cuts if i in cut_layers(d.layup, body, c)]
    if lay.role != "flexible":
        gone += [strip_with_ends(h.line, h.gap, b.outlines[h.bodies[0]], b.outlines[h.bodies[1]], b.tol)
                 for h in b.hinges]
    return drop_slivers(keep.difference(union(gone))) if gone else keep


def check_layered(b: laminate.Build) -> None:
    """Every invariant of a build with per-layer geometry."""
    d = b.design
    reliefs = union(Circle(r.center, r.diameter).polygon() for r in b.reliefs)
    align = union(c.polygon() for c in b.alignment_holes)
    for lb in b.layers:
        # Each layer one piece after its first pass, seen from its cut contours and its slits.
        cuts = [cut_polygon(c) for c in lb.cuts] + [align]
        left = drop_slivers(b.sheet.difference(union(cuts)))
        if lb.slits:
            left = drop_slivers(left.difference(hairlines(lb.slits)))
        assert left.geom_type == "Polygon", f"layer {lb.layer.name} falls apart"
        # Each layer keeps exactly what the design puts on it (bridges and reliefs aside).
        ref = reference(b, lb.index)
        assert outside(lb.device, ref) < EPS, lb.layer.name
        assert outside(ref, lb.device, reliefs) < EPS, lb.layer.name
        # The release frees exactly this layer's device.
        released = lb.remaining.intersection(b.footprint).difference(reliefs)
        assert released.symmetric_difference(lb.device).area < 1e-4
    # A body has material only on its layers.
    for body in d.bodies:
        mine = body_layers(d.layup, body)
        for lb in b.layers:
            if lb.index not in mine:
                assert lb.device.intersection(b.outlines[body.name]).area < EPS, (body.name, lb.layer.name)
    # Slits: each one open path, the release's in the release, the others in their layers' files.
    release = [s for s in b.slits if not s.layers]
    assert [s.path for s in release] == list(b.release_slits)
    for lb in b.layers:
        assert list(lb.slits) == [s.path for s in b.slits if lb.index in s.layers]
    assert len(b.slits) == sum(len(body.slits) for body in d.bodies)
    # The released device is one piece, its release slits included.
    freed = b.device.difference(hairlines(b.release_slits)) if b.release_slits else b.device
    assert len([p for p in getattr(freed, "geoms", [freed]) if p.area > EPS]) == 1
    # Bridges stay inside reliefs, and no layer keeps bridge material.
    for br in b.bridges:
        assert br.geometry.difference(reliefs).area < 1e-9
    # Cut files: one open LWPOLYLINE per slit, the rest closed; ezdxf's auditor finds nothing.
    docs = dxf.documents(b)
    for rel, doc in docs.items():
        assert not doc.audit().has_errors, rel
        opened = [e for e in doc.modelspace().query("LWPOLYLINE") if not e.closed]
        want = b.release_slits if rel == "release.dxf" else b.layers[int(rel[7:9])].slits
        assert len(opened) == len(want), rel
        assert all(e.dxf.layer == "CUT" for e in opened)
        assert sorted(tuple(map(tuple, np.round([p[:2] for p in e.get_points()], 9))) for e in opened) == \
            sorted(tuple(map(tuple, np.round(w.points, 9))) for w in want)


# ------------------------------------------------------------------ generated designs

def _turn(angle: float, origin: tuple[float, float]):
    c, s = math.cos(angle), math.sin(angle)
    return lambda x, y: [origin[0] + c * x - s * y, origin[1] + s * x + c * y]


@st.composite
def layered_chains(draw):
    """A chain of links, turned and moved, with random pockets and windows (rectangles
    or circles, by layer names or roles) in the left half of each link, random slits
    (through the release or in some layers, some from the link's bottom edge) in its
    right half, and maybe a tail on some layers only on top of one link."""
    n = draw(st.integers(2, 4))
    tr = _turn(draw(st.floats(-math.pi, math.pi)), (draw(st.floats(-50, 50)), draw(st.floats(-50, 50))))
    lengths = [draw(st.floats(30.0, 44.0)) for _ in range(n)]
    widths = [draw(st.floats(20.0, 30.0)) for _ in range(n)]
    margin = 0.5 * laminate.layup.hinge_gap(laminate.preset("paper"), math.pi) + 1.0  # clear of every hinge gap
    bodies, x = [], 0.0
    for i, (L, w) in enumerate(zip(lengths, widths)):
        body = {"name": f"b{i}", "outline": [tr(x, 0), tr(x + L, 0), tr(x + L, w), tr(x, w)]}
        half = 0.5 * L
        cuts = []
        for _ in range(draw(st.integers(0, 2))):
            if draw(st.booleans()):
                which = {"layers": draw(st.lists(st.sampled_from(PAPER), min_size=1, max_size=4, unique=True))}
            else:
                which = {"roles": draw(st.lists(st.sampled_from(["rigid", "adhesive", "flexible"]), min_size=1,
                                                max_size=2, unique=True))}
            cx = x + draw(st.floats(margin + 3.0, half - 3.0))
            cy = draw(st.floats(4.0, w - 4.0))
            r = draw(st.floats(1.0, 2.5))
            if draw(st.booleans()):
                cuts.append({**which, "center": tr(cx, cy), "diameter": 2 * r})
            else:
                cuts.append({**which, "outline": [tr(cx - r, cy - r), tr(cx + r, cy - r), tr(cx + r, cy + r),
                                                  tr(cx - r, cy + r)]})
        if cuts:
            body["cuts"] = cuts
        slits = []
        cells = draw(st.integers(0, 3))
        for k in range(cells):  # each slit in its own cell of the right half: they never meet
            cw = (half - margin) / max(cells, 1)
            x0 = x + half + k * cw + 0.4
            x1 = x0 + cw - 0.8
            if draw(st.booleans()):  # from the bottom edge upwards
                pts = [tr(x0 + 0.5 * (x1 - x0), 0.0), tr(x0 + 0.5 * (x1 - x0), draw(st.floats(2.0, w - 3.0)))]
            else:
                y0, y1 = draw(st.floats(1.0, w - 1.0)), draw(st.floats(1.0, w - 1.0))
                pts = [tr(x0, y0), tr(x1, y1)]
            slit = {"points": pts}
            if draw(st.booleans()):
                slit["layers"] = draw(st.lists(st.sampled_from(PAPER), min_size=1, max_size=3, unique=True))
            slits.append(slit)
        if slits:
            body["slits"] = slits
        bodies.append(body)
        x += L
    if draw(st.booleans()):  # a tail on some layers only, on top of one link, no hinge
        k = draw(st.integers(0, n - 1))
        x0 = sum(lengths[:k]) + margin
        x1 = sum(lengths[:k + 1]) - margin
        w = widths[k]
        roles = draw(st.sampled_from([["flexible"], ["flexible", "adhesive"]]))
        bodies.append({"name": "tail", "roles": roles,
                       "outline": [tr(x0, w), tr(x1, w), tr(x1, w + 12.0), tr(x0, w + 12.0)]})
    hinges = [{"bodies": [f"b{i}", f"b{i + 1}"], "range_deg": 180.0} for i in range(n - 1)]
    return {"name": "layered", "layup": "paper", "bodies": bodies, "hinges": hinges}


@given(layered_chains())
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_generated_pockets_windows_slits_and_tails_keep_every_invariant(mapping):
    b = laminate.build(laminate.design_from_mapping(mapping))
    check_layered(b)
    check_build_rules(b)


@st.composite
def pocketed_grids(draw):
    """A tessellation (its interior panels islands in the rigid layers) with pockets in
    some panels: the islands stay held by bridges, the pockets only in their layers."""
    rows, cols = draw(st.integers(3, 4)), draw(st.integers(3, 4))
    m = grid_mapping(rows, cols, draw(st.floats(20.0, 28.0)), draw(st.floats(0.0, 0.05)), draw(st.integers(0, 10**6)))
    for body in m["bodies"]:
        if draw(st.booleans()):
            xs = [p[0] for p in body["outline"]]
            ys = [p[1] for p in body["outline"]]
            cx, cy = sum(xs) / len(xs), sum(ys) / len(ys)
            r = draw(st.floats(1.0, 3.0))
            layers = draw(st.lists(st.sampled_from(PAPER), min_size=1, max_size=3, unique=True))
            body["cuts"] = [{"layers": layers, "center": [cx, cy], "diameter": 2 * r}]
    return m


@given(pocketed_grids())
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_pockets_in_tessellation_islands_leave_bridges_and_reliefs_to_hold_them(mapping):
    b = laminate.build(laminate.design_from_mapping(mapping))
    check_layered(b)
    assert b.bridges and {r.center for r in b.reliefs} == {br.vertex for br in b.bridges}


def test_keep_outs_that_cut_a_link_free_in_the_rigid_layers_leave_it_to_a_bridge():
    """A middle link hinged at both ends with keep-out strips along both long sides in
    its rigid and adhesive layers is an island there: one bridge holds it, its relief
    frees it, and without supports the error names the link and the per-layer cuts."""
    from .conftest import chain_mapping

    m = chain_mapping([30, 30, 30], [30, 30, 30], rivets=False)
    m["bodies"][1]["cuts"] = [{"roles": ["rigid", "adhesive"], "outline": [[30, 0], [60, 0], [60, 3], [30, 3]]},
                              {"roles": ["rigid", "adhesive"], "outline": [[30, 27], [60, 27], [60, 30], [30, 30]]}]
    b = laminate.build(laminate.design_from_mapping(m))
    check_layered(b)
    assert len(b.bridges) == 1 and len(b.reliefs) == 1 and "b1" in b.bridges[0].bodies
    # The bridge starts past the keep-out, where both links have rigid material.
    assert b.bridges[0].start == pytest.approx(3.0 + 0.05, abs=1e-6)
    m["sheet"] = {"supports": "none"}
    with pytest.raises(laminate.DesignError, match=r"layer 'rigid-bottom' \(00\): the rigid material of body 'b1' is "
                                                   r"cut free by hinge gaps, holes and per-layer cuts"):
        laminate.build(laminate.design_from_mapping(m))


# ------------------------------------------------------------------ what each feature does

BASE = {"name": "base", "outline": [[0, 0], [50, 0], [50, 30], [0, 30]]}


def mapping(*bodies, hinges=()):
    return {"name": "t", "layup": "paper", "bodies": [dict(b) for b in bodies], "hinges": list(hinges)}


def test_a_pocket_removes_material_from_its_layers_only():
    pocket = {"layers": ["rigid-top", "adhesive-top"], "outline": [[10, 8], [30, 8], [30, 22], [10, 22]]}
    plain = laminate.build(laminate.design_from_mapping(mapping(BASE)))
    b = laminate.build(laminate.design_from_mapping(mapping({**BASE, "cuts": [pocket]})))
    for p, lb in zip(plain.layers, b.layers):
        lost = p.device.difference(lb.device).area
        assert lost == pytest.approx(280.0 if lb.layer.name in pocket["layers"] else 0.0, abs=1e-9)
        assert lb.device.difference(p.device).area < 1e-9
    check_layered(b)


def test_a_round_window_by_roles_is_cut_as_a_circle_in_the_rigid_and_adhesive_layers():
    window = {"roles": ["rigid", "adhesive"], "center": [25, 15], "diameter": 6}
    b = laminate.build(laminate.design_from_mapping(mapping({**BASE, "cuts": [window]})))
    for lb in b.layers:
        circles = [c for c in lb.cuts if isinstance(c, Circle)]
        assert [round(c.diameter, 9) for c in circles] == ([6.0] if lb.layer.role != "flexible" else [])
        assert lb.device.area == pytest.approx(1500.0 - (9 * math.pi if lb.layer.role != "flexible" else 0), rel=1e-4)


def test_a_flexible_tail_meets_its_neighbour_without_a_hinge_and_moves_with_it():
    tail = {"name": "tail", "roles": ["flexible"], "outline": [[-20, 5], [0, 5], [0, 25], [-20, 25]]}
    arm = {"name": "arm", "outline": [[50, 0], [80, 0], [80, 30], [50, 30]]}
    d = laminate.design_from_mapping(mapping(BASE, tail, arm, hinges=[{"bodies": ["base", "arm"]}]))
    b = laminate.build(d)
    check_layered(b)
    assert b.welds == (("base", "tail"),)
    for lb in b.layers:
        on = lb.device.intersection(box(-20, 5, 0, 25)).area
        assert on == pytest.approx(400.0 if lb.layer.role == "flexible" else 0.0, abs=1e-6)
    # Folded about its hinge from the arm, the tail keeps to the base.
    from laminate.fold.solve import solve_fold
    from laminate.fold.tree import fold_transforms, fold_tree

    moved = fold_transforms(fold_tree(b, "arm"), {"base-arm": 1.2})
    assert np.allclose(moved["tail"], moved["base"]) and not np.allclose(moved["base"], np.eye(4))
    state = solve_fold(b, {"base-arm": 0.7})
    assert np.allclose(state.poses["tail"], state.poses["base"])


def test_a_flexible_tail_is_in_the_simulation_models_with_the_material_it_has(tmp_path):
    import mujoco

    from laminate.io.mjcf import mjcf_model
    from laminate.io.urdf import urdf_model
    from laminate.layup import MATERIALS

    tail = {"name": "tail", "roles": ["flexible"], "outline": [[-20, 5], [0, 5], [0, 25], [-20, 25]]}
    b = laminate.build(laminate.design_from_mapping(mapping(BASE, tail)))
    model = mjcf_model(b)
    for name, data in model.meshes.items():
        (tmp_path / name).write_bytes(data)
    (tmp_path / "m.xml").write_bytes(model.xml)
    mj = mujoco.MjModel.from_xml_path(str(tmp_path / "m.xml"))
    assert mj.njnt == 0 and mj.nbody == 3  # the world, the base and the tail welded to it
    flex = [lay for lay in b.design.layup.layers if lay.role == "flexible"]
    mass = sum(400.0 * lay.thickness * MATERIALS[lay.material.name].density * 1e-6 for lay in flex)
    tail_id = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, "tail")
    assert mj.body_mass[tail_id] == pytest.approx(mass, rel=1e-6)
    assert b'type="fixed"' in urdf_model(b).xml


def test_slits_are_open_paths_in_the_release_and_in_their_layers_files():
    slits = [{"points": [[40, 5], [40, 25]]}, {"points": [[45, 0], [45, 20], [48, 24]], "layers": ["polyester"]}]
    b = laminate.build(laminate.design_from_mapping(mapping({**BASE, "slits": slits})))
    check_layered(b)
    assert len(b.release_slits) == 1 and b.layers[3].slits == (b.slits[1].path,)
    from laminate.io import svg

    files = svg.render(b)
    assert files["release.svg"].count(b'<path d="M 40.0 -5.0 L 40.0 -25.0" ') == 1
    assert b'M 45.0 0.0 L 45.0 -20.0 L 48.0 -24.0"' in files["layers/03-polyester.svg"]
    assert all(b"M 45.0" not in v for k, v in files.items() if k != "layers/03-polyester.svg")


def test_designs_without_per_layer_geometry_keep_their_manifest_keys(builds):
    from laminate.io.manifest import manifest

    for b in builds.values():
        assert not {"bodies", "cuts", "slits", "welds", "parts"} & set(manifest(b))


def test_the_manifest_lists_cuts_slits_welds_and_body_layers():
    from laminate.io.manifest import manifest

    tail = {"name": "tail", "roles": ["flexible"], "outline": [[-20, 5], [0, 5], [0, 25], [-20, 25]]}
    cut = {"layers": ["rigid-top"], "center": [25, 15], "diameter": 6}
    b = laminate.build(laminate.design_from_mapping(mapping(
        {**BASE, "cuts": [cut], "slits": [{"points": [[40, 5], [40, 25]]}]}, tail)))
    m = manifest(b, formats=("dxf", "svg"))
    assert m["bodies"][1] == {"name": "tail", "layers": ["fabric-bottom", "polyester", "fabric-top"]}
    assert m["cuts"][0]["layers"] == ["rigid-top"] and m["cuts"][0]["area"] == pytest.approx(9 * math.pi, rel=3e-3)
    assert m["slits"] == [{"body": "base", "index": 0, "points": [[40.0, 5.0], [40.0, 25.0]], "cut_by": "release",
                           "layers": [], "files": ["release.dxf", "release.svg"]}]
    assert m["welds"] == [["base", "tail"]] and m["parts"] == []


def test_the_solids_show_cuts_slits_and_partial_bodies():
    from laminate.io.mesh import SLIT_WIDTH, flat_solids

    tail = {"name": "tail", "roles": ["flexible"], "outline": [[-20, 5], [0, 5], [0, 25], [-20, 25]]}
    cut = {"layers": ["rigid-top"], "outline": [[10, 8], [30, 8], [30, 22], [10, 22]]}
    b = laminate.build(laminate.design_from_mapping(mapping(
        {**BASE, "cuts": [cut], "slits": [{"points": [[40, 5], [40, 25]]}]}, tail)))
    solids = {s.name: s for s in flat_solids(b)}
    assert {n for n in solids if n.startswith("tail/")} == {"tail/fabric-bottom", "tail/polyester", "tail/fabric-top"}
    t = {lay.name: lay.thickness for lay in b.design.layup.layers}
    assert solids["base/rigid-top"].volume == pytest.approx((1500 - 280 - 20 * SLIT_WIDTH) * t["rigid-top"], rel=1e-6)
    assert solids["base/rigid-bottom"].volume == pytest.approx((1500 - 20 * SLIT_WIDTH) * t["rigid-bottom"], rel=1e-6)


# ------------------------------------------------------------------ bad uses: one line, exit 2

ARM = {"name": "arm", "outline": [[50, 0], [80, 0], [80, 30], [50, 30]]}
HINGED = [{"bodies": ["base", "arm"]}]
TAIL = {"name": "tail", "roles": ["flexible"], "outline": [[-20, 5], [0, 5], [0, 25], [-20, 25]]}
HOLES = [{"center": [15, 15], "diameter": 4}, {"center": [35, 15], "diameter": 4}]

BAD = {
    "cut-outside-its-body": (mapping({**BASE, "cuts": [{"layers": ["rigid-top"], "outline": [[40, 5], [60, 5],
                                                                                            [60, 10], [40, 10]]}]}),
                             r"body 'base': cut 0 is not inside the body \(50\.000 mm\^2 outside it"),
    "cut-unknown-layer": (mapping({**BASE, "cuts": [{"layers": ["rigid-tp"], "center": [20, 15], "diameter": 4}]}),
                          r"body 'base' cut 0: unknown layer 'rigid-tp' \(layers of 'paper': rigid-bottom, "),
    "cut-unknown-role": (mapping({**BASE, "cuts": [{"roles": ["stiff"], "center": [20, 15], "diameter": 4}]}),
                         r"body 'base' cut 0: unknown role 'stiff' \(roles: rigid, adhesive, flexible\)"),
    "cut-without-layers": (mapping({**BASE, "cuts": [{"center": [20, 15], "diameter": 4}]}),
                           r"body 'base' cut 0: give the layers it cuts"),
    "cut-on-a-layer-its-body-lacks": (mapping(BASE, {**TAIL, "cuts": [{"layers": ["rigid-top"], "center": [-10, 15],
                                                                        "diameter": 4}]}),
                                      r"body 'tail' cut 0: layer 'rigid-top' is not one of the body's layers "
                                      r"\(fabric-bottom, polyester, fabric-top\)"),
    "cut-empties-a-rigid-layer": (mapping({**BASE, "cuts": [{"layers": ["rigid-top"], "outline": BASE["outline"]}]}),
                                  r"body 'base': the hinge gaps \(none\) and holes and cuts leave it no rigid material "
                                  r"in layer 'rigid-top' \(06"),
    "body-unknown-layer": (mapping(BASE, {"name": "tail", "layers": ["flex"], "outline": TAIL["outline"]}),
                           r"body 'tail': unknown layer 'flex'"),
    "body-layers-and-roles": (mapping(BASE, {**TAIL, "layers": ["polyester"]}),
                              r"body 'tail': give layers or roles, not both"),
    "partial-bodies-sharing-no-layer": (mapping(BASE, {**TAIL, "name": "stiff", "roles": ["rigid"]},
                                                {**TAIL, "name": "tail", "outline": [[-40, 5], [-20, 5], [-20, 25],
                                                                                     [-40, 25]]}),
                                        r"bodies 'stiff' and 'tail' touch along 20\.000 mm but share no layer and "
                                        r"have no hinge"),
    "full-bodies-touching-without-a-hinge": (mapping(BASE, ARM),
                                             r"bodies 'base' and 'arm' touch along 30\.000 mm but have no hinge"),
    "hinge-on-a-body-without-flexible-layers": (
        mapping(BASE, {**ARM, "roles": ["rigid", "adhesive"]}, hinges=HINGED),
        r"hinge base-arm: body 'arm' has no layer 'fabric-bottom'; a hinge bends the flexible layers"),
    "slit-outside-its-body": (mapping({**BASE, "slits": [{"points": [[40, 5], [40, 45]]}]}),
                              r"body 'base': slit 0 leaves the body \(15\.000 mm of it outside"),
    "slit-from-edge-to-edge": (mapping({**BASE, "slits": [{"points": [[40, 0], [40, 30]]}]}),
                               r"body 'base': slit 0 cuts the body in 2 pieces"),
    "slit-meets-a-hinge-gap": (mapping({**BASE, "slits": [{"points": [[40, 15], [49.5, 15]]}]}, ARM, hinges=HINGED),
                               r"body 'base': slit 0 meets the gap of hinge base-arm at \(49\.500, 15\.000\) "
                               r"\(0\.500 mm from its line, inside the 3\.065 mm gap\)"),
    "slits-meet": (mapping({**BASE, "slits": [{"points": [[30, 5], [30, 25]]}, {"points": [[20, 15], [40, 15]]}]}),
                   r"slit 0 of body 'base' and slit 1 of body 'base' meet at \(30\.000, 15\.000\)"),
    "slit-splits-a-layer": (mapping({**BASE, "holes": HOLES, "slits": [
        {"points": [[15, 17], [35, 17]], "layers": ["rigid-top"]},
        {"points": [[15, 13], [35, 13]], "layers": ["rigid-top"]}]}),
        r"slits 0 of body 'base', 1 of body 'base' split layer 'rigid-top' \(06\) into 2 pieces before the release"),
    "slit-unknown-layer": (mapping({**BASE, "slits": [{"points": [[40, 5], [40, 25]], "layers": ["kapton"]}]}),
                           r"body 'base' slit 0: unknown layer 'kapton'"),
    "slit-one-point": (mapping({**BASE, "slits": [{"points": [[40, 5]]}]}), r"body 'base' slit 0 needs at least 2 "),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_every_bad_use_is_one_line_naming_it_and_exit_2(case, tmp_path):
    data, pattern = BAD[case]
    f = tmp_path / "bad.toml"
    f.write_text(toml_text(data))
    from laminate.cli import app

    r = runner.invoke(app, ["build", str(f), "--out", str(tmp_path / "out")])
    assert r.exit_code == 2, (case, r.output)
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.output
    assert re.search(pattern, lines[0]), lines[0]
    assert not (tmp_path / "out").exists()


def test_a_bad_use_through_the_real_command_is_one_line_and_exit_2(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    data, pattern = BAD["slit-meets-a-hinge-gap"]
    (tmp_path / "bad.toml").write_text(toml_text(data))
    r = subprocess.run([str(Path(sys.executable).parent / "laminate"), "build", "bad.toml"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and re.search(pattern, r.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


def test_python_designs_get_the_same_checks():
    body = laminate.Body("base", box(0, 0, 50, 30), cuts=(laminate.LayerCut(box(40, 5, 60, 10), ("rigid-top",)),))
    with pytest.raises(laminate.DesignError, match=r"body 'base': cut 0 is not inside the body"):
        laminate.validate(laminate.Design("py", laminate.preset("paper"), (body,)))
    with pytest.raises(laminate.DesignError, match=r"slit 0 must be a laminate.Slit"):
        laminate.validate(laminate.Design("py", laminate.preset("paper"),
                                          (laminate.Body("base", box(0, 0, 50, 30), slits=([(0, 0), (1, 1)],)),)))


# ------------------------------------------------------------------ the shipped designs

def test_motor_gripper_has_its_pocket_in_the_top_layers_and_its_tail_in_the_flexible_ones():
    d = laminate.load_design(DESIGNS / "motor-gripper.toml")
    b = laminate.build(d)
    check_layered(b)
    check_build_rules(b)
    pocket, window = box(13, 8, 37, 28), Circle((25, 33), 5).polygon()
    for lb in b.layers:
        top = lb.layer.name in ("rigid-top", "adhesive-top")
        assert lb.device.intersection(pocket).area == pytest.approx(0.0 if top else 480.0, abs=1e-6)
        assert lb.device.intersection(window).area < 1e-6 if lb.layer.role != "flexible" else \
            lb.device.intersection(window).area == pytest.approx(window.area, rel=1e-9)
        tail = lb.device.intersection(b.outlines["tail"]).area
        assert (tail > 300) == (lb.layer.role == "flexible")
    assert b.welds == (("palm", "tail"),)
    from laminate.fold.graph import fold_mechanism

    assert fold_mechanism(b).dof == 2  # the two fingers; the tail moves with the palm


def test_kirigami_sheet_is_one_body_cut_by_a_lattice_of_release_slits():
    for rows, cols in ((7, 4), (4, 2), (9, 5)):
        d = laminate.load_design(DESIGNS / "kirigami.py", rows=rows, cols=cols)
        b = laminate.build(d)
        check_layered(b)
        even, odd = (rows + 1) // 2, rows // 2
        assert len(b.release_slits) == even * cols + odd * (cols + 1)
        assert all(not lb.slits for lb in b.layers)
        # Every slit is straight along a row, and the sheet minus them is one piece.
        lattice = b.footprint.difference(hairlines(b.release_slits))
        assert lattice.geom_type == "Polygon"
    with pytest.raises(laminate.DesignError, match=r"kirigami: rows = 0 must be a whole number"):
        laminate.load_design(DESIGNS / "kirigami.py", rows=0)


def test_hand_is_three_fingers_placed_from_one_finger_design():
    finger = laminate.build(laminate.load_design(DESIGNS / "finger.toml"))
    b = laminate.build(laminate.load_design(DESIGNS / "hand.toml"))
    check_build_rules(b)
    d = b.design
    assert [p.prefix for p in d.parts] == ["f-0-", "f-1-", "t-"]
    assert len(d.bodies) == 1 + 3 * len(finger.design.bodies)
    assert {r.diameter for r in b.rivets if r.body != "palm"} == {1.5}
    assert [r.diameter for r in b.rivets if r.body == "palm"] == [2.0]
    # Each finger's layers are the finger's own, moved (away from the palm's hinge).
    for part in d.parts:
        for body in finger.design.bodies:
            if body.name == "proximal":
                continue
            for lb, fl in zip(b.layers, finger.layers):
                mine = b.body_device(part.prefix + body.name, lb.index)
                theirs = finger.body_device(body.name, fl.index)
                assert mine.area == pytest.approx(theirs.area, rel=1e-9)
    from laminate.fold.graph import fold_mechanism

    assert fold_mechanism(b).dof == 9
