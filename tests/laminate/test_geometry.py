"""laminate.geometry's circles: polygons that meet as their exact circles do."""

from __future__ import annotations

import math

import numpy as np
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from laminate.geometry import Circle, crossing_circle_polygons, polygons
from laminate.tolerance import TOL


@given(d0=st.floats(0.5, 20), d1=st.floats(0.5, 20), off=st.floats(-4 * TOL.chord, 4 * TOL.chord),
       turn=st.floats(-math.pi, math.pi), x=st.floats(-5e3, 5e3), y=st.floats(-5e3, 5e3))
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_circles_crossing_by_less_than_the_chord_error_meet_however_they_lie(d0, d1, off, turn, x, y):
    """Two circles whose rims are within a few chord errors of touching, the pair turned
    and moved anywhere: their polygons are one cut-out exactly when the circles overlap
    (by more than ``TOL.merge``), two otherwise; each stays inside its circle and holds
    the circle's own polygon (what a CIRCLE cut is checked against)."""
    apart = 0.5 * (d0 + d1) + off
    circles = [Circle((x, y), d0), Circle((x + apart * math.cos(turn), y + apart * math.sin(turn)), d1)]
    polys = crossing_circle_polygons(circles)
    d = math.dist(circles[0].center, circles[1].center)  # what the centres' rounding left of ``apart``
    for c, p in zip(circles, polys):
        assert p.is_valid
        assert c.polygon().difference(p).area < 1e-9
        rim = np.hypot(*(shapely.get_coordinates(p) - c.center).T)
        assert rim.max() <= c.radius + 1e-9
    reach = circles[0].radius + circles[1].radius
    pieces = len(polygons(polys[0].union(polys[1])))
    if d < reach - TOL.merge:
        assert pieces == 1
    elif d > reach + 1e-9:  # (rims touching to rounding: a vertex on each may meet the other)
        assert pieces == 2
    # The same circles listed the other way round give the same polygons, bit for bit.
    back = crossing_circle_polygons(circles[::-1])[::-1]
    for p, q in zip(polys, back):
        assert np.array_equal(shapely.get_coordinates(p), shapely.get_coordinates(q))
