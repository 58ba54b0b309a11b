"""The real ArduPlane SITL flights (``tests/data/arduplane_sitl_flights.json``, digested by
``tools/digest_sitl_flights.py`` from the team's two flight sets) as simulator inputs, and the
simulated flight measured the way the digest measured the real one (from the closest approach
to w1 to that to w6)."""

from __future__ import annotations

import json
import math
from functools import cache, lru_cache
from pathlib import Path

from companion.autopilot.flight_model import AircraftState, Airframe
from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.mission_runner import FlightResult, MissionItem, fly_mission, nav_item
from companion.autopilot.predict import between
from companion.geometry.tracking import TrackComparison, compare_track

DATA = Path(__file__).resolve().parent / "data" / "arduplane_sitl_flights.json"


@lru_cache(maxsize=1)
def flights() -> dict[str, dict]:
    return json.loads(DATA.read_text())["flights"]


def mission_items(f: dict) -> list[MissionItem]:
    """The flight's mission from the lead-in on, as the model's items."""
    return [nav_item(int(r[0]), r[1], r[2], r[3], r[4], r[5:8]) for r in f["items"]]


def start_state(f: dict) -> AircraftState:
    """The aircraft as the flight log has it when the lead-in leg starts (after takeoff)."""
    s = f["start"]
    return AircraftState(t_s=s["t_s"], east_m=s["e"], north_m=s["n"], up_m=s["u"],
                         heading_rad=math.radians(s["heading_deg"]),
                         eas_mps=f["params"]["AIRSPEED_CRUISE"], climb_rate_mps=s["climb_mps"],
                         roll_rad=math.radians(s["roll_deg"]))


def fly(name: str, airframe: Airframe | None = None, **overrides: float) -> FlightResult:
    f = flights()[name]
    params = ArduPlaneParams.from_autopilot(f["params"], **overrides)
    return fly_mission(mission_items(f), start_state(f), params, airframe,
                       seq_offset=f["first_seq"], max_time_s=900.0)


def measure(f: dict, result: FlightResult) -> TrackComparison:
    track = [s.position for s in result.track]
    w = f["waypoints"]
    return compare_track(between(track, w[1], w[-1]), f["pieces"], w[1:5])


@cache
def simulate(name: str) -> tuple[FlightResult, TrackComparison]:
    """Fly the flight's mission with its parameters and the calibrated airframe; measure it."""
    result = fly(name)
    return result, measure(flights()[name], result)
