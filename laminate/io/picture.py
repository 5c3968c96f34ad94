"""``overview.png``: every layer's first-pass cuts and the release cut, side by side, to scale.

matplotlib is imported here only, drawing on an Agg canvas directly (no pyplot, no
display).  The picture is made to be fast at any size: each panel is a handful of
artists (one compound path for the device material, one line collection per kind
of cut), built from numpy arrays without a Python loop over vertices, and
identical layers share them.  What the picture cannot show is skipped, and said
in the figure: at the picture's resolution a contour smaller than half a pixel
would be a dot, so such contours are drawn as nothing (the cut files hold them).
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from laminate.geometry import Circle, Ring
from laminate.manufacture import Build, Cut

#: Layout in inches: space beside and below each panel, for its two-line title above
#: it, for the figure's title, and for the scale bar at the foot.
_SIDE, _BELOW, _ABOVE, _TITLE, _FOOT = 0.12, 0.12, 0.36, 0.42, 0.22
_PANEL = 3.2  # the longer side of a panel, inches


def _ring_segments(cuts: Sequence[Cut], min_size: float, circle_points: int = 48) -> tuple[list[np.ndarray], int]:
    """Closed polylines for cut contours (circles as ``circle_points``-gons); contours
    whose bounding box is under ``min_size`` mm are left out and counted."""
    lines: list[np.ndarray] = []
    skipped = 0
    unit = np.exp(1j * np.linspace(0.0, 2.0 * math.pi, circle_points + 1))
    for c in cuts:
        if isinstance(c, Circle):
            if c.diameter < min_size:
                skipped += 1
                continue
            z = complex(*c.center) + c.radius * unit
            lines.append(np.column_stack([z.real, z.imag]))
        elif isinstance(c, Ring):
            pts = np.asarray(c.points + c.points[:1])
            span = pts.max(axis=0) - pts.min(axis=0)
            if max(span) < min_size:
                skipped += 1
                continue
            lines.append(pts)
    return lines, skipped


def _geometry_path(geom: BaseGeometry):
    """One compound matplotlib path for every ring of ``geom`` (even-odd fill makes holes)."""
    from matplotlib.path import Path as MplPath

    rings = shapely.get_rings(shapely.get_parts(np.asarray([geom], dtype=object)))
    if len(rings) == 0:
        return None
    coords, idx = shapely.get_coordinates(rings, return_index=True)
    codes = np.full(len(coords), MplPath.LINETO, dtype=np.uint8)
    starts = np.r_[0, np.flatnonzero(np.diff(idx)) + 1]
    codes[starts] = MplPath.MOVETO
    codes[np.r_[starts[1:] - 1, len(coords) - 1]] = MplPath.CLOSEPOLY
    return MplPath(coords, codes)


def _nice_length(span: float) -> float:
    """A round length (1, 2 or 5 times a power of ten) near a fifth of ``span``."""
    raw = max(span / 5.0, 1e-9)
    p = 10.0 ** math.floor(math.log10(raw))
    return next(m * p for m in (1.0, 2.0, 5.0, 10.0) if m * p >= raw)


def overview_png(build: Build, dpi: int = 110) -> bytes:
    """A PNG of the layers (bottom first) and the release file, one panel each, all at one scale.

    Device material is shaded in its material's colour, cuts are red, alignment
    holes blue, the release cut dashed; bridges are green marks across hinge
    gaps and vertex reliefs dashed purple circles in the release panel.  All
    panels are drawn in one set of axes (millimetres, panels side by side) with a
    scale bar in place of tick marks: each extra axes costs more than its drawing.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection, PathCollection
    from matplotlib.figure import Figure
    from matplotlib.path import Path as MplPath

    panels = len(build.layers) + 1
    x0, y0, x1, y1 = build.sheet.bounds
    w, h = x1 - x0, y1 - y0
    scale = _PANEL / max(w, h)  # inches per mm, the same on every panel
    cell_w, cell_h = (_SIDE + _SIDE) / scale + w, (_ABOVE + _BELOW) / scale + h  # mm
    # Two to four panels a row, as many as keep the picture near 3:2 (the title needs two).
    cols = min(range(min(panels, 2), min(panels, 4) + 1),
               key=lambda n: abs(math.log(n * cell_w / (math.ceil(panels / n) * cell_h) / 1.5)))
    rows = math.ceil(panels / cols)
    fig_w, fig_h = cols * cell_w * scale, rows * cell_h * scale + _TITLE + _FOOT  # inches
    fig = Figure(figsize=(fig_w, fig_h), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_axis_off()
    ax.set_xlim(0.0, fig_w / scale)
    ax.set_ylim(0.0, fig_h / scale)
    # Half a pixel, in mm: anything smaller is not drawn.
    min_size = 0.5 / (dpi * scale)

    sheet_lines, _ = _ring_segments([build.sheet_cut], 0.0)
    align_lines, _ = _ring_segments(build.alignment_cuts, min_size)
    paths: dict[int, object] = {}
    segments: dict[int, tuple[list[np.ndarray], int]] = {}
    skipped_total = 0
    bridges = [b.geometry for b in build.bridges]
    bridge_path = _geometry_path(shapely.MultiPolygon(bridges)) if bridges else None
    relief_lines, _ = _ring_segments([Circle(r.center, r.diameter) for r in build.reliefs], 0.0)

    entries = [(f"{lb.index:02d} {lb.layer.name}\n{lb.layer.material.name}, {lb.layer.role}, "
                f"{lb.layer.thickness:g} mm", lb.device, lb.layer.material.color, lb.cuts, False,
                lb.layer.role != "flexible")
               for lb in build.layers]
    entries.append(("release cut\n(through the laminate)", build.device, "#cccccc", build.release_cuts, True, False))
    fills: dict[str, list] = {}
    lines_by: dict[tuple[str, str], list[np.ndarray]] = {}
    bridge_shapes: list = []

    def moved(path, dx: float, dy: float):
        return MplPath(path.vertices + (dx, dy), path.codes)

    for k, (title, device, color, cuts, dashed, bridged) in enumerate(entries):
        r, c = divmod(k, cols)
        # Panel origin: the sheet's lower-left corner goes here (mm in the figure).
        px = c * cell_w + _SIDE / scale
        py = (rows - 1 - r) * cell_h + (_BELOW + _FOOT) / scale
        dx, dy = px - x0, py - y0
        if id(device) not in paths:
            paths[id(device)] = _geometry_path(device)
        if paths[id(device)] is not None:
            fills.setdefault(color, []).append(moved(paths[id(device)], dx, dy))
        if id(cuts) not in segments:
            segments[id(cuts)] = _ring_segments(cuts, min_size)
        lines, skipped = segments[id(cuts)]
        skipped_total = max(skipped_total, skipped)
        shift = np.array([dx, dy])
        lines_by.setdefault(("red", "-"), []).extend(p + shift for p in sheet_lines)
        lines_by.setdefault(("blue", "-"), []).extend(p + shift for p in align_lines)
        lines_by.setdefault(("red", "--" if dashed else "-"), []).extend(p + shift for p in lines)
        if bridged and bridge_path is not None:
            bridge_shapes.append(moved(bridge_path, dx, dy))
        if dashed:
            lines_by.setdefault(("#6a1b9a", "--"), []).extend(p + shift for p in relief_lines)
        ax.text(px + 0.5 * w, py + h + 0.06 / scale, title, ha="center", va="bottom", fontsize=8)
    for color, ps in fills.items():
        ax.add_collection(PathCollection(ps, facecolors=color, edgecolors="none", alpha=0.85), autolim=False)
    for (color, ls), segs in lines_by.items():
        if segs:
            ax.add_collection(LineCollection(segs, colors=color, linewidths=0.8, linestyles=ls), autolim=False)

    if bridge_shapes:
        ax.add_collection(PathCollection(bridge_shapes, facecolors="#00c853", edgecolors="#00c853",
                                         linewidths=1.2), autolim=False)
    # A scale bar at the foot stands for the tick marks.
    bar = _nice_length(w)
    bx, by = _SIDE / scale, 0.5 * _FOOT / scale
    ax.add_collection(LineCollection([np.array([[bx, by], [bx + bar, by]])], colors="black", linewidths=1.5),
                      autolim=False)
    ax.text(bx + bar + 0.05 / scale, by, f"{bar:g} mm", ha="left", va="center", fontsize=7)

    note = f"{build.design.name}: first-pass cuts per layer and release (mm, all panels to one scale)"
    extras = []
    if build.bridges:
        extras.append(f"{len(build.bridges)} bridges (green), {len(build.reliefs)} vertex reliefs (purple)")
    if skipped_total:
        extras.append(f"{skipped_total} contours under half a pixel not drawn (they are in the cut files)")
    fig.text(0.5, 1.0 - 0.08 / fig_h, note + ("\n" + "; ".join(extras) if extras else ""), ha="center", va="top",
             fontsize=9 if not extras else 8)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()
