"""Track comparison speed (issue 11): the cross-track of a one-hour 20 Hz log (72,000 samples)
against the plan it flew, through the KD-tree of ``geometry/tracking.py``; and, for scale, the
brute-force distance of every sample to every planned segment on the first 4,096 samples.

Run: python benchmarks/track_bench.py   (prints numbers; no assertions)
"""

from __future__ import annotations

import math
import time

import numpy as np
from plan_bench import VEHICLE, random_mission

from companion.geometry.tracking import _planned_polyline, crosstrack_m
from companion.planning.combined import plan

SAMPLES = 3600 * 20


def brute_force_m(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Every point against every segment, in blocks (what tracking.py did before the tree)."""
    d = b - a
    dd = np.where((d * d).sum(axis=1) > 0.0, (d * d).sum(axis=1), 1.0)
    out = np.empty(len(points))
    for lo in range(0, len(points), 256):
        p = points[lo:lo + 256, None, :]
        t = np.clip(((p - a[None]) * d[None]).sum(axis=2) / dd[None], 0.0, 1.0)
        out[lo:lo + 256] = np.linalg.norm(p - (a[None] + t[..., None] * d[None]), axis=2).min(1)
    return out


def main() -> None:
    result = plan(random_mission(160, seed=5), VEHICLE, 40.0)
    pieces = result.path.pieces
    length = result.length_m
    # the flown track: the plan's length in an hour of samples, swinging up to 15 m off it
    s = np.linspace(0.0, length, SAMPLES)
    on_path = np.array([result.path.point_at(x) for x in s])
    off = 15.0 * np.sin(s / 300.0)
    heading = np.gradient(on_path[:, :2], axis=0)
    normal = np.column_stack([-heading[:, 1], heading[:, 0]])
    normal /= np.maximum(np.linalg.norm(normal, axis=1), 1e-12)[:, None]
    track = on_path.copy()
    track[:, :2] += off[:, None] * normal
    t0 = time.perf_counter()
    xt = crosstrack_m(track, pieces)
    t_tree = time.perf_counter() - t0
    print(f"plan {length / 1000:.1f} km ({len(pieces)} pieces), {SAMPLES:,} samples: "
          f"cross-track {t_tree:.2f} s (KD-tree), max {xt.max():.2f} m, "
          f"RMS {math.sqrt(float(np.mean(xt * xt))):.2f} m")
    poly = _planned_polyline(pieces, 0.5)[:, :2]
    head = track[:4096, :2]
    t0 = time.perf_counter()
    brute = brute_force_m(head, poly[:-1], poly[1:])
    t_brute = time.perf_counter() - t0
    print(f"brute force, first 4,096 samples × {len(poly) - 1:,} segments: {t_brute:.2f} s "
          f"(the tree's answer differs by at most {np.abs(brute - xt[:4096]).max():.1e} m)")


if __name__ == "__main__":
    main()
