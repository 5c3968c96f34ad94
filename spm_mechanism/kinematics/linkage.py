"""The flat pattern of ``designs/spm.py`` and the 3D linkage: where each link goes.

The four moving links are annular sectors around O in the flat pattern (plane z = 0,
O at the origin, mm), each between two hinge rays.  Flat angles of the rays
(counter-clockwise from +x), with the link angles ``alpha2..alpha5`` of
:class:`spm_mechanism.kinematics.five_bar.Geometry`:

========  ==================================  ========================
ray        flat angle                          3D ray at the zero pose
========  ==================================  ========================
``w2``     0                                   ``+x`` (plate - crank 2)
``v``      ``alpha4``                          ``+y`` (coupler - plate)
``w1``     ``alpha4 + alpha3``                 ``+z`` (crank 1 - coupler)
``u1``     ``alpha4 + alpha3 + alpha2``        ``-x`` (servo 1)
``u2``     ``-alpha5``                         ``-y`` (servo 2)
========  ==================================  ========================

Links: plate ``[w2, v]``, coupler ``[v, w1]``, crank 1 ``[w1, u1]``, crank 2
``[u2, w2]``.  With right angles the plate lies flat at the zero pose (its link
rotation is :func:`~spm_mechanism.kinematics.five_bar.forward`), crank 2 is coplanar with it
(fold 0), and the coupler and crank 1 stand up at 90 degrees.  A link's rotation maps
its flat-pattern coordinates into the chassis frame: it takes the link's two flat hinge
rays onto their 3D rays from the kinematics, so both links of a hinge put the shared
hinge line on the same 3D axis, and each crank's servo edge on its servo axis.

>>> import numpy as np
>>> from spm_mechanism.kinematics import five_bar
>>> R = link_rotations(0.3, -0.2)
>>> bool(np.allclose(R["plate"], five_bar.forward(0.3, -0.2)))
True
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spm_mechanism.kinematics import five_bar
from spm_mechanism.kinematics.five_bar import Geometry

Array = NDArray[np.float64]

#: Body names of ``designs/spm.py`` and the two hinge rays each lies between.
BODY_RAYS: dict[str, tuple[str, str]] = {
    "crank1": ("w1", "u1"),
    "coupler": ("v", "w1"),
    "plate": ("w2", "v"),
    "crank2": ("u2", "w2"),
}
BODIES: tuple[str, ...] = tuple(BODY_RAYS)

#: The flexure hinges of the flat pattern: (body, body, shared ray).
HINGES: tuple[tuple[str, str, str], ...] = (
    ("crank1", "coupler", "w1"),
    ("coupler", "plate", "v"),
    ("plate", "crank2", "w2"),
)

#: The servo edges: (crank, ray, chassis axis it turns about).
SERVO_EDGES: tuple[tuple[str, str, tuple[float, float, float]], ...] = (
    ("crank1", "u1", (1.0, 0.0, 0.0)),
    ("crank2", "u2", (0.0, 1.0, 0.0)),
)


def hinge_name(a: str, b: str) -> str:
    """The laminate name of the hinge between bodies ``a`` and ``b`` (``"a-b"``)."""
    return f"{a}-{b}"


def flat_ray_angles(geometry: Geometry | None = None) -> dict[str, float]:
    """Flat-pattern angle (rad, counter-clockwise from +x) of each hinge ray.

    >>> {k: round(math.degrees(v)) for k, v in flat_ray_angles().items()}
    {'w2': 0, 'v': 90, 'w1': 180, 'u1': 270, 'u2': -90}
    """
    g = geometry or Geometry()
    return {
        "w2": 0.0,
        "v": g.alpha4,
        "w1": g.alpha4 + g.alpha3,
        "u1": g.alpha4 + g.alpha3 + g.alpha2,
        "u2": -g.alpha5,
    }


def flat_ray(name: str, geometry: Geometry | None = None) -> Array:
    """Unit direction (3,) of a hinge ray in the flat pattern (z = 0)."""
    a = flat_ray_angles(geometry)[name]
    return np.array([math.cos(a), math.sin(a), 0.0])


def rays(theta1: ArrayLike, theta2: ArrayLike, geometry: Geometry | None = None) -> dict[str, Array]:
    """3D rays (..., 3) of the hinge lines on which the links lie, chassis frame.

    The hinge axes of :func:`spm_mechanism.kinematics.five_bar.axes`, with the servo rays
    pointing along ``-u1`` and ``-u2`` (where the cranks lie).
    """
    ax = five_bar.axes(theta1, theta2, geometry)
    return {"u1": -ax["u1"], "w1": ax["w1"], "v": ax["v"], "w2": ax["w2"], "u2": -ax["u2"]}


def _frame(p: Array, q: Array) -> Array:
    e1 = p / np.linalg.norm(p, axis=-1, keepdims=True)
    e2 = q - np.sum(q * e1, -1, keepdims=True) * e1
    e2 = e2 / np.linalg.norm(e2, axis=-1, keepdims=True)
    return np.stack([e1, e2, np.cross(e1, e2)], -1)


def link_rotations(theta1: ArrayLike, theta2: ArrayLike, geometry: Geometry | None = None) -> dict[str, Array]:
    """Rotation (..., 3, 3) of each body of the flat pattern into the chassis frame.

    Keyed by the body names of ``designs/spm.py``; a point ``p`` of a body's flat pattern
    (z = 0, O at the origin) lands at ``R @ p``.

    >>> R = link_rotations(0.0, 0.0)
    >>> [np.round(R[b] @ [0.0, 0.0, 1.0], 12).tolist() for b in ("crank2", "coupler")]
    [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]
    """
    r3 = rays(theta1, theta2, geometry)
    out = {}
    for body, (a, b) in BODY_RAYS.items():
        flat = _frame(flat_ray(a, geometry), flat_ray(b, geometry))
        out[body] = _frame(r3[a], r3[b]) @ flat.T
    return out


def fold_angles(theta1: ArrayLike, theta2: ArrayLike, geometry: Geometry | None = None) -> dict[str, Array]:
    """Fold angle (rad, in ``(-pi, pi]``) of each flexure hinge; 0 is the flat pattern.

    The angle by which the second body of the hinge turns relative to the first about
    the shared ray, positive when it lifts towards +z of the first body's flat pattern
    (the sign of ``laminate preview --fold``: positive closes the top faces).  Keyed
    ``"a-b"`` as the laminate names hinges.

    >>> {k: round(math.degrees(float(v)), 6) + 0.0 for k, v in fold_angles(0.0, 0.0).items()}
    {'crank1-coupler': -90.0, 'coupler-plate': 90.0, 'plate-crank2': 0.0}
    """
    R = link_rotations(theta1, theta2, geometry)
    out = {}
    for a, b, ray in HINGES:
        rel = np.swapaxes(R[a], -1, -2) @ R[b]
        h = flat_ray(ray, geometry)
        e = np.array([h[1], -h[0], 0.0])  # in-plane normal to the ray, into b (a lies counter-clockwise of it)
        re = rel @ e
        out[hinge_name(a, b)] = np.arctan2(re[..., 2], re @ e)
    return out


def workspace_grid(limit: float, n: int = 41) -> tuple[Array, Array]:
    """A square grid of servo angles ``|theta| <= limit`` (rad), flattened."""
    t = np.linspace(-limit, limit, n)
    a, b = np.meshgrid(t, t, indexing="ij")
    return a.ravel(), b.ravel()


def workspace_folds(limit: float, geometry: Geometry | None = None, n: int = 41) -> dict[str, tuple[float, float]]:
    """Smallest and largest fold (rad) of each hinge over the servo square ``|theta| <= limit``.

    >>> f = workspace_folds(math.radians(30))
    >>> sorted(f)
    ['coupler-plate', 'crank1-coupler', 'plate-crank2']
    """
    t1, t2 = workspace_grid(limit, n)
    return {k: (float(np.min(v)), float(np.max(v))) for k, v in fold_angles(t1, t2, geometry).items()}


def link_motions(theta1: float, theta2: float, mid_plane: float, geometry: Geometry | None = None) -> dict:
    """4x4 motion (flat pattern -> chassis, mm) of every link for servo angles (rad):
    ``x -> R (x - O)``, O = (0, 0, mid_plane)."""
    o = np.array([0.0, 0.0, mid_plane])
    out = {}
    for body, r in link_rotations(theta1, theta2, geometry).items():
        t = np.eye(4)
        t[:3, :3] = r
        t[:3, 3] = -r @ o
        out[body] = t
    return out
