"""Data set CSV + sidecar, Q01 features, splits."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from spm_mechanism import dataset
from spm_mechanism.dataset import COLUMNS, Dataset, DatasetError
from spm_mechanism.kinematics.rotations import quat_mul, quat_normalize, quat_to_matrix

quats = arrays(np.float64, 4, elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 0.1)


def _random_dataset(n: int = 50, paths: int = 3, seed: int = 0) -> Dataset:
    rng = np.random.default_rng(seed)
    return Dataset(
        np.sort(rng.integers(0, paths, n)), np.cumsum(rng.uniform(0.001, 0.01, n)),
        quat_normalize(rng.normal(size=(n, 4))), quat_normalize(rng.normal(size=(n, 4))),
        rng.uniform(-1, 1, (n, 2)), {"seed": seed, "source": "test"},
    )  # fmt: skip


@given(quats)
def test_features_do_not_depend_on_quaternion_sign(q: np.ndarray) -> None:
    assert np.array_equal(dataset.features(q), dataset.features(-q))


@given(quats, quats)
@settings(max_examples=50)
def test_features_determine_the_rotation(p: np.ndarray, q: np.ndarray) -> None:
    # Equal features <=> equal rotation: distance in features bounds distance in matrices.
    fp, fq = dataset.features(p), dataset.features(q)
    Rp, Rq = quat_to_matrix(p), quat_to_matrix(q)
    if np.allclose(fp, fq, atol=1e-12):
        assert np.allclose(Rp, Rq, atol=1e-9)
    assert np.linalg.norm(Rp - Rq) <= 8 * np.linalg.norm(fp - fq) + 1e-9


@given(quats)
def test_features_one_matches_vectorised(q: np.ndarray) -> None:
    assert np.allclose(dataset.features_one(*q.tolist()), dataset.features(q), atol=1e-15)


@given(quats, quats)
def test_relative_quaternion_is_q0_inverse_times_q1(q0: np.ndarray, q1: np.ndarray) -> None:
    q01 = dataset.relative_quaternion(q0, q1)
    assert np.allclose(quat_to_matrix(q0).T @ quat_to_matrix(q1), quat_to_matrix(q01), atol=1e-12)
    assert np.allclose(quat_to_matrix(quat_mul(quat_normalize(q0), q01)), quat_to_matrix(q1), atol=1e-12)


def test_csv_round_trip_is_exact(tmp_path) -> None:
    data = _random_dataset()
    csv_path, side = dataset.write(data, tmp_path / "d.csv")
    assert side == tmp_path / "d.csv.json"
    header = csv_path.read_text().splitlines()[0]
    assert header == ",".join(COLUMNS)
    back = dataset.read(csv_path)
    assert np.array_equal(back.path, data.path)
    assert np.array_equal(back.t, data.t)
    assert np.array_equal(back.q0, data.q0) and np.array_equal(back.q1, data.q1)
    # theta goes through degrees and back: equal to rounding.
    assert np.allclose(back.theta, data.theta, rtol=0, atol=1e-15)
    assert back.meta == data.meta
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.csv", "d.csv.json"]  # no temp files left


def test_theta_columns_optional_only_for_prediction(tmp_path) -> None:
    data = _random_dataset(10)
    p = tmp_path / "in.csv"
    lines = dataset.to_csv_text(data).splitlines()
    p.write_text("\n".join(",".join(line.split(",")[:10]) for line in lines) + "\n")
    back = dataset.read(p, require_theta=False)
    assert back.theta is None and np.array_equal(back.q1, data.q1)
    with pytest.raises(DatasetError, match="header"):
        dataset.read(p)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda rows: ["path,t,bogus"] + rows[1:], "line 1: header"),
        (lambda rows: rows[:3] + [rows[3].replace(rows[3].split(",")[4], "abc", 1)] + rows[4:], "line 4: column"),
        (lambda rows: rows[:2] + ["0,0.1,0,0,0,0,1,0,0,0,1,2"] + rows[3:], "line 3: quaternion q0 has norm"),
        (lambda rows: rows[:2] + ["0,nan,1,0,0,0,1,0,0,0,1,2"] + rows[3:], "line 3: column t"),
        (lambda rows: rows[:2] + ["0,0.1,1"] + rows[3:], "line 3: 3 fields"),
        (lambda rows: rows[:1], "no data rows"),
    ],
)
def test_bad_rows_are_named(tmp_path, edit, match) -> None:
    rows = dataset.to_csv_text(_random_dataset(10)).splitlines()
    p = tmp_path / "bad.csv"
    p.write_text("\n".join(edit(rows)) + "\n")
    with pytest.raises(DatasetError, match=match):
        dataset.read(p)


def test_missing_file_is_a_dataset_error(tmp_path) -> None:
    with pytest.raises(DatasetError, match="cannot read"):
        dataset.read(tmp_path / "nope.csv")


@given(st.integers(2, 15), st.integers(0, 1000))
@settings(max_examples=30)
def test_path_split_holds_out_whole_paths(n_paths: int, seed: int) -> None:
    data = _random_dataset(200, n_paths, seed)
    if len(data.paths) < 2:
        return
    train, test = dataset.path_split(data, 0.2, seed)
    assert np.all(train ^ test)
    assert train.any() and test.any()
    assert not set(data.path[train]) & set(data.path[test])


def test_random_split_is_80_20_and_seeded() -> None:
    data = _random_dataset(1000)
    train, test = dataset.random_split(data, 0.2, seed=3)
    assert test.sum() == 200 and np.all(train ^ test)
    assert np.array_equal(test, dataset.random_split(data, 0.2, seed=3)[1])
