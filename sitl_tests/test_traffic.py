"""Scripted traffic encounters (issue 13) against the simulated vehicle in its own process,
``companion serve`` with the replanner in another, a MAVSDK ground station and a pymavlink
observer: the demo mission flown in AUTO, ADS-B intruders timed from arming
(``sitl_tests/scenarios/traffic-*.yaml``).

The separation is measured from the vehicle's own tlog: every GLOBAL_POSITION_INT it sent
(10 Hz) against the intruder's ADSB_VEHICLE report before it, carried forward at its reported
velocity (the intruders fly straight lines), as a fraction of the protected volume
(150 m horizontally, 50 m vertically: < 1 is inside)."""

from __future__ import annotations

import math
from pathlib import Path

from pymavlink import mavutil

from companion.geometry.geodesy import LocalFrame
from companion.mission.demo_mission import demo_mission
from companion.sim.scenario import DEFAULT_HOME

from .harness import HANG_S, SCENARIOS, Observer, start_vehicle
from .test_faults import ground_station_upload, wait_booted
from .test_serve import ready, sim_time_s, start_daemon, status, stop_within

SPEEDUP = 5.0
RADIUS_M, HALF_HEIGHT_M = 150.0, 50.0
SENSOR_RANGE_M = 40.0
OWN_ICAO = 0xABCDEF
FRAME = LocalFrame(*DEFAULT_HOME)


def separations(tlog: Path) -> tuple[dict[int, float], list[tuple[float, tuple]]]:
    """Per intruder (ICAO), the least normalised separation from own ship; and own ship's
    track (tlog time, ENU position) while it flew."""
    log = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    last: dict[int, tuple[float, tuple, tuple]] = {}  # icao → (time, position, velocity)
    least: dict[int, float] = {}
    track = []
    while (m := log.recv_match(type=["GLOBAL_POSITION_INT", "ADSB_VEHICLE"])) is not None:
        t = m._timestamp
        if m.get_type() == "ADSB_VEHICLE":
            p = FRAME.to_local(m.lat / 1e7, m.lon / 1e7, m.altitude / 1000.0)
            hdg = math.radians(m.heading / 100.0)
            v = (m.hor_velocity / 100.0 * math.sin(hdg), m.hor_velocity / 100.0 * math.cos(hdg),
                 m.ver_velocity / 100.0)
            last[m.ICAO_address] = (t, p, v)
            continue
        if m.relative_alt < 5000:  # on the ground (or just launched)
            continue
        own = FRAME.to_local(m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0)
        track.append((t, own))
        for icao, (t0, p, v) in last.items():
            if t - t0 > 1.5:  # not heard for a while (a stale track): not measured
                continue
            q = [p[i] + v[i] * (t - t0) for i in range(3)]
            g = max(math.hypot(own[0] - q[0], own[1] - q[1]) / RADIUS_M,
                    abs(own[2] - q[2]) / HALF_HEIGHT_M)
            least[icao] = min(least.get(icao, math.inf), g)
    return least, track


def fly(run, scenario: str, *daemon_args: str, to_end: bool = True,
        config: str = "") -> tuple[Observer, Path]:
    """The demo mission uploaded by the ground station, the daemon started with
    ``daemon_args``, armed in AUTO; flown until the mission completes (``to_end``) or the
    encounter is past. The observer (closed) and the state directory."""
    v = run.add(start_vehicle(run.directory, scenario=SCENARIOS / scenario, speedup=SPEEDUP))
    state = run.directory / "state"
    cfg = run.directory / "serve.yaml"
    cfg.write_text(f"policy: off\n{config}")
    obs = Observer(v.ports[2])
    try:
        wait_booted(obs)
        ground_station_upload(v.ports[0], demo_mission())
        d = start_daemon(run, v.ports[1], state, "--config", str(cfg), *daemon_args)
        assert obs.poll(HANG_S, lambda o: ready(state)), d.logs()
        assert obs.command(176, 1.0, 10) == 0 and obs.command(400, 1.0) == 0  # AUTO, arm
        if to_end:
            done = obs.poll(400.0 / SPEEDUP * 2.0 + 60.0,
                            lambda o: any("Mission complete" in t for t in o.texts))
            assert done, obs.texts[-10:]
        else:  # the meeting is 120 s after arming: flown until 150 s simulated after it
            armed_at = sim_time_s(obs)
            assert obs.poll(150.0 / SPEEDUP + 30.0,
                            lambda o: sim_time_s(o) >= armed_at + 150.0), sim_time_s(obs)
        code, _ = stop_within(d)
        assert code == 0, d.logs()
    finally:
        obs.close()
    v.stop()
    return obs, state


