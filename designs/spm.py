"""The paper's 2-DOF spherical parallel manipulator as a flat laminate pattern.

``laminate build designs/spm.py`` builds it; ``--param alpha_3=80 --param workspace_deg=60``
and so on change it.  The design itself is :mod:`spm_mechanism.flat_pattern` (read it there:
the links as annular sectors around O, the rivets, the fold check), kept in the package so that
``spm preview``, ``spm export-mjcf`` and the design studies find it wherever laminate-spm is
installed; this file is the design file that the ``laminate`` commands and the README name.
"""

from spm_mechanism.flat_pattern import design

__all__ = ["design"]
