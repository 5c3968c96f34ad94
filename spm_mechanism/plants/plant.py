"""A simulated, imperfect SPM: the plant every downstream tool (servo simulator,
identification, control) runs against.

Error model
-----------
The real device is not the ideal spherical five-bar of :mod:`spm_mechanism.kinematics.five_bar`
(paper, "Experimental Identification": construction imperfections, flexures that are
not pin joints, link compliance).  :class:`PlantErrors` describes it:

* **Servo zero offsets** ``(d1, d2)`` (rad): a servo reporting ``theta`` actually
  stands at ``theta + d``.
* **Hinge lines.**  In the zero pose of the ideal mechanism every link's frame is the
  chassis frame and the five hinge lines are ``u1 = x``, ``w1 = z``, ``v = y``,
  ``w2 = x``, ``u2 = y`` through O.  Each real hinge line is tilted by a small rotation
  vector ``(ta, tb)`` (rad) about the two axes normal to its nominal direction (in the
  order ``(y, z)`` for x, ``(z, x)`` for y, ``(x, y)`` for z) and shifted off O by
  ``(oa, ob)`` (mm) along the same two axes.  A hinge line is the same line in both of
  the links it joins (that is what the laminate's single cut gives).
* **Loop closure.**  Chain A (chassis, crank 1, coupler, plate) is rigid and places the
  plate; the loop is cut at the plate - crank 2 hinge, whose line, carried by the plate
  and by crank 2, must coincide.  With every hinge line through one point the lines
  can meet exactly (two equations, the two passive angles of chain A); with offsets
  the spatial 5R loop is over-constrained and the flexures take up the mismatch: the
  passive angles minimise ``|d_A - d_B|^2 + |p_A - p_B|_perp^2 / L^2`` (direction and
  distance of the two copies of that line, ``L = link_radius``, so a distance ``L e``
  costs as much as an angle ``e``).  Solved by Gauss-Newton on batched arrays,
  warm-started from the ideal closed form.
* **Link compliance** ``c`` (rad per N mm): a torque ``load`` (N mm, chassis frame) on the
  plate turns it by the small rotation vector ``c * load`` on top of the above.
* **Mocap noise** (rad): the std of each component of a random small rotation that
  :meth:`Plant.observe` puts on the true orientation, as a tracking system would.

* **Link angles** ``geometry`` (a :class:`spm_mechanism.kinematics.five_bar.Geometry`): the
  design the errors are relative to.  For other than right angles the nominal lines
  are the zero-pose axes of :func:`spm_mechanism.kinematics.five_bar.axes` (see its "General
  link angles"), each tilt's two normal axes are the right-angled ones projected normal
  to that line (so they reduce to the above at right angles), and the plate frame is
  that of :func:`spm_mechanism.kinematics.five_bar.forward` for the geometry (the zero-pose
  frame carried by the plate's motion).

With :meth:`PlantErrors.none` the plant is :func:`spm_mechanism.kinematics.five_bar.forward`
exactly (for the errors' ``geometry``, too); :meth:`PlantErrors.typical` (0.3 deg tilts, 0.1 mm offsets, 0.3 deg zero
offsets) moves the plate by a fraction of a degree to about a degree (median over the
+-60 deg servo square 0.25 to 1 deg for seeds 0-5).  Tilts and zero offsets carry
nearly all of it: a near-spherical loop feels offsets only to second order (0.1 mm
moves the plate by under 0.01 deg), so identification sees them only weakly.

>>> import numpy as np
>>> from spm_mechanism.kinematics import five_bar
>>> ideal = Plant(PlantErrors.none())
>>> bool(np.array_equal(ideal.plate_rotation(0.2, 0.1), five_bar.forward(0.2, 0.1)))
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spm_mechanism.kinematics import five_bar
from spm_mechanism.kinematics.rotations import axis_angle_to_matrix

Array = NDArray[np.float64]

#: Hinges in loop order: servo 1, crank 1 - coupler, coupler - plate, plate - crank 2, servo 2.
HINGES: tuple[str, ...] = ("u1", "w1", "v", "w2", "u2")

_NOMINAL = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0], [1.0, 0, 0], [0, 1.0, 0]])
_E = np.eye(3)
# Normal axes (a, b) of each hinge: cyclic successors of its nominal axis.
_NORMALS = np.array([[_E[(int(np.argmax(d)) + 1) % 3], _E[(int(np.argmax(d)) + 2) % 3]] for d in _NOMINAL])

Pair = tuple[float, float]
Five = tuple[Pair, Pair, Pair, Pair, Pair]


def nominal_lines(geometry: five_bar.Geometry | None = None) -> tuple[Array, Array]:
    """Nominal hinge directions (5, 3) at the zero pose and each one's tilt axes (5, 2, 3).

    Right angles (or ``None``): ``x, z, y, x, y`` and their cyclic successors.  Other
    link angles: the zero-pose axes of the geometry; the tilt axes are the right-angled
    ones made normal to each line (``a`` projected, ``b = d x a``).

    >>> d, n = nominal_lines(five_bar.Geometry(alpha2=1.4))
    >>> bool(np.allclose(np.einsum("hi,hki->hk", d, n), 0.0))
    True
    """
    if geometry is None or geometry.right_angled:
        return _NOMINAL, _NORMALS
    ax = five_bar.axes(0.0, 0.0, geometry)
    d = np.array([np.asarray(ax[h], dtype=float) for h in HINGES])
    a = _NORMALS[:, 0] - np.sum(_NORMALS[:, 0] * d, -1, keepdims=True) * d
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    return d, np.stack([a, np.cross(d, a)], 1)


def _pairs(name: str, value: object, n: int) -> tuple[Pair, ...]:
    a = np.asarray(value, dtype=float)
    if a.shape != (n, 2):
        raise ValueError(f"PlantErrors.{name} needs shape ({n}, 2), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"PlantErrors.{name} has non-finite values {a.tolist()}")
    return tuple((float(x), float(y)) for x, y in a)


@dataclass(frozen=True, slots=True)
class PlantErrors:
    """Imperfections of the mechanism (see the module docstring for the model).

    Attributes
    ----------
    servo_zero_offsets:
        ``(d1, d2)`` rad; true servo angle = reported + offset.
    hinge_tilts:
        Per hinge in :data:`HINGES` order, a small rotation ``(ta, tb)`` rad of its line.
    hinge_offsets:
        Per hinge, the line's shift ``(oa, ob)`` mm off O.
    link_compliance:
        rad per N mm of torque on the plate (>= 0).
    mocap_noise:
        rad, std per axis of the orientation noise of :meth:`Plant.observe` (>= 0).
    link_radius:
        mm, the length that weighs distance against angle in the loop closure (> 0).
    geometry:
        The link angles of the design the errors are relative to (default: right angles).
    """

    servo_zero_offsets: tuple[float, float] = (0.0, 0.0)
    hinge_tilts: Five = ((0.0, 0.0),) * 5  # type: ignore[assignment]
    hinge_offsets: Five = ((0.0, 0.0),) * 5  # type: ignore[assignment]
    link_compliance: float = 0.0
    mocap_noise: float = 0.0
    link_radius: float = 30.0
    geometry: five_bar.Geometry = five_bar.Geometry()
    # Derived once (the plant is evaluated per servo sample): hinge lines and their
    # Rodrigues matrices.  Not part of the value.
    _cache: dict = field(init=False, repr=False, compare=False, default_factory=dict)

    GEOMETRIC: ClassVar[tuple[str, ...]] = ("servo_zero_offsets", "hinge_tilts", "hinge_offsets")

    def __post_init__(self) -> None:
        z = np.asarray(self.servo_zero_offsets, dtype=float)
        if z.shape != (2,) or not np.all(np.isfinite(z)):
            raise ValueError(f"PlantErrors.servo_zero_offsets needs 2 finite numbers, got {self.servo_zero_offsets!r}")
        object.__setattr__(self, "servo_zero_offsets", (float(z[0]), float(z[1])))
        object.__setattr__(self, "hinge_tilts", _pairs("hinge_tilts", self.hinge_tilts, 5))
        object.__setattr__(self, "hinge_offsets", _pairs("hinge_offsets", self.hinge_offsets, 5))
        for name in ("link_compliance", "mocap_noise"):
            v = float(getattr(self, name))
            if not (v >= 0.0 and math.isfinite(v)):
                raise ValueError(f"PlantErrors.{name} = {v} must be finite and >= 0")
            object.__setattr__(self, name, v)
        if not (float(self.link_radius) > 0.0 and math.isfinite(self.link_radius)):
            raise ValueError(f"PlantErrors.link_radius = {self.link_radius} mm must be finite and > 0")
        object.__setattr__(self, "link_radius", float(self.link_radius))
        if not isinstance(self.geometry, five_bar.Geometry):
            raise ValueError(f"PlantErrors.geometry needs a kinematics.Geometry, got {type(self.geometry).__name__}")
        right = self.geometry.right_angled
        self._cache.update(nominal=nominal_lines(self.geometry), right=right,
                           home=None if right else five_bar.forward(0.0, 0.0, self.geometry))
        d, p = self.hinge_lines()
        K = np.zeros((5, 3, 3))
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -d[:, 2], d[:, 1], -d[:, 0]
        K = K - np.swapaxes(K, -1, -2)
        self._cache.update(
            d=d, p=p, K=K, K2=K @ K, ideal=not np.any(self.to_vector()), offsets=bool(np.any(p)),
            ideal_lines=not (np.any(self.hinge_tilts) or np.any(p)),
            ref=_frame(d[2], d[3]).T, c12=float(d[1] @ d[2]), c23=float(d[2] @ d[3]),
        )  # fmt: skip

    # ------------------------------------------------------------------ presets

    @classmethod
    def none(cls) -> PlantErrors:
        """The ideal mechanism: no errors, no compliance, no noise."""
        return cls()

    @classmethod
    def typical(cls, seed: int = 0) -> PlantErrors:
        """Seeded errors of the size a careful laminate build has.

        Hinge tilts of about 0.3 deg and offsets of about 0.1 mm (rms magnitude), servo
        zero offsets of about 0.3 deg (std), a compliance of 2e-4 rad per N mm (about
        0.07 deg for a 20 g load 30 mm off O) and mocap noise of 0.05 deg.

        >>> PlantErrors.typical(3) == PlantErrors.typical(3)
        True
        """
        rng = np.random.default_rng(seed)
        deg = math.pi / 180.0
        return cls(
            servo_zero_offsets=tuple(rng.normal(0.0, 0.3 * deg, 2)),  # type: ignore[arg-type]
            hinge_tilts=rng.normal(0.0, 0.3 * deg / math.sqrt(2.0), (5, 2)),  # type: ignore[arg-type]
            hinge_offsets=rng.normal(0.0, 0.1 / math.sqrt(2.0), (5, 2)),  # type: ignore[arg-type]
            link_compliance=2e-4,
            mocap_noise=0.05 * deg,
        )

    # ------------------------------------------------------------------ vector form

    def to_vector(self) -> Array:
        """Geometric fields as one vector: zero offsets (2, rad), tilts (10, rad), offsets (10, mm).

        >>> e = PlantErrors.typical(1)
        >>> PlantErrors.from_vector(e.to_vector(), e) == e
        True
        """
        parts = (self.servo_zero_offsets, self.hinge_tilts, self.hinge_offsets)
        return np.concatenate([np.ravel(np.asarray(p, dtype=float)) for p in parts])

    @classmethod
    def from_vector(cls, vec: ArrayLike, template: PlantErrors) -> PlantErrors:
        """``template`` with its geometric fields taken from ``vec`` (the :meth:`to_vector` layout)."""
        v = np.asarray(vec, dtype=float)
        if v.shape != (22,):
            raise ValueError(f"PlantErrors vector needs 22 numbers, got shape {v.shape}")
        return replace(
            template,
            servo_zero_offsets=(float(v[0]), float(v[1])),
            hinge_tilts=v[2:12].reshape(5, 2),  # type: ignore[arg-type]
            hinge_offsets=v[12:22].reshape(5, 2),  # type: ignore[arg-type]
        )

    @staticmethod
    def vector_names() -> tuple[str, ...]:
        """Names of the :meth:`to_vector` entries, with units."""
        names = ["servo_zero_offset_1_rad", "servo_zero_offset_2_rad"]
        for kind, unit in (("tilt", "rad"), ("offset", "mm")):
            names += [f"{kind}_{h}_{ab}_{unit}" for h in HINGES for ab in ("a", "b")]
        return tuple(names)

    @property
    def is_ideal(self) -> bool:
        """True when every geometric error is zero."""
        return bool(self._cache["ideal"])

    def hinge_lines(self) -> tuple[Array, Array]:
        """Real hinge lines in the reference pose: unit directions (5, 3) and points (5, 3) mm."""
        t = np.asarray(self.hinge_tilts)
        o = np.asarray(self.hinge_offsets)
        nominal, normals = self._cache["nominal"]
        rv = t[:, :1] * normals[:, 0] + t[:, 1:] * normals[:, 1]
        ang = np.linalg.norm(rv, axis=-1)
        axis = np.where(ang[:, None] > 0, rv / np.where(ang > 0, ang, 1.0)[:, None], nominal)
        d = np.einsum("hij,hj->hi", axis_angle_to_matrix(axis, ang), nominal)
        p = o[:, :1] * normals[:, 0] + o[:, 1:] * normals[:, 1]
        return d, p


def _field_names() -> tuple[str, ...]:
    return tuple(f.name for f in fields(PlantErrors))


def _rot_about(c: dict, h: int, angle: Array) -> Array:
    """Rotations by ``angle`` (...) about hinge ``h``'s direction: Rodrigues, K fixed."""
    a = np.asarray(angle)[..., None, None]
    return _EYE + np.sin(a) * c["K"][h] + (1.0 - np.cos(a)) * c["K2"][h]


