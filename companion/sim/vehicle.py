"""A simulated ArduPlane: the vehicle end of a MAVLink 2 link, on simulated time.

:class:`SimVehicle` is the vehicle without I/O: it is fed pymavlink messages with the sender's
address and told to advance its clock; it queues the pymavlink messages it sends (to one
address, or ``None`` for every link). It behaves as ArduPlane SITL does (docs/autopilots.md):

- HEARTBEAT at 1 Hz as ``MAV_TYPE_FIXED_WING`` / ``MAV_AUTOPILOT_ARDUPILOTMEGA`` with ArduPlane's
  custom modes (MANUAL 0, AUTO 10, RTL 11, LOITER 12), armed flag and system status;
- the vehicle side of the mission protocol through
  :class:`~companion.sim.ardupilot_mission.ArduPilotMissionVehicle` (capacity, non-atomic
  writes, home as item 0, NO_SPACE for the first moments after boot, ...);
- PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET over the ArduPlane parameters the guidance
  uses (:data:`DEFAULT_PARAMS`; float32 values, unknown names ignored as ArduPilot does);
- COMMAND_LONG: arm/disarm (400; refused until home is set, disarm refused in flight),
  DO_SET_MODE (176), DO_SET_MISSION_CURRENT (224), SET_MESSAGE_INTERVAL (511), REQUEST_MESSAGE
  (512) for HOME_POSITION and AUTOPILOT_VERSION, PREFLIGHT_REBOOT_SHUTDOWN (246, param1 1:
  reboot, refused armed; silent :data:`REBOOT_DOWN_S`); the SET_MODE message;
- flight: arming in AUTO launches the aircraft from home at cruise airspeed facing the first
  waypoint (a hand launch), NAV_TAKEOFF climbs straight ahead until above its altitude,
  NAV_WAYPOINT / NAV_LOITER_TURNS / DO_CHANGE_SPEED / DO_JUMP are flown by
  :class:`~companion.autopilot.mission_runner.AutoFlight`; the end of the mission (or any other NAV
  command) switches to RTL: home at ``ALT_HOLD_RTL``, then a loiter of ``WP_LOITER_RAD``;
  LOITER circles where the aircraft is. An upload accepted in AUTO replaces the live mission and
  keeps the current index; a mission shorter than that index ends in RTL;
- MISSION_CURRENT at 1 Hz, MISSION_ITEM_REACHED, GLOBAL_POSITION_INT / ATTITUDE / VFR_HUD at
  ``telemetry_hz`` (settable per message), HOME_POSITION every 5 s, ADSB_VEHICLE at 1 Hz per
  scripted intruder;
- a STATUSTEXT from a component on one link (the companion's) is routed to the other links, as
  ArduPilot routes it to the ground station;
- the scenario's link faults (seeded drops, duplicates, outages) and reboots (the transfer in
  flight is forgotten, the stored mission is what the non-atomic writes left).

All timers run on the simulated clock; :class:`VehicleServer` runs it ``speedup`` times faster
than the wall clock over pymavlink connections (``udpin:``/``udpout:``/``tcpin:`` URLs).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import random
import socket
import struct
from collections.abc import AsyncIterator, Callable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

from companion.autopilot.flight_model import AircraftState
from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.mission_runner import AutoFlight, Jump, NavWaypoint
from companion.autopilot.mission_runner import MissionItem as FlightItem
from companion.autopilot.parameters import SITL_PLANE
from companion.autopilot.predict import flight_items, launch, place_takeoffs
from companion.autopilot.storage import Refusal, ardupilot_stored_list
from companion.errors import InputError, LinkError
from companion.link import codec
from companion.link.signing import setup_signing
from companion.mission.convert import Home
from companion.mission.messages import (
    Ack,
    ClearAll,
    Count,
    Item,
    MissionResult,
    SetCurrent,
    StatusText,
    WritePartialList,
)
from companion.mission.model import MissionType, f32
from companion.sim.ardupilot_mission import Address, ArduPilotMissionVehicle
from companion.sim.scenario import Reboot, Scenario

mavlink = codec.mavlink

SYSTEM_ID, COMPONENT_ID = 1, 1
PHYSICS_HZ = 50.0
#: tlog timestamps are this many microseconds (2026-01-01 UTC) plus the simulated time.
TLOG_EPOCH_US = 1_767_225_600_000_000


class Mode:
    """ArduPlane's custom modes (``Plane::Mode::Number``)."""

    MANUAL = 0
    CIRCLE = 1
    FBWA = 5
    AUTO = 10
    RTL = 11
    LOITER = 12
    TAKEOFF = 13
    GUIDED = 15
    NAMES = {0: "MANUAL", 10: "AUTO", 11: "RTL", 12: "LOITER"}


