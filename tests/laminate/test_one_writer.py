"""The one writer (:mod:`laminate.io.folder`) and the one reader (:mod:`laminate.io.reader`), issue 20.

Regression tests named after what they guard: a planted link at a temporary's name, a
folder or file of the user's, a pipe or a device as destination or as input, files of an
output written together or not at all, the umask.
"""

from __future__ import annotations

import os
import re
import stat
import threading
from pathlib import Path

import pytest
from typer.testing import CliRunner

from laminate.cli import app
from laminate.io import folder, reader
from laminate.limits import Limits

ROOT = Path(__file__).resolve().parents[2]
THREE = str(ROOT / "designs/three-link.toml")
CHAIN = str(ROOT / "designs/chain.py")


def _run(args: list[str]):
    r = CliRunner().invoke(app, args)
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    return r


# ------------------------------------------------------------------ security and data loss


def test_fold_export_never_writes_through_a_link_planted_at_its_old_temporary_name(tmp_path, monkeypatch):
    """``laminate export -f fold`` wrote ``.NAME.tmp-PID`` with ``write_text``, which follows links:
    anyone who can write the folder could plant that name and have a user's file overwritten."""
    monkeypatch.chdir(tmp_path)
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    for pid in {os.getpid(), *range(os.getpid() - 5, os.getpid() + 5)}:
        os.symlink(victim, tmp_path / f".x.fold.tmp-{pid}")
    r = _run(["export", THREE, "-f", "fold", "--out", "x.fold"])
    assert r.exit_code == 0, r.output
    assert victim.read_text() == "precious"
    assert all((tmp_path / f".x.fold.tmp-{pid}").is_symlink() for pid in range(os.getpid() - 5, os.getpid() + 5))
    assert '"file_creator": "laminate export"' in (tmp_path / "x.fold").read_text()
    # written again: an earlier export of ours is replaced
    assert _run(["export", THREE, "-f", "fold", "--out", "x.fold"]).exit_code == 0


def test_hinge_study_out_holding_only_the_users_hinge_study_csv_is_refused_and_kept(tmp_path):
    """A folder with no manifest and a ``hinge-study.csv`` of the user's was taken for a study from
    before manifests, and replaced."""
    lab = tmp_path / "lab"
    lab.mkdir()
    (lab / "hinge-study.csv").write_text("sample,my measurement\n1,2\n")
    r = _run(["hinge-study", "--gap", "1,2", "--out", str(lab)])
    assert r.exit_code == 2 and "is not an earlier hinge study" in r.stderr
    assert os.listdir(lab) == ["hinge-study.csv"] and (lab / "hinge-study.csv").read_text().startswith("sample,")


def test_a_hinge_study_from_before_manifests_is_still_recognised(tmp_path):
    """The old rule's own case: a whole study of ours (its table and four plots, no manifest) may
    be replaced; without one of the plots, or with a table of another header, it is not one."""
    out = tmp_path / "s"
    out.mkdir()
    (out / "hinge-study.csv").write_text("layup,kind,type,gap\npaper,simple,simple,1.0\n")
    plots = ("range.png", "stiffness.png", "twist-ratio.png", "strain.png")
    for name in plots:
        (out / name).write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 16)
    assert folder.output_problem(out, "laminate hinge-study") is None
    folder.check_destination(out, "laminate hinge-study")
    (out / "strain.png").unlink()
    assert "'strain.png' of a hinge study's plots is missing" in folder.output_problem(out, "laminate hinge-study")
    (out / "strain.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    (out / "hinge-study.csv").write_text("sample,mine\n")
    assert "is not a hinge study's table" in folder.output_problem(out, "laminate hinge-study")


def test_mjcf_export_into_an_earlier_export_keeps_a_users_file_named_like_a_new_mesh(tmp_path):
    """An earlier export's folder: a file of the user's that has the name of a new body's mesh was
    overwritten, because only the XML's mark was looked at."""
    xml = tmp_path / "robot.xml"
    assert _run(["export", CHAIN, "-p", "n=2", "-f", "mjcf", "--out", str(xml)]).exit_code == 0
    earlier = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    mine = tmp_path / "robot.link-002.stl"
    mine.write_bytes(b"solid my own part\nendsolid\n")
    r = _run(["export", CHAIN, "-p", "n=3", "-f", "mjcf", "--out", str(xml)])
    assert r.exit_code == 2 and "robot.link-002.stl: exists and was not written by laminate export" in r.stderr
    assert mine.read_bytes().startswith(b"solid my own part")
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p != mine} == earlier  # nothing half-replaced
    mine.unlink()
    assert _run(["export", CHAIN, "-p", "n=3", "-f", "mjcf", "--out", str(xml)]).exit_code == 0  # ours: replaced


