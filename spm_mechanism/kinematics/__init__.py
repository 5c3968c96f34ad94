"""The spherical five-bar's kinematics (five_bar), rotation helpers (rotations), flat pattern <-> 3D links (linkage).

Pure numpy, vectorised, radians; imports no other part of spm_mechanism.
"""
