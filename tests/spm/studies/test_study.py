"""``spm study``: the per-sample evaluation, and the dask engine on a real local cluster.

The cluster tests start a ``dask scheduler`` and ``dask worker`` processes on 127.0.0.1
(ports picked by the scheduler, every wait bounded, every process stopped afterwards)
and run small studies through ``--scheduler``, as a user on a cluster would.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from spm_mechanism.cli import app
from spm_mechanism.plants.plant import HINGES
from spm_mechanism.studies import study, study_engine

BIN = Path(sys.executable).parent
# Tiny data sets: a sample takes a fraction of a second, still calibrates well.
FAST = """
[data]
paths = 2
duration_s = 3.0
rate_hz = 50.0
fit_rows = 300
[workspace]
grid = 7
"""
SAMPLES = 6
SEED = 5
# Workers run numpy single-threaded, as a dask nanny makes them (and LocalCluster does).
WORKER_ENV = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _fast_config() -> study.StudyConfig:
    import tomllib

    return study.config_from_dict(tomllib.loads(FAST))


@pytest.fixture(scope="module")
def errors_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("study") / "fast.toml"
    p.write_text(FAST)
    return p


# --------------------------------------------------------------------------- a real cluster


@contextlib.contextmanager
def local_cluster(folder: Path, workers: int = 2) -> Iterator[tuple[str, list[subprocess.Popen]]]:
    """A ``dask scheduler`` and ``workers`` ``dask worker --no-nanny`` processes on 127.0.0.1."""
    procs: list[subprocess.Popen] = []
    sched_file = folder / "scheduler.json"
    logs = []

    def spawn(args: list[str], name: str) -> subprocess.Popen:
        log = open(folder / f"{name}.log", "wb")  # noqa: SIM115 - closed below
        logs.append(log)
        p = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, env=WORKER_ENV, cwd=folder,
                             start_new_session=True)  # fmt: skip
        procs.append(p)
        return p

    try:
        spawn([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
               "--scheduler-file", str(sched_file), "--idle-timeout", "600s"], "scheduler")  # fmt: skip
        deadline = time.monotonic() + 60
        while not (sched_file.exists() and sched_file.stat().st_size > 0):
            assert time.monotonic() < deadline, "dask scheduler did not start within 60 s"
            assert procs[0].poll() is None, (folder / "scheduler.log").read_text()
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        workers_procs = [
            spawn([str(BIN / "dask"), "worker", address, "--no-nanny", "--nthreads", "1", "--host", "127.0.0.1",
                   "--no-dashboard", "--death-timeout", "60", "--name", f"w{i}"], f"worker{i}")  # fmt: skip
            for i in range(workers)
        ]
        from dask.distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(workers, timeout=90)
        yield address, workers_procs
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:  # test processes: no need to wait for a graceful close
                p.kill()
                p.wait(timeout=10)
        for log in logs:
            log.close()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    with local_cluster(tmp_path_factory.mktemp("cluster")) as (address, _):
        yield address


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The rows computed one by one in this process, no dask: what every engine run must write, byte for byte."""
    cfg = _fast_config()
    out = tmp_path_factory.mktemp("ref")
    rows = [study.evaluate_sample(cfg, SEED, i)[0] for i in range(SAMPLES)]
    study_engine.write_rows(out / "samples.parquet", rows, study.columns())
    return out


def _first_batch_back(out: Path) -> bool:
    return any((out / "parts").glob("rows-*.parquet"))


def _rows(out: Path) -> list[dict]:
    return pq.read_table(out / "samples.parquet").to_pylist()


def test_scheduler_rows_byte_identical_to_one_worker(cluster: str, reference: Path, errors_file: Path, tmp_path: Path) -> None:
    one = tmp_path / "one-worker"
    r = CliRunner().invoke(app, ["study", "tolerance", "--samples", str(SAMPLES), "--seed", str(SEED),
                                 "--errors", str(errors_file), "--workers", "1", "--out", str(one)])  # fmt: skip
    assert r.exit_code == 0, r.output
    out = tmp_path / "two-workers"
    r = CliRunner().invoke(app, ["study", "tolerance", "--samples", str(SAMPLES), "--seed", str(SEED), "--errors",
                                 str(errors_file), "--scheduler", cluster, "--out", str(out),
                                 "--batch-seconds", "0.1"])  # fmt: skip
    assert r.exit_code == 0, r.output
    # other batch sizes (3 s batches on one worker, single samples on two), same bytes
    assert (out / "samples.parquet").read_bytes() == (one / "samples.parquet").read_bytes()
    assert (out / "samples.parquet").read_bytes() == (reference / "samples.parquet").read_bytes()
    rows = _rows(out)
    assert [r["sample"] for r in rows] == list(range(SAMPLES))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["samples_done"] == SAMPLES
    assert len(summary["engine"]["hosts"]) == 2  # both workers took samples
    assert not (out / "parts").exists()


