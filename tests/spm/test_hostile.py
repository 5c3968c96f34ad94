"""The hostile-input campaign against ``spm``, held in the suite (issue 9).

One table, :data:`CASES`: each row is a bad input given to a real ``spm`` command
(through typer's CliRunner, which runs the app's own ``main``, or as a subprocess
where the process boundary matters), and each must give exactly one line on
stderr starting ``error:``, exit status 2, no traceback, nothing on stdout and
nothing written: the folder the case runs in is the same before and after.
Numeric inputs are also generated with hypothesis (few examples: the suite stays fast).
"""

from __future__ import annotations

import io
import json
import math
import os
import signal
import subprocess
import sys
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from spm_mechanism import dataset
from spm_mechanism.cli import app
from spm_mechanism.control import trajectory
from spm_mechanism.identification import identify, models
from spm_mechanism.kinematics import five_bar

from .conftest import write_good_inputs

SPM = [sys.executable, "-c", "from spm_mechanism.cli import main; main()"]
NO_PORT = "/dev/spm-no-such-port"  # device cases must fail on their inputs before the rig is opened


# --------------------------------------------------------------------------- inputs


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    """A folder of good inputs: a data set, an MLP and a calibrated model, a trajectory."""
    d = tmp_path_factory.mktemp("inputs")
    data = write_good_inputs(d)
    models.save_model(identify.fit_mlp(data, identify.MLPConfig(hidden=8, max_iter=20)), d / "mlp.npz")
    (d / "traj.csv").write_text("t,roll,pitch,yaw\n0,0,0,0\n1,10,0,0\n2,0,0,0\n")
    return d


def _tree(root: Path) -> dict[str, tuple[int, float]]:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime) for p in root.rglob("*")}


# --------------------------------------------------------------------------- files a case writes


def _edit_csv(col: str, value: str, line: int = 1) -> Callable[[Path, Path], Path]:
    """A copy of the good data set with one cell replaced."""

    def make(src: Path, dst: Path) -> Path:
        rows = [r.split(",") for r in (src / "data.csv").read_text().splitlines()]
        rows[line][rows[0].index(col)] = value
        out = dst / f"bad-{col}.csv"
        out.write_text("\n".join(",".join(r) for r in rows) + "\n")
        return out

    return make


def _text(name: str, text: str) -> Callable[[Path, Path], Path]:
    def make(src: Path, dst: Path) -> Path:
        (dst / name).write_text(text)
        return dst / name

    return make


def _rezip(model: str, edit_meta=None, members: dict[str, bytes] | None = None,
           name: str = "tampered.npz") -> Callable[[Path, Path], Path]:  # fmt: skip
    """A copy of a good model with its ``meta.json`` edited and/or members replaced."""

    def make(src: Path, dst: Path) -> Path:
        zin = zipfile.ZipFile(src / model)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zout:
            for info in zin.infolist():
                data = zin.read(info.filename)
                if info.filename == "meta.json" and edit_meta is not None:
                    meta = json.loads(data)
                    meta = edit_meta(meta) or meta
                    data = json.dumps(meta).encode()
                if members and info.filename in members:
                    data = members[info.filename]
                zout.writestr(info, data)
        (dst / name).write_bytes(buf.getvalue())
        return dst / name

    return make


def _npy_header(shape: tuple[int, ...], payload: bytes = b"\0" * 80, descr: str = "<f8") -> bytes:
    fh = io.BytesIO()
    np.lib.format.write_array_header_1_0(fh, {"descr": descr, "fortran_order": False, "shape": shape})
    return fh.getvalue() + payload


def _set(key: str, value):
    def edit(meta: dict) -> None:
        meta[key] = value

    return edit


def _spec(array: str, **kw):
    def edit(meta: dict) -> None:
        meta["arrays"][array].update(kw)

    return edit


def _drop(key: str):
    def edit(meta: dict) -> None:
        del meta[key]

    return edit


def _nest(depth: int) -> Callable[[Path, Path], Path]:
    def make(src: Path, dst: Path) -> Path:
        zin = zipfile.ZipFile(src / "mlp.npz")
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zout:
            for info in zin.infolist():
                data = zin.read(info.filename)
                if info.filename == "meta.json":
                    meta = data.decode()
                    data = (meta[:-1] + ', "info2": ' + "[" * depth + "]" * depth + "}").encode()
                zout.writestr(info, data)
        (dst / "nested.npz").write_bytes(buf.getvalue())
        return dst / "nested.npz"

    return make


# --------------------------------------------------------------------------- the table


@dataclass(frozen=True)
class Case:
    """``argv`` of ``spm`` with ``{in}`` (the good inputs), ``{out}`` (a fresh folder), ``{f}`` (the made file)."""

    id: str
    argv: str
    make: Callable[[Path, Path], Path] | None = None
    want: str = ""  # a fragment the one error line must hold (names the offender)
    process: bool = False  # run as a real process (signals, the console entry point)


