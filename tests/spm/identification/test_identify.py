"""Identification: frames, the paper's MLP, the calibrated model, model files, CLI."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import zipfile
from functools import partial

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from spm_mechanism import dataset
from spm_mechanism.cli import app
from spm_mechanism.control import collect
from spm_mechanism.identification import fitting, identify, models
from spm_mechanism.identification.models import Frames, ModelError
from spm_mechanism.kinematics import five_bar, rotations

LIMITS = [(-math.radians(55), math.radians(55))] * 2


def _frames(seed: int) -> Frames:
    r = Rotation.random(2, random_state=seed).as_matrix()
    return Frames(r[0], r[1])


@pytest.fixture(scope="module")
def ideal_data() -> dataset.Dataset:
    """Six short paths of the ideal mechanism seen through arbitrary marker frames."""
    profiles = collect.make_profiles(6, 4.0, LIMITS, seed=1)
    world = Rotation.random(random_state=7).as_matrix()
    return identify.synthetic_data(five_bar.forward, _frames(3), profiles, 4.0, rate=100.0, world=world, seed=2)


@pytest.fixture(scope="module")
def mlp_model(ideal_data) -> models.MLPModel:
    return identify.fit_mlp(ideal_data, identify.MLPConfig(hidden=48, max_iter=300, seed=0))


def test_initial_frames_are_exact_without_noise(ideal_data) -> None:
    truth = _frames(3)
    Q = five_bar.forward(*ideal_data.theta.T)
    f0 = fitting.initial_frames(rotations.quat_to_matrix(ideal_data.q01), Q)
    assert np.allclose(f0.chassis, truth.chassis, atol=1e-8)
    assert np.allclose(f0.plate, truth.plate, atol=1e-8)
    f = fitting.fit_frames(ideal_data.q01, ideal_data.theta)
    assert np.allclose(f.chassis, truth.chassis, atol=1e-9) and np.allclose(f.plate, truth.plate, atol=1e-9)


def test_mlp_learns_the_inverse_kinematics(ideal_data, mlp_model) -> None:
    mae = identify.mae_deg(mlp_model, ideal_data)
    spread = np.degrees(ideal_data.theta.std(axis=0))
    # a small network, a few hundred epochs: far better than guessing the mean, not paper-grade
    assert mae[0] < 0.1 * spread[0] and mae[1] < 0.1 * spread[1]
    assert mlp_model.info["hidden"] == 48 and mlp_model.W1.shape == (4, 48) and mlp_model.inputs == "quaternion"


def test_predict_one_equals_predict(ideal_data, mlp_model) -> None:
    q = ideal_data.q01[:20]
    batch = mlp_model.predict(q)
    one = np.array([mlp_model.predict_one(*row) for row in q.tolist()])
    assert np.allclose(batch, one, rtol=0, atol=1e-12)


@given(st.lists(st.booleans(), min_size=30, max_size=30))
@settings(max_examples=20, deadline=None)
def test_quaternion_sign_flips_do_not_change_predictions(ideal_data, mlp_model, flips) -> None:
    q0, q1 = ideal_data.q0[:30].copy(), ideal_data.q1[:30].copy()
    s = np.where(flips, -1.0, 1.0)[:, None]
    a = mlp_model.predict(dataset.relative_quaternion(q0, q1))
    b = mlp_model.predict(dataset.relative_quaternion(q0 * s, q1 * s[::-1]))
    assert np.allclose(a, b, rtol=0, atol=1e-12)


def test_model_file_round_trip_is_bit_for_bit(tmp_path, ideal_data, mlp_model) -> None:
    p = models.save_model(mlp_model, tmp_path / "m.npz")
    back = models.load_model(p)
    assert isinstance(back, models.MLPModel)
    for name in ("W1", "b1", "W2", "b2"):
        assert np.array_equal(getattr(back, name), getattr(mlp_model, name))
    assert np.array_equal(back.frames.chassis, mlp_model.frames.chassis)
    assert np.array_equal(back.predict(ideal_data.q01), mlp_model.predict(ideal_data.q01))
    assert models.model_bytes(back) == p.read_bytes()  # deterministic file: same model, same bytes
    with np.load(p, allow_pickle=False) as npz:  # a plain .npz to numpy
        assert np.array_equal(npz["mlp/W1"], mlp_model.W1)


@pytest.mark.parametrize(
    ("damage", "match"),
    [
        (lambda b: b[: len(b) // 2], "corrupt model file"),
        (lambda b: b[:200] + bytes([b[200] ^ 0xFF]) + b[201:], "corrupt|not an spm model|not valid JSON"),
        (lambda b: b"not a zip at all", "corrupt model file"),
        (lambda b: rewrite_meta(b, lambda m: m.update(version=99)), "version 99, this spm reads version 1"),
        (lambda b: rewrite_meta(b, lambda m: m.update(format="other")), "format 'other'"),
        (lambda b: rewrite_meta(b, lambda m: m.update(method="svm")), "unknown method 'svm'"),
        (lambda b: rewrite_meta(b, lambda m: m["arrays"]["mlp/W1"].update(shape=[3, 3])), "mlp/W1 has"),
    ],
)
def test_damaged_model_files_give_a_clear_error(tmp_path, mlp_model, damage, match) -> None:
    good = models.model_bytes(mlp_model)
    p = tmp_path / "bad.npz"
    p.write_bytes(damage(good))
    with pytest.raises(ModelError, match=match) as err:
        models.load_model(p)
    assert "\n" not in str(err.value) and str(p) in str(err.value)


def test_flipped_array_byte_is_caught_by_the_zip_crc(tmp_path, mlp_model) -> None:
    good = bytearray(models.model_bytes(mlp_model))
    # flip a byte inside the W1 payload (well past the headers)
    start = good.find(b"mlp/W1.npy") + 400
    good[start] ^= 0x01
    p = tmp_path / "flip.npz"
    p.write_bytes(bytes(good))
    with pytest.raises(ModelError, match="corrupt"):
        models.load_model(p)


def test_models_load_and_predict_without_scikit_learn(tmp_path, mlp_model) -> None:
    p = models.save_model(mlp_model, tmp_path / "m.npz")
    code = (
        "import sys; sys.modules['sklearn'] = None\n"
        "from spm_mechanism.identification import identify, models\n"
        f"m = models.load_model({str(p)!r})\n"
        "print(m.predict([[1.0, 0.0, 0.0, 0.0]]).shape)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "(1, 2)"


def test_cli_identify_and_predict(tmp_path, ideal_data) -> None:
    runner = CliRunner()
    csv_path, _ = dataset.write(ideal_data, tmp_path / "d.csv")
    model = tmp_path / "m.npz"
    res = runner.invoke(app, ["identify", str(csv_path), "--out", str(model), "--hidden", "16", "--max-iter", "40",
                              "--method", "paper-mlp", "--validate", "--plot", str(tmp_path / "pred.png")])  # fmt: skip
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert [s["split"] for s in summary["splits"]] == ["random", "paths"]
    assert set(summary["splits"][1]["mae_deg"]) == {"theta1", "theta2"}
    assert (tmp_path / "pred.png").stat().st_size > 0
    # predict on rows in a scrambled order without theta columns: output follows the input order
    rows = dataset.to_csv_text(ideal_data).splitlines()
    order = np.random.default_rng(0).permutation(len(rows) - 1)[:50] + 1
    inp = tmp_path / "in.csv"
    inp.write_text("\n".join([",".join(rows[0].split(",")[:10])] + [",".join(rows[i].split(",")[:10]) for i in order]) + "\n")
    out = tmp_path / "pred.csv"
    res = runner.invoke(app, ["predict", str(model), str(inp), "--out", str(out)])
    assert res.exit_code == 0, res.output
    lines = out.read_text().splitlines()
    assert lines[0] == "theta1,theta2" and len(lines) == 51
    got = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    want = np.degrees(models.load_model(model).predict(ideal_data.q01[order - 1]))
    assert np.allclose(got, want, rtol=0, atol=1e-9)


def test_cli_errors_are_one_line_exit_2(tmp_path) -> None:
    runner = CliRunner()
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"garbage")
    data = tmp_path / "d.csv"
    data.write_text("path,t\n")
    for args in (["predict", str(bad), str(data), "--out", str(tmp_path / "p.csv")],
                 ["identify", str(data), "--out", str(tmp_path / "m.npz")],
                 ["identify", str(data), "--out", str(tmp_path / "m.npz"), "--method", "svm"]):  # fmt: skip
        res = runner.invoke(app, args)
        assert res.exit_code == 2, (args, res.output)
        assert len(res.stderr.strip().splitlines()) == 1 and res.stderr.startswith("error:")
    assert not (tmp_path / "p.csv").exists() and not (tmp_path / "m.npz").exists()


# --------------------------------------------------------------------------- calibrated

from spm_mechanism.plants.plant import PlantErrors, plate_rotation_with  # noqa: E402

from ..modelfiles import rewrite_meta


def _plant_data(errors: PlantErrors, *, noise: float = 0.0, tick: float = 0.0, seed: int = 0) -> dataset.Dataset:
    profiles = collect.make_profiles(6, 4.0, LIMITS, seed=seed)
    world = Rotation.random(random_state=seed + 7).as_matrix()
    return identify.synthetic_data(partial(plate_rotation_with, errors), _frames(seed + 3), profiles, 4.0,
                                   rate=100.0, noise_rad=noise, quantum_rad=tick, world=world, seed=seed)  # fmt: skip


def _angle_deg(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    c = (np.einsum("...ij,...ij->...", A, B) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def test_calibrated_recovers_servo_zero_offsets_and_marker_frames() -> None:
    offsets = (math.radians(0.4), math.radians(-0.25))
    data = _plant_data(PlantErrors(servo_zero_offsets=offsets), seed=1)
    model = identify.fit_calibrated(data, identify.CalibratedConfig(params=("servo_zero_offsets",), prior=0.0))
    assert np.allclose(model.error_vector[:2], offsets, rtol=0, atol=math.radians(1e-5))
    assert np.all(model.error_vector[2:] == 0.0)
    truth = _frames(4)
    assert _angle_deg(model.frames.chassis, truth.chassis) < 1e-5
    assert _angle_deg(model.frames.plate, truth.plate) < 1e-5


def test_calibrated_recovers_the_mechanism_with_all_its_errors() -> None:
    # Several error combinations look alike (the problem has gauge directions), so
    # what is recovered is the mechanism: its forward map from servo angles to Q01.
    errors = PlantErrors.typical(seed=2)
    data = _plant_data(errors, seed=2)
    model = identify.fit_calibrated(data, identify.CalibratedConfig(prior=1e-5, max_rows=800))
    from spm_mechanism.identification import calibrate

    th = data.theta[::7]
    want = _frames(5).to_markers(plate_rotation_with(errors, th[:, 0], th[:, 1]))
    got = model.frames.to_markers(calibrate.plate_rotation(model.error_vector, th))
    assert np.max(_angle_deg(want, got)) < 2e-3
    # and its inverse: servo angles from noise-free measurements, on held-out paths too
    _, rep, _ = identify.evaluate_split(data, "calibrated", "paths", calibrated=identify.CalibratedConfig(prior=1e-5, max_rows=800))
    assert max(rep.mae_deg) < 2e-3


def test_calibrated_meets_its_target_on_noisy_quantised_data() -> None:
    # The target: under 0.1 deg MAE on held-out whole paths of the mechanism
    # with its default errors, mocap noise and 0.088 deg servo ticks.
    errors = PlantErrors.typical(seed=0)
    data = _plant_data(errors, noise=errors.mocap_noise, tick=2 * math.pi / 4096, seed=3)
    _, rep, _ = identify.evaluate_split(data, "calibrated", "paths")
    assert max(rep.mae_deg) < 0.1
    frames_only = identify.evaluate_split(data, "calibrated", "paths", calibrated=identify.CalibratedConfig(params=(), residual_degree=0))[1]
    assert sum(rep.mae_deg) < sum(frames_only.mae_deg)  # identifying the errors pays


@pytest.fixture(scope="module")
def calibrated_model() -> models.CalibratedModel:
    return identify.fit_calibrated(_plant_data(PlantErrors.typical(seed=4), seed=4))


def test_calibrated_file_round_trip_and_sign_independence(tmp_path, calibrated_model) -> None:
    data = _plant_data(PlantErrors.typical(seed=4), seed=4)
    p = models.save_model(calibrated_model, tmp_path / "c.npz")
    back = models.load_model(p)
    assert isinstance(back, models.CalibratedModel)
    assert models.model_bytes(back) == p.read_bytes()
    assert back.error_names[:22] == PlantErrors.vector_names()
    q = data.q01[:200]
    assert np.array_equal(back.predict(q), calibrated_model.predict(q))
    assert np.allclose(back.predict(-q), back.predict(q), rtol=0, atol=1e-12)
    one = np.array([back.predict_one(*row) for row in q[:10].tolist()])
    assert np.allclose(one, back.predict(q[:10]), rtol=0, atol=1e-12)


def test_the_true_mechanism_as_a_model_inverts_noise_free_data() -> None:
    errors = PlantErrors.typical(seed=6)
    data = _plant_data(errors, seed=6)
    oracle = identify.calibrated_model(_frames(9), errors, data.theta.min(axis=0), data.theta.max(axis=0))
    assert max(identify.mae_deg(oracle, data)) < 1e-3  # bilinear table, 1 deg grid


def test_mlp_predict_in_chunks_is_the_same_as_at_once(ideal_data, mlp_model, monkeypatch) -> None:
    """Regression: a long path's MLP predictions are made in chunks (its hidden layer at once would not fit)."""
    from spm_mechanism.identification import models

    q = np.concatenate([ideal_data.q01] * 3)[:1000]
    whole = mlp_model.predict(q)
    monkeypatch.setattr(models, "PREDICT_ROWS", 97)  # chunk edges inside the rows, the last one short
    assert np.allclose(mlp_model.predict(q), whole, rtol=0, atol=1e-12) and whole.shape == (len(q), 2)
