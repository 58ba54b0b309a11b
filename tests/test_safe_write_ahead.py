"""Writing only the items ahead of the one being flown (link/safe_write.py,
``safe_write_ahead``) against the scripted ArduPilot vehicle: partial writes that never send an
item at or before the current one, growth by appends, the whole-upload fallbacks, read-back,
restore, and the refusals that write nothing."""

from __future__ import annotations

import asyncio
from dataclasses import replace
from pathlib import Path

import pytest

from companion.autopilot.storage import Dialect, mismatches
from companion.errors import LinkError
from companion.link.safe_write import NotAhead, safe_write_ahead
from companion.mission.messages import Count, Item, SetCurrent, WritePartialList
from companion.mission.model import Cmd, Frame, Mission, MissionItem
from companion.mission.protocol import Outcome, PartialWrite, Transfer, Upload, Work
from companion.sim.channel import SimulatedChannel

from .test_mission_safe_write import CutVehicle, corrupt_first_write, interrupted

REL = Frame.GLOBAL_RELATIVE_ALT_INT
HOME = MissionItem(0, Frame.GLOBAL, Cmd.NAV_WAYPOINT, x=-353632620, y=1491652370, z=584.0)


def waypoints(n: int, north_e7: int = 0) -> Mission:
    """Home and ``n`` waypoints 100 m apart (moved north by ``north_e7``)."""
    items = [HOME] + [MissionItem(k, REL, Cmd.NAV_WAYPOINT, x=HOME.x + 9000 * k + north_e7,
                                  y=HOME.y + 4000 * (k % 2), z=100.0 + k) for k in range(1, n + 1)]
    return Mission(tuple(items))


def rest_moved(old: Mission, start: int, total: int) -> Mission:
    """``old``'s items before ``start`` and then new waypoints up to ``total`` items."""
    moved = waypoints(total - 1, north_e7=3000)
    return Mission(old.items[:start] + moved.items[start:])


class Recording(CutVehicle):
    """Notes every message it receives; ``advance_at``: the seq of an item whose arrival moves
    the plane onto that item (it reached the one before it meanwhile); ``cut_at`` (of
    :class:`CutVehicle`): items from that seq on are lost until the vehicle gives the upload
    up."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.received: list[object] = []
        self.advance_at: int | None = None

    def receive(self, msg, sender, now):
        self.received.append(msg)
        if isinstance(msg, Item) and self.advance_at is not None and \
                msg.item.seq == self.advance_at:
            self.current_seq, self.advance_at = msg.item.seq, None
        return super().receive(msg, sender, now)

    def sent_items(self) -> list[int]:
        return [m.item.seq for m in self.received if isinstance(m, Item)]

    def writes(self) -> list[object]:
        return [m for m in self.received if isinstance(m, (Count, WritePartialList))]


class NoPartialWrites(Recording):
    """An autopilot without partial writes that starts a newly uploaded mission from item 0
    (as PX4 does not keep the index): it ignores ``MISSION_WRITE_PARTIAL_LIST``."""

    def receive(self, msg, sender, now):
        if isinstance(msg, WritePartialList):
            self.received.append(msg)
            return []
        out = super().receive(msg, sender, now)
        if isinstance(msg, Count):
            self.current_seq = 0
        return out


def flying(mission: Mission, current: int, cls: type[Recording] = Recording
           ) -> tuple[Recording, SimulatedChannel]:
    v = cls(HOME)
    v.booted_at_s = -100.0
    ch = SimulatedChannel(v)
    assert ch.run(Transfer(Upload(mission))).ok
    v.current_seq = current
    v.received.clear()
    return v, ch


def runner(ch: SimulatedChannel):
    async def run(work: Work) -> Outcome:
        return ch.run(Transfer(work))
    return run


def write(v: Recording, ch: SimulatedChannel, new: Mission, start: int, tmp_path: Path,
          **kw: object):
    return asyncio.run(safe_write_ahead(runner(ch), new, start=start,
                                        current=lambda: v.current_seq,
                                        dialect=Dialect.ARDUPILOT, state_dir=tmp_path, **kw))


def refused(v: Recording, ch: SimulatedChannel, new: Mission, start: int, tmp_path: Path,
            error: type[Exception], match: str, **kw: object) -> None:
    """Writing ``new`` from ``start`` is refused with ``error`` (its message matching
    ``match``) before anything is written: the vehicle's lists as they were."""
    before = v.stored()
    with pytest.raises(error, match=match):
        write(v, ch, new, start, tmp_path, **kw)
    assert v.writes() == [] and v.stored() == before


def test_same_length_is_one_partial_write_that_never_sends_the_current_item(
        tmp_path: Path) -> None:
    old = waypoints(8)
    v, ch = flying(old, current=3)
    new = rest_moved(v.stored(), 4, len(old))
    report = write(v, ch, new, 4, tmp_path)
    assert report.method == "partial" and report.reloaded is None
    assert v.writes() == [WritePartialList(4, 8)]
    assert min(v.sent_items()) == 4 and report.sent == 5
    assert mismatches(new, v.stored(), Dialect.ARDUPILOT) == []
    assert v.current_seq == 3
    assert report.backup.exists()


