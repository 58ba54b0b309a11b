"""The asyncio transport: MAVLink 2 signing against the scripted ArduPilot on 127.0.0.1."""

from __future__ import annotations

import asyncio
import socket

import pytest

from companion.errors import LinkError
from companion.link import codec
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


def test_commands_get_the_simulated_planes_answers() -> None:
    async def go() -> tuple[int, int, int, int]:
        sim = SimVehicle()
        async with VehicleServer(sim, ["udpin:127.0.0.1:0"]) as server, server.running(), \
                MavlinkLink(f"udpout:127.0.0.1:{server.local_port()}", timeouts=FAST) as link:
            await link.wait_vehicle(timeout_s=5.0)
            unknown = await link.command(31999)
            bad_mode = await link.command(176, 1.0, 99.0)  # DO_SET_MODE to no mode at all
            loiter = await link.command(176, 1.0, 12.0)
            return unknown, bad_mode, loiter, sim.mode

    assert asyncio.run(go()) == (3, 4, 0, 12)  # UNSUPPORTED, FAILED, ACCEPTED; in LOITER


async def _scripted_vehicle(sock: socket.socket, acks_after: int, seen: list[int]) -> None:
    """A vehicle on ``sock``: answers heartbeats, drops the first ``acks_after`` COMMAND_LONGs
    (recording each one's confirmation field), acks the rest."""
    loop = asyncio.get_running_loop()
    mav = codec.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    parser = codec.mavlink.MAVLink(None)
    while True:
        data, addr = await loop.sock_recvfrom(sock, 4096)
        for m in parser.parse_buffer(data) or []:
            if m.get_type() == "HEARTBEAT":
                sock.sendto(mav.heartbeat_encode(1, 3, 0, 0, 4).pack(mav), addr)
            elif m.get_type() == "COMMAND_LONG":
                seen.append(m.confirmation)
                if len(seen) > acks_after:
                    sock.sendto(mav.command_ack_encode(m.command, 0).pack(mav), addr)


@pytest.mark.parametrize("acks_after", [2, 1000])
def test_a_command_is_sent_again_until_its_ack(acks_after: int) -> None:
    async def go(seen: list[int]) -> int | None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.bind(("127.0.0.1", 0))
            sock.setblocking(False)
            vehicle = asyncio.create_task(_scripted_vehicle(sock, acks_after, seen))
            try:
                async with MavlinkLink(f"udpout:127.0.0.1:{sock.getsockname()[1]}") as link:
                    await link.wait_vehicle(timeout_s=5.0)
                    return await link.command(400, 1.0, timeout_s=1.0, resend_s=0.05)
            finally:
                vehicle.cancel()

    seen: list[int] = []
    if acks_after == 2:
        assert asyncio.run(go(seen)) == 0
        assert seen == [0, 1, 2]  # MAVLink's confirmation counts the sends
    else:
        with pytest.raises(LinkError, match="no COMMAND_ACK for command 400 within 1 s"):
            asyncio.run(go(seen))
        # sent again and again, never faster than every 50 ms (≤ 21 sends in 1 s)
        assert 2 <= len(seen) <= 21 and seen == list(range(len(seen)))
