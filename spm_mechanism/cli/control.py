"""``spm collect``, ``spm identify``, ``spm predict``, ``spm track``, ``spm reproduce``.

Only typer and the standard library at top level; numpy, scikit-learn, the
servo and mocap stacks load inside the commands so ``spm --help`` stays fast.
Angles are degrees on the command line and in the CSV files, radians inside.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Optional

import typer

from laminate.cli._common import fail, json_text, warn_or_fail
from laminate.cli.extras import require
from laminate.cli.options import ForceOpt, StrictOpt

_SIM_HELP = "Run against the simulated servo bus and mocap, started in-process."
_PORT_HELP = "Serial port of the Dynamixel bus (hardware or `spm sim up`)."
_MOCAP_HELP = "NatNet server address HOST:PORT (hardware or `spm sim up`)."
# Bounds on what one command may ask for: an hour per path or track, a thousand paths,
# seeds numpy and scikit-learn both take, networks far past the paper's 2700 units.
_MAX_SECONDS = 3600.0
_MAX_PATHS = 1000
_MAX_SEED = 2**32 - 1
_MAX_HIDDEN = 100_000



def _expected_errors() -> tuple[type[BaseException], ...]:
    """The exception types a user can cause; anything else is a bug and keeps its traceback."""
    from spm_mechanism.control.rig_io import ControlError
    from spm_mechanism.control.trajectory import TrajectoryError
    from spm_mechanism.dataset import DatasetError
    from spm_mechanism.identification.fitting import IdentifyError
    from spm_mechanism.identification.models import ModelError
    from spm_mechanism.kinematics.five_bar import KinematicsError

    from laminate.errors import DesignError  # the one writer's refusals (laminate.io.folder.OutputError)

    errs: list[type[BaseException]] = [DatasetError, ModelError, IdentifyError, TrajectoryError, ControlError,
                                       KinematicsError, OSError, DesignError]  # fmt: skip
    for mod, names in (("spm_mechanism.hardware.servo_errors", ("ServoError",)),
                       ("spm_mechanism.hardware.mocap", ("MocapError",))):
        try:
            m = __import__(mod, fromlist=list(names))
        except ImportError:
            continue
        errs += [getattr(m, n) for n in names if isinstance(getattr(m, n, None), type)]
    return tuple(errs)


def _message(exc: BaseException) -> str:
    """One line for a user-caused exception; an ``OSError`` names its file and says what went wrong."""
    if isinstance(exc, OSError) and exc.strerror:
        where = exc.filename if exc.filename is not None else ""
        msg = f"{where}: {exc.strerror}" if where != "" else exc.strerror
    else:
        msg = str(exc)
    return " ".join(msg.split()) or exc.__class__.__name__


@contextlib.contextmanager
def _user_errors() -> Iterator[None]:
    errs = _expected_errors()
    try:
        yield
    except errs as exc:  # one line, exit status 2, no traceback
        raise fail(_message(exc))


def _out_file(path: Optional[Path], option: str, ours: Any = None, force: bool = False) -> None:
    """Fail now (before any work) if the one writer would refuse ``path`` at the end: a link,
    folder, device or pipe, or a file without spm's mark (``ours``) and no ``--force``."""
    if path is None:
        return
    from spm_mechanism import files

    try:
        files.check_output(path, ours, force=force, option=option)
    except ValueError as exc:
        raise fail(str(exc))


def _not_an_input(path: Optional[Path], option: str, *inputs: tuple[str, Optional[Path]]) -> None:
    """Fail if the output ``path`` is one of the inputs or their sidecars (writing it would destroy
    what is being read; ``--force`` does not change that)."""
    if path is None:
        return
    for name, p in inputs:
        if p is not None and (os.path.abspath(p) == os.path.abspath(path) or (
                p.exists() and path.exists() and os.path.samefile(p, path))):  # fmt: skip
            raise fail(f"{option} {path} is also {name}: writing it would destroy it; choose another name")


def _data_inputs(what: str, data_path: Optional[Path]) -> tuple[tuple[str, Optional[Path]], ...]:
    """A data set input and its sidecar, as :func:`_not_an_input` takes them."""
    from spm_mechanism.dataset import sidecar_path

    side = None if data_path is None else sidecar_path(data_path)
    return (what, data_path), (f"the sidecar of {what}", side)


def _out_folder(path: Optional[Path], option: str, kind: str) -> None:
    """Fail now if ``path`` (a folder to create or replace) is a file, lies under one, or is a
    folder that is not an earlier output of ``kind`` (the one writer's rule)."""
    if path is None:
        return
    for p in (path, *path.parents):
        if p.exists():
            if not p.is_dir():
                raise fail(f"{option} {p}: is a file, expected a folder")
            break
    from spm_mechanism import files

    try:
        files.check_folder(path, kind)
    except ValueError as exc:
        raise fail(str(exc))


