"""``--method mlp``: the rotation-feature network, against the floor and the paper's network."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from spm_mechanism import control, dataset, identify, mlp, plant_poe
from spm_mechanism.cli import app

LIMITS = [(-math.radians(50), math.radians(50))] * 2


@pytest.fixture(scope="module")
def poe_data() -> dataset.Dataset:
    plant = dataclasses.replace(plant_poe.PoEPlant.family(5), mocap_noise=math.radians(0.02))
    profiles = control.make_profiles(8, 2.5, LIMITS, seed=3, max_velocity=math.radians(60))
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
    pa = identify.save_model(a, tmp_path / "a.npz")
    assert np.array_equal(a.W1, b.W1) and np.array_equal(a.W2, b.W2)
    back = identify.load_model(pa)
    assert isinstance(back, identify.MLPModel)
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
    assert "servo_zero_offset_1_rad" in names and all(p["std"] >= 0 for p in s["parameters"])
    assert s["identifiability"]["identified"] < s["identifiability"]["unknowns"]
    res = runner.invoke(app, ["identify", str(csv_path), "--out", str(tmp_path / "m.npz"), "--method", "mlp", "--max-iter", "300"])
    assert res.exit_code == 0, res.output
    m = identify.load_model(tmp_path / "m.npz")
    assert isinstance(m, identify.MLPModel) and m.W1.shape == (10, mlp.NetConfig().hidden)
    assert max(json.loads(res.stdout)["heldout_paths_mae_deg"].values()) < 0.15
