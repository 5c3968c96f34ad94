"""Kinematics of the laminated 2-DOF spherical parallel manipulator (a spherical five-bar).

Pure numpy (and the shared :mod:`spm_mechanism.kinematics.rotations`), vectorised over leading
array dimensions.  Angles are radians.

Conventions
-----------
* Chassis frame: servo 1 turns about +x (angle ``theta1``), servo 2 about +y
  (``theta2``), z = x cross y, origin O, the point where all five hinge axes meet.
  Rotations are active and right-handed; a link's rotation maps its body coordinates
  into the chassis frame.  Quaternions are Hamilton, scalar first ``(w, x, y, z)``.
* Loop: chassis - crank 1 (on servo 1) - coupler - plate (end-effector) - crank 2
  (on servo 2) - chassis.  Hinge axes: ``u1 = x`` (servo 1); ``w1 = Rx(theta1) z``
  (crank 1 - coupler); ``v = unit(w1 x w2)`` (coupler - plate, the working assembly
  mode); ``w2 = Ry(theta2) x`` (plate - crank 2); ``u2 = y`` (servo 2).  At
  ``theta1 = theta2 = 0``: ``w1 = z``, ``w2 = x``, ``v = y`` and the plate normal
  ``N = w2 x v = +z``.
* The plate frame is ``[w2 | v | N]`` (columns).  It is a function of ``N`` alone: the
  mechanism reaches the 2-parameter family of orientations whose plate x axis lies in
  the chassis x-z plane, ``R = Ry(a) Rx(b)``, i.e. ``R[1, 0] = 0``, or in quaternions
  ``w z + x y = 0``.  Closed form: ``forward = Ry(theta2) Rx(phi)`` with
  ``phi = atan2(sin theta1, cos theta1 cos theta2)``.
* Passive angles ``(beta1, beta2, beta3)``: coupler relative to crank 1 about ``w1``,
  plate relative to coupler about ``v``, plate relative to crank 2 about ``w2``; all
  zero at ``theta1 = theta2 = 0``, where every link's rotation is the identity.  Then
  crank 1 = ``Rx(theta1)``, coupler = ``Rx(theta1) Rz(beta1)``,
  plate = ``Ry(theta2) Rx(beta3)``, crank 2 = ``Ry(theta2)``.
* Working branch: ``|theta1|, |theta2| < pi/2``, which maps one to one onto the open
  hemisphere ``Nz > 0``; it is free of both kinds of singularity (see
  :func:`singularity`).  Each normal with ``Nz != 0`` has two servo solutions
  (``theta2`` and ``theta2 + pi``, same ``theta1``), whose plates differ by a half turn
  about ``N``; normals on the equator are unreachable except ``+-y`` (singular poses).

The paper's equations
---------------------
* Its inverse kinematics ``theta1 = atan(Ny Nz / (Nx^2 + Nz^2))``,
  ``theta2 = atan(Nx / Nz)`` holds here with the opposite sign of ``theta1``:
  :func:`inverse` returns ``theta1 = -atan(Ny Nz / (Nx^2 + Nz^2))``.
* Its printed inverse Jacobian (eq. 1) is not consistent with the mechanism.  The true
  relation (:func:`jacobian`, checked against finite differences in the tests) is
  ``omega = J theta_dot`` with ``J = [phi_1 w2, y + phi_2 w2]``,
  ``phi_1 = cos theta2 / D^2``, ``phi_2 = sin theta1 cos theta1 sin theta2 / D^2``,
  ``D = |w1 x w2|``.  Any row that recovers ``theta1_dot`` from ``omega`` must satisfy
  ``r . J = [1, 0]``; a row with no ``omega_y`` term (as printed) would need both
  ``phi_2 (r . w2) = 0`` and ``phi_1 (r . w2) = 1``, impossible whenever
  ``sin theta1 sin theta2 != 0``; and the printed first and third rows are unit vectors
  for every angle while the true minimal row has norm ``cos theta2`` at ``theta1 = 0``.
  :func:`inverse_jacobian` gives the correct form of eq. 1, whose third row is the
  constraint direction ``(sin theta2, 0, cos theta2)``.

General link angles
-------------------
:class:`Geometry` holds the five link angles ``alpha1..alpha5`` (the angle of each
link's sector between its two hinge lines; chassis, crank 1, coupler, plate, crank 2).
For all right angles (the paper's design) the closed forms are used; otherwise the loop
is closed numerically (batched Newton iterations on ``v``).  With general angles the
directed axes at the zero pose are ``u1 = x``, ``w1 = (-cos a2, 0, sin a2)`` turned by
``Rx(theta1)``, ``u2 = (cos a1, sin a1, 0)``, ``w2 = Rz(a5) (-u2)`` turned about
``u2`` by ``theta2``, and ``v`` at angles ``a3`` from ``w1`` and ``a4`` from ``w2`` with
``det[w1, w2, v] > 0``; the plate frame is ``[w2 | N x w2 | N]``, ``N = unit(w2 x v)``.

>>> import numpy as np
>>> R = forward(0.3, -0.2)
>>> t1, t2 = inverse(R[:, 2])
>>> bool(np.allclose([t1, t2], [0.3, -0.2]))
True
>>> bool(np.allclose(forward(0.0, 0.0), np.eye(3)))
True
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spm_mechanism.kinematics.rotations import axis_angle_to_matrix, quat_from_matrix, quat_to_matrix

Array = NDArray[np.float64]

HALF_PI = 0.5 * math.pi

__all__ = [
    "Geometry",
    "KinematicsError",
    "Singularity",
    "WORKSPACE_LIMIT",
    "axes",
    "forward",
    "inverse",
    "inverse_all",
    "inverse_jacobian",
    "inverse_orientation",
    "jacobian",
    "loop_closure",
    "passive_angles",
    "project",
    "reachable_residual",
    "singularity",
]

#: Servo angles with ``|theta| < WORKSPACE_LIMIT`` (both) form the working branch.
WORKSPACE_LIMIT = HALF_PI


class KinematicsError(ValueError):
    """A pose outside the domain of a kinematic function (one-line message)."""


@dataclass(frozen=True, slots=True)
class Geometry:
    """Link angles of the spherical five-bar (rad): the angle of each link's sector.

    ``alpha1`` chassis (between the servo axes), ``alpha2`` crank 1, ``alpha3`` coupler,
    ``alpha4`` plate, ``alpha5`` crank 2.  The paper uses ``pi/2`` for all five.
    """

    alpha1: float = HALF_PI
    alpha2: float = HALF_PI
    alpha3: float = HALF_PI
    alpha4: float = HALF_PI
    alpha5: float = HALF_PI

    def __post_init__(self) -> None:
        for name in ("alpha1", "alpha2", "alpha3", "alpha4", "alpha5"):
            a = getattr(self, name)
            if not (0.0 < a < math.pi):
                raise KinematicsError(f"link angle {name} = {math.degrees(a):.3f} deg is outside (0, 180) deg")

    @property
    def right_angled(self) -> bool:
        """True when every link angle is 90 degrees (the closed-form fast path)."""
        return all(abs(a - HALF_PI) < 1e-15 for a in self.as_tuple())

    def as_tuple(self) -> tuple[float, float, float, float, float]:
        """``(alpha1, ..., alpha5)``."""
        return (self.alpha1, self.alpha2, self.alpha3, self.alpha4, self.alpha5)


_RIGHT = Geometry()


def _right(geometry: Geometry | None) -> bool:
    return geometry is None or geometry.right_angled


def _unit(v: Array) -> Array:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _trig(theta1: ArrayLike, theta2: ArrayLike) -> tuple[Array, Array, Array, Array]:
    t1, t2 = np.broadcast_arrays(np.asarray(theta1, dtype=float), np.asarray(theta2, dtype=float))
    return np.sin(t1), np.cos(t1), np.sin(t2), np.cos(t2)


# --------------------------------------------------------------------------- axes


def _axes_right(theta1: ArrayLike, theta2: ArrayLike) -> dict[str, Array]:
    s1, c1, s2, c2 = _trig(theta1, theta2)
    z, o = np.zeros_like(s1), np.ones_like(s1)
    w1 = np.stack([z, -s1, c1], -1)
    w2 = np.stack([c2, z, -s2], -1)
    n = np.stack([s1 * s2, c1 * c2, s1 * c2], -1)
    d = np.sqrt(s1 * s1 + (c1 * c2) ** 2)[..., None]
    with np.errstate(invalid="ignore", divide="ignore"):
        v = n / d
    return {"u1": np.stack([o, z, z], -1), "w1": w1, "v": v, "w2": w2, "u2": np.stack([z, o, z], -1)}


def loop_closure(theta1: ArrayLike, theta2: ArrayLike, g: Geometry, iterations: int = 50) -> dict[str, Array]:
    """Hinge axes for any link angles by numerical loop closure (batched Newton on ``v``).

    The general case behind :func:`axes`; for right angles it must agree with the closed
    form (tested).  Raises :class:`KinematicsError` where the loop cannot close.

    >>> ax = loop_closure(0.3, 0.2, Geometry())
    >>> bool(np.allclose(ax["v"], axes(0.3, 0.2)["v"]))
    True
    """
    a1, a2, a3, a4, a5 = g.as_tuple()
    t1, t2 = np.broadcast_arrays(np.asarray(theta1, dtype=float), np.asarray(theta2, dtype=float))
    u1 = np.array([1.0, 0.0, 0.0])
    u2 = np.array([math.cos(a1), math.sin(a1), 0.0])
    w1_0 = np.array([-math.cos(a2), 0.0, math.sin(a2)])
    w2_0 = axis_angle_to_matrix([0.0, 0.0, 1.0], a5) @ -u2
    w1 = np.einsum("...ij,j->...i", axis_angle_to_matrix(u1, t1), w1_0)
    w2 = np.einsum("...ij,j->...i", axis_angle_to_matrix(u2, t2), w2_0)
    # Loop closure: v on the unit sphere at angle a3 from w1 and a4 from w2 (the
    # intersection of two cones), by Newton's method from the right-angle solution.
    c3, c4 = math.cos(a3), math.cos(a4)
    n = np.cross(w1, w2)
    v = _unit(n + c3 * w1 + c4 * w2)
    for _ in range(iterations):
        F = np.stack([np.sum(v * w1, -1) - c3, np.sum(v * w2, -1) - c4, 0.5 * (np.sum(v * v, -1) - 1.0)], -1)
        Jm = np.stack([w1, w2, v], -2)
        step = np.linalg.solve(Jm, F[..., None])[..., 0]
        v = v - step
        if np.max(np.abs(step), initial=0.0) < 1e-15:
            break
    F = np.stack([np.sum(v * w1, -1) - c3, np.sum(v * w2, -1) - c4, np.sum(v * v, -1) - 1.0], -1)
    bad = ~(np.max(np.abs(F), axis=-1) < 1e-10) | (np.sum(np.cross(w1, w2) * v, -1) <= 0.0)
    if np.any(bad):
        i = np.unravel_index(np.argmax(bad), bad.shape)
        raise KinematicsError(
            f"loop does not close at theta1 = {math.degrees(float(t1[i])):.3f} deg, "
            f"theta2 = {math.degrees(float(t2[i])):.3f} deg for link angles "
            f"{[round(math.degrees(a), 3) for a in g.as_tuple()]} deg ({int(np.sum(bad))} poses)"
        )
    shape = v.shape
    return {"u1": np.broadcast_to(u1, shape), "w1": w1, "v": v, "w2": w2, "u2": np.broadcast_to(u2, shape)}


def axes(theta1: ArrayLike, theta2: ArrayLike, geometry: Geometry | None = None) -> dict[str, Array]:
    """Unit hinge axes ``u1, w1, v, w2, u2`` (..., 3) in the chassis frame.

    >>> ax = axes(0.0, 0.0)
    >>> [ax[k].tolist() for k in ("w1", "v", "w2")]
    [[0.0, -0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, -0.0]]
    """
    if _right(geometry):
        return _axes_right(theta1, theta2)
    return loop_closure(theta1, theta2, geometry)  # type: ignore[arg-type]


def _plate_frame(w2: Array, v: Array) -> Array:
    n = _unit(np.cross(w2, v))
    y = np.cross(n, w2)
    return np.stack([w2, y, n], -1)


# --------------------------------------------------------------------------- forward


def forward(theta1: ArrayLike, theta2: ArrayLike, geometry: Geometry | None = None) -> Array:
    """Plate orientation ``R`` (..., 3, 3) for servo angles (rad).

    Columns are the plate frame ``[w2 | v | N]``.  Closed form for right-angled links,
    numerical loop closure otherwise.

    >>> R = forward(0.0, 0.5)
    >>> bool(np.allclose(R[:, 0], [np.cos(0.5), 0.0, -np.sin(0.5)]))
    True
    """
    if not _right(geometry):
        ax = loop_closure(theta1, theta2, geometry)  # type: ignore[arg-type]
        return _plate_frame(ax["w2"], ax["v"])
    if np.ndim(theta1) == 0 and np.ndim(theta2) == 0:
        # Scalar fast path: math is ~10x cheaper than numpy on single numbers.
        t1, t2 = float(theta1), float(theta2)
        s1, c1, s2, c2 = math.sin(t1), math.cos(t1), math.sin(t2), math.cos(t2)
        d = math.sqrt(s1 * s1 + c1 * c1 * c2 * c2)
        sb, cb = s1 / d, c1 * c2 / d
        return np.array([[c2, s2 * sb, s2 * cb], [0.0, cb, -sb], [-s2, c2 * sb, c2 * cb]])
    s1, c1, s2, c2 = _trig(theta1, theta2)
    d = np.sqrt(s1 * s1 + (c1 * c2) ** 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        sb, cb = s1 / d, c1 * c2 / d
    R = np.empty(s1.shape + (3, 3))
    R[..., 0, 0] = c2
    R[..., 0, 1] = s2 * sb
    R[..., 0, 2] = s2 * cb
    R[..., 1, 0] = 0.0
    R[..., 1, 1] = cb
    R[..., 1, 2] = -sb
    R[..., 2, 0] = -s2
    R[..., 2, 1] = c2 * sb
    R[..., 2, 2] = c2 * cb
    return R


def _signed_angle(a: Array, b: Array, axis: Array) -> Array:
    """Angle turning ``a`` into ``b`` about ``axis`` (components normal to it)."""
    along = np.sum(a * axis, -1) * np.sum(b * axis, -1)
    return np.arctan2(np.sum(axis * np.cross(a, b), -1), np.sum(a * b, -1) - along)


def passive_angles(theta1: ArrayLike, theta2: ArrayLike, geometry: Geometry | None = None) -> Array:
    """Passive hinge angles ``(beta1, beta2, beta3)`` (..., 3), rad; zero at the zero pose.

    ``beta1``: coupler relative to crank 1 about ``w1``; ``beta2``: plate relative to the
    coupler about ``v``; ``beta3``: plate relative to crank 2 about ``w2``.

    >>> passive_angles(0.0, 0.0).tolist()
    [0.0, 0.0, 0.0]
    """
    if _right(geometry):
        s1, c1, s2, c2 = _trig(theta1, theta2)
        d = np.sqrt(s1 * s1 + (c1 * c2) ** 2)
        return np.stack([np.arctan2(0.0 - s1 * s2, c2), np.arctan2(c1 * s2, d), np.arctan2(s1, c1 * c2)], -1)
    g: Geometry = geometry  # type: ignore[assignment]
    ax = loop_closure(theta1, theta2, g)
    home = loop_closure(0.0, 0.0, g)
    t1, t2 = np.broadcast_arrays(np.asarray(theta1, dtype=float), np.asarray(theta2, dtype=float))
    Rc1 = axis_angle_to_matrix(home["u1"], t1)
    Rc2 = axis_angle_to_matrix(home["u2"], t2)
    # Coupler: maps (w1_0, v_0) to (w1, v); crank 1 maps w1_0 to w1, so beta1 turns
    # Rc1 v_0 into v about w1.
    b1 = _signed_angle(np.einsum("...ij,j->...i", Rc1, home["v"]), ax["v"], ax["w1"])
    Rco = _frame_map(home["w1"], home["v"], ax["w1"], ax["v"])
    b2 = _signed_angle(np.einsum("...ij,j->...i", Rco, home["w2"]), ax["w2"], ax["v"])
    b3 = _signed_angle(np.einsum("...ij,j->...i", Rc2, home["v"]), ax["v"], ax["w2"])
    return np.stack([b1, b2, b3], -1)


def _frame_map(a0: Array, b0: Array, a: Array, b: Array) -> Array:
    """The rotation taking the pair ``(a0, b0)`` onto ``(a, b)`` (same angle between them)."""

    def frame(p: Array, q: Array) -> Array:
        e1 = _unit(p)
        e2 = _unit(q - np.sum(q * e1, -1, keepdims=True) * e1)
        return np.stack([e1, e2, np.cross(e1, e2)], -1)

    F0 = frame(np.asarray(a0, dtype=float), np.asarray(b0, dtype=float))
    F = frame(a, b)
    return F @ np.swapaxes(F0, -1, -2)


# --------------------------------------------------------------------------- inverse


def _normal(normal: ArrayLike) -> Array:
    n = np.asarray(normal, dtype=float)
    if n.shape[-1:] != (3,):
        raise KinematicsError(f"a normal needs 3 components, got shape {n.shape}")
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    bad = ~(norm[..., 0] > 1e-12) | ~np.all(np.isfinite(n), axis=-1)
    if np.any(bad):
        i = np.unravel_index(np.argmax(bad), bad.shape)
        raise KinematicsError(f"normal {n[i].tolist()} has zero or non-finite length ({int(np.sum(bad))} normals)")
    return n / norm


def inverse(normal: ArrayLike, geometry: Geometry | None = None, start: ArrayLike | None = None) -> tuple[Array, Array]:
    """Servo angles ``(theta1, theta2)`` of the working branch for plate normals (..., 3).

    The working branch is ``|theta1|, |theta2| < pi/2``, the hemisphere ``Nz > 0``; a
    normal with ``Nz <= 0`` raises :class:`KinematicsError`.  The normal need not be unit.
    Other link angles than right angles (``geometry``): :func:`_inverse_general`, from
    servo angles ``start`` (..., 2) near the answer when given.

    >>> t1, t2 = inverse([0.0, 0.0, 1.0])
    >>> float(t1), float(t2)
    (0.0, 0.0)
    """
    if not _right(geometry):
        return _inverse_general(normal, geometry, start=start)  # type: ignore[arg-type]
    if isinstance(normal, (list, tuple, np.ndarray)) and np.shape(normal) == (3,):
        # Single-normal fast path in plain floats (the control loop's case).
        x, y, z = (float(c) for c in normal)
        norm = math.sqrt(x * x + y * y + z * z)
        if norm > 1e-12 and z / norm > 0.0:
            x, y, z = x / norm, y / norm, z / norm
            return np.float64(math.atan2(0.0 - y * z, x * x + z * z)), np.float64(math.atan2(x, z))
    n = _normal(normal)
    nx, ny, nz = n[..., 0], n[..., 1], n[..., 2]
    if np.any(~(nz > 0.0)):
        bad = ~(nz > 0.0)
        i = np.unravel_index(np.argmax(bad), bad.shape)
        raise KinematicsError(
            f"normal {np.round(n[i], 6).tolist()} has Nz <= 0: outside the working branch "
            f"({int(np.sum(bad))} of {bad.size} normals)"
        )
    # theta2 = atan(Nx / Nz); tan(theta1) = -Ny Nz / (Nx^2 + Nz^2) (the paper's, sign flipped).
    return np.arctan2(0.0 - ny * nz, nx * nx + nz * nz), np.arctan2(nx, nz)


@functools.cache
def _coarse_normals(g: Geometry) -> tuple[Array, Array]:
    """Servo angles (n, 2) every 2.5 degrees and their plate normals (n, 3): where Newton starts.

    The square shrinks from +-85 degrees until the loop closes all over it.
    """
    for limit in (85.0, 80.0, 75.0, 70.0, 65.0, 60.0, 55.0, 50.0, 45.0, 40.0, 30.0, 20.0):
        a = np.radians(np.arange(-limit, limit + 1e-9, 2.5))
        t1, t2 = (x.ravel() for x in np.meshgrid(a, a, indexing="ij"))
        try:
            return np.stack([t1, t2], -1), forward(t1, t2, g)[:, :, 2]
        except KinematicsError:
            continue
    return np.zeros((1, 2)), forward(np.zeros(1), np.zeros(1), g)[:, :, 2]


def _inverse_general(normal: ArrayLike, g: Geometry, iterations: int = 40, start: ArrayLike | None = None) -> tuple[Array, Array]:
    """The working-branch inverse for any link angles: Gauss-Newton on the normal.

    Starts from ``start`` or else the nearest normal of a coarse servo grid (:func:`_coarse_normals`),
    steps of at most 0.2 rad, the normal's change ``(J e_i) x N`` from :func:`jacobian`.  Raises :class:`KinematicsError`
    where it does not converge (a normal the design does not reach) or the loop does not
    close on the way.

    >>> g = Geometry(alpha2=1.4, alpha5=1.4)
    >>> t1, t2 = inverse(forward(0.5, -0.3, g)[:, 2], g)
    >>> bool(np.allclose([t1, t2], [0.5, -0.3]))
    True
    """
    want = _normal(normal)
    shape = want.shape[:-1]
    want = want.reshape(-1, 3)
    if start is not None:
        t = np.array(start, dtype=float).reshape(-1, 2)
    else:
        grid, normals = _coarse_normals(g)
        t = grid[np.argmax(want @ normals.T, axis=-1)].copy()
    for _ in range(iterations):
        n = forward(t[:, 0], t[:, 1], g)[..., :, 2]
        J = jacobian(t[:, 0], t[:, 1], g)
        A = np.stack([np.cross(J[..., 0], n), np.cross(J[..., 1], n)], -1)  # (N, 3, 2): dn / dtheta
        r = want - n
        AtA = np.swapaxes(A, -1, -2) @ A
        step = np.linalg.solve(AtA + 1e-12 * np.eye(2), (np.swapaxes(A, -1, -2) @ r[..., None]))[..., 0]
        big = np.max(np.abs(step), axis=-1, keepdims=True)
        t = np.clip(t + step * np.minimum(1.0, 0.2 / np.maximum(big, 1e-300)), -WORKSPACE_LIMIT + 1e-6, WORKSPACE_LIMIT - 1e-6)
        if float(np.max(big, initial=0.0)) < 1e-13:
            break
    miss = np.linalg.norm(forward(t[:, 0], t[:, 1], g)[..., :, 2] - want, axis=-1)
    if np.any(~(miss < 1e-9)):
        i = int(np.argmax(~(miss < 1e-9)))
        raise KinematicsError(
            f"normal {np.round(want[i], 6).tolist()} is not reached by link angles "
            f"{[round(math.degrees(a), 3) for a in g.as_tuple()]} deg on the working branch ({int(np.sum(~(miss < 1e-9)))} normals)"
        )
    return t[:, 0].reshape(shape), t[:, 1].reshape(shape)


def inverse_all(normal: ArrayLike) -> tuple[Array, Array]:
    """Every servo solution for plate normals (..., 3): arrays (..., 2), branch last.

    Branch 0 has ``|theta2| < pi/2`` (for ``Nz > 0`` it is :func:`inverse`), branch 1 is
    ``theta2 + pi`` (wrapped to ``(-pi, pi]``) with the same ``theta1``; their plates
    differ by a half turn about the normal.  Normals on the equator (``Nz = 0``) are
    unreachable except ``+-y``, a singular pose; they raise :class:`KinematicsError`.

    >>> t1, t2 = inverse_all([0.0, 0.0, -1.0])
    >>> np.round(np.degrees(t1), 6).tolist(), np.round(np.degrees(t2), 6).tolist()
    ([180.0, 180.0], [0.0, 180.0])
    """
    n = _normal(normal)
    nx, ny, nz = n[..., 0], n[..., 1], n[..., 2]
    if np.any(~(np.abs(nz) > 1e-12)):
        bad = ~(np.abs(nz) > 1e-12)
        i = np.unravel_index(np.argmax(bad), bad.shape)
        raise KinematicsError(
            f"normal {np.round(n[i], 6).tolist()} lies on the equator Nz = 0: unreachable "
            f"(only +-y is, at a singular pose)"
        )
    t2 = np.arctan(nx / nz) + 0.0
    t1 = np.arctan2(0.0 - ny, (nx * nx + nz * nz) / nz)
    t1 = np.where(t1 <= -math.pi, t1 + 2.0 * math.pi, t1)  # (-pi, pi]
    t2b = np.where(t2 > 0.0, t2 - math.pi, t2 + math.pi)
    return np.stack([t1, t1], -1), np.stack([t2, t2b], -1)


# --------------------------------------------------------------------------- orientations


def _as_quat(q_or_R: ArrayLike) -> tuple[Array, bool]:
    a = np.asarray(q_or_R, dtype=float)
    if a.shape[-2:] == (3, 3):
        return quat_from_matrix(a), True
    if a.shape[-1:] == (4,):
        norm = np.linalg.norm(a, axis=-1, keepdims=True)
        if np.any(~(norm > 1e-12)):
            raise KinematicsError("quaternion has zero (or non-finite) length")
        return a / norm, False
    raise KinematicsError(f"expected quaternions (..., 4) or rotation matrices (..., 3, 3), got shape {a.shape}")


def reachable_residual(q_or_R: ArrayLike) -> Array:
    """Distance from the reachable set: ``|R[1, 0]|``, the plate x axis's y component.

    >>> float(reachable_residual(forward(0.4, 0.7)))
    0.0
    """
    a = np.asarray(q_or_R, dtype=float)
    R = a if a.shape[-2:] == (3, 3) else quat_to_matrix(a)
    return np.abs(R[..., 1, 0])


def _quat_ab(a: Array, b: Array) -> Array:
    """Quaternion of ``Ry(a) Rx(b)``."""
    ca, sa, cb, sb = np.cos(0.5 * a), np.sin(0.5 * a), np.cos(0.5 * b), np.sin(0.5 * b)
    return np.stack([ca * cb, ca * sb, sa * cb, -sa * sb], -1)


def project(q_or_R: ArrayLike, method: Literal["normal", "geodesic"] = "normal") -> Array:
    """Nearest reachable orientation to desired ones (quaternions or matrices, same kind back).

    Reachable orientations are ``Ry(a) Rx(b)``; in quaternions ``(w, x, y, z) =
    (ca cb, ca sb, sa cb, -sa sb)`` (half angles), i.e. the matrix ``[[w, x], [y, -z]]``
    has rank one.

    ``method="normal"`` keeps the plate normal exactly and picks, of the two reachable
    orientations with that normal, the one nearer in rotation angle.  ``"geodesic"``
    minimises the rotation angle: the top singular pair of ``[[w, x], [y, -z]]``.
    Only for right-angled links.

    >>> q = np.array([0.9, 0.1, 0.2, 0.3])
    >>> p = project(q, "geodesic")
    >>> bool(np.allclose(project(p, "geodesic"), p)), float(reachable_residual(p)) < 1e-12
    (True, True)
    """
    q, was_matrix = _as_quat(q_or_R)
    w, x, y, z = np.moveaxis(q, -1, 0)
    if method == "geodesic":
        M = np.stack([np.stack([w, x], -1), np.stack([y, -z], -1)], -2)
        U, _, Vt = np.linalg.svd(M)
        ua, vb = U[..., :, 0], Vt[..., 0, :]
        # q = (ua0 vb0, ua0 vb1, ua1 vb0, -ua1 vb1); the sign of (ua, vb) pairs cancels.
        p = np.stack([ua[..., 0] * vb[..., 0], ua[..., 0] * vb[..., 1], ua[..., 1] * vb[..., 0],
                      -ua[..., 1] * vb[..., 1]], -1)  # fmt: skip
    elif method == "normal":
        R = quat_to_matrix(q)
        n = R[..., :, 2]
        b = np.arcsin(np.clip(-n[..., 1], -1.0, 1.0))
        a = np.arctan2(n[..., 0], n[..., 2])
        p1 = _quat_ab(a, b)
        p2 = _quat_ab(a + math.pi, math.pi - b)
        d1 = np.abs(np.sum(p1 * q, -1))
        d2 = np.abs(np.sum(p2 * q, -1))
        p = np.where((d1 >= d2)[..., None], p1, p2)
        # N = +-y leaves a undetermined: there the geodesic projection keeps N too.
        polar = (n[..., 0] ** 2 + n[..., 2] ** 2) < 1e-20
        if np.any(polar):
            p = np.where(polar[..., None], project(q, "geodesic"), p)
    else:
        raise KinematicsError(f"unknown projection method {method!r} (use 'normal' or 'geodesic')")
    return quat_to_matrix(p) if was_matrix else p


def inverse_orientation(q: ArrayLike, method: Literal["normal", "geodesic"] = "normal") -> tuple[Array, Array]:
    """Servo angles that best reach desired orientations (quaternions or matrices).

    The orientation is first :func:`project`-ed onto the reachable set, whose elements
    each have exactly one servo solution in ``(-pi, pi]^2``; orientations near the zero
    pose give the working branch.

    >>> t1, t2 = inverse_orientation(forward(-0.6, 0.25))
    >>> bool(np.allclose([t1, t2], [-0.6, 0.25]))
    True
    """
    R = quat_to_matrix(project(q, method)) if np.asarray(q).shape[-2:] != (3, 3) else project(q, method)
    # R = Ry(theta2) Rx(phi): theta2 from the plate x axis (c2, 0, -s2), phi from row 1.
    t2 = np.arctan2(-R[..., 2, 0], R[..., 0, 0])
    phi = np.arctan2(-R[..., 1, 2], R[..., 1, 1])
    c2 = np.cos(t2)
    # (sin theta1, cos theta1 cos theta2) is a positive multiple of (sin phi, cos phi).
    t1 = np.arctan2(np.abs(c2) * np.sin(phi), np.sign(c2) * np.cos(phi))
    return t1, t2


# --------------------------------------------------------------------------- velocities


def _jacobian_general(theta1: ArrayLike, theta2: ArrayLike, g: Geometry | None) -> Array:
    ax = axes(theta1, theta2, g)
    u1, w1, v, w2, u2 = ax["u1"], ax["w1"], ax["v"], ax["w2"], ax["u2"]
    # Leg 2: omega = th2' u2 + l w2; coupler: omega_c = th1' u1 + m w1; v is common to
    # coupler and plate, so omega - omega_c = n v.  Solve [w2, -w1, -v] (l, m, n) = th1' u1 - th2' u2.
    A = np.stack([w2, -w1, -v], -1)
    rhs = np.stack([u1, -u2], -1)
    sol = np.linalg.solve(A, rhs)  # (..., 3, 2): rows l, m, n
    lam = sol[..., 0, :]
    J = w2[..., :, None] * lam[..., None, :]
    J[..., :, 1] += u2
    return J


def jacobian(theta1: ArrayLike, theta2: ArrayLike, geometry: Geometry | None = None) -> Array:
    """Plate angular velocity Jacobian ``J`` (..., 3, 2): ``omega = J @ [theta1_dot, theta2_dot]``.

    ``omega`` is in the chassis frame.  Right-angled closed form
    ``J = [phi_1 w2, y + phi_2 w2]`` (see the module docstring); general link angles by
    the velocity loop closure.

    >>> bool(np.allclose(jacobian(0.0, 0.0), [[1, 0], [0, 1], [0, 0]]))
    True
    """
    if not _right(geometry):
        return _jacobian_general(theta1, theta2, geometry)
    s1, c1, s2, c2 = _trig(theta1, theta2)
    d2 = s1 * s1 + (c1 * c2) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        p1, p2 = c2 / d2, s1 * c1 * s2 / d2
    J = np.zeros(s1.shape + (3, 2))
    J[..., 0, 0], J[..., 2, 0] = p1 * c2, -p1 * s2
    J[..., 0, 1], J[..., 1, 1], J[..., 2, 1] = p2 * c2, 1.0, -p2 * s2
    return J


def inverse_jacobian(theta1: ArrayLike, theta2: ArrayLike) -> Array:
    """The paper's eq. 1 done right: ``M`` (..., 3, 3) with ``[theta1_dot, theta2_dot, 0] = M @ omega``.

    Valid for every ``omega`` the mechanism can produce (``M @ J = [[1, 0], [0, 1], [0, 0]]``);
    the third row is the constraint direction ``(sin theta2, 0, cos theta2)``.  Right-angled
    links only; singular at ``cos theta2 = 0``.

    >>> bool(np.allclose(inverse_jacobian(0.2, 0.3) @ jacobian(0.2, 0.3), [[1, 0], [0, 1], [0, 0]]))
    True
    """
    s1, c1, s2, c2 = _trig(theta1, theta2)
    d2 = s1 * s1 + (c1 * c2) ** 2
    M = np.zeros(s1.shape + (3, 3))
    with np.errstate(invalid="ignore", divide="ignore"):
        k = d2 / c2
        M[..., 0, 0], M[..., 0, 1], M[..., 0, 2] = k * c2, -s1 * c1 * s2 / c2, -k * s2
    M[..., 1, 1] = 1.0
    M[..., 2, 0], M[..., 2, 2] = s2, c2
    return M


@dataclass(frozen=True, slots=True)
class Singularity:
    """Singularity measures, each in ``[0, 1]`` and zero exactly at a singularity.

    Attributes
    ----------
    serial:
        Inverse-kinematic (type 1) measure ``|det[u1, w1, v]|``: zero when crank 1 and
        the coupler are stretched or folded in one plane, so servo 1 cannot move the
        plate (``J`` loses rank; for right angles ``|cos theta2| / D``).  The other leg's
        coplanarity ``det[u2, w2, v]`` stops ``v`` but not the plate, so it is no
        singularity of the plate orientation.
    parallel:
        Direct-kinematic (type 2) measure ``|det[w1, v, w2]|``: zero when the loop's
        passive axes are coplanar (for right angles ``w1 || w2``, ``D = 0``), where the
        passive joints are undetermined and the plate gains an uncontrolled motion.
    """

    serial: Array
    parallel: Array

    @property
    def minimum(self) -> Array:
        """The smaller of the two measures."""
        return np.minimum(self.serial, self.parallel)

    def free(self, tol: float = 1e-6) -> Array:
        """True where both measures exceed ``tol`` (the pose is singularity free)."""
        return (self.serial > tol) & (self.parallel > tol)


def singularity(theta1: ArrayLike, theta2: ArrayLike, geometry: Geometry | None = None) -> Singularity:
    """Both singularity measures at servo angles.

    With right-angled links ``D^2 = sin^2 theta1 + cos^2 theta1 cos^2 theta2`` and the
    measures are ``serial = |cos theta2| / D`` and ``parallel = D``.  In the working
    branch ``|theta1|, |theta2| < pi/2`` both are positive (``D >= cos theta1 cos theta2``),
    so the whole open hemisphere ``Nz > 0`` is singularity free, the paper's point about
    ``alpha1 = pi/2``.

    >>> s = singularity(0.0, 0.0)
    >>> float(s.serial), float(s.parallel)
    (1.0, 1.0)
    """
    if _right(geometry):
        s1, c1, s2, c2 = _trig(theta1, theta2)
        d = np.sqrt(s1 * s1 + (c1 * c2) ** 2)
        with np.errstate(invalid="ignore", divide="ignore"):
            serial = np.where(d > 0.0, np.abs(c2) / np.where(d > 0.0, d, 1.0), 0.0)
        return Singularity(serial=serial, parallel=d)
    ax = axes(theta1, theta2, geometry)
    det = lambda a, b, c: np.abs(np.sum(a * np.cross(b, c), -1))  # noqa: E731
    return Singularity(serial=det(ax["u1"], ax["w1"], ax["v"]), parallel=det(ax["w1"], ax["v"], ax["w2"]))