def _mocap_address(mocap: str) -> None:
    """Fail now on a malformed or unresolvable ``--mocap HOST:PORT`` (before the servos are opened)."""
    import socket

    from spm_mechanism.hardware.mocap import parse_address

    try:
        host, port = parse_address(mocap)
    except ValueError as exc:
        raise fail(str(exc))
    try:
        socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
    except (OSError, UnicodeError) as exc:
        raise fail(f"--mocap {mocap!r}: cannot resolve host {host!r} ({getattr(exc, 'strerror', None) or exc})")


@contextlib.contextmanager
def _device(sim: bool, port: Optional[str], mocap: Optional[str], sim_seed: int, *, limits: Any = None,
            position_p_gain: int | None = None, **sim_kw: Any) -> Iterator[tuple[Any, Any, Any]]:  # fmt: skip
    """``(servos, mocap_client, sim_handle_or_None)`` for hardware or the in-process simulators (``limits``: the
    servos' :class:`~spm_mechanism.hardware.servo.ServoLimits`, default ``from_workspace()``; ``position_p_gain``:
    written while the servos are in use, theirs put back after)."""
    if sim and (port or mocap):
        raise fail("give either --sim or --port and --mocap, not both")
    if not sim and not (port and mocap):
        raise fail("give --sim, or both --port PORT and --mocap HOST:PORT")
    if mocap:
        _mocap_address(mocap)
    from spm_mechanism.hardware.mocap import NatNetClient
    from spm_mechanism.hardware.servo import ServoPair

    with contextlib.ExitStack() as stack:
        handle = None
        if sim:
            from spm_mechanism import sim as simmod

            handle = stack.enter_context(simmod.start(seed=sim_seed, **sim_kw))
            port, mocap = handle.port, handle.mocap_address
        servos = stack.enter_context(ServoPair(port, limits=limits, position_p_gain=position_p_gain))
        client = stack.enter_context(NatNetClient(mocap))
        yield servos, client, handle


def realtime_priority(priority: int = 10) -> bool:
    """Put this process (and the threads it starts from now on) on SCHED_FIFO; warn and go on if not allowed.

    A 1 kHz loop on a shared machine is late whenever the scheduler gives its core to
    someone else; a real-time priority fixes that for a loop that sleeps between cycles.
    """
    import os

    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as exc:
        typer.echo(f"warning: no real-time priority ({exc}); running at normal priority", err=True)
        return False
    return True


def _full_speed() -> Any:
    """The servos' software limits with the speed cap at the XM430-W350's own Velocity Limit (275 deg/s).

    (:class:`~spm_mechanism.hardware.servo.ServoLimits`' default cap, 3 rad/s, is lower;
    ``collect``'s profiles and ``track``'s paths keep their own speeds, checked against the
    servos' limits before anything moves.)
    """
    from spm_mechanism.hardware.datasheet import XM430_W350
    from spm_mechanism.hardware.servo import ServoLimits

    return ServoLimits.from_workspace(max_velocity=XM430_W350.velocity_limit)


def _servo_limits(servos: Any) -> list[tuple[float, float]]:
    """Per-servo (lo, hi) software limits in rad, from the driver."""
    lim = servos.limits
    return [(float(lim.lower[i]), float(lim.upper[i])) for i in range(2)]


def _progress(eta: bool = True, refresh_per_second: float = 10.0) -> Any:
    """A transient progress bar on stderr; ``eta=False`` where the end is not known in advance.

    (The MLP stops early once its loss settles, often after a few percent of
    ``--max-iter``: an estimate from the epoch count would be off by that factor.)
    A refresh renders in rich's own thread for about a millisecond with the GIL held,
    so a fast control loop asks for few of them.
    """
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    columns = [TextColumn("{task.description}"), BarColumn()]
    if eta:
        columns += [TextColumn("{task.percentage:>3.0f}%"), TimeElapsedColumn(), TimeRemainingColumn()]
    else:
        columns += [TimeElapsedColumn()]
    console = _console()
    # Only on a terminal: piped or logged stderr gets the errors and nothing else.
    return Progress(*columns, transient=True, console=console, disable=not console.is_terminal,
                    refresh_per_second=refresh_per_second)


def _console() -> Any:
    from rich.console import Console

    return Console(file=sys.stderr)


_P_GAIN_HELP = ("The servos' Position P Gain while they run (0..16383, the XM430's default 800; 1600 doubles the position "
                "loop's stiffness), theirs put back after; with --dynamics, collect the excitation at the same gain.")


