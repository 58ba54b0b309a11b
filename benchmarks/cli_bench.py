"""Whole-process speed of the command line (issue 11): ``companion plan FILE --json`` of 300,
3,000 and 30,000 waypoints and ``companion --help``, with the split of one in-process run
(import, parse, plan, write) beside the whole process.

Run: python benchmarks/cli_bench.py   (prints numbers; no assertions, compare ratios in a run)

The child processes may write bytecode caches (``PYTHONDONTWRITEBYTECODE`` is dropped for them),
as an installed package has them: otherwise every run would compile the package anew.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from plan_bench import VEHICLE, random_mission

SIZES = (300, 3000, 30000)
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def write_problem(path: Path, n: int) -> None:
    lines = ["name: bench", "frame: local",
             f"vehicle: {{airspeed: {VEHICLE.airspeed_mps}, "
             f"max_load_factor: {VEHICLE.max_load_factor}}}",
             "sensor_range: 40.0", "waypoints:"]
    lines += [f"  - [{x:.3f}, {y:.3f}, {z:.3f}]" for x, y, z in random_mission(n, seed=3)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def whole_process(args: list[str], repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "companion.cli", *args], check=True,
                       stdout=subprocess.DEVNULL, env=ENV)
        best = min(best, time.perf_counter() - t0)
    return best


def startup(code: str, repeat: int = 5) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, env=ENV)
        best = min(best, time.perf_counter() - t0)
    return best


def split(path: Path, repeat: int) -> dict[str, float]:
    """Best-of times of the in-process stages of ``plan --json`` (the modules already loaded)."""
    from companion.commands.output import print_json
    from companion.commands.report import plan_document
    from companion.mission.problem import load_problem
    from companion.planning.combined import plan

    best = {"parse": math.inf, "plan": math.inf, "write": math.inf}
    for _ in range(repeat):
        t0 = time.perf_counter()
        problem = load_problem(path)
        t1 = time.perf_counter()
        result = plan(problem.waypoints, problem.vehicle, problem.sensor_range_m)
        t2 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):
            print_json(plan_document(result))
        t3 = time.perf_counter()
        for stage, t in zip(best, (t1 - t0, t2 - t1, t3 - t2)):
            best[stage] = min(best[stage], t)
    return best


def main() -> None:
    bare = startup("pass")
    imported = startup("import companion.commands.plan")
    print(f"python startup {bare * 1e3:.0f} ms; import of the plan command "
          f"{(imported - bare) * 1e3:.0f} ms more")
    print(f"companion --help: {whole_process(['--help'], 5) * 1e3:.0f} ms (whole process)")
    with tempfile.TemporaryDirectory() as tmp:
        for n in SIZES:
            path = Path(tmp) / f"plan{n}.yaml"
            write_problem(path, n)
            repeat = 5 if n < 30000 else 2
            stages = split(path, repeat)
            whole = whole_process(["plan", str(path), "--json"], repeat)
            parts = ", ".join(f"{k} {v * 1e3:.0f} ms" for k, v in stages.items())
            print(f"plan --json {n:>6,} waypoints: whole process {whole * 1e3:6.0f} ms = "
                  f"{whole / stages['plan']:.2f}× the in-process plan; split: startup "
                  f"{bare * 1e3:.0f} ms, import {(imported - bare) * 1e3:.0f} ms, {parts}")


if __name__ == "__main__":
    main()
