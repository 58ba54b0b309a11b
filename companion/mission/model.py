"""The mission model: exactly what MAVLink ``MISSION_ITEM_INT`` carries, nothing more or less.

A :class:`MissionItem` holds the wire fields of ``MISSION_ITEM_INT`` (mavlink.io, common.xml
message 73): params and ``z`` are float32 values (stored as the Python float the float32 is
exactly equal to), ``x``/``y`` are int32 (latitude/longitude in 1e-7 degrees for global frames,
metres × 1e4 for local frames, the raw param5/param6 for ``MAV_FRAME_MISSION``). Equality is
bitwise on the float32 fields except that every NaN (``"unchanged"`` in many commands) is
alike, whatever its payload.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field, replace
from enum import IntEnum
from typing import Any


class MissionType(IntEnum):
    """``MAV_MISSION_TYPE``: which of the vehicle's three lists a transfer is about."""

    MISSION = 0
    FENCE = 1
    RALLY = 2


class Frame(IntEnum):
    """``MAV_FRAME`` values a mission item can use."""

    GLOBAL = 0
    LOCAL_NED = 1
    MISSION = 2
    GLOBAL_RELATIVE_ALT = 3
    LOCAL_ENU = 4
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6
    LOCAL_OFFSET_NED = 7
    BODY_NED = 8
    BODY_OFFSET_NED = 9
    GLOBAL_TERRAIN_ALT = 10
    GLOBAL_TERRAIN_ALT_INT = 11
    BODY_FRD = 12
    LOCAL_FRD = 20
    LOCAL_FLU = 21


#: Frames whose x/y are latitude/longitude (1e-7 degrees in ``MISSION_ITEM_INT``).
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
#: Frames whose x/y are local positions (metres × 1e4 in ``MISSION_ITEM_INT``).
LOCAL_FRAMES = frozenset({1, 4, 7, 8, 9, 12, 20, 21})
#: Terrain-relative frames: the planner keeps their items as they are.
TERRAIN_FRAMES = frozenset({10, 11})


class Cmd(IntEnum):
    """``MAV_CMD`` numbers this package gives meaning to (common.xml)."""

    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_LOITER_TURNS = 18
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    NAV_CONTINUE_AND_CHANGE_ALT = 30
    NAV_LOITER_TO_ALT = 31
    NAV_SPLINE_WAYPOINT = 82
    NAV_VTOL_TAKEOFF = 84
    NAV_VTOL_LAND = 85
    NAV_DELAY = 93
    CONDITION_DELAY = 112
    CONDITION_CHANGE_ALT = 113
    CONDITION_DISTANCE = 114
    CONDITION_YAW = 115
    DO_SET_MODE = 176
    DO_JUMP = 177
    DO_CHANGE_SPEED = 178
    DO_SET_HOME = 179
    DO_SET_SERVO = 183
    DO_LAND_START = 189
    DO_SET_ROI_LOCATION = 195
    DO_DIGICAM_CONTROL = 203
    DO_MOUNT_CONTROL = 205
    DO_SET_CAM_TRIGG_DIST = 206
    DO_FENCE_ENABLE = 207
    DO_SET_MISSION_CURRENT = 224
    DO_AUTOTUNE_ENABLE = 212
    DO_VTOL_TRANSITION = 3000
    IMAGE_START_CAPTURE = 2000
    IMAGE_STOP_CAPTURE = 2001
    FENCE_POLYGON_VERTEX_INCLUSION = 5001
    FENCE_POLYGON_VERTEX_EXCLUSION = 5002
    FENCE_CIRCLE_INCLUSION = 5003
    FENCE_CIRCLE_EXCLUSION = 5004
    RALLY_POINT = 5100


def is_nav_command(command: int) -> bool:
    """NAV commands (a place to go) are numbered below ``MAV_CMD_NAV_LAST`` (95) in common.xml;
    DO_* and CONDITION_* commands run at a point of the flight instead."""
    return command < 95


