"""Calibration of the SPM with a general error model, by nonlinear least squares.

What a laminated SPM gets wrong, parametrised without reference to any one simulator:

* **Hinge lines** (20 numbers): each of the five hinges ``u1, w1, v, w2, u2`` is a line
  in the zero pose, its direction the nominal axis turned by a small rotation vector
  ``(ta, tb)`` about the two axes normal to it, its position shifted off O by
  ``(oa, ob)`` mm along those axes (the layout of
  :meth:`spm_mechanism.plants.plant.PlantErrors.to_vector`, so the first 22 entries of a model's
  error vector read as a ``PlantErrors``).  The spatial loop with offset lines is
  over-constrained; the flexures close it (least mismatch of the plate - crank 2 line,
  Gauss-Newton from the spherical solution).
* **Servo zero offsets** (2, rad).
* **Both marker frames** ``A`` and ``B`` (rotation vectors, 6): ``Q01 = A^T P B``.
* **Compliance under payload gravity** (27, rad): a payload at ``m`` (plate frame) under
  gravity ``g`` (fixed in the chassis frame) puts the torque ``tau = (P m) x g`` on the
  plate; the servos yield ``dtheta_i = k_i J_i . tau`` and the flexures let the plate
  turn about the direction ``n`` the servos cannot move, ``n (c n . tau)``.  Both are
  linear in the products ``k_i m_j g_k`` and ``c m_j g_k``, which are the unknowns (two
  3x3 and one 3x3 matrix; the basis uses the ideal ``P`` and ``J``), so no initial guess
  of the gravity direction is needed and the error depends on the pose's orientation
  in the world, as a sagging payload's does.

Fit: :func:`scipy.optimize.least_squares` (Levenberg-Marquardt) on the rotation residual
between measured and modelled ``Q01``, with a Jacobian that is analytic for the frames,
the zero offsets and the compliance terms and a batched (one vectorised call)
forward difference for the hinge-line parameters.  A small prior keeps the combinations
the data cannot see at zero (a tilted servo axis and a turned chassis frame look
alike); the singular values of the scaled Jacobian say which those are, and the
covariance ``s^2 (J^T J + W^2)^-1`` gives each estimate's uncertainty.

Last, a low-order polynomial in the servo angles, fitted by ridge regression to what the
model leaves in the training data, takes up smooth effects no parameter describes
(backlash held to one side by the load, flexure pivots that drift); it is folded into
the inverse's correction table, so prediction costs the same.

Link angles other than right angles: every function that needs the nominal mechanism
takes ``geometry`` (a :class:`spm_mechanism.kinematics.five_bar.Geometry`, default right angles).
The nominal lines and their tilt axes are
:func:`spm_mechanism.plants.plant.nominal_lines`'s, the compliance basis uses that geometry's
kinematics, and the plate frame is the geometry's zero-pose frame carried by the
plate's motion (:func:`loop_plate` gives the motion; :func:`fit` folds the zero-pose
frame into the plate marker frame while it iterates).  The inverse table starts from
that geometry's inverse (:func:`spm_mechanism.kinematics.five_bar.inverse` with ``geometry``),
and the model keeps the geometry to predict with.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spm_mechanism.kinematics import five_bar
from spm_mechanism.kinematics.rotations import matrix_from_rotvec, quat_to_matrix, rotation_about

Array = NDArray[np.float64]

HINGES: tuple[str, ...] = ("u1", "w1", "v", "w2", "u2")
_NOMINAL = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0], [1.0, 0, 0], [0, 1.0, 0]])
_E = np.eye(3)
_NORMALS = np.array([[_E[(int(np.argmax(d)) + 1) % 3], _E[(int(np.argmax(d)) + 2) % 3]] for d in _NOMINAL])

#: Parameter groups and their slices in the error vector (frames are separate).
GROUPS: dict[str, slice] = {
    "servo_zero_offsets": slice(0, 2),
    "hinge_tilts": slice(2, 12),
    "hinge_offsets": slice(12, 22),
    "compliance": slice(22, 49),
}
N_ERRORS = 49
#: Typical sizes: the unit of the scaled unknowns (and of the prior).
TYPICAL = {"servo_zero_offsets": math.radians(0.3), "hinge_tilts": math.radians(0.3), "hinge_offsets": 0.1,
           "compliance": math.radians(0.3)}  # fmt: skip


def error_names() -> tuple[str, ...]:
    """Names of the error vector's entries, with units."""
    names = ["servo_zero_offset_1_rad", "servo_zero_offset_2_rad"]
    for kind, unit in (("tilt", "rad"), ("offset", "mm")):
        names += [f"{kind}_{h}_{ab}_{unit}" for h in HINGES for ab in ("a", "b")]
    names += [f"compliance_servo{i}_m{j}g{k}_rad" for i in (1, 2) for j in "xyz" for k in "xyz"]
    names += [f"compliance_flexure_m{j}g{k}_rad" for j in "xyz" for k in "xyz"]
    return tuple(names)


