"""`laminate view`: one page that opens from disk, drawn by Debian's chromium (SwiftShader WebGL)."""

from __future__ import annotations

import base64
import importlib.util
import io
import json
import math
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import laminate

from .conftest import DESIGNS, ROOT

TOOLS = ROOT / "tools"
CHROMIUM = Path("/usr/bin/chromium")
BACKGROUND = (0xF0, 0xF0, 0xEE)

runner = CliRunner()


def make_page(tmp_path, *args, design="three-link.toml") -> Path:
    from laminate.cli import app

    out = tmp_path / "view"
    r = runner.invoke(app, ["view", str(DESIGNS / design), *args, "--out", str(out)])
    assert r.exit_code == 0, r.output
    return out / "index.html"


class _Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs, self.tags, self.importmap, self._in_map = [], [], None, False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append((tag, a))
        self.refs += [v for k, v in a.items() if k in ("src", "href") and v]
        self._in_map = tag == "script" and a.get("type") == "importmap"

    def handle_data(self, data):
        if self._in_map:
            self.importmap = json.loads(data)
            self._in_map = False


@pytest.fixture(scope="module")
def folded_page(tmp_path_factory) -> Path:
    """The three-link page folded to base-arm 90, arm-tip -60 (built once for the tests below)."""
    return make_page(tmp_path_factory.mktemp("page"), "--fold", "base-arm=90", "--fold", "arm-tip=-60")


def test_page_is_self_contained(folded_page):
    page = folded_page
    assert sorted(p.name for p in page.parent.iterdir()) == ["index.html", "manifest.json"]
    p = _Refs()
    p.feed(page.read_text(encoding="utf-8"))
    assert all(r.startswith("data:") for r in p.refs), [r[:40] for r in p.refs if not r.startswith("data:")]
    assert p.importmap and set(p.importmap["imports"]) >= {"three", "three/addons/loaders/GLTFLoader.js"}
    assert all(u.startswith("data:text/javascript;base64,") for u in p.importmap["imports"].values())
    for u in p.importmap["imports"].values():  # every module imports only names the map has
        text = base64.b64decode(u.split(",", 1)[1]).decode()
        assert "from './" not in text and "from '../" not in text
    assert not any(t == "script" and "src" in a for t, a in p.tags)
    assert ("input", {"type": "range", "id": "fold", "min": "0", "max": "1000", "value": "1000", "step": "1"}) in p.tags
    assert base64.b64decode(page_data(page)["glb"])[:4] == b"glTF"


def page_data(page: Path) -> dict:
    """The one JSON document a page carries."""
    text = page.read_text(encoding="utf-8")
    return json.loads(text.split('<script type="application/json" id="data">')[1].split("</script>")[0])


@pytest.mark.parametrize("design", ["spm.py", "three-link.toml"])
def test_page_without_a_pose_shows_the_start(tmp_path, design):
    page = make_page(tmp_path, design=design)
    data = page_data(page)
    assert data["collisions"] == []
    b = laminate.build(laminate.load_design(DESIGNS / design))
    if design == "spm.py":  # mounted: the start is the mounts at 0, the loop closed by the solver
        from laminate.fold.solve import solve_fold

        start = solve_fold(b, {"servo1": 0.0, "servo2": 0.0}, model="pin").angles
    else:
        start = {h.name: 0.0 for h in b.hinges}
    for h in data["hinges"]:
        assert h["fold_deg"] == pytest.approx(math.degrees(start.get(h["name"], 0.0)), abs=1e-9), h["name"]


def test_bad_fold_exits_2_and_writes_nothing(tmp_path):
    from laminate.cli import app

    out = tmp_path / "view"
    r = runner.invoke(app, ["view", str(DESIGNS / "three-link.toml"), "--fold", "base-arm=500", "--out", str(out)])
    assert r.exit_code == 2 and "base-arm=500: beyond the hinge's range" in r.output
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_out_folder_of_someone_else_is_refused(tmp_path):
    from laminate.cli import app

    theirs = tmp_path / "mine"
    theirs.mkdir()
    (theirs / "notes.txt").write_text("keep me")
    r = runner.invoke(app, ["view", str(DESIGNS / "three-link.toml"), "--out", str(theirs)])
    assert r.exit_code == 2 and "is not an earlier viewer page (there is no manifest.json)" in r.output
    assert [p.name for p in theirs.iterdir()] == ["notes.txt"] and len(list(tmp_path.iterdir())) == 1


def _browse(page: Path) -> dict:
    if not CHROMIUM.exists() or shutil.which("node") is None or not (TOOLS / "node_modules" / "playwright-core").is_dir():
        pytest.skip("needs /usr/bin/chromium, node and tools/node_modules (make test installs them)")
    run = subprocess.run(["node", str(TOOLS / "view_check.mjs"), str(page), str(CHROMIUM)],
                         capture_output=True, text=True, timeout=180, check=False)
    assert run.returncode == 0, run.stderr[-2000:]
    out = json.loads(run.stdout)
    assert out["errors"] == [], out["errors"]
    return out


