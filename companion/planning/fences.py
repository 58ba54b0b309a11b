"""Geofences and the exact piece-vs-fence test.

The four MAVLink fence items (MAV_CMD_NAV_FENCE_*, QGC ``.plan`` ``geoFence``), as plain local
geometry (x east, y north, metres):

* 5001 inclusion polygon and 5003 inclusion circle: the path must stay strictly inside, at any
  height (touching the boundary is a breach);
* 5002 exclusion polygon and 5004 exclusion circle: the path must stay out of the prism or
  cylinder between ``floor_m`` and ``ceiling_m`` (default: all heights); its boundary counts
  as inside.

Decisions are exact, as for buildings (:mod:`.exact`): the horizontal projection of a piece
crosses a polygon edge's line where a linear function of the position vanishes, which is closed
form for lines and arcs alike; circle fences use the extrema of the squared horizontal
distance. Shapely would only help with the polygon side and cannot test arcs exactly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from companion.geometry.exact import Contact, Curve, first_below, height_window, min_along
from companion.geometry.pieces import Piece
from companion.planning.obstacles import Column

#: How far below the ground floor a piece may reach before it breaches it (rounding), metres.
GROUND_TOL_M = 1e-6
#: Edge parameter slack when a crossing falls on a polygon vertex.
VERTEX_TOL = 1e-12


def _check_heights(floor_m: float, ceiling_m: float, inclusion: bool) -> None:
    if math.isnan(floor_m) or math.isnan(ceiling_m) or floor_m >= ceiling_m:
        raise ValueError(f"fence floor must be below its ceiling, got {floor_m}, {ceiling_m}")
    if inclusion and (math.isfinite(floor_m) or math.isfinite(ceiling_m)):
        raise ValueError("inclusion fences (5001, 5003) have no floor or ceiling")


@dataclass(frozen=True, slots=True)
class PolygonFence:
    """MAVLink 5001 (``inclusion``) or 5002: a simple polygon of at least 3 (x, y) vertices."""

    vertices: tuple[tuple[float, float], ...]
    inclusion: bool
    floor_m: float = -math.inf
    ceiling_m: float = math.inf

    def __post_init__(self) -> None:
        pts = tuple((float(x), float(y)) for x, y in self.vertices)
        pts = tuple(p for i, p in enumerate(pts) if p != pts[i - 1])  # repeated vertices
        object.__setattr__(self, "vertices", pts)
        if len(pts) < 3:
            raise ValueError(f"a polygon fence needs at least 3 vertices, got {len(pts)}")
        if not all(math.isfinite(c) for p in pts for c in p):
            raise ValueError("polygon fence vertices must be finite")
        area = 0.5 * sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(pts, pts[1:] + pts[:1]))
        if area == 0.0:
            raise ValueError("polygon fence has zero area")
        _check_heights(self.floor_m, self.ceiling_m, self.inclusion)

    @property
    def mav_cmd(self) -> int:
        return 5001 if self.inclusion else 5002

    def _edges(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        v = self.vertices
        return list(zip(v, v[1:] + v[:1]))

    def contains(self, pts: np.ndarray) -> np.ndarray:
        """Even-odd test for the horizontal positions of ``pts`` (n, ≥2)."""
        x, y = pts[:, 0], pts[:, 1]
        inside = np.zeros(len(pts), dtype=bool)
        for (x0, y0), (x1, y1) in self._edges():
            if y0 == y1:
                continue
            straddle = (y0 > y) != (y1 > y)
            xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
            inside ^= straddle & (x < xc)
        return inside

    def boundary_distance(self, pts: np.ndarray) -> np.ndarray:
        """Horizontal distance from each point to the polygon's boundary."""
        best = np.full(len(pts), np.inf)
        for (x0, y0), (x1, y1) in self._edges():
            ex, ey = x1 - x0, y1 - y0
            lam = np.clip(((pts[:, 0] - x0) * ex + (pts[:, 1] - y0) * ey) / (ex * ex + ey * ey),
                          0.0, 1.0)
            best = np.minimum(best, np.hypot(pts[:, 0] - x0 - lam * ex, pts[:, 1] - y0 - lam * ey))
        return best

    def _first_crossing(self, curve: Curve, a: float, b: float) -> float | None:
        """The first parameter in [a, b] where the projection meets an edge (exact)."""
        first = None
        for (x0, y0), (x1, y1) in self._edges():
            ex, ey = x1 - x0, y1 - y0
            across = curve.linear((-ey, ex, 0.0), ey * x0 - ex * y0)  # ⟂ offset from the edge
            along = curve.linear((ex, ey, 0.0), -(ex * x0 + ey * y0))
            e2 = ex * ex + ey * ey
            for t in across.zeros(a, b):
                if -VERTEX_TOL <= along(t) / e2 <= 1.0 + VERTEX_TOL:
                    if first is None or t < first:
                        first = t
                    break
        return first

    def _inside_at(self, curve: Curve, t: float) -> bool:
        return bool(self.contains(np.array([curve.point(t)]))[0])

    def first_breach(self, piece: Piece) -> Contact | None:
        """The first point of ``piece`` that breaks this fence, None if it keeps to it."""
        curve = Curve(piece)
        if self.inclusion:
            if not self._inside_at(curve, 0.0):
                return curve.contact(0.0)
            t = self._first_crossing(curve, 0.0, curve.t_end)
            return None if t is None else curve.contact(t)
        for a, b in height_window(curve, self.floor_m, self.ceiling_m):
            if self._inside_at(curve, a):
                return curve.contact(a)
            t = self._first_crossing(curve, a, b)
            if t is not None:
                return curve.contact(t)
        return None

    def distance(self, pts: np.ndarray) -> np.ndarray:
        """Distance from each point to the forbidden region (0 inside it)."""
        edge = self.boundary_distance(pts)
        inside = self.contains(pts)
        if self.inclusion:
            return np.where(inside, edge, 0.0)
        h = np.where(inside, 0.0, edge)
        v = np.maximum(np.maximum(pts[:, 2] - self.ceiling_m, self.floor_m - pts[:, 2]), 0.0)
        return np.hypot(h, v)

    def clearance(self, piece: Piece, tol_m: float = 1e-3) -> float:
        if self.first_breach(piece) is not None:
            return 0.0
        return min_along(Curve(piece), self.distance, tol_m)

    def bbox(self) -> tuple[float, float, float, float]:
        xs = [p[0] for p in self.vertices]
        ys = [p[1] for p in self.vertices]
        return min(xs), min(ys), max(xs), max(ys)


