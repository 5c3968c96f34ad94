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
import re
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from laminate.geometry import Circle, Ring
from laminate.manufacture.values import Build, Label

if TYPE_CHECKING:  # ezdxf is imported where a file is made with it, not to write one from the recording
    from ezdxf.document import Drawing
    from ezdxf.entities import DXFGraphic

    from laminate.io.dxf_recording import Recording

CUT, ALIGN, ENGRAVE = "CUT", "ALIGN", "ENGRAVE"
_ENTITIES = "  0\nSECTION\n  2\nENTITIES\n"
_ENDSEC = "  0\nENDSEC\n"
_COLORS = {CUT: 1, ALIGN: 5, ENGRAVE: 7}  # ACI red, blue, black/white


def _new_document() -> Drawing:
    import ezdxf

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
    from ezdxf.entities import factory
    from ezdxf.enums import TextEntityAlignment
    from ezdxf.math import Vec3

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


def _export(doc: Drawing, owner: str, item: Ring | Circle | Label, layer: str) -> tuple[str, str]:
    """ezdxf's text for :func:`_entity` of ``item``, and the handle it took."""
    from ezdxf.lldxf.tagwriter import TagWriter

    entity = _entity(doc, owner, item, layer)
    buf = io.StringIO()
    entity.export_dxf(TagWriter(buf, write_handles=True, dxfversion=doc.dxfversion))
    return buf.getvalue(), entity.dxf.handle


def _contents(build: Build) -> list[tuple[str, list[Ring | Circle], list[Label]]]:
    """Every file of the build: its path, its cut contours and its labels."""
    out = [
        (f"layers/{layer.file_name}", [build.sheet_cut, *layer.cuts], list(layer.labels))
        for layer in build.layers
    ]
    out.append(("release.dxf", [build.sheet_cut, *build.release_cuts], list(build.release_labels)))
    return out


def _values(item: Ring | Circle | Label) -> tuple[float | str, ...]:
    """The values ezdxf writes for a contour or label, as the floats (and text) it holds."""
    if isinstance(item, Circle):
        return (float(item.center[0]), float(item.center[1]), float(item.radius))
    if isinstance(item, Label):
        x, y = float(item.position[0]), float(item.position[1])
        return (x, y, float(item.height), str(item.text), x, y)
    return tuple(float(v) for p in item.points for v in p)


#: Label text a TEXT template is proved for: printable ASCII but the caret (which
#: ezdxf escapes, as DXF reads ``^J`` as a control character), written as it is.
PLAIN_TEXT = re.compile(r"[\x20-\x5d\x5f-\x7e]*")


def _template(text: str, handle: str, item: Ring | Circle | Label) -> str | None:
    """``text`` (ezdxf's export of ``item``) with its handle and values made ``%s``
    slots (a ring's vertex tags become one ``%s`` for :func:`_fill`), or ``None`` when
    the text is not laid out as expected."""
    head = f"  5\n{handle}\n"
    vals = [v if isinstance(v, str) else repr(v) for v in _values(item)]
    if isinstance(item, Circle):
        body = f" 10\n{vals[0]}\n 20\n{vals[1]}\n 30\n0.0\n 40\n{vals[2]}\n"
        slot = " 10\n%s\n 20\n%s\n 30\n0.0\n 40\n%s\n"
    elif isinstance(item, Label):
        if not PLAIN_TEXT.fullmatch(vals[3]):
            return None
        body = (f" 10\n{vals[0]}\n 20\n{vals[1]}\n 30\n0.0\n 40\n{vals[2]}\n  1\n{vals[3]}\n"
                f" 11\n{vals[4]}\n 21\n{vals[5]}\n 31\n0.0\n")
        slot = " 10\n%s\n 20\n%s\n 30\n0.0\n 40\n%s\n  1\n%s\n 11\n%s\n 21\n%s\n 31\n0.0\n"
    else:
        n = len(item.points)
        body = f" 90\n{n}\n 70\n1\n" + "".join(f" 10\n{x}\n 20\n{y}\n" for x, y in zip(vals[::2], vals[1::2]))
        slot = " 90\n%d\n 70\n1\n%s"
    if text.count(head) != 1 or text.count(body) != 1:
        return None
    return text.replace("%", "%%").replace(head, "  5\n%s\n").replace(body, slot)


def _fill(template: str, handle: str, item: Ring | Circle | Label) -> str:
    """The export of ``item`` with ``handle`` from a :func:`_template` of its kind and layer."""
    vals = _values(item)
    if not isinstance(item, Ring):
        return template % (handle, *vals)
    n = len(item.points)
    return template % (handle, n, (" 10\n%r\n 20\n%r\n" * n) % vals)


