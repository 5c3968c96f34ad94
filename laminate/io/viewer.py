"""A self-contained viewer page: the laminate folding from flat to a pose, in the browser.

:func:`viewer_page` returns one HTML document that opens from disk with no network:
three.js (``laminate/io/three/``: the npm package's files that the build step named in
pyproject.toml's ``[tool.setuptools.cmdclass]`` puts into every wheel and editable install)
is inlined as ``data:`` modules behind an import map, and the model is an animated GLB
(:func:`laminate.io.animation.animated_glb`: a node per body over its layers' nodes,
rotation and translation channels through the keyframes of the fold solver's path
from the start to the pose, :func:`laminate.fold.solve.fold_path`) in base64.  An
``<input type="range">`` scrubs that animation from the start (0: flat, or a mounted
design with its mounts at 0) to the pose (1).  Beside the model: per-layer
visibility toggles, the hinge (and mount) table, the collisions of the pose (their
bodies tinted red at the pose) and the cut files' overview.
"""

from __future__ import annotations

import base64
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from laminate.fold.tree import Model
from laminate.manufacture.values import Build

#: Keyframes from flat to the pose (the slider interpolates between them).
KEYFRAMES = 25
BACKGROUND = "#f0f0ee"
_THREE_FILES = {
    "three": "build/three.module.js",
    "three/core": "build/three.core.js",
    "three/addons/loaders/GLTFLoader.js": "examples/jsm/loaders/GLTFLoader.js",
    "three/addons/controls/OrbitControls.js": "examples/jsm/controls/OrbitControls.js",
    "three/addons/utils/BufferGeometryUtils.js": "examples/jsm/utils/BufferGeometryUtils.js",
    "three/addons/utils/SkeletonUtils.js": "examples/jsm/utils/SkeletonUtils.js",
}
# Relative imports inside those files, as the import map names them.
_RELATIVE = {
    "'./three.core.js'": "'three/core'",
    "'../utils/BufferGeometryUtils.js'": "'three/addons/utils/BufferGeometryUtils.js'",
    "'../utils/SkeletonUtils.js'": "'three/addons/utils/SkeletonUtils.js'",
}


class ViewerError(ValueError):
    """The viewer page cannot be made (one-line message)."""


@dataclass(frozen=True, slots=True)
class Fold:
    """Keyframes of every body from the start to a pose: ``times`` (0..1) and 4x4 motions (mm),
    with the hinge and mount angles (rad) at the pose."""

    times: tuple[float, ...]
    motions: Mapping[str, tuple[np.ndarray, ...]]
    angles: Mapping[str, float]
    mounts: Mapping[str, float] = field(default_factory=dict)


def three_dir() -> Path:
    """The three.js files shipped in this package (``laminate/io/three/``), or ``$LAMINATE_THREE``
    (a folder laid out as npm's ``three`` package) when set."""
    env = os.environ.get("LAMINATE_THREE")
    folder = Path(env) if env else Path(str(resources.files("laminate.io").joinpath("three")))
    if not (folder / "build" / "three.module.js").is_file():
        where = "LAMINATE_THREE" if env else "this installation of laminate-spm"
        raise ViewerError(f"three.js not found in {folder} ({where}): the package's build step puts it there; "
                          f"reinstall laminate-spm (pip install laminate-spm, or make demo in a clone)")
    return folder


def import_map(folder: Path | None = None) -> dict[str, dict[str, str]]:
    """An import map whose every module is a ``data:`` URL, so the page needs no files."""
    folder = three_dir() if folder is None else folder
    out = {}
    from laminate.io.reader import read_text

    for name, rel in _THREE_FILES.items():
        text = read_text(folder / rel)  # $LAMINATE_THREE may name any folder: the one reader's bounds
        for old, new in _RELATIVE.items():
            text = text.replace(old, new)
        out[name] = "data:text/javascript;base64," + base64.b64encode(text.encode()).decode()
    return {"imports": out}


def solver_fold(build: Build, drivers: Mapping[str, float], root: str | None = None, model: Model = "arc",
                frames: int = KEYFRAMES, mech=None) -> Fold:
    """Keyframes of the fold solver's path from the start to ``drivers`` (joint name -> rad),
    the drivers moving in proportion (:func:`laminate.fold.solve.fold_path`); with no drivers,
    the start pose in every frame."""
    from laminate.fold.graph import fold_mechanism
    from laminate.fold.solve import fold_path

    mech = fold_mechanism(build, root) if mech is None else mech
    times = tuple(float(t) for t in np.linspace(0.0, 1.0, frames))
    if not drivers:  # no pose: the start (flat, or the mounts at 0) throughout
        drivers = {j.name: 0.0 for j in mech.joints if j.kind == "mount"}
        if not drivers:
            flat = {b: tuple(np.eye(4) for _ in times) for b in mech.bodies}
            return Fold(times, flat, {j.name: 0.0 for j in mech.joints})
    path = fold_path(mech, drivers, model, frames=frames)
    motions = {b: tuple(np.asarray(s.poses[b]) for s in path) for b in mech.bodies}
    return Fold(times, motions, dict(path[-1].angles), dict(path[-1].mounts))


