"""Identification benchmark: training time and MAE of both methods on one data set, inference latency.

The data set comes straight from the simulated plant (``PlantErrors.typical()``,
arbitrary marker frames, mocap-like orientation noise, servo angles rounded to
the XM430 tick), sampled along ``spm collect``'s velocity profiles at 300 Hz:
11 paths of 10 s (33,000 rows) and the paper's MLP (2700 tanh units, adam, tol
1e-3, max_iter 1000); ``--paper`` uses the paper's 107,000 rows (the MLP then
trains for many minutes per split on two cores).  MAE per servo on the paper's
random 80/20 split and on held-out whole paths.  Inference: one
``predict_one`` call (the control loop's path), median over repeats of the mean
of many calls, and batch prediction per row.

    .venv/bin/python bench/bench_identify.py               # 33k rows, 2700 hidden units
    .venv/bin/python bench/bench_identify.py --paper       # 107k rows
    .venv/bin/python bench/bench_identify.py --quick       # 11 x 3 s, 256 hidden units
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from functools import partial

import numpy as np
from scipy.spatial.transform import Rotation

from spm_mechanism.control import collect
from spm_mechanism.identification import identify, models
from spm_mechanism.plants.plant import PlantErrors, plate_rotation_with
from spm_mechanism.report import predict_latency_us




def batch_us(model: models.Model, q: np.ndarray, repeats: int) -> float:
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        model.predict(q)
        runs.append((time.perf_counter() - t0) / len(q) * 1e6)
    return statistics.median(runs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", type=int, default=11)
    ap.add_argument("--duration", type=float, default=10.0, help="seconds per path (11 x 10 s x 300 Hz = 33k rows)")
    ap.add_argument("--paper", action="store_true", help="11 x 32.5 s x 300 Hz = 107k rows, the paper's size")
    ap.add_argument("--hidden", type=int, default=2700)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="11 x 3 s and 256 hidden units")
    args = ap.parse_args()
    if args.paper:
        args.duration = 32.5
    if args.quick:
        args.duration, args.hidden = 3.0, 256

    errors = PlantErrors.typical(seed=args.seed)
    rot = Rotation.random(3, random_state=args.seed + 11).as_matrix()
    frames = models.Frames(rot[0], rot[1])
    lim = [(-math.radians(60), math.radians(60))] * 2
    profiles = collect.make_profiles(args.paths, args.duration, lim, seed=args.seed, max_velocity=math.radians(60))
    # Per body, as the NatNet simulator does: the relative rotation then has the plant's mocap_noise.
    noise = float(errors.mocap_noise) / math.sqrt(2.0)
    data = identify.synthetic_data(
        partial(plate_rotation_with, errors), frames, profiles, args.duration, rate=300.0,
        noise_rad=noise, quantum_rad=2 * math.pi / 4096, world=rot[2], seed=args.seed,
    )  # fmt: skip
    print(f"data: {len(data)} rows, {args.paths} paths, mocap noise {math.degrees(noise):.3f} deg/axis per body, "
          f"servo tick 0.088 deg, plant errors PlantErrors.typical(seed={args.seed})")  # fmt: skip

    rows = []
    fitted = {}
    cfg = {"mlp": identify.MLPConfig(hidden=args.hidden, seed=args.seed), "calibrated": identify.CalibratedConfig(seed=args.seed)}
    for method in ("calibrated", "mlp", "paper-mlp"):
        res = {}
        for split in ("random", "paths"):
            t0 = time.perf_counter()
            model, rep, _ = identify.evaluate_split(data, method, split, seed=args.seed, mlp=cfg["mlp"], calibrated=cfg["calibrated"])
            res[split] = (rep, time.perf_counter() - t0)
            if split == "random":
                fitted[method] = model
            print(f"  {method:10s} {split:6s}: {rep.train_seconds:7.2f} s, MAE {rep.mae_deg[0]:.4f} / {rep.mae_deg[1]:.4f} deg", flush=True)
        rows.append((method, res))

    print()
    print("| method | train s (random split) | MAE th1/th2 random 80/20 (deg) | MAE th1/th2 held-out paths (deg) | paper |")
    print("|---|---|---|---|---|")
    for method, res in rows:
        r, p = res["random"][0], res["paths"][0]
        paper = "MLP: 0.61 / 0.42 deg, ~300 s" if method == "paper-mlp" else "-"
        print(f"| {method} ({args.hidden} hidden) |" if method == "paper-mlp" else f"| {method} |", end="")
        print(f" {r.train_seconds:.2f} | {r.mae_deg[0]:.4f} / {r.mae_deg[1]:.4f} | {p.mae_deg[0]:.4f} / {p.mae_deg[1]:.4f} | {paper} |")

    print()
    print("| method | one prediction, predict_one (us) | batch predict, per row (us) | paper |")
    print("|---|---|---|---|")
    q = data.q01
    for method, model in fitted.items():
        one = predict_latency_us(model, q[123], args.repeats, n=2000)
        bat = batch_us(model, q[:10000], args.repeats)
        print(f"| {method} | {one:.2f} | {bat:.3f} | 500 |")


if __name__ == "__main__":
    main()
