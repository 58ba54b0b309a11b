"""Fly a mission the way ArduPlane's AUTO mode does, in the point-mass model.

Items are ``NavWaypoint`` (MAV_CMD_NAV_WAYPOINT, ENU metres about home, param2 acceptance and
param3 pass radius), ``Takeoff`` (MAV_CMD_NAV_TAKEOFF: the course held, a climb to its altitude),
``LoiterTurns`` (MAV_CMD_NAV_LOITER_TURNS, flown by ArduPlane's circle controller:
``verify_loiter_turns``, ``loiter_angle_update``, ``update_loiter``),
``ChangeSpeed`` (MAV_CMD_DO_CHANGE_SPEED) and ``Jump`` (MAV_CMD_DO_JUMP).
As in AP_Mission (``advance_current_nav_cmd``), the DO commands passed on the way from a
completed NAV command to the next one start as that next one starts, i.e. the DO commands that
follow a NAV command run once it is reached; a DO_JUMP redirects the search for the next NAV
command (skipping what follows the jump) until its repeat count is used up. The navigation
runs at ArduPlane's 10 Hz (``navigate``), the airframe at ``physics_hz``.
The first leg starts from the start position without cross-tracking, as after a takeoff.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion.autopilot import guidance as gd
from companion.autopilot.flight_model import CALM, AircraftState, Airframe, Command, Wind, step
from companion.errors import InputError
from companion.geometry.vec import Vec3, vec
from companion.planning.atmosphere import eas2tas

NAV_HZ = 10.0


@dataclass(frozen=True, slots=True)
class NavWaypoint:
    """MAV_CMD_NAV_WAYPOINT at ``position`` (east, north, up metres; up relative to home)."""

    position: Vec3
    acceptance_m: float = 0.0  #: param2
    pass_m: float = 0.0  #: param3

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", vec(self.position))
        if not all(math.isfinite(c) for c in self.position):
            raise InputError("waypoint position must be finite", field="position")
        for name in ("acceptance_m", "pass_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise InputError(f"must be a number ≥ 0, got {v}", field=name)


@dataclass(frozen=True, slots=True)
class Takeoff(NavWaypoint):
    """MAV_CMD_NAV_TAKEOFF as ArduPlane flies it (``do_takeoff``, ``verify_takeoff``): the
    launch course held (``position`` is a point far ahead on it), climbing at the airframe's
    takeoff climb angle; done once above ``position[2]`` (the takeoff altitude), wherever that
    is. The next leg then starts where the aircraft is, without cross-tracking
    (``next_wp_crosstrack = false``: "otherwise we can end up doing too sharp a turn")."""


@dataclass(frozen=True, slots=True)
class LoiterTurns:
    """MAV_CMD_NAV_LOITER_TURNS about ``position`` as ArduPilot stores it (``AP_Mission``):
    ``turns`` whole (up to 255) or, below one, in 1/256 turn; ``radius_m`` whole metres (above
    255 m in tens); ``ccw`` from a negative param3; ``xtrack`` from param4 > 0 (the next leg
    starts where the loiter ends, not at the centre). Use :meth:`from_params`."""

    position: Vec3
    turns: float
    radius_m: float
    ccw: bool = False
    xtrack: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", vec(self.position))
        if not all(math.isfinite(c) for c in self.position):
            raise InputError("loiter centre must be finite", field="position")
        for name in ("turns", "radius_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise InputError(f"must be a number ≥ 0, got {v}", field=name)

    @classmethod
    def from_params(cls, position: Sequence[float], param1: float, param3: float,
                    param4: float) -> LoiterTurns:
        """From the MAVLink item's params, quantised the way ArduPilot keeps them."""
        if not all(math.isfinite(v) for v in (param1, param3, param4)):
            raise InputError("LOITER_TURNS params must be finite", field="param1")
        if 0.0 < param1 < 1.0:
            turns = int(param1 * 256.0) / 256.0
        else:
            turns = float(int(max(0.0, min(255.0, param1))))
        r = abs(param3)
        radius = float(int(r)) if r <= 255.0 else float(int(min(255.0, r * 0.1)) * 10)
        return cls(tuple(position), turns, radius, param3 < 0.0, param4 > 0.0)


