"""``companion serve`` and the launch heading: the simulated vehicle stands at 135° with the
demo mission stored, the daemon smooths it (its takeoff at home planned to climb out along
135°), then the scenario turns the vehicle on the ground (``turns:``). Turned and held, the
daemon re-plans the original for the new heading and uploads it verified; turned while armed,
or swung about without holding a heading, it uploads nothing."""

from __future__ import annotations

import math
import time
from pathlib import Path

from companion.mission.convert import Home
from companion.mission.demo_mission import demo_mission
from companion.mission.formats import write_items_json
from companion.mission.model import Cmd, Mission, MissionSet

from .harness import HANG_S, Observer, run_companion, start_vehicle
from .test_faults import mavsdk_download, wait_booted
from .test_serve import ours_on, sim_time_s, smoothed, start_daemon, status, uploaded_record

#: the demo mission's takeoff: 100 m up at 15° minimum pitch
CLIMB_M = 100.0 / math.tan(math.radians(15.0))


def scenario(directory: Path, turns: str) -> Path:
    """A scenario file: home at 135°, the demo mission stored at boot, ``turns``."""
    write_items_json(MissionSet(demo_mission()), directory / "demo.json")
    path = directory / "scenario.yaml"
    path.write_text("home: {lat: -35.3632622, lon: 149.1652374, alt: 584.0, heading: 135}\n"
                    f"mission: demo.json\nturns:\n{turns}")
    return path


def heading(obs: Observer) -> float | None:
    m = obs.conn.messages.get("GLOBAL_POSITION_INT")
    return None if m is None else m.hdg / 100.0


def near(a: float | None, b: float, tol_deg: float = 1.0) -> bool:
    return a is not None and abs((a - b + 180.0) % 360.0 - 180.0) <= tol_deg


def planned_deg(state: Path) -> float | None:
    h = status(state).get("launch_heading", {}).get("planned")
    return None if not h else h["deg"]


def ahead_of_climb_out_deg(mission: Mission, heading_deg: float) -> float:
    """How far off ``heading_deg`` the first waypoint after the takeoff lies, seen from where
    a climb-out from home along ``heading_deg`` ends (0: straight ahead)."""
    home = Home.of(mission[0])
    h = math.radians(heading_deg)
    end = (CLIMB_M * math.sin(h), CLIMB_M * math.cos(h))
    takeoff = next(it.seq for it in mission if it.command == Cmd.NAV_TAKEOFF)
    first = next(it for it in mission.items[takeoff + 1:] if it.command == Cmd.NAV_WAYPOINT)
    e, n, _ = home.to_local(first)
    bearing = math.degrees(math.atan2(e - end[0], n - end[1]))
    return abs((bearing - heading_deg + 180.0) % 360.0 - 180.0)


def first_sync(run, turns: str, *extra: str) -> tuple:
    """The vehicle with ``turns``, the daemon, its first smoothing (planned for 135°)."""
    v = run.add(start_vehicle(run.directory, scenario=scenario(run.directory, turns)))
    state = run.directory / "state"
    obs = Observer(v.ports[2])
    wait_booted(obs)
    start_daemon(run, v.ports[1], state, *extra)
    assert obs.poll(HANG_S, lambda o: smoothed(state) == 1 and planned_deg(state) is not None)
    assert near(planned_deg(state), 135.0), status(state)["launch_heading"]
    record = uploaded_record(state)
    return v, state, obs, record


