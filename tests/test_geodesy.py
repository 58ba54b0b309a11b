"""The one local frame (issue 10, item 1): exact, round trip within 1 mm for homes and points
anywhere on Earth up to 1,000 km apart, poles and the antimeridian included.

The oracle is the closed-form WGS-84 geodetic → Earth-centred position written out here (not
pymap3d): a local frame is exact iff it is a rigid motion of Earth-centred space, so local
distances must equal Earth-centred ones, and a round trip must land on the same place.
"""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from companion.geometry.geodesy import LocalFrame

A_M = 6378137.0
F = 1 / 298.257223563
E2 = F * (2 - F)


def ecef(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
    """WGS-84 geodetic → Earth-centred, Earth-fixed metres."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    n = A_M / math.sqrt(1 - E2 * math.sin(lat) ** 2)
    r = (n + alt_m) * math.cos(lat)
    return (r * math.cos(lon), r * math.sin(lon), (n * (1 - E2) + alt_m) * math.sin(lat))


lats = st.one_of(st.sampled_from([-90.0, 90.0, 0.0]), st.floats(-90.0, 90.0))
lons = st.one_of(st.sampled_from([-180.0, 180.0, 179.9999, -179.9999]), st.floats(-180.0, 180.0))
alts = st.floats(-400.0, 9000.0)


@st.composite
def pairs(draw):
    """A home and a geodetic point within 1,000 km of it (straight-line), often across the
    antimeridian or over a pole."""
    lat0, lon0, alt0 = draw(lats), draw(lons), draw(alts)
    scale = draw(st.sampled_from([1e-4, 1e-2, 1.0, 9.0]))
    lat = draw(st.floats(lat0 - scale, lat0 + scale).filter(lambda v: -90.0 <= v <= 90.0))
    lon = (draw(st.floats(lon0 - 4 * scale, lon0 + 4 * scale)) + 180.0) % 360.0 - 180.0
    alt = draw(alts)
    if math.dist(ecef(lat0, lon0, alt0), ecef(lat, lon, alt)) > 1e6:
        lat, lon = lat0, lon0 + (lon - lon0) * 0.01
    return (lat0, lon0, alt0), (lat, lon, alt)


@given(pairs())
def test_global_local_global_within_1mm(pair):
    home, point = pair
    frame = LocalFrame(*home)
    local = frame.to_local(*point)
    back = frame.to_geodetic(local)
    assert -180.0 <= back[1] <= 180.0
    assert math.dist(ecef(*back), ecef(*point)) < 1e-3
    # Exact, not merely invertible: the local position is the true distance from home.
    assert abs(math.hypot(*local) - math.dist(ecef(*home), ecef(*point))) < 1e-3


@given(pairs(), pairs())
def test_local_distances_are_true_distances(a, b):
    frame = LocalFrame(*a[0])
    pa, pb = frame.to_local(*a[1]), frame.to_local(*b[1])
    if math.dist(ecef(*a[0]), ecef(*b[1])) <= 1e6:
        assert abs(math.dist(pa, pb) - math.dist(ecef(*a[1]), ecef(*b[1]))) < 1e-3


@given(lats, lons, alts, st.floats(0.0, 1e6), st.floats(0.0, 2 * math.pi),
       st.floats(-1e4, 1e4))
def test_local_global_local_within_1mm(lat0, lon0, alt0, dist_m, bearing, up_m):
    frame = LocalFrame(lat0, lon0, alt0)
    p = (dist_m * math.sin(bearing), dist_m * math.cos(bearing),
         up_m - dist_m ** 2 / (2 * A_M))  # about `up_m` above the ellipsoid surface there
    back = frame.to_local(*frame.to_geodetic(p))
    assert math.dist(back, p) < 1e-3


def test_many_is_the_same_conversion():
    frame = LocalFrame(89.9, 179.95, 10.0)
    pts = [(89.95, -179.9, 200.0), (89.0, 170.0, -20.0), (90.0, 0.0, 0.0)]
    many = frame.to_local_many(*zip(*pts))
    for p, m in zip(pts, many):
        assert math.dist(frame.to_local(*p), m) < 1e-6
    assert frame.to_local_many([], [], []) == []
