"""ArduPilot's storage rules against the real autopilot: ``tests/data/ardupilot-storage.json``
holds 130 items uploaded to ArduPlane V4.7.0-dev SITL (default parameters) as
``MISSION_ITEM_INT`` (a mission ``[home, item]``, a fence or rally list ``[item]``) and
downloaded again with ``MISSION_REQUEST_INT``. Every row must come out of the model bit for
bit (float32), every refusal with the same ``MISSION_ACK`` type; the property tests pin the rules
the rows sample (a wrong rule fails them)."""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.autopilot.storage import (
    Refusal,
    ardupilot_kept,
    ardupilot_stored_form,
    ardupilot_stored_list,
    ardupilot_upload_form,
    c_integer,
    stored_z,
)
from companion.mission.messages import MissionResult
from companion.mission.model import Cmd, Frame, Mission, MissionItem, MissionType, f32

DATA = json.loads((Path(__file__).parent / "data" / "ardupilot-storage.json").read_text())
ROWS = DATA["rows"]
#: The home the vehicle reports as item 0 (its own; whatever is uploaded there is ignored).
HOME = MissionItem(0, Frame.GLOBAL, Cmd.NAV_WAYPOINT, x=-353632621, y=1491652374, z=584.19)
altitudes = st.floats(-82999.0, 82999.0, allow_nan=False, width=32)


def _number(v: float | None) -> float:
    return math.nan if v is None else float(v)


def _item(fields: dict, seq: int) -> MissionItem:
    return MissionItem(seq, fields["frame"], fields["command"], fields.get("current", 0),
                       fields.get("autocontinue", 1),
                       *(_number(fields[f"param{k}"]) for k in range(1, 5)), x=fields["x"],
                       y=fields["y"], z=_number(fields["z"]), mission_type=fields["mission_type"])


def _upload(row: dict) -> tuple[Mission | Refusal, int]:
    """The row's upload through the model, and the seq of its item."""
    mission_type = MissionType(row["sent"]["mission_type"])
    if mission_type == MissionType.MISSION:
        return ardupilot_stored_list(Mission((HOME, _item(row["sent"], 1))), HOME), 1
    return ardupilot_stored_list(Mission((_item(row["sent"], 0),), mission_type)), 0


def _f32_bits(v: float) -> bytes:
    return struct.pack("<f", v)


def test_the_data_is_what_the_tests_assume() -> None:
    assert len(ROWS) == 130
    assert {r["ack"] for r in ROWS} == {0, 1, 3}
    assert "ArduPlane V4.7.0-dev" in DATA["autopilot"]


@pytest.mark.parametrize("row", ROWS, ids=[f"{i}:{r['name']}" for i, r in enumerate(ROWS)])
def test_every_row_is_reproduced(row: dict) -> None:
    got, seq = _upload(row)
    if row["ack"] != MissionResult.ACCEPTED:
        assert isinstance(got, Refusal), f"the real autopilot refused it with {row['ack']}"
        assert got.result == row["ack"] and got.seq == seq
        assert got.command == row["sent"]["command"]
        return
    assert not isinstance(got, Refusal), str(got)
    want = row["stored"]
    stored = got[seq]
    for name in ("frame", "command", "current", "autocontinue", "x", "y", "mission_type"):
        assert getattr(stored, name) == want[name], name
    for name in ("param1", "param2", "param3", "param4", "z"):
        # float32 bits: the JSON value is the float32 the real autopilot sent, exactly
        assert _f32_bits(getattr(stored, name)) == _f32_bits(_number(want[name])), name


@pytest.mark.parametrize("row", [r for r in ROWS if r["ack"] == 0],
                         ids=[r["name"] for r in ROWS if r["ack"] == 0])
def test_a_download_uploaded_in_upload_form_is_kept_exactly(row: dict) -> None:
    """What a backup restore relies on: every stored row, uploaded again in
    :func:`ardupilot_upload_form`, comes back bit for bit."""
    seq = 1 if row["stored"]["mission_type"] == MissionType.MISSION else 0
    stored = _item(row["stored"], seq)
    assert ardupilot_stored_form(ardupilot_upload_form(stored)) == stored


@given(altitudes)
def test_every_kept_altitude_has_an_upload_form(z: float) -> None:
    kept = stored_z(z)
    item = ardupilot_upload_form(_wp(kept))
    assert ardupilot_stored_form(item).z == kept and abs(item.z - kept) < 0.006 + 1e-6 * abs(z)


