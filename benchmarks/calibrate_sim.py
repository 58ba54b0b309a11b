"""Fit the simulator's airframe constants to the real ArduPlane SITL flights named in
``tests/test_sim_calibration.py`` as ``FIT``; print the fit and every flight, fit or held out.

Run: PYTHONPATH=. nice python benchmarks/calibrate_sim.py [--quick | --markdown]

The constants are the airframe's (``Airframe``): the airspeed ratio is measured (straight,
level legs of the fit flights); the sustained turn efficiency and the slip's time constant are
fitted (the lag of the roll rate behind the roll controller's rate target, once fitted here
too, is fitted on the instrumented flights' logged roll: ``benchmarks/fit_airframe.py``).
The autopilot's side is ArduPlane's own code and parameters. The cost per fit flight is the
squared per-corner error in units of the 3 m tolerance plus the cross-track RMS error in units
of the 20 % tolerance; Nelder–Mead from the current defaults. The printed values go into
``Airframe``'s defaults by hand; the test then holds the model to the held-out flights.
"""

from __future__ import annotations

import sys
from dataclasses import replace

from scipy.optimize import minimize

from companion.autopilot.flight_model import Airframe
from tests.sitl_flights import flights, fly, measure
from tests.test_sim_calibration import FIT, HELD_OUT

NAMES = ("turn_efficiency", "slip_time_constant_s")


def errors(name: str, airframe: Airframe) -> tuple[list[float], float, float]:
    """Per-corner sim − real (m), sim RMS and real RMS (m)."""
    f = flights()[name]
    result = fly(name, airframe)
    cmp = measure(f, result)
    corner = [c.flown_m - r for c, r in zip(cmp.corners, f["real"]["corners_m"])]
    return corner, cmp.crosstrack_rms_m, f["real"]["crosstrack_rms_m"]


def cost(airframe: Airframe) -> float:
    total = 0.0
    for name in FIT:
        corner, sim, real = errors(name, airframe)
        total += sum((e / 3.0) ** 2 for e in corner) + ((sim - real) / (0.2 * real)) ** 2
    return total


def measured_airspeed_ratio() -> float:
    """The airspeed ratio measured on the fit flights' straight legs (median)."""
    ratios = sorted(flights()[n]["real"]["speed_ratio"] for n in FIT)
    return ratios[len(ratios) // 2]


def airframe_of(x: list[float]) -> Airframe:
    return replace(Airframe(), airspeed_ratio=measured_airspeed_ratio(),
                   **{n: max(1e-3, float(v)) for n, v in zip(NAMES, x)})


def report(airframe: Airframe) -> None:
    print(f"{'flight':22s} {'split':8s} {'worst corner':>12s} {'RMS sim':>8s} {'real':>6s}")
    for name in sorted(flights()):
        corner, sim, real = errors(name, airframe)
        split = "fit" if name in FIT else "held out" if name in HELD_OUT else "-"
        print(f"{name:22s} {split:8s} {max(map(abs, corner)):10.1f} m {sim:8.2f} {real:6.2f}"
              f"  ({(sim - real) / real:+.0%})")


#: how the README names each flight
LABELS = {
    "A_plain_wpr50": "plain waypoints", "A_plain_wpr50_L1p7": "plain waypoints",
    "B40_c2_wpr50": "dense points, d40", "B40_c2_wpr50_L1p10": "dense points, d40",
    "B40_c2_wpr50_L1p7": "dense points, d40", "B80_c2_wpr50": "dense points, d80",
    "B80_c2_wpr50_L1p7": "dense points, d80", "b_p2_40_d40": "param2 = 40, d40",
    "b_p2_40_d80": "param2 = 40, d80", "points_naive_d40": "arcs as points, params 0",
    "loiter_all_arcs_d40": "every arc a `LOITER_TURNS`",
    "loiter_hybrid_d40": "loiters + γ second arcs as points",
    "loiter_neck45_d40": "loiters, γ with a 45 m neck",
    "sync_d40_period15": "`sync` (release of 2026-12-13)",
    "sync_d40_period7": "`sync` (release of 2026-12-13)",
}


def markdown(airframe: Airframe) -> None:
    """The README table: real / simulated per corner and cross-track RMS."""
    for name in sorted(flights()):
        f = flights()[name]
        cmp = measure(f, fly(name, airframe))
        real = f["real"]
        cells = " | ".join(f"{r:.1f} / {c.flown_m:.1f}"
                           for c, r in zip(cmp.corners, real["corners_m"]))
        worst = max(abs(c.flown_m - r) for c, r in zip(cmp.corners, real["corners_m"]))
        rel = (cmp.crosstrack_rms_m - real["crosstrack_rms_m"]) / real["crosstrack_rms_m"]
        split = "fit" if name in FIT else "held out"
        miss = split == "held out" and (worst > 3.0 or abs(rel) > 0.2)
        pct = f"{rel:+.0%}".replace("-", "−").replace("%", " %")
        print(f"| {LABELS.get(name, name)} | {f['params']['NAVL1_PERIOD']:g} | {split} | "
              f"{cells} | {worst:.1f} | {real['crosstrack_rms_m']:.1f} / "
              f"{cmp.crosstrack_rms_m:.1f} ({pct}){' **miss**' if miss else ''} |")


def main() -> None:
    if "--markdown" in sys.argv:
        markdown(Airframe())
        return
    print(f"airspeed ratio measured on the fit flights' straight legs: "
          f"{measured_airspeed_ratio():.4f}")
    start = airframe_of([getattr(Airframe(), n) for n in NAMES])
    print("start:", {n: getattr(start, n) for n in NAMES}, f"cost {cost(start):.2f}")
    if "--quick" not in sys.argv:
        res = minimize(lambda x: cost(airframe_of(x)), [getattr(start, n) for n in NAMES],
                       method="Nelder-Mead", options={"maxfev": 160, "xatol": 0.005,
                                                      "fatol": 0.05})
        best = airframe_of(res.x)
        print("fit:", {n: round(getattr(best, n), 4) for n in NAMES}, f"cost {res.fun:.2f}")
    else:
        best = start
    report(best)


if __name__ == "__main__":
    main()
