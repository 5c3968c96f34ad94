"""Tolerance studies of the laminated SPM: one fabricated-then-calibrated mechanism per sample.

Pure numpy/scipy and the rest of :mod:`spm_mechanism`; no dask here (the engine that
spreads samples over a cluster is :mod:`spm_mechanism.studies.study_engine`), no matplotlib
(the report is :mod:`spm_mechanism.studies.study_report`).

One sample (:func:`evaluate_sample`)
------------------------------------
1. **Draw** fabrication errors from the :class:`ErrorModel` with the generator
   ``numpy.random.default_rng([seed, sample])``, in a fixed order, so a row depends only
   on ``(seed, sample)`` and never on which worker ran it or in which batch.
2. **Build the plant**: map the draws onto :class:`spm_mechanism.plants.plant.PlantErrors`.

   * ``servo_zero_deg``: the two servo zero offsets.
   * ``hinge_tilt_deg``, ``hinge_offset_mm``: per hinge line (all five, in
     :data:`spm_mechanism.plants.plant.HINGES` order) a small rotation and a shift off O,
     2-vectors whose rms magnitude is the distribution's ``rms`` (assembly and the
     fold not following its line).
   * ``kerf_mm``: the laser's kerf deviation on each edge of a flexure hinge's gap,
     independent per edge and per end of the hinge line; the fold line follows the gap's
     centre, which moves by half the difference of its edges' deviations.  A line shifted
     by ``s_in`` at the inner radius and ``s_out`` at the outer one turns in the sheet by
     ``(s_out - s_in) / (r_out - r_in)`` and passes O at ``s_in - r_in * turn``.
   * ``misalignment_mm``: the top rigid layer shifted against the bottom one by a
     2-vector on the pins; each flexure hinge's gap (cut in both) has its centre moved by
     half the shift's component across the line.

   The three flexure hinges ``w1``, ``v``, ``w2`` lie in the links of the flat pattern
   (:mod:`spm_mechanism.kinematics.linkage`); their in-sheet normal and sheet normal at the zero
   pose come from the link rotations, so a flat-pattern shift lands on the right plant
   components.
3. **Record** a short simulated data set: seeded sinusoidal profiles
   (:func:`spm_mechanism.control.collect.make_profiles`) sampled at once through the plant
   (:func:`spm_mechanism.identification.identify.synthetic_data`), with mocap noise and servo ticks;
   no simulator clocks, no waits.
4. **Calibrate** with ``spm identify``'s calibrated method,
   ``spm_mechanism.identification.identify.fit(data, "calibrated")``.
5. **Measure** the pointing error over the workspace: for a grid of plate normals
   (those the ideal mechanism reaches on a servo grid of +-``workspace.range_deg``),
   the servo angles the ideal inverse kinematics gives and those the calibrated model
   gives, each sent to the true plant; the error is the angle between the plate normal
   the plant then has and the one asked for.  The marker frames coincide with the
   mechanism frames in these data sets, so the two models answer the same question.

A design with other link angles (``geometry``, from ``spm study design``) has its own
nominal hinge lines, flat pattern, plant (``PlantErrors.geometry``), calibration
(``CalibratedConfig.geometry``) and ideal inverse (its servo grid: the exact inverse of
the poses it reaches there); the draws are the same.

>>> cfg = StudyConfig.default()
>>> draw_errors(cfg.errors, seed=1, sample=4) == draw_errors(cfg.errors, seed=1, sample=4)
True
"""

from __future__ import annotations

import functools
import math
import time
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from spm_mechanism.kinematics.five_bar import Geometry
from spm_mechanism.plants.plant import HINGES, PlantErrors

Array = NDArray[np.float64]

