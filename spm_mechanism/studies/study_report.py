"""Summary statistics and the report of a study (``summary.json``, ``report.md``, PNG figures).

The statistics are numpy and scipy; the figures use matplotlib (Agg), imported inside
the functions that draw, as in :mod:`spm_mechanism.report`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from spm_mechanism.studies.study import RESULTS, SOURCE_COLUMNS

PERCENTILES: tuple[float, ...] = (5.0, 50.0, 95.0)
BOOTSTRAP = 1000
CONFIDENCE = 0.95


def bootstrap_percentiles(x: Sequence[float], qs: Sequence[float] = PERCENTILES, *, resamples: int = BOOTSTRAP,
                          confidence: float = CONFIDENCE, seed: int = 0) -> dict[str, dict[str, float]]:  # fmt: skip
    """Percentiles of ``x`` and the mean, each with a percentile-bootstrap confidence interval.

    ``{"p50": {"value": v, "ci": [lo, hi]}, ..., "mean": {...}}``; seeded, so a study's
    summary is reproducible.

    >>> s = bootstrap_percentiles(np.arange(101.0), (50.0,), resamples=200)
    >>> s["p50"]["value"], s["p50"]["ci"][0] < 50.0 < s["p50"]["ci"][1]
    (50.0, True)
    """
    a = np.asarray(x, dtype=float)
    a = a[np.isfinite(a)]
    out: dict[str, dict[str, float]] = {}
    if len(a) == 0:
        return out
    rng = np.random.default_rng([seed, 11])
    stats = np.empty((resamples, len(qs) + 1))
    chunk = max(1, 2_000_000 // len(a))  # bounded memory for large studies
    for k in range(0, resamples, chunk):
        m = min(chunk, resamples - k)
        r = a[rng.integers(0, len(a), (m, len(a)))]
        stats[k : k + m, : len(qs)] = np.percentile(r, qs, axis=1).T
        stats[k : k + m, -1] = r.mean(axis=1)
    tail = 50.0 * (1.0 - confidence)
    lo, hi = np.percentile(stats, [tail, 100.0 - tail], axis=0)
    values = [*np.percentile(a, qs), a.mean()]
    for i, name in enumerate([f"p{q:g}" for q in qs] + ["mean"]):
        out[name] = {"value": float(values[i]), "ci": [float(lo[i]), float(hi[i])]}
    return out


def sensitivity(rows: Sequence[dict[str, Any]], target: str) -> dict[str, float]:
    """Spearman rank correlation of each error source's magnitude with ``target`` (NaN if undefined:
    :func:`sensitivity_undefined` says why)."""
    from scipy.stats import spearmanr

    why = sensitivity_undefined(rows, target)
    rows = [r for r in rows if math.isfinite(r[target])]
    y = np.array([r[target] for r in rows], dtype=float)
    out = {}
    for source, col in SOURCE_COLUMNS.items():
        x = np.array([r[col] for r in rows], dtype=float)
        out[source] = float("nan") if source in why else float(spearmanr(x, y).statistic)
    return out


def sensitivity_undefined(rows: Sequence[dict[str, Any]], target: str) -> dict[str, str]:
    """Why a source's rank correlation with ``target`` is undefined, for each source where it is.

    >>> rows = [{"ideal_mae_deg": float(i), **{c: 0.0 if s == "kerf_mm" else float(i) for s, c in SOURCE_COLUMNS.items()}}
    ...         for i in range(4)]
    >>> sensitivity_undefined(rows, "ideal_mae_deg")
    {'kerf_mm': 'not drawn (rms 0)'}
    >>> sensitivity_undefined(rows[:2], "ideal_mae_deg")["kerf_mm"]
    '2 samples with this error (needs 3)'
    """
    rows = [r for r in rows if math.isfinite(r[target])]
    y = np.array([r[target] for r in rows], dtype=float)
    out = {}
    for source, col in SOURCE_COLUMNS.items():
        x = np.array([r[col] for r in rows], dtype=float)
        if len(y) < 3:
            out[source] = f"{len(y)} sample{'' if len(y) == 1 else 's'} with this error (needs 3)"
        elif np.ptp(x) == 0:
            out[source] = "not drawn (rms 0)" if not np.any(x) else "the same in every sample"
        elif np.ptp(y) == 0:
            out[source] = "the error is the same in every sample"
    return out


def summarize(rows: Sequence[dict[str, Any]], *, seed: int, requested: int, engine: dict[str, Any] | None,
              settings: dict[str, Any]) -> dict[str, Any]:  # fmt: skip
    """The ``summary.json`` record: statistics with CIs, sensitivities, and the engine's timings and hosts."""
    n = len(rows)
    out: dict[str, Any] = {
        "samples_requested": requested, "samples_done": n, "complete": n >= requested, "seed": seed,
        "confidence": CONFIDENCE, "bootstrap_resamples": BOOTSTRAP,
        "statistics": {c: bootstrap_percentiles([r[c] for r in rows], seed=seed) for c in RESULTS},
    }  # fmt: skip
    evaluated = [r for r in rows if math.isfinite(r["calibrated_mae_deg"])]
    out["samples_evaluated"] = len(evaluated)
    if evaluated:
        ideal = np.array([r["ideal_mae_deg"] for r in evaluated])
        cal = np.array([r["calibrated_mae_deg"] for r in evaluated])
        out["calibrated_better_fraction"] = float(np.mean(cal < ideal))
        out["sensitivity_spearman"] = {t: sensitivity(rows, t) for t in ("ideal_mae_deg", "calibrated_mae_deg")}
        notes = {t: sensitivity_undefined(rows, t) for t in ("ideal_mae_deg", "calibrated_mae_deg")}
        if any(notes.values()):
            out["sensitivity_undefined"] = notes
    if rows and "design" in rows[0]:
        from spm_mechanism.studies.study_design import ranking

        out["ranking"] = ranking(list(rows), settings)
    if engine is not None:
        e = dict(engine)
        if e.get("samples"):
            e["samples_per_second"] = e["samples"] / e["run_seconds"] if e.get("run_seconds") else None
            e["mean_step_seconds"] = {k: v / e["samples"] for k, v in e.get("steps", {}).items()}
        out["engine"] = e
    out["settings"] = settings
    return out


