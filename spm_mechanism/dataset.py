"""Data sets of the rig for identification: the CSV of ``spm collect`` and its JSON sidecar.

The CSV has exactly the columns :data:`COLUMNS` (angles in degrees, quaternions
Hamilton, scalar first)::

    path,t,q0w,q0x,q0y,q0z,q1w,q1x,q1y,q1z,theta1,theta2

``q0`` is the chassis rigid body and ``q1`` the plate rigid body as the mocap
system reports them; their marker frames need not match the mechanism's frames.
``theta1, theta2`` are the servos' present positions.  The two theta columns may
be missing in a file given to ``spm predict``.  The metadata (rates, profiles,
seed, source) lives in a sidecar next to the CSV, ``DATA.csv`` -> ``DATA.csv.json``.

In memory everything is radians.  The model input is the relative rotation
``Q01 = conj(Q0) * Q1``; :func:`features` makes it independent of the sign a
mocap system happens to send (``q`` and ``-q`` are the same rotation).

A ground-floor module (plants, identification and control all read or write data sets):
may import kinematics and files.

>>> import numpy as np
>>> q = np.array([0.9, 0.1, -0.3, 0.2]); q /= np.linalg.norm(q)
>>> bool(np.array_equal(features(q), features(-q)))
True
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spm_mechanism import files
from spm_mechanism.kinematics.rotations import quat_conj, quat_mul, quat_normalize

Array = NDArray[np.float64]

COLUMNS: tuple[str, ...] = (
    "path", "t",
    "q0w", "q0x", "q0y", "q0z",
    "q1w", "q1x", "q1y", "q1z",
    "theta1", "theta2",
)  # fmt: skip
INPUT_COLUMNS: tuple[str, ...] = COLUMNS[:10]
SIDECAR_SUFFIX = ".json"

# Upper triangle of q q^T, in this order: the feature layout of every model file.
_IU = np.triu_indices(4)
N_FEATURES = len(_IU[0])  # 10


class DatasetError(ValueError):
    """A data file that cannot be used; the message names the file, line and column."""


@dataclass(frozen=True, slots=True)
class Dataset:
    """Samples of one identification run (radians, seconds).

    Attributes
    ----------
    path : (N,) int array
        Index of the velocity profile (path) each sample belongs to.
    t : (N,) float array
        Time in s since the start of its path.
    q0, q1 : (N, 4) float arrays
        Chassis and plate rigid-body quaternions from mocap, ``(w, x, y, z)``.
    theta : (N, 2) float array or None
        Servo present positions in rad; ``None`` for prediction inputs.
    meta : dict
        The sidecar's metadata (JSON-serialisable).
    """

    path: NDArray[np.int64]
    t: Array
    q0: Array
    q1: Array
    theta: Array | None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.t)
        shapes = {"path": (self.path.shape, (n,)), "q0": (self.q0.shape, (n, 4)), "q1": (self.q1.shape, (n, 4))}
        if self.theta is not None:
            shapes["theta"] = (self.theta.shape, (n, 2))
        for name, (got, want) in shapes.items():
            if got != want:
                raise DatasetError(f"dataset field {name} has shape {got}, expected {want}")

    def __len__(self) -> int:
        return len(self.t)

    @property
    def q01(self) -> Array:
        """Relative rotation ``conj(Q0) * Q1`` (plate body in the chassis body frame)."""
        return relative_quaternion(self.q0, self.q1)

    def subset(self, index: ArrayLike) -> Dataset:
        """Rows ``index`` (a boolean mask or integer indices), same metadata."""
        i = np.asarray(index)
        return Dataset(
            self.path[i], self.t[i], self.q0[i], self.q1[i],
            None if self.theta is None else self.theta[i], dict(self.meta),
        )  # fmt: skip

    @property
    def paths(self) -> NDArray[np.int64]:
        """The distinct path indices, sorted."""
        return np.unique(self.path)


def relative_quaternion(q0: ArrayLike, q1: ArrayLike) -> Array:
    """``conj(q0) * q1``, normalised: ``q1``'s orientation in ``q0``'s frame."""
    return quat_normalize(quat_mul(quat_conj(quat_normalize(q0)), quat_normalize(q1)))


def features(q: ArrayLike) -> Array:
    """Sign-independent, continuous features of unit quaternions ``(..., 4)``.

    The 10 entries of the upper triangle of ``q q^T`` (row-major: ww, wx, wy, wz,
    xx, xy, xz, yy, yz, zz).  They are even in ``q`` and the rotation matrix is a
    linear function of them, so nothing is lost; unlike ``canonical(q)`` they do
    not jump where ``w`` changes sign.

    >>> features([1.0, 0.0, 0.0, 0.0]).tolist()
    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    """
    q = quat_normalize(q)
    outer = q[..., :, None] * q[..., None, :]
    return outer[..., _IU[0], _IU[1]]


def features_one(w: float, x: float, y: float, z: float) -> list[float]:
    """:func:`features` of one quaternion with plain floats (the fast path of a control loop)."""
    n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w * n, x * n, y * n, z * n
    return [w * w, w * x, w * y, w * z, x * x, x * y, x * z, y * y, y * z, z * z]


def sidecar_path(csv_path: str | os.PathLike[str]) -> Path:
    """The JSON metadata file next to ``csv_path`` (``DATA.csv`` -> ``DATA.csv.json``)."""
    p = Path(csv_path)
    return p.with_name(p.name + SIDECAR_SUFFIX)


def to_csv_text(data: Dataset) -> str:
    """The CSV text of ``data`` (``repr``-exact floats, angles in degrees)."""
    if data.theta is None:
        raise DatasetError("dataset has no theta columns to write")
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    deg = np.degrees(data.theta)
    for i in range(len(data)):
        writer.writerow(
            [int(data.path[i]), repr(float(data.t[i]))]
            + [repr(float(v)) for v in data.q0[i]]
            + [repr(float(v)) for v in data.q1[i]]
            + [repr(float(deg[i, 0])), repr(float(deg[i, 1]))]
        )
    return buf.getvalue()


def _sidecar_meta(side: Path) -> Any:
    """The parsed sidecar at ``side`` (``None`` when it cannot be read as JSON)."""
    try:
        return json.loads(files.read_bytes(side))
    except (OSError, ValueError, RecursionError):
        return None


def is_dataset_file(path: Path) -> bool:
    """Whether ``path`` (a CSV or its sidecar) belongs to a data set :func:`write` wrote: the
    CSV's header is :data:`COLUMNS` and the sidecar beside it a JSON object (its metadata)."""
    csv_path = path.with_name(path.name[: -len(SIDECAR_SUFFIX)]) if path.name.endswith(SIDECAR_SUFFIX) else path
    if not isinstance(_sidecar_meta(sidecar_path(csv_path)), dict):
        return False
    try:
        head = files.read_head(csv_path, 256)
    except OSError:
        return False
    return head.split(b"\n", 1)[0].strip() == ",".join(COLUMNS).encode()


