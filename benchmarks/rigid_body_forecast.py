"""``sync``'s forecast of its real flights, by both models: for each real flight of sync's
uploads (``tests/data/real-sync/``) the forecast as ``tests/test_real_sync_forecast.py``
computes it (``mission_sync.predicted``) flown by the point mass (with its gap to the real
plane in quadrature, ``--forecast-model point-mass``) and by the rigid body (``sync``'s default:
the point mass's launch and climb to the takeoff, then ``rigid_body_mission.fly_mission`` at
SIM_RATE_HZ 1200, nothing fitted, no gap added), each against the flown RMS and worst corner,
with the CPU each forecast took.

Run: PYTHONPATH=. nice python benchmarks/rigid_body_forecast.py [NAME ...]
(prints numbers; 23 flights in ~90 s wall on 2 workers)
"""

from __future__ import annotations

import sys
import time
from concurrent.futures import ProcessPoolExecutor

from companion.autopilot.predict import POINT_MASS, RIGID_BODY
from tests.test_real_sync_forecast import FLIGHTS, _forecast


def one(args: tuple[str, str]) -> tuple[str, str, float, float, float, float]:
    """(name, model, flown RMS, forecast RMS, worst corner error, CPU s)."""
    name, model = args
    t = time.process_time()
    p, fresh, flown = _forecast(name, model)
    real = {w["index"]: w["flown_closest_m"] for w in flown["waypoints"]}
    worst = max(abs(w["predicted_closest_m"] - real[w["index"]]) for w in fresh["waypoints"])
    return (name, model, flown["cross_track_m"]["rms"], p.expected_rms_m, worst,
            time.process_time() - t)


def main() -> None:
    names = sys.argv[1:] or FLIGHTS
    with ProcessPoolExecutor(2) as ex:
        rows = list(ex.map(one, [(n, m) for n in names for m in (POINT_MASS, RIGID_BODY)]))
    by = {(r[0], r[1]): r for r in rows}
    print(f"{'flight':28s} {'flown':>6s} | {'pm_rms':>6s} {'err%':>6s} {'corner':>6s} "
          f"{'cpu_s':>5s} | {'rb_rms':>6s} {'err%':>6s} {'corner':>6s} {'cpu_s':>5s}")
    stats: dict[tuple[str, str], list[float]] = {}
    ok = dict.fromkeys((POINT_MASS, RIGID_BODY), 0)
    for name in names:
        cells = []
        for model in (POINT_MASS, RIGID_BODY):
            _, _, real, rms, worst, cpu = by[name, model]
            err = 100.0 * (rms - real) / real
            ok[model] += abs(err) <= 20.0 and worst <= 3.0
            period = "15" if name.endswith("15") else "7"
            stats.setdefault((model, period), []).append(abs(err))
            cells.append(f"{rms:6.2f} {err:+6.1f} {worst:6.2f} {cpu:5.1f}")
        print(f"{name:28s} {by[name, POINT_MASS][2]:6.2f} | {cells[0]} | {cells[1]}")
    for model in (POINT_MASS, RIGID_BODY):
        per = ", ".join(f"NAVL1_PERIOD {period}: mean |error| {sum(e) / len(e):.1f} %, worst "
                        f"{max(e):.1f} % ({len(e)})"
                        for (m, period), e in sorted(stats.items()) if m == model)
        print(f"{model}: within 3 m and 20 % on {ok[model]}/{len(names)}; {per}")


if __name__ == "__main__":
    main()
