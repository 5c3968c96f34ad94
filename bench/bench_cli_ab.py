"""Start-up of the command-line tools, this tree against a git revision, alternating runs.

Whole processes of the installed console scripts: ``laminate --version``, ``laminate
build designs/chain.py --param n=100`` (fresh folder), a usage error (``laminate build
... --kerf abc``, exit 2) and ``spm --help``.  Each side is the project's packages at
the revision (``git archive``) or the working tree, first on ``PYTHONPATH``; ``--compiled``
keeps both copies byte-compiled (what a wheel install has), otherwise the modules are
compiled from source at every start, as ``PYTHONDONTWRITEBYTECODE=1`` with the editable
install does.  Runs alternate A, B, B, A ... so a change of machine load hits both sides;
medians and minima of wall milliseconds.

    .venv/bin/python bench/bench_cli_ab.py --base main            # 15 runs each (~1 min quiet)
    .venv/bin/python bench/bench_cli_ab.py --base HEAD~3 --repeats 31 --compiled
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_build_ab import ROOT, _tree

BIN = Path(sys.executable).parent


def _commands(out: Path) -> dict[str, tuple[list[str], int]]:
    """label -> (argv, the exit status it must have)."""
    three, chain = str(ROOT / "designs" / "three-link.toml"), str(ROOT / "designs" / "chain.py")
    lam = str(BIN / "laminate")
    return {
        "laminate --version": ([lam, "--version"], 0),
        "laminate build chain n=100": ([lam, "build", chain, "--param", "n=100", "--out", str(out)], 0),
        "laminate usage error": ([lam, "build", three, "--kerf", "abc", "--out", str(out)], 2),
        "spm --help": ([str(BIN / "spm"), "--help"], 0),
    }


def _run(cmd: list[str], env: dict[str, str], out: Path, status: int) -> float:
    """Wall seconds of one process (its folder ``out`` removed first); it must exit ``status``."""
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, cwd=tempfile.gettempdir())
    wall = time.perf_counter() - t0
    if r.returncode != status:
        raise SystemExit(f"{' '.join(cmd)}: exit status {r.returncode}, not {status}")
    return wall


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--base", default="main", help="git revision to compare with (default: main)")
    p.add_argument("--repeats", type=int, default=15)
    p.add_argument("--compiled", action="store_true", help="keep both sides byte-compiled")
    a = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        sides = {a.base: _tree(a.base, Path(tmp) / "base"), "this tree": _tree(None, Path(tmp) / "this")}
        if not a.compiled:
            for tree in sides.values():
                for cache in tree.rglob("__pycache__"):
                    shutil.rmtree(cache)
        out = Path(tmp) / "out"
        cmds = _commands(out)
        walls: dict[tuple[str, str], list[float]] = {(s, c): [] for s in sides for c in cmds}
        for i in range(a.repeats + 1):  # the first round warms the disk cache
            order = list(sides.items()) if i % 2 else list(sides.items())[::-1]
            for label, (cmd, status) in cmds.items():
                for name, tree in order:
                    env = {**os.environ, "PYTHONPATH": str(tree)}
                    if not a.compiled:
                        env["PYTHONDONTWRITEBYTECODE"] = "1"
                    wall = _run(cmd, env, out, status)
                    if i:
                        walls[name, label].append(wall)
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    how = "byte-compiled" if a.compiled else "compiled from source at each start"
    print(f"load average {load}; {os.cpu_count()} cpus; {how}; median of {a.repeats} alternating runs, ms")
    names = list(sides)
    print(f"{'command':<28}" + "".join(f"{n + ' med':>16}{'min':>8}" for n in names) + f"{'med diff':>10}")
    for label in cmds:
        meds = [statistics.median(walls[n, label]) * 1e3 for n in names]
        mins = [min(walls[n, label]) * 1e3 for n in names]
        row = "".join(f"{m:>16.1f}{lo:>8.1f}" for m, lo in zip(meds, mins))
        print(f"{label:<28}{row}{meds[1] - meds[0]:>+10.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
