"""``manifest.json``: what was built, in stack order, with the device geometry as GeoJSON."""

from __future__ import annotations

import json
import math
from typing import Any

import shapely.geometry

from laminate.manufacture import Build

FORMAT_VERSION = 1


def _pt(p: tuple[float, float]) -> list[float]:
    return [round(p[0], 6), round(p[1], 6)]


def _named(name: str, fmt: str) -> str:
    return name if fmt == "dxf" else name[: -len(".dxf")] + f".{fmt}"


def manifest(build: Build, formats: tuple[str, ...] = ("dxf",)) -> dict[str, Any]:
    """The manifest of ``build`` as a JSON-able dict (lengths mm, angles degrees).

    ``cut_file`` and ``release_file`` name the first of ``formats``; ``cut_files``,
    ``release_files`` and ``files`` list every file the build folder holds (but the
    manifest itself).
    """
    d = build.design
    layer_files = [[f"layers/{_named(lb.file_name, f)}" for f in formats] for lb in build.layers]
    release = [_named("release.dxf", f) for f in formats]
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
                "cut_file": files[0],
                "cut_files": files,
                "device": shapely.geometry.mapping(lb.device),
                "device_area": lb.device.area,
            }
            for lb, files in zip(build.layers, layer_files)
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
        "release_file": release[0],
        "release_files": release,
        "files": sorted([f for fs in layer_files for f in fs] + release + ["overview.png"]),
        "overview": "overview.png",
        "notes": dict(d.notes),
    }


def to_json(build: Build, formats: tuple[str, ...] = ("dxf",)) -> str:
    """The manifest as indented JSON text."""
    return json.dumps(manifest(build, formats), indent=2, default=float) + "\n"


__all__ = ["FORMAT_VERSION", "manifest", "to_json"]
