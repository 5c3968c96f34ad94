"""A pop-up box: a square floor enclosed by four walls, with gusset corners.

``laminate build designs/popup-box.py --param floor=60 --param wall=25`` builds one.
The flat pattern is a square of side ``floor + 2 * wall``: the floor in the middle
is hinged on all four sides to the walls, so in every rigid and adhesive layer it is
an island that a bridge holds until the release; each corner square is split along
its diagonal into two gusset triangles, each hinged to its wall and to the other.
Lifting the walls 90 degrees folds each corner's diagonal 180 degrees and tucks the
gussets outside the walls: an open box with closed corners, erected from one sheet.
"""

from __future__ import annotations

import laminate


def design(
    floor: float = 60.0,
    wall: float = 25.0,
    layup: str = "paper",
    margin: float = 10.0,
    supports: str = "bridges",
) -> laminate.Design:
    """The box's flat pattern: ``floor`` x ``floor`` floor, walls ``wall`` high (mm)."""
    if not (isinstance(floor, (int, float)) and isinstance(wall, (int, float)) and floor > 0 and wall > 0):
        raise laminate.DesignError(f"popup-box: floor = {floor!r} and wall = {wall!r} mm must be positive")
    w, f = float(wall), float(floor)
    s = f + 2 * w

    def rect(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
        return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]

    bodies = [
        {"name": "floor", "outline": rect(w, w, w + f, w + f)},
        {"name": "south", "outline": rect(w, 0, w + f, w)},
        {"name": "north", "outline": rect(w, w + f, w + f, s)},
        {"name": "west", "outline": rect(0, w, w, w + f)},
        {"name": "east", "outline": rect(w + f, w, s, w + f)},
    ]
    hinges = [{"bodies": ["floor", n], "range_deg": 90.0} for n in ("south", "north", "west", "east")]
    # Corner squares, each split on the diagonal through the floor's corner.
    corners = {"sw": (0.0, 0.0, "south", "west"), "se": (w + f, 0.0, "south", "east"),
               "nw": (0.0, w + f, "north", "west"), "ne": (w + f, w + f, "north", "east")}
    for tag, (x0, y0, ns, ew) in corners.items():
        x1, y1 = x0 + w, y0 + w
        # The diagonal through the floor's corner: (w, w) for sw, and so on.
        fx = x1 if x0 == 0.0 else x0
        fy = y1 if y0 == 0.0 else y0
        ox, oy = (x0 if fx == x1 else x1), (y0 if fy == y1 else y1)  # the sheet's corner
        # One triangle touches the north/south wall (the edge x = fx), the other the east/west wall (y = fy).
        to_ns = [[fx, fy], [ox, oy], [fx, oy]]
        to_ew = [[fx, fy], [ox, fy], [ox, oy]]
        bodies.append({"name": f"{tag}-{ns}", "outline": to_ns})
        bodies.append({"name": f"{tag}-{ew}", "outline": to_ew})
        hinges.append({"bodies": [ns, f"{tag}-{ns}"], "range_deg": 90.0})
        hinges.append({"bodies": [ew, f"{tag}-{ew}"], "range_deg": 90.0})
        hinges.append({"bodies": [f"{tag}-{ns}", f"{tag}-{ew}"], "range_deg": 180.0})
    return laminate.design_from_mapping(
        {
            "name": "popup-box",
            "layup": layup,
            "sheet": {"margin": margin, "supports": supports},
            "bodies": bodies,
            "hinges": hinges,
            "notes": {"generator": "designs/popup-box.py", "floor_mm": f, "wall_mm": w},
        },
        source="designs/popup-box.py",
    )
