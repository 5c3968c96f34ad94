"""PNG pictures: preview solids drawn offscreen (a numpy depth buffer and Pillow), and the
map of a workspace sweep (matplotlib's Agg canvas, no display).

:func:`render_png` projects the solids orthographically, keeps the faces towards the
eye, rasterises them through a depth buffer (:mod:`laminate.io.raster`: the nearest face
wins each pixel, exactly, at any number of triangles) at twice the picture's size and
reduces it, which smooths the edges.  Faces are filled in their material's colour,
shaded by the angle to a fixed light, and outlined where the surface folds or one body
meets another.  Beside the part: an axis triad, a scale bar and the title, laid out in
bands of their own so that no label runs into another; the picture keeps the part's
true proportions, and a flat sheet is seen from higher up than a folded one.

>>> from laminate.design.parse import design_from_mapping
>>> from laminate.manufacture.process import build
>>> from laminate.io.mesh import flat_solids
>>> d = design_from_mapping({"name": "one", "layup": "paper",
...     "bodies": [{"name": "a", "outline": [[0, 0], [10, 0], [10, 10], [0, 10]]}]})
>>> render_png(flat_solids(build(d)), dpi=40)[:8] == b"\\x89PNG\\r\\n\\x1a\\n"
True
"""

from __future__ import annotations

import io
import math
import textwrap
from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np

from laminate.io.mesh import Solid
from laminate.io.raster import rasterize, view_axes

#: The colour of colliding bodies in a picture.
HIGHLIGHT = np.array([0.86, 0.08, 0.08])
BACKGROUND = (255, 255, 255)
_INK = (40, 40, 40)
_SUPERSAMPLE = 2
_LIGHT = np.array([-0.35, -0.45, 0.82]) / np.linalg.norm([-0.35, -0.45, 0.82])


def _rgb(color: str) -> np.ndarray:
    c = color.lstrip("#")
    return np.array([int(c[i:i + 2], 16) / 255.0 for i in (0, 2, 4)])


@dataclass(frozen=True, slots=True)
class _Faces:
    """The faces towards the eye, projected: screen corners (n, 3, 2: along ``right`` and
    ``up``, mm), depths (n, 3: along ``-eye``, mm), unit normals (n, 3), colours (n, 3)
    and body indices (n,); their box on the screen, and every vertex's in the world."""

    xy: np.ndarray
    depth: np.ndarray
    normals: np.ndarray
    colours: np.ndarray
    bodies: np.ndarray
    screen: tuple[float, float, float, float]
    world: np.ndarray


def _faces(solids: Sequence[Solid], marked: Collection[str], right: np.ndarray, up: np.ndarray,
           eye: np.ndarray) -> _Faces:
    """Every solid's faces towards the eye, solid by solid (a closed solid's back faces lie
    behind its front ones), in single precision: a sheet of hundreds of panels has
    hundreds of thousands of triangles, and a picture needs no more."""
    xy, depth, normals, colours, bodies = [], [], [], [], []
    index: dict[str, int] = {}
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    view = np.stack([right, up, eye], axis=1)  # world -> (screen x, screen y, towards the eye)
    batch: list[tuple[np.ndarray, np.ndarray, np.ndarray, int]] = []
    size = 0
    rgb: dict[str, np.ndarray] = {}  # each material's colour parsed once, not once per solid
    box = [np.full(2, np.inf), np.full(2, -np.inf)]  # the silhouette's, batch by batch

    def flush() -> None:
        # A batch of solids at once: per-solid array calls cost more than their work.
        nonlocal lo, hi
        counts = np.cumsum([0] + [len(v) for v, _, _, _ in batch[:-1]])
        verts = np.concatenate([v for v, _, _, _ in batch])
        faces = np.concatenate([f + c for (_, f, _, _), c in zip(batch, counts)])
        colour = np.concatenate([np.broadcast_to(col, (len(f), 3)) for _, f, col, _ in batch])
        body = np.concatenate([np.full(len(f), b, dtype=np.int32) for _, f, _, b in batch])
        lo, hi = np.minimum(lo, verts.min(axis=0)), np.maximum(hi, verts.max(axis=0))
        p = verts[faces]
        e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
        n = np.stack([e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1], e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2],
                      e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]], axis=1)
        length = np.sqrt(np.einsum("ij,ij->i", n, n))
        keep = (length > 0.0) & (n @ eye > 0.0)
        v = (verts @ view).astype(np.float32)[faces[keep]]  # (m, 3, 3)
        if len(v):
            flat2 = v[..., :2].reshape(-1, 2)
            box[0], box[1] = np.minimum(box[0], flat2.min(axis=0)), np.maximum(box[1], flat2.max(axis=0))
        xy.append(v[..., :2])
        depth.append(-v[..., 2])
        normals.append((n[keep] / length[keep, None]).astype(np.float32))
        colours.append(colour[keep])
        bodies.append(body[keep])
        batch.clear()

    for s in solids:
        mesh = s.manifold.to_mesh64()
        faces = np.asarray(mesh.tri_verts, dtype=np.int64)
        if not len(faces):
            continue
        if s.body in marked:
            colour = HIGHLIGHT.astype(np.float32)
        else:
            colour = rgb.get(s.color)
            if colour is None:
                colour = rgb[s.color] = _rgb(s.color).astype(np.float32)
        batch.append((np.asarray(mesh.vert_properties, dtype=float)[:, :3], faces, colour,
                      index.setdefault(s.body, len(index))))
        size += len(faces)
        if size >= 100_000:
            flush()
            size = 0
    if batch:
        flush()
    if not xy:
        return _Faces(np.zeros((0, 3, 2), np.float32), np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32),
                      np.zeros((0, 3), np.float32), np.zeros(0, np.int32), (0.0, 0.0, 0.0, 0.0), np.zeros((2, 3)))
    xy_all = np.concatenate(xy)
    lo2, hi2 = box
    if not np.all(np.isfinite(lo2)):  # no face towards the eye
        lo2 = hi2 = np.zeros(2)
    return _Faces(xy_all, np.concatenate(depth), np.concatenate(normals), np.concatenate(colours),
                  np.concatenate(bodies), (float(lo2[0]), float(hi2[0]), float(lo2[1]), float(hi2[1])),
                  np.stack([lo, hi]))


