"""A simulated radio link in simulated time, joining a GCS-side :class:`~companion.mission.
protocol.Transfer` to a vehicle-side machine (such as :class:`~companion.sim.ardupilot_mission.
ArduPilotMissionVehicle`). Deterministic for a given seed.

Each direction is a serial line: a message occupies it for ``wire_bytes × 10 / baud`` seconds
(8N1), then arrives ``latency_s`` later; it may be dropped, duplicated, or delayed by up to
``reorder_s`` extra so that later ones overtake it.
"""

from __future__ import annotations

import heapq
import random
from dataclasses import dataclass, field

from companion.mission.messages import (
    Ack,
    ClearAll,
    Count,
    Current,
    Item,
    ItemRequest,
    Message,
    RequestList,
    SetCurrent,
    StatusText,
    WritePartialList,
)
from companion.mission.protocol import Event, Outcome, Send, Transfer
from companion.sim.ardupilot_mission import Address, ArduPilotMissionVehicle

#: MAVLink 2 payload lengths (common.xml, trailing zeros not truncated); frame adds 12 bytes.
PAYLOAD_BYTES = {RequestList: 3, Count: 5, WritePartialList: 7, ItemRequest: 5, Item: 38,
                 Ack: 4, ClearAll: 3, SetCurrent: 4, Current: 6, StatusText: 54}
FRAME_BYTES = 12


def wire_bytes(msg: Message) -> int:
    """Bytes ``msg`` takes on a MAVLink 2 link (float ``MISSION_ITEM`` is 37, ``_INT`` 38)."""
    payload = PAYLOAD_BYTES[type(msg)]
    if isinstance(msg, Item) and not msg.int_form:
        payload = 37
    return payload + FRAME_BYTES


@dataclass(frozen=True, slots=True)
class LinkModel:
    latency_s: float = 0.0
    baud: float | None = None      #: None: infinitely fast
    drop: float = 0.0
    duplicate: float = 0.0
    reorder_s: float = 0.0         #: extra random delay in [0, reorder_s) for some messages
    reorder_fraction: float = 0.0


@dataclass
class _Direction:
    model: LinkModel
    rng: random.Random
    free_at: float = 0.0
    sent: int = 0

    def schedule(self) -> list[float]:
        """Arrival times of the message that leaves the line at ``free_at`` (empty if lost,
        two if duplicated)."""
        self.sent += 1
        m = self.model
        if self.rng.random() < m.drop:
            return []
        copies = 2 if self.rng.random() < m.duplicate else 1
        out = []
        for _ in range(copies):
            extra = self.rng.random() * m.reorder_s if self.rng.random() < m.reorder_fraction \
                else 0.0
            out.append(self.free_at + m.latency_s + extra)
        return out


@dataclass
class SimulatedChannel:
    """Run transfers against a vehicle over a :class:`LinkModel`, in simulated time."""

    vehicle: ArduPilotMissionVehicle
    uplink: LinkModel = field(default_factory=LinkModel)
    downlink: LinkModel | None = None
    seed: int = 0
    gcs: Address = (255, 190)
    now: float = 0.0

    def __post_init__(self) -> None:
        rng = random.Random(self.seed)
        self._up = _Direction(self.uplink, random.Random(rng.random()))
        self._down = _Direction(self.downlink or self.uplink, random.Random(rng.random()))
        self._queue: list[tuple[float, int, bool, Message]] = []
        self._n = 0

    @property
    def messages_sent(self) -> int:
        return self._up.sent + self._down.sent

    def _push(self, direction: _Direction, to_vehicle: bool, msg: Message) -> None:
        tx_s = 0.0 if direction.model.baud is None else wire_bytes(msg) * 10.0 / \
            direction.model.baud
        direction.free_at = max(self.now, direction.free_at) + tx_s
        for t in direction.schedule():
            self._n += 1
            heapq.heappush(self._queue, (t, self._n, to_vehicle, msg))

    def run(self, transfer: Transfer, *, limit_s: float = 3600.0) -> Outcome:
        """Drive ``transfer`` to its end; the vehicle keeps running its own timers."""
        stop = self.now + limit_s
        self._emit(transfer.start(self.now))
        while transfer.outcome is None:
            if not self._step(transfer, stop):
                raise RuntimeError("simulated transfer did not end")
        return transfer.outcome

    def settle(self, seconds: float) -> None:
        """Let ``seconds`` pass: deliver what is in flight, run the vehicle's timers."""
        stop = self.now + seconds
        while self._step(None, stop):
            pass
        self.now = stop

    def _step(self, transfer: Transfer | None, stop: float) -> bool:
        """Advance to the next arrival or deadline (not past ``stop``) and handle it."""
        times = [t for t in (None if transfer is None else transfer.next_deadline(),
                             self.vehicle.next_deadline(),
                             self._queue[0][0] if self._queue else None) if t is not None]
        if not times or min(times) > stop:
            return False
        self.now = max(self.now, min(times))
        while self._queue and self._queue[0][0] <= self.now:
            _, _, to_vehicle, msg = heapq.heappop(self._queue)
            if to_vehicle:
                for out in self.vehicle.receive(msg, self.gcs, self.now):
                    self._push(self._down, False, out.message)
            elif transfer is not None:
                self._emit(transfer.receive(msg, self.now))
        for out in self.vehicle.handle_timeout(self.now):
            self._push(self._down, False, out.message)
        if transfer is not None:
            self._emit(transfer.handle_timeout(self.now))
        return True

    def _emit(self, events: list[Event]) -> None:
        for ev in events:
            if isinstance(ev, Send):
                self._push(self._up, True, ev.message)
