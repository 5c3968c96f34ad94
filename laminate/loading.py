"""Loading designs from files: TOML data, Python modules with ``design(**params)``, drawings.

The only file access of the core, through the one reader (:mod:`laminate.io.reader`).  A TOML design may
name a layup file (``layup = "layups/lab.toml"``) and a drawing (``drawing =
"gripper.dxf"``), both relative to it; drawings (``.dxf``, ``.svg``, ``.fold``) are
read by :mod:`laminate.io.drawing`, the one thing imported from the I/O layer, and
only when a drawing is loaded.
"""

from __future__ import annotations

import importlib.util
import inspect
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from laminate.design.parse import design_from_mapping
from laminate.design.validation import validate
from laminate.design.values import NAME_RE, Design
from laminate.errors import DesignError
from laminate.limits import check_snap
from laminate.tolerance import DEFAULT_SNAP
from laminate.units import UNITS

#: Digits of the longest whole number a ``--param`` or a TOML file may hold (Python's own
#: limit on converting text to ``int``, which guards against quadratic-time conversions).
_MAX_DIGITS = sys.get_int_max_str_digits() or 4300

if TYPE_CHECKING:
    from laminate.drawing import DrawingOptions

#: Drawing files a design can be read from (or a TOML design can point at).
DRAWING_SUFFIXES = (".dxf", ".svg", ".fold")


def parse_param(text: str) -> tuple[str, Any]:
    """``key=value`` from the command line; the value is read as a TOML value when it
    is one (numbers, booleans, arrays, quoted strings), else kept as a string.

    >>> parse_param("links=4"), parse_param("layup=paper"), parse_param("flip=true")
    (('links', 4), ('layup', 'paper'), ('flip', True))
    """
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise DesignError(f"--param '{text}' must look like key=value")
    # The commonest values, a plain decimal integer or a boolean, read as TOML reads
    # them without importing the TOML parser (a tenth of a small build's start).
    digits = value[1:] if value[:1] in ("+", "-") else value
    if digits.isascii() and digits.isdigit() and (digits == "0" or digits[0] != "0"):
        if len(digits) > _MAX_DIGITS:  # int() itself refuses them, with a traceback
            raise DesignError(f"--param {key}: a whole number of {len(digits)} digits is more than the limit of "
                              f"{_MAX_DIGITS} digits")
        return key, int(value)
    if value in ("true", "false"):
        return key, value == "true"
    import tomllib

    try:
        return key, tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        return key, value
    except RecursionError:
        raise DesignError(f"--param {key}: the value is nested too deep to read (arrays inside one another)") from None
    except ValueError as exc:  # a number inside an array of more digits than int() reads
        raise DesignError(f"--param {key}: {' '.join(str(exc).split(';')[0].split())}") from None


def load_design(path: str | Path, **params: Any) -> Design:
    """Read the design at ``path``: a ``.toml`` file, a ``.py`` module or a drawing.

    ``params`` go to a Python design's ``design(**params)``; a TOML design takes none.

    Raises
    ------
    DesignError
        For a missing or unreadable file, invalid TOML (with its line), unknown
        parameters, or any rule the design breaks.
    """
    return load(path, params)


def load(path: str | Path, params: dict[str, Any] | None = None, snap: float = DEFAULT_SNAP,
         _within: tuple[Path, ...] = (), drawing: DrawingOptions | None = None) -> Design:
    """:func:`load_design` with the drawing ``snap`` (mm) and what the user says of a
    drawing (``--drawing-units``, ``--drawing-scale``) given, each checked whatever the
    design's kind.

    ``[[parts]]`` of a TOML design are read relative to it, with the same ``snap``;
    ``_within`` holds the designs that place this one, so a part that places its own
    parent is refused rather than read for ever.
    """
    path = Path(path)
    params = params or {}
    check_snap(snap)
    _cli_options(drawing)
    try:
        if not path.exists():
            raise DesignError(f"{path}: no such design file")
        here = path.resolve()
        if here in _within:
            raise DesignError(f"{path}: is placed inside itself (parts: "
                              f"{' -> '.join(p.name for p in (*_within, here))})")
        if path.suffix == ".py":
            return _load_python(path, params)
        if params:
            raise DesignError(f"{path}: a {path.suffix} design takes no --param (got {', '.join(params)})")
        return design_from_mapping(design_mapping_of(path, snap, drawing), source=str(path),
                                   load_part=part_loader(path, snap, (*_within, here)))
    except OSError as exc:
        raise DesignError(f"{path}: cannot read the design: {exc.strerror or exc}") from None
    except RecursionError:
        raise DesignError(f"{path}: nested too deep to read (arrays or tables inside one another)") from None


