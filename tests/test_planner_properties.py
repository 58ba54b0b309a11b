"""Invariants of the combined trajectory over random 3D waypoint sets (issue 2 acceptance)."""

from __future__ import annotations

import math

from hypothesis import example, given
from hypothesis import strategies as st

from companion.geometry.pieces import Arc, Line, max_joint_error
from companion.geometry.vec import cross, dist, dot, norm, sub, unit
from companion.planning.combined import forced, plan
from companion.planning.transitions import NEAR_REVERSAL_SIN, Kind
from companion.planning.vehicle import Vehicle

from .strategies import waypoint_sets

vehicles = st.builds(Vehicle, st.floats(10.0, 30.0), st.floats(1.05, 3.0))
sensor_ranges = st.floats(0.0, 150.0)


def _on_segment(p, a, b, tol=1e-6) -> bool:
    ab = sub(b, a)
    if dot(ab, ab) == 0.0:
        return dist(p, a) < tol
    t = min(max(dot(sub(p, a), ab) / dot(ab, ab), 0.0), 1.0)
    return dist(p, (a[0] + t * ab[0], a[1] + t * ab[1], a[2] + t * ab[2])) < tol


def check_plan(result, waypoints, vehicle, sensor_range, *, selected: bool = True):
    """``selected``: the combined algorithm chose each kind (a forced kind need not keep the
    sensor range)."""
    path = result.path
    pieces = path.pieces
    # starts at the first waypoint, ends at the last, joins without gaps or heading jumps
    assert dist(path.start, waypoints[0]) < 1e-6
    assert dist(path.end, waypoints[-1]) < 1e-6
    gap, turn = max_joint_error(pieces)
    # a near-reversal flies the exact reversal's loop, which ends at most NEAR_REVERSAL_SIN off
    # the second leg's heading (transitions.py); every other joint is G1
    near = any(norm(cross(unit(sub(b, a)), unit(sub(c, b)))) <= NEAR_REVERSAL_SIN
               and dot(sub(b, a), sub(c, b)) < 0.0
               for a, b, c in zip(waypoints, waypoints[1:], waypoints[2:]))
    turn_tol = 1.0001 * NEAR_REVERSAL_SIN if near else 1e-6
    assert gap < 1e-6 and turn < turn_tol
    for p in pieces:
        coords = (p.start, p.end) if isinstance(p, Line) else (p.center, p.normal, p.start)
        assert all(math.isfinite(c) for v in coords for c in v)
        if isinstance(p, Line):
            assert any(_on_segment(p.start, a, b) and _on_segment(p.end, a, b)
                       for a, b in zip(waypoints, waypoints[1:])), "a line leaves the legs"
    assert math.isfinite(result.length_m)
    assert len(result.transitions) == len(waypoints) - 2
    for i, tr in enumerate(result.transitions, start=1):
        w2 = waypoints[i]
        c = tr.corner
        for arc in tr.pieces:
            assert isinstance(arc, Arc)
            expected = vehicle.rv_m if not tr.planar else vehicle.radius_for_normal(arc.normal)
            assert abs(arc.radius - expected) < 1e-6 * expected
        closest = min((a.closest(w2).distance for a in tr.pieces), default=0.0)
        if tr.kind in (Kind.GAMMA1, Kind.GAMMA2):
            assert abs(closest - tr.d_gamma_m) < 1e-6
            assert tr.d_gamma_m <= sensor_range + 1e-9
        elif tr.kind is Kind.SIMPLE:
            assert abs(closest - c.ds_m) < 1e-6
            # step 7(a): the combined algorithm flies a simple turn only within sensor range
            assert not selected or c.ds_m <= sensor_range + 1e-9
        elif tr.kind is Kind.LOOP:
            first, last = tr.pieces[0], tr.pieces[-1]
            assert dist(first.start, w2) < 1e-6 and dist(last.end, w2) < 1e-6
            assert norm(sub(first.start_tangent, c.q1)) < 1e-6
            assert norm(sub(last.end_tangent, c.q2)) < 1e-6
        elif tr.kind is Kind.STRAIGHT:
            assert not tr.pieces and dot(c.q1, c.q2) > 0
        # the path passes its waypoint at corner_s_m, as closely as the transition says
        at = path.point_at(result.corner_s_m(i - 1))
        assert abs(dist(at, w2) - tr.closest_m) < 1e-6
        # transitions leave and join on the legs
        assert _on_segment(tr.x0, c.w1, w2) and _on_segment(tr.xf, w2, waypoints[i + 1])


@given(waypoint_sets(), vehicles, sensor_ranges)
def test_combined_path_invariants(waypoints, vehicle, sensor_range):
    result = plan(waypoints, vehicle, sensor_range)
    check_plan(result, waypoints, vehicle, sensor_range)


@given(waypoint_sets(turns=("random", "acute", "gentle", "steep"), short_legs=False),
       vehicles, st.sampled_from([Kind.LOOP, Kind.SIMPLE]))
@example([(0, 0, 0), (0, 0, 60), (0, 1.2e-7, 0)], Vehicle(10.0, 2.0), Kind.SIMPLE)  # β ≈ 2e-9
def test_forced_kinds_hold_the_same_invariants(waypoints, vehicle, kind):
    try:
        result = plan(waypoints, vehicle, 40.0, forced(kind))
    except Exception as e:  # a forced simple may not fit: that must be the typed error
        from companion.errors import InfeasibleError

        assert isinstance(e, InfeasibleError) and kind is Kind.SIMPLE
        return
    check_plan(result, waypoints, vehicle, 40.0, selected=False)
    assert all(t.kind in (kind, Kind.STRAIGHT) for t in result.transitions)


@given(waypoint_sets(min_size=3, max_size=3, turns=("random", "acute", "gentle", "steep")),
       vehicles, st.floats(1.0, 200.0))
def test_gamma_passes_at_exactly_d_gamma(waypoints, vehicle, d_gamma):
    from companion.planning.transitions import Corner, gamma1, gamma2

    corner = Corner.make(*waypoints, vehicle)
    for build in (gamma1, gamma2):
        tr = build(corner, d_gamma)
        if corner.u is None or d_gamma > corner.ds_m:
            assert tr is None
            continue
        assert tr is not None
        gap, turn = max_joint_error(tr.pieces)
        assert gap < 1e-6 and turn < 1e-6
        assert abs(min(a.closest(waypoints[1]).distance for a in tr.pieces) - d_gamma) < 1e-6
        assert norm(sub(tr.pieces[0].start_tangent, corner.q1)) < 1e-6
        assert norm(sub(tr.pieces[-1].end_tangent, corner.q2)) < 1e-6
    g1, g2 = gamma1(corner, d_gamma), gamma2(corner, d_gamma)
    if g1 is not None:
        assert abs(g1.length_m - g2.length_m) < 1e-6
        assert abs(g1.lead_in_m - g2.lead_out_m) < 1e-9