DEG = math.pi / 180.0
#: Servo tick of the XM430 (rad): the data sets' angle resolution.
SERVO_TICK = 2.0 * math.pi / 4096.0
#: The flexure hinges of the laminate (plant hinge index, link that holds it in the sheet).
FLEXURES: tuple[tuple[str, str], ...] = (("w1", "coupler"), ("v", "plate"), ("w2", "plate"))
#: Error sources, in draw order; each row holds one summary magnitude per source.
SOURCES: tuple[str, ...] = ("servo_zero_deg", "hinge_tilt_deg", "hinge_offset_mm", "kerf_mm", "misalignment_mm")
#: Per-sample figures, beside the drawn errors.
RESULTS: tuple[str, ...] = (
    "ideal_mae_deg", "calibrated_mae_deg", "ideal_p95_deg", "calibrated_p95_deg",
    "ideal_max_deg", "calibrated_max_deg", "fit_rms_deg",
)  # fmt: skip
#: The steps of one sample, as timed by :func:`evaluate_sample`.
STEPS: tuple[str, ...] = ("draw", "plant", "record", "calibrate", "measure")


class StudyError(ValueError):
    """A study setting or file that cannot be used (one line naming it and its numbers)."""


# --------------------------------------------------------------------------- settings


@dataclass(frozen=True, slots=True)
class Distribution:
    """A zero-mean error distribution: ``normal`` or ``uniform``, of rms ``rms``.

    For a 2-vector source ``rms`` is that of its magnitude (each component has
    ``rms / sqrt 2``); a uniform component spans ``+-sqrt 3`` times its rms.
    """

    kind: str = "normal"
    rms: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("normal", "uniform"):
            raise StudyError(f"distribution {self.kind!r} is not one of 'normal', 'uniform'")
        if not (math.isfinite(self.rms) and self.rms >= 0.0):
            raise StudyError(f"distribution rms {self.rms} must be finite and >= 0")

    def draw(self, rng: np.random.Generator, shape: tuple[int, ...], components: int = 1) -> Array:
        """Draws of ``shape``; ``components`` > 1 splits the rms over that many components."""
        s = self.rms / math.sqrt(components)
        if self.kind == "normal":
            return rng.normal(0.0, s, shape)
        return rng.uniform(-math.sqrt(3.0) * s, math.sqrt(3.0) * s, shape)


@dataclass(frozen=True, slots=True)
class ErrorModel:
    """Fabrication error distributions (defaults: a laser cutter's and a careful assembly's).

    ``kerf_mm`` is per cut edge, ``servo_zero_deg`` per servo; the others are 2-vectors
    (see the module docstring).  ``inner_radius_mm`` and ``outer_radius_mm`` are the
    flexure hinges' ends (those of ``designs/spm.py``).
    """

    kerf_mm: Distribution = Distribution("normal", 0.05)
    hinge_tilt_deg: Distribution = Distribution("normal", 0.5)
    hinge_offset_mm: Distribution = Distribution("normal", 0.2)
    misalignment_mm: Distribution = Distribution("normal", 0.1)
    servo_zero_deg: Distribution = Distribution("normal", 0.5)
    inner_radius_mm: float = 15.0
    outer_radius_mm: float = 45.0

    def __post_init__(self) -> None:
        if not (0.0 <= self.inner_radius_mm < self.outer_radius_mm and math.isfinite(self.outer_radius_mm)):
            raise StudyError(
                f"hinge radii inner {self.inner_radius_mm:g} mm, outer {self.outer_radius_mm:g} mm need 0 <= inner < outer"
            )


@dataclass(frozen=True, slots=True)
class DataSettings:
    """The simulated identification run of each sample."""

    paths: int = 3
    duration_s: float = 10.0
    rate_hz: float = 100.0
    range_deg: float = 60.0
    max_velocity_deg_s: float = 60.0
    mocap_noise_deg: float = 0.05
    fit_rows: int = 3000

    def __post_init__(self) -> None:
        _positive_int("data.paths", self.paths, hi=MAX_PATHS)
        _positive_int("data.fit_rows", self.fit_rows, lo=10, hi=MAX_ROWS)
        for name, most in (("duration_s", 3600.0), ("rate_hz", 2000.0), ("max_velocity_deg_s", 720.0)):
            _positive(f"data.{name}", getattr(self, name), most)
        if not (0.0 < self.range_deg < 89.0):
            raise StudyError(f"data.range_deg = {self.range_deg:g} must be in (0, 89)")
        if not (math.isfinite(self.mocap_noise_deg) and 0.0 <= self.mocap_noise_deg <= 90.0):
            raise StudyError(f"data.mocap_noise_deg = {self.mocap_noise_deg:g} must be from 0 to 90")
        rows = int(self.paths * math.ceil(self.duration_s * self.rate_hz))
        if rows < 10:
            raise StudyError(f"data set of {self.paths} paths x {self.duration_s:g} s x {self.rate_hz:g} Hz has {rows} rows, need >= 10")
        if rows > MAX_ROWS:  # every sample simulates and records them all
            raise StudyError(f"data set of {self.paths} paths x {self.duration_s:g} s x {self.rate_hz:g} Hz has {rows} rows, "
                             f"more than the limit of {MAX_ROWS} (rows per sample)")


