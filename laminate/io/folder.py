"""The one writer of output folders: stage, write inside, recognise, move into place.

Every output folder (a build, a hinge study, a preview) is written the same way:

- :func:`check_destination` refuses, before any work, an ``--out`` that exists and
  is not an earlier output of the same kind: a folder is recognised only by its
  ``manifest.json`` (``kind`` and ``format_version``) *and* by holding exactly the
  files that manifest lists, so a mistyped ``--out`` can never delete a file the
  tool did not write.
- :func:`staging` makes a temporary folder beside the destination (permissions as
  the umask says, not ``mkdtemp``'s private 0700), and removes it on any failure,
  Ctrl-C or SIGTERM.
- :func:`write_file` is the only way bytes reach the disk: the path must stay
  inside the folder (no absolute paths, no ``..``, no symlink out), and an
  ``OSError`` always names the file.
- :func:`write_manifest` lists every file written and writes ``manifest.json`` last;
  :func:`replace_folder` swaps the finished folder into place.
"""

from __future__ import annotations

import functools
import json
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from laminate.errors import DesignError

MANIFEST = "manifest.json"
#: Manifest format of every output folder written now (``files`` listed).
FORMAT_VERSION = 2
#: Kinds of output folder, as their manifests say.
KINDS = ("laminate build", "laminate hinge-study", "laminate preview", "spm preview", "laminate view",
         "laminate section")
_WHAT = {"laminate build": "an earlier build", "laminate hinge-study": "an earlier hinge study",
         "laminate preview": "an earlier preview", "spm preview": "an earlier spm preview",
         "laminate view": "an earlier viewer page", "laminate section": "an earlier section"}
_STUDY_FILES = ("hinge-study.csv", "range.png", "stiffness.png", "twist-ratio.png", "strain.png")


class Terminated(SystemExit):
    """SIGTERM while an output folder was being written (exit status 143, after cleanup)."""

    def __init__(self) -> None:
        super().__init__(128 + signal.SIGTERM)


