"""Fixtures shared by the spm tests."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from spm_mechanism.sim import VirtualServoBus


@pytest.fixture
def bus() -> Iterator[VirtualServoBus]:
    """Two emulated XM430 servos (ids 1 and 2) on a pty, stopped after the test."""
    b = VirtualServoBus(ids=(1, 2))
    b.start()
    try:
        yield b
    finally:
        b.stop()


#: Servo limits the synthetic inputs' profiles keep within (rad).
INPUT_LIMITS = [(-math.radians(55), math.radians(55))] * 2


def write_good_inputs(d: Path) -> Any:
    """A small synthetic data set (3 profiles x 2 s at 50 Hz on the ideal five-bar) as ``d/data.csv``
    and a calibrated model of it as ``d/cal.npz``: the good inputs the CLI tests start from.
    Returns the data set."""
    from spm_mechanism import dataset
    from spm_mechanism.control import collect
    from spm_mechanism.identification import identify, models
    from spm_mechanism.kinematics import five_bar

    profiles = collect.make_profiles(3, 2.0, INPUT_LIMITS, seed=1)
    data = identify.synthetic_data(five_bar.forward, models.Frames.identity(), profiles, 2.0, rate=50.0)
    dataset.write(data, d / "data.csv")
    models.save_model(identify.fit(data, "calibrated"), d / "cal.npz")
    return data
