"""The end-to-end scenarios against a real ArduPlane SITL (``ARDUPILOT_SITL``, docs/real-sitl.md):
the real autopilot, not our model of it, is the judge.

``companion`` runs as a separate process on the SITL's ``SERIAL0``; the test's own pymavlink
ground station (:class:`~.ardupilot.Station`, on ``SERIAL1``) uploads the starting missions,
reads back what the vehicle has, flies it and records the tlog that ``companion replay`` reads.
Each test prints its numbers (exit codes, per-corner closest approach, cross-track) and keeps
its artefacts in ``sitl_tests/artifacts/<test>/``.
"""

from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from companion.geometry.tracking import as_pieces, crosstrack_m
from companion.link.flight_log import nav_points, nearest_item_seq, read_tlog
from companion.mission.formats import read_file, read_plan, write_items_json, write_plan
from companion.mission.model import Cmd, Frame, Mission, MissionItem, MissionSet
from tests.udp_proxy import LossyUdpProxy

from ..harness import REPO, Finished, ProxyThread, free_udp_port, run_companion
from ..test_faults import circle_mission as faults_circle
from .ardupilot import (
    BOOT_BANNER,
    RTL,
    ArduPlaneSitl,
    RebootMidUpload,
    Station,
    sitl_binary,
    start_sitl,
)

pytestmark = pytest.mark.skipif(
    sitl_binary() is None,
    reason="ARDUPILOT_SITL is not set (the path of an arduplane SITL binary; docs/real-sitl.md)")

TRACKING = REPO / "missions" / "demo.plan"  # the Tracking mission of the real flights
W1_SEQ, W6_SEQ = 3, 8  # its w1 and w6 (after home, takeoff and the lead-in)
STORAGE = REPO / "tests" / "data" / "ardupilot-storage.json"
#: The frame ArduPlane hands back for an ``_INT`` frame (seen on SITL; autopilot-facts.md).
WITHOUT_INT = {Frame.GLOBAL_INT: Frame.GLOBAL, Frame.GLOBAL_RELATIVE_ALT_INT:
               Frame.GLOBAL_RELATIVE_ALT, Frame.GLOBAL_TERRAIN_ALT_INT: Frame.GLOBAL_TERRAIN_ALT}
FIELDS = ("frame", "command", "param1", "param2", "param3", "param4", "x", "y", "z")


def boot(run, **kw) -> tuple[ArduPlaneSitl, Station]:
    sitl = run.add(start_sitl(run.directory, **kw))
    station = Station(sitl.url(1), tlog=run.directory / "station.tlog")
    station.connect()
    return sitl, station


def stored_as_sent(mission: Mission) -> list[tuple]:
    """What ArduPlane hands back for plain waypoint missions with whole-centimetre altitudes
    (no rounding involved): the frame without ``_INT`` (frame 0 for RTL, which has no
    location), the rest as sent; home is the vehicle's own."""
    return [(0 if it.command == Cmd.NAV_RETURN_TO_LAUNCH else WITHOUT_INT.get(it.frame, it.frame),
             it.command, it.x, it.y, it.z) for it in list(mission)[1:]]


def positions(mission: Mission) -> list[tuple]:
    return [(it.frame, it.command, it.x, it.y, it.z) for it in list(mission)[1:]]


def companion(run, name: str, *args: str, timeout_s: float = 300.0):
    res = run_companion(run.directory, name, list(args), timeout_s=timeout_s)
    print(f"companion {' '.join(args)} -> exit {res.returncode}")
    return res


def test_pull(run) -> None:
    sitl, station = boot(run)
    mission = read_plan(TRACKING).mission
    assert station.upload(mission) == 0
    out = run.directory / "pulled.json"
    res = companion(run, "pull", "pull", "--connect", sitl.url(0), "-o", str(out))
    assert res.returncode == 0, res.stderr
    pulled = read_file(out).mission
    assert positions(pulled) == stored_as_sent(mission)
    # what the vehicle has, read by our own client (home aside: disarmed, ArduPlane keeps
    # moving it to its current position estimate, a few 1e-7 degrees)
    assert pulled.items[1:] == station.download().items[1:]
    home = pulled[0]  # the vehicle's home, near the --home given (its EKF origin)
    assert abs(home.x + 353632622) <= 2 and abs(home.y - 1491652374) <= 2, home
    assert abs(home.z - 584.0) < 1.0, home