# --------------------------------------------------------------------------- forward model


def _dot(a: Array, b: Array) -> Array:
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _cross(a: Array, b: Array) -> Array:
    a, b = np.broadcast_arrays(a, b)
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1], a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], -1)  # fmt: skip


def _unit(v: Array) -> Array:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _mv(R: Array, v: Array) -> Array:
    return R[..., :, 0] * v[..., None, 0] + R[..., :, 1] * v[..., None, 1] + R[..., :, 2] * v[..., None, 2]


def _frame(p: Array, q: Array) -> Array:
    e1 = _unit(p)
    e2 = _unit(q - _dot(q, e1)[..., None] * e1)
    return np.stack([e1, e2, _cross(e1, e2)], -1)


def _signed_angle(a: Array, b: Array, axis: Array) -> Array:
    return np.arctan2(_dot(axis, _cross(a, b)), _dot(a, b) - _dot(a, axis) * _dot(b, axis))


def hinge_lines(geo: ArrayLike, nominal: tuple[Array, Array] | None = None) -> tuple[Array, Array]:
    """Directions and points (..., 5, 3) of the hinge lines for line parameters (..., 20).

    ``nominal``: the zero-pose directions (5, 3) and tilt axes (5, 2, 3) of the design
    (:func:`spm_mechanism.plants.plant.nominal_lines`; default the right-angled ones).
    """
    nom, normals = (_NOMINAL, _NORMALS) if nominal is None else nominal
    g = np.asarray(geo, dtype=float)
    t = g[..., :10].reshape(g.shape[:-1] + (5, 2))
    o = g[..., 10:].reshape(g.shape[:-1] + (5, 2))
    rv = t[..., :1] * normals[:, 0] + t[..., 1:] * normals[:, 1]
    ang = np.linalg.norm(rv, axis=-1, keepdims=True)
    k = np.where(ang > 0, rv / np.where(ang > 0, ang, 1.0), 0.0)
    # the tilt axis is normal to the nominal direction: Rodrigues without the k k^T term
    d = np.cos(ang) * nom + np.sin(ang) * _cross(k, nom)
    p = o[..., :1] * normals[:, 0] + o[..., 1:] * normals[:, 1]
    return d, p


def _nominal(geometry: five_bar.Geometry | None) -> tuple[tuple[Array, Array] | None, Array | None]:
    """The design's nominal lines and zero-pose plate frame; ``(None, None)`` for right angles."""
    if geometry is None or geometry.right_angled:
        return None, None
    from spm_mechanism.plants.plant import nominal_lines

    return nominal_lines(geometry), five_bar.forward(0.0, 0.0, geometry)


