"""One writer and one reader for both tools (issue 20).

Every module of ``laminate`` and ``spm_mechanism`` is read with :mod:`ast`, not imported,
and every call that writes, renames or removes a file or folder, or reads an input file,
is found wherever it is (top level, inside functions, in comprehensions).  Outside the one
writer (:mod:`laminate.io.folder`) and the one reader (:mod:`laminate.io.reader`) there
must be none, except the few in :data:`EXCEPTIONS`, each with the reason it is safe.

What counts as a write: ``open`` (and ``io.open``, ``os.open``, ``os.fdopen``) with a
mode or flags that write; ``write_text``, ``write_bytes``; ``shutil`` copies, moves and
``rmtree``; ``os.replace``, ``os.rename``, ``Path.replace``/``rename`` (one argument, as
``str.replace`` never takes); ``os.remove``, ``unlink``, ``rmdir``, ``mkdir``,
``makedirs``, ``chmod``, ``symlink``, ``mkfifo``; ``tempfile``'s makers; and a
library writing to a path (``savefig``, ``write_table``, ``saveas``, ``export``,
``numpy.save``) unless its target is in memory (a ``BytesIO``, an arrow buffer).

What counts as a read: ``open`` and friends in a reading mode, ``read_text``,
``read_bytes`` (but not of the package's own data, ``importlib.resources.files(...)``),
``Path.open``, and a library reading a path (``ezdxf.readfile``,
``ElementTree.parse``, ``iterparse``, ``SVG.parse``, ``numpy.load``, ``read_table``,
``zipfile.ZipFile``, ``tomllib.load``, ``PIL.Image.open``) unless what it reads is in
memory (bytes the reader returned).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("laminate", "spm_mechanism")
WRITER = "laminate/io/folder.py"
READER = "laminate/io/reader.py"

#: (module, function, call) -> why that call is safe where it is.
EXCEPTIONS: dict[tuple[str, str, str], str] = {
    ("laminate/io/drawing/dxf.py", "_open", "readfile"):
        "ezdxf (readfile, and recover.readfile for a damaged file) detects binary DXF and the code page from "
        "the path itself; laminate.io.drawing.read, its only caller, has already passed the path through "
        "reader.check_input (a regular file within input_bytes)",
    ("laminate/loading.py", "_load_python", "spec_from_file_location"):
        "importlib imports a Python design from its path; reader.check_input refused a pipe, a device "
        "or a file over input_bytes first",
    ("spm_mechanism/identification/models.py", "_read_npy", "open"):
        "a member of a zip archive held in memory (bytes from the reader), not a file",
}

_WRITE_ATTRS = {"write_text", "write_bytes", "rmtree", "mkdir", "makedirs", "rmdir", "removedirs", "unlink", "chmod",
                "fchmod", "lchmod", "symlink", "mkfifo", "mknod", "truncate", "mkstemp", "mkdtemp",
                "NamedTemporaryFile", "TemporaryFile", "SpooledTemporaryFile", "copyfile", "copytree",
                "copy2", "utime"}
_OS_WRITES = {"remove", "replace", "rename", "renames", "link"}
_SHUTIL_WRITES = {"copy", "move"}
_LIBRARY_WRITES = {"savefig", "write_table", "saveas", "export", "save", "savez", "savez_compressed", "savetxt",
                   "to_csv", "to_parquet", "imsave"}
_READ_ATTRS = {"read_text", "read_bytes"}
_LIBRARY_READS = {"readfile", "parse", "iterparse", "load", "loadtxt", "genfromtxt", "read_table", "read_csv",
                  "read_parquet", "ZipFile", "spec_from_file_location", "open"}
_IN_MEMORY = {"BytesIO", "StringIO", "BufferOutputStream", "BufferReader", "stream", "read_stream", "read_bytes",
              "read_text", "read_head"}
_WRITE_MODE = set("wax+")


def _name(func: ast.expr) -> tuple[str, str]:
    """``(receiver, name)`` of a call's function: ``os.replace`` -> ``('os', 'replace')``."""
    if isinstance(func, ast.Attribute):
        recv = func.value
        if isinstance(recv, ast.Name):
            return recv.id, func.attr
        if isinstance(recv, ast.Attribute):
            return recv.attr, func.attr
        if isinstance(recv, ast.Call):
            return _name(recv.func)[1] + "()", func.attr
        return "?", func.attr
    if isinstance(func, ast.Name):
        return "", func.id
    return "?", "?"


