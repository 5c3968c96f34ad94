"""``--method mlp``: the rotation-feature network, against the floor and the paper's network."""

from __future__ import annotations

import dataclasses
import json
import math
import warnings
import zipfile

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from spm_mechanism import dataset
from spm_mechanism.cli import app
from spm_mechanism.control import collect
from spm_mechanism.identification import identify, mlp, models
from spm_mechanism.kinematics import five_bar
from spm_mechanism.plants import plant_poe

from ..modelfiles import rewrite_meta

LIMITS = [(-math.radians(50), math.radians(50))] * 2


@pytest.fixture(scope="module")
def poe_data() -> dataset.Dataset:
    plant = dataclasses.replace(plant_poe.PoEPlant.family(5), mocap_noise=math.radians(0.02))
    profiles = collect.make_profiles(8, 2.5, LIMITS, seed=3, max_velocity=math.radians(60))
    return plant_poe.record(plant, profiles, 2.5, rate=120.0, seed=3)


def test_mlp_beats_the_paper_network_on_held_out_paths(poe_data) -> None:
    cfg = mlp.NetConfig(hidden=24, max_iter=600)
    model, rep, _ = identify.evaluate_split(poe_data, "mlp", "paths", net=cfg)
    _, paper, _ = identify.evaluate_split(poe_data, "paper-mlp", "paths", mlp=identify.MLPConfig(hidden=128, max_iter=100))
    assert max(rep.mae_deg) < 0.15 and sum(rep.mae_deg) < sum(paper.mae_deg) / 3
    assert model.W1.shape == (10, 24) and model.info["solver"] == "L-BFGS-B" and model.info["best_iteration"] > 0


def test_mlp_is_reproducible_and_loads_as_the_paper_model_file(tmp_path, poe_data) -> None:
    cfg = mlp.NetConfig(hidden=8, max_iter=60)
    a = identify.fit(poe_data, "mlp", net=cfg)
    b = identify.fit(poe_data, "mlp", net=cfg)
    pa = models.save_model(a, tmp_path / "a.npz")
    assert np.array_equal(a.W1, b.W1) and np.array_equal(a.W2, b.W2)
    back = models.load_model(pa)
    assert isinstance(back, models.MLPModel)
    q = poe_data.q01[:100]
    assert np.allclose(back.predict(q), a.predict(q), rtol=0, atol=1e-12)
    one = np.array([back.predict_one(*row) for row in q[:5].tolist()])
    assert np.allclose(one, back.predict(q[:5]), rtol=0, atol=1e-9)
    assert a.info["best_iteration"] == b.info["best_iteration"]  # the same run (only its timing differs)


