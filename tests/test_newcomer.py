"""What a newcomer met (issue 21), each held where it could come back: default output folders of
two commands or of a drawing and its sidecar apart, the strain plot's limits per layer, the
overview's titles, material and engraved labels, the laser bed, plurals, float noise and the order of
drawn hinges, study reports that say why a figure is n/a, and one stated time of ``spm reproduce
--quick``.  (The README's blocks: ``tests/test_readme.py``; the materials table:
``tests/laminate/test_materials.py``; identify's units and training time:
``tests/spm/identification/test_mlp.py``.)"""

from __future__ import annotations

import dataclasses
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

import laminate
from laminate.cli import app as laminate_app

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = ROOT / "designs"
TALL = """name = "tall"
layup = "paper"
[[bodies]]
name = "a"
outline = [[0, 0], [8, 0], [8, 60], [0, 60]]
[[bodies]]
name = "b"
outline = [[0, 60], [8, 60], [8, 120], [0, 120]]
[[hinges]]
bodies = ["a", "b"]
"""


def _manifest(folder: Path) -> dict:
    return json.loads((folder / "manifest.json").read_text(encoding="utf-8"))


# ------------------------------------------------------------------ default output folders


def test_a_drawing_and_its_sidecar_build_into_folders_of_their_own(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for design in ("gripper.toml", "gripper.dxf"):
        r = CliRunner().invoke(laminate_app, ["build", str(DESIGNS / design)])
        assert r.exit_code == 0, r.output
    assert _manifest(tmp_path / "output" / "gripper")["design_file"] == "gripper.toml"
    assert _manifest(tmp_path / "output" / "gripper-dxf")["design_file"] == "gripper.dxf"


def test_laminate_preview_of_the_spm_and_spm_preview_keep_their_own_default_folders(tmp_path, monkeypatch):
    from spm_mechanism.cli import app as spm_app

    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(laminate_app, ["preview", str(DESIGNS / "spm.py")])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(spm_app, ["preview", "20", "-15"])
    assert r.exit_code == 0, r.output
    kinds = {p.name: _manifest(p)["kind"] for p in (tmp_path / "output").iterdir()}
    assert kinds == {"spm-preview": "laminate preview", "spm-pose": "spm preview"}


# ------------------------------------------------------------------ the laser bed


def test_a_sheet_larger_than_the_laser_bed_builds_with_a_warning_naming_both(tmp_path):
    r = CliRunner().invoke(laminate_app, ["validate", str(DESIGNS / "chain.py"), "--param", "n=100"])
    assert r.exit_code == 0, r.output
    warning = [line for line in r.stderr.splitlines() if line.startswith("warning:")]
    assert len(warning) == 1 and "2020 x 40 mm" in warning[0] and "812.8 x 508 mm" in warning[0]
    big = tmp_path / "big.toml"
    big.write_text(TALL.replace('layup = "paper"', 'layup = "paper"\n[sheet]\nbed = [100, 200]'), encoding="utf-8")
    r = CliRunner().invoke(laminate_app, ["validate", str(big)])
    assert r.exit_code == 0 and "warning" not in r.stderr, r.output  # 28 x 140 mm on a 100 x 200 mm bed
    big.write_text(TALL.replace('layup = "paper"', 'layup = "paper"\n[sheet]\nbed = [100, 120]'), encoding="utf-8")
    assert "100 x 120 mm" in CliRunner().invoke(laminate_app, ["validate", str(big)]).stderr
    big.write_text(TALL.replace('layup = "paper"', 'layup = "paper"\n[sheet]\nbed = [100]'), encoding="utf-8")
    r = CliRunner().invoke(laminate_app, ["validate", str(big)])
    assert r.exit_code == 2 and "sheet bed must be [width, height]" in r.stderr


def test_one_bridge_holds_the_island_in_the_singular(tmp_path):
    r = CliRunner().invoke(laminate_app, ["build", str(DESIGNS / "popup-box.py"), "--out", str(tmp_path / "b")])
    assert r.exit_code == 0, r.output
    text = " ".join(r.stdout.split())
    assert "1 bridge of 0.5 mm holds the island" in text and "1 vertex relief in the release cuts it free" in text


# ------------------------------------------------------------------ drawings


def test_an_imported_drawing_has_no_float_noise_and_its_hinges_in_alphabetical_order(tmp_path):
    out = tmp_path / "g.toml"
    for drawing in (ROOT / "tests" / "data" / "gripper-inkscape.svg", DESIGNS / "gripper.dxf"):
        r = CliRunner().invoke(laminate_app, ["import", str(drawing), "--out", str(out)])
        assert r.exit_code == 0, r.output
        text = out.read_text(encoding="utf-8")
        assert not re.findall(r"-0\.0\b|\d\.\d{10,}|e-1\d", text), drawing
        hinges = laminate.load_design(out).hinges
        assert [sorted(h.bodies) for h in hinges] == [list(h.bodies) for h in hinges]
        assert [h.bodies for h in hinges] == sorted(h.bodies for h in hinges)


# ------------------------------------------------------------------ pictures


def _png(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB")).astype(int)


def test_overview_titles_of_a_narrow_design_stand_apart(tmp_path):
    from laminate.io.picture import _ABOVE, _TITLE, overview_png

    (tmp_path / "tall.toml").write_text(TALL, encoding="utf-8")
    dpi = 110
    img = _png(overview_png(laminate.build(laminate.load_design(tmp_path / "tall.toml")), dpi=dpi))
    band = img[int(_TITLE * dpi): int((_TITLE + _ABOVE) * dpi)].sum(-1) < 3 * 160  # the first row's titles
    ink = np.flatnonzero(band.any(axis=0))
    titles = 1 + int(np.sum(np.diff(ink) > 0.07 * dpi))  # ink separated by more than a word space
    assert titles >= 2 and ink[0] > 0 and ink[-1] < img.shape[1] - 1


def test_a_two_metre_chain_shows_its_material_not_only_red_cuts():
    from laminate.io.picture import overview_png

    img = _png(overview_png(laminate.build(laminate.load_design(DESIGNS / "chain.py", n=100))))
    near = lambda rgb: int((np.abs(img - np.array(rgb)).sum(-1) < 40).sum())  # noqa: E731
    assert near((0xB8, 0xC7, 0x7A)) > 2 * near((0xE0, 0x00, 0x00))  # fiberglass against cut red


def test_the_coupons_engraved_labels_are_drawn(tmp_path):
    from laminate.io.picture import overview_png

    r = CliRunner().invoke(laminate_app, ["hinge-study", "--gap", "1:3:1", "--width", "10", "--coupon",
                                          "--out", str(tmp_path / "s")])  # fmt: skip
    assert r.exit_code == 0, r.output
    b = laminate.build(laminate.load_design(tmp_path / "s" / "coupon.toml"))
    assert any(lb.labels for lb in b.layers)
    bare = dataclasses.replace(b, layers=tuple(dataclasses.replace(lb, labels=()) for lb in b.layers),
                               release_labels=())  # fmt: skip
    dark = lambda img: int((img.sum(-1) < 150).sum())  # noqa: E731 (black text)
    assert dark(_png(overview_png(b))) > dark(_png(overview_png(bare))) + 50


def test_strain_plot_draws_each_flexible_layer_against_its_own_limit():
    from matplotlib.figure import Figure

    from laminate import hinges
    from laminate.io.study import _series, _strain_curves, swept_parameter
    from laminate.layup import preset

    study = hinges.sweep([preset("paper")], np.arange(1.0, 6.0), [10.0])
    ax = Figure().subplots()
    layers, _ = _strain_curves(ax, study, swept_parameter(study), _series(study, "gap", 8, False), None)
    limits = {line.get_color(): line.get_ydata()[0] for line in ax.lines if line.get_linestyle() == ":"}
    curves = {line.get_color(): np.asarray(line.get_ydata()) for line in ax.lines if line.get_linestyle() != ":"}
    assert set(limits) == set(curves) and len(curves) == len(layers) == 2  # the fabrics share one, polyester
    for name, lim in zip(study.layer_names, study.strain_limits):
        colour = next(h.get_color() for h in layers if name in h.get_label())
        assert limits[colour] == pytest.approx(lim)
        assert np.allclose(curves[colour], study.columns[f"strain:{name}"])


# ------------------------------------------------------------------ numbers in words


def test_a_tiny_collision_volume_is_printed_as_the_manifest_has_it(capsys):
    from laminate.cli.preview import print_collisions
    from laminate.io.mesh import Collision

    print_collisions([Collision(("a", "b"), 1e-05, (("rigid", "rigid"),))], "folded")
    assert "collide: 1e-05 mm^3" in capsys.readouterr().out


def test_a_design_ranking_says_why_a_figure_is_na():
    from spm_mechanism.studies.study_report import _ranking_lines

    entry = {"rank": 1, "design": 0, **{f"alpha{i}_deg": 90.0 for i in range(1, 6)}, "hinge_gap_mm": 3.0,
             "hinge_width_mm": 10.0, "layup": "paper", "calibrated_p50_deg": 0.2, "calibrated_p95_deg": 0.3,
             "ideal_p50_deg": 0.6, "ideal_p95_deg": 1.2, "workspace_sr": 6.2, "singularity_margin": 0.6,
             "max_fold_deg": 140.0, "hinge_range_deg": 176.0, "hinge_range_ok": 1.0,
             "bending_stiffness_nmm_per_rad": 3.3, "worst_strain_ratio": 0.5, "collision_fraction": float("nan"),
             "collision_note": "its flat pattern cannot be cut: crank1: servo horn hole does not fit"}  # fmt: skip
    text = "\n".join(_ranking_lines([entry]))
    assert "n/a (note)" in text and "- design 0: its flat pattern cannot be cut" in text and "nan" not in text


def test_spm_reproduce_quick_states_one_time_in_its_help_and_the_readme():
    from spm_mechanism.cli import app as spm_app

    r = CliRunner().invoke(spm_app, ["reproduce", "-h"])
    helped = re.search(r"A small run in about (\w+) minutes", " ".join(r.stdout.split())).group(1)
    readme = " ".join((ROOT / "README.md").read_text(encoding="utf-8").split())
    assert f"--quick about {helped} minutes" in readme and f"`spm reproduce --quick` takes about {helped} minutes" in readme