@dataclass(frozen=True, slots=True)
class WorkspaceSettings:
    """The grid of servo angles (+-``range_deg``, ``grid`` x ``grid``) whose normals are asked for."""

    range_deg: float = 50.0
    grid: int = 15

    def __post_init__(self) -> None:
        if not (0.0 < self.range_deg < 89.0):
            raise StudyError(f"workspace.range_deg = {self.range_deg:g} must be in (0, 89)")
        _positive_int("workspace.grid", self.grid, lo=2, hi=MAX_GRID)


@dataclass(frozen=True, slots=True)
class StudyConfig:
    """Everything a sample depends on besides ``(seed, sample)``."""

    errors: ErrorModel = field(default_factory=ErrorModel)
    data: DataSettings = field(default_factory=DataSettings)
    workspace: WorkspaceSettings = field(default_factory=WorkspaceSettings)

    @staticmethod
    def default() -> StudyConfig:
        """The defaults of ``spm study tolerance``."""
        return StudyConfig()

    def to_json(self) -> dict[str, Any]:
        """The settings as the TOML file would give them (degrees and mm)."""
        e = self.errors
        errs: dict[str, Any] = {s: {"dist": getattr(e, s).kind, "rms": getattr(e, s).rms} for s in SOURCES}
        errs["inner_radius_mm"], errs["outer_radius_mm"] = e.inner_radius_mm, e.outer_radius_mm
        return {
            "errors": errs,
            "data": {f.name: getattr(self.data, f.name) for f in fields(DataSettings)},
            "workspace": {f.name: getattr(self.workspace, f.name) for f in fields(WorkspaceSettings)},
        }


#: Bounds on what one sample of a study may ask for (every sample does all of it).
MAX_PATHS = 1000
MAX_ROWS = 1_000_000
MAX_GRID = 201


def _shown(v: object) -> str:
    text = repr(v)
    return text if len(text) <= 40 else f"{text[:20]}... ({len(text)} characters)"


def _positive(name: str, v: float, most: float = math.inf) -> None:
    if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
        raise StudyError(f"{name} = {_shown(v)} must be a positive number")
    if v > most:
        raise StudyError(f"{name} = {v:g} is more than the limit of {most:g}")


def _positive_int(name: str, v: int, lo: int = 1, hi: int | None = None) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise StudyError(f"{name} = {_shown(v)} must be a whole number >= {lo}")
    if hi is not None and v > hi:
        raise StudyError(f"{name} = {_shown(v)} is more than the limit of {hi}")


