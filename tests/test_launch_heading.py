"""The launch heading ``sync`` plans and forecasts with: the decision from the vehicle's
``GLOBAL_POSITION_INT`` and armed flag (no I/O), what the simulated vehicle reports on the
ground and launches along, and that the forecast flies from the heading it is given."""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path
from types import SimpleNamespace

import pytest

from benchmarks.defaults_acceptance import planned
from companion.autopilot.guidance_plan import GuidanceSettings
from companion.autopilot.parameters import GUIDANCE_PARAMETERS, SITL_PLANE, resolve
from companion.autopilot.storage import Dialect
from companion.cli import main
from companion.link.connection import MavlinkLink
from companion.mission.demo_mission import demo_mission
from companion.mission.model import MissionSet
from companion.mission.protocol import Upload
from companion.service.launch_heading import (
    ASSUMED,
    NOT_ASKED,
    UNKNOWN_HDG,
    LaunchHeading,
    heading_line,
    launch_heading,
    read_launch_heading,
)
from companion.service.mission_sync import SyncOptions, plan_upload
from companion.sim.modes import Mode
from companion.sim.scenario import Scenario

from .test_mission_cli import MISSIONS, plane, served
from .test_sim_vehicle import booted, mission_of, waypoints
from .test_sync import ANSWERED


def gpi(hdg_cdeg: int, up_m: float = 0.0, speed_mps: float = 0.0,
        at: tuple[int, int] = (-353632622, 1491652374)) -> SimpleNamespace:
    """A GLOBAL_POSITION_INT's fields as pymavlink gives them."""
    return SimpleNamespace(hdg=hdg_cdeg, relative_alt=round(up_m * 1000.0),
                           vx=round(speed_mps * 100.0), vy=0, lat=at[0], lon=at[1])


def test_on_the_ground_the_vehicles_heading_is_the_launch_heading() -> None:
    for armed in (False, True):  # armed and still at home: not yet launched
        h = launch_heading(gpi(9000), armed)
        assert h.rad == pytest.approx(math.pi / 2) and h.source == "vehicle"
        assert h.warning is None and "GLOBAL_POSITION_INT.hdg" in h.why
    # a real ArduPlane SITL launched north reports 359.9x°: that is 0°, not 360°
    assert launch_heading(gpi(35999), False).to_dict(math.radians(359.99))["deg"] == 0.0
    assert launch_heading(gpi(35990), False).line(math.radians(359.9)) == \
        "launch heading 0° (the vehicle's, on the ground: GLOBAL_POSITION_INT.hdg)"


@pytest.mark.parametrize("position, armed, says", [
    (None, None, "no GLOBAL_POSITION_INT from the vehicle within 2 s"),
    (gpi(UNKNOWN_HDG), False, "heading unknown"),
    (gpi(9000, up_m=120.0, speed_mps=22.0), True, "in the air"),
    (gpi(9000, up_m=0.0, speed_mps=20.0), True, "in the air"),  # rolling: launched
    # a real ArduPlane SITL standing at 135°: 5 s after boot no position, 119° ...
    (gpi(11887, at=(-1526, 2748)), False, "no position"),
])
def test_no_heading_or_in_the_air_assumes_the_first_waypoint_and_says_so(
        position, armed, says) -> None:
    _assumed_and_said(launch_heading(position, armed, 2.0), says)


@pytest.mark.parametrize("flags, says", [(1024, "flags 1024"), (0, "flags 0")])
def test_a_heading_before_the_ekf_has_aligned_is_not_used(flags: int, says: str) -> None:
    # ... 7.5–9.3 s after boot a position, home set, yaw 127–134.6° with the EKF status
    # uninitialised (1024), then none (0); settled (167: attitude valid) 135.0 ± 0.4°
    position = gpi(12737)
    _assumed_and_said(launch_heading(position, False, 2.0, SimpleNamespace(flags=flags)),
                      says)
    assert launch_heading(position, False, 2.0, SimpleNamespace(flags=167)).rad == \
        pytest.approx(math.radians(127.37))


def _assumed_and_said(h: LaunchHeading, says: str) -> None:
    assert h.rad is None and h.source == "assumed"
    assert h.warning is not None and says in h.warning and ASSUMED in h.warning
    line = h.line(math.radians(225.0))
    assert line.startswith("launch heading 225° (assumed facing the first waypoint") and \
        says in line


def test_high_above_home_but_disarmed_is_still_its_heading() -> None:
    # a vehicle on a hill above home that is not armed has not launched
    assert launch_heading(gpi(4500, up_m=30.0), False).rad == pytest.approx(math.pi / 4)


def test_the_simulated_vehicle_reports_and_launches_along_its_heading() -> None:
    b = booted(home={"lat": -35.3632622, "lon": 149.1652374, "alt": 584.0, "heading": 100})
    assert b.run(Upload(demo_mission())).ok  # its first waypoint is at 225°
    b.inbox.clear()
    b.advance(1.0)
    assert b.command(512, 33.0) == 0  # REQUEST_MESSAGE: GLOBAL_POSITION_INT now
    seen = {m.get_type(): m for m in b.inbox}
    assert seen["GLOBAL_POSITION_INT"].hdg == 10000
    assert math.degrees(seen["ATTITUDE"].yaw) == pytest.approx(100.0, abs=1e-3)
    assert seen["VFR_HUD"].heading == 100
    assert b.command(400, 1.0) == 0 and b.command(176, 1.0, Mode.AUTO) == 0
    assert b.v.flight is not None
    assert math.degrees(b.v.flight.state.heading_rad) == pytest.approx(100.0, abs=0.5)


