"""Loop rate at 1 kHz: `spm track --rate 1000` against `spm sim up` running as a separate process.

Starts `spm sim up` (its own process), collects a short data set and identifies a
calibrated model through it (once), then runs `spm track euler-sweep --rate 1000` open
loop and `--closed-loop`, without and with `--realtime` (SCHED_FIFO, both processes)
back-to-back, and prints the achieved rate, overruns (spm_mechanism.control.looptimer: a slot
whose cycle started more than half a period late, or was missed), the period's
p50/p99/max, the bus's retries and late answers, and the machine's load before and
after each run (the machine is shared: the load is part of the figure).  First it times a
bare pty round trip (no Python on either side): the transport's own floor right now.

    .venv/bin/python bench/bench_loop_rate.py
    .venv/bin/python bench/bench_loop_rate.py --realtime yes --repeats 3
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


def _load() -> str:
    return "/".join(f"{v:.1f}" for v in os.getloadavg())


def _row(loop: str, rt: bool, args: argparse.Namespace, tm: dict, st: dict, load_before: str) -> str:
    return (f"| {loop} | {'yes' if rt else 'no'} | {args.rate:.0f} | {tm['rate_hz']:.0f} | {tm['overruns']} / {tm['slots']} "
            f"({tm['overrun_pct']:.1f} %) | {tm['late_cycles']} / {tm['missed_slots']} | {tm['period_p50_ms']:.2f} / "
            f"{tm['period_p99_ms']:.2f} / {tm['period_max_ms']:.1f} | {tm['work_p99_ms']:.2f} | "
            f"{st['servo_io'].get('retries', 0)} / {st['servo_io'].get('late_answers', 0)} | {st['pointing_mae_deg']:.3f} | "
            f"{load_before} -> {_load()} |")  # fmt: skip


def pty_floor(n: int = 5000, realtime: bool = False) -> dict[str, float]:
    """Round trips of 14 bytes through a bare pty to an echoing child process (no Python stack).

    What the transport alone costs on this machine now: the kernel hands pty data over
    through a kernel worker thread at normal priority, so under CPU load the round trip
    has a tail no SCHED_FIFO of ours removes.
    """
    import tty

    import numpy as np

    master, slave = os.openpty()
    tty.setraw(slave)
    pid = os.fork()
    if pid == 0:  # the echo
        try:
            if realtime:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
            os.close(slave)
            while (d := os.read(master, 64)) != b"q":
                os.write(master, d)
        finally:
            os._exit(0)
    os.close(master)
    was = os.sched_getscheduler(0), os.sched_getparam(0)
    if realtime:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
    ts = []
    try:
        for _ in range(n):
            t0 = time.perf_counter()
            os.write(slave, b"x" * 14)
            got = 0
            while got < 14:
                got += len(os.read(slave, 64))
            ts.append(time.perf_counter() - t0)
            time.sleep(0.0005)
    finally:
        os.write(slave, b"q")
        os.waitpid(pid, 0)
        os.close(slave)
        if realtime:
            os.sched_setscheduler(0, was[0], was[1])
    a = np.array(ts) * 1e3
    return {"p50": float(np.median(a)), "p99": float(np.percentile(a, 99)), "max": float(a.max()),
            "over_1ms_pct": float(100 * np.mean(a > 1.0))}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--payload", default="0.05", help="kg on the simulated plate (20 mm off the axis)")
    ap.add_argument("--realtime", choices=("both", "yes", "no"), default="both",
                    help="both processes at SCHED_FIFO (spm ... --realtime): yes, no, or both back-to-back (A/B)")
    ap.add_argument("--repeats", type=int, default=1, help="runs of each variant, interleaved")
    args = ap.parse_args()
    variants = {"both": [False, True], "yes": [True], "no": [False]}[args.realtime]
    spm = str(Path(sys.executable).with_name("spm"))
    with open("/proc/cpuinfo") as fh:
        cpu = next((ln.split(":", 1)[1].strip() for ln in fh if ln.lower().startswith("model name")), "?")
    print(f"machine: {cpu}, {os.cpu_count()} cores, load average (1/5/15 min) {_load()}")
    print("overrun: a release slot whose cycle started more than half a period late, or never ran (missed);"
          " rate = cycles / time")
    for rt in variants:
        f = pty_floor(realtime=rt)
        print(f"pty round trip alone (real-time {'yes' if rt else 'no'}): p50 {f['p50']:.3f} ms, p99 {f['p99']:.3f} ms, "
              f"max {f['max']:.1f} ms, {f['over_1ms_pct']:.1f} % over 1 ms (load {_load()})")  # fmt: skip
    print()
    print("| loop | real-time | target (Hz) | rate (Hz) | overruns / slots | late / missed | period p50 / p99 / max (ms) "
          "| work p99 (ms) | retries / late answers | pointing MAE (deg) | load before -> after |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        data, model = Path(tmp) / "d.csv", Path(tmp) / "m.npz"
        for k in range(args.repeats):
            for rt in variants:
                flag = ["--realtime"] if rt else []
                sim = subprocess.Popen([spm, "sim", "up", "--payload", args.payload, "--payload-offset", "20,0,0", *flag],
                                       stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)  # fmt: skip
                try:
                    info = json.loads(sim.stdout.readline())
                    dev = ["--port", info["port"], "--mocap", info["mocap"]]
                    if not model.exists():
                        subprocess.run([spm, "collect", *dev, "--out", str(data), "--paths", "4", "--duration", "4"],
                                       check=True, capture_output=True)  # fmt: skip
                        subprocess.run([spm, "identify", str(data), "--out", str(model), "--method", "calibrated",
                                        "--split", "none"], check=True, capture_output=True)  # fmt: skip
                    for extra in ([], ["--closed-loop"]):
                        loop = "closed" if extra else "open"
                        before = _load()
                        out = subprocess.run([spm, "track", "euler-sweep", "--model", str(model), *dev, "--rate",
                                              str(args.rate), "--duration", str(args.duration), "--amplitude", "20",
                                              "--settle", "0.5", *extra, *flag], capture_output=True, text=True)  # fmt: skip
                        if out.returncode != 0:
                            print(f"| {loop} | {'yes' if rt else 'no'} | failed: {out.stderr.strip()[-300:]} |", flush=True)
                            continue
                        st = json.loads(out.stdout)
                        print(_row(loop, rt, args, st["timing"], st, before), flush=True)
                finally:
                    sim.terminate()
                    sim.wait(10)


if __name__ == "__main__":
    main()
