"""The KD-tree cross-track (geometry/tracking.py) against an independent brute force: every
point's distance to every segment, by the closed-form projection in plain Python."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.geometry.tracking import nearest_segment_m

coord = st.floats(-500.0, 500.0, allow_nan=False)
point = st.tuples(coord, coord)


def brute_force_m(p: tuple[float, float], polyline: list[tuple[float, float]]) -> float:
    best = math.inf
    for (ax, ay), (bx, by) in zip(polyline, polyline[1:]):
        dx, dy = bx - ax, by - ay
        dd = dx * dx + dy * dy
        t = 0.0 if dd == 0.0 else min(1.0, max(0.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / dd))
        best = min(best, math.hypot(p[0] - ax - t * dx, p[1] - ay - t * dy))
    return best


@given(st.lists(point, min_size=2, max_size=12), st.lists(point, min_size=1, max_size=30),
       st.sampled_from([0.5, 2.0, 50.0]))
def test_nearest_segment_is_the_brute_force_minimum(polyline: list, points: list,
                                                    max_length_m: float) -> None:
    poly = np.asarray(polyline)
    got = nearest_segment_m(np.asarray(points), poly[:-1], poly[1:], max_length_m)
    want = [brute_force_m(p, polyline) for p in points]
    assert got == pytest.approx(want, abs=1e-7)


def test_a_long_segment_is_found_though_its_midpoint_is_far() -> None:
    # one 2 km line passing 1 m from the point, and a short one 30 m away whose midpoint is the
    # nearest midpoint of all: a tree of midpoints alone would answer 30 m
    a = np.array([[-1000.0, 1.0], [700.0, 30.0]])
    b = np.array([[1000.0, 1.0], [700.0, 30.5]])
    got = nearest_segment_m(np.array([[700.0, 0.0]]), a, b, max_length_m=1e9)
    assert got[0] == pytest.approx(1.0)
