"""Desired plate orientations over time: Euler convention, built-in paths, CSV files, projection.

Trajectories give the desired plate frame ``P_d`` in the mechanism's chassis frame (the
:mod:`spm_mechanism.kinematics.five_bar` convention).  Euler angles are intrinsic z-y'-x'' (yaw,
pitch, roll): ``P = Rz(yaw) Ry(pitch) Rx(roll)``, reported as ``(roll, pitch, yaw)``.  In
this convention the mechanism's reachable set is ``yaw = 0``, ``P = Ry(pitch) Rx(roll)``
(the plate x axis stays in the chassis x-z plane).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spm_mechanism.dataset import csv_rows, numeric_rows, read_csv_text
from spm_mechanism.kinematics.rotations import quat_from_matrix, quat_to_matrix, rot_x, rot_y, rot_z

Array = NDArray[np.float64]

BUILTIN_TRAJECTORIES = ("euler-sweep", "normal-circle")
PROJECTION_TOL = 1e-6  # rad; a desired orientation farther than this from the reachable set counts as projected
#: Largest magnitudes in a trajectory CSV: times within a day (s), angles within a turn each way
#: (deg), quaternion components under 1e6 (their norm cannot overflow).
TRAJECTORY_BOUNDS = {"t": 86400.0, "roll": 360.0, "pitch": 360.0, "yaw": 360.0,
                     "qw": 1e6, "qx": 1e6, "qy": 1e6, "qz": 1e6}  # fmt: skip



class TrajectoryError(ValueError):
    """A trajectory file or name that cannot be used."""


# --------------------------------------------------------------------------- Euler angles


def from_euler(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> Array:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` (rad), shape ``(..., 3, 3)``.

    >>> R = from_euler(0.1, -0.2, 0.3)
    >>> np.allclose(euler(R), [0.1, -0.2, 0.3])
    True
    """
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def euler(R: ArrayLike) -> Array:
    """``(roll, pitch, yaw)`` (rad, ``(..., 3)``) of rotation matrices, z-y'-x'' convention."""
    R = np.asarray(R, dtype=float)
    pitch = np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0))
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def wrap(a: ArrayLike) -> Array:
    """Angles wrapped to ``(-pi, pi]``."""
    a = np.asarray(a, dtype=float)
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


# --------------------------------------------------------------------------- trajectories


@dataclass(frozen=True, slots=True)
class Trajectory:
    """Desired plate orientations ``R`` (N, 3, 3) in the chassis frame at times ``t`` (N,), s.

    Between samples the orientation is interpolated (normalised linear
    interpolation of sign-aligned quaternions).
    """

    name: str
    t: Array
    R: Array
    _q: Array = field(init=False, repr=False)
    _tl: list[float] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or len(t) < 2:
            raise TrajectoryError(f"trajectory {self.name}: needs at least 2 samples, has {t.size}")
        if np.any(np.diff(t) <= 0):
            i = int(np.argmax(np.diff(t) <= 0))
            raise TrajectoryError(f"trajectory {self.name}: time not increasing at sample {i + 1} ({t[i]} -> {t[i + 1]} s)")
        q = quat_from_matrix(self.R)
        # Align signs along the path so interpolation takes the short way.
        for i in range(1, len(q)):
            if np.dot(q[i], q[i - 1]) < 0:
                q[i] = -q[i]
        object.__setattr__(self, "_q", q)
        object.__setattr__(self, "_tl", t.tolist())

    @property
    def duration(self) -> float:
        """Time of the last sample, s."""
        return float(self.t[-1])

    def index_at(self, t: float) -> tuple[int, float]:
        """Sample index ``i`` and fraction ``a`` with ``t`` between samples ``i`` and ``i + 1``."""
        tl = self._tl
        if t <= tl[0]:
            return 0, 0.0
        if t >= tl[-1]:
            return len(tl) - 2, 1.0
        i = bisect.bisect_right(tl, t) - 1
        return i, (t - tl[i]) / (tl[i + 1] - tl[i])

    def quaternion_at(self, t: float) -> Array:
        """Desired plate quaternion (4,) at time ``t``."""
        i, a = self.index_at(t)
        q = (1.0 - a) * self._q[i] + a * self._q[i + 1]
        return q / math.sqrt(float(q @ q))

    def at(self, t: float) -> Array:
        """Desired plate rotation (3, 3) at time ``t``."""
        return quat_to_matrix(self.quaternion_at(t))


