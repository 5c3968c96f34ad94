"""Folded states of a flat pattern: the hinge tree and a rigid motion per body.

A fold turns each hinge by an angle (radians, positive lifts the child body's top
face towards the parent's top face).  For a design whose hinges form a tree, the
bodies are visited from a root body; each child body moves with its parent and
then turns about its hinge's axis, a line parallel to the hinge line.

Two hinge models are offered:

``"arc"`` (the default)
    The flexure (the strip of gap ``L`` where only flexible layers remain) bends
    into a circular arc of length ``L`` in the flexible mid-plane, the model
    :func:`laminate.layup.hinge_gap` sizes gaps with.  The child's rigid motion is
    then a turn by ``phi`` about an axis straight above (or below) the hinge line at
    height ``axis_height(L, phi) = L (1/phi - cot(phi/2)/2)`` over the flexible
    mid-plane: zero for a pin, ``L/pi`` at 180 deg, so a hinge with ``L = pi h``
    folded flat puts the two top faces exactly together.
``"pin"``
    An ideal pin in the flexible mid-plane on the hinge line (the flexure's
    length ignored): rigid layers of a real gap interpenetrate near 180 deg.

A castellated hinge bends over its free flexure (``flex_length``) only; in the
castellations the flexible layers stay bonded to a rigid layer.

Lengths are mm, angles radians; transforms are 4x4 homogeneous matrices acting
on column vectors in the frame of the flat pattern (z = 0 at the bottom face).

>>> from laminate.design.parse import design_from_mapping
>>> from laminate.manufacture.process import build
>>> d = design_from_mapping({"name": "pair", "layup": "paper",
...     "bodies": [{"name": "a", "outline": [[0, 0], [20, 0], [20, 20], [0, 20]]},
...                {"name": "b", "outline": [[20, 0], [40, 0], [40, 20], [20, 20]]}],
...     "hinges": [{"bodies": ["a", "b"]}]})
>>> tree = fold_tree(build(d))
>>> tree.root, [ax.name for ax in tree.axes]
('a', ['a-b'])
>>> T = fold_transforms(tree, {"a-b": math.pi})
>>> far = T["b"] @ [40.0, 10.0, 0.0, 1.0]   # b's far edge, bottom face, after a 180 deg fold
>>> [round(float(v), 6) + 0.0 for v in far[:3]]   # over a's far edge, b's top face on a's
[0.0, 10.0, 3.902]
>>> round(2 * d.layup.thickness, 6)
3.902
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from laminate.errors import DesignError
from laminate.layup import flexible_mid_plane
from laminate.manufacture.values import Build
from laminate.tolerance import TOL, Tolerance

Model = Literal["arc", "pin"]
MODELS: tuple[str, ...] = ("arc", "pin")


@dataclass(frozen=True, slots=True)
class HingeAxis:
    """A hinge of the tree, oriented from its parent body to its child body.

    Attributes
    ----------
    name:
        The hinge's name, ``"<first body>-<second body>"`` as in the design.
    parent, child:
        Body names; ``child`` is the one further from the root.
    origin:
        The hinge line's start point at the flexible mid-plane height, mm.
    direction:
        Unit vector along the hinge line, oriented so that a positive angle (right
        hand about it) lifts the child towards +z.
    normal:
        In-plane unit vector across the hinge line, pointing into the child.
    length:
        Length of the hinge line, mm (it runs from ``origin`` along ``direction``).
    gap:
        Length of the free flexure across the hinge, mm: the gap cut for a simple
        hinge, the flexure length for a castellated one (in the castellations the
        flexible layers stay bonded to a rigid layer and move with it).
    range_rad:
        The fold the hinge is designed for, each way.
    """

    name: str
    parent: str
    child: str
    origin: tuple[float, float, float]
    direction: tuple[float, float, float]
    normal: tuple[float, float, float]
    length: float
    gap: float
    range_rad: float

    def local(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s, t, w)`` of ``points`` (n x 3): across towards the child, along the
        line from ``origin``, and height over the flexible mid-plane, mm."""
        d = np.asarray(points, dtype=float) - np.asarray(self.origin)
        return d @ np.asarray(self.normal), d @ np.asarray(self.direction), d[:, 2]