CASES: list[Case] = [
    # usage: one line, not click's boxed or three-line usage text
    Case("unknown-option", "identify {in}/data.csv --out {out}/m.npz --bogus", want="--bogus"),
    Case("unknown-command", "frobnicate", want="frobnicate"),
    Case("wrong-type-int", "identify {in}/data.csv --out {out}/m.npz --hidden lots", want="'lots'"),
    Case("wrong-type-float", "fk abc 0", want="'abc'"),
    Case("missing-argument", "ik 0 0", want="'NZ'"),
    Case("extra-argument", "fk 1 2 3", want="extra argument"),
    Case("usage-as-a-process", "fk 1 2 3", want="extra argument", process=True),
    Case("option-without-value", "identify {in}/data.csv --out {out}/m.npz --hidden", want="'--hidden' requires"),
    Case("subgroup-unknown-option", f"servo scan --port {NO_PORT} --bogus", want="--bogus"),
    Case("subgroup-unknown-command", "servo frobnicate", want="frobnicate"),
    Case("usage-wrong-type-as-a-process", "fk abc 0", want="'abc'", process=True),
    # numbers out of range or not numbers
    Case("fk-huge", "fk 1e308 0", want="theta1 = 1e+308"),
    Case("fk-nan", "fk nan 0", want="theta1 = nan"),
    Case("fk-inf", "fk 0 -inf", want="theta2 = -inf"),
    Case("ik-huge", "ik 1e308 1e308 1e308", want="1e+308"),
    Case("ik-tiny", "ik 1e-300 0 1e-300", want="1e-300"),
    Case("ik-nan", "ik nan 0 1", want="nx = nan"),
    Case("ik-inf", "ik 0 inf 1", want="ny = inf"),
    Case("ik-zero", "ik 0 0 0", want="zero"),
    Case("ik-lower-hemisphere", "ik 0 0 -1", want="Nz <= 0"),
    Case("fk-strict-limits", "fk 200 0 --strict", want="outside the servo limits"),
    Case("ik-strict-singular", "ik 0.999 0 0.01 --strict", want="near a parallel singularity"),
    Case("workspace-step-tiny", "workspace --out {out}/w.png --step 1e-300", want="--step"),
    Case("workspace-step-small", "workspace --out {out}/w.png --step 0.001", want="178001 x 178001"),
    Case("workspace-not-png", "workspace --out {out}/w.jpg", want=".png"),
    Case("workspace-out-folder", "workspace --out {f}", lambda s, d: (d / "dir.png").mkdir() or d / "dir.png",
         want="is a folder"),  # fmt: skip
    Case("collect-duration-huge", "collect --sim --out {out}/d.csv --duration 1e308", want="--duration"),
    Case("collect-paths-huge", "collect --sim --out {out}/d.csv --paths 100000000000", want="--paths"),
    Case("collect-velocity-nan", "collect --sim --out {out}/d.csv --max-velocity nan", want="'nan'"),
    Case("collect-seed-negative", "collect --sim --out {out}/d.csv --seed -1", want="--seed"),
    Case("identify-hidden-huge", "identify {in}/data.csv --out {out}/m.npz --hidden 100000000000", want="--hidden"),
    Case("identify-seed-huge", "identify {in}/data.csv --out {out}/m.npz --seed 99999999999999999999", want="--seed"),
    Case("identify-tol-nan", "identify {in}/data.csv --out {out}/m.npz --tol nan", want="'nan'"),
    Case("identify-bad-method", "identify {in}/data.csv --out {out}/m.npz --method svm", want="svm"),
    Case("track-duration-huge", f"track euler-sweep --model {{in}}/cal.npz --port {NO_PORT} --mocap 127.0.0.1:1 "
                                "--duration 1e308", want="--duration"),  # fmt: skip
    Case("track-amplitude-huge", f"track euler-sweep --model {{in}}/cal.npz --port {NO_PORT} --mocap 127.0.0.1:1 "
                                 "--amplitude 1e308", want="--amplitude"),  # fmt: skip
    Case("track-rate-huge", f"track euler-sweep --model {{in}}/cal.npz --port {NO_PORT} --mocap 127.0.0.1:1 "
                            "--rate 1e308", want="--rate"),  # fmt: skip
    Case("reproduce-duration-huge", "reproduce --out {out}/rep --duration 1e308", want="--duration"),
    Case("reproduce-paths-huge", "reproduce --out {out}/rep --paths 1000000000", want="--paths"),
    Case("sim-up-rate-nan", "sim up --duration 0.1 --mocap-rate nan", want="'nan'"),
    Case("sim-up-drop", "sim up --duration 0.1 --drop 2", want="--drop"),
    Case("sim-up-seed-negative", "sim up --duration 0.1 --seed -1", want="--seed"),
    Case("servo-latency-huge", f"servo scan --port {NO_PORT} --latency-ms 1e308", want="--latency-ms"),
    Case("preview-angle-huge", "preview 1e308 0 --out {out}/pv", want="THETA1"),
    Case("preview-angle-text", "preview abc 0 --out {out}/pv", want="'abc'"),
    Case("preview-sweep-huge", "preview 0 0 --out {out}/pv --sweep 100000", want="--sweep 100000"),
    Case("preview-limit-huge", "preview 0 0 --out {out}/pv --sweep 2 --limit 1e308", want="--limit"),
    Case("preview-bad-param", "preview 0 0 --out {out}/pv -p garbage", want="garbage"),
    Case("preview-out-is-file", "preview 0 0 --out {f}", _text("afile", "x"), want="afile"),
    # data set CSVs
    Case("csv-cell-1e300-q", "predict {in}/mlp.npz {f} --out {out}/p.csv", _edit_csv("q0w", "1e300"), want="q0w"),
    Case("csv-cell-1e300-t", "predict {in}/mlp.npz {f} --out {out}/p.csv", _edit_csv("t", "1e300"), want="column t"),
    Case("csv-cell-1e300-path", "identify {f} --out {out}/m.npz", _edit_csv("path", "1e300"), want="column path"),
    Case("csv-cell-1e300-theta", "identify {f} --out {out}/m.npz", _edit_csv("theta1", "1e300"), want="theta1"),
    Case("calibrated-outside-the-branch", "identify {f} --out {out}/m.npz --method calibrated",
         _edit_csv("theta1", "300"), want="working branch"),  # fmt: skip
    Case("csv-path-not-integer", "identify {f} --out {out}/m.npz", _edit_csv("path", "0.5"), want="not an integer"),
    Case("csv-cell-nan", "predict {in}/mlp.npz {f} --out {out}/p.csv", _edit_csv("q1x", "nan"), want="not finite"),
    Case("csv-cell-text", "predict {in}/mlp.npz {f} --out {out}/p.csv", _edit_csv("q1x", "x" * 5000), want="5000 characters"),
    Case("csv-cell-over-field-limit", "predict {in}/mlp.npz {f} --out {out}/p.csv", _edit_csv("q0x", "1" * 200_000),
         want="field limit"),  # fmt: skip
    Case("csv-nul", "predict {in}/mlp.npz {f} --out {out}/p.csv", _edit_csv("t", "\0"), want="line 2"),
    Case("csv-zero-quaternion", "predict {in}/mlp.npz {f} --out {out}/p.csv",
         _text("z.csv", "path,t,q0w,q0x,q0y,q0z,q1w,q1x,q1y,q1z\n0,0,0,0,0,0,1,0,0,0\n"), want="norm"),  # fmt: skip
    Case("csv-binary", "identify {f} --out {out}/m.npz", lambda s, d: (d / "b.csv").write_bytes(b"\xff\xfe\0") and d / "b.csv",
         want="not UTF-8"),  # fmt: skip
    Case("csv-empty", "identify {f} --out {out}/m.npz", _text("e.csv", ""), want="empty"),
    Case("csv-header-only", "identify {f} --out {out}/m.npz", _text("h.csv", ",".join(dataset.COLUMNS) + "\n"), want="no data rows"),
    Case("csv-is-a-folder", "identify {in} --out {out}/m.npz", want="is a folder"),
    Case("csv-missing", "identify {out}/none.csv --out {out}/m.npz", want="none.csv"),
    Case("csv-sidecar-nested", "identify {f} --out {out}/m.npz",
         lambda s, d: ((d / "n.csv").write_text((s / "data.csv").read_text()),
                       (d / "n.csv.json").write_text("[" * 100_000 + "]" * 100_000))[0] and d / "n.csv",
         want="not valid JSON"),  # fmt: skip
    Case("csv-is-a-model", "identify {in}/mlp.npz --out {out}/m.npz", want="zip archive"),
    Case("predict-swapped", "predict {in}/data.csv {in}/mlp.npz --out {out}/p.csv", want="the model comes first"),
    Case("predict-csv-as-model", "predict {in}/data.csv {in}/data.csv --out {out}/p.csv", want="a data set CSV"),
    Case("predict-model-as-data", "predict {in}/mlp.npz {in}/mlp.npz --out {out}/p.csv", want="zip archive"),
    Case("predict-out-folder", "predict {in}/mlp.npz {in}/data.csv --out {out}", want="is a folder"),
    Case("predict-out-under-file", "predict {in}/mlp.npz {in}/data.csv --out {f}/p.csv", _text("afile", "x"), want="not a folder"),
    Case("predict-out-unwritable", "predict {in}/mlp.npz {in}/data.csv --out /proc/spm-p.csv", want="/proc/spm-p.csv"),
    Case("identify-out-is-the-data", "identify {f} --out {f} --method calibrated",
         lambda s, d: (d / "d.csv").write_text((s / "data.csv").read_text()) and d / "d.csv", want="would destroy"),
    Case("identify-plot-is-the-model", "identify {in}/data.csv --out {out}/m.npz --plot {out}/m.npz --method calibrated",
         want="would destroy"),
    Case("predict-out-is-the-model", "predict {f} {in}/data.csv --out {f}",
         lambda s, d: (d / "m.npz").write_bytes((s / "mlp.npz").read_bytes()) and d / "m.npz", want="would destroy"),
    Case("predict-out-is-the-data", "predict {in}/mlp.npz {f} --out {f}",
         lambda s, d: (d / "d.csv").write_text((s / "data.csv").read_text()) and d / "d.csv", want="would destroy"),  # fmt: skip
    Case("identify-out-folder", "identify {in}/data.csv --out {out} --method calibrated", want="is a folder"),
    Case("identify-plot-folder", "identify {in}/data.csv --out {out}/m.npz --plot {out} --method calibrated", want="--plot"),
    Case("track-out-is-file", "track euler-sweep --model {in}/cal.npz --sim --out {f}", _text("afile", "x"), want="afile"),
    Case("reproduce-out-is-file", "reproduce --quick --out {f}", _text("afile", "x"), want="afile"),
    # model files
    Case("model-missing", "predict {out}/none.npz {in}/data.csv --out {out}/p.csv", want="none.npz"),
    Case("model-folder", "predict {in} {in}/data.csv --out {out}/p.csv", want="is a folder"),
    Case("model-garbage", "predict {f} {in}/data.csv --out {out}/p.csv",
         lambda s, d: (d / "g.npz").write_bytes(b"\x00garbage") and d / "g.npz", want="corrupt"),  # fmt: skip
    Case("model-truncated", "predict {f} {in}/data.csv --out {out}/p.csv",
         lambda s, d: (d / "t.npz").write_bytes((s / "mlp.npz").read_bytes()[:1500]) and d / "t.npz", want="corrupt"),  # fmt: skip
    Case("model-meta-not-object", "predict {f} {in}/data.csv --out {out}/p.csv", _rezip("mlp.npz", lambda m: [1, 2]),
         want="format"),  # fmt: skip
    Case("model-meta-version-string", "predict {f} {in}/data.csv --out {out}/p.csv", _rezip("mlp.npz", _set("version", "1")),
         want="version '1'"),  # fmt: skip
    Case("model-meta-version-bool", "predict {f} {in}/data.csv --out {out}/p.csv", _rezip("mlp.npz", _set("version", True)),
         want="version True"),  # fmt: skip
    Case("model-meta-version-huge", "predict {f} {in}/data.csv --out {out}/p.csv", _rezip("mlp.npz", _set("version", 1e308)),
         want="version"),  # fmt: skip
    Case("model-meta-method-list", "predict {f} {in}/data.csv --out {out}/p.csv",
         _rezip("mlp.npz", _set("method", ["mlp"] * 1000)), want="unknown method"),  # fmt: skip
    Case("model-meta-no-arrays", "predict {f} {in}/data.csv --out {out}/p.csv", _rezip("mlp.npz", _drop("arrays")),
         want="arrays"),  # fmt: skip
    Case("model-meta-arrays-list", "predict {f} {in}/data.csv --out {out}/p.csv", _rezip("mlp.npz", _set("arrays", [1])),
         want="arrays"),  # fmt: skip
    Case("model-meta-spec-string", "predict {f} {in}/data.csv --out {out}/p.csv",
         _rezip("mlp.npz", lambda m: m["arrays"].update({"mlp/W1": "big"})), want="mlp/W1"),  # fmt: skip
    Case("model-meta-shape-floats", "predict {f} {in}/data.csv --out {out}/p.csv",
         _rezip("mlp.npz", _spec("mlp/W1", shape=[10.0, 8.0])), want="mlp/W1"),  # fmt: skip
    Case("model-meta-shape-1e18", "predict {f} {in}/data.csv --out {out}/p.csv",
         _rezip("mlp.npz", _spec("mlp/W1", shape=[10**18])), want="mlp/W1"),  # fmt: skip
    Case("model-meta-shape-negative", "predict {f} {in}/data.csv --out {out}/p.csv",
         _rezip("mlp.npz", _spec("mlp/b2", shape=[-2])), want="mlp/b2"),  # fmt: skip
    Case("model-meta-dtype-object", "predict {f} {in}/data.csv --out {out}/p.csv",
         _rezip("mlp.npz", _spec("mlp/b2", dtype="object")), want="dtype"),  # fmt: skip
    Case("model-meta-info-list", "predict {f} {in}/data.csv --out {out}/p.csv", _rezip("mlp.npz", _set("info", [[1, 2]])),
         want="info"),  # fmt: skip
    Case("model-meta-output-unit", "predict {f} {in}/data.csv --out {out}/p.csv",
         _rezip("mlp.npz", _set("output_unit", "rad")), want="output_unit"),  # fmt: skip
    Case("model-meta-features", "predict {f} {in}/data.csv --out {out}/p.csv", _rezip("mlp.npz", _set("features", {"a": 1})),
         want="features"),  # fmt: skip
    Case("model-meta-foreign-array", "predict {f} {in}/data.csv --out {out}/p.csv",
         _rezip("mlp.npz", lambda m: m["arrays"].update({"../evil": {"dtype": "float64", "shape": [1]}})),
         want="no part of a mlp model"),  # fmt: skip
    Case("model-meta-error-names-dict", "predict {f} {in}/data.csv --out {out}/p.csv",
         _rezip("cal.npz", _set("error_names", {"a": 1})), want="error_names"),  # fmt: skip
    Case("model-meta-nested-3000", "predict {f} {in}/data.csv --out {out}/p.csv", _nest(3000), want="nested.npz"),
    Case("model-meta-nested-100000", "predict {f} {in}/data.csv --out {out}/p.csv", _nest(100_000), want="nested.npz"),
    Case("model-meta-not-json", "predict {f} {in}/data.csv --out {out}/p.csv",
         _rezip("mlp.npz", members={"meta.json": b"{not json"}), want="not valid JSON"),  # fmt: skip
    Case("model-npy-claims-1e18", "predict {f} {in}/data.csv --out {out}/p.csv",
         _rezip("mlp.npz", members={"mlp/b2.npy": _npy_header((10**18,))}), want="claims shape [1000000000000000000]"),  # fmt: skip
    Case("model-npy-claims-more", "predict {f} {in}/data.csv --out {out}/p.csv",
         _rezip("mlp.npz", members={"mlp/b2.npy": _npy_header((2,), b"\0" * 8)}), want="mlp/b2"),  # fmt: skip
    Case("model-npy-object-dtype", "predict {f} {in}/data.csv --out {out}/p.csv",
         _rezip("mlp.npz", members={"mlp/b2.npy": _npy_header((2,), b"\0" * 16, "|O")}), want="mlp/b2"),  # fmt: skip
    Case("model-npy-bad-header", "predict {f} {in}/data.csv --out {out}/p.csv",
         _rezip("mlp.npz", members={"mlp/b2.npy": b"\x93NUMPY\x01\x00\x10\x00{'descr': 1e999}   \n"}), want="corrupt"),  # fmt: skip
    Case("model-npy-nan", "predict {f} {in}/data.csv --out {out}/p.csv",
         _rezip("mlp.npz", members={"mlp/b2.npy": _npy_header((2,), np.array([np.nan, 0.0]).tobytes())}),
         want="non-finite"),  # fmt: skip
    Case("model-grid-not-increasing", "predict {f} {in}/data.csv --out {out}/p.csv",
         lambda s, d: _rezip("cal.npz", members={"calibrated/grid1.npy": _grid_npy(s, reverse=True)})(s, d),
         want="calibrated/grid1"),  # fmt: skip
    Case("model-frames-not-rotation", "predict {f} {in}/data.csv --out {out}/p.csv",
         _rezip("mlp.npz", members={"frames/plate.npy": _npy_header((3, 3), (2 * np.eye(3)).tobytes())}),
         want="not a rotation"),  # fmt: skip
    Case("track-model-is-csv", "track euler-sweep --model {in}/data.csv --sim", want="a data set CSV"),
    # trajectories
    Case("track-t-1e308", f"track {{f}} --model {{in}}/cal.npz --port {NO_PORT} --mocap 127.0.0.1:1",
         _text("t.csv", "t,roll,pitch,yaw\n0,0,0,0\n1e308,10,0,0\n"), want="column t"),  # fmt: skip
    Case("track-roll-1e300", f"track {{f}} --model {{in}}/cal.npz --port {NO_PORT} --mocap 127.0.0.1:1",
         _text("t.csv", "t,roll,pitch,yaw\n0,0,0,0\n1,1e300,0,0\n"), want="column roll"),  # fmt: skip
    Case("track-quaternion-1e300", f"track {{f}} --model {{in}}/cal.npz --port {NO_PORT} --mocap 127.0.0.1:1",
         _text("t.csv", "t,qw,qx,qy,qz\n0,1,0,0,0\n1,1e300,0,0,0\n"), want="column qw"),  # fmt: skip
    Case("track-csv-folder", "track {in} --model {in}/cal.npz --sim", want="is a folder"),
    Case("track-csv-is-model", "track {in}/mlp.npz --model {in}/cal.npz --sim", want="zip archive"),
    Case("track-unknown", "track spiral --model {in}/cal.npz --sim", want="spiral"),
    # the rig's addresses, checked before anything is opened
    Case("mocap-port-99999", f"collect --port {NO_PORT} --mocap 127.0.0.1:99999 --out {{out}}/d.csv", want="99999"),
    Case("mocap-port-abc", f"collect --port {NO_PORT} --mocap 127.0.0.1:abc --out {{out}}/d.csv", want="'abc'"),
    Case("mocap-no-host", f"collect --port {NO_PORT} --mocap :1 --out {{out}}/d.csv", want="':1'"),
    Case("mocap-unresolvable", f"track euler-sweep --model {{in}}/cal.npz --port {NO_PORT} --mocap host.invalid:1",
         want="host.invalid"),  # fmt: skip
    Case("servo-port-missing", f"servo scan --port {NO_PORT}", want=NO_PORT),
    Case("servo-port-folder", "servo scan --port {in}", want="Is a directory"),
    Case("sim-and-port", f"collect --sim --port {NO_PORT} --out {{out}}/d.csv", want="not both"),
    Case("no-device", "collect --out {out}/d.csv", want="--sim"),
]


