"""``companion serve`` in process: configuration (every key validated, errors name the file and
the key), the systemd notification protocol and watchdog against a fake ``NOTIFY_SOCKET``, the
frozen vehicle state, the recovery of an interrupted upload, ``companion status``, and the
unit file (``systemd-analyze verify`` where systemd is installed)."""

from __future__ import annotations

import asyncio
import json
import math
import re
import shutil
import socket
import subprocess
from dataclasses import replace
from pathlib import Path

import pytest

from companion.cli import main
from companion.errors import InputError
from companion.mission.demo_mission import demo_mission
from companion.mission.model import Mission, MissionType
from companion.service.config import Policy, ServeConfig, load_config
from companion.service.daemon import Service, statustext
from companion.service.notify import Notifier
from companion.service.state import StateFeed, VehicleState, read_status
from tests.ports import free_tcp_port, free_udp_port

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "systemd" / "companion.yaml"
UNIT = REPO / "systemd" / "companion.service"


# --- configuration -------------------------------------------------------------------------------
def test_the_example_configuration_sets_every_key_and_loads() -> None:
    import yaml

    doc = yaml.safe_load(EXAMPLE.read_text())
    from dataclasses import fields

    assert set(doc) == {f.name for f in fields(ServeConfig)}
    config = load_config(EXAMPLE, {})
    assert config.connect == "/dev/ttyAMA0,921600"
    assert config.policy is Policy.ON_UPLOAD and config.component_id == 191
    assert config.state_dir == Path("/var/lib/companion")
    assert config.replanner is False  # off until proven
    lines = EXAMPLE.read_text().splitlines()
    for key in doc:  # every key is commented (a comment above it or above its group)
        i = next(n for n, line in enumerate(lines) if line.startswith(f"{key}:"))
        while lines[i - 1].split(":")[0] in doc:
            i -= 1
        assert lines[i - 1].startswith("#"), key


@pytest.mark.parametrize(("text", "key"), [
    ("connect: udpin:0.0.0.0:14550\npolicy: sometimes\n", "policy"),
    ("connect: udpin:0.0.0.0:14550\nsensor_range_m: -3\n", "sensor_range_m"),
    ("connect: udpin:0.0.0.0:14550\ncapacity: 12.5\n", "capacity"),
    ("connect: udpin:0.0.0.0:14550\nsystem_id: 300\n", "system_id"),
    ("connect: udpin:0.0.0.0:14550\ncheck_interval_s: 0\n", "check_interval_s"),
    ("connect: udpin:0.0.0.0:14550\nlog_level: loud\n", "log_level"),
    ("connect: udpin:0.0.0.0:14550\nobstacle_fields: a.yaml\n", "obstacle_fields"),
    ("connect: udpin:0.0.0.0:14550\nsensor_range: 40\n", "sensor_range"),
    ("connect: 7\n", "connect"),
    ("sensor_range_m: 40\n", "connect"),
    ("connect: udpin:0.0.0.0:14550\nattempts: true\n", "attempts"),
    ("connect: udpin:0.0.0.0:14550\nreplanner: sometimes\n", "replanner"),
])
def test_a_bad_key_is_named_with_its_file(tmp_path: Path, text: str, key: str) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(InputError) as e:
        load_config(path, {})
    assert e.value.source == str(path) and e.value.field == key


def test_the_replanner_is_on_or_off_from_the_file_and_the_flag(tmp_path: Path) -> None:
    from companion.commands.serve import configure, overrides

    path = tmp_path / "c.yaml"
    path.write_text("connect: udpin:0.0.0.0:14550\nreplanner: on\n")
    assert load_config(path, {}).replanner is True
    import argparse

    p = argparse.ArgumentParser()
    configure(p)
    flag = overrides(p.parse_args(["--config", str(path), "--no-replanner"]))
    assert load_config(path, flag).replanner is False
    assert load_config(path, overrides(p.parse_args(["--config", str(path)]))).replanner
    assert load_config(None, {"connect": "udpin:0.0.0.0:1", "replanner": True}).replanner


def test_obstacle_fields_are_loaded_at_start_and_a_bad_one_exits_2(tmp_path: Path,
                                                                  capsys) -> None:
    field = REPO / "missions" / "urban-table4.yaml"
    service = Service(ServeConfig(connect="udpin:127.0.0.1:1", state_dir=tmp_path,
                                  obstacle_fields=(field,)))
    assert service.environment is not None and len(service.environment.cylinders) > 0
    path = tmp_path / "c.yaml"
    path.write_text("connect: udpin:127.0.0.1:1\nobstacle_fields: [nowhere.yaml]\n"
                    f"state_dir: {tmp_path}\n")
    assert main(["serve", "--config", str(path)]) == 2
    assert "nowhere.yaml" in capsys.readouterr().err


def test_the_signing_key_is_the_sha256_of_the_passphrase_file(tmp_path: Path) -> None:
    import hashlib

    key = tmp_path / "signing.key"
    key.write_text("correct horse\n")
    config = ServeConfig(connect="udpin:127.0.0.1:1", signing_key_file=key)
    assert config.signing_key() == hashlib.sha256(b"correct horse").digest()
    key.write_text("\n")
    with pytest.raises(InputError) as e:
        config.signing_key()
    assert e.value.field == "signing_key_file" and e.value.source == str(key)
    assert ServeConfig(connect="x").signing_key() is None


def test_a_bare_off_is_the_off_policy(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("connect: udpin:0.0.0.0:14550\npolicy: off\n")  # YAML 1.1: false
    assert load_config(path, {}).policy is Policy.OFF


def test_not_yaml_and_not_a_mapping(tmp_path: Path) -> None:
    for text in ("connect: [unclosed\n", "- a list\n"):
        path = tmp_path / "c.yaml"
        path.write_text(text)
        with pytest.raises(InputError) as e:
            load_config(path, {})
        assert e.value.source == str(path)


@pytest.mark.parametrize("text, words, line", [
    ("connect: udpin:0.0.0.0:14550\npolicy: [unclosed\n", "malformed YAML", "line 3"),
    # 10^8 values once expanded, from a few hundred bytes: refused before anything walks them
    ("connect: udpin:0.0.0.0:14550\na: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
        f"{chr(98 + k)}: &{chr(98 + k)} [{', '.join([f'*{chr(97 + k)}'] * 10)}]\n"
        for k in range(8)), "alias", None),
    ("connect: udpin:0.0.0.0:14550\nsystem_id: " + "9" * 80 + "\n", "characters", "line 2"),
])
def test_the_configuration_is_read_by_the_bounded_reader(tmp_path: Path, text: str, words: str,
                                                        line: str | None) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(InputError) as e:
        load_config(path, {})
    assert e.value.source == str(path) and words in str(e.value)
    if line is not None:
        assert e.value.field == line


