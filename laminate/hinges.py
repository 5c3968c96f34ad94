"""Flexure hinge model: range, stiffness, twist, strain and axis drift, vectorised.

A hinge is a strip of the laminate, ``gap`` wide (mm, across the hinge line) and
``width`` long (mm, along it: the hinge-line length), where the rigid and adhesive
layers are removed and only the flexible layers remain.  Every figure here is a
closed-form expression of numpy arrays, so a whole parameter grid is evaluated at
once; :func:`sweep` builds such grids for ``laminate hinge-study``.

Model and its assumptions
-------------------------
*Range.*  The bent flexure is an arc of length ``L`` and radius ``r = L / phi``; the
rigid layers on the inside of the fold collide when ``r`` shrinks to ``h``, the
distance from the flexible layers' mid-plane to the far face of that rigid layer
(:func:`laminate.layup.lever_arms`), so ``phi_max = L / h``, capped at 180 deg; each
fold direction has its own ``h`` (``below`` closes the bottom faces together).

*Bending stiffness* about the hinge axis: the flexible layers as one composite
beam, bonded, about their modulus-weighted neutral axis, ``EI = w sum E_i (t_i^3/12 +
t_i d_i^2)``, over the gap: ``k = EI / L`` (N mm/rad).  With ``bonded=False`` the
layers bend independently: ``EI = w sum E_i t_i^3 / 12``, each layer's strain from
its own mid-plane.  The presets have no adhesive between fabric and polyester, so
in the gap the unbonded model is the closer one for them; the bonded one is the
upper bound (and puts the fabric's outer faces far from the neutral axis).

*Twist stiffness* about the in-plane axis across the hinge (in the sheet, at right
angles to the hinge line, through its middle).  That is the parasitic rotation the
paper calls hinge twist: it tilts the fold axis out of the sheet.  (Rotation about
the sheet normal bends the strip in its own plane, ``~ E t w^3``, and is far stiffer.)
Body B turning by ``theta`` about that axis moves the point of its edge at distance
``x`` along the hinge line out of the sheet by ``theta x``.  The strip resists in two
ways (plate-strip model, energies added):

- Saint-Venant torsion of the strip as a bar of cross-section ``w x t`` and length
  ``L``: ``GJ / L`` with ``GJ = w G t^3 / 3`` for one thin layer; for bonded layers
  ``GJ = 4 w sum G_i (t_i^3/12 + t_i e_i^2)`` about the shear-weighted centre plane
  (``e_i`` the offset of layer ``i``), for unbonded ones ``w sum G_i t_i^3 / 3``.
- The rigid bodies clamp both ends of the strip, so each slice ``dx`` is a
  clamped-guided beam of length ``L`` deflected by ``theta x``: stiffness
  ``12 (EI/w) dx / L^3`` at lever ``x``, which integrates over ``x`` in
  ``[-w/2, w/2]`` to ``EI w^2 / L^3``.

``k_twist = GJ / L + EI w^2 / L^3`` and the twist ratio ``k_twist / k_bend = GJ/EI +
(w/L)^2``: a short, long-lined hinge resists twist far better than a long, short one
-- the paper's trade-off between twist and range.  (A Ritz solution with the cubic
clamped-guided shape gives 6/5 of the torsion term; the first term is exact for
long strips, and the second dominates whenever ``w > L``.)

*Strain.*  At a fold ``phi`` the curvature is ``phi / L``; a layer's peak bending
strain is its far face's distance from the neutral axis times that curvature,
compared with its material's ``strain_limit``.

*Axis drift.*  A bent flexure is not a pin.  The pose of body B after a fold ``phi``
(arc of length ``L``) equals a pure rotation by ``phi`` about the pole
``(L/2, L/phi - (L/2) cot(phi/2))`` in the plane across the hinge, with the flexure
from ``(0, 0)`` to ``(L, 0)`` and the fold bending towards ``+z``: the effective pivot
stays over the hinge line but leaves the mid-plane towards the inside of the fold
by ``delta(phi) = L (1/phi - cot(phi/2)/2)`` -- ``~ L phi / 12`` for small folds,
``L / pi`` at 180 deg.  It grows monotonically with ``phi``, so its maximum over the
range is at ``phi_max``.  This is what moves a spherical mechanism's hinge axes off
their common point O.

*Castellated hinges* (Doshi et al., cited in the paper; geometry after
``foldable_robotics.parts.castellated_hinge2`` by D. Aukes): the rigid and adhesive
layers are removed over a central strip of ``flex_length`` and, in alternate
segments of ``pitch`` along the hinge line, over ``gap / 2`` more on one side --
the other side in the layer above, the other side again in the next segment
(:func:`castellated_cutout`).  The flexure is free over ``flex_length`` only (in each
segment's set-back part it stays bonded to the rigid layer on its other face), so
it bends, twists and strains like a simple hinge of gap ``flex_length``: stiffer
against twist, higher strain.  The rigid layers on the inside of the fold clear
each other further: in every segment one of them is set back by ``(gap -
flex_length) / 2`` beyond the flexure's end, which :func:`castellated_range` turns
into a range (never 180 deg unless ``flex_length >= pi h``, as the paper notes).

>>> from laminate.layup import preset
>>> paper = preset("paper")
>>> h = max(lever_arms(paper))
>>> f = evaluate(paper, gap=math.pi * h, width=10.0)
>>> round(float(np.degrees(f.range_rad)), 6)
180.0
>>> round(float(f.bending_stiffness), 3), round(float(f.twist_ratio), 2)
(3.266, 11.92)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from laminate.errors import DesignError
from laminate.layup import Layup, lever_arms  # lever_arms: used by the module doctest

if TYPE_CHECKING:  # shapely only in the castellated-geometry function
    from shapely.geometry import LineString, Polygon

HingeKind = Literal["simple", "castellated"]
KINDS: tuple[str, ...] = ("simple", "castellated")

Side = Literal["below", "above"]

ArrayLike = float | np.ndarray | Sequence[float]

# Coarse scan plus bisection steps for the castellated contact angle.
_SCAN_STEPS = 24
_BISECT_STEPS = 36


# --------------------------------------------------------------------------- section


@dataclass(frozen=True, slots=True, eq=False)
class Section:
    """Cross-section figures of a layup's flexible layers, arrays over a thickness.

    All arrays share the shape of ``flex_thickness`` (``far_face`` has one more
    leading axis, one entry per flexible layer).

    Attributes
    ----------
    layer_names, strain_limits:
        The flexible layers, bottom first, and their materials' strain limits.
    varied_layer:
        Name of the flexible layer whose thickness ``flex_thickness`` sets (the
        stiffest one, largest ``E t^3``).
    flex_thickness:
        That layer's thickness, mm.
    bending_rigidity:
        ``EI`` per unit hinge-line length, N mm (N mm^2 per mm).
    torsion_rigidity:
        ``GJ`` per unit hinge-line length, N mm.
    far_face:
        Each layer's far-face distance from the neutral axis, mm.
    lever_below, lever_above:
        ``h`` for a fold closing the bottom / top faces together, mm (0: nothing
        collides on that side).
    inner_below, inner_above:
        Distance from the mid-plane to the flexible stack's face on that side, mm.
    """

    layer_names: tuple[str, ...]
    strain_limits: tuple[float, ...]
    varied_layer: str
    flex_thickness: np.ndarray
    bending_rigidity: np.ndarray
    torsion_rigidity: np.ndarray
    far_face: np.ndarray
    lever_below: np.ndarray
    lever_above: np.ndarray
    inner_below: np.ndarray
    inner_above: np.ndarray


#: The material properties the hinge model uses, of every flexible layer.
HINGE_MODEL_NEEDS = ("youngs_modulus", "shear_modulus", "strain_limit")


def varied_layer_index(layup: Layup) -> int:
    """Index in ``layup.layers`` of the stiffest flexible layer (largest ``E t^3``).

    >>> from laminate.layup import preset
    >>> preset("paper").layers[varied_layer_index(preset("paper"))].name
    'polyester'
    """
    best, best_i = -1.0, -1
    for i, layer in enumerate(layup.layers):
        if layer.role == "flexible":
            # A material without a modulus (the hinge study refuses it) ranks by thickness.
            e = layer.material.youngs_modulus
            s = (1.0 if e is None else e) * layer.thickness**3
            if s > best:
                best, best_i = s, i
    return best_i


def section(layup: Layup, flex_thickness: ArrayLike | None = None, *, bonded: bool = True) -> Section:
    """Section figures of ``layup``'s flexible layers.

    Parameters
    ----------
    layup:
        The stack.
    flex_thickness:
        Thickness(es) of the stiffest flexible layer, mm; ``None`` keeps the layup's.
        The layers above it move up with it, so ``h`` changes too.
    bonded:
        Whether the flexible layers act as one bonded beam (default) or bend
        independently.

    >>> from laminate.layup import preset
    >>> s = section(preset("five-layer"))
    >>> round(float(s.bending_rigidity), 4) == round(4900.0 * 0.127**3 / 12, 4)
    True
    """
    k = varied_layer_index(layup)
    t_var = np.asarray(layup.layers[k].thickness if flex_thickness is None else flex_thickness, dtype=float)
    if np.any(~np.isfinite(t_var)) or np.any(t_var <= 0.0):
        bad = t_var[~(np.isfinite(t_var) & (t_var > 0.0))].ravel()[0]
        raise DesignError(f"layup '{layup.name}': flexible thickness {bad:g} mm must be positive")
    delta = t_var - layup.layers[k].thickness
    bounds = layup.z_bounds()
    # Face heights of every layer, arrays over the varied thickness.
    z0 = [b[0] + (delta if j > k else 0.0) for j, b in enumerate(bounds)]
    z1 = [b[1] + (delta if j >= k else 0.0) for j, b in enumerate(bounds)]
    flex = [j for j, layer in enumerate(layup.layers) if layer.role == "flexible"]
    lo = np.min(np.broadcast_arrays(*[z0[j] for j in flex]), axis=0)
    hi = np.max(np.broadcast_arrays(*[z1[j] for j in flex]), axis=0)
    mid = 0.5 * (lo + hi)
    below = np.zeros_like(mid)
    above = np.zeros_like(mid)
    for j, layer in enumerate(layup.layers):
        if layer.role != "rigid":
            continue
        below = np.where(z1[j] <= mid, np.maximum(below, mid - z0[j]), below)
        above = np.where(z0[j] >= mid, np.maximum(above, z1[j] - mid), above)

    mats = [layup.layers[j].material for j in flex]
    t = [z1[j] - z0[j] for j in flex]
    zc = [0.5 * (z0[j] + z1[j]) for j in flex]
    # Missing constants give NaN stiffness (the lever arms need only thicknesses).
    E = [math.nan if m.youngs_modulus is None else m.youngs_modulus for m in mats]
    G = [math.nan if m.shear_modulus is None else m.shear_modulus for m in mats]
    if bonded:
        zn = sum(e * ti * z for e, ti, z in zip(E, t, zc)) / sum(e * ti for e, ti in zip(E, t))
        zs = sum(g * ti * z for g, ti, z in zip(G, t, zc)) / sum(g * ti for g, ti in zip(G, t))
        ei = sum(e * (ti**3 / 12.0 + ti * (z - zn) ** 2) for e, ti, z in zip(E, t, zc))
        gj = 4.0 * sum(g * (ti**3 / 12.0 + ti * (z - zs) ** 2) for g, ti, z in zip(G, t, zc))
        far = [np.maximum(np.abs(z1[j] - zn), np.abs(z0[j] - zn)) for j in flex]
    else:
        ei = sum(e * ti**3 / 12.0 for e, ti in zip(E, t))
        gj = sum(g * ti**3 / 3.0 for g, ti in zip(G, t))
        far = [0.5 * ti for ti in t]
    shape = t_var.shape
    return Section(
        layer_names=tuple(layup.layers[j].name for j in flex),
        strain_limits=tuple(math.nan if m.strain_limit is None else m.strain_limit for m in mats),
        varied_layer=layup.layers[k].name,
        flex_thickness=t_var,
        bending_rigidity=np.broadcast_to(ei, shape).astype(float),
        torsion_rigidity=np.broadcast_to(gj, shape).astype(float),
        far_face=np.stack([np.broadcast_to(f, shape) for f in far]).astype(float),
        lever_below=np.broadcast_to(below, shape).astype(float),
        lever_above=np.broadcast_to(above, shape).astype(float),
        inner_below=np.broadcast_to(mid - lo, shape).astype(float),
        inner_above=np.broadcast_to(hi - mid, shape).astype(float),
    )


# --------------------------------------------------------------------------- figures


def fold_range(length: ArrayLike, lever_arm: ArrayLike) -> np.ndarray:
    """Largest fold (rad) before the inner rigid layers collide: ``L / h``, at most pi.

    A side without a rigid layer (``h = 0``) folds the full 180 deg.

    >>> float(fold_range(math.pi * 0.5, 0.5)) == math.pi
    True
    >>> float(fold_range(1.0, 2.0))
    0.5
    """
    L = np.asarray(length, dtype=float)
    h = np.asarray(lever_arm, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        phi = np.where(h > 0.0, L / np.where(h > 0.0, h, 1.0), np.pi)
    return np.minimum(phi, np.pi)


def _castellated_contact(phi: np.ndarray, flex: np.ndarray, setback: np.ndarray,
                         h: np.ndarray, inner: np.ndarray) -> np.ndarray:
    """True where the inner rigid layers of a castellated segment overlap at fold ``phi``.

    Frame: the arc's centre at the origin, body A fixed with its rigid face on the
    radius through the arc's start, body B's rigid face ``setback`` further along
    its own mid-plane than the arc's end; both rigid layers span ``[inner, h]``
    towards the centre.  Contact is a convex corner of one body entering the other:
    A's far corner in B (B's set-back zone holds only the flexure, up to ``inner``),
    or B's far corner in A (A is solid up to ``h`` behind its face).
    """
    r = flex / phi
    s, c = np.sin(phi), np.cos(phi)
    # A's far corner in B's frame: along B's mid-plane from the arc end, and height.
    sa = (h - r) * s
    na = r * (1.0 - c) + h * c
    a_in_b = ((sa >= setback) & (na <= h)) | ((sa >= 0.0) & (sa < setback) & (na <= inner))
    # B's far corner in A's frame.
    xb = (r - h) * s + setback * c
    nb = (r - h) * (1.0 - c) + setback * s
    b_in_a = (xb <= 0.0) & (nb <= 0.0)
    return a_in_b | b_in_a


def castellated_range(flex_length: ArrayLike, gap: ArrayLike, lever_arm: ArrayLike,
                      inner: ArrayLike = 0.0) -> np.ndarray:
    """Largest fold (rad, at most pi) of a castellated hinge, one fold direction.

    Parameters
    ----------
    flex_length:
        Free flexure length ``l``, mm.
    gap:
        Castellation depth ``g >= l``: the rigid layers are cut over ``g`` across the
        hinge line, ``l`` of it on both sides at once; the inner rigid layer of the
        fold is set back by ``(g - l) / 2`` on one body in every segment.
    lever_arm:
        ``h`` on the inside of the fold, mm.
    inner:
        Height of the flexible stack's face on that side above the mid-plane, mm.

    With no set-back (``g = l``) this is the simple hinge's ``l / h``:

    >>> float(castellated_range(1.0, 1.0, 2.0))
    0.5
    >>> bool(castellated_range(1.0, 3.0, 2.0) > 0.5)
    True
    """
    flex, g, h, inner = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in
                                              (flex_length, gap, lever_arm, inner)))
    if np.any(flex <= 0.0) or np.any(g < flex):
        bad = np.flatnonzero(((flex <= 0.0) | (g < flex)).ravel())[0]
        raise DesignError(
            f"castellated hinge: flex length {flex.ravel()[bad]:g} mm must be positive and "
            f"at most the gap {g.ravel()[bad]:g} mm")
    setback = 0.5 * (g - flex)
    lo = fold_range(flex, h)  # no contact can happen before r = h
    out = np.full(flex.shape, np.pi)
    todo = (h > 0.0) & (lo < np.pi) & _castellated_contact(np.full(flex.shape, np.pi), flex, setback, h, inner)
    if not np.any(todo):
        return out
    f, sb, hh, ii, a = flex[todo], setback[todo], h[todo], inner[todo], lo[todo]
    # Coarse scan for the first colliding angle, then bisection inside that step.
    steps = a[None, :] + (np.pi - a[None, :]) * np.linspace(0.0, 1.0, _SCAN_STEPS + 1)[1:, None]
    hit = _castellated_contact(steps, f[None, :], sb[None, :], hh[None, :], ii[None, :])
    first = np.argmax(hit, axis=0)
    hi = steps[first, np.arange(f.size)]
    lo_ = np.where(first > 0, steps[np.maximum(first - 1, 0), np.arange(f.size)], a)
    for _ in range(_BISECT_STEPS):
        m = 0.5 * (lo_ + hi)
        c = _castellated_contact(m, f, sb, hh, ii)
        hi = np.where(c, m, hi)
        lo_ = np.where(c, lo_, m)
    out[todo] = lo_
    return out


def bending_stiffness(rigidity: ArrayLike, width: ArrayLike, length: ArrayLike) -> np.ndarray:
    """``k = EI w / L`` (N mm/rad) from the rigidity per unit width (N mm).

    >>> float(bending_stiffness(2.0, 10.0, 4.0))
    5.0
    """
    return np.asarray(rigidity, dtype=float) * np.asarray(width, dtype=float) / np.asarray(length, dtype=float)


def twist_stiffness(rigidity: ArrayLike, torsion: ArrayLike, width: ArrayLike, length: ArrayLike) -> np.ndarray:
    """Stiffness (N mm/rad) about the in-plane axis across the hinge.

    ``GJ w / L`` (Saint-Venant torsion) ``+ EI w^3 / L^3`` (the clamped strip's slices
    bending out of the sheet), from the per-width rigidities (N mm).

    >>> float(twist_stiffness(1.0, 0.0, 10.0, 10.0)) == float(bending_stiffness(1.0, 10.0, 10.0))
    True
    """
    w = np.asarray(width, dtype=float)
    L = np.asarray(length, dtype=float)
    return np.asarray(torsion, dtype=float) * w / L + np.asarray(rigidity, dtype=float) * w**3 / L**3


def layer_strains(far_face: ArrayLike, fold: ArrayLike, length: ArrayLike) -> np.ndarray:
    """Peak bending strain of each layer: far-face distance times ``fold / L``.

    >>> float(layer_strains(0.05, math.pi, math.pi))
    0.05
    """
    return np.asarray(far_face, dtype=float) * np.asarray(fold, dtype=float) / np.asarray(length, dtype=float)


def axis_drift(length: ArrayLike, fold: ArrayLike) -> np.ndarray:
    """Distance (mm) of the effective pivot from the hinge line's mid-plane point.

    ``L (1/phi - cot(phi/2)/2)``, towards the inside of the fold; 0 flat, ``L/pi`` at
    180 deg.

    >>> round(float(axis_drift(math.pi, math.pi)), 12)
    1.0
    >>> float(axis_drift(2.0, 0.0))
    0.0
    """
    L = np.asarray(length, dtype=float)
    phi = np.abs(np.asarray(fold, dtype=float))
    small = phi < 1e-3
    p = np.where(small, 1.0, phi)
    exact = 1.0 / p - 0.5 / np.tan(0.5 * p)
    series = phi / 12.0 + phi**3 / 720.0  # Laurent series of the same, for tiny folds
    return L * np.where(small, series, exact)


@dataclass(frozen=True, slots=True, eq=False)
class HingeFigures:
    """The model's figures for one hinge or a grid of them (arrays broadcast together).

    Angles are radians, lengths mm, stiffnesses N mm/rad.  ``layer_strain`` and
    ``strain_ratio`` have a leading axis over ``layer_names``.
    """

    kind: str
    layer_names: tuple[str, ...]
    flex_length: np.ndarray
    range_below: np.ndarray
    range_above: np.ndarray
    bending_stiffness: np.ndarray
    twist_stiffness: np.ndarray
    fold: np.ndarray
    layer_strain: np.ndarray
    strain_ratio: np.ndarray
    axis_drift: np.ndarray
    axis_drift_max: np.ndarray

    @property
    def range_rad(self) -> np.ndarray:
        """The fold allowed both ways: the smaller of the two directions."""
        return np.minimum(self.range_below, self.range_above)

    @property
    def twist_ratio(self) -> np.ndarray:
        """Twist over bending stiffness (dimensionless)."""
        return self.twist_stiffness / self.bending_stiffness

    @property
    def peak_strain(self) -> np.ndarray:
        """Largest strain over the flexible layers."""
        return self.layer_strain.max(axis=0)

    @property
    def worst_strain_ratio(self) -> np.ndarray:
        """Largest strain over strain limit over the flexible layers (> 1 fails)."""
        return self.strain_ratio.max(axis=0)


def _check_positive(what: str, value: np.ndarray) -> None:
    bad = ~(np.isfinite(value) & (value > 0.0))
    if np.any(bad):
        raise DesignError(f"hinge {what} {value[bad].ravel()[0]:g} mm must be positive")


def evaluate(layup: Layup, gap: ArrayLike, width: ArrayLike, *, kind: str = "simple",
             flex_length: ArrayLike | None = None, flex_thickness: ArrayLike | None = None,
             fold: ArrayLike | None = None, bonded: bool = True) -> HingeFigures:
    """All figures of hinges in ``layup``; array arguments broadcast together.

    Parameters
    ----------
    layup:
        The stack.
    gap:
        Width of the strip without rigid layers across the hinge line, mm (for a
        castellated hinge, the castellation depth).
    width:
        Hinge-line length, mm.
    kind:
        ``"simple"`` or ``"castellated"``.
    flex_length:
        Castellated only: free flexure length, mm (default ``gap / 2``).
    flex_thickness:
        Thickness of the stiffest flexible layer, mm (default: the layup's).
    fold:
        Fold (rad) at which strain and drift are evaluated; default each hinge's
        own range.  Folds beyond a hinge's range are evaluated at its range.
    bonded:
        Flexible layers bonded into one beam (default) or independent.

    >>> from laminate.layup import preset
    >>> f = evaluate(preset("one-sided"), gap=[1.0, 2.0], width=10.0)
    >>> np.degrees(f.range_above).tolist()   # nothing rigid above: folds fully that way
    [180.0, 180.0]
    """
    if kind not in KINDS:
        raise DesignError(f"unknown hinge type '{kind}' (types: {', '.join(KINDS)})")
    g = np.asarray(gap, dtype=float)
    w = np.asarray(width, dtype=float)
    _check_positive("gap", g)
    _check_positive("width", w)
    sec = section(layup, flex_thickness, bonded=bonded)
    if kind == "simple":
        if flex_length is not None:
            raise DesignError("flex length applies to castellated hinges only")
        L = g
        below = fold_range(L, sec.lever_below)
        above = fold_range(L, sec.lever_above)
    else:
        L = 0.5 * g if flex_length is None else np.asarray(flex_length, dtype=float)
        _check_positive("flex length", np.asarray(L))
        below = castellated_range(L, g, sec.lever_below, sec.inner_below)
        symmetric = (np.array_equal(sec.lever_below, sec.lever_above)
                     and np.array_equal(sec.inner_below, sec.inner_above))
        above = below if symmetric else castellated_range(L, g, sec.lever_above, sec.inner_above)
    L = np.asarray(L, dtype=float)
    both = np.minimum(below, above)
    phi = both if fold is None else np.minimum(np.abs(np.asarray(fold, dtype=float)), both)
    # Layers on a leading axis, aligned with the broadcast shape of the rest.
    far = sec.far_face
    nd = max(np.ndim(phi), np.ndim(L), far.ndim - 1)
    far = far.reshape(far.shape[:1] + (1,) * (nd - (far.ndim - 1)) + far.shape[1:])
    strains = layer_strains(far, phi, L)
    limits = np.asarray(sec.strain_limits).reshape((-1,) + (1,) * (strains.ndim - 1))
    return HingeFigures(
        kind=kind,
        layer_names=sec.layer_names,
        flex_length=np.broadcast_to(L, np.broadcast_shapes(L.shape, g.shape)),
        range_below=below,
        range_above=above,
        bending_stiffness=bending_stiffness(sec.bending_rigidity, w, L),
        twist_stiffness=twist_stiffness(sec.bending_rigidity, sec.torsion_rigidity, w, L),
        fold=phi,
        layer_strain=strains,
        strain_ratio=strains / limits,
        axis_drift=axis_drift(L, phi),
        axis_drift_max=axis_drift(L, both),
    )


def castellated_gap(layup: Layup, range_rad: float, flex_length: float) -> float:
    """Shortest castellation depth (mm) giving ``+-range_rad`` with ``flex_length``.

    Raises
    ------
    DesignError
        When no depth reaches the range (180 deg needs ``flex_length >= pi h``).

    >>> from laminate.layup import preset, hinge_gap
    >>> g = castellated_gap(preset("paper"), math.radians(120), 1.0)
    >>> 1.0 < g < 40.0
    True
    """
    sec = section(layup)
    h = max(float(sec.lever_below), float(sec.lever_above))
    if flex_length <= 0.0:
        raise DesignError(f"castellated hinge: flex length {flex_length:g} mm must be positive")

    def reach(g: float) -> float:
        return float(min(castellated_range(flex_length, g, sec.lever_below, sec.inner_below),
                         castellated_range(flex_length, g, sec.lever_above, sec.inner_above)))

    if reach(flex_length) >= range_rad:
        return flex_length
    hi = max(2.0 * flex_length, 1.0)
    while reach(hi) < range_rad - 1e-12:
        hi *= 2.0
        if hi > 1e4 * max(h, flex_length):
            raise DesignError(
                f"castellated hinge: flex length {flex_length:g} mm cannot fold "
                f"+-{math.degrees(range_rad):g} deg in this layup (h = {h:.3f} mm; "
                f"180 deg needs flex length >= {math.pi * h:.3f} mm)")
    lo = flex_length
    for _ in range(60):
        m = 0.5 * (lo + hi)
        lo, hi = (lo, m) if reach(m) >= range_rad else (m, hi)
    return hi


# --------------------------------------------------------------------------- geometry


def castellated_cutout(line: LineString, gap: float, side: Side, *, flex_length: float, pitch: float) -> Polygon:
    """Region removed from every rigid and adhesive layer on ``side`` for a castellated hinge.

    Parameters
    ----------
    line:
        The hinge line, a two-point ``shapely.LineString``.
    gap:
        Castellation depth, mm: the region spans ``gap / 2`` to each side of the line.
    side:
        ``"below"`` for layers under the flexible layers, ``"above"`` for those over them.
    flex_length:
        Free flexure length, mm (``0 < flex_length <= gap``): a strip this wide,
        centred on the line, is removed on both sides along the whole line.
    pitch:
        Castellation length along the line, mm; the line gets ``max(1,
        round(length / pitch))`` equal segments.  Segment ``k`` (from the line's
        start) is cut back to ``gap / 2`` on the right of the line below and on the
        left above for even ``k``; the other way round for odd ``k``.

    Returns
    -------
    shapely.Polygon
        One polygon (the segments join through the central strip).

    >>> from shapely.geometry import LineString
    >>> cut = castellated_cutout(LineString([(0, 0), (10, 0)]), 3.0, "below", flex_length=1.0, pitch=2.0)
    >>> round(cut.area, 6) == 10 * 1.0 + 10 * (1.5 - 0.5)
    True
    """
    import shapely
    from shapely.geometry import Polygon

    if side not in ("below", "above"):
        raise DesignError(f"castellated hinge: side must be 'below' or 'above', got {side!r}")
    if not (0.0 < flex_length <= gap) or not math.isfinite(gap):
        raise DesignError(
            f"castellated hinge: flex length {flex_length:g} mm must be positive and at most the gap {gap:g} mm")
    if not (pitch > 0.0 and math.isfinite(pitch)):
        raise DesignError(f"castellated hinge: pitch {pitch:g} mm must be positive")
    (x0, y0), (x1, y1) = line.coords[0], line.coords[-1]
    length = math.hypot(x1 - x0, y1 - y0)
    if length <= 0.0:
        raise DesignError("castellated hinge: the hinge line has zero length")
    ux, uy = (x1 - x0) / length, (y1 - y0) / length
    nx, ny = -uy, ux  # left normal

    def quad(s0: float, s1: float, v0: float, v1: float) -> Polygon:
        pts = [(x0 + ux * s + nx * v, y0 + uy * s + ny * v) for s, v in ((s0, v0), (s1, v0), (s1, v1), (s0, v1))]
        return Polygon(pts)

    n = max(1, round(length / pitch))
    from laminate.limits import LIMITS

    if n > LIMITS.hinge_segments:
        raise DesignError(
            f"castellated hinge: pitch {pitch:g} mm makes {n} castellations along {length:.3f} mm, more than "
            f"the limit of {LIMITS.hinge_segments} (segments per hinge)")
    step = length / n
    half, core = 0.5 * gap, 0.5 * flex_length
    parts = [quad(0.0, length, -core, core)]
    for k in range(n):
        right = (k % 2 == 0) == (side == "below")
        parts.append(quad(k * step, (k + 1) * step, -half, 0.0) if right else quad(k * step, (k + 1) * step, 0.0, half))
    return shapely.union_all(parts).normalize()


# --------------------------------------------------------------------------- sweeps


@dataclass(frozen=True, slots=True, eq=False)
class Study:
    """A flat table of hinge variants: one entry per variant in every column.

    ``columns`` holds numpy arrays (lengths mm, angles deg, stiffness N mm/rad);
    ``layup`` and ``kind`` columns are indices into ``layups`` and :data:`KINDS`.
    ``strain:<layer>`` columns are NaN for layups without that layer;
    ``strain_limits`` are the layers' material limits, in ``layer_names`` order.
    """

    layups: tuple[str, ...]
    layer_names: tuple[str, ...]
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    skipped: int = 0
    strain_limits: tuple[float, ...] = ()

    def __len__(self) -> int:
        return int(self.columns["gap"].shape[0]) if self.columns else 0

    def record(self, i: int) -> dict[str, object]:
        """Variant ``i`` as a plain dict (the JSON record)."""
        out: dict[str, object] = {}
        for key, col in self.columns.items():
            v = col[i]
            if key == "layup":
                out[key] = self.layups[int(v)]
            elif key == "kind":
                out[key] = KINDS[int(v)]
            elif key == "limiting_layer":
                out[key] = self.layer_names[int(v)]
            elif col.dtype == bool:
                out[key] = bool(v)
            elif key.startswith("strain:"):
                if not math.isnan(v):
                    out.setdefault("layer_strain", {})[key[7:]] = float(v)  # type: ignore[index]
            else:
                out[key] = float(v)
        if "kind" in out:
            out["type"] = out["kind"]  # the name of the --type option and of a design's ``type``
        return out


def _values(name: str, values: ArrayLike) -> np.ndarray:
    a = np.atleast_1d(np.asarray(values, dtype=float)).ravel()
    if a.size == 0:
        raise DesignError(f"{name}: no values to sweep")
    bad = ~(np.isfinite(a) & (a > 0.0))
    if np.any(bad):
        raise DesignError(f"{name} {a[bad][0]:g} mm must be positive")
    return a


def sweep(layups: Sequence[Layup], gaps: ArrayLike, widths: ArrayLike, *,
          kinds: Sequence[str] = ("simple",), flex_thicknesses: ArrayLike | None = None,
          flex_lengths: ArrayLike | None = None, fold: float | None = None,
          target_range: float | None = None, max_strain: float | Literal["limit"] | None = None,
          bonded: bool = True) -> Study:
    """Every combination of the given values, as a :class:`Study`.

    Parameters
    ----------
    layups, kinds:
        Stacks and hinge types to combine.
    gaps, widths:
        Gap and hinge-line length values, mm.
    flex_thicknesses:
        Thicknesses of each layup's stiffest flexible layer, mm (default: its own).
    flex_lengths:
        Castellated flexure lengths, mm (default ``gap / 2``); combinations with a
        flexure longer than the gap are skipped (``Study.skipped`` counts them).
    fold:
        Fold (rad) for strain and drift; default the target range if given, else
        each variant's own range (never beyond it).
    target_range, max_strain:
        Targets (rad, strain): ``meets_target`` is true where the variant folds at
        least ``target_range`` both ways and its peak strain there is at most
        ``max_strain`` -- or, for ``"limit"``, every layer's strain is within its
        material's limit (each target only if given).

    Each figure is computed on the smallest grid it depends on (range does not
    depend on the width, for instance) and broadcast at the end, so a million
    variants take a fraction of a second.

    >>> from laminate.layup import preset
    >>> s = sweep([preset("paper")], gaps=[1.0, 2.0, 3.0], widths=[10.0, 20.0])
    >>> len(s), sorted(s.record(0))[:4]
    (6, ['axis_drift', 'axis_drift_max', 'bending_stiffness', 'flex_length'])
    """
    if not layups:
        raise DesignError("hinge study: no layup given")
    for k in kinds:
        if k not in KINDS:
            raise DesignError(f"unknown hinge type '{k}' (types: {', '.join(KINDS)})")
    if target_range is not None and not (0.0 < target_range <= math.pi):
        raise DesignError(f"target range {math.degrees(target_range):g} deg must be in (0, 180]")
    if max_strain is not None and max_strain != "limit" and not (max_strain > 0.0 and math.isfinite(max_strain)):
        raise DesignError(f"max strain {max_strain:g} must be positive (or 'limit')")
    g = _values("gap", gaps)
    w = _values("width", widths)
    fl = None if flex_lengths is None else _values("flex length", flex_lengths)
    from laminate.materials import require

    for lay in layups:
        require(lay, HINGE_MODEL_NEEDS, "laminate hinge-study", roles=("flexible",))
    layer_names: list[str] = []
    limits: list[float] = []
    for lay in layups:
        for layer in lay.layers:
            if layer.role == "flexible" and layer.name not in layer_names:
                layer_names.append(layer.name)
                limits.append(layer.material.strain_limit)
    blocks: list[dict[str, np.ndarray]] = []
    skipped = 0
    strain_fold = fold if fold is not None else target_range
    for li, lay in enumerate(layups):
        t = (np.array([lay.layers[varied_layer_index(lay)].thickness]) if flex_thicknesses is None
             else _values("flex thickness", flex_thicknesses))
        T = t.size
        for kind in kinds:
            # Axes: gap, width, flex thickness, flex length.
            G4 = g.reshape(-1, 1, 1, 1)
            W4 = w.reshape(1, -1, 1, 1)
            T4 = t.reshape(1, 1, -1, 1)
            if kind == "castellated" and fl is not None:
                L4 = fl.reshape(1, 1, 1, -1)
            else:
                L4 = G4 / 2.0 if kind == "castellated" else G4
            shape = (g.size, w.size, T, L4.shape[3])
            valid = np.broadcast_to(L4 <= G4 * (1 + 1e-12), shape) if kind == "castellated" else None
            # Flexures longer than their gap are evaluated clipped, then dropped below.
            Lsafe = np.minimum(L4, G4) if kind == "castellated" else L4
            f = evaluate(lay, G4, W4, kind=kind, flex_length=Lsafe if kind == "castellated" else None,
                         flex_thickness=T4, fold=strain_fold, bonded=bonded)
            rng = f.range_rad
            cols: dict[str, np.ndarray] = {
                "layup": np.full(1, li, dtype=np.int16),
                "kind": np.full(1, KINDS.index(kind), dtype=np.int8),
                "gap": G4,
                "width": W4,
                "flex_thickness": T4,
                "flex_length": np.asarray(Lsafe, dtype=float),
                "range_deg": np.degrees(rng),
                "range_below_deg": np.degrees(f.range_below),
                "range_above_deg": np.degrees(f.range_above),
                "bending_stiffness": f.bending_stiffness,
                "twist_stiffness": f.twist_stiffness,
                "twist_ratio": f.twist_stiffness / f.bending_stiffness,
                "strain_fold_deg": np.degrees(f.fold),
                "peak_strain": f.peak_strain,
                "strain_ratio": f.worst_strain_ratio,
                "limiting_layer": np.asarray(
                    [layer_names.index(n) for n in f.layer_names], dtype=np.int16
                )[np.argmax(f.strain_ratio, axis=0)],
                "axis_drift": f.axis_drift,
                "axis_drift_max": f.axis_drift_max,
            }
            # A variant whose figures are not numbers (a layup's constants out of range) meets nothing.
            meets = (np.isfinite(f.bending_stiffness) & np.isfinite(f.twist_stiffness)
                     & np.isfinite(f.peak_strain) & np.isfinite(f.worst_strain_ratio))
            if target_range is not None:
                meets = meets & (rng >= target_range * (1 - 1e-9))
            if max_strain == "limit":
                meets = meets & (f.worst_strain_ratio <= 1.0)
            elif max_strain is not None:
                meets = meets & (f.peak_strain <= max_strain)
            cols["meets_target"] = meets
            for name in layer_names:
                if name in f.layer_names:
                    cols[f"strain:{name}"] = f.layer_strain[f.layer_names.index(name)]
                else:
                    cols[f"strain:{name}"] = np.full(1, np.nan)
            flat = {k: np.broadcast_to(v, shape).reshape(-1) for k, v in cols.items()}
            if valid is not None and not valid.all():
                keep = valid.reshape(-1)
                skipped += int(keep.size - keep.sum())
                flat = {k: v[keep] for k, v in flat.items()}
            else:
                flat = {k: np.ascontiguousarray(v) for k, v in flat.items()}
            blocks.append(flat)
    columns = blocks[0] if len(blocks) == 1 else {k: np.concatenate([b[k] for b in blocks]) for k in blocks[0]}
    return Study(tuple(lay.name for lay in layups), tuple(layer_names), columns, skipped, tuple(limits))


__all__ = [
    "KINDS",
    "HingeFigures",
    "Section",
    "Study",
    "axis_drift",
    "bending_stiffness",
    "COUPON_MAX",
    "castellated_cutout",
    "coupon_mapping",
    "castellated_gap",
    "castellated_range",
    "evaluate",
    "fold_range",
    "layer_strains",
    "section",
    "sweep",
    "twist_stiffness",
    "varied_layer_index",
]


# --------------------------------------------------------------------------- coupon

#: Most hinges on one coupon strip.
COUPON_MAX = 30


def coupon_mapping(layup: Layup, variants: Sequence[dict[str, object]], *, name: str = "hinge-study-coupon",
                   tab_length: float = 20.0, spacing: float = 5.0, margin: float = 8.0) -> dict[str, object]:
    """A test-coupon design (the TOML-shaped mapping of :mod:`laminate.design.parse`).

    A spine with one tab per variant, alternately above and below it (half the
    strip's length), each hinged to the spine along its edge: the tab is the
    variant's ``width`` long and its hinge cut with the variant's ``gap``; each tab
    is engraved with its number and parameters (``notes.labels``: ``#n``, ``L`` gap,
    ``w`` width, ``c`` castellated flexure length, mm), at its far end.

    Parameters
    ----------
    layup:
        The coupon's stack (written out layer by layer, so modified thicknesses stay).
    variants:
        Study records (``gap``, ``width``, ``range_deg``, ``kind``, ``flex_length``).

    >>> from laminate.layup import preset
    >>> m = coupon_mapping(preset("paper"), [{"gap": 3.0, "width": 10.0, "range_deg": 176.2, "kind": "simple"}])
    >>> [b["name"] for b in m["bodies"]], m["hinges"][0]["gap_mm"]
    (['spine', 'tab-01'], 3.0)
    """
    if not variants:
        raise DesignError("coupon: no variants to put on it")
    if len(variants) > COUPON_MAX:
        raise DesignError(f"coupon: {len(variants)} variants, at most {COUPON_MAX} fit one strip")
    gaps = [float(v["gap"]) for v in variants]  # type: ignore[arg-type]
    spine_h = max(12.0, max(gaps) + 6.0)  # room for the gap strips of both sides
    bodies: list[dict[str, object]] = []
    hinges: list[dict[str, object]] = []
    labels: list[dict[str, object]] = []
    x = spacing
    for i, v in enumerate(variants, start=1):
        w = float(v["width"])  # type: ignore[arg-type]
        g = float(v["gap"])  # type: ignore[arg-type]
        up = i % 2 == 1
        if up:
            slot = max(w, float(variants[i]["width"]) if i < len(variants) else 0.0)  # type: ignore[arg-type]
            y0, y1 = spine_h, spine_h + tab_length
        else:
            y0, y1 = -tab_length, 0.0
        tab = f"tab-{i:02d}"
        bodies.append({"name": tab, "outline": [[x, y0], [x + w, y0], [x + w, y1], [x, y1]]})
        # Round the range down so the design's own check (gap >= range * h) holds.
        rng = math.floor(float(v["range_deg"]) * 1000.0) / 1000.0  # type: ignore[arg-type]
        hinge: dict[str, object] = {"bodies": ["spine", tab], "gap_mm": g, "range_deg": rng}
        lines = [f"#{i}", f"L{g:.4g}", f"w{w:.4g}"]
        if v.get("kind", "simple") == "castellated":
            hinge["type"] = "castellated"
            hinge["flex_length_mm"] = float(v["flex_length"])  # type: ignore[arg-type]
            lines.append(f"c{float(v['flex_length']):.3g}")  # type: ignore[arg-type]
        hinges.append(hinge)
        height = min(2.5, max(0.8, (w - 2.0) / (0.75 * max(len(t) for t in lines))))
        pitch = 1.6 * height
        # The block of lines sits at the tab's far end, away from the hinge cut.
        first = y1 - 1.5 - height if up else y0 + 1.5 + (len(lines) - 1) * pitch
        for k, text in enumerate(lines):
            labels.append({"text": text, "x": x + 1.0, "y": first - k * pitch, "height": height})
        if not up:
            x += slot + spacing
    if len(variants) % 2 == 1:
        x += slot + spacing
    bodies.insert(0, {"name": "spine", "outline": [[0.0, 0.0], [x, 0.0], [x, spine_h], [0.0, spine_h]]})
    return {
        "name": name,
        "layers": [{"name": lay.name, "material": lay.material.name, "role": lay.role, "thickness": lay.thickness}
                   for lay in layup.layers],
        "sheet": {"margin": margin},
        "bodies": bodies,
        "hinges": hinges,
        "notes": {"labels": labels},
    }