# --------------------------------------------------------------------------- issue 20: one writer, one reader


def _fifo(name: str) -> Callable[[Path, Path], Path]:
    """A named pipe (reading it would wait for ever; writing over it is not ours to do)."""

    def make(src: Path, dst: Path) -> Path:
        os.mkfifo(dst / name)
        return dst / name

    return make


def _link(name: str, target: str) -> Callable[[Path, Path], Path]:
    def make(src: Path, dst: Path) -> Path:
        os.symlink(target, dst / name)
        return dst / name

    return make


def _link_to_folder(name: str) -> Callable[[Path, Path], Path]:
    """A symbolic link to a folder of the user's (inside the case's folder)."""

    def make(src: Path, dst: Path) -> Path:
        (dst / "real").mkdir()
        (dst / "real" / "keep.txt").write_text("x")
        os.symlink("real", dst / name)
        return dst / name

    return make


def _folder(name: str, files: dict[str, bytes]) -> Callable[[Path, Path], Path]:
    """A folder of the user's holding ``files``."""

    def make(src: Path, dst: Path) -> Path:
        (dst / name).mkdir()
        for rel, data in files.items():
            (dst / name / rel).write_bytes(data)
        return dst / name

    return make


def _sparse(name: str, size: int) -> Callable[[Path, Path], Path]:
    def make(src: Path, dst: Path) -> Path:
        with open(dst / name, "wb") as fh:
            fh.truncate(size)
        return dst / name

    return make


