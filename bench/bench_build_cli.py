"""Where the time of ``laminate build designs/chain.py --param n=N`` goes, phase by phase.

The whole process is what a user waits for: Python start and imports, loading the
design, the build, the DXF files, the overview picture, the manifest (dict and
JSON text) and the folder write.  Three tables:

1. phases in this interpreter (``time.perf_counter``, median of repeats after a warm-up);
2. what the imports cost in a fresh ``laminate build`` process: ``python -X importtime``
   of the command itself, its modules' own times summed by top-level package (numpy,
   shapely, ezdxf, typer, ...), median over repeats; and Python's own start
   (``python -c pass``) and each heavy package imported alone;
3. whole processes (the installed ``laminate`` console script) against the goals:
   the 100-link chain under 1 s (issue 19; issue 12 had 0.5 s) and a 20x20 Miura
   sheet under 3 s, each with ``overview.png``; ``laminate --help`` and ``--version`` too.

Whole processes run twice: as the environment has them (``PYTHONDONTWRITEBYTECODE=1``
here, so the project's own modules, an editable install, are compiled from source at
every start) and with the project's bytecode compiled beforehand (a copy of the
project's packages, ``compileall``-ed, first on ``PYTHONPATH``: what a wheel install or
a run without that variable has).  The repository is not written to.

    .venv/bin/python bench/bench_build_cli.py            # N = 100, 5 repeats (~1 min quiet)
    .venv/bin/python bench/bench_build_cli.py --n 30 --repeats 3 --no-miura
"""

from __future__ import annotations

import argparse
import collections
import compileall
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAMINATE = Path(sys.executable).parent / "laminate"
GOALS = {"chain n=100": 1.0, "miura 20x20": 3.0}  # s, whole process (issues 12 and 19)
#: What the command imports that is not ours, each imported alone in a process.
PACKAGES = {"numpy": "numpy", "shapely": "shapely", "ezdxf": "ezdxf", "typer": "typer",
            "rich (console, table)": "rich.console, rich.table", "PIL (Image, ImageDraw)": "PIL.Image, PIL.ImageDraw",
            "pydantic (no longer)": "pydantic"}
#: Ours, the same way: the core a build needs (numpy and shapely with it), the command alone.
OURS = {"laminate core": "laminate.loading, laminate.manufacture.process", "laminate.cli": "laminate.cli",
        "+ build's writers": "laminate.cli.build, laminate.loading, laminate.io.dxf, laminate.io.picture"}
PROJECT = ("laminate", "spm_mechanism", "designs")


def _median_run(cmd: list[str], repeats: int, env: dict[str, str] | None = None, out: Path | None = None) -> float:
    """Median wall seconds of ``cmd`` as a fresh process (after one warm-up run)."""
    times = []
    for _ in range(repeats + 1):
        if out is not None:
            shutil.rmtree(out, ignore_errors=True)
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, cwd=tempfile.gettempdir(), env=env)
        times.append(time.perf_counter() - t0)
    return statistics.median(times[1:])


def _importtime(cmd: list[str], env: dict[str, str]) -> dict[str, float]:
    """Seconds of module code run per top-level package in one process (``-X importtime``)."""
    r = subprocess.run([sys.executable, "-X", "importtime", *cmd], capture_output=True, text=True,
                       cwd=tempfile.gettempdir(), env=env, check=True)
    own: dict[str, float] = collections.Counter()
    for line in r.stderr.splitlines():
        if not line.startswith("import time:") or "self [us]" in line:
            continue
        self_us, _, name = line[len("import time:"):].split("|")
        own[name.strip().split(".")[0]] += int(self_us) * 1e-6
    return own


