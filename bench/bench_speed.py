"""Fast motion (issue 25): open, closed and closed loop + dynamics at 8, 4 and 2 s under an unseen payload.

Collects 6 paths x 5 s and a 4 s excitation run through the in-process simulators
(unloaded, as ``spm collect --sim --excite 4``), fits the calibrated model and then the
dynamics (timed: the figure "time to identify the dynamics"), and tracks the built-in
Euler sweep (30 deg) with a 50 g payload 20 mm off the plate axis in 8, 4 and 2 s with
each loop, and the 2 s path with ``--retime`` (:mod:`spm_mechanism.speed`).  Median of
``--repeats`` runs per cell.  Pointing MAE is given twice: against each cycle's desired
orientation with the latest mocap frame (older than the cycle by the mocap's latency and
up to a frame period: on a fast path that alone adds speed x age), and against the
desired orientation at each frame's capture time ("at capture"), and the floor under the first: the
latest-frame MAE a plate exactly on its path would show (the frames' age times the path's speed).

    .venv/bin/python bench/bench_speed.py
    .venv/bin/python bench/bench_speed.py --repeats 3 --rate 200
    .venv/bin/python bench/bench_speed.py --repeats 3 --realtime --rate 300 --mocap-phase 0.6 --position-p-gain 1600
"""

from __future__ import annotations

import argparse
import math
import os
import time

from sim_runs import start_process, unloaded_data

from spm_mechanism import speed
from spm_mechanism.identification import dynamics, identify
from spm_mechanism.report import machine_description


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rate", type=float, default=200.0, help="loop rate, Hz")
    ap.add_argument("--durations", default="8,4,2", help="s, comma-separated")
    ap.add_argument("--realtime", action="store_true", help="this process (loop and simulators) at SCHED_FIFO")
    ap.add_argument("--mocap-phase", type=float, default=None, metavar="MS",
                    help="start each run's loop this many ms after a mocap frame arrives (spm track --mocap-phase)")
    ap.add_argument("--position-p-gain", type=int, default=None, metavar="P",
                    help="the servos' Position P Gain in the collection, the excitation and every run (default: theirs, 800)")
    args = ap.parse_args()
    start_process(args.realtime, args.rate)
    data = unloaded_data(speed.full_speed_limits(), args.position_p_gain, excite=4.0)
    t0 = time.perf_counter()
    model = identify.fit_calibrated(data)
    t_model = time.perf_counter() - t0
    dyn = dynamics.identify(data, model)
    sr = dyn.servo.to_json()
    print(f"model: calibrated on {len(data)} unloaded rows in {t_model:.1f} s; dynamics identified in "
          f"{dyn.identify_seconds:.2f} s: delay {sr['delay_ms'][0]:.1f} / {sr['delay_ms'][1]:.1f} ms, lag "
          f"{sr['time_constant_ms'][0]:.1f} / {sr['time_constant_ms'][1]:.1f} ms (resolution {sr['resolution_ms']:.1f} ms), "
          f"speed {sr['velocity_limit_deg_s'][0]:.0f} / {sr['velocity_limit_deg_s'][1]:.0f} deg/s; load terms take the "
          f"model's rms error from {math.degrees(dyn.load.rms_before):.3f} to {math.degrees(dyn.load.rms_after):.3f} deg")  # fmt: skip

    def show(r: speed.SpeedRun) -> None:
        print(f"  {r.duration:g} s{' retimed to %.2f s' % r.duration_s if r.retime else ''} {r.loop:8s} MAE "
              f"{r.mae_deg:.3f} at capture {r.synced_deg:.3f} (floor {r.age_deg:.3f}) worst {r.max_deg:.2f} deg  {r.rate_hz:.0f} Hz, "
              f"{r.overruns}/{r.slots} overruns  load {os.getloadavg()[0]:.1f}", flush=True)  # fmt: skip

    durations = [float(v) for v in args.durations.split(",")]
    phase = None if args.mocap_phase is None else args.mocap_phase / 1e3
    runs = speed.speed_table(model, dyn, durations, repeats=args.repeats, on_run=show, rate=args.rate, mocap_phase=phase,
                             position_p_gain=args.position_p_gain)
    print()
    print(f"payload {speed.PAYLOAD_KG * 1e3:.0f} g at {speed.PAYLOAD_OFFSET_MM[0]:g} mm, Euler sweep "
          f"{speed.AMPLITUDE_DEG:g} deg, loop {args.rate:.0f} Hz{'' if phase is None else f' phased {args.mocap_phase:g} ms after the frames'}"
          f"{'' if args.position_p_gain is None else f', Position P Gain {args.position_p_gain}'}; pointing MAE latest frame / at capture (deg); "
          f"median of {args.repeats}; {machine_description()}")
    print()
    for line in speed.table_md(runs):
        print(line)


if __name__ == "__main__":
    main()