@dataclass(frozen=True, slots=True)
class FoldTree:
    """The hinges of a design as a tree from ``root``.

    ``bodies`` lists every body, parents before children; ``axes`` holds the hinge
    to each non-root body's parent, in the same order as ``bodies[1:]``, but for the
    bodies in ``welds`` (child -> parent: met along an edge without a hinge, they move
    with their parent).
    """

    root: str
    bodies: tuple[str, ...]
    axes: tuple[HingeAxis, ...]
    mid_plane: float
    welds: Mapping[str, str] = field(default_factory=dict)

    def axis(self, hinge: str) -> HingeAxis:
        """The hinge called ``hinge``."""
        for ax in self.axes:
            if ax.name == hinge:
                return ax
        raise DesignError(f"no hinge named '{hinge}' (hinges: {', '.join(a.name for a in self.axes)})")


def hinge_name(bodies: tuple[str, str]) -> str:
    """The name a design gives the hinge between ``bodies``."""
    return f"{bodies[0]}-{bodies[1]}"


@dataclass(frozen=True, slots=True)
class TreeEdge:
    """One hinge of a spanning tree: ``index`` into ``build.hinges``, oriented parent -> child;
    or a weld (``index`` -1, no ``axis``): the child moves with the parent."""

    index: int
    parent: str
    child: str
    axis: HingeAxis | None

    @property
    def weld(self) -> bool:
        """Whether the edge is a weld (bodies joined along an edge without a hinge)."""
        return self.axis is None


def spanning_tree(
    build: Build, sources: Sequence[str]
) -> tuple[dict[str, str | None], list[TreeEdge], list[int]]:
    """Breadth-first spanning forest of the hinge graph from ``sources``.

    Returns ``parent`` of every body reached (``None`` for a source), the tree's
    edges parent-first, and the indices of the hinges that close loops.  Bodies no
    hinge reaches from a source are absent from ``parent``; callers decide whether
    that is an error.  The build's welds (``build.welds``) are edges too, without an
    axis; a weld that would close a loop is left out (the welded body, a flexible tail,
    moves with the body that reached it first).
    """
    names = [b.name for b in build.design.bodies]
    mid = flexible_mid_plane(build.design.layup)
    adjacent: dict[str, list[int]] = {n: [] for n in names}
    for i, rep in enumerate(build.hinges):
        for n in rep.bodies:
            adjacent[n].append(i)
    welds = tuple(getattr(build, "welds", ()))
    for w, pair in enumerate(welds):  # weld w is edge -1 - w
        for n in pair:
            adjacent[n].append(-1 - w)
    parent: dict[str, str | None] = {s: None for s in sources}
    order = list(sources)
    edges: list[TreeEdge] = []
    closing: list[int] = []
    used: set[int] = set()
    k = 0
    while k < len(order):
        body = order[k]
        k += 1
        for i in adjacent[body]:
            if i in used:
                continue
            used.add(i)
            pair = build.hinges[i].bodies if i >= 0 else welds[-1 - i]
            other = pair[1] if pair[0] == body else pair[0]
            if other in parent:
                if i >= 0:
                    closing.append(i)
                continue
            parent[other] = body
            order.append(other)
            edges.append(TreeEdge(i, body, other, _axis(build, i, body, other, mid)) if i >= 0
                         else TreeEdge(-1, body, other, None))
    return parent, edges, closing


