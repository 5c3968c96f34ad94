"""Mass properties and STL meshes of bodies made of laminate solids (one per layer).

Every solid is a closed manifold (mm) of one material; its volume, first and second
moments come from one sum over the tetrahedra between the origin and its triangles, and
the same triangles make the body's binary STL.  Results are SI (kg, m, kg m^2), as
simulators take them.

>>> from laminate.design.parse import design_from_mapping
>>> from laminate.manufacture.process import build
>>> from laminate.io.mesh import flat_solids
>>> d = design_from_mapping({"name": "one", "layup": "paper",
...     "bodies": [{"name": "a", "outline": [[0, 0], [10, 0], [10, 10], [0, 10]]}]})
>>> i = body_inertia(flat_solids(build(d)))
>>> [round(float(c) * 1e3, 6) for c in i.com[:2]]   # the square's centre, mm
[5.0, 5.0]
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from laminate.errors import DesignError

#: Metres per millimetre.
MM = 1e-3
#: The start of every binary STL's 80-byte header this toolkit writes (its mark: see
#: :func:`laminate.io.mjcf.is_export`).
STL_HEADER = b"laminate binary STL"


@dataclass(frozen=True, slots=True)
class Inertia:
    """Mass, centre of mass (flat frame) and inertia tensor about it, SI units."""

    mass: float  # kg
    com: np.ndarray  # m, flat frame
    tensor: np.ndarray  # kg m^2 about com


def triangles(solid) -> np.ndarray:
    """The solid's triangles (n, 3, 3), mm, outward-facing."""
    mesh = solid.manifold.to_mesh64()
    verts = np.asarray(mesh.vert_properties, dtype=float)[:, :3]
    return verts[np.asarray(mesh.tri_verts, dtype=np.int64)]


def mass_moments(tri: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Volume, first moment (3,) and second moment ``int x x^T dV`` (3, 3) of a closed mesh.

    Sums over the tetrahedra from the origin to each triangle ``(a, b, c)``: volume
    ``det / 6``, centroid ``(a + b + c) / 4``, ``int x x^T = V / 20 (a a^T + b b^T + c c^T + s s^T)``
    with ``s = a + b + c``.
    """
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    s = a + b + c
    first = (vol[:, None] * s).sum(0) / 4.0
    outer = (np.einsum("ni,nj->nij", a, a) + np.einsum("ni,nj->nij", b, b) + np.einsum("ni,nj->nij", c, c)
             + np.einsum("ni,nj->nij", s, s))
    second = np.einsum("n,nij->ij", vol, outer) / 20.0
    return float(vol.sum()), first, second


def body_inertia(solids: Sequence, meshes: Mapping[int, np.ndarray] | None = None) -> Inertia:
    """Mass properties of one body's solids (mm, densities g/cm^3) in SI units.

    Each solid's density is its own layer material's (a design's ``[materials.NAME]``
    table included); a material without one is a :class:`DesignError` naming it.
    """
    mass, first, second = 0.0, np.zeros(3), np.zeros((3, 3))
    for s in solids:
        tri = triangles(s) if meshes is None else meshes[id(s)]
        if s.density is None:
            raise DesignError(f"material '{s.material}' (layer '{s.layer}') has no density, which masses and inertias "
                              f"need; add density = ... (kg/m^3) to [materials.{s.material}]")
        rho = s.density * 1e-6  # g/cm^3 -> kg/mm^3
        v, f, q = mass_moments(tri)
        mass += v * rho
        first += f * rho * MM  # kg m
        second += q * rho * MM * MM  # kg m^2 (int x x^T dm)
    if mass <= 0.0:
        raise DesignError("a body has no material to simulate")
    com = first / mass
    about_origin = np.trace(second) * np.eye(3) - second
    tensor = about_origin - mass * (float(com @ com) * np.eye(3) - np.outer(com, com))
    return Inertia(mass, com, 0.5 * (tensor + tensor.T))


def binary_stl(parts: Sequence[np.ndarray]) -> bytes:
    """Binary STL of triangle arrays (n, 3, 3), mm, with their unit normals."""
    tri = np.concatenate([np.asarray(t, dtype=float).reshape(-1, 3, 3) for t in parts]) if parts \
        else np.zeros((0, 3, 3))
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
    rec = np.zeros(len(tri), dtype=[("normal", "<f4", 3), ("verts", "<f4", (3, 3)), ("attr", "<u2")])
    rec["normal"], rec["verts"] = n, tri
    return (STL_HEADER + b", mm").ljust(80, b" ") + np.uint32(len(tri)).tobytes() + rec.tobytes()


def body_meshes(solids: Sequence, names: Sequence[str]) -> tuple[dict[str, Inertia], dict[str, bytes]]:
    """Inertia and STL bytes of every body, from one mesh of each solid."""
    by_body: dict[str, list] = {n: [] for n in names}
    for s in solids:
        by_body[s.body].append(s)
    inertia, stl = {}, {}
    for n in names:
        tris = {id(s): triangles(s) for s in by_body[n]}
        inertia[n] = body_inertia(by_body[n], tris)
        stl[n] = binary_stl(list(tris.values()))
    return inertia, stl


def about_line(inertia: Inertia, point: np.ndarray, direction: np.ndarray) -> float:
    """Moment of inertia (kg m^2) about the line through ``point`` (m) along unit ``direction``."""
    r = inertia.com - point
    perp = r - (r @ direction) * direction
    return float(direction @ inertia.tensor @ direction) + inertia.mass * float(perp @ perp)


__all__ = ["STL_HEADER", "Inertia", "about_line", "binary_stl", "body_inertia", "body_meshes", "mass_moments", "triangles"]
