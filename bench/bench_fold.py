"""Fold solver benchmark (issue 11): one pose of a closed-loop mechanism, and a big grid.

Rows:

- ``spm``: ``designs/spm.py`` held by its two servo mounts (one spherical loop, 2 DOF),
  one ``solve_fold`` per pose (pin hinges) at poses spread over the workspace, from a
  ready :func:`laminate.fold.graph.fold_mechanism` (built once, timed on its own).  The
  peer is the SPM's closed-form kinematics, ``spm_mechanism.cli.preview.link_motions``
  (what ``spm preview`` poses the links by); the ratio is solver / closed form.  The
  target is under 5 ms per pose.
- ``grid NxN``: a generated square grid of N x N panels (10 mm, hinges between all
  neighbours: (N-1)^2 degree-4 vertices, N-1 degrees of freedom along one family of
  lines), folded by one hinge per line to 40..85 deg, from flat through the singular
  flat state.  The design is folded straight from the design (it is not manufacturable
  as is: interior panels would fall out of their rigid layers before issue 12's bridges).
- ``animated GLB``: ``fold_path`` (24 poses) and ``animated_glb`` for the SPM.
- ``vertex deg N`` (issue 24): single origami vertices folded from flat (creases from the
  centre of a square): a generic degree-4 vertex (sectors 70/120/100/70, not
  flat-foldable) by one crease and a degree-6 vertex (60-degree sectors) by three, each
  pose solved from a ready mechanism through the branch analysis of the flat state; the
  first solve (which makes the tangent cone) and the median of the others.
- ``miura NxN``: a Miura-ori sheet (``designs/miura.py``) folded from flat by one zig-zag
  crease on its drawn assignment, one pose per fold angle, as the vertices.

Medians of repeats; run on a loaded machine, the figures move by tens of percent.

    .venv/bin/python bench/bench_fold.py            # 7 repeats
    .venv/bin/python bench/bench_fold.py --repeats 3 --grid 6
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

# As `laminate preview`, `view` and `build` do (laminate.cli.SHORT_LIVED_ENV): OpenBLAS with
# one thread, read when numpy loads; a thread per core spins against a busy machine's other
# work and counts as CPU time (a 760-joint Cholesky factor took 0.2 s against 0.014 s).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

import laminate  # noqa: E402
from laminate.fold.graph import fold_mechanism  # noqa: E402
from laminate.fold.solve import fold_path, solve_fold  # noqa: E402


def _median_ms(fn: Callable[[], object], repeats: int, clock: Callable[[], float] = time.perf_counter) -> float:
    times = []
    for _ in range(repeats):
        t = clock()
        fn()
        times.append(clock() - t)
    return 1e3 * statistics.median(times)


def square_grid(n: int, w: float = 10.0) -> laminate.Design:
    """N x N square panels with a hinge between every two neighbours (``x``: across x)."""
    bodies, hinges = [], []
    for i in range(n):
        for j in range(n):
            x, y = i * w, j * w
            bodies.append({"name": f"p{i}-{j}", "outline": [[x, y], [x + w, y], [x + w, y + w], [x, y + w]]})
            if i:
                hinges.append({"bodies": [f"p{i - 1}-{j}", f"p{i}-{j}"], "name": f"x{i}-{j}"})
            if j:
                hinges.append({"bodies": [f"p{i}-{j - 1}", f"p{i}-{j}"], "name": f"y{i}-{j}"})
    return laminate.design_from_mapping({"name": f"grid{n}", "layup": "paper", "bodies": bodies, "hinges": hinges})


def bench_spm(repeats: int) -> list[tuple[str, str, float, str]]:
    from spm_mechanism.cli.preview import link_motions
    from spm_mechanism.pattern import default_design

    b = laminate.build(laminate.load_design(default_design()))
    t = time.perf_counter()
    mech = fold_mechanism(b)
    setup = 1e3 * (time.perf_counter() - t)
    rng = np.random.default_rng(1)
    poses = [tuple(math.radians(v) for v in rng.uniform(-60, 60, 2)) for _ in range(10)]
    solve_fold(mech, {"servo1": 0.1, "servo2": 0.1}, model="pin")  # warm the start-pose cache

    def ours() -> None:
        for t1, t2 in poses:
            solve_fold(mech, {"servo1": t1, "servo2": t2}, model="pin")

    def peer() -> None:
        for t1, t2 in poses:
            link_motions(t1, t2, mech.mid_plane)

    per = _median_ms(ours, repeats) / len(poses)
    ref = _median_ms(peer, repeats) / len(poses)
    cpu = _median_ms(ours, repeats, time.process_time) / len(poses)  # what a loaded machine's waits leave out
    worst = 0.0
    for t1, t2 in poses:
        s = solve_fold(mech, {"servo1": t1, "servo2": t2}, model="pin")
        m = link_motions(t1, t2, mech.mid_plane)
        worst = max(worst, max(float(np.max(np.abs(s.poses[k] - m[k]))) for k in m))
    return [
        ("spm", "fold_mechanism (once)", setup, f"{mech.dof} DOF, {len(mech.loops)} loop"),
        ("spm", "solve_fold, one pose", per, f"target < 5 ms; closed form {ref:.3f} ms, ratio {per / ref:.1f}x"),
        ("spm", "solve_fold, CPU time", cpu, "time.process_time of the same loop"),
        ("spm", "largest matrix difference", worst, "to the closed form (not ms)"),
    ]


def bench_grid(n: int, repeats: int) -> list[tuple[str, str, float, str]]:
    d = square_grid(n)
    t = time.perf_counter()
    mech = fold_mechanism(d)
    setup = 1e3 * (time.perf_counter() - t)
    drivers = {f"x{i}-0": math.radians(40 + 45 * (i - 1) / max(n - 2, 1)) for i in range(1, n)}
    t = time.perf_counter()
    s = solve_fold(mech, drivers, model="pin")
    first = 1e3 * (time.perf_counter() - t)
    again = _median_ms(lambda: solve_fold(mech, drivers, model="pin"), max(1, repeats // 2))
    label = f"grid {n}x{n}"
    info = f"{len(d.bodies)} panels, {len(d.hinges)} hinges, {len(mech.loops)} loops, {mech.dof} DOF"
    return [
        (label, "fold_mechanism (once)", setup, info),
        (label, "solve_fold, first", first, f"residual {s.residual:.1e} mm"),
        (label, "solve_fold, again", again, "start pose cached"),
    ]


def vertex_design(sectors: list[float], half: float = 30.0) -> laminate.Design:
    """Creases from the centre of a square sheet into ``sectors`` (degrees); crease ``c{k}``
    between faces ``f{k-1}`` and ``f{k}``."""
    from shapely.geometry import Polygon, box

    rays = np.radians(np.concatenate([[0.0], np.cumsum(sectors)]))
    sq = box(-half, -half, half, half)
    bodies, hinges = [], []
    for i in range(len(sectors)):
        a = np.linspace(rays[i], rays[i + 1], 8)
        wedge = Polygon([(0.0, 0.0)] + [(4 * half * math.cos(t), 4 * half * math.sin(t)) for t in a]).intersection(sq)
        bodies.append({"name": f"f{i}", "outline": [list(p) for p in wedge.exterior.coords[:-1]]})
        hinges.append({"bodies": [f"f{i}", f"f{(i + 1) % len(sectors)}"], "name": f"c{(i + 1) % len(sectors)}"})
    return laminate.design_from_mapping({"name": "vertex", "layup": "paper", "bodies": bodies, "hinges": hinges})


def _one_pose_rows(label: str, mech, poses: list[dict[str, float]], repeats: int) -> list[tuple[str, str, float, str]]:
    """The first solve (the start's analysis made) and the median per pose of the others."""
    t = time.perf_counter()
    first = solve_fold(mech, poses[0], model="pin")
    first_ms = 1e3 * (time.perf_counter() - t)

    def rest() -> None:
        for p in poses[1:]:
            solve_fold(mech, p, model="pin")

    per = _median_ms(rest, repeats) / max(len(poses) - 1, 1)
    cpu = _median_ms(rest, repeats, time.process_time) / max(len(poses) - 1, 1)
    return [(label, "solve_fold, first pose", first_ms, f"branch {first.branch} of {first.branches}, "
                                                        f"{mech.dof} DOF"),
            (label, "solve_fold, one pose", per, f"median of {len(poses) - 1} poses; CPU {cpu:.3f} ms")]


def bench_vertices(repeats: int, miura: int) -> list[tuple[str, str, float, str]]:
    rows = []
    mech = fold_mechanism(vertex_design([70.0, 120.0, 100.0, 70.0]))
    rows += _one_pose_rows("vertex deg 4", mech, [{"c0": math.radians(d)} for d in (35, 10, 50, 80, 120, -40, -90)],
                           repeats)
    mech = fold_mechanism(vertex_design([60.0] * 6))
    rows += _one_pose_rows("vertex deg 6", mech, [{"c0": math.radians(s * 30), "c1": math.radians(s * 20),
                                                   "c2": math.radians(s * 25)} for s in (1.0, 0.5, 1.5, 2.0, 0.8, 1.2)],
                           repeats)
    if miura >= 2:
        d = laminate.load_design(ROOT / "designs" / "miura.py", rows=miura, cols=miura)
        t = time.perf_counter()
        mech = fold_mechanism(d)
        setup = 1e3 * (time.perf_counter() - t)
        label = f"miura {miura}x{miura}"
        sign = d.notes["mv"]["z001-001"]
        rows.append((label, "fold_mechanism (once)", setup, f"{len(d.hinges)} hinges, {len(mech.loops)} loops"))
        rows += _one_pose_rows(label, mech, [{"z001-001": sign * math.radians(v)} for v in (60, 30, 90, 120, 150)],
                               max(1, repeats // 2))
    return rows


def bench_animation(repeats: int) -> list[tuple[str, str, float, str]]:
    from laminate.io.animation import animated_glb
    from laminate.io.mesh import flat_solids

    b = laminate.build(laminate.load_design(ROOT / "designs" / "spm.py"))
    mech = fold_mechanism(b)
    flat = flat_solids(b)
    drivers = {"servo1": math.radians(30), "servo2": math.radians(-20)}
    path_ms = _median_ms(lambda: fold_path(mech, drivers, "pin", frames=24), repeats)
    path = fold_path(mech, drivers, "pin", frames=24)
    times = [2.0 * i / 23 for i in range(24)]
    glb_ms = _median_ms(lambda: animated_glb(flat, [p.poses for p in path], times), repeats)
    size = len(animated_glb(flat, [p.poses for p in path], times))
    return [("spm", "fold_path, 24 poses", path_ms, "the animation's keyframes"),
            ("spm", "animated GLB", glb_ms, f"{size} B, 4 bodies x 2 channels")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--grid", type=int, default=10, help="panels per side of the square grid (0: skip)")
    ap.add_argument("--miura", type=int, default=10, help="panels per side of the Miura sheet (0: skip)")
    args = ap.parse_args()
    rows = bench_spm(args.repeats) + bench_animation(args.repeats) + bench_vertices(args.repeats, args.miura)
    if args.grid >= 2:
        rows += bench_grid(args.grid, args.repeats)
    print(f"{'case':<12} {'step':<28} {'ms':>10}  notes")
    for case, step, ms, note in rows:
        print(f"{case:<12} {step:<28} {ms:>10.3f}  {note}")


if __name__ == "__main__":
    main()
