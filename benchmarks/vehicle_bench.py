"""How fast the simulated vehicle runs: simulated seconds per wall second while it flies the
demo mission in AUTO (physics 50 Hz, telemetry 10 Hz, no sockets) — the highest useful
``--speedup`` on this machine. Run from the repository root:
``PYTHONPATH=. python benchmarks/vehicle_bench.py``."""

from __future__ import annotations

import time

from companion.mission.demo_mission import demo_mission
from companion.mission.protocol import Upload
from companion.sim.vehicle import Mode, SimVehicle
from tests.test_sim_vehicle import Bench


def main() -> None:
    for hz in (10.0, 50.0):
        b = Bench(SimVehicle(telemetry_hz=hz))
        b.advance(3.0)
        assert b.run(Upload(demo_mission())).ok
        b.command(400, 1.0)
        b.command(176, 1.0, Mode.AUTO)
        sim0, t0 = b.v.now_s, time.perf_counter()
        while b.v.mode == Mode.AUTO:
            b.advance(1.0)
        wall = time.perf_counter() - t0
        sim = b.v.now_s - sim0
        print(f"telemetry {hz:>4g} Hz: {sim:.0f} s of flight in {wall:.2f} s wall "
              f"= {sim / wall:.0f}x real time")


if __name__ == "__main__":
    main()
