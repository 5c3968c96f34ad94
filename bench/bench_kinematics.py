"""Kinematics and plant benchmark: forward / inverse for one pose and a batch, one plant step.

Targets (issue 3): one pose under 20 us, a batch of 1e6 poses under 1 s, for both
``kinematics.forward`` and ``kinematics.inverse``.  Also timed: one step of the simulated
plant (``Plant.observe``, what the servo simulator calls at 300 Hz) and
``plate_rotation_with`` on 1e5 poses (what identification calls inside least squares).

    .venv/bin/python bench/bench_kinematics.py            # median of 7 repeats
    .venv/bin/python bench/bench_kinematics.py --quick    # 3 repeats
    .venv/bin/python bench/bench_kinematics.py --strict   # exit 1 if a target is missed

It is a benchmark, not a test.  Inputs are seeded; the table shows medians after one
warm-up.  Single-pose figures are the mean over an inner loop of many calls, so timer
resolution does not matter.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable

import numpy as np

from spm_mechanism.kinematics import five_bar
from spm_mechanism.plants.plant import Plant, PlantErrors, plate_rotation_with


def median_time(fn: Callable[[], object], repeats: int, inner: int = 1) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        times.append((time.perf_counter() - t0) / inner)
    return statistics.median(times)


def fmt(seconds: float) -> str:
    if seconds < 1e-3:
        return f"{seconds * 1e6:9.2f} us"
    if seconds < 1.0:
        return f"{seconds * 1e3:9.2f} ms"
    return f"{seconds:9.3f} s "


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 repeats instead of 7")
    ap.add_argument("--strict", action="store_true", help="exit 1 when a target is missed")
    args = ap.parse_args(argv)
    repeats = 3 if args.quick else 7

    rng = np.random.default_rng(0)
    lim = np.radians(80.0)
    n_big = 1_000_000
    T1, T2 = rng.uniform(-lim, lim, n_big), rng.uniform(-lim, lim, n_big)
    Nbig = five_bar.forward(T1, T2)[:, :, 2].copy()
    t1, t2 = float(T1[0]), float(T2[0])
    n1 = Nbig[0].copy()
    plant = Plant(PlantErrors.typical(0), seed=0)
    errs = plant.errors
    n_id = 100_000
    I1, I2 = T1[:n_id].copy(), T2[:n_id].copy()

    rows: list[tuple[str, str, float, float | None]] = [
        ("forward", "1 pose", median_time(lambda: five_bar.forward(t1, t2), repeats, 2000), 20e-6),
        ("forward", "1e6 poses", median_time(lambda: five_bar.forward(T1, T2), repeats), 1.0),
        ("inverse", "1 pose", median_time(lambda: five_bar.inverse(n1), repeats, 2000), 20e-6),
        ("inverse", "1e6 poses", median_time(lambda: five_bar.inverse(Nbig), repeats), 1.0),
        ("jacobian", "1e6 poses", median_time(lambda: five_bar.jacobian(T1, T2), repeats), None),
        ("plant step (observe)", "1 pose", median_time(lambda: plant.observe(t1, t2), repeats, 200), 1 / 300),
        ("plate_rotation_with", "1e5 poses", median_time(lambda: plate_rotation_with(errs, I1, I2), repeats), None),
    ]

    print(f"{'function':<22} {'input':<10} {'median':>12} {'target':>12}  ok")
    print("-" * 64)
    missed = 0
    for name, what, t, target in rows:
        ok = "" if target is None else ("yes" if t < target else "NO")
        missed += ok == "NO"
        print(f"{name:<22} {what:<10} {fmt(t):>12} {fmt(target) if target else '':>12}  {ok}")
    print(f"\n{repeats} repeats, median; numpy {np.__version__}; plant step target = one 300 Hz period")
    return 1 if (args.strict and missed) else 0


if __name__ == "__main__":
    sys.exit(main())
