"""An asyncio MAVLink connection over pymavlink (serial, ``udpin``/``udpout``, ``tcp``),
MAVLink 2 with optional signing, that runs sans-IO mission transfers.

    async with MavlinkLink("udpin:127.0.0.1:14550") as link:
        vehicle = await link.wait_vehicle()
        outcome = await link.run(Download())

The socket (or serial port) is read with the event loop's ``add_reader`` (bounded work per
wake-up, :mod:`companion.link.reader`); one transfer runs at a time; our GCS heartbeat goes out at
1 Hz so ``udpout`` peers learn where we are.

The vehicle is the autopilot asked for (``target_system``/``target_component``), else the one
autopilot heard: heartbeats of gimbals, cameras, trackers, ground stations and other
non-vehicle components never make a vehicle, and several systems heard make
:meth:`MavlinkLink.wait_vehicle` an error listing them. A transfer ends as ``LINK_LOST`` when
the vehicle's heartbeat stops for ``heartbeat_loss_s`` or the TCP peer closes; the next one
waits that long for a heartbeat once, and after a loss it fails at once. Mission messages
waiting for a transfer are a bounded queue (``QUEUE_MAX``; more are dropped and counted).
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import hashlib
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink import mavutil

from companion.errors import InputError, LinkError
from companion.link import codec
from companion.link.reader import Reader, cancel_and_wait
from companion.link.signing import setup_signing
from companion.mission.messages import Message
from companion.mission.protocol import (
    Clear,
    Event,
    Outcome,
    PartialWrite,
    Progress,
    Result,
    Send,
    Timeouts,
    Transfer,
    Upload,
    Work,
)

MAV_TYPE_GCS = 6
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_COMP_ID_ONBOARD_COMPUTER = 191
MAV_AUTOPILOT_INVALID = 8
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_CMD_REQUEST_MESSAGE = 512
#: MAV_TYPEs that are never the vehicle, whatever their heartbeat's autopilot field says:
#: antenna tracker, GCS, onboard controller, gimbal, ADS-B, camera, charging station, FLARM,
#: servo, Open Drone ID, battery, parachute, log, OSD, IMU, GPS, winch.
NOT_A_VEHICLE = frozenset({5, 6, 18, 26, 27, 30, 31, 32, 33, 34, 36, 37, 38, 39, 40, 41, 42})
QUEUE_MAX = 1024  #: mission messages held for the running transfer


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
                 on_message: Callable[[Any], None] | None = None,
                 decode: frozenset[str] | None = None,
                 target_system: int | None = None, target_component: int | None = None,
                 heartbeat_loss_s: float = 10.0):
        """``heartbeat_type``: the MAV_TYPE our heartbeat announces; ``on_message``: called
        with every pymavlink message the vehicle sends (telemetry, modes, ...); ``decode``:
        the message types ``on_message`` needs, besides the link's own
        (:data:`~companion.link.codec.LINK_MESSAGES`); others are dropped undecoded (None:
        every message is decoded); ``target_system``/``target_component``: the vehicle to
        talk to (None: the one heard); ``heartbeat_loss_s``: silence of the vehicle's
        heartbeat that ends a transfer."""
        self.url = url
        self.target = (target_system, target_component)
        self.heartbeat_loss_s = heartbeat_loss_s
        self.heard: dict[tuple[int, int], VehicleInfo] = {}  #: every autopilot heard
        self.dropped = 0  #: mission messages dropped because the queue was full
        self.rtt_s: float | None = None  #: the fastest first answer of a transfer so far
        self.closed: str | None = None  #: why the transport ended (a TCP peer closed)
        self._last_heartbeat: float | None = None
        self._lost = False
        self.heartbeat_type = heartbeat_type
        self.on_message = on_message
        self.decode = decode
        self.source = (source_system, source_component)
        self.key = key
        self.timeouts = timeouts or Timeouts()
        self.vehicle: VehicleInfo | None = None
        self._conn: Any = None
        self._queue: asyncio.Queue[Message | None] = asyncio.Queue(QUEUE_MAX)
        self._beat = asyncio.Event()
        self._heard = asyncio.Event()
        self._lock = asyncio.Lock()
        self._tasks: list[asyncio.Task[None]] = []
        self.status_texts: collections.deque[str] = collections.deque(maxlen=200)
        self.params: dict[str, float] = {}
        self._param_heard = asyncio.Event()
        self._acks: dict[int, asyncio.Future[int]] = {}  #: COMMAND_LONG id → its MAV_RESULT
        #: write transfers (upload, partial write, clear) running, and the event loop time the
        #: last one ended (``None``: none yet): the daemon holds its checks off its own writes
        self.writing = 0
        self.wrote_at: float | None = None
        #: the vehicle's last heartbeat said it is armed (None: no heartbeat yet)
        self.armed: bool | None = None
        self._awaited: dict[str, asyncio.Future[Any]] = {}  #: message type → its next one

    async def __aenter__(self) -> MavlinkLink:
        try:  # pymavlink prints its retries ("... sleeping"): never on our stdout
            with contextlib.redirect_stdout(sys.stderr):
                self._conn = mavutil.mavlink_connection(
                    self.url, source_system=self.source[0], source_component=self.source[1],
                    autoreconnect=False)
        except Exception as e:  # pymavlink raises bare OSErrors, serial errors, ValueErrors
            raise LinkError(f"cannot open {self.url}: {e}") from e
        if self.key is not None:
            setup_signing(self._conn, self.key)
        if self.decode is not None:
            codec.decode_only(self._conn.mav, self.decode | codec.LINK_MESSAGES)
        if getattr(self._conn, "fd", None) is None:
            self._conn.close()
            raise InputError(f"connection {self.url!r} has no pollable file descriptor",
                             source="argument", field="--connect")
        self._reader = Reader(self._conn, self._dispatch, self._on_closed)
        self._reader.start()
        self._tasks.append(asyncio.create_task(self._heartbeats()))
        return self

    async def __aexit__(self, *exc: object) -> None:
        try:
            await cancel_and_wait(self._tasks)
        finally:
            self._reader.stop()
            self._conn.close()

    # --- receiving -----------------------------------------------------------------------------
    def _on_closed(self, reason: str) -> None:
        self.closed = reason
        self._wake()

    def _wake(self) -> None:
        """Make a waiting transfer look at the link's state (a full queue wakes it anyway)."""
        with contextlib.suppress(asyncio.QueueFull):
            self._queue.put_nowait(None)

    def _wanted(self, src: tuple[int, int]) -> bool:
        ts, tc = self.target
        return (ts is None or src[0] == ts) and (tc is None or src[1] == tc)

    def _dispatch(self, m: Any) -> None:
        t = m.get_type()
        src = (m.get_srcSystem(), m.get_srcComponent())
        if t == "HEARTBEAT" and m.type not in NOT_A_VEHICLE \
                and m.autopilot != MAV_AUTOPILOT_INVALID:
            if src not in self.heard:
                self.heard[src] = VehicleInfo(src[0], src[1], m.autopilot, m.type)
            if self.vehicle is None and self._wanted(src):
                self.vehicle = self.heard[src]
                self._heard.set()
        v = self.vehicle
        if v is None or src != (v.system, v.component):
            return
        if t == "HEARTBEAT":
            self._last_heartbeat = asyncio.get_running_loop().time()
            self._lost = False
            self.armed = bool(m.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
            self._beat.set()
        if self.on_message is not None:
            self.on_message(m)
        awaited = self._awaited.get(t)
        if awaited is not None and not awaited.done():
            awaited.set_result(m)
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
            try:
                self._queue.put_nowait(msg)
            except asyncio.QueueFull:
                self.dropped += 1

    async def _heartbeats(self) -> None:
        while True:
            with contextlib.suppress(OSError):
                self._conn.mav.heartbeat_send(self.heartbeat_type, MAV_AUTOPILOT_INVALID, 0, 0, 0)
            await asyncio.sleep(1.0)

    async def wait_vehicle(self, timeout_s: float = 10.0, settle_s: float = 0.0) -> VehicleInfo:
        """Wait for the first heartbeat of the autopilot asked for (or of any); its sender is
        the vehicle we talk to. Without a ``target_system``, listen ``settle_s`` longer
        (heartbeats come at 1 Hz): a second system heard is an error listing them, never a
        guess."""
        try:
            await asyncio.wait_for(self._heard.wait(), timeout_s)
        except asyncio.TimeoutError:
            hint = ("; udpin: waits for the vehicle to send to us: a vehicle that listens "
                    "itself (companion sim, SITL) needs udpout:HOST:PORT"
                    if self.url.startswith("udpin:") else "")
            others = (f"; heard only {self.heard_list()} (choose with --target-system/"
                      f"--target-component)" if self.heard else "")
            raise LinkError(f"no vehicle heartbeat on {self.url} within {timeout_s:g} s"
                            f"{others}{hint}") from None
        assert self.vehicle is not None
        if self.target[0] is None and settle_s > 0:
            await asyncio.sleep(settle_s)
            systems = {s for s, _ in self.heard}
            if len(systems) > 1:
                raise InputError(f"several autopilots on {self.url}: {self.heard_list()}; "
                                 "choose one with --target-system (and --target-component)",
                                 source="argument", field="--target-system")
        return self.vehicle

    def heard_list(self) -> str:
        """The autopilots heard, for messages: ``system 1 component 1 (MAV_TYPE 1), …``."""
        return ", ".join(f"system {s} component {c} (MAV_TYPE {v.vehicle_type})"
                         for (s, c), v in sorted(self.heard.items()))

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

    # --- telemetry -----------------------------------------------------------------------------
    async def next_message(self, name: str, timeout_s: float) -> Any | None:
        """The vehicle's next ``name`` message (a pymavlink message type such as
        ``"GLOBAL_POSITION_INT"``), asked for once with MAV_CMD_REQUEST_MESSAGE (its
        COMMAND_ACK is not waited for: a streamed one counts as well); None when none comes
        within ``timeout_s``. A link that decodes only some types decodes this one meanwhile."""
        if self.vehicle is None:
            raise LinkError("no vehicle yet: call wait_vehicle() first")
        if name in self._awaited:
            raise RuntimeError(f"{name} is awaited already")
        loop = asyncio.get_running_loop()
        self._awaited[name] = future = loop.create_future()
        self._decode_awaited()
        try:
            with contextlib.suppress(OSError):
                self._conn.mav.command_long_send(
                    self.vehicle.system, self.vehicle.component, MAV_CMD_REQUEST_MESSAGE, 0,
                    getattr(codec.mavlink, f"MAVLINK_MSG_ID_{name}"), 0, 0, 0, 0, 0, 0)
            try:
                return await asyncio.wait_for(future, timeout_s)
            except asyncio.TimeoutError:
                return None
        finally:
            del self._awaited[name]
            self._decode_awaited()

    def _decode_awaited(self) -> None:
        """Decode the link's messages and those awaited (:meth:`next_message`)."""
        if self.decode is not None:
            codec.decode_only(self._conn.mav,
                              self.decode | codec.LINK_MESSAGES | frozenset(self._awaited))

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
        """Run one transfer to its end (success or a typed failure in the outcome). Cancelled
        (a signal), it tells the vehicle the transfer is over before the cancellation goes on."""
        writes = isinstance(work, (Upload, PartialWrite, Clear))
        self.writing += writes
        try:
            return await self._run(work, timeouts, on_progress)
        finally:
            if writes:
                self.writing -= 1
                self.wrote_at = asyncio.get_running_loop().time()

    async def _run(self, work: Work, timeouts: Timeouts | None,
                   on_progress: Callable[[Progress], None] | None) -> Outcome:
        loop = asyncio.get_running_loop()
        async with self._lock:
            while not self._queue.empty():  # answers to earlier transfers are stale now
                self._queue.get_nowait()
            lost = await self._link_down()
            if lost is not None:
                return Outcome(work, Result.LINK_LOST, lost)
            t = Transfer(work, timeouts or self.timeouts, rtt_s=self.rtt_s or 0.0)
            try:
                try:
                    self._apply(t.start(loop.time()), on_progress)
                    while t.outcome is None:
                        lost = self._down_now()
                        if lost is not None:
                            break
                        deadline = t.next_deadline()
                        assert deadline is not None and self._last_heartbeat is not None
                        wake = min(deadline, self._last_heartbeat + self.heartbeat_loss_s)
                        try:
                            msg = await asyncio.wait_for(self._queue.get(),
                                                         max(0.0, wake - loop.time()))
                        except asyncio.TimeoutError:
                            self._apply(t.handle_timeout(loop.time()), on_progress)
                            continue
                        if msg is not None:
                            self._apply(t.receive(msg, loop.time()), on_progress)
                except LinkError as e:  # a send the transport refused: the peer closed
                    lost = str(e)
                if t.outcome is None:
                    with contextlib.suppress(LinkError):  # the cancel may not get through
                        self._apply(t.fail(Result.LINK_LOST, lost), on_progress)
            except asyncio.CancelledError:
                with contextlib.suppress(LinkError):
                    self._apply(t.fail(Result.CANCELLED, "interrupted"), None)
                raise
            assert t.outcome is not None
            if t.outcome.answer_s is not None:
                self.rtt_s = min(self.rtt_s or t.outcome.answer_s, t.outcome.answer_s)
            return t.outcome

    def _down_now(self) -> str | None:
        """Why the link is down at this moment (None: it is up)."""
        if self.closed is not None:
            return f"{self.closed} ({self.url})"
        if self.vehicle is None:
            raise LinkError("no vehicle yet: call wait_vehicle() first")
        now = asyncio.get_running_loop().time()
        if self._last_heartbeat is None or now - self._last_heartbeat > self.heartbeat_loss_s:
            quiet = "never heard" if self._last_heartbeat is None else \
                f"silent for {now - self._last_heartbeat:.0f} s"
            return (f"the heartbeat of system {self.vehicle.system} is {quiet} (limit "
                    f"{self.heartbeat_loss_s:g} s)")
        return None

    async def _link_down(self) -> str | None:
        """Before a transfer: why the link is down, after waiting up to ``heartbeat_loss_s``
        for a heartbeat (once: after a loss, later transfers fail at once)."""
        lost = self._down_now()
        if lost is None or self.closed is not None or self._lost:
            return lost
        self._beat.clear()
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(self._beat.wait(), self.heartbeat_loss_s)
        lost = self._down_now()
        self._lost = lost is not None
        return lost

    def _apply(self, events: list[Event], on_progress: Callable[[Progress], None] | None) -> None:
        for ev in events:
            if isinstance(ev, Send):
                self.send(ev.message)
            elif isinstance(ev, Progress) and on_progress is not None:
                on_progress(ev)
