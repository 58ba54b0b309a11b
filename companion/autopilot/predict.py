"""How a mission will be flown: the items as the vehicle stores them, flown by the ArduPlane
models with the vehicle's own parameters, measured against the plan: the rigid body
(:mod:`rigid_body_mission`: the SITL ``plane`` as SIM_Plane's rigid body under ArduPlane's
attitude loops and TECS, :mod:`mission_runner`'s navigation, nothing fitted) or the point mass
(:mod:`mission_runner` over :mod:`flight_model`, fitted on real flights, ~8× faster; the
model the simulated vehicle and the encoder fly).

:func:`flight_items` turns a stored mission into the model's items (the simulated vehicle flies
the same ones); :func:`launch` is the start both use: at home, at cruise airspeed, facing the
first waypoint (or along a launch heading, when known), each NAV_TAKEOFF flown as ArduPlane
flies it (:class:`Takeoff`: the launch course held, climbing to its altitude; then on from
wherever that is; the rigid body takes the flight over there, :func:`forecast_flight`).
:func:`predict` flies it and gives, per corner, the predicted closest approach and the
cross-track RMS / max over the planned path, with a one-line verdict that names the settings
it was simulated at.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from companion.autopilot import rigid_body_mission
from companion.autopilot.flight_model import AircraftState, Airframe
from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.mission_runner import (
    NAV_LOITER_TURNS,
    NAV_WAYPOINT,
    AutoFlight,
    ChangeSpeed,
    FlightResult,
    ItemReached,
    Jump,
    LoiterTurns,
    MissionItem,
    NavWaypoint,
    OtherCommand,
    Takeoff,
    TrackSample,
    nav_item,
)
from companion.errors import InputError
from companion.geometry.pieces import Piece
from companion.geometry.tracking import closest_approach_m, compare_track
from companion.geometry.vec import Vec3
from companion.mission.convert import Home
from companion.mission.model import GLOBAL_FRAMES, Cmd, Mission

#: the airframe steps and the track samples of a prediction (the simulated vehicle's rates)
PHYSICS_HZ, SAMPLE_HZ = 50.0, 10.0


def flight_items(mission: Mission, home: Home) -> tuple[list[MissionItem], dict[int, float]]:
    """The stored mission as :mod:`mission_runner` items, index = seq (home becomes a waypoint
    at home, never flown). NAV_WAYPOINT and NAV_LOITER_TURNS are flown; items after the first
    other NAV command (RTL, LAND, other loiters) are left out: reaching that command ends the
    mission. Returns the items and the NAV_TAKEOFF seqs with their altitudes (their positions
    are set at launch)."""
    items: list[MissionItem] = [NavWaypoint((0.0, 0.0, 0.0))]
    takeoffs: dict[int, float] = {}
    for it in list(mission)[1:]:
        if it.command in (Cmd.NAV_WAYPOINT, Cmd.NAV_LOITER_TURNS, Cmd.NAV_TAKEOFF):
            if it.command == Cmd.NAV_TAKEOFF:
                up = home.amsl_m(it.z, it.frame) - home.alt_amsl_m
                takeoffs[it.seq] = up
                items.append(NavWaypoint((0.0, 0.0, up)))
                continue
            if it.frame not in GLOBAL_FRAMES:
                break
            command = NAV_WAYPOINT if it.command == Cmd.NAV_WAYPOINT else NAV_LOITER_TURNS
            items.append(nav_item(command, it.param1, it.param2, it.param3, it.param4,
                                  home.to_local(it)))
        elif it.command == Cmd.DO_CHANGE_SPEED:
            items.append(ChangeSpeed(it.param2))
        elif it.command == Cmd.DO_JUMP:
            items.append(Jump(min(int(it.param1), len(mission) - 1), int(it.param2)))
        elif it.command < 95:  # another NAV command: the model stops here
            break
        else:
            items.append(OtherCommand(it.command))
    return items, takeoffs


def place_takeoffs(items: Sequence[MissionItem], takeoffs: dict[int, float],
                   state: AircraftState) -> list[MissionItem]:
    """Each NAV_TAKEOFF as a :class:`Takeoff` along the course of ``state`` (a point far enough
    ahead on it that the climb ends before it)."""
    out = list(items)
    for seq, up in takeoffs.items():
        d = max(1000.0, 4.0 * abs(up))
        out[seq] = Takeoff((state.east_m + d * math.sin(state.heading_rad),
                            state.north_m + d * math.cos(state.heading_rad), up))
    return out


def facing_first(items: Sequence[MissionItem], first: int = 1) -> float | None:
    """The compass bearing (radians) from home to the first NAV item at or after ``first``
    that is not at home; None when there is none."""
    target = next((it for it in items[first:] if isinstance(it, (NavWaypoint, LoiterTurns))
                   and it.position[:2] != (0.0, 0.0)), None)
    return None if target is None else math.atan2(target.position[0], target.position[1])


def launch(items: Sequence[MissionItem], first: int, t_s: float,
           params: ArduPlaneParams, heading_rad: float | None = None) -> AircraftState:
    """A hand launch from home at cruise airspeed along ``heading_rad`` (compass, radians;
    where the vehicle points when it is known), else facing the first NAV item at or after
    ``first`` that is not at home (:func:`facing_first`; north when there is none)."""
    if heading_rad is None:
        heading_rad = facing_first(items, first) or 0.0
    elif not math.isfinite(heading_rad):
        raise InputError(f"must be finite, got {heading_rad}", field="launch_heading")
    return AircraftState(t_s, 0.0, 0.0, 0.0, heading_rad, params.airspeed_cruise_mps)


def between(track: Sequence[Vec3], first: Sequence[float], last: Sequence[float]
            ) -> list[Vec3]:
    """The stretch of ``track`` from its closest approach (3D) to ``first`` to its closest
    approach to ``last`` after that."""
    if not track:
        raise InputError("an empty track", field="track")

    def nearest(p: Sequence[float], lo: int) -> int:
        return min(range(lo, len(track)), key=lambda i: math.dist(track[i], p))
    i0 = nearest(first, 0)
    return list(track[i0:nearest(last, i0) + 1])


def _window(samples: Sequence[TrackSample], reached: Sequence[ItemReached],
            nav: Sequence[tuple[int, Vec3]], first_corner: Vec3, pieces: Sequence[Piece]
            ) -> list[tuple[float, float, float, float]]:
    """The stretch compared, as ``companion replay`` measures a flight: from
    reaching the NAV_WAYPOINT nearest the first corner to reaching the one nearest the path's
    end (or, failing those, from the closest pass of the path's start to that of its end);
    as (east, north, up, t) samples."""
    pts = [(*s.position, s.t_s) for s in samples]
    if nav:
        a = min(nav, key=lambda sp: math.dist(sp[1], first_corner))[0]
        b = min(nav, key=lambda sp: math.dist(sp[1], pieces[-1].end))[0]
        t0 = next((r.t_s for r in reached if r.seq == a), None)
        t1 = None if t0 is None else next((r.t_s for r in reached
                                           if r.seq == b and r.t_s >= t0), None)
        if t1 is not None:
            stretch = [p for p in pts if t0 <= p[3] <= t1]
            if len(stretch) >= 2:
                return stretch
    flown = between([p[:3] for p in pts], pieces[0].start, pieces[-1].end)
    t_of = {p[:3]: p[3] for p in pts}
    return [(*p, t_of[tuple(p)]) for p in flown]


#: the models a forecast flies: the rigid body (``rigid_body_mission``: ArduPlane SITL's
#: ``plane`` as SIM_Plane's rigid body under ArduPlane's attitude loops and TECS, nothing fitted)
#: from the takeoff on, or the point mass (``flight_model``, fitted) all the way
RIGID_BODY, POINT_MASS = "rigid-body", "point-mass"
MODELS = (RIGID_BODY, POINT_MASS)


@dataclass(frozen=True, slots=True)
class Prediction:
    """The mission as the models fly it."""

    planned_m: tuple[float, ...]  #: per corner, the plan's closest approach (3D)
    predicted_m: tuple[float, ...]  #: per corner, the simulated flight's (3D)
    crosstrack_rms_m: float
    crosstrack_max_m: float
    completed: bool  #: the simulated flight reached its last NAV item
    period_s: float  #: NAVL1_PERIOD simulated at
    altitude_amsl_m: float  #: the mission's mean altitude
    #: the models' own sideways error against the real plane that the models' flight does not
    #: carry (``flight_model.real_plane_gap_m``), added in quadrature: :attr:`expected_rms_m`
    real_gap_m: float = 0.0
    model: str = POINT_MASS  #: the model that flew it (:data:`MODELS`)

    @property
    def worst_corner_m(self) -> float:
        return max((abs(p - q) for p, q in zip(self.predicted_m, self.planned_m)), default=0.0)

    @property
    def expected_rms_m(self) -> float:
        """The cross-track RMS expected of the real plane: the models' and their own error
        against the real plane, independent errors, in quadrature."""
        return math.hypot(self.crosstrack_rms_m, self.real_gap_m)

    @property
    def expected_max_m(self) -> float:
        """The cross-track maximum expected of the real plane: the models' and their own error
        against the real plane added, not in quadrature: quadrature is the rule for
        independent errors averaged over the flight, a maximum is one point, where they add
        (docs/flight-forecast.md: on the 13 real flights that carry the gap, the flown maximum
        within −24…+9 %, the models' alone −42…+5 %, in quadrature −39…+5 %)."""
        return self.crosstrack_max_m + self.real_gap_m

    @property
    def verdict(self) -> str:
        models = (f"the models {self.crosstrack_rms_m:.1f} m, with their "
                  f"{self.real_gap_m:.1f} m against the real plane; " if self.real_gap_m else "")
        text = (f"expected: corners within {self.worst_corner_m:.1f} m, cross-track RMS "
                f"{self.expected_rms_m:.1f} m ({models}simulated at NAVL1_PERIOD "
                f"{self.period_s:g}, {self.altitude_amsl_m:.0f} m AMSL, {self.model} model)")
        return text if self.completed else text + "; the simulated flight did not finish"


def mean_altitude_amsl_m(mission: Mission, home: Home) -> float:
    """Mean altitude (AMSL) of the mission's NAV_WAYPOINTs; home's if it has none."""
    alts = [home.to_local(it)[2] for it in list(mission)[1:]
            if it.command == Cmd.NAV_WAYPOINT and it.frame in GLOBAL_FRAMES]
    return home.alt_amsl_m + (sum(alts) / len(alts) if alts else 0.0)


def nav_waypoints(items: Sequence[MissionItem], takeoffs: dict[int, float]
                  ) -> list[tuple[int, Vec3]]:
    """The waypoints a forecast's window is measured between: (seq, position) of each
    NAV_WAYPOINT after home that is not a takeoff."""
    return [(seq, it.position) for seq, it in enumerate(items)
            if seq > 0 and isinstance(it, NavWaypoint) and seq not in takeoffs]


def time_limit_s(items: Sequence[MissionItem], params: ArduPlaneParams) -> float:
    """How long a forecast flies at most: 600 s and three times the NAV items' path at
    cruise."""
    nav = [it.position for it in items if isinstance(it, (NavWaypoint, LoiterTurns))]
    return 600.0 + 3.0 * sum(math.dist(a, b) for a, b in zip(nav, nav[1:])) \
        / params.airspeed_cruise_mps


def forecast_flight(mission: Mission, home: Home, params: ArduPlaneParams,
                    airframe: Airframe | None = None, launch_heading_rad: float | None = None,
                    watch: Callable[[AutoFlight, int], None] | None = None, *,
                    model: str = POINT_MASS, autopilot_params: Mapping[str, float] | None = None
                    ) -> tuple[list[MissionItem], dict[int, float], FlightResult]:
    """The flight :func:`predict` measures: ``mission`` (as the vehicle stores it, ``params``
    with home's altitude) flown from a launch at home until its last NAV item or
    :func:`time_limit_s`, sampled at ``SAMPLE_HZ``: its items (takeoffs placed), the takeoffs
    and the flight. ``model`` :data:`POINT_MASS`: the point mass (``airframe``) flies it all;
    :data:`RIGID_BODY`: the point mass flies the launch and the climb to the last NAV_TAKEOFF
    before the first other NAV item (the rigid body has no takeoff of its own), then the rigid
    body (``rigid_body_mission.fly_mission`` at SIM_RATE_HZ 1200, ``autopilot_params`` the
    vehicle's, ArduPlane's names) the rest from that state, the DO items before it in force
    (a DO_CHANGE_SPEED's speed, the DO_JUMPs' counts); with no takeoff it flies from the
    launch. ``watch(flight, n_samples)``, if given, is called after every physics step of the
    point mass (a benchmark handing the flight over to another model)."""
    if model not in MODELS:
        raise InputError(f"must be one of {', '.join(MODELS)}, got {model!r}", field="model")
    items, takeoffs = flight_items(mission, home)
    start = launch(items, 1, 0.0, params, launch_heading_rad)
    items = place_takeoffs(items, takeoffs, start)
    limit = time_limit_s(items, params)
    flight = AutoFlight(items, start, params, airframe, physics_hz=PHYSICS_HZ, first=1)
    samples = [flight.sample()]
    every = round(PHYSICS_HZ / SAMPLE_HZ)
    for k in range(1, int(limit * PHYSICS_HZ)):
        # the rigid body takes over once the NAV item flown to is not a takeoff (at once
        # when the mission starts with none, or a DO_JUMP passes it)
        if flight.completed or (model == RIGID_BODY and not climbing(flight)):
            break
        flight.step()
        if k % every == 0:
            samples.append(flight.sample())
        if watch is not None:
            watch(flight, len(samples))
    if model == POINT_MASS or flight.completed:
        samples.append(flight.sample())
        return items, takeoffs, FlightResult(tuple(samples), tuple(flight.reached),
                                             flight.completed)
    rest = rigid_body_mission.fly_mission(
        items, flight.state, params, autopilot_params, sample_hz=SAMPLE_HZ,
        max_time_s=limit - flight.state.t_s, navigation=handed_navigation(flight))
    return items, takeoffs, FlightResult((*samples, *rest.track[1:]),
                                         (*flight.reached, *rest.reached), rest.completed)


def climbing(flight: AutoFlight) -> bool:
    """Whether a point-mass flight is still the point mass's part of a rigid-body one: the NAV
    item it flies to is a NAV_TAKEOFF (the rigid body has no takeoff of its own; it takes the
    flight over once the takeoffs ahead of the first waypoint are reached, :func:`hand_over`)."""
    return isinstance(flight.auto.mission.items[flight.current], Takeoff)


def hand_over(flight: AutoFlight, autopilot_params: Mapping[str, float] | None = None
              ) -> rigid_body_mission.RigidBodyFlight:
    """The rigid body taking ``flight`` (the point mass's, past its takeoffs) over where it is:
    its items, to the NAV item it flies to with the mission's state in force
    (:func:`handed_navigation`), from its state (``body_from``), as :func:`forecast_flight`
    does; ``autopilot_params`` the vehicle's (ArduPlane's names)."""
    return rigid_body_mission.RigidBodyFlight(
        flight.auto.mission.items, flight.state, flight.params, autopilot_params,
        navigation=handed_navigation(flight))


def handed_navigation(flight: AutoFlight) -> AutoFlight:
    """The navigation the rigid body takes a point-mass ``flight`` over with: a fresh one
    (the leg to the NAV item ``flight`` flies to from where the plane is, without
    cross-tracking, as after a takeoff; ``AutoFlight(first=flight.current)`` at the rigid
    body's 50 Hz) with the mission's state the point mass's has: the speed a DO_CHANGE_SPEED
    set and the DO_JUMPs' counts (started at the NAV item, it had passed none of them: it flew
    at cruise after a DO_CHANGE_SPEED ahead of the first waypoint)."""
    nav = AutoFlight(flight.auto.mission.items, flight.state, flight.params,
                     seq_offset=flight.seq_offset, physics_hz=rigid_body_mission.LOOP_HZ,
                     first=flight.current)
    nav.auto.speed_target = flight.auto.speed_target
    nav.auto.mission.jumps_done = dict(flight.auto.mission.jumps_done)
    return nav


def predict(mission: Mission, home: Home, params: ArduPlaneParams, pieces: Sequence[Piece],
            corners: Sequence[Vec3], airframe: Airframe | None = None,
            altitude_amsl_m: float | None = None,
            launch_heading_rad: float | None = None, real_gap_m: float = 0.0, *,
            model: str = RIGID_BODY, autopilot_params: Mapping[str, float] | None = None
            ) -> Prediction:
    """Fly ``mission`` (as the vehicle stores it) from a launch at home; compare the flown
    track with ``pieces`` and each of ``corners`` the way ``companion replay`` measures a flight:
    cross-track over the stretch between reaching the items nearest the first corner and the
    path's end, closest approaches over the track up to the end of that stretch.
    ``altitude_amsl_m`` (the altitude the plan was made for; default the mean of the mission's
    waypoints) is reported with the verdict; ``launch_heading_rad`` (compass, radians) the
    direction of the launch when it is known (a real ArduPlane SITL launches along its home
    heading, north in the team's flights), else it faces the first waypoint. ``real_gap_m``:
    the models' own error against the real plane that their flight does not carry
    (:attr:`Prediction.expected_rms_m`). ``model`` and ``autopilot_params`` (the vehicle's
    parameters, ArduPlane's names: the rigid body's attitude loops and TECS; ``plane.parm``'s
    for those not given): :func:`forecast_flight`."""
    if not pieces or not corners:
        raise InputError("no planned path and corners to compare with", field="path")
    params = ArduPlaneParams(**{**{f: getattr(params, f) for f in params.__dataclass_fields__},
                                "home_amsl_m": home.alt_amsl_m})
    items, takeoffs, flight = forecast_flight(mission, home, params, airframe,
                                              launch_heading_rad, model=model,
                                              autopilot_params=autopilot_params)
    samples = flight.track
    nav = nav_waypoints(items, takeoffs)
    window = _window(samples, flight.reached, nav, corners[0], pieces)
    upto = [s.position for s in samples if s.t_s <= window[-1][3]]
    cmp = compare_track([w[:3] for w in window], pieces, corners)
    closest = tuple(closest_approach_m(upto, c) for c in corners)
    return Prediction(tuple(c.planned_m for c in cmp.corners), closest, cmp.crosstrack_rms_m,
                      cmp.crosstrack_max_m, flight.completed, params.navl1_period_s,
                      mean_altitude_amsl_m(mission, home) if altitude_amsl_m is None
                      else altitude_amsl_m, real_gap_m, model)
