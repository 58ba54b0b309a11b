"""Flight model, ArduPlane-like guidance, mission runner and track metrics, checked against
what they must do independently of the SITL calibration."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.autopilot import guidance as gd
from companion.autopilot.flight_model import (
    CALM,
    AircraftState,
    Airframe,
    Command,
    Wind,
    level_turn_nose_rad,
    step,
)
from companion.autopilot.guidance_plan import GuidanceSettings, chord_for_sagitta, densify, derive
from companion.autopilot.mission_runner import ChangeSpeed, Jump, NavWaypoint, fly_mission
from companion.errors import InputError
from companion.geometry.pieces import Arc, Line
from companion.geometry.tracking import as_pieces, closest_approach_m, compare_track, crosstrack_m
from companion.planning.atmosphere import eas2tas

PARAMS = gd.ArduPlaneParams()
AIRFRAME = Airframe()
#: the airframe without the energy TECS's bank compensation puts in (its speed and height) and
#: without the pitch loop (the nose the pitch controller's turn offset raises): the turn's own
#: kinematics
STEADY = Airframe(tecs_roll_comp=0.0, pitch_roll_ff=0.0, tecs_pitch_loop=False)
HOME = PARAMS.home_amsl_m
FAST = settings(max_examples=40, deadline=None)


def level(east: float = 0.0, north: float = 0.0, up: float = 100.0, heading_deg: float = 0.0,
          eas: float = 22.0) -> AircraftState:
    return AircraftState(0.0, east, north, up, math.radians(heading_deg), eas)


# ---------------------------------------------------------------------------------- flight


def test_eas2tas_is_one_at_sea_level_and_grows_with_altitude() -> None:
    assert eas2tas(0.0) == pytest.approx(1.0)
    assert 1.03 < eas2tas(800.0) < 1.05  # ISA: ρ/ρ0 ≈ 0.926 at 800 m
    assert eas2tas(2000.0) > eas2tas(800.0)


@FAST
@given(st.floats(10.0, 60.0), st.booleans(), st.floats(15.0, 30.0))
def test_steady_turn_radius(bank_deg: float, right: bool, eas: float) -> None:
    """Held at bank φ (the slip built up) the aircraft circles with radius V²/(k·g·tanφ): the
    widest distance from where it started is the diameter; a right bank turns clockwise (the
    airframe without the bank's energy, whose speed gain widens the circle: below)."""
    phi = math.radians(bank_deg if right else -bank_deg)
    bank = 9.80665 * math.tan(phi)
    s = AircraftState(0.0, 0.0, 0.0, 100.0, 0.0, eas, roll_rad=phi,
                      turn_deficit_mps2=STEADY.excess_gain * bank, bank_accel_mps2=bank)
    tas = s.tas_mps(HOME, STEADY)
    radius = tas * tas / (STEADY.turn_efficiency * 9.80665 * math.tan(abs(phi)))
    widest = 0.0
    dt = 0.02
    for _ in range(int(1.2 * 2 * math.pi * radius / tas / dt)):
        s = step(s, Command(phi, 0.0, eas), dt, STEADY, HOME)
        widest = max(widest, math.hypot(s.east_m, s.north_m))
    assert widest == pytest.approx(2.0 * radius, rel=0.01)
    first = step(AircraftState(0.0, 0.0, 0.0, 100.0, 0.0, eas, roll_rad=phi),
                 Command(phi, 0.0, eas), dt, AIRFRAME, HOME)
    assert (first.heading_rad > 0.0) == right


def test_a_fresh_turn_overshoots_then_slips_into_the_sustained_rate() -> None:
    """Banked from level, the turn first takes more than the coordinated rate (the roll-in
    gain: the real plane's rudder mix), then settles at ``turn_efficiency`` of it; with
    ``rollin_gain = 1 − turn_efficiency`` and no response lag it starts coordinated and only
    slips (the airframe of before the instrumented fit). Without the bank's energy, whose
    speed gain slows the turn (below)."""
    phi = math.radians(50.0)
    for airframe, first in ((STEADY, "above"),
                            (Airframe(turn_efficiency=0.6, rollin_gain=None,
                                      slip_time_constant_s=2.7, turn_response_lag_s=0.0,
                                      tecs_roll_comp=0.0, pitch_roll_ff=0.0,
                                      tecs_pitch_loop=False),
                             "coordinated")):
        s = AircraftState(0.0, 0.0, 0.0, 100.0, 0.0, 22.0, roll_rad=phi, bank_accel_mps2=0.0)
        tas = s.tas_mps(HOME, airframe)
        full = 9.80665 * math.tan(phi) / tas
        rates = []
        for _ in range(int(8 * max(airframe.slip_time_constant_s,
                                   airframe.turn_response_lag_s) / 0.02) + 50):
            before = s.heading_rad
            s = step(s, Command(phi, 0.0, 22.0), 0.02, airframe, HOME)
            rates.append(math.remainder(s.heading_rad - before, 2 * math.pi) / 0.02)
        if first == "above":
            assert max(rates) > 1.1 * full  # 1.16 with the fitted roll-in gain
        else:
            assert rates[0] == pytest.approx(full, rel=0.02)
            assert all(a >= b - 1e-9 for a, b in zip(rates, rates[1:]))
        assert rates[-1] == pytest.approx(airframe.turn_efficiency * full, rel=0.01)


def test_a_steep_bank_puts_energy_in_that_tecs_takes_back() -> None:
    """Rolled into 58° from level (as the real zigzag flight, tests/data/real-instrumented:
    +1.9 m/s and +3.6 m within 2.5 s, 75 m²/s² of specific energy; back within ~5 s of the
    roll-out) the model gains speed then height, TECS_RLL2THR's throttle through SIM_Plane's
    thrust; its throttle loop takes it back once level again. Without TECS_RLL2THR nothing."""
    phi = math.radians(58.0)
    for airframe in (AIRFRAME, STEADY):
        s = level()
        tas0 = s.tas_mps(HOME, airframe)
        peak_speed = peak_energy = 0.0
        for _ in range(int(2.5 / 0.02)):
            s = step(s, Command(phi, 0.0, 22.0), 0.02, airframe, HOME)
            peak_speed = max(peak_speed, s.tas_mps(HOME, airframe) - tas0)
            peak_energy = max(peak_energy, s.energy_m2s2)
        if airframe is STEADY:
            assert peak_speed == pytest.approx(0.0, abs=1e-9) and s.up_m == 100.0
            continue
        assert 40.0 < peak_energy < 120.0
        assert 1.0 < peak_speed < 3.0
        assert 0.5 < s.energy_height_m < 5.0 and s.up_m > 100.5
        assert s.vertical_speed_mps > 0.0
        for _ in range(int(20.0 / 0.02)):
            s = step(s, Command(0.0, 0.0, 22.0), 0.02, airframe, HOME)
        assert abs(s.energy_m2s2) < 10.0
        assert abs(s.tas_mps(HOME, airframe) - tas0) < 0.3


def test_in_a_steady_turn_the_pitch_controllers_offset_raises_the_nose() -> None:
    """Held at 55° the nose settles above TECS's pitch demand by PTCH2SRV_TCONST times the
    feed-forward's excess over the turn flown, ``(g/V)·tanφ·sinφ − ψ̇·sinφ`` (the SITL plane
    slips: ψ̇ is 0.75 of the coordinated rate), ~4°; with PTCH2SRV_RLL 0 it settles below by
    the turn's own body pitch rate, and the flight path follows the nose less the rise a level
    turn needs."""
    phi = math.radians(55.0)
    settled = []
    for ff in (1.0, 0.0):
        airframe = Airframe(tecs_roll_comp=0.0, pitch_roll_ff=ff)
        bank = 9.80665 * math.tan(phi)
        s = AircraftState(0.0, 0.0, 0.0, 100.0, 0.0, 22.0, roll_rad=phi,
                          turn_deficit_mps2=airframe.excess_gain * bank, bank_accel_mps2=bank)
        for _ in range(int(10.0 / 0.02)):
            before = s.heading_rad
            s = step(s, Command(phi, 0.0, 22.0), 0.02, airframe, HOME)
        turn_rate = math.remainder(s.heading_rad - before, 2 * math.pi) / 0.02
        tas = s.tas_mps(HOME, airframe)
        excess = ff * 9.80665 / tas * math.tan(phi) * math.sin(phi) - turn_rate * math.sin(phi)
        nose = s.pitch_rad - s.pitch_demand_rad
        assert nose == pytest.approx(airframe.pitch_time_const_s * excess, rel=0.05)
        assert s.path_rad == pytest.approx(s.pitch_rad - level_turn_nose_rad(phi, airframe),
                                           abs=1e-3)
        settled.append(math.degrees(nose))
    assert 3.0 < settled[0] < 5.0 and settled[1] < -10.0


def test_the_lift_carries_the_vertical_acceleration() -> None:
    """A climb starting in a bank turns harder (the lift carries g plus the vertical
    acceleration; its horizontal share turns): the first step's turn at the same bank is
    larger with a climb command than without."""
    phi = math.radians(30.0)
    turned = []
    for climb in (0.0, 3.0):
        s = AircraftState(0.0, 0.0, 0.0, 100.0, 0.0, 22.0, roll_rad=phi)
        s = step(s, Command(phi, climb, 22.0), 0.02, STEADY, HOME)
        turned.append(s.heading_rad)
    assert turned[1] > turned[0] * 1.1


def test_roll_rate_is_limited_and_roll_settles() -> None:
    s = level()
    target = math.radians(60.0)
    rates = []
    for _ in range(200):
        s = step(s, Command(target, 0.0, 22.0, 0.25, math.radians(90.0)), 0.02, AIRFRAME,
                 HOME)
        rates.append(abs(s.roll_rate_rad_s))
    assert max(rates) <= math.radians(90.0) + 1e-12  # RLL2SRV_RMAX
    assert max(rates) > math.radians(85.0)  # a 60° step saturates it
    assert s.roll_rad == pytest.approx(target, abs=math.radians(0.5))


def test_climb_rate_follows_the_command_and_wind_drifts_the_track() -> None:
    s = level()
    w = Wind(east_mps=5.0)
    for _ in range(500):
        s = step(s, Command(0.0, 3.0, 22.0), 0.02, AIRFRAME, HOME, w)
    assert s.climb_rate_mps == pytest.approx(3.0, abs=1e-3)
    assert s.east_m == pytest.approx(50.0, abs=0.01)  # heading north, 10 s of 5 m/s east wind


def test_bad_values_are_refused() -> None:
    with pytest.raises(ValueError):
        Airframe(turn_efficiency=0.0)
    with pytest.raises(ValueError):
        AircraftState(0.0, math.nan, 0.0, 0.0, 0.0, 22.0)
    with pytest.raises(InputError, match="navl1_period_s"):
        gd.ArduPlaneParams(navl1_period_s=-1.0)


# -------------------------------------------------------------------------------- guidance


def test_params_from_autopilot_names_and_old_names() -> None:
    p = gd.ArduPlaneParams.from_autopilot({"NAVL1_PERIOD": 7, "TRIM_ARSPD_CM": 1800,
                                           "LIM_ROLL_CD": 4500, "WP_RADIUS": None})
    assert (p.navl1_period_s, p.airspeed_cruise_mps, p.roll_limit_deg) == (7.0, 18.0, 45.0)
    assert p.wp_radius_m == gd.ArduPlaneParams().wp_radius_m
    assert p.l1_distance_m(22.0) == pytest.approx(0.75 * 7 * 22 / math.pi)
    assert p.k_l1 == pytest.approx(4 * 0.75**2)


@FAST
@given(st.floats(0.0, 200.0), st.floats(0.0, 180.0), st.floats(10.0, 200.0),
       st.floats(1.0, 1.2))
def test_turn_distance(wp_radius: float, angle: float, l1: float, e2t: float) -> None:
    d90 = min(wp_radius * e2t * e2t, l1)
    d = gd.turn_distance_m(wp_radius, angle, l1, e2t)
    assert d == pytest.approx(d90 if angle >= 90 else d90 * angle / 90)
    assert gd.turn_distance_m(wp_radius, -angle, l1, e2t) == d


@FAST
@given(st.integers(0, 300), st.integers(0, 300), st.floats(0.0, 180.0))
def test_acceptance_radius_rules(param2: int, param3: int, angle: float) -> None:
    a = gd.acceptance_radius_m(param2, param3, 50.0, angle, 80.0, 1.03)
    if param2 > 0:
        assert a == min(param2, 255)  # replaces WP_RADIUS: unscaled, not capped at L1
    elif param3 > 0:
        assert a == 0.0
    else:
        assert a == gd.turn_distance_m(50.0, angle, 80.0, 1.03)


def test_finish_line_and_turn_angle() -> None:
    assert not gd.past_finish_line((0.0, 0.0), (100.0, 0.0), (99.0, 30.0))
    assert gd.past_finish_line((0.0, 0.0), (100.0, 0.0), (100.5, -30.0))
    assert gd.turn_angle_deg((0.0, 0.0), (100.0, 0.0), (100.0, 100.0)) == pytest.approx(90.0)
    assert gd.turn_angle_deg((0.0, 0.0), (100.0, 0.0), (100.0, -100.0)) == pytest.approx(-90.0)
    assert gd.turn_angle_deg((0.0, 0.0), (100.0, 0.0), None) == 90.0


@FAST
@given(st.floats(-60.0, 60.0), st.floats(-0.5, 0.5))
def test_l1_steers_back_toward_the_track(offset: float, heading_err: float) -> None:
    """On a northbound track, the lateral acceleration points back to the track (NE frame:
    east of the track → turn left, negative) once heading error no longer dominates."""
    vel = (23.0 * math.cos(heading_err), 23.0 * math.sin(heading_err))
    out, _ = gd.l1_waypoint((0.0, 0.0), (2000.0, 0.0), (500.0, offset), vel, heading_err,
                            gd.L1State(), PARAMS, 0.1)
    assert abs(out.lateral_accel_mps2) <= PARAMS.k_l1 * 23.0**2 / out.l1_distance_m + 1e-9
    assert out.crosstrack_m == pytest.approx(-offset, abs=1e-9)
    if offset == 0.0 and heading_err == 0.0:
        assert out.lateral_accel_mps2 == 0.0
    elif abs(offset) > 20.0 and abs(heading_err) < 0.1:
        assert out.lateral_accel_mps2 * offset < 0.0


def test_l1_flies_to_the_start_when_far_behind_it() -> None:
    out, _ = gd.l1_waypoint((0.0, 0.0), (1000.0, 0.0), (-500.0, 0.0), (23.0, 0.0), 0.0,
                            gd.L1State(), PARAMS, 0.1)
    assert out.nu_rad == pytest.approx(0.0)


@FAST
@given(st.floats(-60.0, 60.0, allow_subnormal=False), st.floats(12.0, 30.0))
def test_roll_command_limits(accel: float, eas: float) -> None:
    roll = gd.roll_command_rad(accel, 0.0, eas, PARAMS)
    assert abs(roll) <= math.radians(PARAMS.roll_limit_deg) + 1e-12
    assert (roll > 0) == (accel > 0) or accel == 0.0


def test_altitude_slope() -> None:
    assert gd.altitude_slope_offset_m(100.0, 110.0, PARAMS) == 0.0  # under ALT_SLOPE_MIN
    off = gd.altitude_slope_offset_m(100.0, 200.0, PARAMS)
    half = gd.target_altitude_m((0.0, 0.0), (1000.0, 0.0), (500.0, 0.0), 100.0, 200.0, off)
    assert half == pytest.approx(150.0)
    beyond = gd.target_altitude_m((0.0, 0.0), (1000.0, 0.0), (1001.0, 0.0), 100.0, 200.0, off)
    assert beyond == 200.0


def test_tecs_climb_rate_within_limits() -> None:
    s = gd.tecs_start(100.0)
    rates = []
    for _ in range(300):
        r, s = gd.tecs_climb_rate(300.0, 100.0, s, PARAMS, 0.1)
        rates.append(r)
    assert max(rates) <= PARAMS.climb_max_mps and min(rates) >= -PARAMS.sink_max_mps
    assert s.hgt_dem_m <= 100.0 + PARAMS.climb_max_mps * 30.0 + 1e-9


# ---------------------------------------------------------------------------- the mission


def square(side: float = 800.0, alt: float = 100.0) -> list[NavWaypoint]:
    return [NavWaypoint((0.0, side, alt)), NavWaypoint((side, side, alt)),
            NavWaypoint((side, 0.0, alt)), NavWaypoint((0.0, 0.0, alt))]


def test_mission_reaches_every_waypoint_in_order_and_is_deterministic() -> None:
    a = fly_mission(square(), level(), PARAMS, seq_offset=1)
    b = fly_mission(square(), level(), PARAMS, seq_offset=1)
    assert a == b
    assert a.completed and [e.seq for e in a.reached] == [1, 2, 3, 4]
    assert [e.passed for e in a.reached][:3] == [False, False, False]  # turn anticipation
    assert all(e.distance_m <= 60.0 for e in a.reached)


def test_param3_makes_acceptance_zero_so_the_finish_line_ends_the_leg() -> None:
    items = [NavWaypoint((0.0, 600.0, 100.0), pass_m=20.0), NavWaypoint((600.0, 600.0, 100.0))]
    r = fly_mission(items, level(), PARAMS)
    assert r.reached[0].passed
    # the pass-by target lies 20 m beyond the waypoint on the leg
    assert r.reached[0].distance_m < 2.0


def test_param2_replaces_wp_radius() -> None:
    items = [NavWaypoint((0.0, 600.0, 100.0), acceptance_m=120.0),
             NavWaypoint((600.0, 600.0, 100.0))]
    r = fly_mission(items, level(), PARAMS)
    assert 110.0 < r.reached[0].distance_m <= 120.0


def test_change_speed_runs_when_the_preceding_nav_is_reached() -> None:
    """AP_Mission starts the DO items after a NAV item when that item completes
    (``advance_current_nav_cmd`` walks from the completed item to the next NAV)."""
    items = [NavWaypoint((0.0, 1500.0, 100.0)), ChangeSpeed(28.0),
             NavWaypoint((0.0, 3000.0, 100.0))]
    r = fly_mission(items, level(), PARAMS)
    before = [s for s in r.track if s.north_m > 1000.0 and s.seq == 0]
    after = [s for s in r.track if s.north_m > 2500.0 and s.seq == 2]
    assert before and math.hypot(before[-1].v_east_mps, before[-1].v_north_mps) < 25.0
    assert after and math.hypot(after[-1].v_east_mps, after[-1].v_north_mps) > 27.0
    ignored = fly_mission([items[0], ChangeSpeed(99.0), items[2]], level(), PARAMS)
    assert max(math.hypot(s.v_east_mps, s.v_north_mps) for s in ignored.track) < 25.0


def test_do_jump_repeats_the_loop() -> None:
    items = [*square(), Jump(0, 1), NavWaypoint((0.0, 400.0, 100.0))]
    r = fly_mission(items, level(), PARAMS)
    assert [e.seq for e in r.reached] == [0, 1, 2, 3, 0, 1, 2, 3, 5]


def test_mission_errors() -> None:
    with pytest.raises(InputError, match="NAV_WAYPOINT"):
        fly_mission([ChangeSpeed(20.0)], level(), PARAMS)
    with pytest.raises(InputError, match="jump target"):
        fly_mission([NavWaypoint((0.0, 100.0, 100.0)), Jump(7, 1)], level(), PARAMS)
    with pytest.raises(InputError):
        NavWaypoint((0.0, 0.0, 100.0), acceptance_m=-1.0)


def test_wind_still_reaches_the_waypoints() -> None:
    r = fly_mission(square(), level(), PARAMS, wind=Wind(east_mps=6.0, north_mps=-3.0))
    assert r.completed and len(r.reached) == 4
    calm = fly_mission(square(), level(), PARAMS, wind=CALM)
    assert r.track[-1].t_s != calm.track[-1].t_s


# -------------------------------------------------------------------------------- metrics


def _brute_closest(track: np.ndarray, p: np.ndarray) -> float:
    best = math.inf
    for a, b in zip(track[:-1], track[1:]):
        for t in np.linspace(0.0, 1.0, 401):
            best = min(best, float(np.linalg.norm(a + t * (b - a) - p)))
    return best


@FAST
@given(st.lists(st.tuples(*[st.floats(-100, 100)] * 3), min_size=2, max_size=6),
       st.tuples(*[st.floats(-100, 100)] * 3))
def test_closest_approach_matches_brute_force(track: list, point: tuple) -> None:
    got = closest_approach_m(track, point)
    brute = _brute_closest(np.array(track), np.array(point))
    longest = max(math.dist(a, b) for a, b in zip(track, track[1:]))
    assert brute - longest / 800.0 - 1e-9 <= got <= brute + 1e-9  # samples 1/400 apart


def test_crosstrack_zero_on_the_path_and_pieces_as_dicts() -> None:
    arc = Arc((0.0, 0.0, 100.0), (0.0, 0.0, 1.0), 50.0, (50.0, 0.0, 100.0), math.pi / 2)
    pieces = [Line((50.0, -200.0, 100.0), (50.0, 0.0, 100.0)), arc]
    on_path = [pieces[0].point_at(s) for s in np.linspace(0, 200, 21)] + arc.sample(5.0)
    assert crosstrack_m(on_path, pieces).max() < 0.01
    shifted = [(x + 3.0, y, z + 50.0) for x, y, z in pieces[0].sample(10.0)]
    assert crosstrack_m(shifted, [p.to_dict() for p in pieces]) == pytest.approx(3.0)
    cmp = compare_track(on_path, pieces, [(0.0, 0.0, 100.0)])
    assert cmp.corners[0].planned_m == pytest.approx(50.0)
    assert cmp.corners[0].flown_m == pytest.approx(50.0, abs=0.1)
    assert as_pieces([p.to_dict() for p in pieces]) == pieces


def test_metrics_bad_input() -> None:
    with pytest.raises(InputError, match="pieces"):
        as_pieces([{"type": "spline"}])
    with pytest.raises(InputError, match="track"):
        closest_approach_m([], (0.0, 0.0, 0.0))


# ------------------------------------------------------------------------- guidance plan


@FAST
@given(st.floats(12.0, 30.0), st.floats(30.0, 70.0), st.floats(4.0, 25.0),
       st.floats(0.6, 0.9))
def test_derived_radius_respects_bank_and_l1_authority(v: float, roll: float, period: float,
                                                       damping: float) -> None:
    g = derive(GuidanceSettings("ardupilot", v, roll, period, damping, 50.0))
    need = g.groundspeed_mps**2 / g.turn_radius_m
    assert need <= g.bank_accel_mps2 + 1e-9 and need <= g.l1_accel_mps2 + 1e-9
    assert g.l1_accel_mps2 == pytest.approx(4 * damping**2 * g.groundspeed_mps**2
                                            / g.l1_distance_m)
    assert 1 <= g.acceptance_m <= 255
    assert g.point_spacing_m <= max(g.acceptance_m, 1) + 1e-9
    assert g.crosstrack_ok == (g.l1_distance_m <= g.turn_radius_m)
    assert bool(g.fixes) == (not g.crosstrack_ok or g.limited_by == "L1 authority")


def test_px4_settings_leave_param2_alone() -> None:
    g = derive(GuidanceSettings.from_px4({"FW_AIRSPD_TRIM": 18.0, "NPFG_PERIOD": 5.0}))
    assert g.acceptance_m == 0 and "NPFG_PERIOD" in g.verdict


def test_densify_chords_and_sagitta() -> None:
    arc = Arc((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 40.0, (40.0, 0.0, 0.0), 2.0)
    line = Line(arc.end, (arc.end[0], arc.end[1] + 100.0, 0.0))
    pts = densify([arc, line], 15.0, max_sagitta_m=2.0)
    assert pts[0] == arc.start and pts[-1] == line.end
    chords = [math.dist(a, b) for a, b in zip(pts[:-2], pts[1:-1])]
    assert max(chords) <= min(15.0, chord_for_sagitta(40.0, 2.0)) + 1e-9
    with pytest.raises(InputError):
        densify([], 10.0)
