"""Loading designs from files: TOML data, or Python modules with ``design(**params)``.

The only file access of the core, done with the standard library.
"""

from __future__ import annotations

import importlib.util
import inspect
import sys
import tomllib
from pathlib import Path
from typing import Any

from laminate.design import Design, design_from_mapping, validate
from laminate.errors import DesignError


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
    try:
        return key, tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        return key, value


def load_design(path: str | Path, **params: Any) -> Design:
    """Read the design at ``path``: a ``.toml`` file or a ``.py`` module.

    ``params`` go to a Python design's ``design(**params)``; a TOML design takes none.

    Raises
    ------
    DesignError
        For a missing or unreadable file, invalid TOML (with its line), unknown
        parameters, or any rule the design breaks.
    """
    path = Path(path)
    try:
        if not path.is_file():
            raise DesignError(f"{path}: no such design file")
        if path.suffix == ".toml":
            if params:
                raise DesignError(f"{path}: a TOML design takes no --param (got {', '.join(params)})")
            try:
                data = tomllib.loads(path.read_text(encoding="utf-8"))
            except tomllib.TOMLDecodeError as exc:
                raise DesignError(f"{path}: not valid TOML: {exc}") from None
            except UnicodeDecodeError as exc:
                raise DesignError(f"{path}: not a text file ({exc.reason} at byte {exc.start})") from None
            return design_from_mapping(data, source=str(path))
        if path.suffix == ".py":
            return _load_python(path, params)
    except OSError as exc:
        raise DesignError(f"{path}: cannot read the design: {exc.strerror or exc}") from None
    except RecursionError:
        raise DesignError(f"{path}: nested too deep to read (arrays or tables inside one another)") from None
    raise DesignError(f"{path}: unknown design file type '{path.suffix}' (use .toml or .py)")


def _user_code_error(path: Path, what: str, exc: BaseException) -> DesignError:
    """One line for an exception a Python design's own code raised."""
    text = " ".join(str(exc).split())
    if len(text) > 200:
        text = text[:197] + "..."
    return DesignError(f"{path}: {what} raised {type(exc).__name__}" + (f": {text}" if text else ""))


def _load_python(path: Path, params: dict[str, Any]) -> Design:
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