def _font(px: float):
    from PIL import ImageFont

    return ImageFont.load_default(size=max(8, int(round(px))))


def _nice(length: float) -> float:
    """The largest of 1, 2, 5 times a power of ten not above ``length``."""
    if length <= 0:
        return 0.0
    p = 10.0 ** math.floor(math.log10(length))
    return max(m * p for m in (1.0, 2.0, 5.0) if m * p <= length)


def _shade(ids: np.ndarray, lut: np.ndarray, normals: np.ndarray, bodies: np.ndarray) -> np.ndarray:
    """The picture (h, w, 4 uint8: RGB and a pad byte) of a triangle-id buffer: each face
    shaded by the light, outlined where the next pixel shows another body, a face turned
    by more than 20 degrees, or nothing.  ``lut`` is :func:`_palette`'s."""
    none = len(bodies)  # the palette's row for no face; outlined colours follow, none + 1 rows on
    safe = np.where(ids >= 0, ids, none)
    # Outlines: compare each pixel with its right and lower neighbours where their faces
    # differ at all (a few per cent of the pixels), and mark both sides.
    body = np.append(bodies, -1)
    nrm = np.vstack([normals, np.zeros(3, dtype=normals.dtype)])
    edge = np.zeros(ids.shape, dtype=np.int32)
    cos = math.cos(math.radians(20.0))
    for first, second in (((slice(None), slice(None, -1)), (slice(None), slice(1, None))),
                          ((slice(None, -1), slice(None)), (slice(1, None), slice(None)))):
        a, b = safe[first], safe[second]
        r, c = np.nonzero(a != b)
        ta, tb = a[r, c], b[r, c]
        differ = (body[ta] != body[tb]) | (np.einsum("ij,ij->i", nrm[ta], nrm[tb]) < cos)
        r, c, ta, tb = r[differ], c[differ], ta[differ], tb[differ]
        ea, eb = edge[first], edge[second]  # views into edge
        ea[r[ta != none], c[ta != none]] = none + 1
        eb[r[tb != none], c[tb != none]] = none + 1
    return lut[safe + edge].view(np.uint8).reshape(*ids.shape, 4)


