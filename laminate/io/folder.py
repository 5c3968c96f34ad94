"""The one writer: every file and folder either tool writes reaches the disk here.

Whatever is written, the same rules hold:

- Bytes go first to a temporary made with ``O_CREAT | O_EXCL`` (``mkstemp``,
  ``mkdtemp``, or ``O_EXCL | O_NOFOLLOW`` inside a folder this process just made) in
  the destination's own folder: never a guessable name, never through a symbolic
  link.  Only when everything is written is it moved into place with ``os.replace``.
- A destination is refused, before any work and again just before the move, when it
  is a symbolic link, a device, a named pipe, a socket, or something the tool did not
  write (below).  Nothing is ever removed that this process did not create, except
  an earlier output of the same kind being replaced.
- New files get ``0o666`` and folders ``0o777`` less the umask, as ``open`` and
  ``mkdir`` would give them (``mkstemp`` and ``mkdtemp`` make them private).
- An ``OSError`` always names the file; a refusal is an :class:`OutputError` (one line).

Folders (a build, a hinge study, a preview, a viewer page, an ``spm track`` or
``spm reproduce`` report) are written whole:

- :func:`check_destination` refuses an ``--out`` that exists and is not an earlier
  output of the same kind: a folder is recognised only by its ``manifest.json``
  (``kind`` and ``format_version``) *and* by holding exactly the files that manifest
  lists, so a mistyped ``--out`` can never delete a file the tool did not write.  An
  empty folder may be written into.
- :func:`staging` makes the temporary folder beside the destination and removes it
  on any failure, Ctrl-C or SIGTERM; :func:`write_file` writes inside it (the path
  must stay inside: no absolute paths, no ``..``, no symlink out);
  :func:`write_manifest` lists every file and writes ``manifest.json`` last;
  :func:`replace_folder` swaps the finished folder into place.

Single files (a model, a data set and its sidecar, a CSV, a PNG, an MJCF or URDF with
its meshes beside it, a FOLD or TOML export) are written by :func:`write_files`, all of
one output together.  "A file it did not write" is defined by the caller's ``ours``
test, which looks for the tool's own mark: a comment or header in the first bytes (an
MJCF's, an STL's, a FOLD's ``file_creator``, an imported TOML's first line, a PNG's
text chunk), a model archive's ``meta.json``, a data set's sidecar.  An existing
regular file is replaced only when ``ours`` recognises it, or when the user passed
``--force``; ``--force`` never replaces a link, a folder, a device or a pipe.

A folder that is written file by file over a long run (an ``spm study``, which can be
resumed) is the caller's to recognise (its ``study.json``); :func:`write_into` replaces
one file in it atomically, :func:`remove_file` removes one this tool wrote there.
"""

from __future__ import annotations

import errno
import functools
import json
import os
import shutil
import signal
import stat
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Union

from laminate.errors import DesignError
from laminate.io.jsontext import Encoded, json_chunks, json_text

MANIFEST = "manifest.json"
#: Manifest format of every output folder written now (``files`` listed).
FORMAT_VERSION = 2
#: Kinds of output folder, as their manifests say, and what an earlier one is called.
_WHAT = {"laminate build": "an earlier build", "laminate hinge-study": "an earlier hinge study",
         "laminate preview": "an earlier preview", "spm preview": "an earlier spm preview",
         "laminate view": "an earlier viewer page", "laminate section": "an earlier section",
         "spm track": "an earlier spm track", "spm reproduce": "an earlier spm reproduce report"}
KINDS = tuple(_WHAT)
_STUDY_FILES = ("hinge-study.csv", "range.png", "stiffness.png", "twist-ratio.png", "strain.png")
_PNG = b"\x89PNG\r\n\x1a\n"

#: What :func:`write_file` and :func:`write_files` take: bytes, or text as ``str`` chunks.
Data = Union[bytes, bytearray, memoryview, Iterable[str]]
#: A caller's test of whether an existing regular file is an earlier output of its own.
Ours = Callable[[Path], bool]


