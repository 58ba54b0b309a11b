"""Densification (issue 4 item 3): items used against the theoretical minimum for a tolerance.

Run: python benchmarks/densify_bench.py   (prints numbers; no assertions)

The theoretical minimum is computed here independently: one item per line, and for an arc of
radius r through θ, ⌈θ / (2·acos(1 − tol/r))⌉ items (one when tol ≥ r). ``densify`` may use
more where its 90°-per-part cap binds; the table shows how many that costs. Then the same
mission under item budgets: the worst chord error the budget forces, and the time per call.
"""

from __future__ import annotations

import math
import time

from plan_bench import random_mission  # the same random missions as the planner benchmark

from companion.geometry.pieces import Arc, Piece
from companion.planning.combined import plan
from companion.planning.densify import densify
from companion.planning.vehicle import Vehicle

VEHICLE = Vehicle(18.0, 1.2002)


def theoretical_minimum(pieces: list[Piece], tol_m: float) -> int:
    total = 0
    for p in pieces:
        if isinstance(p, Arc) and p.angle > 0.0 and tol_m < p.radius:
            total += max(1, math.ceil(p.angle / (2.0 * math.acos(1.0 - tol_m / p.radius))))
        else:
            total += 1
    return total


def main() -> None:
    pieces = list(plan(random_mission(50), VEHICLE, 40.0).path.pieces)
    arcs = sum(isinstance(p, Arc) for p in pieces)
    print(f"random 50-waypoint mission: {len(pieces)} pieces ({arcs} arcs), "
          f"turn radius {VEHICLE.rh_m:.1f}–{VEHICLE.rv_m:.1f} m")
    print(f"{'tolerance m':>12} {'items':>7} {'minimum':>8} {'extra %':>8} {'max chord err m':>16}")
    for tol in (0.1, 0.5, 1.0, 2.0, 5.0, 10.0, 50.0):
        d = densify(pieces, tol)
        low = theoretical_minimum(pieces, tol)
        print(f"{tol:12g} {len(d.points):7d} {low:8d} {100.0 * (len(d.points) / low - 1):8.2f} "
              f"{d.max_sagitta_m:16.3f}")

    free = len(densify(pieces, 2.0).points)
    least = len(densify(pieces, math.inf).points)
    print(f"item budgets at tolerance 2 m (the fewest within tolerance need {free}, "
          f"one per line and per 90° of arc {least}):")
    for budget in sorted({free, least + (free - least) * 2 // 3, least + (free - least) // 3,
                          least}, reverse=True):
        d = densify(pieces, 2.0, budget=budget)
        print(f"  budget {budget:5d}: {len(d.points):5d} items, worst chord error "
              f"{d.max_sagitta_m:6.3f} m, budget limited: {d.budget_limited}")

    big = list(plan(random_mission(2000), VEHICLE, 40.0).path.pieces)
    big_free = len(densify(big, 2.0).points)
    big_least = len(densify(big, math.inf).points)
    for budget in (None, (big_free + big_least) // 2):
        best = math.inf
        for _ in range(3):
            t0 = time.perf_counter()
            densify(big, 2.0, budget=budget)
            best = min(best, time.perf_counter() - t0)
        print(f"2,000-waypoint mission ({len(big)} pieces), budget {budget}: "
              f"{best * 1e3:.1f} ms per densify")


if __name__ == "__main__":
    main()
