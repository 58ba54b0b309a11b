"""The exact tests against dense sampling: sampling may miss contacts, never invent them.

The sampled points are judged by an oracle of this file (winding numbers and point–segment
distances in plain Python), not by the regions' own ``distance``/``contains``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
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


# --- the oracle ---------------------------------------------------------------------------------
def _winding(x: float, y: float, vertices) -> int:
    """The polygon's winding number about (x, y), by summing the angles its edges subtend."""
    total = 0.0
    for (x0, y0), (x1, y1) in zip(vertices, vertices[1:] + vertices[:1]):
        a0, a1 = math.atan2(y0 - y, x0 - x), math.atan2(y1 - y, x1 - x)
        total += math.remainder(a1 - a0, 2.0 * math.pi)
    return round(total / (2.0 * math.pi))


def _edge_distance(x: float, y: float, vertices) -> float:
    best = math.inf
    for (x0, y0), (x1, y1) in zip(vertices, vertices[1:] + vertices[:1]):
        dx, dy = x1 - x0, y1 - y0
        t = min(1.0, max(0.0, ((x - x0) * dx + (y - y0) * dy) / (dx * dx + dy * dy)))
        best = min(best, math.hypot(x - x0 - t * dx, y - y0 - t * dy))
    return best


def _outside_band_m(z: float, floor: float, ceiling: float) -> float:
    return max(z - ceiling, floor - z, 0.0)


def oracle(region, p) -> tuple[float, bool]:
    """(distance from ``p`` to the region's forbidden set, whether ``p`` is EPS deep in it)."""
    x, y, z = (float(c) for c in p)
    if isinstance(region, Cylinder):
        region = region.column  # a building: a column from −∞ to its roof
    if isinstance(region, PolygonFence):
        inside = _winding(x, y, region.vertices) != 0
        edge = _edge_distance(x, y, region.vertices)
        if region.inclusion:  # forbidden: everything outside the polygon
            return (edge if inside else 0.0), (not inside and edge > EPS)
        v = _outside_band_m(z, region.floor_m, region.ceiling_m)
        deep = inside and edge > EPS and region.floor_m + EPS < z < region.ceiling_m - EPS
        return math.hypot(0.0 if inside else edge, v), deep
    rho = math.hypot(x - region.x_m, y - region.y_m)
    if getattr(region, "inclusion", False):  # an inclusion circle
        return max(region.radius_m - rho, 0.0), rho > region.radius_m + EPS
    v = _outside_band_m(z, region.floor_m, region.ceiling_m)
    deep = rho < region.radius_m - EPS and region.floor_m + EPS < z < region.ceiling_m - EPS
    return math.hypot(max(rho - region.radius_m, 0.0), v), deep


def _check(piece: Piece, region, first, distance, clearance) -> None:
    curve = Curve(piece)
    ts = np.linspace(0.0, curve.t_end, SAMPLES)
    pts = curve.points(ts)
    judged = [oracle(region, p) for p in pts]
    d = np.array([dj for dj, _ in judged])
    hit = np.array([deep for _, deep in judged])
    assert distance(pts) == pytest.approx(d, abs=1e-9)  # the region's own distance agrees
    contact = first(piece)
    if hit.any():  # sampling found a contact: the exact test must have one no later
        assert contact is not None
        assert contact.s_m <= ts[np.argmax(hit)] * curve.s_per_t + 1e-6
    if contact is not None:  # never invented: the reported point is in the region
        assert oracle(region, contact.point)[0] <= 1e-6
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