def config_from_dict(doc: dict[str, Any], where: str = "errors file") -> StudyConfig:
    """A :class:`StudyConfig` from the parsed TOML (tables ``errors``, ``data``, ``workspace``).

    Every key is optional; unknown keys and wrong types are errors naming them.

    >>> c = config_from_dict({"errors": {"kerf_mm": {"rms": 0.1}}, "data": {"paths": 2}})
    >>> c.errors.kerf_mm.rms, c.data.paths, c.errors.hinge_tilt_deg.rms
    (0.1, 2, 0.5)
    """
    known = {"errors", "data", "workspace"}
    extra = sorted(set(doc) - known)
    if extra:
        raise StudyError(f"{where}: unknown table {extra[0]!r}, expected some of {sorted(known)}")
    e_doc = _table(doc, "errors", where)
    kw: dict[str, Any] = {}
    for key, value in e_doc.items():
        if key in SOURCES:
            t = _table(e_doc, key, where, prefix="errors.")
            bad = sorted(set(t) - {"dist", "rms"})
            if bad:
                raise StudyError(f"{where}: errors.{key} has unknown key {bad[0]!r}, expected 'dist' and 'rms'")
            base = getattr(ErrorModel(), key)
            rms = t.get("rms", base.rms)
            if isinstance(rms, bool) or not isinstance(rms, (int, float)):
                raise StudyError(f"{where}: errors.{key}.rms = {rms!r} is not a number")
            kind = t.get("dist", base.kind)
            try:
                kw[key] = Distribution(str(kind), float(rms))
            except StudyError as exc:
                raise StudyError(f"{where}: errors.{key}: {exc}") from None
        elif key in ("inner_radius_mm", "outer_radius_mm"):
            kw[key] = _number(e_doc, key, where, "errors.")
        else:
            raise StudyError(f"{where}: unknown key errors.{key!r}, expected some of {list(SOURCES)} or the hinge radii")
    out = StudyConfig(errors=ErrorModel(**kw))
    for name, cls in (("data", DataSettings), ("workspace", WorkspaceSettings)):
        t = _table(doc, name, where)
        names = {f.name: f.type for f in fields(cls)}
        vals: dict[str, Any] = {}
        for key in t:
            if key not in names:
                raise StudyError(f"{where}: unknown key {name}.{key!r}, expected some of {sorted(names)}")
            default = getattr(cls(), key)
            v = t[key]
            if isinstance(default, int) and not isinstance(default, bool):
                if isinstance(v, bool) or not isinstance(v, int):
                    raise StudyError(f"{where}: {name}.{key} = {v!r} must be a whole number")
                vals[key] = v
            else:
                vals[key] = _number(t, key, where, f"{name}.")
        try:
            out = replace(out, **{name: cls(**vals)})
        except StudyError as exc:
            raise StudyError(f"{where}: {exc}") from None
    return out


def _table(doc: dict[str, Any], key: str, where: str, prefix: str = "") -> dict[str, Any]:
    t = doc.get(key, {})
    if not isinstance(t, dict):
        raise StudyError(f"{where}: {prefix}{key} must be a table, got {type(t).__name__}")
    return t