#: The ArduPlane parameters the vehicle serves, at SITL ``plane`` values (docs/autopilots.md).
DEFAULT_PARAMS: dict[str, float] = {
    **SITL_PLANE, "BRD_SD_MISSION": 0.0, "SYSID_THISMAV": 1.0, "Q_ENABLE": 0.0,
}

_TELEMETRY = ("GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD")
_MSG_IDS = {"GLOBAL_POSITION_INT": 33, "ATTITUDE": 30, "VFR_HUD": 74, "HOME_POSITION": 242,
            "AUTOPILOT_VERSION": 148, "MISSION_CURRENT": 42}
MAV_RESULT_ACCEPTED, MAV_RESULT_TEMPORARILY_REJECTED, MAV_RESULT_DENIED = 0, 1, 2
MAV_RESULT_UNSUPPORTED, MAV_RESULT_FAILED = 3, 4
REBOOT_DOWN_S = 2.0  #: how long a commanded reboot keeps the vehicle silent (simulated s)






def loiter_items(center: tuple[float, float], radius_m: float, up_m: float,
                 from_en: tuple[float, float], points: int = 12) -> list[FlightItem]:
    """A clockwise circle of waypoints about ``center`` entered at the point nearest
    ``from_en``, repeated for ever (a DO_JUMP back with repeat −1)."""
    b0 = math.atan2(from_en[0] - center[0], from_en[1] - center[1])
    wps: list[FlightItem] = [
        NavWaypoint((center[0] + radius_m * math.sin(b0 + 2 * math.pi * k / points),
                     center[1] + radius_m * math.cos(b0 + 2 * math.pi * k / points), up_m))
        for k in range(points)]
    return [*wps, Jump(0, -1)]


