"""overview.png: drawn with Pillow at one scale, bridges and reliefs shown, no matplotlib import."""

from __future__ import annotations

import io
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

import laminate
from laminate.io.picture import overview_png, png_bytes

from .conftest import DESIGNS


def _image(b: laminate.Build) -> np.ndarray:
    img = Image.open(io.BytesIO(overview_png(b)))
    assert img.format == "PNG"
    return np.asarray(img.convert("RGB")).astype(int)


def test_overview_shows_bridges_in_green_only_when_there_are_bridges():
    green = np.array([0x00, 0xA0, 0x40])
    with_bridges = _image(laminate.build(laminate.load_design(DESIGNS / "miura.py", rows=4, cols=4)))
    without = _image(laminate.build(laminate.load_design(DESIGNS / "three-link.toml")))
    near = lambda a: (np.abs(a - green).sum(axis=2) < 60).sum()  # noqa: E731
    assert near(with_bridges) > 20
    assert near(without) == 0


def test_overview_panels_keep_one_scale_and_a_readable_shape():
    # A 2 m chain: the panels stack in rows instead of one unreadable strip.
    img = _image(laminate.build(laminate.load_design(DESIGNS / "chain.py", n=100)))
    h, w, _ = img.shape
    assert w >= 700 and 0.3 < h / w < 3.0


def _modules_after_an_overview() -> set[str]:
    """The modules a fresh interpreter holds after drawing a small chain's overview."""
    code = ("import sys, laminate; from laminate.io.picture import overview_png; "
            f"overview_png(laminate.build(laminate.load_design({str(DESIGNS / 'chain.py')!r}, n=3))); "
            "print(' '.join(sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(r.stdout.split())


def test_building_the_overview_does_not_import_matplotlib():
    assert "matplotlib" not in _modules_after_an_overview()


@settings(max_examples=40, deadline=None)
@given(width=st.integers(1, 20_000), height=st.integers(1, 12), dpi=st.integers(1, 600), level=st.integers(0, 9),
       seed=st.integers(0, 2**32 - 1), flat=st.floats(0.0, 1.0))
def test_png_bytes_are_the_file_pillow_writes(width, height, dpi, level, seed, flat):
    # Random pixels with a flat part (as a drawing has), wide enough for several IDAT blocks.
    rng = np.random.default_rng(seed)
    pixels = rng.integers(0, 256, size=(height, width, 3), dtype=np.uint8)
    pixels[:, : int(flat * width)] = 255
    img = Image.fromarray(pixels, "RGB")
    buf = io.BytesIO()
    img.save(buf, format="PNG", dpi=(dpi, dpi), compress_level=level)
    assert png_bytes(img, dpi, level) == buf.getvalue()


def test_png_bytes_refuses_other_modes():
    with pytest.raises(ValueError, match="RGB"):
        png_bytes(Image.new("L", (3, 3)), 110)


def test_building_the_overview_loads_no_other_image_format():
    # Image.save would load the BMP, GIF, JPEG and PPM writers too (Image.preinit).
    mods = _modules_after_an_overview()
    assert "PIL.Image" in mods
    assert not [m for m in mods if m.startswith("PIL.") and m.endswith("ImagePlugin")]
