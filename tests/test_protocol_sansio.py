"""The sans-IO mission protocol against the scripted ArduPilot vehicle, in simulated time."""

from __future__ import annotations

import asyncio
import json
import math
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.link.safe_write import retrying
from companion.mission.messages import Ack, Count, Item, ItemRequest, MissionResult, RequestList
from companion.mission.model import Cmd, Mission, MissionItem, MissionType
from companion.mission.protocol import (
    Clear,
    Download,
    Fault,
    Finished,
    PartialWrite,
    Progress,
    Result,
    Send,
    SetCurrentItem,
    State,
    Timeouts,
    Transfer,
    Upload,
)
from companion.sim.ardupilot_mission import ArduPilotMissionConfig, ArduPilotMissionVehicle
from companion.sim.channel import LinkModel, SimulatedChannel

HOME = (-353632622, 1491652374, 584.0)


def vehicle(**cfg) -> ArduPilotMissionVehicle:
    v = ArduPilotMissionVehicle.at(*HOME, config=ArduPilotMissionConfig(**cfg))
    v.booted_at_s = -100.0  # long since booted
    return v


def mission(n: int, *, frame: int = 6) -> Mission:
    items = [MissionItem(0, 0, 16, x=HOME[0], y=HOME[1], z=HOME[2])]
    for i in range(1, n):
        items.append(MissionItem(i, frame, 16, x=HOME[0] + 1000 * i, y=HOME[1] - 700 * i,
                                 z=100.0 + i * 0.25))
    return Mission(tuple(items))


def as_stored(m: Mission) -> Mission:
    """What ArduPilot hands back: frames without _INT (6 -> 3)."""
    return Mission(tuple(replace(it, frame=3) if it.frame == 6 else it for it in m))


def test_upload_then_download_exact_on_a_clean_link() -> None:
    ch = SimulatedChannel(vehicle())
    m = mission(50)
    up = ch.run(Transfer(Upload(m)))
    assert up.ok and up.requested == 50
    down = ch.run(Transfer(Download()))
    assert down.ok and down.mission == as_stored(m)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32), st.integers(1, 60))
def test_lossy_link_gives_the_exact_mission_or_a_clean_error(seed: int, n: int) -> None:
    lossy = LinkModel(latency_s=0.02, drop=0.3, duplicate=0.05, reorder_s=0.1,
                      reorder_fraction=0.2)
    ch = SimulatedChannel(vehicle(), lossy, seed=seed)
    m = mission(n)
    up = ch.run(Transfer(Upload(m)))
    ch.settle(10.0)  # let the vehicle time out a half-finished upload
    down = ch.run(Transfer(Download()))
    if down.ok and up.ok:
        assert down.mission == as_stored(m)
    for o in (up, down):  # VEHICLE_ERROR: ArduPilot's answer to an item resent after its
        # upload ended (the final ACCEPTED lost) or was cancelled
        assert o.ok or o.result in (Result.TIMEOUT, Result.CANCELLED, Result.DENIED,
                                    Result.VEHICLE_ERROR)
    if not up.ok and up.result is Result.TIMEOUT and up.requested < n and down.ok:
        assert down.mission != as_stored(m)  # ArduPilot: unfinished uploads leave a mix


def test_capacity_no_space_leaves_the_stored_mission_untouched() -> None:
    v = vehicle()
    ch = SimulatedChannel(v)
    assert ch.run(Transfer(Upload(mission(10)))).ok
    big = ch.run(Transfer(Upload(mission(656))))
    assert big.result is Result.NO_SPACE and big.fault is Fault.OURS
    assert big.ack == MissionResult.NO_SPACE and big.requested == 0
    assert ch.run(Transfer(Download())).mission == as_stored(mission(10))
    assert ch.run(Transfer(Upload(mission(655)))).ok


def test_no_space_just_after_boot() -> None:
    v = vehicle()
    v.reboot(now=0.0)
    ch = SimulatedChannel(v)
    assert ch.run(Transfer(Upload(mission(3)))).result is Result.NO_SPACE
    ch.settle(3.0)
    assert ch.run(Transfer(Upload(mission(3)))).ok


