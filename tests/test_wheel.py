"""The wheel built from this checkout, installed with its base dependencies alone into a fresh
venv, works in a folder outside the repository: ``laminate build``, ``view`` (three.js from the
package, no npm) and ``export -f mjcf`` of a design copied there, ``spm export-mjcf`` of the flat
pattern the package carries, and an ``spm`` command whose extra is missing says which.

The sources are copied to a temporary folder and the wheel built there (setuptools' PEP 517
backend in-process, no build isolation: nothing to download), so the checkout gets no
``build/`` or ``*.egg-info``.  pip installs the base dependencies at the versions of
``requirements.lock`` (as constraints: its hashes are for the full set), which ``make``
installed already, so they come from pip's cache.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: What the wheel is built from: the packages, the build step and the three.js pin it reads.
SOURCES = ("laminate", "spm_mechanism", "pyproject.toml", "README.md", "MANIFEST.in",
           "tools/build_three.py", "tools/package.json", "tools/package-lock.json")  # fmt: skip


def _constraints(lock: Path, out: Path) -> Path:
    """``name==version`` of every package of the lock (hashes dropped: constraints cannot carry them)."""
    pins = re.findall(r"^([A-Za-z0-9_.-]+==[^\s\\]+)", lock.read_text(encoding="utf-8"), flags=re.MULTILINE)
    out.write_text("\n".join(pins) + "\n", encoding="utf-8")
    return out


def _env() -> dict[str, str]:
    # (bytecode allowed: the first command compiles what it imports into the venv, the others reuse it)
    return {k: v for k, v in os.environ.items() if not k.startswith(("LAMINATE_", "PYTHON", "VIRTUAL_ENV"))}


def _install(tmp: Path) -> dict:
    """A fresh venv in ``tmp`` holding the wheel and the base dependencies; where things are."""
    src = tmp / "src"
    for rel in SOURCES:
        target = src / rel
        if (ROOT / rel).is_dir():
            shutil.copytree(ROOT / rel, target, ignore=shutil.ignore_patterns("__pycache__", "*.pyc", ".three-*"))
        else:
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(ROOT / rel, target)
    build = subprocess.run([sys.executable, "-c", "import setuptools.build_meta as b; print(b.build_wheel('dist'))"],
                           cwd=src, capture_output=True, text=True, env=_env())  # fmt: skip
    assert build.returncode == 0, build.stderr[-3000:]
    wheel = src / "dist" / build.stdout.split()[-1]
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    pip = subprocess.run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), "install", "--quiet",
                          "--no-compile", "-c", str(_constraints(ROOT / "requirements.lock", tmp / "constraints.txt")),
                          str(wheel)], capture_output=True, text=True, env=_env())  # fmt: skip
    assert pip.returncode == 0, pip.stderr[-3000:]
    work = tmp / "elsewhere"
    work.mkdir()
    shutil.copyfile(ROOT / "designs" / "three-link.toml", work / "three-link.toml")
    return {"wheel": wheel, "bin": venv / "bin", "work": work}


def _run(installed: dict, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(installed["bin"] / args[0]), *args[1:]], cwd=installed["work"], capture_output=True,
                          text=True, env=_env(), timeout=300)  # fmt: skip


def _the_wheel_carries_three_js_with_its_licence_and_the_spm_pattern_but_no_checkout_files(installed: dict) -> None:
    names = set(zipfile.ZipFile(installed["wheel"]).namelist())
    assert {"laminate/io/three/LICENSE", "laminate/io/three/build/three.module.js", "laminate/io/viewer.html",
            "spm_mechanism/flat_pattern.py"} <= names
    assert "MIT License" in zipfile.ZipFile(installed["wheel"]).read("laminate/io/three/LICENSE").decode()
    assert not {n.split("/")[0] for n in names} & {"tools", "designs", "tests", "bench", "node_modules"}


def _the_base_install_has_none_of_the_extras(installed: dict) -> None:
    from laminate.cli.extras import EXTRAS

    code = "import importlib.util as u, sys; print([m for m in sys.argv[1:] if u.find_spec(m)])"
    modules = sorted({m for ms in EXTRAS.values() for m in ms})
    out = subprocess.run([str(installed["bin"] / "python"), "-c", code, *modules], capture_output=True, text=True,
                         check=True, env=_env())  # fmt: skip
    assert json.loads(out.stdout.replace("'", '"')) == []


def _build_view_and_export_mjcf_work_outside_the_repository(installed: dict) -> None:
    work = installed["work"]
    for args in (("laminate", "build", "three-link.toml"), ("laminate", "view", "three-link.toml"),
                 ("laminate", "export", "three-link.toml", "-f", "mjcf")):
        r = _run(installed, *args)
        assert r.returncode == 0, (args, r.stderr)
    assert sorted(p.name for p in (work / "output" / "three-link" / "layers").iterdir())[0] == "00-rigid-bottom.dxf"
    page = (work / "output" / "three-link-view" / "index.html").read_text(encoding="utf-8")
    imports = json.loads(re.search(r'<script type="importmap">(.*?)</script>', page, flags=re.S).group(1))["imports"]
    assert imports["three"].startswith("data:text/javascript;base64,")
    assert "<mujoco" in (work / "output" / "three-link.xml").read_text(encoding="utf-8")


def _both_tools_answer_help_there(installed: dict) -> None:
    for tool in ("laminate", "spm"):
        r = _run(installed, tool, "--help")
        assert r.returncode == 0 and "Usage" in r.stdout, (tool, r.stderr)


def _spm_export_mjcf_finds_its_flat_pattern_in_the_package(installed: dict) -> None:
    r = _run(installed, "spm", "export-mjcf")
    assert r.returncode == 0, r.stderr
    model = (installed["work"] / "output" / "spm-mjcf" / "spm.xml").read_text(encoding="utf-8")
    assert 'name="servo1"' in model and 'name="plate"' in model


def _an_spm_command_whose_extra_is_missing_names_it_in_one_line(installed: dict) -> None:
    r = _run(installed, "spm", "study", "tolerance", "--samples", "2", "--out", "study")
    assert (r.returncode, r.stdout) == (2, "")
    assert r.stderr == "error: spm study tolerance needs the 'study' extra: pip install 'laminate-spm[study]'\n"
    assert not (installed["work"] / "study").exists()


def test_the_wheel_with_base_dependencies_alone_works_outside_the_repository(tmp_path):
    """One test, so that one worker builds and installs the wheel once (the checks below share it)."""
    installed = _install(tmp_path)
    _the_wheel_carries_three_js_with_its_licence_and_the_spm_pattern_but_no_checkout_files(installed)
    _the_base_install_has_none_of_the_extras(installed)
    _build_view_and_export_mjcf_work_outside_the_repository(installed)
    _both_tools_answer_help_there(installed)
    _spm_export_mjcf_finds_its_flat_pattern_in_the_package(installed)
    _an_spm_command_whose_extra_is_missing_names_it_in_one_line(installed)
