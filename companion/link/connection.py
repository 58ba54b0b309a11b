"""An asyncio MAVLink connection over pymavlink (serial, ``udpin``/``udpout``, ``tcp``),
MAVLink 2 with optional signing, that runs sans-IO mission transfers.

    async with MavlinkLink("udpin:127.0.0.1:14550") as link:
        vehicle = await link.wait_vehicle()
        outcome = await link.run(Download())

The socket (or serial port) is read with the event loop's ``add_reader``; one transfer runs at
a time; our GCS heartbeat goes out at 1 Hz so ``udpout`` peers learn where we are.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink import mavutil

from companion.errors import InputError, LinkError
from companion.link import codec
from companion.link.reader import Reader, cancel_and_wait
from companion.link.signing import setup_signing
from companion.mission.messages import Message
from companion.mission.protocol import Event, Outcome, Progress, Send, Timeouts, Transfer, Work

MAV_TYPE_GCS = 6
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_COMP_ID_ONBOARD_COMPUTER = 191
MAV_AUTOPILOT_INVALID = 8
MAV_AUTOPILOT_ARDUPILOTMEGA = 3


@dataclass(frozen=True, slots=True)
class VehicleInfo:
    """The vehicle whose heartbeat we heard."""

    system: int
    component: int
    autopilot: int
    vehicle_type: int

    @property
    def is_ardupilot(self) -> bool:
        return self.autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA


def signing_key(passphrase: str) -> bytes:
    """The 32-byte MAVLink 2 signing key of a passphrase (SHA-256, as MAVProxy derives it)."""
    return hashlib.sha256(passphrase.encode()).digest()


class MavlinkLink:
    """One pymavlink connection; use it as an async context manager."""

    def __init__(self, url: str, *, source_system: int = 255, source_component: int = 190,
                 key: bytes | None = None, timeouts: Timeouts | None = None,
                 heartbeat_type: int = MAV_TYPE_GCS,
                 on_message: Callable[[Any], None] | None = None):
        """``heartbeat_type``: the MAV_TYPE our heartbeat announces; ``on_message``: called
        with every pymavlink message the vehicle sends (telemetry, modes, ...)."""
        self.url = url
        self.heartbeat_type = heartbeat_type
        self.on_message = on_message
        self.source = (source_system, source_component)
        self.key = key
        self.timeouts = timeouts or Timeouts()
        self.vehicle: VehicleInfo | None = None
        self._conn: Any = None
        self._queue: asyncio.Queue[Message] = asyncio.Queue()
        self._heard = asyncio.Event()
        self._lock = asyncio.Lock()
        self._tasks: list[asyncio.Task[None]] = []
        self.status_texts: collections.deque[str] = collections.deque(maxlen=200)
        self.params: dict[str, float] = {}
        self._param_heard = asyncio.Event()
        self._acks: dict[int, asyncio.Future[int]] = {}  #: COMMAND_LONG id → its MAV_RESULT

    async def __aenter__(self) -> MavlinkLink:
        try:
            self._conn = mavutil.mavlink_connection(
                self.url, source_system=self.source[0], source_component=self.source[1],
                autoreconnect=False)
        except Exception as e:  # pymavlink raises bare OSErrors, serial errors, ValueErrors
            raise LinkError(f"cannot open {self.url}: {e}") from e
        if self.key is not None:
            setup_signing(self._conn, self.key)
        if getattr(self._conn, "fd", None) is None:
            self._conn.close()
            raise InputError(f"connection {self.url!r} has no pollable file descriptor",
                             source="argument", field="--connect")
        self._reader = Reader(self._conn, self._dispatch)
        self._reader.start()
        self._tasks.append(asyncio.create_task(self._heartbeats()))
        return self

    async def __aexit__(self, *exc: object) -> None:
        await cancel_and_wait(self._tasks)
        self._reader.stop()
        self._conn.close()

    # --- receiving -----------------------------------------------------------------------------
    def _dispatch(self, m: Any) -> None:
        t = m.get_type()
        src = (m.get_srcSystem(), m.get_srcComponent())
        if t == "HEARTBEAT" and self.vehicle is None and m.type != MAV_TYPE_GCS \
                and m.autopilot != MAV_AUTOPILOT_INVALID:
            self.vehicle = VehicleInfo(src[0], src[1], m.autopilot, m.type)
            self._heard.set()
        v = self.vehicle
        if v is None or src != (v.system, v.component):
            return
        if self.on_message is not None:
            self.on_message(m)
        if getattr(m, "target_system", self.source[0]) not in (0, self.source[0]):
            return
        if t == "PARAM_VALUE":
            name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else m.param_id
            self.params[name] = float(m.param_value)
            self._param_heard.set()
            return
        if t == "COMMAND_ACK":
            ack = self._acks.get(m.command)
            if ack is not None and not ack.done():
                ack.set_result(int(m.result))
            return
        msg = codec.decode(m)
        if msg is None:
            return
        if t == "STATUSTEXT":
            self.status_texts.append(msg.text)
        if self._lock.locked():  # between transfers nobody reads them (a daemon runs for days)
            self._queue.put_nowait(msg)

    async def _heartbeats(self) -> None:
        while True:
            with contextlib.suppress(OSError):
                self._conn.mav.heartbeat_send(self.heartbeat_type, MAV_AUTOPILOT_INVALID, 0, 0, 0)
            await asyncio.sleep(1.0)

    async def wait_vehicle(self, timeout_s: float = 10.0) -> VehicleInfo:
        """Wait for the first autopilot heartbeat; its sender is the vehicle we talk to."""
        try:
            await asyncio.wait_for(self._heard.wait(), timeout_s)
        except asyncio.TimeoutError:
            hint = ("; udpin: waits for the vehicle to send to us: a vehicle that listens "
                    "itself (companion sim, SITL) needs udpout:HOST:PORT"
                    if self.url.startswith("udpin:") else "")
            raise LinkError(f"no vehicle heartbeat on {self.url} within {timeout_s:g} s{hint}") \
                from None
        assert self.vehicle is not None
        return self.vehicle

    # --- parameters ----------------------------------------------------------------------------
    async def read_params(self, names: list[str], *, timeout_s: float = 1.0,
                          retries: int = 3) -> dict[str, float]:
        """The values of ``names`` the vehicle has (PARAM_REQUEST_READ by name, re-asked up to
        ``retries`` times); names it never answers for are left out."""
        if self.vehicle is None:
            raise LinkError("no vehicle yet: call wait_vehicle() first")
        loop = asyncio.get_running_loop()
        for _ in range(retries + 1):
            missing = [n for n in names if n not in self.params]
            if not missing:
                break
            for name in missing:
                with contextlib.suppress(OSError):
                    self._conn.mav.param_request_read_send(
                        self.vehicle.system, self.vehicle.component, name.encode(), -1)
            deadline = loop.time() + timeout_s
            while any(n not in self.params for n in missing) and loop.time() < deadline:
                self._param_heard.clear()
                with contextlib.suppress(asyncio.TimeoutError):
                    await asyncio.wait_for(self._param_heard.wait(), deadline - loop.time())
        return {n: self.params[n] for n in names if n in self.params}

    # --- commands ------------------------------------------------------------------------------
    async def command(self, command: int, *params: float, timeout_s: float = 5.0,
                      resend_s: float = 0.3) -> int:
        """COMMAND_LONG ``command`` (at most 7 ``params``) to the vehicle, sent again every
        ``resend_s`` (``confirmation`` counting up) until its COMMAND_ACK: the MAV_RESULT.
        No answer within ``timeout_s``: a LinkError."""
        v = self.vehicle
        if v is None:
            raise LinkError("no vehicle yet: call wait_vehicle() first")
        if len(params) > 7:
            raise ValueError(f"COMMAND_LONG has 7 parameters, got {len(params)}")
        values = [*params] + [0.0] * (7 - len(params))
        loop = asyncio.get_running_loop()
        ack: asyncio.Future[int] = loop.create_future()
        self._acks[command] = ack
        deadline = loop.time() + timeout_s
        confirmation = 0
        try:
            while True:
                with contextlib.suppress(OSError):
                    self._conn.mav.command_long_send(v.system, v.component, command,
                                                     confirmation, *values)
                wait_s = max(0.0, min(resend_s, deadline - loop.time()))
                with contextlib.suppress(asyncio.TimeoutError):
                    return await asyncio.wait_for(asyncio.shield(ack), wait_s)
                if loop.time() >= deadline:
                    break
                confirmation = min(confirmation + 1, 255)
        finally:
            del self._acks[command]
        raise LinkError(f"no COMMAND_ACK for command {command} within {timeout_s:g} s")

    # --- transfers -----------------------------------------------------------------------------
    def send(self, msg: Message) -> None:
        if self.vehicle is None:
            raise LinkError("no vehicle yet: call wait_vehicle() first")
        try:
            self._conn.mav.send(codec.encode(self._conn.mav, msg,
                                             (self.vehicle.system, self.vehicle.component)))
        except OSError as e:
            raise LinkError(f"cannot send on {self.url}: {e}") from e

    async def run(self, work: Work, *, timeouts: Timeouts | None = None,
                  on_progress: Callable[[Progress], None] | None = None) -> Outcome:
        """Run one transfer to its end (success or a typed failure in the outcome)."""
        loop = asyncio.get_running_loop()
        async with self._lock:
            while not self._queue.empty():  # answers to earlier transfers are stale now
                self._queue.get_nowait()
            t = Transfer(work, timeouts or self.timeouts)
            self._apply(t.start(loop.time()), on_progress)
            while t.outcome is None:
                deadline = t.next_deadline()
                assert deadline is not None
                try:
                    msg = await asyncio.wait_for(self._queue.get(),
                                                 max(0.0, deadline - loop.time()))
                except asyncio.TimeoutError:
                    self._apply(t.handle_timeout(loop.time()), on_progress)
                    continue
                self._apply(t.receive(msg, loop.time()), on_progress)
            return t.outcome

    def _apply(self, events: list[Event], on_progress: Callable[[Progress], None] | None) -> None:
        for ev in events:
            if isinstance(ev, Send):
                self.send(ev.message)
            elif isinstance(ev, Progress) and on_progress is not None:
                on_progress(ev)
