"""How a planned path becomes NAV items: densified waypoints, or arcs flown by the autopilot's
circle controller (issue 14 item 2).

An arc entered from a straight may be uploaded as a loiter (MAV_CMD_NAV_LOITER_TURNS) instead
of its densified points: a waypoint where the roll-in must begin (``lead_m`` before the arc's
tangent point, acceptance 1 m so that it is reached there, not a look-ahead early), then the
loiter about the arc's centre with the xtrack exit (the next leg starts where the loiter ends)
and fewer turns than the arc, so that ArduPlane's heading test (``isHeadingLinedUp``: the
circle's tangent pointing at the next NAV item within ±10°) ends it rather than the turn count
(which, once the heading has passed that bearing, costs a whole extra circle). The radius is
uploaded in whole metres divided by EAS2TAS² (``AP_L1_Control::loiter_radius`` scales it back
at the altitude), and the centre is moved along the line to the waypoint by the rounding, so
that the circle flown keeps the planned closest approach.

Only horizontal arcs are loitered (ArduPlane circles level, at the loiter's altitude).

Densified points may also be *pre-compensated*: moved sideways (horizontally, along the path's
left normal) by an offset that is a function of the arc length along the path, chosen so that
the flight the models predict follows the plan (:mod:`companion.autopilot.encoding_choice`).
Such points do not lie on the plan; what they are for is that the flight does.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from companion.geometry.pieces import Arc
from companion.geometry.vec import Vec3, axpy, dist, sub, unit

#: an arc is flown as a loiter only when its plane is this close to level (cosine of the tilt)
LEVEL_COS = 0.98
#: the turns asked for, as a fraction of the arc (the heading test ends the loiter)
TURNS_FRACTION = 0.5
#: the acceptance radius (param2, m) of the roll-in waypoint before a loiter
ROLL_IN_ACCEPTANCE_M = 1.0


@dataclass(frozen=True, slots=True)
class LoiterSpan:
    """A planned arc to fly as a loiter: the arc and where it starts along the path (m)."""

    arc: Arc
    s_m: float

    @property
    def end_s_m(self) -> float:
        return self.s_m + self.arc.length


@dataclass(frozen=True, slots=True)
class Waypoint:
    """A NAV_WAYPOINT at ``point``, ``s_m`` along the path; ``acceptance_m`` None: the
    densified points' own param2."""

    point: Vec3
    s_m: float
    acceptance_m: float | None = None


@dataclass(frozen=True, slots=True)
class Loiter:
    """A NAV_LOITER_TURNS (xtrack exit) as uploaded: centre, whole-metre radius, direction
    and turns (in 1/256), for the arc ``span``."""

    center: Vec3
    radius_m: int
    ccw: bool
    turns: float
    span: LoiterSpan

    @property
    def s_m(self) -> float:
        return self.span.end_s_m

    @property
    def params(self) -> tuple[float, float, float, float]:
        """param1..param4 of the MAVLink item."""
        return (self.turns, 0.0, -float(self.radius_m) if self.ccw else float(self.radius_m),
                1.0)


Entry = Waypoint | Loiter


#: (arc length along the path, metres to the left, metres up) samples of one pre-compensated
#: stretch
Stretch = tuple[tuple[float, float, float], ...]


@dataclass(frozen=True, slots=True)
class Encoding:
    """How one run's path is uploaded: the arcs flown as loiters, the roll-in lead before
    each, and the pre-compensated stretches (sideways and vertical offsets of the densified
    points there, interpolated in arc length between a stretch's samples; 0 outside every
    stretch)."""

    spans: tuple[LoiterSpan, ...] = ()
    lead_m: float = 0.0
    stretches: tuple[Stretch, ...] = ()

    def offset_at(self, s_m: float) -> tuple[float, float]:
        """The offset (m, + left; m, + up) of a densified point ``s_m`` along the path."""
        for st in self.stretches:
            if not st[0][0] - 1e-6 <= s_m <= st[-1][0] + 1e-6:
                continue
            for (s0, l0, u0), (s1, l1, u1) in zip(st, st[1:]):
                if s_m <= s1 + 1e-6:
                    if s1 <= s0:
                        return l0, u0
                    f = (s_m - s0) / (s1 - s0)
                    return l0 + (l1 - l0) * f, u0 + (u1 - u0) * f
            return st[-1][1], st[-1][2]
        return 0.0, 0.0

    @property
    def sample_s(self) -> tuple[float, ...]:
        """The arc lengths of every stretch's samples: where points are uploaded."""
        return tuple(sm for st in self.stretches for sm, _, _ in st)

    def covers(self, s_m: float) -> bool:
        """``s_m`` lies in a pre-compensated stretch."""
        return any(st[0][0] - 1e-6 <= s_m <= st[-1][0] + 1e-6 for st in self.stretches)


