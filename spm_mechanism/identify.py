"""Identification of the SPM's inverse kinematics from mocap data, and model files.

Two methods map the measured relative rotation ``Q01`` (plate marker body in the
chassis marker body frame) to the servo angles ``theta1, theta2``:

``mlp``
    The paper's model: a scikit-learn ``MLPRegressor`` (2700 tanh units, adam,
    ``tol=1e-3``, ``max_iter=1000``) from sign-independent features of ``Q01``
    (:func:`spm_mechanism.dataset.features`) to the angles in degrees (``tol`` is
    an absolute loss threshold, so the output unit matters).  Inference is plain
    numpy.
``calibrated``
    Identify the mechanism instead of a black box: the constant rotations
    between the marker frames and the mechanism frames and the plant's geometric
    errors (servo zero offsets, hinge-axis tilts and offsets) by nonlinear least
    squares on :func:`spm_mechanism.plant.plate_rotation_with`.  Its inverse is
    the ideal closed-form inverse plus a correction table over the workspace.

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
import threading
import time
import zipfile
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spm_mechanism.dataset import Dataset, atomic_write_bytes, features, features_one, path_split, random_split
from spm_mechanism.rotations import quat_to_matrix

Array = NDArray[np.float64]

MODEL_FORMAT = "spm-inverse-model"
MODEL_VERSION = 1
FEATURES_ID = "quat-outer-upper-v1"
_META_NAME = "meta.json"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # fixed, so the same model always gives the same bytes


class ModelError(ValueError):
    """A model file that cannot be used (corrupt, wrong version, wrong contents)."""


class IdentifyError(ValueError):
    """Training data or options that cannot give a model."""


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


@dataclass(frozen=True, slots=True)
class MLPModel:
    """One-hidden-layer tanh network, ``theta_deg = tanh(f W1 + b1) W2 + b2``.

    Input scaling is folded into ``W1`` and ``b1``.  ``info`` holds the training
    record (JSON-serialisable).
    """

    W1: Array
    b1: Array
    W2: Array
    b2: Array
    frames: Frames
    info: dict[str, Any] = field(default_factory=dict)
    method: str = "mlp"

    def predict(self, q01: ArrayLike) -> Array:
        """Servo angles (N, 2) in rad."""
        f = features(np.atleast_2d(np.asarray(q01, dtype=float)))
        h = np.tanh(f @ self.W1 + self.b1)
        return np.radians(h @ self.W2 + self.b2)

    def predict_one(self, w: float, x: float, y: float, z: float) -> tuple[float, float]:
        """Servo angles in rad for one relative quaternion."""
        h = np.dot(features_one(w, x, y, z), self.W1)
        h += self.b1
        np.tanh(h, out=h)
        out = np.dot(h, self.W2)
        return math.radians(out[0] + self.b2[0]), math.radians(out[1] + self.b2[1])


@dataclass(frozen=True, slots=True)
class CalibratedModel:
    """Identified mechanism: frames, plant errors, and a fast inverse.

    Prediction: ``P = A Q01 B^T``, its normal through the ideal closed-form
    inverse gives ``theta_hat``; the identified mechanism needs
    ``theta = theta_hat + delta(theta_hat)``, with ``delta`` bilinear on a regular
    grid (``grid1``, ``grid2`` in rad, ``delta`` of shape (n1, n2, 2) in rad) built
    by inverting the identified forward model.  ``geometry``: the nominal link angles
    (a :class:`spm_mechanism.kinematics.Geometry`; None for right angles), whose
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
        A = self.frames.chassis.tolist()
        b = self.frames.plate[2].tolist()  # B^T e_z: the plate normal in the plate marker frame
        g1, g2 = self.grid1, self.grid2
        steps = (float(g1[-1] - g1[0]) / (len(g1) - 1), float(g2[-1] - g2[0]) / (len(g2) - 1))
        object.__setattr__(self, "_fast", (A, b, float(g1[0]), float(g2[0]), steps, len(g1), len(g2), self.delta.tolist()))

    def predict(self, q01: ArrayLike) -> Array:
        """Servo angles (N, 2) in rad."""
        from spm_mechanism import kinematics

        P = self.frames.to_mechanism(quat_to_matrix(np.atleast_2d(np.asarray(q01, dtype=float))))
        t1, t2 = kinematics.inverse(P[..., :, 2], self.geometry)
        th = np.stack([np.asarray(t1, dtype=float), np.asarray(t2, dtype=float)], axis=-1)
        return th + _bilinear(self.grid1, self.grid2, self.delta, th)

    def predict_one(self, w: float, x: float, y: float, z: float) -> tuple[float, float]:
        """Servo angles in rad for one relative quaternion (plain floats, same result as :meth:`predict`)."""
        if self.geometry is not None:  # other link angles: no closed-form inverse
            t = self.predict(np.array([[w, x, y, z]]))[0]
            return float(t[0]), float(t[1])
        A, b, lo1, lo2, (h1, h2), n1, n2, d = self._fast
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
            from spm_mechanism.kinematics import KinematicsError

            raise KinematicsError(f"normal {[round(nx, 6), round(ny, 6), round(nz, 6)]} has Nz <= 0: outside the working branch")
        t1 = math.atan2(0.0 - ny * nz, nx * nx + nz * nz)  # kinematics.inverse, the working branch
        t2 = math.atan2(nx, nz)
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
        extra: dict[str, Any] = {"features": FEATURES_ID, "output_unit": "deg"}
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
        "version": MODEL_VERSION,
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


