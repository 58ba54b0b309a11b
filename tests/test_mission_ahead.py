"""The part of a mission ahead of the item being flown, planned on its own and put back
(service/mission_sync.py: ``mission_ahead``, ``spliced``, ``ahead_refusal``)."""

from __future__ import annotations

from dataclasses import replace

import pytest

from companion.mission.demo_mission import demo_mission
from companion.mission.model import Cmd, Mission, MissionItem
from companion.service.mission_sync import ahead_refusal, mission_ahead, spliced


def with_item(mission: Mission, at: int, item: MissionItem) -> Mission:
    items = list(mission.items)
    items.insert(at, item)
    return Mission(tuple(replace(it, seq=i) for i, it in enumerate(items)))


def jump_to(target: int) -> MissionItem:
    return MissionItem(0, 0, Cmd.DO_JUMP, param1=float(target), param2=2.0)


@pytest.mark.parametrize("current", [1, 2, 3, 5])
def test_the_part_ahead_starts_at_the_current_item_and_splices_back_unchanged(
        current: int) -> None:
    m = with_item(demo_mission(), len(demo_mission()) - 1, jump_to(6))
    ahead = mission_ahead(m, current)
    assert ahead[0] == m[0]
    assert replace(ahead[1], seq=current) == m[current]
    assert len(ahead) == len(m) - current + 1
    jump = next(it for it in ahead if it.command == Cmd.DO_JUMP)
    assert ahead[int(jump.param1)] == replace(m[6], seq=int(jump.param1))
    identity = {i: i for i in range(len(ahead))}
    assert spliced(m, current, ahead, identity) == m


def test_a_planned_part_with_more_items_is_renumbered_after_the_current_item() -> None:
    m = demo_mission()
    ahead = mission_ahead(m, 3)
    extra = MissionItem(2, ahead[2].frame, Cmd.NAV_WAYPOINT, x=ahead[2].x - 100,
                        y=ahead[2].y, z=ahead[2].z)
    planned = with_item(ahead, 2, extra)  # one densified point before the old item 2
    out = spliced(m, 3, planned, {0: 0, 1: 1, **{i: i + 1 for i in range(2, len(ahead))}})
    assert out.items[:4] == m.items[:4]
    assert out[4] == replace(extra, seq=4)
    assert [replace(it, seq=0) for it in out.items[5:]] == \
        [replace(it, seq=0) for it in m.items[4:]]


def test_what_cannot_be_planned_ahead_is_named() -> None:
    m = with_item(demo_mission(), len(demo_mission()) - 1, jump_to(2))
    assert "lands on item 2" in (ahead_refusal(m, 3) or "")
    assert ahead_refusal(m, 1) is None  # the jump lands ahead of item 1
    speed = MissionItem(0, 0, Cmd.DO_CHANGE_SPEED, param1=0, param2=25.0)
    s = with_item(demo_mission(), 2, speed)
    assert "DO_CHANGE_SPEED at item 2" in (ahead_refusal(s, 4) or "")
    assert ahead_refusal(s, 2) is None
