"""Formats at the edge: DXF cut files, the manifest, pictures, meshes.

:func:`write_build` writes a whole build folder atomically: everything goes into a
temporary folder beside the destination, which is moved into place only when
complete, so a failure never leaves a half-written output.  The folder machinery
(recognising an earlier output, staging, writing only inside) is
:mod:`laminate.io.folder`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from laminate.io.folder import check_destination, replace_folder, staging, write_file, write_manifest

if TYPE_CHECKING:  # the writer and the reader of this package load without the geometry core
    from laminate.manufacture.values import Build


#: Cut file formats ``laminate build --format`` writes.
CUT_FORMATS = ("dxf", "svg")


def write_build(build: Build, out_dir: str | os.PathLike[str], *, design_file: str | os.PathLike[str] | None = None,
                params: dict[str, Any] | None = None, formats: tuple[str, ...] = ("dxf",)) -> Path:
    """Write layers/NN-name.dxf (and/or .svg, by ``formats``), release.dxf (.svg),
    overview.png and manifest.json into ``out_dir``.

    ``design_file`` (and the ``params`` a Python design got) go into the manifest
    with the file's sha256.
    """
    from laminate.errors import DesignError
    from laminate.io import manifest, picture

    if not formats:
        raise DesignError(f"no cut file format given (formats: {', '.join(CUT_FORMATS)})")
    for f in formats:
        if f not in CUT_FORMATS:
            raise DesignError(f"unknown cut file format '{f}' (formats: {', '.join(CUT_FORMATS)})")
    out = Path(out_dir)
    check_destination(out, "laminate build")  # before the work, not only at the end
    files: dict[str, bytes] = {}
    if "dxf" in formats:
        from laminate.io import dxf

        files.update(dxf.render(build))
    if "svg" in formats:
        from laminate.io import svg

        files.update(svg.render(build))
    files["overview.png"] = picture.overview_png(build)
    doc = manifest.manifest(build, design_file=design_file, params=params, formats=formats, encoded=True)
    with staging(out, "laminate build") as tmp:
        for rel, data in files.items():
            write_file(tmp, rel, data)
        write_manifest(tmp, doc)
        replace_folder(tmp, out, "laminate build")
    return out


__all__ = ["CUT_FORMATS", "check_destination", "replace_folder", "write_build"]
