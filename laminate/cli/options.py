"""The argument and option shapes the commands of both tools share, defined once.

Each is an ``Annotated`` type a command puts on its parameter (the default stays on the
parameter, as typer reads it); where commands differ only in words (the folder an
``--out`` defaults to, what ``--json`` prints), a function makes the shape.  A change to
what ``--param`` means or how ``--out`` reads is made here, for every command at once.
Only typer is imported (this module loads for ``--help``).

>>> out_dir("output/<name>/").__metadata__[0].metavar
'DIR'
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Optional

import typer

#: A design: TOML, Python, or a drawing (``laminate build``, ``validate``, ``preview``, ``view``, ``export``).
DesignArg = Annotated[Path, typer.Argument(
    metavar="DESIGN", help="A design file: NAME.toml, NAME.py, or a drawing .dxf/.svg/.fold.")]

#: ``-p KEY=VALUE``, repeatable: a Python design's parameters (both tools).
ParamOpt = Annotated[Optional[list[str]], typer.Option(
    "--param", "-p", metavar="KEY=VALUE", help="key=value passed to a Python design's design(**params); repeatable.")]

#: ``--snap MM``: how close drawn ends must be to join.
SnapOpt = Annotated[float, typer.Option(
    "--snap", metavar="MM", help="Drawings: segment ends closer than this (mm) are joined.")]

#: ``--drawing-units UNIT``: the length of one drawing unit, whatever the file says.
DrawingUnitsOpt = Annotated[Optional[str], typer.Option(
    "--drawing-units", metavar="UNIT", help="Drawings: one drawing unit is one UNIT (mm, cm, m, in, pt or px), "
                                            "whatever the file says ($INSUNITS, frame_unit, width/viewBox).")]

#: ``--drawing-scale K``: every drawn length times K, after the units.
DrawingScaleOpt = Annotated[Optional[float], typer.Option(
    "--drawing-scale", metavar="K", help="Drawings: multiply every drawn length by K, after the units (a unitless "
                                         "FOLD unit is K mm).")]

#: ``--root BODY``: the body that stays put when a design folds.
RootOpt = Annotated[Optional[str], typer.Option(
    "--root", metavar="BODY", help="Body that stays put when folding (default: the first; a design with "
                                   "mounts is held by them).")]

#: ``--hinge-model arc|pin``.
HingeModelOpt = Annotated[Optional[str], typer.Option(
    "--hinge-model", metavar="MODEL",
    help="'arc': the flexure bends along a circular arc (the gap sizing's model; default for trees); 'pin': an "
         "ideal pin in the flexible mid-plane (default where hinges close loops, which arcs generally cannot).")]

#: ``--design DESIGN`` of the ``spm`` commands that build the SPM's flat pattern.
SpmDesignOpt = Annotated[Optional[Path], typer.Option(
    "--design", metavar="DESIGN", help="The SPM flat pattern (default: the one designs/spm.py names, "
                                       "shipped in the package as spm_mechanism/flat_pattern.py).")]


def default_output(design: Path, name: str, command: str | None = None, suffix: str = "") -> Path:
    """Where a command writes when no ``--out`` is given: ``output/<name>`` for ``laminate build``
    (``command`` None), ``output/<name>-<command>`` for the others, then ``suffix`` (a file's).

    ``<name>`` is the design's name; a drawing read alone (no sidecar TOML) adds its format, so
    that ``gripper.dxf`` and its sidecar ``gripper.toml`` (both named ``gripper``) never share
    one, nor ``laminate preview designs/spm.py`` (``output/spm-preview``) and ``spm preview``
    (``output/spm-pose``).

    >>> default_output(Path("designs/gripper.toml"), "gripper"), default_output(Path("designs/gripper.dxf"), "gripper")
    (PosixPath('output/gripper'), PosixPath('output/gripper-dxf'))
    >>> default_output(Path("designs/gripper.dxf"), "gripper", "view"), default_output(Path("a.fold"), "a", None, ".xml")
    (PosixPath('output/gripper-dxf-view'), PosixPath('output/a-fold.xml'))
    """
    from laminate.loading import DRAWING_SUFFIXES

    ext = Path(design).suffix.lower()
    stem = f"{name}-{ext[1:]}" if ext in DRAWING_SUFFIXES else name
    return Path("output") / f"{stem}{'-' + command if command else ''}{suffix}"


#: ``--force``: replace an existing file the command did not write (never a link, folder, device or pipe).
ForceOpt = Annotated[bool, typer.Option(
    "--force", help="Replace an existing output file even if it does not carry this tool's mark (never a symbolic "
                    "link, folder, device or pipe, nor one of the inputs).")]


#: ``--strict``: a warning becomes one ``error:`` line and exit status 2 (``spm fk``, ``ik``, ``track``, ``collect``).
StrictOpt = Annotated[bool, typer.Option(
    "--strict", help="Exit with status 2 (and print no result) when there is a warning.")]


def out_dir(default: str, what: str = "Output folder") -> Any:
    """``--out DIR``, an output folder defaulting to ``default`` (words only: the command picks it)."""
    return Annotated[Optional[Path], typer.Option("--out", metavar="DIR", help=f"{what} (default {default}).")]


def json_flag(what: str) -> Any:
    """``--json``: print ``what`` as JSON on stdout."""
    return Annotated[bool, typer.Option("--json", help=f"Print {what} as JSON on stdout.")]


def fold_opt(help: str) -> Any:
    """``--fold NAME=DEG``, repeatable: a hinge or mount angle (what it is for: ``help``)."""
    return Annotated[Optional[list[str]], typer.Option("--fold", metavar="NAME=DEG", help=help)]
