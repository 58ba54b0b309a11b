"""``companion pull`` and ``companion push`` end to end over UDP on 127.0.0.1, against the
scripted ArduPilot mission storage in the simulated plane (:mod:`companion.sim.vehicle`)."""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import pytest

from companion.autopilot.storage import Dialect, mismatches
from companion.cli import main
from companion.mission.formats import read_file, read_plan
from companion.mission.model import Mission, MissionType
from companion.sim.ardupilot_mission import ArduPilotMissionConfig, ArduPilotMissionVehicle
from companion.sim.scenario import Scenario
from companion.sim.vehicle import SimVehicle, VehicleServer
from tests.ports import free_udp_port

MISSIONS = Path(__file__).resolve().parent.parent / "missions"



@contextmanager
def served(vehicle: ArduPilotMissionVehicle, params: dict[str, float] | None = None,
           scenario: Scenario | None = None, **server_kw) -> Iterator[int]:
    """The mission storage ``vehicle`` in a simulated plane on udpin:127.0.0.1:PORT (a port
    the system picked), in a thread of its own; yields PORT. ``params`` is the whole table
    the plane answers (default: all of ArduPlane's that it knows); ``scenario`` the plane's
    (its mission is ``vehicle``'s)."""
    ready, stop = threading.Event(), threading.Event()
    port: list[int] = []

    async def serve() -> None:
        sim = SimVehicle(scenario, mission=vehicle, params=params)
        async with VehicleServer(sim, ["udpin:127.0.0.1:0"], **server_kw) as server, \
                server.running():
            port.append(server.local_port())
            ready.set()
            while not stop.is_set():
                await asyncio.sleep(0.02)

    t = threading.Thread(target=asyncio.run, args=(serve(),), daemon=True)
    t.start()
    assert ready.wait(5.0)
    try:
        yield port[0]
    finally:
        stop.set()
        t.join(5.0)


def plane(**cfg) -> ArduPilotMissionVehicle:
    return ArduPilotMissionVehicle.at(-353632622, 1491652374, 584.0,
                                      config=ArduPilotMissionConfig(**cfg))


def test_push_then_pull_round_trips_the_survey(tmp_path: Path, capsys) -> None:
    v = plane(boot_busy_s=0.0)
    with served(v) as port:
        url = f"udpout:127.0.0.1:{port}"
        assert main(["push", str(MISSIONS / "survey.plan"), "--connect", url,
                     "--state-dir", str(tmp_path / "state")]) == 0
        out = capsys.readouterr().out
        assert "pushed and verified 16 mission items, 5 fence items, 2 rally items" in out
        assert main(["pull", "--connect", url, "-o", str(tmp_path / "back.plan")]) == 0
        assert main(["pull", "--connect", url, "-o", str(tmp_path / "back.waypoints")]) == 0
    plan = read_plan(MISSIONS / "survey.plan")
    back = read_file(tmp_path / "back.plan")
    for t in MissionType:  # the vehicle holds ArduPlane's form of each list
        assert mismatches(plan.by_type(t), v.stored(t), Dialect.ARDUPILOT) == []
    assert mismatches(plan.mission, back.mission, Dialect.ARDUPILOT) == []
    # a .plan keeps fence and rally as shapes and points (no autocontinue); rally altitudes
    # come back in whole metres (100.5 → 100)
    assert back.fence == plan.fence
    assert back.rally == Mission(tuple(replace(it, z=float(int(it.z))) for it in plan.rally),
                                 MissionType.RALLY)
    assert read_file(tmp_path / "back.waypoints").mission == back.mission
    assert len(list((tmp_path / "state" / "backups").iterdir())) == 1


def test_push_during_boot_fails_cleanly_and_says_the_mission_is_unchanged(tmp_path: Path,
                                                                           capsys) -> None:
    v = plane(boot_busy_s=60.0)
    with served(v) as port:
        code = main(["push", str(MISSIONS / "survey.waypoints"), "--connect",
                     f"udpout:127.0.0.1:{port}", "--state-dir", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 4
    assert "NO_SPACE" in err and "still has its previous mission, unchanged (1 items" in err
    assert len(v.stored()) == 1


def test_pull_without_a_vehicle_is_a_link_error(capsys) -> None:
    code = main(["pull", "--connect", f"udpout:127.0.0.1:{free_udp_port()}", "-o", "x.plan",
                 "--heartbeat-timeout", "0.3"])
    assert code == 4 and "no vehicle heartbeat" in capsys.readouterr().err


def test_the_resend_timeout_reaches_the_link_and_must_be_positive(monkeypatch, capsys) -> None:
    from companion.errors import LinkError
    from companion.link import session
    from companion.mission.protocol import Timeouts

    seen: dict = {}

    class Unreachable:
        def __init__(self, url: str, **kw) -> None:
            seen.update(kw)
            raise LinkError("not this time")

    monkeypatch.setattr(session, "MavlinkLink", Unreachable)
    pull = ["pull", "--connect", "udpout:127.0.0.1:9", "-o", "x.json"]
    assert main(pull) == 4 and seen["timeouts"] == Timeouts()
    assert main([*pull, "--resend-timeout", "0.3"]) == 4
    assert seen["timeouts"] == Timeouts().resending_after(0.3)
    capsys.readouterr()
    assert main([*pull, "--resend-timeout", "0"]) == 2
    assert "--resend-timeout: must be a positive number of seconds" in capsys.readouterr().err


@pytest.mark.parametrize("args", [["pull", "-o", "x.txt"], ["push", "nope.kml"]])
def test_bad_arguments_are_input_errors(args, capsys) -> None:
    assert main([*args, "--connect", "udpout:127.0.0.1:9"]) == 2
    assert "unknown mission file type" in capsys.readouterr().err


def test_a_refused_item_is_named_by_number_and_command(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "camera.waypoints"
    bad.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t-35.3632622\t149.1652374\t584\t1\n"
                   "1\t0\t2\t530\t0\t0\t0\t0\t0\t0\t0\t1\n"
                   "2\t0\t3\t16\t0\t0\t0\t0\t-35.3612622\t149.1652374\t100\t1\n")
    v = plane(boot_busy_s=0.0)
    with served(v) as port:
        code = main(["push", str(bad), "--connect", f"udpout:127.0.0.1:{port}",
                     "--state-dir", str(tmp_path / "state")])
    err = capsys.readouterr().err
    # ArduPlane refuses command 530 (docs/ardupilot-storage.md): push says so before writing
    assert code == 2, err
    assert "item 1" in err and "530" in err, err
    assert "ours's" not in err
    assert len(v.stored()) == 1  # the vehicle's mission untouched