def write(data: Dataset, csv_path: str | os.PathLike[str], *, force: bool = False) -> tuple[Path, Path]:
    """Write ``data`` as CSV plus sidecar, whole or not at all (the sidecar moved into place last,
    so a CSV with a sidecar is complete).

    An existing data set is replaced only when it is one of ours (:func:`is_dataset_file`),
    or ``force``.  Returns the CSV and sidecar paths.
    """
    p = Path(csv_path)
    side = sidecar_path(p)
    text = files.json_text(data.meta, indent=2, sort_keys=True) + "\n"  # JSON has no NaN: null
    files.write_together({p: to_csv_text(data).encode(), side: text.encode()}, is_dataset_file, force=force)
    return p, side


def numeric_rows(
    path: Path, header: list[str], rows: list[list[str]], error: type[Exception],
    bounds: dict[str, float] | None = None,
) -> np.ndarray:  # fmt: skip
    """The data rows of a CSV (after its header line) as a float array.

    Raises ``error`` naming the file, line and column of the first row with the
    wrong number of fields, a cell that is not a finite number, or (``bounds``:
    column name -> largest magnitude) a number out of bounds.
    """
    values = np.empty((len(rows), len(header)))
    for i, row in enumerate(rows):
        if len(row) != len(header):
            raise error(f"{path}: line {i + 2}: {len(row)} fields, expected {len(header)}")
        for j, cell in enumerate(row):
            try:
                values[i, j] = float(cell)
            except ValueError:
                shown = cell if len(cell) <= 40 else f"{cell[:40]}... ({len(cell)} characters)"
                raise error(f"{path}: line {i + 2}: column {header[j]}: {shown!r} is not a number") from None
    bad = ~np.isfinite(values)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise error(f"{path}: line {i + 2}: column {header[j]}: {values[i, j]} is not finite")
    for j, name in enumerate(header):
        limit = (bounds or {}).get(name)
        if limit is not None and len(values) and np.any(np.abs(values[:, j]) > limit):
            i = int(np.argmax(np.abs(values[:, j]) > limit))
            raise error(f"{path}: line {i + 2}: column {name}: {values[i, j]:g} is out of bounds (|{name}| <= {limit:g})")
    return values


def csv_rows(path: Path, text: str, error: type[Exception]) -> list[list[str]]:
    """The rows of CSV ``text`` (blank lines dropped); ``error`` names the line of a malformed one."""
    reader = csv.reader(io.StringIO(text))
    rows: list[list[str]] = []
    try:
        for row in reader:
            if row:
                rows.append(row)
    except csv.Error as exc:  # e.g. a field over csv.field_size_limit() (131,072 characters)
        raise error(f"{path}: line {reader.line_num}: {exc}") from None
    return rows


