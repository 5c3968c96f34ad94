"""A PNG picture of preview solids, drawn offscreen (matplotlib's Agg canvas, no display).

Faces are filled in their material's colour, shaded by the angle to a fixed light,
and depth-sorted by matplotlib (a painter's algorithm: good enough for a preview,
not exact where thin layers cross).  The axes keep the part's true proportions.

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
import textwrap
from collections.abc import Collection, Sequence

import numpy as np

from laminate.io.mesh import Solid

#: The colour of colliding bodies in a picture.
HIGHLIGHT = np.array([0.86, 0.08, 0.08])


def _rgb(color: str) -> np.ndarray:
    c = color.lstrip("#")
    return np.array([int(c[i:i + 2], 16) / 255.0 for i in (0, 2, 4)])


def _by_body(solids: Sequence[Solid]) -> list[list[Solid]]:
    groups: dict[str, list[Solid]] = {}
    for s in solids:
        groups.setdefault(s.body, []).append(s)
    return list(groups.values())


def _surface(group: Sequence[Solid], floor: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The outer surface of one body (its layers united, so faces between layers
    vanish), in short triangles so depth sorting works, with each triangle's colour.

    Triangles are a 24th of the body's size, or ``floor`` (mm) where that is longer:
    in a picture of hundreds of bodies a 24th of one is a pixel or two, and only
    costs the sort."""
    import manifold3d

    parts = [s.manifold.as_original() for s in group]
    colour_of = {m.original_id(): _rgb(s.color) for m, s in zip(parts, group)}
    whole = parts[0] if len(parts) == 1 else manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add)
    if whole.is_empty():
        return np.zeros((0, 3, 3)), np.zeros((0, 3))
    lo, hi = np.array(whole.bounding_box()[:3]), np.array(whole.bounding_box()[3:])
    mesh = whole.refine_to_length(max(float(np.max(hi - lo)) / 24.0, floor)).to_mesh64()
    verts = np.asarray(mesh.vert_properties, dtype=float)[:, :3]
    faces = np.asarray(mesh.tri_verts, dtype=np.int64)
    colours = np.empty((len(faces), 3))
    runs = np.asarray(mesh.run_index) // 3
    for k, oid in enumerate(np.asarray(mesh.run_original_id)):
        colours[runs[k]:runs[k + 1]] = colour_of.get(int(oid), np.full(3, 0.6))
    return verts[faces], colours