@dataclass(frozen=True, slots=True)
class ChangeSpeed:
    """MAV_CMD_DO_CHANGE_SPEED (airspeed): ``speed_mps`` within AIRSPEED_MIN..MAX, or −2 for
    the cruise airspeed again; anything else is ignored, as ArduPlane does."""

    speed_mps: float


@dataclass(frozen=True, slots=True)
class Jump:
    """MAV_CMD_DO_JUMP to item ``target`` (an index into the item list), ``repeat`` times
    (−1: for ever)."""

    target: int
    repeat: int


@dataclass(frozen=True, slots=True)
class OtherCommand:
    """A DO or CONDITION command the model does not act on; it keeps indices equal to seqs."""

    command: int


NavItem = NavWaypoint | LoiterTurns
MissionItem = NavWaypoint | LoiterTurns | ChangeSpeed | Jump | OtherCommand

#: the MAV_CMD numbers of the NAV commands the model flies
NAV_WAYPOINT, NAV_LOITER_TURNS = 16, 18


def nav_item(command: int, param1: float, param2: float, param3: float, param4: float,
             position: Sequence[float]) -> NavItem:
    """The model's item for a NAV_WAYPOINT or NAV_LOITER_TURNS at ``position`` (ENU metres,
    up above home), its params as the vehicle stores them."""
    if command == NAV_WAYPOINT:
        return NavWaypoint(tuple(position), max(0.0, param2), max(0.0, param3))
    if command == NAV_LOITER_TURNS:
        return LoiterTurns.from_params(position, param1, param3, param4)
    raise InputError(f"command {command} is not a NAV command the model flies",
                     field="command")


@dataclass(frozen=True, slots=True)
class TrackSample:
    t_s: float
    east_m: float
    north_m: float
    up_m: float
    v_east_mps: float
    v_north_mps: float
    v_up_mps: float
    roll_rad: float
    seq: int  #: the current mission item

    @property
    def position(self) -> Vec3:
        return (self.east_m, self.north_m, self.up_m)


@dataclass(frozen=True, slots=True)
class ItemReached:
    """MISSION_ITEM_REACHED: item ``seq`` reached at ``t_s``, ``distance_m`` (horizontal) from
    its position; ``passed`` when by the finish line rather than the acceptance radius."""

    t_s: float
    seq: int
    distance_m: float
    passed: bool


@dataclass(frozen=True, slots=True)
class FlightResult:
    track: tuple[TrackSample, ...]
    reached: tuple[ItemReached, ...]
    completed: bool  #: every NAV item was reached before the time limit


def _ne(p: Sequence[float]) -> gd.NE:
    return (p[1], p[0])


def _bearing_cd(a: gd.NE, b: gd.NE) -> int:
    """Bearing a → b in whole centidegrees 0..35999, as ArduPilot keeps target bearings."""
    return int(math.degrees(gd.bearing_rad(a, b)) * 100.0) % 36000


#: ArduPlane's LOITER_RADIUS_DEFAULT, used when WP_LOITER_RAD is within ±1 m
LOITER_RADIUS_DEFAULT_M = 60.0


@dataclass(slots=True)
class _LoiterProgress:
    """``plane.loiter``: the angle counted (centidegrees), the turns asked for, whether the
    circle was reached (``start_time_ms``) and the turns are still to do
    (``condition_value``)."""

    direction: int = 1
    sum_cd: int = 0
    total_cd: int = 0
    old_bearing_cd: int = 0
    started: bool = False
    turns_pending: bool = True


