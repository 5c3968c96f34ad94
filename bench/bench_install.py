"""What an install from the wheel costs: its size with the base dependencies and with ``[all]``, the
time to build and install it, and how fast ``laminate --help`` and ``spm --help`` start there.

Builds the wheel from this checkout (setuptools' backend, no isolation, as ``tests/test_wheel.py``
does), installs it into two fresh venvs (base, and ``[all]``) at the versions of
``requirements.lock`` (from pip's cache after ``make``), and reports site-packages sizes (no
bytecode: pip is told ``--no-compile``; the first start of each command compiles what it imports,
so the help timings are taken after one warm-up run) and the median and minimum of ``--repeats``
starts of each ``--help`` in each venv.

    .venv/bin/python bench/bench_install.py --repeats 11
"""

from __future__ import annotations

import argparse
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
SOURCES = ("laminate", "spm_mechanism", "pyproject.toml", "README.md", "MANIFEST.in",
           "tools/build_three.py", "tools/package.json", "tools/package-lock.json")  # fmt: skip


def _size(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file() and not p.is_symlink())


def _wheel(tmp: Path) -> Path:
    src = tmp / "src"
    for rel in SOURCES:
        if (ROOT / rel).is_dir():
            shutil.copytree(ROOT / rel, src / rel, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            (src / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(ROOT / rel, src / rel)
    out = subprocess.run([sys.executable, "-c", "import setuptools.build_meta as b; print(b.build_wheel('dist'))"],
                         cwd=src, check=True, capture_output=True, text=True).stdout.split()[-1]  # fmt: skip
    return src / "dist" / out


def _venv(tmp: Path, name: str, requirement: str, constraints: Path) -> tuple[Path, float]:
    venv = tmp / name
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), "install", "--quiet",
                    "--no-compile", "-c", str(constraints), requirement], check=True)  # fmt: skip
    return venv, time.perf_counter() - t0


def _starts(exe: Path, repeats: int) -> tuple[float, float]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    subprocess.run([str(exe), "--help"], check=True, capture_output=True, env=env)  # warm-up: compiles
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([str(exe), "--help"], check=True, capture_output=True, env=env)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3, min(times) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=11)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        pins = re.findall(r"^([A-Za-z0-9_.-]+==[^\s\\]+)", (ROOT / "requirements.lock").read_text(), flags=re.M)
        constraints = tmp / "constraints.txt"
        constraints.write_text("\n".join(pins) + "\n")
        t0 = time.perf_counter()
        wheel = _wheel(tmp)
        built = time.perf_counter() - t0
        print(f"wheel {wheel.name}: {wheel.stat().st_size / 1e6:.2f} MB, built in {built:.1f} s\n")
        print("| install | site-packages (MB) | pip install (s) | `laminate --help` median / min (ms) "
              "| `spm --help` median / min (ms) |")
        print("|---|---|---|---|---|")
        for label, req in (("base", str(wheel)), ("[all]", f"{wheel}[all]")):
            venv, seconds = _venv(tmp, label.strip("[]"), req, constraints)
            site = next((venv / "lib").glob("python3*/site-packages"))
            lam, spm = (_starts(venv / "bin" / tool, args.repeats) for tool in ("laminate", "spm"))
            print(f"| {label} | {_size(site) / 1e6:.0f} | {seconds:.1f} | {lam[0]:.0f} / {lam[1]:.0f} "
                  f"| {spm[0]:.0f} / {spm[1]:.0f} |")


if __name__ == "__main__":
    main()
