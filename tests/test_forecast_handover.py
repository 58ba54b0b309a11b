"""The rigid-body forecast's handover (``predict.forecast_flight(model=RIGID_BODY)``): the
point mass flies the launch and the takeoffs, the rigid body the rest from where that left
the plane, with the mission's state as it was there: the speed a DO_CHANGE_SPEED set before
the handover, the item flown to next (not skipped), the samples and the items reached joined
in time order."""

from __future__ import annotations

import math

import pytest

from companion.autopilot import rigid_body_mission
from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.mission_runner import AutoFlight
from companion.autopilot.predict import (
    POINT_MASS,
    RIGID_BODY,
    climbing,
    flight_items,
    forecast_flight,
    hand_over,
    launch,
    place_takeoffs,
)
from companion.mission.convert import Home
from companion.mission.model import Cmd, Frame, Mission, MissionItem
from companion.planning.atmosphere import eas2tas

HOME = Home(-35.363261, 149.165230, 584.0)
UP_M = 100.0
PARAMS = ArduPlaneParams(home_amsl_m=HOME.alt_amsl_m)  # cruise 22 m/s, 10..30 allowed
SLOW_MPS = 16.0


def _at(seq: int, e: float, n: float, command: int = Cmd.NAV_WAYPOINT, up_m: float = UP_M
        ) -> MissionItem:
    lat, lon, alt = HOME.to_global((e, n, up_m), Frame.GLOBAL_RELATIVE_ALT)
    return MissionItem(seq, Frame.GLOBAL_RELATIVE_ALT, command, x=lat, y=lon, z=alt)


def _mission(*kinds: str) -> Mission:
    """Home, then per kind: ``to`` a NAV_TAKEOFF to 100 m, ``speed`` DO_CHANGE_SPEED to
    16 m/s, ``jump3`` DO_JUMP to item 3 once, ``to150`` a NAV_TAKEOFF to 150 m, ``w1``/``w2``
    waypoints 1.5 km north and then 1.5 km east of that."""
    items = [MissionItem(0, Frame.GLOBAL, Cmd.NAV_WAYPOINT, x=round(HOME.lat_deg * 1e7),
                         y=round(HOME.lon_deg * 1e7), z=HOME.alt_amsl_m)]
    for seq, kind in enumerate(kinds, 1):
        if kind in ("to", "to150"):
            items.append(_at(seq, 0.0, 0.0, Cmd.NAV_TAKEOFF, 150.0 if kind == "to150" else UP_M))
        elif kind == "speed":
            items.append(MissionItem(seq, Frame.MISSION, Cmd.DO_CHANGE_SPEED, param1=0.0,
                                     param2=SLOW_MPS, param3=-1.0))
        elif kind == "jump3":
            items.append(MissionItem(seq, Frame.MISSION, Cmd.DO_JUMP, param1=3.0, param2=1.0))
        else:
            items.append(_at(seq, *{"w1": (0.0, 1500.0), "w2": (1500.0, 1500.0)}[kind]))
    return Mission.of(items)


def _leg_speed_mps(mission: Mission, model: str) -> float:
    """The mean ground speed (calm: the true airspeed) over the middle of the last leg, from
    20 s after reaching its start to 5 s before reaching its end."""
    _, _, flight = forecast_flight(mission, HOME, PARAMS, model=model)
    assert flight.completed
    t0, t1 = flight.reached[-2].t_s + 20.0, flight.reached[-1].t_s - 5.0
    leg = [s for s in flight.track if t0 <= s.t_s <= t1]
    assert len(leg) > 100
    return sum(math.hypot(s.v_east_mps, s.v_north_mps) for s in leg) / len(leg)


@pytest.mark.parametrize("kinds", [("to", "speed", "w1", "w2"), ("speed", "to", "w1", "w2"),
                                   ("speed", "w1", "w2")],
                         ids=["after-takeoff", "before-takeoff", "no-takeoff"])
def test_a_change_of_speed_before_the_handover_is_flown_by_the_rigid_body(
        kinds: tuple[str, ...]) -> None:
    """A DO_CHANGE_SPEED to 16 m/s (cruise 22) ahead of the first waypoint: the rigid body
    flies the legs at 16 m/s EAS (its TAS at 684 m AMSL ~3 % more; the SITL's airspeed
    sensor reads 3.4 % low, so the plane flies a little faster still), as the point mass
    does. The handover used to start the rigid body's mission afresh at the first waypoint,
    past the DO_CHANGE_SPEED: it flew at 22 m/s."""
    m = _mission(*kinds)
    tas = SLOW_MPS * eas2tas(HOME.alt_amsl_m + UP_M)
    assert _leg_speed_mps(m, RIGID_BODY) == pytest.approx(tas, abs=1.5)
    assert _leg_speed_mps(m, POINT_MASS) == pytest.approx(tas, abs=1.5)


