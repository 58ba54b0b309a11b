"""The rigid-body model of the SITL plane (``companion/autopilot/rigid_body.py``): its value
types, its physics (signs, trim, the steady turn) and, open loop, the real flights that log
TECS's pitch demand (``zigzag_pitch``, ``loiter_arcs_pitch``; nothing of the model is fitted,
on them or any flight: its constants are SIM_Plane's and ``plane.parm``'s).

The real-flight tolerances come from the model's own figures (``benchmarks/rigid_body_vs_real.py``
prints every window of the flights; this test takes every third at 400 Hz physics, which
moves no figure by more than 0.02° or 0.05 °/s from SIM_RATE_HZ's 1200 Hz): the rigid body
flies the first two within 0.31–0.82° of roll, 0.74–0.83° of pitch, 1.35–1.42 °/s of pitch
rate and 1.00–1.24° of course per 4 s window (RMS), the period-7 one within 0.62°, 0.98°,
1.7 °/s and 1.76°, where the point mass's pitch is 3.6–4.5° off, its pitch rate 10–15 °/s and
its course 1.4–3.7°. Each bound sits 1.4–1.6× above the rigid body's figure and below what the
wrong models of :data:`WRONG` make of the same windows (no rate feed-forward: q 5.8 °/s; the
pitch damping's sign flipped: pitch 1.9°; no turn offset in the pitch demand: pitch 12°; no
servo lag: q 2.1 °/s).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import replace

import numpy as np
import pytest

from companion.autopilot import rigid_body as rb
from companion.autopilot import rigid_body_mission as rm
from companion.autopilot.flight_model import AircraftState, Airframe
from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.mission_runner import AutoFlight, NavWaypoint
from companion.planning.atmosphere import G_MPS2, eas2tas
from tests import instrumented_flights as fl
from tests import rigid_body_windows as rw

HOME_AMSL_M = 584.0


# --- value types ---------------------------------------------------------------------------


@pytest.mark.parametrize("make", [
    lambda: rb.PlaneModel(mass_kg=0.0),
    lambda: rb.PlaneModel(physics_rate_hz=-1.0),
    lambda: rb.PlaneModel(servo_speed_s=-0.1),
    lambda: rb.PlaneModel(cg_offset_m=(0.0, math.nan, 0.0)),
    lambda: rb.Surfaces(aileron=math.inf),
    lambda: rb.RatePidGains(ff=-0.1, p=0.1, i=0.1, d=0.0),
    lambda: rb.AttitudeGains(roll_tconst_s=0.0),
    lambda: rb.AttitudeGains(yaw_damp=0.5),
    lambda: rb.AttitudeDemand(0.0, 0.0, 1.5),
    lambda: rb.AttitudeDemand(math.nan, 0.0, 0.5),
    lambda: rb.ServoOutputs(4600.0, 0.0, 0.0, 50.0),
    lambda: rb.ServoOutputs(0.0, 0.0, 0.0, 101.0),
    lambda: rb.BodyState(0.0, (0.0, 0.0), (20.0, 0.0, 0.0), rb.dcm_from_euler(0, 0, 0)),
    lambda: rb.BodyState(0.0, (0.0, 0.0, 0.0), (math.nan, 0.0, 0.0), rb.dcm_from_euler(0, 0, 0)),
    lambda: rb.RatePidState(integrator=math.inf),
])
def test_value_types_refuse_bad_values(make) -> None:
    with pytest.raises(ValueError):
        make()


def test_value_types_are_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        rb.PLANE.mass_kg = 3.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        rb.AttitudeGains().rudder_mix = 0.0  # type: ignore[misc]


def test_gains_from_the_flights_parameters() -> None:
    params = fl.flight("zigzag_pitch").meta["params"]
    g = rb.AttitudeGains.from_params(params)
    assert g.roll_tconst_s == params["RLL2SRV_TCONST"] == 0.25
    assert g.roll_rate.ff == pytest.approx(params["RLL_RATE_FF"])
    assert g.roll_rate.p == pytest.approx(params["RLL_RATE_P"])
    assert g.rudder_mix == params["KFF_RDDRMIX"] == 0.5
    assert g.pitch_roll_ff == params["PTCH2SRV_RLL"]
    assert rb.AttitudeGains.from_params({"PTCH_RATE_FF": 0.3}).pitch_rate.ff == 0.3


def test_servo_outputs_to_pwm_surfaces() -> None:
    """SERVOn 1100..1900 µs read over 1000..2000: full deflection is 0.8, whole µs cut toward
    the trim; the throttle on SERVO3 1000..2000."""
    s = rb.ServoOutputs(4500.0, -2250.0, 12.0, 37.0).surfaces()
    assert (s.aileron, s.elevator, s.rudder, s.throttle) == (0.8, -0.4, 0.002, 0.37)
    assert rb.ServoOutputs(11.0, -11.0, 0.0, 0.0).surfaces().aileron == 0.0


def test_euler_round_trip() -> None:
    angles = (0.7, -0.3, 2.5)
    assert rb.euler_from_dcm(rb.dcm_from_euler(*angles)) == pytest.approx(angles)


# --- physics -------------------------------------------------------------------------------


def test_lift_and_drag_coefficients() -> None:
    assert rb.lift_coefficient(0.0) == pytest.approx(0.56, abs=1e-6)
    assert rb.lift_coefficient(0.05) - rb.lift_coefficient(0.0) == pytest.approx(
        6.9 * 0.05, rel=1e-3)
    # past the stall the flat plate's lift, far below the linear law's
    assert rb.lift_coefficient(1.0) == pytest.approx(2 * math.sin(1.0) ** 2 * math.cos(1.0),
                                                     rel=1e-3)
    assert rb.drag_coefficient(0.0) == pytest.approx(
        0.1 + 0.56 ** 2 / (math.pi * 0.9 * 1.88 ** 2 / 0.45))


@pytest.mark.parametrize("surface, axis, sign", [
    ("aileron", 0, +1.0), ("elevator", 1, +1.0), ("rudder", 2, +1.0)])
def test_surfaces_move_the_body_the_right_way(surface: str, axis: int, sign: float) -> None:
    """Positive aileron rolls right, positive elevator pitches the nose up, positive rudder
    yaws right (ArduPlane's output conventions, which SIM_Plane's coefficients share)."""
    args = (0.0, 0.0, 22.0, 1.15, (0.0, 0.0, 0.0))
    f0 = rb.aero_force_body_n(*args, rb.Surfaces())
    m0 = rb.aero_moment_body(*args, rb.Surfaces(), f0)
    s = rb.Surfaces(**{surface: 0.2})
    m1 = rb.aero_moment_body(*args, s, rb.aero_force_body_n(*args, s))
    assert sign * (m1[axis] - m0[axis]) > 1.0


def test_trimmed_level_flight_stays_level() -> None:
    trim = rb.level_trim(22.0, HOME_AMSL_M + 100.0)
    body = trim.state(altitude_m=100.0, home_amsl_m=HOME_AMSL_M)
    demand = rb.AttitudeDemand(0.0, trim.alpha_rad, trim.throttle)
    body, ctrl = rb.trimmed(body, demand)
    start = body
    for _ in range(50 * 20):
        body, ctrl, _ = rb.fly(body, ctrl, demand)
    assert body.t_s == pytest.approx(20.0)
    assert abs(body.altitude_amsl_m - start.altitude_amsl_m) < 0.5
    assert abs(body.eas_mps - 22.0) < 0.1
    roll, pitch, yaw = body.euler_rad
    assert abs(roll) < 1e-3 and abs(yaw) < 1e-3
    assert pitch == pytest.approx(trim.alpha_rad, abs=math.radians(0.1))
    # the centre of lift 0.15 m behind the CG (CGOffset x −0.15) pitches the nose down by
    # about what c_m_0 and c_m_a pitch it up: the trim is ~1 % of down elevator (without the
    # offset −0.11, with its x flipped −0.21)
    assert -0.1 < trim.elevator < 0.0 and 0.3 < trim.throttle < 0.6


def steady_turn(bank_deg: float, model: rb.PlaneModel = rb.PLANE,
                gains: rb.AttitudeGains = rb.PLANE_PARM) -> tuple[float, float]:
    """Bank (rad) and course rate (rad/s) between 8 and 12 s after a roll to ``bank_deg`` from
    trimmed level flight at 22 m/s, the pitch demand the trim's."""
    trim = rb.level_trim(22.0, HOME_AMSL_M + 100.0, model)
    body = trim.state(altitude_m=100.0, home_amsl_m=HOME_AMSL_M)
    body, ctrl = rb.trimmed(body, rb.AttitudeDemand(0.0, trim.alpha_rad, trim.throttle),
                            gains, model)
    demand = rb.AttitudeDemand(math.radians(bank_deg), trim.alpha_rad, trim.throttle)
    rows = []
    for i in range(50 * 12):
        body, ctrl, _ = rb.fly(body, ctrl, demand, gains, model)
        if i >= 50 * 8:
            vn, ve, _ = body.velocity_ned_mps
            rows.append((body.t_s, math.atan2(ve, vn), math.hypot(vn, ve), body.euler_rad[0]))
    a = np.array(rows)
    rate = np.polyfit(a[:, 0], np.unwrap(a[:, 1]), 1)[0]
    return float(a[:, 3].mean()), float(rate / (G_MPS2 * np.tan(a[:, 3].mean()) / a[:, 2].mean()))


