"""Standard designs and geometry helpers shared by the laminate tests."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
from shapely.geometry import LineString, Polygon

import laminate
from laminate.geometry import Circle

ROOT = Path(__file__).resolve().parents[2]
DESIGNS = ROOT / "designs"


def chain_mapping(lengths, widths, angle=0.0, origin=(0.0, 0.0), rivets=True, range_deg=180.0, layup="paper"):
    """A chain of rectangles along a rotated x axis, bottoms aligned, as a design mapping."""
    c, s = math.cos(angle), math.sin(angle)

    def tr(x, y):
        return [origin[0] + c * x - s * y, origin[1] + s * x + c * y]

    bodies, x = [], 0.0
    for i, (L, w) in enumerate(zip(lengths, widths)):
        body = {"name": f"b{i}", "outline": [tr(x, 0), tr(x + L, 0), tr(x + L, w), tr(x, w)]}
        if rivets:
            body["rivets"] = [tr(x + 0.25 * L, 0.5 * min(w, *(widths[max(i - 1, 0): i + 2])))]
        bodies.append(body)
        x += L
    hinges = [{"bodies": [f"b{i}", f"b{i + 1}"], "range_deg": range_deg} for i in range(len(lengths) - 1)]
    return {"name": "gen-chain", "layup": layup, "bodies": bodies, "hinges": hinges}


def turned(design: laminate.Design, angle: float, shift: tuple[float, float]) -> laminate.Design:
    """``design`` turned by ``angle`` (rad) about the origin, then moved by ``shift`` (mm):
    every outline, hole and rivet, vertex by vertex (shared vertices stay shared)."""
    c, s = math.cos(angle), math.sin(angle)

    def pt(p):
        return (c * p[0] - s * p[1] + shift[0], s * p[0] + c * p[1] + shift[1])

    def poly(p: Polygon) -> Polygon:
        return Polygon([pt(q) for q in p.exterior.coords])

    bodies = tuple(dataclasses.replace(b, outline=poly(b.outline), holes=tuple(poly(h) for h in b.holes),
                                       rivets=tuple(pt(r) for r in b.rivets)) for b in design.bodies)
    mounts = tuple(dataclasses.replace(m, line=(pt(m.line[0]), pt(m.line[1]))) for m in design.mounts)
    return laminate.Design(design.name, design.layup, bodies, design.hinges, design.sheet, design.rivets,
                           design.notes, mounts)


def cut_polygon(cut) -> Polygon:
    """The region a closed cut contour encloses."""
    if isinstance(cut, Circle):
        return cut.polygon()
    return Polygon(cut.points)


def cut_line(cut) -> LineString:
    if isinstance(cut, Circle):
        return cut.polygon().exterior
    return LineString(cut.points + cut.points[:1])


@pytest.fixture(scope="session")
def three_link() -> laminate.Design:
    return laminate.load_design(DESIGNS / "three-link.toml")


@pytest.fixture(scope="session")
def standard_designs() -> dict[str, laminate.Design]:
    """Every shipped design plus a few generated ones."""
    out = {p.stem: laminate.load_design(p) for p in sorted(DESIGNS.glob("*.toml"))}
    out["chain-10"] = laminate.load_design(DESIGNS / "chain.py", n=10)
    out["tilted"] = laminate.design_from_mapping(chain_mapping([25, 30, 20], [20, 26, 14], angle=0.4, origin=(3, -7)))
    out["one-sided"] = laminate.design_from_mapping(chain_mapping([25, 25], [20, 20], layup="one-sided"))
    return out


@pytest.fixture(scope="session")
def builds() -> dict[str, laminate.Build]:
    """Builds of the shipped designs and of a tilted chain of unequal links."""
    tilted = laminate.design_from_mapping(chain_mapping([25, 30, 20], [20, 26, 14], angle=0.4, origin=(3, -7)))
    return {
        "three-link": laminate.build(laminate.load_design(DESIGNS / "three-link.toml")),
        "hinge-coupon": laminate.build(laminate.load_design(DESIGNS / "hinge-coupon.toml")),
        "chain-5": laminate.build(laminate.load_design(DESIGNS / "chain.py", n=5)),
        "tilted": laminate.build(tilted),
    }
