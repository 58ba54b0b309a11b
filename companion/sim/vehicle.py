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
  (512) for HOME_POSITION, AUTOPILOT_VERSION and the streamed messages,
  PREFLIGHT_REBOOT_SHUTDOWN (246, param1 1: reboot, refused armed; silent
  :data:`REBOOT_DOWN_S`); the SET_MODE message;
- on the ground it stands at the scenario's ``home.heading`` (else facing the first waypoint
  of the first mission it stores, latched) and reports it as ArduPlane reports its yaw;
- flight: arming in AUTO launches the aircraft from home at cruise airspeed along that heading
  (a hand launch), NAV_TAKEOFF climbs straight ahead until above its altitude,
  NAV_WAYPOINT / NAV_LOITER_TURNS / DO_CHANGE_SPEED / DO_JUMP are flown by
  :class:`~companion.autopilot.mission_runner.AutoFlight` (the point mass; with the scenario's
  ``model: rigid-body`` the rigid body, ``rigid_body_mission.RigidBodyFlight``, takes AUTO over
  past the takeoffs); the end of the mission (or any other NAV command) switches to RTL: home
  at ``ALT_HOLD_RTL``, then a loiter of ``WP_LOITER_RAD``;
  LOITER circles where the aircraft is. An upload accepted in AUTO replaces the live mission and
  keeps the current index; a mission shorter than that index ends in RTL;
- MISSION_CURRENT at 1 Hz, MISSION_ITEM_REACHED, GLOBAL_POSITION_INT / ATTITUDE / VFR_HUD at
  ``telemetry_hz`` (settable per message), HOME_POSITION every 5 s, EKF_STATUS_REPORT at 1 Hz
  (uninitialised until home is set, then what a settled ArduPlane EKF3 on the ground reports),
  ADSB_VEHICLE at 1 Hz per scripted intruder;
