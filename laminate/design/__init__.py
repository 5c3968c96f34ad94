"""Designs: the values (bodies, hinges, mounts on a layup), read and validated.

Modules, lowest first: ``values`` (Body, Hinge, Mount, Sheet, RivetSpec, Design), ``gaps``
and ``lines`` (a hinge's gap and line), ``bounds`` and ``geometry`` (the checks),
``validation`` (:func:`~laminate.design.validation.validate`, the one pipeline: bounds,
then geometry), ``parse`` (a design file's mapping: parse and types, then validate).
May import the ground floor only (errors, limits, tolerance, units, geometry, layup,
materials, hinges); never :mod:`laminate.manufacture`, :mod:`laminate.fold`, io nor cli.
"""
