"""``--method mlp``: a small network on rotation features, full-batch L-BFGS, early stopping.

Where the paper's network (:func:`spm_mechanism.identification.identify.fit_mlp`: 2700 tanh units,
adam on the relative quaternion itself) spends its capacity learning the frames and the
kinematics from scratch, this one is given the plate's orientation in the mechanism's
frames: the nine entries of ``P = A Q01 B^T`` (``A``, ``B`` from
:func:`spm_mechanism.identification.fitting.fit_frames`), standardised, and it learns only what the
ideal mechanism does not explain: its output is added to the ideal closed-form inverse
of the plate normal in those frames (``base="ideal-inverse"``), a departure of a
fraction of a degree that varies smoothly over the workspace, so 32 units fit it to
the noise floor.  The inputs are linear in the quaternion features of
:func:`spm_mechanism.dataset.features`, so the whole input transform folds into the
first layer and the model is the paper model's
(:class:`~spm_mechanism.identification.models.MLPModel`, ``W1`` of shape (10, hidden)) plus its
``base``: a version-2 model file (version 1 when ``base="none"``).

Training: mean squared error on standardised targets plus a small weight decay,
minimised full batch by :func:`scipy.optimize.minimize` (L-BFGS-B, analytic gradient,
BLAS on one thread); early stopping on held-out whole paths (or a random tenth when
there are too few paths) keeps the parameters with the best held-out loss.  Seeded,
so reproducible.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from spm_mechanism.dataset import features
from spm_mechanism.identification.fitting import one_blas_thread

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class NetConfig:
    """Settings of ``--method mlp``.

    Attributes
    ----------
    hidden : int
        tanh units in the one hidden layer.
    max_rows : int
        Training rows (spread evenly over the data): the map is smooth, more rows
        mostly cost time.
    max_iter : int
        L-BFGS iterations at most.
    decay : float
        Weight decay (on standardised scales).
    check_every, patience : int
        Held-out loss is checked every ``check_every`` iterations; training stops after
        ``patience`` checks without improvement.
    seed : int
        Seeds the initial weights and the early-stopping split.
    base : str
        ``"ideal-inverse"``: the network learns the departure from the ideal closed-form
        inverse in the fitted frames (small and smooth, so a small network fits it to the
        noise floor); ``"none"``: the angles themselves.  Data outside the working
        branch (|theta| >= 90 deg) fall back to ``"none"``.
    """

    hidden: int = 32
    max_rows: int = 4000
    max_iter: int = 1500
    decay: float = 1e-7
    check_every: int = 25
    patience: int = 8
    seed: int = 0
    base: str = "ideal-inverse"


def _quat_feature_to_matrix() -> Array:
    """``L`` (10, 9) with ``R(q).ravel() = features(q) @ L`` (exact: ``R`` is linear in ``q q^T``)."""
    from spm_mechanism.kinematics.rotations import quat_to_matrix

    rng = np.random.default_rng(0)
    q = rng.normal(size=(40, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    L, *_ = np.linalg.lstsq(features(q), quat_to_matrix(q).reshape(-1, 9), rcond=None)
    return L


def _split(path: NDArray[np.int64], seed: int) -> NDArray[np.bool_]:
    """Validation mask: about a sixth of the paths, or a random tenth of the rows."""
    rng = np.random.default_rng([seed, 5])
    paths = np.unique(path)
    if len(paths) >= 5:
        val = rng.choice(paths, max(1, len(paths) // 6), replace=False)
        return np.isin(path, val)
    return rng.random(len(path)) < 0.1


def _loss_grad(theta: Array, X: Array, Y: Array, h: int, decay: float) -> tuple[float, Array]:
    """Loss and gradient; the hidden layer in float32 (tanh is 4x cheaper, and the
    precision is far below what the data resolve), sums and the result in float64."""
    d = X.shape[1]
    W1 = theta[: d * h].reshape(d, h)
    b1 = theta[d * h : d * h + h]
    W2 = theta[d * h + h : d * h + 3 * h].reshape(h, 2)
    b2 = theta[d * h + 3 * h :]
    H = np.tanh((X @ W1.astype(np.float32)) + b1.astype(np.float32))
    E = (H @ W2.astype(np.float32)).astype(np.float64) + b2 - Y
    n = len(X)
    loss = 0.5 * float(np.sum(E * E)) / n + 0.5 * decay * (float(np.sum(W1 * W1)) + float(np.sum(W2 * W2)))
    dY = E / n
    dZ = (dY.astype(np.float32) @ W2.T.astype(np.float32)) * (1.0 - H * H)
    gW1 = (X.T @ dZ).astype(np.float64) + decay * W1
    gW2 = (H.T.astype(np.float64) @ dY) + decay * W2
    g = np.concatenate([gW1.ravel(), dZ.sum(0, dtype=np.float64), gW2.ravel(), dY.sum(0)])
    return loss, g


def fit_net(data: Any, config: NetConfig = NetConfig(), *, on_epoch: Callable[[int, int], None] | None = None) -> Any:
    """Train the ``mlp`` network on ``data``; an :class:`~spm_mechanism.identification.models.MLPModel`."""
    with one_blas_thread():
        return _fit_net(data, config, on_epoch)


def _fit_net(data: Any, config: NetConfig, on_epoch: Callable[[int, int], None] | None) -> Any:
    from scipy.optimize import minimize

    from spm_mechanism.identification.fitting import IdentifyError, fit_frames
    from spm_mechanism.identification.models import MLP_BASES, MLPModel, ideal_angles
    from spm_mechanism.kinematics.five_bar import KinematicsError

    if data.theta is None:
        raise IdentifyError("training data has no theta1, theta2 columns")
    if len(data) < 20:
        raise IdentifyError(f"training data has {len(data)} rows, need at least 20")
    if config.base not in MLP_BASES:
        raise IdentifyError(f"mlp base {config.base!r}, expected one of {', '.join(MLP_BASES)}")
    t0 = time.perf_counter()
    q01 = data.q01
    frames = fit_frames(q01, data.theta, seed=config.seed)
    A, B = frames.chassis, frames.plate
    # P_ij = A_ik R_kl B_jl: the mechanism-frame rotation, linear in the quaternion features
    M = _quat_feature_to_matrix() @ np.einsum("ik,jl->klij", A, B).reshape(9, 9)
    F = features(q01)
    P = F @ M
    mu, sd = P.mean(0), np.maximum(P.std(0), 0.05)  # entries that barely move are not blown up into noise
    X = (P - mu) / sd
    base = config.base
    Yd = np.degrees(data.theta)
    if base == "ideal-inverse":
        try:
            Yd = Yd - np.degrees(ideal_angles(frames, q01))
        except KinematicsError:  # rows outside the working branch: learn the angles themselves
            base = "none"
    ymu, ysd = Yd.mean(0), np.maximum(Yd.std(0), 1e-3)
    Y = (Yd - ymu) / ysd
    val = _split(data.path, config.seed)
    if val.all() or not val.any():
        val = np.zeros(len(X), dtype=bool)
        val[:: 10] = True
    X32 = X.astype(np.float32)
    tr = np.flatnonzero(~val)
    tr = tr[np.unique(np.linspace(0, len(tr) - 1, min(len(tr), config.max_rows)).round().astype(np.int64))]
    va = np.flatnonzero(val)
    va = va[np.unique(np.linspace(0, len(va) - 1, min(len(va), config.max_rows // 2)).round().astype(np.int64))]
    Xt, Yt, Xv, Yv = X32[tr], Y[tr], X32[va], Y[va]
    h, d = config.hidden, X.shape[1]
    rng = np.random.default_rng(config.seed)
    theta0 = np.concatenate([
        rng.normal(0.0, 1.0 / math.sqrt(d), d * h), rng.normal(0.0, 0.5, h),
        rng.normal(0.0, 1.0 / math.sqrt(h), 2 * h), np.zeros(2),
    ])  # fmt: skip
    best = {"loss": math.inf, "theta": theta0, "it": 0}
    state = {"it": 0, "stale": 0}

    class _Stop(Exception):
        pass

    def callback(xk: Array) -> None:
        state["it"] += 1
        if state["it"] % config.check_every:
            return
        lv, _ = _loss_grad(xk, Xv, Yv, h, 0.0)
        if on_epoch is not None:
            on_epoch(state["it"], config.max_iter)
        if lv < best["loss"] * (1.0 - 1e-4):
            best.update(loss=lv, theta=xk.copy(), it=state["it"])
            state["stale"] = 0
        else:
            state["stale"] += 1
            if state["stale"] >= config.patience:
                raise _Stop

    try:
        sol = minimize(_loss_grad, theta0, args=(Xt, Yt, h, config.decay), jac=True, method="L-BFGS-B",
                       callback=callback, options={"maxiter": config.max_iter, "maxcor": 20, "gtol": 1e-12,
                                                   "ftol": 1e-15})  # fmt: skip
        lv, _ = _loss_grad(sol.x, Xv, Yv, h, 0.0)
        if lv < best["loss"]:
            best.update(loss=lv, theta=sol.x.copy(), it=state["it"])
        stop = str(sol.message)
    except _Stop:
        stop = f"early stop: held-out loss not better for {config.patience * config.check_every} iterations"
    th = best["theta"]
    W1 = th[: d * h].reshape(d, h)
    b1 = th[d * h : d * h + h]
    W2 = th[d * h + h : d * h + 3 * h].reshape(h, 2)
    b2 = th[d * h + 3 * h :]
    # fold the feature map and both standardisations into the layers
    W1f = (M / sd) @ W1
    b1f = b1 - (mu / sd) @ W1
    W2f = W2 * ysd
    b2f = b2 * ysd + ymu
    seconds = time.perf_counter() - t0
    info = {
        "variant": "rotation-features-lbfgs", "base": base, "hidden": h, "activation": "tanh", "solver": "L-BFGS-B",
        "max_iter": config.max_iter, "decay": config.decay, "seed": config.seed, "iterations": state["it"],
        "best_iteration": best["it"], "train_rows": len(tr), "heldout_rows": len(va), "stop": stop,
        "heldout_rmse_deg": math.sqrt(best["loss"]) * float(np.mean(ysd)),
        "rows": len(data), "train_seconds": seconds,
    }  # fmt: skip
    return MLPModel(np.ascontiguousarray(W1f), b1f, np.ascontiguousarray(W2f), b2f, frames, info, base=base)
