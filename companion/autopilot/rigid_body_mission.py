"""AUTO missions flown by the rigid-body plane (``rigid_body``) under ArduPlane's TECS
(``tecs``): the closed loop of ArduPlane's main loop at 50 Hz.

The navigation is ``mission_runner``'s own (``AutoFlight.navigate_at``: L1, the circle
controller, the mission logic and the altitude target, at 10 Hz) fed the rigid body's state;
its roll demand becomes ``nav_roll`` and its target altitude TECS's height demand, with the
mission's airspeed as TECS's speed demand. Each 50 Hz loop, as ArduPlane's scheduler orders
it (``Plane.cpp``'s task table: the fast tasks ``stabilize`` and ``set_servos`` before the
scheduled ones): the attitude loops on the demands the loops before left
(``rigid_body.control_step``), then TECS's 50 Hz estimates (``update_50hz``), the 10 Hz
navigation and TECS's pitch and throttle (``update_pitch_throttle``, ``nav_pitch`` inside
PTCH_LIM_MIN/MAX_DEG) for the next loop, then the physics until it (``rigid_body.advance``)
with the servos held.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from companion.autopilot import rigid_body as rb
from companion.autopilot import tecs
from companion.autopilot.flight_model import AircraftState, Airframe, slot_writer
from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.mission_runner import (
    NAV_HZ,
    AutoFlight,
    FlightResult,
    ItemReached,
    MissionItem,
    Takeoff,
    TrackSample,
)
from companion.planning.atmosphere import eas2tas

LOOP_HZ = 50.0
#: ``rigid_body.AttitudeDemand(*values)``, written into its slots (``flight_model.slot_writer``:
#: once a loop)
_new_demand = slot_writer(rb.AttitudeDemand)
#: the point-mass airframe whose airspeed convention the navigation reads (``AutoFlight``'s
#: default), built once: :func:`aircraft_state` runs every loop
_NAV_AIRFRAME = Airframe()
#: the loops between two navigation updates; a loop's length
NAV_EVERY, _DT = round(LOOP_HZ / NAV_HZ), 1.0 / LOOP_HZ


def body_from(state: AircraftState, home_amsl_m: float, model: rb.PlaneModel = rb.PLANE,
              airframe: Airframe | None = None) -> rb.BodyState:
    """A point-mass state (``AircraftState``: position, heading, airspeed, climb, roll) as the
    rigid body in trimmed flight: its true airspeed along the path and, banked, in the steady
    coordinated turn of that bank (``rigid_body.turn_rates``: the load factor cos γ / cos φ
    and the body rates of the course turning at g·tan φ / V), the nose at that trim's angle
    of attack above the path (about the wings' axis), the servos at the trim. Wings level it
    is the level trim (no rates, 1 g)."""
    af = airframe or _NAV_AIRFRAME
    tas = state.tas_mps(home_amsl_m, af)
    eas = tas / eas2tas(home_amsl_m + state.up_m)
    gamma = math.asin(max(-1.0, min(1.0, state.climb_rate_mps / tas)))
    roll = state.roll_rad
    trim = rb.level_trim(eas, home_amsl_m + state.up_m, model)
    gyro = (0.0, 0.0, 0.0)
    if roll:
        # the rates depend on the pitch, the pitch on the trim's angle of attack: three
        # passes settle it (the angle of attack moves by hundredths of a degree the third)
        for _ in range(3):
            n, gyro = rb.turn_rates(roll, gamma + trim.alpha_rad * math.cos(roll), tas, gamma)
            trim = rb.level_trim(eas, home_amsl_m + state.up_m, model, n, gyro)
    vh = tas * math.cos(gamma)
    velocity = (vh * math.cos(state.heading_rad), vh * math.sin(state.heading_rad),
                -tas * math.sin(gamma))
    # the angle of attack lies about the body's y axis, which the bank tilts: the nose is
    # raised above the path by α·cos φ and swung into the turn by α·sin φ
    return rb.BodyState.from_euler(
        state.t_s, (state.north_m, state.east_m, -state.up_m), velocity,
        roll, gamma + trim.alpha_rad * math.cos(roll),
        state.heading_rad + trim.alpha_rad * math.sin(roll), gyro_rad_s=gyro,
        surfaces=rb.Surfaces(0.0, trim.elevator, 0.0, trim.throttle), home_amsl_m=home_amsl_m)


def aircraft_state(body: rb.BodyState, airframe: Airframe | None = None) -> AircraftState:
    """The rigid body as the navigation sees it: position, course and speed over the ground
    (the airspeed set so that the point-mass airframe's true airspeed is it, as
    ``mission_runner`` computes the velocity), climb rate, roll."""
    af = airframe or _NAV_AIRFRAME
    vn, ve, vd = body.velocity_ned_mps
    speed = math.sqrt(vn * vn + ve * ve + vd * vd)
    pn, pe, pd = body.position_ned_m
    tas_per_eas = af.airspeed_ratio * body.eas2tas
    return AircraftState(body.t_s, pe, pn, -pd, math.atan2(ve, vn), max(1.0, speed / tas_per_eas),
                         climb_rate_mps=-vd, roll_rad=body.euler_rad[0])


class RigidBodyFlight:
    """AUTO flown by the rigid body one ArduPlane loop (50 Hz) at a time: the stepping form
    of :func:`fly_mission`, with the interface the simulated vehicle flies
    ``mission_runner.AutoFlight`` by (``step``, ``state``, ``reached``, ``completed``,
    ``current``, ``current_seq``, ``sample``, ``set_current``, ``replace_items``, ``params``,
    ``airframe``).

    :meth:`step` is one loop as ArduPlane's scheduler orders it (the module docstring): the
    attitude loops on the demands the loops before left, TECS's 50 Hz estimates, every fifth
    loop (not the first) the 10 Hz navigation from the state the loop began in and TECS's
    pitch and throttle, then the physics until the next loop. When that navigation reaches the
    last NAV item the loop stops there (``completed``; the body is not advanced) and later
    steps do nothing, as ``AutoFlight``'s. ``state`` is the body as the navigation sees it
    (:func:`aircraft_state`). The arguments are :func:`fly_mission`'s; the attitude loops' and
    TECS's parameters are read once, here."""

    def __init__(self, items: Sequence[MissionItem], start: AircraftState,
                 params: ArduPlaneParams, autopilot_params: Mapping[str, float] | None = None,
                 *, seq_offset: int = 0, model: rb.PlaneModel = rb.PLANE, first: int = 0,
                 navigation: AutoFlight | None = None) -> None:
        raw = dict(autopilot_params or {})
        self.model = model
        self._gains = gains = rb.AttitudeGains.from_params(raw)
        self._tecs_params = tp = tecs.TecsParams.from_params(raw)
        self._pitch_lo = math.radians(float(raw.get("PTCH_LIM_MIN_DEG", -20.0)))
        self._pitch_hi = math.radians(float(raw.get("PTCH_LIM_MAX_DEG", 25.0)))
        if navigation is None:
            nav = AutoFlight(items, start, params, seq_offset=seq_offset, physics_hz=LOOP_HZ,
                             first=first)
        elif navigation.dt_s != 1.0 / LOOP_HZ:
            raise ValueError(f"the navigation handed over steps at {1.0 / navigation.dt_s:g} "
                             f"Hz, not the loop's {LOOP_HZ:g} Hz")
        else:
            nav = navigation
        self.navigation = nav
        body = body_from(start, params.home_amsl_m, model)
        roll, pitch, _ = body.euler_rad
        demand = rb.AttitudeDemand(nav.command.roll_rad, pitch, body.surfaces.throttle)
        self.body, self._ctrl = rb.trimmed(body, demand, gains, model)
        ts = tecs.start(start.up_m, start.climb_rate_mps,
                        self.body.sensor_eas_mps * self.body.eas2tas, pitch, tp)
        self._tecs = tecs.update_pitch_throttle(ts, _height_demand_m(nav),
                                                nav.auto.speed_target, start.up_m,
                                                self.body.eas2tas, roll, demand.roll_rad, tp)
        self._k = 0
        self._halted = False
        self._seen: tuple[rb.BodyState, AircraftState] | None = None

    airframe = _NAV_AIRFRAME  #: whose airspeed convention ``state`` follows

    @property
    def state(self) -> AircraftState:
        """The body as the navigation sees it (:func:`aircraft_state`, worked out once a
        body)."""
        seen = self._seen
        if seen is None or seen[0] is not self.body:
            seen = self._seen = (self.body, aircraft_state(self.body))
        return seen[1]

    @property
    def params(self) -> ArduPlaneParams:
        return self.navigation.params

    @params.setter
    def params(self, value: ArduPlaneParams) -> None:
        self.navigation.params = value

    @property
    def reached(self) -> list[ItemReached]:
        return self.navigation.reached

    @property
    def completed(self) -> bool:
        return self.navigation.completed

    @property
    def current(self) -> int:
        return self.navigation.current

    @property
    def current_seq(self) -> int:
        return self.navigation.current_seq

    def sample(self) -> TrackSample:
        return _sample(self.body, self.state, self.navigation.current_seq)

    def set_current(self, index: int) -> bool:
        """``AutoFlight.set_current`` from where the body is now."""
        self.navigation.state = self.state
        if not self.navigation.set_current(index):
            return False
        self._halted = False
        return True

    def replace_items(self, items: Sequence[MissionItem]) -> bool:
        """``AutoFlight.replace_items`` from where the body is now."""
        self.navigation.state = self.state
        if not self.navigation.replace_items(items):
            return False
        self._halted = False
        return True

    def step(self) -> None:
        """One 50 Hz loop (the class docstring)."""
        if self._halted:
            return
        nav, body, tp = self.navigation, self.body, self._tecs_params
        navigated = self._k % NAV_EVERY == 0 and self._k > 0
        self._k += 1
        # the fast tasks first (stabilize, set_servos): the attitude loops on the demands
        # the scheduled tasks of the loops before left; what the AHRS reads, read once
        ts = self._tecs
        demand = _new_demand((nav.command.roll_rad,
                              min(max(ts.pitch_dem_rad, self._pitch_lo), self._pitch_hi),
                              ts.throttle_dem))
        roll, pitch, _ = body.euler_rad
        p, q, _ = body.gyro_rad_s
        eas = body.sensor_eas_mps
        ratio = body.eas2tas
        out, self._ctrl = rb.attitude_loops(roll, pitch, p, q, eas, ratio, self._ctrl, demand,
                                            self._gains)
        ax = rb.specific_force_body_mps2(body, self.model)[0]
        ts = tecs.update_50hz(ts, -body.velocity_ned_mps[2], eas, ratio,
                              ax + body.dcm[6] * 9.80665, tp, _DT, 1.0 / NAV_HZ)
        if navigated:  # the navigation's view of the loop's start
            state = self.state
            nav.navigate_at(state)
            if nav.completed:
                self._tecs = ts
                self._halted = True
                return
            ts = tecs.update_pitch_throttle(ts, _height_demand_m(nav), nav.auto.speed_target,
                                            state.up_m, ratio, roll, nav.command.roll_rad, tp)
        self._tecs = ts
        self.body = rb.advance(body, out.surfaces(), _DT, self.model)


def fly_mission(items: Sequence[MissionItem], start: AircraftState, params: ArduPlaneParams,
                autopilot_params: Mapping[str, float] | None = None, *, seq_offset: int = 0,
                model: rb.PlaneModel = rb.PLANE, sample_hz: float = 10.0,
                max_time_s: float = 3600.0, first: int = 0,
                navigation: AutoFlight | None = None) -> FlightResult:
    """Fly ``items`` from ``start`` (trimmed, :func:`body_from`) until the last NAV item is
    reached or ``max_time_s``, to the first NAV item at or after ``first`` first (a flight
    handed over in the air, the items before it already flown: the leg to it starts where
    ``start`` is, without cross-tracking, as ArduPlane's first leg after a takeoff does);
    ``autopilot_params`` (ArduPlane's names) set the attitude loops' and TECS's parameters
    (``plane.parm``'s and the firmware's otherwise). :class:`RigidBodyFlight` stepped,
    sampled at ``sample_hz`` before the loops it falls on and once more at the end.

    ``navigation``: a flight handed over in the middle of a leg keeps its mission state
    (an ``AutoFlight`` flown up to ``start``, e.g. the point mass's, which it goes on
    updating: pass a copy to keep the original): the leg from the item reached with its
    cross-tracking, the L1 and altitude-target state; ``items``, ``first`` and
    ``seq_offset`` are then its own. The result's ``reached`` are the items reached after the
    handover."""
    flight = RigidBodyFlight(items, start, params, autopilot_params, seq_offset=seq_offset,
                             model=model, first=first, navigation=navigation)
    reached_before = len(flight.reached)
    every_sample = max(1, round(LOOP_HZ / sample_hz))
    track: list[TrackSample] = []
    for k in range(int(math.ceil(max_time_s * LOOP_HZ))):
        if k % every_sample == 0:
            track.append(flight.sample())
        flight.step()
        if flight.completed:
            track.append(flight.sample())
            break
    return FlightResult(tuple(track), tuple(flight.reached[reached_before:]), flight.completed)


def _height_demand_m(nav: AutoFlight) -> float:
    """TECS's height demand: the navigation's altitude target; in a NAV_TAKEOFF the takeoff's
    altitude (``do_takeoff``: next_WP_loc's), where the navigation's own target is the height
    the plane is at (the point mass climbs a takeoff at its takeoff angle instead: with that
    demand the rigid body never climbed, and a takeoff after a waypoint was never reached)."""
    item = nav.auto.mission.items[nav.current]
    return item.position[2] if isinstance(item, Takeoff) else nav.auto.tecs.hgt_in_m


def _sample(body: rb.BodyState, state: AircraftState, seq: int) -> TrackSample:
    vn, ve, vd = body.velocity_ned_mps
    return TrackSample(state.t_s, state.east_m, state.north_m, state.up_m, ve, vn, -vd,
                       state.roll_rad, seq)
