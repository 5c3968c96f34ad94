"""What ezdxf writes for a cut file, recorded once, so a build can write DXF without
importing ezdxf (a quarter of a second at every start, most of a small build's time).

A cut file is ezdxf's frame (header, classes, tables, blocks, objects: the same for
every file of every build, but for a few values of the moment) around the entities
of one layer, each a CIRCLE, a closed LWPOLYLINE or a TEXT that ezdxf writes in one
layout per kind and layer.  :func:`record` has ezdxf write both and turns them into
templates: the frame with named slots (the times and GUIDs of the moment, the
handles that follow the entities) and one entity of each kind and layer with ``%``
slots (:func:`laminate.io.dxf._template`).  It proves each template on a second
example of other values and length before keeping it, and a recording is used only
with the ezdxf version it was made with (:func:`current`); anything else, or text a
template was not proved for, is written by ezdxf itself.  The suite holds every
file written from the recording equal to ezdxf's own export of the same build
(:mod:`tests.laminate.test_dxf_recording`).

The recording ships as ``dxf_recording.json`` beside this module; after a change
of ezdxf or of :func:`laminate.io.dxf._new_document`, make it anew with::

    python -m laminate.io.dxf_recording        # writes laminate/io/dxf_recording.json

Recording runs ezdxf with ``PYTHONHASHSEED=0`` (its CLASSES order follows string
hashes), so the file is the same at every run.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import re
import sys
from datetime import datetime, timezone
from math import floor
from pathlib import Path
from typing import Any

#: The packaged recording, made by :func:`main`.
RECORDING = Path(__file__).with_name("dxf_recording.json")
FORMAT = 1

#: Header variables whose values :func:`frame_around` fills in: the times and GUIDs of
#: the moment, and the next handle after the file's entities.
_HEADER_SLOTS = {"$TDCREATE": "tdcreate", "$TDUPDATE": "tdupdate", "$FINGERPRINTGUID": "fingerprint",
                 "$VERSIONGUID": "version", "$HANDSEED": "handseed"}
#: Group codes that hold a handle or a pointer to one.
_HANDLE_CODES = frozenset({"5", "105", "330", "340", "350", "360"})
_ENTITIES = "  0\nSECTION\n  2\nENTITIES\n"
#: The slot names of a frame, each exactly once; besides them ``after+I`` slots hold the
#: handles of what ezdxf makes as it writes (its application ids and "written by"
#: variable): the I-th handle after the file's entities, wherever it is used.
SLOTS = ("tdcreate", "tdupdate", "fingerprint", "version", "handseed", "created", "written", "entities")
_AFTER = re.compile(r"after\+(\d+)")


@dataclasses.dataclass(frozen=True)
class Recording:
    """ezdxf's cut-file frame and entity templates, for one ezdxf version.

    Attributes
    ----------
    ezdxf_version : str
        The ``ezdxf.__version__`` that wrote them.
    first_handle : int
        The handle ezdxf gives the first entity of a new document.
    late_handles : int
        How many handles ezdxf takes as it writes, after the entities' (``after+I``).
    frame : tuple[str, ...]
        The frame's text, split at its slots: literal text at even indices, a slot
        name of :data:`SLOTS` at odd ones.
    templates : dict[str, str]
        ``"KIND/LAYER"`` (``CIRCLE``, ``LWPOLYLINE`` or ``TEXT``) to the entity's text
        with ``%`` slots, as :func:`laminate.io.dxf._template` makes them.
    """

    ezdxf_version: str
    first_handle: int
    late_handles: int
    frame: tuple[str, ...] = dataclasses.field(repr=False)
    templates: dict[str, str] = dataclasses.field(repr=False)

    def to_json(self) -> str:
        return json.dumps({"format": FORMAT, "ezdxf_version": self.ezdxf_version,
                           "first_handle": self.first_handle, "late_handles": self.late_handles,
                           "frame": list(self.frame),
                           "templates": self.templates}, indent=1, sort_keys=True) + "\n"

    @classmethod
    def from_json(cls, text: str) -> Recording:
        data = json.loads(text)
        if data.get("format") != FORMAT:
            raise ValueError(f"DXF recording format {data.get('format')!r}, expected {FORMAT}")
        rec = cls(str(data["ezdxf_version"]), int(data["first_handle"]), int(data["late_handles"]),
                  tuple(str(p) for p in data["frame"]), {str(k): str(v) for k, v in data["templates"].items()})
        _check_slots(rec.frame, rec.late_handles)
        return rec


def _check_slots(frame: tuple[str, ...], late: int) -> None:
    """Raise ``ValueError`` unless ``frame`` holds every slot of :data:`SLOTS` once and
    ``after+I`` slots only for I below ``late``."""
    names = frame[1::2]
    fixed = [n for n in names if not _AFTER.fullmatch(n)]
    after = {int(m.group(1)) for n in names if (m := _AFTER.fullmatch(n))}
    if len(frame) % 2 != 1 or sorted(fixed) != sorted(SLOTS) or not after <= set(range(late)):
        raise ValueError(f"DXF recording frame has the slots {names}, expected each of {SLOTS} once")


# --- writing from a recording (no ezdxf) -------------------------------------------------

def juliandate(date: datetime) -> float:
    """The Julian date ezdxf writes for ``date`` (its ``ezdxf.tools.juliandate``:
    whole seconds, the same arithmetic, so the same float)."""
    y = date.year + (float(date.month) - 2.85) / 12.0
    a = floor(367.0 * y) - 1.75 * floor(y) + date.day
    b = floor(a) - 0.75 * floor(y / 100.0)
    return floor(b) + 1721115.0 + (date.hour * 3600.0 + date.minute * 60.0 + date.second) / 86400.0


def guid(raw: bytes | None = None) -> str:
    """A random GUID as ezdxf writes one (``{XXXXXXXX-XXXX-4XXX-YXXX-XXXXXXXXXXXX}``,
    an RFC 4122 version-4 UUID in upper case), without importing :mod:`uuid`."""
    b = bytearray(os.urandom(16) if raw is None else raw)
    b[6] = (b[6] & 0x0F) | 0x40
    b[8] = (b[8] & 0x3F) | 0x80
    h = b.hex().upper()
    return f"{{{h[:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:]}}}"


def frame_around(rec: Recording, next_handle: int, *, now: datetime | None = None) -> tuple[str, str]:
    """The recorded frame's text before and after the entities, for files whose
    handles end below ``next_handle``: the times, GUIDs and trailing handles filled in
    as ezdxf's :meth:`Drawing.write` sets them (what it makes as it writes takes
    ``next_handle`` on, and ``$HANDSEED`` is the handle after those).  Like ezdxf's
    one document, one frame serves every file of a build."""
    now = datetime.now() if now is None else now
    julian = repr(juliandate(now))
    utc = now.astimezone(timezone.utc).isoformat()
    values = {"tdcreate": julian, "tdupdate": julian, "fingerprint": guid(), "version": guid(),
              "handseed": "%X" % (next_handle + rec.late_handles), "created": f"{rec.ezdxf_version} @ {utc}",
              "written": f"{rec.ezdxf_version} @ {utc}", "entities": ""}
    values.update({f"after+{i}": "%X" % (next_handle + i) for i in range(rec.late_handles)})
    parts = list(rec.frame)
    parts[1::2] = [values[name] for name in rec.frame[1::2]]
    at = 2 * rec.frame[1::2].index("entities") + 1
    return "".join(parts[:at]), "".join(parts[at + 1:])


def installed_ezdxf_version() -> str | None:
    """``ezdxf.__version__`` of the installed ezdxf, read from its ``version.py``
    without importing the package (its ``__init__`` is the cost this module saves);
    ``None`` when it cannot be told."""
    import importlib.util

    try:
        spec = importlib.util.find_spec("ezdxf")
        origin = spec.origin if spec is not None else None
        if origin is None:
            return None
        text = Path(origin).with_name("version.py").read_text(encoding="utf-8")
    except (ImportError, OSError, ValueError):
        return None
    found = re.search(r'^__version__\s*=\s*["\']([^"\']+)["\']', text, re.MULTILINE)
    return found.group(1) if found else None


@functools.lru_cache(maxsize=1)
def current() -> Recording | None:
    """The packaged recording when it was made with the installed ezdxf, else ``None``
    (the cut files are then written by ezdxf itself)."""
    try:
        rec = Recording.from_json(RECORDING.read_text(encoding="utf-8"))
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return rec if rec.ezdxf_version == installed_ezdxf_version() else None


# --- making a recording (ezdxf) ------------------------------------------------------------

def _slot_pairs(text: str, values: dict[str, str], late: dict[str, str]) -> list[str]:
    """``text`` (whole DXF code/value lines) split at its slots, literal text at even
    indices: the header variables of :data:`_HEADER_SLOTS` by name, the "created" and
    "written" marker strings by value, the ``late`` handles (handle to slot name)
    wherever a handle code holds one."""
    lines = text.split("\n")
    if lines[-1] != "" or len(lines) % 2 != 1:
        raise RuntimeError("unexpected DXF frame from ezdxf: not code/value pairs")
    markers = {values["created"]: "created", values["written"]: "written"}
    if len(markers) != 2:
        raise RuntimeError("ezdxf wrote the same created and written marker")
    parts: list[str] = []
    literal: list[str] = []
    var = None  # the header variable whose value comes next
    for code, value in zip(lines[0:-1:2], lines[1:-1:2]):
        literal.append(code + "\n")
        key = code.strip()
        slot = None
        if key == "9":
            var = value
        elif var is not None:
            slot = _HEADER_SLOTS.get(var)
            if slot is not None and value != values[slot]:
                raise RuntimeError(f"unexpected DXF header value {var} = {value!r}, expected {values[slot]!r}")
            var = None
        if slot is None and value in markers:
            slot = markers[value]
        if slot is None and key in _HANDLE_CODES:
            slot = late.get(value)
        if slot is None:
            literal.append(value + "\n")
        else:
            parts += ["".join(literal), slot]
            literal = ["\n"]
    parts.append("".join(literal))
    return parts


def _slot_frame(text: str, values: dict[str, str], late: dict[str, str]) -> tuple[str, ...]:
    """ezdxf's whole frame (an empty ENTITIES section) as :attr:`Recording.frame`."""
    head, sep, tail = text.partition(_ENTITIES)
    if not sep or not tail.startswith("  0\nENDSEC\n"):
        raise RuntimeError("unexpected DXF frame from ezdxf: no empty ENTITIES section")
    first, second = _slot_pairs(head, values, late), _slot_pairs(tail, values, late)
    frame = (*first[:-1], first[-1] + sep, "entities", *second)
    try:
        _check_slots(frame, len(late))
    except ValueError as exc:
        raise RuntimeError(f"unexpected DXF frame from ezdxf: {exc}") from None
    return frame