def _phases(n: int, repeats: int) -> dict[str, float]:
    import laminate
    from laminate.io import dxf, manifest, picture, write_build
    from laminate.io.folder import json_chunks, json_text

    chain = str(ROOT / "designs" / "chain.py")
    names = ("load design", "build", "DXF render", "overview.png", "manifest dict", "manifest JSON text",
             "manifest as written", "write_build (all of it)")
    phases: dict[str, list[float]] = {k: [] for k in names}
    for i in range(repeats + 1):
        t0 = time.perf_counter()
        d = laminate.load_design(chain, n=n)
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
        # What write_build does: each device a GeoJSON that writes its own text, streamed.
        "".join(json_chunks(manifest.manifest(b, design_file=chain, params={"n": n}, encoded=True))).encode()
        t6b = time.perf_counter()
        tmp = Path(tempfile.mkdtemp(prefix="bench-cli-"))
        try:
            t7 = time.perf_counter()
            write_build(b, tmp / "out", design_file=chain, params={"n": n})
            t8 = time.perf_counter()
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        if i == 0:
            continue  # warm-up
        for k, v in zip(phases, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5, t6b - t6, t8 - t7)):
            phases[k].append(v)
    return {k: statistics.median(v) for k, v in phases.items()}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=100)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--no-miura", action="store_true", help="skip the 20x20 Miura sheet (about 2 s a run)")
    args = p.parse_args(argv)

    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; {os.cpu_count()} cpus; python {sys.version.split()[0]}")
    print(f"PYTHONDONTWRITEBYTECODE={os.environ.get('PYTHONDONTWRITEBYTECODE', '')!r}")

    # 1. phases in this interpreter
    print(f"\n1. laminate build designs/chain.py --param n={args.n}, in this interpreter; "
          f"medians of {args.repeats} (after a warm-up)")
    print(f"{'phase':28s} {'ms':>9s}")
    for k, v in _phases(args.n, args.repeats).items():
        print(f"{k:28s} {1e3 * v:9.1f}")
    print("(manifest dict / JSON text: the plain dict and its text; \"as written\": manifest(encoded=True) and\n"
          " its streamed text, what write_build does, the device GeoJSON written from coordinate arrays)")

    work = Path(tempfile.mkdtemp(prefix="bench-cli-"))
    try:
        env = dict(os.environ)
        copy = work / "compiled"
        for pkg in PROJECT:
            shutil.copytree(ROOT / pkg, copy / pkg, ignore=shutil.ignore_patterns("__pycache__"))
            compileall.compile_dir(str(copy / pkg), quiet=1)  # (py_compile writes whatever the variable says)
        compiled = {**env, "PYTHONPATH": os.pathsep.join([str(copy), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)}
        chain = [str(LAMINATE), "build", str(ROOT / "designs" / "chain.py"), "--param", f"n={args.n}",
                 "--out", str(work / "o")]

        # 2. imports
        print(f"\n2. imports of one `laminate build` process (python -X importtime, module code summed by "
              f"top-level package; median of {args.repeats}), ms")
        runs = []
        for _ in range(args.repeats):
            shutil.rmtree(work / "o", ignore_errors=True)
            runs.append(_importtime(chain, compiled))
        tops = sorted({k for r in runs for k in r}, key=lambda k: -statistics.median(r.get(k, 0.0) for r in runs))
        total = statistics.median(sum(r.values()) for r in runs)
        shown = 0.0
        for k in tops[:14]:
            v = statistics.median(r.get(k, 0.0) for r in runs)
            shown += v
            print(f"  {k:26s} {1e3 * v:8.1f}")
        print(f"  {'(all others)':26s} {1e3 * (total - shown):8.1f}")
        print(f"  {'all imports':26s} {1e3 * total:8.1f}   (with the project's bytecode compiled)")
        start = _median_run([sys.executable, "-c", "pass"], args.repeats)
        print(f"  {'python -c pass':26s} {1e3 * start:8.1f}   (interpreter start and site, a process)")
        print("  each alone, with what it imports, in a process (less python -c pass):")
        for label, mods in PACKAGES.items():
            t = _median_run([sys.executable, "-c", f"import {mods}"], args.repeats) - start
            print(f"  {label:32s} {1e3 * t:8.1f}")
        for label, mods in OURS.items():
            for how, e in (("as installed", env), ("compiled", compiled)):
                t = _median_run([sys.executable, "-c", f"import {mods}"], args.repeats, e) - start
                print(f"  {label + ', ' + how:32s} {1e3 * t:8.1f}")

        # 3. whole processes
        print(f"\n3. whole processes (the installed console script), median wall of {args.repeats}, s")
        cases = {f"chain n={args.n}": chain}
        if not args.no_miura:
            cases["miura 20x20"] = [str(LAMINATE), "build", str(ROOT / "designs" / "miura.py"), "-p", "rows=20",
                                    "-p", "cols=20", "--out", str(work / "o")]
        cases["laminate --help"] = [str(LAMINATE), "--help"]
        cases["laminate --version"] = [str(LAMINATE), "--version"]
        print(f"{'command':22s} {'as installed':>13s} {'compiled':>10s} {'goal':>6s} {'ratio':>7s}")
        for name, cmd in cases.items():
            reps = max(2, args.repeats // 2) if name.startswith("miura") else args.repeats
            plain = _median_run(cmd, reps, env, work / "o")
            fast = _median_run(cmd, reps, compiled, work / "o")
            goal = GOALS.get(name)
            tail = f"{goal:6.1f} {plain / goal:6.2f}x" if goal else ""
            print(f"{name:22s} {plain:13.3f} {fast:10.3f} {tail}")
        print("ratio = as installed / goal (under 1.00 meets it); the lead's figures come from a quiet machine")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
