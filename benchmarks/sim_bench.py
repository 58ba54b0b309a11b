"""Simulator speed (issue 5): simulated seconds per wall second on the SITL Tracking flights.

Run: PYTHONPATH=. python benchmarks/sim_bench.py   (prints numbers; no assertions)
"""

from __future__ import annotations

import time

from companion.autopilot.guidance import ArduPlaneParams
from companion.autopilot.mission_runner import fly_mission
from tests.sitl_flights import flights, mission_items, start_state


def main() -> None:
    total_sim = total_wall = 0.0
    for name, f in sorted(flights().items()):
        params = ArduPlaneParams.from_autopilot(f["params"])
        items, start = mission_items(f), start_state(f)
        t0 = time.perf_counter()
        result = fly_mission(items, start, params, seq_offset=f["first_seq"], max_time_s=900.0)
        wall = time.perf_counter() - t0
        sim = result.track[-1].t_s - start.t_s
        total_sim += sim
        total_wall += wall
        print(f"{name:22s} {len(items):3d} items  {sim:6.1f} s simulated in {wall:5.2f} s "
              f"({sim / wall:6.0f}× real time, 50 Hz airframe, 10 Hz navigation)")
    print(f"{'all':22s} {total_sim / total_wall:6.0f}× real time")


if __name__ == "__main__":
    main()