def _frame_after(handles: int) -> tuple[tuple[str, ...], int, int]:
    """The slotted frame of a new cut-file document after ``handles`` entities took
    their handles, the first entity's handle and how many handles ezdxf took as it
    wrote."""
    from ezdxf.document import CREATED_BY_EZDXF, WRITTEN_BY_EZDXF
    import io

    from laminate.io import dxf

    doc = dxf._new_document()
    first = int(str(doc.entitydb.handles), 16)
    for _ in range(handles):
        doc.entitydb.next_handle()
    stream = io.StringIO()
    doc.write(stream)
    header = doc.header
    meta = doc.ezdxf_metadata()
    seed = int(header["$HANDSEED"], 16)
    late = {"%X" % h: f"after+{h - first - handles}" for h in range(first + handles, seed)}
    values = {"tdcreate": repr(header["$TDCREATE"]), "tdupdate": repr(header["$TDUPDATE"]),
              "fingerprint": header["$FINGERPRINTGUID"], "version": header["$VERSIONGUID"],
              "handseed": header["$HANDSEED"], "created": meta[CREATED_BY_EZDXF],
              "written": meta[WRITTEN_BY_EZDXF]}
    return _slot_frame(stream.getvalue(), values, late), first, len(late)


def _samples() -> dict[str, list[Any]]:
    """Two examples of each entity kind and layer, of unlike values and lengths, the
    second to prove the template of the first."""
    from laminate.geometry import Circle, Ring
    from laminate.io.dxf import ALIGN, CUT, ENGRAVE
    from laminate.manufacture.values import Label

    rings = [Ring(((0.5, -1.25), (31.0, 0.0), (7.125, 12.0))),
             Ring(((1e-05, 2.0), (-3.5, 1e16), (4.0, 5.0), (123456.789, -0.25)))]
    circles = [Circle((-2.75, 8.5), 3.5), Circle((1234.5625, -0.001), 0.7)]
    labels = [Label("00 rigid-bottom - chain", (1.175, -6.5), 3.0), Label("release - b", (-2.5, 1e-05), 2.5)]
    return {**{f"CIRCLE/{layer}": circles for layer in (CUT, ALIGN)},
            **{f"LWPOLYLINE/{layer}": rings for layer in (CUT, ALIGN)},
            f"TEXT/{ENGRAVE}": labels}


