"""Densification: a path of lines and arcs as the fewest waypoints an autopilot can fly.

Lines give only their end; an arc of radius r through θ is split into n equal angles, and the
chord of each part departs from the arc by its sagitta ``r(1 − cos(θ/2n))``. For a tolerance
the fewest parts are ``n = ⌈θ / (2·acos(1 − tol/r))⌉`` (one part when tol ≥ r). When an item
budget is smaller than that, parts are handed out one at a time to the arc whose sagitta is
then the worst, which minimises the worst sagitta for that many items (each arc's sagitta falls
as its parts grow, so the greedy choice is optimal).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion.geometry.pieces import Arc, Piece
from companion.geometry.vec import Vec3, cross, dist, dot, norm, sub


@dataclass(frozen=True, slots=True)
class DensePoint:
    """One waypoint: where it is, how far along the path (m), which piece it ends a part of,
    and how far the polyline turns there (rad, between the chords in and out; 0 at the end)."""

    point: Vec3
    s_m: float
    piece: int
    turn_rad: float = 0.0


@dataclass(frozen=True, slots=True)
class Densified:
    """The points after the path's start (the last one is the path's end)."""

    points: tuple[DensePoint, ...]
    max_sagitta_m: float  #: the worst chord error of the result
    tolerance_m: float
    budget_limited: bool  #: the budget forced a worse chord error than the tolerance

    @property
    def message(self) -> str:
        if not self.budget_limited:
            return (f"{len(self.points)} points, chord error ≤ {self.max_sagitta_m:.2f} m "
                    f"(tolerance {self.tolerance_m:g} m)")
        return (f"{len(self.points)} points: the item budget raised the worst chord error to "
                f"{self.max_sagitta_m:.2f} m (tolerance {self.tolerance_m:g} m)")


#: The most one densified part of an arc may turn.
MAX_PART_RAD = math.pi / 2.0


def sagitta_m(radius_m: float, angle_rad: float, parts: int) -> float:
    """Chord error of an arc split into ``parts`` equal angles."""
    return radius_m * (1.0 - math.cos(angle_rad / (2.0 * parts)))


def parts_for(radius_m: float, angle_rad: float, tolerance_m: float,
              max_chord_m: float | None = None) -> int:
    """Fewest equal parts of an arc with sagitta ≤ ``tolerance_m`` (and chords ≤
    ``max_chord_m``)."""
    if angle_rad <= 0.0:
        return 1
    step = MAX_PART_RAD
    if tolerance_m < radius_m:
        step = min(step, 2.0 * math.acos(1.0 - tolerance_m / radius_m))
    if max_chord_m is not None:
        step = min(step, 2.0 * math.asin(min(1.0, max_chord_m / (2.0 * radius_m))))
    # the tiny slack keeps an exact fit (θ a whole multiple of the step) at that multiple
    return max(1, math.ceil(angle_rad / step * (1.0 - 1e-12)))


def densify(pieces: Sequence[Piece], tolerance_m: float = 2.0, budget: int | None = None,
            max_chord_m: float | None = None) -> Densified:
    """Waypoints along ``pieces`` within ``tolerance_m`` of chord error, at most ``budget``
    of them (after the start), with chords no longer than ``max_chord_m`` if given."""
    if not tolerance_m > 0.0:  # math.inf: no chord-error limit (max_chord_m alone decides)
        raise ValueError(f"chord tolerance must be a positive number, got {tolerance_m}")
    if max_chord_m is not None and not (math.isfinite(max_chord_m) and max_chord_m > 0.0):
        raise ValueError(f"max chord must be a positive number, got {max_chord_m}")
    parts = [parts_for(p.radius, p.angle, tolerance_m, max_chord_m) if isinstance(p, Arc) else 1
             for p in pieces]
    limited = False
    if budget is not None:
        least = sum(parts_for(p.radius, p.angle, math.inf) if isinstance(p, Arc) else 1
                    for p in pieces)
        if budget < least:
            raise ValueError(f"an item budget of {budget} cannot hold these pieces: they need "
                             f"{least} points at least (one per line, one per 90° of arc)")
        if sum(parts) > budget:
            parts = _spread(pieces, budget)
            limited = True
    raw: list[tuple[Vec3, float, int]] = []
    worst = 0.0
    s0 = 0.0
    for i, (piece, n) in enumerate(zip(pieces, parts)):
        if isinstance(piece, Arc):
            worst = max(worst, sagitta_m(piece.radius, piece.angle, n))
            for k in range(1, n):
                raw.append((piece.point_at_angle(piece.angle * k / n), s0 + piece.length * k / n,
                            i))
        raw.append((piece.end, s0 + piece.length, i))
        s0 += piece.length
    turns = _turns([pieces[0].start, *(p for p, _, _ in raw)]) if raw else []
    points = tuple(DensePoint(p, s, i, t) for (p, s, i), t in zip(raw, turns))
    limited = limited and worst > tolerance_m
    return Densified(points, worst, tolerance_m, limited)


#: Points closer than this (metres) to the one before are the same place: no turn of their own.
SAME_POINT_M = 1e-9


def _turns(poly: list[Vec3]) -> list[float]:
    """The heading change (rad) of the polyline at each of ``poly[1:]``, between the chords to
    the nearest distinct points before and after; 0 at the end and at repeated points."""
    turns = []
    prev = poly[0]
    last = len(poly) - 1
    for j in range(1, last + 1):
        b = poly[j]
        k = j + 1
        while k <= last and dist(poly[k], b) <= SAME_POINT_M:
            k += 1
        if k > last or dist(b, prev) <= SAME_POINT_M:
            turns.append(0.0)
            continue
        u, v = sub(b, prev), sub(poly[k], b)
        turns.append(math.atan2(norm(cross(u, v)), dot(u, v)))
        prev = b
    return turns


def _spread(pieces: Sequence[Piece], budget: int) -> list[int]:
    """Parts per piece (lines 1) within ``budget`` minimising the worst arc sagitta."""
    parts = [parts_for(p.radius, p.angle, math.inf) if isinstance(p, Arc) else 1
             for p in pieces]
    heap = [(-sagitta_m(p.radius, p.angle, parts[i]), i) for i, p in enumerate(pieces)
            if isinstance(p, Arc) and p.angle > 0.0]
    heapq.heapify(heap)
    for _ in range(budget - sum(parts)):
        if not heap:
            break
        _, i = heapq.heappop(heap)
        parts[i] += 1
        arc = pieces[i]
        assert isinstance(arc, Arc)
        heapq.heappush(heap, (-sagitta_m(arc.radius, arc.angle, parts[i]), i))
    return parts
