"""What one tracking run records (:class:`TrackResult`) and its figures: pointing errors (against the latest frame,
at each frame's capture, and the floor the frames' age puts under the first), Euler-angle errors, the loop's
timing, and the plate's lag behind its path.

The loop that makes the record is :func:`spm_mechanism.control.tracking.run` (which re-exports these names).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from spm_mechanism.control.trajectory import euler, wrap

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class TrackResult:
    """What one tracking run recorded, one row per control cycle.

    ``desired`` is the (projected) desired plate frame in the chassis frame,
    ``actual`` the measured one through the model's frames (NaN where no valid
    mocap frame was at hand), ``goal`` the servo goals and ``servo`` the present
    positions (rad); ``t`` and ``work`` the cycle start times and the time
    each cycle's work took (s; ``t`` on the path's clock, negative for a run-up the
    policy asked before the path's start, ``preroll``); ``frame_t`` when the mocap frame behind each row's
    ``actual`` was captured (s on the same clock as ``t``; NaN where none).
    """

    trajectory: str
    method: str
    rate: float
    t: Array
    desired: Array
    projected: NDArray[np.bool_]
    projection_rad: Array
    goal: Array
    servo: Array
    actual: Array
    work: Array
    clipped: int = 0
    missing_frames: int = 0
    io: dict[str, Any] = field(default_factory=dict)
    lookahead: float = 0.0
    frame_t: Array | None = None

    def stats(self) -> dict[str, Any]:
        """Timing and accuracy figures (degrees, Hz, ms)."""
        return track_stats(self)


def estimate_lag(res: TrackResult, max_lag: float = 0.06, step: float = 0.001) -> float:
    """The delay (s) by which the actual plate normal best follows the desired one.

    Minimises the mean pointing error between ``desired(t - lag)`` and
    ``actual(t)`` over ``lag`` in ``[0, max_lag]``: the servos' response plus the
    mocap's latency, to be fed back as :func:`track`'s ``lookahead``.
    """
    ok = ~np.isnan(res.actual[:, 0, 0])
    t, nd, na = res.t, res.desired[:, :, 2], res.actual[ok][:, :, 2]
    if ok.sum() < 10:
        return 0.0
    best, best_lag = math.inf, 0.0
    for lag in np.arange(0.0, max_lag + 1e-12, step):
        shifted = np.stack([np.interp(t[ok] - lag, t, nd[:, k]) for k in range(3)], axis=-1)
        shifted /= np.linalg.norm(shifted, axis=1, keepdims=True)
        err = float(np.mean(np.arccos(np.clip(np.sum(shifted * na, axis=1), -1.0, 1.0))))
        if err < best:
            best, best_lag = err, float(lag)
    return best_lag


def _desired_at_capture(res: TrackResult) -> tuple[Array, Array] | None:
    """The recorded frames (a mask over the cycles) and the desired plate normal at each one's
    capture time, interpolated along the cycles; None without capture times or frames."""
    if res.frame_t is None or len(res.t) < 2:
        return None
    ok = ~np.isnan(res.actual[:, 0, 0]) & np.isfinite(res.frame_t)
    if not ok.any():
        return None
    nd = np.stack([np.interp(res.frame_t[ok], res.t, res.desired[:, k, 2]) for k in range(3)], axis=-1)
    nd /= np.linalg.norm(nd, axis=1, keepdims=True)
    return ok, nd


def _angle_deg(a: Array, b: Array) -> Array:
    """Angles (deg) between rows of unit vectors."""
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1.0, 1.0)))


def pointing_synced_deg(res: TrackResult) -> Array | None:
    """Pointing error (deg) of each recorded frame against the desired normal at the frame's capture time.

    ``pointing_mae_deg`` compares each cycle's desired orientation with the latest frame,
    which is older by the mocap's latency and up to a frame period: on a moving
    trajectory that adds ``speed x age`` however well the plate follows.  This compares
    like with like (None when the record has no capture times).
    """
    at = _desired_at_capture(res)
    if at is None:
        return None
    ok, nd = at
    return _angle_deg(nd, res.actual[ok][:, :, 2])


def pointing_age_deg(res: TrackResult) -> Array | None:
    """The latest-frame pointing error (deg) a plate exactly on its path would show: per recorded frame, the angle
    between the desired normal at the cycle and at the frame's capture.

    ``pointing_mae_deg`` pairs each cycle's desired orientation with a frame captured the
    frame's age earlier, so its mean cannot fall below this one's (the path's speed times
    the age, whatever the loop does; mocap noise comes on top).  None without capture times.
    """
    at = _desired_at_capture(res)
    if at is None:
        return None
    ok, nd = at
    return _angle_deg(nd, res.desired[ok][:, :, 2])


def track_stats(res: TrackResult) -> dict[str, Any]:
    """Euler-angle and pointing MAE (deg; also against the desired at each frame's capture), loop timing (Hz, ms),
    projection counts."""
    period = 1.0 / res.rate
    ok = ~np.isnan(res.actual[:, 0, 0])
    out: dict[str, Any] = {"trajectory": res.trajectory, "method": res.method, "cycles": int(len(res.t)),
                           "lookahead_ms": res.lookahead * 1e3}  # fmt: skip
    if ok.any():
        e = np.degrees(np.abs(wrap(euler(res.actual[ok]) - euler(res.desired[ok]))))
        nd, na = res.desired[ok][:, :, 2], res.actual[ok][:, :, 2]
        point = _angle_deg(nd, na)
        out["euler_mae_deg"] = {"roll": float(e[:, 0].mean()), "pitch": float(e[:, 1].mean()), "yaw": float(e[:, 2].mean())}
        out["pointing_mae_deg"] = float(point.mean())
        out["pointing_max_deg"] = float(point.max())
        synced = pointing_synced_deg(res)
        if synced is not None:
            out["pointing_mae_synced_deg"] = float(synced.mean())
            out["frame_age_mean_ms"] = float(np.mean(res.t[ok] - res.frame_t[ok]) * 1e3)  # type: ignore[index]
            age = pointing_age_deg(res)
            if age is not None:  # the latest-frame figure's floor: a plate exactly on its path (pointing_age_deg)
                out["pointing_mae_age_deg"] = float(age.mean())
    else:
        out["euler_mae_deg"] = None
        out["pointing_mae_deg"] = None
    dt = np.diff(res.t)
    out["timing"] = {
        "target_hz": res.rate,
        "rate_hz": float(1.0 / dt.mean()) if len(dt) else None,
        "period_mean_ms": float(dt.mean() * 1e3) if len(dt) else None,
        "period_p99_ms": float(np.percentile(dt, 99) * 1e3) if len(dt) else None,
        "work_mean_ms": float(res.work.mean() * 1e3) if len(res.work) else None,
        "work_p99_ms": float(np.percentile(res.work, 99) * 1e3) if len(res.work) else None,
        "overruns": int(np.sum(res.work > period)),
        "work_over_period": int(np.sum(res.work > period)),
    }
    loop = res.io.get("loop")
    if isinstance(loop, dict):  # the loop timer's honest figures (spm_mechanism.control.looptimer)
        out["timing"].update(loop)
    out["projected"] = int(res.projected.sum())
    out["projection_max_deg"] = float(np.degrees(res.projection_rad.max())) if len(res.projection_rad) else 0.0
    out["clipped_goals"] = res.clipped
    out["missing_frames"] = res.missing_frames
    out["servo_io"] = {k: v for k, v in res.io.items() if k != "loop"}
    return out