def test_calibrated_error_below_ideal_for_every_sample(reference: Path) -> None:
    rows = _rows(reference)
    assert len(rows) == SAMPLES
    for r in rows:
        assert 0.0 < r["calibrated_mae_deg"] < r["ideal_mae_deg"], r["sample"]
        assert r["calibrated_p95_deg"] < r["ideal_p95_deg"]
    # the drawn errors are what the default distributions give (0.5 deg servo zero rms)
    zeros = np.array([[r["servo_zero_1_deg"], r["servo_zero_2_deg"]] for r in rows])
    assert 0.05 < np.sqrt(np.mean(zeros**2)) < 2.0


def test_killed_worker_tasks_rerun_and_study_completes(reference: Path, tmp_path: Path) -> None:
    cfg = _fast_config()
    out = tmp_path / "killed"
    with local_cluster(tmp_path, workers=2) as (address, workers):
        from dask.distributed import Client

        with Client(address, timeout="30s") as c:
            pids = c.run(os.getpid)  # worker address -> pid
        victim = workers[0]
        assert victim.pid in pids.values()
        result: dict = {}

        def go() -> None:
            try:
                result["outcome"] = study_engine.run_study(
                    kind="tolerance", task=study.evaluate_batch, task_args=(cfg, SEED), columns=study.columns(),
                    samples=SAMPLES, seed=SEED, settings=cfg.to_json(), out=out, title="t", scheduler=address,
                    batch_seconds=0.1,
                )  # fmt: skip
            except BaseException as exc:  # reported by the assertion below
                result["error"] = exc

        t = threading.Thread(target=go, daemon=True)
        t.start()
        deadline = time.monotonic() + 120
        while not _first_batch_back(out):
            assert time.monotonic() < deadline and t.is_alive(), result
            time.sleep(0.02)
        os.kill(victim.pid, signal.SIGKILL)
        victim.wait(timeout=10)
        t.join(timeout=180)
        assert not t.is_alive(), "study did not finish within 180 s after a worker was killed"
    assert "error" not in result, result.get("error")
    outcome = result["outcome"]
    assert outcome.complete
    assert (out / "samples.parquet").read_bytes() == (reference / "samples.parquet").read_bytes()
    summary = json.loads((out / "summary.json").read_text())
    by_pid = {int(h.rsplit(":", 1)[1]): k for h, k in summary["engine"]["hosts"].items()}
    assert by_pid.get(victim.pid, 0) < SAMPLES  # the survivor did the victim's share
    assert sum(by_pid.values()) >= SAMPLES


