"""``spm fk``, ``spm ik`` and ``spm workspace``: the kinematics at the command line.

Angles are degrees here (radians inside).  Output is JSON on stdout.
"""

from __future__ import annotations

import math
from pathlib import Path

import typer

from laminate.cli._common import fail, json_text, warn_or_fail
from laminate.cli.options import ForceOpt, StrictOpt

# Negative numbers are arguments here, not options (options such as --strict may come anywhere).
_NUMERIC = {"ignore_unknown_options": True}

#: Largest |servo angle| a command takes, deg: one turn each way; beyond it a number is no servo angle.
MAX_ANGLE_DEG = 360.0
#: A pose whose singularity measure (the smaller of serial and parallel, 1 at home, 0 at a
#: singularity) is below this is "near a singularity" (|theta2| > 84 deg with theta1 = 0).
NEAR_SINGULAR = 0.1
#: A plate normal given to ``ik`` has components within this (it need not be unit, but its
#: length must not overflow or vanish).
MAX_NORMAL = 1e6



def _finite(name: str, value: float) -> float:
    if not math.isfinite(value):
        raise fail(f"{name} = {value} is not a finite number")
    return value


def _angle(name: str, value: float) -> float:
    _finite(name, value)
    if abs(value) > MAX_ANGLE_DEG:
        raise fail(f"{name} = {value:g} deg is not a servo angle (|{name}| <= {MAX_ANGLE_DEG:g} deg, one turn each way)")
    return value


def pose_warnings(theta1: float, theta2: float) -> list[str]:
    """What a user should know about servo angles (rad): outside the servo limits, near a singularity.

    The limits are the default software limits of :class:`spm_mechanism.hardware.servo.ServoLimits`
    (the working branch less a margin); the singularity measure is
    :func:`spm_mechanism.kinematics.five_bar.singularity`.
    """
    from spm_mechanism.hardware.servo import ServoLimits
    from spm_mechanism.kinematics import five_bar

    lim = ServoLimits.from_workspace()
    out = []
    for i, t in enumerate((theta1, theta2)):
        if not lim.lower[i] <= t <= lim.upper[i]:
            out.append(f"theta{i + 1} = {math.degrees(t):.6g} deg is outside the servo limits "
                       f"[{math.degrees(lim.lower[i]):g}, {math.degrees(lim.upper[i]):g}] deg")  # fmt: skip
    s = five_bar.singularity(theta1, theta2)
    serial, parallel = float(s.serial), float(s.parallel)
    if min(serial, parallel) < NEAR_SINGULAR:
        which = "serial" if serial <= parallel else "parallel"
        out.append(f"the pose is near a {which} singularity (measure {min(serial, parallel):.3g} < {NEAR_SINGULAR:g}; "
                   f"small plate motions need large servo motions)")  # fmt: skip
    return out


def fk(
    theta1: float = typer.Argument(..., help="Servo 1 angle about +x, degrees."),
    theta2: float = typer.Argument(..., help="Servo 2 angle about +y, degrees."),
    strict: StrictOpt = False,
) -> None:
    """Plate orientation for servo angles: rotation, quaternion (w, x, y, z), normal, passive angles (deg)."""
    import numpy as np

    from spm_mechanism.kinematics import five_bar
    from spm_mechanism.kinematics.rotations import quat_from_matrix

    t1 = math.radians(_angle("theta1", theta1))
    t2 = math.radians(_angle("theta2", theta2))
    R = five_bar.forward(t1, t2)
    if not (np.all(np.isfinite(R)) and float(five_bar.singularity(t1, t2).parallel) > 1e-9):
        raise fail(f"theta1 = {theta1} deg, theta2 = {theta2} deg is a parallel singularity (w1 parallel to w2)")
    warn_or_fail(pose_warnings(t1, t2), strict)
    out = {
        "rotation": R.tolist(),
        "quaternion": quat_from_matrix(R).tolist(),
        "normal": R[:, 2].tolist(),
        "passive": np.degrees(five_bar.passive_angles(t1, t2)).tolist(),
    }
    typer.echo(json_text(out))


def ik(
    nx: float = typer.Argument(..., help="Plate normal, x component."),
    ny: float = typer.Argument(..., help="Plate normal, y component."),
    nz: float = typer.Argument(..., help="Plate normal, z component (> 0: the working branch)."),
    strict: StrictOpt = False,
) -> None:
    """Servo angles (deg) of the working branch that point the plate normal along (NX, NY, NZ)."""
    from spm_mechanism.kinematics import five_bar

    for name, value in (("nx", nx), ("ny", ny), ("nz", nz)):
        _finite(name, value)
    big = max(abs(nx), abs(ny), abs(nz))
    if big == 0.0:
        raise fail("normal (0, 0, 0) has zero length: no direction")
    if not 1.0 / MAX_NORMAL <= big <= MAX_NORMAL:
        raise fail(f"normal ({nx:g}, {ny:g}, {nz:g}): give components within +-{MAX_NORMAL:g} and not all below "
              f"{1 / MAX_NORMAL:g} (any length in between; it need not be unit)")  # fmt: skip
    try:
        t1, t2 = five_bar.inverse([nx, ny, nz])
    except five_bar.KinematicsError as exc:
        raise fail(str(exc))
    warn_or_fail(pose_warnings(float(t1), float(t2)), strict)
    typer.echo(json_text({"theta1": math.degrees(float(t1)), "theta2": math.degrees(float(t2))}))


_MAX_GRID = 2001  # servo angles per axis in `workspace` (4 million poses)


