"""Design studies: the tolerance evaluation of :mod:`spm_mechanism.studies.study` over a grid of designs.

A grid file (TOML) lists values of the design parameters; the designs are their
Cartesian product::

    alpha_deg = [[90, 90, 90, 90, 90], [90, 80, 90, 90, 80]]  # link angles alpha1..alpha5
    hinge_gap_mm = [2.5, 3.5]
    hinge_width_mm = [20.0, 30.0]     # flexure length along its line, centred on the links' mid radius
    layup = ["paper", "one-sided"]    # presets of `laminate layups`
    samples_per_design = 20           # optional; --samples-per-design overrides
    collision_grid = 9                # optional; poses per servo of the collision sweep (0: off)
    # [errors], [data], [workspace]: as in the errors file of `spm study tolerance`

Per design it computes, once: the singularity-free workspace (solid angle of plate
normals over the servo square +-89 deg where both singularity measures exceed 0.05),
the singularity margin over the study's workspace, the largest fold a hinge makes there,
the hinge model's figures (:func:`laminate.hinges.evaluate`: range, bending stiffness,
twist ratio, worst strain ratio at that fold), and the collision sweep of ``spm preview
--sweep`` (:func:`spm_mechanism.pattern.sweep`) over the study's workspace square on
a ``collision_grid`` x ``collision_grid`` servo grid: the fraction of its poses where links
collide (``collision_fraction``) and the largest overlap (``collision_overlap_mm3``), on
the flat pattern ``designs/spm.py`` builds for the design's link angles, layup and
hinge width (links from radius ``30 - width/2`` to ``30 + width/2``; its hinge gaps are
sized by the layup for a 180 degree fold, not by ``hinge_gap_mm``).  A design that
pattern cannot be built for (crank edges overlapping, rivets or horn holes that do not
fit) gets NaN there.  Each sample then runs the tolerance
evaluation with that hinge width (uneven kerf turns a short hinge more).  Sample ``s`` is
replicate ``s % M`` of design ``s // M`` and draws its fabrication errors from
``(seed, s % M)``: every design meets the same fabricated errors (common random numbers),
so differences between designs are the designs'.

The simulated plant (:mod:`spm_mechanism.plants.plant`) and the calibrated model take the
design's link angles.  Where its loop does not close over the data's or the
workspace's servo square, or a workspace normal is not reached, a sample gets NaN
tolerance figures and ``tolerance_evaluated`` 0, and its design is ranked last.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from spm_mechanism.studies.study import RESULTS, StudyConfig, StudyError, config_from_dict, evaluate_sample, read_toml

#: Per-design figures in each row, after the design parameters.
DESIGN_FIGURES: tuple[str, ...] = (
    "workspace_sr", "singularity_margin", "max_fold_deg", "hinge_range_deg", "hinge_range_ok",
    "bending_stiffness_nmm_per_rad", "twist_ratio", "worst_strain_ratio", "tolerance_evaluated",
    "collision_fraction", "collision_overlap_mm3",
)  # fmt: skip
DESIGN_PARAMS: tuple[str, ...] = (
    "alpha1_deg", "alpha2_deg", "alpha3_deg", "alpha4_deg", "alpha5_deg", "hinge_gap_mm", "hinge_width_mm", "layup",
)  # fmt: skip
#: Mid radius of the links of ``designs/spm.py`` (15 to 45 mm): the hinge's centre.
MID_RADIUS_MM = 30.0
_MAX_COLLISION_GRID = 201  # as spm preview --sweep


@dataclass(frozen=True, slots=True)
class Design:
    """One point of the grid (degrees and mm, as in the file)."""

    alpha_deg: tuple[float, float, float, float, float]
    hinge_gap_mm: float
    hinge_width_mm: float
    layup: str

    @property
    def right_angled(self) -> bool:
        """True when every link angle is 90 degrees (the closed-form kinematics)."""
        return all(abs(a - 90.0) < 1e-9 for a in self.alpha_deg)

    @property
    def geometry(self) -> Any:
        """The link angles as a :class:`spm_mechanism.kinematics.five_bar.Geometry` (radians)."""
        from spm_mechanism.kinematics.five_bar import Geometry

        return Geometry(*(math.radians(a) for a in self.alpha_deg))

    def params(self) -> dict[str, Any]:
        """The row's design columns."""
        out: dict[str, Any] = {f"alpha{i + 1}_deg": float(a) for i, a in enumerate(self.alpha_deg)}
        out.update(hinge_gap_mm=float(self.hinge_gap_mm), hinge_width_mm=float(self.hinge_width_mm), layup=self.layup)
        return out


