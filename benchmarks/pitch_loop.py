"""ArduPlane's pitch loop against the real flights that log TECS's pitch demand
(``tests/data/real-instrumented/``: ``zigzag_pitch``, ``loiter_arcs_pitch``, in no fit).

Prints, per flight, in banks beyond ``instrumented_flights.PITCH_BANK_DEG``:

- the pitch controller's rate demand, ``(nav_pitch − pitch)/PTCH2SRV_TCONST`` plus (or
  without) PTCH2SRV_RLL times a coordinated turn's body pitch rate ``cosθ·(g/V)·tanφ·sinφ`` at
  the logged roll, pitch and airspeed (TAS), against the logged body pitch rate ``q``: RMS;
- the nose above TECS's demand, logged ``pitch − nav_pitch`` against the model's
  (``instrumented_flights.pitch_replay``): mean and RMS error, with the pitch loop, with the
  nose at the demand (no pitch loop) and without the turn offset;
- the climb rate the model makes at the logged roll and speed (``energy_track``) against the
  logged one, each less its running mean over ``SPEED_HIGHPASS_S``: correlation, RMS residual.

Run: PYTHONPATH=. nice python benchmarks/pitch_loop.py     (prints numbers)
"""

from __future__ import annotations

import math

import numpy as np

from companion.autopilot.flight_model import PITCH_FF_BANK_LIMIT_RAD, Airframe
from companion.planning.atmosphere import G_MPS2, eas2tas
from tests import instrumented_flights as fl
from tests.test_real_instrumented import PITCH_LOOP

AIRFRAMES = (("pitch loop", Airframe()),
             ("no pitch loop", Airframe(pitch_roll_ff=0.0, tecs_pitch_loop=False)),
             ("no turn offset", Airframe(pitch_roll_ff=0.0)))


def rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a * a)))


def rate_demand(f: fl.Flight, ff: float) -> float:
    c = f.cols
    p = f.params()
    banked = np.abs(c["roll"]) > fl.PITCH_BANK_DEG
    roll = np.clip(np.radians(c["roll"]), -PITCH_FF_BANK_LIMIT_RAD, PITCH_FF_BANK_LIMIT_RAD)
    pitch = np.radians(c["pitch"])
    tas = np.maximum(c["aspd"] * np.array([eas2tas(p.home_amsl_m + u) for u in c["u"]]), 1.0)
    offset = np.abs(np.cos(pitch) * G_MPS2 / tas * np.tan(roll) * np.sin(roll))
    demand = np.radians(c["nav_pitch"] - c["pitch"]) / 0.5 + ff * offset
    return math.degrees(rms((demand - np.radians(c["q"]))[banked]))


def climb(f: fl.Flight, airframe: Airframe) -> tuple[float, float]:
    _, g = fl._grid(f)
    tt = np.arange(f.t_s[0], f.t_s[-1], fl.DT_S)
    real = np.interp(tt, f.t_s, f.cols["vu"])
    model = np.array([s.energy_height_rate_m2s3 / G_MPS2 for s in fl.energy_track(f, airframe)])
    w = int(round(fl.SPEED_HIGHPASS_S / fl.DT_S))
    kernel = np.ones(w) / w
    r = (real - np.convolve(real, kernel, "same"))[w:-w]
    m = (model - np.convolve(model, kernel, "same"))[w:-w]
    return float(np.corrcoef(r, m)[0, 1]) if m.std() > 0 else float("nan"), rms(r - m)


def main() -> None:
    for name in PITCH_LOOP:
        f = fl.flight(name)
        print(f"{name}: rate demand − logged q RMS {rate_demand(f, 1.0):.1f}°/s with the turn "
              f"offset, {rate_demand(f, 0.0):.1f}°/s without")
        for label, af in AIRFRAMES:
            real, model = fl.pitch_replay(f, af)
            corr, resid = climb(f, af)
            print(f"  {label:15s} nose above demand: real mean {real.mean():5.2f}°, model "
                  f"{model.mean():5.2f}°, RMS error {rms(model - real):5.2f}°; climb corr "
                  f"{corr:5.2f}, residual {resid:.2f} m/s")


if __name__ == "__main__":
    main()