_EYE = np.eye(3)


def _dot(a: Array, b: Array) -> Array:
    return (a * b).sum(-1)


_I1, _I2 = np.array([1, 2, 0]), np.array([2, 0, 1])


def _cross(a: Array, b: Array) -> Array:
    # np.cross is ~10x slower on small arrays; the servo simulator calls us per sample.
    return a[..., _I1] * b[..., _I2] - a[..., _I2] * b[..., _I1]


def _signed_angle(a: Array, b: Array, axis: Array) -> Array:
    """Angle turning ``a`` into ``b`` about unit ``axis``."""
    return np.arctan2(_dot(axis, _cross(a, b)), _dot(a, b) - _dot(a, axis) * _dot(b, axis))


def _frame(p: Array, q: Array) -> Array:
    e1 = p / np.linalg.norm(p, axis=-1, keepdims=True)
    e2 = q - _dot(q, e1)[..., None] * e1
    e2 = e2 / np.linalg.norm(e2, axis=-1, keepdims=True)
    return np.stack([e1, e2, _cross(e1, e2)], -1)


def _small_rotation(rv: Array) -> Array:
    ang = np.linalg.norm(rv, axis=-1)
    safe = np.where(ang > 0, ang, 1.0)
    axis = np.where(ang[..., None] > 0, rv / safe[..., None], np.array([1.0, 0.0, 0.0]))
    return axis_angle_to_matrix(axis, ang)