def test_an_export_over_a_users_file_needs_force_and_force_never_follows_a_link(tmp_path):
    mine = tmp_path / "mine.fold"
    mine.write_text("{}")
    assert _run(["export", THREE, "-f", "fold", "--out", str(mine)]).exit_code == 2
    assert mine.read_text() == "{}"
    assert _run(["export", THREE, "-f", "fold", "--out", str(mine), "--force"]).exit_code == 0
    assert '"laminate export"' in mine.read_text()
    link = tmp_path / "link.fold"
    link.symlink_to(mine)
    r = _run(["export", THREE, "-f", "fold", "--out", str(link), "--force"])
    assert r.exit_code == 2 and "is a symbolic link" in r.stderr and link.is_symlink()


# ------------------------------------------------------------------ the writer's rules


def test_write_files_writes_every_file_or_none(tmp_path):
    """The files of one output (an MJCF and its meshes) move into place together: a failure
    writing the last leaves the first untouched, and no temporary or new folder behind."""
    a, b = tmp_path / "a.txt", tmp_path / "sub" / "b.txt"
    a.write_text("old a")

    class Boom:
        def __iter__(self):
            yield "part"
            raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space left"):
        folder.write_files({a: b"new a", b: Boom()}, ours=lambda p: True)
    assert a.read_text() == "old a" and not b.exists()
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a.txt"]  # the folder it made for b.txt: gone too


@pytest.mark.parametrize("kind", ["link", "fifo", "folder", "users"])
def test_write_files_refuses_what_it_may_not_replace(tmp_path, kind):
    p = tmp_path / "out.bin"
    if kind == "link":
        (tmp_path / "target").write_text("t")
        p.symlink_to(tmp_path / "target")
    elif kind == "fifo":
        os.mkfifo(p)
    elif kind == "folder":
        p.mkdir()
    else:
        p.write_text("mine")
    before = os.lstat(p)
    with pytest.raises(folder.OutputError, match=r"out\.bin: (is a symbolic link|is a named pipe|is a folder|exists and "
                                                 r"was not written)"):
        folder.write_files({p: b"data"}, ours=lambda q: False, force=kind != "users")
    after = os.lstat(p)
    assert (stat.S_IFMT(after.st_mode), after.st_ino) == (stat.S_IFMT(before.st_mode), before.st_ino)
    assert sorted(os.listdir(tmp_path)) == sorted(["out.bin"] + (["target"] if kind == "link" else []))


@pytest.mark.parametrize("device", ["/dev/null", "/dev/full"])
def test_write_files_never_replaces_a_device_even_with_force(device):
    """Issue 20: ``spm predict --out`` run as root replaced ``/dev/full`` with a regular file.
    A device is refused by name before any temporary is made beside it, --force or not."""
    before = os.lstat(device)
    with pytest.raises(folder.OutputError, match=re.escape(f"{device}: is a device, not a regular file")):
        folder.write_files({Path(device): b"data"}, ours=lambda q: True, force=True)
    after = os.lstat(device)
    assert stat.S_ISCHR(after.st_mode) and (after.st_ino, after.st_rdev) == (before.st_ino, before.st_rdev)
    assert not [n for n in os.listdir("/dev") if n.startswith(f".{Path(device).name}.")]  # no temporary left