@pytest.mark.parametrize("bank_deg", [20.0, 45.0, 60.0])
def test_steady_turn_rate_against_bank(bank_deg: float) -> None:
    """The roll controller holds the bank (its integrator), and the slipping SITL plane turns
    at ~0.745 of a coordinated turn's ``g·tanφ/V`` at every bank — the sustained share the
    point mass's ``turn_efficiency`` (0.7475) was fitted to on the real ``loiters`` and
    ``zigzag`` flights, here from SIM_Plane's coefficients alone. Without the side force of
    the sideslip (``c_y_b`` 0) it would be another airframe."""
    bank, share = steady_turn(bank_deg)
    assert math.degrees(bank) == pytest.approx(bank_deg, abs=0.3)
    assert share == pytest.approx(Airframe().turn_efficiency, abs=0.01)
    _, other = steady_turn(bank_deg, replace(rb.PLANE, c_y_b=0.0))
    assert abs(other - share) > 0.05


# --- the real flights ----------------------------------------------------------------------

#: the physics rate of the real-flight tests (Hz); the benchmark's convergence table: within
#: 0.02° of roll, 0.01° of pitch and course and 0.04 °/s of pitch rate of SIM_RATE_HZ's 1200 Hz
TEST_RATE_HZ = 400.0
MODEL = replace(rb.PLANE, physics_rate_hz=TEST_RATE_HZ)
EVERY = 3

