"""The one conversion between geodetic coordinates and local metres (WGS-84).

Local metres are the east-north-up (ENU) axes of the tangent plane at an origin (for missions:
home, item 0), *with* the up component: a point's local position is its exact place in space,
``pymap3d.geodetic2enu``, and :meth:`LocalFrame.to_geodetic` is its exact inverse (round trip
far below 1 mm at 1,000 km, poles and the antimeridian included; ``tests/test_geodesy.py``).

Why the tangent plane at home and not, say, at each run's centroid: the frame is a rigid motion
of Earth-centred space, so every distance the planner reports (closest approaches, leg lengths)
is the true 3-D distance between the geodetic points the mission file holds, wherever home is;
and problem files and obstacle-field files are already written in metres about one origin.
The price is that "up" is home's vertical: at a distance d from home the local vertical leans by
d/R (0.09° at 10 km), so a leg at constant altitude is a chord that dips d²/(2R) below the plane
(7.8 m at 10 km from home). The planner flies its corners in the corner's own plane with that
plane's radius (Eq. 5), which only grows with the plane's inclination: a leaning plane is never
flown tighter than the vehicle can turn.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pymap3d

from companion.geometry.vec import Vec3

_WGS84 = pymap3d.Ellipsoid.from_name("wgs84")
_A, _B = float(_WGS84.semimajor_axis), float(_WGS84.semiminor_axis)
_E2 = _A * _A - _B * _B  #: squared linear eccentricity (m²)


def _ecef(lat_deg: float, lon_deg: float, alt_m: float) -> Vec3:
    """Earth-centred, Earth-fixed metres of a geodetic point (``pymap3d.geodetic2ecef``)."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    n = _A * _A / math.hypot(_A * math.cos(lat), _B * math.sin(lat))
    return ((n + alt_m) * math.cos(lat) * math.cos(lon),
            (n + alt_m) * math.cos(lat) * math.sin(lon),
            (n * (_B / _A) ** 2 + alt_m) * math.sin(lat))


def _geodetic(x: float, y: float, z: float) -> tuple[float, float, float]:
    """(latitude °, longitude °, altitude m) of an ECEF point: You (2000), "Transformation of
    Cartesian to geodetic coordinates without iterations", as ``pymap3d.ecef2geodetic``."""
    r2 = x * x + y * y + z * z
    u = math.sqrt(0.5 * (r2 - _E2) + 0.5 * math.hypot(r2 - _E2, 2.0 * math.sqrt(_E2) * z))
    hxy = math.hypot(x, y)
    hue = math.hypot(u, math.sqrt(_E2))
    if math.isclose(u, 0.0, abs_tol=1e-8) or math.isclose(hxy, 0.0, abs_tol=1e-8):
        beta = 0.0 if math.isclose(z, 0.0, abs_tol=1e-8) else math.copysign(math.pi / 2, z)
    else:
        beta = math.atan(hue / u * z / hxy)  # eqn. 4b, then the correction of eqn. 13
        beta += ((_B * u - _A * hue + _E2) * math.sin(beta)) / \
            (_A * hue / math.cos(beta) - _E2 * math.cos(beta))
    lim = math.pi / 2 - 2.220446049250313e-16
    lat = math.pi / 2 if beta >= lim else -math.pi / 2 if beta <= -lim else \
        math.atan(_A / _B * math.tan(beta))  # eqn. 4c
    cos_beta = 0.0 if abs(beta) >= lim else math.cos(beta)
    alt = math.hypot(z - _B * math.sin(beta), hxy - _A * cos_beta)  # eqn. 7
    if (x * x + y * y) / (_A * _A) + z * z / (_B * _B) < 1.0:  # inside the ellipsoid
        alt = -alt
    return math.degrees(lat), math.degrees(math.atan2(y, x)), alt


@dataclass(frozen=True, slots=True)
class LocalFrame:
    """ENU metres about a geodetic origin: degrees, and metres above the WGS-84 ellipsoid
    (the mission files' "AMSL"; the same datum in and out, so it cancels).

    One point at a time is plain ``math`` (pymap3d's formulas; ``pymap3d`` itself spends some
    0.3 ms on one scalar point in numpy, the simulated plane's telemetry most of its time);
    :meth:`to_local_many` is pymap3d's, vectorised."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    _origin: Vec3 = field(init=False, repr=False, compare=False)
    _trig: tuple[float, float, float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        lat, lon = math.radians(self.lat_deg), math.radians(self.lon_deg)
        object.__setattr__(self, "_origin", _ecef(self.lat_deg, self.lon_deg, self.alt_m))
        object.__setattr__(self, "_trig", (math.sin(lat), math.cos(lat), math.sin(lon),
                                           math.cos(lon)))

    def to_local(self, lat_deg: float, lon_deg: float, alt_m: float) -> Vec3:
        """East, north, up metres of a geodetic point (``pymap3d.geodetic2enu``)."""
        x, y, z = _ecef(lat_deg, lon_deg, alt_m)
        x0, y0, z0 = self._origin
        u, v, w = x - x0, y - y0, z - z0
        slat, clat, slon, clon = self._trig
        t = clon * u + slon * v
        return (-slon * u + clon * v, -slat * t + clat * w, clat * t + slat * w)

    def to_geodetic(self, p: Sequence[float]) -> tuple[float, float, float]:
        """(latitude °, longitude ° in [−180, 180], altitude m) of a local point
        (``pymap3d.enu2geodetic``)."""
        east, north, up = p[0], p[1], p[2]
        slat, clat, slon, clon = self._trig
        t = clat * up - slat * north
        x0, y0, z0 = self._origin
        lat, lon, alt = _geodetic(x0 + clon * t - slon * east, y0 + slon * t + clon * east,
                                  z0 + slat * up + clat * north)
        return lat, (lon + 180.0) % 360.0 - 180.0, alt

    def to_local_many(self, lat_deg: Sequence[float], lon_deg: Sequence[float],
                      alt_m: Sequence[float]) -> list[Vec3]:
        """:meth:`to_local` of many points at once (a flight log's track)."""
        if len(lat_deg) == 0:
            return []
        e, n, u = pymap3d.geodetic2enu(np.asarray(lat_deg, float), np.asarray(lon_deg, float),
                                       np.asarray(alt_m, float), self.lat_deg, self.lon_deg,
                                       self.alt_m)
        return [(float(a), float(b), float(c)) for a, b, c in zip(e, n, u)]
