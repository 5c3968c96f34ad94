"""``manifest.json``: what was built, in stack order, with the device geometry as GeoJSON."""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Callable
from typing import Any

import shapely
import shapely.geometry
from shapely.geometry.base import BaseGeometry

from laminate.manufacture import Build

FORMAT_VERSION = 1


def _pt(p: tuple[float, float]) -> list[float]:
    return [round(p[0], 6), round(p[1], 6)]


class _Raw(str):
    """JSON text to be written as it is (a geometry already encoded)."""


def manifest(build: Build, geometry: Callable[[BaseGeometry], Any] = shapely.geometry.mapping) -> dict[str, Any]:
    """The manifest of ``build`` as a JSON-able dict (lengths mm, angles degrees).

    ``geometry`` turns a device geometry into its GeoJSON (a mapping by default).
    """
    d = build.design
    return {
        "format_version": FORMAT_VERSION,
        "name": d.name,
        "units": "mm",
        "kerf": build.kerf,
        "layup": {"name": d.layup.name, "description": d.layup.description, "thickness": d.layup.thickness},
        "sheet": {"bounds": [round(v, 6) for v in build.sheet.bounds], "margin": d.sheet.margin},
        "layers": [
            {
                "index": lb.index,
                "name": lb.layer.name,
                "material": lb.layer.material.name,
                "role": lb.layer.role,
                "thickness": lb.layer.thickness,
                "cut_file": f"layers/{lb.file_name}",
                "device": geometry(lb.device),
                "device_area": lb.device.area,
            }
            for lb in build.layers
        ],
        "alignment_holes": [{"center": _pt(c.center), "diameter": c.diameter} for c in build.alignment_holes],
        "hinges": [
            {
                "name": h.name,
                "bodies": list(h.bodies),
                "line": [_pt(p) for p in h.line.coords],
                "gap": round(h.gap, 6),
                "required_gap": round(h.required_gap, 6),
                "range_deg": round(math.degrees(h.range_rad), 6),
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
        "reliefs": [{"center": _pt(r.center), "diameter": round(r.diameter, 6)} for r in build.reliefs],
        "release_file": "release.dxf",
        "overview": "overview.png",
        "notes": dict(d.notes),
    }


def to_json(build: Build) -> str:
    """The manifest as indented JSON text."""
    return "".join(parts(build))


def write(build: Build, path: str | os.PathLike[str]) -> None:
    """Write the manifest to ``path`` piece by piece (a large build's manifest is
    tens of MB of geometry: no whole copy of it is made)."""
    with open(path, "w", encoding="utf-8") as f:
        f.writelines(parts(build))


def parts(build: Build) -> list[str]:
    """The manifest's JSON text in pieces that join to :func:`to_json`.

    Device geometries go through GEOS's own GeoJSON writer (full precision), once
    for each distinct geometry (layers of one kind share theirs)."""
    done: dict[int, _Raw] = {}

    def geojson(geom: BaseGeometry) -> _Raw:
        if id(geom) not in done:
            done[id(geom)] = _Raw(shapely.to_geojson(geom))
        return done[id(geom)]

    return dump_parts(manifest(build, geojson))


def dumps(data: Any) -> str:
    """Indented JSON in which each GeoJSON geometry is written on one line."""
    return "".join(dump_parts(data))


def dump_parts(data: Any) -> list[str]:
    """:func:`dumps` in pieces.

    Python's indenting encoder is pure Python, about a hundred times slower than
    the compact C encoder on long coordinate arrays (and puts every number on a
    line of its own); the geometries go through the C encoder (or come encoded)
    and are spliced in between the pieces of the indented rest.
    """
    blobs: list[str] = []

    def stash(obj: Any) -> Any:
        if isinstance(obj, _Raw):
            blobs.append(str(obj))
            return f"\0{len(blobs) - 1}\0"
        if isinstance(obj, dict):
            if "coordinates" in obj and "type" in obj:
                blobs.append(json.dumps(obj, default=float))
                return f"\0{len(blobs) - 1}\0"
            return {k: stash(v) for k, v in obj.items()}
        if isinstance(obj, (list, tuple)):
            return [stash(v) for v in obj]
        return obj

    text = json.dumps(stash(data), indent=2, default=float)
    pieces = re.split(r'"\\u0000(\d+)\\u0000"', text)
    # re.split with a group: text, index, text, index, ..., text.
    out = [blobs[int(p)] if i % 2 else p for i, p in enumerate(pieces)]
    out.append("\n")
    return out


__all__ = ["FORMAT_VERSION", "dump_parts", "dumps", "manifest", "parts", "to_json", "write"]
