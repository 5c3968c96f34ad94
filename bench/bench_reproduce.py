"""How long ``spm reproduce --quick`` takes, as a user runs it: the whole process, start to exit.

The quick run collects 4 paths x 5 s through the real-time simulators, identifies the data
(the paper's network at 256 units and the calibrated model, each on two splits), tracks two
trajectories of 8 s with three models, runs the speed table (the Euler sweep in each of its
durations with each loop, in real time as well) and writes the report.  The simulators run in
real time, so most of it is waiting on the simulated rig whatever the machine; the rest is the
machine's.  Repeats: median, min and max over ``--repeats`` runs, with the load average
at the start (the figure grows with a loaded machine, which the table should say).

    .venv/bin/python bench/bench_reproduce.py --repeats 3
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SPM = Path(sys.executable).with_name("spm")


def one_run() -> tuple[float, float, float]:
    """Wall seconds, CPU seconds of the process and its children, load average at the start."""
    load = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([str(SPM), "reproduce", "--quick", "--out", str(Path(tmp) / "r")], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
        wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, load


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    runs = [one_run() for _ in range(args.repeats)]
    print(f"| `spm reproduce --quick`, {args.repeats} runs | median | min | max |")
    print("|---|---|---|---|")
    for k, what in enumerate(("wall time (s)", "CPU time (s)", "load average at start")):
        v = [r[k] for r in runs]
        print(f"| {what} | {statistics.median(v):.1f} | {min(v):.1f} | {max(v):.1f} |")


if __name__ == "__main__":
    main()
