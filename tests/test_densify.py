"""Densification: chord error within tolerance (measured independently), fewest points, item
budgets spread to the smallest worst error (checked against brute force)."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.geometry.pieces import Arc, Line
from companion.geometry.vec import axpy, dist, dot, sub
from companion.planning.densify import MAX_PART_RAD, densify, sagitta_m

from .test_pieces import arcs


def chord_error(arc: Arc, a, b, samples: int = 200) -> float:
    """Largest distance from the arc between a and b to the chord a–b, by sampling."""
    ab = sub(b, a)
    L2 = dot(ab, ab)
    sa = arc.closest(a).s
    sb = arc.closest(b).s
    worst = 0.0
    for k in range(samples + 1):
        p = arc.point_at(sa + (sb - sa) * k / samples)
        t = 0.0 if L2 == 0 else min(1.0, max(0.0, dot(sub(p, a), ab) / L2))
        worst = max(worst, dist(p, (a[0] + t * ab[0], a[1] + t * ab[1], a[2] + t * ab[2])))
    return worst


def arc_points(arc: Arc, d):
    return [arc.start] + [p.point for p in d.points]


@given(arcs(), st.floats(0.05, 20.0))
def test_chord_error_within_tolerance_and_fewest(arc, tol):
    d = densify([arc], tol)
    pts = arc_points(arc, d)
    assert dist(pts[-1], arc.end) < 1e-6
    measured = max(chord_error(arc, a, b) for a, b in zip(pts, pts[1:]))
    assert measured <= tol + 1e-6
    n = len(d.points)
    if n > 1:  # one part fewer would break the tolerance or turn more than 90° in a part
        assert (sagitta_m(arc.radius, arc.angle, n - 1) > tol
                or arc.angle / (n - 1) > MAX_PART_RAD)
    assert not d.budget_limited


def test_lines_give_only_their_ends_and_s_counts_along_the_path():
    a = Line((0, 0, 0), (100, 0, 0))
    arc = Arc((100, 50, 0), (0, 0, 1), 50.0, (100, 0, 0), math.pi)
    b = Line(arc.end, (0, 100, 0))
    d = densify([a, arc, b], 2.0)
    assert d.points[0].point == (100, 0, 0) and d.points[0].s_m == 100
    assert d.points[-1].point == (0, 100, 0)
    assert d.points[-1].s_m == pytest.approx(200 + 50 * math.pi)
    assert sum(1 for p in d.points if p.piece == 0) == 1
    assert sum(1 for p in d.points if p.piece == 2) == 1
    # fewest for 2 m on r = 50: each part may turn 2·acos(1 − 2/50)
    assert sum(1 for p in d.points if p.piece == 1) == math.ceil(
        math.pi / (2 * math.acos(1 - 2 / 50)))


def test_max_chord_limits_spacing():
    arc = Arc((0, 0, 0), (0, 0, 1), 100.0, (100, 0, 0), math.pi)
    d = densify([arc], 50.0, max_chord_m=20.0)
    pts = arc_points(arc, d)
    assert max(dist(a, b) for a, b in zip(pts, pts[1:])) <= 20.0 + 1e-9


@given(st.lists(arcs(), min_size=1, max_size=3), st.floats(0.01, 1.0), st.integers(0, 6))
def test_budget_spreading_minimises_the_worst_error(pieces, tol, extra):
    least = [max(1, math.ceil(p.angle / MAX_PART_RAD - 1e-12)) for p in pieces]
    budget = sum(least) + extra
    d = densify(pieces, tol, budget=budget)
    assert len(d.points) <= budget
    counts = [sum(1 for p in d.points if p.piece == i) for i in range(len(pieces))]
    best = min(
        max(sagitta_m(p.radius, p.angle, n) for p, n in zip(pieces, combo))
        for combo in itertools.product(*[range(m, m + extra + 1) for m in least])
        if sum(combo) <= budget
    )
    got = max(sagitta_m(p.radius, p.angle, n) for p, n in zip(pieces, counts))
    assert d.max_sagitta_m == pytest.approx(got)
    unlimited = densify(pieces, tol)
    if len(unlimited.points) <= budget:  # the budget does not bind: fewest within tolerance
        assert d.points == unlimited.points and got <= tol
    else:  # it binds: no other split within the budget has a smaller worst error
        assert got <= best + 1e-12
    assert d.budget_limited == (len(unlimited.points) > budget and got > tol)


@given(arcs(), st.floats(0.05, 20.0))
def test_turn_angles_are_the_polyline_heading_changes(arc, tol):
    """Between tangent lines, the turns add up to the arc's angle; inside the arc each is the
    angle of one part, at its ends half that; the path's end does not turn."""
    lead_in = Line(axpy(-100.0, arc.start_tangent, arc.start), arc.start)
    lead_out = Line(arc.end, axpy(100.0, arc.end_tangent, arc.end))
    d = densify([lead_in, arc, lead_out], tol)
    turns = [p.turn_rad for p in d.points]
    n = sum(1 for p in d.points if p.piece == 1)
    assert turns[-1] == 0.0
    assert sum(turns) == pytest.approx(arc.angle, abs=1e-6)
    assert turns[0] == pytest.approx(arc.angle / (2 * n), abs=1e-6)  # where the arc begins
    assert turns[n] == pytest.approx(arc.angle / (2 * n), abs=1e-6)  # where it ends
    for t in turns[1:n]:
        assert t == pytest.approx(arc.angle / n, abs=1e-6)


def test_a_repeated_point_keeps_the_corner_turn_on_the_first():
    a = Line((0, 0, 0), (100, 0, 0))
    dot_arc = Arc((100, 50, 0), (0, 0, 1), 50.0, (100, 0, 0), 0.0)
    b = Line((100, 0, 0), (100, 100, 0))
    turns = [p.turn_rad for p in densify([a, dot_arc, b], 2.0).points]
    assert turns == [pytest.approx(math.pi / 2), 0.0, 0.0]


def test_bad_settings():
    arc = Arc((0, 0, 0), (0, 0, 1), 10.0, (10, 0, 0), 1.0)
    with pytest.raises(ValueError):
        densify([arc], 0.0)
    with pytest.raises(ValueError):
        densify([arc, Line(arc.end, (0, 0, 50))], 1.0, budget=1)
