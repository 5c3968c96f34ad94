"""The ``spm`` commands' files, read and written only through laminate's one reader and one writer.

Every input goes through :mod:`laminate.io.reader` (regular files only, sizes bounded)
and every output through :mod:`laminate.io.folder` (a ``mkstemp`` temporary beside the
destination moved into place with ``os.replace``; never through a link; the umask
honoured): :func:`read_bytes` and friends are its reader, :func:`write_file` and
:func:`save_figure` its writers of single files.  A single file is replaced only when
it carries spm's mark for its kind, or with ``--force``:

- a PNG figure: its ``Software`` text chunk says :data:`PNG_SOFTWARE`;
- a model file: a zip whose ``meta.json`` says ``format = "spm-inverse-model"``
  (:func:`spm_mechanism.identification.models.is_model_file`);
- a data set: its sidecar ``DATA.csv.json`` lists the data set's columns
  (:func:`spm_mechanism.dataset.is_dataset_file`);
- a CSV of predictions carries no mark: an existing one needs ``--force``.

A folder (``spm track --out``, ``spm reproduce --out``) is written whole by
:func:`output_folder`, with a ``manifest.json`` listing its files: an existing folder is
replaced only when it is an earlier output of the same kind (laminate's rule).  A study's
folder, written file by file and resumable, is recognised by its ``study.json``
(:mod:`spm_mechanism.studies.study_engine`); :func:`write_into` replaces one file there.

No numpy and no other part of the package are imported here, so every part can use it.
May import laminate (its reader and writer only).
"""

from __future__ import annotations

import io
import os
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Union

from laminate.io.folder import (FORMAT_VERSION, OutputError, check_destination, check_file, make_folder,
                                remove_empty_folder, remove_file, replace_folder, shared_mode, staging, write_files,
                                write_into, write_manifest)
from laminate.io.folder import write_file as write_new
from laminate.io.jsontext import dumps as json_text
from laminate.io.reader import InputError, read_bytes, read_head, read_text

#: The ``Software`` text chunk of every PNG figure spm writes: its mark.
PNG_SOFTWARE = "spm_mechanism (spm)"
_PNG_MARK = b"Software\x00" + PNG_SOFTWARE.encode()
Data = Union[bytes, Iterable[str]]


def png_is_ours(path: Path) -> bool:
    """Whether ``path`` is a PNG figure spm wrote (its text chunk, within the first 4 KiB)."""
    try:
        head = read_head(path, 4096)
    except OSError:
        return False
    return head.startswith(b"\x89PNG") and _PNG_MARK in head


def png_bytes(fig: Any, dpi: int = 110, tight: bool = True) -> bytes:
    """A matplotlib figure as PNG bytes, marked as spm's (:data:`PNG_SOFTWARE`)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight" if tight else None,
                metadata={"Software": PNG_SOFTWARE})
    return buf.getvalue()


def write_file(path: str | os.PathLike[str], data: Data, ours: Callable[[Path], bool] | None = None, *,
               force: bool = False, option: str = "--out") -> Path:
    """Write one file whole (see :func:`laminate.io.folder.write_files`); an existing file
    only when ``ours`` recognises it or ``force``."""
    p = Path(path)
    write_files({p: data}, ours, force=force, option=option, by="spm")
    return p


def write_together(files: Mapping[Path, Data], ours: Callable[[Path], bool] | None = None, *,
                   force: bool = False, option: str = "--out") -> list[Path]:
    """Write the files of one output together (a data set and its sidecar), the last one last."""
    return write_files(files, ours, force=force, option=option, by="spm")


def save_figure(fig: Any, path: str | os.PathLike[str], *, force: bool = False, option: str = "--out",
                dpi: int = 110, tight: bool = True) -> Path:
    """Write a matplotlib figure to ``path`` as PNG (110 dpi, tight), replacing only a figure of spm's."""
    return write_file(path, png_bytes(fig, dpi, tight), png_is_ours, force=force, option=option)


def check_output(path: str | os.PathLike[str], ours: Callable[[Path], bool] | None = None, *, force: bool = False,
                 option: str = "--out") -> Path:
    """Refuse now, before any work, a ``path`` the writer would refuse at the end."""
    p = Path(path)
    check_file(p, ours, force=force, option=option, by="spm")
    return p


@contextmanager
def output_folder(out: str | os.PathLike[str], kind: str, manifest: Mapping[str, Any] | None = None) -> Iterator[Path]:
    """A folder written whole: the temporary folder to write into (with :func:`write_new`);
    when the block ends without an error, ``manifest.json`` (``kind``, the files) is
    written and the folder moved into place; on any error nothing is left behind."""
    from spm_mechanism import __version__

    dest = Path(out)
    with staging(dest, kind) as tmp:
        yield tmp
        write_manifest(tmp, {"kind": kind, "format_version": FORMAT_VERSION, "tool_version": __version__,
                             **(manifest or {})})
        replace_folder(tmp, dest, kind)


def check_folder(out: str | os.PathLike[str], kind: str) -> None:
    """Refuse now an ``out`` that exists and is not an earlier output folder of ``kind``."""
    check_destination(Path(out), kind)


__all__ = ["InputError", "OutputError", "PNG_SOFTWARE", "check_folder", "check_output", "json_text", "make_folder",
           "output_folder",
           "png_bytes", "png_is_ours", "read_bytes", "read_head", "read_text", "remove_empty_folder", "remove_file",
           "save_figure", "shared_mode", "write_file", "write_into", "write_new", "write_together"]