def loop_plate(theta: Array, d: Array, p: Array, iterations: int = 4) -> Array:
    """Plate rotations for true servo angles ``theta`` (..., N, 2) and lines ``d, p`` (..., 5, 3).

    The leading axes of the lines broadcast against those of ``theta`` (one parameter
    set per leading index: the batched Jacobian evaluates all perturbations in one call).
    """
    D = [d[..., h, None, :] for h in range(5)]
    Pp = [p[..., h, None, :] for h in range(5)]
    R1 = rotation_about(D[0], theta[..., 0])
    R2 = rotation_about(D[4], theta[..., 1])
    a1 = _mv(R1, D[1])
    dB = _mv(R2, D[3])
    c12, c23 = _dot(D[1], D[2]), _dot(D[2], D[3])
    g = _dot(a1, dB)
    n = _cross(a1, dB)
    s2 = np.maximum(1.0 - g * g, 1e-300)
    ca = (c12 - c23 * g) / s2
    cb = (c23 - c12 * g) / s2
    cc = np.sqrt(np.maximum(1.0 - ca * ca - cb * cb - 2.0 * ca * cb * g, 0.0) / s2)
    a2 = ca[..., None] * a1 + cb[..., None] * dB + cc[..., None] * n
    ref = np.swapaxes(_frame(D[2], D[3]), -1, -2)
    if not np.any(p):
        return _frame(a2, dB) @ ref
    R1T = np.swapaxes(R1, -1, -2)
    b1 = _signed_angle(D[2], _mv(R1T, a2), D[1])
    Rc = R1 @ rotation_about(D[1], b1)
    b2 = _signed_angle(D[3], _mv(np.swapaxes(Rc, -1, -2), dB), D[2])
    q1 = _mv(R1, Pp[1]) + Pp[0] - _mv(R1, Pp[0])
    pB = _mv(R2, Pp[3]) + Pp[4] - _mv(R2, Pp[4])

    def perp(x: Array) -> Array:
        return x - _dot(x, dB)[..., None] * dB

    L = 30.0  # mm: a distance L e weighs as an angle e
    for _ in range(iterations):
        Rc = R1 @ rotation_about(D[1], b1)
        Rp = Rc @ rotation_about(D[2], b2)
        q2 = q1 - _mv(Rc, Pp[1]) + _mv(Rc, Pp[2])
        a2c = _mv(Rc, D[2])
        dA = _mv(Rp, D[3])
        pA = q2 - _mv(Rp, Pp[2]) + _mv(Rp, Pp[3])
        rd, rp = dA - dB, perp(pA - pB) / L
        j1d, j1p = _cross(a1, dA), perp(_cross(a1, pA - q1)) / L
        j2d, j2p = _cross(a2c, dA), perp(_cross(a2c, pA - q2)) / L
        g11 = _dot(j1d, j1d) + _dot(j1p, j1p)
        g12 = _dot(j1d, j2d) + _dot(j1p, j2p)
        g22 = _dot(j2d, j2d) + _dot(j2p, j2p)
        h1 = _dot(j1d, rd) + _dot(j1p, rp)
        h2 = _dot(j2d, rd) + _dot(j2p, rp)
        det = g11 * g22 - g12 * g12
        det = np.where(np.abs(det) > 1e-300, det, 1e-300)
        b1 = b1 - (g22 * h1 - g12 * h2) / det
        b2 = b2 - (g11 * h2 - g12 * h1) / det
    return R1 @ rotation_about(D[1], b1) @ rotation_about(D[2], b2)


@dataclass(frozen=True, slots=True)
class Basis:
    """Pose-dependent pieces of the compliance model at reported servo angles (N, 2)."""

    servo: Array  # (N, 2, 9): dtheta_i = servo[:, i] @ M_i
    flexure: Array  # (N, 9): plate turn about n by flexure @ M_3
    n: Array  # (N, 3): the direction the servos cannot turn the plate


