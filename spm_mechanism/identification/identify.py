"""Identification of the SPM's inverse kinematics from mocap data.

Three methods map the measured relative rotation ``Q01`` (plate marker body in the
chassis marker body frame) to the servo angles ``theta1, theta2``:

``paper-mlp``
    The paper's model: a scikit-learn ``MLPRegressor`` (2700 tanh units, adam,
    ``tol=1e-3``, ``max_iter=1000``) from the relative quaternion ``Q01`` itself
    (sign fixed to ``w >= 0``, unscaled) to the angles in degrees (``tol`` is
    an absolute loss threshold, so the output unit matters).  Inference is plain
    numpy.
``mlp``
    A small network on rotation features, full-batch L-BFGS, as a residual on the
    nominal inverse (:mod:`spm_mechanism.identification.mlp`).
``calibrated``
    Identify the mechanism instead of a black box: the marker frames and a general
    error model (hinge lines, servo zeros, compliance under payload gravity) by
    nonlinear least squares (:mod:`spm_mechanism.identification.calibrate`).  Its inverse is the
    ideal closed-form inverse plus a correction table over the workspace.

The models themselves, their frames convention and their files are in
:mod:`spm_mechanism.identification.models`; what the three fitters share (the marker
frames, :class:`~spm_mechanism.identification.fitting.IdentifyError`) in
:mod:`spm_mechanism.identification.fitting`.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spm_mechanism.dataset import Dataset, path_split, random_split
from spm_mechanism.identification.fitting import IdentifyError, _from_rotvec, fit_frames
from spm_mechanism.identification.models import CalibratedModel, Frames, MLPModel, Model, quaternion_inputs

Array = NDArray[np.float64]


# --------------------------------------------------------------------------- mlp


@dataclass(frozen=True, slots=True)
class MLPConfig:
    """The paper's MLP settings (``hidden=2700``); smaller values for tests."""

    hidden: int = 2700
    tol: float = 1e-3
    max_iter: int = 1000
    seed: int = 0


