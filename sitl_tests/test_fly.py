"""A ground station (MAVSDK MissionRaw) uploads the demo mission to the simulated vehicle, the
vehicle flies it in AUTO, and the recorded tlog shows what was on the vehicle and was flown."""

from __future__ import annotations

import json

import numpy as np
import pytest

from companion.link.flight_log import read_tlog
from companion.mission.demo_mission import FIRST_WAYPOINT_ITEM
from companion.mission.formats import read_plan
from companion.mission.model import Cmd

from .harness import (
    HANG_S,
    PROMPT_S,
    REPO,
    Observer,
    from_mavsdk,
    mavsdk_gcs,
    mavsdk_items,
    run_companion,
    start_vehicle,
)
from .test_demo_and_sync import README_TOLERANCE_M, check_row, readme_rows

DEMO = REPO / "missions" / "demo.plan"
AUTO, RTL = 10, 11


def _wait_home(obs: Observer) -> None:
    assert obs.wait_heartbeat(), "no heartbeat from the vehicle"
    # the vehicle answers NO_SPACE until home is set: wait for HOME_POSITION
    assert obs.poll(PROMPT_S, lambda o: o.conn.messages.get("HOME_POSITION") is not None)


def fly(obs: Observer, last_seq: int, timeout_s: float = HANG_S) -> None:
    assert obs.command(400, 1.0) == 0, "arming refused"
    assert obs.command(176, 1.0, AUTO) == 0, "AUTO refused"
    assert obs.poll(timeout_s, lambda o: last_seq in o.reached), \
        f"the vehicle did not reach item {last_seq}; reached {obs.reached}"
    assert obs.poll(10.0, lambda o: o.mode == RTL), "no RTL after the mission"


def cross_track_from_w1(tlog, last_seq: int) -> tuple[float, float]:
    """RMS and max horizontal distance (m) of the flown track, from reaching w1 (item
    FIRST_WAYPOINT_ITEM) to reaching ``last_seq``, to the legs between the NAV_WAYPOINT items
    the vehicle held: the stretch and the plan of the README's demo rows, computed here from
    the position reports (brute force over every leg, not the tracking module's index)."""
    flight = read_tlog(tlog)
    span = flight.between(FIRST_WAYPOINT_ITEM, last_seq)
    assert span is not None, f"the log does not show items {FIRST_WAYPOINT_ITEM}…{last_seq} reached"
    p = np.asarray(flight.track[span[0]:span[1] + 1])[:, None, :2]
    legs = np.asarray([flight.local(it) for it in flight.mission
                       if it.seq > 0 and it.command == Cmd.NAV_WAYPOINT])[:, :2]
    a, ab = legs[:-1], legs[1:] - legs[:-1]
    t = np.clip(((p - a) * ab).sum(axis=2) / (ab * ab).sum(axis=1), 0.0, 1.0)
    d = np.linalg.norm(p - (a + t[..., None] * ab), axis=2).min(axis=1)
    return float(np.sqrt(np.mean(d * d))), float(d.max())


def test_mavsdk_upload_then_fly(run) -> None:
    mission = read_plan(DEMO).mission
    v = run.add(start_vehicle(run.directory))
    obs = Observer(v.ports[2])
    try:
        _wait_home(obs)
        sdk, raw = mavsdk_gcs(v.ports[0])
        try:
            raw.upload_mission(mavsdk_items(mission))
            back = from_mavsdk(raw.download_mission())
        finally:
            sdk.destroy()
        assert len(back) == len(mission)
        # ArduPilot's forms: home is the vehicle's, frames without _INT, positions exact
        for a, b in zip(list(mission)[1:], list(back)[1:]):
            assert (a.command, a.x, a.y, a.z) == (b.command, b.x, b.y, b.z)
        last_wp = max(it.seq for it in mission if it.command == Cmd.NAV_WAYPOINT)
        fly(obs, last_wp)
    finally:
        obs.close()
    v.stop()
    rep = run_companion(run.directory, "replay", ["replay", str(v.tlog), "--json",
                                                  "--plot", str(run.directory / "track.png")])
    assert rep.returncode == 0, rep.stderr
    doc = json.loads(rep.stdout)
    assert doc["mission_items"] == len(mission)
    assert (run.directory / "track.png").stat().st_size > 0
    wps = {w["index"]: w for w in doc["waypoints"]}
    assert all(wps[seq]["planned_closest_m"] < 1e-6 for seq in range(3, last_wp))
    # the plain mission flown at the default settings: the README's `--no-sync` demo row,
    # corners and cross-track (the replay's covers the whole log: the row's runs from w1)
    row = readme_rows()[("--no-sync",)]
    check_row(doc, row, crosstrack=False)
    rms, top = cross_track_from_w1(v.tlog, last_wp)
    assert rms == pytest.approx(row.crosstrack_rms_m, abs=README_TOLERANCE_M), (rms, row)
    assert top == pytest.approx(row.crosstrack_max_m, abs=README_TOLERANCE_M), (top, row)
    assert set(range(3, last_wp + 1)) <= set(doc["reached"])


def test_mavsdk_over_tcp(run) -> None:
    v = run.add(start_vehicle(run.directory, links=1, tcp=True))
    tcp = v.tcp_port
    assert tcp is not None
    obs = Observer(v.ports[0])
    try:
        _wait_home(obs)
        sdk, raw = mavsdk_gcs(tcp, "tcpout")
        try:
            mission = read_plan(DEMO).mission
            raw.upload_mission(mavsdk_items(mission))
            assert len(from_mavsdk(raw.download_mission())) == len(mission)
        finally:
            sdk.destroy()
    finally:
        obs.close()
