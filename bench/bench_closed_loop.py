"""Open- against closed-loop tracking under a payload, and a 20 deg step, on the simulators.

A calibrated model is identified from data collected unloaded (``spm collect --sim``
style, in-process simulators, seed 0); then a payload of ``--payload`` kg sits
``--offset`` mm off the plate axis and both loops track the same trajectories:

* ``euler-sweep`` and ``normal-circle`` (``--amplitude`` deg, ``--duration`` s), pointing MAE;
* a 20 deg step in pitch at t = 1 s, held for 3 s: overshoot beyond the step, settling.

Each run is repeated ``--repeats`` times (a fresh simulator each) and the median is
printed.  Two pointing errors: against each cycle's desired orientation with the latest
mocap frame (as the paper logs it; a frame is older than the cycle by the mocap's
latency and up to a frame period, which on a moving trajectory adds ``speed x age``
whatever the loop does), and against the desired orientation at each frame's capture
time ("synced").  Goal (issue 13): closed <= 1/3 of open on both trajectories (aim
<= 0.25 for margin), step overshoot < 1 deg.

    .venv/bin/python bench/bench_closed_loop.py                  # 50 g at 20 mm, 200 Hz loop
    .venv/bin/python bench/bench_closed_loop.py --rate 1000 --realtime
    .venv/bin/python bench/bench_closed_loop.py --adaptive offset --tau 0.15 --fixed-lead   # the earlier law
"""

from __future__ import annotations

import argparse
import math
import os
import statistics

import numpy as np
from sim_runs import start_process, unloaded_data

from spm_mechanism import sim
from spm_mechanism.control import closed_loop, tracking, trajectory
from spm_mechanism.hardware.mocap import NatNetClient
from spm_mechanism.hardware.servo import ServoPair
from spm_mechanism.identification import identify
from spm_mechanism.report import machine_description

GOAL, AIM, OVERSHOOT_GOAL = 1 / 3, 0.25, 1.0


def step_trajectory(step_deg: float = 20.0, at: float = 1.0, hold: float = 3.0) -> trajectory.Trajectory:
    t = np.arange(0.0, at + hold, 0.005)
    pitch = np.where(t >= at, math.radians(step_deg), 0.0)
    return trajectory.Trajectory("step", t, trajectory.from_euler(np.zeros_like(t), pitch, np.zeros_like(t)))


