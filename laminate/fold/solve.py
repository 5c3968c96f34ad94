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
    CLOSURE_TOL, SOLVE_TOL, ClosureGeometry, closure, closure_geometry, damped_solve, gram, newton, rank,
)
from laminate.fold.graph import fold_mechanism
from laminate.fold.mechanism import Mechanism
from laminate.fold.start import Start, fmt_deg as _fmt_deg, leave_start, names as _names
from laminate.fold.tree import MODELS, Model
from laminate.manufacture.values import Build

_MAX_STEP = 0.5  # rad, the largest driver step of the continuation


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
    loops:
        The joints that close loops.
    branch, branches:
        Which of the branches leaving a singular start (the flat state of an origami
        vertex) the pose lies on, 1 first (:func:`solve_fold`'s order), and how many there
        are for these drivers; both 0 when the start is regular.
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
    branch: int = 0
    branches: int = 0


# --------------------------------------------------------------------------- solving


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


def solve_fold(
    build: Build | Design | Mechanism,
    drivers: Mapping[str, float],
    model: Model = "arc",
    root: str | None = None,
    guess: Mapping[str, float] | None = None,
    max_step: float = _MAX_STEP,
    check_range: bool = True,
    mode: int | None = None,
) -> FoldState:
    """Pose every body of ``build`` for the driver angles ``drivers`` (joint name -> rad).

    Joints on no loop that are not driven stay at 0 (flat, or a mount's zero).  The
    loops' other joints are solved, continuing in steps of at most ``max_step`` from the
    flat state (or, for a mounted design, the first assembled pose near ``guess`` or
    flat), so the result is on the branch continuous from there.  Where several branches
    leave the start (the flat state of an origami vertex, a branch point), the one taken
    folds the hinges as their ``sense`` (or the signs of ``guess``) ask, else with the
    least motion of the undriven joints; ``mode`` (1, 2, ...) takes the branches in that
    order (see :mod:`laminate.fold.branch`).  ``build`` may be a :class:`Mechanism` from
    :func:`fold_mechanism` to skip analysing it again.  With ``check_range`` False a
    solved hinge may end past its range (the caller reports it); driven angles are
    always checked.

    Raises
    ------
    DesignError
        One line: an unknown joint, an angle past a hinge's range (driven or solved),
        a driver set that under- or over-constrains the loops, a direction no branch
        from the start takes, a fold the branch does not reach (naming the hinge and the
        angle it reached), or a pose that cannot close (residual above
        :data:`CLOSURE_TOL` mm).
    """
    return _solve_path(build, drivers, model, root, guess, max_step, check_range, [1.0], mode)[-1]


def fold_path(build: Build | Design | Mechanism, drivers: Mapping[str, float], model: Model = "arc",
              root: str | None = None, frames: int = 24, guess: Mapping[str, float] | None = None,
              max_step: float = _MAX_STEP, mode: int | None = None) -> tuple[FoldState, ...]:
    """``frames`` poses from the start (drivers at 0: flat, or a mounted design's zero
    pose) to ``drivers``, evenly spaced in the driver angles, solved in one continuation
    so that every frame lies on one branch; the last is :func:`solve_fold`'s pose."""
    if frames < 2:
        raise DesignError(f"a fold path needs at least 2 frames, got {frames}")
    return _solve_path(build, drivers, model, root, guess, max_step, True,
                       [i / (frames - 1) for i in range(frames)], mode)


def _solve_path(build: Build | Design | Mechanism, drivers: Mapping[str, float], model: str,
                root: str | None, guess: Mapping[str, float] | None, max_step: float, check_range: bool,
                fractions: list[float], mode: int | None = None) -> list[FoldState]:
    """The poses at ``fractions`` (0 to 1) of the way from the start to the drivers."""
    if model not in MODELS:
        raise DesignError(f"unknown hinge model '{model}' (models: {', '.join(MODELS)})")
    if mode is not None and not (isinstance(mode, int) and 1 <= mode <= 64):
        raise DesignError(f"--mode {mode}: give the number of a branch from the start, 1 or more")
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
    first = min((f for f in fractions if f > 0.0), default=1.0)
    begun = leave_start(mech, g, goal, fixed, list(target), guess, mode, first)
    q, jac = begun.q, begun.jac
    for f in fractions:
        if f == 0.0:  # the start itself: flat, or the assembled pose, before any step off it
            out.append(_state(mech, g, begun.start, n - rank(begun.start_jac), drivers, model, check_range, begun))
            continue
        aim = goal * f  # the drivers' share of the way from 0
        q, _, jac = _continue(mech, g, q, jac, aim, fixed, max_step)
        # The degrees of freedom are the branch's, counted where the fold left the start.
        out.append(_state(mech, g, q, begun.dof, drivers, model, check_range, begun))
    return out


def _state(mech: Mechanism, g: ClosureGeometry, q: np.ndarray, dof: int, drivers: Mapping[str, float],
           model: str, check_range: bool, begun: Start | None = None) -> FoldState:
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
        branch=begun.branch if begun is not None else 0, branches=begun.branches if begun is not None else 0,
    )


