"""``spm track`` and ``spm collect`` at speed: the limit check's one line, ``--strict``, ``--retime``, ``--dynamics``."""

from __future__ import annotations

import json
import math

import pytest
from typer.testing import CliRunner

from spm_mechanism.cli import app
from spm_mechanism.identification import models

from .test_closed_loop import _ideal_model


@pytest.fixture(scope="module")
def model_file(tmp_path_factory) -> str:
    p = tmp_path_factory.mktemp("model") / "ideal.npz"
    models.save_model(_ideal_model(), p)
    return str(p)


def _track(model_file: str, *args: str) -> object:
    return CliRunner().invoke(app, ["track", "euler-sweep", "--model", model_file, "--sim", "--settle", "0", *args])


def test_track_strict_refuses_a_path_over_the_limits_before_moving(model_file: str) -> None:
    # issue 21: "spm track --duration 3 saturates the servos with no word"
    r = _track(model_file, "--duration", "3", "--strict")
    assert r.exit_code == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    from spm_mechanism.control import limits, trajectory

    c = limits.trajectory_check(trajectory.builtin_trajectory("euler-sweep", 3.0, 30.0), _ideal_model(),
                                limits.servo_limits())  # fmt: skip
    assert math.degrees(c.peak_velocity[1]) > 360 and 4.0 < c.shortest < 4.2  # what the servo is asked, what it gives
    assert f"theta2 needs {math.degrees(c.peak_velocity[1]):.0f} deg/s at t = {c.velocity_at[1]:.2f} s" in lines[0]
    assert "velocity limit of 275 deg/s" in lines[0] and "(XM430-W350 datasheet at 12 V" in lines[0]
    assert f"shortest duration within the limits is {c.shortest:.2f} s" in lines[0] and lines[0].endswith("(--strict)")


def test_track_warns_in_one_line_and_goes_on_and_retime_stays_within(model_file: str) -> None:
    r = _track(model_file, "--duration", "0.6", "--amplitude", "10")
    assert r.exit_code == 0, r.stderr
    warnings = [ln for ln in r.stderr.splitlines() if ln.startswith("warning:")]
    assert len(warnings) == 1 and "asks more than the servos give" in warnings[0] and "--retime" in warnings[0]
    out = json.loads(r.stdout)
    assert out["duration_s"] == pytest.approx(0.6) and not out["limit_check"]["ok"]
    r = _track(model_file, "--duration", "0.6", "--amplitude", "10", "--retime", "--strict")
    assert r.exit_code == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["limit_check"]["ok"] and out["duration_s"] == out["retime"]["duration_s"] > 0.6
    assert 0 < out["retime"]["peak_jerk_deg_s3"] <= out["retime"]["planned_to"]["jerk_deg_s3"] * 1.001


def test_track_dynamics_needs_a_model_with_them(model_file: str) -> None:
    r = _track(model_file, "--duration", "1", "--dynamics")
    assert r.exit_code == 2 and "has no identified dynamics" in r.stderr and "--excite" in r.stderr


def test_collect_excites_identify_fits_the_dynamics_and_track_uses_them(tmp_path) -> None:
    runner = CliRunner()
    data = tmp_path / "d.csv"
    r = runner.invoke(app, ["collect", "--sim", "--out", str(data), "--paths", "2", "--duration", "1", "--excite", "2"])
    assert r.exit_code == 0, r.stderr
    side = json.loads((tmp_path / "d.csv.json").read_text())
    assert len(side["excitation"]["t"]) > 150 and json.loads(r.stdout)["excitation_s"] == 2.0
    model = tmp_path / "m.npz"
    r = runner.invoke(app, ["identify", str(data), "--out", str(model), "--method", "calibrated", "--split", "none"])
    assert r.exit_code == 0, r.stderr
    dyn = json.loads(r.stdout)["dynamics"]
    assert dyn["identify_seconds"] > 0 and dyn["servo"]["velocity_limit_deg_s"][0] == pytest.approx(275, rel=0.1)
    r = _track(str(model), "--duration", "1", "--amplitude", "5", "--dynamics")
    assert r.exit_code == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["method"].endswith("+closed-loop+dynamics") and out["closed_loop"]["dynamics"]
    assert side["position_p_gain"] is None and dyn["position_p_gain"] is None
    # the response was identified at the servos' own gain: a run at another one is told so, and --strict refuses it
    r = _track(str(model), "--duration", "1", "--amplitude", "5", "--dynamics", "--position-p-gain", "1600", "--strict")
    assert r.exit_code == 2 and r.stdout == ""
    assert r.stderr.strip().splitlines() == [
        f"error: --dynamics: {model} has the servos' response identified at Position P Gain the servos' own, this run's "
        "is 1600: the feedforward inverts a response the servos do not have (collect --excite with the same "
        "--position-p-gain) (--strict)"]


def test_collect_strict_refuses_a_speed_cap_over_the_servos(tmp_path) -> None:
    r = CliRunner().invoke(app, ["collect", "--sim", "--out", str(tmp_path / "d.csv"), "--paths", "1", "--duration", "1",
                                 "--max-velocity", "400", "--strict"])  # fmt: skip
    assert r.exit_code == 2 and "--max-velocity 400 deg/s is over the servos' velocity limit of 275 deg/s" in r.stderr
    assert not (tmp_path / "d.csv").exists()


def test_track_mocap_phase_over_the_loop_period_is_refused_before_moving(model_file: str) -> None:
    r = _track(model_file, "--duration", "0.5", "--rate", "300", "--mocap-phase", "3.5")
    assert r.exit_code == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert lines == ["error: --mocap-phase 3.5 ms must be under the loop's period (3.33333 ms at --rate 300)"]


def test_track_phased_to_the_mocap_runs_and_reports_the_frames_age(model_file: str) -> None:
    # how fresh the frames are depends on the machine's wake-up jitter (test_mocap_phase.py holds the property on a
    # simulated clock); here the option reaches the loop and the run reports the age
    r = _track(model_file, "--duration", "0.5", "--amplitude", "5", "--rate", "300", "--mocap-phase", "0.6")
    assert r.exit_code == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["timing"]["target_hz"] == 300.0 and 0.0 <= out["frame_age_mean_ms"] < 10.0