def _copy_with_sidecar(sidecar: Callable[[Path], None]) -> Callable[[Path, Path], Path]:
    """The good data set copied, its sidecar made by ``sidecar(path)``."""

    def make(src: Path, dst: Path) -> Path:
        (dst / "c.csv").write_bytes((src / "data.csv").read_bytes())
        sidecar(dst / "c.csv.json")
        return dst / "c.csv"

    return make


def _spm_export_with_a_users_mesh(src: Path, dst: Path) -> Path:
    """``robot.xml`` as `spm export-mjcf` marks it, beside a mesh of the user's with the name of one of ours."""
    (dst / "robot.xml").write_text("<!-- The laminated SPM, exported by `spm export-mjcf`. -->\n<mujoco/>\n")
    (dst / "robot.crank1.stl").write_bytes(b"solid mine\nendsolid mine\n")
    return dst / "robot.xml"


_STUDY = "study tolerance --samples 2 --out {out}/s"
CASES_ISSUE_20: list[Case] = [
    # the one writer: never a user's folder or file, a link, a pipe, an input's sidecar
    Case("track-out-holds-a-users-thesis", "track euler-sweep --model {in}/cal.npz --sim --out {f}",
         _folder("thesis", {"chapter1.tex": b"precious"}), want="thesis: exists and is not an earlier spm track"),
    Case("reproduce-out-holds-a-users-thesis", "reproduce --quick --out {f}", _folder("thesis", {"chapter1.tex": b"x"}),
         want="is not an earlier spm reproduce report"),
    Case("preview-out-holds-a-users-thesis", "preview 0 0 --out {f}", _folder("thesis", {"chapter1.tex": b"x"}),
         want="is not an earlier spm preview"),
    Case("track-out-is-a-symlink", "track euler-sweep --model {in}/cal.npz --sim --out {f}", _link_to_folder("t"),
         want="is a symbolic link"),
    Case("predict-out-is-a-pipe", "predict {in}/mlp.npz {in}/data.csv --out {f}", _fifo("p.csv"),
         want="p.csv: is a named pipe, not a regular file"),
    Case("predict-out-is-a-pipe-with-force", "predict {in}/mlp.npz {in}/data.csv --out {f} --force", _fifo("p.csv"),
         want="is a named pipe"),
    Case("predict-out-links-to-dev-full", "predict {in}/mlp.npz {in}/data.csv --out {f} --force", _link("p.csv", "/dev/full"),
         want="p.csv: is a symbolic link"),
    Case("predict-out-is-a-users-file", "predict {in}/mlp.npz {in}/data.csv --out {f}", _text("p.csv", "my,own\n"),
         want="p.csv: exists and was not written by spm; choose another --out (or --force"),
    Case("workspace-out-is-a-pipe", "workspace --out {f}", _fifo("w.png"), want="w.png: is a named pipe"),
    Case("workspace-out-is-a-users-png", "workspace --out {f}",
         lambda s, d: (d / "w.png").write_bytes(b"\x89PNG\r\n\x1a\nmine") and d / "w.png", want="was not written by spm"),
    Case("export-mjcf-over-a-users-robot-xml", "export-mjcf --out {f}", _text("robot.xml", "<mujoco/>"),
         want="robot.xml: exists and was not written by spm export-mjcf"),
    Case("export-mjcf-over-a-users-mesh", "export-mjcf --out {f}", _spm_export_with_a_users_mesh,
         want="robot.crank1.stl: exists and was not written by spm export-mjcf"),
    Case("identify-out-is-the-inputs-sidecar", "identify {in}/data.csv --out {in}/data.csv.json --method calibrated",
         want="is also the sidecar of the data set DATA.csv"),
    Case("identify-out-is-the-inputs-sidecar-with-force",
         "identify {in}/data.csv --out {in}/data.csv.json --method calibrated --force", want="would destroy it"),
    Case("predict-out-is-the-inputs-sidecar", "predict {in}/mlp.npz {in}/data.csv --out {in}/data.csv.json --force",
         want="is also the sidecar of DATA.csv"),
    Case("identify-out-is-a-users-file", "identify {in}/data.csv --out {f} --method calibrated", _text("m.npz", "mine"),
         want="m.npz: exists and was not written by spm"),
    Case("identify-plot-is-a-users-png", "identify {in}/data.csv --out {out}/m.npz --plot {f} --method calibrated",
         lambda s, d: (d / "p.png").write_bytes(b"\x89PNG\r\n\x1a\nmine") and d / "p.png", want="--plot"),
    Case("collect-out-is-a-users-csv", "collect --sim --out {f} --paths 1 --duration 0.1", _text("d.csv", "mine\n"),
         want="d.csv: exists and was not written by spm"),
    Case("study-unreachable-scheduler-keeps-a-users-empty-out",
         "study tolerance --samples 2 --scheduler tcp://127.0.0.1:9 --out {f}", _folder("empty", {}),
         want="cannot reach the dask scheduler at tcp://127.0.0.1:9"),
    Case("study-unresolvable-scheduler", "study tolerance --samples 2 --scheduler tcp://spm.invalid:8786 --out {out}/s",
         want="cannot reach the dask scheduler at tcp://spm.invalid:8786"),
    Case("study-out-holds-a-users-file", "study tolerance --samples 2 --out {f}", _folder("s", {"notes.txt": b"x"}),
         want="exists and is not empty"),
    Case("study-out-is-a-symlink", "study tolerance --samples 2 --out {f}", _link_to_folder("s"), want="is a symbolic link"),
    Case("study-resume-a-users-study-json", "study tolerance --samples 2 --resume --out {f}",
         _folder("s", {"study.json": b"[1]"}), want="is not a study's"),
    # the one reader: regular files only, of a bounded size
    Case("data-is-a-pipe", "predict {in}/mlp.npz {f} --out {out}/p.csv", _fifo("d.csv"), want="d.csv: cannot read (is a named pipe"),
    Case("data-is-dev-zero", "identify {f} --out {out}/m.npz", _link("d.csv", "/dev/zero"), want="is a device"),
    Case("data-over-the-size-limit", "identify {f} --out {out}/m.npz", _sparse("big.csv", 512 * 2**20 + 1),
         want="536870913 bytes is more than the limit of 512 MiB (data_bytes)"),
    Case("sidecar-is-a-pipe", "identify {f} --out {out}/m.npz", _copy_with_sidecar(os.mkfifo),
         want="c.csv.json: cannot read the sidecar (is a named pipe"),
    Case("model-is-a-pipe", "predict {f} {in}/data.csv --out {out}/p.csv", _fifo("m.npz"), want="m.npz: cannot read model file"),
    Case("model-is-dev-zero", "track euler-sweep --model {f} --sim", _link("m.npz", "/dev/zero"), want="is a device"),
    Case("trajectory-is-a-pipe", "track {f} --model {in}/cal.npz --sim", _fifo("t.csv"), want="t.csv: cannot read (is a named pipe"),
    Case("errors-file-is-a-pipe", _STUDY + " --errors {f}", _fifo("e.toml"), want="e.toml: cannot read (is a named pipe"),
    Case("grid-file-is-dev-zero", "study design --grid {f} --out {out}/s", _link("g.toml", "/dev/zero"), want="is a device"),
    Case("spm-design-is-a-pipe", "preview 0 0 --design {f} --out {out}/pv", _fifo("d.py"), want="is a named pipe"),
    # work bounded before it starts
    Case("study-samples-1e12", "study tolerance --samples 1000000000000 --out {out}/s",
         want="--samples 1000000000000 is more than the limit of 1000000"),
    Case("study-errors-paths-1e6", _STUDY + " --errors {f}", _text("e.toml", "[data]\npaths = 1000000\n"),
         want="data.paths = 1000000 is more than the limit of 1000"),
    Case("study-errors-rows-per-sample", _STUDY + " --errors {f}",
         _text("e.toml", "[data]\npaths = 1000\nduration_s = 3600\nrate_hz = 2000\n"),
         want="more than the limit of 1000000 (rows per sample)"),
    Case("study-errors-grid-1e6", _STUDY + " --errors {f}", _text("e.toml", "[workspace]\ngrid = 1000000\n"),
         want="workspace.grid = 1000000 is more than the limit of 201"),
    Case("study-errors-5000-digits", _STUDY + " --errors {f}", _text("e.toml", "[data]\npaths = " + "9" * 5000 + "\n"),
         want="Exceeds the limit (4300 digits)"),
    Case("study-errors-5000-brackets", _STUDY + " --errors {f}",
         _text("e.toml", "[data]\npaths = " + "[" * 5000 + "]" * 5000 + "\n"), want="nested too deep"),
    Case("study-grid-20000-designs", "study design --grid {f} --out {out}/s",
         _text("g.toml", "hinge_gap_mm = [" + ", ".join(str(1 + i / 10000) for i in range(10_000)) + "]\n"
                         "hinge_width_mm = [10, 20]\n"), want="20000 designs, more than the limit of 10000"),
    Case("study-design-samples-1e13", "study design --grid {f} --out {out}/s --samples-per-design 10000000000000",
         _text("g.toml", "hinge_gap_mm = [3]\n"), want="more than the limit of 1000000"),
    Case("study-seed-huge", _STUDY + " --seed 99999999999999999999", want="--seed"),
    Case("study-workers-huge", _STUDY + " --workers 100000", want="--workers"),
    Case("study-batch-seconds-inf", _STUDY + " --batch-seconds inf", want="--batch-seconds"),
    Case("preview-param-5000-digits", "preview 0 0 --out {out}/pv -p n=" + "9" * 5000, want="5000 digits"),
    Case("preview-param-5000-brackets", "preview 0 0 --out {out}/pv -p n=" + "[" * 5000 + "]" * 5000,
         want="nested too deep"),
    # simulator options bounded and finite
    Case("sim-disturbance-huge", "sim up --duration 0.1 --disturbance step:0,1e300,0,0", want="--disturbance"),
    Case("sim-disturbance-nan", "sim up --duration 0.1 --disturbance slow:nan,1,0,0", want="--disturbance"),
    Case("sim-disturbance-period-tiny", "sim up --duration 0.1 --disturbance slow:1e-300,1,0,0", want="period"),
    Case("sim-payload-offset-huge", "sim up --duration 0.1 --payload-offset 1e300,0,0", want="--payload-offset"),
    Case("sim-payload-offset-nan", "sim up --duration 0.1 --payload-offset nan,0,0", want="--payload-offset"),
    Case("track-payload-offset-huge", "track euler-sweep --model {in}/cal.npz --sim --payload 0.1 --payload-offset 0,0,1e9",
         want="--payload-offset"),
    Case("sim-seed-huge", "sim up --duration 0.1 --seed 99999999999999999999", want="--seed"),
    Case("sim-fault-seed-negative", "sim up --duration 0.1 --fault-seed -1", want="--fault-seed"),
]
CASES += CASES_ISSUE_20


