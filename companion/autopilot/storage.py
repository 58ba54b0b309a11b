"""What a vehicle keeps of the items it stores, so that read-back can be compared exactly.

``EXACT`` vehicles (MAVSDK's server, PX4 for the fields we use) hand back what they were given.
``ARDUPILOT`` is ArduPlane as measured (``tests/data/ardupilot-storage.json``: 130 items
uploaded to ArduPlane V4.7.0-dev SITL and downloaded again) and, for the commands the data does
not cover, as its mission code converts them (AP_Mission ``mavlink_int_to_mission_cmd`` /
``mission_cmd_to_mavlink_int``, the fence and rally protocol handlers; reimplemented here, not
copied). In short (``docs/ardupilot-storage.md`` has the table):

- item 0 of the mission is home: the vehicle's own position comes back (frame 0, AMSL);
- items with a location keep x/y (1e-7°) and ``z`` in whole centimetres, computed in float32
  with truncation toward zero (``int32(float32(z) * 100.0f)``, read back as
  ``float32(cm) * 0.01f``); their frame comes back without ``_INT``; items without a location
  come back in frame 0 with x, y, z zero (unless the command keeps something there);
- every parameter is kept in the C type ArduPilot stores it in (``uint8``, ``int16``, …,
  truncated, wrapping as C on x86-64 does), or dropped (0), or set to a fixed value;
- commands it has no use for (``NAV_SPLINE_WAYPOINT`` on Plane, ``CONDITION_CHANGE_ALT``,
  unknown numbers) are refused with ``MISSION_ACK`` ``UNSUPPORTED``, infinite or NaN params with
  ``INVALID_PARAMn``, a ``DO_JUMP`` outside the mission and an incomplete fence with ``ERROR``.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import Enum

from companion.mission.messages import MissionResult
from companion.mission.model import Cmd, Mission, MissionItem, MissionType, f32


class Dialect(Enum):
    EXACT = "exact"
    ARDUPILOT = "ardupilot"


@dataclass(frozen=True, slots=True)
class Refusal:
    """An item the vehicle will not store: which, and the ``MISSION_ACK`` type it answers."""

    seq: int
    command: int
    mission_type: MissionType
    result: MissionResult
    reason: str

    def __str__(self) -> str:
        try:
            name = Cmd(self.command).name
        except ValueError:
            name = f"command {self.command}"
        return (f"{MissionType(self.mission_type).name.lower()} item {self.seq} ({name}): "
                f"ArduPlane refuses it with {self.result.name} ({self.reason})")


# --- C conversions, as ArduPilot's SITL (gcc, x86-64) performs them ------------------------
def _wrap(value: int, bits: int, signed: bool) -> int:
    value &= (1 << bits) - 1
    if signed and value >= 1 << (bits - 1):
        value -= 1 << bits
    return value


def c_integer(value: float, bits: int, signed: bool) -> int:
    """A float assigned to a C ``(u)int<bits>_t``: truncated toward zero by ``cvttss2si`` into
    32 bits (64 for ``uint32_t``), NaN and out-of-range giving the lowest value, then the low
    ``bits`` bits (so ``-3`` in a ``uint16_t`` is 65533, ``70000`` is 4464)."""
    wide = 64 if bits == 32 and not signed else 32
    limit = 2.0 ** (wide - 1)
    t = -(2 ** (wide - 1)) if math.isnan(value) or not -limit <= math.trunc(value) < limit \
        else math.trunc(value)
    return _wrap(t, bits, signed)


def _u8(v: float) -> float:
    return float(c_integer(v, 8, False))


def _i8(v: float) -> float:
    return float(c_integer(v, 8, True))


def _u16(v: float) -> float:
    return float(c_integer(v, 16, False))


def _i16(v: float) -> float:
    return float(c_integer(v, 16, True))


def _float(v: float) -> float:
    return v


def _dropped(_: float) -> float:
    return 0.0


def _bits_f32(v: float) -> int:
    return struct.unpack("<I", struct.pack("<f", v))[0]


def _f32_bits(u: int) -> float:
    return struct.unpack("<f", struct.pack("<I", u & 0xFFFFFFFF))[0]


def _float16(v: float) -> float:
    """An IEEE half as ArduPilot's ``Float16_t`` stores and reads it (AP_Common/float16.cpp)."""
    u = _bits_f32(v)
    sign = u & 0x80000000
    u ^= sign
    if u >= 0x7F800000:
        h = 0x7FFF if u > 0x7F800000 else 0x7C00
    else:
        scaled = f32(_f32_bits(u & 0xFFFFF000) * _f32_bits(15 << 23))
        h = (min((_bits_f32(scaled) - 0xFFFFF000) & 0xFFFFFFFF, 31 << 23) >> 13) & 0xFFFF
    h |= sign >> 16
    back = f32(_f32_bits((h & 0x7FFF) << 13) * _f32_bits((254 - 15) << 23))
    out = _bits_f32(back)
    if back >= _f32_bits((127 + 16) << 23):
        out |= 255 << 23
    return _f32_bits(out | (h & 0x8000) << 16)


