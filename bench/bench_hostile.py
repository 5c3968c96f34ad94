"""Issue 20's hostile cases through the real console scripts: how many hold, and how long a refusal takes.

Every row of ``CASES_ISSUE_20`` in ``tests/laminate/test_hostile.py`` and
``tests/spm/test_hostile.py`` (``--all``: every row of both campaigns) is run as a whole
process of the installed ``laminate`` or ``spm`` in a fresh folder made as the test makes
it.  A case holds when the process exits 2 with one ``error:`` line on stderr holding
what the row expects, no traceback, and the folder (and spm's input folder) unchanged.
Each case runs ``--repeats`` times; the table shows the median wall time (time.perf_counter
around the process), slowest first, then the count and the slowest refusal.

    .venv/bin/python bench/bench_hostile.py               # issue 20's rows, 3 runs each (~5 min)
    .venv/bin/python bench/bench_hostile.py --repeats 1 --top 10
    .venv/bin/python bench/bench_hostile.py --all --repeats 1
"""

from __future__ import annotations

import argparse
import math
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
BIN = Path(sys.executable).parent


def _spm_inputs(folder: Path) -> Path:
    """The good inputs of the spm table (its ``inputs`` fixture)."""
    from spm_mechanism import dataset
    from spm_mechanism.control import collect
    from spm_mechanism.identification import identify, models
    from spm_mechanism.kinematics import five_bar

    limits = [(-math.radians(55), math.radians(55))] * 2
    profiles = collect.make_profiles(3, 2.0, limits, seed=1)
    data = identify.synthetic_data(five_bar.forward, models.Frames.identity(), profiles, 2.0, rate=50.0)
    dataset.write(data, folder / "data.csv")
    models.save_model(identify.fit_mlp(data, identify.MLPConfig(hidden=8, max_iter=20)), folder / "mlp.npz")
    models.save_model(identify.fit(data, "calibrated"), folder / "cal.npz")
    (folder / "traj.csv").write_text("t,roll,pitch,yaw\n0,0,0,0\n1,10,0,0\n2,0,0,0\n")
    return folder


def _one_line(code: int, err: str, out: str, pattern: str, regex: bool) -> str | None:
    """Why the run does not hold (``None``: it does)."""
    lines = err.strip().splitlines()
    if code != 2:
        return f"exit {code}"
    if "Traceback" in err + out or len(lines) != 1 or not lines[0].startswith("error: "):
        return f"not one error line: {err.strip()[:80]!r}"
    found = re.search(pattern, lines[0]) if regex else pattern in lines[0]
    return None if found else f"the line lacks {pattern[:40]!r}: {lines[0][:80]!r}"


def laminate_cases(everything: bool) -> list[tuple[str, object]]:
    from tests.laminate import test_hostile as t

    table = {**t.CASES, **t.SUBPROCESS} if everything else t.CASES_ISSUE_20
    return [(f"laminate {k}", v) for k, v in table.items()]


def spm_cases(everything: bool) -> list[tuple[str, object]]:
    from tests.spm import test_hostile as t

    table = t.CASES if everything else t.CASES_ISSUE_20
    return [(f"spm {c.id}", c) for c in table]


def run_case(label: str, case: object, inputs: Path, repeats: int) -> tuple[float, str | None]:
    """Median seconds of ``repeats`` runs, and why the case does not hold (``None``: held)."""
    from tests.laminate import test_hostile as lt
    from tests.spm import test_hostile as st

    times, problem = [], None
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as name:
            tmp = Path(name)
            if label.startswith("laminate "):
                files, args, pattern = case  # type: ignore[misc]
                lt.make(tmp, files)
                argv, regex, before = [str(BIN / "laminate"), *args], True, lt.tree(tmp)
                snap = lambda: lt.tree(tmp)  # noqa: E731
            else:
                out = tmp / "out"
                out.mkdir()
                made = case.make(inputs, tmp) if case.make is not None else None  # type: ignore[attr-defined]
                words = case.argv.format(**{"in": inputs, "out": out, "f": made}).split()  # type: ignore[attr-defined]
                argv, pattern, regex = [str(BIN / "spm"), *words], case.want, False  # type: ignore[attr-defined]
                snap = lambda: (st._tree(tmp), st._tree(inputs))  # noqa: E731
                before = snap()
            t0 = time.perf_counter()
            r = subprocess.run(argv, cwd=tmp, capture_output=True, text=True, timeout=600)
            times.append(time.perf_counter() - t0)
            problem = problem or _one_line(r.returncode, r.stderr, r.stdout, pattern, regex)
            if problem is None and snap() != before:
                problem = "it wrote or changed something"
    return statistics.median(times), problem


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--all", action="store_true", help="every case of both campaigns, not only issue 20's")
    ap.add_argument("--top", type=int, default=15, help="rows of the table (slowest first)")
    ap.add_argument("-k", default="", help="only cases whose label holds this text")
    args = ap.parse_args()
    cases = [c for c in laminate_cases(args.all) + spm_cases(args.all) if args.k in c[0]]
    inputs = _spm_inputs(Path(tempfile.mkdtemp(prefix="bench-hostile-inputs-")))
    try:
        results = []
        for i, (label, case) in enumerate(cases, 1):
            seconds, problem = run_case(label, case, inputs, args.repeats)
            results.append((label, seconds, problem))
            print(f"\r{i}/{len(cases)}", end="", file=sys.stderr, flush=True)
        print(file=sys.stderr)
    finally:
        shutil.rmtree(inputs, ignore_errors=True)
    results.sort(key=lambda r: -r[1])
    print(f"{'case':<64} {'median s':>9}  held")
    for label, seconds, problem in results[: args.top]:
        print(f"{label:<64} {seconds:9.3f}  {'yes' if problem is None else 'NO: ' + problem}")
    failed = [r for r in results if r[2] is not None]
    for label, _, problem in failed:
        if (label, _, problem) not in results[: args.top]:
            print(f"{label:<64} {'':9}  NO: {problem}")
    slow = results[0]
    print(f"\n{len(results)} cases, {len(results) - len(failed)} held; slowest refusal: {slow[0]} in {slow[1]:.2f} s "
          f"(median of {args.repeats})")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
