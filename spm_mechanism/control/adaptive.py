"""The closed loop's adaptive term: the model's error in servo space, learnt per pose by recursive least squares.

A payload of ``m`` (plate frame, times its weight) under gravity ``g`` (unit vector,
chassis frame) puts the torque ``tau = (P m) x g`` on the plate; a disturbance adds a
torque ``tau_d``.  Through the servos' stiffness and the links' and flexures' compliance
the plate turns by ``delta = (c I + k J J^T) tau`` (the compliance model of
:mod:`spm_mechanism.identification.calibrate` and :mod:`spm_mechanism.sim.payload`), which the model's
inverse reads as the servo-space error

    d = theta_servo - model^-1(Q01_measured) = -J^+ delta
      = (c J^+ + k J^T) ([g]x P m - tau_d)

linear in the unknowns ``c m``, ``k m``, ``c tau_d``, ``k tau_d`` (3 each) and a constant
offset per servo (2): 14 numbers, whose regressors are the pose's ``P``, ``J`` and the
gravity direction.  Recursive least squares with forgetting learns them from every mocap
frame, and the loop evaluates ``d`` at the pose it is about to command, so the correction
does not lag a fast trajectory the way a low-passed offset does; the gravity regressors
carry what one part of the workspace taught to another.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

N_PARAMS = 14


def _jacobian(t1: float, t2: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """The columns of :func:`spm_mechanism.kinematics.five_bar.jacobian` (right-angled links) as plain floats."""
    s1, c1, s2, c2 = math.sin(t1), math.cos(t1), math.sin(t2), math.cos(t2)
    d2 = s1 * s1 + (c1 * c2) ** 2
    p1, p2 = c2 / d2, s1 * c1 * s2 / d2
    return (p1 * c2, 0.0, -p1 * s2), (p2 * c2, 1.0, -p2 * s2)


def pinv_jacobian(a: Sequence[float], b: Sequence[float]) -> tuple[list[float], list[float]]:
    """The rows of ``J^+ = (J^T J)^-1 J^T`` for a Jacobian with columns ``a``, ``b``."""
    aa = a[0] * a[0] + a[1] * a[1] + a[2] * a[2]
    ab = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    bb = b[0] * b[0] + b[1] * b[1] + b[2] * b[2]
    det = aa * bb - ab * ab
    return [(bb * a[i] - ab * b[i]) / det for i in range(3)], [(aa * b[i] - ab * a[i]) / det for i in range(3)]


def servo_error(theta: Sequence[float], qd: Sequence[float], qm: Sequence[float]) -> tuple[float, float]:
    """``J^+ log(P_d P_m^T)`` (rad per servo) at servo angles ``theta``: the orientation error on SO(3)
    between the desired plate ``qd`` and the measured ``qm`` (quaternions, chassis frame), in servo space."""
    w, x, y, z = (qd[0] * qm[0] + qd[1] * qm[1] + qd[2] * qm[2] + qd[3] * qm[3],
                  -qd[0] * qm[1] + qd[1] * qm[0] - qd[2] * qm[3] + qd[3] * qm[2],
                  -qd[0] * qm[2] + qd[1] * qm[3] + qd[2] * qm[0] - qd[3] * qm[1],
                  -qd[0] * qm[3] - qd[1] * qm[2] + qd[2] * qm[1] + qd[3] * qm[0])  # qd conj(qm)  # fmt: skip
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(x * x + y * y + z * z)
    if n < 1e-15:
        return 0.0, 0.0
    k = 2.0 * math.atan2(n, w) / n
    e = (x * k, y * k, z * k)
    pa, pb = pinv_jacobian(*_jacobian(float(theta[0]), float(theta[1])))
    return pa[0] * e[0] + pa[1] * e[1] + pa[2] * e[2], pb[0] * e[0] + pb[1] * e[1] + pb[2] * e[2]


def rotation(q: Sequence[float]) -> tuple[tuple[float, float, float], ...]:
    """The rotation matrix (rows) of a unit quaternion ``(w, x, y, z)``, plain floats."""
    w, x, y, z = q
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def regressors(theta: Sequence[float], P: Sequence[Sequence[float]], g_hat: Sequence[float]) -> Array:
    """The (2, 14) regressor of the servo-space error at servo angles ``theta`` and plate rotation ``P`` (rows).

    Columns: payload ``c m`` (3), ``k m`` (3), disturbance ``c tau_d`` (3), ``k tau_d``
    (3), offsets (2); ``g_hat`` is the unit gravity direction in the chassis frame.
    Plain-float arithmetic: the loop evaluates it every cycle.
    """
    a, b = _jacobian(float(theta[0]), float(theta[1]))
    pa, pb = pinv_jacobian(a, b)
    gx, gy, gz = g_hat
    # X = [g]x P: the payload's torque is -X m
    X = [[gy * P[2][j] - gz * P[1][j], gz * P[0][j] - gx * P[2][j], gx * P[1][j] - gy * P[0][j]] for j in range(3)]
    out = np.zeros((2, N_PARAMS))
    for row, (p, t) in enumerate(((pa, a), (pb, b))):
        out[row, 0:3] = [p[0] * X[j][0] + p[1] * X[j][1] + p[2] * X[j][2] for j in range(3)]
        out[row, 3:6] = [t[0] * X[j][0] + t[1] * X[j][1] + t[2] * X[j][2] for j in range(3)]
        out[row, 6:9] = [-p[0], -p[1], -p[2]]
        out[row, 9:12] = [-t[0], -t[1], -t[2]]
        out[row, 12 + row] = 1.0
    return out


def regressors_reference(theta: Sequence[float], P: Array, g_hat: Array) -> Array:
    """:func:`regressors` from :mod:`spm_mechanism.kinematics.five_bar` and numpy (the definition, for tests)."""
    from spm_mechanism.kinematics import five_bar

    J = five_bar.jacobian(float(theta[0]), float(theta[1]))
    Jp = np.linalg.solve(J.T @ J, J.T)
    g = np.asarray(g_hat, dtype=float)
    X = np.array([[0.0, -g[2], g[1]], [g[2], 0.0, -g[0]], [-g[1], g[0], 0.0]]) @ np.asarray(P, dtype=float)
    return np.hstack([Jp @ X, J.T @ X, -Jp, -J.T, np.eye(2)])


class SagEstimator:
    """Recursive least squares on :func:`regressors` with forgetting (time constant ``tau`` s).

    ``prior`` (rad) is the spread expected of each unknown's effect, ``noise`` (rad) that
    of one measurement; the covariance is kept from growing past the prior's in the
    directions the motion does not excite (forgetting would otherwise wind it up).
    """

    def __init__(self, tau: float, prior: float = math.radians(1.0), noise: float = math.radians(0.05)) -> None:
        self.tau = tau
        self.w = np.zeros(N_PARAMS)
        self.P0 = np.eye(N_PARAMS) * prior**2
        self.cov = self.P0.copy()
        self.R = np.eye(2) * noise**2
        self._trace0 = float(np.trace(self.P0))
        self.updates = 0

    def update(self, phi: Array, d: Sequence[float], dt: float) -> None:
        """One measurement ``d`` (2,) of the servo-space error with regressor ``phi`` (2, 14), ``dt`` s after the last."""
        lam = math.exp(-max(dt, 0.0) / self.tau)
        Pc = self.cov * (1.0 / lam)
        tr = float(Pc.trace())
        if tr > self._trace0:
            Pc *= self._trace0 / tr
        PhT = Pc @ phi.T  # (14, 2)
        (a, b), (c, e) = (phi @ PhT + self.R).tolist()
        det = a * e - b * c
        K = PhT @ np.array([[e, -b], [-c, a]]) * (1.0 / det)  # (14, 2): P phi^T (phi P phi^T + R)^-1
        self.w = self.w + K @ (np.asarray(d, dtype=float) - phi @ self.w)
        self.cov = Pc - K @ PhT.T
        self.updates += 1

    def predict(self, phi: Array) -> tuple[float, float]:
        """The servo-space error (rad, per servo) at a pose with regressor ``phi``."""
        v = phi @ self.w
        return float(v[0]), float(v[1])
