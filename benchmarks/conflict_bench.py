"""Conflict prediction latency (issue 13): one prediction over a 60 s horizon against 1, 10, 50
and 200 tracks on the Tracking mission's planned path (lines and arcs).

Run: python benchmarks/conflict_bench.py   (prints numbers; compare ratios within one run)
"""

from __future__ import annotations

import math
import random
import time

from companion.planning.combined import plan
from companion.planning.conflicts import predict
from companion.planning.traffic import Track
from companion.planning.vehicle import Vehicle

WAYPOINTS = [(0, 0, 100), (400, 400, 200), (1000, -1000, 250), (1600, 1000, 250),
             (600, 940, 300), (800, 860, 315)]


def main() -> None:
    path = plan(WAYPOINTS, Vehicle(22.0, 1.0 / math.cos(math.radians(45.0))), 40.0).path
    rng = random.Random(1)
    print(f"path: {len(path.pieces)} pieces, {path.length:.0f} m")
    for n in (1, 10, 50, 200):
        tracks = [Track(f"T{i}", 0.0, (rng.uniform(-2000, 3000), rng.uniform(-2000, 2000),
                                       rng.uniform(50, 400)),
                        (rng.uniform(-40, 40), rng.uniform(-40, 40), rng.uniform(-3, 3)))
                  for i in range(n)]
        best = math.inf
        for _ in range(7):
            t0 = time.perf_counter()
            out = predict(path, 900.0, 22.0, tracks, 0.0)
            best = min(best, time.perf_counter() - t0)
        print(f"{n:4d} tracks: {best * 1e3:7.2f} ms per prediction "
              f"({sum(p.conflict for p in out)} in conflict)")


if __name__ == "__main__":
    main()
