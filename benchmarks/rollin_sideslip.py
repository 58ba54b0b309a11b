"""What swings the real plane's course rate in the first seconds of a steep roll-in: the
sideslip or the lift? Prints numbers from the instrumented real flights
(``tests/data/real-instrumented``, 20 Hz).

Per steep roll-in (the roll crossing 30° at a roll rate over 40 °/s) of the fit and held-out
flights (``tests/test_real_instrumented.py``'s ``FIT`` and ``HELD_OUT``):

- the sideslip β, the angle of the velocity (GLOBAL_POSITION_INT's; no wind in SITL: the air's)
  out of the body's plane of symmetry (ATTITUDE's yaw, pitch, roll; yaw − course alone is no
  sideslip in a bank: it carries the angle of attack times sinφ): its value at the roll-in,
  its extremes over the next 2 s and when, and its mean over the 2nd s;
- the load factor the logged velocity shows, n = (a_lat·sinφ + (g + a_up)·cosφ)/g (the specific
  force along the lift, a_lat the horizontal acceleration across the track, a_up = d(vu)/dt),
  its peak and trough over the next 2 s and when; beside it the model's (the vertical
  acceleration of the energy the logged bank puts in as its pitch loop flies it,
  ``instrumented_flights.energy_track``: n = (g + a_up)/(g·cosφ));
- the course rate's peak and trough over 2 s against the sustained ``k·g·tanφ/V`` there;

and on the two flights that log the pitch (``PITCH_LOOP``), the nose's swing after each steep
roll-in, real and the model's at the logged roll.

Then the turn model's 4 s window error (``fit_airframe.window_errors``) with the vertical
acceleration the model's (as ``fit_airframe`` fits it), the logged one at ``Airframe()``'s turn
constants, and the logged one with the constants refitted on ``FIT``: how much of the window
error is the lift, not the turn; and beside them a turn of the lift's share and the side force
of the logged β (its two gains fitted on ``FIT``): the best a model of β's own dynamics could
do.

Run: PYTHONPATH=. nice python benchmarks/rollin_sideslip.py
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize

from benchmarks import fit_airframe as fa
from companion.autopilot.flight_model import Airframe
from companion.planning.atmosphere import G_MPS2
from tests import instrumented_flights as fl
from tests.test_real_instrumented import FIT, HELD_OUT, PITCH_LOOP


def logged(name: str) -> dict[str, np.ndarray]:
    """The flight on the replay's grid (``fit_airframe.grid``, the model's vertical acceleration
    in ``accel_up``) with the logged sideslip, load factor, vertical acceleration and course
    rate."""
    f = fl.flight(name)
    g = fa.grid(name)
    tt = np.arange(f.t_s[0], f.t_s[-1], fl.DT_S)[:len(g["roll"])]
    ve, vn, vu = (np.interp(tt, f.t_s, f.cols[k]) for k in ("ve", "vn", "vu"))
    # the velocity in the body frame (yaw, then pitch, then roll; no wind in SITL: the air's)
    psi = np.interp(tt, f.t_s, np.unwrap(np.radians(f.cols["yaw"])))
    theta, phi = (np.radians(np.interp(tt, f.t_s, f.cols[k])) for k in ("pitch", "roll"))
    x1 = vn * np.cos(psi) + ve * np.sin(psi)
    y1 = -vn * np.sin(psi) + ve * np.cos(psi)
    x2 = x1 * np.cos(theta) + vu * np.sin(theta)
    z2 = x1 * np.sin(theta) - vu * np.cos(theta)
    y3 = y1 * np.cos(phi) + z2 * np.sin(phi)
    z3 = -y1 * np.sin(phi) + z2 * np.cos(phi)
    speed = np.sqrt(ve * ve + vn * vn + vu * vu)
    g["beta"] = np.degrees(np.arcsin(np.clip(y3 / np.maximum(speed, 1.0), -1.0, 1.0)))
    g["alpha"] = np.degrees(np.arctan2(z3, x2))
    a_e, a_n, a_u = (np.gradient(v, fl.DT_S) for v in (ve, vn, vu))
    a_lat = (a_e * vn - a_n * ve) / np.maximum(np.hypot(ve, vn), 1.0)
    phi = np.radians(g["roll"])
    g["n_real"] = (a_lat * np.sin(phi) + (G_MPS2 + a_u) * np.cos(phi)) / G_MPS2
    g["n_model"] = (G_MPS2 + g["accel_up"]) / (G_MPS2 * np.cos(phi))
    g["accel_up_logged"] = a_u
    g["course_rate"] = np.degrees(np.gradient(g["course"], fl.DT_S))
    g["p"] = np.gradient(g["roll"], fl.DT_S)
    return g


def side_force_errors(g: dict[str, np.ndarray], lift: float, side: float, key: str = "accel_up"
                      ) -> np.ndarray:
    """Per 4 s window (as ``fit_airframe.window_errors``), the course turned through minus the
    real one (deg) by a turn of the lift's horizontal share ``lift·(g + a_up)·tanφ`` and the
    side force of the logged sideslip ``side·β`` (m/s² per radian): what a model of β's own
    dynamics could do at best, given the real β."""
    phi = np.radians(np.clip(g["roll"], -85.0, 85.0))
    v = np.maximum(g["gspd"], 1.0)
    rate = (lift * (G_MPS2 + g[key]) * np.tan(phi) + side * np.radians(g["beta"])) / v
    n = int(round(fl.TURN_WINDOW_S / fl.DT_S))
    return np.array([math.degrees(float(np.sum(rate[i0:i0 + n])) * fl.DT_S
                                  - (g["course"][i0 + n] - g["course"][i0]))
                     for i0 in range(0, len(rate) - n, n // 2)])


def rollins(g: dict[str, np.ndarray]) -> list[int]:
    """Grid indices where the roll crosses 30° outward at over 40 °/s, 4 s apart at least."""
    r = np.abs(g["roll"])
    out: list[int] = []
    for i in range(1, len(r) - int(2.5 / fl.DT_S)):
        if r[i - 1] < 30.0 <= r[i] and abs(g["p"][i]) > 40.0 and (
                not out or i - out[-1] > 4.0 / fl.DT_S):
            out.append(i)
    return out


def extremes(a: np.ndarray, i0: int, span_s: float) -> tuple[float, float, float, float]:
    """max, its time after i0, min, its time (s)."""
    w = a[i0:i0 + int(round(span_s / fl.DT_S))]
    return (float(w.max()), int(w.argmax()) * fl.DT_S, float(w.min()),
            int(w.argmin()) * fl.DT_S)


def main() -> None:
    k = Airframe().turn_efficiency
    print("flight, roll-in t (s), settled roll (deg): beta 0.5 s before, min @t, max @t, mean "
          "over the 2nd s (deg; + the air from inside the turn, - the nose yawed into it) | "
          "load factor real max @t, min @t | model max, min | course rate max, min / sustained")
    grids = {}
    for name in FIT + HELD_OUT:
        g = grids[name] = logged(name)
        for i in rollins(g):
            sign = math.copysign(1.0, g["roll"][i])
            b = g["beta"] * sign  # + : the air from inside the turn; − : the nose yawed into it
            i0 = i - int(round(0.5 / fl.DT_S))
            bmax, tbmax, bmin, tbmin = extremes(b, i0, 2.5)
            tbmax, tbmin = tbmax - 0.5, tbmin - 0.5
            b2 = float(np.mean(b[i + int(round(1.0 / fl.DT_S)):i + int(round(2.0 / fl.DT_S))]))
            nmax, tnmax, nmin, tnmin = extremes(g["n_real"], i, 2.0)
            mmax, _, mmin, _ = extremes(g["n_model"], i, 2.0)
            j = i + int(round(2.0 / fl.DT_S))
            settled = float(np.mean(np.abs(g["roll"][i + 10:j])))
            sust = math.degrees(k * G_MPS2 * math.tan(math.radians(settled))
                                / float(np.mean(g["gspd"][i:j])))
            cmax, _, cmin, _ = extremes(g["course_rate"] * sign, i, 2.0)
            print(f"  {name:15s} {i * fl.DT_S:6.1f} {settled:5.1f}: {b[i0]:+5.1f}, "
                  f"{bmin:+5.1f} @{tbmin:+.2f}, {bmax:+5.1f} @{tbmax:+.2f}, {b2:+5.1f} | "
                  f"{nmax:4.2f} @{tnmax:.2f}, {nmin:4.2f} @{tnmin:.2f} | "
                  f"{mmax:4.2f}, {mmin:4.2f} | "
                  f"{cmax / sust:4.2f}, {cmin / sust:5.2f}")
    print("the flights that log the pitch (in no fit): per steep roll-in, the nose over 2 s "
          "less its value at the roll-in, real max @t, min @t | model max, min (deg); "
          "load factor real max, min | model max, min")
    for name in PITCH_LOOP:
        g = logged(name)
        f = fl.flight(name)
        tt = np.arange(f.t_s[0], f.t_s[-1], fl.DT_S)[:len(g["roll"])]
        real = np.interp(tt, f.t_s, f.cols["pitch"])
        model = np.degrees([s.pitch_rad for s in fl.energy_track(f, Airframe())])[:len(tt)]
        for i in rollins(g):
            rmax, trmax, rmin, trmin = extremes(real - real[i], i, 2.0)
            mmax, _, mmin, _ = extremes(model - model[i], i, 2.0)
            nmax, _, nmin, _ = extremes(g["n_real"], i, 2.0)
            amax, _, amin, _ = extremes(g["n_model"], i, 2.0)
            print(f"  {name:17s} {i * fl.DT_S:6.1f}: {rmax:+5.1f} @{trmax:.2f}, "
                  f"{rmin:+5.1f} @{trmin:.2f} | {mmax:+5.1f}, {mmin:+5.1f}; "
                  f"{nmax:4.2f}, {nmin:4.2f} | {amax:4.2f}, {amin:4.2f}")
    print("turn model's 4 s window course error RMS / max (deg), refitted on "
          f"{', '.join(FIT)} where refitted")
    fits = []
    for key in ("accel_up", "accel_up_logged"):
        tracks = {n: dict(g, accel_up=g[key]) for n, g in grids.items()}
        p = fa.fit_grids([tracks[n] for n in FIT])[0]
        fits.append((p, tracks))
        print(f"  {key:15s}: k {p[0]:.4f}, h {p[1]:.4f}, slip {p[2]:.4f} s, lag {p[3]:.4f} s")
    af = Airframe()
    now = (af.turn_efficiency, af.excess_gain, af.slip_time_constant_s, af.turn_response_lag_s)
    fits.insert(1, (now, fits[1][1]))
    for key in ("accel_up", "accel_up_logged"):
        def cost(p: np.ndarray, key: str = key) -> float:
            e = np.concatenate([side_force_errors(grids[n], p[0], p[1], key) for n in FIT])
            return float(np.mean(e * e))
        p = minimize(cost, [0.8, -5.0], method="Nelder-Mead").x
        fits.append((p, key))
        print(f"  side force of the logged beta, {key}: lift {p[0]:.4f}, side {p[1]:.2f} "
              "m/s² per rad")
    print("  flight, split: model's | logged, Airframe()'s constants | logged, refitted | "
          "side force of the logged beta: model's | logged")
    for name in FIT + HELD_OUT:
        cells = []
        for p, tracks in fits:
            e = (side_force_errors(grids[name], p[0], p[1], tracks) if isinstance(tracks, str)
                 else fa.window_errors(tracks[name], *p))
            cells.append(f"{fa.rms(e):5.2f} / {float(np.abs(e).max()):5.1f}")
        split = "fit" if name in FIT else "held out"
        print(f"  {name:15s} {split:8s} " + " | ".join(cells))


if __name__ == "__main__":
    main()