def part_loader(path: str | Path, snap: float = DEFAULT_SNAP,
                within: tuple[Path, ...] = ()) -> Callable[[str, Any], Design]:
    """What reads the designs the ``[[parts]]`` of the design at ``path`` name: each
    relative to it, with ``snap``, refusing one that places a design of ``within``."""
    path = Path(path)
    chain = within or (path.resolve(),)

    def load_part(rel: str, part_params: Any) -> Design:
        return load(path.parent / rel, dict(part_params), snap, chain)

    return load_part


def _read_toml(path: Path, what: str = "design") -> dict[str, Any]:
    import tomllib  # TOML designs and layups only: a .py design needs no parser

    from laminate.io.reader import read_text  # the one reader: a regular file, of a bounded size

    try:
        return tomllib.loads(read_text(path))
    except tomllib.TOMLDecodeError as exc:
        raise DesignError(f"{path}: not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise DesignError(f"{path}: not a text file ({exc.reason} at byte {exc.start})") from None
    except RecursionError:
        raise DesignError(f"{path}: nested too deep to read (arrays or tables inside one another)") from None
    except ValueError as exc:  # tomllib's int() of a number of more than 4300 digits
        raise DesignError(f"{path}: not valid TOML: {' '.join(str(exc).split(';')[0].split())}") from None
    except OSError as exc:
        raise DesignError(f"{path}: cannot read the {what} file ({exc.strerror})") from None


def reads_drawing(path: str | Path) -> bool:
    """Whether the design at ``path`` is a drawing or a TOML design that names one
    (``drawing = ...``): the designs ``--snap`` applies to.  ``False`` for a file that
    cannot be read as either."""
    path = Path(path)
    if path.suffix.lower() in DRAWING_SUFFIXES:
        return True
    if path.suffix != ".toml":
        return False
    try:
        return "drawing" in _read_toml(path)
    except DesignError:
        return False


def drawing_name(path: Path) -> str:
    """A design name from a drawing's file name: lower case, ``[a-z0-9_-]`` only.

    >>> drawing_name(Path("My Gripper v2.dxf"))
    'my-gripper-v2'
    """
    import re

    name = re.sub(r"[^a-z0-9_-]+", "-", path.stem.lower()).strip("-")
    return name if name and NAME_RE.match(name) else "drawing"


def _cli_options(drawing: DrawingOptions | None) -> None:
    """The command line's ``--drawing-units`` / ``--drawing-scale``, checked up front."""
    if drawing is not None:
        from laminate.io.drawing import check_options

        check_options(drawing)


def _drawing(path: Path, snap: float, options: DrawingOptions) -> tuple[dict[str, Any], tuple[str, ...]]:
    from laminate.drawing import design_mapping  # drawings only: a .py or .toml design needs none of it
    from laminate.io.drawing import read  # the readers live at the edge (ezdxf, svgelements)

    drawing = read(path, options)
    notes = list(drawing.notes)
    mapping = design_mapping(drawing, snap, notes=notes)
    return _tidy(mapping), tuple(notes)


def _tidy(value: Any) -> Any:
    """Every float of a drawing's mapping rounded to 1e-9 (mm, as manifests are) and ``-0.0`` made 0.0:
    a drawing's arithmetic (units, a y flip, curve flattening) leaves ``33.00000000000001`` and ``-0.0``,
    which ``laminate import`` would otherwise write out.  Applied before anything is built, so a design
    built from the drawing and from its imported TOML are the same.

    >>> _tidy({"outline": [[33.00000000000001, -0.0], [1 / 3, 2]], "name": "a"})
    {'outline': [[33.0, 0.0], [0.333333333, 2]], 'name': 'a'}
    """
    if isinstance(value, float):
        return round(value, 9) + 0.0 if math.isfinite(value) else value
    if isinstance(value, dict):
        return {k: _tidy(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_tidy(v) for v in value)
    return value


def _sidecar_options(data: dict[str, Any], path: Path, given: DrawingOptions | None) -> DrawingOptions:
    """What a sidecar says of its drawing (``drawing_units``, ``drawing_scale``,
    ``[drawing_styles]``), under what the command line says (which wins)."""
    from laminate.drawing import DrawingOptions
    from laminate.io.drawing import check_options, check_styles

    side = DrawingOptions(data.get("drawing_units"), data.get("drawing_scale"),
                          check_styles(data.get("drawing_styles", {}), str(path)))
    check_options(side, str(path), ("drawing_units", "drawing_scale"))
    if given is None:
        return side
    return DrawingOptions(given.units if given.units is not None else side.units,
                          given.scale if given.scale is not None else side.scale, side.styles)


def design_mapping_of(path: str | Path, snap: float = DEFAULT_SNAP,
                      drawing: DrawingOptions | None = None) -> dict[str, Any]:
    """The design mapping a ``.toml`` design or a drawing file holds, with its layup
    file and drawing read in (what ``laminate import`` writes out as plain TOML)."""
    from laminate.drawing import DRAWING_KEYS, DrawingOptions

    path = Path(path)
    check_snap(snap)
    _cli_options(drawing)
    if path.suffix.lower() in DRAWING_SUFFIXES:
        drawn, notes = _drawing(path, snap, drawing or DrawingOptions())
        out: dict[str, Any] = {"name": drawing_name(path), "layup": "paper", **drawn}
        out["notes"] = {"drawing": path.name, **({"drawing_notes": list(notes)} if notes else {})}
        return out
    if path.suffix != ".toml":
        raise DesignError(f"{path}: unknown design file type '{path.suffix}' (use .toml, .py, .dxf, .svg or .fold)")
    data = _read_toml(path)
    layup = data.get("layup")
    if isinstance(layup, str) and layup.endswith(".toml"):
        lp = path.parent / layup
        if not lp.exists():  # anything there is the reader's to refuse (a pipe, a device, too large)
            raise DesignError(f"{path}: layup file '{layup}' not found (looked for {lp})")
        table = _read_toml(lp, "layup")
        table.setdefault("name", lp.stem)
        table["source"] = str(lp)
        data["layup"] = table
    if "drawing" not in data:
        stray = [k for k in DRAWING_KEYS if k in data]
        if stray:
            raise DesignError(f"{path}: {stray[0]} is for a design that names its drawing (drawing = \"part.dxf\")")
    if "drawing" in data:
        rel = data["drawing"]
        if not isinstance(rel, str) or not rel:
            raise DesignError(f"{path}: drawing must be a file name, got {rel!r}")
        dp = path.parent / rel
        if dp.suffix.lower() not in DRAWING_SUFFIXES:
            raise DesignError(f"{path}: drawing '{rel}' is not a {', '.join(DRAWING_SUFFIXES)} file")
        if not dp.exists():  # anything there is the reader's to refuse (a pipe, a device, too large)
            raise DesignError(f"{path}: drawing '{rel}' not found (looked for {dp})")
        from laminate.drawing import check_sidecar_keys, merge_sidecar

        check_sidecar_keys(data, str(path))
        drawn, notes = _drawing(dp, snap, _sidecar_options(data, path, drawing))
        units = data.get("units", "mm")
        scale = UNITS.get(units, 1.0) if isinstance(units, str) else 1.0  # (a bad one: the design's own message)
        merged = merge_sidecar(data, drawn, str(path), scale)
        if notes and isinstance(merged.get("notes", {}), dict):
            merged["notes"] = {"drawing_notes": list(notes), **merged.get("notes", {})}
        return merged
    return data


def _user_code_error(path: Path, what: str, exc: BaseException) -> DesignError:
    """One line for an exception a Python design's own code raised."""
    text = " ".join(str(exc).split())
    if len(text) > 200:
        text = text[:197] + "..."
    return DesignError(f"{path}: {what} raised {type(exc).__name__}" + (f": {text}" if text else ""))


def _load_python(path: Path, params: dict[str, Any]) -> Design:
    from laminate.io.reader import check_input  # importlib reads the file itself: the reader's bounds first

    check_input(path)
    name = f"laminate_design_{path.stem.replace('-', '_')}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise DesignError(f"{path}: cannot be imported as a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses in the module need it registered
    try:
        spec.loader.exec_module(module)
    except SyntaxError as exc:
        raise DesignError(f"{path}: line {exc.lineno}: {exc.msg}") from None
    except DesignError as exc:
        raise DesignError(f"{path}: {exc}") from None
    except SystemExit as exc:
        raise DesignError(f"{path}: importing it called sys.exit({exc.code!r})") from None
    except Exception as exc:  # the design's own code: any failure is the design's
        raise _user_code_error(path, "importing it", exc) from None
    finally:
        sys.modules.pop(name, None)
    func = getattr(module, "design", None)
    if not callable(func):
        raise DesignError(f"{path}: defines no function design(**params)")
    sig = inspect.signature(func)
    takes_any = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
    if not takes_any:
        unknown = [k for k in params if k not in sig.parameters]
        if unknown:
            raise DesignError(
                f"{path}: unknown parameter '{unknown[0]}' (parameters: {', '.join(sig.parameters) or 'none'})"
            )
    try:
        result = func(**params)
    except DesignError:
        raise
    except SystemExit as exc:
        raise DesignError(f"{path}: design() called sys.exit({exc.code!r})") from None
    except Exception as exc:  # the design's own code, e.g. a --param of the wrong type
        shown = ", ".join(f"{k}={v!r}" for k, v in params.items())
        raise _user_code_error(path, f"design({shown})", exc) from None
    if not isinstance(result, Design):
        raise DesignError(f"{path}: design() returned {type(result).__name__}, not laminate.Design")
    try:
        validate(result)
    except DesignError:
        raise
    except (AttributeError, TypeError, ValueError) as exc:  # a Design holding values of the wrong kind
        raise _user_code_error(path, "validating what design() returned", exc) from None
    return result