def decisions(state: Path) -> dict:
    return status(state).get("decisions", {})


def test_a_head_on_intruder_enters_the_volume_without_the_replanner(run) -> None:
    _, state = fly(run, "traffic-head-on.yaml", "--no-replanner", to_end=False)
    least, _ = separations(run.directory / "vehicle.tlog")
    assert least[0xC0FFEE] < 1.0, least  # inside the protected volume
    assert not any(k.startswith("traffic") for k in decisions(state)), decisions(state)


def test_with_the_replanner_one_replan_keeps_it_outside_and_the_mission_is_flown_to_its_end(
        run) -> None:
    obs, state = fly(run, "traffic-head-on.yaml", "--replanner")
    least, track = separations(run.directory / "vehicle.tlog")
    assert least[0xC0FFEE] >= 1.0, least
    said = [t for t in obs.texts if "C0FFEE" in t]
    assert len(said) == 1 and said[0].endswith("; new verified"), obs.texts
    made = decisions(state)
    assert made.get("traffic-replan") == 1, made
    assert "traffic-fallback" not in made, made
    # every waypoint the replan did not pass at an offset is still within sensor range. The
    # last one is left out: it ends the mission (plain waypoints here, policy off), ArduPlane
    # takes it as reached inside WP_RADIUS (90 m; "Reached waypoint … dist 53m" with or without
    # a replan) and turns for home, so how near the plane comes to it is the RTL turn's and the
    # moment the flight's log stops, not the replanner's (25–41 m in the same mission's flights)
    (detail,) = [line for line in (run.directory / "serve.err").read_text().splitlines()
                 if "decision traffic-replan" in line]
    waypoints = [FRAME.to_local(it.x / 1e7, it.y / 1e7, it.z + DEFAULT_HOME[2])
                 for it in demo_mission().items[2:] if it.command == 16][:-1]
    closest = [min(math.dist(w, p) for _, p in track) for w in waypoints]
    print("closest approach to each waypoint, m:", [round(c, 1) for c in closest])
    missed = [i for i, c in enumerate(closest) if c > SENSOR_RANGE_M]
    assert len(missed) <= ("passed" in detail), (missed, detail)


def test_a_well_clear_intruder_a_stale_track_and_own_ships_echo_cause_no_replan(run) -> None:
    obs, state = fly(run, "traffic-no-conflict.yaml", "--replanner",
                     config=f"own_icao: {OWN_ICAO}\n")
    least, _ = separations(run.directory / "vehicle.tlog")
    assert least[0x00A1DE] > 2.0 and least[OWN_ICAO] < 0.1, least  # wide; the echo is us
    made = decisions(state)
    assert not any(k.startswith("traffic") for k in made), made
    assert not [t for t in obs.texts if "traffic" in t.lower() or "A1DE" in t], obs.texts


def test_the_pop_up_intruder_enters_the_volume_without_the_replanner(run) -> None:
    _, state = fly(run, "traffic-pop-up.yaml", "--no-replanner", to_end=False)
    least, _ = separations(run.directory / "vehicle.tlog")
    assert least[0x0BADA5] < 1.0, least


def test_a_pop_up_intruder_is_met_by_the_commanded_loiter_and_the_mission_then_resumes(
        run) -> None:
    obs, state = fly(run, "traffic-pop-up.yaml", "--replanner")  # flown to "Mission complete"
    least, _ = separations(run.directory / "vehicle.tlog")
    made = decisions(state)
    said = [t for t in obs.texts if "0BADA5" in t or "traffic clear" in t]
    print("separation", least, "decisions", made, "said", said)
    assert made.get("traffic-fallback") == 1 and "traffic-replan" not in made, made
    assert made.get("traffic-resume") == 1, made
    assert any(t.endswith("no fix ahead, loiter; commanded") for t in said), said
    assert any(t.endswith("traffic clear; AUTO taken") for t in said), said
    assert least[0x0BADA5] >= 1.0, least  # the loiter kept it outside the protected volume
