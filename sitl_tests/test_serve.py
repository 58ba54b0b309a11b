"""``companion serve`` against the simulated vehicle, as on a real MAV: the ground station
(MAVSDK) on one of the vehicle's links (SERIAL0), the daemon on another (SERIAL2), a pymavlink
observer on a third. The daemon sees none of the ground station's transfer, only
``MISSION_CURRENT.total`` changing, and must still smooth every upload exactly once."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from companion.autopilot.storage import Dialect, mismatches
from companion.mission.demo_mission import demo_mission
from companion.mission.formats import read_items_json
from companion.mission.model import Mission
from tests.udp_proxy import LossyUdpProxy

from .harness import HANG_S, Observer, Proc, ProxyThread, free_udp_port, start_vehicle
from .test_faults import circle_mission, ground_station_upload, mavsdk_download, wait_booted

#: Wall seconds the plane may take for the rest of a mission flown at the vehicle's 5×
#: (the circle below: under a minute on an idle machine): a guard against a hang, as HANG_S.
FLIGHT_S = 2 * HANG_S


def start_daemon(run, port: int, state: Path, *extra: str, name: str = "serve",
                 scheme: str = "udpout") -> Proc:
    argv = [sys.executable, "-m", "companion.cli", "serve", "--connect",
            f"{scheme}:127.0.0.1:{port}", "--state-dir", str(state), "--check-interval", "1",
            *extra]
    return run.add(Proc(name, argv, run.directory).start())


def status(state: Path) -> dict:
    path = state / "status.json"
    return json.loads(path.read_text()) if path.exists() else {}


def wait_until(what: Callable[[], bool], timeout_s: float, step_s: float = 0.02) -> float:
    """Poll ``what`` until true; the wall seconds it took (fails after ``timeout_s``)."""
    t0 = time.monotonic()
    while not what():
        assert time.monotonic() - t0 < timeout_s, "timed out"
        time.sleep(step_s)
    return time.monotonic() - t0


def smoothed(state: Path) -> int:
    return status(state).get("decisions", {}).get("smoothed", 0)


def ready(state: Path) -> bool:
    return status(state).get("checks", 0) >= 1 and status(state).get("link_state") == "up"


def shifted(mission: Mission, d_e7: int) -> Mission:
    """The same mission with every waypoint moved north by ``d_e7`` (same length)."""
    from dataclasses import replace

    return Mission(tuple(replace(it, x=it.x + d_e7) if it.seq > 1 and it.command == 16 else it
                         for it in mission))


def uploaded_record(state: Path) -> Mission:
    return read_items_json(state / "synced" / "sys1-uploaded.json").mission


def ours_on(state: Path, on_vehicle: Mission) -> list[str]:
    """How the vehicle's mission differs from the daemon's record of its upload (a
    read-back, compared as it is)."""
    return mismatches(uploaded_record(state), on_vehicle, Dialect.ARDUPILOT, stored=True)


def sim_time_s(obs: Observer) -> float:
    m = obs.conn.messages.get("GLOBAL_POSITION_INT")
    return 0.0 if m is None else m.time_boot_ms / 1000.0


def stop_within(proc: Proc) -> tuple[int, float]:
    """SIGTERM; (exit status, wall seconds to exit)."""
    assert proc.popen is not None
    t0 = time.monotonic()
    proc.popen.send_signal(signal.SIGTERM)
    code = proc.popen.wait(10.0)
    return code, time.monotonic() - t0


def test_every_ground_station_upload_is_smoothed_once_and_our_own_never(run) -> None:
    v = run.add(start_vehicle(run.directory))
    state = run.directory / "state"
    obs = Observer(v.ports[2])
    try:
        wait_booted(obs)
        d = start_daemon(run, v.ports[1], state)
        wait_until(lambda: ready(state), HANG_S)
        assert status(state)["last_decision"]["action"] == "nothing-to-smooth"  # home only
        missions = [demo_mission(), shifted(demo_mission(), 2000), demo_mission()]
        for n, mission in enumerate(missions, start=1):
            ground_station_upload(v.ports[0], mission)
            took = wait_until(lambda n=n: smoothed(state) == n, HANG_S)
            print(f"upload {n}: smoothed and verified {took:.2f} s after the GCS upload ended")
            on_vehicle = mavsdk_download(v.ports[0])
            assert len(on_vehicle) > len(mission)
            assert not ours_on(state, on_vehicle)
        # to the end of five simulated minutes, and at least three more checks (downloads
        # compared with the records): the daemon's own uploads never count
        checks = status(state)["checks"]
        assert obs.poll(HANG_S, lambda o: sim_time_s(o) > 300.0), sim_time_s(obs)
        wait_until(lambda: status(state)["checks"] >= checks + 3, HANG_S)
        s = status(state)
        assert s["decisions"]["smoothed"] == len(missions), s["decisions"]
        assert s["decisions"]["ours"] >= 1, s["decisions"]  # its own upload, recognised
        code, took = stop_within(d)
        print(f"SIGTERM: exit {code} after {took:.2f} s")
        assert code == 0
        assert status(state)["link_state"] == "stopped"
    finally:
        obs.close()
    v.stop()
    texts = said_to_the_vehicle(v.tlog)
    assert len([t for t in texts if t.endswith("verified")]) == len(missions), texts


def said_to_the_vehicle(tlog: Path) -> list[str]:
    """The STATUSTEXTs the companion (component 191) sent, from the vehicle's tlog."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog))
    out = []
    while (m := log.recv_match(type=["STATUSTEXT", "HEARTBEAT"])) is not None:
        if m.get_type() == "STATUSTEXT" and m.get_srcComponent() == 191:
            out.append(m.text)
    return out


