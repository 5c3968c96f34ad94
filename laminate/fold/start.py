"""Where a fold starts: the closed pose a continuation leaves from, and the first step off it.

A design of hinges alone starts flat (every body where it is drawn, which closes every
loop); a design held by mounts starts from the closed pose nearest its mounts at 0.  The
flat state of an origami vertex is singular (every crease in one plane), so the first
step goes along a branch chosen by :mod:`laminate.fold.branch`'s second-order analysis;
a regular start is left along its tangent by the continuation itself.  The driver set is
checked where the step lands (off any singularity), so an under- or over-constrained
fold is named before any solving beyond it.

Internal to :mod:`laminate.fold.solve`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from laminate.errors import DesignError
from laminate.fold.branch import Branch, Cone, branches, step_off, tangent_cone
from laminate.fold.closure import CLOSURE_TOL, SOLVE_TOL, ClosureGeometry, closure, closure_sparse, newton, rank, spectrum
from laminate.fold.mechanism import Mechanism

_NUDGE = 0.02  # rad, how far off a singular start the first step goes (the largest driver)


@dataclass(frozen=True, slots=True, eq=False)
class Start:
    """The closed pose a fold starts from (``start``, with its closure Jacobian) and the
    pose the continuation goes on from (``q``: the start, or a step off it along branch
    ``branch`` of ``branches``, 1 first; 0 of 0 at a regular start), with the degrees of
    freedom there.  Jacobians are ``scipy.sparse`` matrices.)"""

    start: np.ndarray
    start_jac: object
    q: np.ndarray
    jac: object
    dof: int
    branch: int = 0
    branches: int = 0


def names(items: list[str], most: int = 8) -> str:
    """``a, b, c`` or ``a, b, ... and 12 more``: one line stays readable for big sheets."""
    if len(items) <= most:
        return ", ".join(items) or "none"
    return f"{', '.join(items[:most])} and {len(items) - most} more"


def fmt_deg(x: float) -> str:
    """Radians as degrees, as the command line takes them."""
    return f"{math.degrees(x):g}"


def movable_joints(mech: Mechanism) -> np.ndarray:
    """The joints the loops move (every joint on a cycle of the joint graph)."""
    return np.asarray([k for k in range(len(mech.joints)) if k not in mech.bridges], dtype=int)


def check_constraint(mech: Mechanism, jac: np.ndarray, fixed: np.ndarray, given: list[int], arc: bool = False
                     ) -> int:
    """Refuse driver sets that leave loop joints free or fight the loops, judged by the
    closure Jacobian ``jac`` at a closed pose off any singularity; the degrees of freedom
    there."""
    free = np.flatnonzero(~fixed)
    rank_all, rank_free = rank(jac), rank(jac[:, free])
    dof = len(mech.joints) - rank_all  # on the branch the fold starts along
    driven = [mech.joints[k].name for k in given]
    if rank_free < len(free):
        null = spectrum(jac[:, free])[1]
        loose = [mech.joints[free[i]].name for i in np.flatnonzero(np.max(np.abs(null), axis=1) > 1e-6)]
        loop_given = [k for k in given if k not in mech.bridges]
        if len(loop_given) >= dof - sum(1 for k in mech.bridges):
            raise DesignError(
                f"--fold: drivers {names(driven)} do not determine hinges {names(loose)} at the "
                f"start pose (a singular choice there, {dof} degrees of freedom); drive other joints")
        raise DesignError(
            f"--fold under-constrains the mechanism ({dof} degrees of freedom, "
            f"{len(given)} driven: {names(driven)}): hinges {names(loose)} are free; "
            f"fold {len(free) - rank_free} more of them")
    if rank_free < rank_all:
        loop_drivers = [n for k, n in zip(given, driven) if k not in mech.bridges]
        raise DesignError(
            f"--fold over-constrains the mechanism ({dof} degrees of freedom): drivers "
            f"{names(loop_drivers)} cannot all be set; drop {rank_all - rank_free} of them"
            + ("; arc hinges rise off their lines as they bend, which locks most loops: try --hinge-model pin"
               if arc else ""))
    return dof


def senses_of(mech: Mechanism, guess: Mapping[str, float] | None) -> np.ndarray:
    """Per joint +1 (valley), -1 (mountain) or 0: the signs of ``guess`` where given (for a
    design that starts flat), else the hinges' drawn senses."""
    if guess and mech.ground is not None:
        out = np.zeros(len(mech.joints))
        for name, v in guess.items():
            out[mech.index(name)] = float(np.sign(v))
        return out
    return np.asarray(mech.senses, dtype=float) if mech.senses else np.zeros(len(mech.joints))


