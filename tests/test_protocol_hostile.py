"""The sans-IO protocol against vehicles that misbehave, in simulated time: every transfer ends,
by its deadline or sooner, with the vehicle named as the one at fault and what it sent."""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from dataclasses import replace

import pytest

from companion.mission.messages import (
    Ack,
    Count,
    Garbled,
    Item,
    ItemRequest,
    Message,
    MissionResult,
    RequestList,
)
from companion.mission.model import Mission, MissionItem
from companion.mission.protocol import (
    Download,
    Fault,
    Outcome,
    Result,
    Send,
    Timeouts,
    Transfer,
    Upload,
    impossible_value,
)

HOME = (-353632622, 1491652374, 584.0)
Peer = Callable[[Message, float], list[tuple[float, Message]]]


def mission(n: int) -> Mission:
    items = [MissionItem(0, 0, 16, x=HOME[0], y=HOME[1], z=HOME[2])]
    items += [MissionItem(i, 3, 16, x=HOME[0] + 1000 * i, y=HOME[1], z=100.0) for i in range(1, n)]
    return Mission(tuple(items))


def drive(t: Transfer, peer: Peer, *, every_s: float | None = None,
          tick: Callable[[float], list[tuple[float, Message]]] | None = None,
          limit_s: float = 10_000.0) -> tuple[Outcome, float, list[Message]]:
    """Run ``t`` against ``peer`` (answers with delays) in simulated time; ``tick`` is called
    every ``every_s`` for messages the peer sends unasked. The outcome, when it ended, what we
    sent."""
    now = 0.0
    sent: list[Message] = []
    pending: list[tuple[float, int, Message]] = []
    n = 0

    def act(events) -> None:
        nonlocal n
        for ev in events:
            if isinstance(ev, Send):
                sent.append(ev.message)
                for delay, m in peer(ev.message, now):
                    n += 1
                    heapq.heappush(pending, (now + delay, n, m))

    act(t.start(now))
    next_tick = every_s if every_s is not None else math.inf
    while t.outcome is None:
        assert now < limit_s, "the transfer never ended"
        deadline = t.next_deadline()
        assert deadline is not None
        at = min(deadline, pending[0][0] if pending else math.inf, next_tick)
        now = at
        if pending and pending[0][0] <= now:
            act(t.receive(heapq.heappop(pending)[2], now))
        elif now >= next_tick:
            assert tick is not None
            for delay, m in tick(now):
                n += 1
                heapq.heappush(pending, (now + delay, n, m))
            next_tick += every_s
        else:
            act(t.handle_timeout(now))
    return t.outcome, now, sent


def downloads(stored: Mission, answer: Callable[[int, MissionItem], Message] | None = None,
              count: int | None = None) -> Peer:
    """A vehicle serving ``stored`` (items passed through ``answer``), claiming ``count``."""
    def peer(m: Message, now: float) -> list[tuple[float, Message]]:
        if isinstance(m, RequestList):
            return [(0.01, Count(len(stored) if count is None else count, m.mission_type))]
        if isinstance(m, ItemRequest) and m.seq < len(stored):
            it = stored.items[m.seq]
            return [(0.01, answer(m.seq, it) if answer else Item(it))]
        return []
    return peer


def test_a_vehicle_that_re_requests_item_0_for_ever_breaks_the_protocol_soon() -> None:
    """fuzz-repro ``endless-request``: each request used to reset the retry count."""
    requests: list[int] = [0]

    def peer(m: Message, now: float) -> list[tuple[float, Message]]:
        return [(0.01, ItemRequest(0))] if isinstance(m, Count) else []

    out, t, _ = drive(Transfer(Upload(mission(9))), peer, every_s=0.2,
                      tick=lambda now: [(0.01, ItemRequest(requests[0]))])
    assert out.result is Result.PROTOCOL_ERROR and out.fault is Fault.PEER
    assert "asked 21 times for items it already had (item 0 last)" in out.detail
    assert t < 5.0  # 20 repeats at 0.2 s, far before the 28 s deadline


def test_a_vehicle_that_asks_ever_more_slowly_is_cut_off_at_the_deadline() -> None:
    """Each request just inside the 1.5 s per-message timeout, and every item asked for twice:
    no per-message timer fires and there is progress, yet the transfer ends at 10 s + 9 × 2 s."""
    m = mission(9)
    asked: set[int] = set()

    def peer(msg: Message, now: float) -> list[tuple[float, Message]]:
        if isinstance(msg, Count):
            return [(1.4, ItemRequest(0))]
        if isinstance(msg, Item):
            s = msg.item.seq
            if s not in asked:
                asked.add(s)
                return [(1.4, ItemRequest(s))]  # again, as if it had not arrived
            return [(1.4, ItemRequest(s + 1))] if s + 1 < len(m) else []
        return []

    out, t, sent = drive(Transfer(Upload(m)), peer)
    assert out.result is Result.DEADLINE and out.fault is Fault.PEER
    assert t == pytest.approx(Timeouts().budget(9)) and t == pytest.approx(28.0)
    assert "not finished within its 28 s deadline after the vehicle had asked for" in out.detail
    assert sent[-1] == Ack(MissionResult.OPERATION_CANCELLED)  # the vehicle is told


