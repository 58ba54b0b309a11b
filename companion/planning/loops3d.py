"""The non-planar loop trajectory of Sec. 3.3, case 3(b): three turns of radius rv on three planes.

The loop leaves ``w2`` with heading ``e1`` and comes back to ``w2`` with heading ``e2``, so both
legs are flown completely and the waypoint is overflown. The first plane is chosen by ``s1``
(Eqs. 23–25); the first circle (Eqs. 26–29) turns θ1 to ``P1``, the middle circle (Eqs. 37–39)
turns θ2 ∈ (π, 2π) to ``P2``, and the third circle (Eqs. 30–36, the same construction for ``e2``
with ``s3``, flown backwards from ``w2``) turns θ3 = θ1 back to ``w2``.

Solving Eq. 39. For a given s1 the unknowns are θ1, θ3 and s3 against the three components of
``O2 = P1 + r·y12 = P2 + r·y23``. The paper's congruent quadrilaterals (Fig. 5b) give θ1 = θ3,
and the same argument gives a second fact that makes the solve cheap: the triangles
``O1 w2 P3`` and ``O3 w2 P3`` are congruent, so ``y1`` and ``y3`` make the same angle with the
line ``w2 P3 ∥ u1 × u3`` where planes I and III meet, i.e. ``(u1 × u3)·(y1 − y3) = 0``, which
simplifies (with ``y = e × u``) to

    u3·e1 + u1·e2 = 0,

linear in (cos s3, sin s3): s3 has a closed form with at most two values. For each, the
middle circle of radius r through ``(P1, e12)`` and ``(P2, e23)`` needs the chord
``d = P2 − P1`` to satisfy ``|d|² = 2r²(1 − e12·e23)``; that is a trigonometric polynomial of
degree 2 in θ (so at most four roots), which is sampled exactly from five values, scanned and
refined by Newton. Every candidate is then checked against the full Eq. 39 and polished by
Gauss–Newton on (θ, s3) until the two estimates of ``O2`` agree within ``RESIDUAL_M``.

An exact 180° reversal (e2 = −e1) makes the s3 condition vacuous; there the loop is the planar
60°/300°/60° loop in the plane with normal u1 (θ1 = θ3 = π/3, θ2 = 5π/3), which the numerical
solve of the full system also finds. Near reversals go through the general solve. (Equal
headings, e2 = e1, take the same branch and get one full circle cut 60°/240°/60°.)

At a corner with a plane, the s1 whose first plane is the corner's (u1 = ±n) gives the planar
loop of case 3(a) at the same radius: the planar loop is one member of this family.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from companion.geometry.pieces import Arc
from companion.geometry.vec import Vec3, add, axpy, combo, cross, dot, norm, scale, sub

TWO_PI = 2.0 * math.pi

#: Largest accepted disagreement (metres) between the two estimates of the middle centre, Eq. 39.
RESIDUAL_M = 1e-9

#: Headings whose horizontal part is below this use the x axis as the plane reference (Eq. 23).
VERTICAL_H = 1e-12

#: Roots whose Eq. 39 residual exceeds this fraction of r are not polished (spurious branches).
GUESS_RESIDUAL = 1e-3

#: Below this |e1 − (e1·e2)e2| the headings count as parallel: an exact reversal (or the same).
PARALLEL_RHO = 1e-12

#: Smallest |e12 × e23| accepted: u2 (Eq. 37) comes from this cross product, and nearer to
#: θ2 = π or 2π rounding tilts it off e12 and e23 and kinks the joints. Only headings within
#: about 1e-6 rad of each other (a straight-through corner, which needs no loop) lose their
#: loops to it; exactly equal headings get the full circle of the exact-reversal branch.
MIN_SIN_MIDDLE = 1e-6

#: Default number of s1 values (evenly spaced over [−π, π)) tried when s1 is not given.
DEFAULT_S1_SAMPLES = 16

_SCAN = 64  # samples of the θ polynomial over [0, 2π)
_STEP = TWO_PI / _SCAN
_SCAN_COS = [(math.cos(TWO_PI * k / _SCAN), math.sin(TWO_PI * k / _SCAN),
              math.cos(2.0 * TWO_PI * k / _SCAN), math.sin(2.0 * TWO_PI * k / _SCAN))
             for k in range(_SCAN + 1)]


@dataclass(frozen=True, slots=True)
class NonplanarLoop:
    """A solved non-planar loop (Sec. 3.3, case 3(b)).

    ``arcs`` are flown in order: the first turns counter-clockwise about −u1 from w2 through
    θ1, the middle about u2 through θ2, the third about −u3 through θ3 back to w2.
    """

    arcs: tuple[Arc, Arc, Arc]
    s1_rad: float  #: first-plane parameter of Eqs. 23–25
    s3_rad: float  #: third-plane parameter of Eqs. 30–32 (the paper's "s2")
    theta1_rad: float
    theta2_rad: float  #: in (π, 2π)
    theta3_rad: float  #: equal to θ1
    residual_m: float  #: |O2 from P1 − O2 from P2| of Eq. 39

    @property
    def radius_m(self) -> float:
        return self.arcs[0].radius

    @property
    def length_m(self) -> float:
        """``r(θ1 + θ2 + θ3)``."""
        return self.radius_m * (self.theta1_rad + self.theta2_rad + self.theta3_rad)

    @property
    def pieces(self) -> tuple[Arc, Arc, Arc]:
        return self.arcs


def plane_frame(e: Vec3) -> tuple[Vec3, Vec3]:
    """``(a, b)`` with ``u(s) = cos s·a + sin s·b`` the plane normal of Eqs. 23–25 (30–32).

    ``a = [ex·ez/h, ey·ez/h, −h]``, ``b = [−ey/h, ex/h, 0]`` with ``h = √(ex² + ey²)``;
    ``(a, b, e)`` is a right-handed orthonormal frame. For a vertical ``e`` (h = 0) the x axis
    is the reference: ``a = x``, ``b = e × a``.
    """
    ex, ey, ez = e
    h = math.hypot(ex, ey)
    if h < VERTICAL_H:
        return (1.0, 0.0, 0.0), (0.0, 1.0 if ez >= 0.0 else -1.0, 0.0)
    return (ex * ez / h, ey * ez / h, -h), (-ey / h, ex / h, 0.0)


def plane_normal(e: Vec3, s_rad: float) -> Vec3:
    """Eqs. 23–25: the unit normal ``u(s)`` of a manoeuvre plane containing the heading ``e``."""
    a, b = plane_frame(e)
    return combo((0.0, 0.0, 0.0), math.cos(s_rad), a, math.sin(s_rad), b)


def _unit_heading(e: Sequence[float], name: str) -> Vec3:
    try:
        x, y, z = (float(c) for c in e)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 3-vector, got {e!r}") from exc
    n = math.sqrt(x * x + y * y + z * z)
    if not (math.isfinite(n) and n > 0.0):
        raise ValueError(f"{name} must be a finite non-zero vector, got {e!r}")
    return (x / n, y / n, z / n)


class _Problem:
    """One (e1, e2, r): the fixed data of Eqs. 23–39 and the residual of Eq. 39.

    Positions are relative to w2, so the solve is as accurate far from the origin as near it.
    """

    __slots__ = ("e1", "e2", "r", "a1", "b1", "a3", "b3", "alpha", "beta", "rho")

    def __init__(self, e1: Vec3, e2: Vec3, r: float) -> None:
        self.e1, self.e2, self.r = e1, e2, r
        self.a1, self.b1 = plane_frame(e1)
        self.a3, self.b3 = plane_frame(e2)
        # u3·e1 = α cos s3 + β sin s3
        self.alpha, self.beta = dot(self.a3, e1), dot(self.b3, e1)
        self.rho = math.hypot(self.alpha, self.beta)

    def u1(self, s1: float) -> Vec3:
        return combo((0.0, 0.0, 0.0), math.cos(s1), self.a1, math.sin(s1), self.b1)

    def u3(self, s3: float) -> Vec3:
        return combo((0.0, 0.0, 0.0), math.cos(s3), self.a3, math.sin(s3), self.b3)

    def s3_candidates(self, u1: Vec3) -> list[float]:
        """The s3 with ``u3·e1 + u1·e2 = 0`` (the congruence of Fig. 5b), at most two."""
        if self.rho < PARALLEL_RHO:  # e2 = ±e1: plane III is plane I
            return [math.atan2(dot(u1, self.b3), dot(u1, self.a3))]
        c = -dot(u1, self.e2) / self.rho
        if c > 1.0 or c < -1.0:
            return []
        phi = math.atan2(self.beta, self.alpha)
        delta = math.acos(c)
        return [phi + delta, phi - delta] if delta > 0.0 else [phi]

    def ends(self, y1: Vec3, y3: Vec3, theta: float) -> tuple[Vec3, Vec3, Vec3, Vec3]:
        """``P1 − w2, e12`` (Eqs. 28–29) and ``P2 − w2, e23`` (Eqs. 35–36), θ1 = θ3 = θ."""
        r, e1, e2 = self.r, self.e1, self.e2
        c, s = math.cos(theta), math.sin(theta)
        k = 1.0 - c
        p1 = (r * (e1[0] * s + y1[0] * k), r * (e1[1] * s + y1[1] * k),
              r * (e1[2] * s + y1[2] * k))
        e12 = (y1[0] * s + e1[0] * c, y1[1] * s + e1[1] * c, y1[2] * s + e1[2] * c)
        p2 = (r * (y3[0] * k - e2[0] * s), r * (y3[1] * k - e2[1] * s),
              r * (y3[2] * k - e2[2] * s))
        e23 = (e2[0] * c - y3[0] * s, e2[1] * c - y3[1] * s, e2[2] * c - y3[2] * s)
        return p1, e12, p2, e23

    def chord_gap(self, y1: Vec3, y3: Vec3, theta: float) -> float:
        """``(|d|² − 2r²(1 − e12·e23)) / r²``: zero where a circle of radius r fits."""
        p1, e12, p2, e23 = self.ends(y1, y3, theta)
        d = sub(p2, p1)
        return dot(d, d) / (self.r * self.r) - 2.0 * (1.0 - dot(e12, e23))

    def middle(self, y1: Vec3, y3: Vec3,
               theta: float) -> tuple[Vec3, Vec3, Vec3, Vec3, Vec3] | None:
        """Eqs. 37–39: ``(u2, O2 from P1, O2 from P2, P1, P2)``, None when e12 ∥ e23."""
        p1, e12, p2, e23 = self.ends(y1, y3, theta)
        c = cross(e12, e23)
        n = norm(c)
        if n < MIN_SIN_MIDDLE:
            return None
        u2 = (-c[0] / n, -c[1] / n, -c[2] / n)
        r = self.r
        return u2, axpy(r, cross(u2, e12), p1), axpy(r, cross(u2, e23), p2), p1, p2

    def residual(self, y1: Vec3, s3: float, theta: float) -> Vec3 | None:
        """Eq. 39: ``P1 + r·y12 − (P2 + r·y23)`` (metres), None where u2 is undefined."""
        y3 = cross(self.e2, self.u3(s3))
        m = self.middle(y1, y3, theta)
        return None if m is None else sub(m[1], m[2])


def _trig2_coefficients(f: Callable[[float], float]) -> tuple[float, float, float, float, float]:
    """Exact coefficients of ``f(θ) = c0 + c1 cos θ + s1 sin θ + c2 cos 2θ + s2 sin 2θ``."""
    v = [f(TWO_PI * k / 5.0) for k in range(5)]
    c0 = sum(v) / 5.0
    c1 = 2.0 / 5.0 * sum(v[k] * math.cos(TWO_PI * k / 5.0) for k in range(5))
    s1 = 2.0 / 5.0 * sum(v[k] * math.sin(TWO_PI * k / 5.0) for k in range(5))
    c2 = 2.0 / 5.0 * sum(v[k] * math.cos(2.0 * TWO_PI * k / 5.0) for k in range(5))
    s2 = 2.0 / 5.0 * sum(v[k] * math.sin(2.0 * TWO_PI * k / 5.0) for k in range(5))
    return c0, c1, s1, c2, s2


def _trig2_roots(coef: tuple[float, float, float, float, float]) -> list[float]:
    """Roots in (0, 2π) of a degree-2 trigonometric polynomial: scan, then safeguarded Newton."""
    c0, c1, s1, c2, s2 = coef
    vals = [c0 + c1 * a + s1 * b + c2 * a2 + s2 * b2 for a, b, a2, b2 in _SCAN_COS]
    neg = [v < 0.0 for v in vals]
    roots = []
    for k in [k for k in range(_SCAN) if neg[k] != neg[k + 1]]:
        lo, hi, flo = k * _STEP, (k + 1) * _STEP, vals[k]
        x = lo + _STEP * flo / (flo - vals[k + 1])
        for _ in range(40):
            c, s = math.cos(x), math.sin(x)
            cc, ss = c * c - s * s, 2.0 * s * c
            f = c0 + c1 * c + s1 * s + c2 * cc + s2 * ss
            if f == 0.0:
                break
            if (f < 0.0) == (flo < 0.0):
                lo = x
            else:
                hi = x
            df = s1 * c - c1 * s + 2.0 * (s2 * cc - c2 * ss)
            nx = x - f / df if df != 0.0 else lo - 1.0
            if not lo < nx < hi:
                nx = 0.5 * (lo + hi)
            done = abs(nx - x) < 1e-15
            x = nx
            if done:
                break
        roots.append(x)
    return roots


def _polish(prob: _Problem, y1: Vec3, s3: float, theta: float) -> tuple[float, float]:
    """Gauss–Newton on Eq. 39 in (θ, s3): three consistent equations in two unknowns."""
    f = prob.residual(y1, s3, theta)
    if f is None:
        return s3, theta
    err = norm(f)
    h = 1e-7
    for _ in range(8):
        if err <= 0.1 * RESIDUAL_M:
            break
        ft = prob.residual(y1, s3, theta + h)
        fs = prob.residual(y1, s3 + h, theta)
        if ft is None or fs is None:
            break
        jt = scale(sub(ft, f), 1.0 / h)
        js = scale(sub(fs, f), 1.0 / h)
        # normal equations of the 3×2 system J·[dθ, ds] = −f
        att, ats, ass = dot(jt, jt), dot(jt, js), dot(js, js)
        bt, bs = -dot(jt, f), -dot(js, f)
        det = att * ass - ats * ats
        if det <= 1e-300:
            break
        dtheta = (bt * ass - bs * ats) / det
        ds3 = (att * bs - ats * bt) / det
        nf = prob.residual(y1, s3 + ds3, theta + dtheta)
        if nf is None or norm(nf) >= err:
            break
        s3, theta, f, err = s3 + ds3, theta + dtheta, nf, norm(nf)
    return s3, theta


def _middle_angle(u2: Vec3, o2: Vec3, p1: Vec3, p2: Vec3) -> float:
    """θ2: the counter-clockwise angle about u2 from P1 to P2 around O2."""
    ra, rb = sub(p1, o2), sub(p2, o2)
    theta2 = math.atan2(dot(cross(ra, rb), u2), dot(ra, rb))
    return theta2 + TWO_PI if theta2 < 0.0 else theta2


def _accept(prob: _Problem, y1: Vec3, s3: float, theta: float) -> tuple[float, float] | None:
    """``(length, θ2)`` if (θ, s3) solves Eq. 39 as a proper loop, else None."""
    if not 0.0 < theta < TWO_PI:
        return None
    m = prob.middle(y1, cross(prob.e2, prob.u3(s3)), theta)
    if m is None:
        return None
    u2, o2a, o2b, p1, p2 = m
    if not norm(sub(o2a, o2b)) <= RESIDUAL_M:
        return None
    theta2 = _middle_angle(u2, scale(add(o2a, o2b), 0.5), p1, p2)
    if not math.pi < theta2 < TWO_PI:
        return None
    return prob.r * (2.0 * theta + theta2), theta2


def _solve(prob: _Problem, s1: float) -> tuple[float, float, float] | None:
    """The shortest solution ``(length, s3, θ)`` of Eq. 39 for this s1, or None."""
    u1 = prob.u1(s1)
    y1 = cross(prob.e1, u1)
    if prob.rho < PARALLEL_RHO:
        guesses = [(prob.s3_candidates(u1)[0], math.pi / 3.0)]
    else:
        guesses = []
        for s3 in prob.s3_candidates(u1):
            y3 = cross(prob.e2, prob.u3(s3))
            coef = _trig2_coefficients(lambda t, y3=y3: prob.chord_gap(y1, y3, t))
            for theta in _trig2_roots(coef):
                p1, e12, p2, _ = prob.ends(y1, y3, theta)
                if dot(sub(p2, p1), e12) < 0.0:  # θ2 > π: the chord points back
                    guesses.append((s3, theta))
    best: tuple[float, float, float] | None = None
    for s3, theta in guesses:
        f = prob.residual(y1, s3, theta)
        if f is None or norm(f) > GUESS_RESIDUAL * prob.r:
            continue
        s3, theta = _polish(prob, y1, s3, theta)
        ok = _accept(prob, y1, s3, theta)
        if ok is not None and (best is None or ok[0] < best[0]):
            best = (ok[0], s3, theta)
    return best


def _build(prob: _Problem, w2: Vec3, s1: float, s3: float, theta: float) -> NonplanarLoop:
    """The three arcs, placed at ``w2``, of a solution found by ``_solve``."""
    r = prob.r
    u1, u3 = prob.u1(s1), prob.u3(s3)
    y1, y3 = cross(prob.e1, u1), cross(prob.e2, u3)
    m = prob.middle(y1, y3, theta)
    assert m is not None
    u2, o2a, o2b, p1, p2 = m
    o2 = scale(add(o2a, o2b), 0.5)
    theta2 = _middle_angle(u2, o2, p1, p2)
    arcs = (Arc(axpy(r, y1, w2), scale(u1, -1.0), r, w2, theta),
            Arc(add(w2, o2), u2, r, add(w2, p1), theta2),
            Arc(axpy(r, y3, w2), scale(u3, -1.0), r, add(w2, p2), theta))
    return NonplanarLoop(arcs, s1, math.remainder(s3, TWO_PI), theta, theta2, theta,
                         norm(sub(o2a, o2b)))


def _s1_grid(samples: int) -> list[float]:
    if samples < 1:
        raise ValueError(f"samples must be ≥ 1, got {samples}")
    return [-math.pi + TWO_PI * k / samples for k in range(samples)]


def _problem(w2: Sequence[float], e1: Sequence[float], e2: Sequence[float],
             radius_m: float) -> tuple[Vec3, _Problem]:
    try:
        p = tuple(float(c) for c in w2)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"w2 must be a 3-vector, got {w2!r}") from exc
    if len(p) != 3 or not all(math.isfinite(c) for c in p):
        raise ValueError(f"w2 must be a finite 3-vector, got {w2!r}")
    if not (isinstance(radius_m, (int, float)) and math.isfinite(radius_m) and radius_m > 0.0):
        raise ValueError(f"radius_m must be a positive number, got {radius_m!r}")
    return p, _Problem(_unit_heading(e1, "e1"), _unit_heading(e2, "e2"), float(radius_m))


def nonplanar_loop_at(w2: Sequence[float], e1: Sequence[float], e2: Sequence[float],
                      radius_m: float, s1_rad: float) -> NonplanarLoop | None:
    """The non-planar loop (Sec. 3.3, case 3(b)) whose first plane has parameter ``s1_rad``.

    ``w2`` is the waypoint (metres), ``e1`` the heading arriving there and ``e2`` the heading
    leaving it (any non-zero vectors; they are normalised), ``radius_m`` the turn radius of all
    three circles (the paper uses rv, Eq. 2). Returns None when Eq. 39 has no solution for this
    s1 (about a quarter of the s1 values), else the loop with θ1 = θ3 and θ2 ∈ (π, 2π).
    Raises ValueError for non-finite or zero input.
    """
    origin, prob = _problem(w2, e1, e2, radius_m)
    s1 = _finite_s1(s1_rad)
    sol = _solve(prob, s1)
    return None if sol is None else _build(prob, origin, s1, sol[1], sol[2])


def nonplanar_loops(w2: Sequence[float], e1: Sequence[float], e2: Sequence[float],
                    radius_m: float, samples: int = DEFAULT_S1_SAMPLES) -> list[NonplanarLoop]:
    """Every loop found for ``samples`` values of s1 evenly spaced over [−π, π), in s1 order.

    These are the alternatives Sec. 4.2 tries when a loop meets an obstacle.
    """
    origin, prob = _problem(w2, e1, e2, radius_m)
    loops = []
    for s1 in _s1_grid(samples):
        sol = _solve(prob, s1)
        if sol is not None:
            loops.append(_build(prob, origin, s1, sol[1], sol[2]))
    return loops


def nonplanar_loop(w2: Sequence[float], e1: Sequence[float], e2: Sequence[float],
                   radius_m: float, s1_rad: float | None = None,
                   samples: int = DEFAULT_S1_SAMPLES) -> NonplanarLoop | None:
    """A non-planar loop from ``w2`` with heading ``e1`` back to ``w2`` with heading ``e2``.

    With ``s1_rad`` given and solvable, that loop; otherwise (None, or no solution there) the
    shortest over ``samples`` values of s1 evenly spaced over [−π, π). Returns None only if no
    sampled s1 has a solution (seen only for headings within ~1e-7 rad of each other, which need
    no loop). This is the loop the combined algorithm uses at 180° reversals, where the corner
    has no plane: there every s1 gives the same length and the first, s1 = −π, is taken, whose
    plane is the most nearly level one (level legs get a level 60°/300°/60° loop, first turn
    clockwise seen from above).
    """
    origin, prob = _problem(w2, e1, e2, radius_m)
    grid = _s1_grid(samples)
    if s1_rad is not None:
        s1 = _finite_s1(s1_rad)
        sol = _solve(prob, s1)
        if sol is not None:
            return _build(prob, origin, s1, sol[1], sol[2])
    best: tuple[float, float, float, float] | None = None
    for s1 in grid:
        sol = _solve(prob, s1)
        if sol is None:
            continue
        if prob.rho < PARALLEL_RHO:  # every s1 gives the same loop, turned about e1
            return _build(prob, origin, s1, sol[1], sol[2])
        if best is None or sol[0] < best[0] - 1e-9 * prob.r:
            best = (sol[0], s1, sol[1], sol[2])
    return None if best is None else _build(prob, origin, best[1], best[2], best[3])


def _finite_s1(s1_rad: float) -> float:
    s1 = float(s1_rad)
    if not math.isfinite(s1):
        raise ValueError(f"s1_rad must be finite, got {s1_rad!r}")
    return s1


__all__ = ["DEFAULT_S1_SAMPLES", "RESIDUAL_M", "NonplanarLoop", "nonplanar_loop",
           "nonplanar_loop_at", "nonplanar_loops", "plane_frame", "plane_normal"]
