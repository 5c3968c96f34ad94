"""What the three fitters share: :class:`IdentifyError`, the marker frames, row subsampling, one BLAS thread.

:func:`fit_frames` finds the marker frames ``A``, ``B`` (a
:class:`~spm_mechanism.identification.models.Frames`) under the ideal kinematics, from
:func:`initial_frames`' closed-form start.  The paper's network
(:mod:`~spm_mechanism.identification.identify`), the small network
(:mod:`~spm_mechanism.identification.mlp`) and the calibration
(:mod:`~spm_mechanism.identification.calibrate`) all start from it; it lives here, below all
three, so that none of them imports another (identify dispatches to the other two).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spm_mechanism.identification.models import Frames
from spm_mechanism.kinematics.rotations import quat_to_matrix

Array = NDArray[np.float64]


class IdentifyError(ValueError):
    """Training data or options that cannot give a model."""


# --------------------------------------------------------------------------- fitting helpers


def _rotvec(R: Array) -> Array:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(R.shape[:-2] + (3,))


def _from_rotvec(v: ArrayLike) -> Array:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(np.asarray(v, dtype=float)).as_matrix()


def _skew_residual(M: Array) -> Array:
    """``vee(M - M^T) / 2`` (= sin(angle) * axis), a cheap smooth rotation residual."""
    return 0.5 * np.stack([M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]], -1)


def _kabsch(a: Array, b: Array) -> Array:
    """Rotation ``R`` minimising ``sum |R a_k - b_k|^2`` for vectors (K, 3)."""
    H = a.T @ b
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    return Vt.T @ np.diag([1.0, 1.0, d]) @ U.T


def initial_frames(Q: Array, P: Array, seed: int = 0, pairs: int = 2000) -> Frames:
    """Closed-form estimate of the marker frames from measured ``Q = A^T P B`` matrices.

    ``Q_i^T Q_j = B^T (P_i^T P_j) B`` and ``Q_i Q_j^T = A^T (P_i P_j^T) A``, so the
    rotation vectors of those products are related by ``B^T`` and ``A^T``: two
    Kabsch problems over random pairs of samples.
    """
    rng = np.random.default_rng(seed)
    n = len(Q)
    i, j = rng.integers(0, n, pairs), rng.integers(0, n, pairs)
    keep = i != j
    i, j = i[keep], j[keep]
    rb_q = _rotvec(np.swapaxes(Q[i], -1, -2) @ Q[j])
    rb_p = _rotvec(np.swapaxes(P[i], -1, -2) @ P[j])
    ra_q = _rotvec(Q[i] @ np.swapaxes(Q[j], -1, -2))
    ra_p = _rotvec(P[i] @ np.swapaxes(P[j], -1, -2))
    # Small relative rotations carry little direction information; large ones
    # (near pi) have an ambiguous sign.  Keep the middle.
    ang = np.linalg.norm(rb_p, axis=1)
    ok = (ang > 0.05) & (ang < 2.5)
    if ok.sum() < 3:
        raise IdentifyError(f"data span too little motion to find the marker frames ({int(ok.sum())} usable pairs)")
    B = _kabsch(rb_p[ok], rb_q[ok]).T  # rb_q = B^T rb_p
    A = _kabsch(ra_p[ok], ra_q[ok]).T
    return Frames(A, B)


def _subsample(n: int, k: int) -> NDArray[np.int64]:
    return np.unique(np.linspace(0, n - 1, min(n, k)).round().astype(np.int64))


def fit_frames(q01: ArrayLike, theta: ArrayLike, *, max_rows: int = 4000, seed: int = 0, geometry: Any = None) -> Frames:
    """Marker frames under the ideal kinematics (no plant errors), least squares.

    ``geometry``: the link angles of that kinematics (a
    :class:`spm_mechanism.kinematics.five_bar.Geometry`; default right angles).

    The ``mlp`` model does not need them to predict; the controller does, to
    turn a desired plate orientation in the chassis frame into a desired ``Q01``.
    """
    from scipy.optimize import least_squares

    from spm_mechanism.kinematics import five_bar

    Q = quat_to_matrix(np.asarray(q01, dtype=float))
    th = np.asarray(theta, dtype=float)
    idx = _subsample(len(Q), max_rows)
    Q, th = Q[idx], th[idx]
    P = five_bar.forward(th[:, 0], th[:, 1], geometry)
    f0 = initial_frames(Q, P, seed=seed)

    def resid(x: Array) -> Array:
        A, B = _from_rotvec(x[:3]), _from_rotvec(x[3:])
        return _skew_residual(np.swapaxes(Q, -1, -2) @ (A.T @ P @ B)).ravel()

    x0 = np.concatenate([_rotvec(f0.chassis), _rotvec(f0.plate)])
    sol = least_squares(resid, x0, method="lm", x_scale=1.0)
    return Frames(_from_rotvec(sol.x[:3]), _from_rotvec(sol.x[3:]))


def one_blas_thread() -> Any:
    """A context that keeps BLAS on one thread: on a shared, loaded machine a BLAS thread
    pool spinning for cores it does not get makes small products 100x slower."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - comes with scikit-learn
        import contextlib

        return contextlib.nullcontext()
    # scipy brings its own OpenBLAS, loaded with scipy.linalg / scipy.optimize: load it
    # first, or the limit misses it (L-BFGS-B's every step then waits on idle threads)
    import scipy.linalg  # noqa: F401
    import scipy.optimize  # noqa: F401

    return threadpool_limits(1, user_api="blas")
