"""Identification on plants the models were not written for: the table of issue 13.

The data are what ``spm collect`` records by default, as the issue measured them: 14
of its velocity profiles (+-55 deg limits, 60 deg/s cap) of 30 s each, 11 for training
and 3 other, distinct paths held out, at a 30 Hz mocap rate (9,900 training rows,
2,700 held out); mocap noise per marker body, servo angles in XM430 ticks.  (Paths of
3 s at 300 Hz, the same row count, hit the velocity cap and span only +-20 deg: an
easier problem than the workspace the issue measured.)  Three plant families:

* ``plant``: :mod:`spm_mechanism.plants.plant` (``PlantErrors.typical``, the error model the
  old calibration was shaped around), 0.035 deg/axis per body;
* ``poe``: :mod:`spm_mechanism.plants.plant_poe` ``typical`` (product of exponentials, 50 g
  payload at 20 mm under gravity in a Y-up world, backlash up to 0.1 deg), 0.02 deg;
* ``poe-hard``: ``hard`` (0.6 deg tilts, 0.3 mm offsets, 80 g, Z-up world, backlash up
  to 0.2 deg), 0.02 deg.

Methods: ``calibrated`` (general error model), ``mlp`` (rotation features, L-BFGS,
residual on the nominal inverse), ``paper-mlp`` (the paper's input, the relative
quaternion Q01 with w >= 0, unscaled; sklearn, 2700 tanh units, adam, tol 1e-3,
max_iter 1000).  The floor is the true mechanism's inverse (``plant``:
``identify.calibrated_model`` of the truth; ``poe``: ``plant_poe.oracle_inverse``).
Also times ``spm identify`` (the CLI in a subprocess, its defaults: one held-out-path
fit) on the ``poe`` data, for its default method and for ``--method calibrated``.

    .venv/bin/python bench/bench_identify_general.py                 # everything (paper-mlp: minutes)
    .venv/bin/python bench/bench_identify_general.py --quick         # no paper-mlp, no CLI timing
    .venv/bin/python bench/bench_identify_general.py --save-paper p.json   # keep paper-mlp's figures
    .venv/bin/python bench/bench_identify_general.py --quick --paper p.json # ratios from them
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from spm_mechanism import dataset
from spm_mechanism.control import collect
from spm_mechanism.identification import identify, models
from spm_mechanism.plants import plant_poe
from spm_mechanism.plants.plant import PlantErrors, plate_rotation_with

LIM = [(-math.radians(55), math.radians(55))] * 2
TICK = 2 * math.pi / 4096
FAMILIES = ("plant", "poe", "poe-hard")


def families(paths: int, duration: float, rate: float, seed: int) -> dict[str, tuple[dataset.Dataset, object]]:
    profiles = collect.make_profiles(paths, duration, LIM, seed=seed, max_velocity=math.radians(60))
    out = {}
    errors = PlantErrors.typical(seed)
    rot = Rotation.random(3, random_state=seed + 11).as_matrix()
    frames = models.Frames(rot[0], rot[1])
    data = identify.synthetic_data(partial(plate_rotation_with, errors), frames, profiles, duration, rate=rate,
                                   noise_rad=math.radians(0.035), quantum_rad=TICK, world=rot[2], seed=seed)  # fmt: skip
    out["plant"] = (data, ("plant", errors, frames))
    for name, sev in (("poe", "typical"), ("poe-hard", "hard")):
        p = dataclasses.replace(plant_poe.PoEPlant.family(seed, sev), mocap_noise=math.radians(0.02))
        out[name] = (plant_poe.record(p, profiles, duration, rate=rate, seed=seed), ("poe", p))
    return out


def floor(truth: tuple, train: dataset.Dataset, test: dataset.Dataset) -> tuple[float, float]:
    if truth[0] == "plant":
        oracle = identify.calibrated_model(truth[2], truth[1], train.theta.min(axis=0), train.theta.max(axis=0))
        return identify.mae_deg(oracle, test)
    th = plant_poe.oracle_inverse(truth[1], test.q01, test.theta)
    e = np.degrees(np.abs(th - test.theta)).mean(axis=0)
    return float(e[0]), float(e[1])


def _cell(mae: tuple[float, float] | None, sec: float | None, paper: tuple[float, float] | None) -> str:
    if mae is None:
        return "- | - | -"
    t = "-" if sec is None else f"{sec:.1f}"
    r = "-" if paper is None else f"{mae[0] / paper[0]:.2f} / {mae[1] / paper[1]:.2f}"
    return f"{mae[0]:.3f} / {mae[1]:.3f} | {t} | {r}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", type=int, default=14, help="paths recorded; the last 3 are held out")
    ap.add_argument("--duration", type=float, default=30.0, help="s per path (spm collect's default)")
    ap.add_argument("--rate", type=float, default=30.0, help="mocap rate, Hz")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=1, help="fits per cell (training time: the median)")
    ap.add_argument("--quick", action="store_true", help="no paper-mlp fits and no CLI timing")
    ap.add_argument("--no-paper", action="store_true", help="no paper-mlp fits")
    ap.add_argument("--paper", type=Path, help="JSON of paper-mlp figures (from --save-paper) for the ratios")
    ap.add_argument("--save-paper", type=Path, help="write paper-mlp's figures here")
    ap.add_argument("--families", default=",".join(FAMILIES), help="comma-separated subset of " + ",".join(FAMILIES))
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at start", flush=True)
    fams = families(args.paths, args.duration, args.rate, args.seed)
    chosen = [f for f in args.families.split(",") if f]
    run_paper = not (args.quick or args.no_paper)
    methods = ["calibrated", "mlp"] + (["paper-mlp"] if run_paper else [])
    results: dict[tuple[str, str], tuple[tuple[float, float], float | None]] = {}
    if args.paper is not None:
        for fam, rec in json.loads(args.paper.read_text()).items():
            results[(fam, "paper-mlp")] = ((rec["mae_deg"][0], rec["mae_deg"][1]), rec["seconds"])
    rows = {}
    for name in chosen:
        data, truth = fams[name]
        train_mask = data.path < args.paths - 3
        train, test = data.subset(train_mask), data.subset(~train_mask)
        rows[name] = (len(train), len(test))
        results[(name, "floor (true mechanism)")] = (floor(truth, train, test), None)
        for m in methods:
            secs, cpu, mae = [], [], (math.nan, math.nan)
            for _ in range(1 if m == "paper-mlp" else args.repeats):
                t0, c0 = time.perf_counter(), time.process_time()
                model = identify.fit(train, m)
                secs.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
                mae = identify.mae_deg(model, test)
            results[(name, m)] = (mae, statistics.median(secs))
            print(f"  {name:9s} {m:11s} {mae[0]:.4f} / {mae[1]:.4f} deg  {statistics.median(secs):6.2f} s wall, "
                  f"{statistics.median(cpu):6.2f} s CPU (all threads)  (load {os.getloadavg()[0]:.1f})", flush=True)  # fmt: skip
    if args.save_paper is not None and run_paper:
        args.save_paper.write_text(json.dumps(
            {f: {"mae_deg": list(results[(f, "paper-mlp")][0]), "seconds": results[(f, "paper-mlp")][1]}
             for f in chosen}, indent=2))  # fmt: skip
    print()
    shape = ", ".join(f"{f}: {a} train / {b} held-out rows" for f, (a, b) in rows.items())
    print(f"Held-out MAE theta1 / theta2 (deg), training time (s), ratio to paper-mlp per servo ({shape}; "
          f"{args.duration:g} s paths at {args.rate:g} Hz)")
    print()
    print("| method | " + " | ".join(f"{f} MAE | {f} s | {f} / paper" for f in chosen) + " |")
    print("|---|" + "---|---|---|" * len(chosen))
    for m in ["floor (true mechanism)", "calibrated", "mlp", "paper-mlp"]:
        cells = []
        for f in chosen:
            r = results.get((f, m))
            p = results.get((f, "paper-mlp"))
            cells.append(_cell(None if r is None else r[0], None if r is None else r[1], None if p is None else p[0]))
        print(f"| {m} | " + " | ".join(cells) + " |")
    if all((f, "paper-mlp") in results for f in chosen):
        third = [results[(f, "paper-mlp")][0] for f in chosen]
        print("| goal: paper-mlp / 3 | " + " | ".join(f"{a / 3:.3f} / {b / 3:.3f} | - | 0.33 / 0.33" for a, b in third) + " |")
    if args.quick:
        return
    data = fams["poe"][0]
    print()
    with tempfile.TemporaryDirectory() as tmp:
        csv, _ = dataset.write(data, Path(tmp) / "poe.csv")
        spm = str(Path(sys.executable).with_name("spm"))
        for extra in ([], ["--method", "calibrated"], ["--method", "mlp"]):
            t0, r0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
            subprocess.run([spm, "identify", str(csv), "--out", str(Path(tmp) / "m.npz"), *extra],
                           check=True, capture_output=True)  # fmt: skip
            r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
            label = " ".join(extra) or "(defaults)"
            print(f"`spm identify DATA --out M {label}` on {len(data)} rows: {time.perf_counter() - t0:.1f} s wall, "
                  f"{cpu:.1f} s CPU (load {os.getloadavg()[0]:.1f})", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