class SimVehicle:
    """The simulated ArduPlane without I/O (see the module docstring)."""

    def __init__(self, scenario: Scenario | None = None, *, telemetry_hz: float = 10.0,
                 boot_s: float = 0.0, mission: ArduPilotMissionVehicle | None = None,
                 params: Mapping[str, float] | None = None):
        """``mission``: the mission storage to serve (its home is the vehicle's; default one
        at the scenario's home); ``params``: the whole parameter table (default
        :data:`DEFAULT_PARAMS` with the scenario's values)."""
        if not (math.isfinite(telemetry_hz) and telemetry_hz > 0.0):
            raise InputError("must be a positive rate", field="telemetry_hz")
        scenario = scenario or Scenario()
        if mission is not None and scenario.mission is not None:
            raise InputError("give the stored mission once (scenario or storage)",
                             field="mission")
        self.scenario = scenario
        self.home = Home(*scenario.home) if mission is None else Home.of(mission.home)
        self.now_s = 0.0
        self.boot_s = boot_s
        table = {**DEFAULT_PARAMS, **scenario.params} if params is None else params
        self.params: dict[str, float] = {k: f32(v) for k, v in table.items()}
        self.mission = mission if mission is not None else ArduPilotMissionVehicle.at(
            round(self.home.lat_deg * 1e7), round(self.home.lon_deg * 1e7),
            self.home.alt_amsl_m, booted_at_s=boot_s)
        if scenario.mission is not None:
            stored = ardupilot_stored_list(scenario.mission)
            if isinstance(stored, Refusal):
                raise InputError(str(stored), field="mission")
            self.mission.lists[MissionType.MISSION][1:] = list(stored)[1:]
        self.rng = random.Random(scenario.seed)
        self.outbox: list[tuple[float, Address | None, Any]] = []  #: (sent at, to, message)
        self.armed = False
        self.armed_at_s: float | None = None  #: simulated time of the first arming
        self.mode = Mode.MANUAL
        self.mode_since_s = 0.0  #: simulated time of the last mode change
        self.flight: AutoFlight | None = None
        self.takeoffs: dict[int, float] = {}
        self.reached_sent = 0
        self.down_until: float | None = None
        self.reboots_left: list[Reboot] = list(scenario.reboots)
        self.uploads_started = 0
        # the heartbeat first: a log reader learns who the vehicle is before anything else
        self.intervals_s = {"HEARTBEAT": 1.0, "MISSION_CURRENT": 1.0, "HOME_POSITION": 5.0,
                            "ADSB_VEHICLE": 1.0}
        self.intervals_s.update({name: 1.0 / telemetry_hz for name in _TELEMETRY})
        self._default_intervals_s = dict(self.intervals_s)
        self.due_s = {name: boot_s for name in self.intervals_s}
        self.events: list[str] = []  #: what happened, for logs (reboots, mode changes)
        self._enc = mavlink.MAVLink(None, srcSystem=SYSTEM_ID, srcComponent=COMPONENT_ID)

    # --- the link, with the scenario's faults ---------------------------------------------------
    def link_up(self) -> bool:
        if self.down_until is not None:
            return False
        return not any(o.covers(self.now_s) for o in self.scenario.outages)

    def _copies(self) -> int:
        """How many copies of a message get through (0 lost, 2 duplicated)."""
        if not self.link_up():
            return 0
        f = self.scenario.link
        if f.drop and self.rng.random() < f.drop:
            return 0
        return 2 if f.duplicate and self.rng.random() < f.duplicate else 1

    def send(self, msg: Any, to: Address | None = None) -> None:
        for _ in range(self._copies()):
            self.outbox.append((self.now_s, to, msg))

    def take_outbox_timed(self) -> list[tuple[float, Address | None, Any]]:
        """What the vehicle sent since the last call, with the simulated time of sending."""
        out, self.outbox = self.outbox, []
        return out

    def take_outbox(self) -> list[tuple[Address | None, Any]]:
        return [(to, msg) for _, to, msg in self.take_outbox_timed()]

    def deliver(self, m: Any) -> int:
        """A message arriving from the link: handled 0, 1 or 2 times (faults); the count."""
        if m.get_type() == "BAD_DATA":
            return 0
        n = self._copies()
        for _ in range(n):
            self.receive(m)
        return n

    # --- messages in ----------------------------------------------------------------------------
    def receive(self, m: Any) -> None:
        t = m.get_type()
        sender = (m.get_srcSystem(), m.get_srcComponent())
        target = getattr(m, "target_system", None)
        if target not in (None, 0, SYSTEM_ID):
            return
        if t == "COMMAND_LONG":
            self._command(m, sender)
        elif t == "SET_MODE":
            self._set_mode(int(m.custom_mode))
        elif t == "PARAM_REQUEST_LIST":
            for i, name in enumerate(sorted(self.params)):
                self.send(self._param_value(name, i), sender)
        elif t == "PARAM_REQUEST_READ":
            self._param_read(m, sender)
        elif t == "PARAM_SET":
            self._param_set(m, sender)
        else:
            msg = codec.decode(m)
            if msg is not None:
                self._mission_message(msg, sender)

    def _mission_message(self, msg: Any, sender: Address) -> None:
        if isinstance(msg, Item) and self.mission.upload is not None and \
                self.mission.upload.sender == sender:
            self._maybe_reboot_in_upload()
            if self.down_until is not None:
                return
        before = self.mission.upload
        for out in self.mission.receive(msg, sender, self.now_s):
            self._send_mission(out.message, out.to)
            if isinstance(out.message, Ack) and out.message.result == MissionResult.ACCEPTED \
                    and isinstance(msg, (Item, Count, WritePartialList, ClearAll)):
                self._mission_changed()
        if isinstance(msg, Count) and self.mission.upload is not None and \
                self.mission.upload is not before:
            self.uploads_started += 1
        if isinstance(msg, SetCurrent) and self.flight is not None \
                and self.mode == Mode.AUTO:
            self._goto_seq(self.mission.current_seq)

    def _send_mission(self, msg: Any, to: Address) -> None:
        self.send(codec.encode(self._enc, msg, to), to)

    def _maybe_reboot_in_upload(self) -> None:
        u = self.mission.upload
        assert u is not None
        stored_in_upload = u.expected - u.start
        for r in self.reboots_left:
            if r.after_upload_items is not None and r.upload == self.uploads_started and \
                    stored_in_upload >= r.after_upload_items:
                self.reboots_left.remove(r)
                self.reboot(r.down_s)
                return

    # --- commands -------------------------------------------------------------------------------
    def _ack(self, command: int, result: int, to: Address) -> None:
        self.send(self._enc.command_ack_encode(command, result), to)

    def _command(self, m: Any, sender: Address) -> None:
        cmd = int(m.command)
        if cmd == 400:  # MAV_CMD_COMPONENT_ARM_DISARM
            self._ack(cmd, self._arm(m.param1 >= 0.5, int(m.param2) == 21196), sender)
        elif cmd == 176:  # MAV_CMD_DO_SET_MODE
            ok = self._set_mode(int(m.param2))
            self._ack(cmd, MAV_RESULT_ACCEPTED if ok else MAV_RESULT_FAILED, sender)
        elif cmd == 224:  # MAV_CMD_DO_SET_MISSION_CURRENT
            seq = int(m.param1)
            if not 0 <= seq < len(self.mission.lists[0]):
                self._ack(cmd, MAV_RESULT_DENIED, sender)
                return
            self.mission.current_seq = seq
            if self.flight is not None and self.mode == Mode.AUTO:
                self._goto_seq(seq)
            self._ack(cmd, MAV_RESULT_ACCEPTED, sender)
            self.send(codec.encode(self._enc, self.mission.current_message(), sender))
        elif cmd == 511:  # MAV_CMD_SET_MESSAGE_INTERVAL
            name = next((n for n, i in _MSG_IDS.items() if i == int(m.param1)), None)
            if name is None or name not in self.intervals_s:
                self._ack(cmd, MAV_RESULT_UNSUPPORTED, sender)
                return
            us = m.param2  # −1 stops the message, 0 restores its default rate
            self.intervals_s[name] = math.inf if us < 0 else \
                self._default_intervals_s[name] if us == 0 else max(us * 1e-6, 1.0 / PHYSICS_HZ)
            self.due_s[name] = self.now_s + (0.0 if math.isfinite(self.intervals_s[name])
                                             else math.inf)
            self._ack(cmd, MAV_RESULT_ACCEPTED, sender)
        elif cmd == 246 and int(m.param1) == 1:  # MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN
            self._ack(cmd, MAV_RESULT_FAILED if self.armed else MAV_RESULT_ACCEPTED, sender)
            if not self.armed:
                self.reboot(REBOOT_DOWN_S)
        elif cmd in (512, 520):  # MAV_CMD_REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES
            wanted = 148 if cmd == 520 else int(m.param1)
            if wanted == 242:
                self._ack(cmd, MAV_RESULT_ACCEPTED, sender)
                self.send(self._home_position(), sender)
            elif wanted == 148:
                self._ack(cmd, MAV_RESULT_ACCEPTED, sender)
                self.send(self._autopilot_version(), sender)
            else:
                self._ack(cmd, MAV_RESULT_UNSUPPORTED, sender)
        else:
            self._ack(cmd, MAV_RESULT_UNSUPPORTED, sender)

    def home_set(self) -> bool:
        """Home (and the mission storage) is ready once the boot has settled."""
        return self.now_s >= self.mission.booted_at_s + self.mission.config.boot_busy_s

    def _arm(self, arm: bool, force: bool) -> int:
        if arm:
            if not self.home_set():
                self._status("PreArm: Waiting for home", 2)
                return MAV_RESULT_TEMPORARILY_REJECTED
            if not self.armed:
                self.armed = True
                if self.armed_at_s is None:
                    self.armed_at_s = self.now_s
                self._status("Arming motors")
                self._maybe_launch()
            return MAV_RESULT_ACCEPTED
        if self.flight is not None and not force:
            self._status("Arm: Disarm refused in flight", 4)
            return MAV_RESULT_FAILED
        self.armed = False
        self.flight = None
        return MAV_RESULT_ACCEPTED

    def _set_mode(self, mode: int) -> bool:
        if mode not in Mode.NAMES:
            return False
        if mode == self.mode:
            return True
        self.mode = mode
        self.mode_since_s = self.now_s
        self.events.append(f"{self.now_s:.2f} mode {Mode.NAMES[mode]}")
        if self.flight is not None:
            self._fly_mode()
        else:
            self._maybe_launch()
        return True

    # --- parameters -----------------------------------------------------------------------------
    def _param_value(self, name: str, index: int) -> Any:
        return self._enc.param_value_encode(name.encode(), self.params[name],
                                            mavlink.MAV_PARAM_TYPE_REAL32, len(self.params), index)

    def _param_read(self, m: Any, sender: Address) -> None:
        names = sorted(self.params)
        pid = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else \
            m.param_id.decode().rstrip("\x00")
        if m.param_index >= 0:
            if m.param_index < len(names):
                self.send(self._param_value(names[m.param_index], m.param_index), sender)
        elif pid in self.params:
            self.send(self._param_value(pid, names.index(pid)), sender)

    def _param_set(self, m: Any, sender: Address) -> None:
        pid = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else \
            m.param_id.decode().rstrip("\x00")
        if pid not in self.params or not math.isfinite(m.param_value):
            return
        self.params[pid] = f32(m.param_value)
        if self.flight is not None:
            self.flight.params = self.flight_params()
        self.send(self._param_value(pid, sorted(self.params).index(pid)), None)

    def flight_params(self) -> ArduPlaneParams:
        return ArduPlaneParams.from_autopilot(self.params, home_amsl_m=self.home.alt_amsl_m)

    # --- flight ---------------------------------------------------------------------------------
    def _status(self, text: str, severity: int = 6) -> None:
        self.events.append(f"{self.now_s:.2f} {text}")
        self.send(codec.encode(self._enc, StatusText(text, severity), (0, 0)), None)

    def _maybe_launch(self) -> None:
        if not self.armed or self.flight is not None or self.mode == Mode.MANUAL:
            return
        items, takeoffs = self._flight_items()
        first = self.mission.current_seq if self.mission.current_seq > 0 else 1
        start = launch(items, first, self.now_s, self.flight_params())
        self._status("Throttle armed: launching")
        if self.mode == Mode.AUTO:
            if not self._start_auto(start, items, takeoffs, first):
                self._set_mode(Mode.RTL)
        else:  # RTL or LOITER from the ground: climb to the RTL altitude over home
            self.flight = self._loiter_flight(start, home=True)

    def _flight_items(self) -> tuple[list[FlightItem], dict[int, float]]:
        return flight_items(self.mission.stored(), self.home)

    def _place_takeoffs(self, items: list[FlightItem], takeoffs: dict[int, float],
                        state: AircraftState) -> list[FlightItem]:
        return place_takeoffs(items, takeoffs, state)

    def _start_auto(self, state: AircraftState, items: list[FlightItem],
                    takeoffs: dict[int, float], first: int) -> bool:
        try:
            self.flight = AutoFlight(self._place_takeoffs(items, takeoffs, state), state,
                                     self.flight_params(), physics_hz=PHYSICS_HZ, first=first)
        except InputError:  # no NAV_WAYPOINT at or after ``first``
            self.flight = None
            return False
        self.takeoffs = takeoffs
        self.reached_sent = 0
        self.mission.current_seq = self.flight.current_seq
        return True

    def _loiter_flight(self, state: AircraftState, *, home: bool = False) -> AutoFlight:
        if home:
            center, up = (0.0, 0.0), float(self.params["ALT_HOLD_RTL"]) / 100.0
            if up < 0:
                up = state.up_m
        else:
            center, up = (state.east_m, state.north_m), state.up_m
        r = float(self.params["WP_LOITER_RAD"])
        if not home:  # circle about the aircraft: offset the centre to its right
            center = (center[0] + r * math.cos(state.heading_rad),
                      center[1] - r * math.sin(state.heading_rad))
        return AutoFlight(loiter_items(center, r, up, (state.east_m, state.north_m)), state,
                          self.flight_params(), physics_hz=PHYSICS_HZ)

    def _fly_mode(self) -> None:
        """Re-plan the flight for the (new) mode of an airborne vehicle."""
        assert self.flight is not None
        state = self.flight.state
        if self.mode == Mode.AUTO:
            items, takeoffs = self._flight_items()
            if not self._start_auto(state, items, takeoffs, max(1, self.mission.current_seq)):
                self._status("Mission complete, changing mode to RTL")
                self.mode = Mode.RTL
                self.mode_since_s = self.now_s
                self.flight = self._loiter_flight(state, home=True)
        else:
            self.flight = self._loiter_flight(state, home=self.mode == Mode.RTL)

    def _mission_changed(self) -> None:
        if self.flight is None or self.mode != Mode.AUTO:
            return
        items, takeoffs = self._flight_items()
        current = self.flight.current
        if current >= len(items) or not self.flight.replace_items(
                self._place_takeoffs(items, takeoffs, self.flight.state)):
            self._status("Mission complete, changing mode to RTL")
            self._set_mode(Mode.RTL)
            return
        self.takeoffs = takeoffs

    def _goto_seq(self, seq: int) -> None:
        assert self.flight is not None
        if not self.flight.set_current(seq):
            self._set_mode(Mode.RTL)
        else:
            self.mission.current_seq = self.flight.current_seq
        self._status(f"Mission: {seq} WP")

    def _after_physics(self) -> None:
        f = self.flight
        assert f is not None
        if self.mode != Mode.AUTO:
            return
        while self.reached_sent < len(f.reached):
            r = f.reached[self.reached_sent]
            self.reached_sent += 1
            self.takeoffs.pop(r.seq, None)
            self.send(self._enc.mission_item_reached_encode(r.seq))
            self._status(f"Reached waypoint #{r.seq} dist {r.distance_m:.0f}m")
        self.mission.current_seq = f.current_seq
        if f.completed:
            self._status("Mission complete, changing mode to RTL")
            self.mode = Mode.RTL
            self.mode_since_s = self.now_s
            self.flight = self._loiter_flight(f.state, home=True)

    # --- time -----------------------------------------------------------------------------------
    def reboot(self, down_s: float) -> None:
        """Power cycle now: silent for ``down_s``, then a fresh boot (storage busy a while)."""
        self.events.append(f"{self.now_s:.2f} reboot for {down_s:g} s")
        self.down_until = self.now_s + down_s
        self.mission.reboot(self.down_until)
        self.armed = False
        self.mode = Mode.MANUAL
        self.mode_since_s = self.now_s
        self.flight = None
        self.takeoffs = {}

    def advance_to(self, t_s: float) -> None:
        """Run the clock to ``t_s`` in physics steps, with every timer due on the way."""
        dt = 1.0 / PHYSICS_HZ
        while self.now_s + dt <= t_s + 1e-9:
            self.now_s += dt
            if self.flight is not None:
                self.flight.step()
                self._after_physics()
            self._timers()

    def _timers(self) -> None:
        now = self.now_s
        for r in list(self.reboots_left):
            if r.at_s is not None and now >= r.at_s:
                self.reboots_left.remove(r)
                self.reboot(r.down_s)
        if self.down_until is not None:
            if now < self.down_until:
                return
            self.down_until = None
            self.boot_s = now
            self.due_s = dict.fromkeys(self.due_s, now)
            self.events.append(f"{now:.2f} booted")
        deadline = self.mission.next_deadline()
        if deadline is not None and now >= deadline:
            for out in self.mission.handle_timeout(now):
                self._send_mission(out.message, out.to)
        for name, due in self.due_s.items():
            if now + 1e-9 >= due:
                self.due_s[name] = due + self.intervals_s[name] if \
                    due + self.intervals_s[name] > now else now + self.intervals_s[name]
                for msg in self._periodic(name):
                    self.send(msg)

    # --- what the vehicle streams ---------------------------------------------------------------
    def time_boot_ms(self) -> int:
        return max(0, round((self.now_s - self.boot_s) * 1000.0))

    def heartbeat(self) -> Any:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if self.mode in (Mode.AUTO, Mode.RTL, Mode.LOITER):
            base |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED \
                | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        status = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        return self._enc.heartbeat_encode(mavlink.MAV_TYPE_FIXED_WING,
                                          mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, self.mode,
                                          status)

    def _home_position(self) -> Any:
        h = self.home
        return self._enc.home_position_encode(round(h.lat_deg * 1e7), round(h.lon_deg * 1e7),
                                              round(h.alt_amsl_m * 1000.0), 0.0, 0.0, 0.0,
                                              [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)

    def _autopilot_version(self) -> Any:
        caps = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
        return self._enc.autopilot_version_encode(caps, 0x04070000, 0, 0, 0, [0] * 8, [0] * 8,
                                                  [0] * 8, 0, 0, 0)

    def position(self) -> tuple[AircraftState | None, tuple[float, float, float]]:
        """The flight state (None on the ground) and the (east, north, up) position."""
        if self.flight is None:
            return None, (0.0, 0.0, 0.0)
        s = self.flight.state
        return s, s.position

    def _periodic(self, name: str) -> list[Any]:
        if name == "HEARTBEAT":
            return [self.heartbeat()]
        if name == "MISSION_CURRENT":
            return [codec.encode(self._enc, self.mission.current_message(), (0, 0))]
        if name == "HOME_POSITION":
            return [self._home_position()] if self.home_set() else []
        if name == "ADSB_VEHICLE":
            return [self._adsb(i, t) for i in self.scenario.traffic
                    if (t := self.traffic_time(i)) is not None and i.active(t)]
        state, (e, n, u) = self.position()
        lat, lon, alt_amsl_m = self.home.frame.to_geodetic((e, n, u))
        ms = self.time_boot_ms()
        if state is None:
            ve = vn = vu = 0.0
            heading = roll = pitch = 0.0
            eas = 0.0
        else:
            p = self.flight_params()
            assert self.flight is not None
            ve, vn, vu = state.ground_velocity(p.home_amsl_m, self.flight.airframe)
            heading, roll, eas = state.heading_rad, state.roll_rad, state.eas_mps
            tas = max(1.0, state.tas_mps(p.home_amsl_m, self.flight.airframe))
            pitch = math.asin(max(-1.0, min(1.0, vu / tas)))
        hdg_deg = math.degrees(heading) % 360.0
        if name == "GLOBAL_POSITION_INT":
            return [self._enc.global_position_int_encode(
                ms, round(lat * 1e7), round(lon * 1e7),
                round(alt_amsl_m * 1000.0), round((alt_amsl_m - self.home.alt_amsl_m) * 1000.0),
                round(vn * 100.0), round(ve * 100.0), round(-vu * 100.0),
                round(hdg_deg * 100.0) % 36000)]
        if name == "ATTITUDE":
            return [self._enc.attitude_encode(ms, roll, pitch, math.remainder(heading, 2 * math.pi),
                                              0.0, 0.0, 0.0)]
        return [self._enc.vfr_hud_encode(eas, math.hypot(ve, vn), round(hdg_deg) % 360,
                                         50 if state is not None else 0,
                                         alt_amsl_m, vu)]

    def traffic_time(self, intruder: Any) -> float | None:
        """Now on ``intruder``'s clock (None: not started, an ``armed`` clock before arming)."""
        if intruder.clock == "boot":
            return self.now_s
        return None if self.armed_at_s is None else self.now_s - self.armed_at_s

    def _adsb(self, intruder: Any, t_s: float) -> Any:
        if intruder.echo:  # own ship's transponder heard back
            state, position = self.position()
            velocity = (0.0, 0.0, 0.0) if state is None else state.ground_velocity(
                self.flight_params().home_amsl_m, self.flight.airframe)
        else:
            position, velocity = intruder.position(t_s), intruder.velocity
        lat, lon, alt_amsl_m = self.home.frame.to_geodetic(position)
        ve, vn, vu = velocity
        flags = (mavlink.ADSB_FLAGS_VALID_COORDS | mavlink.ADSB_FLAGS_VALID_ALTITUDE
                 | mavlink.ADSB_FLAGS_VALID_HEADING | mavlink.ADSB_FLAGS_VALID_VELOCITY
                 | mavlink.ADSB_FLAGS_VALID_CALLSIGN)
        return self._enc.adsb_vehicle_encode(
            intruder.icao, round(lat * 1e7), round(lon * 1e7),
            mavlink.ADSB_ALTITUDE_TYPE_GEOMETRIC, round(alt_amsl_m * 1000.0),
            round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100.0) % 36000,
            round(math.hypot(ve, vn) * 100.0), round(vu * 100.0), intruder.callsign.encode(),
            mavlink.ADSB_EMITTER_TYPE_LIGHT, 1, flags, 1200)


