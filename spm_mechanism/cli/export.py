"""``spm export-mjcf``: the laminated SPM as a MuJoCo model with its two servos."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from laminate.cli._common import fail
from laminate.cli.options import ForceOpt, ParamOpt, SpmDesignOpt


def export_mjcf(
    out: Annotated[Path, typer.Option(help="MJCF file to write; the link meshes (STL) go beside it.")]
    = Path("output/spm-mjcf/spm.xml"),
    design: SpmDesignOpt = None,
    position_i_gain: Annotated[
        int, typer.Option(help="The servos' Position I Gain register (XM430 factory setting 0: P only, a "
                               "<position> actuator; e.g. 1000: a <pid> that removes the droop under load).")
    ] = 0,
    param: ParamOpt = None,
    force: ForceOpt = False,
) -> None:
    """Write the SPM as a MuJoCo model: links crank1, coupler, plate, crank2 on their hinge joints, the loop
    closed by equalities, position actuators servo1 (about +x) and servo2 (about +y) on XM430 gains."""
    from laminate.cli.build import _load
    from laminate.errors import DesignError
    from laminate.io.mjcf import write_mjcf
    from laminate.manufacture.process import build
    from spm_mechanism.mjcf import spm_model
    from spm_mechanism.pattern import default_design

    from laminate.io.folder import check_file
    from laminate.io.mjcf import is_export, mesh_files

    try:
        if out.is_dir() and not out.is_symlink():
            raise DesignError(f"--out {out} is a folder; give a file name such as {out / 'spm.xml'}")
        check_file(out, is_export, force=force, by="spm export-mjcf")  # before the build; the meshes at the end
        d = _load(design if design is not None else default_design(), param or [], folds=())
        for mesh in mesh_files(out, [b.name for b in d.bodies]):  # known from the design: before the build
            check_file(mesh, is_export, force=force, by="spm export-mjcf")
        model = spm_model(build(d), mesh_prefix=out.stem, position_i_gain=position_i_gain)
        write_mjcf(model, out, force=force, by="spm export-mjcf")
    except (DesignError, ValueError, KeyError) as exc:
        raise fail(str(exc).strip("'\"")) from None
    except OSError as exc:
        raise fail(f"{exc.filename or ''}: {exc.strerror}") from None
    typer.echo(f"wrote {out} and {len(model.meshes)} link meshes beside it; joints {', '.join(model.joints)}; "
               f"loop closed at {', '.join(model.closures)}")


def register(app: typer.Typer) -> None:
    """Add ``export-mjcf`` to the ``spm`` app."""
    app.command("export-mjcf")(export_mjcf)
