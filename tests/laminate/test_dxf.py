"""DXF cut files read back with ezdxf: audit clean, mm units, closed contours, and the
same geometry as the build (compared by area, not by file text); every number and
label text ezdxf wrote reads back as it was given."""

from __future__ import annotations

import dataclasses
import io
import json
import math

import ezdxf
import pytest
from ezdxf import recover
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon, shape

import laminate
from laminate.design.bounds import label_char_problem
from laminate.errors import DesignError
from laminate.geometry import Circle, Ring, union
from laminate.io import dxf, write_build
from laminate.manufacture.values import Label

from .conftest import DESIGNS


def read_back(path):
    doc, auditor = recover.readfile(path)
    assert not auditor.has_errors, auditor.errors
    assert not doc.audit().has_errors
    assert doc.header["$INSUNITS"] == 4
    return doc


def contours(doc, layer):
    """Closed contours on ``layer`` as (polygon, is_circle) pairs."""
    out = []
    for e in doc.modelspace().query(f'*[layer=="{layer}"]'):
        if e.dxftype() == "CIRCLE":
            c = e.dxf.center
            out.append((Point(c.x, c.y).buffer(e.dxf.radius, quad_segs=256), True))
        elif e.dxftype() == "LWPOLYLINE":
            assert e.closed, "open path"
            pts = [(p[0], p[1]) for p in e.get_points("xy")]
            assert len(pts) >= 3
            for a, b in zip(pts, pts[1:] + pts[:1]):
                assert math.dist(a, b) > 1e-9, "zero-length segment"
            assert len(set(pts)) == len(pts), "duplicate vertex"
            out.append((Polygon(pts), False))
        elif e.dxftype() != "TEXT":
            raise AssertionError(f"unexpected entity {e.dxftype()} on {layer}")
    return out


@pytest.fixture(scope="module")
def written(tmp_path_factory, three_link):
    out = tmp_path_factory.mktemp("build") / "three-link"
    b = laminate.build(three_link)
    write_build(b, out)
    return b, out


def test_every_file_reads_back_with_the_build_geometry(written):
    b, out = written
    for lb in b.layers:
        doc = read_back(out / "layers" / lb.file_name)
        cuts = contours(doc, dxf.CUT)
        sheet = max(cuts, key=lambda c: c[0].area)[0]
        assert sheet.symmetric_difference(b.sheet).area < 1e-6
        inner = union(p for p, _ in cuts if p is not sheet)
        # Circles come back as true circles, the build holds polygons within the chord tolerance.
        slack = sum(p.length for p, is_circle in cuts if is_circle) * laminate.TOL.chord + 1e-6
        assert inner.symmetric_difference(lb.removed).area < slack
        assert not any(p.intersects(lb.device.buffer(-laminate.TOL.chord)) for p, _ in cuts if p is not sheet)
        texts = [e for e in doc.modelspace() if e.dxftype() == "TEXT"]
        assert texts and all(t.dxf.layer.startswith("ENGRAVE") for t in texts)
        assert any(lb.layer.name in t.dxf.text for t in texts)


def test_round_holes_are_circles(written):
    b, out = written
    doc = read_back(out / "layers" / b.layers[3].file_name)
    circles = sorted((round(e.dxf.center.x, 6), round(e.dxf.center.y, 6), e.dxf.radius)
                     for e in doc.modelspace().query('CIRCLE[layer=="CUT"]'))
    expected = sorted([(round(r.center[0], 6), round(r.center[1], 6), r.diameter / 2) for r in b.rivets]
                      + [(round(c.center[0], 6), round(c.center[1], 6), c.diameter / 2) for c in b.clearance_holes])
    assert circles == expected


def test_alignment_holes_identical_on_every_file(written):
    b, out = written
    files = [out / "layers" / lb.file_name for lb in b.layers] + [out / "release.dxf"]
    sets = []
    for f in files:
        doc = read_back(f)
        sets.append(sorted((round(e.dxf.center.x, 9), round(e.dxf.center.y, 9), round(e.dxf.radius, 9))
                           for e in doc.modelspace().query('CIRCLE[layer=="ALIGN"]')))
    assert len(sets[0]) == 3 and all(s == sets[0] for s in sets)
    doc = read_back(files[0])
    assert doc.layers.get("CUT").color == 1 and doc.layers.get("ALIGN").color == 5


def test_release_file_frees_the_footprint(written):
    b, out = written
    doc = read_back(out / "release.dxf")
    cuts = [p for p, _ in contours(doc, dxf.CUT)]
    sheet = max(cuts, key=lambda p: p.area)
    release = [p for p in cuts if p is not sheet]
    assert len(release) == 1
    assert release[0].symmetric_difference(b.footprint).area < 1e-6


