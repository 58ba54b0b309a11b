"""Exact along-piece analysis shared by the obstacle and geofence tests (Sec. 4.1).

A piece is parametrised by ``t`` on ``[0, t_end]``: arc length for a :class:`Line`, the turn
angle φ for an :class:`Arc` (arc length ``s = r·φ``). Along a piece

* any linear function of the position, ``w·P + k`` (a height, a signed distance to a vertical
  plane), is linear in ``t`` for a line and ``c0 + a1 cos φ + b1 sin φ`` for an arc, whose
  zeros are closed form;
* the squared horizontal distance to a vertical axis is quadratic in ``t`` for a line and a
  trigonometric polynomial of degree 2 in φ for an arc. Its extrema are the zeros of its
  derivative, which for an arc are the unit-circle roots of a quartic in ``w = e^{iφ}``.

Decisions use those extrema and zeros, never a sampling step. Roots come from the companion
matrix eigenvalues (backward stable) and are then polished by Newton's method; an error δ in the
location of a minimum changes the value there by at most ½·|g''|·δ², so with δ below 1e-7 rad
the decision is exact to far better than a micrometre. Roots within 5 % of the unit circle are
kept as candidates: an extra candidate only adds a point where the function is evaluated, so it
can never change a minimum to a smaller value than the function takes.

:func:`min_along` is a Lipschitz branch-and-bound minimisation of a 1-Lipschitz distance along
a piece, with a proven error bound; it reports clearances, it does not decide collisions.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from companion.geometry.pieces import Arc, Line, Piece
from companion.geometry.vec import Vec3, axpy, combo, dot

TWO_PI = 2.0 * math.pi
#: Keep quartic roots this close to the unit circle as candidate extrema (see module docstring).
UNIT_CIRCLE_SLACK = 0.05
#: Bisection stops when the bracket is this narrow in ``t`` (radians or metres).
T_TOL = 1e-12


@dataclass(frozen=True, slots=True)
class Contact:
    """The first point of a piece inside a forbidden region (smallest arc length)."""

    s_m: float  #: arc length from the piece's start, metres
    point: Vec3


class Poly:
    """``c0 + c1·t + c2·t²`` along a line."""

    __slots__ = ("c0", "c1", "c2")

    def __init__(self, c0: float, c1: float, c2: float = 0.0) -> None:
        self.c0, self.c1, self.c2 = c0, c1, c2

    def __call__(self, t: float) -> float:
        return self.c0 + t * (self.c1 + t * self.c2)

    def negated(self) -> Poly:
        return Poly(-self.c0, -self.c1, -self.c2)

    def zeros(self, lo: float, hi: float) -> list[float]:
        """Zeros in [lo, hi] of the linear part (only called on linear functions)."""
        if self.c1 == 0.0:
            return []
        t = -self.c0 / self.c1
        return [t] if lo <= t <= hi else []

    def critical(self, lo: float, hi: float) -> list[float]:
        if self.c2 == 0.0:
            return []
        t = -self.c1 / (2.0 * self.c2)
        return [t] if lo < t < hi else []


class Trig:
    """``c0 + a1 cos φ + b1 sin φ + a2 cos 2φ + b2 sin 2φ`` along an arc."""

    __slots__ = ("c0", "a1", "b1", "a2", "b2")

    def __init__(self, c0: float, a1: float, b1: float, a2: float = 0.0, b2: float = 0.0):
        self.c0, self.a1, self.b1, self.a2, self.b2 = c0, a1, b1, a2, b2

    def __call__(self, t: float) -> float:
        return (self.c0 + self.a1 * math.cos(t) + self.b1 * math.sin(t)
                + self.a2 * math.cos(2.0 * t) + self.b2 * math.sin(2.0 * t))

    def negated(self) -> Trig:
        return Trig(-self.c0, -self.a1, -self.b1, -self.a2, -self.b2)

    def _d1(self, t: float) -> float:
        return (-self.a1 * math.sin(t) + self.b1 * math.cos(t)
                - 2.0 * self.a2 * math.sin(2.0 * t) + 2.0 * self.b2 * math.cos(2.0 * t))

    def _d2(self, t: float) -> float:
        return (-self.a1 * math.cos(t) - self.b1 * math.sin(t)
                - 4.0 * self.a2 * math.cos(2.0 * t) - 4.0 * self.b2 * math.sin(2.0 * t))

    def zeros(self, lo: float, hi: float) -> list[float]:
        """Zeros in [lo, hi] of ``c0 + a1 cos φ + b1 sin φ`` (only called on degree 1)."""
        amp = math.hypot(self.a1, self.b1)
        if amp == 0.0 or abs(self.c0) > amp:
            return []
        psi = math.atan2(self.b1, self.a1)
        alpha = math.acos(-self.c0 / amp)
        return _periodic({psi - alpha, psi + alpha}, lo, hi)

    def critical(self, lo: float, hi: float) -> list[float]:
        """Zeros of the derivative in (lo, hi): unit-circle roots of ``w²·g'(φ)``, polished."""
        d1 = complex(self.b1, self.a1) / 2.0
        d2 = complex(self.b2, self.a2)
        scale_ = max(abs(d1), abs(d2))
        if scale_ == 0.0:
            return []
        # a term far below the other (e.g. 1e-241 against 240) only ruins np.roots' accuracy
        d1, d2 = (0.0 if abs(d) < NEGLIGIBLE * scale_ else d / scale_ for d in (d1, d2))
        coeffs = [d2, d1, 0.0, d1.conjugate(), d2.conjugate()]
        while coeffs and coeffs[0] == 0.0:
            coeffs.pop(0)
        base = set()
        for w in np.roots(coeffs):
            if abs(abs(w) - 1.0) < UNIT_CIRCLE_SLACK:
                base.add(self._polish(math.atan2(w.imag, w.real)))
        return [t for t in _periodic(base, lo, hi) if lo < t < hi]

    def _polish(self, t: float) -> float:
        t0 = t
        for _ in range(4):
            h = self._d2(t)
            if h == 0.0:
                break
            step = self._d1(t) / h
            if not math.isfinite(step) or abs(step) > 0.1:
                break
            t -= step
        return t if abs(self._d1(t)) <= abs(self._d1(t0)) else t0


