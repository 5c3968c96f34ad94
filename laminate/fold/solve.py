"""Folding any mechanism: hinge trees, closed loops and bodies mounted on world axes.

A design's bodies and joints (its hinges, and its ``[[mounts]]``: a body turning about a
fixed world axis) form a graph.  A spanning tree of it from the ground (the root body,
or the world when the design has mounts) places every body from the angles of the tree
joints (:mod:`laminate.fold.tree` gives each joint's motion).  Every joint left over closes
a loop: its two bodies must meet there as the joint allows, which is written as three
points of the joint's line frame agreeing in both bodies (mm).  Given the angles of
some joints (the *drivers*), the other angles solve these closure equations by damped
Gauss-Newton with an analytic Jacobian, continued in small steps of the drivers from
the flat (or first assembled) state, so the pose is the one continuous from there.

The joint graph and its degrees of freedom are :mod:`laminate.fold.graph`'s, the
closure kinematics :mod:`laminate.fold.closure`'s; this module continues the drivers.

>>> from laminate.design.parse import design_from_mapping
>>> from laminate.manufacture.process import build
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
from dataclasses import dataclass

import numpy as np

from laminate.design.values import Design
from laminate.errors import DesignError
from laminate.fold.closure import (
    CLOSURE_TOL, SOLVE_TOL, ClosureGeometry, closure, closure_geometry, newton, rank, spectrum,
)
from laminate.fold.graph import fold_mechanism
from laminate.fold.mechanism import Mechanism
from laminate.fold.tree import MODELS, Model
from laminate.manufacture.values import Build

_MAX_STEP = 0.5  # rad, the largest driver step of the continuation
_NUDGE = 0.02  # rad, how far off a singular start the first step goes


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


# --------------------------------------------------------------------------- solving


def _names(names: list[str], most: int = 8) -> str:
    """``a, b, c`` or ``a, b, ... and 12 more``: one line stays readable for big sheets."""
    if len(names) <= most:
        return ", ".join(names) or "none"
    return f"{', '.join(names[:most])} and {len(names) - most} more"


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


def _check_constraint(mech: Mechanism, jac: np.ndarray, fixed: np.ndarray, given: list[int], arc: bool = False
                      ) -> None:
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
                f"--fold: drivers {_names(names)} do not determine hinges {_names(loose)} at the "
                f"start pose (a singular choice there, {dof} degrees of freedom); drive other joints")
        raise DesignError(
            f"--fold under-constrains the mechanism ({dof} degrees of freedom, "
            f"{len(given)} driven: {_names(names)}): hinges {_names(loose)} are free; "
            f"fold {len(free) - rank_free} more of them")
    if rank_free < rank_all:
        loop_drivers = [n for k, n in zip(given, names) if k not in mech.bridges]
        raise DesignError(
            f"--fold over-constrains the mechanism ({dof} degrees of freedom): drivers "
            f"{_names(loop_drivers)} cannot all be set; drop {rank_all - rank_free} of them"
            + ("; arc hinges rise off their lines as they bend, which locks most loops: try --hinge-model pin"
               if arc else ""))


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
        names = _names([mech.joints[k].name for k in mech.loops])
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
        _check_constraint(mech, jac, fixed, given, g.arc)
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
        loops = _names([mech.joints[k].name for k in mech.loops])
        at = _names([f"{mech.joints[k].name}={_fmt_deg(q[k])}" for k in np.flatnonzero(fixed)
                     if k not in mech.bridges])
        raise DesignError(f"the loops closed by {loops} cannot close at this fold (residual {err:.4g} mm "
                          f"> {CLOSURE_TOL:g} mm, reached {at} deg)")
    return q, err, jac


def sense_guess(design: Design, drivers: Mapping[str, float], magnitude: float = 0.3) -> dict[str, float] | None:
    """A start for :func:`solve_fold` on the design's mountain/valley assignment: every
    hinge with a ``sense`` a little folded its way (valley positive, as ``--fold``).

    ``None`` when no hinge has a sense, or a driver folds against its own (the user
    asked for another branch).  Near flat a sheet such as Miura-ori has more freedom
    than it will have folded; the assignment picks the branch its designer drew.
    """
    signs = {h.name: 1.0 if h.sense == "valley" else -1.0 for h in design.hinges if h.sense}
    if not signs or any(name in signs and value * signs[name] < 0 for name, value in drivers.items()):
        return None
    return {name: magnitude * sign for name, sign in signs.items()}


__all__ = ["FoldState", "fold_path", "sense_guess", "solve_fold"]
