"""``overview.png``: every layer's first-pass cuts and the release cut, side by side, to scale.

Drawn with Pillow (``ImageDraw``), not matplotlib: importing matplotlib's figure
and Agg backend costs more than a whole build of a 100-link chain, and the
picture needs no axes.  It is drawn at twice its size and halved (antialiasing),
every geometry's pixel coordinates come from numpy in one go, identical layers
share them, and a scale bar stands for tick marks.  What the picture cannot show
is skipped and said in the picture: a contour smaller than half a pixel would be
a dot, so it is not drawn (the cut files hold it).

Colours: device material in its material's colour, first-pass cuts red,
alignment holes blue, the release cut dark red, bridges green, vertex reliefs
purple (release panel), engraved labels black.  Slits are open lines in the panels that
cut them (red in a first pass, dark red in the release); per-layer cuts and bodies on
some layers only show as each layer's own material and contours.

Layout: a panel's longer side is 3.2 inches, more for an elongated sheet (up to 7.5:
a 2 m chain's 40 mm sheet would be a sliver), one to four panels a row, each cell at
least as wide as its title; cut lines are no thicker than a fortieth of a panel's
shorter side, so dense cuts on a thin panel leave the material visible between them.
"""

from __future__ import annotations

import math
import struct
import zlib
from collections.abc import Sequence
from typing import Any

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from laminate.geometry import Circle, Ring
from laminate.manufacture.values import Build, Cut

#: Layout in inches: space beside and below each panel, for its two-line title
#: above it, for the figure's title, and for the scale bar at the foot.
_SIDE, _BELOW, _ABOVE, _TITLE, _FOOT = 0.12, 0.12, 0.36, 0.42, 0.22
_PANEL, _PANEL_MAX, _SHORT = 3.2, 7.5, 0.6  # a panel's longer side, its most, the shorter side sought (inches)
_CAP = 0.72  # cap height of the default font, as a share of its size (a label's height is its cap height)
_SS = 2  # supersampling factor
_RED, _BLUE, _DARK_RED, _GREEN, _PURPLE = "#e00000", "#0000d0", "#8b0000", "#00a040", "#6a1b9a"


def _nice_length(span: float) -> float:
    """A round length (1, 2 or 5 times a power of ten) near a fifth of ``span``."""
    raw = max(span / 5.0, 1e-9)
    p = 10.0 ** math.floor(math.log10(raw))
    return next(m * p for m in (1.0, 2.0, 5.0, 10.0) if m * p >= raw)


def _rings(geom: BaseGeometry, min_size: float = 0.0) -> tuple[list[tuple[np.ndarray, list[np.ndarray]]], int]:
    """Each polygon of ``geom`` as (exterior, holes) coordinate arrays, largest first,
    without the rings under ``min_size`` mm (counted; a polygon whose exterior is
    under it counts once, its holes with it).  Sizes and coordinates of every ring
    come from shapely's array functions in one go."""
    parts = shapely.get_parts(np.asarray([geom], dtype=object))
    parts = parts[(shapely.get_type_id(parts) == 3) & ~shapely.is_empty(parts)]
    parts = parts[np.argsort(-shapely.area(parts), kind="stable")]
    if len(parts) == 0:
        return [], 0
    rings, owner = shapely.get_rings(parts, return_index=True)  # each polygon's exterior, then its holes
    b = shapely.bounds(rings)
    small = (np.maximum(b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]) < min_size).tolist()
    ends = np.cumsum(shapely.get_num_coordinates(rings)).tolist()
    coords = shapely.get_coordinates(rings)
    starts = [0, *ends[:-1]]
    first = np.r_[True, owner[1:] != owner[:-1]].tolist()  # where each polygon's exterior is
    out: list[tuple[np.ndarray, list[np.ndarray]]] = []
    skipped = 0
    drop = False
    for k in range(len(rings)):
        if first[k]:
            drop = small[k]
            if drop:
                skipped += 1
            else:
                out.append((coords[starts[k]:ends[k]], []))
        elif not drop:
            if small[k]:
                skipped += 1
            else:
                out[-1][1].append(coords[starts[k]:ends[k]])
    return out, skipped