@dataclass(frozen=True, slots=True)
class CircleFence:
    """MAVLink 5003 (``inclusion``) or 5004: a circle of ``radius_m`` about (x_m, y_m)."""

    x_m: float
    y_m: float
    radius_m: float
    inclusion: bool
    floor_m: float = -math.inf
    ceiling_m: float = math.inf

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (self.x_m, self.y_m, self.radius_m)):
            raise ValueError("circle fence centre and radius must be finite")
        if self.radius_m <= 0.0:
            raise ValueError(f"circle fence radius must be > 0, got {self.radius_m}")
        _check_heights(self.floor_m, self.ceiling_m, self.inclusion)

    @property
    def mav_cmd(self) -> int:
        return 5003 if self.inclusion else 5004

    @property
    def column(self) -> Column:
        return Column(self.x_m, self.y_m, self.radius_m, self.floor_m, self.ceiling_m)

    def first_breach(self, piece: Piece) -> Contact | None:
        if not self.inclusion:
            return self.column.first_contact(piece)
        curve = Curve(piece)
        g = curve.hdist2(self.x_m, self.y_m).negated()
        t = first_below(g, -self.radius_m * self.radius_m, 0.0, curve.t_end)
        return None if t is None else curve.contact(t)

    def distance(self, pts: np.ndarray) -> np.ndarray:
        if not self.inclusion:
            return self.column.distance(pts)
        rho = np.hypot(pts[:, 0] - self.x_m, pts[:, 1] - self.y_m)
        return np.maximum(self.radius_m - rho, 0.0)

    def clearance(self, piece: Piece, tol_m: float = 1e-3) -> float:
        if self.first_breach(piece) is not None:
            return 0.0
        return min_along(Curve(piece), self.distance, tol_m)

    def bbox(self) -> tuple[float, float, float, float]:
        r = self.radius_m
        return self.x_m - r, self.y_m - r, self.x_m + r, self.y_m + r


@dataclass(frozen=True, slots=True)
class GroundFloor:
    """The ground under the mission: the path must not go below ``z_m`` (by more than
    :data:`GROUND_TOL_M`; flying at its height, as a mission that starts on the ground does, is
    allowed). Not a MAVLink fence: the planner adds it so that no transition (a loop in a
    steep plane, say) dives below both home and the mission's lowest point."""

    z_m: float

    def __post_init__(self) -> None:
        if not math.isfinite(self.z_m):
            raise ValueError(f"ground floor must be finite, got {self.z_m}")

    def first_breach(self, piece: Piece) -> Contact | None:
        curve = Curve(piece)
        t = first_below(curve.linear((0.0, 0.0, 1.0)), self.z_m - GROUND_TOL_M, 0.0, curve.t_end)
        return None if t is None else curve.contact(t)

    def distance(self, pts: np.ndarray) -> np.ndarray:
        return np.maximum(pts[:, 2] - self.z_m, 0.0)

    def clearance(self, piece: Piece, tol_m: float = 1e-3) -> float:
        if self.first_breach(piece) is not None:
            return 0.0
        return min_along(Curve(piece), self.distance, tol_m)


Fence = PolygonFence | CircleFence | GroundFloor


def fence_from_item(kind: int, points: Sequence[Sequence[float]] | None = None,
                    center: Sequence[float] | None = None, radius_m: float | None = None,
                    floor_m: float = -math.inf, ceiling_m: float = math.inf) -> Fence:
    """A fence from a MAVLink fence command number (5001–5004) and its local geometry."""
    if kind in (5001, 5002):
        if points is None:
            raise ValueError(f"fence {kind} needs polygon points")
        return PolygonFence(tuple((p[0], p[1]) for p in points), kind == 5001, floor_m, ceiling_m)
    if kind in (5003, 5004):
        if center is None or radius_m is None:
            raise ValueError(f"fence {kind} needs a centre and a radius")
        return CircleFence(float(center[0]), float(center[1]), float(radius_m), kind == 5003,
                           floor_m, ceiling_m)
    raise ValueError(f"not a fence command: {kind} (5001–5004)")


__all__ = ["CircleFence", "Fence", "GroundFloor", "PolygonFence", "fence_from_item"]