FLT_EPSILON = 2.0 ** -23
#: ``LOCATION_ALT_MAX_M``: |z| at or above this is refused (INVALID_PARAM7).
ALT_MAX_M = 83000.0
_CM = f32(0.01)
_MAX_LAT_E7 = 900_000_000
_MAX_LON_E7 = 1_800_000_000


def stored_z(z_m: float) -> float:
    """The altitude ArduPilot keeps of ``z_m`` (float32 whole centimetres, truncated)."""
    cm = _wrap(c_integer(f32(f32(z_m) * 100.0), 32, True), 24, True)
    return f32(cm * _CM)


# --- the mission list (AP_Mission) ------------------------------------------------------------
#: Commands stored with a location (``stored_in_location``): x/y/z kept, frame de-``_INT``ed.
LOCATION_COMMANDS = frozenset({16, 17, 18, 19, 21, 22, 30, 31, 82, 84, 85, 92, 94, 179, 188,
                               189, 191, 195, 201})
#: Commands whose param4 (and for NAV_VTOL_LAND param3) may be NaN (``sanity_check_params``).
_NAN_PARAM4 = frozenset({16, 17, 21, 22, 84, 85})
_NAN_PARAM3 = frozenset({85})

_Keep = Callable[[float], float]
_NO_PARAMS = (_dropped, _dropped, _dropped, _dropped)
_P1_UINT16 = (_u16, _dropped, _dropped, _dropped)  # ArduPilot's generic 16-bit ``p1``
#: Command → how each of param1..4 is kept, for the commands whose params map one to one.
_PARAMS: dict[int, tuple[_Keep, _Keep, _Keep, _Keep]] = {
    20: _NO_PARAMS,                                 # NAV_RETURN_TO_LAUNCH
    22: _P1_UINT16,                                 # NAV_TAKEOFF: minimum pitch
    30: _P1_UINT16,                                 # NAV_CONTINUE_AND_CHANGE_ALT
    83: (_float, _float, _u8, _dropped),            # NAV_ALTITUDE_WAIT
    84: _NO_PARAMS,                                 # NAV_VTOL_TAKEOFF
    92: _P1_UINT16,                                 # NAV_GUIDED_ENABLE
    93: (_float, _i8, _i8, _i8),                    # NAV_DELAY
    112: (_float, _dropped, _dropped, _dropped),    # CONDITION_DELAY
    114: (_float, _dropped, _dropped, _dropped),    # CONDITION_DISTANCE
    115: (_float, _float, _i8, _u8),                # CONDITION_YAW
    177: (_u16, _i16, _dropped, _dropped),          # DO_JUMP
    178: (_u8, _float, _float, _dropped),           # DO_CHANGE_SPEED
    179: _P1_UINT16,                                # DO_SET_HOME
    181: (_u8, _u8, _dropped, _dropped),            # DO_SET_RELAY
    182: (_u8, _i16, _float, _dropped),             # DO_REPEAT_RELAY
    183: (_u8, _u16, _dropped, _dropped),           # DO_SET_SERVO
    184: (_u8, _u16, _i16, _float),                 # DO_REPEAT_SERVO
    188: _NO_PARAMS,                                # DO_RETURN_PATH_START
    189: _NO_PARAMS,                                # DO_LAND_START
    191: _NO_PARAMS,                                # DO_GO_AROUND
    193: _P1_UINT16,                                # DO_PAUSE_CONTINUE
    194: _P1_UINT16,                                # DO_SET_REVERSE
    195: _P1_UINT16,                                # DO_SET_ROI_LOCATION: gimbal id
    197: _P1_UINT16,                                # DO_SET_ROI_NONE: gimbal id
    201: _P1_UINT16,                                # DO_SET_ROI
    206: (_float, _dropped, _u8, _dropped),         # DO_SET_CAM_TRIGG_DIST
    207: _P1_UINT16,                                # DO_FENCE_ENABLE
    208: _P1_UINT16,                                # DO_PARACHUTE
    210: _P1_UINT16,                                # DO_INVERTED_FLIGHT
    211: (_u8, _u8, _dropped, _dropped),            # DO_GRIPPER
    212: _P1_UINT16,                                # DO_AUTOTUNE_ENABLE
    213: (_float, _float, _u8, _dropped),           # NAV_SET_YAW_SPEED
    215: _P1_UINT16,                                # DO_SET_RESUME_REPEAT_DIST
    216: _P1_UINT16,                                # DO_SPRAYER
    217: (_u16, _float, _float, _float),            # DO_SEND_SCRIPT_MESSAGE
    218: (_u16, _u8, _dropped, _dropped),           # DO_AUX_FUNCTION
    222: (_u16, _float, _float, _float),            # DO_GUIDED_LIMITS
    531: (_u8, _float, _dropped, _dropped),         # SET_CAMERA_ZOOM
    532: (_u8, _float, _dropped, _dropped),         # SET_CAMERA_FOCUS
    534: (_u8, _u8, _u8, _dropped),                 # SET_CAMERA_SOURCE
    600: _P1_UINT16,                                # JUMP_TAG
    601: (_u16, _i16, _dropped, _dropped),          # DO_JUMP_TAG
    2000: (_u8, _float, _u16, _u16),                # IMAGE_START_CAPTURE
    2001: _P1_UINT16,                               # IMAGE_STOP_CAPTURE
    2500: (_u8, _dropped, _dropped, _dropped),      # VIDEO_START_CAPTURE
    2501: (_u8, _dropped, _dropped, _dropped),      # VIDEO_STOP_CAPTURE
    3000: (_u8, _dropped, _dropped, _dropped),      # DO_VTOL_TRANSITION
    42600: (_u8, _u8, _float, _float),              # DO_WINCH
}

