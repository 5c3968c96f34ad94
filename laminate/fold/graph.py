"""The joint graph of a fold mechanism: hinges and mounts, a spanning tree, loop joints.

A design's bodies and joints (its hinges, and its ``[[mounts]]``: a body turning about a
fixed world axis) form a graph.  :func:`fold_mechanism` orients it as a spanning tree from
the ground (the root body, or the world when the design has mounts); every joint left
over closes a loop.  It also counts the degrees of freedom: the loops' joints less the
rank of the closure Jacobian (:mod:`laminate.fold.closure`) at a generic closed pose near
the start (the flat state itself is singular for origami vertices, whose creases lie in
one plane).  :mod:`laminate.fold.solve` solves it; the :class:`Mechanism` value itself is
:mod:`laminate.fold.mechanism`'s.

>>> from laminate.design.parse import design_from_mapping
>>> sq = lambda x, y: [[x, y], [x + 20, y], [x + 20, y + 20], [x, y + 20]]
>>> d = design_from_mapping({"name": "pair", "layup": "paper",
...     "bodies": [{"name": "a", "outline": sq(0, 0)}, {"name": "b", "outline": sq(20, 0)}],
...     "hinges": [{"bodies": ["a", "b"]}]})
>>> m = fold_mechanism(d)
>>> m.ground, [j.name for j in m.joints], m.loops, m.dof
('a', ['a-b'], (), 1)
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from laminate.design.features import welds_of
from laminate.design.gaps import hinge_gap_of, required_gap
from laminate.design.lines import hinge_line
from laminate.design.values import Design, Mount
from laminate.errors import DesignError
from laminate.fold.closure import CLOSURE_TOL, closure, closure_geometry, newton, rank, spectrum
from laminate.fold.mechanism import Joint, Mechanism
from laminate.fold.tree import HingeAxis, _axis
from laminate.layup import flexible_mid_plane
from laminate.limits import LIMITS, Limits, check_count
from laminate.manufacture.values import Build, HingeReport
from laminate.tolerance import TOL

_NUDGE = 0.02  # rad, how far off a singular start the generic configuration lies


# --------------------------------------------------------------------------- structure


def _unit(v: tuple[float, float, float] | np.ndarray) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    return a / np.linalg.norm(a)


def mount_zero(mount: Mount, mid: float) -> np.ndarray:
    """4x4 placement of a mounted body's flat frame at mount angle 0.

    ``line[0]`` (at the flexible mid-plane) goes to ``point``, the line along
    ``direction``, and the flat +z as close to ``up`` (default world +z) as the axis allows.
    """
    (x0, y0), (x1, y1) = mount.line
    a = _unit((x1 - x0, y1 - y0, 0.0))  # line direction, flat frame
    flat = np.column_stack([a, np.cross([0.0, 0.0, 1.0], a), [0.0, 0.0, 1.0]])
    d = _unit(mount.direction)
    up = np.asarray(mount.up if mount.up is not None else (0.0, 0.0, 1.0), dtype=float)
    up = up - (up @ d) * d
    if np.linalg.norm(up) < 1e-9:  # a vertical axis and no up given: face +x
        up = np.array([1.0, 0.0, 0.0]) - d[0] * d
    up = _unit(up)
    world = np.column_stack([d, np.cross(up, d), up])
    out = np.eye(4)
    out[:3, :3] = world @ flat.T
    out[:3, 3] = np.asarray(mount.point, dtype=float) - out[:3, :3] @ np.array([x0, y0, mid])
    return out


def _mount_axis(mount: Mount) -> HingeAxis:
    d = tuple(float(c) for c in _unit(mount.direction))
    return HingeAxis(name=mount.driver, parent="", child=mount.body, origin=tuple(map(float, mount.point)),
                     direction=d, normal=(0.0, 0.0, 0.0), length=1.0, gap=0.0, range_rad=math.inf)  # type: ignore[arg-type]


@dataclass(frozen=True, slots=True)
class _Hinges:
    """What the solver reads of a build: the design, its hinge reports and its welds."""

    design: Design
    hinges: tuple[HingeReport, ...]
    welds: tuple[tuple[str, str], ...] = ()


def _hinges_of(design: Design) -> _Hinges:
    """Hinge lines and gaps straight from a design (no manufacturing geometry needed)."""
    return _Hinges(design, tuple(
        HingeReport(h.bodies, hinge_line(design, h), hinge_gap_of(design, h), h.range_rad,
                    required_gap(design, h), h.kind, h.name) for h in design.hinges), welds_of(design, TOL))


def loop_count(design: Design) -> int:
    """Independent closed loops of the design's joint graph (hinges and mounts; the world is one
    vertex): joints less bodies plus connected parts, counted without any geometry.

    >>> from laminate.design.parse import design_from_mapping
    >>> sq = lambda x, y: [[x, y], [x + 20, y], [x + 20, y + 20], [x, y + 20]]
    >>> loop_count(design_from_mapping({"name": "pair", "layup": "paper",
    ...     "bodies": [{"name": "a", "outline": sq(0, 0)}, {"name": "b", "outline": sq(20, 0)}],
    ...     "hinges": [{"bodies": ["a", "b"]}]}))
    0
    """
    parent: dict[object, object] = {}

    def find(x: object) -> object:
        parent.setdefault(x, x)
        while parent[x] != x:
            parent[x] = parent[parent[x]]  # path halving
            x = parent[x]
        return x

    loops = 0
    edges = [tuple(h.bodies) for h in design.hinges] + [(None, m.body) for m in getattr(design, "mounts", ())]
    for a, b in edges:
        ra, rb = find(a), find(b)
        if ra == rb:
            loops += 1
        else:
            parent[ra] = rb
    return loops


def check_loops(design: Design, limits: Limits = LIMITS) -> None:
    """Refuse, before any geometry or solving, a design with more closed loops than a fold
    is solved for (:attr:`laminate.limits.Limits.closed_loops`): the closure analysis is
    dense linear algebra, cubic in the loops."""
    check_count(f"design '{design.name}' closed loops of hinges", loop_count(design), limits.closed_loops,
                "closed loops a fold is solved for")


def check_fold_names(design: Design, names: Iterable[str]) -> None:
    """Refuse, before any building or solving, a ``--fold`` name that is no hinge or mount of
    ``design`` (the message :meth:`laminate.fold.mechanism.Mechanism.index` gives)."""
    hinges = [h.name for h in design.hinges]
    mounts = [m.driver for m in getattr(design, "mounts", ())]
    known = set(hinges) | set(mounts)
    for name in names:
        if name in known:
            continue
        listed = ", ".join(hinges) or "none"
        if len(listed) > 300:  # a tessellation's thousands of hinges: the first few, and how many
            listed = ", ".join(hinges[:8]) + f", ... ({len(hinges)} hinges)"
        if mounts:
            raise DesignError(f"--fold: no hinge or mount named '{name}' (hinges: {listed}; mounts: {', '.join(mounts)})")
        raise DesignError(f"--fold: no hinge named '{name}' (hinges: {listed})")


def fold_mechanism(build: Build | Design, root: str | None = None) -> Mechanism:
    """The joint graph of ``build``: a spanning tree from the ground and its loop joints.

    ``build`` may be a :class:`~laminate.design.values.Design`: the hinge lines and gaps come
    straight from it (the same as its build's), so a design the manufacturing rules
    would still refuse can be folded.

    The ground is ``root`` (default: the first body) for a design without mounts, and
    the world for one with mounts (``root`` is then refused: the mounts place it).

    Raises
    ------
    DesignError
        For an unknown root, or a root given for a mounted design.
    """
    check_loops(build if isinstance(build, Design) else build.design)  # before any work
    if isinstance(build, Design):
        build = _hinges_of(build)  # type: ignore[assignment]
    d = build.design
    names = [b.name for b in d.bodies]
    mounts = tuple(getattr(d, "mounts", ()))
    if mounts and root is not None and root != names[0]:
        raise DesignError(f"--root {root}: design '{d.name}' is held by its mounts "
                          f"({', '.join(m.driver for m in mounts)}), not by a root body")
    ground = None if mounts else (names[0] if root is None else root)
    if ground is not None and ground not in names:
        raise DesignError(f"root body '{ground}' is not in the design (bodies: {', '.join(names)})")
    mid = flexible_mid_plane(d.layup)
    # Every joint as (name, kind, a, b, build index or mount); a is None for the world.
    raw: list[tuple[str, str, str | None, str, object]] = [
        (rep.name, "hinge", rep.bodies[0], rep.bodies[1], i) for i, rep in enumerate(build.hinges)]
    raw += [(m.driver, "mount", None, m.body, m) for m in mounts]
    adjacent: dict[str | None, list[int]] = {n: [] for n in [None, *names]}
    for k, (_, _, a, b, _) in enumerate(raw):
        adjacent[a].append(k)
        adjacent[b].append(k)
    # Welded bodies (met along an edge without a hinge) move with the body that reaches
    # them first; a weld that would close a loop is left out.
    welds = tuple(getattr(build, "welds", ()))
    welded_to: dict[str, list[str]] = {}
    for a, b in welds:
        welded_to.setdefault(a, []).append(b)
        welded_to.setdefault(b, []).append(a)
    # Breadth first from the ground: shallow trees keep paths (and error growth) short.
    oriented: dict[int, tuple[str | None, str]] = {}
    order: list[int] = []
    joined: list[tuple[str, str, int]] = []  # welds: (parent, child, tree joints placed before it)
    seen: set[str | None] = {ground}
    queue: list[str | None] = [ground]
    used: set[int] = set()
    while queue:
        body = queue.pop(0)
        for k in adjacent[body]:
            if k in used:
                continue
            used.add(k)
            _, _, a, b, _ = raw[k]
            other = b if a == body else a
            if other in seen:
                oriented[k] = (a, b)  # a loop joint keeps the design's order
                continue
            seen.add(other)
            queue.append(other)
            oriented[k] = (body, other)  # type: ignore[assignment]
            order.append(k)
        for other in welded_to.get(body, ()):  # type: ignore[arg-type]
            if other not in seen:
                seen.add(other)
                queue.append(other)
                joined.append((body, other, len(order)))  # type: ignore[arg-type]
    joints = []
    for k, (name, kind, _, _, src) in enumerate(raw):
        parent, child = oriented.get(k, (raw[k][2], raw[k][3]))
        if kind == "hinge":
            assert isinstance(src, int)
            ax = _axis(build, src, parent, child, mid)  # type: ignore[arg-type]
            joints.append(Joint(name, kind, parent, child, ax, build.hinges[src].range_rad, np.eye(4)))
        else:
            assert isinstance(src, Mount)
            joints.append(Joint(name, kind, None, child, _mount_axis(src), math.inf, mount_zero(src, mid)))
    loops = tuple(k for k in range(len(raw)) if k not in set(order) and k in oriented)
    index = {n: i for i, n in enumerate(names)}
    paths = np.zeros((len(names) + 1, len(joints)), dtype=bool)  # the last row: the world
    pending = list(joined)
    for n, k in enumerate(order):
        while pending and pending[0][2] <= n:  # a welded body takes its parent's path
            wp, wc, _ = pending.pop(0)
            paths[index[wc]] = paths[index[wp]]
        j = joints[k]
        row = paths[index[j.parent]] if j.parent is not None else np.zeros(len(joints), dtype=bool)
        paths[index[j.child]] = row
        paths[index[j.child], k] = True
    for wp, wc, _ in pending:
        paths[index[wc]] = paths[index[wp]]
    anchors = np.zeros((len(loops), 3, 4))
    for li, k in enumerate(loops):
        ax = joints[k].axis
        o = np.asarray(ax.origin)
        if joints[k].kind == "mount":
            zero = joints[k].zero  # world axis -> the body's flat frame at angle 0
            inv = np.linalg.inv(zero)
            o = inv[:3, :3] @ o + inv[:3, 3]
            dirn = inv[:3, :3] @ np.asarray(ax.direction)
            n = np.cross([0.0, 0.0, 1.0], dirn)
            n = n / max(np.linalg.norm(n), 1e-12)
            length = 20.0
        else:
            dirn, n, length = np.asarray(ax.direction), np.asarray(ax.normal), ax.length
        for p, pt in enumerate((o, o + length * dirn, o + length * n)):
            anchors[li, p] = (*pt, 1.0)
    bridges = _bridges(raw, names)
    mech = Mechanism(d.name, tuple(names), ground, tuple(joints), tuple(order), loops, bridges, mid, 0,
                     np.zeros(len(joints)), paths, anchors, {rep.name: rep.bodies for rep in build.hinges},
                     welds=tuple(joined))
    generic, dof = _generic(mech)
    object.__setattr__(mech, "generic", generic)
    object.__setattr__(mech, "dof", dof)
    return mech


def _bridges(raw: list, names: list[str]) -> frozenset[int]:
    """Joints on no cycle of the joint graph (removing one splits the graph)."""
    out = set()
    nodes = [None, *names]
    for k in range(len(raw)):
        adj: dict[str | None, list[str | None]] = {n: [] for n in nodes}
        for m, (_, _, a, b, _) in enumerate(raw):
            if m != k:
                adj[a].append(b)
                adj[b].append(a)
        start, goal = raw[k][2], raw[k][3]
        seen, todo = {start}, [start]
        while todo:
            for nxt in adj[todo.pop()]:
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        if goal not in seen:
            out.add(k)
    return frozenset(out)


def _generic(mech: Mechanism) -> tuple[np.ndarray, int]:
    """A closed configuration near the start, off any singularity there, and the DOF there."""
    n = len(mech.joints)
    if not mech.loops:
        return np.zeros(n), n
    g = closure_geometry(mech, "pin")
    everything = np.asarray([k for k in range(n) if k not in mech.bridges], dtype=int)  # the loops' joints
    q, err, _, _ = newton(mech, g, np.zeros(n), everything, 60)
    if err > CLOSURE_TOL:
        return q, n - rank(closure(mech, g, q)[1])  # type: ignore[arg-type]
    rng = np.random.default_rng(7)  # deterministic: the same DOF every run
    best_rank, best = -1, q
    for _ in range(3):
        jac = closure(mech, g, q)[1]
        assert jac is not None
        r, null = spectrum(jac)
        if not null.shape[1]:
            return q, n - r
        v = null @ rng.standard_normal(null.shape[1])
        v[list(mech.bridges)] = 0.0  # a joint on no loop changes no closure: leave it flat
        if not np.any(v):
            return q, n - r
        trial, err, _, _ = newton(mech, g, q + _NUDGE * v / np.linalg.norm(v), everything, 60)
        if err <= CLOSURE_TOL:
            r = rank(closure(mech, g, trial)[1])  # type: ignore[arg-type]
            if r > best_rank:
                best_rank, best = r, trial
    if best_rank < 0:
        return q, n - rank(closure(mech, g, q)[1])  # type: ignore[arg-type]
    return best, n - best_rank


def degrees_of_freedom(build: Build | Design) -> int:
    """The mechanism's degrees of freedom: joints less independent closure constraints."""
    return fold_mechanism(build).dof


__all__ = ["check_fold_names", "check_loops", "degrees_of_freedom", "fold_mechanism", "loop_count", "mount_zero"]
