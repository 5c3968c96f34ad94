"""Every code block of README.md runs as written, from the repository root, in a temporary copy of
its ``designs/`` and ``studies/`` (outputs land in the copy's ``output/``).

- ``sh``: each ``laminate`` command runs (through the CLI, in-process) and must succeed; so do the
  ``spm`` commands that need nothing but the package (:data:`RUN_SPM`).  The other ``spm`` commands
  need the simulators in real time for minutes, a servo bus, a data set one of those records, or a
  cluster (:data:`PARSE_ONLY` says which and why): their command line is parsed by the CLI itself,
  so an option or command that does not exist, or a missing argument, fails here.  ``make TARGET``
  must be a target of the Makefile, ``dask scheduler``/``dask worker`` lines are parsed by dask's
  own command line, and ``pip`` lines are what ``tests/test_wheel.py`` does.
- ``toml``: every block parses, and parses still with its commented-out settings uncommented; a
  design validates (a sidecar beside the drawing it names, a ``[materials.*]`` or ``[[mounts]]``
  fragment added to ``designs/three-link.toml``), an errors file and a grid load as ``spm study``
  reads them.
- ``python``: each block runs in the copy; the SLURM script (it needs a SLURM cluster and
  dask-jobqueue) is compiled only.
- ``yaml``: parses.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import typer.main
from typer.testing import CliRunner

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"

#: ``spm`` commands whose README lines run: nothing but the package and a second or two.
RUN_SPM = {"fk", "ik", "workspace", "preview", "export-mjcf"}
#: Why the other ``spm`` commands of the README are parsed, not run.
PARSE_ONLY = {
    "sim": "runs the simulators until Ctrl-C",
    "servo": "needs a servo bus (the port is a placeholder)",
    "collect": "6 minutes of the simulators in real time",
    "identify": "needs a data set `spm collect` records",
    "predict": "needs a model `spm identify` writes",
    "track": "20 s of the simulators in real time, and a model",
    "reproduce": "10 minutes of the simulators in real time",
    "study": "1000 samples, or a cluster",
}
#: A commented-out setting: ``# key = value`` or ``# [table]`` / ``# [[array]]`` at the start of a line.
COMMENTED = re.compile(r"^#\s?((?:\[\[?[A-Za-z0-9_.-]+\]\]?\s*(?:#.*)?|[A-Za-z0-9_]+\s*=.*))$")


def blocks() -> list[tuple[str, int, str]]:
    """``(language, line, text)`` of every fenced code block."""
    text = README.read_text(encoding="utf-8")
    return [(m.group(1), text[: m.start()].count("\n") + 1, m.group(2))
            for m in re.finditer(r"^```(\w*)\n(.*?)^```", text, flags=re.S | re.M)]  # fmt: skip


def _of(lang: str) -> list[tuple[int, str]]:
    return [(line, text) for kind, line, text in blocks() if kind == lang]


def test_every_block_names_a_language_this_test_knows():
    assert {kind for kind, _, _ in blocks()} <= {"sh", "toml", "python", "yaml"}


@pytest.fixture
def copy(tmp_path, monkeypatch) -> Path:
    for folder in ("designs", "studies"):
        shutil.copytree(ROOT / folder, tmp_path / folder)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _apps() -> dict:
    from laminate.cli import app as laminate_app
    from spm_mechanism.cli import app as spm_app

    return {"laminate": laminate_app, "spm": spm_app}


def _parse(command, prog: str, argv: list[str]) -> None:
    """Parse ``argv`` as ``command`` (a click command or group) would, without running it."""
    ctx = command.make_context(prog, list(argv))
    while hasattr(ctx.command, "resolve_command"):  # a group: down to the subcommand
        name, sub, rest = ctx.command.resolve_command(ctx, [*ctx._protected_args, *ctx.args])
        ctx = sub.make_context(name, rest, parent=ctx)


def _dask(argv: list[str]) -> None:
    from distributed.cli import dask_scheduler, dask_worker

    commands = {"scheduler": dask_scheduler.main, "worker": dask_worker.main}
    assert argv[0] in commands, argv
    ctx = commands[argv[0]].make_context(f"dask {argv[0]}", list(argv[1:]))
    assert ctx.params


def _sh_line(argv: list[str], where: str) -> None:
    while argv and re.fullmatch(r"[A-Z_]+=\S*", argv[0]):  # VAR=value before the command
        argv = argv[1:]
    tool, args = argv[0], argv[1:]
    if tool == "make":
        targets = re.findall(r"^([A-Za-z0-9_.-]+):", (ROOT / "Makefile").read_text(encoding="utf-8"), flags=re.M)
        assert args[0] in targets, f"{where}: make {args[0]} is not a Makefile target"
    elif tool == "pip":
        assert (ROOT / "tests" / "test_wheel.py").is_file()  # builds and installs the wheel as these lines do
    elif tool == "dask":
        _dask(args)
    elif tool == "spm" and args[0] not in RUN_SPM:
        assert args[0] in PARSE_ONLY, f"{where}: spm {args[0]}: add it to RUN_SPM or PARSE_ONLY"
        _parse(typer.main.get_command(_apps()["spm"]), "spm", args)
    elif tool in ("laminate", "spm"):
        r = CliRunner().invoke(_apps()[tool], args)
        assert r.exit_code == 0, f"{where}: {shlex.join(argv)} exited {r.exit_code}: {r.output[-2000:]}"
    else:
        raise AssertionError(f"{where}: {tool}: a command this test does not know")


@pytest.mark.parametrize(("line", "text"), _of("sh"), ids=[f"line-{n}" for n, _ in _of("sh")])
def test_sh_block_runs(line, text, copy):
    for k, raw in enumerate(text.splitlines()):
        argv = shlex.split(raw, comments=True)
        if argv:
            _sh_line(argv, f"README.md:{line + 1 + k}")


def _uncommented(text: str) -> str:
    return "\n".join(COMMENTED.sub(r"\1", line) for line in text.splitlines())


def _validate(path: Path) -> None:
    r = CliRunner().invoke(_apps()["laminate"], ["validate", str(path)])
    assert r.exit_code == 0, r.output


@pytest.mark.parametrize(("line", "text"), _of("toml"), ids=[f"line-{n}" for n, _ in _of("toml")])
def test_toml_block_reads_as_what_it_shows(line, text, copy):
    data = tomllib.loads(text)
    tomllib.loads(_uncommented(text))  # a setting shown commented out is valid once uncommented
    three_link = (copy / "designs" / "three-link.toml").read_text(encoding="utf-8")
    if "drawing" in data:  # a sidecar: beside the drawing it names
        (copy / "designs" / "readme.toml").write_text(text, encoding="utf-8")
        _validate(copy / "designs" / "readme.toml")
    elif "bodies" in data:
        (copy / "readme.toml").write_text(text, encoding="utf-8")
        _validate(copy / "readme.toml")
    elif "materials" in data or "mounts" in data:  # a fragment of a design: added to one
        fragment = text.replace('body = "crank1"', 'body = "base"')  # the SPM's crank: three-link's base here
        (copy / "readme.toml").write_text(three_link + "\n" + fragment, encoding="utf-8")
        _validate(copy / "readme.toml")
    elif "errors" in data:
        from spm_mechanism.studies.study import load_config

        (copy / "errors.toml").write_text(text, encoding="utf-8")
        load_config(copy / "errors.toml")
    elif "alpha_deg" in data:
        from spm_mechanism.studies.study_design import load_grid

        (copy / "grid.toml").write_text(text, encoding="utf-8")
        assert load_grid(copy / "grid.toml").designs
    else:
        raise AssertionError(f"README.md:{line}: a TOML block this test does not know what to do with")


@pytest.mark.parametrize(("line", "text"), _of("python"), ids=[f"line-{n}" for n, _ in _of("python")])
def test_python_block_runs(line, text, copy):
    if "SLURMCluster" in text:  # needs a SLURM cluster and dask-jobqueue
        compile(text, f"README.md:{line}", "exec")
        return
    r = subprocess.run([sys.executable, "-c", text], cwd=copy, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"README.md:{line}: {r.stderr[-2000:]}"


@pytest.mark.parametrize(("line", "text"), _of("yaml"), ids=[f"line-{n}" for n, _ in _of("yaml")])
def test_yaml_block_parses(line, text):
    import yaml

    assert yaml.safe_load(text)


def test_the_parse_only_check_catches_an_option_that_does_not_exist():
    from typer._click.exceptions import UsageError

    with pytest.raises(UsageError):
        _parse(typer.main.get_command(_apps()["spm"]), "spm", ["collect", "--sim", "--out", "d.csv", "--bogus"])
    with pytest.raises(UsageError):
        _parse(typer.main.get_command(_apps()["spm"]), "spm", ["study", "tolerance", "--out", "x"])  # --samples
