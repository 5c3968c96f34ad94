"""Loop-closure kinematics of a fold mechanism: joint motions, body poses, the closure
residual of every loop joint and its analytic Jacobian, and damped Gauss-Newton on it.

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


def closure(mech: Mechanism, g: ClosureGeometry, q: np.ndarray, jacobian: bool = True
             ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Closure residuals (loops * 9, mm), their Jacobian in all joint angles, and the poses."""
    t, m, c, dc = body_poses(mech, g, q)
    if not mech.loops:
        return np.zeros(0), np.zeros((0, len(q))), t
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

    jac = np.zeros((len(loops), 3, 3, len(q)))  # (loop, point, xyz, joint), rows as the residuals
    jac[li, :, :, ji] = velocity(xa[li]) * g.nz_a - velocity(xb[li]) * g.nz_b
    return res, jac.reshape(-1, len(q)), t


def spectrum(jac: np.ndarray) -> tuple[int, np.ndarray]:
    """Rank of ``jac`` and an orthonormal basis (columns) of its null space.

    Through the eigenvalues of ``jac^T jac`` (joints x joints, small beside the rows),
    with singular values below ``1e-6`` of the largest (and of 1 mm/rad) counted as zero.
    """
    n = jac.shape[1]
    if jac.size == 0:
        return 0, np.eye(n)
    w, v = np.linalg.eigh(jac.T @ jac)
    sv = np.sqrt(np.clip(w, 0.0, None))
    small = sv <= 1e-6 * max(float(sv[-1]), 1.0)
    return int(n - np.sum(small)), v[:, small]


def rank(jac: np.ndarray) -> int:
    """Rank of ``jac`` as :func:`spectrum` counts it (eigenvalues only: cheaper)."""
    if jac.size == 0:
        return 0
    sv = np.sqrt(np.clip(np.linalg.eigvalsh(jac.T @ jac), 0.0, None))
    return int(np.sum(sv > 1e-6 * max(float(sv[-1]), 1.0)))


def newton(mech: Mechanism, g: ClosureGeometry, q: np.ndarray, free: np.ndarray, iterations: int = 30,
            tol: float = SOLVE_TOL) -> tuple[np.ndarray, float, int, np.ndarray]:
    """Damped Gauss-Newton on the free joints from ``q``: (angles, residual mm, iterations,
    the closure Jacobian there)."""
    q = q.copy()
    res, jac, _ = closure(mech, g, q)
    assert jac is not None
    err = float(np.max(np.abs(res))) if res.size else 0.0
    lam = 1e-6
    floor = 1e-9 * np.eye(len(free))
    for it in range(iterations):
        if err <= tol:
            return q, err, it, jac
        jf = jac[:, free]
        jtj = jf.T @ jf
        damp = floor.copy()
        damp[np.diag_indices_from(damp)] += np.diagonal(jtj)
        step = -np.linalg.solve(jtj + lam * damp, jf.T @ res)
        trial = q.copy()
        trial[free] += step
        res2, jac2, _ = closure(mech, g, trial)
        err2 = float(np.max(np.abs(res2)))
        if err2 < err or float(res2 @ res2) < float(res @ res):
            q, res, jac, err = trial, res2, jac2, err2  # type: ignore[assignment]
            lam = max(lam * 0.1, 1e-12)
        else:
            lam *= 10.0
            if lam > 1e8:
                break
    return q, err, iterations, jac


__all__ = ["CLOSURE_TOL", "ClosureGeometry", "SOLVE_TOL", "arc_lift", "body_poses", "closure", "closure_geometry",
           "joint_motions", "joint_twists", "newton", "rank", "spectrum"]
