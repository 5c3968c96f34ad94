"""The speed table: open loop, closed loop and closed loop + dynamics, at 8, 4 and 2 s, on the simulators.

The issue-25 experiment: a calibrated model fitted unloaded, a 50 g payload it never saw
20 mm off the plate axis (:data:`PAYLOAD_KG`, :data:`PAYLOAD_OFFSET_MM`), the built-in
Euler sweep at 30 deg tracked in 8, 4 and 2 s by each loop through the in-process
simulators, and the 2 s path once more with ``--retime`` (its duration is then the
retimed one).  The servos run up to their own speed (:func:`full_speed_limits`).  Used by
``spm reproduce`` (one run per cell) and ``bench/bench_speed.py`` (the median of repeats).

May import control, identification, sim, hardware, kinematics and dataset.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

DURATIONS = (8.0, 4.0, 2.0)
LOOPS = ("open", "closed", "dynamics")
PAYLOAD_KG = 0.05
PAYLOAD_OFFSET_MM = (20.0, 0.0, 0.0)
AMPLITUDE_DEG = 30.0
#: The loop waits this long for mocap before it stops (s): a loaded machine delays the in-process mocap.
MAX_GAP = 1.0
#: The table's loop rate (Hz) in ``spm reproduce``: the mocap's own, each cycle started
#: :data:`spm_mechanism.control.tracking.MOCAP_PHASE` after a frame (``spm track --rate 300 --mocap-phase 0.6``).
RATE = 300.0


def full_speed_limits() -> Any:
    """The servos' software limits with the speed cap at the XM430-W350's Velocity Limit (275 deg/s)."""
    from spm_mechanism.hardware.datasheet import XM430_W350
    from spm_mechanism.hardware.servo import ServoLimits

    return ServoLimits.from_workspace(max_velocity=XM430_W350.velocity_limit)


@dataclass(frozen=True, slots=True)
class SpeedRun:
    """One tracking run's figures (deg, s, Hz); ``duration`` as asked, ``duration_s`` as run (retimed or not)."""

    loop: str
    duration: float
    retime: bool
    duration_s: float
    mae_deg: float
    synced_deg: float
    max_deg: float
    rate_hz: float
    overruns: int
    slots: int
    peak_jerk_deg_s3: float | None = None
    #: The latest-frame MAE a plate exactly on its path would show (frames' age x the path's speed): the floor under
    #: ``mae_deg`` (:func:`spm_mechanism.control.tracking.pointing_age_deg`).
    age_deg: float = math.nan

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def speed_run(model: Any, dynamics: Any, loop: str, duration: float, *, retime: bool = False, **kw: Any) -> SpeedRun:
    """Track the Euler sweep once with ``loop`` (``open``, ``closed``, ``dynamics``) under the payload; the run's
    figures (keywords as :func:`speed_track`'s)."""
    res, duration_s, jerk = speed_track(model, dynamics, loop, duration, retime=retime, **kw)
    st = res.stats()
    t = st["timing"]
    return SpeedRun(loop, duration, retime, duration_s, st["pointing_mae_deg"], st.get("pointing_mae_synced_deg", math.nan),
                    st["pointing_max_deg"], t["rate_hz"], int(t["overruns"]), int(t.get("slots", st["cycles"])), jerk,
                    st.get("pointing_mae_age_deg", math.nan))  # fmt: skip


def speed_track(model: Any, dynamics: Any, loop: str, duration: float, *, retime: bool = False, rate: float = 200.0,
                amplitude: float = AMPLITUDE_DEG, sim_seed: int = 0, settle: float = 0.5,
                payload: float = PAYLOAD_KG, offset: Sequence[float] = PAYLOAD_OFFSET_MM,
                mocap_phase: float | None = None, position_p_gain: int | None = None,
                imperfections: Any = None, chassis_tau: float | None = None,
                lookahead: float = 0.0, max_span: float | None = None) -> tuple[Any, float, float | None]:  # fmt: skip
    """Track the Euler sweep once with ``loop`` under the payload: the run's record
    (:class:`~spm_mechanism.control.tracking.TrackResult`), the duration run (s) and the retimed path's peak jerk
    (deg/s^3; None unless ``retime``).  ``mocap_phase``: :func:`spm_mechanism.control.tracking.run`'s;
    ``position_p_gain``: the servos', as ``spm track --position-p-gain``; ``imperfections``: the simulated mocap's
    (:class:`spm_mechanism.sim.natnet.MocapImperfections`; None: the plant's noise, as ``spm sim up``);
    ``chassis_tau``, ``lookahead``: :func:`spm_mechanism.control.tracking.run`'s (None: its default); ``max_span``:
    the dynamics loop's (:class:`~spm_mechanism.control.feedforward.DynamicClosedLoop`; None: its default)."""
    from spm_mechanism import sim
    from spm_mechanism.control import closed_loop, limits, tracking, trajectory
    from spm_mechanism.control.feedforward import DynamicClosedLoop
    from spm_mechanism.control.retime import retime as do_retime
    from spm_mechanism.hardware.mocap import NatNetClient
    from spm_mechanism.hardware.servo import ServoPair

    if loop not in LOOPS:
        raise ValueError(f"loop {loop!r}: expected one of {', '.join(LOOPS)}")
    traj = trajectory.builtin_trajectory("euler-sweep", duration, amplitude)
    jerk = None
    if retime:
        arm = math.sqrt(sum(v * v for v in offset)) * 1e-3
        lim = limits.servo_limits(load_torque=payload * 9.81 * arm, load_inertia=payload * arm**2)
        if loop == "dynamics":  # the acceleration the servo's identified response leaves (limits.response_limits)
            lim = limits.response_limits(lim, dynamics.servo)
        r = do_retime(traj, model, lim)
        traj, jerk = r.trajectory, math.degrees(r.peak_jerk)
    speed = full_speed_limits()
    with sim.start(seed=sim_seed, payload=payload, payload_offset=tuple(offset), imperfections=imperfections) as h, \
            ServoPair(h.port, limits=speed, position_p_gain=position_p_gain) as servos, NatNetClient(h.mocap_address) as mc:  # fmt: skip
        lim = list(zip(servos.limits.lower, servos.limits.upper))
        fb = closed_loop.Feedback(max_gap=MAX_GAP, max_velocity=speed.max_velocity)
        span = {} if max_span is None else {"max_span": max_span}
        policy: Any = {"open": tracking.OpenLoop, "closed": lambda: closed_loop.ClosedLoop(fb),
                       "dynamics": lambda: DynamicClosedLoop(dynamics, fb, **span)}[loop]()  # fmt: skip
        res = tracking.run(servos, mc, model, traj, policy, rate=rate, settle=settle, limits=lim, max_gap=MAX_GAP,
                           latency=fb.latency, mocap_phase=mocap_phase, lookahead=lookahead,
                           chassis_tau=tracking.CHASSIS_TAU if chassis_tau is None else chassis_tau)  # fmt: skip
    return res, traj.duration, jerk


