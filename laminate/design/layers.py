"""Which layers a body, a cut and a slit are in: names and roles resolved against the layup.

A body names its layers (``layers``) or their roles (``roles``), or neither (every
layer); a cut names the layers it removes material from, or their roles (every layer
of the body with one of them); a slit cut in the first pass names its layers, and one
cut by the release has none.  The checks (:func:`check_layer_names`) run in the bounds
stage of :func:`laminate.design.validation.validate`, so the build only resolves.

>>> from shapely.geometry import box
>>> from laminate.design.values import Body, LayerCut
>>> from laminate.layup import preset
>>> paper = preset("paper")
>>> tab = Body("tab", box(0, 0, 10, 10), roles=("flexible",), cuts=(LayerCut(box(2, 2, 4, 4), ("polyester",)),))
>>> body_layers(paper, tab), cut_layers(paper, tab, tab.cuts[0])
((2, 3, 4), (3,))
"""

from __future__ import annotations

from collections.abc import Sequence

from laminate.design.values import Body, Design, LayerCut, Slit
from laminate.errors import DesignError
from laminate.layup import ROLES, Layup
from laminate.limits import LIMITS, check_count


def _named(layup: Layup, names: Sequence[str], roles: Sequence[str]) -> tuple[int, ...]:
    """Indices (bottom first) of the layers called ``names`` or having one of ``roles``."""
    want, kinds = set(names), set(roles)
    return tuple(i for i, lay in enumerate(layup.layers) if lay.name in want or lay.role in kinds)


def body_layers(layup: Layup, body: Body) -> tuple[int, ...]:
    """The layers ``body`` has material in (every layer unless it names some)."""
    if not body.partial:
        return tuple(range(len(layup.layers)))
    return _named(layup, body.layers, body.roles)


def cut_layers(layup: Layup, body: Body, cut: LayerCut) -> tuple[int, ...]:
    """The layers ``cut`` removes material from: those it names, or the body's layers of its roles."""
    if cut.layers:
        return _named(layup, cut.layers, ())
    mine = set(body_layers(layup, body))
    return tuple(i for i in _named(layup, (), cut.roles) if i in mine)


def slit_layers(layup: Layup, slit: Slit) -> tuple[int, ...]:
    """The layers a first-pass slit is cut in; ``()`` for a slit the release cuts."""
    return _named(layup, slit.layers, ()) if slit.layers else ()


def uses_layers(design: Design) -> bool:
    """Whether any body of ``design`` is partial, has cuts or slits (per-layer geometry)."""
    return any(b.partial or b.cuts or b.slits for b in design.bodies)


def _strings(where: str, value: object, what: str) -> tuple[str, ...]:
    if isinstance(value, str) or not isinstance(value, (tuple, list)) or not all(isinstance(v, str) for v in value):
        raise DesignError(f"{where}: {what} must be a list of names, got {value!r}")
    return tuple(value)


def _check_known(where: str, layup: Layup, names: Sequence[str], roles: Sequence[str]) -> None:
    known = [lay.name for lay in layup.layers]
    for n in names:
        if n not in known:
            raise DesignError(f"{where}: unknown layer '{n}' (layers of '{layup.name}': {', '.join(known)})")
    present = [r for r in ROLES if any(lay.role == r for lay in layup.layers)]
    for r in roles:
        if r not in ROLES:
            raise DesignError(f"{where}: unknown role '{r}' (roles: {', '.join(ROLES)})")
        if r not in present:
            raise DesignError(f"{where}: layup '{layup.name}' has no {r} layer (roles in it: {', '.join(present)})")


def check_layer_names(design: Design) -> None:
    """Every body's, cut's and slit's layers and roles are of the layup, a cut's and a
    slit's among its body's, and no body, cut or slit is left without a layer."""
    layup = design.layup
    for body in design.bodies:
        where = f"body '{body.name}'"
        names = _strings(where, body.layers, "layers")
        roles = _strings(where, body.roles, "roles")
        if names and roles:
            raise DesignError(f"{where}: give layers or roles, not both")
        _check_known(where, layup, names, roles)
        check_count(f"{where} cuts", len(body.cuts), LIMITS.cuts, "cuts per body")
        check_count(f"{where} slits", len(body.slits), LIMITS.slits, "slits per body")
        mine = body_layers(layup, body)
        shown = ", ".join(layup.layers[i].name for i in mine)
        for j, cut in enumerate(body.cuts):
            cw = f"{where} cut {j}"
            if not isinstance(cut, LayerCut):
                raise DesignError(f"{cw} must be a laminate.LayerCut, got {type(cut).__name__}")
            cn = _strings(cw, cut.layers, "layers")
            cr = _strings(cw, cut.roles, "roles")
            if bool(cn) == bool(cr):
                raise DesignError(f"{cw}: give the layers it cuts (layers = [...]) or their roles (roles = [...]), "
                                  f"one of the two")
            _check_known(cw, layup, cn, cr)
            for n in cn:
                if _named(layup, (n,), ())[0] not in mine:
                    raise DesignError(f"{cw}: layer '{n}' is not one of the body's layers ({shown})")
            if not cut_layers(layup, body, cut):
                raise DesignError(f"{cw}: the body has no layer of role {', '.join(cr)} (its layers: {shown})")
        for j, slit in enumerate(body.slits):
            sw = f"{where} slit {j}"
            if not isinstance(slit, Slit):
                raise DesignError(f"{sw} must be a laminate.Slit, got {type(slit).__name__}")
            sn = _strings(sw, slit.layers, "layers")
            _check_known(sw, layup, sn, ())
            for n in sn:
                if _named(layup, (n,), ())[0] not in mine:
                    raise DesignError(f"{sw}: layer '{n}' is not one of the body's layers ({shown})")


__all__ = ["body_layers", "check_layer_names", "cut_layers", "slit_layers", "uses_layers"]
