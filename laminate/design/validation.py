"""Validating a design: one pass, in one place, the bounds first and then the geometry.

Every design goes through :func:`validate`, whatever made it: a design file is parsed
and typed by :func:`laminate.design.parse.design_from_mapping` (which calls it), a Python
design or a drawing builds :class:`~laminate.design.values.Design` values directly.  The
steps run in this order, each a function named for what it checks, and the first rule
broken is the one reported:

1. bounds (:mod:`laminate.design.bounds`, no geometry): types, names, counts and
   magnitudes; parts (:mod:`laminate.design.parts`: their layups and names); the
   sheet's and the rivets' sizes; unique names; the layers of bodies, cuts and slits
   (:mod:`laminate.design.layers`); what each hinge joins, its settings, its gap and
   its bodies' flexible layers;
2. geometry (:mod:`laminate.design.geometry`): the bodies' shapes; overlaps and
   contacts (unhinged ones only where a body on some layers only meets another); the
   hinge lines; castellations and rivets along them; cuts and slits
   (:mod:`laminate.design.features`); mounts; one connected device.

What needs manufacturing geometry (islands, kerf, reliefs) :func:`laminate.build` checks.

>>> from laminate.design.values import Body, Design
>>> from laminate.layup import preset
>>> from shapely.geometry import box
>>> validate(Design("two", preset("paper"), (Body("a", box(0, 0, 10, 10)), Body("b", box(20, 0, 30, 10)))))
Traceback (most recent call last):
...
laminate.errors.DesignError: the released device would fall apart: bodies 'b' are not joined by hinges to 'a'
"""

from __future__ import annotations

from laminate.design.bounds import (
    check_bounds, check_hinge_layers, check_hinges, check_rivet_sizes, check_sheet, check_unique_names,
)
from laminate.design.features import check_cuts, check_slits, welds_of
from laminate.design.geometry import (
    check_body_shapes, check_castellations, check_connected, check_contacts, check_hinge_lines, check_mounts,
    check_rivets_clear_of_hinges,
)
from laminate.design.layers import check_layer_names
from laminate.design.parts import check_parts
from laminate.design.values import Design
from laminate.limits import LIMITS
from laminate.tolerance import TOL, Tolerance


def validate(design: Design, tol: Tolerance = TOL) -> None:
    """Check every rule that needs no manufacturing geometry (see the module's steps).

    A design that passed with ``tol`` is not checked again.

    Raises
    ------
    DesignError
        The first rule broken, as one line naming the offending body, hinge or layer.
    """
    if design._valid_for == tol:
        return
    # 1. Bounds: what the design may ask for, and the rules on its values.
    check_bounds(design, LIMITS)
    check_parts(design)
    check_sheet(design.sheet)
    check_rivet_sizes(design.rivets)
    for body in design.bodies:
        if body.rivet_spec is not None:
            check_rivet_sizes(body.rivet_spec, f"body '{body.name}' rivets")
    check_unique_names(design)
    check_layer_names(design)
    needs = check_hinges(design, tol)
    check_hinge_layers(design)
    # 2. Geometry.
    check_body_shapes(design, tol)
    edges = check_contacts(design, tol)
    lines = check_hinge_lines(design, tol, edges)
    check_castellations(design, lines)
    check_rivets_clear_of_hinges(design, lines, needs, tol)
    check_cuts(design, tol)
    check_slits(design, lines, needs, tol)
    check_mounts(design, tol)
    check_connected(design, welds_of(design, tol, edges))
    object.__setattr__(design, "_valid_for", tol)


__all__ = ["validate"]
