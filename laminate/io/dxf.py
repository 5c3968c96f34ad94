"""DXF cut files for laser software, one document per layer and one for the release.

Conventions: ``$INSUNITS = 4`` (mm); closed LWPOLYLINE for contours and CIRCLE
for round holes, an open LWPOLYLINE for each slit; cut contours and slits on layer
``CUT`` (red), alignment holes on ``ALIGN``
(blue), engraved labels on ``ENGRAVE`` (text only, never a cut); the sheet's outer
edge is a cut contour.

Every file is an ezdxf document, its entities added through the modelspace and its
text written by ezdxf's own writer: :func:`documents` makes them, :func:`render`
has ezdxf write each as bytes, :func:`write` saves them (a separate step).  ezdxf
is imported inside the functions that make a document, so only the commands that
write or read DXF pay for its import (about 0.2 s): ``laminate validate`` and
``preview`` of a TOML or Python design, and ``--help``, never load it.
"""

from __future__ import annotations

import io
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from laminate.geometry import Circle, Polyline, Ring
from laminate.errors import DesignError
from laminate.manufacture.values import Build, Label

if TYPE_CHECKING:  # ezdxf is imported where a document is made, not with this module
    from ezdxf.document import Drawing
    from ezdxf.layouts import Modelspace

CUT, ALIGN, ENGRAVE = "CUT", "ALIGN", "ENGRAVE"
_COLORS = {CUT: 1, ALIGN: 5, ENGRAVE: 7}  # ACI red, blue, black/white


def _new_document() -> Drawing:
    """An empty R2010 document in mm with the three layers and their colours."""
    import ezdxf

    doc = ezdxf.new("R2010", setup=False)
    doc.units = ezdxf.units.MM
    doc.header["$INSUNITS"] = 4
    doc.header["$MEASUREMENT"] = 1
    for name, color in _COLORS.items():
        doc.layers.add(name, color=color)
    return doc


def _add(msp: Modelspace, item: Ring | Circle | Polyline | Label, layer: str) -> None:
    """Add a cut contour (closed LWPOLYLINE or CIRCLE), a slit (open LWPOLYLINE) or a
    label (TEXT, its lower-left corner at the label's position) to ``msp`` on ``layer``."""
    attribs = {"layer": layer}
    if isinstance(item, Circle):
        msp.add_circle(item.center, float(item.radius), dxfattribs=attribs)
    elif isinstance(item, Ring):
        msp.add_lwpolyline(item.points, format="xy", close=True, dxfattribs=attribs)
    elif isinstance(item, Polyline):
        msp.add_lwpolyline(item.points, format="xy", close=False, dxfattribs=attribs)
    else:
        from ezdxf.enums import TextEntityAlignment

        from laminate.design.bounds import label_char_problem

        bad = label_char_problem(item.text)
        if bad is not None:  # ezdxf would drop or mangle it: refused, never a silently other text
            raise DesignError(f"label {item.text[:40]!r}: {bad}")
        text = msp.add_text(str(item.text), height=float(item.height), dxfattribs=attribs)
        text.set_placement(item.position, align=TextEntityAlignment.BOTTOM_LEFT)


def _document(build: Build, cuts: Sequence[Ring | Circle], labels: Sequence[Label],
              slits: Sequence[Polyline] = ()) -> Drawing:
    """One cut file: ``cuts[0]`` (the sheet edge), the alignment holes, the other cuts,
    the slits, then the labels, in that order."""
    doc = _new_document()
    msp = doc.modelspace()
    _add(msp, cuts[0], CUT)
    for hole in build.alignment_cuts:
        _add(msp, hole, ALIGN)
    for cut in cuts[1:]:
        _add(msp, cut, CUT)
    for slit in slits:
        _add(msp, slit, CUT)
    for label in labels:
        _add(msp, label, ENGRAVE)
    return doc


def _documents(build: Build) -> Iterator[tuple[str, Drawing]]:
    """Every cut file of ``build`` by relative path, made one at a time (a caller that
    writes each before asking for the next holds one document, not all of them)."""
    for layer in build.layers:
        yield f"layers/{layer.file_name}", _document(build, [build.sheet_cut, *layer.cuts], layer.labels, layer.slits)
    yield "release.dxf", release_document(build)


def _dxf_bytes(doc: Drawing) -> bytes:
    """``doc`` as ezdxf writes it, encoded as ezdxf saves it (UTF-8 for R2010)."""
    stream = io.StringIO()
    doc.write(stream)
    return doc.encode(stream.getvalue())


def documents(build: Build) -> dict[str, Drawing]:
    """Every cut file of ``build`` as an ezdxf document, by relative path."""
    return dict(_documents(build))


def layer_document(build: Build, index: int) -> Drawing:
    """The first-pass cut file of layer ``index`` as an ezdxf document."""
    layer = build.layers[index]
    return _document(build, [build.sheet_cut, *layer.cuts], layer.labels, layer.slits)


def release_document(build: Build) -> Drawing:
    """The release cut through the finished laminate as an ezdxf document."""
    return _document(build, [build.sheet_cut, *build.release_cuts], build.release_labels, build.release_slits)


def render(build: Build) -> dict[str, bytes]:
    """Every cut file of ``build`` as DXF bytes, by path relative to the output folder."""
    return {rel: _dxf_bytes(doc) for rel, doc in _documents(build)}


def write(build: Build, folder: str | os.PathLike[str]) -> list[Path]:
    """Save every cut file of ``build`` into ``folder`` (created if missing; each file replaced
    whole, through the one writer: never through a link)."""
    from laminate.io.folder import write_into

    folder = Path(folder)
    return [write_into(folder, rel, data) for rel, data in render(build).items()]