def _cut_lines(cuts: Sequence[Cut], min_size: float, circle_points: int = 48) -> tuple[list[np.ndarray], int]:
    """Closed polylines (mm) for cut contours, circles as polygons; contours whose
    bounding box is under ``min_size`` mm are left out and counted.

    Every circle's polygon is ``center + radius * unit`` in complex numbers, made for
    all circles in one numpy pass: the same products and sums, element by element, so
    the same floats as one circle at a time."""
    lines: list[np.ndarray | None] = []
    skipped = 0
    circles: list[tuple[int, Circle]] = []
    for c in cuts:
        if isinstance(c, Circle):
            if c.diameter < min_size:
                skipped += 1
                continue
            circles.append((len(lines), c))
            lines.append(None)  # filled below, in the order of the cuts
        elif isinstance(c, Ring):
            pts = np.asarray(c.points + c.points[:1])
            if float(np.max(pts.max(axis=0) - pts.min(axis=0))) < min_size:
                skipped += 1
                continue
            lines.append(pts)
    if circles:
        unit = np.exp(1j * np.linspace(0.0, 2.0 * math.pi, circle_points + 1))
        centers = np.asarray([complex(*c.center) for _, c in circles])
        radii = np.asarray([c.radius for _, c in circles])
        z = centers[:, None] + radii[:, None] * unit
        xy = np.stack([z.real, z.imag], axis=2)
        for (k, _), polyline in zip(circles, xy):
            lines[k] = polyline
    return lines, skipped  # type: ignore[return-value]


