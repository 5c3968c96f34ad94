"""The inverse models ``Q01 -> (theta1, theta2)`` and their model files.

:class:`MLPModel` (a one-hidden-layer tanh network, the paper's model and ``--method
mlp``) and :class:`CalibratedModel` (an identified mechanism: frames, plant errors and
a correction table over the ideal closed-form inverse) are what
:mod:`spm_mechanism.identification.identify` fits and what the controller runs.

Frames.  The mocap reports ``Q0 = R_wc A`` and ``Q1 = R_wc P(theta) B`` where
``R_wc`` is the chassis frame in the world, ``P`` the plate frame in the chassis
frame (the kinematics convention) and ``A``, ``B`` the constant rotations of the
chassis and plate marker frames in the chassis and plate frames.  Hence
``Q01 = A^T P(theta) B``; every model carries its estimate of ``A`` and ``B``
(:class:`Frames`) so the controller can work in the mechanism's frames.

Model files are data, not code: one zip archive (``.npz`` layout) holding
``.npy`` arrays and a ``meta.json`` with the format name and version, written
deterministically (same model, same bytes) and read with ``allow_pickle=False``
and without scikit-learn.
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spm_mechanism import files
from spm_mechanism.dataset import features, features_one
from spm_mechanism.kinematics.rotations import quat_to_matrix

Array = NDArray[np.float64]

MODEL_FORMAT = "spm-inverse-model"
#: The newest file version written and read.  Version 2 extends 1 by the ``base`` and the
#: ``inputs`` of an ``mlp`` model; a model that needs nothing new is still written as
#: version 1, so the files an older spm reads stay readable by it.
MODEL_VERSION = 2
READ_VERSIONS = (1, 2)
#: What an MLP's output is added to: nothing (the paper's model), or the ideal
#: closed-form inverse of the plate normal in the model's frames (``--method mlp``).
MLP_BASES = ("none", "ideal-inverse")
#: What an MLP's first layer reads: :func:`~spm_mechanism.dataset.features` of Q01 (10
#: inputs; what every version-1 file means), or Q01 itself with its sign fixed to
#: ``w >= 0`` (4 inputs; the paper's model input).
MLP_INPUTS = ("rotation-features", "quaternion")
FEATURES_ID = "quat-outer-upper-v1"
#: The ``features`` id a model file names for each of :data:`MLP_INPUTS`.
INPUT_FEATURES = {"rotation-features": FEATURES_ID, "quaternion": "quat-w-nonneg-v1"}
_INPUT_SIZE = {"rotation-features": 10, "quaternion": 4}
#: Rows an MLP's :meth:`~MLPModel.predict` takes at once (its hidden layer: 88 MB at 2,700 units).
PREDICT_ROWS = 4096
_META_NAME = "meta.json"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # fixed, so the same model always gives the same bytes


class ModelError(ValueError):
    """A model file that cannot be used (corrupt, wrong version, wrong contents)."""


# --------------------------------------------------------------------------- frames


@dataclass(frozen=True, slots=True)
class Frames:
    """Marker frames in the mechanism frames: ``Q01 = chassis^T P(theta) plate``.

    Attributes
    ----------
    chassis : (3, 3) array
        ``A``: the chassis marker frame in the mechanism's chassis frame.
    plate : (3, 3) array
        ``B``: the plate marker frame in the mechanism's plate frame.
    """

    chassis: Array
    plate: Array

    @staticmethod
    def identity() -> Frames:
        """Marker frames that coincide with the mechanism frames."""
        return Frames(np.eye(3), np.eye(3))

    def to_mechanism(self, q01_matrix: ArrayLike) -> Array:
        """Plate frame in the chassis frame ``P = A Q01 B^T`` from measured ``Q01`` matrices."""
        return self.chassis @ np.asarray(q01_matrix, dtype=float) @ self.plate.T

    def to_markers(self, plate_rotation: ArrayLike) -> Array:
        """Measured ``Q01 = A^T P B`` that a plate rotation ``P`` gives."""
        return self.chassis.T @ np.asarray(plate_rotation, dtype=float) @ self.plate


# --------------------------------------------------------------------------- models


class InverseModel(Protocol):
    """What the controller needs from a model."""

    method: str
    frames: Frames

    def predict(self, q01: ArrayLike) -> Array:
        """Servo angles (N, 2) in rad for relative quaternions (N, 4)."""
        ...

    def predict_one(self, w: float, x: float, y: float, z: float) -> tuple[float, float]:
        """Servo angles in rad for one relative quaternion (the control-loop path)."""
        ...


def ideal_angles(frames: Frames, q01: ArrayLike, geometry: Any = None) -> Array:
    """Servo angles (N, 2) of the ideal inverse of the plate normal ``A Q01 B^T e_z``.

    ``geometry``: the nominal link angles (a :class:`spm_mechanism.kinematics.five_bar.Geometry`);
    None for right angles, whose inverse is in closed form.
    """
    from spm_mechanism.kinematics import five_bar

    P = frames.to_mechanism(quat_to_matrix(np.atleast_2d(np.asarray(q01, dtype=float))))
    t1, t2 = five_bar.inverse(P[..., :, 2], geometry)
    return np.stack([np.asarray(t1, dtype=float), np.asarray(t2, dtype=float)], axis=-1)


def _frames_fast(frames: Frames) -> tuple[list[list[float]], list[float]]:
    """Plain-float ``A`` and ``B^T e_z`` (the plate normal in the plate marker frame) for :func:`_ideal_one`."""
    return frames.chassis.tolist(), frames.plate[2].tolist()


def _ideal_one(A: list[list[float]], b: list[float], w: float, x: float, y: float, z: float) -> tuple[float, float]:
    """:func:`ideal_angles` for one quaternion, in plain floats (numpy's per-call overhead dominates one pose)."""
    s = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w * s, x * s, y * s, z * s
    # v = R(q) b = b + 2 w (u x b) + 2 u x (u x b), u = (x, y, z)
    cx, cy, cz = y * b[2] - z * b[1], z * b[0] - x * b[2], x * b[1] - y * b[0]
    ex, ey, ez = y * cz - z * cy, z * cx - x * cz, x * cy - y * cx
    vx, vy, vz = b[0] + 2 * (w * cx + ex), b[1] + 2 * (w * cy + ey), b[2] + 2 * (w * cz + ez)
    nx = A[0][0] * vx + A[0][1] * vy + A[0][2] * vz
    ny = A[1][0] * vx + A[1][1] * vy + A[1][2] * vz
    nz = A[2][0] * vx + A[2][1] * vy + A[2][2] * vz
    if not nz > 0.0:
        from spm_mechanism.kinematics.five_bar import KinematicsError

        raise KinematicsError(f"normal {[round(nx, 6), round(ny, 6), round(nz, 6)]} has Nz <= 0: outside the working branch")
    return math.atan2(0.0 - ny * nz, nx * nx + nz * nz), math.atan2(nx, nz)  # kinematics.inverse, the working branch


@dataclass(frozen=True, slots=True)
class MLPModel:
    """One-hidden-layer tanh network, ``theta_deg = base + tanh(f W1 + b1) W2 + b2``.

    Any input scaling is folded into ``W1`` and ``b1``.  ``inputs`` (one of
    :data:`MLP_INPUTS`) is what ``f`` is: ``"rotation-features"`` (the 10 sign-free
    :func:`~spm_mechanism.dataset.features` of Q01) or ``"quaternion"`` (Q01 itself,
    ``(w, x, y, z)`` with the sign fixed to ``w >= 0``: the paper's input).  ``base`` (one of
    :data:`MLP_BASES`) is what the network's output is added to: ``"none"`` (the
    paper's model) or ``"ideal-inverse"`` (:func:`ideal_angles`, in the model's
    frames: the network then learns only the mechanism's small, smooth departure from
    the ideal one).  ``info`` holds the training record (JSON-serialisable).
    """

    W1: Array
    b1: Array
    W2: Array
    b2: Array
    frames: Frames
    info: dict[str, Any] = field(default_factory=dict)
    method: str = "mlp"
    base: str = "none"
    inputs: str = "rotation-features"
    _fast: tuple[Any, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.base not in MLP_BASES:
            raise ValueError(f"MLP base {self.base!r}, expected one of {', '.join(MLP_BASES)}")
        if self.inputs not in MLP_INPUTS:
            raise ValueError(f"MLP inputs {self.inputs!r}, expected one of {', '.join(MLP_INPUTS)}")
        if self.W1.shape[0] != _INPUT_SIZE[self.inputs]:
            raise ValueError(f"MLP W1 has {self.W1.shape[0]} rows, {self.inputs} inputs need {_INPUT_SIZE[self.inputs]}")
        object.__setattr__(self, "_fast", _frames_fast(self.frames))

    def predict(self, q01: ArrayLike) -> Array:
        """Servo angles (N, 2) in rad (in chunks of :data:`PREDICT_ROWS`: the hidden layer of the paper's 2,700 units
        for a 10-minute path at 1 ms would be 13 GB at once)."""
        q = np.atleast_2d(np.asarray(q01, dtype=float))
        f = features(q) if self.inputs == "rotation-features" else quaternion_inputs(q)
        out = np.empty((len(f), self.W2.shape[1]))
        for i in range(0, len(f), PREDICT_ROWS):
            h = np.tanh(f[i : i + PREDICT_ROWS] @ self.W1 + self.b1)
            out[i : i + PREDICT_ROWS] = h @ self.W2 + self.b2
        out = np.radians(out)
        return out + ideal_angles(self.frames, q) if self.base == "ideal-inverse" else out

    def predict_one(self, w: float, x: float, y: float, z: float) -> tuple[float, float]:
        """Servo angles in rad for one relative quaternion."""
        if self.inputs == "rotation-features":
            f = features_one(w, x, y, z)
        else:  # quaternion_inputs of one row
            f = [-w, -x, -y, -z] if w < 0 else [w, x, y, z]
        h = np.dot(f, self.W1)
        h += self.b1
        np.tanh(h, out=h)
        out = np.dot(h, self.W2)
        t1, t2 = math.radians(out[0] + self.b2[0]), math.radians(out[1] + self.b2[1])
        if self.base == "ideal-inverse":
            i1, i2 = _ideal_one(*self._fast, w, x, y, z)
            return i1 + t1, i2 + t2
        return t1, t2


@dataclass(frozen=True, slots=True)
class CalibratedModel:
    """Identified mechanism: frames, plant errors, and a fast inverse.

    Prediction: ``P = A Q01 B^T``, its normal through the ideal closed-form
    inverse gives ``theta_hat``; the identified mechanism needs
    ``theta = theta_hat + delta(theta_hat)``, with ``delta`` bilinear on a regular
    grid (``grid1``, ``grid2`` in rad, ``delta`` of shape (n1, n2, 2) in rad) built
    by inverting the identified forward model.  ``geometry``: the nominal link angles
    (a :class:`spm_mechanism.kinematics.five_bar.Geometry`; None for right angles), whose
    inverse gives ``theta_hat``; model files keep it as ``info["link_angles_deg"]``.
    """

    frames: Frames
    error_vector: Array
    error_names: tuple[str, ...]
    grid1: Array
    grid2: Array
    delta: Array
    info: dict[str, Any] = field(default_factory=dict)
    method: str = "calibrated"
    geometry: Any = None
    _fast: tuple[Any, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # Plain-float copies for predict_one: numpy's per-call overhead dominates one pose.
        A, b = _frames_fast(self.frames)
        g1, g2 = self.grid1, self.grid2
        steps = (float(g1[-1] - g1[0]) / (len(g1) - 1), float(g2[-1] - g2[0]) / (len(g2) - 1))
        object.__setattr__(self, "_fast", (A, b, float(g1[0]), float(g2[0]), steps, len(g1), len(g2), self.delta.tolist()))

    def predict(self, q01: ArrayLike) -> Array:
        """Servo angles (N, 2) in rad."""
        th = ideal_angles(self.frames, q01, self.geometry)
        return th + _bilinear(self.grid1, self.grid2, self.delta, th)

    def predict_one(self, w: float, x: float, y: float, z: float) -> tuple[float, float]:
        """Servo angles in rad for one relative quaternion (plain floats, same result as :meth:`predict`)."""
        if self.geometry is not None:  # other link angles: no closed-form inverse
            t = self.predict(np.array([[w, x, y, z]]))[0]
            return float(t[0]), float(t[1])
        A, b, lo1, lo2, (h1, h2), n1, n2, d = self._fast
        t1, t2 = _ideal_one(A, b, w, x, y, z)
        u = min(max((t1 - lo1) / h1, 0.0), n1 - 1.0)
        v = min(max((t2 - lo2) / h2, 0.0), n2 - 1.0)
        i, j = min(int(u), n1 - 2), min(int(v), n2 - 2)
        a, c = u - i, v - j
        r0, r1 = d[i], d[i + 1]
        k00, k10, k01, k11 = (1 - a) * (1 - c), a * (1 - c), (1 - a) * c, a * c
        return (
            t1 + r0[j][0] * k00 + r1[j][0] * k10 + r0[j + 1][0] * k01 + r1[j + 1][0] * k11,
            t2 + r0[j][1] * k00 + r1[j][1] * k10 + r0[j + 1][1] * k01 + r1[j + 1][1] * k11,
        )


def quaternion_inputs(q: ArrayLike) -> Array:
    """The paper's MLP input: the relative quaternions ``(N, 4)`` as given, negated where ``w < 0``.

    The paper feeds the network "the relative quaternion (Q01)" and leaves its sign
    open; fixing it to ``w >= 0`` is our one choice (``q`` and ``-q`` are one rotation,
    so the network must not see both).  No normalisation and no scaling: the paper's
    sklearn defaults.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    return np.where(q[:, :1] < 0, -q, q)


def _bilinear(g1: Array, g2: Array, values: Array, pts: Array) -> Array:
    """Bilinear interpolation of ``values`` (n1, n2, k) on a regular grid at ``pts`` (N, 2); clamped."""
    n1, n2 = len(g1), len(g2)
    u = np.clip((pts[:, 0] - g1[0]) / (g1[-1] - g1[0]) * (n1 - 1), 0.0, n1 - 1.0)
    v = np.clip((pts[:, 1] - g2[0]) / (g2[-1] - g2[0]) * (n2 - 1), 0.0, n2 - 1.0)
    i = np.minimum(u.astype(np.int64), n1 - 2)
    j = np.minimum(v.astype(np.int64), n2 - 2)
    a, b = (u - i)[:, None], (v - j)[:, None]
    return (
        values[i, j] * (1 - a) * (1 - b)
        + values[i + 1, j] * a * (1 - b)
        + values[i, j + 1] * (1 - a) * b
        + values[i + 1, j + 1] * a * b
    )


Model = MLPModel | CalibratedModel


# --------------------------------------------------------------------------- model files


def _model_arrays(model: Model) -> tuple[dict[str, Any], dict[str, Array]]:
    frames = {"frames/chassis": model.frames.chassis, "frames/plate": model.frames.plate}
    if isinstance(model, MLPModel):
        arrays = {"mlp/W1": model.W1, "mlp/b1": model.b1, "mlp/W2": model.W2, "mlp/b2": model.b2}
        extra: dict[str, Any] = {"features": INPUT_FEATURES[model.inputs], "output_unit": "deg"}
        if model.base != "none":
            extra["base"] = model.base
        if model.inputs != "rotation-features":
            extra["inputs"] = model.inputs
    elif isinstance(model, CalibratedModel):
        arrays = {
            "calibrated/error_vector": model.error_vector,
            "calibrated/grid1": model.grid1,
            "calibrated/grid2": model.grid2,
            "calibrated/delta": model.delta,
        }
        extra = {"error_names": list(model.error_names), "output_unit": "rad"}
    else:
        raise TypeError(f"not a model: {type(model).__name__}")
    arrays = {**frames, **arrays}
    meta = {
        "format": MODEL_FORMAT,
        "version": MODEL_VERSION if "base" in extra or "inputs" in extra else 1,
        "method": model.method,
        **extra,
        "arrays": {k: {"dtype": str(v.dtype), "shape": list(v.shape)} for k, v in arrays.items()},
        "info": model.info,
    }
    return meta, arrays


def model_bytes(model: Model) -> bytes:
    """The model file's bytes: a zip of ``meta.json`` and one ``.npy`` per array."""
    meta, arrays = _model_arrays(model)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        info = zipfile.ZipInfo(_META_NAME, date_time=_ZIP_DATE)
        zf.writestr(info, json.dumps(meta, indent=2, sort_keys=True).encode())
        for name, arr in arrays.items():
            npy = io.BytesIO()
            np.lib.format.write_array(npy, np.ascontiguousarray(arr), allow_pickle=False)
            zf.writestr(zipfile.ZipInfo(name + ".npy", date_time=_ZIP_DATE), npy.getvalue())
    return buf.getvalue()


def save_model(model: Model, path: str | os.PathLike[str], *, force: bool = False) -> Path:
    """Write ``model`` to ``path`` whole or not at all; an existing file only when it is a
    model file of ours (:func:`is_model_file`), or ``force``."""
    return files.write_file(path, model_bytes(model), is_model_file, force=force)


def is_model_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a model file spm wrote: a zip archive whose ``meta.json`` says
    ``format = "spm-inverse-model"`` (the mark the writer looks for before replacing it)."""
    try:
        raw = files.read_bytes(path, "data_bytes")
        if raw[:4] not in _ZIP_MAGIC:
            return False
        with zipfile.ZipFile(io.BytesIO(raw)) as zf:
            info = zf.getinfo(_META_NAME)
            if info.file_size > 1 << 20:
                return False
            meta = json.loads(zf.read(info))
    except (OSError, KeyError, ValueError, RecursionError, zipfile.BadZipFile, zlib.error, RuntimeError,
            NotImplementedError, EOFError):
        return False
    return isinstance(meta, dict) and meta.get("format") == MODEL_FORMAT


#: A model file is at most this large, read and unpacked (the paper's MLP is 0.3 MB).
MAX_MODEL_BYTES = 256 * 2**20
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
_OUTPUT_UNIT = {"mlp": "deg", "calibrated": "rad"}


def _short(value: Any, n: int = 60) -> str:
    """``repr(value)`` cut to ``n`` characters: tampered metadata can hold anything, errors stay one line."""
    r = repr(value)
    return r if len(r) <= n else r[: n - 3] + "..."


def looks_like_model(path: str | os.PathLike[str]) -> bool:
    """True if ``path`` starts like a zip archive (a model file), False otherwise (or unreadable)."""
    try:
        return files.read_head(path, 4) in _ZIP_MAGIC
    except OSError:
        return False


def load_model(path: str | os.PathLike[str]) -> Model:
    """Read a model file written by :func:`save_model`.

    Everything in the file is checked before it is trusted: its size, that it is a
    zip archive (a CSV data set given instead is named as such), the metadata's
    every key and type, and each array's ``.npy`` header against the bytes the
    archive really holds before anything is allocated.

    Raises
    ------
    ModelError
        The file is missing, not a model archive, corrupt (bad CRC, truncated),
        of another format version, or its arrays do not match its metadata; one
        line naming the file and the offending entry.
    """
    p = Path(path)
    if p.is_dir():
        raise ModelError(f"{p}: is a folder, expected a model file from `spm identify`")
    try:
        size = p.stat().st_size
        if size > MAX_MODEL_BYTES:
            raise ModelError(f"{p}: {size} bytes, larger than any model file (at most {MAX_MODEL_BYTES})")
        raw = files.read_bytes(p, "data_bytes")
        if len(raw) > MAX_MODEL_BYTES:  # it grew since
            raise ModelError(f"{p}: {len(raw)} bytes, larger than any model file (at most {MAX_MODEL_BYTES})")
    except OSError as exc:
        raise ModelError(f"{p}: cannot read model file ({exc.strerror or exc})") from None
    if raw[:4] not in _ZIP_MAGIC:
        raise ModelError(f"{p}: {_not_a_model(raw)}")
    try:
        with zipfile.ZipFile(io.BytesIO(raw)) as zf:
            infos = {i.filename: i for i in zf.infolist()}
            unpacked = sum(i.file_size for i in infos.values())
            if unpacked > MAX_MODEL_BYTES:
                raise ModelError(f"{p}: unpacks to {unpacked} bytes, more than any model file (at most {MAX_MODEL_BYTES})")
            if _META_NAME not in infos:
                raise ModelError(f"{p}: not an spm model file (no {_META_NAME} inside)")
            try:
                meta = json.loads(zf.read(_META_NAME))
            except (ValueError, RecursionError) as exc:
                raise ModelError(f"{p}: {_META_NAME} is not valid JSON ({_short(str(exc), 120)})") from None
            specs = _check_meta(p, meta)
            arrays: dict[str, Array] = {}
            for name, (dtype, shape) in specs.items():
                member = name + ".npy"
                if member not in infos:
                    raise ModelError(f"{p}: array {name} listed in {_META_NAME} is missing")
                arr = _read_npy(p, zf, infos[member], name)
                if list(arr.shape) != shape or str(arr.dtype) != dtype:
                    raise ModelError(
                        f"{p}: array {name} has {arr.dtype}{list(arr.shape)}, {_META_NAME} says {dtype}{shape}"
                    )
                if not np.all(np.isfinite(arr)):
                    raise ModelError(f"{p}: array {name} holds non-finite values")
                arrays[name] = arr
    except ModelError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, ValueError, KeyError, OSError, NotImplementedError,
            zlib.error, RuntimeError) as exc:  # fmt: skip
        raise ModelError(f"{p}: corrupt model file ({exc.__class__.__name__}: {_short(str(exc), 120)})") from None
    return _model_from(p, meta, arrays)


def _not_a_model(raw: bytes) -> str:
    """Why ``raw`` (not a zip) is no model file, naming a data set CSV as such."""
    head = raw[:4096]
    try:
        first = head.decode("utf-8").splitlines()[0] if head.strip() else ""
    except (UnicodeDecodeError, IndexError):
        first = None
    if first is not None and first.replace(" ", "").startswith("path,t,q0w"):
        return (f"a data set CSV (header {_short(first, 50)}), not a model file; "
                "a model is the .npz that `spm identify --out` writes")  # fmt: skip
    if first is not None and "," in first:
        return f"a CSV or text file (first line {_short(first, 50)}), not a model file (a zip archive from `spm identify`)"
    return "corrupt model file (BadZipFile: File is not a zip file)"


def _check_meta(p: Path, meta: Any) -> dict[str, tuple[str, list[int]]]:
    """Validate the metadata's keys and types; the arrays it lists as ``name -> (dtype, shape)``."""
    if not isinstance(meta, dict):
        raise ModelError(f"{p}: format {type(meta).__name__!r}, expected {MODEL_FORMAT!r} ({_META_NAME} is no JSON object)")
    if meta.get("format") != MODEL_FORMAT:
        raise ModelError(f"{p}: format {_short(meta.get('format'))}, expected {MODEL_FORMAT!r}")
    version = meta.get("version")
    if type(version) is not int or version not in READ_VERSIONS:
        raise ModelError(f"{p}: model file version {_short(version)}, this spm reads version "
                         f"{' or '.join(str(v) for v in READ_VERSIONS)}")  # fmt: skip
    method = meta.get("method")
    if not isinstance(method, str) or method not in _OUTPUT_UNIT:
        raise ModelError(f"{p}: unknown method {_short(method)}, expected 'mlp' or 'calibrated'")
    if meta.get("output_unit") != _OUTPUT_UNIT[method]:
        raise ModelError(f"{p}: output_unit {_short(meta.get('output_unit'))}, a {method} model gives {_OUTPUT_UNIT[method]!r}")
    if not isinstance(meta.get("info", {}), dict):
        raise ModelError(f"{p}: info is {type(meta['info']).__name__}, expected a JSON object")
    if "inputs" in meta and (method != "mlp" or version < 2 or meta["inputs"] not in MLP_INPUTS):
        raise ModelError(f"{p}: inputs {_short(meta['inputs'])} in a version {version} {method} model, expected one of "
                         f"{', '.join(MLP_INPUTS)} in a version 2 mlp model")  # fmt: skip
    want = INPUT_FEATURES[meta.get("inputs", "rotation-features")]
    if method == "mlp" and meta.get("features") != want:
        raise ModelError(f"{p}: features {_short(meta.get('features'))}, expected {want!r}")
    if "base" in meta and (method != "mlp" or version < 2 or meta["base"] not in MLP_BASES):
        raise ModelError(f"{p}: base {_short(meta['base'])} in a version {version} {method} model, expected one of "
                         f"{', '.join(MLP_BASES)} in a version 2 mlp model")  # fmt: skip
    if method == "calibrated":
        names = meta.get("error_names", [])
        if not (isinstance(names, list) and all(isinstance(n, str) and len(n) <= 100 for n in names)):
            raise ModelError(f"{p}: error_names {_short(names)}, expected a list of names")
    listed = meta.get("arrays")
    if not isinstance(listed, dict):
        raise ModelError(f"{p}: arrays {_short(listed)}, expected a JSON object of name -> {{dtype, shape}}")
    specs: dict[str, tuple[str, list[int]]] = {}
    for name, spec in listed.items():
        if not (name.startswith("frames/") or name.startswith(f"{method}/")):
            raise ModelError(f"{p}: array {_short(name)} is no part of a {method} model")
        shape = spec.get("shape") if isinstance(spec, dict) else None
        dtype = spec.get("dtype") if isinstance(spec, dict) else None
        if not (isinstance(shape, list) and len(shape) <= 8
                and all(type(s) is int and 0 <= s <= MAX_MODEL_BYTES for s in shape)):  # fmt: skip
            raise ModelError(f"{p}: array {_short(name)}: shape {_short(shape)} is not a list of sizes")
        if dtype != "float64":
            raise ModelError(f"{p}: array {_short(name)}: dtype {_short(dtype)}, model arrays are 'float64'")
        specs[name] = (dtype, shape)
    return specs


def _read_npy(p: Path, zf: zipfile.ZipFile, info: zipfile.ZipInfo, name: str) -> Array:
    """One ``.npy`` member, its header checked against the member's size before anything is allocated."""
    fmt = np.lib.format
    with zf.open(info) as fh:
        version = fmt.read_magic(fh)
        if version == (1, 0):
            shape, fortran, dtype = fmt.read_array_header_1_0(fh)
        elif version == (2, 0):
            shape, fortran, dtype = fmt.read_array_header_2_0(fh)
        else:
            raise ModelError(f"{p}: array {name}: .npy format version {version} is not supported")
        if dtype != np.dtype("<f8"):
            raise ModelError(f"{p}: array {name}: .npy dtype {dtype.str}, model arrays are little-endian float64")
        offset = fh.tell()
        count = math.prod(shape)
        held = info.file_size - offset
        if count * dtype.itemsize != held:
            raise ModelError(f"{p}: array {name}: its .npy header claims shape {list(shape)} "
                             f"({count * dtype.itemsize} bytes), the archive holds {held} bytes")  # fmt: skip
        data = fh.read(held)
        if len(data) != held or fh.read(1):  # reading to the end also checks the CRC
            raise ModelError(f"{p}: array {name}: truncated")
    arr = np.frombuffer(data, dtype=dtype)
    arr = arr.reshape(shape[::-1]).T if fortran else arr.reshape(shape)
    return np.ascontiguousarray(arr).copy()


def _need(p: Path, arrays: Mapping[str, Array], name: str, shape: tuple[int | None, ...]) -> Array:
    if name not in arrays:
        raise ModelError(f"{p}: array {name} is missing")
    arr = arrays[name]
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        raise ModelError(f"{p}: array {name} has shape {list(arr.shape)}, expected {list(shape)}")
    return arr


def _regular_grid(p: Path, name: str, g: Array) -> Array:
    """A correction-table axis: at least 2 points, strictly increasing, evenly spaced (``predict_one`` relies on it)."""
    if len(g) < 2:
        raise ModelError(f"{p}: array {name} needs at least 2 points, has {len(g)}")
    step = np.diff(g)
    if not np.all(step > 0) or not np.allclose(step, step[0], rtol=1e-9, atol=0.0):
        raise ModelError(f"{p}: array {name} is not an evenly spaced, increasing grid "
                         f"(steps {float(step.min()):g} to {float(step.max()):g})")  # fmt: skip
    if np.any(np.abs(g) > 2 * math.pi):
        raise ModelError(f"{p}: array {name} spans {float(g[0]):g} to {float(g[-1]):g} rad, beyond one turn")
    return g


def _model_from(p: Path, meta: dict[str, Any], arrays: Mapping[str, Array]) -> Model:
    frames = Frames(_need(p, arrays, "frames/chassis", (3, 3)), _need(p, arrays, "frames/plate", (3, 3)))
    for name, R in (("chassis", frames.chassis), ("plate", frames.plate)):
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ModelError(f"{p}: frames/{name} is not a rotation matrix")
    info = dict(meta.get("info", {}))
    method = meta.get("method")
    if method == "mlp":
        inputs = str(meta.get("inputs", "rotation-features"))
        if meta.get("features") != INPUT_FEATURES[inputs]:
            raise ModelError(f"{p}: features {meta.get('features')!r}, expected {INPUT_FEATURES[inputs]!r}")
        W1 = _need(p, arrays, "mlp/W1", (_INPUT_SIZE[inputs], None))
        h = W1.shape[1]
        if h < 1:
            raise ModelError(f"{p}: array mlp/W1 has no hidden units")
        return MLPModel(
            W1, _need(p, arrays, "mlp/b1", (h,)), _need(p, arrays, "mlp/W2", (h, 2)),
            _need(p, arrays, "mlp/b2", (2,)), frames, info, base=str(meta.get("base", "none")),
            inputs=inputs,
        )  # fmt: skip
    if method == "calibrated":
        g1 = _regular_grid(p, "calibrated/grid1", _need(p, arrays, "calibrated/grid1", (None,)))
        g2 = _regular_grid(p, "calibrated/grid2", _need(p, arrays, "calibrated/grid2", (None,)))
        names = tuple(str(n) for n in meta.get("error_names", []))
        vec = _need(p, arrays, "calibrated/error_vector", (len(names),))
        return CalibratedModel(
            frames, vec, names, g1, g2, _need(p, arrays, "calibrated/delta", (len(g1), len(g2), 2)), info,
            geometry=_link_angles(p, info),
        )
    raise ModelError(f"{p}: unknown method {method!r}, expected 'mlp' or 'calibrated'")


def _link_angles(p: Path, info: dict[str, Any]) -> Any:
    """The nominal geometry a calibrated model's ``info`` names (None: right angles)."""
    if "link_angles_deg" not in info:
        return None
    from spm_mechanism.kinematics.five_bar import Geometry, KinematicsError

    a = info["link_angles_deg"]
    if not (isinstance(a, list) and len(a) == 5 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in a)):
        raise ModelError(f"{p}: info.link_angles_deg {_short(a)}, expected 5 link angles in degrees")
    try:
        g = Geometry(*(math.radians(x) for x in a))
    except KinematicsError as exc:
        raise ModelError(f"{p}: info.link_angles_deg: {exc}") from None
    return None if g.right_angled else g
