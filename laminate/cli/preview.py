"""``laminate preview``: the flat laminate (and a folded state) as GLB, STL and PNG."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from laminate.cli._common import fail, os_error


def _fail(message: str) -> typer.Exit:
    return fail(message)


def parse_folds(specs: list[str]) -> dict[str, float]:
    """``HINGE=DEG`` options as hinge name -> radians.

    >>> parse_folds(["a-b=90", "b-c=-45"]) == {"a-b": math.pi / 2, "b-c": -math.pi / 4}
    True
    """
    from laminate.errors import DesignError

    out: dict[str, float] = {}
    for spec in specs:
        name, sep, value = spec.rpartition("=")
        name = name.strip()
        if not sep or not name:
            raise DesignError(f"--fold '{spec}' must look like HINGE=DEG, e.g. base-arm=90")
        try:
            deg = float(value)
        except ValueError:
            raise DesignError(f"--fold {name}: angle '{value}' is not a number of degrees") from None
        if not math.isfinite(deg):
            raise DesignError(f"--fold {name}: angle {value} deg is not finite")
        if name in out:
            raise DesignError(f"--fold {name} is given twice ({math.degrees(out[name]):g} and {deg:g} deg)")
        out[name] = math.radians(deg)
    return out


def write_preview(out: Path, states: dict[str, tuple], manifest: dict, extra: dict[str, bytes] | None = None) -> Path:
    """Write ``<state>.glb/.stl/.png`` for every state, ``extra`` files and manifest.json, atomically.

    ``states`` maps a file stem to ``(solids, title)``.
    """
    from laminate.io.folder import replace_folder, staging, write_file, write_manifest
    from laminate.io.mesh import to_glb, to_stl
    from laminate.io.render import render_png

    files = {}
    for stem, (solids, title) in states.items():  # everything computed before anything is written
        files[f"{stem}.glb"] = to_glb(solids)
        files[f"{stem}.stl"] = to_stl(solids)
        files[f"{stem}.png"] = render_png(solids, title=title)
    files.update(extra or {})
    from laminate.io.folder import FORMAT_VERSION

    kind = str(manifest.get("kind", "laminate preview"))
    manifest = {"kind": kind, "format_version": FORMAT_VERSION, **manifest}
    with staging(out, kind) as tmp:
        for name, data in files.items():
            write_file(tmp, name, data)
        write_manifest(tmp, manifest)
        replace_folder(tmp, out, kind)
    return out


def collision_records(found) -> list[dict]:
    """JSON records of :class:`laminate.io.mesh.Collision` values."""
    return [{"bodies": list(c.bodies), "volume_mm3": round(c.volume, 6),
             "layers": [list(p) for p in c.layers]} for c in found]


def print_collisions(found, what: str) -> None:
    """One line per colliding body pair, or a line saying there are none."""
    if not found:
        typer.echo(f"{what}: no collisions between bodies")
        return
    for c in found:
        typer.echo(f"{what}: bodies {c.bodies[0]} and {c.bodies[1]} collide: {c.volume:.3f} mm^3 "
                   f"over {len(c.layers)} layer pair(s), e.g. {c.layers[0][0]} / {c.layers[0][1]}")


def preview_cmd(
    design: Annotated[Path, typer.Argument(metavar="DESIGN", help="A design file: designs/NAME.toml or designs/NAME.py.")],
    out: Annotated[Optional[Path], typer.Option(
        metavar="DIR", help="Output folder (default output/<name>-preview/).")] = None,
    fold: Annotated[
        Optional[list[str]],
        typer.Option("--fold", metavar="HINGE=DEG", help="HINGE=DEG: fold a hinge (named first-second body) by DEG degrees; "
                                    "positive closes the top faces; repeatable."),
    ] = None,
    root: Annotated[Optional[str], typer.Option(help="Body that stays put when folding (default: the first).")] = None,
    hinge_model: Annotated[
        str, typer.Option(help="'arc': the flexure bends along a circular arc (the gap sizing's model); "
                               "'pin': an ideal pin in the flexible mid-plane.")
    ] = "arc",
    param: Annotated[
        Optional[list[str]],
        typer.Option("--param", "-p", metavar="KEY=VALUE",
                     help="key=value passed to a Python design's design(**params); repeatable."),
    ] = None,
) -> None:
    """Write the laminate as solids (one per body and layer): flat.glb, flat.stl, flat.png,
    and with --fold the folded state as folded.glb/.stl/.png, with a collision check."""
    from laminate.cli.build import _load, _params
    from laminate.errors import DesignError
    from laminate.manufacture import build

    folder: Path | None = None
    try:
        angles = parse_folds(fold or [])
        if hinge_model not in ("arc", "pin"):
            raise DesignError(f"--hinge-model '{hinge_model}' is unknown (use arc or pin)")
        d = _load(design, param or [])
        b = build(d)
        from laminate.io.mesh import collisions, flat_solids, folded_solids, hinged_pairs, summary

        flat = flat_solids(b)
        states = {"flat": (flat, f"{d.name}: flat")}
        from laminate.io.manifest import header, rounded

        manifest = {**header("laminate preview", design, _params(param or [])), "design": d.name,
                    "flat": summary(flat)}
        found = None
        if angles:
            folded = folded_solids(b, angles, root=root, model=hinge_model, solids=flat)  # type: ignore[arg-type]
            found = collisions(folded, hinged_pairs(b))
            pose = ", ".join(f"{k} {math.degrees(v):g}" for k, v in angles.items())
            states["folded"] = (folded, f"{d.name}: {pose} deg")
            manifest["folded"] = {
                **summary(folded),
                "root": root or d.bodies[0].name,
                "hinge_model": hinge_model,
                "fold_deg": {k: math.degrees(v) for k, v in angles.items()},
                "collisions": collision_records(found),
            }
        folder = out if out is not None else Path("output") / f"{d.name}-preview"
        folder = write_preview(folder, states, rounded(manifest))
    except (DesignError, ValueError) as exc:
        raise _fail(str(exc)) from None
    except OSError as exc:
        raise _fail(os_error(exc, folder if folder is not None else design)) from None
    except (RuntimeError, ArithmeticError, TypeError, IndexError, KeyError, MemoryError) as exc:
        # Mesh and render libraries fail in their own ways; the user still reads one line.
        raise _fail(f"{design}: the preview failed: {type(exc).__name__}: {exc}") from None
    typer.echo(f"{d.name}: {len(flat)} solids, {manifest['flat']['volume_mm3']:.1f} mm^3")
    if found is not None:
        print_collisions(found, "folded")
    typer.echo(f"wrote {folder}/ ({', '.join(f'{s}.glb/.stl/.png' for s in states)})")


def register(app: typer.Typer) -> None:
    app.command("preview")(preview_cmd)