def _mv(R: Array, v: Array) -> Array:
    return (R @ v[..., None])[..., 0] if np.ndim(v) == np.ndim(R) - 1 else R @ v


def plate_rotation_with(
    errors: PlantErrors,
    theta1: ArrayLike,
    theta2: ArrayLike,
    load: ArrayLike | None = None,
    *,
    iterations: int = 30,
) -> Array:
    """True plate orientation (..., 3, 3) for the servos' reported angles (rad).

    Pure and vectorised; ``load`` is a torque (..., 3) on the plate in N mm, chassis
    frame.  The plate frame is that of :func:`spm_mechanism.kinematics.five_bar.forward`, which
    this equals exactly for :meth:`PlantErrors.none`.

    >>> import numpy as np
    >>> e = PlantErrors.typical(0)
    >>> R = plate_rotation_with(e, np.zeros(4), np.linspace(-0.5, 0.5, 4))
    >>> R.shape, bool(np.allclose(R @ np.swapaxes(R, -1, -2), np.eye(3)))
    ((4, 3, 3), True)
    """
    t1, t2 = np.broadcast_arrays(np.asarray(theta1, dtype=float), np.asarray(theta2, dtype=float))
    t1 = t1 + errors.servo_zero_offsets[0]
    t2 = t2 + errors.servo_zero_offsets[1]
    if errors._cache["ideal_lines"]:
        R = five_bar.forward(t1, t2, errors.geometry)
    else:
        R = _closed_loop(errors, t1, t2, iterations)
        if not errors._cache["right"]:  # the motion from the zero pose, onto the design's plate frame
            R = R @ errors._cache["home"]
    if load is not None and errors.link_compliance > 0.0:
        tau = np.asarray(load, dtype=float)
        if tau.shape[-1:] != (3,):
            raise ValueError(f"load needs 3 torque components (N mm), got shape {tau.shape}")
        R = _small_rotation(errors.link_compliance * tau) @ R
    return R


