"""Preview benchmark: build time of the 3D preview meshes (issues 4 and 24).

Times each stage of ``laminate preview`` / ``spm preview`` on the spherical five-bar
(``designs/spm.py``) and the three-link chain (``designs/three-link.toml``): the
flat solids (manifold3d extrusion per body and layer), a folded state (three-link:
arc-model bends; SPM: the links posed by ``spm_mechanism.kinematics.linkage``), the collision
check, GLB and STL export, the PNG render (a numpy depth buffer and Pillow,
:mod:`laminate.io.render`), and for the SPM one workspace sweep pose.  Medians of
repeats, printed as a table; no files are written.

``--miura 4,10,20`` adds Miura-ori sheets folded on pins by one hinge (``laminate
preview designs/miura.py -p rows=N -p cols=N --fold z001-001=60``): where the time goes
in-process (build, flat solids, the mechanism and its solve from flat, the folded
solids, the collision check, both GLBs, both STLs, both PNGs; CPU seconds, the steadier
figure on a shared machine), then the whole ``laminate preview`` and ``laminate build``
commands of the same sheet as processes, alternated run by run so that both meet the
same load, with their medians, the ratio of the two and the peaks of resident memory
(``/usr/bin/time``; each writes to a temporary folder, removed after).  Goals (issue
24): the 20x20 preview within 4 times its build, in under 300 MB.

    .venv/bin/python bench/bench_preview.py            # 5 repeats
    .venv/bin/python bench/bench_preview.py --repeats 11
    .venv/bin/python bench/bench_preview.py --repeats 3 --miura 4,10,20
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

import laminate  # noqa: E402
from laminate.io import mesh, render  # noqa: E402
from laminate.layup import flexible_mid_plane  # noqa: E402


def _median_ms(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def _force(solids) -> None:
    """manifold3d evaluates lazily: ask for every mesh so its cost is counted."""
    for s in solids:
        s.manifold.num_tri()


def bench_three_link(repeats: int) -> list[tuple[str, str, float, str]]:
    b = laminate.build(laminate.load_design(ROOT / "designs" / "three-link.toml"))
    angles = {"base-arm": math.pi, "arm-tip": -math.pi}
    flat = mesh.flat_solids(b)
    folded = mesh.folded_solids(b, angles, solids=flat)
    _force(folded)
    tris = sum(s.manifold.num_tri() for s in folded)
    rows = [
        ("three-link", "flat solids", _median_ms(lambda: _force(mesh.flat_solids(b)), repeats), f"{len(flat)} solids"),
        ("three-link", "fold 180/-180 (arc)", _median_ms(lambda: _force(mesh.folded_solids(b, angles, solids=flat)),
                                                           repeats), f"{tris} triangles"),
        ("three-link", "collisions", _median_ms(lambda: mesh.collisions(folded, mesh.hinged_pairs(b)), repeats),
         "by layer pair"),
        ("three-link", "GLB", _median_ms(lambda: mesh.to_glb(folded), repeats), f"{len(mesh.to_glb(folded))} B"),
        ("three-link", "STL", _median_ms(lambda: mesh.to_stl(folded), repeats), f"{len(mesh.to_stl(folded))} B"),
        ("three-link", "PNG", _median_ms(lambda: render.render_png(folded), max(1, repeats // 2)), "depth buffer + Pillow"),
    ]
    return rows


def bench_spm(repeats: int) -> list[tuple[str, str, float, str]]:
    from spm_mechanism.cli.preview import link_motions
    from spm_mechanism.pattern import default_design, sweep

    b = laminate.build(laminate.load_design(default_design()))
    mid = flexible_mid_plane(b.design.layup)
    flat = mesh.flat_solids(b)
    _force(flat)
    motions = link_motions(math.radians(20), math.radians(-15), mid)
    posed = mesh.posed_solids(flat, motions)
    pairs = mesh.hinged_pairs(b)
    limit = mesh.default_min_volume(flat)
    whole = (lambda: (_force(mesh.posed_solids(mesh.flat_solids(b), motions)),
                      mesh.collisions(mesh.posed_solids(flat, motions), pairs, limit, skip=pairs),
                      mesh.to_glb(posed), mesh.to_stl(posed)))
    rows = [
        ("spm", "flat solids", _median_ms(lambda: _force(mesh.flat_solids(b)), repeats), f"{len(flat)} solids"),
        ("spm", "pose (20, -15) deg", _median_ms(lambda: _force(mesh.posed_solids(flat, motions)), repeats),
         f"{sum(s.manifold.num_tri() for s in posed)} triangles"),
        ("spm", "collisions", _median_ms(lambda: mesh.collisions(posed, pairs, limit, skip=pairs), repeats),
         "non-hinged pairs"),
        ("spm", "GLB", _median_ms(lambda: mesh.to_glb(posed), repeats), f"{len(mesh.to_glb(posed))} B"),
        ("spm", "STL", _median_ms(lambda: mesh.to_stl(posed), repeats), f"{len(mesh.to_stl(posed))} B"),
        ("spm", "PNG", _median_ms(lambda: render.render_png(posed), max(1, repeats // 2)), "depth buffer + Pillow"),
        ("spm", "preview without PNG", _median_ms(whole, repeats), "solids+pose+check+GLB+STL"),
    ]
    n = 3
    per_pose = _median_ms(lambda: sweep(b, flat, math.radians(75), n, limit), max(1, repeats // 2)) / (n * n)
    rows.append(("spm", "sweep, per pose", per_pose, f"{n}x{n} grid, incl. body unions"))
    return rows


def _cpu_s(fn: Callable[[], object]) -> tuple[float, object]:
    t = time.process_time()
    out = fn()
    return time.process_time() - t, out


def bench_miura(sizes: list[int], repeats: int) -> list[tuple[str, str, float, str]]:
    from bench_chain_scale import whole_builds

    from laminate.fold.graph import fold_mechanism
    from laminate.fold.solve import solve_fold

    rows = []
    for n in sizes:
        name = f"miura {n}x{n}"
        d = laminate.load_design(ROOT / "designs" / "miura.py", rows=n, cols=n)
        cpu_build, b = _cpu_s(lambda: laminate.build(d))
        angles = {"z001-001": math.radians(60.0)}
        cpu_flat, flat = _cpu_s(lambda: (lambda f: (_force(f), f)[1])(mesh.flat_solids(b)))
        cpu_mech, mech = _cpu_s(lambda: fold_mechanism(b, None))
        cpu_solve, state = _cpu_s(lambda: solve_fold(mech, angles, "pin"))
        cpu_fold, folded = _cpu_s(lambda: (lambda f: (_force(f), f)[1])(mesh.solved_solids(flat, mech, state)))
        cpu_coll, _ = _cpu_s(lambda: mesh.fold_collisions(folded, b, state))
        cache: dict = {}
        cpu_glb, _ = _cpu_s(lambda: (mesh.to_glb(flat, cache=cache), mesh.to_glb(flat, state.poses, cache=cache)))
        cpu_stl, _ = _cpu_s(lambda: (mesh.to_stl(flat), mesh.to_stl(folded)))
        cpu_png, _ = _cpu_s(lambda: (render.render_png(flat), render.render_png(folded)))
        for stage, cpu, note in (
            ("build (in-process)", cpu_build, f"{len(d.bodies)} bodies, {len(b.bridges)} bridges"),
            ("flat solids", cpu_flat, f"{len(flat)} solids"),
            ("fold_mechanism", cpu_mech, f"{len(b.hinges)} hinges, {len(mech.loops)} loops, {mech.dof} dof"),
            ("solve from flat", cpu_solve, f"branch {state.branch} of {state.branches}, residual {state.residual:.1g} mm"),
            ("folded solids", cpu_fold, "rigid poses"),
            ("collisions", cpu_coll, ""),
            ("GLB flat + folded", cpu_glb, "trimesh, meshes shared"),
            ("STL flat + folded", cpu_stl, "trimesh"),
            ("PNG flat + folded", cpu_png, "depth buffer + Pillow"),
        ):
            rows.append((name, stage, 1e3 * cpu, f"CPU; {note}"))
        common = [str(ROOT / "designs" / "miura.py"), "-p", f"rows={n}", "-p", f"cols={n}"]
        laminate_cmd = [str(Path(sys.executable).parent / "laminate")]
        previews, builds, peak_p, peak_b = [], [], 0.0, 0.0
        for _ in range(max(1, repeats)):  # alternated, so that both meet the same load
            w, p = whole_builds(laminate_cmd, common + ["--fold", "z001-001=60"], 0, ROOT, subcommand="preview")
            previews.append(w)
            peak_p = max(peak_p, p)
            w, p = whole_builds(laminate_cmd, common, 0, ROOT, subcommand="build")
            builds.append(w)
            peak_b = max(peak_b, p)
        wp, wb = statistics.median(previews), statistics.median(builds)
        rows.append((name, "laminate preview", 1e3 * wp, f"wall, median of {len(previews)}; peak {peak_p:.0f} MB; "
                                                         f"{wp / wb:.2f}x the build"))
        rows.append((name, "laminate build", 1e3 * wb, f"wall, median of {len(builds)}; peak {peak_b:.0f} MB"))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--miura", default="", help="comma-separated Miura sheet sizes N (N x N panels), e.g. 4,10,20")
    args = ap.parse_args()
    rows = bench_spm(args.repeats) + bench_three_link(args.repeats)
    rows += bench_miura([int(x) for x in args.miura.split(",") if x.strip()], args.repeats)
    print(f"preview build times, median of {args.repeats} (PNG and sweep: {max(1, args.repeats // 2)})")
    print(f"{'design':<11} {'stage':<20} {'ms':>9}  note")
    for design, stage, ms, note in rows:
        print(f"{design:<11} {stage:<20} {ms:9.1f}  {note}")


if __name__ == "__main__":
    main()
