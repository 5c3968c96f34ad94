"""Export benchmark: MuJoCo models (MJCF), URDF and the viewer page (issue 11).

Times, on the SPM (``designs/spm.py``, via ``spm_mechanism.mjcf.spm_model``: four links,
two servos, one loop) and on chains of ``designs/chain.py`` (``n`` links, a tree):

* ``mjcf_model`` -- the XML document and one STL per body (meshes, masses and
  inertias from the solids included; the build itself is not timed);
* MuJoCo's own compile of that model (``mujoco.MjModel.from_xml_path``, the peer:
  the ratio says how our export compares with what every user of the model pays to
  load it);
* ``urdf_model`` for the chains;
* ``solver_fold`` -- the viewer's keyframes (25 poses of the fold solver's path);
* ``viewer_page`` -- the rest of the ``laminate view`` page (three.js inlined, animated
  GLB, overview PNG) and its size.

Medians of repeats (wall and process CPU time), printed as a table; files go to a
temporary folder.

    .venv/bin/python bench/bench_export.py             # 5 repeats
    .venv/bin/python bench/bench_export.py --repeats 9
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import laminate  # noqa: E402
from laminate.io.mjcf import design_model, write_mjcf  # noqa: E402
from laminate.io.urdf import urdf_model  # noqa: E402
from laminate.io.viewer import solver_fold, viewer_page  # noqa: E402


def _median_ms(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Median wall time and median CPU time of this process (ms): on a loaded machine the CPU
    time is the steadier figure."""
    wall, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return 1e3 * statistics.median(wall), 1e3 * statistics.median(cpu)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--ns", default="3,10,30", help="chain lengths, comma separated")
    args = p.parse_args()
    import mujoco

    from spm_mechanism.mjcf import spm_model

    tmp = Path(tempfile.mkdtemp(prefix="bench-export-"))
    rows = []
    cases = [("spm", laminate.build(laminate.load_design(ROOT / "designs" / "spm.py")), spm_model)]
    for n in (int(v) for v in args.ns.split(",")):
        cases.append((f"chain n={n}", laminate.build(laminate.load_design(ROOT / "designs" / "chain.py", n=n)),
                      design_model))
    for label, b, export in cases:
        model = export(b)
        path = write_mjcf(model, tmp / f"{label.replace(' ', '_')}.xml")
        ours = _median_ms(lambda: export(b), args.repeats)
        peer = _median_ms(lambda: mujoco.MjModel.from_xml_path(str(path)), args.repeats)
        rows.append((label, "mjcf_model", ours, f"mujoco compile {peer[1]:.1f} ms CPU, CPU ratio "
                                                 f"{ours[1] / peer[1]:.1f}; {len(model.joints)} joints, "
                                                 f"{len(model.closures)} loops"))
        if label != "spm":
            rows.append((label, "urdf_model", _median_ms(lambda: urdf_model(b), args.repeats), ""))
        angles = {h.name: math.radians(90.0 if i % 2 == 0 else -60.0) for i, h in enumerate(b.hinges)}
        if label == "spm":
            angles = {"servo1": math.radians(20), "servo2": math.radians(-15)}
        hinge_model = "pin" if label == "spm" else "arc"  # as `laminate view`: pin for loops
        fold = solver_fold(b, angles, model=hinge_model)
        page = viewer_page(b, fold)
        rows.append((label, "solver_fold", _median_ms(lambda: solver_fold(b, angles, model=hinge_model),
                                                      args.repeats), f"{len(fold.times)} keyframes"))
        rows.append((label, "viewer_page", _median_ms(lambda: viewer_page(b, fold),
                                                      max(1, args.repeats // 2)),
                     f"{len(page) / 1e6:.2f} MB"))
    w = max(len(r[0]) for r in rows)
    print(f"{'case':<{w}}  {'step':<12} {'wall ms':>9} {'CPU ms':>9}  notes")
    for label, step, (wall, cpu), note in rows:
        print(f"{label:<{w}}  {step:<12} {wall:>9.1f} {cpu:>9.1f}  {note}")


if __name__ == "__main__":
    main()