def collect_cmd(
    out: Path = typer.Option(..., "--out", help="Data set CSV to write (its sidecar: OUT.json)."),
    sim: bool = typer.Option(False, "--sim", help=_SIM_HELP),
    port: Optional[str] = typer.Option(None, "--port", help=_PORT_HELP),
    mocap: Optional[str] = typer.Option(None, "--mocap", metavar="HOST:PORT", help=_MOCAP_HELP),
    paths: int = typer.Option(11, "--paths", min=1, max=_MAX_PATHS, help="Number of distinct sinusoidal velocity profiles."),
    duration: float = typer.Option(30.0, "--duration", min=0.1, max=_MAX_SECONDS, help="Seconds per path."),
    seed: int = typer.Option(0, "--seed", min=0, max=_MAX_SEED, help="Seed of the velocity profiles."),
    sim_seed: int = typer.Option(0, "--sim-seed", min=0, max=_MAX_SEED, help="Which simulated mechanism (plant errors, marker frames)."),
    max_velocity: float = typer.Option(60.0, "--max-velocity", min=1.0, max=720.0, help="Servo speed cap, deg/s."),
    span: float = typer.Option(60.0, "--range", min=1.0, max=89.0, help="Profiles stay within +-RANGE deg (and the servo limits)."),
    excite: float = typer.Option(0.0, "--excite", min=0.0, max=600.0, help="Then a position-mode excitation run of this many seconds (goal steps, small and large) for spm identify's servo dynamics (0: none; 4 is enough)."),
    position_p_gain: Optional[int] = typer.Option(None, "--position-p-gain", min=0, max=16383, help=_P_GAIN_HELP),
    strict: StrictOpt = False,
    force: ForceOpt = False,
) -> None:
    """Drive the servos along sinusoidal velocity profiles and record mocap and servo angles."""
    require("spm collect", "hardware")
    from spm_mechanism import dataset
    from spm_mechanism.control import collect

    _out_file(out, "--out", dataset.is_dataset_file, force)
    _out_file(dataset.sidecar_path(out), "--out", dataset.is_dataset_file, force)

    with _user_errors():
        with _device(sim, port, mocap, sim_seed, limits=_full_speed(), position_p_gain=position_p_gain) as (servos, client, handle):
            r = math.radians(span)
            limits = [(max(lo, -r), min(hi, r)) for lo, hi in _servo_limits(servos)]
            vmax = math.radians(max_velocity)
            profiles = collect.make_profiles(paths, duration, limits, seed=seed, max_velocity=vmax)
            warn_or_fail(_collect_warnings(servos, paths, duration, limits, seed, vmax), strict)
            meta = {
                "source": "sim" if sim else "hardware", "port": None if sim else port,
                "mocap": None if sim else mocap, "seed": seed, "sim_seed": sim_seed if sim else None,
                "mocap_rate_hz": getattr(handle, "mocap_rate", None), "limits_deg": [[math.degrees(v) for v in lim] for lim in limits],
                "columns": list(dataset.COLUMNS), "angles": "deg", "quaternions": "w,x,y,z",
                "position_p_gain": position_p_gain,
            }  # fmt: skip
            with _progress() as bar:
                task = bar.add_task("collecting", total=paths * duration)
                data = collect.collect(
                    servos, client, profiles, duration, max_velocity=vmax, meta=meta,
                    on_progress=lambda k, tp: bar.update(task, completed=k * duration + tp,
                                                         description=f"path {k + 1}/{paths}"),
                )  # fmt: skip
            if excite > 0.0:
                data.meta["excitation"] = collect.excite(servos, excite, limits)
        if len(data) > 0:
            meta_rate = len(data) / (paths * duration)
            data.meta["sample_rate_hz"] = meta_rate
        csv_path, side = dataset.write(data, out, force=force)
    typer.echo(json_text({"out": str(csv_path), "sidecar": str(side), "rows": len(data), "paths": paths,
                           "dropped_frames": data.meta.get("dropped_frames"),
                           "excitation_s": excite if excite > 0.0 else None}))  # fmt: skip


