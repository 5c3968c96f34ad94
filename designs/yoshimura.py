"""A Yoshimura sheet: ``rows`` bands of isosceles triangles between horizontal creases.

``laminate build designs/yoshimura.py --param rows=4 --param cols=6`` builds one.  Each
band between the horizontal lines ``y = j * height`` is split by diagonal creases into
triangles of base ``width``; odd bands are shifted by half a base, so the diagonals
meet the horizontal lines at common vertices (the Yoshimura, or diamond, pattern), and
half triangles close the sheet's sides.  Every triangle with no edge on the sheet's
outline is an island that bridges hold in the first pass.  Folded, the sheet buckles
into a faceted cylinder (the horizontal creases mountains, the diagonals valleys).
"""

from __future__ import annotations

import laminate


def design(
    rows: int = 3,
    cols: int = 4,
    width: float = 30.0,
    height: float = 20.0,
    layup: str = "paper",
    range_deg: float = 180.0,
    margin: float = 10.0,
    supports: str = "bridges",
) -> laminate.Design:
    """``rows`` bands of ``cols`` triangles each (plus the half triangles at the sides).

    Parameters
    ----------
    width, height:
        A triangle's base along x and a band's height along y, mm.
    """
    for key, v in (("rows", rows), ("cols", cols)):
        if not (isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 200):
            raise laminate.DesignError(f"yoshimura: {key} = {v!r} must be a whole number in 1..200")
    if not (isinstance(width, (int, float)) and isinstance(height, (int, float)) and width > 0 and height > 0):
        raise laminate.DesignError(f"yoshimura: width = {width!r} and height = {height!r} mm must be positive")
    span = cols * width

    def line(j: int) -> list[float]:
        """x of the vertices on horizontal line j: apexes every base, offset on odd lines."""
        off = 0.5 * width if j % 2 else 0.0
        xs = [off + k * width for k in range(cols + 1) if 0.0 <= off + k * width <= span]
        return sorted({0.0, span, *xs})

    bodies, edges = [], {}
    mv: dict[str, int] = {}
    for j in range(rows):
        lo, hi = line(j), line(j + 1)
        y0, y1 = j * height, (j + 1) * height
        # Zip the two vertex rows into triangles, left to right.
        a = b = 0
        k = 0
        while a < len(lo) - 1 or b < len(hi) - 1:
            # Advance on the row whose next vertex is further left (ties: the lower row).
            if b >= len(hi) - 1 or (a < len(lo) - 1 and lo[a + 1] <= hi[b + 1]):
                tri = [(lo[a], y0), (lo[a + 1], y0), (hi[b], y1)]
                a += 1
            else:
                tri = [(lo[a], y0), (hi[b + 1], y1), (hi[b], y1)]
                b += 1
            name = f"t{j:03d}-{k:03d}"
            k += 1
            bodies.append({"name": name, "outline": [list(p) for p in tri]})
            for p, q in zip(tri, tri[1:] + tri[:1]):
                edges.setdefault(frozenset((p, q)), []).append(name)
    hinges = []
    for key, names in edges.items():
        if len(names) == 2:
            p, q = sorted(key)
            horizontal = p[1] == q[1]
            name = f"{names[0]}-{names[1]}"
            hinges.append({"name": name, "bodies": names, "range_deg": range_deg})
            mv[name] = -1 if horizontal else 1
    return laminate.design_from_mapping(
        {
            "name": f"yoshimura-{rows}x{cols}",
            "layup": layup,
            "sheet": {"margin": margin, "supports": supports},
            "bodies": bodies,
            "hinges": hinges,
            "notes": {"generator": "designs/yoshimura.py", "rows": rows, "cols": cols, "width_mm": width,
                      "height_mm": height, "mv": mv},
        },
        source="designs/yoshimura.py",
    )
