"""``spm preview`` poses the links with the general fold solver through the servo mounts (issue 11)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from laminate.layup import flexible_mid_plane
from laminate.loading import load_design
from spm_mechanism.cli import app
from spm_mechanism.cli.preview import link_motions
from spm_mechanism.pattern import default_design

runner = CliRunner()


def test_spm_preview_poses_by_the_solver_as_the_closed_form(tmp_path):
    t1, t2 = -60.0, 45.0
    out = tmp_path / "pv"
    r = runner.invoke(app, ["preview", str(t1), str(t2), "--out", str(out)])
    assert r.exit_code == 0, r.output
    folded = json.loads((out / "manifest.json").read_text())["folded"]
    assert "laminate.fold.solve" in folded["posed_by"]
    assert folded["mounts"]["servo2"]["angle_deg"] == pytest.approx(t2)
    d = load_design(default_design())
    ref = link_motions(math.radians(t1), math.radians(t2), flexible_mid_plane(d.layup))
    for body in d.bodies:
        m = np.asarray(folded["bodies"][body.name]["matrix"])
        pts = np.array([[x, y, 0.0] for x, y in body.outline.exterior.coords])
        moved = pts @ m[:3, :3].T + m[:3, 3]
        expect = pts @ ref[body.name][:3, :3].T + ref[body.name][:3, 3]
        assert np.max(np.linalg.norm(moved - expect, axis=1)) < 0.01, body.name


def test_linkage_fold_angles_have_the_sign_of_the_laminate_solver():
    from laminate.fold.graph import fold_mechanism
    from laminate.fold.solve import solve_fold
    from spm_mechanism.kinematics.linkage import fold_angles

    mech = fold_mechanism(load_design(default_design()))
    for t1, t2 in [(0.0, 0.0), (0.5, -0.3), (-1.0, 1.0), (1.2, 1.2)]:
        solved = solve_fold(mech, {"servo1": t1, "servo2": t2}, model="pin").angles
        closed = fold_angles(t1, t2)
        assert {k: float(v) for k, v in closed.items()} == pytest.approx(solved, abs=1e-9)
