"""`laminate view`: one page that opens from disk, drawn by Debian's chromium (SwiftShader WebGL)."""

from __future__ import annotations

import base64
import math
import io
import json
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
    glb = [d for d in page.read_text().split('id="glb">')[1:]][0].split("</script>")[0]
    assert base64.b64decode(glb)[:4] == b"glTF"


@pytest.mark.parametrize("design", ["spm.py", "three-link.toml"])
def test_page_without_a_pose_shows_the_start(tmp_path, design):
    page = make_page(tmp_path, design=design)
    text = page.read_text(encoding="utf-8")
    data = json.loads(text.split('<script type="application/json" id="data">')[1].split("</script>")[0])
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


def test_chromium_draws_the_model_and_the_slider_folds_it(folded_page):
    out = _browse(folded_page)
    assert out["ready"] == "yes" and out["requests"] == []  # nothing fetched from the network
    assert out["hinge_rows"] == 2 and out["layer_toggles"] == 7 and out["slider_text"] == "0 %"
    pose, flat, hidden = (_pixels(out["shots"][k]) for k in ("pose", "flat", "layers_off"))
    area = _model_pixels(pose).size
    assert _model_pixels(pose).sum() > 0.01 * area  # the model is drawn
    assert _model_pixels(flat).sum() > 0.01 * area
    changed = np.any(np.abs(pose - flat) > 24, axis=2).sum()
    assert changed > 0.01 * area  # the slider moved the picture
    assert _model_pixels(hidden).sum() < 0.001 * area  # every layer toggled off: nothing left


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
    assert "8 animation channels" in out["status"]  # rotation and translation of 4 bodies
    assert out["hinge_rows"] == 5  # three hinges and the two servo mounts
    pose, flat = _pixels(out["shots"]["pose"]), _pixels(out["shots"]["flat"])
    area = _model_pixels(pose).size
    assert _model_pixels(pose).sum() > 0.01 * area and _model_pixels(flat).sum() > 0.01 * area
    assert np.any(np.abs(pose - flat) > 24, axis=2).sum() > 0.01 * area
