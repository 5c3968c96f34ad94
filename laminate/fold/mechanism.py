"""The joint graph of a fold mechanism as a value: its joints, spanning tree and loops.

:func:`laminate.fold.graph.fold_mechanism` makes a :class:`Mechanism` from a build or a
design; :mod:`laminate.fold.closure` reads one to pose its bodies and close its loops,
and :mod:`laminate.fold.solve` drives it.  The value lives on its own, below both, so
the closure kinematics need not know how the graph is found.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from laminate.errors import DesignError
from laminate.fold.tree import HingeAxis


@dataclass(frozen=True, slots=True, eq=False)
class Joint:
    """One joint of the mechanism, oriented from ``parent`` to ``child``.

    ``parent`` is ``None`` for a mount (the world).  ``axis`` is the hinge line in the
    parent's flat-pattern frame (for a mount: the world axis); ``zero`` is a mount's
    placement of its body at angle 0 (identity for hinges).
    """

    name: str
    kind: str  # "hinge" or "mount"
    parent: str | None
    child: str
    axis: HingeAxis
    range_rad: float
    zero: np.ndarray = field(repr=False)


@dataclass(frozen=True, slots=True, eq=False)
class Mechanism:
    """The joint graph of a build, ready to solve (see :func:`fold_mechanism`).

    ``tree`` lists the spanning-tree joints (indices into ``joints``) parents first;
    ``loops`` the joints that close loops.  ``ground`` is the body that stays put, or
    ``None`` when mounts hold the mechanism to the world.  ``dof`` counts its degrees
    of freedom near the start (pin hinges); ``bridges`` are joints on no loop (free on
    their own).  A joint's ``axis`` is its line in the parent's flat-pattern frame
    (``origin`` at the flexible mid-plane, ``direction`` such that a positive angle turns
    the child about it, right hand), so a simulator's hinge joint can be placed on it.
    """

    design: str
    bodies: tuple[str, ...]
    ground: str | None
    joints: tuple[Joint, ...]
    tree: tuple[int, ...]
    loops: tuple[int, ...]
    bridges: frozenset[int]
    mid_plane: float
    dof: int
    generic: np.ndarray = field(repr=False)  # joint angles of a generic closed configuration
    _paths: np.ndarray = field(repr=False)  # (bodies + 1, joints): tree joints from the ground to each body
    _anchors: np.ndarray = field(repr=False)  # (loops, 3, 4): closure points in the loop child's flat frame
    hinge_bodies: Mapping[str, tuple[str, str]] = field(default_factory=dict)  # hinge -> bodies, design order
    _starts: dict = field(default_factory=dict, repr=False)  # start configurations solved so far
    # Bodies that move with another (met along an edge without a hinge): (parent, child,
    # how many of ``tree`` come before it), in the order the tree reached them.
    welds: tuple[tuple[str, str, int], ...] = ()

    def index(self, name: str) -> int:
        """The index of the joint called ``name``."""
        for i, j in enumerate(self.joints):
            if j.name == name:
                return i
        hinges = ", ".join(j.name for j in self.joints if j.kind == "hinge") or "none"
        mounts = ", ".join(j.name for j in self.joints if j.kind == "mount")
        if mounts:
            raise DesignError(f"--fold: no hinge or mount named '{name}' (hinges: {hinges}; mounts: {mounts})")
        raise DesignError(f"--fold: no hinge named '{name}' (hinges: {hinges})")

    @property
    def drivers(self) -> tuple[str, ...]:
        """Names a fold may drive: every hinge and mount."""
        return tuple(j.name for j in self.joints)


__all__ = ["Joint", "Mechanism"]
