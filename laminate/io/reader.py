"""The one reader of input files: regular files only, of a bounded size, read once.

Every file either tool reads (TOML and Python designs, layup files, DXF, SVG and FOLD
drawings and their sidecars, data-set and trajectory CSVs and their sidecars, model
files, study errors and grid files, an earlier output's manifest, the head of a file
whose mark the writer looks for) is read here, and only here:

- The file is opened with ``O_NONBLOCK`` (opening a named pipe does not wait for a
  writer) and ``O_NOCTTY``, then ``fstat``-ed: anything but a regular file (a FIFO,
  ``/dev/zero``, a socket, a folder) is refused at once, before a byte is read.
- Its size is checked against a limit of :data:`laminate.limits.LIMITS`, named in
  the error: ``input_bytes`` for designs, drawings, sidecars and settings,
  ``data_bytes`` for data sets and models, ``rows_bytes`` for a study's rows.  At most the limit and one byte are
  ever read, so a file that grows while it is read (or a ``/proc`` file, whose size
  says 0) cannot fill the memory either.
- Errors are :class:`InputError`, an ``OSError`` that names the file, so every
  command's existing handler prints it as its one line (``path: reason``).

Symbolic links are followed (a design may be a link to a shared file); what they lead
to must still be a regular file.  Only the standard library and
:mod:`laminate.limits` are imported: either tool may read through here cheaply.

>>> read_bytes("/dev/zero")
Traceback (most recent call last):
...
laminate.io.reader.InputError: [Errno 22] is a device, not a regular file: '/dev/zero'
"""

from __future__ import annotations

import errno
import io
import os
import stat

from laminate.limits import LIMITS, Limits, size_text

#: The limits of :class:`laminate.limits.Limits` a read may be held to.
SIZE_LIMITS = ("input_bytes", "data_bytes", "rows_bytes")
_CHUNK = 1 << 20


class InputError(OSError):
    """An input file the reader refuses (not a regular file, too large): ``path: reason``."""

    def __init__(self, code: int, reason: str, path: str | os.PathLike[str]) -> None:
        super().__init__(code, reason, os.fspath(path))


def kind_of(mode: int) -> str:
    """What a file of ``mode`` is, in words (for an error).

    >>> kind_of(stat.S_IFIFO), kind_of(stat.S_IFCHR), kind_of(stat.S_IFDIR)
    ('a named pipe', 'a device', 'a folder')
    """
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a named pipe"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    return "not a regular file"


def _refuse(st: os.stat_result, path: str | os.PathLike[str]) -> None:
    if not stat.S_ISREG(st.st_mode):
        what = kind_of(st.st_mode)
        code = errno.EISDIR if stat.S_ISDIR(st.st_mode) else errno.EINVAL
        reason = f"is {what}, not a regular file" if what != "not a regular file" else what
        raise InputError(code, reason, path)


def _limit(limit: str, limits: Limits) -> int:
    if limit not in SIZE_LIMITS:
        raise ValueError(f"unknown size limit {limit!r} (limits: {', '.join(SIZE_LIMITS)})")
    return int(getattr(limits, limit))


def _too_large(size: int, most: int, limit: str, path: str | os.PathLike[str]) -> InputError:
    return InputError(errno.EFBIG, f"{size} bytes is more than the limit of {size_text(most)} ({limit})", path)


def _open(path: str | os.PathLike[str]) -> int:
    """A read-only descriptor of ``path`` that cannot block (a FIFO) nor take a terminal."""
    try:
        return os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror or str(exc), os.fspath(path)) from None


def check_input(path: str | os.PathLike[str], limit: str = "input_bytes", limits: Limits = LIMITS) -> os.stat_result:
    """Refuse ``path`` unless it is a regular file within ``limit``; its ``stat`` when it is.

    For the one reader that must hand a library the path itself (a Python design,
    which ``importlib`` imports); everything else reads its bytes with :func:`read_bytes`.
    """
    most = _limit(limit, limits)
    fd = _open(path)
    try:
        st = os.fstat(fd)
    finally:
        os.close(fd)
    _refuse(st, path)
    if st.st_size > most:
        raise _too_large(st.st_size, most, limit, path)
    return st


def read_bytes(path: str | os.PathLike[str], limit: str = "input_bytes", limits: Limits = LIMITS) -> bytes:
    """The bytes of the regular file ``path``, refusing one over ``limit`` (see the module)."""
    most = _limit(limit, limits)
    fd = _open(path)
    try:
        st = os.fstat(fd)
        _refuse(st, path)
        if st.st_size > most:
            raise _too_large(st.st_size, most, limit, path)
        os.set_blocking(fd, True)
        buf = bytearray()
        while True:
            try:
                chunk = os.read(fd, min(_CHUNK, most + 1 - len(buf)) or 1)
            except OSError as exc:
                raise OSError(exc.errno, exc.strerror or str(exc), os.fspath(path)) from None
            if not chunk:
                break
            buf += chunk
            if len(buf) > most:  # it grew while read, or says it is empty (/proc)
                raise _too_large(len(buf), most, limit, path)
        return bytes(buf)
    finally:
        os.close(fd)


def read_text(path: str | os.PathLike[str], limit: str = "input_bytes", limits: Limits = LIMITS,
              encoding: str = "utf-8") -> str:
    """The text of ``path`` (strict ``encoding``: a ``UnicodeDecodeError`` says where it is not)."""
    return read_bytes(path, limit, limits).decode(encoding)


def read_head(path: str | os.PathLike[str], n: int = 4096) -> bytes:
    """The first ``n`` bytes of the regular file ``path`` (for a mark or a magic number)."""
    fd = _open(path)
    try:
        _refuse(os.fstat(fd), path)
        os.set_blocking(fd, True)
        try:
            return os.read(fd, n)
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror or str(exc), os.fspath(path)) from None
    finally:
        os.close(fd)


def stream(path: str | os.PathLike[str], limit: str = "input_bytes", limits: Limits = LIMITS) -> io.BytesIO:
    """:func:`read_bytes` as a binary stream, for a library that parses a file object."""
    return io.BytesIO(read_bytes(path, limit, limits))


def is_regular(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is (or links to) a regular file, asked without opening it."""
    try:
        return stat.S_ISREG(os.stat(path).st_mode)
    except (OSError, ValueError):
        return False


__all__ = ["InputError", "SIZE_LIMITS", "check_input", "is_regular", "kind_of", "read_bytes", "read_head",
           "read_text", "stream"]
