"""The combined trajectory (Sec. 3.4.1): one transition per corner, chosen by leg lengths and
sensor range, chained so that each corner's first leg starts where the previous transition
joined its second leg.

Selection per corner, with t = r/tan(β/2) and (d1γ, d2γ) for dγ = dsensor (Hota & Ghose 2017, with
the erratum in step 7(a)iii fixed: γ2 needs d12 ≥ d2γ and d23 ≥ d1γ):

(a) d12 ≥ t and d23 ≥ t: simple if ds ≤ dsensor; γ1 if d23 ≥ d2γ; γ2 if d12 ≥ d2γ and
    d23 ≥ d1γ; else loop.
(b) d12 < t ≤ d23: γ1 if d12 ≥ d1γ and d23 ≥ d2γ; γ1 with dγ = min(dmax(d12), dsensor) if
    it fits; loop.
(c) d23 < t ≤ d12: γ2 if d12 ≥ d2γ and d23 ≥ d1γ; γ2 with dγ = min(dmax(d23), dsensor) if
    it fits; loop.
(d) both < t: loop.

Collinear corners fly straight through; 180° reversals take the non-planar loop (case 3(b)).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from itertools import chain

from companion.errors import InfeasibleError, InputError
from companion.geometry.pieces import Line, Path, Piece
from companion.geometry.vec import Vec3, dist, vec
from companion.planning.transitions import (
    Corner,
    Kind,
    Transition,
    d_gamma_for_lead,
    gamma1,
    gamma2,
    planar_loop,
    simple,
    straight,
)
from companion.planning.vehicle import Vehicle

#: Straight pieces shorter than this (metres) are dropped: the transitions join there exactly.
MIN_LINE_M = 1e-9


def nonplanar_loop(corner: Corner, s1_rad: float | None = None) -> Transition | None:
    """Sec. 3.3, case 3(b): the loop on three planes, every turn of radius rv.

    ``s1_rad`` fixes the first plane (Eqs. 23–25); None takes the shortest over a sweep of s1.
    None when no loop exists (at that s1).
    """
    from companion.planning import loops3d

    w2, q1, q2, r = corner.w2, corner.q1, corner.q2, corner.rv_m
    loop = (loops3d.nonplanar_loop(w2, q1, q2, r) if s1_rad is None
            else loops3d.nonplanar_loop_at(w2, q1, q2, r, s1_rad))
    if loop is None:
        return None
    return Transition(Kind.LOOP, corner, tuple(loop.arcs), 0.0, 0.0, r, 0.0, planar=False)


def loop(corner: Corner) -> Transition | None:
    """The loop for this corner: planar where the corner has a plane, else non-planar."""
    return planar_loop(corner) if corner.u is not None else nonplanar_loop(corner)


def _fitting(tr: Transition | None) -> Transition | None:
    return tr if tr is not None and tr.fits() else None


def _short_leg_d_gamma(lead_m: float, corner: Corner, sensor_range_m: float) -> float:
    """Steps 7(b)/7(c): the largest dγ whose short-leg lead fits, dmax(L), never beyond the
    sensor range (a γ-trajectory farther than dsensor would not see the waypoint)."""
    return min(d_gamma_for_lead(lead_m, corner.gamma_radius_m), sensor_range_m)


def select(corner: Corner, sensor_range_m: float) -> Transition | None:
    """Steps 7(a)–(d) of Sec. 3.4.1 for one corner; None if nothing is feasible. The choice is
    the paper's (made on the corner without a neck or a sustained-turn radius); a γ is then
    built flyable where the corner is (:func:`~companion.planning.transitions.gamma1`)."""
    paper = replace(corner, neck_m=0.0, sustained_turn_fraction=1.0)
    tr = _select_paper(paper, sensor_range_m)
    if tr is None or tr.kind not in (Kind.GAMMA1, Kind.GAMMA2) or paper == corner:
        return tr
    assert tr.d_gamma_m is not None
    return (gamma1 if tr.kind is Kind.GAMMA1 else gamma2)(corner, tr.d_gamma_m)


def _select_paper(corner: Corner, sensor_range_m: float) -> Transition | None:
    if corner.collinear:
        return straight(corner)
    if corner.reversal:
        return nonplanar_loop(corner)
    t, d12, d23 = corner.tangent_m, corner.d12_m, corner.d23_m
    legs = corner.gamma_legs(sensor_range_m)
    if d12 >= t and d23 >= t:
        if corner.ds_m <= sensor_range_m:
            return simple(corner)
        if legs is not None:
            d1, d2 = legs
            if d23 >= d2:
                return gamma1(corner, sensor_range_m)
            if d12 >= d2 and d23 >= d1:
                return gamma2(corner, sensor_range_m)
    elif d12 < t <= d23:
        if legs is not None and d12 >= legs[0] and d23 >= legs[1]:
            return gamma1(corner, sensor_range_m)
        tr = _fitting(gamma1(corner, _short_leg_d_gamma(d12, corner, sensor_range_m)))
        if tr is not None:
            return tr
    elif d23 < t <= d12:
        if legs is not None and d12 >= legs[1] and d23 >= legs[0]:
            return gamma2(corner, sensor_range_m)
        tr = _fitting(gamma2(corner, _short_leg_d_gamma(d23, corner, sensor_range_m)))
        if tr is not None:
            return tr
    return loop(corner)


def forced(kind: Kind) -> Callable[[Corner, float], Transition | None]:
    """A selector that puts ``kind`` at every corner (collinear corners still fly straight)."""
    build: dict[Kind, Callable[[Corner, float], Transition | None]] = {
        Kind.SIMPLE: lambda c, d: simple(c),
        Kind.GAMMA1: gamma1,
        Kind.GAMMA2: gamma2,
        Kind.LOOP: lambda c, d: loop(c),
        Kind.STRAIGHT: lambda c, d: straight(c) if c.collinear else None,
    }
    make = build[kind]

    def selector(corner: Corner, sensor_range_m: float) -> Transition | None:
        if corner.collinear:
            return straight(corner)
        return _fitting(make(corner, sensor_range_m))

    return selector


@dataclass(frozen=True, slots=True)
class Plan:
    """A planned mission: the transitions at every corner and the whole flyable path.

    ``vehicles[i]`` is the vehicle of corner i + 1 (its speed flies the leg into that corner
    and the turn); the last leg is flown by the last one.
    """

    waypoints: tuple[Vec3, ...]
    vehicles: tuple[Vehicle, ...]
    sensor_range_m: float
    transitions: tuple[Transition, ...]
    path: Path
    first_pieces: tuple[int, ...]  #: index in ``path`` where each transition's pieces begin

    def corner_s_m(self, i: int) -> float:
        """Arc length along ``path`` of transition i's closest point to its waypoint (the
        waypoint itself for a straight corner, where no piece of its own begins)."""
        tr, k = self.transitions[i], self.first_pieces[i]
        w2 = tr.corner.w2
        if not tr.pieces:
            return self.path.piece_start_s(k) if k < len(self.path) else self.path.length
        best = min(((p.closest(w2), j) for j, p in enumerate(tr.pieces)),
                   key=lambda cj: cj[0].distance)
        return self.path.piece_start_s(k + best[1]) + best[0].s

    @property
    def vehicle(self) -> Vehicle:
        """The vehicle of the first corner (the only one unless speeds change en route)."""
        return self.vehicles[0]

    @property
    def length_m(self) -> float:
        return self.path.length

    @property
    def flight_time_s(self) -> float:
        """Σ length / airspeed, leg by leg (Sec. 3.4.1: constant va between speed changes)."""
        total = 0.0
        for tr, v in zip(self.transitions, self.vehicles):
            total += (dist(tr.corner.w1, tr.x0) + tr.length_m) / v.airspeed_mps
        last = self.transitions[-1].xf if self.transitions else self.waypoints[0]
        return total + dist(last, self.waypoints[-1]) / self.vehicles[-1].airspeed_mps

    @property
    def kinds(self) -> tuple[Kind, ...]:
        return tuple(t.kind for t in self.transitions)


def validate_waypoints(waypoints: Sequence[Sequence[float]],
                       source: str = "waypoints") -> tuple[Vec3, ...]:
    """Waypoints as float 3-tuples: at least 3, finite, no zero-length leg (else InputError)."""
    try:
        pts = tuple(map(vec, waypoints))
    except (TypeError, ValueError) as e:
        raise InputError(f"each waypoint must be [x, y, z] numbers ({e})", source=source,
                         field="waypoints") from None
    if len(pts) < 3:
        raise InputError(f"at least 3 waypoints are needed, got {len(pts)}", source=source,
                         field="waypoints")
    # each check at a glance first (C-level loops: the per-waypoint ones below were 9 k
    # instructions a waypoint, twice in `companion plan`), then the one at fault
    coordinates = list(chain.from_iterable(pts))
    if not all(map(math.isfinite, coordinates)):
        for i, p in enumerate(pts):
            if not all(math.isfinite(c) for c in p):
                raise InputError(f"non-finite coordinate {list(p)}", source=source,
                                 field=f"waypoints[{i}]")
    # (math.dist scales, so a leg it finds ≥ 1e-150 long has a coordinate step whose square
    # does not underflow: dist() is not 0 there either; below 1e150 no square overflows)
    if not (min(map(math.dist, pts, pts[1:])) >= 1e-150 and
            max(map(abs, coordinates)) < 1e150):
        for i, (a, b) in enumerate(zip(pts, pts[1:])):
            if dist(a, b) == 0.0:
                raise InputError(f"zero-length leg: waypoints {i} and {i + 1} are the same "
                                 "point", source=source, field=f"waypoints[{i + 1}]")
    return pts


def plan(waypoints: Sequence[Sequence[float]], vehicle: Vehicle | Sequence[Vehicle],
         sensor_range_m: float,
         selector: Callable[[Corner, float], Transition | None] = select,
         source: str = "waypoints") -> Plan:
    """Plan the combined trajectory through ``waypoints`` (local metres, z up).

    ``vehicle`` is one vehicle for the whole mission, or one per corner (``len(waypoints) − 2``
    of them) where the airspeed, and so the turn radius, changes along the way.

    Raises :class:`InputError` for bad waypoints or sensor range and
    :class:`InfeasibleError` naming the first corner where ``selector`` finds nothing.
    """
    pts = validate_waypoints(waypoints, source)
    if not (math.isfinite(sensor_range_m) and sensor_range_m >= 0.0):
        raise InputError(f"must be a finite number ≥ 0, got {sensor_range_m}", source=source,
                         field="sensor_range")
    vehicles = (vehicle,) * (len(pts) - 2) if isinstance(vehicle, Vehicle) else tuple(vehicle)
    if len(vehicles) != len(pts) - 2:
        raise InputError(f"{len(vehicles)} vehicles for {len(pts) - 2} corners", source=source,
                         field="vehicle")
    transitions: list[Transition] = []
    first_pieces: list[int] = []
    pieces: list[Piece] = []
    start = pts[0]
    for i in range(1, len(pts) - 1):
        corner = Corner.make(pts[i - 1], pts[i], pts[i + 1], vehicles[i - 1], leg_start=start)
        tr = selector(corner, sensor_range_m)
        if tr is None:
            raise InfeasibleError(
                f"corner {i} (waypoint {list(pts[i])}): no feasible transition "
                f"(legs {corner.d12_m:.1f} m and {corner.d23_m:.1f} m, "
                f"turn radius {corner.radius_m:.1f} m)", corner=i)
        x0 = tr.x0
        if dist(start, x0) > MIN_LINE_M:
            pieces.append(Line(start, x0))
        first_pieces.append(len(pieces))
        pieces.extend(tr.pieces)
        transitions.append(tr)
        start = tr.xf
    if dist(start, pts[-1]) > MIN_LINE_M:
        pieces.append(Line(start, pts[-1]))
    return Plan(pts, vehicles, float(sensor_range_m), tuple(transitions), Path(pieces),
                tuple(first_pieces))