def _collect_warnings(servos: Any, paths: int, duration: float, limits: list[tuple[float, float]], seed: int,
                      vmax: float) -> list[str]:  # fmt: skip
    """The profiles against the servos' velocity and acceleration limits (:mod:`spm_mechanism.control.limits`)."""
    import numpy as np

    from spm_mechanism.control import collect
    from spm_mechanism.control.limits import WINDOW, check_path, servo_limits

    lim = servo_limits(speed_cap=servos.limits.max_velocity)

    def path_at(d: float) -> list[tuple[Any, Any]]:
        t = np.arange(0.0, d, WINDOW / 2)
        out = []
        for prof in collect.make_profiles(paths, d, limits, seed=seed, max_velocity=vmax):
            out.append((t, np.array([prof.position(ti) for ti in t])))
        return out

    if vmax > lim.velocity:  # the profiles are cut to --max-velocity at every duration
        return [f"--max-velocity {math.degrees(vmax):g} deg/s is over the servos' velocity limit of "
                f"{math.degrees(lim.velocity):.0f} deg/s ({lim.source}): the servos will not follow the fastest "
                f"stretches; no --duration keeps within it, a --max-velocity of at most "
                f"{math.floor(math.degrees(lim.velocity))} deg/s does"]  # fmt: skip
    check = check_path(path_at, duration, lim)
    w = check.warning("a path of --duration", fix=" (--duration sets it)")
    return [w] if w else []


def _fit_dynamics(data: Any, model: Any) -> Any:
    """The dynamics from the data set's excitation record (``spm collect --excite``), kept in ``model.info``;
    None without one."""
    if not isinstance(data.meta.get("excitation"), dict):
        return None
    from spm_mechanism.identification import dynamics

    dyn = dynamics.identify(data, model)
    model.info["dynamics"] = dyn.to_json()
    return dyn


def _working_branch(data: Any, data_path: Path) -> None:
    """The calibrated model is the mechanism's working branch, |theta| < 90 deg: refuse rows outside it.

    (Outside it the fit has nothing to find, and its least squares would spend its
    whole budget, minutes, finding it out.)
    """
    import numpy as np

    bad = np.abs(data.theta) >= math.pi / 2
    if bad.any():
        i, j = (int(v) for v in np.argwhere(bad)[0])
        raise fail(f"{data_path}: data row {i + 1}: theta{j + 1} = {math.degrees(data.theta[i, j]):g} deg is outside the "
              f"working branch (|theta| < 90 deg) that --method calibrated models")  # fmt: skip


def identify_cmd(
    data_path: Path = typer.Argument(..., metavar="DATA.csv", help="Data set from `spm collect`."),
    out: Path = typer.Option(..., "--out", help="Model file to write (.npz: numpy arrays + JSON)."),
    method: str = typer.Option("mlp", "--method", help="mlp (small rotation-feature network, L-BFGS), paper-mlp (the paper's sklearn network) or calibrated (general error model)."),
    split: str = typer.Option("paths", "--split", help="Report: paths (held-out whole paths; one fit), random (paper's 80/20), both, none (train on all rows)."),
    validate: bool = typer.Option(False, "--validate", help="Both splits (two fits): the paper's random 80/20 and held-out paths."),
    hidden: Optional[int] = typer.Option(None, "--hidden", min=1, max=_MAX_HIDDEN, help="Hidden units (paper-mlp: 2700, mlp: 32)."),
    max_iter: Optional[int] = typer.Option(None, "--max-iter", min=1, max=100_000, help="paper-mlp: maximum epochs (1000); mlp: maximum L-BFGS iterations (1500)."),
    tol: float = typer.Option(1e-3, "--tol", min=0.0, max=1e6, help="paper-mlp: loss tolerance (paper: 0.001)."),
    seed: int = typer.Option(0, "--seed", min=0, max=_MAX_SEED, help="Seed of the splits and of the network's initial weights."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="PNG of predicted against measured angles."),
    force: ForceOpt = False,
) -> None:
    """Learn the inverse kinematics Q01 -> (theta1, theta2) and write a model file.

    The saved model is the one trained on the first split's training side (random 80 %
    with --validate or --split random/both, the training paths with --split paths);
    with --split none, on all rows.  Prints held-out MAE, training time and, for
    calibrated, the parameter estimates with their uncertainties.
    """
    from spm_mechanism.identification import identify, models

    if method not in identify.METHODS:
        raise fail(f"--method {method!r}: expected one of {', '.join(identify.METHODS)}")
    require("spm identify", "ml" if method == "paper-mlp" else "spm")
    if validate:
        split = "both"
    if split not in ("both", "random", "paths", "none"):
        raise fail(f"--split {split!r}: expected both, random, paths or none")
    _not_an_input(out, "--out", *_data_inputs("the data set DATA.csv", data_path))
    _not_an_input(plot, "--plot", *_data_inputs("the data set DATA.csv", data_path), ("the model file --out", out))
    from spm_mechanism import dataset, files
    from spm_mechanism.identification.mlp import NetConfig

    _out_file(out, "--out", models.is_model_file, force)
    _out_file(plot, "--plot", files.png_is_ours, force)

    with _user_errors():
        data = dataset.read(data_path)
        if method == "calibrated":
            _working_branch(data, data_path)
        paper = identify.MLPConfig(hidden=hidden or 2700, tol=tol, max_iter=max_iter or 1000, seed=seed)
        default_net = NetConfig()
        net = NetConfig(hidden=hidden or default_net.hidden, max_iter=max_iter or default_net.max_iter, seed=seed)
        kwargs = {"mlp": paper, "net": net, "calibrated": identify.CalibratedConfig(seed=seed)}
        splits = {"both": ["random", "paths"], "random": ["random"], "paths": ["paths"], "none": []}[split]
        reports, saved, test_masks = [], None, {}
        with _progress(eta=False) as bar:
            for s in splits or ["all"]:
                task = bar.add_task(f"{method} ({s})", total=None)

                def cb(stage: str, k: int, n: int, task: Any = task, s: str = s) -> None:
                    if method in ("mlp", "paper-mlp"):  # no fraction or ETA: training stops when the loss settles
                        bar.update(task, description=f"{method} ({s}): {stage} {k} (stops when the loss settles, at most {n})")
                    else:
                        bar.update(task, description=f"{method} ({s}): {stage}")

                if s == "all":
                    saved = identify.fit(data, method, progress=cb, **kwargs)
                    continue
                model, rep, test = identify.evaluate_split(data, method, s, seed=seed, progress=cb, **kwargs)
                reports.append(rep)
                test_masks[s] = test
                if saved is None:
                    saved = model
                bar.remove_task(task)
        assert saved is not None
        dyn = _fit_dynamics(data, saved)
        models.save_model(saved, out, force=force)
        if plot is not None:
            from spm_mechanism import report

            mask = test_masks.get("random", test_masks.get("paths"))
            sub = data.subset(mask) if mask is not None else data
            report.plot_prediction(saved, sub, plot, title=f"{method}: test data", force=force, option="--plot")
    summary: dict[str, Any] = {
        "out": str(out), "method": method, "rows": len(data),
        "train_seconds": saved.info.get("train_seconds"),
        "splits": [r.to_json() for r in reports],
    }  # fmt: skip
    if dyn is not None:
        summary["dynamics"] = dyn.to_json()
    held = [r for r in reports if r.split == "paths"]
    if held:
        summary["heldout_paths_mae_deg"] = {"theta1": held[0].mae_deg[0], "theta2": held[0].mae_deg[1]}
    if method == "calibrated":
        summary["parameters"] = [p for p in saved.info.get("parameters", []) if p.get("value") is not None]
        summary["identifiability"] = {k: saved.info.get(k) for k in ("identified", "unknowns", "weak_directions")}
    typer.echo(json_text(summary, indent=2))