class OutputError(DesignError):
    """A destination the writer refuses (one line naming it and saying why)."""


class Terminated(SystemExit):
    """SIGTERM while an output folder was being written (exit status 143, after cleanup)."""

    def __init__(self) -> None:
        super().__init__(128 + signal.SIGTERM)


def umask() -> int:
    """The process umask: read from ``/proc/self/status`` where Linux has it (no
    moment with another mask for a thread to create a file under), else set and restored."""
    from laminate.io.reader import read_bytes

    try:
        for line in read_bytes("/proc/self/status").decode("ascii", "replace").splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def shared_mode(folder: bool = False) -> int:
    """The mode ``open`` (``mkdir`` when ``folder``) would give a new file: 0o666 (0o777) less the umask."""
    return (0o777 if folder else 0o666) & ~umask()


def inside(folder: Path, rel: str | os.PathLike[str]) -> Path:
    """``folder / rel``, refusing any ``rel`` that would leave ``folder``.

    >>> inside(Path("/tmp/out"), "layers/00-a.dxf").as_posix()
    '/tmp/out/layers/00-a.dxf'
    >>> inside(Path("/tmp/out"), "x/../../pwned.dxf")
    Traceback (most recent call last):
    ...
    laminate.io.folder.OutputError: 'x/../../pwned.dxf': would be written outside /tmp/out; refusing
    """
    text = os.fspath(rel)
    p = Path(text)
    if not text or "\x00" in text or p.is_absolute() or ".." in p.parts:
        raise OutputError(f"{text!r}: would be written outside {folder}; refusing")
    path = folder / p
    if folder.exists() and not path.resolve().is_relative_to(folder.resolve()):
        raise OutputError(f"{text!r}: would be written outside {folder}; refusing")
    return path


def named(exc: OSError, path: Path) -> OSError:
    """``exc`` with ``path`` as its file name when it has none (ENOSPC on write has none)."""
    if exc.filename is not None:
        return exc
    out = OSError(exc.errno, exc.strerror or str(exc), str(path))
    return out


def _write_fd(fd: int, data: Data, path: Path) -> None:
    """Write ``data`` to the open descriptor ``fd`` (closed after), naming ``path`` in an error.

    Text chunks are joined into ~1 MB writes: fewer, larger system calls, and a large
    file (a long chain's manifest) is never whole in memory.
    """
    if isinstance(data, str):  # one str would be written a character at a time
        os.close(fd)
        raise TypeError(f"{path.name}: give bytes or an iterable of str chunks, not a str")
    try:
        with open(fd, "wb", closefd=True) as fh:
            if isinstance(data, (bytes, bytearray, memoryview)):
                fh.write(data)
                return
            batch: list[str] = []
            size = 0
            for chunk in data:
                batch.append(chunk)
                size += len(chunk)
                if size >= 1 << 20:
                    fh.write("".join(batch).encode())
                    batch, size = [], 0
            fh.write("".join(batch).encode())
    except OSError as exc:
        raise named(exc, path) from None


def _mkdirs(path: Path) -> list[Path]:
    """``path`` and its missing parents as folders (mode as the umask says), naming the one that
    fails; the folders this call created, deepest first (for :func:`_unmake` to take back)."""
    missing = []
    for p in (path, *path.parents):
        if p.exists() or p.is_symlink():
            break
        missing.append(p)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:  # a file where a folder should be
        raise OSError(errno.ENOTDIR, "Not a directory", str(_first_file(path))) from None
    except OSError as exc:
        raise named(exc, path) from None
    return missing


def _unmake(folders: Iterable[Path]) -> None:
    """Remove the folders a failed write created, if they are still empty (never anything else)."""
    for p in folders:
        try:
            p.rmdir()
        except OSError:
            return


def _first_file(path: Path) -> Path:
    for p in (*reversed(path.parents), path):
        if p.exists() and not p.is_dir():
            return p
    return path