def test_ctrl_c_leaves_rows_readable_and_resume_completes(cluster: str, reference: Path, errors_file: Path,
                                                          tmp_path: Path) -> None:  # fmt: skip
    out = tmp_path / "interrupted"
    many = 10  # more than finish before the interrupt
    args = [str(BIN / "spm"), "study", "tolerance", "--samples", str(many), "--seed", str(SEED), "--errors",
            str(errors_file), "--scheduler", cluster, "--out", str(out), "--batch-seconds", "0.1"]  # fmt: skip
    p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=WORKER_ENV)
    try:
        deadline = time.monotonic() + 120
        while not _first_batch_back(out):
            assert time.monotonic() < deadline and p.poll() is None, p.communicate(timeout=10)
            time.sleep(0.02)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=10)
    assert p.returncode == 130, err.decode()
    assert b"interrupted:" in err and b"--resume" in err
    rows = _rows(out)
    assert 0 < len(rows) < many
    ref = {r["sample"]: r for r in _rows(reference)}
    for r in rows:  # what was done is right, and sorted
        if r["sample"] in ref:
            assert r == ref[r["sample"]]
    assert [r["sample"] for r in rows] == sorted(r["sample"] for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["samples_done"] == len(rows)
    # resume: only the missing samples run, and the rows are those of a fresh study
    done_before = len(rows)
    r = CliRunner().invoke(app, ["study", "tolerance", "--samples", str(SAMPLES), "--seed", str(SEED), "--errors",
                                 str(errors_file), "--scheduler", cluster, "--out", str(out), "--resume"])  # fmt: skip
    assert r.exit_code == 0, r.output
    rows = _rows(out)
    assert [x["sample"] for x in rows] == list(range(many))  # the study keeps the count it was started with
    for x in rows[:SAMPLES]:
        assert x == ref[x["sample"]]
    assert json.loads((out / "summary.json").read_text())["engine"]["samples"] == many - done_before


# --------------------------------------------------------------------------- the core, without dask


def test_rows_depend_only_on_seed_and_sample() -> None:
    cfg = _fast_config()
    a, _ = study.evaluate_sample(cfg, 3, 2)
    study.evaluate_sample(cfg, 3, 0)  # another sample in between changes nothing
    b, steps = study.evaluate_sample(cfg, 3, 2)
    assert a == b
    assert list(a) == list(study.columns())
    assert set(steps) == set(study.STEPS) and all(v >= 0 for v in steps.values())
    c, _ = study.evaluate_sample(cfg, 4, 2)
    assert c["servo_zero_1_deg"] != a["servo_zero_1_deg"]


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31), sample=st.integers(0, 10**6), k=st.floats(0.1, 10.0))
def test_draws_scale_with_the_distributions(seed: int, sample: int, k: float) -> None:
    base = study.ErrorModel()
    scaled = study.ErrorModel(**{s: study.Distribution("normal", getattr(base, s).rms * k) for s in study.SOURCES})
    d0, d1 = study.draw_errors(base, seed, sample), study.draw_errors(scaled, seed, sample)
    for name in study.DRAW_NAMES:
        assert d1[name] == pytest.approx(k * d0[name], rel=1e-12, abs=1e-15)


def test_misalignment_moves_the_flexure_lines_across_their_width() -> None:
    model = study.ErrorModel()
    zero = dict.fromkeys(study.DRAW_NAMES, 0.0)
    assert study.plant_errors(model, zero).is_ideal
    # The top rigid layer 0.2 mm along flat +x: the gap centres of lines across x move 0.1 mm;
    # w2 lies along flat x (no move), v along flat y and w1 along -x.
    e = study.plant_errors(model, {**zero, "misalignment_x_mm": 0.2})
    off = np.asarray(e.hinge_offsets)
    moved = {h: float(np.hypot(*off[HINGES.index(h)])) for h in ("w1", "v", "w2")}
    assert moved["v"] == pytest.approx(0.1)
    assert moved["w2"] == pytest.approx(0.0, abs=1e-15) and moved["w1"] == pytest.approx(0.0, abs=1e-15)
    assert not np.any(e.hinge_tilts)
    # Uneven kerf along v: the line turns in the sheet by (s_out - s_in) / width, about the sheet normal z
    e = study.plant_errors(model, {**zero, "kerf_v_outer_mm": 0.03})
    tilt = np.asarray(e.hinge_tilts)[HINGES.index("v")]
    assert float(np.hypot(*tilt)) == pytest.approx(0.03 / 30.0)
    d, _ = e.hinge_lines()
    assert d[HINGES.index("v"), 2] == pytest.approx(0.0, abs=1e-15)  # stays in the plate's plane z = 0


def test_bootstrap_interval_contains_the_statistic() -> None:
    from spm_mechanism.studies.study_report import bootstrap_percentiles

    x = np.random.default_rng(0).lognormal(size=300)
    s = bootstrap_percentiles(x, seed=1)
    for key in ("p5", "p50", "p95", "mean"):
        lo, hi = s[key]["ci"]
        assert lo <= s[key]["value"] <= hi and lo < hi
    assert s == bootstrap_percentiles(x, seed=1)


