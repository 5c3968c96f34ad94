"""A self-contained viewer page: the laminate folding from flat to a pose, in the browser.

:func:`viewer_page` returns one HTML document that opens from disk with no network:
three.js (``tools/node_modules/three``, installed from npm by the Makefile) is
inlined as ``data:`` modules behind an import map, the model is the preview's GLB
(one node per body and layer, metres) in base64, and the fold is a list of per-body
keyframes (4x4, column-major, metres) that an ``<input type="range">`` scrubs from
flat (0) to the pose (1), interpolating each body's rotation (slerp) and
translation.  If the GLB carries a glTF animation, the slider drives that instead.
Beside the model: per-layer visibility toggles, the hinge table, the collisions of
the pose (their bodies tinted red at the pose) and the cut files' overview.
"""

from __future__ import annotations

import base64
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from laminate.fold import Model, check_angles, fold_transforms, fold_tree
from laminate.manufacture import Build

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
    """Keyframes of every body from flat to a pose: ``times`` (0..1) and 4x4 motions (mm)."""

    times: tuple[float, ...]
    motions: Mapping[str, tuple[np.ndarray, ...]]
    angles: Mapping[str, float]  # hinge name -> radians at the pose


def three_dir() -> Path:
    """The three.js npm package: ``$LAMINATE_THREE`` or ``tools/node_modules/three`` of this checkout."""
    env = os.environ.get("LAMINATE_THREE")
    folder = Path(env) if env else Path(__file__).resolve().parents[2] / "tools" / "node_modules" / "three"
    if not (folder / "build" / "three.module.js").is_file():
        raise ViewerError(f"three.js not found in {folder}: run `make tools/node_modules/.package-lock.json` "
                          f"(needs npm) or set LAMINATE_THREE to an npm 'three' package folder")
    return folder


def import_map(folder: Path | None = None) -> dict[str, dict[str, str]]:
    """An import map whose every module is a ``data:`` URL, so the page needs no files."""
    folder = three_dir() if folder is None else folder
    out = {}
    for name, rel in _THREE_FILES.items():
        text = (folder / rel).read_text(encoding="utf-8")
        for old, new in _RELATIVE.items():
            text = text.replace(old, new)
        out[name] = "data:text/javascript;base64," + base64.b64encode(text.encode()).decode()
    return {"imports": out}


def tree_fold(build: Build, angles: Mapping[str, float], root: str | None = None, model: Model = "arc",
              frames: int = KEYFRAMES) -> Fold:
    """Keyframes of a tree of hinges folding with every angle in proportion, flat to ``angles``."""
    tree = fold_tree(build, root)
    check_angles(tree, angles, build.tol)
    times = tuple(float(t) for t in np.linspace(0.0, 1.0, frames))
    per = [fold_transforms(tree, {k: t * v for k, v in angles.items()}, model) for t in times]
    motions = {b.name: tuple(p[b.name] for p in per) for b in build.design.bodies}
    return Fold(times, motions, {ax.name: float(angles.get(ax.name, 0.0)) for ax in tree.axes})


def _column_major_m(t: np.ndarray) -> list[float]:
    m = np.array(t, dtype=float)
    m[:3, 3] *= 1e-3
    return [round(float(v), 9) for v in m.T.ravel()]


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
                glb: bytes | None = None, three: Path | None = None) -> bytes:
    """The viewer page (UTF-8 HTML) of ``build`` folding along ``fold``.

    ``collisions`` are :class:`laminate.io.mesh.Collision` values of the pose; ``glb``
    replaces the flat model (e.g. one with a glTF animation).
    """
    from laminate.io.mesh import flat_solids, to_glb
    from laminate.io.mjcf import hinge_stiffness
    from laminate.io.picture import overview_png

    d = build.design
    solids = flat_solids(build)
    model = to_glb(solids) if glb is None else glb
    hinges = []
    for i, rep in enumerate(build.hinges):
        hinges.append({
            "name": rep.name, "bodies": list(rep.bodies),
            "fold_deg": math.degrees(fold.angles.get(rep.name, 0.0)),
            "range_deg": math.degrees(rep.range_rad), "gap_mm": rep.gap,
            "stiffness_nmm_per_rad": hinge_stiffness(build, i) * 1e3,
        })
    data = {
        "design": d.name,
        "background": BACKGROUND,
        "layers": [{"name": lb.layer.name, "material": lb.layer.material.name, "color": lb.layer.material.color}
                   for lb in build.layers],
        "hinges": hinges,
        "collisions": [{"bodies": list(c.bodies), "volume_mm3": c.volume, "layers": [list(p) for p in c.layers]}
                       for c in collisions],
        "keyframes": {"times": list(fold.times),
                      "bodies": {b: [_column_major_m(m) for m in ms] for b, ms in fold.motions.items()}},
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


def write_view(page: bytes, out: str | os.PathLike[str]) -> Path:
    """Write ``out/index.html`` atomically (a temporary folder moved into place)."""
    import shutil
    import tempfile

    from laminate.io import replace_folder

    folder = Path(out)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.tmp-", dir=folder.parent))
    try:
        (tmp / "index.html").write_bytes(page)
        os.chmod(tmp, 0o777 & ~_umask())
        replace_folder(tmp, folder, marker="index.html", what="an earlier viewer page")
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder / "index.html"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


__all__ = ["Fold", "KEYFRAMES", "ViewerError", "import_map", "three_dir", "tree_fold", "viewer_page", "write_view"]
