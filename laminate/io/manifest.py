"""``manifest.json``: what was built, in stack order, with the device geometry as GeoJSON.

Every output folder's manifest starts with :func:`header` (kind, format version,
tool version, the design file's sha256); its floats are rounded to 1e-9 (mm) so
two builds of one design diff cleanly; the folder writer adds ``files``.  A design
with per-layer geometry or parts also lists its ``bodies`` (with their layers),
``cuts``, ``slits``, ``welds`` and ``parts`` (:func:`layered`).
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import shapely
import shapely.geometry

from laminate.io.folder import FORMAT_VERSION, Encoded
from laminate.manufacture.values import Build

#: Decimals every float of a manifest keeps (1e-9 mm for lengths).
DECIMALS = 9


def tool_version() -> str:
    """The version of this toolkit: ``laminate.__version__``, which a test holds equal to
    the installed package's metadata (reading that costs ``importlib.metadata``'s import,
    a tenth of a small build's start)."""
    from laminate import __version__

    return __version__


def file_sha256(path: str | os.PathLike[str]) -> str:
    """The sha256 of a file's bytes, hex (an input file: read through the one reader)."""
    from laminate.io.reader import read_bytes

    return hashlib.sha256(read_bytes(path)).hexdigest()


def rounded(value: Any, decimals: int = DECIMALS) -> Any:
    """``value`` with every float rounded to ``decimals`` (mappings, lists and tuples walked)."""
    t = type(value)  # the exact built-in types first: isinstance of an ABC is slow
    if t is float:
        r = round(value, decimals)
        return 0.0 if r == 0 else r  # no -0.0
    if t is str or t is int or t is bool or value is None:
        return value
    if t is dict or (t is list and not (value and isinstance(value[0], tuple) and isinstance(value[0][0], float))):
        # Floats and plain values inline, containers by recursion (a call per float
        # was most of the walk over a long chain's hinges, rivets and holes).
        out = []
        for v in (value.values() if t is dict else value):
            tv = type(v)
            if tv is float:
                r = round(v, decimals)
                out.append(0.0 if r == 0 else r)
            elif tv is str or tv is int or tv is bool or v is None:
                out.append(v)
            else:
                out.append(rounded(v, decimals))
        return out if t is list else dict(zip(value, out))
    if isinstance(value, float):
        r = round(value, decimals)
        return 0.0 if r == 0 else r
    if isinstance(value, Mapping):
        return {k: rounded(v, decimals) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        if value and isinstance(value[0], tuple) and isinstance(value[0][0], float):
            return value  # a GeoJSON coordinate sequence, rounded already (see _geojson)
        return [rounded(v, decimals) for v in value]
    return value


def header(kind: str, design_file: str | os.PathLike[str] | None = None,
           params: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The first keys of every manifest: ``kind``, ``format_version``, ``tool_version``,
    and, for a design read from a file, ``design_file``, ``design_sha256`` and ``params``.

    >>> h = header("laminate preview")
    >>> h["kind"], h["format_version"], h["design_sha256"]
    ('laminate preview', 2, None)
    """
    return {
        "kind": kind,
        "format_version": FORMAT_VERSION,
        "tool_version": tool_version(),
        "design_file": None if design_file is None else Path(design_file).name,
        "design_sha256": None if design_file is None else file_sha256(design_file),
        "params": dict(params or {}),
    }


def _flat_rings(geom: Any) -> tuple[int, Any, list[tuple[int, int]], list[int]] | None:
    """``(type id, coordinates, ring spans, polygon of each ring)`` of a flat, non-empty
    polygon or multipolygon, coordinates rounded to :data:`DECIMALS` (no -0.0) in one
    numpy array and each ring ``coordinates[a:b]``; ``None`` for anything else."""
    import numpy as np

    kind = shapely.get_type_id(geom)
    if kind not in (3, 6) or geom.is_empty or shapely.has_z(geom):
        return None
    rings, part = shapely.get_rings(shapely.get_parts(geom), return_index=True)
    coords = np.round(shapely.get_coordinates(rings), DECIMALS) + 0.0  # + 0.0: no -0.0
    ends = np.cumsum(shapely.get_num_coordinates(rings)).tolist()
    return int(kind), coords, list(zip([0, *ends[:-1]], ends)), part.tolist()


def _geojson(geom: Any) -> dict[str, Any]:
    """``shapely.geometry.mapping`` of ``geom`` with coordinates rounded to :data:`DECIMALS`.

    A flat polygon or multipolygon is built from one numpy array of its coordinates
    (``mapping`` makes a tuple per vertex in Python: most of a manifest's time);
    anything else goes through ``mapping`` itself.  Same dict, same types.
    """
    import numpy as np

    flat = _flat_rings(geom)
    if flat is None:
        snapped = shapely.transform(geom, lambda c: np.round(c, DECIMALS) + 0.0)  # + 0.0: no -0.0
        return shapely.geometry.mapping(snapped)
    kind, coords, spans, part = flat
    pts = list(map(tuple, coords.tolist()))
    ring_coords = [tuple(pts[a:b]) for a, b in spans]
    if kind == 3:  # Polygon: (exterior, *holes)
        return {"type": "Polygon", "coordinates": tuple(ring_coords)}
    polys: list[list[tuple[Any, ...]]] = [[] for _ in range(len(geom.geoms))]
    for i, ring in zip(part, ring_coords):
        polys[i].append(ring)
    return {"type": "MultiPolygon", "coordinates": [tuple(p) for p in polys]}


class GeoJSON(Encoded):
    """A device's :func:`_geojson`, written as JSON text straight from its coordinate
    arrays (``repr`` of a list of float pairs is ``json.dumps`` of it: both write
    ``float.__repr__`` with ``", "`` between).  The text is what :func:`json_text
    <laminate.io.folder.json_text>` writes for :func:`_geojson`'s dict, without the
    tuple per vertex that dict costs; it is made once and kept, for the layers that
    share the geometry.  ``rings`` is a cache of ring texts by coordinate bytes that
    several devices may share (a build's rigid and flexible layers have the same holes).
    """

    __slots__ = ("geometry", "_text", "_rings")

    def __init__(self, geometry: Any, rings: dict[bytes, str] | None = None) -> None:
        self.geometry = geometry
        self._text: dict[int, list[str]] = {}
        self._rings = {} if rings is None else rings

    def json_chunks(self, level: int) -> Iterable[str]:
        text = self._text.get(level)
        if text is None:
            text = self._text[level] = _geojson_text(self.geometry, level, self._rings)
        return text


def _geojson_text(geom: Any, level: int, rings_text: dict[bytes, str]) -> list[str]:
    """The JSON text of :func:`_geojson` of ``geom`` at indent ``level``, in chunks
    (each ring's text looked up in, or added to, ``rings_text`` by its coordinates)."""
    import numpy as np

    from laminate.io.folder import json_text

    flat = _flat_rings(geom)
    if flat is None or not np.isfinite(flat[1]).all():  # json writes NaN, repr nan: the walk
        body = json_text(_geojson(geom))[:-1]
        return [body.replace("\n", "\n" + "  " * level)]
    kind, coords, spans, part = flat
    texts = []
    for a, b in spans:
        ring = coords[a:b]
        key = ring.tobytes()  # equal bytes, equal floats (no -0.0, no NaN): equal text
        text = rings_text.get(key)
        if text is None:
            text = rings_text[key] = repr(ring.tolist())
        texts.append(text)
    pad = "\n" + "  " * (level + 1)
    out = ["{" + pad + '"type": ' + ('"Polygon"' if kind == 3 else '"MultiPolygon"') + "," + pad + '"coordinates": [']
    if kind == 3:  # Polygon: (exterior, *holes), one ring a line
        inner = "," + pad + "  "
        out.append(pad + "  " + inner.join(texts))
    else:  # MultiPolygon: a list of rings per polygon
        inner = "," + pad + "    "
        by_part: list[list[str]] = [[] for _ in range(len(geom.geoms))]
        for i, t in zip(part, texts):
            by_part[i].append(t)
        out.append(",".join(pad + "  " + ("[" + pad + "    " + inner.join(p) + pad + "  ]" if p else "[]")
                            for p in by_part))
    out.append(pad + "]" + "\n" + "  " * level + "}")
    return out


def _devices(build: Build, encoded: bool = False) -> list[Any]:
    """:func:`_geojson` of every layer's device (a :class:`GeoJSON` with ``encoded``);
    layers with the same geometry (the rigid and adhesive layers of a face often are)
    share one (rounding rebuilds the outer lists of a dict)."""
    by_id: dict[int, Any] = {}  # the build often shares one object: no need to compare
    by_wkb: dict[bytes, Any] = {}
    rings: dict[bytes, str] = {}
    out = []
    for lb in build.layers:
        geo = by_id.get(id(lb.device))
        if geo is None:
            key = shapely.to_wkb(lb.device)
            geo = by_wkb.get(key)
            if geo is None:
                geo = by_wkb[key] = GeoJSON(lb.device, rings) if encoded else _geojson(lb.device)
            by_id[id(lb.device)] = geo
        out.append(geo)
    return out


def _pt(p: tuple[float, float]) -> list[float]:
    return [p[0], p[1]]


def _named(name: str, fmt: str) -> str:
    return name if fmt == "dxf" else name[: -len(".dxf")] + f".{fmt}"


def manifest(build: Build, design_file: str | os.PathLike[str] | None = None,
             params: Mapping[str, Any] | None = None, formats: tuple[str, ...] = ("dxf",), *,
             encoded: bool = False) -> dict[str, Any]:
    """The manifest of ``build`` as a JSON-able dict (lengths mm, angles degrees).

    ``cut_file`` and ``release_file`` name the first of ``formats``; ``cut_files`` and
    ``release_files`` list every cut file (the folder writer adds ``files``, all of them).
    With ``encoded`` each layer's ``device`` is a :class:`GeoJSON` that writes its own
    text (the same bytes; what :func:`write_build <laminate.io.write_build>` streams).
    """
    d = build.design
    layer_files = [[f"layers/{_named(lb.file_name, f)}" for f in formats] for lb in build.layers]
    release = [_named("release.dxf", f) for f in formats]
    return rounded({
        **header("laminate build", design_file, params),
        "name": d.name,
        "units": "mm",
        "kerf": build.kerf,
        "layup": {"name": d.layup.name, "description": d.layup.description, "thickness": d.layup.thickness},
        "sheet": {"bounds": list(build.sheet.bounds), "margin": d.sheet.margin},
        "layers": [
            {
                "index": lb.index,
                "name": lb.layer.name,
                "material": lb.layer.material.name,
                "role": lb.layer.role,
                "thickness": lb.layer.thickness,
                "cut_file": files[0],
                "cut_files": files,
                "device": device,
                "device_area": lb.device.area,
            }
            for lb, files, device in zip(build.layers, layer_files, _devices(build, encoded))
        ],
        "alignment_holes": [{"center": _pt(c.center), "diameter": c.diameter} for c in build.alignment_holes],
        "hinges": [
            {
                "name": h.name,
                "bodies": list(h.bodies),
                "line": [_pt(p) for p in h.line.coords],
                "gap": h.gap,
                "required_gap": h.required_gap,
                "range_deg": math.degrees(h.range_rad),
                "type": h.kind,
            }
            for h in build.hinges
        ],
        "rivets": [{"body": r.body, "center": _pt(r.center), "diameter": r.diameter} for r in build.rivets],
        "clearance_holes": [
            {"body": c.body, "center": _pt(c.center), "diameter": c.diameter, "rivet_body": c.rivet_body,
             "hinge": c.hinge}
            for c in build.clearance_holes
        ],
        "bridges": [
            {"vertex": _pt(b.vertex), "bodies": list(b.bodies), "width": b.width, "hinge": b.hinge}
            for b in build.bridges
        ],
        "reliefs": [{"center": _pt(r.center), "diameter": r.diameter} for r in build.reliefs],
        "release_file": release[0],
        "release_files": release,
        **layered(build, layer_files, release),
        "overview": "overview.png",
        "notes": dict(d.notes),
    })


def layered(build: Build, layer_files: list[list[str]], release: list[str]) -> dict[str, Any]:
    """The per-layer geometry and the parts of ``build``'s design, for its manifest:
    every body's layers, every cut (its layers and outline), every slit (its points, the
    layers of a first-pass slit, and the files that cut it), the welds (bodies that meet
    along an edge without a hinge) and the parts placed; nothing for a design without
    any (so the manifests of such designs are as they were)."""
    from laminate.design.layers import body_layers, cut_layers, uses_layers

    d = build.design
    if not (uses_layers(d) or d.parts):
        return {}
    names = [lay.name for lay in d.layup.layers]
    return {
        "bodies": [{"name": b.name, "layers": [names[i] for i in body_layers(d.layup, b)]} for b in d.bodies],
        "cuts": [
            {"body": b.name, "index": j, "layers": [names[i] for i in cut_layers(d.layup, b, c)],
             "outline": [_pt(p) for p in c.outline.exterior.coords], "area": c.outline.area}
            for b in d.bodies for j, c in enumerate(b.cuts)
        ],
        "slits": [
            {"body": s.body, "index": s.index, "points": [_pt(p) for p in s.path.points],
             "cut_by": "first pass" if s.layers else "release", "layers": [names[i] for i in s.layers],
             "files": [f for i in s.layers for f in layer_files[i]] if s.layers else list(release)}
            for s in build.slits
        ],
        "welds": [list(w) for w in build.welds],
        "parts": [
            {"prefix": p.prefix, "design": p.design.name, "source": p.source, "mirror": p.mirror,
             "rotate_deg": math.degrees(p.rotate_rad), "at": _pt(p.at),
             "bodies": [b.name for b in p.design.bodies], "hinges": [h.name for h in p.design.hinges]}
            for p in d.parts
        ],
    }


def to_json(build: Build, design_file: str | os.PathLike[str] | None = None,
            params: Mapping[str, Any] | None = None, formats: tuple[str, ...] = ("dxf",)) -> str:
    """The manifest as indented JSON text (without the ``files`` the folder writer adds)."""
    from laminate.io.folder import json_text

    return json_text(manifest(build, design_file, params, formats, encoded=True))


__all__ = ["DECIMALS", "FORMAT_VERSION", "GeoJSON", "file_sha256", "header", "layered", "manifest", "rounded",
           "to_json", "tool_version"]
