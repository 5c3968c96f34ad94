"""Leaving a singular start: the branches of a mechanism through a closed pose where its
closure Jacobian loses rank, found by the second-order analysis of the tangent cone.

At the flat state every crease of an origami vertex lies in one plane, so the closure's
first-order motions (the null space ``N`` of its Jacobian ``J``) are more than any real
motion: a degree-4 vertex has two first-order freedoms and one degree of freedom, a
spherical four-bar with two modes that cross there.  A real motion ``q(t) = q0 + t v +
t^2/2 a + ...`` needs ``J v = 0`` and ``J a + F''(v, v) = 0``: the second-order term must lie
in ``J``'s range.  So the tangents of the branches through ``q0`` are the ``v = N c`` on
the *tangent cone* ``P F''(N c, N c) = 0`` (``P`` projects off ``J``'s range; for one
vertex it is the single out-of-plane rotation ``sum_{i<j} v_i v_j u_i x u_j``).

With drivers, ``v`` is fixed on the driven joints (their direction to the goal) and the
cone cuts the rest: for a vertex of degree ``n`` driven by ``n - 3`` creases one
quadratic with two roots, the two modes; for a sheet of many vertices a small system of
quadrics, solved by Gauss-Newton from the designer's mountain/valley assignment and a
few fixed seeds.  :func:`branches` lists the real branches, :func:`step_off` follows one a
small way (the second-order predictor, then Newton), after which the ordinary
continuation of :mod:`laminate.fold.solve` goes on along it.

Internal to :mod:`laminate.fold`; lengths mm, angles radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from laminate.fold.closure import ClosureGeometry, closure_sparse, damped_solve, gram, newton, second_derivatives

if TYPE_CHECKING:
    from laminate.fold.mechanism import Mechanism

_H = 1e-4  # rad, the finite-difference step of the second derivatives
_RANK = 1e-6  # singular values below this share of the largest are zero
_ROOT = 1e-6  # a quadric within this share of its size vanishes


@dataclass(frozen=True, slots=True, eq=False)
class Cone:
    """The second-order picture of a closed pose ``start``.

    ``movable`` lists the joints the loops move (columns of every array here); ``null``
    (movable x k) is an orthonormal basis of the first-order motions; ``forms`` (l x k x k) the quadrics ``c^T forms[w] c`` that
    vanish on the tangent cone (none: the pose is regular, every first-order motion is
    real to second order); ``size`` scales them.
    """

    start: np.ndarray
    movable: np.ndarray
    null: np.ndarray
    forms: np.ndarray
    size: float

    @property
    def singular(self) -> bool:
        """Whether first-order motions exist that are no motions (a branch point)."""
        return len(self.forms) > 0


@dataclass(frozen=True, slots=True, eq=False)
class Branch:
    """One branch through the start: its tangent ``v`` over the movable joints (the drivers'
    part is their direction, largest 1), the size of the motion of the other joints, and
    how many hinges fold as their sense asks (less those that fold against it)."""

    tangent: np.ndarray
    motion: float
    agrees: int


def _jacobian_times(mech: Mechanism, g: ClosureGeometry, q: np.ndarray, movable: np.ndarray,
                    basis: np.ndarray) -> np.ndarray:
    """``J(q)[:, movable] @ basis`` from the sparse closure Jacobian."""
    jac = closure_sparse(mech, g, q)[1]
    full = np.zeros((len(q), basis.shape[1]))
    full[movable] = basis
    return np.asarray(jac @ full)


def tangent_cone(mech: Mechanism, g: ClosureGeometry, start: np.ndarray, jac, movable: np.ndarray) -> Cone:
    """The :class:`Cone` of the closed pose ``start`` (closure Jacobian ``jac`` there, dense
    or sparse)."""
    jm = jac[:, movable]
    w, v = np.linalg.eigh(gram(jm))
    sv = np.sqrt(np.clip(w, 0.0, None))
    zero = sv <= _RANK * max(float(sv[-1]) if len(sv) else 0.0, 1.0)
    null = v[:, zero]
    k = null.shape[1]
    rows = jm.shape[0]
    if k == 0 or rows == 0:
        return Cone(start, movable, null, np.zeros((0, k, k)), 1.0)
    iu, ju = np.triu_indices(k)
    if g.arc:  # F''(n_i, n_j): the change of J n_i along n_j, by central differences of the analytic J
        pairs = np.empty((rows, len(iu)))
        for j in range(k):
            dq = np.zeros(len(start))
            dq[movable] = _H * null[:, j]
            col = (_jacobian_times(mech, g, start + dq, movable, null[:, :j + 1])
                   - _jacobian_times(mech, g, start - dq, movable, null[:, :j + 1])) / (2.0 * _H)
            pairs[:, (iu <= j) & (ju == j)] = col
    else:  # in closed form
        full = np.zeros((len(start), k))
        full[movable] = null
        pairs = second_derivatives(mech, g, start, full)  # (rows, k(k+1)/2): the distinct F''(n_i, n_j)
    # What no second-order term a can cancel is ``off = P pairs``, P the projection off J's
    # range; its Gram matrix is pairs^T pairs - X^T (J^T J)^+ X with X = J^T pairs (through
    # the eigenvectors found above), made without the rows-long ``off`` itself.
    size = max(float(np.max(np.abs(pairs))), 1e-12)
    vr = v[:, ~zero]
    x = vr.T @ np.asarray(jm.T @ pairs)  # (rank, pairs)
    gram_off = pairs.T @ pairs - x.T @ (x / w[~zero][:, None])
    del pairs, x  # (the largest arrays here: tens of MB for a big sheet)
    # The quadrics' span: the Gram matrix's leading eigenvectors (their count is small).
    lam, vec = np.linalg.eigh(0.5 * (gram_off + gram_off.T))
    sv = np.sqrt(np.clip(lam, 0.0, None))
    # Differences round to ~1e-8 of the size: forms above that are real, none below it.
    keep = sv > max(1e-5 * float(sv[-1]), 1e-6 * size)
    coef = (np.sqrt(lam[keep])[:, None] * vec[:, keep].T)  # (l, pairs): rows of an orthonormal image
    forms = np.zeros((int(keep.sum()), k, k))
    forms[:, iu, ju] = coef
    forms[:, ju, iu] = coef
    return Cone(start, movable, null, forms, size)


def _quadrics(cone: Cone, c: np.ndarray) -> np.ndarray:
    """Every quadric at ``c``: ``c^T forms[w] c``."""
    return cone.forms.reshape(len(cone.forms), -1) @ np.outer(c, c).reshape(-1)


def _gradients(cone: Cone, c: np.ndarray) -> np.ndarray:
    """Their gradients in ``c`` (l x k): ``2 forms[w] c`` (the forms are symmetric)."""
    k = len(c)
    return 2.0 * (cone.forms.reshape(-1, k) @ c).reshape(len(cone.forms), k)


def _real_roots(a: float, b: float, c: float, scale: float) -> list[float] | None:
    """Real roots of ``a t^2 + b t + c``; ``None`` when every ``t`` is one (all vanish)."""
    tiny = _ROOT * scale
    if abs(a) <= tiny:
        if abs(b) <= tiny:
            return None if abs(c) <= tiny else []
        return [-c / b]
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        if disc < -(_ROOT * (b * b + abs(4.0 * a * c)) + tiny * tiny):
            return []
        disc = 0.0
    root = math.sqrt(disc)
    q = -0.5 * (b + math.copysign(root, b))  # the stable pair of roots
    out = [q / a]
    if q != 0.0:
        out.append(c / q)
    elif root > 0.0:
        out.append(-b / a - q / a)
    return out


def _one_free(cone: Cone, cp: np.ndarray, h: np.ndarray, scale: float) -> list[np.ndarray] | None:
    """The points ``cp + t h`` on the cone (one free parameter): roots of quadratics in t."""
    fh = 0.5 * _gradients(cone, h)  # forms[w] h
    coeffs = np.stack([fh @ h, 2.0 * (fh @ cp), _quadrics(cone, cp)], axis=1)
    big = float(np.max(np.abs(coeffs))) if coeffs.size else 0.0
    if big <= _ROOT * scale:
        return None
    _, s, vt = np.linalg.svd(coeffs)
    if len(s) < 2 or s[1] <= 1e-6 * s[0]:  # one quadratic (the others its multiples)
        roots = _real_roots(*vt[0] * s[0], scale)
        if roots is None:
            return None
    elif len(s) < 3 or s[2] <= 1e-6 * s[0]:  # two independent quadratics: one common root at most
        x2, x1, x0 = vt[-1]
        roots = [x1 / x0] if abs(x0) > 1e-12 else []
    else:
        roots = []
    out = []
    for t in roots:
        c = cp + t * h
        if np.max(np.abs(_quadrics(cone, c))) <= 1e3 * _ROOT * scale * max(1.0, float(c @ c)):
            out.append(c)
    return out


def _gauss_newton(cone: Cone, cp: np.ndarray, hs: np.ndarray, t: np.ndarray, scale: float,
                  iterations: int = 40) -> np.ndarray | None:
    """A point ``cp + hs t`` on the cone near ``t`` (Levenberg-Marquardt), or ``None``."""
    lam = 1e-3
    c = cp + hs @ t
    r = _quadrics(cone, c)
    for _ in range(iterations):
        if np.max(np.abs(r)) <= _ROOT * scale * max(1.0, float(c @ c)):
            return c
        jac = _gradients(cone, c) @ hs
        jtj = jac.T @ jac
        step = -np.linalg.solve(jtj + lam * (np.diag(np.diag(jtj)) + 1e-12 * np.eye(len(t))), jac.T @ r)
        t2 = t + step
        c2 = cp + hs @ t2
        r2 = _quadrics(cone, c2)
        if r2 @ r2 < r @ r:
            t, c, r, lam = t2, c2, r2, max(lam * 0.3, 1e-12)
        else:
            lam *= 10.0
            if lam > 1e10:
                break
    return c if np.max(np.abs(r)) <= _ROOT * scale * max(1.0, float(c @ c)) else None


def branches(cone: Cone, drive: np.ndarray, direction: np.ndarray, senses: np.ndarray, most: int | None = None
             ) -> list[Branch] | None:
    """The branches through the cone's start along which the joints ``drive`` (indices
    into ``cone.movable``) move in ``direction`` (largest entry 1), best first: those whose
    hinges fold as ``senses`` (per movable joint: +1 valley, -1 mountain, 0 either) ask,
    then the smallest motion of the other joints.

    ``[]``: no real branch moves the drivers that way (or the drivers cannot move that way
    at first order); ``None``: second order does not decide (every first-order motion of
    the drivers' family is on the cone), the caller falls back on first order.  With
    ``most`` 1, a sheet of many vertices whose senses a branch takes in full (every hinge
    with a sense folding its way) stops the search there: the drawn branch is the first.
    """
    null = cone.null
    nd = null[drive]
    cp = np.linalg.lstsq(nd, direction, rcond=None)[0]
    if np.max(np.abs(nd @ cp - direction)) > 1e-6:
        return []
    _, s, vt = np.linalg.svd(nd)
    r = int(np.sum(s > 1e-9 * max(float(s[0]) if len(s) else 0.0, 1e-300)))
    hs = vt[r:].T  # (k, f): the family's free directions
    scale = cone.size
    if hs.shape[1] == 0:
        points = [cp] if np.max(np.abs(_quadrics(cone, cp))) <= 1e3 * _ROOT * scale * max(1.0, float(cp @ cp)) else []
    elif hs.shape[1] == 1:
        found = _one_free(cone, cp, hs[:, 0], scale)
        if found is None:
            return None
        points = found
    else:
        points = _many_free(cone, cp, hs, _oriented(senses, drive, direction), scale, most == 1)
    sigma = _oriented(senses, drive, direction)
    out = []
    for c in points:
        v = null @ c
        v[drive] = direction  # exactly, not to rounding
        big = float(np.max(np.abs(v)))
        sign = np.where(np.abs(v) > 1e-3 * big, np.sign(v), 0.0)
        motion = float(np.linalg.norm(np.delete(v, drive)))
        out.append((c, v, motion, int(np.sum(sigma * sign))))
    # One branch per tangent: roots that agree to rounding are one.
    unique: list[tuple] = []
    for item in sorted(out, key=lambda x: (-x[3], x[2])):
        if all(np.max(np.abs(item[1] - u[1])) > 1e-4 * max(1.0, float(np.max(np.abs(item[1])))) for u in unique):
            unique.append(item)
    return [Branch(v, motion, agrees) for c, v, motion, agrees in unique]


def _oriented(senses: np.ndarray, drive: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """The senses as the drivers take them: mirrored when the drivers fold against theirs
    (the user asked for the mirror image of the drawn assignment)."""
    own = float(np.sum(senses[drive] * np.sign(direction)))
    return -senses if own < 0.0 else senses


def _many_free(cone: Cone, cp: np.ndarray, hs: np.ndarray, senses: np.ndarray, scale: float,
               drawn_only: bool = False) -> list[np.ndarray]:
    """Points of the drivers' family on the cone from fixed seeds: with senses, the point
    that folds as many hinges as they ask (see :func:`_toward_senses`; alone, with
    ``drawn_only``, when it folds every one of them its way); then the family's least
    motion, and steps along its first free directions each way."""
    f = hs.shape[1]
    out = []
    if np.any(senses):
        c = _toward_senses(cone, cp, hs, senses, scale)
        if c is not None:
            out.append(c)
            v = cone.null @ c
            if drawn_only and np.all(senses[senses != 0] * v[senses != 0] > 1e-3 * np.max(np.abs(v))):
                return out
    seeds = [np.zeros(f)]
    for i in range(min(f, 6)):
        for sgn in (1.0, -1.0):
            t = np.zeros(f)
            t[i] = sgn
            seeds.append(t)
    for t in seeds:
        c = _gauss_newton(cone, cp, hs, t, scale)
        if c is not None:
            out.append(c)
    return out


def _toward_senses(cone: Cone, cp: np.ndarray, hs: np.ndarray, senses: np.ndarray, scale: float,
                   want: float = 0.5) -> np.ndarray | None:
    """The point of the drivers' family on the cone that folds the hinges with a sense
    their way, or ``None``.

    Least squares of the quadrics (weight ``w``) and of a penalty on each hinge with a
    sense folding less than ``want`` (the drivers' rate is 1) its way, from the family's
    point nearest the assignment, ``w`` raised stage by stage from far below the penalty
    to far above it (a homotopy), then the quadrics alone from there.  The penalty is zero
    only on a branch that folds every such hinge its way (the Miura mode of a Miura
    sheet), while a branch that leaves some flat (a straight line of the sheet folding
    alone) pays for each; starting where the penalty rules keeps the search off such
    branches, which a search on the quadrics alone falls onto.
    """
    null = cone.null
    mask = senses != 0
    sig = senses[mask]
    m = null[mask] @ hs
    t = np.linalg.lstsq(m, sig - null[mask] @ cp, rcond=None)[0]

    def residual(t: np.ndarray, weight: float) -> tuple[np.ndarray, np.ndarray]:
        c = cp + hs @ t
        short = want - sig * (null[mask] @ c)
        on = short > 0.0
        r = np.concatenate([weight / scale * _quadrics(cone, c), np.where(on, short, 0.0)])
        jq = weight / scale * _gradients(cone, c) @ hs
        jp = np.where(on[:, None], -sig[:, None] * m, 0.0)
        return r, np.vstack([jq, jp])

    for weight in (1e-2, 1e-1, 1.0, 1e1, 1e2, 1e3):
        r, jac = residual(t, weight)
        lam = 1e-3
        for _ in range(30):
            jtj = jac.T @ jac
            step = -np.linalg.solve(jtj + lam * (np.diag(np.diag(jtj)) + 1e-12 * np.eye(len(t))), jac.T @ r)
            r2, jac2 = residual(t + step, weight)
            if r2 @ r2 < r @ r:
                small = float(r @ r - r2 @ r2) <= 1e-12 * max(float(r @ r), 1e-300)
                t, r, jac, lam = t + step, r2, jac2, max(lam * 0.3, 1e-12)
                if small:
                    break
            else:
                lam *= 10.0
                if lam > 1e10:
                    break
    return _gauss_newton(cone, cp, hs, t, scale)


def second_along(mech: Mechanism, g: ClosureGeometry, q: np.ndarray, movable: np.ndarray, v: np.ndarray
                 ) -> np.ndarray:
    """``F''(v, v)`` (closure rows) at ``q`` along ``v`` (movable joints): in closed form
    (pin), else by central differences of the analytic Jacobian."""
    full = np.zeros(len(q))
    full[movable] = v
    if not g.arc:
        return second_derivatives(mech, g, q, full[:, None])[:, 0]
    jp = closure_sparse(mech, g, q + _H * full)[1] @ full
    jm = closure_sparse(mech, g, q - _H * full)[1] @ full
    return np.asarray(jp - jm) / (2.0 * _H)


def cone_point(cone: Cone, seed: np.ndarray, iterations: int = 60) -> np.ndarray | None:
    """A unit ``c`` on the cone near ``seed`` (coordinates in ``cone.null``), or ``None``."""
    c = seed / np.linalg.norm(seed)
    k = len(c)

    def residual(c: np.ndarray) -> np.ndarray:
        return np.append(_quadrics(cone, c) / cone.size, c @ c - 1.0)

    r, lam = residual(c), 1e-3
    for _ in range(iterations):
        if np.max(np.abs(r)) <= _ROOT:
            return c / np.linalg.norm(c)
        jac = np.vstack([_gradients(cone, c) / cone.size, 2.0 * c])
        jtj = jac.T @ jac
        c2 = c - np.linalg.solve(jtj + lam * (np.diag(np.diag(jtj)) + 1e-12 * np.eye(k)), jac.T @ r)
        r2 = residual(c2)
        if r2 @ r2 < r @ r:
            c, r, lam = c2, r2, max(lam * 0.3, 1e-12)
        else:
            lam *= 10.0
            if lam > 1e10:
                return None
    return None


def branch_freedom(cone: Cone, c: np.ndarray) -> int:
    """The degrees of freedom of the loops along the cone's component through ``c``: the
    first-order motions less the quadrics independent there (a smooth point of the cone)."""
    if not cone.singular:
        return cone.null.shape[1]
    grad = _gradients(cone, c)
    sv = np.linalg.svd(grad, compute_uv=False)
    return cone.null.shape[1] - int(np.sum(sv > 1e-6 * max(float(sv[0]), 1e-300)))


def step_off(mech: Mechanism, g: ClosureGeometry, cone: Cone, branch: Branch, drive: np.ndarray,
             size: float, others: list[Branch]) -> tuple[np.ndarray, np.ndarray] | None:
    """The closed pose a drivers' step of ``size`` (rad, the largest driver) along
    ``branch`` from the cone's start, and its closure Jacobian; ``None`` when Newton does
    not stay on the branch even for small steps."""
    movable = cone.movable
    free = np.setdiff1d(np.arange(len(movable)), drive)
    jf = closure_sparse(mech, g, cone.start)[1][:, movable[free]]
    jtj = gram(jf)
    a = np.zeros(len(movable))
    # J a = -F''(v, v) with the drivers on a straight line: least squares (a ridge far below
    # the Jacobian's nonzero singular values keeps the rank-deficient normal equations solvable).
    second = second_along(mech, g, cone.start, movable, branch.tangent)
    a[free] = -damped_solve(jtj, np.asarray(jf.T @ second), 0.0, 1e-10 * (np.trace(jtj) / len(free) + 1.0))
    apart = min((float(np.max(np.abs(branch.tangent - o.tangent))) for o in others if o is not branch),
                default=float(np.max(np.abs(branch.tangent))))
    t = size
    for _ in range(12):
        q = cone.start.copy()
        q[movable] += t * branch.tangent + 0.5 * t * t * a
        guess = q.copy()
        new, err, _, jac = newton(mech, g, q, movable[free], 40)
        drift = float(np.max(np.abs(new[movable] - guess[movable])))
        if err <= 1e-7 and drift <= 0.25 * t * apart:
            return new, jac
        t *= 0.5
    return None


__all__ = ["Branch", "Cone", "branch_freedom", "branches", "cone_point", "second_along", "step_off", "tangent_cone"]
