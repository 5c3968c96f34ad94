"""Collection and tracking: what a loop sees of a rig (rig_io), trajectories, the loop and its clock (tracking,
looptimer), the record a run makes and its figures (track_record), collect, the closed-loop policy and its adaptive
term (closed_loop, adaptive), the servos' limits and retiming (limits, retime), the identified dynamics as
feedforward (feedforward).

May import identification, hardware, kinematics, dataset and files.
"""
