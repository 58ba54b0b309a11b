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

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pymap3d

from companion.geometry.vec import Vec3


@dataclass(frozen=True, slots=True)
class LocalFrame:
    """ENU metres about a geodetic origin: degrees, and metres above the WGS-84 ellipsoid
    (the mission files' "AMSL"; the same datum in and out, so it cancels)."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def to_local(self, lat_deg: float, lon_deg: float, alt_m: float) -> Vec3:
        """East, north, up metres of a geodetic point."""
        e, n, u = pymap3d.geodetic2enu(lat_deg, lon_deg, alt_m, self.lat_deg, self.lon_deg,
                                       self.alt_m)
        return (float(e), float(n), float(u))

    def to_geodetic(self, p: Sequence[float]) -> tuple[float, float, float]:
        """(latitude °, longitude ° in [−180, 180], altitude m) of a local point."""
        lat, lon, alt = pymap3d.enu2geodetic(p[0], p[1], p[2], self.lat_deg, self.lon_deg,
                                             self.alt_m)
        return float(lat), (float(lon) + 180.0) % 360.0 - 180.0, float(alt)

    def to_local_many(self, lat_deg: Sequence[float], lon_deg: Sequence[float],
                      alt_m: Sequence[float]) -> list[Vec3]:
        """:meth:`to_local` of many points at once (a flight log's track)."""
        if len(lat_deg) == 0:
            return []
        e, n, u = pymap3d.geodetic2enu(np.asarray(lat_deg, float), np.asarray(lon_deg, float),
                                       np.asarray(alt_m, float), self.lat_deg, self.lon_deg,
                                       self.alt_m)
        return [(float(a), float(b), float(c)) for a, b, c in zip(e, n, u)]
