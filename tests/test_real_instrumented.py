"""The airframe model held to instrumented real ArduPlane SITL flights it was not fitted on.

``tests/data/real-instrumented/`` (README there) holds real flights that log the roll loop:
ATTITUDE (roll), NAV_CONTROLLER_OUTPUT (nav_roll, the roll the L1/loiter controller demanded),
VFR_HUD and GLOBAL_POSITION_INT. The airframe's roll and turn constants (``Airframe``'s defaults)
were fitted by ``benchmarks/fit_airframe.py`` on the ``FIT`` flights only; the ``HELD_OUT``
ones are held to the stated tolerances (``tests/instrumented_flights.py`` says how each is
measured):

- roll loop: the model's roll, driven by the logged nav_roll, within ``ROLL_RMS_DEG`` (RMS) of
  the real roll, and its steepest roll (a steep roll-in's overshoot) within ``PEAK_ROLL_DEG``
  of the real plane's;
- turn: over 4 s windows, the course the model turns through at the real roll and speed within
  ``TURN_RMS_DEG`` (RMS over the windows) of the real course change;
- whole flight: the stored mission flown by the models from the logged state stays within
  ``GAP_RMS_M`` (RMS, horizontal) of the real track.

The guidance model has no fitted constants (ArduPlane's parameters only), so it is held to every
instrumented flight of plain waypoints with nav_roll at 10 Hz (``GUIDANCE``): fed the real
state, its roll demand within ``GUIDANCE_ROLL_RMS_DEG`` and its cross-track within
``GUIDANCE_XTRACK_RMS_M`` of what the real autopilot reported; and its circle controller
(``update_loiter``: capture and circle modes, the radius × EAS2TAS²) to every flight with
NAV_LOITER_TURNS (``LOITER_GUIDANCE``), within ``LOITER_ROLL_RMS_DEG`` and
``LOITER_XTRACK_RMS_M``; and there the mission logic fed the real track (the turns counted in
1/256, the heading exit) ends each loiter within ``LOITER_EXIT_S`` of the real autopilot.

Each tolerance is one a wrong airframe misses: the last test flies the held-out flights with
the airframe of before this fit (a turn coordinated at the roll-in whose slip builds over
2.7 s) and with a coordinated one, and both must fail the turn tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest

from companion.autopilot.flight_model import Airframe
from tests import instrumented_flights as fl

#: flights that log TECS's pitch demand (nav_pitch), the fit flights' missions re-flown: held to
#: the pitch loop (nothing of it is fitted: PTCH2SRV_TCONST, PTCH2SRV_RLL, TECS's defaults and
#: SIM_Plane's lift)
PITCH_LOOP = ("loiter_arcs_pitch", "zigzag_pitch")
#: the flights the roll and turn constants were fitted on
FIT = ("loiters", "zigzag")
#: the flights held out of the fit
HELD_OUT = ("after_defaults", "sync_defaults", "sync_period7")
#: held out too, from the real tier's own tlog (NAV_CONTROLLER_OUTPUT at the station's default
#: rate, too slow for the roll and turn replays): the whole flight only. Uploads that ``sync``
#: made against a closed-loop fit of the turn (``benchmarks/fit_airframe.py``): 1.9 and 1.7 m;
#: the upload with every arc at the L1 look-ahead (issue 14's), at the defaults: 1.1 m
HELD_OUT_TRACK = ("closedloop_defaults", "closedloop_period7", "l1radius_defaults")
#: recorded for the circle controller only (not fitted on, not held to the airframe's
#: tolerances): ``loiter_all_arcs_d40``'s mission (tests/data/arduplane_sitl_flights.json, a
#: fit flight of the simulator's calibration) re-flown with the roll loop logged, its six
#: NAV_LOITER_TURNS entered on the tangent from a straight leg, most of them climbing
GUIDANCE_ONLY = ("loiter_arcs",)
#: recorded for the rigid-body model (``tests/test_rigid_body.py``, nothing of it fitted): the
#: ``zigzag`` mission re-flown at NAVL1_PERIOD 7 with the pitch loop logged; not held to the
#: point mass's tolerances
RIGID_BODY_ONLY = ("zigzag_p7",)
#: the pitch side logged at 40 Hz (``NAME.fast.csv.gz``: servos, load factor, PID_TUNING; and
#: TECS's own log), the FIT calibration flights ``B40_c2_wpr50_L1p7``'s and ``B40_c2_wpr50``'s
#: mission (NAVL1_PERIOD 7 and 15), the ``zigzag`` one and new densified missions (six simple
#: transitions; three γ1 among six at dsensor 40, one at 80) at NAVL1_PERIOD 7: not fitted on
#: nor held to a tolerance yet (tests/test_real_instrumented_fast.py checks the recordings)
PITCH_FAST = ("B40_L1p7_pitch", "zigzag_period7_pitch", "B40_defaults_pitch",
              "octo_d40_period7_pitch", "gamma_d40_period7_pitch", "gamma_d80_period7_pitch")

#: held-out: 0.43–0.72° with the roll controller's 3 Hz rate-target filter and one 50 Hz
#: loop of latency, the roll rate's lag (0.121 s) fitted on the FIT flights' roll; without the
#: two, the lag 0.137 s fitted on whole flights: 0.65–1.01° (sync_period7 misses)
ROLL_RMS_DEG = 1.0
#: held-out: 3.4°, 3.6°, 7.5° (period 7's quick corrections); the airframe of before: 7.6°,
#: 7.9°, 11.8°; a coordinated turn 10–14°
TURN_RMS_DEG = 8.0
#: held-out: 1.2, 1.3, 1.7 m; the airframe of before: 4.5 m at the defaults
GAP_RMS_M = 3.0


#: flights of NAV_WAYPOINTs only whose NAV_CONTROLLER_OUTPUT was logged at 10 Hz
GUIDANCE = ("after_defaults", "sync_defaults", "sync_period7", "zigzag")
#: measured 0.31–1.49° (period 7's quick corrections the most); with the L1 distance 12 % off
#: (÷2.8 for ÷π) 2.06–2.52°
GUIDANCE_ROLL_RMS_DEG = 1.8
#: measured 0.35–0.91 m
GUIDANCE_XTRACK_RMS_M = 1.5

#: flights with NAV_LOITER_TURNS whose NAV_CONTROLLER_OUTPUT was logged at 10 Hz
LOITER_GUIDANCE = ("loiters", "loiter_arcs")
#: the circle controller fed the real state, measured: nav_roll 0.33–0.48° RMS, cross-track
#: (outside the circle) 0.26–0.43 m; with the radius not scaled by EAS2TAS² 1.3–2.8° and
#: 3.5–4.3 m
LOITER_ROLL_RMS_DEG = 1.0
LOITER_XTRACK_RMS_M = 1.0
#: the loiter's end decided on the real track, measured: within 0.1 s of the real one on all
#: ten loiters (3.5–55.8 s long; two of them the extra whole circle of a missed heading)
LOITER_EXIT_S = 0.3


def rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a * a)))


def test_every_instrumented_flight_is_fit_or_held_out() -> None:
    groups = (FIT, HELD_OUT, HELD_OUT_TRACK, GUIDANCE_ONLY, PITCH_LOOP, PITCH_FAST,
              RIGID_BODY_ONLY)
    assert set().union(*groups) == set(fl.names())
    assert sum(map(len, groups)) == len(fl.names())


@pytest.mark.parametrize("name", HELD_OUT)
def test_held_out_roll_follows_the_real_roll_loop(name: str) -> None:
    err = rms(fl.roll_replay(fl.flight(name), Airframe()))
    assert err <= ROLL_RMS_DEG, f"roll RMS error {err:.2f}°"


#: held-out: the steepest roll the model flies from the logged nav_roll, 1.6–1.8° short of the
#: real plane's (68.3–70.8° for a demand of 65°); the roll loop without ArduPlane's rate-target
#: filter and control-loop latency (the lag 0.137 s) falls 4.5–4.8° short: it never overshoots
PEAK_ROLL_DEG = 2.5
#: that roll loop
NO_OVERSHOOT = Airframe(roll_rate_lag_s=0.137, roll_rate_target_hz=0.0, roll_loop_delay_s=0.0)


def peak_roll_error(name: str, airframe: Airframe) -> float:
    """The model's steepest roll, driven by the logged nav_roll, less the real steepest (deg)."""
    f = fl.flight(name)
    err = fl.roll_replay(f, airframe)
    real = np.interp(f.t_s[0] + fl.DT_S * np.arange(len(err)), f.t_s, f.cols["roll"])
    return float(np.abs(real + err).max() - np.abs(real).max())


