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
from typing import Any

from laminate.io.folder import check_destination, replace_folder, staging, write_file, write_manifest
from laminate.manufacture import Build


def write_build(build: Build, out_dir: str | os.PathLike[str], *, design_file: str | os.PathLike[str] | None = None,
                params: dict[str, Any] | None = None) -> Path:
    """Write layers/NN-name.dxf, release.dxf, overview.png and manifest.json into ``out_dir``.

    ``design_file`` (and the ``params`` a Python design got) go into the manifest
    with the file's sha256.
    """
    from laminate.io import dxf, manifest, picture

    out = Path(out_dir)
    check_destination(out, "laminate build")  # before the work, not only at the end
    files = dict(dxf.render(build))
    files["overview.png"] = picture.overview_png(build)
    doc = manifest.manifest(build, design_file=design_file, params=params)
    with staging(out, "laminate build") as tmp:
        for rel, data in files.items():
            write_file(tmp, rel, data)
        write_manifest(tmp, doc)
        replace_folder(tmp, out, "laminate build")
    return out


__all__ = ["check_destination", "replace_folder", "write_build"]
