"""The asyncio transport: MAVLink 2 signing against the scripted ArduPilot on 127.0.0.1."""

from __future__ import annotations

import asyncio

import pytest

from companion.errors import LinkError
from companion.link.connection import MavlinkLink, signing_key
from companion.mission.model import Mission
from companion.mission.protocol import Download, Result, Timeouts
from companion.sim.ardupilot_mission import ArduPilotMissionVehicle
from companion.sim.vehicle import SimVehicle, VehicleServer

FAST = Timeouts(default_s=0.1, item_s=0.05, retries=2)


async def _download(server_key: bytes | None, client_key: bytes | None,
                    heartbeat_s: float = 5.0):
    vehicle = SimVehicle(mission=ArduPilotMissionVehicle.at(-353632622, 1491652374, 584.0))
    async with VehicleServer(vehicle, ["udpin:127.0.0.1:0"], key=server_key) as server, \
            server.running(), \
            MavlinkLink(f"udpout:127.0.0.1:{server.local_port()}", key=client_key,
                        timeouts=FAST) as link:
        info = await link.wait_vehicle(timeout_s=heartbeat_s)
        return info, await link.run(Download())


def test_signed_link_works_and_unsigned_gcs_is_ignored() -> None:
    key = signing_key("correct horse battery staple")
    info, ok = asyncio.run(_download(key, key))
    assert info.is_ardupilot and ok.ok and len(ok.mission) == 1
    _, unsigned = asyncio.run(_download(key, None))
    assert unsigned.result is Result.TIMEOUT
    with pytest.raises(LinkError, match="no vehicle heartbeat"):  # its heartbeats fail our key
        asyncio.run(_download(key, signing_key("wrong"), heartbeat_s=1.5))


def test_tcp_link_to_a_tcpin_vehicle() -> None:
    async def go():
        vehicle = SimVehicle(mission=ArduPilotMissionVehicle.at(-353632622, 1491652374, 584.0))
        async with VehicleServer(vehicle, ["tcpin:127.0.0.1:0"]) as server, server.running(), \
                MavlinkLink(f"tcp:127.0.0.1:{server.local_port()}", timeouts=FAST) as link:
            await link.wait_vehicle(timeout_s=5.0)
            return await link.run(Download())

    out = asyncio.run(go())
    assert out.ok and out.mission == Mission((ArduPilotMissionVehicle.at(
        -353632622, 1491652374, 584.0).home,))