def workspace(
    out: Path = typer.Option(Path("output/spm-workspace.png"), "--out", help="PNG to write."),
    step: float = typer.Option(2.0, help="Grid step of the servo angles, degrees."),
    limit: float = typer.Option(89.0, help="Largest |servo angle| drawn, degrees (< 90: the working branch)."),
    force: ForceOpt = False,
) -> None:
    """Draw the reachable plate normals on the sphere, coloured by the singularity measure."""
    if not (0.0 < step <= 45.0):
        raise fail(f"--step {step} deg must be in (0, 45]")
    if not (0.0 < limit < 90.0):
        raise fail(f"--limit {limit} deg must be in (0, 90)")
    if out.suffix.lower() != ".png":
        raise fail(f"--out {out} must end in .png")
    n = int(math.floor(2 * limit / step)) + 1
    if n > _MAX_GRID:
        raise fail(f"--step {step:g} deg over +-{limit:g} deg is a {n} x {n} grid; at most {_MAX_GRID} x {_MAX_GRID} "
              f"(--step >= {2 * limit / (_MAX_GRID - 1):.3g} deg)")  # fmt: skip
    from spm_mechanism import files

    try:
        files.check_output(out, files.png_is_ours, force=force)
    except ValueError as exc:
        raise fail(str(exc))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from spm_mechanism.kinematics import five_bar

    t = np.radians(np.linspace(-limit, limit, n))
    T1, T2 = np.meshgrid(t, t, indexing="ij")
    N = five_bar.forward(T1, T2)[..., :, 2]
    s = five_bar.singularity(T1, T2)
    m = s.minimum

    # One colour bar for both panels (the same measure), placed by the constrained layout so that no
    # title runs into it.
    fig = plt.figure(figsize=(12, 5.5), layout="constrained")
    # Left: the reachable normals seen from above the sphere (orthographic view of the
    # upper hemisphere: a point is (Nx, Ny), its distance from the centre sin(tilt)).
    ax = fig.add_subplot(1, 2, 1)
    g = np.linspace(-1.0, 1.0, 401)
    X, Y = np.meshgrid(g, g)
    inside = X * X + Y * Y < 1.0 - 1e-9
    normals = np.stack([X[inside], Y[inside], np.sqrt(1.0 - X[inside] ** 2 - Y[inside] ** 2)], -1)
    a1, a2 = five_bar.inverse(normals)
    img = np.full(X.shape, np.nan)
    reach = (np.abs(a1) <= math.radians(limit)) & (np.abs(a2) <= math.radians(limit))
    vals = five_bar.singularity(a1, a2).minimum
    img[inside] = np.where(reach, vals, np.nan)
    ax.imshow(img, origin="lower", extent=(-1, 1, -1, 1), cmap="viridis", vmin=0.0, vmax=1.0,
                   interpolation="nearest")  # fmt: skip
    ring = np.linspace(0, 2 * np.pi, 361)
    for tilt in (30, 60, 90):
        rr = math.sin(math.radians(tilt))
        ax.plot(rr * np.cos(ring), rr * np.sin(ring), color="0.5", lw=0.6, ls="-" if tilt == 90 else ":")
        ax.annotate(f"tilt {tilt} deg", (0.02, 0.02 - rr), fontsize=7, color="0.2")
    ax.annotate("servo 1 axis", (1.02, 0.0), fontsize=7, va="center")
    ax.annotate("servo 2 axis", (0.0, 1.03), fontsize=7, ha="center")
    ax.set_xlim(-1.15, 1.3)
    ax.set_ylim(-1.1, 1.12)
    ax.set_aspect("equal")
    ax.set_xlabel("Nx")
    ax.set_ylabel("Ny")
    ax.set_title(f"reachable plate normals, |theta| <= {limit:g} deg\n(upper hemisphere seen from above)", fontsize=10)

    ax2 = fig.add_subplot(1, 2, 2)
    deg = np.degrees(t)
    im = ax2.pcolormesh(deg, deg, m.T, cmap="viridis", vmin=0.0, vmax=1.0, shading="nearest")
    cs = ax2.contour(deg, deg, s.serial.T, levels=[0.1, 0.25, 0.5], colors="w", linewidths=0.8)
    ax2.clabel(cs, fmt="serial %.2f", fontsize=7)
    cp = ax2.contour(deg, deg, s.parallel.T, levels=[0.1, 0.25, 0.5], colors="k", linewidths=0.8, linestyles="--")
    ax2.clabel(cp, fmt="parallel %.2f", fontsize=7)
    ax2.set_xlabel("theta1 (deg)")
    ax2.set_ylabel("theta2 (deg)")
    ax2.set_aspect("equal")
    ax2.set_title("singularity measures over the servo angles", fontsize=10)
    fig.colorbar(im, ax=[ax, ax2], shrink=0.8, label="singularity measure min(serial, parallel)")
    fig.suptitle("2-DOF spherical parallel manipulator: workspace (working branch, singularity free inside)")

    try:
        files.write_file(out, files.png_bytes(fig, tight=False), files.png_is_ours, force=force)
    except ValueError as exc:
        raise fail(str(exc))
    except OSError as exc:
        raise fail(f"cannot write {exc.filename or out}: {exc.strerror or exc}")
    finally:
        plt.close(fig)
    summary = {
        "out": str(out),
        "poses": int(m.size),
        "min_serial": float(np.min(s.serial)),
        "min_parallel": float(np.min(s.parallel)),
        "min_normal_z": float(np.min(N[..., 2])),
    }
    typer.echo(json_text(summary))


def register(app: typer.Typer) -> None:
    """Add ``fk``, ``ik`` and ``workspace`` to the ``spm`` app."""
    app.command("fk", context_settings=_NUMERIC)(fk)
    app.command("ik", context_settings=_NUMERIC)(ik)
    app.command("workspace")(workspace)
