"""``laminate section DESIGN --line x0,y0,x1,y1``: a cross-section of the laminate along a line."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from laminate.cli.options import DesignArg, ParamOpt, SnapOpt, default_output, out_dir

LineOpt = Annotated[str, typer.Option(
    "--line", metavar="X0,Y0,X1,Y1", help="The line to cut along: its two ends in the design's plane, mm.")]


def parse_line(text: str) -> tuple[tuple[float, float], tuple[float, float]]:
    """``x0,y0,x1,y1`` (mm) as two points.

    >>> parse_line("0,10, 40,10")
    ((0.0, 10.0), (40.0, 10.0))
    """
    import math

    from laminate.errors import DesignError

    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 4 or not all(math.isfinite(v) for v in values):
        raise DesignError(f"--line '{text}' must be four numbers x0,y0,x1,y1 (mm), e.g. --line 0,10,40,10")
    from laminate.limits import check_length

    for v in values:
        check_length("--line coordinate", v)
    return (values[0], values[1]), (values[2], values[3])


def section_cmd(
    design: DesignArg,
    line: LineOpt,
    out: out_dir("output/<name>-section/") = None,
    param: ParamOpt = None,
    snap: SnapOpt = 0.001,
) -> None:
    """Write DIR/section.png and section.svg: the laminate cut along a line, every layer to scale in its
    material's colour, with hinge gaps, holes, per-layer cuts and slits."""
    from laminate.cli._common import fail, os_error
    from laminate.cli.build import _load, _params
    from laminate.errors import DesignError

    folder: Path | None = None
    try:
        ends = parse_line(line)
        d = _load(design, param or [], snap)
        from laminate.io.folder import FORMAT_VERSION, check_destination, replace_folder, staging, write_file
        from laminate.io.folder import write_manifest

        folder = out if out is not None else default_output(design, d.name, "section")
        check_destination(folder, "laminate section")  # before the work, not after
        from laminate.io.manifest import header, rounded
        from laminate.io.section import section_of, section_png, section_record, section_svg
        from laminate.manufacture.process import build

        section = section_of(build(d), ends)
        files = {"section.png": section_png(section), "section.svg": section_svg(section)}
        manifest = rounded({**header("laminate section", design, _params(param or [])),
                            "format_version": FORMAT_VERSION, **section_record(section)})
        with staging(folder, "laminate section") as tmp:
            for rel, data in files.items():
                write_file(tmp, rel, data)
            write_manifest(tmp, manifest)
            replace_folder(tmp, folder, "laminate section")
    except DesignError as exc:
        raise fail(str(exc)) from None
    except OSError as exc:
        raise fail(os_error(exc, folder if folder is not None else design)) from None
    crossed = sum(1 for lay in section.layers if lay.spans)
    typer.echo(f"wrote {folder}/ (section.png, section.svg: {section.length:.1f} mm across, "
               f"{crossed} of {len(section.layers)} layers with material on the line)")


def register(app: typer.Typer) -> None:
    app.command("section")(section_cmd)
