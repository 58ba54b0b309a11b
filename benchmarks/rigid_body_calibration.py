"""The calibration flights (``tests/test_sim_calibration.py``'s FIT and HELD_OUT, the real
ArduPlane SITL flights of ``tests/data/arduplane_sitl_flights.json``) flown closed loop by the
rigid-body plane under ArduPlane's TECS (``companion/autopilot/rigid_body_mission.py``,
nothing fitted), beside the point mass (``flight_model.Airframe()``, the simulator's
default): per flight the closest approach to w2..w5 (real / point mass / rigid body), the
worst corner's error and the cross-track RMS (real, and each model's error), measured by the
same code as the calibration test (``tests/sitl_flights.measure``). Then the instrumented
real flights' stored missions (``tests/data/real-instrumented/``) flown from their logged
start by both models: RMS and 95th percentile of the real track's distance from the
simulated one (``instrumented_flights.track_gap_m``).

Run: PYTHONPATH=. nice python benchmarks/rigid_body_calibration.py [RATE_HZ]   (prints numbers;
the physics at SIM_RATE_HZ, 1200 Hz, by default, as the tests fly it: 400 Hz converges open
loop, ``benchmarks/rigid_body_vs_real.py``, but the period-7 closed loop amplifies its difference)
"""

from __future__ import annotations

import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import numpy as np

from companion.autopilot import rigid_body as rb
from companion.autopilot import rigid_body_mission as rm
from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.mission_runner import nav_item
from tests import instrumented_flights as fl
from tests import sitl_flights as sf
from tests.test_sim_calibration import FIT, HELD_OUT


def one(args: tuple[str, float]) -> tuple[str, list[float], list[float], float, float, float]:
    """One flight: its name, both models' corners, both cross-track RMS, its L1 period."""
    name, rate = args
    f = sf.flights()[name]
    params = ArduPlaneParams.from_autopilot(f["params"])
    result = rm.fly_mission(sf.mission_items(f), sf.start_state(f), params, f["params"],
                            seq_offset=f["first_seq"],
                            model=replace(rb.PLANE, physics_rate_hz=rate), max_time_s=900.0)
    rigid = sf.measure(f, result) if result.completed else None
    _, point = sf.simulate(name)
    return (name, [c.flown_m for c in point.corners],
            [c.flown_m for c in rigid.corners] if rigid else [float("nan")] * 4,
            point.crosstrack_rms_m, rigid.crosstrack_rms_m if rigid else float("nan"),
            f["params"].get("NAVL1_PERIOD", 15.0))


def gap(args: tuple[str, float]) -> tuple[str, float, float, float, float]:
    """One instrumented flight: the track gap's RMS and p95, rigid body then point mass."""
    name, rate = args
    f = fl.flight(name)
    items = [nav_item(int(r[0]), r[1], r[2], r[3], r[4], r[5:8]) for r in f.meta["items"]]
    result = rm.fly_mission(items, fl.start_state(f), f.params(), f.meta["params"],
                            seq_offset=f.meta["first_seq"],
                            model=replace(rb.PLANE, physics_rate_hz=rate), max_time_s=1200.0)
    g = fl.track_gap_m(f, result)
    p = fl.track_gap_m(f, fl.closed_loop(f))
    return (name, float(np.sqrt(np.mean(g * g))), float(np.percentile(g, 95)),
            float(np.sqrt(np.mean(p * p))), float(np.percentile(p, 95)))


INSTRUMENTED = ("zigzag_pitch", "loiter_arcs_pitch", "zigzag_p7", "loiters", "zigzag",
                "sync_defaults", "sync_period7", "after_defaults")


def main() -> None:
    rate = float(sys.argv[1]) if len(sys.argv) > 1 else 1200.0
    t0 = time.time()
    with ProcessPoolExecutor(2) as ex:
        rows = list(ex.map(one, [(n, rate) for n in FIT + HELD_OUT]))
    print("flight, split, L1 period: corners w2..w5 real / point mass / rigid body (m); worst "
          "corner error pm / rb (m); cross-track RMS real, pm, rb (m, error %)")
    sums = {"pm": [0, 0], "rb": [0, 0]}
    for name, pm, rbc, pm_rms, rb_rms, period in rows:
        f = sf.flights()[name]
        real = f["real"]["corners_m"]
        rr = f["real"]["crosstrack_rms_m"]
        split = "fit " if name in FIT else "held"
        wp = max(abs(a - b) for a, b in zip(pm, real))
        wr = max(abs(a - b) for a, b in zip(rbc, real))
        ep, er = (pm_rms - rr) / rr, (rb_rms - rr) / rr
        corners = "  ".join(f"{r:5.1f}/{a:5.1f}/{b:5.1f}" for r, a, b in zip(real, pm, rbc))
        print(f"  {name:22s} {split} {period:4.0f}  {corners}   {wp:4.2f} / {wr:4.2f}   "
              f"{rr:5.1f}  {pm_rms:5.1f} ({ep:+5.0%})  {rb_rms:5.1f} ({er:+5.0%})")
        if name in HELD_OUT:
            sums["pm"][0] += wp <= 3.0 and abs(ep) <= 0.2
            sums["rb"][0] += wr <= 3.0 and abs(er) <= 0.2
    print(f"held out within 3 m per corner and 20 % RMS: point mass {sums['pm'][0]}/"
          f"{len(HELD_OUT)}, rigid body {sums['rb'][0]}/{len(HELD_OUT)} ({time.time() - t0:.0f} s)")
    print("instrumented flights, stored mission from the logged start: track gap RMS / p95 (m)")
    with ProcessPoolExecutor(2) as ex:
        for name, g, g95, p, p95 in ex.map(gap, [(n, rate) for n in INSTRUMENTED]):
            print(f"  {name:20s} rigid body {g:5.2f} / {g95:5.1f}   "
                  f"point mass {p:5.2f} / {p95:5.1f}")


if __name__ == "__main__":
    main()
