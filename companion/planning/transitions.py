"""Transition trajectories at one corner (Hota & Ghose 2017, Sec. 3).

A corner is the triple (w1, w2, w3): the vehicle arrives along q1 = (w2−w1)/|w2−w1| and must
leave along q2 = (w3−w2)/|w3−w2|. Each function here returns a :class:`Transition`: the arcs
that replace the corner, where they leave the first leg (``lead_in_m`` before w2) and join the
second (``lead_out_m`` after w2), and the closest distance of the arcs to w2.

Every construction is solved in the plane of the corner (normal u = q1×q2/|q1×q2|), with that
plane's radius (Eq. 5), and built from :class:`~companion.geometry.pieces.Arc` pieces so that
joints are exact by construction rather than by tolerance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum

from companion.geometry.pieces import Arc, Line, arc_between
from companion.geometry.vec import Vec3, axpy, combo, cross, dist, dot, norm, scale, sub, unit
from companion.planning.vehicle import Vehicle

#: Below this |q1×q2| (sine of the heading change) a corner counts as collinear or a reversal.
COLLINEAR_SIN = 1e-9
#: Legs this close to opposite (sine of the angle between them) fly the exact reversal's loop,
#: which ends on −q1 (a kink of at most this many radians into the second leg): the plane of a
#: near-reversal is ill-conditioned (level legs tilted by the Earth's curvature in a local
#: frame have a near-vertical one, whose loops dive by a turn radius).
NEAR_REVERSAL_SIN = 1e-3


class Kind(str, Enum):
    """The transition kinds of docs/file-formats.md."""

    STRAIGHT = "straight"
    SIMPLE = "simple"
    GAMMA1 = "gamma1"
    GAMMA2 = "gamma2"
    LOOP = "loop"


@dataclass(frozen=True, slots=True)
class Corner:
    """The geometry of one corner, computed once and shared by every transition kind.

    ``w1`` is where the first leg starts as used (the previous transition's join point).
    ``beta_rad`` is the angle between the legs at w2 (Sec. 3.1: β = acos(−q1·q2)); the
    heading change is π − β. ``u`` is None when the legs are collinear or reversed.
    """

    w1: Vec3
    w2: Vec3
    w3: Vec3
    q1: Vec3
    q2: Vec3
    u: Vec3 | None
    beta_rad: float
    d12_m: float
    d23_m: float
    radius_m: float  #: Eq. 5 for the corner's plane; rv when there is no plane
    rv_m: float  #: Eq. 2 (or the vehicle's loop radius), every turn of a non-planar loop here
    #: the straight a γ flies between its arcs while the bank reverses (0: the paper's γ)
    neck_m: float = 0.0
    #: the share of the coordinated turn the airframe keeps in a long turn (1: the paper's)
    sustained_turn_fraction: float = 1.0

    @classmethod
    def make(cls, w1: Vec3, w2: Vec3, w3: Vec3, vehicle: Vehicle,
             leg_start: Vec3 | None = None) -> Corner:
        """The corner at ``w2`` of the legs w1→w2→w3.

        ``leg_start`` is where the first leg starts as used (Sec. 3.4.1: the previous
        transition's join point, somewhere on w1→w2); headings stay those of the original legs,
        so d12 may be 0 when the previous transition joined at w2 itself.
        """
        a, b = sub(w2, w1), sub(w3, w2)
        n12, d23 = norm(a), norm(b)
        if n12 == 0.0 or d23 == 0.0:
            raise ValueError("a corner needs two legs of non-zero length")
        q1, q2 = scale(a, 1.0 / n12), scale(b, 1.0 / d23)
        if leg_start is None:
            leg_start, d12 = w1, n12
        else:
            d12 = max(0.0, dot(sub(w2, leg_start), q1))
        w1 = leg_start
        c = cross(q1, q2)
        s = norm(c)
        beta = math.atan2(s, -dot(q1, q2))  # consistent with |q1×q2| near 0 and π
        if s <= COLLINEAR_SIN or (s <= NEAR_REVERSAL_SIN and dot(q1, q2) < 0.0):
            if dot(q1, q2) < 0.0:
                q2, beta = scale(q1, -1.0), 0.0
            return cls(w1, w2, w3, q1, q2, None, beta, d12, d23, vehicle.loop_rv_m,
                       vehicle.loop_rv_m,
                       vehicle.neck_m, vehicle.sustained_turn_fraction)
        u = scale(c, 1.0 / s)
        return cls(w1, w2, w3, q1, q2, u, beta, d12, d23, vehicle.radius_for_normal(u),
                   vehicle.loop_rv_m, vehicle.neck_m, vehicle.sustained_turn_fraction)

    @property
    def collinear(self) -> bool:
        """The legs go straight on: no turn is needed."""
        return self.u is None and dot(self.q1, self.q2) > 0.0

    @property
    def reversal(self) -> bool:
        """The second leg flies back along the first: only a non-planar loop turns here."""
        return self.u is None and dot(self.q1, self.q2) < 0.0

    @property
    def tangent_m(self) -> float:
        """Sec. 3.1: t = r / tan(β/2), how far from w2 the simple turn leaves and joins."""
        return self.radius_m / math.tan(self.beta_rad / 2.0)

    @property
    def ds_m(self) -> float:
        """Eq. 11: closest distance of the simple trajectory to w2, r(1/sin(β/2) − 1)."""
        return self.radius_m * (1.0 / math.sin(self.beta_rad / 2.0) - 1.0)

    @property
    def gamma_radius_m(self) -> float:
        """The radius of a γ's arcs: the corner's, over the share of the coordinated turn the
        airframe keeps in a sustained turn (1 for the paper's vehicle). A γ's first arc turns
        through 180° and more, long enough for the slip to build (``flight_model.Airframe``
        ``turn_efficiency``); the simple turn's arc is short and keeps the corner's radius."""
        return self.radius_m / self.sustained_turn_fraction

    def gamma_legs(self, d_gamma_m: float) -> tuple[float, float] | None:
        """Eqs. 14 and 19: (d1, d2) of the γ1-trajectory passing ``d_gamma_m`` from w2.

        γ1 leaves the first leg d1 before w2 and joins the second d2 after it (γ2 swaps them).
        None when no γ-trajectory with that distance exists (dγ ≤ 0, dγ > ds at the γ's radius
        :attr:`gamma_radius_m`, or no plane).
        """
        if self.u is None:
            return None
        r = self.gamma_radius_m
        if not 0.0 < d_gamma_m <= r * (1.0 / math.sin(self.beta_rad / 2.0) - 1.0):
            return None
        big_d = d_gamma_m + r
        beta1 = math.asin(r / big_d)
        d1 = math.sqrt(d_gamma_m * d_gamma_m + 2.0 * r * d_gamma_m)
        c = (big_d * math.sin(self.beta_rad - beta1) + r) / (2.0 * r)
        if not -1.0 <= c <= 1.0:
            return None
        theta = math.acos(c)
        d2 = big_d * math.cos(self.beta_rad - beta1) + 2.0 * r * math.sin(theta)
        return d1, d2


def d_gamma_for_lead(lead_m: float, radius_m: float) -> float:
    """dmax(L) = √(L² + r²) − r: the dγ whose γ lead d1 equals ``lead_m`` (inverse of Eq. 14)."""
    return math.sqrt(lead_m * lead_m + radius_m * radius_m) - radius_m


@dataclass(frozen=True, slots=True)
class Transition:
    """The arcs that replace one corner.

    The path leaves the first leg at ``x0`` (``lead_in_m`` before w2 along q1), flies
    ``pieces`` and joins the second leg at ``xf`` (``lead_out_m`` after w2 along q2). For loops
    both leads are 0 and x0 = xf = w2. ``closest_m`` is the distance from w2 to the arcs: ds
    (Eq. 11) for simple, dγ for γ, 0 for loops; the property tests hold the arcs to it.
    """

    kind: Kind
    corner: Corner
    pieces: tuple[Arc | Line, ...]  #: arcs; a flyable γ has a straight (its neck) between two
    lead_in_m: float
    lead_out_m: float
    radius_m: float
    closest_m: float
    d_gamma_m: float | None = None
    planar: bool = True

    @property
    def x0(self) -> Vec3:
        return axpy(-self.lead_in_m, self.corner.q1, self.corner.w2)

    @property
    def xf(self) -> Vec3:
        return axpy(self.lead_out_m, self.corner.q2, self.corner.w2)

    @property
    def length_m(self) -> float:
        return sum(p.length for p in self.pieces)

    def fits(self) -> bool:
        """The leads fit on the legs as they are: the transition is flyable here."""
        tol = 1e-9 * max(1.0, self.corner.d12_m, self.corner.d23_m)
        return (self.lead_in_m <= self.corner.d12_m + tol
                and self.lead_out_m <= self.corner.d23_m + tol)


def straight(corner: Corner) -> Transition:
    """Collinear legs: no arc; the path flies straight through w2 (distance 0)."""
    return Transition(Kind.STRAIGHT, corner, (), 0.0, 0.0, corner.radius_m, 0.0)


def simple(corner: Corner) -> Transition | None:
    """Sec. 3.1: one arc tangent to both legs, t = r/tan(β/2) from w2 on each.

    Centre O = X0 + r(u×q1); the arc turns counter-clockwise about u through π − β.
    None when the corner has no plane (collinear or reversed legs).
    """
    u = corner.u
    if u is None:
        return None
    r, t = corner.radius_m, corner.tangent_m
    x0 = axpy(-t, corner.q1, corner.w2)
    center = axpy(r, cross(u, corner.q1), x0)
    arc = Arc(center, u, r, x0, math.pi - corner.beta_rad)
    return Transition(Kind.SIMPLE, corner, (arc,), t, t, r, corner.ds_m)


def _gamma_arcs(w2: Vec3, q1: Vec3, q2: Vec3, u: Vec3, r: float, d1: float,
                d2: float) -> tuple[Arc, Arc]:
    """The two arcs of a γ1-trajectory (Sec. 3.2) leaving at d1 before w2, joining at d2 after.

    O1 = X0 + r(u×q1), O2 = Xf − r(u×q2); arc 1 turns counter-clockwise about u, arc 2
    clockwise, and they touch at (O1 + O2)/2.
    """
    x0 = axpy(-d1, q1, w2)
    xf = axpy(d2, q2, w2)
    o1 = axpy(r, cross(u, q1), x0)
    o2 = axpy(-r, cross(u, q2), xf)
    touch = combo((0.0, 0.0, 0.0), 0.5, o1, 0.5, o2)
    return (arc_between(o1, u, r, x0, touch),
            arc_between(o2, scale(u, -1.0), r, touch, xf))


#: Angles at which the neck γ's equation is sampled for a sign change before bisection.
_NECK_SCAN = 720


def _neck_arcs(w2: Vec3, q1: Vec3, q2: Vec3, u: Vec3, r: float, d1: float, neck_m: float,
               theta_paper: float) -> tuple[Arc, Line, Arc] | None:
    """A γ1 whose first arc is the paper's (leaving d1 before w2, so it passes w2 at dγ) but
    ends earlier by the angle a straight of ``neck_m`` between the arcs needs.

    In the corner's plane (x along q1, y along u×q1, w2 at the origin) arc 1 turns
    counter-clockwise about O1 = (−d1, r) through θ; the neck runs ``neck_m`` along the heading
    θ; arc 2 turns clockwise about O2 = end of the neck + r(sin θ, −cos θ) and must be tangent
    to the second leg, ``O2·n2 = −r`` with n2 the left normal of q2. That equation in θ is
    solved by a scan for sign changes and bisection; of its roots the one nearest the paper's
    θ (``theta_paper``, the neckless solution) is taken. None when there is none, or the
    second leg would be joined before w2."""
    e2 = cross(u, q1)
    alpha = math.atan2(dot(q2, e2), dot(q2, q1))  # heading change, in (0, π)
    n2 = (-math.sin(alpha), math.cos(alpha))

    def centre2(theta: float) -> tuple[float, float]:
        s, c = math.sin(theta), math.cos(theta)
        px, py = -d1 + r * s + neck_m * c, r - r * c + neck_m * s
        return px + r * s, py - r * c

    def f(theta: float) -> float:
        ox, oy = centre2(theta)
        return ox * n2[0] + oy * n2[1] + r

    roots = []
    step = 2.0 * math.pi / _NECK_SCAN
    a, fa = 1e-9, f(1e-9)
    for k in range(1, _NECK_SCAN + 1):
        b = k * step
        fb = f(b)
        if fa == 0.0 or fa * fb < 0.0:
            lo, hi, flo = a, b, fa
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                fm = f(mid)
                if flo * fm <= 0.0:
                    hi = mid
                else:
                    lo, flo = mid, fm
            roots.append(0.5 * (lo + hi))
        a, fa = b, fb
    if not roots:
        return None
    theta = min(roots, key=lambda t: abs(t - theta_paper))
    ox, oy = centre2(theta)
    d2 = ox * math.cos(alpha) + oy * math.sin(alpha)
    if d2 < 0.0:
        return None

    def at(x: float, y: float) -> Vec3:
        return combo(w2, x, q1, y, e2)

    s, c = math.sin(theta), math.cos(theta)
    x0 = at(-d1, 0.0)
    p0 = at(-d1 + r * s, r - r * c)
    p1 = at(-d1 + r * s + neck_m * c, r - r * c + neck_m * s)
    o1, o2 = at(-d1, r), at(ox, oy)
    xf = at(ox + r * n2[0], oy + r * n2[1])
    return (arc_between(o1, u, r, x0, p0), Line(p0, p1),
            arc_between(o2, scale(u, -1.0), r, p1, xf))


def _gamma1_pieces(corner: Corner, q1: Vec3, q2: Vec3, u: Vec3, d_gamma_m: float,
                   d1: float, d2: float) -> tuple[Arc | Line, ...]:
    """The γ1 pieces on the legs q1 → q2: with the corner's neck between the arcs when it
    has one that keeps the closest approach to w2 at dγ; otherwise the paper's two arcs."""
    r = corner.gamma_radius_m
    arcs = _gamma_arcs(corner.w2, q1, q2, u, r, d1, d2)
    if corner.neck_m <= 0.0:
        return arcs
    necked = _neck_arcs(corner.w2, q1, q2, u, r, d1, corner.neck_m, arcs[0].angle)
    if necked is None:
        return arcs
    nearest = min(p.closest(corner.w2).distance for p in necked)
    return necked if abs(nearest - d_gamma_m) <= 1e-6 * max(1.0, d_gamma_m) else arcs


def _gamma(corner: Corner, d_gamma_m: float, kind: Kind) -> Transition | None:
    """The γ of ``kind`` passing ``d_gamma_m`` from w2. A flyable corner tries, in order, the
    arcs at the sustained-turn radius, then at the corner's own radius, each with its neck and
    then without, and keeps the first that exists and fits the legs (else the paper's γ,
    which the caller checks): the flyable γ never turns a corner the paper's γ flies into
    another kind."""
    tr = _gamma_shaped(corner, d_gamma_m, kind)
    if (tr is None or not tr.fits()) and corner.sustained_turn_fraction != 1.0:
        return _gamma(replace(corner, sustained_turn_fraction=1.0), d_gamma_m, kind)
    return tr


def _gamma_shaped(corner: Corner, d_gamma_m: float, kind: Kind) -> Transition | None:
    legs = corner.gamma_legs(d_gamma_m)
    if legs is None:
        return None
    d1, d2 = legs
    u = corner.u
    assert u is not None
    r = corner.gamma_radius_m
    if kind is Kind.GAMMA1:
        pieces = _gamma1_pieces(corner, corner.q1, corner.q2, u, d_gamma_m, d1, d2)
    else:
        back = _gamma1_pieces(corner, scale(corner.q2, -1.0), scale(corner.q1, -1.0),
                              scale(u, -1.0), d_gamma_m, d1, d2)
        pieces = tuple(p.reversed() for p in reversed(back))
    if len(pieces) == 2:  # the paper's arcs: its leads exactly
        lead_in, lead_out = (d1, d2) if kind is Kind.GAMMA1 else (d2, d1)
    else:
        lead_in = dot(sub(corner.w2, pieces[0].start), corner.q1)
        lead_out = dot(sub(pieces[-1].end, corner.w2), corner.q2)
    tr = Transition(kind, corner, pieces, lead_in, lead_out, r, d_gamma_m, d_gamma_m)
    if len(pieces) == 3 and not tr.fits():  # the neck makes it too long for the legs here
        return _gamma_shaped(replace(corner, neck_m=0.0), d_gamma_m, kind)
    return tr


def gamma1(corner: Corner, d_gamma_m: float) -> Transition | None:
    """Sec. 3.2, γ1: passes ``d_gamma_m`` from w2, leaving at d1 (Eq. 14), joining at d2 (Eq. 19).

    None when no γ-trajectory with that dγ exists at this corner. Leg lengths are not checked
    here: see :meth:`Transition.fits`.
    """
    return _gamma(corner, d_gamma_m, Kind.GAMMA1)


def gamma2(corner: Corner, d_gamma_m: float) -> Transition | None:
    """Sec. 3.2, γ2: γ1 built on the reversed corner (w3, w2, w1) and flown backwards.

    It leaves the first leg d2 before w2 and joins the second d1 after it; same length as γ1.
    """
    return _gamma(corner, d_gamma_m, Kind.GAMMA2)


def _loop_family(w2: Vec3, q1: Vec3, q2: Vec3, n: Vec3, r: float) -> list[tuple[Arc, Arc, Arc]]:
    """Planar loops (case 3(a)) whose first and third turns are counter-clockwise about ``n``.

    Circle 1 is tangent to q1 at w2, circle 3 tangent to q2 at w2, both turning about n;
    circle 2, turning the other way, touches both. Its centre lies on the bisector of the
    centres, which passes through w2, so θ1 = θ3. Both positions of circle 2 are returned.
    """
    c1 = axpy(r, cross(n, q1), w2)
    c3 = axpy(r, cross(n, q2), w2)
    mid = combo((0.0, 0.0, 0.0), 0.5, c1, 0.5, c3)
    half = 0.5 * dist(c1, c3)
    along = unit(cross(n, sub(c3, c1)))
    offset = math.sqrt(max(0.0, 4.0 * r * r - half * half))
    back = scale(n, -1.0)
    loops = []
    for sign in (1.0, -1.0):
        c2 = axpy(sign * offset, along, mid)
        t1 = combo((0.0, 0.0, 0.0), 0.5, c1, 0.5, c2)
        t2 = combo((0.0, 0.0, 0.0), 0.5, c2, 0.5, c3)
        loops.append((arc_between(c1, n, r, w2, t1), arc_between(c2, back, r, t1, t2),
                      arc_between(c3, n, r, t2, w2)))
    return loops


def planar_loop(corner: Corner) -> Transition | None:
    """Sec. 3.3, case 3(a): three turns in the corner's plane, from w2 heading q1 back to w2
    heading q2, so both legs are flown completely. Both families (first turn toward the inside
    of the corner, or away from it) are built; the shorter wins. None without a plane."""
    u = corner.u
    if u is None:
        return None
    r = corner.radius_m
    candidates = (_loop_family(corner.w2, corner.q1, corner.q2, u, r)
                  + _loop_family(corner.w2, corner.q1, corner.q2, scale(u, -1.0), r))
    best = min(candidates, key=lambda arcs: sum(a.length for a in arcs))
    return Transition(Kind.LOOP, corner, best, 0.0, 0.0, r, 0.0)