@dataclass(frozen=True, slots=True)
class Grid:
    """The designs of a grid file, the samples per design and the shared study settings."""

    designs: tuple[Design, ...]
    samples_per_design: int
    config: StudyConfig
    collision_grid: int = 9

    def to_json(self) -> dict[str, Any]:
        """Settings record for ``study.json`` (what ``--resume`` checks)."""
        return {"designs": [d.params() for d in self.designs], "samples_per_design": self.samples_per_design,
                "collision_grid": self.collision_grid, **self.config.to_json()}  # fmt: skip


#: Designs one grid sweeps (each entry list, and their product).
MAX_DESIGNS = 10_000


def _list(doc: dict[str, Any], key: str, default: list[Any], where: str) -> list[Any]:
    v = doc.get(key, default)
    if not isinstance(v, list) or not v:
        raise StudyError(f"{where}: {key} must be a non-empty list, got {str(v)[:60]!r}")
    if len(v) > MAX_DESIGNS:  # counted before any entry is looked at
        raise StudyError(f"{where}: {key} has {len(v)} entries, more than the limit of {MAX_DESIGNS} (designs per grid)")
    return v


def grid_from_dict(doc: dict[str, Any], where: str = "grid file") -> Grid:
    """A :class:`Grid` from a parsed grid file (see the module docstring)."""
    from laminate.layup import preset
    from spm_mechanism.kinematics.five_bar import Geometry, KinematicsError

    known = {"alpha_deg", "hinge_gap_mm", "hinge_width_mm", "layup", "samples_per_design", "collision_grid", "errors",
             "data", "workspace"}  # fmt: skip
    extra = sorted(set(doc) - known)
    if extra:
        raise StudyError(f"{where}: unknown key {extra[0]!r}, expected some of {sorted(known)}")
    alphas = []
    for a in _list(doc, "alpha_deg", [[90.0] * 5], where):
        if not (isinstance(a, list) and len(a) == 5 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in a)):
            raise StudyError(f"{where}: each alpha_deg entry needs 5 link angles in degrees, got {a!r}")
        try:
            Geometry(*(math.radians(x) for x in a))
        except KinematicsError as exc:
            raise StudyError(f"{where}: alpha_deg {a}: {exc}") from None
        alphas.append(tuple(float(x) for x in a))
    nums = {}
    for key, default in (("hinge_gap_mm", [3.0]), ("hinge_width_mm", [30.0])):
        vals = _list(doc, key, default, where)
        for v in vals:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise StudyError(f"{where}: {key} value {v!r} must be a positive number")
        nums[key] = [float(v) for v in vals]
    for w in nums["hinge_width_mm"]:
        if w >= 2 * MID_RADIUS_MM:
            raise StudyError(f"{where}: hinge_width_mm {w:g} must be below {2 * MID_RADIUS_MM:g} (links span radii 0 to 60 mm)")
    layups = _list(doc, "layup", ["paper"], where)
    for name in layups:
        try:
            preset(str(name))
        except Exception as exc:  # DesignError: unknown preset, names the known ones
            raise StudyError(f"{where}: layup {name!r}: {' '.join(str(exc).split())}") from None
    m = doc.get("samples_per_design", 10)
    if isinstance(m, bool) or not isinstance(m, int) or m < 1:
        raise StudyError(f"{where}: samples_per_design = {m!r} must be a whole number >= 1")
    n = doc.get("collision_grid", 9)
    if isinstance(n, bool) or not isinstance(n, int) or n < 0 or n == 1 or n > _MAX_COLLISION_GRID:
        raise StudyError(f"{where}: collision_grid = {n!r}: give 0 (off) or 2 to {_MAX_COLLISION_GRID} poses per servo")
    config = config_from_dict({k: doc[k] for k in ("errors", "data", "workspace") if k in doc}, where)
    count = len(alphas) * len(nums["hinge_gap_mm"]) * len(nums["hinge_width_mm"]) * len(layups)
    if count > MAX_DESIGNS:  # before the product is made
        raise StudyError(f"{where}: {count} designs, more than the limit of {MAX_DESIGNS} (designs per grid); "
                         "split the grid")
    designs = tuple(Design(a, g, w, str(lay)) for a, g, w, lay in
                    itertools.product(alphas, nums["hinge_gap_mm"], nums["hinge_width_mm"], layups))  # fmt: skip
    return Grid(designs, m, config, n)


