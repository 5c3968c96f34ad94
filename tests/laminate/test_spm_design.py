"""designs/spm.py: a flat pattern whose hinge lines meet at O, with its fold check."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from shapely.geometry import LineString, Point

import laminate
from laminate.geometry import polygons
from spm_mechanism.kinematics import five_bar, linkage as lk

DESIGN = Path(__file__).resolve().parents[2] / "designs" / "spm.py"


def load(**params) -> laminate.Design:
    return laminate.load_design(DESIGN, **params)


@pytest.fixture(scope="module")
def default() -> laminate.Design:
    return load()


def ray_angle(line: LineString) -> float:
    (x0, y0), (x1, y1) = line.coords[0], line.coords[-1]
    if math.hypot(x0, y0) > math.hypot(x1, y1):
        x0, y0, x1, y1 = x1, y1, x0, y0
    return math.atan2(y1 - y0, x1 - x0)


def line_to_origin(line: LineString) -> float:
    (x0, y0), (x1, y1) = line.coords[0], line.coords[-1]
    return abs(x0 * y1 - x1 * y0) / math.hypot(x1 - x0, y1 - y0)


@pytest.mark.parametrize(
    "params",
    [
        {},
        {"alpha_3": 85.0, "alpha_4": 85.0, "workspace_deg": 60.0},
        {"alpha_2": 70.0, "alpha_5": 75.0, "inner_radius": 10.0},
    ],
)
def test_hinge_lines_pass_through_o_at_the_link_angles(params):
    d = load(**params)
    g = five_bar.Geometry(*(math.radians(params.get(f"alpha_{i}", 90.0)) for i in range(1, 6)))
    ang = lk.flat_ray_angles(g)
    rays = {(a, b): ray for a, b, ray in lk.HINGES}
    assert [b.name for b in d.bodies] == list(lk.BODIES)
    for hinge in d.hinges:
        line = laminate.hinge_line(d, hinge)
        assert line_to_origin(line) < 1e-9, hinge.name
        want = ang[rays[hinge.bodies]]
        assert abs(math.remainder(ray_angle(line) - want, 2 * math.pi)) < 1e-9, hinge.name
        # the hinge edge spans the annulus
        assert math.isclose(line.length, d.notes["radii_mm"][1] - d.notes["radii_mm"][0], rel_tol=1e-9)


def test_sector_angles_are_the_link_angles(default):
    for body in default.bodies:
        a, b = lk.BODY_RAYS[body.name]
        ang = lk.flat_ray_angles()
        span = abs(ang[b] - ang[a])
        r_in, r_out = default.notes["radii_mm"]
        full = 0.5 * span * (r_out**2 - r_in**2)  # an annular sector's area
        if body.name in ("crank1", "crank2"):
            assert full - 0.5 * 2.0 * (r_out - r_in) - 1.0 < body.outline.area < full  # set back from the servo axis
        else:
            assert math.isclose(body.outline.area, full, rel_tol=2e-3)  # arcs are polylines


def test_crank_edges_on_the_servo_axes_do_not_touch(default):
    c1, c2 = default.body("crank1").outline, default.body("crank2").outline
    assert c1.distance(c2) >= 2.0 - 1e-9
    wider = load(servo_edge_gap=5.0)
    assert wider.body("crank1").outline.distance(wider.body("crank2").outline) >= 5.0 - 1e-9


def test_servo_horn_holes_sit_at_their_offset_from_the_servo_axis(default):
    ang = lk.flat_ray_angles()
    for crank, ray, _ in lk.SERVO_EDGES:
        body = default.body(crank)
        assert len(body.holes) == 2
        a = ang[ray]
        axis = LineString([(0, 0), (100 * math.cos(a), 100 * math.sin(a))])
        for hole in body.holes:
            offset = default.notes["servo_horn_holes"]["offset_mm"]
            assert math.isclose(axis.distance(hole.centroid), offset, abs_tol=1e-6)
            assert body.outline.contains(hole)


def test_build_reports_fold_angles_within_the_hinge_ranges(default):
    b = laminate.build(default)
    assert len(b.hinges) == 3
    folds = default.notes["fold_angles_deg"]
    assert set(folds) == {h.name for h in default.hinges}
    for h in default.hinges:
        f = folds[h.name]
        assert -180.0 <= f["min"] <= f["at_zero_pose"] <= f["max"] <= 180.0
        assert max(abs(f["min"]), abs(f["max"])) <= math.degrees(h.range_rad) + 1e-9
    json.dumps(dict(default.notes))  # goes into manifest.json as is
    # no clearance hole runs into a servo horn hole
    for ch in b.clearance_holes:
        for hole in default.body(ch.body).holes:
            assert ch.geometry.distance(hole) > 0.0


def test_workspace_needing_more_than_the_hinge_range_is_refused():
    with pytest.raises(laminate.DesignError, match=r"hinge crank1-coupler: the workspace .* folds it to 1\d\d\.\d deg"):
        load(range_deg=120.0)
    # a smaller workspace fits the same hinges
    d = load(range_deg=120.0, workspace_deg=30.0)
    assert d.notes["workspace_deg"] == 30.0


@pytest.mark.parametrize(
    "params, match",
    [
        ({"alpha_2": 100.0}, "crank edges on the servo axes are 0.000 mm apart"),
        ({"inner_radius": 50.0}, "need 0 < inner < outer"),
        ({"workspace_deg": 90.0}, "workspace_deg = 90"),
        ({"servo_edge_gap": 0.0}, "must not touch"),
        ({"alpha_3": 5.0}, "alpha_3 = 5 deg"),
        ({"horn_hole_offset": 30.0}, "servo horn hole"),
        ({"alpha_2": "abc"}, "alpha_2 = 'abc' must be a finite number"),
        ({"inner_radius": float("nan")}, "inner_radius = nan"),
        ({"rivets": "yes"}, "rivets = 'yes' must be true or false"),
    ],
)
def test_bad_parameters_are_named(params, match):
    with pytest.raises(laminate.DesignError, match=match):
        load(**params)


def test_laminate_build_cli_writes_the_fold_angles(tmp_path):
    from typer.testing import CliRunner

    from laminate.cli import app

    out = tmp_path / "spm"
    res = CliRunner().invoke(app, ["build", str(DESIGN), "--out", str(out)])
    assert res.exit_code == 0, res.output
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(manifest["notes"]["fold_angles_deg"]) == {"crank1-coupler", "coupler-plate", "plate-crank2"}
    res = CliRunner().invoke(app, ["build", str(DESIGN), "--out", str(tmp_path / "bad"), "--param", "range_deg=90"])
    assert res.exit_code == 2 and not (tmp_path / "bad").exists()


def test_rivets_keep_off_the_hinge_gaps(default):
    b = laminate.build(default)
    for hinge in b.hinges:
        for name in hinge.bodies:
            for p in default.body(name).rivets:
                assert hinge.line.distance(Point(p)) >= 0.5 * hinge.gap + 0.5 * default.rivets.head_diameter


def test_an_spm_whose_hinge_ends_differ_in_the_last_bits_both_ways_is_one_outline():
    """Each sector computes its rays' ends itself; here crank1's and the coupler's differ
    in the last bits at both ends, each body snapped to the other's as drawn, the two
    swapped ends and the union kept a slit: refused as not one connected outline
    (found by generating SPMs)."""
    d = load(inner_radius=11.301747147871943, outer_radius=35.03413616310441, alpha_3=84.32663775357443,
             alpha_4=87.59315206873896, workspace_deg=56.18548459659495, layup="five-layer")
    b = laminate.build(d)
    assert b.footprint.geom_type == "Polygon"
    assert b.footprint.area == pytest.approx(sum(body.outline.area for body in d.bodies), abs=1e-6)
    assert laminate.build(d, kerf=0.1).footprint.geom_type == "Polygon"


def test_an_spm_cuts_each_hinge_gap_as_one_contour():
    """The two halves of a strip (each clipped to its body) meet on the hinge line;
    here GEOS's union kept them apart by a hairline, and the gap was cut as two
    contours along the line (found by generating SPMs)."""
    d = load(inner_radius=16.100136916161233, outer_radius=54.51745180012939, alpha_3=87.0508189473084,
             alpha_4=90.03565990084712, workspace_deg=43.25714259959974, rivets=False)
    b = laminate.build(d)
    for lb in b.layers:
        if lb.layer.role == "flexible":
            continue
        for h in b.hinges:
            gap = [p for p in polygons(lb.removed) if p.intersects(h.line)]
            assert len(gap) == 1, (lb.layer.name, h.name, [p.area for p in gap])