def fold_tree(build: Build, root: str | None = None) -> FoldTree:
    """The hinge tree of ``build`` from ``root`` (default: the design's first body).

    Raises
    ------
    DesignError
        For an unknown root, or hinges that form a loop (a closed-loop mechanism
        such as the spherical five-bar has no fold of its own: pose it with
        ``spm preview``).
    """
    names = [b.name for b in build.design.bodies]
    root = names[0] if root is None else root
    if root not in names:
        raise DesignError(f"root body '{root}' is not in the design (bodies: {', '.join(names)})")
    mid = flexible_mid_plane(build.design.layup)
    parent, edges, closing = spanning_tree(build, [root])
    if closing:
        rep = build.hinges[closing[0]]
        loop = sorted([build.hinges[e.index].name for e in edges] + [rep.name])
        raise DesignError(
            f"hinge {rep.name} closes a loop of hinges (among {', '.join(loop)}); "
            f"--fold needs hinges that form a tree; pose a closed-loop mechanism with `spm preview`"
        )
    order = [root] + [e.child for e in edges]
    axes = [e.axis for e in edges if e.axis is not None]
    # Bodies no hinge reaches stay where they are (validate() rejects such designs).
    order.extend(n for n in names if n not in parent)
    return FoldTree(root, tuple(order), tuple(axes), mid, {e.child: e.parent for e in edges if e.axis is None})


def _axis(build: Build, index: int, parent: str, child: str, mid: float) -> HingeAxis:
    rep = build.hinges[index]
    spec = build.design.hinges[index]  # the build reports hinges in design order
    free = spec.flex_length if rep.kind == "castellated" and spec.flex_length is not None else rep.gap
    (x0, y0), (x1, y1) = rep.line.coords[0], rep.line.coords[-1]
    length = math.hypot(x1 - x0, y1 - y0)
    ux, uy = (x1 - x0) / length, (y1 - y0) / length
    nx, ny = uy, -ux  # one of the two in-plane normals; flip it to point into the child
    cx, cy = build.design.body(child).outline.centroid.coords[0]
    if (cx - x0) * nx + (cy - y0) * ny < 0.0:
        nx, ny = -nx, -ny
    # direction = normal x z, so a positive turn about it lifts the child (see module doc).
    dx, dy = ny, -nx
    origin = (x0, y0) if dx * ux + dy * uy > 0 else (x1, y1)
    return HingeAxis(
        name=rep.name, parent=parent, child=child,
        origin=(float(origin[0]), float(origin[1]), mid),
        direction=(float(dx), float(dy), 0.0), normal=(float(nx), float(ny), 0.0),
        length=length, gap=free, range_rad=rep.range_rad,
    )


def axis_height(gap: float, phi: float) -> float:
    """Height over the flexible mid-plane of the axis the child turns about (arc model), mm.

    A flexure of length ``gap`` bent into a circular arc by ``phi`` moves its far
    end exactly as a turn by ``phi`` about a line over the hinge line at this height.

    >>> axis_height(0.0, 1.0), round(axis_height(math.pi, math.pi), 12)
    (0.0, 1.0)
    >>> axis_height(2.0, 0.0) == 0.0 and axis_height(2.0, -0.5) == -axis_height(2.0, 0.5)
    True
    """
    if abs(phi) < 1e-2:  # series of 1/phi - cot(phi/2)/2: the closed form cancels badly here
        return gap * (phi / 12.0 + phi**3 / 720.0 + phi**5 / 30240.0)
    return gap * (1.0 / phi - 0.5 / math.tan(0.5 * phi))


def rotation(direction: tuple[float, float, float], phi: float) -> np.ndarray:
    """3x3 rotation by ``phi`` about the unit vector ``direction`` (right hand)."""
    u = np.asarray(direction, dtype=float)
    k = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    return np.eye(3) + math.sin(phi) * k + (1.0 - math.cos(phi)) * (k @ k)


def turn_about(point: np.ndarray, direction: tuple[float, float, float], phi: float) -> np.ndarray:
    """4x4 turn by ``phi`` about the line through ``point`` along ``direction``."""
    r = rotation(direction, phi)
    out = np.eye(4)
    out[:3, :3] = r
    out[:3, 3] = np.asarray(point, dtype=float) - r @ np.asarray(point, dtype=float)
    return out


def relative_motion(axis: HingeAxis, phi: float, model: Model = "arc") -> np.ndarray:
    """4x4 motion of ``axis.child`` relative to its parent for a fold of ``phi``."""
    if model not in MODELS:
        raise DesignError(f"unknown hinge model '{model}' (models: {', '.join(MODELS)})")
    lift = axis_height(axis.gap, phi) if model == "arc" else 0.0
    centre = np.asarray(axis.origin) + np.array([0.0, 0.0, lift])
    return turn_about(centre, axis.direction, phi)


