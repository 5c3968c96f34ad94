"""The tessellation and pop-up designs of issue 12: they build, and Miura-ori folds
by its closed-form relation under the general fold solver."""

from __future__ import annotations

import importlib.util
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import laminate
from laminate.fold.graph import fold_mechanism
from laminate.fold.solve import solve_fold

from .conftest import DESIGNS
from .test_supports import check_supports


def _module(name: str):
    spec = importlib.util.spec_from_file_location(f"design_{name.replace('-', '_')}", DESIGNS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


miura = _module("miura")


@pytest.mark.parametrize("angle_deg, rho_z_deg", [(60.0, 60.0), (45.0, 100.0), (72.0, 30.0)])
def test_folded_miura_matches_its_closed_form_fold_relation(angle_deg, rho_z_deg):
    d = laminate.load_design(DESIGNS / "miura.py", rows=3, cols=4, angle_deg=angle_deg)
    mv = d.notes["mv"]
    guess = {name: 0.3 * sign for name, sign in mv.items()}  # start on the Miura branch
    rho_z = math.radians(rho_z_deg)
    s = solve_fold(fold_mechanism(d), {"z001-001": rho_z * mv["z001-001"]}, model="pin", guess=guess)
    assert s.dof == 1 and s.residual < 1e-6
    rho_s = miura.straight_fold(rho_z, math.radians(angle_deg))
    for name, phi in s.angles.items():
        want = rho_s if name.startswith("s") else rho_z
        assert phi == pytest.approx(mv[name] * want, abs=1e-6), name


def test_miura_folds_flat_at_the_end_of_its_range():
    # Near 180 deg on the zig-zag creases the straight ones follow towards 180 too.
    g = math.radians(60.0)
    assert miura.straight_fold(math.radians(179.0), g) > math.radians(170.0)
    assert miura.straight_fold(0.0, g) == 0.0
    assert miura.straight_fold(math.radians(90.0), math.pi / 2) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("name, params", [
    ("miura", {"rows": 5, "cols": 6, "angle_deg": 55.0}),
    ("yoshimura", {"rows": 4, "cols": 4}),
    ("popup-box", {}),
])
def test_tessellation_and_popup_designs_build_with_bridges(name, params):
    b = laminate.build(laminate.load_design(DESIGNS / f"{name}.py", **params))
    assert b.bridges, "an enclosed panel needs a bridge"
    check_supports(b)


@given(st.integers(2, 5), st.integers(2, 5), st.floats(15.0, 30.0))
@settings(max_examples=6, deadline=None)
def test_yoshimura_sheets_build(rows, cols, size):
    b = laminate.build(laminate.load_design(DESIGNS / "yoshimura.py", rows=rows, cols=cols, width=size * 1.5,
                                            height=size))
    check_supports(b)


def test_design_parameters_are_checked():
    with pytest.raises(laminate.DesignError, match=r"miura: rows = 0 must be a whole number in 1\.\.200"):
        laminate.load_design(DESIGNS / "miura.py", rows=0)
    with pytest.raises(laminate.DesignError, match=r"miura: angle_deg = 120 must be in \(0, 90\]"):
        laminate.load_design(DESIGNS / "miura.py", angle_deg=120)


def test_cli_preview_folds_the_whole_miura_sheet_from_one_hinge(tmp_path):
    """`laminate preview designs/miura.py --fold <one hinge>=DEG` starts on the hinges'
    mountain/valley senses, so the whole sheet folds (not a partial fold near flat)."""
    import json

    from typer.testing import CliRunner

    from laminate.cli import app

    out = tmp_path / "p"
    r = CliRunner().invoke(app, ["preview", str(DESIGNS / "miura.py"), "-p", "rows=3", "-p", "cols=3",
                                 "--fold", "z001-001=60", "--out", str(out)])
    assert r.exit_code == 0, r.output
    folded = json.loads((out / "manifest.json").read_text())["folded"]
    d = laminate.load_design(DESIGNS / "miura.py", rows=3, cols=3)
    mv, g = d.notes["mv"], math.radians(d.notes["angle_deg"])
    rho_s = miura.straight_fold(math.radians(60.0), g)
    for name, h in folded["hinges"].items():
        want = rho_s if name.startswith("s") else math.radians(60.0)
        assert math.radians(h["angle_deg"]) == pytest.approx(mv[name] * want, abs=1e-6), name


def test_sense_guess_is_off_when_a_driver_folds_against_its_sense():
    from laminate.fold.solve import sense_guess

    d = laminate.load_design(DESIGNS / "miura.py", rows=3, cols=3)
    mv = d.notes["mv"]
    assert sense_guess(d, {"z001-001": 0.5 * mv["z001-001"]}) == {n: 0.3 * s for n, s in mv.items()}
    assert sense_guess(d, {"z001-001": -0.5 * mv["z001-001"]}) is None


def test_sheet_pairs_are_the_hinged_pairs_and_the_panels_meeting_at_a_corner():
    from laminate.io.mesh import hinged_pairs, sheet_pairs

    b = laminate.build(laminate.load_design(DESIGNS / "miura.py", rows=4, cols=4))
    pairs = sheet_pairs(b)
    assert pairs[:len(b.hinges)] == hinged_pairs(b)
    assert len({frozenset(p) for p in pairs}) == len(pairs)
    # 24 hinges of a 4x4 grid, and 2 diagonals in each of its 3x3 inner corners.
    assert len(pairs) == 24 + 2 * 3 * 3
    for a, c in pairs[len(b.hinges):]:
        meet = b.outlines[a].intersection(b.outlines[c])
        assert meet.area == 0 and meet.length == 0 and not meet.is_empty, (a, c)


@pytest.mark.parametrize("deg, collide", [(60.0, False), (120.0, False), (160.0, False), (179.0, True)])
def test_a_folded_miura_collides_only_where_its_rigid_panels_do(tmp_path, deg, collide):
    """Folded on pins, panels that share only a corner overlapped there by the
    flexible sheet's thickness: `preview --fold z001-001=60` printed 14 collisions of
    0.000 mm^3 (and --strict failed); at 160 deg the pins' offset near the hinges
    added 0.16 mm^3 ones.  Folded nearly flat, the thick panels really run into each
    other, by hundreds of mm^3, and that is still reported."""
    import json

    from typer.testing import CliRunner

    from laminate.cli import app

    out = tmp_path / "p"
    r = CliRunner().invoke(app, ["preview", str(DESIGNS / "miura.py"), "--fold", f"z001-001={deg:g}",
                                 "--out", str(out), "--strict"])
    found = json.loads((out / "manifest.json").read_text())["folded"]["collisions"] if out.exists() else None
    if not collide:
        assert r.exit_code == 0, r.output
        assert found == [] and "no collisions" in r.output
    else:
        assert r.exit_code == 3, r.output
        assert max(c["volume_mm3"] for c in found) > 100
        assert all(any("rigid" in layer for pair in c["layers"] for layer in pair) for c in found)


@pytest.mark.parametrize("deg", [60.0, 85.0, 90.0])
def test_the_popup_box_erects_without_collisions(deg):
    """Its walls erected on pins met by 0.21 mm along each corner (1 mm^3 at 90 deg):
    the pin's offset from the arc its 1.53 mm gaps are sized for, under which they
    just touch.  Overlaps that near a folded hinge are the pin's (pin_allowance)."""
    from laminate.fold.graph import fold_mechanism
    from laminate.fold.solve import solve_fold
    from laminate.io.mesh import collisions, flat_solids, fold_collisions, hinged_pairs, sheet_pairs, solved_solids

    b = laminate.build(laminate.load_design(DESIGNS / "popup-box.py"))
    mech = fold_mechanism(b, None)
    state = solve_fold(mech, {f"floor-{side}": math.radians(deg) for side in ("south", "north", "east", "west")}, "pin")
    folded = solved_solids(flat_solids(b), mech, state)
    assert fold_collisions(folded, b, state) == ()
    if deg == 90.0:  # without the allowance: the four corners
        raw = collisions(folded, sheet_pairs(b), skip=hinged_pairs(b))
        assert len(raw) == 4 and all(0.5 < c.volume < 2.0 for c in raw)
