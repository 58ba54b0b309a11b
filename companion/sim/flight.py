"""The mission→flight translation of the simulated vehicle: launching, AUTO through
:class:`~companion.autopilot.mission_runner.AutoFlight` (the point mass) or, with the
scenario's ``model: rigid-body``, the point mass through the launch and the takeoffs and then
:class:`~companion.autopilot.rigid_body_mission.RigidBodyFlight` (handed over as the forecast
does, :func:`~companion.autopilot.predict.hand_over`), RTL and LOITER circles (the point mass),
mission changes in flight and MISSION_ITEM_REACHED (part of
:class:`~companion.sim.vehicle.SimVehicle`)."""

from __future__ import annotations

import math

from companion.autopilot.flight_model import AircraftState
from companion.autopilot.mission_runner import AutoFlight, Jump, NavWaypoint
from companion.autopilot.mission_runner import MissionItem as FlightItem
from companion.autopilot.predict import (
    RIGID_BODY,
    climbing,
    facing_first,
    flight_items,
    hand_over,
    launch,
    place_takeoffs,
)
from companion.autopilot.rigid_body_mission import RigidBodyFlight
from companion.errors import InputError
from companion.link import codec
from companion.mission.messages import StatusText
from companion.sim.modes import Mode

PHYSICS_HZ = 50.0

#: what the vehicle flies: the point mass, or (AUTO past the takeoffs) the rigid body
Flight = AutoFlight | RigidBodyFlight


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


class FlightMixin:
    """Flight of :class:`~companion.sim.vehicle.SimVehicle` in its modes."""

    def _status(self, text: str, severity: int = 6) -> None:
        self.events.append(f"{self.now_s:.2f} {text}")
        self.send(codec.encode(self._enc, StatusText(text, severity), (0, 0)), None)

    def ground_heading_rad(self) -> float:
        """Where the vehicle points on the ground, what it reports there (ATTITUDE yaw,
        GLOBAL_POSITION_INT.hdg, VFR_HUD.heading, as ArduPlane reports its AHRS yaw) and the
        course it launches along: the scenario's ``home.heading``, else facing the first
        waypoint of the first mission it stored that has one (latched then: a vehicle on the
        ground does not turn when its mission changes); north before any."""
        if self.heading_rad is None:
            self.heading_rad = facing_first(self._flight_items()[0])
        return 0.0 if self.heading_rad is None else self.heading_rad

    def _maybe_launch(self) -> None:
        if not self.armed or self.flight is not None or self.mode == Mode.MANUAL:
            return
        items, takeoffs = self._flight_items()
        first = self.mission.current_seq if self.mission.current_seq > 0 else 1
        start = launch(items, first, self.now_s, self.flight_params(), self.ground_heading_rad())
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
        self._maybe_hand_over()
        return True

    def _maybe_hand_over(self) -> None:
        """With the scenario's ``model: rigid-body``, the rigid body takes AUTO over from the
        point mass once the NAV item flown is no NAV_TAKEOFF (at the launch when there is
        none), as the forecast does; its navigation is new (its MISSION_ITEM_REACHED counted
        from none)."""
        f = self.flight
        if (self.scenario.model == RIGID_BODY and isinstance(f, AutoFlight) and not f.completed
                and not climbing(f)):
            self.flight = hand_over(f, self.params)
            self.reached_sent = 0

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
        self.ground_heading_rad()  # a vehicle first given a mission stands facing it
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
        else:
            self._maybe_hand_over()