def basis(theta: ArrayLike, geometry: five_bar.Geometry | None = None) -> Basis:
    """The compliance basis from the ideal plate rotation and Jacobian at ``theta`` (N, 2)."""
    th = np.asarray(theta, dtype=float)
    P0 = five_bar.forward(th[:, 0], th[:, 1], geometry)
    J = five_bar.jacobian(th[:, 0], th[:, 1], geometry)
    cols = np.swapaxes(P0, -1, -2)  # (N, 3 j, 3): P e_j
    # J_i . ((P e_j) x e_k) = ((J_i x P e_j))_k
    servo = np.stack([_cross(J[:, None, :, i], cols).reshape(-1, 9) for i in range(2)], 1)
    n = _unit(_cross(J[:, :, 0], J[:, :, 1]))
    flexure = _cross(n[:, None, :], cols).reshape(-1, 9)
    return Basis(servo, flexure, n)


def plate_rotation(errors: ArrayLike, theta: ArrayLike, b: Basis | None = None,
                   geometry: five_bar.Geometry | None = None) -> Array:  # fmt: skip
    """Plate rotations (N, 3, 3) of the mechanism ``errors`` (49) at reported servo angles (N, 2)."""
    e = np.asarray(errors, dtype=float)
    th = np.asarray(theta, dtype=float)
    b = basis(th, geometry) if b is None else b
    nominal, home = _nominal(geometry)
    d, p = hinge_lines(e[2:22], nominal)
    th_eff, turn = _compliance(e, th, b)
    R = matrix_from_rotvec(turn) @ loop_plate(th_eff, d, p)
    return R if home is None else R @ home


def _compliance(e: Array, th: Array, b: Basis) -> tuple[Array, Array]:
    c = e[22:49]
    dth = np.stack([b.servo[:, 0] @ c[0:9], b.servo[:, 1] @ c[9:18]], -1)
    turn = (b.flexure @ c[18:27])[:, None] * b.n
    return th + e[0:2] + dth, turn


# --------------------------------------------------------------------------- fit


@dataclass(frozen=True, slots=True)
class Fit:
    """The outcome of :func:`fit`: frames, errors and what the data said about them."""

    chassis: Array
    plate: Array
    errors: Array
    std: Array  # one-sigma uncertainties of errors (physical units); frames: frame_std_rad
    frame_std_rad: Array  # (6,)
    singular_values: Array  # of the scaled data Jacobian, descending
    weak: list[dict[str, Any]]  # the least identified directions, named
    rms_rad: float
    nfev: int
    njev: int
    message: str


def _skew(M: Array) -> Array:
    return 0.5 * np.stack([M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]], -1)


def _from_rotvec(v: Array) -> Array:
    return matrix_from_rotvec(np.asarray(v, dtype=float))


