"""spm's outputs through the one writer (issue 20): regression tests named after what they guard,
and the reruns that must still replace an earlier output of spm's own."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

from spm_mechanism import dataset, files
from spm_mechanism.cli import app
from spm_mechanism.identification import models
from spm_mechanism.studies import study, study_engine

from .conftest import write_good_inputs


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("inputs")
    write_good_inputs(d)
    return d


def _spm(args: list[str]):
    r = CliRunner().invoke(app, [str(a) for a in args])
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    return r


def test_study_rows_are_never_written_through_a_link_planted_at_the_old_temporary_name(tmp_path):
    """The study engine named its temporaries ``.NAME.PID.tmp``: a link planted there was followed."""
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    out = tmp_path / "s"
    out.mkdir()
    for name in ("samples.csv", "study.json"):
        os.symlink(victim, out / f".{name}.{os.getpid()}.tmp")
    rows = [study.evaluate_sample(study.StudyConfig(data=study.DataSettings(paths=2, duration_s=1.0, rate_hz=20.0,
                                                                              fit_rows=40),
                                                    workspace=study.WorkspaceSettings(grid=3)), 0, i)[0]
            for i in (1, 0)]
    study_engine.write_rows(out / "samples.csv", rows, study.columns())
    assert victim.read_text() == "precious"
    assert [r["sample"] for r in study_engine.read_rows(out / "samples.csv")] == [0, 1]
    assert (out / f".samples.csv.{os.getpid()}.tmp").is_symlink()  # not ours: left where it was


def test_track_out_holding_a_users_file_is_refused_and_kept(tmp_path):
    """``spm track --out DIR`` replaced an existing folder whatever it held (a thesis lost chapter1.tex)."""
    thesis = tmp_path / "thesis"
    thesis.mkdir()
    (thesis / "chapter1.tex").write_text("precious")
    r = _spm(["track", "euler-sweep", "--model", tmp_path / "none.npz", "--sim", "--out", thesis])
    assert r.exit_code == 2 and "is not an earlier spm track" in r.stderr
    with pytest.raises(files.OutputError, match="is not an earlier spm track"):
        with files.output_folder(thesis, "spm track"):
            pass
    assert os.listdir(thesis) == ["chapter1.tex"] and (thesis / "chapter1.tex").read_text() == "precious"


def test_an_output_folder_is_replaced_only_by_one_of_its_own_kind(tmp_path):
    out = tmp_path / "t"
    for run in (1, 2):  # an earlier track of ours is replaced
        with files.output_folder(out, "spm track") as tmp:
            files.write_new(tmp, "track.csv", f"run {run}\n".encode())
    assert (out / "track.csv").read_text() == "run 2\n"
    assert json.loads((out / "manifest.json").read_text())["files"] == ["track.csv"]
    with pytest.raises(files.OutputError, match="is not an earlier spm reproduce report"):
        files.check_folder(out, "spm reproduce")


@pytest.mark.parametrize("command", ["predict", "workspace"])
def test_predict_and_workspace_never_replace_a_named_pipe(inputs, tmp_path, command):
    """They replaced a FIFO (as root, ``/dev/full`` itself) with a regular file."""
    pipe = tmp_path / ("p.csv" if command == "predict" else "w.png")
    os.mkfifo(pipe)
    args = (["predict", inputs / "cal.npz", inputs / "data.csv"] if command == "predict" else ["workspace"])
    r = _spm([*args, "--out", pipe, "--force"])
    assert r.exit_code == 2 and "is a named pipe, not a regular file" in r.stderr
    assert os.path.exists(pipe) and not pipe.is_file() and os.listdir(tmp_path) == [pipe.name]


def test_export_mjcf_keeps_the_users_robot_xml_and_stl(tmp_path):
    """``spm export-mjcf --out robot.xml`` overwrote a user's robot.xml and robot.crank1.stl."""
    xml, stl = tmp_path / "robot.xml", tmp_path / "robot.crank1.stl"
    xml.write_text("<mujoco model='mine'/>")
    stl.write_bytes(b"solid mine\nendsolid\n")
    r = _spm(["export-mjcf", "--out", xml])
    assert r.exit_code == 2 and "robot.xml: exists and was not written by spm export-mjcf" in r.stderr
    assert xml.read_text() == "<mujoco model='mine'/>" and stl.read_bytes() == b"solid mine\nendsolid\n"
    xml.unlink()  # the XML gone, the mesh of the user's is still refused (before the build: its name is known)
    r = _spm(["export-mjcf", "--out", xml])
    assert r.exit_code == 2 and "robot.crank1.stl: exists and was not written" in r.stderr
    assert sorted(os.listdir(tmp_path)) == ["robot.crank1.stl"]
    stl.unlink()
    assert _spm(["export-mjcf", "--out", xml]).exit_code == 0
    assert _spm(["export-mjcf", "--out", xml]).exit_code == 0  # an export of ours is replaced


