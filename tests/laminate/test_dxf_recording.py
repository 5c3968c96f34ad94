"""Cut files written from ezdxf's recorded frame and templates (``laminate.io.dxf_recording``)
are the files ezdxf writes: text for text but for the times and GUIDs of the moment, read
back clean by ezdxf's auditor, with the recording the packaged one for the installed ezdxf
and a fall-back to ezdxf whenever the recording cannot speak for it."""

from __future__ import annotations

import dataclasses
import io
import json
import re
import subprocess
import sys
import uuid
from datetime import datetime, timedelta, timezone

import ezdxf
import pytest
from ezdxf import recover
from ezdxf.tools.juliandate import juliandate as ezdxf_juliandate
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import laminate
from laminate.geometry import Circle, Ring
from laminate.io import dxf, dxf_recording
from laminate.manufacture.values import Label

from .conftest import DESIGNS

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
wild = st.one_of(st.floats(-1e6, 1e6, allow_nan=False), st.sampled_from([0.0, -0.0, 1e-7, -5e-5, 1e16, 2.0 ** 60]))


@pytest.fixture(scope="module")
def recording():
    """A recording made now, in this process (so its CLASSES order is this process's)."""
    return dxf_recording.record()


@pytest.fixture(scope="module")
def builds():
    return [
        laminate.build(laminate.load_design(DESIGNS / "chain.py", n=12), kerf=0.1),
        laminate.build(laminate.load_design(DESIGNS / "miura.py", rows=4, cols=5)),
        laminate.build(laminate.load_design(DESIGNS / "popup-box.py")),
        laminate.build(laminate.load_design(DESIGNS / "three-link.toml")),
    ]


def _moment_free(data: bytes) -> str:
    """A DXF file's text with the values of the moment (times, GUIDs, ezdxf's markers) blanked."""
    text = data.decode("utf-8")
    text = re.sub(r"(\$TD(?:CREATE|UPDATE)\n 40\n)[^\n]+", r"\1T", text)
    text = re.sub(r"(\$(?:FINGERPRINT|VERSION)GUID\n  2\n)[^\n]+", r"\1G", text)
    return re.sub(re.escape(ezdxf.__version__) + r" @ [^\n]+", "M", text)


def test_the_packaged_recording_is_what_ezdxf_records(tmp_path):
    """The shipped file is remade, byte for byte, by ``python -m laminate.io.dxf_recording``
    when the installed ezdxf is the one it was made with; with any other ezdxf it is
    not used (and recording still works, so remaking it is one command)."""
    packaged = json.loads(dxf_recording.RECORDING.read_text())
    out = tmp_path / "rec.json"
    subprocess.run([sys.executable, "-m", "laminate.io.dxf_recording", str(out)], check=True, capture_output=True)
    if packaged["ezdxf_version"] == ezdxf.__version__:
        assert out.read_text() == dxf_recording.RECORDING.read_text()
        assert dxf_recording.current() is not None
    else:
        assert dxf_recording.current() is None


def test_files_from_the_recording_are_ezdxf_files(builds, recording):
    for b in builds:
        ours = dxf._render_recorded(b, recording)
        theirs = dxf._render_ezdxf(b, templates=False)
        assert ours is not None and list(ours) == list(theirs)
        for rel in ours:
            assert _moment_free(ours[rel]) == _moment_free(theirs[rel]), rel
    doc, auditor = recover.read(io.BytesIO(ours["release.dxf"]))
    assert not auditor.has_errors and not auditor.has_fixes
    assert doc.header["$HANDSEED"] == "%X" % (max(int(e.dxf.handle, 16) for e in doc.modelspace()) + 1 + recording.late_handles)


def test_the_values_of_the_moment_are_ezdxfs(recording):
    head, tail = dxf_recording.frame_around(recording, 0x1234, now=datetime(2026, 12, 22, 5, 41, 7, 250000))
    text = head + tail
    header = dict(re.findall(r"  9\n(\$\w+)\n *\d+\n([^\n]*)\n", text))  # as written (ezdxf.read resets times)
    jd = ezdxf_juliandate(datetime(2026, 12, 22, 5, 41, 7))
    assert float(header["$TDCREATE"]) == float(header["$TDUPDATE"]) == jd
    assert header["$HANDSEED"] == "%X" % (0x1234 + recording.late_handles)
    for var in ("$FINGERPRINTGUID", "$VERSIONGUID"):
        assert re.fullmatch(r"\{[0-9A-F]{8}-[0-9A-F]{4}-4[0-9A-F]{3}-[89AB][0-9A-F]{3}-[0-9A-F]{12}\}", header[var])
    assert header["$FINGERPRINTGUID"] != header["$VERSIONGUID"]
    doc = ezdxf.read(io.StringIO(text))
    assert doc.ezdxf_metadata()["CREATED_BY_EZDXF"].startswith(f"{recording.ezdxf_version} @ 2026-12-22T")
    assert doc.header["$HANDSEED"] == "%X" % (0x1234 + recording.late_handles)