@pytest.mark.parametrize("where", ["outside", "inside"])
def test_write_file_in_a_staging_folder_never_follows_a_planted_link(tmp_path, where):
    """Out of the folder it is refused by name; into the folder, O_EXCL | O_NOFOLLOW refuses it."""
    stage = tmp_path / "stage"
    stage.mkdir()
    victim = (stage if where == "inside" else tmp_path) / "victim"
    victim.write_text("precious")
    (stage / "manifest.json").symlink_to(victim)
    with pytest.raises((OSError, folder.OutputError)):
        folder.write_file(stage, "manifest.json", b"{}")
    assert victim.read_text() == "precious" and (stage / "manifest.json").is_symlink()


@pytest.mark.parametrize("mask", [0o022, 0o077])
def test_files_and_folders_get_the_mode_the_umask_gives(tmp_path, mask):
    old = os.umask(mask)
    try:
        folder.write_files({tmp_path / "f": b"x"})
        with folder.staging(tmp_path / "out", "laminate build") as tmp:
            folder.write_file(tmp, "layers/a.dxf", b"x")
            folder.write_manifest(tmp, {"kind": "laminate build", "format_version": folder.FORMAT_VERSION})
            folder.replace_folder(tmp, tmp_path / "out", "laminate build")
        assert folder.umask() == mask
    finally:
        os.umask(old)
    assert (tmp_path / "f").stat().st_mode & 0o777 == 0o666 & ~mask
    assert (tmp_path / "out").stat().st_mode & 0o777 == 0o777 & ~mask
    assert (tmp_path / "out/layers/a.dxf").stat().st_mode & 0o777 == 0o666 & ~mask


def test_remove_file_removes_a_link_never_what_it_points_to(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("precious")
    own = tmp_path / "own"
    own.mkdir()
    (own / "rows.parquet").symlink_to(victim)
    folder.remove_file(own, "rows.parquet")
    assert victim.read_text() == "precious" and not (own / "rows.parquet").exists()
    assert folder.make_folder(tmp_path / "new") is True and folder.make_folder(tmp_path / "new") is False


# ------------------------------------------------------------------ the reader's rules


def _read_in_time(path: Path, seconds: float = 10.0) -> BaseException | bytes:
    """``reader.read_bytes(path)`` in a thread: what it gave, or a failure if it blocked."""
    got: list[BaseException | bytes] = []
    t = threading.Thread(target=lambda: got.append(_catch(path)), daemon=True)
    t.start()
    t.join(seconds)
    assert got, f"reading {path} blocked"
    return got[0]


def _catch(path: Path) -> BaseException | bytes:
    try:
        return reader.read_bytes(path)
    except OSError as exc:
        return exc


@pytest.mark.parametrize("what", ["fifo", "dev-zero", "folder"])
def test_a_pipe_a_device_or_a_folder_is_refused_at_once_never_read(tmp_path, what):
    path = tmp_path / "x"
    if what == "fifo":
        os.mkfifo(path)
    elif what == "dev-zero":
        path.symlink_to("/dev/zero")
    else:
        path.mkdir()
    got = _read_in_time(path)
    assert isinstance(got, reader.InputError), got
    assert got.filename == str(path) and f"is a {'named pipe' if what == 'fifo' else what.replace('dev-zero', 'device')}" \
        in got.strerror


def test_the_size_limit_is_exact_and_named(tmp_path):
    p = tmp_path / "d.toml"
    p.write_bytes(b"x" * 100)
    assert len(reader.read_bytes(p, limits=Limits(input_bytes=100))) == 100
    with pytest.raises(reader.InputError, match=r"100 bytes is more than the limit of 99 bytes \(input_bytes\)"):
        reader.read_bytes(p, limits=Limits(input_bytes=99))


def test_a_file_whose_size_says_nothing_is_still_bounded():
    """/proc files report size 0: what is read still stops at the limit."""
    assert b"Umask" in reader.read_bytes("/proc/self/status")
    with pytest.raises(reader.InputError, match=r"more than the limit of 10 bytes"):
        reader.read_bytes("/proc/self/status", limits=Limits(input_bytes=10))