_Params = tuple[float, float, float, float]
#: (params, x, y, z) of an item without a location, as read back.
_Stored = tuple[_Params, int, int, float]


def _loiter_turns(p1: float, p3: float, p4: float) -> _Params:
    """Turns below 1 in 1/256 (truncated), else whole turns up to 255; the radius in whole
    metres up to 255, above that in tens (up to 2550); the sign of param3 is the direction."""
    fraction = 0.0 < p1 < 1.0
    turns = c_integer(min(255.0, f32(p1 * 256.0) if fraction else p1), 16, False)
    radius = abs(p3)
    tens = radius > 255.0
    packed = turns | c_integer(min(255.0, radius * 0.1) if tens else radius, 8, False) << 8
    turns_out = float(packed & 0xFF)
    radius_out = float(packed >> 8 & 0xFF)
    if p3 < 0:
        radius_out = -radius_out
    if tens:
        radius_out = f32(radius_out * 10)
    if fraction:
        turns_out = f32(turns_out / 256.0)
    return turns_out, 0.0, radius_out, float(p4 > 0)


def _signed_radius(radius: float, ccw: bool) -> float:
    return -radius if ccw else radius


def _location_params(c: int, p: _Params) -> _Params:
    """param1..4 as read back for a command stored with a location (not a spline)."""
    p1, p2, p3, p4 = p
    if c == Cmd.NAV_WAYPOINT:  # Plane: acceptance and pass-by radius, uint16 then ≤ 255
        return (0.0, float(min(255, c_integer(p2, 16, False))),
                float(min(255, c_integer(p3, 16, False))), 0.0)
    if c == Cmd.NAV_LOITER_UNLIM:
        return 0.0, 0.0, _signed_radius(_u16(abs(p3)), p3 < 0), 0.0
    if c == Cmd.NAV_LOITER_TURNS:
        return _loiter_turns(p1, p3, p4)
    if c == Cmd.NAV_LOITER_TIME:  # whole seconds (uint16); param3 only the direction
        return _u16(p1), 0.0, -1.0 if p3 < 0 else 1.0, float(p4 > 0)
    if c == Cmd.NAV_LAND:  # abort altitude (uint16); param4 −1 only if clearly negative
        return _u16(p1), 0.0, 0.0, -1.0 if p4 <= -FLT_EPSILON else 1.0
    if c == Cmd.NAV_LOITER_TO_ALT:
        return 0.0, _signed_radius(_u16(abs(p2)), p2 < 0), 0.0, float(p4 > 0)
    if c == Cmd.NAV_VTOL_LAND:  # options: an enum (unsigned) into uint16
        return float(_wrap(c_integer(p1, 32, False), 16, False)), 0.0, 0.0, 0.0
    if c == 94:  # NAV_PAYLOAD_PLACE: max descent in whole cm
        return f32(c_integer(f32(p1 * 100), 16, False) * _CM), 0.0, 0.0, 0.0
    keep = _PARAMS[c]
    return keep[0](p1), keep[1](p2), keep[2](p3), keep[3](p4)