def builtin_trajectory(name: str, duration: float = 20.0, amplitude_deg: float = 30.0, dt: float = 0.005) -> Trajectory:
    """A built-in trajectory: ``"euler-sweep"`` or ``"normal-circle"``.

    ``euler-sweep`` (like the paper's figure): roll sweeps +-amplitude, then
    pitch, then both together (a Lissajous figure), yaw 0; it starts and ends at
    home.  ``normal-circle``: the plate normal goes once around a cone of
    half-angle ``amplitude`` about the chassis z axis (orientations with that
    normal, yaw 0), reached from home along a ramp in the first tenth.
    """
    if duration <= 0 or not math.isfinite(duration):
        raise TrajectoryError(f"trajectory {name}: duration {duration} s must be positive")
    n = max(2, int(round(duration / dt)) + 1)
    t = np.linspace(0.0, duration, n)
    a = math.radians(amplitude_deg)
    s = t / duration
    if name == "euler-sweep":
        roll = np.zeros(n)
        pitch = np.zeros(n)
        # three equal parts; each a full sine period (smooth at the joins).
        p1, p2, p3 = s < 1 / 3, (s >= 1 / 3) & (s < 2 / 3), s >= 2 / 3
        roll[p1] = a * np.sin(2 * np.pi * 3 * s[p1])
        pitch[p2] = a * np.sin(2 * np.pi * 3 * (s[p2] - 1 / 3))
        u = 3 * (s[p3] - 2 / 3)
        roll[p3] = a * np.sin(2 * np.pi * u) * np.sin(np.pi * u)
        pitch[p3] = a * np.sin(4 * np.pi * u) * np.sin(np.pi * u)
        R = from_euler(roll, pitch, np.zeros(n))
    elif name == "normal-circle":
        ramp = np.clip(s / 0.1, 0.0, 1.0)
        cone = a * (3 * ramp**2 - 2 * ramp**3)  # smoothstep from home
        phase = 2 * np.pi * np.clip((s - 0.1) / 0.9, 0.0, 1.0)
        N = np.stack([np.sin(cone) * np.cos(phase), np.sin(cone) * np.sin(phase), np.cos(cone)], axis=-1)
        R = orientation_with_normal(N)
    else:
        raise TrajectoryError(f"unknown trajectory {name!r}: expected one of {', '.join(BUILTIN_TRAJECTORIES)} or a CSV file")
    return Trajectory(name, t, R)


def orientation_with_normal(N: ArrayLike) -> Array:
    """The yaw-free orientation ``Ry(pitch) Rx(roll)`` whose z axis is the unit vector ``N``."""
    N = np.asarray(N, dtype=float)
    N = N / np.linalg.norm(N, axis=-1, keepdims=True)
    # Ry(p) Rx(r) e_z = (cos r sin p, -sin r, cos r cos p)
    roll = -np.arcsin(np.clip(N[..., 1], -1.0, 1.0))
    pitch = np.arctan2(N[..., 0], N[..., 2])
    return from_euler(roll, pitch, np.zeros_like(roll))


def trajectory_from_csv(path: str | Path) -> Trajectory:
    """Read a trajectory CSV: header ``t,roll,pitch,yaw`` (s, degrees, z-y'-x'') or ``t,qw,qx,qy,qz``."""
    p = Path(path)
    rows = csv_rows(p, read_csv_text(p, TrajectoryError, "a trajectory CSV"), TrajectoryError)
    if not rows:
        raise TrajectoryError(f"{p}: empty file")
    header = [h.strip() for h in rows[0]]
    kinds = {("t", "roll", "pitch", "yaw"): "euler", ("t", "qw", "qx", "qy", "qz"): "quat"}
    kind = kinds.get(tuple(header))
    if kind is None:
        raise TrajectoryError(f"{p}: line 1: header {','.join(header)!r}, expected 't,roll,pitch,yaw' or 't,qw,qx,qy,qz'")
    vals = numeric_rows(p, header, rows[1:], TrajectoryError, TRAJECTORY_BOUNDS)
    if kind == "euler":
        R = from_euler(*np.radians(vals[:, 1:4]).T)
    else:
        norm = np.linalg.norm(vals[:, 1:5], axis=1)
        if np.any(norm < 1e-6):
            i = int(np.argmax(norm < 1e-6))
            raise TrajectoryError(f"{p}: line {i + 2}: quaternion has norm {norm[i]:.3g}")
        R = quat_to_matrix(vals[:, 1:5])
    try:
        return Trajectory(p.stem, vals[:, 0] - vals[0, 0], R)
    except TrajectoryError as exc:  # name the file, not just its stem
        raise TrajectoryError(f"{p}: {exc}") from None


def load_trajectory(spec: str, duration: float = 20.0, amplitude_deg: float = 30.0) -> Trajectory:
    """A built-in name or a CSV path (``duration`` and ``amplitude`` apply to built-ins)."""
    if spec in BUILTIN_TRAJECTORIES:
        return builtin_trajectory(spec, duration, amplitude_deg)
    if spec.lower().endswith(".csv") or Path(spec).exists():
        return trajectory_from_csv(spec)
    raise TrajectoryError(f"unknown trajectory {spec!r}: expected one of {', '.join(BUILTIN_TRAJECTORIES)} or a CSV file")


def project_trajectory(traj: Trajectory) -> tuple[Trajectory, NDArray[np.bool_], Array]:
    """Project every sample onto the reachable set (nearest rotation angle).

    Returns the projected trajectory, which samples moved by more than
    :data:`PROJECTION_TOL`, and by how much (rad).
    """
    from spm_mechanism.kinematics import five_bar

    Rp = np.asarray(five_bar.project(traj.R, method="geodesic"), dtype=float)
    if Rp.shape[-1] == 4:  # a quaternion came back
        Rp = quat_to_matrix(Rp)
    cos = np.clip((np.einsum("nij,nij->n", traj.R, Rp) - 1.0) / 2.0, -1.0, 1.0)
    dist = np.arccos(cos)
    return Trajectory(traj.name, traj.t, Rp), dist > PROJECTION_TOL, dist