def _grid_npy(src: Path, reverse: bool) -> bytes:
    with zipfile.ZipFile(src / "cal.npz") as zf:
        g = np.lib.format.read_array(io.BytesIO(zf.read("calibrated/grid1.npy")))
    buf = io.BytesIO()
    np.lib.format.write_array(buf, g[::-1].copy() if reverse else g)
    return buf.getvalue()


def run_spm(argv: list[str], process: bool = False, cwd: Path | None = None) -> tuple[int, str, str]:
    """``spm argv``: exit status, stdout, stderr."""
    if process:
        r = subprocess.run(SPM + argv, capture_output=True, text=True, timeout=120, cwd=cwd)
        return r.returncode, r.stdout, r.stderr
    res = CliRunner().invoke(app, argv)
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        import traceback

        return 1, res.stdout, "".join(traceback.format_exception(res.exception))
    return res.exit_code, res.stdout, res.stderr


def assert_one_line_error(code: int, out: str, err: str, want: str = "") -> str:
    """Exit 2, nothing on stdout, one ``error:`` line on stderr (holding ``want``), no traceback."""
    lines = err.strip().splitlines()
    assert code == 2, (code, err)
    assert "Traceback" not in err
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert out == "", out
    assert want in lines[0], (want, lines[0])
    return lines[0]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_hostile_input_is_one_line_exit_2_nothing_written(case: Case, inputs: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    made = case.make(inputs, tmp_path) if case.make is not None else None
    argv = case.argv.format(**{"in": inputs, "out": out, "f": made}).split()
    before_in, before = _tree(inputs), _tree(tmp_path)
    code, stdout, stderr = run_spm(argv, case.process, cwd=tmp_path)
    assert_one_line_error(code, stdout, stderr, case.want)
    assert _tree(tmp_path) == before and _tree(inputs) == before_in, "the case wrote something"


def test_usage_errors_are_laminates_one_line_errors_not_a_copy() -> None:
    """``spm`` and ``laminate`` print click's own usage errors through one piece of code."""
    from laminate.cli.style import PlainGroup as LaminateGroup
    from laminate.cli._usage import OneLineErrors
    from laminate.cli.style import PlainGroup

    assert issubclass(PlainGroup, OneLineErrors) and issubclass(LaminateGroup, OneLineErrors)
    assert PlainGroup.main is LaminateGroup.main is OneLineErrors.main


def test_the_campaign_is_large_and_names_are_unique() -> None:
    assert len(CASES) >= 100 and len({c.id for c in CASES}) == len(CASES)


# --------------------------------------------------------------------------- numbers, generated

_NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-400, 400),
    st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 1e300, 89.4, 90.0, -90.0, 180.0, 360.0, 360.0001, 5e-324]),
)
_FEW = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@given(t1=_NUMBERS, t2=_NUMBERS)
@_FEW
def test_fk_answers_finite_numbers_or_one_error_line(t1: float, t2: float) -> None:
    code, out, err = run_spm(["fk", repr(t1), repr(t2)])
    if code == 0:
        res = json.loads(out)
        assert all(math.isfinite(v) for row in res["rotation"] for v in row)
        assert all(line.startswith("warning: ") for line in err.splitlines())
        assert abs(t1) <= 360 and abs(t2) <= 360
        outside = max(abs(t1), abs(t2)) > 80.0 + 1e-9
        assert outside <= ("outside the servo limits" in err)
    else:
        assert_one_line_error(code, out, err)
        takes = math.isfinite(t1) and math.isfinite(t2) and max(abs(t1), abs(t2)) <= 360
        assert not takes or float(five_bar.singularity(math.radians(t1), math.radians(t2)).parallel) <= 1e-9


