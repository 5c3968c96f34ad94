"""What a build is: every layer's first pass, the sheet, the release and the hinges as built.

A :class:`Build` is computed from a design by :func:`laminate.manufacture.process.build`
without touching files; :mod:`laminate.io` turns it into cut files, pictures and meshes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

from shapely.geometry import LineString, Polygon
from shapely.geometry.base import BaseGeometry

from laminate.design.layers import uses_layers
from laminate.design.values import Design
from laminate.geometry import Circle, Point2, Polyline, Ring, drop_slivers, union
from laminate.layup import Layer
from laminate.manufacture.clearance import ClearanceHole
from laminate.tolerance import TOL, Tolerance

if TYPE_CHECKING:
    from laminate.manufacture.supports import Bridge, Relief

# Bridges with their reliefs (laminate.manufacture.supports) are imported where a design
# has them: most builds need neither, and making their dataclasses costs every start a
# few milliseconds.

Cut = Ring | Circle


@dataclass(frozen=True, slots=True)
class Label:
    """Text engraved on a layer: lower-left corner and cap height, mm."""

    text: str
    position: Point2
    height: float


@dataclass(frozen=True, slots=True)
class HingeReport:
    """A hinge as built: its line, the gap cut, and the gap its range needs (mm)."""

    bodies: tuple[str, str]
    line: LineString
    gap: float
    range_rad: float
    required_gap: float
    kind: str = "simple"
    name: str = ""  # the design hinge's name; empty: ``first-second``

    def __post_init__(self) -> None:
        if not self.name:
            object.__setattr__(self, "name", f"{self.bodies[0]}-{self.bodies[1]}")


@dataclass(frozen=True, slots=True)
class RivetHole:
    """A rivet of ``body``: a hole of ``diameter`` through every layer."""

    body: str
    center: Point2
    diameter: float


@dataclass(frozen=True, slots=True)
class SlitCut:
    """A slit as built: slit ``index`` of ``body``, cut along ``path`` in the first pass of
    ``layers`` (layer indices), or by the release when ``layers`` is empty."""

    body: str
    index: int
    path: Polyline
    layers: tuple[int, ...] = ()


@dataclass(frozen=True, slots=True)
class LayerBuild:
    """One material layer after its first pass.

    Attributes
    ----------
    device:
        What this layer keeps in the released device.
    removed:
        What the first pass removes (inside the footprint), at drawn size.
    remaining:
        The layer sheet after its first pass: one polygon, device still held by the web.
    cuts:
        The first pass's cut contours (kerf applied); the sheet edge and the
        alignment holes are in :class:`Build`.
    slits:
        The first pass's open cuts (slits in this layer only), along their lines.
    """

    index: int
    layer: Layer
    device: BaseGeometry
    removed: BaseGeometry
    remaining: Polygon
    cuts: tuple[Cut, ...]
    labels: tuple[Label, ...]
    slits: tuple[Polyline, ...] = ()

    @property
    def file_name(self) -> str:
        """``NN-<layer name>.dxf``."""
        return f"{self.index:02d}-{self.layer.name}.dxf"


@dataclass(frozen=True, slots=True)
class Build:
    """Everything the laser and the press need, computed without touching files."""

    design: Design
    kerf: float
    sheet: Polygon
    footprint: Polygon
    sheet_cut: Ring
    alignment_holes: tuple[Circle, ...]
    alignment_cuts: tuple[Circle, ...]
    layers: tuple[LayerBuild, ...]
    release_cuts: tuple[Cut, ...]
    release_labels: tuple[Label, ...]
    hinges: tuple[HingeReport, ...]
    rivets: tuple[RivetHole, ...]
    clearance_holes: tuple[ClearanceHole, ...]
    outlines: Mapping[str, Polygon]
    tol: Tolerance = TOL
    bridges: tuple[Bridge, ...] = ()
    reliefs: tuple[Relief, ...] = ()
    release_slits: tuple[Polyline, ...] = ()  # open cuts of the release, along the slits
    slits: tuple[SlitCut, ...] = ()  # every slit, in design order
    welds: tuple[tuple[str, str], ...] = ()  # bodies joined along an edge without a hinge (they move as one)

    def body_device(self, body: str, layer_index: int) -> BaseGeometry:
        """The share of layer ``layer_index``'s device material inside ``body``'s outline."""
        return self.layers[layer_index].device.intersection(self.outlines[body])

    @property
    def device(self) -> BaseGeometry:
        """The released device seen from above: the union of every layer's device material.

        Every layer loses the through-holes and reliefs and the rigid and adhesive
        layers lose the hinge gaps as well, so that union is a flexible layer's
        device (the flexible layers keep the most) unless the design has per-layer
        geometry (a window in a flexible layer, a body without one)."""
        flex = [lb.device for lb in self.layers if lb.layer.role == "flexible"]
        if flex and not uses_layers(self.design) and all(lb.device.area <= flex[0].area + self.tol.area for lb in self.layers):
            return drop_slivers(flex[0], self.tol)
        return drop_slivers(union(layer.device for layer in self.layers), self.tol)


__all__ = ["Build", "Cut", "HingeReport", "Label", "LayerBuild", "RivetHole", "SlitCut"]
