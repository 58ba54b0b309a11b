"""The traffic replanner in ``companion serve`` (issue 13): decision → verified rewrite on a
simulated 57,600-baud radio (goal < 2 s).

The simulated ArduPlane (real time, speedup 1) flies the demo mission; the daemon
(``replanner: on``, ``policy: off``) reaches it through ``tests/udp_proxy.py`` with ``baud``
(8N1: every datagram occupies the line for bytes × 10 / 57,600 s, each direction on its own),
sharing the line with the vehicle's telemetry at 10 Hz. An ADS-B intruder comes head-on on the
leg w2 → w3 (the encounter of ``tests/test_serve.py``). Printed: the time from the decision
to the verified rewrite (backup download, partial write of the items ahead, read-back and
compare), the items written, and the flown separation.

Run: PYTHONPATH=. python benchmarks/replan_rewrite_bench.py   (about 150 s; prints numbers, no
assertions)
"""

from __future__ import annotations

import asyncio
import math
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from companion.link.connection import MavlinkLink  # noqa: E402
from companion.mission.demo_mission import demo_mission  # noqa: E402
from companion.service.config import Policy, ServeConfig  # noqa: E402
from companion.service.daemon import Service  # noqa: E402
from companion.sim.scenario import Scenario  # noqa: E402
from tests.ports import free_udp_port  # noqa: E402
from tests.test_serve import MEET_S, Sim, _intruder  # noqa: E402
from tests.udp_proxy import LossyUdpProxy  # noqa: E402

BAUD = 57600.0


async def encounter(tmp: Path) -> None:
    scenario = Scenario(mission=demo_mission())
    async with Sim(speedup=1.0, scenario=scenario) as sim:
        v = sim.vehicle
        radio = free_udp_port()
        async with LossyUdpProxy(radio, sim.ports[1], drop=0.0, duplicate=0.0, reorder=0.0,
                                 baud=BAUD) as line:
            service = Service(ServeConfig(connect=f"udpout:127.0.0.1:{radio}", state_dir=tmp,
                                          policy=Policy.OFF, replanner=True))
            stop = asyncio.Event()
            task = asyncio.create_task(service.run(stop))
            while not service.ready or not v.home_set():
                await asyncio.sleep(0.1)
            async with MavlinkLink(f"udpout:127.0.0.1:{sim.ports[0]}") as gcs:
                await gcs.wait_vehicle(10.0)
                await gcs.command(176, 1, 10)  # AUTO
                await gcs.command(400, 1)      # arm: launched
            t0 = v.now_s
            intruder = _intruder(0.0, t0)
            v.scenario = replace(scenario, traffic=(intruder,))
            separation_m = math.inf
            while v.now_s < t0 + MEET_S + 20.0:
                own, _ = v.position()
                if own is not None:
                    e, n, _ = intruder.position(v.now_s)
                    separation_m = min(separation_m, math.hypot(own.east_m - e,
                                                                own.north_m - n))
                await asyncio.sleep(0.1)
            (planner,) = service.planners
            for r in planner.rewrites:
                print(f"57,600 baud: {r.kind} -> {r.outcome} in {r.took_s:.2f} s "
                      f"({len(v.mission.stored())} items on the vehicle, "
                      f"{line.counts['in']} messages on the line)")
            if not planner.rewrites:
                print("no decision")
            print(f"flown separation {separation_m:.0f} m")
            stop.set()
            await asyncio.wait_for(task, 5.0)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        asyncio.run(encounter(Path(tmp)))


if __name__ == "__main__":
    main()
