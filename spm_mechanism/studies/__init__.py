"""Tolerance and design studies: one sample (study), grids of designs (study_design), the dask engine
(study_engine), summaries and reports (study_report).

May import control, identification, plants, kinematics, pattern, dataset, files and the laminate core.
"""