def load_grid(path: str | Path) -> Grid:
    """Read a grid file."""
    return grid_from_dict(read_toml(path), str(Path(path)))


def columns() -> tuple[str, ...]:
    """Column names of a design study's rows."""
    from spm_mechanism.studies import study

    return ("sample", "design", "replicate", *DESIGN_PARAMS, *DESIGN_FIGURES, *study.columns()[1:])


def _pattern(design: Design, range_deg: float) -> tuple[Any, str]:
    """The flat pattern ``designs/spm.py`` builds for ``design``, or ``None`` and why it cannot be cut."""
    from laminate.errors import DesignError
    from laminate.loading import load
    from laminate.manufacture.process import build
    from spm_mechanism.pattern import default_design

    half = 0.5 * design.hinge_width_mm
    params: dict[str, Any] = {f"alpha_{i + 1}": float(a) for i, a in enumerate(design.alpha_deg)}
    params.update(layup=design.layup, inner_radius=MID_RADIUS_MM - half, outer_radius=MID_RADIUS_MM + half,
                  workspace_deg=float(range_deg))  # fmt: skip
    try:
        return build(load(default_design(), params)), ""
    except (DesignError, ValueError) as exc:  # this pattern cannot be cut for the design
        return None, " ".join(str(exc).split())


@functools.cache
def collision_note(design: Design, range_deg: float, n: int) -> str:
    """Why the design has no collision figures (``collision_figures`` NaN), or ``""`` when it has them.

    >>> collision_note(Design((90.0,) * 5, 3.0, 30.0, "paper"), 50.0, 0)
    'no collision sweep: collision_grid = 0'
    >>> collision_note(Design((90.0,) * 5, 3.0, 10.0, "paper"), 50.0, 9)[:60]
    'its flat pattern cannot be cut: designs/spm.py: crank1: serv'
    """
    if n == 0:
        return "no collision sweep: collision_grid = 0"
    why = _pattern(design, range_deg)[1]
    return f"its flat pattern cannot be cut: {why}" if why else ""


@functools.cache
def collision_figures(design: Design, range_deg: float, n: int) -> dict[str, float]:
    """``collision_fraction`` and ``collision_overlap_mm3`` of the sweep over ``+-range_deg`` (``n`` x ``n``).

    The flat pattern is ``designs/spm.py`` for the design (see the module docstring);
    NaN when it cannot be built for it, or when ``n`` is 0.

    >>> f = collision_figures(Design((90.0,) * 5, 3.0, 30.0, "paper"), 50.0, 3)
    >>> f["collision_fraction"], f["collision_overlap_mm3"]
    (0.0, 0.0)
    """
    from laminate.io.mesh import default_min_volume, flat_solids
    from spm_mechanism.pattern import sweep

    nan = {"collision_fraction": math.nan, "collision_overlap_mm3": math.nan}
    if n == 0:
        return nan
    b = _pattern(design, range_deg)[0]
    if b is None:  # (collision_note says why)
        return nan
    flat = flat_solids(b)
    found = sweep(b, flat, math.radians(range_deg), n, default_min_volume(flat), design.geometry)
    poses = {(r["theta1_deg"], r["theta2_deg"]) for r in found}
    return {"collision_fraction": len(poses) / (n * n),
            "collision_overlap_mm3": max((r.get("volume_mm3", 0.0) for r in found), default=0.0)}  # fmt: skip


