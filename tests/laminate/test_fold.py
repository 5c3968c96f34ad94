"""Folded states (issue 4): the hinge tree, rigid motions per body, the arc and pin models."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import laminate
from laminate.fold.tree import (
    axis_height,
    bend,
    check_angles,
    fold_transforms,
    fold_tree,
    relative_motion,
)
from laminate.layup import flexible_mid_plane, hinge_lever_arm


SETTINGS = settings(max_examples=25, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])
angles_st = st.floats(-math.pi, math.pi, allow_nan=False)


def _loop_design() -> laminate.Design:
    sq = lambda x, y: [[x, y], [x + 20, y], [x + 20, y + 20], [x, y + 20]]  # noqa: E731
    bodies = [{"name": n, "outline": sq(x, y)} for n, x, y in (("a", 0, 0), ("b", 20, 0), ("c", 20, 20), ("d", 0, 20))]
    hinges = [{"bodies": p} for p in (["a", "b"], ["b", "c"], ["c", "d"], ["d", "a"])]
    return laminate.design_from_mapping({"name": "loop", "layup": "paper", "bodies": bodies, "hinges": hinges})


def test_tree_orders_parents_first_and_orients_axes(builds):
    for b in builds.values():
        tree = fold_tree(b)
        assert tree.root == b.design.bodies[0].name
        assert sorted(tree.bodies) == sorted(x.name for x in b.design.bodies)
        assert len(tree.axes) == len(b.hinges)
        for ax in tree.axes:
            assert tree.bodies.index(ax.parent) < tree.bodies.index(ax.child)
            # The normal points into the child, the axis lies on the hinge line in the mid-plane.
            cx, cy = b.design.body(ax.child).outline.centroid.coords[0]
            assert (cx - ax.origin[0]) * ax.normal[0] + (cy - ax.origin[1]) * ax.normal[1] > 0
            assert ax.origin[2] == pytest.approx(flexible_mid_plane(b.design.layup))
            d, n = np.asarray(ax.direction), np.asarray(ax.normal)
            assert np.cross(n, [0, 0, 1]) == pytest.approx(d)


def test_other_root(builds):
    tree = fold_tree(builds["chain-5"], root="link-002")
    assert tree.root == "link-002" and tree.bodies[0] == "link-002"
    assert {ax.child for ax in tree.axes} == {"link-000", "link-001", "link-003", "link-004"}
    with pytest.raises(laminate.DesignError, match="root body 'nope'"):
        fold_tree(builds["chain-5"], root="nope")


def test_loop_of_hinges_is_refused():
    b = laminate.build(_loop_design())
    with pytest.raises(laminate.DesignError, match=r"closes a loop.*spm preview"):
        fold_tree(b)


def test_bad_angles_are_refused(builds):
    tree = fold_tree(builds["hinge-coupon"])
    with pytest.raises(laminate.DesignError, match=r"no hinge named 'spine-tab-z'.*spine-tab-a"):
        check_angles(tree, {"spine-tab-z": 0.1})
    with pytest.raises(laminate.DesignError, match=r"spine-tab-d=100: beyond the hinge's range of \+-90"):
        check_angles(tree, {"spine-tab-d": math.radians(100)})
    with pytest.raises(laminate.DesignError, match="not a number"):
        check_angles(tree, {"spine-tab-a": math.nan})
    check_angles(tree, {"spine-tab-d": math.radians(-90), "spine-tab-a": math.pi})


@SETTINGS
@given(st.lists(angles_st, min_size=4, max_size=4), st.sampled_from(["arc", "pin"]))
def test_motions_are_rigid_and_root_stays(builds, phis, model):
    tree = fold_tree(builds["chain-5"])
    angles = {ax.name: p for ax, p in zip(tree.axes, phis)}
    motions = fold_transforms(tree, angles, model)
    assert motions[tree.root] == pytest.approx(np.eye(4))
    for t in motions.values():
        r = t[:3, :3]
        assert r @ r.T == pytest.approx(np.eye(3), abs=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)
        assert t[3] == pytest.approx([0, 0, 0, 1])


@SETTINGS
@given(angles_st)
def test_pin_fold_then_unfold_and_180_twice_return_flat(builds, phi):
    for b in builds.values():
        for ax in fold_tree(b).axes:
            there_and_back = relative_motion(ax, -phi, "pin") @ relative_motion(ax, phi, "pin")
            assert there_and_back == pytest.approx(np.eye(4), abs=1e-12)
            twice = relative_motion(ax, math.pi, "pin") @ relative_motion(ax, math.pi, "pin")
            assert twice == pytest.approx(np.eye(4), abs=1e-12)
            # The pin keeps the hinge line (in the mid-plane) where it is.
            p = np.array([*ax.origin, 1.0]) + 0.7 * ax.length * np.array([*ax.direction, 0.0])
            assert relative_motion(ax, phi, "pin") @ p == pytest.approx(p)


def test_full_turns_compose_to_flat(builds):
    # Every hinge turned by +360 deg (two 180 deg folds) in the pin model: every body is back.
    for b in builds.values():
        tree = fold_tree(b)
        motions = fold_transforms(tree, {ax.name: 2 * math.pi for ax in tree.axes}, "pin")
        for t in motions.values():
            assert t == pytest.approx(np.eye(4), abs=1e-9)
        flat = fold_transforms(tree, {ax.name: 0.0 for ax in tree.axes}, "arc")
        for t in flat.values():
            assert t == pytest.approx(np.eye(4), abs=0)


def test_axis_height_series_and_limits():
    for gap in (0.5, 3.0646, 7.0):
        # The series branch and the closed form agree where they meet.
        phi = 0.999999e-2
        closed = gap * (1 / phi - 0.5 / math.tan(0.5 * phi))
        assert axis_height(gap, phi) == pytest.approx(closed, rel=1e-10)
        assert axis_height(gap, math.pi) == pytest.approx(gap / math.pi)
        assert axis_height(gap, -1.3) == pytest.approx(-axis_height(gap, 1.3))
    assert axis_height(0.0, 2.0) == 0.0


@SETTINGS
@given(angles_st, st.floats(0.0, 30.0), st.floats(-1.0, 1.0), st.floats(0.5, 20.0))
def test_bend_is_continuous_with_the_rigid_motions(builds, phi, t, w, past):
    b = builds["three-link"]
    ax = fold_tree(b).axes[0]
    half = 0.5 * ax.gap
    o, n, d = np.asarray(ax.origin), np.asarray(ax.normal), np.asarray(ax.direction)
    z = np.array([0.0, 0.0, 1.0])
    pts = np.array([o + s * n + t * d + w * z for s in (-half - past, -half, half, half + past)])
    bent = bend(ax, phi, pts)
    assert bent[:2] == pytest.approx(pts[:2], abs=1e-9)  # the parent side does not move
    motion = relative_motion(ax, phi, "arc")
    rigid = pts[2:] @ motion[:3, :3].T + motion[:3, 3]
    assert bent[2:] == pytest.approx(rigid, abs=1e-9)  # the child side moves rigidly


@SETTINGS
@given(angles_st)
def test_bend_keeps_the_mid_plane_length(builds, phi):
    ax = fold_tree(builds["three-link"]).axes[1]
    o, n = np.asarray(ax.origin), np.asarray(ax.normal)
    s = np.linspace(-0.5 * ax.gap, 0.5 * ax.gap, 2001)
    bent = bend(ax, phi, o + s[:, None] * n)
    assert np.linalg.norm(np.diff(bent, axis=0), axis=1).sum() == pytest.approx(ax.gap, rel=1e-6)
    ends = bent[-1] - bent[0]
    chord = ax.gap if abs(phi) < 1e-12 else 2 * ax.gap / abs(phi) * math.sin(0.5 * abs(phi))
    assert np.linalg.norm(ends) == pytest.approx(chord, rel=1e-9)


def test_180_fold_closes_top_faces_exactly(builds):
    # With the gap the layup needs for 180 deg (pi h), the arc model puts the child's
    # top face exactly on the parent's: the child's bottom face lands at twice the thickness.
    b = builds["three-link"]
    lay = b.design.layup
    tree = fold_tree(b)
    ax = tree.axis("base-arm")
    assert ax.gap == pytest.approx(math.pi * hinge_lever_arm(lay))
    m = fold_transforms(tree, {"base-arm": math.pi})["arm"]
    corners = np.array([[50.0, 5.0, 0.0, 1.0], [75.0, 25.0, lay.thickness, 1.0]])
    moved = corners @ m.T
    assert moved[:, 2] == pytest.approx([2 * lay.thickness, lay.thickness])
    assert moved[:, 0] == pytest.approx([30.0, 5.0])  # mirrored about the hinge line x = 40