def _bounds(solids, fold: Fold) -> list[list[float]]:
    """Box (metres) holding every body over all keyframes."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for s in solids:
        x0, y0, z0, x1, y1, z1 = s.manifold.bounding_box()
        corners = np.array([[x, y, z, 1.0] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)])
        for m in fold.motions[s.body]:
            p = corners @ np.asarray(m).T
            lo, hi = np.minimum(lo, p[:, :3].min(0)), np.maximum(hi, p[:, :3].max(0))
    return [(lo * 1e-3).tolist(), (hi * 1e-3).tolist()]


def viewer_page(build: Build, fold: Fold, collisions=(), title: str | None = None,
                three: Path | None = None, seconds: float = 2.0) -> bytes:
    """The viewer page (UTF-8 HTML) of ``build`` folding along ``fold``.

    ``collisions`` are :class:`laminate.io.mesh.Collision` values of the pose; the GLB's
    animation lasts ``seconds`` (the slider maps onto it).
    """
    from laminate.io.animation import animated_glb
    from laminate.io.mesh import flat_solids
    from laminate.io.mjcf import hinge_stiffness
    from laminate.io.picture import overview_png

    d = build.design
    solids = flat_solids(build)
    frames = [{b: ms[k] for b, ms in fold.motions.items()} for k in range(len(fold.times))]
    model = animated_glb(solids, frames, [seconds * t for t in fold.times])
    hinges = []
    for i, rep in enumerate(build.hinges):
        hinges.append({
            "name": rep.name, "bodies": list(rep.bodies),
            "fold_deg": math.degrees(fold.angles.get(rep.name, 0.0)),
            "range_deg": math.degrees(rep.range_rad), "gap_mm": rep.gap,
            "stiffness_nmm_per_rad": hinge_stiffness(build, i) * 1e3,
        })
    for mount in getattr(d, "mounts", ()):
        hinges.append({"name": mount.driver, "bodies": [mount.body, "world"],
                       "fold_deg": math.degrees(fold.mounts.get(mount.driver, 0.0)),
                       "range_deg": None, "gap_mm": None, "stiffness_nmm_per_rad": None})
    data = {
        "design": d.name,
        "background": BACKGROUND,
        "layers": [{"name": lb.layer.name, "material": lb.layer.material.name, "color": lb.layer.material.color}
                   for lb in build.layers],
        "hinges": hinges,
        "collisions": [{"bodies": list(c.bodies), "volume_mm3": c.volume, "layers": [list(p) for p in c.layers]}
                       for c in collisions],
        "bounds": _bounds(solids, fold),
    }
    template = resources.files("laminate.io").joinpath("viewer.html").read_text(encoding="utf-8")
    html_title = (title or f"{d.name}: flat to pose").replace("&", "&amp;").replace("<", "&lt;")
    # JSON inside <script>: "</" would end the element early.
    page = (template.replace("__TITLE__", html_title)
            .replace("__IMPORTMAP__", json.dumps(import_map(three)))
            .replace("__DATA__", json.dumps(data).replace("</", "<\\/"))
            .replace("__GLB__", base64.b64encode(model).decode())
            .replace("__OVERVIEW__", base64.b64encode(overview_png(build)).decode()))
    return page.encode("utf-8")


def write_view(page: bytes, out: str | os.PathLike[str], manifest: dict | None = None) -> Path:
    """Write ``out/index.html`` and its ``manifest.json`` atomically (the one folder writer)."""
    from laminate.io.folder import FORMAT_VERSION, replace_folder, staging, write_file, write_manifest

    folder = Path(out)
    with staging(folder, "laminate view") as tmp:
        write_file(tmp, "index.html", page)
        write_manifest(tmp, {"kind": "laminate view", "format_version": FORMAT_VERSION, **(manifest or {})})
        replace_folder(tmp, folder, "laminate view")
    return folder / "index.html"


__all__ = ["Fold", "KEYFRAMES", "ViewerError", "import_map", "solver_fold", "three_dir", "viewer_page", "write_view"]
