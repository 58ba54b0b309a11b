"""The GCS side of the MAVLink mission protocol, sans-IO (in the manner of h11 and MAVSDK's
``MissionTransfer``): one :class:`Transfer` per work item, fed received messages and the time,
answering with messages to send. No sockets, no clock, no threads.

Spec: mavlink.io/en/services/mission.html. Upload: ``MISSION_COUNT`` → the vehicle requests each
seq → ``MISSION_ITEM_INT`` → … → ``MISSION_ACK``. Download: ``MISSION_REQUEST_LIST`` →
``MISSION_COUNT`` → ``MISSION_REQUEST_INT`` per seq → item → ``MISSION_ACK`` from us (a ranged
read, the read-back of a partial write, requests only the seqs from its first on: ArduPilot
answers a request for any seq). Timeouts 1500 ms (250 ms while an item request is in flight),
at most 5 retries, then cancel.

Robustness (docs/autopilots.md): lost packets are re-sent on timeout; duplicated or stale
requests are answered again (harmless), duplicated or stale items and counts are ignored;
``MISSION_REQUEST`` and ``MISSION_REQUEST_INT`` are both answered with ``MISSION_ITEM_INT``
(ArduPilot requests with the float form but accepts the int one); ``INVALID_SEQUENCE`` acks are
not final; any other non-accepting ack ends the transfer with a :class:`Result` that says whose
fault it is (:class:`Fault`).

Hostile peers (docs/autopilots.md, "A vehicle that misbehaves"): every transfer has a deadline
fixed when its size is known (:meth:`Timeouts.budget`: a base plus a time per item, scaled up
only by the link's round trip measured *before* the transfer), which nothing the vehicle sends
extends; only a request for a *new* item resets the retry count, and a vehicle that asks again
and again for items it already has (``Timeouts.repeats`` times) has broken the protocol; a
download whose count exceeds the list's capacity, an item with impossible values
(:class:`~companion.mission.messages.Garbled`, an infinite parameter, a NAV item without a
finite altitude), and answers for the wrong item or the wrong list end the transfer as the
vehicle's fault, naming what it sent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import Enum, auto

from companion.mission.messages import (
    Ack,
    ClearAll,
    Count,
    Current,
    Garbled,
    Item,
    ItemRequest,
    Message,
    MissionResult,
    RequestList,
    SetCurrent,
    WritePartialList,
)
from companion.mission.model import (
    GLOBAL_FRAMES,
    LOCAL_FRAMES,
    Mission,
    MissionItem,
    MissionType,
    is_nav_command,
)

__all__ = ["Download", "Upload", "PartialWrite", "Clear", "SetCurrentItem", "Work", "Timeouts",
           "Fault", "Result", "Outcome", "Send", "Progress", "Finished", "Event", "State",
           "Transfer"]


# --- work items --------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Download:
    """Read one list from the vehicle; a vehicle that claims more than ``max_items`` items
    (its capacity, when known) breaks the protocol.

    A *ranged* read (``known`` given: the items 0..k-1 the caller already has, e.g. those a
    partial write left as they were): the count is asked as always, then only the items from
    ``k`` on are requested; the outcome's mission is ``known`` followed by what was read (cut
    to the count if the vehicle now has k items or fewer)."""

    mission_type: MissionType = MissionType.MISSION
    max_items: int = 65535
    known: tuple[MissionItem, ...] = ()

    def __post_init__(self) -> None:
        for i, it in enumerate(self.known):
            if it.seq != i or it.mission_type != self.mission_type:
                raise ValueError(f"known item {i} must have seq {i} and mission_type "
                                 f"{int(self.mission_type)}")


@dataclass(frozen=True, slots=True)
class Upload:
    """Replace one list on the vehicle (on ArduPilot *not* atomically)."""

    mission: Mission


@dataclass(frozen=True, slots=True)
class PartialWrite:
    """Replace items ``start .. start+len(items)-1`` in place (ArduPilot; PX4 refuses)."""

    start: int
    items: tuple[MissionItem, ...]
    mission_type: MissionType = MissionType.MISSION

    def __post_init__(self) -> None:
        if not self.items:
            raise ValueError("a partial write needs at least one item")
        for i, it in enumerate(self.items):
            if it.seq != self.start + i or it.mission_type != self.mission_type:
                raise ValueError(f"partial write item {i} must have seq {self.start + i} and "
                                 f"mission_type {int(self.mission_type)}")


@dataclass(frozen=True, slots=True)
class Clear:
    """``MISSION_CLEAR_ALL`` for one list."""

    mission_type: MissionType = MissionType.MISSION


@dataclass(frozen=True, slots=True)
class SetCurrentItem:
    """Make ``seq`` the current mission item (``MISSION_SET_CURRENT``, confirmed by
    ``MISSION_CURRENT``)."""

    seq: int


Work = Download | Upload | PartialWrite | Clear | SetCurrentItem


@dataclass(frozen=True, slots=True)
class Timeouts:
    """Spec defaults: 1500 ms, 250 ms while an item is in flight, 5 retries; and the limits a
    peer cannot move: at most ``repeats`` requests in a row for items already sent, and a
    deadline per transfer (:meth:`budget`)."""

    default_s: float = 1.5
    item_s: float = 0.25
    retries: int = 5
    repeats: int = 20
    base_s: float = 10.0  #: the deadline's fixed part
    #: the deadline's part per item: two seconds covers a re-request on a link losing 30 % of
    #: its messages each way (a failed exchange costs about one 1 s re-request; half fail)
    per_item_s: float = 2.0
    rtt_items: float = 4.0  #: round trips per item allowed on a link slower than that

    def resending_after(self, default_s: float) -> Timeouts:
        """These timeouts with ``default_s`` as the time to wait for an answer before sending
        again, and the item timeout in the same proportion (the spec's 1.5 s and 0.25 s; a
        shorter clock for a link known to answer at once, e.g. a simulator on 127.0.0.1).
        Retries, repeats and the deadline are unchanged."""
        return replace(self, default_s=default_s, item_s=self.item_s * default_s / self.default_s)

    def budget(self, items: int, rtt_s: float = 0.0) -> float:
        """The seconds a transfer of ``items`` items may take on a link whose round trip was
        measured as ``rtt_s``."""
        return self.base_s + items * max(self.per_item_s, self.rtt_items * rtt_s)


# --- results -----------------------------------------------------------------------------------
class Fault(Enum):
    """Whose fault a failure is."""

    NONE = "none"
    OURS = "ours"          #: we asked for something the vehicle cannot do (size, items)
    PEER = "vehicle"       #: the vehicle refused, cancelled or broke the protocol
    LINK = "link"          #: nothing (or not enough) came back in time


class Result(Enum):
    """How a transfer ended. Closed: every transfer ends in exactly one of these."""

    SUCCESS = ("success", Fault.NONE)
    TIMEOUT = ("no answer after all retries", Fault.LINK)
    NO_SPACE = ("the vehicle has no room for that many items (or is still booting)", Fault.OURS)
    REJECTED = ("the vehicle rejected an item", Fault.OURS)
    UNSUPPORTED = ("the vehicle does not support this", Fault.OURS)
    DENIED = ("the vehicle denied it (busy with another transfer)", Fault.PEER)
    CANCELLED = ("the vehicle cancelled the transfer", Fault.PEER)
    VEHICLE_ERROR = ("the vehicle reported an error", Fault.PEER)
    PROTOCOL_ERROR = ("the vehicle broke the mission protocol", Fault.PEER)
    DEADLINE = ("the transfer ran past its deadline", Fault.PEER)
    LINK_LOST = ("the vehicle's heartbeat stopped", Fault.LINK)

    @property
    def fault(self) -> Fault:
        return self.value[1]

    @property
    def description(self) -> str:
        return self.value[0]


#: Whose fault, as a phrase for messages.
_FAULT_PHRASE = {Fault.NONE: "no fault", Fault.OURS: "the mission's fault: fix it and retry",
                 Fault.PEER: "the vehicle's fault", Fault.LINK: "the link's fault"}


_ACK_RESULT = {
    MissionResult.ERROR: Result.VEHICLE_ERROR,
    MissionResult.UNSUPPORTED_FRAME: Result.REJECTED,
    MissionResult.UNSUPPORTED: Result.UNSUPPORTED,
    MissionResult.NO_SPACE: Result.NO_SPACE,
    MissionResult.DENIED: Result.DENIED,
    MissionResult.OPERATION_CANCELLED: Result.CANCELLED,
}


def result_of_ack(code: int) -> Result:
    """The :class:`Result` a final non-accepting ``MISSION_ACK`` code means."""
    known = _ack_code(code)
    return Result.VEHICLE_ERROR if known is None else _ACK_RESULT.get(known, Result.REJECTED)


@dataclass(frozen=True, slots=True)
class Outcome:
    """The end of a transfer. ``mission`` is set on a successful download. ``requested`` is how
    many items the vehicle asked for in an upload: on ArduPilot at most that many new items
    may already be stored, the rest of the list is what was there (or truncated)."""

    work: Work
    result: Result
    detail: str = ""
    mission: Mission | None = None
    ack: MissionResult | None = None
    requested: int = 0
    resends: int = 0
    answer_s: float | None = None  #: how long the vehicle took to answer our first message
    #: the items 0..k-1 a download that did not end read (its ``known`` included): a retry may
    #: ask for the rest only (``Download(known=read)``) instead of reading them all again
    read: tuple[MissionItem, ...] = ()

    @property
    def ok(self) -> bool:
        return self.result is Result.SUCCESS

    @property
    def fault(self) -> Fault:
        return self.result.fault

    def __str__(self) -> str:
        what = type(self.work).__name__.lower()
        if self.ok:
            return f"{what}: success"
        text = f"{what} failed: {self.result.description} ({_FAULT_PHRASE[self.fault]})"
        return f"{text}: {self.detail}" if self.detail else text


# --- events ------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Send:
    """Send ``message`` to the vehicle now."""

    message: Message


@dataclass(frozen=True, slots=True)
class Progress:
    """``done`` of ``total`` items transferred."""

    done: int
    total: int


@dataclass(frozen=True, slots=True)
class Finished:
    outcome: Outcome


Event = Send | Progress | Finished


class State(Enum):
    START = auto()
    AWAIT_COUNT = auto()      #: download: REQUEST_LIST sent
    AWAIT_ITEM = auto()       #: download: an item requested
    SERVE_REQUESTS = auto()   #: upload / partial write: COUNT sent, answering requests
    AWAIT_ACK = auto()        #: clear: CLEAR_ALL sent
    AWAIT_CURRENT = auto()    #: set current: SET_CURRENT sent
    DONE = auto()


#: Every transition the machine may make; anything else is a bug and raises.
TRANSITIONS: dict[State, frozenset[State]] = {
    State.START: frozenset({State.AWAIT_COUNT, State.SERVE_REQUESTS, State.AWAIT_ACK,
                            State.AWAIT_CURRENT}),
    State.AWAIT_COUNT: frozenset({State.AWAIT_ITEM, State.DONE}),
    State.AWAIT_ITEM: frozenset({State.DONE}),
    State.SERVE_REQUESTS: frozenset({State.DONE}),
    State.AWAIT_ACK: frozenset({State.DONE}),
    State.AWAIT_CURRENT: frozenset({State.DONE}),
    State.DONE: frozenset(),
}


@dataclass
class Transfer:
    """One mission-protocol transfer from the GCS side.

    Call :meth:`start`, then :meth:`receive` for every mission message from the vehicle and
    :meth:`handle_timeout` whenever :meth:`next_deadline` passes; each returns the events to act
    on, in order. After a :class:`Finished` event, :attr:`outcome` holds the same outcome.
    """

    work: Work
    timeouts: Timeouts = field(default_factory=Timeouts)
    rtt_s: float = 0.0  #: the link's round trip measured before this transfer (scales its deadline)
    state: State = State.START
    outcome: Outcome | None = None
    _deadline: float | None = None
    _retries: int = 0
    _resends: int = 0
    _last_sent: Message | None = None
    _sent_at: float = 0.0
    _answer_s: float | None = None
    _started: float = 0.0
    _give_up_at: float = math.inf
    _repeats: int = 0
    _problem: str = ""  #: the last wrong answer, what a timeout is then blamed on
    # download
    _count: int | None = None
    _items: list[MissionItem] = field(default_factory=list)
    # upload
    _sent_top: int = -1

    # --- public --------------------------------------------------------------------------------
    @property
    def mission_type(self) -> MissionType:
        w = self.work
        if isinstance(w, Upload):
            return w.mission.mission_type
        if isinstance(w, SetCurrentItem):
            return MissionType.MISSION
        return MissionType(w.mission_type)

    def next_deadline(self) -> float | None:
        """When :meth:`handle_timeout` must next be called (``None`` once finished)."""
        if self.state is State.DONE or self._deadline is None:
            return None
        return min(self._deadline, self._give_up_at)

    def fail(self, result: Result, detail: str) -> list[Event]:
        """End the transfer from outside (the link saw the vehicle go away), cancelling the
        vehicle's side of it."""
        if self.state in (State.START, State.DONE):
            return []
        return self._cancel() + self._finish(result, detail)

    def start(self, now: float) -> list[Event]:
        if self.state is not State.START:
            raise RuntimeError("transfer already started")
        w, mt = self.work, self.mission_type
        self._started = now
        self._give_up_at = now + self.timeouts.budget(
            len(self._upload_items()[1]) if isinstance(w, (Upload, PartialWrite)) else 0,
            self.rtt_s)
        if isinstance(w, Download):
            self._goto(State.AWAIT_COUNT)
            return self._send(RequestList(mt), now, self.timeouts.default_s)
        if isinstance(w, Upload):
            self._goto(State.SERVE_REQUESTS)
            return self._send(Count(len(w.mission), mt), now, self.timeouts.default_s)
        if isinstance(w, PartialWrite):
            self._goto(State.SERVE_REQUESTS)
            end = w.start + len(w.items) - 1
            return self._send(WritePartialList(w.start, end, mt), now, self.timeouts.default_s)
        if isinstance(w, Clear):
            self._goto(State.AWAIT_ACK)
            return self._send(ClearAll(mt), now, self.timeouts.default_s)
        self._goto(State.AWAIT_CURRENT)
        return self._send(SetCurrent(w.seq), now, self.timeouts.default_s)

    def receive(self, msg: Message, now: float) -> list[Event]:
        """Feed one message from the vehicle. Messages for other lists are ignored."""
        if self.state in (State.START, State.DONE):
            return []
        if self.state is State.AWAIT_ITEM and isinstance(msg, (Item, Garbled)):
            return self._on_answer(msg, now)
        if isinstance(msg, Current):
            if self.state is State.AWAIT_CURRENT and msg.seq == self.work.seq:
                return self._finish(Result.SUCCESS)
            return []
        if getattr(msg, "mission_type", self.mission_type) != self.mission_type:
            return []
        if isinstance(msg, Ack):
            return self._on_ack(msg, now)
        if self.state is State.AWAIT_COUNT and isinstance(msg, Count):
            return self._on_count(msg, now)
        if self.state is State.AWAIT_ITEM and isinstance(msg, Count) and msg.count != self._count:
            return self._finish(Result.PROTOCOL_ERROR, f"the vehicle's count changed from "
                                f"{self._count} to {msg.count} during the download")
        if self.state is State.SERVE_REQUESTS and isinstance(msg, ItemRequest):
            return self._on_request(msg, now)
        return []

    def handle_timeout(self, now: float) -> list[Event]:
        """Re-send what is unanswered, or give up after ``timeouts.retries`` re-sends."""
        if self._deadline is None or self.state is State.DONE:
            return []
        if now >= self._give_up_at:
            took = self._give_up_at - self._started
            return self._cancel() + self._finish(
                Result.DEADLINE, f"not finished within its {took:.0f} s deadline"
                + self._progress_note(Result.DEADLINE) + self._blame())
        if now < self._deadline:
            return []
        self._retries += 1
        if self._retries > self.timeouts.retries:
            if self._problem:
                return self._cancel() + self._finish(Result.PROTOCOL_ERROR, self._problem)
            waited = "" if self._last_sent is None else f" to {type(self._last_sent).__name__}"
            return self._cancel() + self._finish(
                Result.TIMEOUT, f"no answer{waited} after {self.timeouts.retries} retries")
        self._resends += 1
        timeout = self.timeouts.item_s if self.state is State.AWAIT_ITEM else \
            self.timeouts.default_s
        assert self._last_sent is not None
        return self._send(self._last_sent, now, timeout)

    # --- handlers ------------------------------------------------------------------------------
    def _on_ack(self, ack: Ack, now: float) -> list[Event]:
        if ack.result == MissionResult.INVALID_SEQUENCE:
            return []  # not final (ArduPilot's answer to a duplicated item)
        if ack.result == MissionResult.ACCEPTED:
            if self.state is State.AWAIT_ACK:
                self._answered(now)
                return self._finish(Result.SUCCESS)
            if self.state is State.SERVE_REQUESTS and self._sent_top == self._upload_end():
                return self._finish(Result.SUCCESS)
            if self.state is State.SERVE_REQUESTS and self._sent_top >= 0:
                self._problem = (f"the vehicle accepted the upload after asking for only "
                                 f"{self._requested()} of {len(self._upload_items()[1])} items")
            return []  # else stale: an accept from an earlier transfer
        if self.state is State.AWAIT_CURRENT:
            return []
        result = result_of_ack(ack.result)
        return self._finish(result, f"MISSION_ACK {_ack_name(ack.result)}"
                            + self._progress_note(result), ack=_ack_code(ack.result))

    def _on_count(self, msg: Count, now: float) -> list[Event]:
        self._answered(now)
        limit = self.work.max_items if isinstance(self.work, Download) else 65535
        if msg.count > limit:
            return self._cancel() + self._finish(
                Result.PROTOCOL_ERROR, f"the vehicle says its {self.mission_type.name.lower()} "
                f"has {msg.count} items, more than its capacity of {limit}")
        self._count = msg.count
        self._retries = 0
        known = self.work.known if isinstance(self.work, Download) else ()
        self._items = list(known[:msg.count])  # a ranged read asks for the rest only
        self._give_up_at = self._started + self.timeouts.budget(msg.count - len(self._items),
                                                                self.rtt_s)
        if msg.count == len(self._items):
            return self._finish_download()
        self._goto(State.AWAIT_ITEM)
        return [Progress(len(self._items), msg.count), *self._request_next(now)]

    def _on_answer(self, msg: Item | Garbled, now: float) -> list[Event]:
        """An item while one is requested: the one asked for, a stale or duplicated one
        (ignored), or nonsense (remembered, or at once the vehicle's fault)."""
        want = len(self._items)
        mt = int(self.mission_type)
        if isinstance(msg, Garbled):
            if msg.mission_type != mt or msg.seq != want:
                return []
            return self._cancel() + self._finish(
                Result.PROTOCOL_ERROR, f"the vehicle sent an impossible item: {msg.what}")
        it = msg.item
        if it.mission_type != mt:
            self._problem = (f"the vehicle answered the request for {self.mission_type.name} "
                             f"item {want} with an item of mission_type {it.mission_type}")
            return []
        if it.seq != want:
            if it.seq > want:
                self._problem = (f"the vehicle answered the request for item {want} with "
                                 f"item {it.seq}")
            return []
        bad = impossible_value(it)
        if bad is not None:
            return self._cancel() + self._finish(
                Result.PROTOCOL_ERROR, f"the vehicle sent an impossible item {it.seq} "
                f"(command {it.command}): {bad}")
        return self._on_item(it, now)

    def _on_item(self, item: MissionItem, now: float) -> list[Event]:
        self._items.append(item)
        self._problem = ""
        self._retries = 0
        assert self._count is not None
        progress = Progress(len(self._items), self._count)
        if len(self._items) == self._count:
            return [progress, *self._finish_download()]
        return [progress, *self._request_next(now)]

    def _request_next(self, now: float) -> list[Event]:
        return self._send(ItemRequest(len(self._items), self.mission_type), now,
                          self.timeouts.item_s)

    def _finish_download(self) -> list[Event]:
        mission = Mission(tuple(self._items), self.mission_type)
        return [Send(Ack(MissionResult.ACCEPTED, self.mission_type)),
                *self._finish(Result.SUCCESS, mission=mission)]

    def _upload_items(self) -> tuple[int, tuple[MissionItem, ...]]:
        w = self.work
        if isinstance(w, Upload):
            return 0, w.mission.items
        assert isinstance(w, PartialWrite)
        return w.start, w.items

    def _upload_end(self) -> int:
        start, items = self._upload_items()
        return start + len(items) - 1

    def _on_request(self, req: ItemRequest, now: float) -> list[Event]:
        start, items = self._upload_items()
        if not start <= req.seq < start + len(items):
            self._problem = (f"the vehicle asked for item {req.seq} of an upload of items "
                             f"{start}..{start + len(items) - 1}")
            return []  # stale or foreign: blamed if the transfer then times out
        self._answered(now)
        first = self._sent_top < req.seq
        if first:  # progress: only a request for a new item resets the counts
            self._retries = self._repeats = 0
        else:
            self._repeats += 1
            if self._repeats > self.timeouts.repeats:
                return self._cancel() + self._finish(
                    Result.PROTOCOL_ERROR, f"the vehicle asked {self._repeats} times for items "
                    f"it already had (item {req.seq} last) without asking for a new one"
                    + self._progress_note(Result.PROTOCOL_ERROR))
        self._sent_top = max(self._sent_top, req.seq)
        events: list[Event] = [Progress(req.seq - start, len(items))] if first else []
        return events + self._send(Item(items[req.seq - start]), now, self.timeouts.default_s)

    def _progress_note(self, result: Result) -> str:
        if self.state is not State.SERVE_REQUESTS:
            return ""
        note = (f" after the vehicle had asked for {self._requested()} of "
                f"{len(self._upload_items()[1])} items")
        last = self._last_sent
        if result in (Result.REJECTED, Result.UNSUPPORTED) and isinstance(last, Item):
            it = last.item
            note += (f"; the last item sent, item {it.seq} (command {it.command}, frame "
                     f"{it.frame}), is the one it refused")
        return note

    def _requested(self) -> int:
        return max(0, self._sent_top - self._upload_items()[0] + 1)

    def _blame(self) -> str:
        return f"; {self._problem}" if self._problem else ""

    # --- plumbing ------------------------------------------------------------------------------
    def _answered(self, now: float) -> None:
        if self._answer_s is None:
            self._answer_s = now - self._sent_at

    def _cancel(self) -> list[Event]:
        """Tell the vehicle the transfer is over (not for a clear or set-current: nothing of
        the vehicle's waits)."""
        if self.state in (State.AWAIT_ACK, State.AWAIT_CURRENT):
            return []
        return [Send(Ack(MissionResult.OPERATION_CANCELLED, self.mission_type))]

    def _send(self, msg: Message, now: float, timeout_s: float) -> list[Event]:
        self._last_sent = msg
        self._sent_at = now
        self._deadline = now + timeout_s
        return [Send(msg)]

    def _goto(self, new: State) -> None:
        if new not in TRANSITIONS[self.state]:
            raise RuntimeError(f"illegal transition {self.state.name} -> {new.name}")
        self.state = new

    def _finish(self, result: Result, detail: str = "", *, mission: Mission | None = None,
                ack: MissionResult | None = None) -> list[Event]:
        requested = self._requested() if isinstance(self.work, (Upload, PartialWrite)) else 0
        self._goto(State.DONE)
        self._deadline = None
        read = tuple(self._items) if isinstance(self.work, Download) and mission is None else ()
        self.outcome = Outcome(self.work, result, detail, mission, ack, requested, self._resends,
                               self._answer_s, read)
        return [Finished(self.outcome)]


def impossible_value(item: MissionItem) -> str | None:
    """What no vehicle can mean in an item it sends (``None``: nothing): an infinite parameter
    or altitude, or a NAV item at a place without a finite altitude. (NaN parameters are
    MAVLink's "unchanged"; coordinates out of range never make a :class:`MissionItem`.)"""
    for name in ("param1", "param2", "param3", "param4", "z"):
        if math.isinf(getattr(item, name)):
            return f"{name} is {getattr(item, name)}"
    positional = item.frame in GLOBAL_FRAMES or item.frame in LOCAL_FRAMES
    if positional and is_nav_command(item.command) and math.isnan(item.z):
        return "z (altitude) is NaN"
    return None


def _ack_code(code: int) -> MissionResult | None:
    try:
        return MissionResult(code)
    except ValueError:
        return None


def _ack_name(code: int) -> str:
    known = _ack_code(code)
    return str(code) if known is None else known.name
