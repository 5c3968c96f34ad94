"""JSON text of the outputs' manifests: two-space indents, points on one line, written in chunks.

:func:`json_text` is what ``json.dumps(indent=2)`` would write, except that a list of
points (a GeoJSON ring, a hinge line) stays on one line, and the text comes from the C
encoder; :func:`json_chunks` gives it in pieces, so a large manifest is never whole in
memory on its way to :func:`laminate.io.folder.write_file`.  Only the standard library
is imported.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator
from typing import Any


def _is_points(v: Any) -> bool:
    return (isinstance(v, (list, tuple)) and len(v) > 0 and isinstance(v[0], (list, tuple)) and len(v[0]) in (2, 3)
            and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v[0]))


#: ``json.dumps(v, default=float)``, made once: the encoder is the C one either way.
_ENCODER = json.JSONEncoder(default=float)
_STR = json.encoder.encode_basestring_ascii  # what json.dumps does to a str (ensure_ascii)
_FINITE = {"nan": "NaN", "inf": "Infinity", "-inf": "-Infinity"}


def _scalar(v: Any) -> str:
    """``json.dumps(v, default=float)``, without its per-call set-up for the common types."""
    t = type(v)
    if t is str:
        return _STR(v)
    if t is float:
        r = float.__repr__(v)
        return _FINITE.get(r, r)
    if t is int:
        return int.__repr__(v)
    return _ENCODER.encode(v)


_LEAF = (str, float, int, bool, type(None))  # exact types :func:`_scalar` writes without a walk


class Encoded:
    """A value that writes its own JSON text, in chunks (a layer's device as GeoJSON,
    from its coordinate arrays): :func:`json_chunks` and :func:`json_text` ask it for
    the text at its indent ``level`` instead of walking a container.  The text must be
    what :func:`json_text` would write for the value it stands for."""

    def json_chunks(self, level: int) -> Iterable[str]:
        raise NotImplementedError


def _emit(v: Any, level: int, out: list[str], memo: dict[int, tuple[Any, str]]) -> None:
    """Append the text of the container ``v`` (at indent ``level``) to ``out``."""
    pad = ",\n" + "  " * (level + 1)
    if isinstance(v, dict):
        if not v:
            out.append("{}")
            return
        out.append("{")
        sep = pad[1:]
        for key, item in v.items():
            out.append(sep)
            sep = pad
            out.append(_STR(str(key)) + ": ")
            _item(item, level + 1, out, memo)
        out.append("\n" + "  " * level + "}")
        return
    if _is_points(v):
        # One line; a ring that several layers share is encoded once (the memo
        # holds ``v`` too, so its id cannot be reused while the memo lives).
        seen = memo.get(id(v))
        if seen is None:
            seen = memo[id(v)] = (v, _ENCODER.encode(v))
        out.append(seen[1])
        return
    if not v:
        out.append("[]")
        return
    out.append("[")
    sep = pad[1:]
    for item in v:
        out.append(sep)
        sep = pad
        _item(item, level + 1, out, memo)
    out.append("\n" + "  " * level + "]")


def _item(v: Any, level: int, out: list[str], memo: dict[int, tuple[Any, str]]) -> None:
    if type(v) in _LEAF:
        out.append(_scalar(v))
    elif isinstance(v, (dict, list, tuple)):
        _emit(v, level, out, memo)
    elif isinstance(v, Encoded):
        out.extend(v.json_chunks(level))
    else:
        out.append(_ENCODER.encode(v))


#: Containers this shallow are streamed item by item; deeper ones are written whole
#: (a hinge's record, a rivet's), which costs no generator frame per small value.
_STREAM_DEPTH = 2


def _stream(v: Any, level: int, memo: dict[int, tuple[Any, str]]) -> Iterator[str]:
    """The text of ``v`` at indent ``level`` in chunks, as :func:`_item` writes it."""
    if isinstance(v, Encoded):
        yield from v.json_chunks(level)
        return
    items = v.values() if isinstance(v, dict) else v if isinstance(v, (list, tuple)) else None
    if (items is None or not v or _is_points(v)
            or (level >= _STREAM_DEPTH and not any(isinstance(x, Encoded) for x in items))):
        out: list[str] = []
        _item(v, level, out, memo)
        yield "".join(out)
        return
    pad = ",\n" + "  " * (level + 1)
    sep = pad[1:]
    if isinstance(v, dict):
        yield "{"
        for key, item in v.items():
            yield sep + _STR(str(key)) + ": "
            sep = pad
            yield from _stream(item, level + 1, memo)
        yield "\n" + "  " * level + "}"
    else:
        yield "["
        for item in v:
            yield sep
            sep = pad
            yield from _stream(item, level + 1, memo)
        yield "\n" + "  " * level + "]"


def json_chunks(value: Any) -> Iterator[str]:
    """:func:`json_text` of ``value`` in chunks, for :func:`write_file` to write as they
    come: the text of a large manifest is never whole in memory."""
    yield from _stream(value, 0, {})
    yield "\n"


def json_text(value: Any) -> str:
    """``value`` as JSON indented by two, except that a list of points (a GeoJSON ring,
    a hinge line) is one line: as diffable as full indentation, and written by the
    C encoder (``json.dumps(indent=...)`` runs in Python, about 1 s for a 100-link chain).

    >>> print(json_text({"a": [1, 2], "ring": [[0.0, 0.0], [1.0, 0.5]]}).strip())
    {
      "a": [
        1,
        2
      ],
      "ring": [[0.0, 0.0], [1.0, 0.5]]
    }
    """
    return "".join(json_chunks(value))


def finite(value: Any) -> Any:
    """``value`` with every float that is not finite (NaN, infinities, numpy's too) as ``None``:
    JSON has no NaN, and ``json.dumps`` would write one that no JSON reader reads.

    >>> finite({"a": [1.0, float("nan")], "b": float("inf"), "c": "x"})
    {'a': [1.0, None], 'b': None, 'c': 'x'}
    """
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    if isinstance(value, float) or type(value).__name__ in ("float64", "float32", "float16"):
        f = float(value)
        return f if math.isfinite(f) else None
    return value


def dumps(value: Any, **kw: Any) -> str:
    """``json.dumps`` of :func:`finite` ``value``: always JSON (what every ``--json`` and JSON
    output of both tools prints)."""
    return json.dumps(finite(value), allow_nan=False, **kw)


__all__ = ["Encoded", "dumps", "finite", "json_chunks", "json_text"]
