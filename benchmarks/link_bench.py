"""Mission transfer speed against the protocol's lower bound (items × round trip).

1. Loopback UDP on 127.0.0.1, through the real pymavlink transport: the scripted ArduPilot
   mission storage in the simulated plane (companion.sim.vehicle) and MAVSDK's MissionRawServer.
2. A simulated 57,600-baud radio with 50 ms latency each way (simulated time, sans-IO machines):
   the bound is items × (2 × latency + request and item serialisation time).

Run: PYTHONPATH=. python benchmarks/link_bench.py
"""

from __future__ import annotations

import asyncio
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from companion.link.connection import MavlinkLink  # noqa: E402
from companion.mission.messages import Item, ItemRequest  # noqa: E402
from companion.mission.model import Mission, MissionItem  # noqa: E402
from companion.mission.protocol import Download, Transfer, Upload  # noqa: E402
from companion.sim.ardupilot_mission import (  # noqa: E402
    ArduPilotMissionConfig,
    ArduPilotMissionVehicle,
)
from companion.sim.channel import LinkModel, SimulatedChannel, wire_bytes  # noqa: E402
from tests.ports import free_udp_port  # noqa: E402
from tests.test_mission_cli import served  # noqa: E402

N = 655
HOME = (-353632622, 1491652374, 584.0)


def mission(n: int = N) -> Mission:
    return Mission(tuple([MissionItem(0, 0, 16, x=HOME[0], y=HOME[1], z=HOME[2])] + [
        MissionItem(i, 3, 16, x=HOME[0] + 100 * i, y=HOME[1] + 50 * i, z=100.0)
        for i in range(1, n)]))


def plane() -> ArduPilotMissionVehicle:
    return ArduPilotMissionVehicle.at(*HOME, config=ArduPilotMissionConfig(boot_busy_s=0.0))


async def _measure(port: int, label: str) -> None:
    async with MavlinkLink(f"udpout:127.0.0.1:{port}") as link:
        await link.wait_vehicle()
        m = mission()
        # round trip: one-item downloads need 2 exchanges (list→count, request→item) + ack
        await link.run(Upload(mission(1)))
        rtts = []
        for _ in range(30):
            t0 = time.perf_counter()
            await link.run(Download())
            rtts.append((time.perf_counter() - t0) / 2)
        rtt = statistics.median(rtts)
        t0 = time.perf_counter()
        up = await link.run(Upload(m))
        t_up = time.perf_counter() - t0
        t0 = time.perf_counter()
        down = await link.run(Download())
        t_down = time.perf_counter() - t0
        assert up.ok and down.ok, (up, down)
        bound = N * rtt
        print(f"loopback {label:9s}: round trip {rtt * 1e6:6.0f} us, bound {bound * 1e3:6.1f} ms;"
              f" upload {t_up * 1e3:6.1f} ms ({t_up / bound:4.2f}x), download "
              f"{t_down * 1e3:6.1f} ms ({t_down / bound:4.2f}x)")


def loopback_ardupilot() -> None:
    with served(plane()) as port:
        asyncio.run(_measure(port, "ArduPilot"))


def loopback_mavsdk() -> None:
    from tests.mavsdk_vehicle import mavsdk_vehicle

    port = free_udp_port()
    with mavsdk_vehicle(port):
        asyncio.run(_measure(port, "MAVSDK"))


def radio(drop: float = 0.0) -> None:
    model = LinkModel(latency_s=0.05, baud=57600.0, drop=drop)
    ch = SimulatedChannel(plane(), model, seed=1)
    m = mission()
    per_item = 2 * model.latency_s + (wire_bytes(ItemRequest(0)) + wire_bytes(Item(m[1]))) \
        * 10.0 / model.baud
    bound = N * per_item
    t0 = ch.now
    up = ch.run(Transfer(Upload(m)))
    t_up = ch.now - t0
    t0 = ch.now
    down = ch.run(Transfer(Download()))
    t_down = ch.now - t0
    print(f"57600 baud, 50 ms, {drop:4.0%} loss: round trip {per_item * 1e3:6.2f} ms, bound "
          f"{bound:5.1f} s; upload {t_up:5.1f} s ({t_up / bound:4.2f}x, {up.result.name}), "
          f"download {t_down:5.1f} s ({t_down / bound:4.2f}x, {down.result.name})")


if __name__ == "__main__":
    print(f"{N} items (ArduPlane's default capacity)")
    radio()
    radio(0.01)
    radio(0.05)
    loopback_ardupilot()
    loopback_mavsdk()