def check_angles(tree: FoldTree, angles: Mapping[str, float], tol: Tolerance = TOL) -> None:
    """Reject unknown hinges and angles that are not finite or exceed a hinge's range.

    Raises
    ------
    DesignError
        Naming the hinge and the numbers (degrees, as the command line takes them).
    """
    known = {ax.name: ax for ax in tree.axes}
    for name, phi in angles.items():
        if name not in known:
            listed = ", ".join(known) or "none"
            raise DesignError(f"--fold: no hinge named '{name}' (hinges: {listed})")
        if not math.isfinite(phi):
            raise DesignError(f"--fold {name}: angle {phi} is not a number")
        ax = known[name]
        if abs(phi) > ax.range_rad + tol.angle:
            raise DesignError(
                f"--fold {name}={math.degrees(phi):g}: beyond the hinge's range of "
                f"+-{math.degrees(ax.range_rad):g} deg"
            )


def fold_transforms(tree: FoldTree, angles: Mapping[str, float], model: Model = "arc") -> dict[str, np.ndarray]:
    """World motion (4x4) of every body for the fold ``angles`` (hinge name -> radians).

    Hinges not named stay flat.  The root body does not move.  Angles are not
    range-checked here (see :func:`check_angles`), so any fold can be composed.
    """
    unknown = set(angles) - {ax.name for ax in tree.axes}
    if unknown:
        raise DesignError(f"no hinge named '{sorted(unknown)[0]}' (hinges: {', '.join(a.name for a in tree.axes)})")
    out = {name: np.eye(4) for name in tree.bodies}
    if tree.welds:  # bodies in tree order (parents first), each turned about its hinge or moved with its weld
        by_child = {ax.child: ax for ax in tree.axes}
        for n in tree.bodies:
            if n in tree.welds:
                out[n] = out[tree.welds[n]]
            elif n in by_child:
                ax = by_child[n]
                out[n] = out[ax.parent] @ relative_motion(ax, float(angles.get(ax.name, 0.0)), model)
        return out
    for ax in tree.axes:  # parents come first, so out[ax.parent] is final here
        out[ax.child] = out[ax.parent] @ relative_motion(ax, float(angles.get(ax.name, 0.0)), model)
    return out


def bend(axis: HingeAxis, phi: float, points: np.ndarray, tol: Tolerance = TOL) -> np.ndarray:
    """Where the arc model puts flexure points (n x 3, flat frame) in the parent's frame.

    Points with ``-gap/2 <= s <= gap/2`` across the hinge line lie on the bent
    flexure: the mid-plane becomes an arc of length ``gap`` (curvature
    ``phi / gap``) and every point keeps its height over the mid-plane along the
    arc's normal.  Points past the strip continue rigidly (the parent side stays,
    the child side moves as :func:`relative_motion`), so the map is continuous.
    """
    pts = np.asarray(points, dtype=float)
    s, _, w = axis.local(pts)
    half = 0.5 * axis.gap
    u = np.clip(s, -half, half) + half  # arc length from the parent's edge
    beyond = s - np.clip(s, -half, half)  # straight run past either end
    n, z = np.asarray(axis.normal), np.array([0.0, 0.0, 1.0])
    if abs(phi) <= tol.angle or axis.gap <= 0.0:
        return pts.copy()  # flat (within tolerance): the curvature would underflow
    k = phi / axis.gap
    theta = k * u
    theta_end = np.where(beyond > 0.0, theta, 0.0)  # parent side runs on along the flat
    along = (np.sin(theta) / k)[:, None] * n + ((1.0 - np.cos(theta)) / k)[:, None] * z
    tangent = np.cos(theta_end)[:, None] * n + np.sin(theta_end)[:, None] * z
    up = -np.sin(theta)[:, None] * n + np.cos(theta)[:, None] * z
    base = pts - s[:, None] * n - w[:, None] * z  # foot on the hinge line at mid-plane height
    return base + (-half) * n + along + beyond[:, None] * tangent + w[:, None] * up