def overview_png(build: Build, dpi: int = 110) -> bytes:
    """A PNG of the layers (bottom first) and the release file, one panel each, all at one scale."""
    from PIL import Image, ImageColor, ImageDraw, ImageFont

    panels = len(build.layers) + 1
    x0, y0, x1, y1 = build.sheet.bounds
    w, h = x1 - x0, y1 - y0
    px_in = dpi * _SS  # drawing pixels per inch
    font = ImageFont.load_default(size=round(8 / 72 * px_in))
    big = ImageFont.load_default(size=round(9 / 72 * px_in))
    entries = [(f"{lb.index:02d} {lb.layer.name}\n{lb.layer.material.name}, {lb.layer.role}, "
                f"{lb.layer.thickness:g} mm", lb.device, lb.layer.material.color, lb.cuts, lb.labels, False,
                lb.layer.role != "flexible", lb.slits)
               for lb in build.layers]
    entries.append(("release cut\n(through the laminate)", build.device, "#cccccc", build.release_cuts,
                    build.release_labels, True, False, build.release_slits))
    note = f"{build.design.name}: first-pass cuts per layer and release (mm, all panels to one scale)"
    extras = []
    if build.bridges:
        extras.append(f"{_count(len(build.bridges), 'bridge')} (green), "
                      f"{_count(len(build.reliefs), 'vertex relief')} (purple)")
    if build.slits:
        cut_by = sum(1 for sl in build.slits if not sl.layers)
        extras.append(f"{_count(len(build.slits), 'slit')} (open cuts: {cut_by} by the release, "
                      f"{len(build.slits) - cut_by} in first passes)")

    def text_width(text: str, f: Any) -> float:  # inches
        return max(f.getbbox(line)[2] for line in text.split("\n")) / px_in

    longer = min(_PANEL_MAX, max(_PANEL, _SHORT * max(w, h) / max(min(w, h), 1e-9)))
    scale = longer / max(w, h)  # inches per mm, the same on every panel
    titles_w = max(text_width(e[0], font) for e in entries) + 0.1  # a gap between neighbours' titles
    cell_w, cell_h = max(2 * _SIDE + w * scale, titles_w), _ABOVE + _BELOW + h * scale  # inches
    # One to four panels a row, as many as keep the picture near 3:2.
    cols = min(range(1, min(panels, 4) + 1),
               key=lambda n: abs(math.log(n * cell_w / (math.ceil(panels / n) * cell_h + _TITLE) / 1.5)))
    rows = math.ceil(panels / cols)
    fig_w = max(cols * cell_w, text_width(note, big) + 0.2)
    width, height = round(fig_w * px_in), round((rows * cell_h + _TITLE + _FOOT) * px_in)
    k = scale * px_in  # drawing pixels per mm
    min_size = 0.5 / (dpi * scale)  # half an output pixel, mm
    img = Image.new("RGB", (width, height), "white")
    draw = ImageDraw.Draw(img)
    pad = 0.5 * (fig_w - cols * cell_w)  # the cells centred under a title wider than they are

    # Pixel coordinates: the panel origin (ox, oy) in pixels is the sheet's lower-left
    # corner; y grows downwards.  Each group of rings is stacked and scaled once (one
    # numpy pass, sliced per ring: a numpy round trip per ring cost more than drawing
    # it) and only moved per panel; a flat [x0, y0, x1, y1, ...] list is what ImageDraw
    # reads fastest.
    stacks: dict[int, tuple[Sequence[np.ndarray], np.ndarray, list[int]]] = {}

    def all_px(rings: Sequence[np.ndarray], ox: float, oy: float) -> list[list[float]]:
        if not rings:
            return []
        hit = stacks.get(id(rings))
        if hit is None or hit[0] is not rings:  # (the group is kept, so its id stays its own)
            ends = np.cumsum([2 * len(r) for r in rings]).tolist()
            hit = stacks[id(rings)] = (rings, np.concatenate(rings) * (k, -k), ends)
        _, scaled, ends = hit
        flat = (scaled + (ox - x0 * k, oy + y0 * k)).ravel().tolist()
        return [flat[a:b] for a, b in zip([0, *ends[:-1]], ends)]

    # Colours resolved once, as ImageDraw resolves a colour name at every call.
    ink: dict[str, tuple[int, ...]] = {}

    def colour(name: str) -> tuple[int, ...]:
        if name not in ink:
            ink[name] = ImageColor.getcolor(name, img.mode)  # type: ignore[assignment]
        return ink[name]

    fills: dict[int, tuple[list, int, list[np.ndarray]]] = {}
    lines: dict[int, tuple[list[np.ndarray], int]] = {}
    sheet_lines, _ = _cut_lines([build.sheet_cut], 0.0)
    align_lines, _ = _cut_lines(build.alignment_cuts, min_size)
    relief_lines, _ = _cut_lines([Circle(r.center, r.diameter) for r in build.reliefs], 0.0)
    bridge_rings = _rings(shapely.MultiPolygon([b.geometry for b in build.bridges]))[0] if build.bridges else []
    bridge_outlines = [exterior for exterior, _ in bridge_rings]
    lw = max(1, min(round(0.8 / 72 * px_in), round(min(w, h) * k / 40)))
    skipped_total = 0
    fonts: dict[int, Any] = {}
    small_labels = 0

    slit_lines: dict[int, list[np.ndarray]] = {}  # open paths, drawn where a panel has any
    for n, (title, device, color, cuts, labels, release, bridged, slits) in enumerate(entries):
        r, c = divmod(n, cols)
        ox = (pad + c * cell_w + 0.5 * (cell_w - w * scale)) * px_in
        oy = (_TITLE + r * cell_h + _ABOVE + h * scale) * px_in
        if id(device) not in fills:
            found, small = _rings(device, min_size)
            # Each polygon, then its holes in white: the order the fill needs.
            fills[id(device)] = (found, small, [ring for exterior, holes in found for ring in (exterior, *holes)])
        rings, small, order = fills[id(device)]
        skipped_total = max(skipped_total, small)
        white = [colour(name) for exterior, holes in rings for name in (color, *["white"] * len(holes))]
        for xy, fill in zip(all_px(order, ox, oy), white):
            draw.polygon(xy, fill=fill)
        if id(cuts) not in lines:
            lines[id(cuts)] = _cut_lines(cuts, min_size)
        cut_lines, skipped = lines[id(cuts)]
        skipped_total = max(skipped_total, skipped + small)
        for group, name in ((sheet_lines, _RED), (align_lines, _BLUE), (cut_lines, _DARK_RED if release else _RED)):
            for xy in all_px(group, ox, oy):
                draw.line(xy, fill=colour(name), width=lw)
        if slits:
            if id(slits) not in slit_lines:
                slit_lines[id(slits)] = [np.asarray(sl.points, dtype=float) for sl in slits]
            for xy in all_px(slit_lines[id(slits)], ox, oy):
                draw.line(xy, fill=colour(_DARK_RED if release else _RED), width=lw)
        if bridged:
            for xy in all_px(bridge_outlines, ox, oy):
                draw.polygon(xy, fill=colour(_GREEN), outline=colour(_GREEN), width=lw)
        if release:
            for xy in all_px(relief_lines, ox, oy):
                draw.line(xy, fill=colour(_PURPLE), width=lw)
        for label in labels:  # engraved text, its cap height to scale (under 3 output pixels: counted)
            size = round(label.height * k / _CAP)
            if size < 3 * _SS:
                small_labels += 1
                continue
            if size not in fonts:
                fonts[size] = ImageFont.load_default(size=size)
            lx, ly = label.position
            draw.text((ox + (lx - x0) * k, oy - (ly - y0) * k), label.text, fill="black", font=fonts[size],
                      anchor="ls")
        draw.multiline_text((ox + 0.5 * w * k, oy - h * k - 0.06 * px_in), title, fill="black", font=font,
                            anchor="md", align="center")

    if small_labels:
        extras.append(f"{_count(small_labels, 'label')} too small to read here not drawn")
    if skipped_total:
        extras.append(f"{skipped_total} contours under half a pixel not drawn (they are in the cut files)")
    draw.multiline_text((0.5 * width, 0.08 * px_in), note + ("\n" + "; ".join(extras) if extras else ""),
                        fill="black", font=big, anchor="ma", align="center")
    # A scale bar at the foot stands for tick marks.
    bar = _nice_length(w)
    bx, by = _SIDE * px_in, height - 0.5 * _FOOT * px_in
    draw.line([(bx, by), (bx + bar * k, by)], fill="black", width=2 * lw)
    draw.text((bx + bar * k + 0.05 * px_in, by), f"{bar:g} mm", fill="black", font=font, anchor="lm")

    return png_bytes(img.reduce(_SS), dpi)


