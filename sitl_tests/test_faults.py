"""Faults on the way to the vehicle: a reboot in the middle of an upload, a link losing 30 % of
its messages, an outage; and scripted ADS-B traffic. ``companion push`` (a separate process)
must end with a verified mission on the vehicle, the new one or the restored backup, and say
which; MAVSDK (an independent client) checks what the vehicle has."""

from __future__ import annotations

import json
import math

from companion.autopilot.storage import Dialect, mismatches
from companion.mission.demo_mission import HOME, demo_mission
from companion.mission.formats import read_file, write_plan
from companion.mission.model import Cmd, Frame, Mission, MissionItem, MissionSet
from companion.mission.protocol import Timeouts

from .harness import (
    HANG_S,
    PROMPT_S,
    SCENARIOS,
    Observer,
    from_mavsdk,
    mavsdk_gcs,
    mavsdk_items,
    run_companion,
    start_vehicle,
)

#: At 30 % loss each way a request/answer round trip fails half the time, so with the spec's
#: 5 retries per message a single item is lost for good with p = 0.51**6 ≈ 1.8 %, and a sync
#: moves ≈ 130 items: the client starts a timed-out transfer again (``--attempts``) and repeats
#: the restore until it verifies (companion/link/safe_write.py).

#: The lossy scenario's protocol clock: both ends' mission-protocol timers this many times
#: faster than the real ones (the vehicle's re-request and stall, ``companion sim
#: --protocol-speedup``; companion's resends, ``--resend-timeout``, the spec's 1.5 s divided
#: alike). On 127.0.0.1 every answer comes within milliseconds, so the real timers are only
#: waiting: the same exchanges, retries, re-runs and restores (the loss is per message, not per
#: second) take a fifth of the wall time (5–6 min before). Every other scenario runs at the
#: real intervals.
LOSSY_CLOCK = 5.0
LOSSY_RESEND_S = f"{Timeouts().default_s / LOSSY_CLOCK:g}"


def circle_mission(points: int = 24, radius_m: float = 400.0) -> Mission:
    """Home, takeoff, a circle of waypoints, RTL: a second, longer mission to push."""
    rel = Frame.GLOBAL_RELATIVE_ALT_INT
    base = demo_mission()
    items = [base[0], base[1]]
    for k in range(points):
        a = 2 * math.pi * k / points
        lat, lon, z = HOME.to_global((radius_m * math.sin(a), radius_m * math.cos(a), 150.0), rel)
        items.append(MissionItem(len(items), rel, Cmd.NAV_WAYPOINT, x=lat, y=lon, z=z))
    items.append(MissionItem(len(items), rel, Cmd.NAV_RETURN_TO_LAUNCH))
    return Mission(tuple(items))


def ground_station_upload(port: int, mission: Mission, attempts: int = 5) -> Mission:
    """MAVSDK uploads ``mission`` and downloads what the vehicle then has."""
    sdk, raw = mavsdk_gcs(port)
    try:
        for i in range(attempts):
            try:
                raw.upload_mission(mavsdk_items(mission))
                return from_mavsdk(raw.download_mission())
            except Exception:  # MAVSDK raises MissionRawError on NO_SPACE, timeouts
                if i == attempts - 1:
                    raise
    finally:
        sdk.destroy()
    raise AssertionError("unreachable")


def mavsdk_download(port: int, attempts: int = 5) -> Mission:
    sdk, raw = mavsdk_gcs(port)
    try:
        for i in range(attempts):
            try:
                return from_mavsdk(raw.download_mission())
            except Exception:
                if i == attempts - 1:
                    raise
    finally:
        sdk.destroy()
    raise AssertionError("unreachable")


def same(expected: Mission, got: Mission) -> bool:
    return not mismatches(expected, got, Dialect.ARDUPILOT)


def wait_booted(obs: Observer) -> None:
    assert obs.wait_heartbeat(), "no heartbeat from the vehicle"
    assert obs.poll(PROMPT_S, lambda o: o.conn.messages.get("HOME_POSITION") is not None)


def test_reboot_mid_upload_with_retries_ends_with_the_new_mission_verified(run) -> None:
    v = run.add(start_vehicle(run.directory, scenario=SCENARIOS / "reboot-mid-upload.yaml"))
    obs = Observer(v.ports[2])
    try:
        wait_booted(obs)
        assert same(demo_mission(), ground_station_upload(v.ports[0], demo_mission()))
        new = circle_mission()
        plan = write_plan(MissionSet(new), run.directory / "circle.plan")
        res = run_companion(run.directory, "push", [
            "push", str(plan), "--connect", f"udpout:127.0.0.1:{v.ports[1]}",
            "--state-dir", str(run.directory / "state")])
        assert res.returncode == 0, res.stdout + res.stderr
        assert "pushed and verified" in res.stdout
        assert same(new, mavsdk_download(v.ports[0]))
    finally:
        obs.close()
    v.stop()
    assert "reboot for 3 s" in v.out_path.read_text()


