"""Open- against closed-loop tracking under a payload, and a 20 deg step, on the simulators.

A calibrated model is identified from data collected unloaded (``spm collect --sim``
style, in-process simulators, seed 0); then a payload of ``--payload`` kg sits
``--offset`` mm off the plate axis and both loops track the same trajectories:

* ``euler-sweep`` and ``normal-circle`` (``--amplitude`` deg, ``--duration`` s), pointing MAE;
* a 20 deg step in pitch at t = 1 s, held for 3 s: overshoot beyond the step, settling.

    .venv/bin/python bench/bench_closed_loop.py                  # 50 g at 20 mm, 200 Hz loop
    .venv/bin/python bench/bench_closed_loop.py --rate 1000 --realtime
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

from spm_mechanism import closed_loop, control, identify, sim
from spm_mechanism.mocap import NatNetClient
from spm_mechanism.servo import ServoPair


def step_trajectory(step_deg: float = 20.0, at: float = 1.0, hold: float = 3.0) -> control.Trajectory:
    t = np.arange(0.0, at + hold, 0.005)
    pitch = np.where(t >= at, math.radians(step_deg), 0.0)
    return control.Trajectory("step", t, control.from_euler(np.zeros_like(t), pitch, np.zeros_like(t)))


def step_metrics(res: control.TrackResult, step_deg: float = 20.0, at: float = 1.0) -> tuple[float, float]:
    """Overshoot (deg, along the step) and final error (deg, mean over the last second)."""
    ok = ~np.isnan(res.actual[:, 0, 0])
    n = res.actual[ok][:, :, 2]
    t = res.t[ok]
    pitch = np.degrees(np.arctan2(n[:, 0], n[:, 2]))
    after = t >= at
    over = float(np.max(pitch[after]) - step_deg) if after.any() else float("nan")
    final = float(np.mean(np.abs(pitch[t >= t[-1] - 1.0] - step_deg)))
    return max(over, 0.0), final


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--payload", type=float, default=0.05)
    ap.add_argument("--offset", type=float, default=20.0)
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--amplitude", type=float, default=20.0)
    ap.add_argument("--lookahead", type=float, default=0.02)
    ap.add_argument("--max-gap", type=float, default=1.0, help="s; a loaded machine delays the in-process mocap")
    ap.add_argument("--realtime", action="store_true", help="this process (loop and simulators) at SCHED_FIFO")
    args = ap.parse_args()
    if args.realtime:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    lim = [(-math.radians(45), math.radians(45))] * 2
    with sim.start(seed=0) as h, ServoPair(h.port) as servos, NatNetClient(h.mocap_address) as mc:
        profiles = control.make_profiles(6, 5.0, lim, seed=0, max_velocity=math.radians(60))
        data = control.collect(servos, mc, profiles, 5.0, max_velocity=math.radians(60))
    model = identify.fit_calibrated(data)
    print(f"model: calibrated on {len(data)} unloaded rows")
    rows = []
    trajs = [control.builtin_trajectory(n, args.duration, args.amplitude) for n in ("euler-sweep", "normal-circle")]
    trajs.append(step_trajectory())
    offset = (args.offset, 0.0, 0.0)
    for traj in trajs:
        for loop in ("open", "closed"):
            with sim.start(seed=0, payload=args.payload, payload_offset=offset) as h, ServoPair(h.port) as servos, \
                    NatNetClient(h.mocap_address) as mc:  # fmt: skip
                limits = list(zip(servos.limits.lower, servos.limits.upper))
                la = 0.0 if traj.name == "step" else args.lookahead
                if loop == "open":
                    res = control.track(servos, mc, model, traj, rate=args.rate, settle=0.5, limits=limits, lookahead=la)
                else:
                    fb = closed_loop.Feedback(max_gap=args.max_gap)
                    res = closed_loop.track_closed(servos, mc, model, traj, rate=args.rate, settle=0.5, limits=limits,
                                                   lookahead=la, feedback=fb)  # fmt: skip
            st = res.stats()
            over, final = step_metrics(res) if traj.name == "step" else (float("nan"), float("nan"))
            rows.append((traj.name, loop, st["pointing_mae_deg"], over, final, st["timing"]["rate_hz"], st["timing"]["overruns"],
                         res.io.get("closed_loop", {})))  # fmt: skip
            print(f"  {traj.name:13s} {loop:6s} MAE {st['pointing_mae_deg']:.3f} deg  overshoot {over:.2f}  "
                  f"rate {st['timing']['rate_hz']:.0f} Hz  load {os.getloadavg()[0]:.1f}", flush=True)
    print()
    print(f"| trajectory | loop | pointing MAE (deg) | step overshoot (deg) | step final error (deg) | loop rate (Hz) | overruns |"
          f"  payload {args.payload * 1e3:.0f} g at {args.offset:.0f} mm, target {args.rate:.0f} Hz")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for name, loop, mae, over, final, hz, ovr, _ in rows:
        f = (lambda v: "-" if math.isnan(v) else f"{v:.2f}")  # noqa: E731
        print(f"| {name} | {loop} | {mae:.3f} | {f(over)} | {f(final)} | {hz:.0f} | {ovr} |")


if __name__ == "__main__":
    main()
