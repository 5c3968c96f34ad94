"""The one place where the bounds on what an input may ask for live.

Every count or size a design file, a Python design or a command-line value can
make the tool work through is checked against a :class:`Limits` (default
:data:`LIMITS`) before the work starts, so no input runs for ever or fills the
memory; the error names the limit.

>>> LIMITS.length_mm
10000.0
>>> check_name("layer", "rigid-bottom")
'rigid-bottom'
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from laminate.errors import DesignError


@dataclass(frozen=True, slots=True)
class Limits:
    """Bounds on the work and the sizes an input may ask for.

    Parameters
    ----------
    length_mm:
        Largest magnitude of any coordinate or length, mm (a laser bed of 10 m;
        beyond it float rounding can swallow a hinge gap).
    bodies:
        Bodies per design.
    hinges:
        Hinges per design.
    vertices:
        Vertices per outline or hole.
    holes:
        Holes per body.
    rivets:
        Rivets per body.
    cuts:
        Per-layer cuts per body.
    slits:
        Slits per body (a kirigami sheet is one body of many).
    parts:
        Parts placed into one design (each copy of an array counts).
    hinge_segments:
        Castellation segments per hinge (hinge length / pitch).
    labels:
        Engraved labels per design (``notes.labels``).
    label_chars:
        Characters per label.
    name_chars:
        Characters per name (design, layer, body, hinge).
    notes_depth:
        Nesting depth of ``notes``.
    closed_loops:
        Independent closed loops of hinges a fold is solved for (the loop-closure
        analysis is dense linear algebra, cubic in the loops: 300 take seconds).
    input_bytes:
        Size of a design, layup, drawing, sidecar or settings file (TOML, Python,
        DXF, SVG, FOLD, JSON), bytes: :mod:`laminate.io.reader` refuses a larger one.
    data_bytes:
        Size of a data file (a data set or trajectory CSV, a model, an earlier
        output's manifest), bytes.
    rows_bytes:
        Size of a study's own rows file (``spm study``'s samples and parts), bytes.
    study_variants:
        Variants one ``laminate hinge-study`` evaluates (about 200 bytes each).
    study_samples:
        Samples one ``spm study`` runs (its rows are kept in memory, a few kB each).
    drawing_entities:
        Entities a drawing may hold once its block references (DXF ``INSERT`` and
        ``MINSERT``, SVG ``<use>``) are expanded, counted before they are.
    drawing_segments:
        Straight segments a drawing's curves may be flattened into, all together.
    block_depth:
        Nesting depth of block references.
    """

    length_mm: float = 10_000.0
    bodies: int = 10_000
    hinges: int = 20_000
    vertices: int = 100_000
    holes: int = 1_000
    rivets: int = 1_000
    cuts: int = 1_000
    slits: int = 10_000
    parts: int = 1_000
    hinge_segments: int = 10_000
    labels: int = 1_000
    label_chars: int = 200
    name_chars: int = 100
    notes_depth: int = 32
    closed_loops: int = 300
    input_bytes: int = 64 * 2**20
    data_bytes: int = 512 * 2**20
    rows_bytes: int = 2 * 2**30
    study_variants: int = 2_000_000
    study_samples: int = 1_000_000
    drawing_entities: int = 200_000
    drawing_segments: int = 2_000_000
    block_depth: int = 64


#: The default limits.
LIMITS = Limits()

#: Names that become file or node names: lower case, digits, ``_ . -``, starting
#: with a letter or digit; no ``..``; see :func:`check_name`.
NAME_PATTERN = "[a-z0-9][a-z0-9_.-]*"
_NAME_RE = re.compile(NAME_PATTERN + r"\Z")


def name_problem(name: object, limits: Limits = LIMITS) -> str | None:
    """Why ``name`` cannot name a file, or ``None`` when it can.

    >>> name_problem("x/../../pwned") is not None, name_problem("evil\\n") is not None, name_problem("a.b")
    (True, True, None)
    """
    if not isinstance(name, str):
        return f"must be a string, got {type(name).__name__}"
    if not _NAME_RE.match(name):
        return f"must match {NAME_PATTERN} (lower case, digits, _ . -)"
    if ".." in name:
        return "must not contain '..'"
    if len(name) > limits.name_chars:
        return f"is {len(name)} characters, more than the limit of {limits.name_chars}"
    return None


def check_name(what: str, name: object, limits: Limits = LIMITS) -> str:
    """``name`` if it can name a file, else a :class:`DesignError` naming ``what``.

    Design, layer, body and hinge names become file, folder and node names, so
    they follow one rule: :data:`NAME_PATTERN`, no ``..``, at most
    ``limits.name_chars`` characters.
    """
    problem = name_problem(name, limits)
    if problem is not None:
        shown = repr(name if not isinstance(name, str) else name[:120])
        raise DesignError(f"{what} name {shown} {problem}; names become file names")
    return name  # type: ignore[return-value]


def check_length(what: str, value: float, limits: Limits = LIMITS) -> float:
    """``value`` if its magnitude is within ``limits.length_mm``, else a :class:`DesignError`."""
    if not abs(value) <= limits.length_mm:
        raise DesignError(
            f"{what} {value:g} mm is beyond the {limits.length_mm:g} mm a laser bed holds "
            f"(lengths are bounded to +-{limits.length_mm / 1000:g} m)")
    return value


def check_snap(snap: float, where: str = "", limits: Limits = LIMITS) -> float:
    """``snap`` (mm, the drawing ``--snap``) if it is a length from zero to ``limits.length_mm``.

    Checked for every design, drawing or not, so a ``--snap nan`` never passes
    silently; ``where`` (a file) starts the message when given.

    >>> check_snap(0.001)
    0.001
    """
    lead = f"{where}: " if where else ""
    if not (snap >= 0 and math.isfinite(snap)):
        raise DesignError(f"{lead}--snap {snap:g} mm must be zero or positive")
    return check_length(lead + "--snap", snap, limits)


def check_count(what: str, n: int, limit: int, name: str) -> None:
    """A :class:`DesignError` when ``n`` items exceed ``limit`` (the limit called ``name``)."""
    if n > limit:
        raise DesignError(f"{what}: {n} is more than the limit of {limit} ({name})")


def size_text(n: int) -> str:
    """A byte count as people read it.

    >>> size_text(64 * 2**20), size_text(1500), size_text(12)
    ('64 MiB', '1.5 kB', '12 bytes')
    """
    for unit, size in (("GiB", 2**30), ("MiB", 2**20)):
        if n >= size and n % size == 0:
            return f"{n // size} {unit}"
    for unit, size in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n} bytes"


__all__ = ["LIMITS", "Limits", "NAME_PATTERN", "check_count", "check_length", "check_name", "check_snap",
           "name_problem", "size_text"]