def _other_stored(it: MissionItem) -> _Stored | None:
    """(params, x, y, z) as read back for a command without a location (None: unknown)."""
    c = it.command
    p1, p2, p3, p4 = it.params
    if c == 202:  # DO_DIGICAM_CONFIGURE: exposure type and command id in x/y, cut-off in z
        return ((_u8(p1), _u16(p2), _u8(p3), _u16(p4)), _wrap(it.x, 8, False),
                _wrap(it.y, 8, False), it.z)
    if c == 203:  # DO_DIGICAM_CONTROL: shooting command and command id in x/y
        return (_u8(p1), _u8(p2), _i8(p3), _u8(p4)), _wrap(it.x, 8, False), \
            _wrap(it.y, 8, False), 0.0
    if c == 205:  # DO_MOUNT_CONTROL: z comes back MAV_MOUNT_MODE_MAVLINK_TARGETING
        return (p1, p2, p3, 0.0), 0, 0, 2.0
    if c == 223:  # DO_ENGINE_CONTROL: flags, height delay in whole cm, option bit 0
        cm = c_integer(f32(p3 * 100), 16, False)
        return ((float(p1 > 0), float(p2 > 0), f32(cm * _CM),
                 float(c_integer(p4, 32, False) & 1)), 0, 0, 0.0)
    if c == 1000:  # DO_GIMBAL_MANAGER_PITCHYAW: whole degrees; flags in x, gimbal id in z
        return (_i8(p1), _i16(p2), _i8(p3), _i8(p4)), _wrap(it.x, 8, False), 0, _u8(it.z)
    if c == 42702:  # NAV_SCRIPT_TIME: bytes, two half floats, x/y as int16
        return ((_u8(p1), _u8(p2), _float16(p3), _float16(p4)), _wrap(it.x, 16, True),
                _wrap(it.y, 16, True), 0.0)
    if c == 42703:  # NAV_ATTITUDE_TIME: out-of-range angles become 0, climb rate in x
        return ((_u16(min(max(p1, 0.0), 65535.0)), _i16(p2 if abs(p2) <= 180 else 0.0),
                 _i8(p3 if abs(p3) <= 90 else 0.0), _i16(p4 if -180 <= p4 <= 360 else 0.0)),
                _wrap(it.x, 16, True), 0, 0.0)
    if c in _PARAMS and c not in LOCATION_COMMANDS:
        keep = _PARAMS[c]
        return (keep[0](p1), keep[1](p2), keep[2](p3), keep[3](p4)), 0, 0, 0.0
    return None


#: Frame sent → frame read back, for items with a location (others: UNSUPPORTED_FRAME).
_LOCATION_FRAME = {0: 0, 2: 0, 5: 0, 3: 3, 6: 3, 10: 10, 11: 10}


