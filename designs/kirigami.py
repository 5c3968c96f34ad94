"""A kirigami sheet: a lattice of parallel slits that lets a stiff laminate stretch.

Rows of slits ``slit`` mm long, ``ligament`` mm apart along the row, every other row
shifted by half a period, so that pulled across the rows the ligaments turn and the
sheet opens into a mesh.  The release cuts every slit through the bonded laminate; a
row's slits that reach the sheet's side end on it at one end only, so the sheet stays
one piece.  Two pin holes in the end margins hold it in a test rig.

``laminate build designs/kirigami.py -p rows=10 -p cols=5`` makes a larger one.
"""

from __future__ import annotations

from shapely.geometry import box

import laminate
from laminate.geometry import Circle
from laminate.limits import LIMITS


def design(
    rows: int = 7,
    cols: int = 4,
    slit: float = 16.0,
    ligament: float = 4.0,
    row_pitch: float = 4.0,
    margin: float = 10.0,
    layup: str = "paper",
) -> laminate.Design:
    """A ``rows`` x ``cols`` lattice: ``cols`` slits a row (every other row: ``cols - 1``
    whole ones and two halves reaching the sheet's sides), ``row_pitch`` mm between rows,
    ``margin`` mm of sheet above and below the lattice."""
    for key, value in (("rows", rows), ("cols", cols)):
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
            raise laminate.DesignError(f"kirigami: {key} = {value!r} must be a whole number >= 1")
    if rows * cols > LIMITS.slits:
        raise laminate.DesignError(f"kirigami: {rows} x {cols} slits is more than the limit of {LIMITS.slits} "
                                   f"(slits per body)")
    for key, value in (("slit", slit), ("ligament", ligament), ("row_pitch", row_pitch), ("margin", margin)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise laminate.DesignError(f"kirigami: {key} = {value!r} must be a positive number (mm)")
    period = slit + ligament
    width = cols * period
    height = 2 * margin + (rows - 1) * row_pitch
    slits = []
    for r in range(rows):
        y = margin + r * row_pitch
        if r % 2 == 0:  # whole slits, a ligament's half in from each side
            for c in range(cols):
                x0 = 0.5 * ligament + c * period
                slits.append(laminate.Slit(((x0, y), (x0 + slit, y))))
        else:  # shifted by half a period: halves from the sides, whole ones between
            half = 0.5 * slit
            slits.append(laminate.Slit(((0.0, y), (half, y))))
            for c in range(cols - 1):
                x0 = half + ligament + c * period
                slits.append(laminate.Slit(((x0, y), (x0 + slit, y))))
            slits.append(laminate.Slit(((width - half, y), (width, y))))
    pins = tuple(Circle((0.5 * width, y), 3.0).polygon() for y in (0.5 * margin, height - 0.5 * margin))
    sheet = laminate.Body("sheet", box(0.0, 0.0, width, height), holes=pins, slits=tuple(slits))
    return laminate.Design("kirigami", laminate.preset(layup), (sheet,),
                           notes={"generator": "designs/kirigami.py", "rows": rows, "cols": cols})
