"""URDF models of tree mechanisms, for ROS tools.

URDF holds trees only: a design whose hinges close a loop is refused (export it as
MJCF, which closes loops with equality constraints).  The root body is the root
link; every other body is a link on a ``revolute`` joint named by its hinge,
through the hinge line at the flexible layers' mid-plane, with the preview's sign, or
on a ``fixed`` joint ``<parent>+<child>`` where it meets its parent along an edge
without a hinge (a flexible tail).

URDF rotates a link about an axis through its own frame's origin, so a link's frame
is its flat-pattern frame moved (not turned) to the start of its hinge line; at
joint angles zero every link lies in the flat pattern.  Meshes (one STL per body,
mm, scaled to metres) sit at the flat pattern's origin in that frame.  Masses and
inertias as for MJCF (:mod:`laminate.io.mjcf`); damping from the same model.  URDF
has no joint springs: each joint's bending stiffness is written in a comment beside
it, and its ``effort`` limit is the torque the flexure's spring needs at the end of
its range.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

from laminate.errors import DesignError
from laminate.io.inertia import about_line, body_meshes
from laminate.io.mjcf import LOSS_FACTOR, MM, MjcfModel, _comment, _fmt, _spanning_tree, hinge_stiffness, write_mjcf
from laminate.manufacture.values import Build

#: Joint speed limit written for every hinge, rad/s (URDF requires one; a flexure has none of its own).
VELOCITY_LIMIT = 10.0


@dataclass(frozen=True, slots=True)
class UrdfModel:
    """A URDF document and its mesh files (names relative to the URDF's folder)."""

    name: str
    xml: bytes
    meshes: dict[str, bytes] = field(repr=False)
    joints: tuple[str, ...]
    link_origins: dict[str, tuple[float, float, float]]  # each link frame's origin in the flat pattern, mm


def urdf_model(build: Build, root: str | None = None, mesh_prefix: str | None = None,
               loss_factor: float = LOSS_FACTOR) -> UrdfModel:
    """The URDF of ``build``'s hinge tree from ``root`` (default: the first body).

    Raises
    ------
    DesignError
        For an unknown root, hinges that close a loop, or a design with mounts.
    """
    from laminate.io.mesh import flat_solids
    from laminate.materials import require

    d = build.design
    require(d.layup, ("density",), "a URDF model's masses")  # the design's own materials, before any meshing
    names = [b.name for b in d.bodies]
    root = root or names[0]
    if root not in names:
        raise DesignError(f"root body '{root}' is not in the design (bodies: {', '.join(names)})")
    mounts = tuple(getattr(d, "mounts", ()))
    if mounts:
        raise DesignError(f"URDF holds trees fixed at a root link: the design's mounts "
                          f"({', '.join(m.driver for m in mounts)}) hold it on world axes; use --format mjcf")
    _parent, edges, closing = _spanning_tree(build, [root])
    if closing:
        raise DesignError(f"URDF holds trees only: hinge {build.hinges[closing[0]].name} closes a loop; "
                          f"use --format mjcf")
    prefix = mesh_prefix or d.name
    inertia, stl = body_meshes(flat_solids(build), names)
    origin = {root: np.zeros(3)}
    for e in edges:  # (parents first; a welded body's frame is its parent's)
        origin[e.child] = origin[e.parent] if e.axis is None else np.asarray(e.axis.origin, dtype=float)
    robot = ET.Element("robot", name=d.name)
    robot.append(_comment(f"Design '{d.name}' exported by `laminate export` (format urdf). Metres, kilograms, "
                          f"radians; joint angle 0 is the flat pattern, positive closes the top faces."))
    meshes = {f"{prefix}.{n}.stl": stl[n] for n in names}
    for n in names:
        link = ET.SubElement(robot, "link", name=n)
        i = inertia[n]
        inert = ET.SubElement(link, "inertial")
        ET.SubElement(inert, "origin", xyz=_fmt(i.com - origin[n] * MM), rpy="0 0 0")
        ET.SubElement(inert, "mass", value=f"{i.mass:.12g}")
        t = i.tensor
        ET.SubElement(inert, "inertia", ixx=f"{t[0, 0]:.9g}", ixy=f"{t[0, 1]:.9g}", ixz=f"{t[0, 2]:.9g}",
                      iyy=f"{t[1, 1]:.9g}", iyz=f"{t[1, 2]:.9g}", izz=f"{t[2, 2]:.9g}")
        for kind in ("visual", "collision"):
            el = ET.SubElement(link, kind)
            ET.SubElement(el, "origin", xyz=_fmt(-origin[n] * MM), rpy="0 0 0")
            geom = ET.SubElement(el, "geometry")
            ET.SubElement(geom, "mesh", filename=f"{prefix}.{n}.stl", scale=_fmt([MM] * 3))
    joints = []
    for e in edges:
        ax = e.axis
        if ax is None:  # a body met along an edge without a hinge: fixed to its parent
            j = ET.SubElement(robot, "joint", name=f"{e.parent}+{e.child}", type="fixed")
            ET.SubElement(j, "parent", link=e.parent)
            ET.SubElement(j, "child", link=e.child)
            ET.SubElement(j, "origin", xyz=_fmt((origin[e.child] - origin[e.parent]) * MM), rpy="0 0 0")
            continue
        k = hinge_stiffness(build, e.index)
        moment = about_line(inertia[ax.child], np.asarray(ax.origin) * MM, np.asarray(ax.direction))
        robot.append(_comment(f"hinge {ax.name}: bending stiffness {k:.6g} N m/rad about the joint axis, at rest "
                              f"flat (URDF has no joint springs)"))
        j = ET.SubElement(robot, "joint", name=ax.name, type="revolute")
        ET.SubElement(j, "parent", link=ax.parent)
        ET.SubElement(j, "child", link=ax.child)
        ET.SubElement(j, "origin", xyz=_fmt((origin[ax.child] - origin[ax.parent]) * MM), rpy="0 0 0")
        ET.SubElement(j, "axis", xyz=_fmt(ax.direction))
        ET.SubElement(j, "limit", lower=f"{-ax.range_rad:.12g}", upper=f"{ax.range_rad:.12g}",
                      effort=f"{k * ax.range_rad:.6g}", velocity=f"{VELOCITY_LIMIT:g}")
        ET.SubElement(j, "dynamics", damping=f"{loss_factor * math.sqrt(k * moment):.6g}", friction="0")
        joints.append(ax.name)
    ET.indent(robot)
    xml = ET.tostring(robot, encoding="utf-8", xml_declaration=True) + b"\n"
    return UrdfModel(d.name, xml, meshes, tuple(joints),
                     {n: tuple(float(v) for v in origin[n]) for n in names})


def write_urdf(model: UrdfModel, path: str | os.PathLike[str], *, force: bool = False) -> Path:
    """Write ``model`` to ``path`` and its meshes beside it, each file moved into place only when all
    are written; an existing file only when it is an export of ours, or ``force``
    (:func:`laminate.io.mjcf.write_mjcf`)."""
    return write_mjcf(MjcfModel(model.name, model.xml, model.meshes, model.joints, ()), path, force=force)


__all__ = ["UrdfModel", "VELOCITY_LIMIT", "urdf_model", "write_urdf"]
