"""A self-contained viewer page: the laminate folding live in the browser.

:func:`viewer_page` returns one HTML document that opens from disk with no network:
three.js (``laminate/io/three/``: the npm package's files that the build step named in
pyproject.toml's ``[tool.setuptools.cmdclass]`` puts into every wheel and editable install)
is inlined as ``data:`` modules behind an import map, and everything the page shows is one JSON
document in one ``<script type="application/json">`` element of a template with no
placeholders (``json.dumps``, finite numbers only, every ``<`` escaped, so no value,
a material named ``<!--<script>`` or a body named ``__GLB__`` among them, can end the
element or be taken for another): the model as a GLB (a node per body over its layers'
nodes) in base64, the mechanism's joints, and the fold solver's paths
(:func:`solver_fold`): from the start to the pose, and along each driver with the others
held (:func:`laminate.fold.explore.sweep`).  The page poses the bodies from joint angles
itself (the joints' axes, the arc model's rising axis, mounts), so a slider per driver
folds the mechanism live; where several drivers of a loop are off the pose at once it
closes the loops by Newton's method in the page (small mechanisms) or adds the paths'
changes (larger ones, marked approximate).  Beside the model: per-layer toggles, the
hinge (and mount) table with the angles shown, the pose's collisions and the cut files'
overview.
"""

from __future__ import annotations

import base64
import html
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
#: Samples of each driver's path on either side of the pose.
SWEEP = 24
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
class DriverPath:
    """The solved path along one driver, the others held at the pose: the driver's values
    (rad, increasing, the pose's among them) and every joint's angle at each (rad, in the
    mechanism's joint order).  Empty for a joint on no loop (the page sets it directly)."""

    name: str
    pose: float
    limit: float
    values: tuple[float, ...] = ()
    angles: tuple[tuple[float, ...], ...] = ()
    motions: tuple[Mapping[str, np.ndarray], ...] = field(default=(), repr=False)


@dataclass(frozen=True, slots=True)
class Fold:
    """Keyframes of every body from the start to a pose: ``times`` (0..1) and 4x4 motions (mm),
    with the hinge and mount angles (rad) at the pose; ``joints`` (every joint's angle per
    keyframe, rad), the ``drivers``' paths and the mechanism, for a page that folds live."""

    times: tuple[float, ...]
    motions: Mapping[str, tuple[np.ndarray, ...]]
    angles: Mapping[str, float]
    mounts: Mapping[str, float] = field(default_factory=dict)
    joints: tuple[tuple[float, ...], ...] = ()
    drivers: tuple[DriverPath, ...] = ()
    mechanism: object = field(default=None, repr=False)
    model: str = "pin"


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
                frames: int = KEYFRAMES, mech=None, mode: int | None = None, sweeps: int = SWEEP) -> Fold:
    """The fold solver's paths for a page: from the start to ``drivers`` (joint name -> rad),
    the drivers moving in proportion (:func:`laminate.fold.solve.fold_path`; with no drivers,
    the start throughout), and along each driver (those given, else
    :func:`laminate.fold.explore.default_drivers`, and every joint on no loop) over its range
    with the others held at the pose, ``sweeps`` values either side (0: none)."""
    from laminate.fold.explore import default_drivers, sweep
    from laminate.fold.graph import fold_mechanism
    from laminate.fold.solve import fold_path

    mech = fold_mechanism(build, root) if mech is None else mech
    times = tuple(float(t) for t in np.linspace(0.0, 1.0, frames))
    pose = dict(drivers)
    if not pose:  # no pose: the start (flat, or the mounts at 0) throughout
        pose = {j.name: 0.0 for j in mech.joints if j.kind == "mount"}
    if pose:
        path = fold_path(mech, pose, model, frames=frames, mode=mode)
        motions = {b: tuple(np.asarray(s.poses[b]) for s in path) for b in mech.bodies}
        joints = tuple(tuple(_angle(s, j.name) for j in mech.joints) for s in path)
        angles, mounts = dict(path[-1].angles), dict(path[-1].mounts)
    else:
        motions = {b: tuple(np.eye(4) for _ in times) for b in mech.bodies}
        joints = tuple(tuple(0.0 for _ in mech.joints) for _ in times)
        angles, mounts = {j.name: 0.0 for j in mech.joints}, {}
    names = list(dict.fromkeys([*(pose if mech.loops and drivers else default_drivers(mech)),
                                *(mech.joints[k].name for k in sorted(mech.bridges))]))
    at = {j.name: a for j, a in zip(mech.joints, joints[-1])}
    start = {j.name: a for j, a in zip(mech.joints, joints[0])}
    paths = []
    for name in names:
        j = mech.joints[mech.index(name)]
        limit = float(j.range_rad) if math.isfinite(j.range_rad) else math.pi
        here = at.get(name, 0.0)
        if mech.index(name) in mech.bridges or not mech.loops or not sweeps:
            paths.append(DriverPath(name, here, limit))
            continue
        loop_names = [k for k in names if mech.index(k) not in mech.bridges]
        # With the other drivers where they start, the path along this one runs through the
        # start (singular for a flat vertex): left from there both ways, each on the branch a
        # fold from flat that way takes, never continued through the branch point.
        through_start = all(abs(at[k] - start[k]) < 1e-12 for k in loop_names if k != name)
        base, held = (start[name], {k: start[k] for k in loop_names}) if through_start else (here, {k: at[k] for k in loop_names})
        up = sweep(mech, held, name, list(np.linspace(base, limit, sweeps + 1)[1:]), model, mode)
        down = sweep(mech, held, name, list(np.linspace(base, -limit, sweeps + 1)[1:]), model, mode)
        states = [*reversed(down), None, *up]
        values = [*(s.angles.get(name, s.mounts.get(name)) for s in reversed(down)), base,
                  *(s.angles.get(name, s.mounts.get(name)) for s in up)]
        row_base = joints[0] if through_start else joints[-1]
        rows = [tuple(_angle(s, jj.name) for jj in mech.joints) if s is not None else row_base for s in states]
        k_base = 0 if through_start else -1
        moved = [s.poses if s is not None else {b: motions[b][k_base] for b in mech.bodies} for s in states]
        paths.append(DriverPath(name, here, limit, tuple(float(v) for v in values), tuple(rows), tuple(moved)))
    return Fold(times, motions, angles, mounts, joints, tuple(paths), mech, model)