def predict_cmd(
    model_path: Path = typer.Argument(..., metavar="MODEL", help="Model file from `spm identify`."),
    data_path: Path = typer.Argument(..., metavar="DATA.csv", help="CSV with the q0/q1 columns (theta columns optional, ignored)."),
    out: Path = typer.Option(..., "--out", help="CSV to write: theta1,theta2 in degrees, one row per input row "
                                                "(an existing file only with --force: a CSV carries no mark)."),
    force: ForceOpt = False,
) -> None:
    """Predict the servo angles for every row of a data set, in its row order."""
    _not_an_input(out, "--out", ("MODEL", model_path), *_data_inputs("DATA.csv", data_path))
    _out_file(out, "--out", None, force)
    import numpy as np

    from spm_mechanism import dataset, files
    from spm_mechanism.identification import models

    if not models.looks_like_model(model_path) and models.looks_like_model(data_path):
        raise fail(f"{model_path} is not a model file but {data_path} is: the model comes first, "
              f"spm predict MODEL DATA.csv")  # fmt: skip

    with _user_errors():
        model = models.load_model(model_path)
        data = dataset.read(data_path, require_theta=False)
        theta = np.degrees(model.predict(data.q01))
        lines = ["theta1,theta2"] + [f"{a!r},{b!r}" for a, b in theta.tolist()]
        files.write_file(out, ("\n".join(lines) + "\n").encode(), None, force=force)
    typer.echo(json_text({"out": str(out), "rows": len(data), "method": model.method}))