class TlogWriter:
    """A telemetry log as MAVProxy writes one: each message's bytes after a big-endian 64-bit
    timestamp in microseconds (here the simulated clock from :data:`TLOG_EPOCH_US`)."""

    def __init__(self, fh: IO[bytes]):
        self.fh = fh

    def write(self, t_s: float, msg: Any) -> None:
        buf = msg.get_msgbuf()
        if buf:
            self.fh.write(struct.pack(">Q", TLOG_EPOCH_US + round(t_s * 1e6)) + bytes(buf))


def claim_udp_port(url: str) -> None:
    """Refuse a ``udpin:HOST:PORT`` that something else has bound already. pymavlink binds
    with SO_REUSEADDR, so a second vehicle on the same port would start silently and the two
    would steal each other's packets; a bind without it fails if the port is taken."""
    kind, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    if kind != "udpin" or not port.isdigit():
        return
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind((host or "0.0.0.0", int(port)))
        except OSError as e:
            raise LinkError(f"cannot serve {url}: {e.strerror} (another companion sim or a "
                            "ground station is bound to it; pick another port with "
                            "--connect)") from None


class VehicleServer:
    """Run a :class:`SimVehicle` over pymavlink connections, ``speedup`` × real time.

        async with VehicleServer(vehicle, ["udpin:127.0.0.1:14550"], speedup=10) as server:
            await server.run(stop_event)
    """

    def __init__(self, vehicle: SimVehicle, urls: Sequence[str], *, speedup: float = 1.0,
                 tlog: str | Path | None = None, tick_s: float = 0.005,
                 max_sim_s: float | None = None, key: bytes | None = None):
        if not urls:
            raise InputError("give at least one connection", field="--connect")
        if not (math.isfinite(speedup) and speedup > 0.0):
            raise InputError("must be a positive number", field="--speedup")
        self.vehicle = vehicle
        vehicle.mission.link_time_scale = speedup
        self.urls = list(urls)
        self.speedup = speedup
        self.tlog_path = tlog
        self.tick_s = tick_s
        self.max_sim_s = max_sim_s
        self.key = key  #: MAVLink 2 signing key: sign what we send, accept only what it signed
        self._conns: list[Any] = []
        self._routes: dict[Address, Any] = {}
        self._fds: dict[int, int] = {}
        self._tlog: TlogWriter | None = None
        self._stack = contextlib.AsyncExitStack()
        self._held = False

    async def __aenter__(self) -> VehicleServer:
        from pymavlink import mavutil

        try:
            if self.tlog_path is not None:
                fh = self._stack.enter_context(open(self.tlog_path, "wb"))  # noqa: SIM115
                self._tlog = TlogWriter(fh)
            for url in self.urls:
                claim_udp_port(url)
                try:
                    conn = mavutil.mavlink_connection(url, source_system=SYSTEM_ID,
                                                      source_component=COMPONENT_ID,
                                                      autoreconnect=True)
                except Exception as e:  # pymavlink raises bare OSErrors and ValueErrors
                    raise LinkError(f"cannot open {url}: {e}") from e
                self._stack.callback(conn.close)
                if self.key is not None:
                    setup_signing(conn, self.key)
                self._conns.append(conn)
                if getattr(conn, "fd", None) is not None:
                    self._watch(conn)
                    self._stack.callback(self._unwatch, conn)
        except BaseException:
            await self._stack.aclose()
            raise
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self._stack.aclose()

    def _watch(self, conn: Any) -> None:
        asyncio.get_running_loop().add_reader(conn.fd, self._readable, conn)
        self._fds[id(conn)] = conn.fd

    def _unwatch(self, conn: Any) -> None:
        fd = self._fds.pop(id(conn), None)
        if fd is not None:
            asyncio.get_running_loop().remove_reader(fd)

    def _tcp_closed(self, conn: Any) -> bool:
        """pymavlink's ``tcpin`` swaps its descriptor on accept and never notices a client
        that hung up: detect that, go back to listening."""
        port = getattr(conn, "port", None)
        if not hasattr(conn, "listen") or port is None:
            return False
        try:
            if port.recv(1, socket.MSG_PEEK) != b"":
                return False
        except (BlockingIOError, InterruptedError):
            return False
        except OSError:
            pass
        port.close()
        conn.port = None
        conn.fd = conn.listen.fileno()
        return True

    def _readable(self, conn: Any) -> None:
        if not self._tcp_closed(conn):
            self._receive(conn)
        if self._fds.get(id(conn)) != conn.fd:  # tcpin accepted or lost its client
            self._unwatch(conn)
            self._watch(conn)

    def _receive(self, conn: Any) -> None:
        v = self.vehicle
        while True:
            try:
                m = conn.recv_msg()
            except OSError:
                break
            if m is None:
                break
            if m.get_type() == "BAD_DATA":
                continue
            self._routes[(m.get_srcSystem(), m.get_srcComponent())] = conn
            if v.deliver(m) and self._tlog is not None:
                self._tlog.write(v.now_s, m)
            if m.get_type() == "STATUSTEXT":  # ArduPilot routes a component's texts onward
                for other in self._conns:
                    if other is not conn:
                        with contextlib.suppress(OSError):
                            other.write(m.get_msgbuf())
        self._flush()

    def _flush(self) -> None:
        v = self.vehicle
        for t_s, to, msg in v.take_outbox_timed():
            conns = self._conns if to is None or to not in self._routes else [self._routes[to]]
            for conn in conns:
                with contextlib.suppress(OSError):
                    conn.mav.send(msg)
            if self._tlog is not None:  # stamped when sent, not when the loop got to it
                self._tlog.write(t_s, msg)

    def hold(self, until_s: float | None = None) -> None:
        """Stop the simulated clock (the vehicle still answers what it receives), first
        running it on to ``until_s`` if given: a flight started from a held clock at a fixed
        simulated time is the same flight whatever the wall clock did before."""
        self._held = True
        if until_s is not None:
            self.vehicle.advance_to(until_s)
            self._flush()

    def release(self) -> None:
        """Let the simulated clock run with the wall clock again."""
        self._held = False

    def local_port(self, index: int = 0) -> int:
        """The port connection ``index`` listens on (a ``udpin:``/``tcpin:`` URL with port 0
        gets one from the system: no other test or process can take it first)."""
        conn = self._conns[index]
        sock = getattr(conn, "listen", None) or conn.port
        return int(sock.getsockname()[1])

    def bound_url(self, index: int = 0) -> str:
        """URL ``index`` as served: a ``udpin:``/``tcpin:`` port 0 replaced by its port."""
        url = self.urls[index]
        kind, _, rest = url.partition(":")
        host, _, port = rest.rpartition(":")
        if kind in ("udpin", "tcpin") and port == "0":
            return f"{kind}:{host}:{self.local_port(index)}"
        return url

    @contextlib.asynccontextmanager
    async def running(self) -> AsyncIterator[VehicleServer]:
        """:meth:`run` in a task for the body of the ``async with``."""
        stop = asyncio.Event()
        task = asyncio.create_task(self.run(stop))
        try:
            yield self
        finally:
            stop.set()
            await task

    async def run(self, stop: asyncio.Event,
                  on_tick: Callable[[SimVehicle], None] | None = None) -> None:
        """Advance the simulated clock with the wall clock until ``stop`` is set (or
        ``max_sim_s`` of simulated time have passed)."""
        loop = asyncio.get_running_loop()
        v = self.vehicle
        wall0, sim0 = loop.time(), v.now_s
        while not stop.is_set():
            if self._held:  # the clock stands; messages are still answered
                wall0, sim0 = loop.time(), v.now_s
            target = sim0 + (loop.time() - wall0) * self.speedup
            if target - v.now_s > 1.0:  # behind (a slow machine): do not try to catch up
                wall0 += (target - v.now_s - 1.0) / self.speedup
                target = v.now_s + 1.0
            v.advance_to(target)
            self._flush()
            if on_tick is not None:
                on_tick(v)
            if self.max_sim_s is not None and v.now_s >= self.max_sim_s:
                return
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(stop.wait(), self.tick_s)