@given(n=st.tuples(_NUMBERS, _NUMBERS, _NUMBERS))
@_FEW
def test_ik_answers_finite_angles_or_one_error_line(n: tuple[float, float, float]) -> None:
    code, out, err = run_spm(["ik", *map(repr, n)])
    if code == 0:
        res = json.loads(out)
        assert math.isfinite(res["theta1"]) and math.isfinite(res["theta2"])
        assert abs(res["theta1"]) <= 90 and abs(res["theta2"]) <= 90  # the working branch (its edge by rounding)
        assert all(line.startswith("warning: ") for line in err.splitlines())
        # the answer points the plate along the normal asked for, or says the pose is near a singularity
        # (there, at the equator, the normal does not pin the angles down in floating point)
        R = five_bar.forward(math.radians(res["theta1"]), math.radians(res["theta2"]))
        v = np.array(n) / np.linalg.norm(n)
        assert np.allclose(R[:, 2], v, atol=1e-6) or "near a parallel singularity" in err, err
    else:
        assert_one_line_error(code, out, err)


@given(col=st.sampled_from(dataset.COLUMNS[:10]), value=_NUMBERS)
@_FEW
def test_any_number_in_a_data_set_predicts_finite_angles_or_one_error_line(
    inputs: Path, tmp_path_factory, col: str, value: float
) -> None:  # fmt: skip
    d = tmp_path_factory.mktemp("cell")
    f = _edit_csv(col, repr(value), line=2)(inputs, d)
    code, out, err = run_spm(["predict", str(inputs / "mlp.npz"), str(f), "--out", str(d / "p.csv")])
    bound = dataset.BOUNDS[col]
    if code == 0:
        assert math.isfinite(value) and abs(value) <= bound
        got = np.loadtxt(d / "p.csv", delimiter=",", skiprows=1)
        assert np.all(np.isfinite(got))
    else:
        line = assert_one_line_error(code, out, err)
        assert "line 3" in line and not (d / "p.csv").exists()


