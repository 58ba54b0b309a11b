"""MAVSDK's MissionRawServer (a native, independent implementation of the vehicle side of the
mission protocol) as a vehicle on 127.0.0.1 UDP, for tests."""

from __future__ import annotations

import asyncio
import ctypes
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe
from mavsdk.cmavsdk_loader import _cmavsdk_lib
from mavsdk.plugins.mission_raw_server import MissionRawServer

from companion.mission.model import FIELDS, Mission, MissionItem

_quiet = None


def _silence() -> None:
    """MAVSDK logs every discovery to stdout; keep test output readable."""
    global _quiet
    if _quiet is None:
        _quiet = log_subscribe(lambda *a: True)


class MavsdkVehicle:
    """The vehicle: a MAVSDK instance with a MissionRawServer, listening on ``port``."""

    def __init__(self, port: int, timeout_s: float | None = None):
        _silence()
        self.port = port
        self.mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
        if timeout_s is not None:  # the transfer timeout; the Python binding does not wrap it
            f = _cmavsdk_lib.mavsdk_set_timeout_s
            f.argtypes, f.restype = [ctypes.c_void_p, ctypes.c_double], None
            f(self.mavsdk._handle, timeout_s)
        result = self.mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        if int(result) != 0:
            raise RuntimeError(f"MAVSDK could not listen on 127.0.0.1:{port}: {result!r}")
        self.server = MissionRawServer(self.mavsdk.server_component())
        self.uploads: list[tuple[str, int]] = []
        self._stored = Mission()
        self._lock = threading.Lock()
        self.server.subscribe_incoming_mission(self._incoming)

    def _incoming(self, result, plan, _user) -> None:
        """MAVSDK reports every upload that ended; ``stored`` follows the successful ones
        (what it serves after a failed one is read back over a clean link instead)."""
        with self._lock:
            self.uploads.append((result.name, len(plan.mission_items)))
            if result.name == "SUCCESS":
                self._stored = Mission(tuple(MissionItem(
                    **{f: getattr(it, f) for f in FIELDS}) for it in plan.mission_items))

    async def upload_ended(self, timeout_s: float) -> None:
        """Wait until MAVSDK has reported the end of an upload (it keeps running its own
        timers after ours gave up, and may store part of a failed upload when they fire).
        A ``BUSY`` report is not the end: it answers a re-sent ``MISSION_COUNT`` while the
        first upload goes on."""
        loop = asyncio.get_running_loop()
        stop = loop.time() + timeout_s
        while not self.upload_done and loop.time() < stop:
            await asyncio.sleep(0.01)

    @property
    def upload_done(self) -> bool:
        with self._lock:
            return any(result != "BUSY" for result, _ in self.uploads)

    @property
    def stored(self) -> Mission:
        with self._lock:
            return self._stored

    def close(self) -> None:
        self.mavsdk.destroy()


@contextmanager
def mavsdk_vehicle(port: int, timeout_s: float | None = None) -> Iterator[MavsdkVehicle]:
    v = MavsdkVehicle(port, timeout_s)
    try:
        yield v
    finally:
        v.close()
