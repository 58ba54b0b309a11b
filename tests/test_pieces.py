"""Pieces: lengths, points, tangents and closest points against independent computations."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.geometry.pieces import Arc, Line, Path, arc_between, piece_from_dict
from companion.geometry.vec import any_perpendicular, cross, dist, dot, norm, sub

from .strategies import unit_vectors

points = st.tuples(*[st.floats(-500, 500)] * 3)


@st.composite
def arcs(draw):
    normal = draw(unit_vectors)
    e0 = any_perpendicular(normal)
    r = draw(st.floats(1.0, 300.0))
    center = draw(points)
    start = tuple(center[i] + r * e0[i] for i in range(3))
    return Arc(center, normal, r, start, draw(st.floats(0.0, 2 * math.pi)))


@given(arcs(), points)
def test_arc_closest_point_beats_dense_sampling(arc, p):
    c = arc.closest(p)
    sampled = min(dist(p, q) for q in arc.sample(arc.radius * 0.002 + 1e-3))
    assert c.distance <= sampled + 1e-9
    assert dist(arc.point_at(c.s), c.point) < 1e-6
    assert abs(dist(p, c.point) - c.distance) < 1e-9


@given(arcs(), st.floats(0.0, 1.0))
def test_arc_points_lie_on_the_circle_with_perpendicular_tangents(arc, frac):
    s = frac * arc.length
    q = arc.point_at(s)
    assert abs(dist(q, arc.center) - arc.radius) < 1e-6 * arc.radius
    t = arc.tangent_at(s)
    assert abs(norm(t) - 1) < 1e-9 and abs(dot(t, sub(q, arc.center))) < 1e-6 * arc.radius
    # counter-clockwise about the normal
    assert dot(cross(sub(q, arc.center), t), arc.normal) > 0


@given(arcs())
def test_reversed_arc_flies_back(arc):
    back = arc.reversed()
    assert dist(back.start, arc.end) < 1e-6 and dist(back.end, arc.start) < 1e-6
    assert norm(sub(back.start_tangent, tuple(-c for c in arc.end_tangent))) < 1e-6
    assert piece_from_dict(arc.to_dict()) == arc


def test_arc_between_and_validation():
    a = arc_between((0, 0, 0), (0, 0, 1), 10.0, (10, 0, 0), (0, 10, 0))
    assert a.angle == pytest.approx(math.pi / 2) and a.length == pytest.approx(5 * math.pi)
    with pytest.raises(ValueError):
        Arc((0, 0, 0), (0, 0, 1), 10.0, (11, 0, 0), 1.0)
    with pytest.raises(ValueError):
        Arc((0, 0, 0), (0, 0, 2), 10.0, (10, 0, 0), 1.0)
    with pytest.raises(ValueError):
        Line((0, 0, float("nan")), (1, 0, 0))


def test_path_locates_arc_length_and_time():
    line = Line((0, 0, 0), (100, 0, 0))
    arc = Arc((100, 50, 0), (0, 0, 1), 50.0, (100, 0, 0), math.pi)
    path = Path([line, arc, Line(arc.end, (0, 100, 0))])
    assert path.length == pytest.approx(100 + 50 * math.pi + 100)
    assert path.point_at(50) == pytest.approx((50, 0, 0))
    assert path.point_at(100 + 25 * math.pi) == pytest.approx((150, 50, 0))
    assert path.point_at_time(10.0, 10.0) == pytest.approx(path.point_at(100))
    assert path.point_at(1e9) == pytest.approx((0, 100, 0))
    c = path.closest((160, 50, 7))
    assert c.distance == pytest.approx(math.hypot(10, 7))
    assert c.s == pytest.approx(100 + 25 * math.pi)