@pytest.mark.parametrize("name", HELD_OUT)
def test_held_out_roll_overshoots_a_steep_roll_in_as_the_real_one(name: str) -> None:
    err = peak_roll_error(name, Airframe())
    assert abs(err) <= PEAK_ROLL_DEG, f"steepest roll {err:+.1f}° from the real one"


def test_a_roll_loop_without_the_filter_and_latency_falls_short_of_the_peak() -> None:
    worst = min(peak_roll_error(n, NO_OVERSHOOT) for n in HELD_OUT)
    assert worst < -PEAK_ROLL_DEG, f"{worst:+.1f}°"


@pytest.mark.parametrize("name", HELD_OUT)
def test_held_out_turn_follows_the_real_turn(name: str) -> None:
    err = rms(fl.turn_replay(fl.flight(name), Airframe()))
    assert err <= TURN_RMS_DEG, f"course RMS error over 4 s windows {err:.2f}°"


#: held-out: the model's speed gain correlates 0.89–0.90 with the real one, its amplitude
#: 0.74–0.80 of it (the fit flights 0.93–0.94, 0.76–0.91; no constant of it is fitted; before
#: the pitch loop 0.91–0.93 at 0.87–0.97: TECS's pitch loop moves some of it into height
#: sooner; before the throttle's limits and the turn's induced drag 0.76–0.83)
SPEED_CORRELATION = 0.85
SPEED_AMPLITUDE = (0.75, 1.33)
#: held-out flights whose speed gain the model does not yet reach, with the amplitude it does
#: reach as a floor (a regression fails): at NAVL1_PERIOD 7's steep roll-ins the model's pitch
#: loop puts the energy into height sooner than the real plane's, and the induced drag (held to
#: the loiters' steady circles, test_the_turns_drag_is_sim_planes_induced_drag) takes 0.02
#: more (0.756 without it)
SPEED_AMPLITUDE_MISSES = {"sync_period7": 0.73}


