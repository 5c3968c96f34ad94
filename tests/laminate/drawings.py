"""Drawings of designs as other programs would save them: DXF (a LINE soup with jitter,
LWPOLYLINEs in inches), SVG in Origami Simulator's colours, FOLD."""

from __future__ import annotations

import random
from pathlib import Path

import ezdxf

from laminate.drawing import Drawing, drawing_of
from laminate.io import fold

_DXF_LAYER = {"outline": "OUTLINE", "hole": "HOLE", "rivet": "RIVET"}


def _hinge_layer(sense: str) -> str:
    return {"mountain": "MOUNTAIN", "valley": "VALLEY"}.get(sense, "HINGE")


def dxf_line_soup(drawing: Drawing, path: Path, jitter: float = 0.0, seed: int = 0) -> Path:
    """Every contour and hinge line as separate LINEs in shuffled order, ends moved
    by up to ``jitter`` mm each (what a CAD export with rounding looks like)."""
    rng = random.Random(seed)
    doc = ezdxf.new("R2000")
    doc.header["$INSUNITS"] = 4
    msp = doc.modelspace()

    def j(p):
        return (p[0] + rng.uniform(-jitter, jitter), p[1] + rng.uniform(-jitter, jitter))

    items = []
    for s in drawing.strokes:
        pts = list(s.points) + ([s.points[0]] if s.closed else [])
        layer = _hinge_layer(s.sense) if s.kind == "hinge" else _DXF_LAYER[s.kind]
        items += [(layer, a, b) for a, b in zip(pts, pts[1:])]
    rng.shuffle(items)
    for layer, a, b in items:
        if rng.random() < 0.5:
            a, b = b, a
        msp.add_line(j(a), j(b), dxfattribs={"layer": layer})
    for c in drawing.circles:
        msp.add_circle(c.center, c.diameter / 2, dxfattribs={"layer": _DXF_LAYER[c.kind]})
    for t in drawing.texts:
        msp.add_text(t.text, height=2.0, dxfattribs={"layer": "NAMES", "insert": t.position})
    doc.saveas(path)
    return path


def dxf_lwpolylines_in_inches(drawing: Drawing, path: Path) -> Path:
    """Closed LWPOLYLINE contours and hinge polylines in a drawing with $INSUNITS = 1 (in)."""
    doc = ezdxf.new("R2018")
    doc.header["$INSUNITS"] = 1
    msp = doc.modelspace()
    k = 1 / 25.4
    for s in drawing.strokes:
        layer = _hinge_layer(s.sense) if s.kind == "hinge" else _DXF_LAYER[s.kind]
        msp.add_lwpolyline([(x * k, y * k) for x, y in s.points], close=s.closed, dxfattribs={"layer": layer})
    for c in drawing.circles:
        msp.add_circle((c.center[0] * k, c.center[1] * k), c.diameter / 2 * k, dxfattribs={"layer": _DXF_LAYER[c.kind]})
    for t in drawing.texts:
        m = msp.add_mtext(t.text, dxfattribs={"layer": "0", "char_height": 0.1})
        m.dxf.insert = (t.position[0] * k, t.position[1] * k)
    doc.saveas(path)
    return path


def svg_drawing(drawing: Drawing, path: Path, layers: bool = False) -> Path:
    """An SVG in Origami Simulator's colours (or Inkscape layers), true size in mm,
    hinge ranges as stroke opacity."""
    xs = [p[0] for s in drawing.strokes for p in s.points]
    ys = [p[1] for s in drawing.strokes for p in s.points]
    x0, x1, y0, y1 = min(xs) - 5, max(xs) + 5, min(ys) - 5, max(ys) + 5
    w, h = x1 - x0, y1 - y0
    # User units are mm with y down: the point (x, y) mm is drawn at (x, -y).
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" xmlns:inkscape="http://www.inkscape.org/namespaces/inkscape" '
           f'width="{w!r}mm" height="{h!r}mm" viewBox="{x0!r} {-y1!r} {w!r} {h!r}">']
    colour = {"outline": "#000000", "hole": "#00ff00"}
    groups: dict[str, list[str]] = {}
    for s in drawing.strokes:
        d = "M " + " L ".join(f"{x!r} {-y!r}" for x, y in s.points) + (" Z" if s.closed else "")
        if s.kind == "hinge":
            c = {"mountain": "#ff0000"}.get(s.sense, "#0000ff")
            op = (s.range_deg or 180.0) / 180.0
            attrs = f'stroke="{c}" stroke-opacity="{op!r}"'
            layer = _hinge_layer(s.sense)
        else:
            attrs = f'stroke="{colour[s.kind]}"'
            layer = _DXF_LAYER[s.kind]
        groups.setdefault(layer, []).append(f'<path d="{d}" fill="none" {attrs}/>')
    for c in drawing.circles:
        layer = _DXF_LAYER[c.kind]
        groups.setdefault(layer, []).append(
            f'<circle cx="{c.center[0]!r}" cy="{-c.center[1]!r}" r="{c.diameter / 2!r}" fill="none" stroke="#000000"/>')
    for t in drawing.texts:
        groups.setdefault("NAMES", []).append(f'<text x="{t.position[0]!r}" y="{-t.position[1]!r}">{t.text}</text>')
    for layer, items in groups.items():
        if layers or layer in ("RIVET", "NAMES"):
            out.append(f'<g inkscape:groupmode="layer" inkscape:label="{layer}">')
            out += items
            out.append("</g>")
        else:
            out += items
    out.append("</svg>")
    path.write_text("\n".join(out), encoding="utf-8")
    return path


def fold_file(design, path: Path) -> Path:
    return fold.write(design, path)


def write_all(design, folder: Path) -> dict[str, Path]:
    """The design drawn in every way the round-trip tests read."""
    d = drawing_of(design)
    folder.mkdir(parents=True, exist_ok=True)
    return {
        "dxf-soup": dxf_line_soup(d, folder / f"{design.name}-soup.dxf", jitter=2e-4, seed=len(design.name)),
        "dxf-inches": dxf_lwpolylines_in_inches(d, folder / f"{design.name}-in.dxf"),
        "svg": svg_drawing(d, folder / f"{design.name}.svg"),
        "svg-layers": svg_drawing(d, folder / f"{design.name}-layers.svg", layers=True),
        "fold": fold_file(design, folder / f"{design.name}.fold"),
    }


