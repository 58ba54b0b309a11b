"""Obstacle checking speed (issue 3): exact arc-vs-cylinder tests per second, and the time per
corner of the obstacle-aware planner in fields of 10, 1,000 and 100,000 buildings at the same
density (the grid index keeps it flat), including a 50-corner mission in 100,000 buildings.

Run: python benchmarks/obstacle_bench.py   (prints numbers; no assertions)
"""

from __future__ import annotations

import math
import random
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from companion.errors import InfeasibleError  # noqa: E402
from companion.geometry.pieces import Arc  # noqa: E402
from companion.geometry.vec import add, any_perpendicular, cross, scale, unit  # noqa: E402
from companion.planning.avoidance import Environment, plan_avoiding  # noqa: E402
from companion.planning.obstacles import Cylinder  # noqa: E402
from companion.planning.vehicle import Vehicle  # noqa: E402

VEHICLE = Vehicle(18.0, 1.2002)
DENSITY_PER_KM2 = 400.0
MARGIN_M = 5.0
HALF_SPAN_M = 800.0  #: the mission stays within ±this of the origin


def random_arcs(n: int, rng: random.Random) -> list[Arc]:
    out = []
    for _ in range(n):
        nrm = unit((rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), 1.0))
        c = (rng.uniform(-60, 60), rng.uniform(-60, 60), rng.uniform(40, 120))
        r = rng.uniform(50, 165)
        e = any_perpendicular(nrm)
        a = rng.uniform(0, 2 * math.pi)
        e0 = add(scale(e, math.cos(a)), scale(cross(nrm, e), math.sin(a)))
        out.append(Arc(c, nrm, r, add(c, scale(e0, r)), rng.uniform(0.3, 3.0)))
    return out


def bench_pair_tests() -> None:
    rng = random.Random(3)
    arcs = random_arcs(2000, rng)
    near = [Cylinder(rng.uniform(-150, 150), rng.uniform(-150, 150), rng.uniform(5, 25),
                     rng.uniform(30, 200)) for _ in arcs]
    for label, cyls in (("near pairs (mixed outcomes)", near),):
        t0 = time.perf_counter()
        hits = sum(c.first_contact(a) is not None for a, c in zip(arcs, cyls))
        dt = time.perf_counter() - t0
        print(f"exact arc-vs-cylinder, {label}: {len(arcs) / dt:,.0f} tests/s "
              f"({hits} of {len(arcs)} collide)")
    far = [Cylinder(c.x_m + 2000.0, c.y_m, c.radius_m, c.height_m) for c in near]
    t0 = time.perf_counter()
    for a, c in zip(arcs, far):
        c.first_contact(a)
    dt = time.perf_counter() - t0
    print(f"exact arc-vs-cylinder, far pairs (Sec. 4.1 ellipse reject): {len(arcs) / dt:,.0f} "
          "tests/s")


def mission(corners: int, seed: int = 7) -> list[tuple[float, float, float]]:
    """A random walk of legs 250–450 m kept within ±HALF_SPAN_M."""
    rng = random.Random(seed)
    pts = [(0.0, 0.0, 120.0)]
    heading = 0.0
    while len(pts) < corners + 2:
        heading += rng.uniform(-2.0, 2.0)
        leg = rng.uniform(250.0, 450.0)
        x, y, z = pts[-1]
        nx, ny = x + leg * math.cos(heading), y + leg * math.sin(heading)
        if abs(nx) > HALF_SPAN_M or abs(ny) > HALF_SPAN_M:
            heading += math.pi / 2
            continue
        pts.append((nx, ny, min(250.0, max(80.0, z + rng.uniform(-30.0, 30.0)))))
    return pts


def _segment_distance(px, py, a, b) -> np.ndarray:
    ex, ey = b[0] - a[0], b[1] - a[1]
    lam = np.clip(((px - a[0]) * ex + (py - a[1]) * ey) / (ex * ex + ey * ey), 0.0, 1.0)
    return np.hypot(px - a[0] - lam * ex, py - a[1] - lam * ey)


def field(n: int, pts, seed: int = 11) -> list[Cylinder]:
    """``n`` buildings at DENSITY_PER_KM2 in a square about the origin, none on a leg."""
    half = 500.0 * math.sqrt(n / DENSITY_PER_KM2)
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(-half, half, 3 * n), rng.uniform(-half, half, 3 * n)
    r, h = rng.uniform(6, 20, 3 * n), rng.uniform(20, 260, 3 * n)
    keep = np.ones(3 * n, dtype=bool)
    for a, b in zip(pts, pts[1:]):
        keep &= _segment_distance(x, y, a, b) > r + MARGIN_M + 5.0
    idx = np.nonzero(keep)[0][:n]
    return [Cylinder(float(x[i]), float(y[i]), float(r[i]), float(h[i])) for i in idx]


def bench_corners() -> None:
    pts = mission(50)
    big = field(100_000, pts)
    blocked = 0
    while True:  # clear the few corners where nothing fits among the buildings
        try:
            plan_avoiding(pts, VEHICLE, 80.0, Environment(big, MARGIN_M))
            break
        except InfeasibleError as e:
            w = pts[e.corner]
            big = [c for c in big if math.hypot(c.x_m - w[0], c.y_m - w[1]) > 250.0]
            blocked += 1
    print(f"50-corner mission, {len(pts)} waypoints within ±{HALF_SPAN_M:.0f} m; "
          f"buildings at {DENSITY_PER_KM2:.0f}/km², margin {MARGIN_M:g} m "
          f"({blocked} crowded corners thinned)")
    for n in (10, 1_000, 100_000):
        cyls = sorted(big, key=lambda c: max(abs(c.x_m), abs(c.y_m)))[:n]
        t0 = time.perf_counter()
        env = Environment(cyls, MARGIN_M)
        t_index = time.perf_counter() - t0
        best = math.inf
        for _ in range(3):
            t0 = time.perf_counter()
            result = plan_avoiding(pts, VEHICLE, 80.0, env)
            best = min(best, time.perf_counter() - t0)
        rejected = sum(len(c.rejected) for c in result.corners)
        one_cell = Environment(cyls, MARGIN_M, cell_m=1e9)  # no index: every query scans all
        t0 = time.perf_counter()
        plan_avoiding(pts, VEHICLE, 80.0, one_cell)
        t_scan = time.perf_counter() - t0
        print(f"{len(cyls):>7,} buildings: index built in {t_index * 1e3:7.1f} ms; "
              f"{best / 50 * 1e3:6.2f} ms per corner, whole 50-corner plan {best:.3f} s "
              f"({rejected} candidates rejected); without the index {t_scan / 50 * 1e3:.2f} ms "
              "per corner")


def main() -> None:
    bench_pair_tests()
    bench_corners()


if __name__ == "__main__":
    main()
