"""The exact tests against dense sampling: sampling may miss contacts, never invent them."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.geometry.exact import Curve
from companion.geometry.pieces import Arc, Line, Piece
from companion.geometry.spatial_index import piece_bbox
from companion.geometry.vec import add, any_perpendicular, cross, norm, scale, unit
from companion.planning.fences import CircleFence, PolygonFence
from companion.planning.obstacles import Cylinder

SAMPLES = 4001

coord = st.floats(-150, 150)
unit_vectors = st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: norm(v) > 0.2).map(unit)


@st.composite
def arcs(draw) -> Arc:
    n = draw(unit_vectors)
    c = (draw(coord), draw(coord), draw(st.floats(0, 120)))
    r = draw(st.floats(20, 170))
    a = draw(st.floats(0, 2 * math.pi))
    e, f = any_perpendicular(n), cross(n, any_perpendicular(n))
    e0 = add(scale(e, math.cos(a)), scale(f, math.sin(a)))
    return Arc(c, n, r, add(c, scale(e0, r)), draw(st.floats(0, 2 * math.pi)))


lines = st.builds(lambda a, b, c, d, e, f: Line((a, b, c), (d, e, f)),
                  coord, coord, st.floats(0, 120), coord, coord, st.floats(0, 120))
pieces = st.one_of(arcs(), arcs(), lines)


@st.composite
def cylinders_near(draw, piece: Piece) -> Cylinder:
    """A cylinder whose side passes within a few metres of a point of the piece."""
    p = piece.point_at(draw(st.floats(0, 1)) * piece.length)
    radius = draw(st.floats(3, 60))
    heading = draw(st.floats(0, 2 * math.pi))
    off = radius + draw(st.floats(-3, 3))
    return Cylinder(p[0] + off * math.cos(heading), p[1] + off * math.sin(heading), radius,
                    max(1.0, p[2] + draw(st.floats(-10, 10))))


EPS = 1e-7  #: sampled points count as sure hits only this far inside (floating-point ties)


def _deep(region, pts: np.ndarray) -> np.ndarray:
    """Points at least EPS inside the forbidden region of a cylinder or fence."""
    if isinstance(region, Cylinder):
        c = region.column
        return (np.hypot(pts[:, 0] - c.x_m, pts[:, 1] - c.y_m) < c.radius_m - EPS) & (
            pts[:, 2] < c.ceiling_m - EPS)
    rows = (pts[:, 2] > region.floor_m + EPS) & (pts[:, 2] < region.ceiling_m - EPS)
    if isinstance(region, PolygonFence):
        return (region.distance(pts) == 0.0) & (region.boundary_distance(pts) > EPS) & rows
    rho = np.hypot(pts[:, 0] - region.x_m, pts[:, 1] - region.y_m)
    if region.inclusion:
        return rho > region.radius_m + EPS
    return (rho < region.radius_m - EPS) & rows


def _check(piece: Piece, region, first, distance, clearance) -> None:
    curve = Curve(piece)
    ts = np.linspace(0.0, curve.t_end, SAMPLES)
    pts = curve.points(ts)
    d = distance(pts)
    hit = _deep(region, pts)
    contact = first(piece)
    if hit.any():  # sampling found a contact: the exact test must have one no later
        assert contact is not None
        assert contact.s_m <= ts[np.argmax(hit)] * curve.s_per_t + 1e-6
    if contact is not None:  # never invented: the reported point is in the region
        assert distance(np.array([contact.point]))[0] <= 1e-6
        assert 0.0 <= contact.s_m <= piece.length + 1e-9
        assert math.dist(piece.point_at(contact.s_m), contact.point) < 1e-6
    else:
        step = piece.length / (SAMPLES - 1)
        c = clearance(piece)
        assert d.min() - step / 2 - 1e-9 <= c <= d.min() + 1e-3 + 1e-9


@settings(max_examples=150, deadline=None)
@given(st.data())
def test_cylinder_exact_test_agrees_with_dense_sampling(data) -> None:
    piece = data.draw(pieces)
    cyl = data.draw(st.one_of(cylinders_near(piece), st.builds(
        Cylinder, coord, coord, st.floats(2, 80), st.floats(1, 150))))
    _check(piece, cyl, cyl.first_contact, cyl.column.distance, cyl.clearance)


@settings(max_examples=100, deadline=None)
@given(st.data())
def test_fence_exact_test_agrees_with_dense_sampling(data) -> None:
    piece = data.draw(pieces)
    inclusion = data.draw(st.booleans())
    floor, ceiling = ((-math.inf, math.inf) if inclusion else
                      sorted(data.draw(st.tuples(st.floats(0, 60), st.floats(61, 150)))))
    if data.draw(st.booleans()):
        k = data.draw(st.integers(3, 7))
        cx, cy = data.draw(coord), data.draw(coord)
        angles = sorted(data.draw(st.lists(st.floats(0, 2 * math.pi), min_size=k, max_size=k,
                                           unique=True)))
        radii = data.draw(st.lists(st.floats(15, 150), min_size=k, max_size=k))
        verts = [(cx + q * math.cos(a), cy + q * math.sin(a)) for a, q in zip(angles, radii)]
        try:
            fence = PolygonFence(tuple(verts), inclusion, floor, ceiling)
        except ValueError:
            return  # degenerate polygon
    else:
        fence = CircleFence(data.draw(coord), data.draw(coord), data.draw(st.floats(10, 250)),
                            inclusion, floor, ceiling)
    _check(piece, fence, fence.first_breach, fence.distance, fence.clearance)


@settings(max_examples=100, deadline=None)
@given(arcs(), st.floats(0, 1), st.floats(2, 60), st.sampled_from([1e-3, -1e-3]))
def test_millimetre_grazes_from_outside_are_decided(arc: Arc, where: float, radius: float,
                                                    gap: float) -> None:
    """Tangent from outside the projected ellipse at one point: ±1 mm decides it."""
    if abs(arc.normal[2]) < 0.05 or arc.angle < 1e-3:
        return  # nearly vertical plane: the projection is nearly a segment
    phi = where * arc.angle
    p, t = arc.point_at_angle(phi), arc.tangent_at_angle(phi)
    h = math.hypot(t[0], t[1])
    if h < 1e-3:
        return
    n = (t[1] / h, -t[0] / h, 0.0)
    if n[0] * (p[0] - arc.center[0]) + n[1] * (p[1] - arc.center[1]) < 0:
        n = scale(n, -1.0)
    axis = add(p, scale(n, radius))
    cyl = Cylinder(axis[0], axis[1], radius - gap, max(p[2], 0.0) + 5.0)
    assert (cyl.first_contact(arc) is None) is (gap > 0)


@settings(max_examples=100, deadline=None)
@given(pieces)
def test_bbox_holds_every_point_and_is_tight(piece: Piece) -> None:
    lo, hi = piece_bbox(piece)
    curve = Curve(piece)
    pts = curve.points(np.linspace(0.0, curve.t_end, SAMPLES))
    assert (pts >= np.array(lo) - 1e-9).all() and (pts <= np.array(hi) + 1e-9).all()
    step = piece.length / (SAMPLES - 1) + 1e-9
    assert np.allclose(pts.min(axis=0), lo, atol=step) and np.allclose(pts.max(axis=0), hi,
                                                                        atol=step)
