"""Per-layer geometry in the build: cuts, bodies on some layers only, slits.

A layer's first pass removes, besides what every layer of its side removes (holes,
rivet and clearance holes, and in rigid and adhesive layers the hinge gaps), the cuts
of its bodies that name it and the outline of every body that is not on it.  Layers
that remove the same things share one pass, named by their side
(:func:`laminate.manufacture.first_pass.layer_sides`) alone when they remove nothing
more, as in a design without per-layer geometry, else ``"<side>/<first layer>"``.

Slits are open cuts: a first-pass slit is a path in its layers' cut files, and it may
not split its layer's sheet (:func:`check_pass_slits`); the release cuts every other
slit, which with the vertex reliefs may not cut a body apart
(:func:`check_release_slits`).

>>> side_of("below"), side_of("flexible/3")
('below', 'flexible')
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from laminate.design.features import SLIT_HALF_WIDTH, solid_of
from laminate.design.layers import body_layers, cut_layers, slit_layers
from laminate.design.values import Design
from laminate.errors import DesignError
from laminate.geometry import Polyline, polygons, round_hole
from laminate.manufacture.cuts import Feature
from laminate.manufacture.values import SlitCut
from laminate.tolerance import Tolerance


def side_of(key: str) -> str:
    """The side (``"below"``, ``"above"``, ``"flexible"``) of a pass named ``key``."""
    return key.split("/", 1)[0]


class Layered(NamedTuple):
    """Which pass each layer takes, what each pass removes beyond its side's features,
    and the slits: each pass's first-pass slits, the release's, and all as built."""

    keys: dict[int, str]
    extras: dict[str, list[Feature]]
    pass_slits: dict[str, list[SlitCut]]
    release_slits: tuple[Polyline, ...]
    slits: tuple[SlitCut, ...]


def layered_passes(design: Design, sides: Mapping[int, str], outlines: Mapping[str, Polygon],
                   tol: Tolerance) -> Layered:
    """The passes of ``design``'s layers (``sides``: each layer's side), their extra
    features (``outlines``: the noded ones, for the bodies a layer has not), and slits."""
    layup = design.layup
    n = len(layup.layers)
    removes: dict[int, list[int]] = {i: [] for i in range(n)}  # layer -> extra feature ids
    features: list[Feature] = []
    cuts_in: dict[int, list[int]] = {i: [] for i in range(n)}  # layer -> slit ids
    slits: list[SlitCut] = []
    for body in design.bodies:
        mine = set(body_layers(layup, body))
        if len(mine) < n:
            k = len(features)
            features.append(Feature(outlines[body.name], None, f"body '{body.name}' (not on this layer)"))
            for i in range(n):
                if i not in mine:
                    removes[i].append(k)
        for j, cut in enumerate(body.cuts):
            k = len(features)
            features.append(Feature(cut.outline, round_hole(cut.outline, tol), f"cut {j} of body '{body.name}'"))
            for i in cut_layers(layup, body, cut):
                removes[i].append(k)
        for j, slit in enumerate(body.slits):
            where = slit_layers(layup, slit)
            for i in where:
                cuts_in[i].append(len(slits))
            slits.append(SlitCut(body.name, j, Polyline(tuple((float(x), float(y)) for x, y in slit.points)), where))
    keys: dict[int, str] = {}
    named: dict[tuple[str, tuple[int, ...], tuple[int, ...]], str] = {}
    for i in range(n):
        sig = (sides[i], tuple(removes[i]), tuple(cuts_in[i]))
        if sig not in named:
            named[sig] = sides[i] if not sig[1] and not sig[2] else f"{sides[i]}/{i}"
        keys[i] = named[sig]
    extras = {key: [features[k] for k in sig[1]] for sig, key in named.items() if sig[1]}
    pass_slits = {key: [slits[k] for k in sig[2]] for sig, key in named.items() if sig[2]}
    release = tuple(s.path for s in slits if not s.layers)
    return Layered(keys, extras, pass_slits, release, tuple(slits))


def slit_strips(slits: Sequence[SlitCut]) -> BaseGeometry:
    """The slits as hairline strips (:data:`~laminate.design.features.SLIT_HALF_WIDTH`
    either side), for checking what they cut apart."""
    lines = [shapely.linestrings(s.path.points) for s in slits]
    return shapely.union_all([shapely.buffer(g, SLIT_HALF_WIDTH, cap_style="flat") for g in lines])


def check_pass_slits(design: Design, keys: Mapping[int, str], remaining: Mapping[str, BaseGeometry],
                     pass_slits: Mapping[str, Sequence[SlitCut]], tol: Tolerance) -> None:
    """A first-pass slit never splits its layer's sheet (``remaining``: each pass's
    sheet after the pass, one piece) before the release.

    Raises
    ------
    DesignError
        Naming the slit (the first that splits the sheet on its own, else all of the
        pass's) and the layer.
    """
    for key, group in pass_slits.items():
        sheet = remaining[key]
        pieces = [p for p in polygons(sheet.difference(slit_strips(group))) if p.area > tol.area]
        if len(pieces) <= 1:
            continue
        i = min(k for k, v in keys.items() if v == key)
        lay = design.layup.layers[i]
        alone = next((s for s in group
                      if len([p for p in polygons(sheet.difference(slit_strips([s]))) if p.area > tol.area]) > 1),
                     None)
        what = (f"slit {alone.index} of body '{alone.body}'" if alone is not None
                else "slits " + ", ".join(f"{s.index} of body '{s.body}'" for s in group))
        one = alone is not None or len(group) == 1
        raise DesignError(
            f"{what} {'splits' if one else 'split'} layer '{lay.name}' ({i:02d}) into {len(pieces)} pieces before "
            f"the release (with the layer's hinge gaps, cuts and holes {'it cuts' if one else 'they cut'} material "
            f"free of the sheet); end {'it' if one else 'them'} inside the body or cut "
            f"{'it' if one else 'them'} in the release (no layers)")


def check_release_slits(design: Design, slits: Sequence[SlitCut], relief_geoms: Sequence[Polygon],
                        tol: Tolerance) -> None:
    """The release's slits and the vertex reliefs leave every body one piece (each slit
    alone leaves it whole: :func:`laminate.design.features.check_slits`)."""
    if not relief_geoms:
        return
    reliefs = shapely.union_all(list(relief_geoms))
    by_body: dict[str, list[SlitCut]] = {}
    for s in slits:
        if not s.layers:
            by_body.setdefault(s.body, []).append(s)
    for name, group in by_body.items():
        solid = solid_of(design, name)
        if not solid.intersects(reliefs):
            continue
        base = solid.difference(reliefs)
        before = len([p for p in polygons(base) if p.area > tol.area])
        after = len([p for p in polygons(base.difference(slit_strips(group))) if p.area > tol.area])
        if after > before:
            raise DesignError(
                f"body '{name}': its slits ({', '.join(str(s.index) for s in group)}) and the vertex reliefs cut it "
                f"in {after} pieces at the release; keep its slits clear of the hinge ends")


__all__ = ["Layered", "check_pass_slits", "check_release_slits", "layered_passes", "side_of", "slit_strips"]
