"""The optional parts of laminate-spm (its pip extras) and the one line a command gives when
one it needs is not installed.

The base install is the laminate CAD: every ``laminate`` command, and ``spm fk``, ``ik``,
``workspace``, ``preview``, ``predict``, ``export-mjcf`` and ``sim up``.  Each extra of
pyproject.toml's ``[project.optional-dependencies]`` brings the modules :data:`EXTRAS` names
(a test holds the table to pyproject.toml); a command that needs one calls :func:`require`
first, before it reads or writes anything.  Only the standard library and typer here: whether
a module is installed is asked of the import system without importing it.
"""

from __future__ import annotations

import importlib.util

DISTRIBUTION = "laminate-spm"

#: The top-level modules each extra installs, with those of the extras it includes (``study``
#: and ``ml`` include ``spm``; ``all`` is every extra).
EXTRAS: dict[str, tuple[str, ...]] = {
    "spm": ("scipy", "toppra"),                                   # identification (least squares, L-BFGS); track --retime
    "hardware": ("dynamixel_sdk", "serial"),                      # the servo bus: the rig, or `spm sim up`'s pty
    "sim": ("mujoco",),                                           # running the MJCF models the exports write
    "study": ("dask", "distributed", "pyarrow", "scipy", "toppra"),  # spm study: the cluster, Parquet rows, calibration
    "ml": ("sklearn", "scipy", "toppra"),                         # spm identify --method paper-mlp, spm reproduce
}  # fmt: skip


def installed(module: str) -> bool:
    """Whether ``module`` (a top-level name) can be imported here."""
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a broken parent, or a module whose spec is unset
        return False


def missing(*extras: str) -> list[str]:
    """Those of ``extras`` with a module that is not installed, in the order given."""
    return [e for e in extras if not all(installed(m) for m in EXTRAS[e])]


def message(command: str, extras: list[str]) -> str:
    """``spm study needs the 'study' extra: pip install 'laminate-spm[study]'``.

    >>> message("spm track", ["hardware"])
    "spm track needs the 'hardware' extra: pip install 'laminate-spm[hardware]'"
    >>> message("spm reproduce", ["spm", "hardware"])
    "spm reproduce needs the 'spm' and 'hardware' extras: pip install 'laminate-spm[spm,hardware]'"
    """
    quoted = [f"'{e}'" for e in extras]
    names = quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " and " + quoted[-1]
    noun = "extra" if len(extras) == 1 else "extras"
    return f"{command} needs the {names} {noun}: pip install '{DISTRIBUTION}[{','.join(extras)}]'"


def require(command: str, *extras: str) -> None:
    """Stop ``command`` (``error: ...``, exit status 2) when a module of ``extras`` is missing."""
    gone = missing(*extras)
    if gone:
        from laminate.cli._common import fail

        raise fail(message(command, gone))


__all__ = ["DISTRIBUTION", "EXTRAS", "installed", "message", "missing", "require"]