def _speed_target(name: str):
    if name in SPEED_AMPLITUDE_MISSES:
        return pytest.param(name, marks=pytest.mark.xfail(
            strict=True, reason=f"known miss: amplitude ≥ {SPEED_AMPLITUDE_MISSES[name]}"))
    return name


def _speed_gain(name: str) -> tuple[float, float]:
    real, model = fl.speed_replay(fl.flight(name), Airframe())
    return float(np.corrcoef(real, model)[0, 1]), float(model.std() / real.std())


@pytest.mark.parametrize("name", [_speed_target(n) for n in HELD_OUT])
def test_held_out_speed_gain_follows_the_real_one(name: str) -> None:
    corr, amplitude = _speed_gain(name)
    assert corr >= SPEED_CORRELATION, f"correlation {corr:.2f}"
    assert SPEED_AMPLITUDE[0] <= amplitude <= SPEED_AMPLITUDE[1], f"amplitude {amplitude:.2f}"


@pytest.mark.parametrize("name", sorted(SPEED_AMPLITUDE_MISSES))
def test_known_speed_gain_misses_stay_above_their_floor(name: str) -> None:
    corr, amplitude = _speed_gain(name)
    assert corr >= SPEED_CORRELATION, f"correlation {corr:.2f}"
    assert SPEED_AMPLITUDE_MISSES[name] <= amplitude, f"amplitude {amplitude:.2f}"