def test_home_is_the_vehicles_own_whatever_is_uploaded_there() -> None:
    sent = MissionItem(0, Frame.GLOBAL_RELATIVE_ALT_INT, Cmd.NAV_TAKEOFF, param1=12.0, x=1,
                       y=2, z=30.0)
    got = ardupilot_stored_list(Mission((sent,)), HOME)
    assert got[0] == MissionItem(0, 0, Cmd.NAV_WAYPOINT, x=HOME.x, y=HOME.y,
                                 z=stored_z(HOME.z))


def test_a_refused_item_zero_refuses_the_upload() -> None:
    got = ardupilot_stored_list(Mission((MissionItem(0, 0, 9999),)), HOME)
    assert isinstance(got, Refusal) and got.result == MissionResult.UNSUPPORTED


@pytest.mark.parametrize("target, ok", [(0, False), (1, True), (2, True), (3, False)])
def test_do_jump_must_land_inside_the_mission(target: int, ok: bool) -> None:
    wp = MissionItem(1, Frame.GLOBAL_RELATIVE_ALT_INT, Cmd.NAV_WAYPOINT, x=HOME.x, y=HOME.y,
                     z=50.0)
    jump = MissionItem(2, 0, Cmd.DO_JUMP, param1=float(target), param2=1.0)
    got = ardupilot_stored_list(Mission((HOME, wp, jump)), HOME)
    assert isinstance(got, Refusal) is not ok
    if not ok:
        assert got.result == MissionResult.ERROR and got.seq == 2


def test_a_whole_polygon_fence_is_stored_and_a_short_one_refused() -> None:
    def vertex(seq: int, count: float) -> MissionItem:
        return MissionItem(seq, Frame.GLOBAL_INT, Cmd.FENCE_POLYGON_VERTEX_INCLUSION,
                           param1=count, x=HOME.x + 1000 * seq, y=HOME.y + 700 * (seq % 2),
                           mission_type=MissionType.FENCE)

    good = ardupilot_stored_list(Mission(tuple(vertex(i, 3.7) for i in range(3)),
                                         MissionType.FENCE))
    assert not isinstance(good, Refusal)
    assert [(it.frame, it.param1, it.autocontinue) for it in good] == [(0, 3.0, 0)] * 3
    short = ardupilot_stored_list(Mission(tuple(vertex(i, 4.0) for i in range(3)),
                                          MissionType.FENCE))
    assert isinstance(short, Refusal) and short.result == MissionResult.ERROR


# --- the rules, as properties ----------------------------------------------------------------


def _wp(z: float = 50.0, frame: int = Frame.GLOBAL_RELATIVE_ALT_INT, **params: float
        ) -> MissionItem:
    return MissionItem(1, frame, Cmd.NAV_WAYPOINT, x=HOME.x, y=HOME.y, z=z, **params)


@given(altitudes)
def test_altitude_is_whole_centimetres_truncated_toward_zero(z: float) -> None:
    got = stored_z(z)
    # what the vehicle holds: an int32 count of centimetres, read back as float32(cm) * 0.01f
    near = round(got * 100)
    held = [cm for cm in range(near - 3, near + 4) if f32(cm * f32(0.01)) == got]
    tol = 1e-3 * max(1.0, abs(z))  # the float32 product's rounding
    assert any(abs(cm) <= abs(z * 100) + tol  # truncated toward zero, never rounded up,
               and abs(z * 100) - abs(cm) < 1 + tol  # by less than a centimetre
               and (cm == 0 or (cm > 0) == (z > 0)) for cm in held), (got, held)
    assert ardupilot_stored_form(_wp(z)).z == got


@given(altitudes)
def test_uploading_a_stored_altitude_again_loses_at_most_one_more_centimetre(z: float) -> None:
    once = stored_z(z)
    twice = stored_z(once)
    assert 0 <= round(abs(once) * 100) - round(abs(twice) * 100) <= 1


@given(altitudes, st.integers(0, 255))
def test_kept_items_are_stored_as_they_are(z: float, radius: int) -> None:
    """What the planner is given (``ardupilot_kept``) is exactly what the vehicle then holds
    (uploaded in its upload form): whole centimetres, truncated; whole metres."""
    kept = ardupilot_kept(_wp(z, param2=radius + 0.9))
    stored = ardupilot_stored_form(ardupilot_upload_form(kept))
    assert not isinstance(stored, Refusal)
    assert stored.params == kept.params == (0.0, float(radius), 0.0, 0.0)
    assert stored.z == kept.z == stored_z(z)
    assert stored.frame == Frame.GLOBAL_RELATIVE_ALT and kept.frame == Frame.GLOBAL_RELATIVE_ALT_INT