def test_cli_identify_reports_heldout_mae_parameters_and_time(tmp_path, poe_data) -> None:
    runner = CliRunner()
    csv_path, _ = dataset.write(poe_data, tmp_path / "d.csv")
    res = runner.invoke(app, ["identify", str(csv_path), "--out", str(tmp_path / "c.npz"), "--method", "calibrated"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.stdout)
    assert [r["split"] for r in s["splits"]] == ["paths"]  # one fit by default
    assert max(s["heldout_paths_mae_deg"].values()) < 0.1 and s["train_seconds"] > 0
    names = {p["name"] for p in s["parameters"]}
    assert "servo_zero_offset_1_deg" in names and all(p["std"] >= 0 for p in s["parameters"])
    # each figure is named in the unit it is given in, and the run has one training time
    assert all(p["name"].endswith("_" + p["unit"]) for p in s["parameters"])
    assert s["train_seconds"] == s["splits"][0]["train_seconds"]
    assert s["identifiability"]["identified"] < s["identifiability"]["unknowns"]
    res = runner.invoke(app, ["identify", str(csv_path), "--out", str(tmp_path / "m.npz"), "--method", "mlp", "--max-iter", "300"])
    assert res.exit_code == 0, res.output
    m = models.load_model(tmp_path / "m.npz")
    assert isinstance(m, models.MLPModel) and m.W1.shape == (10, mlp.NetConfig().hidden)
    assert max(json.loads(res.stdout)["heldout_paths_mae_deg"].values()) < 0.15


def _families_data(seed: int, severity: str) -> tuple[plant_poe.PoEPlant, dataset.Dataset, dataset.Dataset]:
    """``spm collect``-shaped data (paths long enough to span the workspace), last 2 paths held out."""
    plant = dataclasses.replace(plant_poe.PoEPlant.family(seed, severity), mocap_noise=math.radians(0.02))
    profiles = collect.make_profiles(7, 20.0, LIMITS, seed=seed, max_velocity=math.radians(60))
    data = plant_poe.record(plant, profiles, 20.0, rate=20.0, seed=seed)
    train = data.path < 5
    return plant, data.subset(train), data.subset(~train)


@pytest.mark.parametrize(("seed", "severity"), [(1, "typical"), (2, "hard"), (3, "hard")])
def test_mlp_on_the_ideal_inverse_reaches_the_floor_on_held_out_paths(seed: int, severity: str) -> None:
    plant, train, test = _families_data(seed, severity)
    model = identify.fit(train, "mlp", net=mlp.NetConfig(hidden=16))
    assert model.base == "ideal-inverse" and model.info["base"] == "ideal-inverse"
    mae = np.asarray(identify.mae_deg(model, test))
    floor = np.degrees(np.abs(plant_poe.oracle_inverse(plant, test.q01, test.theta) - test.theta)).mean(axis=0)
    # within 15 % (plus the tick's 0.005 deg of rounding slack) of what the true mechanism gives
    assert np.all(mae < 1.15 * floor + 0.005), (mae, floor)
    # the base is what gets it there: the same network on the angles themselves does worse
    bare = identify.fit(train, "mlp", net=mlp.NetConfig(hidden=16, base="none"))
    assert bare.base == "none" and sum(identify.mae_deg(bare, test)) > sum(mae)


def test_mlp_model_files_keep_version_1_unless_they_need_the_base(tmp_path, poe_data) -> None:
    with_base = identify.fit(poe_data, "mlp", net=mlp.NetConfig(hidden=6, max_iter=30))
    bare = identify.fit(poe_data, "mlp", net=mlp.NetConfig(hidden=6, max_iter=30, base="none"))
    q = poe_data.q01[:50]
    for model, version in ((with_base, 2), (bare, 1)):
        path = models.save_model(model, tmp_path / f"{model.base}.npz")
        with zipfile.ZipFile(path) as zf:
            meta = json.loads(zf.read("meta.json"))
        assert meta["version"] == version and meta.get("base", "none") == model.base
        back = models.load_model(path)
        assert back.base == model.base and np.allclose(back.predict(q), model.predict(q), rtol=0, atol=1e-12)
        one = np.array([back.predict_one(*row) for row in q[:5].tolist()])
        assert np.allclose(one, back.predict(q[:5]), rtol=0, atol=1e-9)
    # the base changes the prediction by the ideal inverse: dropping it from a file is caught, not ignored
    raw = (tmp_path / "ideal-inverse.npz").read_bytes()
    for edit, want in ((lambda m: m.update(version=1), "base 'ideal-inverse' in a version 1"),
                       (lambda m: m.update(base="calibrated"), "base 'calibrated'")):  # fmt: skip
        (tmp_path / "bad.npz").write_bytes(rewrite_meta(raw, edit))
        with pytest.raises(models.ModelError, match=want):
            models.load_model(tmp_path / "bad.npz")


def test_mlp_outside_the_working_branch_learns_the_angles_themselves() -> None:
    wide = [(-math.radians(100), math.radians(100))] * 2
    profiles = collect.make_profiles(6, 4.0, wide, seed=0, max_velocity=math.radians(720))
    data = identify.synthetic_data(five_bar.forward, models.Frames.identity(), profiles, 4.0, rate=50.0)
    assert np.any(np.abs(data.theta) > math.pi / 2)
    model = identify.fit(data, "mlp", net=mlp.NetConfig(hidden=8, max_iter=50))
    assert model.base == "none" and model.info["base"] == "none"




def _random_net(inputs: str, hidden: int, seed: int) -> models.MLPModel:
    rng = np.random.default_rng(seed)
    n = 4 if inputs == "quaternion" else 10
    return models.MLPModel(rng.normal(size=(n, hidden)), rng.normal(size=hidden), rng.normal(size=(hidden, 2)),
                           rng.normal(size=2), models.Frames.identity(), inputs=inputs)  # fmt: skip


def test_paper_mlp_reads_the_relative_quaternion_unscaled(poe_data) -> None:
    from sklearn.neural_network import MLPRegressor

    cfg = identify.MLPConfig(hidden=16, max_iter=20)
    model = identify.fit(poe_data, "paper-mlp", mlp=cfg)
    assert model.inputs == "quaternion" and model.base == "none" and model.W1.shape == (4, 16)
    # the paper's network on Q01 itself (w >= 0), no standardisation: the same weights as sklearn alone
    reg = MLPRegressor(hidden_layer_sizes=(16,), activation="tanh", solver="adam", tol=cfg.tol, max_iter=20, random_state=cfg.seed)
    q = np.where(poe_data.q01[:, :1] < 0, -poe_data.q01, poe_data.q01)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reg.fit(q, np.degrees(poe_data.theta))
    assert np.array_equal(model.W1, reg.coefs_[0]) and np.array_equal(model.b1, reg.intercepts_[0])
    assert np.allclose(np.degrees(model.predict(poe_data.q01[:50])), reg.predict(q[:50]), rtol=0, atol=1e-9)


def test_quaternion_input_model_files_round_trip_and_are_checked(tmp_path) -> None:
    model = _random_net("quaternion", 7, 0)
    path = models.save_model(model, tmp_path / "q.npz")
    with zipfile.ZipFile(path) as zf:
        meta = json.loads(zf.read("meta.json"))
    assert meta["version"] == 2 and meta["inputs"] == "quaternion" and "base" not in meta
    back = models.load_model(path)
    assert back.inputs == "quaternion" and models.model_bytes(back) == path.read_bytes()
    q = np.random.default_rng(1).normal(size=(40, 4))
    assert np.array_equal(back.predict(q), model.predict(q))
    raw = path.read_bytes()
    for edit, want in ((lambda m: m.update(inputs="pixels"), "inputs 'pixels' in a version 2 mlp model, expected one of"),
                       (lambda m: m.update(version=1), "inputs 'quaternion' in a version 1"),
                       (lambda m: m.pop("inputs"), "features 'quat-w-nonneg-v1', expected 'quat-outer-upper-v1'"),
                       (lambda m: m.update(features=models.FEATURES_ID), "features 'quat-outer-upper-v1', expected")):  # fmt: skip
        (tmp_path / "bad.npz").write_bytes(rewrite_meta(raw, edit))
        with pytest.raises(models.ModelError, match=want) as err:
            models.load_model(tmp_path / "bad.npz")
        assert "\n" not in str(err.value)


def test_version_1_mlp_files_still_mean_rotation_features(tmp_path) -> None:
    model = _random_net("rotation-features", 5, 2)
    path = models.save_model(model, tmp_path / "old.npz")
    with zipfile.ZipFile(path) as zf:
        meta = json.loads(zf.read("meta.json"))
    assert meta["version"] == 1 and "inputs" not in meta and meta["features"] == models.FEATURES_ID
    back = models.load_model(path)
    q = np.random.default_rng(3).normal(size=(30, 4))
    old = np.radians(np.tanh(dataset.features(q) @ model.W1 + model.b1) @ model.W2 + model.b2)  # the version-1 formula
    assert back.inputs == "rotation-features" and np.array_equal(back.predict(q), old)


_coord = st.floats(-1.0, 1.0, allow_nan=False)


@given(st.lists(st.tuples(_coord, _coord, _coord, _coord).filter(lambda c: sum(v * v for v in c) > 1e-4), min_size=1, max_size=8),
       st.sampled_from(models.MLP_INPUTS))  # fmt: skip
@settings(max_examples=60, deadline=None)
def test_predict_one_equals_predict_for_either_input(rows, inputs) -> None:
    model = _random_net(inputs, 6, 4)
    q = np.array(rows)
    one = np.array([model.predict_one(*r) for r in rows])
    assert np.allclose(one, model.predict(q), rtol=0, atol=1e-12)
    # q and -q are one rotation: the sign fix makes them one input
    assert np.allclose(model.predict(-q[q[:, 0] != 0]), model.predict(q[q[:, 0] != 0]), rtol=0, atol=1e-12)
