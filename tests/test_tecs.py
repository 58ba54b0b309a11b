"""ArduPlane's TECS (``companion/autopilot/tecs.py``) flying the rigid-body plane
(``rigid_body``): its value types, holding a height and speed, climbing to a new height
within TECS_CLMB_MAX, and a real calibration flight's mission flown closed loop
(``rigid_body_mission``)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from companion.autopilot import rigid_body as rb
from companion.autopilot import rigid_body_mission as rm
from companion.autopilot import tecs
from companion.autopilot.guidance import ArduPlaneParams
from companion.planning.atmosphere import eas2tas
from tests import sitl_flights as sf

HOME_AMSL_M = 584.0
MODEL = replace(rb.PLANE, physics_rate_hz=400.0)


@pytest.mark.parametrize("make", [
    lambda: tecs.TecsParams(time_const_s=0.0),
    lambda: tecs.TecsParams(pitch_min_deg=20.0),
    lambda: tecs.TecsParams(throttle_max=1.5),
    lambda: tecs.TecsState(math.nan, 22.0),
])
def test_value_types_refuse_bad_values(make) -> None:
    with pytest.raises(ValueError):
        make()


def test_params_from_the_autopilot() -> None:
    p = tecs.TecsParams.from_params({"TECS_PITCH_MAX": 0.0, "PTCH_LIM_MAX_DEG": 25.0,
                                     "TRIM_THROTTLE": 45.0, "THR_MAX": 80.0})
    assert (p.pitch_max_deg, p.throttle_cruise_pct, p.throttle_max) == (25.0, 45.0, 0.8)
    assert tecs.TecsParams.from_params({}).pitch_max_deg == 15.0  # TECS_PITCH_MAX's default


def fly(height_demand_m: float, seconds: float) -> list[tuple[float, float, float, float]]:
    """From trimmed level flight at 22 m/s on the airspeed sensor, 100 m up: TECS and the
    attitude loops holding ``height_demand_m`` at 22 m/s; (t, height, the sensor's airspeed,
    climb rate) each 50 Hz loop."""
    # the airspeed sensor reads SIM_Aircraft's EAS over EAS2TAS (``sensor_eas_mps``)
    trim = rb.level_trim(22.0 * eas2tas(HOME_AMSL_M + 100.0), HOME_AMSL_M + 100.0, MODEL)
    body = trim.state(altitude_m=100.0, home_amsl_m=HOME_AMSL_M)
    demand = rb.AttitudeDemand(0.0, trim.alpha_rad, trim.throttle)
    body, ctrl = rb.trimmed(body, demand, model=MODEL)
    ts = tecs.start(100.0, 0.0, body.sensor_eas_mps * body.eas2tas, trim.alpha_rad)
    out = []
    for k in range(int(seconds * 50)):
        up = -body.position_ned_m[2]
        climb = -body.velocity_ned_mps[2]
        ax = rb.specific_force_body_mps2(body, MODEL)[0] + body.dcm[6] * 9.80665
        ts = tecs.update_50hz(ts, climb, body.sensor_eas_mps, body.eas2tas, ax)
        if k % 5 == 0:
            ts = tecs.update_pitch_throttle(ts, height_demand_m, 22.0, up, body.eas2tas,
                                            body.euler_rad[0], 0.0)
        body, ctrl, _ = rb.fly(body, ctrl, rb.AttitudeDemand(0.0, ts.pitch_dem_rad,
                                                             ts.throttle_dem), model=MODEL)
        out.append((body.t_s, -body.position_ned_m[2], body.sensor_eas_mps,
                    -body.velocity_ned_mps[2]))
    return out


def test_holds_height_and_speed() -> None:
    """TECS's nominal throttle (TRIM_THROTTLE 50 %) is above the level trim's 45 %: the
    plane rises ~1 m before the throttle integrator takes the difference, then settles."""
    rows = fly(100.0, 30.0)
    assert all(abs(h - 100.0) < 1.5 and abs(v - 22.0) < 0.5 for _, h, v, _ in rows)
    assert all(abs(h - 100.0) < 0.1 and abs(v - 22.0) < 0.05 for t, h, v, _ in rows if t > 20)


def test_climbs_to_a_new_height_within_the_climb_limit() -> None:
    """A 20 m step: TECS's height demand is rate-limited to TECS_CLMB_MAX (5 m/s) and lagged
    (TECS_HDEM_TCONST 3 s); the plane follows within the limit and settles there."""
    rows = fly(120.0, 30.0)
    assert max(c for *_, c in rows) < 5.5
    t_reach = next(t for t, h, _, _ in rows if h > 118.0)
    assert 4.0 < t_reach < 15.0
    assert all(abs(h - 120.0) < 1.5 for t, h, _, _ in rows if t > 20.0)
    assert all(abs(v - 22.0) < 2.0 for _, _, v, _ in rows)


def test_a_calibration_mission_flown_closed_loop() -> None:
    """``A_plain_wpr50`` (a FIT flight of the calibration, plain waypoints at the defaults):
    the rigid body under TECS at SIM_RATE_HZ flies the whole mission, its cross-track RMS
    within 20 % of the real plane's (measured −1 %) and its corners within 3 m (measured
    21.1 / 17.2 / 16.1 / 17.5 m for the real 22.4 / 16.1 / 15.8 / 17.1 m)."""
    f = sf.flights()["A_plain_wpr50"]
    params = ArduPlaneParams.from_autopilot(f["params"])
    result = rm.fly_mission(sf.mission_items(f), sf.start_state(f), params, f["params"],
                            seq_offset=f["first_seq"], max_time_s=900.0)
    assert result.completed
    cmp = sf.measure(f, result)
    for c, real in zip(cmp.corners, f["real"]["corners_m"]):
        assert abs(c.flown_m - real) < 3.0
    rms = f["real"]["crosstrack_rms_m"]
    assert abs(cmp.crosstrack_rms_m - rms) <= 0.2 * rms


@pytest.mark.parametrize("nav_roll_deg, load", [(0.0, 1.0), (60.0, 2.0), (-60.0, 2.0),
                                                (89.0, 1.0 / math.cos(math.radians(85.0)))])
def test_stall_prevention_raises_the_minimum_speed_by_the_load_factor(nav_roll_deg, load) -> None:
    """``Plane::update_load_factor`` hands TECS ``1/cos(nav_roll)`` (the bank at most 85°)
    and ``_update_speed`` raises TASmin by its square root: a speed demand far below the
    minimum ends at AIRSPEED_MIN·EAS2TAS·√load (a load factor of ``1/√cos`` would give
    11.9 m/s instead of 14.1 at 60°)."""
    ratio = eas2tas(HOME_AMSL_M + 100.0)
    s = replace(tecs.start(100.0, 0.0, 22.0 * ratio, 0.0), tas_dem_adj_mps=5.0)
    s = tecs.update_pitch_throttle(s, 100.0, 5.0, 100.0, ratio, 0.0, math.radians(nav_roll_deg))
    assert s.tas_dem_adj_mps == pytest.approx(10.0 * ratio * math.sqrt(load), rel=1e-12)


@pytest.mark.parametrize("tas_over_max, neg_rate", [(-0.5, tecs.DEFAULTS.sink_max_mps),
                                                     (0.0, tecs.DEFAULTS.sink_max_mps),
                                                     (0.5, tecs.DEFAULTS.sink_min_mps)])
def test_deceleration_limit_with_tasmax_wound_down_to_cruise(tas_over_max, neg_rate) -> None:
    """With TASmax wound down to the cruise speed (the throttle held at its top,
    ``_update_speed``), ``_update_speed_demand``'s ``linear_interpolate(velRateNegMax,
    velRateNegCruise, TAS, TASmax, TAScruise)`` spans nothing: it gives the low end
    (0.9·TECS_SINK_MAX·g/TASmax) up to TASmax and the high end (TECS_SINK_MIN's) above it."""
    ratio = eas2tas(HOME_AMSL_M + 100.0)
    cruise = tecs.DEFAULTS.airspeed_cruise_mps * ratio
    s = replace(tecs.start(100.0, 0.0, cruise + tas_over_max, 0.0), tas_max_mps=cruise,
                tas_dem_adj_mps=cruise)
    s = tecs.update_pitch_throttle(s, 100.0, 12.0, 100.0, ratio, 0.0, 0.0)
    step = 0.9 * neg_rate * 9.80665 / cruise * 0.1
    assert s.tas_dem_adj_mps == pytest.approx(cruise - step, rel=1e-12)


def test_the_attitude_loops_fly_the_demands_of_the_loop_before(monkeypatch) -> None:
    """ArduPlane runs its fast tasks (``stabilize``, ``set_servos``) before the scheduled ones
    (``update_speed_height``, ``navigate``, ``update_alt``: TECS and L1): each loop's attitude
    loops fly the demands the loops before computed, and a TECS update's pitch demand is
    first flown after the physics has moved on to the next loop."""
    events: list[tuple[str, float]] = []
    control, update, advance = rb.attitude_loops, tecs.update_pitch_throttle, rb.advance

    def logged_control(*args):
        events.append(("control", args[7].pitch_rad))  # the demand
        return control(*args)

    def logged_update(*args, **kwargs):
        s = update(*args, **kwargs)
        events.append(("tecs", min(max(s.pitch_dem_rad, math.radians(-20.0)),
                                   math.radians(25.0))))
        return s

    def logged_advance(*args, **kwargs):
        events.append(("advance", math.nan))
        return advance(*args, **kwargs)
    monkeypatch.setattr(rb, "attitude_loops", logged_control)
    monkeypatch.setattr(tecs, "update_pitch_throttle", logged_update)
    monkeypatch.setattr(rb, "advance", logged_advance)
    f = sf.flights()["A_plain_wpr50"]
    params = ArduPlaneParams.from_autopilot(f["params"])
    rm.fly_mission(sf.mission_items(f), sf.start_state(f), params, f["params"],
                   seq_offset=f["first_seq"], model=MODEL, max_time_s=2.0)
    tecs_at = [k for k, (name, _) in enumerate(events) if name == "tecs"][1:]  # not the start's
    assert len(tecs_at) >= 15
    for k in tecs_at[:-1]:
        assert events[k - 1][0] == "control" and events[k + 1][0] == "advance", events[k - 1:k + 2]
        assert events[k + 2] == ("control", events[k][1])
