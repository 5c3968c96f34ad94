"""``laminate build``, ``laminate validate`` and ``laminate layups``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer


_MAX_ROWS = 40  # rows of the hinge and relief tables; the manifest has every one


def _fail(message: str) -> typer.Exit:
    typer.echo(f"error: {message}", err=True)
    return typer.Exit(2)


def _load(design: Path, params: list[str]):
    from laminate.loading import load_design, parse_param

    kwargs = dict(parse_param(p) for p in params)
    return load_design(design, **kwargs)


def _summary(b) -> None:
    import math

    from rich.console import Console
    from rich.table import Table

    console = Console()
    t = Table(title=f"{b.design.name}: {len(b.layers)} layers, {len(b.design.bodies)} bodies, "
                    f"{len(b.hinges)} hinges, kerf {b.kerf:g} mm")
    for col in ("layer", "material", "role", "mm", "cut file", "device mm^2"):
        t.add_column(col)
    for lb in b.layers:
        t.add_row(f"{lb.index:02d} {lb.layer.name}", lb.layer.material.name, lb.layer.role,
                  f"{lb.layer.thickness:g}", f"layers/{lb.file_name}", f"{lb.device.area:.1f}")
    console.print(t)
    if b.hinges:
        h = Table(title="hinges")
        for col in ("hinge", "range deg", "gap mm", "needs mm", "length mm"):
            h.add_column(col)
        # A table of thousands of rows helps no one and takes seconds to lay out.
        for r in b.hinges[:_MAX_ROWS]:
            h.add_row(r.name, f"+-{math.degrees(r.range_rad):g}", f"{r.gap:.3f}",
                      f"{r.required_gap:.3f}", f"{r.line.length:.2f}")
        if len(b.hinges) > _MAX_ROWS:
            h.add_row(f"... {len(b.hinges) - _MAX_ROWS} more", "", "", "", "(manifest.json lists all)")
        console.print(h)
    if b.bridges:
        s = Table(title=f"supports: {len(b.bridges)} bridges of {b.bridges[0].width:g} mm hold the islands in "
                        f"the first pass; {len(b.reliefs)} vertex reliefs in the release cut free them")
        for col in ("relief at", "diameter mm", "bridges", "across hinges"):
            s.add_column(col)
        at: dict = {}
        for br in b.bridges:
            at.setdefault(br.vertex, []).append(br.hinge)
        rows = list(b.reliefs)
        for r in rows[:_MAX_ROWS]:
            hinges = at.get(r.center, [])
            s.add_row(f"({r.center[0]:.2f}, {r.center[1]:.2f})", f"{r.diameter:.3f}", str(len(hinges)),
                      ", ".join(hinges))
        if len(rows) > _MAX_ROWS:
            s.add_row(f"... {len(rows) - _MAX_ROWS} more", "", "", "(manifest.json lists all)")
        console.print(s)


ParamOpt = Annotated[
    Optional[list[str]],
    typer.Option("--param", "-p", help="key=value passed to a Python design's design(**params); repeatable."),
]


def build_cmd(
    design: Annotated[Path, typer.Argument(help="A design file: designs/NAME.toml or designs/NAME.py.")],
    out: Annotated[Optional[Path], typer.Option(help="Output folder (default output/<name>/).")] = None,
    kerf: Annotated[float, typer.Option(help="Laser kerf in mm; contours move half of it to the scrap side.")] = 0.0,
    param: ParamOpt = None,
) -> None:
    """Build a design into per-layer DXF cut files, release.dxf, manifest.json and overview.png."""
    from laminate.errors import DesignError
    from laminate.manufacture import build

    try:
        d = _load(design, param or [])
        b = build(d, kerf=kerf)
        from laminate.io import write_build

        folder = write_build(b, out if out is not None else Path("output") / d.name)
    except DesignError as exc:
        raise _fail(str(exc)) from None
    except OSError as exc:
        raise _fail(f"{exc.filename or ''}: {exc.strerror}") from None
    _summary(b)
    typer.echo(f"wrote {folder}/")


def validate_cmd(
    design: Annotated[Path, typer.Argument(help="A design file: .toml or .py.")],
    kerf: Annotated[float, typer.Option(help="Laser kerf in mm.")] = 0.0,
    param: ParamOpt = None,
) -> None:
    """Run every check of a build without writing anything."""
    from laminate.errors import DesignError
    from laminate.manufacture import build

    try:
        b = build(_load(design, param or []), kerf=kerf)
        from laminate.fold_solve import fold_mechanism

        mech = fold_mechanism(b)
    except DesignError as exc:
        raise _fail(str(exc)) from None
    typer.echo(f"ok: {b.design.name}: {len(b.design.bodies)} bodies, {len(b.hinges)} hinges, "
               f"{len(b.layers)} layers, each one piece after its first pass")
    mounts = ", ".join(j.name for j in mech.joints if j.kind == "mount")
    loops = len(mech.loops)
    typer.echo(f"mechanism: {mech.dof} degrees of freedom ({len(b.hinges)} hinges"
               + (f", mounts {mounts}" if mounts else "")
               + f", {loops} closed loop{'' if loops == 1 else 's'})")


def layups_cmd() -> None:
    """List the preset layups with their layers and thicknesses."""
    from rich.console import Console
    from rich.table import Table

    from laminate.layup import PRESETS, hinge_lever_arm, lever_arms

    console = Console()
    for lay in PRESETS.values():
        below, above = lever_arms(lay)
        t = Table(title=f"{lay.name}: {lay.thickness:.3f} mm, h = {below:.4f} / {above:.4f} mm "
                        f"(below / above), +-180 deg needs a {3.141592653589793 * hinge_lever_arm(lay):.3f} mm gap",
                  caption=lay.description, caption_justify="left")
        for col in ("#", "layer", "material", "role", "thickness mm"):
            t.add_column(col)
        for i, layer in enumerate(lay.layers):
            t.add_row(f"{i:02d}", layer.name, layer.material.name, layer.role, f"{layer.thickness:g}")
        console.print(t)


def register(app: typer.Typer) -> None:
    app.command("build")(build_cmd)
    app.command("validate")(validate_cmd)
    app.command("layups")(layups_cmd)