def test_identify_never_overwrites_the_inputs_sidecar(inputs, tmp_path):
    """``spm identify data.csv --out data.csv.json`` overwrote the input's sidecar, even with --force."""
    (tmp_path / "d.csv").write_bytes((inputs / "data.csv").read_bytes())
    side = tmp_path / "d.csv.json"
    side.write_bytes((inputs / "data.csv.json").read_bytes())
    for extra in ([], ["--force"]):
        r = _spm(["identify", tmp_path / "d.csv", "--out", side, "--method", "calibrated", *extra])
        assert r.exit_code == 2 and "is also the sidecar of the data set DATA.csv" in r.stderr
    assert side.read_bytes() == (inputs / "data.csv.json").read_bytes()


def test_study_with_an_unreachable_scheduler_leaves_the_users_empty_out_as_it_was(tmp_path):
    """``spm study`` deleted a user's empty --out folder when the scheduler could not be reached."""
    out = tmp_path / "mine"
    out.mkdir()
    r = _spm(["study", "tolerance", "--samples", "2", "--scheduler", "tcp://127.0.0.1:9", "--out", out])
    assert r.exit_code == 2 and "cannot reach the dask scheduler" in r.stderr
    assert out.is_dir() and os.listdir(out) == [] and os.listdir(tmp_path) == ["mine"]


def test_reruns_replace_spms_own_outputs(inputs, tmp_path):
    """What the writer recognises as spm's (a model's meta.json, a PNG's text chunk, a data set's
    sidecar) is replaced by a rerun; a CSV of predictions, which carries no mark, needs --force."""
    model = tmp_path / "m.npz"
    for _ in range(2):
        assert _spm(["identify", inputs / "data.csv", "--out", model, "--method", "calibrated", "--split", "none"]
                    ).exit_code == 0
    assert models.is_model_file(model)
    png = tmp_path / "w.png"
    for _ in range(2):
        assert _spm(["workspace", "--out", png, "--step", "15"]).exit_code == 0
    assert files.png_is_ours(png)
    pred = tmp_path / "p.csv"
    assert _spm(["predict", model, inputs / "data.csv", "--out", pred]).exit_code == 0
    r = _spm(["predict", model, inputs / "data.csv", "--out", pred])
    assert r.exit_code == 2 and "--force" in r.stderr
    assert _spm(["predict", model, inputs / "data.csv", "--out", pred, "--force"]).exit_code == 0
    data = dataset.read(inputs / "data.csv")
    for _ in range(2):
        dataset.write(data, tmp_path / "again.csv")
    assert dataset.is_dataset_file(tmp_path / "again.csv") and dataset.is_dataset_file(tmp_path / "again.csv.json")
    (tmp_path / "mine.csv").write_text("my,own\n")
    with pytest.raises(files.OutputError, match="mine.csv: exists and was not written by spm"):
        dataset.write(data, tmp_path / "mine.csv")