def write_file(folder: Path, rel: str, data: Data) -> Path:
    """Write ``data`` to the new file ``folder/rel``, inside a folder this process is
    writing (a staging folder): parents created, the file made with ``O_EXCL |
    O_NOFOLLOW`` (a name that exists, or a link planted there, is never written through).

    ``data`` is bytes, or text as an iterable of ``str`` chunks (UTF-8), written as they come.
    """
    if isinstance(data, str):
        raise TypeError(f"write_file({rel!r}): give bytes or an iterable of str chunks, not a str")
    path = inside(folder, rel)
    _mkdirs(path.parent)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0), 0o666)
    except OSError as exc:
        raise named(exc, path) from None
    _write_fd(fd, data, path)
    return path


def listing(folder: Path) -> tuple[set[str], set[str]]:
    """Relative paths of the files (and symlinks) and of the folders under ``folder``."""
    files: set[str] = set()
    dirs: set[str] = set()
    for root, dirnames, filenames in os.walk(folder):
        base = Path(root).relative_to(folder)
        for d in list(dirnames):
            rel = (base / d).as_posix()
            if os.path.islink(os.path.join(root, d)):
                files.add(rel)  # never followed: an entry of its own
                dirnames.remove(d)
            else:
                dirs.add(rel)
        files.update((base / f).as_posix() for f in filenames)
    return files, dirs


def write_manifest(folder: Path, manifest: dict[str, Any]) -> Path:
    """Write ``manifest.json`` last, listing every file in ``folder`` under ``"files"``."""
    files, _ = listing(folder)
    files.discard(MANIFEST)
    data = {**manifest, "files": sorted(files)}
    return write_file(folder, MANIFEST, json_chunks(data))


# ------------------------------------------------------------------ recognising earlier outputs


def _legacy_files(data: dict[str, Any], kind: str, folder: Path) -> set[str] | str:
    """The files a manifest from before ``files`` were listed implies (format 1)."""
    if kind == "laminate build" and data.get("format_version") == 1 and "kind" not in data:
        try:
            files = {str(lay["cut_file"]) for lay in data["layers"]}
            files |= {str(data["release_file"]), str(data["overview"])}
        except (KeyError, TypeError):
            return "its manifest.json is not a build manifest"
        return files
    if kind.endswith(" preview") and data.get("kind") == kind and "format_version" not in data:
        files = {f"{s}.{x}" for s in ("flat", "folded") if s in data for x in ("glb", "stl", "png")}
        return files | ({"sweep.png"} if "sweep" in data else set())
    return (f"its manifest.json says kind {data.get('kind')!r}, format_version {data.get('format_version')!r}; "
            f"expected kind {kind!r}")


def _head(path: Path, n: int) -> bytes:
    from laminate.io.reader import read_head

    try:
        return read_head(path, n)
    except OSError:
        return b""


def _legacy_study(folder: Path) -> set[str] | str:
    """The files of a hinge study from before studies had a manifest, or why ``folder`` is not one.

    Such a study always wrote its table and all four plots: a folder is taken for one
    only when it holds them, the table starting with the study's own header and each
    plot a PNG (a folder holding a ``hinge-study.csv`` of the user's own is not one).
    """
    csv_head = _head(folder / _STUDY_FILES[0], 64)
    if not csv_head.startswith(b"layup,kind,"):
        return f"there is no {MANIFEST}, and its {_STUDY_FILES[0]} is not a hinge study's table"
    for name in _STUDY_FILES[1:]:
        if not _head(folder / name, 8) == _PNG:
            return f"there is no {MANIFEST}, and {name!r} of a hinge study's plots is missing"
    files = set(_STUDY_FILES) | {"coupon.toml"}
    if (folder / "coupon").is_dir():
        inner = _expected(folder / "coupon", "laminate build")
        if isinstance(inner, str):
            return f"coupon/: {inner}"
        files |= {f"coupon/{f}" for f in inner}
    return files


