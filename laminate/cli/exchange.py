"""``laminate import`` (a drawing to a plain TOML design) and ``laminate export DESIGN
--format FORMAT --out FILE`` (the design in another tool's format).

Each export format is one entry of :data:`EXPORTERS`, a function ``(build, out, root, pose)
-> files`` whose work lives in its module of ``laminate.io``; this command only parses,
builds and reports.  A format that lists a marker in :data:`_MARKERS` replaces an
existing ``--out`` only when that file holds the marker (an earlier export of ours),
never a file of the user's.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Callable, Optional

import typer

from laminate.cli._common import fail
from laminate.cli.options import DesignArg, DrawingScaleOpt, DrawingUnitsOpt, ParamOpt, SnapOpt, default_output, fold_opt


def _fold(build, out: Path, root: str | None, pose: dict[str, float]) -> list[Path]:
    from laminate.io.fold import write

    return [write(build.design, out)]


def _mjcf(build, out: Path, root: str | None, pose: dict[str, float]) -> list[Path]:
    from laminate.io.mjcf import design_model, write_mjcf

    model = design_model(build, root=root, mesh_prefix=out.stem, pose=pose)
    _guard_beside(out, model.meshes, _MARKERS["mjcf"])
    write_mjcf(model, out)
    return [out, *(out.parent / m for m in model.meshes)]


def _urdf(build, out: Path, root: str | None, pose: dict[str, float]) -> list[Path]:
    from laminate.io.urdf import urdf_model, write_urdf

    model = urdf_model(build, root=root, mesh_prefix=out.stem)
    _guard_beside(out, model.meshes, _MARKERS["urdf"])
    write_urdf(model, out)
    return [out, *(out.parent / m for m in model.meshes)]


#: ``--format`` name -> exporter.
EXPORTERS: dict[str, Callable[..., list[Path]]] = {"fold": _fold, "mjcf": _mjcf, "urdf": _urdf}
_SUFFIX = {"fold": ".fold", "mjcf": ".xml", "urdf": ".urdf"}
#: Formats that store no pose: why ``--fold`` is refused for them.
_NO_POSE = {"fold": "--fold: a FOLD export is the flat crease pattern (its fold angles are the hinges' ranges)",
            "urdf": "--fold: URDF has no stored poses (give the joint angles to your ROS tools)"}
#: What an earlier export of ours holds in its first kilobyte.
_MARKERS = {"fold": '"file_creator": "laminate export"', "mjcf": "exported by `laminate export` (format mjcf)",
            "urdf": "exported by `laminate export` (format urdf)"}


def _guard_beside(out: Path, names, marker: str) -> None:
    """Mesh files beside ``out`` may only replace those of an earlier export of ours to ``out``."""
    from laminate.errors import DesignError

    ours = out.is_file() and marker in out.read_bytes()[:4096].decode("utf-8", "replace")
    for name in names:
        if (out.parent / name).exists() and not ours:
            raise DesignError(f"{out.parent / name}: exists and was not written by laminate export; "
                              "choose another --out")

#: First line of a TOML file ``laminate import`` writes; only such a file is replaced.
IMPORT_MARK = "written by laminate import"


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
    snap: SnapOpt = 0.001,
    drawing_units: DrawingUnitsOpt = None,
    drawing_scale: DrawingScaleOpt = None,
) -> None:
    """Write a drawing's design as plain TOML: bodies with outlines, holes, slits and rivets; hinges with ranges."""
    from laminate.cli._common import echo_notes, warn_unused_snap
    from laminate.cli.build import drawing_options
    from laminate.errors import DesignError
    from laminate.io.toml import dumps
    from laminate.design.parse import design_from_mapping
    from laminate.loading import design_mapping_of, part_loader

    try:
        mapping = design_mapping_of(drawing, snap, drawing_options(drawing_units, drawing_scale))
        warn_unused_snap(drawing, snap)
        d = design_from_mapping(mapping, source=str(drawing), load_part=part_loader(drawing, snap))
        notes = mapping.get("notes", {})
        echo_notes(notes.get("drawing_notes", ()) if isinstance(notes, dict) else ())
        text = dumps(mapping, f"{IMPORT_MARK} from {drawing.name}; `laminate build` makes the same cut files")
        _guard(out, IMPORT_MARK)
        _atomic_write(out, text)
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
        d = _load(design, param or [], snap, drawing_units, drawing_scale)
        target = out if out is not None else default_output(design, d.name, None, _SUFFIX.get(format, ""))
        _guard_export(target, _SUFFIX.get(format), _MARKERS.get(format))
        files = EXPORTERS[format](build(d), target, root, pose)
    except (DesignError, ValueError) as exc:
        raise fail(str(exc)) from None
    except OSError as exc:
        raise fail(os_error(exc, target if target is not None else design)) from None
    extra = f" ({len(files) - 1} files beside it)" if len(files) > 1 else ""
    typer.echo(f"{d.name}: wrote {files[0]}{extra}")


def _guard_export(out: Path, suffix: str | None, marker: str | None) -> None:
    from laminate.errors import DesignError

    if out.is_dir():
        raise DesignError(f"--out {out} is a folder; give a file name such as {out / ('design' + (suffix or ''))}")
    if suffix and out.suffix != suffix:
        raise DesignError(f"{out}: an export in this format is a {suffix} file; name --out accordingly")
    if marker and out.exists() and marker not in out.read_bytes()[:4096].decode("utf-8", "replace"):
        raise DesignError(f"{out}: exists and was not written by laminate export; choose another --out")


def register(app: typer.Typer) -> None:
    app.command("import")(import_cmd)
    app.command("export")(export_cmd)