def track_cmd(
    trajectory: str = typer.Argument(..., metavar="TRAJECTORY", help="euler-sweep, normal-circle, or a CSV (t,roll,pitch,yaw in s and deg, or t,qw,qx,qy,qz)."),
    model_path: Path = typer.Option(..., "--model", help="Model file from `spm identify`."),
    sim: bool = typer.Option(False, "--sim", help=_SIM_HELP),
    port: Optional[str] = typer.Option(None, "--port", help=_PORT_HELP),
    mocap: Optional[str] = typer.Option(None, "--mocap", metavar="HOST:PORT", help=_MOCAP_HELP),
    rate: float = typer.Option(200.0, "--rate", min=1.0, max=10_000.0, help="Control loop rate, Hz (paper: about 200)."),
    duration: float = typer.Option(20.0, "--duration", min=0.1, max=_MAX_SECONDS, help="Built-in trajectories: length, s."),
    amplitude: float = typer.Option(30.0, "--amplitude", min=0.0, max=89.0, help="Built-in trajectories: amplitude, deg."),
    settle: float = typer.Option(1.0, "--settle", min=0.0, max=_MAX_SECONDS, help="Seconds at the start pose before the clock runs."),
    mocap_phase: Optional[float] = typer.Option(None, "--mocap-phase", min=0.0, max=1000.0, help="Start the loop's cycles this many ms after a mocap frame arrives (0.6 is a fair start), so the frames it sees are as fresh as its rate and the mocap's allow (best at the mocap's rate, with --realtime: a cycle that wakes after its frame is due sees one a whole frame period old); default: start at once."),
    lookahead: float = typer.Option(0.0, "--lookahead", min=0.0, max=200.0, help="Command the trajectory this many ms ahead to make up for servo and mocap lag (paper: 0)."),
    sim_seed: int = typer.Option(0, "--sim-seed", min=0, max=_MAX_SEED, help="Which simulated mechanism (use the one the model came from)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Folder for track.csv, track.json and the plots."),
    closed_loop: bool = typer.Option(False, "--closed-loop", help="Mocap feedback: the model's feedforward plus an adaptive term learning its error (see spm_mechanism.control.closed_loop)."),
    tau: float = typer.Option(2.0, "--tau", min=0.001, max=600.0, help="--closed-loop: time constant of the adaptive term's memory, s."),
    adaptive: str = typer.Option("sag", "--adaptive", help="--closed-loop: sag (the model's error per pose, least squares on gravity regressors) or offset (one low-passed offset; try --tau 0.15)."),
    fixed_lead: bool = typer.Option(False, "--fixed-lead", help="--closed-loop: keep the command's lead at --lookahead instead of learning it from the mocap."),
    kp: float = typer.Option(0.0, "--kp", min=0.0, max=2.0, help="--closed-loop: gain of the proportional SO(3) term (0: off)."),
    max_velocity: Optional[float] = typer.Option(None, "--max-velocity", min=1.0, max=10_000.0, help="--closed-loop: velocity cap on the command, deg/s (default: the servos' velocity limit, 275)."),
    max_gap: float = typer.Option(250.0, "--max-gap", min=1.0, max=60_000.0, help="--closed-loop: longest mocap gap before motion stops, ms."),
    payload: float = typer.Option(0.0, "--payload", min=0.0, max=2.0, help="With --sim: payload on the plate, kg."),
    payload_offset: str = typer.Option("0,0,20", "--payload-offset", help="With --sim: payload centre of mass X,Y,Z, mm, plate frame."),
    realtime: bool = typer.Option(False, "--realtime", help="Run the loop (and its mocap thread) at a real-time priority (SCHED_FIFO; needs the privilege), as a rig's controller would."),
    retime: bool = typer.Option(False, "--retime", help="Track the same path as fast as the servos' limits allow (time-optimal, jerk-limited; toppra); the result's duration_s says how long it took."),
    dynamics: bool = typer.Option(False, "--dynamics", help="Closed loop with the model's identified dynamics as feedforward (spm collect --excite, then spm identify); implies --closed-loop."),
    position_p_gain: Optional[int] = typer.Option(None, "--position-p-gain", min=0, max=16383, help=_P_GAIN_HELP),
    strict: StrictOpt = False,
) -> None:
    """Track a desired plate orientation through a model (open loop, or --closed-loop on mocap); print accuracy and loop timing.

    Before moving, the path is checked against the servos' velocity and acceleration limits
    (the XM430-W350's datasheet, under the payload's load): a path that asks more gets one
    warning line naming the limit, where on the path, and the shortest duration within it.
    """
    # toppra (the retiming) comes with the 'spm' extra; the servo bus with 'hardware'.
    require("spm track", "hardware", *(("spm",) if retime else ()))
    _out_folder(out, "--out", "spm track")
    from spm_mechanism.control import tracking
    from spm_mechanism.control.trajectory import load_trajectory
    from spm_mechanism.identification import models

    try:
        offset = tuple(float(v) for v in payload_offset.split(","))
        if len(offset) != 3 or not all(math.isfinite(v) and abs(v) <= 1000.0 for v in offset):
            raise ValueError
    except ValueError:
        raise fail(f"--payload-offset {payload_offset[:60]!r}: expected X,Y,Z in mm, each within +-1000")
    if adaptive not in ("sag", "offset"):
        raise fail(f"--adaptive {adaptive!r}: expected sag or offset")
    if (payload > 0.0) and not sim:
        raise fail("--payload needs --sim (on the rig, put a real one on the plate)")
    if mocap_phase is not None and mocap_phase >= 1e3 / rate:
        raise fail(f"--mocap-phase {mocap_phase:g} ms must be under the loop's period ({1e3 / rate:g} ms at --rate {rate:g})")
    if realtime:
        realtime_priority()
    # The mocap client's thread must not keep the loop from the GIL for a whole 5 ms slice.
    sys.setswitchinterval(min(sys.getswitchinterval(), 0.2 / rate))
    closed_loop = closed_loop or dynamics
    with _user_errors():
        model = models.load_model(model_path)
        dyn = _model_dynamics(model, model_path) if dynamics else None
        if dyn is not None and dyn.position_p_gain != position_p_gain:
            def said(g: int | None) -> str:
                return "the servos' own" if g is None else str(g)

            warn_or_fail([f"--dynamics: {model_path} has the servos' response identified at Position P Gain "
                          f"{said(dyn.position_p_gain)}, this run's is {said(position_p_gain)}: the feedforward "
                          f"inverts a response the servos do not have (collect --excite with the same --position-p-gain)"],
                         strict)  # fmt: skip
        traj = load_trajectory(trajectory, duration, amplitude)
        with _device(sim, port, mocap, sim_seed, limits=_full_speed(), position_p_gain=position_p_gain, payload=payload,
                     payload_offset=offset) as (servos, client, _handle):  # fmt: skip
            traj, plan = _plan(traj, model, servos, payload, offset, retime=retime, strict=strict)
            limits = _servo_limits(servos)
            vcap = math.radians(max_velocity) if max_velocity is not None else servos.limits.max_velocity
            policy = None
            if closed_loop:
                from spm_mechanism.control import closed_loop as cl

                fb = cl.Feedback(tau=tau, kp=kp, max_velocity=vcap, max_gap=max_gap / 1e3, adaptive=adaptive,
                                 adapt_lead=not fixed_lead)  # fmt: skip
                policy = _closed_policy(fb, dyn)
            res = _run_track(servos, client, model, traj, policy, rate=rate, settle=settle, limits=limits,
                             lookahead=lookahead / 1e3, mocap_phase=None if mocap_phase is None else mocap_phase / 1e3)  # fmt: skip
        stats = res.stats()
        stats["duration_s"] = traj.duration
        stats.update(plan)
        stats["lag_estimate_ms"] = tracking.estimate_lag(res) * 1e3
        if "closed_loop" in res.io:
            stats["closed_loop"] = res.io["closed_loop"]
        if out is not None:
            from spm_mechanism import report

            report.write_track(res, out)
            stats["out"] = str(out)
    typer.echo(json_text(stats, indent=2))


