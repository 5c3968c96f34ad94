"""Collection and tracking: what a loop sees of a rig (rig_io), trajectories, the loop and its clock (tracking,
looptimer), collect, the closed-loop policy and its adaptive term (closed_loop, adaptive).

May import identification, hardware, kinematics, dataset and files.
"""