def _continue(mech: Mechanism, g: ClosureGeometry, q: np.ndarray, jac, goal: np.ndarray,
              fixed: np.ndarray, max_step: float) -> tuple[np.ndarray, float, object]:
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
    history = [q]  # the last poses accepted, for a fold that stops short
    while done < 1.0:
        s = min(1.0, done + step)
        # Predictor: the tangent of the solution curve, -J_free^+ J_driven d(drivers).
        dd = (s - done) * (goal[fixed] - start)
        trial = q.copy()
        trial[fixed] = start + s * (goal[fixed] - start)
        if len(free) and jac.shape[0]:
            jf = jac[:, free]
            jtj = gram(jf)
            rhs = np.asarray(jf.T @ np.asarray(jac[:, drive] @ dd).reshape(-1))
            trial[free] -= damped_solve(jtj, rhs, 0.0, 1e-9 * (np.trace(jtj) / len(free) + 1.0))
        # A branch on which the other joints turn many times faster than the drivers (a
        # vertex's second mode near flat) must not step by more than max_step there either:
        # Newton would land a turn (2 pi) away, or on another branch.
        ahead = float(np.max(np.abs(trial[free] - q[free]))) if len(free) else 0.0
        if ahead > max_step and (s - done) * span > 1e-5:
            step = 0.5 * (s - done) * max(max_step / ahead, 0.05)
            continue
        last = s >= 1.0
        aim = SOLVE_TOL if last else 1e-4  # on the way, near the curve is enough
        new, err, its, jac_new = newton(mech, g, trial, free, 12, aim)
        jump = float(np.max(np.abs(new[free] - trial[free]))) if len(free) else 0.0
        if err <= aim * 10 and jump <= max(0.5 * max_step, 1e-6):
            q, done, jac = new, s, jac_new
            history = (history + [q])[-4:]
            if its <= 3:
                step = min(step * 2.0, largest)
        else:
            step *= 0.5
            if step * span < 1e-5:
                break
    if done >= 1.0 and err > 10 * SOLVE_TOL:
        q, err, _, jac = newton(mech, g, q, free, 20)
    loops = _names([mech.joints[k].name for k in mech.loops])
    if done < 1.0:
        # Stopped short at a pose the steps closed to within 1e-3 mm: the branch turns back or
        # locks here.  Closed there to the full tolerance (so the figures printed are those of a
        # closed pose), name the driver furthest from its goal and where it got to.
        # Near the limit Newton converges slowly (the free joints' Jacobian is singular there):
        # the last poses accepted are tried from the nearest back.
        closed = math.inf
        for earlier in reversed(history):
            polished, _, _, _ = newton(mech, g, earlier, free, 30)
            res = closure(mech, g, polished, jacobian=False)[0]
            closed = float(np.max(np.linalg.norm(res.reshape(-1, 3), axis=1))) if res.size else 0.0
            if closed <= 10 * SOLVE_TOL:
                q = polished
                break
        left = [k for k in drive if k not in mech.bridges]
        k = max(left, key=lambda i: abs(goal[i] - q[i]))
        others = _names([f"{mech.joints[i].name}={_fmt_deg(q[i])}" for i in left if i != k])
        raise DesignError(
            f"--fold {mech.joints[k].name}={_fmt_deg(goal[k])}: not reachable on this branch; the loops closed by "
            f"{loops} fold {mech.joints[k].name} only to {math.degrees(q[k]):.4f} deg"
            + (f" (with {others} deg)" if others != "none" else "")
            + f", closed there to {closed:.2g} mm, where the branch turns back or locks (a fold limit)")
    if err > CLOSURE_TOL:
        at = _names([f"{mech.joints[k].name}={_fmt_deg(q[k])}" for k in drive if k not in mech.bridges])
        raise DesignError(f"the loops closed by {loops} cannot close at this fold (residual {err:.4g} mm "
                          f"> {CLOSURE_TOL:g} mm, at {at} deg)")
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
