"""validate_waypoints (companion/planning/combined.py) refuses what it always refused, naming the
same waypoint: a non-finite coordinate, a zero-length leg (also one whose coordinate steps
square to 0: 1e-170 apart), fewer than three waypoints; its glance checks change no verdict."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.errors import InputError
from companion.geometry.vec import dist, vec
from companion.planning.combined import validate_waypoints


def _plainly(waypoints: list) -> str | None:
    """The checks written one waypoint and one leg at a time: the message, or None."""
    pts = [vec(w) for w in waypoints]
    if len(pts) < 3:
        return f"at least 3 waypoints are needed, got {len(pts)}"
    for i, p in enumerate(pts):
        if not all(math.isfinite(c) for c in p):
            return f"waypoints[{i}]: non-finite coordinate {list(p)}"
    for i, (a, b) in enumerate(zip(pts, pts[1:])):
        if dist(a, b) == 0.0:
            return (f"waypoints[{i + 1}]: zero-length leg: waypoints {i} and {i + 1} are the "
                    "same point")
    return None


@pytest.mark.parametrize("waypoints, words", [
    ([(0, 0, 0), (1, 1, 1), (math.nan, 0, 0), (3, 3, math.inf)], "waypoints[2]: non-finite"),
    ([(0, 0, 0), (1, 1, -math.inf), (2, 2, 2)], "waypoints[1]: non-finite"),
    ([(0, 0, 0), (1, 1, 1), (1, 1, 1), (2, 2, 2)], "waypoints[2]: zero-length leg"),
    ([(0, 0, 0), (1e-170, 0, 0), (5, 5, 5)], "waypoints[1]: zero-length leg: waypoints 0 and 1"),
    ([(0, 0, 0), (1, 1, 1)], "at least 3"),
])
def test_bad_waypoints_are_named(waypoints, words):
    with pytest.raises(InputError, match=words.replace("[", r"\[").replace("]", r"\]")):
        validate_waypoints(waypoints, "f.yaml")


def test_a_leg_whose_square_overflows_raises_as_before():
    with pytest.raises(OverflowError):
        validate_waypoints([(0, 0, 0), (1e200, 0, 0), (0, 1, 0)], "f.yaml")


#: coordinates: ordinary ones, a few values repeated (zero-length legs), tiny steps (their
#: squares underflow, or just do not), huge ones, and non-finite ones
_coordinates = st.one_of(st.floats(-1e4, 1e4), st.sampled_from(
    [0.0, 1.0, 1e-170, -1e-170, 1e-150, 6e-151, 1e-160, 1e200, 1e300, -1e308, math.nan,
     math.inf]))


@settings(max_examples=500, deadline=None)
@given(st.lists(st.tuples(_coordinates, _coordinates, _coordinates), min_size=0, max_size=6))
def test_the_checks_decide_as_the_plain_checks_do(waypoints):
    try:
        expected = _plainly(waypoints)
    except OverflowError:  # a leg's square past 1e308, as before
        with pytest.raises(OverflowError):
            validate_waypoints(waypoints, "f.yaml")
        return
    if expected is None:
        assert validate_waypoints(waypoints, "f.yaml") == tuple(vec(w) for w in waypoints)
        return
    with pytest.raises(InputError) as e:
        validate_waypoints(waypoints, "f.yaml")
    assert str(e.value).endswith(expected)