def _mission_item(it: MissionItem) -> MissionItem | Refusal:
    c = it.command

    def refuse(result: MissionResult, reason: str) -> Refusal:
        return Refusal(it.seq, c, MissionType.MISSION, result, reason)

    for i, p in enumerate(it.params):
        nan_ok = (i == 3 and c in _NAN_PARAM4) or (i == 2 and c in _NAN_PARAM3)
        if math.isinf(p) or (math.isnan(p) and not nan_ok):
            return refuse(MissionResult(MissionResult.INVALID_PARAM1 + i), f"param{i + 1} {p}")
    if c in (0, 1):
        return refuse(MissionResult.INVALID, "commands 0 and 1 are reserved")
    if c == Cmd.NAV_SPLINE_WAYPOINT:
        return refuse(MissionResult.UNSUPPORTED, "Plane flies no splines")
    if c not in LOCATION_COMMANDS:
        other = _other_stored(it)
        if other is None:
            return refuse(MissionResult.UNSUPPORTED, "a command Plane does not store")
        params, x, y, z = other
        return MissionItem(it.seq, 0, c, 0, 1, *params, x=x, y=y, z=z)
    params_kept = _location_params(c, it.params)
    if abs(it.x) > _MAX_LAT_E7:
        return refuse(MissionResult.INVALID_PARAM5_X, f"latitude {it.x / 1e7}°")
    if abs(it.y) > _MAX_LON_E7:
        return refuse(MissionResult.INVALID_PARAM6_Y, f"longitude {it.y / 1e7}°")
    if math.isnan(it.z) or abs(it.z) >= ALT_MAX_M:
        return refuse(MissionResult.INVALID_PARAM7, f"altitude {it.z} m")
    if it.frame not in _LOCATION_FRAME:
        return refuse(MissionResult.UNSUPPORTED_FRAME, f"frame {it.frame}")
    return MissionItem(it.seq, _LOCATION_FRAME[it.frame], c, 0, 1, *params_kept, x=it.x,
                       y=it.y, z=stored_z(it.z))


# --- fence (AC_PolyFence_loader) and rally (AP_Rally) -----------------------------------------
_POLYGONS = frozenset({Cmd.FENCE_POLYGON_VERTEX_INCLUSION, Cmd.FENCE_POLYGON_VERTEX_EXCLUSION})
_CIRCLES = frozenset({Cmd.FENCE_CIRCLE_INCLUSION, Cmd.FENCE_CIRCLE_EXCLUSION})
FENCE_RETURN_POINT = 5000
#: Frames the fence and rally handlers accept; rally reads them back as for missions.
_FENCE_FRAMES = frozenset({0, 3, 5, 6, 10, 11})


def _fence_item(it: MissionItem) -> MissionItem | Refusal:
    """One fence item as stored: frame 0, autocontinue 0, z 0; param1 the vertex count
    (uint8) or the circle radius (float)."""
    def refuse(result: MissionResult, reason: str) -> Refusal:
        return Refusal(it.seq, it.command, MissionType.FENCE, result, reason)

    if it.frame not in _FENCE_FRAMES:
        return refuse(MissionResult.UNSUPPORTED_FRAME, f"frame {it.frame}")
    if it.command in _POLYGONS:
        if it.param1 > 255:
            return refuse(MissionResult.INVALID_PARAM1, f"vertex count {it.param1}")
        p1 = _u8(it.param1)
    elif it.command in _CIRCLES:
        p1 = it.param1
    elif it.command == FENCE_RETURN_POINT:
        p1 = 0.0
    else:
        return refuse(MissionResult.UNSUPPORTED, "not a fence item")
    return MissionItem(it.seq, 0, it.command, 0, 0, p1, x=it.x, y=it.y,
                       mission_type=MissionType.FENCE)