#: the link outage of the issue's acceptance (wall seconds: the stopped simulator's clock
#: stops with it); the daemon's reconnect backoff doubles up to 30 s meanwhile
OUTAGE_S = 30.0


def test_outage_and_autopilot_reboot_reconnect_without_processing_again(run) -> None:
    """Once the upload is smoothed, the link goes silent both ways (the vehicle's process
    stopped) for ``OUTAGE_S`` and at least until the daemon has lost it, then the autopilot is
    rebooted by command: each when the test has seen the step before it, not at a simulated
    time a loaded machine may reach before the daemon has finished."""
    v = run.add(start_vehicle(run.directory))
    state = run.directory / "state"
    config = run.directory / "companion.yaml"
    config.write_text("link_timeout_s: 0.5\ncheck_interval_s: 1\nsensor_range_m: 40\n")
    obs = Observer(v.ports[2])
    try:
        wait_booted(obs)
        start_daemon(run, v.ports[1], state, "--config", str(config))
        wait_until(lambda: ready(state), HANG_S)
        ground_station_upload(v.ports[0], demo_mission())
        wait_until(lambda: smoothed(state) == 1, HANG_S)
        assert status(state)["reconnects"] == 0
        assert v.popen is not None
        os.kill(v.popen.pid, signal.SIGSTOP)  # the outage: nothing in or out
        silent_from = time.monotonic()
        try:
            wait_until(lambda: status(state)["reconnects"] >= 1, HANG_S)
            time.sleep(max(0.0, OUTAGE_S - (time.monotonic() - silent_from)))
        finally:
            os.kill(v.popen.pid, signal.SIGCONT)
        wait_until(lambda: status(state)["check_reasons"].get("reconnect", 0) >= 1, HANG_S)
        # the reboot (2 s) is too short to lose the link; its boot time going back starts a
        # check, which finds our mission still there
        assert obs.command(246, 1.0) == 0  # MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: reboot
        wait_until(lambda: status(state)["check_reasons"].get("autopilot-reboot", 0) >= 1, HANG_S)
        wait_until(lambda: status(state)["last_check"].get("result") == "ours", HANG_S)
        s = status(state)
        assert s["decisions"]["smoothed"] == 1, s["decisions"]
        assert s["link_state"] == "up"
        on_vehicle = mavsdk_download(v.ports[0])
        assert not ours_on(state, on_vehicle)
    finally:
        obs.close()
    v.stop()
    assert "reboot for 2 s" in v.out_path.read_text()


