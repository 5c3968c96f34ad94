"""DXF cut files for laser software, one document per layer and one for the release.

Conventions: ``$INSUNITS = 4`` (mm); closed LWPOLYLINE for contours and CIRCLE
for round holes; cut contours on layer ``CUT`` (red), alignment holes on ``ALIGN``
(blue), engraved labels on ``ENGRAVE`` (text only, never a cut); the sheet's outer
edge is a cut contour.  :func:`render` returns every file as bytes
(:func:`documents` as ezdxf documents); :func:`write` saves them, a separate step.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import ezdxf
from ezdxf.document import Drawing
from ezdxf.entities import DXFGraphic, factory
from ezdxf.enums import TextEntityAlignment
from ezdxf.lldxf.tagwriter import TagWriter
from ezdxf.math import Vec3

from laminate.geometry import Circle, Ring
from laminate.manufacture import Build, Label

CUT, ALIGN, ENGRAVE = "CUT", "ALIGN", "ENGRAVE"
_ENTITIES = "  0\nSECTION\n  2\nENTITIES\n"
_ENDSEC = "  0\nENDSEC\n"
_COLORS = {CUT: 1, ALIGN: 5, ENGRAVE: 7}  # ACI red, blue, black/white


def _new_document() -> Drawing:
    doc = ezdxf.new("R2010", setup=False)
    doc.units = ezdxf.units.MM
    doc.header["$INSUNITS"] = 4
    doc.header["$MEASUREMENT"] = 1
    for name, color in _COLORS.items():
        doc.layers.add(name, color=color)
    return doc


def _entity(doc: Drawing, owner: str, item: Ring | Circle | Label, layer: str) -> DXFGraphic:
    """One entity for a cut contour (closed LWPOLYLINE or CIRCLE) or a label (TEXT), as
    ``msp.add_circle``/``add_lwpolyline``/``add_text`` make it (next handle of ``doc``,
    owned by its modelspace) but kept out of the document's database and layout: it
    is exported once and dropped, and adding it to the modelspace only to delete it
    again was a quarter of the DXF time."""
    attribs: dict = {"layer": layer, "handle": doc.entitydb.next_handle(), "owner": owner}
    if isinstance(item, Circle):
        entity = factory.new("CIRCLE", {**attribs, "center": Vec3(item.center), "radius": float(item.radius)})
    elif isinstance(item, Ring):
        entity = factory.new("LWPOLYLINE", attribs)
        entity.set_points(item.points, format="xy")
        entity.closed = True
    else:
        entity = factory.new("TEXT", {**attribs, "text": str(item.text), "height": float(item.height),
                                      "insert": Vec3()})
        entity.set_placement(item.position, align=TextEntityAlignment.BOTTOM_LEFT)
    entity.doc = doc
    return entity


def _contents(build: Build) -> list[tuple[str, list[Ring | Circle], list[Label]]]:
    """Every file of the build: its path, its cut contours and its labels."""
    out = [
        (f"layers/{layer.file_name}", [build.sheet_cut, *layer.cuts], list(layer.labels))
        for layer in build.layers
    ]
    out.append(("release.dxf", [build.sheet_cut, *build.release_cuts], list(build.release_labels)))
    return out


def _values(item: Ring | Circle) -> tuple[float, ...]:
    """The numbers ezdxf writes for a contour, as the floats it holds them in."""
    if isinstance(item, Circle):
        return (float(item.center[0]), float(item.center[1]), float(item.radius))
    return tuple(float(v) for p in item.points for v in p)


def _template(text: str, handle: str, item: Ring | Circle) -> str | None:
    """``text`` (ezdxf's export of ``item``) with its handle and numbers made ``%s``
    slots (a ring's vertex tags become one ``%s`` for :func:`_fill`), or ``None`` when
    the text is not laid out as expected."""
    head = f"  5\n{handle}\n"
    vals = [repr(v) for v in _values(item)]
    if isinstance(item, Circle):
        body = f" 10\n{vals[0]}\n 20\n{vals[1]}\n 30\n0.0\n 40\n{vals[2]}\n"
        slot = " 10\n%s\n 20\n%s\n 30\n0.0\n 40\n%s\n"
    else:
        n = len(item.points)
        body = f" 90\n{n}\n 70\n1\n" + "".join(f" 10\n{x}\n 20\n{y}\n" for x, y in zip(vals[::2], vals[1::2]))
        slot = " 90\n%d\n 70\n1\n%s"
    if text.count(head) != 1 or text.count(body) != 1:
        return None
    return text.replace("%", "%%").replace(head, "  5\n%s\n").replace(body, slot)


def _fill(template: str, handle: str, item: Ring | Circle) -> str:
    """The export of ``item`` with ``handle`` from a :func:`_template` of its kind and layer."""
    vals = _values(item)
    if isinstance(item, Circle):
        return template % (handle, *vals)
    n = len(item.points)
    return template % (handle, n, (" 10\n%r\n 20\n%r\n" * n) % vals)


def render(build: Build, *, templates: bool = True) -> dict[str, bytes]:
    """Every cut file of ``build`` as DXF bytes, by path relative to the output folder.

    All files share one header, tables and objects, so ezdxf writes that frame
    once; each file's entities are made in the same document (unique handles,
    all below the frame's ``$HANDSEED``) and exported with ezdxf's tag writer.
    With ``templates`` (the default) the circles and polylines of one layer after
    the first two are written into the text ezdxf wrote for the first (handle and
    numbers filled in, as ``%s`` of a float is the ``str`` ezdxf writes), once the
    second, exported by ezdxf too, has proved the template: a long chain's tens of
    thousands of holes cost a string format each instead of an ezdxf entity.
    ``templates=False`` exports every entity through ezdxf (the same bytes).
    """
    doc = _new_document()
    owner = doc.modelspace().layout_key
    exported: dict[tuple[str, Ring | Circle | Label], str] = {}
    buf = io.StringIO()
    writer = TagWriter(buf, write_handles=True, dxfversion=doc.dxfversion)
    # (kind, layer) -> the template the second ezdxf export proved, or None: not templated
    shapes: dict[tuple[type, str], str | None] = {}
    pending: dict[tuple[type, str], str] = {}  # the first export's template, not yet proved

    def export(item: Ring | Circle | Label, layer: str) -> tuple[str, str]:
        entity = _entity(doc, owner, item, layer)
        buf.seek(0)
        buf.truncate()
        entity.export_dxf(writer)
        return buf.getvalue(), entity.dxf.handle

    def tags(item: Ring | Circle | Label, layer: str) -> str:
        # The sheet edge, pin holes and through-holes recur in every file: export
        # each once (handles need only be unique within a file).
        key = (layer, item)
        if key in exported:
            return exported[key]
        shape = (type(item), layer)
        templated = templates and shape[0] in (Circle, Ring)
        proven = shapes.get(shape) if templated else None
        if proven is not None:
            text = _fill(proven, doc.entitydb.next_handle(), item)
        else:
            text, handle = export(item, layer)
            if templated and shape not in shapes:
                if shape not in pending:  # the first: a template, unless its text is unexpected
                    t0 = _template(text, handle, item)
                    if t0 is None:
                        shapes[shape] = None
                    else:
                        pending[shape] = t0
                else:  # the second proves it: filled in, it must be ezdxf's text exactly
                    t0 = pending.pop(shape)
                    shapes[shape] = t0 if _fill(t0, handle, item) == text else None
        exported[key] = text
        return text

    bodies: dict[str, str] = {}
    for rel, cuts, labels in _contents(build):
        parts = [tags(cuts[0], CUT)]
        parts += [tags(c, ALIGN) for c in build.alignment_cuts]
        parts += [tags(c, CUT) for c in cuts[1:]]
        parts += [tags(label, ENGRAVE) for label in labels]
        bodies[rel] = "".join(parts)
    frame = io.StringIO()
    doc.write(frame)
    head, sep, tail = frame.getvalue().partition(_ENTITIES)
    if not sep or not tail.startswith(_ENDSEC):
        raise RuntimeError("unexpected DXF frame from ezdxf: no empty ENTITIES section")
    return {rel: doc.encode(head + sep + body + tail) for rel, body in bodies.items()}


def documents(build: Build) -> dict[str, Drawing]:
    """Every cut file of ``build`` as an ezdxf document, by relative path."""
    return {rel: ezdxf.read(io.StringIO(data.decode("utf-8"))) for rel, data in render(build).items()}


def layer_document(build: Build, index: int) -> Drawing:
    """The first-pass cut file of layer ``index`` as an ezdxf document."""
    return documents(build)[f"layers/{build.layers[index].file_name}"]


def release_document(build: Build) -> Drawing:
    """The release cut through the finished laminate as an ezdxf document."""
    return documents(build)["release.dxf"]


def write(build: Build, folder: str | os.PathLike[str]) -> list[Path]:
    """Save every cut file of ``build`` into ``folder`` (created if missing)."""
    from laminate.io.folder import write_file

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return [write_file(folder, rel, data) for rel, data in render(build).items()]