def fence_refusal(stored: list[MissionItem]) -> Refusal | None:
    """What the check of a whole fence (stored items) at the end of an upload
    (``validate_fence``) objects to; the vehicle then answers the last item with ERROR and
    keeps its previous fence."""
    expect, left, count = -1, 0, 0
    seen_return = False
    for s in stored:
        def bad(reason: str, s: MissionItem = s) -> Refusal:
            return Refusal(s.seq, s.command, MissionType.FENCE, MissionResult.ERROR, reason)

        if s.command in _POLYGONS:
            n = int(s.param1)
            if n < 3:
                return bad(f"a polygon needs 3 or more vertices, param1 is {n}")
            if left == 0:
                expect, left, count = s.command, n, n
            elif s.command != expect or n != count:
                return bad(f"vertex {count - left + 1} of a {count}-vertex polygon differs")
            left -= 1
        elif left:
            return bad(f"inside a polygon still {left} vertices short")
        elif s.command in _CIRCLES and not s.param1 >= FLT_EPSILON:
            return bad(f"circle radius {s.param1} m")
        elif s.command == FENCE_RETURN_POINT:
            if seen_return:
                return bad("a second return point")
            seen_return = True
        if abs(s.x) > _MAX_LAT_E7 or abs(s.y) > _MAX_LON_E7:
            return bad("latitude or longitude out of range")
    if left:
        last = stored[-1]
        return Refusal(last.seq, last.command, MissionType.FENCE, MissionResult.ERROR,
                       f"the polygon is {left} vertices short")
    return None


def _rally_item(it: MissionItem) -> MissionItem | Refusal:
    """A rally point: altitude in whole metres (int16, truncated), params dropped."""
    def refuse(result: MissionResult, reason: str) -> Refusal:
        return Refusal(it.seq, it.command, MissionType.RALLY, result, reason)

    if it.command != Cmd.RALLY_POINT:
        return refuse(MissionResult.UNSUPPORTED, "not a rally point")
    if abs(it.x) > _MAX_LAT_E7:
        return refuse(MissionResult.INVALID_PARAM5_X, f"latitude {it.x / 1e7}°")
    if abs(it.y) > _MAX_LON_E7:
        return refuse(MissionResult.INVALID_PARAM6_Y, f"longitude {it.y / 1e7}°")
    if it.z < -32768 or it.z > 32767:
        return refuse(MissionResult.INVALID_PARAM7, f"altitude {it.z} m outside int16")
    if it.frame not in _FENCE_FRAMES:
        return refuse(MissionResult.UNSUPPORTED_FRAME, f"frame {it.frame}")
    return MissionItem(it.seq, _LOCATION_FRAME[it.frame], it.command, 0, 0, x=it.x, y=it.y,
                       z=_i16(it.z), mission_type=MissionType.RALLY)


# --- public ----------------------------------------------------------------------------------
def ardupilot_stored_form(item: MissionItem) -> MissionItem | Refusal:
    """The item ArduPlane hands back after storing ``item`` on its own (for a fence item, as
    one item of a valid fence), or why it refuses it."""
    if item.mission_type == MissionType.FENCE:
        return _fence_item(item)
    if item.mission_type == MissionType.RALLY:
        return _rally_item(item)
    return _mission_item(item)


def ardupilot_stored_list(mission: Mission, home: MissionItem | None = None
                          ) -> Mission | Refusal:
    """The whole list as a download after uploading ``mission`` returns it, or the first
    refusal: every item, then ``DO_JUMP`` targets (0 or past the end: ERROR) and the fence as a
    whole. Item 0 of a mission comes back as ``home`` (the vehicle's; ``None`` keeps the stored
    form of the item sent, for comparisons that skip it)."""
    stored: list[MissionItem] = []
    for item in mission:
        s = ardupilot_stored_form(item)
        if isinstance(s, Refusal):
            return s
        if s.command == Cmd.DO_JUMP and s.mission_type == MissionType.MISSION and \
                not 0 < s.param1 < len(mission):
            return Refusal(s.seq, s.command, MissionType.MISSION, MissionResult.ERROR,
                           f"jumps to item {int(s.param1)}, not in the {len(mission)}-item "
                           "mission")
        stored.append(s)
    if mission.mission_type == MissionType.FENCE:
        problem = fence_refusal(stored)
        if problem is not None:
            return problem
    if mission.mission_type == MissionType.MISSION and stored and home is not None:
        stored[0] = replace(home, seq=0, frame=0, current=0, autocontinue=1,
                            param1=0.0, param2=0.0, param3=0.0, param4=0.0,
                            z=stored_z(home.z), mission_type=MissionType.MISSION)
    return Mission(tuple(stored), mission.mission_type)


def refusal(mission: Mission, dialect: Dialect) -> Refusal | None:
    """The first item of ``mission`` the vehicle would refuse, if any (EXACT refuses none)."""
    if dialect is Dialect.EXACT:
        return None
    stored = ardupilot_stored_list(mission)
    return stored if isinstance(stored, Refusal) else None


