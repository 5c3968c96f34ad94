"""``laminate build``, ``laminate validate`` and ``laminate layups``."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Annotated, Any

import typer

from laminate.cli._common import console, echo_notes, fail, json_text, os_error, plural, warn_unused_snap
from laminate.cli._table import TableSpec, print_tables
from laminate.cli.options import (
    DesignArg, DrawingScaleOpt, DrawingUnitsOpt, ParamOpt, SnapOpt, default_output, json_flag, out_dir,
)


_MAX_ROWS = 40  # rows of the hinge and relief tables; the manifest has every one


def _params(params: list[str]) -> dict[str, Any]:
    from laminate.loading import parse_param

    return dict(parse_param(p) for p in params)


def drawing_options(units: str | None, scale: float | None):
    """``--drawing-units`` / ``--drawing-scale`` as :class:`laminate.drawing.DrawingOptions` (``None`` when neither)."""
    if units is None and scale is None:
        return None
    from laminate.drawing import DrawingOptions

    return DrawingOptions(units, scale)


def _load(design: Path, params: list[str], snap: float = 0.001, units: str | None = None,
          scale: float | None = None, *, folds: Iterable[str] | None = None):
    """The design, its notes printed; ``folds`` (the ``--fold`` names, for a command that will
    fold it) are checked against its hinges and its loops against the limit before any build."""
    from laminate.loading import load

    d = load(design, _params(params), snap=snap, drawing=drawing_options(units, scale))
    warn_unused_snap(design, snap)
    echo_notes(d.notes.get("drawing_notes", ()) if hasattr(d.notes, "get") else ())
    if folds is not None:
        from laminate.fold.graph import check_fold_names, check_loops

        check_loops(d)
        check_fold_names(d, folds)
    return d


def summary_record(b, folder: Path | None = None, formats: tuple[str, ...] = ("dxf",)) -> dict[str, Any]:
    """The build summary as a JSON-able dict (what ``build --json`` prints; lengths mm)."""
    import math

    from laminate.io.manifest import rounded

    return rounded({
        "name": b.design.name,
        "folder": None if folder is None else str(folder),
        "kerf": b.kerf,
        "bodies": len(b.design.bodies),
        "layers": [{"index": lb.index, "name": lb.layer.name, "material": lb.layer.material.name,
                    "role": lb.layer.role, "thickness": lb.layer.thickness,
                    "cut_file": f"layers/{lb.file_name[:-4]}.{formats[0]}",
                    "cut_files": [f"layers/{lb.file_name[:-4]}.{f}" for f in formats],
                    "device_area": lb.device.area} for lb in b.layers],
        "hinges": [{"name": r.name, "bodies": list(r.bodies), "type": r.kind,
                    "range_deg": math.degrees(r.range_rad), "gap": r.gap, "required_gap": r.required_gap,
                    "length": r.line.length} for r in b.hinges],
    })


def _formats(text: str) -> tuple[str, ...]:
    from laminate.errors import DesignError
    from laminate.io import CUT_FORMATS

    out = tuple(dict.fromkeys(f.strip().lower() for f in text.split(",") if f.strip()))
    for f in out:
        if f not in CUT_FORMATS:
            raise DesignError(f"--format '{f}' unknown (formats: {', '.join(CUT_FORMATS)}; e.g. --format dxf,svg)")
    if not out:
        raise DesignError(f"--format '{text}' names no format (formats: {', '.join(CUT_FORMATS)})")
    return out


def summary_tables(b, formats: tuple[str, ...] = ("dxf",)) -> list[TableSpec]:
    """The tables ``laminate build`` prints: layers, hinges and supports (at most
    :data:`_MAX_ROWS` rows each; the manifest has every one)."""
    import math

    out = [TableSpec(
        title=f"{b.design.name}: {plural(len(b.layers), 'layer')}, {plural(len(b.design.bodies), 'body')}, "
              f"{plural(len(b.hinges), 'hinge')}"
              + (f", {plural(len(b.slits), 'slit')}" if b.slits else "")
              + (f", {plural(len(b.design.parts), 'part')}" if b.design.parts else "")
              + f", kerf {b.kerf:g} mm",
        columns=("layer", "material", "role", "mm", "cut file", "device mm^2"),
        rows=tuple((f"{lb.index:02d} {lb.layer.name}", lb.layer.material.name, lb.layer.role,
                    f"{lb.layer.thickness:g}", "layers/" + lb.file_name[:-4] + "." + "/".join(formats),
                    f"{lb.device.area:.1f}") for lb in b.layers))]
    if b.hinges:
        # A table of thousands of rows helps no one and takes seconds to lay out.
        rows = [(r.name, f"+-{math.degrees(r.range_rad):g}", f"{r.gap:.3f}", f"{r.required_gap:.3f}",
                 f"{r.line.length:.2f}") for r in b.hinges[:_MAX_ROWS]]
        if len(b.hinges) > _MAX_ROWS:
            rows.append((f"... {len(b.hinges) - _MAX_ROWS} more", "", "", "", "(manifest.json lists all)"))
        out.append(TableSpec("hinges", ("hinge", "range deg", "gap mm", "needs mm", "length mm"), tuple(rows)))
    if b.bridges:
        at: dict = {}
        for br in b.bridges:
            at.setdefault(br.vertex, []).append(br.hinge)
        reliefs = list(b.reliefs)
        rows = []
        for r in reliefs[:_MAX_ROWS]:
            hinges = at.get(r.center, [])
            rows.append((f"({r.center[0]:.2f}, {r.center[1]:.2f})", f"{r.diameter:.3f}", str(len(hinges)),
                         ", ".join(hinges)))
        if len(reliefs) > _MAX_ROWS:
            rows.append((f"... {len(reliefs) - _MAX_ROWS} more", "", "", "(manifest.json lists all)"))
        one, single = len(b.bridges) == 1, len(b.reliefs) == 1
        out.append(TableSpec(
            f"supports: {plural(len(b.bridges), 'bridge')} of {b.bridges[0].width:g} mm "
            f"{'holds the island' if one else 'hold the islands'} in the first pass; "
            f"{plural(len(b.reliefs), 'vertex relief')} in the release {'cuts' if single else 'cut'} "
            f"{'it' if one else 'them'} free",
            ("relief at", "diameter mm", "bridges", "across hinges"), tuple(rows)))
    return out


def _summary(b, formats: tuple[str, ...] = ("dxf",)) -> None:
    print_tables(summary_tables(b, formats))


OutOpt = out_dir("output/<name>/")
KerfOpt = Annotated[float, typer.Option(metavar="MM", help="Laser kerf in mm; contours move half of it to the scrap side.")]


def build_cmd(
    design: DesignArg,
    out: OutOpt = None,
    kerf: KerfOpt = 0.0,
    param: ParamOpt = None,
    json_out: json_flag("the build summary") = False,
    format: Annotated[str, typer.Option("--format", metavar="FORMATS", help="Cut files: dxf, svg or dxf,svg.")] = "dxf",
    snap: SnapOpt = 0.001,
    drawing_units: DrawingUnitsOpt = None,
    drawing_scale: DrawingScaleOpt = None,
) -> None:
    """Build a design into per-layer DXF (or SVG) cut files, release.dxf, manifest.json and overview.png."""
    from laminate.errors import DesignError
    from laminate.manufacture.process import build

    folder: Path | None = None
    try:
        formats = _formats(format)
        params = _params(param or [])
        d = _load(design, param or [], snap, drawing_units, drawing_scale)
        b = build(d, kerf=kerf)
        from laminate.io import write_build

        folder = out if out is not None else default_output(design, d.name)
        folder = write_build(b, folder, design_file=design, params=params, formats=formats)
    except DesignError as exc:
        raise fail(str(exc)) from None
    except OSError as exc:
        raise fail(os_error(exc, folder if folder is not None else design)) from None
    warn_bed(b)
    if json_out:
        typer.echo(json_text(summary_record(b, folder, formats), indent=2))
        return
    _summary(b, formats)
    typer.echo(f"wrote {folder}/")


def warn_bed(b) -> None:
    """A ``warning:`` line on stderr when the sheet is larger than the laser's bed (``[sheet] bed``)."""
    x0, y0, x1, y1 = b.sheet.bounds
    sheet = b.design.sheet
    if not sheet.fits(x1 - x0, y1 - y0):
        from laminate.design.values import LASER_BED_MM

        bw, bh = sheet.bed
        which = ("the default 32 x 20 in bed of common laser cutters; [sheet] bed = [W, H] names yours"
                 if sheet.bed == LASER_BED_MM else "[sheet] bed")
        typer.echo(f"warning: the sheet is {x1 - x0:.0f} x {y1 - y0:.0f} mm, larger than a {bw:g} x {bh:g} mm "
                   f"laser bed ({which}): cut it in parts or on a larger bed", err=True)


