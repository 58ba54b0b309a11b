"""Hypothesis strategies for waypoint sets with the hard cases named in issue 2."""

from __future__ import annotations

import math

from hypothesis import strategies as st

from companion.geometry.vec import Vec3, axpy, cross, dot, norm, scale, unit


def _rotate(v: Vec3, axis: Vec3, angle: float) -> Vec3:
    """Rodrigues' rotation of v about the unit axis."""
    c, s = math.cos(angle), math.sin(angle)
    k = cross(axis, v)
    d = dot(axis, v) * (1 - c)
    return tuple(v[i] * c + k[i] * s + axis[i] * d for i in range(3))  # type: ignore[return-value]


unit_vectors = st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: norm(v) > 0.2).map(unit)

TURNS = ("random", "collinear", "reversal", "near_reversal", "acute", "gentle", "steep")


@st.composite
def waypoint_sets(draw, min_size: int = 3, max_size: int = 8, turns=TURNS,
                  short_legs: bool = True) -> list[Vec3]:
    n = draw(st.integers(min_size, max_size))
    heading = draw(unit_vectors)
    p: Vec3 = (0.0, 0.0, 0.0)
    pts = [p]
    for i in range(n - 1):
        if i > 0:
            turn = draw(st.sampled_from(turns))
            axis_seed = draw(unit_vectors)
            c = cross(heading, axis_seed)
            axis = unit(c) if norm(c) > 1e-3 else unit(cross(heading, (0.3, -0.5, 0.8)))
            if turn == "random":
                heading = draw(unit_vectors)
            elif turn == "collinear":
                pass
            elif turn == "reversal":
                heading = scale(heading, -1.0)
            elif turn == "near_reversal":
                heading = unit(_rotate(heading, axis, math.pi - draw(st.floats(1e-4, 0.05))))
            elif turn == "acute":
                heading = unit(_rotate(heading, axis, draw(st.floats(2.0, 3.05))))
            elif turn == "gentle":
                heading = unit(_rotate(heading, axis, draw(st.floats(1e-3, 0.3))))
            elif turn == "steep":
                h = (heading[0], heading[1], 0.0)
                h = unit(h) if norm(h) > 1e-3 else (1.0, 0.0, 0.0)
                climb = draw(st.floats(0.6, 1.45)) * draw(st.sampled_from((1.0, -1.0)))
                heading = unit(axpy(math.tan(climb), (0.0, 0.0, 1.0), h))
        if short_legs and draw(st.booleans()):
            length = draw(st.floats(5.0, 60.0))
        else:
            length = draw(st.floats(60.0, 800.0))
        p = axpy(length, heading, p)
        pts.append(p)
    return pts
