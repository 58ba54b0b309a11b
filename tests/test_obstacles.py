"""Hand-built cases for the exact piece-vs-cylinder test (Sec. 4.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.geometry.exact import Curve
from companion.geometry.pieces import Arc, Line
from companion.geometry.spatial_index import GridIndex, piece_bbox
from companion.geometry.vec import add, cross, dot, scale, sub, unit
from companion.planning.obstacles import Cylinder

MM = 1e-3


def horizontal_arc(z: float = 50.0, r: float = 100.0, angle: float = 1.0) -> Arc:
    """Centre (0, 0, z), counter-clockwise from −angle/2 to +angle/2 about +z."""
    a = -angle / 2
    return Arc((0.0, 0.0, z), (0.0, 0.0, 1.0), r, (r * math.cos(a), r * math.sin(a), z), angle)


def tilted_arc(normal=(0.0, -0.5, 1.0), r: float = 100.0) -> Arc:
    u = unit(normal)
    e0 = unit(cross(u, (1.0, 0.0, 0.0)))
    return Arc((0.0, 0.0, 50.0), u, r, add((0.0, 0.0, 50.0), scale(e0, r)), 2 * math.pi)


@pytest.mark.parametrize("gap", [MM, -MM])
def test_horizontal_arc_grazing_side_by_a_millimetre(gap: float) -> None:
    arc = horizontal_arc()
    cyl = Cylinder(100.0 + 10.0 + gap, 0.0, 10.0, 80.0)
    contact = cyl.first_contact(arc)
    if gap > 0:
        assert contact is None
        assert cyl.clearance(arc, tol_m=1e-5) == pytest.approx(gap, abs=2e-5)
    else:
        assert contact is not None
        assert abs(contact.point[1]) < 0.5  # near the arc's middle, where it bulges out
        assert cyl.clearance(arc) == 0.0


@pytest.mark.parametrize("phi", [0.7, 2.0, 3.9, 5.5])
@pytest.mark.parametrize("gap", [MM, -MM])
def test_tilted_arc_grazing_from_outside_by_a_millimetre(phi: float, gap: float) -> None:
    """The cylinder touches the arc's projected ellipse from outside at one point, so the
    common tangent line separates them: radius − 1 mm is clear, radius + 1 mm collides."""
    arc = tilted_arc()
    p = arc.point_at_angle(phi)
    tan = arc.tangent_at_angle(phi)
    n = unit((tan[1], -tan[0], 0.0))
    if dot(n, sub(p, arc.center)) < 0:
        n = scale(n, -1.0)
    radius = 15.0
    axis = add(p, scale(n, radius))
    cyl = Cylinder(axis[0], axis[1], radius - gap, p[2] + 30.0)
    contact = cyl.first_contact(arc)
    if gap > 0:
        assert contact is None
    else:
        assert contact is not None
        assert math.dist(contact.point, p) < 1.0


@pytest.mark.parametrize("roof, hit", [(60.0, False), (99.999, False), (100.001, True)])
def test_arc_over_a_building(roof: float, hit: bool) -> None:
    arc = horizontal_arc(z=100.0)
    cyl = Cylinder(100.0, 0.0, 20.0, roof)  # the arc passes right over the axis
    assert (cyl.first_contact(arc) is not None) is hit
    if not hit:
        assert cyl.clearance(arc, tol_m=1e-5) == pytest.approx(100.0 - roof, abs=2e-5)


def _rim_case(drop: float) -> tuple[Arc, Cylinder]:
    """A tilted full circle; the roof is ``drop`` below the circle's highest point, whose
    horizontal position is 0.2 m inside the footprint's edge."""
    arc = tilted_arc()
    u = arc.normal
    steep = unit(sub((0.0, 0.0, 1.0), scale(u, u[2])))
    top = add(arc.center, scale(steep, arc.radius))
    out = unit((steep[0], steep[1], 0.0))
    radius = 20.0
    axis = add(top, scale(out, radius - 0.2))
    return arc, Cylinder(axis[0], axis[1], radius, top[2] - drop)


def test_tilted_arc_clipping_only_the_top_rim_is_caught() -> None:
    arc, cyl = _rim_case(0.01)
    contact = cyl.first_contact(arc)
    assert contact is not None
    rho = math.hypot(contact.point[0] - cyl.x_m, contact.point[1] - cyl.y_m)
    depth, below = cyl.radius_m - rho, cyl.height_m - contact.point[2]
    assert 0.0 <= depth < 0.1 and 0.0 <= below < 0.02  # at the rim ...
    assert min(depth, below) < 1e-9  # ... entering through the side or the roof
    # The clipped stretch is short: a 1 m sampling misses it altogether.
    pts = Curve(arc).points(np.linspace(0.0, arc.angle, math.ceil(arc.length)))
    assert not (cyl.column.distance(pts) == 0.0).any()


