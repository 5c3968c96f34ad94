"""Are two checkouts' ``laminate build`` outputs the same?  Byte for byte, pictures by pixel.

Builds each case with ``PYTHONPATH=<reference>`` and ``PYTHONPATH=<candidate>`` (the
installed ``laminate`` console script, so the whole command runs) into separate
folders, then compares every file: DXF, SVG and JSON by bytes, PNG by decoded pixels
(size, mode and every pixel, via Pillow).  DXF files carry their writing time and
fresh GUIDs (header ``$TD*`` and ``$*GUID``, ezdxf's ``created``/``updated`` stamps),
and ezdxf does not keep one order of the CLASSES and OBJECTS sections from one process
to the next (string hashing): those values are blanked and those two sections are
compared as multisets of their records; every
other tag (entities, tables, blocks, handles) byte for byte.  Stdout is compared with
the output folder's path replaced.  A speed change must leave every output alone;
this is the check.

``--blank-handles`` also blanks every handle value (:data:`HANDLE_CODES`: the
entity's own handle, 5 and 105, ``$HANDSEED`` with it, and every pointer to one,
320-369, 390-399, 480-481 and 1005), for a change of how the documents are made
that moves the numbers ezdxf hands out but nothing else (issue 19: every cut file
is its own ezdxf document, where the hand-written recorder numbered one build's
files from one counter).  What the numbers point at is then no longer compared,
so each of the candidate's DXF files must also read back through ezdxf's
``recover`` with no error from its auditor (no dangling or doubled handle).

    .venv/bin/python bench/compare_builds.py --ref /path/to/main/checkout
    .venv/bin/python bench/compare_builds.py --ref /tmp/ref --cand . --only chain-100,miura-6x6
    .venv/bin/python bench/compare_builds.py --ref /path/to/main/checkout --blank-handles

Exit 0 when every case matches, 1 otherwise (each difference is named).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
LAMINATE = Path(sys.executable).parent / "laminate"

#: name -> (design file relative to the checkout's designs/, extra arguments)
CASES: dict[str, tuple[str, list[str]]] = {
    "chain-100": ("chain.py", ["-p", "n=100"]),
    "chain-450": ("chain.py", ["-p", "n=450"]),  # (20 mm links: 500 fill the 10 m bed)
    "chain-1000-norivets": ("chain.py", ["-p", "n=1000", "-p", "link=9", "-p", "rivets=false"]),
    "chain-7-norivets-kerf": ("chain.py", ["-p", "n=7", "-p", "rivets=false", "--kerf", "0.1"]),
    "chain-5-svg": ("chain.py", ["-p", "n=5", "--format", "dxf,svg"]),
    "miura-6x6": ("miura.py", ["-p", "rows=6", "-p", "cols=6"]),
    "miura-20x20": ("miura.py", ["-p", "rows=20", "-p", "cols=20"]),
    "miura-4x4-svg": ("miura.py", ["-p", "rows=4", "-p", "cols=4", "--format", "dxf,svg"]),
    "yoshimura": ("yoshimura.py", []),
    "popup-box": ("popup-box.py", ["--format", "dxf,svg"]),
    "spm": ("spm.py", []),
    "three-link": ("three-link.toml", ["--format", "dxf,svg"]),
    "gripper": ("gripper.toml", []),
    "hinge-coupon": ("hinge-coupon.toml", ["--kerf", "0.15"]),
    "gripper-dxf": ("gripper.dxf", []),
}


def _build(checkout: Path, design: str, extra: list[str], out: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    cmd = [str(LAMINATE), "build", str(ROOT / "designs" / design), *extra, "--out", str(out)]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tempfile.gettempdir())


def _files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()}


#: Header variables whose value is the writing time or a fresh GUID.
_VOLATILE = {"$TDCREATE", "$TDUCREATE", "$TDUPDATE", "$TDUUPDATE", "$TDINDWG", "$TDUSRTIMER",
             "$FINGERPRINTGUID", "$VERSIONGUID"}
_STAMP = re.compile(r"^(\d+\.\d+\.\d+) @ \d{4}-\d\d-\d\dT[0-9:.+]+$")
#: DXF group codes whose value is a handle: an object's own (5; 105 in DIMSTYLE), and
#: the pointers (320-329 object handles, 330-339 soft, 340-349 hard, 350-359 soft-owner,
#: 360-369 hard-owner, 390-399 plot style, 480-481 hard, 1005 in extended data).
HANDLE_CODES = frozenset({"5", "105", "480", "481", "1005", *map(str, range(320, 370)), *map(str, range(390, 400))})


def _dxf_key(data: bytes, blank_handles: bool = False) -> tuple[list[tuple[str, str]], list[tuple[tuple[str, str], ...]]]:
    """A DXF's tags with the volatile values blanked (and, with ``blank_handles``, every
    handle value): (all other tags, CLASSES and OBJECTS records sorted)."""
    lines = data.decode("utf-8", "surrogateescape").splitlines()
    tags = [(lines[i].strip(), lines[i + 1]) for i in range(0, len(lines) - 1, 2)]
    out: list[tuple[str, str]] = []
    objects: list[tuple[tuple[str, str], ...]] = []
    section = None
    blank_next = False
    current: list[tuple[str, str]] = []
    for k, (code, value) in enumerate(tags):
        if blank_next and code != "9":
            value, blank_next = "<volatile>", False
        if code == "9":
            blank_next = value in _VOLATILE
        value = _STAMP.sub(r"\1 @ <time>", value)
        if blank_handles and code in HANDLE_CODES:
            value = "<handle>"
        if code == "2" and k > 0 and tags[k - 1] == ("0", "SECTION"):
            section = value
        if section in ("CLASSES", "OBJECTS") and (code, value) != ("0", "ENDSEC") and tags[k - 1] != ("0", "SECTION"):
            if code == "0" and current:
                objects.append(tuple(current))
                current = []
            current.append((code, value))
            continue
        if current:
            objects.append(tuple(current))
            current = []
        out.append((code, value))
    return out, sorted(objects)


def _audit_problems(data: bytes) -> list[str]:
    """What ezdxf's ``recover`` and auditor find wrong in a DXF file (empty when clean)."""
    import io

    from ezdxf import recover

    _, auditor = recover.read(io.BytesIO(data))
    return [str(e.message) for e in auditor.errors]


