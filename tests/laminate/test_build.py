"""The manufacturing rules of issue 2, asserted as properties of builds.

Shipped designs, a tilted chain of unequal links, an unsymmetric layup, and
hypothesis-generated chains all go through the same checks.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import shapely
import shapely.errors
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon

import laminate
from laminate.design.layers import uses_layers
from laminate.geometry import Circle, hinge_strip, polygons, union
from laminate.layup import hinge_gap
from laminate.tolerance import TOL

from .conftest import DESIGNS, chain_mapping, cut_line, cut_polygon, turned

EPS = 1e-4  # mm^2: grid snapping moves edges by < 1e-6 mm


def _disk_samples(center, radius, n=15):
    g = np.linspace(-radius, radius, n)
    xs, ys = np.meshgrid(g, g)
    keep = xs**2 + ys**2 <= radius**2
    return xs[keep] + center[0], ys[keep] + center[1]


def area_inside(a, b) -> float:
    """Area of ``a`` inside ``b``, overlaid on a 1e-7 mm grid.  The exact overlays of
    polygons whose edges coincide to the last bits are not to be trusted here: an
    intersection returned a whole hinge strip, and ``a - (a - b)`` came out at
    313 mm^2 for a strip of 22 mm^2 (the difference had a negative area) on rotated
    chains; snap rounding on the grid cannot lose or invent a face."""
    try:
        return shapely.intersection(a, b, grid_size=1e-7).area
    except shapely.errors.GEOSException:  # the grid itself can fail to node; then exact
        return a.area - a.difference(b).area


def check_build_rules(b: laminate.Build) -> None:
    d = b.design
    # The footprint is the bodies' union, one polygon, no area lost or gained.
    footprint = b.footprint
    assert footprint.geom_type == "Polygon"
    for body in d.bodies:
        assert footprint.contains(body.outline.representative_point())
        assert all(footprint.distance(Point(v)) < 1e-6 for v in body.outline.exterior.coords)
    assert footprint.area == pytest.approx(sum(body.outline.area for body in d.bodies), abs=EPS)
    align = union(c.polygon() for c in b.alignment_holes)
    pairs = {h.bodies: b.outlines[h.bodies[0]].union(b.outlines[h.bodies[1]]) for h in b.hinges}
    strips = union(hinge_strip(h.line, h.gap).intersection(pairs[h.bodies]) for h in b.hinges)
    # A castellated hinge's rigid tabs reach into its strip; only the flexure core is bare.
    castellated = {hh.name: hh for hh in d.hinges if hh.kind == "castellated"}
    bare = union(
        hinge_strip(h.line, castellated[f"{h.bodies[0]}-{h.bodies[1]}"].flex_length
                    if f"{h.bodies[0]}-{h.bodies[1]}" in castellated else h.gap).intersection(pairs[h.bodies])
        for h in b.hinges
    )
    rigid = [lb for lb in b.layers if lb.layer.role != "flexible"]
    flexible = [lb for lb in b.layers if lb.layer.role == "flexible"]

    for lb in b.layers:
        # The first pass leaves the layer one piece.
        left = b.sheet.difference(union([cut_polygon(c) for c in lb.cuts] + [align]))
        assert left.geom_type == "Polygon", f"layer {lb.layer.name} falls apart"
        # Device material is never cut: no contour enters it.
        inner = lb.device.buffer(-1e-4)
        for cut in lb.cuts:
            assert not cut_line(cut).intersects(inner)
        # Device is inside the footprint, and the first pass removes only inside it.
        assert lb.device.difference(footprint).area < EPS
        assert lb.removed.difference(footprint).area < EPS
        # Alignment holes stay clear of the device.
        assert not align.intersects(footprint)

    # Hinge gaps: rigid and adhesive layers have none of the strip, flexible layers all of it.
    for lb in rigid:
        assert area_inside(bare, lb.device) < EPS
    for lb in flexible:
        holes = union(polygons(footprint.difference(lb.device)))
        assert abs(lb.device.intersection(strips).area - strips.difference(holes).area) < 1e-4
    if rigid and flexible and not castellated and not uses_layers(d):  # (per-layer cuts take more)
        extra = flexible[0].device.area - rigid[0].device.area
        assert extra == pytest.approx(strips.difference(footprint.difference(flexible[0].device)).area, abs=1e-4)

    # Rivet and clearance holes go through every layer; the material around a rivet stays.
    for rivet in b.rivets:
        for lb in b.layers:
            assert not lb.device.contains(Point(rivet.center))
    for ch in b.clearance_holes:
        centre_on_body = d.body(ch.body).outline.contains(Point(ch.center))  # (else a part of a head)
        for lb in b.layers:
            assert not (centre_on_body and lb.device.contains(Point(ch.center)))
            # Sample the hole (point-in-polygon is exact where overlays of nearly
            # coincident edges are not): no device material inside it.
            xs, ys = _disk_samples(ch.center, 0.45 * ch.diameter)
            inside = shapely.contains_xy(d.body(ch.body).outline, xs, ys)
            assert not shapely.contains_xy(lb.device, xs[inside], ys[inside]).any()
    for h in b.hinges:
        if h.range_rad >= math.pi - 1e-9:
            for src, dst in (h.bodies, h.bodies[::-1]):
                for p in d.body(src).rivets:
                    x0, y0 = h.line.coords[0]
                    x1, y1 = h.line.coords[-1]
                    ux, uy = (x1 - x0) / h.line.length, (y1 - y0) / h.line.length
                    t = (p[0] - x0) * ux + (p[1] - y0) * uy
                    q = (2 * (x0 + t * ux) - p[0], 2 * (y0 + t * uy) - p[1])
                    # Any head that overlaps the neighbour is cleared, its centre on it or not.
                    head = d.rivets_of(d.body(src)).head_diameter  # (a placed part's rivets are its own)
                    on = Circle(q, head).polygon().intersection(d.body(dst).outline).area
                    if on > 1e-3:
                        assert any(math.dist(q, c.center) < 1e-9 and c.body == dst for c in b.clearance_holes)

    # Gaps are at least what the range needs.
    for h in b.hinges:
        assert h.gap >= hinge_gap(d.layup, h.range_rad) - 1e-9

    # Release: one closed path around the footprint, never through device material,
    # freeing exactly each layer's device.
    # Vertex reliefs (issue 12) are cut with the release, through the whole laminate.
    reliefs = union(Circle(r.center, r.diameter).polygon() for r in b.reliefs)
    freed = cut_polygon(b.release_cuts[0]).difference(union(cut_polygon(c) for c in b.release_cuts[1:]))
    assert freed.symmetric_difference(footprint.difference(reliefs)).area < 1e-3 + b.kerf * footprint.length
    for lb in b.layers:
        for ring in b.release_cuts:
            assert not cut_line(ring).intersects(lb.device.buffer(-1e-4))
        released = lb.remaining.intersection(footprint).difference(reliefs)
        assert released.symmetric_difference(lb.device).area < 1e-4
    assert b.device.geom_type == "Polygon"


def test_every_standard_design_follows_the_rules(standard_designs):
    for name, design in standard_designs.items():
        check_build_rules(laminate.build(design))


def test_kerf_moves_contours_to_the_scrap_side(three_link):
    k = 0.2
    plain, cut = laminate.build(three_link), laminate.build(three_link, kerf=k)
    for a, b in zip(plain.layers, cut.layers):
        assert len(a.cuts) == len(b.cuts)
        for ca, cb in zip(a.cuts, b.cuts):
            if isinstance(ca, Circle):
                assert cb.diameter == pytest.approx(ca.diameter - k)
            else:  # removed regions shrink: the laser's kerf takes the rest
                assert cut_polygon(cb).area < cut_polygon(ca).area
                assert cut_polygon(ca).buffer(-k / 2, join_style="mitre").symmetric_difference(
                    cut_polygon(cb)).area < 1e-6
    assert Polygon(cut.release_cuts[0].points).area == pytest.approx(
        plain.footprint.buffer(k / 2, join_style="mitre").area)
    assert Polygon(cut.sheet_cut.points).area > Polygon(plain.sheet_cut.points).area
    assert all(c.diameter == pytest.approx(three_link.sheet.alignment_hole_diameter - k) for c in cut.alignment_cuts)
    check_build_rules(cut)


def test_flexible_layers_are_continuous_across_hinges(three_link):
    b = laminate.build(three_link)
    for lb in b.layers:
        bodies_joined = lb.device.geom_type == "Polygon"
        assert bodies_joined == (lb.layer.role == "flexible")


def test_unsymmetric_layup_uses_the_larger_lever_arm(standard_designs):
    d = standard_designs["one-sided"]
    below, above = laminate.layup.lever_arms(d.layup)
    assert above == 0.0 < below
    b = laminate.build(d)
    assert b.hinges[0].gap == pytest.approx(math.pi * max(below, above))


def test_alignment_pattern_has_no_symmetry_of_the_sheet(standard_designs):
    for design in standard_designs.values():
        b = laminate.build(design)
        x0, y0, x1, y1 = b.sheet.bounds
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        pts = {(round(c.center[0] - cx, 6), round(c.center[1] - cy, 6)) for c in b.alignment_holes}
        maps = [lambda x, y: (-x, y), lambda x, y: (x, -y), lambda x, y: (-x, -y)]
        if abs((x1 - x0) - (y1 - y0)) < 1e-9:  # a square sheet can also turn and flip diagonally
            maps += [lambda x, y: (-y, x), lambda x, y: (y, -x), lambda x, y: (y, x), lambda x, y: (-y, -x)]
        for f in maps:
            assert {tuple(round(v, 6) for v in f(*p)) for p in pts} != pts


def test_square_sheet_pattern_is_not_diagonal_symmetric():
    d = laminate.design_from_mapping({"name": "sq", "layup": "paper",
                                      "bodies": [{"name": "a", "outline": [[0, 0], [30, 0], [30, 30], [0, 30]]}]})
    test_alignment_pattern_has_no_symmetry_of_the_sheet({"sq": d})


def test_enclosed_body_is_refused_naming_body_and_layer():
    # A centre square hinged on all four sides to a frame of four bodies, without supports.
    m = {"name": "enclosed", "layup": "paper", "sheet": {"supports": "none"}, "bodies": [
        {"name": "centre", "outline": [[20, 20], [40, 20], [40, 40], [20, 40]]},
        {"name": "south", "outline": [[0, 0], [60, 0], [60, 20], [40, 20], [20, 20], [0, 20]]},
        {"name": "north", "outline": [[0, 40], [20, 40], [40, 40], [60, 40], [60, 60], [0, 60]]},
        {"name": "west", "outline": [[0, 20], [20, 20], [20, 40], [0, 40]]},
        {"name": "east", "outline": [[40, 20], [60, 20], [60, 40], [40, 40]]}],
        "hinges": [{"bodies": ["centre", n]} for n in ("south", "north", "west", "east")]
        + [{"bodies": ["west", "south"]}, {"bodies": ["west", "north"]},
           {"bodies": ["east", "south"]}, {"bodies": ["east", "north"]}]}
    with pytest.raises(laminate.DesignError, match=r"layer 'rigid-bottom' \(00\).*'centre'"):
        laminate.build(laminate.design_from_mapping(m))


@st.composite
def chains(draw):
    n = draw(st.integers(1, 6))
    lengths = draw(st.lists(st.floats(20, 30), min_size=n, max_size=n))
    widths = draw(st.lists(st.floats(10, 30), min_size=n, max_size=n))
    angle = draw(st.floats(-math.pi, math.pi))
    origin = (draw(st.floats(-100, 100)), draw(st.floats(-100, 100)))
    rng = draw(st.sampled_from([180.0, 180.0, 120.0, 90.0]))
    layup = draw(st.sampled_from(sorted(laminate.PRESETS)))
    return chain_mapping(lengths, widths, angle, origin, rivets=draw(st.booleans()), range_deg=rng, layup=layup)


@given(chains(), st.sampled_from([0.0, 0.0, 0.15]))
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_generated_chains_follow_the_rules(mapping, kerf):
    design = laminate.design_from_mapping(mapping)
    try:
        b = laminate.build(design, kerf=kerf)
    except laminate.DesignError as exc:
        # Two rivets' clearance holes a hair from a wide gap (cardboard) can leave a neck of
        # cut-out narrower than the kerf: refused by name, and the design builds without kerf.
        assert kerf > 0 and "narrower than the kerf" in str(exc), exc
        b = laminate.build(design)
    check_build_rules(b)


@given(n=st.integers(1, 5), lengths=st.lists(st.floats(16, 40), min_size=5, max_size=5),
       widths=st.lists(st.floats(10, 30), min_size=5, max_size=5), rivets=st.booleans(),
       layup=st.sampled_from(sorted(laminate.PRESETS)), angle=st.floats(-math.pi, math.pi),
       far=st.sampled_from([0.0, 1e3, 5e3]), kerf=st.sampled_from([0.0, 0.1]))
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
# Two heads landing on b2 (from b1 and b3) 3.996 mm apart, 4 mm across: their circles
# overlap by 4 um, under the polygons' chord error, so the holes met or not as the chain turned.
@example(n=4, lengths=[17.0, 32.859375, 26.8984375, 25.0, 16.0], widths=[10.0] * 5, rivets=True,
         layup="cardboard", angle=1.0, far=0.0, kerf=0.0)
@example(n=4, lengths=[17.0, 32.859375, 26.8984375, 25.0, 16.0], widths=[10.0] * 5, rivets=True,
         layup="cardboard", angle=1.0, far=0.0, kerf=0.1)
def test_a_chain_builds_the_same_wherever_it_lies(n, lengths, widths, rivets, layup, angle, far, kerf):
    """The same chain turned and moved (up to 5 m out) keeps every layer's areas, its
    pieces and its cuts: near-coincident edges that an overlay misjudges show up here as
    a lost half strip, a needle joining two links, or a bridge that a held link got."""
    kw = dict(rivets=rivets, layup=layup)
    try:
        flat = laminate.design_from_mapping(chain_mapping(lengths[:n], widths[:n], **kw))
    except laminate.DesignError:  # rivets too near a gap for this layup: not a chain to move
        return
    moved = laminate.design_from_mapping(chain_mapping(lengths[:n], widths[:n], angle=angle, origin=(far, -far), **kw))
    try:
        b0 = laminate.build(flat, kerf=kerf)
    except laminate.DesignError as exc:  # (rivet heads colliding, a kerf neck): refused wherever it lies
        with pytest.raises(laminate.DesignError, match=re.escape(str(exc).rsplit(";", 1)[-1].strip())):
            laminate.build(moved, kerf=kerf)
        return
    b1 = laminate.build(moved, kerf=kerf)
    assert b1.bridges == () and b1.reliefs == ()
    # A hole's polygon keeps its vertices' directions as the chain turns, so where it meets
    # a gap or a body's side the areas differ by up to its chord error along its rim.
    rims = sum(math.pi * c.diameter for c in [*b0.rivets, *b0.clearance_holes])
    for l0, l1 in zip(b0.layers, b1.layers):
        assert l1.device.area == pytest.approx(l0.device.area, rel=1e-6, abs=TOL.chord * rims), l0.layer.name
        assert l1.removed.area == pytest.approx(l0.removed.area, rel=1e-6, abs=TOL.chord * rims), l0.layer.name
        assert len(polygons(l1.device)) == len(polygons(l0.device)), l0.layer.name
        assert len(l1.cuts) == len(l0.cuts), l0.layer.name
    assert len(b1.release_cuts) == len(b0.release_cuts)
    assert len(b1.clearance_holes) == len(b0.clearance_holes)
    check_build_rules(b1)


@pytest.mark.parametrize("angle, origin", [(0.0, (0.0, 0.0)), (math.pi / 2, (0.0, 0.0)), (1.0, (0.0, 0.0)),
                                           (0.3, (1e3, -1e3)), (-2.1, (5e3, -5e3))])
def test_two_heads_overlapping_by_less_than_the_chord_error_are_one_hole_however_the_chain_lies(angle, origin):
    """The heads of b1's and b3's rivets land on b2 3.996 mm apart, 4 mm across: the
    discs overlap by 4 um, under the polygons' chord error (5 um).  They are one cut-out
    in every layer wherever the chain lies, as the discs are, and with a 0.1 mm kerf
    still one (the discs' common chord is 0.18 mm)."""
    m = chain_mapping([17.0, 32.859375, 26.8984375, 25.0], [10.0] * 4, angle=angle, origin=origin,
                      layup="cardboard")
    for kerf in (0.0, 0.1):
        b = laminate.build(laminate.design_from_mapping(m), kerf=kerf)
        check_build_rules(b)
        on_b2 = [ch for ch in b.clearance_holes if ch.body == "b2"]
        assert sorted(ch.rivet_body for ch in on_b2) == ["b1", "b3"]
        assert math.dist(on_b2[0].center, on_b2[1].center) == pytest.approx(3.99609375)
        for lb in b.layers:
            (one,) = [p for p in polygons(lb.removed) if p.intersects(Point(on_b2[0].center))]
            assert one.intersects(Point(on_b2[1].center)), lb.layer.name
            assert one.area >= sum(ch.geometry.area for ch in on_b2) - 0.05, lb.layer.name  # less the lens


@pytest.mark.parametrize("angle, origin", [(0.0, (0.0, 0.0)), (0.3, (1e3, -1e3)), (-2.1, (5e3, -5e3))])
def test_a_head_mirrored_onto_a_neighbours_edge_is_half_cleared(angle, origin):
    """b0's rivet (x = 5) mirrored across the hinge at x = 20 lands on x = 35, b1's far
    edge: half the head is over b1.  The hole was cut only when rounding put the
    centre inside b1, so the flat chain had none (the head would have hit b1)."""
    m = chain_mapping([20.0, 15.0, 20.0], [12.0, 12.0, 12.0], angle=angle, origin=origin)
    d = laminate.design_from_mapping(m)
    b = laminate.build(d)
    check_build_rules(b)
    onto_b1 = [c for c in b.clearance_holes if (c.body, c.rivet_body) == ("b1", "b0")]
    assert len(onto_b1) == 1
    head = Circle(onto_b1[0].center, d.rivets.head_diameter).polygon()
    assert onto_b1[0].geometry.area == pytest.approx(0.5 * head.area, rel=1e-3)
    assert onto_b1[0].geometry.difference(d.body("b1").outline).area < 1e-6
    for lb in b.layers:  # every layer is open where the half head lands on b1
        assert lb.device.intersection(onto_b1[0].geometry).area < 1e-6, lb.layer.name


@pytest.mark.parametrize("longer", [0.0, 1e-7, 1e-4, 0.5, 2.0, 2.6, 3.0])
def test_a_head_moving_off_a_neighbour_shrinks_its_hole_to_nothing(longer):
    """As b0 grows its head lands 0.75 mm further per mm past b1's far edge: the hole is
    what is left of the head on b1, down to none once it is off (2.67 mm for a 4 mm
    head). The cut follows the head; it does not jump."""
    L0 = 20.0 + longer
    d = laminate.design_from_mapping(chain_mapping([L0, 15.0, 20.0], [12.0, 12.0, 12.0]))
    b = laminate.build(d)
    check_build_rules(b)
    head = Circle((1.75 * L0, 6.0), d.rivets.head_diameter).polygon()
    expected = head.intersection(d.body("b1").outline).area
    got = sum(c.geometry.area for c in b.clearance_holes if (c.body, c.rivet_body) == ("b1", "b0"))
    assert got == pytest.approx(expected, abs=1e-3)
    assert (got > 0) == (0.75 * longer < 0.5 * d.rivets.head_diameter)


def test_rotated_chain_keeps_no_rigid_material_in_its_hinge_gap():
    """The strip's halves (each clipped to its body) meet on the hinge line with ends a
    few bits apart; GEOS's union of the pair returned one half, and this chain kept
    18 mm2 of fiberglass across its gap (found by the drawn-chain property)."""
    m = chain_mapping([28.0, 28.0], [12.0, 12.0], angle=0.10847381370024145, origin=(5.0, -3.0))
    b = laminate.build(laminate.design_from_mapping(m))
    check_build_rules(b)
    h = b.hinges[0]
    band = hinge_strip(h.line, h.gap)
    for lb in b.layers:
        if lb.layer.role != "flexible":
            assert band.area - band.difference(lb.device).area < EPS, lb.layer.name


def test_a_link_whose_edge_lies_bits_inside_the_outline_is_held_not_an_island():
    """A rigid piece's side along the footprint's outline came out of the overlay a few
    bits inside it, so an exact ``intersects`` took a link for an island: the chain got
    a bridge and a 3.7 mm relief through every layer (found by the drawn-chain property)."""
    m = chain_mapping([16.375] * 5, [10.0] * 5, angle=2.0, origin=(5.0, -3.0))
    b = laminate.build(laminate.design_from_mapping(m))
    assert b.bridges == () and b.reliefs == ()
    check_build_rules(b)


def test_rotated_t_junction_chain_is_one_outline():
    """Snapped all at once, two bodies whose shared corner differs in the last bits each
    took the other's, and the footprint of this valid chain came apart (found by the
    generated-chain property)."""
    corners = [[0.0, 0.0], [10.806046117362795, 16.82941969615793], [21.61209223472559, 33.65883939231586],
               [32.418138352088384, 50.48825908847379], [43.22418446945118, 67.31767878463172]]
    tops = [[-25.24412954423689, 16.209069176044192], [-14.438083426874096, 33.03848887220212],
            [-3.632037309511304, 49.86790856836005]]
    narrow = [[13.197382386646625, 39.06186245099726], [24.00342850400942, 55.89128214715519],
              [34.80947462137222, 72.72070184331312]]
    outlines = [[corners[0], corners[1], tops[1], tops[0]],
                [corners[1], corners[2], tops[2], [-14.4380834268741, 33.03848887220212]],
                [corners[2], corners[3], narrow[1], narrow[0]], [corners[3], corners[4], narrow[2], narrow[1]]]
    m = {"name": "gen-chain", "layup": "cardboard",
         "bodies": [{"name": f"b{i}", "outline": o} for i, o in enumerate(outlines)],
         "hinges": [{"bodies": [f"b{i}", f"b{i + 1}"]} for i in range(3)]}
    b = laminate.build(laminate.design_from_mapping(m))
    assert b.footprint.area == pytest.approx(2 * 600.0 + 2 * 200.0)
    check_build_rules(b)


def test_a_gap_ending_along_a_wider_links_edge_leaves_each_link_its_own_rigid_piece():
    """The strip's end runs along the narrower link's side to the last bits, where the
    wider link goes on past the hinge line; the difference kept a needle of 1e-16 mm
    there joining the two links' rigid material into one polygon (found by rotating
    chains of unequal widths; an island so joined would be taken for held)."""
    m = chain_mapping([20.0, 20.0], [13.0, 12.0], angle=1.933, origin=(5.0, -3.0), rivets=False)
    b = laminate.build(laminate.design_from_mapping(m))
    check_build_rules(b)
    for lb in b.layers:
        if lb.layer.role != "flexible":
            pieces = polygons(lb.device)
            assert len(pieces) == 2, (lb.layer.name, [p.area for p in pieces])
            assert sorted(p.area for p in pieces) == pytest.approx(
                sorted(lb.device.intersection(o).area for o in b.outlines.values()), abs=EPS)


def test_a_turned_spm_cuts_each_hinge_gap_as_one_contour():
    """An SPM link's gap goes on past the hinge line's ends (caps, where the annular
    sectors bulge past them); the caps and the strip were each clipped to the bodies by
    their own overlay and, turned and moved, their union kept a hairline between them: a
    gap cut as two contours, a 0.05 mm^2 one beside the rest (found by moving designs)."""
    d = laminate.load_design(DESIGNS / "spm.py")
    flat = laminate.build(d)
    b = laminate.build(turned(d, -1.0170174607502824, (2247.0485096124366, -17.8414519204152)))
    for l0, l1 in zip(flat.layers, b.layers):
        assert len(l1.cuts) == len(l0.cuts), l1.layer.name
        for h in b.hinges:
            if l1.layer.role != "flexible":
                gap = [p for p in polygons(l1.removed) if p.intersects(h.line)]
                assert len(gap) == 1, (l1.layer.name, h.name, [p.area for p in gap])


def test_a_turned_coupon_keeps_its_castellated_tab_apart_from_the_spine():
    """Turned, the castellated cut-out's ends along the outline came out a few bits
    inside it: the cut-out a hole, and the tab's and the spine's rigid material one
    piece joined around it by needles (found by moving the shipped designs)."""
    d = laminate.load_design(DESIGNS / "hinge-coupon.toml")
    flat = laminate.build(d)
    b = laminate.build(turned(d, 2.4246532289833356, (0.0, 0.0)))
    check_build_rules(b)
    for l0, l1 in zip(flat.layers, b.layers):
        assert len(polygons(l1.device)) == len(polygons(l0.device)), l1.layer.name


def test_body_device_splits_a_layer_by_body(three_link):
    b = laminate.build(three_link)
    for lb in b.layers:
        parts = [b.body_device(body.name, lb.index).area for body in three_link.bodies]
        assert sum(parts) == pytest.approx(lb.device.area)


def test_values_are_immutable(three_link):
    b = laminate.build(three_link)
    with pytest.raises(AttributeError):
        b.kerf = 1.0  # type: ignore[misc]
    with pytest.raises(AttributeError):
        three_link.bodies[0].name = "x"  # type: ignore[misc]


def test_no_rigid_sliver_where_an_arc_bulges_past_the_hinge_line():
    """Annular sectors: the inner arc bulges past the hinge line's end, and a plain
    strip would leave rigid slivers in the gap band that collide when folded."""
    b = laminate.build(laminate.load_design(Path(__file__).resolve().parents[2] / "designs/spm.py"))
    for h in b.hinges:
        (x0, y0), (x1, y1) = h.line.coords[0], h.line.coords[-1]
        ux, uy = (x1 - x0) / h.line.length, (y1 - y0) / h.line.length
        band = hinge_strip(shapely.LineString([(x0 - 2 * ux, y0 - 2 * uy), (x1 + 2 * ux, y1 + 2 * uy)]), h.gap)
        for lb in b.layers:
            if lb.layer.role != "flexible":
                assert lb.device.intersection(band).area < 1e-9


def test_t_junction_strip_stays_between_the_two_bodies():
    # b1 is taller than b0: past the hinge line's top end only b1 goes on, so
    # nothing of b1's rigid layer beyond that end is removed.
    d = laminate.design_from_mapping(chain_mapping([25, 25], [20, 30], rivets=False))
    b = laminate.build(d)
    h = b.hinges[0]
    rigid = b.layers[0].device
    assert rigid.area == pytest.approx(d.body("b0").outline.area + d.body("b1").outline.area - 20 * h.gap)