#: per pitch flight, RMS bounds: roll °, pitch °, pitch rate °/s, course turned ° per window
BOUNDS = {
    "zigzag_pitch": {"roll": 1.25, "pitch": 1.05, "q": 1.95, "course": 1.85},
    "loiter_arcs_pitch": {"roll": 0.5, "pitch": 1.2, "q": 2.0, "course": 1.45},
    "zigzag_p7": {"roll": 0.95, "pitch": 1.4, "q": 2.5, "course": 2.65},
}


def pitch_flight_summary(name: str, model: rb.PlaneModel = MODEL,
                         gains: rb.AttitudeGains | None = None) -> dict[str, float]:
    f = fl.flight(name)
    gains = gains or rb.AttitudeGains.from_params(f.meta["params"])
    starts = rw.window_starts(f)[::EVERY]
    return rw.summary([rw.rigid_body_window(f, t, gains, model) for t in starts])


@pytest.mark.parametrize("name", sorted(BOUNDS))
def test_held_to_the_pitch_flights(name: str) -> None:
    s = pitch_flight_summary(name)
    for key, bound in BOUNDS[name].items():
        assert s[key] < bound, (key, s)


def _no_rate_ff(g: rb.AttitudeGains) -> rb.AttitudeGains:
    return replace(g, roll_rate=replace(g.roll_rate, ff=0.0),
                   pitch_rate=replace(g.pitch_rate, ff=0.0))


