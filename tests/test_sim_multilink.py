"""The simulated vehicle's links behave as ArduPilot's serial ports do (a GCS on SERIAL0, the
companion on SERIAL2): what one link sends to the autopilot, and the autopilot's answers to it,
are not seen on the other; broadcasts (HEARTBEAT, MISSION_CURRENT, telemetry, the autopilot's
own STATUSTEXTs) go to both. This is what ``companion serve`` has to live with."""

from __future__ import annotations

import asyncio
from typing import Any

from companion.link.connection import MavlinkLink
from companion.mission.demo_mission import demo_mission
from companion.mission.protocol import Upload

from .test_serve import Sim


def test_a_ground_stations_upload_is_invisible_on_the_companions_link() -> None:
    seen: list[Any] = []

    async def go() -> tuple[list[str], list[str]]:
        sim = Sim()
        companion = MavlinkLink(f"udpout:127.0.0.1:{sim.ports[1]}", source_system=1,
                                source_component=191, heartbeat_type=18,
                                on_message=seen.append)
        gcs = MavlinkLink(f"udpout:127.0.0.1:{sim.ports[0]}")
        async with sim, companion, gcs:
            await companion.wait_vehicle(10.0)
            await gcs.wait_vehicle(10.0)
            await asyncio.sleep(0.3)  # storage busy after boot
            before = len(seen)
            out = await gcs.run(Upload(demo_mission()))
            assert out.ok, out
            await asyncio.sleep(0.5)
            return [m.get_type() for m in seen[before:]], list(gcs.status_texts)

    types, gcs_texts = asyncio.run(go())
    assert "Flight plan received" in gcs_texts
    for t in ("MISSION_COUNT", "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK",
              "MISSION_ITEM", "MISSION_ITEM_INT"):
        assert t not in types, t
    texts = [m.text for m in seen if m.get_type() == "STATUSTEXT"]
    assert "Flight plan received" not in texts
    assert {"HEARTBEAT", "MISSION_CURRENT", "GLOBAL_POSITION_INT"} <= set(types)
    totals = [m.total for m in seen if m.get_type() == "MISSION_CURRENT"]
    assert totals[0] == 0 and totals[-1] == len(demo_mission()) - 1  # all the companion sees
