"""One pose of :mod:`spm_mechanism.plants.plant` in plain floats: the simulators' per-frame path.

:func:`spm_mechanism.plants.plant.plate_rotation_with` is vectorised numpy; for one pose its
hundreds of small array operations cost about a millisecond, which the mocap simulator
pays on every frame (300 Hz) while its bus thread waits for the GIL.  This is the same
computation (the spherical closed form, then Gauss-Newton on the passive angles of chain A
for offset lines) on tuples, about 30x cheaper; the tests hold it to the vectorised
result within 1e-12.
"""

from __future__ import annotations

import math
from typing import Any

V = tuple[float, float, float]
M = tuple[V, V, V]


def _dot(a: V, b: V) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: V, b: V) -> V:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _add(a: V, b: V) -> V:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _sub(a: V, b: V) -> V:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _scale(a: V, s: float) -> V:
    return (a[0] * s, a[1] * s, a[2] * s)


def _rot(d: V, angle: float) -> M:
    c, s = math.cos(angle), math.sin(angle)
    k = 1.0 - c
    x, y, z = d
    return ((c + k * x * x, k * x * y - s * z, k * x * z + s * y),
            (k * x * y + s * z, c + k * y * y, k * y * z - s * x),
            (k * x * z - s * y, k * y * z + s * x, c + k * z * z))  # fmt: skip


def _mv(R: M, v: V) -> V:
    return (_dot(R[0], v), _dot(R[1], v), _dot(R[2], v))


def _mm(A: M, B: M) -> M:
    cols = [(B[0][j], B[1][j], B[2][j]) for j in range(3)]
    return tuple(tuple(_dot(A[i], cols[j]) for j in range(3)) for i in range(3))  # type: ignore[return-value]


def _T(A: M) -> M:
    return ((A[0][0], A[1][0], A[2][0]), (A[0][1], A[1][1], A[2][1]), (A[0][2], A[1][2], A[2][2]))


def _unit(v: V) -> V:
    return _scale(v, 1.0 / math.sqrt(_dot(v, v)))


def _frame(p: V, q: V) -> M:
    e1 = _unit(p)
    e2 = _unit(_sub(q, _scale(e1, _dot(q, e1))))
    e3 = _cross(e1, e2)
    return ((e1[0], e2[0], e3[0]), (e1[1], e2[1], e3[1]), (e1[2], e2[2], e3[2]))


def _signed_angle(a: V, b: V, axis: V) -> float:
    return math.atan2(_dot(axis, _cross(a, b)), _dot(a, b) - _dot(a, axis) * _dot(b, axis))


def plate_rotation_one(errors: Any, theta1: float, theta2: float, iterations: int = 30) -> list[list[float]]:
    """The plate rotation (3 x 3 nested lists) of ``errors`` (a ``PlantErrors``) at one pose (rad)."""
    c = errors._cache
    if "fast" not in c:  # plain-float copies, once per errors value
        c["fast"] = ([tuple(float(v) for v in row) for row in c["d"]], [tuple(float(v) for v in row) for row in c["p"]],
                     tuple(tuple(float(v) for v in row) for row in c["ref"]))  # fmt: skip
    d, p, ref = c["fast"]
    t1 = float(theta1) + errors.servo_zero_offsets[0]
    t2 = float(theta2) + errors.servo_zero_offsets[1]
    R1 = _rot(d[0], t1)
    R2 = _rot(d[4], t2)
    a1 = _mv(R1, d[1])
    dB = _mv(R2, d[3])
    c12, c23 = c["c12"], c["c23"]
    g = _dot(a1, dB)
    n = _cross(a1, dB)
    s2 = max(1.0 - g * g, 1e-300)
    ca = (c12 - c23 * g) / s2
    cb = (c23 - c12 * g) / s2
    cc = math.sqrt(max(1.0 - ca * ca - cb * cb - 2.0 * ca * cb * g, 0.0) / s2)
    a2 = _add(_add(_scale(a1, ca), _scale(dB, cb)), _scale(n, cc))
    if not c["offsets"]:
        return [list(r) for r in _mm(_frame(a2, dB), ref)]  # type: ignore[arg-type]
    L = errors.link_radius
    b1 = _signed_angle(d[2], _mv(_T(R1), a2), d[1])
    b2 = _signed_angle(d[3], _mv(_T(_mm(R1, _rot(d[1], b1))), dB), d[2])
    q1 = _sub(_add(_mv(R1, p[1]), p[0]), _mv(R1, p[0]))
    pB = _sub(_add(_mv(R2, p[3]), p[4]), _mv(R2, p[4]))

    def perp(x: V) -> V:
        return _sub(x, _scale(dB, _dot(x, dB)))

    for _ in range(iterations):
        Rc = _mm(R1, _rot(d[1], b1))
        Rp = _mm(Rc, _rot(d[2], b2))
        C0, C1, C2 = _mv(Rc, p[1]), _mv(Rc, d[2]), _mv(Rc, p[2])
        P0, P1, P2 = _mv(Rp, p[2]), _mv(Rp, d[3]), _mv(Rp, p[3])
        q2 = _add(_sub(q1, C0), C2)
        dA = P1
        pA = _add(_sub(q2, P0), P2)
        rd, rp = _sub(dA, dB), _scale(perp(_sub(pA, pB)), 1.0 / L)
        j1d, j1p = _cross(a1, dA), _scale(perp(_cross(a1, _sub(pA, q1))), 1.0 / L)
        j2d, j2p = _cross(C1, dA), _scale(perp(_cross(C1, _sub(pA, q2))), 1.0 / L)
        g11 = _dot(j1d, j1d) + _dot(j1p, j1p)
        g12 = _dot(j1d, j2d) + _dot(j1p, j2p)
        g22 = _dot(j2d, j2d) + _dot(j2p, j2p)
        h1 = _dot(j1d, rd) + _dot(j1p, rp)
        h2 = _dot(j2d, rd) + _dot(j2p, rp)
        det = g11 * g22 - g12 * g12
        det = det if abs(det) > 1e-300 else 1e-300
        s1 = (g22 * h1 - g12 * h2) / det
        s2_ = (g11 * h2 - g12 * h1) / det
        b1, b2 = b1 - s1, b2 - s2_
        if max(abs(s1), abs(s2_)) < 1e-11:
            break
    R = _mm(_mm(R1, _rot(d[1], b1)), _rot(d[2], b2))
    return [list(r) for r in R]