#: wrong models and the figure each must break on one pitch flight
WRONG = {
    "no rate feed-forward": (MODEL, _no_rate_ff, "q"),
    "pitch damping of the wrong sign": (replace(MODEL, c_m_q=20.0), None, "pitch"),
    "no turn offset in the pitch demand": (MODEL, lambda g: replace(g, pitch_roll_ff=0.0),
                                           "pitch"),
    "no servo lag": (replace(MODEL, servo_speed_s=0.0), None, "q"),
}


@pytest.mark.parametrize("wrong", sorted(WRONG))
def test_a_wrong_model_fails_the_bounds(wrong: str) -> None:
    model, gains_of, key = WRONG[wrong]
    name = "zigzag_pitch"
    gains = rb.AttitudeGains.from_params(fl.flight(name).meta["params"])
    if gains_of is not None:
        gains = gains_of(gains)
    s = pitch_flight_summary(name, model, gains)
    assert not s[key] < BOUNDS[name][key], (wrong, s)


def test_the_nose_overshoots_after_a_steep_roll_in_as_the_real_one() -> None:
    """Every roll-in of ``zigzag_pitch`` to a bank beyond 55°: over its first 2 s the real
    nose rises 11–12° and the load factor peaks at 3.0–3.2 g; the rigid body's within 1.5° and
    0.3 g of each (the point mass's rises 7–11° at 2.1–2.2 g)."""
    f = fl.flight("zigzag_pitch")
    checked = 0
    for t0 in rw.roll_ins(f):
        w = rw.rigid_body_window(f, t0, model=MODEL, window_s=2.0)
        if np.max(np.abs(rw._held(f, "nav_roll", w.t0_s + w.t_s))) < 55.0:
            continue
        checked += 1
        rise_real = np.max(w.real["pitch"]) - w.real["pitch"][0]
        rise_model = np.max(w.model["pitch"]) - w.model["pitch"][0]
        assert rise_real > 10.0
        assert rise_model == pytest.approx(rise_real, abs=1.5), t0
        assert np.nanmax(w.model["load"]) == pytest.approx(np.nanmax(w.real["load"]), abs=0.3)
    assert checked >= 4


def test_a_mission_handed_over_in_the_air_flies_on_from_the_item_given() -> None:
    """``rigid_body_mission.fly_mission(first=…)``: the items before ``first`` count as flown
    (``benchmarks/rigid_body_forecast.py`` hands the forecast's flight over to the rigid body
    after the takeoff): from a start heading north, with the first item far west, it flies
    straight on to the item ahead and never to the one behind."""
    items = [NavWaypoint((0.0, 0.0, 0.0)), NavWaypoint((-400.0, 0.0, 100.0)),
             NavWaypoint((0.0, 400.0, 100.0)), NavWaypoint((0.0, 800.0, 100.0))]
    start = AircraftState(5.0, 0.0, 0.0, 100.0, 0.0, 22.0)
    params = ArduPlaneParams.from_autopilot({})
    handed = rm.fly_mission(items, start, params, first=2, max_time_s=60.0)
    assert handed.completed
    assert [r.seq for r in handed.reached] == [2, 3]
    assert handed.track[0].t_s == pytest.approx(5.0)
    assert max(abs(s.position[0]) for s in handed.track) < 20.0
    from_the_start = rm.fly_mission(items, start, params, max_time_s=20.0)
    assert min(s.position[0] for s in from_the_start.track) < -50.0


