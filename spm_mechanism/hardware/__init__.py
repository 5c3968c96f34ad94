"""Hardware I/O: Dynamixel Protocol 2.0 (protocol), the XM430 pair over its serial link (servo, servo_link,
servo_errors), the OptiTrack NatNet client (mocap), the XM430-W350's datasheet figures (datasheet).

May import kinematics (the servo limits keep inside its workspace) and files (sysfs is read through the one reader).
"""
