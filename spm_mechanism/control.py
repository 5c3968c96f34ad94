"""Data collection and orientation tracking, on hardware or the simulators (the public names in one place).

The pieces live in modules by idea; every name is importable from here as before:

- :mod:`spm_mechanism.rig_io`: the servo-pair and mocap-client surfaces the loops use,
  how a mocap frame is read, :class:`ControlError`;
- :mod:`spm_mechanism.trajectory`: the Euler convention, :class:`Trajectory`, the
  built-in paths, trajectory CSV files, projection onto the reachable set;
- :mod:`spm_mechanism.collect`: sinusoidal velocity profiles and data collection;
- :mod:`spm_mechanism.tracking`: the one control loop (:func:`run`) with the paper's
  open-loop policy (:func:`track`), its record (:class:`TrackResult`) and statistics;
- :mod:`spm_mechanism.looptimer`: the loop's timing (a fixed release grid, overruns);
- :mod:`spm_mechanism.closed_loop`: the closed-loop policy on mocap feedback.
"""

from __future__ import annotations

from spm_mechanism.collect import Profile, _move_to, _sample_times, collect, make_profiles
from spm_mechanism.rig_io import (
    CHASSIS_ID,
    PLATE_ID,
    ControlError,
    MocapLike,
    ServoLike,
    _arrival,
    _body,
    _frame_quats,
)
from spm_mechanism.tracking import (
    Array,
    VIRTUAL_POINT_MM,
    FrameWatch,
    OpenLoop,
    Policy,
    Setup,
    TrackResult,
    _qmul,
    _stats_dict,
    estimate_lag,
    pointing_synced_deg,
    run,
    track,
    track_stats,
)
from spm_mechanism.trajectory import (
    BUILTIN_TRAJECTORIES,
    PROJECTION_TOL,
    TRAJECTORY_BOUNDS,
    Trajectory,
    TrajectoryError,
    builtin_trajectory,
    euler,
    from_euler,
    load_trajectory,
    orientation_with_normal,
    project_trajectory,
    trajectory_from_csv,
    wrap,
)

__all__ = [
    "Array", "BUILTIN_TRAJECTORIES", "CHASSIS_ID", "PLATE_ID", "PROJECTION_TOL", "TRAJECTORY_BOUNDS", "VIRTUAL_POINT_MM",
    "ControlError", "FrameWatch", "MocapLike", "OpenLoop", "Policy", "Profile", "ServoLike", "Setup",
    "TrackResult", "Trajectory", "TrajectoryError", "builtin_trajectory", "collect", "estimate_lag", "euler",
    "from_euler", "load_trajectory", "make_profiles", "orientation_with_normal", "pointing_synced_deg", "project_trajectory", "run", "track",
    "track_stats", "trajectory_from_csv", "wrap", "_arrival", "_body", "_frame_quats", "_move_to", "_qmul",
    "_sample_times", "_stats_dict",
]  # fmt: skip