@functools.lru_cache(maxsize=4)
def _manifest_of(path: str, ino: int, size: int, mtime_ns: int) -> object:
    """The parsed manifest at ``path``, read once per version of the file.

    A build checks its destination three times (before the work, when staging, before
    the swap), and the manifest of a large earlier build is megabytes of JSON; the
    file's inode, size and mtime key the cache, so a changed file is read again.
    """
    from laminate.io.reader import read_bytes

    return json.loads(read_bytes(path, "data_bytes"))


def _expected(folder: Path, kind: str) -> set[str] | str:
    """The files ``folder`` must hold to be an earlier output of ``kind``, or why it is not one."""
    mf = folder / MANIFEST
    if mf.is_symlink() or not mf.is_file():
        if kind == "laminate hinge-study" and not mf.is_symlink() and (folder / _STUDY_FILES[0]).is_file():
            return _legacy_study(folder)
        return f"there is no {MANIFEST}"
    try:
        st = mf.stat()
        data = _manifest_of(str(mf), st.st_ino, st.st_size, st.st_mtime_ns)
    except (OSError, ValueError, RecursionError) as exc:
        return f"its {MANIFEST} cannot be read as JSON ({type(exc).__name__})"
    if not isinstance(data, dict):
        return f"its {MANIFEST} is not a JSON object"
    if data.get("kind") == kind and data.get("format_version") == FORMAT_VERSION:
        files = data.get("files")
        if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
            return f"its {MANIFEST} lists no files"
        return set(files) | {MANIFEST}
    legacy = _legacy_files(data, kind, folder)
    return legacy if isinstance(legacy, str) else legacy | {MANIFEST}


def output_problem(folder: Path, kind: str) -> str | None:
    """Why ``folder`` is not an earlier output of ``kind`` that may be replaced, or ``None``."""
    expected = _expected(folder, kind)
    if isinstance(expected, str):
        return expected
    files, dirs = listing(folder)
    if kind == "laminate hinge-study" and not (folder / MANIFEST).is_file():
        expected = {f for f in expected if f in files} | set(_STUDY_FILES)
    extra = sorted(files - expected)
    if extra:
        return f"it holds {extra[0]!r}, which its {MANIFEST} does not list"
    missing = sorted(expected - files)
    if missing:
        return f"{missing[0]!r}, which its {MANIFEST} lists, is missing"
    links = sorted(f for f in files if os.path.islink(folder / f))
    if links:
        return f"{links[0]!r} is a symbolic link, which no output of ours holds"
    parents = {Path(f).parent.as_posix() for f in files}
    stray = sorted(d for d in dirs if not any(p == d or p.startswith(d + "/") for p in parents))
    if stray:
        return f"it holds the folder {stray[0]!r}, which its {MANIFEST} does not list"
    return None


def check_destination(out: Path, kind: str = "laminate build") -> None:
    """Refuse an ``out`` that exists and is not an earlier output of ``kind`` (see the module)."""
    if kind not in KINDS:
        raise ValueError(f"unknown output kind {kind!r}")
    if not out.exists() and not out.is_symlink():
        return
    if out.is_symlink():
        raise OutputError(f"{out}: is a symbolic link; choose another --out")
    if not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder; choose another --out")
    if not any(out.iterdir()):
        return
    problem = output_problem(out, kind)
    if problem is not None:
        raise OutputError(f"{out}: exists and is not {_WHAT[kind]} ({problem}); choose another --out")


# ------------------------------------------------------------------ staging and moving into place


class _Interrupts:
    """The SIGTERM and SIGINT handler while an output is written.

    Outside a critical step a signal raises (:class:`Terminated` or
    ``KeyboardInterrupt``) so the temporaries are removed; inside one (making
    the folder until its name is held, the final swap) it is held and raised when
    the step ends.  Blocking signals would not do: a process-directed signal goes
    to any thread that does not block it (numpy's worker threads), and Python
    then runs the handler in the main thread anyway.
    """

    def __init__(self) -> None:
        self.held = 0
        self.pending: int | None = None

    def __call__(self, signum: int, frame: object) -> None:
        if self.held:
            self.pending = signum
            return
        self._raise(signum)

    @staticmethod
    def _raise(signum: int) -> None:
        if signum == signal.SIGTERM:
            raise Terminated()
        raise KeyboardInterrupt()

    def hold(self) -> None:
        self.held += 1

    def release(self) -> None:
        self.held -= 1
        if not self.held and self.pending is not None:
            signum, self.pending = self.pending, None
            self._raise(signum)


