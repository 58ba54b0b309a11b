"""What the daemon knows of the vehicle, as plain frozen data that planners read.

:class:`VehicleState` is replaced, never changed, whenever a message brings news (position,
home, modes, the mission's length and current item, parameters, ADS-B traffic); :class:`StateFeed`
holds the latest one and wakes whoever waits for a newer one. A planner (the dynamic-obstacle
replanner) is an async function of the feed that the service runs as one of its tasks.

:class:`StatusRecord` is what ``companion status`` shows: written atomically to
``STATE/status.json`` (schema version in the file) whenever the daemon's situation changes.
"""

from __future__ import annotations

import asyncio
import json
import math
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

from companion.errors import InputError
from companion.mission.formats import atomic_write_text
from companion.mission.model import Mission

STATUS_SCHEMA = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128
#: ArduPlane's AUTO custom mode (PX4's AUTO is main mode 4, in bits 16–23).
ARDUPLANE_AUTO = 10
PX4_MAIN_MODE_AUTO = 4


@dataclass(frozen=True, slots=True)
class Traffic:
    """One ADS-B target as last heard."""

    icao: int
    callsign: str
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    heading_deg: float
    speed_mps: float
    climb_mps: float
    heard_s: float  #: the service's monotonic clock
    flags: int = 0xFFFF  #: ADSB_FLAGS (which fields are valid)
    tslc_s: int = 0  #: seconds since the receiver last heard the target


@dataclass(frozen=True, slots=True)
class VehicleState:
    """The vehicle as the daemon last heard it (``None``: not heard yet)."""

    connected: bool = False
    system: int | None = None
    autopilot: int | None = None
    armed: bool = False
    custom_mode: int | None = None
    in_auto: bool = False
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_amsl_m: float | None = None
    time_boot_ms: int | None = None
    #: GLOBAL_POSITION_INT.hdg in degrees (None: unknown, 65535), ``relative_alt`` (m above
    #: home) and the ground speed (m/s): where it points, and whether it is on the ground
    heading_deg: float | None = None
    up_m: float | None = None
    ground_speed_mps: float | None = None
    ekf_flags: int | None = None       #: EKF_STATUS_REPORT.flags (None: none heard)
    home: tuple[float, float, float] | None = None  #: HOME_POSITION: lat, lon (°), alt AMSL (m)
    mission_total: int | None = None   #: MISSION_CURRENT.total (ArduPilot: count − 1)
    mission_id: int | None = None      #: opaque id where the autopilot has them (PX4)
    current_seq: int | None = None
    mission: Mission | None = None     #: the mission as last downloaded
    params: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    traffic: Mapping[int, Traffic] = field(default_factory=lambda: MappingProxyType({}))
    heard_s: float | None = None       #: monotonic time of the last vehicle heartbeat


def _auto(autopilot: int, custom_mode: int) -> bool:
    if autopilot == 12:  # MAV_AUTOPILOT_PX4
        return (custom_mode >> 16) & 0xFF == PX4_MAIN_MODE_AUTO
    return custom_mode == ARDUPLANE_AUTO


#: The messages :func:`updated` reads (a link need decode no others for the state).
STATE_MESSAGES = frozenset({"HEARTBEAT", "MISSION_CURRENT", "GLOBAL_POSITION_INT",
                            "HOME_POSITION", "PARAM_VALUE", "ADSB_VEHICLE",
                            "EKF_STATUS_REPORT"})


