"""Identification of the inverse model from mocap data: the methods (identify; calibrate and mlp, which share
fitting) and the models with their files (models); the servo-and-mechanism dynamics (dynamics).

May import plants, kinematics, dataset and files.
"""
