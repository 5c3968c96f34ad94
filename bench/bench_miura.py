"""Scale benchmark: Miura-ori sheets, design to DXF cut files, with bridges and reliefs.

For 10x10, 20x20 and 40x40 panels (100 to 1,600 bodies, up to 3,120 hinges) it times
``laminate.build(design)`` and ``laminate.io.dxf.render(build)`` (the DXF bytes of
every layer and the release, written to nothing) in this interpreter, median of
repeats after one warm-up, and prints the figures with the growth against panel
count (time ~ panels^k).  Goals (issue 12): 20x20 under 1 s, growth at most 5x for
4x the panels (k <= 1.16).

With ``--process`` it also times whole ``laminate build`` processes (imports, build,
DXF, manifest and overview.png included) of the 100-link chain, the 20x20 sheet and
the 5,000-link chain, with the peak resident memory of each (``/usr/bin/time``); the
5,000-link chain is 100 m long, beyond the 10 m laser bed ``laminate build`` accepts, so it
runs through ``bench_chain_scale.py``'s launcher, which raises that one bound for the run.

    .venv/bin/python bench/bench_miura.py            # in-process table
    .venv/bin/python bench/bench_miura.py --quick    # fewer repeats
    .venv/bin/python bench/bench_miura.py --process  # and the whole-process runs

A benchmark, not a test: exits 0 unless ``--strict`` is given and a goal is missed.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

import laminate
import laminate.io.dxf

ROOT = Path(__file__).resolve().parents[1]
SIZES = (10, 20, 40)
GOAL_20 = 1.0  # s, build + DXF of 20x20
GOAL_K = math.log(5.0) / math.log(4.0)  # at most 5x the time for 4x the panels
PROCESS_GOALS = {"chain n=100": 1.0, "miura 20x20": 3.0, "chain n=5000": 10.0}  # n=100: issue 19
MEMORY_GOAL_MB = 500.0


def time_sheet(n: int, repeats: int) -> dict[str, float]:
    """Median seconds of build and DXF for an n x n sheet, with its counts."""
    design = laminate.load_design(ROOT / "designs" / "miura.py", rows=n, cols=n)
    builds, dxfs, cpus = [], [], []
    b = None
    for i in range(repeats + 1):
        c0 = time.process_time()
        t0 = time.perf_counter()
        b = laminate.build(design)
        t1 = time.perf_counter()
        laminate.io.dxf.render(b)
        t2 = time.perf_counter()
        c1 = time.process_time()
        if i:  # the first run warms caches and code paths
            builds.append(t1 - t0)
            dxfs.append(t2 - t1)
            cpus.append(c1 - c0)
        # A fresh design value each time: validation is cached on the value.
        design = laminate.load_design(ROOT / "designs" / "miura.py", rows=n, cols=n)
    assert b is not None
    return {"n": n, "bodies": len(b.design.bodies), "hinges": len(b.hinges), "bridges": len(b.bridges),
            "reliefs": len(b.reliefs), "build": statistics.median(builds), "dxf": statistics.median(dxfs),
            "cpu": statistics.median(cpus)}


def process_runs(repeats: int) -> list[tuple[str, float, float]]:
    """Whole ``laminate build`` processes: (case, median wall s, peak RSS MB)."""
    from bench_chain_scale import _LAUNCHER, whole_builds  # the 5,000-link chain (100 m) is longer than the 10 m bed

    exe = [str(Path(sys.executable).parent / "laminate")]
    long_chain = [sys.executable, "-c", _LAUNCHER.format(bed_mm=1e6)]
    cases = {
        "chain n=100": (exe, ["designs/chain.py", "-p", "n=100"]),
        "miura 20x20": (exe, ["designs/miura.py", "-p", "rows=20", "-p", "cols=20"]),
        "chain n=5000": (long_chain, ["designs/chain.py", "-p", "n=5000"]),
    }
    return [(name, *whole_builds(command, args, repeats, ROOT)) for name, (command, args) in cases.items()]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--process", action="store_true", help="also time whole `laminate build` processes")
    ap.add_argument("--strict", action="store_true", help="exit 1 when a goal is missed")
    args = ap.parse_args()
    repeats = {10: 3, 20: 3, 40: 1} if args.quick else {10: 7, 20: 5, 40: 3}
    load = os.getloadavg()[0]
    print(f"Miura-ori sheets, build + DXF (render) in-process; medians, s (wall; cpu = this process's CPU "
          f"time, the fairer figure on a loaded machine); load average {load:.1f} on {os.cpu_count()} cores")
    print(f"{'panels':>9} {'bodies':>7} {'hinges':>7} {'bridges':>8} {'reliefs':>8} {'build':>8} {'dxf':>7} "
          f"{'total':>7} {'cpu':>7}")
    rows = []
    for n in SIZES:
        r = time_sheet(n, repeats[n])
        rows.append(r)
        print(f"{n:>4}x{n:<4} {r['bodies']:>7} {r['hinges']:>7} {r['bridges']:>8} {r['reliefs']:>8} "
              f"{r['build']:>8.3f} {r['dxf']:>7.3f} {r['build'] + r['dxf']:>7.3f} {r['cpu']:>7.3f}")
    totals = [r["build"] + r["dxf"] for r in rows]
    panels = [r["bodies"] for r in rows]
    ks = [math.log(totals[i + 1] / totals[i]) / math.log(panels[i + 1] / panels[i]) for i in range(len(rows) - 1)]
    print("growth k (time ~ panels^k) 10->20, 20->40: " + ", ".join(f"{k:.2f}" for k in ks)
          + f"  (goal k <= {GOAL_K:.2f}: at most 5x the time for 4x the panels)")
    t20 = totals[SIZES.index(20)]
    c20 = rows[SIZES.index(20)]["cpu"]
    print(f"20x20: {t20:.3f} s wall, {c20:.3f} s cpu (goal < {GOAL_20:g} s)")
    missed = t20 >= GOAL_20 or any(k > GOAL_K for k in ks)
    if args.process:
        print(f"\nwhole `laminate build` processes (overview.png included); median wall s, peak RSS MB")
        for name, wall, peak in process_runs(1 if args.quick else 3):
            goal = PROCESS_GOALS[name]
            print(f"{name:>14} {wall:>8.2f} s (goal < {goal:g}) {peak:>8.0f} MB")
            missed |= wall >= goal or (name == "chain n=5000" and peak >= MEMORY_GOAL_MB)
    return 1 if (args.strict and missed) else 0


if __name__ == "__main__":
    sys.exit(main())
