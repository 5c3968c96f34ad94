"""``laminate materials``: every material with its properties and where each figure comes from."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer


_KEYS = {"youngs_modulus": "modulus", "shear_modulus": "shear_modulus", "strain_limit": "strain_limit",
         "density": "density", "color": "color"}


def _fmt(v: float | None, factor: float, digits: str) -> str:
    return "-" if v is None else format(v * factor, digits)


def materials_cmd(
    design: Annotated[Optional[Path], typer.Argument(help="Also list this design's materials (with its own tables).")] = None,
) -> None:
    """List the built-in materials, each with its aliases, (and a design's own) with density, moduli, strain limit,
    colour and where the figures come from."""
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from laminate.errors import DesignError
    from laminate.materials import catalogue

    # An alias shares its material's figures and sources: named under it, not repeated in a row of its own.
    aliases: dict[str, list[str]] = {}
    for name, m, note in catalogue():
        if note.startswith("alias of "):
            aliases.setdefault(m.name, []).append(name)
    rows = [(n, m, note) for n, m, note in catalogue() if not note.startswith("alias of ")]
    title = "materials (density kg/m^3, moduli GPa; '-' = not given)"
    if design is not None:
        from laminate.loading import load

        try:
            d = load(design)
        except DesignError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(2) from None
        seen: dict[str, object] = {}
        for layer in d.layup.layers:
            seen.setdefault(layer.material.name, (layer.material, f"layer {layer.name}"))
        aliases = {}
        rows = [(n, m, f"in {d.name}: " + ", ".join(
            f"layer {ly.name}" for ly in d.layup.layers if ly.material.name == n)) for n, (m, _) in seen.items()]
        title = f"materials of {d.name} (density kg/m^3, moduli GPa; '-' = not given)"
    t = Table(title=title, show_lines=True)
    for col in ("material", "density", "modulus", "shear", "strain limit", "colour", "where the figures come from"):
        t.add_column(col, overflow="fold", max_width=22 if col == "material" else None)
    for name, m, note in rows:
        own = [f"{_KEYS.get(prop, prop)}: {where}" for prop, where in m.origins]
        source = escape("; ".join(x for x in (note, *own, ("rest: " if own else "") + m.source) if x))
        label = escape(name) + (f"\n[dim]aliases: {escape(', '.join(aliases[name]))}[/dim]" if name in aliases else "")
        t.add_row(label, _fmt(m.density, 1000.0, ".0f"), _fmt(m.youngs_modulus, 1e-3, ".3g"),
                  _fmt(m.shear_modulus, 1e-3, ".3g"), _fmt(m.strain_limit, 1.0, ".3g"), m.color, source)
    Console(width=max(Console().width, 140)).print(t)


def register(app: typer.Typer) -> None:
    app.command("materials")(materials_cmd)