@pytest.mark.parametrize(
    ("toml", "needle"),
    [
        ("[errors.kerf_mm]\nrms = -1\n", "errors.kerf_mm"),
        ("[errors.kerf_mm]\ndist = 'cauchy'\n", "cauchy"),
        ("[errors.kerfs_mm]\nrms = 1\n", "kerfs_mm"),
        ("[data]\npaths = 0\n", "data.paths"),
        ("[data]\nduration_s = 'x'\n", "duration_s"),
        ("[workspace]\nrange_deg = 95\n", "workspace.range_deg"),
        ("[study]\n", "study"),
        ("not toml [", "invalid TOML"),
    ],
)
def test_bad_errors_file_is_one_line_exit_2(tmp_path: Path, toml: str, needle: str) -> None:
    f = tmp_path / "e.toml"
    f.write_text(toml)
    out = tmp_path / "out"
    r = CliRunner().invoke(app, ["study", "tolerance", "--samples", "2", "--errors", str(f), "--out", str(out)])
    assert r.exit_code == 2
    assert needle in r.output and "Traceback" not in r.output
    assert len(r.output.strip().splitlines()) == 1
    assert not out.exists()


def test_foreign_folder_and_option_clash_are_refused(tmp_path: Path) -> None:
    out = tmp_path / "busy"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    r = CliRunner().invoke(app, ["study", "tolerance", "--samples", "2", "--workers", "1", "--out", str(out)])
    assert r.exit_code == 2 and "not empty" in r.output
    r = CliRunner().invoke(app, ["study", "tolerance", "--samples", "2", "--workers", "1", "--out", str(out), "--resume"])
    assert r.exit_code == 2 and "no study" in r.output
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    r = CliRunner().invoke(app, ["study", "tolerance", "--samples", "2", "--workers", "1", "--scheduler",
                                 "tcp://127.0.0.1:1", "--out", str(tmp_path / "x")])  # fmt: skip
    assert r.exit_code == 2 and "not both" in r.output


def test_resume_refuses_other_settings(tmp_path: Path, errors_file: Path) -> None:
    cfg = _fast_config()
    out = tmp_path / "s"
    header = study_engine.study_header("tolerance", SEED, 4, cfg.to_json(), csv=False)
    study_engine.prepare(out, header, resume=False)
    r = CliRunner().invoke(app, ["study", "tolerance", "--samples", "4", "--seed", str(SEED + 1), "--errors",
                                 str(errors_file), "--out", str(out), "--resume"])  # fmt: skip
    assert r.exit_code == 2 and "seed" in r.output


def test_csv_rows_round_trip_exactly(tmp_path: Path) -> None:
    cfg = _fast_config()
    rows = [study.evaluate_sample(cfg, 1, i)[0] for i in (1, 0)]
    study_engine.write_rows(tmp_path / "samples.csv", rows, study.columns())
    back = study_engine.read_rows(tmp_path / "samples.csv")
    assert back == sorted(rows, key=lambda r: r["sample"])
    assert all(math.isfinite(v) for r in back for v in r.values())



