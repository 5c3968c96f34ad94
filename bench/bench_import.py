"""Import benchmark: a chain drawn as a DXF LINE soup, imported and built, beside the
TOML build of the same chain.

For N = 10, 30, 100 links (``designs/chain.py``: 20 x 20 mm links, one rivet each) the
script writes the chain once as a TOML design and once as a DXF drawing the way a CAD
export looks (every outline and hinge edge a separate LINE, shuffled, ends moved by up
to 0.2 um, rivets as CIRCLEs, names as TEXT), with a sidecar TOML for the process
parameters.  It then times, median of repeats after a warm-up:

- ``toml``: ``laminate.load_design(chain.toml)`` + ``laminate.build``;
- ``dxf``: ``laminate.load_design(chain-sidecar.toml)`` (ezdxf reads the DXF, the
  drawing core snaps, nodes and polygonizes it into bodies and hinges) + ``laminate.build``;
- ``read``: the import alone (load only), and its share of the ``dxf`` total.

The issue's target: the import costs no more than the build (``read`` <= ``toml``).
A benchmark, not a test: it exits 0 unless ``--strict`` is given and the target is missed.

    .venv/bin/python bench/bench_import.py [--quick] [--strict]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import laminate  # noqa: E402
from laminate.drawing import drawing_of  # noqa: E402
from laminate.io.toml import dumps  # noqa: E402
from tests.laminate.drawings import dxf_line_soup  # noqa: E402

NS = (10, 30, 100)


def median_time(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def files(n: int, folder: Path) -> tuple[Path, Path]:
    spec = laminate.load_design(ROOT / "designs" / "chain.py", n=n)
    toml = folder / f"chain-{n}.toml"
    mapping = {
        "name": spec.name, "layup": "paper", "sheet": {"margin": spec.sheet.margin},
        "bodies": [{"name": b.name, "outline": [list(p) for p in b.outline.exterior.coords[:-1]],
                    "rivets": [list(r) for r in b.rivets]} for b in spec.bodies],
        "hinges": [{"bodies": list(h.bodies), "range_deg": math.degrees(h.range_rad)} for h in spec.hinges],
    }
    toml.write_text(dumps(mapping), encoding="utf-8")
    dxf = dxf_line_soup(drawing_of(spec), folder / f"chain-{n}.dxf", jitter=2e-4, seed=n)
    side = folder / f"chain-{n}-sidecar.toml"
    side.write_text(dumps({"name": spec.name, "layup": "paper", "drawing": dxf.name,
                           "sheet": {"margin": spec.sheet.margin}, "rivets": {"head_diameter": 4.0}}),
                    encoding="utf-8")
    return toml, side


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--strict", action="store_true", help="exit 1 if the import costs more than the build")
    args = ap.parse_args()
    repeats = 3 if args.quick else 7
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in NS:
            toml, side = files(n, Path(tmp))
            a = laminate.build(laminate.load_design(toml))
            b = laminate.build(laminate.load_design(side))
            same = all(abs(x.device.area - y.device.area) < 1e-3 * x.device.area for x, y in zip(a.layers, b.layers))
            t_toml = median_time(lambda: laminate.build(laminate.load_design(toml)), repeats)
            t_dxf = median_time(lambda: laminate.build(laminate.load_design(side)), repeats)
            t_read = median_time(lambda: laminate.load_design(side), repeats)
            rows.append((n, t_toml, t_dxf, t_read, same))
    print(f"{'N':>4} {'toml load+build ms':>19} {'dxf import+build ms':>20} {'import ms':>10} "
          f"{'import / toml build':>20} {'same device':>12}")
    ok = True
    for n, t_toml, t_dxf, t_read, same in rows:
        ratio = t_read / t_toml
        ok &= ratio <= 1.0 and same
        print(f"{n:>4} {1e3 * t_toml:>19.1f} {1e3 * t_dxf:>20.1f} {1e3 * t_read:>10.1f} {ratio:>20.2f} {str(same):>12}")
    print(f"target: the import costs no more than the build (ratio <= 1): {'met' if ok else 'MISSED'}")
    return 1 if args.strict and not ok else 0


if __name__ == "__main__":
    raise SystemExit(main())
