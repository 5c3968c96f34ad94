"""MuJoCo models (MJCF) of laminate mechanisms: bodies, hinge joints, loop closures, mounts.

:func:`mjcf_model` turns a build (and, for a mechanism held by a chassis, a
consistent reference pose and its mounts) into an MJCF document and the STL meshes
it refers to; :func:`write_mjcf` writes them, every file to a temporary name
first and then moved into place.

The model
---------
* One MuJoCo body per design body, named as it.  A body's frame *is* its flat
  pattern's frame (metres): geometry, sites, inertia and joint axes are given in
  flat-pattern coordinates.  Bodies are nested along a spanning tree of the
  hinges, grown from the mounted bodies (or, with no mounts, from the root body,
  which is fixed to the world).
* One ``hinge`` joint per spanning-tree hinge, named by the hinge, through the
  hinge line at the flexible layers' mid-plane (the ``pin`` hinge model of
  :mod:`laminate.fold.tree`), oriented so that ``qpos`` is the fold angle with the
  preview's sign (positive closes the top faces).  ``qpos = 0`` is flat.
  Joint ``ref`` holds the angle at the reference pose, so ``qpos0`` is that pose.
* Every other hinge closes a loop: two ``connect`` equalities between sites at the
  ends of its line in both bodies (their relative motion is then a turn about it).
* Mounts are ``hinge`` joints from the world about their world axis, named by their
  driver; a second mount of one body is two ``connect`` equalities to the world.
* Joint stiffness: the bending stiffness ``EI / L`` of the hinge's flexure
  (:func:`laminate.hinges.evaluate`), the spring at rest flat (``springref = 0``);
  damping: ``eta sqrt(k I)`` with loss factor ``eta`` (the hysteretic damping of the
  polymer flexure, as an equivalent viscous damper at the hinge's own natural
  frequency with the child's inertia ``I`` about the hinge line); range: the
  hinge's ``range_rad`` each way.
* Mass, centre of mass and inertia of each body from its solids (one per layer)
  and the materials' densities; meshes (one STL per body, mm, scaled to metres)
  are visual only (``contype = conaffinity = 0``): the preview checks collisions.

Units in the document: metres, kilograms, seconds, radians (``angle="radian"``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from xml.etree import ElementTree as ET

import numpy as np

from laminate.errors import DesignError
from laminate.fold.tree import HingeAxis, TreeEdge, _axis, spanning_tree
from laminate.hinges import evaluate
from laminate.layup import flexible_mid_plane
from laminate.io.inertia import MM, about_line, body_meshes  # MJCF lengths are metres; the laminate works in mm
from laminate.manufacture.values import Build

#: Loss factor of the flexures' polymer (tan delta of PET/Kapton-like films at low frequency).
LOSS_FACTOR = 0.05
#: Gap between a reference pose's hinge line in its two bodies that is still "on the line", mm.
POSE_TOLERANCE = 1e-6


@dataclass(frozen=True, slots=True)
class WorldJoint:
    """A body held on a fixed world axis (a servo shaft, a bearing): a hinge joint to the world.

    ``point`` and ``direction`` (mm, world) give the axis; ``angle`` is the joint's angle
    at the reference pose (rad); ``name`` names the joint (a mount's driver).
    """

    body: str
    name: str
    point: tuple[float, float, float]
    direction: tuple[float, float, float]
    angle: float = 0.0


@dataclass(frozen=True, slots=True)
class PositionServo:
    """A position actuator on a world joint: ``kp`` N m/rad, ``kv`` N m s/rad, ``torque`` N m.

    ``armature`` (kg m^2) is the reflected rotor inertia added to the joint; ``ctrl_range``
    (rad) the commanded angles allowed; ``comment`` goes into the document beside it.
    ``ki`` (N m / (rad s)) adds integral action: the actuator is then a ``<pid>`` whose
    integral is clamped so that it alone cannot exceed ``torque``.
    """

    joint: str
    kp: float
    kv: float
    torque: float
    armature: float = 0.0
    ctrl_range: float = math.pi
    comment: str = ""
    ki: float = 0.0


@dataclass(frozen=True, slots=True)
class MjcfModel:
    """An MJCF document and its mesh files.

    ``xml`` refers to each mesh by a file name in ``meshes`` (relative to the XML's
    folder); ``joints`` lists the hinge joints (tree hinges, then world joints);
    ``closures`` the hinges closed by equalities.
    """

    name: str
    xml: bytes
    meshes: Mapping[str, bytes] = field(repr=False)
    joints: tuple[str, ...]
    closures: tuple[str, ...]


def _spanning_tree(build: Build, sources: Sequence[str]) -> tuple[dict[str, str | None], list[TreeEdge], list[int]]:
    """``parent`` of every body (None: a source), tree edges in parent-first order, closing hinges."""
    parent, edges, closing = spanning_tree(build, sources)
    missing = [b.name for b in build.design.bodies if b.name not in parent]
    if missing:
        raise DesignError(f"bodies {', '.join(missing)} are joined to no mounted or root body by hinges")
    return parent, edges, closing


def _inv(t: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = t[:3, :3].T
    out[:3, 3] = -t[:3, :3].T @ t[:3, 3]
    return out


def _quat(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    m = np.asarray(r, dtype=float)
    tr = np.trace(m)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0] * 4
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q = np.asarray(q)
    return q / np.linalg.norm(q) * (1.0 if q[0] >= 0 else -1.0)


def _comment(text: str) -> ET.Element:
    """An XML comment; ``--`` may not appear in one, so option names lose a dash."""
    return ET.Comment(" " + text.replace("--", "-").rstrip("-") + " ")


def _fmt(values: Sequence[float] | np.ndarray) -> str:
    return " ".join(f"{float(v):.12g}" for v in np.ravel(values))


def hinge_angle(axis: HingeAxis, relative: np.ndarray, tol: float = POSE_TOLERANCE) -> float:
    """The fold angle (rad) of ``axis`` for a relative motion child -> parent frame (4x4, mm).

    Raises
    ------
    DesignError
        When the motion does not keep the hinge line in place (the pose is not a fold
        of this hinge about its pin line), naming the hinge and the gap in mm.
    """
    o = np.asarray(axis.origin)
    ends = np.array([o, o + axis.length * np.asarray(axis.direction)])
    moved = ends @ relative[:3, :3].T + relative[:3, 3]
    gap = float(np.max(np.linalg.norm(moved - ends, axis=1)))
    if gap > tol * max(1.0, axis.length):
        raise DesignError(f"hinge {axis.name}: the reference pose moves its line by {gap:.6f} mm "
                          f"(its two bodies must turn about it)")
    rn = relative[:3, :3] @ np.asarray(axis.normal)
    return math.atan2(float(rn[2]), float(rn @ np.asarray(axis.normal)))


def hinge_angles(build: Build, poses: Mapping[str, np.ndarray]) -> dict[str, float]:
    """The fold angle (rad, the preview's sign) of every hinge of ``build`` in a pose.

    ``poses`` maps every body to its 4x4 motion (flat pattern -> world, mm); the angle of
    a hinge is the same whichever of its bodies is taken as the parent.

    Raises
    ------
    DesignError
        When a pose does not turn a hinge's two bodies about its line.
    """
    mid = flexible_mid_plane(build.design.layup)
    out = {}
    for i, rep in enumerate(build.hinges):
        a, b = rep.bodies
        rel = _inv(np.asarray(poses[a], float)) @ np.asarray(poses[b], float)
        out[rep.name] = hinge_angle(_axis(build, i, a, b, mid), rel)
    return out


def hinge_stiffness(build: Build, index: int) -> float:
    """Bending stiffness of hinge ``index`` of ``build`` about its line, N m/rad."""
    rep = build.hinges[index]
    spec = build.design.hinges[index]
    length = float(rep.line.length)
    if rep.kind == "castellated":
        fig = evaluate(build.design.layup, gap=rep.gap, width=length, kind="castellated",
                       flex_length=spec.flex_length)
    else:
        fig = evaluate(build.design.layup, gap=rep.gap, width=length)
    return float(fig.bending_stiffness) * MM  # N mm/rad -> N m/rad


def mjcf_model(
    build: Build,
    *,
    poses: Mapping[str, np.ndarray] | None = None,
    world_joints: Sequence[WorldJoint] = (),
    servos: Sequence[PositionServo] = (),
    root: str | None = None,
    name: str | None = None,
    mesh_prefix: str | None = None,
    loss_factor: float = LOSS_FACTOR,
    comments: Sequence[str] = (),
    timestep: float = 0.001,
    sites: Mapping[str, tuple[str, np.ndarray]] = MappingProxyType({}),
    keyframes: Mapping[str, Mapping[str, float]] = MappingProxyType({}),
) -> MjcfModel:
    """The MJCF model of ``build`` (see the module docs).

    Parameters
    ----------
    build:
        The built design.
    poses:
        The reference pose: every body's 4x4 motion (flat-pattern frame -> world, mm), a
        closed configuration of the mechanism (``qpos0``).  Default: the flat pattern
        (every body at the identity).
    world_joints:
        Bodies held on world axes; with none, ``root`` (default: the first body) is fixed
        to the world.
    servos:
        Position actuators on world joints.
    name:
        The model's name (default: the design's).
    mesh_prefix:
        Mesh files are ``<prefix>.<body>.stl`` (default: the model's name).
    sites:
        Extra sites: name -> (body, 4x4 frame in the body's flat-pattern frame, mm).
    keyframes:
        Named ``<keyframe>`` poses: joint name -> qpos (rad); joints not named keep their ``ref``,
        closing hinges (no joint) are passed over.

    Raises
    ------
    DesignError
        For unknown bodies or joints, a reference pose that does not keep every hinge
        line (or mount axis) in place, a body without material, or a material
        without a density (named, with the key to add).
    """
    from laminate.io.mesh import flat_solids
    from laminate.materials import require

    d = build.design
    require(d.layup, ("density",), "an MJCF model's masses")  # the design's own materials, before any meshing
    names = [b.name for b in d.bodies]
    model_name = name or d.name
    prefix = mesh_prefix or model_name
    poses = {n: np.eye(4) for n in names} if poses is None else {k: np.asarray(v, float) for k, v in poses.items()}
    for n in names:
        if n not in poses:
            raise DesignError(f"the reference pose has no motion for body '{n}'")
    for wj in world_joints:
        if wj.body not in names:
            raise DesignError(f"mount {wj.name}: no body named '{wj.body}' (bodies: {', '.join(names)})")
    joint_names = {wj.name for wj in world_joints}
    for sv in servos:
        if sv.joint not in joint_names:
            raise DesignError(f"servo on '{sv.joint}': no mount joint of that name "
                              f"(mounts: {', '.join(sorted(joint_names)) or 'none'})")
    held: dict[str, WorldJoint] = {}
    extra_mounts: list[WorldJoint] = []
    for wj in world_joints:  # a body's first mount is its joint; more mounts close loops through the world
        if wj.body in held:
            extra_mounts.append(wj)
        else:
            held[wj.body] = wj
    for site, (body, _frame) in sites.items():
        if body not in names:
            raise DesignError(f"site {site}: no body named '{body}' (bodies: {', '.join(names)})")
    root = root or names[0]
    if root not in names:
        raise DesignError(f"root body '{root}' is not in the design (bodies: {', '.join(names)})")
    sources = list(held) if held else [root]
    parent, edges, closing = _spanning_tree(build, sources)

    inertia, stl = body_meshes(flat_solids(build), names)
    meshes = {f"{prefix}.{n}.stl": stl[n] for n in names}

    mj = ET.Element("mujoco", model=model_name)
    for c in comments:
        mj.append(_comment(c))
    ET.SubElement(mj, "compiler", angle="radian", inertiafromgeom="false", autolimits="true")
    ET.SubElement(mj, "option", timestep=f"{timestep:g}", integrator="implicitfast")
    asset = ET.SubElement(mj, "asset")
    for n in names:
        ET.SubElement(asset, "mesh", name=n, file=f"{prefix}.{n}.stl", scale=_fmt([MM] * 3))
    world = ET.SubElement(mj, "worldbody")
    elems: dict[str, ET.Element] = {}
    tree_joints: list[str] = []
    edge_of = {e.child: e for e in edges}

    def add_body(n: str) -> None:
        p = parent[n]
        rel = poses[n] if p is None else _inv(poses[p]) @ poses[n]
        host = world if p is None else elems[p]
        el = ET.SubElement(host, "body", name=n, pos=_fmt(rel[:3, 3] * MM), quat=_fmt(_quat(rel[:3, :3])))
        elems[n] = el
        if p is None and n in held:
            wj = held[n]
            inv = _inv(poses[n])
            u = np.asarray(wj.direction, float)
            u = u / np.linalg.norm(u)
            point = inv[:3, :3] @ np.asarray(wj.point, float) + inv[:3, 3]
            ET.SubElement(el, "joint", name=wj.name, type="hinge", pos=_fmt(point * MM),
                          axis=_fmt(poses[n][:3, :3].T @ u), ref=f"{wj.angle:.12g}")
        elif p is not None and not edge_of[n].weld:  # (a welded body has no joint: it moves with its parent)
            e = edge_of[n]
            ax = e.axis
            assert ax is not None
            phi = hinge_angle(ax, rel)
            k = hinge_stiffness(build, e.index)
            o = np.asarray(ax.origin) * MM
            moment = about_line(inertia[n], o, np.asarray(ax.direction))
            r = ax.range_rad
            ET.SubElement(el, "joint", name=ax.name, type="hinge", pos=_fmt(o), axis=_fmt(ax.direction),
                          ref=f"{phi:.12g}", range=_fmt([-r, r]), stiffness=f"{k:.6g}", springref="0",
                          damping=f"{loss_factor * math.sqrt(k * moment):.6g}")
            tree_joints.append(ax.name)
        i = inertia[n]
        ev, vec = np.linalg.eigh(i.tensor)
        if np.linalg.det(vec) < 0:
            vec[:, 0] = -vec[:, 0]
        ET.SubElement(el, "inertial", pos=_fmt(i.com), mass=f"{i.mass:.12g}", quat=_fmt(_quat(vec)),
                      diaginertia=_fmt(np.maximum(ev, 1e-15)))
        ET.SubElement(el, "geom", name=n, type="mesh", mesh=n, contype="0", conaffinity="0", group="1")
        for site, (body, frame) in sites.items():
            if body == n:
                f = np.asarray(frame, dtype=float)
                ET.SubElement(el, "site", name=site, pos=_fmt(f[:3, 3] * MM), quat=_fmt(_quat(f[:3, :3])),
                              size="0.002")

    visit = list(sources)
    k = 0
    while k < len(visit):
        n = visit[k]
        k += 1
        add_body(n)
        visit.extend(e.child for e in edges if e.parent == n)

    # Loops: sites at both ends of each closing hinge line, on both bodies (flat coords are shared).
    equality = ET.Element("equality")
    mid = flexible_mid_plane(d.layup)
    closures = []
    for i in closing:
        rep = build.hinges[i]
        a, b = rep.bodies
        ax = _axis(build, i, a, b, mid)
        hinge_angle(ax, _inv(poses[a]) @ poses[b])  # raises unless the pose turns the pair about the line
        o, u = np.asarray(ax.origin), np.asarray(ax.direction)
        for end, pt in (("0", o), ("1", o + ax.length * u)):
            for body in (a, b):
                ET.SubElement(elems[body], "site", name=f"{rep.name}/{body}/{end}", pos=_fmt(pt * MM),
                              size="0.0005")
            ET.SubElement(equality, "connect", name=f"{rep.name}/{end}", site1=f"{rep.name}/{a}/{end}",
                          site2=f"{rep.name}/{b}/{end}", solref="0.002 1", solimp="0.9999 0.9999 0.001")
        closures.append(rep.name)
    for wj in extra_mounts:
        inv = _inv(poses[wj.body])
        u = np.asarray(wj.direction, float)
        u = u / np.linalg.norm(u)
        for end, pt in (("0", np.asarray(wj.point, float)), ("1", np.asarray(wj.point, float) + 10.0 * u)):
            local = inv[:3, :3] @ pt + inv[:3, 3]
            ET.SubElement(elems[wj.body], "site", name=f"{wj.name}/{end}", pos=_fmt(local * MM), size="0.0005")
            ET.SubElement(world, "site", name=f"{wj.name}/world/{end}", pos=_fmt(pt * MM), size="0.0005")
            ET.SubElement(equality, "connect", name=f"{wj.name}/{end}", site1=f"{wj.name}/{end}",
                          site2=f"{wj.name}/world/{end}", solref="0.002 1", solimp="0.9999 0.9999 0.001")
        closures.append(wj.name)
    if len(equality):
        mj.append(equality)
    if servos:
        act = ET.SubElement(mj, "actuator")
        for sv in servos:
            if sv.comment:
                act.append(_comment(sv.comment))
            common = dict(name=sv.joint, joint=sv.joint, kp=f"{sv.kp:g}", kv=f"{sv.kv:g}",
                          forcerange=_fmt([-sv.torque, sv.torque]), ctrlrange=_fmt([-sv.ctrl_range, sv.ctrl_range]))
            if sv.ki > 0.0:
                ET.SubElement(act, "pid", **common, ki=f"{sv.ki:g}", imax=f"{sv.torque / sv.ki:g}")
            else:
                ET.SubElement(act, "position", **common)
        for sv in servos:  # the rotor inertia seen through the gearbox
            for j in world.iter("joint"):
                if j.get("name") == sv.joint and sv.armature > 0:
                    j.set("armature", f"{sv.armature:g}")
    if keyframes:
        order = [j for j in world.iter("joint")]  # qpos follows the joints in document order
        known = {j.get("name") for j in order}
        hinges = {h.name for h in build.hinges}  # a closing hinge has no joint: its angle follows
        frames = ET.SubElement(mj, "keyframe")
        for key, qpos in keyframes.items():
            unknown = sorted(set(qpos) - known - hinges)
            if unknown:
                raise DesignError(f"keyframe {key}: no joint named '{unknown[0]}' (joints: {', '.join(sorted(known))})")
            values = [float(qpos.get(j.get("name"), float(j.get("ref", "0")))) for j in order]
            ET.SubElement(frames, "key", name=key, qpos=_fmt(values))
    ET.indent(mj)
    xml = ET.tostring(mj, encoding="utf-8", xml_declaration=True) + b"\n"
    mounts = [held[s].name for s in sources if s in held]
    return MjcfModel(model_name, xml, meshes, tuple(tree_joints) + tuple(mounts), tuple(closures))


#: What an MJCF or URDF file either tool exported holds in its first kilobytes (its mark):
#: the first comment of :func:`design_model`, of ``spm export-mjcf`` and of a URDF export.
MARKS = ("exported by `laminate export` (format mjcf)", "exported by `spm export-mjcf`",
         "exported by `laminate export` (format urdf)")


def is_export(path: Path, marks: Sequence[str] = MARKS) -> bool:
    """Whether ``path`` is a model file or a mesh this toolkit exported: an STL with the
    header :func:`laminate.io.inertia.binary_stl` writes, or an XML file holding one of ``marks``."""
    from laminate.io.inertia import STL_HEADER
    from laminate.io.reader import read_head

    try:
        head = read_head(path, 4096)
    except OSError:
        return False
    if path.suffix.lower() == ".stl":
        return head.startswith(STL_HEADER)
    text = head.decode("utf-8", "replace")
    return any(m in text for m in marks)


def mesh_files(out: Path, bodies: Sequence[str]) -> list[Path]:
    """The mesh files an export to ``out`` writes beside it (``<out stem>.<body>.stl``), known
    from the design alone: a command checks them before the build, not only after it."""
    return [out.parent / f"{out.stem}.{b}.stl" for b in bodies]


def write_mjcf(model: MjcfModel, path: str | os.PathLike[str], *, marks: Sequence[str] = MARKS,
               force: bool = False, by: str = "laminate export") -> Path:
    """Write ``model`` to ``path`` and its meshes beside it, whole or not at all.

    Every file goes to a temporary in the destination folder first; only when all are
    written are they moved into place (meshes first, the XML last).  An existing file
    is replaced only when it is an export of ours (:func:`is_export`: the XML's mark,
    the STL's header), or ``force`` (see :mod:`laminate.io.folder`).
    """
    from laminate.io.folder import write_files

    out = Path(path)
    folder = out.parent
    files = {**{folder / k: v for k, v in model.meshes.items()}, out: model.xml}
    write_files(files, lambda p: is_export(p, marks), force=force, by=by)
    return out


def mounted_reference(build: Build) -> tuple[dict[str, np.ndarray] | None, list[WorldJoint]]:
    """The reference pose and world joints of a design's ``[[mounts]]``: every mount at angle 0,
    the loops through them closed by the fold solver (pin hinges); ``(None, [])`` without mounts."""
    mounts = tuple(getattr(build.design, "mounts", ()))
    if not mounts:
        return None, []
    from laminate.fold.solve import solve_fold

    state = solve_fold(build, {m.driver: 0.0 for m in mounts}, model="pin")
    joints = [WorldJoint(m.body, m.driver, tuple(map(float, m.point)), tuple(map(float, m.direction)), 0.0)
              for m in mounts]
    return {k: np.asarray(v, dtype=float) for k, v in state.poses.items()}, joints


def design_model(build: Build, root: str | None = None, mesh_prefix: str | None = None,
                 pose: Mapping[str, float] | None = None) -> MjcfModel:
    """The MJCF model of a design as drawn: with no mounts, the flat pattern is the reference
    pose and ``root`` (default: the first body) is fixed to the world; with mounts, each is a
    world joint named by its driver and the reference pose has every mount at angle 0 (see
    :func:`mounted_reference`).  Loops of hinges are closed by equalities.

    ``pose`` (driver name -> rad, as ``--fold``) adds a keyframe ``pose``: the fold solver's
    pin-hinge solution for those drivers, every joint's angle.
    """
    poses, joints = mounted_reference(build)
    comments = [f"Design '{build.design.name}' exported by `laminate export` (format mjcf).",
                "Body frames are flat-pattern frames (metres); hinge joints turn about the hinge lines in the "
                "flexible mid-plane, positive closing the top faces; qpos = 0 is the flat pattern "
                + ("(placed on the mount axes, mounts at angle 0)." if joints else "(root fixed to the world).")]
    keyframes = {}
    if pose:
        from laminate.fold.solve import solve_fold

        state = solve_fold(build, pose, model="pin", root=root)
        keyframes["pose"] = {**state.angles, **state.mounts}
        comments.append("Keyframe 'pose': " + ", ".join(f"{k} = {math.degrees(v):g} deg" for k, v in pose.items())
                        + " (the fold solver's pin-hinge pose).")
    return mjcf_model(build, poses=poses, world_joints=joints, root=root, mesh_prefix=mesh_prefix,
                      comments=comments, keyframes=keyframes)


__all__ = ["LOSS_FACTOR", "MARKS", "MjcfModel", "is_export", "mesh_files", "PositionServo", "WorldJoint", "design_model", "hinge_angle", "hinge_angles", "hinge_stiffness",
           "mjcf_model", "mounted_reference", "write_mjcf"]