def _pixels(shot: str) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(base64.b64decode(shot))).convert("RGB")).astype(int)


def _model_pixels(img: np.ndarray) -> np.ndarray:
    """Pixels that are not the page's background (the canvas border aside)."""
    inner = img[2:-2, 2:-2]
    return np.any(np.abs(inner - np.array(BACKGROUND)) > 12, axis=2)


@pytest.fixture(scope="module")
def folded_browse(folded_page) -> dict:
    """What chromium drew of the folded page (one browser run for the tests below)."""
    return _browse(folded_page)


def test_chromium_draws_the_model_and_the_slider_folds_it(folded_browse):
    out = folded_browse
    assert out["ready"] == "yes" and out["requests"] == []  # nothing fetched from the network
    assert out["hinge_rows"] == 2 and out["layer_toggles"] == 7 and out["slider_text"] == "0 %"
    pose, flat, hidden = (_pixels(out["shots"][k]) for k in ("pose", "flat", "layers_off"))
    area = _model_pixels(pose).size
    assert _model_pixels(pose).sum() > 0.01 * area  # the model is drawn
    assert _model_pixels(flat).sum() > 0.01 * area
    changed = np.any(np.abs(pose - flat) > 24, axis=2).sum()
    assert changed > 0.01 * area  # the slider moved the picture
    assert _model_pixels(hidden).sum() < 0.001 * area  # every layer toggled off: nothing left


def test_a_slider_per_driver_folds_a_tree_hinge_by_hinge(folded_browse):
    # Issue 24: a tree's every hinge is a driver; its slider sets that hinge alone.
    out = folded_browse
    assert "2 driver sliders" in out["status"]
    assert [d["name"] for d in out["drivers"]] == ["base-arm", "arm-tip"]
    assert [d["value"] for d in out["drivers"]] == pytest.approx([90.0, -60.0])
    for d in out["drivers"]:
        assert d["min"] == pytest.approx(-180.0) and d["max"] == pytest.approx(180.0)
    lo, hi = out["hinge_angles"]["base-arm:lo"], out["hinge_angles"]["base-arm:hi"]
    assert lo["base-arm"] == pytest.approx(-90.0, abs=0.1) and hi["base-arm"] == pytest.approx(90.0, abs=0.1)
    assert lo["arm-tip"] == pytest.approx(-60.0, abs=0.1)  # the other hinge holds
    moved = np.any(np.abs(_pixels(out["shots"]["driver_lo"]) - _pixels(out["shots"]["driver_hi"])) > 24, axis=2)
    assert moved.sum() > 0.01 * moved.size


def test_collisions_are_listed_and_tinted_red(tmp_path):
    out = _browse(make_page(tmp_path, "--fold", "base-arm=170", "--fold", "arm-tip=170"))
    assert out["collision_rows"] == 1
    pose, flat = _pixels(out["shots"]["pose"]), _pixels(out["shots"]["flat"])

    def red(img):
        return ((img[..., 0] - img[..., 1] > 80) & (img[..., 0] - img[..., 2] > 80)).sum()

    assert red(pose) > 200 and red(flat) < 0.1 * red(pose)  # tinted at the pose only


def test_mounted_spm_folds_through_its_loop_in_the_browser(tmp_path):
    out = _browse(make_page(tmp_path, "--fold", "servo1=35", "--fold", "servo2=-25", design="spm.py"))
    assert out["ready"] == "yes" and out["requests"] == []
    assert "2 driver sliders" in out["status"] and [d["name"] for d in out["drivers"]] == ["servo1", "servo2"]
    assert out["hinge_rows"] == 5  # three hinges and the two servo mounts
    pose, flat = _pixels(out["shots"]["pose"]), _pixels(out["shots"]["flat"])
    area = _model_pixels(pose).size
    assert _model_pixels(pose).sum() > 0.01 * area and _model_pixels(flat).sum() > 0.01 * area
    assert np.any(np.abs(pose - flat) > 24, axis=2).sum() > 0.01 * area
    # Each servo along its path, and both off the pose at once (closed by Newton in the page):
    # the angles the page shows (to 0.1 deg) close the loop, as the solver's kinematics measure it.
    from laminate.fold.closure import closure, closure_geometry
    from laminate.fold.graph import fold_mechanism

    mech = fold_mechanism(laminate.build(laminate.load_design(DESIGNS / "spm.py")))
    g = closure_geometry(mech, "pin")
    assert "loops closed in the page" in out["solve_note"]
    assert len(out["hinge_angles"]) == 5  # two ends of two sliders, and both moved
    for key, shown in out["hinge_angles"].items():
        q = np.radians([shown[j.name] for j in mech.joints])
        res = closure(mech, g, q, jacobian=False)[0]
        assert np.max(np.linalg.norm(res.reshape(-1, 3), axis=1)) < 0.2, key  # mm, from the angles' rounding
    assert out["hinge_angles"]["servo1:hi"]["servo2"] == pytest.approx(-25.0, abs=0.1)  # the other one held


