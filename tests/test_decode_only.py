"""``codec.decode_only``: a link decodes only the messages it reads; other frames are dropped
before their fields are unpacked (the daemon's idle CPU with 50 Hz telemetry)."""

from __future__ import annotations

from companion.link import codec

mavlink = codec.mavlink


def frames(version: int = 2) -> bytes:
    tx = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    if version == 1:
        tx.WIRE_PROTOCOL_VERSION = "1.0"
    out = b""
    out += tx.attitude_encode(1, 0.1, 0.2, 0.3, 0, 0, 0).pack(tx)
    out += tx.heartbeat_encode(1, 3, 128, 10, 4).pack(tx)
    out += tx.vfr_hud_encode(22.0, 21.0, 90, 50, 100.0, 0.5).pack(tx)
    out += tx.mission_current_encode(7, 12).pack(tx)
    return out


def parsed(data: bytes, names: frozenset[str] | None) -> list:
    rx = mavlink.MAVLink(None)
    if names is not None:
        codec.decode_only(rx, names)
    out = []
    m = rx.parse_char(data)
    while m is not None:
        out.append(m)
        m = rx.parse_char(b"")
    return out


def test_only_the_named_messages_are_decoded_the_rest_dropped_in_order() -> None:
    every = parsed(frames(), None)
    assert [m.get_type() for m in every] == ["ATTITUDE", "HEARTBEAT", "VFR_HUD",
                                             "MISSION_CURRENT"]
    some = parsed(frames(), frozenset({"HEARTBEAT", "MISSION_CURRENT"}))
    assert [m.get_type() for m in some] == ["BAD_DATA", "HEARTBEAT", "BAD_DATA",
                                            "MISSION_CURRENT"]
    assert some[1].custom_mode == 10 and some[1].base_mode == 128
    assert (some[3].seq, some[3].total) == (7, 12)
    assert some[0] is some[2]  # one shared message: pymavlink posts it once


def test_mavlink1_frames_are_told_apart_by_their_one_byte_id() -> None:
    some = parsed(frames(version=1), frozenset({"VFR_HUD"}))
    assert [m.get_type() for m in some] == ["BAD_DATA", "BAD_DATA", "VFR_HUD", "BAD_DATA"]
    assert some[2].groundspeed == 21.0
