"""The manifest's fast paths write exactly what the plain ones would.

``json_text`` is checked against ``json.dumps(indent=2)`` with point lists put back
on one line; ``_geojson`` against ``shapely.geometry.mapping`` of the rounded
geometry; a build whose layers share one geometry against one whose layers do not.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import shapely
import shapely.geometry
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import MultiPolygon, Point, Polygon

import laminate
from laminate.io import manifest
from laminate.io.jsontext import _is_points, json_text

from .conftest import DESIGNS, chain_mapping

# ------------------------------------------------------------------ dumps: what every --json prints

any_float = st.one_of(st.floats(), st.floats().map(np.float64), st.floats(width=32).map(np.float32))
json_values = st.recursive(
    st.one_of(any_float, st.integers(-10**20, 10**20), st.text(max_size=4), st.none(), st.booleans()),
    lambda inner: st.lists(inner, max_size=4) | st.tuples(inner, inner) | st.dictionaries(st.text(max_size=4), inner, max_size=4),
    max_leaves=20,
)


def _strict(text: str):
    """``json.loads`` that refuses ``NaN`` and ``Infinity`` (which are not JSON)."""

    def refuse(token: str):
        raise ValueError(f"not JSON: {token}")

    return json.loads(text, parse_constant=refuse)


@settings(max_examples=200, deadline=None)
@given(json_values)
def test_json_output_is_strict_json_with_null_for_every_non_finite_number(value):
    """Issue 20: ``--json`` with a NaN figure printed ``NaN``, which no JSON reader reads.
    Every output is strict JSON; a number that is not finite reads back as null, the rest as they were."""
    from laminate.io.jsontext import dumps

    def want(v):
        if isinstance(v, dict):
            return {k: want(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [want(x) for x in v]
        if isinstance(v, (float, np.floating)):
            return float(v) if math.isfinite(float(v)) else None
        return v

    assert _strict(dumps(value)) == want(value)


# ------------------------------------------------------------------ json_text


def _oracle(value) -> str:
    """The same text the slow way: every point list replaced by a marker, the rest
    indented by ``json.dumps``, the markers replaced by the one-line lists."""
    lines: dict[str, str] = {}

    def swap(v):
        if isinstance(v, dict):
            return {str(k): swap(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            if _is_points(v):
                key = f"@@{len(lines)}@@"
                lines[key] = json.dumps(v, default=float)
                return key
            return [swap(x) for x in v]
        return v

    text = json.dumps(swap(value), indent=2, default=float)
    for key, line in lines.items():
        text = text.replace(json.dumps(key), line)
    return text + "\n"


finite = st.floats(allow_nan=False, allow_infinity=False)
numbers = st.one_of(finite, st.integers(-10**20, 10**20), st.sampled_from([math.inf, -math.inf, -0.0]))
point = st.tuples(finite, finite) | st.tuples(finite, finite, finite) | st.lists(finite, min_size=2, max_size=2)
points = st.lists(point, min_size=1, max_size=6).map(lambda v: tuple(v) if len(v) % 2 else v)
scalars = st.one_of(numbers, st.text(max_size=8), st.none(), st.booleans())
values = st.recursive(
    scalars | points,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=25,
)


@settings(max_examples=300, deadline=None)
@given(values)
def test_json_text_is_indented_json_with_point_lists_on_one_line(value):
    assert json_text(value) == _oracle(value)


@given(st.lists(points, min_size=1, max_size=3))
def test_a_point_list_shared_by_several_keys_is_written_at_each(rings):
    doc = {"a": rings, "b": {"c": rings[0], "d": [rings[-1], rings[0]]}}
    assert json_text(doc) == _oracle(doc)
    back = json.loads(json_text(doc))
    assert back["b"]["c"] == back["a"][0] == json.loads(json.dumps(rings[0]))


def test_json_text_writes_numpy_numbers_as_dumps_does():
    doc = {"f": np.float64(0.1), "i": np.int64(3), "pts": [(np.float64(1.5), 2.0)]}
    assert json_text(doc) == _oracle(doc)


# ------------------------------------------------------------------ GeoJSON of the devices


def _slow_geojson(geom):
    snapped = shapely.transform(geom, lambda c: np.round(c, manifest.DECIMALS) + 0.0)
    return shapely.geometry.mapping(snapped)


coord = st.floats(-1e4, 1e4, allow_nan=False)


@st.composite
def polygons(draw):
    """A polygon with up to three holes, or a few of them as a multipolygon."""
    def one(x0, y0):
        w, h = draw(st.floats(1, 50)), draw(st.floats(1, 50))
        shell = Point(x0, y0).buffer(min(w, h), quad_segs=draw(st.integers(1, 6)))
        holes = [Point(x0 + dx * min(w, h) * 0.4, y0).buffer(min(w, h) * 0.1).exterior.coords
                 for dx in draw(st.lists(st.sampled_from([-1, 0, 1]), max_size=3, unique=True))]
        return Polygon(shell.exterior.coords, holes)

    n = draw(st.integers(1, 4))
    x0, y0 = draw(coord), draw(coord)
    parts = [one(x0 + 200 * i, y0 - 1e-10 * i) for i in range(n)]
    return parts[0] if n == 1 and draw(st.booleans()) else MultiPolygon(parts)


@settings(max_examples=150, deadline=None)
@given(polygons())
def test_device_geojson_is_mapping_of_the_rounded_geometry(geom):
    fast = manifest._geojson(geom)
    assert fast == _slow_geojson(geom)
    assert repr(fast) == repr(_slow_geojson(geom))  # the same tuples and lists, and no -0.0


def test_device_geojson_of_other_geometries_goes_through_mapping():
    for geom in (Polygon(), MultiPolygon(), Polygon([(0, 0, 1), (1, 0, 2), (1, 1, 3)]),
                 shapely.geometry.LineString([(0, -1e-12), (1, 2)])):
        assert repr(manifest._geojson(geom)) == repr(_slow_geojson(geom))


def test_layers_sharing_one_geometry_get_the_manifest_of_separate_ones():
    b = laminate.build(laminate.design_from_mapping(chain_mapping([20, 25, 30], [15, 15, 15])))
    shared = manifest.manifest(b)
    by_id = {}
    for lb in b.layers:
        by_id.setdefault(id(lb.device), []).append(lb.index)
    assert any(len(v) > 1 for v in by_id.values())  # the case this guards
    separate = [{**doc, "device": manifest.rounded(_slow_geojson(lb.device))}
                for doc, lb in zip(shared["layers"], b.layers)]
    assert shared["layers"] == separate
    assert json_text(shared) == _oracle(shared)
    # The outer lists are each layer's own: editing one leaves the others alone.
    first, *rest = [i for v in by_id.values() if len(v) > 1 for i in v][:2]
    shared["layers"][first]["device"]["coordinates"].clear()
    assert all(shared["layers"][i]["device"]["coordinates"] for i in rest)


# ------------------------------------------------------------------ the streaming writer


@settings(max_examples=200, deadline=None)
@given(value=values)
def test_json_chunks_join_to_json_text_and_write_file_writes_them(tmp_path_factory, value):
    from laminate.io.folder import json_chunks, write_file

    chunks = list(json_chunks(value))
    assert all(isinstance(c, str) for c in chunks)
    assert "".join(chunks) == _oracle(value)
    folder = tmp_path_factory.mktemp("stream")
    path = write_file(folder, "x/m.json", json_chunks(value))
    assert path.read_bytes() == _oracle(value).encode()


@settings(max_examples=150, deadline=None)
@given(polygons(), st.integers(0, 4))
def test_encoded_device_writes_the_text_of_its_geojson(geom, depth):
    """A :class:`manifest.GeoJSON` writes what the dict of :func:`_geojson` would, at any depth
    and in both writers (the streamed one and ``json_text``)."""
    from laminate.io.folder import json_chunks

    def nest(device):
        doc = {"device": device, "area": 1.5}
        for _ in range(depth):
            doc = {"layers": [doc, {"k": 1}]}
        return doc

    want = _oracle(nest(_slow_geojson(geom)))
    assert json_text(nest(manifest.GeoJSON(geom))) == want
    assert "".join(json_chunks(nest(manifest.GeoJSON(geom)))) == want


def test_encoded_device_of_other_geometries_writes_their_mapping():
    for geom in (Polygon(), MultiPolygon(), Polygon([(0, 0, 1), (1, 0, 2), (1, 1, 3)]),
                 shapely.geometry.LineString([(0, -1e-12), (1, 2)]), Polygon([(0, 0), (1, 0), (1, 1e-5)]),
                 MultiPolygon([Polygon([(0, 0), (1, 0), (1, 1)])]).union(Polygon()),
                 shapely.from_wkt("MULTIPOLYGON (((0 0, 1 0, 1 1, 0 0)), EMPTY)")):
        # The text of the dict the plain manifest has (``_geojson``: ``mapping`` but for
        # a multipolygon's empty part, which it writes as ``[]``).
        doc = {"layers": [{"device": manifest.GeoJSON(geom)}]}
        assert json_text(doc) == _oracle({"layers": [{"device": manifest._geojson(geom)}]})


@pytest.mark.parametrize("which", ["plain chain", "riveted chain", "miura"])
def test_written_build_manifest_is_the_text_of_the_plain_manifest(tmp_path, which):
    """What ``write_build`` streams (devices written from their arrays, ring texts shared
    between layers: the riveted chain's layers share their holes) is the plain manifest."""
    from laminate.io import write_build
    from laminate.io.folder import MANIFEST

    if which == "plain chain":
        b = laminate.build(laminate.design_from_mapping(chain_mapping([20, 25, 30], [15, 15, 15])))
    else:
        path, kw = ("chain.py", {"n": 9}) if which == "riveted chain" else ("miura.py", {"rows": 3, "cols": 4})
        b = laminate.build(laminate.load_design(DESIGNS / path, **kw), kerf=0.05)
    out = write_build(b, tmp_path / "out")
    doc = manifest.manifest(b)
    want = _oracle({**doc, "files": sorted(json.loads((out / MANIFEST).read_text())["files"])})
    assert (out / MANIFEST).read_text() == want
    assert json.loads(want)["layers"][0]["device"] == json.loads(json.dumps(doc["layers"][0]["device"]))
