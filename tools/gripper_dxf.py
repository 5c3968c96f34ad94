"""Draws designs/gripper.dxf the way a CAD export would: one closed LWPOLYLINE outline
with bulges for the round fingertips, hinge LINEs on MOUNTAIN/VALLEY layers that end on
the outline (not at its vertices), holes and rivets as CIRCLEs, a slot LWPOLYLINE on
HOLE, TEXT names, a title block on a layer of its own.  Run: python tools/gripper_dxf.py
"""

from __future__ import annotations

from pathlib import Path

import ezdxf


def draw(path: Path) -> Path:
    doc = ezdxf.new("R2013", setup=True)
    doc.header["$INSUNITS"] = 4  # mm
    for name, colour in (("OUTLINE", 7), ("HOLE", 3), ("MOUNTAIN", 1), ("VALLEY", 5), ("RIVET", 6),
                         ("NAMES", 8), ("TITLE", 8)):
        doc.layers.add(name, color=colour)
    msp = doc.modelspace()
    # Palm 40 x 30, two 8 mm fingers with round tips (bulge 1 = half circle).
    outline = [(0, 0, 0), (40, 0, 0), (40, 30, 0), (38, 30, 0), (38, 75, 1), (30, 75, 0), (30, 30, 0),
               (10, 30, 0), (10, 75, 1), (2, 75, 0), (2, 30, 0), (0, 30, 0)]
    msp.add_lwpolyline(outline, format="xyb", close=True, dxfattribs={"layer": "OUTLINE"})
    # Fingers fold up from the palm (valley), tips fold back (mountain).
    msp.add_line((2, 30), (10, 30), dxfattribs={"layer": "VALLEY"})
    msp.add_line((30, 30), (38, 30), dxfattribs={"layer": "VALLEY"})
    msp.add_line((2, 55), (10, 55), dxfattribs={"layer": "MOUNTAIN"})
    msp.add_line((30, 55), (38, 55), dxfattribs={"layer": "MOUNTAIN"})
    msp.add_circle((20, 10), 1.6, dxfattribs={"layer": "HOLE"})  # M3 mounting hole
    msp.add_lwpolyline([(15, 18), (25, 18), (25, 22), (15, 22)], close=True, dxfattribs={"layer": "HOLE"})
    for c in ((6, 25), (34, 25), (6, 40), (34, 40), (6, 65), (34, 65)):
        msp.add_circle(c, 0.75, dxfattribs={"layer": "RIVET"})
    for text, at in (("palm", (17, 4)), ("finger-l", (3, 45)), ("finger-r", (31, 45)),
                     ("tip-l", (4, 60)), ("tip-r", (32, 60))):
        msp.add_text(text, height=1.5, dxfattribs={"layer": "NAMES", "insert": at})
    msp.add_text("GRIPPER rev A - laminate-spm", height=3, dxfattribs={"layer": "TITLE", "insert": (0, -12)})
    doc.saveas(path)
    return path


if __name__ == "__main__":
    print(draw(Path(__file__).resolve().parents[1] / "designs" / "gripper.dxf"))
