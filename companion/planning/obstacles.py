"""Buildings as vertical cylinders and the exact piece-vs-cylinder collision test (Sec. 4.1).

A building is a solid vertical cylinder ``(x, y, radius, height)`` standing on z = 0 (Sec. 4.1,
step 1: the paper encloses each square building in such a cylinder). Nothing passes beneath a
building, so the solid is taken as every point with horizontal distance ≤ radius from the axis
and z ≤ height. The safety margin is a separate setting, added to every radius by
:meth:`Cylinder.inflated`.

The decision is exact (see :mod:`.exact`): over the parameter intervals where the piece is at
or below the roof, the minimum of the squared horizontal distance to the axis is found from its
critical points, and the piece collides iff that minimum is ≤ radius². Sec. 4.1's plane–cylinder
ellipse (Eqs. 40–44) is only the quick reject in front of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.geometry.exact import Contact, Curve, first_below, height_window, min_along
from companion.geometry.pieces import Arc, Piece
from companion.geometry.vec import Vec3, cross, dist, dot, norm, scale, sub


@dataclass(frozen=True, slots=True)
class Cylinder:
    """A building: solid vertical cylinder of ``radius_m`` about (``x_m``, ``y_m``), from the
    ground up to ``height_m`` (local metres, z up)."""

    x_m: float
    y_m: float
    radius_m: float
    height_m: float

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m", "radius_m", "height_m"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"cylinder {name} must be finite, got {getattr(self, name)}")
        if self.radius_m <= 0.0:
            raise ValueError(f"cylinder radius must be > 0, got {self.radius_m}")
        if self.height_m <= 0.0:
            raise ValueError(f"cylinder height must be > 0, got {self.height_m}")

    def inflated(self, margin_m: float) -> Cylinder:
        """The same building with the safety margin added to its radius."""
        if not (math.isfinite(margin_m) and margin_m >= 0.0):
            raise ValueError(f"safety margin must be a finite number ≥ 0, got {margin_m}")
        return Cylinder(self.x_m, self.y_m, self.radius_m + margin_m, self.height_m)

    @property
    def column(self) -> Column:
        return Column(self.x_m, self.y_m, self.radius_m, -math.inf, self.height_m)

    def first_contact(self, piece: Piece) -> Contact | None:
        """The first point of ``piece`` in the solid (smallest arc length), None if clear."""
        return self.column.first_contact(piece)

    def clearance(self, piece: Piece, tol_m: float = 1e-3) -> float:
        """Distance from ``piece`` to the solid, metres, within ``tol_m`` (0 on contact)."""
        return self.column.clearance(piece, tol_m)

    def to_dict(self) -> dict:
        return {"x": self.x_m, "y": self.y_m, "radius": self.radius_m, "height": self.height_m}


@dataclass(frozen=True, slots=True)
class Ellipse:
    """Sec. 4.1, Eqs. 40–44: the plane through a point with unit normal u cuts the infinite
    cylinder in an ellipse with centre Ce on the axis, half axes ae = R/cos δ (along ua, the
    plane's steepest direction) and be = R (along ub = ua×u/|ua×u|)."""

    center: Vec3
    a_m: float
    b_m: float
    major: Vec3
    minor: Vec3
    tilt_rad: float  #: δ, the angle between u and the cylinder axis

    def point(self, alpha: float) -> Vec3:
        """Eq. 44: Pe = Ce + ae·ua·cos α + be·ub·sin α."""
        ca, sa = self.a_m * math.cos(alpha), self.b_m * math.sin(alpha)
        return tuple(c + ca * m + sa * n for c, m, n in zip(self.center, self.major, self.minor))


@dataclass(frozen=True, slots=True)
class Column:
    """A solid vertical cylinder between ``floor_m`` and ``ceiling_m`` (either may be
    infinite): a building (floor −∞) or an exclusion circle fence with floor and ceiling."""

    x_m: float
    y_m: float
    radius_m: float
    floor_m: float
    ceiling_m: float

    def section(self, point: Vec3, normal: Vec3) -> Ellipse | None:
        """Eqs. 40–44 for the plane through ``point`` with unit ``normal``; None if vertical."""
        uz = normal[2]
        if abs(uz) < 1e-9:
            return None
        de = dot(sub(point, (self.x_m, self.y_m, 0.0)), normal) / uz  # Eq. 42
        cos_d = min(1.0, abs(uz))
        delta = math.acos(cos_d)
        steep = sub((0.0, 0.0, 1.0), scale(normal, uz))
        n = norm(steep)
        major = scale(steep, 1.0 / n) if n > 1e-12 else (1.0, 0.0, 0.0)
        minor = cross(major, normal)
        minor = scale(minor, 1.0 / norm(minor))
        return Ellipse((self.x_m, self.y_m, de), self.radius_m / cos_d, self.radius_m,
                       major, minor, delta)

    def _rejects(self, arc: Arc) -> bool:
        """Sec. 4.1 steps 3 and 5 as a sufficient test for "clear": the arc's plane passes
        above (or below) the solid, or the arc's circle cannot reach the ellipse."""
        e = self.section(arc.center, arc.normal)
        if e is None:
            return False
        rise = e.a_m * math.sin(e.tilt_rad)
        if e.center[2] - rise > self.ceiling_m or e.center[2] + rise < self.floor_m:
            return True
        return dist(arc.center, e.center) > arc.radius + e.a_m

    def first_contact(self, piece: Piece) -> Contact | None:
        """The first point of ``piece`` in the solid, None if the piece stays clear (exact)."""
        if isinstance(piece, Arc) and self._rejects(piece):
            return None
        curve = Curve(piece)
        g = curve.hdist2(self.x_m, self.y_m)
        r2 = self.radius_m * self.radius_m
        for a, b in height_window(curve, self.floor_m, self.ceiling_m):
            t = first_below(g, r2, a, b)
            if t is not None:
                return curve.contact(t)
        return None

    def distance(self, pts: np.ndarray) -> np.ndarray:
        """Euclidean distance from each point to the solid (0 inside)."""
        h = np.maximum(np.hypot(pts[:, 0] - self.x_m, pts[:, 1] - self.y_m) - self.radius_m, 0.0)
        v = np.maximum(np.maximum(pts[:, 2] - self.ceiling_m, self.floor_m - pts[:, 2]), 0.0)
        return np.hypot(h, v)

    def clearance(self, piece: Piece, tol_m: float = 1e-3) -> float:
        """Distance from ``piece`` to the solid within ``tol_m``; 0 when they touch."""
        if self.first_contact(piece) is not None:
            return 0.0
        return min_along(Curve(piece), self.distance, tol_m)


__all__ = ["Column", "Contact", "Cylinder", "Ellipse"]