def _package_data(func: ast.expr) -> bool:
    """Whether ``func`` reads the package's own data: ``importlib.resources.files(...)....read_text``."""
    for sub in ast.walk(func):
        if isinstance(sub, ast.Call) and _name(sub.func) in (("resources", "files"), ("", "files")):
            return True
    return False


class _Calls(ast.NodeVisitor):
    """Every write and read call of a module: ``(line, function, call, what)``."""

    def __init__(self) -> None:
        self.found: list[tuple[int, str, str, str]] = []
        self.scope: list[ast.AST] = []
        self.memory: list[set[str]] = [set()]

    def _function(self, node: ast.AST) -> None:
        names: set[str] = set()
        for sub in ast.walk(node):  # names bound to in-memory buffers anywhere in the function
            if isinstance(sub, ast.Assign) and self._in_memory(sub.value, names):
                names |= {t.id for t in sub.targets if isinstance(t, ast.Name)}
            elif isinstance(sub, ast.withitem) and isinstance(sub.optional_vars, ast.Name) \
                    and self._in_memory(sub.context_expr, names):
                names.add(sub.optional_vars.id)
        self.scope.append(node)
        self.memory.append(names)
        self.generic_visit(node)
        self.scope.pop()
        self.memory.pop()

    visit_FunctionDef = visit_AsyncFunctionDef = _function

    def _in_memory(self, expr: ast.expr | None, names: set[str] | None = None) -> bool:
        names = self.memory[-1] if names is None else names
        if isinstance(expr, ast.Name):
            return expr.id in names
        if isinstance(expr, ast.Call):
            recv, name = _name(expr.func)
            if name in _IN_MEMORY:
                return True
            if name == "ZipFile" and expr.args:  # a zip of bytes in memory
                return self._in_memory(expr.args[0], names)
        return False

    def _where(self) -> str:
        for node in reversed(self.scope):
            return node.name  # type: ignore[attr-defined]
        return "<module>"

    def _add(self, node: ast.Call, call: str, what: str) -> None:
        self.found.append((node.lineno, self._where(), call, what))

    def visit_Call(self, node: ast.Call) -> None:
        recv, name = _name(node.func)
        first = node.args[0] if node.args else None
        kw = {k.arg: k.value for k in node.keywords}
        if name in ("open", "fdopen") and recv in ("", "io", "os"):
            mode = node.args[1] if len(node.args) > 1 else kw.get("mode", kw.get("flags"))
            text = ast.unparse(mode) if mode is not None else "r"
            writes = (any(c in _WRITE_MODE for c in text.strip("'\"")) if recv != "os" or name == "fdopen"
                      else any(f in text for f in ("O_WRONLY", "O_RDWR", "O_CREAT")))
            self._add(node, f"{recv + '.' if recv else ''}{name}", "write" if writes else "read")
        elif name in _WRITE_ATTRS and recv not in ("", "?") or (recv == "os" and name in _OS_WRITES) \
                or (recv == "shutil" and name in _SHUTIL_WRITES):
            self._add(node, f"{recv}.{name}", "write")
        elif name in ("replace", "rename") and recv not in ("", "os") and len(node.args) == 1 and not node.keywords:
            self._add(node, f"{recv}.{name}", "write")  # Path.replace(target): str.replace takes two
        elif name in _LIBRARY_WRITES and recv not in ("",) and node.args and not self._in_memory(
                node.args[1] if name == "write_table" and len(node.args) > 1 else first):
            self._add(node, f"{recv}.{name}", "write")
        elif name in _READ_ATTRS and recv not in ("", "files", "reader") and not _package_data(node.func):
            self._add(node, f"{recv}.{name}", "read")
        elif name in _LIBRARY_READS and recv not in ("", "json", "self") and not (
                name == "open" and isinstance(node.func, ast.Attribute) and self._in_memory(node.func.value)):
            if name == "load" and recv not in ("np", "numpy", "tomllib", "pickle"):
                pass  # json.load(fh) needs an open file, found above; other load()s are not files
            elif name == "parse" and recv not in ("ElementTree", "ET", "SVG", "etree", "minidom"):
                pass
            elif not (first is not None and self._in_memory(first)):
                self._add(node, f"{recv}.{name}", "read")
        self.generic_visit(node)