Fn = Poly | Trig


#: Relative size below which a harmonic of a derivative is treated as zero.
NEGLIGIBLE = 1e-12


def _periodic(base: set[float], lo: float, hi: float) -> list[float]:
    out = []
    for t0 in base:
        t = t0 % TWO_PI
        while t <= hi:
            if t >= lo:
                out.append(t)
            t += TWO_PI
    return sorted(out)


class Curve:
    """A piece with its parameter ``t`` (see the module docstring)."""

    __slots__ = ("piece", "t_end", "s_per_t", "_o", "_a", "_b", "_arc")

    def __init__(self, piece: Piece) -> None:
        self.piece = piece
        if isinstance(piece, Arc):
            self._arc = True
            r = piece.radius
            self.t_end, self.s_per_t = piece.angle, r
            self._o = piece.center
            self._a = tuple(r * c for c in piece.e0)
            self._b = tuple(r * c for c in piece.t0)
        elif isinstance(piece, Line):
            self._arc = False
            self.t_end, self.s_per_t = piece.length, 1.0
            self._o, self._a, self._b = piece.start, piece.direction, (0.0, 0.0, 0.0)
        else:
            raise TypeError(f"not a piece: {piece!r}")

    def point(self, t: float) -> Vec3:
        if self._arc:
            return combo(self._o, math.cos(t), self._a, math.sin(t), self._b)
        return axpy(t, self._a, self._o)

    def points(self, t: np.ndarray) -> np.ndarray:
        """Positions at many parameters at once, shape (n, 3)."""
        o, a, b = (np.asarray(v) for v in (self._o, self._a, self._b))
        if self._arc:
            return o + np.cos(t)[:, None] * a + np.sin(t)[:, None] * b
        return o + t[:, None] * a

    def linear(self, w: Vec3, k: float = 0.0) -> Fn:
        """``w·P(t) + k``."""
        c0 = dot(w, self._o) + k
        if self._arc:
            return Trig(c0, dot(w, self._a), dot(w, self._b))
        return Poly(c0, dot(w, self._a))

    def hdist2(self, cx: float, cy: float) -> Fn:
        """Squared horizontal distance from the vertical axis through (cx, cy)."""
        kx, ky = self._o[0] - cx, self._o[1] - cy
        ax, ay = self._a[0], self._a[1]
        if not self._arc:
            return Poly(kx * kx + ky * ky, 2.0 * (kx * ax + ky * ay), ax * ax + ay * ay)
        bx, by = self._b[0], self._b[1]
        ee, ff, ef = ax * ax + ay * ay, bx * bx + by * by, ax * bx + ay * by
        return Trig(kx * kx + ky * ky + 0.5 * (ee + ff), 2.0 * (kx * ax + ky * ay),
                    2.0 * (kx * bx + ky * by), 0.5 * (ee - ff), ef)

    def contact(self, t: float) -> Contact:
        return Contact(t * self.s_per_t, self.point(t))