def fit(
    Q: Array,
    theta: Array,
    chassis0: Array,
    plate0: Array,
    *,
    groups: tuple[str, ...] = tuple(GROUPS),
    prior: float = 1e-4,
    max_nfev: int = 100,
    on_step: Callable[[str], None] | None = None,
    geometry: five_bar.Geometry | None = None,
) -> Fit:
    """Least squares for the frames and the ``groups`` of errors from measured ``Q01`` (N, 3, 3).

    ``chassis0``, ``plate0``: starting frames (e.g. the ideal-kinematics fit);
    ``geometry``: the nominal link angles (default right angles).
    """
    from scipy.optimize import least_squares

    step = on_step or (lambda _s: None)
    free = np.array([i for g in GROUPS if g in groups for i in range(N_ERRORS)[GROUPS[g]]], dtype=np.int64)
    scale = np.array([TYPICAL[g] for g in GROUPS if g in groups for _ in range(N_ERRORS)[GROUPS[g]]])
    geo_free = [k for k, i in enumerate(free) if 2 <= i < 22]
    n_rows = len(Q)
    Qt = np.swapaxes(Q, -1, -2)
    b = basis(theta, geometry)
    nominal, home = _nominal(geometry)
    if home is not None:  # iterate on the plate's motion: its zero-pose frame joins the plate marker frame
        plate0 = home @ plate0
    w = prior * math.sqrt(n_rows)
    h = 1e-6

    def errors_of(x: Array) -> Array:
        e = np.zeros(N_ERRORS)
        e[free] = x[6:] * scale
        return e

    cache: dict[bytes, tuple[Array, ...]] = {}

    def state(x: Array) -> tuple[Array, ...]:
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            e = errors_of(x)
            d, p = hinge_lines(e[2:22], nominal)
            th_eff, turn = _compliance(e, theta, b)
            F = loop_plate(th_eff, d, p)
            T = matrix_from_rotvec(turn)
            A, B = chassis0 @ _from_rotvec(x[:3]), plate0 @ _from_rotvec(x[3:6])
            X = A.T @ (T @ F) @ B
            cache[key] = (e, d, p, th_eff, F, T, A, B, X)
        return cache[key]

    def resid(x: Array) -> Array:
        X = state(x)[-1]
        return np.concatenate([_skew(Qt @ X).ravel(), w * x[6:]])

    frozen: dict[str, Array] = {}

    def jac(x: Array, fresh: bool = False) -> Array:
        e, d, p, th_eff, F, T, A, B, X = state(x)
        Jm = np.zeros((n_rows, 3, len(x)))
        Jm[:, :, 0:3] = -np.swapaxes(X, -1, -2)  # A = A0 exp([a])
        Jm[:, :, 3:6] = np.eye(3)  # B = B0 exp([b])
        PB = np.swapaxes(T @ F @ B, -1, -2)  # (P B)^T: a plate turn omega moves r by (P B)^T omega
        # The loop's derivatives by the servo angles and the free line parameters, as its
        # turn in the plate frame, omega = vee(F^T dF) (batched forward differences): they
        # change little over the fit (the errors are small), so they are computed once and
        # refreshed only for the uncertainties, the costliest part of the Jacobian twice
        # instead of at every step.  Each is mapped to the residual at the current point:
        # X' = X exp([B^T omega] h), and d skew(M exp([v] h)) / dh = (tr(M) I - M^T) v / 2.
        if fresh or not frozen:
            dth = np.stack([th_eff + np.array([h, 0.0]), th_eff + np.array([0.0, h])])
            Ft = np.swapaxes(F, -1, -2)
            frozen["servo"] = _skew(Ft @ loop_plate(dth, d[None], p[None])) / h  # (2, N, 3)
            if geo_free:
                G = np.repeat(e[None, 2:22], len(geo_free), 0)
                for row, k in enumerate(geo_free):
                    G[row, free[k] - 2] += h * scale[k]
                dg, pg = hinge_lines(G, nominal)
                frozen["lines"] = _skew(Ft @ loop_plate(th_eff[None], dg, pg)) / h  # (K, N, 3)
        M = Qt @ X
        half = 0.5 * (np.trace(M, axis1=-2, axis2=-1)[:, None, None] * np.eye(3) - np.swapaxes(M, -1, -2))
        cols_th = _mv(half, frozen["servo"] @ B)  # (2, N, 3); rows of omega @ B: (B^T omega)^T
        cols_g = _mv(half, frozen["lines"] @ B) if geo_free else None  # (K, N, 3)
        for k, i in enumerate(free):
            col = 6 + k
            if i < 2:
                Jm[:, :, col] = cols_th[i] * scale[k]
            elif i < 22:
                Jm[:, :, col] = cols_g[geo_free.index(k)]
            elif i < 40:
                s = (i - 22) // 9
                Jm[:, :, col] = cols_th[s] * (b.servo[:, s, (i - 22) % 9] * scale[k])[:, None]
            else:
                Jm[:, :, col] = _mv(PB, b.n) * (b.flexure[:, i - 40] * scale[k])[:, None]
        prior_rows = np.zeros((len(x) - 6, len(x)))
        prior_rows[:, 6:] = w * np.eye(len(x) - 6)
        return np.concatenate([Jm.reshape(3 * n_rows, len(x)), prior_rows])

    step("least squares")
    # frames as corrections on the start (small, so the right Jacobian of SO(3) is ~ I)
    x0 = np.zeros(6 + len(free))
    sol = least_squares(resid, x0, jac=jac, method="lm", xtol=1e-10, ftol=1e-10, max_nfev=max_nfev)
    step("uncertainties")
    Jf = jac(sol.x, fresh=True)
    Jd = Jf[: 3 * n_rows]
    dof = max(3 * n_rows - len(sol.x), 1)
    rms2 = float(np.sum(sol.fun[: 3 * n_rows] ** 2) / dof)
    # identifiability in common units: every unknown at its typical size (frames: 0.3 deg)
    col = np.concatenate([np.full(6, math.radians(0.3)), np.ones(len(free))])
    _, s, Vt = np.linalg.svd(Jd * col / math.sqrt(n_rows), full_matrices=False)
    cov = np.linalg.pinv(Jf.T @ Jf) * rms2
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    names = ("frame_chassis_x", "frame_chassis_y", "frame_chassis_z", "frame_plate_x", "frame_plate_y",
             "frame_plate_z") + tuple(error_names()[i] for i in free)  # fmt: skip
    weak = []
    for k in np.argsort(s)[:3]:
        v = Vt[k]
        top = np.argsort(-np.abs(v))[:3]
        weak.append({"singular_value": float(s[k]), "combination": {names[j]: round(float(v[j]), 3) for j in top}})
    std = np.zeros(N_ERRORS)
    std[free] = sd[6:] * scale
    plate = plate0 @ _from_rotvec(sol.x[3:6])
    return Fit(
        chassis=chassis0 @ _from_rotvec(sol.x[:3]), plate=plate if home is None else home.T @ plate,
        errors=errors_of(sol.x), std=std,
        frame_std_rad=sd[:6], singular_values=s, weak=weak, rms_rad=math.sqrt(rms2), nfev=int(sol.nfev),
        njev=int(sol.njev or 0), message=str(sol.message),
    )  # fmt: skip


