"""Loop-closure kinematics of a fold mechanism: joint motions, body poses, the closure
residual of every loop joint, its analytic Jacobian (dense, or sparse: a loop moves with
the joints on its two paths only) and second derivatives, and damped Gauss-Newton on it.

Internal to :mod:`laminate.fold.solve`; :mod:`laminate.fold.graph` builds the
:class:`~laminate.fold.mechanism.Mechanism` these functions read and drives them.
Lengths mm, angles radians.  A joint's motion turns its child about the joint's axis
(for the arc model, a line that rises with the fold, see
:func:`laminate.fold.tree.axis_height`); the velocity of a world point ``x`` under a unit
rate of joint ``j`` is ``omega_j x (x - centre_j) + extra_j`` (the twist), from which the
Jacobian of each closure point follows by the joints on the paths from the ground to the
loop joint's two bodies.

>>> import numpy as np
>>> lift, slope = arc_lift(np.array([2.0]), np.array([1e-3]))
>>> round(float(slope[0]), 6)   # d/dphi of axis_height(2, phi) near 0 is 2 / 12
0.166667
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from laminate.fold.mechanism import Mechanism

#: A closed pose must meet within this (mm); the solver aims far below it.
CLOSURE_TOL = 1e-3
SOLVE_TOL = 1e-8  # mm, Newton's target


def arc_lift(gap: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The arc model's axis height over the mid-plane and its derivative in phi (mm, mm/rad)."""
    small = np.abs(phi) < 1e-2
    p = np.where(small, 1.0, phi)
    h = np.where(small, phi / 12.0 + phi**3 / 720.0 + phi**5 / 30240.0, 1.0 / p - 0.5 / np.tan(0.5 * p))
    dh = np.where(small, 1.0 / 12.0 + phi**2 / 240.0 + phi**4 / 6048.0,
                  -1.0 / p**2 + 0.25 / np.sin(0.5 * p) ** 2)
    return gap * h, gap * dh


class ClosureGeometry:
    """Per-joint arrays of a mechanism (axis origin, direction, gap) for fast evaluation."""

    def __init__(self, mech: Mechanism, model: str) -> None:
        self.origin = np.array([j.axis.origin for j in mech.joints], dtype=float).reshape(-1, 3)
        self.direction = np.array([j.axis.direction for j in mech.joints], dtype=float).reshape(-1, 3)
        arc = model == "arc"
        self.gap = np.array([j.axis.gap if (arc and j.kind == "hinge") else 0.0 for j in mech.joints])
        self.body = {n: i for i, n in enumerate(mech.bodies)}
        self.world = len(mech.bodies)
        self.parent = [self.world if j.parent is None else self.body[j.parent] for j in mech.joints]
        self.child = [self.body[j.child] for j in mech.joints]
        self.zero = [j.zero for j in mech.joints]
        self.mounts = [i for i, j in enumerate(mech.joints) if j.kind == "mount"]
        self.mount_zero = np.array([mech.joints[i].zero for i in self.mounts]).reshape(-1, 4, 4)
        self.arc = bool(self.gap.any())
        u = self.direction
        k = np.zeros((len(u), 3, 3))
        k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -u[:, 2], u[:, 1], -u[:, 0]
        k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = u[:, 2], -u[:, 1], u[:, 0]
        self.k, self.k2 = k, k @ k  # Rodrigues: R = I + sin q K + (1 - cos q) K^2
        self.eye3 = np.eye(3)
        self.identities = np.tile(np.eye(4), (len(mech.bodies) + 1, 1, 1))  # body poses start here
        loops = list(mech.loops)
        self.loops = np.asarray(loops, dtype=int)
        self.loop_parent = np.asarray([self.parent[k] for k in loops], dtype=int)
        self.loop_child = np.asarray([self.child[k] for k in loops], dtype=int)
        self.parent_idx = np.asarray(self.parent, dtype=int)
        self.tree = [(self.child[k], self.parent[k], k) for k in mech.tree]
        for n, (wp, wc, before) in enumerate(mech.welds):  # k = -1: the child takes the parent's pose
            self.tree.insert(before + n, (self.body[wc], self.body[wp], -1))
        self.anchors_t = np.ascontiguousarray(np.swapaxes(mech._anchors, 1, 2))
        paths = mech._paths
        self.on_a = paths[self.loop_parent].copy()  # joints moving a loop's parent side ...
        self.on_a[np.arange(len(loops)), self.loops] = True  # ... and the loop joint itself
        self.on_b = paths[self.loop_child]
        # A loop moves with only the joints on its two paths: the Jacobian is filled at
        # those (loop, joint) entries alone (a 20x20 Miura sheet: about 5% of them).
        self.nz_loop, self.nz_joint = np.nonzero(self.on_a | self.on_b)
        self.nz_a = self.on_a[self.nz_loop, self.nz_joint].astype(float)[:, None, None]
        self.nz_b = self.on_b[self.nz_loop, self.nz_joint].astype(float)[:, None, None]
        self.sparse_order: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # see closure_sparse


