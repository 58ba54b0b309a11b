"""The mission model is the wire: pymavlink MISSION_ITEM_INT round trips are lossless."""

import math
import os

os.environ.setdefault("MAVLINK20", "1")

import pytest  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from companion.mission.model import (  # noqa: E402
    Mission,
    MissionItem,
    MissionSet,
    MissionType,
    f32,
)

f32s = st.floats(width=32, allow_nan=True, allow_infinity=False)
items = st.builds(
    MissionItem, seq=st.integers(0, 65535), frame=st.sampled_from([0, 2, 3, 5, 6, 10, 11]),
    command=st.sampled_from([16, 22, 177, 178, 189, 206, 21]), current=st.integers(0, 1),
    autocontinue=st.integers(0, 1), param1=f32s, param2=f32s, param3=f32s, param4=f32s,
    x=st.integers(-900_000_000, 900_000_000), y=st.integers(-1_800_000_000, 1_800_000_000),
    z=f32s, mission_type=st.sampled_from([0, 1, 2]))


@settings(max_examples=200, deadline=None)
@given(items)
def test_mission_item_int_wire_round_trip(item: MissionItem) -> None:
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    buf = mavlink2.MAVLink_mission_item_int_message(1, 1, **item.to_int_kwargs()).pack(mav)
    decoded = mavlink2.MAVLink(None).parse_char(bytearray(buf))
    back = MissionItem.from_int_message(decoded)
    assert back == item
    assert back.wire_bytes() == item.wire_bytes()


@settings(max_examples=100, deadline=None)
@given(st.integers(-900_000_000, 900_000_000), st.integers(-1_800_000_000, 1_800_000_000))
def test_float_mission_item_scales_local_and_global_frames(lat: int, lon: int) -> None:
    item = MissionItem(0, 3, 16, x=lat, y=lon)
    kw = item.to_float_kwargs()
    # a float64 MISSION_ITEM would carry 1e-7 degrees exactly; float32 on the wire would not.
    assert MissionItem.from_float_message(type("M", (), kw)) == item
    local = MissionItem(0, 1, 16, x=lat, y=lon)
    assert local.to_float_kwargs()["x"] == pytest.approx(lat / 1e4)


def test_nan_params_compare_equal_and_floats_are_float32() -> None:
    a = MissionItem(1, 3, 16, param4=math.nan, param2=0.1)
    b = MissionItem(1, 3, 16, param4=float("nan"), param2=f32(0.1))
    assert a == b and hash(a) == hash(b)
    assert a.param2 == f32(0.1) != 0.1
    assert a.diff(MissionItem(1, 3, 16, param4=1.0, param2=0.1)) == ["param4 nan != 1.0"]


@pytest.mark.parametrize("kw", [{"seq": -1}, {"frame": 256}, {"x": 2**31}, {"param1": "1"},
                                {"z": 1e39}, {"command": True}, {"x": 900_000_001}])
def test_bad_fields_are_refused(kw: dict) -> None:
    fields = {"seq": 0, "frame": 3, "command": 16, **kw}
    with pytest.raises(ValueError):
        MissionItem(**fields)


def test_mission_numbering_and_types() -> None:
    m = Mission.of([MissionItem(7, 3, 16), MissionItem(9, 3, 16)], MissionType.RALLY)
    assert [it.seq for it in m] == [0, 1] and all(it.mission_type == 2 for it in m)
    with pytest.raises(ValueError):
        Mission((MissionItem(1, 3, 16),))
    with pytest.raises(ValueError):
        MissionSet(fence=Mission())
    assert MissionSet().by_type(MissionType.FENCE).mission_type == MissionType.FENCE
