"""Helpers for tests that tamper with model files."""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Callable
from typing import Any


def rewrite_meta(src: bytes, edit: Callable[[dict[str, Any]], Any]) -> bytes:
    """A model file's bytes with ``edit`` applied to its ``meta.json`` (every other member as it was)."""
    zin = zipfile.ZipFile(io.BytesIO(src))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "meta.json":
                meta = json.loads(data)
                edit(meta)
                data = json.dumps(meta).encode()
            zout.writestr(info, data)
    return buf.getvalue()