def f32(value: float) -> float:
    """``value`` rounded to the nearest float32, as a Python float (NaN and ±inf kept)."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


def xy_decimals(frame: int) -> int:
    """Decimal places between the float ``MISSION_ITEM`` x/y and the int32 of ``_INT``.

    7 for global frames (1e-7 degrees), 4 for local frames (1e-4 m), 0 otherwise (the raw
    param5/param6), following the field docs of ``MISSION_ITEM_INT``.
    """
    if frame in GLOBAL_FRAMES:
        return 7
    if frame in LOCAL_FRAMES:
        return 4
    return 0


_I32 = (-(2**31), 2**31 - 1)
_WIRE = struct.Struct("<HBHBBffffiifB")


@dataclass(frozen=True, slots=True, eq=False)
class MissionItem:
    """One ``MISSION_ITEM_INT``. Params and ``z`` are rounded to float32 on construction."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = MissionType.MISSION

    def __post_init__(self) -> None:
        for name, lo, hi in (("seq", 0, 65535), ("frame", 0, 255), ("command", 0, 65535),
                             ("current", 0, 255), ("autocontinue", 0, 255),
                             ("x", *_I32), ("y", *_I32), ("mission_type", 0, 255)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise ValueError(f"mission item {name} must be an integer in [{lo}, {hi}], "
                                 f"got {v!r}")
            object.__setattr__(self, name, int(v))
        for name in ("param1", "param2", "param3", "param4", "z"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"mission item {name} must be a number, got {v!r}")
            try:
                object.__setattr__(self, name, f32(float(v)))
            except OverflowError:
                raise ValueError(f"mission item {name} {v!r} does not fit a float32") from None
        if self.frame in GLOBAL_FRAMES and self.command in _POSITIONAL:
            if not -900_000_000 <= self.x <= 900_000_000:
                raise ValueError(f"latitude {self.x / 1e7} deg out of range")
            if not -1_800_000_000 <= self.y <= 1_800_000_000:
                raise ValueError(f"longitude {self.y / 1e7} deg out of range")

    @property
    def params(self) -> tuple[float, float, float, float]:
        return (self.param1, self.param2, self.param3, self.param4)

    def wire_bytes(self) -> bytes:
        """The fields packed as little-endian wire types (the basis of equality)."""
        return _WIRE.pack(self.seq, self.frame, self.command, self.current, self.autocontinue,
                          self.param1, self.param2, self.param3, self.param4, self.x, self.y,
                          self.z, self.mission_type)

    def _key(self) -> tuple[Any, ...]:
        return tuple(_bits(getattr(self, n)) for n in FIELDS)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MissionItem):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def with_seq(self, seq: int) -> MissionItem:
        return replace(self, seq=seq)

    def diff(self, other: MissionItem) -> list[str]:
        """Names and values of the fields that differ, as ``"param2 40.0 != 40.5"``."""
        return [f"{n} {getattr(self, n)!r} != {getattr(other, n)!r}" for n in FIELDS
                if _differs(getattr(self, n), getattr(other, n))]

    # --- pymavlink ---------------------------------------------------------------------------
    def to_int_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for pymavlink's ``MAVLink_mission_item_int_message`` (no targets)."""
        return {n: getattr(self, n) for n in FIELDS}

    @classmethod
    def from_int_message(cls, msg: Any) -> MissionItem:
        """From a pymavlink ``MISSION_ITEM_INT`` (or anything with its attributes)."""
        return cls(**{n: getattr(msg, n) for n in FIELDS})

    @classmethod
    def from_float_message(cls, msg: Any) -> MissionItem:
        """From a float ``MISSION_ITEM``: x/y scaled by :func:`xy_decimals` and rounded."""
        scale = 10 ** xy_decimals(msg.frame)
        kw = {n: getattr(msg, n) for n in FIELDS}
        for n in ("x", "y"):
            v = float(kw[n])
            if not math.isfinite(v):
                raise ValueError(f"MISSION_ITEM {n} is not finite: {v}")
            kw[n] = round(v * scale)
        return cls(**kw)

    def to_float_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for a float ``MISSION_ITEM`` (x/y unscaled; may lose precision)."""
        scale = 10 ** xy_decimals(self.frame)
        kw = self.to_int_kwargs()
        kw["x"] = self.x / scale
        kw["y"] = self.y / scale
        return kw


FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3",
          "param4", "x", "y", "z", "mission_type")


def _bits(v: float) -> Any:
    """What equality compares: a float's float32 bits (every NaN alike, -0.0 apart from 0.0)."""
    if isinstance(v, float):
        return b"nan" if math.isnan(v) else struct.pack("<f", v)
    return v


def _differs(a: float, b: float) -> bool:
    return _bits(a) != _bits(b)


#: Commands whose x/y are a position when in a global frame (NAV commands, ROI, rally, fence).
_POSITIONAL = frozenset(c for c in range(95)) | {Cmd.DO_SET_ROI_LOCATION, Cmd.DO_SET_HOME,
                                                 5001, 5002, 5003, 5004, 5100}


@dataclass(frozen=True, slots=True)
class Mission:
    """The items of one ``mission_type``, numbered 0..n-1 in order.

    On ArduPilot item 0 of the ``MISSION`` list is home (see docs/autopilots.md).
    """

    items: tuple[MissionItem, ...] = ()
    mission_type: MissionType = MissionType.MISSION

    def __post_init__(self) -> None:
        object.__setattr__(self, "items", tuple(self.items))
        object.__setattr__(self, "mission_type", MissionType(self.mission_type))
        for i, it in enumerate(self.items):
            if it.seq != i:
                raise ValueError(f"{self.mission_type.name.lower()} item {i} has seq {it.seq}")
            if it.mission_type != self.mission_type:
                raise ValueError(f"{self.mission_type.name.lower()} item {i} has mission_type "
                                 f"{it.mission_type}")

    @classmethod
    def of(cls, items: Iterable[MissionItem],
           mission_type: MissionType = MissionType.MISSION) -> Mission:
        """Numbered afresh: item i gets seq i and this ``mission_type``."""
        return cls(tuple(replace(it, seq=i, mission_type=int(mission_type))
                         for i, it in enumerate(items)), mission_type)

    def __len__(self) -> int:
        return len(self.items)

    def __iter__(self) -> Iterator[MissionItem]:
        return iter(self.items)

    def __getitem__(self, i: int) -> MissionItem:
        return self.items[i]


@dataclass(frozen=True, slots=True)
class MissionSet:
    """Everything a vehicle stores: the mission, the geofence and the rally points."""

    mission: Mission = field(default_factory=Mission)
    fence: Mission = field(default_factory=lambda: Mission(mission_type=MissionType.FENCE))
    rally: Mission = field(default_factory=lambda: Mission(mission_type=MissionType.RALLY))

    def __post_init__(self) -> None:
        for name, t in (("mission", MissionType.MISSION), ("fence", MissionType.FENCE),
                        ("rally", MissionType.RALLY)):
            if getattr(self, name).mission_type != t:
                raise ValueError(f"MissionSet.{name} must have mission_type {t.name}")

    def by_type(self, mission_type: MissionType) -> Mission:
        return (self.mission, self.fence, self.rally)[MissionType(mission_type)]

    def lists(self) -> tuple[Mission, Mission, Mission]:
        return (self.mission, self.fence, self.rally)
