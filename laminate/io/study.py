"""Hinge-study output: the CSV table, JSON records and the PNG plots.

Everything a study writes goes into a temporary folder beside the destination and
is moved into place only when complete (:func:`write_study`).  matplotlib (Agg) is
imported only when plots are drawn.

Columns are the keys of :meth:`laminate.hinges.Study.record`: lengths in mm,
stiffness in N mm/rad, angles in degrees only in columns ending in ``_deg``,
strains dimensionless; ``strain:<layer>`` holds each flexible layer's peak strain.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from laminate.errors import DesignError
from laminate.hinges import KINDS, Study
from laminate.io.folder import check_destination as _check
from laminate.io.folder import replace_folder, staging, write_file, write_manifest

#: Parameters a study can sweep, in the order they are preferred as plot axis.
SWEPT = ("gap", "width", "flex_thickness", "flex_length")
_LABELS = {
    "gap": "gap L (mm)",
    "width": "hinge-line length w (mm)",
    "flex_thickness": "flexible layer thickness (mm)",
    "flex_length": "castellated flexure length (mm)",
}
#: Output files of a study folder besides the optional coupon.
CSV_NAME = "hinge-study.csv"
PLOTS = ("range.png", "stiffness.png", "twist-ratio.png", "strain.png")

Progress = Callable[[int], None]


def _column(study: Study, key: str, col: np.ndarray) -> tuple[list, str]:
    """A column as a list and its %-format: names for the coded columns, %.6g for numbers."""
    if key == "layup":
        return [study.layups[i] for i in col.tolist()], "%s"
    if key in ("kind", "type"):
        return [KINDS[i] for i in col.tolist()], "%s"
    if key == "limiting_layer":
        return [study.layer_names[i] for i in col.tolist()], "%s"
    if col.dtype == bool:
        return np.where(col, "true", "false").tolist(), "%s"
    return col.tolist(), "%.6g"  # NaN (a layer the layup lacks) prints as nan


def _chunks(n: int, size: int) -> Iterator[slice]:
    for start in range(0, n, size):
        yield slice(start, min(n, start + size))


def _keys(study: Study) -> list[str]:
    """Output columns: the study's, with ``type`` (the ``--type`` option's name) beside ``kind``."""
    keys = list(study.columns)
    if "kind" in keys:
        keys.insert(keys.index("kind") + 1, "type")
    return keys


def _col(study: Study, key: str) -> np.ndarray:
    return study.columns["kind" if key == "type" else key]


def csv_text(study: Study, progress: Progress | None = None, chunk: int = 50_000) -> Iterator[str]:
    """The study as CSV, in pieces (header first); ``progress(rows)`` after each piece.

    Unless a layup or layer name holds a comma, quote or newline, rows are
    formatted directly, several times faster than the csv module.  The hinge
    type is in ``kind`` and, named like the ``--type`` option, in ``type``.
    """
    keys = _keys(study)
    # Names with a comma, quote or newline need the csv module's quoting.
    plain = not any(c in name for name in (*study.layups, *study.layer_names) for c in ',"\n\r')
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(keys)
    yield buf.getvalue()
    for sl in _chunks(len(study), chunk):
        cols = [_column(study, k, _col(study, k)[sl]) for k in keys]
        if plain:
            fmt = ",".join(f for _, f in cols)
            yield "".join(fmt % row + "\n" for row in zip(*(c for c, _ in cols)))
        else:
            buf = io.StringIO()
            csv.writer(buf, lineterminator="\n").writerows(
                zip(*([c if f == "%s" else [f % v for v in c] for c, f in cols])))
            yield buf.getvalue()
        if progress is not None:
            progress(sl.stop - sl.start)


def json_records(study: Study, progress: Progress | None = None, chunk: int = 50_000) -> Iterator[str]:
    """The study as one JSON list of :meth:`~laminate.hinges.Study.record` dicts, in pieces."""
    keys = [k for k in _keys(study) if not k.startswith("strain:")]
    layers = [k for k in study.columns if k.startswith("strain:")]
    yield "["
    sep = "\n"
    for sl in _chunks(len(study), chunk):
        cols = []
        for k in keys:
            col = _col(study, k)[sl]
            if k in ("layup", "kind", "type", "limiting_layer"):
                cols.append(_column(study, k, col)[0])
            else:
                cols.append(col.tolist())  # bools stay bools, numbers become floats
        strains = [study.columns[k][sl].tolist() for k in layers]
        names = [k[7:] for k in layers]
        parts = []
        for row, srow in zip(zip(*cols), zip(*strains)):  # every layup has a flexible layer
            rec = dict(zip(keys, row))
            rec["layer_strain"] = {n: v for n, v in zip(names, srow) if v == v}  # drop NaN
            try:
                text = json.dumps(rec, allow_nan=False)
            except ValueError:  # a figure that is no number: null, as JSON has no NaN
                text = json.dumps({k: None if isinstance(v, float) and not math.isfinite(v) else v
                                   for k, v in rec.items()}, allow_nan=False)
            parts.append(sep + text)
            sep = ",\n"
        yield "".join(parts)
        if progress is not None:
            progress(sl.stop - sl.start)
    yield "\n]\n"


def swept_parameter(study: Study, flex_swept: bool = False) -> str:
    """The swept parameter with the most distinct values (ties: the order of :data:`SWEPT`).

    ``flex_length`` counts only when it was swept itself (``flex_swept``): by
    default a castellated flexure is half its gap, a derived value.
    """
    names = SWEPT if flex_swept else SWEPT[:-1]
    counts = {k: np.unique(_group_column(study, k)).size for k in names}
    return max(names, key=lambda k: (counts[k], -SWEPT.index(k)))


def _group_column(study: Study, k: str) -> np.ndarray:
    col = study.columns[k].astype(float)
    if k == "flex_length":
        # Only castellated hinges have a flexure length of their own.
        col = np.where(study.columns["kind"] == KINDS.index("castellated"), col, 0.0)
    return col


def _series(study: Study, x: str, max_series: int, flex_swept: bool) -> list[tuple[str, np.ndarray]]:
    """Up to ``max_series`` groups of variants that differ only in ``x``, with labels."""
    others = [k for k in ("layup", "kind", *SWEPT[:-1], *(SWEPT[-1:] if flex_swept else ())) if k != x]
    keys = np.stack([_group_column(study, k) for k in others], axis=1)
    uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    pick = np.unique(np.linspace(0, len(uniq) - 1, min(max_series, len(uniq))).round().astype(int))
    out = []
    for gi in pick:
        idx = np.flatnonzero(inverse == gi)
        idx = idx[np.argsort(study.columns[x][idx], kind="stable")]
        row = uniq[gi]
        parts = []
        for k, v in zip(others, row):
            if k == "layup":
                if len(study.layups) > 1:
                    parts.append(study.layups[int(v)])
            elif k == "kind":
                if np.unique(study.columns["kind"]).size > 1:
                    parts.append(KINDS[int(v)])
            elif np.unique(_group_column(study, k)).size > 1 and not (k == "flex_length" and v == 0.0):
                parts.append(f"{k.replace('_', ' ')} {v:g}")
        out.append((", ".join(parts) or "all", idx))
    return out


#: Strain plot: a colour per flexible layer (its limit a dotted line of the same colour), a line style
#: per series of variants; the target stays black and dashed.
_LAYER_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink")
_SERIES_STYLES = ("-", (0, (5, 2)), (0, (3, 1, 1, 1)), (0, (1, 1)), (0, (8, 2, 2, 2)), (0, (3, 3)),
                  (0, (5, 1, 1, 1, 1, 1)), (0, (1, 3)))  # as many as plots() draws series


def _strain_layers(study: Study) -> list[tuple[str, str, float]]:
    """``(layers, column, limit)`` per flexible layer; layers of one material at one strain (the two
    fabrics of the paper's stack, either side of the polyester) share a curve."""
    out: list[tuple[str, str, float]] = []
    for layer, lim in zip(study.layer_names, study.strain_limits):
        key = f"strain:{layer}"
        same = next((k for k, (names, col, other) in enumerate(out) if (other == lim or (other != other and lim != lim))
                     and np.allclose(study.columns[col], study.columns[key], rtol=1e-9, atol=0, equal_nan=True)), None)
        if same is None:
            out.append((layer, key, lim))
        else:
            names, col, other = out[same]
            out[same] = (f"{names}, {layer}", col, other)
    return out


def _strain_curves(ax: Any, study: Study, x: str, groups: list[tuple[str, np.ndarray]],
                   meets: np.ndarray | None) -> tuple[list[Any], list[Any]]:
    """Each flexible layer's peak strain against the swept parameter, with its own material's limit.

    Returns the legend handles: one per layer (its colour, its limit), one per series (its style).
    """
    from matplotlib.lines import Line2D

    layers, series = [], []
    for k, (names, col, lim) in enumerate(_strain_layers(study)):
        colour = _LAYER_COLOURS[k % len(_LAYER_COLOURS)]
        for g, (label, idx) in enumerate(groups):
            xs, ys = study.columns[x][idx], study.columns[col][idx]
            ax.plot(xs, ys, color=colour, linestyle=_SERIES_STYLES[g % len(_SERIES_STYLES)],
                    marker="." if len(idx) < 60 else None)
            good = meets[idx] if meets is not None else np.zeros(idx.size, dtype=bool)
            if np.any(good):
                ax.scatter(xs[good], ys[good], s=36, facecolors="none", edgecolors=colour, linewidths=1.2)
        if lim == lim:  # a material without a limit has no line
            ax.axhline(lim, color=colour, linestyle=":", linewidth=1.4)
        layers.append(Line2D([], [], color=colour, label=names + (f": {lim:g}" if lim == lim else ": no limit given")))
    if len(groups) > 1:
        series = [Line2D([], [], color="0.3", linestyle=_SERIES_STYLES[g % len(_SERIES_STYLES)], label=label)
                  for g, (label, _) in enumerate(groups)]
    return layers, series


def plots(study: Study, target_range_deg: float | None = None, max_strain: float | None = None,
          max_series: int = 8, flex_swept: bool = False) -> dict[str, bytes]:
    """PNG plots of range, bending stiffness, twist ratio and peak strain against the swept parameter.

    Targets are drawn as dashed lines; variants that meet them are ringed.
    """
    from matplotlib.figure import Figure  # no pyplot: no global figure state, Agg for PNG

    if len(study) == 0:
        raise DesignError("hinge study: no variants to plot")
    x = swept_parameter(study, flex_swept)
    groups = _series(study, x, max_series, flex_swept)
    meets = study.columns["meets_target"]
    has_target = target_range_deg is not None or max_strain is not None
    specs = [
        ("range.png", "range_deg", "range of motion, both ways (deg)", "Range of motion", target_range_deg, False),
        ("stiffness.png", "bending_stiffness", "bending stiffness (N mm/rad)", "Bending stiffness", None, True),
        ("twist-ratio.png", "twist_ratio", "twist / bending stiffness", "Twist ratio (higher twists less)", None, True),
        ("strain.png", "peak_strain", "peak bending strain", "Peak strain at the evaluated fold", max_strain, False),
    ]
    out: dict[str, bytes] = {}
    for name, key, ylabel, title, target, logy in specs:
        # (the strain plot's legends go beside its axes, where the constrained layout leaves them room)
        fig = Figure(figsize=(7.0, 4.5), dpi=110, layout="constrained" if key == "peak_strain" else None)
        ax = fig.subplots()
        if key == "peak_strain":
            fig.set_size_inches(9.0, 4.5)
            handles = _strain_curves(ax, study, x, groups, meets if has_target else None)
            ylabel, title = "peak bending strain", "Peak strain of each flexible layer at the evaluated fold"
        for label, idx in groups if key != "peak_strain" else ():
            xs, ys = study.columns[x][idx], study.columns[key][idx]
            (line,) = ax.plot(xs, ys, marker="." if len(idx) < 60 else None, label=label)
            good = meets[idx] if has_target else np.zeros(idx.size, dtype=bool)
            if np.any(good):
                ax.scatter(xs[good], ys[good], s=36, facecolors="none", edgecolors=line.get_color(), linewidths=1.2)
        if target is not None:
            ax.axhline(target, color="k", linestyle="--", linewidth=1.0, label=f"target {target:g}")
        if has_target:
            ax.scatter([], [], s=36, facecolors="none", edgecolors="k", label="meets targets")
        if logy and np.all(study.columns[key] > 0):
            ax.set_yscale("log")
        ax.set_xlabel(_LABELS[x])
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        if key == "peak_strain":
            layers, series = handles
            extra, _ = ax.get_legend_handles_labels()  # the target and "meets targets"
            fig.legend(handles=[*layers, *extra], fontsize=7, loc="outside right upper",
                       title="layer: its limit (dotted)", title_fontsize=7)
            if series:
                fig.legend(handles=series, fontsize=7, loc="outside right lower", title="series", title_fontsize=7)
        else:
            ax.legend(fontsize=7, loc="best")
            fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
        out[name] = buf.getvalue()
    return out


KIND = "laminate hinge-study"


def check_destination(out: Path) -> None:
    """Refuse, before any work, an ``out`` that exists and is not an earlier study."""
    _check(out, KIND)


def write_study(study: Study, out_dir: str | os.PathLike[str], *, target_range_deg: float | None = None,
                max_strain: float | None = None, progress: Progress | None = None,
                extra: Callable[[Path], None] | None = None, flex_swept: bool = False,
                manifest: dict[str, object] | None = None) -> Path:
    """Write ``hinge-study.csv``, the plots and ``manifest.json`` into ``out_dir`` atomically.

    ``extra(tmp)`` may add more to the folder before it moves into place (the
    coupon); if anything fails nothing is left behind.  ``manifest`` adds keys
    (the study's parameters) to the manifest.
    """
    from laminate.io.manifest import header, rounded

    out = Path(out_dir)
    doc = {**header(KIND), **rounded(dict(manifest or {})), "variants": len(study)}
    with staging(out, KIND) as tmp:
        write_file(tmp, CSV_NAME, csv_text(study, progress))  # str chunks, written as they come
        for name, data in plots(study, target_range_deg, max_strain, flex_swept=flex_swept).items():
            write_file(tmp, name, data)
        if extra is not None:
            extra(tmp)
        write_manifest(tmp, doc)
        replace_folder(tmp, out, KIND)
    return out


def read_csv(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    """Rows of a study CSV as dicts of strings (for checks and notebooks)."""
    from laminate.io.reader import read_text

    return list(csv.DictReader(io.StringIO(read_text(path, "data_bytes"), newline="")))


__all__ = ["CSV_NAME", "PLOTS", "SWEPT", "csv_text", "json_records", "plots", "read_csv", "toml_text",
           "check_destination",
           "swept_parameter", "write_study"]


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        if not math.isfinite(float(v)):
            raise DesignError(f"coupon: cannot write {v!r} to TOML")
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a valid TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise DesignError(f"coupon: cannot write {type(v).__name__} to TOML")


def toml_text(mapping: dict[str, object], header: str = "") -> str:
    """A design mapping as TOML: top-level values, tables of values, arrays of tables.

    Nested tables one level down (``notes.labels``) become ``[[notes.labels]]``.

    >>> print(toml_text({"name": "x", "sheet": {"margin": 8.0}, "bodies": [{"name": "a"}]}).strip())
    name = "x"
    <BLANKLINE>
    [sheet]
    margin = 8.0
    <BLANKLINE>
    [[bodies]]
    name = "a"
    """
    lines = [f"# {header}"] if header else []
    tables: list[tuple[str, dict]] = []
    arrays: list[tuple[str, list]] = []
    for key, v in mapping.items():
        if isinstance(v, dict):
            tables.append((key, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            arrays.append((key, v))
        else:
            lines.append(f"{key} = {_toml_value(v)}")
    for key, table in tables:
        plain = {k: x for k, x in table.items() if not (isinstance(x, list) and x and all(isinstance(y, dict) for y in x))}
        if plain:
            lines += ["", f"[{key}]"] + [f"{k} = {_toml_value(x)}" for k, x in plain.items()]
        for k, x in table.items():
            if k not in plain:
                arrays.append((f"{key}.{k}", x))
    for key, items in arrays:
        for item in items:
            lines += ["", f"[[{key}]]"] + [f"{k} = {_toml_value(x)}" for k, x in item.items()]
    return "\n".join(lines) + "\n"
