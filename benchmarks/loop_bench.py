"""Non-planar loop speed and quality (Sec. 3.3, case 3(b)).

Run: python benchmarks/loop_bench.py   (prints numbers; no assertions)

Prints the time per loop at a given s1, per default loop (the shortest over the s1 sweep) for
random headings and for 180° reversals, how many s1 values have a loop, and how much longer the
default sweep's loop is than the shortest over a fine sweep.
"""

from __future__ import annotations

import math
import random
import time

from companion.geometry.vec import Vec3, any_perpendicular, axpy, scale, unit
from companion.planning.loops3d import DEFAULT_S1_SAMPLES, nonplanar_loop, nonplanar_loop_at

W2: Vec3 = (0.0, 0.0, 100.0)
RADIUS_M = 80.0


def random_unit(rng: random.Random) -> Vec3:
    while True:
        v = (rng.gauss(0, 1), rng.gauss(0, 1), rng.gauss(0, 1))
        if sum(c * c for c in v) > 1e-6:
            return unit(v)


def per_call(fn, calls: list[tuple]) -> float:
    """Best of three passes over ``calls``, seconds per call."""
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for args in calls:
            fn(*args)
        best = min(best, (time.perf_counter() - t0) / len(calls))
    return best


def main() -> None:
    rng = random.Random(1)
    pairs = [(random_unit(rng), random_unit(rng)) for _ in range(200)]
    reversals = [(e1, scale(e1, -1.0)) for e1, _ in pairs]
    near = [(e1, unit(axpy(1e-4, any_perpendicular(e1), scale(e1, -1.0)))) for e1, _ in pairs]
    s1s = [rng.uniform(-math.pi, math.pi) for _ in pairs]

    at = [(W2, e1, e2, RADIUS_M, s1) for (e1, e2), s1 in zip(pairs, s1s, strict=True)]
    t_at = per_call(nonplanar_loop_at, at)
    solved = sum(nonplanar_loop_at(*a) is not None for a in at)
    print(f"nonplanar_loop_at (one s1), random headings : {t_at * 1e3:7.3f} ms/loop "
          f"({solved}/{len(at)} s1 values have a loop)")
    for name, cases in (("random headings", pairs), ("180° reversals", reversals),
                        ("near reversals (1e-4 rad)", near)):
        calls = [(W2, e1, e2, RADIUS_M) for e1, e2 in cases[:60]]
        t = per_call(nonplanar_loop, calls)
        print(f"nonplanar_loop (sweep of {DEFAULT_S1_SAMPLES} s1), {name:26s}: "
              f"{t * 1e3:7.3f} ms/loop")

    excess = []
    for e1, e2 in pairs[:30]:
        default = nonplanar_loop(W2, e1, e2, RADIUS_M)
        fine = nonplanar_loop(W2, e1, e2, RADIUS_M, samples=720)
        excess.append(default.length_m / fine.length_m - 1.0)
    print(f"default sweep vs 720-value sweep: loop longer by {100 * max(excess):.3f} % at most, "
          f"{100 * sum(excess) / len(excess):.3f} % on average (30 random heading pairs)")


if __name__ == "__main__":
    main()
