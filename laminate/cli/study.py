"""``laminate hinge-study``: sweep hinge parameters, write a table and plots, mark targets.

Only typer, the standard library and :mod:`laminate.limits` are imported here; numpy, the
model and the plotting load inside the command, so ``laminate --help`` stays fast.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Annotated, Optional

import typer

from laminate.limits import LIMITS

#: Largest grid a study evaluates (memory: about 200 bytes per variant): ``LIMITS.study_variants``.
MAX_VARIANTS = LIMITS.study_variants
#: Shortest length a sweep takes, mm (the merge tolerance: shorter divides by nearly zero).
MIN_LENGTH_MM = 1e-6
#: Larger grids are evaluated in chunks behind a progress bar.
CHUNK_VARIANTS = 2_000_000


class StudyInputError(ValueError):
    """A command-line value the study cannot use (a one-line message)."""


def parse_values(flag: str, text: str, *, positive: bool = True) -> list[float]:
    """Numbers from ``A:B:STEP`` ranges (both ends included) and ``,``-separated lists.

    >>> parse_values("--gap", "0.5:1:0.25")
    [0.5, 0.75, 1.0]
    >>> parse_values("--width", "10,20")
    [10.0, 20.0]
    >>> parse_values("--gap", "1,2:3:0.5")
    [1.0, 2.0, 2.5, 3.0]
    """
    out: list[float] = []
    items = [s.strip() for s in text.split(",")]
    if not text.strip() or any(not s for s in items):
        raise StudyInputError(f"{flag} '{text}': empty value (use numbers, A,B,C or START:STOP:STEP)")
    for item in items:
        fields = item.split(":")
        try:
            nums = [float(f) for f in fields]
        except ValueError:
            raise StudyInputError(f"{flag} '{item}': not a number or START:STOP:STEP range") from None
        if not all(math.isfinite(v) for v in nums):
            raise StudyInputError(f"{flag} '{item}': values must be finite")
        if len(nums) == 1:
            out.append(nums[0])
            continue
        if len(nums) != 3:
            raise StudyInputError(f"{flag} '{item}': a range is START:STOP:STEP (got {len(nums)} fields)")
        start, stop, step = nums
        if step <= 0.0:
            raise StudyInputError(f"{flag} '{item}': step {step:g} must be positive")
        if stop < start:
            raise StudyInputError(f"{flag} '{item}': stop {stop:g} is below start {start:g}")
        n = math.floor((stop - start) / step + 1e-9) + 1
        if n > MAX_VARIANTS or n + len(out) > MAX_VARIANTS:
            raise StudyInputError(f"{flag} '{item}': {n} values, more than the limit of {MAX_VARIANTS} "
                                  "(variants per study); use a coarser step")
        out.extend(round(start + i * step, 12) for i in range(n))
    if positive:
        for v in out:
            if v <= 0.0:
                raise StudyInputError(f"{flag}: {v:g} mm must be positive")
            if not MIN_LENGTH_MM <= v <= LIMITS.length_mm:
                raise StudyInputError(f"{flag}: {v:g} mm is outside [{MIN_LENGTH_MM:g}, {LIMITS.length_mm:g}] mm "
                                      f"(lengths are bounded to what a laser bed holds, 10 m)")
    return out


def parse_max_strain(text: str) -> float | str:
    """``--max-strain``: a strain (``0.03`` or ``3%``) or ``limit`` (each material's own).

    >>> parse_max_strain("3%"), parse_max_strain("0.05"), parse_max_strain("limit")
    (0.03, 0.05, 'limit')
    """
    t = text.strip().lower()
    if t == "limit":
        return "limit"
    try:
        v = float(t[:-1]) / 100.0 if t.endswith("%") else float(t)
    except ValueError:
        raise StudyInputError(f"--max-strain '{text}': give a strain (0.03 or 3%) or 'limit'") from None
    if not (v > 0.0 and math.isfinite(v)):
        raise StudyInputError(f"--max-strain '{text}': must be positive")
    if not 1e-9 <= v <= 1.0:
        raise StudyInputError(f"--max-strain '{text}': a strain between 1e-9 and 1 (100%)")
    return v


def _layups(text: str) -> list:
    """Layups from preset names and design files (their layup), comma-separated."""
    import dataclasses

    from laminate.layup import PRESETS
    from laminate.loading import load_design

    out = []
    for item in (s.strip() for s in text.split(",")):
        if not item:
            raise StudyInputError(f"--layup '{text}': empty name")
        if item in PRESETS:
            out.append(PRESETS[item])
            continue
        path = Path(item)
        if path.suffix in (".toml", ".py") or path.exists():
            lay = load_design(path).layup
            label = lay.name if lay.name != "custom" else path.stem
            out.append(dataclasses.replace(lay, name=label))
            continue
        raise StudyInputError(
            f"--layup '{item}': unknown preset and not a design file (presets: {', '.join(sorted(PRESETS))})")
    names = [lay.name for lay in out]
    if len(set(names)) != len(names):
        raise StudyInputError(f"--layup '{text}': a layup is named twice ({', '.join(names)})")
    return out


def target_shortfall(study, target_range: float | None, max_strain: float | str | None) -> str:
    """Which target no variant meets, and by how much (for a study where none meets them all).

    Compares the best variant for each target with it; if each is met by some
    variant but never together, says so with the best range among the variants
    within the strain target.
    """
    import numpy as np

    cols = study.columns
    parts = []
    ok = np.ones(len(study), dtype=bool)
    if target_range is not None:
        best = float(np.max(cols["range_deg"]))
        hit = cols["range_deg"] >= target_range * (1 - 1e-9)
        ok &= hit
        if not hit.any():
            parts.append(f"--range {target_range:g} deg: the widest range is {best:.1f} deg "
                         f"({target_range - best:.1f} deg short)")
    if max_strain == "limit":
        i = int(np.argmin(cols["strain_ratio"]))
        hit = cols["strain_ratio"] <= 1.0
        ok_strain = hit
        if not hit.any():
            layer = study.layer_names[int(cols["limiting_layer"][i])]
            strain = float(cols[f"strain:{layer}"][i])
            parts.append(f"--max-strain limit: the lowest limit ratio is {float(cols['strain_ratio'][i]):.2f} "
                         f"(layer {layer} at strain {strain:.3g}, {100 * (float(cols['strain_ratio'][i]) - 1):.0f}% "
                         f"over its limit)")
    elif max_strain is not None:
        low = float(np.min(cols["peak_strain"]))
        hit = cols["peak_strain"] <= max_strain
        ok_strain = hit
        if not hit.any():
            parts.append(f"--max-strain {max_strain:g}: the lowest peak strain is {low:.3g} "
                         f"({low / max_strain:.2f}x the target)")
    else:
        ok_strain = np.ones(len(study), dtype=bool)
    if not parts and target_range is not None and max_strain is not None:
        within = ok_strain
        best = float(np.max(cols["range_deg"][within])) if within.any() else float("nan")
        parts.append(f"each target is met by some variants but none meets both: within the strain target the "
                     f"widest range is {best:.1f} deg ({target_range - best:.1f} deg short of --range {target_range:g})")
    return "no variant meets the targets: " + "; ".join(parts)


def _summary(study, seconds: float, out: Path | None, targets: bool,
             target_range: float | None = None, max_strain: float | str | None = None) -> None:
    import numpy as np
    from rich.table import Table

    from laminate.cli._common import console as make_console

    console = make_console(stderr=out is None)
    cols = study.columns
    n = len(study)
    meets = cols["meets_target"]
    head = f"{n} variants in {seconds * 1e3:.0f} ms"
    if study.skipped:
        head += f" ({study.skipped} castellated combinations with flex length > gap skipped)"
    if targets:
        head += f"; {int(meets.sum())} meet the targets"
        if not meets.any():
            head += "\n" + target_shortfall(study, target_range, max_strain)
    idx = np.flatnonzero(meets) if targets else np.arange(n)
    if targets and idx.size:
        # Most twist-resistant first among those that meet the targets.
        idx = idx[np.argsort(-cols["twist_ratio"][idx], kind="stable")][:10]
        title = "best twist ratio among variants meeting the targets"
    else:
        idx = np.unique(np.linspace(0, n - 1, min(n, 10)).round().astype(int))
        title = "a sample of the variants"
    t = Table(title=f"{head}\n{title}")
    for c in ("layup", "type", "gap mm", "width mm", "flex mm", "range deg", "k N mm/rad", "twist ratio",
              "limiting layer", "strain", "limit ratio", "drift mm"):
        t.add_column(c)
    for i in idx:
        r = study.record(int(i))
        # Strain and limit ratio of one layer: the one closest to its limit.
        layer = str(r["limiting_layer"])
        strain = r["layer_strain"][layer]  # type: ignore[index]
        t.add_row(str(r["layup"]), str(r["kind"]), f"{r['gap']:.3g}", f"{r['width']:.3g}", f"{r['flex_length']:.3g}",
                  f"{r['range_deg']:.1f}", f"{r['bending_stiffness']:.3g}", f"{r['twist_ratio']:.3g}",
                  layer, f"{strain:.3g}", f"{r['strain_ratio']:.2f}", f"{r['axis_drift']:.3f}")
    console.print(t)
    if out is not None:
        console.print(f"wrote {out}/")


def hinge_study_cmd(
    layup: Annotated[str, typer.Option(help="Preset name(s) or design file(s) whose layup to use, comma-separated.")] = "paper",
    gap: Annotated[str, typer.Option(help="Gap L across the hinge line, mm: START:STOP:STEP and/or a,b,c.")] = "0.5:4:0.1",
    width: Annotated[str, typer.Option(help="Hinge-line length w, mm (same forms).")] = "10",
    flex_thickness: Annotated[Optional[str], typer.Option(
        help="Thickness of each layup's stiffest flexible layer, mm (default: the layup's).")] = None,
    hinge_type: Annotated[str, typer.Option("--type", help="Hinge types: simple, castellated, or both (the CSV's type and kind columns).")] = "simple",
    flex_length: Annotated[Optional[str], typer.Option(
        help="Castellated hinges: free flexure length, mm (default gap/2); longer than the gap is skipped.")] = None,
    target_range: Annotated[Optional[float], typer.Option(
        "--range", help="Target range of motion both ways, deg (also the fold strain is evaluated at).")] = None,
    max_strain: Annotated[Optional[str], typer.Option(
        help="Target peak strain of every flexible layer: 0.03, 3%, or 'limit' (each material's limit).")] = None,
    fold: Annotated[Optional[float], typer.Option(
        help="Fold, deg, at which strain and axis drift are evaluated (default --range, else each variant's range).")] = None,
    unbonded: Annotated[bool, typer.Option(
        "--unbonded", help="Flexible layers bend independently (no adhesive between them in the gap).")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="Print the records as JSON on stdout (files only with --out).")] = False,
    out: Annotated[Optional[Path], typer.Option(help="Output folder (default output/hinge-study/).")] = None,
    coupon: Annotated[bool, typer.Option(
        "--coupon", help="Also write a test-coupon design (coupon.toml) and build its cut files into OUT/coupon/.")] = False,
) -> None:
    """Sweep hinge gap, width, flexible thickness, layup and type; write a CSV and plots.

    Lengths are mm, stiffness N mm/rad, angles deg on the command line and in
    ``*_deg`` columns.  Variants that meet --range and --max-strain are marked.
    """
    from laminate.errors import DesignError

    try:
        _run(layup, gap, width, flex_thickness, hinge_type, flex_length, target_range, max_strain, fold,
             unbonded, json_out, out, coupon)
    except (DesignError, StudyInputError, ValueError) as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    except OSError as exc:
        from laminate.cli._common import os_error

        typer.echo(f"error: {os_error(exc, out or '')}", err=True)
        raise typer.Exit(2) from None


def _run(layup: str, gap: str, width: str, flex_thickness: str | None, hinge_type: str, flex_length: str | None,
         target_range: float | None, max_strain: str | None, fold: float | None, unbonded: bool,
         json_out: bool, out: Path | None, coupon: bool) -> None:
    from laminate import hinges

    gaps = parse_values("--gap", gap)
    widths = parse_values("--width", width)
    thick = None if flex_thickness is None else parse_values("--flex-thickness", flex_thickness)
    flex = None if flex_length is None else parse_values("--flex-length", flex_length)
    kinds = [k.strip() for k in hinge_type.split(",")]
    for k in kinds:
        if k not in hinges.KINDS:
            raise StudyInputError(f"--type '{k}': unknown hinge type (types: {', '.join(hinges.KINDS)})")
    if len(set(kinds)) != len(kinds):
        raise StudyInputError(f"--type '{hinge_type}': a type is given twice")
    if flex is not None and "castellated" not in kinds:
        raise StudyInputError("--flex-length applies to castellated hinges only (add --type castellated)")
    if target_range is not None and not (0.0 < target_range <= 180.0):
        raise StudyInputError(f"--range {target_range:g} deg must be in (0, 180]")
    if fold is not None and not (0.0 <= fold <= 180.0):
        raise StudyInputError(f"--fold {fold:g} deg must be in [0, 180]")
    strain_target = None if max_strain is None else parse_max_strain(max_strain)
    lays = _layups(layup)
    folder = out if out is not None else (None if json_out else Path("output") / "hinge-study")
    if folder is not None:
        from laminate.io.study import check_destination

        check_destination(folder)
    per_kind = [len(flex) if (k == "castellated" and flex is not None) else 1 for k in kinds]
    total = len(lays) * len(gaps) * len(widths) * (len(thick) if thick else 1) * sum(per_kind)
    if total > MAX_VARIANTS:
        raise StudyInputError(f"the sweep has {total} variants, more than the limit of {MAX_VARIANTS} "
                              "(variants per study); use coarser steps")

    rng = None if target_range is None else math.radians(target_range)
    args = dict(kinds=kinds, flex_thicknesses=thick, flex_lengths=flex,
                fold=None if fold is None else math.radians(fold), target_range=rng,
                max_strain=strain_target, bonded=not unbonded)
    t0 = time.perf_counter()
    if total <= CHUNK_VARIANTS:
        study = hinges.sweep(lays, gaps, widths, **args)
    else:
        study = _chunked_sweep(hinges, lays, gaps, widths, args, total)
    seconds = time.perf_counter() - t0
    if len(study) == 0:
        raise StudyInputError("no variants: every castellated flex length is longer than its gap")
    targets = target_range is not None or strain_target is not None

    if folder is not None:
        from laminate.io.study import write_study

        extra = None
        if coupon:
            extra = _coupon_writer(hinges, study, lays, thick, targets)
        params = {"layup": layup, "gap": gap, "width": width, "flex_thickness": flex_thickness, "type": hinge_type,
                  "flex_length": flex_length, "range_deg": target_range, "max_strain": max_strain, "fold_deg": fold,
                  "unbonded": unbonded, "coupon": coupon}
        with _progress(len(study), "writing CSV") as advance:
            write_study(study, folder, target_range_deg=target_range,
                        max_strain=strain_target if isinstance(strain_target, float) else None,
                        progress=advance, extra=extra, flex_swept=flex is not None,
                        manifest={"params": params, "layup_files": _layup_files(layup)})
    elif coupon:
        raise StudyInputError("--coupon with --json needs --out DIR for the coupon's files")
    if json_out:
        from laminate.io.study import json_records

        with _progress(len(study), "writing JSON", err=True) as advance:
            for piece in json_records(study, advance):
                sys.stdout.write(piece)
        sys.stdout.flush()
    if not json_out:
        _summary(study, seconds, folder, targets, target_range, strain_target)
    elif targets and not study.columns["meets_target"].any():
        typer.echo("note: " + target_shortfall(study, target_range, strain_target), err=True)


def _layup_files(text: str) -> dict[str, str]:
    """sha256 of every design file a --layup names (presets have none)."""
    from laminate.io.manifest import file_sha256
    from laminate.layup import PRESETS

    out = {}
    for item in (s.strip() for s in text.split(",")):
        if item and item not in PRESETS and Path(item).is_file():
            out[item] = file_sha256(item)
    return out


def _chunked_sweep(hinges, lays, gaps, widths, args, total):
    """A large sweep in gap chunks behind a progress bar, then joined."""
    import numpy as np

    per_gap = total // len(gaps)
    step = max(1, CHUNK_VARIANTS // max(1, per_gap))
    parts = []
    with _progress(total, "evaluating", err=True) as advance:
        for i in range(0, len(gaps), step):
            chunk = gaps[i:i + step]
            parts.append(hinges.sweep(lays, chunk, widths, **args))
            advance(per_gap * len(chunk))
    first = parts[0]
    cols = {k: np.concatenate([p.columns[k] for p in parts]) for k in first.columns}
    # Chunks run in gap order inside each; a stable sort by layup and type restores
    # the order of one whole sweep (layup, type, gap, width, ...).
    order = np.lexsort((cols["kind"], cols["layup"]))
    cols = {k: v[order] for k, v in cols.items()}
    return hinges.Study(first.layups, first.layer_names, cols, sum(p.skipped for p in parts), first.strain_limits)


class _progress:
    """A rich progress bar for slow steps (more than 200 000 rows), else nothing."""

    def __init__(self, total: int, what: str, err: bool = False) -> None:
        self.total, self.what, self.err = total, what, err
        self._bar = None

    def __enter__(self):
        if self.total < 200_000:
            return lambda n: None
        from rich.console import Console
        from rich.progress import Progress

        self._bar = Progress(console=Console(stderr=True), transient=True)
        self._bar.start()
        task = self._bar.add_task(self.what, total=self.total)
        return lambda n: self._bar.advance(task, n)

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.stop()


def _coupon_writer(hinges, study, lays, thick, targets: bool):
    """The ``extra`` step of the study folder: coupon.toml and its build in coupon/."""
    import dataclasses

    import numpy as np

    from laminate.design.values import HINGE_KINDS

    if len(lays) != 1 or (thick is not None and len(thick) != 1):
        raise StudyInputError(
            f"--coupon needs one layup and one flexible thickness (got {len(lays)} layups, "
            f"{1 if thick is None else len(thick)} thicknesses)")
    lay = lays[0]
    if thick is not None:
        k = hinges.varied_layer_index(lay)
        layers = list(lay.layers)
        layers[k] = dataclasses.replace(layers[k], thickness=thick[0])
        lay = dataclasses.replace(lay, layers=tuple(layers))
    idx = np.arange(len(study))
    if targets and study.columns["meets_target"].any():
        idx = np.flatnonzero(study.columns["meets_target"])
    kinds = study.columns["kind"][idx]
    if "castellated" not in HINGE_KINDS:
        cast = kinds == hinges.KINDS.index("castellated")
        if cast.all():
            raise StudyInputError("--coupon: castellated hinges are not in the cut files yet; use --type simple")
        if cast.any():
            typer.echo(f"note: coupon leaves out {int(cast.sum())} castellated variants "
                       "(not in the cut files yet)", err=True)
        idx = idx[~cast]
    if idx.size > hinges.COUPON_MAX:
        typer.echo(f"note: coupon takes {hinges.COUPON_MAX} of {idx.size} variants, evenly spread", err=True)
        idx = idx[np.unique(np.linspace(0, idx.size - 1, hinges.COUPON_MAX).round().astype(int))]
    records = [study.record(int(i)) for i in idx]
    mapping = hinges.coupon_mapping(lay, records)

    def write(tmp: Path) -> None:
        from laminate.io import write_build
        from laminate.io.study import toml_text
        from laminate.loading import load_design
        from laminate.manufacture.process import build

        from laminate.io.folder import write_file

        text = toml_text(mapping, header=f"hinge-study coupon: {len(records)} variants of layup "
                                         f"'{lays[0].name}'; lengths mm")
        path = write_file(tmp, "coupon.toml", text.encode("utf-8"))
        write_build(build(load_design(path)), tmp / "coupon", design_file=path)

    return write


def register(app: typer.Typer) -> None:
    """Add ``hinge-study`` to the ``laminate`` command."""
    app.command("hinge-study")(hinge_study_cmd)
