"""The simulated vehicle served over pymavlink connections, on a clock ``speedup`` × real time."""

from __future__ import annotations

import asyncio
import contextlib
import math
import socket
from collections.abc import AsyncIterator, Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

from companion.errors import InputError, LinkError
from companion.link.signing import setup_signing
from companion.sim.ardupilot_mission import Address, ArduPilotMissionVehicle
from companion.sim.telemetry import COMPONENT_ID, SYSTEM_ID
from companion.sim.tlog import TlogWriter


class Served(Protocol):
    """What :class:`VehicleServer` asks of the vehicle it serves (``sim.vehicle.SimVehicle``):
    named here so that the server needs nothing of the vehicle module, which builds on it."""

    now_s: float  #: the simulated clock, seconds
    mission: ArduPilotMissionVehicle  #: its mission protocol (the server sets its time scale)

    def deliver(self, m: Any) -> int:
        """A message from the link; how many times it was handled (faults: 0, 1 or 2)."""

    def take_outbox_timed(self) -> list[tuple[float, Address | None, Any]]:
        """What it sent since the last call: (simulated time, to whom or None for all, msg)."""

    def advance_to(self, t_s: float) -> None:
        """Run the simulated clock to ``t_s``."""


def claim_udp_port(url: str) -> None:
    """Refuse a ``udpin:HOST:PORT`` that something else has bound already. pymavlink binds
    with SO_REUSEADDR, so a second vehicle on the same port would start silently and the two
    would steal each other's packets; a bind without it fails if the port is taken."""
    kind, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    if kind != "udpin" or not port.isdigit():
        return
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind((host or "0.0.0.0", int(port)))
        except OSError as e:
            raise LinkError(f"cannot serve {url}: {e.strerror} (another companion sim or a "
                            "ground station is bound to it; pick another port with "
                            "--connect)") from None