def test_a_longer_mission_is_appended_one_item_at_a_time_then_written_ahead(
        tmp_path: Path) -> None:
    old = waypoints(6)
    v, ch = flying(old, current=2)
    new = rest_moved(v.stored(), 3, 12)
    report = write(v, ch, new, 3, tmp_path)
    assert report.method == "partial"
    # items 7..10 appended at their final seqs, then 3..11 (the last appended by end = count)
    assert v.writes() == [*(WritePartialList(s, s) for s in range(7, 11)),
                          WritePartialList(3, 11)]
    assert min(v.sent_items()) == 3
    assert mismatches(new, v.stored(), Dialect.ARDUPILOT) == []
    assert len(v.stored()) == 12 and v.current_seq == 2


def test_a_shorter_mission_is_uploaded_whole_and_ardupilot_keeps_the_index(
        tmp_path: Path) -> None:
    old = waypoints(10)
    v, ch = flying(old, current=4)
    before = v.stored()
    new = rest_moved(before, 5, 7)
    report = write(v, ch, new, 5, tmp_path)
    assert report.method == "whole" and report.reloaded is None
    assert v.writes() == [Count(7)]
    assert mismatches(new, v.stored(), Dialect.ARDUPILOT) == []
    # the items before 5 went out as they were: the vehicle has them unchanged
    assert v.stored().items[:5] == before.items[:5]
    assert v.current_seq == 4


def test_without_partial_writes_it_is_a_whole_upload_and_the_current_item_set_again(
        tmp_path: Path) -> None:
    old = waypoints(8)
    v, ch = flying(old, current=3, cls=NoPartialWrites)
    new = rest_moved(v.stored(), 4, 11)
    report = write(v, ch, new, 4, tmp_path, partial=False)
    assert report.method == "whole" and report.reloaded == 3
    assert not any(isinstance(m, WritePartialList) for m in v.received)
    assert SetCurrent(3) in v.received
    assert v.current_seq == 3  # the upload reset it to 0; the write set it back
    assert mismatches(new, v.stored(), Dialect.ARDUPILOT) == []


def test_a_plane_that_moves_onto_a_rewritten_item_during_the_write_reloads_it(
        tmp_path: Path) -> None:
    old = waypoints(8)
    v, ch = flying(old, current=3)
    v.advance_at = 4  # it reaches item 3 as item 4 is being rewritten: it may fly the old 4
    new = rest_moved(v.stored(), 4, len(old))
    report = write(v, ch, new, 4, tmp_path)
    assert report.reloaded == 4
    assert SetCurrent(4) in v.received
    assert mismatches(new, v.stored(), Dialect.ARDUPILOT) == []


@pytest.mark.parametrize("current", [4, 5])
def test_at_or_past_the_first_item_to_write_nothing_is_written(tmp_path: Path,
                                                                current: int) -> None:
    v, ch = flying(waypoints(8), current=current)
    refused(v, ch, rest_moved(v.stored(), 4, 9), 4, tmp_path, NotAhead,
            f"at item {current}, not before item 4")
    assert v.sent_items() == []


def test_a_mission_that_does_not_keep_the_vehicles_items_before_start_is_refused(
        tmp_path: Path) -> None:
    v, ch = flying(waypoints(8), current=2)
    other = rest_moved(v.stored(), 2, 9)  # item 2 and 3 differ from the vehicle's
    refused(v, ch, other, 4, tmp_path, NotAhead, "item 2: x")


def test_a_failed_partial_write_restores_the_items_ahead_and_only_those(tmp_path: Path) -> None:
    old = waypoints(9)
    v, ch = flying(old, current=3)
    before = v.stored()
    v.cut_at = 7  # the link dies at item 7 of the write, back once the vehicle gives up
    with pytest.raises(LinkError, match="previous mission back"):
        write(v, ch, rest_moved(before, 4, len(old)), 4, tmp_path, attempts=1)
    assert v.stored() == before
    assert min(v.sent_items()) == 4  # the restore was a partial write too
    assert all(isinstance(w, WritePartialList) and w.start == 4 for w in v.writes())
    assert v.current_seq == 3


def test_a_failed_growth_is_undone_by_a_whole_upload_that_keeps_the_index(
        tmp_path: Path) -> None:
    old = waypoints(6)
    v, ch = flying(old, current=2)
    before = v.stored()
    v.cut_at = 9  # lost in the appends: the vehicle has more items than before
    with pytest.raises(LinkError, match="previous mission back"):
        write(v, ch, rest_moved(before, 3, 12), 3, tmp_path, attempts=1)
    assert v.stored() == before and v.current_seq == 2
    assert Count(len(before)) in v.writes()  # a partial write cannot shrink a mission


