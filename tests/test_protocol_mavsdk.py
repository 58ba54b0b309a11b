"""Our GCS side against MAVSDK's MissionRawServer as an independent vehicle, over UDP on
127.0.0.1, cleanly and through a lossy proxy (30 % drops, 5 % duplicates, reordering)."""

from __future__ import annotations

import asyncio

import pytest

from companion.link.connection import MavlinkLink
from companion.link.safe_write import retrying
from companion.mission.model import Cmd, Mission, MissionItem
from companion.mission.protocol import Download, Result, Timeouts, Upload
from tests.mavsdk_vehicle import mavsdk_vehicle
from tests.ports import free_udp_port
from tests.udp_proxy import LossyUdpProxy


def survey(n: int) -> Mission:
    """n items: home, takeoff, speed, then waypoints with camera triggers every tenth."""
    items = []
    for i in range(n):
        if i == 0:
            it = MissionItem(0, 0, Cmd.NAV_WAYPOINT, x=-353632622, y=1491652374, z=584.0)
        elif i == 1:
            it = MissionItem(1, 3, Cmd.NAV_TAKEOFF, param1=15.0, x=-353612345, y=1491651234,
                             z=60.0)
        elif i % 10 == 2:
            it = MissionItem(i, 2, Cmd.DO_SET_CAM_TRIGG_DIST, param1=30.0 + i, param3=1.0)
        else:
            it = MissionItem(i, 6, Cmd.NAV_WAYPOINT, param2=float(i % 7), x=-353600000 + 37 * i,
                             y=1491600000 - 53 * i, z=100.0 + 0.01 * i)
        items.append(it)
    return Mission(tuple(items))


async def _round_trip(n: int, lossy: bool, seed: int = 7, attempts: int = 1) -> tuple:
    """Upload then download ``n`` items, each transfer run up to ``attempts`` times (as sync
    and push do, ``--attempts``)."""
    port = free_udp_port()
    timeouts = Timeouts(default_s=0.1, item_s=0.05, retries=5) if lossy else Timeouts()
    with mavsdk_vehicle(port, timeout_s=0.1 if lossy else None) as vehicle:
        if lossy:
            front = free_udp_port()
            proxy = LossyUdpProxy(front, port, seed=seed)
            await proxy.__aenter__()
            port = front
        try:
            async with MavlinkLink(f"udpout:127.0.0.1:{port}", timeouts=timeouts) as link:
                await link.wait_vehicle(timeout_s=20.0)
                run = retrying(link.run, attempts)
                m = survey(n)
                up = await run(Upload(m))
                await vehicle.upload_ended(timeout_s=3.0)
                settled = vehicle.upload_done
                down = await run(Download())
        finally:
            if lossy:
                await proxy.__aexit__()
        # what the vehicle really holds, read again over a clean link by another GCS
        async with MavlinkLink(f"udpout:127.0.0.1:{vehicle.port}", source_system=254) as clean:
            await clean.wait_vehicle(timeout_s=20.0)
            truth = await clean.run(Download())
        assert truth.ok, str(truth)
        return m, up, down, vehicle.stored, truth.mission, settled


@pytest.mark.parametrize("n", [1, 100, 2000])
def test_upload_and_download_are_exact(n: int) -> None:
    m, up, down, stored, truth, _ = asyncio.run(_round_trip(n, lossy=False))
    assert up.ok, str(up)
    assert stored == m == truth
    assert down.ok, str(down)
    assert down.mission == m


CLEAN_ERRORS = (Result.TIMEOUT, Result.CANCELLED, Result.VEHICLE_ERROR, Result.PROTOCOL_ERROR)


@pytest.mark.parametrize("n", [1, 100, 2000])
def test_lossy_link_gives_the_exact_mission_or_a_clean_error(n: int) -> None:
    m, up, down, stored, truth, settled = asyncio.run(_round_trip(n, lossy=True))
    assert up.ok or up.result in CLEAN_ERRORS, str(up)
    assert down.ok or down.result in CLEAN_ERRORS, str(down)
    if up.ok:
        assert stored == m == truth
    if down.ok:  # never a silent difference
        # MAVSDK, like ArduPilot, stores part of a failed upload, but only when its own
        # (slower) timers give up; until then it still serves the old, empty list.
        assert down.mission == truth or (not settled and down.mission == Mission())
    # whatever MAVSDK kept of a failed upload is a prefix of what we sent, in order
    assert truth.items == m.items[:len(truth)]


@pytest.mark.parametrize("n", [1, 20])
def test_lossy_link_delivers_the_exact_mission_within_attempts(n: int) -> None:
    """Not every lossy transfer may fail: with the CLI's re-runs of a transfer (20 here), both
    directions get through, exact."""
    m, up, down, stored, truth, _ = asyncio.run(_round_trip(n, lossy=True, attempts=20))
    assert up.ok, str(up)
    assert down.ok, str(down)
    assert stored == m == truth == down.mission