def test_a_miura_sheet_folds_live_by_its_closed_form(tmp_path):
    # Issue 24: the page gets the solved path along the sheet's one degree of freedom (not only
    # flat to the pose), and its slider folds every crease as the Miura relation says.
    miura = importlib.util.module_from_spec(spec := importlib.util.spec_from_file_location("m", DESIGNS / "miura.py"))
    spec.loader.exec_module(miura)
    out = _browse(make_page(tmp_path, "--fold", "z001-001=60", "-p", "rows=3", "-p", "cols=3", design="miura.py"))
    assert [d["name"] for d in out["drivers"]] == ["z001-001"] and out["drivers"][0]["value"] == pytest.approx(60.0)
    assert out["drivers"][0]["min"] < -60.0 and out["drivers"][0]["max"] > 120.0
    d = laminate.load_design(DESIGNS / "miura.py", rows=3, cols=3)
    mv = d.notes["mv"]
    for end in ("lo", "hi"):
        shown = out["hinge_angles"][f"z001-001:{end}"]
        rho = math.radians(shown["z001-001"]) * mv["z001-001"]
        for name, deg in shown.items():
            want = miura.straight_fold(rho, math.radians(60.0)) if name.startswith("s") else rho
            assert math.radians(deg) == pytest.approx(mv[name] * want, abs=math.radians(0.3)), (end, name)


# --------------------------------------------------------------------------- hostile names (issue 20)


def hostile_design() -> dict:
    """Materials named like markup and like the old template's placeholders, one of them
    without figures (its hinge stiffness is not a number)."""
    def layer(name, material, role, t):
        return {"name": name, "material": material, "role": role, "thickness": t}

    return {"name": "hostile", "layup": {"layers": [
        layer("rigid", "fr4", "rigid", 0.5), layer("glue", "<!--<script>", "adhesive", 0.05),
        layer("flex", "__GLB__", "flexible", 0.1), layer("glue2", "</script><b>", "adhesive", 0.05),
        layer("rigid2", "fr4", "rigid", 0.5)]},
        "bodies": [{"name": "a", "outline": [[0, 0], [20, 0], [20, 20], [0, 20]]},
                   {"name": "b", "outline": [[20, 0], [40, 0], [40, 20], [20, 20]]}],
        "hinges": [{"bodies": ["a", "b"], "gap_mm": 2.0}]}


@pytest.fixture(scope="module")
def hostile_page(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("hostile")
    (folder / "hostile.toml").write_text(_toml(hostile_design()), encoding="utf-8")
    from laminate.cli import app

    r = runner.invoke(app, ["view", str(folder / "hostile.toml"), "--fold", "a-b=60", "--out", str(folder / "view")])
    assert r.exit_code == 0, r.output
    return folder / "view" / "index.html"


def _toml(m: dict) -> str:
    out = [f'name = "{m["name"]}"']
    for lay in m["layup"]["layers"]:
        out += ["[[layers]]", *(f"{k} = {json.dumps(v)}" for k, v in lay.items())]
    for body in m["bodies"]:
        out += ["[[bodies]]", f'name = "{body["name"]}"', f"outline = {json.dumps(body['outline'])}"]
    for h in m["hinges"]:
        out += ["[[hinges]]", f"bodies = {json.dumps(h['bodies'])}", f"gap_mm = {h['gap_mm']}"]
    return "\n".join(out) + "\n"


@pytest.fixture(scope="module")
def hostile_browse(hostile_page) -> dict:
    return _browse(hostile_page)


def test_a_material_without_figures_gives_json_without_nan(hostile_page, hostile_browse):
    text = hostile_page.read_text(encoding="utf-8")
    raw = text.split('<script type="application/json" id="data">')[1].split("</script>")[0]
    data = json.loads(raw, parse_constant=lambda c: pytest.fail(f"{c} in the page's JSON"))
    assert data["hinges"][0]["stiffness_nmm_per_rad"] is None  # no modulus: no stiffness, and a dash
    out = hostile_browse
    assert out["ready"] == "yes" and out["hinge_rows"] == 1


def test_material_names_like_markup_stay_text(hostile_page, hostile_browse):
    text = hostile_page.read_text(encoding="utf-8")
    assert "<!--<script>" not in text and "</script><b>" not in text  # escaped, not markup
    assert [lay["material"] for lay in page_data(hostile_page)["layers"]][1:4] == ["<!--<script>", "__GLB__",
                                                                                   "</script><b>"]
    out = hostile_browse  # and the page still loads, every layer's toggle there
    assert out["ready"] == "yes" and out["layer_toggles"] == 5 and out["errors"] == []


def test_names_like_the_old_placeholders_are_not_replaced_by_data(hostile_page):
    data = page_data(hostile_page)
    assert data["layers"][2]["material"] == "__GLB__"  # not the model's base64
    assert base64.b64decode(data["glb"])[:4] == b"glTF"
