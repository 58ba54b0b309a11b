"""Why the circle controller's arcs come out 3–5 m closer to the waypoints than the real ones
(issue 8, the loiter flights of ``tests/test_sim_calibration.py``): the guidance against the
airframe, measured on the instrumented real flights (``tests/data/real-instrumented/``).

Part 1, the guidance: ``guidance.l1_loiter`` fed the real state
(``instrumented_flights.loiter_guidance_replay``) against the nav_roll and xtrack the real
autopilot reported, per flight with NAV_LOITER_TURNS; and
the loiter's end as the model's mission logic decides it fed the real track
(``instrumented_flights.loiter_exit_replay``) beside the real one.

Part 2, the airframe: per loiter of ``loiter_arcs``, the course the real plane turned through
in the first 1.5 and 2.5 s after the item started, beside the model airframe's at the logged
roll and speed (``instrumented_flights.turn_replay``'s way), and the swing of the real climb
rate over those seconds (the model's climb does not answer the bank).

Part 3, the law of the SITL plane's turn, per flight with roll and climb logged: the
horizontal lateral acceleration (ground speed × course rate) against ``k·g·tanφ`` (the model's
sustained turn) and against ``k·tanφ·(g·cosγ + V·γ̇)`` (the lift that bends the flight path up
in a bank also turns it), each with its best k; RMS of the residual where 20° < |φ| < 70°.

Run: PYTHONPATH=. nice python benchmarks/loiter_entry.py     (prints numbers)
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from companion.autopilot.flight_model import AircraftState, Airframe, Command, step
from companion.planning.atmosphere import G_MPS2, eas2tas
from tests import instrumented_flights as fl

LOITER = 18  #: MAV_CMD_NAV_LOITER_TURNS
ENTRY_S = (1.5, 2.5)  #: the stretches of the entry compared in part 2 (s)


def rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a * a))) if len(a) else math.nan


def part1() -> None:
    print("guidance fed the real state: nav_roll RMS error (deg), cross-track RMS error (m)")
    for name in ("loiters", "loiter_arcs"):
        roll, xtrack = fl.loiter_guidance_replay(fl.flight(name))
        print(f"  {name:12s} {rms(roll):5.2f}  {rms(xtrack):5.2f}  ({len(roll)} samples)")
    print("the loiter's end, real / decided by the model's mission logic on the real track "
          "(s after it started)")
    for name in ("loiters", "loiter_arcs"):
        cells = [f"{s}: {real:.1f} / {'-' if model is None else f'{model:.1f}'}"
                 for s, real, model in fl.loiter_exit_replay(fl.flight(name))]
        print(f"  {name:12s} " + ", ".join(cells))


def _course_model(f: fl.Flight, t0: float, t1: float, airframe: Airframe) -> float:
    """Course (deg) the model airframe turns through from t0 to t1 at the logged roll and
    ground speed, from a steady turn at t0."""
    p = f.params()
    t = f.t_s
    tt = np.arange(t0, t1, fl.DT_S)
    roll = np.interp(tt, t, f.cols["roll"])
    gspd = np.interp(tt, t, f.cols["gspd"])
    u = np.interp(tt, t, f.cols["u"])
    bank = G_MPS2 * math.tan(math.radians(roll[0]))
    state = AircraftState(tt[0], 0.0, 0.0, u[0], 0.0, p.airspeed_cruise_mps,
                          roll_rad=math.radians(roll[0]),
                          turn_deficit_mps2=airframe.excess_gain * bank, bank_accel_mps2=bank)
    heading = 0.0
    for i in range(len(tt)):
        ratio = airframe.airspeed_ratio * eas2tas(p.home_amsl_m + u[i])
        r = math.radians(roll[i])
        state = replace(state, roll_rad=r, roll_rate_rad_s=0.0, heading_rad=heading,
                        eas_mps=max(1.0, gspd[i] / ratio), up_m=u[i], climb_rate_mps=0.0)
        nxt = step(state, Command(r, 0.0, state.eas_mps), fl.DT_S, airframe, p.home_amsl_m)
        heading += math.remainder(nxt.heading_rad - state.heading_rad, 2.0 * math.pi)
        state = nxt
    return math.degrees(heading)


def part2() -> None:
    f = fl.flight("loiter_arcs")
    c, t = f.cols, f.t_s
    course = np.unwrap(np.arctan2(c["ve"], c["vn"]))
    items, first = f.meta["items"], f.meta["first_seq"]
    print("loiter_arcs, per NAV_LOITER_TURNS: course turned in the first "
          + " and ".join(f"{d:g}" for d in ENTRY_S) + " s, real / model at the real roll (deg);"
          " over the last, real climb rate min..max (m/s) and largest roll (deg)")
    for s in range(first, first + len(items)):
        if int(items[s - first][0]) != LOITER:
            continue
        idx = np.flatnonzero(c["seq"] == s)
        t0 = t[idx[0]]
        cells = []
        for d in ENTRY_S:
            k1 = int(np.searchsorted(t, t0 + d))
            real = math.degrees(course[k1] - course[idx[0]])
            cells.append(f"{real:6.1f} / {_course_model(f, t0, t0 + d, Airframe()):6.1f}")
        vu = c["vu"][idx[0]:k1]
        roll = c["roll"][idx[0]:k1]
        print(f"  seq {s:2d}: {'   '.join(cells)}   climb {vu.min():5.1f}..{vu.max():4.1f}  "
              f"roll {roll[np.argmax(abs(roll))]:6.1f}")


def part3() -> None:
    print("lateral acceleration against the roll: best k and RMS residual (m/s²), "
          "k·g·tanφ | k·tanφ·(g·cosγ + V·γ̇)")
    for name in fl.names():
        f = fl.flight(name)
        if np.all(f.cols["roll"] == 0.0):
            continue
        t = f.t_s
        tt = np.arange(t[0], t[-1], 0.05)
        ve, vn, vu = (np.interp(tt, t, f.cols[k]) for k in ("ve", "vn", "vu"))
        roll = np.radians(np.interp(tt, t, f.cols["roll"]))
        kernel = np.ones(5) / 5.0
        vh = np.hypot(ve, vn)
        v = np.hypot(vh, vu)
        lat = vh * np.gradient(np.convolve(np.unwrap(np.arctan2(ve, vn)), kernel, "same"), 0.05)
        gamma = np.arcsin(np.clip(vu / np.maximum(v, 1.0), -1.0, 1.0))
        gamma_rate = np.gradient(np.convolve(gamma, kernel, "same"), 0.05)
        m = (abs(np.degrees(roll)) > 20.0) & (abs(np.degrees(roll)) < 70.0) & (abs(lat) < 40.0)
        cells = []
        for x in (G_MPS2 * np.tan(roll), np.tan(roll) * (G_MPS2 * np.cos(gamma)
                                                          + v * gamma_rate)):
            k = float(np.sum(lat[m] * x[m]) / np.sum(x[m] ** 2))
            cells.append(f"{k:.3f} {rms(lat[m] - k * x[m]):5.2f}")
        print(f"  {name:20s} {' | '.join(cells)}  ({int(m.sum())} samples)")


if __name__ == "__main__":
    part1()
    part2()
    part3()
