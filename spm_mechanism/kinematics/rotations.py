"""Rotation helpers, pure numpy, vectorised over leading dimensions.

Conventions: rotations are active and right-handed; a rotation matrix maps body
coordinates into the parent frame.  Quaternions are Hamilton, scalar first
``(w, x, y, z)``.  ``q`` and ``-q`` are the same rotation; :func:`canonical`
picks ``w >= 0`` so features never depend on the sign a sensor happens to send.

>>> import numpy as np
>>> q = quat_from_axis_angle([0, 0, 1], np.pi / 2)
>>> np.allclose(quat_to_matrix(q) @ [1, 0, 0], [0, 1, 0])
True
>>> np.allclose(quat_from_matrix(quat_to_matrix(q)), q)
True
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def rot_x(angle: ArrayLike) -> Array:
    """Rotation about +x by ``angle`` (rad), shape ``(..., 3, 3)``."""
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def rot_y(angle: ArrayLike) -> Array:
    """Rotation about +y by ``angle`` (rad), shape ``(..., 3, 3)``."""
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def rot_z(angle: ArrayLike) -> Array:
    """Rotation about +z by ``angle`` (rad), shape ``(..., 3, 3)``."""
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def axis_angle_to_matrix(axis: ArrayLike, angle: ArrayLike) -> Array:
    """Rodrigues' formula: rotation by ``angle`` about unit ``axis`` (..., 3)."""
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k, axis=-1, keepdims=True)
    a = np.asarray(angle, dtype=float)[..., None, None]
    kx, ky, kz = k[..., 0], k[..., 1], k[..., 2]
    zero = np.zeros_like(kx)
    K = np.stack(
        [np.stack([zero, -kz, ky], -1), np.stack([kz, zero, -kx], -1), np.stack([-ky, kx, zero], -1)], -2
    )
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + np.sin(a) * K + (1.0 - np.cos(a)) * (K @ K)


def rotation_about(axis: ArrayLike, angle: ArrayLike) -> Array:
    """Rotations (..., 3, 3) by ``angle`` (...) about unit ``axis`` (..., 3), broadcast, entry by entry.

    :func:`axis_angle_to_matrix` for an axis already of unit length, without normalising it
    or forming ``K @ K``: the calibration's forward model calls it for every hinge of every
    sample at each least-squares step.

    >>> bool(np.allclose(rotation_about([0.0, 0.0, 1.0], 0.3), rot_z(0.3)))
    True
    """
    axis = np.asarray(axis)
    c, s = np.cos(angle), np.sin(angle)
    t = 1.0 - c
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    out = np.empty(np.broadcast_shapes(x.shape, c.shape) + (3, 3))
    xs, ys, zs, xt, yt = x * s, y * s, z * s, x * t, y * t
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = c + x * xt, y * xt - zs, z * xt + ys
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2] = y * xt + zs, c + y * yt, z * yt - xs
    out[..., 2, 0], out[..., 2, 1], out[..., 2, 2] = z * xt - ys, z * yt + xs, c + z * z * t
    return out


def matrix_from_rotvec(rv: Array) -> Array:
    """Rotations (..., 3, 3) of rotation vectors ``rv`` (..., 3) (angle times unit axis; zero: identity).

    >>> bool(np.allclose(matrix_from_rotvec(np.array([0.0, 0.2, 0.0])), rot_y(0.2)))
    True
    >>> bool(np.array_equal(matrix_from_rotvec(np.zeros(3)), np.eye(3)))
    True
    """
    ang = np.linalg.norm(rv, axis=-1)
    axis = np.where(ang[..., None] > 0, rv / np.where(ang > 0, ang, 1.0)[..., None], np.array([1.0, 0.0, 0.0]))
    return rotation_about(axis, ang)


def quat_from_axis_angle(axis: ArrayLike, angle: ArrayLike) -> Array:
    """Unit quaternion ``(w, x, y, z)`` for a rotation by ``angle`` about ``axis``."""
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(angle, dtype=float)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * k], axis=-1)


def quat_mul(p: ArrayLike, q: ArrayLike) -> Array:
    """Hamilton product ``p * q`` (apply ``q`` first, then ``p``)."""
    p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def quat_conj(q: ArrayLike) -> Array:
    """Conjugate (the inverse of a unit quaternion)."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q: ArrayLike) -> Array:
    """Scale to unit length."""
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def canonical(q: ArrayLike) -> Array:
    """The sign-canonical form of ``q``: ``w >= 0`` (ties broken on x, y, z in turn).

    >>> canonical([-1.0, 0.0, 0.0, 0.0]).tolist()
    [1.0, -0.0, -0.0, -0.0]
    """
    q = np.asarray(q, dtype=float)
    sign = np.ones(q.shape[:-1])
    undecided = np.ones(q.shape[:-1], dtype=bool)
    for i in range(4):
        c = q[..., i]
        decide = undecided & (np.abs(c) > 1e-12)
        sign = np.where(decide & (c < 0), -1.0, sign)
        undecided &= ~decide
    return q * sign[..., None]


def quat_to_matrix(q: ArrayLike) -> Array:
    """Rotation matrix ``(..., 3, 3)`` of a (not necessarily unit) quaternion."""
    w, x, y, z = np.moveaxis(quat_normalize(q), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def quat_from_matrix(R: ArrayLike) -> Array:
    """Unit quaternion (canonical sign, ``w >= 0``) of rotation matrices ``(..., 3, 3)``.

    Uses the largest-pivot branch per element, so it is accurate everywhere.
    """
    R = np.asarray(R, dtype=float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    trace = m00 + m11 + m22
    cand = np.stack(
        [
            np.stack([1 + trace, R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1),
            np.stack([R[..., 2, 1] - R[..., 1, 2], 1 + m00 - m11 - m22, R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0]], -1),
            np.stack([R[..., 0, 2] - R[..., 2, 0], R[..., 0, 1] + R[..., 1, 0], 1 - m00 + m11 - m22, R[..., 1, 2] + R[..., 2, 1]], -1),
            np.stack([R[..., 1, 0] - R[..., 0, 1], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1], 1 - m00 - m11 + m22], -1),
        ],
        axis=-2,
    )
    pivot = np.argmax(np.stack([trace, m00, m11, m22], -1), axis=-1)
    q = np.take_along_axis(cand, pivot[..., None, None], axis=-2)[..., 0, :]
    return canonical(quat_normalize(q))


def quat_angle(p: ArrayLike, q: ArrayLike) -> Array:
    """Rotation angle (rad, in ``[0, pi]``) between two orientations, sign-independent."""
    d = np.abs(np.sum(quat_normalize(p) * quat_normalize(q), axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def quat_rotate(q: ArrayLike, v: ArrayLike) -> Array:
    """Rotate vectors ``v`` (..., 3) by unit quaternions ``q``."""
    return np.einsum("...ij,...j->...i", quat_to_matrix(q), np.asarray(v, dtype=float))
