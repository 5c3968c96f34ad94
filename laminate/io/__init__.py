"""Formats at the edge: DXF cut files, the manifest, pictures, meshes.

:func:`write_build` writes a whole build folder atomically: everything goes into a
temporary folder beside the destination, which is moved into place only when
complete, so a failure never leaves a half-written output.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from laminate.errors import DesignError
from laminate.manufacture import Build


def check_destination(out: Path, marker: str = "manifest.json", what: str = "an earlier build") -> None:
    """Refuse an ``out`` that exists and is not an earlier output of ours.

    An earlier output holds ``marker``; a non-empty folder without it is the
    user's, so a mistyped ``--out`` cannot delete their files.
    """
    if out.exists():
        if not out.is_dir():
            raise DesignError(f"{out}: exists and is not a folder; choose another --out")
        if any(out.iterdir()) and not (out / marker).is_file():
            raise DesignError(f"{out}: exists and is not {what} (no {marker}); choose another --out")


def replace_folder(tmp: Path, out: Path, marker: str = "manifest.json", what: str = "an earlier build") -> None:
    """Move the finished folder ``tmp`` to ``out``, replacing an earlier output there
    (see :func:`check_destination`)."""
    check_destination(out, marker, what)
    if out.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
        os.replace(out, old / out.name)
        os.replace(tmp, out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, out)


def write_build(build: Build, out_dir: str | os.PathLike[str]) -> Path:
    """Write layers/NN-name.dxf, release.dxf, manifest.json and overview.png into ``out_dir``."""
    from laminate.io import dxf, manifest, picture

    out = Path(out_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        dxf.write(build, tmp)
        manifest.write(build, tmp / "manifest.json")
        (tmp / "overview.png").write_bytes(picture.overview_png(build))
        replace_folder(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


__all__ = ["check_destination", "replace_folder", "write_build"]
