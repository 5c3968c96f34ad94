"""Loop rate of ``spm track --sim``: the open-loop control loop through the virtual servo bus and mocap.

Collects a short data set through the simulators, identifies it (calibrated,
and the paper's MLP with 2700 hidden units), then tracks the built-in Euler
sweep through the same ServoPair / NatNetClient path as ``spm track --sim``, at
the paper's 200 Hz and above.  Reports, per run: achieved rate, period mean and
p99, the loop's own work per cycle (mean, p99), overruns, and accuracy.
Repeats: median over ``--repeats`` runs of each figure.

    .venv/bin/python bench/bench_track.py
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

from spm_mechanism import sim as simmod
from spm_mechanism.control import collect, tracking, trajectory
from spm_mechanism.hardware.mocap import NatNetClient
from spm_mechanism.hardware.servo import ServoPair
from spm_mechanism.identification import identify


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="seconds per tracked run")
    ap.add_argument("--amplitude", type=float, default=20.0, help="Euler sweep amplitude, deg")
    ap.add_argument("--rates", default="200,500")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--hidden", type=int, default=2700)
    ap.add_argument("--sim-seed", type=int, default=0)
    args = ap.parse_args()

    with simmod.start(seed=args.sim_seed) as h, ServoPair(h.port) as servos, NatNetClient(h.mocap_address) as mc:
        lim = [(max(lo, -math.radians(60)), min(hi, math.radians(60))) for lo, hi in zip(servos.limits.lower, servos.limits.upper)]
        profiles = collect.make_profiles(6, 5.0, lim, seed=0, max_velocity=math.radians(60))
        t0 = time.perf_counter()
        data = collect.collect(servos, mc, profiles, 5.0, max_velocity=math.radians(60))
        print(f"collected {len(data)} rows through the simulators in {time.perf_counter() - t0:.1f} s")
    models = {
        "calibrated": identify.fit_calibrated(data),
        "mlp": identify.fit_mlp(data, identify.MLPConfig(hidden=args.hidden, max_iter=50)),
    }
    print()
    print("| model | target Hz | rate Hz | period mean / p99 (ms) | work mean / p99 (ms) | overruns / cycles | pointing MAE (deg) |")
    print("|---|---|---|---|---|---|---|")
    for name, model in models.items():
        for rate in (float(r) for r in args.rates.split(",")):
            runs = []
            for _ in range(args.repeats):
                traj = trajectory.builtin_trajectory("euler-sweep", args.duration, args.amplitude)
                with simmod.start(seed=args.sim_seed) as h, ServoPair(h.port) as servos, NatNetClient(h.mocap_address) as mc:
                    lim2 = list(zip(servos.limits.lower, servos.limits.upper))
                    res = tracking.track(servos, mc, model, traj, rate=rate, settle=0.5, limits=lim2)
                runs.append(res.stats())
            med = lambda f: statistics.median(f(s) for s in runs)  # noqa: E731
            tm = lambda k: med(lambda s: s["timing"][k])  # noqa: E731
            print(
                f"| {name} | {rate:.0f} | {tm('rate_hz'):.1f} | {tm('period_mean_ms'):.3f} / {tm('period_p99_ms'):.3f} | "
                f"{tm('work_mean_ms'):.3f} / {tm('work_p99_ms'):.3f} | {tm('overruns'):.0f} / {med(lambda s: s['cycles']):.0f} | "
                f"{med(lambda s: s['pointing_mae_deg']):.3f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