# --------------------------------------------------------------------------- inverse table


#: The inverse table's fixed point stops when no entry moves more than this (6e-8 deg: far
#: below the tick and the noise; each further iteration, a forward pass over the grid,
#: costs as much as a least-squares step).
TABLE_TOL_RAD = 1e-9


def correction_table(
    chassis: Array, plate: Array, errors: Array, lo: Array, hi: Array, step_deg: float = 1.0,
    geometry: five_bar.Geometry | None = None,
) -> tuple[Array, Array, Array]:
    """``(grid1, grid2, delta)``: ``theta = theta_hat + delta(theta_hat)`` over ``[lo, hi]`` + 3 deg.

    ``theta_hat`` is the ideal inverse of the plate normal; the table inverts the
    identified forward model by a fixed-point iteration (the map is near the identity).
    """
    lo = np.asarray(lo, dtype=float) - math.radians(3.0)
    hi = np.asarray(hi, dtype=float) + math.radians(3.0)
    hstep = math.radians(step_deg)
    g1 = np.linspace(lo[0], hi[0], max(2, int(math.ceil((hi[0] - lo[0]) / hstep)) + 1))
    g2 = np.linspace(lo[1], hi[1], max(2, int(math.ceil((hi[1] - lo[1]) / hstep)) + 1))
    G = np.stack(np.meshgrid(g1, g2, indexing="ij"), axis=-1).reshape(-1, 2)
    th = G.copy()
    for _ in range(15):
        P = plate_rotation(errors, th, geometry=geometry)
        t1, t2 = five_bar.inverse(P[..., :, 2], geometry, start=th)  # theta_hat lies near theta
        corr = G - np.stack([np.asarray(t1), np.asarray(t2)], -1)
        th = th + corr
        if np.max(np.abs(corr)) < TABLE_TOL_RAD:
            break
    return g1, g2, (th - G).reshape(len(g1), len(g2), 2)


