"""The real-missions corpus (issue 10): per file, corners smoothed and kept sharp, the worst
distance between where a DO item fires and where the path passes the place it fired before, how
far the reported closest approaches are from those recomputed from the written file, how far a
written point is from the planned path, and the file's own points through local ↔ global.

Run: python benchmarks/real_missions_bench.py   (prints numbers; tests/test_real_missions.py
holds the bounds). Everything but the last column comes from that test's ``check``.
"""

from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from companion.mission.convert import Home  # noqa: E402
from companion.mission.formats import read_file  # noqa: E402
from tests.test_real_missions import FILES, check, ecef  # noqa: E402


def round_trip_m(path: Path) -> float:
    """Largest local → global → local error over the file's positioned items (m)."""
    mission = read_file(path).mission
    home = Home.of(mission[0])
    worst = 0.0
    for it in mission.items[1:]:
        if it.frame in (0, 3, 5, 6) and (it.x, it.y) != (0, 0):
            lat, lon, alt = home.frame.to_geodetic(home.to_local(it))
            worst = max(worst, math.dist(ecef(lat, lon, alt),
                                         ecef(it.x / 1e7, it.y / 1e7, home.amsl_m(it.z, it.frame))))
    return worst


if __name__ == "__main__":
    print(f"{'file':<38}{'smoothed':>9}{'sharp':>7}{'DO moved':>9}{'DO m':>8}{'closest m':>11}"
          f"{'point m':>9}{'round trip m':>14}")
    with tempfile.TemporaryDirectory() as tmp:
        for path in FILES:
            try:
                m = check(path, Path(tmp) / f"out{path.suffix}")
            except AssertionError as e:
                print(f"{path.name:<38} failed: {str(e).splitlines()[0]}")
                continue
            print(f"{path.name:<38}{m.smoothed:>9}{m.sharp:>7}{m.moved_do:>9}{m.worst_do_m:>8.3f}"
                  f"{m.worst_closest_m:>11.4f}{m.worst_point_m:>9.4f}{round_trip_m(path):>14.2e}")
