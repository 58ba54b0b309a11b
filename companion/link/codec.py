"""Mission-protocol messages (:mod:`companion.mission.messages`) to pymavlink and back."""

from __future__ import annotations

from typing import Any

from pymavlink import mavutil  # companion/__init__.py has set MAVLINK20 by now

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
    StatusText,
    WritePartialList,
)
from companion.mission.model import MissionItem, MissionType

mavlink = mavutil.mavlink
if mavlink.WIRE_PROTOCOL_VERSION != "2.0":
    raise ImportError("pymavlink was imported before companion and speaks MAVLink 1; "
                      "set MAVLINK20=1 in the environment")


def encode(mav: Any, msg: Message, target: tuple[int, int]) -> Any:
    """The pymavlink message for ``msg`` addressed to ``target`` (system, component)."""
    ts, tc = target
    if isinstance(msg, Item):
        if msg.int_form:
            return mav.mission_item_int_encode(ts, tc, **msg.item.to_int_kwargs())
        return mav.mission_item_encode(ts, tc, **msg.item.to_float_kwargs())
    if isinstance(msg, ItemRequest):
        f = mav.mission_request_int_encode if msg.int_form else mav.mission_request_encode
        return f(ts, tc, msg.seq, msg.mission_type)
    if isinstance(msg, Count):
        return mav.mission_count_encode(ts, tc, msg.count, msg.mission_type)
    if isinstance(msg, RequestList):
        return mav.mission_request_list_encode(ts, tc, msg.mission_type)
    if isinstance(msg, Ack):
        return mav.mission_ack_encode(ts, tc, int(msg.result), msg.mission_type)
    if isinstance(msg, ClearAll):
        return mav.mission_clear_all_encode(ts, tc, msg.mission_type)
    if isinstance(msg, WritePartialList):
        return mav.mission_write_partial_list_encode(ts, tc, msg.start, msg.end,
                                                     msg.mission_type)
    if isinstance(msg, SetCurrent):
        return mav.mission_set_current_encode(ts, tc, msg.seq)
    if isinstance(msg, Current):
        return mav.mission_current_encode(msg.seq, msg.total)
    if isinstance(msg, StatusText):
        return mav.statustext_encode(msg.severity, msg.text.encode()[:50])
    raise TypeError(f"cannot encode {msg!r}")


def _mt(m: Any) -> MissionType:
    try:
        return MissionType(getattr(m, "mission_type", 0))
    except ValueError:
        return MissionType.MISSION  # MAV_MISSION_TYPE_ALL and unknown: treated as mission


def decode(m: Any) -> Message | None:
    """The mission-protocol message in a received pymavlink message, or ``None``; an item
    whose values no mission item can have is :class:`Garbled` (never an exception)."""
    t = m.get_type()
    if t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
        try:
            if t == "MISSION_ITEM_INT":
                return Item(MissionItem.from_int_message(m))
            return Item(MissionItem.from_float_message(m), int_form=False)
        except ValueError as e:
            return Garbled(f"{t} {getattr(m, 'seq', '?')}: {e}", getattr(m, "seq", 0),
                           getattr(m, "mission_type", 0))
    if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
        return ItemRequest(m.seq, _mt(m), int_form=t == "MISSION_REQUEST_INT")
    if t == "MISSION_COUNT":
        return Count(m.count, _mt(m))
    if t == "MISSION_ACK":
        try:
            return Ack(MissionResult(m.type), _mt(m))
        except ValueError:
            return Ack(MissionResult.ERROR, _mt(m))
    if t == "MISSION_REQUEST_LIST":
        return RequestList(_mt(m))
    if t == "MISSION_CLEAR_ALL":
        return ClearAll(_mt(m))
    if t == "MISSION_WRITE_PARTIAL_LIST":
        return WritePartialList(m.start_index, m.end_index, _mt(m))
    if t == "MISSION_SET_CURRENT":
        return SetCurrent(m.seq)
    if t == "MISSION_CURRENT":
        return Current(m.seq, getattr(m, "total", 0))
    if t == "STATUSTEXT":
        return StatusText(m.text, m.severity)
    return None


#: What a link itself reads: the vehicle's heartbeat, parameters, texts, the mission protocol.
LINK_MESSAGES = frozenset({
    "HEARTBEAT", "PARAM_VALUE", "STATUSTEXT", "COMMAND_ACK", "MISSION_ITEM", "MISSION_ITEM_INT",
    "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_COUNT", "MISSION_ACK",
    "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL", "MISSION_WRITE_PARTIAL_LIST",
    "MISSION_SET_CURRENT", "MISSION_CURRENT", "MISSION_ITEM_REACHED"})


#: What a link's parser returns for a frame it does not decode (:func:`decode_only`).
NOT_DECODED = mavlink.MAVLink_bad_data(bytearray(), "not decoded: not read by this link")


def decode_only(mav: Any, names: frozenset[str]) -> None:
    """Make ``mav`` (a pymavlink ``MAVLink`` object) decode only the messages ``names``: any
    other frame is dropped before its CRC, signature and fields are looked at, as one shared
    ``BAD_DATA`` message (which pymavlink's bookkeeping posts once and then skips). Telemetry
    a daemon does not read (ATTITUDE, VFR_HUD at 50 Hz) then costs a few index operations
    instead of a full decode."""
    wanted = frozenset(getattr(mavlink, f"MAVLINK_MSG_ID_{n}") for n in names)
    # pymavlink's own decoder, also when this is called again with other names
    decode = getattr(mav, "_decode_all", mav.decode)
    mav._decode_all = decode
    dropped = NOT_DECODED

    def decode_wanted(msgbuf: bytearray) -> Any:
        if msgbuf[0] == mavlink.PROTOCOL_MARKER_V2:
            msgid = msgbuf[7] | msgbuf[8] << 8 | msgbuf[9] << 16
        else:
            msgid = msgbuf[5]
        return decode(msgbuf) if msgid in wanted else dropped

    mav.decode = decode_wanted
