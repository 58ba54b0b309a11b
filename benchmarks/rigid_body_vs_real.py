"""The rigid-body model of the SITL plane (``companion/autopilot/rigid_body.py``: SIM_Plane's
airframe flown by ArduPlane's attitude loops, nothing fitted) against the instrumented real
flights, open loop, side by side with the point-mass airframe (``flight_model.Airframe()``)
on the same 4 s windows (``tests/rigid_body_windows.py`` says how each is driven).

Prints:

1. per flight and model, RMS over the windows' samples of roll, pitch and pitch-rate error,
   the airspeed's change and the climb rate's error, and RMS over the windows of the course
   turned (4 s windows every 2 s, the first 10 s after the flight's start); pitch, ``q`` and
   the speeds only on the flights that log TECS's demand (``zigzag_pitch``,
   ``loiter_arcs_pitch``, ``zigzag_p7`` and ``FAST``; the others fly the demand their flown
   pitch rate implies, which in period 7's quick reversals swings the nose twice as far as the real
   one: their turn figures say little of the rigid body);
2. every steep roll-in (past 40 °/s to beyond 45° of bank) of the pitch flights: real and
   both models' pitch over its first 2 s, the nose's peak above the one at the roll-in and
   the load factor's peak and trough;
3. the physics rate: the rigid body's windows at 1200 (SIM_RATE_HZ), 600, 400 and 200 Hz
   against the 1200 Hz ones.

Run: PYTHONPATH=. nice python benchmarks/rigid_body_vs_real.py [--quick]     (prints numbers)
"""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np

from companion.autopilot import rigid_body as rb
from tests import instrumented_flights as fl
from tests import rigid_body_windows as rw

#: main's 40 Hz recordings at period 7 (and one at 15) of densified missions, in no fit
FAST = ("B40_L1p7_pitch", "B40_defaults_pitch", "octo_d40_period7_pitch",
        "gamma_d40_period7_pitch", "gamma_d80_period7_pitch", "zigzag_period7_pitch")
FLIGHTS = ("zigzag_pitch", "loiter_arcs_pitch", "zigzag_p7", *FAST, "loiters", "zigzag",
           "sync_defaults", "sync_period7", "after_defaults", "loiter_arcs")
KEYS = ("roll", "pitch", "q", "aspd", "vu", "course")


def fmt(summary: dict[str, float]) -> str:
    return "  ".join(f"{summary[k]:6.2f}" for k in KEYS)


def table(names: tuple[str, ...], every: int) -> None:
    print("1. windows: RMS model − real (roll °, pitch °, q °/s, Δairspeed m/s, climb m/s, "
          "course turned ° per 4 s window)")
    print(f"  {'flight':18s} {'model':10s} {'n':>4s}    " + "  ".join(f"{k:>6s}" for k in KEYS))
    for name in names:
        f = fl.flight(name)
        starts = rw.window_starts(f)[::every]
        for label, windows in (("rigid body", [rw.rigid_body_window(f, t) for t in starts]),
                               ("point mass", [rw.point_mass_window(f, t) for t in starts])):
            s = rw.summary(windows)
            if not rw.has_pitch_demand(f):
                s = {**s, "pitch": float("nan"), "q": float("nan"), "aspd": float("nan"),
                     "vu": float("nan")}
            print(f"  {name:18s} {label:10s} {len(windows):4d}    {fmt(s)}")


def roll_in_table(names: tuple[str, ...]) -> None:
    print("2. steep roll-ins: pitch (°) every 0.2 s from 0.3 s before the roll rate passes "
          "40 °/s; peak nose rise over the first 2 s; load factor peak / trough (g)")
    for name in names:
        f = fl.flight(name)
        for t0 in rw.roll_ins(f):
            w = rw.rigid_body_window(f, t0, window_s=2.0)
            p = rw.point_mass_window(f, t0, window_s=2.0)
            idx = np.arange(0, len(w.t_s), 10)
            nav = rw._held(f, "nav_pitch", w.t0_s + w.t_s[idx])
            print(f"  {name} t={w.t0_s:7.2f} s, nav_roll to "
                  f"{float(np.max(np.abs(rw._held(f, 'nav_roll', w.t0_s + w.t_s)))):4.1f}°")
            print("    nav_pitch  " + " ".join(f"{x:5.1f}" for x in nav))
            for label, series in (("real", w.real["pitch"]), ("rigid body", w.model["pitch"]),
                                  ("point mass", p.model["pitch"])):
                print(f"    {label:10s} " + " ".join(f"{x:5.1f}" for x in series[idx]))
            for label, pitch, load in (("real", w.real["pitch"], w.real["load"]),
                                       ("rigid body", w.model["pitch"], w.model["load"]),
                                       ("point mass", p.model["pitch"], p.model["load"])):
                print(f"    {label:10s} nose rise {np.max(pitch) - pitch[0]:5.1f}°, load "
                      f"{np.nanmax(load):4.2f} / {np.nanmin(load[len(load) // 3:]):4.2f} g")


def rate_table(name: str, count: int) -> None:
    print("3. physics rate: RMS over windows of the difference from 1200 Hz "
          "(roll °, pitch °, q °/s, course turned °); seconds of CPU per window")
    import time
    f = fl.flight(name)
    starts = rw.window_starts(f)[:count]
    ref = None
    for hz in (1200.0, 600.0, 400.0, 200.0):
        model = replace(rb.PLANE, physics_rate_hz=hz)
        rw.controller_track(name, None, model)  # the windows' starting points, not timed
        t = time.process_time()
        ws = [rw.rigid_body_window(f, s, model=model) for s in starts]
        cpu = (time.process_time() - t) / len(ws)
        if ref is None:
            ref = ws
        d = {k: rw.rms(np.concatenate([a.model[k] - b.model[k] for a, b in zip(ws, ref)]))
             for k in ("roll", "pitch", "q")}
        c = rw.rms(np.array([a.course_error_deg - b.course_error_deg for a, b in zip(ws, ref)]))
        print(f"  {hz:6.0f} Hz: {d['roll']:.4f}  {d['pitch']:.4f}  {d['q']:.4f}  {c:.4f}   "
              f"{cpu:.3f} s")


def main() -> None:
    quick = "--quick" in sys.argv
    table(FLIGHTS[:2] if quick else FLIGHTS, 2 if quick else 1)
    roll_in_table(("zigzag_pitch",) if quick else ("zigzag_pitch", "loiter_arcs_pitch",
                                                   "zigzag_p7"))
    rate_table("zigzag_pitch", 6 if quick else 20)


if __name__ == "__main__":
    main()
