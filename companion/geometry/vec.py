"""3-vectors as plain float tuples.

Transitions do a few hundred operations on 3-vectors; plain tuples of floats are several times
faster than numpy arrays at that size, so the planner uses these helpers throughout.
"""

from __future__ import annotations

import math

Vec3 = tuple[float, float, float]


def vec(v) -> Vec3:
    """Return ``v`` (any 3-sequence of numbers) as a tuple of floats."""
    x, y, z = v
    return (float(x), float(y), float(z))


def add(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(a: Vec3, k: float) -> Vec3:
    return (a[0] * k, a[1] * k, a[2] * k)


def axpy(k: float, a: Vec3, b: Vec3) -> Vec3:
    """``b + k·a``."""
    return (b[0] + k * a[0], b[1] + k * a[1], b[2] + k * a[2])


def dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: Vec3, b: Vec3) -> Vec3:
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def norm(a: Vec3) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def dist(a: Vec3, b: Vec3) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


def unit(a: Vec3) -> Vec3:
    n = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    if n == 0.0:
        raise ValueError("cannot normalise a zero vector")
    return (a[0] / n, a[1] / n, a[2] / n)


def combo(p: Vec3, ka: float, a: Vec3, kb: float, b: Vec3) -> Vec3:
    """``p + ka·a + kb·b``."""
    return (
        p[0] + ka * a[0] + kb * b[0],
        p[1] + ka * a[1] + kb * b[1],
        p[2] + ka * a[2] + kb * b[2],
    )


def any_perpendicular(a: Vec3) -> Vec3:
    """A unit vector perpendicular to the unit vector ``a``."""
    ref = (1.0, 0.0, 0.0) if abs(a[0]) < 0.9 else (0.0, 1.0, 0.0)
    return unit(cross(a, ref))


def angle_between(a: Vec3, b: Vec3, axis: Vec3) -> float:
    """Counter-clockwise angle in [0, 2π) that turns ``a`` onto ``b`` about the unit ``axis``.

    ``a`` and ``b`` are taken as their components perpendicular to ``axis``.
    """
    ang = math.atan2(dot(cross(a, b), axis), dot(a, b) - dot(a, axis) * dot(b, axis))
    return ang + 2.0 * math.pi if ang < 0.0 else ang