def storage_rows() -> list[dict]:
    return json.loads(STORAGE.read_text())["rows"]


def item_of(row: dict, seq: int, key: str = "sent") -> MissionItem:
    r = row[key]
    return MissionItem(seq, r["frame"], r["command"], param1=_nan(r["param1"]),
                       param2=_nan(r["param2"]), param3=_nan(r["param3"]),
                       param4=_nan(r["param4"]), x=r["x"], y=r["y"], z=_nan(r["z"]),
                       mission_type=r["mission_type"])


def _nan(v: float | None) -> float:
    return float("nan") if v is None else float(v)


def every_kind() -> tuple[MissionSet, dict[int, list[dict]]]:
    """Every accepted row of the storage data (128 items uploaded one by one to a real
    ArduPlane): the mission rows after a home item, the fence and rally rows as their own lists.
    Also the rows by mission_type, in list order, to compare with what comes back."""
    rows = [r for r in storage_rows() if r["ack"] == 0]
    by_type = {t: [r for r in rows if r["sent"]["mission_type"] == t] for t in (0, 1, 2)}
    home = MissionItem(0, Frame.GLOBAL, Cmd.NAV_WAYPOINT, x=-353632622, y=1491652374, z=584.0)
    mission = Mission((home, *(item_of(r, i + 1) for i, r in enumerate(by_type[0]))))
    fence = Mission(tuple(item_of(r, i) for i, r in enumerate(by_type[1])), 1)
    rally = Mission(tuple(item_of(r, i) for i, r in enumerate(by_type[2])), 2)
    return MissionSet(mission, fence, rally), by_type


def row_fields(row: dict) -> tuple:
    s = row["stored"]
    return tuple(_nan(s[f]) if f not in ("frame", "command", "x", "y") else s[f]
                 for f in FIELDS)


def item_fields(it: MissionItem) -> tuple:
    return tuple(getattr(it, f) for f in FIELDS)


def same_fields(a: tuple, b: tuple) -> bool:
    return all((x != x and y != y) or x == y for x, y in zip(a, b, strict=True))


def test_push_every_item_kind_of_the_storage_data_ends_verified(run) -> None:
    """Every accepted row of the storage data in one mission (and the fence and rally rows):
    uploaded by our own client, the real autopilot keeps each item as that row's ``stored``
    says (so the data holds for a whole mission, not just [home, item]); ``companion push`` of
    the same file must then end verified, leaving exactly that on the vehicle."""
    sitl, station = boot(run)
    ms, by_type = every_kind()
    lists = (ms.mission, ms.fence, ms.rally)
    assert [station.upload(m) for m in lists] == [0, 0, 0]
    kept = [station.download(t) for t in (0, 1, 2)]
    wrong = [f"{['mission', 'fence', 'rally'][t]} {r['name']!r}: vehicle {item_fields(it)}, "
             f"data {row_fields(r)}"
             for t in (0, 1, 2)
             for r, it in zip(by_type[t], list(kept[t])[1 if t == 0 else 0:], strict=True)
             if not same_fields(item_fields(it), row_fields(r))]
    assert not wrong, "\n".join(wrong)
    assert station.upload(read_plan(TRACKING).mission) == 0  # something else on the vehicle
    path = write_items_json(ms, run.directory / "every-kind.json")
    res = companion(run, "push", "push", str(path), "--connect", sitl.url(0),
                    "--state-dir", str(run.directory / "state"))
    print(res.stdout, res.stderr)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "pushed and verified" in res.stdout
    after = [station.download(t) for t in (0, 1, 2)]
    assert after[0].items[1:] == kept[0].items[1:] and after[1:] == kept[1:]