def test_ardupilot_normalises_home_frames_and_waypoint_params() -> None:
    ch = SimulatedChannel(vehicle())
    items = list(mission(4))
    items[0] = replace(items[0], x=0, y=0, z=0.0)  # uploaded home is ignored
    items[1] = replace(items[1], param1=5.0, param2=39.6, param3=300.0, param4=90.0)
    items[2] = replace(items[2], command=Cmd.DO_CHANGE_SPEED, frame=2, param2=21.5, x=0, y=0)
    assert ch.run(Transfer(Upload(Mission(tuple(items))))).ok
    got = ch.run(Transfer(Download())).mission
    assert (got[0].x, got[0].y, got[0].z, got[0].frame) == HOME + (0,)
    # ArduPlane keeps whole metres, truncated (as tests/data/ardupilot-storage.json shows)
    assert got[1].params == (0.0, 39.0, 255.0, 0.0) and got[1].frame == 3
    # a DO command has no location: frame 0, x/y/z 0; DO_CHANGE_SPEED keeps its float speed
    assert (got[2].frame, got[2].params, got[2].z) == (0, (0.0, 21.5, 0.0, 0.0), 0.0)


def test_interrupted_upload_leaves_part_new_part_old_then_cancels() -> None:
    v = vehicle()
    ch = SimulatedChannel(v)
    old = mission(20, frame=3)
    assert ch.run(Transfer(Upload(old))).ok
    new = Mission(tuple(replace(it, z=it.z + 50.0) if it.seq else it for it in old))
    t = Transfer(Upload(new))
    events = t.start(0.0)
    assert events == [Send(Count(20))]
    sender = ch.gcs
    out = v.receive(Count(20), sender, 0.0)
    for seq in range(10):  # the link dies after half the items
        assert out[0].message == ItemRequest(seq, int_form=False)
        out = v.receive(Item(new[seq]), sender, 0.1 * seq)
    stored = v.stored()
    assert stored.items[:10] == new.items[:10] and stored.items[10:] == old.items[10:]
    # the vehicle re-requests about every second, then cancels after 8 s without items
    resent = v.handle_timeout(2.0)
    assert resent[0].message == ItemRequest(10, int_form=False)
    assert v.handle_timeout(9.0)[0].message == Ack(MissionResult.OPERATION_CANCELLED)
    assert v.upload is None
    # and our side gives up cleanly after its retries, telling how far the vehicle got
    now, fin = 0.0, None
    t.receive(ItemRequest(9, int_form=False), 0.5)
    while fin is None:
        now = t.next_deadline()
        fin = next((e for e in t.handle_timeout(now) if isinstance(e, Finished)), None)
    assert fin.outcome.result is Result.TIMEOUT and fin.outcome.requested == 10
    assert t.state is State.DONE and t.next_deadline() is None


def test_duplicate_item_gets_non_final_invalid_sequence() -> None:
    v = vehicle()
    assert v.receive(Count(3), (255, 190), 0.0)[0].message == ItemRequest(0, int_form=False)
    m = mission(3)
    assert v.receive(Item(m[0]), (255, 190), 0.1)[0].message == ItemRequest(1, int_form=False)
    dup = v.receive(Item(m[0]), (255, 190), 0.2)
    assert dup[0].message == Ack(MissionResult.INVALID_SEQUENCE)
    t = Transfer(Upload(m))
    t.start(0.0)
    assert t.receive(Ack(MissionResult.INVALID_SEQUENCE), 0.1) == []
    assert t.state is State.SERVE_REQUESTS


def test_second_system_is_denied_and_downloads_wait_for_uploads() -> None:
    v = vehicle()
    v.receive(Count(5), (255, 190), 0.0)
    assert v.receive(Count(5), (254, 1), 0.1)[0].message == Ack(MissionResult.DENIED)
    assert v.receive(RequestList(), (254, 1), 0.1)[0].message == Ack(MissionResult.DENIED)
    t = Transfer(Download())
    t.start(0.0)
    fin = t.receive(Ack(MissionResult.DENIED), 0.1)
    assert fin[-1].outcome.result is Result.DENIED and fin[-1].outcome.fault is Fault.PEER


def test_unknown_command_is_unsupported_and_final() -> None:
    ch = SimulatedChannel(vehicle())
    m = mission(4)
    bad = Mission(m.items[:2] + (replace(m[2], command=9999),) + m.items[3:])
    out = ch.run(Transfer(Upload(bad)))
    assert out.result is Result.UNSUPPORTED and out.fault is Fault.OURS
    assert "2 of 4" not in str(out) and "3 of 4" in str(out)
    assert "item 2 (command 9999, frame 6), is the one it refused" in str(out)
    assert "the mission's fault" in str(out) and "ours's" not in str(out)