def test_reboot_mid_upload_restores_the_backup_and_says_so(run) -> None:
    v = run.add(start_vehicle(run.directory, scenario=SCENARIOS / "reboot-mid-upload.yaml"))
    obs = Observer(v.ports[2])
    try:
        wait_booted(obs)
        original = ground_station_upload(v.ports[0], demo_mission())
        assert same(demo_mission(), original)
        new = circle_mission()
        plan = write_plan(MissionSet(new), run.directory / "circle.plan")
        res = run_companion(run.directory, "push", [  # one attempt: no retry of the upload
            "push", str(plan), "--connect", f"udpout:127.0.0.1:{v.ports[1]}",
            "--state-dir", str(run.directory / "state"), "--attempts", "1"])
        assert res.returncode == 4, res.stdout + res.stderr
        assert "previous mission back" in res.stderr, res.stderr
        assert "verified against the backup" in res.stderr
        after = mavsdk_download(v.ports[0])
        assert same(demo_mission(), after), "the vehicle does not have the backup back"
        # what the vehicle flies is the whole previous mission, nothing of the new one
        assert obs.command(400, 1.0) == 0 and obs.command(176, 1.0, 10) == 0
        assert obs.poll(HANG_S, lambda o: o.mode == 11), f"no RTL; reached {obs.reached}"
        assert obs.reached == list(range(1, 9)), obs.reached
    finally:
        obs.close()
    v.stop()
    assert "reboot for 3 s" in v.out_path.read_text()
    rep = run_companion(run.directory, "replay", ["replay", str(v.tlog), "--json"])
    assert rep.returncode == 0, rep.stderr
    doc = json.loads(rep.stdout)
    assert doc["mission_items"] == len(demo_mission())
    # the circle's points are 400 m from home; the demo's corners (w1..w5) were flown
    corners = [w for w in doc["waypoints"] if 3 <= w["index"] <= 7]
    assert len(corners) == 5 and all(w["flown_closest_m"] < 40.0 for w in corners), corners


def test_outage_and_adsb_traffic(run) -> None:
    v = run.add(start_vehicle(run.directory, scenario=SCENARIOS / "outage-and-traffic.yaml"))
    obs = Observer(v.ports[2])
    times: list[int] = []
    intruders: dict[int, list] = {}

    def watch(o: Observer) -> bool:
        m = o.conn.messages.get("GLOBAL_POSITION_INT")
        if m is not None and (not times or m.time_boot_ms != times[-1]):
            times.append(m.time_boot_ms)
        a = o.conn.messages.get("ADSB_VEHICLE")
        if a is not None:
            intruders.setdefault(a.ICAO_address, []).append((a.lat, a.lon, a.altitude))
        return bool(times) and times[-1] > 45_000

    try:
        assert obs.wait_heartbeat()
        assert obs.poll(30.0, watch), f"telemetry stopped at {times[-1:]} ms"
    finally:
        obs.close()
    gaps = [(a, b) for a, b in zip(times, times[1:]) if b - a > 1000]
    assert len(gaps) == 1 and gaps[0][0] <= 20_000 and gaps[0][1] >= 40_000, gaps
    assert set(intruders) == {0xC0FFEE, 0x00BEEF}
    track = intruders[0xC0FFEE]
    assert track[0][:2] != track[-1][:2]  # it moves


def test_sync_over_a_30_percent_loss_link_flies_a_whole_verified_mission(run) -> None:
    """The vehicle boots with the demo mission; ``companion sync`` over a link losing 30 % of
    its messages ends with the smoothed mission verified (the README's promise: given the
    transfer re-runs of ``--attempts``); then the vehicle flies its NAV items in order to the
    end. The smoothed mission is 194 items since its arcs are planned at the look-ahead and its
    lead-in loop at 1.5 times that (104 before): at this loss a clean pass over 194 items is
    rare, and with every run of a download started from item 0, 20 attempts ran out in 2 of 3
    runs (185 items); a download's re-run now goes on from the items read before
    (``retrying``)."""
    v = run.add(start_vehicle(run.directory, scenario=SCENARIOS / "lossy-30-demo.yaml",
                              protocol_speedup=LOSSY_CLOCK))
    obs = Observer(v.ports[2])
    try:
        wait_booted(obs)
        res = run_companion(run.directory, "sync", [
            "sync", "--connect", f"udpout:127.0.0.1:{v.ports[1]}", "--json", "--attempts", "20",
            "--resend-timeout", LOSSY_RESEND_S, "--state-dir", str(run.directory / "state")],
            timeout_s=600.0)
        # read back what the vehicle has with companion pull and many transfer attempts:
        # MAVSDK's download gives up on a 38-item mission at this loss most of the time
        # (≈ 0.93^38); companion's re-runs go on from what was read; the flight log below
        # checks the vehicle's side independently
        pulled = run_companion(run.directory, "pull", [
            "pull", "--connect", f"udpout:127.0.0.1:{v.ports[0]}", "--attempts", "20",
            "--resend-timeout", LOSSY_RESEND_S, "-o", str(run.directory / "after.json")],
            timeout_s=600.0)
        assert pulled.returncode == 0, pulled.stderr
        after = read_file(run.directory / "after.json").mission
        assert res.returncode == 0, res.stderr
        doc = json.loads(res.stdout)
        assert doc["verified"] is True and len(after) == doc["uploaded_items"]
        assert not same(demo_mission(), after)  # the smoothed mission, not the original
        nav = [it.seq for it in after if it.command in (Cmd.NAV_TAKEOFF, Cmd.NAV_WAYPOINT)
               and it.seq > 0]
        assert obs.command(400, 1.0) == 0 and obs.command(176, 1.0, 10) == 0
        assert obs.poll(HANG_S, lambda o: o.mode == 11), f"no RTL; reached {obs.reached}"
        # MISSION_ITEM_REACHED can be lost on this link too; what arrives is in order and ends
        # with the last NAV item (the vehicle says so in its log as well)
        assert obs.reached == sorted(obs.reached) and set(obs.reached) <= set(nav)
    finally:
        obs.close()
    v.stop()
    log = v.out_path.read_text()
    for seq in nav:
        assert f"Reached waypoint #{seq} " in log, f"item {seq} was not flown"
    assert "Mission complete" in log
