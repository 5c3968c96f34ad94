"""Bounded imports benchmark (issue 20): how long and how much memory the big hostile
drawings take to be refused (or read) by ``laminate validate``.

Each case is a small generated file that, before the bounds, hung or ate gigabytes:

- ``circles-30k``: 30 000 HOLE circles in one body (3.3 MB of DXF; circles were paired n x n);
- ``open-ends-20k``: 20 000 open SVG segments (open ends were paired n x n);
- ``insert-25-levels``: DXF blocks that double at each of 25 levels (2^26 lines from 26 kB);
- ``use-25-levels``: SVG ``<use>`` doubling the same way (1.5 kB);
- ``minsert-10000x10000``: one MINSERT array of 10^8 circles;
- ``arc-1e300``, ``ellipse-1e8``, ``cubic-1e12``: curves far beyond the laser bed;
- ``fold-5000-digits``: a FOLD coordinate of 5000 digits;
- ``square`` (a good drawing, for the tool's own start-up and size).

Every case runs as its own ``laminate validate`` process; the times are the medians of
the repeats (wall clock, and the CPU time the process used, steadier on a busy machine),
the memory the process's peak resident set (``wait4``).

    .venv/bin/python bench/bench_hostile_import.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
LAMINATE = str(Path(sys.executable).parent / "laminate")

from tests.laminate.test_hostile_drawings import CASES, SQUARE, dxf, svg  # noqa: E402


def circles(doc) -> None:
    msp = doc.modelspace()
    msp.add_lwpolyline([(0, 0), (2000, 0), (2000, 1500), (0, 1500)], close=True, dxfattribs={"layer": "OUTLINE"})
    for i in range(30_000):
        msp.add_circle((5 + 10 * (i % 200), 5 + 10 * (i // 200)), 2.0, dxfattribs={"layer": "HOLE"})


def open_ends() -> str:
    return "".join(f'<line x1="{i / 10}" y1="0" x2="{i / 10}" y2="0.5" stroke="#000"/>' for i in range(20_000))


def square(doc) -> None:
    msp = doc.modelspace()
    msp.add_lwpolyline(SQUARE, close=True, dxfattribs={"layer": "OUTLINE"})
    msp.add_line((20, 0), (20, 20), dxfattribs={"layer": "HINGE"})


BUILDERS = {
    "square": dxf(square),
    "circles-30k": dxf(circles),
    "open-ends-20k": svg(open_ends(), 'width="2000mm" height="1mm" viewBox="0 0 2000 1"'),
    "insert-25-levels": CASES["dxf-insert-nesting-25-levels"][0],
    "use-25-levels": CASES["svg-use-nesting-25-levels"][0],
    "minsert-10000x10000": CASES["dxf-minsert-10000-by-10000"][0],
    "arc-1e300": CASES["dxf-arc-radius-1e300"][0],
    "ellipse-1e8": CASES["dxf-ellipse-1e8"][0],
    "cubic-1e12": CASES["svg-cubic-control-points-1e12"][0],
    "fold-5000-digits": CASES["fold-integer-of-5000-digits"][0],
}


def run(path: Path) -> tuple[float, float, float, int, str]:
    """Wall seconds, CPU seconds, peak resident set (MB; ``wait4`` on the child itself),
    exit status and the first line of stderr of one ``laminate validate``."""
    t = time.perf_counter()
    proc = subprocess.Popen([LAMINATE, "validate", path.name], cwd=path.parent, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    out = proc.stdout.read()
    err = proc.stderr.read()
    _, status, usage = os.wait4(proc.pid, 0)
    seconds = time.perf_counter() - t
    proc.returncode = os.waitstatus_to_exitcode(status)
    line = (err.strip().splitlines() or out.strip().splitlines() or [""])[0]
    return seconds, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024, proc.returncode, line


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one repeat instead of three")
    args = ap.parse_args()
    repeats = 1 if args.quick else 3
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, make in BUILDERS.items():
            folder = Path(tmp) / name
            folder.mkdir()
            path = make(folder)
            runs = [run(path) for _ in range(repeats)]
            seconds = statistics.median(r[0] for r in runs)
            cpu = statistics.median(r[1] for r in runs)
            rss = max(r[2] for r in runs)
            code, line = runs[-1][3], runs[-1][4]
            rows.append((name, path.stat().st_size, seconds, cpu, rss, code, line.replace(str(folder) + "/", "")))
    print(f"{'case':<22}{'file':>10}{'wall s':>8}{'cpu s':>8}{'peak MB':>9}{'exit':>6}  first line")
    for name, size, seconds, cpu, rss, code, line in rows:
        shown = line if len(line) <= 100 else line[:97] + "..."
        print(f"{name:<22}{size / 1000:>8.1f}kB{seconds:>8.2f}{cpu:>8.2f}{rss:>9.0f}{code:>6}  {shown}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
