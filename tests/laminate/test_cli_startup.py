"""What ``laminate`` imports to start, and the values it parses without pydantic.

The command parses the plain types itself (``laminate.cli._common``) and registers
only the invoked command's area (``laminate.cli.COMMANDS``); these tests hold both to
typer's own answers, and hold ``laminate build`` to writing the same folder either way.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import typer.main
from hypothesis import given, settings
from hypothesis import strategies as st
from typer._coercion import build_runtime_param

import laminate
import laminate.cli
from laminate.cli._common import _PlainValue

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("pydantic", "ezdxf", "PIL", "matplotlib", "mujoco", "dask", "trimesh", "manifold3d", "scipy", "rich")


def _imports_after(args: list[str], tmp_path: Path) -> tuple[int, set[str]]:
    """Run ``laminate ARGS`` in a fresh interpreter; its status and the top-level modules it imported."""
    code = ("import sys; sys.argv = ['laminate', *sys.argv[1:]]\n"
            "import laminate.cli\n"
            "try:\n    laminate.cli.main()\nexcept SystemExit as e:\n    status = e.code or 0\n"
            "print('\\n' + repr((status, sorted({m.split('.')[0] for m in sys.modules}), "
            "sorted(m for m in sys.modules if m.startswith('laminate.')))))")
    proc = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=tmp_path)
    status, top, ours = eval(proc.stdout.strip().splitlines()[-1])  # noqa: S307 (our own repr)
    return status, set(top) | set(ours)


@pytest.mark.parametrize("args", [["--version"], ["--help"], ["build", "--help"]])
def test_help_and_version_import_no_io_nor_numerics(args, tmp_path):
    status, mods = _imports_after(args, tmp_path)
    assert status == 0
    assert not mods & {*HEAVY[:-1], "numpy", "shapely", "laminate.io"}, mods & {*HEAVY, "numpy", "shapely"}


@pytest.mark.parametrize("args", [["build", "d.toml", "--kerff", "1"], ["biuld"], ["build"], ["--bogus"]])
def test_usage_errors_import_neither_rich_nor_the_core(args, tmp_path):
    """A usage error is one plain line (:mod:`laminate.cli._usage`): no rich panel to draw."""
    status, mods = _imports_after(args, tmp_path)
    assert status == 2
    assert not mods & {*HEAVY, "numpy", "shapely", "laminate.io", "laminate.loading"}, mods & {*HEAVY, "numpy"}


def test_import_laminate_cli_imports_only_typer(tmp_path):
    code = "import sys, laminate.cli; print(sorted({m.split('.')[0] for m in sys.modules}))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=tmp_path)
    mods = set(eval(out.stdout))  # noqa: S307
    assert not mods & {*HEAVY, "numpy", "shapely"}


def test_build_imports_neither_pydantic_nor_other_commands(tmp_path):
    status, mods = _imports_after(
        ["build", str(ROOT / "designs" / "chain.py"), "--param", "n=3", "--kerf", "0.05", "--out", "o"], tmp_path)
    assert status == 0
    assert "pydantic" not in mods
    assert not {"laminate.cli.study", "laminate.cli.preview", "laminate.cli.exchange", "laminate.cli.view",
                "laminate.io.svg", "matplotlib", "mujoco", "dask", "trimesh"} & mods
    assert (tmp_path / "o" / "manifest.json").is_file()


@pytest.mark.parametrize(("args", "writes_dxf"), [
    (["validate", str(ROOT / "designs" / "chain.py"), "--param", "n=3"], False),
    (["preview", str(ROOT / "designs" / "three-link.toml"), "--out", "p"], False),
    (["build", str(ROOT / "designs" / "chain.py"), "--param", "n=3", "--format", "svg", "--out", "s"], False),
    (["build", str(ROOT / "designs" / "chain.py"), "--param", "n=3", "--out", "d"], True),
], ids=["validate", "preview", "build-svg", "build-dxf"])
def test_only_a_command_that_writes_dxf_imports_ezdxf(args, writes_dxf, tmp_path):
    """ezdxf writes every cut file, and its import (about 0.2 s) is paid
    by the commands that write one, not by the others (``laminate.io.dxf`` imports it
    inside the functions that make a document)."""
    status, mods = _imports_after(args, tmp_path)
    assert status == 0
    assert ("ezdxf" in mods) == writes_dxf


def test_commands_table_names_what_each_area_registers():
    for area in laminate.cli.AREAS:
        names = [c.name for c in laminate.cli.make_app([area]).registered_commands]
        assert names == [n for n, a in laminate.cli.COMMANDS.items() if a == area]
    full = [c.name for c in laminate.cli.app.registered_commands]
    assert full == list(laminate.cli.COMMANDS)


def test_build_writes_the_same_folder_as_through_typers_own_parsing(tmp_path, monkeypatch):
    """The same manifest (every geometry and number) and the same files, with the
    values parsed here and with typer's pydantic coercion for every parameter."""
    from typer.testing import CliRunner

    import laminate.cli._common as common

    args = ["build", str(ROOT / "designs" / "chain.py"), "-p", "n=4", "--kerf", "0.1", "--snap", "0.002",
            "--format", "dxf,svg"]
    ours = CliRunner().invoke(laminate.cli.make_app(["build"]), [*args, "--out", str(tmp_path / "a")])
    monkeypatch.setattr(common, "_plain_kind", lambda descriptor: None)
    theirs = CliRunner().invoke(laminate.cli.make_app(["build"]), [*args, "--out", str(tmp_path / "b")])
    assert ours.exit_code == theirs.exit_code == 0, (ours.output, theirs.output)
    assert ours.output.replace(str(tmp_path / "a"), "") == theirs.output.replace(str(tmp_path / "b"), "")
    a, b = (json.loads((tmp_path / d / "manifest.json").read_text()) for d in "ab")
    assert a["kerf"] == 0.1 and a["params"] == {"n": 4}
    assert a == b
    for rel in a["files"]:
        if rel.endswith(".dxf"):  # a DXF holds its creation time and a GUID: compare its entities
            assert _entities(tmp_path / "a" / rel) == _entities(tmp_path / "b" / rel), rel
        else:
            assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel


def _entities(path: Path) -> list:
    import ezdxf

    out = []
    for e in ezdxf.readfile(path).modelspace():
        attribs = sorted((k, repr(v)) for k, v in e.dxfattribs().items() if k not in ("handle", "owner"))
        out.append((e.dxftype(), attribs, list(e.get_points()) if e.dxftype() == "LWPOLYLINE" else None))
    assert out
    return out


# ------------------------------------------------------------------ values, against typer's coercion


def _params() -> list:
    cmd = typer.main.get_command(laminate.cli.app)
    return [p for sub in cmd.commands.values() for p in sub.params]


def _kind(p) -> str:
    info = p.type_descriptor.parameter_info
    flags = ("exists", "file_okay", "dir_okay", "writable", "readable", "resolve_path", "allow_dash", "path_type")
    return f"{p.type_descriptor.annotation!r} multiple={p.multiple} " + " ".join(
        f"{f}={getattr(info, f)}" for f in flags)


PARAMS = {_kind(p): p for p in _params()}  # one of each kind of parameter
numberish = st.from_regex(r"\A\s?[+-]?[0-9_]{0,4}\.?[0-9]{0,4}([eE][+-]?[0-9]{0,4})?(inf|nan)?\s?\Z")
texts = st.one_of(numberish, st.text(max_size=12), st.sampled_from(["", "-", ".", "1e400", "0x1A", "1_000", "007",
                                                                    "-0", "+.5", "5.", "nan", "inf", "a\x00b"]))


def _outcome(runtime, value, param):
    try:
        out = runtime.coerce(value, param=param, ctx=None)
    except Exception as exc:  # noqa: BLE001 (the outcome is what is compared)
        return ("error", type(exc).__name__, str(exc))
    return ("value", type(out).__name__, [type(v).__name__ for v in out] if isinstance(out, list) else None, repr(out))


def test_every_parameter_of_every_command_has_a_plain_type():
    assert all(isinstance(p.get_runtime_param(), _PlainValue) for p in _params())


@pytest.mark.parametrize("key", sorted(PARAMS), ids=str)
@settings(max_examples=150, deadline=None)
@given(value=texts, many=st.lists(texts, max_size=3))
def test_values_and_errors_are_typers(key, value, many):
    param = PARAMS[key]
    ours, theirs = param.get_runtime_param(), build_runtime_param(param.type_descriptor)
    given_value = tuple(many) if param.multiple else value
    assert _outcome(ours, given_value, param) == _outcome(theirs, given_value, param)


@pytest.mark.parametrize("key", sorted(PARAMS), ids=str)
def test_defaults_and_missing_values_are_typers(key):
    param = PARAMS[key]
    ours, theirs = param.get_runtime_param(), build_runtime_param(param.type_descriptor)
    for value in (None, param.default, (), 0, 1.5, True, Path("x")):
        assert _outcome(ours, value, param) == _outcome(theirs, value, param), value


def test_the_version_manifests_and_version_print_is_the_installed_one():
    from importlib.metadata import version

    from laminate.io.manifest import tool_version

    assert tool_version() == version("laminate-spm") == laminate.__version__
    out = subprocess.run([sys.executable, "-c", "import laminate.cli; laminate.cli.main()", "--version"],
                         capture_output=True, text=True)
    assert out.stdout == f"laminate {version('laminate-spm')}\n"


def test_a_python_design_loads_without_the_drawing_readers(tmp_path):
    code = ("import sys, laminate\nlaminate.load_design(sys.argv[1], n=3)\n"
            "print(sorted(m for m in sys.modules if 'drawing' in m))")
    out = subprocess.run([sys.executable, "-c", code, str(ROOT / "designs" / "chain.py")], capture_output=True,
                         text=True, check=True, cwd=tmp_path)
    assert out.stdout.strip() == "[]"