def test_a_slow_link_measured_before_the_transfer_gets_a_longer_deadline() -> None:
    assert Timeouts().budget(9, rtt_s=1.0) == pytest.approx(10.0 + 9 * 4.0)
    assert Timeouts().budget(9, rtt_s=0.001) == Timeouts().budget(9)


def test_the_deadline_is_fixed_by_the_count_not_moved_by_later_answers() -> None:
    """A 300-item download whose items come 0.2 s after each request (inside the 0.25 s item
    timeout, so no timer fires): the deadline is set from the count once (10 s + 300 × 0.1 s
    here) and no answer moves it."""
    peer = downloads(mission(300))
    slow = lambda m, now: [(d * 20, x) for d, x in peer(m, now)]  # noqa: E731
    out, t, _ = drive(Transfer(Download(), Timeouts(per_item_s=0.1)), slow)
    assert out.result is Result.DEADLINE and t == pytest.approx(10.0 + 300 * 0.1)
    assert out.detail.startswith("not finished within its 40 s deadline")


def test_an_answer_with_the_wrong_seq_is_the_vehicles_fault_and_named() -> None:
    out, _, _ = drive(Transfer(Download()),
                      downloads(mission(8), lambda s, it: Item(replace(it, seq=s + 1))
                                if s + 1 < 8 else Item(it)))
    assert out.result is Result.PROTOCOL_ERROR and out.fault is Fault.PEER
    assert out.detail == "the vehicle answered the request for item 0 with item 1"


def test_an_answer_for_the_wrong_list_is_the_vehicles_fault_and_named() -> None:
    out, _, _ = drive(Transfer(Download()),
                      downloads(mission(8), lambda s, it: Item(replace(it, mission_type=1))))
    assert out.result is Result.PROTOCOL_ERROR
    assert "request for MISSION item 0 with an item of mission_type 1" in out.detail


def test_a_count_beyond_capacity_ends_the_download_at_once() -> None:
    out, t, sent = drive(Transfer(Download(max_items=655)), downloads(mission(8), count=65535))
    assert out.result is Result.PROTOCOL_ERROR and out.fault is Fault.PEER
    assert out.detail == "the vehicle says its mission has 65535 items, more than its capacity " \
                         "of 655"
    assert t < 0.1 and not any(isinstance(m, ItemRequest) for m in sent)


@pytest.mark.parametrize(("change", "named"), [
    ({"z": math.inf}, "z is inf"), ({"param3": -math.inf}, "param3 is -inf"),
    ({"z": math.nan}, "z (altitude) is NaN")])
def test_an_item_with_impossible_values_is_refused_naming_the_field(change, named) -> None:
    out, _, _ = drive(Transfer(Download()),
                      downloads(mission(8), lambda s, it: Item(replace(it, **change))
                                if s == 3 else Item(it)))
    assert out.result is Result.PROTOCOL_ERROR
    assert out.detail == f"the vehicle sent an impossible item 3 (command 16): {named}"


def test_a_garbled_item_is_refused_at_once() -> None:
    out, _, _ = drive(Transfer(Download()), downloads(
        mission(8), lambda s, it: Garbled("MISSION_ITEM 2: latitude 200.0 deg out of range", 2)
        if s == 2 else Item(it)))
    assert out.result is Result.PROTOCOL_ERROR
    assert out.detail.endswith("impossible item: MISSION_ITEM 2: latitude 200.0 deg out of range")


def test_nan_parameters_are_mavlinks_unchanged_not_impossible() -> None:
    it = MissionItem(1, 3, 16, param4=math.nan, x=HOME[0], y=HOME[1], z=100.0)
    assert impossible_value(it) is None
    assert impossible_value(MissionItem(1, 2, 20, z=math.nan)) is None  # RTL: no place


def test_a_premature_accept_is_named_when_the_upload_then_stalls() -> None:
    def peer(m: Message, now: float) -> list[tuple[float, Message]]:
        if isinstance(m, Count):
            return [(0.01, ItemRequest(0))]
        if isinstance(m, Item) and m.item.seq == 0:
            return [(0.01, Ack(MissionResult.ACCEPTED))]
        return []

    out, _, _ = drive(Transfer(Upload(mission(9))), peer)
    assert out.result is Result.PROTOCOL_ERROR
    assert out.detail == "the vehicle accepted the upload after asking for only 1 of 9 items"


def test_duplicated_and_out_of_order_answers_still_succeed() -> None:
    """fuzz-repro ``dup-ooo``: every request answered with the previous item, the item twice and
    the next one unasked; tolerated (a later good item clears the blame)."""
    stored = mission(8)

    def peer(m: Message, now: float) -> list[tuple[float, Message]]:
        if isinstance(m, RequestList):
            return [(0.01, Count(8))]
        if not isinstance(m, ItemRequest):
            return []
        s = m.seq
        seqs = [s - 1] * (s > 0) + [s, s] + [s + 1] * (s + 1 < 8)
        return [(0.01 * (k + 1), Item(stored.items[q])) for k, q in enumerate(seqs)]

    out, _, _ = drive(Transfer(Download()), peer)
    assert out.ok and out.mission == stored
