"""Control stack of the laminated 2-DOF spherical parallel manipulator (SPM).

Kinematics (pure numpy), the flat pattern <-> 3D linkage map, a simulated non-ideal
plant, servo and motion-capture I/O with simulators that speak the real wire
protocols, identification and open-loop control.  Angles are radians inside;
degrees only at the command line and in files that say so.

Layout, top to bottom; a part imports only parts on rows below its own (which ones: its
``__init__`` or module docstring; ``tests/spm/test_layout.py`` holds the same rules)::

    cli                     the ``spm`` command
    studies, report         tolerance and design studies; figures and ``spm reproduce``
    speed                   the speed table: the loops at 8, 4 and 2 s on the simulators
    control                 collection, trajectories, the loop and its policies
    identification, sim     inverse models and their files; the wire-level simulators
    plants, hardware        simulated mechanisms; servo and mocap I/O
    flat_pattern, pattern,  the flat pattern (the design ``designs/spm.py`` names): its
    mjcf                    collisions; its MuJoCo model
    dataset                 recorded data sets (CSV and JSON sidecar)
    kinematics, files       the five-bar and rotations; files read and written (laminate's one reader and writer)

The laminate core is imported only by flat_pattern, pattern, mjcf, studies, cli and files (its reader and writer).
"""

__version__ = "0.1.0"
