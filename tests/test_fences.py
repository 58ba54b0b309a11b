"""Hand-built cases for geofences (MAVLink 5001–5004)."""

from __future__ import annotations

import math

import pytest

from companion.geometry.pieces import Arc, Line
from companion.planning.fences import CircleFence, PolygonFence, fence_from_item

MM = 1e-3
SQUARE = ((0.0, 0.0), (100.0, 0.0), (100.0, 100.0), (0.0, 100.0))


def arc_about(cx: float, cy: float, r: float, z: float = 50.0) -> Arc:
    """A full horizontal circle about (cx, cy) starting at its west point."""
    return Arc((cx, cy, z), (0.0, 0.0, 1.0), r, (cx - r, cy, z), 2 * math.pi)


@pytest.mark.parametrize("gap", [MM, -MM])
def test_arc_inside_inclusion_square_grazing_an_edge(gap: float) -> None:
    fence = PolygonFence(SQUARE, inclusion=True)
    arc = arc_about(50.0, 50.0, 50.0 - gap)  # touches all four edges when gap ≤ 0
    breach = fence.first_breach(arc)
    assert (breach is None) is (gap > 0)
    if gap > 0:
        assert fence.clearance(arc, tol_m=1e-5) == pytest.approx(gap, abs=2e-5)


@pytest.mark.parametrize("gap", [MM, -MM])
def test_arc_outside_exclusion_square_grazing_a_corner(gap: float) -> None:
    fence = PolygonFence(SQUARE, inclusion=False)
    r = 30.0
    d = r + gap  # the circle's nearest point to the corner (100, 100) along the diagonal
    c = 100.0 + d / math.sqrt(2.0)
    breach = fence.first_breach(arc_about(c, c, r))
    assert (breach is None) is (gap > 0)


def test_exclusion_floor_and_ceiling() -> None:
    fence = PolygonFence(SQUARE, inclusion=False, floor_m=20.0, ceiling_m=80.0)
    over = Line((-50.0, 50.0, 80.0 + MM), (150.0, 50.0, 80.0 + MM))
    under = Line((-50.0, 50.0, 20.0 - MM), (150.0, 50.0, 20.0 - MM))
    through = Line((-50.0, 50.0, 80.0 - MM), (150.0, 50.0, 80.0 - MM))
    assert fence.first_breach(over) is None and fence.first_breach(under) is None
    b = fence.first_breach(through)
    assert b is not None and b.s_m == pytest.approx(50.0, abs=1e-9)
    climbing = Line((50.0, 50.0, 0.0), (50.0, 50.0, 100.0))  # enters through the floor
    assert fence.first_breach(climbing).s_m == pytest.approx(20.0, abs=1e-9)


def test_inclusion_start_outside_is_a_breach_at_zero() -> None:
    fence = PolygonFence(SQUARE, inclusion=True)
    b = fence.first_breach(Line((-1.0, 50.0, 10.0), (50.0, 50.0, 10.0)))
    assert b is not None and b.s_m == 0.0


def test_non_convex_polygon_notch() -> None:
    """A U-shaped exclusion zone: a line through the notch is clear, one lower is not."""
    u_shape = ((0, 0), (90, 0), (90, 90), (60, 90), (60, 30), (30, 30), (30, 90), (0, 90))
    fence = PolygonFence(u_shape, inclusion=False)
    assert fence.first_breach(Line((45.0, 100.0, 5.0), (45.0, 30.0 + MM, 5.0))) is None
    b = fence.first_breach(Line((45.0, 100.0, 5.0), (45.0, 30.0 - MM, 5.0)))
    assert b is not None and b.point[1] == pytest.approx(30.0, abs=1e-9)


@pytest.mark.parametrize("inclusion", [True, False])
@pytest.mark.parametrize("gap", [MM, -MM])
def test_circle_fences_grazed_by_a_millimetre(inclusion: bool, gap: float) -> None:
    arc = arc_about(0.0, 0.0, 100.0)
    if inclusion:  # the path circles inside a larger fence circle offset by 50 m
        fence = CircleFence(50.0, 0.0, 150.0 + gap, inclusion=True)
    else:  # an exclusion circle just outside the path
        fence = CircleFence(130.0 + gap, 0.0, 30.0, inclusion=False, floor_m=0.0, ceiling_m=60.0)
    assert (fence.first_breach(arc) is None) is (gap > 0)


def test_exclusion_circle_ceiling_passes_over() -> None:
    fence = CircleFence(100.0, 0.0, 30.0, inclusion=False, floor_m=0.0, ceiling_m=50.0 - MM)
    assert fence.first_breach(arc_about(0.0, 0.0, 100.0)) is None


def test_fence_items_and_validation() -> None:
    assert fence_from_item(5001, points=SQUARE).inclusion
    assert fence_from_item(5004, center=(1, 2), radius_m=3, floor_m=0, ceiling_m=9).mav_cmd == 5004
    with pytest.raises(ValueError):
        fence_from_item(5000, points=SQUARE)
    with pytest.raises(ValueError):
        PolygonFence(SQUARE[:2], inclusion=False)
    with pytest.raises(ValueError):
        PolygonFence(SQUARE, inclusion=True, floor_m=0.0)
    with pytest.raises(ValueError):
        CircleFence(0, 0, 5, inclusion=False, floor_m=10, ceiling_m=5)


def test_repeated_vertices_are_dropped() -> None:
    fence = PolygonFence(SQUARE + ((0.0, 100.0),), inclusion=False)
    assert fence.vertices == SQUARE
    with pytest.raises(ValueError):
        PolygonFence(((0, 0), (1, 1), (1, 1), (0, 0)), inclusion=False)