def test_partial_write_set_current_and_clear() -> None:
    v = vehicle()
    ch = SimulatedChannel(v)
    m = mission(10, frame=3)
    assert ch.run(Transfer(Upload(m))).ok
    new = tuple(replace(m[i], z=500.0 + i) for i in (4, 5, 6))
    assert ch.run(Transfer(PartialWrite(4, new))).ok
    got = ch.run(Transfer(Download())).mission
    assert got.items[4:7] == new and got.items[:4] == m.items[:4] and got.items[7:] == m.items[7:]
    assert ch.run(Transfer(SetCurrentItem(5))).ok and v.current_seq == 5
    bad = ch.run(Transfer(PartialWrite(9, (replace(m[9]), replace(m[9], seq=10),
                                           replace(m[9], seq=11)))))
    assert bad.result is Result.VEHICLE_ERROR
    appended = ch.run(Transfer(PartialWrite(10, (replace(m[9], seq=10),))))
    assert appended.ok and len(v.stored()) == 11
    assert ch.run(Transfer(Clear())).ok and len(v.stored()) == 1  # home stays
    assert ch.run(Transfer(SetCurrentItem(3), )).result is Result.TIMEOUT


@pytest.mark.parametrize("mt", [MissionType.FENCE, MissionType.RALLY])
def test_fence_and_rally_lists_are_separate(mt: MissionType) -> None:
    ch = SimulatedChannel(vehicle())
    command = 5001 if mt == MissionType.FENCE else 5100  # a 4-vertex polygon, 4 rally points
    pts = Mission.of([MissionItem(0, 3, command, param1=4.0, x=HOME[0] + 1000 * (i % 2),
                                  y=HOME[1] + 1000 * (i // 2), z=50.0) for i in range(4)], mt)
    assert ch.run(Transfer(Upload(pts))).ok
    # as ArduPlane keeps them: fence items in frame 0 without altitude, rally points without
    # params; neither autocontinues
    kept = [replace(it, autocontinue=0, frame=0, z=0.0) if mt == MissionType.FENCE else
            replace(it, autocontinue=0, param1=0.0) for it in pts]
    assert ch.run(Transfer(Download(mt))).mission == Mission(tuple(kept), mt)
    assert ch.run(Transfer(Download())).mission == Mission((vehicle().home,))
    assert ch.run(Transfer(Clear(mt))).ok
    assert ch.run(Transfer(Download(mt))).mission == Mission(mission_type=mt)


def test_download_ignores_stale_items_and_duplicate_counts() -> None:
    t = Transfer(Download())
    t.start(0.0)
    ev = t.receive(Count(2), 0.1)
    assert ev[-1] == Send(ItemRequest(0))
    assert t.receive(Count(2), 0.1) == []  # duplicate of the count: ignored
    m = mission(2)
    assert t.receive(Item(m[1]), 0.2) == []  # not the one asked for
    ev = t.receive(Item(m[0], int_form=False), 0.2)
    assert Progress(1, 2) in ev and ev[-1] == Send(ItemRequest(1))
    assert t.receive(Item(m[0]), 0.3) == []  # duplicate
    changed = t.receive(Count(3), 0.3)
    assert changed[-1].outcome.result is Result.PROTOCOL_ERROR


def test_a_ranged_download_asks_the_count_then_only_the_items_from_its_first() -> None:
    """The read-back of a partial write: the items before ``known``'s end are the caller's;
    the vehicle is asked for its count and the rest, and a wrong answer is still caught."""
    m = mission(6)
    t = Transfer(Download(known=m.items[:4]))
    assert t.start(0.0) == [Send(RequestList())]
    ev = t.receive(Count(6), 0.1)
    assert ev == [Progress(4, 6), Send(ItemRequest(4))]
    assert t.receive(Item(m[2]), 0.2) == []  # stale: not the one asked for
    ev = t.receive(Item(m[4]), 0.2)
    assert ev[-1] == Send(ItemRequest(5))
    ev = t.receive(Item(m[5]), 0.3)
    assert ev[-2] == Send(Ack(MissionResult.ACCEPTED))
    assert ev[-1].outcome.ok and ev[-1].outcome.mission == m
    # against the vehicle: the same mission as a whole download
    v = vehicle()
    ch = SimulatedChannel(v)
    assert ch.run(Transfer(Upload(m))).ok
    whole = ch.run(Transfer(Download())).mission
    assert ch.run(Transfer(Download(known=whole.items[:4]))).mission == whole
    # a vehicle that now has fewer items than were known: the known ones cut to its count
    short = Transfer(Download(known=m.items[:4]))
    short.start(0.0)
    ev = short.receive(Count(3), 0.1)
    assert ev[-1].outcome.ok and ev[-1].outcome.mission == Mission(m.items[:3])
    with pytest.raises(ValueError, match="known item 1"):
        Download(known=(m[0], m[2]))


def test_a_download_that_times_out_keeps_what_it_read_and_a_retry_asks_only_for_the_rest(
) -> None:
    """On a lossy link every run of a download adds to the mission: the outcome of one that
    gave up holds the items it read, and ``retrying`` starts the next run as a ranged read from
    there (the count asked again) — not from item 0."""
    m = mission(6)
    t = Transfer(Download())
    t.start(0.0)
    t.receive(Count(6), 0.1)
    t.receive(Item(m[0]), 0.2)
    t.receive(Item(m[1]), 0.3)
    t.receive(Item(m[2]), 0.4)
    while t.outcome is None:  # item 3 never comes
        t.handle_timeout(t.next_deadline())
    assert t.outcome.result is Result.TIMEOUT and t.outcome.read == m.items[:3]

    runs: list[Download] = []
    outcomes = iter([t.outcome, replace(t.outcome, read=m.items[:2])])

    async def runner(work):
        runs.append(work)
        return next(outcomes, None) or _finish_download(work, m)

    outcomes = iter([t.outcome, replace(t.outcome, read=m.items[:2]),
                     replace(t.outcome, read=m.items[:2])])
    out = asyncio.run(retrying(runner, 4)(Download()))
    assert out.ok and out.mission == m
    # the second and third runs go on after item 2 and read nothing new (a vehicle that
    # serves a list only from its start): the fourth reads the whole list as asked
    assert [len(w.known) for w in runs] == [0, 3, 3, 0]
    runs.clear()
    # one ranged run that got nowhere (its count or first item lost six times over on a
    # lossy link) is not such a vehicle: the next goes on after item 2 again (it read the
    # whole list as asked, and at 30 % loss a 194-item list is rarely read in one pass)
    outcomes = iter([t.outcome, replace(t.outcome, read=m.items[:2]),
                     replace(t.outcome, read=m.items[:4])])
    assert asyncio.run(retrying(runner, 4)(Download())).mission == m
    assert [len(w.known) for w in runs] == [0, 3, 3, 4]
    runs.clear()
    outcomes = iter([t.outcome, replace(t.outcome, read=m.items[:5])])
    assert asyncio.run(retrying(runner, 3)(Download())).mission == m
    assert [len(w.known) for w in runs] == [0, 3, 5]


def _finish_download(work: Download, m: Mission):
    """A clean vehicle answering a (ranged) download of ``m``."""
    t = Transfer(work)
    t.start(0.0)
    ev = t.receive(Count(len(m)), 0.1)
    for i in range(len(work.known), len(m)):
        ev = t.receive(Item(m[i]), 0.2 + i)
    return ev[-1].outcome


def test_timeouts_follow_the_spec() -> None:
    t = Transfer(Download())
    assert t.start(10.0) == [Send(RequestList())]
    assert t.next_deadline() == pytest.approx(11.5)
    t.receive(Count(3), 10.2)
    assert t.next_deadline() == pytest.approx(10.45)  # 250 ms for an item in flight
    sends = 0
    while t.outcome is None:
        sends += sum(isinstance(e, Send) for e in t.handle_timeout(t.next_deadline()))
    assert sends == 5 + 1  # five re-requests, then the cancel
    assert t.outcome.result is Result.TIMEOUT and t.outcome.resends == 5


def test_a_shorter_resend_clock_keeps_the_retries_and_the_deadline() -> None:
    """``--resend-timeout 0.3``: 0.3 s for an answer, 0.05 s for an item (the spec's 1.5 s and
    0.25 s divided alike), still five resends, the same deadline."""
    fast = Timeouts().resending_after(0.3)
    assert (fast.default_s, fast.item_s) == (pytest.approx(0.3), pytest.approx(0.05))
    assert replace(fast, default_s=1.5, item_s=0.25) == Timeouts()
    t = Transfer(Download(), fast)
    t.start(10.0)
    assert t.next_deadline() == pytest.approx(10.3)
    t.receive(Count(3), 10.2)
    assert t.next_deadline() == pytest.approx(10.25)
    sends = 0
    while t.outcome is None:
        sends += sum(isinstance(e, Send) for e in t.handle_timeout(t.next_deadline()))
    assert sends == 5 + 1 and t.outcome.result is Result.TIMEOUT


@pytest.mark.parametrize("speedup", [1.0, 25.0])
def test_the_vehicle_re_requests_once_a_second_of_the_ground_stations_clock(speedup) -> None:
    """ArduPilot re-asks for a missing item after 1 s (MissionItemProtocol ``update``); a
    simulated vehicle run ``speedup`` × faster waits that second on the GCS's clock, so a GCS
    is never re-asked before it can answer (MAVSDK aborts on the duplicate it would send)."""
    v = vehicle()
    v.link_time_scale = speedup
    sender = (255, 190)
    assert v.receive(Count(3), sender, 0.0)[0].message == ItemRequest(0, int_form=False)
    assert v.handle_timeout(0.99 * speedup) == []
    assert v.next_deadline() == pytest.approx(1.0 * speedup)
    again = v.handle_timeout(1.0 * speedup)
    assert [o.message for o in again] == [ItemRequest(0, int_form=False)]
    cancelled = v.handle_timeout(8.0 * speedup)  # ArduPilot's 8 s without an item
    assert [o.message for o in cancelled] == [Ack(MissionResult.OPERATION_CANCELLED)]


def test_the_served_vehicle_re_requests_on_the_wall_clock_unless_told_otherwise() -> None:
    """A served vehicle's protocol timers are ArduPilot's in wall time at any speedup;
    ``protocol_speedup`` (``companion sim --protocol-speedup``) makes them that much faster."""
    from companion.errors import InputError
    from companion.sim.server import VehicleServer
    from companion.sim.vehicle import SimVehicle

    def scale(**kw) -> float:
        return VehicleServer(SimVehicle(), ["udpin:127.0.0.1:0"], **kw).vehicle.mission \
            .link_time_scale

    assert scale(speedup=25.0) == 25.0  # 1 s of wall time is 25 simulated seconds
    assert scale(speedup=25.0, protocol_speedup=5.0) == 5.0  # re-asked after 0.2 s of wall
    with pytest.raises(InputError) as e:
        scale(speedup=25.0, protocol_speedup=0.0)
    assert e.value.field == "--protocol-speedup"


_STORAGE_ROWS = json.loads((Path(__file__).parent / "data" / "ardupilot-storage.json")
                           .read_text())["rows"]


@pytest.mark.parametrize("row", _STORAGE_ROWS, ids=[r["name"] for r in _STORAGE_ROWS])
def test_the_vehicle_answers_each_item_as_the_real_arduplane_did(row: dict) -> None:
    """Over the protocol, the row's upload ([home, item], or [item] for fence and rally) gets
    the real autopilot's final MISSION_ACK, and an accepted item downloads as it stored it."""
    ch = SimulatedChannel(vehicle())
    mt = MissionType(row["sent"]["mission_type"])
    seq = 1 if mt == MissionType.MISSION else 0

    def item(fields: dict) -> MissionItem:
        return MissionItem(seq, fields["frame"], fields["command"], fields.get("current", 0),
                           fields.get("autocontinue", 1),
                           *(math.nan if fields[f"param{k}"] is None else fields[f"param{k}"]
                             for k in range(1, 5)),
                           x=fields["x"], y=fields["y"], z=fields["z"], mission_type=mt)

    items = (mission(1)[0], item(row["sent"])) if seq else (item(row["sent"]),)
    up = ch.run(Transfer(Upload(Mission(items, mt))))
    if row["ack"] != MissionResult.ACCEPTED:
        assert not up.ok and up.ack == row["ack"], up
        return
    assert up.ok, up
    assert ch.run(Transfer(Download(mt))).mission[seq] == item(row["stored"])