def updated(state: VehicleState, m: Any, now_s: float) -> VehicleState:
    """``state`` after the pymavlink message ``m`` from the vehicle (the same object when the
    message brings nothing the state holds)."""
    t = m.get_type()
    if t == "HEARTBEAT":
        return replace(state, connected=True, system=m.get_srcSystem(), autopilot=m.autopilot,
                       armed=bool(m.base_mode & MAV_MODE_FLAG_SAFETY_ARMED),
                       custom_mode=m.custom_mode, in_auto=_auto(m.autopilot, m.custom_mode),
                       heard_s=now_s)
    if t == "MISSION_CURRENT":
        mid = getattr(m, "mission_id", 0) or None
        return replace(state, current_seq=m.seq, mission_total=getattr(m, "total", None),
                       mission_id=mid)
    if t == "GLOBAL_POSITION_INT":
        return replace(state, lat_deg=m.lat * 1e-7, lon_deg=m.lon * 1e-7,
                       alt_amsl_m=m.alt * 1e-3, time_boot_ms=m.time_boot_ms,
                       heading_deg=None if m.hdg == 65535 else m.hdg / 100.0,
                       up_m=m.relative_alt * 1e-3,
                       ground_speed_mps=math.hypot(m.vx, m.vy) / 100.0)
    if t == "EKF_STATUS_REPORT":
        return state if state.ekf_flags == m.flags else replace(state, ekf_flags=m.flags)
    if t == "HOME_POSITION":
        return replace(state, home=(m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3))
    if t == "PARAM_VALUE":
        name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else \
            m.param_id.decode().rstrip("\x00")
        return replace(state, params=MappingProxyType({**state.params,
                                                       name: float(m.param_value)}))
    if t == "ADSB_VEHICLE":
        cs = m.callsign.rstrip("\x00") if isinstance(m.callsign, str) else \
            m.callsign.decode(errors="replace").rstrip("\x00")
        target = Traffic(m.ICAO_address, cs.strip(), m.lat * 1e-7, m.lon * 1e-7,
                         m.altitude * 1e-3, m.heading * 1e-2, m.hor_velocity * 1e-2,
                         m.ver_velocity * 1e-2, now_s, m.flags, m.tslc)
        return replace(state, traffic=MappingProxyType({**state.traffic,
                                                        target.icao: target}))
    return state


class StateFeed:
    """The latest :class:`VehicleState` and a way to wait for the next one."""

    def __init__(self) -> None:
        self.state = VehicleState()
        self.version = 0
        self._changed = asyncio.Event()

    def publish(self, state: VehicleState) -> None:
        if state is self.state:
            return
        self.state = state
        self.version += 1
        self._changed.set()  # wakes everyone waiting on this event; later waiters get a new one
        self._changed = asyncio.Event()

    async def next(self, after_version: int) -> tuple[int, VehicleState]:
        """Wait until the state is newer than ``after_version``; (its version, the state)."""
        while self.version <= after_version:
            await self._changed.wait()
        return self.version, self.state


@dataclass(frozen=True, slots=True)
class Decision:
    """One thing the daemon decided about a mission it found."""

    utc: str
    action: str           #: smoothed, ours, nothing-to-smooth, deferred, off, restored, error
    reason: str           #: what noticed it: start, total-changed, periodic, reconnect, ...
    items: int
    checksum: str
    detail: str = ""


@dataclass(frozen=True, slots=True)
class StatusRecord:
    """What ``companion status`` prints (from ``STATE/status.json``)."""

    pid: int
    started_utc: str
    updated_utc: str
    link: str                        #: the URL
    link_state: str                  #: connecting, up, lost
    reconnects: int = 0
    vehicle: dict[str, Any] = field(default_factory=dict)
    mission_items: int | None = None
    mission_checksum: str | None = None
    last_decision: Decision | None = None
    last_check: dict[str, str] = field(default_factory=dict)  #: utc, reason, result
    checks: int = 0
    check_reasons: dict[str, int] = field(default_factory=dict)  #: what started them
    decisions: dict[str, int] = field(default_factory=dict)
    errors: tuple[str, ...] = ()     #: the latest few, newest last
    #: the launch heading our upload was planned for and the vehicle's now, and what the
    #: heading watch is doing (``service/heading_watch.py``); empty: nothing uploaded yet
    launch_heading: dict[str, Any] = field(default_factory=dict)
    schema: int = STATUS_SCHEMA

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=1) + "\n"

    def write(self, state_dir: Path, *, durable: bool = True) -> None:
        """Atomically; ``durable``: on disk (fsync) before this returns — for a record with a
        new decision or error, not for a refresh of the vehicle's position and modes."""
        atomic_write_text(state_dir / "status.json", self.to_json(), durable=durable)


def utc_now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def read_status(state_dir: Path) -> StatusRecord | None:
    """The daemon's last status record (``None`` if it never wrote one)."""
    path = state_dir / "status.json"
    src = str(path)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as e:  # ValueError: not UTF-8 or not JSON
        raise InputError(f"unreadable status record: {e}", source=src) from None
    if not isinstance(doc, dict) or doc.get("schema") != STATUS_SCHEMA:
        raise InputError(f"schema {doc.get('schema') if isinstance(doc, dict) else None!r} "
                         f"is not {STATUS_SCHEMA} (a different companion version wrote it)",
                         source=src, field="schema")
    try:
        last = doc.pop("last_decision")
        return StatusRecord(**{**doc, "errors": tuple(doc.get("errors", ())),
                               "last_decision": None if last is None else Decision(**last)})
    except TypeError as e:
        raise InputError(str(e), source=src) from None
