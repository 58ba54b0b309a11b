"""Path pieces: straight lines and circular arcs in 3D, and a path made of them.

Small immutable value types, as Shapely's geometries are: every piece answers its length, the
point and unit tangent at an arc length ``s`` (metres from its start), the closest point to a
given point, and a sampling. The JSON form is the piece format of docs/file-formats.md.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from companion.geometry.vec import (
    Vec3,
    angle_between,
    axpy,
    combo,
    cross,
    dist,
    dot,
    norm,
    scale,
    sub,
    vec,
)

TWO_PI = 2.0 * math.pi


def _finite(v: Vec3, name: str) -> None:
    # a sum is finite only if every term is (NaN and ±inf propagate; overflow needs |c| > 1e307)
    if not math.isfinite(v[0] + v[1] + v[2]):
        raise ValueError(f"{name} must be finite, got {v}")


@dataclass(frozen=True, slots=True)
class Closest:
    """The closest point of a piece or path to a query point."""

    s: float  #: arc length of the closest point, metres from the start
    point: Vec3
    distance: float  #: metres


@dataclass(frozen=True, slots=True)
class Line:
    """A straight segment from ``start`` to ``end`` (metres)."""

    start: Vec3
    end: Vec3
    length: float = field(init=False, compare=False)
    direction: Vec3 = field(init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        _finite(self.start, "line start")
        _finite(self.end, "line end")
        d = sub(self.end, self.start)
        n = norm(d)
        object.__setattr__(self, "length", n)
        object.__setattr__(self, "direction", scale(d, 1.0 / n) if n > 0.0 else (0.0, 0.0, 0.0))

    def point_at(self, s: float) -> Vec3:
        s = min(max(s, 0.0), self.length)
        return axpy(s, self.direction, self.start)

    def tangent_at(self, s: float = 0.0) -> Vec3:
        return self.direction

    @property
    def start_tangent(self) -> Vec3:
        return self.direction

    @property
    def end_tangent(self) -> Vec3:
        return self.direction

    def closest(self, p: Vec3) -> Closest:
        s = min(max(dot(sub(p, self.start), self.direction), 0.0), self.length)
        q = axpy(s, self.direction, self.start)
        return Closest(s, q, dist(p, q))

    def sample(self, step_m: float) -> list[Vec3]:
        """Points from start to end (both included) at most ``step_m`` apart."""
        n = max(1, math.ceil(self.length / step_m))
        return [self.point_at(self.length * i / n) for i in range(n + 1)]

    def reversed(self) -> Line:
        return Line(self.end, self.start)

    def to_dict(self) -> dict:
        """The piece's JSON form (docs/file-formats.md), its points the piece's own tuples."""
        return {"type": "line", "start": self.start, "end": self.end}


@dataclass(frozen=True, slots=True)
class Arc:
    """A circular arc: starts at ``start`` and turns counter-clockwise about the unit ``normal``
    through ``angle`` radians (≥ 0) on the circle of ``radius`` metres about ``center``."""

    center: Vec3
    normal: Vec3
    radius: float
    start: Vec3
    angle: float
    e0: Vec3 = field(init=False, compare=False, repr=False)  #: unit radial at the start
    t0: Vec3 = field(init=False, compare=False, repr=False)  #: unit tangent at the start
    length: float = field(init=False, compare=False)

    def __post_init__(self) -> None:
        for v, name in ((self.center, "arc center"), (self.normal, "arc normal"),
                        (self.start, "arc start")):
            _finite(v, name)
        if not (math.isfinite(self.radius) and self.radius > 0.0):
            raise ValueError(f"arc radius must be positive, got {self.radius}")
        if not (math.isfinite(self.angle) and self.angle >= 0.0):
            raise ValueError(f"arc angle must be ≥ 0, got {self.angle}")
        if abs(norm(self.normal) - 1.0) > 1e-9:
            raise ValueError(f"arc normal must be a unit vector, got {self.normal}")
        rel = sub(self.start, self.center)
        tol = 1e-7 * max(1.0, self.radius)
        if abs(norm(rel) - self.radius) > tol or abs(dot(rel, self.normal)) > tol:
            raise ValueError("arc start must lie on its circle")
        e0 = scale(rel, 1.0 / self.radius)
        object.__setattr__(self, "e0", e0)
        object.__setattr__(self, "t0", cross(self.normal, e0))
        object.__setattr__(self, "length", self.radius * self.angle)

    def point_at_angle(self, phi: float) -> Vec3:
        r = self.radius
        return combo(self.center, r * math.cos(phi), self.e0, r * math.sin(phi), self.t0)

    def tangent_at_angle(self, phi: float) -> Vec3:
        return combo((0.0, 0.0, 0.0), -math.sin(phi), self.e0, math.cos(phi), self.t0)

    def point_at(self, s: float) -> Vec3:
        return self.point_at_angle(min(max(s, 0.0), self.length) / self.radius)

    def tangent_at(self, s: float = 0.0) -> Vec3:
        return self.tangent_at_angle(min(max(s, 0.0), self.length) / self.radius)

    @property
    def end(self) -> Vec3:
        return self.point_at_angle(self.angle)

    @property
    def start_tangent(self) -> Vec3:
        return self.t0

    @property
    def end_tangent(self) -> Vec3:
        return self.tangent_at_angle(self.angle)

    def closest(self, p: Vec3) -> Closest:
        rel = sub(p, self.center)
        x, y = dot(rel, self.e0), dot(rel, self.t0)
        if x == 0.0 and y == 0.0:  # on the axis: every point of the circle is equally far
            phi = 0.0
        else:
            phi = math.atan2(y, x)
            if phi < 0.0:
                phi += TWO_PI
        if phi > self.angle:  # outside the arc: one of the two ends is closest
            d0 = dist(p, self.start)
            end = self.end
            d1 = dist(p, end)
            return Closest(0.0, self.start, d0) if d0 <= d1 else Closest(self.length, end, d1)
        q = self.point_at_angle(phi)
        return Closest(phi * self.radius, q, dist(p, q))

    def sample(self, step_m: float) -> list[Vec3]:
        """Points from start to end (both included) at most ``step_m`` apart along the arc."""
        n = max(1, math.ceil(self.length / step_m))
        return [self.point_at_angle(self.angle * i / n) for i in range(n + 1)]

    def reversed(self) -> Arc:
        """The same arc flown from its end back to its start."""
        return Arc(self.center, scale(self.normal, -1.0), self.radius, self.end, self.angle)

    def to_dict(self) -> dict:
        """The piece's JSON form (docs/file-formats.md), its vectors the piece's own tuples."""
        return {"type": "arc", "center": self.center, "normal": self.normal,
                "radius": self.radius, "start": self.start, "angle": self.angle}


Piece = Line | Arc


def arc_between(center: Vec3, normal: Vec3, radius: float, start: Vec3, end: Vec3) -> Arc:
    """The arc about ``center`` from ``start`` counter-clockwise about ``normal`` to ``end``."""
    return Arc(center, normal, radius, start,
               angle_between(sub(start, center), sub(end, center), normal))


def piece_from_dict(d: dict) -> Piece:
    """Inverse of ``to_dict``: a piece from the contract's JSON form."""
    if d.get("type") == "line":
        return Line(vec(d["start"]), vec(d["end"]))
    if d.get("type") == "arc":
        return Arc(vec(d["center"]), vec(d["normal"]), float(d["radius"]), vec(d["start"]),
                   float(d["angle"]))
    raise ValueError(f"unknown piece type {d.get('type')!r}")


