"""What a rigid-body flight costs: CPU per ``rigid_body_mission.fly_mission`` flight and per
simulated second (SIM_RATE_HZ 1200, the 50 Hz closed loop), this tree against another
revision's code in the same run, and whether both fly the same track float for float.

Each flight (default: the calibration flights ``B40_c2_wpr50`` at NAVL1_PERIOD 15 and
``B40_c2_wpr50_L1p7`` at 7, flown to their end as ``tests/test_sim_calibration.py`` flies them,
and ``sync``'s whole forecast of its Tracking-mission uploads ``sync_period15`` and
``sync_period7``: ``forecast:NAME``, no per-second figure) is flown in a fresh worker
process per code tree, the trees taking turns, ``--repeat`` times each; a flight's CPU
(``time.process_time``) is the least of its repeats (the machine is shared: compare the
ratio, not the absolute times). The other revision's ``companion/`` is taken with
``git archive`` into a temporary directory; both trees fly with this tree's ``tests/``
helpers. "same" compares the ``repr`` of every float of both tracks and the items reached
(of a forecast: its whole ``Prediction``).

Run: PYTHONPATH=. nice python benchmarks/rigid_body_speed.py [--against REV] [--repeat N]
[FLIGHT ...]   (prints numbers; REV defaults to main; ~2 min at the defaults)
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FLIGHTS = ("B40_c2_wpr50", "B40_c2_wpr50_L1p7", "forecast:sync_period15",
           "forecast:sync_period7")


def worker(names: list[str]) -> None:
    """Fly each flight once in this process; print one JSON line per flight. A name
    ``forecast:NAME`` is sync's whole forecast of the real flight NAME of
    ``tests/data/real-sync`` (``tests/test_real_sync_forecast._forecast``, the rigid body:
    the point mass's launch and climb, then ``fly_mission``); its "track" is the forecast's
    ``Prediction``."""
    from companion.autopilot import rigid_body_mission as rm
    from companion.autopilot.guidance import ArduPlaneParams
    from companion.autopilot.predict import RIGID_BODY
    from tests import sitl_flights as sf
    from tests.test_real_sync_forecast import _forecast

    for name in names:
        t0 = time.process_time()
        if name.startswith("forecast:"):
            p, _, _ = _forecast(name.removeprefix("forecast:"), RIGID_BODY)
            cpu = time.process_time() - t0
            floats, sim_s = repr(p), math.nan
        else:
            f = sf.flights()[name]
            result = rm.fly_mission(sf.mission_items(f), sf.start_state(f),
                                    ArduPlaneParams.from_autopilot(f["params"]), f["params"],
                                    seq_offset=f["first_seq"], max_time_s=900.0)
            cpu = time.process_time() - t0
            floats = repr(result.track) + repr(
                [r.seq for r in result.reached]) + repr(result.completed)
            sim_s = result.track[-1].t_s - result.track[0].t_s
        print(json.dumps({"name": name, "cpu_s": cpu, "sim_s": sim_s,
                          "track": hashlib.sha256(floats.encode()).hexdigest()}), flush=True)


def export(rev: str, into: Path) -> None:
    """``rev``'s ``companion/`` package into ``into``."""
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "companion"], check=True,
                         capture_output=True).stdout
    with tarfile.open(fileobj=BytesIO(tar)) as t:
        t.extractall(into, filter="data")


def run(tree: Path, names: list[str]) -> dict[str, dict]:
    env = dict(os.environ, PYTHONPATH=f"{tree}{os.pathsep}{ROOT}")
    out = subprocess.run([sys.executable, __file__, "--worker", *names], check=True,
                         capture_output=True, text=True, env=env, cwd=ROOT).stdout
    rows = [json.loads(line) for line in out.splitlines()]
    return {r["name"]: r for r in rows}


def main() -> None:
    if sys.argv[1:2] == ["--worker"]:
        worker(sys.argv[2:])
        return
    args = sys.argv[1:]
    rev, repeat = "main", 3
    if "--against" in args:
        i = args.index("--against")
        rev = args[i + 1]
        del args[i:i + 2]
    if "--repeat" in args:
        i = args.index("--repeat")
        repeat = int(args[i + 1])
        del args[i:i + 2]
    names = args or list(FLIGHTS)
    with tempfile.TemporaryDirectory() as tmp:
        export(rev, Path(tmp))
        trees = {"before": Path(tmp), "after": ROOT}
        best: dict[str, dict[str, dict]] = {k: {} for k in trees}
        for _ in range(repeat):
            for label, tree in trees.items():
                for name, row in run(tree, names).items():
                    if name not in best[label] or row["cpu_s"] < best[label][name]["cpu_s"]:
                        best[label][name] = row
    print(f"rigid body, fly_mission at 1200 Hz: before = {rev}, after = this tree; least CPU "
          f"of {repeat} runs each")
    print(f"{'flight':26s} {'sim_s':>6s} {'cpu before':>10s} {'cpu after':>9s} "
          f"{'ms/sim s before':>15s} {'after':>6s} {'ratio':>6s}  same")
    total = {"before": 0.0, "after": 0.0}
    for name in names:
        b, a = best["before"][name], best["after"][name]
        total["before"] += b["cpu_s"]
        total["after"] += a["cpu_s"]
        print(f"{name:26s} {a['sim_s']:6.1f} {b['cpu_s']:10.2f} {a['cpu_s']:9.2f} "
              f"{1000 * b['cpu_s'] / b['sim_s']:15.2f} {1000 * a['cpu_s'] / a['sim_s']:6.2f} "
              f"{b['cpu_s'] / a['cpu_s']:6.2f}  "
              f"{'yes' if a['track'] == b['track'] else 'NO'}")
    print(f"all: {total['before']:.2f} s before, {total['after']:.2f} s after, "
          f"{total['before'] / total['after']:.2f}x less CPU")


if __name__ == "__main__":
    main()
