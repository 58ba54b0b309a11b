"""The VEHICLE side of the mission protocol, behaving as ArduPlane does (docs/autopilots.md),
sans-IO: fed messages, senders and the time; answers with messages addressed to a sender.
Independent of any transport and of the flight model, so a simulator, a test or a benchmark can
put it behind anything.

What it reproduces (seen on ArduPlane SITL V4.7.0-dev, GCS_MAVLink/MissionItemProtocol.cpp):
- capacity (655 mission items by default): ``MISSION_COUNT`` above it gets ``NO_SPACE`` at once
  plus ``STATUSTEXT "Only 655 items are supported"`` and the stored list is untouched; for
  ``boot_busy_s`` after (re)boot every upload gets ``NO_SPACE`` ("Only 0 items…");
- non-atomic writes: ``MISSION_COUNT`` truncates the stored list to the new count and items are
  stored as they arrive; no item for ``stall_timeout_s`` (8 s) ends the upload with
  ``OPERATION_CANCELLED``, leaving part new, part old;
- it requests with ``MISSION_REQUEST`` (not ``_INT``), accepts ``MISSION_ITEM_INT``, re-requests
  after ``request_resend_s`` (≈1 s); an unexpected seq gets a non-final ``INVALID_SEQUENCE``;
- every item is stored through :mod:`companion.autopilot.storage` (ArduPlane's rules, tested
  against the real autopilot's data): an item Plane refuses ends the upload with the same final
  ``MISSION_ACK`` (``UNSUPPORTED``, ``INVALID_PARAMn``, ``UNSUPPORTED_FRAME``; ``ERROR`` for a
  ``DO_JUMP`` outside the mission), the items before it stay stored; a fence is stored only
  when its last item has arrived and it is whole (else ``ERROR``, the previous fence kept);
- another system starting or feeding an upload, or asking for a download or clear meanwhile,
  gets ``DENIED``;
- item 0 of the mission is home: what is uploaded there is ignored, downloads return the real
  home (frame 0, AMSL); ``MISSION_CURRENT.total`` is count − 1;
- ``MISSION_WRITE_PARTIAL_LIST(start, end)`` rewrites in place (end = count appends one item,
  end < start is ``ERROR``), ``MISSION_SET_CURRENT`` answers with ``MISSION_CURRENT`` only,
  and :meth:`reboot` drops any transfer in progress;
- an item when no upload of its type is in progress (after a reboot, a cancelled upload, or a
  resent last item) gets ``ERROR`` (``GCS_MAVLINK::handle_mission_item``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from companion.autopilot.storage import Refusal, ardupilot_stored_form, fence_refusal, stored_z
from companion.mission.messages import (
    Ack,
    ClearAll,
    Count,
    Current,
    Item,
    ItemRequest,
    Message,
    MissionResult,
    RequestList,
    SetCurrent,
    StatusText,
    WritePartialList,
)
from companion.mission.model import Cmd, Frame, Mission, MissionItem, MissionType

Address = tuple[int, int]

@dataclass(frozen=True, slots=True)
class Outgoing:
    """A message for ``to`` (the sender's system and component ids)."""

    message: Message
    to: Address


@dataclass(frozen=True, slots=True)
class ArduPilotMissionConfig:
    # SITL's 16 KiB storage (StorageManager's 15-area layout): 9842 mission bytes / 15 per
    # item, 672 fence bytes / 8 per point, 750 rally bytes / 15 per point
    mission_capacity: int = 655
    fence_capacity: int = 84
    rally_capacity: int = 50
    boot_busy_s: float = 2.0
    request_resend_s: float = 1.0
    stall_timeout_s: float = 8.0

    def capacity(self, mission_type: MissionType) -> int:
        return (self.mission_capacity, self.fence_capacity, self.rally_capacity)[mission_type]


@dataclass
class _Upload:
    sender: Address
    mission_type: MissionType
    start: int
    end: int            # inclusive
    expected: int
    last_item_s: float
    last_request_s: float
    whole: bool  #: a whole new list (MISSION_COUNT), not a partial rewrite
    fence: list[MissionItem] = field(default_factory=list)  #: the new fence, until complete


@dataclass
class ArduPilotMissionVehicle:
    """Stored lists, home, the current item, and at most one upload in progress."""

    home: MissionItem
    config: ArduPilotMissionConfig = field(default_factory=ArduPilotMissionConfig)
    booted_at_s: float = 0.0
    current_seq: int = 0
    lists: dict[MissionType, list[MissionItem]] = field(default_factory=dict)
    upload: _Upload | None = None
    #: simulated seconds per second of the ground station's clock (a server's speedup): the
    #: re-request and stall timers are ArduPilot's on the GCS's clock, so a GCS is re-asked at
    #: the pace a real vehicle keeps (1 s), never before it can answer, at any speedup
    link_time_scale: float = 1.0

    def __post_init__(self) -> None:
        self.home = replace(self.home, seq=0, frame=Frame.GLOBAL, current=0,
                            z=stored_z(self.home.z), mission_type=MissionType.MISSION)
        for t in MissionType:
            self.lists.setdefault(t, [])
        if not self.lists[MissionType.MISSION]:
            self.lists[MissionType.MISSION].append(self.home)

    @classmethod
    def at(cls, lat_e7: int, lon_e7: int, alt_amsl_m: float,
           **kw: object) -> ArduPilotMissionVehicle:
        return cls(MissionItem(0, Frame.GLOBAL, Cmd.NAV_WAYPOINT, x=lat_e7, y=lon_e7,
                               z=alt_amsl_m), **kw)

    # --- what is stored ------------------------------------------------------------------------
    def stored(self, mission_type: MissionType = MissionType.MISSION) -> Mission:
        """The list as a download would return it (home as item 0 of the mission)."""
        items = list(self.lists[mission_type])
        if mission_type == MissionType.MISSION and items:
            items[0] = self.home
        return Mission(tuple(items), mission_type)

    def set_home(self, lat_e7: int, lon_e7: int, alt_amsl_m: float) -> None:
        self.home = replace(self.home, x=lat_e7, y=lon_e7, z=stored_z(alt_amsl_m))

    def reboot(self, now: float) -> None:
        """Power cycle: the upload in progress is lost, storage is busy for a while."""
        self.upload = None
        self.booted_at_s = now
        self.current_seq = 0

    def current_message(self) -> Current:
        """The ``MISSION_CURRENT`` the vehicle streams at about 1 Hz."""
        return Current(self.current_seq, max(0, len(self.lists[MissionType.MISSION]) - 1))

    # --- time ----------------------------------------------------------------------------------
    def next_deadline(self) -> float | None:
        u = self.upload
        if u is None:
            return None
        return min(u.last_item_s + self._stall_s, u.last_request_s + self._resend_s)

    @property
    def _stall_s(self) -> float:
        return self.config.stall_timeout_s * self.link_time_scale

    @property
    def _resend_s(self) -> float:
        return self.config.request_resend_s * self.link_time_scale

    def handle_timeout(self, now: float) -> list[Outgoing]:
        u = self.upload
        if u is None:
            return []
        if now >= u.last_item_s + self._stall_s:
            self.upload = None
            return [Outgoing(Ack(MissionResult.OPERATION_CANCELLED, u.mission_type), u.sender)]
        if now >= u.last_request_s + self._resend_s:
            u.last_request_s = now
            return [self._request(u)]
        return []

    # --- messages ------------------------------------------------------------------------------
    def receive(self, msg: Message, sender: Address, now: float) -> list[Outgoing]:
        """Handle one message from ``sender``; return what to send back."""
        if isinstance(msg, SetCurrent):
            return self._set_current(msg.seq, sender)
        if isinstance(msg, (Count, WritePartialList)):
            return self._begin_upload(msg, sender, now)
        if isinstance(msg, Item):
            return self._item(msg.item, sender, now)
        if isinstance(msg, Ack):
            u = self.upload
            if u is not None and u.sender == sender and \
                    msg.result == MissionResult.OPERATION_CANCELLED:
                self.upload = None
            return []
        if isinstance(msg, (RequestList, ItemRequest, ClearAll)):
            if self.upload is not None:
                return [self._ack(MissionResult.DENIED, msg.mission_type, sender)]
            if isinstance(msg, RequestList):
                return [Outgoing(Count(len(self.lists[msg.mission_type]), msg.mission_type),
                                 sender)]
            if isinstance(msg, ItemRequest):
                return self._serve(msg, sender)
            return self._clear(msg.mission_type, sender)
        return []

    def _ack(self, result: MissionResult, mission_type: MissionType,
             to: Address) -> Outgoing:
        return Outgoing(Ack(result, mission_type), to)

    def _serve(self, req: ItemRequest, sender: Address) -> list[Outgoing]:
        stored = self.stored(req.mission_type)
        if not 0 <= req.seq < len(stored):
            return [self._ack(MissionResult.INVALID_SEQUENCE, req.mission_type, sender)]
        return [Outgoing(Item(stored[req.seq], int_form=req.int_form), sender)]

    def _clear(self, mission_type: MissionType, sender: Address) -> list[Outgoing]:
        self.lists[mission_type] = [self.home] if mission_type == MissionType.MISSION else []
        if mission_type == MissionType.MISSION:
            self.current_seq = 0
        return [self._ack(MissionResult.ACCEPTED, mission_type, sender)]

    def _set_current(self, seq: int, sender: Address) -> list[Outgoing]:
        if not 0 <= seq < len(self.lists[MissionType.MISSION]):
            return []
        self.current_seq = seq
        return [Outgoing(self.current_message(), sender),
                Outgoing(StatusText(f"Mission: {seq} WP"), sender)]

    def _begin_upload(self, msg: Count | WritePartialList, sender: Address,
                      now: float) -> list[Outgoing]:
        mt = MissionType(msg.mission_type)
        if self.upload is not None and self.upload.sender != sender:
            return [self._ack(MissionResult.DENIED, mt, sender)]
        stored = self.lists[mt]
        if isinstance(msg, WritePartialList):
            if msg.end < msg.start or msg.end > len(stored):
                return [self._ack(MissionResult.ERROR, mt, sender),
                        Outgoing(StatusText("Flight plan update rejected", 4), sender)]
            start, end = msg.start, msg.end
        else:
            capacity = 0 if now < self.booted_at_s + self.config.boot_busy_s else \
                self.config.capacity(mt)
            if msg.count > capacity:
                return [self._ack(MissionResult.NO_SPACE, mt, sender),
                        Outgoing(StatusText(f"Only {capacity} items are supported", 4), sender)]
            if msg.count == 0:
                self.upload = None
                return self._clear(mt, sender)
            if mt != MissionType.FENCE:
                del stored[msg.count:]  # not atomic: the old tail is gone now
            start, end = 0, msg.count - 1
        self.upload = _Upload(sender, mt, start, end, start, now, now,
                              whole=isinstance(msg, Count))
        return [self._request(self.upload)]

    def _request(self, u: _Upload) -> Outgoing:
        return Outgoing(ItemRequest(u.expected, u.mission_type, int_form=False), u.sender)

    def _item(self, item: MissionItem, sender: Address, now: float) -> list[Outgoing]:
        u = self.upload
        mt = MissionType(item.mission_type)
        if u is None or u.mission_type != mt:  # e.g. the rest of an upload cut by a reboot
            return [self._ack(MissionResult.ERROR, mt, sender)]
        if u.sender != sender:
            return [self._ack(MissionResult.DENIED, mt, sender)]
        if item.seq != u.expected:
            return [self._ack(MissionResult.INVALID_SEQUENCE, mt, sender)]
        stored = self.lists[mt]
        kept = ardupilot_stored_form(item)
        if isinstance(kept, MissionItem) and kept.command == Cmd.DO_JUMP and \
                mt == MissionType.MISSION and (kept.param1 == 0 or (
                    kept.param1 >= len(stored) and kept.param1 > u.end)):
            kept = Refusal(item.seq, item.command, mt, MissionResult.ERROR, "jump target")
        if isinstance(kept, Refusal):
            self.upload = None
            return [self._ack(kept.result, mt, sender)]
        if mt == MissionType.FENCE:
            u.fence.append(kept)
        elif not (mt == MissionType.MISSION and item.seq == 0):  # item 0 is home: ignored
            if item.seq < len(stored):
                stored[item.seq] = kept
            else:
                stored.append(kept)
        u.expected += 1
        u.last_item_s = u.last_request_s = now
        if u.expected <= u.end:
            return [self._request(u)]
        self.upload = None
        if mt == MissionType.FENCE:
            fence = u.fence if u.whole else stored[:u.start] + u.fence + stored[u.end + 1:]
            if fence_refusal(fence) is not None:
                return [self._ack(MissionResult.ERROR, mt, sender),
                        Outgoing(StatusText("Fence validation failed", 4), sender)]
            self.lists[mt] = fence
        return [self._ack(MissionResult.ACCEPTED, mt, sender),
                Outgoing(StatusText("Flight plan received"), sender)]
