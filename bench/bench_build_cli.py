"""Where the time of ``laminate build designs/chain.py --param n=N`` goes, phase by phase.

The whole process is what a user waits for: Python start and imports, loading the
design, the build, the DXF files, the overview picture, the manifest (dict and
JSON text) and the folder write.  Each phase is timed in this interpreter with
``time.perf_counter`` (median of repeats); the imports and the whole command are
timed as fresh processes (``python -c 'import laminate.cli'`` and the installed
``laminate build``), so the table's phases can be set against the real total.

    .venv/bin/python bench/bench_build_cli.py            # N = 100, 5 repeats
    .venv/bin/python bench/bench_build_cli.py --n 30 --repeats 3
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAMINATE = Path(sys.executable).parent / "laminate"


def _process(cmd: list[str], repeats: int) -> float:
    times = []
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, cwd=tempfile.gettempdir())
        times.append(time.perf_counter() - t0)
    return statistics.median(times[1:])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=100)
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args(argv)

    import laminate
    from laminate.io import dxf, manifest, picture, write_build
    from laminate.io.folder import json_text

    chain = str(ROOT / "designs" / "chain.py")
    phases: dict[str, list[float]] = {k: [] for k in
                                      ("load design", "build", "DXF render", "overview.png", "manifest dict",
                                       "manifest JSON text", "write_build (all of it)")}
    for i in range(args.repeats + 1):
        t0 = time.perf_counter()
        d = laminate.load_design(chain, n=args.n)
        t1 = time.perf_counter()
        b = laminate.build(d)
        t2 = time.perf_counter()
        dxf.render(b)
        t3 = time.perf_counter()
        picture.overview_png(b)
        t4 = time.perf_counter()
        doc = manifest.manifest(b)
        t5 = time.perf_counter()
        json_text(doc)
        t6 = time.perf_counter()
        tmp = Path(tempfile.mkdtemp(prefix="bench-cli-"))
        try:
            t7 = time.perf_counter()
            write_build(b, tmp / "out", design_file=chain, params={"n": args.n})
            t8 = time.perf_counter()
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        if i == 0:
            continue  # warm-up
        for k, v in zip(phases, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5, t8 - t7)):
            phases[k].append(v)

    imports = _process([sys.executable, "-c", "import laminate.cli"], args.repeats)
    out = Path(tempfile.mkdtemp(prefix="bench-cli-"))
    try:
        whole = _process([str(LAMINATE), "build", chain, "--param", f"n={args.n}", "--out", str(out / "o")],
                         args.repeats)
    finally:
        shutil.rmtree(out, ignore_errors=True)

    print(f"laminate build designs/chain.py --param n={args.n}: medians of {args.repeats} (after a warm-up)")
    print(f"{'phase':28s} {'ms':>9s}")
    print(f"{'python + import laminate.cli':28s} {1e3 * imports:9.1f}   (fresh process)")
    for k, v in phases.items():
        print(f"{k:28s} {1e3 * statistics.median(v):9.1f}")
    print(f"{'whole process':28s} {1e3 * whole:9.1f}   (fresh process, the command itself)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