def test_design_study_ranks_designs_with_common_draws(cluster: str, tmp_path: Path) -> None:
    grid = tmp_path / "grid.toml"
    grid.write_text(
        'alpha_deg = [[90, 90, 90, 90, 90], [90, 75, 90, 90, 75]]\nhinge_gap_mm = [3.5]\nhinge_width_mm = [8.0, 30.0]\n'
        'layup = ["paper"]\nsamples_per_design = 2\n' + FAST
    )
    out = tmp_path / "design"
    r = CliRunner().invoke(app, ["study", "design", "--grid", str(grid), "--scheduler", cluster, "--out", str(out),
                                 "--batch-seconds", "0.1"])  # fmt: skip
    assert r.exit_code == 0, r.output
    rows = _rows(out)
    assert [x["sample"] for x in rows] == list(range(8))
    assert [x["design"] for x in rows] == [0, 0, 1, 1, 2, 2, 3, 3]
    right = [x for x in rows if x["alpha2_deg"] == 90.0]
    other = [x for x in rows if x["alpha2_deg"] != 90.0]
    # every design is evaluated, the 75 degree links as well as the right-angled ones
    assert all(x["tolerance_evaluated"] == 1.0 and 0 < x["calibrated_mae_deg"] < x["ideal_mae_deg"] for x in rows)
    assert all(x["ideal_mae_deg"] != y["ideal_mae_deg"] for x, y in zip(right, other))
    # the 8 mm hinge's links (26 to 34 mm) hold no servo horn holes: no pattern to sweep
    assert all(math.isnan(x["collision_fraction"]) == (x["hinge_width_mm"] == 8.0) for x in rows)
    # common random numbers: replicate k draws the same errors in every design
    for k in (0, 1):
        draws = {tuple(x[c] for c in study.DRAW_NAMES) for x in rows if x["replicate"] == k}
        assert len(draws) == 1
    # the same kerf turns a short hinge more: the 8 mm hinge's design points worse, everything else equal
    r8 = [x for x in right if x["hinge_width_mm"] == 8.0]
    r30 = [x for x in right if x["hinge_width_mm"] == 30.0]
    assert sum(x["calibrated_mae_deg"] for x in r8) != sum(x["calibrated_mae_deg"] for x in r30)
    assert all(a["ideal_mae_deg"] != b["ideal_mae_deg"] for a, b in zip(r8, r30))
    # shorter links (75 deg) give a smaller singularity-free workspace and a smaller margin
    ws = {x["alpha2_deg"]: (x["workspace_sr"], x["singularity_margin"]) for x in rows}
    assert 0 < ws[75.0][0] < ws[90.0][0] <= 2 * math.pi * 1.001
    assert ws[75.0][1] < ws[90.0][1]
    summary = json.loads((out / "summary.json").read_text())
    ranking = summary["ranking"]
    assert [e["rank"] for e in ranking] == [1, 2, 3, 4]
    assert all(math.isfinite(e["calibrated_p95_deg"]) for e in ranking)
    # swept designs free of collisions first (the 8 mm hinges could not be swept)
    assert [e["collision_fraction"] for e in ranking[:2]] == [0.0, 0.0]
    assert [e["collision_fraction"] for e in ranking[2:]] == [None, None]
    report = (out / "report.md").read_text()
    assert "Designs ranked by robustness" in report
    # (issue 21) an n/a figure says why, and no bare nan reaches the report
    assert [e.get("collision_note", "")[:30] for e in ranking[2:]] == ["its flat pattern cannot be cut"] * 2
    assert "Where a figure is n/a:" in report and "nan" not in report.lower().replace("nanny", "")


def test_bad_grid_is_one_line_exit_2(tmp_path: Path) -> None:
    grid = tmp_path / "grid.toml"
    for text, needle in (("alpha_deg = [[90, 90, 90]]\n", "5 link angles"), ("layup = ['balsa']\n", "balsa"),
                         ("hinge_width_mm = [-1]\n", "hinge_width_mm"), ("colour = 1\n", "colour")):  # fmt: skip
        grid.write_text(text)
        r = CliRunner().invoke(app, ["study", "design", "--grid", str(grid), "--out", str(tmp_path / "o")])
        assert r.exit_code == 2 and needle in r.output and len(r.output.strip().splitlines()) == 1, r.output
        assert not (tmp_path / "o").exists()


def test_shipped_study_files_parse_to_the_defaults() -> None:
    root = Path(__file__).resolve().parents[3] / "studies"
    assert study.load_config(root / "laser-errors.toml") == study.StudyConfig.default()
    from spm_mechanism.studies import study_design

    g = study_design.load_grid(root / "design-grid.toml")
    assert len(g.designs) == 16 and g.samples_per_design == 20
    assert sum(d.right_angled for d in g.designs) == 8


def test_terminal_ctrl_c_on_local_cluster_is_quiet(errors_file: Path, tmp_path: Path) -> None:
    """A terminal's Ctrl-C reaches the whole process group: the local workers must leave it to the study."""
    out = tmp_path / "local"
    args = [str(BIN / "spm"), "study", "tolerance", "--samples", "40", "--errors", str(errors_file), "--workers", "2",
            "--out", str(out), "--batch-seconds", "0.1"]  # fmt: skip
    p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=WORKER_ENV, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not _first_batch_back(out):
            assert time.monotonic() < deadline and p.poll() is None, p.communicate(timeout=10)
            time.sleep(0.02)
        os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)
    assert p.returncode == 130
    assert b"Traceback" not in err and b"KeyboardInterrupt" not in err, err.decode()[-2000:]
    rows = _rows(out)
    assert 0 < len(rows) < 40