def fit_mlp(
    data: Dataset,
    config: MLPConfig = MLPConfig(),
    *,
    on_epoch: Callable[[int, int], None] | None = None,
) -> MLPModel:
    """Train the paper's MLP on all rows of ``data`` (scikit-learn needed here only).

    The paper's input and settings: the relative quaternion Q01 itself, four inputs
    ``(w, x, y, z)`` (:func:`~spm_mechanism.identification.models.quaternion_inputs`: the sign fixed to
    ``w >= 0``, our one choice the paper leaves open), not standardised (the paper
    names no scaling), into scikit-learn's ``MLPRegressor`` with ``config``'s sizes.

    ``on_epoch(epochs_done, max_iter)`` is called about twice a second while
    training runs (scikit-learn trains in a worker thread; its BLAS calls release
    the GIL).
    """
    try:
        from sklearn.neural_network import MLPRegressor
    except ImportError:  # pragma: no cover - depends on the install
        raise IdentifyError("method mlp needs scikit-learn: pip install 'laminate-spm[ml]'") from None
    import warnings

    from sklearn.exceptions import ConvergenceWarning

    if data.theta is None:
        raise IdentifyError("training data has no theta1, theta2 columns")
    if len(data) < 10:
        raise IdentifyError(f"training data has {len(data)} rows, need at least 10")
    X = quaternion_inputs(data.q01)
    y = np.degrees(data.theta)
    reg = MLPRegressor(
        hidden_layer_sizes=(config.hidden,), activation="tanh", solver="adam",
        tol=config.tol, max_iter=config.max_iter, random_state=config.seed,
    )  # fmt: skip
    failure: list[BaseException] = []

    def work() -> None:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                reg.fit(X, y)
        except BaseException as exc:  # re-raised in the caller's thread
            failure.append(exc)

    t0 = time.perf_counter()
    worker = threading.Thread(target=work, name="mlp-fit", daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(0.5)
        if on_epoch is not None:
            on_epoch(len(getattr(reg, "loss_curve_", [])), config.max_iter)
    if failure:
        raise failure[0]
    seconds = time.perf_counter() - t0
    W1, W2 = reg.coefs_
    b1, b2 = reg.intercepts_
    frames = fit_frames(data.q01, data.theta, seed=config.seed)
    info = {
        "hidden": config.hidden, "activation": "tanh", "solver": "adam", "tol": config.tol,
        "max_iter": config.max_iter, "seed": config.seed, "epochs": int(reg.n_iter_),
        "final_loss": float(reg.loss_), "rows": len(data), "train_seconds": seconds,
    }  # fmt: skip
    return MLPModel(W1.copy(), b1.copy(), W2.copy(), b2.copy(), frames, info, inputs="quaternion")


# --------------------------------------------------------------------------- calibrated


@dataclass(frozen=True, slots=True)
class CalibratedConfig:
    """Settings of the ``calibrated`` method.

    Attributes
    ----------
    params : tuple of str
        The error groups of :mod:`spm_mechanism.identification.calibrate` to identify
        (``servo_zero_offsets``, ``hinge_tilts``, ``hinge_offsets``, ``compliance``);
        the rest stay zero.  The marker frames are always identified.
    max_rows : int
        Rows used by the least-squares fit (spread evenly over the data).
    prior : float
        Weight of a weak pull of the errors towards zero, in units of their
        typical size (0.3 deg, 0.1 mm); it pins the combinations the data cannot
        see (several are: a tilted servo axis and a turned chassis frame look alike).
    grid_step_deg : float
        Spacing of the correction table.
    max_nfev : int
        Budget of model evaluations of the least-squares solver.
    residual_degree : int
        Degree of the smooth polynomial residual fitted on top (0: none).
    play_terms : bool
        Add to that residual a smooth sign of each servo's fitted load deflection:
        servo backlash held to one side by the payload's torque (a step across the
        torque's zero line).
    geometry : spm_mechanism.kinematics.five_bar.Geometry or None
        The nominal link angles the errors are relative to (None: right angles).
    """

    params: tuple[str, ...] = ("servo_zero_offsets", "hinge_tilts", "hinge_offsets", "compliance")
    max_rows: int = 3000
    prior: float = 1e-4
    grid_step_deg: float = 1.0
    max_nfev: int = 100
    seed: int = 0
    residual_degree: int = 4
    play_terms: bool = True
    geometry: Any = None




def fit_calibrated(
    data: Dataset,
    config: CalibratedConfig = CalibratedConfig(),
    *,
    on_step: Callable[[str], None] | None = None,
) -> CalibratedModel:
    """Identify frames and the general error model by least squares, then build the inverse table.

    See :mod:`spm_mechanism.identification.calibrate`: hinge lines (4 parameters each), servo zero
    offsets, both marker frames and the compliance under payload gravity, fitted by
    Levenberg-Marquardt with an analytic / batched Jacobian and a weak prior; a smooth
    polynomial residual on top; parameter uncertainties and the Jacobian's singular
    values in ``info``.
    """
    from spm_mechanism.identification import calibrate

    return calibrate.fit_dataset(data, config, on_step)


def calibrated_model(
    frames: Frames,
    errors: Any,
    theta_lo: ArrayLike,
    theta_hi: ArrayLike,
    grid_step_deg: float = 1.0,
    info: dict[str, Any] | None = None,
) -> CalibratedModel:
    """The inverse model of a known mechanism: ``frames`` and ``PlantErrors`` ``errors``.

    The correction table covers ``[theta_lo, theta_hi]`` (rad per servo) plus 3
    degrees.  :func:`fit_calibrated` uses it on what it identified; given a
    simulator's hidden truth it gives the best any model can do on that data
    (the floor set by mocap noise and servo ticks).
    """
    from spm_mechanism.kinematics import five_bar
    from spm_mechanism.plants.plant import PlantErrors, plate_rotation_with

    lo = np.asarray(theta_lo, dtype=float) - math.radians(3.0)
    hi = np.asarray(theta_hi, dtype=float) + math.radians(3.0)
    h = math.radians(grid_step_deg)
    g1 = np.linspace(lo[0], hi[0], max(2, int(math.ceil((hi[0] - lo[0]) / h)) + 1))
    g2 = np.linspace(lo[1], hi[1], max(2, int(math.ceil((hi[1] - lo[1]) / h)) + 1))
    G = np.stack(np.meshgrid(g1, g2, indexing="ij"), axis=-1).reshape(-1, 2)
    th_true = G.copy()
    for _ in range(12):  # fixed point theta <- theta + (target - theta_hat(theta)): the map is near identity
        P = plate_rotation_with(errors, th_true[:, 0], th_true[:, 1])
        t1, t2 = five_bar.inverse(P[..., :, 2])
        corr = G - np.stack([np.asarray(t1, dtype=float), np.asarray(t2, dtype=float)], axis=-1)
        th_true = th_true + corr
        if np.max(np.abs(corr)) < 1e-12:
            break
    delta = (th_true - G).reshape(len(g1), len(g2), 2)
    vec = np.asarray(errors.to_vector(), dtype=float)
    return CalibratedModel(frames, vec, tuple(PlantErrors.vector_names()), g1, g2, delta, dict(info or {}))


# --------------------------------------------------------------------------- evaluation


def mae_deg(model: Model, data: Dataset) -> tuple[float, float]:
    """Mean absolute error per servo in degrees on ``data``."""
    if data.theta is None:
        raise IdentifyError("evaluation data has no theta1, theta2 columns")
    err = np.abs(np.degrees(model.predict(data.q01) - data.theta))
    return float(err[:, 0].mean()), float(err[:, 1].mean())


@dataclass(frozen=True, slots=True)
class SplitReport:
    """One train/test evaluation."""

    split: str
    train_rows: int
    test_rows: int
    train_seconds: float
    mae_deg: tuple[float, float]
    test_paths: tuple[int, ...] = ()

    def to_json(self) -> dict[str, Any]:
        """JSON-ready record (MAE in degrees)."""
        return {
            "split": self.split, "train_rows": self.train_rows, "test_rows": self.test_rows,
            "train_seconds": self.train_seconds,
            "mae_deg": {"theta1": self.mae_deg[0], "theta2": self.mae_deg[1]},
            "test_paths": list(self.test_paths),
        }  # fmt: skip


METHODS: tuple[str, ...] = ("mlp", "paper-mlp", "calibrated")


def fit(data: Dataset, method: str, *, mlp: MLPConfig = MLPConfig(), calibrated: CalibratedConfig = CalibratedConfig(),
        progress: Callable[[str, int, int], None] | None = None, net: Any = None) -> Model:  # fmt: skip
    """Fit ``method`` on all of ``data``.

    ``"mlp"``: the small rotation-feature network of :mod:`spm_mechanism.identification.mlp` (settings
    ``net``, a :class:`~spm_mechanism.identification.mlp.NetConfig`); ``"paper-mlp"``: the paper's
    scikit-learn network (settings ``mlp``); ``"calibrated"``: the general error model
    (settings ``calibrated``).
    """
    if method == "paper-mlp":
        cb = None if progress is None else (lambda k, n: progress("epochs", k, n))
        return fit_mlp(data, mlp, on_epoch=cb)
    if method == "mlp":
        from spm_mechanism.identification import mlp as mlpmod

        cb = None if progress is None else (lambda k, n: progress("iterations", k, n))
        return mlpmod.fit_net(data, net if net is not None else mlpmod.NetConfig(seed=mlp.seed), on_epoch=cb)
    if method == "calibrated":
        cb2 = None if progress is None else (lambda s: progress(s, 0, 0))
        return fit_calibrated(data, calibrated, on_step=cb2)
    raise IdentifyError(f"unknown method {method!r}, expected one of {', '.join(METHODS)}")


def evaluate_split(
    data: Dataset, method: str, split: str, *, seed: int = 0, test_fraction: float = 0.2, **kwargs: Any
) -> tuple[Model, SplitReport, NDArray[np.bool_]]:
    """Train on one side of a ``"random"`` or ``"paths"`` split, test on the other.

    Returns the model, its report and the test mask.
    """
    if split == "random":
        train, test = random_split(data, test_fraction, seed)
    elif split == "paths":
        train, test = path_split(data, test_fraction, seed)
    else:
        raise IdentifyError(f"unknown split {split!r}, expected 'random' or 'paths'")
    t0 = time.perf_counter()
    model = fit(data.subset(train), method, **kwargs)
    # The model's own record of its training when it keeps one (the time `spm identify` prints
    # beside it), else the fit as timed here.
    seconds = float(getattr(model, "info", {}).get("train_seconds") or time.perf_counter() - t0)
    test_data = data.subset(test)
    paths = tuple(int(p) for p in np.unique(test_data.path)) if split == "paths" else ()
    report = SplitReport(split, int(train.sum()), int(test.sum()), seconds, mae_deg(model, test_data), paths)
    return model, report, test


# --------------------------------------------------------------------------- synthetic data


def synthetic_data(
    plate_rotation: Callable[[Array, Array], Array],
    frames: Frames,
    profiles: Any,
    duration: float,
    *,
    rate: float = 300.0,
    noise_rad: float = 0.0,
    quantum_rad: float = 0.0,
    world: ArrayLike | None = None,
    seed: int = 0,
) -> Dataset:
    """A data set straight from a kinematic model, without the servo and mocap I/O.

    Each profile (:class:`spm_mechanism.control.collect.Profile`) is sampled at ``rate``
    for ``duration`` s; the plate comes from ``plate_rotation(theta1, theta2)``
    (e.g. :func:`spm_mechanism.kinematics.five_bar.forward` or
    ``functools.partial(plate_rotation_with, errors)``), the mocap quaternions
    from ``frames`` and a chassis pose ``world`` in the mocap world, with
    isotropic orientation noise of ``noise_rad`` per axis and random signs (as a
    mocap system may send).  The recorded servo angles are rounded to
    ``quantum_rad`` (the XM430's tick is 2 pi / 4096) when it is positive.  For
    tests and benchmarks.
    """
    rng = np.random.default_rng(seed)
    from spm_mechanism.kinematics.rotations import quat_from_matrix

    W = np.eye(3) if world is None else np.asarray(world, dtype=float)
    t = np.arange(0.0, duration, 1.0 / rate)
    cols: dict[str, list[Array]] = {"path": [], "t": [], "q0": [], "q1": [], "theta": []}
    for k, prof in enumerate(profiles):
        th = np.array([prof.position(float(ti)) for ti in t])
        P = plate_rotation(th[:, 0], th[:, 1])
        Q0 = np.broadcast_to(W @ frames.chassis, P.shape)
        Q1 = W @ P @ frames.plate
        if noise_rad > 0:
            Q0 = Q0 @ _from_rotvec(rng.normal(0.0, noise_rad, (len(t), 3)))
            Q1 = Q1 @ _from_rotvec(rng.normal(0.0, noise_rad, (len(t), 3)))
        q0, q1 = quat_from_matrix(Q0), quat_from_matrix(Q1)
        q0 *= rng.choice([-1.0, 1.0], (len(t), 1))
        q1 *= rng.choice([-1.0, 1.0], (len(t), 1))
        cols["path"].append(np.full(len(t), k, dtype=np.int64))
        cols["t"].append(t)
        cols["q0"].append(q0)
        cols["q1"].append(q1)
        cols["theta"].append(np.round(th / quantum_rad) * quantum_rad if quantum_rad > 0 else th)
    cat = {k: np.concatenate(v) for k, v in cols.items()}
    meta = {"source": "synthetic", "rate_hz": rate, "noise_rad": noise_rad, "quantum_rad": quantum_rad,
            "seed": seed, "paths": len(cols["t"])}  # fmt: skip
    return Dataset(cat["path"], cat["t"], cat["q0"], cat["q1"], cat["theta"], meta)
