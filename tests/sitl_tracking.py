"""The real ArduPlane SITL flights of autopilot-facts.md "Tracking", as simulator inputs.

The plans, parameters and start states come from ``tests/data/arduplane_sitl_tracking.json``,
a copy of what the tests need from ``../shared/data/arduplane-sitl-tracking/``; when that
directory sits beside the repository (as in CI) the copy is checked against it.
"""

from __future__ import annotations

import csv
import gzip
import json
import math
from functools import cache, lru_cache
from pathlib import Path

from companion.autopilot.flight_model import AircraftState
from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.mission_runner import FlightResult, NavWaypoint, TrackSample, fly_mission
from companion.geometry.tracking import TrackComparison, compare_track

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data" / "arduplane-sitl-tracking"
COPY = REPO / "tests" / "data" / "arduplane_sitl_tracking.json"


@lru_cache(maxsize=1)
def flights() -> dict[str, dict]:
    data = json.loads(COPY.read_text())["flights"]
    if SHARED.is_dir():
        for name, f in data.items():
            _check_against_shared(name, f)
    return data


def _check_against_shared(name: str, f: dict) -> None:
    src = json.loads((SHARED / f"{name}.json").read_text())
    for key in ("params", "leadin_seq", "first_path_seq", "last_seq"):
        assert src[key] == f[key], f"{COPY.name}: {name}.{key} differs from {SHARED}"
    for key, value in f["plan"].items():
        assert src["plan"][key] == value, f"{COPY.name}: {name}.plan.{key} differs"
    with gzip.open(SHARED / f"{name}.csv.gz", "rt") as fh:
        for row in csv.DictReader(fh):
            if row["seq"] and int(row["seq"]) == f["leadin_seq"]:
                assert int(row["t_ms"]) == f["start"]["t_ms"], f"{name}: start sample differs"
                assert math.isclose(float(row["e"]), f["start"]["e"]), f"{name}: start differs"
                break


def nav_items(f: dict) -> list[NavWaypoint]:
    """Lead-in, then the uploaded path points with their param2/param3."""
    plan = f["plan"]
    nav = plan.get("nav") or [[*p, 0, 0] for p in plan["nav_points"]]
    return [NavWaypoint(tuple(plan["leadin"]))] + [
        NavWaypoint(tuple(p[:3]), float(p[3]), float(p[4])) for p in nav]


def start_state(f: dict) -> AircraftState:
    """The aircraft as the flight log has it when the lead-in leg starts (after takeoff)."""
    s = f["start"]
    return AircraftState(
        t_s=s["t_ms"] / 1000.0, east_m=s["e"], north_m=s["n"], up_m=s["u"],
        heading_rad=math.atan2(s["vy"], s["vx"]), eas_mps=f["params"]["AIRSPEED_CRUISE"],
        climb_rate_mps=-s.get("vz", 0.0), roll_rad=math.radians(s["roll"]))


def between(track: tuple[TrackSample, ...], result: FlightResult, first: int, last: int
            ) -> list[tuple[float, float, float]]:
    t = {e.seq: e.t_s for e in result.reached}
    return [s.position for s in track if t[first] <= s.t_s <= t[last]]


@cache
def simulate(name: str) -> tuple[FlightResult, TrackComparison]:
    """Fly the flight's mission with its parameters; compare w1..w6 with the plan."""
    f = flights()[name]
    params = ArduPlaneParams.from_autopilot(f["params"])
    result = fly_mission(nav_items(f), start_state(f), params, seq_offset=f["leadin_seq"],
                         max_time_s=900.0)
    window = between(result.track, result, f["first_path_seq"], f["last_seq"])
    comparison = compare_track(window, f["plan"]["pieces"], f["plan"]["waypoints"][1:5])
    return result, comparison