def test_sync_verifies_and_a_second_sync_changes_nothing(run) -> None:
    sitl, station = boot(run)
    original = read_plan(TRACKING).mission
    assert station.upload(original) == 0
    state = str(run.directory / "state")
    res = companion(run, "sync", "sync", "--connect", sitl.url(0), "--json",
                    "--sensor-range", "40", "--state-dir", state)
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["verified"] is True and doc["original_items"] == len(original)
    after = station.download()
    assert len(after) == doc["uploaded_items"] > len(original)
    again = companion(run, "sync2", "sync", "--connect", sitl.url(0), "--json",
                      "--state-dir", state)
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["already_synced"] is True
    assert station.download().items[1:] == after.items[1:]


def fly_synced(run, period_s: float | None) -> dict:
    """Ground station uploads the Tracking mission; ``companion sync`` (sensor range 40 m) at
    the vehicle's settings; the plane is armed, put in AUTO, takes off, flies the mission to
    its RTL; ``companion replay`` compares the recorded flight with sync's plan."""
    sitl, station = boot(run)
    if period_s is not None:
        station.set_param("NAVL1_PERIOD", period_s)
    assert station.upload(read_plan(TRACKING).mission) == 0
    station.download()  # the original in the tlog: replay finds sync's corners by its seqs
    res = companion(run, "sync", "sync", "--connect", sitl.url(0), "--json",
                    "--sensor-range", "40", "--state-dir", str(run.directory / "state"))
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["verified"] is True
    plan = run.directory / "sync.json"
    plan.write_text(res.stdout)
    uploaded = station.download()  # and the mission flown
    assert len(uploaded) == doc["uploaded_items"]
    last = max(it.seq for it in uploaded if it.command == Cmd.NAV_WAYPOINT)
    station.arm_and_auto()
    assert station.poll(600.0, lambda o: last in o.reached and o.mode == RTL), \
        f"the mission was not flown to its end (item {last}, then RTL); reached " \
        f"{station.reached}, mode {station.mode}"
    station.close()
    rep = companion(run, "replay", "replay", str(run.directory / "station.tlog"), "--plan",
                    str(plan), "--json", "--plot", str(run.directory / "track.png"))
    assert rep.returncode == 0, rep.stderr
    flown = json.loads(rep.stdout)
    (run.directory / "replay.json").write_text(rep.stdout)
    forecast = {w["index"]: w["predicted_closest_m"] for w in doc["waypoints"]}
    print(f"NAVL1_PERIOD {period_s or 'default'}: corner planned / flown / forecast m")
    for w in flown["waypoints"]:
        print(f"  {w['index']}: {w['planned_closest_m']:.2f} / {w['flown_closest_m']:.2f} / "
              f"{forecast[w['index']]:.2f}")
    print(f"  cross-track (replay's window) max {flown['cross_track_m']['max']:.2f} m, "
          f"RMS {flown['cross_track_m']['rms']:.2f} m")
    flown["tracking_m"] = tracking_crosstrack(run.directory / "station.tlog", doc)
    print(f"  cross-track w1 to w6 max {flown['tracking_m']['max']:.2f} m, "
          f"RMS {flown['tracking_m']['rms']:.2f} m")
    print(f"  sync said: {doc['guidance']['verdict']}")
    assert [w["index"] for w in flown["waypoints"]] == [w["index"] for w in doc["waypoints"]]
    flown["sync"] = doc
    return flown


def tracking_crosstrack(tlog: Path, doc: dict) -> dict[str, float]:
    """Cross-track (horizontal) against sync's planned pieces of the flown stretch from reaching
    the uploaded point standing for w1 to reaching the one for w6: the comparison of the real
    Tracking flights (``replay``'s own window may start earlier, at the run's first point,
    where the plane arrives from its takeoff). With the project's flight-log and tracking
    code."""
    flight = read_tlog(tlog)
    corners = dict(nav_points(flight, flight.missions[0].mission))  # the original, by seq
    a, b = (nearest_item_seq(flight, flight.mission, corners[s]) for s in (W1_SEQ, W6_SEQ))
    assert a is not None and b is not None
    span = flight.between(a, b)
    assert span is not None, f"items {a} and {b} were not both reached"
    xt = crosstrack_m(flight.track[span[0]:span[1] + 1], as_pieces(doc["path"]))
    return {"max": float(xt.max()), "rms": float(np.sqrt(np.mean(xt * xt)))}


