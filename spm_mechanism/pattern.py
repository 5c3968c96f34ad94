"""The SPM's flat pattern, ``designs/spm.py``: where it is, and what its links hit over the servo workspace.

The laminate core builds the pattern; :func:`spm_mechanism.kinematics.linkage.link_motions` poses its
links by the closed-form kinematics.  Hinged links are checked by their fold angle against
the hinge's range (:func:`hinge_overfolds`), the others solid against solid (:func:`sweep`,
manifold3d through :mod:`laminate.io.mesh`).  ``spm preview`` and the design studies
(:mod:`spm_mechanism.studies.study_design`) both use it; numpy and the laminate core are imported
inside the functions, so importing this costs nothing.  May import kinematics and the laminate core.
"""

from __future__ import annotations

import math
from pathlib import Path


def default_design() -> Path:
    """The SPM's design file, :mod:`spm_mechanism.flat_pattern` (found without importing it)."""
    return Path(__file__).resolve().with_name("flat_pattern.py")


def hinge_overfolds(build, theta1, theta2, geometry=None) -> list[dict]:
    """Hinges folded past their range at servo angles (rad, scalars or arrays of poses).

    One record per pose and hinge: angles in degrees.
    """
    import numpy as np

    from spm_mechanism.kinematics.linkage import fold_angles

    t1, t2 = np.atleast_1d(np.asarray(theta1, dtype=float)), np.atleast_1d(np.asarray(theta2, dtype=float))
    folds = fold_angles(t1, t2, geometry)
    out = []
    for h in build.hinges:
        name = f"{h.bodies[0]}-{h.bodies[1]}"
        if name not in folds:
            continue
        phi = np.asarray(folds[name])
        for k in np.flatnonzero(np.abs(phi) > h.range_rad + build.tol.angle):
            out.append({"theta1_deg": round(math.degrees(t1[k]), 6), "theta2_deg": round(math.degrees(t2[k]), 6),
                        "bodies": list(h.bodies), "fold_deg": round(math.degrees(phi[k]), 6),
                        "range_deg": round(math.degrees(h.range_rad), 6)})
    return out


def sweep(build, solids, limit: float, n: int, min_volume: float, geometry=None) -> list[dict]:
    """Collisions over an ``n`` x ``n`` grid of servo angles ``|theta| <= limit`` (rad).

    One record per colliding pose and body pair: angles in degrees, and the overlap
    in mm^3 (links without a common hinge) or the fold against the range (hinged links).
    """
    from laminate.io.mesh import body_shapes, hinged_pairs, shape_collisions, sheet_pairs
    from laminate.layup import flexible_mid_plane
    from spm_mechanism.kinematics.linkage import link_motions, workspace_grid

    shapes = body_shapes(solids)
    mid = flexible_mid_plane(build.design.layup)
    pairs, sheet = hinged_pairs(build), sheet_pairs(build)
    t1s, t2s = workspace_grid(limit, n)
    out = hinge_overfolds(build, t1s, t2s, geometry)
    for t1, t2 in zip(t1s.tolist(), t2s.tolist()):
        motions = link_motions(t1, t2, mid, geometry)
        posed = {b: s.moved(motions[b]) if b in motions else s for b, s in shapes.items()}
        for (a, b), v in shape_collisions(posed, sheet, min_volume, skip=pairs):
            out.append({"theta1_deg": round(math.degrees(t1), 6), "theta2_deg": round(math.degrees(t2), 6),
                        "bodies": [a, b], "volume_mm3": round(v, 6)})
    return out