@contextmanager
def _critical() -> Iterator[None]:
    """Hold SIGTERM and SIGINT for the duration (when a writer's handler is installed)."""
    handler = signal.getsignal(signal.SIGTERM)
    if not isinstance(handler, _Interrupts):
        yield
        return
    handler.hold()
    try:
        yield
    finally:
        handler.release()


@contextmanager
def _signals_held_until_release() -> Iterator[_Interrupts]:
    """Install an :class:`_Interrupts` (main thread only), holding signals until the
    caller's first ``release``; the old handlers come back at the end."""
    main = threading.current_thread() is threading.main_thread()
    handler = _Interrupts()
    handler.hold()
    if main:
        old = (signal.signal(signal.SIGTERM, handler), signal.signal(signal.SIGINT, handler))
    try:
        yield handler
    finally:
        if main:
            signal.signal(signal.SIGTERM, old[0])
            signal.signal(signal.SIGINT, old[1])


@contextmanager
def staging(out: Path, kind: str = "laminate build") -> Iterator[Path]:
    """A temporary folder beside ``out`` to write into; removed if anything fails,
    including Ctrl-C and SIGTERM (which then exits with status 143 after the cleanup).

    ``out`` is checked first (:func:`check_destination`); the folder gets the
    permissions the umask gives a new folder.  Call :func:`replace_folder` inside
    the ``with`` block to move it into place.
    """
    check_destination(out, kind)
    made = _mkdirs(out.parent)
    with _signals_held_until_release() as handler:  # until the folder's name is held inside the try
        try:
            tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
        except OSError as exc:  # name the destination, not the temporary name it never got
            _unmake(made)
            raise OSError(exc.errno, exc.strerror or str(exc), str(out)) from None
        try:
            handler.release()  # a signal held so far is raised here, inside
            os.chmod(tmp, shared_mode(folder=True))
            yield tmp
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            _unmake(made)
            raise


def replace_folder(tmp: Path, out: Path, kind: str = "laminate build") -> None:
    """Move the finished folder ``tmp`` to ``out``, replacing an earlier output of
    ``kind`` there (see :func:`check_destination`).  SIGTERM and SIGINT wait until the
    swap is done, so it never stops half way with the earlier output moved aside."""
    check_destination(out, kind)
    with _critical():
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
            os.replace(out, old / out.name)
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)


# ------------------------------------------------------------------ single files


def file_problem(path: Path) -> str | None:
    """Why ``path`` can never be written as a file (a link, a folder, a device, a pipe), or ``None``.

    ``path`` itself is not followed: a symbolic link there is refused, dangling or not.
    """
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    except NotADirectoryError:
        return f"{_first_file(path)} is not a folder"
    from laminate.io.reader import kind_of

    if stat.S_ISREG(st.st_mode):
        return None
    return f"is {kind_of(st.st_mode)}, not a regular file"


def check_file(path: Path, ours: Ours | None = None, *, force: bool = False, option: str = "--out",
               by: str = "this command") -> None:
    """Refuse ``path`` as the destination of a file (the rules of the module), before any work.

    ``ours(path)`` tells whether an existing regular file there is an earlier output
    of the caller's (its mark); ``force`` lets any regular file be replaced.
    """
    problem = file_problem(path)
    if problem is not None:
        raise OutputError(f"{path}: {problem}; choose another {option}")
    for parent in path.parents:
        if parent.exists() or parent.is_symlink():
            if not parent.is_dir():
                raise OutputError(f"{path}: {parent} is not a folder; choose another {option}")
            break
    if path.exists() and not force and not (ours is not None and ours(path)):
        raise OutputError(f"{path}: exists and was not written by {by}; choose another {option} (or --force to "
                          "replace it)")


