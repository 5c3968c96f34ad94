"""The extras: pyproject.toml and :data:`laminate.cli.extras.EXTRAS` say the same, a command whose
extra is missing stops in one line naming it (the missing module simulated by a ``None`` in
``sys.modules``, which makes the import system report it absent), nothing in the packages reads
the checkout's ``tools/`` or ``node_modules`` at run time, and ``spm --help`` loads no extra."""

from __future__ import annotations

import functools
import re
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from typer.testing import CliRunner

from laminate.cli.extras import DISTRIBUTION, EXTRAS, message, missing

ROOT = Path(__file__).resolve().parents[1]
_providers = functools.cache(metadata.packages_distributions)  # (it reads every installed distribution)


def _name(requirement: str) -> str:
    return re.split(r"[\s\[<>=!~;]", requirement, maxsplit=1)[0].lower().replace("_", "-")


def _extra_closure(extras: dict[str, list[str]], extra: str) -> set[str]:
    """The distributions an extra brings, with those of the extras it names (``laminate-spm[spm]``)."""
    out = set()
    for req in extras[extra]:
        if _name(req) == DISTRIBUTION:
            for inner in re.search(r"\[(.*?)\]", req).group(1).split(","):
                out |= _extra_closure(extras, inner.strip())
        else:
            out.add(_name(req))
    return out


def test_the_extras_table_names_the_modules_of_pyprojects_extras():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["optional-dependencies"]
    providers = {m: {d.lower() for d in ds} for m, ds in _providers().items()}
    for extra, modules in EXTRAS.items():
        dists = _extra_closure(extras, extra)
        dists |= {"distributed"} if any("dask[distributed]" in r for r in extras[extra]) else set()
        # every module comes from a distribution the extra names, and every such distribution gives one
        assert all(providers[m] & dists for m in modules), extra
        assert all(any(d in providers[m] for m in modules) for d in dists), extra
    assert _extra_closure(extras, "all") == set().union(*(_extra_closure(extras, e) for e in EXTRAS))
    assert _extra_closure(extras, "all") <= _extra_closure(extras, "dev")


def test_the_base_dependencies_hold_none_of_an_extras_modules():
    base = {_name(r) for r in tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["dependencies"]}
    providers = {d.lower() for m in {m for ms in EXTRAS.values() for m in ms}
                 for d in _providers()[m]}  # fmt: skip
    assert not base & providers


# (command line, module made absent, the extra the message must name)
CASES = [
    (["servo", "scan", "--port", "/dev/null"], "dynamixel_sdk", "hardware"),
    (["collect", "--sim", "--out", "d.csv"], "serial", "hardware"),
    (["identify", "d.csv", "--out", "m.npz"], "scipy", "spm"),
    (["identify", "d.csv", "--out", "m.npz", "--method", "calibrated"], "scipy", "spm"),
    (["identify", "d.csv", "--out", "m.npz", "--method", "paper-mlp"], "sklearn", "ml"),
    (["track", "euler-sweep", "--model", "m.npz", "--sim", "--out", "t"], "dynamixel_sdk", "hardware"),
    (["track", "euler-sweep", "--model", "m.npz", "--sim", "--out", "t", "--retime"], "toppra", "spm"),
    (["reproduce", "--quick", "--out", "r"], "sklearn", "ml"),
    (["study", "tolerance", "--samples", "2", "--out", "s"], "pyarrow", "study"),
    (["study", "design", "--grid", "g.toml", "--out", "s"], "distributed", "study"),
]


@pytest.mark.parametrize(("argv", "module", "extra"), CASES, ids=[" ".join(c[0][:2]) + "-" + c[1] for c in CASES])
def test_a_command_whose_extra_is_missing_names_it_in_one_line(argv, module, extra, tmp_path, monkeypatch):
    from spm_mechanism.cli import app

    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(sys.modules, module, None)
    command = "spm " + " ".join(argv[:2] if argv[0] in ("servo", "study") else argv[:1])
    r = CliRunner().invoke(app, argv)
    assert (r.exit_code, r.stdout) == (2, "")
    assert r.stderr == f"error: {message(command, [extra])}\n"
    assert f"pip install '{DISTRIBUTION}[{extra}]'" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_every_missing_extra_is_named_at_once(monkeypatch):
    for module in ("dynamixel_sdk", "sklearn"):
        monkeypatch.setitem(sys.modules, module, None)
    assert missing("spm", "hardware", "ml") == ["hardware", "ml"]
    assert message("spm reproduce", ["spm", "hardware", "ml"]) == (
        "spm reproduce needs the 'spm', 'hardware' and 'ml' extras: pip install 'laminate-spm[spm,hardware,ml]'")


def test_nothing_in_the_packages_reads_the_checkouts_tools_or_node_modules():
    """A wheel has neither: three.js is the package's own copy (laminate/io/three/)."""
    pattern = re.compile(r"node_modules|(?<![\w.-])tools/")
    hits = [f"{p.relative_to(ROOT)}:{n}" for pkg in ("laminate", "spm_mechanism")
            for p in sorted((ROOT / pkg).rglob("*")) if p.suffix in (".py", ".html", ".toml", ".json")
            and "three" not in p.relative_to(ROOT).parts[:3]
            for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1) if pattern.search(line)]  # fmt: skip
    assert hits == []


def test_spm_help_loads_no_extra_nor_numpy(tmp_path):
    code = ("import sys; sys.argv = ['spm', '--help']\nimport spm_mechanism.cli as c\n"
            "try:\n    c.main()\nexcept SystemExit:\n    pass\nprint(sorted({m.split('.')[0] for m in sys.modules}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=tmp_path)
    loaded = set(eval(out.stdout.strip().splitlines()[-1]))  # noqa: S307 (our own repr)
    assert not loaded & ({m for ms in EXTRAS.values() for m in ms} | {"numpy", "matplotlib"})


def test_an_open_outline_is_explained_without_scipy(tmp_path, monkeypatch):
    """The open-ends error of a drawing (each end's nearest other end) runs in the base install."""
    import ezdxf

    from laminate.cli import app

    monkeypatch.setitem(sys.modules, "scipy", None)
    monkeypatch.setitem(sys.modules, "scipy.spatial", None)
    doc = ezdxf.new(units=4)  # mm
    for a, b in (((0, 0), (39.99, 0)), ((40, 0), (40, 19.95)), ((40, 20), (0.02, 20)), ((0, 20), (0, 0))):
        doc.modelspace().add_line(a, b, dxfattribs={"layer": "OUTLINE"})
    doc.saveas(tmp_path / "gaps.dxf")
    r = CliRunner().invoke(app, ["build", str(tmp_path / "gaps.dxf"), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "6 open ends, the widest gap 0.05 mm" in r.stderr, r.output
    assert not (tmp_path / "o").exists()
