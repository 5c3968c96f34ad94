"""Figures and the ``spm reproduce`` report (matplotlib, Agg, imported lazily).

Nothing here is needed to identify or control the mechanism; it only draws and
writes what :mod:`spm_mechanism.identification` and :mod:`spm_mechanism.control` computed.
May import speed, control, identification, sim, hardware, kinematics, dataset and files.
"""

from __future__ import annotations

import contextlib
import math
import os
import platform
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from spm_mechanism import speed
from spm_mechanism.control.tracking import VIRTUAL_POINT_MM, TrackResult
from spm_mechanism.control.trajectory import euler
from spm_mechanism.dataset import Dataset
from spm_mechanism.files import json_text, output_folder, read_text, save_figure, write_new

#: The paper's figures (section "Experimental Identification & Open-loop Control").
PAPER = {
    "rows": 107_000,
    "paths": 11,
    "mlp_mae_deg": (0.61, 0.42),
    "mlp_train_s": 300.0,
    "predict_ms": 0.5,
    "loop_hz": 200.0,
    # The paper names them phi, psi, theta without a convention; listed in its order.
    "euler_mae_deg": (0.24, 1.06, 1.96),
}


def every_nth(n: int) -> str:
    """``"every row"`` style wording with English ordinals.

    >>> [every_nth(n) for n in (1, 2, 3, 4, 11, 12, 13, 21, 22, 23, 101, 111)]  # doctest: +NORMALIZE_WHITESPACE
    ['every', 'every 2nd', 'every 3rd', 'every 4th', 'every 11th', 'every 12th', 'every 13th', 'every 21st',
     'every 22nd', 'every 23rd', 'every 101st', 'every 111th']
    """
    if n == 1:
        return "every"
    suffix = "th" if n % 100 in (11, 12, 13) else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"every {n}{suffix}"


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_prediction(model: Any, data: Dataset, path: str | Path, *, title: str = "", samples: int = 600,
                    force: bool = False, option: str = "--out") -> Path:
    """Predicted against measured servo angles for a stretch of test data (the paper's figure).

    Left: ``samples`` test rows spread evenly over the test set in time order
    (path by path), measured and predicted; right: the error against the
    measured angle for every row.  An existing ``path`` is replaced only when it is a
    figure of spm's, or ``force``.
    """
    plt = _pyplot()
    assert data.theta is not None
    order = np.lexsort((data.t, data.path))
    meas = np.degrees(data.theta[order])
    pred = np.degrees(model.predict(data.q01[order]))
    show = np.unique(np.linspace(0, len(meas) - 1, min(samples, len(meas))).round().astype(int))
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), gridspec_kw={"width_ratios": [2.2, 1]})
    for i in range(2):
        ax = axes[i, 0]
        ax.plot(meas[show, i], "k-", lw=1.6, label="measured")
        ax.plot(pred[show, i], "r--", lw=1.2, label="predicted")
        mae = float(np.mean(np.abs(pred[:, i] - meas[:, i])))
        ax.set_ylabel(f"theta{i + 1} (deg)")
        ax.set_title(f"theta{i + 1}: MAE {mae:.3f} deg over {len(meas)} test rows", fontsize=10)
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
        sc = axes[i, 1]
        sc.plot(meas[:, i], pred[:, i] - meas[:, i], ".", ms=1.5, alpha=0.5)
        sc.axhline(0.0, color="k", lw=0.8)
        sc.set_xlabel(f"measured theta{i + 1} (deg)")
        sc.set_ylabel("predicted - measured (deg)")
        sc.grid(alpha=0.3)
    axes[1, 0].set_xlabel(f"{every_nth(max(1, len(meas) // len(show)))} test row, in time order")
    fig.suptitle(title or f"{model.method}: prediction on test data")
    p = Path(path)
    try:
        save_figure(fig, p, force=force, option=option)
    finally:
        plt.close(fig)
    return p


