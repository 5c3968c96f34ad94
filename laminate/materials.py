"""Materials and layups of the user's own: ``[materials.NAME]`` tables, aliases, layup tables.

Any material name builds: a layer needs only its role and thickness to be cut.  A
material carries the properties something uses (the hinge model, previews, mass);
a ``[materials.NAME]`` table gives them, in the units a designer reads off a
datasheet (``density`` kg/m^3, ``modulus`` and ``shear_modulus`` GPa), and built-in
materials keep theirs unless a table overrides them.  Where a command needs a
property a material lacks, :func:`require` stops it with one line.

>>> lay = layup_of("<d>", {"layers": [
...     {"name": "r", "material": "fr4", "role": "rigid", "thickness": 0.5},
...     {"name": "f", "material": "my-film", "role": "flexible", "thickness": 0.1}],
...     "materials": {"my-film": {"modulus": 3.0, "density": 1300}}}, 1.0)
>>> [(layer.material.name, layer.material.youngs_modulus) for layer in lay.layers]
[('fiberglass', 18600.0), ('my-film', 3000.0)]
>>> require(lay, ("strain_limit",), "laminate hinge-study", roles=("flexible",))
Traceback (most recent call last):
...
laminate.errors.DesignError: material 'my-film' (layer 'f') has no strain_limit, which laminate hinge-study needs; add strain_limit = ... to [materials.my-film]
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

from laminate.errors import DesignError
from laminate.limits import check_name
from laminate.layup import ALIASES, DEFAULT_COLOR, MATERIALS, PROPERTIES, PROPERTY_LIMITS, Layer, Layup, Material, preset

#: Keys of a ``[materials.NAME]`` table.
MATERIAL_KEYS = ("density", "modulus", "shear_modulus", "poisson", "strain_limit", "color", "description")
#: Keys of a layup table (a layup file, or ``[layup]`` inline in a design).
LAYUP_KEYS = ("name", "description", "units", "materials", "layers", "source")
_COLOR_RE = re.compile(r"#[0-9a-fA-F]{6}")  # matched in full: "#ffffff\n" is no colour
#: Table key of each Material attribute, for messages.
_KEY_OF = {attr: key for key, (attr, _, _) in PROPERTIES.items()}


def short(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters, so a message stays one short line."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _number(source: str, where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise DesignError(f"{source}: {where} must be a number, got {short(value)}")
    return float(value)


def builtin(name: str) -> Material | None:
    """The built-in material called ``name`` (or by an alias of it), else ``None``."""
    if name in MATERIALS:
        return MATERIALS[name]
    if name in ALIASES:
        return MATERIALS[ALIASES[name][0]]
    return None


def material_from_table(source: str, name: str, table: Any) -> Material:
    """A :class:`Material` from a ``[materials.NAME]`` table, over the built-in of that name.

    ``shear_modulus`` defaults to ``modulus / 2(1 + poisson)`` when ``poisson`` is given.
    """
    where = f"[materials.{name}]"
    if not isinstance(table, Mapping):
        raise DesignError(f"{source}: {where} must be a table, got {short(table)}")
    for key in table:
        if key not in MATERIAL_KEYS:
            raise DesignError(f"{source}: unknown key '{key}' in {where} (allowed: {', '.join(MATERIAL_KEYS)})")
    base = builtin(name)
    values: dict[str, Any] = {}
    origins = dict(base.origins) if base else {}
    for key, (attr, unit, factor) in PROPERTIES.items():
        if key in table:
            v = _number(source, f"{where} {key}", table[key])
            if not v > 0:
                raise DesignError(f"{source}: {where} {key} {v:g} {unit} must be positive".replace("  ", " "))
            if v > PROPERTY_LIMITS[key]:
                raise DesignError(f"{source}: {where} {key} {v:g} {unit} is more than the limit of "
                                  f"{PROPERTY_LIMITS[key]:g} {unit} (no sheet material comes near it)".replace("  ", " "))
            values[attr] = v * factor
            origins[attr] = f"{source} [materials.{name}]"
    if "poisson" in table:
        nu = _number(source, f"{where} poisson", table["poisson"])
        if not -1.0 < nu < 0.5:
            raise DesignError(f"{source}: {where} poisson {nu:g} must be in (-1, 0.5)")
        if "shear_modulus" not in table:
            e = values.get("youngs_modulus", base.youngs_modulus if base else None)
            if e is None:
                raise DesignError(f"{source}: {where} gives poisson but no modulus to derive the shear modulus from")
            values["shear_modulus"] = e / (2.0 * (1.0 + nu))
            origins["shear_modulus"] = f"{source} [materials.{name}]: modulus / 2(1 + poisson {nu:g})"
    if "color" in table:
        color = table["color"]
        if not isinstance(color, str) or not _COLOR_RE.fullmatch(color):
            raise DesignError(f"{source}: {where} color must be '#rrggbb', got {short(color)}")
        values["color"] = color.lower()
        origins["color"] = f"{source} [materials.{name}]"
    description = table.get("description")
    if description is not None and not isinstance(description, str):
        raise DesignError(f"{source}: {where} description must be a string, got {short(description)}")
    if base is None:
        text = description or f"defined in {source}"
        return Material(name, source=text, origins=tuple(sorted(origins.items())), **values)
    text = base.source if description is None else f"{description} (over built-in '{base.name}': {base.source})"
    return replace(base, name=name, source=text, origins=tuple(sorted(origins.items())), **values)


def materials_from_mapping(source: str, tables: Any) -> dict[str, Material]:
    """Every material of a ``[materials]`` table, by name."""
    if tables is None:
        return {}
    if not isinstance(tables, Mapping):
        raise DesignError(f"{source}: [materials] must be a table of [materials.NAME] tables, got {short(tables)}")
    out: dict[str, Material] = {}
    for name, table in tables.items():
        if isinstance(table, Material):
            out[name] = table
        else:
            out[name] = material_from_table(source, str(name), table)
    return out


def resolve(name: str, custom: Mapping[str, Material]) -> Material:
    """The material a layer's ``material = "name"`` means: the design's own, a built-in
    (or an alias of one), or else a material with that name and no properties."""
    if name in custom:
        return custom[name]
    found = builtin(name)
    if found is not None:
        return found
    return Material(name, source="no properties given (add a [materials] table to give some)")


def with_materials(layup: Layup, custom: Mapping[str, Material]) -> Layup:
    """``layup`` with every layer whose material ``custom`` redefines using the new one."""
    if not custom:
        return layup
    layers = tuple(replace(layer, material=custom[layer.material.name]) if layer.material.name in custom else layer
                   for layer in layup.layers)
    return replace(layup, layers=layers) if layers != layup.layers else layup


def _layer(source: str, i: int, table: Any, custom: Mapping[str, Material], scale: float) -> Layer:
    if isinstance(table, Layer):
        return table
    where = f"layer {i}"
    if not isinstance(table, Mapping):
        raise DesignError(f"{source}: {where} must be a table, got {short(table)}")
    for key in table:
        if key not in ("name", "material", "role", "thickness"):
            raise DesignError(f"{source}: unknown key '{key}' in {where} (allowed: name, material, role, thickness)")
    for key in ("name", "material", "role", "thickness"):
        if key not in table:
            raise DesignError(f"{source}: {where} has no '{key}'")
    try:
        name = check_name(where, table["name"])  # layer names become file names
    except DesignError as exc:
        raise DesignError(f"{source}: {exc}") from None
    mat = table["material"]
    if isinstance(mat, Material):
        material = mat
    elif isinstance(mat, str) and mat:
        material = resolve(mat, custom)
    else:
        raise DesignError(f"{source}: layer '{name}': material must be a name or a Material, got {short(mat)}")
    thickness = _number(source, f"layer '{name}' thickness", table["thickness"]) * scale
    try:
        return Layer(name, material, table["role"], thickness)
    except DesignError as exc:
        raise DesignError(f"{source}: {exc}") from None


def _layers(source: str, value: Any, custom: Mapping[str, Material], scale: float) -> tuple[Layer, ...]:
    if not isinstance(value, (list, tuple)):
        raise DesignError(f"{source}: [[layers]] must be a list of layer tables, got {short(value)}")
    if len(value) > 1000:
        raise DesignError(f"{source}: [[layers]]: {len(value)} layers, more than the limit of 1000 (layers per layup)")
    return tuple(_layer(source, i, t, custom, scale) for i, t in enumerate(value))


def layup_table(source: str, table: Mapping[str, Any], custom: Mapping[str, Material], scale: float) -> Layup:
    """A layup from a layup table: ``name``, ``description``, ``[materials]``, ``[[layers]]``
    (a layup file as read, or ``[layup]`` inline).  ``custom`` (the design's materials)
    override the table's own."""
    src = str(table.get("source", source))
    for key in table:
        if key not in LAYUP_KEYS:
            raise DesignError(f"{src}: unknown key '{key}' in the layup (allowed: {', '.join(LAYUP_KEYS)})")
    units = table.get("units")
    if units is not None:
        from laminate.units import UNITS

        if not isinstance(units, str) or units not in UNITS:
            raise DesignError(f"{src}: units {short(units)} unknown (use one of {', '.join(UNITS)})")
        scale = UNITS[units]
    mats = {**materials_from_mapping(src, table.get("materials")), **custom}
    if "layers" not in table:
        raise DesignError(f"{src}: the layup has no [[layers]]")
    name = table.get("name", "custom")
    if not isinstance(name, str) or not name:
        raise DesignError(f"{src}: layup name must be a non-empty string, got {short(name)}")
    try:
        return Layup(name, _layers(src, table["layers"], mats, scale), str(table.get("description", f"from {src}")))
    except DesignError as exc:
        raise DesignError(f"{src}: {exc}") from None


def layup_of(source: str, data: Mapping[str, Any], scale: float) -> Layup:
    """The layup a design mapping gives: ``layup`` (a preset name, a :class:`Layup`, or a
    layup table) or ``[[layers]]``, with its ``[materials]`` applied."""
    custom = materials_from_mapping(source, data.get("materials"))
    has_preset, has_layers = "layup" in data, "layers" in data
    if has_preset and has_layers:
        raise DesignError(f"{source}: give either 'layup' (a preset name) or [[layers]], not both")
    if has_preset:
        value = data["layup"]
        if isinstance(value, Layup):
            return with_materials(value, custom)
        if isinstance(value, Mapping):
            return layup_table(source, value, custom, scale)
        if not isinstance(value, str):
            raise DesignError(f"{source}: 'layup' must be a preset name, a layup file or a Layup, got {short(value)}")
        try:
            return with_materials(preset(value), custom)
        except DesignError as exc:
            raise DesignError(f"{source}: {exc}") from None
    if not has_layers:
        raise DesignError(f"{source}: no layup: give 'layup' (a preset name, see `laminate layups`, "
                          f"or a layup file) or [[layers]]")
    try:
        return Layup("custom", _layers(source, data["layers"], custom, scale), "explicit [[layers]] of the design file")
    except DesignError as exc:
        msg = str(exc)
        raise DesignError(msg if msg.startswith(f"{source}:") else f"{source}: {msg}") from None


def require(layup: Layup, props: Sequence[str], needed_by: str, roles: Sequence[str] | None = None) -> None:
    """Stop unless every material of ``layup`` (of layers with one of ``roles``) has ``props``.

    Raises
    ------
    DesignError
        Naming the first material, its layer, the property and ``needed_by``.
    """
    for layer in layup.layers:
        if roles is not None and layer.role not in roles:
            continue
        for prop in props:
            if getattr(layer.material, prop) is None:
                key = _KEY_OF.get(prop, prop)
                m = layer.material.name
                raise DesignError(f"material '{m}' (layer '{layer.name}') has no {key}, which {needed_by} needs; "
                                  f"add {key} = ... to [materials.{m}]")


def catalogue() -> list[tuple[str, Material, str]]:
    """Every built-in material and alias: ``(name, material, note)``, the note saying
    what an alias stands for."""
    out = [(name, m, "") for name, m in MATERIALS.items()]
    out += [(alias, MATERIALS[target], f"alias of {target}: {why}") for alias, (target, why) in ALIASES.items()]
    return out


__all__ = [
    "DEFAULT_COLOR", "LAYUP_KEYS", "MATERIAL_KEYS", "builtin", "catalogue", "layup_of", "layup_table",
    "material_from_table", "materials_from_mapping", "require", "resolve", "short", "with_materials",
]
