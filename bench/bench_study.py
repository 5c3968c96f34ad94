"""Study benchmark: one sample's time split into its steps, and samples per second on 1 and 2 local workers.

Part 1 runs :func:`spm_mechanism.studies.study.evaluate_sample` in this process on the default
settings of ``spm study tolerance`` (3 paths x 10 s x 100 Hz = 3000 rows, calibrated fit
on all of them, a 15 x 15 workspace grid) and prints the median time of each step.
Part 2 runs the same study through the dask engine (``study_engine.run_study``, the code
``spm study tolerance --workers K`` runs) on a LocalCluster of 1, then 2 worker
processes, and prints samples per second after the cluster is up, the speed-up (target:
>= 1.7x on 2 cores) and the cost of a 10,000-sample study on a 2-core laptop and on a
64-core cluster extrapolated from those figures.  The load average is printed before
and after each part: on a machine other people use, the speed-up says more about the
load than about the engine; re-run it on a quiet machine.

    .venv/bin/python bench/bench_study.py              # ~3 min: 5 samples in-process, 16 per cluster run
    .venv/bin/python bench/bench_study.py --quick      # ~1 min: smaller data sets
    .venv/bin/python bench/bench_study.py --samples 40 --strict   # exit 1 if the speed-up misses 1.7x
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from spm_mechanism.studies import study, study_engine

TARGET_SPEEDUP = 1.7


def load() -> str:
    a, b, c = os.getloadavg()
    return f"load average {a:.2f} {b:.2f} {c:.2f} on {os.cpu_count()} cores"


def config(quick: bool) -> study.StudyConfig:
    if not quick:
        return study.StudyConfig.default()
    return study.config_from_dict({"data": {"paths": 2, "duration_s": 5.0, "rate_hz": 60.0, "fit_rows": 600}})


def steps(cfg: study.StudyConfig, n: int, seed: int) -> dict[str, float]:
    study.evaluate_sample(cfg, seed, 10_000)  # warm-up: imports and caches
    runs: dict[str, list[float]] = {s: [] for s in (*study.STEPS, "total", "cpu")}
    for i in range(n):
        c0 = time.process_time()
        _, st = study.evaluate_sample(cfg, seed, i)
        runs["cpu"].append(time.process_time() - c0)
        for k, v in st.items():
            runs[k].append(v)
        runs["total"].append(sum(st.values()))
    return {k: statistics.median(v) for k, v in runs.items()}


def throughput(cfg: study.StudyConfig, workers: int, samples: int, seed: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="bench-study-") as tmp:
        out = study_engine.run_study(
            kind="tolerance", task=study.evaluate_batch, task_args=(cfg, seed), columns=study.columns(),
            samples=samples, seed=seed, settings=cfg.to_json(), out=Path(tmp) / "s", title="bench", workers=workers,
        )  # fmt: skip
    e = out.engine
    return {"workers": workers, "samples": e["samples"], "run_s": e["run_seconds"], "wall_s": e["wall_seconds"],
            "rate": e["samples"] / e["run_seconds"],
            "busy": e["task_seconds"] / e["run_seconds"],  # workers kept busy by the engine, on average
            "cores": e["task_cpu_seconds"] / e["run_seconds"],  # CPU the workers got from the machine
            "cpu_per_sample": e["task_cpu_seconds"] / e["samples"]}  # fmt: skip


def hours(seconds: float) -> str:
    return f"{seconds / 3600:.2f} h" if seconds >= 3600 else f"{seconds / 60:.1f} min"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=16, help="samples per cluster run")
    ap.add_argument("--step-samples", type=int, default=5, help="samples timed in-process for the step split")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="2 paths x 5 s x 60 Hz data sets")
    ap.add_argument("--strict", action="store_true", help=f"exit 1 if the 2-worker speed-up is below {TARGET_SPEEDUP}x")
    args = ap.parse_args()
    cfg = config(args.quick)
    d = cfg.data
    print(f"settings: {d.paths} paths x {d.duration_s:g} s x {d.rate_hz:g} Hz, fit on <= {d.fit_rows} rows, "
          f"{cfg.workspace.grid}x{cfg.workspace.grid} workspace grid")  # fmt: skip

    print(f"\n[{load()}]")
    st = steps(cfg, args.step_samples, args.seed)
    print(f"One sample, in this process; median of {args.step_samples}, ms")
    print(f"{'step':<12}{'ms':>10}{'share':>9}")
    print("-" * 31)
    for k in (*study.STEPS, "total"):
        print(f"{k:<12}{st[k] * 1e3:>10.1f}{st[k] / st['total'] * 100:>8.1f}%")
    print(f"{'CPU time':<12}{st['cpu'] * 1e3:>10.1f}   (this process's CPU seconds per sample: wall minus waiting for a core)")

    res = []
    for w in (1, 2):
        print(f"\n[{load()}] LocalCluster with {w} worker(s), {args.samples} samples ...", flush=True)
        res.append(throughput(cfg, w, args.samples, args.seed))
    print(f"[{load()}]")
    print("\nSamples per second through the dask engine (after the cluster is up)")
    print(f"{'workers':>8}{'samples':>9}{'run s':>8}{'start s':>9}{'samples/s':>11}{'speed-up':>10}"
          f"{'busy':>7}{'cores':>7}{'CPU s/sample':>14}")  # fmt: skip
    print("-" * 83)
    for r in res:
        print(f"{r['workers']:>8}{r['samples']:>9}{r['run_s']:>8.1f}{r['wall_s'] - r['run_s']:>9.1f}"
              f"{r['rate']:>11.3f}{r['rate'] / res[0]['rate']:>9.2f}x{r['busy']:>7.2f}{r['cores']:>7.2f}"
              f"{r['cpu_per_sample']:>14.2f}")  # fmt: skip
    print("busy: workers running a task, on average (the engine's share of the speed-up); cores: CPU the workers\n"
          "got (the machine's share: on a loaded machine it stays below the worker count however busy they are)")
    speedup = res[1]["rate"] / res[0]["rate"]
    busy_eff = res[1]["busy"] / 2.0
    cpu = res[1]["cpu_per_sample"]
    print(f"\nspeed-up the engine allows on 2 idle cores: {res[1]['busy'] / res[0]['busy']:.2f}x "
          f"(busy 2 workers / busy 1 worker)")
    print(f"10,000 samples at {cpu:.2f} CPU s each with the engine's measured {busy_eff:.0%} worker occupancy: "
          f"2-core laptop {hours(10_000 * cpu / (2 * busy_eff))}, 64-core cluster {hours(10_000 * cpu / (64 * busy_eff))}")
    print(f"10,000 samples at this run's 2-worker rate ({res[1]['rate']:.3f} samples/s, this machine as loaded): "
          f"{hours(10_000 / res[1]['rate'])}")
    ok = speedup >= TARGET_SPEEDUP
    print(f"speed-up {speedup:.2f}x, target >= {TARGET_SPEEDUP}x: {'met' if ok else 'MISSED'}")
    return 0 if ok or not args.strict else 1


if __name__ == "__main__":
    sys.exit(main())