def _closed_policy(fb: Any, dyn: Any) -> Any:
    """The closed-loop policy: plain, or with the identified dynamics as feedforward."""
    if dyn is None:
        from spm_mechanism.control.closed_loop import ClosedLoop

        return ClosedLoop(fb)
    from spm_mechanism.control.feedforward import DynamicClosedLoop

    return DynamicClosedLoop(dyn, fb)


def _run_track(servos: Any, client: Any, model: Any, traj: Any, policy: Any, *, rate: float, settle: float,
               limits: list[tuple[float, float]], lookahead: float, mocap_phase: float | None = None) -> Any:  # fmt: skip
    """The one loop with ``policy`` (None: the paper's open loop), behind a progress bar."""
    from spm_mechanism.control import tracking

    # one refresh a second: each stalls the loop for about a millisecond (see _progress)
    with _progress(refresh_per_second=1.0 if rate > 100 else 10.0) as bar:
        task = bar.add_task(f"tracking {traj.name}", total=traj.duration)
        progress = lambda tc: bar.update(task, completed=tc)  # noqa: E731
        if policy is None:
            return tracking.track(servos, client, model, traj, rate=rate, settle=settle, limits=limits,
                                  lookahead=lookahead, mocap_phase=mocap_phase, on_progress=progress)  # fmt: skip
        fb = policy.fb
        return tracking.run(servos, client, model, traj, policy, rate=rate, settle=settle, limits=limits,
                            lookahead=lookahead, max_gap=fb.max_gap, latency=fb.latency, mocap_phase=mocap_phase,
                            on_progress=progress)  # fmt: skip


