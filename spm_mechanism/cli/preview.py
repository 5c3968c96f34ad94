"""``spm preview THETA1 THETA2``: the laminated SPM posed by its kinematics, as GLB, STL and PNG.

The flat pattern is ``designs/spm.py`` built by the laminate core.  It declares its
two servos as ``[[mounts]]`` (``servo1``, ``servo2``), so the general fold solver
(:func:`laminate.fold.solve.solve_fold`, pin hinges) poses the links, closing the
loop through the chassis; a design without those mounts is posed by the closed form,
each link turned by its rotation from :func:`spm_mechanism.kinematics.linkage.link_rotations`
about O (the flat pattern's origin, in the flexible layers' mid-plane, where every
hinge line meets), which lands at the chassis origin.  The two agree within 1e-9 mm
over the workspace; the ``--sweep`` uses the closed form (faster per pose).  Links move rigidly: the flexible
material of each hinge gap is split at the hinge line and its halves turn with
their links (the bend of the flexure is not drawn).

Collisions: links that share no hinge are checked solid against solid
(manifold3d).  Two hinged links turn about their common hinge line like a pin,
which is not how the flexure folds (its gap is sized so that the rigid layers
meet only at the hinge's range, see :mod:`laminate.fold.tree`), so for them the fold
angle (:func:`spm_mechanism.kinematics.linkage.fold_angles`) is checked against the hinge's
range instead.  ``--sweep N`` checks an N x N grid of the servo workspace and
maps it in ``sweep.png``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from laminate.cli._common import fail, plural, significant
from laminate.cli.options import ParamOpt, SpmDesignOpt, out_dir

# Negative angles are arguments, not options.
_NUMERIC = {"ignore_unknown_options": True}


def link_motions(theta1: float, theta2: float, mid_plane: float, geometry=None) -> dict:
    """:func:`spm_mechanism.kinematics.linkage.link_motions` (imported here when called, so ``--help`` stays fast)."""
    from spm_mechanism.kinematics.linkage import link_motions as motions

    return motions(theta1, theta2, mid_plane, geometry)


def _angle(name: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise fail(f"{name} '{text}' is not a number of degrees") from None
    if not math.isfinite(value):
        raise fail(f"{name} = {text} is not a finite number")
    if abs(value) > 360.0:
        raise fail(f"{name} = {value:g} deg is not a servo angle (|{name}| <= 360 deg, one turn each way)")
    return value


_MAX_SWEEP = 201  # poses per servo in --sweep: 40,401 collision checks at most


def preview(
    theta1_text: Annotated[str, typer.Argument(metavar="THETA1", help="Servo 1 angle about +x, degrees.")],
    theta2_text: Annotated[str, typer.Argument(metavar="THETA2", help="Servo 2 angle about +y, degrees.")],
    out: out_dir("output/spm-pose/") = None,
    design: SpmDesignOpt = None,
    param: ParamOpt = None,
    sweep_n: Annotated[
        int, typer.Option("--sweep", help="Also check an N x N grid of the servo workspace for collisions "
                                          "and map it in sweep.png (0: off).")
    ] = 0,
    limit: Annotated[
        Optional[float],
        typer.Option(help="Half-width of the swept servo square, degrees (default: the design's workspace_deg)."),
    ] = None,
    min_volume: Annotated[
        Optional[float],
        typer.Option(help="Overlaps up to this many mm^3 are contact, not collision "
                          "(default: TOL.area through the thinnest layer)."),
    ] = None,
) -> None:
    """Pose the SPM links for servo angles THETA1 THETA2 (deg): writes flat.glb/.stl/.png (the
    flat pattern), folded.glb/.stl/.png (the pose) and manifest.json, and reports colliding links."""
    import numpy as np

    from laminate.cli.build import _load
    from laminate.cli.preview import collision_records, print_collisions, write_preview
    from laminate.errors import DesignError
    from laminate.layup import flexible_mid_plane
    from laminate.manufacture.process import build

    from spm_mechanism.pattern import default_design, hinge_overfolds, sweep

    theta1, theta2 = _angle("THETA1", theta1_text), _angle("THETA2", theta2_text)
    for name, value in (("--limit", limit), ("--min-volume", min_volume)):
        if value is not None and not math.isfinite(value):
            raise fail(f"{name} = {value} is not a finite number")
    if sweep_n < 0 or sweep_n == 1 or sweep_n > _MAX_SWEEP:
        raise fail(f"--sweep {sweep_n}: give 0 (off) or at least 2 angles per servo (at most {_MAX_SWEEP})")
    if limit is not None and not 0.0 < limit < 90.0:
        raise fail(f"--limit {limit:g} deg must be in (0, 90): the working branch is |theta| < 90 deg")
    if min_volume is not None and min_volume < 0:
        raise fail(f"--min-volume {min_volume:g} mm^3 must be zero or positive")
    for p in [out] + list(out.parents) if out is not None else []:  # before the build, which takes seconds
        if p.exists():
            if not p.is_dir():
                raise fail(f"{p}: exists and is not a folder; choose another --out")
            break
    from laminate.io.folder import check_destination

    try:  # a folder of the user's is refused now, not after the build (the writer checks again at the end)
        check_destination(out if out is not None else Path("output") / "spm-pose", "spm preview")
    except ValueError as exc:
        raise fail(str(exc)) from None
    try:
        from spm_mechanism.kinematics.five_bar import KinematicsError

        d = _load(design if design is not None else default_design(), param or [], folds=())
        b = build(d)
        from laminate.io.mesh import (
            collisions, default_min_volume, flat_solids, hinged_pairs, posed_solids, sheet_pairs, summary,
        )

        flat = flat_solids(b)
        threshold = default_min_volume(flat) if min_volume is None else min_volume
        t1, t2 = math.radians(theta1), math.radians(theta2)
        posed_by, record = "spm_mechanism.kinematics.linkage (closed form)", {}
        if {"servo1", "servo2"} <= {m.driver for m in d.mounts}:
            # The design declares its servos as mounts: the general fold solver poses it.
            from laminate.fold.graph import fold_mechanism
            from laminate.fold.solve import solve_fold
            from laminate.io.poses import state_record

            mech = fold_mechanism(b)
            state = solve_fold(mech, {"servo1": t1, "servo2": t2}, model="pin", check_range=False)  # reported below
            motions = dict(state.poses)
            posed_by, record = "laminate.fold.solve (servo1, servo2 mounts; pin hinges)", state_record(mech, state)
        else:
            motions = link_motions(t1, t2, flexible_mid_plane(d.layup))
        missing = sorted({body.name for body in d.bodies} - set(motions))
        if missing:
            raise DesignError(f"{d.name}: bodies {', '.join(missing)} have no link rotation "
                              f"(links: {', '.join(motions)})")
        if not all(np.all(np.isfinite(t)) for t in motions.values()):
            raise KinematicsError(f"theta1 = {theta1:g} deg, theta2 = {theta2:g} deg has no pose (a singularity)")
        posed = posed_solids(flat, motions)
        pairs = hinged_pairs(b)
        found = collisions(posed, sheet_pairs(b), threshold, skip=pairs)  # (corner-sharing links: as laminate's)
        overfolds = hinge_overfolds(b, t1, t2)
        from laminate.cli.build import _params
        from laminate.io.manifest import header

        manifest = {
            **header("spm preview", design if design is not None else default_design(), _params(param or [])),
            "design": d.name, "flat": summary(flat),
            "folded": {**summary(posed), "theta_deg": [theta1, theta2], "collisions": collision_records(found),
                       "hinges_past_range": overfolds,
                       "frame": "chassis: O at the origin, servo 1 about +x, servo 2 about +y",
                       "posed_by": posed_by, **record},
        }
        swept, extra = None, {}
        if sweep_n:
            from laminate.io.render import sweep_png
            from spm_mechanism.kinematics.linkage import workspace_grid

            half = math.radians(limit if limit is not None else float(d.notes.get("workspace_deg", 60.0)))
            swept = sweep(b, flat, half, sweep_n, threshold)
            manifest["sweep"] = {"limit_deg": math.degrees(half), "n": sweep_n, "min_volume_mm3": threshold,
                                 "collisions": swept}
            grid = [(round(math.degrees(a), 6), round(math.degrees(c), 6)) for a, c in zip(*workspace_grid(half, sweep_n))]
            hits = [(r["theta1_deg"], r["theta2_deg"],
                     f"{r['bodies'][0]} / {r['bodies'][1]}" + ("" if "volume_mm3" in r else " past range"))
                    for r in swept]
            extra["sweep.png"] = sweep_png(grid, hits, f"{d.name}: links colliding over |theta| <= "
                                                       f"{math.degrees(half):g} deg ({sweep_n} x {sweep_n})")
        states = {"flat": (flat, f"{d.name}: flat pattern"),
                  "folded": (posed, f"{d.name}: theta1 {theta1:g}, theta2 {theta2:g} deg")}
        folder = write_preview(out if out is not None else Path("output") / "spm-pose", states, manifest, extra)
    except (DesignError, ValueError) as exc:  # KinematicsError is a ValueError
        raise fail(str(exc)) from None
    except OSError as exc:
        raise fail(f"{exc.filename or ''}: {exc.strerror}") from None
    print_collisions(found, f"theta ({theta1:g}, {theta2:g}) deg")
    for r in overfolds:
        typer.echo(f"theta ({theta1:g}, {theta2:g}) deg: hinge {r['bodies'][0]}-{r['bodies'][1]} folds "
                   f"{r['fold_deg']:.1f} deg, past its range of +-{r['range_deg']:g} deg: its rigid layers collide")
    if swept is not None:
        poses = {(r["theta1_deg"], r["theta2_deg"]) for r in swept}
        typer.echo(f"sweep: {len(poses)} of {sweep_n * sweep_n} poses with |theta| <= "
                   f"{manifest['sweep']['limit_deg']:g} deg {'has' if len(poses) == 1 else 'have'} colliding links")
        worst: dict[tuple[str, str], dict] = {}
        for r in swept:
            key = tuple(r["bodies"])
            size = r.get("volume_mm3", abs(r.get("fold_deg", 0.0)))
            if key not in worst or size > worst[key].get("volume_mm3", abs(worst[key].get("fold_deg", 0.0))):
                worst[key] = r
        for (a, c), r in worst.items():
            n_pair = sum(1 for x in swept if tuple(x["bodies"]) == (a, c))
            what = (f"worst {significant(r['volume_mm3'])} mm^3" if "volume_mm3" in r
                    else f"hinge folds {r['fold_deg']:.1f} deg past +-{r['range_deg']:g}")
            typer.echo(f"  {a} / {c}: {plural(n_pair, 'pose')}, {what} at theta ({r['theta1_deg']:g}, {r['theta2_deg']:g}) deg")
    typer.echo(f"wrote {folder}/ (flat and folded .glb/.stl/.png, {'sweep.png, ' if extra else ''}manifest.json)")


def register(app: typer.Typer) -> None:
    """Add ``preview`` to the ``spm`` app."""
    app.command("preview", context_settings=_NUMERIC)(preview)
