"""Issue 9 for the laminate command: writes stay inside their folder, earlier outputs
are recognised by their manifest's file list, permissions follow the umask, SIGTERM
cleans up, and what a stranger reads (help, version, JSON, tables, manifests)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import signal
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import ezdxf
import pytest
from typer.testing import CliRunner

import laminate
from laminate.cli import app
from laminate.errors import DesignError
from laminate.io import write_build
from laminate.io.folder import Terminated, inside

from .conftest import DESIGNS

LAMINATE = str(Path(sys.executable).parent / "laminate")
THREE = DESIGNS / "three-link.toml"


def invoke(*args: str):
    return CliRunner().invoke(app, list(args))


# ------------------------------------------------------------------ 2.1 no write leaves the folder


def test_layer_name_cannot_write_outside_the_output_folder(tmp_path):
    """Even a build whose layer name slipped past validation cannot write outside."""
    b = laminate.build(laminate.load_design(THREE))
    bad = dataclasses.replace(b.layers[0].layer, name="x/../../../../pwned")
    b = dataclasses.replace(b, layers=(dataclasses.replace(b.layers[0], layer=bad), *b.layers[1:]))
    (tmp_path / "deep" / "er").mkdir(parents=True)
    with pytest.raises(DesignError, match=r"would be written outside"):
        write_build(b, tmp_path / "deep" / "er" / "out")
    found = [p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")]
    assert found == ["deep", "deep/er"], found
    assert not list(tmp_path.parent.glob("pwned*")) and not list(Path("/").glob("pwned*"))


def test_inside_refuses_every_escape(tmp_path):
    (tmp_path / "link").symlink_to("/tmp")
    for rel in ("../a", "/etc/passwd", "a/../../b", "a\x00b", "", "link/x"):
        with pytest.raises(DesignError, match="would be written outside"):
            inside(tmp_path, rel)
    assert inside(tmp_path, "layers/00-a.dxf") == tmp_path / "layers" / "00-a.dxf"


def test_name_rule_keeps_every_shipped_design(standard_designs):
    from laminate.limits import name_problem

    for d in standard_designs.values():
        names = [d.name, *(lay.name for lay in d.layup.layers), *(b.name for b in d.bodies), *(h.name for h in d.hinges)]
        assert [n for n in names if name_problem(n)] == []


# ------------------------------------------------------------------ 2.2 data loss


def test_a_stray_manifest_does_not_make_a_folder_an_earlier_build(tmp_path):
    w = tmp_path / "w"
    w.mkdir()
    (w / "manifest.json").write_text("{}")
    (w / "app.js").write_text("precious")
    r = invoke("build", str(THREE), "--out", str(w))
    assert r.exit_code == 2 and "not an earlier build" in r.stderr and "kind None" in r.stderr, r.stderr
    assert (w / "app.js").read_text() == "precious" and sorted(p.name for p in w.iterdir()) == ["app.js", "manifest.json"]


def test_an_earlier_build_holding_a_foreign_file_is_not_replaced(tmp_path):
    out = tmp_path / "out"
    assert invoke("build", str(THREE), "--out", str(out)).exit_code == 0
    (out / "layers" / "notes.txt").write_text("mine")
    r = invoke("build", str(THREE), "--out", str(out))
    assert r.exit_code == 2 and "'layers/notes.txt', which its manifest.json does not list" in r.stderr, r.stderr
    assert (out / "layers" / "notes.txt").read_text() == "mine"
    (out / "layers" / "notes.txt").unlink()
    (out / "empty").mkdir()
    r = invoke("build", str(THREE), "--out", str(out))
    assert r.exit_code == 2 and "the folder 'empty'" in r.stderr, r.stderr
    (out / "empty").rmdir()
    (out / "release.dxf").unlink()
    r = invoke("build", str(THREE), "--out", str(out))
    assert r.exit_code == 2 and "'release.dxf', which its manifest.json lists, is missing" in r.stderr


def test_an_earlier_build_is_replaced_and_one_from_format_1_too(tmp_path):
    out = tmp_path / "out"
    assert invoke("build", str(THREE), "--out", str(out)).exit_code == 0
    doc = json.loads((out / "manifest.json").read_text())
    legacy = {k: v for k, v in doc.items() if k not in ("kind", "files", "tool_version", "design_sha256")}
    legacy["format_version"] = 1
    (out / "manifest.json").write_text(json.dumps(legacy))
    r = invoke("build", str(THREE), "--out", str(out))
    assert r.exit_code == 0, r.stderr
    assert json.loads((out / "manifest.json").read_text())["format_version"] == 2


def test_a_manifest_changed_after_a_check_is_read_again(tmp_path):
    """The destination check reads an earlier manifest once per version of the file."""
    from laminate.io.folder import check_destination

    out = tmp_path / "out"
    assert invoke("build", str(THREE), "--out", str(out)).exit_code == 0
    check_destination(out)  # an earlier build: fine, and its manifest is now cached
    mf = out / "manifest.json"
    text = mf.read_text()
    st = mf.stat()
    mf.write_text(text.replace('"laminate build"', '"laminate bxild"'))  # same size
    os.utime(mf, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    with pytest.raises(DesignError, match="kind 'laminate bxild'"):
        check_destination(out)


def test_outputs_of_one_kind_do_not_replace_another(tmp_path):
    b, s = tmp_path / "b", tmp_path / "s"
    assert invoke("build", str(THREE), "--out", str(b)).exit_code == 0
    assert invoke("hinge-study", "--gap", "1,2", "--out", str(s)).exit_code == 0
    r = invoke("hinge-study", "--gap", "1,2", "--out", str(b))
    assert r.exit_code == 2 and "not an earlier hinge study" in r.stderr
    r = invoke("build", str(THREE), "--out", str(s))
    assert r.exit_code == 2 and "kind 'laminate hinge-study'" in r.stderr
    assert invoke("hinge-study", "--gap", "1,3", "--out", str(s)).exit_code == 0  # its own kind: replaced


# ------------------------------------------------------------------ 4. umask, SIGTERM


@pytest.mark.parametrize("mask", [0o022, 0o002, 0o077])
def test_output_folders_and_files_honour_the_umask(tmp_path, mask):
    b = laminate.build(laminate.load_design(THREE))
    old = os.umask(mask)
    try:
        out = write_build(b, tmp_path / "out")
    finally:
        os.umask(old)
    for p in [out, *out.rglob("*")]:
        want = (0o777 if p.is_dir() else 0o666) & ~mask
        assert p.stat().st_mode & 0o777 == want, (p, oct(p.stat().st_mode))


def test_sigterm_during_a_write_leaves_no_temporary_folder(tmp_path, monkeypatch):
    import laminate.io as lio

    b = laminate.build(laminate.load_design(THREE))
    out = write_build(b, tmp_path / "out")  # an earlier build that must survive
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    real = lio.write_file
    calls = []

    def write_then_terminate(folder, rel, data):
        calls.append(rel)
        path = real(folder, rel, data)
        if len(calls) == 2:
            os.kill(os.getpid(), signal.SIGTERM)
        return path

    monkeypatch.setattr(lio, "write_file", write_then_terminate)
    with pytest.raises(Terminated) as err:
        write_build(b, out)
    assert err.value.code == 143 and len(calls) == 2
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL or callable(signal.getsignal(signal.SIGTERM))


def test_sigterm_handler_is_only_installed_during_the_write(tmp_path):
    old = signal.getsignal(signal.SIGTERM)
    write_build(laminate.build(laminate.load_design(THREE)), tmp_path / "out")
    assert signal.getsignal(signal.SIGTERM) == old


# ------------------------------------------------------------------ 1 and 4: what a stranger reads


COMMANDS = ("build", "validate", "layups", "hinge-study", "preview")


def test_version_comes_from_the_package_metadata():
    r = subprocess.run([LAMINATE, "--version"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == f"laminate {version('laminate-spm')}"


@pytest.mark.parametrize("command", ("", *COMMANDS))
def test_short_help_on_every_command_in_plain_style(command):
    args = [command] if command else []
    short, long = invoke(*args, "-h"), invoke(*args, "--help")
    assert short.exit_code == 0 and short.stdout == long.stdout and "Usage: " in short.stdout
    for placeholder in ("<bool>", "<list[str]>", "<path>", "<float>", "<str>", "{design}", "{DESIGN}"):
        assert placeholder not in short.stdout, (command, placeholder)


def test_build_json_prints_the_summary(tmp_path):
    r = invoke("build", str(THREE), "--out", str(tmp_path / "o"), "--json")
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["name"] == "three-link" and doc["folder"] == str(tmp_path / "o") and doc["bodies"] == 3
    assert [h["name"] for h in doc["hinges"]] == ["base-arm", "arm-tip"]
    assert [lay["cut_file"] for lay in doc["layers"]][0] == "layers/00-rigid-bottom.dxf"


def test_one_hinge_is_not_one_hinges(tmp_path):
    (tmp_path / "pair.toml").write_text(
        'name = "pair"\nlayup = "paper"\n[[bodies]]\nname = "a"\noutline = [[0, 0], [20, 0], [20, 20], [0, 20]]\n'
        '[[bodies]]\nname = "b"\noutline = [[20, 0], [40, 0], [40, 20], [20, 20]]\n[[hinges]]\nbodies = ["a", "b"]\n')
    r = invoke("validate", str(tmp_path / "pair.toml"))
    assert "2 bodies, 1 hinge, 7 layers" in r.stdout, r.stdout


def test_tables_are_not_cut_to_80_columns_off_a_terminal(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "COLUMNS"}
    r = subprocess.run([LAMINATE, "build", str(THREE), "--out", "o"], cwd=tmp_path, capture_output=True,
                       text=True, timeout=60, env=env)
    assert r.returncode == 0, r.stderr
    assert max(len(line) for line in r.stdout.splitlines()) > 80
    assert "layers/01-adhesive-bottom.dxf" in r.stdout and "…" not in r.stdout


# ------------------------------------------------------------------ manifests


def _floats(value):
    if isinstance(value, float):
        yield value
    elif isinstance(value, dict):
        for v in value.values():
            yield from _floats(v)
    elif isinstance(value, list):
        for v in value:
            yield from _floats(v)


def test_manifest_carries_tool_version_design_sha256_and_its_files(tmp_path):
    out = write_build(laminate.build(laminate.load_design(THREE)), tmp_path / "o", design_file=THREE)
    doc = json.loads((out / "manifest.json").read_text())
    assert doc["kind"] == "laminate build" and doc["format_version"] == 2
    assert doc["tool_version"] == version("laminate-spm")
    assert doc["design_sha256"] == hashlib.sha256(THREE.read_bytes()).hexdigest()
    on_disk = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert sorted([*doc["files"], "manifest.json"]) == on_disk
    assert all(round(v, 9) == v for v in _floats(doc))


def test_two_builds_of_one_design_have_identical_manifests(tmp_path):
    for name in ("a", "b"):
        assert invoke("build", str(DESIGNS / "chain.py"), "-p", "n=4", "--out", str(tmp_path / name)).exit_code == 0
    assert (tmp_path / "a/manifest.json").read_bytes() == (tmp_path / "b/manifest.json").read_bytes()
    assert json.loads((tmp_path / "a/manifest.json").read_text())["params"] == {"n": 4}


def test_study_and_preview_manifests_share_the_header(tmp_path):
    assert invoke("hinge-study", "--gap", "1,2", "--layup", str(THREE), "--out", str(tmp_path / "s")).exit_code == 0
    doc = json.loads((tmp_path / "s/manifest.json").read_text())
    assert doc["kind"] == "laminate hinge-study" and doc["tool_version"] == version("laminate-spm")
    assert doc["layup_files"] == {str(THREE): hashlib.sha256(THREE.read_bytes()).hexdigest()}
    assert sorted(doc["files"]) == sorted(p.name for p in (tmp_path / "s").iterdir() if p.name != "manifest.json")


# ------------------------------------------------------------------ 2.3 hinge names, 2.4 kerf


def test_fold_finds_a_hinge_by_its_given_name(tmp_path):
    text = THREE.read_text().replace('bodies = ["base", "arm"]', 'bodies = ["base", "arm"]\nname = "elbow"', 1)
    assert 'name = "elbow"' in text
    (tmp_path / "named.toml").write_text(text)
    r = invoke("preview", str(tmp_path / "named.toml"), "--fold", "elbow=90", "--out", str(tmp_path / "p"))
    assert r.exit_code == 0, r.stderr
    doc = json.loads((tmp_path / "p/manifest.json").read_text())
    assert doc["folded"]["fold_deg"] == {"elbow": 90.0}
    r = invoke("preview", str(tmp_path / "named.toml"), "--fold", "base-arm=90", "--out", str(tmp_path / "q"))
    assert r.exit_code == 2 and "no hinge named 'base-arm'" in r.stderr and "elbow" in r.stderr


@pytest.mark.parametrize("kerf", [0.1, 1.0, 1.9])
def test_no_circle_of_negative_radius_at_any_allowed_kerf(tmp_path, kerf):
    out = write_build(laminate.build(laminate.load_design(THREE), kerf=kerf), tmp_path / "o")
    radii = [c.dxf.radius for f in out.rglob("*.dxf") for c in ezdxf.readfile(f).modelspace().query("CIRCLE")]
    assert radii and min(radii) > 0 and min(radii) == pytest.approx(1.0 - kerf / 2)


# ------------------------------------------------------------------ hinge-study wording


def test_no_variant_meeting_the_targets_says_which_and_by_how_much(tmp_path):
    r = invoke("hinge-study", "--gap", "0.5:2:0.5", "--range", "180", "--max-strain", "limit", "--out", str(tmp_path / "s"))
    assert r.exit_code == 0, r.stderr
    text = " ".join(r.stdout.split())
    assert "no variant meets the targets: --range 180 deg: the widest range is 117.5 deg (62.5 deg short)" in text
    assert re.search(r"--max-strain limit: the lowest limit ratio is 2\.17 \(layer polyester", text)
    r = invoke("hinge-study", "--gap", "1:4:1", "--max-strain", "0.001", "--json")
    assert "note: no variant meets the targets: --max-strain 0.001: the lowest peak strain is" in r.stderr


def test_study_table_reports_strain_and_ratio_of_one_layer(tmp_path):
    from laminate.io.study import read_csv

    r = invoke("hinge-study", "--gap", "1,2", "--out", str(tmp_path / "s"))
    rows = read_csv(tmp_path / "s/hinge-study.csv")
    cells = [[c.strip() for c in line.split("│")[1:-1]] for line in r.stdout.splitlines() if line.startswith("│")]
    assert len(cells) == len(rows) == 2
    for row, cell in zip(rows, cells):
        layer = row["limiting_layer"]
        assert cell[8] == layer and cell[9] == f"{float(row['strain:' + layer]):.3g}"
        assert cell[10] == f"{float(row['strain_ratio']):.2f}"
        assert row["type"] == row["kind"] == "simple"


def test_the_two_limit_lines_have_distinct_styles(monkeypatch):
    import matplotlib.axes

    from laminate import hinges
    from laminate.io.study import plots
    from laminate.layup import preset

    seen = []
    real = matplotlib.axes.Axes.axhline

    def record(self, y=0, *a, **k):
        seen.append((self, y, k.get("linestyle"), k.get("color")))
        return real(self, y, *a, **k)

    monkeypatch.setattr(matplotlib.axes.Axes, "axhline", record)
    study = hinges.sweep([preset("paper")], [0.3, 0.5, 1.0], [10.0], max_strain=0.05)
    plots(study, max_strain=0.05)
    strain = [(y, style, color) for ax, y, style, color in seen if ax.get_title().startswith("Peak strain")]
    assert {y for y, _, _ in strain} >= {0.05, 0.03, 0.15}  # the target and both materials' limits
    assert len({(str(style), color) for _, style, color in strain}) == len(strain)


def test_sigterm_to_a_real_build_leaves_no_temporary_folder(tmp_path):
    """SIGTERM as soon as the temporary folder appears: no ``.tmp-`` is left, whatever the timing."""
    import time

    proc = subprocess.Popen([LAMINATE, "build", str(DESIGNS / "chain.py"), "-p", "n=30", "--out", "out"],
                            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    sent = False
    while proc.poll() is None and time.monotonic() < deadline:
        if any(p.name.startswith(".out.tmp-") for p in tmp_path.iterdir()):
            proc.send_signal(signal.SIGTERM)
            sent = True
            break
        time.sleep(0.0005)
    _, err = proc.communicate(timeout=60)
    assert "Traceback" not in err
    assert not [p.name for p in tmp_path.iterdir() if ".tmp-" in p.name or ".old-" in p.name]
    from laminate.io.folder import output_problem

    assert proc.returncode in ((0, 143) if sent else (0,)), err
    # Either no output, or (the signal came during or after the final swap) a whole build.
    out = tmp_path / "out"
    assert not out.exists() or output_problem(out, "laminate build") is None
    if proc.returncode == 0:
        assert out.exists()