def test_serve_replans_for_the_heading_the_vehicle_was_turned_to_on_the_ground(run) -> None:
    v, state, obs, first = first_sync(run, "  - {at_s: 20, by: 90, clock: uploaded}\n")
    try:
        assert obs.poll(HANG_S, lambda o: near(heading(o), 225.0))
        turned_sim, turned_wall = sim_time_s(obs), time.monotonic()
        assert obs.poll(HANG_S, lambda o: smoothed(state) == 2)
        took_sim, took_wall = sim_time_s(obs) - turned_sim, time.monotonic() - turned_wall
        print(f"turned 135° -> 225°: re-planned and verified {took_sim:.1f} s simulated "
              f"({took_wall:.2f} s wall) after the turn (hold 5 s)")
        s = status(state)
        assert near(planned_deg(state), 225.0), s["launch_heading"]
        assert s["launch_heading"]["planned"]["source"] == "vehicle"
        assert "re-planned for the launch heading 135° → 225°" in s["last_decision"]["detail"]
        new = uploaded_record(state)
        on_vehicle = mavsdk_download(v.ports[0])  # another MAVLink implementation reads it
        assert not ours_on(state, on_vehicle)  # the mission verified is the new one
        assert ours_on(state, first)  # which differs from the first upload
        # its first point lies straight ahead of a climb-out along 225°; the first
        # upload's did not (planned for 135°)
        assert ahead_of_climb_out_deg(new, 225.0) < 5.0, ahead_of_climb_out_deg(new, 225.0)
        assert ahead_of_climb_out_deg(first, 225.0) > 10.0
        shown = run_companion(run.directory, "status", ["status", "--state-dir", str(state)])
        assert shown.returncode == 0
        assert "heading:  upload planned for launch heading 225° (the vehicle's, on the " \
               "ground: GLOBAL_POSITION_INT.hdg), now 225°; at the planned heading" \
               in shown.stdout, shown.stdout
    finally:
        obs.close()
    v.stop()
    assert "companion: hdg 135->225, re-planned, verified" in said(v)


def said(v) -> list[str]:
    from .test_serve import said_to_the_vehicle

    return said_to_the_vehicle(v.tlog)


def test_serve_does_not_replan_while_armed_and_does_once_disarmed(run) -> None:
    """Turned 90° while armed (MANUAL, on the ground): nothing is uploaded however long it
    holds the heading; disarmed, the same heading is re-planned for (the watch was alive)."""
    v, state, obs, _ = first_sync(run, "  - {at_s: 5, by: 90, clock: armed}\n")
    try:
        assert obs.command(400, 1) == 0  # armed, in MANUAL: it stays on the ground
        assert obs.poll(HANG_S, lambda o: near(heading(o), 225.0))
        t0 = sim_time_s(obs)
        # 120 s of the vehicle's clock at 225°, armed: 24 times the hold
        assert obs.poll(HANG_S, lambda o: sim_time_s(o) > t0 + 120.0)
        assert smoothed(state) == 1, status(state)["decisions"]
        assert obs.poll(HANG_S, lambda o: "armed" in status(state).get(
            "launch_heading", {}).get("watch", ""))
        assert obs.command(400, 0) == 0  # disarmed
        assert obs.poll(HANG_S, lambda o: smoothed(state) == 2)
        assert near(planned_deg(state), 225.0)
    finally:
        obs.close()


#: swung about: 225° and 45° in turn, 3 s each (the hold is 5 s), 60 s, then back to 135°;
#: then, once the test has armed it (and disarmed it again), turned to 225° and held
SWING = "".join(f"  - {{at_s: {10 + 3 * k}, heading: {225 if k % 2 == 0 else 45}, "
                f"clock: uploaded}}\n" for k in range(20)) + \
    "  - {at_s: 70, heading: 135, clock: uploaded}\n" \
    "  - {at_s: 1, heading: 225, clock: armed}\n"


def test_serve_does_not_replan_while_the_heading_swings_about(run) -> None:
    v, state, obs, _ = first_sync(run, SWING)
    try:
        assert obs.poll(HANG_S, lambda o: near(heading(o), 45.0))  # swinging
        assert obs.poll(HANG_S, lambda o: near(heading(o), 135.0))  # back
        checks = status(state)["checks"]
        # three more checks (one at a time): a re-plan asked during the swing would be done
        assert obs.poll(HANG_S, lambda o: status(state)["checks"] >= checks + 3)
        assert smoothed(state) == 1, status(state)["decisions"]
        assert near(planned_deg(state), 135.0)
        assert obs.command(400, 1) == 0 and obs.command(400, 0) == 0  # the last turn's clock
        assert obs.poll(HANG_S, lambda o: smoothed(state) == 2)  # the held turn: re-planned
        assert near(planned_deg(state), 225.0)
    finally:
        obs.close()
