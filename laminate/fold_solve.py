"""Folding any mechanism: hinge trees, closed loops and bodies mounted on world axes.

A design's bodies and joints (its hinges, and its ``[[mounts]]``: a body turning about a
fixed world axis) form a graph.  A spanning tree of it from the ground (the root body,
or the world when the design has mounts) places every body from the angles of the tree
joints (:mod:`laminate.fold` gives each joint's motion).  Every joint left over closes
a loop: its two bodies must meet there as the joint allows, which is written as three
points of the joint's line frame agreeing in both bodies (mm).  Given the angles of
some joints (the *drivers*), the other angles solve these closure equations by damped
Gauss-Newton with an analytic Jacobian, continued in small steps of the drivers from
the flat (or first assembled) state, so the pose is the one continuous from there.

The mechanism's degrees of freedom are the joints less the rank of the closure
Jacobian at a generic configuration near the start (the flat state itself is singular
for origami vertices, whose creases all lie in one plane).

>>> from laminate.design import design_from_mapping
>>> from laminate.manufacture import build
>>> sq = lambda x, y: [[x, y], [x + 20, y], [x + 20, y + 20], [x, y + 20]]
>>> d = design_from_mapping({"name": "pair", "layup": "paper",
...     "bodies": [{"name": "a", "outline": sq(0, 0)}, {"name": "b", "outline": sq(20, 0)}],
...     "hinges": [{"bodies": ["a", "b"]}]})
>>> s = solve_fold(build(d), {"a-b": math.pi / 2}, model="pin")
>>> s.dof, round(math.degrees(s.angles["a-b"]), 9), s.residual
(1, 90.0, 0.0)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from laminate.design import Design, Mount, hinge_gap_of, hinge_line, required_gap
from laminate.errors import DesignError
from laminate.fold_closure import SOLVE_TOL, ClosureGeometry, closure, closure_geometry, newton, rank, spectrum
from laminate.fold import MODELS, HingeAxis, Model, _axis
from laminate.layup import flexible_mid_plane
from laminate.manufacture import Build, HingeReport

#: A closed pose must meet within this (mm); the solver aims far below it.
CLOSURE_TOL = 1e-3
_MAX_STEP = 0.5  # rad, the largest driver step of the continuation
_NUDGE = 0.02  # rad, how far off a singular start the generic configuration lies


@dataclass(frozen=True, slots=True, eq=False)
class Joint:
    """One joint of the mechanism, oriented from ``parent`` to ``child``.

    ``parent`` is ``None`` for a mount (the world).  ``axis`` is the hinge line in the
    parent's flat-pattern frame (for a mount: the world axis); ``zero`` is a mount's
    placement of its body at angle 0 (identity for hinges).
    """

    name: str
    kind: str  # "hinge" or "mount"
    parent: str | None
    child: str
    axis: HingeAxis
    range_rad: float
    zero: np.ndarray = field(repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Mechanism:
    """The joint graph of a build, ready to solve (see :func:`fold_mechanism`).

    ``tree`` lists the spanning-tree joints (indices into ``joints``) parents first;
    ``loops`` the joints that close loops.  ``ground`` is the body that stays put, or
    ``None`` when mounts hold the mechanism to the world.  ``dof`` counts its degrees
    of freedom near the start (pin hinges); ``bridges`` are joints on no loop (free on
    their own).  A joint's ``axis`` is its line in the parent's flat-pattern frame
    (``origin`` at the flexible mid-plane, ``direction`` such that a positive angle turns
    the child about it, right hand), so a simulator's hinge joint can be placed on it.
    """

    design: str
    bodies: tuple[str, ...]
    ground: str | None
    joints: tuple[Joint, ...]
    tree: tuple[int, ...]
    loops: tuple[int, ...]
    bridges: frozenset[int]
    mid_plane: float
    dof: int
    generic: np.ndarray = field(repr=False)  # joint angles of a generic closed configuration
    _paths: np.ndarray = field(repr=False)  # (bodies + 1, joints): tree joints from the ground to each body
    _anchors: np.ndarray = field(repr=False)  # (loops, 3, 4): closure points in the loop child's flat frame
    hinge_bodies: Mapping[str, tuple[str, str]] = field(default_factory=dict)  # hinge -> bodies, design order
    _starts: dict = field(default_factory=dict, repr=False)  # start configurations solved so far

    def index(self, name: str) -> int:
        """The index of the joint called ``name``."""
        for i, j in enumerate(self.joints):
            if j.name == name:
                return i
        hinges = ", ".join(j.name for j in self.joints if j.kind == "hinge") or "none"
        mounts = ", ".join(j.name for j in self.joints if j.kind == "mount")
        if mounts:
            raise DesignError(f"--fold: no hinge or mount named '{name}' (hinges: {hinges}; mounts: {mounts})")
        raise DesignError(f"--fold: no hinge named '{name}' (hinges: {hinges})")

    @property
    def drivers(self) -> tuple[str, ...]:
        """Names a fold may drive: every hinge and mount."""
        return tuple(j.name for j in self.joints)


@dataclass(frozen=True, slots=True, eq=False)
class FoldState:
    """A solved pose.

    Attributes
    ----------
    poses:
        Body name -> 4x4 rigid transform of its flat-pattern frame into the world, mm.
    angles:
        Hinge name -> fold angle, rad (every hinge; sign as ``--fold``).
    mounts:
        Mount driver name -> mount angle, rad.
    residual:
        Largest distance between where a loop joint's two bodies put one of its three
        closure points (on and beside the joint's line), mm (0 for a tree).
    dof:
        Degrees of freedom at this pose: of the branch through it, off a singularity
        (:attr:`Mechanism.dof` counts them near the start).
    drivers:
        The joints whose angles were given.
    model, root:
        The hinge model, and the ground body (``None``: the world, through mounts).
    """

    poses: Mapping[str, np.ndarray]
    angles: Mapping[str, float]
    mounts: Mapping[str, float]
    residual: float
    dof: int
    drivers: tuple[str, ...]
    model: str
    root: str | None
    loops: tuple[str, ...] = ()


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
    """What the solver reads of a build: the design and its hinge reports."""

    design: Design
    hinges: tuple[HingeReport, ...]


def _hinges_of(design: Design) -> _Hinges:
    """Hinge lines and gaps straight from a design (no manufacturing geometry needed)."""
    return _Hinges(design, tuple(
        HingeReport(h.bodies, hinge_line(design, h), hinge_gap_of(design, h), h.range_rad,
                    required_gap(design, h), h.kind, h.name) for h in design.hinges))


def fold_mechanism(build: Build | Design, root: str | None = None) -> Mechanism:
    """The joint graph of ``build``: a spanning tree from the ground and its loop joints.

    ``build`` may be a :class:`~laminate.design.Design`: the hinge lines and gaps come
    straight from it (the same as its build's), so a design the manufacturing rules
    would still refuse can be folded.

    The ground is ``root`` (default: the first body) for a design without mounts, and
    the world for one with mounts (``root`` is then refused: the mounts place it).

    Raises
    ------
    DesignError
        For an unknown root, or a root given for a mounted design.
    """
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
    # Breadth first from the ground: shallow trees keep paths (and error growth) short.
    oriented: dict[int, tuple[str | None, str]] = {}
    order: list[int] = []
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
    for k in order:
        j = joints[k]
        row = paths[index[j.parent]] if j.parent is not None else np.zeros(len(joints), dtype=bool)
        paths[index[j.child]] = row
        paths[index[j.child], k] = True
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
                     np.zeros(len(joints)), paths, anchors, {rep.name: rep.bodies for rep in build.hinges})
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
    everything = np.arange(n)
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
        trial, err, _, _ = newton(mech, g, q + _NUDGE * v / np.linalg.norm(v), everything, 60)
        if err <= CLOSURE_TOL:
            r = rank(closure(mech, g, trial)[1])  # type: ignore[arg-type]
            if r > best_rank:
                best_rank, best = r, trial
    if best_rank < 0:
        return q, n - rank(closure(mech, g, q)[1])  # type: ignore[arg-type]
    return best, n - best_rank


# --------------------------------------------------------------------------- solving


def degrees_of_freedom(build: Build | Design) -> int:
    """The mechanism's degrees of freedom: joints less independent closure constraints."""
    return fold_mechanism(build).dof


def _fmt_deg(x: float) -> str:
    return f"{math.degrees(x):g}"


def _check_drivers(mech: Mechanism, drivers: Mapping[str, float]) -> dict[int, float]:
    out = {}
    for name, phi in drivers.items():
        k = mech.index(name)
        j = mech.joints[k]
        if not math.isfinite(phi):
            raise DesignError(f"--fold {name}: angle {phi} is not a number")
        if abs(phi) > j.range_rad + 1e-9:
            raise DesignError(f"--fold {name}={_fmt_deg(phi)}: beyond the hinge's range of "
                              f"+-{_fmt_deg(j.range_rad)} deg")
        out[k] = float(phi)
    return out


def _check_constraint(mech: Mechanism, jac: np.ndarray, fixed: np.ndarray, given: list[int]) -> None:
    """Refuse driver sets that leave loop joints free or fight the loops, judged by the
    closure Jacobian ``jac`` at a closed pose off any singularity."""
    free = np.flatnonzero(~fixed)
    rank_all, rank_free = rank(jac), rank(jac[:, free])
    dof = len(mech.joints) - rank_all  # on the branch the fold starts along
    names = [mech.joints[k].name for k in given]
    if rank_free < len(free):
        null = spectrum(jac[:, free])[1]
        loose = [mech.joints[free[i]].name for i in np.flatnonzero(np.max(np.abs(null), axis=1) > 1e-6)]
        loop_given = [k for k in given if k not in mech.bridges]
        if len(loop_given) >= dof - sum(1 for k in mech.bridges):
            raise DesignError(
                f"--fold: drivers {', '.join(names)} do not determine hinges {', '.join(loose)} at the "
                f"start pose (a singular choice there, {dof} degrees of freedom); drive other joints")
        raise DesignError(
            f"--fold under-constrains the mechanism ({dof} degrees of freedom, "
            f"{len(given)} driven: {', '.join(names) or 'none'}): hinges {', '.join(loose)} are free; "
            f"fold {len(free) - rank_free} more of them")
    if rank_free < rank_all:
        loop_drivers = [n for k, n in zip(given, names) if k not in mech.bridges]
        raise DesignError(
            f"--fold over-constrains the mechanism ({dof} degrees of freedom): drivers "
            f"{', '.join(loop_drivers)} cannot all be set; drop {rank_all - rank_free} of them")


def solve_fold(
    build: Build | Design | Mechanism,
    drivers: Mapping[str, float],
    model: Model = "arc",
    root: str | None = None,
    guess: Mapping[str, float] | None = None,
    max_step: float = _MAX_STEP,
    check_range: bool = True,
) -> FoldState:
    """Pose every body of ``build`` for the driver angles ``drivers`` (joint name -> rad).

    Joints on no loop that are not driven stay at 0 (flat, or a mount's zero).  The
    loops' other joints are solved, continuing in steps of at most ``max_step`` from the
    flat state (or, for a mounted design, the first assembled pose near ``guess`` or
    flat), so the result is on the branch continuous from there.  ``build`` may be a
    :class:`Mechanism` from :func:`fold_mechanism` to skip analysing it again.  With
    ``check_range`` False a solved hinge may end past its range (the caller reports it);
    driven angles are always checked.

    Raises
    ------
    DesignError
        One line: an unknown joint, an angle past a hinge's range (driven or solved),
        a driver set that under- or over-constrains the loops, or a pose that cannot
        close (residual above :data:`CLOSURE_TOL` mm), naming the hinges and residual.
    """
    return _solve_path(build, drivers, model, root, guess, max_step, check_range, [1.0])[-1]


def fold_path(build: Build | Design | Mechanism, drivers: Mapping[str, float], model: Model = "arc",
              root: str | None = None, frames: int = 24, guess: Mapping[str, float] | None = None,
              max_step: float = _MAX_STEP) -> tuple[FoldState, ...]:
    """``frames`` poses from the start (drivers at 0: flat, or a mounted design's zero
    pose) to ``drivers``, evenly spaced in the driver angles, solved in one continuation
    so that every frame lies on one branch; the last is :func:`solve_fold`'s pose."""
    if frames < 2:
        raise DesignError(f"a fold path needs at least 2 frames, got {frames}")
    return _solve_path(build, drivers, model, root, guess, max_step, True,
                       [i / (frames - 1) for i in range(frames)])


def _solve_path(build: Build | Design | Mechanism, drivers: Mapping[str, float], model: str,
                root: str | None, guess: Mapping[str, float] | None, max_step: float, check_range: bool,
                fractions: list[float]) -> list[FoldState]:
    """The poses at ``fractions`` (0 to 1) of the way from the start to the drivers."""
    if model not in MODELS:
        raise DesignError(f"unknown hinge model '{model}' (models: {', '.join(MODELS)})")
    mech = build if isinstance(build, Mechanism) else fold_mechanism(build, root)
    target = _check_drivers(mech, drivers)
    n = len(mech.joints)
    fixed = np.zeros(n, dtype=bool)
    fixed[list(target)] = True
    fixed[list(mech.bridges)] = True  # a joint on no loop is set by its driver or stays at 0
    g = closure_geometry(mech, model)
    goal = np.zeros(n)
    for k, v in target.items():
        goal[k] = v
    out = []
    if not mech.loops:
        for f in fractions:
            out.append(_state(mech, g, goal * f, n, drivers, model, check_range))
        return out
    q, jac = _start(mech, g, goal, fixed, list(target), guess)
    assembled = mech._starts[("assembled", g.arc, tuple(sorted((guess or {}).items())))][0]
    for f in fractions:
        if f == 0.0:  # the start itself: flat, or the assembled pose, before any step off it
            out.append(_state(mech, g, assembled, n - rank(closure(mech, g, assembled)[1]),  # type: ignore[arg-type]
                              drivers, model, check_range))
            continue
        aim = goal * f  # the drivers' share of the way from 0
        q, _, jac = _continue(mech, g, q, jac, aim, fixed, max_step)
        out.append(_state(mech, g, q, n - rank(jac), drivers, model, check_range))
    return out


def _state(mech: Mechanism, g: ClosureGeometry, q: np.ndarray, dof: int, drivers: Mapping[str, float],
           model: str, check_range: bool) -> FoldState:
    """The :class:`FoldState` of joint angles ``q``, refusing solved hinges past their range."""
    res, _, t = closure(mech, g, q, jacobian=False)
    err = float(np.max(np.linalg.norm(res.reshape(-1, 3), axis=1))) if res.size else 0.0  # mm, point to point
    past = [(j, q[k]) for k, j in enumerate(mech.joints) if abs(q[k]) > j.range_rad + 1e-9]
    if past and check_range:
        j, phi = past[0]
        raise DesignError(f"hinge {j.name} folds {_fmt_deg(phi)} deg to close the loop, past its range of "
                          f"+-{_fmt_deg(j.range_rad)} deg (drivers: "
                          f"{', '.join(f'{k}={_fmt_deg(v)}' for k, v in drivers.items())})")
    return FoldState(
        poses={name: t[i].copy() for i, name in enumerate(mech.bodies)},
        angles={j.name: float(q[k]) for k, j in enumerate(mech.joints) if j.kind == "hinge"},
        mounts={j.name: float(q[k]) for k, j in enumerate(mech.joints) if j.kind == "mount"},
        residual=float(err), dof=dof, drivers=tuple(drivers), model=model, root=mech.ground,
        loops=tuple(mech.joints[k].name for k in mech.loops),
    )


def _assemble(mech: Mechanism, g: ClosureGeometry, guess: Mapping[str, float] | None) -> np.ndarray:
    """A closed configuration to start from: flat if flat closes, else the nearest closed
    pose to ``guess`` (or flat) that least-squares steps find."""
    n = len(mech.joints)
    q0 = np.zeros(n)
    for name, v in (guess or {}).items():
        q0[mech.index(name)] = v
    movable = np.flatnonzero(~np.isin(np.arange(n), list(mech.bridges)))
    # Mounts at their zero first (the pose a mounted design's drivers start from), else anywhere.
    hinges = np.asarray([k for k in movable if mech.joints[k].kind == "hinge"], dtype=int)
    q, err = q0, math.inf
    if len(hinges) < len(movable) and len(hinges):
        q, err, _, _ = newton(mech, g, q0, hinges, 60)
    if err > SOLVE_TOL * 10:
        q, err, _, _ = newton(mech, g, q0, movable, 60)
    if err > CLOSURE_TOL:
        names = ", ".join(mech.joints[k].name for k in mech.loops)
        raise DesignError(f"the loops closed by {names} cannot be assembled under the "
                          f"{'arc' if g.arc else 'pin'} model (residual {err:.4g} mm); try --hinge-model pin")
    return q


def _start(mech: Mechanism, g: ClosureGeometry, goal: np.ndarray, fixed: np.ndarray, given: list[int],
           guess: Mapping[str, float] | None) -> tuple[np.ndarray, np.ndarray]:
    """The closed pose to continue from and its closure Jacobian, with the driver set checked there.

    At a singular start (a flat origami vertex, where every crease lies in one plane,
    admits more first-order motions than real ones) the pose steps off it first, along
    the first-order motion that best moves the drivers towards ``goal``, onto the
    branch that motion starts.
    """
    key = ("assembled", g.arc, tuple(sorted((guess or {}).items())))
    if key not in mech._starts:  # the assembled pose depends on the model and guess only
        qa = _assemble(mech, g, guess)
        ja = closure(mech, g, qa)[1]
        assert ja is not None
        mech._starts[key] = (qa, ja, rank(ja))
    qa, jac, r = mech._starts[key]
    q = qa.copy()
    generic_rank = len(mech.joints) - mech.dof
    if r < generic_rank:
        movable = np.flatnonzero(~np.isin(np.arange(len(q)), list(mech.bridges)))
        null = spectrum(jac[:, movable])[1]  # first-order motions
        drive = [i for i, k in enumerate(movable) if fixed[k]]
        want = (goal - q)[movable][drive]
        if len(drive) and np.linalg.norm(want) > 0:
            c = np.linalg.lstsq(null[drive], want / np.linalg.norm(want), rcond=None)[0]
        else:
            c = np.ones(null.shape[1])
        v = np.zeros(len(q))
        v[movable] = null @ c
        if np.linalg.norm(v) > 0:
            q, _, _, jac = newton(mech, g, q + _NUDGE * v / np.linalg.norm(v), movable, 60)
            r = rank(jac)
    check = ("checked", key, tuple(np.flatnonzero(fixed)))  # per start pose: branches differ
    if r < generic_rank or check not in mech._starts:
        _check_constraint(mech, jac, fixed, given)
        if r >= generic_rank:
            mech._starts[check] = True  # a verdict at a generic pose holds for every call
    return q, jac


def _continue(mech: Mechanism, g: ClosureGeometry, q: np.ndarray, jac: np.ndarray, goal: np.ndarray,
              fixed: np.ndarray, max_step: float) -> tuple[np.ndarray, float, np.ndarray]:
    """Continue the closed pose ``q`` (closure Jacobian ``jac``) to the driver goal in adaptive
    steps: (angles, residual mm, closure Jacobian there)."""
    free = np.flatnonzero(~fixed)
    drive = np.flatnonzero(fixed)
    start = q[fixed].copy()
    loop_fixed = fixed.copy()
    loop_fixed[list(mech.bridges)] = False
    span = float(np.max(np.abs(goal[loop_fixed] - q[loop_fixed]))) if loop_fixed.any() else 0.0
    largest = 1.0 if span == 0 else min(1.0, max_step / span)
    done, step, err = 0.0, largest, 0.0
    while done < 1.0:
        s = min(1.0, done + step)
        # Predictor: the tangent of the solution curve, -J_free^+ J_driven d(drivers).
        dd = (s - done) * (goal[fixed] - start)
        trial = q.copy()
        trial[fixed] = start + s * (goal[fixed] - start)
        if len(free) and jac.size:
            jf = jac[:, free]
            jtj = jf.T @ jf
            trial[free] -= np.linalg.solve(jtj + 1e-9 * (np.trace(jtj) / len(free) + 1.0) * np.eye(len(free)),
                                           jf.T @ (jac[:, drive] @ dd))
        last = s >= 1.0
        aim = SOLVE_TOL if last else 1e-4  # on the way, near the curve is enough
        new, err, its, jac_new = newton(mech, g, trial, free, 12, aim)
        jump = float(np.max(np.abs(new[free] - trial[free]))) if len(free) else 0.0
        if err <= aim * 10 and jump <= max(0.5 * max_step, 1e-6):
            q, done, jac = new, s, jac_new
            if its <= 3:
                step = min(step * 2.0, largest)
        else:
            step *= 0.5
            if step * span < 1e-5:
                break
    if err > 10 * SOLVE_TOL:
        q, err, _, jac = newton(mech, g, q, free, 20)
    if done < 1.0 or err > CLOSURE_TOL:
        loops = ", ".join(mech.joints[k].name for k in mech.loops)
        at = ", ".join(f"{mech.joints[k].name}={_fmt_deg(q[k])}" for k in np.flatnonzero(fixed)
                       if k not in mech.bridges)
        raise DesignError(f"the loops closed by {loops} cannot close at this fold (residual {err:.4g} mm "
                          f"> {CLOSURE_TOL:g} mm, reached {at} deg)")
    return q, err, jac


__all__ = [
    "CLOSURE_TOL",
    "FoldState",
    "Joint",
    "Mechanism",
    "degrees_of_freedom",
    "fold_mechanism",
    "fold_path",
    "mount_zero",
    "solve_fold",
]