def test_a_vehicle_that_changes_an_item_ahead_is_caught_and_restored(tmp_path: Path) -> None:
    old = waypoints(8)
    v, ch = flying(old, current=1)
    corrupt_first_write(v, WritePartialList, 5)
    before = v.stored()
    with pytest.raises(LinkError, match=r"item 5: z .* != .*previous mission back"):
        write(v, ch, rest_moved(before, 2, len(old)), 2, tmp_path)
    assert v.stored() == before


def test_without_partial_writes_a_failed_upload_is_restored_and_the_item_set_back(
        tmp_path: Path) -> None:
    """The failed upload reset the current item to 0; the restore sets back the one flown."""
    old = waypoints(8)
    v, ch = flying(old, current=3, cls=NoPartialWrites)
    before = v.stored()
    v.cut_at = 6
    with pytest.raises(LinkError, match="previous mission back"):
        write(v, ch, rest_moved(before, 4, 11), 4, tmp_path, partial=False, attempts=1)
    assert v.stored() == before
    assert v.current_seq == 3


@pytest.mark.parametrize("signals", [1, 2])
def test_a_signal_during_a_write_ahead_restores_and_a_second_stops_the_restore(
        tmp_path: Path, signals: int) -> None:
    """As ``safe_push`` does (``companion serve`` stopped in flight): cancelled during the
    write, the items ahead are put back and verified; cancelled again, it says not known."""
    old = waypoints(8)
    v, ch = flying(old, current=3)
    before = v.stored()
    new = rest_moved(before, 4, len(old))
    hung: list[Work] = []

    async def run(work: Work) -> Outcome:
        if isinstance(work, PartialWrite) and (not hung or signals == 2):
            hung.append(work)  # half of it is stored, as ArduPilot does, then it hangs
            ch.run(Transfer(PartialWrite(work.start, work.items[:len(work.items) // 2])))
            await asyncio.sleep(3600)
        return ch.run(Transfer(work))

    e = interrupted(safe_write_ahead(run, new, start=4, current=lambda: v.current_seq,
                                     dialect=Dialect.ARDUPILOT, state_dir=tmp_path), signals)
    if signals == 1:
        assert e.verified and str(e).startswith(
            "during the write of the mission: the vehicle has its previous mission back "
            "(9 items, verified against the backup")
        assert v.stored() == before and v.current_seq == 3
        assert min(v.sent_items()) == 4  # the restore too wrote only ahead
    else:
        assert not e.verified and "NOT known to be either mission" in str(e)
        assert len(hung) == 2  # the second hang was the restore's own write


def requested(v: Recording) -> list[int]:
    """The seqs the vehicle was asked for (item requests of downloads)."""
    from companion.mission.messages import ItemRequest

    return [m.seq for m in v.received if isinstance(m, ItemRequest)]


def test_a_partial_write_is_read_back_from_its_first_item_only(tmp_path: Path) -> None:
    """The read-back after the partial write asks for the count and the items from ``start``
    on; the backup before it read them all."""
    old = waypoints(8)
    v, ch = flying(old, current=3)
    new = rest_moved(v.stored(), 4, len(old))
    report = write(v, ch, new, 4, tmp_path)
    assert report.method == "partial"
    asked = requested(v)
    assert asked == [*range(9), *range(4, 9)]  # the backup, then the read-back of 4..8
    assert report.stored == v.stored()
    assert mismatches(new, report.stored, Dialect.ARDUPILOT) == []


def test_a_ranged_read_back_still_catches_a_wrong_item_and_a_wrong_count(
        tmp_path: Path) -> None:
    """An item ahead stored wrong is found by the ranged read-back (and restored); so is an
    extra item at the end, which only the count shows."""
    old = waypoints(8)
    v, ch = flying(old, current=1)
    real = v.receive
    extra = MissionItem(9, REL, Cmd.NAV_WAYPOINT, x=HOME.x, y=HOME.y, z=120.0)
    appended = []

    def appending(msg, sender, now):
        out = real(msg, sender, now)
        if isinstance(msg, Item) and msg.item.seq == 8 and not appended:
            appended.append(extra)  # the first write's last item: store one nobody sent
            v.lists[msg.item.mission_type].append(extra)
        return out

    v.receive = appending
    before = v.stored()
    with pytest.raises(LinkError, match=r"10 items on the vehicle, 9 expected.*previous "
                                        r"mission back"):
        write(v, ch, rest_moved(before, 2, len(old)), 2, tmp_path, attempts=1)
    assert v.stored() == before


def test_a_write_ahead_of_a_mission_changed_since_it_was_planned_writes_nothing(
        tmp_path: Path) -> None:
    from companion.link.safe_write import Changed

    old = waypoints(8)
    v, ch = flying(old, current=3)
    planned_from = v.stored()
    stored = v.lists[old.mission_type]
    stored[6] = replace(stored[6], z=stored[6].z + 5.0)
    refused(v, ch, rest_moved(planned_from, 4, len(old)), 4, tmp_path, Changed, "item 6: z",
            planned_from=planned_from)
