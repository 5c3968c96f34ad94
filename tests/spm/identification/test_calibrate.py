"""The general-error-model calibration against a plant family it was not written for."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spm_mechanism.control import collect
from spm_mechanism.identification import calibrate, identify
from spm_mechanism.kinematics import five_bar
from spm_mechanism.plants import plant_poe
from spm_mechanism.plants.plant import PlantErrors, plate_rotation_with

LIMITS = [(-math.radians(50), math.radians(50))] * 2


def _data(plant: plant_poe.PoEPlant, paths: int = 9, seed: int = 1) -> tuple[object, object]:
    profiles = collect.make_profiles(paths, 2.5, LIMITS, seed=seed, max_velocity=math.radians(60))
    data = plant_poe.record(plant, profiles, 2.5, rate=160.0, seed=seed)
    train = data.path < paths - 2
    return data.subset(train), data.subset(~train)


def _angle_deg(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    return np.degrees(np.linalg.norm(plant_poe._log_so3(np.swapaxes(A, -1, -2) @ B), axis=-1))


def test_poe_plant_without_errors_is_the_ideal_mechanism() -> None:
    p = plant_poe.PoEPlant.family(3)
    ideal = dataclasses.replace(p, w=plant_poe._NOMINAL.copy(), q=np.zeros((5, 3)))
    th = np.random.default_rng(0).uniform(-1.0, 1.0, (200, 2))
    assert np.max(_angle_deg(ideal.geometric_plate(th), five_bar.forward(th[:, 0], th[:, 1]))) < 1e-9
    # the real one is off by a fraction of a degree, more under its payload
    geo = np.median(_angle_deg(p.geometric_plate(th), five_bar.forward(th[:, 0], th[:, 1])))
    assert 0.05 < geo < 2.0


def test_poe_payload_sags_more_with_more_mass_and_backlash_stays_in_its_play() -> None:
    p = dataclasses.replace(plant_poe.PoEPlant.family(1), backlash=np.zeros(2))
    th = np.column_stack([np.linspace(-0.6, 0.6, 100), np.linspace(0.5, -0.5, 100)])
    sag = [np.mean(_angle_deg(p.geometric_plate(th + p.zero), dataclasses.replace(p, payload_kg=m).plate_rotation(th)))
           for m in (0.0, 0.05, 0.1)]  # fmt: skip
    assert sag[0] < 1e-9 < sag[1] < sag[2]
    b = dataclasses.replace(plant_poe.PoEPlant.family(1), payload_kg=0.0, servo_compliance=0.0)
    out = b.output_angles(th) - (th + b.zero)
    assert np.all(np.abs(out) <= 0.5 * b.backlash + 1e-15) and np.ptp(out[:, 0]) > 0.4 * b.backlash[0]


@settings(max_examples=6, deadline=None)
@given(st.integers(0, 10_000))
def test_general_model_lines_match_the_first_plant_exactly(seed: int) -> None:
    e = PlantErrors.typical(seed)
    th = np.random.default_rng(seed).uniform(-1.0, 1.0, (50, 2))
    vec = np.zeros(calibrate.N_ERRORS)
    vec[:22] = e.to_vector()
    assert np.max(_angle_deg(calibrate.plate_rotation(vec, th), plate_rotation_with(e, th[:, 0], th[:, 1]))) < 1e-9


@pytest.mark.parametrize("severity", ["typical", "hard"])
def test_calibration_reaches_the_floor_on_held_out_paths_of_the_poe_plant(severity: str) -> None:
    plant = dataclasses.replace(plant_poe.PoEPlant.family(2, severity), mocap_noise=math.radians(0.02))
    train, test = _data(plant)
    model = identify.fit_calibrated(train)
    mae = identify.mae_deg(model, test)
    floor = np.degrees(np.abs(plant_poe.oracle_inverse(plant, test.q01, test.theta) - test.theta)).mean(axis=0)
    # within 10 % (plus the tick's 0.005 deg of rounding slack) of what the true mechanism gives
    assert np.all(np.asarray(mae) < 1.1 * floor + 0.005), (mae, floor)
    # and the error model is what gets it there: the marker frames alone do not
    frames_only = identify.fit_calibrated(train, identify.CalibratedConfig(params=(), residual_degree=0))
    excess = sum(identify.mae_deg(frames_only, test)) - sum(floor)
    assert excess > 0.01 and excess > 3 * (sum(mae) - sum(floor))


def test_calibration_reports_estimates_uncertainties_and_identifiability() -> None:
    plant = plant_poe.PoEPlant.family(4)
    train, _ = _data(plant, paths=6)
    model = identify.fit_calibrated(train)
    info = json.loads(json.dumps(model.info))  # JSON-ready
    params = {p["name"]: p for p in info["parameters"]}
    assert len(params) == calibrate.N_ERRORS + 6
    zero1 = params["servo_zero_offset_1_deg"]
    assert zero1["unit"] == "deg" and 0.0 < zero1["std"] < 0.3
    assert abs(zero1["value"] - math.degrees(plant.zero[0])) < 5 * zero1["std"]
    s = np.asarray(info["singular_values"])
    assert np.all(np.diff(s) <= 0) and 10 < info["identified"] < info["unknowns"] == calibrate.N_ERRORS + 6
    assert len(info["weak_directions"]) == 3 and info["weak_directions"][0]["singular_value"] <= s[0] * 1e-3


def test_compliance_basis_moves_the_servos_as_a_payload_would() -> None:
    # a payload straight above O on the plate axis, gravity along -z: no torque at home
    th = np.array([[0.0, 0.0], [0.3, -0.2]])
    b = calibrate.basis(th)
    M = np.zeros((3, 3))
    M[2, 2] = 1.0  # m along plate z, g along chassis z: (P m) x g vanishes at home
    dth = b.servo[:, 0] @ M.ravel()
    assert abs(dth[0]) < 1e-15 and abs(dth[1]) > 1e-3


@pytest.mark.parametrize("seed", [2, 5])
def test_play_terms_take_up_backlash_the_payload_holds_to_one_side(seed: int) -> None:
    plant = dataclasses.replace(plant_poe.PoEPlant.family(seed, "hard"), mocap_noise=math.radians(0.02),
                                backlash=np.radians([0.3, 0.3]))  # fmt: skip
    profiles = collect.make_profiles(7, 20.0, LIMITS, seed=seed, max_velocity=math.radians(60))
    data = plant_poe.record(plant, profiles, 20.0, rate=20.0, seed=seed)  # paths that span the workspace
    train, test = data.subset(data.path < 5), data.subset(data.path >= 5)
    with_play = identify.mae_deg(identify.fit_calibrated(train), test)
    without = identify.mae_deg(identify.fit_calibrated(train, identify.CalibratedConfig(play_terms=False)), test)
    assert sum(with_play) < sum(without) - 0.003, (with_play, without)
    # the terms are smooth signs of the fitted deflection: bounded, odd in it
    e = np.zeros(calibrate.N_ERRORS)
    e[22:40] = np.random.default_rng(seed).normal(0.0, 1e-3, 18)
    th = np.random.default_rng(seed + 1).uniform(-0.8, 0.8, (100, 2))
    t = calibrate.play_terms(th, e, np.array([1e-4, 1e-4]))
    assert np.all(np.abs(t) <= 1.0) and np.allclose(calibrate.play_terms(th, -e, np.array([1e-4, 1e-4])), -t)