def test_a_takeoff_a_jump_passes_does_not_keep_the_point_mass_flying(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Item 1 jumps over the NAV_TAKEOFF to the first waypoint: the rigid body flies the
    mission from the launch (it used to wait for the takeoff to be reached: the point mass
    flew the whole mission, named the rigid body's)."""
    starts = []
    fly = rigid_body_mission.fly_mission

    def spy(items, start, *args, **kwargs):  # type: ignore[no-untyped-def]
        starts.append(start.t_s)
        return fly(items, start, *args, **kwargs)
    monkeypatch.setattr(rigid_body_mission, "fly_mission", spy)
    _, _, flight = forecast_flight(_mission("jump3", "to", "w1", "w2"), HOME, PARAMS,
                                   model=RIGID_BODY)
    assert starts == [0.0]
    assert flight.completed and [r.seq for r in flight.reached] == [3, 4]


def test_the_handover_flies_the_item_after_the_takeoff_and_joins_the_flights() -> None:
    """After the takeoff the rigid body flies to w1 (not past it); one track, 10 Hz without a
    gap or a repeated sample at the handover; the items reached in order."""
    _, _, flight = forecast_flight(_mission("to", "w1", "w2"), HOME, PARAMS, model=RIGID_BODY)
    assert flight.completed
    assert [r.seq for r in flight.reached] == [1, 2, 3]
    ts = [s.t_s for s in flight.track[:-1]]  # (the last: the flight's end, as it was reached)
    assert all(0.1 - 1e-6 <= b - a <= 0.1 + 1e-6 for a, b in zip(ts, ts[1:]))
    t_takeoff = flight.reached[0].t_s
    assert {s.seq for s in flight.track if s.t_s > t_takeoff + 0.05} == {2, 3}


def test_a_takeoff_after_a_waypoint_is_climbed_by_the_rigid_body() -> None:
    """A NAV_TAKEOFF to 150 m after the first waypoint (at 100 m): the rigid body, flying from
    the launch, climbs it and goes on. Its TECS was given the navigation's height target in
    a takeoff, the height it was at: it never climbed, the takeoff was never reached and the
    forecast flew to its time limit, "did not finish"."""
    _, _, flight = forecast_flight(_mission("w1", "to150", "w2"), HOME, PARAMS,
                                   model=RIGID_BODY)
    assert flight.completed and [r.seq for r in flight.reached] == [1, 2, 3]
    t_takeoff = flight.reached[1].t_s
    assert max(s.up_m for s in flight.track if s.t_s <= t_takeoff + 0.05) > 150.0


def test_the_simulated_vehicles_handover_keeps_the_speed_and_the_item() -> None:
    """``predict.hand_over`` (the simulated vehicle's rigid body taking AUTO over from the
    point mass): past the takeoff it flies to w1 at the DO_CHANGE_SPEED's 16 m/s (it flew
    cruise); handed over at a later item (AUTO resumed there) it flies to that item."""
    items, takeoffs = flight_items(_mission("to", "speed", "w1", "w2"), HOME)
    start = launch(items, 1, 0.0, PARAMS)
    items = place_takeoffs(items, takeoffs, start)
    flight = AutoFlight(items, start, PARAMS, first=1)
    while climbing(flight):
        flight.step()
    rigid = hand_over(flight)
    assert rigid.current == 3 and rigid.navigation.auto.speed_target == SLOW_MPS
    later = hand_over(AutoFlight(items, flight.state, PARAMS, first=4))
    assert later.current == 4


def test_the_vehicles_parameters_fly_the_rigid_body() -> None:
    """``autopilot_params`` reach the rigid body's loops: a roll loop of RLL2SRV_TCONST 1.5 s
    (plane.parm's 0.25) turns the 90° corner at w1 wider, the point mass (which flies its own
    fitted roll loop) not at all."""
    m = _mission("to", "w1", "w2")

    def widest_m(model: str, params: dict[str, float] | None) -> float:
        _, _, flight = forecast_flight(m, HOME, PARAMS, model=model, autopilot_params=params)
        assert flight.completed
        # the overshoot past the leg north to w1 (east is the next leg's side): how far
        # north of w1 the plane swings before the leg east
        return max(s.north_m for s in flight.track) - 1500.0
    slow = {"RLL2SRV_TCONST": 1.5}
    assert widest_m(RIGID_BODY, slow) > widest_m(RIGID_BODY, None) + 10.0  # 48 m, 25 m
    assert widest_m(POINT_MASS, slow) == widest_m(POINT_MASS, None)