@functools.cache
def design_figures(design: Design, range_deg: float, collision_grid: int = 0) -> dict[str, float]:
    """Kinematic, hinge and collision figures of one design (cached per process: every replicate shares them)."""
    from laminate import hinges
    from laminate.layup import preset
    from spm_mechanism.kinematics import five_bar, linkage

    g = five_bar.Geometry(*(math.radians(a) for a in design.alpha_deg))
    # Singularity-free solid angle over the servo square +-89 deg: cells of a grid of normals.
    n = 121
    t = np.radians(np.linspace(-89.0, 89.0, n))
    T1, T2 = np.meshgrid(t, t, indexing="ij")
    with np.errstate(all="ignore"):
        N = five_bar.forward(T1, T2, g)[..., :, 2]
        s = five_bar.singularity(T1, T2, g).minimum
    # solid angle of each grid cell: the parallelogram of its two edges on the sphere
    cell = np.linalg.norm(np.cross(N[1:, :-1] - N[:-1, :-1], N[:-1, 1:] - N[:-1, :-1]), axis=-1)
    s = np.minimum.reduce([s[:-1, :-1], s[1:, :-1], s[:-1, 1:], s[1:, 1:]])
    free = np.isfinite(cell) & np.isfinite(s) & (s > 0.05)
    r = math.radians(range_deg)
    w1, w2 = linkage.workspace_grid(r, 31)
    with np.errstate(all="ignore"):
        margin = float(np.nanmin(five_bar.singularity(w1, w2, g).minimum))
        folds = linkage.workspace_folds(r, g, 31)
    max_fold = max(max(abs(lo), abs(hi)) for lo, hi in folds.values())
    f = hinges.evaluate(preset(design.layup), design.hinge_gap_mm, design.hinge_width_mm, fold=max_fold)
    rng = float(np.asarray(f.range_rad))
    return {
        "workspace_sr": float(np.sum(np.where(free, cell, 0.0))),
        "singularity_margin": margin,
        "max_fold_deg": math.degrees(max_fold),
        "hinge_range_deg": math.degrees(rng),
        "hinge_range_ok": float(rng >= max_fold),
        "bending_stiffness_nmm_per_rad": float(np.asarray(f.bending_stiffness)),
        "twist_ratio": float(np.asarray(f.twist_ratio)),
        "worst_strain_ratio": float(np.asarray(f.worst_strain_ratio)),
        "tolerance_evaluated": 1.0,  # per sample: see evaluate_design_sample
        **collision_figures(design, range_deg, collision_grid),
    }


def evaluate_design_sample(grid: Grid, seed: int, sample: int) -> tuple[dict[str, Any], dict[str, float]]:
    """One row of a design study (design ``sample // M``, replicate ``sample % M``) and its step times."""
    j, k = divmod(int(sample), grid.samples_per_design)
    design = grid.designs[j]
    cfg = grid.config
    half = 0.5 * design.hinge_width_mm
    cfg = replace(cfg, errors=replace(cfg.errors, inner_radius_mm=MID_RADIUS_MM - half, outer_radius_mm=MID_RADIUS_MM + half))
    row: dict[str, Any] = {"sample": int(sample), "design": j, "replicate": k, **design.params(),
                           **design_figures(design, cfg.workspace.range_deg, grid.collision_grid)}  # fmt: skip
    from spm_mechanism.kinematics.five_bar import KinematicsError

    try:
        tol, steps = evaluate_sample(cfg, seed, k, None if design.right_angled else design.geometry)
    except KinematicsError:  # the loop does not close where the study needs it: no tolerance figures
        from spm_mechanism.studies import study

        tol = {c: math.nan for c in study.columns()}
        tol.update(study.draw_errors(cfg.errors, seed, k))
        tol.update(study.source_magnitudes(tol))
        steps = dict.fromkeys(study.STEPS, 0.0)
        row["tolerance_evaluated"] = 0.0
    tol.pop("sample")
    row.update(tol)
    return row, steps