def _is_home(item: MissionItem) -> bool:
    return item.seq == 0 and item.mission_type == MissionType.MISSION


def mismatches(expected: Mission, actual: Mission, dialect: Dialect, *,
               stored: bool = False) -> list[str]:
    """Every difference between what was meant to be stored and what was read back, as
    ``"item 7: param2 40.0 != 41.0"``; empty when they agree (under ``dialect``).
    ``stored``: ``expected`` is itself a download, compared as it is (home aside)."""
    out = []
    if len(expected) != len(actual):
        out.append(f"{len(actual)} items on the vehicle, {len(expected)} expected")
    want_items = list(expected)
    if dialect is Dialect.ARDUPILOT and not stored:
        kept = ardupilot_stored_list(expected)
        if isinstance(kept, Refusal):
            return [*out, str(kept)]
        want_items = list(kept)
    for want, got in zip(want_items, actual, strict=False):
        if dialect is Dialect.ARDUPILOT and _is_home(want):
            continue  # home: the vehicle's own
        out.extend(f"item {want.seq}: {d}" for d in want.diff(got))
    return out


def normalised_items(mission: Mission, dialect: Dialect) -> list[int]:
    """Seqs of the items (home aside) the vehicle will store other than exactly as sent."""
    if dialect is Dialect.EXACT:
        return []
    return [it.seq for it in mission if not _is_home(it)
            and ardupilot_stored_form(it) != it]


def ardupilot_kept(item: MissionItem) -> MissionItem:
    """``item`` with the values ArduPlane keeps of it (its frame as sent): what is planned with
    it is what the vehicle flies (uploaded in :func:`ardupilot_upload_form`, the vehicle keeps
    it exactly). Raises ValueError for an item the vehicle refuses."""
    s = ardupilot_stored_form(item)
    if isinstance(s, Refusal):
        raise ValueError(str(s))
    return replace(s, frame=item.frame, current=item.current, autocontinue=item.autocontinue)


def kept_form(dialect: Dialect) -> Callable[[MissionItem], MissionItem]:
    """What a vehicle of ``dialect`` keeps of an item (the item itself for EXACT)."""
    return ardupilot_kept if dialect is Dialect.ARDUPILOT else _unchanged


def _unchanged(item: MissionItem) -> MissionItem:
    return item


def _centimetres_upload(v: float) -> float:
    """A value whose float32 centimetres truncate to the ones ``v`` was read back from: ``v``
    itself when it survives a re-upload, else the middle of its centimetre (which always
    does, over the whole altitude range)."""
    if stored_z(v) == v:
        return v
    near = round(v * 100)
    for cm in (near, near - 1, near + 1):
        if f32(cm * _CM) == v:
            mid = f32((cm + math.copysign(0.5, cm)) / 100)
            return mid if stored_z(mid) == v else v
    return v  # not a centimetre value: whatever it is, the vehicle truncates it


def ardupilot_upload_form(item: MissionItem) -> MissionItem:
    """The item to upload so that ArduPlane keeps ``item``'s centimetre values exactly: a
    download uploaded as it is loses 1 cm on about one altitude in five
    (``float32(cm) * 0.01f * 100.0f`` truncates to cm − 1); any other item is unchanged."""
    if item.mission_type != MissionType.MISSION:
        return item
    if item.command in LOCATION_COMMANDS:
        item = replace(item, z=_centimetres_upload(item.z))
    if item.command == 223:  # DO_ENGINE_CONTROL: height delay in cm
        item = replace(item, param3=_centimetres_upload(item.param3))
    if item.command == 94:  # NAV_PAYLOAD_PLACE: maximum descent in cm
        item = replace(item, param1=_centimetres_upload(item.param1))
    return item


def upload_form(mission: Mission, dialect: Dialect) -> Mission:
    """``mission`` as it is best uploaded to a vehicle of ``dialect`` (see
    :func:`ardupilot_upload_form`; EXACT: unchanged)."""
    if dialect is Dialect.EXACT:
        return mission
    return Mission(tuple(ardupilot_upload_form(it) for it in mission), mission.mission_type)