def test_without_the_banks_energy_the_speed_gain_is_missed() -> None:
    # without TECS_RLL2THR and the pitch loop (which trades speed for the nose's climb) the
    # speed holds; without TECS_RLL2THR alone it follows the nose's climb, not the real gain
    real, model = fl.speed_replay(fl.flight("sync_defaults"), Airframe(
        tecs_roll_comp=0.0, pitch_roll_ff=0.0, tecs_pitch_loop=False))
    assert model.std() < 0.1 * real.std()
    real, model = fl.speed_replay(fl.flight("sync_defaults"), Airframe(tecs_roll_comp=0.0))
    assert float(np.corrcoef(real, model)[0, 1]) < SPEED_CORRELATION
    assert model.std() / real.std() < SPEED_AMPLITUDE[0]


#: in banks beyond 20°: the model's nose above TECS's demand within 2.0–2.5° RMS of the real
#: one (with no pitch loop, the nose at TECS's demand, 3.4–3.9°; without the pitch
#: controller's turn offset 11–13°, 7–9° below), its mean within 0.1–0.4° of the real 2.2–2.5°
#: (benchmarks/pitch_loop.py prints them)
PITCH_RMS_DEG = 3.0
PITCH_MEAN_DEG = 1.0


@pytest.mark.parametrize("name", PITCH_LOOP)
def test_the_nose_rises_above_tecs_demand_as_the_pitch_controller_makes_it(name: str) -> None:
    real, model = fl.pitch_replay(fl.flight(name), Airframe())
    assert len(real) > 1000
    assert rms(model - real) <= PITCH_RMS_DEG, f"RMS error {rms(model - real):.2f}°"
    assert abs(model.mean() - real.mean()) <= PITCH_MEAN_DEG, \
        f"mean {model.mean():.2f}° against {real.mean():.2f}°"


def test_without_the_turn_offset_the_nose_misses_the_pitch_tolerance() -> None:
    for name in PITCH_LOOP:
        real, model = fl.pitch_replay(fl.flight(name), Airframe(pitch_roll_ff=0.0))
        assert rms(model - real) > PITCH_RMS_DEG and \
            abs(model.mean() - real.mean()) > PITCH_MEAN_DEG


#: the speed side of a steep turn as ArduPlane and SIM_Plane have it (``Airframe``'s
#: ``throttle_limits`` and ``induced_drag``, off by default: README "The simulator, held to a
#: real ArduPlane")
SPEED_SIDE = Airframe()
#: held-out: the model's TECS throttle at the logged roll within 4.0–5.6 % RMS of the logged
#: throttle (nothing of it fitted: firmware defaults, SIM_Plane's thrust); like the real one's
#: (99.9th percentile 10 % per 0.1 s, stopping at 100 % in 62–68° roll-ins) it moves at most
#: THR_SLEWRATE and stops at THR_MAX; without the two limits it asks for up to 129 %
THROTTLE_RMS_PCT = 7.0
THR_SLEW_PCT_PER_0_1_S = 10.0 + 1e-6


@pytest.mark.parametrize("name", HELD_OUT)
def test_held_out_throttle_follows_the_real_one_inside_its_limits(name: str) -> None:
    real, model = fl.throttle_replay(fl.flight(name), SPEED_SIDE)
    err = rms(real - model)
    assert err <= THROTTLE_RMS_PCT, f"throttle RMS error {err:.1f} %"
    assert model.max() <= 100.0
    assert np.diff(model[::round(0.1 / fl.DT_S)]).max() <= THR_SLEW_PCT_PER_0_1_S


def test_a_throttle_without_thr_max_and_its_slew_rate_leaves_them() -> None:
    _, model = fl.throttle_replay(fl.flight("sync_period7"), Airframe(throttle_limits=False))
    assert model.max() > 110.0
    assert np.diff(model[::round(0.1 / fl.DT_S)]).max() > 1.5 * THR_SLEW_PCT_PER_0_1_S