def validate_cmd(
    design: DesignArg,
    kerf: KerfOpt = 0.0,
    param: ParamOpt = None,
    snap: SnapOpt = 0.001,
    drawing_units: DrawingUnitsOpt = None,
    drawing_scale: DrawingScaleOpt = None,
) -> None:
    """Run every check of a build without writing anything."""
    from laminate.errors import DesignError
    from laminate.manufacture.process import build

    try:
        b = build(_load(design, param or [], snap, drawing_units, drawing_scale, folds=()), kerf=kerf)
        from laminate.fold.graph import fold_mechanism

        mech = fold_mechanism(b)
    except DesignError as exc:
        raise fail(str(exc)) from None
    except OSError as exc:
        raise fail(os_error(exc, design)) from None
    warn_bed(b)
    typer.echo(f"ok: {b.design.name}: {plural(len(b.design.bodies), 'body')}, {plural(len(b.hinges), 'hinge')}, "
               f"{plural(len(b.layers), 'layer')}, each one piece after its first pass")
    mounts = ", ".join(j.name for j in mech.joints if j.kind == "mount")
    loops = len(mech.loops)
    typer.echo(f"mechanism: {mech.dof} degrees of freedom ({plural(len(b.hinges), 'hinge')}"
               + (f", mounts {mounts}" if mounts else "")
               + f", {plural(loops, 'closed loop')})")


def layups_cmd() -> None:
    """List the preset layups with their layers and thicknesses."""
    from rich.table import Table

    from laminate.layup import PRESETS, hinge_lever_arm, lever_arms

    con = console()
    for lay in PRESETS.values():
        below, above = lever_arms(lay)
        t = Table(title=f"{lay.name}: {lay.thickness:.3f} mm, h = {below:.4f} / {above:.4f} mm "
                        f"(below / above), +-180 deg needs a {3.141592653589793 * hinge_lever_arm(lay):.3f} mm gap",
                  caption=lay.description, caption_justify="left")
        for col in ("#", "layer", "material", "role", "thickness mm"):
            t.add_column(col)
        for i, layer in enumerate(lay.layers):
            t.add_row(f"{i:02d}", layer.name, layer.material.name, layer.role, f"{layer.thickness:g}")
        con.print(t)


def register(app: typer.Typer) -> None:
    app.command("build")(build_cmd)
    app.command("validate")(validate_cmd)
    app.command("layups")(layups_cmd)
