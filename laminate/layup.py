"""Materials, layers and layups (stacks of layers, bottom first), with presets.

A layup is the laminate's cross-section: rigid layers make links, flexible layers
make flexure hinges, adhesive layers bond the two.  Lengths are mm, moduli are
N/mm^2 (MPa), so stiffnesses computed from them come out in N mm.

>>> paper = preset("paper")
>>> [layer.role for layer in paper.layers]
['rigid', 'adhesive', 'flexible', 'flexible', 'flexible', 'adhesive', 'rigid']
>>> round(paper.thickness, 3)
1.951
>>> round(hinge_lever_arm(paper), 4)
0.9755
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Literal

from laminate.errors import DesignError

Role = Literal["rigid", "adhesive", "flexible"]
ROLES: tuple[str, ...] = ("rigid", "adhesive", "flexible")


#: Colour of a material that gives none (pictures and previews only).
DEFAULT_COLOR = "#bdbdbd"
_COLOR = re.compile(r"#[0-9a-fA-F]{6}")  # in full: "#ffffff\n" is no colour

#: Material properties by the key a ``[materials.NAME]`` table gives them under, with
#: their unit in that table and the factor to the unit held here (N/mm^2, g/cm^3).
PROPERTIES: dict[str, tuple[str, str, float]] = {
    "density": ("density", "kg/m^3", 1e-3),
    "modulus": ("youngs_modulus", "GPa", 1e3),
    "shear_modulus": ("shear_modulus", "GPa", 1e3),
    "strain_limit": ("strain_limit", "", 1.0),
}
#: The largest figure of each property a material may give, in the units of
#: :data:`PROPERTIES` (a design file's): beyond them no sheet exists (osmium is 22 590
#: kg/m^3, diamond's modulus 1 220 GPa), and the hinge model's products overflow to NaN.
PROPERTY_LIMITS: dict[str, float] = {"density": 100_000.0, "modulus": 10_000.0, "shear_modulus": 10_000.0,
                                     "strain_limit": 10.0}


@dataclass(frozen=True, slots=True)
class Material:
    """A sheet material and the constants the hinge model, previews and masses use.

    Only ``name`` is required: a material needs a property only where something
    uses it (:func:`laminate.materials.require` says which command needs what).

    Parameters
    ----------
    name:
        Short name, e.g. ``"polyester"``.
    youngs_modulus:
        Young's modulus for bending, N/mm^2 (= MPa; design files give GPa).
    shear_modulus:
        In-plane shear modulus, N/mm^2 (twist stiffness of a flexure).
    strain_limit:
        Largest bending strain the material survives for many cycles (dimensionless).
    density:
        g/cm^3, for mass estimates (design files give kg/m^3).
    color:
        ``#rrggbb`` used by pictures and previews.
    source:
        Where the constants come from, and which are assumed.
    origins:
        ``(property, where it comes from)`` for figures that do not come from
        ``source`` (a design's ``[materials]`` table overriding a built-in).
    """

    name: str
    youngs_modulus: float | None = None
    shear_modulus: float | None = None
    strain_limit: float | None = None
    density: float | None = None
    color: str = DEFAULT_COLOR
    source: str = ""
    origins: tuple[tuple[str, str], ...] = field(default=(), compare=False)

    def __post_init__(self) -> None:
        # A Python design builds its materials directly: the same bounds as a [materials] table.
        for key, (attr, unit, factor) in PROPERTIES.items():
            v = getattr(self, attr)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise DesignError(f"material '{self.name}': {key} must be a positive number, got {v!r}")
            if v > PROPERTY_LIMITS[key] * factor:
                raise DesignError(f"material '{self.name}': {key} {v / factor:g} {unit} is more than the limit of "
                                  f"{PROPERTY_LIMITS[key]:g} {unit}".replace("  ", " "))
        if not (isinstance(self.color, str) and _COLOR.fullmatch(self.color)):
            raise DesignError(f"material '{self.name}': color must be '#rrggbb', got {self.color!r:.40}")

    def origin(self, prop: str) -> str:
        """Where the figure ``prop`` (an attribute name) comes from."""
        return dict(self.origins).get(prop, self.source)


#: Materials with their constants.  Values marked "assumed" are typical figures,
#: not measurements of the paper's stock.
MATERIALS: dict[str, Material] = {
    m.name: m
    for m in (
        Material(
            "fiberglass", 18_600.0, 7_000.0, 0.015, 1.85, "#b8c77a",
            "FR-4/G-10 glass-epoxy sheet: flexural modulus ~18.6 GPa, shear ~7 GPa "
            "(typical datasheet values, e.g. ASTM D709 grade FR-4); paper: 0.03 in sheet",
        ),
        Material(
            "polyester", 4_900.0, 1_780.0, 0.03, 1.39, "#9ecae1",
            "biaxially oriented PET film (Mylar A): tensile modulus 490 kg/mm^2 = 4.9 GPa (710 kpsi, MD) "
            "and Poisson 0.38 before yield (DuPont Teijin Films bulletin H-37232-3), so G = E/2(1+nu) "
            "~1.78 GPa; limit 3% is near yield (F-5 stress / E ~2% is the cautious many-cycle figure); "
            "paper: 0.005 in sheet",
        ),
        Material(
            "fabric", 60.0, 5.0, 0.15, 0.6, "#f4a582",
            "woven ripstop nylon: effective bending modulus ~60 MPa and in-plane shear ~5 MPa "
            "(yarns slide, so both are far below the fibre's), elongation to failure ~20-30%, "
            "limit taken 15%; all assumed",
        ),
        Material(
            "acrylic-adhesive", 1.0, 0.35, 1.0, 1.1, "#fee391",
            "heat-activated acrylic film (Drytac MHA, as in the paper); soft, removed in hinge "
            "gaps; constants assumed",
        ),
        Material(
            "cardstock", 3_000.0, 1_000.0, 0.01, 0.8, "#d9c49a",
            "320 g/m^2 cardstock (popupCAD's classic rigid layer); constants assumed",
        ),
        Material(
            "kapton", 2_500.0, 930.0, 0.025, 1.42, "#d98c1f",
            "polyimide film (DuPont Kapton HN): tensile modulus 2.5 GPa and density 1.42 g/cm^3 at "
            "23 C (DuPont Kapton HN datasheet), Poisson 0.34 so G = E/2(1+nu) ~0.93 GPa; the datasheet's "
            "stress at 3% elongation (69 MPa) is near yield, limit taken 2.5% (assumed)",
        ),
        Material(
            "carbon-fiber", 55_000.0, 5_000.0, 0.008, 1.55, "#3a3a3a",
            "woven 0/90 carbon-fibre/epoxy plate: flexural modulus ~55 GPa, in-plane shear ~5 GPa, "
            "density ~1.55 g/cm^3, failure strain ~1.2% (typical prepreg plate datasheets); "
            "limit 0.8% assumed",
        ),
    )
}

#: Other names users give these materials, with what each stands for.
ALIASES: dict[str, tuple[str, str]] = {
    "pet": ("polyester", "PET is polyester film"),
    "mylar": ("polyester", "Mylar is DuPont Teijin's PET film"),
    "fr4": ("fiberglass", "FR-4 is glass-epoxy: the built-in fiberglass figures"),
    "fr-4": ("fiberglass", "FR-4 is glass-epoxy: the built-in fiberglass figures"),
    "g10": ("fiberglass", "G-10 is glass-epoxy: the built-in fiberglass figures"),
    "glass-epoxy": ("fiberglass", "the built-in fiberglass figures"),
    "polyimide": ("kapton", "Kapton is DuPont's polyimide film"),
    "carbon-fibre": ("carbon-fiber", "British spelling"),
    "cfrp": ("carbon-fiber", "carbon-fibre-reinforced polymer"),
}


@dataclass(frozen=True, slots=True)
class Layer:
    """One material layer of a layup."""

    name: str
    material: Material
    role: Role
    thickness: float

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise DesignError(
                f"layer '{self.name}': unknown role '{self.role}' (use one of {', '.join(ROLES)})"
            )
        if not (self.thickness > 0.0 and math.isfinite(self.thickness)):
            raise DesignError(
                f"layer '{self.name}': thickness {self.thickness:g} mm must be positive"
            )


@dataclass(frozen=True, slots=True)
class Layup:
    """A stack of layers, bottom first.

    A layup needs at least one rigid and one flexible layer; layer names are unique.
    """

    name: str
    layers: tuple[Layer, ...]
    description: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if not self.layers:
            raise DesignError(f"layup '{self.name}': has no layers")
        roles = {layer.role for layer in self.layers}
        for needed in ("rigid", "flexible"):
            if needed not in roles:
                raise DesignError(
                    f"layup '{self.name}': has no {needed} layer "
                    f"(layers: {', '.join(layer.name for layer in self.layers)})"
                )
        seen: set[str] = set()
        for layer in self.layers:
            if layer.name in seen:
                raise DesignError(f"layup '{self.name}': layer name '{layer.name}' is used twice")
            seen.add(layer.name)

    @property
    def thickness(self) -> float:
        """Total thickness, mm."""
        return sum(layer.thickness for layer in self.layers)

    def z_bounds(self) -> list[tuple[float, float]]:
        """Bottom and top face height of every layer, mm, with z = 0 at the bottom face."""
        out, z = [], 0.0
        for layer in self.layers:
            out.append((z, z + layer.thickness))
            z += layer.thickness
        return out


def flexible_mid_plane(layup: Layup) -> float:
    """Height of the flexible layers' mid-plane above the bottom face, mm.

    With several flexible layers it is the middle of the span they occupy.
    """
    bounds = [b for b, layer in zip(layup.z_bounds(), layup.layers) if layer.role == "flexible"]
    return 0.5 * (min(b[0] for b in bounds) + max(b[1] for b in bounds))


def lever_arms(layup: Layup) -> tuple[float, float]:
    """Fold lever arms ``(h_below, h_above)``, mm.

    ``h`` is the distance from the flexible layers' mid-plane to the far face of
    the outermost rigid layer on the inside of the fold: ``h_below`` for a fold
    that closes the bottom faces together, ``h_above`` for the top faces.  A side
    without a rigid layer has ``h = 0`` (nothing collides on that side).
    """
    mid = flexible_mid_plane(layup)
    below = above = 0.0
    for (z0, z1), layer in zip(layup.z_bounds(), layup.layers):
        if layer.role != "rigid":
            continue
        if z1 <= mid:
            below = max(below, mid - z0)
        elif z0 >= mid:
            above = max(above, z1 - mid)
    return below, above


def hinge_lever_arm(layup: Layup) -> float:
    """The ``h`` that sizes a hinge gap folding both ways: the larger of the two sides."""
    return max(lever_arms(layup))


def hinge_gap(layup: Layup, range_rad: float) -> float:
    """Shortest gap (mm) that lets the rigid layers clear a fold of ``+-range_rad``.

    The bent flexure is an arc of radius ``r = gap / phi``; the inner rigid corners
    meet when ``r`` shrinks to ``h``, so a fold of ``phi`` needs ``gap >= phi * h``.

    >>> round(hinge_gap(preset("paper"), math.pi), 4)
    3.0646
    """
    return range_rad * hinge_lever_arm(layup)


def _layer(name: str, material: str, role: Role, thickness: float) -> Layer:
    return Layer(name, MATERIALS[material], role, thickness)


def _presets() -> dict[str, Layup]:
    fg, pet, fab, adh = 0.762, 0.127, 0.10, 0.05
    return {
        "paper": Layup(
            "paper",
            (
                _layer("rigid-bottom", "fiberglass", "rigid", fg),
                _layer("adhesive-bottom", "acrylic-adhesive", "adhesive", adh),
                _layer("fabric-bottom", "fabric", "flexible", fab),
                _layer("polyester", "polyester", "flexible", pet),
                _layer("fabric-top", "fabric", "flexible", fab),
                _layer("adhesive-top", "acrylic-adhesive", "adhesive", adh),
                _layer("rigid-top", "fiberglass", "rigid", fg),
            ),
            "the paper's layup: 0.762 mm (0.03 in) fiberglass and 0.127 mm (0.005 in) polyester "
            "are the paper's; the fabric (0.10 mm) and the heat-activated acrylic adhesive "
            "(0.05 mm) thicknesses are assumed",
        ),
        "five-layer": Layup(
            "five-layer",
            (
                _layer("rigid-bottom", "fiberglass", "rigid", fg),
                _layer("adhesive-bottom", "acrylic-adhesive", "adhesive", adh),
                _layer("polyester", "polyester", "flexible", pet),
                _layer("adhesive-top", "acrylic-adhesive", "adhesive", adh),
                _layer("rigid-top", "fiberglass", "rigid", fg),
            ),
            "rigid / adhesive / flexible / adhesive / rigid with the paper's fiberglass and "
            "polyester, no fabric; adhesive thickness assumed",
        ),
        "cardboard": Layup(
            "cardboard",
            (
                _layer("rigid-bottom", "cardstock", "rigid", 0.46),
                _layer("adhesive-bottom", "acrylic-adhesive", "adhesive", adh),
                _layer("polyester", "polyester", "flexible", 0.05),
                _layer("adhesive-top", "acrylic-adhesive", "adhesive", adh),
                _layer("rigid-top", "cardstock", "rigid", 0.46),
            ),
            "quick prototypes: 0.46 mm cardstock around 0.05 mm polyester; all thicknesses assumed",
        ),
        "one-sided": Layup(
            "one-sided",
            (
                _layer("rigid", "fiberglass", "rigid", fg),
                _layer("adhesive", "acrylic-adhesive", "adhesive", adh),
                _layer("polyester", "polyester", "flexible", pet),
            ),
            "an unsymmetric stack (rigid on the bottom only): folds further one way than the "
            "other; thicknesses as in 'paper'",
        ),
    }


#: Preset layups by name; `laminate layups` lists them.
PRESETS: dict[str, Layup] = _presets()


def preset(name: str) -> Layup:
    """The preset layup called ``name``.

    Raises
    ------
    DesignError
        For an unknown name, listing the known ones.
    """
    try:
        return PRESETS[name]
    except KeyError:
        raise DesignError(
            f"unknown layup preset '{name}' (presets: {', '.join(sorted(PRESETS))})"
        ) from None
