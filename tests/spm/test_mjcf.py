"""`spm export-mjcf`: the SPM in MuJoCo closes its loop, poses its links as the kinematics, and its
servos drive the plate to `spm fk`'s orientation."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import laminate
from laminate.io.mjcf import hinge_angles, write_mjcf
from laminate.layup import flexible_mid_plane
from spm_mechanism.kinematics import five_bar
from spm_mechanism.kinematics.linkage import link_motions
from spm_mechanism.mjcf import XM430_KP, XM430_STALL_TORQUE, spm_model

mujoco = pytest.importorskip("mujoco")

DESIGN = Path(__file__).resolve().parents[2] / "designs" / "spm.py"


@pytest.fixture(scope="module")
def spm(tmp_path_factory):
    b = laminate.build(laminate.load_design(DESIGN))
    model = spm_model(b)
    path = write_mjcf(model, tmp_path_factory.mktemp("spm") / "spm.xml")
    return b, model, mujoco.MjModel.from_xml_path(str(path)), path


def workspace_poses(n: int, limit_deg: float = 75.0, seed: int = 7) -> np.ndarray:
    return np.radians(np.random.default_rng(seed).uniform(-limit_deg, limit_deg, (n, 2)))


def plate_rotation(m, data, mid: float) -> np.ndarray:
    """The plate's rotation in the kinematics' body frame (its flat frame mapped by the zero pose)."""
    home = link_motions(0.0, 0.0, mid)["plate"][:3, :3]
    return data.xmat[m.body("plate").id].reshape(3, 3) @ home.T


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(a.T @ b) - 1.0) / 2.0))))


def test_model_has_the_servos_the_plate_and_one_loop(spm):
    b, model, m, path = spm
    assert {m.body(i).name for i in range(1, m.nbody)} == {"crank1", "coupler", "plate", "crank2"}
    assert {m.actuator(i).name for i in range(m.nu)} == {"servo1", "servo2"}
    for k, axis in (("servo1", [1, 0, 0]), ("servo2", [0, 1, 0])):
        a = m.actuator(k)
        assert m.joint(m.actuator_trnid[a.id][0]).name == k
        assert m.actuator_gainprm[a.id][0] == pytest.approx(XM430_KP)
        assert m.actuator_forcerange[a.id] == pytest.approx([-XM430_STALL_TORQUE, XM430_STALL_TORQUE])
        data = mujoco.MjData(m)
        mujoco.mj_forward(m, data)
        assert data.xaxis[m.joint(k).id] == pytest.approx(axis, abs=1e-12)  # world axis of the servo
        assert data.xanchor[m.joint(k).id] == pytest.approx([0, 0, 0], abs=1e-12)  # through O
    assert len(model.closures) == 1 and m.neq == 2
    assert "XM430" in model.xml.decode()
    import xml.etree.ElementTree as ET

    ET.fromstring(model.xml)  # well-formed for every XML reader, not only MuJoCo's ("--" in a comment is not)


def test_preview_poses_close_the_loop_and_match_the_kinematics(spm):
    b, model, m, path = spm
    mid = flexible_mid_plane(b.design.layup)
    data = mujoco.MjData(m)
    corners = np.array([[x, y, z] for x in (-45, 45) for y in (-45, 45) for z in (0, 3)], dtype=float)
    for t1, t2 in workspace_poses(40):
        want = link_motions(t1, t2, mid)
        angles = {**hinge_angles(b, want), "servo1": t1, "servo2": t2}
        for j in model.joints:
            data.qpos[m.joint(j).qposadr[0]] = angles[j]
        mujoco.mj_forward(m, data)
        for i in range(m.neq):  # the closing hinge line coincides in both links
            gap = np.linalg.norm(data.site_xpos[m.eq_obj1id[i]] - data.site_xpos[m.eq_obj2id[i]]) * 1e3
            assert gap < 0.01
        for body, t in want.items():
            k = m.body(body).id
            ours = corners @ data.xmat[k].reshape(3, 3).T + data.xpos[k] * 1e3
            assert np.max(np.linalg.norm(ours - (corners @ t[:3, :3].T + t[:3, 3]), axis=1)) < 0.01
        assert angle_deg(plate_rotation(m, data, mid), five_bar.forward(t1, t2)) < 1e-4  # acos resolves ~1e-6 deg
        site = m.site("plate_frame").id
        assert np.allclose(data.site_xmat[site].reshape(3, 3), five_bar.forward(t1, t2), atol=1e-9)
        assert np.allclose(data.site_xpos[site], 0.0, atol=1e-12)  # at O


def settle(m, ctrl, seconds=1.5):
    """Command servo1, servo2 to ``ctrl`` (rad) and step ``seconds``; a <pid> actuator has a
    second control, the target velocity, left at 0."""
    data = mujoco.MjData(m)
    for name, target in zip(("servo1", "servo2"), ctrl):
        data.ctrl[m.actuator_ctrladr[m.actuator(name).id]] = target
    for _ in range(int(seconds / m.opt.timestep)):
        mujoco.mj_step(m, data)
    return data


def test_servos_drive_the_plate_to_spm_fk(spm):
    """Unloaded (no gravity, no hinge springs) the servos reach their command and the plate
    settles to `spm fk` of it; loaded, the plate is `spm fk` of the angles the servos hold,
    which droop from the command by at most the load over the XM430's stiffness."""
    b, model, m, path = spm
    mid = flexible_mid_plane(b.design.layup)
    free = mujoco.MjModel.from_xml_path(str(path))
    free.opt.gravity[:] = 0.0
    free.jnt_stiffness[:] = 0.0
    s1, s2 = m.joint("servo1").qposadr[0], m.joint("servo2").qposadr[0]
    for t1, t2 in workspace_poses(20, seed=11):
        data = settle(free, [t1, t2])
        assert np.max(np.abs(data.qvel)) < 1e-4
        assert angle_deg(plate_rotation(free, data, mid), five_bar.forward(t1, t2)) < 0.1
        data = settle(m, [t1, t2])
        held = data.qpos[s1], data.qpos[s2]
        assert angle_deg(plate_rotation(m, data, mid), five_bar.forward(*held)) < 0.1
        torque = np.abs(data.actuator_force).max()
        assert abs(held[0] - t1) <= torque / XM430_KP + 1e-4 and abs(held[1] - t2) <= torque / XM430_KP + 1e-4
        assert np.max(np.abs([held[0] - t1, held[1] - t2])) < math.radians(1.0)