def test_without_a_heading_it_faces_the_first_mission_it_is_given_and_stays() -> None:
    b = booted()
    assert b.v.ground_heading_rad() == 0.0  # no mission yet: north
    assert b.run(Upload(demo_mission())).ok
    assert math.degrees(b.v.ground_heading_rad()) % 360.0 == pytest.approx(225.0, abs=0.01)
    assert b.run(Upload(mission_of(waypoints(3)))).ok  # its first waypoint is due north
    assert math.degrees(b.v.ground_heading_rad()) % 360.0 == pytest.approx(225.0, abs=0.01)


def _forecast(heading: LaunchHeading) -> dict:
    read = {name: SITL_PLANE[name] for name in GUIDANCE_PARAMETERS["ardupilot"]}
    resolved = resolve("ardupilot", read)
    return plan_upload(MissionSet(demo_mission()), GuidanceSettings.from_ardupilot(
        resolved.values), read, resolved, SyncOptions(), Dialect.ARDUPILOT, True,
        launch_heading=heading).document


def test_the_plan_and_forecast_fly_from_the_heading_given() -> None:
    assumed = planned(demo_mission(), 40.0, "flyable", "predictive").document
    assert assumed["guidance"]["launch_heading"] == {"deg": pytest.approx(225.0, abs=0.05),
                                                     "source": "assumed",
                                                     "why": NOT_ASKED.why}
    away = _forecast(LaunchHeading(math.radians(45.0), "the vehicle's"))
    assert away["guidance"]["launch_heading"]["deg"] == 45.0
    assert heading_line(away["guidance"]["launch_heading"]) == \
        "launch heading 45° (the vehicle's)"
    # launched away from the lead-in, the aircraft turns back to it: a different approach to
    # the first corner, forecast differently
    first = {w["index"]: w["predicted_closest_m"] for w in assumed["waypoints"]}
    moved = {w["index"]: w["predicted_closest_m"] for w in away["waypoints"]}
    assert first.keys() == moved.keys()
    assert assumed["encoding"] != away["encoding"] or first != moved


def test_sync_reads_the_heading_prints_it_and_puts_it_in_json(tmp_path: Path, capsys) -> None:
    v = plane(boot_busy_s=0.0)
    with served(v, params=ANSWERED, scenario=Scenario(heading_deg=100.0)) as port:
        url = ["--connect", f"udpout:127.0.0.1:{port}", "--state-dir", str(tmp_path)]
        assert main(["push", str(MISSIONS / "survey.plan"), *url]) == 0
        capsys.readouterr()
        assert main(["sync", *url, "--dry-run"]) == 0
        lines = capsys.readouterr().out.splitlines()
        assert "launch heading 100° (the vehicle's, on the ground: GLOBAL_POSITION_INT.hdg)" \
            in lines
        assert not any("warning" in line and "heading" in line for line in lines)
        assert main(["sync", *url, "--dry-run", "--json"]) == 0
        doc = json.loads(capsys.readouterr().out)
        assert doc["guidance"]["launch_heading"]["deg"] == 100.0
        assert doc["guidance"]["launch_heading"]["source"] == "vehicle"


async def _next(port: int, name: str) -> object | None:
    async with MavlinkLink(f"udpout:127.0.0.1:{port}", decode=frozenset()) as link:
        await link.wait_vehicle(10.0)
        return await link.next_message(name, 1.0)


def test_the_link_asks_for_a_message_and_gives_up_after_the_wait() -> None:
    with served(plane(boot_busy_s=0.0), scenario=Scenario(heading_deg=100.0)) as port:
        # decoded for the wait though the link decodes nothing else
        position = asyncio.run(_next(port, "GLOBAL_POSITION_INT"))
        assert position is not None and position.hdg == 10000
        assert asyncio.run(_next(port, "ADSB_VEHICLE")) is None  # no traffic: never sent


async def _read(port: int) -> LaunchHeading:
    async with MavlinkLink(f"udpout:127.0.0.1:{port}", decode=frozenset()) as link:
        await link.wait_vehicle(10.0)
        return await read_launch_heading(link, 1.0)


def test_a_vehicle_still_booting_is_asked_again_then_assumed_and_said() -> None:
    # home not set for a minute: the simulated EKF reports itself uninitialised meanwhile
    with served(plane(boot_busy_s=60.0), scenario=Scenario(heading_deg=100.0)) as port:
        h = asyncio.run(_read(port))
    assert h.rad is None and h.warning is not None and "flags 1024" in h.warning
    with served(plane(boot_busy_s=0.0), scenario=Scenario(heading_deg=100.0)) as port:
        assert asyncio.run(_read(port)).rad == pytest.approx(math.radians(100.0))


def test_the_plans_takeoff_climbs_out_along_the_heading_read() -> None:
    def climb_out(doc: dict) -> tuple[float, float]:
        east, north, _ = doc["path"][0]["start"]  # the first run starts where the climb ends
        return math.degrees(math.atan2(east, north)) % 360.0, math.hypot(east, north)
    assumed = _forecast(NOT_ASKED)
    away = _forecast(LaunchHeading(math.radians(135.0), "the vehicle's"))
    (b0, d0), (b1, d1) = climb_out(assumed), climb_out(away)
    assert b0 == pytest.approx(225.0, abs=0.01) and b1 == pytest.approx(135.0, abs=0.01)
    assert d1 == pytest.approx(d0) and d0 > 100.0  # the same climb, another direction
    # from the side, the lead-in is no reversal: a γ, not the loop of a launch toward it
    kinds = {w["index"]: w["kind"] for w in away["waypoints"]}
    assert kinds[2] != "loop" and {w["index"]: w["kind"] for w in assumed["waypoints"]}[2] == \
        "loop"
