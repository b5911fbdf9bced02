"""Functional core of bcov-mission: the boundary-coverage planner.

Williams & Burdick, *Multi-robot Boundary Coverage with Plan Revision* (ICRA 2006),
building on Easton & Burdick (ICRA 2005).  Every function here takes values and
returns values: no logging, no clock, no files, no network.
"""
