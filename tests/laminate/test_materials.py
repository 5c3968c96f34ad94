"""Materials and layups of the user's own: tables, aliases, layup files, objects from Python."""

from __future__ import annotations

import math

import pytest
from typer.testing import CliRunner

import laminate
from laminate.cli import app
from laminate.hinges import section

runner = CliRunner()
PAIR = [{"name": "a", "outline": [[0, 0], [20, 0], [20, 20], [0, 20]]},
        {"name": "b", "outline": [[20, 0], [40, 0], [40, 20], [20, 20]]}]


def layers(rigid="fr4", flex="kapton"):
    return [{"name": "rigid", "material": rigid, "role": "rigid", "thickness": 0.5},
            {"name": "glue", "material": "acrylic-adhesive", "role": "adhesive", "thickness": 0.05},
            {"name": "flex", "material": flex, "role": "flexible", "thickness": 0.05}]


def design(**extra):
    return laminate.design_from_mapping({"name": "m", "bodies": PAIR, "hinges": [{"bodies": ["a", "b"]}], **extra})


@pytest.mark.parametrize("alias, target", [("pet", "polyester"), ("mylar", "polyester"), ("fr4", "fiberglass"),
                                           ("carbon-fiber", "carbon-fiber"), ("kapton", "kapton")])
def test_aliases_users_expect_build_with_properties(alias, target):
    d = design(layers=layers(rigid=alias if alias in ("fr4", "carbon-fiber") else "fr4",
                             flex=alias if alias not in ("fr4", "carbon-fiber") else "kapton"))
    mats = {layer.material.name: layer.material for layer in d.layup.layers}
    assert target in mats
    m = mats[target]
    assert m.youngs_modulus > 0 and m.shear_modulus > 0 and m.density > 0 and 0 < m.strain_limit < 1
    assert laminate.build(d).layers[0].device.area > 0


def test_any_material_name_builds_and_a_table_gives_its_properties_in_datasheet_units():
    d = design(layers=layers(rigid="lab-g10", flex="film-x"),
               materials={"film-x": {"modulus": 3.0, "density": 1300, "strain_limit": 0.02, "color": "#AA0000",
                                     "description": "our film", "poisson": 0.4}})
    flex = d.layup.layers[2].material
    assert flex.youngs_modulus == 3000.0 and flex.density == 1.3 and flex.color == "#aa0000"
    assert flex.shear_modulus == pytest.approx(3000.0 / 2.8)
    assert flex.origin("youngs_modulus").endswith("[materials.film-x]")
    rigid = d.layup.layers[0].material
    assert rigid.youngs_modulus is None and rigid.name == "lab-g10"
    # The build needs no constants; the hinge gap needs only thicknesses.
    b = laminate.build(d)
    assert b.hinges[0].gap == pytest.approx(math.pi * (0.5 + 0.05 + 0.025))


def test_a_design_table_overrides_a_builtin_and_keeps_the_rest():
    d = design(layup="paper", materials={"polyester": {"modulus": 4.0}})
    pet = next(layer.material for layer in d.layup.layers if layer.name == "polyester")
    assert pet.youngs_modulus == 4000.0 and pet.shear_modulus == laminate.MATERIALS["polyester"].shear_modulus
    assert pet.origin("shear_modulus") == laminate.MATERIALS["polyester"].source
    s = section(d.layup)
    assert s.bending_rigidity > 0


def test_a_command_that_needs_a_missing_property_says_which(tmp_path):
    f = tmp_path / "own.toml"
    f.write_text('name = "own"\n'
                 '[[layers]]\nname = "r"\nmaterial = "fr4"\nrole = "rigid"\nthickness = 0.5\n'
                 '[[layers]]\nname = "f"\nmaterial = "film-x"\nrole = "flexible"\nthickness = 0.05\n'
                 '[materials.film-x]\ndensity = 1300\n'
                 '[[bodies]]\nname = "a"\noutline = [[0, 0], [10, 0], [10, 10], [0, 10]]\n')
    assert runner.invoke(app, ["build", str(f), "--out", str(tmp_path / "o")]).exit_code == 0
    r = runner.invoke(app, ["hinge-study", "--layup", str(f), "--gap", "1:2:1", "--width", "10"])
    assert r.exit_code == 2
    lines = r.output.strip().splitlines()
    assert lines == ["error: material 'film-x' (layer 'f') has no modulus, which laminate hinge-study needs; "
                     "add modulus = ... to [materials.film-x]"]