@SETTINGS
@given(st.datetimes(min_value=datetime(1900, 1, 1), max_value=datetime(2200, 1, 1)))
def test_julian_date_is_ezdxfs_float_for_float(when):
    assert dxf_recording.juliandate(when) == ezdxf_juliandate(when)


@SETTINGS
@given(st.binary(min_size=16, max_size=16))
def test_guid_is_a_version_4_uuid_as_ezdxf_writes_it(raw):
    g = dxf_recording.guid(raw)
    u = uuid.UUID(g[1:-1])
    assert u.version == 4 and u.variant == uuid.RFC_4122
    assert g == "{" + str(u).upper() + "}"
    assert uuid.UUID(bytes=raw).hex[:12] == u.hex[:12]  # the random bits are the bytes given


item = st.one_of(
    st.builds(lambda x, y, d: Circle((x, y), d), wild, wild, st.floats(0.01, 1e6)),
    st.builds(lambda pts: Ring(tuple(pts)), st.lists(st.tuples(wild, wild), min_size=2, max_size=9)),
    st.builds(lambda t, x, y, h: Label(t, (x, y), h), st.text(st.characters(min_codepoint=32, max_codepoint=126)) | st.text(),
              wild, wild, st.floats(0.1, 100)),
)


@SETTINGS
@given(st.lists(st.tuples(item, st.sampled_from([dxf.CUT, dxf.ALIGN, dxf.ENGRAVE])), min_size=1, max_size=10))
def test_recorded_templates_fill_in_what_ezdxf_exports(recording, items):
    doc = dxf._new_document()
    owner = doc.modelspace().layout_key
    names = {Circle: "CIRCLE", Ring: "LWPOLYLINE", Label: "TEXT"}
    for it, layer in items:
        if isinstance(it, Label) and not dxf.PLAIN_TEXT.fullmatch(it.text):
            continue  # written by ezdxf (test_a_label_that_is_not_plain_text_is_written_by_ezdxf)
        layer = dxf.ENGRAVE if isinstance(it, Label) else (dxf.ALIGN if layer == dxf.ENGRAVE else layer)
        text, handle = dxf._export(doc, owner, it, layer)
        template = recording.templates[f"{names[type(it)]}/{layer}"]
        assert dxf._fill(template, handle, it) == text


def test_a_label_that_is_not_plain_text_is_written_by_ezdxf(builds, recording):
    b = builds[3]
    layer = b.layers[0]
    odd = dataclasses.replace(layer, labels=(Label("Gelenk \u00e4 \u2013 \U0001f600", (0.0, 0.0), 3.0),))
    b2 = dataclasses.replace(b, layers=(odd, *b.layers[1:]))
    assert dxf._render_recorded(b2, recording) is None
    files = dxf.render(b2)
    doc = ezdxf.read(io.StringIO(files[f"layers/{layer.file_name}"].decode("utf-8")))
    assert [t.dxf.text for t in doc.modelspace().query("TEXT")] == ["Gelenk \u00e4 \u2013 \U0001f600"]


@pytest.mark.parametrize("damage", ["stale", "not json", "no slots", "missing"])
def test_a_recording_that_cannot_speak_for_the_installed_ezdxf_is_not_used(damage, tmp_path, monkeypatch, builds):
    path = tmp_path / "rec.json"
    good = dxf_recording.RECORDING.read_text()
    data = json.loads(good)
    if damage == "stale":
        data["ezdxf_version"] = "0.0.1"
        path.write_text(json.dumps(data))
    elif damage == "not json":
        path.write_text(good[: len(good) // 2])
    elif damage == "no slots":
        data["frame"] = [p for i, p in enumerate(data["frame"]) if data["frame"][i - 1:i] != ["handseed"]
                         and p != "handseed"]
        path.write_text(json.dumps(data))
    monkeypatch.setattr(dxf_recording, "RECORDING", path)
    dxf_recording.current.cache_clear()
    try:
        assert dxf_recording.current() is None
        files = dxf.render(builds[3])  # written by ezdxf
        doc, auditor = recover.read(io.BytesIO(files["release.dxf"]))
        assert not auditor.has_errors and len(doc.modelspace()) > 0
    finally:
        dxf_recording.current.cache_clear()


def test_the_installed_version_is_read_without_importing_ezdxf():
    code = ("import sys; from laminate.io import dxf_recording as r; v = r.installed_ezdxf_version(); "
            "print(v, 'ezdxf' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == [ezdxf.__version__, "False"]


def test_the_recording_is_of_the_locked_ezdxf():
    """Bumping ezdxf in the lock without ``python -m laminate.io.dxf_recording`` would
    quietly send every build back through ezdxf (a quarter of a second a process)."""
    from pathlib import Path

    lock = (Path(__file__).resolve().parents[2] / "requirements.lock").read_text()
    locked = re.search(r"^ezdxf==(\S+)", lock, re.MULTILINE).group(1)
    recorded = json.loads(dxf_recording.RECORDING.read_text())["ezdxf_version"]
    assert recorded == locked, (f"the DXF recording is of ezdxf {recorded}, the lock has {locked}: "
                                "after `make`, run `.venv/bin/python -m laminate.io.dxf_recording`")
