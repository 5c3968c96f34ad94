"""``spm study tolerance`` and ``spm study design``: many fabricated mechanisms on dask.distributed.

Only typer and the standard library at top level; numpy, dask and pyarrow load inside
the commands so ``spm --help`` stays fast.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Optional

import typer

from laminate.cli._common import fail
from laminate.cli.extras import require

study_app = typer.Typer(
    name="study",
    help="Tolerance and design studies: thousands of fabricated-then-calibrated mechanisms, on Dask.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

_SCHED_HELP = "Address of a running dask scheduler (tcp://HOST:PORT); default: a LocalCluster on this machine."
_WORKERS_HELP = "Worker processes of the LocalCluster (default: one per core); not with --scheduler."


def _progress() -> Any:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    return Progress(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.percentage:>3.0f}%"),
        TimeElapsedColumn(), TimeRemainingColumn(), transient=True, console=Console(file=sys.stderr),
    )  # fmt: skip


def _engine_options(scheduler: Optional[str], workers: Optional[int]) -> None:
    if scheduler and workers:
        raise fail("give either --scheduler or --workers, not both")
    if scheduler and not scheduler.startswith(("tcp://", "tls://", "inproc://", "ucx://", "ws://", "wss://")):
        raise fail(f"--scheduler {scheduler!r} needs a protocol, e.g. tcp://HOST:8786")


def _samples(n: int, what: str = "--samples") -> None:
    """Refuse, before any work, a study larger than ``laminate.limits.LIMITS.study_samples``."""
    from laminate.limits import LIMITS

    if n > LIMITS.study_samples:
        raise fail(f"{what} {n} is more than the limit of {LIMITS.study_samples} (samples per study; its rows "
                   "are held in memory): split it, or --resume a smaller one")


def _run(out: Path, samples: int, **kw: Any) -> None:
    from spm_mechanism.studies import study_engine

    with _progress() as bar:
        tid = bar.add_task("samples", total=samples)

        def start(done: int, total: int) -> None:
            bar.update(tid, completed=done, total=total)

        try:
            outcome = study_engine.run_study(out=out, samples=samples, on_start=start,
                                             on_progress=lambda k: bar.update(tid, completed=k), **kw)  # fmt: skip
        except KeyboardInterrupt:
            bar.stop()
            rows = study_engine.rows_on_disk(out, kw.get("csv", False))
            typer.echo(f"interrupted: {len(rows)} of {samples} samples are in {study_engine.samples_path(out, kw.get('csv', False))}; "
                       "--resume continues", err=True)  # fmt: skip
            raise typer.Exit(130) from None
        except (study_engine.EngineError, ValueError) as exc:
            raise fail(" ".join(str(exc).split())) from None
        except OSError as exc:
            from laminate.cli._common import os_error

            raise fail(os_error(exc, out)) from None
    rows = outcome.rows
    path = study_engine.samples_path(out, kw.get("csv", False))
    import numpy as np

    ideal = np.array([r["ideal_mae_deg"] for r in rows], dtype=float)
    cal = np.array([r["calibrated_mae_deg"] for r in rows], dtype=float)
    ok = np.isfinite(cal)
    med = (f"median pointing error over {int(ok.sum())} evaluated: ideal {np.median(ideal[ok]):.3f} deg, "
           f"calibrated {np.median(cal[ok]):.3f} deg" if ok.any() else "no tolerance figures")  # fmt: skip
    typer.echo(f"{len(rows)} samples in {path}; {med}; report: {out / 'report.md'}")


@study_app.command("tolerance")
def tolerance(
    samples: int = typer.Option(..., "--samples", min=1, help="Number of fabricated mechanisms to evaluate."),
    out: Path = typer.Option(..., "--out", help="Output folder (samples.parquet, summary.json, report.md)."),
    seed: int = typer.Option(0, "--seed", min=0, max=2**32 - 1, help="Seed: a row depends only on (seed, sample index)."),
    errors: Optional[Path] = typer.Option(None, "--errors", help="TOML file of error distributions and data-set settings."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help=_SCHED_HELP),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, max=1024, help=_WORKERS_HELP),
    csv: bool = typer.Option(False, "--csv", help="Write samples.csv instead of samples.parquet."),
    resume: bool = typer.Option(False, "--resume", help="Continue the study in OUT from its written rows."),
    batch_seconds: float = typer.Option(3.0, "--batch-seconds", min=0.1, max=3600.0, help="Target run time of one task (a batch of samples)."),
) -> None:
    """Draw fabrication errors, build each plant, record, calibrate and measure pointing error over the workspace."""
    require("spm study tolerance", "study")
    _engine_options(scheduler, workers)
    _samples(samples)
    from spm_mechanism.studies import study

    try:
        config = study.load_config(errors) if errors is not None else study.StudyConfig.default()
    except study.StudyError as exc:
        raise fail(str(exc)) from None
    _run(out, samples, kind="tolerance", task=study.evaluate_batch, task_args=(config, seed), columns=study.columns(),
         seed=seed, settings=config.to_json(), title="Tolerance study of the laminated SPM", csv=csv, resume=resume,
         scheduler=scheduler, workers=workers, batch_seconds=batch_seconds)  # fmt: skip


@study_app.command("design")
def design(
    grid: Path = typer.Option(..., "--grid", help="TOML grid of link angles, hinge gaps and widths, layups (and study settings)."),
    out: Path = typer.Option(..., "--out", help="Output folder (samples.parquet, summary.json with the ranking, report.md)."),
    samples_per_design: Optional[int] = typer.Option(None, "--samples-per-design", min=1,
                                                     help="Fabricated mechanisms per design (default: the grid file's, else 10)."),
    seed: int = typer.Option(0, "--seed", min=0, max=2**32 - 1, help="Seed: every design meets the same fabricated errors."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help=_SCHED_HELP),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, max=1024, help=_WORKERS_HELP),
    csv: bool = typer.Option(False, "--csv", help="Write samples.csv instead of samples.parquet."),
    resume: bool = typer.Option(False, "--resume", help="Continue the study in OUT from its written rows."),
    batch_seconds: float = typer.Option(3.0, "--batch-seconds", min=0.1, max=3600.0, help="Target run time of one task (a batch of samples)."),
) -> None:
    """Sweep design parameters with the tolerance evaluation per design, and rank the designs by robustness."""
    require("spm study design", "study")
    _engine_options(scheduler, workers)
    from dataclasses import replace

    from spm_mechanism.studies import study, study_design

    try:
        g = study_design.load_grid(grid)
    except study.StudyError as exc:
        raise fail(str(exc)) from None
    if samples_per_design is not None:
        g = replace(g, samples_per_design=samples_per_design)
    n = len(g.designs) * g.samples_per_design
    _samples(n, f"{len(g.designs)} designs x {g.samples_per_design} samples per design =")
    _run(out, n, kind="design", task=study_design.evaluate_design_batch, task_args=(g, seed),
         columns=study_design.columns(), seed=seed, settings=g.to_json(), title="Design study of the laminated SPM",
         csv=csv, resume=resume, scheduler=scheduler, workers=workers, batch_seconds=batch_seconds)  # fmt: skip


def register(app: typer.Typer) -> None:
    """Add ``spm study`` to the ``spm`` command."""
    app.add_typer(study_app, name="study")