def plot_track(res: TrackResult, euler_png: str | Path, point_png: str | Path) -> tuple[Path, Path]:
    """Desired against actual Euler angles over time, and the virtual end-effector point."""
    plt = _pyplot()
    ok = ~np.isnan(res.actual[:, 0, 0])
    ed = np.degrees(euler(res.desired))
    ea = np.full_like(ed, np.nan)
    ea[ok] = np.degrees(euler(res.actual[ok]))
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for i, name in enumerate(("roll", "pitch", "yaw")):
        ax = axes[i]
        ax.plot(res.t, ed[:, i], "k-", lw=1.6, label="desired")
        ax.plot(res.t, ea[:, i], "r--", lw=1.1, label="actual")
        mae = float(np.nanmean(np.abs(ea[:, i] - ed[:, i])))
        ax.set_ylabel(f"{name} (deg)")
        ax.set_title(f"{name}: MAE {mae:.3f} deg", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(f"open-loop tracking, {res.trajectory}, model {res.method} (z-y'-x'' Euler angles)")
    p1 = Path(euler_png)
    save_figure(fig, p1)
    plt.close(fig)

    fig = plt.figure(figsize=(6.5, 6))
    ax = fig.add_subplot(projection="3d")
    pd = VIRTUAL_POINT_MM * res.desired[:, :, 2]
    pa = VIRTUAL_POINT_MM * res.actual[ok][:, :, 2]
    ax.plot(pd[:, 0], pd[:, 1], pd[:, 2], "k-", lw=1.6, label="desired")
    ax.plot(pa[:, 0], pa[:, 1], pa[:, 2], "r--", lw=1.0, label="actual")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.set_title(f"virtual end-effector, {VIRTUAL_POINT_MM:.0f} mm along the plate z axis", fontsize=9)
    ax.legend(fontsize=8)
    p2 = Path(point_png)
    save_figure(fig, p2)
    plt.close(fig)
    return p1, p2


def track_csv_text(res: TrackResult) -> str:
    """One row per cycle: time, desired and actual Euler angles (deg), goals and servo angles (deg)."""
    ed = np.degrees(euler(res.desired))
    ok = ~np.isnan(res.actual[:, 0, 0])
    ea = np.full_like(ed, np.nan)
    ea[ok] = np.degrees(euler(res.actual[ok]))
    cols = ["t", "roll_d", "pitch_d", "yaw_d", "roll", "pitch", "yaw", "goal1", "goal2", "theta1", "theta2",
            "projected", "work_ms"]  # fmt: skip
    lines = [",".join(cols)]
    g, s = np.degrees(res.goal), np.degrees(res.servo)
    for i in range(len(res.t)):
        vals = [res.t[i], *ed[i], *ea[i], *g[i], *s[i]]
        lines.append(",".join(f"{v:.6f}" for v in vals) + f",{int(res.projected[i])},{res.work[i] * 1e3:.4f}")
    return "\n".join(lines) + "\n"


#: The kinds of output folder ``spm track --out`` and ``spm reproduce --out`` write (their manifests say so).
TRACK_KIND = "spm track"
REPRODUCE_KIND = "spm reproduce"


def write_track(res: TrackResult, out: str | Path) -> Path:
    """``OUT/track.csv``, ``OUT/track.json``, the two plots and ``manifest.json``, written whole.

    An existing ``OUT`` is replaced only when it is an earlier ``spm track`` output.
    """
    out = Path(out)
    with output_folder(out, TRACK_KIND, {"trajectory": res.trajectory, "method": res.method}) as tmp:
        write_new(tmp, "track.csv", track_csv_text(res).encode())
        write_new(tmp, "track.json", (json_text(res.stats(), indent=2) + "\n").encode())
        plot_track(res, tmp / "euler.png", tmp / "virtual_point.png")
    return out


def predict_latency_us(model: Any, q: np.ndarray, repeats: int = 5, n: int = 500) -> float:
    """Median over ``repeats`` of the mean time of one ``predict_one`` call, microseconds."""
    w, x, y, z = (float(v) for v in q)
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            model.predict_one(w, x, y, z)
        runs.append((time.perf_counter() - t0) / n * 1e6)
    return float(np.median(runs))


def reproduce(
    out: str | Path,
    *,
    paths: int = 11,
    duration: float = 30.0,
    hidden: int = 2700,
    track_duration: float = 20.0,
    track_amplitude: float = 30.0,
    seed: int = 0,
    sim_seed: int = 0,
    progress_factory: Callable[[], Any] | None = None,
    speed_durations: Sequence[float] = speed.DURATIONS,
) -> Path:
    """Collect, identify with both methods, track, and write ``OUT/report.md`` with its figures.

    The speed table (:mod:`spm_mechanism.speed`) runs the Euler sweep in each of
    ``speed_durations`` (s) with each loop under the unseen payload, from a 4 s excitation
    run collected after the paths.
    """
    from spm_mechanism import dataset, sim as simmod
    from spm_mechanism.control import collect, tracking, trajectory
    from spm_mechanism.hardware.mocap import NatNetClient
    from spm_mechanism.hardware.servo import ServoPair
    from spm_mechanism.identification import identify
    from spm_mechanism.identification.models import Frames, save_model

    out = Path(out)
    bar_cm = progress_factory() if progress_factory is not None else contextlib.nullcontext(None)
    results: dict[str, Any] = {}
    with output_folder(out, REPRODUCE_KIND, {"seed": seed, "sim_seed": sim_seed}) as tmp, bar_cm as bar:

        def task(desc: str, total: float | None) -> Callable[..., None]:
            if bar is None:
                return lambda *a, **k: None
            tid = bar.add_task(desc, total=total)
            return lambda **k: bar.update(tid, **k)

        # 1. collect
        upd = task("collect", paths * duration)
        with simmod.start(seed=sim_seed) as handle, ServoPair(handle.port, limits=speed.full_speed_limits()) as servos, \
                NatNetClient(handle.mocap_address) as mc:  # fmt: skip
            lim = servos.limits
            r = math.radians(60.0)
            limits = [(max(lim.lower[i], -r), min(lim.upper[i], r)) for i in range(2)]
            profiles = collect.make_profiles(paths, duration, limits, seed=seed, max_velocity=math.radians(60.0))
            meta = {"source": "sim", "seed": seed, "sim_seed": sim_seed, "mocap_rate_hz": getattr(handle, "mocap_rate", None)}
            t0 = time.perf_counter()
            data = collect.collect(servos, mc, profiles, duration, max_velocity=math.radians(60.0), meta=meta,
                                   on_progress=lambda k, tp: upd(completed=k * duration + tp,
                                                                 description=f"collect path {k + 1}/{paths}"))  # fmt: skip
            results["collect_s"] = time.perf_counter() - t0
            data.meta["excitation"] = collect.excite(servos, 4.0, limits)
            from spm_mechanism.kinematics.rotations import quat_to_matrix

            truth_frames = Frames(quat_to_matrix(handle.truth["q_chassis_marker"]),
                                  quat_to_matrix(handle.truth["q_plate_marker"]))  # fmt: skip
            truth_errors = handle.plant.errors
        dataset.write(data, tmp / "data.csv")
        results["rows"] = len(data)

        # 2. identify
        cfgs = {"mlp": identify.MLPConfig(hidden=hidden, seed=seed), "calibrated": identify.CalibratedConfig(seed=seed)}
        models: dict[str, Any] = {}
        test_masks: dict[str, Any] = {}
        for method in ("mlp", "calibrated"):
            for split in ("random", "paths"):
                # No total: the MLP stops when its loss settles, long before max_iter, so a
                # fraction of max_iter (and the ETA from it) would mislead.
                upd = task(f"identify {method} ({split})", None)

                def cb(stage: str, k: int, n: int, upd: Callable[..., None] = upd, m: str = method, s: str = split) -> None:
                    upd(description=f"identify {m} ({s}): {stage} {k if n else ''}")

                fit_method = "paper-mlp" if method == "mlp" else method  # the report's mlp is the paper's
                model, rep, test = identify.evaluate_split(
                    data, fit_method, split, seed=seed, progress=cb, mlp=cfgs["mlp"], calibrated=cfgs["calibrated"]
                )
                upd(completed=1, total=1)
                results[f"{method}_{split}"] = rep.to_json()
                test_masks[split] = test
                if split == "random":
                    models[method] = model
                    save_model(model, tmp / f"model_{method}.npz")
                    plot_prediction(model, data.subset(test), tmp / f"prediction_{method}.png",
                                    title=f"{method}: random 80/20 split, test rows")  # fmt: skip
                else:
                    plot_prediction(model, data.subset(test), tmp / f"prediction_{method}_paths.png",
                                    title=f"{method}: held-out paths {list(rep.test_paths)}")  # fmt: skip
            results[f"{method}_predict_us"] = predict_latency_us(models[method], data.q01[0])

        # The hidden mechanism itself, as a model: the floor that mocap noise and servo ticks set.
        oracle = identify.calibrated_model(truth_frames, truth_errors, data.theta.min(axis=0), data.theta.max(axis=0))
        for split, mask in test_masks.items():
            m1, m2 = identify.mae_deg(oracle, data.subset(mask))
            results[f"oracle_{split}"] = {"mae_deg": {"theta1": m1, "theta2": m2}}

        # 3. track: the paper's open loop with each model, then ours with the lag made up
        lag = 0.0
        first_cal = None  # the calibrated Euler-sweep run, from which the lookahead run takes its lag
        results["machine"] = machine_description()
        for label, method in (("mlp", "mlp"), ("calibrated", "calibrated"), ("calibrated-lookahead", "calibrated"),
                              ("calibrated-closed-loop", "calibrated")):  # fmt: skip
            if label == "calibrated-lookahead":
                lag = tracking.estimate_lag(first_cal)
                results["lookahead_ms"] = lag * 1e3
            for name in ("euler-sweep", "normal-circle"):
                traj = trajectory.builtin_trajectory(name, track_duration, track_amplitude)
                upd = task(f"track {name} ({label})", traj.duration)
                with simmod.start(seed=sim_seed) as handle, ServoPair(handle.port) as servos, NatNetClient(handle.mocap_address) as mc:
                    lim = servos.limits
                    limits = [(lim.lower[i], lim.upper[i]) for i in range(2)]
                    if label == "calibrated-closed-loop":
                        from spm_mechanism.control import closed_loop

                        res = closed_loop.track_closed(servos, mc, models[method], traj, rate=200.0, settle=1.0,
                                                       limits=limits, lookahead=lag,
                                                       on_progress=lambda tc: upd(completed=tc))  # fmt: skip
                    else:
                        res = tracking.track(servos, mc, models[method], traj, rate=200.0, settle=1.0, limits=limits,
                                             lookahead=lag if label == "calibrated-lookahead" else 0.0,
                                             on_progress=lambda tc: upd(completed=tc))  # fmt: skip
                if label == "calibrated" and name == "euler-sweep":
                    first_cal = res
                results[f"track_{label}_{name}"] = res.stats()
                plot_track(res, tmp / f"track_{label}_{name}_euler.png", tmp / f"track_{label}_{name}_point.png")
                write_new(tmp, f"track_{label}_{name}.csv", track_csv_text(res).encode())

        # 4. the speed table: the dynamics from the excitation run, then each loop at each duration
        from spm_mechanism.identification import dynamics

        dyn = dynamics.identify(data, models["calibrated"])
        results["dynamics"] = dyn.to_json()
        upd = task("speed table", None)
        runs = speed.speed_table(models["calibrated"], dyn, speed_durations, sim_seed=sim_seed, rate=speed.RATE,
                                 mocap_phase=tracking.MOCAP_PHASE,
                                 on_run=lambda r: upd(description=f"speed table: {r.loop} {r.duration:g} s"))  # fmt: skip
        results["speed"] = [r.to_json() for r in runs]
        results["speed_md"] = speed.table_md(runs)
        results["config"] = {"paths": paths, "duration": duration, "hidden": hidden, "track_duration": track_duration,
                             "track_amplitude": track_amplitude, "sim_seed": sim_seed, "seed": seed}  # fmt: skip
        write_new(tmp, "results.json", (json_text(results, indent=2) + "\n").encode())
        write_new(tmp, "report.md", _report_md(results, paths=paths, duration=duration, hidden=hidden,
                                              track_duration=track_duration, track_amplitude=track_amplitude,
                                              sim_seed=sim_seed, seed=seed).encode())  # fmt: skip
    return out / "report.md"


def machine_description(cpuinfo: str | Path = "/proc/cpuinfo") -> str:
    """The CPU model (from ``cpuinfo``), its core count and the load at the time (for timings in reports)."""
    model = platform.processor() or platform.machine()
    try:
        for line in read_text(cpuinfo).splitlines():
            if line.lower().startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        load = f", load average {os.getloadavg()[0]:.1f}"
    except OSError:
        load = ""
    return f"{model}, {os.cpu_count()} cores{load}"


def _f(v: Any, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return f"{v:.{digits}f}"


def _speed_md(r: dict[str, Any]) -> list[str]:
    """The speed section: the table of :mod:`spm_mechanism.speed` and the dynamics it used."""
    if "speed_md" not in r:
        return []
    from spm_mechanism.control.tracking import MOCAP_PHASE

    sv = r["dynamics"]["servo"]
    load = r["dynamics"]["load"]
    phase_ms = MOCAP_PHASE * 1e3
    return [
        "## Speed: open, closed, closed + dynamics",
        "",
        f"The Euler sweep ({speed.AMPLITUDE_DEG:g} deg) in each duration, tracked with the calibrated model (fitted "
        f"unloaded) under a {speed.PAYLOAD_KG * 1e3:.0f} g payload it never saw, {speed.PAYLOAD_OFFSET_MM[0]:g} mm off "
        f"the plate axis, at {speed.RATE:.0f} Hz, each cycle starting {phase_ms:g} ms after a mocap frame "
        f"(`spm track --rate {speed.RATE:.0f} --mocap-phase {phase_ms:g}`); the shortest path once more "
        "with `--retime` (toppra, jerk-limited). Pointing MAE "
        "in degrees, against the latest mocap frame / against the desired at each frame's capture. 'Closed + "
        "dynamics' is `spm track --dynamics`: the servo response identified from a 4 s excitation run "
        f"(`spm collect --excite 4`; here a dead time of {sv['delay_ms'][0]:.0f} / {sv['delay_ms'][1]:.0f} ms, a lag "
        f"of {sv['time_constant_ms'][0]:.1f} / {sv['time_constant_ms'][1]:.1f} ms at a {sv['resolution_ms']:.1f} ms "
        f"resolution, {sv['velocity_limit_deg_s'][0]:.0f} deg/s) as feedforward: goals ahead with the speed that "
        f"meets the path. Identified in {r['dynamics']['identify_seconds']:.1f} s; the load terms took the model's "
        f"error from {_f(load['rms_before_deg'], 3)} to {_f(load['rms_after_deg'], 3)} deg rms (the simulated "
        "mechanism has no inertia or springs).",
        "",
        *r["speed_md"],
        "",
    ]


def _report_md(r: dict[str, Any], **cfg: Any) -> str:
    P = PAPER
    mr, mp = r["mlp_random"], r["mlp_paths"]
    cr, cp = r["calibrated_random"], r["calibrated_paths"]
    labels = ("mlp", "calibrated", "calibrated-lookahead", "calibrated-closed-loop")
    te = {m: r[f"track_{m}_euler-sweep"] for m in labels}
    tc = {m: r[f"track_{m}_normal-circle"] for m in labels}

    def mae(rep: dict[str, Any], i: int) -> str:
        return _f(rep["mae_deg"][("theta1", "theta2")[i]], 3)

    def eul(k: str) -> list[str]:
        return ["n/a" if not te[m].get("euler_mae_deg") else _f(te[m]["euler_mae_deg"][k], 2) for m in labels]

    def timing(k: str, digits: int = 1) -> list[str]:
        return [_f(te[m]["timing"][k], digits) for m in labels]

    same = "same model"
    rows = [
        ("Data rows (paths)", f"{P['rows']:,} ({P['paths']})", f"{r['rows']:,} ({cfg['paths']})", "same data", "same data", "same data"),
        ("theta1 MAE, random 80/20 split (deg)", "0.61", mae(mr, 0), mae(cr, 0), same, same),
        ("theta2 MAE, random 80/20 split (deg)", "0.42", mae(mr, 1), mae(cr, 1), same, same),
        ("theta1 MAE, held-out whole paths (deg)", "not reported", mae(mp, 0), mae(cp, 0), same, same),
        ("theta2 MAE, held-out whole paths (deg)", "not reported", mae(mp, 1), mae(cp, 1), same, same),
        ("Training time, random split (s)", "about 300", _f(mr["train_seconds"], 1), _f(cr["train_seconds"], 1), same, same),
        ("One prediction (us)", "500", _f(r["mlp_predict_us"], 1), _f(r["calibrated_predict_us"], 1), same, same),
        ("Command lookahead (ms)", "0", "0", "0", _f(r.get("lookahead_ms"), 0), _f(r.get("lookahead_ms"), 0)),
        ("Control loop rate, Euler sweep (Hz)", "about 200", *timing("rate_hz")),
        ("Loop work p99 (ms)", "not reported", *timing("work_p99_ms", 2)),
        ("Overruns / slots", "not reported",
         *[f"{te[m]['timing']['overruns']} / {te[m]['timing'].get('slots', te[m]['cycles'])}" for m in labels]),
        ("Euler MAE, roll (deg)", "0.24 (phi)", *eul("roll")),
        ("Euler MAE, pitch (deg)", "1.06 (psi)", *eul("pitch")),
        ("Euler MAE, yaw (deg)", "1.96 (theta)", *eul("yaw")),
        ("Pointing error MAE, Euler sweep (deg)", "not reported", *[_f(te[m].get("pointing_mae_deg")) for m in labels]),
        ("Pointing error MAE, normal circle (deg)", "not reported", *[_f(tc[m].get("pointing_mae_deg")) for m in labels]),
        ("Same, against the desired at each frame's capture, Euler sweep (deg)", "not reported",
         *[_f(te[m].get("pointing_mae_synced_deg")) for m in labels]),
        ("Same, normal circle (deg)", "not reported", *[_f(tc[m].get("pointing_mae_synced_deg")) for m in labels]),
    ]  # fmt: skip
    table = [
        "| Quantity | Paper (hardware, MLP) | Ours: mlp (paper's method) | Ours: calibrated | Ours: calibrated + lookahead "
        "| Ours: calibrated, closed loop (mocap feedback) |",
        "|---|---|---|---|---|---|",
    ]
    table += ["| " + " | ".join(row) + " |" for row in rows]
    floor = [
        "| The simulator's hidden mechanism as the model (the floor) | theta1 MAE (deg) | theta2 MAE (deg) |",
        "|---|---|---|",
        f"| random 80/20 split, test rows | {mae(r['oracle_random'], 0)} | {mae(r['oracle_random'], 1)} |",
        f"| held-out whole paths | {mae(r['oracle_paths'], 0)} | {mae(r['oracle_paths'], 1)} |",
    ]
    figs = [
        ("Fig. 'Performance of MLP neural network regarding test data' (theta1, theta2), random split",
         ["prediction_mlp.png", "prediction_calibrated.png"], ["mlp", "calibrated"]),
        ("Same, held-out whole paths (not in the paper)",
         ["prediction_mlp_paths.png", "prediction_calibrated_paths.png"], ["mlp", "calibrated"]),
        ("Fig. 'End-effector orientation' (desired vs actual Euler angles), Euler sweep",
         [f"track_{m}_euler-sweep_euler.png" for m in labels], list(labels)),
        ("Fig. 'Position of the virtual end-effector', Euler sweep",
         [f"track_{m}_euler-sweep_point.png" for m in labels], list(labels)),
        ("Normal circle (not in the paper)", [f"track_{m}_normal-circle_point.png" for m in labels], list(labels)),
    ]  # fmt: skip
    fig_md: list[str] = []
    for caption, files, heads in figs:
        fig_md += [f"### {caption}", "", "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads),
                   "| " + " | ".join(f"![]({f})" for f in files) + " |", ""]  # fmt: skip
    return "\n".join([
        "# Reproduction: experimental identification and open-loop control",
        "",
        "The experiment of the paper's section \"Experimental Identification & Open-loop Control\", run "
        "end to end on the simulators (virtual Dynamixel bus and NatNet mocap in wall-clock time, the "
        f"simulated non-ideal plant with its default errors, `--sim-seed {cfg['sim_seed']}`): "
        f"{cfg['paths']} sinusoidal velocity profiles of {cfg['duration']:g} s, identification with the "
        f"paper's MLP ({cfg['hidden']} tanh units, adam, tol 1e-3, max_iter 1000) and with our calibrated "
        f"kinematic model, then open-loop tracking at 200 Hz for {cfg['track_duration']:g} s per trajectory "
        f"(amplitude {cfg['track_amplitude']:g} deg).  The last column commands the trajectory ahead by the "
        "lag estimated from the calibrated run (servo response plus mocap latency, `control.estimate_lag`).",
        "",
        "Euler angles are z-y'-x'' (P = Rz(yaw) Ry(pitch) Rx(roll), plate in chassis frame, in which the "
        "mechanism reaches exactly yaw = 0); the paper reports phi, psi, theta without stating its convention, "
        "so its numbers sit beside ours in its order.  The paper's figures come from the real laminated device, "
        "ours from the simulated one (`PlantErrors.typical()`: 0.3 deg hinge tilts, 0.1 mm offsets, 0.3 deg "
        "servo zero offsets, 0.05 deg mocap noise): compare methods within a row, and the paper's column as a "
        "reference for scale.  The held-out-path split is the honest one: a random split of a continuous "
        "trajectory puts each test sample's neighbours into the training set.  The floor row puts the "
        "simulator's hidden mechanism (its marker frames and plant errors) in place of a model: no model can do "
        "better on this data, whose mocap noise and 0.088 deg servo ticks set it.  The simulated plant has none "
        "of the real device's flexure hysteresis, load-dependent compliance (the sim runs without load) or "
        "mocap-servo clock skew, which is why the paper's MLP errors are several times ours.  The closed-loop "
        "column adds mocap feedback to the lookahead run (`spm track --closed-loop`: an adaptive term learns the "
        "model's error per pose from every mocap frame, and the command's lead is learnt too).  The 'against the "
        "desired at each frame's capture' rows compare like with like: the other pointing rows pair each cycle's "
        "desired orientation with the latest mocap frame, older by the mocap's latency and up to a frame period.  Timing was measured with the simulators in the same process on "
        f"{r.get('machine', 'an unrecorded machine')}.",
        "",
        *table,
        "",
        *floor,
        "",
        *_speed_md(r),
        "Data: `data.csv` (+ `data.csv.json`); models: `model_mlp.npz`, `model_calibrated.npz`; every number: "
        "`results.json`.",
        "",
        *fig_md,
    ]) + "\n"  # fmt: skip
