"""``laminate import`` (a drawing to a plain TOML design) and ``laminate export DESIGN
--format FORMAT --out FILE`` (the design in another tool's format).

Each export format is one entry of :data:`EXPORTERS`, a function ``(build, out, root, pose)
-> files`` whose work lives in its module of ``laminate.io``; this command only parses,
builds and reports.  Every file goes through the one writer (:mod:`laminate.io.folder`):
an existing ``--out``, or a mesh beside it, is replaced only when it is an earlier export
of ours (a FOLD's ``file_creator``, an MJCF's or URDF's comment, an STL's header, an
imported TOML's first line), or with ``--force``; never a link, a folder, a device or a pipe.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Callable, Optional

import typer

from laminate.cli._common import fail
from laminate.cli.options import (
    DesignArg, DrawingScaleOpt, DrawingUnitsOpt, ForceOpt, ParamOpt, SnapOpt, default_output, fold_opt,
)


def _fold(build, out: Path, root: str | None, pose: dict[str, float], force: bool) -> list[Path]:
    from laminate.io.fold import write

    return [write(build.design, out, force=force)]


def _mjcf(build, out: Path, root: str | None, pose: dict[str, float], force: bool) -> list[Path]:
    from laminate.io.mjcf import design_model, write_mjcf

    model = design_model(build, root=root, mesh_prefix=out.stem, pose=pose)
    write_mjcf(model, out, force=force)
    return [out, *(out.parent / m for m in model.meshes)]


def _urdf(build, out: Path, root: str | None, pose: dict[str, float], force: bool) -> list[Path]:
    from laminate.io.urdf import urdf_model, write_urdf

    model = urdf_model(build, root=root, mesh_prefix=out.stem)
    write_urdf(model, out, force=force)
    return [out, *(out.parent / m for m in model.meshes)]


#: ``--format`` name -> exporter.
EXPORTERS: dict[str, Callable[..., list[Path]]] = {"fold": _fold, "mjcf": _mjcf, "urdf": _urdf}
_SUFFIX = {"fold": ".fold", "mjcf": ".xml", "urdf": ".urdf"}
#: Formats that store no pose: why ``--fold`` is refused for them.
_NO_POSE = {"fold": "--fold: a FOLD export is the flat crease pattern (its fold angles are the hinges' ranges)",
            "urdf": "--fold: URDF has no stored poses (give the joint angles to your ROS tools)"}

#: First line of a TOML file ``laminate import`` writes; only such a file is replaced.
IMPORT_MARK = "written by laminate import"


def _is_import(path: Path) -> bool:
    """Whether ``path`` is a TOML design ``laminate import`` wrote (its first line says so)."""
    from laminate.io.reader import read_head

    try:
        head = read_head(path, 400).decode("utf-8", "replace")
    except OSError:
        return False
    return bool(head) and IMPORT_MARK in head.splitlines()[0]


def _is_export(fmt: str) -> Callable[[Path], bool]:
    """The writer's test of an earlier export of ``fmt`` (its mark, see :mod:`laminate.io.folder`)."""
    if fmt == "fold":
        from laminate.io.fold import is_fold_export

        return is_fold_export
    from laminate.io.mjcf import is_export

    return is_export


def import_cmd(
    drawing: Annotated[Path, typer.Argument(help="A drawing (.dxf, .svg, .fold) or a TOML design pointing at one.")],
    out: Annotated[Path, typer.Option(help="The TOML design to write.")],
    snap: SnapOpt = 0.001,
    drawing_units: DrawingUnitsOpt = None,
    drawing_scale: DrawingScaleOpt = None,
    force: ForceOpt = False,
) -> None:
    """Write a drawing's design as plain TOML: bodies with outlines, holes, slits and rivets; hinges with ranges."""
    from laminate.cli._common import echo_notes, warn_unused_snap
    from laminate.cli.build import drawing_options
    from laminate.errors import DesignError
    from laminate.io.toml import dumps
    from laminate.design.parse import design_from_mapping
    from laminate.loading import design_mapping_of, part_loader

    from laminate.io.folder import check_file, write_files

    try:
        if out.is_dir() and not out.is_symlink():
            raise DesignError(f"{out}: is a folder; give a file name to --out")
        check_file(out, _is_import, force=force)
        mapping = design_mapping_of(drawing, snap, drawing_options(drawing_units, drawing_scale))
        warn_unused_snap(drawing, snap)
        d = design_from_mapping(mapping, source=str(drawing), load_part=part_loader(drawing, snap))
        notes = mapping.get("notes", {})
        echo_notes(notes.get("drawing_notes", ()) if isinstance(notes, dict) else ())
        text = dumps(mapping, f"{IMPORT_MARK} from {drawing.name}; `laminate build` makes the same cut files")
        write_files({out: text.encode("utf-8")}, _is_import, force=force)
    except DesignError as exc:
        raise fail(str(exc)) from None
    except OSError as exc:
        raise fail(f"{exc.filename or out}: {exc.strerror}") from None
    typer.echo(f"wrote {out}: {len(d.bodies)} bodies, {len(d.hinges)} hinges")