def test_flags_override_the_file_and_need_no_file(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("connect: udpin:0.0.0.0:14550\nsensor_range_m: 40\nchord_m: 3\n"
                    "state_dir: st\n")
    config = load_config(path, {"sensor_range_m": 25.0, "connect": None})
    assert config.sensor_range_m == 25.0 and config.chord_m == 3.0
    assert config.connect == "udpin:0.0.0.0:14550"
    assert config.state_dir == tmp_path / "st"  # relative to the file
    alone = load_config(None, {"connect": "tcp:127.0.0.1:5760", "state_dir": str(tmp_path)})
    assert alone.connect == "tcp:127.0.0.1:5760" and alone.sensor_range_m == 40.0
    with pytest.raises(InputError) as e:
        load_config(None, {"connect": "udpin:0.0.0.0:1", "sensor_range_m": -1.0})
    assert e.value.field == "sensor_range_m"


def test_serve_with_a_bad_config_exits_2_naming_file_and_key(tmp_path: Path, capsys) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("connect: udpin:127.0.0.1:1\nchord_m: 0\n")
    assert main(["serve", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "chord_m" in err and len(err.strip().splitlines()) == 1


# --- small pieces --------------------------------------------------------------------------------
def test_statustext_fits_a_statustext_and_says_what_was_done() -> None:
    doc = {"uploaded_items": 143, "kinds": ["gamma1"] * 5 + ["loop", "straight"]}
    text = statustext(doc, 12)
    assert text == "companion: 12 -> 143 items, g1x5 loopx1, verified"
    assert len(text.encode()) <= 50
    many = statustext({"uploaded_items": 655, "kinds": ["gamma1", "gamma2", "loop", "simple",
                                                        "x1", "x2"]}, 300)
    assert len(many) <= 50 and many.endswith("verified")


def test_state_feed_wakes_waiters_with_the_newest_frozen_state() -> None:
    async def go() -> None:
        feed = StateFeed()
        got: list[VehicleState] = []

        async def planner() -> None:
            version = 0
            while len(got) < 2:
                version, state = await feed.next(version)
                got.append(state)

        task = asyncio.create_task(planner())
        await asyncio.sleep(0)
        feed.publish(replace(feed.state, armed=True))
        await asyncio.sleep(0)
        feed.publish(replace(feed.state, current_seq=4))
        await asyncio.wait_for(task, 1.0)
        assert got[0].armed and got[-1].current_seq == 4
        with pytest.raises(AttributeError):
            got[0].armed = False  # type: ignore[misc]

    asyncio.run(go())


def test_vehicle_state_from_the_messages_the_vehicle_streams() -> None:
    from companion.link import codec
    from companion.service.state import updated

    mav = codec.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    s0 = VehicleState()
    s1 = updated(s0, mav.heartbeat_encode(1, 3, 128 | 1, 10, 4), 5.0)
    assert s1.armed and s1.in_auto and s1.connected and s1.heard_s == 5.0
    s2 = updated(s1, mav.global_position_int_encode(1234, -353632622, 1491652374, 684000,
                                                     100000, 0, 0, 0, 0), 5.1)
    assert (s2.lat_deg, s2.lon_deg, s2.alt_amsl_m, s2.time_boot_ms) == \
        pytest.approx((-35.3632622, 149.1652374, 684.0, 1234))
    s3 = updated(s2, mav.mission_current_encode(3, 37), 5.2)
    assert (s3.current_seq, s3.mission_total) == (3, 37)
    s4 = updated(s3, mav.adsb_vehicle_encode(0xC0FFEE, -353600000, 1491600000, 1, 700000, 9000,
                                              1500, 100, b"INTR1", 1, 1, 0, 1200), 5.3)
    assert s4.traffic[0xC0FFEE].callsign == "INTR1"
    assert s4.traffic[0xC0FFEE].speed_mps == pytest.approx(15.0)
    s5 = updated(s4, mav.home_position_encode(-353632622, 1491652374, 584000, 0, 0, 0,
                                              [1, 0, 0, 0], 0, 0, 0), 5.4)
    assert s5.home == pytest.approx((-35.3632622, 149.1652374, 584.0))
    assert updated(s5, mav.attitude_encode(0, 0, 0, 0, 0, 0, 0), 5.5) is s5  # nothing new
    assert s0 == VehicleState() and not s0.armed  # the old states are untouched
    s6 = updated(s5, mav.heartbeat_encode(1, 3, 1, 12, 3), 6.0)
    assert not s6.armed and not s6.in_auto


def test_notifier_speaks_to_an_abstract_or_path_socket(tmp_path: Path) -> None:
    path = tmp_path / "notify"
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as s:
        s.bind(str(path))
        n = Notifier(str(path))
        assert n.notify("READY=1", "STATUS=ok")
        assert s.recv(100) == b"READY=1\nSTATUS=ok"
        n.close()
    assert Notifier("").notify("READY=1") is False  # not under systemd: nothing to do


# --- against the simulated vehicle ---------------------------------------------------------------
class Sim:
    """The simulated ArduPlane in this event loop, on two UDP ports (GCS, companion)."""

    def __init__(self, speedup: float = 20.0, tcp_port: int | None = None,
                 scenario: object = None):
        from companion.sim.vehicle import SimVehicle, VehicleServer

        self.ports = [free_udp_port(), free_udp_port()]
        self.vehicle = SimVehicle(scenario)  # type: ignore[arg-type]
        urls = [f"udpin:127.0.0.1:{p}" for p in self.ports]
        if tcp_port is not None:
            urls.append(f"tcpin:127.0.0.1:{tcp_port}")
        self.server = VehicleServer(self.vehicle, urls, speedup=speedup)
        self.stop = asyncio.Event()

    async def __aenter__(self) -> Sim:
        await self.server.__aenter__()
        self.task = asyncio.create_task(self.server.run(self.stop))
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.stop.set()
        await self.task
        await self.server.__aexit__(*exc)


def config_for(port: int, state: Path, **kw: object) -> ServeConfig:
    return replace(ServeConfig(connect=f"udpout:127.0.0.1:{port}", state_dir=state,
                               check_interval_s=0.5, link_timeout_s=2.0), **kw)


def test_ready_then_watchdog_pings_that_stop_when_a_check_hangs(tmp_path: Path,
                                                                  monkeypatch) -> None:
    sock_path = tmp_path / "notify"
    monkeypatch.setenv("NOTIFY_SOCKET", str(sock_path))
    monkeypatch.setenv("WATCHDOG_USEC", "400000")  # pings every 0.2 s
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    received: list[tuple[float, str]] = []

    async def go() -> None:
        loop = asyncio.get_running_loop()
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        sock.bind(str(sock_path))
        sock.setblocking(False)
        loop.add_reader(sock.fileno(), lambda: received.append(
            (loop.time(), sock.recv(1000).decode())))
        try:
            async with Sim() as sim:
                service = Service(config_for(sim.ports[1], tmp_path / "state",
                                             check_timeout_s=0.6), notifier=Notifier())
                stop = asyncio.Event()
                task = asyncio.create_task(service.run(stop))
                t0 = loop.time()
                while not any("READY=1" in r for _, r in received):
                    assert loop.time() - t0 < 20.0, received
                    await asyncio.sleep(0.05)
                await asyncio.sleep(1.0)
                healthy = [t for t, r in received if r == "WATCHDOG=1"]
                assert len(healthy) >= 3, received

                async def hang(*args: object) -> None:
                    await asyncio.Event().wait()

                service.check = hang  # type: ignore[method-assign]
                service.want_check("test")
                hung_at = loop.time()
                await asyncio.sleep(2.0)
                late = [t for t, r in received if r == "WATCHDOG=1" and t > hung_at + 1.0]
                assert late == [], "pings went on while the check hung"
                stop.set()
                await asyncio.wait_for(task, 3.0)
        finally:
            loop.remove_reader(sock.fileno())
            sock.close()

    asyncio.run(go())
    assert received[-1][1] == "STOPPING=1"


def test_a_cancelled_service_ends_even_in_the_middle_of_a_check(tmp_path: Path) -> None:
    """Cancelling the service (as ``asyncio.run`` does to what is left) ends it and its
    check: none of its waits swallows the cancellation."""
    async def go() -> None:
        async with Sim() as sim:
            service = Service(config_for(sim.ports[1], tmp_path))
            task = asyncio.create_task(service.run(asyncio.Event()))
            await _until(lambda: service.ready, 20.0)
            cancelled = []

            async def hang(*args: object) -> None:
                try:
                    await asyncio.Event().wait()
                finally:
                    cancelled.append(True)

            service.check = hang  # type: ignore[method-assign]
            service.want_check("test")
            await asyncio.sleep(0.5)
            task.cancel()
            done, _ = await asyncio.wait({task}, timeout=3.0)
            assert task in done and task.cancelled()
            await asyncio.sleep(0)
            assert cancelled == [True]

    asyncio.run(go())


def test_recovery_of_a_half_written_upload_restores_the_previous_mission(tmp_path: Path) -> None:
    """A kill -9 in the middle of the daemon's upload, made exact: the vehicle holds half the
    new list, the pending records say what was meant and what was there."""
    from companion.autopilot.storage import Dialect, ardupilot_stored_form, mismatches
    from companion.link.connection import MavlinkLink
    from companion.service.mission_sync import Records, recover_pending

    state = tmp_path / "state"
    before = demo_mission()

    async def go() -> str | None:
        async with Sim() as sim:
            stored = sim.vehicle.mission.lists[MissionType.MISSION]
            stored[1:] = [ardupilot_stored_form(it) for it in list(before)[1:]]
            was = sim.vehicle.mission.stored()
            records = Records.of(state, 1)
            doubled = list(was) + list(was)[1:]  # any longer list
            intended = Mission(tuple(replace(it, seq=i) for i, it in enumerate(doubled)))
            records.write(records.pending_before, was)
            records.write(records.pending, intended)
            del stored[4:]  # what ArduPilot's in-place write leaves: part old, part new
            stored.extend(ardupilot_stored_form(replace(it, seq=i + 4))
                          for i, it in enumerate(list(was)[1:3]))
            await _until(sim.vehicle.home_set, 10.0)  # storage busy for 2 s after boot
            async with MavlinkLink(f"udpout:127.0.0.1:{sim.ports[1]}") as link:
                vehicle = await link.wait_vehicle(10.0)
                said = await recover_pending(link, vehicle, state)
            assert not mismatches(was, sim.vehicle.mission.stored(), Dialect.ARDUPILOT,
                                  stored=True)
            assert not records.pending.exists() and not records.pending_before.exists()
            return said

    said = asyncio.run(go())
    assert said is not None and "half-written" in said and "restored" in said


# --- companion status ----------------------------------------------------------------------------
def test_status_reads_the_state_directory_only(tmp_path: Path, capsys) -> None:
    async def go() -> None:
        async with Sim() as sim:
            service = Service(config_for(sim.ports[1], tmp_path))
            stop = asyncio.Event()
            task = asyncio.create_task(service.run(stop))
            for _ in range(200):
                await asyncio.sleep(0.05)
                if service.ready:
                    break
            stop.set()
            await asyncio.wait_for(task, 3.0)

    asyncio.run(go())
    record = read_status(tmp_path)
    assert record is not None and record.link_state == "stopped"
    assert record.decisions == {"nothing-to-smooth": 1}
    assert main(["status", "--state-dir", str(tmp_path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["running"] is False and doc["vehicle"]["system"] == 1
    assert doc["mission_items"] == 1 and doc["last_decision"]["action"] == "nothing-to-smooth"
    assert main(["status", "--state-dir", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "not running" in text and "nothing-to-smooth" in text
    assert main(["status", "--state-dir", str(tmp_path / "none")]) == 2
    (tmp_path / "status.json").write_text(json.dumps({"schema": 99}))
    assert main(["status", "--state-dir", str(tmp_path)]) == 2
    assert "schema" in capsys.readouterr().err


# --- the unit file -------------------------------------------------------------------------------
def test_unit_file_asks_for_what_the_issue_lists() -> None:
    text = UNIT.read_text()
    for line in ("Type=notify", "Restart=on-failure", "StateDirectory=companion",
                 "SupplementaryGroups=dialout", "ProtectSystem=strict", "ProtectHome=yes",
                 "NoNewPrivileges=yes", "PrivateTmp=yes",
                 "RestrictAddressFamilies=AF_UNIX AF_INET AF_INET6",
                 "ExecReload=/bin/kill -HUP $MAINPID"):
        assert f"\n{line}\n" in text, line
    assert "\nWatchdogSec=" in text and "\nUser=companion\n" in text


def test_systemd_analyze_verify(tmp_path: Path) -> None:
    analyze = shutil.which("systemd-analyze")
    if analyze is None:
        pytest.skip("systemd-analyze is not installed (no systemd on this machine)")
    companion = shutil.which("companion")
    if companion is None:
        pytest.skip("the companion entry point is not installed (pip install -e .)")
    # the unit names /opt/companion/venv/bin/companion; verify checks that it is executable,
    # so point it at this installation
    unit = tmp_path / "companion.service"
    unit.write_text(UNIT.read_text().replace("/opt/companion/venv/bin/companion", companion))
    res = subprocess.run([analyze, "verify", str(unit)], capture_output=True, text=True,
                         timeout=60)
    problems = [line for line in (res.stdout + res.stderr).splitlines()
                if "companion.service" in line]
    assert res.returncode == 0 and not problems, res.stdout + res.stderr


#: Wall seconds a test waits for what only a loaded machine makes slow (the service stopping
#: its planners with the link still open): a guard against a hang, never a speed check.
HANG_S = 60.0


async def _until(cond, timeout_s: float) -> None:
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout_s
    while not cond():
        assert loop.time() < end, "timed out"
        await asyncio.sleep(0.05)


def looping_back(mission: Mission, to_seq: int) -> Mission:
    """``mission`` with a ``DO_JUMP`` to ``to_seq`` (twice) before its last item."""
    from companion.mission.model import Cmd, MissionItem

    items = list(mission.items)
    items.insert(len(items) - 1, MissionItem(len(items) - 1, 0, Cmd.DO_JUMP, param1=to_seq,
                                             param2=2))
    return Mission(tuple(replace(it, seq=i) for i, it in enumerate(items)))


@pytest.mark.parametrize(("policy", "armed_mode", "release"), [
    (Policy.ON_UPLOAD, 10, "leave-auto"),     # in AUTO, a DO_JUMP back: wait until out of AUTO
    (Policy.DISARMED_ONLY, 12, "disarm"),     # armed (LOITER): wait until disarmed
])
def test_a_mission_changed_while_armed_waits_for_the_policy(tmp_path: Path, policy: Policy,
                                                            armed_mode: int,
                                                            release: str) -> None:
    from companion.link.connection import MavlinkLink
    from companion.mission.protocol import Upload

    mission = looping_back(demo_mission(), 2) if armed_mode == 10 else demo_mission()

    async def go() -> None:
        async with Sim() as sim:
            service = Service(config_for(sim.ports[1], tmp_path, policy=policy))
            stop = asyncio.Event()
            task = asyncio.create_task(service.run(stop))
            await _until(lambda: service.ready, 20.0)
            sim.vehicle.armed, sim.vehicle.mode = True, armed_mode
            sim.vehicle.mission.current_seq = 3
            await _until(lambda: service.feed.state.armed, 5.0)
            async with MavlinkLink(f"udpout:127.0.0.1:{sim.ports[0]}") as gcs:
                await gcs.wait_vehicle(10.0)
                assert (await gcs.run(Upload(mission))).ok
            await _until(lambda: service.decisions["deferred"] == 1, 10.0)
            await asyncio.sleep(1.5)  # more checks meanwhile: still deferred, once
            assert service.decisions["smoothed"] == 0 and service.decisions["deferred"] == 1
            assert len(sim.vehicle.mission.stored()) == len(mission)
            if armed_mode == 10:
                assert "DO_JUMP" in service.last_decision.detail
            if release == "disarm":
                sim.vehicle.armed = False
            else:
                sim.vehicle.mode = 12  # LOITER, still armed
            await _until(lambda: service.decisions["smoothed"] == 1, 60.0)
            assert len(sim.vehicle.mission.stored()) > len(mission)
            stop.set()
            await asyncio.wait_for(task, 3.0)

    asyncio.run(go())


def test_a_mission_changed_in_auto_is_smoothed_ahead_of_the_current_item_only(
        tmp_path: Path) -> None:
    """Armed in AUTO at item 3: the items up to 3 stay exactly as the ground station left
    them, the daemon sends no item at or before 3 and no MISSION_COUNT (partial writes), the
    corners after 3 are smoothed, and the result is ours (never processed again)."""
    from companion.autopilot.storage import Dialect, mismatches
    from companion.link.connection import MavlinkLink
    from companion.mission.messages import Count, Item, WritePartialList
    from companion.mission.protocol import Upload

    async def go() -> None:
        async with Sim() as sim:
            v = sim.vehicle.mission
            from_daemon: list[object] = []
            real = v.receive

            def noting(msg, sender, now):
                if sender[1] == 191:
                    from_daemon.append(msg)
                return real(msg, sender, now)

            v.receive = noting  # type: ignore[method-assign]
            service = Service(config_for(sim.ports[1], tmp_path))
            stop = asyncio.Event()
            task = asyncio.create_task(service.run(stop))
            await _until(lambda: service.ready, 20.0)
            sim.vehicle.armed, sim.vehicle.mode = True, 10
            v.current_seq = 3
            await _until(lambda: service.feed.state.in_auto, 5.0)
            from_daemon.clear()
            async with MavlinkLink(f"udpout:127.0.0.1:{sim.ports[0]}") as gcs:
                await gcs.wait_vehicle(10.0)
                assert (await gcs.run(Upload(demo_mission()))).ok
            gcs_stored = v.stored()
            await _until(lambda: service.decisions["smoothed"] == 1, 60.0)
            after = v.stored()
            assert after.items[:4] == gcs_stored.items[:4]
            assert len(after) > len(gcs_stored)
            detail = service.last_decision.detail
            start = int(re.search(r"ahead of item 3 \(from item (\d+), partial write\)",
                                  detail).group(1))  # items the plane passes meanwhile: kept
            assert start >= 4
            sent = [m.item.seq for m in from_daemon if isinstance(m, Item)]
            assert sent and min(sent) == start
            assert not any(isinstance(m, Count) for m in from_daemon)
            assert any(isinstance(m, WritePartialList) and m.start == start
                       for m in from_daemon)
            assert after.items[:start] == gcs_stored.items[:start]
            assert v.current_seq == 3
            service.want_check("test")  # armed: no periodic checks; ask for one
            await _until(lambda: service.decisions["ours"] == 1, 10.0)
            assert service.decisions["smoothed"] == 1
            assert not mismatches(after, v.stored(), Dialect.ARDUPILOT, stored=True)
            stop.set()
            await asyncio.wait_for(task, 3.0)

    asyncio.run(go())


def test_sighup_rereads_the_config_and_keeps_it_when_the_new_one_is_bad(tmp_path: Path) -> None:
    import signal
    import sys

    config = tmp_path / "companion.yaml"

    async def go() -> str:
        async with Sim() as sim:
            config.write_text(f"connect: udpout:127.0.0.1:{sim.ports[1]}\n"
                              f"state_dir: {tmp_path / 'state'}\ncheck_interval_s: 0.5\n")
            p = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "companion.cli", "serve", "--config", str(config),
                stderr=asyncio.subprocess.PIPE, cwd=REPO)
            assert p.stderr is not None
            await _until(lambda: (tmp_path / "state" / "status.json").exists(), 20.0)
            await asyncio.sleep(0.5)
            config.write_text(config.read_text() + "policy: off\n")
            p.send_signal(signal.SIGHUP)
            await asyncio.sleep(0.5)
            config.write_text(config.read_text() + "sensor_range_m: far\n")
            p.send_signal(signal.SIGHUP)
            await asyncio.sleep(0.5)
            assert p.returncode is None  # a bad reload does not stop it
            p.send_signal(signal.SIGTERM)
            assert await asyncio.wait_for(p.wait(), 10.0) == 0
            return (await p.stderr.read()).decode()

    log = asyncio.run(go())
    assert "configuration reloaded" in log
    assert "reload refused" in log and "sensor_range_m" in log and str(config) in log


def test_a_tcp_reset_reconnects_with_backoff_and_processes_nothing_twice(tmp_path: Path) -> None:
    port = free_tcp_port()

    async def go() -> Service:
        service = Service(replace(config_for(0, tmp_path), connect=f"tcp:127.0.0.1:{port}",
                                  link_timeout_s=1.0))
        stop = asyncio.Event()
        async with Sim(tcp_port=port):
            task = asyncio.create_task(service.run(stop))
            await _until(lambda: service.ready, 20.0)
        # the vehicle's end is gone (connection reset, then refused while it is down)
        await _until(lambda: service.link_state == "lost", 10.0)
        await asyncio.sleep(1.5)
        async with Sim(tcp_port=port):
            await _until(lambda: service.link_state == "up" and
                         service.check_reasons["reconnect"] >= 1, 30.0)
            await asyncio.sleep(1.0)
            stop.set()
            await asyncio.wait_for(task, 3.0)
        return service

    service = asyncio.run(go())
    assert service.reconnects >= 2  # the reset, and at least one refused attempt
    assert dict(service.decisions) == {"nothing-to-smooth": 1}  # decided once, not again
    assert any("tcp:127.0.0.1" in e for e in service.errors)


@pytest.mark.parametrize("in_check", [False, True])
def test_a_stalled_event_loop_is_not_a_silent_vehicle_and_a_silent_one_still_is(
        tmp_path: Path, in_check: bool) -> None:
    """The daemon's own event loop held for 3 s (a starved CPU, a long callback) with
    ``link_timeout_s`` 2, between checks or in the middle of one: it was not listening, the
    vehicle was not silent, so the link stays up and the check goes on (it was declared dead,
    the check cancelled and the replanner's write lost, under load). Then the vehicle really
    falls silent: the link is found lost, the check in progress cancelled."""
    import time

    async def go() -> None:
        loop = asyncio.get_running_loop()
        async with Sim() as sim:
            service = Service(config_for(sim.ports[1], tmp_path, check_interval_s=3600.0))
            stop = asyncio.Event()
            task = asyncio.create_task(service.run(stop))
            await _until(lambda: service.ready, 20.0)  # checked once: no periodic one now
            checking, cancelled = asyncio.Event(), asyncio.Event()
            if in_check:
                async def hung(link, vehicle, reason: str) -> None:
                    checking.set()
                    try:
                        await asyncio.sleep(600.0)
                    except asyncio.CancelledError:
                        cancelled.set()
                        raise

                service.check = hung  # type: ignore[method-assign]
                service.want_check("test")
                await asyncio.wait_for(checking.wait(), 20.0)
            time.sleep(3.0)  # the whole loop held: the daemon and the simulated vehicle
            resumed = loop.time()
            heard = lambda: (service.feed.state.heard_s or 0.0) > resumed + 1.0  # noqa: E731
            await _until(heard, 30.0)  # heartbeats heard for a while after it
            assert service.reconnects == 0 and service.link_state == "up", service.errors
            assert not service.errors and not cancelled.is_set()
            sim.vehicle.down_until = math.inf  # silent from now on
            await _until(lambda: service.link_state == "lost", 30.0)
            assert "no heartbeat" in service.errors[-1], service.errors
            assert ("during a check" in service.errors[-1]) is in_check, service.errors
            assert cancelled.is_set() is in_check
            stop.set()
            await asyncio.wait_for(task, 10.0)

    asyncio.run(go())


def test_planners_run_inside_the_service_fed_the_state_and_are_stopped_with_it(
        tmp_path: Path) -> None:
    seen: list[VehicleState] = []
    ended: list[str] = []

    async def planner(feed: StateFeed) -> None:
        version = 0
        try:
            while True:
                version, state = await feed.next(version)
                seen.append(state)
        except asyncio.CancelledError:
            ended.append("cancelled")
            raise

    async def go() -> None:
        async with Sim() as sim:
            service = Service(config_for(sim.ports[1], tmp_path), planners=[planner])
            stop = asyncio.Event()
            task = asyncio.create_task(service.run(stop))
            await _until(lambda: service.ready and any(s.mission is not None for s in seen),
                         20.0)
            stop.set()
            await asyncio.wait_for(task, 3.0)

    asyncio.run(go())
    assert ended == ["cancelled"]
    assert any(s.connected and s.lat_deg is not None for s in seen)
    assert any(s.mission is not None and len(s.mission) == 1 for s in seen)  # home only


async def _smoothing_the_demo(sim: Sim, service: Service) -> tuple[asyncio.Task, asyncio.Event]:
    """``service`` running against ``sim``, once it has smoothed the demo mission a ground
    station uploaded; (its task, the event that stops it)."""
    from companion.link.connection import MavlinkLink
    from companion.mission.protocol import Upload

    stop = asyncio.Event()
    task = asyncio.create_task(service.run(stop))
    await _until(lambda: service.ready and sim.vehicle.home_set(), 20.0)
    async with MavlinkLink(f"udpout:127.0.0.1:{sim.ports[0]}") as gcs:
        await gcs.wait_vehicle(10.0)
        assert (await gcs.run(Upload(demo_mission()))).ok
    # planning flies each corner's candidates in the models: seconds on a busy machine
    await _until(lambda: service.decisions["smoothed"] == 1, 120.0)
    return task, stop


def test_reload_with_new_planner_settings_replans_our_mission_from_its_original(
        tmp_path: Path) -> None:
    async def go() -> None:
        async with Sim() as sim:
            config = config_for(sim.ports[1], tmp_path)
            service = Service(config)
            task, stop = await _smoothing_the_demo(sim, service)
            first = sim.vehicle.mission.stored()
            service.reload(config)  # the same settings: ours stays
            await _until(lambda: service.check_reasons["reload"] == 1 and
                         service.last_check.get("result") not in (None, "running"), 60.0)
            assert service.decisions["smoothed"] == 1
            service.reload(replace(config, sensor_range_m=10.0))
            await _until(lambda: service.decisions["smoothed"] == 2, 60.0)
            second = sim.vehicle.mission.stored()
            assert second != first and len(second) > len(demo_mission())
            stop.set()
            await asyncio.wait_for(task, 3.0)

    asyncio.run(go())

def test_a_heading_replan_that_failed_does_not_block_the_next_turns(tmp_path: Path) -> None:
    """Our upload planned for 135°; the vehicle is turned to 225° on the ground and the
    re-plan's write is refused (every attempt: the vehicle stores nothing, the backup, which
    is our upload, is restored and verified); turned again, to 45°, it is re-planned and
    verified. (The failure left our own upload's checksum as the one decided on: the
    'decided before' short-cut must not apply when ours is asked to re-plan.)"""
    from companion.link.session import dialect_of
    from companion.mission.messages import Ack, Count, MissionResult
    from companion.service.mission_sync import Records
    from companion.sim.ardupilot_mission import Outgoing
    from companion.sim.scenario import Scenario

    attempts = 2
    refuse = [0]  # the vehicle's next uploads of a mission to answer DENIED

    async def go() -> None:
        async with Sim(scenario=Scenario(heading_deg=135.0)) as sim:
            storage = sim.vehicle.mission
            receive = storage.receive

            def refusing(msg, sender, now):  # type: ignore[no-untyped-def]
                if isinstance(msg, Count) and msg.mission_type == MissionType.MISSION \
                        and refuse[0] > 0:
                    refuse[0] -= 1
                    return [Outgoing(Ack(MissionResult.DENIED, MissionType.MISSION), sender)]
                return receive(msg, sender, now)

            storage.receive = refusing  # type: ignore[method-assign]
            service = Service(config_for(sim.ports[1], tmp_path, attempts=attempts))
            check, decide = service._check, service.decide
            results: list[str] = []  # what each check did ("decided before": nothing)
            decided: list = []  # every decision, in order

            async def recorded(link, vehicle, reason):  # type: ignore[no-untyped-def]
                results.append(await check(link, vehicle, reason))
                return results[-1]

            def noted(*args, **kw):  # type: ignore[no-untyped-def]
                decide(*args, **kw)
                decided.append(service.last_decision)

            service._check = recorded  # type: ignore[method-assign]
            service.decide = noted  # type: ignore[method-assign]
            records = Records.of(tmp_path, 1)
            task, stop = await _smoothing_the_demo(sim, service)
            assert records.planned_heading()["deg"] == 135.0
            first = storage.stored()

            refuse[0] = attempts
            sim.vehicle.heading_rad = math.radians(225.0)  # turned on the ground
            await _until(lambda: service.decisions["error"] == 1, 120.0)
            failed = next(d for d in decided if d.action == "error")
            assert "heading" in failed.reason.split(","), failed
            assert refuse[0] == 0  # the re-plan was written, and refused
            assert storage.stored() == first  # the backup, our upload, restored
            assert records.planned_heading()["deg"] == 135.0
            await asyncio.sleep(2.0)  # a few periodic checks: the watch asked once per hold
            assert service.decisions["smoothed"] == 1 and "decided before" not in results

            sim.vehicle.heading_rad = math.radians(45.0)  # turned again
            await _until(lambda: service.decisions["smoothed"] == 2 or
                         "decided before" in results, 120.0)
            assert "decided before" not in results, results  # the re-plan was not skipped
            replanned = [d for d in decided if d.action == "smoothed"][-1]
            assert "heading" in replanned.reason.split(","), replanned
            assert "re-planned for the launch heading 135° → 45°, verified" in \
                replanned.detail, replanned
            assert records.planned_heading()["deg"] == 45.0
            second = storage.stored()
            assert second != first
            assert records.is_ours(second, dialect_of(service.vehicle))
            stop.set()
            await asyncio.wait_for(task, 10.0)

    asyncio.run(go())


def test_records_carry_their_schema_and_a_newer_one_is_refused(tmp_path: Path) -> None:
    from companion.service.mission_sync import RECORD_SCHEMA, Records

    records = Records.of(tmp_path, 1)
    records.write(records.uploaded, demo_mission())
    doc = json.loads(records.uploaded.read_text())
    assert doc["schema"] == RECORD_SCHEMA
    assert records.read(records.uploaded) == demo_mission()
    assert oct(records.uploaded.stat().st_mode & 0o777) == "0o600"  # the vehicle's mission
    records.uploaded.write_text(json.dumps({**doc, "schema": RECORD_SCHEMA + 1}))
    with pytest.raises(InputError) as e:
        records.read(records.uploaded)
    assert e.value.field == "schema" and e.value.source == str(records.uploaded)


def test_a_record_that_is_not_utf8_is_an_input_error_naming_it(tmp_path: Path) -> None:
    """A record whose bytes are not UTF-8 (a damaged disk): every read of it is exit 2 naming
    the file (was a UnicodeDecodeError traceback from ``companion sync``, with or without
    ``--dry-run``, and from ``serve``'s check), or, for what is only looked up in it, absent."""
    from companion.service.mission_sync import Records, planned_heading_of

    records = Records.of(tmp_path, 1)
    records.write(records.uploaded, demo_mission())
    records.uploaded.write_bytes(b"\xff\xfe" + records.uploaded.read_bytes())
    with pytest.raises(InputError, match="not UTF-8") as e:
        records.read(records.uploaded)
    assert e.value.source == str(records.uploaded)
    assert planned_heading_of(records.uploaded) is None
    assert records.changed_settings({"sensor_range_m": 40.0}) == ["sensor_range_m ? → 40.0"]


def test_a_status_record_that_is_not_utf8_is_an_input_error_naming_it(tmp_path: Path) -> None:
    """``companion status`` on a status.json whose bytes are not UTF-8: exit 2 naming it (was
    a UnicodeDecodeError traceback)."""
    (tmp_path / "status.json").write_bytes(b"\xff\xfe{}")
    with pytest.raises(InputError, match="unreadable status record") as e:
        read_status(tmp_path)
    assert e.value.source == str(tmp_path / "status.json")


# --- the traffic replanner in the daemon (issue 13) ------------------------------------------
#: the demo mission flown by the simulated ArduPlane: own ship is on the leg w2 → w3 (items 4 →
#: 5) from about 78 s to 142 s after arming, at about 23 m/s; at 120 s near (778, -479, 229)
LEG_VELOCITY = (9.15, -21.55, 0.95)
MEET_S, MEET_AT = 120.0, (778.0, -479.0, 229.0)


def _intruder(east_offset_m: float, t0_s: float):
    from companion.sim.scenario import Intruder

    speed = 20.0 / math.hypot(LEG_VELOCITY[0], LEG_VELOCITY[1])
    v = (-LEG_VELOCITY[0] * speed, -LEG_VELOCITY[1] * speed, 0.0)  # head-on, 20 m/s
    appear_s = 35.0
    start = (MEET_AT[0] - v[0] * appear_s + east_offset_m, MEET_AT[1] - v[1] * appear_s,
             MEET_AT[2])
    return Intruder(0xC0FFEE, "INTR1", start, v, from_s=t0_s + MEET_S - appear_s)


@pytest.mark.parametrize(("replanner", "east_offset_m", "rewrites", "garble"), [
    (True, 0.0, 1, False), (True, 1500.0, 0, False), (False, 0.0, 0, False),
    (True, 0.0, 2, True)])
def test_the_replanner_rewrites_ahead_once_for_a_head_on_intruder_and_not_for_one_well_clear(
        tmp_path: Path, replanner: bool, east_offset_m: float, rewrites: int,
        garble: bool) -> None:
    """Armed in AUTO on the demo mission with ``replanner: on``: an intruder head-on on the
    leg being flown gives exactly one rewrite, of items after the current one only (no item at
    or before the vehicle's current item is sent), verified (the vehicle holds what was read
    back), its STATUSTEXT reaches a second (ground station) link, and the flown separation
    stays outside the protected volume (150 m), which without the replanner it does not; the
    same intruder 1.5 km to the side gives none. ``garble``: the first item of the rewrite is
    stored wrong (10 m higher): the read-back fails, the previous mission is written back and
    verified, and the STATUSTEXT says so ("old verified"); the replanner decides again and
    that rewrite is verified."""
    from companion.autopilot.storage import Dialect, mismatches
    from companion.link.connection import MavlinkLink
    from companion.mission.messages import Count, Item
    from companion.service.mission_sync import Records
    from companion.sim.scenario import Scenario

    texts: list[str] = []

    class Gcs(MavlinkLink):
        def _dispatch(self, m):  # every STATUSTEXT heard, whoever sent it
            if m.get_type() == "STATUSTEXT":
                texts.append(m.text)
            super()._dispatch(m)

    scenario = Scenario(mission=demo_mission())

    async def go() -> None:
        async with Sim(speedup=4.0, scenario=scenario) as sim:
            v = sim.vehicle
            written: list[tuple[int, int]] = []  # (item seq sent, vehicle's current item)
            whole: list[Count] = []
            real = v.mission.receive

            def noting(msg, sender, now):
                if sender[1] == 191 and isinstance(msg, Item):
                    written.append((msg.item.seq, v.mission.current_seq))
                    if garble and [q for q, _ in written if q < len(before)] == [msg.item.seq]:
                        # the first item of the rewrite proper (appends come first, beyond
                        # the old mission's end): stored 10 m higher
                        msg = replace(msg, item=replace(msg.item, z=msg.item.z + 10.0))
                if sender[1] == 191 and isinstance(msg, Count) and v.armed:
                    whole.append(msg)  # a whole upload in flight
                return real(msg, sender, now)

            v.mission.receive = noting  # type: ignore[method-assign]
            before = v.mission.stored()
            service = Service(config_for(sim.ports[1], tmp_path, policy=Policy.OFF,
                                         replanner=replanner))
            stop = asyncio.Event()
            task = asyncio.create_task(service.run(stop))
            await _until(lambda: service.ready, 20.0)
            planners = list(service.planners)
            assert len(planners) == replanner
            async with Gcs(f"udpout:127.0.0.1:{sim.ports[0]}", decode=frozenset()) as gcs:
                await gcs.wait_vehicle(10.0)
                assert await gcs.command(176, 1, 10) == 0  # AUTO
                await _until(v.home_set, 10.0)
                assert await gcs.command(400, 1) == 0      # arm: launched
                t0 = v.now_s
                intruder = _intruder(east_offset_m, t0)
                v.scenario = replace(scenario, traffic=(intruder,))
                separation_m = math.inf  # horizontal, sampled every 50 ms of wall time
                end = asyncio.get_running_loop().time() + 120.0
                while v.now_s < t0 + MEET_S + 25.0:
                    assert asyncio.get_running_loop().time() < end, "timed out"
                    own, _ = v.position()
                    assert own is not None
                    e, n, _ = intruder.position(v.now_s)
                    separation_m = min(separation_m, math.hypot(own.east_m - e,
                                                                own.north_m - n))
                    await asyncio.sleep(0.05)
                print(f"separation {separation_m:.0f} m, texts {texts}")
            if replanner:
                (planner,) = planners
                assert planner.flown is not None  # it was watching this mission
                assert [r.kind for r in planner.rewrites] == ["replan"] * rewrites
            if garble:  # the vehicle had its mission back, verified, and said so; the
                # replanner decided again from there, and that rewrite is verified
                assert [r[:2] for r in planner.rewrites] == [("replan", "old verified"),
                                                           ("replan", "new verified")]
                said = [t for t in texts if "C0FFEE" in t]
                assert len(said) == 2 and said[0].endswith("; old verified"), texts
                assert said[1].endswith("; new verified"), texts
                assert any("replanner rewrite failed" in e for e in service.errors)
                assert separation_m >= 150.0, separation_m
            elif east_offset_m == 0.0:  # head-on: lost without the replanner, kept with it
                assert (separation_m >= 150.0) is replanner, separation_m
            if rewrites and not garble:
                assert planner.rewrites[0].outcome == "new verified"
                assert written and all(seq > current for seq, current in written)
                assert whole == []  # partial writes only
                stored = v.mission.stored()
                ours = Records.of(tmp_path, 1)
                assert not mismatches(ours.read(ours.uploaded), stored, Dialect.ARDUPILOT,
                                      stored=True)  # what the daemon read back and verified
                assert stored.items[:6] == before.items[:6]  # up to w3, the item flown to
                assert len(stored) != len(before)
                said = [t for t in texts if "C0FFEE" in t]
                assert len(said) == 1 and said[0].endswith("; new verified"), texts
            elif not garble:
                assert written == [] and not any("C0FFEE" in t for t in texts)
            stop.set()
            await asyncio.wait_for(task, HANG_S)

    asyncio.run(go())


def test_the_rewrite_keeps_the_items_up_to_the_kept_one_follows_the_new_path_and_the_tail(
) -> None:
    """``replanned_ahead`` on the demo mission: items 0..keep exactly as the vehicle has them,
    then points on the new plan's path (within the chord tolerance of it) from the kept item
    on, then the original's items from the run's end (w6, RTL); flying to a far waypoint, the
    new path begins ``lead_m`` ahead of own ship and its first item is to be made current."""
    from companion.geometry.pieces import Path as PiecePath
    from companion.planning.combined import plan
    from companion.planning.vehicle import Vehicle
    from companion.service.replanning import BANK_RAD, flown_run, replanned_ahead

    mission = demo_mission()
    flown = flown_run(mission, 40.0)
    assert not isinstance(flown, str)
    moved = [*flown.run.points]
    moved[4] = (moved[4][0], moved[4][1] + 200.0, moved[4][2])  # w3 elsewhere: a new path
    other = plan(moved, Vehicle(22.0, 1.0 / math.cos(BANK_RAD)), 40.0)
    for keep, own_s_m, jump in [(5, 1700.0, True), (5, 3500.0, False)]:
        ahead = replanned_ahead(mission, keep, flown, other, own_s_m, 66.0, 2.0)
        new = ahead.mission
        assert ahead.start == keep + 1 and ahead.jump is jump
        assert new.items[:keep + 1] == mission.items[:keep + 1]
        assert [(it.command, it.x, it.y, it.z) for it in new.items[-2:]] == \
            [(it.command, it.x, it.y, it.z) for it in mission.items[-2:]]
        path = PiecePath(other.path.pieces)
        middle = new.items[keep + 1:-2]
        assert middle and all(path.closest(flown.home.to_local(it)).distance < 2.5
                              for it in middle)
        first_s = path.closest(flown.home.to_local(middle[0])).s
        # jump: the new path from 66 m ahead of own ship; else from the kept item (the old
        # w3, whose closest point on the new path is near its corner, 3,616 m)
        assert first_s > (own_s_m + 66.0 if jump else 3600.0)
        assert first_s < (own_s_m + 66.0 if jump else 3700.0) + 100.0


def test_a_decisions_rewrite_is_its_stretch_only_then_the_vehicles_own_items() -> None:
    """With the decision's change, ``replanned_ahead`` writes only the change's stretch of the
    new path, then the vehicle's own items from the first waypoint after the change on (the
    plain mission stays plain there): fewer items than the whole new path to the run's end."""
    from companion.geometry.pieces import Path as PiecePath
    from companion.planning.replan import CornerChange, LegOffset, Resolution, resolve
    from companion.planning.traffic import Track
    from companion.service.replanning import flown_run, replanned_ahead

    mission = demo_mission()
    flown = flown_run(mission, 40.0)
    assert not isinstance(flown, str)
    pl = flown.plan
    # own ship on the leg into plan waypoint 4 (item 5, the vehicle's current one), 900 m
    # before its turn; an intruder head-on meets it 30 s on
    own_s = pl.path.piece_start_s(pl.first_pieces[3]) - 900.0
    meet = pl.path.point_at(own_s + 22.0 * 30.0)
    tx, ty, _ = pl.path.tangent_at(own_s + 22.0 * 30.0)
    v = (-20.0 * tx, -20.0 * ty, 0.0)
    trk = Track("C0FFEE", 0.0, tuple(m - c * 30.0 for m, c in zip(meet, v)), v)
    r = resolve(pl, own_s, 22.0, [trk], 0.0)
    assert isinstance(r, Resolution) and isinstance(r.change, CornerChange | LegOffset)
    keep = 5
    whole = replanned_ahead(mission, keep, flown, r.plan, own_s, 66.0, 2.0)
    ahead = replanned_ahead(mission, keep, flown, r.plan, own_s, 66.0, 2.0, r.change)
    new = ahead.mission
    assert new.items[:keep + 1] == mission.items[:keep + 1]
    assert len(new) < len(whole.mission)
    # ends with the vehicle's own items from a waypoint at or after the current one
    tails = [j for j in range(keep, len(mission)) if
             [(it.command, it.x, it.y, it.z) for it in new.items[len(new) - len(mission) + j:]]
             == [(it.command, it.x, it.y, it.z) for it in mission.items[j:]]]
    assert tails, "the vehicle's own items do not follow the new stretch"
    middle = new.items[keep + 1:len(new) - len(mission) + tails[0]]
    path, old = PiecePath(r.plan.path.pieces), PiecePath(pl.path.pieces)
    assert middle and all(path.closest(flown.home.to_local(it)).distance < 2.5
                          for it in middle)
    assert max(old.closest(flown.home.to_local(it)).distance for it in middle) > 100.0


def test_a_mission_with_a_do_jump_is_not_replanned_and_says_why() -> None:
    from companion.service.replanning import flown_run

    assert "DO_JUMP" in flown_run(looping_back(demo_mission(), 3), 40.0)


def test_the_decision_statustext_fits_in_50_characters_and_keeps_the_outcome() -> None:
    from companion.planning.conflicts import Prediction
    from companion.planning.replan import (
        CornerChange,
        Decision,
        Fallback,
        FallbackAction,
        Resolution,
    )
    from companion.service.replanning import UNKNOWN, flown_run, statustext_of

    pred = Prediction("C0FFEE", 0.3, 25.0, 40.0, 0.0, 23.0)
    flown = flown_run(demo_mission(), 40.0)
    assert not isinstance(flown, str)
    tr = flown.plan.transitions[3]
    res = Resolution(flown.plan, CornerChange(5, tr, tr), 0.0, 6.1, (pred,))
    replan = Decision(1.0, "replan", flown.plan, res, frozenset({"C0FFEE"}))
    kind = {"gamma1": "g1", "gamma2": "g2", "simple": "arc"}.get(tr.kind.value, tr.kind.value)
    assert statustext_of(replan, "new verified") == \
        f"C0FFEE 23s 40m; w5 {kind}>{kind} +6.1s; new verified"
    long = statustext_of(replan, UNKNOWN)
    assert len(long) <= 50 and long.endswith(f"; {UNKNOWN}")
    fallback = Decision(1.0, "fallback", None, Fallback(FallbackAction.LOITER, (pred,), 9),
                        frozenset({"C0FFEE"}))
    assert statustext_of(fallback, "not commanded") == \
        "C0FFEE: no fix ahead, loiter; not commanded"


class _BusyVehicle:
    """A link whose vehicle answers ``denied`` downloads with DENIED (it is receiving another
    system's upload), then the mission."""

    def __init__(self, denied: int) -> None:
        self.denied = denied
        self.asked = 0

    async def run(self, work):
        from companion.mission.protocol import Outcome, Result

        self.asked += 1
        if self.asked <= self.denied:
            return Outcome(work, Result.DENIED, "MISSION_ACK DENIED")
        return Outcome(work, Result.SUCCESS, mission=demo_mission())


def test_a_check_s_download_waits_while_the_vehicle_receives_another_upload() -> None:
    """DENIED (a ground station's upload still arriving) is asked again until the upload
    ends, within ``busy_s``; without it, the retries run out and the check fails."""
    from companion.errors import LinkError
    from companion.service.mission_sync import pull_mission

    busy = _BusyVehicle(denied=12)  # more than the 5 attempts of one transfer
    assert asyncio.run(pull_mission(busy, 5, busy_s=30.0)) == demo_mission()
    assert busy.asked == 13
    impatient = _BusyVehicle(denied=12)
    with pytest.raises(LinkError, match="DENIED"):
        asyncio.run(pull_mission(impatient, 5))
    assert impatient.asked == 5


def test_a_mission_changed_while_it_was_planned_is_not_overwritten_but_processed(
        tmp_path: Path, monkeypatch) -> None:
    """A ground station's same-length upload lands while the daemon plans the mission it
    downloaded: the backup shows it, nothing is written, and the new mission is the one
    smoothed (before, the smoothed old mission overwrote it and was then "ours")."""
    from companion.link.connection import MavlinkLink
    from companion.mission.protocol import Upload
    from companion.service import mission_sync
    from companion.service.mission_sync import Records

    planned = []
    real_plan = mission_sync.plan_upload

    async def go() -> None:
        async with Sim() as sim:
            stored = sim.vehicle.mission.lists[MissionType.MISSION]

            def plan_while_a_gcs_uploads(*a, **kw):
                if len(stored) > 2 and not planned:  # the ground station's mission's first
                    # plan: a waypoint moves on the vehicle meanwhile
                    k = next(i for i, it in enumerate(stored) if i > 1 and it.command == 16)
                    stored[k] = replace(stored[k], x=stored[k].x + 2000)
                    planned.append(k)
                return real_plan(*a, **kw)

            monkeypatch.setattr(mission_sync, "plan_upload", plan_while_a_gcs_uploads)
            service = Service(config_for(sim.ports[1], tmp_path))
            stop = asyncio.Event()
            task = asyncio.create_task(service.run(stop))
            await _until(lambda: service.ready, 20.0)
            await _until(sim.vehicle.home_set, 10.0)  # storage busy for 2 s after boot
            async with MavlinkLink(f"udpout:127.0.0.1:{sim.ports[0]}") as gcs:
                await gcs.wait_vehicle(10.0)
                assert (await gcs.run(Upload(demo_mission()))).ok
            await _until(lambda: planned, 20.0)
            moved = Mission(tuple(stored))  # what the ground station's second upload left
            await _until(lambda: service.decisions["smoothed"] == 1, 30.0)
            records = Records.of(tmp_path, 1)
            assert records.read(records.original).items[1:] == moved.items[1:]
            assert any("changed after it was read for planning" in e for e in service.errors)
            stop.set()
            await asyncio.wait_for(task, 3.0)

    asyncio.run(go())


@pytest.mark.parametrize(("action", "result"), [("loiter", 0), ("rtl", 0), ("loiter", 4)])
def test_the_fallback_is_commanded_with_its_statustext_and_auto_comes_back_after_a_loiter(
        action: str, result: int) -> None:
    """A fallback decision commands LOITER (or RTL) with MAV_CMD_DO_SET_MODE and says so; the
    resume after a LOITER commands AUTO again (not after an RTL); a mode the vehicle refuses
    (MAV_RESULT 4, failed) is said to be NOT commanded, and nothing resumes."""
    from companion.planning.conflicts import Prediction
    from companion.planning.replan import Decision, Fallback, FallbackAction
    from companion.service.replanning import TrafficReplanning

    sent: list[tuple[int, ...]] = []
    said: list[str] = []

    class Link:
        async def command(self, command: int, *params: float) -> int:
            sent.append((command, *params))
            return result

    class Svc:
        link = Link()
        decisions: list[str] = []

        def say(self, text: str, severity: int = 6, *, force: bool = False) -> None:
            said.append(text)

        def decide(self, action: str, *args: object) -> None:
            self.decisions.append(action)

    tr = TrafficReplanning(Svc())  # type: ignore[arg-type]
    pred = Prediction("C0FFEE", 0.3, 25.0, 40.0, 0.0, 23.0)
    fallback = Decision(1.0, "fallback", None, Fallback(FallbackAction(action), (pred,), 9),
                        frozenset({"C0FFEE"}))
    # the plan the vehicle holds, unchanged by the loiter (not written again)
    resume = Decision(40.0, "resume", object(), None, frozenset())  # type: ignore[arg-type]

    async def go() -> None:
        await tr._act(fallback, None)  # type: ignore[arg-type]
        if tr.fallback_mode is not None:
            await tr._act(resume, None)  # type: ignore[arg-type]

    asyncio.run(go())
    mode = {"loiter": 12, "rtl": 11}[action]
    assert sent[0] == (176, 1, mode)
    if result:
        assert sent == [(176, 1, mode)] and said == [
            f"C0FFEE: no fix ahead, {action}; NOT commanded"]
        assert tr.fallback_mode is None
        return
    assert said[0] == f"C0FFEE: no fix ahead, {action}; commanded"
    if action == "loiter":
        assert sent[1:] == [(176, 1, 10)] and said[1] == "companion: traffic clear; AUTO taken"
    else:
        assert sent[1:] == [] and len(said) == 1  # after an RTL the pilot decides


def test_the_exit_status_of_a_stop_says_whether_the_vehicle_holds_a_verified_mission(
        tmp_path: Path) -> None:
    """docs/serve.md's table: 0 unless a stop left the mission not known; then 4 (the
    rollback failed) or 128 + the first signal (a later signal stopped the rollback)."""
    from companion.errors import Interrupted

    for later, verified, code in ((False, True, 0), (False, False, 4), (True, False, 130),
                                  (True, True, 0)):
        svc = Service(config_for(free_udp_port(), tmp_path / f"{later}{verified}"))
        stop = asyncio.Event()
        svc.request_stop(2, stop)  # SIGINT
        assert stop.is_set() and svc.exit_status() == 0  # nothing was being written
        if later:
            svc.request_stop(15, stop)
        svc.interrupted = Interrupted("during the write of the mission: …", verified=verified)
        assert svc.exit_status() == code, (later, verified)


def test_the_stop_of_a_check_runs_grace_then_rollback_then_cut() -> None:
    """CheckStop (docs/serve.md, stopping): a stop gives the check its grace, then it is
    cancelled (rolling back) within the rollback's time, then the rollback is cut; a signal
    cuts short the phase it finds, one at a time; once cut nothing more happens."""
    from companion.service.daemon import CheckStop, StopPhase

    def run(steps: list[tuple[float, bool, bool]]) -> list[tuple[float, StopPhase]]:
        stop = CheckStop(grace_s=0.5, rollback_s=60.0)
        return [(now, e) for now, stopping, cut in steps
                if (e := stop.step(now, stopping, cut)) is not None]

    R, C = StopPhase.ROLLING_BACK, StopPhase.CUT
    # no stop: nothing, however long the check runs
    assert run([(t, False, False) for t in (0.0, 100.0, 1e6)]) == []
    # the grace runs out (strictly after its 0.5 s), then the rollback's 60 s
    assert run([(1.0, True, False), (1.5, True, False), (1.75, True, False),
                (61.75, True, False), (62.0, True, False), (500.0, True, False)]) == \
        [(1.75, R), (62.0, C)]
    # a second signal in the grace starts the rollback at once; a third cuts the rollback
    assert run([(1.0, True, False), (1.1, True, True), (1.2, True, False),
                (2.0, True, True), (2.1, True, True)]) == [(1.1, R), (2.0, C)]
    # two signals before the first step: the stop and its cut together
    assert run([(5.0, True, True)]) == [(5.0, R)]
    stop = CheckStop()
    assert not stop.cancelled
    stop.step(0.0, True, True)
    assert stop.cancelled and stop.phase is R


def test_on_stop_a_planner_mid_write_rolls_back_over_the_open_link(tmp_path: Path) -> None:
    """A planner (the replanner) cancelled by the stop in the middle of its write ahead rolls
    it back over the link, which stays open until the planners have ended (it used to close
    first: no rollback could reach the vehicle); what it says is the stop's statement."""
    from companion.errors import Interrupted
    from companion.mission.protocol import Download

    said: list[str] = []

    async def go() -> int:
        async with Sim() as sim:
            service: Service

            async def writing(feed: StateFeed) -> None:
                try:
                    await asyncio.Event().wait()  # a write ahead in progress
                except asyncio.CancelledError:  # as safe_write_ahead: read back, restore
                    link = service.link
                    assert link is not None
                    out = await link.run(Download())
                    said.append(out.result.name)
                    raise Interrupted(f"during the write of the mission: read back "
                                      f"{len(out.mission or ())} items, verified") from None

            service = Service(config_for(sim.ports[1], tmp_path), planners=[writing])
            stop = asyncio.Event()
            task = asyncio.create_task(service.run(stop))
            await _until(lambda: service.ready, 20.0)
            service.request_stop(15, stop)
            await asyncio.wait_for(task, 20.0)
            assert service.interrupted is not None
            assert "stopped by SIGTERM during the write of the mission" in \
                str(service.interrupted)
            return service.exit_status()

    assert asyncio.run(go()) == 0
    assert said == ["SUCCESS"]
    assert read_status(tmp_path).last_decision.action == "interrupted"


def test_the_daemon_holds_its_checks_off_its_own_writes(tmp_path: Path) -> None:
    """The link counts its write transfers (a download is none) and when the last ended; a
    check waits while one runs and ``OWN_WRITE_HOLD_S`` after (the replanner's appends move
    the total: a check between them held the rewrite up by seconds on a slow radio)."""
    from companion.link.connection import MavlinkLink
    from companion.mission.protocol import Download, Upload
    from companion.service.daemon import BEAT_S, OWN_WRITE_HOLD_S

    async def go() -> None:
        async with Sim() as sim, MavlinkLink(f"udpout:127.0.0.1:{sim.ports[0]}") as link:
            await link.wait_vehicle(10.0)
            loop = asyncio.get_running_loop()
            assert Service._own_write_until(link, loop.time()) == 0.0
            during: list[int] = []
            assert (await link.run(Download(), on_progress=lambda p: during.append(
                link.writing))).ok
            assert link.writing == 0 and link.wrote_at is None
            await _until(lambda: sim.vehicle.home_set(), 20.0)  # booted: room for a mission
            assert (await link.run(Upload(demo_mission()), on_progress=lambda p: during.append(
                link.writing))).ok
            assert during and during[-1] == 1 and link.writing == 0
            assert link.wrote_at is not None
            now = loop.time()
            assert Service._own_write_until(link, now) == link.wrote_at + OWN_WRITE_HOLD_S
            link.writing = 1
            assert Service._own_write_until(link, now) == now + BEAT_S

    asyncio.run(go())


def test_a_climb_through_the_corner_rejoins_the_vehicles_items_after_that_corner() -> None:
    """A climb through the next corner (two points in place of the corner's waypoint) is over
    at the waypoint after that corner: the rewrite is its stretch, then the vehicle's own
    items from that waypoint's on (with the three-point count it would look one too far)."""
    from companion.planning.conflicts import DEFAULT_VOLUME, Prediction
    from companion.planning.replan import _corner_raises
    from companion.service.replanning import _rejoin, flown_run

    mission = demo_mission()
    flown = flown_run(mission, 40.0)
    assert not isinstance(flown, str)
    pl = flown.plan
    own_s = pl.path.piece_start_s(pl.first_pieces[3]) - 600.0  # 600 m before w4's turn
    below = Prediction("C0FFEE", 0.97, 20.0, 20.0, 48.5, 18.0)  # 48.5 m below, just past w4
    change, _, raised = next(_corner_raises(pl, own_s, [below], DEFAULT_VOLUME, None))
    assert change.inserted == 2 and change.waypoint == 4 and change.dz_m > 0.0
    assert raised.waypoints[change.waypoint + 2] == pl.waypoints[change.waypoint + 1]
    idx, end_s_m = _rejoin(mission, 5, flown.home, raised, change)
    w = pl.waypoints[change.waypoint + 1]
    assert math.dist(flown.home.to_local(mission[idx]), w) < 1.0
    assert end_s_m > own_s
