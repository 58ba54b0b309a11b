"""The pitch-side recordings of ``tests/data/real-instrumented/`` (``NAME.fast.csv.gz``, 40 Hz:
README there), checked against what they must be: the columns the README names, ATTITUDE's
rate, the parameters the vehicle answered equal to the ``plane`` model's defaults file
(``Tools/autotest/models/plane.parm``, the values the models use, below) and to what the
recorder set, every servo inside its SERVOn_MIN..MAX, the accelerometer's load factor one in
level flight and the simulator's own, the elevator the sum of the pitch loop's terms, and the
40 Hz log the same flight as the 20 Hz one; and the pitch controller's rate demand ArduPlane's
law at the PTCH2SRV_TCONST the vehicle answered (0.25, where the point-mass airframe takes 0.5
as its effective value)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.planning.atmosphere import G_MPS2, eas2tas
from tests import instrumented_flights as fl
from tests.test_real_instrumented import PITCH_FAST

COLUMNS = ("t_ms", "roll", "pitch", "yaw", "p", "q", "r", "nav_roll", "nav_pitch", "ail", "ele",
           "thr_pwm", "rud", "ax", "ay", "az", "nz", "nz_sim", "aspd", "gspd", "thr", "climb",
           "u", "seq", "aoa", "ssa", "pq_des", "pq_ff", "pq_p", "pq_i", "pq_d", "pp_des",
           "pp_ff", "pp_p", "pp_i", "pp_d")
#: plane.parm (ArduPilot's SITL ``plane`` model defaults) for what the airframe and guidance use
PLANE_PARM = {"TRIM_THROTTLE": 50.0, "PTCH_LIM_MIN_DEG": -20.0, "PTCH_LIM_MAX_DEG": 25.0,
              "ROLL_LIMIT_DEG": 65.0, "AIRSPEED_CRUISE": 22.0, "AIRSPEED_MAX": 30.0,
              "AIRSPEED_MIN": 10.0, "KFF_RDDRMIX": 0.5, "THR_MAX": 100.0, "SERVO3_MIN": 1000.0,
              "SERVO3_MAX": 2000.0, "WP_LOITER_RAD": 80.0, "RLL2SRV_RMAX": 90.0,
              "RLL2SRV_TCONST": 0.25, "RLL_RATE_D": 0.01743, "RLL_RATE_FF": 0.237212,
              "RLL_RATE_I": 0.25, "RLL_RATE_P": 0.3, "PTCH2SRV_RMAX_DN": 90.0,
              "PTCH2SRV_RMAX_UP": 90.0, "PTCH2SRV_TCONST": 0.25, "PTCH_RATE_D": 0.007265,
              "PTCH_RATE_FF": 0.595723, "PTCH_RATE_I": 0.11, "PTCH_RATE_P": 0.15,
              "PTCH2SRV_RLL": 1.0, "PTCH_TRIM_DEG": 0.0, "WP_RADIUS": 50.0}
#: what the recorder set on these flights (README: how they were flown; GCS_PID_MASK for
#: PID_TUNING), the other flights at plane.parm's NAVL1_PERIOD
SET = {"GCS_PID_MASK": 3.0}
PERIOD = {"B40_L1p7_pitch": 7.0, "zigzag_period7_pitch": 7.0, "B40_defaults_pitch": 15.0,
          "octo_d40_period7_pitch": 7.0, "gamma_d40_period7_pitch": 7.0,
          "gamma_d80_period7_pitch": 7.0}
#: parameters every model reads, which a --fast flight must have answered
NEEDED = ("PTCH2SRV_TCONST", "PTCH2SRV_RLL", "PTCH_RATE_P", "PTCH_RATE_I", "PTCH_RATE_D",
          "PTCH_RATE_FF", "PTCH_RATE_IMAX", "RLL_RATE_P", "RLL2SRV_TCONST", "KFF_RDDRMIX",
          "YAW2SRV_RLL", "TECS_PTCH_DAMP", "TECS_TIME_CONST", "TECS_PITCH_MAX", "NAVL1_DAMPING",
          "SCALING_SPEED", "THR_SLEWRATE", "TRIM_THROTTLE", "AIRSPEED_CRUISE",
          "SIM_SERVO_SPEED", "SIM_WIND_SPD",
          *(f"SERVO{i}_{k}" for i in (1, 2, 3, 4)
            for k in ("FUNCTION", "MIN", "MAX", "TRIM", "REVERSED")))
#: the plane model's outputs: aileron, elevator, throttle, rudder (SERVOn_FUNCTION)
FUNCTIONS = {1: 4.0, 2: 19.0, 3: 70.0, 4: 21.0}
CHANNELS = {1: "ail", 2: "ele", 3: "thr_pwm", 4: "rud"}


@pytest.mark.parametrize("name", PITCH_FAST)
def test_the_fast_log_has_its_columns_at_40_hz(name: str) -> None:
    c = fl.fast(name)
    assert tuple(c) == COLUMNS
    dt = np.diff(c["t_ms"])
    assert len(dt) > 5000 and np.all(dt > 0)
    assert float(np.median(dt)) <= 25.0 and float(dt.max()) <= 100.0
    rate = fl.flight(name).meta["fast"]["rate_hz"]
    assert rate["ATTITUDE"] >= 35.0 and rate["servo"] >= 35.0 and rate["RAW_IMU"] >= 35.0
    for k in COLUMNS:
        assert np.isfinite(c[k]).all(), f"{k} missing"


@pytest.mark.parametrize("name", PITCH_FAST)
def test_the_vehicle_answered_the_plane_models_parameters(name: str) -> None:
    params = fl.flight(name).meta["params"]
    missing = [k for k in NEEDED if k not in params]
    assert not missing, f"not answered: {missing}"
    for k, v in {**PLANE_PARM, **SET, "NAVL1_PERIOD": PERIOD[name]}.items():
        assert k in params, k
        assert math.isclose(params[k], v, rel_tol=1e-6, abs_tol=1e-6), f"{k} {params[k]} != {v}"
    for i, fn in FUNCTIONS.items():
        assert params[f"SERVO{i}_FUNCTION"] == fn


@pytest.mark.parametrize("name", PITCH_FAST)
def test_every_servo_inside_its_limits_and_the_elevator_the_pitch_loops_sum(name: str) -> None:
    c, params = fl.fast(name), fl.flight(name).meta["params"]
    for i, col in CHANNELS.items():
        lo, hi = params[f"SERVO{i}_MIN"], params[f"SERVO{i}_MAX"]
        assert lo <= c[col].min() and c[col].max() <= hi, col
        assert c[col].max() - c[col].min() > 50.0, f"{col} never moved"
    # the surface output is the PID sum in degrees of ±45° over SERVO2's half range
    terms = c["pq_ff"] + c["pq_p"] + c["pq_i"] + c["pq_d"]
    k = (params["SERVO2_MAX"] - params["SERVO2_MIN"]) / 2.0 / 45.0
    err = c["ele"] - (params["SERVO2_TRIM"] + k * terms)
    assert float(np.median(np.abs(err))) < 10.0
    assert float(np.corrcoef(c["ele"], terms)[0, 1]) > 0.95
    assert c["thr"].min() >= 0.0 and c["thr"].max() <= params["THR_MAX"]


@pytest.mark.parametrize("name", PITCH_FAST)
def test_the_load_factor_is_one_in_level_flight_and_the_simulators(name: str) -> None:
    c = fl.fast(name)
    level = (np.abs(c["roll"]) < 3.0) & (np.abs(c["q"]) < 3.0) & (np.abs(c["climb"]) < 1.0)
    assert level.sum() > 500
    assert abs(float(np.median(c["nz"][level])) - 1.0) < 0.05
    assert float(np.corrcoef(c["nz"], c["nz_sim"])[0, 1]) > 0.98
    assert c["nz"].max() > 2.0, "no steep turn pulled"
    # the body-frame specific force: about 1/cos(roll) in the banks' steady stretches
    steady = (np.abs(c["roll"]) > 40.0) & (np.abs(c["p"]) < 5.0)
    ratio = c["nz"][steady] * np.cos(np.radians(c["roll"][steady]))
    assert steady.sum() > 100 and 0.7 < float(np.median(ratio)) < 1.3


@pytest.mark.parametrize("name", PITCH_FAST)
def test_the_fast_log_is_the_same_flight_as_the_20_hz_one(name: str) -> None:
    c, f = fl.fast(name), fl.flight(name)
    t = f.cols["t_ms"]
    assert c["t_ms"][0] <= t[0] + 50 and c["t_ms"][-1] >= t[-1] - 50
    for k in ("pitch", "q", "nav_pitch", "u"):
        diff = np.interp(t, c["t_ms"], c[k]) - f.cols[k]
        tol = 3.0 if k == "nav_pitch" else 1.0  # nav_pitch: held, 40 Hz against 20 Hz rows
        assert float(np.percentile(np.abs(diff), 95)) < tol, k


def pitch_rate_demand(c: dict[str, np.ndarray], tconst_s: float, roll_ff: float,
                      rmax_deg_s: tuple[float, float]) -> np.ndarray:
    """AP_PitchController's rate demand (deg/s): the error to TECS's demand over
    PTCH2SRV_TCONST plus PTCH2SRV_RLL times a coordinated turn's body pitch rate
    ``cosθ·|(g/V_tas)·tanφ·sinφ|`` (the bank held within ±80°), within −RMAX_DN..RMAX_UP."""
    bank = np.radians(np.clip(c["roll"], -80.0, 80.0))
    tas = c["aspd"] * np.array([eas2tas(fl.HOME_AMSL_M + u) for u in c["u"]])
    offset = np.cos(np.radians(c["pitch"])) * np.degrees(
        np.abs(G_MPS2 / np.maximum(tas, 10.0) * np.tan(bank) * np.sin(bank)))
    demand = (c["nav_pitch"] - c["pitch"]) / tconst_s + roll_ff * offset
    return np.clip(demand, -rmax_deg_s[1], rmax_deg_s[0])


@pytest.mark.parametrize("name", PITCH_FAST)
def test_the_pitch_rate_demand_is_arduplanes_law_at_the_answered_time_constant(name: str
                                                                               ) -> None:
    c, params = fl.fast(name), fl.flight(name).meta["params"]
    rmax = (params["PTCH2SRV_RMAX_UP"], params["PTCH2SRV_RMAX_DN"])
    err = pitch_rate_demand(c, params["PTCH2SRV_TCONST"], params["PTCH2SRV_RLL"], rmax) \
        - c["pq_des"]
    assert float(np.sqrt(np.mean(err ** 2))) < 0.5, "rate demand RMS error (deg/s)"
    # the firmware default 0.5 (the point-mass airframe's effective value) is not what flew
    err = pitch_rate_demand(c, 0.5, params["PTCH2SRV_RLL"], rmax) - c["pq_des"]
    assert float(np.sqrt(np.mean(err ** 2))) > 2.0


@pytest.mark.parametrize("name", PITCH_FAST)
def test_the_tecs_log_is_the_demand_the_autopilot_reported(name: str) -> None:
    """AP_TECS's own log (``NAME.tecs.csv.gz``, 10 Hz, from the SITL's dataflash log): its
    pitch demand is NAV_CONTROLLER_OUTPUT's nav_pitch, its throttle VFR_HUD's, its height the
    flown one, on the same clock (the 40 Hz log holds each within −40..+80 ms of the log's
    time: a message sent a loop or two before or after TECS's update)."""
    c, t = fl.fast(name), fl.tecs(name)
    assert len(t["t_ms"]) > 2000 and np.all(np.diff(t["t_ms"]) > 0)
    assert float(np.median(np.diff(t["t_ms"]))) <= 110.0
    inside = (t["t_ms"] >= c["t_ms"][0] + 40) & (t["t_ms"] <= c["t_ms"][-1] - 80)
    at = t["t_ms"][inside]
    for tecs_col, fast_col, scale, tol in (("TECS_ph", "nav_pitch", math.degrees(1.0), 0.1),
                                           ("TECS_th", "thr", 100.0, 2.0),
                                           ("TECS_h", "u", 1.0, 0.1)):
        logged = t[tecs_col][inside] * scale
        nearest = np.min([np.abs(logged - np.interp(at + lag, c["t_ms"], c[fast_col]))
                          for lag in range(-40, 81, 5)], axis=0)
        assert float(np.percentile(nearest, 90)) < tol, tecs_col