def _number(t: dict[str, Any], key: str, where: str, prefix: str) -> float:
    v = t[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise StudyError(f"{where}: {prefix}{key} = {v!r} is not a finite number")
    return float(v)


def read_toml(path: str | Path) -> dict[str, Any]:
    """A study input file (errors or grid) as a TOML document; one-line errors."""
    from spm_mechanism.files import read_text

    p = Path(path)
    try:
        return tomllib.loads(read_text(p))
    except OSError as exc:
        raise StudyError(f"{p}: cannot read ({exc.strerror or exc})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise StudyError(f"{p}: invalid TOML ({exc})") from None
    except RecursionError:
        raise StudyError(f"{p}: nested too deep to read (arrays or tables inside one another)") from None
    except ValueError as exc:  # tomllib's int() of a number of more than 4300 digits
        raise StudyError(f"{p}: invalid TOML ({' '.join(str(exc).split(';')[0].split())})") from None


def load_config(path: str | Path) -> StudyConfig:
    """Read an errors file (TOML; see :func:`config_from_dict`)."""
    return config_from_dict(read_toml(path), str(Path(path)))


# --------------------------------------------------------------------------- draws -> plant


def _draw_names() -> tuple[str, ...]:
    names = ["servo_zero_1_deg", "servo_zero_2_deg"]
    names += [f"tilt_{h}_{ab}_deg" for h in HINGES for ab in "ab"]
    names += [f"offset_{h}_{ab}_mm" for h in HINGES for ab in "ab"]
    names += [f"kerf_{h}_{end}_mm" for h, _ in FLEXURES for end in ("inner", "outer")]
    names += ["misalignment_x_mm", "misalignment_y_mm"]
    return tuple(names)


#: The drawn errors of a row, in draw order, with their units.
DRAW_NAMES: tuple[str, ...] = _draw_names()


def columns() -> tuple[str, ...]:
    """Column names of a study's rows, in order."""
    return ("sample", *DRAW_NAMES, *(f"{s.rsplit('_', 1)[0]}_rms_{s.rsplit('_', 1)[1]}" for s in SOURCES), *RESULTS)


#: One summary magnitude per source in each row (rms over its draws).
SOURCE_COLUMNS: dict[str, str] = {s: f"{s.rsplit('_', 1)[0]}_rms_{s.rsplit('_', 1)[1]}" for s in SOURCES}


def draw_errors(model: ErrorModel, seed: int, sample: int) -> dict[str, float]:
    """The drawn fabrication errors of one sample (units in the names), from ``(seed, sample)`` only."""
    rng = np.random.default_rng([int(seed), int(sample)])
    kerf_edges = model.kerf_mm.draw(rng, (len(FLEXURES), 2, 2))  # hinge, end, edge
    vals = np.concatenate([
        model.servo_zero_deg.draw(rng, (2,)),
        model.hinge_tilt_deg.draw(rng, (5, 2), components=2).ravel(),
        model.hinge_offset_mm.draw(rng, (5, 2), components=2).ravel(),
        (0.5 * (kerf_edges[..., 0] - kerf_edges[..., 1])).ravel(),  # centre-line shift per end
        model.misalignment_mm.draw(rng, (2,), components=2),
    ])  # fmt: skip
    return {n: float(v) for n, v in zip(DRAW_NAMES, vals)}


@functools.cache
def _flexure_frames(geometry: Geometry | None = None) -> tuple[Array, Array, Array]:
    """Per flexure: flat in-sheet normal (2,), 3D in-sheet normal (3,), 3D sheet normal (3,) at the zero pose."""
    from spm_mechanism.kinematics import linkage

    rot = linkage.link_rotations(0.0, 0.0, geometry)
    ang = linkage.flat_ray_angles(geometry)
    flat, n_in, n_sheet = [], [], []
    for ray, body in FLEXURES:
        a = ang[ray]
        nf = np.array([-math.sin(a), math.cos(a), 0.0])
        R = np.asarray(rot[body], dtype=float)
        flat.append(nf[:2])
        n_in.append(R @ nf)
        n_sheet.append(R @ np.array([0.0, 0.0, 1.0]))
    return np.array(flat), np.array(n_in), np.array(n_sheet)


def plant_errors(model: ErrorModel, draws: dict[str, float], mocap_noise_deg: float = 0.0,
                 geometry: Geometry | None = None) -> PlantErrors:  # fmt: skip
    """The :class:`PlantErrors` of a sample's draws (see the module docstring for the mapping).

    ``geometry``: the design's link angles (default right angles); the draws are relative
    to its nominal hinge lines and flat pattern.
    """
    from spm_mechanism.plants.plant import nominal_lines

    _, normals = nominal_lines(geometry)
    zero = np.radians([draws["servo_zero_1_deg"], draws["servo_zero_2_deg"]])
    tilt = np.radians([[draws[f"tilt_{h}_{ab}_deg"] for ab in "ab"] for h in HINGES])
    off = np.array([[draws[f"offset_{h}_{ab}_mm"] for ab in "ab"] for h in HINGES])
    flat, n_in, n_sheet = _flexure_frames(geometry)
    shift = np.array([draws["misalignment_x_mm"], draws["misalignment_y_mm"]])
    r_in, r_out = model.inner_radius_mm, model.outer_radius_mm
    for k, (ray, _) in enumerate(FLEXURES):
        h = HINGES.index(ray)
        s_in = draws[f"kerf_{ray}_inner_mm"] + 0.5 * float(flat[k] @ shift)
        s_out = draws[f"kerf_{ray}_outer_mm"] + 0.5 * float(flat[k] @ shift)
        turn = (s_out - s_in) / (r_out - r_in)  # in the sheet: about the sheet normal
        at_o = s_in - r_in * turn  # where the line passes O, across it in the sheet
        off[h] += at_o * (normals[h] @ n_in[k])
        tilt[h] += turn * (normals[h] @ n_sheet[k])
    return PlantErrors(
        servo_zero_offsets=(float(zero[0]), float(zero[1])),
        hinge_tilts=tilt,  # type: ignore[arg-type]
        hinge_offsets=off,  # type: ignore[arg-type]
        mocap_noise=mocap_noise_deg * DEG,
        geometry=Geometry() if geometry is None else geometry,
    )


def source_magnitudes(draws: dict[str, float]) -> dict[str, float]:
    """Per source, the rms of its drawn values (a 2-vector's magnitude per item): the sensitivity axis."""
    def rms(names: list[str], per: int = 1) -> float:
        v = np.array([draws[n] for n in names])
        return float(np.sqrt(np.mean(v * v) * per))

    return {
        SOURCE_COLUMNS["servo_zero_deg"]: rms(["servo_zero_1_deg", "servo_zero_2_deg"]),
        SOURCE_COLUMNS["hinge_tilt_deg"]: rms([f"tilt_{h}_{ab}_deg" for h in HINGES for ab in "ab"], 2),
        SOURCE_COLUMNS["hinge_offset_mm"]: rms([f"offset_{h}_{ab}_mm" for h in HINGES for ab in "ab"], 2),
        # back from the centre-line shift (half an edge difference) to a per-edge kerf deviation
        SOURCE_COLUMNS["kerf_mm"]: rms([f"kerf_{h}_{e}_mm" for h, _ in FLEXURES for e in ("inner", "outer")], 2),
        SOURCE_COLUMNS["misalignment_mm"]: rms(["misalignment_x_mm", "misalignment_y_mm"], 2),
    }


# --------------------------------------------------------------------------- one sample


@functools.cache
def _targets(range_deg: float, grid: int, geometry: Geometry | None = None) -> tuple[Array, Array, Array]:
    """Plate orientations (n, 3, 3) the ideal mechanism reaches on the servo grid, their quaternions, the grid (n, 2).

    Raises :class:`spm_mechanism.kinematics.five_bar.KinematicsError` where the design's loop does not close.
    """
    from spm_mechanism.kinematics import five_bar
    from spm_mechanism.kinematics.rotations import quat_from_matrix

    g = np.radians(np.linspace(-range_deg, range_deg, grid))
    t1, t2 = np.meshgrid(g, g, indexing="ij")
    P = five_bar.forward(t1.ravel(), t2.ravel(), geometry)
    return P, quat_from_matrix(P), np.stack([t1.ravel(), t2.ravel()], -1)


@functools.cache
def check_closes(range_deg: float, geometry: Geometry) -> None:
    """Raise :class:`spm_mechanism.kinematics.five_bar.KinematicsError` unless the loop closes over the servo square.

    The simulated plant takes the nearest pose where it cannot close; data recorded
    there would not be a mechanism's.
    """
    from spm_mechanism.kinematics import five_bar

    g = np.radians(np.linspace(-range_deg, range_deg, 41))
    t1, t2 = np.meshgrid(g, g, indexing="ij")
    five_bar.forward(t1, t2, geometry)


def _angle_deg(a: Array, b: Array) -> Array:
    # atan2 of |a x b| and a . b: accurate for the small angles that matter here
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), (a * b).sum(-1)))