def _bodies(build: Build, tags: Callable[[Ring | Circle | Label, str], str | None]) -> dict[str, str] | None:
    """The ENTITIES text of every file, each entity's text from ``tags`` (item, layer),
    in the files' order: the sheet edge, the alignment holes, the cuts, the labels.
    The sheet edge, pin holes and through-holes recur in every file: each is asked
    for once (handles need only be unique within a file).  ``None`` as soon as
    ``tags`` gives ``None``."""
    exported: dict[tuple[str, Ring | Circle | Label], str] = {}
    bodies: dict[str, str] = {}
    for rel, cuts, labels in _contents(build):
        parts = []
        for item, layer in [(cuts[0], CUT), *((c, ALIGN) for c in build.alignment_cuts),
                            *((c, CUT) for c in cuts[1:]), *((label, ENGRAVE) for label in labels)]:
            key = (layer, item)
            text = exported.get(key)
            if text is None:
                text = tags(item, layer)
                if text is None:
                    return None
                exported[key] = text
            parts.append(text)
        bodies[rel] = "".join(parts)
    return bodies


def render(build: Build, *, templates: bool = True) -> dict[str, bytes]:
    """Every cut file of ``build`` as DXF bytes, by path relative to the output folder.

    All files share one frame (header, tables and objects); each file's entities
    have unique handles, all below the frame's ``$HANDSEED``.  With ``templates``
    (the default) the files are written from ezdxf's recorded frame and entity
    templates (:mod:`laminate.io.dxf_recording`, when it was made with the
    installed ezdxf and every label is plain text), without importing ezdxf; else
    ezdxf writes the frame and the first two entities of each kind and layer, and
    the rest are filled into the text it wrote for the first once the second has
    proved it.  ``templates=False`` exports every entity through ezdxf.  All three
    give the same text but for the times and GUIDs of the moment.
    """
    if templates:
        from laminate.io import dxf_recording

        rec = dxf_recording.current()
        if rec is not None:
            files = _render_recorded(build, rec)
            if files is not None:
                return files
    return _render_ezdxf(build, templates=templates)


def _render_recorded(build: Build, rec: Recording) -> dict[str, bytes] | None:
    """:func:`render` from a :class:`~laminate.io.dxf_recording.Recording`, or ``None``
    when an entity has no recorded template (a label that is not plain text)."""
    from laminate.io.dxf_recording import frame_around

    handle = rec.first_handle
    names = {Circle: "CIRCLE", Ring: "LWPOLYLINE", Label: "TEXT"}

    def tags(item: Ring | Circle | Label, layer: str) -> str | None:
        nonlocal handle
        template = rec.templates.get(f"{names[type(item)]}/{layer}")
        if template is None or (isinstance(item, Label) and not PLAIN_TEXT.fullmatch(str(item.text))):
            return None
        text = _fill(template, "%X" % handle, item)
        handle += 1
        return text

    bodies = _bodies(build, tags)
    if bodies is None:
        return None
    head, tail = frame_around(rec, handle)
    return {rel: (head + body + tail).encode("utf-8") for rel, body in bodies.items()}


def _render_ezdxf(build: Build, *, templates: bool) -> dict[str, bytes]:
    """:func:`render` with ezdxf: its frame, and its entities or their proved templates."""
    doc = _new_document()
    owner = doc.modelspace().layout_key
    # (kind, layer) -> the template the second ezdxf export proved, or None: not templated
    shapes: dict[tuple[type, str], str | None] = {}
    pending: dict[tuple[type, str], str] = {}  # the first export's template, not yet proved

    def tags(item: Ring | Circle | Label, layer: str) -> str:
        shape = (type(item), layer)
        templated = templates and shape[0] in (Circle, Ring)
        proven = shapes.get(shape) if templated else None
        if proven is not None:
            return _fill(proven, doc.entitydb.next_handle(), item)
        text, handle = _export(doc, owner, item, layer)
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
        return text

    bodies = _bodies(build, tags)
    assert bodies is not None  # ezdxf writes every entity
    frame = io.StringIO()
    doc.write(frame)
    head, sep, tail = frame.getvalue().partition(_ENTITIES)
    if not sep or not tail.startswith(_ENDSEC):
        raise RuntimeError("unexpected DXF frame from ezdxf: no empty ENTITIES section")
    return {rel: doc.encode(head + sep + body + tail) for rel, body in bodies.items()}


def documents(build: Build) -> dict[str, Drawing]:
    """Every cut file of ``build`` as an ezdxf document, by relative path."""
    import ezdxf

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
