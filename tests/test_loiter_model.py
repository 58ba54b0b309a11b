"""ArduPlane's circle controller for NAV_LOITER_TURNS in the model (issue 14 part 3):
storage quantisation, radius scaling, capture then circle, turns counted from the circle's
capture, the heading-lined-up exit (an extra circle when the turns end past it) and the xtrack
exit. The calibration against real loiter flights is in ``test_sim_calibration.py``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.autopilot import guidance as gd
from companion.autopilot.flight_model import AircraftState
from companion.autopilot.mission_runner import LoiterTurns, NavWaypoint, fly_mission
from companion.planning.atmosphere import eas2tas

PARAMS = gd.ArduPlaneParams()
CENTER = (0.0, 0.0, 100.0)
RADIUS_M = 150.0


@pytest.mark.parametrize("p1, p3, p4, turns, radius, ccw, xtrack", [
    (0.15234375, 40.0, 1.0, 39 / 256, 40.0, False, True),
    (0.3, -40.6, 0.0, 76 / 256, 40.0, True, False),  # 1/256 turn, truncated; whole metres
    (2.7, 300.0, 0.0, 2.0, 300.0, False, False),  # whole turns; > 255 m kept in tens
    (400.0, 3000.0, 0.0, 255.0, 2550.0, False, False),
])
def test_stored_as_ardupilot_keeps_it(p1: float, p3: float, p4: float, turns: float,
                                      radius: float, ccw: bool, xtrack: bool) -> None:
    it = LoiterTurns.from_params(CENTER, p1, p3, p4)
    assert (it.turns, it.radius_m, it.ccw, it.xtrack) == (turns, radius, ccw, xtrack)


def test_loiter_radius_scales_with_eas2tas_squared_unless_the_bank_limit_says_more() -> None:
    assert gd.loiter_radius_m(40.0, 1.05, 22.0, PARAMS) == pytest.approx(40.0 * 1.05**2)
    limited = gd.ArduPlaneParams(loiter_bank_limit_deg=30.0)
    sea_level = 22.0**2 / (9.80665 * math.tan(math.radians(30.0)))  # 85 m
    assert gd.loiter_radius_m(40.0, 1.05, 22.0, limited) == pytest.approx(40.0 * 1.05**2)
    assert gd.loiter_radius_m(120.0, 1.05, 22.0, limited) == pytest.approx(
        max(sea_level * 1.05**2, 120.0), rel=1e-3)


def test_heading_lined_up_is_the_tangent_at_the_aircraft_within_10_degrees() -> None:
    target = (1000.0, -RADIUS_M)  # NE: far north of the circle's west point
    west = (0.0, -RADIUS_M)  # clockwise there the tangent heads north
    assert gd.heading_lined_up((0.0, 0.0), RADIUS_M, 1, west, target, 0)
    south = (-RADIUS_M, 0.0)  # heading west: not lined up
    assert not gd.heading_lined_up((0.0, 0.0), RADIUS_M, 1, south, target, 0)
    assert not gd.heading_lined_up((0.0, 0.0), RADIUS_M, -1, west, target, 0)  # ccw: south
    # 15° before the west point: outside ±10°, inside ±20° after one circle
    b = math.radians(270.0 - 15.0)
    early = (RADIUS_M * math.cos(b), RADIUS_M * math.sin(b))
    assert not gd.heading_lined_up((0.0, 0.0), RADIUS_M, 1, early, target, 0)
    assert gd.heading_lined_up((0.0, 0.0), RADIUS_M, 1, early, target, 1)


def fly_loiter(turns: float, xtrack: bool = True, after: tuple[float, float, float] = (
        1000.0, RADIUS_M, 100.0)):
    """On a clockwise circle at its west point heading north; the next waypoint far east along
    the circle's northern tangent (lined up a quarter turn in)."""
    scaled = RADIUS_M * eas2tas(PARAMS.home_amsl_m + 100.0) ** 2
    start = AircraftState(0.0, -scaled, 0.0, 100.0, 0.0, PARAMS.airspeed_cruise_mps)
    items = [LoiterTurns.from_params(CENTER, turns, RADIUS_M, 1.0 if xtrack else 0.0),
             NavWaypoint(after)]
    result = fly_mission(items, start, PARAMS, max_time_s=400.0)
    assert result.completed
    t_exit = result.reached[0].t_s
    pts = np.array([(s.east_m, s.north_m) for s in result.track if s.t_s <= t_exit])
    bearing = np.unwrap(np.arctan2(pts[:, 0], pts[:, 1]))  # clockwise from north
    return result, math.degrees(bearing[-1] - bearing[0]), pts


def test_circles_at_the_scaled_radius() -> None:
    """High up (EAS2TAS 1.1) the circle is 20 % larger than commanded; the aircraft's turn
    deficit (``turn_efficiency``) leaves it a few metres outside, as on the real plane."""
    params = gd.ArduPlaneParams(home_amsl_m=2000.0)
    scaled = RADIUS_M * eas2tas(2100.0) ** 2
    start = AircraftState(0.0, -scaled, 0.0, 100.0, 0.0, params.airspeed_cruise_mps)
    items = [LoiterTurns.from_params(CENTER, 2.0, RADIUS_M, 0.0), NavWaypoint((0, 1000, 100))]
    result = fly_mission(items, start, params, max_time_s=400.0)
    t_exit = result.reached[0].t_s
    late = [math.hypot(s.east_m, s.north_m) for s in result.track if 30.0 < s.t_s < t_exit]
    assert scaled - RADIUS_M > 30.0
    assert 0.0 < np.median(late) - scaled < 15.0


def test_fewer_turns_than_the_exit_end_at_the_heading() -> None:
    _, swept, _ = fly_loiter(0.1)  # 36° of turns, then the heading test a quarter turn in
    assert 75.0 < swept < 105.0


def test_turns_ending_past_the_exit_fly_another_circle() -> None:
    """As the real ArduPlane did on each γ's second arc (arduplane-sitl-tracking2 README)."""
    _, swept, _ = fly_loiter(0.5)  # 180° of turns: the quarter-turn heading comes round again
    assert 360.0 + 75.0 < swept < 360.0 + 105.0


def test_xtrack_exit_starts_the_next_leg_where_the_loiter_ends() -> None:
    after = (1000.0, RADIUS_M + 300.0, 100.0)
    tracks = {}
    for xtrack in (True, False):
        result, _, pts = fly_loiter(0.1, xtrack, after)
        exit_en = pts[-1]
        later = np.array([(s.east_m, s.north_m) for s in result.track
                          if result.reached[0].t_s + 20.0 < s.t_s < result.track[-1].t_s - 5])
        tracks[xtrack] = (exit_en, later)

    def off_line(a, b, p):
        d = (b[0] - a[0], b[1] - a[1])
        return abs(d[0] * (p[:, 1] - a[1]) - d[1] * (p[:, 0] - a[0])) / math.hypot(*d)

    exit_en, later = tracks[True]
    assert off_line(exit_en, after, later).max() < 3.0  # on the line from the exit point
    assert off_line((0.0, 0.0), after, later).max() > 30.0
    _, later = tracks[False]
    assert off_line((0.0, 0.0), after, later[-100:]).max() < 1.0  # onto the line from the centre
    assert off_line(exit_en, after, later).max() > 30.0