class Path:
    """Pieces flown one after another. Answers "where am I at arc length s / at time t"."""

    __slots__ = ("pieces", "_starts", "length")

    def __init__(self, pieces: Iterable[Piece]) -> None:
        self.pieces: tuple[Piece, ...] = tuple(pieces)
        if not self.pieces:
            raise ValueError("a path needs at least one piece")
        starts = []
        total = 0.0
        for p in self.pieces:
            starts.append(total)
            total += p.length
        self._starts = starts
        self.length: float = total

    def __len__(self) -> int:
        return len(self.pieces)

    def __iter__(self):
        return iter(self.pieces)

    @property
    def start(self) -> Vec3:
        return self.pieces[0].start

    @property
    def end(self) -> Vec3:
        last = self.pieces[-1]
        return last.end

    def locate(self, s: float) -> tuple[int, float]:
        """Index of the piece holding arc length ``s`` and the arc length within it."""
        s = min(max(s, 0.0), self.length)
        i = max(0, bisect.bisect_right(self._starts, s) - 1)
        return i, s - self._starts[i]

    def point_at(self, s: float) -> Vec3:
        i, ds = self.locate(s)
        return self.pieces[i].point_at(ds)

    def tangent_at(self, s: float) -> Vec3:
        i, ds = self.locate(s)
        return self.pieces[i].tangent_at(ds)

    def point_at_time(self, t_s: float, speed_mps: float) -> Vec3:
        """Position after ``t_s`` seconds flown from the start at a constant ``speed_mps``."""
        return self.point_at(t_s * speed_mps)

    def piece_start_s(self, i: int) -> float:
        return self._starts[i]

    def closest(self, p: Vec3) -> Closest:
        best: Closest | None = None
        for start_s, piece in zip(self._starts, self.pieces):
            c = piece.closest(p)
            if best is None or c.distance < best.distance:
                best = Closest(start_s + c.s, c.point, c.distance)
        assert best is not None
        return best

    def sample(self, step_m: float) -> list[Vec3]:
        pts: list[Vec3] = []
        for piece in self.pieces:
            s = piece.sample(step_m)
            pts.extend(s if not pts else s[1:])
        return pts

    def to_dicts(self) -> list[dict]:
        return [p.to_dict() for p in self.pieces]


def max_joint_error(pieces: Sequence[Piece]) -> tuple[float, float]:
    """Largest position gap (m) and heading jump (rad) between consecutive pieces."""
    gap = 0.0
    turn = 0.0
    for a, b in zip(pieces, pieces[1:]):
        gap = max(gap, dist(a.end, b.start))
        ta, tb = a.end_tangent, b.start_tangent
        c = min(1.0, max(-1.0, dot(ta, tb)))
        turn = max(turn, math.atan2(norm(cross(ta, tb)), c))
    return gap, turn


__all__ = ["Arc", "Closest", "Line", "Path", "Piece", "arc_between", "max_joint_error",
           "piece_from_dict"]