def test_a_flight_handed_over_mid_leg_keeps_its_navigation() -> None:
    """``fly_mission(navigation=…)``: handed over with the point mass's navigation after it
    reached an item, the rigid body cross-tracks the leg from that item (back onto it from
    40 m beside it, within 5 m 500 m on); with a fresh navigation it would fly direct from
    where it is (still 20 m off there), which is right only after a takeoff."""
    items = [NavWaypoint((0.0, 0.0, 0.0)), NavWaypoint((0.0, 300.0, 100.0)),
             NavWaypoint((0.0, 1300.0, 100.0))]
    params = ArduPlaneParams.from_autopilot({})
    pm = AutoFlight(items, AircraftState(0.0, 0.0, 0.0, 100.0, 0.0, 22.0), params,
                    physics_hz=rm.LOOP_HZ, first=1)
    while not pm.reached:
        pm.step()
    beside = replace(pm.state, east_m=pm.state.east_m + 40.0)
    carried = copy.deepcopy(pm)
    carried.state = beside
    handed = rm.fly_mission(items, beside, params, max_time_s=80.0, navigation=carried)
    fresh = rm.fly_mission(items, beside, params, max_time_s=80.0, first=2)
    assert handed.completed and [r.seq for r in handed.reached] == [2]
    assert len(pm.reached) == 1  # the copy was flown, not the point mass's own

    def east_at(result, north_m: float) -> float:
        return min(result.track, key=lambda s: abs(s.north_m - north_m)).east_m
    assert abs(east_at(handed, 800.0)) < 5.0 < 15.0 < abs(east_at(fresh, 800.0))


def _level_trim_banked(state: AircraftState) -> rb.BodyState:
    """A banked state trimmed as in level flight (1 g, no rates): the wrong handover."""
    tas = state.tas_mps(HOME_AMSL_M, Airframe())
    trim = rb.level_trim(tas / eas2tas(HOME_AMSL_M + state.up_m), HOME_AMSL_M + state.up_m)
    return rb.BodyState.from_euler(
        0.0, (0.0, 0.0, -state.up_m), (tas, 0.0, 0.0), state.roll_rad, trim.alpha_rad, 0.0,
        surfaces=rb.Surfaces(0.0, trim.elevator, 0.0, trim.throttle), home_amsl_m=HOME_AMSL_M)


@pytest.mark.parametrize("bank_deg", [45.0, 60.0])
@pytest.mark.parametrize("trim", ["turn", "level"])
def test_a_banked_handover_starts_in_the_steady_turn(bank_deg: float, trim: str) -> None:
    """``rigid_body_mission.body_from`` of a banked point-mass state is the rigid body in the
    steady coordinated turn of that bank (``rigid_body.turn_rates``: 1/cos φ g, the body rates
    of the course turning): held at that bank and pitch by the attitude loops it neither sinks
    nor climbs (within 0.5 m over 2 s), keeps its bank within 1.5° and turns from the first
    second at the rigid body's own steady fraction of the coordinated rate (0.74–0.75). The
    same state trimmed level (1 g, no rates, what ``body_from`` was) sinks 1.2–2.7 m, swings
    2.2–2.7° off its bank and turns at 0.56–0.66 of it: it fails here."""
    state = AircraftState(0.0, 0.0, 0.0, 100.0, 0.0, 22.0, roll_rad=math.radians(bank_deg))
    body = rm.body_from(state, HOME_AMSL_M) if trim == "turn" else _level_trim_banked(state)
    demand = rb.AttitudeDemand(state.roll_rad, body.euler_rad[1], body.surfaces.throttle)
    body, ctrl = rb.trimmed(body, demand)
    tas = math.dist(body.velocity_ned_mps, (0.0, 0.0, 0.0))
    heights, rolls = [], []
    for i in range(100):
        body, ctrl, _ = rb.fly(body, ctrl, demand)
        heights.append(-body.position_ned_m[2])
        rolls.append(body.euler_rad[0])
        if i == 49:
            vn, ve, _ = body.velocity_ned_mps
            turned = math.atan2(ve, vn) / (G_MPS2 * math.tan(state.roll_rad) / tas)
    ok = (max(abs(h - 100.0) for h in heights) < 0.5,
          max(abs(r - state.roll_rad) for r in rolls) < math.radians(1.5), turned > 0.7)
    assert all(ok) == (trim == "turn"), ok