def assemble(mech: Mechanism, g: ClosureGeometry, guess: Mapping[str, float] | None) -> np.ndarray:
    """The start: flat for a design of hinges (the flat pattern closes every loop); for a
    mounted design the closed pose nearest ``guess`` (or the mounts at 0) that
    least-squares steps find."""
    n = len(mech.joints)
    if mech.ground is not None:
        q = np.zeros(n)
        res = closure(mech, g, q, jacobian=False)[0]
        if not res.size or float(np.max(np.abs(res))) <= SOLVE_TOL:
            return q
    q0 = np.zeros(n)
    for name, v in (guess or {}).items():
        q0[mech.index(name)] = v
    movable = movable_joints(mech)
    # Mounts at their zero first (the pose a mounted design's drivers start from), else anywhere.
    hinges = np.asarray([k for k in movable if mech.joints[k].kind == "hinge"], dtype=int)
    q, err = q0, math.inf
    if len(hinges) < len(movable) and len(hinges):
        q, err, _, _ = newton(mech, g, q0, hinges, 60)
    if err > SOLVE_TOL * 10:
        q, err, _, _ = newton(mech, g, q0, movable, 60)
    if err > CLOSURE_TOL:
        loops = names([mech.joints[k].name for k in mech.loops])
        raise DesignError(f"the loops closed by {loops} cannot be assembled under the "
                          f"{'arc' if g.arc else 'pin'} model (residual {err:.4g} mm); try --hinge-model pin")
    return q


def _cached(mech: Mechanism, key: tuple, make):
    if key not in mech._starts:
        mech._starts[key] = make()
    return mech._starts[key]


def start_cone(mech: Mechanism, g: ClosureGeometry, guess: Mapping[str, float] | None
               ) -> tuple[np.ndarray, np.ndarray, Cone]:
    """The start pose, its closure Jacobian and its :class:`~laminate.fold.branch.Cone`
    (made once per mechanism, model and guess)."""
    # A design of hinges starts flat whatever the guess (which then only picks a branch).
    key = (g.arc, () if mech.ground is not None else tuple(sorted((guess or {}).items())))

    def make() -> tuple[np.ndarray, object, Cone]:
        qa = assemble(mech, g, guess)
        ja = closure_sparse(mech, g, qa)[1]
        return qa, ja, tangent_cone(mech, g, qa, ja, movable_joints(mech))

    return _cached(mech, ("start", *key), make)


