"""Fit the airframe's turn to the instrumented real flights named ``FIT`` in
``tests/test_real_instrumented.py``; print the fit and every instrumented flight, fit or held
out (roll loop, turn and whole-flight figures, the airframe of before beside the default one).

The turn (``Airframe``: ``turn_efficiency`` k, ``rollin_gain`` h, ``slip_time_constant_s`` τ,
``turn_response_lag_s`` δ): over 4 s windows of each fit flight, the course turned through at
the logged roll and ground speed (x = (g + a_up)·tanφ lagged by δ, a_up the vertical
acceleration of the energy the logged bank puts in as the model's pitch loop flies it,
``instrumented_flights.energy_track``, with the defaults' turn: the nose the pitch controller's
turn offset raises depends on the turn, so the fit is repeated with its result as the defaults
until they reproduce themselves, three rounds;
deficit d following h·x with τ, lateral acceleration (k + h)·x − d, the model's own equations in
numpy), against the logged course change; Nelder–Mead on the mean square. Then, from there, the
closed loop: the stored mission of each fit flight flown by the guidance and the airframe from
the logged start (``instrumented_flights.closed_loop``), Nelder–Mead on the mean square of the
track gap (``track_gap_m``: how far the real track lies from the simulated one). The windows see
the turn at the real roll and speed only; the closed loop also counts how the roll-in's yaw kick
feeds back through the guidance (the speed the real plane gains in steep turns and the climb out
of a roll-in are the airframe's own now: the energy TECS's bank compensation puts in). The
window fit's values are ``Airframe``'s defaults (put there by hand; the test holds the model to
the held-out flights); the closed-loop one is printed beside them, not adopted: it forecasts the
older real flights better, but the encoder's uploads made against it flew worse on the real SITL
(README "On the real ArduPlane SITL").

The roll loop (``roll_rate_lag_s``, the lag of the roll rate behind the roll controller's
rate target, which ArduPlane filters at 3 Hz and computes one 50 Hz loop late): the model's
roll driven by the logged nav_roll (``instrumented_flights.roll_replay``) against the logged
roll of the fit flights, the mean square minimised over the lag alone.

Run: PYTHONPATH=. nice python benchmarks/fit_airframe.py     (prints numbers)
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy.optimize import minimize, minimize_scalar

from companion.autopilot.flight_model import Airframe
from companion.planning.atmosphere import G_MPS2
from tests import instrumented_flights as fl
from tests.test_real_instrumented import FIT, HELD_OUT

WINDOW = int(round(fl.TURN_WINDOW_S / fl.DT_S))
BEFORE = Airframe(roll_rate_lag_s=0.137, roll_rate_target_hz=0.0, roll_loop_delay_s=0.0,
                  turn_efficiency=0.6044, slip_time_constant_s=2.6786, rollin_gain=None,
                  turn_response_lag_s=0.0)


def window_errors(g: dict[str, np.ndarray], k: float, h: float, tau: float, lag: float
                  ) -> np.ndarray:
    """Per window (started every half window, steady at its start), model − real course
    change (deg)."""
    x = (G_MPS2 + g["accel_up"]) * np.tan(np.radians(np.clip(g["roll"], -85.0, 85.0)))
    v = np.maximum(g["gspd"], 1.0)
    a_lag = 1.0 - math.exp(-fl.DT_S / lag) if lag > 0.0 else 1.0
    a_slip = 1.0 - math.exp(-fl.DT_S / tau)
    out = []
    for i0 in range(0, len(x) - WINDOW, WINDOW // 2):
        xe, d, turned = x[i0], h * x[i0], 0.0
        for i in range(i0, i0 + WINDOW):
            xe += (x[i] - xe) * a_lag
            d += (h * xe - d) * a_slip
            turned += ((k + h) * xe - d) / v[i] * fl.DT_S
        out.append(math.degrees(turned - (g["course"][i0 + WINDOW] - g["course"][i0])))
    return np.array(out)


def grid(name: str) -> dict[str, np.ndarray]:
    """The flight on the replay's grid, with the vertical acceleration of the energy the bank
    puts in as the pitch loop flies it (``instrumented_flights.energy_track``): the lift
    carries it."""
    f = fl.flight(name)
    g = fl._grid(f)[1]
    rate = np.array([s.energy_height_rate_m2s3 for s in fl.energy_track(f, Airframe())])
    g["accel_up"] = np.r_[np.diff(rate), 0.0] / (G_MPS2 * fl.DT_S)
    return g


def fit(names: tuple[str, ...]) -> tuple[np.ndarray, float]:
    return fit_grids([grid(n) for n in names])


def fit_grids(grids: list[dict[str, np.ndarray]]) -> tuple[np.ndarray, float]:
    """The turn constants (:data:`TURN`'s order) with the least mean square window error over
    ``grids`` (:func:`grid`'s), and that error's root (deg)."""

    def cost(p: np.ndarray) -> float:
        if p[0] <= 0.1 or p[1] < 0.0 or p[2] <= 0.02 or p[3] < 0.0:
            return 1e9
        e = np.concatenate([window_errors(g, *p) for g in grids])
        return float(np.mean(e * e))
    r = minimize(cost, [0.74, 2.1, 0.15, 0.13], method="Nelder-Mead",
                 options={"xatol": 1e-4, "fatol": 1e-5, "maxfev": 600})
    return r.x, math.sqrt(r.fun)


#: the turn constants, in the order of :func:`fit`'s vector
TURN = ("turn_efficiency", "rollin_gain", "slip_time_constant_s", "turn_response_lag_s")


def closed_loop_fit(names: tuple[str, ...], start: np.ndarray, max_evals: int = 120
                    ) -> tuple[np.ndarray, float]:
    """The turn constants that fly the fit flights' stored missions closest to their real
    tracks (mean square of the gap over the flights), Nelder–Mead from ``start``."""
    flights = [fl.flight(n) for n in names]

    def cost(p: np.ndarray) -> float:
        if p[0] <= 0.3 or p[1] < 0.0 or p[2] <= 0.02 or p[3] < 0.0:
            return 1e9
        af = replace(Airframe(), **dict(zip(TURN, map(float, p))))
        return float(np.mean([np.mean(fl.track_gap_m(f, fl.closed_loop(f, af)) ** 2)
                              for f in flights]))
    simplex = [start] + [start + np.eye(4)[i] * d for i, d in enumerate((-0.03, -0.6, 0.1, 0.1))]
    r = minimize(cost, start, method="Nelder-Mead",
                 options={"xatol": 1e-3, "fatol": 1e-3, "maxfev": max_evals,
                          "initial_simplex": simplex})
    return r.x, math.sqrt(r.fun)


def rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a * a)))


def roll_lag_fit(names: tuple[str, ...]) -> tuple[float, float]:
    """The roll rate's lag that drives the model's roll closest to the logged roll from the
    logged nav_roll on ``names`` (RMS over the flights, deg)."""
    flights = [fl.flight(n) for n in names]

    def cost(lag: float) -> float:
        af = replace(Airframe(), roll_rate_lag_s=lag)
        return float(np.mean([np.mean(fl.roll_replay(f, af) ** 2) for f in flights]))
    r = minimize_scalar(cost, bounds=(0.03, 0.3), method="bounded", options={"xatol": 1e-3})
    return float(r.x), math.sqrt(r.fun)


def main() -> None:
    lag, roll_err = roll_lag_fit(FIT)
    print(f"roll loop on {', '.join(FIT)}: roll_rate_lag_s {lag:.3f} "
          f"(roll RMS error {roll_err:.2f}°)")
    p, err = fit(FIT)
    print(f"fit on {', '.join(FIT)}: turn_efficiency {p[0]:.4f}, rollin_gain {p[1]:.4f}, "
          f"slip_time_constant_s {p[2]:.4f}, turn_response_lag_s {p[3]:.4f} "
          f"(course RMS error {err:.2f}° over {fl.TURN_WINDOW_S:g} s windows)")
    q, gap = closed_loop_fit(FIT, p)
    print(f"closed loop on {', '.join(FIT)}: "
          + ", ".join(f"{n} {v:.4f}" for n, v in zip(TURN, q))
          + f" (track gap RMS {gap:.2f} m)")
    closed = replace(Airframe(), **dict(zip(TURN, map(float, q))))
    print(f"Airframe() now: {Airframe()}")
    print("flight, split, airframe: roll RMS (deg), turn RMS (deg), track gap RMS / p95 (m)")
    for name in fl.names():
        f = fl.flight(name)
        split = "fit" if name in FIT else "held out" if name in HELD_OUT else "-"
        for label, af in (("before", BEFORE), ("now", Airframe()), ("closed", closed)):
            gap = fl.track_gap_m(f, fl.closed_loop(f, af))
            print(f"  {name:15s} {split:8s} {label:6s} {rms(fl.roll_replay(f, af)):5.2f}  "
                  f"{rms(fl.turn_replay(f, af)):5.2f}  {rms(gap):5.2f} / "
                  f"{float(np.percentile(gap, 95)):5.1f}")


if __name__ == "__main__":
    main()