def write_files(files: Mapping[Path, Data], ours: Ours | None = None, *, force: bool = False,
                option: str = "--out", by: str = "this command") -> list[Path]:
    """Write every file of one output (in order; the main file last), whole or not at all.

    Each is checked (:func:`check_file`), written to a ``mkstemp`` temporary in its
    own folder (parents created), given the mode the umask says, and only when all
    are written moved into place, in order, with SIGTERM and SIGINT held, each checked
    again just before.  On any failure the temporaries are removed and no destination
    is touched.
    """
    paths = [Path(p) for p in files]
    for p in paths:
        check_file(p, ours, force=force, option=option, by=by)
    written: list[tuple[Path, Path]] = []
    made: list[Path] = []
    mode = shared_mode()
    with _signals_held_until_release() as handler:
        try:
            handler.release()
            for p, data in zip(paths, files.values()):
                made += _mkdirs(p.parent)
                try:
                    fd, name = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
                except OSError as exc:  # name the file asked for, not the temporary
                    raise OSError(exc.errno, exc.strerror or str(exc), str(p)) from None
                written.append((Path(name), p))
                os.fchmod(fd, mode)
                _write_fd(fd, data, p)
            handler.hold()  # the moves: all of them, or (a refusal before the first) none
            try:
                for p in paths:
                    check_file(p, ours, force=force, option=option, by=by)
                for tmp, p in written:
                    os.replace(tmp, p)
            finally:
                handler.release()
        except BaseException:
            for tmp, _ in written:
                if tmp.exists() or tmp.is_symlink():
                    tmp.unlink()
            _unmake(sorted(made, key=lambda p: -len(p.parts)))
            raise
    return paths


def write_into(folder: Path, rel: str, data: Data) -> Path:
    """Replace (or create) ``folder/rel`` atomically, in a folder the caller writes file by
    file and has recognised as its own (an ``spm study``'s): a ``mkstemp`` temporary
    beside it moved into place; a link, folder, device or pipe at ``rel`` is refused."""
    path = inside(folder, rel)
    problem = file_problem(path)
    if problem is not None:
        raise OutputError(f"{path}: {problem}; refusing to write over it")
    _mkdirs(path.parent)
    try:
        fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
    tmp = Path(name)
    try:
        os.fchmod(fd, shared_mode())
        _write_fd(fd, data, path)
        with _critical():
            os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def make_folder(path: Path) -> bool:
    """Create the folder ``path`` (and missing parents) for a caller that writes into it;
    whether this call created it (so that it may remove it again, and nothing else)."""
    problem = file_problem(path)
    if problem is not None and not path.is_dir():
        raise OutputError(f"{path}: {problem}; choose another --out")
    if path.is_symlink():
        raise OutputError(f"{path}: is a symbolic link; choose another --out")
    existed = path.exists()
    _mkdirs(path)
    return not existed


def remove_file(folder: Path, rel: str) -> None:
    """Remove ``folder/rel``, a regular file this tool wrote in a folder of its own (never
    a folder; a link is removed itself, not what it points to)."""
    path = inside(folder, rel) if not os.path.islink(folder / rel) else folder / rel
    if path.is_dir() and not path.is_symlink():
        raise OutputError(f"{path}: is a folder; refusing to remove it")
    path.unlink(missing_ok=True)


def remove_empty_folder(path: Path) -> bool:
    """Remove ``path`` if it is an empty folder (one this tool created); whether it did."""
    if path.is_symlink() or not path.is_dir():
        return False
    try:
        path.rmdir()
    except OSError:  # something lives there now: leave it
        return False
    return True


__all__ = ["FORMAT_VERSION", "KINDS", "MANIFEST", "Data", "Encoded", "OutputError", "Ours", "Terminated",
           "check_destination", "check_file", "file_problem", "inside", "json_chunks", "json_text", "listing",
           "make_folder", "named", "output_problem", "remove_empty_folder", "remove_file", "replace_folder",
           "shared_mode", "staging", "umask", "write_file", "write_files", "write_into", "write_manifest"]