def poly_terms(th: Array, degree: int) -> Array:
    """Monomials ``t1^a t2^b``, ``a + b <= degree``, of servo angles (N, 2) in rad."""
    cols = [th[:, 0] ** a * th[:, 1] ** (k - a) for k in range(degree + 1) for a in range(k + 1)]
    return np.stack(cols, -1)


def play_terms(th: Array, errors: Array, width: Array, geometry: five_bar.Geometry | None = None) -> Array:
    """Smooth signs (N, 2) of the fitted servo compliance deflections at servo angles ``th`` (N, 2).

    Where the payload's torque on a servo is clear of zero it holds the servo's
    backlash to one side: a step over the workspace along the torque's zero line that
    no polynomial follows, but a regressor ``tanh(dtheta_i / width_i)`` does (the
    fitted deflection ``dtheta_i`` is proportional to that torque).
    """
    return np.tanh(servo_deflection(th, errors, geometry) / width)


def servo_deflection(th: Array, errors: Array, geometry: five_bar.Geometry | None = None) -> Array:
    """The compliance model's servo deflections (N, 2), rad, at servo angles ``th`` (N, 2)
    of the mechanism with link angles ``geometry`` (None: right angles)."""
    b = basis(th, geometry)
    c = np.asarray(errors, dtype=float)[22:49]
    return np.stack([b.servo[:, 0] @ c[0:9], b.servo[:, 1] @ c[9:18]], -1)


def fit_residual(th_hat: Array, resid: Array, degree: int, ridge: float = 1e-6, extra: Array | None = None) -> Array:
    """Ridge least-squares coefficients (terms, 2) of a polynomial in ``th_hat`` for ``resid`` (N, 2).

    ``extra`` (N, k): more regressors after the monomials (e.g. :func:`play_terms`).
    """
    X = poly_terms(th_hat, degree)
    if extra is not None:
        X = np.concatenate([X, extra], axis=1)
    n = X.shape[1]
    lhs = X.T @ X + ridge * len(X) * np.eye(n)
    return np.linalg.solve(lhs, X.T @ resid)


def ideal_inverse(chassis: Array, plate: Array, q01: ArrayLike, geometry: five_bar.Geometry | None = None) -> Array:
    """``theta_hat`` (N, 2): the ideal inverse of the plate normal in the mechanism frame."""
    from spm_mechanism.identification.models import Frames, ideal_angles

    return ideal_angles(Frames(chassis, plate), q01, geometry)


def timer() -> float:
    """Wall clock for the training record."""
    return time.perf_counter()


# --------------------------------------------------------------------------- the calibrated model


def _display(name: str, value: float) -> tuple[str, float, str]:
    """A parameter as reported: in degrees (its name saying so) if it is an angle, else in mm."""
    if name.endswith("_rad"):
        return name[: -len("_rad")] + "_deg", math.degrees(value), "deg"
    return name, value, "mm"


def fit_dataset(data: Any, config: Any, on_step: Callable[[str], None] | None = None) -> Any:
    """:func:`spm_mechanism.identification.identify.fit_calibrated`'s work: frames, errors, inverse table, residual.

    ``config`` is an :class:`spm_mechanism.identification.identify.CalibratedConfig`.
    """
    from spm_mechanism.identification.fitting import one_blas_thread

    with one_blas_thread():
        return _fit_dataset(data, config, on_step)