def test_kill_9_during_the_daemons_upload_then_restart_ends_verified(run) -> None:
    v = run.add(start_vehicle(run.directory))
    state = run.directory / "state"
    pending = state / "synced" / "sys1-pending.json"
    obs = Observer(v.ports[2])
    mission = circle_mission(points=40)  # smoothed to over a hundred items: a long upload
    try:
        wait_booted(obs)
        d = start_daemon(run, v.ports[1], state)
        wait_until(lambda: ready(state), HANG_S)
        ground_station_upload(v.ports[0], mission)
        wait_until(pending.exists, HANG_S, step_s=0.001)
        while obs.conn.recv_match(blocking=False) is not None:  # what came before is stale
            pass
        obs.conn.messages.pop("MISSION_CURRENT", None)
        # the daemon's upload changes the stored list's length (ArduPilot writes in place): it
        # has begun; kill it then, with part of the items stored
        assert obs.poll(HANG_S, lambda o: total(o) not in (None, len(mission) - 1))
        assert d.popen is not None
        d.popen.kill()  # SIGKILL: no cleanup at all
        d.popen.wait(5.0)
        assert pending.exists()
        half = mavsdk_download(v.ports[0])
        print(f"killed with {len(half)} items on the vehicle")
        d2 = start_daemon(run, v.ports[1], state, name="serve-again")
        wait_until(lambda: smoothed(state) >= 1 and not pending.exists(), HANG_S)
        wait_until(lambda: status(state)["last_check"].get("result") == "ours", HANG_S)
        on_vehicle = mavsdk_download(v.ports[0])
        assert not ours_on(state, on_vehicle)
        assert len(on_vehicle) > len(mission)
        log = (run.directory / "serve-again.err").read_text()
        assert "interrupted upload left" in log and "restored the previous mission" in log, \
            log[-2000:]
        code, _ = stop_within(d2)
        assert code == 0
    finally:
        obs.close()


def total(obs: Observer) -> int | None:
    m = obs.conn.messages.get("MISSION_CURRENT")
    return None if m is None else m.total


def test_bad_config_exits_2_naming_the_file_and_key_before_touching_the_link(run) -> None:
    import socket

    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(1.5)
    port = listener.getsockname()[1]
    config = run.directory / "bad.yaml"
    config.write_text(f"connect: udpout:127.0.0.1:{port}\npolicy: sometimes\n")
    try:
        res = subprocess.run([sys.executable, "-m", "companion.cli", "serve", "--config",
                              str(config)], capture_output=True, text=True, timeout=30)
        assert res.returncode == 2, res.stderr
        assert str(config) in res.stderr and "policy" in res.stderr
        assert "Traceback" not in res.stderr
        try:
            data = listener.recv(1024)
        except TimeoutError:
            data = b""
        assert data == b"", "the daemon sent something before refusing its configuration"
    finally:
        listener.close()


