"""The mission-protocol messages as small frozen values (mavlink.io, services/mission).

Both sides of the sans-IO protocol (:mod:`companion.mission.protocol`, the GCS, and
:mod:`companion.sim.ardupilot_mission`, a vehicle) speak these; :mod:`companion.link.codec`
turns them into pymavlink messages and back. Addresses (system/component ids) are not part of
them: the transport adds and checks those.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from companion.mission.model import MissionItem, MissionType


class MissionResult(IntEnum):
    """``MAV_MISSION_RESULT``, the ``type`` of ``MISSION_ACK``."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15


@dataclass(frozen=True, slots=True)
class RequestList:
    """``MISSION_REQUEST_LIST``: GCS asks for the count of a list (starts a download)."""

    mission_type: MissionType = MissionType.MISSION


@dataclass(frozen=True, slots=True)
class Count:
    """``MISSION_COUNT``: the list's length (download answer, or start of an upload)."""

    count: int
    mission_type: MissionType = MissionType.MISSION


@dataclass(frozen=True, slots=True)
class WritePartialList:
    """``MISSION_WRITE_PARTIAL_LIST``: replace items ``start..end`` (inclusive) in place."""

    start: int
    end: int
    mission_type: MissionType = MissionType.MISSION


@dataclass(frozen=True, slots=True)
class ItemRequest:
    """``MISSION_REQUEST_INT`` (``int_form``) or the deprecated float ``MISSION_REQUEST``."""

    seq: int
    mission_type: MissionType = MissionType.MISSION
    int_form: bool = True


@dataclass(frozen=True, slots=True)
class Item:
    """``MISSION_ITEM_INT`` (``int_form``) or the float ``MISSION_ITEM`` (x/y lose precision)."""

    item: MissionItem
    int_form: bool = True

    @property
    def mission_type(self) -> int:
        return self.item.mission_type


@dataclass(frozen=True, slots=True)
class Ack:
    """``MISSION_ACK``: the end of a transfer, or (``INVALID_SEQUENCE``) a non-final complaint."""

    result: MissionResult
    mission_type: MissionType = MissionType.MISSION


@dataclass(frozen=True, slots=True)
class ClearAll:
    """``MISSION_CLEAR_ALL``."""

    mission_type: MissionType = MissionType.MISSION


@dataclass(frozen=True, slots=True)
class SetCurrent:
    """``MISSION_SET_CURRENT``: ArduPilot answers only with ``MISSION_CURRENT``."""

    seq: int


@dataclass(frozen=True, slots=True)
class Current:
    """``MISSION_CURRENT``: the item being flown and (on ArduPilot) ``total`` = count − 1."""

    seq: int
    total: int = 0


#: ``MAV_SEVERITY`` of the lines companion says (``STATUSTEXT.severity``).
SEVERITY_WARNING, SEVERITY_INFO = 4, 6


@dataclass(frozen=True, slots=True)
class StatusText:
    """``STATUSTEXT``: a human-readable line from the vehicle."""

    text: str
    severity: int = SEVERITY_INFO


@dataclass(frozen=True, slots=True)
class Garbled:
    """A mission message from the vehicle whose values are impossible (a latitude of 200°, a
    NaN coordinate): ``what`` says which message and field; never a valid answer."""

    what: str
    seq: int
    mission_type: int = MissionType.MISSION


Message = (RequestList | Count | WritePartialList | ItemRequest | Item | Ack | ClearAll
           | SetCurrent | Current | StatusText | Garbled)
