"""``laminate import`` (a drawing to a plain TOML design) and ``laminate export``
(a design to another program's format).

``export --format`` dispatches on :data:`EXPORTS`: a format is one :class:`Export`
naming the ``laminate.io`` module and function that write it, ``write(design, out) -> Path``
(atomically), its file suffix, and the marker an earlier export of ours holds in its
first kilobyte (an existing file without it is the user's and is never replaced).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Optional

import typer


@dataclass(frozen=True, slots=True)
class Export:
    """One ``laminate export --format``: where its writer lives and what it writes."""

    module: str
    function: str
    suffix: str
    what: str
    marker: str


#: Export formats by ``--format`` name.
EXPORTS: dict[str, Export] = {
    "fold": Export("laminate.io.fold", "write", ".fold", "FOLD 1.2 crease pattern (Origami Simulator, Rabbit Ear)",
                   '"file_creator": "laminate export"'),
}

#: First line of a TOML file ``laminate import`` writes; only such a file is replaced.
IMPORT_MARK = "written by laminate import"


def _fail(message: str) -> typer.Exit:
    typer.echo(f"error: {message}", err=True)
    return typer.Exit(2)


def _guard(out: Path, mark: str | None) -> None:
    """Refuse an ``out`` that exists and is not a file this command wrote."""
    from laminate.errors import DesignError

    if out.is_dir():
        raise DesignError(f"{out}: is a folder; give a file name to --out")
    if out.exists():
        head = out.read_bytes()[:200].decode("utf-8", "replace")
        if mark is None or not head or mark not in head.splitlines()[0]:
            raise DesignError(f"{out}: exists and was not written by this command; choose another --out")


def _atomic_write(out: Path, text: str) -> None:
    import os
    import tempfile

    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    import os

    mask = os.umask(0)
    os.umask(mask)
    return mask


def import_cmd(
    drawing: Annotated[Path, typer.Argument(help="A drawing (.dxf, .svg, .fold) or a TOML design pointing at one.")],
    out: Annotated[Path, typer.Option(help="The TOML design to write.")],
    snap: Annotated[float, typer.Option(help="Segment ends closer than this (mm) are joined.")] = 0.001,
) -> None:
    """Write a drawing's design as plain TOML: bodies with outlines, holes and rivets; hinges with ranges."""
    from laminate.design import design_from_mapping
    from laminate.errors import DesignError
    from laminate.io.toml import dumps
    from laminate.loading import design_mapping_of

    try:
        mapping = design_mapping_of(drawing, snap)
        d = design_from_mapping(mapping, source=str(drawing))
        for note in mapping.get("notes", {}).get("drawing_notes", ()):
            typer.echo(f"note: {note}", err=True)
        text = dumps(mapping, f"{IMPORT_MARK} from {drawing.name}; `laminate build` makes the same cut files")
        _guard(out, IMPORT_MARK)
        _atomic_write(out, text)
    except DesignError as exc:
        raise _fail(str(exc)) from None
    except OSError as exc:
        raise _fail(f"{exc.filename or out}: {exc.strerror}") from None
    typer.echo(f"wrote {out}: {len(d.bodies)} bodies, {len(d.hinges)} hinges")


def export_cmd(
    design: Annotated[Path, typer.Argument(help="A design: .toml, .py or a drawing.")],
    format: Annotated[str, typer.Option("--format", help=f"One of: {', '.join(EXPORTS)}.")],
    out: Annotated[Optional[Path], typer.Option(help="File to write (default output/<name><suffix>).")] = None,
    param: Annotated[Optional[list[str]], typer.Option("--param", "-p", help="key=value for a Python design.")] = None,
) -> None:
    """Write a design in another program's format (fold: FOLD for Origami Simulator and Rabbit Ear)."""
    import importlib

    from laminate.errors import DesignError
    from laminate.loading import load, parse_param

    try:
        if format not in EXPORTS:
            raise DesignError(f"--format '{format}' unknown (formats: {', '.join(EXPORTS)})")
        spec = EXPORTS[format]
        d = load(design, dict(parse_param(p) for p in param or []))
        target = out if out is not None else Path("output") / f"{d.name}{spec.suffix}"
        _guard_export(target, spec)
        written = getattr(importlib.import_module(spec.module), spec.function)(d, target)
    except DesignError as exc:
        raise _fail(str(exc)) from None
    except OSError as exc:
        raise _fail(f"{exc.filename or ''}: {exc.strerror}") from None
    typer.echo(f"wrote {written}")


def _guard_export(out: Path, spec: Export) -> None:
    from laminate.errors import DesignError

    if out.is_dir():
        raise DesignError(f"{out}: is a folder; give a file name to --out")
    if out.suffix != spec.suffix:
        raise DesignError(f"{out}: an export in this format is a {spec.suffix} file; name --out accordingly")
    if out.exists() and spec.marker not in out.read_bytes()[:1024].decode("utf-8", "replace"):
        raise DesignError(f"{out}: exists and was not written by laminate export; choose another --out")


def register(app: typer.Typer) -> None:
    app.command("import")(import_cmd)
    app.command("export")(export_cmd)