def evaluate_design_batch(grid: Grid, seed: int, samples: tuple[int, ...]) -> dict[str, Any]:
    """A batch of design-study rows, in the shape :func:`spm_mechanism.studies.study.evaluate_batch` returns."""
    from spm_mechanism.studies.study import batch_of

    return batch_of(lambda s: evaluate_design_sample(grid, seed, s), samples)


def ranking(rows: list[dict[str, Any]], settings: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """Designs ranked by robustness: 95th percentile of the calibrated error over their samples.

    Designs whose hinges cannot make the folds their workspace needs come after those
    that can, then those whose links collide somewhere in the workspace (or could not be
    swept), then those whose flexible layers strain past their limit there; designs
    without tolerance figures last.  Ties go to the fewer colliding poses, then the
    larger workspace.  With the study's ``settings`` (``Grid.to_json``), a design without
    collision figures gets a ``collision_note`` saying why (:func:`collision_note`), and one
    without tolerance figures a ``tolerance_note``.
    """
    by: dict[int, list[dict[str, Any]]] = {}
    for r in rows:
        by.setdefault(int(r["design"]), []).append(r)
    table = []
    for j, rs in sorted(by.items()):
        first = rs[0]
        cal = np.array([r["calibrated_mae_deg"] for r in rs], dtype=float)
        ideal = np.array([r["ideal_mae_deg"] for r in rs], dtype=float)
        ok = np.isfinite(cal)
        entry = {"design": j, "samples": len(rs), **{k: first[k] for k in DESIGN_PARAMS},
                 **{k: first[k] for k in DESIGN_FIGURES}}  # fmt: skip
        entry["tolerance_evaluated"] = float(np.mean([r["tolerance_evaluated"] for r in rs]))
        for name, v in (("calibrated", cal), ("ideal", ideal)):
            entry[f"{name}_p50_deg"] = float(np.percentile(v[ok], 50)) if ok.any() else math.nan
            entry[f"{name}_p95_deg"] = float(np.percentile(v[ok], 95)) if ok.any() else math.nan
        if not ok.any():
            entry["tolerance_note"] = "the loop does not close over the study's servo squares"
        if settings is not None and not math.isfinite(first["collision_fraction"]):
            d = Design(tuple(float(first[f"alpha{i}_deg"]) for i in range(1, 6)), float(first["hinge_gap_mm"]),  # type: ignore[arg-type]
                       float(first["hinge_width_mm"]), str(first["layup"]))
            entry["collision_note"] = collision_note(d, float(settings["workspace"]["range_deg"]),
                                                     int(settings.get("collision_grid", 9)))
        table.append(entry)

    def key(e: dict[str, Any]) -> tuple[Any, ...]:
        p95 = e["calibrated_p95_deg"]
        hit = e["collision_fraction"]
        return (not math.isfinite(p95), not e["hinge_range_ok"], not hit == 0.0, e["worst_strain_ratio"] > 1.0,
                p95 if math.isfinite(p95) else 0.0, hit if math.isfinite(hit) else 1.0, -e["workspace_sr"])

    table.sort(key=key)
    for i, e in enumerate(table):
        e["rank"] = i + 1
    return table


__all__ = ["DESIGN_FIGURES", "DESIGN_PARAMS", "Design", "Grid", "RESULTS", "collision_figures", "collision_note", "columns",
           "design_figures", "evaluate_design_batch", "evaluate_design_sample", "grid_from_dict", "load_grid", "ranking"]  # fmt: skip