def _angle(state, name: str) -> float:
    return float(state.angles.get(name, state.mounts.get(name, 0.0)))


def _bounds(solids, fold: Fold) -> list[list[float]]:
    """Box (metres) holding every body over the keyframes and the drivers' paths."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    poses: list[Mapping[str, np.ndarray]] = [{b: ms[k] for b, ms in fold.motions.items()} for k in range(len(fold.times))]
    for d in fold.drivers:
        poses.extend(d.motions[:: max(1, len(d.motions) // 8)])
    for s in solids:
        x0, y0, z0, x1, y1, z1 = s.manifold.bounding_box()
        corners = np.array([[x, y, z, 1.0] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)])
        for pose in poses:
            p = corners @ np.asarray(pose[s.body]).T
            lo, hi = np.minimum(lo, p[:, :3].min(0)), np.maximum(hi, p[:, :3].max(0))
    return [(lo * 1e-3).tolist(), (hi * 1e-3).tolist()]


def finite(value):
    """``value`` with every number that is not finite (NaN, infinities) as ``None``, so
    that the page's JSON is JSON (``json.dumps`` would write ``NaN``, which no browser
    parses): a material without figures gives no stiffness, and the table shows a dash."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (np.floating, np.integer)):
        return finite(value.item())
    if isinstance(value, Mapping):
        return {str(k): finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    return value


def script_json(value) -> str:
    """``value`` as JSON for a ``<script>`` element: finite numbers only and every ``<``,
    ``>`` and ``&`` escaped (``\\u003c`` ...), so no string in it can end the element
    (``</script>``), open a comment (``<!--``) or be read as markup."""
    text = json.dumps(finite(value), allow_nan=False, ensure_ascii=False, separators=(",", ":"))
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026").replace(
        "\u2028", "\\u2028").replace("\u2029", "\\u2029")


