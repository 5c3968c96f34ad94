"""Identification on plants the models were not written for: the table of issue 13.

Three plant families, each 11 training paths and 3 held-out paths of ``spm collect``'s
velocity profiles (+-55 deg, 60 deg/s) at 300 Hz (14 x 3 s: 12,600 rows, 9,900 for
training), mocap noise per marker body, servo angles in XM430 ticks:

* ``plant``: :mod:`spm_mechanism.plant` (``PlantErrors.typical``, the error model the
  old calibration was shaped around), 0.035 deg/axis per body;
* ``poe``: :mod:`spm_mechanism.plant_poe` ``typical`` (product of exponentials, 50 g
  payload at 20 mm under gravity in a Y-up world, backlash up to 0.1 deg), 0.02 deg;
* ``poe-hard``: ``hard`` (0.6 deg tilts, 0.3 mm offsets, 80 g, Z-up world, backlash up
  to 0.2 deg), 0.02 deg.

Methods: ``calibrated`` (general error model), ``mlp`` (rotation features, L-BFGS),
``paper-mlp`` (sklearn, 2700 tanh units, adam, tol 1e-3, max_iter 1000).  The floor
is the true mechanism's inverse (``plant``: ``identify.calibrated_model`` of the
truth; ``poe``: ``plant_poe.oracle_inverse``).  Also times ``spm identify`` (the CLI in
a subprocess, defaults: one held-out-path fit) on the ``poe`` data.

    .venv/bin/python bench/bench_identify_general.py            # everything (paper-mlp is slow)
    .venv/bin/python bench/bench_identify_general.py --no-paper # without the paper's network
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import subprocess
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from spm_mechanism import control, dataset, identify, plant_poe
from spm_mechanism.plant import PlantErrors, plate_rotation_with

LIM = [(-math.radians(55), math.radians(55))] * 2
TICK = 2 * math.pi / 4096


def families(paths: int, duration: float, seed: int) -> dict[str, tuple[dataset.Dataset, object]]:
    profiles = control.make_profiles(paths, duration, LIM, seed=seed, max_velocity=math.radians(60))
    out = {}
    errors = PlantErrors.typical(seed)
    rot = Rotation.random(3, random_state=seed + 11).as_matrix()
    frames = identify.Frames(rot[0], rot[1])
    data = identify.synthetic_data(partial(plate_rotation_with, errors), frames, profiles, duration, rate=300.0,
                                   noise_rad=math.radians(0.035), quantum_rad=TICK, world=rot[2], seed=seed)  # fmt: skip
    out["plant"] = (data, ("plant", errors, frames))
    for name, sev in (("poe", "typical"), ("poe-hard", "hard")):
        p = dataclasses.replace(plant_poe.PoEPlant.family(seed, sev), mocap_noise=math.radians(0.02))
        out[name] = (plant_poe.record(p, profiles, duration, rate=300.0, seed=seed), ("poe", p))
    return out


def floor(truth: tuple, train: dataset.Dataset, test: dataset.Dataset) -> tuple[float, float]:
    if truth[0] == "plant":
        oracle = identify.calibrated_model(truth[2], truth[1], train.theta.min(axis=0), train.theta.max(axis=0))
        return identify.mae_deg(oracle, test)
    th = plant_poe.oracle_inverse(truth[1], test.q01, test.theta)
    e = np.degrees(np.abs(th - test.theta)).mean(axis=0)
    return float(e[0]), float(e[1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", type=int, default=14)
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-paper", action="store_true")
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at start")
    fams = families(args.paths, args.duration, args.seed)
    methods = ["calibrated", "mlp"] + ([] if args.no_paper else ["paper-mlp"])
    rows = []
    for name, (data, truth) in fams.items():
        train_mask = data.path < args.paths - 3
        train, test = data.subset(train_mask), data.subset(~train_mask)
        fl = floor(truth, train, test)
        rows.append((name, "floor (true mechanism)", fl, float("nan")))
        for m in methods:
            t0 = time.perf_counter()
            model = identify.fit(train, m)
            sec = time.perf_counter() - t0
            mae = identify.mae_deg(model, test)
            rows.append((name, m, mae, sec))
            print(f"  {name:9s} {m:11s} {mae[0]:.4f} / {mae[1]:.4f} deg  {sec:6.2f} s  (load {os.getloadavg()[0]:.1f})",
                  flush=True)  # fmt: skip
    print()
    print(f"| plant | method | held-out MAE theta1 / theta2 (deg) | training (s) |  rows: {len(train)} train, {len(test)} held out")
    print("|---|---|---|---|")
    for name, m, mae, sec in rows:
        print(f"| {name} | {m} | {mae[0]:.3f} / {mae[1]:.3f} | {'-' if math.isnan(sec) else f'{sec:.1f}'} |")

    data = fams["poe"][0]
    with tempfile.TemporaryDirectory() as tmp:
        csv, _ = dataset.write(data, Path(tmp) / "poe.csv")
        spm = str(Path(sys.executable).with_name("spm"))
        for method in ("calibrated", "mlp"):
            t0 = time.perf_counter()
            subprocess.run([spm, "identify", str(csv), "--out", str(Path(tmp) / "m.npz"), "--method", method],
                           check=True, capture_output=True)  # fmt: skip
            print(f"`spm identify --method {method}` on {len(data)} rows: {time.perf_counter() - t0:.1f} s wall "
                  f"(load {os.getloadavg()[0]:.1f})")  # fmt: skip


if __name__ == "__main__":
    main()