def save_model(model: Model, path: str | os.PathLike[str]) -> Path:
    """Write ``model`` to ``path`` through a temporary file (never half-written)."""
    p = Path(path)
    atomic_write_bytes(p, model_bytes(model))
    return p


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
        with open(path, "rb") as fh:
            return fh.read(4) in _ZIP_MAGIC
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
        raw = p.read_bytes()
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
    if type(version) is not int or version != MODEL_VERSION:
        raise ModelError(f"{p}: model file version {_short(version)}, this spm reads version {MODEL_VERSION}")
    method = meta.get("method")
    if not isinstance(method, str) or method not in _OUTPUT_UNIT:
        raise ModelError(f"{p}: unknown method {_short(method)}, expected 'mlp' or 'calibrated'")
    if meta.get("output_unit") != _OUTPUT_UNIT[method]:
        raise ModelError(f"{p}: output_unit {_short(meta.get('output_unit'))}, a {method} model gives {_OUTPUT_UNIT[method]!r}")
    if not isinstance(meta.get("info", {}), dict):
        raise ModelError(f"{p}: info is {type(meta['info']).__name__}, expected a JSON object")
    if method == "mlp" and meta.get("features") != FEATURES_ID:
        raise ModelError(f"{p}: features {_short(meta.get('features'))}, expected {FEATURES_ID!r}")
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
        if meta.get("features") != FEATURES_ID:
            raise ModelError(f"{p}: features {meta.get('features')!r}, expected {FEATURES_ID!r}")
        W1 = _need(p, arrays, "mlp/W1", (10, None))
        h = W1.shape[1]
        if h < 1:
            raise ModelError(f"{p}: array mlp/W1 has no hidden units")
        return MLPModel(
            W1, _need(p, arrays, "mlp/b1", (h,)), _need(p, arrays, "mlp/W2", (h, 2)),
            _need(p, arrays, "mlp/b2", (2,)), frames, info,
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
    from spm_mechanism.kinematics import Geometry, KinematicsError

    a = info["link_angles_deg"]
    if not (isinstance(a, list) and len(a) == 5 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in a)):
        raise ModelError(f"{p}: info.link_angles_deg {_short(a)}, expected 5 link angles in degrees")
    try:
        g = Geometry(*(math.radians(x) for x in a))
    except KinematicsError as exc:
        raise ModelError(f"{p}: info.link_angles_deg: {exc}") from None
    return None if g.right_angled else g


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
    :class:`spm_mechanism.kinematics.Geometry`; default right angles).

    The ``mlp`` model does not need them to predict; the controller does, to
    turn a desired plate orientation in the chassis frame into a desired ``Q01``.
    """
    from scipy.optimize import least_squares

    from spm_mechanism import kinematics

    Q = quat_to_matrix(np.asarray(q01, dtype=float))
    th = np.asarray(theta, dtype=float)
    idx = _subsample(len(Q), max_rows)
    Q, th = Q[idx], th[idx]
    P = kinematics.forward(th[:, 0], th[:, 1], geometry)
    f0 = initial_frames(Q, P, seed=seed)

    def resid(x: Array) -> Array:
        A, B = _from_rotvec(x[:3]), _from_rotvec(x[3:])
        return _skew_residual(np.swapaxes(Q, -1, -2) @ (A.T @ P @ B)).ravel()

    x0 = np.concatenate([_rotvec(f0.chassis), _rotvec(f0.plate)])
    sol = least_squares(resid, x0, method="lm", x_scale=1.0)
    return Frames(_from_rotvec(sol.x[:3]), _from_rotvec(sol.x[3:]))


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
    X = features(data.q01)
    y = np.degrees(data.theta)
    mean, scale = X.mean(axis=0), X.std(axis=0)
    scale = np.where(scale > 1e-9, scale, 1.0)
    reg = MLPRegressor(
        hidden_layer_sizes=(config.hidden,), activation="tanh", solver="adam",
        tol=config.tol, max_iter=config.max_iter, random_state=config.seed,
    )  # fmt: skip
    failure: list[BaseException] = []

    def work() -> None:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                reg.fit((X - mean) / scale, y)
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
    # Fold the input standardisation into the first layer.
    W1f = W1 / scale[:, None]
    b1f = b1 - (mean / scale) @ W1
    frames = fit_frames(data.q01, data.theta, seed=config.seed)
    info = {
        "hidden": config.hidden, "activation": "tanh", "solver": "adam", "tol": config.tol,
        "max_iter": config.max_iter, "seed": config.seed, "epochs": int(reg.n_iter_),
        "final_loss": float(reg.loss_), "rows": len(data), "train_seconds": seconds,
    }  # fmt: skip
    return MLPModel(W1f, b1f, W2.copy(), b2.copy(), frames, info)


# --------------------------------------------------------------------------- calibrated


@dataclass(frozen=True, slots=True)
class CalibratedConfig:
    """Settings of the ``calibrated`` method.

    Attributes
    ----------
    params : tuple of str
        The error groups of :mod:`spm_mechanism.calibrate` to identify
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
    geometry : spm_mechanism.kinematics.Geometry or None
        The nominal link angles the errors are relative to (None: right angles).
    """

    params: tuple[str, ...] = ("servo_zero_offsets", "hinge_tilts", "hinge_offsets", "compliance")
    max_rows: int = 3000
    prior: float = 1e-4
    grid_step_deg: float = 1.0
    max_nfev: int = 100
    seed: int = 0
    residual_degree: int = 4
    geometry: Any = None




def fit_calibrated(
    data: Dataset,
    config: CalibratedConfig = CalibratedConfig(),
    *,
    on_step: Callable[[str], None] | None = None,
) -> CalibratedModel:
    """Identify frames and the general error model by least squares, then build the inverse table.

    See :mod:`spm_mechanism.calibrate`: hinge lines (4 parameters each), servo zero
    offsets, both marker frames and the compliance under payload gravity, fitted by
    Levenberg-Marquardt with an analytic / batched Jacobian and a weak prior; a smooth
    polynomial residual on top; parameter uncertainties and the Jacobian's singular
    values in ``info``.
    """
    from spm_mechanism import calibrate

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
    from spm_mechanism import kinematics
    from spm_mechanism.plant import PlantErrors, plate_rotation_with

    lo = np.asarray(theta_lo, dtype=float) - math.radians(3.0)
    hi = np.asarray(theta_hi, dtype=float) + math.radians(3.0)
    h = math.radians(grid_step_deg)
    g1 = np.linspace(lo[0], hi[0], max(2, int(math.ceil((hi[0] - lo[0]) / h)) + 1))
    g2 = np.linspace(lo[1], hi[1], max(2, int(math.ceil((hi[1] - lo[1]) / h)) + 1))
    G = np.stack(np.meshgrid(g1, g2, indexing="ij"), axis=-1).reshape(-1, 2)
    th_true = G.copy()
    for _ in range(12):  # fixed point theta <- theta + (target - theta_hat(theta)): the map is near identity
        P = plate_rotation_with(errors, th_true[:, 0], th_true[:, 1])
        t1, t2 = kinematics.inverse(P[..., :, 2])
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

    ``"mlp"``: the small rotation-feature network of :mod:`spm_mechanism.mlp` (settings
    ``net``, a :class:`~spm_mechanism.mlp.NetConfig`); ``"paper-mlp"``: the paper's
    scikit-learn network (settings ``mlp``); ``"calibrated"``: the general error model
    (settings ``calibrated``).
    """
    if method == "paper-mlp":
        cb = None if progress is None else (lambda k, n: progress("epochs", k, n))
        return fit_mlp(data, mlp, on_epoch=cb)
    if method == "mlp":
        from spm_mechanism import mlp as mlpmod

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
    seconds = time.perf_counter() - t0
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

    Each profile (:class:`spm_mechanism.control.Profile`) is sampled at ``rate``
    for ``duration`` s; the plate comes from ``plate_rotation(theta1, theta2)``
    (e.g. :func:`spm_mechanism.kinematics.forward` or
    ``functools.partial(plate_rotation_with, errors)``), the mocap quaternions
    from ``frames`` and a chassis pose ``world`` in the mocap world, with
    isotropic orientation noise of ``noise_rad`` per axis and random signs (as a
    mocap system may send).  The recorded servo angles are rounded to
    ``quantum_rad`` (the XM430's tick is 2 pi / 4096) when it is positive.  For
    tests and benchmarks.
    """
    rng = np.random.default_rng(seed)
    from spm_mechanism.rotations import quat_from_matrix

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