def _same_png(a: Path, b: Path) -> bool:
    with Image.open(a) as ia, Image.open(b) as ib:
        return ia.size == ib.size and ia.mode == ib.mode and ia.tobytes() == ib.tobytes()


def compare(ref: Path, cand: Path, names: list[str], keep: Path | None, blank_handles: bool = False) -> list[str]:
    """Differences between the two checkouts' builds of ``names`` (empty when all match);
    ``blank_handles``: DXF handle values are not compared, and the candidate's files
    must pass ezdxf's auditor instead."""
    problems: list[str] = []
    work = keep or Path(tempfile.mkdtemp(prefix="compare-builds-"))
    try:
        for name in names:
            design, extra = CASES[name]
            outs = {}
            results = {}
            for side, checkout in (("ref", ref), ("cand", cand)):
                out = work / side / name
                shutil.rmtree(out, ignore_errors=True)
                results[side] = _build(checkout, design, extra, out)
                outs[side] = out
            r, c = results["ref"], results["cand"]
            bad = []
            if r.returncode != c.returncode:
                bad.append(f"exit {r.returncode} vs {c.returncode}: {c.stderr.strip()[-300:]}")
            if r.stdout.replace(str(outs["ref"]), "OUT") != c.stdout.replace(str(outs["cand"]), "OUT"):
                bad.append("stdout differs")
            fr, fc = (_files(outs[s]) if outs[s].exists() else set() for s in ("ref", "cand"))
            if fr != fc:
                bad.append(f"files differ: only ref {sorted(fr - fc)}, only cand {sorted(fc - fr)}")
            for f in sorted(fr & fc):
                a, b = outs["ref"] / f, outs["cand"] / f
                if f.endswith(".png"):
                    same = _same_png(a, b)
                elif f.endswith(".dxf"):
                    same = _dxf_key(a.read_bytes(), blank_handles) == _dxf_key(b.read_bytes(), blank_handles)
                    if blank_handles and (audit := _audit_problems(b.read_bytes())):
                        bad.append(f"{f} fails ezdxf's audit: {audit[:3]}")
                else:
                    same = a.read_bytes() == b.read_bytes()
                if not same:
                    bad.append(f"{f} differs")
            if r.returncode != 0 and not bad:
                bad.append(f"both fail (exit {r.returncode}): {r.stderr.strip()[-200:]}")
            status = "same" if not bad else "DIFFERENT: " + "; ".join(bad)
            print(f"{name:24s} {len(fr):3d} files  {status}", flush=True)
            problems += [f"{name}: {b}" for b in bad]
    finally:
        if keep is None:
            shutil.rmtree(work, ignore_errors=True)
    return problems


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ref", type=Path, required=True, help="the reference checkout (its laminate/ is imported)")
    p.add_argument("--cand", type=Path, default=ROOT, help="the candidate checkout (default: this one)")
    p.add_argument("--only", default="", help="comma-separated case names (default: all)")
    p.add_argument("--keep", type=Path, default=None, help="keep the outputs in this folder")
    p.add_argument("--blank-handles", action="store_true",
                   help="do not compare DXF handle values (group codes in HANDLE_CODES); audit the candidate's instead")
    args = p.parse_args(argv)
    names = [n for n in args.only.split(",") if n] or list(CASES)
    unknown = [n for n in names if n not in CASES]
    if unknown:
        print(f"compare_builds: unknown case(s) {unknown}; known: {', '.join(CASES)}", file=sys.stderr)
        return 2
    problems = compare(args.ref.resolve(), args.cand.resolve(), names, args.keep, args.blank_handles)
    print("all outputs identical" if not problems else f"{len(problems)} difference(s)")
    return 0 if not problems else 1


if __name__ == "__main__":
    raise SystemExit(main())