def closure_geometry(mech: Mechanism, model: str) -> ClosureGeometry:
    """The mechanism's :class:`ClosureGeometry` for ``model``, made once."""
    key = ("geometry", model)
    if key not in mech._starts:
        mech._starts[key] = ClosureGeometry(mech, model)
    return mech._starts[key]


def joint_motions(g: ClosureGeometry, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every joint's motion (n, 4, 4) parent -> child at angles ``q``, with the rotation
    centres (n, 3) and centre velocities (n, 3) in the parent frame."""
    n = len(q)
    c = g.origin.copy()
    dc = np.zeros((n, 3))
    if g.arc:
        lift, dlift = arc_lift(g.gap, q)
        c[:, 2] += lift
        dc[:, 2] = dlift
    s, co = np.sin(q)[:, None, None], np.cos(q)[:, None, None]
    r = g.eye3 + s * g.k + (1.0 - co) * g.k2
    m = np.zeros((n, 4, 4))
    m[:, :3, :3] = r
    m[:, :3, 3] = c - (r @ c[:, :, None])[:, :, 0]
    m[:, 3, 3] = 1.0
    if g.mounts:
        m[g.mounts] = m[g.mounts] @ g.mount_zero
    return m, c, dc


def body_poses(mech: Mechanism, g: ClosureGeometry, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Body poses (bodies + 1 world, 4, 4), the joint motions (joints, 4, 4), the rotation
    centres and their velocities in the parent frames (joints, 3)."""
    m, c, dc = joint_motions(g, q)
    t = g.identities.copy()
    for child, parent, k in g.tree:
        t[child] = t[parent] @ m[k] if k >= 0 else t[parent]
    return t, m, c, dc


def joint_twists(g: ClosureGeometry, t: np.ndarray, m: np.ndarray, c: np.ndarray, dc: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World twists of every joint: axis direction, a point on the axis, and the extra
    velocity of the arc model's moving centre (each (joints, 3))."""
    tp = t[g.parent_idx]
    rp = tp[:, :3, :3]
    omega = (rp @ g.direction[:, :, None])[:, :, 0]
    centre = (rp @ c[:, :, None])[:, :, 0] + tp[:, :3, 3]
    if g.arc:  # the arc's centre moves as it bends (a mount's never does)
        extra = (rp @ (dc - (m[:, :3, :3] @ dc[:, :, None])[:, :, 0])[:, :, None])[:, :, 0]
    else:
        extra = np.zeros_like(omega)
    return omega, centre, extra


def _entries(mech: Mechanism, g: ClosureGeometry, q: np.ndarray, jacobian: bool = True
             ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Closure residuals (loops * 9, mm), the Jacobian's filled entries (at ``g.nz_loop``,
    ``g.nz_joint``: (K, 3 points, 3 coordinates)) and the poses."""
    t, m, c, dc = body_poses(mech, g, q)
    if not mech.loops:
        return np.zeros(0), np.zeros((0, 3, 3)), t
    loops, a, b = g.loops, g.loop_parent, g.loop_child
    pt = g.anchors_t  # (L, 4, 3): closure points in b's flat frame
    xa = np.swapaxes((t[a] @ m[loops])[:, :3, :] @ pt, 1, 2)  # through the loop joint
    xb = np.swapaxes(t[b][:, :3, :] @ pt, 1, 2)
    res = (xa - xb).reshape(-1)
    if not jacobian:
        return res, None, t
    omega, centre, extra = joint_twists(g, t, m, c, dc)
    li, ji = g.nz_loop, g.nz_joint
    w, o, e = omega[ji][:, None, :], centre[ji][:, None, :], extra[ji][:, None, :]

    def velocity(x: np.ndarray) -> np.ndarray:  # (K, 3, 3) points of the entries' loops -> their velocities
        r = x - o
        out = np.empty(r.shape)
        out[..., 0] = w[..., 1] * r[..., 2] - w[..., 2] * r[..., 1]
        out[..., 1] = w[..., 2] * r[..., 0] - w[..., 0] * r[..., 2]
        out[..., 2] = w[..., 0] * r[..., 1] - w[..., 1] * r[..., 0]
        return out + e

    return res, velocity(xa[li]) * g.nz_a - velocity(xb[li]) * g.nz_b, t


def closure(mech: Mechanism, g: ClosureGeometry, q: np.ndarray, jacobian: bool = True
             ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Closure residuals (loops * 9, mm), their Jacobian in all joint angles, and the poses."""
    res, vals, t = _entries(mech, g, q, jacobian)
    if vals is None:
        return res, None, t
    jac = np.zeros((len(mech.loops), 3, 3, len(q)))  # (loop, point, xyz, joint), rows as the residuals
    jac[g.nz_loop, :, :, g.nz_joint] = vals
    return res, jac.reshape(-1, len(q)), t


def closure_sparse(mech: Mechanism, g: ClosureGeometry, q: np.ndarray):
    """As :func:`closure`, the Jacobian as a ``scipy.sparse`` CSR matrix: a loop moves with
    the joints on its two paths only, a few percent of a big sheet's entries (a dense
    array where scipy is not installed: it is no base dependency, see :func:`jacobian_of`)."""
    res, vals, t = _entries(mech, g, q)
    assert vals is not None
    n = len(q)
    if not len(res):
        return res, np.zeros((0, n)), t
    if g.sparse_order is None:  # the CSR layout of the filled entries, found once
        rows = (9 * g.nz_loop[:, None] + np.arange(9)[None, :]).reshape(-1)
        cols = np.repeat(g.nz_joint, 9)
        order = np.lexsort((cols, rows))
        indptr = np.searchsorted(rows[order], np.arange(len(res) + 1))
        g.sparse_order = (order, cols[order], indptr)
    return res, jacobian_of(g, vals, len(res), n), t


def jacobian_of(g: ClosureGeometry, vals: np.ndarray, rows: int, n: int):
    """The (rows x n) matrix of the filled entries ``vals`` in ``g.sparse_order``'s layout:
    CSR with scipy, else a dense array (the base install: the same values, slower for a
    big sheet)."""
    order, indices, indptr = g.sparse_order
    data = vals.reshape(-1)[order]
    try:
        from scipy.sparse import csr_matrix
    except ImportError:
        dense = np.zeros((rows, n))
        np.add.at(dense, (np.repeat(np.arange(rows), np.diff(indptr)), indices), data)
        return dense
    return csr_matrix((data, indices, indptr), shape=(rows, n))


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` over the last axis (3), broadcast: numpy's ``cross`` costs more in its checks."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def second_derivatives(mech: Mechanism, g: ClosureGeometry, q: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """``F''(n_i, n_j)`` for ``i <= j`` (rows x k(k+1)/2 in ``numpy.triu_indices`` order,
    mm/rad^2) of the closure residuals at ``q`` for the columns ``n_i`` of ``basis``
    (joints x k), pin model (``g`` without arc lifts).

    A joint's rate moves a point ``x`` of a body beyond it by ``omega x (x - c)``; along
    another motion ``w`` its axis turns with its parent body (``omega`` by ``Omega_w(P) x
    omega``, ``c`` by the parent's velocity there) and ``x`` moves with its own body, so

        d/dw [omega x (x - c)] = (Omega_w(P) x omega) x (x - c)
                                 + omega x (v_w(x on its body) - v_w(c on P)),

    with each body's twist ``(Omega_w, T_w)`` the sum of the rates of the joints on its
    path.  Summed over a loop's joints as the Jacobian is, one sparse matrix per ``w``.
    """
    if g.arc:
        raise ValueError("second_derivatives is for the pin model (arc axes rise with the fold)")
    res, _, t = _entries(mech, g, q, jacobian=False)
    k = basis.shape[1]
    rows = len(res)
    if rows == 0 or k == 0:
        return np.zeros((rows, k * (k + 1) // 2))
    m, c, dc = joint_motions(g, q)
    omega, centre, _ = joint_twists(g, t, m, c, dc)
    xa = np.swapaxes((t[g.loop_parent] @ m[g.loops])[:, :3, :] @ g.anchors_t, 1, 2)  # (L, 3, 3)
    xb = np.swapaxes(t[g.loop_child][:, :3, :] @ g.anchors_t, 1, 2)
    li, ji = g.nz_loop, g.nz_joint
    w_e, c_e = omega[ji][:, None, :], centre[ji][:, None, :]  # (K, 1, 3)
    par = g.parent_idx[ji]
    paths = mech._paths.astype(float)  # (bodies + 1, joints); the world's row is zero
    ta, tb = g.nz_a[:, :, 0, None], g.nz_b[:, :, 0, None]  # (K, 1, 1)
    lw, lc = omega[g.loops][:, None, :], centre[g.loops][:, None, :]
    arm = -cross(omega, centre)  # a unit rate's velocity at the origin
    xa_e, xb_e = xa[li][:, None], xb[li][:, None]  # (K, 1, 3 points, 3)
    out = np.empty((rows, k * (k + 1) // 2))
    _, pattern, _ = closure_sparse(mech, g, q)  # the layout; its values are replaced below
    order = g.sparse_order[0]
    iu, ju = np.triu_indices(k)
    slot = np.full((k, k), -1)
    slot[iu, ju] = np.arange(len(iu))
    for j0 in range(0, k, 4):  # four directions at a time: arrays of (entries, 4, 3, 3) stay small
        part = basis[:, j0:j0 + 4]
        # Every body's twist along these directions at once: (bodies + 1, m, 3).
        m_ = part.shape[1]
        om = (paths @ (part[:, :, None] * omega[:, None, :]).reshape(len(omega), -1)).reshape(-1, m_, 3)
        tr = (paths @ (part[:, :, None] * arm[:, None, :]).reshape(len(omega), -1)).reshape(-1, m_, 3)
        lr = part[g.loops][:, :, None]
        om_a = om[g.loop_parent] + lr * lw  # the loop joint's far side A' (through the loop joint)
        tr_a = tr[g.loop_parent] - lr * cross(lw, lc)
        om_b, tr_b = om[g.loop_child], tr[g.loop_child]
        # Velocities of the closure points on either side (L, m, 3 points, 3).
        va = cross(om_a[:, :, None, :], xa[:, None]) + tr_a[:, :, None, :]
        vb = cross(om_b[:, :, None, :], xb[:, None]) + tr_b[:, :, None, :]
        om_p, tr_p = om[par], tr[par]  # (K, m, 3): each entry's joint's parent body
        turned = cross(om_p, w_e)  # how each joint's axis turns, and how its centre moves
        axis_v = cross(om_p, c_e) + tr_p
        common = -cross(turned, c_e) - cross(w_e, axis_v)  # (K, m, 3), the same on either side
        t3, w3 = turned[:, :, None, :], w_e[:, :, None, :]
        vals = ((ta - tb) * common)[:, :, None, :] + ta[:, :, None] * (cross(t3, xa_e) + cross(w3, va[li])) \
            - tb[:, :, None] * (cross(t3, xb_e) + cross(w3, vb[li]))
        for j in range(part.shape[1]):
            if not isinstance(pattern, np.ndarray):  # CSR: the layout kept, its values replaced
                pattern.data = vals[:, j].reshape(-1)[order]
                mat = pattern
            else:
                mat = jacobian_of(g, vals[:, j], rows, len(q))
            jj = j0 + j
            out[:, slot[:jj + 1, jj]] = np.asarray(mat @ basis[:, :jj + 1])  # F''(n_i, n_jj), i <= jj
    return out


def gram(jac) -> np.ndarray:
    """``jac^T jac`` as a dense array, for a dense or a ``scipy.sparse`` Jacobian."""
    out = jac.T @ jac
    return out.toarray() if hasattr(out, "toarray") else np.asarray(out)


def spectrum(jac) -> tuple[int, np.ndarray]:
    """Rank of ``jac`` (dense or sparse) and an orthonormal basis (columns) of its null space.

    Through the eigenvalues of ``jac^T jac`` (joints x joints, small beside the rows),
    with singular values below ``1e-6`` of the largest (and of 1 mm/rad) counted as zero.
    """
    n = jac.shape[1]
    if jac.shape[0] == 0 or n == 0:
        return 0, np.eye(n)
    w, v = np.linalg.eigh(gram(jac))
    sv = np.sqrt(np.clip(w, 0.0, None))
    small = sv <= 1e-6 * max(float(sv[-1]), 1.0)
    return int(n - np.sum(small)), v[:, small]


def rank(jac) -> int:
    """Rank of ``jac`` as :func:`spectrum` counts it (eigenvalues only: cheaper)."""
    if jac.shape[0] == 0 or jac.shape[1] == 0:
        return 0
    sv = np.sqrt(np.clip(np.linalg.eigvalsh(gram(jac)), 0.0, None))
    return int(np.sum(sv > 1e-6 * max(float(sv[-1]), 1.0)))


def factored(a: np.ndarray) -> tuple[str, object]:
    """``a`` (symmetric positive definite, damped) ready for :func:`solve_factored`: its
    Cholesky factor by scipy, or ``a`` itself for an LU solve each time (rounding made it
    not quite positive definite, or scipy is not installed)."""
    try:
        from scipy.linalg import LinAlgError, cho_factor
    except ImportError:
        return "lu", a
    try:
        return "cholesky", cho_factor(a, check_finite=False)
    except LinAlgError:
        return "lu", a


def solve_factored(f: tuple[str, object], rhs: np.ndarray) -> np.ndarray:
    """``a x = rhs`` for ``f = factored(a)``."""
    kind, held = f
    if kind == "cholesky":
        from scipy.linalg import cho_solve

        return cho_solve(held, rhs, check_finite=False)
    return np.linalg.solve(held, rhs)


def damped_solve(jtj: np.ndarray, rhs: np.ndarray, lam: float, ridge: float = 0.0) -> np.ndarray:
    """``(jtj + lam (diag(jtj) + 1e-9) + ridge) x = rhs`` by Cholesky (the damped matrix is
    positive definite), falling back on LU should rounding make it not quite so."""
    a = jtj.copy()
    a[np.diag_indices_from(a)] += lam * (np.diagonal(jtj) + 1e-9) + ridge
    return solve_factored(factored(a), rhs)


def newton(mech: Mechanism, g: ClosureGeometry, q: np.ndarray, free: np.ndarray, iterations: int = 30,
            tol: float = SOLVE_TOL) -> tuple[np.ndarray, float, int, object]:
    """Damped Gauss-Newton on the free joints from ``q``: (angles, residual mm, iterations,
    the closure Jacobian there, sparse).

    The damped normal matrix is factored once and kept while the residual at least
    quarters at each step (a chord method: near the solution the Jacobian barely
    changes, and for a sheet of hundreds of joints the factoring is most of a step),
    factored again where it does not, or where a step is refused and the damping grows.
    """
    q = q.copy()
    res, jac, _ = closure_sparse(mech, g, q)
    err = float(np.max(np.abs(res))) if res.size else 0.0
    lam = 1e-6
    factor = None
    for it in range(iterations):
        if err <= tol:
            return q, err, it, jac
        jf = jac[:, free]
        rhs = np.asarray(jf.T @ res)
        if factor is None:
            jtj = gram(jf)
            jtj[np.diag_indices_from(jtj)] += lam * (np.diagonal(jtj) + 1e-9)
            factor = factored(jtj)
        step = -solve_factored(factor, rhs)
        trial = q.copy()
        trial[free] += step
        res2, jac2, _ = closure_sparse(mech, g, trial)
        err2 = float(np.max(np.abs(res2)))
        if err2 < err or float(res2 @ res2) < float(res @ res):
            if err2 > 0.25 * err:
                factor = None  # slow: the kept factor has gone stale
            q, res, jac, err = trial, res2, jac2, err2
            lam = max(lam * 0.1, 1e-12)
        else:
            lam *= 10.0
            factor = None
            if lam > 1e8:
                break
    return q, err, iterations, jac


__all__ = ["CLOSURE_TOL", "ClosureGeometry", "SOLVE_TOL", "arc_lift", "body_poses", "closure", "closure_geometry", "closure_sparse",
           "factored", "jacobian_of", "solve_factored",
           "cross", "damped_solve", "gram", "joint_motions", "second_derivatives", "joint_twists", "newton", "rank", "spectrum"]
