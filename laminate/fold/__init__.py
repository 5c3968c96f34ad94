"""The fold solver: a build's hinges and mounts as a mechanism, posed by joint angles.

Modules, lowest first: ``tree`` (the hinge tree, hinge axes and rigid motions),
``mechanism`` (the joint graph as a value), ``closure`` (loop-closure kinematics, its
Jacobian and second derivatives), ``branch`` (the branches through a singular start:
the tangent cone), ``start`` (where a fold starts and its first step), ``graph`` (the
joint graph of a build and its degrees of freedom), ``solve`` (drivers continued to a
pose), ``explore`` (a driver set and the paths along each driver, for the live page).  May import :mod:`laminate.manufacture`, :mod:`laminate.design` and
the ground floor (layup, errors, tolerance); never :mod:`laminate.io` nor :mod:`laminate.cli`.
"""