def test_cli_export_mjcf(tmp_path):
    from spm_mechanism.cli import app

    r = CliRunner().invoke(app, ["export-mjcf", "--out", str(tmp_path / "x.xml"), "--position-i-gain", "20000"])
    assert r.exit_code == 2 and "position I gain 20000 is outside the XM430's 0..16383" in r.output


def test_cli_export_mjcf_writes_a_model_mujoco_loads(tmp_path):
    from spm_mechanism.cli import app

    out = tmp_path / "sim" / "spm.xml"
    r = CliRunner().invoke(app, ["export-mjcf", "--out", str(out)])
    assert r.exit_code == 0, r.output
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.nu == 2 and m.body("plate").id > 0
    r = CliRunner().invoke(app, ["export-mjcf", "--out", str(tmp_path / "sim2" / "spm.xml"), "-p", "alpha_3=5"])
    assert r.exit_code == 2 and "alpha_3" in r.output and not (tmp_path / "sim2" / "spm.xml").exists()


def test_with_integral_action_the_loaded_plate_settles_to_spm_fk(tmp_path):
    """Position I Gain 1000 (a <pid> actuator): gravity and the hinge springs loaded, the servos
    still reach their command, and the plate settles within 0.1 deg of `spm fk` of it."""
    b = laminate.build(laminate.load_design(DESIGN))
    model = spm_model(b, position_i_gain=1000)
    assert b"<pid " in model.xml and b"Position I Gain 1000" in model.xml
    m = mujoco.MjModel.from_xml_path(str(write_mjcf(model, tmp_path / "spm.xml")))
    assert m.na == 2  # one integrator state per servo
    mid = flexible_mid_plane(b.design.layup)
    for t1, t2 in workspace_poses(20, seed=11):
        data = settle(m, [t1, t2], seconds=3.0)
        assert angle_deg(plate_rotation(m, data, mid), five_bar.forward(t1, t2)) < 0.1
        assert np.max(np.abs(data.qvel)) < 1e-3