def record() -> Recording:
    """Have ezdxf write the frame and one entity of each kind and layer, and keep them
    as templates once each is proved (the frame by a second document whose entities
    took 4,096 handles, each entity by a second of other values)."""
    import ezdxf

    from laminate.io import dxf

    frame, first, late = _frame_after(0)
    again = _frame_after(4096)
    if again != (frame, first, late):
        raise RuntimeError("ezdxf's DXF frame changes with more than its slots")
    doc = dxf._new_document()
    owner = doc.modelspace().layout_key
    templates: dict[str, str] = {}
    for key, (one, two) in _samples().items():
        layer = key.split("/")[1]
        texts = [dxf._export(doc, owner, item, layer) for item in (one, two)]
        template = dxf._template(texts[0][0], texts[0][1], one)
        if template is None or dxf._fill(template, texts[1][1], two) != texts[1][0]:
            raise RuntimeError(f"ezdxf's {key} export does not fit a template")
        templates[key] = template
    return Recording(ezdxf.__version__, first, late, frame, templates)


def main(argv: list[str] | None = None) -> int:
    """Write :data:`RECORDING` (or the path given) from the installed ezdxf."""
    import subprocess

    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else RECORDING
    if os.environ.get("PYTHONHASHSEED") != "0":
        env = {**os.environ, "PYTHONHASHSEED": "0"}
        return subprocess.call([sys.executable, "-m", "laminate.io.dxf_recording", str(out)], env=env)
    rec = record()
    out.write_text(rec.to_json(), encoding="utf-8")
    print(f"wrote {out} (ezdxf {rec.ezdxf_version}, {len(rec.templates)} entity templates)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