def _closed_loop(errors: PlantErrors, t1: Array, t2: Array, iterations: int) -> Array:
    c = errors._cache
    d, p = c["d"], c["p"]
    L = errors.link_radius
    R1 = _rot_about(c, 0, t1)
    R2 = _rot_about(c, 4, t2)
    a1 = _mv(R1, d[1])  # crank 1's w1 axis
    dB = _mv(R2, d[3])  # crank 2's w2 axis
    # Directions first, in closed form (exact when every line passes through O): the
    # coupler - plate axis lies at its built angles from a1 and from dB, the
    # intersection of two cones; working mode: the side of a1 x dB, as in the ideal.
    c12, c23 = c["c12"], c["c23"]
    g = _dot(a1, dB)
    n = _cross(a1, dB)
    s2 = np.maximum(1.0 - g * g, 1e-300)
    ca = (c12 - c23 * g) / s2
    cb = (c23 - c12 * g) / s2
    cc = np.sqrt(np.maximum(1.0 - ca * ca - cb * cb - 2.0 * ca * cb * g, 0.0) / s2)
    a2 = ca[..., None] * a1 + cb[..., None] * dB + cc[..., None] * n
    # Plate rotation: takes its built (v, w2) directions onto (a2, dB).
    Rp = _frame(a2, dB) @ c["ref"]
    if not c["offsets"]:
        return Rp
    # Offsets: the spatial loop is over-constrained; Gauss-Newton on the passive angles
    # of chain A from the spherical solution (one or two steps: offsets are small).
    b1 = _signed_angle(d[2], _mv(np.swapaxes(R1, -1, -2), a2), d[1])
    Rw1 = _rot_about(c, 1, b1)
    b2 = _signed_angle(d[3], _mv(np.swapaxes(R1 @ Rw1, -1, -2), dB), d[2])
    # Fixed through the iterations: the w1 line (a1 through q1) and the target line.
    q1 = _mv(R1, p[1]) + p[0] - _mv(R1, p[0])
    pB = _mv(R2, p[3]) + p[4] - _mv(R2, p[4])
    # Columns the coupler and the plate carry: (p1, d2, p2) and (p2, d3, p3).
    coupler_cols = np.stack([p[1], d[2], p[2]], -1)
    plate_cols = np.stack([p[2], d[3], p[3]], -1)

    def perp(x: Array) -> Array:
        return x - _dot(x, dB)[..., None] * dB

    for _ in range(iterations):
        Rc = R1 @ _rot_about(c, 1, b1)
        Rp = Rc @ _rot_about(c, 2, b2)
        C = Rc @ coupler_cols
        P = Rp @ plate_cols
        # x -> R x + o for each link: o = (a point of its inboard hinge) - R (that point).
        q2 = q1 - C[..., 0] + C[..., 2]  # a point of the v line, now
        a2c = C[..., 1]
        dA = P[..., 1]
        pA = q2 - P[..., 0] + P[..., 2]
        rd, rp = dA - dB, perp(pA - pB) / L
        j1d, j1p = _cross(a1, dA), perp(_cross(a1, pA - q1)) / L
        j2d, j2p = _cross(a2c, dA), perp(_cross(a2c, pA - q2)) / L
        # Gauss-Newton on two unknowns: 2 x 2 normal equations, solved in closed form.
        g11 = _dot(j1d, j1d) + _dot(j1p, j1p)
        g12 = _dot(j1d, j2d) + _dot(j1p, j2p)
        g22 = _dot(j2d, j2d) + _dot(j2p, j2p)
        h1 = _dot(j1d, rd) + _dot(j1p, rp)
        h2 = _dot(j2d, rd) + _dot(j2p, rp)
        det = g11 * g22 - g12 * g12
        det = np.where(np.abs(det) > 1e-300, det, 1e-300)
        s1 = (g22 * h1 - g12 * h2) / det
        s2_ = (g11 * h2 - g12 * h1) / det
        b1, b2 = b1 - s1, b2 - s2_
        # Linear convergence whose rate scales with the residual: fast for small offsets.
        if max(float(np.max(np.abs(s1), initial=0.0)), float(np.max(np.abs(s2_), initial=0.0))) < 1e-11:
            break
    return R1 @ _rot_about(c, 1, b1) @ _rot_about(c, 2, b2)