class _Mission:
    """AP_Mission's walk over the items: the next NAV item, following DO_JUMPs."""

    def __init__(self, items: Sequence[MissionItem]) -> None:
        self.items = tuple(items)
        self.jumps_done: dict[int, int] = {}
        for i, it in enumerate(self.items):
            if isinstance(it, Jump) and not 0 <= it.target < len(self.items):
                raise InputError(f"jump target {it.target} is not an item index",
                                 field=f"items[{i}]")
            if not isinstance(it, (NavWaypoint, LoiterTurns, ChangeSpeed, Jump, OtherCommand)):
                raise InputError(f"unsupported item {it!r}", field=f"items[{i}]")

    def next_nav(self, start: int, consume: bool) -> int | None:
        """Index of the first NAV item at or after ``start``; jumps counted if ``consume``."""
        return self.walk(start, consume)[0]

    def walk(self, start: int, consume: bool) -> tuple[int | None, list[MissionItem]]:
        """The first NAV item at or after ``start`` (jumps followed, and counted if
        ``consume``) and the DO items passed on the way there, in order."""
        i = start
        done = dict(self.jumps_done)
        passed: list[MissionItem] = []
        for _ in range(4 * len(self.items) + 4):
            if i >= len(self.items):
                return None, passed
            it = self.items[i]
            if isinstance(it, (NavWaypoint, LoiterTurns)):
                if consume:
                    self.jumps_done = done
                return i, passed
            if isinstance(it, Jump):
                n = done.get(i, 0)
                if it.repeat < 0 or n < it.repeat:
                    done[i] = n + 1
                    i = it.target
                    continue
            else:
                passed.append(it)
            i += 1
        return None, passed  # a loop of jumps with no NAV item in it