def forecast_misses(flown: dict) -> list[str]:
    """Where sync's forecast (the items flown by companion's ArduPlane models) misses the real
    flight by more than issue 8 allows the simulator: 3 m per corner, 20 % in cross-track RMS.
    Forecast and flight are measured over the same window, by the same rule
    (``predict._window`` and ``replay``'s ``window_seqs``): from reaching the uploaded item
    nearest the first corner (for the Tracking mission the lead-in, so its loop is in it) to
    reaching the one nearest the path's end. The w1–w6 figure (``tracking_m``) is the real
    flights' own comparison and is not forecast."""
    doc = flown["sync"]
    predicted = {w["index"]: w["predicted_closest_m"] for w in doc["waypoints"]}
    out = [f"corner {w['index']}: forecast {predicted[w['index']]:.2f} m, flown "
           f"{w['flown_closest_m']:.2f} m" for w in flown["waypoints"]
           if abs(w["flown_closest_m"] - predicted[w["index"]]) > 3.0]
    rms, real = doc["predicted_cross_track_m"]["rms"], flown["cross_track_m"]["rms"]
    print(f"  sync's forecast: {doc['prediction']['verdict']}; real RMS {real:.2f} m")
    if abs(rms - real) > 0.2 * real:
        out.append(f"cross-track RMS: forecast {rms:.2f} m, flown {real:.2f} m")
    return out


def test_sync_and_fly_the_tracking_mission_at_the_defaults(run) -> None:
    flown = fly_synced(run, None)
    # issue 14's acceptance: every corner within 3 m of plan, cross-track RMS ≤ 4 m (real
    # flights of this sync since the arcs and loops are planned at the L1 look-ahead: worst
    # corner 2.1 m; RMS 3.14–3.17 m; before 2.95 m / 5.80 m)
    for w in flown["waypoints"]:
        assert abs(w["flown_closest_m"] - w["planned_closest_m"]) <= 3.0, w
    assert flown["cross_track_m"]["rms"] <= 4.0
    misses = forecast_misses(flown)
    assert not misses, misses


def test_sync_and_fly_the_tracking_mission_at_navl1_period_7(run) -> None:
    flown = fly_synced(run, 7.0)
    for w in flown["waypoints"]:
        assert abs(w["flown_closest_m"] - w["planned_closest_m"]) <= 5.0, w
    assert flown["tracking_m"]["rms"] <= 6.0  # real flights of this sync: 2.8–3.6 m
    misses = forecast_misses(flown)
    assert not misses, misses


def push_through_a_reboot(run, *extra: str) -> tuple[ArduPlaneSitl, Station, Finished]:
    """``companion push`` of a 43-item circle mission on SERIAL2 (UDP, through a proxy that
    sends the vehicle MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN after the tenth item of the upload),
    the vehicle having the Tracking mission; the real SITL reboots. Our client is connected
    again afterwards (the reboot closed its TCP link)."""
    listen, server = free_udp_port(), free_udp_port()
    with ProxyThread(RebootMidUpload(listen, server)) as proxy:
        sitl, station = boot(run, udp_serial2=listen)
        assert station.upload(read_plan(TRACKING).mission) == 0
        plan = write_plan(MissionSet(circle_mission()), run.directory / "circle.plan")
        res = companion(run, "push", "push", str(plan), "--connect", f"udpin:127.0.0.1:{server}",
                        "--state-dir", str(run.directory / "state"), *extra)
    print(res.stdout, res.stderr)
    assert proxy.proxy.rebooted_at_item is not None, "the upload never reached item 10"
    print(f"reboot sent after item {proxy.proxy.rebooted_at_item} of the upload")
    assert sitl.out_path.read_text().count(BOOT_BANNER) >= 2, "the SITL did not reboot"
    station.close()
    station = Station(sitl.url(1))
    station.connect()
    return sitl, station, res


def test_reboot_in_the_middle_of_an_upload_ends_with_the_new_mission_verified(run) -> None:
    """The upload is started again after the reboot and ends verified."""
    _, station, res = push_through_a_reboot(run)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "pushed and verified" in res.stdout
    assert positions(station.download()) == stored_as_sent(circle_mission())