def test_build_runs_without_the_cycle_collector_and_restores_it(tmp_path, monkeypatch):
    """``laminate build`` (through ``main``, the console script) makes no collector pass
    while the command runs (with :data:`NO_GC_AREAS` empty it makes some); the collector
    is on again afterwards, and ``--version`` keeps it."""
    import gc

    passes: list[int] = []

    def record(phase: str, info: dict) -> None:
        frame = sys._getframe(1)
        while frame is not None:
            if frame.f_code.co_name == "build_cmd":
                passes.append(info["generation"])
                return
            frame = frame.f_back

    def build(out: str) -> None:
        argv = ["laminate", "build", str(ROOT / "designs" / "chain.py"), "--param", "n=30", "--out", out]
        monkeypatch.setattr(sys, "argv", argv)
        with pytest.raises(SystemExit) as exc:
            laminate.cli.main()
        assert exc.value.code in (0, None)

    monkeypatch.chdir(tmp_path)
    assert gc.isenabled()
    gc.callbacks.append(record)
    try:
        build("a")
        assert passes == [] and gc.isenabled()
        with monkeypatch.context() as m:
            m.setattr(laminate.cli, "NO_GC_AREAS", frozenset())
            build("b")
        assert passes and gc.isenabled()  # (the check above can fail)
        monkeypatch.setattr(sys, "argv", ["laminate", "--version"])
        with pytest.raises(SystemExit):
            laminate.cli.main()
        assert gc.isenabled()
    finally:
        gc.callbacks.remove(record)
    assert (tmp_path / "a" / "manifest.json").is_file()


@pytest.mark.parametrize("user", [None, "2"])
def test_build_loads_openblas_with_one_thread_unless_the_user_says(tmp_path, user):
    """``laminate build`` has OpenBLAS start one thread (``SHORT_LIVED_ENV``), not one per
    core, unless the user set ``OPENBLAS_NUM_THREADS``; the environment is as it was after."""
    import os

    code = ("import os, sys; sys.argv = ['laminate', 'build', sys.argv[1], '--param', 'n=3', '--out', 'o']\n"
            "import laminate.cli\n"
            "try:\n    laminate.cli.main()\nexcept SystemExit:\n    pass\n"
            "import threadpoolctl\n"
            "blas = [p['num_threads'] for p in threadpoolctl.threadpool_info() if p['internal_api'] == 'openblas']\n"
            "print(blas, os.environ.get('OPENBLAS_NUM_THREADS'))")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if user is not None:
        env["OPENBLAS_NUM_THREADS"] = user
    out = subprocess.run([sys.executable, "-c", code, str(ROOT / "designs" / "chain.py")], capture_output=True,
                         text=True, check=True, cwd=tmp_path, env=env).stdout.strip().splitlines()[-1]
    blas, after = out.rsplit(" ", 1)
    assert eval(blas) and set(eval(blas)) == {int(user or 1)}  # noqa: S307
    assert after == str(user)
    assert (tmp_path / "o" / "manifest.json").is_file()


def test_preview_loads_openblas_with_one_thread_and_keeps_the_collector(tmp_path):
    """``laminate preview`` (the fold solver's matrices: some hundred joints) has OpenBLAS
    start one thread too, where a thread per core spun against a busy machine's other work
    (issue 24: 45.9 s against 19.7 s for a 20x20 Miura sheet on two busy cores)."""
    import os

    code = ("import gc, os, sys; sys.argv = ['laminate', 'preview', sys.argv[1], '--fold', 'base-arm=30', "
            "'--out', 'o']\n"
            "import laminate.cli\n"
            "seen = []\n"
            "import laminate.cli.preview as p\n"
            "orig = p.write_preview\n"
            "p.write_preview = lambda *a, **k: (seen.append(gc.isenabled()), orig(*a, **k))[1]\n"
            "try:\n    laminate.cli.main()\nexcept SystemExit:\n    pass\n"
            "import threadpoolctl\n"
            "blas = [p['num_threads'] for p in threadpoolctl.threadpool_info() if p['internal_api'] == 'openblas']\n"
            "print(blas, seen, os.environ.get('OPENBLAS_NUM_THREADS'), sep='|')")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", code, str(ROOT / "designs" / "three-link.toml")], capture_output=True,
                         text=True, check=True, cwd=tmp_path, env=env).stdout.strip().splitlines()[-1]
    blas, seen, after = out.split("|")
    assert eval(blas) and set(eval(blas)) == {1}  # noqa: S307  (numpy's OpenBLAS, and scipy's where loaded)
    assert seen == "[True]" and after == "None"  # the collector on, the environment as it was
    assert (tmp_path / "o" / "manifest.json").is_file()
