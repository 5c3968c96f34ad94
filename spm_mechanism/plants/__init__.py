"""Simulated non-ideal SPMs: hinge-line errors (plant; plant_fast, its one-pose path in floats) and an
independent product-of-exponentials family (plant_poe).

May import kinematics and dataset.
"""
