"""What a vehicle does to the items it stores, so that read-back can be compared exactly.

``EXACT`` vehicles (MAVSDK's server, PX4 for the fields we use) hand back what they were given.
``ARDUPILOT`` (docs/autopilots.md): item 0 of the mission is home (what is uploaded there is
ignored), frames come back without ``_INT`` (6→3, 5→0, 11→10), ``current`` is 0, and
``NAV_WAYPOINT`` loses param1 (hold) and param4 (yaw) and keeps param2/param3 as whole numbers
0–255.
"""

from __future__ import annotations

import math
from dataclasses import replace
from enum import Enum

from companion.mission.model import DE_INT_FRAME, Cmd, Mission, MissionItem, MissionType


class Dialect(Enum):
    EXACT = "exact"
    ARDUPILOT = "ardupilot"


def ardupilot_stored_form(item: MissionItem) -> MissionItem:
    """The item ArduPilot hands back after storing ``item``."""
    it = replace(item, frame=DE_INT_FRAME.get(item.frame, item.frame), current=0)
    if it.command == Cmd.NAV_WAYPOINT and it.mission_type == MissionType.MISSION:
        it = replace(it, param1=0.0, param4=0.0, param2=_whole_0_255(it.param2),
                     param3=_whole_0_255(it.param3))
    return it


def _whole_0_255(v: float) -> float:
    return 0.0 if math.isnan(v) else float(min(255, max(0, round(v))))


def mismatches(expected: Mission, actual: Mission, dialect: Dialect) -> list[str]:
    """Every difference between what was meant to be stored and what was read back, as
    ``"item 7: param2 40.0 != 41.0"``; empty when they agree (under ``dialect``)."""
    out = []
    if len(expected) != len(actual):
        out.append(f"{len(actual)} items on the vehicle, {len(expected)} expected")
    ardupilot = dialect is Dialect.ARDUPILOT
    for want, got in zip(expected, actual, strict=False):
        if ardupilot and want.seq == 0 and want.mission_type == MissionType.MISSION:
            continue  # home: the vehicle's own
        if ardupilot:
            want = ardupilot_stored_form(want)
        out.extend(f"item {want.seq}: {d}" for d in want.diff(got))
    return out


def normalised_items(mission: Mission, dialect: Dialect) -> list[int]:
    """Seqs of the items (home aside) the vehicle will store other than exactly as sent."""
    if dialect is Dialect.EXACT:
        return []
    return [it.seq for it in mission if not (it.seq == 0 and mission.mission_type ==
                                              MissionType.MISSION)
            and ardupilot_stored_form(it) != it]
