"""``companion demo`` end to end (the README's first command), and the ground-station-then-
``companion sync`` scenario."""

from __future__ import annotations

import json

from companion.mission.demo_mission import demo_mission
from companion.mission.model import Cmd

from .harness import Observer, run_companion, start_vehicle
from .test_faults import ground_station_upload, mavsdk_download, same, wait_booted


def test_demo_json(run) -> None:
    plot = run.directory / "demo.png"
    res = run_companion(run.directory, "demo", ["demo", "--json", "--plot", str(plot),
                                                "--out", str(run.directory / "demo")])
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["verified"] is True
    assert doc["original_items"] == len(demo_mission())
    assert doc["uploaded_items"] > doc["original_items"]
    corners = [w["index"] for w in doc["waypoints"]]
    # the lead-in after the takeoff (a reversal: a loop) and w1..w5; w6 is kept (RTL follows)
    assert [c for c in corners if c != 2] == [3, 4, 5, 6, 7] and set(corners) <= set(range(2, 8))
    for w in doc["waypoints"]:
        if w["index"] == 2:
            continue  # the lead-in loop: not one of the Tracking corners the bound is held to
        # issue 5 fidelity: at the autopilot's default settings every corner is flown within
        # 5 m of its planned closest approach (param2 as a look-ahead, autopilot-facts.md)
        assert abs(w["flown_closest_m"] - w["planned_closest_m"]) <= 5.0, w
    assert 3.0 < doc["cross_track_m"]["rms"] < 20.0  # the verdict: NAVL1_PERIOD 15 swings wide
    for w in doc["waypoints"]:  # sync's computed expectation, held to the vehicle's flight
        assert abs(w["predicted_closest_m"] - w["flown_closest_m"]) <= 1.5, w
    predicted = doc["predicted_cross_track_m"]["rms"]
    assert abs(predicted - doc["cross_track_m"]["rms"]) <= 0.15 * doc["cross_track_m"]["rms"]
    assert doc["cross_track_m"]["max"] < 80.0
    assert plot.stat().st_size > 0
    assert {p["type"] for p in doc["path"]} == {"line", "arc"}


def demo_json(run, *extra: str) -> dict:
    res = run_companion(run.directory, "demo", ["demo", "--json", "--out",
                                                str(run.directory / "demo"), *extra])
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)


def test_demo_with_the_recommended_period_tracks_within_3_m_rms(run) -> None:
    doc = demo_json(run, "--param", "NAVL1_PERIOD=6")
    assert doc["guidance"]["crosstrack_ok"] is True and not doc["guidance"]["fixes"]
    for w in doc["waypoints"]:
        assert abs(w["flown_closest_m"] - w["planned_closest_m"]) <= 5.0, w
    assert doc["cross_track_m"]["rms"] <= 3.0


def test_plain_mission_baseline_misses_its_waypoints(run) -> None:
    doc = demo_json(run, "--no-sync")
    assert doc["uploaded_items"] == doc["original_items"] == len(demo_mission())
    misses = [w["flown_closest_m"] for w in doc["waypoints"] if w["index"] in (4, 5, 6, 7)]
    assert len(misses) == 4 and min(misses) > 10.0  # real ArduPlane: 16–22 m


def test_demo_text_prints_the_table(run) -> None:
    res = run_companion(run.directory, "demo", ["demo", "--out", str(run.directory / "demo"),
                                                "--speedup", "60"])
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    header = next(i for i, line in enumerate(lines)
                  if line.split() == ["waypoint", "kind", "planned", "m", "expected", "m",
                                      "flown", "m"])
    rows = [line.split() for line in lines[header + 1:header + 7]]
    rows = [r for r in rows if len(r) == 5 and r[0].isdigit()]
    assert [int(r[0]) for r in rows if r[0] != "2"] == [3, 4, 5, 6, 7]
    assert any(line.startswith("expected: corners within") for line in lines)
    assert {r[1] for r in rows} <= {"straight", "simple", "gamma1", "gamma2", "loop"}
    assert any(line.startswith("cross-track against the planned path") for line in lines)


def test_ground_station_upload_then_companion_sync(run) -> None:
    v = run.add(start_vehicle(run.directory))
    obs = Observer(v.ports[2])
    try:
        wait_booted(obs)
        original = ground_station_upload(v.ports[0], demo_mission())
        assert same(demo_mission(), original)
        res = run_companion(run.directory, "sync", [
            "sync", "--connect", f"udpout:127.0.0.1:{v.ports[1]}", "--json",
            "--sensor-range", "40"])
        assert res.returncode == 0, res.stderr
        doc = json.loads(res.stdout)
        assert doc["verified"] is True and doc["original_items"] == len(original)
        after = mavsdk_download(v.ports[0])
        assert len(after) == doc["uploaded_items"]
        last = max(it.seq for it in after if it.command == Cmd.NAV_WAYPOINT)
        assert obs.command(400, 1.0) == 0 and obs.command(176, 1.0, 10) == 0
        assert obs.poll(60.0, lambda o: last in o.reached), obs.reached
    finally:
        obs.close()
    v.stop()
    plan = run.directory / "sync.json"
    plan.write_text(res.stdout)
    rep = run_companion(run.directory, "replay", ["replay", str(v.tlog), "--plan", str(plan),
                                                  "--json"])
    assert rep.returncode == 0, rep.stderr
    flown = json.loads(rep.stdout)
    assert [w["index"] for w in flown["waypoints"]] == [w["index"] for w in doc["waypoints"]]
    for w in flown["waypoints"]:
        assert abs(w["flown_closest_m"] - w["planned_closest_m"]) < 25.0, w