def calls(source: str) -> list[tuple[int, str, str, str]]:
    """The write and read calls in ``source`` (see the module)."""
    v = _Calls()
    v.visit(ast.parse(source))
    return v.found


def _modules() -> dict[str, str]:
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            out[path.relative_to(ROOT).as_posix()] = path.read_text(encoding="utf-8")
    return out


def _offences(kind: str) -> list[str]:
    allowed = {WRITER, READER} if kind == "write" else {READER, WRITER}
    bad = []
    for rel, source in _modules().items():
        if rel in allowed:
            continue
        for line, func, call, what in calls(source):
            if what != kind:
                continue
            if (rel, func, call.rpartition(".")[2]) in EXCEPTIONS:
                continue
            bad.append(f"{rel}:{line} in {func}(): {call}")
    return bad


def test_nothing_is_written_outside_the_one_writer() -> None:
    assert _offences("write") == []


def test_no_input_is_read_outside_the_one_reader() -> None:
    assert _offences("read") == []


def test_every_exception_is_still_where_it_is_documented() -> None:
    """An exception whose call moved or went away is stale: remove it."""
    found = set()
    for rel, source in _modules().items():
        for _, func, call, _ in calls(source):
            found.add((rel, func, call.rpartition(".")[2]))
    assert sorted(set(EXCEPTIONS) - found) == []


@pytest.mark.parametrize("source, want", [
    ("open(p, 'w')", "write"), ("open(p, mode='ab')", "write"), ("open(p)", "read"), ("open(p, 'rb')", "read"),
    ("Path(p).write_text('x')", "write"), ("p.write_bytes(b'')", "write"), ("shutil.rmtree(d)", "write"),
    ("os.replace(a, b)", "write"), ("os.rename(a, b)", "write"), ("p.replace(q)", "write"), ("p.rename(q)", "write"),
    ("os.remove(p)", "write"), ("p.unlink()", "write"), ("shutil.move(a, b)", "write"), ("p.mkdir()", "write"),
    ("os.open(p, os.O_WRONLY | os.O_CREAT)", "write"), ("os.open(p, os.O_RDONLY)", "read"),
    ("tempfile.mkstemp(dir=d)", "write"), ("fig.savefig(path)", "write"), ("pq.write_table(t, path)", "write"),
    ("p.read_text()", "read"), ("p.read_bytes()", "read"), ("ezdxf.readfile(p)", "read"),
    ("ElementTree.parse(p)", "read"), ("SVG.parse(str(p))", "read"), ("np.load(p)", "read"),
    ("zipfile.ZipFile(p)", "read"), ("pq.read_table(p)", "read"), ("p.open()", "read"),
])
def test_the_walk_finds_every_kind_of_call(source: str, want: str) -> None:
    found = calls(f"def f(p, q, a, b, d, t, fig, path):\n    {source}\n")
    assert [w for *_, w in found] == [want], (source, found)


@pytest.mark.parametrize("source", [
    "s.replace('a', 'b')", "dataclasses.replace(x, name='a')", "buf = io.BytesIO()\nfig.savefig(buf, format='png')",
    "sink = pa.BufferOutputStream()\npq.write_table(t, sink)", "pq.read_table(pa.BufferReader(raw))",
    "zipfile.ZipFile(io.BytesIO(raw))", "SVG.parse(read_stream(p))", "json.loads(read_text(p))",
    "with zipfile.ZipFile(io.BytesIO(raw)) as zf:\n        zf.open('m')",
])
def test_in_memory_and_string_calls_are_not_file_access(source: str) -> None:
    body = "\n    ".join(source.splitlines())
    assert calls(f"def f(s, x, t, raw, p, fig):\n    {body}\n") == []