def height_window(curve: Curve, floor_m: float, ceiling_m: float) -> list[tuple[float, float]]:
    """The closed parameter intervals where ``floor_m ≤ z(t) ≤ ceiling_m`` (exact, sorted).

    Isolated touching points (the piece meets the ceiling plane only tangentially) are returned
    as zero-length intervals.
    """
    t_end = curve.t_end
    z = curve.linear((0.0, 0.0, 1.0))
    marks = {0.0, t_end}
    for level in (floor_m, ceiling_m):
        if math.isfinite(level):
            marks.update(curve.linear((0.0, 0.0, 1.0), -level).zeros(0.0, t_end))
    pts = sorted(marks)
    tol = 1e-9 * max(1.0, abs(floor_m) if math.isfinite(floor_m) else 1.0,
                     abs(ceiling_m) if math.isfinite(ceiling_m) else 1.0)

    def inside(t: float, slack: float) -> bool:
        h = z(t)
        return floor_m - slack <= h <= ceiling_m + slack

    out: list[tuple[float, float]] = []
    for a, b in zip(pts, pts[1:]):
        if inside(0.5 * (a + b), 0.0):
            if out and out[-1][1] >= a:
                out[-1] = (out[-1][0], b)
            else:
                out.append((a, b))
    for p in pts:
        if inside(p, tol) and not any(a <= p <= b for a, b in out):
            out.append((p, p))
    return sorted(out)


def first_below(f: Fn, level: float, a: float, b: float) -> float | None:
    """The smallest ``t`` in [a, b] with ``f(t) ≤ level``, or None; exact up to :data:`T_TOL`.

    Between consecutive critical points ``f`` is monotone, so the first critical point (or end)
    at or below ``level`` brackets the first crossing, which bisection then finds.
    """
    if f(a) <= level:
        return a
    prev = a
    for p in [*f.critical(a, b), b]:
        if f(p) <= level:
            lo, hi = prev, p
            while hi - lo > T_TOL:
                mid = 0.5 * (lo + hi)
                if not lo < mid < hi:  # no float between them (|t| ≫ 1): as exact as it gets
                    break
                if f(mid) <= level:
                    hi = mid
                else:
                    lo = mid
            return hi
        prev = p
    return None


def min_along(curve: Curve, distance: Callable[[np.ndarray], np.ndarray],
              tol_m: float = 1e-3) -> float:
    """Minimum over the piece of a 1-Lipschitz ``distance`` (points (n, 3) -> (n,)), within
    ``tol_m``: Lipschitz branch and bound in arc length (an interval of half-length h whose
    centre is at distance d cannot hold a value below d − h)."""
    length = curve.t_end * curve.s_per_t
    ends = distance(curve.points(np.array([0.0, curve.t_end])))
    best = float(ends.min())
    if length == 0.0:
        return best
    n = 16
    half = length / (2 * n)
    centres = (np.arange(n) + 0.5) * (2.0 * half)
    while centres.size:
        d = distance(curve.points(centres / curve.s_per_t))
        best = min(best, float(d.min()))
        centres = centres[d - half < best - tol_m]
        half *= 0.5
        centres = np.concatenate((centres - half, centres + half))
    return best


__all__ = ["Contact", "Curve", "first_below", "height_window", "min_along"]
