"""``laminate view DESIGN [--fold HINGE=DEG ...] --out DIR``: a viewer page of the fold, DIR/index.html."""

from __future__ import annotations

from pathlib import Path

import typer

from laminate.cli.options import (
    DesignArg, DrawingScaleOpt, DrawingUnitsOpt, HingeModelOpt, ParamOpt, RootOpt, SnapOpt, default_output, fold_opt,
    out_dir,
)


def view_cmd(
    design: DesignArg,
    out: out_dir("output/<name>-view/") = None,
    fold: fold_opt("NAME=DEG: a hinge or mount angle of the pose the slider folds to, as for `laminate "
                   "preview`; repeatable.") = None,
    root: RootOpt = None,
    hinge_model: HingeModelOpt = None,
    param: ParamOpt = None,
    snap: SnapOpt = 0.001,
    drawing_units: DrawingUnitsOpt = None,
    drawing_scale: DrawingScaleOpt = None,
) -> None:
    """Write DIR/index.html: the model folding from flat to the pose under a slider, layer toggles, the
    hinge table, collisions of the pose and the cut files' overview, in one page that needs no network."""
    from laminate.cli._common import fail, os_error
    from laminate.cli.build import _load, _params
    from laminate.cli.preview import parse_folds, print_collisions
    from laminate.errors import DesignError
    from laminate.manufacture.process import build

    folder: Path | None = None
    try:
        angles = parse_folds(fold or [])
        if hinge_model not in (None, "arc", "pin"):
            raise DesignError(f"--hinge-model '{hinge_model}' is unknown (use arc or pin)")
        d = _load(design, param or [], snap, drawing_units, drawing_scale, folds=angles)
        from laminate.io import check_destination

        folder = out if out is not None else default_output(design, d.name, "view")
        check_destination(folder, "laminate view")  # before the work, not after
        b = build(d)
        from laminate.fold.graph import fold_mechanism
        from laminate.fold.solve import sense_guess, solve_fold
        from laminate.io.mesh import flat_solids, fold_collisions, solved_solids
        from laminate.io.viewer import solver_fold, viewer_page, write_view

        mech = fold_mechanism(b, root)
        model = hinge_model or ("pin" if mech.loops else "arc")  # as `laminate preview`
        found = ()
        if angles:
            state = solve_fold(mech, angles, model, guess=sense_guess(d, angles) if mech.loops else None)  # type: ignore[arg-type]
            found = fold_collisions(solved_solids(flat_solids(b), mech, state), b, state)  # as `laminate preview`
        motion = solver_fold(b, angles, model=model, mech=mech)  # type: ignore[arg-type]
        page = viewer_page(b, motion, found)
        from laminate.io.manifest import header

        path = write_view(page, folder, {**header("laminate view", design, _params(param or [])), "design": d.name})
    except (DesignError, ValueError) as exc:
        raise fail(str(exc)) from None
    except OSError as exc:
        raise fail(os_error(exc, folder if folder is not None else design)) from None
    if angles:
        print_collisions(found, "pose")
    typer.echo(f"wrote {path} ({len(page) / 1e6:.1f} MB, opens from disk)")


def register(app: typer.Typer) -> None:
    app.command("view")(view_cmd)
