"""Put a sans-IO vehicle (such as :class:`~companion.sim.ardupilot_mission.
ArduPilotMissionVehicle`) on a real pymavlink connection: it heartbeats as an ArduPilot plane,
answers mission messages from any GCS, and runs its timers on the event loop's clock.

    async with VehicleServer("udpin:127.0.0.1:14550", vehicle):
        ...  # a GCS can now talk to it
"""

from __future__ import annotations

import asyncio
import contextlib
from typing import Any

from pymavlink import mavutil

from companion.link import codec
from companion.link.reader import Reader, cancel_and_wait
from companion.link.signing import setup_signing
from companion.sim.ardupilot_mission import ArduPilotMissionVehicle, Outgoing

MAV_TYPE_FIXED_WING = 1
MAV_AUTOPILOT_ARDUPILOTMEGA = 3


class VehicleServer:
    """Serves ``vehicle`` on ``url`` as system ``system`` component 1 (autopilot); with a
    ``key``, MAVLink 2 signing is required of every GCS."""

    def __init__(self, url: str, vehicle: ArduPilotMissionVehicle, *, system: int = 1,
                 key: bytes | None = None, params: dict[str, float] | None = None):
        self.url = url
        self.vehicle = vehicle
        self.system = system
        self.key = key
        self.params = dict(params or {})  #: answered to PARAM_REQUEST_READ/LIST
        self._tasks: list[asyncio.Task[None]] = []
        self._wake = asyncio.Event()

    async def __aenter__(self) -> VehicleServer:
        self._conn: Any = mavutil.mavlink_connection(self.url, source_system=self.system,
                                                     source_component=1)
        if self.key is not None:  # sign what we send, drop what is not signed with our key
            setup_signing(self._conn, self.key)
        self._loop = asyncio.get_running_loop()
        self.vehicle.booted_at_s = self._loop.time()
        self._reader = Reader(self._conn, self._on_message)
        self._reader.start()
        self._tasks = [asyncio.create_task(self._heartbeats()),
                       asyncio.create_task(self._timers())]
        return self

    async def __aexit__(self, *exc: object) -> None:
        await cancel_and_wait(self._tasks)
        self._reader.stop()
        self._conn.close()

    def _send(self, out: list[Outgoing]) -> None:
        for o in out:
            with contextlib.suppress(OSError):
                self._conn.mav.send(codec.encode(self._conn.mav, o.message, o.to))
        self._wake.set()

    def _on_message(self, m: Any) -> None:
        if getattr(m, "target_system", self.system) not in (0, self.system):
            return
        if m.get_type() in ("PARAM_REQUEST_READ", "PARAM_REQUEST_LIST"):
            self._answer_params(m)
            return
        msg = codec.decode(m)
        if msg is not None:
            sender = (m.get_srcSystem(), m.get_srcComponent())
            self._send(self.vehicle.receive(msg, sender, self._loop.time()))

    def _answer_params(self, m: Any) -> None:
        names = sorted(self.params)
        if m.get_type() == "PARAM_REQUEST_READ":
            name = m.param_id.rstrip("\x00")
            if m.param_index >= 0 and m.param_index < len(names):
                name = names[m.param_index]
            names = [name] if name in self.params else []
        for name in names:
            with contextlib.suppress(OSError):
                self._conn.mav.param_value_send(name.encode(), self.params[name],
                                                mavutil.mavlink.MAV_PARAM_TYPE_REAL32,
                                                len(self.params), sorted(self.params).index(name))

    async def _heartbeats(self) -> None:
        while True:
            with contextlib.suppress(OSError):
                self._conn.mav.heartbeat_send(MAV_TYPE_FIXED_WING, MAV_AUTOPILOT_ARDUPILOTMEGA,
                                              0, 0, 4)
                self._conn.mav.send(codec.encode(self._conn.mav,
                                                 self.vehicle.current_message(), (0, 0)))
            await asyncio.sleep(1.0)

    async def _timers(self) -> None:
        while True:
            deadline = self.vehicle.next_deadline()
            self._wake.clear()
            timeout = None if deadline is None else max(0.0, deadline - self._loop.time())
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self._wake.wait(), timeout)
            self._send(self.vehicle.handle_timeout(self._loop.time()))
