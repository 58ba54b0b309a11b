"""Whole-process speed of the command line (issue 11): ``companion plan FILE --json`` of 300,
3,000 and 30,000 waypoints and ``companion --help``, with the split of one in-process run
(import, parse, plan, write) beside the whole process.

Run: python benchmarks/cli_bench.py [--sizes 3000 ...] [--rounds N]   (prints numbers; no
assertions, compare ratios in a run; the tree it measures is the one ``companion`` imports from,
e.g. ``PYTHONPATH=OTHER_TREE python benchmarks/cli_bench.py`` for another version)

The child processes may write bytecode caches (``PYTHONDONTWRITEBYTECODE`` is dropped for them),
as an installed package has them: otherwise every run would compile the package anew.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import io
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from plan_bench import VEHICLE, random_mission

SIZES = (300, 3000, 30000)
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
DEFAULT_GC = gc.get_threshold()


def write_problem(path: Path, n: int) -> None:
    lines = ["name: bench", "frame: local",
             f"vehicle: {{airspeed: {VEHICLE.airspeed_mps}, "
             f"max_load_factor: {VEHICLE.max_load_factor}}}",
             "sensor_range: 40.0", "waypoints:"]
    lines += [f"  - [{x:.3f}, {y:.3f}, {z:.3f}]" for x, y, z in random_mission(n, seed=3)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def whole_process(args: list[str], repeat: int) -> float:
    return whole_process_cpu(args, repeat)[0]


def whole_process_cpu(args: list[str], repeat: int) -> tuple[float, float]:
    """Best wall and best CPU (user + system) seconds of ``companion ARGS``."""
    best, best_cpu = math.inf, math.inf
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), _children_cpu_s()
        subprocess.run([sys.executable, "-m", "companion.cli", *args], check=True,
                       stdout=subprocess.DEVNULL, env=ENV)
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, _children_cpu_s() - c0)
    return best, best_cpu


def startup(code: str, repeat: int = 5) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, env=ENV)
        best = min(best, time.perf_counter() - t0)
    return best


def split(path: Path, cli_gc: bool) -> dict[str, float]:
    """One in-process run of the stages of ``plan --json`` (the modules already loaded), with
    Python's default collector or (``cli_gc``) as the command line sets it."""
    from companion.cli import GC_THRESHOLD
    from companion.commands.output import print_json
    from companion.commands.report import plan_document
    from companion.mission.problem import load_problem
    from companion.planning.combined import plan

    gc.collect()
    if cli_gc:
        gc.freeze()
        gc.set_threshold(GC_THRESHOLD, 20, 20)
    try:
        t0 = time.perf_counter()
        problem = load_problem(path)
        t1, c1 = time.perf_counter(), time.process_time()
        result = plan(problem.waypoints, problem.vehicle, problem.sensor_range_m)
        t2, c2 = time.perf_counter(), time.process_time()
        with contextlib.redirect_stdout(io.StringIO()):
            print_json(plan_document(result))
        t3 = time.perf_counter()
    finally:
        gc.set_threshold(*DEFAULT_GC)
        gc.unfreeze()
    return {"parse": t1 - t0, "plan": t2 - t1, "write": t3 - t2, "plan_cpu": c2 - c1}


def main() -> None:
    cli = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    cli.add_argument("--sizes", type=int, nargs="+", default=SIZES, metavar="N",
                     help="waypoints of the problems (default 300 3000 30000)")
    cli.add_argument("--rounds", type=int, default=7,
                     help="interleaved rounds, best kept (default 7; 2 from 30,000 up)")
    opts = cli.parse_args()
    bare = startup("pass")
    imported = startup("import companion.commands.plan")
    print(f"python startup {bare * 1e3:.0f} ms; import of the plan command "
          f"{(imported - bare) * 1e3:.0f} ms more")
    print(f"companion --help: {whole_process(['--help'], 5) * 1e3:.0f} ms (whole process)")
    print("plan --json: best of interleaved rounds (a loaded machine slows both sides alike); "
          "in-process plan with Python's default collector, [with the CLI's]")
    with tempfile.TemporaryDirectory() as tmp:
        for n in opts.sizes:
            path = Path(tmp) / f"plan{n}.yaml"
            write_problem(path, n)
            rounds = opts.rounds if n < 30000 else min(opts.rounds, 2)
            whole = whole_cpu = math.inf
            best: dict[bool, dict[str, float]] = {False: {}, True: {}}
            for _ in range(rounds):
                wall, cpu = whole_process_cpu(["plan", str(path), "--json"], 1)
                whole, whole_cpu = min(whole, wall), min(whole_cpu, cpu)
                for cli_gc in (False, True):
                    for stage, t in split(path, cli_gc).items():
                        best[cli_gc][stage] = min(best[cli_gc].get(stage, math.inf), t)
            stages, tuned = best[False], best[True]
            cpu_plan = stages.pop("plan_cpu"), tuned.pop("plan_cpu")
            parts = ", ".join(f"{k} {v * 1e3:.0f} [{tuned[k] * 1e3:.0f}] ms"
                              for k, v in stages.items())
            print(f"  {n:>6,} waypoints: whole process {whole * 1e3:6.0f} ms = "
                  f"{whole / stages['plan']:.2f}× [{whole / tuned['plan']:.2f}×] the in-process "
                  f"plan; split: startup {bare * 1e3:.0f} ms, import "
                  f"{(imported - bare) * 1e3:.0f} ms, {parts}")
            print(f"  {'':>6}  CPU time (what a busy machine does not inflate): whole process "
                  f"{whole_cpu * 1e3:6.0f} ms = {whole_cpu / cpu_plan[0]:.2f}× "
                  f"[{whole_cpu / cpu_plan[1]:.2f}×] the in-process plan's")


if __name__ == "__main__":
    main()