def test_a_layup_file_relative_to_the_design_is_shared(tmp_path):
    (tmp_path / "layups").mkdir()
    (tmp_path / "layups" / "lab.toml").write_text(
        'name = "lab"\ndescription = "our stack"\nunits = "in"\n'
        '[materials.our-pet]\nmodulus = 4.5\nstrain_limit = 0.02\n'
        '[[layers]]\nname = "r"\nmaterial = "fr4"\nrole = "rigid"\nthickness = 0.02\n'
        '[[layers]]\nname = "f"\nmaterial = "our-pet"\nrole = "flexible"\nthickness = 0.005\n')
    (tmp_path / "d.toml").write_text(
        'name = "d"\nlayup = "layups/lab.toml"\n'
        '[[bodies]]\nname = "a"\noutline = [[0, 0], [10, 0], [10, 10], [0, 10]]\n')
    d = laminate.load_design(tmp_path / "d.toml")
    assert d.layup.name == "lab" and d.layup.description == "our stack"
    assert d.layup.layers[0].thickness == pytest.approx(0.508)
    assert d.layup.layers[1].material.youngs_modulus == 4500.0
    (tmp_path / "e.toml").write_text('name = "e"\nlayup = "layups/none.toml"\n')
    r = runner.invoke(app, ["validate", str(tmp_path / "e.toml")])
    assert r.exit_code == 2 and "layup file 'layups/none.toml' not found" in r.output


def test_python_designs_pass_layup_layer_and_material_objects():
    film = laminate.Material("film", youngs_modulus=2000.0, shear_modulus=700.0, strain_limit=0.02)
    stack = laminate.Layup("mine", (laminate.Layer("r", laminate.MATERIALS["fiberglass"], "rigid", 0.5),
                                    laminate.Layer("f", film, "flexible", 0.1)))
    d = laminate.design_from_mapping({"name": "py", "layup": stack, "bodies": PAIR, "hinges": [{"bodies": ["a", "b"]}]})
    assert d.layup is stack
    d2 = laminate.design_from_mapping({"name": "py", "bodies": PAIR, "hinges": [{"bodies": ["a", "b"]}],
                                       "layers": [stack.layers[0], {"name": "f", "material": film, "role": "flexible",
                                                                     "thickness": 0.1}]})
    assert d2.layup.layers[1].material is film
    with pytest.raises(laminate.DesignError) as e:
        laminate.design_from_mapping({"name": "py", "bodies": PAIR, "layup": [stack] * 50})
    assert len(str(e.value)) < 200  # no 2 KB repr


def test_bad_material_tables_are_one_line():
    for table, words in (({"modulus": -1}, "modulus -1 GPa must be positive"),
                         ({"colour": "red"}, "unknown key 'colour'"),
                         ({"color": "red"}, "color must be '#rrggbb'"),
                         ({"density": "heavy"}, "density must be a number")):
        with pytest.raises(laminate.DesignError, match=words):
            design(layers=layers(flex="x"), materials={"x": table})


def test_materials_command_lists_every_material_with_its_source(tmp_path):
    r = runner.invoke(app, ["materials"])
    assert r.exit_code == 0, r.output
    for name in ("fiberglass", "polyester", "kapton", "carbon-fiber", "fr4", "mylar", "pet"):
        assert name in r.output
    assert "Kapton HN" in r.output
    f = tmp_path / "d.toml"
    f.write_text('name = "d"\nlayup = "paper"\n[materials.polyester]\nmodulus = 4.0\n'
                 '[[bodies]]\nname = "a"\noutline = [[0, 0], [10, 0], [10, 10], [0, 10]]\n')
    r = runner.invoke(app, ["materials", str(f)])
    assert r.exit_code == 0, r.output
    squashed = "".join(r.output.replace("│", "").split())
    assert "modulus:" in squashed and "[materials.polyester]" in squashed


def test_materials_names_each_alias_under_its_material_without_repeating_its_sources():
    import re

    from laminate.layup import ALIASES, MATERIALS

    r = runner.invoke(app, ["materials"])
    assert r.exit_code == 0, r.output
    lines = [line.split("│") for line in r.output.splitlines() if line.startswith("│")]
    names = " ".join(cells[1] for cells in lines)  # the material column, over the lines rich folds it into
    for alias in ALIASES:
        assert len(re.findall(rf"(?<![\w-]){re.escape(alias)}(?![\w-])", names)) == 1, alias
    assert sum(line.startswith("├") for line in r.output.splitlines()) == len(MATERIALS) - 1  # a row per material
    squashed = "".join(r.output.replace("│", "").split())
    assert squashed.count("".join(MATERIALS["fiberglass"].source.split())[:40]) == 1