def speed_table(model: Any, dynamics: Any, durations: Sequence[float] = DURATIONS, *, repeats: int = 1,
                on_run: Callable[[SpeedRun], None] | None = None, **kw: Any) -> list[SpeedRun]:  # fmt: skip
    """Every loop at every duration, then the shortest duration retimed with the dynamics loop; the median of
    ``repeats`` runs per cell (each figure its own median)."""
    cells = [(loop, d, False) for d in durations for loop in LOOPS] + [("dynamics", min(durations), True)]
    out = []
    for loop, d, rt in cells:
        runs = []
        for _ in range(repeats):
            runs.append(speed_run(model, dynamics, loop, d, retime=rt, **kw))
            if on_run is not None:
                on_run(runs[-1])
        med = {k: statistics.median(getattr(r, k) for r in runs)
               for k in ("duration_s", "mae_deg", "synced_deg", "max_deg", "rate_hz", "age_deg")}  # fmt: skip
        out.append(SpeedRun(loop, d, rt, med["duration_s"], med["mae_deg"], med["synced_deg"], med["max_deg"],
                            med["rate_hz"], int(statistics.median(r.overruns for r in runs)),
                            int(statistics.median(r.slots for r in runs)), runs[0].peak_jerk_deg_s3,
                            med["age_deg"]))  # fmt: skip
    return out


def table_md(runs: Sequence[SpeedRun]) -> list[str]:
    """The speed table (Markdown lines): per duration, each loop's pointing MAE (latest frame / at capture), worst
    error, the latest-frame floor (a plate exactly on its path, the frames' age; closed + dynamics runs), loop rate
    and overruns."""

    def cell(r: SpeedRun | None) -> str:
        return "-" if r is None else f"{r.mae_deg:.2f} / {r.synced_deg:.2f}"

    def find(loop: str, d: float, rt: bool) -> SpeedRun | None:
        return next((r for r in runs if r.loop == loop and r.duration == d and r.retime == rt), None)

    lines = ["| euler-sweep duration | open loop | closed loop | closed + dynamics | worst error, closed + dynamics "
             "| latest-frame floor, + dynamics | loop rate (Hz), open / closed / + dynamics | overruns / slots, + dynamics |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for d in sorted({r.duration for r in runs if not r.retime}, reverse=True):
        o, c, dy = find("open", d, False), find("closed", d, False), find("dynamics", d, False)
        rates = " / ".join("-" if r is None else f"{r.rate_hz:.0f}" for r in (o, c, dy))
        lines.append(f"| {d:g} s | {cell(o)} | {cell(c)} | {cell(dy)} | {'-' if dy is None else f'{dy.max_deg:.1f}'} "
                     f"| {'-' if dy is None else f'{dy.age_deg:.2f}'} | {rates} | {'-' if dy is None else f'{dy.overruns} / {dy.slots}'} |")  # fmt: skip
    for r in runs:
        if r.retime:
            jerk = "" if r.peak_jerk_deg_s3 is None else f", peak jerk {r.peak_jerk_deg_s3:.3g} deg/s^3"
            lines.append(f"| {r.duration:g} s, --retime ({r.duration_s:.2f} s{jerk}) | - | - | {cell(r)} | "
                         f"{r.max_deg:.1f} | {r.age_deg:.2f} | - / - / {r.rate_hz:.0f} | {r.overruns} / {r.slots} |")  # fmt: skip
    return lines
