"""Signing that one forged packet cannot poison (issue 9 item 4): a packet signed with a wrong
key, claiming the peer's stream with a timestamp a year ahead, must not make the link reject
the genuine packets that follow (plain pymavlink does: it stores the timestamp first)."""

from __future__ import annotations

import asyncio
import socket

import pytest
from pymavlink.dialects.v20 import common as mavlink

from companion.link import signing
from companion.link.connection import MavlinkLink, signing_key
from companion.link.signing import guard_replay_window, signature_matches
from companion.mission.protocol import Download, Result, Timeouts
from companion.sim.ardupilot_mission import ArduPilotMissionVehicle
from companion.sim.vehicle_server import VehicleServer
from tests.test_mission_cli import free_port

FAST = Timeouts(default_s=0.1, item_s=0.05, retries=2)
KEY = signing_key("correct horse battery staple")
WRONG = signing_key("a guess")
TICKS_PER_S = 100_000  # signing timestamps are in 10 µs
YEAR = 365 * 86400 * TICKS_PER_S


def _signer(key: bytes, timestamp: int, system: int, component: int,
            link_id: int) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = timestamp
    return mav


def _heartbeat(mav: mavlink.MAVLink) -> bytes:
    return bytes(mav.heartbeat_encode(1, 3, 0, 0, 4).pack(mav))


def _accepted(receiver: mavlink.MAVLink, packet: bytes) -> bool:
    try:
        receiver.decode(bytearray(packet))
    except mavlink.MAVError:
        return False
    return True


def test_signature_matches_only_the_key_and_the_bytes_it_signed() -> None:
    packet = _heartbeat(_signer(KEY, 10**12, 1, 1, 0))
    assert signature_matches(KEY, packet)
    assert not signature_matches(WRONG, packet)
    tampered = bytearray(packet)
    tampered[12] ^= 1  # a payload byte
    assert not signature_matches(KEY, tampered)
    assert not signature_matches(KEY, packet[:6])


@pytest.mark.parametrize("guarded", [False, True])
def test_a_forged_future_timestamp_and_the_genuine_stream(guarded: bool) -> None:
    now = 370 * 86400 * TICKS_PER_S * 10
    vehicle = _signer(KEY, now, 1, 1, 0)
    forger = _signer(WRONG, now + YEAR, 1, 1, 0)
    gcs = _signer(KEY, now, 255, 190, 1)
    if guarded:
        guard_replay_window(gcs)
    assert _accepted(gcs, _heartbeat(vehicle))
    assert not _accepted(gcs, _heartbeat(forger))
    later = [_accepted(gcs, _heartbeat(vehicle)) for _ in range(10)]
    # unguarded is pymavlink's own order (the upstream bug, so that this test's forgery is
    # known to be one that poisons): every genuine packet after the forgery is refused
    assert later == [guarded] * 10
    replayed = _heartbeat(vehicle)
    assert _accepted(gcs, replayed) is guarded
    assert not _accepted(gcs, replayed)  # the guard keeps pymavlink's replay check


async def _pull_after_forgeries() -> tuple[object, object]:
    """A signed link to the scripted vehicle; once it is up, a forger on 127.0.0.1 sends each
    side one packet in the other's name, signed with a wrong key, a year ahead; then a pull."""
    port = free_port()
    vehicle = ArduPilotMissionVehicle.at(-353632622, 1491652374, 584.0)
    async with VehicleServer(f"udpin:127.0.0.1:{port}", vehicle, key=KEY) as server, \
            MavlinkLink(f"udpout:127.0.0.1:{port}", key=KEY, timeouts=FAST) as link:
        await link.wait_vehicle(timeout_s=5.0)
        future = link._conn.mav.signing.timestamp + YEAR
        as_vehicle = _signer(WRONG, future, 1, 1, server._conn.mav.signing.link_id)
        as_gcs = _signer(WRONG, future, 255, 190, link._conn.mav.signing.link_id)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as forger:
            forger.sendto(_heartbeat(as_vehicle), link._conn.port.getsockname())
            forger.sendto(_heartbeat(as_gcs), ("127.0.0.1", port))
        await asyncio.sleep(0.3)
        refused = link._conn.mav.signing.badsig_count, server._conn.mav.signing.badsig_count
        return refused, await link.run(Download())


def test_a_signed_link_survives_a_forged_future_packet() -> None:
    refused, out = asyncio.run(_pull_after_forgeries())
    assert refused[0] >= 1 and refused[1] >= 1  # both forgeries arrived and were refused
    assert out.ok and len(out.mission) == 1


def test_without_the_guard_the_same_forgery_stops_the_link(monkeypatch) -> None:
    monkeypatch.setattr(signing, "guard_replay_window", lambda mav: None)
    _, out = asyncio.run(_pull_after_forgeries())
    assert out.result is Result.TIMEOUT