class VehicleServer:
    """Run a vehicle (:class:`Served`: ``sim.vehicle.SimVehicle``) over pymavlink
    connections, ``speedup`` × real time.

        async with VehicleServer(vehicle, ["udpin:127.0.0.1:14550"], speedup=10) as server:
            await server.run(stop_event)
    """

    def __init__(self, vehicle: Served, urls: Sequence[str], *, speedup: float = 1.0,
                 tlog: str | Path | None = None, tick_s: float = 0.005,
                 max_sim_s: float | None = None, key: bytes | None = None,
                 protocol_speedup: float = 1.0):
        """``protocol_speedup``: the vehicle's mission-protocol timers (re-request after 1 s,
        give up an upload after 8 s without an item) run that many times faster than the
        ground station's wall clock. Default 1: ArduPilot's real intervals at any
        ``speedup``; more only for a client whose own timers are as much shorter
        (``companion --resend-timeout``), e.g. a test over a lossy simulated link."""
        if not urls:
            raise InputError("give at least one connection", field="--connect")
        if not (math.isfinite(speedup) and speedup > 0.0):
            raise InputError("must be a positive number", field="--speedup")
        if not (math.isfinite(protocol_speedup) and protocol_speedup > 0.0):
            raise InputError("must be a positive number", field="--protocol-speedup")
        self.vehicle = vehicle
        vehicle.mission.link_time_scale = speedup / protocol_speedup
        self.urls = list(urls)
        self.speedup = speedup
        self.tlog_path = tlog
        self.tick_s = tick_s
        self.max_sim_s = max_sim_s
        self.key = key  #: MAVLink 2 signing key: sign what we send, accept only what it signed
        self._conns: list[Any] = []
        self._routes: dict[Address, Any] = {}
        self._fds: dict[int, int] = {}
        self._tlog: TlogWriter | None = None
        self._stack = contextlib.AsyncExitStack()
        self._held = False

    async def __aenter__(self) -> VehicleServer:
        from pymavlink import mavutil

        try:
            if self.tlog_path is not None:
                fh = self._stack.enter_context(open(self.tlog_path, "wb"))  # noqa: SIM115
                self._tlog = TlogWriter(fh)
            for url in self.urls:
                claim_udp_port(url)
                try:
                    conn = mavutil.mavlink_connection(url, source_system=SYSTEM_ID,
                                                      source_component=COMPONENT_ID,
                                                      autoreconnect=True)
                except Exception as e:  # pymavlink raises bare OSErrors and ValueErrors
                    raise LinkError(f"cannot open {url}: {e}") from e
                self._stack.callback(conn.close)
                if self.key is not None:
                    setup_signing(conn, self.key)
                self._conns.append(conn)
                if getattr(conn, "fd", None) is not None:
                    self._watch(conn)
                    self._stack.callback(self._unwatch, conn)
        except BaseException:
            await self._stack.aclose()
            raise
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self._stack.aclose()

    def _watch(self, conn: Any) -> None:
        asyncio.get_running_loop().add_reader(conn.fd, self._readable, conn)
        self._fds[id(conn)] = conn.fd

    def _unwatch(self, conn: Any) -> None:
        fd = self._fds.pop(id(conn), None)
        if fd is not None:
            asyncio.get_running_loop().remove_reader(fd)

    def _tcp_closed(self, conn: Any) -> bool:
        """pymavlink's ``tcpin`` swaps its descriptor on accept and never notices a client
        that hung up: detect that, go back to listening."""
        port = getattr(conn, "port", None)
        if not hasattr(conn, "listen") or port is None:
            return False
        try:
            if port.recv(1, socket.MSG_PEEK) != b"":
                return False
        except (BlockingIOError, InterruptedError):
            return False
        except OSError:
            pass
        port.close()
        conn.port = None
        conn.fd = conn.listen.fileno()
        return True

    def _readable(self, conn: Any) -> None:
        if not self._tcp_closed(conn):
            self._receive(conn)
        if self._fds.get(id(conn)) != conn.fd:  # tcpin accepted or lost its client
            self._unwatch(conn)
            self._watch(conn)

    def _receive(self, conn: Any) -> None:
        v = self.vehicle
        while True:
            try:
                m = conn.recv_msg()
            except OSError:
                break
            if m is None:
                break
            if m.get_type() == "BAD_DATA":
                continue
            self._routes[(m.get_srcSystem(), m.get_srcComponent())] = conn
            if v.deliver(m) and self._tlog is not None:
                self._tlog.write(v.now_s, m)
            if m.get_type() == "STATUSTEXT":  # ArduPilot routes a component's texts onward
                for other in self._conns:
                    if other is not conn:
                        with contextlib.suppress(OSError):
                            other.write(m.get_msgbuf())
        self._flush()

    def _flush(self) -> None:
        v = self.vehicle
        for t_s, to, msg in v.take_outbox_timed():
            conns = self._conns if to is None or to not in self._routes else [self._routes[to]]
            for conn in conns:
                with contextlib.suppress(OSError):
                    conn.mav.send(msg)
            if self._tlog is not None:  # stamped when sent, not when the loop got to it
                self._tlog.write(t_s, msg)

    def hold(self, until_s: float | None = None) -> None:
        """Stop the simulated clock (the vehicle still answers what it receives), first
        running it on to ``until_s`` if given: a flight started from a held clock at a fixed
        simulated time is the same flight whatever the wall clock did before."""
        self._held = True
        if until_s is not None:
            self.vehicle.advance_to(until_s)
            self._flush()

    def release(self) -> None:
        """Let the simulated clock run with the wall clock again."""
        self._held = False

    def local_port(self, index: int = 0) -> int:
        """The port connection ``index`` listens on (a ``udpin:``/``tcpin:`` URL with port 0
        gets one from the system: no other test or process can take it first)."""
        conn = self._conns[index]
        sock = getattr(conn, "listen", None) or conn.port
        return int(sock.getsockname()[1])

    def bound_url(self, index: int = 0) -> str:
        """URL ``index`` as served: a ``udpin:``/``tcpin:`` port 0 replaced by its port."""
        url = self.urls[index]
        kind, _, rest = url.partition(":")
        host, _, port = rest.rpartition(":")
        if kind in ("udpin", "tcpin") and port == "0":
            return f"{kind}:{host}:{self.local_port(index)}"
        return url

    @contextlib.asynccontextmanager
    async def running(self) -> AsyncIterator[VehicleServer]:
        """:meth:`run` in a task for the body of the ``async with``."""
        stop = asyncio.Event()
        task = asyncio.create_task(self.run(stop))
        try:
            yield self
        finally:
            stop.set()
            await task

    async def run(self, stop: asyncio.Event,
                  on_tick: Callable[[Served], None] | None = None) -> None:
        """Advance the simulated clock with the wall clock until ``stop`` is set (or
        ``max_sim_s`` of simulated time have passed)."""
        loop = asyncio.get_running_loop()
        v = self.vehicle
        wall0, sim0 = loop.time(), v.now_s
        while not stop.is_set():
            if self._held:  # the clock stands; messages are still answered
                wall0, sim0 = loop.time(), v.now_s
            target = sim0 + (loop.time() - wall0) * self.speedup
            if target - v.now_s > 1.0:  # behind (a slow machine): do not try to catch up
                wall0 += (target - v.now_s - 1.0) / self.speedup
                target = v.now_s + 1.0
            v.advance_to(target)
            self._flush()
            if on_tick is not None:
                on_tick(v)
            if self.max_sim_s is not None and v.now_s >= self.max_sim_s:
                return
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(stop.wait(), self.tick_s)
