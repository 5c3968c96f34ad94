"""The array-call paths that keep a build near-linear (issue 12, "Scale") give what the
one-at-a-time definitions give: each test is named after the shortcut it guards and
checks it against the plain definition, bit for bit where the output is written to a
file (the manifest) and as geometry where it is not."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import MultiPolygon, Point, Polygon, box

import laminate
from laminate.design.lines import hinge_lines
from laminate.design.parse import design_from_mapping
from laminate.geometry import (
    Circle, circle_polygons, clean_ring, drop_slivers, polygons, reflect_point, union,
)
from laminate.io import picture
from laminate.manufacture.footprint import noded_outlines
from laminate.manufacture.layer_checks import areas_within
from laminate.tolerance import TOL, Tolerance

from .conftest import DESIGNS, chain_mapping

SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
coord = st.floats(-200, 200, allow_nan=False, allow_infinity=False)


@pytest.fixture(scope="module")
def builds():
    """A chain with rivets (duplicate clearance holes), a bridged Miura sheet, a pop-up."""
    return [
        laminate.build(laminate.load_design(DESIGNS / "chain.py", n=12)),
        laminate.build(laminate.load_design(DESIGNS / "miura.py", rows=4, cols=5)),
        laminate.build(laminate.load_design(DESIGNS / "popup-box.py")),
    ]


@SETTINGS
@given(st.lists(st.tuples(coord, coord, st.floats(0.01, 60)), min_size=1, max_size=12))
def test_circle_polygons_are_circle_polygon_bit_for_bit(specs):
    circles = [Circle((x, y), d) for x, y, d in specs]
    for c, poly in zip(circles, circle_polygons(circles)):
        one = c.polygon()
        assert poly.equals_exact(one, 0.0)
        assert np.array_equal(shapely.get_coordinates(poly), shapely.get_coordinates(one))


def _union_one_group_at_a_time(geoms):
    """:func:`laminate.geometry.union` as it was: one ``union_all`` per overlapping group."""
    geoms = [g for g in geoms if not g.is_empty]
    tree = shapely.STRtree(geoms)
    left, right = tree.query(geoms, predicate="intersects")
    parent = list(range(len(geoms)))

    def find(i):
        while parent[i] != i:
            i = parent[i]
        return i

    for i, j in zip(left.tolist(), right.tolist()):
        ri, rj = find(i), find(j)
        if ri != rj:
            parent[ri] = rj
    groups = {}
    for i, g in enumerate(geoms):
        groups.setdefault(find(i), []).append(g)
    return [p for m in groups.values() for p in polygons(m[0] if len(m) == 1 else shapely.union_all(m))]


@SETTINGS
@given(st.lists(st.tuples(coord, coord, st.floats(1, 40), st.booleans()), min_size=2, max_size=25))
def test_union_of_groups_in_array_calls_is_union_all_per_group(specs):
    geoms = [Circle((x, y), s).polygon() if round_ else box(x, y, x + s, y + 0.5 * s) for x, y, s, round_ in specs]
    got = polygons(union(geoms))
    want = _union_one_group_at_a_time(geoms)
    assert len(got) == len(want)
    for a, b in zip(got, want):
        assert a.equals_exact(b, 0.0)


def _drop_slivers_one_by_one(geom, tol=TOL):
    keep = []
    for poly in polygons(geom):
        if poly.area <= tol.area:
            continue
        holes = [r for r in poly.interiors if Polygon(r).area > tol.area]
        keep.append(Polygon(poly.exterior, holes) if len(holes) != len(poly.interiors) else poly)
    return keep


def test_drop_slivers_in_array_calls_keeps_what_the_loop_keeps():
    needle = box(50, 0, 50 + 1e-9, 1)
    outer = Polygon(box(0, 0, 20, 20).exterior, [box(2, 2, 4, 4).exterior, box(6, 6, 6 + 1e-9, 7).exterior])
    plain = box(30, 0, 40, 10)
    geom = MultiPolygon([outer, plain, needle])
    got = polygons(drop_slivers(geom))
    want = _drop_slivers_one_by_one(geom)
    assert len(got) == len(want) == 2
    for a, b in zip(got, want):
        assert a.equals_exact(b, 0.0)
    assert len(got[0].interiors) == 1  # the needle hole went, the real one stayed


def test_clean_ring_of_a_coordinate_array_is_clean_ring_of_its_points(builds):
    for b in builds:
        for lb in b.layers:
            for poly in polygons(lb.removed):
                for ring in (poly.exterior, *poly.interiors):
                    assert clean_ring(shapely.get_coordinates(ring)) == clean_ring(ring.coords)


def test_rigid_left_areas_from_the_pieces_match_the_whole_layer_overlay(builds):
    for b in builds:
        names = [body.name for body in b.design.bodies]
        shapes = [b.outlines[n] for n in names]
        for lb in b.layers:
            got = areas_within(lb.device, shapes)
            want = shapely.area(shapely.intersection(lb.device, shapes))
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)


def test_remaining_sheet_without_islands_equals_the_sheet_overlay(builds):
    for b in builds:
        holes = union([c.polygon() for c in b.alignment_holes])
        for lb in b.layers:
            want = drop_slivers(b.sheet.difference(union([lb.removed, holes])))
            assert lb.remaining.geom_type == "Polygon" and lb.remaining.is_valid
            assert len(lb.remaining.interiors) == len(want.interiors)
            assert lb.remaining.symmetric_difference(want).area < 1e-9
            assert lb.remaining.area == pytest.approx(want.area, rel=1e-12)


def test_remaining_sheet_with_an_island_still_stops_the_build():
    # An enclosed panel with supports = "none": its island must still be found.
    d = laminate.load_design(DESIGNS / "miura.py", rows=3, cols=3)
    d = dataclasses.replace(d, sheet=dataclasses.replace(d.sheet, supports="none"))
    with pytest.raises(laminate.DesignError, match="cut free by hinge gaps"):
        laminate.build(d)


def test_clearance_holes_are_the_rivets_mirrored_across_their_hinges(builds):
    b = builds[0]
    lines = {h.name: h.line for h in b.hinges}
    rivets = {}
    for r in b.rivets:
        rivets.setdefault(r.body, []).append(r.center)
    assert b.clearance_holes
    for ch in b.clearance_holes:
        mirrored = [reflect_point(p, lines[ch.hinge]) for p in rivets[ch.rivet_body]]
        assert any(q == ch.center for q in mirrored)  # the same arithmetic, bit for bit
        assert b.outlines[ch.body].contains(Point(ch.center))
    # Every head landing inside the neighbour is there: two per interior link of the chain.
    assert len(b.clearance_holes) == 2 * (len(b.design.bodies) - 1)


@SETTINGS
@given(st.lists(st.floats(8, 30), min_size=2, max_size=6), st.floats(-math.pi, math.pi))
def test_noded_outlines_in_array_calls_match_one_body_at_a_time(lengths, angle):
    d = design_from_mapping(chain_mapping(lengths, [20.0] * len(lengths), angle=angle, rivets=False))
    got = noded_outlines(d, TOL)
    for body in d.bodies:
        others = [d.body(h.bodies[1] if h.bodies[0] == body.name else h.bodies[0]).outline.exterior
                  for h in d.hinges if body.name in h.bodies]
        snapped = shapely.snap(body.outline, shapely.union_all(others), 10 * TOL.merge)
        ok = snapped.is_valid and abs(snapped.area - body.outline.area) <= TOL.area
        assert got[body.name].equals_exact(snapped if ok else body.outline, 0.0)


def test_hinge_lines_are_remembered_per_tolerance_and_not_across_copies():
    d = laminate.load_design(DESIGNS / "chain.py", n=4)
    first = hinge_lines(d)
    assert d._lines_for is not None and d._lines_for[0] == TOL
    assert [a.equals_exact(b, 0.0) for a, b in zip(first, hinge_lines(d))] == [True] * 3
    coarse = Tolerance(merge=1e-4)
    hinge_lines(d, coarse)
    assert d._lines_for[0] == coarse
    assert dataclasses.replace(d, name="other")._lines_for is None


def _rings_one_by_one(geom, min_size):
    parts = [p for p in shapely.get_parts(np.asarray([geom], dtype=object))
             if p.geom_type == "Polygon" and not p.is_empty]
    parts.sort(key=lambda p: -p.area)

    def small(r):
        return float(np.max(r.max(axis=0) - r.min(axis=0))) < min_size

    out, skipped = [], 0
    for p in parts:
        ext = shapely.get_coordinates(p.exterior)
        if small(ext):
            skipped += 1
            continue
        holes = [shapely.get_coordinates(r) for r in p.interiors]
        kept = [h for h in holes if not small(h)]
        skipped += len(holes) - len(kept)
        out.append((ext, kept))
    return out, skipped


@pytest.mark.parametrize("min_size", [0.0, 1.0, 3.0, 5.0, 50.0])
def test_overview_rings_in_array_calls_skip_what_the_loop_skips(builds, min_size):
    for b in builds:
        for geom in [lb.device for lb in b.layers] + [b.device]:
            got, got_skipped = picture._rings(geom, min_size)
            want, want_skipped = _rings_one_by_one(geom, min_size)
            assert got_skipped == want_skipped
            assert len(got) == len(want)
            for (ge, gh), (we, wh) in zip(got, want):
                assert np.array_equal(ge, we) and len(gh) == len(wh)
                assert all(np.array_equal(a, c) for a, c in zip(gh, wh))


