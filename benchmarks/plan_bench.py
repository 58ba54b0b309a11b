"""Planner speed (issue 2): Table 4, transitions per second on random missions, and scaling.

Run: python benchmarks/plan_bench.py   (prints numbers; no assertions, compare ratios in a run)
"""

from __future__ import annotations

import math
import random
import time

from companion.planning.combined import plan
from companion.planning.transitions import Corner
from companion.planning.vehicle import Vehicle

TABLE4 = [(0, 0, 0), (200, 200, 100), (500, -500, 150), (800, 500, 150), (300, 470, 200),
          (400, 430, 215)]
VEHICLE = Vehicle(18.0, 1.2002)


def best_of(fn, repeat: int = 5, number: int = 1) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def random_mission(n: int, seed: int = 1) -> list[tuple[float, float, float]]:
    rng = random.Random(seed)
    pts = [(0.0, 0.0, 100.0)]
    heading = 0.0
    for _ in range(n - 1):
        heading += rng.uniform(-2.6, 2.6)
        leg = rng.uniform(150.0, 800.0)
        x, y, z = pts[-1]
        pts.append((x + leg * math.cos(heading), y + leg * math.sin(heading),
                    min(400.0, max(50.0, z + rng.uniform(-40.0, 40.0)))))
    return pts


def main() -> None:
    t = best_of(lambda: plan(TABLE4, VEHICLE, 80.0), repeat=7, number=200)
    print(f"Table 4 (dsensor 80, 4 corners): {t * 1e3:.3f} ms per plan")
    t = best_of(lambda: plan(TABLE4, VEHICLE, 40.0), repeat=7, number=200)
    print(f"Table 4 (dsensor 40, 4 corners): {t * 1e3:.3f} ms per plan")

    mission = random_mission(2000)
    result = plan(mission, VEHICLE, 40.0)
    planar = sum(1 for tr in result.transitions if tr.planar)
    t = best_of(lambda: plan(mission, VEHICLE, 40.0), repeat=3)
    kinds = {k.value: sum(1 for x in result.kinds if x is k) for k in set(result.kinds)}
    print(f"random 2,000-waypoint mission (legs 150–800 m): {t * 1e3:.1f} ms, "
          f"{len(result.transitions) / t:,.0f} transitions/s ({planar} planar; kinds {kinds})")

    print("scaling (must be linear; sizes interleaved, equal work per timing, best of 5):")
    missions = {n: random_mission(n, seed=7) for n in (100, 1000, 10000)}
    per_corner = {n: math.inf for n in missions}
    for _ in range(5):
        for n, m in missions.items():
            reps = max(1, 10000 // n)
            t = best_of(lambda m=m: plan(m, VEHICLE, 40.0), repeat=1, number=reps)
            per_corner[n] = min(per_corner[n], t / (n - 2))
    for n, per in per_corner.items():
        print(f"  {n:>6} waypoints: {per * (n - 2) * 1e3:8.1f} ms, {per * 1e6:6.1f} µs/corner "
              f"({per / per_corner[100]:.2f}× the 100-waypoint cost per corner)")

    try:
        from companion.planning.combined import nonplanar_loop
        corner = Corner.make((0, 0, 0), (300, 0, 100), (0, 0, 0), VEHICLE)
        t = best_of(lambda: nonplanar_loop(corner), repeat=5, number=20)
        print(f"non-planar loop (180° reversal): {t * 1e3:.3f} ms")
    except ImportError as e:
        print(f"non-planar loop: not available ({e})")


if __name__ == "__main__":
    main()