def _fit_dataset(data: Any, config: Any, on_step: Callable[[str], None] | None) -> Any:
    from spm_mechanism.identification.fitting import IdentifyError, _subsample, fit_frames
    from spm_mechanism.identification.models import CalibratedModel, Frames

    if data.theta is None:
        raise IdentifyError("training data has no theta1, theta2 columns")
    if len(data) < 10:
        raise IdentifyError(f"training data has {len(data)} rows, need at least 10")
    unknown = [g for g in config.params if g not in GROUPS]
    if unknown:
        raise IdentifyError(f"unknown plant-error groups {unknown}, expected some of {list(GROUPS)}")
    t0 = timer()
    step = on_step or (lambda _s: None)
    step("frames")
    q01 = data.q01
    geometry = getattr(config, "geometry", None)
    f0 = fit_frames(q01, data.theta, max_rows=min(config.max_rows, 2000), seed=config.seed, geometry=geometry)
    idx = _subsample(len(data), config.max_rows)
    res = fit(quat_to_matrix(q01[idx]), data.theta[idx], f0.chassis, f0.plate, groups=tuple(config.params),
              prior=config.prior, max_nfev=config.max_nfev, on_step=step, geometry=geometry)  # fmt: skip
    step("inverse table")
    lo, hi = data.theta.min(axis=0), data.theta.max(axis=0)
    if geometry is not None and geometry.right_angled:
        geometry = None
    g1, g2, delta = correction_table(res.chassis, res.plate, res.errors, lo, hi, config.grid_step_deg, geometry)
    frames = Frames(res.chassis, res.plate)
    names = error_names()
    model = CalibratedModel(frames, res.errors, names, g1, g2, delta, {}, geometry=geometry)
    degree = int(getattr(config, "residual_degree", 0))
    before = after = None
    if degree > 0 and len(data) >= 20 * (degree + 1) * (degree + 2) // 2:
        step("residual")
        th_hat = ideal_inverse(res.chassis, res.plate, q01, geometry)
        r = data.theta - model.predict(q01)
        before = float(np.degrees(np.abs(r)).mean())
        play, width = None, None
        rms = np.sqrt(np.mean(servo_deflection(th_hat, res.errors, geometry) ** 2, axis=0))
        if getattr(config, "play_terms", False) and np.all(rms > 0):
            width = 0.1 * rms  # a step a tenth of the deflection's spread wide
            play = play_terms(th_hat, res.errors, width, geometry)
        coef = fit_residual(th_hat, r, degree, extra=play)
        G = np.stack(np.meshgrid(g1, g2, indexing="ij"), axis=-1).reshape(-1, 2)
        terms = poly_terms(G, degree)
        if play is not None:
            terms = np.concatenate([terms, play_terms(G, res.errors, width, geometry)], axis=1)
        delta = delta + (terms @ coef).reshape(delta.shape)
        model = CalibratedModel(frames, res.errors, names, g1, g2, delta, {}, geometry=geometry)
        after = float(np.degrees(np.abs(data.theta - model.predict(q01))).mean())
    free = [i for g in GROUPS if g in config.params for i in range(N_ERRORS)[GROUPS[g]]]
    params = []
    for i in free:
        shown, v, unit = _display(names[i], float(res.errors[i]))
        _, s, _ = _display(names[i], float(res.std[i]))
        params.append({"name": shown, "value": v, "std": s, "unit": unit})
    for k, nm in enumerate(("chassis_x", "chassis_y", "chassis_z", "plate_x", "plate_y", "plate_z")):
        params.append({"name": f"frame_{nm}_deg", "value": None, "std": math.degrees(float(res.frame_std_rad[k])),
                       "unit": "deg"})  # fmt: skip
    s = res.singular_values
    info = {
        "model": "general-error-model-v1", "rows": len(data), "fit_rows": len(idx), "fit_rms_rad": res.rms_rad,
        "nfev": res.nfev, "njev": res.njev, "solver": res.message, "prior": config.prior,
        "params": list(config.params), "grid_step_deg": config.grid_step_deg, "seed": config.seed,
        "residual_degree": degree, "train_mae_deg_before_residual": before, "train_mae_deg": after,
        "parameters": params, "singular_values": [float(x) for x in s],
        "identified": int(np.sum(s > 1e-3 * s[0])) if len(s) else 0, "unknowns": len(s),
        "weak_directions": res.weak,
    }  # fmt: skip
    if geometry is not None:
        info["link_angles_deg"] = [math.degrees(a) for a in geometry.as_tuple()]
    info["train_seconds"] = timer() - t0
    return CalibratedModel(frames, res.errors, names, g1, g2, delta, info, geometry=geometry)