class Plant:
    """A simulated mechanism with seeded mocap-like noise.

    Parameters
    ----------
    errors:
        The imperfections; ``None`` means :meth:`PlantErrors.typical` with ``seed``.
    seed:
        Seeds the default errors and the noise stream of :meth:`observe`.

    >>> p = Plant(seed=1)
    >>> p.observe(0.1, 0.2).shape
    (3, 3)
    """

    __slots__ = ("errors", "_rng")

    def __init__(self, errors: PlantErrors | None = None, seed: int = 0) -> None:
        self.errors = PlantErrors.typical(seed) if errors is None else errors
        # Separate stream from the one that drew the default errors.
        self._rng = np.random.default_rng([seed, 7])

    def plate_rotation(self, theta1: ArrayLike, theta2: ArrayLike, load: ArrayLike | None = None) -> Array:
        """True plate orientation (..., 3, 3) for reported servo angles; no noise."""
        c = self.errors._cache
        if load is None and np.ndim(theta1) == 0 and np.ndim(theta2) == 0 and not c["ideal_lines"] and c["right"]:
            # one pose (the simulators, per frame): the plain-float path, same result
            from spm_mechanism.plants.plant_fast import plate_rotation_one

            return np.array(plate_rotation_one(self.errors, float(theta1), float(theta2)))
        return plate_rotation_with(self.errors, theta1, theta2, load)

    def observe(self, theta1: ArrayLike, theta2: ArrayLike, load: ArrayLike | None = None) -> Array:
        """What a tracking system sees: :meth:`plate_rotation` turned by seeded noise."""
        R = self.plate_rotation(theta1, theta2, load)
        if self.errors.mocap_noise == 0.0:
            return R
        noise = self._rng.normal(0.0, self.errors.mocap_noise, R.shape[:-2] + (3,))
        return _small_rotation(noise) @ R
