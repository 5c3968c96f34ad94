"""Scale benchmark: ``laminate build designs/chain.py --param n=N`` from 100 to 5,000 links.

Two tables.  The first times each phase of the build in this interpreter (CPU time,
``time.process_time``: the fairer figure on a shared machine; median of repeats):
loading the design, ``laminate.build``, the DXF bytes (``laminate.io.dxf.render``),
``overview.png`` (``laminate.io.picture.overview_png``), the manifest dict as the folder
writer takes it (``manifest(..., encoded=True)``: devices as GeoJSON that write their own
text), its JSON text streamed in chunks (``json_chunks``, as ``write_manifest`` writes it)
and the whole folder write (``write_build``: DXF, picture, manifest and files
again, as the command does).  The second runs whole ``laminate build`` processes
(imports, table, every file) under ``/usr/bin/time``: wall seconds, peak resident
memory, and the growth exponent k (time ~ n^k) between neighbouring n.

A chain of 20 mm links is ``20 n`` mm long: beyond 500 links it is longer than the
10 m laser bed ``laminate.limits.LIMITS.length_mm`` allows, and ``laminate build``
refuses it (exit 2).  To keep measuring the issue's 5,000-link case, this bench runs
the command through a two-line launcher that raises that one bound to 1,000 m for the
run (``--bed-m``); the design, the build and every file are the command's own.

    .venv/bin/python bench/bench_chain_scale.py                  # n = 100, 300, 1000, 3000, 5000
    .venv/bin/python bench/bench_chain_scale.py --ns 100,1000 --repeats 3
    .venv/bin/python bench/bench_chain_scale.py --no-phases      # whole processes only

Goals: n = 5,000 under 10 s and 500 MB as a whole process (issue 12); n = 100 under 1 s (issue 19;
it was 0.5 s before the cut files went back to being written by ezdxf itself).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHAIN = ROOT / "designs" / "chain.py"
GOALS = {100: (1.0, None), 5000: (10.0, 500.0)}  # n: (wall s, peak MB)

_LAUNCHER = """\
import sys, laminate.limits as L
object.__setattr__(L.LIMITS, "length_mm", {bed_mm!r})  # bench only: a chain longer than the 10 m bed
from laminate.cli import main
sys.argv[0] = "laminate"
raise SystemExit(main())
"""


def _raise_bed(bed_mm: float) -> None:
    import laminate.limits

    object.__setattr__(laminate.limits.LIMITS, "length_mm", bed_mm)


def phases(n: int, repeats: int) -> dict[str, float]:
    """Median CPU seconds of each phase for an ``n``-link chain."""
    import laminate
    from laminate.io import dxf, manifest, picture, write_build
    from laminate.io.folder import json_chunks

    names = ("load", "build", "dxf", "overview", "manifest", "json", "write_build")
    got: dict[str, list[float]] = {k: [] for k in names}
    for i in range(repeats + 1):
        t = [time.process_time()]
        d = laminate.load_design(CHAIN, n=n)
        t.append(time.process_time())
        b = laminate.build(d)
        t.append(time.process_time())
        dxf.render(b)
        t.append(time.process_time())
        picture.overview_png(b)
        t.append(time.process_time())
        doc = manifest.manifest(b, encoded=True)
        t.append(time.process_time())
        sum(map(len, json_chunks(doc)))
        t.append(time.process_time())
        tmp = Path(tempfile.mkdtemp(prefix="bench-chain-"))
        try:
            write_build(b, tmp / "out", design_file=CHAIN, params={"n": n})
            t.append(time.process_time())
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        if i or repeats == 0:  # the first run warms caches and code paths
            for k, a, z in zip(names, t, t[1:]):
                got[k].append(z - a)
        del d, b, doc
    return {k: statistics.median(v) for k, v in got.items()}


def whole_builds(command: list[str], args: list[str], repeats: int, cwd: str | Path,
                 subcommand: str = "build") -> tuple[float, float]:
    """Median wall seconds (after a warm-up, unless ``repeats`` is 0) and the largest peak
    RSS (MB, ``/usr/bin/time``) of ``COMMAND SUBCOMMAND ARGS --out <a fresh folder>`` runs."""
    timer = "/usr/bin/time" if os.path.exists("/usr/bin/time") else shutil.which("time")
    walls, peaks = [], []
    for i in range(repeats + 1):
        folder = Path(tempfile.mkdtemp(prefix="bench-build-"))
        try:
            cmd = [timer, "-f", "%e s %M KB", *command, subcommand, *args, "--out", str(folder / "out")]
            t0 = time.perf_counter()
            r = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd)
            wall = time.perf_counter() - t0
        finally:
            shutil.rmtree(folder, ignore_errors=True)
        if r.returncode != 0:
            raise SystemExit(f"bench: {' '.join(args)} failed: {r.stderr.strip().splitlines()[-2:]}")
        m = re.findall(r"([\d.]+) s (\d+) KB", r.stderr)
        if i or repeats == 0:  # the first run warms caches
            walls.append(wall)
            peaks.append(int(m[-1][1]) / 1024.0 if m else float("nan"))
    return statistics.median(walls), max(peaks)


def process(n: int, repeats: int, bed_mm: float) -> tuple[float, float]:
    """Median wall seconds and the largest peak RSS (MB) of whole ``laminate build`` runs."""
    launcher = [sys.executable, "-c", _LAUNCHER.format(bed_mm=bed_mm)]
    return whole_builds(launcher, [str(CHAIN), "--param", f"n={n}"], repeats, tempfile.gettempdir())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ns", default="100,300,1000,3000,5000", help="comma-separated link counts")
    ap.add_argument("--repeats", type=int, default=3, help="repeats after a warm-up (n >= 3000: one, no warm-up)")
    ap.add_argument("--no-phases", action="store_true", help="whole processes only")
    ap.add_argument("--no-process", action="store_true", help="in-process phases only")
    ap.add_argument("--bed-m", type=float, default=1000.0, help="laser bed bound for the run, m")
    ap.add_argument("--strict", action="store_true", help="exit 1 when a goal is missed")
    args = ap.parse_args(argv)
    ns = [int(x) for x in args.ns.split(",")]
    bed_mm = 1000.0 * args.bed_m

    def reps(n: int) -> int:
        return 0 if n >= 3000 else args.repeats

    print(f"laminate build designs/chain.py --param n=N; load average {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} cores; laser bed raised to {args.bed_m:g} m for the run")
    missed = False
    if not args.no_phases:
        _raise_bed(bed_mm)
        print("\nphases in-process, CPU s (median; write_build = DXF + picture + manifest + files, as the command)")
        cols = ("load", "build", "dxf", "overview", "manifest", "json", "write_build")
        print(f"{'n':>6} " + " ".join(f"{c:>11}" for c in cols) + f" {'sum':>8}")
        for n in ns:
            p = phases(n, reps(n))
            total = p["load"] + p["build"] + p["write_build"]
            print(f"{n:>6} " + " ".join(f"{p[c]:>11.3f}" for c in cols) + f" {total:>8.3f}")
    if not args.no_process:
        print("\nwhole processes (python + imports + build + every file), median wall s, peak RSS MB")
        print(f"{'n':>6} {'wall s':>8} {'peak MB':>8} {'k (time)':>9} {'k (MB)':>7}  goal")
        prev = None
        for n in ns:
            wall, peak = process(n, reps(n), bed_mm)
            kt = km = ""
            if prev:
                kt = f"{math.log(wall / prev[1]) / math.log(n / prev[0]):.2f}"
                km = f"{math.log(peak / prev[2]) / math.log(n / prev[0]):.2f}"
            goal = GOALS.get(n)
            note = ""
            if goal:
                ok = wall < goal[0] and (goal[1] is None or peak < goal[1])
                missed |= not ok
                note = f"< {goal[0]:g} s" + (f", < {goal[1]:g} MB" if goal[1] else "") + (" ok" if ok else " MISSED")
            print(f"{n:>6} {wall:>8.2f} {peak:>8.0f} {kt:>9} {km:>7}  {note}")
            prev = (n, wall, peak)
    return 1 if (args.strict and missed) else 0


if __name__ == "__main__":
    raise SystemExit(main())
