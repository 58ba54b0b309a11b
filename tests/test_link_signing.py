"""Signing that one forged packet cannot poison (issue 9 item 4): a packet signed with a wrong
key, claiming the peer's stream with a timestamp a year ahead, must not make the link reject
the genuine packets that follow (plain pymavlink does: it stores the timestamp first)."""

from __future__ import annotations

import asyncio
import socket

import pytest

from benchmarks.pymavlink_signing_poison import (
    accepted,
    genuine_accepted_after_forgery,
    heartbeat,
    signer,
)
from companion.link import signing
from companion.link.connection import MavlinkLink, signing_key
from companion.link.signing import guard_replay_window, signature_matches
from companion.mission.protocol import Download, Result, Timeouts
from companion.sim.ardupilot_mission import ArduPilotMissionVehicle
from companion.sim.vehicle import SimVehicle, VehicleServer

FAST = Timeouts(default_s=0.1, item_s=0.05, retries=2)
KEY = signing_key("correct horse battery staple")
WRONG = signing_key("a guess")
TICKS_PER_S = 100_000  # signing timestamps are in 10 µs
YEAR = 365 * 86400 * TICKS_PER_S


def test_signature_matches_only_the_key_and_the_bytes_it_signed() -> None:
    packet = heartbeat(signer(KEY, 10**12, 1, 1, 0))
    assert signature_matches(KEY, packet)
    assert not signature_matches(WRONG, packet)
    tampered = bytearray(packet)
    tampered[12] ^= 1  # a payload byte
    assert not signature_matches(KEY, tampered)
    assert not signature_matches(KEY, packet[:6])


@pytest.mark.parametrize("guarded", [False, True])
def test_the_reproducer_shows_the_bug_and_the_guard(guarded: bool) -> None:
    """Unguarded is pymavlink's own order (the upstream bug; it also shows this forgery is one
    that poisons): all 100 genuine packets after it are refused; guarded, none is."""
    assert genuine_accepted_after_forgery(guarded) == (False, 100 if guarded else 0)


def test_the_guard_keeps_pymavlinks_replay_check() -> None:
    gcs = signer(KEY, 10**12, 255, 190, 1)
    guard_replay_window(gcs)
    packet = heartbeat(signer(KEY, 10**12, 1, 1, 0))
    assert accepted(gcs, packet)
    assert not accepted(gcs, packet)  # the same packet again: a replay


async def _pull_after_forgeries() -> tuple[object, object]:
    """A signed link to the scripted vehicle; once it is up, a forger on 127.0.0.1 sends each
    side one packet in the other's name, signed with a wrong key, a year ahead; then a pull."""
    vehicle = SimVehicle(mission=ArduPilotMissionVehicle.at(-353632622, 1491652374, 584.0))
    async with VehicleServer(vehicle, ["udpin:127.0.0.1:0"], key=KEY) as server, \
            server.running(), \
            MavlinkLink(f"udpout:127.0.0.1:{server.local_port()}", key=KEY,
                        timeouts=FAST) as link:
        port = server.local_port()
        served = server._conns[0]
        await link.wait_vehicle(timeout_s=5.0)
        future = link._conn.mav.signing.timestamp + YEAR
        as_vehicle = signer(WRONG, future, 1, 1, served.mav.signing.link_id)
        as_gcs = signer(WRONG, future, 255, 190, link._conn.mav.signing.link_id)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as forger:
            forger.sendto(heartbeat(as_vehicle), link._conn.port.getsockname())
            forger.sendto(heartbeat(as_gcs), ("127.0.0.1", port))
        def refused() -> tuple[int, int]:
            return link._conn.mav.signing.badsig_count, served.mav.signing.badsig_count

        deadline = asyncio.get_running_loop().time() + 5.0  # (a busy machine reads late)
        while min(refused()) < 1 and asyncio.get_running_loop().time() < deadline:
            await asyncio.sleep(0.01)
        return refused(), await link.run(Download())


def test_a_signed_link_survives_a_forged_future_packet() -> None:
    refused, out = asyncio.run(_pull_after_forgeries())
    assert refused[0] >= 1 and refused[1] >= 1  # both forgeries arrived and were refused
    assert out.ok and len(out.mission) == 1


def test_without_the_guard_the_same_forgery_stops_the_link(monkeypatch) -> None:
    monkeypatch.setattr(signing, "guard_replay_window", lambda mav: None)
    _, out = asyncio.run(_pull_after_forgeries())
    assert out.result is Result.TIMEOUT