def umask() -> int:
    """The process umask (read without changing it for longer than one call)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def inside(folder: Path, rel: str | os.PathLike[str]) -> Path:
    """``folder / rel``, refusing any ``rel`` that would leave ``folder``.

    >>> inside(Path("/tmp/out"), "layers/00-a.dxf").as_posix()
    '/tmp/out/layers/00-a.dxf'
    >>> inside(Path("/tmp/out"), "x/../../pwned.dxf")
    Traceback (most recent call last):
    ...
    laminate.errors.DesignError: 'x/../../pwned.dxf': would be written outside /tmp/out; refusing
    """
    text = os.fspath(rel)
    p = Path(text)
    if not text or "\x00" in text or p.is_absolute() or ".." in p.parts:
        raise DesignError(f"{text!r}: would be written outside {folder}; refusing")
    path = folder / p
    if folder.exists() and not path.resolve().is_relative_to(folder.resolve()):
        raise DesignError(f"{text!r}: would be written outside {folder}; refusing")
    return path


def named(exc: OSError, path: Path) -> OSError:
    """``exc`` with ``path`` as its file name when it has none (ENOSPC on write has none)."""
    if exc.filename is not None:
        return exc
    out = OSError(exc.errno, exc.strerror or str(exc), str(path))
    return out


def write_file(folder: Path, rel: str, data: bytes | Iterable[str]) -> Path:
    """Write ``data`` to ``folder/rel`` (made inside ``folder``, parents created).

    ``data`` is bytes, or text as an iterable of ``str`` chunks (UTF-8), written as
    they come so a large file (a long chain's manifest) is never whole in memory.
    """
    if isinstance(data, str):  # one str would be written a character at a time
        raise TypeError(f"write_file({rel!r}): give bytes or an iterable of str chunks, not a str")
    path = inside(folder, rel)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as fh:
            if isinstance(data, (bytes, bytearray, memoryview)):
                fh.write(data)
            else:
                batch: list[str] = []
                size = 0
                for chunk in data:  # joined into ~1 MB writes: fewer, larger system calls
                    batch.append(chunk)
                    size += len(chunk)
                    if size >= 1 << 20:
                        fh.write("".join(batch).encode())
                        batch, size = [], 0
                fh.write("".join(batch).encode())
    except OSError as exc:
        raise named(exc, path) from None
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


def _is_points(v: Any) -> bool:
    return (isinstance(v, (list, tuple)) and len(v) > 0 and isinstance(v[0], (list, tuple)) and len(v[0]) in (2, 3)
            and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v[0]))


#: ``json.dumps(v, default=float)``, made once: the encoder is the C one either way.
_ENCODER = json.JSONEncoder(default=float)
_STR = json.encoder.encode_basestring_ascii  # what json.dumps does to a str (ensure_ascii)
_FINITE = {"nan": "NaN", "inf": "Infinity", "-inf": "-Infinity"}


def _scalar(v: Any) -> str:
    """``json.dumps(v, default=float)``, without its per-call set-up for the common types."""
    t = type(v)
    if t is str:
        return _STR(v)
    if t is float:
        r = float.__repr__(v)
        return _FINITE.get(r, r)
    if t is int:
        return int.__repr__(v)
    return _ENCODER.encode(v)


_LEAF = (str, float, int, bool, type(None))  # exact types :func:`_scalar` writes without a walk


class Encoded:
    """A value that writes its own JSON text, in chunks (a layer's device as GeoJSON,
    from its coordinate arrays): :func:`json_chunks` and :func:`json_text` ask it for
    the text at its indent ``level`` instead of walking a container.  The text must be
    what :func:`json_text` would write for the value it stands for."""

    def json_chunks(self, level: int) -> Iterable[str]:
        raise NotImplementedError


def _emit(v: Any, level: int, out: list[str], memo: dict[int, tuple[Any, str]]) -> None:
    """Append the text of the container ``v`` (at indent ``level``) to ``out``."""
    pad = ",\n" + "  " * (level + 1)
    if isinstance(v, dict):
        if not v:
            out.append("{}")
            return
        out.append("{")
        sep = pad[1:]
        for key, item in v.items():
            out.append(sep)
            sep = pad
            out.append(_STR(str(key)) + ": ")
            _item(item, level + 1, out, memo)
        out.append("\n" + "  " * level + "}")
        return
    if _is_points(v):
        # One line; a ring that several layers share is encoded once (the memo
        # holds ``v`` too, so its id cannot be reused while the memo lives).
        seen = memo.get(id(v))
        if seen is None:
            seen = memo[id(v)] = (v, _ENCODER.encode(v))
        out.append(seen[1])
        return
    if not v:
        out.append("[]")
        return
    out.append("[")
    sep = pad[1:]
    for item in v:
        out.append(sep)
        sep = pad
        _item(item, level + 1, out, memo)
    out.append("\n" + "  " * level + "]")


def _item(v: Any, level: int, out: list[str], memo: dict[int, tuple[Any, str]]) -> None:
    if type(v) in _LEAF:
        out.append(_scalar(v))
    elif isinstance(v, (dict, list, tuple)):
        _emit(v, level, out, memo)
    elif isinstance(v, Encoded):
        out.extend(v.json_chunks(level))
    else:
        out.append(_ENCODER.encode(v))


#: Containers this shallow are streamed item by item; deeper ones are written whole
#: (a hinge's record, a rivet's), which costs no generator frame per small value.
_STREAM_DEPTH = 2


def _stream(v: Any, level: int, memo: dict[int, tuple[Any, str]]) -> Iterator[str]:
    """The text of ``v`` at indent ``level`` in chunks, as :func:`_item` writes it."""
    if isinstance(v, Encoded):
        yield from v.json_chunks(level)
        return
    items = v.values() if isinstance(v, dict) else v if isinstance(v, (list, tuple)) else None
    if (items is None or not v or _is_points(v)
            or (level >= _STREAM_DEPTH and not any(isinstance(x, Encoded) for x in items))):
        out: list[str] = []
        _item(v, level, out, memo)
        yield "".join(out)
        return
    pad = ",\n" + "  " * (level + 1)
    sep = pad[1:]
    if isinstance(v, dict):
        yield "{"
        for key, item in v.items():
            yield sep + _STR(str(key)) + ": "
            sep = pad
            yield from _stream(item, level + 1, memo)
        yield "\n" + "  " * level + "}"
    else:
        yield "["
        for item in v:
            yield sep
            sep = pad
            yield from _stream(item, level + 1, memo)
        yield "\n" + "  " * level + "]"


def json_chunks(value: Any) -> Iterator[str]:
    """:func:`json_text` of ``value`` in chunks, for :func:`write_file` to write as they
    come: the text of a large manifest is never whole in memory."""
    yield from _stream(value, 0, {})
    yield "\n"


def json_text(value: Any) -> str:
    """``value`` as JSON indented by two, except that a list of points (a GeoJSON ring,
    a hinge line) is one line: as diffable as full indentation, and written by the
    C encoder (``json.dumps(indent=...)`` runs in Python, about 1 s for a 100-link chain).

    >>> print(json_text({"a": [1, 2], "ring": [[0.0, 0.0], [1.0, 0.5]]}).strip())
    {
      "a": [
        1,
        2
      ],
      "ring": [[0.0, 0.0], [1.0, 0.5]]
    }
    """
    return "".join(json_chunks(value))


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


@functools.lru_cache(maxsize=4)
def _manifest_of(path: str, ino: int, size: int, mtime_ns: int) -> object:
    """The parsed manifest at ``path``, read once per version of the file.

    A build checks its destination three times (before the work, when staging, before
    the swap), and the manifest of a large earlier build is megabytes of JSON; the
    file's inode, size and mtime key the cache, so a changed file is read again.
    """
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def _expected(folder: Path, kind: str) -> set[str] | str:
    """The files ``folder`` must hold to be an earlier output of ``kind``, or why it is not one."""
    mf = folder / MANIFEST
    if not mf.is_file():
        if kind == "laminate hinge-study" and (folder / _STUDY_FILES[0]).is_file():
            # A study from before studies had a manifest: its fixed files, and a coupon.
            files = {f for f in _STUDY_FILES if (folder / f).is_file()} | {"coupon.toml"}
            if (folder / "coupon").is_dir():
                inner = _expected(folder / "coupon", "laminate build")
                if isinstance(inner, str):
                    return f"coupon/: {inner}"
                files |= {f"coupon/{f}" for f in inner}
            return files
        return f"there is no {MANIFEST}"
    try:
        st = mf.stat()
        data = _manifest_of(str(mf), st.st_ino, st.st_size, st.st_mtime_ns)
    except (OSError, ValueError) as exc:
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
        expected = {f for f in expected if f in files} | {_STUDY_FILES[0]}
    extra = sorted(files - expected)
    if extra:
        return f"it holds {extra[0]!r}, which its {MANIFEST} does not list"
    missing = sorted(expected - files)
    if missing:
        return f"{missing[0]!r}, which its {MANIFEST} lists, is missing"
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
    if out.is_symlink() or not out.is_dir():
        raise DesignError(f"{out}: exists and is not a folder; choose another --out")
    if not any(out.iterdir()):
        return
    problem = output_problem(out, kind)
    if problem is not None:
        raise DesignError(f"{out}: exists and is not {_WHAT[kind]} ({problem}); choose another --out")


# ------------------------------------------------------------------ staging and moving into place


class _Interrupts:
    """The SIGTERM and SIGINT handler while an output folder is written.

    Outside a critical step a signal raises (:class:`Terminated` or
    ``KeyboardInterrupt``) so the temporary folder is removed; inside one (making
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
def staging(out: Path, kind: str = "laminate build") -> Iterator[Path]:
    """A temporary folder beside ``out`` to write into; removed if anything fails,
    including Ctrl-C and SIGTERM (which then exits with status 143 after the cleanup).

    ``out`` is checked first (:func:`check_destination`); the folder gets the
    permissions the umask gives a new folder.  Call :func:`replace_folder` inside
    the ``with`` block to move it into place.
    """
    check_destination(out, kind)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise named(exc, out.parent) from None
    main = threading.current_thread() is threading.main_thread()
    handler = _Interrupts()
    handler.hold()  # until the folder's name is held inside the try that removes it
    if main:
        old = (signal.signal(signal.SIGTERM, handler), signal.signal(signal.SIGINT, handler))
    try:
        try:
            tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
        except OSError as exc:  # name the destination, not the temporary name it never got
            raise OSError(exc.errno, exc.strerror or str(exc), str(out)) from None
        try:
            handler.release()  # a signal held so far is raised here, inside
            os.chmod(tmp, 0o777 & ~umask())
            yield tmp
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    finally:
        if main:
            signal.signal(signal.SIGTERM, old[0])
            signal.signal(signal.SIGINT, old[1])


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


__all__ = ["FORMAT_VERSION", "KINDS", "MANIFEST", "Encoded", "Terminated", "check_destination", "inside", "json_chunks",
           "json_text", "listing",
           "named", "output_problem", "replace_folder", "staging", "umask", "write_file", "write_manifest"]