def _kinematics(fold: Fold) -> dict:
    """The mechanism as the page poses it: bodies, joints (axes in their parent's frame, mm),
    the tree order, and each loop's closure points."""
    mech = fold.mechanism
    index = {b: i for i, b in enumerate(mech.bodies)}
    joints = []
    for j in mech.joints:
        gap = j.axis.gap if (fold.model == "arc" and j.kind == "hinge") else 0.0
        joints.append({"name": j.name, "kind": j.kind, "parent": -1 if j.parent is None else index[j.parent],
                       "child": index[j.child], "origin": list(j.axis.origin), "direction": list(j.axis.direction),
                       "gap": gap, "zero": np.asarray(j.zero, dtype=float).reshape(-1).tolist(),
                       "range": j.range_rad if math.isfinite(j.range_rad) else math.pi})
    return {
        "model": fold.model, "bodies": list(mech.bodies), "joints": joints, "tree": list(mech.tree),
        "loops": [{"joint": int(k), "anchors": np.asarray(mech._anchors[i][:, :3]).tolist()}
                  for i, k in enumerate(mech.loops)],
        "movable": [k for k in range(len(mech.joints)) if k not in mech.bridges],
    }


def viewer_page(build: Build, fold: Fold, collisions=(), title: str | None = None,
                three: Path | None = None, seconds: float = 2.0) -> bytes:
    """The viewer page (UTF-8 HTML) of ``build`` folding as ``fold`` (:func:`solver_fold`) says.

    ``collisions`` are :class:`laminate.io.mesh.Collision` values of the pose.  ``seconds``
    is kept for callers of the animated page (the page now poses the bodies itself).
    """
    from laminate.io.animation import body_glb
    from laminate.io.mesh import flat_solids
    from laminate.io.mjcf import hinge_stiffness
    from laminate.io.picture import overview_png

    if fold.mechanism is None:  # a Fold made without the mechanism (the keyframes only)
        from laminate.fold.graph import fold_mechanism

        fold = Fold(fold.times, fold.motions, fold.angles, fold.mounts, fold.joints, fold.drivers,
                    fold_mechanism(build), fold.model)
    d = build.design
    solids = flat_solids(build)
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
    mech = fold.mechanism
    joints = fold.joints or tuple(tuple(0.0 for _ in mech.joints) for _ in fold.times)
    drivers = []
    for p in fold.drivers:
        k = mech.index(p.name)
        drivers.append({"name": p.name, "joint": k, "limit_deg": math.degrees(p.limit), "pose_deg": math.degrees(p.pose),
                        "on_loop": bool(mech.loops) and k not in mech.bridges,
                        "values_deg": [math.degrees(v) for v in p.values], "angles": [list(a) for a in p.angles]})
    data = {
        "title": title or f"{d.name}: flat to pose",
        "design": d.name,
        "background": BACKGROUND,
        "layers": [{"name": lb.layer.name, "material": lb.layer.material.name, "color": lb.layer.material.color}
                   for lb in build.layers],
        "hinges": hinges,
        "collisions": [{"bodies": list(c.bodies), "volume_mm3": c.volume, "layers": [list(p) for p in c.layers]}
                       for c in collisions],
        "bounds": _bounds(solids, fold),
        "kinematics": _kinematics(fold),
        "pose_path": [list(a) for a in joints],
        "drivers": drivers,
        "glb": base64.b64encode(body_glb(solids)).decode(),
        "overview": base64.b64encode(overview_png(build)).decode(),
    }
    template = resources.files("laminate.io").joinpath("viewer.html").read_text(encoding="utf-8")
    # The template has no placeholders: its head gets the title, the import map and the data,
    # each escaped for where it goes, in one insertion (nothing inserted is read again).
    head = (f"<title>{html.escape(data['title'])}</title>\n"
            f'<script type="importmap">{script_json(import_map(three))}</script>\n'
            f'<script type="application/json" id="data">{script_json(data)}</script>\n')
    end = template.index("</head>")
    return (template[:end] + head + template[end:]).encode("utf-8")


def write_view(page: bytes, out: str | os.PathLike[str], manifest: dict | None = None) -> Path:
    """Write ``out/index.html`` and its ``manifest.json`` atomically (the one folder writer)."""
    from laminate.io.folder import FORMAT_VERSION, replace_folder, staging, write_file, write_manifest

    folder = Path(out)
    with staging(folder, "laminate view") as tmp:
        write_file(tmp, "index.html", page)
        write_manifest(tmp, {"kind": "laminate view", "format_version": FORMAT_VERSION, **(manifest or {})})
        replace_folder(tmp, folder, "laminate view")
    return folder / "index.html"


__all__ = ["DriverPath", "Fold", "KEYFRAMES", "SWEEP", "ViewerError", "finite", "import_map", "script_json", "solver_fold",
           "three_dir", "viewer_page", "write_view"]