def test_manifest_records_layers_hinges_and_holes(written, three_link):
    b, out = written
    m = json.loads((out / "manifest.json").read_text())
    assert m["units"] == "mm" and m["release_file"] == "release.dxf" and m["kerf"] == 0.0
    assert [l["index"] for l in m["layers"]] == list(range(len(three_link.layup.layers)))
    for entry, lb in zip(m["layers"], b.layers):
        assert (out / entry["cut_file"]).is_file()
        assert entry["role"] == lb.layer.role and entry["thickness"] == lb.layer.thickness
        assert shape(entry["device"]).symmetric_difference(lb.device).area < 1e-6
    assert len(m["alignment_holes"]) == 3
    assert [h["bodies"] for h in m["hinges"]] == [["base", "arm"], ["arm", "tip"]]
    assert all(h["gap"] == pytest.approx(math.pi * laminate.layup.hinge_lever_arm(three_link.layup)) for h in m["hinges"])
    assert len(m["rivets"]) == 6
    # base's rivets at x = 33 mirror across x = 40 to x = 47 in arm, and so on.
    assert {(c["body"], tuple(c["center"])) for c in m["clearance_holes"]} >= {("arm", (47.0, 8.0)), ("arm", (47.0, 22.0))}
    assert (out / "overview.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_kerf_is_recorded_and_applied(tmp_path, three_link):
    b = laminate.build(three_link, kerf=0.1)
    write_build(b, tmp_path / "k")
    m = json.loads((tmp_path / "k/manifest.json").read_text())
    assert m["kerf"] == 0.1
    doc = read_back(tmp_path / "k/layers/00-rigid-bottom.dxf")
    radii = sorted({round(e.dxf.radius, 9) for e in doc.modelspace().query('CIRCLE[layer=="CUT"]')})
    assert radii == [round(1.0 - 0.05, 9), round(2.0 - 0.05, 9)]


def test_inch_units_scale_every_length(tmp_path):
    text = (tmp_path / "in.toml")
    text.write_text('name = "inch"\nunits = "in"\nlayup = "paper"\n[sheet]\nmargin = 0.5\nalignment_hole_diameter = 0.125\n'
                    '[[bodies]]\nname = "a"\noutline = [[0, 0], [1, 0], [1, 1], [0, 1]]\n')
    d = laminate.load_design(text)
    assert d.body("a").outline.area == pytest.approx(25.4**2)
    assert d.sheet.margin == pytest.approx(12.7) and d.sheet.alignment_hole_diameter == pytest.approx(3.175)


@pytest.fixture(scope="module")
def several():
    """A chain with a kerf, a bridged Miura sheet, a pop-up and the three-link arm."""
    return [
        laminate.build(laminate.load_design(DESIGNS / "chain.py", n=12), kerf=0.1),
        laminate.build(laminate.load_design(DESIGNS / "miura.py", rows=4, cols=5)),
        laminate.build(laminate.load_design(DESIGNS / "popup-box.py")),
        laminate.build(laminate.load_design(DESIGNS / "three-link.toml")),
    ]


def test_every_file_is_a_clean_ezdxf_document_with_the_conventions(several):
    """ezdxf's auditor finds nothing to fix; units, layers and their colours as the
    README states; the entities are the file's contours and labels, each once, and
    ``$HANDSEED`` is past every handle (a CAD program adding to the file needs that)."""
    for b in several:
        files = dxf.render(b)
        assert list(files) == [*(f"layers/{lb.file_name}" for lb in b.layers), "release.dxf"]
        contents = [(lb.cuts, lb.labels) for lb in b.layers] + [(b.release_cuts, b.release_labels)]
        for (rel, data), (cuts, labels) in zip(files.items(), contents):
            doc, auditor = recover.read(io.BytesIO(data))
            assert not auditor.has_errors and not auditor.has_fixes, (rel, auditor.errors, auditor.fixes)
            assert doc.header["$INSUNITS"] == 4 and doc.header["$MEASUREMENT"] == 1 and doc.units == 4
            assert {n: doc.layers.get(n).color for n in (dxf.CUT, dxf.ALIGN, dxf.ENGRAVE)} == {"CUT": 1, "ALIGN": 5,
                                                                                              "ENGRAVE": 7}
            msp = doc.modelspace()
            layers = [(e.dxftype(), e.dxf.layer) for e in msp]
            assert layers.count(("CIRCLE", dxf.ALIGN)) == len(b.alignment_cuts) == 3
            assert sum(layer == dxf.CUT for _, layer in layers) == 1 + len(cuts)
            assert layers.count(("TEXT", dxf.ENGRAVE)) == len(labels) == len(layers) - 4 - len(cuts)
            assert all(e.closed for e in msp.query("LWPOLYLINE"))
            handles = [int(e.dxf.handle, 16) for e in msp]
            assert len(set(handles)) == len(handles) and int(doc.header["$HANDSEED"], 16) > max(handles)


wild = st.one_of(st.floats(-1e6, 1e6, allow_nan=False), st.sampled_from([0.0, -0.0, 1e-7, -5e-5, 1e16, 2.0 ** 60,
                                                                           123456789.123456789]))
contour = st.one_of(
    st.builds(lambda x, y, d: Circle((x, y), d), wild, wild, st.floats(0.01, 1e6)),
    st.builds(lambda pts: Ring(tuple(pts)), st.lists(st.tuples(wild, wild), min_size=2, max_size=9)),
)
# Any text a label may hold: DXF holds one tag value a line, so no control characters,
# and no trailing caret (an escape's start there, which ezdxf drops; refused, see below).
label = st.builds(Label, st.text(st.characters(blacklist_categories=("Cc", "Cs")), max_size=20)
                  .filter(lambda t: label_char_problem(t) is None),
                  st.tuples(wild, wild), st.floats(0.1, 100))


def _values(item: Ring | Circle | Label) -> tuple:
    if isinstance(item, Circle):
        return ("CIRCLE", float(item.center[0]), float(item.center[1]), float(item.radius))
    if isinstance(item, Ring):
        return ("LWPOLYLINE", tuple((float(x), float(y)) for x, y in item.points))
    return ("TEXT", item.text, float(item.position[0]), float(item.position[1]), float(item.height))


def _read_values(e) -> tuple:
    if e.dxftype() == "CIRCLE":
        return ("CIRCLE", e.dxf.center.x, e.dxf.center.y, e.dxf.radius)
    if e.dxftype() == "LWPOLYLINE":
        return ("LWPOLYLINE", tuple((x, y) for x, y in e.get_points("xy")))
    align, p1, _ = e.get_placement()
    assert align == ezdxf.enums.TextEntityAlignment.BOTTOM_LEFT
    return ("TEXT", e.dxf.text, p1.x, p1.y, e.dxf.height)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cuts=st.lists(contour, max_size=8), labels=st.lists(label, max_size=3))
