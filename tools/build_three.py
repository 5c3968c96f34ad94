"""The build step that puts three.js inside the package, so `laminate view` needs no npm at run time.

setuptools runs :class:`BuildPy` (``[tool.setuptools.cmdclass]`` in pyproject.toml) for a wheel,
an sdist's wheel and an editable install alike.  Before the usual ``build_py`` it makes sure
``laminate/io/three/`` in the source tree holds the three.js files the viewer inlines (the values
of ``_THREE_FILES`` in ``laminate/io/viewer.py``, read without importing it), three's
``package.json`` and its MIT ``LICENSE``, all of the version and tarball pinned in
``tools/package-lock.json``.  The folder is package data, so a wheel carries it; an editable
install maps the package onto the source tree, so the same folder serves it (setuptools asks
editable build steps to write "in place": ``setuptools.command.build.SubCommand``).

Where the files come from, first that works:

1. the folder already holds the pinned version (a second build, or an sdist);
2. ``tools/node_modules/three`` (after ``npm ci`` in ``tools/``) at the pinned version;
3. the pinned tarball: ``npm pack three@VERSION`` (npm's cache and registry), or without npm
   the registry's tarball URL over HTTPS.

Every tarball is checked against the lock's ``integrity`` (sha512) before anything is unpacked;
the folder is filled beside its place and moved in whole, so a failed step leaves no half copy.
"""

from __future__ import annotations

import ast
import base64
import hashlib
import io
import json
import os
import shutil
import subprocess
import tarfile
import tempfile
import urllib.request
from pathlib import Path

from setuptools.command.build_py import build_py as _build_py

ROOT = Path(__file__).resolve().parents[1]
DEST = ROOT / "laminate" / "io" / "three"
LOCK = ROOT / "tools" / "package-lock.json"
VIEWER = ROOT / "laminate" / "io" / "viewer.py"
REGISTRY = "https://registry.npmjs.org/three/-/three-{version}.tgz"


def pinned() -> tuple[str, str]:
    """three's version and sha512 integrity string in ``tools/package-lock.json``."""
    entry = json.loads(LOCK.read_text(encoding="utf-8"))["packages"]["node_modules/three"]
    return entry["version"], entry["integrity"]


def wanted() -> list[str]:
    """Paths inside the npm package that the viewer reads, with the licence and package.json."""
    tree = ast.parse(VIEWER.read_text(encoding="utf-8"))
    for node in tree.body:
        target = node.target if isinstance(node, ast.AnnAssign) else (node.targets[0] if isinstance(node, ast.Assign) else None)
        if isinstance(target, ast.Name) and target.id == "_THREE_FILES":
            return sorted({*ast.literal_eval(node.value).values(), "LICENSE", "package.json"})
    raise RuntimeError(f"no _THREE_FILES in {VIEWER}")


def _version(folder: Path) -> str | None:
    try:
        return json.loads((folder / "package.json").read_text(encoding="utf-8")).get("version")
    except (OSError, ValueError):
        return None


def complete(folder: Path, version: str) -> bool:
    """Whether ``folder`` holds every wanted file of three ``version``."""
    return _version(folder) == version and all((folder / rel).is_file() for rel in wanted())


def _fetch(version: str) -> bytes:
    """The tarball of three ``version``: through npm when there is one, else from the registry."""
    npm = shutil.which("npm")
    if npm:
        with tempfile.TemporaryDirectory() as tmp:
            subprocess.run([npm, "pack", f"three@{version}", "--prefer-offline", "--silent",
                            "--pack-destination", tmp], check=True, cwd=tmp, stdout=subprocess.DEVNULL)
            return (Path(tmp) / f"three-{version}.tgz").read_bytes()
    with urllib.request.urlopen(REGISTRY.format(version=version), timeout=120) as response:
        return response.read()


def _check(data: bytes, integrity: str) -> None:
    algo, _, digest = integrity.partition("-")
    if algo != "sha512" or hashlib.sha512(data).digest() != base64.b64decode(digest):
        raise RuntimeError(f"three.js tarball does not match {integrity} in {LOCK}")


def _fill(staging: Path, version: str, integrity: str) -> None:
    """Copy the wanted files into ``staging`` from node_modules or the pinned tarball."""
    modules = ROOT / "tools" / "node_modules" / "three"
    if complete(modules, version):
        for rel in wanted():
            (staging / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(modules / rel, staging / rel)
        return
    data = _fetch(version)
    _check(data, integrity)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        for rel in wanted():
            member = tar.extractfile(f"package/{rel}")
            if member is None:
                raise RuntimeError(f"three@{version} has no {rel}")
            (staging / rel).parent.mkdir(parents=True, exist_ok=True)
            (staging / rel).write_bytes(member.read())


def ensure_three() -> Path:
    """Make ``laminate/io/three/`` hold the pinned three.js; returns the folder."""
    version, integrity = pinned()
    if complete(DEST, version):
        return DEST
    staging = Path(tempfile.mkdtemp(prefix=".three-", dir=DEST.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(staging, 0o777 & ~umask)  # mkdtemp makes 0700; the folder is package data
    try:
        _fill(staging, version, integrity)
        old = DEST.with_name(f".three-old-{os.getpid()}")
        if DEST.exists():
            DEST.rename(old)
        staging.rename(DEST)
        shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return DEST


class BuildPy(_build_py):
    """``build_py`` that first puts three.js into the package (see the module docstring)."""

    def run(self) -> None:
        ensure_three()
        # setuptools lists package data lazily; drop any list made before the files existed.
        self.__dict__.pop("data_files", None)
        super().run()


if __name__ == "__main__":
    print(ensure_three())