def export_cmd(
    design: DesignArg,
    format: Annotated[str, typer.Option("--format", "-f", metavar="FORMAT", help=f"One of: {', '.join(EXPORTERS)}.")],
    out: Annotated[Optional[Path], typer.Option(metavar="FILE", help="File to write (default output/<name>.<ext>); "
                                                                     "mjcf and urdf meshes go beside it.")] = None,
    root: Annotated[Optional[str], typer.Option(metavar="BODY", help="Body fixed to the world when the design has no "
                                                                     "mounts (default: the first).")] = None,
    fold: fold_opt("A hinge or mount angle; mjcf stores the solved pose as keyframe 'pose'; repeatable.") = None,
    param: ParamOpt = None,
    snap: SnapOpt = 0.001,
    drawing_units: DrawingUnitsOpt = None,
    drawing_scale: DrawingScaleOpt = None,
    force: ForceOpt = False,
) -> None:
    """Export the design for another tool: fold (FOLD 1.2 for Origami Simulator and Rabbit Ear), mjcf (a MuJoCo
    model with STL meshes beside it) or urdf (tree mechanisms, for ROS)."""
    from laminate.cli._common import os_error
    from laminate.cli.build import _load
    from laminate.cli.preview import parse_folds
    from laminate.errors import DesignError
    from laminate.manufacture.process import build

    if format not in EXPORTERS:
        raise fail(f"--format '{format}' is unknown (formats: {', '.join(EXPORTERS)})")
    target: Path | None = None
    try:
        pose = parse_folds(fold or [])
        if pose and format in _NO_POSE:
            raise DesignError(_NO_POSE[format])
        d = _load(design, param or [], snap, drawing_units, drawing_scale, folds=list(pose) if pose else None)
        if format in ("mjcf", "urdf"):  # masses: every material needs a density, known before the build
            from laminate.materials import require

            require(d.layup, ("density",), f"laminate export -f {format}")
        target = out if out is not None else default_output(design, d.name, None, _SUFFIX.get(format, ""))
        _guard_export(target, format, force, [b.name for b in d.bodies])
        files = EXPORTERS[format](build(d), target, root, pose, force)
    except (DesignError, ValueError) as exc:
        raise fail(str(exc)) from None
    except OSError as exc:
        raise fail(os_error(exc, target if target is not None else design)) from None
    extra = f" ({len(files) - 1} files beside it)" if len(files) > 1 else ""
    typer.echo(f"{d.name}: wrote {files[0]}{extra}")


def _guard_export(out: Path, fmt: str, force: bool, bodies: list[str]) -> None:
    """Refuse, before the build, an ``--out`` (or a mesh beside it) the writer would refuse
    at the end (where they are checked again, before anything is written)."""
    from laminate.errors import DesignError
    from laminate.io.folder import check_file

    suffix = _SUFFIX.get(fmt)
    if out.is_dir() and not out.is_symlink():
        raise DesignError(f"--out {out} is a folder; give a file name such as {out / ('design' + (suffix or ''))}")
    if suffix and out.suffix != suffix:
        raise DesignError(f"{out}: an export in this format is a {suffix} file; name --out accordingly")
    check_file(out, _is_export(fmt), force=force, by="laminate export")
    if fmt in ("mjcf", "urdf"):
        from laminate.io.mjcf import is_export, mesh_files

        for mesh in mesh_files(out, bodies):
            check_file(mesh, is_export, force=force, by="laminate export")


def register(app: typer.Typer) -> None:
    app.command("import")(import_cmd)
    app.command("export")(export_cmd)
