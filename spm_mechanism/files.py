"""Files written whole or not at all, with the mode a plain ``open`` would give them.

Every output of the ``spm`` commands goes through a temporary in the target folder and
``os.replace``, so an interrupted command never leaves half a file; ``mkstemp`` makes
temporaries private (0o600), a finished output gets :func:`shared_mode` (the umask
honoured).  No numpy, no other part of the package: anything may import this.
"""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path
from typing import Any


def _umask() -> int:
    """The process umask (read without changing it where Linux allows)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)  # elsewhere: the classic set-and-restore
    os.umask(mask)
    return mask


def shared_mode(folder: bool = False) -> int:
    """The mode ``open``/``mkdir`` would give a new file or folder: 0o666/0o777 less the umask.

    ``mkstemp``/``mkdtemp`` make temporaries private (0o600/0o700); a finished output
    is for people (and the laser PC reading a share) to open, so it gets this mode.
    """
    return (0o777 if folder else 0o666) & ~_umask()


def check_output_file(path: str | os.PathLike[str], what: str = "output file") -> Path:
    """``path`` as a file to (over)write: an ``OSError`` naming it if it is a folder or its parent is a file."""
    p = Path(path)
    if p.is_dir():
        raise IsADirectoryError(errno.EISDIR, f"is a folder, expected the name of the {what}", str(p))
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise NotADirectoryError(errno.ENOTDIR, "is not a folder", str(parent))
            break
    return p


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder (never half-written).

    The file gets the mode a plain ``open`` would (umask honoured); the temporary is
    removed on any exception, including the ``SystemExit`` the ``spm`` command raises on SIGTERM.
    """
    path = check_output_file(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:  # name the file asked for, not the temporary
        raise OSError(exc.errno, f"cannot write ({exc.strerror})", str(path)) from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, shared_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def save_figure(fig: Any, path: Path) -> None:
    """Write a matplotlib figure to ``path`` as PNG (110 dpi, tight), whole or not at all, with :func:`shared_mode`."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
        os.chmod(tmp, shared_mode())
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)