def render_png(
    solids: Sequence[Solid],
    title: str | None = None,
    elevation: float = 28.0,
    azimuth: float = -60.0,
    size: tuple[float, float] = (8.0, 6.0),
    dpi: int = 120,
    highlight: Collection[str] = (),
    crop: bool = True,
) -> bytes:
    """A PNG of the solids seen from ``elevation`` / ``azimuth`` (degrees, matplotlib's convention).

    Bodies named in ``highlight`` (colliding ones) are drawn in red.  With ``crop`` the
    picture is cut to what is drawn (the part, its axes and title) plus a small margin.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = Figure(figsize=size, dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    ax.set_proj_type("ortho")
    light = np.array([-0.35, -0.45, 0.82])
    light /= np.linalg.norm(light)
    marked = set(highlight)
    surfaces = []
    boxes = np.array([s.manifold.bounding_box() for s in solids]).reshape(-1, 6)
    scene = float(np.max(boxes[:, 3:].max(axis=0) - boxes[:, :3].min(axis=0))) if len(boxes) else 0.0
    for group in _by_body(solids):
        tris_g, colours_g = _surface(group, scene / 96.0)
        if group[0].body in marked:
            colours_g = np.tile(HIGHLIGHT, (len(colours_g), 1))
        surfaces.append((tris_g, colours_g))
    surfaces = [x for x in surfaces if len(x[0])]
    if surfaces:
        tris = np.concatenate([x[0] for x in surfaces])
        colours = np.concatenate([x[1] for x in surfaces])
        pts = tris.reshape(-1, 3)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        span = np.maximum(hi - lo, 1e-3)
        # True proportions, with a floor on the height so a flat sheet stays visible.
        aspect = np.array([span[0], span[1], max(span[2], 0.04 * span.max())])
        normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
        lengths = np.linalg.norm(normals, axis=1)
        keep = lengths > 0.0
        normals = normals[keep] / lengths[keep, None]
        tris, colours = tris[keep], colours[keep]
        e, a = np.radians(elevation), np.radians(azimuth)
        eye_box = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        eye = eye_box * (aspect / span)  # the eye direction in mm space (normals scale inversely)
        front = normals @ eye > 0.0  # back faces are hidden behind front ones: drop them
        shade = 0.45 + 0.55 * np.abs(normals[front] @ light)
        fill = np.clip(shade[:, None] * colours[front], 0.0, 1.0)
        # Edges in the face colour hide the anti-aliasing seams between triangles.
        coll = Poly3DCollection(tris[front], facecolors=fill, edgecolors=fill, linewidths=0.3)
        ax.add_collection3d(coll)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], lo[2] + span[2])
        ax.set_box_aspect(tuple(aspect))
        ax.zaxis.set_major_locator(MaxNLocator(3))
        thin = span[2] < 0.1 * span.max()
        if thin:  # a flat sheet: tick labels would pile up on the short z axis
            ax.set_zticks([])
    else:
        thin = False
    ax.view_init(elev=elevation, azim=azimuth)
    ax.set_xlabel("x mm")
    ax.set_ylabel("y mm")
    ax.set_zlabel(f"{span[2]:.2f} mm thick" if thin else "z mm")
    if title:
        ax.set_title(textwrap.fill(title, 80), fontsize=10)
    if marked:
        fig.text(0.02, 0.02, "red: colliding bodies " + ", ".join(sorted(marked)), color=tuple(HIGHLIGHT), fontsize=9)
    if not crop:
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
        return buf.getvalue()
    return _cropped_png(fig, titled=bool(title))


def _squeeze(ink: np.ndarray, margin: int, gaps: int = 0) -> np.ndarray:
    """Indices to keep along one axis: every inked line, at most ``margin`` blank lines at
    either end, and ``2 margin`` in the ``gaps`` longest of the first three blank runs between
    (the band under a title; the part's own gaps stay, so its proportions do)."""
    keep = np.zeros(len(ink), dtype=bool)
    lines = np.flatnonzero(ink)
    if not len(lines):
        return np.arange(len(ink))
    keep[lines] = True
    keep[max(lines[0] - margin, 0):lines[0]] = True
    keep[lines[-1] + 1:lines[-1] + 1 + margin] = True
    runs = np.flatnonzero(np.diff(lines) > 1)
    keep[lines[0]:lines[-1]] = True
    first = runs[:3]  # the band under a title (one or a few lines): the longest of the first runs
    chosen = first[np.argsort(np.diff(lines)[first])[::-1][:gaps]] if gaps and len(first) else []
    for g in chosen:
        keep[lines[g] + 1:lines[g + 1]] = False
        a, b = lines[g] + 1, lines[g + 1]
        keep[a:a + margin] = True
        keep[max(b - margin, a):b] = True
    return np.flatnonzero(keep)


def _cropped_png(fig, margin: int = 12, titled: bool = False) -> bytes:
    """The drawn figure as PNG, cut to its inked pixels with small margins (blank bands
    inside, as between the title and the part, shrunk to two margins)."""
    from matplotlib.image import imsave

    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    ink = np.any(rgba[:, :, :3] < 250, axis=2)
    rows = _squeeze(ink.any(axis=1), margin, 1 if titled else 0)
    rgb = rgba[np.ix_(rows, _squeeze(ink.any(axis=0), margin))][:, :, :3]
    buf = io.BytesIO()
    imsave(buf, np.ascontiguousarray(rgb), format="png")
    return buf.getvalue()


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