- a STATUSTEXT from a component on one link (the companion's) is routed to the other links, as
  ArduPilot routes it to the ground station;
- the scenario's link faults (seeded drops, duplicates, outages) and reboots (the transfer in
  flight is forgotten, the stored mission is what the non-atomic writes left), and its turns
  on the ground (``turns``: to a heading or by degrees, at a time since boot, the first
  arming or a mission upload's end; a vehicle in the air is not turned).

All timers run on the simulated clock; :class:`VehicleServer` runs it ``speedup`` times faster
than the wall clock over pymavlink connections (``udpin:``/``udpout:``/``tcpin:`` URLs).

The vehicle is put together from one module per concept: :mod:`~companion.sim.modes`,
:mod:`~companion.sim.parameters`, :mod:`~companion.sim.commands`,
:mod:`~companion.sim.telemetry`, :mod:`~companion.sim.adsb`, :mod:`~companion.sim.faults`
(link faults and reboots), :mod:`~companion.sim.flight` (the mission→flight translation),
:mod:`~companion.sim.tlog` (the log writer) and :mod:`~companion.sim.server` (the asyncio
server); this module holds the message dispatch and the clock, and keeps every public name.
"""

from __future__ import annotations

import math
import random
from collections.abc import Mapping
from typing import Any

from companion.autopilot.storage import Refusal, ardupilot_stored_list
from companion.errors import InputError
from companion.link import codec
from companion.mission.convert import Home
from companion.mission.messages import (
    Ack,
    ClearAll,
    Count,
    Item,
    MissionResult,
    SetCurrent,
    WritePartialList,
)
from companion.mission.model import MissionType, f32
from companion.sim.adsb import AdsbMixin
from companion.sim.ardupilot_mission import Address, ArduPilotMissionVehicle
from companion.sim.commands import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    CommandsMixin,
)
from companion.sim.faults import REBOOT_DOWN_S, FaultsMixin
from companion.sim.flight import PHYSICS_HZ, Flight, FlightMixin, loiter_items
from companion.sim.modes import Mode, ModesMixin
from companion.sim.parameters import DEFAULT_PARAMS, ParametersMixin
from companion.sim.scenario import Reboot, Scenario, Turn
from companion.sim.server import VehicleServer, claim_udp_port
from companion.sim.telemetry import COMPONENT_ID, SYSTEM_ID, TELEMETRY, TelemetryMixin
from companion.sim.tlog import TLOG_EPOCH_US, TlogWriter

__all__ = [
    "COMPONENT_ID", "DEFAULT_PARAMS", "MAV_RESULT_ACCEPTED", "MAV_RESULT_DENIED",
    "MAV_RESULT_FAILED", "MAV_RESULT_TEMPORARILY_REJECTED", "MAV_RESULT_UNSUPPORTED",
    "PHYSICS_HZ", "REBOOT_DOWN_S", "SYSTEM_ID", "TLOG_EPOCH_US", "Mode", "SimVehicle",
    "TlogWriter", "VehicleServer", "claim_udp_port", "loiter_items",
]

mavlink = codec.mavlink


class SimVehicle(CommandsMixin, ModesMixin, ParametersMixin, FlightMixin, FaultsMixin,
                 TelemetryMixin, AdsbMixin):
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
        self.flight: Flight | None = None
        self.takeoffs: dict[int, float] = {}
        self.reached_sent = 0
        self.down_until: float | None = None
        self.reboots_left: list[Reboot] = list(scenario.reboots)
        self.uploads_started = 0
        #: simulated time each upload was stored (its final ACK accepted), in order
        self.uploads_stored: list[float] = []
        self.turns_left: list[Turn] = list(scenario.turns)
        # the heartbeat first: a log reader learns who the vehicle is before anything else
        self.intervals_s = {"HEARTBEAT": 1.0, "MISSION_CURRENT": 1.0, "HOME_POSITION": 5.0,
                            "ADSB_VEHICLE": 1.0, "EKF_STATUS_REPORT": 1.0}
        self.intervals_s.update({name: 1.0 / telemetry_hz for name in TELEMETRY})
        self._default_intervals_s = dict(self.intervals_s)
        self.due_s = {name: boot_s for name in self.intervals_s}
        self.events: list[str] = []  #: what happened, for logs (reboots, mode changes)
        self._enc = mavlink.MAVLink(None, srcSystem=SYSTEM_ID, srcComponent=COMPONENT_ID)
        #: the heading on the ground (:meth:`ground_heading_rad`; None: not latched yet)
        self.heading_rad = (None if scenario.heading_deg is None
                            else math.radians(scenario.heading_deg))
        self.ground_heading_rad()

    # --- the link, with the scenario's faults (faults.py drops and duplicates) ------------------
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
                if isinstance(msg, (Item, Count)) and \
                        out.message.mission_type == MissionType.MISSION:
                    self.uploads_stored.append(self.now_s)  # (partial writes too)
                self._mission_changed()
        if isinstance(msg, Count) and self.mission.upload is not None and \
                self.mission.upload is not before:
            self.uploads_started += 1
        if isinstance(msg, SetCurrent) and self.flight is not None \
                and self.mode == Mode.AUTO:
            self._goto_seq(self.mission.current_seq)

    def _send_mission(self, msg: Any, to: Address) -> None:
        self.send(codec.encode(self._enc, msg, to), to)

    # --- time -----------------------------------------------------------------------------------
    def advance_to(self, t_s: float) -> None:
        """Run the clock to ``t_s`` in physics steps, with every timer due on the way."""
        dt = 1.0 / PHYSICS_HZ
        while self.now_s + dt <= t_s + 1e-9:
            self.now_s += dt
            if self.flight is not None:
                self.flight.step()
                self._after_physics()
            self._timers()

    def _turn_due_s(self, turn: Turn) -> float | None:
        """When ``turn`` is due on the simulated clock (None: its clock has not started)."""
        if turn.clock == "armed":
            start = self.armed_at_s
        elif turn.clock == "uploaded":
            start = self.uploads_stored[turn.upload - 1] \
                if len(self.uploads_stored) >= turn.upload else None
        else:
            start = 0.0
        return None if start is None else start + turn.at_s

    def _turn(self, turn: Turn) -> None:
        """Turn the vehicle on the ground (the scenario's ``turns``); in the air, not."""
        if self.flight is not None:
            self.events.append(f"{self.now_s:.2f} not turned: in the air")
            return
        deg = turn.heading_deg if turn.heading_deg is not None else \
            math.degrees(self.ground_heading_rad()) + (turn.by_deg or 0.0)
        self.heading_rad = math.radians(deg % 360.0)
        self.events.append(f"{self.now_s:.2f} turned on the ground to {deg % 360.0:.1f}°")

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
        for turn in list(self.turns_left):
            if (at := self._turn_due_s(turn)) is not None and now >= at:
                self.turns_left.remove(turn)
                self._turn(turn)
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