def _model_dynamics(model: Any, path: Path) -> Any:
    """The model file's identified dynamics, or one ``error:`` line saying how to get them."""
    from spm_mechanism.identification.dynamics import Dynamics

    rec = model.info.get("dynamics")
    if not isinstance(rec, dict):
        raise fail(f"--dynamics: {path} has no identified dynamics: collect with spm collect --excite 4, "
                   f"then spm identify that data set")  # fmt: skip
    return Dynamics.from_json(rec)


def _track_limits(servos: Any, model: Any, payload: float, offset: tuple[float, float, float]) -> Any:
    """The servos' limits for this run: the datasheet's under the payload's weight at its offset (the worst
    static torque, mass x g x distance), the speed capped at what the servos are set to and what they were
    measured to reach (the model's identified dynamics, when it has them)."""
    from spm_mechanism.control.limits import servo_limits

    arm = math.sqrt(sum(v * v for v in offset)) * 1e-3  # m
    cap = servos.limits.max_velocity
    rec = model.info.get("dynamics")
    if isinstance(rec, dict):
        try:
            cap = min(cap, *(math.radians(float(v)) for v in rec["servo"]["velocity_limit_deg_s"]))
        except (KeyError, TypeError, ValueError):
            pass
    return servo_limits(load_torque=payload * 9.81 * arm, load_inertia=payload * arm * arm, speed_cap=cap)


def _plan(traj: Any, model: Any, servos: Any, payload: float, offset: tuple[float, float, float], *, retime: bool,
          strict: bool) -> tuple[Any, dict[str, Any]]:  # fmt: skip
    """The trajectory to track (retimed with ``retime``) and what the limit check found, before anything moves."""
    from spm_mechanism.control import limits as lim_mod

    lim = _track_limits(servos, model, payload, offset)
    info: dict[str, Any] = {}
    if retime:
        from spm_mechanism.control.retime import retime as do_retime

        r = do_retime(traj, model, lim)
        info["retime"] = r.to_json()
        traj = r.trajectory
    check = lim_mod.trajectory_check(traj, model, lim)
    info["limit_check"] = check.to_json()
    w = check.warning(f"trajectory {traj.name} in {traj.duration:g} s", fix="; --retime tracks it as fast as they allow")
    warn_or_fail([w] if w else [], strict)
    return traj, info


def reproduce_cmd(
    out: Path = typer.Option(Path("output/reproduce"), "--out", help="Folder for report.md and its figures."),
    paths: int = typer.Option(11, "--paths", min=2, max=_MAX_PATHS, help="Paths to collect (paper: 11)."),
    duration: float = typer.Option(30.0, "--duration", min=0.5, max=_MAX_SECONDS, help="Seconds per path (11 x 30 s at 300 Hz is about the paper's 107k rows)."),
    hidden: int = typer.Option(2700, "--hidden", min=1, max=_MAX_HIDDEN, help="mlp hidden units (paper: 2700)."),
    track_duration: float = typer.Option(20.0, "--track-duration", min=1.0, max=_MAX_SECONDS, help="Seconds per tracked trajectory."),
    track_amplitude: float = typer.Option(30.0, "--track-amplitude", min=1.0, max=60.0, help="Amplitude of the tracked trajectories, deg."),
    quick: bool = typer.Option(False, "--quick", help="A small run in about three minutes (most of it the simulators in real time, the speed table's runs included): 4 paths x 5 s, 256 hidden units, 8 s tracks of 15 deg."),
    seed: int = typer.Option(0, "--seed", min=0, max=_MAX_SEED, help="Seed of profiles, splits and network."),
    sim_seed: int = typer.Option(0, "--sim-seed", min=0, max=_MAX_SEED, help="Which simulated mechanism."),
) -> None:
    """Run the paper's experiment on the simulators and write OUT/report.md with figures."""
    require("spm reproduce", "hardware", "ml")
    _out_folder(out, "--out", "spm reproduce")
    from spm_mechanism import report

    if quick:
        paths, duration, hidden, track_duration, track_amplitude = 4, 5.0, 256, 8.0, 15.0
    with _user_errors():
        md = report.reproduce(out, paths=paths, duration=duration, hidden=hidden, track_duration=track_duration,
                              track_amplitude=track_amplitude, seed=seed, sim_seed=sim_seed, progress_factory=_progress)  # fmt: skip
    typer.echo(json_text({"report": str(md)}))


def register(app: typer.Typer) -> None:
    """Add this area's commands to the ``spm`` app."""
    app.command("collect")(collect_cmd)
    app.command("identify")(identify_cmd)
    app.command("predict")(predict_cmd)
    app.command("track")(track_cmd)
    app.command("reproduce")(reproduce_cmd)
