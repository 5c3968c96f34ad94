"""Loop rate at 1 kHz: `spm track --rate 1000` against `spm sim up` running as a separate process.

Starts `spm sim up` (its own process), collects a short data set and identifies a
calibrated model through it, then runs `spm track euler-sweep --rate 1000` open loop
and `--closed-loop`, and prints the achieved rate, overruns and period p99 with the
machine's load (the machine is shared: the load is part of the figure).

    .venv/bin/python bench/bench_loop_rate.py
    .venv/bin/python bench/bench_loop_rate.py --rate 500 --duration 10
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--payload", default="0.05", help="kg on the simulated plate (20 mm off the axis)")
    ap.add_argument("--realtime", action="store_true", help="both processes at SCHED_FIFO (spm ... --realtime)")
    args = ap.parse_args()
    rt = ["--realtime"] if args.realtime else []
    spm = str(Path(sys.executable).with_name("spm"))
    with open("/proc/cpuinfo") as fh:
        cpu = next((ln.split(":", 1)[1].strip() for ln in fh if ln.lower().startswith("model name")), "?")
    print(f"machine: {cpu}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    sim = subprocess.Popen([spm, "sim", "up", "--payload", args.payload, "--payload-offset", "20,0,0", *rt],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)  # fmt: skip
    try:
        info = json.loads(sim.stdout.readline())
        dev = ["--port", info["port"], "--mocap", info["mocap"]]
        with tempfile.TemporaryDirectory() as tmp:
            data, model = Path(tmp) / "d.csv", Path(tmp) / "m.npz"
            subprocess.run([spm, "collect", *dev, "--out", str(data), "--paths", "4", "--duration", "4"],
                           check=True, capture_output=True)  # fmt: skip
            subprocess.run([spm, "identify", str(data), "--out", str(model), "--method", "calibrated", "--split", "none"],
                           check=True, capture_output=True)  # fmt: skip
            print(f"| loop | target (Hz) | rate (Hz) | overruns / cycles | period p99 (ms) | work p99 (ms) | pointing MAE (deg) | load |")
            print("|---|---|---|---|---|---|---|---|")
            print(f"(real-time priority: {'yes' if rt else 'no'})")
            for extra in ([], ["--closed-loop"]):
                t0 = time.perf_counter()
                out = subprocess.run([spm, "track", "euler-sweep", "--model", str(model), *dev, "--rate", str(args.rate),
                                      "--duration", str(args.duration), "--amplitude", "20", "--settle", "0.5", *extra, *rt],
                                     capture_output=True, text=True)  # fmt: skip
                if out.returncode != 0:
                    print(f"| {'closed' if extra else 'open'} | failed: {out.stderr.strip()[-200:]} |")
                    continue
                st = json.loads(out.stdout)
                tm = st["timing"]
                print(f"| {'closed' if extra else 'open'} | {args.rate:.0f} | {tm['rate_hz']:.0f} | {tm['overruns']} / {st['cycles']} "
                      f"| {tm['period_p99_ms']:.2f} | {tm['work_p99_ms']:.2f} | {st['pointing_mae_deg']:.3f} | {os.getloadavg()[0]:.1f} |",
                      flush=True)  # fmt: skip
    finally:
        sim.terminate()
        sim.wait(10)


if __name__ == "__main__":
    main()
