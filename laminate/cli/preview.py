"""``laminate preview``: the flat laminate (and a folded state) as GLB, STL and PNG."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from laminate.cli._common import fail, os_error, significant
from laminate.cli.options import (
    DesignArg, DrawingScaleOpt, DrawingUnitsOpt, HingeModelOpt, ParamOpt, RootOpt, SnapOpt, default_output, fold_opt,
    out_dir,
)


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


def write_preview(out: Path, states: dict[str, tuple], manifest: dict, extra: dict[str, bytes] | None = None,
                  highlight: dict[str, list[str]] | None = None) -> Path:
    """Write ``<state>.glb/.stl/.png`` for every state, ``extra`` files and manifest.json, atomically.

    ``states`` maps a file stem to ``(solids, title)``; ``extra`` files replace generated
    ones of the same name (an animated ``folded.glb``); ``highlight`` maps a stem to the
    bodies its PNG draws in red.
    """
    from laminate.io.folder import FORMAT_VERSION, replace_folder, staging, write_file, write_manifest
    from laminate.io.mesh import to_glb, to_stl
    from laminate.io.render import render_png

    files = {}
    extra = extra or {}
    for stem, (solids, title) in states.items():  # everything computed before anything is written
        if f"{stem}.glb" not in extra:
            files[f"{stem}.glb"] = to_glb(solids)
        files[f"{stem}.stl"] = to_stl(solids)
        files[f"{stem}.png"] = render_png(solids, title=title, highlight=(highlight or {}).get(stem, ()))
    files.update(extra)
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
        typer.echo(f"{what}: bodies {c.bodies[0]} and {c.bodies[1]} collide: {significant(c.volume)} mm^3 "
                   f"over {len(c.layers)} layer pair(s), e.g. {c.layers[0][0]} / {c.layers[0][1]}")


FoldOpt = fold_opt("NAME=DEG: fold a hinge (named first-second body, or its name) or turn a mount's driver by "
                   "DEG degrees; positive closes the top faces; repeatable. Closed loops solve their other hinges.")


def preview_cmd(
    design: DesignArg,
    out: out_dir("output/<name>-preview/") = None,
    fold: FoldOpt = None,
    root: RootOpt = None,
    hinge_model: HingeModelOpt = None,
    param: ParamOpt = None,
    animate: Annotated[bool, typer.Option(help="folded.glb carries an animation from the start (flat) to the "
                                               "pose.")] = False,
    frames: Annotated[int, typer.Option(help="Keyframes of --animate (at least 24).")] = 24,
    seconds: Annotated[float, typer.Option(help="Length of the --animate animation, seconds.")] = 2.0,
    strict: Annotated[bool, typer.Option(help="Exit 3 when any two bodies collide in the folded pose.")] = False,
    snap: SnapOpt = 0.001,
    drawing_units: DrawingUnitsOpt = None,
    drawing_scale: DrawingScaleOpt = None,
) -> None:
    """Write the laminate as solids (one per body and layer): flat.glb, flat.stl, flat.png,
    and with --fold the folded state as folded.glb/.stl/.png, with a collision check (colliding
    bodies red in folded.png); manifest.json holds every body's matrix and hinge's angle."""
    from laminate.cli.build import _load, _params
    from laminate.errors import DesignError
    from laminate.manufacture.process import build

    folder: Path | None = None
    try:
        angles = parse_folds(fold or [])
        if hinge_model not in (None, "arc", "pin"):
            raise DesignError(f"--hinge-model '{hinge_model}' is unknown (use arc or pin)")
        if animate and not angles:
            raise DesignError("--animate needs a pose: give --fold NAME=DEG")
        if not 24 <= frames <= 10000:
            raise DesignError(f"--frames {frames}: give 24 to 10000 keyframes")
        if not (math.isfinite(seconds) and 0.0 < seconds <= 3600.0):
            raise DesignError(f"--seconds {seconds:g}: give a length in (0, 3600] seconds")
        d = _load(design, param or [], snap, drawing_units, drawing_scale, folds=angles)
        from laminate.io.folder import check_destination

        folder = out if out is not None else default_output(design, d.name, "preview")
        check_destination(folder, "laminate preview")  # before the work, not only at the end
        b = build(d)
        from laminate.fold.graph import fold_mechanism
        from laminate.fold.solve import fold_path, sense_guess, solve_fold
        from laminate.io.mesh import flat_solids, fold_collisions, solved_solids, summary
        from laminate.io.poses import PREVIEW_FORMAT_VERSION, state_record

        mech = fold_mechanism(b, root)
        model = hinge_model or ("pin" if mech.loops else "arc")
        flat = flat_solids(b)
        states = {"flat": (flat, f"{d.name}: flat")}
        from laminate.io.manifest import header, rounded

        manifest = {**header("laminate preview", design, _params(param or [])), "format_version": PREVIEW_FORMAT_VERSION,
                    "design": d.name, "dof": mech.dof, "flat": {**summary(flat), **state_record(mech, None)}}
        found, extra, highlight = None, {}, {}
        if angles:
            # Loops start on the drawn mountain/valley assignment, where the design gives one.
            guess = sense_guess(d, angles) if mech.loops else None
            state = solve_fold(mech, angles, model, guess=guess)  # type: ignore[arg-type]
            folded = solved_solids(flat, mech, state)
            # (Under pin, hinged pairs are held to their range by the solver, as `spm preview` does,
            # and overlaps near folded hinges are the pin's: fold_collisions.)
            found = fold_collisions(folded, b, state)
            pose = ", ".join(f"{k} {math.degrees(v):g}" for k, v in angles.items())
            states["folded"] = (folded, f"{d.name}: {pose} deg")
            highlight["folded"] = sorted({n for c in found for n in c.bodies})
            manifest["folded"] = {
                **summary(folded),
                **state_record(mech, state),
                "root": state.root,
                "hinge_model": model,
                "fold_deg": {k: math.degrees(v) for k, v in angles.items()},
                "collisions": collision_records(found),
                "hinged_pairs_checked_by": "range" if model == "pin" else "solids",
            }
            if animate:
                from laminate.io.animation import animated_glb

                path = fold_path(mech, angles, model, frames=frames, guess=guess)  # type: ignore[arg-type]
                times = [seconds * i / (frames - 1) for i in range(frames)]
                extra["folded.glb"] = animated_glb(flat, [s.poses for s in path], times)
                manifest["folded"]["animation"] = {"frames": frames, "seconds": seconds,
                                                   "from": "flat" if mech.ground is not None else "mounts at 0"}
        folder = write_preview(folder, states, rounded(manifest), extra, highlight)
    except (DesignError, ValueError) as exc:
        raise fail(str(exc)) from None
    except OSError as exc:
        raise fail(os_error(exc, folder if folder is not None else design)) from None
    except (RuntimeError, ArithmeticError, TypeError, IndexError, KeyError, MemoryError) as exc:
        # Mesh and render libraries fail in their own ways; the user still reads one line.
        raise fail(f"{design}: the preview failed: {type(exc).__name__}: {exc}") from None
    typer.echo(f"{d.name}: {len(flat)} solids, {manifest['flat']['volume_mm3']:.1f} mm^3, "
               f"{mech.dof} degrees of freedom")
    if angles:
        typer.echo(f"folded ({model} hinges): closure residual {state.residual:.2g} mm")
    if found is not None:
        print_collisions(found, "folded")
    typer.echo(f"wrote {folder}/ ({', '.join(f'{s}.glb/.stl/.png' for s in states)})")
    if strict and found:
        typer.echo(f"error: --strict: {len(found)} colliding body pair(s) in the folded pose", err=True)
        raise typer.Exit(3)


def register(app: typer.Typer) -> None:
    app.command("preview")(preview_cmd)