def test_other_link_angles_calibrate_below_their_ideal_error(tmp_path: Path) -> None:
    """A design with 80 degree cranks: its own plant, calibration and ideal inverse; no NaN."""
    from spm_mechanism.identification import identify, models
    from spm_mechanism.kinematics.five_bar import Geometry

    cfg = _fast_config()
    g = Geometry(*np.radians([90.0, 80.0, 90.0, 90.0, 80.0]))
    for i in range(2):
        row, _ = study.evaluate_sample(cfg, SEED, i, g)
        assert all(math.isfinite(v) for v in row.values()), row
        assert 0 < row["calibrated_mae_deg"] < 0.5 * row["ideal_mae_deg"], row
        right, _ = study.evaluate_sample(cfg, SEED, i)
        assert row["ideal_mae_deg"] != right["ideal_mae_deg"]
        assert {n: row[n] for n in study.DRAW_NAMES} == {n: right[n] for n in study.DRAW_NAMES}
    # the model keeps its link angles through a model file
    errors = study.plant_errors(cfg.errors, study.draw_errors(cfg.errors, SEED, 0), 0.0, g)
    data = study.record(cfg, errors, SEED, 0)
    model = identify.fit(data, "calibrated", calibrated=identify.CalibratedConfig(max_rows=300, geometry=g))
    back = models.load_model(models.save_model(model, tmp_path / "model.npz"))
    assert back.geometry == g
    q = data.q01[::50]
    assert np.array_equal(back.predict(q), model.predict(q))
    assert np.allclose(model.predict_one(*q[3]), model.predict(q[3:4])[0], atol=1e-12)


def test_collision_sweep_tells_a_colliding_design_from_a_free_one() -> None:
    from spm_mechanism.studies import study_design as sd

    free = sd.collision_figures(sd.Design((90.0,) * 5, 3.0, 30.0, "paper"), 60.0, 7)
    near = sd.collision_figures(sd.Design((45.0, 90.0, 90.0, 90.0, 90.0), 3.0, 30.0, "paper"), 60.0, 7)
    assert free == {"collision_fraction": 0.0, "collision_overlap_mm3": 0.0}
    # servo axes 45 degrees apart: crank 2 runs into crank 1 and the coupler at the workspace's edge
    assert 0.0 < near["collision_fraction"] < 0.5 and near["collision_overlap_mm3"] > 1.0
    # a collision-free design ranks before one that collides, though its error is larger
    base = {**{k: 90.0 for k in sd.DESIGN_PARAMS}, "layup": "paper", "workspace_sr": 5.0, "singularity_margin": 0.5,
            "max_fold_deg": 90.0, "hinge_range_deg": 180.0, "hinge_range_ok": 1.0, "bending_stiffness_nmm_per_rad": 1.0,
            "twist_ratio": 1.0, "worst_strain_ratio": 0.5, "tolerance_evaluated": 1.0}  # fmt: skip
    rows = [{**base, **near, "design": 0, "calibrated_mae_deg": 0.01, "ideal_mae_deg": 0.5},
            {**base, **free, "design": 1, "calibrated_mae_deg": 0.05, "ideal_mae_deg": 0.5}]  # fmt: skip
    assert [e["design"] for e in sd.ranking(rows)] == [1, 0]
    assert [e["design"] for e in sd.ranking([{**r, **free} for r in rows])] == [0, 1]


def test_ctrl_c_while_batches_run_only_sets_the_flag() -> None:
    """SIGINT in the wait for batches raises nothing where it lands (distributed's locks, finalisers); the loop reads it."""
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signal handlers are the main thread's")
    before = signal.getsignal(signal.SIGINT)
    if before is signal.SIG_IGN:
        pytest.skip("SIGINT is ignored in this test process")
    with study_engine._sigint_as_flag() as interrupted:
        assert interrupted == [False]
        os.kill(os.getpid(), signal.SIGINT)
        deadline = time.monotonic() + 5
        while not interrupted[0]:  # the handler runs between bytecodes of this thread
            assert time.monotonic() < deadline
            time.sleep(0.01)
    assert interrupted == [True]
    assert signal.getsignal(signal.SIGINT) is before
    # SIGINT ignored (nohup, a background job): it stays ignored
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with study_engine._sigint_as_flag() as interrupted:
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)
