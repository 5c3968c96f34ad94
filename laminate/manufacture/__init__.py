"""Manufacture: from a validated design to a Build, what the laser cuts and the press stacks.

Modules, lowest first: ``values`` (Build, LayerBuild, HingeReport, ...), ``supports`` and
``clearance`` (bridges and reliefs, clearance holes), ``footprint``, ``sheet``, ``strips``
(hinge gaps), ``cuts`` (kerf contours), ``layer_checks``, ``layered`` (per-layer cuts,
bodies on some layers, slits), ``first_pass``, ``islands``,
``release``, and ``process`` (:func:`~laminate.manufacture.process.build`, the steps in order).
May import :mod:`laminate.design` and the ground floor (geometry, layup, hinges, errors,
tolerance); never :mod:`laminate.fold`, io nor cli.
"""