def read_csv_text(path: Path, error: type[Exception], what: str = "a CSV file") -> str:
    """The UTF-8 text of ``path``; ``error`` (one line) for a folder, an unreadable or binary file, a zip."""
    if path.is_dir():
        raise error(f"{path}: is a folder, expected {what}")
    try:
        raw = files.read_bytes(path, "data_bytes")
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None
    if raw[:2] == b"PK":
        raise error(f"{path}: is a zip archive (a model file from `spm identify`?), expected {what}")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}), expected {what}") from None


#: Largest magnitudes a data set may hold, per column: path indices fit an int32, times are
#: under 1e9 s, a quaternion component under 1e6 (its norm then cannot overflow), and a servo
#: angle is within one turn each way (degrees).
BOUNDS: dict[str, float] = {
    "path": 2.0**31 - 1, "t": 1e9, **{c: 1e6 for c in COLUMNS[2:10]}, "theta1": 360.0, "theta2": 360.0,
}  # fmt: skip


def read(csv_path: str | os.PathLike[str], *, require_theta: bool = True) -> Dataset:
    """Read a data set written by :func:`write` (or by hand, same columns).

    Parameters
    ----------
    csv_path : path
        The CSV file; its sidecar is read when present.
    require_theta : bool
        When False the ``theta1, theta2`` columns are optional (prediction input).

    Raises
    ------
    DatasetError
        Missing file, a folder or a zip archive (a model file) given instead,
        not UTF-8, a field over the csv module's limit, wrong header, a
        non-numeric, non-finite or out-of-bounds cell (:data:`BOUNDS`), a zero
        quaternion; the message names the file, line and column.
    """
    p = Path(csv_path)
    rows = csv_rows(p, read_csv_text(p, DatasetError, "a data set CSV"), DatasetError)
    if not rows:
        raise DatasetError(f"{p}: empty file, expected header {','.join(COLUMNS)}")
    header = [h.strip() for h in rows[0]]
    if header == list(COLUMNS):
        has_theta = True
    elif header == list(INPUT_COLUMNS) and not require_theta:
        has_theta = False
    else:
        want = ",".join(COLUMNS) if require_theta else f"{','.join(INPUT_COLUMNS)}[,theta1,theta2]"
        raise DatasetError(f"{p}: line 1: header {','.join(header)!r}, expected {want!r}")
    body = rows[1:]
    if not body:
        raise DatasetError(f"{p}: no data rows")
    values = numeric_rows(p, header, body, DatasetError, BOUNDS)
    path_col = values[:, 0]
    if np.any(path_col != np.round(path_col)):
        i = int(np.argmax(path_col != np.round(path_col)))
        raise DatasetError(f"{p}: line {i + 2}: column path: {path_col[i]} is not an integer")
    q0, q1 = values[:, 2:6], values[:, 6:10]
    for name, q in (("q0", q0), ("q1", q1)):
        norm = np.linalg.norm(q, axis=1)
        if np.any(norm < 1e-6):
            i = int(np.argmax(norm < 1e-6))
            raise DatasetError(f"{p}: line {i + 2}: quaternion {name} has norm {norm[i]:.3g}")
    meta: dict[str, Any] = {}
    side = sidecar_path(p)
    if side.exists() or side.is_symlink():
        try:
            meta = json.loads(files.read_bytes(side))
        except OSError as exc:
            raise DatasetError(f"{side}: cannot read the sidecar ({exc.strerror or exc})") from None
        except (ValueError, RecursionError) as exc:
            raise DatasetError(f"{side}: not valid JSON ({' '.join(str(exc).split())[:200]})") from None
        if not isinstance(meta, dict):
            raise DatasetError(f"{side}: expected a JSON object, got {type(meta).__name__}")
    theta = np.radians(values[:, 10:12]) if has_theta else None
    return Dataset(path_col.astype(np.int64), values[:, 1].copy(), q0.copy(), q1.copy(), theta, meta)


def path_split(data: Dataset, test_fraction: float = 0.2, seed: int = 0) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Train/test masks holding out whole paths (at least one path each side).

    Random row splits of a continuous trajectory put each test sample's
    neighbours into the training set; holding out whole paths does not.
    """
    paths = data.paths
    if len(paths) < 2:
        raise DatasetError(f"held-out-path split needs at least 2 paths, the data set has {len(paths)}")
    rng = np.random.default_rng(seed)
    n_test = min(len(paths) - 1, max(1, round(test_fraction * len(paths))))
    test_paths = rng.choice(paths, size=n_test, replace=False)
    test = np.isin(data.path, test_paths)
    return ~test, test


def random_split(data: Dataset, test_fraction: float = 0.2, seed: int = 0) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Train/test masks of the paper's random row split (80/20 by default)."""
    n = len(data)
    rng = np.random.default_rng(seed)
    test = np.zeros(n, dtype=bool)
    test[rng.permutation(n)[: max(1, round(test_fraction * n))]] = True
    return ~test, test