def _count(n: int, word: str) -> str:
    """``1 bridge``, ``2 bridges``."""
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_bytes(img: Any, dpi: int, compress_level: int = 1) -> bytes:
    """An RGB Pillow image as PNG bytes: the very file ``img.save(buf, format="PNG",
    dpi=(dpi, dpi), compress_level=compress_level)`` writes (a test holds them equal).

    Pillow encodes the pixels (its PNG "zip" encoder: row filters and deflate, in the
    blocks its writer puts one per IDAT chunk); the four chunks around them are framed
    here, because ``Image.save`` first loads the BMP, GIF, JPEG and PPM plugins as well
    (``Image.preinit``), about 10 ms of every ``laminate build``.
    """
    if img.mode != "RGB":
        raise ValueError(f"png_bytes: an RGB image, not {img.mode}")
    width, height = img.size
    data = img.tobytes("zip", "RGB", False, compress_level, -1, b"")
    block = max(65536, 4 * width)  # the writer's buffer (PIL.ImageFile.MAXBLOCK, or a row of 4-byte pixels)
    per_m = int(dpi / 0.0254 + 0.5)
    return b"".join([
        b"\x89PNG\r\n\x1a\n",
        _chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)),  # 8-bit RGB, no interlace
        _chunk(b"pHYs", struct.pack(">IIB", per_m, per_m, 1)),  # pixels per metre
        *(_chunk(b"IDAT", data[a:a + block]) for a in range(0, max(len(data), 1), block)),
        _chunk(b"IEND", b""),
    ])
