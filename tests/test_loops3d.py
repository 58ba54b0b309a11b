"""The non-planar loop (Sec. 3.3, case 3(b)): three arcs of the given radius that leave w2 with
heading e1 and come back to w2 with heading e2, joined without gaps or kinks, θ1 = θ3,
θ2 ∈ (π, 2π); checked against an independent transcription of Eqs. 23–39 and, for θ1 = θ3, an
independent solve of the square system in (θ1, θ3, s3)."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import leastsq

from companion.geometry.pieces import max_joint_error
from companion.geometry.vec import any_perpendicular, axpy, dist, dot, norm, scale, sub, unit
from companion.planning.loops3d import (
    RESIDUAL_M,
    NonplanarLoop,
    nonplanar_loop,
    nonplanar_loop_at,
    nonplanar_loops,
    plane_frame,
    plane_normal,
)
from companion.planning.transitions import Corner, planar_loop
from companion.planning.vehicle import Vehicle

from .strategies import unit_vectors

points = st.tuples(*[st.floats(-1e7, 1e7)] * 3)
radii = st.floats(1.0, 500.0)
s1_values = st.floats(-math.pi, math.pi)


@st.composite
def heading_pairs(draw) -> tuple[tuple, tuple]:
    """(e1, e2): random, exact reversal, near reversal, vertical, or an ordinary corner."""
    e1 = draw(unit_vectors)
    kind = draw(st.sampled_from(("random", "reversal", "near_reversal", "vertical", "corner")))
    if kind == "vertical":
        e1 = (0.0, 0.0, draw(st.sampled_from((1.0, -1.0))))
    if kind == "reversal":
        return e1, scale(e1, -1.0)
    if kind == "near_reversal":
        eps = 10.0 ** draw(st.floats(-12.0, -1.0))
        return e1, unit(axpy(eps, any_perpendicular(e1), scale(e1, -1.0)))
    if kind == "corner":
        turn = draw(st.floats(0.05, 3.0))
        return e1, unit(axpy(math.tan(turn / 2.0), any_perpendicular(e1), e1))
    return e1, draw(unit_vectors)


def check_loop(loop: NonplanarLoop, w2, e1, e2, r: float) -> None:
    """Everything a loop must satisfy, whatever s1 it was solved for."""
    arcs = loop.arcs
    assert len(arcs) == 3
    values = (loop.s1_rad, loop.s3_rad, loop.theta1_rad, loop.theta2_rad, loop.theta3_rad)
    assert all(math.isfinite(v) for v in values)
    for a in arcs:
        assert all(math.isfinite(c) for c in a.center + a.normal + a.start + a.end)
        assert a.radius == r
    gap, kink = max_joint_error(arcs)
    assert gap < 1e-6
    assert kink < 1e-6
    assert arcs[0].start == w2
    assert dist(arcs[2].end, w2) < 1e-6
    assert dist(arcs[0].start_tangent, e1) < 1e-9
    assert dist(arcs[2].end_tangent, e2) < 1e-6
    assert loop.theta1_rad == loop.theta3_rad
    assert arcs[0].angle == loop.theta1_rad and arcs[2].angle == loop.theta3_rad
    assert arcs[1].angle == loop.theta2_rad
    assert math.pi < loop.theta2_rad < 2.0 * math.pi
    assert 0.0 < loop.theta1_rad < 2.0 * math.pi
    assert loop.residual_m <= RESIDUAL_M
    assert loop.length_m == pytest.approx(sum(a.length for a in arcs), rel=1e-12)
    # the planes of Eqs. 23–25 and 30–32: the first and third arcs turn about −u1 and −u3
    assert dist(arcs[0].normal, scale(paper_u(e1, loop.s1_rad), -1.0)) < 1e-9
    assert dist(arcs[2].normal, scale(paper_u(e2, loop.s3_rad), -1.0)) < 1e-9


def paper_u(e, s: float):
    """Eqs. 23–25 as printed (x axis as reference for a vertical heading)."""
    ex, ey, ez = e
    h = math.hypot(ex, ey)
    if h < 1e-12:
        a, b = (1.0, 0.0, 0.0), (0.0, math.copysign(1.0, ez), 0.0)
        return tuple(math.cos(s) * a[i] + math.sin(s) * b[i] for i in range(3))
    return ((ex * ez * math.cos(s) - ey * math.sin(s)) / h,
            (ey * ez * math.cos(s) + ex * math.sin(s)) / h,
            -math.cos(s) * h)


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def eq39(e1, e2, s1: float, theta1: float, theta3: float, s3: float, r: float = 1.0):
    """Eqs. 26–39 transcribed with plain floats (the least-squares oracle below calls it some
    10⁵ times per example: numpy's per-call overhead on 3-vectors made that seconds), w2 at the
    origin: O2 from P1 minus O2 from P2."""
    y1 = _cross(e1, paper_u(e1, s1))
    y3 = _cross(e2, paper_u(e2, s3))
    c1, n1, c3, n3 = math.cos(theta1), math.sin(theta1), math.cos(theta3), math.sin(theta3)
    p1 = [r * y1[i] + r * (e1[i] * n1 - y1[i] * c1) for i in range(3)]
    e12 = [y1[i] * n1 + e1[i] * c1 for i in range(3)]
    p2 = [r * y3[i] - r * (e2[i] * n3 + y3[i] * c3) for i in range(3)]
    e23 = [-y3[i] * n3 + e2[i] * c3 for i in range(3)]
    c = _cross(e12, e23)
    length = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
    u2 = [-ci / length for ci in c]
    a, b = _cross(u2, e12), _cross(u2, e23)
    return [p1[i] + r * a[i] - p2[i] - r * b[i] for i in range(3)]


@settings(max_examples=120, deadline=None)
@given(points, heading_pairs(), radii)
def test_the_default_loop_exists_and_is_flyable(w2, headings, r):
    e1, e2 = headings
    # headings within ~1e-7 rad of each other fly straight on (the planner never loops there)
    # and may get None; documented in nonplanar_loop
    assume(norm(sub(unit(e1), unit(e2))) > 1e-6)
    loop = nonplanar_loop(w2, e1, e2, r)
    assert loop is not None
    check_loop(loop, w2, e1, e2, r)


@settings(max_examples=150, deadline=None)
@given(points, heading_pairs(), radii, s1_values)
def test_a_loop_at_a_given_s1_is_that_s1_and_flyable(w2, headings, r, s1):
    e1, e2 = headings
    loop = nonplanar_loop_at(w2, e1, e2, r, s1)
    if loop is None:
        # None only where Eq. 39 has no solution: an independent solver finds none either
        # (near-collinear headings make its square system singular: not judged there)
        assert norm(np.cross(e1, e2)) < 1e-3 or not eq39_solutions(e1, e2, s1)
        return
    assert loop.s1_rad == s1
    check_loop(loop, w2, e1, e2, r)
    assert nonplanar_loop(w2, e1, e2, r, s1) == loop


@functools.cache
def eq39_solutions(e1, e2, s1: float) -> tuple:
    """(θ1, θ3, s3) solving Eq. 39 as three equations (MINPACK's Levenberg–Marquardt, lmdif
    through scipy's ``leastsq``, from a 3 × 3 × 3 grid of starts; unit radius, w2 at the
    origin). ``leastsq`` rather than ``least_squares(method="lm")``: the same algorithm with
    its finite differences in Fortran, several times faster, and it found the same solutions
    on every case compared. Cached: Hypothesis draws some headings more than once."""
    found = []
    for t1 in np.linspace(0.5, 5.8, 3):
        for t3 in np.linspace(0.5, 5.8, 3):
            for s3 in np.linspace(-2.6, 2.6, 3):
                x, _, info, _, _ = leastsq(lambda x: eq39(e1, e2, s1, *x), [t1, t3, s3],
                                           xtol=1e-15, ftol=1e-15, gtol=1e-15, maxfev=1200,
                                           full_output=True)
                if np.linalg.norm(info["fvec"]) < 1e-10:
                    found.append(tuple(x))
    return tuple(found)


@settings(max_examples=60, deadline=None)
@given(heading_pairs(), radii)
def test_the_default_loop_is_the_shortest_of_the_sweep(headings, r):
    e1, e2 = headings
    # headings within ~1e-7 rad of each other fly straight on (the planner never loops there)
    assume(norm(sub(unit(e1), unit(e2))) > 1e-6)
    loops = nonplanar_loops((0.0, 0.0, 0.0), e1, e2, r)
    assert loops
    assert [lp.s1_rad for lp in loops] == sorted(lp.s1_rad for lp in loops)
    best = nonplanar_loop((0.0, 0.0, 0.0), e1, e2, r)
    assert best.length_m <= min(lp.length_m for lp in loops) + 1e-9 * r


@settings(max_examples=60, deadline=None)
@given(unit_vectors, radii, s1_values)
def test_an_exact_reversal_is_the_planar_60_300_60_loop_at_every_s1(e1, r, s1):
    loop = nonplanar_loop_at((5.0, -3.0, 100.0), e1, scale(e1, -1.0), r, s1)
    assert loop is not None
    assert loop.theta1_rad == pytest.approx(math.pi / 3.0, abs=1e-9)
    assert loop.theta2_rad == pytest.approx(5.0 * math.pi / 3.0, abs=1e-9)
    n = loop.arcs[0].normal
    assert abs(dot(loop.arcs[1].normal, n)) == pytest.approx(1.0, abs=1e-9)
    assert dot(loop.arcs[2].normal, n) == pytest.approx(1.0, abs=1e-9)
    assert loop.length_m == pytest.approx(7.0 * math.pi / 3.0 * r, rel=1e-9)


@settings(max_examples=10, deadline=None)
@given(unit_vectors, unit_vectors, s1_values)
def test_the_square_system_has_only_theta1_equal_theta3_and_nothing_we_miss(e1, e2, s1):
    """Eq. 39 solved as three equations in (θ1, θ3, s3) from a grid of starts: every solution
    with θ2 ∈ (π, 2π) has θ1 = θ3 (the paper's claim) and is the one we find."""
    if norm(np.cross(e1, e2)) < 1e-3:
        return  # reversal and near-collinear: the square system is singular there
    ours = nonplanar_loop_at((0.0, 0.0, 0.0), e1, e2, 1.0, s1)
    for t1, t3, s3 in eq39_solutions(e1, e2, s1):
        t1, t3 = t1 % (2.0 * math.pi), t3 % (2.0 * math.pi)
        assert t1 == pytest.approx(t3, abs=1e-6)
        assert ours is not None
        assert ours.theta1_rad == pytest.approx(t1, abs=1e-6)
        assert math.remainder(ours.s3_rad - s3, 2.0 * math.pi) == pytest.approx(0.0, abs=1e-6)
    if ours is not None:
        residual = eq39(e1, e2, s1, ours.theta1_rad, ours.theta3_rad, ours.s3_rad)
        assert np.linalg.norm(residual) < 1e-9


@settings(max_examples=40, deadline=None)
@given(st.tuples(*[st.floats(-300.0, 300.0)] * 3), st.tuples(*[st.floats(-300.0, 300.0)] * 3))
def test_with_the_corner_plane_as_first_plane_it_is_the_planar_loop(w2, w3):
    """Case 3(a) is the member of the case 3(b) family whose first plane is the corner's: the
    shorter of its two s1 values gives the planar loop of transitions.py, arc for arc."""
    vehicle = Vehicle(18.0, 1.2002)
    if min(norm(w2), dist(w2, w3)) < 1.0:
        return
    corner = Corner.make((0.0, 0.0, 0.0), w2, w3, vehicle)
    if corner.u is None or norm(np.cross(corner.q1, corner.q2)) < 1e-3:
        return
    a, b = plane_frame(corner.q1)
    s = math.atan2(dot(corner.u, b), dot(corner.u, a))
    ours = [nonplanar_loop_at(corner.w2, corner.q1, corner.q2, corner.radius_m, s1)
            for s1 in (s, s + math.pi)]
    assert all(lp is not None for lp in ours)
    for lp in ours:
        assert all(abs(abs(dot(arc.normal, corner.u)) - 1.0) < 1e-9 for arc in lp.arcs)
    best = min(ours, key=lambda lp: lp.length_m)
    theirs = planar_loop(corner).pieces
    for mine, other in zip(best.arcs, theirs, strict=True):
        assert dist(mine.center, other.center) < 1e-6
        assert mine.angle == pytest.approx(other.angle, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(unit_vectors, s1_values)
def test_plane_normal_is_eqs_23_to_25(e, s):
    u = plane_normal(e, s)
    assert norm(u) == pytest.approx(1.0, abs=1e-12)
    assert abs(dot(u, e)) < 1e-12
    assert dist(u, paper_u(e, s)) < 1e-12


@pytest.mark.parametrize("e1", [(0.0, 0.0, 1.0), (0.0, 0.0, -1.0), (1e-14, 0.0, 1.0)])
@pytest.mark.parametrize("e2", [(1.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.3, -0.2, -0.9)])
def test_vertical_headings(e1, e2):
    loop = nonplanar_loop((0.0, 0.0, 0.0), e1, e2, 60.0)
    assert loop is not None
    check_loop(loop, (0.0, 0.0, 0.0), unit(e1), unit(e2), 60.0)


def test_headings_are_normalised():
    loop = nonplanar_loop((0.0, 0.0, 0.0), (20.0, 0.0, 0.0), (0.0, -3.0, 0.0), 50.0)
    assert loop is not None
    check_loop(loop, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, -1.0, 0.0), 50.0)


@pytest.mark.parametrize("args, what", [
    (((0, 0, 0), (0, 0, 0), (1, 0, 0), 50.0), "e1"),
    (((0, 0, 0), (1, 0, 0), (math.nan, 0, 0), 50.0), "e2"),
    (((0, 0, math.inf), (1, 0, 0), (0, 1, 0), 50.0), "w2"),
    (((0, 0), (1, 0, 0), (0, 1, 0), 50.0), "w2"),
    (((0, 0, 0), (1, 0, 0), (0, 1, 0), 0.0), "radius_m"),
    (((0, 0, 0), (1, 0, 0), (0, 1, 0), -5.0), "radius_m"),
    (((0, 0, 0), (1, 0, 0), (0, 1, 0), math.nan), "radius_m"),
])
def test_bad_input_is_a_clear_value_error(args, what):
    with pytest.raises(ValueError, match=what):
        nonplanar_loop(*args)
    with pytest.raises(ValueError, match=what):
        nonplanar_loop_at(*args, 0.0)


def test_bad_s1_and_samples():
    with pytest.raises(ValueError, match="s1_rad"):
        nonplanar_loop_at((0, 0, 0), (1, 0, 0), (0, 1, 0), 50.0, math.nan)
    with pytest.raises(ValueError, match="samples"):
        nonplanar_loops((0, 0, 0), (1, 0, 0), (0, 1, 0), 50.0, samples=0)


@settings(max_examples=40, deadline=None)
@given(unit_vectors, st.floats(-15.0, -4.0), radii)
def test_nearly_equal_headings_give_a_flyable_loop_or_none(e1, log_eps, r):
    """A straight-through corner needs no loop; near it the middle turn's plane is undefined,
    so the answer is a flyable loop, never a kinked one; None only within ~1e-7 rad (the
    documented limit; at 1e-6 rad and more the loop must exist)."""
    e2 = unit(axpy(10.0 ** log_eps, any_perpendicular(e1), e1))
    loop = nonplanar_loop((0.0, 0.0, 0.0), e1, e2, r)
    assert loop is not None or log_eps < -6.0
    if loop is not None:
        check_loop(loop, (0.0, 0.0, 0.0), e1, e2, r)


@settings(max_examples=30, deadline=None)
@given(unit_vectors, radii, s1_values)
def test_equal_headings_give_one_full_circle(e1, r, s1):
    loop = nonplanar_loop_at((0.0, 0.0, 0.0), e1, e1, r, s1)
    assert loop is not None
    check_loop(loop, (0.0, 0.0, 0.0), e1, e1, r)
    assert loop.length_m == pytest.approx(2.0 * math.pi * r, rel=1e-9)
    assert max(dist(a.center, loop.arcs[0].center) for a in loop.arcs) < 1e-6 * r