def step_metrics(res: tracking.TrackResult, step_deg: float = 20.0, at: float = 1.0) -> tuple[float, float]:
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
    ap.add_argument("--payload", type=float, default=0.05, help="kg")
    ap.add_argument("--offset", type=float, default=20.0, help="mm off the plate axis (x)")
    ap.add_argument("--rate", type=float, default=200.0, help="loop rate, Hz")
    ap.add_argument("--duration", type=float, default=10.0, help="s per trajectory")
    ap.add_argument("--amplitude", type=float, default=20.0, help="deg")
    ap.add_argument("--lookahead", type=float, default=0.005, help="s; both loops (the closed loop starts its lead here)")
    ap.add_argument("--repeats", type=int, default=3, help="runs per row; the median is printed")
    ap.add_argument("--adaptive", default="sag", choices=("sag", "offset"))
    ap.add_argument("--tau", type=float, default=None, help="s; the adaptive term's time constant")
    ap.add_argument("--fixed-lead", action="store_true", help="closed loop: keep the lead at --lookahead")
    ap.add_argument("--max-gap", type=float, default=1.0, help="s; a loaded machine delays the in-process mocap")
    ap.add_argument("--realtime", action="store_true", help="this process (loop and simulators) at SCHED_FIFO")
    args = ap.parse_args()
    start_process(args.realtime, args.rate)
    data = unloaded_data()
    model = identify.fit_calibrated(data)
    print(f"model: calibrated on {len(data)} unloaded rows")
    fb_kw: dict = {"max_gap": args.max_gap, "adaptive": args.adaptive, "adapt_lead": not args.fixed_lead}
    if args.tau is not None:
        fb_kw["tau"] = args.tau
    fb = closed_loop.Feedback(**fb_kw)
    trajs = [trajectory.builtin_trajectory(n, args.duration, args.amplitude) for n in ("euler-sweep", "normal-circle")]
    trajs.append(step_trajectory())
    offset = (args.offset, 0.0, 0.0)
    med: dict[tuple[str, str], dict[str, float]] = {}
    for traj in trajs:
        for loop in ("open", "closed"):
            runs: list[dict[str, float]] = []
            for _ in range(args.repeats):
                with sim.start(seed=0, payload=args.payload, payload_offset=offset) as h, ServoPair(h.port) as servos, \
                        NatNetClient(h.mocap_address) as mc:  # fmt: skip
                    limits = list(zip(servos.limits.lower, servos.limits.upper))
                    la = 0.0 if traj.name == "step" else args.lookahead
                    kw = dict(rate=args.rate, settle=0.5, limits=limits, lookahead=la)
                    if loop == "open":
                        res = tracking.track(servos, mc, model, traj, **kw)
                    else:
                        res = closed_loop.track_closed(servos, mc, model, traj, feedback=fb, **kw)
                st = res.stats()
                over, final = step_metrics(res) if traj.name == "step" else (math.nan, math.nan)
                cl = res.io.get("closed_loop", {})
                runs.append({"mae": st["pointing_mae_deg"], "synced": st.get("pointing_mae_synced_deg", math.nan),
                             "age": st.get("frame_age_mean_ms", math.nan), "over": over, "final": final,
                             "hz": st["timing"]["rate_hz"], "overruns": st["timing"]["overruns"],
                             "lead": cl.get("lead_ms", la * 1e3), "load": os.getloadavg()[0]})  # fmt: skip
                r = runs[-1]
                print(f"  {traj.name:13s} {loop:6s} MAE {r['mae']:.3f} synced {r['synced']:.3f} deg  overshoot "
                      f"{r['over']:.2f}  lead {r['lead']:.1f} ms  {r['hz']:.0f} Hz, {r['overruns']} overruns  "
                      f"load {r['load']:.1f}", flush=True)  # fmt: skip
            med[(traj.name, loop)] = {k: statistics.median(r[k] for r in runs) for k in runs[0]}

    def f(v: float, d: int = 3) -> str:
        return "-" if math.isnan(v) else f"{v:.{d}f}"

    print()
    print(f"payload {args.payload * 1e3:.0f} g at {args.offset:.0f} mm, loop {args.rate:.0f} Hz, {args.duration:g} s "
          f"trajectories of {args.amplitude:g} deg, closed loop adaptive={args.adaptive}"
          f"{', fixed lead' if args.fixed_lead else ', learnt lead'}; median of {args.repeats}; {machine_description()}")
    print()
    print("| trajectory | open MAE (deg) | closed MAE (deg) | closed/open | open synced | closed synced | closed/open synced "
          "| frame age (ms) | closed lead (ms) | goal <= 1/3 (aim 0.25) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for traj in trajs[:2]:
        o, c = med[(traj.name, "open")], med[(traj.name, "closed")]
        r, rs = c["mae"] / o["mae"], c["synced"] / o["synced"]
        verdict = "met" if max(r, rs) <= AIM else ("met, short of the aim" if max(r, rs) <= GOAL else
                                                    ("met synced only" if rs <= GOAL else "missed"))  # fmt: skip
        print(f"| {traj.name} | {f(o['mae'])} | {f(c['mae'])} | {r:.2f}x | {f(o['synced'])} | {f(c['synced'])} | "
              f"{rs:.2f}x | {f(c['age'], 1)} | {f(c['lead'], 1)} | {verdict} |")
    print()
    print("| 20 deg step | overshoot (deg) | final error (deg) | goal: overshoot < 1 deg |")
    print("|---|---|---|---|")
    for loop in ("open", "closed"):
        m = med[("step", loop)]
        print(f"| {loop} | {f(m['over'], 2)} | {f(m['final'], 2)} | {'met' if m['over'] < OVERSHOOT_GOAL else 'missed'} |")
    print()
    print("| run | loop rate (Hz) | overruns | load average |")
    print("|---|---|---|---|")
    for (name, loop), m in med.items():
        print(f"| {name} {loop} | {m['hz']:.0f} | {m['overruns']:.0f} | {m['load']:.1f} |")


if __name__ == "__main__":
    main()