class _Auto:
    """ArduPlane's AUTO mode over NAV_WAYPOINTs: the current leg, its altitude slope and turn
    angle (``set_next_WP``), the L1 and TECS states, the speed target."""

    def __init__(self, mission: _Mission, params: gd.ArduPlaneParams, airframe: Airframe,
                 wind: Wind, start: AircraftState) -> None:
        self.mission, self.params, self.airframe, self.wind = mission, params, airframe, wind
        self.l1 = gd.L1State()
        self.tecs = gd.tecs_start(start.up_m)
        self.speed_target = params.airspeed_cruise_mps
        self.next_wp_crosstrack = False  # no cross-tracking on the first leg (after takeoff)
        self.crosstrack = False
        self.prev_ne: gd.NE = _ne(start.position)
        self.prev_alt = start.up_m
        self.next_ne: gd.NE = self.prev_ne
        self.next_alt = start.up_m
        self.alt_offset = 0.0
        self.turn_angle = 90.0
        self.current = -1
        self.loiter = _LoiterProgress()
        #: the last controller update's bearing from the aircraft to its target, centidegrees
        self.target_bearing_cd = 0
        #: the circle controller has reached this loiter's circle (``reached_loiter_target``,
        #: AP_L1_Control's ``_WPcircle``): set once its circle mode flies, and kept while the
        #: capture law flies again outside the circle (the same loiter updated within 200 ms:
        #: at 10 Hz, for as long as it lasts); cleared by the waypoint law and a new item
        self.circling = False
        self._velocity_key: tuple[AircraftState | None, float, Airframe | None, Wind | None] \
            = (None, math.nan, None, None)
        self._velocity_out = (0.0, 0.0, 0.0, 0.0)

    def start_nav(self, index: int, state: AircraftState,
                  passed: Sequence[MissionItem] = ()) -> None:
        """``start_command`` for a NAV_WAYPOINT or NAV_LOITER_TURNS (``set_next_WP``,
        ``do_loiter_turns``), then the DO commands ``passed`` on the way to it."""
        wp = self.mission.items[index]
        assert isinstance(wp, (NavWaypoint, LoiterTurns))
        self.current = index
        self.loiter = _LoiterProgress()
        self.circling = False
        if isinstance(wp, LoiterTurns):
            self.loiter.direction = -1 if wp.ccw else 1
            self.loiter.total_cd = int(wp.turns * 36000)
        pos_ne = _ne(state.position)
        if isinstance(wp, Takeoff):  # do_takeoff: from here, along the course
            self.prev_ne, self.prev_alt = pos_ne, state.up_m
            self.crosstrack = True
        elif self.next_wp_crosstrack:
            self.prev_ne, self.prev_alt = self.next_ne, self.next_alt
            self.crosstrack = True
        else:
            self.prev_ne, self.prev_alt = pos_ne, state.up_m
            self.next_wp_crosstrack, self.crosstrack = True, False
        self.next_ne, self.next_alt = _ne(wp.position), wp.position[2]
        if gd.past_finish_line(self.prev_ne, self.next_ne, pos_ne):  # "Resetting previous wp"
            self.prev_ne, self.prev_alt = pos_ne, state.up_m
        self.alt_offset = gd.altitude_slope_offset_m(self.prev_alt, self.next_alt, self.params)
        after = self.mission.next_nav(index + 1, consume=False)
        after_ne = None if after is None else _ne(self.mission.items[after].position)
        self.turn_angle = gd.turn_angle_deg(self.prev_ne, self.next_ne, after_ne)
        for do in passed:
            if isinstance(do, ChangeSpeed):
                if do.speed_mps == -2.0:
                    self.speed_target = self.params.airspeed_cruise_mps
                elif self.params.airspeed_min_mps <= do.speed_mps <= self.params.airspeed_max_mps:
                    self.speed_target = do.speed_mps

    def _target(self, wp: NavWaypoint) -> gd.NE:
        """The point flown to: the waypoint, or param3 metres past it along the leg."""
        if wp.pass_m < 1.0 or math.dist(self.prev_ne, self.next_ne) == 0.0:
            return self.next_ne
        brg = gd.bearing_rad(self.prev_ne, self.next_ne)
        pb = float(int(min(255.0, wp.pass_m)))
        return (self.next_ne[0] + pb * math.cos(brg), self.next_ne[1] + pb * math.sin(brg))

    def _velocity(self, state: AircraftState) -> tuple[float, float, float, float]:
        """``state``'s ground velocity (east, north, up) and true airspeed, m/s: worked out
        once per state (one navigation update asks for them up to four times)."""
        home, airframe, wind = self.params.home_amsl_m, self.airframe, self.wind
        key = self._velocity_key
        if key[0] is state and key[1] == home and key[2] is airframe and key[3] is wind:
            return self._velocity_out
        tas = state.tas_mps(home, airframe)
        self._velocity_key = (state, home, airframe, wind)
        self._velocity_out = (*state.velocity_at(tas, wind), tas)
        return self._velocity_out

    def _roll(self, state: AircraftState, lateral_accel_mps2: float) -> float:
        ve, vn, vu, tas = self._velocity(state)
        pitch = math.asin(max(-1.0, min(1.0, vu / tas)))
        return gd.roll_command_rad(lateral_accel_mps2, pitch, state.eas_mps, self.params)

    def _waypoint_law(self, state: AircraftState, target: gd.NE, dt_s: float) -> float:
        """``update_waypoint`` toward ``target`` from the leg start; the roll command."""
        pos_ne = _ne(state.position)
        ve, vn, _, _ = self._velocity(state)
        leg_start = self.prev_ne if self.crosstrack else pos_ne
        out, self.l1 = gd.l1_waypoint(leg_start, target, pos_ne, (vn, ve), state.heading_rad,
                                      self.l1, self.params, dt_s)
        self.target_bearing_cd = _bearing_cd(pos_ne, target)
        self.circling = False
        return self._roll(state, out.lateral_accel_mps2)

    def steer(self, state: AircraftState, dt_s: float) -> tuple[float, ItemReached | None]:
        """One navigation update: the roll command and whether the item is done."""
        wp = self.mission.items[self.current]
        if isinstance(wp, LoiterTurns):
            return self._steer_loiter(wp, state, dt_s)
        assert isinstance(wp, NavWaypoint)
        if isinstance(wp, Takeoff):
            return self._steer_takeoff(wp, state, dt_s)
        return self._steer_waypoint(wp, state, dt_s)

    def _steer_takeoff(self, wp: Takeoff, state: AircraftState, dt_s: float
                       ) -> tuple[float, ItemReached | None]:
        """``verify_takeoff``: hold the course; done above the takeoff altitude, the next leg
        from here without cross-tracking."""
        roll = self._waypoint_law(state, self.next_ne, dt_s)
        if state.up_m <= wp.position[2]:
            return roll, None
        pos_ne = _ne(state.position)
        self.next_ne, self.next_alt = pos_ne, state.up_m
        self.next_wp_crosstrack = False
        return roll, ItemReached(state.t_s, self.current, math.dist(pos_ne, _ne(wp.position)),
                                 False)

    def _steer_waypoint(self, wp: NavWaypoint, state: AircraftState, dt_s: float
                        ) -> tuple[float, ItemReached | None]:
        """``verify_nav_wp``: one L1 update (the roll command) and the acceptance check."""
        params, home = self.params, self.params.home_amsl_m
        pos_ne = _ne(state.position)
        target = self._target(wp)
        roll = self._waypoint_law(state, target, dt_s)
        l1_distance = params.l1_distance_m(
            math.hypot(*self._velocity(state)[:2]))
        wp_dist = math.dist(pos_ne, target)
        max_radius = params.wp_max_radius_m
        if max_radius > 0.0 and math.dist(pos_ne, self.next_ne) > max_radius:
            if gd.past_finish_line(self.prev_ne, target, pos_ne) and wp.pass_m < 1.0:
                self.prev_ne = pos_ne  # turn back for it
            return roll, None
        accept = gd.acceptance_radius_m(wp.acceptance_m, wp.pass_m, params.wp_radius_m,
                                        self.turn_angle, l1_distance,
                                        eas2tas(home + state.up_m))
        if wp_dist <= accept:
            return roll, ItemReached(state.t_s, self.current, wp_dist, False)
        if gd.past_finish_line(self.prev_ne, target, pos_ne):
            return roll, ItemReached(state.t_s, self.current, wp_dist, True)
        return roll, None

    def _loiter_angle_update(self) -> None:
        """``loiter_angle_update``: the angle turned about the centre, from the change of the
        last update's bearing to it, counted once the circle is reached."""
        lp = self.loiter
        if lp.sum_cd == 0 and not self.circling:
            delta = 0
        elif lp.sum_cd == 0:
            delta = 1
        else:
            delta = self.target_bearing_cd - lp.old_bearing_cd
        lp.old_bearing_cd = self.target_bearing_cd
        delta = (delta + 18000) % 36000 - 18000
        lp.sum_cd += delta * lp.direction

    def _steer_loiter(self, wp: LoiterTurns, state: AircraftState, dt_s: float
                      ) -> tuple[float, ItemReached | None]:
        """``verify_loiter_turns``: to the circle as to a waypoint while farther than three
        radii (``update_loiter_update_nav``), then the circle controller; once the turns are
        done and the heading lines up with the next NAV item, done (with the xtrack exit the
        next leg starts here)."""
        params, home = self.params, self.params.home_amsl_m
        lp = self.loiter
        self._loiter_angle_update()
        pos_ne = _ne(state.position)
        radius = wp.radius_m
        if radius <= 1.0:
            radius = abs(params.wp_loiter_radius_m)
            if abs(radius) <= 1.0:
                radius = LOITER_RADIUS_DEFAULT_M
            lp.direction = -1 if wp.ccw or params.wp_loiter_radius_m < 0.0 else 1
        scaled = gd.loiter_radius_m(radius, eas2tas(home + state.up_m), self.speed_target,
                                    params)
        if not lp.started and self.crosstrack and math.dist(pos_ne, self.next_ne) > 3 * scaled:
            roll = self._waypoint_law(state, self.next_ne, dt_s)
        else:
            ve, vn, _, _ = self._velocity(state)
            out, self.l1 = gd.l1_loiter(self.next_ne, scaled, lp.direction, pos_ne, (vn, ve),
                                        state.heading_rad, self.l1, params)
            self.target_bearing_cd = _bearing_cd(pos_ne, self.next_ne)
            self.circling = self.circling or out.circling
            roll = self._roll(state, out.lateral_accel_mps2)
        if not lp.started and (self.circling or gd.line_proportion(
                self.prev_ne, self.next_ne, pos_ne) > 1.0):
            lp.started = True
        done = False
        if not self.circling:
            pass
        elif lp.turns_pending:
            if lp.sum_cd > lp.total_cd and lp.sum_cd > 1:
                lp.turns_pending = False
                lp.sum_cd = 0
                done = self._lined_up(scaled, pos_ne)
        else:
            done = self._lined_up(scaled, pos_ne)
        if not done:
            return roll, None
        reached = ItemReached(state.t_s, self.current, math.dist(pos_ne, self.next_ne), False)
        if wp.xtrack:
            self.next_ne, self.next_alt = pos_ne, state.up_m
        return roll, reached

    def _lined_up(self, radius_m: float, pos_ne: gd.NE) -> bool:
        """``verify_loiter_heading``: lined up with the next NAV item (done if none)."""
        after = self.mission.next_nav(self.current + 1, consume=False)
        if after is None:
            return True
        target = _ne(self.mission.items[after].position)
        return gd.heading_lined_up(self.next_ne, radius_m, self.loiter.direction, pos_ne,
                                   target, abs(self.loiter.sum_cd) // 36000)

    def climb(self, state: AircraftState, dt_s: float) -> float:
        """``adjust_altitude_target`` and the TECS climb-rate demand; in a takeoff, the
        takeoff climb (TECS's height demand starting from where the aircraft is)."""
        params = self.params
        if isinstance(self.mission.items[self.current], Takeoff):
            self.tecs = gd.tecs_start(state.up_m)
            return state.tas_mps(params.home_amsl_m, self.airframe) * math.sin(
                math.radians(self.airframe.takeoff_climb_angle_deg))
        pos_ne = _ne(state.position)
        target = gd.target_altitude_m(self.prev_ne, self.next_ne, pos_ne, self.prev_alt,
                                      self.next_alt, self.alt_offset)
        if self.alt_offset > 0.0 and target - state.up_m < -params.alt_slope_threshold_m:
            # above a climbing slope by more than GLIDE_SLOPE_THR: rebuild it from here
            remaining = 1.0 - max(0.0, min(1.0, gd.line_proportion(self.prev_ne, self.next_ne,
                                                                   pos_ne)))
            offset = gd.altitude_slope_offset_m(state.up_m, self.next_alt, params)
            self.alt_offset = offset / remaining if remaining > 0.0 else offset
            target = gd.target_altitude_m(self.prev_ne, self.next_ne, pos_ne, self.prev_alt,
                                          self.next_alt, self.alt_offset)
        # the height the bank's energy holds is TECS's throttle loop's to take back
        # (flight_model.energy_step), not the climb demand's
        rate, self.tecs = gd.tecs_climb_rate(target, state.up_m - state.energy_height_m,
                                             self.tecs, params, dt_s)
        return rate


class AutoFlight:
    """AUTO mode flying ``items`` one physics step at a time: the stepping form of
    :func:`fly_mission`, for a vehicle that flies in real time while its mission can change.

    :meth:`step` advances ``1/physics_hz`` seconds, the navigation (10 Hz) running at the start
    and after every ``physics_hz/10``-th step. :meth:`set_current` starts a NAV item now
    (``MISSION_SET_CURRENT``, the end of a NAV_TAKEOFF); :meth:`replace_items` swaps in a
    rewritten mission and keeps the current index (an upload in AUTO). Items reached are
    appended to ``reached``; ``completed`` is set when the last NAV item is reached.
    """

    def __init__(self, items: Sequence[MissionItem], start: AircraftState,
                 params: gd.ArduPlaneParams, airframe: Airframe | None = None,
                 wind: Wind = CALM, *, seq_offset: int = 0, physics_hz: float = 50.0,
                 first: int = 0) -> None:
        if physics_hz < NAV_HZ or physics_hz % NAV_HZ:
            raise InputError("must be a multiple of 10 Hz", field="physics_hz")
        self.airframe = airframe or Airframe()
        self.wind = wind
        self.seq_offset = seq_offset
        self.dt_s = 1.0 / physics_hz
        self._nav_every = round(physics_hz / NAV_HZ)
        self._k = 0
        mission = _Mission(items)
        nav, passed = mission.walk(first, consume=True)
        if nav is None:
            raise InputError("the mission has no NAV_WAYPOINT", field="items")
        self.state = start
        self.auto = _Auto(mission, params, self.airframe, wind, start)
        self.auto.start_nav(nav, start, passed)
        self.reached: list[ItemReached] = []
        self.completed = False
        self._command = Command(0.0, 0.0, self.auto.speed_target, params.roll_time_const_s,
                                params.roll_rate_max_rad_s, params.tecs_time_const_s,
                                params.climb_max_mps)
        self._navigate()

    @property
    def params(self) -> gd.ArduPlaneParams:
        return self.auto.params

    @params.setter
    def params(self, value: gd.ArduPlaneParams) -> None:
        self.auto.params = value

    @property
    def command(self) -> Command:
        """What the last navigation update asks of the airframe."""
        return self._command

    @property
    def current(self) -> int:
        """Index of the NAV item being flown to."""
        return self.auto.current

    @property
    def current_seq(self) -> int:
        return self.auto.current + self.seq_offset

    def sample(self) -> TrackSample:
        return _sample(self.state, self.params.home_amsl_m, self.airframe, self.wind,
                       self.current_seq)

    def set_current(self, index: int) -> bool:
        """Fly to the first NAV item at or after ``index`` now; False if there is none."""
        nxt, passed = self.auto.mission.walk(index, consume=True)
        if nxt is None:
            return False
        self.completed = False
        self.auto.start_nav(nxt, self.state, passed)
        return True

    def replace_items(self, items: Sequence[MissionItem]) -> bool:
        """A new mission, the current index kept; False if nothing is left to fly from it."""
        self.auto.mission = _Mission(items)
        return self.set_current(self.auto.current)

    def navigate_at(self, state: AircraftState) -> ItemReached | None:
        """One navigation update (ArduPlane's 10 Hz) from ``state`` in place of the airframe's:
        a logged flight replayed through the mission logic. Returns the item it reached, if
        any (the next one then starts, as in :meth:`step`)."""
        if self.completed:
            return None
        self.state = state
        n = len(self.reached)
        self._navigate()
        return self.reached[-1] if len(self.reached) > n else None

    def step(self) -> None:
        """One physics step, then the navigation when it is due; nothing once completed."""
        if self.completed:
            return
        self.state = step(self.state, self._command, self.dt_s, self.airframe,
                          self.auto.params.home_amsl_m, self.wind)
        self._k += 1
        if self._k % self._nav_every == 0:
            self._navigate()

    def _navigate(self) -> None:
        nav_dt = 1.0 / NAV_HZ
        auto, state = self.auto, self.state
        roll, done = auto.steer(state, nav_dt)
        if done is not None:
            self.reached.append(ItemReached(done.t_s, done.seq + self.seq_offset,
                                            done.distance_m, done.passed))
            nxt, passed = auto.mission.walk(auto.current + 1, consume=True)
            if nxt is None:
                self.completed = True
                return
            auto.start_nav(nxt, state, passed)
        p = self.params
        self._command = Command(roll, auto.climb(state, nav_dt), auto.speed_target,
                                p.roll_time_const_s, p.roll_rate_max_rad_s,
                                p.tecs_time_const_s, p.climb_max_mps)


def fly_mission(items: Sequence[MissionItem], start: AircraftState, params: gd.ArduPlaneParams,
                airframe: Airframe | None = None, wind: Wind = CALM, *, seq_offset: int = 0,
                physics_hz: float = 50.0, sample_hz: float = 10.0, max_time_s: float = 3600.0
                ) -> FlightResult:
    """Fly ``items`` (mission seq = index + ``seq_offset``) from ``start``; stop when the last
    NAV item is reached or after ``max_time_s`` seconds."""
    if not (0.0 < sample_hz <= physics_hz):
        raise InputError("must be in (0, physics_hz]", field="sample_hz")
    flight = AutoFlight(items, start, params, airframe, wind, seq_offset=seq_offset,
                        physics_hz=physics_hz)
    sample_every = max(1, round(physics_hz / sample_hz))
    track: list[TrackSample] = []
    for k in range(int(math.ceil(max_time_s * physics_hz))):
        if flight.completed:
            track.append(flight.sample())
            break
        if k % sample_every == 0:
            track.append(flight.sample())
        flight.step()
    return FlightResult(tuple(track), tuple(flight.reached), flight.completed)


def _sample(state: AircraftState, home: float, airframe: Airframe, wind: Wind,
            seq: int) -> TrackSample:
    ve, vn, vu = state.ground_velocity(home, airframe, wind)
    return TrackSample(state.t_s, state.east_m, state.north_m, state.up_m, ve, vn, vu,
                       state.roll_rad, seq)