@pytest.mark.parametrize("nav_roll_deg, roll_deg, last_deg_s, rate", [
    (30.0, -170.0, 0.0, 90.0),     # error +200°: not wrapped, the demand rolls right
    (-30.0, 170.0, 0.0, -90.0),    # error −200°: past 160° and below +180°, no flip asked
    (-30.0, 170.0, 50.0, 90.0),    # ... and turned the long way round against a right roll
    (10.0, -160.0, -50.0, -90.0),  # error +170° while rolling left: on the long way round
    (20.0, -10.0, 0.0, 90.0),      # an ordinary error, clipped at RLL2SRV_RMAX
    (2.0, 0.0, 0.0, 8.0),
])
def test_roll_rate_demand_as_the_roll_controller(nav_roll_deg, roll_deg, last_deg_s,
                                                 rate) -> None:
    """``AP_RollController::get_servo_out`` takes ``nav_roll_cd − roll_sensor`` unwrapped
    (inverted, an error of +200° rolls on the way it points, where a wrapped −160° would
    reverse it) and turns the demand round only past 160° and at most +180°."""
    got = rb.roll_rate_demand_deg_s(math.radians(nav_roll_deg), math.radians(roll_deg),
                                    rb.PLANE_PARM, last_deg_s)
    assert got == pytest.approx(rate)


def test_angles_in_whole_centidegrees_cut_toward_zero() -> None:
    """The controllers' errors are ``nav_roll_cd − roll_sensor`` and ``nav_pitch_cd −
    pitch_sensor``, each angle an int32 of ``degrees·100`` (cut toward zero, not rounded):
    1.019° against 0.011° is 101 − 1 cd, 4.0 °/s at RLL2SRV_TCONST 0.25 (rounded 4.04)."""
    gains = replace(rb.PLANE_PARM, pitch_roll_ff=0.0)
    a, b = math.radians(1.019), math.radians(0.011)
    assert rb.roll_rate_demand_deg_s(a, b, gains) == pytest.approx(4.0, abs=1e-12)
    assert rb.roll_rate_demand_deg_s(-a, -b, gains) == pytest.approx(-4.0, abs=1e-12)
    assert rb.pitch_rate_demand_deg_s(a, 0.0, b, 22.0, 1.0, gains) == pytest.approx(
        4.0, abs=1e-12)


def test_the_stepper_flies_as_the_simulated_vehicle_steps_it() -> None:
    """``RigidBodyFlight`` (the simulated vehicle's AUTO): stepped a loop at a time and sampled
    every fifth, it flies ``fly_mission``'s track float for float (``fly_mission`` is that
    loop); once the last item is reached it stops where the navigation saw it (the body not
    advanced, later steps nothing); ``set_current`` restarts it from where it is."""
    items = [NavWaypoint((0.0, 0.0, 0.0)), NavWaypoint((300.0, 300.0, 110.0)),
             NavWaypoint((0.0, 700.0, 100.0))]
    start = AircraftState(2.0, 0.0, 0.0, 100.0, 0.3, 22.0, roll_rad=0.2)
    params = ArduPlaneParams.from_autopilot({})
    whole = rm.fly_mission(items, start, params, max_time_s=120.0, first=1)
    flight = rm.RigidBodyFlight(items, start, params, first=1)
    track = []
    for k in range(int(120.0 * rm.LOOP_HZ)):
        if k % 5 == 0:
            track.append(flight.sample())
        flight.step()
        if flight.completed:
            break
    assert whole.completed and flight.completed and [r.seq for r in flight.reached] == [1, 2]
    assert tuple(track) == whole.track[:-1] and flight.sample() == whole.track[-1]
    body = flight.body
    flight.step()
    assert flight.body is body and flight.state.t_s == pytest.approx(whole.track[-1].t_s)
    assert flight.set_current(1) and not flight.completed and flight.current_seq == 1
    flight.step()
    assert flight.body is not body and flight.body.t_s > body.t_s
    assert not flight.set_current(7)