def test_every_number_and_label_reads_back_as_given(several, cuts, labels):
    """Whatever the contours' floats (tiny, huge, negative zero) and the labels' text
    (any printable character, a caret, non-ASCII), the file ezdxf writes reads back to
    the same values, float for float, in the file's order."""
    b = several[3]
    layer = dataclasses.replace(b.layers[0], cuts=tuple(cuts), labels=tuple(labels))
    data = dxf.render(dataclasses.replace(b, layers=(layer,)))[f"layers/{layer.file_name}"]
    doc = ezdxf.read(io.StringIO(data.decode("utf-8")))
    want = [_values(i) for i in (b.sheet_cut, *b.alignment_cuts, *cuts, *labels)]
    assert [_read_values(e) for e in doc.modelspace()] == want


def test_a_label_that_is_not_plain_ascii_is_written_as_it_is(several):
    """The recorder this replaced sent such labels down a second path; ezdxf writes them
    as UTF-8 text (R2010), caret and all."""
    b = several[3]
    texts = ["Gelenk \u00e4 \u2013 \U0001f600", "a^J^b", "100%s"]
    layer = dataclasses.replace(b.layers[0], labels=tuple(Label(t, (0.0, 0.0), 3.0) for t in texts))
    data = dxf.render(dataclasses.replace(b, layers=(layer, *b.layers[1:])))[f"layers/{layer.file_name}"]
    assert "Gelenk \u00e4".encode() in data
    doc = ezdxf.read(io.StringIO(data.decode("utf-8")))
    assert [t.dxf.text for t in doc.modelspace().query("TEXT")] == texts


@pytest.mark.parametrize("text", ["^", "a^", "x^^"])
def test_a_label_ending_in_a_caret_is_refused_never_written_without_it(several, text):
    """ezdxf drops a trailing caret from TEXT (it would start a caret escape), so the file
    would engrave other text than the label's: one error naming the label instead."""
    b = several[3]
    layer = dataclasses.replace(b.layers[0], labels=(Label(text, (0.0, 0.0), 3.0),))
    with pytest.raises(DesignError, match=r"caret"):
        dxf.render(dataclasses.replace(b, layers=(layer, *b.layers[1:])))


def test_the_documents_are_the_files_render_writes(several):
    """:func:`dxf.documents`, :func:`dxf.layer_document` and :func:`dxf.release_document`
    hold the entities the written files hold."""
    b = several[0]
    files = dxf.render(b)
    docs = dxf.documents(b)
    assert list(docs) == list(files)
    singles = {f"layers/{lb.file_name}": dxf.layer_document(b, i) for i, lb in enumerate(b.layers)}
    singles["release.dxf"] = dxf.release_document(b)
    for rel, data in files.items():
        written = [_read_values(e) for e in ezdxf.read(io.StringIO(data.decode("utf-8"))).modelspace()]
        assert [_read_values(e) for e in docs[rel].modelspace()] == written
        assert [_read_values(e) for e in singles[rel].modelspace()] == written