def flown_and_sent(tlog: Path) -> tuple[list[tuple[int, int]], list[str]]:
    """From the vehicle's tlog: every mission item the companion (component 191) sent while
    the vehicle was armed, with the vehicle's current item at that moment, and the mission
    writes it started then (``MISSION_COUNT`` / ``MISSION_WRITE_PARTIAL_LIST``)."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog))
    current, armed = 0, False
    items: list[tuple[int, int]] = []
    writes: list[str] = []
    while (m := log.recv_match()) is not None:
        t, src = m.get_type(), (m.get_srcSystem(), m.get_srcComponent())
        if t == "MISSION_CURRENT" and src[0] == 1:
            current = m.seq
        elif t == "HEARTBEAT" and src == (1, 1):
            armed = bool(m.base_mode & 128)
        elif src[1] == 191 and armed:
            if t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
                items.append((m.seq, current))
            elif t in ("MISSION_COUNT", "MISSION_WRITE_PARTIAL_LIST"):
                writes.append(t)
    return items, writes


def test_a_mission_flown_in_auto_is_smoothed_only_ahead_of_the_current_item(run) -> None:
    """The ground station's mission is being flown in AUTO when the daemon finds it: the
    corners ahead are smoothed, written with partial writes that never send the item being
    flown (nor any before it), verified; the plane flies on without a reset of its current
    item or an RTL, through the smoothed items, and the mission is ours from then on.

    The daemon is started first, behind a relay that passes nothing until the plane flies the
    circle: it hears the vehicle for the first time then, however long its start took (on a
    loaded machine a fresh Python process takes tens of seconds, and the plane at 10× flew
    the whole circle meanwhile: the daemon found nothing ahead to smooth). Its plan takes
    seconds of CPU, tens of seconds of wall time there, while the plane flies on at the
    simulated clock's 5×: twelve corners (a plan of about 2 s on an idle machine; thirty took
    5 s) on legs of 470 m leave it items ahead to write."""
    v = run.add(start_vehicle(run.directory, speedup=5.0))
    state = run.directory / "state"
    config = run.directory / "companion.yaml"
    config.write_text(f"link_timeout_s: {HANG_S:g}\n")  # the first heartbeat waited for
    obs = Observer(v.ports[2])
    mission = circle_mission(points=12, radius_m=900.0)  # ≈ 5.6 km: minutes of flight
    relay = LossyUdpProxy(free_udp_port(), v.ports[1], drop=1.0, duplicate=0.0, reorder=0.0)
    try:
        with ProxyThread(relay):
            d = start_daemon(run, relay.listen_port, state, "--config", str(config))
            wait_booted(obs)
            gcs = ground_station_upload(v.ports[0], mission)
            wait_until(lambda: (state / "status.json").exists(), HANG_S)  # the daemon is up
            assert obs.command(400, 1.0) == 0 and obs.command(176, 1.0, 10) == 0  # arm, AUTO
            assert obs.poll(HANG_S, lambda o: current_seq(o) >= 3), "not flying the circle"
            relay.drop = 0.0  # the daemon and the vehicle hear each other from now on
            wait_until(lambda: smoothed(state) == 1, HANG_S)
            detail = status(state)["last_decision"]["detail"]
            at = int(re.search(r"ahead of item (\d+) \(from item \d+, partial write\)",
                               detail).group(1))
            assert at >= 3, detail
            on_vehicle = mavsdk_download(v.ports[0])
            assert not ours_on(state, on_vehicle)
            assert len(on_vehicle) > len(mission)
            assert not mismatches(Mission(gcs.items[:at + 1]), Mission(on_vehicle.items[:at + 1]),
                                  Dialect.ARDUPILOT, stored=True)  # untouched, as uploaded
            seen: list[tuple[int, int | None]] = []  # (current item, mode) as they change
            assert obs.poll(FLIGHT_S, lambda o: note_current(o, seen) > len(mission)), seen[-5:]
            seqs = [seq for seq, _ in seen]
            assert seqs == sorted(seqs), "the current item went back"
            rtl = len(on_vehicle) - 1  # the mission's last item: RTL
            assert all(mode == 10 for seq, mode in seen if seq < rtl), seen  # AUTO, no RTL
            code, _ = stop_within(d)
            assert code == 0
            assert status(state)["decisions"]["smoothed"] == 1
    finally:
        obs.close()
    v.stop()
    items, writes = flown_and_sent(v.tlog)
    assert items, "the daemon sent nothing while armed"
    assert all(seq > current for seq, current in items), \
        [(s, c) for s, c in items if s <= c][:5]
    assert writes and set(writes) == {"MISSION_WRITE_PARTIAL_LIST"}, writes


def current_seq(obs: Observer) -> int:
    m = obs.conn.messages.get("MISSION_CURRENT")
    return -1 if m is None else m.seq


def note_current(obs: Observer, seen: list[tuple[int, int | None]]) -> int:
    seq = current_seq(obs)
    if not seen or seen[-1] != (seq, obs.mode):
        seen.append((seq, obs.mode))
    return seq