# --------------------------------------------------------------------------- figures and report.md


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> None:
    """A figure into the study's own folder (recognised by its study.json), replacing the last one."""
    from spm_mechanism.files import png_bytes, write_into

    write_into(path.parent, path.name, png_bytes(fig))


def plot_histograms(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    """Histograms of the pointing error (workspace mean per sample) with each model, log scale."""
    plt = _pyplot()
    rows = [r for r in rows if math.isfinite(r["calibrated_mae_deg"])]
    ideal = np.array([r["ideal_mae_deg"] for r in rows])
    cal = np.array([r["calibrated_mae_deg"] for r in rows])
    both = np.concatenate([ideal, cal])
    both = both[both > 0]
    lo, hi = (both.min(), both.max()) if len(both) else (1e-3, 1.0)
    bins = np.geomspace(lo * 0.9, hi * 1.1, 40)
    from matplotlib.ticker import MaxNLocator

    fig, ax = plt.subplots(figsize=(7, 4))
    a, _, _ = ax.hist(ideal, bins=bins, alpha=0.6, label=f"ideal kinematics (median {np.median(ideal):.3g} deg)")
    b, _, _ = ax.hist(cal, bins=bins, alpha=0.6, label=f"calibrated model (median {np.median(cal):.3g} deg)")
    ax.set_xscale("log")
    ax.set_xlabel("pointing error, mean over the workspace (deg)")
    ax.set_ylabel("samples")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts: no 1.25 samples
    # Headroom above the tallest bar for the legend, so it covers none.
    ax.set_ylim(0, 1.35 * max(float(np.max(a, initial=0)), float(np.max(b, initial=0)), 1.0))
    ax.set_title(f"{len(rows)} fabricated mechanisms")
    ax.legend(loc="upper center", ncol=2, fontsize=8, frameon=False)
    _save(fig, path)
    plt.close(fig)
    return path


def plot_sensitivity(sens: dict[str, dict[str, float]], path: Path) -> Path:
    """Bars of the rank correlation of each error source with the error of each model."""
    plt = _pyplot()
    sources = list(SOURCE_COLUMNS)
    x = np.arange(len(sources))
    fig, ax = plt.subplots(figsize=(7, 4))
    for k, (target, label) in enumerate((("ideal_mae_deg", "ideal kinematics"), ("calibrated_mae_deg", "calibrated model"))):
        v = np.array([np.nan if sens.get(target, {}).get(s) is None else sens[target][s] for s in sources], float)
        ax.bar(x + (k - 0.5) * 0.38, np.nan_to_num(v), width=0.38, label=label)
        for xi in (x + (k - 0.5) * 0.38)[~np.isfinite(v)]:  # undefined (report.md says why): no bar, a word
            ax.text(xi, 0.03, "n/a", ha="center", va="bottom", fontsize=7, rotation=90)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(x, [s.replace("_", " ") for s in sources], rotation=15)
    ax.set_ylabel("Spearman correlation with pointing error")
    ax.set_ylim(-1, 1)
    ax.set_title("Which fabrication error matters most")
    ax.legend(loc="best")
    _save(fig, path)
    plt.close(fig)
    return path


def _stat(s: dict[str, Any], key: str) -> str:
    v = s.get(key)
    if not v:
        return "n/a"
    return f"{v['value']:.3g} [{v['ci'][0]:.3g}, {v['ci'][1]:.3g}]"


def write_report(out: Path, rows: Sequence[dict[str, Any]], summary: dict[str, Any], *, title: str) -> Path:
    """``OUT/report.md`` with ``OUT/histogram.png`` and ``OUT/sensitivity.png`` beside it."""
    from spm_mechanism.files import write_into

    lines = [f"# {title}", ""]
    n, req = summary["samples_done"], summary["samples_requested"]
    lines.append(f"{n} of {req} samples, seed {summary['seed']}" + ("" if summary["complete"] else " (incomplete: `--resume` continues)") + ".")
    lines.append("")
    if not summary.get("samples_evaluated"):
        lines.append("No samples with tolerance figures yet.")
    else:
        plot_histograms(rows, out / "histogram.png")
        plot_sensitivity(summary["sensitivity_spearman"], out / "sensitivity.png")
        conf = int(round(100 * summary["confidence"]))
        lines += [
            f"Pointing error over the workspace (deg), with {conf}% bootstrap confidence intervals "
            f"({summary['bootstrap_resamples']} resamples):", "",
            "| figure | p5 | p50 | p95 | mean |", "|---|---|---|---|---|",
        ]  # fmt: skip
        for c in RESULTS:
            s = summary["statistics"].get(c, {})
            lines.append(f"| `{c}` | {_stat(s, 'p5')} | {_stat(s, 'p50')} | {_stat(s, 'p95')} | {_stat(s, 'mean')} |")
        lines += ["", f"The calibrated model beats the ideal kinematics on {100 * summary['calibrated_better_fraction']:.1f}% of the samples.",
                  "", "![pointing error histograms](histogram.png)", "",
                  "## Sensitivity", "",
                  "Spearman rank correlation of each error source's drawn magnitude (rms over its draws) with the error:", "",
                  "| source | ideal kinematics | calibrated model |", "|---|---|---|"]  # fmt: skip
        sens, why = summary["sensitivity_spearman"], summary.get("sensitivity_undefined", {})
        for s in SOURCE_COLUMNS:
            cells = []
            for target in ("ideal_mae_deg", "calibrated_mae_deg"):
                v = sens[target].get(s, math.nan)
                cells.append(f"{v:+.2f}" if v is not None and math.isfinite(v)
                             else f"n/a: {why.get(target, {}).get(s, 'undefined')}")  # fmt: skip
            lines.append(f"| {s} | {cells[0]} | {cells[1]} |")
        lines += ["", "![sensitivity](sensitivity.png)", ""]
    if summary.get("ranking"):
        lines += _ranking_lines(summary["ranking"])
    e = summary.get("engine")
    if e:
        lines += ["## Engine", "", f"- scheduler: {e.get('scheduler')}, worker threads at start: {e.get('worker_threads_at_start')}",
                  f"- this run: {e.get('samples', 0)} samples in {e.get('run_seconds', 0):.1f} s after the cluster was up "
                  f"({e.get('wall_seconds', 0):.1f} s in all)"
                  + (f" ({e['samples_per_second']:.3g} samples/s)" if e.get("samples_per_second") else ""),
                  f"- hosts (samples): {', '.join(f'{h} ({k})' for h, k in sorted(e.get('hosts', {}).items()))}"]  # fmt: skip
        if e.get("mean_step_seconds"):
            lines.append("- mean seconds per sample: " + ", ".join(f"{k} {v:.3f}" for k, v in e["mean_step_seconds"].items()))
        lines.append("")
    return write_into(out, "report.md", "\n".join(lines).encode("utf-8"))


def _ranking_lines(table: list[dict[str, Any]]) -> list[str]:
    lines = ["## Designs ranked by robustness", "",
             "By the 95th percentile of the calibrated model's pointing error over each design's samples (deg); designs "
             "whose hinges cannot make their workspace's folds come after, then those whose links collide in the workspace (or could not be swept), "
             "then those straining their flexible layers past the limit, and designs whose loop does not close over the study's servo squares "
             "last, with their kinematic and hinge figures only.", "",
             "| rank | design | alpha1..5 (deg) | gap (mm) | width (mm) | layup | calibrated p50 / p95 | ideal p50 / p95 "
             "| workspace (sr) | singularity margin | max fold / hinge range (deg) | bending (N mm/rad) | strain ratio "
             "| poses colliding |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for e in table:
        alphas = "/".join(f"{e[f'alpha{i}_deg']:g}" for i in range(1, 6))
        pair = lambda a, b: f"{a:.3g} / {b:.3g}" if math.isfinite(a) else "n/a"  # noqa: E731
        lines.append(
            f"| {e['rank']} | {e['design']} | {alphas} | {e['hinge_gap_mm']:g} | {e['hinge_width_mm']:g} | {e['layup']} "
            f"| {pair(e['calibrated_p50_deg'], e['calibrated_p95_deg'])} | {pair(e['ideal_p50_deg'], e['ideal_p95_deg'])} "
            f"| {e['workspace_sr']:.3f} | {e['singularity_margin']:.3f} | {e['max_fold_deg']:.0f} / {e['hinge_range_deg']:.0f}"
            f"{'' if e['hinge_range_ok'] else ' (short)'} | {e['bending_stiffness_nmm_per_rad']:.3g} "
            f"| {e['worst_strain_ratio']:.2f}{' (over limit)' if e['worst_strain_ratio'] > 1 else ''} "
            f"| {_share(e.get('collision_fraction', math.nan))}{' (note)' if e.get('collision_note') else ''} |"
        )
    notes = [f"- design {e['design']}: {e[k]}" for e in table for k in ("tolerance_note", "collision_note") if e.get(k)]
    if notes:
        lines += ["", "Where a figure is n/a:", "", *notes]
    return [*lines, ""]


def _share(v: float) -> str:
    return f"{100.0 * v:.0f} %" if v is not None and math.isfinite(v) else "n/a"


def write_summary(out: Path, summary: dict[str, Any]) -> Path:
    """``OUT/summary.json``, atomically."""
    from spm_mechanism.files import write_into

    text = json.dumps(_clean(summary), indent=2, sort_keys=True, allow_nan=False) + "\n"
    return write_into(out, "summary.json", text.encode("utf-8"))


def _clean(v: Any) -> Any:
    """``v`` with non-finite floats as ``None`` (JSON has no NaN)."""
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