#: the drag beyond level flight's in steady 45–55° banks (m/s²), measured from the logged
#: throttle and energy rate: on the loiters' long circles 0.092 ± 0.008, SIM_Plane's induced
#: drag there (``c_lift²/(π·oswald·AR)`` at the load factor, its constants not fitted) 0.091;
#: on the held-out flights' shorter turns 0.10 ± 0.08 and 0.12 ± 0.11 against 0.09
TURN_DRAG_TOL_MPS2 = 0.03


def test_the_turns_drag_is_sim_planes_induced_drag() -> None:
    measured, _, model = fl.turn_drag(fl.flight("loiters"), (45.0, 55.0), SPEED_SIDE)
    assert abs(measured - model) <= TURN_DRAG_TOL_MPS2, f"{measured:.3f} vs {model:.3f} m/s²"
    _, _, none = fl.turn_drag(fl.flight("loiters"), (45.0, 55.0), Airframe(induced_drag=False))
    assert abs(measured - none) > TURN_DRAG_TOL_MPS2


@pytest.mark.parametrize("name", ("after_defaults", "sync_defaults"))
def test_held_out_turns_drag_within_its_noise(name: str) -> None:
    measured, error, model = fl.turn_drag(fl.flight(name), (45.0, 55.0), SPEED_SIDE)
    assert abs(measured - model) <= 2.0 * error, f"{measured:.3f} ± {error:.3f} vs {model:.3f}"


@pytest.mark.parametrize("name", HELD_OUT + HELD_OUT_TRACK)
def test_held_out_whole_flight_stays_near_the_real_track(name: str) -> None:
    f = fl.flight(name)
    result = fl.closed_loop(f)
    assert result.completed
    gap = rms(fl.track_gap_m(f, result))
    assert gap <= GAP_RMS_M, f"track gap RMS {gap:.2f} m"


@pytest.mark.parametrize(("name", "law"), [(n, "l1") for n in GUIDANCE]
                         + [(n, "loiter") for n in LOITER_GUIDANCE])
def test_the_guidance_fed_the_real_state_demands_the_real_roll(name: str, law: str) -> None:
    """The L1 law on waypoint legs, the circle controller on loiters."""
    replay, roll_tol, xtrack_tol = {
        "l1": (fl.guidance_replay, GUIDANCE_ROLL_RMS_DEG, GUIDANCE_XTRACK_RMS_M),
        "loiter": (fl.loiter_guidance_replay, LOITER_ROLL_RMS_DEG, LOITER_XTRACK_RMS_M)}[law]
    roll, xtrack = replay(fl.flight(name))
    assert len(roll) > 1000
    assert rms(roll) <= roll_tol, f"nav_roll RMS error {rms(roll):.2f}°"
    assert rms(xtrack) <= xtrack_tol, f"cross-track RMS error {rms(xtrack):.2f} m"


@pytest.mark.parametrize("name", LOITER_GUIDANCE)
def test_the_loiter_ends_where_the_real_one_ends_on_the_real_track(name: str) -> None:
    exits = fl.loiter_exit_replay(fl.flight(name))
    assert len(exits) >= 4
    for seq, real, model in exits:
        assert model is not None and abs(model - real) <= LOITER_EXIT_S, \
            f"loiter {seq}: real {real:.1f} s, model {model} s"


def test_a_circle_not_scaled_with_altitude_misses_the_loiter_tolerance() -> None:
    worst = max(rms(fl.loiter_guidance_replay(fl.flight(n), radius_scale=False)[1])
                for n in LOITER_GUIDANCE)
    assert worst > LOITER_XTRACK_RMS_M, f"{worst:.2f} m"


@pytest.mark.parametrize("airframe", [
    Airframe(turn_efficiency=0.6044, slip_time_constant_s=2.6786, rollin_gain=None,
             turn_response_lag_s=0.0),
    Airframe(turn_efficiency=1.0, rollin_gain=0.0, turn_response_lag_s=0.0)],
    ids=["before", "coordinated"])
def test_a_wrong_airframe_misses_the_turn_tolerance(airframe: Airframe) -> None:
    worst = max(rms(fl.turn_replay(fl.flight(n), airframe)) for n in HELD_OUT)
    assert worst > TURN_RMS_DEG, f"{worst:.2f}°"
