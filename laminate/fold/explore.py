"""Exploring a mechanism: a set of drivers that determines it, and the solved path along
each driver with the others held, for a page that folds live (``laminate view``).

:func:`default_drivers` picks as many joints as the mechanism has degrees of freedom
whose angles set every other joint (mounts first: a servo is what drives a mounted
design); :func:`sweep` continues a pose along one driver, value after value, on the
branch the pose lies on, and stops where the branch does not reach (a fold limit, a
hinge's range).  Lengths mm, angles radians.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from laminate.errors import DesignError
from laminate.fold.branch import branches, cone_point, step_off
from laminate.fold.closure import closure_geometry, closure_sparse
from laminate.fold.mechanism import Mechanism
from laminate.fold.solve import FoldState, _check_drivers, _continue, _MAX_STEP, _state, solve_fold
from laminate.fold.start import leave_start, movable_joints, senses_of, start_cone


def pivoted_qr_diagonal(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``|diag(R)|`` and the column order of a QR factorisation of ``a`` with column
    pivoting: scipy's where installed, else the same greedy order by Gram-Schmidt (scipy
    is no base dependency; the matrices here are a mechanism's joints wide)."""
    try:
        from scipy.linalg import qr
    except ImportError:
        rest = np.array(a, dtype=float)
        piv = np.arange(rest.shape[1])
        diag = []
        for i in range(min(rest.shape)):
            norms = np.einsum("ij,ij->j", rest[:, i:], rest[:, i:])
            j = i + int(np.argmax(norms))
            rest[:, [i, j]], piv[[i, j]] = rest[:, [j, i]], piv[[j, i]]
            d = float(np.sqrt(norms[j - i]))
            diag.append(d)
            if d == 0.0:
                break
            u = rest[:, i] / d
            rest[:, i + 1:] -= np.outer(u, u @ rest[:, i + 1:])
        return np.asarray(diag), piv
    _, r, piv = qr(a, mode="economic", pivoting=True)
    return (np.abs(np.diag(r)) if r.size else np.zeros(0)), piv


def default_drivers(mech: Mechanism) -> tuple[str, ...]:
    """Joints whose angles determine the mechanism near its start: every joint of a tree
    (and every joint on no loop), and for the loops as many as they have degrees of
    freedom, chosen where the loops leave the start (off a flat vertex's singularity,
    on the branch its senses draw), hinges kept free before mounts."""
    n = len(mech.joints)
    if not mech.loops:
        return tuple(j.name for j in mech.joints)
    g = closure_geometry(mech, "pin")
    qa, ja, cone = start_cone(mech, g, None)
    jac = ja
    if cone.singular:
        senses = senses_of(mech, None)[cone.movable]
        seed = cone.null.T @ (senses if np.any(senses) else np.ones(len(cone.movable)))
        c = cone_point(cone, seed if np.any(seed) else cone.null[0]) if cone.null.shape[1] else None
        if c is not None:
            v = cone.null @ c
            v = v / np.max(np.abs(v))
            found = branches(cone, np.array([int(np.argmax(np.abs(v)))]), np.array([np.sign(v[np.argmax(np.abs(v))])]),
                             np.sign(v))
            if found:
                stepped = step_off(mech, g, cone, found[0], np.array([int(np.argmax(np.abs(v)))]), 0.05, found)
                if stepped is not None:
                    jac = stepped[1]
    movable = movable_joints(mech)
    dense = np.asarray(jac[:, movable].toarray() if hasattr(jac, "toarray") else jac[:, movable])
    # Pivoted QR takes the columns that add most first: scaled down, the mounts come last,
    # so they are the ones left over to drive the rest (a mounted design's servos).
    scale = np.array([1e-3 if mech.joints[k].kind == "mount" else 1.0 for k in movable])
    diag, piv = pivoted_qr_diagonal(dense * scale)
    rank = int(np.sum(diag > 1e-9 * max(float(diag[0]) if len(diag) else 0.0, 1e-300)))
    drive = sorted(int(movable[i]) for i in piv[rank:])
    drive += sorted(mech.bridges)
    return tuple(mech.joints[k].name for k in sorted(drive, key=lambda k: (mech.joints[k].kind != "mount", k)))[:n]


def sweep(mech: Mechanism, pose: Mapping[str, float], along: str, values: Sequence[float], model: str = "pin",
          mode: int | None = None) -> list[FoldState]:
    """The poses as driver ``along`` takes ``values`` (rad, in order, moving away from its
    angle in ``pose``) with the other drivers of ``pose`` held, on the branch ``pose`` lies
    on; the list stops at the first value the branch does not reach."""
    out: list[FoldState] = []
    if not values:
        return out
    first = {**pose, along: values[0]}
    target = _check_drivers(mech, first)
    n = len(mech.joints)
    fixed = np.zeros(n, dtype=bool)
    fixed[list(target)] = True
    fixed[list(mech.bridges)] = True
    g = closure_geometry(mech, model)
    goal = np.zeros(n)
    for k, v in target.items():
        goal[k] = v
    k_along = mech.index(along)
    try:
        if not mech.loops:
            for v in values:
                goal[k_along] = v
                out.append(_state(mech, g, goal.copy(), n, first, model, True))
            return out
        qa = start_cone(mech, g, None)[0]
        loop_given = [k for k in target if k not in mech.bridges and k != k_along]
        at_start = all(abs(goal[k] - qa[k]) < 1e-12 for k in loop_given)
        if at_start:  # leave the start along this driver alone, as a fold of it would
            begun = leave_start(mech, g, goal, fixed, list(target), None, mode, 1.0)
            q, jac, dof = begun.q, begun.jac, begun.dof
        else:  # the pose first, then along the driver from it
            held = {**pose}
            state = solve_fold(mech, held, model, mode=mode)  # type: ignore[arg-type]
            q = np.array([state.angles.get(j.name, state.mounts.get(j.name, 0.0)) for j in mech.joints])
            jac = closure_sparse(mech, g, q)[1]
            dof = state.dof
        for v in values:
            goal[k_along] = v
            q, _, jac = _continue(mech, g, q, jac, goal, fixed, _MAX_STEP)
            out.append(_state(mech, g, q, dof, {**pose, along: v}, model, True))
    except DesignError:
        pass  # the branch ends here (a fold limit, a hinge's range): the path so far
    return out


__all__ = ["pivoted_qr_diagonal", "default_drivers", "sweep"]