@given(t=_NUMBERS)
@_FEW
def test_any_time_in_a_trajectory_is_bounded_or_one_error_line(tmp_path_factory, t: float) -> None:
    d = tmp_path_factory.mktemp("traj")
    (d / "t.csv").write_text(f"t,roll,pitch,yaw\n0,0,0,0\n{t!r},10,0,0\n")
    try:
        traj = trajectory.load_trajectory(str(d / "t.csv"))
    except trajectory.TrajectoryError as exc:
        assert "\n" not in str(exc) and "t.csv" in str(exc)
        assert not (math.isfinite(t) and 0 < t <= trajectory.TRAJECTORY_BOUNDS["t"])
    else:
        assert 0 < traj.duration <= trajectory.TRAJECTORY_BOUNDS["t"]


@given(port=st.one_of(st.integers(-(10**30), 10**30), st.text(min_size=0, max_size=12)))
@_FEW
def test_any_mocap_port_is_refused_in_one_line_before_the_rig_opens(port) -> None:
    code, out, err = run_spm(["collect", "--port", NO_PORT, "--mocap", f"127.0.0.1:{port}", "--out", "/nonexistent/d.csv"])
    line = assert_one_line_error(code, out, err)
    if isinstance(port, int):  # a good address gets as far as the (missing) servo port, a bad one no further
        assert (NO_PORT in line) == (0 < port < 65536), line


_JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)
_META_KEYS = ["format", "version", "method", "features", "output_unit", "info", "arrays", "error_names"]


@given(model=st.sampled_from(["mlp.npz", "cal.npz"]), key=st.sampled_from(_META_KEYS), value=_JSON,
       where=st.sampled_from(["replace", "array-spec", "delete"]))  # fmt: skip
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_model_metadata_of_any_shape_loads_or_is_one_line(inputs: Path, tmp_path_factory, model, key, value, where) -> None:
    def edit(meta: dict) -> None:
        if where == "replace":
            meta[key] = value
        elif where == "delete":
            meta.pop(key, None)
        else:  # one array's spec replaced
            name = sorted(meta["arrays"])[len(key) % len(meta["arrays"])]
            meta["arrays"][name] = value

    d = tmp_path_factory.mktemp("meta")
    f = _rezip(model, edit)(inputs, d)
    try:
        m = models.load_model(f)
    except models.ModelError as exc:
        msg = str(exc)
        assert "\n" not in msg and str(f) in msg and len(msg) < 400
    else:  # only harmless edits load: info, or the name of an error group
        q = np.array([[1.0, 0.0, 0.0, 0.0], [0.9, 0.1, -0.2, 0.3]])
        assert np.all(np.isfinite(m.predict(q)))


# --------------------------------------------------------------------------- the process: signals, modes


def test_sigterm_during_a_run_leaves_no_temporary_folder(tmp_path: Path) -> None:
    out = tmp_path / "rep"
    argv = [sys.executable, "-X", "faulthandler", *SPM[1:], "reproduce", "--quick", "--out", str(out)]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not any(p.name.startswith(".rep.") for p in tmp_path.iterdir()):
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        try:
            _, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:  # show where it hangs: faulthandler prints every thread on SIGABRT
            proc.send_signal(signal.SIGABRT)
            pytest.fail("spm did not exit on SIGTERM:\n" + proc.communicate(timeout=30)[1][-6000:])
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == [], "SIGTERM left files behind"


@pytest.mark.parametrize("mask", [0o022, 0o027, 0o077])
def test_written_files_and_folders_honour_the_umask(inputs: Path, tmp_path: Path, mask: int) -> None:
    out = tmp_path / "p.csv"
    r = subprocess.run(SPM + ["predict", str(inputs / "mlp.npz"), str(inputs / "data.csv"), "--out", str(out)],
                       capture_output=True, text=True, umask=mask, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert out.stat().st_mode & 0o777 == 0o666 & ~mask
    from spm_mechanism import files

    old = os.umask(mask)
    try:
        with files.output_folder(tmp_path / "folder", "spm track") as tmp:
            files.write_new(tmp, "a.txt", b"a")
    finally:
        os.umask(old)
    assert (tmp_path / "folder").stat().st_mode & 0o777 == 0o777 & ~mask
    assert (tmp_path / "folder" / "a.txt").stat().st_mode & 0o777 == 0o666 & ~mask


# --------------------------------------------------------------------------- what a stranger sees


def test_version_and_short_help_everywhere() -> None:
    from importlib import metadata

    code, out, err = run_spm(["--version"], process=True)
    assert code == 0 and out.strip() == f"spm {metadata.version('laminate-spm')}"
    from typer.main import get_command

    group = get_command(app)
    paths = [[name] for name in group.commands]
    paths += [[g, c] for g, sub in group.commands.items() if hasattr(sub, "commands") for c in sub.commands]
    for path in paths:
        for flag in ("-h", "--help"):
            code, out, err = run_spm([*path, flag])
            assert code == 0 and out.startswith(f"Usage: spm {' '.join(path)}"), (path, flag, out, err)
            for placeholder in ("<bool>", "<str>", "<path>", "<int", "<float", "<list", "{"):
                assert placeholder not in out, (path, placeholder, out)


def test_fk_and_ik_warn_outside_the_limits_and_near_a_singularity() -> None:
    code, out, err = run_spm(["fk", "200", "0"])
    assert code == 0 and json.loads(out) and err.startswith("warning: theta1 = 200 deg is outside the servo limits")
    code, out, err = run_spm(["ik", "0.999", "0", "0.01"])
    assert code == 0 and json.loads(out)["theta2"] == pytest.approx(89.4265, abs=1e-3)
    assert "outside the servo limits" in err and "near a parallel singularity" in err
    code, out, err = run_spm(["fk", "10", "-20", "--strict"])
    assert code == 0 and err == ""


def test_the_mlp_progress_bar_has_no_eta_or_fraction_of_max_iter() -> None:
    from rich.progress import TimeElapsedColumn, TimeRemainingColumn

    from spm_mechanism.cli.control import _progress

    mlp, timed = _progress(eta=False), _progress()
    assert not any(isinstance(c, TimeRemainingColumn) for c in mlp.columns)
    assert not any("percentage" in getattr(c, "text_format", "") for c in mlp.columns)
    assert any(isinstance(c, TimeElapsedColumn) for c in mlp.columns)
    assert any(isinstance(c, TimeRemainingColumn) for c in timed.columns)  # collect and track know their end


def test_every_nth_uses_english_ordinals() -> None:
    from spm_mechanism.report import every_nth

    assert every_nth(3) == "every 3rd" and every_nth(12) == "every 12th" and every_nth(22) == "every 22nd"
