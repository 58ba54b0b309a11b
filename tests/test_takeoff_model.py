"""NAV_TAKEOFF as ArduPlane flies it (``mission_runner.Takeoff``; ``ArduPlane/commands_logic.cpp``
``do_takeoff`` / ``verify_takeoff``, read and reimplemented): the launch course held, a climb
at the airframe's takeoff climb angle (not TECS_CLMB_MAX), done once above the takeoff altitude,
the next leg from wherever that is without cross-tracking.

Held to the real ArduPlane SITL takeoffs of ``tests/data/arduplane_sitl_flights.json``: all
fifteen flights launched from home, took off to 100 m and started the lead-in leg at about
(−38, 303) m, heading −7.5°. The previous model (a point placed ahead, climbed to at
TECS_CLMB_MAX) finished the same takeoff 660 m out, inside the Tracking mission's lead-in
loop, and forecast that loop 17 m off where the real plane flew it within 4.3 m."""

from __future__ import annotations

import math

import pytest

from companion.autopilot.flight_model import AircraftState
from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.mission_runner import AutoFlight, NavWaypoint, Takeoff
from companion.autopilot.predict import place_takeoffs
from tests.sitl_flights import flights

TAKEOFF_UP_M = 100.0  #: the takeoff altitude of every flight of the data
LEAD_IN = (-424.26, -424.26, 100.0)  #: their first waypoint after the takeoff


def takeoff_flight(course_rad: float, params: ArduPlaneParams) -> AutoFlight:
    start = AircraftState(0.0, 0.0, 0.0, 0.0, course_rad, params.airspeed_cruise_mps)
    items = place_takeoffs([NavWaypoint((0.0, 0.0, 0.0)), NavWaypoint((0.0, 0.0, TAKEOFF_UP_M)),
                            NavWaypoint(LEAD_IN)], {1: TAKEOFF_UP_M}, start)
    assert isinstance(items[1], Takeoff)
    return AutoFlight(items, start, params, first=1)


def fly_takeoff(flight: AutoFlight) -> AircraftState:
    """Step until the takeoff is reached; the aircraft then."""
    for _ in range(60 * 50):
        flight.step()
        if flight.reached:
            return flight.state
    raise AssertionError("the takeoff never finished")


@pytest.mark.parametrize("name", sorted(flights()))
def test_takeoff_ends_where_the_real_plane_started_its_lead_in(name: str) -> None:
    """Launched at home on the real takeoff's course, the model's takeoff ends within 20 m of
    where the real plane was when it started its next leg (the model launches in the air, the
    real plane rolls about 40 m first), above the takeoff altitude."""
    f = flights()[name]
    s = f["start"]
    flight = takeoff_flight(math.atan2(s["e"], s["n"]), ArduPlaneParams.from_autopilot(
        f["params"]))
    end = fly_takeoff(flight)
    assert flight.reached[0].seq == 1
    assert math.dist((end.east_m, end.north_m), (s["e"], s["n"])) <= 20.0
    assert TAKEOFF_UP_M < end.up_m <= s["u"] + 1.0


def test_the_leg_after_a_takeoff_starts_where_the_aircraft_is_without_crosstrack() -> None:
    """``verify_takeoff``: ``next_WP_loc = prev_WP_loc = current_loc`` and no cross-tracking on
    the next leg, so the aircraft turns straight for the next waypoint."""
    flight = takeoff_flight(0.0, ArduPlaneParams())
    end = fly_takeoff(flight)
    assert flight.current == 2
    assert flight.auto.prev_ne == pytest.approx((end.north_m, end.east_m), abs=1e-9)
    assert not flight.auto.crosstrack


def test_takeoff_climb_is_not_limited_by_tecs_climb_max() -> None:
    """The takeoff climbs at the takeoff angle whatever TECS_CLMB_MAX says (the real plane
    climbs about 8–10 m/s with TECS_CLMB_MAX 5)."""
    slow = takeoff_flight(0.0, ArduPlaneParams(climb_max_mps=1.0))
    fast = takeoff_flight(0.0, ArduPlaneParams(climb_max_mps=5.0))
    a, b = fly_takeoff(slow), fly_takeoff(fast)
    assert a.t_s == pytest.approx(b.t_s, abs=0.2)
    assert a.t_s < 15.0  # 100 m at ≥ 7 m/s