def test_arc_passing_just_over_the_rim_is_clear() -> None:
    arc, cyl = _rim_case(0.03)
    assert cyl.first_contact(arc) is None
    assert 0.0 < cyl.clearance(arc) < 0.03


def test_first_contact_is_the_earliest() -> None:
    line = Line((0.0, 0.0, 10.0), (300.0, 0.0, 10.0))
    near, far = Cylinder(100.0, 0.0, 5.0, 20.0), Cylinder(200.0, 3.0, 5.0, 20.0)
    assert near.first_contact(line).s_m == pytest.approx(95.0, abs=1e-9)
    assert far.first_contact(line).s_m == pytest.approx(200.0 - 4.0, abs=1e-9)
    assert Cylinder(100.0, 0.0, 5.0, 9.999).first_contact(line) is None


def test_line_descending_onto_a_roof() -> None:
    line = Line((0.0, 0.0, 60.0), (100.0, 0.0, 40.0))  # z = 60 − s/5
    cyl = Cylinder(100.0, 0.0, 60.0, 50.0)  # footprint from x = 40; roof reached at x = 50
    c = cyl.first_contact(line)
    assert c is not None and c.point[0] == pytest.approx(50.0, abs=1e-9)


def test_section_ellipse_matches_eqs_40_to_44() -> None:
    arc = tilted_arc()
    cyl = Cylinder(30.0, -20.0, 12.0, 200.0)
    e = cyl.column.section(arc.center, arc.normal)
    assert e is not None
    for alpha in np.linspace(0, 2 * math.pi, 13):
        p = e.point(alpha)
        assert math.hypot(p[0] - 30.0, p[1] + 20.0) == pytest.approx(12.0, abs=1e-9)
        assert dot(sub(p, arc.center), arc.normal) == pytest.approx(0.0, abs=1e-9)
    assert e.a_m == pytest.approx(12.0 / abs(arc.normal[2]))


def test_inflated_adds_the_margin_and_validation() -> None:
    cyl = Cylinder(0.0, 0.0, 10.0, 30.0)
    assert cyl.inflated(2.5).radius_m == 12.5
    for bad in (dict(radius_m=0.0), dict(height_m=-1.0), dict(x_m=math.nan)):
        with pytest.raises(ValueError):
            Cylinder(**{**dict(x_m=0.0, y_m=0.0, radius_m=1.0, height_m=1.0), **bad})
    with pytest.raises(ValueError):
        cyl.inflated(-1.0)


@pytest.mark.parametrize("phi0, angle", [(0.0, 2 * math.pi), (1.0, 0.3), (2.5, 4.0)])
def test_arc_bbox_is_exact(phi0: float, angle: float) -> None:
    arc = tilted_arc()
    start = arc.point_at_angle(phi0)
    part = Arc(arc.center, arc.normal, arc.radius, start, angle)
    lo, hi = piece_bbox(part)
    pts = Curve(part).points(np.linspace(0.0, angle, 200001))
    assert np.allclose(pts.min(axis=0), lo, atol=1e-6)
    assert np.allclose(pts.max(axis=0), hi, atol=1e-6)


@pytest.mark.parametrize("wide", [False, True])
def test_grid_index_returns_exactly_the_footprints_meeting_the_box(wide: bool) -> None:
    """``wide``: a few cylinders thousands of cells across (fuzz campaign seed 11640: radius
    6,370,001 m among 15 m buildings hashed into 10⁹ cells, a hang) are found as well."""
    rng = np.random.default_rng(5)
    x, y = rng.uniform(-1000, 1000, 5000), rng.uniform(-1000, 1000, 5000)
    r, h = rng.uniform(2, 30, 5000), rng.uniform(5, 100, 5000)
    if wide:
        r[[7, 70, 700]] = (6_370_001.0, 2_600.0, 1_000_000.0)
        x[700] = 5e6  # its footprint well away from the box
    index = GridIndex(x, y, r, h, cell_m=40.0)
    box = ((-120.0, 30.0, 50.0), (75.0, 260.0, 90.0))
    got = set(index.query(box, pad_m=3.0).tolist())
    (x0, y0, z0), (x1, y1, _) = box
    x0, y0, x1, y1, z0 = x0 - 3, y0 - 3, x1 + 3, y1 + 3, z0 - 3
    dx = np.maximum(np.maximum(x0 - x, x - x1), 0)
    dy = np.maximum(np.maximum(y0 - y, y - y1), 0)
    want = set(np.nonzero((np.hypot(dx, dy) <= r) & (h >= z0))[0].tolist())
    assert got == want and want

