"""``laminate export DESIGN --format FORMAT --out FILE``: the design in another tool's format.

Each format is one entry of :data:`EXPORTERS`, a function ``(build, out, root, pose) -> files``
whose work lives in its module of ``laminate.io``; this command only parses, builds and
reports.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Callable, Optional

import typer


def _mjcf(build, out: Path, root: str | None, pose: dict[str, float]) -> list[Path]:
    from laminate.io.mjcf import design_model, write_mjcf

    model = design_model(build, root=root, mesh_prefix=out.stem, pose=pose)
    write_mjcf(model, out)
    return [out, *(out.parent / m for m in model.meshes)]


def _urdf(build, out: Path, root: str | None, pose: dict[str, float]) -> list[Path]:
    from laminate.errors import DesignError
    from laminate.io.urdf import urdf_model, write_urdf

    if pose:
        raise DesignError("--fold: URDF has no stored poses (give the joint angles to your ROS tools)")
    model = urdf_model(build, root=root, mesh_prefix=out.stem)
    write_urdf(model, out)
    return [out, *(out.parent / m for m in model.meshes)]


#: ``--format`` name -> exporter.
EXPORTERS: dict[str, Callable[..., list[Path]]] = {"mjcf": _mjcf, "urdf": _urdf}
_SUFFIX = {"mjcf": ".xml", "urdf": ".urdf"}


def export_cmd(
    design: Annotated[Path, typer.Argument(help="A design file: designs/NAME.toml or designs/NAME.py.")],
    format: Annotated[str, typer.Option("--format", "-f", help=f"One of: {', '.join(EXPORTERS)}.")],
    out: Annotated[Optional[Path], typer.Option(help="File to write (default output/<name>.<ext>); "
                                                     "meshes go beside it.")] = None,
    root: Annotated[Optional[str], typer.Option(help="Body fixed to the world when the design has no "
                                                     "mounts (default: the first).")] = None,
    fold: Annotated[
        Optional[list[str]],
        typer.Option("--fold", help="NAME=DEG: a hinge or mount angle; mjcf stores the solved pose as "
                                    "keyframe 'pose'; repeatable."),
    ] = None,
    param: Annotated[
        Optional[list[str]],
        typer.Option("--param", "-p", help="key=value passed to a Python design's design(**params); repeatable."),
    ] = None,
) -> None:
    """Export the design for another tool: mjcf (a MuJoCo model with STL meshes) or urdf (tree mechanisms)."""
    from laminate.cli.build import _load
    from laminate.cli.preview import parse_folds
    from laminate.errors import DesignError
    from laminate.manufacture import build

    def fail(message: str) -> typer.Exit:
        typer.echo(f"error: {message}", err=True)
        return typer.Exit(2)

    if format not in EXPORTERS:
        raise fail(f"--format '{format}' is unknown (formats: {', '.join(EXPORTERS)})")
    try:
        pose = parse_folds(fold or [])
        d = _load(design, param or [])
        target = out if out is not None else Path("output") / f"{d.name}{_SUFFIX.get(format, '')}"
        if target.is_dir():
            raise DesignError(f"--out {target} is a folder; give a file name such as {target / (d.name + '.xml')}")
        files = EXPORTERS[format](build(d), target, root, pose)
    except (DesignError, ValueError) as exc:
        raise fail(str(exc)) from None
    except OSError as exc:
        raise fail(f"{exc.filename or ''}: {exc.strerror}") from None
    typer.echo(f"{d.name}: wrote {files[0]} ({len(files) - 1} mesh files beside it)")


def register(app: typer.Typer) -> None:
    app.command("export")(export_cmd)