def _first_order(mech: Mechanism, g: ClosureGeometry, q: np.ndarray, jac: np.ndarray, fixed: np.ndarray,
                 goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A step off ``q`` along the first-order motion that best moves the drivers to
    ``goal``: where second order does not decide, or to judge a driver set that no branch
    takes (the step lands off the singularity, where the Jacobian tells)."""
    movable = movable_joints(mech)
    null = spectrum(jac[:, movable])[1]
    drive = [i for i, k in enumerate(movable) if fixed[k]]
    want = (goal - q)[movable][drive]
    if len(drive) and np.linalg.norm(want) > 0:
        c = np.linalg.lstsq(null[drive], want / np.linalg.norm(want), rcond=None)[0]
    else:
        c = np.ones(null.shape[1])
    v = np.zeros(len(q))
    v[movable] = null @ c
    if np.linalg.norm(v) == 0:
        return q, jac
    new, _, _, new_jac = newton(mech, g, q + _NUDGE * v / np.linalg.norm(v), movable, 60)
    return new, new_jac


def leave_start(mech: Mechanism, g: ClosureGeometry, goal: np.ndarray, fixed: np.ndarray, given: list[int],
                guess: Mapping[str, float] | None, mode: int | None, first: float) -> Start:
    """The :class:`Start` of a fold to the driver angles ``goal``, the driver set checked.

    ``first`` is the share of the way to ``goal`` of the first pose wanted (a path's
    second frame): a step off a singular start goes no further than it.
    """
    qa, ja, cone = start_cone(mech, g, guess)
    gkey = tuple(sorted((guess or {}).items()))
    loop_given = [k for k in given if k not in mech.bridges]
    want = (goal - qa)[loop_given]
    span = float(np.max(np.abs(want))) if len(want) else 0.0
    if not cone.singular:
        check = ("checked", g.arc, gkey, tuple(np.flatnonzero(fixed)))
        if check not in mech._starts:  # a verdict at a regular pose holds for every call
            mech._starts[check] = check_constraint(mech, ja, fixed, given, g.arc)
        return Start(qa, ja, qa, ja, mech._starts[check])
    if span == 0.0:  # the drivers ask for the start itself (or there are none on the loops)
        q, jac = _first_order(mech, g, qa, ja, fixed, goal)
        return Start(qa, ja, qa, ja, check_constraint(mech, jac, fixed, given, g.arc))
    movable = list(movable_joints(mech))
    drive = np.asarray([movable.index(k) for k in loop_given], dtype=int)
    direction = want / span
    senses = senses_of(mech, guess)[np.asarray(movable)]
    most = 1 if (mode or 1) == 1 else None  # the first branch only: a sheet's drawn one ends the search
    key = ("branches", g.arc, gkey, tuple(loop_given), tuple(np.round(direction, 12)), tuple(senses), most)
    found: list[Branch] | None = _cached(mech, key, lambda: branches(cone, drive, direction, senses, most))
    if found is None:  # second order does not decide: the first-order motion nearest the drivers
        q, jac = _first_order(mech, g, qa, ja, fixed, goal)
        return Start(qa, ja, q, jac, check_constraint(mech, jac, fixed, given, g.arc))
    if not found:
        q, jac = _first_order(mech, g, qa, ja, fixed, goal)
        check_constraint(mech, jac, fixed, given, g.arc)  # a driver set the loops cannot take says so
        raise DesignError(_no_branch(mech, goal, loop_given, qa))
    pick = (mode or 1) - 1
    if pick >= len(found):
        where = "the flat state" if not np.any(qa) else "the start pose"
        count = "1 branch leaves" if len(found) == 1 else f"{len(found)} branches leave"
        raise DesignError(f"--mode {mode}: {count} {where} with these drivers ({_listing(mech, found, movable, drive)}); "
                          f"give --mode 1" + (f" to {len(found)}" if len(found) > 1 else ""))
    size = min(_NUDGE, first * span)
    stepped = _cached(mech, ("stepped", *key[1:], pick, size),
                      lambda: step_off(mech, g, cone, found[pick], drive, size, found))
    if stepped is None:
        raise DesignError(f"the loops closed by {names([mech.joints[k].name for k in mech.loops])} cannot "
                          f"leave the start along branch {pick + 1} ({_listing(mech, found[pick:pick + 1], movable, drive)})")
    q, jac = stepped
    check = ("checked", *key[1:], pick)
    if check not in mech._starts:  # the branch's degrees of freedom, the same all along it
        mech._starts[check] = check_constraint(mech, jac, fixed, given, g.arc)
    return Start(qa, ja, q, jac, mech._starts[check], pick + 1, len(found))


def _listing(mech: Mechanism, found: list[Branch], movable: list[int], drive: np.ndarray) -> str:
    """Each branch as the undriven hinge that moves most on it, with its rate (deg per deg of
    the driver that moves most)."""
    out = []
    for k, b in enumerate(found, 1):
        rates = b.tangent.copy()
        rates[drive] = 0.0
        i = int(np.argmax(np.abs(rates)))
        out.append(f"{k}: {mech.joints[movable[i]].name} {rates[i]:+.3g} deg/deg")
    return "; ".join(out)


def _no_branch(mech: Mechanism, goal: np.ndarray, loop_given: list[int], qa: np.ndarray) -> str:
    asked = ", ".join(f"{mech.joints[k].name}={fmt_deg(goal[k])}" for k in loop_given)
    where = "the flat state" if not np.any(qa) else "the start pose"
    return (f"--fold {asked}: no branch of the loops closed by {names([mech.joints[k].name for k in mech.loops])} "
            f"leaves {where} with the drivers in this ratio (the closure has no real second-order solution "
            f"for it); change the drivers' ratio or a sign")


__all__ = ["Start", "assemble", "check_constraint", "fmt_deg", "leave_start", "movable_joints", "names",
           "senses_of", "start_cone"]