def record(config: StudyConfig, errors: PlantErrors, seed: int, sample: int) -> Any:
    """The simulated identification data set of one sample (a :class:`spm_mechanism.dataset.Dataset`)."""
    from spm_mechanism.control import collect
    from spm_mechanism.identification import identify, models
    from spm_mechanism.plants.plant import plate_rotation_with

    d = config.data
    r = d.range_deg * DEG
    # Profiles and noise from their own streams of (seed, sample), apart from the draws.
    profiles = collect.make_profiles(d.paths, d.duration_s, [(-r, r), (-r, r)], seed=[int(seed), int(sample), 1],  # type: ignore[arg-type]
                                     max_velocity=d.max_velocity_deg_s * DEG)  # fmt: skip
    return identify.synthetic_data(
        functools.partial(plate_rotation_with, errors), models.Frames.identity(), profiles, d.duration_s,
        rate=d.rate_hz, noise_rad=errors.mocap_noise, quantum_rad=SERVO_TICK, seed=[int(seed), int(sample), 2],  # type: ignore[arg-type]
    )  # fmt: skip


def pointing_errors(config: StudyConfig, errors: PlantErrors, model: Any) -> tuple[Array, Array]:
    """Pointing errors (deg) over the workspace grid with the ideal kinematics and with ``model``.

    The ideal kinematics are those of ``errors.geometry``: for right angles the closed-form
    inverse, otherwise the servo grid itself (what the exact inverse of its poses gives).
    """
    from spm_mechanism.kinematics import five_bar
    from spm_mechanism.plants.plant import plate_rotation_with

    right = errors.geometry.right_angled
    P, q, grid = _targets(config.workspace.range_deg, config.workspace.grid, None if right else errors.geometry)
    want = P[:, :, 2]
    t1, t2 = five_bar.inverse(want) if right else (grid[:, 0], grid[:, 1])
    ideal = plate_rotation_with(errors, t1, t2)[:, :, 2]
    th = model.predict(q)
    cal = plate_rotation_with(errors, th[:, 0], th[:, 1])[:, :, 2]
    return _angle_deg(ideal, want), _angle_deg(cal, want)


