"""Files of preview solids: GLB (one node per solid named ``body/layer``, solids of one
shape sharing a mesh, one material per laminate material, metres as glTF requires), binary
STL (everything, mm), and the manifest's summary of them.  Written by trimesh; :mod:`laminate.io.mesh` re-exports them.

Solids are :class:`laminate.io.mesh.Solid` values (anything with ``name``, ``body``,
``material``, ``color``, ``volume`` and a manifold3d ``manifold``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import trimesh

from laminate.geometry import shape_from_corner

#: glTF lengths are metres; the laminate works in mm.
GLTF_SCALE = 1e-3


def _rgba(color: str) -> list[int]:
    c = color.lstrip("#")
    return [int(c[0:2], 16), int(c[2:4], 16), int(c[4:6], 16), 255]


def _arrays(solid: Any) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (mm) and triangles of a solid."""
    mesh = solid.manifold.to_mesh64()
    return np.asarray(mesh.vert_properties, dtype=float)[:, :3], np.asarray(mesh.tri_verts, dtype=np.int64)


def instances(solids: Sequence[Any], scale: float = 1.0, cache: dict | None = None
              ) -> list[tuple[Any, str, trimesh.Trimesh, np.ndarray]]:
    """Each solid as ``(solid, mesh name, mesh, offset)``: its mesh (scaled by ``scale``)
    placed at ``offset`` (scaled) gives the solid.

    Solids of one shape (the same material, triangles and vertices to ``TOL.merge`` up to
    a translation: the repeated panels of a tessellation) share one mesh, named after the
    first of them, so a sheet of hundreds of panels is a few dozen meshes (glTF 2.0's
    instancing: a mesh used by several nodes).  ``cache`` (the caller's dict) keeps the
    meshes made, so that a second scene of the same solids reuses them.
    """
    from trimesh.visual.material import PBRMaterial
    from trimesh.visual.texture import TextureVisuals

    cache = {} if cache is None else cache
    materials = cache.setdefault("materials", {})
    shapes = cache.setdefault("shapes", {})
    out = []
    for s in solids:
        key = ("solid", id(s), scale)
        if key not in cache:
            verts, faces = _arrays(s)
            lo, rel = shape_from_corner(verts)
            shape = (s.material, scale, faces.tobytes(), rel)
            if shape not in shapes:
                mat = materials.setdefault(s.material, PBRMaterial(
                    name=s.material, baseColorFactor=_rgba(s.color), metallicFactor=0.0, roughnessFactor=0.8))
                # Scaled before the mesh is made, its visual given to it: a mesh made and then
                # transformed or re-coloured costs trimesh a pass over it each (most of an export).
                shapes[shape] = (s.name, trimesh.Trimesh(vertices=(verts - lo) * scale, faces=faces,
                                                         visual=TextureVisuals(material=mat), process=False))
            cache[key] = (s, shapes[shape], lo * scale)  # the solid kept, so that its id stays its own
        _, (name, mesh), offset = cache[key]
        out.append((s, name, mesh, offset))
    return out


def add_instance(sc: trimesh.Scene, node: str, name: str, mesh: trimesh.Trimesh, transform: np.ndarray,
                 parent: str | None = None) -> None:
    """Node ``node`` of ``sc`` showing mesh ``name`` at ``transform`` (under ``parent``,
    else the scene's root), the mesh added to the scene by its first node."""
    if name not in sc.geometry:
        sc.add_geometry(mesh, node_name=node, geom_name=name, transform=transform, parent_node_name=parent)
    else:
        sc.graph.update(frame_from=parent if parent is not None else sc.graph.base_frame, frame_to=node,
                        matrix=transform, geometry=name)


def scene(solids: Sequence[Any], scale: float = 1.0, motions: Mapping[str, np.ndarray] | None = None,
          cache: dict | None = None) -> trimesh.Scene:
    """A trimesh scene with one node per solid, named ``body/layer``, coloured by material,
    solids of one shape sharing a mesh (:func:`instances`).

    With ``motions`` (body -> 4x4, mm) each node carries its body's motion (a rigid pose
    of the solids as given, not a vertex moved); ``cache`` as for :func:`instances`.
    """
    sc = trimesh.Scene()
    for s, name, mesh, offset in instances(solids, scale, cache):
        transform = trimesh.transformations.translation_matrix(offset)
        if motions is not None and s.body in motions:
            motion = np.asarray(motions[s.body], dtype=float).copy()
            motion[:3, 3] *= scale
            transform = motion @ transform
        add_instance(sc, s.name, name, mesh, transform)
    return sc


def to_glb(solids: Sequence[Any], motions: Mapping[str, np.ndarray] | None = None, cache: dict | None = None
           ) -> bytes:
    """Binary glTF of the solids: nodes ``body/layer``, PBR colours per material, metres.

    No normals are written, so viewers shade every face flat (glTF 2.0, 3.7.2.1).
    ``motions`` and ``cache`` as for :func:`scene`: a pin pose of the flat solids is their
    meshes once and a matrix per node.
    """
    from trimesh.exchange.gltf import export_glb

    return export_glb(scene(solids, GLTF_SCALE, motions, cache), include_normals=False)


def to_stl(solids: Sequence[Any], chunk: int = 20_000) -> bytearray:
    """Binary STL of all solids together, mm (bytes-like).

    trimesh writes the triangles some ``chunk`` at a time (its export holds several
    copies of what it writes: a sheet of hundreds of panels cost 70 MB at once), each
    part's records copied into the file's one buffer under the first part's header, the
    triangle count the total (binary STL: an 80-byte header, a little-endian uint32
    count, 50 bytes a triangle).
    """
    import struct

    total = sum(int(s.manifold.num_tri()) for s in solids)
    out = bytearray(84 + 50 * total)
    at = 84
    batch: list[tuple[np.ndarray, np.ndarray]] = []
    size = 0

    def flush() -> None:
        nonlocal at
        counts = np.cumsum([0] + [len(v) for v, _ in batch[:-1]])
        mesh = trimesh.Trimesh(vertices=np.concatenate([v for v, _ in batch]),
                               faces=np.concatenate([f + c for (_, f), c in zip(batch, counts)]), process=False)
        part = mesh.export(file_type="stl")
        n = struct.unpack_from("<I", part, 80)[0]
        if at == 84:
            out[:80] = part[:80]
        out[at:at + 50 * n] = memoryview(part)[84:84 + 50 * n]
        at += 50 * n
        batch.clear()

    for s in solids:
        batch.append(_arrays(s))
        size += len(batch[-1][1])
        if size >= chunk:
            flush()
            size = 0
    if batch:
        flush()
    if at != len(out):  # a solid's count and its mesh's disagree: keep what was written
        del out[at:]
    if at == 84:
        return bytearray(trimesh.Trimesh().export(file_type="stl"))
    struct.pack_into("<I", out, 80, (at - 84) // 50)
    return out


def summary(solids: Sequence[Any]) -> dict[str, object]:
    """Names, materials and volumes of the solids, for a preview's manifest."""
    return {
        "solids": [{"name": s.name, "material": s.material, "role": s.role,
                    "volume_mm3": round(s.volume, 6)} for s in solids],
        "volume_mm3": round(sum(s.volume for s in solids), 6),
    }


__all__ = ["GLTF_SCALE", "add_instance", "instances", "scene", "summary", "to_glb", "to_stl"]