@given(st.integers(-70000, 70000))
def test_waypoint_radii_are_uint16_then_at_most_255(n: int) -> None:
    got = ardupilot_stored_form(_wp(param2=n + 0.5 * (n >= 0), param3=float(n)))
    assert got.param2 == got.param3 == float(min(255, n % 65536))


@given(st.integers(-100000, 100000), st.floats(0.0, 0.984375, width=32))
def test_byte_fields_wrap_as_uint8_and_int8(n: int, fraction: float) -> None:
    """DO_SET_RELAY's relay number is a uint8, CONDITION_YAW's direction an int8: truncated
    toward zero, then the low byte (300 → 44, −3 → 253; as int8 200 → −56)."""
    v = n + math.copysign(fraction, n) if n else fraction
    relay = ardupilot_stored_form(MissionItem(1, 0, 181, param1=v, param2=1.0))
    assert relay.param1 == n % 256 and relay.param2 == 1.0
    yaw = ardupilot_stored_form(MissionItem(1, 0, Cmd.CONDITION_YAW, param1=90.5, param3=v))
    assert yaw.param3 == (n + 128) % 256 - 128 and yaw.param1 == 90.5


@given(st.floats(0.0, 1.0, exclude_min=True, exclude_max=True, width=32))
def test_fractional_loiter_turns_are_kept_in_256ths(turns: float) -> None:
    item = MissionItem(1, Frame.GLOBAL_RELATIVE_ALT_INT, Cmd.NAV_LOITER_TURNS, param1=turns,
                       param3=60.0, x=HOME.x, y=HOME.y, z=50.0)
    assert ardupilot_stored_form(item).param1 == math.floor(turns * 256) / 256


@given(st.floats(1.0, 400.0, width=32), st.floats(-2600.0, 2600.0, width=32))
def test_loiter_turns_and_radius(turns: float, radius: float) -> None:
    item = MissionItem(1, Frame.GLOBAL_RELATIVE_ALT_INT, Cmd.NAV_LOITER_TURNS, param1=turns,
                       param3=radius, x=HOME.x, y=HOME.y, z=50.0)
    got = ardupilot_stored_form(item)
    assert got.param1 == min(255, math.floor(turns))
    a = abs(radius)
    want = math.floor(a) if a <= 255 else min(255, math.floor(a * 0.1)) * 10
    assert got.param3 == (-want if radius < 0 else want)


@pytest.mark.parametrize("value, bits, signed, want", [
    (-3.0, 16, False, 65533), (70000.0, 16, False, 4464), (300.0, 8, False, 44),
    (-129.0, 8, True, 127), (255.9, 8, True, -1), (math.nan, 16, False, 0),
    (3e9, 32, False, 3000000000), (3e9, 32, True, -2**31), (-0.6, 16, False, 0)])
def test_c_conversions_wrap_as_on_x86_64(value: float, bits: int, signed: bool,
                                          want: int) -> None:
    """Checked against g++ -O2 on x86-64 (the SITL's compiler and target)."""
    assert c_integer(value, bits, signed) == want


@pytest.mark.parametrize("command", [Cmd.NAV_SPLINE_WAYPOINT, Cmd.CONDITION_CHANGE_ALT, 36,
                                     176, 9999])
def test_plane_refuses_what_it_has_no_use_for(command: int) -> None:
    got = ardupilot_stored_form(MissionItem(1, Frame.GLOBAL_RELATIVE_ALT_INT, command,
                                            x=HOME.x, y=HOME.y, z=50.0))
    assert isinstance(got, Refusal) and got.result == MissionResult.UNSUPPORTED
    assert "item 1" in str(got) and "UNSUPPORTED" in str(got)


def test_nan_or_infinite_params_are_refused_by_number() -> None:
    got = ardupilot_stored_form(_wp(param2=math.nan))
    assert isinstance(got, Refusal) and got.result == MissionResult.INVALID_PARAM2
    got = ardupilot_stored_form(_wp(param4=math.inf))
    assert isinstance(got, Refusal) and got.result == MissionResult.INVALID_PARAM4
    assert not isinstance(ardupilot_stored_form(_wp(param4=math.nan)), Refusal)


def test_unsupported_frame_and_altitude_limit() -> None:
    assert ardupilot_stored_form(_wp(frame=Frame.LOCAL_NED)).result == \
        MissionResult.UNSUPPORTED_FRAME
    assert ardupilot_stored_form(_wp(z=83000.0)).result == MissionResult.INVALID_PARAM7