def evaluate_sample(config: StudyConfig, seed: int, sample: int,
                    geometry: Geometry | None = None) -> tuple[dict[str, float | int], dict[str, float]]:  # fmt: skip
    """One row of the study and the seconds each of :data:`STEPS` took.

    The row holds no timings: it is a function of ``(config, seed, sample)`` (and the
    design's link angles ``geometry``, default right angles) alone.  For other than right
    angles the loop must close over the data's and the workspace's servo squares
    (:class:`spm_mechanism.kinematics.five_bar.KinematicsError` otherwise).
    """
    from spm_mechanism.identification import identify

    if geometry is not None and geometry.right_angled:
        geometry = None
    if geometry is not None:
        check_closes(max(config.data.range_deg, config.workspace.range_deg), geometry)
    clock = time.perf_counter
    t = [clock()]
    draws = draw_errors(config.errors, seed, sample)
    t.append(clock())
    errors = plant_errors(config.errors, draws, config.data.mocap_noise_deg, geometry)
    t.append(clock())
    data = record(config, errors, seed, sample)
    t.append(clock())
    cal = identify.CalibratedConfig(max_rows=config.data.fit_rows, seed=0, geometry=geometry)
    model = identify.fit(data, "calibrated", calibrated=cal)
    t.append(clock())
    e_ideal, e_cal = pointing_errors(config, errors, model)
    t.append(clock())
    row: dict[str, float | int] = {"sample": int(sample), **draws, **source_magnitudes(draws)}
    row.update(
        ideal_mae_deg=float(e_ideal.mean()), calibrated_mae_deg=float(e_cal.mean()),
        ideal_p95_deg=float(np.percentile(e_ideal, 95)), calibrated_p95_deg=float(np.percentile(e_cal, 95)),
        ideal_max_deg=float(e_ideal.max()), calibrated_max_deg=float(e_cal.max()),
        fit_rms_deg=float(np.degrees(model.info.get("fit_rms_rad", float("nan")))),
    )  # fmt: skip
    return row, {s: t[i + 1] - t[i] for i, s in enumerate(STEPS)}


def evaluate_batch(config: StudyConfig, seed: int, samples: tuple[int, ...]) -> dict[str, Any]:
    """Rows of ``samples`` (the unit of work a study engine hands out) with their timings and host.

    Returns ``{"rows": [...], "steps": {step: seconds summed}, "seconds": ..., "cpu_seconds": ...,
    "host": ..., "pid": ...}`` (``cpu_seconds``: the worker process's CPU time, which a loaded
    machine does not inflate as it does wall-clock time).
    """
    return batch_of(lambda s: evaluate_sample(config, seed, s), samples)


def batch_of(one: Any, samples: tuple[int, ...]) -> dict[str, Any]:
    """Run ``one(sample) -> (row, step_seconds)`` over ``samples``: the record :func:`evaluate_batch` returns."""
    import os
    import socket

    t0, c0 = time.perf_counter(), time.process_time()
    rows, steps = [], dict.fromkeys(STEPS, 0.0)
    for s in samples:
        row, st = one(s)
        rows.append(row)
        for k, v in st.items():
            steps[k] += v
    return {"rows": rows, "steps": steps, "seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - c0,
            "host": socket.gethostname(), "pid": os.getpid(),
            # set by dask's nanny by default; it doubles a sample's CPU time (see study_engine)
            "malloc_trim_threshold": os.environ.get("MALLOC_TRIM_THRESHOLD_")}  # fmt: skip