def _palette(colours: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Every face's shaded colour, the background, then the same darkened for outlines,
    as packed RGBX words (one gather per pixel draws the picture)."""
    shade = 0.45 + 0.55 * np.abs(normals @ _LIGHT)
    rgb = np.vstack([np.clip(shade[:, None] * colours * 255.0, 0.0, 255.0), np.asarray(BACKGROUND, dtype=float)])
    rgb = rgb.astype(np.uint8)
    rgb = np.vstack([rgb, (rgb * 0.55).astype(np.uint8)])
    packed = np.zeros((len(rgb), 4), dtype=np.uint8)
    packed[:, :3] = rgb
    return packed.view(np.uint32).reshape(-1)


def _draw_bands(canvas, xy: np.ndarray, faces: _Faces, width: int, height: int, k: int, band: int = 256) -> None:
    """Rasterise, shade and reduce the picture a band of rows at a time (its buffers a few
    MB whatever the picture), each band with ``k`` rows more either side than it keeps,
    so the outlines between two bands are drawn as within one."""
    from PIL import Image

    ys = xy[..., 1]
    lo, hi = ys.min(axis=1), ys.max(axis=1)
    lut = _palette(faces.colours, faces.normals)
    for top in range(0, height, band):
        a, b = max(top - k, 0), min(top + band + k, height)
        near = np.flatnonzero((hi >= a) & (lo < b))
        if not len(near):
            continue
        part = xy[near].copy()
        part[..., 1] -= a
        ids, _ = rasterize(part, faces.depth[near], width, b - a)
        ids = np.where(ids >= 0, near[np.maximum(ids, 0)], -1).astype(np.int32)  # back to every face's index
        pixels = _shade(ids, lut, faces.normals, faces.bodies)[top - a: top - a + min(band, height - top)]
        if pixels.shape[0] % k:
            pixels = pixels[: pixels.shape[0] - pixels.shape[0] % k]
        pixels = np.ascontiguousarray(pixels)
        rows, cols = pixels.shape[:2]
        image = Image.frombuffer("RGB", (cols, rows), pixels, "raw", "RGBX", 0, 1)
        canvas.paste(image.reduce(k), (0, top // k))


def render_png(
    solids: Sequence[Solid],
    title: str | None = None,
    elevation: float | None = None,
    azimuth: float = -60.0,
    size: tuple[float, float] = (8.0, 6.0),
    dpi: int = 120,
    highlight: Collection[str] = (),
    crop: bool = True,
) -> bytes:
    """A PNG of the solids seen from ``elevation`` / ``azimuth`` (degrees, matplotlib's
    convention; ``elevation`` None: 28 for a folded part, 55 for a flat sheet, whose
    thickness is a sliver beside its size), on a canvas of ``size`` inches at ``dpi``.

    Bodies named in ``highlight`` (colliding ones) are drawn in red and named under the
    part.  With ``crop`` the picture is cut to what is drawn plus a small margin.
    """
    from PIL import Image, ImageDraw

    width, height = max(int(size[0] * dpi), 64), max(int(size[1] * dpi), 64)
    scale_px = dpi / 120.0  # type sizes and margins follow the resolution
    marked = set(highlight)
    # The elevation follows the part's shape, so the box comes first (it is cheap).
    boxes = np.array([s.manifold.bounding_box() for s in solids]).reshape(-1, 6)
    span = (boxes[:, 3:].max(axis=0) - boxes[:, :3].min(axis=0)) if len(boxes) else np.zeros(3)
    flat = len(boxes) > 0 and span[2] < 0.1 * max(float(span.max()), 1e-9)
    elev = (55.0 if flat else 28.0) if elevation is None else elevation
    right, up, eye = view_axes(elev, azimuth)
    faces = _faces(solids, marked, right, up, eye)
    drawn = len(faces.bodies) > 0
    if drawn:
        span = faces.world[1] - faces.world[0]

    title_font, small = _font(15 * scale_px), _font(12 * scale_px)
    lines = textwrap.wrap(title, 80) if title else []
    line_h = int(20 * scale_px)
    top = int(12 * scale_px) + line_h * len(lines) + (int(8 * scale_px) if lines else 0)
    notes = ["red: colliding bodies " + ", ".join(sorted(marked))] if marked else []
    bottom = int(70 * scale_px) + line_h * len(notes)
    margin = int(16 * scale_px)
    canvas = Image.new("RGB", (width, height), BACKGROUND)
    box_w, box_h = width - 2 * margin, max(height - top - bottom, 16)

    mm_per_px = 1.0
    if drawn:
        x0, x1, y0, y1 = faces.screen
        fit = min(box_w / max(x1 - x0, 1e-9), box_h / max(y1 - y0, 1e-9))
        mm_per_px = 1.0 / fit
        ox = margin + 0.5 * (box_w - fit * (x1 - x0))
        oy = top + 0.5 * (box_h - fit * (y1 - y0))
        k = _SUPERSAMPLE
        xy = np.empty(faces.xy.shape, dtype=np.float32)
        xy[..., 0] = (ox + fit * (faces.xy[..., 0] - x0)) * k
        xy[..., 1] = (oy + fit * (y1 - faces.xy[..., 1])) * k
        _draw_bands(canvas, xy, faces, width * k, height * k, k)
    draw = ImageDraw.Draw(canvas)
    for i, line in enumerate(lines):
        tw = draw.textlength(line, font=title_font)
        draw.text(((width - tw) / 2, int(10 * scale_px) + i * line_h), line, fill=_INK, font=title_font)
    base = height - bottom + int(18 * scale_px)
    _triad(draw, (margin + int(24 * scale_px), base + int(26 * scale_px)), right, up, 34 * scale_px, small)
    if drawn:
        _scale_bar(draw, (width - margin, base + int(30 * scale_px)), mm_per_px, width / 5.0, small, scale_px)
        size_text = "box " + " x ".join(f"{v:.4g}" for v in span) + " mm (x, y, z)"
        draw.text((margin + int(90 * scale_px), base + int(18 * scale_px)), size_text, fill=_INK, font=small)
    for i, note in enumerate(notes):
        draw.text((margin, height - bottom + int(64 * scale_px) + i * line_h), note,
                  fill=tuple(int(255 * c) for c in HIGHLIGHT), font=small)
    if crop:
        canvas = _crop(canvas, int(12 * scale_px))
    buf = io.BytesIO()
    canvas.save(buf, format="PNG", optimize=False, compress_level=6)
    return buf.getvalue()


def _triad(draw, origin: tuple[int, int], right: np.ndarray, up: np.ndarray, length: float, font) -> None:
    """The world axes x, y, z as seen, labelled at their tips."""
    ox, oy = origin
    for axis, name in zip(np.eye(3), "xyz"):
        dx, dy = float(axis @ right), -float(axis @ up)
        if math.hypot(dx, dy) < 0.15:  # an axis towards the eye: a dot, its label beside it
            dx, dy = 0.0, 0.0
        tip = (ox + length * dx, oy + length * dy)
        draw.line([(ox, oy), tip], fill=_INK, width=2)
        norm = math.hypot(dx, dy)
        # The label beyond the tip, centred on the axis's line (its box is about a font's size).
        bx0, by0, bx1, by1 = draw.textbbox((0, 0), name, font=font)
        reach = 0.5 * max(bx1 - bx0, by1 - by0) + 3
        cx = tip[0] + (reach * dx / norm if norm else reach)
        cy = tip[1] + (reach * dy / norm if norm else -reach)
        draw.text((cx - 0.5 * (bx0 + bx1), cy - 0.5 * (by0 + by1)), name, fill=_INK, font=font)


def _scale_bar(draw, end: tuple[int, int], mm_per_px: float, most_px: float, font, scale_px: float) -> None:
    """A bar of a round length (mm) ending at ``end`` (its right end), its length above it."""
    length = _nice(most_px * mm_per_px)
    if length <= 0:
        return
    px = length / mm_per_px
    x1, y = end
    x0 = x1 - px
    tick = 5 * scale_px
    draw.line([(x0, y), (x1, y)], fill=_INK, width=2)
    draw.line([(x0, y - tick), (x0, y + tick)], fill=_INK, width=2)
    draw.line([(x1, y - tick), (x1, y + tick)], fill=_INK, width=2)
    label = f"{length:g} mm"
    tw = draw.textlength(label, font=font)
    draw.text((x0 + (px - tw) / 2, y - tick - 18 * scale_px), label, fill=_INK, font=font)


def _crop(image, margin: int):
    """``image`` cut to its inked pixels plus ``margin`` on every side."""
    arr = np.asarray(image)
    ink = np.any(arr < 250, axis=2)
    rows, cols = np.flatnonzero(ink.any(axis=1)), np.flatnonzero(ink.any(axis=0))
    if not len(rows):
        return image
    h, w = ink.shape
    return image.crop((max(int(cols[0]) - margin, 0), max(int(rows[0]) - margin, 0),
                       min(int(cols[-1]) + 1 + margin, w), min(int(rows[-1]) + 1 + margin, h)))


def sweep_png(
    grid: Sequence[tuple[float, float]],
    hits: Sequence[tuple[float, float, str]],
    title: str | None = None,
    dpi: int = 110,
) -> bytes:
    """A map of a workspace sweep: every pose of ``grid`` (theta1, theta2 in degrees) as a
    dot, and the poses in ``hits`` (theta1, theta2, what collides) marked by what collides."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 5.4), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    g = np.asarray(grid, dtype=float).reshape(-1, 2)
    hit_poses = {(t1, t2) for t1, t2, _ in hits}
    clear = np.array([p for p in g if (p[0], p[1]) not in hit_poses]).reshape(-1, 2)
    ax.scatter(clear[:, 0], clear[:, 1], s=14, c="#4a9c5d", label=f"clear ({len(clear)})")
    kinds = sorted({what for _, _, what in hits})
    markers = "x+1234|_"  # line markers, so several pairs at one pose stay visible
    for k, what in enumerate(kinds):
        pts = np.array([(t1, t2) for t1, t2, w in hits if w == what]).reshape(-1, 2)
        ax.scatter(pts[:, 0], pts[:, 1], s=70, marker=markers[k % len(markers)], color=f"C{(k + 3) % 10}",
                   linewidths=1.5, label=f"{what} ({len(pts)})")
    ax.set_xlabel("theta1 deg")
    ax.set_ylabel("theta2 deg")
    ax.set_aspect("equal")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2)
    if title:
        ax.set_title(textwrap.fill(title, 70), fontsize=10)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    return buf.getvalue()
