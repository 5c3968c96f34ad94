"""Whole ``laminate build`` processes, this tree against a git revision, alternating runs.

Each side is a copy of the project's packages (``git archive`` of the revision; the
working tree for "this"), ``compileall``-ed, first on ``PYTHONPATH`` (so neither side
measures bytecode compilation, which ``PYTHONDONTWRITEBYTECODE=1`` would add); runs
alternate A, B, A, B ... so a change of machine load hits both; medians of wall
seconds and of the process's CPU seconds (user + system, less sensitive to load).
The output folder exists from the previous run (what the issue's command does when
repeated); ``--fresh`` removes it before each run.

    .venv/bin/python bench/bench_build_ab.py --base dry                 # chain n=100, 9 runs each
    .venv/bin/python bench/bench_build_ab.py --base HEAD~1 --repeats 15 -- designs/miura.py
"""

from __future__ import annotations

import argparse
import compileall
import io
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAMINATE = Path(sys.executable).parent / "laminate"
PACKAGES = ("laminate", "spm_mechanism")


def _tree(rev: str | None, into: Path) -> Path:
    """The project's packages at ``rev`` (None: the working tree), compiled, in ``into``."""
    into.mkdir(parents=True)
    if rev is None:
        for p in PACKAGES:
            shutil.copytree(ROOT / p, into / p, ignore=shutil.ignore_patterns("__pycache__"))
    else:
        data = subprocess.run(["git", "archive", rev, *PACKAGES], cwd=ROOT, capture_output=True, check=True).stdout
        with tarfile.open(fileobj=io.BytesIO(data)) as tar:
            tar.extractall(into, filter="data")
    compileall.compile_dir(into, quiet=1)
    return into


def _run(cmd: list[str], env: dict[str, str], out: Path, fresh: bool) -> tuple[float, float]:
    """(wall s, cpu s) of one process."""
    if fresh:
        shutil.rmtree(out, ignore_errors=True)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--base", default="dry", help="git revision to compare with (default: dry)")
    p.add_argument("--repeats", type=int, default=9)
    p.add_argument("--fresh", action="store_true", help="remove the output folder before each run")
    p.add_argument("args", nargs="*", help="after --: the build's arguments (default: chain n=100)")
    a = p.parse_args(argv)
    args = a.args or [str(ROOT / "designs" / "chain.py"), "--param", "n=100"]
    with tempfile.TemporaryDirectory() as tmp:
        sides = {a.base: _tree(a.base, Path(tmp) / "base"), "this tree": _tree(None, Path(tmp) / "this")}
        times: dict[str, list[tuple[float, float]]] = {k: [] for k in sides}
        for i in range(a.repeats + 1):  # the first round warms the disk cache
            for name, tree in sides.items():
                env = {**os.environ, "PYTHONPATH": str(tree)}
                out = Path(tmp) / f"out-{tree.name}"
                r = _run([str(LAMINATE), "build", *args, "--out", str(out)], env, out, a.fresh)
                if i:
                    times[name].append(r)
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"laminate build {' '.join(args)}; load average {load}; {os.cpu_count()} cpus; "
          f"median of {a.repeats} alternating runs{' (fresh folder)' if a.fresh else ''}")
    print(f"{'tree':<16}{'wall s':>9}{'cpu s':>9}{'min wall':>10}")
    for name, rs in times.items():
        print(f"{name:<16}{statistics.median(w for w, _ in rs):>9.3f}{statistics.median(c for _, c in rs):>9.3f}"
              f"{min(w for w, _ in rs):>10.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
