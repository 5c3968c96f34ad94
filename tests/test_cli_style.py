"""Both tools' help screens in one style, and the option shapes they share defined once.

Every command and group of ``laminate`` and ``spm`` is walked: its ``-h`` is its
``--help``, plain (no Rich panel), ``Usage: TOOL ...`` first, click's classic
placeholders; and a shared option (``--param``, ``--out``, ``--design``) reads the same
wherever it appears, because it comes from :mod:`laminate.cli.options`.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
from typer.main import get_command
from typer.testing import CliRunner

import laminate.cli
import laminate.cli.options as options
from laminate.cli.style import PlainCommand, PlainGroup
from spm_mechanism.cli import app as spm_app

RUNNER = CliRunner()
BOXES = set("╭╮╰╯│─")
CLASSES = ("<bool>", "<str>", "<path>", "<int", "<float", "<list", "{")


def _paths(group, prefix=()):
    """Every command path of a click group, groups included: ``[(), ('build',), ('servo', 'scan'), ...]``."""
    yield prefix
    for name, sub in group.commands.items():
        if hasattr(sub, "commands"):
            yield from _paths(sub, (*prefix, name))
        else:
            yield (*prefix, name)


APPS = {"laminate": laminate.cli.app, "spm": spm_app}
TOOLS = {tool: get_command(app) for tool, app in APPS.items()}
PATHS = [(tool, path) for tool, group in TOOLS.items() for path in _paths(group)]


def _help(tool: str, path: tuple[str, ...], flag: str = "--help") -> str:
    result = RUNNER.invoke(APPS[tool], [*path, flag], prog_name=tool)
    assert result.exit_code == 0, (tool, path, result.output)
    return result.output


@pytest.mark.parametrize(("tool", "path"), PATHS, ids=[" ".join((t, *p)) for t, p in PATHS])
def test_every_help_screen_is_plain_and_the_same_layout(tool, path):
    text = _help(tool, path)
    assert text == _help(tool, path, "-h")
    assert text.startswith(f"Usage: {' '.join((tool, *path))} [OPTIONS]")
    assert not BOXES & set(text), "a Rich panel"
    assert "\nOptions:\n" in text and "  -h, --help" in text
    assert not [p for p in CLASSES if p in text], text
    sections = [line for line in text.splitlines() if line and not line.startswith(" ") and line.endswith(":")]
    assert sections == [s for s in ("Arguments:", "Options:", "Commands:") if s in sections]


def test_both_tools_are_built_of_the_same_classes():
    for tool, group in TOOLS.items():
        for path in _paths(group):
            cmd = group
            for name in path:
                cmd = cmd.commands[name]
            assert type(cmd) in (PlainCommand, PlainGroup), (tool, path, type(cmd))


def _records(tool: str, name: str) -> dict[tuple[str, ...], tuple[str, str]]:
    """The help record of option ``name`` on every command of ``tool`` that has it."""
    out = {}
    group = TOOLS[tool]
    for path in _paths(group):
        cmd = group
        for part in path:
            cmd = cmd.commands[part]
        ctx = cmd.make_context(tool, ["--help"], resilient_parsing=True)
        for p in cmd.params:
            if name in getattr(p, "opts", ()):
                out[path] = p.get_help_record(ctx)
    return out


@pytest.mark.parametrize("name", ["--param", "--design"])
def test_a_shared_option_reads_the_same_in_both_tools(name):
    records = {**{("laminate", *k): v for k, v in _records("laminate", name).items()},
               **{("spm", *k): v for k, v in _records("spm", name).items()}}
    tools = {k[0] for k in records}
    assert len(set(records.values())) == 1, records
    assert name != "--param" or tools == {"laminate", "spm"}, records


def test_out_folders_read_alike():
    """Every ``--out DIR`` with a default folder says it the same way (:func:`laminate.cli.options.out_dir`)."""
    found = {**_records("laminate", "--out"), **{("spm", *k): v for k, v in _records("spm", "--out").items()}}
    dirs = {k: v for k, v in found.items() if v[0] == "--out DIR"}
    assert len(dirs) >= 4, found
    for where, (_, text) in dirs.items():
        assert text.startswith("Output folder (default ") and text.endswith("/)."), (where, text)


def test_the_shared_shapes_are_typer_annotations():
    for shape in (options.DesignArg, options.ParamOpt, options.SnapOpt, options.RootOpt, options.HingeModelOpt,
                  options.SpmDesignOpt, options.out_dir("x/"), options.json_flag("x"), options.fold_opt("x")):
        assert len(shape.__metadata__) == 1


def test_spm_help_imports_no_numerics():
    code = ("import sys\nfrom spm_mechanism.cli import app\n"
            "try:\n    app(['--help'])\nexcept SystemExit:\n    pass\n"
            "print(sorted({m.split('.')[0] for m in sys.modules}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    mods = set(eval(out.stdout.strip().splitlines()[-1]))  # noqa: S307 (our own repr)
    assert not mods & {"numpy", "shapely", "rich", "pydantic", "matplotlib"}, mods