def test_reboot_in_the_middle_of_an_upload_without_retries_restores_and_says_so(run) -> None:
    """With one attempt, the push restores the previous mission, verifies it and says so."""
    _, station, res = push_through_a_reboot(run, "--attempts", "1")
    assert res.returncode == 4, res.stdout + res.stderr
    assert "previous mission back" in res.stderr and "verified against the backup" in \
        res.stderr, res.stderr
    assert positions(station.download()) == stored_as_sent(read_plan(TRACKING).mission)


def test_sync_over_a_link_losing_30_percent_ends_verified_or_restored(run) -> None:
    """``companion sync`` of the Tracking mission over SERIAL2 through a proxy dropping 30 % of
    the datagrams each way (and duplicating and reordering some), SITL at speedup 1 so that
    its protocol timeouts are the real ones: the smoothed mission verified, or the original
    restored and said so; never unknown. Our client then reads what the vehicle has."""
    listen, server = free_udp_port(), free_udp_port()
    original = read_plan(TRACKING).mission
    state = run.directory / "state"
    with ProxyThread(LossyUdpProxy(listen, server, drop=0.3)) as proxy:
        sitl, station = boot(run, udp_serial2=listen, speedup=1)
        assert station.upload(original) == 0
        res = companion(run, "sync", "sync", "--connect", f"udpin:127.0.0.1:{server}",
                        "--json", "--state-dir", str(state), timeout_s=900.0)
    print(f"proxy: {proxy.proxy.counts}")
    print(res.stderr)
    after = station.download()
    if res.returncode == 0:
        doc = json.loads(res.stdout)
        assert doc["verified"] is True and len(after) == doc["uploaded_items"]
        record = read_file(state / "synced" / "sys1-uploaded.json").mission
        assert after.items[1:] == record.items[1:]
    else:  # restored because of the link, never because what was read back differed
        assert res.returncode == 4 and "NOT known" not in res.stderr, res.stderr
        assert not re.search(r"item \d+: \w+ \S+ != ", res.stderr), res.stderr
        assert "previous mission back" in res.stderr or \
            "still has its previous mission" in res.stderr, res.stderr
        assert positions(after) == stored_as_sent(original)


def circle_mission(points: int = 40) -> Mission:
    """The fault tests' circle (takeoff, 40 waypoints 400 m about home, RTL) at 150 m exactly,
    so that the vehicle keeps every altitude as sent (:func:`stored_as_sent`)."""
    return Mission(tuple(replace(it, z=150.0) if it.command == Cmd.NAV_WAYPOINT and it.seq > 0
                         else it for it in faults_circle(points)))


def test_serve_records_the_heading_and_a_vehicle_standing_still_is_not_replanned(run) -> None:
    """``serve`` smooths the Tracking mission and records the launch heading read (the SITL's
    ``--home`` heading, 0°); the real autopilot's settled yaw, standing still for 60 s of its
    clock (the heading watch's 5 s hold twelve times over), makes no re-plan. (With
    ``--heading-replan 0.1`` it does: the yaw moved 0.1° → 0.4°, a second upload.)"""
    from ..test_serve import start_daemon, status
    from ..test_serve_heading import near, planned_deg

    sitl, station = boot(run)
    assert station.upload(read_plan(TRACKING).mission) == 0
    state = run.directory / "state"
    start_daemon(run, sitl.port(0), state, scheme="tcp")
    assert station.poll(300.0, lambda o: status(state).get("decisions", {}).get("smoothed"))
    assert near(planned_deg(state), 0.0, 2.0), status(state)["launch_heading"]
    t0, checks = station.conn.messages["GLOBAL_POSITION_INT"].time_boot_ms, \
        status(state)["checks"]
    assert station.poll(300.0, lambda o: o.conn.messages["GLOBAL_POSITION_INT"].time_boot_ms
                        > t0 + 60_000 and status(state)["checks"] >= checks + 3)
    s = status(state)
    print(f"standing still: {s['launch_heading']}, decisions {s['decisions']}")
    assert s["decisions"] == {"smoothed": 1, "ours": 1}, s["decisions"]
    assert s["launch_heading"]["watch"] == "at the planned heading", s["launch_heading"]
