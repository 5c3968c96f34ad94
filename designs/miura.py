"""A Miura-ori sheet: ``rows`` x ``cols`` parallelogram panels, every panel hinged to
each neighbour.

``laminate build designs/miura.py --param rows=10 --param cols=10`` builds one; every
interior panel is enclosed by hinges on all four sides, so the build holds it with
bridges during the first pass and frees it with vertex reliefs at release.

Crease pattern (flat, mm): vertex ``(i, j)`` (``i`` along x, ``j`` along y) lies at
``(i * a * sin(angle), j * b + (i % 2) * a * cos(angle))``.  The lines ``x = i * a sin``
are straight creases; the lines of constant ``j`` zig-zag.  Every panel is a
parallelogram with sides ``a`` (the zig-zag edge) and ``b`` (the straight edge) and
sector angle ``angle`` between them, mirrored in every other column.

Mountain and valley are the standard Miura assignment: the zig-zag creases
alternate from one ``j`` line to the next, and along a straight crease the sign
flips at every vertex (at each vertex the odd crease out, by Maekawa, is the
straight segment between the two sectors of ``angle``).  The notes carry each
hinge's sign (``notes.mv``: +1 valley, a positive fold in ``--fold``) and the
parameters, so a fold solver or a test can pose the sheet.

Rigid folding has one degree of freedom; the closed form (derived from the
vertex's symmetry) is ``tan(rho_s / 2) = cos(angle) * tan(rho_z / 2)`` between the
fold ``rho_s`` of the straight creases and ``rho_z`` of the zig-zag ones.
"""

from __future__ import annotations

import math

import laminate


#: A hinge's fold sign as its sense: +1 (a positive `--fold`) folds it as a valley.
SENSE = {1: "valley", -1: "mountain"}

def vertex(i: int, j: int, a: float, b: float, angle: float) -> tuple[float, float]:
    """Flat position of crease vertex ``(i, j)`` (``angle`` in radians), mm."""
    return (i * a * math.sin(angle), j * b + (i % 2) * a * math.cos(angle))


def straight_fold(zigzag_fold: float, angle: float) -> float:
    """The straight creases' fold (rad) when the zig-zag ones fold ``zigzag_fold``
    (rad), for sector angle ``angle`` (rad): ``tan(rho_s/2) = cos(angle) tan(rho_z/2)``."""
    return 2.0 * math.atan(math.cos(angle) * math.tan(0.5 * zigzag_fold))


def panel_name(i: int, j: int) -> str:
    """The body name of the panel in column ``i``, row ``j``."""
    return f"p{j:03d}-{i:03d}"


def design(
    rows: int = 4,
    cols: int = 4,
    a: float = 20.0,
    b: float = 20.0,
    angle_deg: float = 60.0,
    layup: str = "paper",
    range_deg: float = 180.0,
    margin: float = 10.0,
    supports: str = "bridges",
) -> laminate.Design:
    """A Miura-ori sheet of ``rows`` x ``cols`` panels.

    Parameters
    ----------
    rows, cols:
        Panels along y (straight creases) and x (zig-zag).
    a, b:
        Panel sides, mm: ``a`` along the zig-zag, ``b`` along the straight creases.
    angle_deg:
        Sector angle between the two sides, degrees, in (0, 90].
    """
    for key, v in (("rows", rows), ("cols", cols)):
        if not (isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 200):
            raise laminate.DesignError(f"miura: {key} = {v!r} must be a whole number in 1..200")
    if not (isinstance(a, (int, float)) and isinstance(b, (int, float)) and a > 0 and b > 0):
        raise laminate.DesignError(f"miura: panel sides a = {a!r} and b = {b!r} mm must be positive numbers")
    if not (isinstance(angle_deg, (int, float)) and 0.0 < angle_deg <= 90.0):
        raise laminate.DesignError(f"miura: angle_deg = {angle_deg!r} must be in (0, 90]")
    g = math.radians(angle_deg)
    bodies, hinges, mv = [], [], {}
    for j in range(rows):
        for i in range(cols):
            quad = [vertex(i, j, a, b, g), vertex(i + 1, j, a, b, g), vertex(i + 1, j + 1, a, b, g),
                    vertex(i, j + 1, a, b, g)]
            bodies.append({"name": panel_name(i, j), "outline": [list(p) for p in quad]})
    for j in range(rows):
        for i in range(cols):
            if i + 1 < cols:  # straight crease x = (i + 1) a sin: sign flips with j
                name = f"s{j:03d}-{i + 1:03d}"
                mv[name] = 1 if (i + j) % 2 == 1 else -1
                hinges.append({"name": name, "bodies": [panel_name(i, j), panel_name(i + 1, j)],
                               "range_deg": range_deg, "sense": SENSE[mv[name]]})
            if j + 1 < rows:  # zig-zag crease j + 1: sign alternates with j
                name = f"z{j + 1:03d}-{i:03d}"
                mv[name] = 1 if j % 2 == 0 else -1
                hinges.append({"name": name, "bodies": [panel_name(i, j), panel_name(i, j + 1)],
                               "range_deg": range_deg, "sense": SENSE[mv[name]]})
    return laminate.design_from_mapping(
        {
            "name": f"miura-{rows}x{cols}",
            "layup": layup,
            "sheet": {"margin": margin, "supports": supports},
            "bodies": bodies,
            "hinges": hinges,
            "notes": {"generator": "designs/miura.py", "rows": rows, "cols": cols, "a_mm": a, "b_mm": b,
                      "angle_deg": angle_deg, "mv": mv},
        },
        source="designs/miura.py",
    )