def loiterable(arc: Arc) -> bool:
    """A level arc: ArduPlane's circle controller can fly it."""
    return abs(arc.normal[2]) >= LEVEL_COS and arc.angle > 0.0


def loiter_for(span: LoiterSpan, target: Vec3 | None, eas2tas: float) -> Loiter:
    """The loiter that flies ``span``'s arc at an EAS2TAS of ``eas2tas``: whole-metre radius,
    the centre moved by the rounding along the line from ``target`` (the waypoint whose
    closest approach the arc makes; None: not moved) so the flown circle keeps it."""
    arc = span.arc
    scale2 = eas2tas * eas2tas
    uploaded = max(1, round(arc.radius / scale2))
    flown = uploaded * scale2
    center = arc.center
    if target is not None:
        away = sub(arc.center, target)
        if math.hypot(away[0], away[1]) > 0.0:
            center = axpy(flown - arc.radius, unit((away[0], away[1], 0.0)), center)
    turns = math.floor(arc.angle * TURNS_FRACTION / (2.0 * math.pi) * 256.0) / 256.0
    return Loiter(center, uploaded, arc.normal[2] > 0.0, turns, span)


def encode(points: Sequence[tuple[Vec3, float]], spans: Sequence[LoiterSpan],
           lead_m: float, eas2tas_at: Callable[[Vec3], float],
           target_of: Callable[[LoiterSpan], Vec3 | None]) -> list[Entry]:
    """The NAV entries for densified ``points`` (point, arc length) with the arcs of ``spans``
    flown as loiters: the points on each such arc (its end included) give way to a roll-in
    waypoint ``lead_m`` before the arc (never behind the entry before it; the points in that
    stretch give way too) and the loiter."""
    out: list[Entry] = []
    todo = sorted(spans, key=lambda sp: sp.s_m)
    k = 0
    for point, s in points:
        while k < len(todo) and s > todo[k].end_s_m + 1e-6:
            k += 1
        if k < len(todo) and todo[k].s_m - lead_m - 1e-6 <= s:
            span = todo[k]
            if not out or not isinstance(out[-1], Loiter) or out[-1].span is not span:
                _roll_in(out, span, lead_m)
                out.append(loiter_for(span, target_of(span), eas2tas_at(span.arc.center)))
            continue
        out.append(Waypoint(point, s))
    return out


def with_extra(points: Sequence[tuple[Vec3, float]], extra_s: Sequence[float],
               point_at: Callable[[float], Vec3]) -> list[tuple[Vec3, float]]:
    """``points`` (point, arc length) with a point at each of ``extra_s`` that has none within
    a millimetre, in order of arc length."""
    have = [s for _, s in points]
    add = [(point_at(s), s) for s in extra_s if all(abs(s - h) > 1e-3 for h in have)]
    return sorted([*points, *add], key=lambda ps: ps[1])


def _roll_in(out: list[Entry], span: LoiterSpan, lead_m: float) -> None:
    """The waypoint where the roll into ``span``'s arc begins: ``lead_m`` back along the
    tangent from the arc's start, but not behind the entry before it."""
    arc = span.arc
    back = lead_m
    if out:
        back = min(back, max(0.0, span.s_m - out[-1].s_m - 1.0))
    start = axpy(-back, arc.start_tangent, arc.start)
    if out and isinstance(out[-1], Waypoint) and dist(out[-1].point, start) < 1e-6:
        return
    out.append(Waypoint(start, span.s_m - back, ROLL_IN_ACCEPTANCE_M))
