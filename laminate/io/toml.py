"""Design mappings written as TOML text (what ``laminate import`` saves).

Floats are written with ``repr``, which TOML reads back to the same float, so a
written design builds exactly the cut files the mapping does.

>>> import tomllib
>>> m = {"name": "x", "sheet": {"margin": 0.1}, "bodies": [{"name": "a", "holes": [{"center": [1.0, 2.0], "diameter": 0.3}]}]}
>>> tomllib.loads(dumps(m)) == m
True
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from typing import Any

_BARE = re.compile(r"[A-Za-z0-9_-]+")


def _key(k: str) -> str:
    return k if _BARE.fullmatch(k) else json.dumps(k)  # fullmatch: "a\n" is no bare key ($ matches before \n)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"TOML cannot hold {v!r}")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{_key(str(k))} = {_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def _is_table_array(v: Any) -> bool:
    return isinstance(v, (list, tuple)) and bool(v) and all(isinstance(x, Mapping) for x in v)


def _table(lines: list[str], path: list[str], table: Mapping[str, Any], header: str | None) -> None:
    simple = [(k, v) for k, v in table.items() if not isinstance(v, Mapping) and not _is_table_array(v)]
    if header is not None:
        lines.append("")
        lines.append(header)
    lines += [f"{_key(str(k))} = {_value(v)}" for k, v in simple]
    for k, v in table.items():
        sub = path + [_key(str(k))]
        if isinstance(v, Mapping):
            _table(lines, sub, v, f"[{'.'.join(sub)}]")
        elif _is_table_array(v):
            for item in v:
                _table(lines, sub, item, f"[[{'.'.join(sub)}]]")


def dumps(mapping: Mapping[str, Any], comment: str = "") -> str:
    """``mapping`` (nested dicts, lists, numbers, strings) as TOML text."""
    lines = [f"# {line}" for line in comment.splitlines()]
    _table(lines, [], mapping, None)
    return "\n".join(lines).lstrip("\n") + "\n"


__all__ = ["dumps"]
