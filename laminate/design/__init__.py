"""Designs: the values (bodies, hinges, mounts on a layup), read and validated.

Modules, lowest first: ``values`` (Body, LayerCut, Slit, Hinge, Mount, Sheet, RivetSpec,
Design, Part), ``gaps`` and ``lines`` (a hinge's gap and line), ``layers`` (which layers
bodies, cuts and slits are on), ``parts`` (:func:`~laminate.design.parts.place`),
``bounds``, ``geometry`` and ``features`` (the checks; cuts, slits and welds in
``features``), ``validation`` (:func:`~laminate.design.validation.validate`, the one
pipeline: bounds, then geometry), ``parse`` (a design file's mapping: parse and types,
then validate).
May import the ground floor only (errors, limits, tolerance, units, geometry, layup,
materials, hinges); never :mod:`laminate.manufacture`, :mod:`laminate.fold`, io nor cli.
"""
